"""The tests' exact oracle: the linear plant (3) with the exosystem, discretised exactly over one step.

Independent of the product's :mod:`dobc_mj.physics.reference` (its own matrix exponential, written here once):
z = [x; ξ] with ż = [[A, BV], [0, W]] z + [B; 0] U + [B Bω; 0] ω1, U held over the step (zero-order hold)
and ω1 linear over it (first-order hold), so that

    z_{k+1} = Φ z_k + Γ_U U_k + Γ0 ω1_k + Γ1 ω1_{k+1}.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg


def exact_step(structure, h: float, W=None, V=None):
    """(Φ, Γ_U, Γ0, Γ1) of the plant (with the exosystem ``W``, ``V`` when given) over a step of ``h`` s."""
    A, B = structure.state_space()
    n = structure.n
    q = 0 if W is None else np.shape(W)[0]
    nz = 2 * n + q
    Z = np.zeros((nz + n + 2, nz + n + 2))
    Z[: 2 * n, : 2 * n] = A
    if q:
        Z[: 2 * n, 2 * n : nz] = B @ V
        Z[2 * n : nz, 2 * n : nz] = W
    Z[: 2 * n, nz : nz + n] = B
    Z[: 2 * n, nz + n] = (B @ structure.B_omega)[:, 0]
    Z[nz + n, nz + n + 1] = 1.0 / h
    E = scipy.linalg.expm(Z * h)
    G1 = E[:nz, nz + n + 1]
    return E[:nz, :nz], E[:nz, nz : nz + n], E[:nz, nz + n] - G1, G1
