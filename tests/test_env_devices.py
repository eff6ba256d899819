"""The env with device and sensor specs: checker, determinism per seed, the same episode as compare's."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dobc_mj.envs  # noqa: F401  (registers the id)
from dobc_mj.control.registry import make_controller
from dobc_mj.envs.shear_frame_v0 import ShearFrameEnv, run_episode
from dobc_mj.envs.shear_frame_vector import ShearFrameVectorEnv
from dobc_mj.model.devices import ActuatorSpec, SensorSpec
from dobc_mj.physics.simulation import ShearFrameSim

CAP = 3e6  # N per device
INTER = ActuatorSpec(capacity=CAP, placement="interstorey")
ACC = SensorSpec(noise_acc=0.05, delay=0.002)


def _env(**kw):
    return gymnasium.make("dobc_mj/ShearFrame-v0", duration=1.0, **kw)


def test_check_env_with_interstorey_devices_and_noisy_accelerometers():
    env = _env(devices=INTER, sensors=ACC, obs_acc_abs=True, obs_ground_acc=True)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space.shape == (4,) and env.observation_space.shape == (13,)


def _rollout(env, seed, steps=40):
    obs, _ = env.reset(seed=seed)
    rows, rewards = [obs], []
    for k in range(steps):
        obs, r, *_ = env.step(np.full(4, 0.5 * np.sin(0.3 * k), dtype=np.float32))
        rows.append(obs)
        rewards.append(r)
    return np.array(rows), np.array(rewards)


def test_sensor_noise_is_seeded_by_the_reset_seed():
    env = _env(devices=INTER, sensors=SensorSpec(noise_acc=0.05, noise_disp=1e-3), obs_acc_abs=True)
    a, ra = _rollout(env, 7)
    b, rb = _rollout(env, 7)
    c, _ = _rollout(env, 8)
    assert np.array_equal(a, b) and np.array_equal(ra, rb)
    assert not np.array_equal(a, c)
    # the noise has the stated statistics: observed minus true displacement (undelayed sensors)
    env.reset(seed=1)
    err = []
    for _ in range(200):
        obs, _, _, _, info = env.step(np.zeros(4, dtype=np.float32))
        err.append(obs[:4] - info["d"])
    err = np.array(err)
    assert abs(err.std() - 1e-3) < 0.1e-3 and abs(err.mean()) < 0.2e-3


def test_interstorey_actions_command_the_devices():
    env = ShearFrameEnv(devices=INTER, duration=1.0)
    env.reset(seed=0)
    a = np.array([1.0, -0.5, 0.25, 2.0])  # the last is clipped to 1
    _, _, _, _, info = env.step(a)
    f = np.clip(a, -1, 1) * CAP
    np.testing.assert_allclose(info["device_force"], f, rtol=1e-12)
    np.testing.assert_allclose(info["U"], INTER.force_map(4) @ f, rtol=1e-12)
    assert info["reward_ctrl"] == pytest.approx(-0.1 * np.mean((f / CAP) ** 2), rel=1e-12)


def test_run_episode_equals_the_simulation_on_the_same_devices(paper):
    """The env's run_episode and ShearFrameSim (what compare runs) give the same trajectory on the same devices
    and episode spec: a storey-force controller mapped to inter-storey devices, saturating at the capacity."""
    dev = ActuatorSpec(capacity=1.0e6, placement="interstorey", time_constant=0.01)
    env = ShearFrameEnv(devices=dev, duration=1.5)
    out = run_episode(env, "lqr", seed=0)
    spec = env.episode_spec
    assert spec.devices == dev
    sim = ShearFrameSim(paper, devices=spec.devices)
    res = sim.run_record(spec.motion(), controller=make_controller("lqr", paper), control_period=spec.control_period,
                         exosystem=spec.exosystem())  # fmt: skip
    N = out["d"].shape[0]
    assert N == res.t.size
    scale = np.max(np.abs(res.d))
    assert np.max(np.abs(out["d"] - res.d)) <= 1e-9 * scale
    np.testing.assert_allclose(out["U"], res.U[:-1], rtol=0, atol=1e-6 * np.max(np.abs(res.U)))
    assert np.max(np.abs(res.device_force)) == pytest.approx(1.0e6, rel=1e-9)  # it saturates: the test means something


def test_episode_spec_carries_devices_and_sensors():
    env = ShearFrameEnv(devices=INTER, sensors=ACC, duration=1.0)
    env.reset(seed=0)
    spec = env.episode_spec
    assert spec.devices == INTER and spec.sensors == ACC and spec.force_limit is None
    env.reset(seed=0, options={"spec": spec.replace(scale=0.5)})
    with pytest.raises(ValueError, match="devices"):
        env.reset(options={"spec": spec.replace(devices=ActuatorSpec(capacity=CAP))})
    via_spec = ShearFrameEnv(spec=spec)
    assert via_spec.devices == INTER and via_spec.sensors == ACC


def test_vector_env_with_devices_equals_the_single_env():
    venv = ShearFrameVectorEnv(2, devices=INTER, duration=0.5)
    single = ShearFrameEnv(devices=INTER, duration=0.5)
    venv.reset(seed=0)
    single.reset(seed=0)
    for k in range(30):
        a = np.array([[0.9, -0.3, 0.2, 1.0], [0.1, 0.2, 0.3, 0.4]])
        o, r, *_, info = venv.step(a)
        oi, ri, *_, inf = single.step(a[0])
        np.testing.assert_allclose(o[0], oi, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(info["U"][0], inf["U"], rtol=1e-12, atol=1e-6)
        assert r[0] == pytest.approx(ri, rel=1e-12)
    with pytest.raises(ValueError, match="sensors"):
        ShearFrameVectorEnv(2, sensors=ACC)


@pytest.mark.parametrize("kwargs, match", [
    ({"devices": "interstorey"}, "devices must be an ActuatorSpec"),
    ({"devices": ActuatorSpec(placement="interstorey")}, "capacity"),
    ({"devices": INTER, "force_limit": 1e6}, "force_limit or in devices"),
    ({"devices": ActuatorSpec(capacity=CAP, delay=0.0015)}, "ActuatorSpec.delay"),
    ({"sensors": {"noise_acc": 0.1}}, "sensors must be a SensorSpec"),
    ({"sensors": SensorSpec(interval=0.0025)}, "SensorSpec.interval"),
    ({"sensors": ACC, "obs_noise_std": 0.1}, "obs_noise_std"),
])  # fmt: skip
def test_bad_specs_are_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ShearFrameEnv(duration=1.0, **kwargs)


def test_amd_env_runs_lqr_amd_as_the_simulation_does(paper):
    dev = ActuatorSpec(placement="amd", capacity=2e6)
    env = ShearFrameEnv(devices=dev, duration=2.0)
    check_env(env, skip_render_check=True)
    assert env.action_space.shape == (1,) and env.channels["amd_vel"] == slice(9, 10)
    out = run_episode(env, make_controller("lqr-amd", paper, devices=dev), seed=0)
    spec = env.episode_spec
    res = ShearFrameSim(paper, devices=dev).run_record(
        spec.motion(), controller=make_controller("lqr-amd", paper, devices=dev), control_period=spec.control_period,
        exosystem=spec.exosystem())  # fmt: skip
    np.testing.assert_allclose(out["d"], res.d, rtol=0, atol=1e-12 * np.max(np.abs(res.d)))
    np.testing.assert_allclose(out["obs"][:, 8], res.device_stroke[:, 0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(out["U_requested"][:, 0], res.U_request[:-1, -1] * -1, rtol=1e-12)
    np.testing.assert_allclose(out["device_force"][:, 0], res.device_force[:-1, 0], rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="amd"):
        ShearFrameVectorEnv(2, devices=dev)
    with pytest.raises(ValueError, match="amd_disp"):  # its readings are not in this env's observation
        run_episode(ShearFrameEnv(devices=INTER, duration=1.0), make_controller("lqr-amd", paper))
