"""Every controller by name: one registry for the CLI, the comparison suite, the replays and the env.

The built-in controllers are registered below; a user's controller (a trained policy, a law of their own)
registers the same way and is then accepted everywhere a name is::

    from dobc_mj.control import Controller, register_controller

    class Skyhook(Controller):
        ...

    register_controller("skyhook", lambda structure, **options: Skyhook(structure))
    # dobc_mj.evaluation.compare.run_suite(["lqr", "skyhook"], ...), the env's helpers, ``dobc-mj replay``

A *family* resolves names with a prefix, ``PREFIX:ARGUMENT``: the built-in ``policy`` family loads a trained
policy file (``make_controller("policy:runs/sac/policy.npz")``, ``dobc-mj compare --controllers
lqr,policy:PATH``). The name string is what travels to worker processes; the file is read in the worker::

    register_controller_family("gains", lambda argument, structure, **options: MyLaw(structure, argument))

A factory is called as ``factory(structure, **options)`` with the *nominal* structure the controller is
designed on (never the perturbed plant). Options the built-ins understand: ``observer`` (``"paper"`` or
``"lmi"``), ``gains`` (:class:`~dobc_mj.control.tsmc.TSMCGains`) and ``devices`` (an
:class:`~dobc_mj.model.devices.ActuatorSpec`: ``lqr-amd`` is designed on the AMD it describes; ``compare``
passes it when the building has an active mass damper); a factory may ignore options it does not use by
accepting ``**options``.
"""

from __future__ import annotations

from collections.abc import Callable

from dobc_mj.control.base import Controller, Uncontrolled
from dobc_mj.control.policy import shipped_policies
from dobc_mj.model.structure import Structure, paper_building

__all__ = [
    "OBSERVERS",
    "ControllerFactory",
    "controller_names",
    "family_names",
    "is_controller_name",
    "make_controller",
    "make_observer_design",
    "register_controller",
    "register_controller_family",
    "registered_factories",
    "registered_families",
    "required_placement",
    "unregister_controller",
    "unregister_controller_family",
]

#: Observer gains: ``"paper"`` = the printed P, L of Section 4 (default, for fidelity; certified by
#: Theorem 1 under every reading of (11)); ``"lmi"`` = our own Theorem 1 design (Clarabel).
OBSERVERS = ("paper", "lmi")

ControllerFactory = Callable[..., Controller]

_FACTORIES: dict[str, ControllerFactory] = {}
_BUILTIN: set[str] = set()
_FAMILIES: dict[str, Callable[..., Controller]] = {}
_PLACEMENTS: dict[str, str] = {}  # name → the device placement the controller needs
_BUILTIN_FAMILIES: set[str] = set()


def _split(name: str) -> tuple[str, str] | None:
    """(prefix key, argument) of a family name ``PREFIX:ARGUMENT``, or None for a plain name."""
    if not isinstance(name, str) or ":" not in name:
        return None
    prefix, _, argument = name.strip().partition(":")
    key = prefix.strip().lower().replace("_", "-")
    if key not in _FAMILIES:
        return None
    if not argument.strip():
        raise ValueError(f"controller {name!r}: the {key} family needs an argument after '{key}:'")
    return key, argument.strip()


def _key(name: str) -> str:
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"a controller name must be a non-empty string, got {name!r}")
    return name.strip().lower().replace("_", "-").replace("+", "-")


def register_controller(name: str, factory: ControllerFactory, *, replace: bool = False,
                        placement: str | None = None) -> None:
    """Make ``factory`` available as controller ``name`` (case-insensitive; ``_`` and ``+`` read as ``-``).

    Parameters
    ----------
    name : str
    factory : callable
        ``factory(structure, **options) -> Controller``.
    replace : bool
        Allow replacing an existing registration (never a built-in).
    placement : str, optional
        The device placement the controller needs (``"amd"`` for a controller of an active mass damper), or
        None: it commands storey forces and runs on any devices. See :func:`required_placement`.
    """
    key = _key(name)
    if not callable(factory):
        raise TypeError(f"the factory of controller {name!r} must be callable, got {type(factory).__name__}")
    if key in _BUILTIN and factory is not _FACTORIES.get(key):
        raise ValueError(f"controller {key!r} is built in and cannot be replaced; register another name")
    if key in _FACTORIES and not replace and factory is not _FACTORIES[key]:
        raise ValueError(f"controller {key!r} is already registered (pass replace=True to replace it)")
    _FACTORIES[key] = factory
    if placement is None:
        _PLACEMENTS.pop(key, None)
    else:
        _PLACEMENTS[key] = str(placement)


def register_controller_family(prefix: str, loader: Callable[..., Controller], *, replace: bool = False) -> None:
    """Resolve every name ``PREFIX:ARGUMENT`` with ``loader(argument, structure, **options) -> Controller``.

    Parameters
    ----------
    prefix : str
        Case-insensitive, no ``:``.
    loader : callable
    replace : bool
        Allow replacing an existing family (never a built-in one).
    """
    key = _key(prefix)
    if ":" in key:
        raise ValueError(f"a family prefix cannot contain ':', got {prefix!r}")
    if not callable(loader):
        raise TypeError(f"the loader of family {prefix!r} must be callable, got {type(loader).__name__}")
    if key in _BUILTIN_FAMILIES and loader is not _FAMILIES.get(key):
        raise ValueError(f"controller family {key!r} is built in and cannot be replaced")
    if key in _FAMILIES and not replace and loader is not _FAMILIES[key]:
        raise ValueError(f"controller family {key!r} is already registered (pass replace=True to replace it)")
    _FAMILIES[key] = loader


def unregister_controller_family(prefix: str) -> None:
    """Remove a user's family (built-in ones stay)."""
    key = _key(prefix)
    if key in _BUILTIN_FAMILIES:
        raise ValueError(f"controller family {key!r} is built in and cannot be removed")
    _FAMILIES.pop(key, None)


def family_names() -> tuple[str, ...]:
    """Registered family prefixes (names ``PREFIX:ARGUMENT``)."""
    return tuple(_FAMILIES)


def registered_families(*, builtin: bool = False) -> dict[str, Callable[..., Controller]]:
    """The family registrations (by default the user's only), e.g. to install them in worker processes."""
    return {k: f for k, f in _FAMILIES.items() if builtin or k not in _BUILTIN_FAMILIES}


def is_controller_name(name) -> bool:
    """Whether ``name`` is a registered name or a ``PREFIX:ARGUMENT`` of a registered family."""
    if not isinstance(name, str) or not name.strip():
        return False
    if _split(name) is not None:
        return True
    return _key(name) in _FACTORIES


def unregister_controller(name: str) -> None:
    """Remove a user registration (built-ins stay)."""
    key = _key(name)
    if key in _BUILTIN:
        raise ValueError(f"controller {key!r} is built in and cannot be removed")
    _FACTORIES.pop(key, None)
    _PLACEMENTS.pop(key, None)


def required_placement(name: str) -> str | None:
    """The device placement controller ``name`` needs (e.g. ``"amd"`` for ``lqr-amd``), or None when it
    commands net storey forces and runs on any devices."""
    if not isinstance(name, str) or _split(name) is not None:
        return None
    return _PLACEMENTS.get(_key(name))


def controller_names() -> tuple[str, ...]:
    """Every registered name, the built-ins first in the order tables list them."""
    return tuple(_FACTORIES)


def registered_factories(*, builtin: bool = False) -> dict[str, ControllerFactory]:
    """The registrations (by default the user's only), e.g. to install them in worker processes."""
    return {k: f for k, f in _FACTORIES.items() if builtin or k not in _BUILTIN}


def make_observer_design(structure: Structure | None = None, observer: str = "paper"):
    """The observer design (an :class:`~dobc_mj.control.observer_design.ObserverDesign`) named ``observer``."""
    from dobc_mj.control.observer_design import design_observer_gain, paper_observer_design

    structure = structure or paper_building()
    if observer == "paper":
        return paper_observer_design(structure)
    if observer == "lmi":
        return design_observer_gain(structure)
    raise ValueError(f"unknown observer {observer!r}; choose one of {', '.join(OBSERVERS)}")


def make_controller(name: str, structure: Structure | None = None, **options) -> Controller:
    """A fresh controller ``name`` designed on the *nominal* ``structure`` (default the paper's building).

    Parameters
    ----------
    name : str
        A registered name (:func:`controller_names`) or ``PREFIX:ARGUMENT`` of a family
        (:func:`register_controller_family`; built in: ``policy:PATH``).
    structure : Structure, optional
        The nominal model the controller is designed on (never the perturbed plant).
    **options
        Passed to the factory (built-ins: ``observer="paper"|"lmi"``, ``gains=TSMCGains(...)``).
    """
    family = _split(name)
    if family is not None:
        key, argument = family
        ctrl = _FAMILIES[key](argument, structure or paper_building(), **options)
        if not isinstance(ctrl, Controller):
            raise TypeError(f"the loader of family {key!r} returned {type(ctrl).__name__}, not a Controller")
        return ctrl
    key = _key(name)
    factory = _FACTORIES.get(key)
    if factory is None:
        fams = "".join(f", {f}:..." for f in _FAMILIES)
        raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(_FACTORIES)}{fams}")
    ctrl = factory(structure or paper_building(), **options)
    if not isinstance(ctrl, Controller):
        raise TypeError(f"the factory of controller {key!r} returned {type(ctrl).__name__}, not a Controller")
    return ctrl


# ------------------------------------------------------------------------------------------ built-ins
def _uncontrolled(structure, **_):
    return Uncontrolled(structure.n)


def _lqr(structure, **_):
    from dobc_mj.control.baselines import LQRController

    return LQRController(structure)


def _lqg(structure, **_):
    from dobc_mj.control.baselines import LQGController

    return LQGController(structure)


def _lqr_amd(structure, *, devices=None, **_):
    from dobc_mj.control.baselines import AMDLQRController

    return AMDLQRController(structure, devices if devices is not None and devices.placement == "amd" else None)


def _hinf(structure, **_):
    from dobc_mj.control.baselines import HinfStateFeedback

    return HinfStateFeedback(structure)


def _tsmc(structure, *, gains=None, **_):
    from dobc_mj.control.tsmc import TSMCController, TSMCGains

    return TSMCController(structure, gains or TSMCGains(), observer_design=None)


def _dobc_tsmc(structure, *, observer="paper", gains=None, **_):
    from dobc_mj.control.tsmc import TSMCController, TSMCGains

    return TSMCController(structure, gains or TSMCGains(), observer_design=make_observer_design(structure, observer))


def _dobc_lqr(structure, *, observer="paper", **_):
    from dobc_mj.control.baselines import DOBCLQRController

    return DOBCLQRController(structure, make_observer_design(structure, observer))


for _name, _factory in (("uncontrolled", _uncontrolled), ("lqr", _lqr), ("hinf", _hinf), ("tsmc", _tsmc),
                        ("dobc-tsmc", _dobc_tsmc), ("dobc-lqr", _dobc_lqr), ("lqg", _lqg),
                        ("lqr-amd", _lqr_amd)):  # fmt: skip
    register_controller(_name, _factory, placement="amd" if _name == "lqr-amd" else None)
    _BUILTIN.add(_name)


def _policy_file(argument, structure, **_):
    """``policy:PATH``: a trained policy file (:mod:`dobc_mj.control.policy`)."""
    from dobc_mj.control.policy import load_policy

    ctrl = load_policy(argument, name=f"policy:{argument}")
    if ctrl.n != structure.n:
        raise ValueError(f"policy {argument!r} drives {ctrl.n} storeys but the structure has {structure.n}")
    return ctrl


register_controller_family("policy", _policy_file)
_BUILTIN_FAMILIES.add("policy")


def _shipped(name):
    def factory(structure, **_):
        from dobc_mj.control.policy import load_policy, shipped_policy_path

        ctrl = load_policy(shipped_policy_path(name), name=name)
        if ctrl.n != structure.n:
            raise ValueError(f"the shipped policy {name!r} drives {ctrl.n} storeys but the structure has {structure.n}")
        return ctrl

    return factory


# Policies shipped as package data (dobc_mj/control/policies/NAME.npz), by name: trained by ``dobc-mj train``
# (each file records its training command and seed; docs/rl.md).
for _name in shipped_policies():
    register_controller(_name, _shipped(_name))
    _BUILTIN.add(_name)
