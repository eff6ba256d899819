"""``dobc-mj train``: a learned baseline, trained on the env and scored by ``compare`` on held-out records.

Needs the optional extra: ``pip install '.[rl]'`` (stable-baselines3, which brings torch). The framework is
imported only here, lazily; everything the policy needs afterwards — its numpy weights file — is written by
:func:`export_policy` and read by :mod:`dobc_mj.control.policy` without any deep-learning framework.

The job:

1. trains SAC (default) or PPO on a seeded distribution of training episodes
   (:class:`~dobc_mj.evaluation.episode.EpisodeDistribution`: synthetic Kanai–Tajimi motions by default, random
   scale and plant perturbation, ω0 on, windows of ``window`` s), with the env's normalised observation
   (d, ḋ: what a :class:`~dobc_mj.control.base.Controller` receives) and the drift-led reward preset;
2. exports the policy (``policy.npz``, the observation normalisation and the force scaling baked in);
3. scores it with ``compare``'s machinery next to the baselines (default LQR) on held-out records it never
   saw, nominal and perturbed plants, at the same actuator capacity (the episode spec's);
4. writes ``learning_curve.png`` / ``learning_curve.csv``, ``evaluation.md`` / ``.csv`` and ``train.json``.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dobc_mj.evaluation.episode import DEFAULT_SPEC, EpisodeDistribution, EpisodeSpec

__all__ = ["ALGORITHMS", "TrainConfig", "require_rl", "make_training_env", "export_policy", "train"]

ALGORITHMS = ("sac", "ppo")
DEFAULT_OUTPUT = "./dobc-mj-output/train"
_HINT = "pip install '.[rl]'  (or: pip install 'dobc-mj[rl]')"


def require_rl():
    """Import and return ``stable_baselines3``, or raise a one-line error naming the extra to install."""
    try:
        import stable_baselines3
    except ImportError as exc:
        raise RuntimeError(f"training needs the optional 'rl' extra (stable-baselines3 + torch): {_HINT}") from exc
    return stable_baselines3


@dataclass(frozen=True)
class TrainConfig:
    """What ``dobc-mj train`` trains and how it is scored.

    Attributes
    ----------
    algorithm : {"sac", "ppo"}
    steps : int
        Environment steps of training (control periods; 200 per simulated second).
    seed : int
        Seeds the framework, the networks and the episode draws.
    train_records : tuple of str
        Records of the training pool (names, paths); ``synthetic`` Kanai–Tajimi motions are added.
    synthetic : int
        Synthetic training motions (seeds 0 … synthetic − 1).
    eval_records : tuple of str
        Held-out records of the evaluation (must not be in ``train_records``).
    eval_perturbations : tuple of str
        Plants of the evaluation (compare's presets).
    eval_duration : float or None, s
        Cut the evaluation records (None: whole records).
    baselines : tuple of str
        Controllers scored next to the policy.
    window : float, s
        Duration of a training episode (the first ``window`` s of the drawn motion).
    scale, perturbation : (low, high)
        Uniform ranges of the training draws.
    n_envs : int
        Parallel training envs (in this process).
    net : tuple of int
        Hidden layer sizes (actor and critic).
    gamma : float
        Discount (0.99: a horizon of ~100 steps = 0.5 s, about half the first modal period).
    reward_preset : str
        The env's reward preset (``"drift"``: J1/J4-led).
    spec : EpisodeSpec
        Control period, capacity, ω0 of training and evaluation (default the shared one).
    normalize : bool
        VecNormalize the observations (its statistics are baked into the exported file).
    max_minutes : float or None
        Stop training after this wall time even if ``steps`` are not done (the steps done are reported).
    extra : dict
        Keyword arguments passed to the framework's algorithm (e.g. ``{"learning_rate": 1e-3}``).
    """

    algorithm: str = "sac"
    steps: int = 50_000
    seed: int = 0
    train_records: tuple = ()
    synthetic: int = 200
    eval_records: tuple = ("elcentro", "hachinohe", "northridge", "kobe")
    eval_perturbations: tuple = ("nominal", "-25% MCK", "+50% MCK")
    eval_duration: float | None = None
    baselines: tuple = ("lqr",)
    window: float = 10.0
    scale: tuple = (0.5, 1.5)
    perturbation: tuple = (-0.3, 0.6)
    n_envs: int = 1
    net: tuple = (64, 64)
    gamma: float = 0.99
    reward_preset: str = "drift"
    spec: EpisodeSpec = DEFAULT_SPEC
    normalize: bool = False
    max_minutes: float | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {self.algorithm!r}")
        if int(self.steps) < 1:
            raise ValueError(f"steps must be a positive number of environment steps, got {self.steps!r}")
        leak = set(map(str, self.train_records)) & set(map(str, self.eval_records))
        if leak:
            raise ValueError(f"held-out records {sorted(leak)} are also training records: "
                             "the evaluation would not be held out")
        if not self.eval_records:
            raise ValueError("no held-out record to evaluate on")
        if not (self.window > 0):
            raise ValueError(f"window must be a positive number of seconds, got {self.window!r}")
        if int(self.n_envs) < 1:
            raise ValueError(f"n_envs must be >= 1, got {self.n_envs!r}")

    def distribution(self) -> EpisodeDistribution:
        return EpisodeDistribution(records=tuple(self.train_records), synthetic=self.synthetic, scale=self.scale,
                                   perturbation=self.perturbation, which=("MCK", "KC", "M"),
                                   base=self.spec.replace(duration=self.window))  # fmt: skip

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["spec"] = self.spec.as_dict()
        return d


def make_training_env(config: TrainConfig):
    """One training env: the distribution of :meth:`TrainConfig.distribution`, normalised observations."""
    from dobc_mj.envs.shear_frame_v0 import ShearFrameEnv

    dist = config.distribution()
    return ShearFrameEnv(spec=dist.base, distribution=dist, observation="normalised",
                         reward_preset=config.reward_preset)  # fmt: skip


# ---------------------------------------------------------------------------------------------- export
def _linears(module):
    import torch

    return [m for m in module.modules() if isinstance(m, torch.nn.Linear)]


def _activation(module) -> str:
    import torch

    acts = {type(m) for m in module.modules() if isinstance(m, (torch.nn.ReLU, torch.nn.Tanh))}
    if acts == {torch.nn.ReLU}:
        return "relu"
    if acts == {torch.nn.Tanh}:
        return "tanh"
    raise ValueError(f"cannot export a policy with activations {sorted(a.__name__ for a in acts)} (relu or tanh only)")


def export_policy(model, env, *, vecnormalize=None, training: dict | None = None, spec: EpisodeSpec | None = None):
    """A :class:`~dobc_mj.control.policy.PolicyController` equal to ``model.predict(obs, deterministic=True)``.

    Parameters
    ----------
    model : stable_baselines3.SAC or stable_baselines3.PPO
        With an MLP policy (relu or tanh) on a flat observation.
    env : ShearFrameEnv
        The (unwrapped) training env: its ``obs_scale`` and ``force_limit`` are baked in.
    vecnormalize : stable_baselines3.common.vec_env.VecNormalize, optional
        Its observation statistics are baked in.
    """
    from stable_baselines3 import PPO, SAC

    from dobc_mj.control.policy import PolicyController

    pol = model.policy
    if isinstance(model, SAC):
        layers = _linears(pol.actor.latent_pi) + [pol.actor.mu]
        act, squash = _activation(pol.actor.latent_pi), "tanh"
    elif isinstance(model, PPO):
        if not pol.share_features_extractor and pol.pi_features_extractor is not pol.features_extractor:
            pass  # flatten extractors only: nothing to export
        layers = _linears(pol.mlp_extractor.policy_net) + [pol.action_net]
        act, squash = _activation(pol.mlp_extractor.policy_net), "clip"
    else:
        raise ValueError(f"cannot export a {type(model).__name__} policy (SAC or PPO only)")
    W = [lay.weight.detach().cpu().numpy().astype(float).T for lay in layers]
    b = [lay.bias.detach().cpu().numpy().astype(float) for lay in layers]
    dim = W[0].shape[0]
    kw = {}
    if vecnormalize is not None and vecnormalize.norm_obs:
        rms = vecnormalize.obs_rms
        kw = dict(obs_mean=rms.mean, obs_var=rms.var, obs_clip=vecnormalize.clip_obs, obs_eps=vecnormalize.epsilon)
    base = env.unwrapped
    channels = [f"d_{i + 1}" for i in range(base.n)] + [f"d_dot_{i + 1}" for i in range(base.n)]
    if dim != len(channels):
        raise ValueError(f"the policy observes {dim} channels; export supports the (d, d_dot) observation only")
    spec = spec or base.episode_spec or base.base_spec()
    return PolicyController(W, b, activation=act, squash=squash, obs_scale=base.obs_scale, force_limit=base.force_limit,
                            channels=channels, spec=spec.as_dict(), training=training or {}, **kw)  # fmt: skip


# ---------------------------------------------------------------------------------------------- training
def _versions() -> dict:
    import gymnasium
    import stable_baselines3
    import torch

    return {"stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__,
            "gymnasium": gymnasium.__version__}  # fmt: skip


def _build(config: TrainConfig):
    sb3 = require_rl()
    import torch
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)  # 2 shared cores: one for the env, one for the update
    envs = []
    for i in range(int(config.n_envs)):
        envs.append(lambda i=i: Monitor(make_training_env(config)))
    venv = DummyVecEnv(envs)
    venv.seed(config.seed)
    norm = None
    if config.normalize:
        venv = norm = VecNormalize(venv, norm_obs=True, norm_reward=False, gamma=config.gamma)
    kwargs = dict(policy_kwargs={"net_arch": list(config.net)}, gamma=config.gamma, seed=config.seed, verbose=0,
                  device="cpu")  # fmt: skip
    if config.algorithm == "sac":
        kwargs |= dict(learning_starts=min(2000, max(100, int(config.steps) // 10)), batch_size=256,
                       buffer_size=max(int(config.steps), 1000))  # fmt: skip
        model = sb3.SAC("MlpPolicy", venv, **(kwargs | config.extra))
    else:
        n_steps = max(16, min(256, int(config.steps) // int(config.n_envs)))
        kwargs |= dict(n_steps=n_steps, batch_size=min(256, n_steps * int(config.n_envs)))
        model = sb3.PPO("MlpPolicy", venv, **(kwargs | config.extra))
    return model, venv, norm


class _Curve:
    """Per finished episode: timesteps so far, return, length, mean reward per step; stops at the time limit."""

    def __init__(self, max_seconds: float | None = None):
        self.rows = []
        self.deadline = None if max_seconds is None else time.perf_counter() + float(max_seconds)

    def callback(self):
        from stable_baselines3.common.callbacks import BaseCallback

        rows, deadline = self.rows, self.deadline

        class Record(BaseCallback):
            def _on_step(self) -> bool:
                if deadline is not None and time.perf_counter() > deadline:
                    return False
                for info in self.locals.get("infos", []):
                    ep = info.get("episode")
                    if ep is not None:
                        rows.append({"timesteps": int(self.num_timesteps), "return": float(ep["r"]),
                                     "length": int(ep["l"]), "reward_per_step": float(ep["r"]) / max(1, int(ep["l"]))})
                return True

        return Record()


def train(config: TrainConfig, output=DEFAULT_OUTPUT, *, workers: int = 1, progress: bool = False,
          command: str | None = None, evaluate: bool = True) -> dict:  # fmt: skip
    """Train, export, evaluate and write every output; returns a summary (also written to ``train.json``).

    Returns
    -------
    dict
        ``policy`` (path), ``learning_curve`` (rows), ``evaluation`` (compare rows), ``summary`` (per
        controller), ``train_s``, ``steps_per_s``, ``files``.
    """
    from dobc_mj.control.policy import save_policy

    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    model, venv, norm = _build(config)
    curve = _Curve(None if config.max_minutes is None else 60.0 * config.max_minutes)
    start = time.perf_counter()
    model.learn(total_timesteps=int(config.steps), callback=curve.callback(), progress_bar=progress)
    train_s = time.perf_counter() - start
    done = int(model.num_timesteps)
    training = {"algorithm": config.algorithm, "steps": done, "steps_requested": int(config.steps),
                "seed": int(config.seed), "command": command, "train_s": train_s, "steps_per_s": done / train_s,
                "config": config.as_dict(), "versions": _versions()}  # fmt: skip
    env0 = venv.venv.envs[0] if norm is not None else venv.envs[0]
    policy = export_policy(model, env0, vecnormalize=norm, training=training, spec=config.spec)
    files = {"policy": save_policy(policy, out / "policy.npz")}
    files |= _write_curve(curve.rows, out)
    model.save(out / "model.zip")  # the framework's own checkpoint, to continue training
    result = {"policy": str(files["policy"]), "learning_curve": curve.rows, "train_s": train_s, "steps": done,
              "steps_per_s": training["steps_per_s"]}  # fmt: skip
    if evaluate:
        result |= evaluate_policy(files["policy"], config, out, workers=workers, progress=progress)
        files |= result.pop("files")
    result["files"] = {k: str(v) for k, v in files.items()}
    (out / "train.json").write_text(json.dumps(_jsonable({"training": training} | result), indent=2) + "\n")
    result["files"]["json"] = str(out / "train.json")
    return result


def evaluate_policy(policy_path, config: TrainConfig, output, *, workers: int = 1, progress: bool = False,
                    name: str | None = None) -> dict:  # fmt: skip
    """Score the policy file and the baselines with ``compare`` on the held-out records (same spec)."""
    from dobc_mj.evaluation.compare import format_table, run_suite, summarize, write_outputs

    out = Path(output)
    spec = config.spec
    ctrl = name or f"policy:{policy_path}"
    rows = run_suite([*config.baselines, ctrl], config.eval_records, (1.0,), config.eval_perturbations,
                     duration=config.eval_duration, workers=workers, progress=progress, disturbance=spec.disturbance,
                     xi0=spec.xi0, timestep=spec.timestep, control_period=spec.control_period,
                     force_limit=spec.force_limit, force_ratio=spec.force_ratio, tail=spec.tail)  # fmt: skip
    paths = write_outputs(rows, out / "evaluation")
    table = format_table(rows)
    (out / "evaluation.md").write_text("# Held-out evaluation\n\n" + table + "\n")
    return {"evaluation": rows, "summary": summarize(rows), "table": table,
            "files": {"evaluation_md": out / "evaluation.md", "evaluation_csv": paths["csv"]}}  # fmt: skip


def _write_curve(rows: list[dict], out: Path) -> dict:
    from dobc_mj.viz.figures import learning_curve_figure, save_figure

    csv_path = out / "learning_curve.csv"
    with csv_path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["timesteps", "return", "length", "reward_per_step"])
        w.writeheader()
        w.writerows(rows)
    png = out / "learning_curve.png"
    save_figure(learning_curve_figure(rows), png)
    return {"learning_curve_csv": csv_path, "learning_curve_png": png}


def _jsonable(v):
    if isinstance(v, float) and not np.isfinite(v):
        return None
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, Path):
        return str(v)
    return v
