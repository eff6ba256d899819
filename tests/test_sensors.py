"""Sensors as MJCF elements: delay and sampling interval against closed forms, seeded noise."""

import numpy as np

from dobc_mj.control.base import Controller
from dobc_mj.model.devices import SensorSpec
from dobc_mj.physics.simulation import ShearFrameSim

H = 1e-3


class Recorder(Controller):
    """Reads every instrument, applies nothing."""

    name = "recorder"
    wants = ("acc_abs", "ground_acc", "d", "v")

    def __init__(self, n):
        self.n = n
        self.seen = []

    def measure(self, readings):
        self.seen.append(readings)

    def __call__(self, t, d, d_dot):
        return np.zeros(self.n)


def _run(paper, elcentro, sensors, seconds=2.0):
    sim = ShearFrameSim(paper, sensors=sensors)
    ctl = Recorder(paper.n)
    res = sim.run_record(elcentro, duration=seconds, controller=ctl)
    assert not res.diverged and len(ctl.seen) == res.t.size
    return res


def test_truth_readings_without_a_spec(paper, elcentro):
    res = _run(paper, elcentro, None, 1.0)
    assert np.array_equal(res.measurements["d"], res.d)
    assert np.allclose(res.measurements["v"], res.d_dot, rtol=0, atol=1e-15)
    assert np.allclose(res.measurements["acc_abs"][:-1], res.acc_abs[:-1], rtol=1e-12, atol=1e-12)


def test_sensor_delay_is_whole_steps(paper, elcentro):
    D = 0.004
    res = _run(paper, elcentro, SensorSpec(delay=D))
    k = round(D / H)
    y = res.measurements["d"]
    assert np.all(y[:k] == 0)
    assert np.array_equal(y[k:], res.d[:-k])  # the reading at t is the displacement at t − D, exactly
    assert np.allclose(res.measurements["acc_abs"][k:-1], res.acc_abs[: -k - 1], rtol=1e-12, atol=1e-12)


def test_sensor_interval_holds_the_last_sample(paper, elcentro):
    P = 0.01
    res = _run(paper, elcentro, SensorSpec(interval=P))
    k = round(P / H)
    y = res.measurements["d"]
    j = np.arange(y.shape[0])
    held = (j // k) * k  # the last sampling instant at or before t_j
    assert np.array_equal(y, res.d[held])


def test_noise_is_seeded_with_the_stated_statistics(paper, elcentro):
    spec = SensorSpec(noise_disp=1e-3, noise_acc=0.05, seed=7)
    a, b = _run(paper, elcentro, spec), _run(paper, elcentro, spec)
    assert np.array_equal(a.measurements["d"], b.measurements["d"])  # deterministic per seed
    c = _run(paper, elcentro, SensorSpec(noise_disp=1e-3, noise_acc=0.05, seed=8))
    assert not np.array_equal(a.measurements["d"], c.measurements["d"])
    e = (a.measurements["d"] - a.d).ravel()
    n = e.size  # 8004 samples: the sample std is within 4 % and the mean within 4 σ/√n with near certainty
    assert abs(e.std() / 1e-3 - 1) < 0.04 and abs(e.mean()) < 4e-3 / np.sqrt(n)
    ea = (a.measurements["acc_abs"][:-1] - a.acc_abs[:-1]).ravel()
    assert abs(ea.std() / 0.05 - 1) < 0.04
    assert np.allclose(a.measurements["v"], a.d_dot, atol=1e-15)  # no velocity noise was asked for


def test_full_state_controllers_can_read_the_sensors(paper, elcentro):
    """state_from_sensors: LQR is fed the noisy d_i, v_i readings, not the truth (and the run says so)."""
    from dobc_mj.control.registry import make_controller

    spec = SensorSpec(noise_disp=1e-3, seed=1, state_from_sensors=True)
    res = ShearFrameSim(paper, sensors=spec).run_record(elcentro, duration=1.0, controller=make_controller("lqr", paper))
    e = res.measurements["d"] - res.d
    assert abs(e.std() / 1e-3 - 1) < 0.06
    K = make_controller("lqr", paper).design.K
    U = -(np.hstack([res.measurements["d"], res.measurements["v"]]) @ K.T)
    assert np.allclose(res.U[:-1], U[:-1], rtol=1e-9, atol=1e-6)  # the law acted on the readings
