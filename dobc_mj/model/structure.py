"""Linear n-storey structure: the matrices of eq. (1), modal analysis and the state space of eq. (3).

    M d̈ + C ḋ + K d = U + ω0 + Bω ω1                                    (1)
    ẋ = A x + B (U + ω0 + Bω ω1),  x = [d; ḋ]                           (3)

``d`` is the storey displacement relative to the ground (m); ``ω1`` is minus the ground acceleration (m/s²)
when ``Bω = M·1``, so ``Bω ω1`` is the usual effective earthquake force.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from dobc_mj.model.hysteresis import check_hysteresis

__all__ = ["Structure", "ModalAnalysis", "paper_building", "shear_building", "paper_hysteretic", "BUILDINGS", "building"]

_SYM_RTOL = 1e-12


def _as_matrix(name: str, value, n: int | None = None) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a square matrix of numbers, got {value!r}") from None
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"{name} must be a square matrix, got shape {a.shape}")
    if a.shape[0] < 1:
        raise ValueError(f"{name} must describe at least one storey, got shape {a.shape}")
    if n is not None and a.shape[0] != n:
        raise ValueError(f"{name} must be {n}x{n} like M, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise ValueError(f"{name} has a non-finite entry at {bad}: {a[bad]}")
    scale = max(np.max(np.abs(a)), np.finfo(float).tiny)
    asym = np.max(np.abs(a - a.T))
    if asym > _SYM_RTOL * scale:
        i, j = np.unravel_index(np.argmax(np.abs(a - a.T)), a.shape)
        raise ValueError(
            f"{name} must be symmetric: {name}[{i},{j}] = {a[i, j]:g} but {name}[{j},{i}] = {a[j, i]:g}"
        )
    a.setflags(write=False)
    return a


def _check_definite(name: str, a: np.ndarray, *, strict: bool) -> None:
    eig = np.linalg.eigvalsh(a)
    tol = 1e-12 * max(np.max(np.abs(eig)), np.finfo(float).tiny)
    if strict and eig[0] <= tol:
        raise ValueError(f"{name} must be positive definite; its smallest eigenvalue is {eig[0]:g}")
    if not strict and eig[0] < -tol:
        raise ValueError(f"{name} must be positive semi-definite; its smallest eigenvalue is {eig[0]:g}")


@dataclass(frozen=True)
class ModalAnalysis:
    """Undamped modes of (M, K) and the modal damping ratios they imply.

    Attributes
    ----------
    omega : (n,) ndarray, rad/s
        Undamped natural circular frequencies, ascending.
    frequencies : (n,) ndarray, Hz
    periods : (n,) ndarray, s
    shapes : (n, n) ndarray
        Mass-normalised mode shapes as columns (Φᵀ M Φ = I).
    damping_ratios : (n,) ndarray
        ζ_i = (Φᵀ C Φ)_ii / (2 ω_i); exact only when C is classical.
    """

    omega: np.ndarray
    frequencies: np.ndarray
    periods: np.ndarray
    shapes: np.ndarray
    damping_ratios: np.ndarray


@dataclass(frozen=True)
class Structure:
    """An n-storey linear structure, eq. (1).

    Parameters
    ----------
    M, C, K : (n, n) array_like
        Mass (kg), damping (N s/m) and stiffness (N/m) matrices. Symmetric and finite; M positive definite,
        C and K positive semi-definite.
    B_omega : (n,) or (n, p) array_like, optional
        Disturbance matrix Bω (kg when ω1 is an acceleration). Default ``M @ 1``: ω1 = −ẍg.
    heights : (n,) array_like, optional
        Storey heights h_i (m), used for drift ratios and drawings. Default 3 m each.
    name : str
    hysteresis : sequence of (Bilinear | BoucWen | None), optional
        Hysteretic storeys (:mod:`dobc_mj.model.hysteresis`): entry i replaces the storey spring k_i of a shear
        building (K tridiagonal, only storey 1 attached to the ground) by that law, with k_i as its initial
        stiffness; None entries stay linear. One model applies to every storey. Default: linear frame.
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    B_omega: np.ndarray | None = None
    heights: np.ndarray | None = None
    name: str = "structure"
    hysteresis: tuple | None = None
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        M = _as_matrix("M", self.M)
        n = M.shape[0]
        C = _as_matrix("C", self.C, n)
        K = _as_matrix("K", self.K, n)
        _check_definite("M", M, strict=True)
        _check_definite("C", C, strict=False)
        _check_definite("K", K, strict=False)
        if self.B_omega is None:
            Bw = M @ np.ones(n)
        else:
            try:
                Bw = np.array(self.B_omega, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"B_omega must be an array of numbers with {n} rows, got {self.B_omega!r}") from None
        if Bw.ndim == 1:
            Bw = Bw[:, None]
        if Bw.ndim != 2 or Bw.shape[0] != n:
            raise ValueError(f"B_omega must have {n} rows like M, got shape {Bw.shape}")
        if not np.all(np.isfinite(Bw)):
            raise ValueError("B_omega has a non-finite entry")
        try:
            h = np.full(n, 3.0) if self.heights is None else np.array(self.heights, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"heights must be {n} positive finite storey heights in m, got {self.heights!r}") from None
        if h.shape != (n,) or not np.all(np.isfinite(h)) or np.any(h <= 0):
            raise ValueError(f"heights must be {n} positive finite storey heights in m, got {h!r}")
        for a in (Bw, h):
            a.setflags(write=False)
        for key, value in (("M", M), ("C", C), ("K", K), ("B_omega", Bw), ("heights", h)):
            object.__setattr__(self, key, value)
        hyst = check_hysteresis(self.hysteresis, n)
        object.__setattr__(self, "hysteresis", hyst)
        if hyst is not None:
            self.storey_stiffness()  # raises unless K is a shear building

    @property
    def is_hysteretic(self) -> bool:
        """True when at least one storey has a hysteresis law."""
        return self.hysteresis is not None

    def storey_stiffness(self) -> np.ndarray:
        """(n,) N/m — k_i of a shear building: storey i between floors i−1 and i (floor 0 is the ground).

        Raises ``ValueError`` when K is not such a chain (a spring to the ground above storey 1, or between
        non-adjacent floors).
        """
        to_ground, links = self.spring_network("K")
        n = self.n
        bad = [(i, j) for (i, j) in links if j != i + 1]
        if bad:
            i, j = bad[0]
            raise ValueError(f"hysteretic storeys need a shear building: K links floors {i + 1} and {j + 1}")
        if np.any(to_ground[1:] != 0):
            i = int(np.argmax(to_ground[1:] != 0)) + 1
            raise ValueError(f"hysteretic storeys need a shear building: K has a spring from floor {i + 1} to the ground")
        k = np.array([to_ground[0]] + [links.get((i, i + 1), 0.0) for i in range(n - 1)])
        if self.hysteresis is not None:
            for i, hm in enumerate(self.hysteresis):
                if hm is not None and not k[i] > 0:
                    raise ValueError(f"hysteresis of storey {i + 1}: the storey has no stiffness in K (k = {k[i]:g} N/m)")
        return k

    def yield_drift(self) -> np.ndarray:
        """(n,) m — δ_y,i = F_y,i / k_i of the hysteretic storeys (inf for linear storeys)."""
        out = np.full(self.n, np.inf)
        if self.hysteresis is not None:
            k = self.storey_stiffness()
            for i, hm in enumerate(self.hysteresis):
                if hm is not None:
                    out[i] = hm.yield_force / k[i]
        return out

    def with_hysteresis(self, hysteresis, name: str | None = None) -> "Structure":
        """The same frame with the storey laws ``hysteresis`` (see the class docstring)."""
        return Structure(self.M, self.C, self.K, self.B_omega, self.heights, name or self.name, hysteresis)

    @property
    def n(self) -> int:
        """Number of storeys (degrees of freedom)."""
        return self.M.shape[0]

    def state_space(self) -> tuple[np.ndarray, np.ndarray]:
        """A (2n, 2n) and B (2n, n) of eq. (3), for x = [d; ḋ]."""
        if "ss" not in self._cache:
            n = self.n
            Minv = np.linalg.inv(self.M)
            A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ self.K, -Minv @ self.C]])
            B = np.vstack([np.zeros((n, n)), Minv])
            for a in (A, B):
                a.setflags(write=False)
            self._cache["ss"] = (A, B)
        return self._cache["ss"]

    def modal(self) -> ModalAnalysis:
        """Natural frequencies, mass-normalised mode shapes and modal damping ratios."""
        lam, phi = scipy.linalg.eigh(self.K, self.M)
        lam = np.clip(lam, 0.0, None)
        omega = np.sqrt(lam)
        with np.errstate(divide="ignore"):
            periods = np.where(omega > 0, 2 * np.pi / np.where(omega > 0, omega, 1.0), np.inf)
            zeta = np.where(omega > 0, np.diag(phi.T @ self.C @ phi) / (2 * np.where(omega > 0, omega, 1.0)), np.inf)
        # A deterministic sign: the largest component of each shape is positive.
        signs = np.sign(phi[np.argmax(np.abs(phi), axis=0), np.arange(self.n)])
        phi = phi * signs
        return ModalAnalysis(omega, omega / (2 * np.pi), periods, phi, zeta)

    def perturbed(self, factor: float, which: str = "MCK") -> "Structure":
        """The same structure with some matrices scaled by ``1 + factor``.

        Parameters
        ----------
        factor : float
            Relative change, e.g. −0.25 or +0.5.
        which : {"MCK", "KC", "M"}
            Which matrices are scaled (the paper leaves it open). Bω follows M (it is M·1 for an earthquake).
        """
        if not isinstance(which, str) or which.upper() not in {"MCK", "KC", "CK", "M"}:
            raise ValueError(f"perturbation 'which' must be one of MCK, KC, M; got {which!r}")
        which = which.upper()
        if isinstance(factor, bool) or not isinstance(factor, numbers.Real):
            raise ValueError(f"perturbation factor must be a number > -1, got {factor!r}")
        if not factor > -1 or not math.isfinite(factor):
            raise ValueError(f"perturbation factor must be > -1 (matrices stay positive), got {factor}")
        s = 1.0 + factor
        m_s = s if "M" in which else 1.0
        kc_s = s if "K" in which else 1.0
        hyst = None
        if self.hysteresis is not None:  # the yield drift is a property of the storey: strength follows K
            hyst = tuple(None if hm is None else hm.scaled(kc_s) for hm in self.hysteresis)
        return Structure(
            self.M * m_s,
            self.C * kc_s,
            self.K * kc_s,
            self.B_omega * m_s,
            self.heights,
            f"{self.name} ({which} {factor:+.0%})",
            hyst,
        )

    def spring_network(self, matrix: str = "K") -> tuple[np.ndarray, dict[tuple[int, int], float]]:
        """Decompose K or C into elements to ground and between storeys.

        Returns ``(to_ground, links)``: ``to_ground[i]`` is the row sum (element from storey i to the ground)
        and ``links[(i, j)] = -X[i, j]`` for i < j (element between storeys i and j, 0-based). Raises
        ``ValueError`` when the matrix cannot be built from such elements (positive off-diagonal entry or
        negative row sum).
        """
        X = {"K": self.K, "C": self.C}[matrix]
        scale = max(np.max(np.abs(X)), np.finfo(float).tiny)
        tol = 1e-12 * scale
        n = self.n
        links = {}
        for i in range(n):
            for j in range(i + 1, n):
                if X[i, j] > tol:
                    raise ValueError(
                        f"{matrix}[{i},{j}] = {X[i, j]:g} > 0: a positive off-diagonal entry cannot be realised "
                        "by springs/dampers between storeys"
                    )
                if X[i, j] < -tol:
                    links[(i, j)] = -X[i, j]
        to_ground = X.sum(axis=1)
        for i in range(n):
            if to_ground[i] < -tol:
                raise ValueError(
                    f"row {i} of {matrix} sums to {to_ground[i]:g} < 0: it would need a negative "
                    "spring/damper to the ground"
                )
        to_ground = np.where(np.abs(to_ground) <= tol, 0.0, to_ground)
        return to_ground, links


def shear_building(masses, stiffnesses, dampings, *, ground_dampers=None, heights=None, name="shear building"):
    """Build a shear-type structure from storey properties.

    Parameters
    ----------
    masses : (n,) array_like, kg
    stiffnesses : (n,) array_like, N/m
        ``k_i`` connects storey i to storey i−1 (storey 0 is the ground).
    dampings : (n,) array_like, N s/m
        ``c_i`` likewise.
    ground_dampers : (n,) array_like, N s/m, optional
        Extra dampers from each storey directly to the ground.
    """
    m = np.asarray(masses, float)
    k = np.asarray(stiffnesses, float)
    c = np.asarray(dampings, float)
    n = m.size
    if k.shape != (n,) or c.shape != (n,):
        raise ValueError(f"masses, stiffnesses and dampings must all have {n} entries")

    def chain(v):
        X = np.zeros((n, n))
        for i in range(n):
            X[i, i] += v[i]
            if i > 0:
                X[i - 1, i - 1] += v[i]
                X[i, i - 1] -= v[i]
                X[i - 1, i] -= v[i]
        return X

    C = chain(c)
    if ground_dampers is not None:
        C = C + np.diag(np.asarray(ground_dampers, float))
    return Structure(np.diag(m), C, chain(k), heights=heights, name=name)


def paper_building() -> Structure:
    """The paper's four-storey shear frame (Section 4; see docs for the corrected typos).

    m = (2.1, 2.1, 1.05, 1.05)·1e6 kg, k = (0.7, 0.7, 0.35, 0.35)·1e9 N/m, c_i = 1.575e6 N s/m and an
    extra 1.575e6 N s/m damper from storey 4 to the ground (C[4,4] = 3.15e6). Storey heights are not in
    the paper: 3 m each (documented default).
    """
    c = 1.575e6
    return shear_building(
        [2.1e6, 2.1e6, 1.05e6, 1.05e6],
        [0.7e9, 0.7e9, 0.35e9, 0.35e9],
        [c, c, c, c],
        ground_dampers=[0.0, 0.0, 0.0, c],
        name="paper four-storey frame",
    )


#: Yield drift ratio of the paper's building when it is given hysteretic storeys (the paper's frame is linear;
#: this is the testbed's documented choice): δ_y = 0.5 % of the 3 m storey height = 15 mm, i.e. storey
#: strengths F_y,i = k_i δ_y = 10.5, 10.5, 5.25, 5.25 MN (base shear coefficient 0.17).
PAPER_YIELD_DRIFT_RATIO = 0.005
#: Post-yield stiffness ratio of the paper's hysteretic variants.
PAPER_HARDENING_RATIO = 0.1


def paper_hysteretic(kind: str = "bilinear", *, yield_drift_ratio: float = PAPER_YIELD_DRIFT_RATIO,
                     hardening_ratio: float = PAPER_HARDENING_RATIO, n: float = 2.0) -> Structure:
    """The paper's frame with every storey hysteretic (``kind`` ``"bilinear"`` or ``"bouc-wen"``).

    Storey i yields at the drift ratio ``yield_drift_ratio`` (F_y,i = k_i h_i · ratio) with post-yield
    stiffness ratio ``hardening_ratio``; Bouc–Wen uses A = 1, β = γ = 1/2 and sharpness ``n``.
    """
    from dobc_mj.model.hysteresis import Bilinear, BoucWen

    base = paper_building()
    k = base.storey_stiffness()
    fy = k * base.heights * yield_drift_ratio
    if kind == "bilinear":
        models = [Bilinear(float(f), hardening_ratio) for f in fy]
    elif kind == "bouc-wen":
        models = [BoucWen(float(f), hardening_ratio, n=n) for f in fy]
    else:
        raise ValueError(f"hysteresis kind must be 'bilinear' or 'bouc-wen', got {kind!r}")
    return base.with_hysteresis(models, f"paper four-storey frame, {kind} storeys")


#: Named buildings for the CLI (``--building``).
BUILDINGS = {
    "paper": paper_building,
    "paper-bilinear": lambda: paper_hysteretic("bilinear"),
    "paper-bouc-wen": lambda: paper_hysteretic("bouc-wen"),
}


def building(name: str) -> Structure:
    """A building of :data:`BUILDINGS` by name."""
    try:
        return BUILDINGS[name]()
    except KeyError:
        raise ValueError(f"unknown building {name!r}; choose one of {', '.join(BUILDINGS)}") from None
