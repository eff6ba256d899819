"""Earthquake ground motions: the records shipped with the package, and one entry point, :func:`load_record`,
for a shipped name, a file of any supported database format (:mod:`dobc_mj.model.readers`) or a generator
spec such as ``kt:seed=3,pga=0.3g,duration=20`` (:mod:`dobc_mj.model.stochastic`).

:class:`GroundMotion` and its operations live in :mod:`dobc_mj.model.motion`, the readers in
:mod:`dobc_mj.model.readers`, the intensity measures in :mod:`dobc_mj.model.intensity`; this module re-exports
the public names, so ``from dobc_mj.model.ground_motion import GroundMotion, load_record, read_at2`` works.
"""

from __future__ import annotations

import functools
import importlib.resources
import os
import pathlib
import re

from dobc_mj.model import stochastic
from dobc_mj.model.intensity import ScaleTarget
from dobc_mj.model.motion import (
    DT_RTOL,
    GRID_RTOL,
    MAX_SHIFT,
    UNITS,
    GroundMotion,
    Kinematics,
    canonical_unit,
)
from dobc_mj.model.readers import (
    FORMATS,
    MAX_ABS_ACCELERATION,
    RecordFormat,
    detect_format,
    read_at2,
    read_cosmos,
    read_csv,
    read_esm,
    read_knet,
    read_one_column,
    read_record,
    read_two_column,
    register_format,
)
from dobc_mj.model.units import G

__all__ = [
    "G", "UNITS", "DT_RTOL", "MAX_SHIFT", "GRID_RTOL", "MAX_ABS_ACCELERATION", "RECORDS", "DEFAULT_RECORD",
    "GroundMotion", "Kinematics", "canonical_unit", "ScaleTarget", "FORMATS", "RecordFormat", "register_format",
    "detect_format", "read_record", "read_two_column", "read_one_column", "read_at2", "read_cosmos", "read_knet",
    "read_esm", "read_csv", "load_record", "list_records", "record_path", "is_generator_spec",
]  # fmt: skip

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


def is_generator_spec(text) -> bool:
    """True for a generator spec ``<generator>:key=value,...`` (e.g. ``kt:seed=3,pga=0.3g``)."""
    return isinstance(text, str) and bool(re.match(r"^\s*[A-Za-z][\w-]*\s*:", text)) and (
        text.split(":", 1)[0].strip().lower() in stochastic.GENERATORS
    )


def load_record(name_or_path=DEFAULT_RECORD, units: str | None = None, dt: float | None = None, *,
                format: str | None = None, max_abs: float | None = MAX_ABS_ACCELERATION) -> GroundMotion:  # fmt: skip
    """Load a shipped record by name, a record file by path, or a generated motion by spec.

    Parameters
    ----------
    name_or_path : str or path-like
        A name of :data:`RECORDS` (default ``"elcentro"``, the paper's El Centro 1940 N-S); a generator spec
        ``kt:seed=3,pga=0.3g,duration=20`` (:func:`dobc_mj.model.stochastic.from_spec`); or a file of any
        format of :data:`FORMATS` (PEER AT2, COSMOS V2, K-NET/KiK-net, ESM/ITACA, CSV, text columns), detected
        from its content.
    units : {"g", "m/s^2", "cm/s^2"}, optional
        Acceleration unit when the file does not declare it; must agree with the file when it does.
    dt : float, optional
        Time step, s, for one-column files. For files with their own step it must agree within
        :data:`DT_RTOL`.
    format : str, optional
        Force a reader (a key of :data:`FORMATS`) instead of detecting it.
    max_abs : float or None, m/s²
        Plausibility bound on every sample of a file (default 20 g); None disables it.

    Returns
    -------
    GroundMotion
    """
    if isinstance(name_or_path, GroundMotion):
        return name_or_path
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise TypeError(
            f"load_record: name_or_path must be a shipped name, a generator spec or a file path, got "
            f"{type(name_or_path).__name__} {name_or_path!r}"
        )
    key = _record_key(name_or_path)
    if key is not None:
        motion = _shipped(key, None if units is None else canonical_unit(units, f"{name_or_path}: units argument: "))
        if dt is not None and not abs(motion.dt - float(dt)) <= DT_RTOL * float(dt):
            raise ValueError(f"{name_or_path}: dt={dt!r} s was passed but the file is sampled every {motion.dt!r} s")
        return motion
    path = pathlib.Path(name_or_path)
    text = str(name_or_path)
    if "?" in text and not path.exists():  # "FILE?dt=0.01&units=g&format=text&max_accel=30&scale_to=pga=0.3g"
        return _load_with_options(text, units=units, dt=dt, format=format, max_abs=max_abs)
    if is_generator_spec(name_or_path):
        return stochastic.from_spec(text)
    if not path.exists() and not path.is_symlink():
        raise ValueError(
            f"unknown record {str(name_or_path)!r}: not a shipped record ({', '.join(RECORDS)}), not a generator "
            f"spec ({', '.join(g + ':...' for g in stochastic.GENERATORS)}) and no such file"
        )
    return read_record(path, format=format, units=units, dt=dt, max_abs=max_abs)


_QUERY_KEYS = ("dt", "units", "format", "max_accel", "scale_to")


def _load_with_options(text: str, **given) -> GroundMotion:
    """A record given as ``NAME_OR_PATH?key=value&...`` (keys :data:`_QUERY_KEYS`): how the command line passes
    ``--dt``, ``--units``, ``--format``, ``--max-accel`` (g) and ``--scale-to`` (with a numeric period) along
    with a record name to every worker."""
    base, _, query = text.rpartition("?")
    opts: dict = {}
    for item in filter(None, query.split("&")):
        key, eq, value = item.partition("=")
        key = key.strip().lower().replace("-", "_")
        if not eq or key not in _QUERY_KEYS:
            raise ValueError(f"record {text!r}: {item!r} is not one of {', '.join(k + '=...' for k in _QUERY_KEYS)}")
        opts[key] = value.strip()
    kwargs = dict(given)
    for key, arg, conv in (("dt", "dt", float), ("units", "units", str), ("format", "format", str)):
        if key in opts:
            if given[arg] is not None and str(given[arg]) != opts[key]:
                raise ValueError(f"record {text!r}: {key}={opts[key]} conflicts with {arg}={given[arg]!r}")
            try:
                kwargs[arg] = conv(opts[key])
            except ValueError:
                raise ValueError(f"record {text!r}: {key}={opts[key]!r} is not a number") from None
    if "max_accel" in opts:
        try:
            kwargs["max_abs"] = float(opts["max_accel"]) * G
        except ValueError:
            raise ValueError(f"record {text!r}: max_accel={opts['max_accel']!r} is not a number of g") from None
    motion = load_record(base, **kwargs)
    if "scale_to" in opts:
        motion = motion.scaled_to(opts["scale_to"])
    return motion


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
