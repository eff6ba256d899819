"""J11 and J13 from each device's own force and the velocity across it (SimResult.device_force/_velocity)."""

import types

import numpy as np
import pytest

from dobc_mj.control.registry import make_controller
from dobc_mj.evaluation.metrics import benchmark_criteria, response_metrics
from dobc_mj.model.devices import ActuatorSpec
from dobc_mj.model.units import G
from dobc_mj.physics.simulation import ShearFrameSim

SECONDS = 3.0


def _runs(paper, elcentro, devices, name="lqr"):
    sim = ShearFrameSim(paper, devices=devices)
    motion = elcentro.truncated(SECONDS)
    ref = sim.run_record(motion, control_period=5e-3)
    res = sim.run_record(motion, controller=make_controller(name, paper, devices=devices), control_period=5e-3)
    assert not res.diverged
    return res, ref, float(np.trace(paper.M)) * G


def _storey_only(res):
    """The run without its device records: what the criteria were computed from before."""
    keep = ("t", "d", "d_dot", "acc_abs", "drift", "base_shear", "U", "masses", "heights", "divergence")
    return types.SimpleNamespace(**{k: getattr(res, k) for k in keep})


def test_ground_devices_are_scored_as_before(paper, elcentro):
    res, ref, W = _runs(paper, elcentro, None)
    assert np.array_equal(res.device_force, res.U) and np.array_equal(res.device_velocity, res.d_dot)
    assert benchmark_criteria(res, ref, weight=W) == benchmark_criteria(_storey_only(res), ref, weight=W)


def test_interstorey_criteria_use_the_device_forces_and_drift_rates(paper, elcentro):
    dev = ActuatorSpec(placement="interstorey")
    res, ref, W = _runs(paper, elcentro, dev)
    f = res.device_force
    # the recorded device forces are MuJoCo's actuator forces, which deliver U = S f
    np.testing.assert_allclose(f @ dev.force_map(4).T, res.U, rtol=0, atol=1e-9 * np.max(np.abs(f)))
    np.testing.assert_allclose(res.device_velocity, np.diff(res.d_dot, axis=1, prepend=0.0), rtol=0, atol=1e-15)
    J = benchmark_criteria(res, ref, weight=W)
    vmax = np.max(response_metrics(ref).peak_d_dot)
    assert J.J11 == pytest.approx(np.max(np.abs(f)) / W, rel=1e-12)
    power = np.max(np.sum(np.abs(f * np.diff(res.d_dot, axis=1, prepend=0.0)), axis=1))
    assert J.J13 == pytest.approx(power / (vmax * W), rel=1e-12)
    old = benchmark_criteria(_storey_only(res), ref, weight=W)
    assert J.J11 > 1.2 * old.J11  # the device at storey 1 carries Σ U_j: net storey forces under-state it
    # (J13 may agree: Σ f_l (ḋ_l − ḋ_{l−1}) = Σ U_i ḋ_i, and with every device braking the absolute sums agree)


def test_amd_criteria_use_its_force_and_relative_velocity(paper, elcentro):
    dev = ActuatorSpec(placement="amd")
    res, ref, W = _runs(paper, elcentro, dev, "lqr-amd")
    # the velocity across the AMD is the one its controller read from the amd_vel sensor
    np.testing.assert_array_equal(res.device_velocity[:, 0], res.measurements["amd_vel"][:, 0])
    J = benchmark_criteria(res, ref, weight=W)
    vmax = np.max(response_metrics(ref).peak_d_dot)
    f, v = res.device_force[:, 0], res.device_velocity[:, 0]
    assert J.J11 == pytest.approx(np.max(np.abs(f)) / W, rel=1e-12)
    assert J.J13 == pytest.approx(np.max(np.abs(f * v)) / (vmax * W), rel=1e-12)
    # the roof's velocity relative to the ground is not the AMD's stroke rate: the storey-force power differs
    assert J.J13 > 2 * benchmark_criteria(_storey_only(res), ref, weight=W).J13


def test_device_records_must_match_the_run(paper, elcentro):
    res, _, _ = _runs(paper, elcentro, None)
    bad = _storey_only(res)
    bad.device_force, bad.device_velocity = res.U[:-1], res.d_dot[:-1]
    with pytest.raises(ValueError, match="device_force"):
        response_metrics(bad)
