"""Hysteretic storeys inside MuJoCo: the Bouc–Wen activation callback and the storey forces read from MjData.

How the laws of :mod:`dobc_mj.model.hysteresis` live in the model (written by :func:`dobc_mj.physics.mjcf.building_xml`):

* **Bilinear** storeys use MuJoCo's own elasto-plasticity: the fixed tendon ``yield_i`` (stiffness (1 − α) k_i,
  ``springyield`` δ_y) keeps its spring reference in ``mjData.plastic``; MuJoCo updates it by an exact return map
  after each step. No callback is involved.
* **Bouc–Wen** storeys are actuators ``hyst_i`` on the drift tendon with ``dyntype="user"``: their activation
  (``mjData.act``) is z, integrated by MuJoCo's integrator together with qpos and qvel (all four RK4 stages
  see the current z and δ̇). MuJoCo asks the global callback ``mjcb_act_dyn`` for ż; :func:`install` sets it
  to a numba-compiled C function (``numba.cfunc``, passed as a ctypes pointer, which the bindings accept), so
  ``mj_step``, ``mujoco.rollout``, ``mujoco.batch`` and the numba kernels all run it without Python. Without
  numba a Python callback with the same formula is installed (slower, same numbers to round-off).

The hysteretic state is therefore part of ``mjSTATE_FULLPHYSICS`` (``act`` and ``plastic``): saving and
restoring a state, the env's resets, rollouts and replays need nothing else.

The callback reads ``actuator_dynprm``, ``actuator_actadr``, ``act`` and ``actuator_velocity`` from the raw
``mjModel`` / ``mjData`` structs. Their byte offsets are found once per process by looking, in a probe model,
for the field whose value is the address of the array the bindings expose (the struct is read from its start
up to that field only), and the compiled callback is checked against the Python formula before it is used.
"""

from __future__ import annotations

import ctypes

import mujoco
import numpy as np

from dobc_mj.model.structure import Structure
from dobc_mj.physics.mjcf import BOUCWEN_TAG

__all__ = ["install", "install_for", "installed", "callback_kind", "needs_callback", "storey_forces", "bouc_wen_rate"]

_STATE: dict = {}
# Two probes with different sizes: a zero-size array shares its address with the next array, so a field is
# accepted only where it holds the array's address in both (and the compiled callback is checked on both).
_PROBES = (
    """<mujoco><option timestep="0.001"/>
<worldbody><body><joint name="x" type="slide" axis="1 0 0"/><geom type="box" size=".1 .1 .1" mass="1"/></body>
<body><joint name="y" type="slide" axis="1 0 0"/><geom type="box" size=".1 .1 .1" mass="1"/></body></worldbody>
<tendon><fixed name="t"><joint joint="x" coef="1"/><joint joint="y" coef="-1"/></fixed></tendon>
<actuator><motor joint="y"/><general name="f" joint="y" dyntype="filter" dynprm="1"/>
<general name="h" tendon="t" dyntype="user" dynprm="1.3 0.6 0.2 2.5 0.07 0 0 0 0 {tag}" gainprm="-1"/></actuator>
<sensor><jointpos joint="x"/></sensor>
</mujoco>""",
    """<mujoco><option timestep="0.002"/>
<worldbody><body><joint name="x" type="slide" axis="1 0 0"/><geom type="box" size=".1 .1 .1" mass="2"/></body></worldbody>
<actuator><general name="h" joint="x" dyntype="user" dynprm="0.9 0.7 -0.3 1.5 0.02 0 0 0 0 {tag}" gainprm="-1"/>
<general joint="x" dyntype="integrator"/></actuator>
</mujoco>""",
)


def bouc_wen_rate(prm, z: float, v: float) -> float:
    """ż (1/s) from dynprm ``prm`` = [A, β, γ, n, δ_y, …], state z and drift rate v (m/s)."""
    A, beta, gamma, n, dy = prm[0], prm[1], prm[2], prm[3], prm[4]
    az = abs(z)
    return (A * v - beta * abs(v) * az ** (n - 1) * z - gamma * v * az**n) / dy


def _python_act_dyn(m, d, i):
    prm = m.actuator_dynprm[i]
    if prm[9] != BOUCWEN_TAG:
        return 0.0
    return bouc_wen_rate(prm, float(d.act[m.actuator_actadr[i]]), float(d.actuator_velocity[i]))


def _field_offset(pairs, limit: int = 1 << 24) -> int:
    """Byte offset of the pointer field holding each array's address in its struct, for every
    ``(struct_address, array)`` pair. Reads each struct from its start up to that field only."""
    step = ctypes.sizeof(ctypes.c_void_p)
    for off in range(0, limit, step):
        if all(ctypes.c_void_p.from_address(addr + off).value == arr.ctypes.data for addr, arr in pairs):
            return off
    raise LookupError("field not found")


def _compiled_act_dyn():
    """A numba cfunc for mjcb_act_dyn, or None when numba (or the struct layout lookup) is unavailable."""
    try:
        import numba
        from llvmlite import ir
        from numba import types
        from numba.extending import intrinsic
    except ImportError:
        return None
    models = [mujoco.MjModel.from_xml_string(x.format(tag=BOUCWEN_TAG)) for x in _PROBES]
    datas = [mujoco.MjData(m) for m in models]
    try:
        o_prm = _field_offset([(m._address, m.actuator_dynprm) for m in models])
        o_adr = _field_offset([(m._address, m.actuator_actadr) for m in models])
        o_act = _field_offset([(d._address, d.act) for d in datas])
        o_vel = _field_offset([(d._address, d.actuator_velocity) for d in datas])
    except (LookupError, AttributeError, ValueError):
        return None

    def deref(kind):
        @intrinsic
        def load(typingctx, base, off, idx):
            ret = types.float64 if kind == "f8" else types.int32

            def codegen(context, builder, sig, args):
                b, o, i = args
                lt = ir.DoubleType() if kind == "f8" else ir.IntType(32)
                field = builder.gep(builder.bitcast(b, ir.IntType(8).as_pointer()), [o])
                ptr = builder.load(builder.bitcast(field, lt.as_pointer().as_pointer()))
                return builder.load(builder.gep(ptr, [i]))

            return ret(base, off, idx), codegen

        return load

    f8, i4 = deref("f8"), deref("i4")
    tag = float(BOUCWEN_TAG)

    @numba.cfunc(types.float64(types.voidptr, types.voidptr, types.intc), nopython=True)
    def act_dyn(m, d, i):
        p = 10 * i
        if f8(m, o_prm, p + 9) != tag:
            return 0.0
        A = f8(m, o_prm, p)
        beta = f8(m, o_prm, p + 1)
        gamma = f8(m, o_prm, p + 2)
        n = f8(m, o_prm, p + 3)
        dy = f8(m, o_prm, p + 4)
        v = f8(d, o_vel, i)
        z = f8(d, o_act, i4(m, o_adr, i))
        az = abs(z)
        return (A * v - beta * abs(v) * az ** (n - 1) * z - gamma * v * az**n) / dy

    # Check the compiled callback against the formula on the probe before trusting the offsets.
    fn = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int)(act_dyn.address)
    for m, d in zip(models, datas):
        d.qvel[:] = np.linspace(0.37, -0.2, m.nv)
        d.act[:] = np.linspace(0.3, -0.45, m.na)
        mujoco.mj_forward(m, d)
        for i in range(m.nu):
            want = _python_act_dyn(m, d, i)
            got = fn(m._address, d._address, i)
            if not (np.isfinite(got) and abs(got - want) <= 1e-12 * max(1.0, abs(want))):
                return None
    return act_dyn


def install() -> str:
    """Install the Bouc–Wen ``mjcb_act_dyn`` (once per process); return ``"compiled"`` or ``"python"``.

    Raises ``RuntimeError`` if another ``mjcb_act_dyn`` is already installed (the callback is global to the
    process: a model with other user-dynamics actuators cannot share it).
    """
    if "kind" in _STATE:
        current = mujoco.get_mjcb_act_dyn()
        if current is _STATE["object"]:
            return _STATE["kind"]
    current = mujoco.get_mjcb_act_dyn()
    if current is not None and current is not _STATE.get("object"):
        raise RuntimeError("another mjcb_act_dyn callback is installed; Bouc–Wen storeys need dobc_mj's")
    cf = _STATE.get("cfunc", False)
    if cf is False:
        cf = _STATE["cfunc"] = _compiled_act_dyn()
    if cf is not None:
        obj, kind = cf.ctypes, "compiled"
    else:
        obj, kind = _python_act_dyn, "python"
    mujoco.set_mjcb_act_dyn(obj)
    _STATE.update(kind=kind, object=obj)
    return kind


def installed() -> bool:
    """True when :func:`install` has set the process's ``mjcb_act_dyn``."""
    return "object" in _STATE and mujoco.get_mjcb_act_dyn() is _STATE["object"]


def callback_kind() -> str | None:
    """``"compiled"``, ``"python"`` or None (not installed)."""
    return _STATE.get("kind") if installed() else None


def needs_callback(structure: Structure) -> bool:
    """True when the model of ``structure`` has Bouc–Wen storeys (user actuator dynamics)."""
    return structure.hysteresis is not None and any(h is not None and h.kind == "bouc-wen" for h in structure.hysteresis)


def install_for(structure: Structure) -> str | None:
    """:func:`install` when ``structure`` has Bouc–Wen storeys; returns the callback kind or None."""
    return install() if needs_callback(structure) else None


def storey_forces(model: mujoco.MjModel, data: mujoco.MjData, structure: Structure) -> np.ndarray:
    """(n,) N — storey spring forces V_i (positive resisting a positive drift δ_i), read from MjData.

    Linear storeys: k_i δ_i. Bilinear: α k δ + (1 − α) k (δ − δ_p) with δ_p from ``mjData.plastic``.
    Bouc–Wen: α k δ − (actuator force of ``hyst_i``) = α k δ + (1 − α) F_y z. Dampers are not included.
    ``data`` must be current (after ``mj_forward`` or a step's sensors).
    """
    n = structure.n
    k = structure.storey_stiffness()
    qadr = [model.jnt_qposadr[model.joint(f"x_{i + 1}").id] for i in range(n)]
    d = np.array([data.qpos[a] for a in qadr])
    delta = np.diff(np.concatenate([[0.0], d]))
    V = k * delta
    if structure.hysteresis is None:
        return V
    for i, hm in enumerate(structure.hysteresis):
        if hm is None:
            continue
        a = hm.hardening_ratio
        if hm.kind == "bilinear":
            ref = data.plastic[model.tendon_plasticadr[model.tendon(f"yield_{i + 1}").id]]
            V[i] = a * k[i] * delta[i] + (1 - a) * k[i] * (delta[i] - ref)
        else:
            aid = model.actuator(f"hyst_{i + 1}").id
            z = data.act[model.actuator_actadr[aid]]
            V[i] = a * k[i] * delta[i] + (1 - a) * hm.yield_force * z
    return V
