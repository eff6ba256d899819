"""Intensity measures against closed forms and an independent exact solver; spectral scaling; stochastic motions
(determinism, PSD and envelope against the closed form, statistically)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from dobc_mj.model import intensity, stochastic
from dobc_mj.model.ground_motion import G, GroundMotion, load_record
from dobc_mj.model.structure import Structure
from dobc_mj.physics.reference import simulate_reference

ZETA = 0.05


def _reference_sa(motion: GroundMotion, T: float, tail_periods: float = 2.0) -> float:
    """Sa from the project's exact solver (matrix exponential, first-order hold) on a grid of >= 200 points per
    period (sampled peak within 1.3e-4 of the continuous one), a one-storey 'building' M = 1, K = ω², C = 2ζω,
    ω1 = −ẍg, then free vibration with ẍg = 0."""
    w = 2 * math.pi / T
    sdof = Structure([[1.0]], [[2 * ZETA * w]], [[w * w]])
    m = max(1, math.ceil(200 * motion.dt / T))
    h = motion.dt / m
    t = np.arange((motion.npts - 1) * m + 1) * h
    a = np.interp(t, motion.t, motion.acceleration)
    a = np.concatenate([a, np.zeros(int(tail_periods * T / h))])  # the record ends on a zero sample (with_tail)
    res = simulate_reference(sdof, -a, h)
    return w * w * float(np.max(np.abs(res.d[:, 0])))


@pytest.fixture(scope="module")
def short_elcentro():
    return load_record("elcentro").truncated(5.0).with_tail(0.02)  # the PGA is at 2.02 s


@pytest.mark.parametrize("T", [0.05, 0.1, 0.3, 0.844, 2.0, 5.0])
def test_sa_agrees_with_the_exact_solver(short_elcentro, T):
    ours = intensity.spectral_acceleration(short_elcentro, T, ZETA)
    ref = _reference_sa(short_elcentro, T)
    assert ours == pytest.approx(ref, rel=1e-3)


def test_sa_closed_forms():
    # a step of A from rest: the peak is A (1 + exp(-π ζ / sqrt(1 - ζ²))) in pseudo-acceleration
    A, T = 2.0, 0.5
    step = GroundMotion.from_dt(np.full(2001, A), 0.001)
    expected = A * (1 + math.exp(-math.pi * ZETA / math.sqrt(1 - ZETA**2)))
    assert intensity.spectral_acceleration(step, T, ZETA) == pytest.approx(expected, rel=1e-6)
    # harmonic input, long after the transient: the steady-state amplitude A / sqrt((1 - r²)² + (2ζr)²)
    Tn, r = 0.4, 0.5
    t = np.arange(0, 60.0, 0.002)
    Om = r * 2 * math.pi / Tn
    taper = np.where(t < 20.0, np.sin(np.pi * t / 40.0) ** 2, 1.0)  # smooth: no transient worth a 1e-3
    harmonic = GroundMotion(t, A * np.sin(Om * t) * taper)
    steady = A / math.sqrt((1 - r * r) ** 2 + (2 * ZETA * r) ** 2)
    assert intensity.spectral_acceleration(harmonic, Tn, ZETA) == pytest.approx(steady, rel=2e-3)
    assert intensity.spectral_acceleration(step, 0.0) == A  # T = 0: the PGA


def test_free_vibration_after_the_record_counts():
    # a short pulse, a long period: the peak comes after the record
    pulse = GroundMotion.from_dt([0.0, 5.0, 0.0, 0.0], 0.01)
    T = 2.0
    with_fv = intensity.spectral_acceleration(pulse, T, ZETA)
    without = intensity.spectral_acceleration(pulse, T, ZETA, free_vibration=False)
    assert with_fv > 10 * without
    assert with_fv == pytest.approx(_reference_sa(pulse, T, tail_periods=1.0), rel=1e-3)


def test_arias_duration_pgv_pgd_closed_forms():
    # a(t) = A on [0, D]: Ia = π A² D / (2g); the 5 % and 95 % crossings at 0.05 D and 0.95 D
    A, D = 3.0, 10.0
    box = GroundMotion.from_dt(np.full(1001, A), D / 1000)
    assert intensity.arias_intensity(box) == pytest.approx(math.pi * A * A * D / (2 * G), rel=1e-12)
    assert intensity.significant_duration(box) == pytest.approx(0.9 * D, rel=1e-9)
    assert intensity.pgv(box) == pytest.approx(A * D, rel=1e-12)
    assert intensity.pgd(box) == pytest.approx(A * D * D / 2, rel=1e-12)
    # a ramp a = c t: ∫a² = c² t³ / 3, so the f-crossing is at D f^(1/3) (solved exactly inside a step)
    ramp = GroundMotion.from_dt(np.linspace(0, 1.0, 11), 1.0)
    expected = 10.0 * (0.95 ** (1 / 3) - 0.05 ** (1 / 3))
    assert intensity.significant_duration(ramp) == pytest.approx(expected, rel=1e-10)
    m = intensity.measures(load_record("elcentro"))
    assert m["pga_g"] == pytest.approx(0.3188, abs=1e-4) and 20 < m["d5_95"] < 30 and 0.3 < m["pgv"] < 0.4
    with pytest.raises(ValueError, match="all-zero"):
        intensity.significant_duration(GroundMotion.from_dt([0.0, 0.0], 0.1))


# -------------------------------------------------------------------- scaling
@pytest.mark.parametrize("target", ["sa:T1=0.4g", "sa:0.3=2.5m/s^2", "sa(1.0)=150gal", "pga=0.3g"])
def test_scaling_hits_the_target(target):
    m = load_record("kobe")
    T1 = 0.8439
    s = m.scaled_to(target, T1=T1)
    goal = intensity.ScaleTarget.parse(target)
    if goal.measure == "pga":
        assert s.pga == pytest.approx(goal.value, rel=1e-6)
    else:
        T = goal.resolved_period(T1)
        assert intensity.spectral_acceleration(s, T) == pytest.approx(goal.value, rel=1e-6)
    assert "scaled by" in s.provenance.splitlines()[-1]
    assert m.scaled_to_sa(0.5, 3.0).acceleration.max() > 0


@pytest.mark.parametrize("bad, fragment", [("sa:T1", "expected pga="), ("sa:x=0.4g", "period 'x'"),
                                           ("pga=-1g", "positive"), ("pga=0.3furlong", "not an acceleration"),
                                           ("sa:0=0.4g", "period must be positive")])  # fmt: skip
def test_scale_target_errors(bad, fragment):
    with pytest.raises(ValueError, match=fragment):
        intensity.ScaleTarget.parse(bad)
    with pytest.raises(ValueError, match="needs the building's fundamental period"):
        load_record("elcentro").scaled_to("sa:T1=0.4g")


# -------------------------------------------------------------------- stochastic motions
def test_same_seed_same_record_and_spec_loading():
    a = stochastic.kanai_tajimi(7, duration=10.0)
    b = load_record("kt:seed=7,duration=10")
    np.testing.assert_array_equal(a.acceleration, b.acceleration)
    assert a.pga_g == pytest.approx(0.3, rel=1e-12)
    c = load_record("kt:seed=8,duration=10")
    assert not np.array_equal(a.acceleration, c.acceleration)
    assert "seed 7" in a.provenance and "Kanai-Tajimi" in a.provenance
    for bad, frag in [("kt:pga=0.3g", "seed is required"), ("kt:seed=1,colour=red", "'colour=red' is not key=value"),
                      ("kt:seed=x", "seed='x' is not a valid int"), ("kt:seed=1,dt=0", "need duration > 0")]:
        with pytest.raises(ValueError, match=frag):
            load_record(bad)


def test_stationary_psd_matches_the_closed_form():
    dt, S0 = 0.01, 0.02
    x = stochastic.kanai_tajimi(11, duration=600.0, dt=dt, S0=S0, envelope=False).acceleration
    f, P = scipy.signal.welch(x, fs=1 / dt, nperseg=1024)  # one-sided, per Hz
    target = 4 * math.pi * stochastic.kanai_tajimi_psd(2 * math.pi * f, S0)  # two-sided per rad/s -> one-sided per Hz
    band = (f > 0.5) & (f < 15)
    edges = np.array_split(np.flatnonzero(band), 12)  # band averages: ~5 % standard error each
    ratios = [P[i].mean() / target[i].mean() for i in edges]
    assert np.all(np.abs(np.array(ratios) - 1) < 0.15), ratios
    w = np.linspace(1e-3, math.pi / dt, 200001)
    variance = 2 * np.trapezoid(stochastic.kanai_tajimi_psd(w, S0), w)
    assert np.var(x) == pytest.approx(variance, rel=0.1)


def test_envelope_shapes_the_mean_square():
    D, dt = 20.0, 0.02
    runs = np.array([stochastic.kanai_tajimi(s, duration=D, dt=dt, S0=1.0).acceleration for s in range(60)])
    ms = (runs**2).mean(axis=0)
    t = np.arange(runs.shape[1]) * dt
    e2 = stochastic.jht_envelope(t, D) ** 2
    flat = (t > 0.1 * D) & (t < 0.5 * D)
    sigma2 = ms[flat].mean()
    for lo, hi in [(0.05 * D, 0.1 * D), (0.55 * D, 0.7 * D), (0.7 * D, 0.9 * D)]:
        sel = (t >= lo) & (t < hi)
        assert ms[sel].mean() / sigma2 == pytest.approx(e2[sel].mean(), rel=0.25)
