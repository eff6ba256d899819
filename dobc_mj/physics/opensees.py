"""The same hysteretic frame in OpenSees (optional extra ``pip install "dobc-mj[opensees]"``): an independent engine.

Model: one node per floor (1-D, 1 DOF each) above a fixed ground node; storey i is a ``zeroLength`` element
between floors i−1 and i with the storey law as a uniaxial material — ``Steel01`` (F_y, k_i, b = α) for
:class:`~dobc_mj.model.hysteresis.Bilinear` (bilinear, kinematic hardening), ``BoucWen`` for
:class:`~dobc_mj.model.hysteresis.BoucWen` (OpenSees's z is a displacement, so β and γ are divided by δ_y^n and
its force is α k δ + (1 − α) k z), ``Elastic`` for linear storeys. Damping is not Rayleigh: the paper's C is
a set of dashpots (one per storey and one from floor 4 to the ground), so every element of
``Structure.spring_network("C")`` becomes a ``zeroLength`` with a ``Viscous`` material of that coefficient:
the damping matrix is C exactly. Masses are nodal; the record enters as ``UniformExcitation`` (relative
displacements, the effective load −M·1·ẍg). Integration: Newmark average acceleration (γ = 1/2, β = 1/4) with
Newton iterations to a tight displacement-increment tolerance.

OpenSees keeps one model per process (a global domain): :func:`run_opensees` wipes it before and after.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
from dataclasses import dataclass

import numpy as np

from dobc_mj.model.structure import Structure

__all__ = ["available", "unavailable_reason", "OpenSeesResult", "run_opensees"]


def _import():
    """``openseespy.opensees`` or raise ImportError with the reason."""
    try:
        import openseespy.opensees as ops  # noqa: F401

        return ops
    except ImportError:
        raise
    except RuntimeError:
        # The Linux wheel bundles libblas next to liblapack without an rpath: preload it and retry.
        spec = importlib.util.find_spec("openseespylinux")
        if spec is None or spec.origin is None:
            raise ImportError("openseespy failed to import") from None
        lib = os.path.join(os.path.dirname(spec.origin), "lib", "libblas.so.3")
        if os.path.exists(lib):
            ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)
        import sys

        for name in [m for m in sys.modules if m.startswith("openseespy")]:
            del sys.modules[name]
        try:
            import openseespy.opensees as ops
        except RuntimeError as exc:
            raise ImportError(f"openseespy failed to import: {exc}") from None
        return ops


def unavailable_reason() -> str | None:
    """None when OpenSeesPy can be used, else why not (for skipped tests and the study's table)."""
    try:
        _import()
    except ImportError as exc:
        return f"openseespy is not installed or fails to load ({exc}); pip install 'dobc-mj[opensees]'"
    return None


def available() -> bool:
    return unavailable_reason() is None


@dataclass(frozen=True)
class OpenSeesResult:
    """Response of the OpenSees model on the grid t (N,): ``d``, ``drift``, ``storey_force`` (N, n); ``wall_time`` s."""

    t: np.ndarray
    d: np.ndarray
    drift: np.ndarray
    storey_force: np.ndarray
    wall_time: float


def run_opensees(structure: Structure, ground_acc, dt: float, *, tol: float = 1e-12) -> OpenSeesResult:
    """Uncontrolled response of ``structure`` in OpenSees, Newmark average acceleration at step ``dt``.

    Parameters
    ----------
    structure : Structure
        A shear building (linear or hysteretic storeys).
    ground_acc : (N,) array_like, m/s²
        Ground acceleration at t_k = k dt (linear in between, as OpenSees's ``Path`` series interpolates).
    dt : float, s
    tol : float, m
        ``NormDispIncr`` tolerance of the Newton iterations.
    """
    import time

    ops = _import()
    a = np.asarray(ground_acc, float)
    n = structure.n
    k = structure.storey_stiffness()
    dy = structure.yield_drift()
    hyst = structure.hysteresis or (None,) * n
    cg, c_links = structure.spring_network("C")
    masses = np.diag(structure.M)
    start = time.perf_counter()
    ops.wipe()
    try:
        ops.model("basic", "-ndm", 1, "-ndf", 1)
        ops.node(0, 0.0)
        ops.fix(0, 1)
        for i in range(n):
            ops.node(i + 1, 0.0)
            ops.mass(i + 1, float(masses[i]))
        tag = 0
        for i, hm in enumerate(hyst):
            tag += 1
            if hm is None:
                ops.uniaxialMaterial("Elastic", tag, float(k[i]))
            elif hm.kind == "bilinear":
                ops.uniaxialMaterial("Steel01", tag, float(hm.yield_force), float(k[i]), float(hm.hardening_ratio))
            else:
                s = dy[i] ** hm.n
                ops.uniaxialMaterial("BoucWen", tag, float(hm.post_yield_ratio), float(k[i]), float(hm.n),
                                     float(hm.gamma / s), float(hm.beta / s), float(hm.A), 0.0, 0.0, 0.0)
            ops.element("zeroLength", tag, i, i + 1, "-mat", tag, "-dir", 1)
        storey_tags = list(range(1, n + 1))
        dashpots = [(0, i + 1, c) for i, c in enumerate(cg) if c != 0] + [
            (i + 1, j + 1, c) for (i, j), c in c_links.items()
        ]
        for i, j, c in dashpots:
            tag += 1
            ops.uniaxialMaterial("Viscous", tag, float(c), 1.0)
            ops.element("zeroLength", tag, i, j, "-mat", tag, "-dir", 1)
        ops.timeSeries("Path", 1, "-dt", float(dt), "-values", *a.tolist(), "-factor", 1.0)
        ops.pattern("UniformExcitation", 1, 1, "-accel", 1)
        ops.constraints("Plain")
        ops.numberer("Plain")
        ops.system("FullGeneral")
        ops.test("NormDispIncr", float(tol), 50)
        ops.algorithm("Newton")
        ops.integrator("Newmark", 0.5, 0.25)
        ops.analysis("Transient")
        # OpenSees starts Newmark from ü(0) = 0; the frame at rest under a ground acceleration a_0 ≠ 0 has the
        # relative acceleration ü(0) = −a_0 (M ü = −M 1 a_0; no spring or damper force yet). Without this the
        # start-up error is first order in the step.
        for i in range(n):
            ops.setNodeAccel(i + 1, 1, float(-a[0] * structure.B_omega[i, 0] / masses[i]), "-commit")
        N = a.size
        d = np.zeros((N, n))
        V = np.zeros((N, n))
        for step in range(1, N):
            if ops.analyze(1, float(dt)) != 0:
                raise RuntimeError(f"OpenSees failed to converge at t = {step * dt:.4f} s")
            d[step] = [ops.nodeDisp(i + 1, 1) for i in range(n)]
            # zeroLength "force" = [force on node i, force on node j]: the storey force is the one on node i.
            V[step] = [-ops.eleResponse(t, "force")[0] for t in storey_tags]
    finally:
        ops.wipe()
    drift = d - np.hstack([np.zeros((N, 1)), d[:, :-1]])
    return OpenSeesResult(np.arange(N) * dt, d, drift, V, time.perf_counter() - start)
