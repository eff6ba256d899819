"""One episode spec for the env and compare: equal defaults, seeded distributions, synthetic motions."""

import numpy as np
import pytest

from dobc_mj.envs.shear_frame_v0 import ShearFrameEnv
from dobc_mj.evaluation.compare import EpisodeTask, parse_perturbation
from dobc_mj.evaluation.episode import DEFAULT_SPEC, EpisodeDistribution, EpisodeSpec, load_motion
from dobc_mj.model.structure import paper_building
from dobc_mj.model.units import G


def test_env_and_compare_share_the_defaults():
    env = ShearFrameEnv()
    env.reset(seed=0)
    task = EpisodeTask("lqr", "elcentro", 1.0, parse_perturbation("nominal"))
    s_env, s_cmp = env.episode_spec, task.spec
    nominal = paper_building()
    for field in ("record", "scale", "perturbation", "which", "disturbance", "xi0", "control_period", "timestep",
                  "duration", "tail"):  # fmt: skip
        assert getattr(s_env, field) == getattr(s_cmp, field) == getattr(DEFAULT_SPEC, field), field
    np.testing.assert_allclose(s_env.force_limits(nominal), s_cmp.force_limits(nominal), rtol=1e-15)
    np.testing.assert_allclose(env.force_limit, 0.5 * np.diag(nominal.M) * G, rtol=1e-15)
    assert DEFAULT_SPEC.disturbance and DEFAULT_SPEC.control_period == 0.005


def test_distribution_draws_are_seeded_and_in_range():
    dist = EpisodeDistribution(records=("elcentro",), synthetic=3, scale=(0.5, 1.5), perturbation=(-0.3, 0.5),
                               which=("MCK", "M"), disturbance=0.5)  # fmt: skip
    a = [dist.draw(np.random.default_rng(4)) for _ in range(3)]
    b = [dist.draw(np.random.default_rng(4)) for _ in range(3)]
    assert a == b
    draws = [dist.draw(np.random.default_rng(k)) for k in range(40)]
    assert {d.record for d in draws} == {"elcentro", "kanai-tajimi:0", "kanai-tajimi:1", "kanai-tajimi:2"}
    assert all(0.5 <= d.scale <= 1.5 and -0.3 <= d.perturbation <= 0.5 and d.which in ("MCK", "M") for d in draws)
    assert 5 < sum(d.disturbance for d in draws) < 35
    env = ShearFrameEnv(duration=0.5, distribution={"synthetic": 3, "scale": (0.5, 1.5)})
    env.reset(seed=1)
    first = env.episode_spec
    env.reset(seed=1)
    assert env.episode_spec == first and first.record.startswith("kanai-tajimi:")


def test_synthetic_motion_is_deterministic_with_its_pga():
    m1, m2, m3 = load_motion("kanai-tajimi:5"), load_motion("kanai-tajimi:5"), load_motion("kanai-tajimi:6")
    np.testing.assert_array_equal(m1.acceleration, m2.acceleration)
    assert np.max(np.abs(m1.acceleration)) == pytest.approx(0.3 * G, rel=1e-12)
    assert not np.allclose(m1.acceleration, m3.acceleration)
    assert m1.duration == pytest.approx(30.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"control_period": 0.0025}, "whole multiple"), ({"perturbation": -1.0}, "perturbation"),
     ({"which": "Q"}, "which"), ({"force_limit": -1.0}, "force_limit"), ({"record": ""}, "record")],
)  # fmt: skip
def test_bad_specs_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        EpisodeSpec(**kwargs)


def test_bad_distributions_raise():
    with pytest.raises(ValueError, match="no record"):
        EpisodeDistribution()
    with pytest.raises(ValueError, match="unknown distribution key"):
        ShearFrameEnv(distribution={"synthetic": 2, "seed": 3})
    with pytest.raises(ValueError, match="synthetic record"):
        load_motion("kanai-tajimi:x")
