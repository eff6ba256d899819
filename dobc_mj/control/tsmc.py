"""Continuous terminal sliding mode control of Theorem 2, eqs. (12)–(17) (numpy only).

    s  = d + β sig(ḋ)^γ                                                        (12)
    ṡ  = −K1 s − K2 sig(s)^ρ                  (reaching law)                     (13)
    U  = U0 + U1 + U2                                                          (14)
    U0 = C ḋ + K d − M β⁻¹ γ⁻¹ sig(ḋ)^(2−γ),   U1 = −ω̂0,   U2 = −M (K1 s + K2 sig(s)^ρ)

β, γ, K1, K2 are diagonal; here they are stored as their diagonals (n,), so β⁻¹γ⁻¹ = diag(1/(β_i γ_i)).
M, C, K are always those of the *nominal* :class:`~dobc_mj.model.structure.Structure` given to the controller.

What (14) really does
---------------------
On the nominal model M d̈ + C ḋ + K d = U + ω0 + Bω ω1, (14) and (4) give, exactly (the paper's (20)),

    ṡ = βγ diag(|ḋ|^(γ−1)) (−K1 s − K2 sig(s)^ρ + M⁻¹(ω0 − ω̂0 + Bω ω1)),

i.e. the reaching law (13) *scaled* by βγ|ḋ|^(γ−1), which vanishes when ḋ = 0. The last line of the
paper's (20) prints the disturbance term with the wrong sign; (21) has it right and is what is used here.
U is continuous in (d, ḋ) (all exponents 2−γ, γ, ρ are positive): no singularity, no chattering
in continuous time (Remark 4).

Theorem 2's quantities
----------------------
:func:`delta_bounds` (16), :func:`region_bounds` / :func:`in_region` (15), :func:`settling_time_bound` (17)
and :func:`entry_time`. Readings chosen where the paper is ambiguous are documented in each function; note
that the printed (17) does not follow from (24) (``form="derived"`` gives the time that does).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from dobc_mj.control.base import CompiledLaw, Controller
from dobc_mj.model.structure import Structure

__all__ = [
    "sig",
    "TSMCGains",
    "TSMCOutput",
    "sliding_variable",
    "tsmc_control",
    "TSMCController",
    "BatchTSMC",
    "omega1_norm",
    "delta_bounds",
    "region_bounds",
    "in_region",
    "SettlingTimeBound",
    "settling_time_bound",
    "entry_time",
    "SETTLING_FORMS",
]

#: Forms of the settling-time bound, see :func:`settling_time_bound`.
SETTLING_FORMS = ("paper", "derived")


def sig(x, gamma):
    """sig(x)^γ = |x|^γ sign(x), elementwise, eq. (5).

    Parameters
    ----------
    x : array_like
    gamma : float or array_like
        Exponent, broadcast against ``x`` (per-element γ_i along the last axis).

    Returns
    -------
    ndarray
        Same shape as ``x`` (broadcast with ``gamma``). ``sig(0, γ) = 0``.
    """
    x = np.asarray(x, dtype=float)
    return np.sign(x) * np.abs(x) ** gamma


# --------------------------------------------------------------------------------------------- gains
def _diagonal(name: str, value) -> np.ndarray:
    a = np.array(value, dtype=float)
    if a.ndim == 2:
        if a.shape[0] != a.shape[1]:
            raise ValueError(f"{name} must be a diagonal matrix or its diagonal, got shape {a.shape}")
        off = a - np.diag(np.diag(a))
        if np.any(off != 0):
            i, j = np.argwhere(off != 0)[0]
            raise ValueError(f"{name} must be diagonal; {name}[{i},{j}] = {a[i, j]:g}")
        a = np.diag(a).copy()
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"{name} must be a non-empty vector (the diagonal), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} has a non-finite entry: {a}")
    return a


@dataclass(frozen=True)
class TSMCGains:
    """Parameters of the TSM (12), the reaching law (13) and the controller (14).

    Defaults are the paper's (Section 4), for n = 4.

    Parameters
    ----------
    beta : (n,) array_like
        Diagonal of β, β_i > 0 (s^γ / m^(γ−1)).
    K1 : (n,) array_like, 1/s
        Diagonal of K1, k_1i > 0.
    K2 : (n,) array_like
        Diagonal of K2, k_2i > 0 (m^(1−ρ)/s).
    gamma : float or (n,) array_like
        γ_i of (12), 1 < γ_i < 2. Stored as an (n,) vector.
    rho : float
        ρ of (13), 0 < ρ < 1.

    Diagonal matrices are accepted for ``beta``, ``K1``, ``K2`` and stored as vectors (read-only).
    """

    beta: np.ndarray = field(default_factory=lambda: np.array([2.0, 3.0, 2.5, 2.0]))
    K1: np.ndarray = field(default_factory=lambda: np.array([4.0, 3.0, 4.0, 5.0]))
    K2: np.ndarray = field(default_factory=lambda: np.array([3.0, 5.0, 3.0, 6.0]))
    gamma: np.ndarray | float = 1.5
    rho: float = 0.5

    def __post_init__(self):
        beta = _diagonal("beta", self.beta)
        n = beta.size
        K1 = _diagonal("K1", self.K1)
        K2 = _diagonal("K2", self.K2)
        for name, a in (("K1", K1), ("K2", K2)):
            if a.size != n:
                raise ValueError(f"{name} must have {n} entries like beta, got {a.size}")
        gamma = np.array(self.gamma, dtype=float)
        if gamma.ndim == 0:
            gamma = np.full(n, float(gamma))
        gamma = _diagonal("gamma", gamma)
        if gamma.size != n:
            raise ValueError(f"gamma must be a scalar or have {n} entries like beta, got {gamma.size}")
        rho = float(np.asarray(self.rho, dtype=float))
        checks = (
            ("beta", beta, beta > 0, "> 0"),
            ("K1", K1, K1 > 0, "> 0"),
            ("K2", K2, K2 > 0, "> 0"),
            ("gamma", gamma, (gamma > 1) & (gamma < 2), "in (1, 2)"),
        )
        for name, a, ok, what in checks:
            if not np.all(ok):
                i = int(np.argmin(ok))
                raise ValueError(f"{name}[{i}] = {a[i]:g}: every entry of {name} must be {what}")
        if not (np.isfinite(rho) and 0 < rho < 1):
            raise ValueError(f"rho = {rho:g}: rho must be in (0, 1)")
        for a in (beta, K1, K2, gamma):
            a.setflags(write=False)
        for name, value in (("beta", beta), ("K1", K1), ("K2", K2), ("gamma", gamma), ("rho", rho)):
            object.__setattr__(self, name, value)

    @property
    def n(self) -> int:
        """Number of storeys the gains are sized for."""
        return self.beta.size

    def check(self, n: int) -> None:
        """Raise ``ValueError`` unless the gains are sized for ``n`` storeys."""
        if self.n != n:
            raise ValueError(f"TSMCGains are sized for {self.n} storeys (beta, K1, K2, gamma), the structure has {n}")


# --------------------------------------------------------------------------------------- control law
class TSMCOutput(NamedTuple):
    """The control (14) and its parts, all (..., n) N except ``s``."""

    U: np.ndarray
    U0: np.ndarray
    U1: np.ndarray
    U2: np.ndarray
    s: np.ndarray  #: sliding variable (12), m


def _states(n: int, **arrays) -> list[np.ndarray]:
    out = []
    for name, a in arrays.items():
        a = np.asarray(a, dtype=float)
        if a.ndim == 0 or a.shape[-1] != n:
            raise ValueError(f"{name} must have shape (..., {n}) (n storeys last), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"{name} has a non-finite entry")
        out.append(a)
    return out


def sliding_variable(d, d_dot, gains: TSMCGains = TSMCGains()) -> np.ndarray:
    """s = d + β sig(ḋ)^γ, eq. (12).

    Parameters
    ----------
    d : (..., n) array_like, m
    d_dot : (..., n) array_like, m/s
    gains : TSMCGains

    Returns
    -------
    s : (..., n) ndarray, m
    """
    d, d_dot = _states(gains.n, d=d, d_dot=d_dot)
    return d + gains.beta * sig(d_dot, gains.gamma)


def tsmc_control(d, d_dot, omega0_hat, structure: Structure, gains: TSMCGains = TSMCGains()) -> TSMCOutput:
    """The continuous DOBC+TSMC law (14) on the nominal ``structure``.

    Parameters
    ----------
    d : (..., n) array_like, m
        Storey displacements relative to the ground.
    d_dot : (..., n) array_like, m/s
    omega0_hat : (..., n) array_like or None, N
        Disturbance estimate ω̂0 (None or 0: the TSMC-only baseline).
    structure : Structure
        Nominal model: M, C, K of (14).
    gains : TSMCGains

    Returns
    -------
    TSMCOutput
        ``U = U0 + U1 + U2`` with U0 = C ḋ + K d − M β⁻¹γ⁻¹ sig(ḋ)^(2−γ), U1 = −ω̂0,
        U2 = −M (K1 s + K2 sig(s)^ρ), and ``s`` (12). Leading axes are broadcast (e.g. a whole record).
    """
    n = structure.n
    gains.check(n)
    d, d_dot = _states(n, d=d, d_dot=d_dot)
    if d.shape != d_dot.shape:
        d, d_dot = np.broadcast_arrays(d, d_dot)
    av = np.abs(d_dot)
    s = d + gains.beta * np.copysign(av**gains.gamma, d_dot)
    MT = structure.M.T
    tail = np.copysign(av ** (2.0 - gains.gamma), d_dot) / (gains.beta * gains.gamma)  # β⁻¹γ⁻¹ sig(ḋ)^(2−γ)
    U0 = d_dot @ structure.C.T + d @ structure.K.T - tail @ MT
    U2 = -((gains.K1 * s + gains.K2 * np.copysign(np.abs(s) ** gains.rho, s)) @ MT)
    if omega0_hat is None:
        U1 = np.zeros_like(U0)
    else:
        (w,) = _states(n, omega0_hat=np.asarray(omega0_hat, dtype=float) + np.zeros(n))
        U1 = -w if w.shape == U0.shape else -(w + np.zeros_like(U0))
    return TSMCOutput(U0 + U1 + U2, U0, U1, U2, s)


def reaching_terms(d, v, law) -> tuple[np.ndarray, np.ndarray]:
    """s of (12) and a = β⁻¹γ⁻¹ sig(ḋ)^(2−γ) + K1 s + K2 sig(s)^ρ, so that U = C ḋ + K d − M a − ω̂0 (14).

    Elementwise on (n,) or (nsim, n) arrays; ``law`` carries the precomputed gain vectors (``_beta``,
    ``_gamma``, ``_gamma2`` = 2 − γ, ``_inv_bg`` = 1/(βγ), ``_K1``, ``_K2``, ``_rho``) of a
    :class:`TSMCController` or of the batched law :class:`BatchTSMC`. The hot path of both: few temporaries.
    """
    av = np.abs(v)
    s = np.copysign(av**law._gamma, v)
    s *= law._beta
    s += d
    a = np.copysign(av**law._gamma2, v)
    a *= law._inv_bg
    b = np.copysign(np.abs(s) ** law._rho, s)
    b *= law._K2
    a += b
    a += law._K1 * s
    return s, a


class TSMCController(Controller):
    """DOBC+TSMC (14) sampled every control period; "TSMC" alone without an observer.

    Parameters
    ----------
    structure : Structure
        Nominal model (M, C, K of (14); A, B of the observer when built from ``observer_design``).
    gains : TSMCGains
    observer : DisturbanceObserver, optional
        A ready observer (:class:`dobc_mj.control.observer.DisturbanceObserver`); its ``dt`` must equal the control
        period given to :meth:`reset`.
    observer_design : object with ``A, B, W, V, L``, optional
        E.g. an ``ObserverDesign``: the observer is built at :meth:`reset` for the control period.
        Give at most one of ``observer`` and ``observer_design``. Neither: ω̂0 = 0 ("TSMC without the
        observer" baseline).
    observer_hold : str, optional
        ``hold`` of an observer built from ``observer_design`` (None: the observer's default).
    name : str, optional
        Default "DOBC+TSMC" with an observer, "TSMC" without.

    Notes
    -----
    Per call at t_k with x_k = [d_k; ḋ_k]: on the first call after :meth:`reset` the observer is reset
    with x_0; on later calls it is first advanced with ``update(x_k, U_{k−1})`` (the force held over the
    last period), then ω̂0(t_k) is read and U_k = (14). The force held over the last period is U_{k−1} unless
    :meth:`applied` reported what the actuators delivered instead (the simulation does, after clipping).

    The per-call path uses precomputed diagonals and in-place elementwise numpy on n-vectors: about 8–12 µs
    per call without an observer and 13–19 µs with the paper's observer (n = 4, measured on the dev box).
    """

    def __init__(
        self,
        structure: Structure,
        gains: TSMCGains = TSMCGains(),
        observer=None,
        name: str | None = None,
        *,
        observer_design=None,
        observer_hold: str | None = None,
    ):
        if observer is not None and observer_design is not None:
            raise ValueError("give either observer or observer_design, not both")
        n = structure.n
        gains.check(n)
        self.structure = structure
        self.gains = gains
        self.n = n
        self.observer = observer
        self.observer_design = observer_design
        self._observer_hold = observer_hold
        if name is None:
            name = "TSMC" if observer is None and observer_design is None else "DOBC+TSMC"
        self.name = name
        # Precomputed once: everything the per-call path needs, as contiguous arrays.
        M = structure.M
        # A diagonal M (lumped storey masses, as in the paper) is applied elementwise: cheaper than a matvec.
        self._m_diag = np.diag(M).copy() if np.count_nonzero(M - np.diag(np.diag(M))) == 0 else None
        self._M = np.ascontiguousarray(M)
        self._CK = np.ascontiguousarray(np.hstack([structure.K, structure.C]))  # U0 part: [K C] @ [d; ḋ]
        self._beta = gains.beta
        self._gamma = gains.gamma
        self._gamma2 = 2.0 - gains.gamma
        self._inv_bg = 1.0 / (gains.beta * gains.gamma)
        self._K1, self._K2, self._rho = gains.K1, gains.K2, gains.rho
        self._zero = np.zeros(n)
        self._started = False
        self._x = None
        self._s = np.zeros(n)
        self._w = np.zeros(n)
        self._U = np.zeros(n)
        self._U_held = self._U

    def reset(self, dt: float) -> None:
        super().reset(dt)
        if self.observer_design is not None:
            obs = self.observer
            if obs is None or obs.dt != self.dt:
                from dobc_mj.control.observer import DisturbanceObserver

                kw = {} if self._observer_hold is None else {"hold": self._observer_hold}
                self.observer = DisturbanceObserver.from_design(self.observer_design, self.dt, **kw)
        elif self.observer is not None:
            obs_dt = getattr(self.observer, "dt", None)
            if obs_dt is not None and not np.isclose(obs_dt, self.dt, rtol=1e-12, atol=0):
                raise ValueError(
                    f"{self.name}: the observer samples every {obs_dt} s but reset(dt={self.dt}) was called"
                )
        self._started = False
        self._x = None
        self._s = np.zeros(self.n)
        self._w = np.zeros(self.n)
        self._U = np.zeros(self.n)
        self._U_held = self._U

    def applied(self, U_applied) -> None:
        """The plant held ``U_applied`` (n,) N over the last period: the observer's next input."""
        U = np.array(U_applied, dtype=float).reshape(-1)
        if U.shape != (self.n,) or not np.all(np.isfinite(U)):
            raise ValueError(f"U_applied must be {self.n} finite forces in N, got {U_applied!r}")
        self._U_held = U

    notify_applied = applied  # the earlier name

    def __call__(self, t, d, d_dot):
        n = self.n
        if not hasattr(self, "dt"):
            raise ValueError(f"{self.name}: call reset(dt) before the first control call")
        x = np.concatenate((d, d_dot))  # fresh each call: the observer may keep a reference
        if x.shape != (2 * n,) or np.shape(d) != (n,):
            raise ValueError(f"d and d_dot must have shape ({n},), got {np.shape(d)} and {np.shape(d_dot)}")
        obs = self.observer
        if obs is None:
            w = self._zero
        else:
            if self._started:
                w = obs.update(x, self._U_held)
                if w is None:  # observers that only advance; ω̂0 is then read below
                    w = obs.omega0_hat
            else:
                obs.reset(x)
                w = obs.omega0_hat
        self._started = True
        # U = [K C] x − (M a + ω̂0), a = β⁻¹γ⁻¹ sig(ḋ)^(2−γ) + K1 s + K2 sig(s)^ρ
        s, a = reaching_terms(x[:n], x[n:], self)
        if self._m_diag is None:
            a = self._M @ a
        else:
            a *= self._m_diag
        a += w
        U = self._CK @ x
        U -= a
        self._x, self._s, self._w, self._U, self._U_held = x, s, w, U, U
        return U.copy()

    # -------------------------------------------------------------- compiled and batched paths
    def _compilable(self) -> bool:
        """Exactly this class's law with no observer or exactly a DisturbanceObserver (what the kernel inlines)."""
        from dobc_mj.control.observer import DisturbanceObserver

        if type(self).__call__ is not TSMCController.__call__ or not hasattr(self, "dt"):
            return False
        return self.observer is None or type(self.observer) is DisturbanceObserver

    def compiled_law(self) -> CompiledLaw | None:
        """Kind ``"tsmc"``: ``([K C] in CSR, diag M or M in CSR, gains, ρ, has observer, H, V)``; the kernel
        state is ``[ξ̂ (q), x_{k−1} (2n), U held (n)]``. None for a subclass or another observer."""
        if not self._compilable():
            return None
        st, gn, n = self.structure, self.gains, self.n
        ck = _csr(np.hstack([st.K, st.C]))
        M = np.asarray(st.M, float)
        diag = self._m_diag is not None
        mdiag = self._m_diag.copy() if diag else np.zeros(0)
        mcsr = (np.zeros(n + 1, np.int64), np.zeros(0, np.int64), np.zeros(0)) if diag else _csr(M)
        g = np.ascontiguousarray(np.vstack([gn.beta, gn.gamma, 2.0 - gn.gamma, 1.0 / (gn.beta * gn.gamma), gn.K1,
                                            gn.K2]))  # fmt: skip
        obs = self.observer
        if obs is None:
            H, V = np.zeros((0, 0)), np.zeros((n, 0))
        else:
            H = np.ascontiguousarray(np.hstack([obs.Phi, obs.H_k, obs.H_k1, obs.Gamma_U]))
            V = np.ascontiguousarray(obs.V)
        rows = {"s": n, "U": n, "omega0_hat": n} | ({"xi_hat": obs.q} if obs is not None else {})
        return CompiledLaw("tsmc", (*ck, mdiag, *mcsr, g, float(gn.rho), obs is not None, H, V), rows)

    def export_state(self) -> tuple[bool, np.ndarray]:
        n, obs = self.n, self.observer
        q = 0 if obs is None else obs.q
        state = np.zeros(q + 3 * n)
        if self._started:
            if obs is not None:
                state[:q] = obs.xi_hat
                state[q : q + 2 * n] = obs.x
            state[q + 2 * n :] = self._U_held
        return self._started, state

    def import_state(self, started: bool, state: np.ndarray, last: dict[str, np.ndarray]) -> None:
        obs = self.observer
        x = np.array(last["x"], dtype=float)
        if obs is not None:
            obs.reset(x, state[: obs.q])
        U = np.array(last["U"], dtype=float)
        self._started = bool(started)
        self._x, self._s, self._w, self._U = x, last["s"].copy(), last["omega0_hat"].copy(), U
        self._U_held = np.array(state[len(state) - self.n :], dtype=float)  # the kernel keeps the applied force

    def compiled_diagnostics(self, d: np.ndarray, d_dot: np.ndarray, rows: dict[str, np.ndarray]) -> dict:
        parts = tsmc_control(d, d_dot, rows["omega0_hat"], self.structure, self.gains)
        out = {"s": rows["s"], "U": rows["U"], "U0": parts.U0, "U1": parts.U1, "U2": parts.U2,
               "omega0_hat": rows["omega0_hat"]}  # fmt: skip
        if self.observer is not None:
            out["xi_hat"] = rows["xi_hat"]
        return out

    def batched(self, nsim: int) -> "BatchTSMC | None":
        return BatchTSMC(self, nsim) if self._compilable() else None

    def diagnostics(self) -> dict[str, np.ndarray]:
        """Signals of the last call, copies: ``s`` (m), ``U``, ``U0``, ``U1``, ``U2``, ``omega0_hat`` (N), and
        ``xi_hat`` with an observer. ``U`` is the commanded force (not a value given to :meth:`applied`).
        """
        if self._x is None:
            return {}
        n = self.n
        out = tsmc_control(self._x[:n], self._x[n:], self._w, self.structure, self.gains)
        diag = {
            "s": self._s.copy(),
            "U": self._U.copy(),
            "U0": out.U0,
            "U1": out.U1,
            "U2": out.U2,
            "omega0_hat": np.array(self._w, dtype=float),
        }
        if self.observer is not None:
            diag["xi_hat"] = np.array(self.observer.xi_hat, dtype=float)
        return diag


# ------------------------------------------------------------------------------------ Theorem 2 (15)–(17)
def omega1_norm(omega1, kind: str = "sup") -> np.ndarray | float:
    """‖ω1‖ for (16), from a record ``omega1`` (N,) or (N, p) (m/s² for the earthquake channel).

    Parameters
    ----------
    kind : {"sup", "instantaneous"}
        ``"sup"``: sup_t |ω1(t)| over the record (one region for the whole record, float).
        ``"instantaneous"``: |ω1(t_k)| (2-norm over channels) at each sample, (N,) — a region per time.

    Notes
    -----
    The proof bounds ‖ω0 − ω̂0‖ pointwise by λ‖M⁻¹V‖‖ω1‖ although λ of Theorem 1 is an L2 gain
    (‖e_ξ‖₂ ≤ λ‖ω1‖₂); neither reading makes that step rigorous. Both are offered; "sup" is the
    conservative choice and the default.
    """
    w = np.asarray(omega1, dtype=float)
    if w.ndim == 0:
        w = w[None]
    norms = np.abs(w) if w.ndim == 1 else np.linalg.norm(w.reshape(w.shape[0], -1), axis=1)
    if kind == "sup":
        return float(np.max(norms)) if norms.size else 0.0
    if kind == "instantaneous":
        return norms
    raise ValueError(f"omega1_norm kind must be 'sup' or 'instantaneous', got {kind!r}")


def delta_bounds(structure: Structure, V, lam: float, omega1_norm, gains: TSMCGains = TSMCGains()):
    """Δ1, Δ2 and Δ = min(Δ1, Δ2) of (16).

        c  = ‖λ M⁻¹ V‖ + ‖M⁻¹ Bω‖,   Δ1 = c ‖ω1‖ / k1,   Δ2 = (c ‖ω1‖ / k2)^(1/ρ)

    with k1 = min_i k_1i, k2 = min_i k_2i (the plain gains, not K̲1, K̲2).

    Parameters
    ----------
    structure : Structure
        Nominal model (M, Bω).
    V : (n, q) array_like, N
        Exosystem output matrix (ω0 = V ξ) — not the Lyapunov function.
    lam : float
        Attenuation level λ of Theorem 1.
    omega1_norm : float or (N,) array_like
        ‖ω1‖: a scalar (e.g. sup_t |ω1(t)|) or instantaneous values |ω1(t_k)|; see :func:`omega1_norm`.
    gains : TSMCGains

    Returns
    -------
    Delta1, Delta2, Delta : float or (N,) ndarray, m (units of s)

    Notes
    -----
    ‖·‖ is the spectral norm for matrices and the 2-norm for vectors (M⁻¹Bω is n×p; for p = 1 both agree).
    """
    gains.check(structure.n)
    V = np.asarray(V, dtype=float)
    if V.ndim != 2 or V.shape[0] != structure.n:
        raise ValueError(f"V must be {structure.n}xq (storeys × exosystem states), got shape {V.shape}")
    if not (np.isfinite(lam) and lam >= 0):
        raise ValueError(f"lam (attenuation level) must be finite and >= 0, got {lam}")
    w = np.asarray(omega1_norm, dtype=float)
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("omega1_norm must be finite and >= 0")
    Minv = np.linalg.inv(structure.M)
    c = np.linalg.norm(lam * Minv @ V, 2) + np.linalg.norm(Minv @ structure.B_omega, 2)
    D1 = c * w / np.min(gains.K1)
    D2 = (c * w / np.min(gains.K2)) ** (1.0 / gains.rho)
    D = np.minimum(D1, D2)
    if w.ndim == 0:
        return float(D1), float(D2), float(D)
    return D1, D2, D


def region_bounds(Delta, gains: TSMCGains = TSMCGains(), *, d_factor: float = 2.0):
    """The target region (15): |d_i| ≤ Δ_d and |ḋ_i| ≤ Δ_ḋi = (Δ/β_i)^(1/γ_i).

    Parameters
    ----------
    Delta : float or (N,) array_like
        Δ of (16), m.
    d_factor : float
        Δ_d = ``d_factor`` · Δ. The theorem prints "|d_i| ≤ 2Δ_d = Δ" but the proof's last line gives
        |d_i| ≤ β_i|ḋ_i|^γ_i + |φ_i| ≤ Δ + Δ = 2Δ = Δ_d. Default 2 (what the proof proves); 1 is the
        statement's reading.

    Returns
    -------
    Delta_d : float or (N,) ndarray, m
    Delta_d_dot : (n,) or (N, n) ndarray, m/s
    """
    D = np.asarray(Delta, dtype=float)
    if not np.all(np.isfinite(D)) or np.any(D < 0):
        raise ValueError("Delta must be finite and >= 0")
    if not d_factor > 0:
        raise ValueError(f"d_factor must be > 0, got {d_factor}")
    Dd = d_factor * D
    Dv = (D[..., None] / gains.beta) ** (1.0 / gains.gamma)
    return (float(Dd) if D.ndim == 0 else Dd), Dv


def in_region(d, d_dot, Delta, gains: TSMCGains = TSMCGains(), *, d_factor: float = 2.0):
    """Whether (d, ḋ) lies in the region (15) of :func:`region_bounds`, for every storey.

    Parameters
    ----------
    d, d_dot : (n,) or (N, n) array_like, m and m/s
    Delta : float or (N,) array_like, m

    Returns
    -------
    bool or (N,) bool ndarray
    """
    d, d_dot = _states(gains.n, d=d, d_dot=d_dot)
    Dd, Dv = region_bounds(Delta, gains, d_factor=d_factor)
    inside = np.all(np.abs(d) <= np.asarray(Dd)[..., None], axis=-1) & np.all(np.abs(d_dot) <= Dv, axis=-1)
    return bool(inside) if inside.ndim == 0 else inside


@dataclass(frozen=True)
class SettlingTimeBound:
    """Pointwise evaluation of (17) along a trajectory, all arrays (N,).

    Attributes
    ----------
    T : ndarray, s
        Bound on the time to reach s = 0 from t_k; ``inf`` where it does not apply, 0 where s = 0.
    k1, k2 : ndarray
        k̲1 = min_i (K̲1)_ii, k̲2 = min_i (K̲2)_ii (1/s); ``-inf`` in k1 where some s_i = 0 ≠ ‖s‖.
    V : ndarray, m²
        Lyapunov function ‖s‖²/2 of the proof.
    applies : bool ndarray
        k̲1 > 0 and k̲2 > 0 (needs every ḋ_i ≠ 0 and s_i ≠ 0), or V = 0.
    """

    T: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    V: np.ndarray
    applies: np.ndarray


def settling_time_bound(
    d_dot,
    s,
    omega0_error=None,
    omega1=None,
    structure: Structure | None = None,
    gains: TSMCGains = TSMCGains(),
    *,
    form: str = "paper",
    full_output: bool = False,
):
    """The reaching-time bound (17), evaluated at each sample of a trajectory.

        T ≤ 1/(k̲1(1−ρ)) ln((k̲1 V^((1−ρ)/2) + 2^((1−ρ)/2) k̲2) / (2^((1−ρ)/2) k̲2))          (17, "paper")

    with V = ‖s‖²/2 (the Lyapunov function of the proof, *not* the exosystem's V) and
    k̲1, k̲2 the smallest diagonal entries of

        K̲1 = βγ diag(|ḋ|^(γ−1)) [K1 − diag(M⁻¹(ω0 − ω̂0 + Bω ω1)) diag⁻¹(s)],
        K̲2 = βγ diag(|ḋ|^(γ−1)) K2.

    Parameters
    ----------
    d_dot : (N, n) or (n,) array_like, m/s
    s : (N, n) or (n,) array_like, m
        Sliding variable (12) along the trajectory.
    omega0_error : (N, n) array_like, N, optional
        ω0 − ω̂0 (estimation error of the lumped input disturbance). None: 0.
    omega1 : (N,) or (N, p) array_like, optional
        ω1 (m/s² for the earthquake channel, entering as Bω ω1). None: 0.
    structure : Structure
        Nominal model (M, Bω).
    gains : TSMCGains
    form : {"paper", "derived"}
        ``"paper"``: (17) as printed. ``"derived"``: the reaching time of the comparison system (24),
        V̇ = −2k̲1 V − 2^((ρ+1)/2) k̲2 V^((ρ+1)/2), which is
        T = 1/(k̲1(1−ρ)) ln(1 + 2^((1−ρ)/2) k̲1 V^((1−ρ)/2) / k̲2) = 1/(k̲1(1−ρ)) ln(1 + k̲1‖s‖^(1−ρ)/k̲2).
        The printed (17) divides by 2^((1−ρ)/2) where (24) multiplies: it is smaller than the derived time.
    full_output : bool
        Return a :class:`SettlingTimeBound` instead of T alone.

    Returns
    -------
    T : (N,) ndarray, s (or float for a single sample), or SettlingTimeBound

    Notes
    -----
    K̲1, K̲2 depend on the state, so T(t_k) is a *frozen-coefficient* value: the time to reach s = 0 if
    k̲1, k̲2 kept their values at t_k. The bound does not apply (T = inf, ``applies`` False) where k̲1 ≤ 0
    or k̲2 ≤ 0, in particular whenever some ḋ_i = 0 (then (K̲)_ii = 0) or some s_i = 0 while s ≠ 0
    (diag⁻¹(s) undefined; k1 is set to −inf). Where s = 0, T = 0. No NaN is returned.
    """
    if structure is None:
        raise ValueError("settling_time_bound needs the nominal structure (M, B_omega)")
    if form not in SETTLING_FORMS:
        raise ValueError(f"form must be one of {SETTLING_FORMS}, got {form!r}")
    n = structure.n
    gains.check(n)
    single = np.ndim(d_dot) == 1
    v, s = (np.atleast_2d(a) for a in _states(n, d_dot=d_dot, s=s))
    if v.shape != s.shape:
        raise ValueError(f"d_dot and s must have the same shape, got {v.shape} and {s.shape}")
    N = v.shape[0]
    force = np.zeros((N, n))
    if omega0_error is not None:
        force = force + np.atleast_2d(_states(n, omega0_error=omega0_error)[0])
    if omega1 is not None:
        w1 = np.asarray(omega1, dtype=float)
        Bw = structure.B_omega
        p = Bw.shape[1]
        if w1.ndim <= 1 and p == 1:
            w1 = w1.reshape(-1, 1)
        w1 = np.atleast_2d(w1)
        if w1.shape[-1] != p or w1.shape[0] not in (1, N):
            raise ValueError(f"omega1 must have shape ({N},) or ({N}, {p}), got {np.shape(omega1)}")
        if not np.all(np.isfinite(w1)):
            raise ValueError("omega1 has a non-finite entry")
        force = force + w1 @ Bw.T
    if force.shape != (N, n):
        raise ValueError(f"omega0_error must have shape ({N}, {n}), got {np.shape(omega0_error)}")
    r = force @ np.linalg.inv(structure.M).T  # M⁻¹(ω0 − ω̂0 + Bω ω1), (N, n), m/s²
    scale = gains.beta * gains.gamma * np.abs(v) ** (gains.gamma - 1.0)  # βγ|ḋ|^(γ−1), (N, n)
    nz = s != 0
    ratio = np.divide(r, s, out=np.zeros_like(r), where=nz)
    K1_low = np.where(nz, scale * (gains.K1 - ratio), -np.inf)
    k2 = np.min(scale * gains.K2, axis=1)
    V = 0.5 * np.einsum("ij,ij->i", s, s)
    on = V == 0
    k1 = np.where(on, np.min(scale * gains.K1, axis=1), np.min(K1_low, axis=1))
    applies = on | ((k1 > 0) & (k2 > 0))
    rho = gains.rho
    c = 2.0 ** ((1.0 - rho) / 2.0)
    T = np.full(N, np.inf)
    ok = applies & ~on
    k1o, k2o, Vo = k1[ok], k2[ok], V[ok]
    x = k1o * Vo ** ((1.0 - rho) / 2.0) / k2o
    arg = x / c if form == "paper" else x * c
    T[ok] = np.log1p(arg) / (k1o * (1.0 - rho))
    T[on] = 0.0
    if full_output:
        out = SettlingTimeBound(T, k1, k2, V, applies)
        if single:
            out = SettlingTimeBound(*(np.asarray(a[0]) for a in (T, k1, k2, V, applies)))
        return out
    return float(T[0]) if single else T


def entry_time(t, inside_mask):
    """The first sample time after which the trajectory stays inside, or None.

    Parameters
    ----------
    t : (N,) array_like, s
    inside_mask : (N,) bool array_like

    Returns
    -------
    float or None
        t_k with ``inside_mask[k:]`` all True and ``inside_mask[k-1]`` False (t_0 if always inside);
        None when the last sample is outside (or the record is empty).
    """
    t = np.asarray(t, dtype=float)
    m = np.asarray(inside_mask, dtype=bool)
    if t.shape != m.shape or t.ndim != 1:
        raise ValueError(f"t and inside_mask must be 1-D of the same length, got {t.shape} and {m.shape}")
    if m.size == 0 or not m[-1]:
        return None
    outside = np.flatnonzero(~m)
    return float(t[0] if outside.size == 0 else t[outside[-1] + 1])


# ------------------------------------------------------------------------------------ batched law
def _csr(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row pointers, column indices and values of the non-zeros of A, columns ascending per row."""
    A = np.asarray(A, float)
    ptr = np.zeros(A.shape[0] + 1, np.int64)
    idx, val = [], []
    for i, row in enumerate(A):
        nz = np.flatnonzero(row)
        idx.extend(nz.tolist())
        val.extend(row[nz].tolist())
        ptr[i + 1] = len(idx)
    return ptr, np.array(idx, np.int64), np.array(val, float)


class BatchTSMC:
    """The DOBC+TSMC law (14) and the observer update over (nsim, n) arrays: many episodes in lockstep.

    Every simulation uses the same nominal controller (a :class:`TSMCController`, reset for the control
    period); the operations are those of :meth:`TSMCController.__call__` and
    :meth:`~dobc_mj.control.observer.DisturbanceObserver.update`, elementwise on rows, so each row equals
    the scalar controller's output to round-off. Build it with :meth:`TSMCController.batched`.

    Parameters
    ----------
    controller : TSMCController
        Its ``structure``, ``gains`` and observer (built by ``reset(dt)``) are used; it is not called.
    nsim : int
    """

    def __init__(self, controller: TSMCController, nsim: int):
        if not hasattr(controller, "dt"):
            raise ValueError("BatchTSMC needs a controller that has been reset(dt) for the control period")
        st, gn = controller.structure, controller.gains
        n = st.n
        self.n, self.nsim = n, int(nsim)
        M = np.asarray(st.M, float)
        self._m_diag = np.diag(M).copy() if np.count_nonzero(M - np.diag(np.diag(M))) == 0 else None
        self._MT = M.T.copy()
        self._CKT = np.ascontiguousarray(np.hstack([st.K, st.C]).T)  # x (nsim, 2n) @ [K C]ᵀ
        self._beta, self._gamma, self._gamma2 = gn.beta, gn.gamma, 2.0 - gn.gamma
        self._inv_bg = 1.0 / (gn.beta * gn.gamma)
        self._K1, self._K2, self._rho = gn.K1, gn.K2, gn.rho
        obs = controller.observer
        self.has_observer = obs is not None
        if obs is not None:
            self._HT = np.ascontiguousarray(np.hstack([obs.Phi, obs.H_k, obs.H_k1, obs.Gamma_U]).T)
            self._VT = np.ascontiguousarray(obs.V.T)
            self.q = obs.q
            self._z = np.zeros((self.nsim, self._HT.shape[0]))
        self._started = False
        self.s = self.U = self.omega0_hat = self.xi_hat = None
        self._U_held = None

    def applied(self, U_applied: np.ndarray) -> None:
        """The forces (nsim, n) N the plants held over the last period: the observers' next input."""
        self._U_held = np.array(U_applied, dtype=float)

    def __call__(self, d: np.ndarray, d_dot: np.ndarray) -> np.ndarray:
        """U (nsim, n) N for the measured d, ḋ (nsim, n) at t_k (the observer first advanced to t_k)."""
        n = self.n
        x = np.concatenate((d, d_dot), axis=1)
        if self.has_observer:
            q, z = self.q, self._z
            if self._started:
                z[:, q + 2 * n : q + 4 * n] = x
                z[:, q + 4 * n :] = self.U if self._U_held is None else self._U_held
                z[:, :q] = z @ self._HT
            else:
                z[:, :q] = 0.0
            z[:, q : q + 2 * n] = x
            xi = z[:, :q]
            w = xi @ self._VT
            self.xi_hat = xi.copy()
        else:
            w = np.zeros((self.nsim, n))
        self._started = True
        s, a = reaching_terms(x[:, :n], x[:, n:], self)
        if self._m_diag is None:
            a = a @ self._MT
        else:
            a *= self._m_diag
        a += w
        U = x @ self._CKT
        U -= a
        self.s, self.U, self.omega0_hat = s, U, w
        self._U_held = None
        return U
