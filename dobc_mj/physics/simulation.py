"""The simulation layer: the MuJoCo building on a moving ground, open or closed loop.

This module and the Gymnasium env are the only code that touches ``MjData``. Everything is read and written
through element names (``x_i``, ``u_i``, ``ground_drive``, ``acc_i``).

Input discretisation (so that the error measured against :mod:`dobc_mj.physics.reference` is the integrator's):

* ground acceleration — the activation of ``ground_drive`` equals a(t_k) at every physics step and its
  control is the slope (a(t_{k+1}) − a(t_k))/h, so RK4 sees the piecewise-linear record *exactly* at every
  stage time;
* control forces U — held over a control period (zero-order hold), as a real digital controller does;
* exogenous disturbance ω0 — sampled at the middle of each physics step and held over it (second order).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import mujoco
import mujoco.rollout
import numpy as np

from dobc_mj.control.base import Controller
from dobc_mj.model.disturbance import Exosystem
from dobc_mj.physics.mjcf import building_xml
from dobc_mj.model.structure import Structure

__all__ = ["ShearFrameSim", "SimResult", "Divergence", "model_matrices", "DEFAULT_TIMESTEP"]

DEFAULT_TIMESTEP = 1e-3  # s: RK4 at 1 ms reproduces the exact solution to ~3e-9 relative RMS
_MAX_FORCE = 1e10  # N: MuJoCo treats larger controls as a numerical blow-up (mjMAXVAL) and zeroes them
_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
_BADCTRL = int(mujoco.mjtWarning.mjWARN_BADCTRL)


@dataclass(frozen=True)
class Divergence:
    """Where and why a run was stopped: at ``time`` s, storey ``storey`` (1-based), ``value`` m."""

    time: float
    storey: int
    value: float
    reason: str

    def __str__(self) -> str:
        return f"diverged at t = {self.time:.3f} s on storey {self.storey}: {self.reason}"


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
    U : (N, n) N — control force applied by the actuators over [t_k, t_k+1) (after force limits)
    omega0 : (N, n) N — exogenous disturbance applied
    ground_acc, ground_vel, ground_disp : (N,) — the moving base (m/s², m/s, m)
    diagnostics : dict of (N, ...) arrays — the controller's internal signals (``s``, ``omega0_hat``, …)
    divergence : Divergence or None
    controller : str
    wall_time : float, s
    masses, heights : (n,) — of the simulated plant (kg, m)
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
    diagnostics: dict = field(default_factory=dict)
    divergence: Divergence | None = None
    controller: str = "uncontrolled"
    wall_time: float = 0.0
    masses: np.ndarray | None = None
    heights: np.ndarray | None = None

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


def model_matrices(model: mujoco.MjModel, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M, C, K of the storey DOFs read back from a compiled model.

    M from ``mj_fullM``; K and C as the response of ``qfrc_passive`` to unit storey displacements and
    velocities (the passive forces are linear, so this is exact to round-off).
    """
    data = mujoco.MjData(model)
    adr = np.array([model.jnt_dofadr[model.joint(f"x_{i + 1}").id] for i in range(n)])
    qadr = np.array([model.jnt_qposadr[model.joint(f"x_{i + 1}").id] for i in range(n)])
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
    """

    def __init__(
        self,
        structure: Structure,
        *,
        timestep: float = DEFAULT_TIMESTEP,
        integrator: str = "RK4",
        force_limit=None,
        divergence_limit: float | None = None,
    ):
        self.structure = structure
        self.n = n = structure.n
        self.xml = building_xml(structure, timestep=timestep, integrator=integrator, force_limit=force_limit)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        if structure.hysteresis is not None:  # Bouc–Wen storeys: MuJoCo integrates z through mjcb_act_dyn
            from dobc_mj.physics.hysteresis import install_for

            install_for(structure)
        self.data = mujoco.MjData(self.model)
        self.h = float(timestep)
        self.divergence_limit = float(np.sum(structure.heights)) if divergence_limit is None else float(divergence_limit)
        m = self.model
        joints = [m.joint(f"x_{i + 1}") for i in range(n)]
        self._qadr = np.array([m.jnt_qposadr[j.id] for j in joints])
        self._vadr = np.array([m.jnt_dofadr[j.id] for j in joints])
        g = m.joint("ground_joint")
        self._g_qadr = int(m.jnt_qposadr[g.id])
        self._g_vadr = int(m.jnt_dofadr[g.id])
        self._u_ids = np.array([m.actuator(f"u_{i + 1}").id for i in range(n)])
        drive = m.actuator("ground_drive")
        self._drive_id = int(drive.id)
        self._drive_act = int(m.actuator_actadr[drive.id])

        def sensor_adr(name):
            return int(m.sensor_adr[m.sensor(name).id])

        self._acc_adr = np.array([sensor_adr(f"acc_{i + 1}") for i in range(n)])  # x component first
        self._drift_adr = np.array([sensor_adr(f"drift_{i + 1}") for i in range(n)])
        self._gacc_adr = sensor_adr("ground_acc")
        kg, _ = structure.spring_network("K")
        cg, _ = structure.spring_network("C")
        self._kg, self._cg = kg, cg

    # ------------------------------------------------------------------ helpers
    def _kernel(self):
        """The compiled kernels bound to this simulation (:class:`dobc_mj.physics.kernels.SimKernel`), or None."""
        kern = self.__dict__.get("_fast_kernel", False)
        if kern is False:
            from dobc_mj.physics.kernels import SimKernel

            kern = self._fast_kernel = SimKernel.for_sim(self)
        return kern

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
            self.data.qpos[self._qadr] = d0
        if d_dot0 is not None:
            self.data.qvel[self._vadr] = d_dot0
        self.data.act[self._drive_act] = ground_acc0

    # ------------------------------------------------------------------ stepping (shared by runs and the env)
    def begin(
        self,
        ground_acc: np.ndarray,
        *,
        control_period: float | None = None,
        exosystem: Exosystem | None = None,
        d0=None,
        d_dot0=None,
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
        """
        a = np.asarray(ground_acc, float)
        if a.ndim != 1 or a.size < 2:
            raise ValueError("ground_acc must be a 1-D array with at least two samples")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"ground_acc has a non-finite sample at index {int(np.argmax(~np.isfinite(a)))}")
        dt_c = self.h if control_period is None else float(control_period)
        sub = int(round(dt_c / self.h))
        if sub < 1 or abs(sub * self.h - dt_c) > 1e-9 * dt_c:
            raise ValueError(f"control period {dt_c} s must be a whole multiple of the physics step {self.h} s")
        self.sub = sub
        self.control_period = sub * self.h
        self.nctrl = (a.size - 1) // sub
        nphys = self.nctrl * sub
        self._a = a[: nphys + 1]
        self._slope = np.diff(self._a) / self.h
        self._w0 = exosystem.omega0((np.arange(nphys) + 0.5) * self.h) if exosystem is not None else None
        self.k = 0
        self.reset(a[0], d0, d_dot0)
        return self.nctrl

    @property
    def time(self) -> float:
        """Time of the current control sample t_k, s."""
        return self.k * self.control_period

    @property
    def done(self) -> bool:
        return self.k >= self.nctrl

    def relative_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Current (d, ḋ), (n,) each, m and m/s, relative to the ground (copies)."""
        return self.data.qpos[self._qadr], self.data.qvel[self._vadr]

    def clip_force(self, U: np.ndarray) -> np.ndarray:
        """U limited to the actuators' force range (what the actuators will apply)."""
        m = self.model
        lim = m.actuator_forcelimited[self._u_ids].astype(bool)
        if not lim.any():
            return U
        rng = m.actuator_forcerange[self._u_ids]
        return np.where(lim, np.clip(U, rng[:, 0], rng[:, 1]), U)

    def advance(self, U=None) -> dict:
        """Hold the storey forces ``U`` (n,) N over one control period and step the physics.

        Returns what the sensors saw at t_k with U applied: ``acc_abs`` (n,), ``drift`` (n,), ``ground_acc``,
        ``U`` (applied, after force limits) and ``omega0`` (n,).
        """
        if self.done:
            raise RuntimeError("the episode is over: call begin() again")
        kern = self._kernel()
        if kern is not None:  # the loop below, compiled (dobc_mj.physics.kernels): the same writes, the same mj_step calls
            Ua = None if U is None else np.asarray(U, float)
            if Ua is None or Ua.shape == (self.n,):
                smp = kern.advance(None if Ua is None else np.ascontiguousarray(Ua))
                self.k += 1
                n = self.n
                return {"acc_abs": smp[:n].copy(), "drift": smp[n : 2 * n].copy(), "ground_acc": float(smp[4 * n]),
                        "U": smp[2 * n : 3 * n].copy(), "omega0": smp[3 * n : 4 * n].copy()}  # fmt: skip
        m, d = self.model, self.data
        if U is not None:
            d.ctrl[self._u_ids] = self.clip_force(np.asarray(U, float))
        base = self.k * self.sub
        drive, act_adr, vadr = self._drive_id, self._drive_act, self._vadr
        sample = None
        for j in range(self.sub):
            p = base + j
            d.ctrl[drive] = self._slope[p]
            d.act[act_adr] = self._a[p]  # exact: no round-off accumulates in the activation
            if self._w0 is not None:
                d.qfrc_applied[vadr] = self._w0[p]
            mujoco.mj_step(m, d)
            if j == 0:  # after a step the sensors describe its start: t_k, with U_k applied
                sd = d.sensordata
                sample = {
                    "acc_abs": sd[self._acc_adr],
                    "drift": sd[self._drift_adr],
                    "ground_acc": float(sd[self._gacc_adr]),
                    "U": d.actuator_force[self._u_ids],
                    "omega0": self._w0[p] if self._w0 is not None else np.zeros(self.n),
                }
        self.k += 1
        return sample

    def check(self, U=None) -> Divergence | None:
        """A :class:`Divergence` if the current state (or the requested force ``U``) has run away."""
        t = self.time
        d = self.data.qpos[self._qadr]
        for w, what in ((mujoco.mjtWarning.mjWARN_BADQACC, "acceleration"), (mujoco.mjtWarning.mjWARN_BADCTRL, "control")):
            if self.data.warning[w].number > 0:
                i = int(np.nanargmax(np.where(np.isfinite(d), np.abs(d), np.inf)))
                return Divergence(t, i + 1, float(d[i]), f"MuJoCo reported a non-finite or huge {what}")
        bad = ~np.isfinite(d)
        if bad.any():
            i = int(np.argmax(bad))
            return Divergence(t, i + 1, float(d[i]), "non-finite displacement")
        over = np.abs(d) > self.divergence_limit
        if over.any():
            i = int(np.argmax(np.abs(d)))
            return Divergence(t, i + 1, float(d[i]),
                              f"|d_{i + 1}| = {abs(d[i]):.3g} m exceeds the divergence limit {self.divergence_limit:g} m")
        if U is not None:
            U = np.asarray(U, float)
            huge = ~np.isfinite(U) | (np.abs(U) > _MAX_FORCE)
            if huge.any():
                i = int(np.argmax(huge))
                return Divergence(t, i + 1, float(d[i]),
                                  f"the controller asked for a non-finite or huge force on storey {i + 1}: {U[i]:.3g} N")
        return None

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
        if controller is None and self.sub == 1:
            res = self._run_rollout()
        else:
            res = self._run_loop(controller, progress)
        res.wall_time = _time.perf_counter() - start
        return res

    def _alloc(self, N):
        n = self.n
        return {k: np.zeros((N, n)) for k in ("d", "d_dot", "acc_abs", "drift", "U", "omega0")} | {
            k: np.zeros(N) for k in ("ground_disp", "ground_vel", "ground_acc")
        }

    def _finish(self, out, N, diagnostics, divergence, name) -> SimResult:
        t = np.arange(N) * self.control_period
        out = {k: v[:N] for k, v in out.items()}
        base_shear = out["d"] @ self._kg + out["d_dot"] @ self._cg
        if self.structure.hysteresis is not None:  # nonlinear springs: from the storeys' equilibrium, Σ(U + ω0 − m ẍa)
            base_shear = (out["U"] + out["omega0"] - out["acc_abs"] * np.diag(self.structure.M)).sum(axis=1)
        return SimResult(t=t, base_shear=base_shear, diagnostics={k: np.asarray(v[:N]) for k, v in diagnostics.items()},
                         divergence=divergence, controller=name, masses=np.diag(self.structure.M).copy(),
                         heights=np.asarray(self.structure.heights).copy(), **out)

    def _final_sample(self, k, out):
        """Row k from MjData after a forward pass at the final state (nothing is stepped)."""
        d = self.data
        mujoco.mj_forward(self.model, d)
        out["d"][k] = d.qpos[self._qadr]
        out["d_dot"][k] = d.qvel[self._vadr]
        out["acc_abs"][k] = d.sensordata[self._acc_adr]
        out["drift"][k] = d.sensordata[self._drift_adr]
        out["ground_disp"][k] = d.qpos[self._g_qadr]
        out["ground_vel"][k] = d.qvel[self._g_vadr]
        out["ground_acc"][k] = d.sensordata[self._gacc_adr]
        out["U"][k] = d.actuator_force[self._u_ids]
        if self._w0 is not None:
            out["omega0"][k] = self._w0[-1]

    def _run_rollout(self) -> SimResult:
        """Uncontrolled episode stepped in C: no Python in the loop."""
        m, d = self.model, self.data
        N = self._slope.size
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        state0 = np.zeros(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(m, d, state0, spec)
        cspec = mujoco.mjtState.mjSTATE_CTRL
        ncols = m.nu
        if self._w0 is not None:
            cspec = cspec | mujoco.mjtState.mjSTATE_QFRC_APPLIED
            ncols += m.nv
        control = np.zeros((N, ncols))
        control[:, self._drive_id] = self._slope
        if self._w0 is not None:
            control[:, m.nu + self._vadr] = self._w0
        state, sensordata = mujoco.rollout.rollout(m, [d], state0, control[None], control_spec=cspec)
        state, sensordata = state[0], sensordata[0]
        # Sensors after step k describe the state before it (t_k); the states are those after it (t_{k+1}).
        out = self._alloc(N + 1)
        qpos_adr = 1  # FULLPHYSICS = [time, qpos, qvel, act, ...]
        qvel_adr = 1 + m.nq
        out["d"][1:] = state[:, qpos_adr + self._qadr]
        out["d_dot"][1:] = state[:, qvel_adr + self._vadr]
        out["ground_disp"][1:] = state[:, qpos_adr + self._g_qadr]
        out["ground_vel"][1:] = state[:, qvel_adr + self._g_vadr]
        out["acc_abs"][:N] = sensordata[:, self._acc_adr]
        out["drift"][:N] = sensordata[:, self._drift_adr]
        out["ground_acc"][:N] = sensordata[:, self._gacc_adr]
        if self._w0 is not None:
            out["omega0"][:N] = self._w0
        mujoco.mj_setState(m, d, state[-1], spec)
        d.ctrl[self._drive_id] = self._slope[-1]
        self.k = self.nctrl
        self._final_sample(N, out)
        bad = ~np.isfinite(out["d"]) | (np.abs(out["d"]) > self.divergence_limit)
        if bad.any():
            k = int(np.argwhere(bad)[0][0])
            mujoco.mj_setState(m, d, state[k - 1] if k > 0 else state0, spec)
            self.k = k
            return self._finish(out, k, {}, self.check(), "uncontrolled")
        return self._finish(out, N + 1, {}, None, "uncontrolled")

    def _run_loop(self, controller, progress) -> SimResult:
        nctrl = self.nctrl
        name = "uncontrolled" if controller is None else getattr(controller, "name", type(controller).__name__)
        if controller is not None:
            controller.reset(self.control_period)
        out = self._alloc(nctrl + 1)
        diagnostics: dict[str, np.ndarray] = {}
        d = self.data
        qadr, vadr, gq, gv = self._qadr, self._vadr, self._g_qadr, self._g_vadr
        od, ov, ogd, ogv = out["d"], out["d_dot"], out["ground_disp"], out["ground_vel"]
        oacc, odr, oga, oU, ow = out["acc_abs"], out["drift"], out["ground_acc"], out["U"], out["omega0"]
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=nctrl, desc=name, unit="step", mininterval=0.5, leave=False)
        divergence = None
        N = nctrl + 1
        U = None
        k0 = self._run_compiled(controller, out, diagnostics, bar)
        kern = self._kernel()
        n, limit = self.n, self.divergence_limit
        warn = d.warning.number
        for k in range(k0, nctrl):
            dk = d.qpos[qadr]
            vk = d.qvel[vadr]
            if controller is not None:
                U = controller(k * self.control_period, dk, vk)
            Ua = None if U is None else np.asarray(U, float)
            # check() only when something may be wrong (it returns None otherwise): the same result, cheaper
            if (warn[_BADQACC] or warn[_BADCTRL] or not np.abs(dk).max() <= limit
                    or (Ua is not None and not np.abs(Ua).max() <= _MAX_FORCE)):  # fmt: skip
                divergence = self.check(U)
                if divergence is not None:
                    N = k
                    break
            od[k] = dk
            ov[k] = vk
            ogd[k] = d.qpos[gq]
            ogv[k] = d.qvel[gv]
            if controller is not None:
                for key, val in controller.diagnostics().items():
                    arr = diagnostics.get(key)
                    if arr is None:
                        arr = diagnostics[key] = np.zeros((nctrl + 1,) + np.shape(val))
                    arr[k] = val
            if kern is not None and (Ua is None or Ua.shape == (n,)):
                smp = kern.advance(None if Ua is None else np.ascontiguousarray(Ua))
                self.k += 1
                oacc[k] = smp[:n]
                odr[k] = smp[n : 2 * n]
                oU[k] = smp[2 * n : 3 * n]
                ow[k] = smp[3 * n : 4 * n]
                oga[k] = smp[4 * n]
            else:
                smp = self.advance(U)
                oacc[k] = smp["acc_abs"]
                odr[k] = smp["drift"]
                oga[k] = smp["ground_acc"]
                oU[k] = smp["U"]
                ow[k] = smp["omega0"]
            if bar is not None:
                bar.update(1)
        else:
            divergence = self.check()
            if divergence is None:
                self._final_sample(nctrl, out)
                if controller is not None:  # the controller's view of the final state, for the logs
                    U = controller(nctrl * self.control_period, d.qpos[qadr], d.qvel[vadr])
                    for key, val in controller.diagnostics().items():
                        if key in diagnostics:
                            diagnostics[key][nctrl] = val
            else:
                N = nctrl
        if bar is not None:
            bar.close()
        return self._finish(out, N, diagnostics, divergence, name)

    def _run_compiled(self, controller, out, diagnostics, bar) -> int:
        """Run what the compiled kernel can of a TSMC / DOBC+TSMC episode; return the first period left to
        the Python loop (0 when the kernel does not apply, ``nctrl`` when it ran the whole episode)."""
        from dobc_mj.physics.kernels import SimKernel

        kern = self._kernel()
        if kern is None or controller is None or not SimKernel.supports(controller):
            return 0
        nctrl, n = self.nctrl, self.n
        params = kern.tsmc_parameters(controller)
        q = params[7].shape[1]
        rows = {"s": np.zeros((nctrl + 1, n)), "U": np.zeros((nctrl + 1, n)), "omega0_hat": np.zeros((nctrl + 1, n)),
                "xi_hat": np.zeros((nctrl + 1, q))}  # fmt: skip
        chunk = nctrl if bar is None else max(1, nctrl // 50)
        k = 0
        while k < nctrl:
            k1 = min(nctrl, k + chunk)
            kd = kern.run_tsmc(controller, k, k1, out, rows, params, _MAX_FORCE)
            if bar is not None:
                bar.update(kd - k)
            k = kd
            if kd < k1:
                break
        if k > 0:  # the diagnostics TSMCController.diagnostics() would have logged, in its key order
            from dobc_mj.control.tsmc import tsmc_control

            parts = tsmc_control(out["d"][:k], out["d_dot"][:k], rows["omega0_hat"][:k], controller.structure,
                                 controller.gains)  # fmt: skip
            for key in ("s", "U", "U0", "U1", "U2", "omega0_hat", "xi_hat"):
                if key == "xi_hat" and controller.observer is None:
                    continue
                arr = rows.get(key)
                if arr is None:
                    arr = np.zeros((nctrl + 1, n))
                    arr[:k] = getattr(parts, key)
                diagnostics[key] = arr
        return k
