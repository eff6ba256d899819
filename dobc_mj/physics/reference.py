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

__all__ = ["ExactDiscretisation", "ReferenceResult", "simulate_reference", "HystereticReference", "simulate_hysteretic_reference"]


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


# ------------------------------------------------------------------ hysteretic frames: an independent ODE solution
@dataclass(frozen=True)
class HystereticReference:
    """Uncontrolled response of a hysteretic frame from :func:`simulate_hysteretic_reference`.

    Attributes
    ----------
    t : (N,) s
    d, d_dot : (N, n) m, m/s — relative to the ground
    drift : (N, n) m
    storey_force : (N, n) N — spring force V_i of storey i (linear + hysteretic, no damper)
    state : (N, n) — hysteretic state per storey (Bouc–Wen z, bilinear plastic drift δ_p in m, 0 for linear)
    events : int — bilinear yield / unloading events located
    """

    t: np.ndarray
    d: np.ndarray
    d_dot: np.ndarray
    drift: np.ndarray
    storey_force: np.ndarray
    state: np.ndarray
    events: int


def simulate_hysteretic_reference(
    structure: Structure,
    record_t,
    record_acc,
    t_eval,
    *,
    rtol: float = 1e-10,
    atol_d: float = 1e-13,
) -> HystereticReference:
    """Uncontrolled response of a frame with hysteretic storeys, by scipy's ``solve_ivp`` (independent of MuJoCo).

    M d̈ + C ḋ + K_lin d + Σ_i b_i V_i^h = −Bω ẍg, with the hysteretic storey forces V_i^h of
    :mod:`dobc_mj.model.hysteresis` written as states: Bouc–Wen z (smooth, DOP853 straight through) and the
    bilinear plastic drift δ_p with *event location*: each bilinear storey is elastic (δ̇_p = 0) until
    |δ − δ_p| reaches δ_y, then plastic (δ̇_p = δ̇) until its drift rate changes sign. The record is linear
    between its samples, so integration restarts at each sample (the forcing is smooth inside a segment).

    Parameters
    ----------
    structure : Structure
        With ``hysteresis`` set (linear storeys allowed).
    record_t, record_acc : (M,) array_like, s and m/s²
        Ground acceleration samples (linear in between); the response starts at rest at ``record_t[0]``.
    t_eval : (N,) array_like, s
        Output times inside the record.
    rtol : float
        Relative tolerance (absolute tolerances follow the state's scale: ``atol_d`` m for displacements).
    """
    from scipy.integrate import solve_ivp

    n = structure.n
    tr = np.asarray(record_t, float)
    ar = np.asarray(record_acc, float)
    te = np.asarray(t_eval, float)
    hyst = structure.hysteresis or (None,) * n
    k = structure.storey_stiffness()
    M = structure.M
    Minv = np.linalg.inv(M)
    C = structure.C
    Bw = structure.B_omega[:, 0]
    # K of the linear parts: each hysteretic storey keeps only α k_i.
    k_lin = np.array([k[i] if h is None else h.hardening_ratio * k[i] for i, h in enumerate(hyst)])
    # b_i: the storey force V_i pushes floor i back and floor i−1 forward.
    Bst = np.zeros((n, n))
    for i in range(n):
        Bst[i, i] = 1.0
        if i > 0:
            Bst[i - 1, i] = -1.0
    K_lin = structure.K - Bst @ np.diag(k - k_lin) @ Bst.T
    bw = [i for i, h in enumerate(hyst) if h is not None and h.kind == "bouc-wen"]
    bl = [i for i, h in enumerate(hyst) if h is not None and h.kind == "bilinear"]
    dy = structure.yield_drift()
    amp = np.zeros(n)  # hysteretic force per unit state
    for i in bw:
        amp[i] = (1 - hyst[i].post_yield_ratio) * hyst[i].yield_force
    for i in bl:
        amp[i] = (1 - hyst[i].hardening_ratio) * k[i]
    prm = {i: (hyst[i].A, hyst[i].beta, hyst[i].gamma, hyst[i].n) for i in bw}

    def drift_of(x):
        return x - np.concatenate([[0.0], x[:-1]])

    kind = np.zeros(n, dtype=np.int64)  # 0 linear, 1 Bouc–Wen, 2 bilinear
    kind[bw] = 1
    kind[bl] = 2
    shape = np.zeros((n, 4))
    for i in bw:
        shape[i] = prm[i]
    mode = np.zeros(n, dtype=np.int64)  # bilinear storeys: 0 elastic, ±1 plastic in that direction
    MinvBw, MinvC, MinvK, MinvB = Minv @ Bw, Minv @ C, Minv @ K_lin, Minv @ Bst
    rhs_core = _hysteretic_rhs()

    def rhs(t, y, a0, slope, t0):
        return rhs_core(t, y, a0, slope, t0, MinvBw, MinvC, MinvK, MinvB, kind, amp, shape, dy, mode)

    def forces(y):
        """Hysteretic storey forces V^h (n,) from the state y = [d, ḋ, s]."""
        d, s = y[:n], y[2 * n :]
        V = np.zeros(n)
        if bw:
            V[bw] = amp[bw] * s[bw]
        if bl:
            V[bl] = amp[bl] * (drift_of(d)[bl] - s[bl])
        return V

    def make_events():
        evs = []
        for i in bl:
            if mode[i] == 0:
                for sgn in (1, -1):
                    def ev(t, y, *args, i=i, sgn=sgn):
                        return (y[i] - (y[i - 1] if i else 0.0) - y[2 * n + i]) - sgn * dy[i]
                    ev.terminal, ev.direction = True, sgn
                    evs.append((ev, i, sgn))
            else:
                def ev(t, y, *args, i=i):
                    return y[n + i] - (y[n + i - 1] if i else 0.0)
                ev.terminal, ev.direction = True, -mode[i]
                evs.append((ev, i, 0))
        return evs

    scale_v = max(1e-3, float(np.max(np.abs(ar)))) * 1e-2
    atol = np.concatenate([np.full(n, atol_d), np.full(n, atol_d * 10 + rtol * scale_v),
                           np.where(np.isin(np.arange(n), bw), 1e-12, atol_d)])
    y = np.zeros(3 * n)
    out = np.full((te.size, 3 * n), np.nan)
    nevents = 0
    j = 0  # next output index
    while j < te.size and te[j] <= tr[0]:
        out[j] = y
        j += 1
    for seg in range(tr.size - 1):
        if j >= te.size:
            break
        t0, t1 = tr[seg], tr[seg + 1]
        slope = (ar[seg + 1] - ar[seg]) / (t1 - t0)
        t = t0
        while t < t1:
            evs = make_events()
            sol = solve_ivp(rhs, (t, t1), y, method="DOP853", rtol=rtol, atol=atol, dense_output=True,
                            events=[e for e, _, _ in evs] or None, args=(ar[seg], slope, t0))
            if sol.status < 0:
                raise RuntimeError(f"the reference ODE failed at t = {t:.6f} s: {sol.message}")
            t_end = float(sol.t[-1])
            while j < te.size and te[j] <= t_end:
                out[j] = sol.sol(te[j])
                j += 1
            y = sol.y[:, -1].copy()
            if sol.status == 1:  # an event: switch that storey's mode and restart from the event state
                hit = next(q for q, arr in enumerate(sol.t_events) if arr.size)
                _, i, sgn = evs[hit]
                y = sol.y_events[hit][0].copy()
                if sgn != 0:
                    mode[i] = sgn
                    y[2 * n + i] = drift_of(y[:n])[i] - sgn * dy[i]
                else:
                    mode[i] = 0
                nevents += 1
                t_end = float(sol.t_events[hit][0])
            t = t_end
    out = out[: j]
    d, v, s = out[:, :n], out[:, n : 2 * n], out[:, 2 * n :]
    drift = d - np.hstack([np.zeros((d.shape[0], 1)), d[:, :-1]])
    V = drift * k_lin + np.array([forces(row) for row in out]) if out.size else np.zeros((0, n))
    return HystereticReference(te[: j], d, v, drift, V, s, nevents)


def _hysteretic_rhs_py(t, y, a0, slope, t0, MinvBw, MinvC, MinvK, MinvB, kind, amp, shape, dy, mode):
    """ẏ of the hysteretic frame, y = [d, ḋ, s] (see :func:`simulate_hysteretic_reference`)."""
    n = kind.size
    ag = a0 + slope * (t - t0)
    out = np.empty(3 * n)
    V = np.empty(n)
    prev_d = 0.0
    prev_v = 0.0
    for i in range(n):
        di = y[i]
        vi = y[n + i]
        delta = di - prev_d
        dv = vi - prev_v
        prev_d = di
        prev_v = vi
        s = y[2 * n + i]
        rate = 0.0
        if kind[i] == 1:
            V[i] = amp[i] * s
            z = s
            az = abs(z)
            rate = (shape[i, 0] * dv - shape[i, 1] * abs(dv) * az ** (shape[i, 3] - 1.0) * z
                    - shape[i, 2] * dv * az ** shape[i, 3]) / dy[i]
        elif kind[i] == 2:
            V[i] = amp[i] * (delta - s)
            if mode[i] != 0:
                rate = dv
        else:
            V[i] = 0.0
        out[i] = vi
        out[2 * n + i] = rate
    for i in range(n):
        acc = -MinvBw[i] * ag
        for j in range(n):
            acc -= MinvC[i, j] * y[n + j] + MinvK[i, j] * y[j] + MinvB[i, j] * V[j]
        out[n + i] = acc
    return out


def _hysteretic_rhs():
    """The right-hand side, numba-compiled when numba is available (same arithmetic either way)."""
    fn = _RHS.get("fn")
    if fn is None:
        try:
            import numba

            fn = numba.njit(cache=True)(_hysteretic_rhs_py)
        except ImportError:  # pragma: no cover - numba is a dependency; the Python version is the fallback
            fn = _hysteretic_rhs_py
        _RHS["fn"] = fn
    return fn


_RHS: dict = {}
