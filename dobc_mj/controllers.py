"""Every controller of the project by name: one factory for the CLI, the comparison suite and the env."""

from __future__ import annotations

from .control import Controller, Uncontrolled
from .structure import Structure, paper_building

__all__ = ["CONTROLLER_NAMES", "OBSERVERS", "make_controller", "make_observer_design"]

#: Names accepted by :func:`make_controller`, in the order tables list them.
CONTROLLER_NAMES = ("uncontrolled", "lqr", "hinf", "tsmc", "dobc-tsmc", "dobc-lqr")
#: Observer gains: ``"paper"`` = the printed P, L of Section 4 (default, for fidelity; certified by
#: Theorem 1 under every reading of (11)); ``"lmi"`` = our own Theorem 1 design (Clarabel).
OBSERVERS = ("paper", "lmi")


def make_observer_design(structure: Structure | None = None, observer: str = "paper"):
    """The observer design (an :class:`~dobc_mj.observer_design.ObserverDesign`) named ``observer``."""
    from .observer_design import design_observer_gain, paper_observer_design

    structure = structure or paper_building()
    if observer == "paper":
        return paper_observer_design(structure)
    if observer == "lmi":
        return design_observer_gain(structure)
    raise ValueError(f"unknown observer {observer!r}; choose one of {', '.join(OBSERVERS)}")


def make_controller(
    name: str,
    structure: Structure | None = None,
    *,
    observer: str = "paper",
    gains=None,
) -> Controller:
    """A fresh controller designed on the *nominal* ``structure`` (default the paper's building).

    Parameters
    ----------
    name : str
        One of :data:`CONTROLLER_NAMES`.
    structure : Structure, optional
        The nominal model the controller is designed on (never the perturbed plant).
    observer : {"paper", "lmi"}
        Observer gain for the DOBC controllers.
    gains : TSMCGains, optional
        TSMC parameters (default: the paper's).
    """
    structure = structure or paper_building()
    key = name.strip().lower().replace("_", "-").replace("+", "-")
    if key == "uncontrolled":
        return Uncontrolled(structure.n)
    if key == "lqr":
        from .baselines import LQRController

        return LQRController(structure)
    if key == "hinf":
        from .baselines import HinfStateFeedback

        return HinfStateFeedback(structure)
    if key in ("tsmc", "dobc-tsmc"):
        from .tsmc import TSMCController, TSMCGains

        design = make_observer_design(structure, observer) if key == "dobc-tsmc" else None
        return TSMCController(structure, gains or TSMCGains(), observer_design=design)
    if key == "dobc-lqr":
        from .baselines import DOBCLQRController

        return DOBCLQRController(structure, make_observer_design(structure, observer))
    raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLER_NAMES)}")
