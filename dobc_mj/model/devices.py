"""Control devices and sensors of the building, as data: what the MJCF generator turns into elements.

:class:`ActuatorSpec` describes the actuators (one per storey, or one active mass damper on the roof) and
:class:`SensorSpec` the instruments; :func:`dobc_mj.physics.mjcf.building_xml` writes them as MuJoCo
``<actuator>`` and ``<sensor>`` elements, so capacity, lag, delay and sampling are MuJoCo's own
(``forcerange``, ``dyntype="filterexact"``, ``delay``/``nsample``, ``interval``), never re-implemented.

Defaults reproduce the paper's idealisation: ground-reacting actuators with unlimited, instantaneous force
(every existing result is unchanged), full-state feedback of noiseless d and ḋ.

Placements (:data:`PLACEMENTS`)
-------------------------------
``"ground"``       device i pushes storey i against the ground (the paper's model).
``"interstorey"``  device i sits between floors i−1 and i (floor 0: the ground) and pushes floor i with f_i
                   and floor i−1 with −f_i, as the ASCE benchmark buildings' actuators do (a motor on the fixed
                   tendon ``drift_i``). The controllers still command net storey forces U; the simulation asks
                   device i for f_i = Σ_{j ≥ i} U_j, which realises U exactly when nothing saturates.
``"amd"``          an active mass damper: a mass m_a = ``amd_mass_ratio`` × the building's mass on its own slide
                   joint ``amd_joint`` on the roof (x_a, its displacement relative to the roof), driven against
                   the roof by ``u_amd``: f pushes the mass, −f the roof. An AMD-aware controller commands f
                   itself (``Controller.commands = "devices"``) and reads x_a, ẋ_a (``wants = ("amd_disp",
                   "amd_vel")``); the built-in one is ``lqr-amd``, an LQR on :meth:`ActuatorSpec.augmented`. A
                   controller of net storey forces U is mapped as documented by :meth:`ActuatorSpec.command_map`:
                   the AMD is asked for f = −U_n, the roof's command (the other storeys' cannot be realised and
                   are reported as applied zero); the AMD's mass then moves as that force drives it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PLACEMENTS", "ActuatorSpec", "SensorSpec", "IDEAL_ACTUATORS", "FULL_STATE"]

#: Where the actuators act (see the module docstring).
PLACEMENTS = ("ground", "interstorey", "amd")


def _positive_or_none(owner: str, name: str, value, *, zero_ok: bool = False):
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not zero_ok):
        raise ValueError(f"{owner}.{name} must be {'>= 0' if zero_ok else 'positive'} and finite, got {value!r}")
    return v


def _capacity(owner: str, value):
    """None, one positive capacity (float) or one per device (tuple of floats), N."""
    if value is None or np.ndim(value) == 0:
        return _positive_or_none(owner, "capacity", value)
    values = tuple(_positive_or_none(owner, "capacity", v) for v in np.ravel(np.asarray(value, dtype=object)))
    if not values or any(v is None for v in values):
        raise ValueError(f"{owner}.capacity must be a positive number or one per device, got {value!r}")
    return values


def _steps(owner: str, name: str, value: float, timestep: float) -> int:
    """``value`` as a whole number of physics steps (a clear error naming the field otherwise)."""
    k = int(round(value / timestep))
    if abs(k * timestep - value) > 1e-9 * max(value, timestep):
        raise ValueError(f"{owner}.{name} = {value:g} s must be a whole multiple of the physics step {timestep:g} s")
    return k


@dataclass(frozen=True)
class ActuatorSpec:
    """The building's actuators.

    Attributes
    ----------
    capacity : float or tuple of float, N, optional
        Force capacity |f_i| ≤ capacity of each device (MJCF ``ctrlrange`` on the command and ``forcerange``
        on the force): one value for every device, or one per device (a tuple of n values, e.g. a share of
        each storey's weight m_i g). None: unlimited (the paper). The ASCE 20-storey benchmark's devices are
        sized per storey at a few % of the storey weight; :meth:`with_capacity_ratio` helps state it that way.
    time_constant : float, s, optional
        First-order actuator dynamics τ ḟ + f = f_cmd (``dyntype="filterexact" dynprm="τ"``, integrated
        exactly). None: instantaneous.
    delay : float, s
        Pure input delay (MuJoCo 4 actuator ``delay`` with ``nsample`` = delay / h). A whole multiple of the
        physics step; 0: none.
    stroke : float, m, optional
        Travel limit of the AMD relative to the roof (a joint range on ``amd_joint``). Only for ``"amd"``.
    placement : {"ground", "interstorey", "amd"}
    amd_mass_ratio : float
        AMD mass over the building's total mass (``"amd"`` only). Default 0.01.
    amd_frequency : float, Hz, optional
        Frequency of the AMD's spring to the roof, √(k_a/m_a)/2π (``"amd"`` only). None: no spring.
    amd_damping_ratio : float
        Damping ratio of the AMD's spring-damper (``"amd"`` only, with a frequency). Default 0.
    """

    capacity: float | None = None
    time_constant: float | None = None
    delay: float = 0.0
    stroke: float | None = None
    placement: str = "ground"
    amd_mass_ratio: float = 0.01
    amd_frequency: float | None = None
    amd_damping_ratio: float = 0.0

    def __post_init__(self):
        o = "ActuatorSpec"
        if self.placement not in PLACEMENTS:
            raise ValueError(f"{o}.placement must be one of {', '.join(PLACEMENTS)}; got {self.placement!r}")
        object.__setattr__(self, "capacity", _capacity(o, self.capacity))
        object.__setattr__(self, "time_constant", _positive_or_none(o, "time_constant", self.time_constant))
        object.__setattr__(self, "delay", _positive_or_none(o, "delay", self.delay, zero_ok=True))
        object.__setattr__(self, "stroke", _positive_or_none(o, "stroke", self.stroke))
        object.__setattr__(self, "amd_frequency", _positive_or_none(o, "amd_frequency", self.amd_frequency))
        object.__setattr__(self, "amd_damping_ratio",
                           _positive_or_none(o, "amd_damping_ratio", self.amd_damping_ratio, zero_ok=True))  # fmt: skip
        try:
            ratio = float(self.amd_mass_ratio)
        except (TypeError, ValueError):
            raise ValueError(f"{o}.amd_mass_ratio must be a number, got {self.amd_mass_ratio!r}") from None
        if not (math.isfinite(ratio) and ratio > 0):
            raise ValueError(f"{o}.amd_mass_ratio must be > 0 (the AMD mass), got {self.amd_mass_ratio!r}")
        object.__setattr__(self, "amd_mass_ratio", ratio)
        if self.stroke is not None and self.placement != "amd":
            raise ValueError(f"{o}.stroke applies to the 'amd' placement only (got placement {self.placement!r})")

    @property
    def ideal(self) -> bool:
        """True for the paper's idealisation (ground, unlimited, instantaneous, no delay)."""
        return self == IDEAL_ACTUATORS

    def delay_steps(self, timestep: float) -> int:
        """The delay in physics steps (raises naming ``delay`` when it is not a whole multiple of the step)."""
        return _steps("ActuatorSpec", "delay", self.delay, timestep) if self.delay > 0 else 0

    def check(self, timestep: float) -> None:
        """Validate against the physics step ``timestep`` s (before any simulation starts)."""
        self.delay_steps(timestep)

    def with_capacity_ratio(self, ratio: float, weight) -> "ActuatorSpec":
        """A copy with capacity = ``ratio`` × ``weight`` (N), e.g. 0.1 of a storey weight; ``weight`` may be
        one value or one per device (e.g. the storey weights m_i g, (n,) N)."""
        import dataclasses

        w = np.asarray(weight, float)
        cap = float(ratio) * float(w) if w.ndim == 0 else tuple(float(ratio) * w.ravel())
        return dataclasses.replace(self, capacity=cap)

    def capacities(self, m: int) -> np.ndarray | None:
        """The capacity of each of ``m`` devices, (m,) N (None: unlimited); an error naming ``capacity`` when
        a per-device capacity does not have ``m`` values."""
        if self.capacity is None:
            return None
        c = np.atleast_1d(np.asarray(self.capacity, float))
        if c.size not in (1, m):
            raise ValueError(f"ActuatorSpec.capacity has {c.size} values, expected 1 or {m} (one per device)")
        return np.array(np.broadcast_to(c, (m,)))

    def command_map(self, n: int) -> np.ndarray:
        """T (m, n): device commands f = T U for the net storey forces U (m devices)."""
        if self.placement == "ground":
            return np.eye(n)
        if self.placement == "interstorey":
            return np.triu(np.ones((n, n)))  # f_i = Σ_{j≥i} U_j
        row = np.zeros((1, n))
        row[0, -1] = -1.0  # the AMD pushes itself with f and the roof with −f
        return row

    def force_map(self, n: int) -> np.ndarray:
        """S (n, m): net storey forces U = S f delivered by device forces f."""
        if self.placement == "ground":
            return np.eye(n)
        if self.placement == "interstorey":
            return np.eye(n) - np.eye(n, k=1)  # U_i = f_i − f_{i+1}
        col = np.zeros((n, 1))
        col[-1, 0] = -1.0
        return col

    def amd_mass(self, structure) -> float:
        """m_a, kg: ``amd_mass_ratio`` × the total storey mass of ``structure``."""
        return self.amd_mass_ratio * float(np.sum(np.diag(structure.M)))

    def augmented(self, structure, amd_height: float = 1.0):
        """The linear model of the building with its active mass damper, n + 1 DOFs q = [d; x_a].

        d relative to the ground, x_a the AMD's displacement relative to the roof (``amd_joint``). The AMD's
        absolute acceleration is ẍg + d̈_n + ẍ_a, so

            M_a = [[M + m_a e_n e_nᵀ, m_a e_n], [m_a e_nᵀ, m_a]],  C_a = blkdiag(C, c_a),  K_a = blkdiag(K, k_a),
            M_a q̈ + C_a q̇ + K_a q = e_{n+1} f + [I; 0] ω0 − M_a [1; 0] ẍg,

        k_a = m_a (2π f_a)², c_a = 2 ζ_a m_a (2π f_a) (zero without ``amd_frequency``). Returned as a
        :class:`~dobc_mj.model.structure.Structure` (Bω = M_a [1; 0]) whose last DOF is the AMD: its
        ``state_space()`` B column n+1 is the AMD force f.
        """
        if self.placement != "amd":
            raise ValueError(f"ActuatorSpec.augmented: the placement is {self.placement!r}, not 'amd'")
        from dobc_mj.model.structure import Structure

        n = structure.n
        m_a = self.amd_mass(structure)
        w = 0.0 if self.amd_frequency is None else 2 * math.pi * self.amd_frequency
        M = np.zeros((n + 1, n + 1))
        M[:n, :n] = structure.M
        M[n - 1, n - 1] += m_a
        M[n - 1, n] = M[n, n - 1] = M[n, n] = m_a
        C = np.zeros((n + 1, n + 1))
        C[:n, :n] = structure.C
        C[n, n] = 2 * self.amd_damping_ratio * m_a * w
        K = np.zeros((n + 1, n + 1))
        K[:n, :n] = structure.K
        K[n, n] = m_a * w * w
        r = np.append(np.ones(n), 0.0)
        heights = np.append(np.asarray(structure.heights, float), amd_height)
        return Structure(M, C, K, B_omega=M @ r, heights=heights, name=f"{structure.name} + AMD")

    def describe(self) -> str:
        """One line for reports."""
        parts = [self.placement]
        if self.capacity is None:
            parts.append("unlimited")
        elif isinstance(self.capacity, tuple):
            parts.append("capacity " + ", ".join(f"{c:.4g}" for c in self.capacity) + " N")
        else:
            parts.append(f"capacity {self.capacity:.4g} N")
        if self.time_constant is not None:
            parts.append(f"lag τ = {self.time_constant:g} s")
        if self.delay > 0:
            parts.append(f"delay {self.delay:g} s")
        if self.placement == "amd":
            parts.append(f"AMD mass ratio {self.amd_mass_ratio:g}")
        return ", ".join(parts)


#: The paper's actuators: one per storey against the ground, unlimited and instantaneous.
IDEAL_ACTUATORS = ActuatorSpec()


@dataclass(frozen=True)
class SensorSpec:
    """The building's instruments.

    The MJCF always holds the absolute floor accelerometers ``acc_i``, the ground accelerometer
    ``ground_acc`` and the displacement / velocity sensors ``d_i`` / ``v_i``; this spec sets their delay and
    sampling (MuJoCo 4 ``delay``/``nsample``/``interval``) and the noise the testbed adds (MuJoCo stores a
    sensor's ``noise`` but does not add it).

    Attributes
    ----------
    noise_acc : float, m/s²
        Standard deviation of white Gaussian noise on ``acc_i`` and ``ground_acc``.
    noise_disp : float, m
        On ``d_i`` (e.g. 1e-3: 1 mm).
    noise_vel : float, m/s
        On ``v_i``.
    delay : float, s
        Delay of every sensor (whole multiple of the physics step; 0: none).
    interval : float, s
        Sampling period of every sensor (whole multiple of the physics step; 0: every step).
    seed : int, optional
        Seed of the testbed's noise generator (``numpy.random.default_rng(seed)``); the same seed gives the
        same noise.
    state_from_sensors : bool
        Full-state controllers (``Controller.wants == ()``) receive d, ḋ from the displacement / velocity
        sensors ``d_i``, ``v_i`` (with this spec's noise, delay and interval) instead of the true state.
        Default False: they read the true, noiseless state.
    """

    noise_acc: float = 0.0
    noise_disp: float = 0.0
    noise_vel: float = 0.0
    delay: float = 0.0
    interval: float = 0.0
    seed: int | None = None
    state_from_sensors: bool = False

    def __post_init__(self):
        o = "SensorSpec"
        for name in ("noise_acc", "noise_disp", "noise_vel", "delay", "interval"):
            object.__setattr__(self, name, _positive_or_none(o, name, getattr(self, name), zero_ok=True))
        if self.seed is not None and (not isinstance(self.seed, (int, np.integer)) or self.seed < 0):
            raise ValueError(f"{o}.seed must be a non-negative integer, got {self.seed!r}")

    @property
    def noisy(self) -> bool:
        return bool(self.noise_acc or self.noise_disp or self.noise_vel)

    def delay_steps(self, timestep: float) -> int:
        return _steps("SensorSpec", "delay", self.delay, timestep) if self.delay > 0 else 0

    def interval_steps(self, timestep: float) -> int:
        return _steps("SensorSpec", "interval", self.interval, timestep) if self.interval > 0 else 0

    def check(self, timestep: float) -> None:
        """Validate against the physics step ``timestep`` s (before any simulation starts)."""
        self.delay_steps(timestep)
        self.interval_steps(timestep)

    def rng(self) -> np.random.Generator:
        """The noise generator of one episode (the same sequence for the same seed)."""
        return np.random.default_rng(self.seed)


#: Noiseless, undelayed instruments sampled every step: the paper's full-state feedback.
FULL_STATE = SensorSpec()
