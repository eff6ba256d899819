"""Response metrics of one run and the ASCE structural-control benchmark criteria (numpy only).

:func:`response_metrics` reduces a run (a :class:`~dobc_mj.physics.simulation.SimResult` or any object with the same
arrays) to per-storey peaks and RMS values. :func:`benchmark_criteria` turns a controlled run and the
uncontrolled run of the *same episode* (same plant, record, scale, duration and exogenous disturbance) into
the dimensionless criteria of the ASCE benchmark problems, numbered as in Ohtori, Christenson, Spencer &
Dyke (2004) (the earlier series, Spencer, Dyke & Deoskar 1998, numbers its criteria differently):

====  ========================================================  =====================================
J1    peak inter-storey drift ratio                             max_{t,i} |δ_i(t)|/h_i  /  same, unc.
J2    peak absolute floor acceleration                          max_{t,i} |ẍ_ai(t)|     /  same, unc.
J3    peak base shear (inertial, Σ m_i ẍ_ai)                    max_t |F_b(t)|          /  same, unc.
J4    normed drift ratio                                        max_i ‖δ_i‖/h_i         /  same, unc.
J5    normed absolute acceleration                              max_i ‖ẍ_ai‖            /  same, unc.
J6    normed base shear                                         ‖F_b‖                   /  same, unc.
J11   peak control force                                        max_{t,l} |f_l(t)| / W
J13   peak control power                                        max_t Σ_l |f_l(t) v_l(t)| / (ḋ^max W)
====  ========================================================  =====================================

‖y‖ = sqrt(1/t_f ∫₀^{t_f} y² dt) (trapezoidal rule on the samples), W = Σ m_i g the *nominal* building's weight
(``benchmark_criteria(..., weight=)``; a perturbed plant is still scored against it), ḋ^max the
peak storey velocity relative to the ground of the uncontrolled run. f_l is the force of *device* l and v_l
the velocity across it (``SimResult.device_force`` / ``device_velocity``): for the paper's ground-reacting
actuators f_l = U_l and v_l = ḋ_l, the storey velocity relative to the ground; for inter-storey devices (as
the benchmarks') f_l is the device's own force and v_l the drift rate ḋ_l − ḋ_{l−1}; for an active mass
damper f is the force between the roof and its mass and v the mass's velocity relative to the roof. A run
without device records (any object with ``U`` and ``d_dot`` only) is scored on U and ḋ. The formulas and
conventions are written out in ``docs/criteria.md``.

A run that diverged has an unbounded response: its criteria are ``inf`` (and ``diverged`` is set), never NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from dobc_mj.model.units import G

__all__ = [
    "G",
    "CRITERIA",
    "ResponseMetrics",
    "BenchmarkCriteria",
    "rms",
    "response_metrics",
    "benchmark_criteria",
    "reduction_percent",
    "response_reductions",
    "HYSTERETIC_CRITERIA",
    "storey_forces",
    "storey_energy",
    "HystereticResponse",
    "hysteretic_response",
    "HystereticCriteria",
    "hysteretic_criteria",
    "chattering_fraction",
    "force_increment_rms",
]

#: Names of the criteria computed by :func:`benchmark_criteria`, in table order.
CRITERIA = ("J1", "J2", "J3", "J4", "J5", "J6", "J11", "J13")
#: Relative tolerance on the episode duration when checking that a reference belongs to the same episode.
_SAME_EPISODE_RTOL = 1e-9


def rms(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Normed (RMS) value sqrt(1/t_f ∫ y² dt) over the record, trapezoidal rule.

    Parameters
    ----------
    y : (N,) or (N, m) ndarray
        Samples at ``t``.
    t : (N,) ndarray, s
        Increasing sample times; t_f = t[-1] − t[0].

    Returns
    -------
    float or (m,) ndarray
        Same unit as ``y``. With a single sample (t_f = 0) the RMS is |y[0]|; with none it is NaN.
    """
    y = np.asarray(y, dtype=float)
    t = np.asarray(t, dtype=float)
    if y.shape[:1] != t.shape:
        raise ValueError(f"rms: y has {y.shape[0] if y.ndim else 0} samples but t has {t.size}")
    if t.size == 0:
        return np.full(y.shape[1:], np.nan) if y.ndim > 1 else np.nan
    if t.size == 1:
        return np.abs(y[0])
    tf = t[-1] - t[0]
    if not tf > 0:
        raise ValueError(f"rms: t must increase, got t[0] = {t[0]} s and t[-1] = {t[-1]} s")
    return np.sqrt(np.trapezoid(y * y, t, axis=0) / tf)


def _peak(y: np.ndarray) -> np.ndarray:
    """max_t |y| per column (NaN for an empty run)."""
    if y.shape[0] == 0:
        return np.full(y.shape[1:], np.nan) if y.ndim > 1 else np.nan
    return np.max(np.abs(y), axis=0)


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class ResponseMetrics:
    """Peaks and normed (RMS) values of one run, per storey where it applies.

    Every ``(n,)`` array is indexed by storey (0 = first storey). "Peak" is max_t |·| over the samples, "RMS"
    is sqrt(1/t_f ∫ (·)² dt) (:func:`rms`).

    Attributes
    ----------
    n : int
        Number of storeys.
    samples : int
        Number of samples N the run produced (fewer than planned when it diverged).
    duration : float, s
        t_f = t[N−1] − t[0].
    peak_d, rms_d : (n,) ndarray, m
        Storey displacement relative to the ground.
    peak_d_dot : (n,) ndarray, m/s
        Storey velocity relative to the ground.
    peak_drift, rms_drift : (n,) ndarray, m
        Inter-storey drift δ_i = d_i − d_{i−1}.
    peak_drift_ratio, rms_drift_ratio : (n,) ndarray, dimensionless
        δ_i / h_i.
    peak_acc_abs, rms_acc_abs : (n,) ndarray, m/s²
        Absolute storey acceleration ẍ_ai.
    peak_base_shear : float, N
        Force in the structural springs and dampers attached to the ground (``SimResult.base_shear``).
    peak_inertial_base_shear, rms_inertial_base_shear : float, N
        F_b = Σ m_i ẍ_ai, the benchmark's base shear (it includes the actuators' reactions on the ground).
    peak_U : (n,) ndarray, N
        Peak control force per storey.
    peak_U_ratio : (n,) ndarray, dimensionless
        ``peak_U`` over the storey weight m_i g.
    peak_power : float, W
        max_t Σ_l |f_l(t) v_l(t)| over the devices (f_l the device's force, v_l the velocity across it; for
        ground devices f = U and v = ḋ).
    masses : (n,) ndarray, kg
    heights : (n,) ndarray, m
    weight : float, N
        W = g Σ m_i.
    divergence : Divergence or None
        Copied from the run.
    peak_device_force : (m,) ndarray, N
        Peak force of each device (``run.device_force``; ``peak_U`` for a run without device records): J11's.
    """

    n: int
    samples: int
    duration: float
    peak_d: np.ndarray
    rms_d: np.ndarray
    peak_d_dot: np.ndarray
    peak_drift: np.ndarray
    rms_drift: np.ndarray
    peak_drift_ratio: np.ndarray
    rms_drift_ratio: np.ndarray
    peak_acc_abs: np.ndarray
    rms_acc_abs: np.ndarray
    peak_base_shear: float
    peak_inertial_base_shear: float
    rms_inertial_base_shear: float
    peak_U: np.ndarray
    peak_U_ratio: np.ndarray
    peak_power: float
    masses: np.ndarray
    heights: np.ndarray
    weight: float
    divergence: object = None
    peak_device_force: np.ndarray | None = None

    @property
    def diverged(self) -> bool:
        return self.divergence is not None

    def as_dict(self) -> dict:
        """Plain dict (arrays as lists, divergence as a string or None), e.g. for JSON."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                v = v.tolist()
            elif f.name == "divergence" and v is not None:
                v = str(v)
            out[f.name] = v
        return out


def _array(run, name: str, shape: tuple) -> np.ndarray:
    a = np.asarray(getattr(run, name), dtype=float)
    if a.shape != shape:
        raise ValueError(f"run.{name} must have shape {shape}, got {a.shape}")
    return a


def response_metrics(run) -> ResponseMetrics:
    """Peak and RMS response of one run.

    Parameters
    ----------
    run : SimResult or similar
        Needs ``t`` (N,) s; ``d``, ``d_dot`` (N, n) m, m/s; ``acc_abs`` (N, n) m/s²; ``drift`` (N, n) m;
        ``base_shear`` (N,) N; ``U`` (N, n) N; ``masses`` (n,) kg; ``heights`` (n,) m; optionally
        ``divergence`` and the device records ``device_force``, ``device_velocity`` (N, m) N, m/s (J11, J13).

    Returns
    -------
    ResponseMetrics
    """
    t = np.asarray(run.t, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"run.t must be 1-D, got shape {t.shape}")
    if run.masses is None or run.heights is None:
        raise ValueError("run.masses and run.heights are needed (storey weights and drift ratios)")
    m = np.asarray(run.masses, dtype=float)
    h = np.asarray(run.heights, dtype=float)
    if m.ndim != 1 or h.shape != m.shape:
        raise ValueError(f"run.masses and run.heights must both be (n,), got {m.shape} and {h.shape}")
    if np.any(~np.isfinite(m)) or np.any(m <= 0) or np.any(~np.isfinite(h)) or np.any(h <= 0):
        raise ValueError("run.masses and run.heights must be positive and finite")
    N, n = t.size, m.size
    d, d_dot, acc, drift, U = (_array(run, k, (N, n)) for k in ("d", "d_dot", "acc_abs", "drift", "U"))
    base_shear = _array(run, "base_shear", (N,))
    drift_ratio = drift / h
    F_b = acc @ m
    storey_weight = m * G
    peak_U = _peak(U)
    f, v = getattr(run, "device_force", None), getattr(run, "device_velocity", None)
    if f is None or v is None:  # no device records: the storey forces and velocities (ground devices)
        f, v = U, d_dot
    else:
        f, v = np.asarray(f, float), np.asarray(v, float)
        if f.ndim != 2 or f.shape[0] != N or v.shape != f.shape:
            raise ValueError(f"run.device_force and run.device_velocity must both be (N, m) with N = {N}, "
                             f"got {f.shape} and {v.shape}")  # fmt: skip
    power = np.sum(np.abs(f * v), axis=1)
    return ResponseMetrics(
        n=n,
        samples=N,
        duration=float(t[-1] - t[0]) if N else 0.0,
        peak_d=_frozen(_peak(d)),
        rms_d=_frozen(rms(d, t)),
        peak_d_dot=_frozen(_peak(d_dot)),
        peak_drift=_frozen(_peak(drift)),
        rms_drift=_frozen(rms(drift, t)),
        peak_drift_ratio=_frozen(_peak(drift_ratio)),
        rms_drift_ratio=_frozen(rms(drift_ratio, t)),
        peak_acc_abs=_frozen(_peak(acc)),
        rms_acc_abs=_frozen(rms(acc, t)),
        peak_base_shear=float(_peak(base_shear)),
        peak_inertial_base_shear=float(_peak(F_b)),
        rms_inertial_base_shear=float(rms(F_b, t)),
        peak_U=_frozen(peak_U),
        peak_U_ratio=_frozen(peak_U / storey_weight),
        peak_power=float(_peak(power)),
        masses=_frozen(m),
        heights=_frozen(h),
        weight=float(np.sum(storey_weight)),
        divergence=getattr(run, "divergence", None),
        peak_device_force=_frozen(_peak(f)),
    )


@dataclass(frozen=True)
class BenchmarkCriteria:
    """The ASCE benchmark criteria of one controlled run, normalised by the same episode uncontrolled.

    J1–J6 are 1 for the uncontrolled run itself and below 1 when the controller reduces the response; J11 and
    J13 are 0 without control. All are ``inf`` when the controlled run diverged.

    Attributes
    ----------
    J1 : float
        Peak inter-storey drift ratio.
    J2 : float
        Peak absolute floor acceleration.
    J3 : float
        Peak inertial base shear Σ m_i ẍ_ai.
    J4, J5, J6 : float
        Normed (RMS) versions of J1, J2, J3.
    J11 : float
        Peak device force over the building weight W.
    J13 : float
        Peak control power (devices' forces × the velocities across them) over ḋ^max_unc · W.
    diverged : bool
    """

    J1: float
    J2: float
    J3: float
    J4: float
    J5: float
    J6: float
    J11: float
    J13: float
    diverged: bool = False

    def as_dict(self) -> dict[str, float]:
        """``{"J1": …, …, "J13": …}`` (without the flag)."""
        return {k: getattr(self, k) for k in CRITERIA}


def _metrics(x) -> ResponseMetrics:
    return x if isinstance(x, ResponseMetrics) else response_metrics(x)


def benchmark_criteria(run, reference, *, weight: float | None = None) -> BenchmarkCriteria:
    """J1–J6, J11, J13 of ``run`` normalised by ``reference``, the uncontrolled run of the same episode.

    Parameters
    ----------
    run, reference : SimResult, ResponseMetrics or similar (see :func:`response_metrics`)
        The reference must not have diverged and must describe the same plant (masses, heights) over the
        same duration (unless ``run`` diverged, which ends it early).
    weight : float, N, optional
        W of J11 and J13: the seismic weight of the *nominal* building, as in the benchmarks (a perturbed
        plant is scored against the building the devices were sized for). Default: the simulated plant's
        (correct for a nominal run; pass the nominal weight when the plant is perturbed).

    Returns
    -------
    BenchmarkCriteria
        Every criterion is ``inf`` when ``run`` diverged.
    """
    c, u = _metrics(run), _metrics(reference)
    if u.diverged:
        raise ValueError(f"the uncontrolled reference diverged ({u.divergence}): the criteria are undefined")
    same_plant = np.allclose(c.masses, u.masses, rtol=1e-12) and np.allclose(c.heights, u.heights, rtol=1e-12)
    if c.n != u.n or not same_plant:
        raise ValueError("run and reference describe different plants (storey masses or heights differ): "
                         "the reference must be the uncontrolled run of the same episode")
    if c.diverged:
        inf = float("inf")
        return BenchmarkCriteria(inf, inf, inf, inf, inf, inf, inf, inf, diverged=True)
    if abs(c.duration - u.duration) > _SAME_EPISODE_RTOL * max(u.duration, 1.0):
        raise ValueError(f"run lasts {c.duration:.6g} s but the reference {u.duration:.6g} s: "
                         "the reference must be the uncontrolled run of the same episode")
    ref = {
        "peak inter-storey drift ratio": float(np.max(u.peak_drift_ratio)),
        "peak absolute acceleration": float(np.max(u.peak_acc_abs)),
        "peak inertial base shear": u.peak_inertial_base_shear,
        "RMS inter-storey drift ratio": float(np.max(u.rms_drift_ratio)),
        "RMS absolute acceleration": float(np.max(u.rms_acc_abs)),
        "RMS inertial base shear": u.rms_inertial_base_shear,
        "peak storey velocity": float(np.max(u.peak_d_dot)),
    }
    for what, value in ref.items():
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"the uncontrolled reference has {what} = {value!r}: cannot normalise by it")
    v_max = ref["peak storey velocity"]
    W = c.weight if weight is None else float(weight)
    if not (np.isfinite(W) and W > 0):
        raise ValueError(f"weight must be a positive force in N, got {weight!r}")
    return BenchmarkCriteria(
        J1=float(np.max(c.peak_drift_ratio)) / ref["peak inter-storey drift ratio"],
        J2=float(np.max(c.peak_acc_abs)) / ref["peak absolute acceleration"],
        J3=c.peak_inertial_base_shear / ref["peak inertial base shear"],
        J4=float(np.max(c.rms_drift_ratio)) / ref["RMS inter-storey drift ratio"],
        J5=float(np.max(c.rms_acc_abs)) / ref["RMS absolute acceleration"],
        J6=c.rms_inertial_base_shear / ref["RMS inertial base shear"],
        J11=float(np.max(c.peak_U if c.peak_device_force is None else c.peak_device_force)) / W,
        J13=c.peak_power / (v_max * W),
    )


def reduction_percent(value, reference):
    """Reduction of ``value`` relative to ``reference``, in percent: 100 (1 − value/reference).

    Positive when the controlled response is smaller. Arrays are compared elementwise; a zero reference
    raises ``ValueError``.
    """
    value = np.asarray(value, dtype=float)
    reference = np.asarray(reference, dtype=float)
    if np.any(reference == 0) or np.any(~np.isfinite(reference)):
        raise ValueError(f"reduction_percent: the reference must be finite and non-zero, got {reference!r}")
    out = 100.0 * (1.0 - value / reference)
    return float(out) if out.ndim == 0 else out


#: Response quantities compared by :func:`response_reductions`.
_REDUCED = (
    "peak_d", "rms_d", "peak_drift", "rms_drift", "peak_drift_ratio", "rms_drift_ratio", "peak_acc_abs",
    "rms_acc_abs", "peak_base_shear", "peak_inertial_base_shear", "rms_inertial_base_shear",
)  # fmt: skip


def response_reductions(run, reference) -> dict:
    """Percent reduction of every peak and RMS response quantity of ``run`` against ``reference``.

    Parameters
    ----------
    run, reference : SimResult, ResponseMetrics or similar
        Usually the controlled and the uncontrolled run of the same episode.

    Returns
    -------
    dict
        ``{"peak_d": (n,) ndarray, …, "peak_inertial_base_shear": float, …}`` in percent
        (:func:`reduction_percent`); control quantities (zero without control) are not included.
    """
    c, u = _metrics(run), _metrics(reference)
    if c.n != u.n:
        raise ValueError(f"run has {c.n} storeys but the reference {u.n}")
    return {k: reduction_percent(getattr(c, k), getattr(u, k)) for k in _REDUCED}


# ------------------------------------------------------------------ hysteretic buildings: J7–J10
#: Names of the criteria computed by :func:`hysteretic_criteria` (nonlinear benchmark, Ohtori et al. 2004).
HYSTERETIC_CRITERIA = ("J7", "J8", "J9", "J10")


def storey_forces(run, structure) -> np.ndarray:
    """(N, n) N — storey spring forces V_i(t) (linear + hysteretic, without dampers), from equilibrium.

    Every sample of a run holds U, ω0, ḋ and the absolute accelerations at the same instant, so the restoring
    forces the springs applied follow from the equations of motion without knowing the hysteresis law:
    R = U + ω0 − C ḋ − M ẍ_a (assembled per floor), and for a shear building V_i = Σ_{j≥i} R_j (storey i carries
    everything above it). For a linear storey this is k_i δ_i to round-off.

    Parameters
    ----------
    run : SimResult or similar
        ``d_dot``, ``acc_abs``, ``U``, ``omega0`` (N, n).
    structure : Structure
        The simulated plant (its M, C).
    """
    U = np.asarray(run.U, float)
    w0 = np.asarray(getattr(run, "omega0", np.zeros_like(U)), float)
    R = U + w0 - np.asarray(run.d_dot, float) @ structure.C.T - np.asarray(run.acc_abs, float) @ structure.M.T
    return np.cumsum(R[:, ::-1], axis=1)[:, ::-1]


def storey_energy(drift: np.ndarray, force: np.ndarray) -> np.ndarray:
    """(n,) J — work of each storey's spring force over the run, ∫ V_i dδ_i (trapezoidal on the samples).

    For a hysteretic storey at rest at the end of a record this is the energy it dissipated; the elastic energy
    still stored at the end (small after the strong motion) is included.
    """
    x = np.asarray(drift, float)
    V = np.asarray(force, float)
    if x.shape[0] < 2:
        return np.zeros(x.shape[1:])
    return np.sum(0.5 * (V[1:] + V[:-1]) * np.diff(x, axis=0), axis=0)


@dataclass(frozen=True, eq=False)
class HystereticResponse:
    """Ductility and energy of one run of a hysteretic building, per storey.

    Attributes
    ----------
    yield_drift : (n,) m — δ_y,i (inf for linear storeys)
    peak_ductility : (n,) — μ_i = max_t |δ_i| / δ_y,i (the ductility demand; > 1: the storey yielded)
    rms_ductility : (n,) — ‖δ_i‖ / δ_y,i
    energy : (n,) J — ∫ V_i dδ_i (:func:`storey_energy`)
    yielded : (n,) bool — μ_i > 1
    diverged : bool
    """

    yield_drift: np.ndarray
    peak_ductility: np.ndarray
    rms_ductility: np.ndarray
    energy: np.ndarray
    yielded: np.ndarray
    diverged: bool = False

    @property
    def plastic_storeys(self) -> int:
        """Number of storeys that yielded (the benchmark's "plastic connections")."""
        return int(np.sum(self.yielded))

    def as_dict(self) -> dict:
        out = {f.name: (getattr(self, f.name).tolist() if isinstance(getattr(self, f.name), np.ndarray)
                        else getattr(self, f.name)) for f in fields(self)}  # fmt: skip
        out["plastic_storeys"] = self.plastic_storeys
        return out


def hysteretic_response(run, structure) -> HystereticResponse:
    """:class:`HystereticResponse` of ``run`` on the plant ``structure`` (which must have hysteretic storeys)."""
    if structure.hysteresis is None:
        raise ValueError(f"{structure.name} has no hysteretic storeys: ductility and energy are undefined")
    t = np.asarray(run.t, float)
    drift = np.asarray(run.drift, float)
    dy = structure.yield_drift()
    mu = _peak(drift) / dy
    mu_rms = rms(drift, t) / dy
    E = storey_energy(drift, storey_forces(run, structure))
    return HystereticResponse(_frozen(dy), _frozen(mu), _frozen(mu_rms), _frozen(E),
                              np.array(np.nan_to_num(mu, nan=0.0) > 1.0), getattr(run, "divergence", None) is not None)


@dataclass(frozen=True)
class HystereticCriteria:
    """J7–J10 of the nonlinear ASCE benchmark (Ohtori et al. 2004), storeys in place of the member ends.

    J7 = max_i μ_i / max_i μ_i^unc (peak ductility demand), J8 = max_i E_i / max_i E_i^unc (dissipated energy),
    J9 = N_p / N_p^unc (storeys that yielded; NaN when the uncontrolled frame stays elastic), J10 = max_i ‖δ_i‖/δ_y,i
    over the same, uncontrolled (normed ductility). ``inf`` when the controlled run diverged.
    """

    J7: float
    J8: float
    J9: float
    J10: float
    diverged: bool = False

    def as_dict(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in HYSTERETIC_CRITERIA}


def hysteretic_criteria(run, reference, structure) -> HystereticCriteria:
    """J7–J10 of ``run`` normalised by ``reference`` (the uncontrolled run of the same episode) on ``structure``."""
    c = run if isinstance(run, HystereticResponse) else hysteretic_response(run, structure)
    u = reference if isinstance(reference, HystereticResponse) else hysteretic_response(reference, structure)
    if u.diverged:
        raise ValueError("the uncontrolled reference diverged: the criteria are undefined")
    if c.diverged:
        inf = float("inf")
        return HystereticCriteria(inf, inf, inf, inf, diverged=True)
    e_u = float(np.max(u.energy))
    if not e_u > 0:
        raise ValueError(f"the uncontrolled reference has storey energy {e_u!r}: cannot normalise by it")
    np_u = u.plastic_storeys
    return HystereticCriteria(
        J7=float(np.max(c.peak_ductility) / np.max(u.peak_ductility)),
        J8=float(np.max(c.energy)) / e_u,
        J9=(c.plastic_storeys / np_u) if np_u else float("nan"),
        J10=float(np.max(c.rms_ductility) / np.max(u.rms_ductility)),
    )


# ---------------------------------------------------------------------------------------------- control signal
def chattering_fraction(U: np.ndarray, dt: float, cutoff_hz: float) -> float:
    """Share of the control signal's power above ``cutoff_hz``, worst actuator (the paper's *chattering*).

    Parameters
    ----------
    U : (N,) or (N, m) ndarray, N
        Control force samples, every ``dt`` s; the mean of each column is removed (a constant force is not
        chattering).
    dt : float, s
        Sampling period (Nyquist frequency 1 / (2 dt)).
    cutoff_hz : float, Hz
        E.g. 50 Hz: ten times the paper building's highest mode (5.1 Hz).

    Returns
    -------
    float
        max over the columns of Σ_{f > cutoff} |Û(f)|² / Σ_f |Û(f)|² (periodogram of ``numpy.fft.rfft``);
        0 for a constant signal.
    """
    U = np.asarray(U, float).reshape(len(U), -1)
    spec = np.abs(np.fft.rfft(U - U.mean(axis=0), axis=0)) ** 2
    high = np.fft.rfftfreq(U.shape[0], dt) > cutoff_hz
    total = spec.sum(axis=0)
    share = np.divide(spec[high].sum(axis=0), total, out=np.zeros_like(total), where=total > 0)
    return float(share.max(initial=0.0))


def force_increment_rms(U: np.ndarray) -> np.ndarray:
    """RMS of the force change from one control sample to the next, per actuator: sqrt(mean((U_{k+1} − U_k)²)).

    A smooth law changes its force little per sample; chattering or noise fed through a high-gain law shows
    here first (and wears hydraulic valves).

    Parameters
    ----------
    U : (N, m) ndarray, N

    Returns
    -------
    (m,) ndarray, N (zeros with fewer than two samples)
    """
    U = np.asarray(U, float).reshape(len(U), -1)
    if U.shape[0] < 2:
        return np.zeros(U.shape[1])
    return np.sqrt(np.mean(np.diff(U, axis=0) ** 2, axis=0))
