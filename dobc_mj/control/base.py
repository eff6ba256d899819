"""The controller interface every controller of the project implements (numpy only, no mujoco).

A controller is sampled once per control period ``dt``: at t_k it receives the measured storey state
(displacement and velocity relative to the ground) and returns the storey forces U_k, which the plant holds
(zero-order hold) until t_{k+1}. Controllers with internal state (observers) advance it at each call using
what they saw and applied at the previous call.
"""

from __future__ import annotations

import abc

import numpy as np

__all__ = ["Controller", "Uncontrolled"]


class Controller(abc.ABC):
    """Maps time and measured storey state to storey forces.

    Subclasses implement :meth:`__call__` and, when they keep state, :meth:`reset`.

    Attributes
    ----------
    n : int
        Number of storeys.
    name : str
        Short label used in reports and tables.
    """

    n: int
    name: str = "controller"

    def reset(self, dt: float) -> None:
        """Forget all internal state before an episode sampled every ``dt`` seconds."""
        if not dt > 0:
            raise ValueError(f"control period must be positive, got {dt}")
        self.dt = float(dt)

    @abc.abstractmethod
    def __call__(self, t: float, d: np.ndarray, d_dot: np.ndarray) -> np.ndarray:
        """Storey forces U (n,), N, for the measured ``d`` (n,) m and ``d_dot`` (n,) m/s at time ``t`` s."""

    def diagnostics(self) -> dict[str, np.ndarray]:
        """Internal signals of the last call (e.g. ``"s"``, ``"omega0_hat"``), for logging. Copies."""
        return {}


class Uncontrolled(Controller):
    """U = 0."""

    name = "uncontrolled"

    def __init__(self, n: int):
        self.n = int(n)
        self._zero = np.zeros(self.n)

    def __call__(self, t, d, d_dot):
        return self._zero.copy()
