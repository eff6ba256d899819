"""Intensity measures of a ground motion: PGA, PGV, PGD, Arias intensity, significant duration D5–95 and the
damped pseudo-acceleration response spectrum Sa(T); and scaling targets (``pga=0.3g``, ``sa:T1=0.4g``).

Every measure is computed for the record as :class:`~dobc_mj.model.motion.GroundMotion` defines it: the
piecewise-linear interpolant of the samples, zero after the last one. The integrals are therefore exact
(no quadrature error) and the oscillator response is the exact solution of

    ü + 2ζω u̇ + ω² u = −ẍg(t),   u(0) = u̇(0) = 0,   ω = 2π/T,

advanced over each step with the matrix exponential of the first-order-hold discretisation (the
Nigam–Jennings 1969 scheme, exact for a piecewise-linear input). Sa(T) = ω² max_t |u(t)| is the maximum of
the continuous response: the response is sampled with at least ``points_per_period`` (default 20) points per
period (the input refined by linear interpolation, which leaves it unchanged), each sampled peak within 2 % of
the largest is re-integrated 64 times finer, and after the record the free vibration's peak is taken in
closed form (its first extremum is its largest).

Why not a library: ``pyrotd`` (Kottke) computes the oscillator response in the frequency domain (FFT of a
zero-padded record), so its spectrum depends on the padding and is not exact for the record as the
simulation sees it; ``eqsig`` (Millen) has a Nigam–Jennings spectrum but ships as a source distribution only
and brings its own record class. Both would give a second, equivalent implementation of 60 lines. The
implementation here is verified against closed forms (a harmonic steady state, a step's peak 2·a/ω²) and
against the project's independent exact solver (``dobc_mj.physics.reference``) in the tests. Motions are
duck-typed (``.acceleration``, ``.dt``, ``.integrate``): this module does not import the record class.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from dobc_mj.model.units import G

__all__ = [
    "DEFAULT_DAMPING",
    "SPECTRUM_PERIODS",
    "pga",
    "pgv",
    "pgd",
    "arias_intensity",
    "husid",
    "significant_duration",
    "spectral_acceleration",
    "ResponseSpectrum",
    "response_spectrum",
    "measures",
    "ScaleTarget",
]

#: Damping ratio of the response spectrum (5 %, the usual engineering convention).
DEFAULT_DAMPING = 0.05
#: Periods (s) of :func:`measures`: the usual tabulated ones, 0.05–5 s.
SPECTRUM_PERIODS = (0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0)


def pga(motion) -> float:
    """Peak ground acceleration max |ẍg|, m/s²."""
    return float(np.max(np.abs(motion.acceleration)))


def pgv(motion, baseline: str | None = None) -> float:
    """Peak ground velocity, m/s, of the exact integral of the record from rest (``baseline`` as in
    ``GroundMotion.integrate``: None integrates the record as given, the usual choice for processed records)."""
    return float(np.max(np.abs(motion.integrate(baseline).velocity)))


def pgd(motion, baseline: str | None = None) -> float:
    """Peak ground displacement, m, of the exact double integral from rest (see :func:`pgv`)."""
    return float(np.max(np.abs(motion.integrate(baseline).displacement)))


def _cumulative_square(a: np.ndarray, h: float) -> np.ndarray:
    """∫0^t_k ẍg² dt at every sample, exact for the piecewise-linear record, m²/s³."""
    return np.concatenate([[0.0], np.cumsum(h * (a[:-1] ** 2 + a[:-1] * a[1:] + a[1:] ** 2) / 3)])


def arias_intensity(motion) -> float:
    """Arias intensity Ia = π/(2g) ∫ ẍg² dt, m/s (Arias 1970)."""
    a = np.asarray(motion.acceleration, float)
    return float(math.pi / (2 * G) * _cumulative_square(a, motion.dt)[-1])


def husid(motion) -> np.ndarray:
    """Normalised cumulative Arias intensity (Husid plot) at every sample, 0 … 1."""
    a = np.asarray(motion.acceleration, float)
    c = _cumulative_square(a, motion.dt)
    if c[-1] == 0:
        raise ValueError("the Husid function of an all-zero record is undefined")
    return c / c[-1]


def _crossing(a, h, c, level) -> float:
    """Exact time at which the cumulative ∫ẍg² (cubic within a step) reaches ``level``."""
    k = int(np.searchsorted(c, level))  # c[k-1] < level <= c[k]
    if k == 0:
        return 0.0
    a0, a1 = a[k - 1], a[k]
    d = a1 - a0

    def f(s):
        return c[k - 1] + a0 * a0 * s + a0 * d * s * s / h + d * d * s**3 / (3 * h * h) - level

    import scipy.optimize  # here, not at import: scipy.optimize/signal cost ~1.5 s to import

    s = scipy.optimize.brentq(f, 0.0, h, xtol=1e-14 * max(h, 1.0)) if f(h) > 0 else h
    return (k - 1) * h + s


def significant_duration(motion, start: float = 0.05, end: float = 0.95) -> float:
    """Significant duration, s: the time between ``start`` and ``end`` fractions of the Arias intensity
    (D5–95 by default; Trifunac & Brady 1975), with the crossing times solved exactly."""
    if not 0 <= start < end <= 1:
        raise ValueError(f"need 0 <= start < end <= 1, got start={start}, end={end}")
    a = np.asarray(motion.acceleration, float)
    h = motion.dt
    c = _cumulative_square(a, h)
    if c[-1] == 0:
        raise ValueError("the significant duration of an all-zero record is undefined")
    return _crossing(a, h, c, end * c[-1]) - _crossing(a, h, c, start * c[-1])


def _foh_matrices(omega: float, zeta: float, h: float):
    """Φ, Γ0, Γ1 of x_{k+1} = Φ x_k + Γ0 a_k + Γ1 a_{k+1}, x = [u, u̇], exact for a linear a over h.

    Closed form: Φ is the damped free response over h; for a = a0 + r t the particular solution is
    x_p(t) = [−(a0 + r t)/ω² + 2ζω r/ω⁴, −r/ω²], so x(h) = Φ (x0 − x_p(0)) + x_p(h) (Nigam & Jennings 1969).
    """
    sigma, wd = zeta * omega, omega * math.sqrt(1 - zeta * zeta)
    e, c, s = math.exp(-sigma * h), math.cos(wd * h), math.sin(wd * h)
    Phi = e * np.array([[c + sigma / wd * s, s / wd], [-(omega**2) / wd * s, c - sigma / wd * s]])
    w2, k = omega * omega, 2 * sigma / omega**4 / h
    G0 = -Phi @ np.array([-1 / w2 - k, 1 / (h * w2)]) + np.array([-k, 1 / (h * w2)])
    G1 = -Phi @ np.array([k, -1 / (h * w2)]) + np.array([-1 / w2 + k, -1 / (h * w2)])
    return Phi, G0, G1


def _free_peak(u0: float, v0: float, omega: float, zeta: float) -> float:
    """max_{t>=0} |u(t)| of the free vibration from (u0, v0): |u0| or the first extremum, whichever is larger."""
    if zeta >= 1:
        return abs(u0)  # not used for spectra (ζ < 1); an overdamped free response peaks once, bounded here
    sigma, wd = zeta * omega, omega * math.sqrt(1 - zeta * zeta)
    theta = math.atan2(v0 * wd, sigma * v0 + omega * omega * u0) % math.pi
    t1 = theta / wd if theta > 0 else math.pi / wd
    B = (v0 + sigma * u0) / wd
    u1 = math.exp(-sigma * t1) * (u0 * math.cos(wd * t1) + B * math.sin(wd * t1))
    return max(abs(u0), abs(u1))


def _peak_displacement(a: np.ndarray, dt: float, period: float, zeta: float, points_per_period: int,
                       free_vibration: bool) -> float:  # fmt: skip
    omega = 2 * math.pi / period
    m = max(1, math.ceil(points_per_period * dt / period))
    h = dt / m
    if m > 1:  # exact refinement of the piecewise-linear input
        a = np.interp(np.arange((a.size - 1) * m + 1) * h, np.arange(a.size) * dt, a)
    Phi, G0, G1 = _foh_matrices(omega, zeta, h)
    b = np.array([G1[0], G0[0] - Phi[1, 1] * G1[0] + Phi[0, 1] * G1[1], -Phi[1, 1] * G0[0] + Phi[0, 1] * G0[1]])
    den = np.array([1.0, -np.trace(Phi), np.linalg.det(Phi)])
    u = np.empty(a.size)
    u[0] = 0.0
    x1 = G0 * a[0] + G1 * a[1]
    u[1] = x1[0]
    if a.size > 2:
        import scipy.signal

        zi = scipy.signal.lfiltic(b, den, y=[u[1], u[0]], x=[a[1], a[0]])
        u[2:], _ = scipy.signal.lfilter(b, den, a[2:], zi=zi)
    peak = _refined_peak(u, a, h, Phi, G0, G1, omega, zeta)
    if free_vibration:
        x_end = _state(u, a, a.size - 1, Phi, G0, G1)
        peak = max(peak, _free_peak(float(x_end[0]), float(x_end[1]), omega, zeta))
    return peak


def _state(u, a, k, Phi, G0, G1) -> np.ndarray:
    """[u_k, u̇_k] from the displacements: u̇_{k−1} solves the first row of the step k−1 → k."""
    if k == 0:
        return np.zeros(2)
    v_prev = 0.0 if k == 1 else (u[k] - Phi[0, 0] * u[k - 1] - G0[0] * a[k - 1] - G1[0] * a[k]) / Phi[0, 1]
    return Phi @ np.array([u[k - 1], v_prev]) + G0 * a[k - 1] + G1 * a[k]


_SUB = 64  # sub-steps per step when a peak is refined


def _refined_peak(u, a, h, Phi, G0, G1, omega, zeta) -> float:
    """max |u(t)| of the continuous response: the sampled maximum, refined between samples.

    With ≥ 20 points per period a sampled extremum is within 1 − cos(π/20) = 1.2 % of the true one, so the true
    maximum lies next to a sampled local maximum within 2 % of the sampled maximum; each such one is re-integrated
    exactly over its two neighbouring steps on a grid 64 times finer (peak error < 3e-6 relative)."""
    au = np.abs(u)
    top = float(au.max())
    if top == 0:
        return 0.0
    cand = np.flatnonzero(au >= 0.98 * top)
    cand = [int(k) for k in cand if (k == 0 or au[k] >= au[k - 1]) and (k == au.size - 1 or au[k] >= au[k + 1])]
    Ps, S0, S1 = _foh_matrices(omega, zeta, h / _SUB)
    best = top
    for k in cand:
        k0, k1 = max(k - 1, 0), min(k + 1, u.size - 1)
        x = _state(u, a, k0, Phi, G0, G1)
        s = np.linspace(0.0, 1.0, _SUB + 1)
        for j in range(k0, k1):
            w = a[j] + (a[j + 1] - a[j]) * s
            for i in range(_SUB):
                x = Ps @ x + S0 * w[i] + S1 * w[i + 1]
                best = max(best, abs(float(x[0])))
    return best


def spectral_acceleration(motion, periods, damping: float = DEFAULT_DAMPING, *, points_per_period: int = 20,
                          free_vibration: bool = True) -> np.ndarray:  # fmt: skip
    """Pseudo-acceleration response spectrum Sa(T) = ω² max|u|, m/s².

    Parameters
    ----------
    motion : GroundMotion
    periods : float or (P,) array_like, s
        Oscillator periods, > 0 (T = 0 gives the PGA).
    damping : float
        Damping ratio ζ, 0 ≤ ζ < 1 (default 0.05).
    points_per_period : int
        The response is evaluated on a grid of at least this many points per period (input refined exactly).
    free_vibration : bool
        Also take the peak of the free vibration after the record (default True).

    Returns
    -------
    float or (P,) ndarray, m/s²
    """
    T = np.asarray(periods, dtype=float)
    zeta = float(damping)
    if not (0 <= zeta < 1):
        raise ValueError(f"damping ratio must be in [0, 1), got {damping!r}")
    if not np.all(np.isfinite(T)) or np.any(T < 0):
        raise ValueError(f"periods must be finite and >= 0 s, got {periods!r}")
    a = np.asarray(motion.acceleration, dtype=float)
    out = np.array([
        pga(motion) if Ti == 0 else
        (2 * math.pi / Ti) ** 2 * _peak_displacement(a, motion.dt, Ti, zeta, points_per_period, free_vibration)
        for Ti in T.ravel()
    ]).reshape(T.shape)  # fmt: skip
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True)
class ResponseSpectrum:
    """Sa, PSv = Sa/ω, Sd = Sa/ω² at ``periods`` for damping ``damping``; SI units (m/s², m/s, m)."""

    periods: np.ndarray
    Sa: np.ndarray
    damping: float

    @property
    def PSv(self) -> np.ndarray:
        return self.Sa * self.periods / (2 * np.pi)

    @property
    def Sd(self) -> np.ndarray:
        return self.Sa * (self.periods / (2 * np.pi)) ** 2


def response_spectrum(motion, periods=None, damping: float = DEFAULT_DAMPING, **kwargs) -> ResponseSpectrum:
    """:class:`ResponseSpectrum` at ``periods`` (default 100 log-spaced periods from 0.05 to 5 s)."""
    T = np.geomspace(0.05, 5.0, 100) if periods is None else np.atleast_1d(np.asarray(periods, float))
    return ResponseSpectrum(T, np.atleast_1d(spectral_acceleration(motion, T, damping, **kwargs)), float(damping))


def measures(motion, periods=SPECTRUM_PERIODS, damping: float = DEFAULT_DAMPING) -> dict:
    """All the measures of a record in one dict (SI units; ``pga_g`` and ``sa_g`` also in g).

    Keys: ``pga``, ``pga_g`` (m/s², g), ``pgv`` (m/s), ``pgd`` (m), ``arias`` (m/s), ``d5_95`` (s),
    ``sa`` ({T: Sa m/s²}), ``sa_g`` ({T: Sa in g}), ``damping``.
    """
    zero = pga(motion) == 0
    sa = spectral_acceleration(motion, list(periods), damping)
    sa = np.atleast_1d(sa)
    return {
        "pga": pga(motion), "pga_g": pga(motion) / G, "pgv": pgv(motion), "pgd": pgd(motion),
        "arias": arias_intensity(motion), "d5_95": 0.0 if zero else significant_duration(motion),
        "sa": {float(T): float(s) for T, s in zip(periods, sa)},
        "sa_g": {float(T): float(s) / G for T, s in zip(periods, sa)}, "damping": float(damping),
    }  # fmt: skip


# -------------------------------------------------------------------- scaling targets
_VALUE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")
_ACC_UNITS = {"g": G, "m/s^2": 1.0, "m/s2": 1.0, "mps2": 1.0, "cm/s^2": 0.01, "cm/s2": 0.01, "gal": 0.01}


def _acc_value(text: str, where: str) -> float:
    m = _VALUE.match(text)
    unit = m.group(2).lower().replace(" ", "").replace("**", "^") if m else ""
    if not m or unit not in _ACC_UNITS:
        raise ValueError(f"{where}: {text!r} is not an acceleration like 0.4g, 3.5m/s^2 or 350gal")
    value = float(m.group(1)) * _ACC_UNITS[unit]
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{where}: the target must be a positive acceleration, got {text!r}")
    return value


@dataclass(frozen=True)
class ScaleTarget:
    """An amplitude-scaling target: a PGA, or Sa at a period (a number of seconds or ``"T1"``, the building's
    fundamental period, supplied when the target is applied).

    Parameters
    ----------
    measure : {"pga", "sa"}
    value : float, m/s²
    period : float or "T1" or None, s
    damping : float
    """

    measure: str
    value: float
    period: float | str | None = None
    damping: float = DEFAULT_DAMPING

    @classmethod
    def parse(cls, text: str) -> "ScaleTarget":
        """Parse ``pga=0.3g``, ``sa:T1=0.4g``, ``sa:0.84=0.4g``, ``sa(1.0)=3.5m/s^2`` (value units g, m/s^2,
        cm/s^2, gal)."""
        where = f"scale target {text!r}"
        s = str(text).strip()
        m = re.fullmatch(r"(?i)pga\s*=\s*(.+)", s)
        if m:
            return cls("pga", _acc_value(m.group(1), where))
        m = re.fullmatch(r"(?i)sa\s*(?::|\()\s*([^=)]+?)\s*\)?\s*=\s*(.+)", s)
        if not m:
            raise ValueError(f"{where}: expected pga=<a> or sa:T1=<a> or sa:<T s>=<a>, e.g. sa:T1=0.4g")
        p = m.group(1)
        if p.upper() == "T1":
            period: float | str = "T1"
        else:
            try:
                period = float(p.rstrip("sS"))
            except ValueError:
                raise ValueError(f"{where}: period {p!r} is not T1 or a number of seconds") from None
            if not (math.isfinite(period) and period > 0):
                raise ValueError(f"{where}: the period must be positive, got {p!r}")
        return cls("sa", _acc_value(m.group(2), where), period)

    def resolved_period(self, T1: float | None = None) -> float | None:
        if self.period == "T1":
            if T1 is None:
                raise ValueError("scale target sa:T1 needs the building's fundamental period T1")
            return float(T1)
        return self.period

    def factor(self, motion, T1: float | None = None) -> float:
        """The factor that brings ``motion`` to the target."""
        if self.measure == "pga":
            current = pga(motion)
            what = "PGA"
        else:
            T = self.resolved_period(T1)
            current = spectral_acceleration(motion, T, self.damping)
            what = f"Sa({T:.4g} s)"
        if current == 0:
            raise ValueError(f"cannot scale a record whose {what} is 0 to {self.value / G:.4g} g")
        return self.value / current

    def describe(self, T1: float | None = None) -> str:
        if self.measure == "pga":
            return f"PGA {self.value / G:.6g} g"
        return f"Sa({self.resolved_period(T1):.6g} s, {self.damping:.0%}) {self.value / G:.6g} g"
