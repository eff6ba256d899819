"""``dobc_mj/ShearFrame-v0``, natively vectorised: N buildings stepped in lockstep by ``mujoco.batch``.

``gymnasium.make_vec("dobc_mj/ShearFrame-v0", num_envs=N, vectorization_mode="vector_entry_point", **kwargs)``
builds :class:`ShearFrameVectorEnv`: the same env, episode by episode and step by step, as N
:class:`~dobc_mj.envs.shear_frame_v0.ShearFrameEnv` (tested to round-off), with the physics of the N
simulations in one ``mujoco.batch.Batch`` call per physics step and the reward and observation computed on
(N, n) arrays. Each sub-env has its own episode (record, scale, plant, ω0 — drawn from the distribution when
one is given) and its own length; sub-env i is seeded with ``seed + i`` as ``SyncVectorEnv`` does.

Autoreset follows Gymnasium 1.x's default, ``AutoresetMode.NEXT_STEP``: the step after a sub-env's episode
ended resets it (its action is ignored, its reward is 0, both flags are False) and returns its first
observation.

Supported: every constructor argument of the single env (``devices`` included: the actions command the
devices, as in the single env) except sensor noise, observation delay, ``sensors``, absolute accelerations
in the observation and rendering (they raise). ``info`` holds, per step, (N, …) arrays ``t``,
``d``, ``d_dot``, ``drift``, ``acc_abs``, ``U``, ``ground_acc`` and the three reward terms, and
``divergence`` (N,) bool.
"""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from dobc_mj.envs.shear_frame_v0 import ShearFrameEnv
from dobc_mj.evaluation.episode import EpisodeDistribution, EpisodeSpec
from dobc_mj.physics.simulation import ShearFrameSim

__all__ = ["ShearFrameVectorEnv"]

_UNSUPPORTED = {"obs_noise_std": 0.0, "obs_delay": 0, "obs_acc_abs": False, "render_mode": None, "sensors": None}
_MAX_FORCE = 1e10  # N: as the single env's divergence check


class ShearFrameVectorEnv(VectorEnv):
    """N shear frames in lockstep (see the module docstring).

    Parameters
    ----------
    num_envs : int
    nthread : int
        Threads of the batch (default 0: all CPUs; 1 leaves the other cores to a learner). The batch is
        persistent (each simulation keeps its MjData between calls).
    **kwargs
        The single env's arguments (:class:`~dobc_mj.envs.shear_frame_v0.ShearFrameEnv`).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, *, nthread: int = 0, **kwargs):
        import mujoco.batch

        for key, neutral in _UNSUPPORTED.items():
            value = kwargs.get(key, neutral)
            if np.any(np.asarray(value) != neutral) if value is not None else neutral is not None:
                raise ValueError(f"the vector env does not support {key}={value!r}; use the single env "
                                 f"(vectorization_mode='sync') for it")  # fmt: skip
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs!r}")
        self.num_envs = N = int(num_envs)
        self.template = env = ShearFrameEnv(**kwargs)  # validates every argument; defines spaces and scales
        if env.amd:
            raise ValueError("the vector env does not support devices with placement 'amd' (its observation holds "
                             "the AMD's state); use the single env (vectorization_mode='sync')")  # fmt: skip
        self.n = env.n
        self.single_action_space, self.single_observation_space = env.action_space, env.observation_space
        self.action_space = batch_space(self.single_action_space, N)
        self.observation_space = batch_space(self.single_observation_space, N)
        self.structure, self.force_limit, self.obs_scale = env.structure, env.force_limit, env.obs_scale
        self.control_period, self.timestep = env.control_period, env.timestep
        self.sub = int(round(env.control_period / env.timestep))
        self._weights = (env.drift_weight, env.acc_weight, env.ctrl_weight)
        self._drift_ref, self._acc_ref = np.asarray(env.drift_ref, float), env.acc_ref
        self._ground_obs = env.obs_ground_acc
        self.distribution = env.distribution
        self._base = env.base_spec()
        self._sims: dict[tuple, ShearFrameSim] = {}
        nominal = self._sim((0.0, "MCK"))
        self.divergence_limit = nominal.divergence_limit
        m = nominal.model
        lay = nominal.layout  # the named addresses, as the single env's simulation resolves them
        self._qadr, self._vadr, self._uid, self._acc_adr = lay.qadr, lay.vadr, lay.u_ids, lay.acc_adr
        self._drive, self._drive_act = lay.drive_id, lay.drive_act
        self.batch = mujoco.batch.Batch(m, N, int(nthread), persistent=True)
        self._qpos, self._qvel = self.batch.bind("qpos"), self.batch.bind("qvel")
        self._ctrl, self._act = self.batch.bind("ctrl"), self.batch.bind("act")
        self._qfrc = self.batch.bind("qfrc_applied")
        self._sens, self._afrc = self.batch.bind("sensordata"), self.batch.bind("actuator_force")
        self._rngs = [seeding.np_random()[0] for _ in range(N)]
        self._models = [m] * N
        self._specs: list[EpisodeSpec | None] = [None] * N
        self._a = self._slope = self._w0 = None
        self._nctrl = np.zeros(N, int)
        self._k = np.zeros(N, int)
        self._ended = np.zeros(N, bool)
        self._started = False
        self._substeps = np.arange(self.sub)
        self._any_w0 = True
        if not (np.all(np.diff(self._uid) == 1) and np.all(np.diff(self._vadr) == 1)):
            raise ValueError("the storey actuators and joints must be consecutive in the model "
                             "(as mjcf.py writes them)")
        self._v0 = int(self._vadr[0])

    # ------------------------------------------------------------------ episodes
    def _sim(self, key) -> ShearFrameSim:
        sim = self._sims.get(key)
        if sim is None:
            factor, which = key
            plant = self.structure if factor == 0 else self.structure.perturbed(factor, which)
            dev = self.template.devices
            sim = ShearFrameSim(plant, timestep=self.timestep, force_limit=self.force_limit if dev is None else None,
                                divergence_limit=self.template.divergence_limit, devices=dev)  # fmt: skip
            self._sims[key] = sim
        return sim

    def _draw(self, i: int, options: dict) -> EpisodeSpec:
        spec = options.get("spec")
        if spec is not None:
            return spec
        dist = options.get("distribution", self.distribution)
        if dist is not None:
            return EpisodeDistribution.from_options(dist, self._base).draw(self._rngs[i])
        return self._base

    def _plan(self, ids, options: dict) -> None:
        """Episode arrays of the sub-envs ``ids`` (ground on the physics grid, ω0), padded to a common length."""
        unknown = set(options) - {"spec", "distribution"}
        if unknown:
            raise ValueError(f"the vector env's reset options are 'spec' and 'distribution', got {sorted(unknown)}")
        rows = {}
        for i in ids:
            spec = self._draw(i, options)
            sim = self._sim((0.0, "MCK") if spec.perturbation == 0 else (spec.perturbation, spec.which))
            _, a = sim.ground_on_grid(spec.motion())
            nctrl = (a.size - 1) // self.sub
            nphys = nctrl * self.sub
            exo = spec.exosystem()
            # ω0 held at its value at the middle of each physics step, as ShearFrameSim.begin holds it
            w0 = exo.omega0((np.arange(nphys) + 0.5) * self.timestep) if exo is not None else np.zeros((nphys, self.n))
            rows[i] = (a[: nphys + 1], w0, nctrl)
            self._specs[i] = spec
            self._models[i] = sim.model
        length = max([r[0].size for r in rows.values()] + ([self._a.shape[1]] if self._a is not None else []))
        N = self.num_envs

        def grow(x, shape):
            out = np.zeros(shape)
            if x is not None:
                out[:, : x.shape[1]] = x
            return out

        self._a = grow(self._a, (N, length))
        self._w0 = grow(self._w0, (N, length - 1, self.n))
        for i, (a, w0, nctrl) in rows.items():
            self._a[i] = 0.0
            self._a[i, : a.size] = a
            self._w0[i] = 0.0
            self._w0[i, : w0.shape[0]] = w0
            self._nctrl[i] = nctrl
        self._slope = np.diff(self._a, axis=1) / self.timestep
        self._any_w0 = any(s.disturbance for s in self._specs if s is not None)
        self.batch.set_models(self._models)
        ids = np.asarray(ids, int)
        self.batch.reset(ids)
        self._act[ids, self._drive_act] = self._a[ids, 0]
        self._k[ids] = 0
        self._ended[ids] = False

    def _observe(self) -> np.ndarray:
        parts = [self._qpos[:, self._qadr], self._qvel[:, self._vadr]]
        if self._ground_obs:
            parts.append(self._a[np.arange(self.num_envs), self._k * self.sub][:, None])
        return np.concatenate(parts, axis=1) / self.obs_scale

    # ------------------------------------------------------------------ VectorEnv API
    def reset(self, *, seed=None, options=None):
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"reset needs one seed or {self.num_envs}, got {len(seeds)}")
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        self._plan(range(self.num_envs), options or {})
        self._started = True
        obs = self._observe()
        info = {"t": np.zeros(self.num_envs), "n_steps": self._nctrl.copy(),
                "record": np.array([s.record for s in self._specs], dtype=object)}  # fmt: skip
        return obs, info

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        N, n = self.num_envs, self.n
        m = self.template.m  # devices per building (the action's width)
        a = np.asarray(actions, dtype=float).reshape(N, m)
        redo = np.flatnonzero(self._ended)
        live = np.flatnonzero(~self._ended)
        if not np.all(np.isfinite(a[live])):
            raise ValueError(f"action has a non-finite entry: {a}")
        U = np.clip(a, -1.0, 1.0) * self.force_limit
        rows = np.arange(N)
        acc = np.zeros((N, n))
        Uap = np.zeros((N, m))
        ground = np.zeros(N)
        base = self._k * self.sub
        ground = self._a[rows, base]
        if live.size:
            every = live.size == N
            ids = None if every else live
            sel = slice(None) if every else live
            self._ctrl[sel, self._uid[0] : self._uid[-1] + 1] = U[sel]  # u_1 … u_n are consecutive actuators
            p = (base[sel, None] + self._substeps)  # (·, sub) physics-step indices of this control period
            r = rows[sel, None]
            slope, act = self._slope[r, p], self._a[r, p]
            w0 = self._w0[r, p] if self._any_w0 else None
            for j in range(self.sub):
                self._ctrl[sel, self._drive] = slope[:, j]
                self._act[sel, self._drive_act] = act[:, j]
                if w0 is not None:
                    self._qfrc[sel, self._v0 : self._v0 + self.n] = w0[:, j]
                self.batch.step(ids)
                if j == 0:  # the sensors describe the start of the step: t_k with U_k applied
                    acc = self._sens[:, self._acc_adr]
                    Uap = self._afrc[:, self._uid]
            self._k[sel] += 1
        d, v = self._qpos[:, self._qadr].copy(), self._qvel[:, self._vadr].copy()
        drift = np.diff(d, axis=1, prepend=0.0)
        wd, wa, wc = self._weights
        r_drift = -wd * np.mean((drift / self._drift_ref) ** 2, axis=1)
        r_acc = -wa * np.mean((acc / self._acc_ref) ** 2, axis=1)
        r_ctrl = -wc * np.mean((Uap / self.force_limit) ** 2, axis=1)
        reward = r_drift + r_acc + r_ctrl
        diverged = ~np.all(np.isfinite(d), axis=1) | (np.abs(d).max(axis=1) > self.divergence_limit)
        terminated = diverged & ~self._ended
        truncated = ~terminated & ~self._ended & (self._k >= self._nctrl)
        if redo.size:  # NEXT_STEP autoreset of the sub-envs whose episode ended at the previous step
            self._plan(redo, {})
            reward[redo] = r_drift[redo] = r_acc[redo] = r_ctrl[redo] = 0.0
            d[redo], v[redo] = self._qpos[redo][:, self._qadr], self._qvel[redo][:, self._vadr]
            drift[redo] = np.diff(d[redo], axis=1, prepend=0.0)
        self._ended = terminated | truncated
        obs = self._observe()
        t = self._k * self.control_period
        S = None if self.template.devices is None else self.template.devices.force_map(n)
        info = {"t": t, "d": d, "d_dot": v, "drift": drift, "acc_abs": acc, "U": Uap if S is None else Uap @ S.T,
                "device_force": Uap, "ground_acc": ground,
                "reward_drift": r_drift, "reward_acc": r_acc, "reward_ctrl": r_ctrl,
                "divergence": terminated}  # fmt: skip
        return obs, reward, terminated, truncated, info

    def close_extras(self, **kwargs):
        self.template.close()
