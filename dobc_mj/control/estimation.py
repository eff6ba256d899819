"""State estimation for output feedback: a discrete Kalman filter on absolute floor accelerations (numpy/scipy).

The plant sampled at the control period T (zero-order hold on U, ground acceleration as white process
noise held over the period)::

    x_{k+1} = A_d x_k + B_d U_k + G_d ẍg_k
    y_k     = C_a x_k + D_a U_{k−1} + v_k,      y = absolute floor accelerations ẍ_a (n,)

with x = [d; ḋ] relative to the ground. Since M ẍ = −K d − C ḋ + U − M 1 ẍg, the absolute acceleration
ẍ_a = ẍ + 1 ẍg = M⁻¹(−K d − C ḋ + U) does not contain ẍg: C_a = M⁻¹[−K −C], D_a = M⁻¹. The reading at t_k is
taken with the force of the last period still applied (what :meth:`dobc_mj.control.base.Controller.measure`
gives), hence D_a U_{k−1}.

The stationary gain comes from python-control's ``dlqe`` (predictor form L); the filter runs in the
"current" form x̂_{k|k} = x̂_{k|k−1} + M (y_k − C_a x̂_{k|k−1} − D_a U_{k−1}) with M = A_d⁻¹ L, so that the
control at t_k uses the reading at t_k.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from dobc_mj.model.structure import Structure

__all__ = ["KalmanDesign", "design_acceleration_kalman", "KalmanEstimator", "zoh"]


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(A_d, B_d) = (e^{A T}, ∫₀ᵀ e^{A s} ds B), exact, from one matrix exponential."""
    nx, nu = B.shape
    Z = np.zeros((nx + nu, nx + nu))
    Z[:nx, :nx], Z[:nx, nx:] = A, B
    E = scipy.linalg.expm(Z * dt)
    return E[:nx, :nx], E[:nx, nx:]


@dataclass(frozen=True)
class KalmanDesign:
    """A stationary Kalman filter for acceleration feedback (see the module docstring).

    Attributes
    ----------
    Ad, Bd, Gd : (2n, 2n), (2n, n), (2n, 1) — the sampled plant
    Ca, Da : (n, 2n), (n, n) — the accelerometers
    L : (2n, n) — predictor gain from ``control.dlqe``
    Mg : (2n, n) — current-form gain A_d⁻¹ L
    P : (2n, 2n) — a-priori error covariance
    poles : (2n,) complex — eig(A_d − L C_a), all inside the unit circle
    dt : float, s
    ground_acc_std, acc_noise_std : float, m/s² — the noise model
    """

    Ad: np.ndarray
    Bd: np.ndarray
    Gd: np.ndarray
    Ca: np.ndarray
    Da: np.ndarray
    L: np.ndarray
    Mg: np.ndarray
    P: np.ndarray
    poles: np.ndarray
    dt: float
    ground_acc_std: float
    acc_noise_std: float


def design_acceleration_kalman(structure: Structure, dt: float, *, ground_acc_std: float = 1.0,
                               acc_noise_std: float = 0.05) -> KalmanDesign:  # fmt: skip
    """Kalman filter of the storey state from absolute floor accelerations.

    Parameters
    ----------
    structure : Structure
        The nominal model.
    dt : float, s
        Control period.
    ground_acc_std : float, m/s²
        Standard deviation of the ground acceleration seen as white noise held over a period (the process
        noise). Default 1 m/s² (the order of a strong record's RMS).
    acc_noise_std : float, m/s²
        Standard deviation of each accelerometer's noise. Default 0.05 m/s².
    """
    import control

    for name, v in (("dt", dt), ("ground_acc_std", ground_acc_std), ("acc_noise_std", acc_noise_std)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be positive, got {v!r}")
    n = structure.n
    A, B = structure.state_space()
    E = np.concatenate([np.zeros(n), -np.ones(n)])[:, None]  # ẍg enters as −1 ẍg on every storey
    Ad, BG = zoh(A, np.hstack([B, E]), dt)
    Bd, Gd = BG[:, :n], BG[:, n:]
    Minv = np.linalg.inv(structure.M)
    Ca = Minv @ np.hstack([-structure.K, -structure.C])
    Da = Minv
    QN = np.array([[ground_acc_std**2]])
    RN = acc_noise_std**2 * np.eye(n)
    L, P, _ = control.dlqe(Ad, Gd, Ca, QN, RN)
    L, P = np.asarray(L, float), np.asarray(P, float)
    poles = np.linalg.eigvals(Ad - L @ Ca)
    if not np.all(np.abs(poles) < 1):
        raise ArithmeticError(f"the Kalman filter is not stable: max |pole| = {np.max(np.abs(poles)):.6g}")
    Mg = np.linalg.solve(Ad, L)
    return KalmanDesign(Ad, Bd, Gd, Ca, Da, L, Mg, P, poles, float(dt), float(ground_acc_std), float(acc_noise_std))


class KalmanEstimator:
    """Runs a :class:`KalmanDesign`: :meth:`update` with each reading and the force applied over the last period.

    Parameters
    ----------
    design : KalmanDesign
    """

    def __init__(self, design: KalmanDesign):
        self.design = design
        n2 = design.Ad.shape[0]
        self._x_prior = np.zeros(n2)
        self._x = np.zeros(n2)

    def reset(self, x0=None) -> None:
        """Start from x̂ = x0 (default rest: the building is at rest before the record)."""
        n2 = self.design.Ad.shape[0]
        self._x_prior = np.zeros(n2) if x0 is None else np.array(x0, float)
        self._x = self._x_prior.copy()

    def update(self, y: np.ndarray, U_prev: np.ndarray) -> np.ndarray:
        """x̂_{k|k} (2n,) from the reading y_k (n,) m/s² and the force U_{k−1} (n,) N held since t_{k−1}."""
        g = self.design
        innov = y - g.Ca @ self._x_prior - g.Da @ U_prev
        self._x = self._x_prior + g.Mg @ innov
        return self._x.copy()

    def predict(self, U: np.ndarray) -> None:
        """Advance the prior to t_{k+1} with the force U_k (n,) N that will be held."""
        g = self.design
        self._x_prior = g.Ad @ self._x + g.Bd @ U

    @property
    def x_hat(self) -> np.ndarray:
        return self._x.copy()

    @property
    def x_prior(self) -> np.ndarray:
        """The prior x̂_{k|k−1} (2n,) the next :meth:`update` corrects (a copy)."""
        return self._x_prior.copy()

    def restore(self, x_hat: np.ndarray, x_prior: np.ndarray) -> None:
        """Set the estimate and the prior, e.g. after a compiled kernel ran periods for this filter."""
        self._x = np.array(x_hat, dtype=float)
        self._x_prior = np.array(x_prior, dtype=float)
