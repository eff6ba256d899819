"""The simulation layer: the MuJoCo building on a moving ground, open or closed loop.

This module, :mod:`dobc_mj.physics.kernels`, :mod:`dobc_mj.physics.batch` and the Gymnasium env are the only
code that touches ``MjData``. Everything is read and written through element names (``x_i``, ``u_i``,
``ground_drive``, ``acc_i``), resolved once into a public :class:`Layout`.

Input discretisation (so that the error measured against :mod:`dobc_mj.physics.reference` is the integrator's),
held by :class:`EpisodeInput`:

* ground acceleration — the activation of ``ground_drive`` equals a(t_k) at every physics step and its
  control is the slope (a(t_{k+1}) − a(t_k))/h, so RK4 sees the piecewise-linear record *exactly* at every
  stage time;
* control forces U — held over a control period (zero-order hold), as a real digital controller does;
* exogenous disturbance ω0 — sampled at the middle of each physics step and held over it (second order).

One definition each: the control period's physics (:func:`dobc_mj.physics.kernels.advance`, compiled or
plain), the divergence rule (:func:`divergence_of`, guarded by :func:`dobc_mj.physics.kernels.needs_check`)
and the env's reward terms (:func:`dobc_mj.physics.kernels.reward_terms`).
"""

from __future__ import annotations

import dataclasses
import time as _time
from dataclasses import dataclass, field

import mujoco
import mujoco.rollout
import numpy as np

from dobc_mj.control.base import Controller
from dobc_mj.model.disturbance import Exosystem
from dobc_mj.model.structure import Structure
from dobc_mj.physics.kernels import MAX_FORCE, SimKernel
from dobc_mj.physics.mjcf import building_xml

__all__ = ["ShearFrameSim", "SimResult", "Divergence", "Layout", "EpisodeInput", "EnvSample", "divergence_of",
           "model_matrices", "physics_model", "skip_unused_stages", "DEFAULT_TIMESTEP", "MAX_FORCE"]  # fmt: skip

DEFAULT_TIMESTEP = 1e-3  # s: RK4 at 1 ms reproduces the exact solution to ~3e-9 relative RMS
_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
_BADCTRL = int(mujoco.mjtWarning.mjWARN_BADCTRL)


def physics_model(xml: str) -> mujoco.MjModel:
    """``xml`` compiled for stepping: without its drawing-only geoms and with the unused pipeline stages off
    (:func:`skip_unused_stages`). The numbers are bit-identical to the full model's (tested).

    A geom is drawing-only when it has no mass (``mass="0"``: it adds nothing to its body's inertia), cannot
    collide (``contype`` = ``conaffinity`` = 0), takes no fluid force and nothing else in the MJCF names it (a
    sensor, a contact pair, a tendon's wrap) — the columns of the generated buildings. MuJoCo still places
    every geom at every stage of every step; the paper's building has 16 columns beside its 5 slabs, a tenth
    of a step's instructions.
    """
    spec = mujoco.MjSpec.from_string(xml)
    for geom in list(spec.geoms):
        # a name quoted twice is referenced by something (a sensor, a contact pair, a tendon's wrap): kept
        referenced = bool(geom.name) and xml.count(f'"{geom.name}"') > 1
        if geom.mass == 0 and geom.contype == 0 and geom.conaffinity == 0 and geom.fluid_ellipsoid == 0 \
                and not referenced:  # fmt: skip
            spec.delete(geom)
    model = spec.compile()
    skip_unused_stages(model)
    return model


def skip_unused_stages(model: mujoco.MjModel) -> int:
    """Switch off the pipeline stages ``model`` cannot use; returns the disable bits it set.

    Collision detection is off when no geom pair can touch (every ``contype`` bit misses every
    ``conaffinity`` bit, no explicit ``<pair>``, no flex) and the constraint solver when, besides, nothing can
    be constrained (no equality, no limited joint or tendon, no friction loss). Both stages then produce
    nothing, so every result is bit-identical (tested) — and a step of the paper's building costs about a
    third less: with RK4 MuJoCo runs the broad phase and the constraint assembly four times a step.
    A model that declares a contact, a limit (the mass damper's stroke) or an equality keeps both stages.
    """
    D = mujoco.mjtDisableBit
    bits = 0
    types = int(np.bitwise_or.reduce(model.geom_contype)) if model.ngeom else 0
    affinities = int(np.bitwise_or.reduce(model.geom_conaffinity)) if model.ngeom else 0
    if model.npair == 0 and model.nflex == 0 and types & affinities == 0:
        bits |= int(D.mjDSBL_CONTACT)
        constrained = (model.neq > 0 or bool(np.any(model.jnt_limited)) or bool(np.any(model.tendon_limited))
                       or bool(np.any(model.dof_frictionloss)) or bool(np.any(model.tendon_frictionloss)))  # fmt: skip
        if not constrained:
            bits |= int(D.mjDSBL_CONSTRAINT)
    model.opt.disableflags |= bits
    return bits


@dataclass(frozen=True)
class Divergence:
    """Where and why a run was stopped: at ``time`` s, storey ``storey`` (1-based), ``value`` m."""

    time: float
    storey: int
    value: float
    reason: str

    def __str__(self) -> str:
        return f"diverged at t = {self.time:.3f} s on storey {self.storey}: {self.reason}"


def divergence_of(t: float, d: np.ndarray, warnings: np.ndarray, limit: float, U=None) -> Divergence | None:
    """The one divergence rule: a :class:`Divergence` if the state at ``t`` (or the requested force) ran away.

    Parameters
    ----------
    t : float, s
    d : (n,) ndarray, m
        Storey displacements relative to the ground.
    warnings : ndarray
        ``MjData.warning.number`` (MuJoCo's counters: a non-finite/huge acceleration or control).
    limit : float, m
        |d_i| above this is a divergence (default of the simulation: the building's height).
    U : (n,) array_like, N, optional
        The requested forces: non-finite or above :data:`MAX_FORCE` is a divergence.
    """
    for w, what in ((_BADQACC, "acceleration"), (_BADCTRL, "control")):
        if warnings[w] > 0:
            i = int(np.nanargmax(np.where(np.isfinite(d), np.abs(d), np.inf)))
            return Divergence(t, i + 1, float(d[i]), f"MuJoCo reported a non-finite or huge {what}")
    bad = ~np.isfinite(d)
    if bad.any():
        i = int(np.argmax(bad))
        return Divergence(t, i + 1, float(d[i]), "non-finite displacement")
    over = np.abs(d) > limit
    if over.any():
        i = int(np.argmax(np.abs(d)))
        return Divergence(t, i + 1, float(d[i]), f"|d_{i + 1}| = {abs(d[i]):.3g} m exceeds the divergence limit {limit:g} m")
    if U is not None:
        U = np.asarray(U, float)
        huge = ~np.isfinite(U) | (np.abs(U) > MAX_FORCE)
        if huge.any():
            i = int(np.argmax(huge))
            return Divergence(t, i + 1, float(d[i]),
                              f"the controller asked for a non-finite or huge force on storey {i + 1}: {U[i]:.3g} N")
    return None


@dataclass(frozen=True)
class Layout:
    """MuJoCo addresses of the building's named elements, resolved once per model.

    Attributes
    ----------
    n : int
    qadr, vadr : (n,) int — qpos / qvel addresses of the storey joints ``x_i``
    g_qadr, g_vadr : int — of ``ground_joint``
    u_ids : (m,) int — the device actuators: ``u_i`` (m = n; ground or inter-storey) or ``u_amd`` (m = 1)
    drive_id, drive_act : int — actuator ``ground_drive`` and its activation address
    acc_adr, drift_adr : (n,) int — sensordata addresses of ``acc_i`` (x component) and ``drift_i``
    gacc_adr : int — of ``ground_acc``
    amd_qadr, amd_vadr : int — qpos / qvel addresses of ``amd_joint`` (−1 without an active mass damper)
    """

    n: int
    qadr: np.ndarray
    vadr: np.ndarray
    g_qadr: int
    g_vadr: int
    u_ids: np.ndarray
    drive_id: int
    drive_act: int
    acc_adr: np.ndarray
    drift_adr: np.ndarray
    gacc_adr: int
    amd_qadr: int = -1
    amd_vadr: int = -1

    @property
    def m(self) -> int:
        """Number of devices (actuators the controllers command)."""
        return int(self.u_ids.size)

    @classmethod
    def of(cls, model: mujoco.MjModel, n: int) -> "Layout":
        joints = [model.joint(f"x_{i + 1}") for i in range(n)]
        g = model.joint("ground_joint")
        drive = model.actuator("ground_drive")

        def sensor(name):
            return int(model.sensor_adr[model.sensor(name).id])

        try:
            amd = model.joint("amd_joint")
        except KeyError:
            amd = None
        if amd is not None:
            u_ids = np.array([model.actuator("u_amd").id])
            amd_q, amd_v = int(model.jnt_qposadr[amd.id]), int(model.jnt_dofadr[amd.id])
        else:
            u_ids = np.array([model.actuator(f"u_{i + 1}").id for i in range(n)])
            amd_q = amd_v = -1

        return cls(
            n=n,
            qadr=np.array([model.jnt_qposadr[j.id] for j in joints]),
            vadr=np.array([model.jnt_dofadr[j.id] for j in joints]),
            g_qadr=int(model.jnt_qposadr[g.id]),
            g_vadr=int(model.jnt_dofadr[g.id]),
            u_ids=u_ids,
            drive_id=int(drive.id),
            drive_act=int(model.actuator_actadr[drive.id]),
            acc_adr=np.array([sensor(f"acc_{i + 1}") for i in range(n)]),
            drift_adr=np.array([sensor(f"drift_{i + 1}") for i in range(n)]),
            gacc_adr=sensor("ground_acc"),
            amd_qadr=amd_q,
            amd_vadr=amd_v,
        )

    def packed(self) -> np.ndarray:
        """The layout as one int64 vector for the kernels:
        [n, g_qadr, g_vadr, drive_id, drive_act, gacc_adr, m, qadr, vadr, acc_adr, drift_adr, u_ids]."""
        head = [self.n, self.g_qadr, self.g_vadr, self.drive_id, self.drive_act, self.gacc_adr, self.m]
        return np.concatenate([np.array(head), self.qadr, self.vadr, self.acc_adr, self.drift_adr,
                               self.u_ids]).astype(np.int64)  # fmt: skip

    def force_bounds(self, model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) (m,) N of the device actuators (±inf where not force-limited)."""
        lim = model.actuator_forcelimited[self.u_ids].astype(bool)
        rng = model.actuator_forcerange[self.u_ids]
        return np.where(lim, rng[:, 0], -np.inf), np.where(lim, rng[:, 1], np.inf)


@dataclass(frozen=True)
class EpisodeInput:
    """What drives an episode, on the physics grid t_p = p h.

    Attributes
    ----------
    a : (P + 1,) m/s² — ground acceleration at the physics steps
    slope : (P,) m/s³ — (a_{p+1} − a_p) / h, the control of ``ground_drive``
    w0 : (P, n) N or None — ω0 at the middle of each physics step
    sub : int — physics steps per control period
    nctrl : int — control periods (P = nctrl · sub)
    h : float, s — physics step
    """

    a: np.ndarray
    slope: np.ndarray
    w0: np.ndarray | None
    sub: int
    nctrl: int
    h: float
    w0_rows: np.ndarray = field(repr=False)  # w0, or an empty (0, n) array: what the kernels take

    @classmethod
    def build(cls, ground_acc, h: float, control_period: float | None, exosystem: Exosystem | None,
              n: int) -> "EpisodeInput":  # fmt: skip
        a = np.asarray(ground_acc, float)
        if a.ndim != 1 or a.size < 2:
            raise ValueError("ground_acc must be a 1-D array with at least two samples")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"ground_acc has a non-finite sample at index {int(np.argmax(~np.isfinite(a)))}")
        dt_c = h if control_period is None else float(control_period)
        sub = int(round(dt_c / h))
        if sub < 1 or abs(sub * h - dt_c) > 1e-9 * dt_c:
            raise ValueError(f"control period {dt_c} s must be a whole multiple of the physics step {h} s")
        nctrl = (a.size - 1) // sub
        nphys = nctrl * sub
        a = a[: nphys + 1]
        w0 = exosystem.omega0((np.arange(nphys) + 0.5) * h) if exosystem is not None else None
        return cls(a=a, slope=np.diff(a) / h, w0=w0, sub=sub, nctrl=nctrl, h=h,
                   w0_rows=w0 if w0 is not None else np.zeros((0, n)))

    @property
    def control_period(self) -> float:
        return self.sub * self.h

    def rollout_controls(self, model: mujoco.MjModel, layout: Layout) -> tuple[np.ndarray, int]:
        """(control (P, ncols), control_spec) of ``mujoco.rollout`` for the uncontrolled episode."""
        cspec = mujoco.mjtState.mjSTATE_CTRL
        ncols = model.nu
        if self.w0 is not None:
            cspec = cspec | mujoco.mjtState.mjSTATE_QFRC_APPLIED
            ncols += model.nv
        control = np.zeros((self.slope.size, ncols))
        control[:, layout.drive_id] = self.slope
        if self.w0 is not None:
            control[:, model.nu + layout.vadr] = self.w0
        return control, cspec


@dataclass(frozen=True)
class EnvSample:
    """One env step as the simulation measured it (arrays owned by the caller).

    ``d``, ``d_dot``, ``drift`` (n,) at t_{k+1}; ``acc_abs``, ``U`` (applied net storey forces), ``omega0``
    (n,) and ``ground_acc`` at t_k with U applied; reward terms; ``divergence`` or None; ``device_force`` (m,)
    N, the force of each device (``actuator_force`` of ``u_i`` / ``u_amd``).
    """

    d: np.ndarray
    d_dot: np.ndarray
    drift: np.ndarray
    acc_abs: np.ndarray
    U: np.ndarray
    omega0: np.ndarray
    ground_acc: float
    r_drift: float
    r_acc: float
    r_ctrl: float
    divergence: Divergence | None
    device_force: np.ndarray | None = None


@dataclass
class SimResult:
    """One simulated run, sampled at the control period.

    Attributes
    ----------
    t : (N,) s
    d, d_dot : (N, n) m, m/s — storey displacement and velocity relative to the ground
    acc_abs : (N, n) m/s² — absolute storey acceleration (accelerometer ``acc_i``, x axis)
    drift : (N, n) m — inter-storey drift d_i − d_{i−1} (tendon ``drift_i``)
    base_shear : (N,) N — force in the structural elements attached to the ground (springs + dampers);
        see also :attr:`inertial_base_shear`
    U : (N, n) N — net storey force applied by the actuators over [t_k, t_k+1) (after force limits):
        U = S f (``ActuatorSpec.force_map``)
    U_request : (N, n) N or None — the force the controller commanded at t_k (before force limits; zero
        uncontrolled), as net storey forces (a controller that commands its devices, f_req: S f_req)
    device_force : (N, m) N — the force of each of the m devices over [t_k, t_k+1): ``actuator_force`` of
        ``u_i`` (ground / inter-storey devices, m = n) or of ``u_amd`` (the AMD pushes its mass with f and the
        roof with −f, m = 1). Equal to U for ground devices.
    device_velocity : (N, m) m/s — velocity across each device: ḋ_i (ground), the drift rate ḋ_i − ḋ_{i−1}
        (inter-storey), the AMD's velocity relative to the roof (AMD). The power of device l is f_l v_l.
    device_stroke : (N, m) m — displacement across each device (d_i, the drift δ_i, or the AMD's stroke)
    measurements : dict of (N, ...) arrays — the sensor readings a controller asked for (``Controller.wants``)
    omega0 : (N, n) N — exogenous disturbance applied
    ground_acc, ground_vel, ground_disp : (N,) — the moving base (m/s², m/s, m)
    diagnostics : dict of (N, ...) arrays — the controller's internal signals (``s``, ``omega0_hat``, …)
    divergence : Divergence or None
    controller : str
    wall_time : float, s
    masses, heights : (n,) — of the simulated plant (kg, m)
    compiled_periods : int — control periods the closed loop ran in a compiled kernel (the controller's
        :meth:`~dobc_mj.control.base.Controller.compiled_law`); the others called the controller from Python
    """

    t: np.ndarray
    d: np.ndarray
    d_dot: np.ndarray
    acc_abs: np.ndarray
    drift: np.ndarray
    base_shear: np.ndarray
    U: np.ndarray
    omega0: np.ndarray
    ground_acc: np.ndarray
    ground_vel: np.ndarray
    ground_disp: np.ndarray
    U_request: np.ndarray | None = None
    device_force: np.ndarray | None = None
    device_velocity: np.ndarray | None = None
    device_stroke: np.ndarray | None = None
    measurements: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)
    divergence: Divergence | None = None
    controller: str = "uncontrolled"
    wall_time: float = 0.0
    masses: np.ndarray | None = None
    heights: np.ndarray | None = None
    compiled_periods: int = 0

    @property
    def diverged(self) -> bool:
        return self.divergence is not None

    @property
    def inertial_base_shear(self) -> np.ndarray:
        """(N,) N — Σ m_i ẍ_ai: the total horizontal force the foundation takes (ASCE benchmark definition;
        it includes the actuators' reactions, unlike :attr:`base_shear`)."""
        return self.acc_abs @ self.masses

    @property
    def drift_ratio(self) -> np.ndarray:
        """(N, n) — inter-storey drift over storey height."""
        return self.drift / self.heights

    @property
    def d_abs(self) -> np.ndarray:
        """(N, n) m — absolute storey displacement."""
        return self.d + self.ground_disp[:, None]


def _first_warned_step(state: np.ndarray, ctrl: np.ndarray, h: float) -> int:
    """The first step of a rollout MuJoCo warned about: a non-finite or huge (> mjMAXVAL) control, which it
    zeroes, or a state it reset (its time falls back) or that is not finite; 0 when none can be found."""
    steps = np.arange(state.shape[0])
    bad = (~np.isfinite(ctrl) | (np.abs(ctrl) > MAX_FORCE) | ~np.all(np.isfinite(state), axis=1)
           | (np.abs(state[:, 0] - (steps + 1) * h) > 0.5 * h))  # fmt: skip
    return int(np.argmax(bad)) if bad.any() else 0


class ShearFrameSim:
    """A structure in MuJoCo, shaken through its moving ground.

    Parameters
    ----------
    structure : Structure
        The *plant* (a perturbed structure for robustness studies; controllers keep their nominal model).
    timestep : float, s
        Physics step h.
    integrator : str
        MuJoCo integrator (default RK4: the most accurate for this smooth linear system).
    force_limit : float or (n,) array_like, N, optional
        Actuator saturation (MJCF ``forcerange``).
    divergence_limit : float, m, optional
        |d_i| above this stops the run and reports a divergence. Default: the building's total height.
    compiled : bool
        Run the step, and controllers that offer a :meth:`~dobc_mj.control.base.Controller.compiled_law`,
        in the numba kernels (default). False: the same step as plain Python and every controller called
        from Python each period — the same numbers (tested), slower. May be changed between episodes.

    Attributes
    ----------
    model, data : MjModel, MjData
    layout : Layout
        The named addresses.
    episode : EpisodeInput or None
        The current episode (after :meth:`begin`).
    k : int
        The current control period.
    """

    def __init__(
        self,
        structure: Structure,
        *,
        timestep: float = DEFAULT_TIMESTEP,
        integrator: str = "RK4",
        force_limit=None,
        divergence_limit: float | None = None,
        compiled: bool = True,
        devices=None,
        sensors=None,
    ):
        self.structure = structure
        self.n = n = structure.n
        self.devices, self.sensors = devices, sensors
        self.xml = building_xml(structure, timestep=timestep, integrator=integrator, force_limit=force_limit,
                                devices=devices, sensors=sensors)  # fmt: skip
        # device commands f = T U and delivered storey forces U = S f (None: the identity, ground devices)
        mapped = devices is not None and devices.placement != "ground"
        self._T = devices.command_map(n) if mapped else None
        self._S = devices.force_map(n) if mapped else None
        self.model = physics_model(self.xml)  # the MJCF minus drawing-only geoms (self.xml keeps them)
        if structure.hysteresis is not None:  # hysteretic storeys: MuJoCo runs their compiled callbacks
            from dobc_mj.physics.hysteresis import install_for

            install_for(structure)
        self.data = mujoco.MjData(self.model)
        self.h = float(timestep)
        self.divergence_limit = float(np.sum(structure.heights)) if divergence_limit is None else float(divergence_limit)
        self.layout = Layout.of(self.model, n)
        self.compiled = bool(compiled)
        self._kernels: dict[bool, SimKernel] = {}
        self.episode: EpisodeInput | None = None
        self.k = 0

    # ------------------------------------------------------------------ helpers
    @property
    def kernel(self) -> SimKernel:
        """The step functions bound to this model and data (compiled unless :attr:`compiled` is False or
        the kernels are not available; :attr:`SimKernel.compiled` says which)."""
        kern = self._kernels.get(self.compiled)
        if kern is None:
            kern = self._kernels[self.compiled] = SimKernel(self.model, self.data, self.layout, compiled=self.compiled)
        return kern

    def base_shear(self, d: np.ndarray, d_dot: np.ndarray) -> np.ndarray:
        """(N,) N — force in the structural elements attached to the ground for states (N, n)."""
        kg, _ = self.structure.spring_network("K")
        cg, _ = self.structure.spring_network("C")
        return d @ kg + d_dot @ cg

    def physics_grid(self, duration: float) -> np.ndarray:
        """Physics step times t_k = k h covering [0, duration]."""
        N = int(round(duration / self.h))
        if abs(N * self.h - duration) > 1e-9 * max(1.0, duration):
            N = int(np.floor(duration / self.h + 1e-9))
        return np.arange(N + 1) * self.h

    def ground_on_grid(self, motion, duration: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Physics grid t (N,) s over ``duration`` (default the record's) and ẍg(t) (N,) m/s² on it.

        ``motion`` is a :class:`~dobc_mj.model.ground_motion.GroundMotion`; between its samples the acceleration
        is linear, so on a grid that contains the record's samples nothing is lost or invented.
        """
        t = self.physics_grid(motion.duration if duration is None else duration)
        return t, np.asarray(motion.at(t), float)

    def run_record(self, motion, duration: float | None = None, **kwargs) -> SimResult:
        """:meth:`run` on a ground motion sampled at the physics grid (see :meth:`ground_on_grid`)."""
        return self.run(self.ground_on_grid(motion, duration)[1], **kwargs)

    def reset(self, ground_acc0: float = 0.0, d0=None, d_dot0=None) -> None:
        """Zero state at t = 0 with the ground at rest at x_g = 0 and ground acceleration ``ground_acc0``."""
        mujoco.mj_resetData(self.model, self.data)
        if d0 is not None:
            self.data.qpos[self.layout.qadr] = d0
        if d_dot0 is not None:
            self.data.qvel[self.layout.vadr] = d_dot0
        self.data.act[self.layout.drive_act] = ground_acc0

    # ------------------------------------------------------------------ stepping (shared by runs and the env)
    def begin(
        self,
        ground_acc: np.ndarray,
        *,
        control_period: float | None = None,
        exosystem: Exosystem | None = None,
        d0=None,
        d_dot0=None,
        noise_rng: np.random.Generator | None = None,
    ) -> int:
        """Start an episode; returns its number of control periods.

        Parameters
        ----------
        ground_acc : (N,) ndarray, m/s²
            Ground acceleration on the physics grid t_k = k h (see :meth:`ground_on_grid`).
        control_period : float, s
            A whole multiple of the physics step h (default h).
        exosystem : Exosystem, optional
            Exogenous disturbance ω0 applied to the storeys.
        d0, d_dot0 : (n,) array_like, optional
            Initial relative state (default rest).
        noise_rng : numpy.random.Generator, optional
            The generator of the sensors' noise in this episode (the env passes one drawn from its reset
            seed). Default: ``numpy.random.default_rng(SensorSpec.seed)``.
        """
        self.episode = ep = EpisodeInput.build(ground_acc, self.h, control_period, exosystem, self.n)
        self.k = 0
        if noise_rng is None:
            noise_rng = np.random.default_rng(None if self.sensors is None else self.sensors.seed)
        self._rng = noise_rng  # sensor noise
        self.reset(ep.a[0], d0, d_dot0)
        return ep.nctrl

    @property
    def sub(self) -> int:
        return self.episode.sub

    @property
    def nctrl(self) -> int:
        return self.episode.nctrl

    @property
    def control_period(self) -> float:
        return self.episode.control_period

    @property
    def time(self) -> float:
        """Time of the current control sample t_k, s."""
        return 0.0 if self.episode is None else self.k * self.episode.control_period

    @property
    def done(self) -> bool:
        return self.k >= self.episode.nctrl

    def relative_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Current (d, ḋ), (n,) each, m and m/s, relative to the ground (copies)."""
        return self.data.qpos[self.layout.qadr], self.data.qvel[self.layout.vadr]

    def clip_force(self, U: np.ndarray) -> np.ndarray:
        """U limited to the actuators' force range (what the actuators will apply, as net storey forces)."""
        if self._T is None:
            return self.clip_command(U)
        return self._S @ self.clip_command(self._T @ U)

    def clip_command(self, f: np.ndarray) -> np.ndarray:
        """Device commands f (m,) N limited to the devices' force range (what they will apply)."""
        lo, hi = self.kernel.lo, self.kernel.hi
        if not (np.isfinite(lo).any() or np.isfinite(hi).any()):
            return f
        return np.clip(f, lo, hi)

    @property
    def m(self) -> int:
        """Number of devices: n (ground or inter-storey) or 1 (an active mass damper)."""
        return self.layout.m

    #: Reading name → (sensor names with ``{i}`` for the storey, or one name). ``amd_disp`` / ``amd_vel``
    #: (1,) m, m/s: the active mass damper's stroke and velocity relative to the roof (AMD models only).
    READINGS = {"acc_abs": "acc_{i}", "ground_acc": "ground_acc", "d": "d_{i}", "v": "v_{i}",
                "amd_disp": "amd_disp", "amd_vel": "amd_vel"}  # fmt: skip
    _NOISE = {"acc_abs": "noise_acc", "ground_acc": "noise_acc", "d": "noise_disp", "v": "noise_vel",
              "amd_disp": "noise_disp", "amd_vel": "noise_vel"}  # fmt: skip

    def measure(self, names) -> dict[str, np.ndarray]:
        """The sensor readings ``names`` (keys of :data:`READINGS`) at the current time t_k, as the
        instruments give them: the ``meas_*`` sensors (delay, interval of :attr:`sensors`) when the model
        has them, plus the testbed's seeded Gaussian noise. A forward pass; nothing is stepped."""
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)
        out = {}
        for name in names:
            adr, std = self._reading(name)
            y = d.sensordata[adr]  # a copy (fancy indexing)
            if std > 0:
                y += self._rng.normal(0.0, std, y.shape)
            out[name] = y
        return out

    def _reading(self, name: str) -> tuple[np.ndarray, float]:
        """(sensordata addresses, noise std) of a reading, looked up by name once."""
        cache = self.__dict__.setdefault("_readings", {})
        hit = cache.get(name)
        if hit is None:
            pattern = self.READINGS.get(name)
            if pattern is None:
                raise ValueError(f"unknown reading {name!r}; expected one of {', '.join(self.READINGS)}")
            sensors = [pattern.format(i=i + 1) for i in range(self.n)] if "{i}" in pattern else [pattern]
            if name.startswith("amd_") and self.layout.amd_qadr < 0:
                raise ValueError(f"reading {name!r}: the model has no active mass damper (devices placement 'amd')")
            noise = self._NOISE[name]
            std = 0.0 if self.sensors is None else float(getattr(self.sensors, noise))
            hit = cache[name] = (np.array([self._sensor_adr(s) for s in sensors]), std)
        return hit

    def _sensor_adr(self, name: str) -> int:
        m = self.model
        try:
            s = m.sensor(f"meas_{name}")
        except KeyError:
            s = m.sensor(name)
        return int(m.sensor_adr[s.id])

    def device_command(self, U):
        """The devices' commands f (m,) N that realise the net storey forces ``U`` (n,) N (``u_i``'s ctrl;
        for an AMD, f = −U_n: see :mod:`dobc_mj.model.devices`)."""
        return U if U is None or self._T is None else self._T @ U

    def storey_forces(self, f: np.ndarray) -> np.ndarray:
        """The net storey forces (n,) N delivered by device forces ``f`` (m,) N."""
        return f if self._S is None else self._S @ f

    def _command_of(self, controller, U):
        """(device commands f (m,), storey-force request (n,)) of a controller's output ``U``: its devices'
        commands when it declares ``commands == "devices"``, else net storey forces mapped to the devices."""
        if U is None:
            return None, None
        U = np.asarray(U, float)
        if getattr(controller, "commands", "storeys") == "devices":
            if U.shape != (self.m,):
                raise ValueError(f"{getattr(controller, 'name', 'controller')} commands the devices: it must return "
                                 f"{self.m} device force(s) of shape ({self.m},), got {U.shape}")  # fmt: skip
            return U, self.storey_forces(U)
        if U.shape != (self.n,):
            raise ValueError(f"{getattr(controller, 'name', 'controller')} returned forces of shape {U.shape}, "
                             f"expected ({self.n},)")  # fmt: skip
        return self.device_command(U), U

    def _require_period(self) -> None:
        if self.episode is None or self.done:
            raise RuntimeError("the episode is over: call begin() again")

    def advance(self, U=None) -> dict:
        """Hold the storey forces ``U`` (n,) N over one control period and step the physics.

        Returns what the sensors saw at t_k with U applied: ``acc_abs`` (n,), ``drift`` (n,), ``ground_acc``,
        ``U`` (applied, after force limits) and ``omega0`` (n,).
        """
        self._require_period()
        Ua = None if U is None else np.asarray(U, float)
        if Ua is not None and Ua.shape != (self.n,):
            raise ValueError(f"U must have shape ({self.n},), got {Ua.shape}")
        smp = self.kernel.advance(self.episode, self.k, self.device_command(Ua))
        self.k += 1
        n, f = self.n, smp[2 * self.n : 2 * self.n + self.m].copy()
        return {"acc_abs": smp[:n].copy(), "drift": smp[n : 2 * n].copy(), "ground_acc": float(smp[4 * n]),
                "U": self.storey_forces(f), "device_force": f, "omega0": smp[3 * n : 4 * n].copy()}  # fmt: skip

    def env_step(self, action: np.ndarray, F: np.ndarray, dref: np.ndarray, weights, acc_ref: float) -> EnvSample:
        """The env's step: device commands f = clip(action, −1, 1) · F (m,) over one control period, the state
        after it and the reward terms (:func:`~dobc_mj.physics.kernels.reward_terms` with ``weights`` =
        (w_drift, w_acc, w_ctrl), drift scales ``dref`` (n,) m and ``acc_ref`` m/s²; the control term on the
        device forces over F)."""
        self._require_period()
        n = self.n
        a = np.ascontiguousarray(action, dtype=float)
        out = np.empty(6 * n + 4)
        par = np.array([weights[0], weights[1], weights[2], acc_ref, 0.0, self.divergence_limit])
        status = self.kernel.env_step(self.episode, self.k, a, F, dref, par, out)
        if status == 1:
            raise ValueError(f"action has a non-finite entry: {action}")
        self.k += 1
        divergence = self.check() if status == 2 else None  # status 0: the rule would find nothing
        # Views of this step's own buffer: nothing is shared with the env or other steps.
        f = out[4 * n : 4 * n + self.m]
        U = f if self._S is None else self._S @ f
        return EnvSample(out[:n], out[n : 2 * n], out[2 * n : 3 * n], out[3 * n : 4 * n], U,
                         out[5 * n : 6 * n], float(out[6 * n]), float(out[6 * n + 1]), float(out[6 * n + 2]),
                         float(out[6 * n + 3]), divergence, f)  # fmt: skip

    def check(self, U=None, *, command=None) -> Divergence | None:
        """A :class:`Divergence` if the current state (or the force ``U`` requested, once clipped to the
        actuators' capacity: a request beyond a finite capacity is not a divergence) has run away.
        ``command``: the request as device commands f (m,) instead of storey forces."""
        if command is not None:
            Uap = self.storey_forces(self.clip_command(np.asarray(command, float)))
        else:
            Uap = None if U is None else self.clip_force(np.asarray(U, float))
        return divergence_of(self.time, self.data.qpos[self.layout.qadr], self.data.warning.number,
                             self.divergence_limit, Uap)  # fmt: skip

    # ------------------------------------------------------------------ runs
    def run(
        self,
        ground_acc: np.ndarray,
        *,
        controller: Controller | None = None,
        control_period: float | None = None,
        exosystem: Exosystem | None = None,
        progress: bool = False,
    ) -> SimResult:
        """Simulate one episode.

        Parameters
        ----------
        ground_acc : (N,) ndarray, m/s²
            Ground acceleration at the physics grid t_k = k h (use :meth:`ground_on_grid`). The run lasts
            (N − 1) h, rounded down to whole control periods.
        controller : Controller, optional
            None: uncontrolled (stepped entirely in C by ``mujoco.rollout``).
        control_period : float, s, optional
            Multiple of h; default h.
        exosystem : Exosystem, optional
            The exogenous disturbance ω0 = V ξ applied to the storeys; None: no ω0.
        progress : bool
            Show a progress bar (closed loop only).
        """
        start = _time.perf_counter()
        self.begin(ground_acc, control_period=control_period, exosystem=exosystem)
        if controller is None:
            res = self._run_rollout()
        else:
            res = self._run_loop(controller, progress)
        res.wall_time = _time.perf_counter() - start
        return res

    def _alloc(self, N):
        n = self.n
        out = {k: np.zeros((N, n)) for k in ("d", "d_dot", "acc_abs", "drift", "U", "U_request", "omega0")} | {
            k: np.zeros(N) for k in ("ground_disp", "ground_vel", "ground_acc")
        }
        out["device_force"] = np.zeros((N, self.m))
        if self.layout.amd_qadr >= 0:
            out["amd"] = np.zeros((N, 2))  # the AMD's [stroke, velocity] relative to the roof
        return out

    def _device_motion(self, out) -> tuple[np.ndarray, np.ndarray]:
        """(stroke, velocity) (N, m) across each device (see :class:`SimResult`)."""
        amd = out.pop("amd", None)
        if amd is not None:
            return amd[:, :1].copy(), amd[:, 1:].copy()
        if self._S is None:
            return out["d"].copy(), out["d_dot"].copy()
        St = self._S.T  # inter-storey: the drift (rate) d_i − d_{i−1}
        return out["d"] @ St.T, out["d_dot"] @ St.T

    def _finish(self, out, N, diagnostics, divergence, name) -> SimResult:
        t = np.arange(N) * self.control_period
        out = {k: v[:N] for k, v in out.items()}
        if self._S is None:  # ground devices: the device forces are the storey forces (compiled paths fill U only)
            out["device_force"] = out["U"].copy()
        out["device_stroke"], out["device_velocity"] = self._device_motion(out)
        base_shear = self.base_shear(out["d"], out["d_dot"])
        if self.structure.hysteresis is not None:  # nonlinear springs: from the storeys' equilibrium, Σ(U + ω0 − m ẍa)
            base_shear = (out["U"] + out["omega0"] - out["acc_abs"] * np.diag(self.structure.M)).sum(axis=1)
        return SimResult(t=t, base_shear=base_shear,
                         diagnostics={k: np.asarray(v[:N]) for k, v in diagnostics.items()},
                         divergence=divergence, controller=name, masses=np.diag(self.structure.M).copy(),
                         heights=np.asarray(self.structure.heights).copy(), **out)  # fmt: skip

    def _record_state(self, k, out) -> None:
        """Row k of the state (d, ḋ, ground) from MjData."""
        d, lay = self.data, self.layout
        out["d"][k] = d.qpos[lay.qadr]
        out["d_dot"][k] = d.qvel[lay.vadr]
        out["ground_disp"][k] = d.qpos[lay.g_qadr]
        out["ground_vel"][k] = d.qvel[lay.g_vadr]
        if lay.amd_qadr >= 0:
            out["amd"][k] = d.qpos[lay.amd_qadr], d.qvel[lay.amd_vadr]

    def _record_sample(self, k, out, smp) -> None:
        """Row k of what the sensors saw at t_k (a kernel sample [acc, drift, f, ω0, ẍg])."""
        n = self.n
        out["acc_abs"][k] = smp[:n]
        out["drift"][k] = smp[n : 2 * n]
        f = out["device_force"][k] = smp[2 * n : 2 * n + self.m]
        out["U"][k] = self.storey_forces(f)
        out["omega0"][k] = smp[3 * n : 4 * n]
        out["ground_acc"][k] = smp[4 * n]

    def _final_sample(self, k, out):
        """Row k from MjData after a forward pass at the final state (nothing is stepped)."""
        d, lay = self.data, self.layout
        mujoco.mj_forward(self.model, d)
        self._record_state(k, out)
        out["acc_abs"][k] = d.sensordata[lay.acc_adr]
        out["drift"][k] = d.sensordata[lay.drift_adr]
        out["ground_acc"][k] = d.sensordata[lay.gacc_adr]
        out["device_force"][k] = d.actuator_force[lay.u_ids]
        out["U"][k] = self.storey_forces(out["device_force"][k])
        if self.episode.w0 is not None:
            out["omega0"][k] = self.episode.w0[-1]

    def _run_rollout(self) -> SimResult:
        """Uncontrolled episode stepped in C: no Python in the loop. Every physics step is taken by
        ``mujoco.rollout``; the rows are those of the control periods, as the closed loop records them."""
        m, d, lay, ep = self.model, self.data, self.layout, self.episode
        N, sub = ep.nctrl, ep.sub
        P = N * sub  # physics steps
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        state0 = np.zeros(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(m, d, state0, spec)
        control, cspec = ep.rollout_controls(m, lay)
        control = control[:P]
        state, sensordata = mujoco.rollout.rollout(m, [d], state0, control[None], control_spec=cspec)
        state, sensordata = state[0], sensordata[0]
        # Sensors of step p describe the state before it (t_p); the states are those after it (t_{p+1}).
        # Period k starts at step k·sub: its sample is that step's sensors, its state the one after step k·sub − 1.
        at = np.arange(N) * sub
        after = at + (sub - 1)
        out = self._alloc(N + 1)
        qpos_adr = 1  # FULLPHYSICS = [time, qpos, qvel, act, ...]
        qvel_adr = 1 + m.nq
        out["d"][1:] = state[after][:, qpos_adr + lay.qadr]
        out["d_dot"][1:] = state[after][:, qvel_adr + lay.vadr]
        out["ground_disp"][1:] = state[after, qpos_adr + lay.g_qadr]
        out["ground_vel"][1:] = state[after, qvel_adr + lay.g_vadr]
        if lay.amd_qadr >= 0:
            out["amd"][1:] = state[after][:, [qpos_adr + lay.amd_qadr, qvel_adr + lay.amd_vadr]]
        out["acc_abs"][:N] = sensordata[at][:, lay.acc_adr]
        out["drift"][:N] = sensordata[at][:, lay.drift_adr]
        out["ground_acc"][:N] = sensordata[at, lay.gacc_adr]
        if ep.w0 is not None:
            out["omega0"][:N] = ep.w0[at]
        mujoco.mj_setState(m, d, state[-1], spec)
        d.ctrl[lay.drive_id] = ep.slope[P - 1]
        self.k = self.nctrl
        self._final_sample(N, out)
        bad = ~np.isfinite(out["d"]) | (np.abs(out["d"]) > self.divergence_limit)
        warned = None
        if d.warning[_BADQACC].number or d.warning[_BADCTRL].number:  # MuJoCo zeroed a control or reset the state
            warned = _first_warned_step(state, control[:, lay.drive_id], self.h)
            bad[warned // sub + 1 :] = True  # the closed loop sees it at the next period's start
        if bad.any():
            k = int(np.argwhere(bad)[0][0])
            mujoco.mj_setState(m, d, state[k * sub - 1] if k > 0 else state0, spec)
            self.k = k
            divergence = self.check()
            if warned is not None and d.warning[_BADCTRL].number and not abs(ep.slope[warned]) <= MAX_FORCE:
                divergence = dataclasses.replace(divergence, reason=(
                    f"the ground acceleration changes by {ep.slope[warned] * self.h:.3g} m/s² in one step at "
                    f"t = {warned * self.h:.3f} s; MuJoCo rejects such a rate as a numerical blow-up (check the record)"))
            return self._finish(out, k, {}, divergence, "uncontrolled")
        return self._finish(out, N + 1, {}, None, "uncontrolled")

    def _run_loop(self, controller, progress) -> SimResult:
        nctrl = self.nctrl
        name = "uncontrolled" if controller is None else getattr(controller, "name", type(controller).__name__)
        if controller is not None:
            controller.reset(self.control_period)
        out = self._alloc(nctrl + 1)
        diagnostics: dict[str, np.ndarray] = {}
        d, lay, kern = self.data, self.layout, self.kernel
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=nctrl, desc=name, unit="step", mininterval=0.5, leave=False)
        divergence = None
        N = nctrl + 1
        U = None
        wants = tuple(getattr(controller, "wants", ()) or ())
        devcmd = getattr(controller, "commands", "storeys") == "devices"  # it commands the devices themselves
        # full-state controllers fed by the d_i, v_i sensors instead of the true state (SensorSpec)
        sensed = controller is not None and not wants and self.sensors is not None and self.sensors.state_from_sensors
        meas = {}
        reads = wants or (("d", "v") if sensed else None)
        k0 = self._run_compiled(controller, out, diagnostics, bar, meas, reads)
        limit = self.divergence_limit
        for k in range(k0, nctrl):
            dk = d.qpos[lay.qadr]
            vk = d.qvel[lay.vadr]
            if wants:  # output feedback: the controller reads its instruments first
                y = self.measure(wants)
                for key, val in y.items():
                    if key not in meas:
                        meas[key] = np.zeros((nctrl + 1,) + val.shape)
                    meas[key][k] = val
                controller.measure(y)
            if sensed:
                y = self.measure(("d", "v"))
                for key, val in y.items():
                    if key not in meas:
                        meas[key] = np.zeros((nctrl + 1,) + val.shape)
                    meas[key][k] = val
            if controller is not None:
                U = controller(k * self.control_period, *((y["d"], y["v"]) if sensed else (dk, vk)))
            f_cmd, Ua = self._command_of(controller, U)
            # the rule only when its guard fires (it returns None otherwise): the same result, cheaper
            if kern.needs_check(dk, limit) or (f_cmd is not None and not np.abs(self.clip_command(f_cmd)).max() <= MAX_FORCE):
                divergence = self.check(command=f_cmd)
                if divergence is not None:
                    N = k
                    break
            self._record_state(k, out)
            if controller is not None:
                for key, val in controller.diagnostics().items():
                    arr = diagnostics.get(key)
                    if arr is None:
                        arr = diagnostics[key] = np.zeros((nctrl + 1,) + np.shape(val))
                    arr[k] = val
            self._record_sample(k, out, kern.advance(self.episode, k, f_cmd))
            self.k += 1
            if controller is not None:
                out["U_request"][k] = Ua
                # what the actuators delivered, for observers (in the coordinates the controller commands)
                controller.applied((out["device_force"][k] if devcmd else out["U"][k]).copy())
            if bar is not None:
                bar.update(1)
        else:
            divergence = self.check()
            if divergence is None:
                self._final_sample(nctrl, out)
                if controller is not None:  # the controller's view of the final state, for the logs
                    if wants or sensed:
                        y = self.measure(wants or ("d", "v"))
                        for key, val in y.items():
                            meas[key][nctrl] = val
                        if wants:
                            controller.measure(y)
                    U = controller(nctrl * self.control_period, d.qpos[lay.qadr], d.qvel[lay.vadr])
                    out["U_request"][nctrl] = self._command_of(controller, U)[1]
                    for key, val in controller.diagnostics().items():
                        if key in diagnostics:
                            diagnostics[key][nctrl] = val
            else:
                N = nctrl
        if bar is not None:
            bar.close()
        res = self._finish(out, N, diagnostics, divergence, name)
        res.measurements = {key: val[:N] for key, val in meas.items()}
        res.compiled_periods = k0
        return res

    def _run_compiled(self, controller, out, diagnostics, bar, meas=None, reads=None) -> int:
        """Run what a compiled kernel can of the episode (a controller offering a
        :meth:`~dobc_mj.control.base.Controller.compiled_law`); return the first period left to the Python
        loop (0 when no kernel applies, ``nctrl`` when it ran the whole episode).

        ``reads`` (reading names, e.g. ``("d", "v")`` for a full-state law fed by its sensors, or a controller's
        :attr:`~dobc_mj.control.base.Controller.wants`): the law reads them as :meth:`measure` gives them — the
        noise drawn from this episode's generator in the same order, so the run equals the Python loop's, and
        the generator is left where the Python loop would leave it; ``meas`` receives their rows."""
        kern = self.kernel
        law = None if controller is None or not kern.compiled or self._T is not None else controller.compiled_law()
        if law is None:
            return 0
        nctrl, n = self.nctrl, self.n
        rows = {key: np.zeros((nctrl + 1, width)) for key, width in law.rows.items()}
        view = None
        if reads:  # the sensors plus noise, as measure(reads) gives them once a period
            found = [self._reading(name) for name in reads]
            adr = np.concatenate([a for a, _ in found]).astype(np.int64)
            stds = np.concatenate([np.full(a.size, std) for a, std in found])
            cols = np.flatnonzero(stds > 0)  # measure() draws each reading's noise in turn, each period
            rng_state = self._rng.bit_generator.state
            noise = np.zeros((nctrl, adr.size))
            if cols.size:
                noise[:, cols] = stds[cols] * self._rng.standard_normal((nctrl, cols.size))
            view = (adr, noise, np.zeros((nctrl + 1, adr.size)))
        started, state = controller.export_state()
        flag = np.array([1 if started else 0], np.int64)
        chunk = nctrl if bar is None else max(1, nctrl // 50)
        k = 0
        while k < nctrl:
            k1 = min(nctrl, k + chunk)
            kd = kern.run_law(law, self.episode, k, k1, self.divergence_limit, out, rows, state, flag, view)
            if bar is not None:
                bar.update(kd - k)
            k = kd
            if kd < k1:
                break
        self.k = k
        out["U_request"][:k] = rows["U"][:k]
        seen_d, seen_v = out["d"], out["d_dot"]  # what a full-state law read
        if view is not None:
            col = 0
            for name, (a, _) in zip(reads, found):
                meas[name] = view[2][:, col : col + a.size].copy()
                col += a.size
            if "d" in meas and "v" in meas and not getattr(controller, "wants", ()):
                seen_d, seen_v = meas["d"], meas["v"]
            if k < nctrl:  # the Python loop goes on from period k: the generator as after k periods
                self._rng.bit_generator.state = rng_state
                if cols.size and k:
                    self._rng.standard_normal((k, cols.size))
        if k > 0:  # leave the controller, and the logs, as its own calls would have
            last = {key: arr[k - 1].copy() for key, arr in rows.items()}
            last["x"] = np.concatenate((seen_d[k - 1], seen_v[k - 1]))
            controller.import_state(bool(flag[0]), state, last)
            parts = controller.compiled_diagnostics(seen_d[:k], seen_v[:k], {key: arr[:k] for key, arr in rows.items()})
            for key, val in parts.items():
                arr = rows.get(key)
                if arr is None:
                    arr = np.zeros((nctrl + 1,) + np.shape(val)[1:])
                    arr[:k] = val
                diagnostics[key] = arr
        return k


def model_matrices(model: mujoco.MjModel, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M, C, K of the storey DOFs read back from a compiled model.

    M from ``mj_fullM``; K and C as the response of ``qfrc_passive`` to unit storey displacements and
    velocities (the passive forces are linear, so this is exact to round-off).
    """
    data = mujoco.MjData(model)
    lay = Layout.of(model, n)
    adr, qadr = lay.vadr, lay.qadr
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    M = full[np.ix_(adr, adr)]
    K = np.zeros((n, n))
    C = np.zeros((n, n))
    for j in range(n):
        data.qpos[:] = 0
        data.qvel[:] = 0
        data.qpos[qadr[j]] = 1.0
        mujoco.mj_forward(model, data)
        K[:, j] = -data.qfrc_passive[adr]
        data.qpos[:] = 0
        data.qvel[adr[j]] = 1.0
        mujoco.mj_forward(model, data)
        C[:, j] = -data.qfrc_passive[adr]
    return M, C, K
