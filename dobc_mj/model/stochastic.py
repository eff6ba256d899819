"""Stochastic ground motions: seeded, filtered white noise with the Kanai–Tajimi spectrum, the Clough–Penzien
correction and a time envelope, returned as a :class:`~dobc_mj.model.motion.GroundMotion` usable wherever a
record is (``load_record("kt:seed=3,pga=0.3g,duration=20")``, ``compare --records``, the env, the paper job).

Spectrum (two-sided power spectral density of the stationary ground acceleration, (m/s²)²·s/rad):

    S(ω) = S0 · (ωg⁴ + 4ζg²ωg²ω²) / ((ωg² − ω²)² + 4ζg²ωg²ω²) · ω⁴ / ((ωf² − ω²)² + 4ζf²ωf²ω²)

The first factor is the Kanai–Tajimi filter, a soil layer (frequency ωg, damping ζg) driven by white
bedrock noise of intensity S0 (Kanai 1957; Tajimi 1960). The second is the Clough–Penzien high-pass filter
(Clough & Penzien, *Dynamics of Structures*, 1975), which removes the infinite ground-velocity and
displacement variance of the Kanai–Tajimi spectrum at ω → 0. Defaults: ωg = 15.6 rad/s, ζg = 0.6, values
widely used for firm soil (attributed to Kanai and Tajimi, e.g. in Clough & Penzien); ωf = 0.1 ωg,
ζf = ζg, the usual choice for the second filter (Der Kiureghian & Neuenhofer 1992 use ωf = 1.5, ζf = 0.6
with ωg = 15 rad/s).

Sample paths: the spectral representation of a Gaussian stationary process (Shinozuka & Deodatis 1991)
with complex Gaussian coefficients, evaluated by FFT on the output grid, so the expected periodogram equals
S at the discrete frequencies k·Δω (Δω = 2π / (M dt), M ≥ 2 N): no discretisation error of a time-domain
filter. The stationary path is multiplied by the Jennings–Housner–Tsai (1968) envelope
e(t) = (t/t1)² for t < t1, 1 for t1 ≤ t ≤ t2, exp(−c (t − t2)) after (defaults t1 = 0.1 D, t2 = 0.5 D and
e(D) = 0.05 for the duration D). With ``pga`` the path is scaled to that PGA exactly (S0 then only fixes
the shape); with ``s0`` it keeps the spectrum's absolute level. The same seed gives the same record.
"""

from __future__ import annotations

import math
import re

import numpy as np

from dobc_mj.model.motion import GroundMotion
from dobc_mj.model.units import G

__all__ = ["KT_DEFAULTS", "kanai_tajimi_psd", "jht_envelope", "kanai_tajimi", "from_spec", "GENERATORS"]

#: Default parameters (rad/s, damping ratios, s): firm soil (see the module docstring for the sources).
KT_DEFAULTS = {"omega_g": 15.6, "zeta_g": 0.6, "omega_f": 1.56, "zeta_f": 0.6, "duration": 20.0, "dt": 0.01}


def kanai_tajimi_psd(omega, S0: float = 1.0, omega_g: float = 15.6, zeta_g: float = 0.6,
                     omega_f: float | None = 1.56, zeta_f: float = 0.6) -> np.ndarray:  # fmt: skip
    """Two-sided Kanai–Tajimi PSD with the Clough–Penzien correction, (m/s²)²·s/rad at ``omega`` (rad/s).

    ``omega_f=None`` gives the plain Kanai–Tajimi spectrum.
    """
    w2 = np.asarray(omega, float) ** 2
    wg2 = omega_g**2
    kt = (wg2**2 + 4 * zeta_g**2 * wg2 * w2) / ((wg2 - w2) ** 2 + 4 * zeta_g**2 * wg2 * w2)
    if omega_f is None:
        return S0 * kt
    wf2 = omega_f**2
    return S0 * kt * w2**2 / ((wf2 - w2) ** 2 + 4 * zeta_f**2 * wf2 * w2)


def jht_envelope(t, duration: float, t1: float | None = None, t2: float | None = None,
                 end_value: float = 0.05) -> np.ndarray:  # fmt: skip
    """Jennings–Housner–Tsai (1968) envelope on ``t`` (s): quadratic rise to t1, flat to t2, exponential decay
    reaching ``end_value`` at ``duration``."""
    t = np.asarray(t, float)
    t1 = 0.1 * duration if t1 is None else float(t1)
    t2 = 0.5 * duration if t2 is None else float(t2)
    if not 0 < t1 <= t2 < duration:
        raise ValueError(f"envelope needs 0 < t1 <= t2 < duration, got t1={t1}, t2={t2}, duration={duration}")
    c = -math.log(end_value) / (duration - t2)
    return np.where(t < t1, (t / t1) ** 2, np.where(t <= t2, 1.0, np.exp(-c * (t - t2))))


def kanai_tajimi(seed: int, *, duration: float = 20.0, dt: float = 0.01, pga: float | None = None,
                 S0: float | None = None, omega_g: float = 15.6, zeta_g: float = 0.6, omega_f: float | None = 1.56,
                 zeta_f: float = 0.6, envelope: bool = True, name: str | None = None) -> GroundMotion:  # fmt: skip
    """A seeded Kanai–Tajimi / Clough–Penzien ground motion (see the module docstring).

    Parameters
    ----------
    seed : int
        Seed of ``numpy.random.default_rng``; the same seed and parameters give the same record.
    duration : float, s
    dt : float, s
        Time step (Nyquist π/dt rad/s must lie well above ωg; the default 0.01 s gives 314 rad/s).
    pga : float, m/s², optional
        Scale the record to this PGA. Default when neither ``pga`` nor ``S0`` is given: 0.3 g.
    S0 : float, (m/s²)²·s/rad, optional
        Bedrock white-noise intensity (used as is when ``pga`` is not given).
    omega_g, zeta_g, omega_f, zeta_f : float
        Filter frequencies (rad/s) and damping ratios; ``omega_f=None`` drops the Clough–Penzien filter.
    envelope : bool
        Multiply by :func:`jht_envelope` (default True); False gives the stationary process.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    duration, dt = float(duration), float(dt)
    if not (math.isfinite(duration) and duration > 0 and math.isfinite(dt) and 0 < dt <= duration / 2):
        raise ValueError(f"need duration > 0 and 0 < dt <= duration/2 (s), got duration={duration}, dt={dt}")
    if duration / dt > 2e7:
        raise ValueError(f"duration/dt = {duration / dt:.3g} samples is more than 2e7")
    for key, v in (("omega_g", omega_g), ("zeta_g", zeta_g), ("zeta_f", zeta_f)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{key} must be positive, got {v!r}")
    if omega_f is not None and not (math.isfinite(omega_f) and omega_f > 0):
        raise ValueError(f"omega_f must be positive or None, got {omega_f!r}")
    if pga is None and S0 is None:
        pga = 0.3 * G
    n = int(round(duration / dt)) + 1
    M = 1 << max(1, int(math.ceil(math.log2(2 * n))))  # FFT length: period M·dt ≥ 2 D, no wrap-around
    dw = 2 * math.pi / (M * dt)
    k = np.arange(M // 2)
    S = kanai_tajimi_psd(k * dw, 1.0 if S0 is None else float(S0), omega_g, zeta_g, omega_f, zeta_f)
    S[0] = 0.0  # no mean
    rng = np.random.default_rng(int(seed))
    B = np.sqrt(S * dw) * (rng.standard_normal(k.size) + 1j * rng.standard_normal(k.size))
    spectrum = np.zeros(M, complex)
    spectrum[: k.size] = B
    x = np.sqrt(2.0) * np.real(np.fft.ifft(spectrum) * M)[:n]  # √2 Σ_k Re(B_k e^{iω_k t}), E x² = 2∫S dω
    t = np.arange(n) * dt
    if envelope:
        x = x * jht_envelope(t, t[-1])
    params = (f"omega_g={omega_g!r} rad/s, zeta_g={zeta_g!r}, omega_f={omega_f!r} rad/s, zeta_f={zeta_f!r}, "
              f"duration={float(t[-1])!r} s, dt={dt!r} s, envelope={'JHT' if envelope else 'none'}")  # fmt: skip
    prov = f"Kanai-Tajimi / Clough-Penzien filtered white noise, seed {seed}; {params}"
    if pga is not None:
        pga = float(pga)
        if not (math.isfinite(pga) and pga > 0):
            raise ValueError(f"pga must be a positive acceleration in m/s^2, got {pga!r}")
        x = x * (pga / np.max(np.abs(x)))
        prov += f"; scaled to PGA {pga / G:.6g} g"
    else:
        prov += f"; S0={S0!r} (m/s^2)^2 s/rad"
    return GroundMotion(t, x, name or f"kt-seed{seed}", "m/s^2", prov)


_SPEC_KEYS = {
    "seed": ("seed", int), "duration": ("duration", float), "dt": ("dt", float), "pga": ("pga", "acc"),
    "s0": ("S0", float), "wg": ("omega_g", float), "omega_g": ("omega_g", float), "zg": ("zeta_g", float),
    "zeta_g": ("zeta_g", float), "wf": ("omega_f", float), "omega_f": ("omega_f", float),
    "zf": ("zeta_f", float), "zeta_f": ("zeta_f", float), "envelope": ("envelope", "bool"),
}  # fmt: skip


def _acc(text: str, where: str) -> float:
    m = re.fullmatch(r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(g|m/s\^?2|cm/s\^?2|gal)?\s*", text, re.I)
    if not m:
        raise ValueError(f"{where}: {text!r} is not an acceleration like 0.3g, 2.9m/s^2 or 300gal")
    unit = (m.group(2) or "m/s^2").lower()
    return float(m.group(1)) * (G if unit == "g" else 0.01 if unit.startswith(("cm", "gal")) else 1.0)


def from_spec(spec: str) -> GroundMotion:
    """A generated motion from a spec ``kt:seed=3,pga=0.3g,duration=20`` (keys: seed (required), duration
    (s), dt (s), pga (g, m/s^2, cm/s^2 or gal; default 0.3 g), s0, wg/omega_g, zg/zeta_g, wf/omega_f (``none``
    drops the filter), zf/zeta_f, envelope (yes/no))."""
    head, _, body = str(spec).partition(":")
    gen = head.strip().lower()
    if gen not in GENERATORS:
        raise ValueError(f"unknown generator {head!r} in {spec!r}; expected one of {', '.join(GENERATORS)}")
    where = f"generator spec {spec!r}"
    kwargs: dict = {}
    for item in filter(None, (s.strip() for s in body.split(","))):
        key, eq, value = item.partition("=")
        key, value = key.strip().lower(), value.strip()
        if not eq or key not in _SPEC_KEYS:
            raise ValueError(f"{where}: {item!r} is not key=value with a key of {', '.join(sorted(_SPEC_KEYS))}")
        arg, kind = _SPEC_KEYS[key]
        try:
            if kind == "acc":
                kwargs[arg] = _acc(value, where)
            elif kind == "bool":
                if value.lower() not in ("yes", "no", "true", "false", "1", "0", "jht", "none"):
                    raise ValueError
                kwargs[arg] = value.lower() in ("yes", "true", "1", "jht")
            elif arg == "omega_f" and value.lower() == "none":
                kwargs[arg] = None
            else:
                kwargs[arg] = kind(value)
        except ValueError as e:
            if str(e).startswith(where):
                raise
            raise ValueError(f"{where}: {key}={value!r} is not a valid {kind.__name__ if callable(kind) else kind}"
                             ) from None  # fmt: skip
    if "seed" not in kwargs:
        raise ValueError(f"{where}: a seed is required (e.g. {gen}:seed=1,pga=0.3g)")
    return GENERATORS[gen](kwargs.pop("seed"), **kwargs, name=f"{gen}-" + "-".join(
        s.strip().replace("=", "") for s in body.split(",") if s.strip()))  # fmt: skip


#: Generators addressable by spec (``<key>:...``) in :func:`dobc_mj.model.ground_motion.load_record`.
GENERATORS = {"kt": kanai_tajimi}
