"""One episode, one definition: what the env trains on and what ``dobc-mj compare`` scores.

An :class:`EpisodeSpec` is the whole problem a controller faces in one run — the record and its scale, the
plant perturbation, the exogenous disturbance ω0, the control period, the actuators' capacity, the tail of
free vibration and the duration — written as names and numbers only (frozen, hashable, picklable), so it
travels to worker processes. The Gymnasium env (:class:`dobc_mj.envs.shear_frame_v0.ShearFrameEnv`) and the
comparison suite (:class:`dobc_mj.evaluation.compare.EpisodeTask`) take their defaults from here: a policy is
trained and scored on the same problem.

The defaults (:data:`DEFAULT_SPEC`) are

======================  ==========================  ====================================================
field                   default                     why
======================  ==========================  ====================================================
``record``              ``"elcentro"``              the paper's record (1940 N-S, 0.319 g, 31.18 s)
``scale``               1.0
``perturbation``        0 (``which`` = ``"MCK"``)   the nominal plant
``disturbance``         True                        the paper's ω0 = V ξ acts on every storey
``control_period``      0.005 s (200 Hz)            ~39 samples per shortest modal period (0.194 s);
                                                    5 physics steps of 1 ms
``timestep``            0.001 s                     RK4, 3e-9 relative error against the exact solution
``force_ratio``         0.5                         F_i = 0.5 m_i g per storey (nominal masses): holds a
                                                    storey against 0.5 g of ground acceleration; the LQR
                                                    baseline peaks at 0.28 m_i g and is never clipped
``force_limit``         None                        an explicit F (N, one value or one per storey)
                                                    replaces ``force_ratio``
``duration``            None                        the whole record
``tail``                0 s                         no free vibration after the record
``devices``             None                        the paper's ground-reacting actuators with the
                                                    capacity above; an ActuatorSpec (placement, capacity,
                                                    lag, delay) replaces them and their capacity
``sensors``             None                        noiseless full-state observation; a SensorSpec (noise,
                                                    delay, sampling of the MuJoCo sensors)
======================  ==========================  ====================================================

The paper job (``dobc-mj paper``) keeps its own settings (control at every physics step, no force limit):
it reproduces the paper.

Records
-------
``record`` is a shipped name or a file path (:func:`dobc_mj.model.ground_motion.load_record`), or
``"kanai-tajimi:SEED"``: a seeded synthetic motion (Kanai–Tajimi filtered white noise under a Jennings
envelope, 30 s at 0.01 s, PGA 0.3 g before ``scale``; :func:`kanai_tajimi_motion`) — the training
distribution draws these, so held-out records are never seen in training.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "DEFAULT_SPEC",
    "EpisodeSpec",
    "EpisodeDistribution",
    "SYNTHETIC_PREFIX",
    "kanai_tajimi_motion",
    "load_motion",
]

#: Prefix of a synthetic record name: ``"kanai-tajimi:17"``.
SYNTHETIC_PREFIX = "kanai-tajimi:"
_WHICH = {"MCK": "MCK", "KC": "KC", "CK": "KC", "M": "M"}


def _finite(name: str, value, *, low: float | None = None, strict: bool = True) -> float:
    v = float(value)
    if not math.isfinite(v) or (low is not None and (v <= low if strict else v < low)):
        bound = "" if low is None else f" {'>' if strict else '>='} {low:g}"
        raise ValueError(f"episode spec: {name} must be a finite number{bound}, got {value!r}")
    return v


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode: record, scale, plant, disturbance, sampling and actuators (see the module table).

    Attributes
    ----------
    record : str
        Shipped record name, file path or ``"kanai-tajimi:SEED"``.
    scale : float
        Factor on the ground acceleration.
    perturbation : float
        The plant's matrices in ``which`` scaled by 1 + perturbation (> −1); controllers keep the nominal model.
    which : {"MCK", "KC", "M"}
    disturbance : bool
        The paper's exogenous disturbance ω0 (:func:`dobc_mj.model.disturbance.paper_exosystem`).
    xi0 : tuple of float or None
        ξ(0) of the exosystem (None: its default).
    control_period : float, s
        A whole multiple of ``timestep``.
    timestep : float, s
        Physics step (RK4).
    force_ratio : float or None
        Actuator capacity per storey as a fraction of the storey's nominal weight m_i g; None: unlimited.
    force_limit : float, tuple of float or None, N
        Explicit capacity (one value or one per storey); replaces ``force_ratio`` when given.
    duration : float or None, s
        Keep only the first ``duration`` s of the record.
    tail : float, s
        Free vibration (zero ground acceleration) appended after the record.
    devices : ActuatorSpec or None
        The actuators (:class:`dobc_mj.model.devices.ActuatorSpec`). When given, their capacity is the
        capacity (``force_ratio`` does not apply; ``force_limit`` together with devices is an error).
    sensors : SensorSpec or None
        The instruments (:class:`dobc_mj.model.devices.SensorSpec`): what the env observes, what output-feedback
        controllers read.
    """

    record: str = "elcentro"
    scale: float = 1.0
    perturbation: float = 0.0
    which: str = "MCK"
    disturbance: bool = True
    xi0: tuple | None = None
    control_period: float = 5e-3
    timestep: float = 1e-3
    force_ratio: float | None = 0.5
    force_limit: float | tuple | None = None
    duration: float | None = None
    tail: float = 0.0
    devices: object = None
    sensors: object = None

    def __post_init__(self):
        if not isinstance(self.record, str) or not self.record.strip():
            raise ValueError(f"episode spec: record must be a record name or path, got {self.record!r}")
        set_ = functools.partial(object.__setattr__, self)
        set_("scale", _finite("scale", self.scale))
        set_("perturbation", _finite("perturbation", self.perturbation, low=-1.0))
        which = _WHICH.get(str(self.which).upper())
        if which is None:
            raise ValueError(f"episode spec: which must be one of MCK, KC, M; got {self.which!r}")
        set_("which", which)
        set_("disturbance", bool(self.disturbance))
        if self.xi0 is not None:
            set_("xi0", tuple(_finite("xi0", x) for x in np.ravel(self.xi0)))
        h = _finite("timestep", self.timestep, low=0.0)
        dt = _finite("control_period", self.control_period, low=0.0)
        sub = round(dt / h)
        if sub < 1 or abs(sub * h - dt) > 1e-9 * dt:
            raise ValueError(f"episode spec: control_period {dt} s must be a whole multiple of the timestep {h} s")
        set_("timestep", h)
        set_("control_period", dt)
        if self.force_ratio is not None:
            set_("force_ratio", _finite("force_ratio", self.force_ratio, low=0.0))
        if self.force_limit is not None:
            F = np.ravel(np.asarray(self.force_limit, float))
            if F.size == 0 or not np.all(np.isfinite(F)) or np.any(F <= 0):
                raise ValueError(f"episode spec: force_limit must be positive finite N, got {self.force_limit!r}")
            set_("force_limit", float(F[0]) if F.size == 1 else tuple(float(x) for x in F))
        if self.duration is not None:
            set_("duration", _finite("duration", self.duration, low=0.0))
        set_("tail", _finite("tail", self.tail, low=0.0, strict=False))
        from dobc_mj.model.devices import ActuatorSpec, SensorSpec

        if isinstance(self.devices, dict):  # as_dict() / JSON round trip
            set_("devices", ActuatorSpec(**self.devices))
        if isinstance(self.sensors, dict):
            set_("sensors", SensorSpec(**self.sensors))
        if self.devices is not None:
            if not isinstance(self.devices, ActuatorSpec):
                raise ValueError(f"episode spec: devices must be an ActuatorSpec, got {type(self.devices).__name__}")
            if self.force_limit is not None:
                raise ValueError("episode spec: give the capacity either as force_limit or in devices "
                                 "(ActuatorSpec.capacity), not both")  # fmt: skip
            self.devices.check(h)
        if self.sensors is not None:
            if not isinstance(self.sensors, SensorSpec):
                raise ValueError(f"episode spec: sensors must be a SensorSpec, got {type(self.sensors).__name__}")
            self.sensors.check(h)

    # ------------------------------------------------------------------ what the episode is made of
    def replace(self, **changes) -> "EpisodeSpec":
        """A copy with ``changes`` (validated)."""
        return dataclasses.replace(self, **changes)

    def force_limits(self, structure) -> np.ndarray | None:
        """Actuator capacity F (n,) N of each storey of the *nominal* ``structure``; None: unlimited. With
        ``devices``: the capacity (m,) of each device (m = n, or 1 for an active mass damper)."""
        n = structure.n
        if self.devices is not None:
            m = self.devices.command_map(n).shape[0]
            return None if self.devices.capacity is None else np.full(m, self.devices.capacity)
        if self.force_limit is not None:
            F = np.ravel(np.asarray(self.force_limit, float))
            if F.size not in (1, n):
                raise ValueError(f"episode spec: force_limit has {F.size} values, expected 1 or {n} (one per storey)")
            return np.array(np.broadcast_to(F, (n,)))
        if self.force_ratio is None:
            return None
        from dobc_mj.model.units import G

        return self.force_ratio * np.diag(structure.M) * G

    def plant(self, nominal):
        """The simulated :class:`~dobc_mj.model.structure.Structure` (``nominal`` itself when unperturbed)."""
        return nominal if self.perturbation == 0 else nominal.perturbed(self.perturbation, self.which)

    def exosystem(self):
        """The exosystem of ω0, or None when ``disturbance`` is off."""
        if not self.disturbance:
            return None
        from dobc_mj.model.disturbance import paper_exosystem

        return paper_exosystem(None if self.xi0 is None else np.array(self.xi0))

    def motion(self):
        """The :class:`~dobc_mj.model.ground_motion.GroundMotion` of the episode: scaled, cut, tail added."""
        return _episode_motion(self.record, self.scale, self.duration, self.tail)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


#: The defaults shared by the env and ``compare``.
DEFAULT_SPEC = EpisodeSpec()


@functools.lru_cache(maxsize=32)
def _episode_motion(record: str, scale: float, duration: float | None, tail: float):
    motion = load_motion(record)
    if scale != 1.0:
        motion = motion.scaled(scale)
    if duration is not None:
        motion = motion.truncated(duration)
    if tail > 0:
        motion = motion.with_tail(tail)
    return motion


def load_motion(record: str):
    """A shipped record, a file, or the synthetic ``"kanai-tajimi:SEED"`` motion."""
    from dobc_mj.model.ground_motion import load_record

    if isinstance(record, str) and record.lower().startswith(SYNTHETIC_PREFIX):
        text = record[len(SYNTHETIC_PREFIX) :]
        try:
            seed = int(text)
        except ValueError:
            raise ValueError(f"synthetic record {record!r}: expected {SYNTHETIC_PREFIX}SEED with an integer SEED")
        return kanai_tajimi_motion(seed)
    return load_record(record)


def kanai_tajimi_motion(seed: int, *, duration: float = 30.0, dt: float = 0.01, pga: float = 0.3,
                        omega_g: float | None = None, zeta_g: float | None = None):  # fmt: skip
    """A synthetic ground motion: Kanai–Tajimi filtered white noise under a Jennings envelope.

    The filter is the Kanai–Tajimi soil column (ground frequency ω_g, damping ζ_g; drawn from the seed when
    not given: ω_g ∈ [8, 25] rad/s, ζ_g ∈ [0.3, 0.7]) driven by Gaussian white noise, integrated exactly per
    sample (zero-order hold); the envelope rises as (t/2)² over 2 s, holds to 10 s and decays as
    exp(−0.25 (t − 10)). The result is scaled to ``pga`` g. Everything is drawn from
    ``numpy.random.default_rng(seed)``: one seed, one motion.

    Returns
    -------
    GroundMotion
        Named ``"kanai-tajimi:SEED"``, ``dt`` s, ``duration`` s.
    """
    from scipy.linalg import expm

    from dobc_mj.model.ground_motion import GroundMotion
    from dobc_mj.model.units import G

    rng = np.random.default_rng(int(seed))
    wg = float(rng.uniform(8.0, 25.0)) if omega_g is None else float(omega_g)
    zg = float(rng.uniform(0.3, 0.7)) if zeta_g is None else float(zeta_g)
    N = int(round(duration / dt)) + 1
    t = np.arange(N) * dt
    w = rng.standard_normal(N)
    # Soil column x'' + 2 ζg ωg x' + ωg² x = −w; ground acceleration = −(2 ζg ωg x' + ωg² x) (absolute).
    A = np.array([[0.0, 1.0], [-wg * wg, -2 * zg * wg]])
    B = np.array([0.0, -1.0])
    E = expm(np.block([[A, B[:, None]], [np.zeros((1, 3))]]) * dt)
    Ad, Bd = E[:2, :2], E[:2, 2]
    x = np.zeros(2)
    acc = np.empty(N)
    for k in range(N):
        acc[k] = -(wg * wg * x[0] + 2 * zg * wg * x[1])
        x = Ad @ x + Bd * w[k]
    env = np.where(t < 2.0, (t / 2.0) ** 2, np.where(t <= 10.0, 1.0, np.exp(-0.25 * (t - 10.0))))
    acc *= env
    acc *= pga * G / np.max(np.abs(acc))
    return GroundMotion(t, acc, name=f"{SYNTHETIC_PREFIX}{int(seed)}", source_units="m/s^2",
                        provenance=f"Kanai-Tajimi filtered white noise, seed {int(seed)}, omega_g {wg:.4g} rad/s, "
                        f"zeta_g {zg:.4g}, Jennings envelope 2/10 s, PGA {pga:g} g")  # fmt: skip


@dataclass(frozen=True)
class EpisodeDistribution:
    """A seeded distribution of episodes around a base spec (the env's ``distribution`` option).

    Every draw takes, from the generator it is given (the env's ``np_random``), one record of ``records``
    (uniformly), a scale uniform in ``scale``, a perturbation factor uniform in ``perturbation`` applied to
    one of ``which`` (uniformly), and ω0 on with probability ``disturbance``. Other fields come from ``base``.

    Attributes
    ----------
    records : tuple of str
        Names, paths or ``"kanai-tajimi:SEED"``; ``synthetic`` adds that many synthetic seeds
        ``synthetic_seed0 …`` to the pool.
    scale : (low, high)
    perturbation : (low, high)
        Factors > −1.
    which : tuple of {"MCK", "KC", "M"}
    disturbance : float
        Probability of ω0 in an episode.
    synthetic, synthetic_seed0 : int
    base : EpisodeSpec
        Everything not drawn (control period, capacity, duration, tail).
    """

    records: tuple = ()
    scale: tuple = (1.0, 1.0)
    perturbation: tuple = (0.0, 0.0)
    which: tuple = ("MCK",)
    disturbance: float = 1.0
    synthetic: int = 0
    synthetic_seed0: int = 0
    base: EpisodeSpec = DEFAULT_SPEC

    def __post_init__(self):
        recs = tuple(str(r) for r in self.records) + tuple(
            f"{SYNTHETIC_PREFIX}{self.synthetic_seed0 + i}" for i in range(int(self.synthetic))
        )
        if not recs:
            raise ValueError("episode distribution: no record to draw from (give records and/or synthetic > 0)")
        object.__setattr__(self, "records", recs)
        object.__setattr__(self, "synthetic", 0)
        for name in ("scale", "perturbation"):
            lo, hi = (float(x) for x in getattr(self, name))
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"episode distribution: {name} must be (low, high) with low <= high, "
                                 f"got {getattr(self, name)!r}")
            object.__setattr__(self, name, (lo, hi))
        if self.perturbation[0] <= -1:
            raise ValueError(f"episode distribution: perturbations must be > -1, got {self.perturbation!r}")
        which = tuple(_WHICH.get(str(w).upper()) for w in self.which)
        if not which or None in which:
            raise ValueError(f"episode distribution: which must be some of MCK, KC, M; got {self.which!r}")
        object.__setattr__(self, "which", which)
        p = float(self.disturbance)
        if not 0 <= p <= 1:
            raise ValueError(f"episode distribution: disturbance is a probability in [0, 1], got {self.disturbance!r}")
        object.__setattr__(self, "disturbance", p)
        if not isinstance(self.base, EpisodeSpec):
            raise ValueError(f"episode distribution: base must be an EpisodeSpec, got {type(self.base).__name__}")

    @classmethod
    def from_options(cls, options: dict, base: EpisodeSpec = DEFAULT_SPEC) -> "EpisodeDistribution":
        """From a plain dict (the env's ``reset(options={"distribution": {...}})``); unknown keys raise."""
        if isinstance(options, EpisodeDistribution):
            return options
        if not isinstance(options, dict):
            raise ValueError(f"distribution must be a dict or an EpisodeDistribution, got {type(options).__name__}")
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = set(options) - fields
        if unknown:
            raise ValueError(f"unknown distribution key(s) {sorted(unknown)}; accepted: {', '.join(sorted(fields))}")
        return cls(**({"base": base} | options))

    def draw(self, rng: np.random.Generator) -> EpisodeSpec:
        """One :class:`EpisodeSpec`, every choice from ``rng``."""
        record = self.records[int(rng.integers(len(self.records)))]
        scale = float(rng.uniform(*self.scale))
        factor = float(rng.uniform(*self.perturbation))
        which = self.which[int(rng.integers(len(self.which)))]
        omega = bool(rng.random() < self.disturbance)
        return self.base.replace(record=record, scale=scale, perturbation=factor, which=which, disturbance=omega)
