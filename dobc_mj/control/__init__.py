"""Control laws and their designs: the controller interface, the disturbance observer (6)–(7) and its
Theorem 1 design, the TSMC of Theorem 2, the baselines, and the registry of controllers by name.

Numpy, scipy, python-control and cvxpy only: nothing here imports MuJoCo (a test enforces it). The heavy
modules (designs solving LMIs) are imported when used.
"""

from dobc_mj.control.base import Controller, Uncontrolled
from dobc_mj.control.registry import controller_names, make_controller, register_controller, unregister_controller

__all__ = ["Controller", "Uncontrolled", "controller_names", "make_controller", "register_controller",
           "unregister_controller"]  # fmt: skip
