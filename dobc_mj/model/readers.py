"""Ground-motion files as the strong-motion databases distribute them, read into :class:`GroundMotion`.

Formats (each a :class:`RecordFormat` in :data:`FORMATS`, detected from the file's content; the extension is a
hint used only to break ties; ``format=`` forces one):

========  =====================================================================================
``at2``   PEER NGA ``.AT2`` (NGA-West2 / NGA-East / NGA-Sub), both header forms
``cosmos`` COSMOS V1.20 volume 2 (``.V2``, ``.V2c``; CESMD, USGS): the first acceleration block
``knet``  NIED K-NET / KiK-net ASCII (``.NS``, ``.EW``, ``.UD``, ``.NS1``…): counts × scale factor,
          the record's mean removed, as NIED documents
``esm``   ESM / ITACA ASCII (``.ASC``): 64 ``KEY: value`` header lines, one value per line
``csv``   CSV with a header row naming the columns (``time (s),acceleration (g)``)
``text``  whitespace/comma columns, ``#`` comments: time and acceleration, or one acceleration
          column with ``dt``
========  =====================================================================================

Every reader converts to m/s² and keeps the provenance (station, component, event, source format, file).
Every error is one line naming the file, the line and the problem. Nothing is truncated, reordered or
resampled: a value count that disagrees with the header, a non-uniform time column or an implausible sample
(above :data:`MAX_ABS_ACCELERATION`, 20 g by default; ``max_abs=`` overrides) is an error.

Sampling of text files
----------------------
A time column whose steps all lie within :data:`~dobc_mj.model.motion.DT_RTOL` (relative) of the median
step and whose samples all lie within :data:`~dobc_mj.model.motion.MAX_SHIFT`·h of the exact grid k·h,
h = (t_last − t_0)/(N − 1), is *regularised*, not resampled: every acceleration sample is kept unchanged and
placed at t_k = k·h, so the first and last times, the number of points and the PGA are exactly those of the
file. The largest time shift is written into ``provenance`` (the shipped Kobe: 5.4 ms, 0.27 h; Northridge:
5e-7 s). This assumes the samples were taken uniformly and the time column carries the error (the JMA Kobe
record was sampled at 0.02 s); interpolating onto a grid instead would alter the sample values and lower the
peaks. A time column outside these tolerances is an error, not silently repaired.
"""

from __future__ import annotations

import io
import math
import os
import pathlib
import re
from dataclasses import dataclass
from typing import Callable

import numpy as np

from dobc_mj.model.motion import DT_RTOL, GRID_RTOL, MAX_SHIFT, UNITS, GroundMotion, canonical_unit
from dobc_mj.model.units import G

__all__ = [
    "MAX_ABS_ACCELERATION",
    "RecordFormat",
    "FORMATS",
    "register_format",
    "detect_format",
    "read_lines",
    "read_record",
    "read_two_column",
    "read_one_column",
    "read_at2",
    "read_cosmos",
    "read_knet",
    "read_esm",
    "read_csv",
]

#: Default plausibility bound on |ẍg| of any sample, m/s² (20 g; the largest recorded PGA is ≈ 4.4 g).
MAX_ABS_ACCELERATION = 20.0 * G


# -------------------------------------------------------------------- bytes -> lines
def read_lines(source) -> tuple[str, list[str]]:
    """(label for messages, lines) of a text file, read once.

    A UTF-8 byte-order mark is dropped and CRLF/CR line ends are accepted. Gzip, zip and bzip2 files, UTF-16/32
    text and binary files are rejected with a one-line reason; so are a directory, a missing or unreadable
    path.
    """
    if isinstance(source, (str, os.PathLike)):
        source = pathlib.Path(source)
    label = str(source)
    try:
        raw = source.read_bytes()
    except IsADirectoryError:
        raise ValueError(f"{label}: is a directory, not a record file") from None
    except FileNotFoundError:
        raise ValueError(f"{label}: no such file") from None
    except PermissionError:
        raise ValueError(f"{label}: cannot read the file (permission denied)") from None
    except OSError as e:
        if pathlib.Path(label).is_dir():
            raise ValueError(f"{label}: is a directory, not a record file") from None
        raise ValueError(f"{label}: cannot read the file ({e.strerror or e})") from None
    for magic, what in ((b"\x1f\x8b", "gzip"), (b"PK\x03\x04", "zip"), (b"BZh", "bzip2"), (b"\xfd7zXZ", "xz")):
        if raw.startswith(magic):
            raise ValueError(f"{label}, line 1: {what}-compressed file: unsupported compression; decompress it first")
    for bom, enc in ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"), (b"\xff\xfe", "UTF-16"),
                     (b"\xfe\xff", "UTF-16")):  # fmt: skip
        if raw.startswith(bom):
            raise ValueError(f"{label}, line 1: {enc} text: unsupported encoding; save the file as UTF-8 or ASCII")
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    nul = raw.find(b"\x00")
    if nul >= 0:
        line = raw.count(b"\n", 0, nul) + 1
        kind = "UTF-16 text" if raw[1::2].count(b"\x00") > len(raw) // 4 else "binary data"
        raise ValueError(f"{label}, line {line}: {kind} (NUL bytes): unsupported encoding; expected UTF-8/ASCII text")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw.count(b"\n", 0, e.start) + 1
        raise ValueError(f"{label}, line {line}: not UTF-8 text ({e.reason})") from None
    return label, text.splitlines()


# -------------------------------------------------------------------- small parsers
def _number(token: str, label: str, lineno: int, what: str) -> float:
    try:
        if "_" in token:
            raise ValueError
        x = float(token)
    except ValueError:
        raise ValueError(f"{label}, line {lineno}: {what} {token!r} is not a number") from None
    if not math.isfinite(x):
        raise ValueError(f"{label}, line {lineno}: {what} is {token!r}, not a finite number")
    return x


_FORTRAN_D = re.compile(r"(?<=[\d.])[Dd](?=[-+]?\d)")


def _fortran_tokens(line: str) -> list[str]:
    """Whitespace-separated tokens; fixed-width fields that touch ("1.0E-01-2.0E-01") are split before a
    sign that follows a digit or point, and the Fortran exponent letter D becomes E."""
    out = []
    for tok in line.split():
        out.extend(re.split(r"(?<=[\d.])(?=[-+])", _FORTRAN_D.sub("E", tok)))
    return out


def _check_plausible(label: str, a: np.ndarray, linenos, max_abs: float | None, units: str) -> None:
    """Reject a sample whose |value| (m/s²) exceeds ``max_abs``, naming the sample and its line."""
    if max_abs is None:
        return
    over = np.flatnonzero(np.abs(a) > max_abs)
    if over.size:
        k = int(over[0])
        line = linenos(k) if callable(linenos) else int(linenos[k])
        raw = a[k] / UNITS[units]
        raise ValueError(
            f"{label}, line {line}: sample {k} is {raw:.6g} {units} ({a[k] / G:.4g} g), above the plausibility "
            f"bound {max_abs / G:.4g} g (pass max_abs= in m/s^2, CLI --max-accel in g, to change it)"
        )


def _user_units(label: str, units: str | None) -> str | None:
    return None if units is None else canonical_unit(units, f"{label}: units argument: ")


def _agree_units(label: str, lineno: int, declared: str, units: str | None) -> str:
    given = _user_units(label, units)
    if given is not None and given != declared:
        raise ValueError(
            f"{label}, line {lineno}: file declares acceleration in {declared}, but units={units!r} was passed"
        )
    return declared


def _agree_dt(label: str, lineno: int, file_dt: float, dt: float | None) -> None:
    if dt is not None and not abs(file_dt - float(dt)) <= DT_RTOL * float(dt):
        raise ValueError(f"{label}, line {lineno}: dt={dt!r} s was passed but the file is sampled every {file_dt!r} s")


def _stem(label: str) -> str:
    return pathlib.PurePath(label).stem


def _motion(label, a_mps2, dt, units, name, provenance, linenos, max_abs) -> GroundMotion:
    _check_plausible(label, a_mps2, linenos, max_abs, units)
    return GroundMotion.from_dt(a_mps2, dt, name=name or _stem(label), source_units=units, provenance=provenance)


# -------------------------------------------------------------------- text columns ('#' header)
_HEADER_UNIT = re.compile(r"acceleration\s+(?:in\s+units\s+of|in)\s+([^;,()]+?)\s*(?:[;,()]|$)", re.IGNORECASE)
_HEADER_TIME_UNIT = re.compile(r"\btime\s+in\s+([^\s;,()]+)", re.IGNORECASE)


def _table(label: str, lines: list[str], ncols: tuple[int, ...], what: tuple[str, ...]):
    """Parse whitespace/comma separated columns; '#' starts a comment; Fortran D exponents accepted.

    Returns (header [(lineno, text)], values (n, ncol), 1-based line numbers (n,)). The file's first data line
    fixes the column count, which must be one of ``ncols``; every later line must have as many.
    """
    header, data_idx = [], []
    first = 0
    for first, line in enumerate(lines):  # the header: comment and blank lines before the first data line
        s = line.lstrip()
        if s and s[0] != "#":
            break
        if s:
            header.append((first + 1, s[1:].strip()))
    else:
        first = len(lines)
    values = None
    if first < len(lines):  # the usual file: every later line is data, parsed in C in one go
        values = _fast_columns("\n".join(lines[first:]), len(lines) - first, len(_split(lines[first])))
    if values is not None:
        data_idx = range(first, len(lines))
    else:
        data_idx = [i for i in range(first, len(lines)) if _is_data(lines[i])]
    if not data_idx:
        what_is_there = "is empty" if not lines else "has only comments or blank lines"
        raise ValueError(f"{label}, line {len(lines) + 1}: no data (the file {what_is_there})")
    first = data_idx[0]
    ncol = len(_split(lines[first]))
    if ncol not in ncols:
        expected = " or ".join(str(n) for n in ncols)
        raise ValueError(
            f"{label}, line {first + 1}: expected {expected} columns ({', '.join(what)}), found {ncol}: "
            f"{lines[first].strip()!r}"
        )
    linenos = np.arange(first, len(lines)) + 1 if values is not None else np.array(data_idx) + 1
    if values is None:
        values = _fast_columns("\n".join(lines[i] for i in data_idx), len(data_idx), ncol)
    if values is None:  # something is off: the careful parse finds the line and says what
        values = np.array([_parse_row(label, i + 1, lines[i], ncol, what) for i in data_idx], dtype=float)
    if len(values) < 2:
        raise ValueError(f"{label}, line {linenos[0]}: a record needs at least 2 samples, found 1")
    return header, values, linenos


def _split(line: str) -> list[str]:
    body = line.partition("#")[0].strip().strip(",;")
    return re.split(r"[,;\s]+", body) if body else []


def _parse_row(label, lineno, line, ncol, what):
    tokens = _split(line)
    names = what if ncol == len(what) else what[-ncol:]
    if len(tokens) != ncol:
        raise ValueError(
            f"{label}, line {lineno}: expected {ncol} column{'s' if ncol > 1 else ''} "
            f"({', '.join(names)}), found {len(tokens)}: {line.strip()!r}"
        )
    return [_number(_FORTRAN_D.sub("E", tok), label, lineno, w) for tok, w in zip(tokens, names)]


def _is_data(line: str) -> bool:
    s = line.lstrip()
    return bool(s) and s[0] != "#" and bool(s.strip(",; \t"))


def _fast_columns(text: str, nrows: int, ncol: int) -> np.ndarray | None:
    """All data lines (``text``, ``nrows`` lines) parsed in C (numpy), or None when any needs the careful parse."""
    if "_" in text or "D" in text or "d" in text:
        return None
    try:
        values = np.loadtxt(io.StringIO(text.replace(",", " ").replace(";", " ")), comments="#", ndmin=2)
    except ValueError:
        return None
    if values.shape != (nrows, ncol) or not np.all(np.isfinite(values)):
        return None
    return values


def _header_units(label: str, header, units: str | None) -> str:
    """Resolve the unit declared in a '#' header (``acceleration in g``) against the ``units`` argument."""
    given = _user_units(label, units)
    declared = None
    for lineno, text in header:
        m = _HEADER_TIME_UNIT.search(text)
        if m and m.group(1).lower() not in ("s", "sec", "seconds"):
            raise ValueError(f"{label}, line {lineno}: time unit {m.group(1)!r} declared; only seconds are supported")
        m = _HEADER_UNIT.search(text)
        if m:
            declared = canonical_unit(m.group(1), f"{label}, line {lineno}: ")
            declared_line = lineno
            break
    if declared is not None and given is not None and declared != given:
        raise ValueError(
            f"{label}, line {declared_line}: header declares acceleration in {declared}, "
            f"but units={units!r} was passed"
        )
    if declared is None and given is None:
        raise ValueError(
            f"{label}, line 1: no acceleration unit: the header declares none ('# ... acceleration in g'); "
            "pass units='g', 'm/s^2' or 'cm/s^2' (CLI: --units)"
        )
    return declared or given


def _regular_time(label: str, t: np.ndarray, linenos: np.ndarray) -> tuple[np.ndarray, str]:
    """Check a file's time column and return the exact uniform grid for it (see the module docstring)."""
    if t[0] != 0.0:
        raise ValueError(f"{label}, line {linenos[0]}: the time column must start at 0 s, got {t[0]:.10g}")
    step = np.diff(t)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        k = bad[0]
        raise ValueError(
            f"{label}, line {linenos[k + 1]}: time {t[k + 1]:.10g} s does not increase "
            f"(previous time {t[k]:.10g} s at line {linenos[k]})"
        )
    n = t.size
    h = t[-1] / (n - 1)
    typical = float(np.median(step))  # robust: one bad step does not shift the reference
    rel = np.abs(step / typical - 1)
    bad = np.flatnonzero(rel > DT_RTOL)
    if bad.size:
        k = bad[0]
        raise ValueError(
            f"{label}, line {linenos[k + 1]}: non-uniform time step: sample {k + 1} (t = {t[k + 1]:.10g} s) "
            f"is {step[k]:.6g} s after the previous one, the median step is {typical:.6g} s "
            f"(relative difference {rel[k]:.2g} > tolerance {DT_RTOL:g})"
        )
    grid = np.arange(n) * h
    grid[-1] = t[-1]
    shift = np.abs(t - grid)
    k = int(np.argmax(shift))
    if shift[k] > MAX_SHIFT * h:
        raise ValueError(
            f"{label}, line {linenos[k]}: non-uniform time column: sample {k} (t = {t[k]:.10g} s) is "
            f"{shift[k]:.3g} s from the uniform grid k*{h:.6g} s (tolerance {MAX_SHIFT:g} steps)"
        )
    note = ""
    if shift[k] > GRID_RTOL * h:
        note = (
            f"time column regularised: samples kept, placed at t_k = k*{float(h)!r} s; largest shift "
            f"{shift[k]:.3g} s ({shift[k] / h:.3g} steps) at line {linenos[k]}"
        )
    return grid, note


def _provenance(label: str, header, fmt: str, *notes: str) -> str:
    lines = [text for _, text in header] + [f"file: {label}", f"format: {fmt}"] + [n for n in notes if n]
    return "\n".join(lines)


def _parse_text(label, lines, *, units=None, dt=None, name=None, max_abs=MAX_ABS_ACCELERATION, ncols=(1, 2)):
    header, data, linenos = _table(label, lines, ncols, ("time", "acceleration"))
    source_units = _header_units(label, header, units)
    a = data[:, -1] * UNITS[source_units]
    if data.shape[1] == 1:
        if dt is None:
            raise ValueError(
                f"{label}, line {linenos[0]}: one column of data: pass dt= (s) for a one-column record (CLI: --dt)"
            )
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"{label}: dt must be a positive finite time step in s, got {dt!r}")
        prov = _provenance(label, header, "text (one column)", f"sampled every {dt!r} s (given)")
        return _motion(label, a, dt, source_units, name, prov, linenos, max_abs)
    t, note = _regular_time(label, data[:, 0], linenos)
    _check_plausible(label, a, linenos, max_abs, source_units)
    motion = GroundMotion(
        t, a, name or _stem(label), source_units, _provenance(label, header, "text (time, acceleration)", note)
    )
    _agree_dt(label, int(linenos[0]), motion.dt, dt)
    return motion


def read_two_column(path, units: str | None = None, *, name: str | None = None,
                    max_abs: float | None = MAX_ABS_ACCELERATION) -> GroundMotion:  # fmt: skip
    """Read a text file of two columns: time (s) and acceleration.

    Blank lines are skipped and ``#`` starts a comment; the comment lines before the data are the header.
    Columns are separated by spaces, tabs, commas or semicolons; ``1.0D-02`` is read as ``1.0E-02``. The time
    column must start at 0 and be uniform within :data:`DT_RTOL` / :data:`MAX_SHIFT` (it is then regularised,
    see the module docstring).

    Parameters
    ----------
    path : str or path-like
    units : {"g", "m/s^2", "cm/s^2"}, optional
        Unit of the acceleration column. Required unless the header declares it ("acceleration in g");
        if both are given they must agree.
    name : str, optional
        Record label; default the file stem.
    max_abs : float or None, m/s²
        Plausibility bound on every sample (default :data:`MAX_ABS_ACCELERATION`, 20 g); None disables it.

    Raises
    ------
    ValueError
        Naming the file and line: empty file, non-numeric or non-finite value, wrong column count,
        non-increasing or non-uniform time, unknown or missing unit, implausible sample.
    """
    label, lines = read_lines(path)
    return _parse_text(label, lines, units=units, name=name, max_abs=max_abs, ncols=(2,))


def read_one_column(path, dt: float, units: str | None = None, *, name: str | None = None,
                    max_abs: float | None = MAX_ABS_ACCELERATION) -> GroundMotion:  # fmt: skip
    """Read a text file of one acceleration value per line, sampled every ``dt`` s from t = 0.

    Same conventions and errors as :func:`read_two_column`.
    """
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"{path}: dt must be a positive finite time step in s, got {dt!r}")
    label, lines = read_lines(path)
    return _parse_text(label, lines, units=units, dt=dt, name=name, max_abs=max_abs, ncols=(1,))


# -------------------------------------------------------------------- PEER NGA .AT2
_AT2_UNITS = re.compile(r"UNITS\s+OF\s+(.+?)\s*$", re.IGNORECASE)
# NGA-West2: "NPTS=   5372, DT=   .0100 SEC," (note the trailing comma); older: "NPTS=  5590, DT=   .0050 SEC"
_AT2_NPTS_NEW = re.compile(r"NPTS\s*=\s*([^\s,]+)\s*,?\s*DT\s*=\s*([^\s,]+)\s*(?:SEC|S)?\s*[,;.]?\s*$", re.IGNORECASE)
# NGA-West1 / old PEER: "  5590    .0050    NPTS, DT"
_AT2_NPTS_OLD = re.compile(r"^\s*(\S+)\s+(\S+)\s+NPTS\s*,\s*DT\b", re.IGNORECASE)


def _sniff_at2(lines: list[str]) -> bool:
    return len(lines) >= 4 and bool(re.search(r"\bNPTS\b", lines[3], re.IGNORECASE)) and bool(
        re.search(r"\bDT\b", lines[3], re.IGNORECASE)
    )


def _parse_at2(label, lines, *, units=None, dt=None, name=None, max_abs=MAX_ABS_ACCELERATION):
    if len(lines) < 4:
        raise ValueError(
            f"{label}, line {len(lines) + 1}: an AT2 file has 4 header lines (title, date, units, NPTS/DT), "
            f"found {len(lines)}"
        )
    m = _AT2_UNITS.search(lines[2])
    if "ACCELERATION" not in lines[2].upper() or not m:
        raise ValueError(
            f"{label}, line 3: expected 'ACCELERATION TIME SERIES IN UNITS OF <unit>', got {lines[2].strip()!r}"
        )
    declared = _agree_units(label, 3, canonical_unit(m.group(1), f"{label}, line 3: "), units)
    m = _AT2_NPTS_NEW.search(lines[3]) or _AT2_NPTS_OLD.search(lines[3])
    if not m:
        raise ValueError(
            f"{label}, line 4: expected 'NPTS= <n>, DT= <dt> SEC' or '<n> <dt> NPTS, DT', got {lines[3].strip()!r}"
        )
    try:
        npts = int(m.group(1))
    except ValueError:
        raise ValueError(f"{label}, line 4: NPTS {m.group(1)!r} is not an integer") from None
    file_dt = _number(_FORTRAN_D.sub("E", m.group(2)), label, 4, "DT")
    if npts < 2 or file_dt <= 0:
        raise ValueError(f"{label}, line 4: need NPTS >= 2 and DT > 0, got NPTS={npts}, DT={file_dt!r}")
    _agree_dt(label, 4, file_dt, dt)
    values, where = _counted_values(label, lines, 4, npts, "NPTS", "line 4")
    prov = "\n".join([ln.strip() for ln in lines[:4]] + [f"file: {label}", "format: PEER NGA AT2"])
    return _motion(label, values * UNITS[declared], file_dt, declared, name, prov, where, max_abs)


def _counted_values(label, lines, start, npts, says, said_at, stop=None, width=None):
    """Exactly ``npts`` numbers from ``lines[start:stop]`` (free format, or fixed ``width`` fields).

    Returns (values (npts,), line number of value k as a function)."""
    values, counts = [], []
    end = len(lines) if stop is None else stop
    for i in range(start, end):
        line = lines[i]
        if width:
            body = line.rstrip()
            tokens = [body[j : j + width].strip() for j in range(0, len(body), width)]
            tokens = [_FORTRAN_D.sub("E", t) for t in tokens if t]
        else:
            tokens = _fortran_tokens(line)
        for tok in tokens:
            if len(values) == npts:
                raise ValueError(
                    f"{label}, line {i + 1}: more values than {says} = {npts} ({said_at}; value {npts + 1} is {tok!r})"
                )
            values.append(_number(tok, label, i + 1, "acceleration"))
        counts.append(len(values))
    if len(values) != npts:
        what = "file" if stop is None else "data block"
        raise ValueError(
            f"{label}, line {end}: the {what} ends after {len(values)} values but {said_at} says {says} = {npts}"
        )
    cum = np.array(counts)

    def line_of(k: int) -> int:
        return start + 1 + int(np.searchsorted(cum, k + 1))

    return np.array(values, dtype=float), line_of


def read_at2(path, units: str | None = None, *, name: str | None = None,
             max_abs: float | None = MAX_ABS_ACCELERATION) -> GroundMotion:  # fmt: skip
    """Read a PEER NGA ``.AT2`` acceleration file.

    Layout: line 1 title, line 2 event/date/component, line 3 "ACCELERATION TIME SERIES IN UNITS OF G",
    line 4 "NPTS=   5372, DT=   .0100 SEC," (NGA-West2, trailing comma) or "NPTS=  5590, DT=   .0050 SEC" or
    the older "5590  .0050  NPTS, DT", then the NPTS values, five per line in NGA-West2 (``E15.7``-like
    fields; fields that touch, e.g. "-.1E-01-.2E-01", are split; Fortran ``D`` exponents accepted), sampled
    every DT s from t = 0.

    Parameters
    ----------
    path : str or path-like
    units : {"g", "m/s^2", "cm/s^2"}, optional
        Must agree with line 3 when given.
    name : str, optional
        Record label; default the file stem.
    max_abs : float or None, m/s²
        Plausibility bound on every sample (default 20 g).

    Raises
    ------
    ValueError
        Naming the file and line: missing header line, not an acceleration file, unknown unit,
        unreadable NPTS/DT, non-numeric or non-finite value, number of values different from NPTS.
    """
    label, lines = read_lines(path)
    return _parse_at2(label, lines, units=units, name=name, max_abs=max_abs)


# -------------------------------------------------------------------- COSMOS V1.20 volume 2
_COSMOS_LINE1 = re.compile(r"\(Format\s+v\s*0?1\.\d+\s+with\s+(\d+)\s+text\s+lines\)", re.IGNORECASE)
_COSMOS_BLOCK = re.compile(r"^\s*(\d+)\s+(Integer|Real)-header\s+values\s+follow\s+on\s+(\d+)\s+lines", re.IGNORECASE)
_COSMOS_COMMENTS = re.compile(r"^\s*(\d+)\s+Comment\s+line\(s\)\s+follow", re.IGNORECASE)
_COSMOS_DATA = re.compile(
    r"^\s*(\d+)\s+(.*?)\s+pts\b.*?units\s*=\s*([^,(]+?)\s*(?:\(\s*\d+\s*\))?\s*,\s*Format\s*=\s*\(\s*(?:\d*P\s*,?\s*)?(\d+)\s*[FEG](\d+)",
    re.IGNORECASE,
)
#: COSMOS real-header entry (1-based) holding the sampling interval in s (COSMOS format v1.20, Table 4).
COSMOS_DT_INDEX = 34
COSMOS_NODATA = -999.0


def _sniff_cosmos(lines: list[str]) -> bool:
    return bool(lines) and bool(_COSMOS_LINE1.search(lines[0]))


def _parse_cosmos(label, lines, *, units=None, dt=None, name=None, max_abs=MAX_ABS_ACCELERATION):
    m = _COSMOS_LINE1.search(lines[0]) if lines else None
    if not m:
        raise ValueError(f"{label}, line 1: expected a COSMOS header '... (Format v01.20 with 13 text lines) ...'")
    if "accel" not in lines[0].lower():
        raise ValueError(f"{label}, line 1: not an acceleration volume: {lines[0].strip()!r}")
    i = int(m.group(1))
    text_header = [ln.rstrip() for ln in lines[:i]]
    real = None
    for kind in ("Integer", "Real"):
        hm = _COSMOS_BLOCK.match(lines[i]) if i < len(lines) else None
        if not hm or hm.group(2).lower() != kind.lower():
            raise ValueError(f"{label}, line {i + 1}: expected '<n> {kind}-header values follow on <m> lines, ...'")
        nvals, nlines = int(hm.group(1)), int(hm.group(3))
        if kind == "Real":
            real, real_line = [], i + 1
            for j in range(i + 1, min(i + 1 + nlines, len(lines))):
                real += [_number(t, label, j + 1, "real-header value") for t in _fortran_tokens(lines[j])]
                if len(real) < COSMOS_DT_INDEX:
                    real_line = j + 2
            if len(real) < min(nvals, COSMOS_DT_INDEX):
                raise ValueError(f"{label}, line {i + 2}: real header has {len(real)} values, fewer than {nvals}")
        i += 1 + nlines
    cm = _COSMOS_COMMENTS.match(lines[i]) if i < len(lines) else None
    if not cm:
        raise ValueError(f"{label}, line {i + 1}: expected '<n> Comment line(s) follow, each starting with a \"|\"'")
    comments = [ln.strip() for ln in lines[i + 1 : i + 1 + int(cm.group(1))]]
    i += 1 + int(cm.group(1))
    dm = _COSMOS_DATA.match(lines[i]) if i < len(lines) else None
    if not dm or "accel" not in dm.group(2).lower():
        raise ValueError(
            f"{label}, line {i + 1}: expected '<n> acceleration pts, approx <s> secs, units=<unit>, Format=(8F10.5)'"
        )
    npts = int(dm.group(1))
    declared = _agree_units(label, i + 1, canonical_unit(dm.group(3), f"{label}, line {i + 1}: "), units)
    file_dt = real[COSMOS_DT_INDEX - 1]
    if not file_dt > 0 or file_dt == COSMOS_NODATA:
        raise ValueError(f"{label}, line {real_line}: real-header value {COSMOS_DT_INDEX} (sampling interval, s) "
                         f"is {file_dt!r}, not a positive time step")  # fmt: skip
    _agree_dt(label, real_line, file_dt, dt)
    stop = next((j for j in range(i + 1, len(lines)) if re.match(r"\s*End-of-data", lines[j], re.IGNORECASE)), None)
    values, where = _counted_values(label, lines, i + 1, npts, "the number of pts", f"line {i + 1}",
                                    stop=stop, width=int(dm.group(5)))  # fmt: skip
    more = sum(1 for ln in lines[(stop or len(lines)) :] if _COSMOS_LINE1.search(ln))
    notes = [f"format: COSMOS V2 ({lines[i].strip()})"] + comments
    if more:
        notes.append(f"the file holds {more} more channel(s); the first acceleration channel was read")
    prov = "\n".join(text_header + [f"file: {label}"] + notes)
    return _motion(label, values * UNITS[declared], file_dt, declared, name, prov, where, max_abs)


def read_cosmos(path, units=None, *, name=None, max_abs=MAX_ABS_ACCELERATION) -> GroundMotion:
    """Read a COSMOS V1.20 volume-2 file (``.V2``/``.V2c``, CESMD and USGS): its first acceleration block.

    Layout (COSMOS Strong-Motion Data Format v1.20): text header (the count on line 1, "(Format v01.20 with 13
    text lines)"), "<n> Integer-header values follow on <m> lines", "<n> Real-header values follow on <m>
    lines" (value 34 is the sampling interval, s), "<n> Comment line(s) follow", then the data header
    "<N> acceleration pts, approx <s> secs, units=cm/sec2(04), Format=(8F10.5)" and N values in fixed-width
    fields, up to "End-of-data for Chan ...". Velocity and displacement blocks after it are not read.
    """
    label, lines = read_lines(path)
    return _parse_cosmos(label, lines, units=units, dt=None, name=name, max_abs=max_abs)


# -------------------------------------------------------------------- NIED K-NET / KiK-net ASCII
# The 17 header keys in columns 1-18; NIED's current K-NET layout writes "Lon.", "Station Lon." and
# "Max Acc. (gal)", older files and KiK-net "Long.", "Station Long." and "Max. Acc. (gal)".
_KNET_KEYS = (("Origin Time",), ("Lat.",), ("Lon.", "Long."), ("Depth. (km)",), ("Mag.",), ("Station Code",),
              ("Station Lat.",), ("Station Lon.", "Station Long."), ("Station Height(m)",), ("Record Time",),
              ("Sampling Freq(Hz)",), ("Duration Time(s)",), ("Dir.",), ("Scale Factor",),
              ("Max Acc. (gal)", "Max. Acc. (gal)"), ("Last Correction",), ("Memo.",))  # fmt: skip


def _sniff_knet(lines: list[str]) -> bool:
    return bool(lines) and lines[0].startswith("Origin Time")


def _parse_knet(label, lines, *, units=None, dt=None, name=None, max_abs=MAX_ABS_ACCELERATION):
    nh = len(_KNET_KEYS)
    if len(lines) < nh:
        raise ValueError(
            f"{label}, line {len(lines) + 1}: a K-NET/KiK-net file has {nh} header lines, found {len(lines)}"
        )
    head = {}
    for j, keys in enumerate(_KNET_KEYS):
        key = next((k for k in keys if lines[j].startswith(k)), None)
        if key is None:
            raise ValueError(
                f"{label}, line {j + 1}: expected the K-NET header key {' or '.join(map(repr, keys))}, "
                f"got {lines[j].strip()!r}"
            )
        head[keys[0]] = lines[j][18:].strip() if len(lines[j]) > 18 else lines[j][len(key) :].strip()
    fm = re.fullmatch(r"([0-9.]+)\s*Hz", head["Sampling Freq(Hz)"], re.IGNORECASE)
    if not fm or not float(fm.group(1)) > 0:
        raise ValueError(f"{label}, line 11: sampling frequency {head['Sampling Freq(Hz)']!r} is not '<f>Hz'")
    file_dt = 1.0 / float(fm.group(1))
    _agree_dt(label, 11, file_dt, dt)
    sm = re.fullmatch(r"([0-9.Ee+-]+)\s*\(gal\)\s*/\s*([0-9.Ee+-]+)", head["Scale Factor"])
    if not sm:
        raise ValueError(f"{label}, line 14: scale factor {head['Scale Factor']!r} is not '<a>(gal)/<b>'")
    num, den = _number(sm.group(1), label, 14, "scale numerator"), _number(sm.group(2), label, 14, "scale divisor")
    if den == 0:
        raise ValueError(f"{label}, line 14: scale factor divisor is 0")
    declared = _agree_units(label, 14, "cm/s^2", units)
    counts, where = _counted_values(label, lines, nh, _count_knet(lines, nh), "counted", "the data")
    gal = counts * (num / den)
    gal = gal - gal.mean()  # NIED: the recorded offset is not removed in the file; subtract the record's mean
    keep = ("Origin Time", "Mag.", "Station Code", "Dir.", "Sampling Freq(Hz)", "Scale Factor", "Max Acc. (gal)")
    prov = "\n".join([f"{k} {head[k]}" for k in keep] + [f"file: {label}", "format: NIED K-NET/KiK-net ASCII",
                      "counts × scale factor, mean of the record removed (offset)"])  # fmt: skip
    motion = _motion(label, gal * 0.01, file_dt, declared, name, prov, where, max_abs)
    dur = head["Duration Time(s)"]
    try:
        stated = float(dur)
    except ValueError:
        raise ValueError(f"{label}, line 12: duration {dur!r} is not a number") from None
    if abs(motion.npts * file_dt - stated) > 1.0 + file_dt:  # NIED rounds the duration to whole seconds
        raise ValueError(
            f"{label}, line 12: the header says {stated:g} s but the data hold {motion.npts} samples "
            f"({motion.npts * file_dt:g} s at {1 / file_dt:g} Hz)"
        )
    return motion


def _count_knet(lines, start) -> int:
    return sum(len(_fortran_tokens(ln)) for ln in lines[start:])


def read_knet(path, units=None, *, name=None, max_abs=MAX_ABS_ACCELERATION) -> GroundMotion:
    """Read a NIED K-NET or KiK-net ASCII file (one component: ``.NS``, ``.EW``, ``.UD``, ``.NS1``, …).

    Layout (NIED, "About K-NET ASCII format"): 17 header lines, keys in columns 1–18 ("Origin Time", "Lat.",
    "Lon." (older files and KiK-net: "Long."), …, "Sampling Freq(Hz) 100Hz", …, "Dir." (a direction, or the
    KiK-net channel 1–6), "Scale Factor      3920(gal)/6182761", "Max Acc. (gal)" (or "Max. Acc. (gal)"),
    "Last Correction", "Memo."), then integer counts, eight per line. Acceleration (gal) = counts × the scale
    factor. The counts carry the recorder's offset; NIED's header maximum is computed after subtracting the
    average of the whole record, which this reader does too (and says in ``provenance``). The sample count must
    agree with "Duration Time(s)" to within the header's rounding.
    """
    label, lines = read_lines(path)
    return _parse_knet(label, lines, units=units, name=name, max_abs=max_abs)


# -------------------------------------------------------------------- ESM / ITACA ASCII
_ESM_HEADER_LINES = 64


def _sniff_esm(lines: list[str]) -> bool:
    return bool(lines) and lines[0].startswith("EVENT_NAME:") and any(
        ln.startswith("SAMPLING_INTERVAL_S:") for ln in lines[:_ESM_HEADER_LINES]
    )


def _parse_esm(label, lines, *, units=None, dt=None, name=None, max_abs=MAX_ABS_ACCELERATION):
    head, at = {}, {}
    j = 0
    while j < len(lines) and re.match(r"^[A-Z0-9_/^.()-]+:", lines[j]):
        key, _, value = lines[j].partition(":")
        head[key.strip()], at[key.strip()] = value.strip(), j + 1
        j += 1
    for key in ("SAMPLING_INTERVAL_S", "NDATA", "UNITS"):
        if key not in head:
            raise ValueError(f"{label}, line {j + 1}: the ESM header has no {key}: line")
    if "DATA_TYPE" in head and "ACCELERATION" not in head["DATA_TYPE"].upper():
        raise ValueError(f"{label}, line {at['DATA_TYPE']}: DATA_TYPE is {head['DATA_TYPE']!r}, not ACCELERATION")
    file_dt = _number(head["SAMPLING_INTERVAL_S"], label, at["SAMPLING_INTERVAL_S"], "SAMPLING_INTERVAL_S")
    if file_dt <= 0:
        raise ValueError(f"{label}, line {at['SAMPLING_INTERVAL_S']}: SAMPLING_INTERVAL_S must be > 0, got {file_dt}")
    try:
        npts = int(head["NDATA"])
    except ValueError:
        raise ValueError(f"{label}, line {at['NDATA']}: NDATA {head['NDATA']!r} is not an integer") from None
    _agree_dt(label, at["SAMPLING_INTERVAL_S"], file_dt, dt)
    declared = _agree_units(
        label, at["UNITS"], canonical_unit(head["UNITS"], f"{label}, line {at['UNITS']}: "), units
    )
    values, where = _counted_values(label, lines, j, npts, "NDATA", f"line {at['NDATA']}")
    keep = ("EVENT_NAME", "EVENT_ID", "EVENT_DATE_YYYYMMDD", "MAGNITUDE_W", "NETWORK", "STATION_CODE",
            "STATION_NAME", "STREAM", "UNITS", "PROCESSING", "DATABASE_VERSION")  # fmt: skip
    prov = "\n".join([f"{k}: {head[k]}" for k in keep if head.get(k)] + [f"file: {label}", "format: ESM/ITACA ASCII"])
    return _motion(label, values * UNITS[declared], file_dt, declared, name, prov, where, max_abs)


def read_esm(path, units=None, *, name=None, max_abs=MAX_ABS_ACCELERATION) -> GroundMotion:
    """Read an ESM (Engineering Strong-Motion database) or ITACA ASCII file.

    Layout: 64 header lines ``KEY: value`` (``EVENT_NAME``, …, ``SAMPLING_INTERVAL_S``, ``NDATA``, ``UNITS``
    (``cm/s^2``), ``DATA_TYPE: ACCELERATION``, …, ``USER5``), then NDATA values, one per line.
    """
    label, lines = read_lines(path)
    return _parse_esm(label, lines, units=units, name=name, max_abs=max_abs)


# -------------------------------------------------------------------- CSV with a header row
_CSV_UNIT = re.compile(r"[(\[]\s*([^)\]]+?)\s*[)\]]|\bin\s+(\S+)\s*$")


def _csv_cells(line: str) -> list[str]:
    sep = "," if "," in line else (";" if ";" in line else "\t")
    return [c.strip().strip('"').strip("'") for c in line.split(sep)]


def _sniff_csv(lines: list[str]) -> bool:
    first = next((ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")), "")
    cells = _csv_cells(first)
    return any(re.search(r"[A-Za-z]", c) for c in cells) and any(re.match(r"\s*(t\b|time|acc|a\b)", c, re.I)
                                                                for c in cells)  # fmt: skip


def _parse_csv(label, lines, *, units=None, dt=None, name=None, max_abs=MAX_ABS_ACCELERATION):
    k = next((i for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")), None)
    if k is None:
        raise ValueError(f"{label}, line {len(lines) + 1}: no data (the file has no header row)")
    cells = _csv_cells(lines[k])
    time_col = [i for i, c in enumerate(cells) if re.match(r"(t|time)\b", c, re.I)]
    acc_col = [i for i, c in enumerate(cells) if re.match(r"(a|acc|accel|acceleration|ag|xg)\b", c, re.I)
               or re.match(r"acc", c, re.I)]  # fmt: skip
    if len(cells) not in (1, 2) or len(acc_col) != 1 or len(time_col) > 1 or (len(cells) == 2 and not time_col):
        raise ValueError(
            f"{label}, line {k + 1}: expected a header row 'time (s),acceleration (g)' or 'acceleration (g)', "
            f"got {lines[k].strip()!r}"
        )
    col = acc_col[0]
    um = _CSV_UNIT.search(cells[col]) or re.search(r"_(g|gal|mps2|cms2)$", cells[col], re.I)
    unit_text = None if um is None else next(g for g in um.groups() if g)
    unit_text = {"mps2": "m/s^2", "cms2": "cm/s^2"}.get(unit_text.lower() if unit_text else None, unit_text)
    if time_col:
        tm = _CSV_UNIT.search(cells[time_col[0]])
        if tm and next(g for g in tm.groups() if g).lower() not in ("s", "sec", "seconds"):
            raise ValueError(f"{label}, line {k + 1}: time unit {next(g for g in tm.groups() if g)!r}; only s")
    header = [(k + 1, f"acceleration in {unit_text}")] if unit_text else []
    body = [""] * (k + 1) + lines[k + 1 :]  # keep line numbers
    if time_col and time_col[0] != 0:  # acceleration first: reorder the two columns of every line
        body = [",".join(reversed(_split(ln))) if _split(ln) else ln for ln in body]
    _, data, linenos = _table(label, body, (len(cells),), ("time", "acceleration") if len(cells) == 2 else
                              ("acceleration",))  # fmt: skip
    source_units = _header_units(label, header, units)
    a = data[:, -1] * UNITS[source_units]
    prov = f"{lines[k].strip()}\nfile: {label}\nformat: CSV"
    if len(cells) == 1:
        if dt is None:
            raise ValueError(f"{label}, line {k + 2}: one column of data: pass dt= (s) for a one-column record "
                             "(CLI: --dt)")  # fmt: skip
        return _motion(label, a, float(dt), source_units, name, prov + f"\nsampled every {dt!r} s (given)",
                       linenos, max_abs)  # fmt: skip
    t, note = _regular_time(label, data[:, 0], linenos)
    _check_plausible(label, a, linenos, max_abs, source_units)
    motion = GroundMotion(t, a, name or _stem(label), source_units, prov + (f"\n{note}" if note else ""))
    _agree_dt(label, int(linenos[0]), motion.dt, dt)
    return motion


def read_csv(path, units=None, *, dt=None, name=None, max_abs=MAX_ABS_ACCELERATION) -> GroundMotion:
    """Read a CSV file whose first row names the columns: ``time (s),acceleration (g)`` (or ``[m/s^2]``,
    ``accel_g``), in either order, or a single acceleration column with ``dt``. Separators: comma,
    semicolon or tab. The unit comes from the header (or ``units``)."""
    label, lines = read_lines(path)
    return _parse_csv(label, lines, units=units, dt=dt, name=name, max_abs=max_abs)


# -------------------------------------------------------------------- registry and detection
@dataclass(frozen=True)
class RecordFormat:
    """A ground-motion file format.

    Parameters
    ----------
    name : str
        Key for ``format=`` / ``--format``.
    title : str
        What it is, for messages and docs.
    extensions : tuple of str
        Usual file suffixes (lower case, with the dot): a tie-break hint only.
    sniff : callable(lines) -> bool
        True when the content looks like this format.
    parse : callable(label, lines, *, units, dt, name, max_abs) -> GroundMotion
    """

    name: str
    title: str
    extensions: tuple[str, ...]
    sniff: Callable[[list[str]], bool]
    parse: Callable[..., GroundMotion]


#: Registered formats, in detection order (specific first, the generic text columns last).
FORMATS: dict[str, RecordFormat] = {}


def register_format(fmt: RecordFormat, *, before: str | None = None) -> None:
    """Add (or replace) a format; ``before`` puts it ahead of that one in detection order."""
    if not isinstance(fmt, RecordFormat):
        raise ValueError(f"register_format needs a RecordFormat, got {type(fmt).__name__}")
    items = [(k, v) for k, v in FORMATS.items() if k != fmt.name]
    at = next((i for i, (k, _) in enumerate(items) if k == before), len(items))
    items.insert(at, (fmt.name, fmt))
    FORMATS.clear()  # in place: every module that imported FORMATS sees the new format
    FORMATS.update(items)


for _fmt in (
    RecordFormat("at2", "PEER NGA .AT2", (".at2",), _sniff_at2, _parse_at2),
    RecordFormat("cosmos", "COSMOS V1.20 volume 2 (CESMD/USGS .V2, .V2c)", (".v2", ".v2c"), _sniff_cosmos,
                 _parse_cosmos),  # fmt: skip
    RecordFormat("knet", "NIED K-NET / KiK-net ASCII", (".ns", ".ew", ".ud", ".ns1", ".ew1", ".ud1", ".ns2",
                 ".ew2", ".ud2"), _sniff_knet, _parse_knet),  # fmt: skip
    RecordFormat("esm", "ESM / ITACA ASCII", (".asc",), _sniff_esm, _parse_esm),
    RecordFormat("csv", "CSV with a header row", (".csv",), _sniff_csv, _parse_csv),
    RecordFormat("text", "text columns (time, acceleration) or one column with dt", (".txt", ".dat", ""),
                 lambda lines: True, _parse_text),  # fmt: skip
):
    register_format(_fmt)


def detect_format(lines: list[str], suffix: str = "") -> RecordFormat:
    """The format of a file's ``lines``.

    The registered formats whose ``sniff`` accepts the content, in registration order; among several, the one
    whose extensions include ``suffix``. When only the generic ones (CSV, text) accept it, a format named by
    the extension (e.g. a damaged ``.AT2``) is used, so its reader reports what is missing.
    """
    suffix = suffix.lower()
    hits = [f for f in FORMATS.values() if f.sniff(lines)]
    specific = [f for f in hits if f.name not in _GENERIC]
    for f in specific:
        if suffix and suffix in f.extensions:
            return f
    if specific:
        return specific[0]
    by_suffix = next((f for f in FORMATS.values() if suffix and suffix in f.extensions), None)
    if by_suffix is not None and by_suffix.name not in _GENERIC:
        return by_suffix
    return hits[0] if hits else FORMATS["text"]


_GENERIC = ("csv", "text")


def read_record(path, *, format: str | None = None, units: str | None = None, dt: float | None = None,
                name: str | None = None, max_abs: float | None = MAX_ABS_ACCELERATION) -> GroundMotion:  # fmt: skip
    """Read a ground-motion file of any registered format (read once; the format detected from its content).

    Parameters
    ----------
    path : str or path-like
    format : str, optional
        A key of :data:`FORMATS` to force (default: detected from the content; the extension breaks ties).
    units : {"g", "m/s^2", "cm/s^2"}, optional
        Acceleration unit when the file declares none; must agree with the file when it does.
    dt : float, optional, s
        Time step of a one-column file; for files that carry their own step it must agree within DT_RTOL.
    name : str, optional
        Record label; default the file stem.
    max_abs : float or None, m/s²
        Plausibility bound on every sample (default :data:`MAX_ABS_ACCELERATION` = 20 g); None disables it.
    """
    if format is not None and str(format).lower() not in FORMATS:
        raise ValueError(f"unknown record format {format!r}; expected one of {', '.join(FORMATS)}")
    if max_abs is not None:
        max_abs = float(max_abs)
        if not (max_abs > 0):  # NaN too
            raise ValueError(f"max_abs must be a positive bound in m/s^2 (or None), got {max_abs!r}")
    if dt is not None:
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"{path}: dt must be a positive finite time step in s, got {dt!r}")
    label, lines = read_lines(path)
    fmt = FORMATS[str(format).lower()] if format else detect_format(lines, pathlib.PurePath(label).suffix)
    return fmt.parse(label, lines, units=units, dt=dt, name=name, max_abs=max_abs)
