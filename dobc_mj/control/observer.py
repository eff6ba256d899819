"""Reduced-order disturbance observer of eqs. (6)–(7), sampled every control period (numpy/scipy only).

    ω̂0 = V ξ̂,   ξ̂ = ν − L x                                                        (6)
    ν̇ = (W + L B V)(ν − L x) + L (A x + B U)                                          (7)

For the plant (3) and the exosystem ξ̇ = W ξ the error e_ξ = ξ − ξ̂ obeys (8),
ė_ξ = (W + L B V) e_ξ + L B Bω ω1, whatever x and U are.

Discretisation
--------------
With F = W + L B V, eq. (7) is the linear ODE ν̇ = F ν + G_x x + L B U with G_x = L A − F L. Over one control
period h = t_{k+1} − t_k the observer knows x_k, x_{k+1} and the force U_k that the plant *held* (zero-order
hold). The variation-of-constants formula

    ν_{k+1} = e^{F h} ν_k + ∫_0^h e^{F (h−s)} (G_x x(t_k + s) + L B U_k) ds

is exact in U; the only approximation is the shape of x between the two samples:

* ``hold="foh"``: x is linear between x_k and x_{k+1} (first-order hold). The observer then sees x
  perturbed by about −h²ẍ/12, and G_x is large for a stiff building (|L M⁻¹ K| ~ 3e5 1/s² here): with the
  paper's L at h = 1 ms this leaves an error |e_ξ| ~ 1e-4 without ω1 (ξ ~ 1, U ~ 2e5 N) and ~4e-3 under
  El Centro (|ω̂0 error| ~ 300 N), about 100× the H∞ prediction of (8). Error ∝ h².
* ``hold="hermite"`` (default): d is the cubic Hermite interpolant of (d_k, ḋ_k, d_{k+1}, ḋ_{k+1}) and ḋ
  its derivative, i.e. the measured velocity is used as the slope of d (x = [d; ḋ] is required). Same
  cost; the error drops to ~1e-9 without ω1 and ~2e-5 under El Centro (|ω̂0 error| ~ 1 N), within the
  H∞ bound ‖G‖∞‖ω1‖₂ of (8).

In both cases x(t_k + s) is a polynomial in s whose coefficients are linear in (x_k, x_{k+1}), so the
integrals are computed exactly once, with one matrix exponential of an augmented (integrator-chain)
matrix. The state is then advanced in ξ̂ coordinates (ν = ξ̂ + L x; same result, no cancellation)::

    ξ̂_{k+1} = Φ ξ̂_k + H_k x_k + H_{k+1} x_{k+1} + Γ_U U_k        (one 4×24 matvec per step)
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

__all__ = ["DisturbanceObserver", "observer_error_matrices", "HOLDS"]

HOLDS = ("hermite", "foh")


def _matrix(name: str, value, shape: tuple[int | None, int | None]) -> np.ndarray:
    a = np.array(value, dtype=float)
    if a.ndim == 1 and shape[1] == 1:
        a = a[:, None]
    if a.ndim != 2 or any(s is not None and s != a_s for s, a_s in zip(shape, a.shape)):
        want = "x".join("?" if s is None else str(s) for s in shape)
        raise ValueError(f"{name} must have shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise ValueError(f"{name} has a non-finite entry at {bad}")
    return a


def observer_error_matrices(W, B, V, L, B_omega) -> tuple[np.ndarray, np.ndarray]:
    """The error system (8): ``F = W + L B V`` (q, q) and ``B_e = L B Bω`` (q, p)."""
    W = np.asarray(W, float)
    L = np.asarray(L, float)
    B = np.asarray(B, float)
    Bw = np.asarray(B_omega, float)
    if Bw.ndim == 1:
        Bw = Bw[:, None]
    return W + L @ B @ np.asarray(V, float), L @ B @ Bw


class DisturbanceObserver:
    """The reduced-order observer (6)–(7), advanced exactly between control samples.

    Parameters
    ----------
    A : (2n, 2n) array_like, 1/s and 1/s²
        State matrix of eq. (3), x = [d; ḋ].
    B : (2n, n) array_like, 1/kg
        Input matrix of eq. (3).
    W : (q, q) array_like, 1/s
        Exosystem matrix, ξ̇ = W ξ.
    V : (n, q) array_like, N
        ω0 = V ξ.
    L : (q, 2n) array_like
        Observer gain (Theorem 1: L = P⁻¹ T).
    dt : float, s
        Control period h (time between two calls of :meth:`update`).
    hold : {"hermite", "foh"}
        Shape assumed for x between samples (see the module docstring). Default ``"hermite"`` (needs
        x = [d; ḋ]); ``"foh"`` is the plain first-order hold on x.

    Notes
    -----
    Usage per control period: at t_k the controller reads :attr:`omega0_hat` (ω̂0(t_k)), computes U_k,
    the plant holds U_k until t_{k+1}, then ``update(x_{k+1}, U_k)``. Call :meth:`reset` first.

    Examples
    --------
    >>> obs = DisturbanceObserver(A, B, W, V, L, dt=1e-3)      # doctest: +SKIP
    >>> obs.reset(x0)                                           # ξ̂(0) = 0
    >>> w0_hat = obs.update(x1, U0)                             # ω̂0(t_1), N
    """

    def __init__(self, A, B, W, V, L, dt: float, *, hold: str = "hermite"):
        A = _matrix("A", A, (None, None))
        nx = A.shape[0]
        if A.shape != (nx, nx):
            raise ValueError(f"A must be square, got shape {A.shape}")
        B = _matrix("B", B, (nx, None))
        n = B.shape[1]
        W = _matrix("W", W, (None, None))
        q = W.shape[0]
        if W.shape != (q, q):
            raise ValueError(f"W must be square, got shape {W.shape}")
        V = _matrix("V", V, (n, q))
        L = _matrix("L", L, (q, nx))
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt (control period, s) must be positive and finite, got {dt}")
        if hold not in HOLDS:
            raise ValueError(f"hold must be one of {HOLDS}, got {hold!r}")
        if hold == "hermite" and nx % 2:
            raise ValueError(f"hold='hermite' needs x = [d; ḋ] with an even size, got {nx}")
        self.A, self.B, self.W, self.V, self.L = A, B, W, V, L
        self.dt = float(dt)
        self.hold = hold
        self.n, self.q = n, q
        self.F = W + L @ B @ V  # error dynamics (8)
        self._build()
        self._xi_hat = None
        self._x = None

    @classmethod
    def from_design(cls, design, dt: float, *, hold: str = "hermite") -> "DisturbanceObserver":
        """Build from an object with attributes ``A, B, W, V, L`` (e.g. an ``ObserverDesign``)."""
        return cls(design.A, design.B, design.W, design.V, design.L, dt, hold=hold)

    def _build(self) -> None:
        h, q, nx = self.dt, self.q, self.A.shape[0]
        F, L = self.F, self.L
        Gx = L @ self.A - F @ L
        Gu = L @ self.B
        # ż = F z + Gx u(s) + Gu U; u(s) = Σ_j a_j s^j / j!, j = 0..3: integrator chain [z, u, u', u'', u'''].
        order = 4
        m = q + order * nx + self.n
        Z = np.zeros((m, m))
        Z[:q, :q] = F
        Z[:q, q : q + nx] = Gx
        for j in range(order - 1):
            r = q + j * nx
            Z[r : r + nx, r + nx : r + 2 * nx] = np.eye(nx)
        Z[:q, q + order * nx :] = Gu
        E = scipy.linalg.expm(Z * h)
        Phi = E[:q, :q]
        Gam = [E[:q, q + j * nx : q + (j + 1) * nx] for j in range(order)]  # multiplies a_j = u^{(j)}(0)
        Gamma_U = E[:q, q + order * nx :]
        # Derivatives at s = 0 of the assumed x(t_k + s) as linear maps of x_k (C0[j]) and x_{k+1} (C1[j]).
        I = np.eye(nx)
        Zr = np.zeros((nx, nx))
        if self.hold == "foh":
            C0 = [I, -I / h, Zr, Zr]
            C1 = [Zr, I / h, Zr, Zr]
        else:
            n = nx // 2
            Sd = np.hstack([np.eye(n), np.zeros((n, n))])  # picks d
            Sv = np.hstack([np.zeros((n, n)), np.eye(n)])  # picks ḋ
            # Cubic Hermite: d(s) = d_k + ḋ_k s + c2 s²/2 + c3 s³/6.
            d2_0 = -6 / h**2 * Sd - 4 / h * Sv
            d2_1 = 6 / h**2 * Sd - 2 / h * Sv
            d3_0 = 12 / h**3 * Sd + 6 / h**2 * Sv
            d3_1 = -12 / h**3 * Sd + 6 / h**2 * Sv
            zn = np.zeros((n, nx))
            # x = [d; ḋ]: the j-th derivative of ḋ is the (j+1)-th of d.
            C0 = [I, np.vstack([Sv, d2_0]), np.vstack([d2_0, d3_0]), np.vstack([d3_0, zn])]
            C1 = [Zr, np.vstack([zn, d2_1]), np.vstack([d2_1, d3_1]), np.vstack([d3_1, zn])]
        Gk = sum(G @ C for G, C in zip(Gam, C0))
        Gk1 = sum(G @ C for G, C in zip(Gam, C1))
        # ν = ξ̂ + L x  ⇒  ξ̂_{k+1} = Φ ξ̂_k + (Φ L + Gk) x_k + (Gk1 − L) x_{k+1} + Γ_U U_k.
        self.Phi = Phi
        self.H_k = Phi @ L + Gk
        self.H_k1 = Gk1 - L
        self.Gamma_U = Gamma_U
        # One matvec per step: ξ̂_{k+1} = H @ [ξ̂_k; x_k; x_{k+1}; U_k], the operand kept in self._z.
        self._H = np.hstack([self.Phi, self.H_k, self.H_k1, self.Gamma_U])
        for a in (self.Phi, self.H_k, self.H_k1, self.Gamma_U, self.F, self._H):
            a.setflags(write=False)
        self._z = np.zeros(self._H.shape[1])

    def reset(self, x0, xi_hat0=None) -> None:
        """Start at t_0 with state ``x0`` (2n,) and estimate ``xi_hat0`` (q,).

        ν(0) = L x0 + ξ̂(0). Default ξ̂(0) = 0 (no prior knowledge of the disturbance: ω̂0(0) = 0).
        """
        x0 = np.array(x0, dtype=float).reshape(-1)
        if x0.shape != (self.A.shape[0],) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be {self.A.shape[0]} finite numbers, got {x0!r}")
        if xi_hat0 is None:
            xi = np.zeros(self.q)
        else:
            xi = np.array(xi_hat0, dtype=float).reshape(-1)
            if xi.shape != (self.q,) or not np.all(np.isfinite(xi)):
                raise ValueError(f"xi_hat0 must be {self.q} finite numbers, got {xi_hat0!r}")
        q, nx = self.q, x0.size
        self._z[:q] = xi
        self._z[q : q + nx] = x0
        self._xi_hat = self._z[:q]  # views into the operand
        self._x = self._z[q : q + nx]

    def update(self, x_next, U_held) -> np.ndarray:
        """Advance from t_k to t_{k+1}; return ω̂0(t_{k+1}) (n,), N.

        Parameters
        ----------
        x_next : (2n,) array_like
            Measured state x(t_{k+1}) = [d; ḋ] (m, m/s).
        U_held : (n,) array_like, N
            The control force the plant held on [t_k, t_{k+1}).
        """
        if self._x is None:
            raise RuntimeError("DisturbanceObserver.update called before reset(x0)")
        z, q, nx = self._z, self.q, self._x.size
        try:
            z[q + nx : q + 2 * nx] = x_next
            z[q + 2 * nx :] = U_held
        except ValueError as exc:
            raise ValueError(
                f"update needs x_next of shape ({nx},) and U_held of shape ({self.n},), got "
                f"{np.shape(x_next)} and {np.shape(U_held)}"
            ) from exc
        z[:q] = self._H @ z
        z[q : q + nx] = z[q + nx : q + 2 * nx]
        return self.V @ self._xi_hat

    @property
    def xi_hat(self) -> np.ndarray:
        """ξ̂(t_k) (q,), a copy."""
        self._require_reset()
        return self._xi_hat.copy()

    @property
    def x(self) -> np.ndarray:
        """The last measured state x(t_k) = [d; ḋ] (2n,), a copy."""
        self._require_reset()
        return self._x.copy()

    @property
    def omega0_hat(self) -> np.ndarray:
        """ω̂0(t_k) = V ξ̂ (n,), N."""
        self._require_reset()
        return self.V @ self._xi_hat

    @property
    def nu(self) -> np.ndarray:
        """The paper's auxiliary state ν(t_k) = ξ̂ + L x (q,)."""
        self._require_reset()
        return self._xi_hat + self.L @ self._x

    def _require_reset(self) -> None:
        if self._xi_hat is None:
            raise RuntimeError("DisturbanceObserver used before reset(x0)")
