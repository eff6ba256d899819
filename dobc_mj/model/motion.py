"""The ground-motion record: :class:`GroundMotion` and the operations the simulation needs (scaling, resampling,
free-vibration tail, integration, baseline correction, evaluation at arbitrary times).

The ground acceleration ẍg(t) enters eq. (1) as ω1 = −ẍg with Bω = M·1. A :class:`GroundMotion` always holds
ẍg in m/s² on a uniform time grid starting at t = 0; between samples it is the piecewise-linear interpolant
(:meth:`GroundMotion.at`), and it is zero after the last sample. Files are read by
:mod:`dobc_mj.model.readers`; records are loaded by name, path or spec with
:func:`dobc_mj.model.ground_motion.load_record`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from dobc_mj.model import intensity
from dobc_mj.model.units import G

__all__ = ["G", "UNITS", "DT_RTOL", "MAX_SHIFT", "GRID_RTOL", "GroundMotion", "Kinematics", "canonical_unit"]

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

class Kinematics(NamedTuple):
    """Ground velocity and displacement on the grid of the record they come from.

    Attributes
    ----------
    velocity : (N,) ndarray, m/s
    displacement : (N,) ndarray, m
    """

    velocity: np.ndarray
    displacement: np.ndarray


def canonical_unit(value: str, where: str = "") -> str:
    """Canonical unit name (a key of :data:`UNITS`) for ``value`` (case, spaces and a trailing stop ignored:
    ``"M / S^2"``, ``"Gal"``, ``"cm/sec/sec"``); ``where`` prefixes the error."""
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
        units = canonical_unit(self.source_units, "source_units: ")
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
        if isinstance(t, (float, int)) and 0 <= t <= self.t[-1]:  # fast scalar path (simulation sub-steps)
            tk = self.t
            k = min(int(t / self.dt), tk.size - 2)
            k -= t < tk[k]  # t[k] is k*dt only to round-off
            k += t > tk[k + 1]
            w = (t - tk[k]) / (tk[k + 1] - tk[k])
            return float((1.0 - w) * self.acceleration[k] + w * self.acceleration[k + 1])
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

    def scaled_to_sa(self, period: float, sa_mps2: float, damping: float = intensity.DEFAULT_DAMPING) -> "GroundMotion":
        """The record scaled so that its pseudo-spectral acceleration Sa(``period``, ``damping``) is ``sa_mps2``
        m/s² (:func:`dobc_mj.model.intensity.spectral_acceleration`; Sa is linear in the amplitude)."""
        return self.scaled_to(intensity.ScaleTarget("sa", float(sa_mps2), float(period), float(damping)))

    def scaled_to(self, target, T1: float | None = None) -> "GroundMotion":
        """The record scaled to ``target``: a :class:`~dobc_mj.model.intensity.ScaleTarget` or its text
        (``"pga=0.3g"``, ``"sa:T1=0.4g"``, ``"sa:0.84=0.4g"``); ``T1`` (s) resolves ``sa:T1``."""
        if isinstance(target, str):
            target = intensity.ScaleTarget.parse(target)
        if target.value < 0 or not math.isfinite(target.value):
            raise ValueError(f"scale target must be a finite value >= 0, got {target.value!r}")
        factor = target.factor(self, T1)
        return self._derived(self.t, self.acceleration * factor, f"scaled by {factor!r} to {target.describe(T1)}")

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


