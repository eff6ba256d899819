"""Actuators: capacity, and what observer-based controllers are told was applied."""

import numpy as np
import pytest

from dobc_mj.control.observer import DisturbanceObserver
from dobc_mj.control.registry import make_controller
from dobc_mj.physics.simulation import ShearFrameSim

LIMIT = 1.5e6  # N: well below what DOBC+TSMC and DOBC+LQR ask on El Centro (they saturate)


def _twin(ctl, paper, dt):
    """A fresh observer equal to the controller's, to replay the run offline."""
    if getattr(ctl, "observer_design", None) is not None:
        return DisturbanceObserver.from_design(ctl.observer_design, dt)
    A, B = paper.state_space()
    return DisturbanceObserver(A, B, ctl.W, ctl.V, ctl.L, dt)


@pytest.mark.parametrize("name", ["dobc-tsmc", "dobc-lqr"])
def test_saturated_observer_sees_the_applied_force(paper, elcentro, name):
    ctl = make_controller(name, paper)
    sim = ShearFrameSim(paper, force_limit=LIMIT)
    res = sim.run_record(elcentro, duration=4.0, controller=ctl)
    assert not res.diverged
    request, applied = res.U_request, res.U
    assert np.max(np.abs(applied)) <= LIMIT * (1 + 1e-15)
    saturated = np.abs(request[:-1]) > LIMIT
    assert saturated.mean() > 0.05  # the test means something: the actuators clip often
    assert np.array_equal(applied[:-1][saturated], np.sign(request[:-1][saturated]) * LIMIT)
    # Replay the observer sample by sample on the recorded states and *applied* forces.
    x = np.hstack([res.d, res.d_dot])
    xi = res.diagnostics["xi_hat"]
    twin = _twin(ctl, paper, sim.control_period)
    twin.reset(x[0])
    err_applied, err_request = 0.0, 0.0
    wrong = _twin(ctl, paper, sim.control_period)
    wrong.reset(x[0])
    for k in range(1, res.t.size - 1):
        ref = twin.update(x[k], applied[k - 1])
        err_applied = max(err_applied, float(np.max(np.abs(xi[k] - twin.xi_hat)) / (1e-12 + np.max(np.abs(ref)))))
        wrong.update(x[k], request[k - 1])
        err_request = max(err_request, float(np.max(np.abs(xi[k] - wrong.xi_hat)) / (1e-12 + np.max(np.abs(ref)))))
    assert err_applied < 1e-9
    assert err_request > 1e-3  # fed with the request, the observer would have estimated something else
