"""The controller interface every controller of the project implements (numpy only, no mujoco).

A controller is sampled once per control period ``dt``: at t_k it receives the measured storey state
(displacement and velocity relative to the ground) and returns the storey forces U_k, which the plant holds
(zero-order hold) until t_{k+1}. Controllers with internal state (observers) advance it at each call using
what they saw and applied at the previous call.

What was applied is not always what was asked: an actuator clips at its capacity (and, with a device model,
lags or delays). After every control period the simulation calls :meth:`Controller.applied` with the force
the actuators actually delivered, so that observer-based controllers feed their observers with it and not
with their own request.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np

__all__ = ["Controller", "Uncontrolled", "CompiledLaw"]


@dataclass(frozen=True)
class CompiledLaw:
    """A control law handed to the simulation's compiled kernels (see :meth:`Controller.compiled_law`).

    The simulation layer knows kernels by ``kind`` only; it never imports a controller's module. The
    kernel of a kind reads ``params`` (arrays, in the kernel's order) and reads and writes the controller's
    state vector (:meth:`Controller.export_state` / :meth:`Controller.import_state`).

    Attributes
    ----------
    kind : str
        Which kernel runs the law (``"tsmc"``: the TSMC law (14) with an optional observer (6)–(7)).
    params : tuple
        The kernel's parameters (contiguous float64/int64 arrays and scalars).
    rows : dict of str to int
        Per-period signals the kernel records, name → width (e.g. ``{"s": n, "U": n}``).
    """

    kind: str
    params: tuple
    rows: dict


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
    #: Sensor readings the controller needs before each call (e.g. ``("acc_abs",)``), delivered to
    #: :meth:`measure`. Empty (the default): full-state feedback — the call's ``d``, ``ḋ`` are the true,
    #: noiseless storey state, and nothing else is read.
    wants: tuple[str, ...] = ()
    #: What :meth:`__call__` returns. ``"storeys"`` (the default): net storey forces U (n,) N, which the
    #: simulation realises with whatever devices the building has (:meth:`ActuatorSpec.command_map
    #: <dobc_mj.model.devices.ActuatorSpec.command_map>`), and :meth:`applied` receives the net storey forces
    #: delivered. ``"devices"``: the commands f (m,) N of the building's m devices themselves (m = n for ground
    #: or inter-storey devices, 1 for an active mass damper: the force on the AMD's mass, the roof taking −f),
    #: written to the actuators as they are, and :meth:`applied` receives the device forces delivered. An
    #: AMD-aware controller declares ``"devices"`` and reads the AMD's stroke and velocity relative to the roof
    #: through :attr:`wants` (``"amd_disp"``, ``"amd_vel"``).
    commands: str = "storeys"

    def reset(self, dt: float) -> None:
        """Forget all internal state before an episode sampled every ``dt`` seconds."""
        if not dt > 0:
            raise ValueError(f"control period must be positive, got {dt}")
        self.dt = float(dt)

    @abc.abstractmethod
    def __call__(self, t: float, d: np.ndarray, d_dot: np.ndarray) -> np.ndarray:
        """Storey forces U (n,), N, for the measured ``d`` (n,) m and ``d_dot`` (n,) m/s at time ``t`` s."""

    def measure(self, readings: dict[str, np.ndarray]) -> None:
        """The sensor readings at t_k named in :attr:`wants`, given just before the call at t_k.

        Keys: ``"acc_abs"`` (n,) m/s² (absolute floor accelerometers ``acc_i``), ``"ground_acc"`` (1,) m/s²,
        ``"d"`` (n,) m and ``"v"`` (n,) m/s (relative displacement / velocity sensors), as the instruments
        give them: with their delay, sampling interval and noise (:class:`dobc_mj.model.devices.SensorSpec`).
        The accelerations are those with the force of the last period still applied.
        """

    def applied(self, U_applied: np.ndarray) -> None:
        """The storey forces (n,) N the actuators delivered over the period that followed the last call
        (the device forces (m,) N for a controller whose :attr:`commands` is ``"devices"``).

        Called by the simulation after clipping, once per control period, before the next call. The default
        ignores it (a memoryless law does not care); controllers with an observer use it as the observer's
        input instead of their commanded U.
        """

    def diagnostics(self) -> dict[str, np.ndarray]:
        """Internal signals of the last call (e.g. ``"s"``, ``"omega0_hat"``), for logging. Copies."""
        return {}

    # -------------------------------------------------------------- optional fast paths (public protocol)
    def compiled_law(self) -> CompiledLaw | None:
        """The law as arrays for a compiled kernel of the simulation layer, or None (the default: the
        simulation calls this controller from Python every period). A controller that returns a law also
        implements :meth:`export_state`, :meth:`import_state` and :meth:`compiled_diagnostics`."""
        return None

    def export_state(self) -> tuple[bool, np.ndarray]:
        """(started, state vector) in the layout of :meth:`compiled_law`'s kernel (a copy)."""
        raise NotImplementedError(f"{type(self).__name__} has no compiled law")

    def import_state(self, started: bool, state: np.ndarray, last: dict[str, np.ndarray]) -> None:
        """Leave the controller as its own calls would have, after a kernel ran periods for it; ``last``
        holds the kernel's rows of the last period it ran (``"x"``, and the names of ``rows``)."""
        raise NotImplementedError(f"{type(self).__name__} has no compiled law")

    def compiled_diagnostics(self, d: np.ndarray, d_dot: np.ndarray, rows: dict[str, np.ndarray]) -> dict:
        """The diagnostics (N, ...) that per-period :meth:`diagnostics` calls would have logged, from the
        states ``d``, ``d_dot`` (N, n) and the kernel's ``rows``; keys in :meth:`diagnostics`' order."""
        raise NotImplementedError(f"{type(self).__name__} has no compiled law")

    def batched(self, nsim: int):
        """A law over (nsim, n) arrays for lockstep sweeps (``law(d, d_dot) -> U``, with ``law.omega0_hat``),
        or None (the default). The controller must have been :meth:`reset` for the control period."""
        return None


class Uncontrolled(Controller):
    """U = 0."""

    name = "uncontrolled"

    def __init__(self, n: int):
        self.n = int(n)
        self._zero = np.zeros(self.n)

    def __call__(self, t, d, d_dot):
        return self._zero.copy()
