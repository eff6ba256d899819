"""Baselines (LQR, H∞ state feedback, DOBC+LQR) on the nominal linear plant, integrated exactly.

The plant here is this file's own exact discretisation of eq. (3) (Van Loan: ZOH control, FOH excitation, the
exosystem in the state), checked against scipy.signal.lsim, so the controllers are tested independently of
the MuJoCo simulation and of dobc_mj.physics.reference.
"""

import types

import numpy as np
import pytest
import scipy.linalg
from oracle import exact_step
import scipy.signal

from dobc_mj.model.ground_motion import record_path
from dobc_mj.control.baselines import (
    DEFAULT_LQR_R,
    DOBCLQRController,
    G,
    HinfStateFeedback,
    LQRController,
    default_lqr_weights,
    design_hinf_state_feedback,
    design_lqr,
    hinf_norm,
)
from dobc_mj.control.base import Uncontrolled
from dobc_mj.model.disturbance import PAPER_V, PAPER_W

ELCENTRO = str(record_path("elcentro"))  # the shipped copy, header kept
DT = 1e-3  # control period and integration step, s
# The paper's printed observer gain L (Section 4) with the missing leading zero of row 2 restored.
PAPER_L = np.zeros((4, 8))
PAPER_L[:, 4:] = [
    [-431.9288, 26.5993, 195.2961, 210.0333],
    [-342.3032, -227.2587, 300.9874, 268.5745],
    [-54.2162, 48.8866, -2.2926, 7.6221],
    [-17.1827, 20.5443, -3.7212, 0.3596],
]


# ---------------------------------------------------------------------------------------------- exact plant


def _ground_acceleration():
    """El Centro 1940 N-S: times (s) and ẍg (m/s²), column 2 of the file in g."""
    data = np.loadtxt(ELCENTRO, comments="#")
    return data[:, 0], data[:, 1] * G


class ExactPlant:
    """z = [x; ξ] with ż = [[A, BV], [0, W]] z + [B; 0] U + [B Bω; 0] ω1, exact for ZOH U and FOH ω1."""

    def __init__(self, structure, h=DT, W=None, V=None):
        self.Phi, self.Gu, self.G0, self.G1 = exact_step(structure, h, W, V)
        self.n, self.q, self.h = structure.n, 0 if W is None else W.shape[0], h

    def run(self, controller, t_end, quake=True, xi0=None, x0=None):
        n, h = self.n, self.h
        steps = int(round(t_end / h))
        t = np.arange(steps + 1) * h
        if quake:
            tg, ag = _ground_acceleration()
            w1 = -np.interp(t, tg, ag, right=0.0)
        else:
            w1 = np.zeros(steps + 1)
        z = np.zeros(2 * n + self.q)
        if x0 is not None:
            z[: 2 * n] = x0
        if self.q:
            z[2 * n :] = xi0
        X = np.empty((steps + 1, 2 * n))
        U = np.empty((steps + 1, n))
        controller.reset(h)
        for k in range(steps + 1):
            X[k] = z[: 2 * n]
            U[k] = controller(t[k], z[:n].copy(), z[n : 2 * n].copy())
            if k < steps:
                z = self.Phi @ z + self.Gu @ U[k] + self.G0 * w1[k] + self.G1 * w1[k + 1]
        return t, X, U


@pytest.fixture(scope="module")
def building():
    from dobc_mj.model.structure import paper_building

    return paper_building()


@pytest.fixture(scope="module")
def plant(building):
    return ExactPlant(building)


@pytest.fixture(scope="module")
def lqr(building):
    return LQRController(building)


@pytest.fixture(scope="module")
def hinf(building):
    return HinfStateFeedback(building)


@pytest.fixture(scope="module")
def dobc(building):
    return DOBCLQRController(building, PAPER_L)


@pytest.fixture(scope="module")
def uncontrolled_run(building, plant):
    return plant.run(Uncontrolled(building.n), 31.0)


def _weight(structure):
    return G * np.trace(structure.M)


# -------------------------------------------------------------------------------------------- the reference


def test_exact_plant_matches_lsim_and_the_notes(building, plant, uncontrolled_run):
    t, X, _ = uncontrolled_run
    A, B = building.state_space()
    tg, ag = _ground_acceleration()
    m = t <= 10.0
    w1 = -np.interp(t[m], tg, ag)
    _, _, X_lsim = scipy.signal.lsim((A, B @ building.B_omega, np.eye(8), np.zeros((8, 1))), w1, t[m])
    assert np.max(np.abs(X[m] - X_lsim)) < 1e-6 * np.max(np.abs(X_lsim))
    # paper-notes.md: uncontrolled peaks about 0.040, 0.074, 0.120, 0.146 m.
    np.testing.assert_allclose(np.abs(X[:, :4]).max(axis=0), [0.040, 0.074, 0.120, 0.146], rtol=0.01)


# ---------------------------------------------------------------------------------------------------- LQR


def test_default_lqr_weights_are_structural_energy(building, rng):
    Q, R = default_lqr_weights(building)
    x = rng.standard_normal((5, 8))
    d, v = x[:, :4], x[:, 4:]
    energy2 = np.einsum("ki,ij,kj->k", d, building.K, d) + np.einsum("ki,ij,kj->k", v, building.M, v)
    np.testing.assert_allclose(np.einsum("ki,ij,kj->k", x, Q, x), energy2, rtol=1e-12)
    np.testing.assert_array_equal(R, DEFAULT_LQR_R * np.eye(4))


def test_lqr_gain_matches_independent_riccati_solutions(building, lqr):
    A, B = building.state_space()
    Q, R = lqr.design.Q, lqr.design.R
    # scipy's CARE directly in SI units.
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    K_care = np.linalg.solve(R, B.T @ P)
    # The stable invariant subspace of the Hamiltonian (numpy eig only).
    H = np.block([[A, -B @ np.linalg.solve(R, B.T)], [-Q, -A.T]])
    lam, vec = np.linalg.eig(H)
    stable = vec[:, lam.real < 0]
    assert stable.shape[1] == 8
    P_ham = np.real(stable[8:] @ np.linalg.inv(stable[:8]))
    K_ham = np.linalg.solve(R, B.T @ P_ham)
    scale = np.max(np.abs(K_care))
    assert np.max(np.abs(lqr.design.K - K_care)) < 1e-7 * scale
    assert np.max(np.abs(lqr.design.K - K_ham)) < 1e-6 * scale
    np.testing.assert_allclose(lqr.design.P, P, rtol=1e-6, atol=1e-9 * np.max(np.abs(P)))
    # The controller applies U = −K x.
    lqr.reset(DT)
    x = np.linspace(-0.01, 0.02, 8)
    np.testing.assert_allclose(lqr(0.0, x[:4], x[4:]), -K_care @ x, rtol=1e-7, atol=1e-9 * scale)


def test_lqr_rejects_bad_weights(building):
    with pytest.raises(ValueError, match="Q must be 8x8"):
        design_lqr(building, Q=np.eye(4))
    with pytest.raises(ValueError, match="R must be positive definite"):
        design_lqr(building, R=np.diag([1e-8, 1e-8, 1e-8, 0.0]))
    bad = np.eye(8)
    bad[0, 1] = 1.0
    with pytest.raises(ValueError, match=r"Q must be symmetric: Q\[0,1\]"):
        design_lqr(building, Q=bad)
    with pytest.raises(ValueError, match="control weight r"):
        default_lqr_weights(building, r=-1.0)


# ----------------------------------------------------------------------------------------------------- H∞


def test_hinf_norm_of_a_known_oscillator():
    wn, zeta = 7.0, 0.05
    A = np.array([[0.0, 1.0], [-(wn**2), -2 * zeta * wn]])
    norm, w_peak = hinf_norm(A, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))
    assert norm == pytest.approx(1 / (2 * zeta * np.sqrt(1 - zeta**2) * wn**2), rel=1e-7)
    assert w_peak == pytest.approx(wn * np.sqrt(1 - 2 * zeta**2), rel=1e-4)
    # Not Hurwitz: the H-inf norm is infinite (the shared dobc_mj.control.systems.hinf_norm says so, never a finite guess).
    assert hinf_norm(-A, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))[0] == np.inf


def test_hinf_certificate_holds_a_posteriori(building, hinf):
    des = hinf.design
    A, B = building.state_space()
    Acl = A + B @ des.K
    Bcl = B @ building.B_omega * G
    Ccl = des.Cz + des.Dz @ des.K
    assert np.max(np.linalg.eigvals(Acl).real) < 0
    assert des.lmi_max_eig < 0 and np.linalg.eigvalsh(des.Y)[0] > 0
    # Frequency sweep (dense, plus the closed-loop pole frequencies): independent of cvxpy and of hinf_norm.
    poles = np.linalg.eigvals(Acl)
    w = np.unique(np.concatenate([np.linspace(0, 100, 20001), np.abs(poles.imag)]))
    sv = np.array([np.linalg.norm(Ccl @ np.linalg.solve(1j * wk * np.eye(8) - Acl, Bcl), 2) for wk in w])
    assert sv.max() <= des.gamma * (1 + 1e-6)
    assert sv.max() == pytest.approx(des.hinf_norm, rel=1e-4)  # hinf_norm is the true peak
    # Hamiltonian test just above γ: no imaginary-axis eigenvalue ⇔ ‖T‖∞ < γ(1 + 1e-5).
    g = des.gamma * (1 + 1e-5)
    lam = np.linalg.eigvals(np.block([[Acl, Bcl @ Bcl.T / g**2], [-Ccl.T @ Ccl, -Acl.T]]))
    assert np.min(np.abs(lam.real)) > 1e-6
    # γ was minimised: the LMI bound is tight and 2 % less is infeasible.
    assert des.hinf_norm == pytest.approx(des.gamma, rel=1e-3)
    with pytest.raises(ValueError, match="infeasible"):
        design_hinf_state_feedback(building, gamma=0.98 * des.gamma)


def test_hinf_with_a_given_gamma_is_gentler(building, hinf):
    relaxed = design_hinf_state_feedback(building, gamma=1.3 * hinf.design.gamma)
    assert relaxed.hinf_norm <= relaxed.gamma * (1 + 1e-6)
    assert relaxed.hinf_norm > hinf.design.gamma  # it uses the slack …
    assert np.linalg.norm(relaxed.K) < 0.5 * np.linalg.norm(hinf.design.K)  # … to save control effort
    with pytest.raises(ValueError, match="gamma must be a positive"):
        design_hinf_state_feedback(building, gamma=-1.0)
    with pytest.raises(ValueError, match="rho"):
        design_hinf_state_feedback(building, rho=0.0)


# ------------------------------------------------------------------------------------ closed-loop stability


def _zoh(building, h=DT):
    return exact_step(building, h)[:2]


@pytest.mark.parametrize("name", ["lqr", "hinf"])
def test_state_feedback_is_stable_continuous_and_sampled(building, name, request):
    ctrl = request.getfixturevalue(name)
    F = -ctrl.design.K if name == "lqr" else ctrl.design.K  # U = F x
    A, B = building.state_space()
    lam_c = np.linalg.eigvals(A + B @ F)
    np.testing.assert_allclose(np.sort_complex(lam_c), np.sort_complex(ctrl.design.poles), rtol=1e-9)
    assert np.max(lam_c.real) < -1.0  # at least 1/s of decay (uncontrolled: 0.39/s)
    Phi, Gam = _zoh(building)
    lam_d = np.linalg.eigvals(Phi + Gam @ F)
    assert np.max(np.abs(lam_d)) < 1
    # The 1 ms ZOH barely moves the poles: the sampled loop's equivalent continuous poles are within 0.5 %.
    lam_eq = np.log(lam_d.astype(complex)) / DT
    np.testing.assert_allclose(np.sort_complex(lam_eq), np.sort_complex(lam_c), rtol=5e-3)


@pytest.mark.parametrize("factor", [-0.25, 0.5])
@pytest.mark.parametrize("which", ["MCK", "KC", "M"])
def test_nominal_gains_stay_stable_on_perturbed_plants(building, lqr, hinf, factor, which):
    A, B = building.perturbed(factor, which).state_space()
    for F in (-lqr.design.K, hinf.design.K):
        assert np.max(np.linalg.eigvals(A + B @ F).real) < -1.0  # measured: −1.5/s or faster


def test_dobc_lqr_is_stable(building, plant, dobc):
    A, B = building.state_space()
    K = dobc.design.K
    # Separation: x' = (A − BK) x + B V e_ξ, e_ξ' = (W + LBV) e_ξ.
    comp = np.block([[A - B @ K, B @ PAPER_V], [np.zeros((4, 8)), PAPER_W + PAPER_L @ B @ PAPER_V]])
    assert np.max(np.linalg.eigvals(comp).real) < -1.0
    # The implemented sampled loop (plant, observer, controller) decays from an initial state.
    x0 = np.concatenate([[0.01, 0.02, 0.03, 0.04], np.zeros(4)])
    t, X, U = plant.run(dobc, 6.0, quake=False, x0=x0)
    assert np.max(np.abs(X[t >= 5.0])) < 1e-4 * np.max(np.abs(x0))


# ---------------------------------------------------------------------------------------------- El Centro


@pytest.mark.parametrize("name", ["lqr", "hinf", "dobc"])
def test_baseline_reduces_elcentro_storey_4_peak(building, plant, uncontrolled_run, name, request):
    ctrl = request.getfixturevalue(name)
    _, X0, _ = uncontrolled_run
    t, X, U = plant.run(ctrl, 31.0)
    peak0, peak = np.abs(X0[:, 3]).max(), np.abs(X[:, 3]).max()
    rms0, rms = np.sqrt(np.mean(X0[:, 3] ** 2)), np.sqrt(np.mean(X[:, 3] ** 2))
    force = np.abs(U.sum(axis=1)).max() / _weight(building)
    print(f"{ctrl.name}: storey-4 peak {peak:.4f} m vs {peak0:.4f} m uncontrolled ({1 - peak / peak0:.0%} less), "
          f"rms {rms:.4f} vs {rms0:.4f} m ({1 - rms / rms0:.0%} less), peak total force {force:.1%} of the weight")
    assert peak < 0.4 * peak0  # measured: LQR −73 %, H∞ −69 %, DOBC+LQR −73 %
    assert rms < 0.4 * rms0
    assert np.all(np.abs(X[:, :4]).max(axis=0) < np.abs(X0[:, :4]).max(axis=0))
    assert 0.10 < force < 0.20  # the documented tuning: ~15 % of the building's weight


# ------------------------------------------------------------------------------------------------ DOBC+LQR


def test_dobc_lqr_cancels_the_exosystem_disturbance(building, lqr, dobc):
    plant = ExactPlant(building, W=PAPER_W, V=PAPER_V)
    xi0 = np.ones(4)
    t, X_lqr, _ = plant.run(lqr, 8.0, quake=False, xi0=xi0)
    _, X_dob, U_dob = plant.run(dobc, 8.0, quake=False, xi0=xi0)
    m = t >= 3.0  # after the observer transient (slowest error pole −5.9/s)
    rms_lqr = np.sqrt(np.mean(X_lqr[m, 3] ** 2))
    rms_dob = np.sqrt(np.mean(X_dob[m, 3] ** 2))
    print(f"storey-4 rms over 3–8 s: LQR {rms_lqr:.3e} m, DOBC+LQR {rms_dob:.3e} m")
    assert rms_dob < 0.01 * rms_lqr  # measured ratio ≈ 1/375
    # ω̂0 converged to ω0 = V ξ(t): the compensation is the disturbance itself.
    omega0 = PAPER_V @ scipy.linalg.expm(PAPER_W * t[-1]) @ xi0
    diag = dobc.diagnostics()
    assert np.max(np.abs(diag["omega0_hat"] - omega0)) < 1e-3 * np.max(np.abs(omega0))
    np.testing.assert_allclose(diag["U"], diag["U_lqr"] - diag["omega0_hat"])
    np.testing.assert_allclose(diag["U"], U_dob[-1])
    np.testing.assert_allclose(PAPER_V @ diag["xi_hat"], diag["omega0_hat"])


def test_dobc_lqr_first_call_starts_the_observer(building):
    ctrl = DOBCLQRController(building, PAPER_L)
    with pytest.raises(ValueError, match="reset"):
        ctrl(0.0, np.zeros(4), np.zeros(4))
    ctrl.reset(DT)
    d, v = np.array([0.01, 0.0, 0.0, 0.0]), np.zeros(4)
    U0 = ctrl(0.0, d, v)
    np.testing.assert_allclose(U0, -ctrl.design.K[:, :4] @ d)  # ξ̂(0) = 0: pure LQR at the first sample
    ctrl(DT, d, v)
    assert np.any(ctrl.diagnostics()["omega0_hat"] != 0)  # the observer advanced
    ctrl.reset(DT)
    np.testing.assert_allclose(ctrl(0.0, d, v), U0)  # reset forgets everything
    # A design object with an ``L`` attribute is accepted like the bare matrix.
    same = DOBCLQRController(building, types.SimpleNamespace(L=PAPER_L))
    same.reset(DT)
    np.testing.assert_array_equal(same(0.0, d, v), U0)


def test_dobc_lqr_defaults_to_the_paper_observer_design(building):
    from dobc_mj.control.observer_design import paper_observer_design

    design = paper_observer_design()
    ctrl = DOBCLQRController(building)
    np.testing.assert_array_equal(ctrl.L, design.L)
    np.testing.assert_array_equal(ctrl.W, design.W)
    np.testing.assert_array_equal(ctrl.V, design.V)


def test_dobc_lqr_rejects_bad_input(building):
    with pytest.raises(ValueError, match="observer gain L must be 4x8"):
        DOBCLQRController(building, np.zeros((4, 4)))
    with pytest.raises(ValueError, match="V must be 4x4"):
        DOBCLQRController(building, PAPER_L, V=np.ones((3, 4)))
    ctrl = DOBCLQRController(building, PAPER_L)
    ctrl.reset(DT)
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        ctrl(0.0, np.zeros(3), np.zeros(4))
