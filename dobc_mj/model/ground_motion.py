"""Earthquake ground motions: the records shipped with the package, file readers, and the operations the
simulation needs (scaling, resampling, free-vibration tail, integration, baseline correction, evaluation at
arbitrary times).

The ground acceleration ẍg(t) enters eq. (1) as ω1 = −ẍg with Bω = M·1. A :class:`GroundMotion` always holds
ẍg in m/s² on a uniform time grid starting at t = 0; between samples it is the piecewise-linear interpolant
(:meth:`GroundMotion.at`), and it is zero after the last sample.

Sampling of the shipped records
-------------------------------
Two of the shipped files have a time column that is not exactly uniform (see their headers): Northridge is
``linspace(0, 60, 3000)`` printed to 6 decimals (step 0.0200067 s, rounding jitter 5e-7 s) and Kobe has
steps between 0.019996 s and 0.020005 s. The readers accept a time column whose steps all lie within
:data:`DT_RTOL` (relative) of the median step and whose samples all lie within :data:`MAX_SHIFT`·h of
the exact grid k·h, h = (t_last − t_0)/(N − 1). Such a record is *regularised*, not resampled: every acceleration
sample is kept unchanged and placed at t_k = k·h, so the first and last times, the number of points and the
PGA are exactly those of the file. The largest time shift is written into ``provenance`` (Kobe: 5.4 ms,
0.27 h, so its PGA sits at 8.5197 s instead of the file's 8.520005 s; Northridge: 5e-7 s). This assumes the
samples were taken uniformly and the time column carries the error (the JMA Kobe record was sampled at
0.02 s); interpolating onto a grid instead would alter the sample values and lower the peaks. A time column
outside these tolerances is an error, not silently repaired.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.resources
import math
import os
import pathlib
import re
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from dobc_mj.model.units import G

__all__ = [
    "G",
    "UNITS",
    "DT_RTOL",
    "MAX_SHIFT",
    "GRID_RTOL",
    "RECORDS",
    "DEFAULT_RECORD",
    "GroundMotion",
    "Kinematics",
    "read_two_column",
    "read_one_column",
    "read_at2",
    "load_record",
    "list_records",
    "record_path",
]

#: Standard gravity, m/s² (the shipped files were converted from m/s² with this value).
#: Accepted source units and their factor to m/s².
UNITS = {"g": G, "m/s^2": 1.0, "cm/s^2": 0.01}
_UNIT_ALIASES = {
    "g": "g",
    "m/s^2": "m/s^2", "m/s2": "m/s^2", "m/s²": "m/s^2", "m/s/s": "m/s^2", "m/sec^2": "m/s^2",
    "m/sec2": "m/s^2", "m/sec/sec": "m/s^2",
    "cm/s^2": "cm/s^2", "cm/s2": "cm/s^2", "cm/s²": "cm/s^2", "cm/s/s": "cm/s^2", "cm/sec^2": "cm/s^2",
    "cm/sec2": "cm/s^2", "cm/sec/sec": "cm/s^2", "gal": "cm/s^2",
}  # fmt: skip

#: Largest relative deviation of one time step of a file from the median step (Kobe needs 2.5e-4).
DT_RTOL = 1e-3
#: Largest distance, in mean steps, of a file's time sample from the exact uniform grid (Kobe: 0.27).
MAX_SHIFT = 0.5
#: Largest distance, in steps, of ``GroundMotion.t`` from the exact grid k·dt (round-off only).
GRID_RTOL = 1e-6

#: Shipped record names → file in ``dobc_mj/model/records``.
RECORDS = {
    "elcentro": "elcentro_1940_ns.txt",
    "elcentro-benchmark": "elcentro_1940_ns_benchmark.txt",
    "hachinohe": "hachinohe_1968_ns.txt",
    "northridge": "northridge_1994_sylmar_ns.txt",
    "kobe": "kobe_1995_jma_ns.txt",
}
#: The record of the paper's simulations: El Centro 1940 N-S, 0.3188 g.
DEFAULT_RECORD = "elcentro"


class Kinematics(NamedTuple):
    """Ground velocity and displacement on the grid of the record they come from.

    Attributes
    ----------
    velocity : (N,) ndarray, m/s
    displacement : (N,) ndarray, m
    """

    velocity: np.ndarray
    displacement: np.ndarray


def _unit(value: str, where: str) -> str:
    """Canonical unit name (a key of :data:`UNITS`) for ``value``; ``where`` prefixes the error."""
    key = str(value).strip().rstrip(".,;").lower().replace(" ", "")
    if key not in _UNIT_ALIASES:
        raise ValueError(f"{where}unknown acceleration unit {value!r}; expected one of g, m/s^2, cm/s^2")
    return _UNIT_ALIASES[key]


@dataclass(frozen=True, eq=False)
class GroundMotion:
    """A ground-acceleration record on a uniform grid starting at 0.

    Parameters
    ----------
    t : (N,) array_like, s
        Sample times, N ≥ 2: t[0] = 0, increasing, t[k] = k·dt to within :data:`GRID_RTOL`·dt.
    acceleration : (N,) array_like, m/s²
        Ground acceleration ẍg at ``t``.
    name : str
        Short label (e.g. ``"elcentro"``).
    source_units : {"g", "m/s^2", "cm/s^2"}
        Unit the source file was written in (``acceleration`` is always m/s²).
    provenance : str
        Where the record comes from: the file header and every operation applied since.

    Notes
    -----
    Between samples the acceleration is the linear interpolant; after the last sample it is zero
    (:meth:`at`). Arrays are read-only; every operation returns a new record.
    """

    t: np.ndarray
    acceleration: np.ndarray
    name: str = "record"
    source_units: str = "m/s^2"
    provenance: str = ""

    def __post_init__(self):
        t = np.array(self.t, dtype=float)
        a = np.array(self.acceleration, dtype=float)
        if t.ndim != 1 or t.size < 2:
            raise ValueError(f"t must be a 1-D array of at least 2 times, got shape {t.shape}")
        if a.shape != t.shape:
            raise ValueError(f"acceleration must have shape {t.shape} like t, got {a.shape}")
        for label, x in (("t", t), ("acceleration", a)):
            bad = np.flatnonzero(~np.isfinite(x))
            if bad.size:
                raise ValueError(f"{label}[{bad[0]}] is not finite: {x[bad[0]]}")
        if t[0] != 0.0:
            raise ValueError(f"t must start at 0 s, got t[0] = {t[0]:.10g}")
        step = np.diff(t)
        bad = np.flatnonzero(step <= 0)
        if bad.size:
            k = bad[0] + 1
            raise ValueError(f"t must increase: t[{k}] = {t[k]:.10g} s after t[{k - 1}] = {t[k - 1]:.10g} s")
        h = t[-1] / (t.size - 1)
        shift = np.abs(t - np.arange(t.size) * h)
        k = int(np.argmax(shift))
        if shift[k] > GRID_RTOL * h:
            raise ValueError(
                f"t must be uniform: t[{k}] = {t[k]:.10g} s is {shift[k]:.3g} s from the grid k*dt with "
                f"dt = {h:.10g} s (tolerance {GRID_RTOL:g}*dt); read files with the readers of this module, "
                "which regularise slightly non-uniform time columns"
            )
        units = _unit(self.source_units, "source_units: ")
        for x in (t, a):
            x.setflags(write=False)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "acceleration", a)
        object.__setattr__(self, "source_units", units)
        object.__setattr__(self, "name", str(self.name))
        object.__setattr__(self, "provenance", str(self.provenance))

    @classmethod
    def from_dt(cls, acceleration, dt: float, **kwargs) -> "GroundMotion":
        """Record of samples ``acceleration`` (N,) m/s² taken every ``dt`` s from t = 0.

        ``kwargs`` are ``name``, ``source_units`` and ``provenance``.
        """
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive finite time step in s, got {dt!r}")
        a = np.asarray(acceleration, dtype=float)
        return cls(np.arange(a.size) * dt, a, **kwargs)

    # ---------------------------------------------------------------- properties
    @property
    def npts(self) -> int:
        """Number of samples N."""
        return self.t.size

    @property
    def dt(self) -> float:
        """Time step, s: t[-1] / (N − 1)."""
        return float(self.t[-1] / (self.t.size - 1))

    @property
    def duration(self) -> float:
        """Time of the last sample, s."""
        return float(self.t[-1])

    @property
    def pga(self) -> float:
        """Peak ground acceleration max |ẍg|, m/s²."""
        return float(np.max(np.abs(self.acceleration)))

    @property
    def pga_g(self) -> float:
        """Peak ground acceleration in g (:data:`G`)."""
        return self.pga / G

    @property
    def t_pga(self) -> float:
        """Time of the (first) peak |ẍg|, s."""
        return float(self.t[int(np.argmax(np.abs(self.acceleration)))])

    def __repr__(self) -> str:
        return (
            f"GroundMotion(name={self.name!r}, npts={self.npts}, dt={self.dt:.6g} s, "
            f"duration={self.duration:.6g} s, pga={self.pga_g:.4g} g at {self.t_pga:.6g} s)"
        )

    # ---------------------------------------------------------------- evaluation
    def at(self, t):
        """Piecewise-linear ground acceleration ẍg(t), m/s².

        Parameters
        ----------
        t : float or array_like, s
            Times ≥ 0. After the last sample the acceleration is 0.

        Returns
        -------
        float or ndarray, m/s²
            Same shape as ``t``.
        """
        tt = np.asarray(t, dtype=float)
        if np.any(np.isnan(tt)):
            raise ValueError(f"{self.name}: ground acceleration requested at a NaN time")
        if np.any(tt < 0):
            raise ValueError(f"{self.name}: ground acceleration requested before t = 0 (at {np.min(tt):.10g} s)")
        out = np.interp(tt, self.t, self.acceleration, right=0.0)
        return float(out) if out.ndim == 0 else out

    # ---------------------------------------------------------------- operations
    def _derived(self, t, a, note: str) -> "GroundMotion":
        prov = f"{self.provenance}\n{note}" if self.provenance else note
        return dataclasses.replace(self, t=t, acceleration=a, provenance=prov)

    def scaled(self, factor: float) -> "GroundMotion":
        """The record times ``factor`` (finite, may be negative)."""
        factor = float(factor)
        if not math.isfinite(factor):
            raise ValueError(f"scale factor must be finite, got {factor!r}")
        return self._derived(self.t, self.acceleration * factor, f"scaled by {factor!r}")

    def scaled_to_pga(self, pga_mps2: float) -> "GroundMotion":
        """The record scaled so that its PGA is ``pga_mps2`` m/s² (≥ 0)."""
        target = float(pga_mps2)
        if not (math.isfinite(target) and target >= 0):
            raise ValueError(f"target PGA must be a finite value >= 0 in m/s^2, got {target!r}")
        if self.pga == 0:
            raise ValueError(f"{self.name}: cannot scale an all-zero record to a PGA of {target} m/s^2")
        factor = target / self.pga
        return self._derived(
            self.t, self.acceleration * factor, f"scaled by {factor!r} to PGA {target!r} m/s^2"
        )

    def resampled(self, dt: float) -> "GroundMotion":
        """The piecewise-linear record sampled every ``dt`` s.

        The new grid is k·dt for k = 0 … floor(duration/dt). When ``duration`` is a multiple of ``dt``
        (to 1e-9 relative) the end time is kept exactly; otherwise the record ends at the last grid point
        before ``duration`` (shorter by less than ``dt``) and ``provenance`` says so. Refining by an integer
        factor is exact (the interpolant is unchanged); coarsening drops the samples in between.
        """
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"resampling step must be a positive finite time in s, got {dt!r}")
        T = self.duration
        n = int(math.floor(T / dt + 1e-9))
        if n < 1:
            raise ValueError(f"resampling step {dt} s is longer than the record ({T} s)")
        t = np.arange(n + 1) * dt
        note = f"resampled to dt = {dt!r} s by linear interpolation"
        if abs(n * dt - T) <= 1e-9 * dt:
            t[-1] = T
        else:
            note += f"; ends at {t[-1]:.10g} s instead of {T!r} s (not a multiple of dt)"
        return self._derived(t, self.at(t), note)

    def truncated(self, duration: float) -> "GroundMotion":
        """The first ``duration`` s of the record (the samples with t ≤ duration; unchanged if longer)."""
        duration = float(duration)
        if not (math.isfinite(duration) and duration > 0):
            raise ValueError(f"truncation duration must be a positive finite time in s, got {duration!r}")
        n = int(math.floor(duration / self.dt + 1e-9))
        if n >= self.npts - 1:
            return self
        if n < 1:
            raise ValueError(f"truncation to {duration} s keeps fewer than 2 samples (dt = {self.dt} s)")
        return self._derived(self.t[: n + 1], self.acceleration[: n + 1], f"truncated to {self.t[n]:.10g} s")

    def with_tail(self, seconds: float) -> "GroundMotion":
        """The record followed by ceil(seconds/dt) zero samples (a free-vibration tail).

        The interpolated acceleration goes linearly from the last sample to 0 over the first added step.
        """
        seconds = float(seconds)
        if not (math.isfinite(seconds) and seconds >= 0):
            raise ValueError(f"tail length must be a finite time >= 0 in s, got {seconds!r}")
        h = self.dt
        m = int(math.ceil(seconds / h - 1e-9))
        if m == 0:
            return self
        t = np.concatenate([self.t, self.t[-1] + np.arange(1, m + 1) * h])
        a = np.concatenate([self.acceleration, np.zeros(m)])
        return self._derived(t, a, f"{m} zero samples ({m * h:.10g} s) appended")

    # ---------------------------------------------------------------- integration
    def _integrate_exact(self) -> Kinematics:
        """Exact velocity and displacement of the piecewise-linear acceleration, from rest at the origin."""
        a, h = self.acceleration, np.diff(self.t)
        v = np.concatenate([[0.0], np.cumsum(h * (a[:-1] + a[1:]) / 2)])
        x = np.concatenate([[0.0], np.cumsum(h * v[:-1] + h**2 * (2 * a[:-1] + a[1:]) / 6)])
        return Kinematics(v, x)

    def baseline_corrected(self, order: int | str = "endpoint") -> "GroundMotion":
        """The record with a polynomial baseline removed.

        ``"endpoint"`` (default): subtract the straight line c0 + c1·t from the acceleration, with c0, c1
        chosen so that the ground ends at rest where it started (v(T) = 0 and x(T) = 0, exactly for the
        piecewise-linear record). It is the smallest polynomial change that returns the moving base to its
        origin, and it does not depend on the shape of the velocity record (the least-squares fits below
        can leave a record worse than they found it: Hachinohe ends at 0.30 m/s after the quadratic fit).

        The ground velocity v (from rest, trapezoid rule) is fitted by least squares with
        p(t) = Σ_{j=1..order} c_j t^j (no constant term, since v(0) = 0), and p'(t) is subtracted from the
        acceleration: ẍg,c = ẍg − p'. For ``order`` ≤ 2 the correction is linear in t, so the corrected
        velocity is exactly v − p, the least-squares residual (orthogonal to t, …, t^order).

        Parameters
        ----------
        order : "endpoint" or int or {"linear", "quadratic"}
            ``"endpoint"``, or the degree of a least-squares velocity polynomial: 1 ("linear", a constant
            acceleration offset) or 2 ("quadratic", an offset and a linear trend), or 3.
        """
        if order == "endpoint":
            return self._endpoint_corrected()
        order = {"linear": 1, "quadratic": 2}.get(order, order)
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 1 <= order <= 3:
            raise ValueError(f"baseline order must be 1 ('linear'), 2 ('quadratic') or 3, got {order!r}")
        if self.npts < order + 1:
            raise ValueError(
                f"{self.name}: a baseline of order {order} needs at least {order + 1} samples, got {self.npts}"
            )
        v = self._integrate_exact().velocity
        T = self.duration
        tau = self.t / T  # fit in τ = t/T for conditioning
        j = np.arange(1, order + 1)
        c, *_ = np.linalg.lstsq(tau[:, None] ** j, v, rcond=None)
        correction = (tau[:, None] ** (j - 1)) @ (j * c) / T
        coef = ", ".join(f"{cj / T**jj:.6g}" for jj, cj in zip(j, c))
        note = (
            f"baseline-corrected: velocity fit sum_j c_j t^j (j = 1..{order}), c = [{coef}] (SI), "
            "its derivative subtracted from the acceleration"
        )
        return self._derived(self.t, self.acceleration - correction, note)

    def _endpoint_corrected(self) -> "GroundMotion":
        if self.npts < 3:
            raise ValueError(f"{self.name}: an endpoint baseline needs at least 3 samples, got {self.npts}")
        k = self._integrate_exact()
        T = self.duration
        A = np.array([[T, T**2 / 2], [T**2 / 2, T**3 / 6]])
        c0, c1 = np.linalg.solve(A, [k.velocity[-1], k.displacement[-1]])
        note = (
            f"baseline-corrected (endpoint): {c0:.6g} + {c1:.6g}·t m/s^2 subtracted so the ground ends at rest "
            "at its origin"
        )
        return self._derived(self.t, self.acceleration - (c0 + c1 * self.t), note)

    def integrate(self, baseline: str | None = "endpoint") -> Kinematics:
        """Ground velocity and displacement, from rest at the origin, on the record's grid.

        Exact for the piecewise-linear acceleration: v_{k+1} = v_k + h (a_k + a_{k+1})/2 and
        x_{k+1} = x_k + h v_k + h² (2 a_k + a_{k+1})/6.

        Parameters
        ----------
        baseline : {"endpoint", "quadratic", "linear", None}
            Integrate :meth:`baseline_corrected` of that kind first (default "endpoint"); ``None``
            integrates the record as it is. To simulate with the same acceleration that was integrated,
            drive the simulation with ``baseline_corrected(...)``.

        Returns
        -------
        Kinematics
            ``velocity`` (N,) m/s and ``displacement`` (N,) m.
        """
        if baseline is None:
            return self._integrate_exact()
        if baseline not in ("endpoint", "linear", "quadratic"):
            raise ValueError(f"baseline must be 'endpoint', 'quadratic', 'linear' or None, got {baseline!r}")
        return self.baseline_corrected(baseline)._integrate_exact()


# -------------------------------------------------------------------- readers
def _lines(source) -> tuple[str, list[str]]:
    """(label for messages, lines) of a text file."""
    if isinstance(source, (str, os.PathLike)):
        source = pathlib.Path(source)
    label = str(source)
    raw = source.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw.count(b"\n", 0, e.start) + 1
        raise ValueError(f"{label}, line {line}: not UTF-8 text ({e.reason})") from None
    return label, text.splitlines()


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


_HEADER_UNIT = re.compile(r"acceleration\s+(?:in\s+units\s+of|in)\s+([^\s;,()]+)", re.IGNORECASE)
_HEADER_TIME_UNIT = re.compile(r"\btime\s+in\s+([^\s;,()]+)", re.IGNORECASE)


def _table(label: str, lines: list[str], what: tuple[str, ...]):
    """Parse whitespace/comma separated columns; '#' starts a comment.

    Returns (header lines, values (n, ncol), 1-based line numbers (n,)).
    """
    header, rows, linenos = [], [], []
    ncol = len(what)
    for i, line in enumerate(lines, start=1):
        body, hash_, comment = line.partition("#")
        body = body.strip().strip(",")
        if hash_ and not body and not rows:
            header.append((i, comment.strip()))
        if not body:
            continue
        tokens = re.split(r"[,\s]+", body)
        if len(tokens) != ncol:
            raise ValueError(
                f"{label}, line {i}: expected {ncol} column{'s' if ncol > 1 else ''} "
                f"({', '.join(what)}), found {len(tokens)}: {line.strip()!r}"
            )
        rows.append([_number(tok, label, i, w) for tok, w in zip(tokens, what)])
        linenos.append(i)
    if not rows:
        what_is_there = "is empty" if not lines else "has only comments or blank lines"
        raise ValueError(f"{label}, line {len(lines) + 1}: no data (the file {what_is_there})")
    if len(rows) < 2:
        raise ValueError(f"{label}, line {linenos[0]}: a record needs at least 2 samples, found 1")
    return header, np.array(rows, dtype=float), np.array(linenos)


def _header_units(label: str, header, units: str | None) -> str:
    """Resolve the unit declared in a '#' header (``acceleration in g``) against the ``units`` argument."""
    given = None if units is None else _unit(units, f"{label}: units argument: ")
    declared = None
    for lineno, text in header:
        m = _HEADER_TIME_UNIT.search(text)
        if m and m.group(1).lower() not in ("s", "sec", "seconds"):
            raise ValueError(f"{label}, line {lineno}: time unit {m.group(1)!r} declared; only seconds are supported")
        m = _HEADER_UNIT.search(text)
        if m:
            declared = _unit(m.group(1), f"{label}, line {lineno}: ")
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
            "pass units='g', 'm/s^2' or 'cm/s^2'"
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


def _provenance(label: str, header, *notes: str) -> str:
    lines = [text for _, text in header] + [f"file: {label}"] + [n for n in notes if n]
    return "\n".join(lines)


def _stem(source) -> str:
    return pathlib.PurePath(str(getattr(source, "name", source))).stem


def read_two_column(path, units: str | None = None, *, name: str | None = None) -> GroundMotion:
    """Read a text file of two columns: time (s) and acceleration.

    Blank lines are skipped and ``#`` starts a comment; the comment lines before the data are the header.
    Columns are separated by spaces, tabs or commas. The time column must start at 0 and be uniform within
    :data:`DT_RTOL` / :data:`MAX_SHIFT` (it is then regularised, see the module docstring).

    Parameters
    ----------
    path : str or path-like
    units : {"g", "m/s^2", "cm/s^2"}, optional
        Unit of the acceleration column. Required unless the header declares it ("acceleration in g");
        if both are given they must agree.
    name : str, optional
        Record label; default the file stem.

    Raises
    ------
    ValueError
        Naming the file and line: empty file, non-numeric or non-finite value, wrong column count,
        non-increasing or non-uniform time, unknown or missing unit.
    """
    label, lines = _lines(path)
    header, data, linenos = _table(label, lines, ("time", "acceleration"))
    source_units = _header_units(label, header, units)
    t, note = _regular_time(label, data[:, 0], linenos)
    return GroundMotion(
        t, data[:, 1] * UNITS[source_units], name or _stem(path), source_units, _provenance(label, header, note)
    )


def read_one_column(path, dt: float, units: str | None = None, *, name: str | None = None) -> GroundMotion:
    """Read a text file of one acceleration value per line, sampled every ``dt`` s from t = 0.

    Same conventions and errors as :func:`read_two_column`.
    """
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"{path}: dt must be a positive finite time step in s, got {dt!r}")
    label, lines = _lines(path)
    header, data, _ = _table(label, lines, ("acceleration",))
    source_units = _header_units(label, header, units)
    return GroundMotion.from_dt(
        data[:, 0] * UNITS[source_units],
        dt,
        name=name or _stem(path),
        source_units=source_units,
        provenance=_provenance(label, header, f"sampled every {dt!r} s (given)"),
    )


_AT2_UNITS = re.compile(r"UNITS\s+OF\s+(\S+)", re.IGNORECASE)
_AT2_NPTS_NEW = re.compile(r"NPTS\s*=\s*(\S+?)\s*,?\s+DT\s*=\s*(\S+?)\s*(?:SEC|S)?\s*$", re.IGNORECASE)
_AT2_NPTS_OLD = re.compile(r"^\s*(\S+)\s+(\S+)\s+NPTS\s*,\s*DT\b", re.IGNORECASE)


def _fortran_tokens(line: str) -> list[str]:
    """Whitespace-separated tokens; fixed-width fields that touch ("1.0E-01-2.0E-01") are split before a
    sign that follows a digit or point, and the Fortran exponent letter D becomes E."""
    out = []
    for tok in line.split():
        out.extend(re.split(r"(?<=[\d.])(?=[-+])", re.sub(r"(?<=[\d.])[Dd](?=[-+]?\d)", "E", tok)))
    return out


def read_at2(path, units: str | None = None, *, name: str | None = None) -> GroundMotion:
    """Read a PEER NGA ``.AT2`` acceleration file.

    Layout: line 1 title, line 2 date/component, line 3 units ("ACCELERATION TIME SERIES IN UNITS OF G"),
    line 4 "NPTS=  5590, DT=   .0050 SEC" (or the older "5590  .0050  NPTS, DT"), then the NPTS values,
    several per line (fixed-width fields that touch, e.g. "-.1E-01-.2E-01", are split), sampled every DT s
    from t = 0.

    Parameters
    ----------
    path : str or path-like
    units : {"g", "m/s^2", "cm/s^2"}, optional
        Must agree with line 3 when given.
    name : str, optional
        Record label; default the file stem.

    Raises
    ------
    ValueError
        Naming the file and line: missing header line, not an acceleration file, unknown unit,
        unreadable NPTS/DT, non-numeric or non-finite value, number of values different from NPTS.
    """
    label, lines = _lines(path)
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
    declared = _unit(m.group(1), f"{label}, line 3: ")
    if units is not None and _unit(units, f"{label}: units argument: ") != declared:
        raise ValueError(f"{label}, line 3: file declares acceleration in {declared}, but units={units!r} was passed")
    m = _AT2_NPTS_NEW.search(lines[3]) or _AT2_NPTS_OLD.search(lines[3])
    if not m:
        raise ValueError(
            f"{label}, line 4: expected 'NPTS= <n>, DT= <dt> SEC' or '<n> <dt> NPTS, DT', got {lines[3].strip()!r}"
        )
    try:
        npts = int(m.group(1))
    except ValueError:
        raise ValueError(f"{label}, line 4: NPTS {m.group(1)!r} is not an integer") from None
    dt = _number(m.group(2).replace("D", "E").replace("d", "e"), label, 4, "DT")
    if npts < 2 or dt <= 0:
        raise ValueError(f"{label}, line 4: need NPTS >= 2 and DT > 0, got NPTS={npts}, DT={dt!r}")
    values = []
    for i, line in enumerate(lines[4:], start=5):
        for tok in _fortran_tokens(line):
            if len(values) == npts:
                raise ValueError(
                    f"{label}, line {i}: more values than NPTS = {npts} (value {npts + 1} is {tok!r})"
                )
            values.append(_number(tok, label, i, "acceleration"))
    if len(values) != npts:
        raise ValueError(
            f"{label}, line {len(lines)}: the file ends after {len(values)} values but line 4 says NPTS = {npts}"
        )
    return GroundMotion.from_dt(
        np.array(values) * UNITS[declared],
        dt,
        name=name or _stem(path),
        source_units=declared,
        provenance="\n".join([ln.strip() for ln in lines[:4]] + [f"file: {label}"]),
    )


# -------------------------------------------------------------------- shipped records
def record_path(name: str):
    """Location (an ``importlib.resources`` Traversable) of the shipped record ``name``."""
    key = _record_key(name)
    if key is None:
        raise ValueError(f"unknown record {name!r}; shipped records: {', '.join(RECORDS)}")
    return importlib.resources.files("dobc_mj.model") / "records" / RECORDS[key]


def _record_key(name) -> str | None:
    if not isinstance(name, str):
        return None
    key = name.strip().lower().replace("_", "-")
    if key in RECORDS:
        return key
    for k, f in RECORDS.items():  # also accept the file name or its stem
        if name.strip() in (f, f.removesuffix(".txt")):
            return k
    return None


@functools.lru_cache(maxsize=None)
def _shipped(key: str, units: str | None) -> GroundMotion:
    return read_two_column(importlib.resources.files("dobc_mj.model") / "records" / RECORDS[key], units, name=key)


def load_record(name_or_path=DEFAULT_RECORD, units: str | None = None, dt: float | None = None) -> GroundMotion:
    """Load a shipped record by name or a record file by path.

    Parameters
    ----------
    name_or_path : str or path-like
        A name of :data:`RECORDS` (default ``"elcentro"``, the paper's El Centro 1940 N-S) or a file:
        ``.AT2`` → :func:`read_at2`; any other extension is text, two columns (time, acceleration) or,
        when ``dt`` is given and the data have one column, :func:`read_one_column`.
    units : {"g", "m/s^2", "cm/s^2"}, optional
        Acceleration unit when the file does not declare it; must agree with the file when it does.
    dt : float, optional
        Time step, s, for one-column files. For files with a time column (and AT2 files) it must agree
        with the file's step within :data:`DT_RTOL`.

    Returns
    -------
    GroundMotion
    """
    key = _record_key(name_or_path)
    if key is not None:
        motion = _shipped(key, None if units is None else _unit(units, f"{name_or_path}: units argument: "))
    else:
        path = pathlib.Path(name_or_path)
        if not path.is_file():
            raise ValueError(
                f"unknown record {str(name_or_path)!r}: not a shipped record ({', '.join(RECORDS)}) "
                "and no such file"
            )
        if path.suffix.lower() == ".at2":
            motion = read_at2(path, units)
        else:
            ncol, lineno = _first_data_columns(path)
            if ncol == 1 and dt is None:
                raise ValueError(f"{path}, line {lineno}: one column of data: pass dt= (s) for a one-column record")
            if ncol == 1:
                return read_one_column(path, dt, units)
            motion = read_two_column(path, units)
    if dt is not None and not abs(motion.dt - float(dt)) <= DT_RTOL * float(dt):
        raise ValueError(f"{name_or_path}: dt={dt!r} s was passed but the file is sampled every {motion.dt!r} s")
    return motion


def _first_data_columns(path) -> tuple[int, int]:
    """(number of columns, line number) of the first data line; (0, 0) when there is none."""
    _, lines = _lines(path)
    for i, line in enumerate(lines, start=1):
        body = line.partition("#")[0].strip().strip(",")
        if body:
            return len(re.split(r"[,\s]+", body)), i
    return 0, 0


def _header_fields(provenance: str) -> list[str]:
    header = provenance.split("\nfile: ")[0]
    return [f.strip() for f in header.replace("\n", ";").split(";") if f.strip()]


def list_records() -> list[dict]:
    """The shipped records and their numbers.

    Returns
    -------
    list of dict
        One per record, keys: ``name``, ``file``, ``title`` (first header field), ``npts``, ``dt`` (s),
        ``duration`` (s), ``pga_g``, ``t_pga`` (s), ``units`` (of the file), ``source`` (from the header).
    """
    out = []
    for key, file in RECORDS.items():
        m = load_record(key)
        fields = _header_fields(m.provenance)
        source = next((f for f in fields if f.lower().startswith("source")), "")
        source = re.sub(r"^source\s*:?\s*", "", source, flags=re.IGNORECASE)
        out.append(
            dict(
                name=key, file=file, title=fields[0] if fields else "", npts=m.npts, dt=m.dt,
                duration=m.duration, pga_g=m.pga_g, t_pga=m.t_pga, units=m.source_units, source=source,
            )
        )  # fmt: skip
    return out
