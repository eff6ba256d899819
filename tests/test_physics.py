"""MuJoCo against the exact linear solution: the physics is validated, not assumed."""

import numpy as np
import pytest

from dobc_mj.control.base import Controller, Uncontrolled
from dobc_mj.model.disturbance import paper_exosystem
from dobc_mj.physics.reference import simulate_reference
from dobc_mj.physics.simulation import ShearFrameSim
from dobc_mj.physics.validate import relative_rms_error


@pytest.fixture(scope="module")
def default_run(paper, elcentro):
    sim = ShearFrameSim(paper)
    t, a = sim.ground_on_grid(elcentro)
    return sim, t, a, sim.run(a), simulate_reference(paper, -a, sim.h)


def test_el_centro_matches_exact_solution(default_run):
    sim, t, a, res, ref = default_run
    err = relative_rms_error(res.d, ref.d)
    assert np.all(err <= 1e-4), err
    # What the default actually reaches (RK4 at 1 ms): ~3e-9. Keep a margin but catch regressions.
    assert np.all(err <= 1e-7), err
    np.testing.assert_allclose(np.abs(ref.d).max(axis=0), [0.0404, 0.0744, 0.1205, 0.1455], atol=5e-4)
    assert res.t[-1] == pytest.approx(31.18)


def test_absolute_acceleration_and_drift_sensors(default_run):
    sim, t, a, res, ref = default_run
    acc_exact = ref.d_ddot + a[:, None]
    assert np.max(np.abs(res.acc_abs - acc_exact)) <= 1e-6 * np.max(np.abs(acc_exact))
    drift_exact = np.diff(np.hstack([np.zeros((len(t), 1)), ref.d]), axis=1)
    assert np.max(np.abs(res.drift - drift_exact)) <= 1e-7 * np.max(np.abs(drift_exact))


def test_the_ground_moves_with_the_record(default_run, elcentro):
    sim, t, a, res, ref = default_run
    np.testing.assert_allclose(res.ground_acc, a, atol=1e-9)
    kin = elcentro.integrate(baseline=None)
    every = round(elcentro.dt / sim.h)
    np.testing.assert_allclose(res.ground_vel[::every], kin.velocity, atol=1e-9)
    np.testing.assert_allclose(res.ground_disp[::every], kin.displacement, atol=1e-8)
    assert np.max(np.abs(res.ground_disp)) > 0.1  # it really moves (El Centro: ~0.2 m)
    np.testing.assert_allclose(res.d_abs, res.d + res.ground_disp[:, None])


def test_rk4_converges_at_fourth_order(paper, elcentro):
    motion = elcentro.truncated(8.0)
    errors = []
    for h in (4e-3, 2e-3):
        sim = ShearFrameSim(paper, timestep=h)
        t, a = sim.ground_on_grid(motion)
        errors.append(relative_rms_error(sim.run(a).d, simulate_reference(paper, -a, h).d).max())
    order = np.log2(errors[0] / errors[1])
    assert 3.6 <= order <= 4.4, (errors, order)


def test_python_loop_equals_rollout(paper, elcentro):
    """The closed-loop path with U = 0 and the C rollout are the same simulation."""
    motion = elcentro.truncated(3.0)
    exo = paper_exosystem()
    sim = ShearFrameSim(paper)
    r1 = sim.run_record(motion, exosystem=exo)
    r2 = sim.run_record(motion, exosystem=exo, controller=Uncontrolled(4))
    for k in ("d", "d_dot", "acc_abs", "drift", "omega0", "ground_disp", "ground_acc"):
        np.testing.assert_allclose(getattr(r2, k), getattr(r1, k), rtol=1e-9, atol=1e-12, err_msg=k)


def test_exogenous_disturbance_matches_exact(paper, elcentro):
    motion = elcentro.truncated(5.0)
    exo = paper_exosystem()
    sim = ShearFrameSim(paper)
    t, a = sim.ground_on_grid(motion)
    res = sim.run(a, exosystem=exo)
    ref = simulate_reference(paper, -a, sim.h, exosystem=exo)
    np.testing.assert_allclose(res.omega0[:-1], exo.omega0(t[:-1] + sim.h / 2), rtol=1e-9, atol=1e-6)
    assert relative_rms_error(res.d, ref.d).max() <= 1e-6


class _Unstable(Controller):
    """Negative stiffness: a controller that destabilises the building."""

    name = "unstable"

    def __init__(self, K):
        self.n = K.shape[0]
        self.K = K

    def __call__(self, t, d, d_dot):
        return 3.0 * self.K @ d


def test_divergence_is_reported_not_nan(paper, elcentro):
    sim = ShearFrameSim(paper)
    res = sim.run_record(elcentro.truncated(10.0), controller=_Unstable(paper.K))
    assert res.diverged
    div = res.divergence
    assert 0 < div.time < 10.0 and 1 <= div.storey <= 4
    assert ("divergence limit" in div.reason or "huge force" in div.reason) and "storey" in str(div)
    assert np.all(np.isfinite(res.d)) and res.t[-1] < div.time + 1e-12
    assert np.max(np.abs(res.d)) <= sim.divergence_limit


def test_divergence_limit_is_detected(paper, elcentro):
    sim = ShearFrameSim(paper, divergence_limit=0.05)  # storey 4 exceeds 5 cm at ~2.5 s under El Centro
    res = sim.run_record(elcentro.truncated(10.0), controller=Uncontrolled(4))
    assert res.divergence.storey in (3, 4) and "exceeds the divergence limit 0.05 m" in res.divergence.reason
    assert np.max(np.abs(res.d)) <= 0.05
    res2 = sim.run_record(elcentro.truncated(10.0))  # the C rollout path reports the same
    assert res2.divergence.time == pytest.approx(res.divergence.time) and res2.divergence.storey == res.divergence.storey


def test_bad_ground_input():
    from dobc_mj.model.structure import paper_building

    sim = ShearFrameSim(paper_building())
    with pytest.raises(ValueError, match="non-finite sample at index 2"):
        sim.run(np.array([0.0, 1.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="whole multiple"):
        sim.run(np.zeros(10), control_period=1.5e-3)
