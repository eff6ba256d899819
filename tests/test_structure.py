import numpy as np
import pytest

from dobc_mj.model.structure import Structure, shear_building


def test_paper_matrices_are_the_printed_ones(paper):
    M = np.diag([2.1, 2.1, 1.05, 1.05]) * 1e6
    K = np.array([[1.4, -0.7, 0, 0], [-0.7, 1.05, -0.35, 0], [0, -0.35, 0.7, -0.35], [0, 0, -0.35, 0.35]]) * 1e9
    # C[3,4] printed -1.57 is -1.575 (symmetry); C[4,4] = 3.15 needs a damper from storey 4 to the ground.
    C = np.array([[3.15, -1.575, 0, 0], [-1.575, 3.15, -1.575, 0], [0, -1.575, 3.15, -1.575], [0, 0, -1.575, 3.15]]) * 1e6
    np.testing.assert_allclose(paper.M, M, rtol=1e-15)
    np.testing.assert_allclose(paper.K, K, rtol=1e-14)
    np.testing.assert_allclose(paper.C, C, rtol=1e-14)
    np.testing.assert_allclose(paper.B_omega[:, 0], np.diag(M))


def test_paper_natural_frequencies(paper):
    f = paper.modal().frequencies
    np.testing.assert_allclose(f, [1.1850, 2.5979, 4.5022, 5.1439], atol=5e-5)


def test_modes_are_mass_normalised_and_diagonalise_k(paper):
    m = paper.modal()
    phi = m.shapes
    np.testing.assert_allclose(phi.T @ paper.M @ phi, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(phi.T @ paper.K @ phi, np.diag(m.omega**2), rtol=1e-9, atol=1e-6)
    assert np.all((m.damping_ratios > 0.04) & (m.damping_ratios < 0.07))


def test_state_space_is_eq3(paper):
    A, B = paper.state_space()
    Minv = np.linalg.inv(paper.M)
    x = np.arange(8.0)
    U = np.array([1.0, -2.0, 3.0, 0.5]) * 1e6
    d, v = x[:4], x[4:]
    xdot = A @ x + B @ U
    np.testing.assert_allclose(xdot[:4], v)
    np.testing.assert_allclose(xdot[4:], Minv @ (U - paper.C @ v - paper.K @ d))
    # Controllability of (A, B), Assumption A2.
    ctrb = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(8)])
    assert np.linalg.matrix_rank(ctrb) == 8


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(M=np.eye(2), C=np.eye(3), K=np.eye(2)), "C must be 2x2"),
        (dict(M=np.ones((2, 3)), C=np.eye(2), K=np.eye(2)), "M must be a square"),
        (dict(M=[[1, 0.1], [0, 1]], C=np.eye(2), K=np.eye(2)), "M must be symmetric"),
        (dict(M=np.diag([1.0, -1.0]), C=np.eye(2), K=np.eye(2)), "M must be positive definite"),
        (dict(M=np.eye(2), C=np.eye(2), K=np.diag([1.0, -1.0])), "K must be positive semi-definite"),
        (dict(M=np.eye(2), C=[[1, np.nan], [np.nan, 1]], K=np.eye(2)), "C has a non-finite entry"),
        (dict(M=np.eye(2), C=np.eye(2), K=np.eye(2), heights=[3.0, -1.0]), "heights"),
        (dict(M=np.eye(2), C=np.eye(2), K=np.eye(2), B_omega=np.ones(3)), "B_omega must have 2 rows"),
    ],
)
def test_bad_matrices_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Structure(**kwargs)


def test_structure_is_immutable(paper):
    with pytest.raises(ValueError):
        paper.M[0, 0] = 1.0


def test_perturbations(paper):
    for which, (fm, fk) in {"MCK": (1.5, 1.5), "KC": (1.0, 1.5), "M": (1.5, 1.0)}.items():
        p = paper.perturbed(0.5, which)
        np.testing.assert_allclose(p.M, fm * paper.M)
        np.testing.assert_allclose(p.K, fk * paper.K)
        np.testing.assert_allclose(p.C, fk * paper.C)
        np.testing.assert_allclose(p.B_omega, fm * paper.B_omega)
    with pytest.raises(ValueError, match="one of"):
        paper.perturbed(0.1, "X")


def test_spring_network_rejects_unrealisable():
    K = np.array([[2.0, 0.5], [0.5, 2.0]])
    s = Structure(np.eye(2), np.zeros((2, 2)), K)
    with pytest.raises(ValueError, match=r"K\[0,1\] = 0.5 > 0"):
        s.spring_network("K")
    K = np.array([[1.0, -2.0], [-2.0, 5.0]])
    s = Structure(np.eye(2), np.zeros((2, 2)), K)
    with pytest.raises(ValueError, match="row 0 of K sums to -1"):
        s.spring_network("K")


def test_shear_building_helper_matches_paper(paper):
    s = shear_building([2.1e6, 2.1e6, 1.05e6, 1.05e6], [0.7e9, 0.7e9, 0.35e9, 0.35e9], [1.575e6] * 4,
                       ground_dampers=[0, 0, 0, 1.575e6])
    np.testing.assert_allclose(s.K, paper.K)
    np.testing.assert_allclose(s.C, paper.C)
