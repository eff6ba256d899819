"""The disturbance observer (6)–(7): discretisation exactness and behaviour on the exact linear plant (3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from oracle import exact_step

from dobc_mj.model.ground_motion import record_path
from dobc_mj.model.disturbance import PAPER_V, PAPER_W
from dobc_mj.control.observer import DisturbanceObserver, observer_error_matrices
from dobc_mj.control.observer_design import design_observer_gain, hinf_norm, paper_observer_design
from dobc_mj.model.structure import paper_building

ELCENTRO = Path(str(record_path("elcentro")))  # the shipped copy, header kept
G0 = 9.80665

STRUCT = paper_building()
A, B = STRUCT.state_space()
BW = STRUCT.B_omega
N, Q = STRUCT.n, PAPER_W.shape[0]
XI0 = np.array([1.0, -0.5, 0.8, 0.3])


@pytest.fixture(scope="module")
def paper():
    return paper_observer_design()


@pytest.fixture(scope="module")
def ours():
    return design_observer_gain()


def placed_gain():
    """A gain that is *not* decoupled from ω1: W + L B V = diag(-4, -5, -6, -7), L B Bω ≠ 0."""
    G = np.linalg.solve(STRUCT.M, PAPER_V)  # M⁻¹ V
    Lr = (np.diag([-4.0, -5.0, -6.0, -7.0]) - PAPER_W) @ np.linalg.inv(G)
    return np.hstack([np.zeros((Q, N)), Lr])


# --------------------------------------------------------------------------------------- exact plant
def plant_step_matrices(h):
    """z = [x; ξ] (eq. (3) + exosystem), exact over h for ZOH U and FOH ω1 (the tests' oracle).

    z⁺ = Φ z + Γ_U U + Γ0 ω_k + Γ1 ω_{k+1}.
    """
    return exact_step(STRUCT, h, PAPER_W, PAPER_V)


def simulate(L, h, t_end, omega1=None, hold="hermite", xi0=XI0):
    """Exact plant with U(t) = a sum of sines held over each period; returns t, e_ξ (K, q), ω1 samples."""
    Phi, GU, G0_, G1_ = plant_step_matrices(h)
    K = int(round(t_end / h))
    t = np.arange(K + 1) * h
    w = np.zeros(K + 1) if omega1 is None else omega1(t)
    obs = DisturbanceObserver(A, B, PAPER_W, PAPER_V, L, h, hold=hold)
    z = np.concatenate([np.zeros(2 * N), xi0])
    obs.reset(z[: 2 * N])
    e = np.empty((K + 1, Q))
    e[0] = z[2 * N :] - obs.xi_hat
    phase = np.arange(N)
    for k in range(K):
        U = 2e5 * np.sin(2 * np.pi * 0.7 * t[k] + phase) + 5e4 * np.sin(2 * np.pi * 3.1 * t[k])
        z = Phi @ z + GU @ U + G0_ * w[k] + G1_ * w[k + 1]
        obs.update(z[: 2 * N], U)
        e[k + 1] = z[2 * N :] - obs.xi_hat
    return t, e, w


def free_error(L, t, e0):
    """exp(F t) e0: the error of eq. (8) without ω1, on the grid t (uniform)."""
    F, _ = observer_error_matrices(PAPER_W, B, PAPER_V, L, BW)
    step = scipy.linalg.expm(F * (t[1] - t[0]))
    out = np.empty((t.size, Q))
    out[0] = e0
    for k in range(1, t.size):
        out[k] = step @ out[k - 1]
    return out


def l2(y, h):
    return float(np.sqrt(np.sum(y**2) * h))


def elcentro_omega1():
    data = np.loadtxt(ELCENTRO)  # '#' header; columns t (s), ẍg (g)
    ta, ag = data[:, 0], data[:, 1] * G0
    return lambda t: -np.interp(t, ta, ag, right=0.0)


# ----------------------------------------------------------------------------------------- interface
def test_bad_shapes_and_values_raise():
    L = placed_gain()
    with pytest.raises(ValueError, match="L must have shape 4x8"):
        DisturbanceObserver(A, B, PAPER_W, PAPER_V, L[:, :7], 1e-3)
    with pytest.raises(ValueError, match="V must have shape 4x4"):
        DisturbanceObserver(A, B, PAPER_W, PAPER_V[:3], L, 1e-3)
    with pytest.raises(ValueError, match="dt"):
        DisturbanceObserver(A, B, PAPER_W, PAPER_V, L, 0.0)
    with pytest.raises(ValueError, match="hold"):
        DisturbanceObserver(A, B, PAPER_W, PAPER_V, L, 1e-3, hold="zoh")
    bad = np.array(L)
    bad[1, 5] = np.nan
    with pytest.raises(ValueError, match=r"L has a non-finite entry at \(1, 5\)"):
        DisturbanceObserver(A, B, PAPER_W, PAPER_V, bad, 1e-3)
    obs = DisturbanceObserver(A, B, PAPER_W, PAPER_V, L, 1e-3)
    with pytest.raises(RuntimeError, match="before reset"):
        obs.update(np.zeros(8), np.zeros(4))
    with pytest.raises(RuntimeError, match="before reset"):
        obs.omega0_hat
    obs.reset(np.zeros(8))
    with pytest.raises(ValueError, match=r"x_next of shape \(8,\)"):
        obs.update(np.zeros(7), np.zeros(4))
    with pytest.raises(ValueError, match="x0 must be 8"):
        obs.reset(np.zeros(7))
    with pytest.raises(ValueError, match="xi_hat0 must be 4"):
        obs.reset(np.zeros(8), xi_hat0=np.zeros(3))


def test_reset_sets_nu_to_L_x0_and_xi_hat_is_configurable(paper):
    obs = DisturbanceObserver.from_design(paper, 1e-3)
    x0 = np.linspace(-0.02, 0.03, 8)
    obs.reset(x0)
    np.testing.assert_allclose(obs.nu, paper.L @ x0, rtol=1e-14)
    np.testing.assert_array_equal(obs.xi_hat, np.zeros(4))
    np.testing.assert_array_equal(obs.omega0_hat, np.zeros(4))
    obs.reset(x0, xi_hat0=XI0)
    np.testing.assert_allclose(obs.nu, paper.L @ x0 + XI0, rtol=1e-14)
    np.testing.assert_allclose(obs.omega0_hat, PAPER_V @ XI0, rtol=1e-14)


def _ode7_reference(L, x_of_t, U, nu0, h):
    """ν(h) from eq. (7) integrated by an adaptive RK with tight tolerances."""
    F = PAPER_W + L @ B @ PAPER_V

    def rhs(t, nu):
        x = x_of_t(t)
        return F @ (nu - L @ x) + L @ (A @ x + B @ U)

    sol = scipy.integrate.solve_ivp(rhs, (0.0, h), nu0, method="DOP853", rtol=1e-12, atol=1e-12)
    return sol.y[:, -1]


@pytest.mark.parametrize("hold", ["foh", "hermite"])
def test_update_is_exact_for_the_assumed_intersample_shape(paper, hold):
    """One step equals eq. (7) integrated accurately when x really has the assumed shape between samples."""
    rng = np.random.default_rng(7)
    h = 0.02  # long step: any discretisation shortcut would show
    L = paper.L
    U = rng.normal(0, 1e5, N)
    c = rng.normal(0, 0.01, (4, N))  # d(t) = c0 + c1 t + c2 t² + c3 t³ (hermite), or x linear (foh)
    x0, x1 = rng.normal(0, 0.02, 8), rng.normal(0, 0.02, 8)
    if hold == "foh":
        x_of_t = lambda t: x0 + (x1 - x0) * t / h  # noqa: E731
    else:
        d = lambda t: c[0] + c[1] * t + c[2] * t**2 + c[3] * t**3  # noqa: E731
        v = lambda t: c[1] + 2 * c[2] * t + 3 * c[3] * t**2  # noqa: E731
        x_of_t = lambda t: np.concatenate([d(t), v(t)])  # noqa: E731
    xi_hat0 = rng.normal(size=4)
    obs = DisturbanceObserver(A, B, PAPER_W, PAPER_V, L, h, hold=hold)
    obs.reset(x_of_t(0.0), xi_hat0=xi_hat0)
    obs.update(x_of_t(h), U)
    nu_ref = _ode7_reference(L, x_of_t, U, L @ x_of_t(0.0) + xi_hat0, h)
    np.testing.assert_allclose(obs.nu, nu_ref, rtol=1e-9, atol=1e-9 * np.max(np.abs(nu_ref)))


def test_error_without_omega1_follows_eq8_and_decays_at_the_pole_rate(paper, ours):
    """On the exact plant (ω1 = 0, U ≠ 0) e_ξ = exp(F t) e0 and its log-slope is max Re(pole)."""
    h = 1e-3
    for design in (paper, ours):
        t, e, _ = simulate(design.L, h, 3.0)
        ref = free_error(design.L, t, XI0)
        assert np.max(np.abs(e - ref)) < 1e-8  # Hermite-hold discretisation error, ‖e0‖ ~ 1.4
        # Initial error mostly along the slowest mode (ours has poles -6.6 and -7.7 close together).
        F, _ = observer_error_matrices(PAPER_W, B, PAPER_V, design.L, BW)
        ev, vecs = np.linalg.eig(F)
        slow = np.real(vecs[:, np.argmax(ev.real)])
        xi0 = slow / np.linalg.norm(slow) + 0.2 * XI0
        t, e, _ = simulate(design.L, h, 2.5, xi0=xi0)
        norm = np.linalg.norm(e, axis=1)
        window = (t >= 0.5) & (t <= 2.5)
        slope = np.polyfit(t[window], np.log(norm[window]), 1)[0]
        rate = design.poles.real.max()
        assert slope == pytest.approx(rate, rel=0.03), (design.name, slope, rate)


def test_foh_hold_is_second_order_and_hermite_is_much_more_accurate(paper):
    """The documented discretisation error: FOH error ∝ h² on this stiff plant; Hermite ≥ 100× smaller."""
    errs = {}
    for hold in ("foh", "hermite"):
        for h in (2e-3, 1e-3):
            t, e, _ = simulate(paper.L, h, 1.0, hold=hold)
            errs[hold, h] = np.max(np.abs(e - free_error(paper.L, t, XI0)))
    ratio = errs["foh", 2e-3] / errs["foh", 1e-3]
    assert 3.0 < ratio < 5.0, ratio
    assert errs["hermite", 1e-3] < errs["foh", 1e-3] / 100
    assert errs["foh", 1e-3] < 3e-4  # the ~1e-4 quoted in the module docstring


def test_error_under_el_centro_stays_within_the_hinf_bound(paper, ours):
    """‖e‖₂ ≤ λ‖ω1‖₂ + ‖e_free‖₂; the forced part alone ≤ ‖G‖∞ ‖ω1‖₂ (El Centro)."""
    h = 1e-3
    w1 = elcentro_omega1()
    for design in (paper, ours):
        t, e, w = simulate(design.L, h, 31.2, omega1=w1)
        e_free = free_error(design.L, t, XI0)
        assert l2(e, h) <= design.lam * l2(w, h) + l2(e_free, h)
        forced = l2(e - e_free, h)
        assert forced <= design.certificate.hinf * l2(w, h), (design.name, forced, design.certificate.hinf * l2(w, h))


def test_hinf_bound_is_tight_for_a_gain_not_decoupled_from_omega1():
    """With L B Bω ≠ 0 the forced error is large; El Centro stays under ‖G‖∞‖ω1‖ and a step reaches it."""
    L = placed_gain()
    F, Be = observer_error_matrices(PAPER_W, B, PAPER_V, L, BW)
    gamma, w_peak = hinf_norm(F, Be, np.eye(Q))
    assert gamma > 1.0 and w_peak == pytest.approx(0.0, abs=1e-6)  # stable diagonal F: peak at DC
    h = 1e-3
    t, e, w = simulate(L, h, 31.2, omega1=elcentro_omega1())
    forced = e - free_error(L, t, XI0)
    assert l2(forced, h) <= gamma * l2(w, h)
    assert l2(forced, h) >= 0.05 * gamma * l2(w, h)  # not vacuous
    t, e, w = simulate(L, h, 4.0, omega1=lambda t: np.ones_like(t))  # unit step of ω1
    forced = e - free_error(L, t, XI0)
    assert np.linalg.norm(forced[-1]) == pytest.approx(gamma, rel=1e-3)
