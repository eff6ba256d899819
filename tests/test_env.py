"""The Gymnasium env dobc_mj/ShearFrame-v0: API, determinism, episode bookkeeping, and physics equal to the
simulation layer it is built on."""

import os

import gymnasium
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dobc_mj.envs  # noqa: F401  (registers the env ids)
from dobc_mj.control.baselines import LQRController
from dobc_mj.control.base import Uncontrolled
from dobc_mj.model.disturbance import paper_exosystem
from dobc_mj.model.ground_motion import G, load_record
from dobc_mj.physics.simulation import ShearFrameSim
from dobc_mj.envs.shear_frame_v0 import DEFAULT_FORCE_RATIO, ShearFrameEnv, run_episode

ENV_ID = "dobc_mj/ShearFrame-v0"
pytestmark = pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum) value")


def rollout(env, actions=None, seed=None, options=None, policy=None):
    """Observations (N+1, obs_dim), rewards (N,), infos (N), flags of one episode."""
    obs, info0 = env.reset(seed=seed, options=options)
    obs_list, rewards, infos = [obs], [], []
    k = 0
    while True:
        if policy is not None:
            a = policy(obs)
        elif actions is not None:
            a = actions[k]
        else:
            a = np.zeros(env.action_space.shape)
        obs, r, term, trunc, info = env.step(a)
        obs_list.append(obs)
        rewards.append(r)
        infos.append(info)
        k += 1
        if term or trunc:
            return np.array(obs_list), np.array(rewards), infos, info0, term, trunc


# ---------------------------------------------------------------------------------------------- API
def test_check_env_passes():
    check_env(ShearFrameEnv(duration=0.5), skip_render_check=True)
    env = gymnasium.make(ENV_ID, duration=0.5, obs_ground_acc=True, obs_acc_abs=True, obs_noise_std=1e-3,
                         obs_delay=1, disturbance=True, perturbation=-0.25)  # fmt: skip
    check_env(env.unwrapped, skip_render_check=True)


def test_make_after_import():
    env = gymnasium.make(ENV_ID, duration=1.0)
    assert isinstance(env.unwrapped, ShearFrameEnv)
    assert env.spec.id == ENV_ID
    assert env.action_space.shape == (4,) and env.observation_space.shape == (8,)
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    m = np.diag(env.unwrapped.structure.M)
    np.testing.assert_allclose(env.unwrapped.force_limit, DEFAULT_FORCE_RATIO * m * G)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (8,) and obs.dtype == np.float64
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    venv = gymnasium.make_vec(ENV_ID, num_envs=2, vectorization_mode=mode, duration=0.2, obs_noise_std=1e-3)
    try:
        obs, info = venv.reset(seed=[3, 4])
        assert obs.shape == (2, 8)
        assert not np.allclose(obs[0], obs[1])  # different seeds, different noise
        single = ShearFrameEnv(duration=0.2, obs_noise_std=1e-3)
        ref_obs = rollout(single, seed=3)[0]
        steps = 0
        while True:
            obs, rew, term, trunc, info = venv.step(np.zeros((2, 4)))
            steps += 1
            np.testing.assert_array_equal(obs[0], ref_obs[steps])
            if trunc.any():
                break
        assert steps == 40 and trunc.all() and not term.any()
        np.testing.assert_array_equal(info["d"][0], info["d"][1])  # noise does not touch the physics
    finally:
        venv.close()


def test_same_seed_same_trajectory_with_noise():
    kw = dict(duration=1.0, obs_noise_std=[1e-3] * 4 + [1e-2] * 4, disturbance=True)
    actions = np.random.default_rng(0).uniform(-1, 1, (200, 4))
    o1, r1, *_ = rollout(ShearFrameEnv(**kw), actions, seed=7)
    o2, r2, *_ = rollout(ShearFrameEnv(**kw), actions, seed=7)
    o3, r3, *_ = rollout(ShearFrameEnv(**kw), actions, seed=8)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    assert not np.allclose(o1, o3)
    np.testing.assert_array_equal(r1, r3)  # the reward uses the true state, not the noisy one


# ---------------------------------------------------------------------------------------------- episodes
@pytest.mark.parametrize(("duration", "tail", "period"), [(2.0, 0.0, 0.005), (2.0, 0.5, 0.005), (1.5, 0.0, 0.01)])
def test_episode_length_is_record_length_over_control_period(duration, tail, period):
    motion = load_record("elcentro").truncated(duration).with_tail(tail)
    expected = round(motion.duration / period)
    obs, rew, infos, info0, term, trunc = rollout(ShearFrameEnv(duration=duration, tail=tail, control_period=period))
    assert len(rew) == expected == info0["n_steps"]
    assert trunc and not term
    assert infos[-1]["t"] == pytest.approx(motion.duration, abs=1e-12)


def test_reset_options_apply_to_one_episode_and_sims_are_cached():
    env = ShearFrameEnv(duration=1.0)
    _, info = env.reset(options={"duration": 0.5, "perturbation": 0.5, "perturbation_which": "KC"})
    assert info["n_steps"] == 100
    sim_kc = env.sim
    np.testing.assert_allclose(sim_kc.structure.K, 1.5 * env.structure.K)
    np.testing.assert_allclose(sim_kc.structure.M, env.structure.M)
    _, info = env.reset()
    assert info["n_steps"] == 200 and env.sim is not sim_kc
    np.testing.assert_allclose(env.sim.structure.K, env.structure.K)
    env.reset(options={"perturbation": 0.5, "perturbation_which": "KC"})
    assert env.sim is sim_kc  # cached: no recompilation
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"scal": 2.0})


def test_reward_is_the_sum_of_its_terms_and_matches_the_physics():
    env = ShearFrameEnv(duration=1.0, disturbance=True)
    actions = np.random.default_rng(1).uniform(-1.2, 1.2, (200, 4))
    _, rew, infos, *_ = rollout(env, actions)
    h = env.structure.heights
    for k, (r, info) in enumerate(zip(rew, infos)):
        assert r == pytest.approx(info["reward_drift"] + info["reward_acc"] + info["reward_ctrl"], rel=1e-12)
        drift = np.diff(info["d"], prepend=0.0)
        np.testing.assert_allclose(info["drift"], drift, rtol=0, atol=0)
        assert info["reward_drift"] == pytest.approx(-np.mean((drift / (0.005 * h)) ** 2), rel=1e-12)
        assert info["reward_acc"] == pytest.approx(-np.mean(info["acc_abs"] ** 2), rel=1e-12)
        U = np.clip(actions[k], -1, 1) * env.force_limit
        np.testing.assert_allclose(info["U"], U, rtol=1e-12)  # clipped to the force limit
        assert info["reward_ctrl"] == pytest.approx(-0.1 * np.mean(np.clip(actions[k], -1, 1) ** 2), rel=1e-12)
    assert all(info["reward_drift"] < 0 for info in infos[10:])


def test_huge_earthquake_terminates_with_where_and_which_storey():
    env = ShearFrameEnv(scale=300.0, duration=5.0)
    obs, rew, infos, info0, term, trunc = rollout(env)
    assert term and not trunc
    info = infos[-1]
    assert len(rew) < info0["n_steps"]
    assert info["divergence_time"] == pytest.approx(info["t"])
    assert abs(info["divergence_value"]) > float(np.sum(env.structure.heights))
    assert info["divergence_storey"] == 1 + int(np.argmax(np.abs(info["d"])))
    assert "divergence" in info and "divergence" not in infos[-2]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4))


def test_positive_feedback_diverges_where_zero_action_does_not():
    env = ShearFrameEnv(scale=0.0, duration=5.0, divergence_limit=0.05)
    opts = {"d0": [0.01] * 4}
    *_, term, trunc = rollout(env, options=opts)
    assert trunc and not term  # free vibration stays below 0.05 m
    _, rew, infos, _, term, trunc = rollout(env, options=opts, policy=lambda obs: np.sign(obs[:4]))
    assert term and not trunc and len(rew) < 1000
    assert abs(infos[-1]["divergence_value"]) > 0.05


def test_obs_delay_shifts_observations_by_one_step():
    actions = np.random.default_rng(2).uniform(-1, 1, (100, 4))
    o0, r0, i0, *_ = rollout(ShearFrameEnv(duration=0.5), actions)
    o1, r1, i1, *_ = rollout(ShearFrameEnv(duration=0.5, obs_delay=1), actions)
    np.testing.assert_array_equal(o1[0], o0[0])
    np.testing.assert_array_equal(o1[1:], o0[:-1])
    np.testing.assert_array_equal(r1, r0)
    assert np.abs(o0[1:] - o0[:-1]).max() > 1e-3  # the shift is visible


def test_noise_statistics():
    std = np.array([1e-3, 2e-3, 3e-3, 4e-3, 1e-2, 2e-2, 3e-2, 4e-2])
    env = ShearFrameEnv(duration=2.0, control_period=1e-3, obs_noise_std=std)
    obs, _, infos, info0, *_ = rollout(env, seed=11)
    truth = np.array([np.concatenate([i["d"], i["d_dot"]]) for i in [info0, *infos]])
    e = obs - truth
    N = len(e)
    assert N == 2001
    np.testing.assert_allclose(e.std(axis=0), std, rtol=0.1)  # std error of a std: 1/sqrt(2N) = 1.6 %
    assert np.all(np.abs(e.mean(axis=0)) < 4 * std / np.sqrt(N))
    corr = np.corrcoef(e.T)
    assert np.max(np.abs(corr - np.eye(8))) < 0.1  # independent channels


def test_acceleration_channels():
    env = ShearFrameEnv(duration=0.5, obs_ground_acc=True, obs_acc_abs=True, disturbance=False)  # ω0 changes per step
    motion = load_record("elcentro").truncated(0.5)
    action = np.full(4, 0.3)  # constant: the force held before t_k equals the one applied at t_k
    obs, _, infos, *_ = rollout(env, np.tile(action, (100, 1)))
    assert obs.shape == (101, 13)
    for k in range(1, 100):
        np.testing.assert_allclose(obs[k, 8], infos[k]["ground_acc"], atol=1e-9)
        np.testing.assert_allclose(obs[k, 8], motion.at(k * 0.005), atol=1e-9)
        np.testing.assert_allclose(obs[k, 9:], infos[k]["acc_abs"], atol=1e-9)
    np.testing.assert_array_equal(obs[1:, :8], [np.concatenate([i["d"], i["d_dot"]]) for i in infos])


# ---------------------------------------------------------------------------------------------- physics
def test_uncontrolled_env_equals_run_record(paper):
    motion = load_record("elcentro").truncated(3.0)
    res = ShearFrameSim(paper).run_record(motion)  # stepped in C by mujoco.rollout
    out = run_episode(gymnasium.make(ENV_ID, duration=3.0, control_period=1e-3, disturbance=False), Uncontrolled(4))
    assert out["truncated"] and len(out["t"]) == len(res.t) == 3001
    assert np.max(np.abs(out["d"] - res.d)) < 1e-9
    assert np.max(np.abs(out["d_dot"] - res.d_dot)) < 1e-8
    np.testing.assert_allclose(out["acc_abs"], res.acc_abs[:-1], atol=1e-8)
    np.testing.assert_allclose(out["ground_acc"], res.ground_acc[:-1], atol=1e-9)
    assert np.max(np.abs(res.d)) > 0.05  # a real response was compared


def test_perturbed_disturbed_env_equals_direct_simulation(paper):
    motion = load_record("elcentro").truncated(2.0)
    exo = paper_exosystem([1.0, -0.5, 2.0, 0.0])
    sim = ShearFrameSim(paper.perturbed(-0.25, "M"), force_limit=DEFAULT_FORCE_RATIO * np.diag(paper.M) * G)
    res = sim.run_record(motion, control_period=0.005, exosystem=exo)
    env = ShearFrameEnv(duration=2.0, perturbation=-0.25, perturbation_which="M", disturbance=True,
                        xi0=[1.0, -0.5, 2.0, 0.0])  # fmt: skip
    out = run_episode(env, Uncontrolled(4))
    assert np.max(np.abs(out["d"] - res.d)) < 1e-9
    np.testing.assert_allclose(out["omega0"], res.omega0[:-1], atol=1e-6)
    assert np.max(np.abs(out["omega0"])) > 1e4


def test_lqr_through_the_env_reproduces_the_direct_simulation(paper):
    motion = load_record("elcentro").truncated(3.0)
    limit = DEFAULT_FORCE_RATIO * np.diag(paper.M) * G
    sim = ShearFrameSim(paper, force_limit=limit)
    res = sim.run_record(motion, controller=LQRController(paper), control_period=0.005)
    out = run_episode(gymnasium.make(ENV_ID, duration=3.0, disturbance=False), LQRController(paper), seed=0)
    assert out["truncated"] and out["divergence"] is None
    assert np.max(np.abs(out["d"] - res.d)) < 1e-9
    np.testing.assert_allclose(out["U"], res.U[:-1], rtol=1e-9, atol=1e-3)  # N, forces of ~1e6 N
    np.testing.assert_allclose(out["diagnostics"]["U"], res.diagnostics["U"][:-1], rtol=1e-9, atol=1e-3)
    unc = run_episode(gymnasium.make(ENV_ID, duration=3.0, disturbance=False), Uncontrolled(4))
    assert np.sum(out["reward"]) > np.sum(unc["reward"])  # the controller earns a better return
    assert np.abs(out["d"][:, 3]).max() < 0.6 * np.abs(unc["d"][:, 3]).max()


# ---------------------------------------------------------------------------------------------- input checks
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"control_period": 0.0025}, "whole multiple"),
        ({"force_limit": -1.0}, "force_limit"),
        ({"obs_noise_std": [0.1, 0.2]}, "obs_noise_std"),
        ({"obs_delay": -1}, "obs_delay"),
        ({"perturbation_which": "Q"}, "perturbation_which"),
        ({"render_mode": "human"}, "render_mode"),
        ({"record": "no-such-record"}, "unknown record"),
    ],
)
def test_bad_arguments_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ShearFrameEnv(**kwargs)


def test_bad_actions_raise():
    env = ShearFrameEnv(duration=0.5)
    env.reset()
    with pytest.raises(ValueError, match="non-finite"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="4 entries"):
        env.step(np.zeros(3))


# ---------------------------------------------------------------------------------------------- rendering
def _gl_available() -> bool:
    try:
        r = mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>"), 16, 16)
        r.close()
        return True
    except Exception:  # no EGL / OSMesa context in this process
        return False


@pytest.mark.skipif(not _gl_available(), reason=f"no OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL')})")
def test_rgb_array_render():
    env = gymnasium.make(ENV_ID, duration=1.0, render_mode="rgb_array", width=160, height=120,
                         camera="front", render_magnification=10.0)  # fmt: skip
    env.reset(seed=0)
    rest = env.render()
    assert rest.shape == (120, 160, 3) and rest.dtype == np.uint8
    assert rest.std() > 10  # a scene, not a blank buffer
    env.reset(options={"d0": [0.05, 0.1, 0.15, 0.2]})  # drawn 0.5 … 2 m off the ground's axis
    moved = env.render()
    assert np.mean(np.any(moved != rest, axis=-1)) > 0.01  # the storeys moved in the picture
    env.step(np.zeros(4))
    assert env.render().shape == (120, 160, 3)
    env.close()
    env.close()
