"""Hysteretic storeys inside MuJoCo: the Bouc–Wen activation callback and the storey forces read from MjData.

How the laws of :mod:`dobc_mj.model.hysteresis` live in the model (written by :func:`dobc_mj.physics.mjcf.building_xml`):

* **Bilinear** storeys use MuJoCo's own elasto-plastic state: the fixed tendon ``yield_i`` (``springyield`` δ_y,
  no stiffness of its own) keeps the plastic drift δ_p in ``mjData.plastic``, updated by MuJoCo's exact return
  map after each step; the actuator ``hyst_i`` on it applies −(1 − α) k clip(δ − δ_p, ±δ_y) through
  ``mjcb_act_bias`` at every integrator stage, so the stages of a step see the return-mapped force (MuJoCo's
  plain plastic spring, k (δ − δ_p) with δ_p frozen inside the step, would be first-order accurate).
* **Bouc–Wen** storeys are actuators ``hyst_i`` on the drift tendon with ``dyntype="user"``: their activation
  (``mjData.act``) is z, integrated by MuJoCo's integrator together with qpos and qvel (all four RK4 stages
  see the current z and δ̇). MuJoCo asks the global callback ``mjcb_act_dyn`` for ż; :func:`install` sets it
  to a numba-compiled C function (``numba.cfunc``, passed as a ctypes pointer, which the bindings accept), so
  ``mj_step``, ``mujoco.rollout``, ``mujoco.batch`` and the numba kernels all run it without Python. Without
  numba a Python callback with the same formula is installed (slower, same numbers to round-off).

The hysteretic state is therefore part of ``mjSTATE_FULLPHYSICS`` (``act`` and ``plastic``): saving and
restoring a state, the env's resets, rollouts and replays need nothing else.

The callbacks read a few arrays (``actuator_dynprm``, ``actuator_biasprm``, ``act``, ``plastic`` …) from the raw
``mjModel`` / ``mjData`` structs. Their byte offsets are found once per process by looking, in a probe model,
for the field whose value is the address of the array the bindings expose (the struct is read from its start
up to that field only), and the compiled callbacks are checked against the Python formulas before they are used.
"""

from __future__ import annotations

import ctypes

import mujoco
import numpy as np

from dobc_mj.model.structure import Structure
from dobc_mj.physics.mjcf import BILINEAR_TAG, BOUCWEN_TAG

__all__ = ["install", "install_for", "installed", "callback_kind", "needs_callback", "storey_forces",
           "bouc_wen_rate", "bilinear_bias"]

_STATE: dict = {}
# Two probes with different sizes: a zero-size array shares its address with the next array, so a field is
# accepted only where it holds the array's address in both (and the compiled callbacks are checked on both).
_PROBES = (
    """<mujoco><option timestep="0.001"/>
<worldbody><body><joint name="x" type="slide" axis="1 0 0"/><geom type="box" size=".1 .1 .1" mass="1"/></body>
<body><joint name="y" type="slide" axis="1 0 0" springyield="0.3" stiffness="1"/>
<geom type="box" size=".1 .1 .1" mass="1"/></body></worldbody>
<tendon><fixed name="t"><joint joint="x" coef="1"/><joint joint="y" coef="-1"/></fixed>
<fixed name="p" springyield="0.01"><joint joint="x" coef="1"/></fixed>
<fixed name="q" springyield="0.02"><joint joint="y" coef="1"/><joint joint="x" coef="-1"/></fixed></tendon>
<actuator><motor joint="y"/><general name="f" joint="y" dyntype="filter" dynprm="1"/>
<general name="h" tendon="t" dyntype="user" dynprm="1.3 0.6 0.2 2.5 0.07 0 0 0 0 {bw}" gainprm="-1"/>
<general name="b" tendon="q" gainprm="0" biastype="user" biasprm="3 0.02 0 0 0 0 0 0 0 {bl}"/></actuator>
<sensor><jointpos joint="x"/></sensor>
</mujoco>""",
    """<mujoco><option timestep="0.002"/>
<worldbody><body><joint name="x" type="slide" axis="1 0 0"/><geom type="box" size=".1 .1 .1" mass="2"/></body></worldbody>
<tendon><fixed name="p" springyield="0.05"><joint joint="x" coef="2"/></fixed></tendon>
<actuator><general name="b" tendon="p" gainprm="0" biastype="user" biasprm="5 0.05 0 0 0 0 0 0 0 {bl}"/>
<general name="h" joint="x" dyntype="user" dynprm="0.9 0.7 -0.3 1.5 0.02 0 0 0 0 {bw}" gainprm="-1"/>
<general joint="x" dyntype="integrator"/></actuator>
</mujoco>""",
)


def bouc_wen_rate(prm, z: float, v: float) -> float:
    """ż (1/s) from dynprm ``prm`` = [A, β, γ, n, δ_y, …], state z and drift rate v (m/s)."""
    A, beta, gamma, n, dy = prm[0], prm[1], prm[2], prm[3], prm[4]
    az = abs(z)
    return (A * v - beta * abs(v) * az ** (n - 1) * z - gamma * v * az**n) / dy


def bilinear_bias(prm, length: float, ref: float) -> float:
    """Actuator force (N) of a bilinear storey: −k_p clip(δ − δ_p, ±δ_y), biasprm ``prm`` = [k_p, δ_y, …]."""
    return -prm[0] * min(max(length - ref, -prm[1]), prm[1])


def _python_act_dyn(m, d, i):
    prm = m.actuator_dynprm[i]
    if prm[9] != BOUCWEN_TAG:
        return 0.0
    return bouc_wen_rate(prm, float(d.act[m.actuator_actadr[i]]), float(d.actuator_velocity[i]))


def _python_act_bias(m, d, i):
    prm = m.actuator_biasprm[i]
    if prm[9] != BILINEAR_TAG:
        return 0.0
    ref = d.plastic[m.tendon_plasticadr[m.actuator_trnid[i, 0]]]
    return bilinear_bias(prm, float(d.actuator_length[i]), float(ref))


def _field_offset(pairs, limit: int = 1 << 24) -> int:
    """Byte offset of the pointer field holding each array's address in its struct, for every
    ``(struct_address, array)`` pair. Reads each struct from its start up to that field only."""
    step = ctypes.sizeof(ctypes.c_void_p)
    for off in range(0, limit, step):
        if all(ctypes.c_void_p.from_address(addr + off).value == arr.ctypes.data for addr, arr in pairs):
            return off
    raise LookupError("field not found")


def _compiled_callbacks():
    """numba cfuncs ``(act_dyn, act_bias)``, or None when numba (or the struct layout lookup) is unavailable."""
    try:
        import numba
        from llvmlite import ir
        from numba import types
        from numba.extending import intrinsic
    except ImportError:
        return None
    models = [mujoco.MjModel.from_xml_string(x.format(bw=BOUCWEN_TAG, bl=BILINEAR_TAG)) for x in _PROBES]
    datas = [mujoco.MjData(m) for m in models]
    try:
        om = {f: _field_offset([(m._address, getattr(m, f)) for m in models])
              for f in ("actuator_dynprm", "actuator_biasprm", "actuator_actadr", "actuator_trnid", "tendon_plasticadr")}
        od = {f: _field_offset([(d._address, getattr(d, f)) for d in datas])
              for f in ("act", "actuator_velocity", "actuator_length", "plastic")}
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
    bw_tag, bl_tag = float(BOUCWEN_TAG), float(BILINEAR_TAG)
    o_dyn, o_bias, o_actadr = om["actuator_dynprm"], om["actuator_biasprm"], om["actuator_actadr"]
    o_trn, o_padr = om["actuator_trnid"], om["tendon_plasticadr"]
    o_act, o_vel, o_len, o_pl = od["act"], od["actuator_velocity"], od["actuator_length"], od["plastic"]
    sig = types.float64(types.voidptr, types.voidptr, types.intc)

    @numba.cfunc(sig, nopython=True)
    def act_dyn(m, d, i):
        p = 10 * i
        if f8(m, o_dyn, p + 9) != bw_tag:
            return 0.0
        A = f8(m, o_dyn, p)
        beta = f8(m, o_dyn, p + 1)
        gamma = f8(m, o_dyn, p + 2)
        n = f8(m, o_dyn, p + 3)
        dy = f8(m, o_dyn, p + 4)
        v = f8(d, o_vel, i)
        z = f8(d, o_act, i4(m, o_actadr, i))
        az = abs(z)
        return (A * v - beta * abs(v) * az ** (n - 1) * z - gamma * v * az**n) / dy

    @numba.cfunc(sig, nopython=True)
    def act_bias(m, d, i):
        p = 10 * i
        if f8(m, o_bias, p + 9) != bl_tag:
            return 0.0
        kp = f8(m, o_bias, p)
        dy = f8(m, o_bias, p + 1)
        ref = f8(d, o_pl, i4(m, o_padr, i4(m, o_trn, 2 * i)))
        e = f8(d, o_len, i) - ref
        return -kp * min(max(e, -dy), dy)

    # Check the compiled callbacks against the Python formulas on both probes before trusting the offsets.
    proto = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int)
    pairs = ((proto(act_dyn.address), _python_act_dyn), (proto(act_bias.address), _python_act_bias))
    for m, d in zip(models, datas):
        d.qpos[:] = np.linspace(0.031, -0.017, m.nq)
        d.qvel[:] = np.linspace(0.37, -0.2, m.nv)
        d.act[:] = np.linspace(0.3, -0.45, m.na)
        d.plastic[:] = np.linspace(0.004, -0.006, m.nplastic)
        mujoco.mj_forward(m, d)
        for fn, py in pairs:
            for i in range(m.nu):
                want = py(m, d, i)
                got = fn(m._address, d._address, i)
                if not (np.isfinite(got) and abs(got - want) <= 1e-12 * max(1.0, abs(want))):
                    return None
            if not any(py(m, d, i) != 0 for i in range(m.nu)):
                return None  # the probe must exercise the callback
    return act_dyn, act_bias


def install() -> str:
    """Install the hysteresis callbacks ``mjcb_act_dyn`` (Bouc–Wen ż) and ``mjcb_act_bias`` (bilinear force)
    once per process; return ``"compiled"`` (numba C functions) or ``"python"``.

    Raises ``RuntimeError`` if another ``mjcb_act_dyn`` / ``mjcb_act_bias`` is installed (they are global to the
    process: models with other user-dynamics or user-bias actuators cannot share them).
    """
    ours = _STATE.get("objects")
    current = (mujoco.get_mjcb_act_dyn(), mujoco.get_mjcb_act_bias())
    if ours is not None and current[0] is ours[0] and current[1] is ours[1]:
        return _STATE["kind"]
    for cur, what in zip(current, ("mjcb_act_dyn", "mjcb_act_bias")):
        if cur is not None and (ours is None or cur not in ours):
            raise RuntimeError(f"another {what} callback is installed; hysteretic storeys need dobc_mj's")
    cf = _STATE.get("cfuncs", False)
    if cf is False:
        cf = _STATE["cfuncs"] = _compiled_callbacks()
    if cf is not None:
        objects, kind = (cf[0].ctypes, cf[1].ctypes), "compiled"
    else:
        objects, kind = (_python_act_dyn, _python_act_bias), "python"
    mujoco.set_mjcb_act_dyn(objects[0])
    mujoco.set_mjcb_act_bias(objects[1])
    _STATE.update(kind=kind, objects=objects)
    return kind


def installed() -> bool:
    """True when :func:`install` has set the process's callbacks."""
    ours = _STATE.get("objects")
    return ours is not None and mujoco.get_mjcb_act_dyn() is ours[0] and mujoco.get_mjcb_act_bias() is ours[1]


def callback_kind() -> str | None:
    """``"compiled"``, ``"python"`` or None (not installed)."""
    return _STATE.get("kind") if installed() else None


def needs_callback(structure: Structure) -> bool:
    """True when the model of ``structure`` has hysteretic storeys (user actuator dynamics or bias)."""
    return structure.hysteresis is not None


def install_for(structure: Structure) -> str | None:
    """:func:`install` when ``structure`` has hysteretic storeys; returns the callback kind or None."""
    return install() if needs_callback(structure) else None


def storey_forces(model: mujoco.MjModel, data: mujoco.MjData, structure: Structure) -> np.ndarray:
    """(n,) N — storey spring forces V_i (positive resisting a positive drift δ_i), read from MjData.

    Linear storeys: k_i δ_i. Bilinear: α k δ + (1 − α) k clip(δ − δ_p, ±δ_y) with δ_p from ``mjData.plastic``.
    Bouc–Wen: α k δ + (1 − α) F_y z with z from ``mjData.act``. Dampers are not included.
    """
    n = structure.n
    k = structure.storey_stiffness()
    dyield = structure.yield_drift()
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
            V[i] = a * k[i] * delta[i] + (1 - a) * k[i] * np.clip(delta[i] - ref, -dyield[i], dyield[i])
        else:
            aid = model.actuator(f"hyst_{i + 1}").id
            z = data.act[model.actuator_actadr[aid]]
            V[i] = a * k[i] * delta[i] + (1 - a) * hm.yield_force * z
    return V
