"""Gymnasium environment ``dobc_mj/ShearFrame-v0``: storey forces against an earthquake, in MuJoCo.

The physics is :class:`dobc_mj.physics.simulation.ShearFrameSim` (the one simulation code path of the project: the
env only decides *what* to apply and *what* to report). ``run_episode`` drives the env with a
:class:`dobc_mj.control.base.Controller`, so that the baselines run through the env can be compared with the
direct simulation.
"""

from __future__ import annotations

import collections
import collections.abc
import math
import os
from typing import Any

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces

from dobc_mj.control.base import Controller
from dobc_mj.control.registry import make_controller
from dobc_mj.model.devices import ActuatorSpec, SensorSpec
from dobc_mj.model.disturbance import Exosystem, paper_exosystem
from dobc_mj.model.ground_motion import DEFAULT_RECORD, GroundMotion, is_generator_spec
from dobc_mj.evaluation.episode import DEFAULT_SPEC, EpisodeDistribution, EpisodeSpec, load_motion
from dobc_mj.physics.mjcf import scene_xml
from dobc_mj.physics.simulation import DEFAULT_TIMESTEP, ShearFrameSim
from dobc_mj.model.structure import Structure, paper_building

__all__ = [
    "ShearFrameEnv",
    "run_episode",
    "DEFAULT_CONTROL_PERIOD",
    "DEFAULT_FORCE_RATIO",
    "DEFAULT_DRIFT_RATIO_REF",
    "DEFAULT_ACC_REF",
    "RESET_OPTIONS",
    "REWARD_PRESETS",
    "OBSERVATIONS",
]

#: Default control period, s (200 Hz; 5 physics steps of 1 ms): :data:`dobc_mj.evaluation.episode.DEFAULT_SPEC`,
#: shared with ``dobc-mj compare``. The shortest modal period of the paper's building is 0.194 s, i.e. ~39
#: samples per period; the zero-order hold costs ω·dt/2 ≈ 4.6° at 32 rad/s.
DEFAULT_CONTROL_PERIOD = DEFAULT_SPEC.control_period
#: Default actuator force limit per storey as a fraction of that storey's weight m_i·g (nominal masses), the
#: episode spec's ``force_ratio``. Half the weight holds a storey rigid against the ground's inertial load
#: m_i·ẍg up to 0.5 g (El Centro: 0.319 g), which DOBC+TSMC needs: it cancels that load and the structure's
#: own stiffness. The default LQR baseline peaks at 0.28 m_i g (storeys 3–4, El Centro), never clipped.
DEFAULT_FORCE_RATIO = DEFAULT_SPEC.force_ratio
#: Drift-ratio scale of the reward, (d_i − d_{i−1}) / h_i (0.5 %, a usual serviceability limit).
DEFAULT_DRIFT_RATIO_REF = 0.005
#: Absolute-acceleration scale of the reward, m/s² (≈ 0.1 g).
DEFAULT_ACC_REF = 1.0
#: Keys accepted by ``reset(options=...)``; each overrides the constructor default for that episode only.
#: ``spec`` (an EpisodeSpec) and ``distribution`` (a dict of :class:`EpisodeDistribution` fields, drawn
#: from ``self.np_random``) set the episode; the other keys then override single fields of it.
RESET_OPTIONS = (
    "record", "scale", "duration", "tail", "perturbation", "perturbation_which", "disturbance", "xi0",
    "d0", "d_dot0", "scale_to", "spec", "distribution",
)  # fmt: skip
#: Reward weights (drift_weight, acc_weight, ctrl_weight) by preset name. ``"drift"`` leads with the drift
#: (the J1/J4 terms) for learning: uncontrolled under El Centro its acceleration term is ~6 % of the penalty
#: instead of 86 %, and a policy is not paid for trading drift against acceleration.
REWARD_PRESETS = {"default": (1.0, 1.0, 0.1), "drift": (1.0, 0.01, 0.01)}
#: Observation units: ``"si"`` (m, m/s, m/s²) or ``"normalised"`` (d_i / (drift_ratio_ref · H_i),
#: ḋ_i / (ω_1 · drift_ratio_ref · H_i), accelerations / acc_ref; H_i the height of storey i above the ground,
#: ω_1 the first natural circular frequency of the nominal structure).
OBSERVATIONS = ("si", "normalised")
#: Observation bounds in SI: |d| ≤ 10 × the divergence limit, |ḋ| ≤ 1e4 m/s, |accelerations| ≤ 1e5 m/s².
_VEL_BOUND, _ACC_BOUND = 1e4, 1e5

_CACHE_SIZE = 16  # ground-motion arrays kept per env


class ShearFrameEnv(gymnasium.Env):
    r"""
    ## Description

    A linear n-storey shear frame (default: the paper's four-storey building, masses 1e6 kg, stiffnesses
    1e9 N/m) stands on a ground that moves with a recorded earthquake (default El Centro 1940 N-S, 0.319 g).
    One actuator per storey applies a horizontal force U_i between the storey and the ground, held over a
    control period (zero-order hold). Optionally the storeys also feel the exogenous disturbance
    ω0 = V ξ, ξ̇ = W ξ of the paper (Assumption A1). The plant may be perturbed (all of M, C, K; K and C; or M
    only) while a controller keeps its nominal model. The task is to keep inter-storey drifts and absolute
    accelerations small with little force.

    The equation of motion is (1) of the paper, in coordinates relative to the ground:
    M d̈ + C ḋ + K d = U + ω0 − M·1·ẍg. MuJoCo integrates it (RK4, default 1 ms) through
    :class:`dobc_mj.physics.simulation.ShearFrameSim`; every env step runs ``control_period / timestep`` physics
    steps with the ground acceleration linear between physics steps.

    ## Action Space

    ``Box(-1, 1, (n,), float32)``: each storey's force as a fraction of its force limit. The env clips the
    action to [−1, 1] and applies U_i = a_i · F_i, where F_i is ``force_limit`` (default
    ``DEFAULT_FORCE_RATIO`` · m_i g = 0.5 m_i g: 10.30 MN for storeys 1–2 and 5.15 MN for storeys 3–4 of the
    paper's building). The actuators' MJCF ``forcerange`` is the same limit.

    | Num   | Action                                   | Min | Max | XML element (motor) | Unit |
    |-------|------------------------------------------|-----|-----|---------------------|------|
    | i − 1 | force on storey i (i = 1 … n), U_i / F_i | -1  | 1   | ``u_i`` on ``x_i``  | 1 (× F_i N) |

    With ``devices`` (an :class:`~dobc_mj.model.devices.ActuatorSpec` with a finite ``capacity``) each action
    entry commands one device as a fraction of its capacity, f_l = a_l · capacity, written to its MuJoCo
    actuator (which applies the capacity, lag and delay of the spec):

    | placement       | shape  | action entry l                              | XML element |
    |-----------------|--------|---------------------------------------------|-------------|
    | ``ground``      | (n,)   | device on storey l against the ground       | ``u_l`` on joint ``x_l`` |
    | ``interstorey`` | (n,)   | device between floors l−1 and l (+f_l on l, −f_l on l−1) | ``u_l`` on tendon ``drift_l`` |

    The net storey forces they deliver are U = S f (``ActuatorSpec.force_map``), reported as ``info["U"]``;
    the device forces themselves as ``info["device_force"]``. With ``placement="amd"`` the action has one entry,
    the force f = a · capacity on the AMD's mass (``u_amd`` on ``amd_joint``; the roof takes −f), and the
    observation ends with the AMD's stroke and velocity relative to the roof.

    ## Observation Space

    ``Box(-bound, bound, (2n [+1] [+n],), float64)``, in this order (the default has the first 2n entries only),
    in SI units (``observation="si"``, the table's) or divided by the documented scales of
    :data:`OBSERVATIONS` (``observation="normalised"``: d_i / (drift_ratio_ref · H_i), ḋ_i / (ω_1 ·
    drift_ratio_ref · H_i), accelerations / acc_ref; ``env.obs_scale`` holds them). The bounds are finite:
    10 × the divergence limit for d, 10⁴ m/s for ḋ, 10⁵ m/s² for accelerations (in the observation's units).

    | Num           | Observation                                    | Min  | Max | XML element            | Unit |
    |---------------|------------------------------------------------|------|-----|------------------------|------|
    | i − 1         | d_i, storey i displacement relative to ground  | -Inf | Inf | joint ``x_i`` (``d_i``) | m    |
    | n + i − 1     | ḋ_i, storey i velocity relative to ground      | -Inf | Inf | joint ``x_i`` (``v_i``) | m/s  |
    | 2n            | ẍg, ground acceleration (``obs_ground_acc``)   | -Inf | Inf | ``ground_acc``         | m/s² |
    | 2n[+1] + i − 1| ẍa,i, storey i absolute acc. (``obs_acc_abs``) | -Inf | Inf | ``acc_i`` (x axis)     | m/s² |
    | last 2        | x_a, ẋ_a: AMD stroke, velocity (AMD devices)   | -Inf | Inf | ``amd_disp``, ``amd_vel`` | m, m/s |

    (i = 1 … n; ``d_i``, ``v_i`` are jointpos/jointvel sensors, ``ground_acc``, ``acc_i`` accelerometers.)
    ``env.channels`` maps each reading name (``"d"``, ``"v"``, ``"ground_acc"``, ``"acc_abs"``, ``"amd_disp"``,
    ``"amd_vel"``) to its slice of the observation.

    With ``sensors`` (a :class:`~dobc_mj.model.devices.SensorSpec`) every channel is what the instruments give:
    the MuJoCo sensors ``meas_d_i``, ``meas_v_i``, ``meas_ground_acc``, ``meas_acc_i`` with the spec's delay
    and sampling interval (MuJoCo's ``delay``/``interval``), plus white Gaussian noise of the spec's standard
    deviations (``noise_disp`` on d, ``noise_vel`` on ḋ, ``noise_acc`` on the accelerations), read through
    :meth:`ShearFrameSim.measure <dobc_mj.physics.simulation.ShearFrameSim.measure>`. The noise is drawn from a
    generator seeded by the env's reset seed (``SensorSpec.seed`` is not used): the same seed gives the same
    episode. ``obs_noise_std`` / ``obs_delay`` must then stay 0.

    All channels are sampled at the time t_k of the observation. The accelerations at t_k are those with the
    previous force U_{k−1} still held (what an accelerometer reads just before the new command; U = 0 at
    reset). ``obs_noise_std`` adds independent Gaussian noise (std per channel, in the channel's unit, from
    ``self.np_random``); ``obs_delay`` = m delivers the (noisy) measurement of m control periods ago (the
    initial measurement is repeated for the first m steps). The noise-free, undelayed values are in ``info``.

    ## Rewards

    reward = reward_drift + reward_acc + reward_ctrl, each term reported in ``info``:

    - ``reward_drift`` = −drift_weight · mean_i ((d_i − d_{i−1}) / (h_i · drift_ratio_ref))², drifts at
      t_{k+1}, the state the action led to (h_i storey height; drift_ratio_ref default 0.005);
    - ``reward_acc`` = −acc_weight · mean_i (ẍa,i / acc_ref)², the absolute accelerations at t_k with the
      new force U_k applied (its instantaneous effect; acc_ref default 1 m/s²);
    - ``reward_ctrl`` = −ctrl_weight · mean_i (U_i / F_i)², U the force applied over [t_k, t_{k+1}) (with
      ``devices``: mean_l (f_l / capacity)² of the device forces).

    Defaults: drift_weight = 1, acc_weight = 1, ctrl_weight = 0.1. Uncontrolled under El Centro (default settings) the
    drift and acceleration terms average −0.42 and −2.64 per step: the acceleration term is 86 % of the penalty.
    ``reward_preset="drift"`` (:data:`REWARD_PRESETS`: 1, 0.01, 0.01) leads with the drift for learning (the
    acceleration term is then 6 %). Against the benchmark criteria: the drift term is the square of J1's drift
    ratio per step and its sum J4's mean square; the acceleration term J5's (J2 at the peak); the control term J11's.

    ## Starting State

    The ground and the structure at rest at the origin (d = ḋ = 0) unless ``d0`` / ``d_dot0`` are given in
    the reset options; the ground acceleration starts at the record's first sample. Nothing is random at
    reset except the sensor noise: the episode is set by the options (record, scale, perturbation,
    disturbance), so a seed fixes the whole trajectory.

    ## Episode End

    - Truncation: at the end of the ground motion (record, optionally cut to ``duration`` s and followed by
      ``tail`` s of free vibration). An episode of T s has exactly floor(T / control_period) steps (T rounded
      to the physics grid).
    - Termination: when the structure diverges (:meth:`ShearFrameSim.check`): |d_i| above
      ``divergence_limit`` (default the building's total height), a non-finite state, or MuJoCo's
      bad-acceleration warning. ``info`` then holds ``divergence`` (message), ``divergence_time`` (s),
      ``divergence_storey`` (1-based) and ``divergence_value`` (m).

    ## Arguments

    ``gymnasium.make("dobc_mj/ShearFrame-v0", **kwargs)`` after ``import envs`` (or ``import dobc_mj``):

    | Parameter            | Type | Default | Description |
    |----------------------|------|---------|-------------|
    | ``structure``        | Structure | ``paper_building()`` | nominal structure (n storeys) |
    | ``record``           | str, path or GroundMotion | ``"elcentro"`` | ground motion (shipped name or file) |
    | ``scale``            | float | 1.0 | factor on the ground acceleration |
    | ``duration``         | float or None | None | keep only the first ``duration`` s of the record |
    | ``tail``             | float | 0.0 | seconds of free vibration (zero ground acceleration) appended |
    | ``control_period``   | float | 0.005 | s, a whole multiple of ``timestep`` |
    | ``timestep``         | float | 0.001 | physics step h, s (RK4) |
    | ``force_limit``      | float, (n,) or None | None → 0.5 m_i g | F_i, N |
    | ``perturbation``     | float | 0.0 | plant matrices scaled by 1 + perturbation |
    | ``perturbation_which`` | "MCK", "KC", "M" | "MCK" | which matrices are perturbed |
    | ``disturbance``      | bool or Exosystem | True | exogenous ω0 (True: the paper's W, V), as in ``compare`` |
    | ``xi0``              | (q,) or None | None → ones | ξ(0) of the exosystem |
    | ``spec``             | EpisodeSpec or None | None | replaces every episode argument above (record … xi0, control_period, timestep, force_limit) and ``devices``, ``sensors`` |
    | ``distribution``     | dict or EpisodeDistribution | None | draw every episode (``reset``) from it with ``self.np_random`` |
    | ``observation``      | "si" or "normalised" | "si" | observation units (see Observation Space) |
    | ``reward_preset``    | None, "default", "drift" | None | replaces the three reward weights |
    | ``divergence_limit`` | float or None | None → total height | |d_i| that terminates, m |
    | ``obs_ground_acc``   | bool | False | append ẍg to the observation |
    | ``obs_acc_abs``      | bool | False | append the absolute storey accelerations |
    | ``obs_noise_std``    | float or (obs_dim,) | 0.0 | Gaussian sensor noise std per channel |
    | ``obs_delay``        | int | 0 | measurement delay in control periods |
    | ``drift_weight``, ``acc_weight``, ``ctrl_weight`` | float | 1, 1, 0.1 | reward weights |
    | ``drift_ratio_ref``, ``acc_ref`` | float | 0.005, 1.0 m/s² | reward scales |
    | ``render_mode``      | None or "rgb_array" | None | offscreen MuJoCo rendering |
    | ``camera``           | "iso" or "front" | "iso" | scene camera |
    | ``width``, ``height``| int | 640, 480 | image size (≤ 1280 × 720) |
    | ``render_magnification`` | float | 1.0 | drawing only: displacements relative to the ground × this |
    | ``compiled`` | bool | True | step in the compiled kernels (False: the same step as plain Python, bitwise equal, slower) |
    | ``devices``  | ActuatorSpec or None | None | the actuators (placement, capacity, lag, delay); replaces ``force_limit`` (see Action Space) |
    | ``sensors``  | SensorSpec or None | None | observe through the MuJoCo sensors with noise, delay, sampling (see Observation Space) |

    ``reset(seed=..., options=...)`` accepts the keys of :data:`RESET_OPTIONS` (``record``, ``scale``,
    ``duration``, ``tail``, ``perturbation``, ``perturbation_which``, ``disturbance``, ``xi0``, ``d0``,
    ``d_dot0``, ``scale_to`` — a target such as ``"sa:T1=0.4g"``, T1 the structure's fundamental period, or
    ``"pga=0.3g"``); each overrides the constructor's value for that episode only. A generator spec without a
    seed (``record="kt:pga=0.3g,duration=20"``) draws a new stochastic motion at every reset from the env's
    seed. The option ``spec`` sets the whole episode, ``distribution`` draws it (its keys: the fields of
    :class:`~dobc_mj.evaluation.episode.EpisodeDistribution`); after ``reset``, ``env.episode_spec`` is the
    episode as an EpisodeSpec (what ``compare`` replays). The defaults of the episode are those of
    :data:`~dobc_mj.evaluation.episode.DEFAULT_SPEC`, shared with ``dobc-mj compare``. Simulations are cached per
    perturbation (force limit and timestep are fixed per env), ground motions per (record, scale, duration,
    tail), so resets are cheap.

    ``info`` (every step): ``t`` (t_{k+1}, s), ``d``, ``d_dot``, ``drift`` (n,) at t_{k+1} (true values);
    ``sample_t`` (t_k, s), ``acc_abs`` (n,) m/s², ``ground_acc`` m/s², ``U`` (n,) N (applied net storey
    forces), ``device_force`` (m,) N (each device's force; = ``U`` without ``devices``), ``omega0`` (n,) N at t_k; the three reward terms. ``reset`` returns ``t``, ``d``, ``d_dot``, ``drift``,
    ``record``, ``n_steps``.

    ## Version History

    - v0: initial version (MuJoCo 4.0, Gymnasium 1.4). Before the first release its episode defaults became the
      shared episode spec's (ω0 on by default), the action space float32 and the observation bounds finite.
      ``devices`` / ``sensors`` added (the defaults leave every space, reward and trajectory unchanged).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": round(1 / DEFAULT_CONTROL_PERIOD)}

    def __init__(
        self,
        structure: Structure | None = None,
        *,
        record: str | os.PathLike | GroundMotion = DEFAULT_RECORD,
        scale: float = DEFAULT_SPEC.scale,
        duration: float | None = DEFAULT_SPEC.duration,
        tail: float = DEFAULT_SPEC.tail,
        control_period: float = DEFAULT_CONTROL_PERIOD,
        timestep: float = DEFAULT_TIMESTEP,
        force_limit=None,
        perturbation: float = DEFAULT_SPEC.perturbation,
        perturbation_which: str = DEFAULT_SPEC.which,
        disturbance: bool | Exosystem = DEFAULT_SPEC.disturbance,
        xi0=None,
        spec: EpisodeSpec | None = None,
        distribution: dict | EpisodeDistribution | None = None,
        divergence_limit: float | None = None,
        observation: str = "si",
        obs_ground_acc: bool = False,
        obs_acc_abs: bool = False,
        obs_noise_std=0.0,
        obs_delay: int = 0,
        reward_preset: str | None = None,
        drift_weight: float = 1.0,
        acc_weight: float = 1.0,
        ctrl_weight: float = 0.1,
        drift_ratio_ref: float = DEFAULT_DRIFT_RATIO_REF,
        acc_ref: float = DEFAULT_ACC_REF,
        render_mode: str | None = None,
        camera: str = "iso",
        width: int = 640,
        height: int = 480,
        render_magnification: float = 1.0,
        compiled: bool = True,
        devices: ActuatorSpec | None = None,
        sensors: SensorSpec | None = None,
    ):
        self.structure = paper_building() if structure is None else structure
        if not isinstance(self.structure, Structure):
            raise ValueError(f"structure must be a dobc_mj Structure, got {type(self.structure).__name__}")
        self.n = n = self.structure.n
        if spec is not None:  # the episode spec replaces every episode argument
            if not isinstance(spec, EpisodeSpec):
                raise ValueError(f"spec must be an EpisodeSpec, got {type(spec).__name__}")
            record, scale, duration, tail = spec.record, spec.scale, spec.duration, spec.tail
            control_period, timestep = spec.control_period, spec.timestep
            perturbation, perturbation_which = spec.perturbation, spec.which
            disturbance, xi0 = spec.disturbance, spec.xi0
            devices, sensors = spec.devices, spec.sensors
            force_limit = None if devices is not None else spec.force_limits(self.structure)
            if force_limit is None and devices is None:
                raise ValueError("the env needs a finite actuator capacity (actions are fractions of it): "
                                 "give the spec a force_ratio or a force_limit")  # fmt: skip

        self.timestep = _positive("timestep", timestep)
        self.control_period = _positive("control_period", control_period)
        sub = round(self.control_period / self.timestep)
        if sub < 1 or abs(sub * self.timestep - self.control_period) > 1e-9 * self.control_period:
            raise ValueError(
                f"control_period {control_period} s must be a whole multiple of the physics timestep {timestep} s"
            )
        self.devices, self.sensors = _device_specs(devices, sensors, force_limit, self.timestep, n)
        if self.devices is not None:  # actions are fractions of each device's capacity
            F = np.full(self.devices.command_map(n).shape[0], self.devices.capacity)
        elif force_limit is None:
            F = DEFAULT_SPEC.force_limits(self.structure)
        else:
            F = np.array(np.broadcast_to(np.asarray(force_limit, float), (n,)))
            if not np.all(np.isfinite(F)) or np.any(F <= 0):
                raise ValueError(f"force_limit must be positive and finite (N), one value or {n}, got {force_limit!r}")
        F.setflags(write=False)
        self.force_limit = F
        self.divergence_limit = None if divergence_limit is None else _positive("divergence_limit", divergence_limit)

        self._defaults = {
            "record": record,
            "scale": scale,
            "duration": duration,
            "tail": tail,
            "perturbation": perturbation,
            "perturbation_which": perturbation_which,
            "disturbance": disturbance,
            "xi0": xi0,
            "d0": None,
            "d_dot0": None,
            "scale_to": None,  # e.g. "sa:T1=0.4g" (T1: this structure's fundamental period) or "pga=0.3g"
        }
        self.distribution = None if distribution is None else EpisodeDistribution.from_options(
            distribution, self.base_spec())  # fmt: skip
        self.episode_spec: EpisodeSpec | None = None

        self.m = F.size  # devices (actions): n, or 1 for an active mass damper
        #: T (m, n): the device commands f = T U of net storey forces U (None: ground devices, the identity)
        self.command_map = None if self.devices is None else self.devices.command_map(n)
        self.obs_ground_acc = bool(obs_ground_acc)
        self.obs_acc_abs = bool(obs_acc_abs)
        self.amd = self.devices is not None and self.devices.placement == "amd"
        self.obs_dim = 2 * n + int(self.obs_ground_acc) + n * int(self.obs_acc_abs) + 2 * int(self.amd)
        # the sensor readings of the observation, in its order (ShearFrameSim.READINGS)
        self._readings = (("d", "v") + ("ground_acc",) * self.obs_ground_acc + ("acc_abs",) * self.obs_acc_abs
                          + ("amd_disp", "amd_vel") * self.amd)  # fmt: skip
        widths = {"d": n, "v": n, "ground_acc": 1, "acc_abs": n, "amd_disp": 1, "amd_vel": 1}
        ends = np.cumsum([widths[r] for r in self._readings])
        #: Observation channels by reading name (ShearFrameSim.READINGS) → slice of the observation.
        self.channels = {r: slice(int(e - widths[r]), int(e)) for r, e in zip(self._readings, ends)}
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {', '.join(OBSERVATIONS)}, got {observation!r}")
        self.observation = observation
        std = np.array(obs_noise_std, dtype=float)
        if std.ndim == 0:
            std = np.full(self.obs_dim, float(std))
        if std.shape != (self.obs_dim,) or not np.all(np.isfinite(std)) or np.any(std < 0):
            raise ValueError(
                f"obs_noise_std must be one value or {self.obs_dim} finite values >= 0 (one per observation "
                f"channel), got {obs_noise_std!r}"
            )
        std.setflags(write=False)
        self.obs_noise_std = std
        if isinstance(obs_delay, bool) or not isinstance(obs_delay, (int, np.integer)) or obs_delay < 0:
            raise ValueError(f"obs_delay must be an integer number of control periods >= 0, got {obs_delay!r}")
        self.obs_delay = int(obs_delay)
        if self.sensors is not None and (np.any(std > 0) or self.obs_delay):
            raise ValueError("sensors: give the noise and delay in the SensorSpec (the MuJoCo sensors), not also "
                             "as obs_noise_std / obs_delay")  # fmt: skip

        if reward_preset is not None:  # the preset replaces the three weights
            if reward_preset not in REWARD_PRESETS:
                raise ValueError(f"reward_preset must be one of {', '.join(REWARD_PRESETS)}, got {reward_preset!r}")
            drift_weight, acc_weight, ctrl_weight = REWARD_PRESETS[reward_preset]
        self.reward_preset = reward_preset
        self.drift_weight = _nonnegative("drift_weight", drift_weight)
        self.acc_weight = _nonnegative("acc_weight", acc_weight)
        self.ctrl_weight = _nonnegative("ctrl_weight", ctrl_weight)
        self.drift_ref_ratio = _positive("drift_ratio_ref", drift_ratio_ref)
        self.drift_ref = self.drift_ref_ratio * np.asarray(self.structure.heights, float)
        self.acc_ref = _positive("acc_ref", acc_ref)

        self.obs_scale = self._obs_scale()
        self.obs_scale.setflags(write=False)
        self.action_space = spaces.Box(-1.0, 1.0, (self.m,), dtype=np.float32)
        bound = self._obs_bound_si() / self.obs_scale
        self.observation_space = spaces.Box(-bound, bound, (self.obs_dim,), dtype=np.float64)

        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        if camera not in ("iso", "front"):
            raise ValueError(f"camera must be 'iso' or 'front' (the scene's cameras), got {camera!r}")
        self.camera = camera
        self.width, self.height = int(width), int(height)
        if not (0 < self.width <= 1280 and 0 < self.height <= 720):
            raise ValueError(f"image size {width}x{height} must fit the offscreen buffer 1280x720")
        self.render_magnification = _positive("render_magnification", render_magnification)
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.control_period}

        self.compiled = bool(compiled)
        # Inputs of the simulation's env step (contiguous float64 copies).
        self._step_F = np.array(self.force_limit, dtype=float)
        self._step_dref = np.array(self.drift_ref, dtype=float)
        self._step_weights = (float(self.drift_weight), float(self.acc_weight), float(self.ctrl_weight))
        self._sims: dict[tuple, ShearFrameSim] = {}
        self._motions: collections.OrderedDict = collections.OrderedDict()
        self._renderer = None
        self._render_data = None
        self.sim: ShearFrameSim | None = None
        self._active = False
        # Validate the defaults (and load the default record) now rather than at the first reset.
        self._ground(self._sim_for(0.0, "MCK"), self._episode_settings({}))

    # ------------------------------------------------------------------ episode set-up
    def _episode_settings(self, options: dict) -> dict:
        if not isinstance(options, collections.abc.Mapping):
            raise TypeError(f"reset options must be a dict of {', '.join(RESET_OPTIONS)}; got a {type(options).__name__}")
        unknown = set(options) - set(RESET_OPTIONS)
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(map(str, unknown))}; accepted: {', '.join(RESET_OPTIONS)}")
        s = {**self._defaults, **self._spec_settings(options), **options}
        s.pop("spec", None)
        s.pop("distribution", None)
        s["scale"] = _number("scale", s["scale"])
        if not math.isfinite(s["scale"]):
            raise ValueError(f"scale must be finite, got {s['scale']!r}")
        if s["duration"] is not None:
            s["duration"] = _positive("duration", s["duration"])
        s["tail"] = _nonnegative("tail", s["tail"])
        s["perturbation"] = _number("perturbation", s["perturbation"])
        if not isinstance(s["record"], (str, os.PathLike, GroundMotion)):
            raise TypeError(f"record must be a record name, a file path or a GroundMotion, got {s['record']!r}")
        which = str(s["perturbation_which"]).upper()
        if which not in {"MCK", "KC", "CK", "M"}:
            raise ValueError(f"perturbation_which must be one of MCK, KC, M; got {s['perturbation_which']!r}")
        s["perturbation_which"] = "KC" if which == "CK" else which
        if not s["perturbation"] > -1:
            raise ValueError(f"perturbation must be > -1 (matrices stay positive), got {s['perturbation']}")
        try:
            s["exosystem"] = self._exosystem(s["disturbance"], s["xi0"])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"disturbance / xi0: {exc}") from None
        for key in ("d0", "d_dot0"):
            if s[key] is not None:
                try:
                    v = np.asarray(s[key], float)
                except (TypeError, ValueError):
                    raise ValueError(f"{key} must be {self.n} finite values (m or m/s), got {s[key]!r}") from None
                if v.shape != (self.n,) or not np.all(np.isfinite(v)):
                    raise ValueError(f"{key} must be {self.n} finite values (m or m/s), got {s[key]!r}")
                s[key] = v
        return s

    def base_spec(self) -> EpisodeSpec:
        """The constructor's episode as an :class:`EpisodeSpec` (a GroundMotion record is named by its name)."""
        d = self._defaults
        rec = d["record"]
        F = self.force_limit
        return EpisodeSpec(
            record=rec.name if isinstance(rec, GroundMotion) else str(rec), scale=d["scale"],
            perturbation=d["perturbation"], which=d["perturbation_which"],
            disturbance=d["disturbance"] is not False and d["disturbance"] is not None,
            xi0=None if d["xi0"] is None else tuple(np.ravel(d["xi0"])), control_period=self.control_period,
            timestep=self.timestep, force_ratio=None,
            force_limit=tuple(float(f) for f in F) if self.devices is None else None,
            duration=d["duration"], tail=d["tail"], devices=self.devices, sensors=self.sensors,
        )  # fmt: skip

    def _spec_settings(self, options: dict) -> dict:
        """Episode fields of ``options["spec"]`` or of a draw of the distribution (options, then constructor)."""
        spec = options.get("spec")
        dist = options.get("distribution", self.distribution)
        if spec is None and dist is None:
            return {}
        if spec is None:
            spec = EpisodeDistribution.from_options(dist, self.base_spec()).draw(self.np_random)
        if not isinstance(spec, EpisodeSpec):
            raise ValueError(f"reset option spec must be an EpisodeSpec, got {type(spec).__name__}")
        F = spec.force_limits(self.structure)
        if abs(spec.control_period - self.control_period) > 1e-12 or abs(spec.timestep - self.timestep) > 1e-15:
            raise ValueError(f"episode spec: control period {spec.control_period} s and timestep {spec.timestep} s "
                             f"must equal the env's ({self.control_period} s, {self.timestep} s)")  # fmt: skip
        if spec.devices != self.devices or spec.sensors != self.sensors:
            raise ValueError(f"episode spec: its devices ({spec.devices}) and sensors ({spec.sensors}) must be the "
                             f"env's ({self.devices}, {self.sensors})")  # fmt: skip
        if F is None or F.shape != self.force_limit.shape or not np.allclose(F, self.force_limit, rtol=1e-12):
            raise ValueError(f"episode spec: its force limits {F} N must equal the env's {self.force_limit} N")
        return {"record": spec.record, "scale": spec.scale, "duration": spec.duration, "tail": spec.tail,
                "perturbation": spec.perturbation, "perturbation_which": spec.which,
                "disturbance": spec.disturbance, "xi0": spec.xi0}  # fmt: skip

    def _spec_of(self, s: dict) -> EpisodeSpec | None:
        """The :class:`EpisodeSpec` of resolved settings ``s``; None when it has no name-only form
        (a GroundMotion object or a custom Exosystem), i.e. ``compare`` could not replay it."""
        if not isinstance(s["record"], (str, os.PathLike)) or isinstance(s["disturbance"], Exosystem):
            return None
        return self.base_spec().replace(
            record=str(s["record"]), scale=s["scale"], duration=s["duration"], tail=s["tail"],
            perturbation=s["perturbation"], which=s["perturbation_which"], disturbance=bool(s["disturbance"]),
            xi0=None if s["xi0"] is None else tuple(np.ravel(s["xi0"])))  # fmt: skip

    def _obs_scale(self) -> np.ndarray:
        """Physical unit of each observation channel (ones for ``observation="si"``), see :data:`OBSERVATIONS`."""
        n = self.n
        parts = [np.ones(n), np.ones(n)]
        if self.observation == "normalised":
            H = np.cumsum(np.asarray(self.structure.heights, float))
            d_ref = self.drift_ref_ratio * H
            w1 = float(np.sqrt(np.min(np.linalg.eigvals(np.linalg.solve(self.structure.M, self.structure.K)).real)))
            parts = [d_ref, w1 * d_ref]
        acc = 1.0 if self.observation == "si" else self.acc_ref
        parts += [np.full(int(self.obs_ground_acc), acc), np.full(n * int(self.obs_acc_abs), acc)]
        if self.amd:  # the AMD's stroke and velocity on the roof's scales
            parts += [parts[0][-1:], parts[1][-1:]]
        return np.concatenate(parts)

    def _obs_bound_si(self) -> np.ndarray:
        n = self.n
        lim = float(np.sum(self.structure.heights)) if self.divergence_limit is None else self.divergence_limit
        amd = [10 * lim, _VEL_BOUND] if self.amd else []
        return np.concatenate([np.full(n, 10 * lim), np.full(n, _VEL_BOUND),
                               np.full(self.obs_dim - 2 * n - len(amd), _ACC_BOUND), amd])  # fmt: skip

    def _exosystem(self, disturbance, xi0) -> Exosystem | None:
        if disturbance is False or disturbance is None:
            return None
        if disturbance is True:
            exo = paper_exosystem(xi0)
        elif isinstance(disturbance, Exosystem):
            exo = disturbance if xi0 is None else disturbance.with_xi0(xi0)
        else:
            raise ValueError(f"disturbance must be True, False or an Exosystem, got {disturbance!r}")
        if exo.V.shape[0] != self.n:
            raise ValueError(f"the exosystem's V has {exo.V.shape[0]} rows but the structure has {self.n} storeys")
        return exo

    def _sim_for(self, factor: float, which: str) -> ShearFrameSim:
        key = (0.0, "MCK") if factor == 0 else (factor, which)
        sim = self._sims.get(key)
        if sim is None:
            plant = self.structure if factor == 0 else self.structure.perturbed(factor, which)
            sim = ShearFrameSim(plant, timestep=self.timestep,
                                force_limit=self.force_limit if self.devices is None else None,
                                divergence_limit=self.divergence_limit, compiled=self.compiled,
                                devices=self.devices, sensors=self.sensors)  # fmt: skip
            self._sims[key] = sim
        return sim

    def _ground(self, sim: ShearFrameSim, s: dict) -> tuple[np.ndarray, str]:
        rec = s["record"]
        if is_generator_spec(str(rec).split("?")[0]) and "seed=" not in rec.replace(" ", ""):  # "kt:pga=0.3g"
            spec, q, query = rec.partition("?")  # a new motion every reset, drawn from the env's seed
            rec = f"{spec},seed={int(self.np_random.integers(2**31))}{q}{query}"
        rec_key = rec if isinstance(rec, GroundMotion) else str(rec)  # a GroundMotion hashes by identity
        key = (rec_key, s["scale"], s["duration"], s["tail"], s["scale_to"])
        hit = self._motions.get(key)
        if hit is not None:
            self._motions.move_to_end(key)
            return hit
        motion = rec if isinstance(rec, GroundMotion) else load_motion(rec)
        if s["scale_to"] is not None:  # amplitude scaling to a target, then the factor ``scale`` on top
            motion = motion.scaled_to(s["scale_to"], T1=float(self.structure.modal().periods.max()))
        if s["scale"] != 1.0:
            motion = motion.scaled(s["scale"])
        if s["duration"] is not None:
            motion = motion.truncated(s["duration"])
        if s["tail"] > 0:
            motion = motion.with_tail(s["tail"])
        _, a = sim.ground_on_grid(motion)
        a.setflags(write=False)
        value = (a, motion.name)
        self._motions[key] = value
        if len(self._motions) > _CACHE_SIZE:
            self._motions.popitem(last=False)
        return value

    # ------------------------------------------------------------------ measurements
    def _measure(self, d: np.ndarray, d_dot: np.ndarray) -> np.ndarray:
        """Noise-free observation at the current time (accelerations with the held force)."""
        parts = [d, d_dot]
        if self.obs_ground_acc or self.obs_acc_abs:
            sim = self.sim
            mujoco.mj_forward(sim.model, sim.data)  # sensors at t_k; the next mj_step recomputes everything
            sd = sim.data.sensordata
            if self.obs_ground_acc:
                parts.append(sd[self._gacc_adr : self._gacc_adr + 1])
            if self.obs_acc_abs:
                parts.append(sd[self._acc_adr])
        if self.amd:
            lay, data = self.sim.layout, self.sim.data
            parts.append(np.array([data.qpos[lay.amd_qadr], data.qvel[lay.amd_vadr]]))
        return np.concatenate(parts)

    def _observe(self, d, d_dot) -> np.ndarray:
        if self.sensors is not None:  # what the instruments give: delayed, sampled MuJoCo sensors + seeded noise
            y = self.sim.measure(self._readings)
            z = np.concatenate([y[k] for k in self._readings])
            return z if self.observation == "si" else z / self.obs_scale
        z = self._measure(d, d_dot)
        if np.any(self.obs_noise_std > 0):
            z = z + self.np_random.normal(0.0, 1.0, self.obs_dim) * self.obs_noise_std
        if self.observation != "si":
            z = z / self.obs_scale
        if self.obs_delay == 0:
            return z
        self._buffer.append(z)
        return self._buffer[0].copy()

    @staticmethod
    def _drift(d: np.ndarray) -> np.ndarray:
        return np.diff(d, prepend=0.0)

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._active, self.sim = False, None  # a reset that fails below leaves no episode to step
        super().reset(seed=seed)
        s = self._episode_settings({} if options is None else options)
        self.episode_spec = self._spec_of(s)
        sim = self._sim_for(s["perturbation"], s["perturbation_which"])
        a, name = self._ground(sim, s)
        self.sim = sim
        self._acc_adr = sim.layout.acc_adr
        self._gacc_adr = sim.layout.gacc_adr
        # the sensors' noise from the reset seed: the same seed, the same episode
        noise = None if self.sensors is None else np.random.default_rng(self.np_random.integers(2**63))
        self.n_steps = sim.begin(a, control_period=self.control_period, exosystem=s["exosystem"], d0=s["d0"],
                                 d_dot0=s["d_dot0"], noise_rng=noise)  # fmt: skip
        self.record_name = name
        self._active = self.n_steps > 0
        self._buffer = collections.deque(maxlen=self.obs_delay + 1)
        d, d_dot = sim.relative_state()
        obs = self._observe(d, d_dot)
        if self.obs_delay:
            while len(self._buffer) < self._buffer.maxlen:  # the initial measurement until the first arrives
                self._buffer.appendleft(self._buffer[0])
            obs = self._buffer[0].copy()
        info = {"t": sim.time, "d": d.copy(), "d_dot": d_dot.copy(), "drift": self._drift(d),
                "record": name, "n_steps": self.n_steps}  # fmt: skip
        return obs, info

    def step(self, action):
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        if not self._active:
            raise RuntimeError("the episode is over (truncated or diverged): call reset()")
        a = np.asarray(action)
        if a.shape != (self.m,):
            raise ValueError(f"action must have shape ({self.m},): {self.m} entries, one per device; got shape {a.shape}")
        if a.dtype.kind not in "biuf":
            raise ValueError(f"action must be {self.m} numbers in [-1, 1], got {a.dtype} entries: {action!r}")
        a = a.astype(float)
        sim = self.sim
        smp = sim.env_step(a, self._step_F, self._step_dref, self._step_weights, self.acc_ref)
        reward = smp.r_drift + smp.r_acc + smp.r_ctrl
        obs = self._observe(smp.d, smp.d_dot)
        return self._conclude(obs, reward, smp.divergence, smp.d, smp.d_dot, smp.drift, smp.acc_abs, smp.ground_acc,
                              smp.U, smp.omega0, smp.r_drift, smp.r_acc, smp.r_ctrl, smp.device_force)  # fmt: skip

    def _conclude(self, obs, reward, divergence, d, d_dot, drift, acc_abs, ground_acc, U, omega0, r_drift, r_acc,
                  r_ctrl, device_force=None):  # fmt: skip
        """(obs, reward, terminated, truncated, info) of a step, from what it measured (arrays owned by info)."""
        sim = self.sim
        terminated = divergence is not None
        truncated = (not terminated) and sim.done
        self._active = not (terminated or truncated)
        t = sim.time
        info = {
            "t": t,
            "d": d,
            "d_dot": d_dot,
            "drift": drift,
            "sample_t": t - sim.control_period,
            "acc_abs": acc_abs,
            "ground_acc": ground_acc,
            "U": U,
            "device_force": U if device_force is None else device_force,
            "omega0": omega0,
            "reward_drift": r_drift,
            "reward_acc": r_acc,
            "reward_ctrl": r_ctrl,
        }
        if terminated:
            info |= {
                "divergence": str(divergence),
                "divergence_time": divergence.time,
                "divergence_storey": divergence.storey,
                "divergence_value": divergence.value,
            }
        return obs, reward, terminated, truncated, info

    @property
    def time(self) -> float:
        """Time t_k of the current state, s (0 before the first reset)."""
        return 0.0 if self.sim is None else self.sim.time

    # ------------------------------------------------------------------ rendering
    def _scene(self) -> mujoco.MjModel:
        """The scene (floor, light, cameras) around the nominal building: drawing only."""
        nominal = self._sim_for(0.0, "MCK")
        H = float(np.sum(self.structure.heights))
        xml = scene_xml("building.xml", self.n, H)
        return mujoco.MjModel.from_xml_string(xml, assets={"building.xml": nominal.xml.encode()})

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            model = self._scene()
            self._renderer = mujoco.Renderer(model, self.height, self.width)
            self._render_data = mujoco.MjData(model)
        rm, rd = self._renderer.model, self._render_data
        rd.qpos[:] = 0
        if self.sim is not None:
            src = self.sim.model
            for name in ["ground_joint"] + [f"x_{i + 1}" for i in range(self.n)]:
                q = float(self.sim.data.qpos[src.jnt_qposadr[src.joint(name).id]])
                if name != "ground_joint":
                    q *= self.render_magnification
                rd.qpos[rm.jnt_qposadr[rm.joint(name).id]] = q
        mujoco.mj_kinematics(rm, rd)
        mujoco.mj_camlight(rm, rd)  # camera poses (mj_kinematics alone leaves them at the origin)
        self._renderer.update_scene(rd, camera=self.camera)
        return self._renderer.render().copy()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
            self._render_data = None


def _device_specs(devices, sensors, force_limit, timestep: float, n: int):
    """(devices, sensors) validated for the env (clear errors naming the argument), before any simulation."""
    if devices is not None:
        if not isinstance(devices, ActuatorSpec):
            raise ValueError(f"devices must be an ActuatorSpec (dobc_mj.model.devices), got {type(devices).__name__}")
        if force_limit is not None:
            raise ValueError("give the capacity either as force_limit or in devices (ActuatorSpec.capacity), not both")
        if devices.capacity is None:
            raise ValueError("devices: the env needs a finite capacity (actions are fractions of it): "
                             "set ActuatorSpec.capacity")  # fmt: skip
        devices.check(timestep)
    if sensors is not None:
        if not isinstance(sensors, SensorSpec):
            raise ValueError(f"sensors must be a SensorSpec (dobc_mj.model.devices), got {type(sensors).__name__}")
        sensors.check(timestep)
    return devices, sensors


def _number(name: str, value) -> float:
    """``value`` as a float, else a ValueError naming the option."""
    if isinstance(value, (bool, np.bool_)) or value is None:
        raise ValueError(f"{name} must be a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None


def _positive(name: str, value) -> float:
    v = _number(name, value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def _nonnegative(name: str, value) -> float:
    v = _number(name, value)
    if not (math.isfinite(v) and v >= 0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return v


def run_episode(
    env: gymnasium.Env, controller: Controller | str, seed: int | None = None, options: dict | None = None
) -> dict[str, Any]:
    """Drive ``env`` with ``controller`` for one episode and return the trajectory.

    A controller with ``wants`` (output feedback) receives those readings from the observation channels
    (``env.channels``; in SI) through ``measure`` before each call.

    The controller is reset with the env's control period; at every step it receives the current time t_k
    and the *observed* (noisy, delayed if so configured) d = obs[:n], ḋ = obs[n:2n], and its force U_k (N)
    is sent as the action U_k / F_i (the env clips it to the force limit). With the env's ``devices``, a
    controller that commands net storey forces has them mapped to the device commands f = T U
    (:meth:`~dobc_mj.model.devices.ActuatorSpec.command_map`), sent as f / capacity, and is told the net
    storey forces delivered; one whose ``commands`` is ``"devices"`` sends f itself and is told the device
    forces (``info["device_force"]``), as :class:`~dobc_mj.physics.simulation.ShearFrameSim` does.

    Parameters
    ----------
    env : gymnasium.Env
        A ``ShearFrameEnv``, possibly wrapped (``gymnasium.make``).
    controller : Controller or str
        A controller, or a registered name (:func:`dobc_mj.control.registry.make_controller`, designed on the
        env's nominal structure).
    seed : int, optional
    options : dict, optional
        Reset options (see :data:`RESET_OPTIONS`).

    Returns
    -------
    dict
        N = number of steps taken. ``t`` (N+1,) s; ``d``, ``d_dot``, ``drift`` (N+1, n) m, m/s, m (true
        state at t_0 … t_N); ``obs`` (N+1, obs_dim); ``device_force`` (N, m) N (each device's force);
        ``action``, ``U`` (applied, N), ``U_requested`` (N; (N, m) device commands for a controller whose
        ``commands`` is ``"devices"``),
        ``acc_abs`` (m/s²), ``omega0`` (N) — each (N, n), and ``ground_acc`` (N,) m/s², at t_0 … t_{N−1};
        ``reward``, ``reward_drift``, ``reward_acc``, ``reward_ctrl`` (N,); ``diagnostics``: dict of
        (N, ...) controller signals; ``terminated``, ``truncated`` (bool); ``divergence`` (str or None).
    """
    base = env.unwrapped
    if not isinstance(base, ShearFrameEnv):
        raise ValueError(f"run_episode needs a ShearFrameEnv, got {type(base).__name__}")
    if isinstance(controller, str):
        controller = make_controller(controller, base.structure)
    n, F, T = base.n, base.force_limit, base.command_map
    devcmd = getattr(controller, "commands", "storeys") == "devices"
    controller.reset(base.control_period)
    obs, info = env.reset(seed=seed, options=options)
    t, d, d_dot, drift, observations = [info["t"]], [info["d"]], [info["d_dot"]], [info["drift"]], [obs]
    steps = collections.defaultdict(list)
    diagnostics = collections.defaultdict(list)
    terminated = truncated = False
    divergence = None
    wants = tuple(getattr(controller, "wants", ()) or ())
    missing = [w for w in wants if w not in base.channels]
    if missing:
        raise ValueError(f"run_episode: {getattr(controller, 'name', 'the controller')} reads {', '.join(missing)}, "
                         f"which the env does not observe (obs_ground_acc / obs_acc_abs / AMD devices)")  # fmt: skip
    while not (terminated or truncated):
        if wants:  # output feedback: the readings it wants, from the observation (in SI)
            z = obs * base.obs_scale
            controller.measure({w: z[base.channels[w]].copy() for w in wants})
        U_req = np.asarray(controller(base.time, obs[:n].copy(), obs[n : 2 * n].copy()), float)
        if not np.all(np.isfinite(U_req)):
            divergence = f"the controller asked for a non-finite force at t = {base.time:.3f} s: {U_req}"
            break
        for key, val in controller.diagnostics().items():
            diagnostics[key].append(np.asarray(val))
        action = (U_req if devcmd or T is None else T @ U_req) / F
        obs, reward, terminated, truncated, info = env.step(action)
        # as the simulation does: observers see the applied force (in the coordinates they command)
        controller.applied(np.array(info["device_force" if devcmd else "U"], float))
        steps["action"].append(action)
        steps["U_requested"].append(U_req)
        steps["reward"].append(reward)
        for key in ("U", "device_force", "acc_abs", "omega0", "ground_acc", "reward_drift", "reward_acc",
                    "reward_ctrl"):  # fmt: skip
            steps[key].append(info[key])
        t.append(info["t"])
        d.append(info["d"])
        d_dot.append(info["d_dot"])
        drift.append(info["drift"])
        observations.append(obs)
        if terminated:
            divergence = info["divergence"]
    N = len(t) - 1
    out = {"t": np.array(t), "d": np.array(d), "d_dot": np.array(d_dot), "drift": np.array(drift),
           "obs": np.array(observations)}  # fmt: skip
    m = base.m
    shapes = {"action": (m,), "U_requested": (m if devcmd else n,), "U": (n,), "device_force": (m,), "acc_abs": (n,),
              "omega0": (n,)}  # fmt: skip
    for key in ("action", "U_requested", "U", "device_force", "acc_abs", "omega0", "ground_acc", "reward",
                "reward_drift", "reward_acc", "reward_ctrl"):  # fmt: skip
        out[key] = np.array(steps[key], float).reshape((N,) + shapes.get(key, ()))
    out["diagnostics"] = {k: np.array(v) for k, v in diagnostics.items()}
    out |= {"terminated": bool(terminated), "truncated": bool(truncated), "divergence": divergence}
    return out
