"""A user's controller registered by name runs everywhere a built-in does: the simulation, the env, the
comparison suite (in spawned worker processes) and the replay command."""

import gymnasium
import numpy as np
import pytest

import dobc_mj.envs  # noqa: F401  (registers the env ids)
from dobc_mj.cli import main
from dobc_mj.control import Controller, controller_names, make_controller, register_controller, unregister_controller
from dobc_mj.envs.shear_frame_v0 import run_episode
from dobc_mj.evaluation.compare import run_suite
from dobc_mj.physics.simulation import ShearFrameSim


class SkyhookDamper(Controller):
    """U = −c ḋ with c per storey: a user's law, unknown to the package."""

    name = "skyhook"

    def __init__(self, structure, c=2e7):
        self.n = structure.n
        self.c = float(c)

    def __call__(self, t, d, d_dot):
        return -self.c * np.asarray(d_dot)

    def diagnostics(self):
        return {"c": np.array([self.c])}


def skyhook_factory(structure, **options):  # module level: spawned workers import it by name
    return SkyhookDamper(structure)


@pytest.fixture
def skyhook():
    register_controller("skyhook", skyhook_factory)
    yield "skyhook"
    unregister_controller("skyhook")


def test_registration_rules(skyhook, paper):
    assert "skyhook" in controller_names() and controller_names()[0] == "uncontrolled"
    assert isinstance(make_controller("SKYHOOK", paper), SkyhookDamper)
    with pytest.raises(ValueError, match="already registered"):
        register_controller("skyhook", lambda s, **o: SkyhookDamper(s))
    with pytest.raises(ValueError, match="built in"):
        register_controller("lqr", skyhook_factory)
    with pytest.raises(TypeError, match="callable"):
        register_controller("x", 3)
    register_controller("broken", lambda s, **o: object())
    try:
        with pytest.raises(TypeError, match="not a Controller"):
            make_controller("broken", paper)
    finally:
        unregister_controller("broken")


def test_a_registered_controller_runs_in_the_simulation_and_the_env(skyhook, paper, elcentro):
    motion = elcentro.truncated(1.0)
    sim = ShearFrameSim(paper)
    direct = sim.run_record(motion, controller=make_controller("skyhook", paper), control_period=5e-3)
    unc = sim.run_record(motion)
    assert not direct.diverged and direct.diagnostics["c"][0, 0] == 2e7
    assert np.max(np.abs(direct.d[:, 3])) < np.max(np.abs(unc.d[:, 3]))
    env = gymnasium.make("dobc_mj/ShearFrame-v0", duration=1.0, control_period=5e-3, force_limit=1e12,
                         disturbance=False)
    ep = run_episode(env, "skyhook", seed=0)
    np.testing.assert_allclose(ep["d"], direct.d, rtol=0, atol=1e-12)


def test_a_registered_controller_runs_in_compare_workers_and_replay(skyhook, tmp_path):
    rows = run_suite(["lqr", "skyhook"], ["elcentro"], perturbations=["nominal"], duration=1.0, workers=2,
                     progress=False)  # fmt: skip
    by = {r["controller"]: r for r in rows}
    assert by["skyhook"]["status"] == "ok" and 0 < by["skyhook"]["J1"] < 1
    single = run_suite(["skyhook"], ["elcentro"], perturbations=["nominal"], duration=1.0, workers=1,
                       progress=False)  # fmt: skip
    assert single[0]["J1"] == by["skyhook"]["J1"]  # workers or not: the same episode
    out = tmp_path / "skyhook.rrd"
    assert main(["replay", "--controller", "skyhook", "--duration", "0.5", "--series-rate", "50", "-o", str(out)]) == 0
    assert out.stat().st_size > 0
