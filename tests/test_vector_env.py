"""The natively batched vector env equals N single envs, env by env, with Gymnasium 1.x NEXT_STEP autoreset."""

import gymnasium
import numpy as np
import pytest

import dobc_mj.envs  # noqa: F401  (registers the env and its vector entry point)
from dobc_mj.envs.shear_frame_v0 import ShearFrameEnv
from dobc_mj.envs.shear_frame_vector import ShearFrameVectorEnv

ENV_ID = "dobc_mj/ShearFrame-v0"
KW = dict(duration=0.25, observation="normalised", reward_preset="drift", obs_ground_acc=True,
          distribution={"synthetic": 5, "scale": (0.5, 1.5), "perturbation": (-0.3, 0.5), "which": ("MCK", "KC", "M"),
                        "disturbance": 0.5})  # fmt: skip


def test_make_vec_builds_the_batched_env():
    venv = gymnasium.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", duration=0.5)
    assert isinstance(venv.unwrapped, ShearFrameVectorEnv)
    assert venv.action_space.shape == (3, 4) and venv.action_space.dtype == np.float32
    assert venv.observation_space.shape == (3, 8) and np.all(np.isfinite(venv.observation_space.high))
    obs, _ = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)


def test_equals_single_envs_step_by_step_through_autoresets():
    N = 3
    venv = ShearFrameVectorEnv(N, **KW)
    singles = [ShearFrameEnv(**KW) for _ in range(N)]
    obs, _ = venv.reset(seed=7)
    np.testing.assert_array_equal(obs, [e.reset(seed=7 + i)[0] for i, e in enumerate(singles)])
    rng = np.random.default_rng(0)
    ended = [False] * N
    resets = 0
    for _ in range(130):  # 50 steps per episode: every sub-env goes through two autoresets
        a = rng.uniform(-1.2, 1.2, (N, 4)).astype(np.float32)
        o, r, term, trunc, info = venv.step(a)
        for i, e in enumerate(singles):
            if ended[i]:  # NEXT_STEP: this step resets sub-env i; reward 0, flags False
                oi, ri, ti, tri = *e.reset()[:1], 0.0, False, False
                resets += 1
            else:
                oi, ri, ti, tri, inf = e.step(a[i])
                np.testing.assert_array_equal(info["U"][i], inf["U"])
                np.testing.assert_array_equal(info["acc_abs"][i], inf["acc_abs"])
            # the ground channel: the exact record sample here, the drive's integrated activation there (round-off)
            np.testing.assert_allclose(o[i], oi, rtol=1e-12, atol=1e-10)
            assert r[i] == pytest.approx(ri, rel=1e-12, abs=1e-15) and term[i] == ti and trunc[i] == tri
            ended[i] = ti or tri
    assert resets >= 2 * N
    assert {s.record for s in venv._specs} <= {f"kanai-tajimi:{k}" for k in range(5)}


def test_divergence_terminates_only_that_sub_env():
    venv = ShearFrameVectorEnv(2, scale=0.0, duration=2.0, divergence_limit=0.05)
    venv.reset(seed=0, options={"spec": venv.template.base_spec().replace(scale=3.0)})
    for _ in range(400):
        obs, r, term, trunc, info = venv.step(np.stack([np.ones(4), -np.ones(4)]))
        if term.any():
            break
    assert term.any() and np.all(info["divergence"] == term)


def test_unsupported_arguments_raise():
    with pytest.raises(ValueError, match="obs_delay"):
        ShearFrameVectorEnv(2, obs_delay=1)
    with pytest.raises(ValueError, match="num_envs"):
        ShearFrameVectorEnv(0)
