"""Response metrics and ASCE benchmark criteria: hand-made runs with known peaks and RMS, and real runs."""

import types

import numpy as np
import pytest

from dobc_mj.control.baselines import LQRController
from dobc_mj.model.disturbance import paper_exosystem
from dobc_mj.model.ground_motion import G
from dobc_mj.evaluation.metrics import (
    CRITERIA,
    BenchmarkCriteria,
    benchmark_criteria,
    reduction_percent,
    response_metrics,
    response_reductions,
    rms,
)
from dobc_mj.physics.simulation import Divergence, ShearFrameSim


def hand_run(k=1.0, divergence=None):
    """Two storeys, five samples 1 s apart; every signal of the reference times ``k`` (acc and U not scaled).

    masses (2, 1) kg, heights (2, 4) m. Peaks and trapezoidal integrals are worked out in the tests.
    """
    t = np.arange(5.0)
    d = np.array([[0, 0], [1, 2], [0, 0], [-1, -3], [0, 0]], float) * k
    return types.SimpleNamespace(
        t=t,
        d=d,
        d_dot=np.array([[1, 0], [2, 0], [0, 1], [0, 3], [0, 0]], float) * k,
        drift=np.column_stack([d[:, 0], d[:, 1] - d[:, 0]]),
        acc_abs=np.array([[0, 0], [3, 0], [0, -5], [0, 0], [0, 0]], float),
        base_shear=np.array([0, -7, 3, 0, 0], float),
        U=np.array([[0, 0], [10, 0], [0, 0], [0, -20], [0, 0]], float),
        masses=np.array([2.0, 1.0]),
        heights=np.array([2.0, 4.0]),
        divergence=divergence,
    )


def test_rms_trapezoid_exact():
    t = np.arange(5.0)
    # ∫ y² dt by the trapezoidal rule = 2 over t_f = 4 s.
    assert rms(np.array([0.0, 1, 0, -1, 0]), t) == pytest.approx(np.sqrt(0.5), rel=1e-15)
    # A constant has RMS equal to its magnitude, whatever the sampling.
    assert rms(np.full(7, -3.0), np.linspace(0, 2, 7)) == pytest.approx(3.0, rel=1e-15)
    assert rms(np.array([2.5]), np.array([0.0])) == 2.5
    with pytest.raises(ValueError, match="samples"):
        rms(np.zeros(4), t)


def test_response_metrics_hand_made():
    m = response_metrics(hand_run())
    assert m.n == 2 and m.samples == 5 and m.duration == 4.0
    np.testing.assert_array_equal(m.peak_d, [1, 3])
    np.testing.assert_allclose(m.rms_d, np.sqrt([2 / 4, 13 / 4]), rtol=1e-15)
    np.testing.assert_array_equal(m.peak_d_dot, [2, 3])
    np.testing.assert_array_equal(m.peak_drift, [1, 2])  # drift 2 = [0, 1, 0, −2, 0]
    np.testing.assert_allclose(m.rms_drift, np.sqrt([2 / 4, 5 / 4]), rtol=1e-15)
    np.testing.assert_array_equal(m.peak_drift_ratio, [0.5, 0.5])
    np.testing.assert_allclose(m.rms_drift_ratio, np.sqrt([2 / 4, 5 / 4]) / [2, 4], rtol=1e-15)
    np.testing.assert_array_equal(m.peak_acc_abs, [3, 5])
    np.testing.assert_allclose(m.rms_acc_abs, np.sqrt([9 / 4, 25 / 4]), rtol=1e-15)
    assert m.peak_base_shear == 7
    # F_b = 2·a1 + a2 = [0, 6, −5, 0, 0]: ∫F² = 18 + 30.5 + 12.5 = 61.
    assert m.peak_inertial_base_shear == 6
    assert m.rms_inertial_base_shear == pytest.approx(np.sqrt(61 / 4), rel=1e-15)
    np.testing.assert_array_equal(m.peak_U, [10, 20])
    np.testing.assert_allclose(m.peak_U_ratio, [10 / (2 * G), 20 / G], rtol=1e-15)
    assert m.peak_power == 60  # |U ḋ| summed over storeys = [0, 20, 0, 60, 0] W
    assert m.weight == pytest.approx(3 * G, rel=1e-15)
    assert not m.diverged
    with pytest.raises(ValueError):
        m.peak_d[0] = 0.0  # frozen arrays


def test_criteria_hand_checked():
    ref = hand_run()
    c = benchmark_criteria(ref, ref)
    for k in ("J1", "J2", "J3", "J4", "J5", "J6"):
        assert getattr(c, k) == 1.0
    assert c.J11 == pytest.approx(20 / (3 * G), rel=1e-15)  # max |f| over W = 3 g
    assert c.J13 == pytest.approx(60 / (3 * 3 * G), rel=1e-15)  # ḋ_max,unc = 3 m/s
    # Displacements and velocities halved: J1 = J4 = 0.5; accelerations and forces unchanged; the power halves.
    c2 = benchmark_criteria(hand_run(0.5), ref)
    assert c2.J1 == pytest.approx(0.5, rel=1e-15) and c2.J4 == pytest.approx(0.5, rel=1e-15)
    assert (c2.J2, c2.J3, c2.J5, c2.J6) == (1.0, 1.0, 1.0, 1.0)
    assert c2.J13 == pytest.approx(30 / (3 * 3 * G), rel=1e-15)
    assert tuple(c2.as_dict()) == CRITERIA


def test_diverged_run_scores_inf_and_bad_references_raise():
    ref = hand_run()
    div = Divergence(2.0, 2, 20.0, "test")
    c = benchmark_criteria(hand_run(divergence=div), ref)
    assert c.diverged and all(v == np.inf for v in c.as_dict().values())
    with pytest.raises(ValueError, match="reference diverged"):
        benchmark_criteria(ref, hand_run(divergence=div))
    other = hand_run()
    other.masses = np.array([2.0, 1.5])
    with pytest.raises(ValueError, match="different plants"):
        benchmark_criteria(ref, other)
    short = hand_run()
    for k in ("t", "d", "d_dot", "drift", "acc_abs", "base_shear", "U"):
        setattr(short, k, getattr(short, k)[:4])
    with pytest.raises(ValueError, match="same episode"):
        benchmark_criteria(short, ref)
    still = hand_run(0.0)
    with pytest.raises(ValueError, match="cannot normalise"):
        benchmark_criteria(ref, still)


def test_shape_errors_name_the_array():
    run = hand_run()
    run.U = run.U[:, :1]
    with pytest.raises(ValueError, match=r"run\.U must have shape \(5, 2\)"):
        response_metrics(run)


def test_reductions():
    assert reduction_percent(0.25, 1.0) == 75.0
    np.testing.assert_allclose(reduction_percent([1.0, 3.0], [2.0, 2.0]), [50.0, -50.0])
    with pytest.raises(ValueError):
        reduction_percent(1.0, 0.0)
    r = response_reductions(hand_run(0.5), hand_run())
    np.testing.assert_allclose(r["peak_d"], [50, 50])
    np.testing.assert_allclose(r["rms_drift_ratio"], [50, 50])
    assert r["peak_inertial_base_shear"] == 0.0


@pytest.fixture(scope="module")
def elcentro_runs(paper, elcentro):
    """Uncontrolled and LQR over the first 4 s of El Centro with the exogenous disturbance."""
    motion = elcentro.truncated(4.0)
    sim = ShearFrameSim(paper)
    exo = paper_exosystem()
    unc = sim.run_record(motion, exosystem=exo)
    lqr = sim.run_record(motion, controller=LQRController(paper), exosystem=exo)
    return unc, lqr


def test_uncontrolled_against_itself_is_one(elcentro_runs):
    unc, _ = elcentro_runs
    c = benchmark_criteria(unc, unc)
    assert isinstance(c, BenchmarkCriteria) and not c.diverged
    assert [getattr(c, k) for k in CRITERIA] == [1.0] * 6 + [0.0, 0.0]


def test_lqr_criteria_match_their_definitions(elcentro_runs):
    unc, lqr = elcentro_runs
    c = benchmark_criteria(lqr, unc)

    def norm(y, t):  # sqrt(1/t_f ∫ y² dt), written out
        return np.sqrt(np.sum((y[1:] ** 2 + y[:-1] ** 2) / 2 * np.diff(t)[:, None], axis=0) / (t[-1] - t[0]))

    t = unc.t
    W = G * unc.masses.sum()
    expect = {
        "J1": np.abs(lqr.drift_ratio).max() / np.abs(unc.drift_ratio).max(),
        "J2": np.abs(lqr.acc_abs).max() / np.abs(unc.acc_abs).max(),
        "J3": np.abs(lqr.inertial_base_shear).max() / np.abs(unc.inertial_base_shear).max(),
        "J4": norm(lqr.drift_ratio, t).max() / norm(unc.drift_ratio, t).max(),
        "J5": norm(lqr.acc_abs, t).max() / norm(unc.acc_abs, t).max(),
        "J6": norm(lqr.inertial_base_shear[:, None], t)[0] / norm(unc.inertial_base_shear[:, None], t)[0],
        "J11": np.abs(lqr.U).max() / W,
        "J13": np.abs(lqr.U * lqr.d_dot).sum(axis=1).max() / (np.abs(unc.d_dot).max() * W),
    }
    for k, v in expect.items():
        assert getattr(c, k) == pytest.approx(v, rel=1e-12), k
    # LQR reduces the drift; its force is a few percent of the weight (docs/baselines.md: ≈15 % in total).
    assert c.J1 < 0.8 and c.J4 < 0.8
    assert 0.005 < c.J11 < 0.2
    assert c.J13 > 0
