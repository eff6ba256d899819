"""Theorem 1: the observer gain L = P⁻¹ T by LMIs, and a certificate checked without the solver.

Theorem 1 (with Υ = P W + Wᵀ P + T B V + Vᵀ Bᵀ Tᵀ = P F + Fᵀ P, F = W + L B V)::

    min λ                                                                               (9)
    [[Υ + I, T B Bω], [Bωᵀ Bᵀ Tᵀ, −λ² I]] ≺ 0                                         (10)
    Υ + Θ P ≺ 0                                                                          (11)

Interpretation (see docs/observer_design.md):

* (9) "min λ < 0" is read as *minimise λ > 0 subject to (10), (11)*. λ enters (10) as λ², so the decision
  variable is μ = λ² and λ = √μ.
* (10) is the bounded-real lemma for the error system (8) with output z = e_ξ: it gives ‖z‖₂ < λ‖ω1‖₂.
* (11) with a scalar Θ = θ I is the D-stability half plane Re s < −θ/2. For a non-scalar Θ, Θ P is not
  symmetric; ``interpretation`` selects what is imposed:

  - ``"sym"`` (default): Υ + (Θ P + P Θ)/2 ≺ 0. Along (8) without ω1, V = eᵀPe has
    V̇ < −eᵀ(ΘP+PΘ)/2 e ≤ −λ_min((ΘP+PΘ)/2, P)·V (generalised eigenvalue), so the poles satisfy
    Re s < −½ λ_min((ΘP+PΘ)/2, P). That bound depends on P and is never better than −min(θ)/2 (equal when
    P commutes with Θ): as a pole-region guarantee "sym" is at most "scalar_min". The certificate reports it.
  - ``"scalar_min"``: Θ → min(θ) I, guarantees Re s < −min(θ)/2 (the weakest scalar reading).
  - ``"scalar_max"``: Θ → max(θ) I, guarantees Re s < −max(θ)/2 (the strongest scalar reading).

No strict inequalities exist in a solver: P ⪰ ε_P I, (10) ⪯ −ε I, (11) ⪯ −ε I. The "+I" in (10) fixes
the scale of (P, T), so no further normalisation is needed; but (10) ⪯ −ε I contains −μ ≤ −ε, so
λ ≥ √ε: when L B Bω can be made 0 (Bω = M·1: L B Bω is the row sum of L's right block) the optimum sits at
that floor, and the design says so (``lam_at_margin``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from dobc_mj.model.disturbance import PAPER_V, PAPER_W
from dobc_mj.control.observer import observer_error_matrices
from dobc_mj.control.systems import hinf_norm
from dobc_mj.model.structure import Structure, paper_building

__all__ = [
    "ObserverDesign",
    "ObserverCertificate",
    "Margins",
    "DesignComparison",
    "design_observer_gain",
    "verify_observer",
    "paper_observer_design",
    "compare_designs",
    "hinf_norm",
    "check_observable",
    "INTERPRETATIONS",
    "PAPER_THETA",
    "PAPER_P",
    "PAPER_L",
    "ObserverDesignError",
    "UnobservableError",
    "ThetaError",
    "InfeasibleDesignError",
    "SolverUnavailableError",
    "CertificateError",
]

INTERPRETATIONS = ("sym", "scalar_min", "scalar_max")
#: Θ of Section 4.
PAPER_THETA = np.array([8.0, 10.0, 8.0, 6.0])
#: P and L printed in Section 4 (L's second row with its missing leading zero restored).
PAPER_P = (
    np.array(
        [
            [0.0988, -0.0630, -0.2417, -0.1178],
            [-0.063, 0.0508, 0.1636, 0.0914],
            [-0.2417, 0.1636, 0.9258, -0.0172],
            [-0.1178, 0.0914, -0.0172, 1.2282],
        ]
    )
    * 1e8
)
PAPER_L = np.hstack(
    [
        np.zeros((4, 4)),
        np.array(
            [
                [-431.9288, 26.5993, 195.2961, 210.0333],
                [-342.3032, -227.2587, 300.9874, 268.5745],
                [-54.2162, 48.8866, -2.2926, 7.6221],
                [-17.1827, 20.5443, -3.7212, 0.3596],
            ]
        ),
    ]
)
for _a in (PAPER_THETA, PAPER_P, PAPER_L):
    _a.setflags(write=False)

DEFAULT_MARGIN = 1e-6  # ≫ Clarabel's 1e-8 tolerances, ≪ the O(0.1..10) entries of the scaled problem
_AT_MARGIN_RTOL = 1e-2


# ----------------------------------------------------------------------------------------------- errors
class ObserverDesignError(Exception):
    """Base class of the errors raised by the observer design."""


class UnobservableError(ObserverDesignError, ValueError):
    """(W, B V) is not observable (Assumption A2): no L can place every pole of W + L B V."""


class ThetaError(ObserverDesignError, ValueError):
    """Θ of (11) is malformed (wrong size, non-diagonal, non-positive or non-finite entries)."""


class InfeasibleDesignError(ObserverDesignError, RuntimeError):
    """The LMIs (10)–(11) have no solution for the requested Θ and margins."""


class SolverUnavailableError(ObserverDesignError, RuntimeError):
    """The requested SDP solver is not installed."""


class CertificateError(ObserverDesignError, RuntimeError):
    """The solver reported success but the a-posteriori certificate does not hold."""


# ---------------------------------------------------------------------------------------- result types
@dataclass(frozen=True)
class Margins:
    """Margins replacing the strict inequalities: P ⪰ ``P`` I, (10) ⪯ −``lmi10`` I, (11) ⪯ −``lmi11`` I."""

    P: float
    lmi10: float
    lmi11: float


@dataclass(frozen=True)
class ObserverCertificate:
    """What :func:`verify_observer` measured, with numpy/scipy only.

    Attributes
    ----------
    P_eigs : (q,) ndarray
        Eigenvalues of P, ascending.
    poles : (q,) complex ndarray, 1/s
        Eigenvalues of W + L B V, by decreasing real part.
    region_abscissa : float, 1/s
        Re s < ``region_abscissa`` is what (11) guarantees for this P under ``interpretation``
        (−½ λ_min(R, P) with R the symmetric matrix that replaces Θ P).
    poles_in_region : bool
    decay_rate : float, 1/s
        −½ λ_max(Υ, P): the decay rate of √(eᵀPe) proved by this P (without ω1).
    lam : float
        The attenuation level being certified.
    lam_lmi : float
        The smallest λ for which (10) holds with this (P, T = P L) (``inf`` if Υ + I is not ≺ 0).
    lmi10_max_eig, lmi11_max_eig : float
        Largest eigenvalues of the (10) matrix at ``lam`` and of the (11) matrix (chosen interpretation).
    lmi11_by_interpretation : tuple of (str, float)
        Largest eigenvalue of (11) for every interpretation.
    hinf : float
        ‖(W + L B V, L B Bω, I, 0)‖∞, the H∞ norm from ω1 to e_ξ (Hamiltonian bisection).
    hinf_frequency : float, rad/s
    LBBw_norm : float
        ‖L B Bω‖₂.
    holds : bool
        Every check passed; otherwise ``failures`` says which failed and by how much.
    """

    P_eigs: np.ndarray
    poles: np.ndarray
    region_abscissa: float
    poles_in_region: bool
    decay_rate: float
    lam: float
    lam_lmi: float
    lmi10_max_eig: float
    lmi11_max_eig: float
    lmi11_by_interpretation: tuple
    hinf: float
    hinf_frequency: float
    LBBw_norm: float
    interpretation: str
    holds: bool
    failures: tuple

    def __post_init__(self):
        for a in (self.P_eigs, self.poles):
            a.setflags(write=False)

    def to_dict(self) -> dict:
        return {
            "P_eigs": self.P_eigs.tolist(),
            "poles": [[float(p.real), float(p.imag)] for p in self.poles],
            "region_abscissa": self.region_abscissa,
            "poles_in_region": self.poles_in_region,
            "decay_rate": self.decay_rate,
            "lam": self.lam,
            "lam_lmi": self.lam_lmi,
            "lmi10_max_eig": self.lmi10_max_eig,
            "lmi11_max_eig": self.lmi11_max_eig,
            "lmi11_by_interpretation": dict(self.lmi11_by_interpretation),
            "hinf": self.hinf,
            "hinf_frequency": self.hinf_frequency,
            "LBBw_norm": self.LBBw_norm,
            "interpretation": self.interpretation,
            "holds": self.holds,
            "failures": list(self.failures),
        }

    def summary(self) -> str:
        poles = ", ".join(_fmt_complex(p) for p in self.poles)
        lines = [
            f"  P eigenvalues      : {', '.join(f'{e:.4g}' for e in self.P_eigs)}",
            f"  poles W+LBV        : {poles}",
            f"  region ({self.interpretation:>10}): Re s < {self.region_abscissa:.4g}  -> "
            + ("yes" if self.poles_in_region else "NO"),
            f"  proved decay rate  : {self.decay_rate:.4g} 1/s",
            f"  LMI (10) max eig   : {self.lmi10_max_eig:.4g}  (at lam = {self.lam:.4g}; "
            f"smallest lam for this P: {self.lam_lmi:.4g})",
            "  LMI (11) max eig   : "
            + ", ".join(f"{k} {v:.4g}" for k, v in self.lmi11_by_interpretation),
            f"  H-inf norm w1->e   : {self.hinf:.4g} (at {self.hinf_frequency:.4g} rad/s)  "
            f"<= lam: {self.hinf <= self.lam}",
            f"  ||L B Bw||         : {self.LBBw_norm:.4g}",
            f"  certificate holds  : {self.holds}" + ("" if self.holds else f"  ({'; '.join(self.failures)})"),
        ]
        return "\n".join(lines)


@dataclass(frozen=True)
class ObserverDesign:
    """An observer gain for eqs. (6)–(7) and where it came from.

    Attributes
    ----------
    L : (q, 2n) ndarray
        Observer gain, L = P⁻¹ T.
    P : (q, q) ndarray
        Lyapunov matrix of Theorem 1.
    T : (q, 2n) ndarray
        T = P L.
    lam : float
        Attenuation level λ (‖e_ξ‖₂ ≤ λ‖ω1‖₂ for e_ξ(0) = 0).
    Theta : (q,) ndarray
        Diagonal of Θ in (11).
    solver, status : str
        SDP solver and its status (``"printed"`` for the paper's preset).
    margins : Margins or None
        Margins used for the strict inequalities (``None`` for the preset).
    interpretation : str
        Reading of Θ P in (11), one of :data:`INTERPRETATIONS`.
    lam_at_margin : bool
        λ equals the floor √(margins.lmi10) imposed by the margin, not by the plant.
    certificate : ObserverCertificate
        The a-posteriori verification (:func:`verify_observer`).
    A, B, B_omega, W, V : ndarray
        The model the design is for (eq. (3) and the exosystem), kept for verification and the observer.
    name : str
    notes : tuple of str
    """

    L: np.ndarray
    P: np.ndarray
    T: np.ndarray
    lam: float
    Theta: np.ndarray
    solver: str
    status: str
    margins: Margins | None
    interpretation: str
    lam_at_margin: bool
    certificate: ObserverCertificate
    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    B_omega: np.ndarray = field(repr=False)
    W: np.ndarray = field(repr=False)
    V: np.ndarray = field(repr=False)
    name: str = "observer design"
    notes: tuple = ()

    def __post_init__(self):
        for key in ("L", "P", "T", "Theta", "A", "B", "B_omega", "W", "V"):
            a = np.array(getattr(self, key), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, key, a)

    @property
    def poles(self) -> np.ndarray:
        """Verified eigenvalues of W + L B V (1/s)."""
        return self.certificate.poles

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "L": self.L.tolist(),
            "P": self.P.tolist(),
            "T": self.T.tolist(),
            "lam": self.lam,
            "Theta": self.Theta.tolist(),
            "solver": self.solver,
            "status": self.status,
            "margins": None if self.margins is None else vars(self.margins).copy(),
            "interpretation": self.interpretation,
            "lam_at_margin": self.lam_at_margin,
            "notes": list(self.notes),
            "certificate": self.certificate.to_dict(),
        }

    def summary(self) -> str:
        head = [
            f"{self.name}",
            f"  solver / status    : {self.solver} / {self.status}",
            f"  Theta              : diag({', '.join(f'{t:g}' for t in self.Theta)}), "
            f"interpretation {self.interpretation!r}",
        ]
        if self.margins is not None:
            m = self.margins
            head.append(f"  margins            : P >= {m.P:g} I, (10) <= -{m.lmi10:g} I, (11) <= -{m.lmi11:g} I")
        floor = "  (AT THE MARGIN FLOOR sqrt(eps))" if self.lam_at_margin else ""
        head.append(f"  lam                : {self.lam:.6g}{floor}")
        with np.printoptions(precision=4, suppress=False, linewidth=120):
            head.append("  L (right block, acts on velocities):\n" + _indent(str(self.L[:, self.L.shape[1] // 2 :]), 4))
            if np.any(self.L[:, : self.L.shape[1] // 2]):
                head.append("  L (left block):\n" + _indent(str(self.L[:, : self.L.shape[1] // 2]), 4))
        head += [f"  note: {n}" for n in self.notes]
        return "\n".join(head) + "\n" + self.certificate.summary()


@dataclass(frozen=True)
class DesignComparison:
    """Side-by-side of two designs: ``rows`` of (quantity, value for ``names[0]``, value for ``names[1]``)."""

    names: tuple
    rows: tuple

    def table(self) -> str:
        w0 = max(len(r[0]) for r in self.rows)
        w1 = max([len(self.names[0])] + [len(r[1]) for r in self.rows])
        lines = [f"{'':{w0}}  {self.names[0]:<{w1}}  {self.names[1]}"]
        lines += [f"{q:{w0}}  {a:<{w1}}  {b}" for q, a, b in self.rows]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {"names": list(self.names), "rows": [list(r) for r in self.rows]}


# ------------------------------------------------------------------------------------------ numerics
def check_observable(W, C, *, rtol: float = 1e-9) -> None:
    """Raise :class:`UnobservableError` unless (W, C) is observable (PBH test on the scaled pair)."""
    W = np.asarray(W, float)
    C = np.asarray(C, float)
    q = W.shape[0]
    if not np.any(C):
        raise UnobservableError("B V is zero: the disturbance ω0 = V ξ never reaches the measured state")
    Ws = W / max(np.linalg.norm(W, 2), np.finfo(float).tiny)
    Cs = C / np.linalg.norm(C, 2)
    for s in np.linalg.eigvals(Ws):
        smin = np.linalg.svd(np.vstack([s * np.eye(q) - Ws, Cs]), compute_uv=False)[-1]
        if smin <= rtol:
            raise UnobservableError(
                f"(W, B V) is not observable: the mode s = {_fmt_complex(s * np.linalg.norm(W, 2))} 1/s of W "
                f"is invisible in B V ξ (PBH smallest singular value {smin:.2e}). Assumption A2 fails; change "
                "V (every exosystem mode must act on some storey) or remove that mode from W"
            )


def _theta(Theta, q: int) -> np.ndarray:
    th = np.array(Theta, dtype=float)
    if th.ndim == 2:
        if th.shape != (q, q) or np.any(th - np.diag(np.diag(th))):
            raise ThetaError(f"Theta must be a diagonal {q}x{q} matrix or {q} numbers, got {th.tolist()}")
        th = np.diag(th).copy()
    th = th.reshape(-1) if th.ndim == 0 else th
    if th.size == 1:
        th = np.full(q, float(th.ravel()[0]))
    if th.shape != (q,):
        raise ThetaError(f"Theta must have {q} diagonal entries (one per exosystem state), got {th.size}")
    if not np.all(np.isfinite(th)) or np.any(th <= 0):
        raise ThetaError(
            f"Theta entries must be positive and finite (the region of (11) is Re s < -theta/2), got "
            f"{th.tolist()}; pass e.g. --theta 8,10,8,6"
        )
    return th


def _region_matrix(th: np.ndarray, P, interpretation: str):
    """The symmetric matrix that replaces Θ P in (11); works on numpy arrays and cvxpy expressions."""
    if interpretation == "sym":
        D = np.diag(th)
        return (D @ P + P @ D) / 2
    if interpretation == "scalar_min":
        return float(th.min()) * P
    if interpretation == "scalar_max":
        return float(th.max()) * P
    raise ValueError(f"interpretation must be one of {INTERPRETATIONS}, got {interpretation!r}")


def _sym(X):
    return (X + X.T) / 2


def _maxeig(X) -> float:
    return float(np.linalg.eigvalsh(_sym(X))[-1])


# ------------------------------------------------------------------------------------- verification
def _certify(L, P, *, W, V, B, B_omega, Theta, lam, interpretation, rtol=1e-9) -> ObserverCertificate:
    L = np.asarray(L, float)
    P = np.asarray(P, float)
    q = W.shape[0]
    if P.shape != (q, q):
        raise ValueError(f"P must be {q}x{q} like W, got shape {P.shape}")
    if L.shape != (q, B.shape[0]):
        raise ValueError(f"L must be {q}x{B.shape[0]}, got shape {L.shape}")
    th = _theta(Theta, q)
    failures = []
    asym = np.max(np.abs(P - P.T)) / np.max(np.abs(P))
    if asym > 1e-12:
        failures.append(f"P is not symmetric (relative asymmetry {asym:.1e})")
    Ps = _sym(P)
    P_eigs = np.linalg.eigvalsh(Ps)
    if P_eigs[0] <= rtol * P_eigs[-1]:
        failures.append(f"P is not positive definite (smallest eigenvalue {P_eigs[0]:.3g})")
    F, Be = observer_error_matrices(W, B, V, L, B_omega)
    poles = np.linalg.eigvals(F)
    poles = poles[np.lexsort((-poles.imag, -poles.real))]
    Ups = _sym(Ps @ F + F.T @ Ps)  # Υ of (10)-(11) with T = P L
    X = Ups + np.eye(q)
    PBe = Ps @ Be
    p = Be.shape[1]
    M10 = np.block([[X, PBe], [PBe.T, -(lam**2) * np.eye(p)]])
    lmi10 = _maxeig(M10)
    xmax = _maxeig(X)
    if xmax < -rtol * np.linalg.norm(X, 2):
        lam_lmi = math.sqrt(max(float(np.linalg.eigvalsh(_sym(PBe.T @ np.linalg.solve(-X, PBe)))[-1]), 0.0))
    else:
        lam_lmi = math.inf
        failures.append(f"(10): Υ + I is not negative definite (max eigenvalue {xmax:.3g})")
    if not lam > lam_lmi * (1 + rtol) and math.isfinite(lam_lmi):
        failures.append(f"(10) fails at lam = {lam:.6g}: this (P, L) needs lam > {lam_lmi:.6g}")
    by_interp = []
    for it in INTERPRETATIONS:
        by_interp.append((it, _maxeig(Ups + _region_matrix(th, Ps, it))))
    M11 = Ups + _region_matrix(th, Ps, interpretation)
    lmi11 = dict(by_interp)[interpretation]
    if not lmi11 < -rtol * np.linalg.norm(M11, 2):
        failures.append(f"(11) ({interpretation}) fails: max eigenvalue {lmi11:.3g}")
    R = _sym(_region_matrix(th, Ps, interpretation))
    region = -0.5 * float(scipy.linalg.eigh(R, Ps, eigvals_only=True)[0]) if P_eigs[0] > 0 else math.nan
    decay = -0.5 * float(scipy.linalg.eigh(Ups, Ps, eigvals_only=True)[-1]) if P_eigs[0] > 0 else math.nan
    in_region = bool(np.max(poles.real) < region)
    if not in_region:
        failures.append(f"a pole ({_fmt_complex(poles[0])}) is not in Re s < {region:.4g}")
    hinf, wpk = hinf_norm(F, Be, np.eye(q))
    if not hinf <= lam:
        failures.append(f"H-inf norm {hinf:.4g} exceeds lam = {lam:.4g}")
    return ObserverCertificate(
        P_eigs=P_eigs,
        poles=poles,
        region_abscissa=region,
        poles_in_region=in_region,
        decay_rate=decay,
        lam=float(lam),
        lam_lmi=lam_lmi,
        lmi10_max_eig=lmi10,
        lmi11_max_eig=lmi11,
        lmi11_by_interpretation=tuple(by_interp),
        hinf=hinf,
        hinf_frequency=wpk,
        LBBw_norm=float(np.linalg.norm(Be, 2)),
        interpretation=interpretation,
        holds=not failures,
        failures=tuple(failures),
    )


def _model(structure: Structure | None, W, V):
    s = paper_building() if structure is None else structure
    A, B = s.state_space()
    W = np.array(PAPER_W if W is None else W, dtype=float)
    V = np.array(PAPER_V if V is None else V, dtype=float)
    q = W.shape[0]
    if W.ndim != 2 or W.shape != (q, q):
        raise ValueError(f"W must be square, got shape {W.shape}")
    if V.shape != (s.n, q):
        raise ValueError(f"V must be {s.n}x{q} (storeys x exosystem states), got shape {V.shape}")
    for name, a in (("W", W), ("V", V)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} has a non-finite entry")
    return np.array(A), np.array(B), np.array(s.B_omega), W, V


def verify_observer(
    design_or_L,
    P=None,
    *,
    structure: Structure | None = None,
    W=None,
    V=None,
    Theta=None,
    lam: float | None = None,
    interpretation: str | None = None,
) -> ObserverCertificate:
    """Check Theorem 1 for a gain L and Lyapunov matrix P, independently of any solver.

    Parameters
    ----------
    design_or_L : ObserverDesign or (q, 2n) array_like
        A design (its own model, Θ, λ and interpretation are used unless overridden) or a gain L.
    P : (q, q) array_like, optional
        Required with a bare L.
    structure : Structure, optional
        Model of eq. (3) for a bare L. Default :func:`~dobc_mj.model.structure.paper_building`.
    W, V : array_like, optional
        Exosystem for a bare L. Default the paper's.
    Theta : (q,) array_like, optional
        Default the design's, or the paper's Θ.
    lam : float, optional
        λ to certify. Default the design's; for a bare L the smallest λ certified by (10), enlarged by
        1e-6 relative (so (10) is then tight by construction and the H∞ norm is the real test).
    interpretation : {"sym", "scalar_min", "scalar_max"}, optional
        Reading of Θ P in (11). Default the design's, or ``"sym"``.

    Returns
    -------
    ObserverCertificate
    """
    if isinstance(design_or_L, ObserverDesign):
        d = design_or_L
        if P is not None or structure is not None or W is not None or V is not None:
            raise TypeError("verify_observer(design) takes the model from the design; pass L and P to change it")
        A, B, Bw, W_, V_ = d.A, d.B, d.B_omega, d.W, d.V
        L, P = d.L, d.P
        Theta = d.Theta if Theta is None else Theta
        lam = d.lam if lam is None else lam
        interpretation = d.interpretation if interpretation is None else interpretation
    else:
        if P is None:
            raise TypeError("verify_observer(L, P): P is required with a bare gain L")
        A, B, Bw, W_, V_ = _model(structure, W, V)
        L = np.asarray(design_or_L, float)
        Theta = PAPER_THETA if Theta is None else Theta
        interpretation = "sym" if interpretation is None else interpretation
    if interpretation not in INTERPRETATIONS:
        raise ValueError(f"interpretation must be one of {INTERPRETATIONS}, got {interpretation!r}")
    if lam is None:
        lam = _smallest_lam(L, P, W_, V_, B, Bw) * (1 + 1e-6)
    return _certify(L, P, W=W_, V=V_, B=B, B_omega=Bw, Theta=Theta, lam=float(lam), interpretation=interpretation)


def _smallest_lam(L, P, W, V, B, Bw) -> float:
    F, Be = observer_error_matrices(W, B, V, np.asarray(L, float), Bw)
    Ps = _sym(np.asarray(P, float))
    X = _sym(Ps @ F + F.T @ Ps) + np.eye(W.shape[0])
    if _maxeig(X) >= 0:
        return math.inf
    PBe = Ps @ Be
    return math.sqrt(max(float(np.linalg.eigvalsh(_sym(PBe.T @ np.linalg.solve(-X, PBe)))[-1]), 0.0))


# ------------------------------------------------------------------------------------------- design
def design_observer_gain(
    structure: Structure | None = None,
    W=None,
    V=None,
    *,
    Theta=PAPER_THETA,
    interpretation: str = "sym",
    margin: float = DEFAULT_MARGIN,
    margin_P: float | None = None,
    solver: str = "CLARABEL",
    require_observable: bool = True,
    name: str | None = None,
) -> ObserverDesign:
    """Solve Theorem 1, eqs. (9)–(11): the gain L = P⁻¹ T with the smallest attenuation level λ.

    Parameters
    ----------
    structure : Structure, optional
        Nominal model of eq. (3). Default :func:`~dobc_mj.model.structure.paper_building`.
    W, V : array_like, optional
        Exosystem ξ̇ = W ξ, ω0 = V ξ. Default the paper's :data:`~dobc_mj.model.disturbance.PAPER_W`,
        :data:`~dobc_mj.model.disturbance.PAPER_V`.
    Theta : (q,) array_like or (q, q) diagonal, 1/s
        Θ of (11). Default the paper's diag(8, 10, 8, 6).
    interpretation : {"sym", "scalar_min", "scalar_max"}
        Reading of Θ P in (11) (module docstring).
    margin : float
        ε of (10) ⪯ −ε I and (11) ⪯ −ε I. It sets the floor λ ≥ √ε.
    margin_P : float, optional
        P ⪰ margin_P I. Default ``margin``.
    solver : str
        cvxpy solver name; default Clarabel (interior point). No fallback to another solver.
    require_observable : bool
        Check Assumption A2 first (default). ``False`` lets the LMIs decide (a detectable pair may still
        be feasible for a mild Θ).

    Returns
    -------
    ObserverDesign
        With its :class:`ObserverCertificate` already checked.

    Raises
    ------
    UnobservableError, ThetaError
        Bad input (ValueError subclasses).
    SolverUnavailableError, InfeasibleDesignError, CertificateError
        The SDP cannot be solved, has no solution, or its solution fails the a-posteriori check.

    Notes
    -----
    Only the columns of T that meet a non-zero row of B V or B Bω enter (10)–(11) (the velocity rows
    for eq. (3)); the others are fixed to 0, so L acts on ḋ only, as the paper's L. Those columns are
    scaled by max|B V| so the unknowns are O(1..10) although the masses are 1e6 kg.
    """
    import cvxpy as cp

    if interpretation not in INTERPRETATIONS:
        raise ValueError(f"interpretation must be one of {INTERPRETATIONS}, got {interpretation!r}")
    if not (np.isfinite(margin) and margin > 0):
        raise ValueError(f"margin must be positive, got {margin}")
    margin_P = margin if margin_P is None else float(margin_P)
    if not (np.isfinite(margin_P) and margin_P > 0):
        raise ValueError(f"margin_P must be positive, got {margin_P}")
    solver = solver.upper()
    if solver not in cp.installed_solvers():
        raise SolverUnavailableError(
            f"SDP solver {solver} is not installed (installed: {', '.join(cp.installed_solvers())}). "
            "Install it (Clarabel: `pip install clarabel`) or pass solver='CLARABEL'"
        )
    A, B, Bw, W, V = _model(structure, W, V)
    q = W.shape[0]
    th = _theta(Theta, q)
    Co = B @ V  # (2n, q): output matrix of the observed pair (W, B V)
    Do = B @ Bw  # (2n, p)
    if require_observable:
        check_observable(W, Co)
    active = np.flatnonzero(np.any(Co != 0, axis=1) | np.any(Do != 0, axis=1))
    g = float(np.max(np.abs(Co[active])))
    G, b = Co[active] / g, Do[active] / g  # T[:, active] = T̂ / g  ⇒  T B V = T̂ G, T B Bω = T̂ b
    p = b.shape[1]

    P = cp.Variable((q, q), symmetric=True)
    That = cp.Variable((q, active.size))
    mu = cp.Variable()
    TBV = That @ G
    Ups = P @ W + W.T @ P + TBV + TBV.T  # symmetric by construction; cvxpy is told via _sym below
    Ups = (Ups + Ups.T) / 2
    Tb = That @ b
    M10 = cp.bmat([[Ups + np.eye(q), Tb], [Tb.T, -mu * np.eye(p)]])
    M11 = Ups + _region_matrix(th, P, interpretation)
    M11 = (M11 + M11.T) / 2
    cons = [
        P >> margin_P * np.eye(q),
        (M10 + M10.T) / 2 << -margin * np.eye(q + p),
        M11 << -margin * np.eye(q),
    ]
    prob = cp.Problem(cp.Minimize(mu), cons)
    try:
        prob.solve(solver=solver)
    except cp.error.SolverError as exc:
        raise InfeasibleDesignError(f"{solver} failed on the LMIs (10)-(11): {exc}") from exc
    status = prob.status
    if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE, cp.UNBOUNDED, cp.UNBOUNDED_INACCURATE):
        raise InfeasibleDesignError(
            f"the LMIs (10)-(11) are infeasible ({solver}: {status}) for "
            f"Theta = diag({', '.join(f'{t:g}' for t in th)}) read as {interpretation!r}, margins {margin:g}: "
            "ask for a smaller Theta (a region closer to the imaginary axis), a weaker interpretation "
            "('scalar_min'), or check that (W, B V) is observable"
        )
    if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or P.value is None:
        raise InfeasibleDesignError(f"{solver} returned status {status!r} without a solution")
    Pv = _sym(np.array(P.value))
    Tv = np.zeros((q, A.shape[0]))
    Tv[:, active] = np.array(That.value) / g
    Lv = np.linalg.solve(Pv, Tv)
    mu_v = float(mu.value)
    lam = math.sqrt(max(mu_v, margin))
    at_margin = mu_v <= margin * (1 + _AT_MARGIN_RTOL)
    cert = _certify(Lv, Pv, W=W, V=V, B=B, B_omega=Bw, Theta=th, lam=lam, interpretation=interpretation)
    if not cert.holds:
        raise CertificateError(
            f"{solver} reported {status!r} but the certificate fails: {'; '.join(cert.failures)}. Try a larger "
            "margin or rescale the model"
        )
    notes = []
    if at_margin:
        notes.append(
            f"lam = {lam:.3g} is the floor sqrt(margin) = sqrt({margin:g}) set by (10) <= -margin*I, not by "
            f"the plant: L B Bw can be (almost) zeroed (here ||L B Bw|| = {cert.LBBw_norm:.2g}), decoupling the "
            f"observer from w1; the real H-inf norm is {cert.hinf:.2g}"
        )
    if status == cp.OPTIMAL_INACCURATE:
        notes.append("solver status optimal_inaccurate; the certificate was checked independently and holds")
    return ObserverDesign(
        L=Lv,
        P=Pv,
        T=Tv,
        lam=lam,
        Theta=th,
        solver=solver,
        status=status,
        margins=Margins(margin_P, margin, margin),
        interpretation=interpretation,
        lam_at_margin=bool(at_margin),
        certificate=cert,
        A=A,
        B=B,
        B_omega=Bw,
        W=W,
        V=V,
        name=name or f"LMI design (Theorem 1, {interpretation})",
        notes=tuple(notes),
    )


def paper_observer_design(structure: Structure | None = None, *, interpretation: str = "sym") -> ObserverDesign:
    """The P and L printed in Section 4, as a design verified like ours.

    λ is not printed: the preset uses the smallest λ for which the printed (P, L) satisfy (10), rounded up
    to 3 significant digits. L's second row has its missing leading zero restored (L = [0, L_right]).
    """
    A, B, Bw, W, V = _model(structure, None, None)
    lam_star = _smallest_lam(PAPER_L, PAPER_P, W, V, B, Bw)
    lam = _round_up(lam_star * (1 + 1e-6), 3)
    cert = _certify(
        PAPER_L, PAPER_P, W=W, V=V, B=B, B_omega=Bw, Theta=PAPER_THETA, lam=lam, interpretation=interpretation
    )
    notes = (
        f"lam is not printed in the paper; {lam:.3g} is the smallest lam certified by (10) for the printed P, L "
        f"({lam_star:.6g}) rounded up",
        "L's second row printed with 7 numbers: its leading zero is restored",
    )
    return ObserverDesign(
        L=PAPER_L,
        P=PAPER_P,
        T=PAPER_P @ PAPER_L,
        lam=lam,
        Theta=PAPER_THETA,
        solver="printed in the paper",
        status="printed",
        margins=None,
        interpretation=interpretation,
        lam_at_margin=False,
        certificate=cert,
        A=A,
        B=B,
        B_omega=Bw,
        W=W,
        V=V,
        name="paper's printed P, L (Section 4)",
        notes=notes,
    )


def compare_designs(ours: ObserverDesign, paper: ObserverDesign) -> DesignComparison:
    """Side-by-side of λ, λ certified by (10), H∞ norm, poles, ‖L B Bω‖, ‖L‖ and the certificates."""
    rows = []

    def row(label, fn):
        rows.append((label, fn(ours), fn(paper)))

    row("lam (design)", lambda d: f"{d.lam:.4g}" + (" (margin floor)" if d.lam_at_margin else ""))
    row("smallest lam by (10)", lambda d: f"{d.certificate.lam_lmi:.4g}")
    row("H-inf norm w1->e_xi", lambda d: f"{d.certificate.hinf:.3g}")
    row("||L B Bw||", lambda d: f"{d.certificate.LBBw_norm:.3g}")
    row("poles W+LBV", lambda d: ", ".join(_fmt_complex(p, 2) for p in d.poles))
    row("max Re(pole)", lambda d: f"{d.poles.real.max():.4g}")
    row("region bound (11)", lambda d: f"Re s < {d.certificate.region_abscissa:.4g} ({d.interpretation})")
    row("proved decay rate", lambda d: f"{d.certificate.decay_rate:.4g}")
    row("||L||_2", lambda d: f"{np.linalg.norm(d.L, 2):.4g}")
    row("cond(P)", lambda d: f"{d.certificate.P_eigs[-1] / d.certificate.P_eigs[0]:.3g}")
    row("certificate holds", lambda d: str(d.certificate.holds))
    return DesignComparison((ours.name, paper.name), tuple(rows))


# ---------------------------------------------------------------------------------------------- CLI
# ------------------------------------------------------------------------------------------ helpers
def _fmt_complex(z, digits: int = 4) -> str:
    z = complex(z)
    if abs(z.imag) < 1e-12 * max(1.0, abs(z)):
        return f"{z.real:.{digits}g}"
    return f"{z.real:.{digits}g}{'+' if z.imag >= 0 else '-'}{abs(z.imag):.{digits}g}j"


def _indent(text: str, k: int) -> str:
    return "\n".join(" " * k + line for line in text.splitlines())


def _round_up(x: float, digits: int) -> float:
    if not math.isfinite(x) or x <= 0:
        return x
    e = math.floor(math.log10(x)) - digits + 1
    return math.ceil(x / 10**e * (1 - 1e-12)) * 10**e
