"""Theorem 1 (LMIs (9)–(11)): our design and the paper's preset, certified a posteriori."""

from __future__ import annotations

import dataclasses
import json

import control
import numpy as np

from dobc_mj.cli import build_parser
import pytest
import scipy.linalg

from dobc_mj.model.disturbance import PAPER_V, PAPER_W
from dobc_mj.control.observer_design import (
    INTERPRETATIONS,
    PAPER_L,
    PAPER_P,
    CertificateError,
    InfeasibleDesignError,
    SolverUnavailableError,
    ThetaError,
    UnobservableError,
    check_observable,
    compare_designs,
    design_observer_gain,
    hinf_norm,
    paper_observer_design,
    verify_observer,
)
from dobc_mj.model.structure import paper_building

STRUCT = paper_building()
A, B = STRUCT.state_space()
BW = STRUCT.B_omega
THETA = np.array([8.0, 10.0, 8.0, 6.0])
V_UNOBS = np.diag([8.0, 2.0, 3.0, 0.0]) * 1e4  # ξ4 (mode −6 of W) never reaches a storey


@pytest.fixture(scope="module")
def ours():
    return design_observer_gain()


@pytest.fixture(scope="module")
def paper():
    return paper_observer_design()


def lmi_matrices(L, P, lam, Theta=THETA):
    """(10) and (11) (symmetric part of Θ P) built from scratch with T = P L."""
    T = P @ L
    Ups = P @ PAPER_W + PAPER_W.T @ P + T @ B @ PAPER_V + PAPER_V.T @ B.T @ T.T
    TB = T @ B @ BW
    M10 = np.block([[Ups + np.eye(4), TB], [TB.T, -(lam**2) * np.eye(1)]])
    D = np.diag(Theta)
    M11 = Ups + (D @ P + P @ D) / 2
    return M10, M11


def check_certificate_independently(design):
    L, P, lam = design.L, design.P, design.lam
    np.testing.assert_allclose(P, P.T, rtol=0, atol=1e-12 * np.abs(P).max())
    assert np.linalg.eigvalsh(P)[0] > 0
    M10, M11 = lmi_matrices(L, P, lam, design.Theta)
    assert np.linalg.eigvalsh((M10 + M10.T) / 2)[-1] < 0
    if design.interpretation == "sym":
        assert np.linalg.eigvalsh((M11 + M11.T) / 2)[-1] < 0
    F = PAPER_W + L @ B @ PAPER_V
    poles = np.linalg.eigvals(F)
    assert poles.real.max() < design.certificate.region_abscissa < 0
    # H∞ norm of e_ξ/ω1 by a dense frequency sweep: a lower bound, below λ and matching the certificate.
    w = np.concatenate([[0.0], np.logspace(-3, 3, 4000)])
    Be = L @ B @ BW
    sweep = max(np.linalg.norm(np.linalg.solve(1j * wk * np.eye(4) - F, Be)) for wk in w)
    assert sweep <= design.certificate.hinf * (1 + 1e-9)
    assert sweep >= design.certificate.hinf * (1 - 1e-3)
    assert design.certificate.hinf < lam


# -------------------------------------------------------------------------------------- our design
def test_our_design_is_certified_a_posteriori(ours):
    assert ours.solver == "CLARABEL" and ours.status == "optimal"
    assert ours.certificate.holds, ours.certificate.failures
    np.testing.assert_allclose(ours.L, np.linalg.solve(ours.P, ours.T), rtol=1e-10, atol=1e-9)
    np.testing.assert_array_equal(ours.L[:, :4], 0.0)  # acts on velocities only, like the paper's L
    check_certificate_independently(ours)


def test_lambda_is_limited_by_the_margin_and_reported(ours):
    """L B Bω can be zeroed, so min λ sits at √margin; the real H∞ norm is far below it."""
    assert ours.lam_at_margin
    assert ours.lam == pytest.approx(np.sqrt(ours.margins.lmi10), rel=1e-2)
    assert ours.certificate.hinf < 1e-2 * ours.lam
    assert any("floor" in n for n in ours.notes)
    wider = design_observer_gain(margin=1e-4)
    assert wider.lam_at_margin and wider.lam == pytest.approx(1e-2, rel=1e-2)
    assert wider.certificate.holds


@pytest.mark.parametrize("interpretation", INTERPRETATIONS)
def test_each_interpretation_gives_its_documented_region(interpretation):
    d = design_observer_gain(interpretation=interpretation)
    assert d.certificate.holds, d.certificate.failures
    max_re = d.poles.real.max()
    if interpretation == "scalar_min":
        assert d.certificate.region_abscissa == pytest.approx(-THETA.min() / 2)
    elif interpretation == "scalar_max":
        assert d.certificate.region_abscissa == pytest.approx(-THETA.max() / 2)
    else:
        # −½ λ_min((ΘP+PΘ)/2, P), recomputed here.
        Dm = np.diag(THETA)
        R = (Dm @ d.P + d.P @ Dm) / 2
        assert d.certificate.region_abscissa == pytest.approx(-0.5 * scipy.linalg.eigh(R, d.P, eigvals_only=True)[0])
        assert d.certificate.region_abscissa >= -THETA.min() / 2 - 1e-12  # never better than scalar_min
    assert max_re < d.certificate.region_abscissa


def test_theta_as_diagonal_matrix_equals_vector():
    a = design_observer_gain(Theta=THETA)
    b = design_observer_gain(Theta=np.diag(THETA))
    np.testing.assert_allclose(a.L, b.L, rtol=1e-9)


def test_design_is_frozen_data(ours):
    with pytest.raises(dataclasses.FrozenInstanceError):
        ours.lam = 1.0
    with pytest.raises(ValueError):
        ours.L[0, 0] = 1.0


# ------------------------------------------------------------------------------------ paper preset
def test_paper_preset_matches_the_printed_numbers(paper):
    np.testing.assert_array_equal(paper.L, PAPER_L)
    np.testing.assert_array_equal(paper.P, PAPER_P)
    assert paper.L.shape == (4, 8) and not np.any(paper.L[:, :4])
    poles = np.sort_complex(paper.poles)
    expected = np.sort_complex(np.array([-9.41 + 6.86j, -9.41 - 6.86j, -7.94, -5.90]))
    np.testing.assert_allclose(poles, expected, atol=0.01)
    assert paper.certificate.LBBw_norm < 2e-4  # rows of L's right block sum to ±1e-4 (printed rounding)


def test_paper_preset_is_certified_under_every_interpretation(paper):
    assert paper.certificate.holds, paper.certificate.failures
    check_certificate_independently(paper)
    for it, max_eig in paper.certificate.lmi11_by_interpretation:
        assert max_eig < 0, it
    for it in INTERPRETATIONS:
        assert verify_observer(paper, interpretation=it).holds
    # λ is not printed: it is the smallest λ of (10) for the printed (P, L), rounded up.
    assert paper.certificate.lam_lmi < paper.lam < 1.01 * paper.certificate.lam_lmi
    assert not verify_observer(paper, lam=0.99 * paper.certificate.lam_lmi).holds


def test_verify_bare_L_P_equals_verify_design(paper):
    c1 = verify_observer(paper)
    c2 = verify_observer(PAPER_L, PAPER_P, lam=paper.lam)
    assert c1.holds and c2.holds
    np.testing.assert_allclose(c1.poles, c2.poles)
    assert c1.hinf == pytest.approx(c2.hinf)
    with pytest.raises(TypeError):
        verify_observer(PAPER_L)


def test_verify_reports_failures():
    """An unstable gain and a P that is not a Lyapunov matrix are rejected, with reasons."""
    c = verify_observer(np.zeros((4, 8)), np.eye(4), lam=1.0)  # W has poles ±5.48j: not Hurwitz
    assert not c.holds and c.hinf == np.inf
    assert any("(11)" in f for f in c.failures)
    bad_P = np.diag([1.0, 1.0, 1.0, -1.0])
    c = verify_observer(PAPER_L, bad_P, lam=1.0)
    assert not c.holds and any("positive definite" in f for f in c.failures)


def test_compare_designs(ours, paper):
    cmp_ = compare_designs(ours, paper)
    labels = [r[0] for r in cmp_.rows]
    for needed in ("lam (design)", "H-inf norm w1->e_xi", "poles W+LBV", "||L B Bw||"):
        assert needed in labels
    table = cmp_.table()
    assert "margin floor" in table and "-5.9" in table and "-9.4+6.9j" in table
    assert json.dumps(cmp_.to_dict())


# ------------------------------------------------------------------------------------ H∞ numerics
def test_hinf_norm_against_sweep_and_python_control():
    """A gain not decoupled from ω1 (norm O(1..10)) with a resonant peak: three methods agree."""
    rng = np.random.default_rng(3)
    F = np.array([[-0.3, 4.0, 0, 0], [-4.0, -0.3, 0, 0], [0, 0, -2.0, 1.0], [0, 0, 0, -5.0]])
    Bm = rng.normal(size=(4, 1))
    gamma, w_peak = hinf_norm(F, Bm, np.eye(4))
    w = np.linspace(0, 20, 200_001)
    sweep = np.array([np.linalg.norm(np.linalg.solve(1j * wk * np.eye(4) - F, Bm)) for wk in w[::50]])
    assert sweep.max() <= gamma * (1 + 1e-9)
    assert gamma == pytest.approx(sweep.max(), rel=1e-3)
    assert w_peak == pytest.approx(4.0, abs=0.2)
    # python-control 0.10.2's scipy method needs a square D (it sizes I by len(D)): pad with zero inputs.
    B_sq = np.hstack([Bm, np.zeros((4, 3))])
    ct = control.system_norm(control.ss(F, B_sq, np.eye(4), np.zeros((4, 4))), p="inf", method="scipy", tol=1e-10)
    assert gamma == pytest.approx(ct, rel=1e-6)
    assert hinf_norm(np.diag([1.0, -1, -1, -1]), Bm, np.eye(4))[0] == np.inf  # not Hurwitz


# ------------------------------------------------------------------------------------- bad input
def test_unobservable_pair_raises():
    C = B @ V_UNOBS
    with pytest.raises(UnobservableError, match="mode s = -6"):
        check_observable(PAPER_W, C)
    with pytest.raises(ValueError, match="not observable"):  # a ValueError subclass
        design_observer_gain(V=V_UNOBS)
    check_observable(PAPER_W, B @ PAPER_V)  # Assumption A2 holds for the paper


def test_infeasible_region_raises():
    """With the mode −6 unobservable, Re s < −θ/2 = −7 is impossible; −5.5 is fine."""
    with pytest.raises(InfeasibleDesignError, match="infeasible"):
        design_observer_gain(V=V_UNOBS, Theta=[14.0] * 4, interpretation="scalar_min", require_observable=False)
    with pytest.raises(RuntimeError):
        design_observer_gain(V=V_UNOBS, Theta=[14.0] * 4, interpretation="scalar_min", require_observable=False)
    d = design_observer_gain(V=V_UNOBS, Theta=[11.0] * 4, interpretation="scalar_min", require_observable=False)
    assert d.certificate.holds and np.min(np.abs(d.poles + 6.0)) < 1e-6


@pytest.mark.parametrize("theta", [[8, 10, -1, 6], [0, 10, 8, 6], [8, 10, 8], [np.inf, 1, 1, 1], np.ones((4, 4))])
def test_bad_theta_raises(theta):
    with pytest.raises(ThetaError):
        design_observer_gain(Theta=theta)


def test_missing_solver_and_bad_options_raise():
    with pytest.raises(SolverUnavailableError, match="not installed"):
        design_observer_gain(solver="NO_SUCH_SOLVER")
    with pytest.raises(ValueError, match="interpretation"):
        design_observer_gain(interpretation="per_pole")
    with pytest.raises(ValueError, match="margin"):
        design_observer_gain(margin=0.0)
    assert issubclass(CertificateError, RuntimeError)


# ---------------------------------------------------------------------------------------------- CLI
def _cli(argv):
    args = build_parser().parse_args(argv)
    return args.func(args)


def test_cli_prints_design_verification_and_comparison(tmp_path, capsys):
    out = tmp_path / "obs.json"
    assert _cli(["design-observer", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "certificate holds  : True" in text and "paper's printed P, L" in text and "H-inf norm" in text
    data = json.loads(out.read_text())
    assert data["ours"]["certificate"]["holds"] and data["paper"]["certificate"]["holds"]
    L = np.array(data["ours"]["L"])
    assert L.shape == (4, 8)
    assert data["comparison"]["names"][1].startswith("paper")


def test_cli_reports_bad_theta(capsys):
    from dobc_mj.cli import main

    assert main(["design-observer", "--theta", "8,10,0,6"]) == 2  # a bad argument, not a failed certificate
    assert "positive" in capsys.readouterr().err
    assert main(["design-observer", "--theta", "8,x"]) == 2
