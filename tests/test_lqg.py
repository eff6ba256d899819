"""LQG with absolute-acceleration feedback: a Kalman filter on the accelerometers and the LQR gain."""

import numpy as np
import pytest

from dobc_mj.control.estimation import design_acceleration_kalman, zoh
from dobc_mj.control.registry import controller_names, make_controller
from dobc_mj.evaluation.compare import run_suite
from dobc_mj.model.devices import SensorSpec
from dobc_mj.physics.simulation import ShearFrameSim

DT = 1e-3


def test_kalman_design_is_stable_and_exact(paper):
    g = design_acceleration_kalman(paper, DT)
    assert np.max(np.abs(g.poles)) < 1
    A, B = paper.state_space()
    Ad, Bd = zoh(A, B, DT)
    assert np.allclose(g.Ad, Ad) and np.allclose(g.Bd, Bd)
    # ẍ_a = M⁻¹(−K d − C ḋ + U): the accelerometer model is the plant's own equation of motion
    x, U = np.linspace(-1, 1, 8), np.linspace(1e5, -2e5, 4)
    xdot = A @ x + B @ U
    assert np.allclose(g.Ca @ x + g.Da @ U, xdot[4:], rtol=1e-12)
    with pytest.raises(ValueError, match="acc_noise_std"):
        design_acceleration_kalman(paper, DT, acc_noise_std=0.0)


def test_lqg_closed_loop_is_stable_on_the_nominal_plant(paper):
    ctl = make_controller("lqg", paper)
    ctl.reset(DT)
    g, K = ctl.kalman_design, ctl.design.K
    Ad, Bd, Ca, M = g.Ad, g.Bd, g.Ca, g.Mg
    I = np.eye(Ad.shape[0])
    top = np.hstack([Ad, -Bd @ K])
    bottom = np.hstack([M @ Ca @ Ad, (I - M @ Ca) @ (Ad - Bd @ K) - M @ Ca @ Bd @ K])
    poles = np.linalg.eigvals(np.vstack([top, bottom]))
    assert np.max(np.abs(poles)) < 1 - 1e-4  # [x; x̂] decays: the separation principle, checked


def test_lqg_is_output_feedback_and_is_scored(paper, elcentro):
    assert "lqg" in controller_names()
    ctl = make_controller("lqg", paper)
    assert ctl.wants == ("acc_abs",)
    sim = ShearFrameSim(paper, sensors=SensorSpec(noise_acc=0.05, seed=3))
    res = sim.run_record(elcentro, duration=3.0, controller=ctl)
    assert not res.diverged and "acc_abs" in res.measurements
    x = np.hstack([res.d, res.d_dot])
    err = np.abs(res.diagnostics["x_hat"][200:] - x[200:]).max(axis=0) / np.abs(x).max(axis=0)
    assert np.all(err[:4] < 0.1)  # the displacements are estimated from the accelerometers alone
    with pytest.raises(ValueError, match="accelerometers"):
        ctl.reset(DT)
        ctl(0.0, np.zeros(4), np.zeros(4))  # called without readings: refused, never fed the true state
    rows = run_suite(["lqg"], records=("elcentro",), perturbations=("nominal",), duration=2.0, tail=0.0, workers=1,
                     progress=False)  # fmt: skip
    assert rows[0]["status"] == "ok" and rows[0]["J1"] < 0.8 and rows[0]["J11"] > 0
