"""Linear-systems tools shared by the designs (numpy only)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["hinf_norm"]


def hinf_norm(A, B, C, *, rtol: float = 1e-9) -> tuple[float, float]:
    """H∞ norm of G(s) = C (sI − A)⁻¹ B (D = 0) and the frequency where it peaks.

    Two-step Hamiltonian method (Boyd–Balakrishnan / Bruinsma–Steinbuch): γ > ‖G‖∞ iff the Hamiltonian
    [[A, B Bᵀ/γ²], [−Cᵀ C, −Aᵀ]] has no eigenvalue on the imaginary axis; the lower bound is raised to the
    largest σ_max(G(jω)) at the midpoints of the imaginary eigenvalues until it stops growing.

    Returns
    -------
    norm : float
        ``inf`` when A is not Hurwitz.
    frequency : float, rad/s
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    C = np.asarray(C, float)
    if B.ndim == 1:
        B = B[:, None]
    n = A.shape[0]
    ev = np.linalg.eigvals(A)
    if np.max(ev.real) >= 0:
        return math.inf, math.nan
    if not np.any(B) or not np.any(C):
        return 0.0, 0.0
    I = np.eye(n)

    def sigma(w: float) -> float:
        return float(np.linalg.norm(C @ np.linalg.solve(1j * w * I - A, B), 2))

    cand = np.concatenate([[0.0], np.abs(ev.imag), np.abs(ev)])
    vals = [sigma(w) for w in cand]
    k = int(np.argmax(vals))
    glow, wpk = vals[k], float(cand[k])
    for _ in range(200):
        g = (1 + 2 * rtol) * glow
        Bs = B / g
        H = np.block([[A, Bs @ Bs.T], [-C.T @ C, -A.T]])
        eh = np.linalg.eigvals(H)
        tol = 1e-8 * max(1.0, np.linalg.norm(H, 1))
        w = np.sort(eh.imag[(np.abs(eh.real) <= tol) & (eh.imag >= 0)])
        if w.size == 0:
            break
        mids = np.concatenate([w, (w[:-1] + w[1:]) / 2]) if w.size > 1 else w
        vals = [sigma(x) for x in mids]
        k = int(np.argmax(vals))
        if vals[k] <= glow * (1 + rtol):
            break
        glow, wpk = vals[k], float(mids[k])
    return glow, wpk
