"""DOBC+TSMC in closed loop: MuJoCo against the exact linear reference, and the env against the direct run."""

import numpy as np
import pytest

from dobc_mj.control.registry import controller_names, make_controller
from dobc_mj.model.disturbance import paper_exosystem
from dobc_mj.physics.reference import simulate_reference
from dobc_mj.physics.simulation import ShearFrameSim
from dobc_mj.physics.validate import relative_rms_error


def test_dobc_tsmc_mujoco_equals_exact_reference(paper, elcentro):
    """Same controller, same ZOH, same ω0 and record: MuJoCo (RK4) vs the matrix-exponential ODE solution."""
    exo = paper_exosystem()
    sim = ShearFrameSim(paper)
    t, a = sim.ground_on_grid(elcentro)
    res = sim.run(a, controller=make_controller("dobc-tsmc", paper), exosystem=exo)
    ref = simulate_reference(paper, -a, sim.h, controller=make_controller("dobc-tsmc", paper), exosystem=exo)
    assert not res.diverged
    # Measured: 1.2e-6 (storey 1) … 2e-7 relative RMS on d, 8.8e-6 of the peak on U — the O(h²) error of
    # sampling ω0 mid-step; the bounds leave a 4× regression margin.
    err = relative_rms_error(res.d, ref.d)
    assert np.all(err <= 5e-6), err
    assert np.max(np.abs(res.U - ref.U)) <= 4e-5 * np.max(np.abs(ref.U))
    # The controller does what the paper says on the nominal plant: storey 4 is strongly attenuated.
    unc = sim.run(a, exosystem=exo)
    assert np.max(np.abs(res.d[:, 3])) < 0.2 * np.max(np.abs(unc.d[:, 3]))


@pytest.mark.parametrize("name", controller_names())
def test_every_controller_is_stable_on_the_nominal_plant(paper, elcentro, name):
    from dobc_mj.model.devices import ActuatorSpec

    sim = ShearFrameSim(paper, devices=ActuatorSpec(placement="amd") if name == "lqr-amd" else None)
    motion = elcentro.truncated(6.0)
    unc = sim.run_record(motion, exosystem=paper_exosystem())
    res = sim.run_record(motion, controller=make_controller(name, paper), exosystem=paper_exosystem())
    assert not res.diverged
    ratio = np.max(np.abs(res.d[:, 3])) / np.max(np.abs(unc.d[:, 3]))
    if name == "uncontrolled":
        assert ratio == pytest.approx(1.0, abs=1e-12)
    elif name == "lqr-amd":  # one roof device of 1 % of the building's mass: 0.67 measured
        assert ratio < 0.8, ratio
    else:
        assert ratio < 0.6, ratio


def test_unknown_controller_is_a_clear_error(paper):
    with pytest.raises(ValueError, match="unknown controller 'pid'; choose one of uncontrolled, lqr"):
        make_controller("pid", paper)
    with pytest.raises(ValueError, match="unknown observer"):
        make_controller("dobc-tsmc", paper, observer="kalman")


def test_lmi_observer_variant_runs(paper, elcentro):
    sim = ShearFrameSim(paper)
    res = sim.run_record(elcentro.truncated(3.0), controller=make_controller("dobc-tsmc", paper, observer="lmi"),
                         exosystem=paper_exosystem())
    e = res.omega0 - res.diagnostics["omega0_hat"]
    assert np.max(np.abs(e[res.t >= 1.0])) < 0.05 * np.max(np.abs(res.omega0))


def test_dobc_tsmc_through_the_env_reproduces_the_paper_job(paper, elcentro):
    """The env, driven by the same controller, gives the numbers `dobc-mj paper` reports for the same case."""
    import gymnasium

    import dobc_mj.envs  # noqa: F401  (registers the env ids)
    from dobc_mj.envs.shear_frame_v0 import run_episode
    from dobc_mj.jobs.paper import PaperCase, metrics_row

    motion = elcentro.truncated(4.0)
    for factor, which in ((0.0, "MCK"), (0.5, "KC")):
        plant = paper if factor == 0 else paper.perturbed(factor, which)
        sim = ShearFrameSim(plant)
        direct = sim.run_record(motion, controller=make_controller("dobc-tsmc", paper), exosystem=paper_exosystem())
        unc = sim.run_record(motion, exosystem=paper_exosystem())
        row = metrics_row(PaperCase("x", "x", factor, which, plant, unc, direct))
        # A force limit far above what the controller asks (22 MN): the env must not saturate it.
        env = gymnasium.make("dobc_mj/ShearFrame-v0", record="elcentro", duration=4.0, control_period=1e-3,
                             disturbance=True, force_limit=1e9, perturbation=factor, perturbation_which=which)
        ep = run_episode(env, make_controller("dobc-tsmc", paper), seed=0)
        env.close()
        assert ep["d"].shape == direct.d.shape
        np.testing.assert_allclose(ep["d"], direct.d, rtol=0, atol=1e-9)
        np.testing.assert_allclose(np.max(np.abs(ep["d"]), axis=0), row["controlled"]["peak_d"], rtol=1e-6)
        np.testing.assert_allclose(np.max(np.abs(ep["U"]), axis=0), row["controlled"]["peak_U"], rtol=1e-6)
