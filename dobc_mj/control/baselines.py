"""Baseline controllers for the comparison with DOBC+TSMC: LQR, H∞ state feedback and DOBC+LQR (no mujoco).

All three are static full-state feedbacks designed on the nominal model (3), ẋ = A x + B (U + ω0 + Bω ω1),
x = [d; ḋ] relative to the ground, and sampled by the plant with a zero-order hold at the control period:

    LQRController        U = −K_lqr x                      (continuous-time LQR, :func:`design_lqr`)
    HinfStateFeedback    U = K_h x                         (bounded-real LMI, :func:`design_hinf_state_feedback`)
    DOBCLQRController    U = −K_lqr x − ω̂0                (reduced-order observer (6)–(7) + LQR)

Both designs run in scaled units (forces in units of one storey mass × 1 m/s², states x̃ = [ω_ref d; ḋ],
excitation in g) so that the Riccati equation and the LMI have O(1…1e2) entries; gains are returned in SI.
The default weights are tuned so that the peak total control force under El Centro 1940 N-S is about 15 % of
the paper building's weight (see docs/baselines.md for the numbers and the reasoning).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import control
import cvxpy as cp
import numpy as np
import scipy.linalg

from dobc_mj.control.base import CompiledLaw, Controller
from dobc_mj.model.units import G
from dobc_mj.model.disturbance import PAPER_V, PAPER_W
from dobc_mj.model.structure import Structure
from dobc_mj.control.systems import hinf_norm

__all__ = [
    "DEFAULT_LQR_R",
    "DEFAULT_THETA_REF",
    "DEFAULT_RHO",
    "G",
    "LQRDesign",
    "HinfDesign",
    "default_lqr_weights",
    "design_lqr",
    "hinf_performance_output",
    "design_hinf_state_feedback",
    "hinf_norm",
    "LQRController",
    "HinfStateFeedback",
    "DOBCLQRController",
    "LQGController",
    "DEFAULT_AMD_LQR_R",
    "default_amd_lqr_weights",
    "design_lqr_amd",
    "AMDLQRController",
]

#: Standard gravity, m/s². The H∞ excitation channel is ω1 in g.
#: Default LQR control weight r (R = r·I), m/N. 1/r = 3.3e7 N/m ≈ k4/10: holding a force U costs as much as the
#: strain energy of a spring of stiffness 1/r stretched by r·U. Gives ≈15 % of the weight under El Centro.
DEFAULT_LQR_R = 3e-8
#: Default drift-ratio scale of the H∞ performance output (0.5 %, a common serviceability limit).
DEFAULT_THETA_REF = 0.005
#: Default control-force scale of the H∞ output, as a fraction of each storey's weight m_i g.
DEFAULT_RHO = 0.06


# ----------------------------------------------------------------------------------------------------------
# scaling and validation
# ----------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Scaling:
    """x̃ = T x, U = s_u ũ, ω1 = s_w ω̃ (T = blkdiag(ω_ref I, I), s_u = mean storey mass × 1 m/s², s_w = g)."""

    T: np.ndarray
    T_inv: np.ndarray
    s_u: float
    s_w: float


def _scaling(structure: Structure) -> _Scaling:
    n = structure.n
    lam = scipy.linalg.eigh(structure.K, structure.M, eigvals_only=True)
    omega_ref = float(np.sqrt(lam[-1])) if lam[-1] > 0 else 1.0
    T = scipy.linalg.block_diag(omega_ref * np.eye(n), np.eye(n))
    T_inv = scipy.linalg.block_diag(np.eye(n) / omega_ref, np.eye(n))
    return _Scaling(T, T_inv, float(np.trace(structure.M) / n), G)


def _weight(name: str, value, size: int, *, definite: bool) -> np.ndarray:
    a = np.array(value, dtype=float)
    if a.shape != (size, size):
        raise ValueError(f"{name} must be {size}x{size}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} has a non-finite entry")
    scale = max(np.max(np.abs(a)), np.finfo(float).tiny)
    if np.max(np.abs(a - a.T)) > 1e-10 * scale:
        i, j = np.unravel_index(np.argmax(np.abs(a - a.T)), a.shape)
        raise ValueError(f"{name} must be symmetric: {name}[{i},{j}] = {a[i, j]:g} but {name}[{j},{i}] = {a[j, i]:g}")
    a = (a + a.T) / 2
    eig = np.linalg.eigvalsh(a)
    if definite and eig[0] <= 1e-12 * scale:
        raise ValueError(f"{name} must be positive definite; its smallest eigenvalue is {eig[0]:g}")
    if not definite and eig[0] < -1e-10 * scale:
        raise ValueError(f"{name} must be positive semi-definite; its smallest eigenvalue is {eig[0]:g}")
    a.setflags(write=False)
    return a


def _frozen(*arrays):
    for a in arrays:
        a.setflags(write=False)


# ----------------------------------------------------------------------------------------------------------
# LQR
# ----------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LQRDesign:
    """Continuous-time LQR minimising ∫ xᵀQx + UᵀRU dt on the nominal (A, B).

    Attributes
    ----------
    K : (n, 2n) ndarray
        U = −K x; columns 0…n−1 in N/m, n…2n−1 in N s/m.
    P : (2n, 2n) ndarray
        Stabilising solution of AᵀP + PA − PBR⁻¹BᵀP + Q = 0 (SI: J/m², …).
    poles : (2n,) complex ndarray, 1/s
        eig(A − BK).
    Q : (2n, 2n) ndarray
    R : (n, n) ndarray, m/N (J/N²)
    riccati_residual : float
        max(‖AᵀP + PA − PBR⁻¹BᵀP + Q‖ / ‖Q‖, ‖K − R⁻¹BᵀP‖ / ‖K‖) (max-abs norms), checked after
        solving.
    """

    K: np.ndarray
    P: np.ndarray
    poles: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    riccati_residual: float


def default_lqr_weights(structure: Structure, r: float = DEFAULT_LQR_R) -> tuple[np.ndarray, np.ndarray]:
    """Default LQR weights: structural energy against control force.

    Q = blkdiag(K, M), so xᵀQx = dᵀKd + ḋᵀMḋ is twice the structure's strain + kinetic energy (J), and
    R = r·I (m/N).

    Parameters
    ----------
    structure : Structure
    r : float, m/N
        Control weight; default :data:`DEFAULT_LQR_R`.

    Returns
    -------
    Q : (2n, 2n) ndarray
    R : (n, n) ndarray
    """
    if not (np.isfinite(r) and r > 0):
        raise ValueError(f"LQR control weight r must be a positive finite number in m/N, got {r}")
    return scipy.linalg.block_diag(structure.K, structure.M), float(r) * np.eye(structure.n)


def design_lqr(structure: Structure, Q=None, R=None) -> LQRDesign:
    """Continuous-time LQR gain on the nominal (A, B) of eq. (3) with ``control.lqr``.

    Solved in scaled units (see module docstring) and mapped back to SI; the Riccati residual, P ≻ 0 and
    the closed-loop poles are checked in SI afterwards.

    Parameters
    ----------
    structure : Structure
    Q : (2n, 2n) array_like, optional
        State weight, symmetric PSD (SI: N/m on d, kg on ḋ). Default from :func:`default_lqr_weights`.
    R : (n, n) array_like, optional
        Control weight, symmetric PD, m/N. Default from :func:`default_lqr_weights`.
    """
    n = structure.n
    Q0, R0 = default_lqr_weights(structure)
    Q = _weight("Q", Q0 if Q is None else Q, 2 * n, definite=False)
    R = _weight("R", R0 if R is None else R, n, definite=True)
    A, B = structure.state_space()
    return _solve_lqr(A, B, Q, R, _scaling(structure))


def _solve_lqr(A, B, Q, R, sc: _Scaling) -> LQRDesign:
    """The LQR of (A, B, Q, R) solved in the scaled units ``sc`` and checked a posteriori in SI."""
    c = sc.s_u  # cost scale: makes the scaled Q of the default weights O(1)
    At = sc.T @ A @ sc.T_inv
    Bt = sc.T @ B * sc.s_u
    Qt = sc.T_inv.T @ Q @ sc.T_inv / c
    Rt = R * sc.s_u**2 / c
    Kt, Pt, _ = control.lqr(At, Bt, (Qt + Qt.T) / 2, (Rt + Rt.T) / 2)
    K = sc.s_u * np.asarray(Kt) @ sc.T  # ũ = −K̃ x̃ with U = s_u ũ, x̃ = T x
    P = sc.T.T @ np.asarray(Pt) @ sc.T * c
    P = (P + P.T) / 2
    res = A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T @ P) + Q
    residual = float(np.max(np.abs(res)) / max(np.max(np.abs(Q)), np.finfo(float).tiny))
    gain_error = float(np.max(np.abs(K - np.linalg.solve(R, B.T @ P))) / max(np.max(np.abs(K)), np.finfo(float).tiny))
    residual = max(residual, gain_error)
    poles = np.linalg.eigvals(A - B @ K)
    if residual > 1e-6 or np.max(poles.real) >= 0 or np.linalg.eigvalsh(P)[0] <= 0:
        raise ValueError(
            f"LQR design failed its a-posteriori check: Riccati residual {residual:.2e}, "
            f"max Re(pole) {np.max(poles.real):.3g} 1/s, min eig(P) {np.linalg.eigvalsh(P)[0]:.3g} "
            "(is (A, B) stabilisable and (Q, A) detectable?)"
        )
    _frozen(K, P, poles, Q, R)
    return LQRDesign(K, P, poles, Q, R, residual)


# ----------------------------------------------------------------------------------------------------------
# LQR of an active mass damper
# ----------------------------------------------------------------------------------------------------------

#: Default control weight of the AMD's LQR, m/N (R = r): see :func:`default_amd_lqr_weights`.
DEFAULT_AMD_LQR_R = 3e-8
#: Default stroke weight of the AMD's LQR, as a multiple of m_a ω_1² (a spring tuned to the first mode).
DEFAULT_AMD_STROKE_WEIGHT = 1.0


def default_amd_lqr_weights(structure: Structure, devices, r: float = DEFAULT_AMD_LQR_R,
                            stroke_weight: float = DEFAULT_AMD_STROKE_WEIGHT) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Default weights of the AMD's LQR on q = [d; x_a], x = [q; q̇].

    Q = blkdiag(K, k_s, M, 0): the building's strain and kinetic energy (relative to the ground, as
    :func:`default_lqr_weights`) plus the AMD's stroke x_a weighted by a spring k_s = ``stroke_weight`` · m_a ω_1²
    (ω_1 the building's first mode); R = r (m/N), the same force price as the storey LQR.

    With the default AMD (1 % of the building's mass, no spring) on El Centro 1940 (31 s, no ω0) these give
    J1 = 0.68, a peak force of 4.5 % of the building's weight and a peak stroke of 0.43 m; a stroke weight of
    0.3 gives J1 = 0.59 for 0.61 m and 5.4 % (the trade-off the default leans to the stroke side of).
    """
    if not (np.isfinite(r) and r > 0) or not (np.isfinite(stroke_weight) and stroke_weight > 0):
        raise ValueError(f"AMD LQR weights r and stroke_weight must be positive, got {r!r} and {stroke_weight!r}")
    w1 = float(structure.modal().omega[0])
    k_s = stroke_weight * devices.amd_mass(structure) * w1 * w1
    Kq = scipy.linalg.block_diag(structure.K, [[k_s]])
    Mq = scipy.linalg.block_diag(structure.M, [[0.0]])
    return scipy.linalg.block_diag(Kq, Mq), np.array([[float(r)]])


def design_lqr_amd(structure: Structure, devices, Q=None, R=None) -> LQRDesign:
    """Continuous-time LQR of the AMD force f on the augmented model (building + AMD).

    The model is :meth:`ActuatorSpec.augmented <dobc_mj.model.devices.ActuatorSpec.augmented>` (n + 1 DOFs,
    q = [d; x_a], x_a relative to the roof), its input the AMD force alone (column n + 1 of its B). Solved
    with ``control.lqr`` in scaled units and checked as :func:`design_lqr`.

    Parameters
    ----------
    structure : Structure
        The nominal building.
    devices : ActuatorSpec
        ``placement="amd"``: its mass ratio, frequency and damping.
    Q : (2n + 2, 2n + 2) array_like, optional
    R : (1, 1) array_like, optional, m/N
        Default :func:`default_amd_lqr_weights`.

    Returns
    -------
    LQRDesign
        K (1, 2n + 2): f = −K [d; x_a; ḋ; ẋ_a].
    """
    aug = devices.augmented(structure)
    n1 = aug.n
    Q0, R0 = default_amd_lqr_weights(structure, devices)
    Q = _weight("Q", Q0 if Q is None else Q, 2 * n1, definite=False)
    R = _weight("R", R0 if R is None else R, 1, definite=True)
    A, B = aug.state_space()
    return _solve_lqr(A, B[:, n1 - 1 :], Q, R, _scaling(aug))


class AMDLQRController(Controller):
    """LQR of an active mass damper on the roof: f = −K [d; x_a; ḋ; ẋ_a] (see :func:`design_lqr_amd`).

    It commands the device itself (:attr:`commands` = ``"devices"``: f (1,) N, the force on the AMD's mass,
    the roof taking −f) and reads the AMD's stroke and velocity relative to the roof from the model's sensors
    ``amd_disp`` / ``amd_vel`` (:attr:`wants`). The building's d, ḋ are the call's (full-state feedback).

    Parameters
    ----------
    structure : Structure
        Nominal building.
    devices : ActuatorSpec, optional
        The AMD (``placement="amd"``); default ``ActuatorSpec(placement="amd")`` (1 % of the building's mass,
        no spring).
    Q, R : optional
        LQR weights (:func:`default_amd_lqr_weights`).
    """

    name = "lqr-amd"
    commands = "devices"
    wants = ("amd_disp", "amd_vel")

    def __init__(self, structure: Structure, devices=None, Q=None, R=None):
        from dobc_mj.model.devices import ActuatorSpec

        self.devices = ActuatorSpec(placement="amd") if devices is None else devices
        if self.devices.placement != "amd":
            raise ValueError(f"lqr-amd drives an active mass damper: devices.placement must be 'amd', "
                             f"got {self.devices.placement!r}")  # fmt: skip
        self.n = n = structure.n
        self.design = design_lqr_amd(structure, self.devices, Q, R)
        K = np.asarray(self.design.K, float)
        self._Kq, self._Kv = K[:, : n + 1].copy(), K[:, n + 1 :].copy()
        self._amd = np.zeros(2)
        self._f = np.zeros(1)

    def reset(self, dt: float) -> None:
        super().reset(dt)
        self._amd = np.zeros(2)
        self._f = np.zeros(1)

    def measure(self, readings) -> None:
        self._amd = np.array([readings["amd_disp"][0], readings["amd_vel"][0]], float)

    def __call__(self, t, d, d_dot):
        q = np.append(np.asarray(d, float), self._amd[0])
        v = np.append(np.asarray(d_dot, float), self._amd[1])
        self._f = -(self._Kq @ q + self._Kv @ v)
        return self._f.copy()

    def diagnostics(self):
        return {"f": self._f.copy(), "amd": self._amd.copy()}


# ----------------------------------------------------------------------------------------------------------
# H∞ state feedback
# ----------------------------------------------------------------------------------------------------------


def hinf_performance_output(
    structure: Structure, theta_ref: float = DEFAULT_THETA_REF, rho: float = DEFAULT_RHO
) -> tuple[np.ndarray, np.ndarray]:
    """Performance output z = Cz x + Dz U of the H∞ design (2n entries, dimensionless).

    z_i = (d_i − d_{i−1}) / (h_i θ_ref) for the storey drifts (d_0 = 0: the ground), then
    z_{n+i} = U_i / (ρ m_i g) for the control forces. With ω1 measured in g, γ = 1 would mean that a
    1 g harmonic excitation at the worst frequency produces at most a drift ratio θ_ref together with forces
    ρ·(storey weight), in the root-sum-square sense.

    Parameters
    ----------
    structure : Structure
    theta_ref : float
        Drift-ratio scale (dimensionless, e.g. 0.005).
    rho : float
        Force scale as a fraction of each storey's weight.

    Returns
    -------
    Cz : (2n, 2n) ndarray, 1/m and s/m
    Dz : (2n, n) ndarray, 1/N
    """
    for name, v in (("theta_ref", theta_ref), ("rho", rho)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"H∞ output scale {name} must be a positive finite number, got {v}")
    n = structure.n
    D = np.eye(n) - np.eye(n, k=-1)  # drift_i = d_i − d_{i−1}
    Cz = np.zeros((2 * n, 2 * n))
    Cz[:n, :n] = D / (structure.heights[:, None] * theta_ref)
    Dz = np.zeros((2 * n, n))
    Dz[n:, :] = np.diag(1.0 / (rho * np.diag(structure.M) * G))
    return Cz, Dz


@dataclass(frozen=True)
class HinfDesign:
    """H∞ state feedback U = K x for ẋ = Ax + BU + BBω ω1, z = Cz x + Dz U, with ω1 in g.

    Attributes
    ----------
    K : (n, 2n) ndarray
        U = K x (note the sign: +K, the LMI convention); N/m on d, N s/m on ḋ.
    gamma : float
        LMI bound: ‖T_zω‖∞ < γ (z dimensionless, ω1 in g).
    hinf_norm : float
        Closed-loop ‖T_zω‖∞ computed afterwards by :func:`hinf_norm` (solver-independent).
    omega_peak : float, rad/s
        Frequency of that peak.
    poles : (2n,) complex ndarray, 1/s
        eig(A + BK).
    Cz : (2n, 2n) ndarray
    Dz : (2n, n) ndarray
    theta_ref, rho : float
        Output scales (see :func:`hinf_performance_output`).
    Y : (2n, 2n) ndarray
        Lyapunov variable of the LMI in scaled state units (x̃ = [ω_ref d; ḋ]).
    lmi_max_eig : float
        Largest eigenvalue of the bounded-real LMI matrix at the solution (must be < 0).
    margin : float
        Margin used for the strict inequalities.
    solver, status : str
    """

    K: np.ndarray
    gamma: float
    hinf_norm: float
    omega_peak: float
    poles: np.ndarray
    Cz: np.ndarray
    Dz: np.ndarray
    theta_ref: float
    rho: float
    Y: np.ndarray
    lmi_max_eig: float
    margin: float
    solver: str
    status: str


def _bounded_real_lmi(At, Bt, B1, Czt, Dzt, Y, Z, gamma):
    """The bounded-real LMI matrix, symmetric by construction.

    [[AY + YAᵀ + BZ + ZᵀBᵀ, B1, (CzY + DzZ)ᵀ], [B1ᵀ, −γI, 0], [CzY + DzZ, 0, −γI]]
    """
    p, nz = B1.shape[1], Czt.shape[0]
    S = At @ Y + Bt @ Z
    CY = Czt @ Y + Dzt @ Z
    M = cp.bmat(
        [
            [S + S.T, B1, CY.T],
            [B1.T, -gamma * np.eye(p), np.zeros((p, nz))],
            [CY, np.zeros((nz, p)), -gamma * np.eye(nz)],
        ]
    )
    return (M + M.T) / 2


def design_hinf_state_feedback(
    structure: Structure,
    gamma: float | None = None,
    theta_ref: float = DEFAULT_THETA_REF,
    rho: float = DEFAULT_RHO,
    margin: float = 1e-6,
) -> HinfDesign:
    """H∞ state-feedback gain from the bounded-real LMI (cvxpy + CLARABEL).

    With Y = Yᵀ ≻ 0 and Z, K = Z Y⁻¹ gives ‖T_zω‖∞ < γ for the closed loop
    (A + BK, BBω, Cz + Dz K) when

        [[AY + YAᵀ + BZ + ZᵀBᵀ, BBω, (CzY + DzZ)ᵀ],
         [(BBω)ᵀ,               −γI,  0          ],
         [CzY + DzZ,            0,    −γI        ]] ≺ 0.

    Parameters
    ----------
    structure : Structure
        Nominal model; Bω from it, ω1 in g.
    gamma : float, optional
        None: minimise γ. A number: among the gains certified for that γ take the one with the smallest
        ‖Z‖_F (scaled units), i.e. a gentler, lower-effort controller; ValueError if γ is not achievable.
    theta_ref, rho : float
        Output scales, see :func:`hinf_performance_output`.
    margin : float
        Strict inequalities become ``≼ −margin·I`` / ``Y ≽ margin·I`` (scaled units, entries O(1…1e2)).

    Returns
    -------
    HinfDesign
        Verified a posteriori: Y ≻ 0 and LMI ≺ 0 by ``eigvalsh``, closed-loop poles in the open left half
        plane, and :func:`hinf_norm` of the closed loop ≤ γ·(1 + 1e-6).
    """
    if gamma is not None and not (np.isfinite(gamma) and gamma > 0):
        raise ValueError(f"gamma must be a positive finite number (or None to minimise it), got {gamma}")
    if not (np.isfinite(margin) and margin > 0):
        raise ValueError(f"margin must be positive, got {margin}")
    n = structure.n
    A, B = structure.state_space()
    Cz, Dz = hinf_performance_output(structure, theta_ref, rho)
    sc = _scaling(structure)
    At = sc.T @ A @ sc.T_inv
    Bt = sc.T @ B * sc.s_u
    B1 = sc.T @ B @ structure.B_omega * sc.s_w
    Czt = Cz @ sc.T_inv
    Dzt = Dz * sc.s_u
    N, p, nz = 2 * n, B1.shape[1], Cz.shape[0]

    Y = cp.Variable((N, N), symmetric=True)
    Z = cp.Variable((n, N))
    g = cp.Variable() if gamma is None else float(gamma)
    lmi = _bounded_real_lmi(At, Bt, B1, Czt, Dzt, Y, Z, g)
    cons = [lmi << -margin * np.eye(N + p + nz), Y >> margin * np.eye(N)]
    # Fixed γ: the least-effort certificate (smallest ‖Z‖_F) rather than an arbitrary feasible point.
    prob = cp.Problem(cp.Minimize(g) if gamma is None else cp.Minimize(cp.norm(Z, "fro")), cons)
    try:
        with warnings.catch_warnings():  # "solution may be inaccurate": the result is verified below anyway
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        raise ValueError(f"H∞ LMI: CLARABEL failed ({exc})") from exc
    if prob.status not in ("optimal", "optimal_inaccurate") or Y.value is None:
        what = "minimising γ" if gamma is None else f"at γ = {gamma}"
        raise ValueError(f"H∞ LMI infeasible {what}: solver status {prob.status!r}")

    Yv = (Y.value + Y.value.T) / 2
    Zv = Z.value
    g_val = float(g.value) if gamma is None else float(gamma)
    lmi_val = _bounded_real_lmi(At, Bt, B1, Czt, Dzt, Yv, Zv, g_val).value
    lmi_max = float(np.linalg.eigvalsh(lmi_val)[-1])
    y_min = float(np.linalg.eigvalsh(Yv)[0])
    Kt = np.linalg.solve(Yv.T, Zv.T).T  # Z Y⁻¹
    K = sc.s_u * Kt @ sc.T
    poles = np.linalg.eigvals(A + B @ K)
    problems = []
    if y_min <= 0:
        problems.append(f"min eig(Y) = {y_min:.3g} ≤ 0")
    if lmi_max >= 0:
        problems.append(f"max eig(LMI) = {lmi_max:.3g} ≥ 0")
    if np.max(poles.real) >= 0:
        problems.append(f"closed-loop pole with Re = {np.max(poles.real):.3g} ≥ 0")
    if problems:
        raise ValueError("H∞ design failed its a-posteriori check: " + "; ".join(problems))
    # Independent certificate: the Hamiltonian norm computation in SI units (ω1 in g).
    norm, w_peak = hinf_norm(A + B @ K, B @ structure.B_omega * G, Cz + Dz @ K)
    if norm > g_val * (1 + 1e-6):
        raise ValueError(f"H∞ design failed its a-posteriori check: ‖T_zω‖∞ = {norm:.6g} > γ = {g_val:.6g}")
    _frozen(K, poles, Cz, Dz, Yv)
    return HinfDesign(
        K, g_val, norm, w_peak, poles, Cz, Dz, float(theta_ref), float(rho), Yv, lmi_max, float(margin),
        "CLARABEL", str(prob.status),
    )


# ----------------------------------------------------------------------------------------------------------
# controllers
# ----------------------------------------------------------------------------------------------------------


class _StateFeedback(Controller):
    """U = F_d d + F_v ḋ with precomputed (n, n) blocks of a gain F (U = F x)."""

    def __init__(self, F: np.ndarray):
        F = np.asarray(F, dtype=float)
        self.n = F.shape[0]
        self._Fd = np.ascontiguousarray(F[:, : self.n])
        self._Fv = np.ascontiguousarray(F[:, self.n :])
        self._U = np.zeros(self.n)

    def _check(self, d, d_dot):
        if d.shape != (self.n,) or d_dot.shape != (self.n,):
            raise ValueError(f"{self.name}: d and d_dot must have shape ({self.n},), got {d.shape} and {d_dot.shape}")

    def _feedback(self, d, d_dot):
        d = np.asarray(d, dtype=float)
        d_dot = np.asarray(d_dot, dtype=float)
        self._check(d, d_dot)
        return self._Fd @ d + self._Fv @ d_dot

    def reset(self, dt: float) -> None:
        super().reset(dt)
        self._U = np.zeros(self.n)

    def __call__(self, t, d, d_dot):
        self._U = self._feedback(d, d_dot)
        return self._U.copy()

    def diagnostics(self):
        return {"U": self._U.copy()}

    # -- the compiled law (kind "linear": U = F_d d + F_v ḋ − ω̂0; the simulation's kernel runs it) ----------
    def _observer_for_kernel(self):
        """The observer the kernel inlines (None: no observer)."""
        return None

    def _compilable(self) -> bool:
        """Exactly this family's law (a subclass that changes the call runs from Python) after :meth:`reset`."""
        cls = type(self)
        return cls.__call__ is _StateFeedback.__call__ and cls._feedback is _StateFeedback._feedback and hasattr(self, "dt")

    def compiled_law(self) -> CompiledLaw | None:
        """Kind ``"linear"``: ``(F_d, F_v, has observer, H, V)``; the kernel state is ``[ξ̂ (q), x_{k−1} (2n),
        U held (n)]`` as for the TSMC kernel. None for a subclass that changes the law."""
        if not self._compilable():
            return None
        n, obs = self.n, self._observer_for_kernel()
        if obs is None:
            H, V = np.zeros((0, 0)), np.zeros((n, 0))
        else:
            H = np.ascontiguousarray(np.hstack([obs.Phi, obs.H_k, obs.H_k1, obs.Gamma_U]))
            V = np.ascontiguousarray(obs.V)
        rows = {"U": n, "omega0_hat": n} | ({"xi_hat": obs.q} if obs is not None else {})
        return CompiledLaw("linear", (self._Fd, self._Fv, obs is not None, H, V), rows)

    def export_state(self) -> tuple[bool, np.ndarray]:
        return False, np.zeros(3 * self.n)

    def import_state(self, started: bool, state: np.ndarray, last: dict[str, np.ndarray]) -> None:
        self._U = np.array(last["U"], dtype=float)

    def compiled_diagnostics(self, d: np.ndarray, d_dot: np.ndarray, rows: dict[str, np.ndarray]) -> dict:
        return {"U": rows["U"]}


class LQRController(_StateFeedback):
    """Full-state LQR U = −K_lqr x on the nominal model (see :func:`design_lqr`).

    Parameters
    ----------
    structure : Structure
        Nominal model used for the design.
    Q : (2n, 2n) array_like, optional
    R : (n, n) array_like, optional, m/N
        Default: Q = blkdiag(K, M), R = 3e-8 m/N · I (:func:`default_lqr_weights`).

    Attributes
    ----------
    design : LQRDesign
    """

    name = "lqr"

    def __init__(self, structure: Structure, Q=None, R=None):
        self.design = design_lqr(structure, Q, R)
        super().__init__(-self.design.K)


class HinfStateFeedback(_StateFeedback):
    """H∞ state feedback U = K_h x from the bounded-real LMI (see :func:`design_hinf_state_feedback`).

    Parameters
    ----------
    structure : Structure
    gamma : float, optional
        None minimises γ.
    theta_ref, rho, margin : float
        Passed to :func:`design_hinf_state_feedback`.
    design : HinfDesign, optional
        Reuse a design (skips the LMI); must have n rows like ``structure``.

    Attributes
    ----------
    design : HinfDesign
    """

    name = "hinf"

    def __init__(
        self,
        structure: Structure,
        gamma: float | None = None,
        theta_ref: float = DEFAULT_THETA_REF,
        rho: float = DEFAULT_RHO,
        margin: float = 1e-6,
        design: HinfDesign | None = None,
    ):
        if design is None:
            design = design_hinf_state_feedback(structure, gamma, theta_ref, rho, margin)
        elif design.K.shape != (structure.n, 2 * structure.n):
            raise ValueError(f"HinfDesign.K has shape {design.K.shape}, expected {(structure.n, 2 * structure.n)}")
        self.design = design
        super().__init__(design.K)


class DOBCLQRController(_StateFeedback):
    """Disturbance-observer compensation plus LQR: U = −K_lqr x − ω̂0.

    ω̂0 = V ξ̂ comes from the reduced-order observer (6)–(7) (:class:`dobc_mj.control.observer.DisturbanceObserver`)
    built on the nominal (A, B) at the control period. On the first call after :meth:`reset` the observer is
    initialised with the measured x0; on later calls it is advanced with the measured x_k and the force held
    over the last period (U_{k−1}, or what :meth:`applied` reported the actuators delivered), and ω̂0(t_k) is
    subtracted.

    Parameters
    ----------
    structure : Structure
        Nominal model (observer and LQR).
    observer_design_L : (q, 2n) array_like or object with ``.L``, optional
        Observer gain L, or a design such as ``paper_observer_design()`` (its ``.L``, and its ``.W``, ``.V``
        when those arguments are not given). None: ``dobc_mj.control.observer_design.paper_observer_design()``.
    W : (q, q) array_like, optional
        Exosystem matrix, 1/s. Default: the design's ``W``, else :data:`dobc_mj.model.disturbance.PAPER_W`.
    V : (n, q) array_like, optional
        Exosystem output, N. Default: the design's ``V``, else :data:`dobc_mj.model.disturbance.PAPER_V`.
    Q, R : optional
        LQR weights, see :class:`LQRController`.
    hold : {"foh", "hermite"}, optional
        Inter-sample shape of x assumed by the observer; None keeps the observer's default.

    Attributes
    ----------
    design : LQRDesign
    L, W, V : ndarray
    """

    name = "dobc+lqr"

    def __init__(
        self, structure: Structure, observer_design_L=None, W=None, V=None, Q=None, R=None, *, hold: str | None = None
    ):
        n = structure.n
        if observer_design_L is None:
            from dobc_mj.control.observer_design import paper_observer_design

            observer_design_L = paper_observer_design()
        L = getattr(observer_design_L, "L", observer_design_L)
        if W is None:
            W = getattr(observer_design_L, "W", PAPER_W)
        if V is None:
            V = getattr(observer_design_L, "V", PAPER_V)
        W = np.array(W, dtype=float)
        V = np.array(V, dtype=float)
        q = W.shape[0]
        if W.shape != (q, q):
            raise ValueError(f"W must be square, got shape {W.shape}")
        if V.shape != (n, q):
            raise ValueError(f"V must be {n}x{q} (n storeys × q exosystem states), got shape {V.shape}")
        L = np.array(L, dtype=float)
        if L.shape != (q, 2 * n):
            raise ValueError(f"observer gain L must be {q}x{2 * n}, got shape {L.shape}")
        for name, a in (("W", W), ("V", V), ("L", L)):
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name} has a non-finite entry")
        _frozen(W, V, L)
        self.W, self.V, self.L = W, V, L
        self._A, self._B = structure.state_space()
        self.design = design_lqr(structure, Q, R)
        super().__init__(-self.design.K)
        self._hold = hold
        self._observer = None
        self._observer_dt = None
        self._U_fb = np.zeros(n)
        self._omega0_hat = np.zeros(n)
        self._started = False

    def reset(self, dt: float) -> None:
        super().reset(dt)
        if self._observer is None or self._observer_dt != self.dt:
            from dobc_mj.control.observer import DisturbanceObserver

            kw = {} if self._hold is None else {"hold": self._hold}
            self._observer = DisturbanceObserver(self._A, self._B, self.W, self.V, self.L, self.dt, **kw)
            self._observer_dt = self.dt
        self._U_fb = np.zeros(self.n)
        self._omega0_hat = np.zeros(self.n)
        self._U_held = self._U
        self._started = False

    def applied(self, U_applied) -> None:
        """The plant held ``U_applied`` (n,) N over the last period: the observer's next input."""
        U = np.array(U_applied, dtype=float).reshape(-1)
        if U.shape != (self.n,) or not np.all(np.isfinite(U)):
            raise ValueError(f"U_applied must be {self.n} finite forces in N, got {U_applied!r}")
        self._U_held = U

    def __call__(self, t, d, d_dot):
        if self._observer is None:
            raise ValueError(f"{self.name}: call reset(dt) before the first control call")
        self._U_fb = self._feedback(d, d_dot)
        x = np.concatenate((d, d_dot))  # a fresh array: the observer may keep it
        if self._started:
            self._omega0_hat = self._observer.update(x, self._U_held)
        else:
            self._observer.reset(x)
            self._omega0_hat = self._observer.omega0_hat
            self._started = True
        self._U = self._U_held = self._U_fb - self._omega0_hat
        return self._U.copy()

    def diagnostics(self):
        out = {"U": self._U.copy(), "U_lqr": self._U_fb.copy(), "omega0_hat": self._omega0_hat.copy()}
        if self._observer is not None and self._started:
            out["xi_hat"] = np.array(self._observer.xi_hat, dtype=float)
        return out

    def _observer_for_kernel(self):
        from dobc_mj.control.observer import DisturbanceObserver

        return self._observer if type(self._observer) is DisturbanceObserver else None

    def _compilable(self) -> bool:
        from dobc_mj.control.observer import DisturbanceObserver

        return (type(self).__call__ is DOBCLQRController.__call__ and type(self)._feedback is _StateFeedback._feedback
                and type(self._observer) is DisturbanceObserver)  # fmt: skip

    def export_state(self) -> tuple[bool, np.ndarray]:
        n, obs = self.n, self._observer
        state = np.zeros(obs.q + 3 * n)
        if self._started:
            state[: obs.q] = obs.xi_hat
            state[obs.q : obs.q + 2 * n] = obs.x
            state[obs.q + 2 * n :] = self._U_held
        return self._started, state

    def import_state(self, started: bool, state: np.ndarray, last: dict[str, np.ndarray]) -> None:
        x = np.array(last["x"], dtype=float)
        self._observer.reset(x, state[: self._observer.q])
        self._started = bool(started)
        self._U = np.array(last["U"], dtype=float)
        self._omega0_hat = np.array(last["omega0_hat"], dtype=float)
        self._U_fb = self._feedback(x[: self.n], x[self.n :])
        self._U_held = np.array(state[len(state) - self.n :], dtype=float)  # the kernel keeps the applied force

    def compiled_diagnostics(self, d: np.ndarray, d_dot: np.ndarray, rows: dict[str, np.ndarray]) -> dict:
        U_fb = d @ self._Fd.T + d_dot @ self._Fv.T
        return {"U": rows["U"], "U_lqr": U_fb, "omega0_hat": rows["omega0_hat"], "xi_hat": rows["xi_hat"]}


class LQGController(Controller):
    """LQG with absolute-acceleration feedback: the ASCE benchmarks' sample controller (H2/LQG).

    The LQR gain of :class:`LQRController` (same weights) acts on the state estimated by a Kalman filter
    from the absolute floor accelerometers ``acc_i`` (:func:`dobc_mj.control.estimation.design_acceleration_kalman`).
    It does **not** use the true state: :attr:`wants` = ``("acc_abs",)`` and the simulation delivers the
    readings (with the instruments' delay, sampling and noise) through :meth:`measure`; the ``d``, ``ḋ``
    arguments of the call are ignored. The filter is advanced with the force the actuators applied
    (:meth:`applied`).

    Parameters
    ----------
    structure : Structure
        Nominal model (LQR and filter).
    Q, R : optional
        LQR weights, see :class:`LQRController`.
    ground_acc_std, acc_noise_std : float, m/s²
        The filter's noise model (process: ground acceleration; measurement: accelerometers).
    """

    name = "lqg"
    wants = ("acc_abs",)

    def __init__(self, structure: Structure, Q=None, R=None, *, ground_acc_std: float = 1.0,
                 acc_noise_std: float = 0.05):  # fmt: skip
        self.structure = structure
        self.n = structure.n
        self.design = design_lqr(structure, Q, R)
        self._K = np.ascontiguousarray(self.design.K)
        self._noise = (float(ground_acc_std), float(acc_noise_std))
        self._kalman = None
        self._y = None
        self._U = np.zeros(self.n)
        self._U_held = np.zeros(self.n)
        self._started = False

    def reset(self, dt: float) -> None:
        from dobc_mj.control.estimation import KalmanEstimator, design_acceleration_kalman

        super().reset(dt)
        if self._kalman is None or self._kalman.design.dt != self.dt:
            self.kalman_design = design_acceleration_kalman(self.structure, self.dt, ground_acc_std=self._noise[0],
                                                            acc_noise_std=self._noise[1])  # fmt: skip
            self._kalman = KalmanEstimator(self.kalman_design)
        self._kalman.reset()
        self._y = None
        self._U = np.zeros(self.n)
        self._U_held = np.zeros(self.n)
        self._started = False

    def measure(self, readings) -> None:
        y = np.asarray(readings["acc_abs"], dtype=float)
        if y.shape != (self.n,):
            raise ValueError(f"{self.name}: acc_abs must have shape ({self.n},), got {y.shape}")
        self._y = y

    def applied(self, U_applied) -> None:
        self._U_held = np.array(U_applied, dtype=float).reshape(-1)

    def __call__(self, t, d, d_dot):
        if self._kalman is None:
            raise ValueError(f"{self.name}: call reset(dt) before the first control call")
        if self._y is None:
            raise ValueError(f"{self.name} reads the accelerometers: run it in a simulation that honours "
                             "Controller.wants (ShearFrameSim does), or call measure() before each call")
        if self._started:
            self._kalman.predict(self._U_held)
        self._started = True
        x_hat = self._kalman.update(self._y, self._U_held)
        self._y = None  # a reading is used once
        self._U = self._U_held = -(self._K @ x_hat)
        return self._U.copy()

    def diagnostics(self):
        return {"U": self._U.copy(), "x_hat": self._kalman.x_hat if self._kalman is not None else np.zeros(2 * self.n)}

    # -- the compiled law (kind "kalman": the filter and U = −K x̂; the kernel reads the accelerometers) ------
    def compiled_law(self) -> CompiledLaw | None:
        """Kind ``"kalman"``: ``(K, A_d, B_d, C_a, D_a, M_g)``; the kernel reads :attr:`wants` from the
        sensors and keeps ``[x̂ (2n), prior (2n), U held (n)]``. None for a subclass that changes the call, or
        before :meth:`reset`."""
        if type(self).__call__ is not LQGController.__call__ or type(self).measure is not LQGController.measure \
                or self._kalman is None:  # fmt: skip
            return None
        g = self.kalman_design
        params = tuple(np.ascontiguousarray(a, dtype=float) for a in (self._K, g.Ad, g.Bd, g.Ca, g.Da, g.Mg))
        return CompiledLaw("kalman", params, {"U": self.n, "x_hat": 2 * self.n})

    def export_state(self) -> tuple[bool, np.ndarray]:
        return self._started, np.concatenate((self._kalman.x_hat, self._kalman.x_prior, self._U_held))

    def import_state(self, started: bool, state: np.ndarray, last: dict[str, np.ndarray]) -> None:
        n2 = 2 * self.n
        self._kalman.restore(state[:n2], state[n2 : 2 * n2])
        self._started = bool(started)
        self._y = None  # every reading was used
        self._U = np.array(last["U"], dtype=float)
        self._U_held = np.array(state[2 * n2 :], dtype=float)  # the kernel keeps the applied force

    def compiled_diagnostics(self, d: np.ndarray, d_dot: np.ndarray, rows: dict[str, np.ndarray]) -> dict:
        return {"U": rows["U"], "x_hat": rows["x_hat"]}
