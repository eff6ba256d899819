"""The exosystem's ξ(t): the block recurrence on a uniform grid equals exp(W t) ξ(0) sample by sample."""

import numpy as np
import scipy.linalg

from dobc_mj.model.disturbance import paper_exosystem


def test_xi_on_a_uniform_grid_equals_the_matrix_exponential():
    exo = paper_exosystem(np.array([1.0, -0.5, 2.0, 0.3]))
    t = (np.arange(5000) + 0.5) * 1e-3  # the simulation's mid-step grid, many blocks long
    xi = exo.xi(t)
    pick = [0, 1, 127, 128, 129, 2500, 4999]
    want = np.stack([scipy.linalg.expm(exo.W * t[k]) @ exo.xi0 for k in pick])
    np.testing.assert_allclose(xi[pick], want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    np.testing.assert_allclose(exo.omega0(t)[pick], want @ exo.V.T, rtol=1e-12, atol=1e-6)
    again = exo.xi(t)  # served from the per-process cache: equal, and a copy the caller may change
    np.testing.assert_array_equal(again, xi)
    again[:] = 0
    np.testing.assert_array_equal(exo.xi(t), xi)


def test_xi_on_scalar_and_irregular_times():
    exo = paper_exosystem()
    t = np.array([0.0, 0.013, 0.5, 2.0])
    want = np.stack([scipy.linalg.expm(exo.W * tk) @ exo.xi0 for tk in t])
    np.testing.assert_allclose(exo.xi(t), want, rtol=1e-13)
    np.testing.assert_allclose(exo.xi(0.5), want[2], rtol=1e-13)
    assert exo.xi(np.zeros((0,))).shape == (0, 4)
