"""Exact solution of the linear model (3): the reference every MuJoCo run is compared against (numpy only).

The state z = [x; ξ] (x = [d; ḋ], ξ the exosystem state) obeys

    ż = F z + G_U U + G_ω ω1,   F = [[A, B V], [0, W]],  G_U = [B; 0],  G_ω = [B Bω; 0]

and is advanced over each step h *exactly* (matrix exponential) for a control U held constant over the step
(zero-order hold, as the plant really holds it) and an excitation ω1 that is linear between the grid points
(first-order hold — exact for a piecewise-linear record sampled on a grid containing its samples).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from dobc_mj.control.base import Controller
from dobc_mj.model.disturbance import Exosystem
from dobc_mj.model.structure import Structure

__all__ = ["ExactDiscretisation", "ReferenceResult", "simulate_reference"]


@dataclass(frozen=True)
class ExactDiscretisation:
    """z_{k+1} = Φ z_k + Γ_U U_k + Γ0 ω1_k + Γ1 ω1_{k+1}, exact for ZOH U and FOH ω1 over a step h.

    Parameters
    ----------
    structure : Structure
    h : float, s
    exosystem : Exosystem, optional
        Adds ξ to the state (ω0 = V ξ); without it z = x.
    """

    Phi: np.ndarray
    Gamma_U: np.ndarray
    Gamma0: np.ndarray
    Gamma1: np.ndarray
    h: float
    n: int
    q: int

    @classmethod
    def build(cls, structure: Structure, h: float, exosystem: Exosystem | None = None) -> "ExactDiscretisation":
        A, B = structure.state_space()
        n = structure.n
        Bw = B @ structure.B_omega  # (2n, p)
        p = Bw.shape[1]
        q = 0 if exosystem is None else exosystem.W.shape[0]
        nz = 2 * n + q
        F = np.zeros((nz, nz))
        F[: 2 * n, : 2 * n] = A
        if q:
            F[: 2 * n, 2 * n :] = B @ exosystem.V
            F[2 * n :, 2 * n :] = exosystem.W
        GU = np.zeros((nz, n))
        GU[: 2 * n] = B
        Gw = np.zeros((nz, p))
        Gw[: 2 * n] = Bw
        # Van Loan: exp([[F, G_U, G_ω, 0], [0, 0, 0, 0], [0, 0, 0, I/h], [0, 0, 0, 0]] h)
        size = nz + n + 2 * p
        big = np.zeros((size, size))
        big[:nz, :nz] = F
        big[:nz, nz : nz + n] = GU
        big[:nz, nz + n : nz + n + p] = Gw
        big[nz + n : nz + n + p, nz + n + p :] = np.eye(p) / h
        E = scipy.linalg.expm(big * h)
        Phi = E[:nz, :nz]
        Gamma_U = E[:nz, nz : nz + n]
        G_int = E[:nz, nz + n : nz + n + p]  # ∫ e^{F s} ds G_ω
        G_ramp = E[:nz, nz + n + p :]  # ∫ e^{F(h-s)} (s/h) ds G_ω
        Gamma1 = G_ramp
        Gamma0 = G_int - G_ramp
        return cls(Phi, Gamma_U, Gamma0, Gamma1, float(h), n, q)

    def step(self, z, U, w_now, w_next) -> np.ndarray:
        return self.Phi @ z + self.Gamma_U @ U + self.Gamma0 @ np.atleast_1d(w_now) + self.Gamma1 @ np.atleast_1d(w_next)


@dataclass(frozen=True)
class ReferenceResult:
    """Exact trajectory on the grid t (N,).

    Attributes
    ----------
    t : (N,) s
    d, d_dot : (N, n) m, m/s — relative to the ground
    d_ddot : (N, n) m/s² — relative acceleration just after t_k (U_k applied)
    U : (N, n) N — control held over [t_k, t_k+1)
    omega0 : (N, n) N
    xi : (N, q)
    """

    t: np.ndarray
    d: np.ndarray
    d_dot: np.ndarray
    d_ddot: np.ndarray
    U: np.ndarray
    omega0: np.ndarray
    xi: np.ndarray


def simulate_reference(
    structure: Structure,
    omega1,
    h: float,
    *,
    controller: Controller | None = None,
    exosystem: Exosystem | None = None,
    x0=None,
) -> ReferenceResult:
    """Exact response of eq. (3) on a uniform grid.

    Parameters
    ----------
    structure : Structure
        The plant (may differ from the controller's nominal model).
    omega1 : (N,) or (N, p) array_like
        ω1 at t_k = k h (for an earthquake, −ẍg(t_k) in m/s²); linear between samples.
    h : float, s
        Grid step = control period (the controller is called at every grid point).
    controller : Controller, optional
        Called as ``controller(t_k, d_k, ḋ_k)``; its output is held over the step. None: U = 0.
    exosystem : Exosystem, optional
        ω0 = V ξ, ξ̇ = W ξ, ξ(0) from the exosystem. None: ω0 = 0.
    x0 : (2n,) array_like, optional
        Initial [d; ḋ]; default zero.
    """
    n = structure.n
    w = np.asarray(omega1, float)
    if w.ndim == 1:
        w = w[:, None]
    N = w.shape[0]
    disc = ExactDiscretisation.build(structure, h, exosystem)
    q = disc.q
    z = np.zeros(2 * n + q)
    if x0 is not None:
        z[: 2 * n] = np.asarray(x0, float)
    if q:
        z[2 * n :] = exosystem.xi0
    if controller is not None:
        controller.reset(h)
    A, B = structure.state_space()
    BBw = B @ structure.B_omega
    BV = B @ exosystem.V if q else None
    Z = np.empty((N, z.size))
    U_all = np.zeros((N, n))
    acc = np.empty((N, n))
    U = np.zeros(n)
    for k in range(N):
        Z[k] = z
        if controller is not None:
            U = np.asarray(controller(k * h, z[:n].copy(), z[n : 2 * n].copy()), float)
            U_all[k] = U
        xdot = A @ z[: 2 * n] + B @ U + BBw @ w[k]
        if q:
            xdot = xdot + BV @ z[2 * n :]
        acc[k] = xdot[n:]
        if k + 1 < N:
            z = disc.step(z, U, w[k], w[k + 1])
    xi = Z[:, 2 * n :]
    omega0 = xi @ exosystem.V.T if q else np.zeros((N, n))
    t = np.arange(N) * h
    return ReferenceResult(t, Z[:, :n], Z[:, n : 2 * n], acc, U_all, omega0, xi)
