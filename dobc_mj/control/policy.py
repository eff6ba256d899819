"""Trained policies as controllers: an MLP evaluated in numpy from an exported weights file.

A policy trained on the env (``dobc-mj train``, :mod:`dobc_mj.jobs.train`) is exported to a ``.npz`` file
that holds everything inference needs — the layer weights, the activation, the observation scaling of the
env, the observation normalisation of the training (VecNormalize statistics) and the action scaling to
newtons — so that scoring a policy needs no deep-learning framework. :class:`PolicyController` implements the
:class:`~dobc_mj.control.base.Controller` interface: it runs in ``ShearFrameSim.run``, the env's
``run_episode``, ``dobc-mj compare --controllers lqr,policy:PATH`` and ``dobc-mj replay --controller
policy:PATH``.

Checkpoint format (``format = "dobc-mj-policy/1"``), numpy ``.npz`` of these arrays:

================  ==========================  =================================================================
key               shape / type                meaning
================  ==========================  =================================================================
``format``        str                         ``"dobc-mj-policy/1"``
``W0`` … ``W{L-1}`` (in, out) float64         layer weights; layer l maps h ↦ h @ W_l + b_l
``b0`` … ``b{L-1}`` (out,) float64            layer biases
``activation``    str                         ``"relu"`` or ``"tanh"``, after every layer but the last
``squash``        str                         ``"tanh"`` (SAC: a = tanh(out)) or ``"clip"`` (PPO: a = clip(out, −1, 1))
``channels``      (obs_dim,) str              observation channels, in order: ``d_i``, ``d_dot_i`` (i = 1 … n)
``obs_scale``     (obs_dim,) float64          physical unit of each channel (the env's ``obs_scale``): z = o / scale
``obs_mean``      (obs_dim,) float64          normalisation: ẑ = clip((z − mean) / sqrt(var + eps), −clip, clip)
``obs_var``       (obs_dim,) float64          (mean 0, var 1 − eps, clip inf when trained without VecNormalize)
``obs_clip``      float                       
``obs_eps``       float
``force_limit``   (n,) float64, N             U_i = a_i · F_i
``spec``          str (JSON)                  the :class:`~dobc_mj.evaluation.episode.EpisodeSpec` fields of the
                                              training episodes (control period, capacity, …)
``training``      str (JSON)                  algorithm, steps, seed, command line, framework versions
================  ==========================  =================================================================

The observation is what the Controller interface receives, (d, ḋ): a policy trained with extra channels
(ground or absolute accelerations) can be evaluated on the env's observations (:meth:`PolicyController.act`)
but not as a Controller, and loading it as one raises.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from dobc_mj.control.base import CompiledLaw, Controller

__all__ = ["FORMAT", "ACTIVATIONS", "PolicyController", "load_policy", "save_policy", "shipped_policies",
           "shipped_policy_path"]

FORMAT = "dobc-mj-policy/1"
ACTIVATIONS = {"relu": lambda x: np.maximum(x, 0.0), "tanh": np.tanh}
_SQUASH = ("tanh", "clip")


def _state_channels(n: int) -> list[str]:
    return [f"d_{i + 1}" for i in range(n)] + [f"d_dot_{i + 1}" for i in range(n)]


class PolicyController(Controller):
    """An exported MLP policy as a controller (numpy only).

    Parameters
    ----------
    weights : list of (in, out) ndarray
    biases : list of (out,) ndarray
    activation : {"relu", "tanh"}
    squash : {"tanh", "clip"}
    obs_scale, obs_mean, obs_var : (obs_dim,) ndarray
    obs_clip, obs_eps : float
    force_limit : (n,) ndarray, N
    channels : sequence of str, optional
        Observation channels (default d_1 … d_n, d_dot_1 … d_dot_n).
    spec : dict, optional
        EpisodeSpec fields of the training episodes.
    training : dict, optional
        How it was trained.
    name : str
    """

    def __init__(self, weights, biases, *, activation="relu", squash="tanh", obs_scale=None, obs_mean=None,
                 obs_var=None, obs_clip=np.inf, obs_eps=1e-8, force_limit, channels=None, spec=None, training=None,
                 name="policy"):  # fmt: skip
        self.W = [np.array(w, float) for w in weights]
        self.b = [np.array(b, float).reshape(-1) for b in biases]
        if not self.W or len(self.W) != len(self.b):
            raise ValueError(f"a policy needs as many weight matrices as bias vectors (>= 1), "
                             f"got {len(self.W)} and {len(self.b)}")
        for i, (w, b) in enumerate(zip(self.W, self.b)):
            if w.ndim != 2 or w.shape[1] != b.size or (i and w.shape[0] != self.W[i - 1].shape[1]):
                raise ValueError(f"policy layer {i}: weights {w.shape} and bias {b.shape} do not chain")
        if activation not in ACTIVATIONS:
            raise ValueError(f"policy activation must be one of {', '.join(ACTIVATIONS)}, got {activation!r}")
        if squash not in _SQUASH:
            raise ValueError(f"policy squash must be one of {', '.join(_SQUASH)}, got {squash!r}")
        self.activation, self.squash = str(activation), str(squash)
        self.force_limit = np.array(force_limit, float).reshape(-1)
        self.n = n = self.force_limit.size
        if self.W[-1].shape[1] != n or not np.all(np.isfinite(self.force_limit)) or np.any(self.force_limit <= 0):
            raise ValueError(f"policy: {self.W[-1].shape[1]} outputs but {n} positive finite force limits")
        self.obs_dim = dim = self.W[0].shape[0]
        self.channels = tuple(_state_channels(n) if channels is None else (str(c) for c in channels))
        if len(self.channels) != dim:
            raise ValueError(f"policy: {len(self.channels)} observation channels but the first layer takes {dim}")

        def vec(x, default):
            v = np.full(dim, default, float) if x is None else np.array(x, float).reshape(-1)
            if v.shape != (dim,) or not np.all(np.isfinite(v)):
                raise ValueError(f"policy: observation statistics must be {dim} finite values, got shape {v.shape}")
            return v

        self.obs_scale = vec(obs_scale, 1.0)
        self.obs_mean = vec(obs_mean, 0.0)
        self.obs_var = vec(obs_var, 1.0 - float(obs_eps))
        if np.any(self.obs_scale <= 0) or np.any(self.obs_var < 0):
            raise ValueError("policy: obs_scale must be > 0 and obs_var >= 0")
        self.obs_clip, self.obs_eps = float(obs_clip), float(obs_eps)
        self._inv_std = 1.0 / np.sqrt(self.obs_var + self.obs_eps)
        self.spec = dict(spec or {})
        self.training = dict(training or {})
        devices = self.spec.get("devices")  # trained on devices other than ground-reacting: it commands them
        if isinstance(devices, dict) and devices.get("placement", "ground") != "ground":
            self.commands = "devices"
        self.name = name
        self._last = {}

    # ------------------------------------------------------------------ inference
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action(s) in [−1, 1] for env observations ``obs`` (obs_dim,) or (N, obs_dim).

        ``obs`` is what the env returns (already divided by ``obs_scale``); the VecNormalize statistics are
        applied here.
        """
        z = (np.asarray(obs, float) - self.obs_mean) * self._inv_std
        h = np.clip(z, -self.obs_clip, self.obs_clip)
        f = ACTIVATIONS[self.activation]
        last = len(self.W) - 1
        for i, (w, b) in enumerate(zip(self.W, self.b)):
            h = h @ w + b
            if i < last:
                h = f(h)
        return np.tanh(h) if self.squash == "tanh" else np.clip(h, -1.0, 1.0)

    def reset(self, dt: float) -> None:
        super().reset(dt)
        if self.channels != tuple(_state_channels(self.n)):
            raise ValueError(f"policy {self.name!r} observes {', '.join(self.channels)}; as a Controller it receives "
                             f"only d and d_dot: evaluate it on the env's observations with act()")  # fmt: skip
        self._last = {}

    def __call__(self, t, d, d_dot):
        a = self.act(np.concatenate([np.asarray(d, float), np.asarray(d_dot, float)]) / self.obs_scale)
        self._last = {"action": a}
        return a * self.force_limit

    def diagnostics(self):
        return {k: v.copy() for k, v in self._last.items()}

    # ------------------------------------------------------------------ compiled
    def compiled_law(self) -> CompiledLaw | None:
        """Kind ``"mlp"``: ``(dims, W (row-major, concatenated), b, relu, squash tanh, obs_scale, obs_mean,
        1/std, obs_clip, force_limit)``; the kernel state is ``[x_{k−1} (2n), U held (n)]`` (the law keeps
        none). None for a subclass that changes the call or for observation channels other than (d, ḋ)."""
        if type(self).__call__ is not PolicyController.__call__ or type(self).act is not PolicyController.act \
                or self.channels != tuple(_state_channels(self.n)):  # fmt: skip
            return None
        dims = np.array([self.W[0].shape[0]] + [w.shape[1] for w in self.W], dtype=np.int64)
        Wf = np.ascontiguousarray(np.concatenate([w.reshape(-1) for w in self.W]))
        bf = np.ascontiguousarray(np.concatenate(self.b))
        params = (dims, Wf, bf, self.activation == "relu", self.squash == "tanh", self.obs_scale, self.obs_mean,
                  self._inv_std, self.obs_clip, self.force_limit)  # fmt: skip
        return CompiledLaw("mlp", params, {"U": self.n, "action": self.n})

    def export_state(self) -> tuple[bool, np.ndarray]:
        return False, np.zeros(3 * self.n)

    def import_state(self, started: bool, state: np.ndarray, last: dict[str, np.ndarray]) -> None:
        self._last = {"action": np.array(last["action"], dtype=float)}

    def compiled_diagnostics(self, d: np.ndarray, d_dot: np.ndarray, rows: dict[str, np.ndarray]) -> dict:
        return {"action": rows["action"]}

    # ------------------------------------------------------------------ files
    def arrays(self) -> dict:
        """The checkpoint arrays (see the module table)."""
        out = {"format": np.array(FORMAT), "activation": np.array(self.activation), "squash": np.array(self.squash),
               "channels": np.array(self.channels), "obs_scale": self.obs_scale, "obs_mean": self.obs_mean,
               "obs_var": self.obs_var, "obs_clip": np.array(self.obs_clip), "obs_eps": np.array(self.obs_eps),
               "force_limit": self.force_limit, "spec": np.array(json.dumps(self.spec)),
               "training": np.array(json.dumps(self.training))}  # fmt: skip
        for i, (w, b) in enumerate(zip(self.W, self.b)):
            out[f"W{i}"], out[f"b{i}"] = w, b
        return out


def save_policy(policy: PolicyController, path) -> Path:
    """Write ``policy`` to ``path`` (.npz, see the module table); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **policy.arrays())
    os.replace(tmp, path)
    return path


def load_policy(path, *, name: str | None = None) -> PolicyController:
    """A :class:`PolicyController` from a checkpoint written by :func:`save_policy`."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"policy file {str(path)!r} does not exist")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise ValueError(f"policy file {str(path)!r} is not a readable .npz checkpoint: {exc}") from exc
    fmt = str(data.get("format", ""))
    if fmt != FORMAT:
        raise ValueError(f"policy file {str(path)!r}: format {fmt or 'missing'!r}, expected {FORMAT!r}")
    L = sum(1 for k in data if k.startswith("W") and k[1:].isdigit())
    try:
        return PolicyController(
            [data[f"W{i}"] for i in range(L)], [data[f"b{i}"] for i in range(L)],
            activation=str(data["activation"]), squash=str(data["squash"]), obs_scale=data["obs_scale"],
            obs_mean=data["obs_mean"], obs_var=data["obs_var"], obs_clip=float(data["obs_clip"]),
            obs_eps=float(data["obs_eps"]), force_limit=data["force_limit"],
            channels=[str(c) for c in data["channels"]],
            spec=json.loads(str(data["spec"])), training=json.loads(str(data["training"])),
            name=name or f"policy:{path.name}",
        )  # fmt: skip
    except KeyError as exc:
        raise ValueError(f"policy file {str(path)!r} lacks the array {exc.args[0]!r}") from None


def shipped_policy_path(name: str) -> Path:
    """Path of a policy shipped with the package (``dobc_mj/control/policies/NAME.npz``)."""
    return Path(__file__).parent / "policies" / f"{name}.npz"


def shipped_policies() -> tuple[str, ...]:
    """Names of the policies shipped with the package (registered as controllers of those names)."""
    return tuple(sorted(p.stem for p in (Path(__file__).parent / "policies").glob("*.npz")))
