"""Trained policies as controllers: the numpy checkpoint, the policy:PATH family, and (rl extra) the exporter."""

import importlib.util

import numpy as np
import pytest

from dobc_mj.control.policy import FORMAT, PolicyController, load_policy, save_policy
from dobc_mj.control.registry import is_controller_name, make_controller, register_controller_family
from dobc_mj.evaluation.compare import run_suite
from dobc_mj.model.ground_motion import load_record
from dobc_mj.model.structure import paper_building
from dobc_mj.physics.simulation import ShearFrameSim

HAS_RL = importlib.util.find_spec("stable_baselines3") is not None
needs_rl = pytest.mark.skipif(not HAS_RL, reason="the optional 'rl' extra (stable-baselines3) is not installed: "
                              "pip install '.[rl]'")  # fmt: skip


def _random_policy(rng, n=4, hidden=(16, 8), activation="relu", squash="tanh", **kw):
    sizes = [2 * n, *hidden, n]
    W = [rng.normal(0, 0.5, (a, b)) for a, b in zip(sizes[:-1], sizes[1:])]
    b = [rng.normal(0, 0.1, s) for s in sizes[1:]]
    F = 0.5 * np.diag(paper_building().M) * 9.80665
    scale = np.r_[0.015, 0.03, 0.045, 0.06, 0.11, 0.22, 0.33, 0.45]
    return PolicyController(W, b, activation=activation, squash=squash, obs_scale=scale, force_limit=F, **kw)


def test_checkpoint_round_trip_and_numpy_forward(tmp_path):
    rng = np.random.default_rng(0)
    pol = _random_policy(rng, obs_mean=rng.normal(0, 0.1, 8), obs_var=rng.uniform(0.5, 2, 8), obs_clip=5.0,
                         spec={"control_period": 0.005}, training={"seed": 3})  # fmt: skip
    path = save_policy(pol, tmp_path / "p.npz")
    back = load_policy(path)
    obs = rng.normal(0, 0.05, (50, 8))
    np.testing.assert_array_equal(back.act(obs), pol.act(obs))
    assert back.training == {"seed": 3} and back.spec["control_period"] == 0.005
    # the forward pass written out by hand: scale, normalise, clip, two relu layers, tanh
    z = np.clip((obs - pol.obs_mean) / np.sqrt(pol.obs_var + 1e-8), -5, 5)
    h = np.maximum(z @ pol.W[0] + pol.b[0], 0)
    h = np.maximum(h @ pol.W[1] + pol.b[1], 0)
    np.testing.assert_allclose(back.act(obs), np.tanh(h @ pol.W[2] + pol.b[2]), rtol=1e-12)
    # as a controller: U = a · F from (d, ḋ)
    back.reset(0.005)
    U = back(0.0, obs[0, :4], obs[0, 4:])
    np.testing.assert_allclose(U, pol.act(obs[0] / pol.obs_scale) * pol.force_limit, rtol=1e-12)
    assert np.all(np.abs(U) <= pol.force_limit)


def test_bad_checkpoints_raise(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_policy(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(ValueError, match="not a readable"):
        load_policy(tmp_path / "junk.npz")
    arrays = _random_policy(np.random.default_rng(1)).arrays()
    np.savez(tmp_path / "old.npz", **(arrays | {"format": np.array("something/0")}))
    with pytest.raises(ValueError, match=FORMAT):
        load_policy(tmp_path / "old.npz")
    np.savez(tmp_path / "cut.npz", **{k: v for k, v in arrays.items() if k != "obs_scale"})
    with pytest.raises(ValueError, match="obs_scale"):
        load_policy(tmp_path / "cut.npz")
    acc = _random_policy(np.random.default_rng(1)).arrays()
    acc["W0"] = np.zeros((9, 16))
    acc["channels"] = np.array([*arrays["channels"], "ground_acc"])
    acc["obs_scale"] = acc["obs_mean"] = acc["obs_var"] = np.ones(9)
    np.savez(tmp_path / "acc.npz", **acc)
    pol = load_policy(tmp_path / "acc.npz")
    assert pol.act(np.zeros(9)).shape == (4,)  # usable on env observations...
    with pytest.raises(ValueError, match="receives only d and d_dot"):
        pol.reset(0.005)  # ...but not as a Controller


def test_policy_family_runs_in_the_simulation_and_in_compare(tmp_path):
    path = save_policy(_random_policy(np.random.default_rng(2), hidden=(8,)), tmp_path / "pol.npz")
    name = f"policy:{path}"
    assert is_controller_name(name) and is_controller_name("POLICY:" + str(path)) and not is_controller_name("nope")
    ctrl = make_controller(name)
    res = ShearFrameSim(paper_building()).run_record(load_record("elcentro").truncated(1.0), controller=ctrl,
                                                     control_period=0.005)  # fmt: skip
    assert not res.diverged and np.abs(res.U).max() > 0
    # compare: the name travels to a spawned worker, which loads the file itself
    rows = run_suite(["lqr", name], records=("elcentro",), perturbations=("nominal",), duration=1.0, workers=2,
                     progress=False, tail=0.0)  # fmt: skip  (a random policy keeps pushing: no settling test)
    assert [r["controller"] for r in rows] == ["lqr", name]
    assert all(r["status"] == "ok" and np.isfinite(r["J1"]) for r in rows)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        run_suite([f"policy:{tmp_path / 'missing.npz'}"], records=("elcentro",), perturbations=("nominal",),
                  duration=0.5, workers=1, progress=False)  # fmt: skip
    with pytest.raises(ValueError, match="needs an argument"):
        make_controller("policy:")


def test_user_family_registration():
    from dobc_mj.control.base import Uncontrolled

    from dobc_mj.control.registry import unregister_controller_family

    register_controller_family("zero-test", lambda arg, structure, **_: Uncontrolled(structure.n), replace=True)
    try:
        assert isinstance(make_controller("zero-test:anything"), Uncontrolled)
        with pytest.raises(ValueError, match="built in"):
            register_controller_family("policy", lambda *a, **k: None)
    finally:
        unregister_controller_family("zero-test")


@pytest.mark.rl
@needs_rl
@pytest.mark.parametrize("algorithm", ["sac", "ppo"])
def test_numpy_inference_equals_the_framework_prediction(algorithm):
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from dobc_mj.jobs.train import TrainConfig, export_policy, make_training_env

    config = TrainConfig(algorithm=algorithm, steps=200, synthetic=2, window=1.0)
    venv = DummyVecEnv([lambda: make_training_env(config)])
    norm = VecNormalize(venv, norm_obs=True, norm_reward=False) if algorithm == "ppo" else None
    Algo = {"sac": SAC, "ppo": PPO}[algorithm]
    kw = dict(learning_starts=50, batch_size=32) if algorithm == "sac" else dict(n_steps=64, batch_size=32)
    model = Algo("MlpPolicy", norm or venv, policy_kwargs={"net_arch": [32, 32]}, seed=0, device="cpu", **kw)
    model.learn(200)
    env = venv.envs[0]
    pol = export_policy(model, env, vecnormalize=norm)
    rng = np.random.default_rng(0)
    raw = rng.normal(0, 1, (64, 8)) * env.unwrapped.obs_scale * 2  # SI units, ~2 × the scales
    obs = raw / env.unwrapped.obs_scale  # what the env observes (normalised)
    fed = norm.normalize_obs(obs) if norm is not None else obs
    expected, _ = model.predict(fed, deterministic=True)
    np.testing.assert_allclose(pol.act(obs), expected, atol=1e-6)
    # as a controller from the physical (d, ḋ)
    pol.reset(0.005)
    np.testing.assert_allclose(pol(0.0, raw[0, :4], raw[0, 4:]), expected[0] * env.unwrapped.force_limit,
                               rtol=1e-5, atol=1e-6 * env.unwrapped.force_limit.max())  # fmt: skip
