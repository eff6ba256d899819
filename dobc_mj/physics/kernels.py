"""Compiled inner loops of the simulation layer (numba), and the one definition of the step's parts.

Why
---
A physics step of the paper's building costs ~10 µs in C; one pass of a plain-Python closed loop (read the
state, advance the observer, evaluate the TSMC law, check for divergence, write the controls, step, record)
costs ~80 µs. The functions here are written once, in the subset of Python that numba compiles, and used
by every path:

* :func:`advance` — one control period (hold U, write the ground drive and ω0 of each physics step, call
  ``mj_step``, keep what the sensors saw after the first step). :class:`~dobc_mj.physics.simulation.ShearFrameSim`
  runs it compiled (``mj_step`` called through its C address, looked up with ctypes, on the very ``MjData``
  the Python objects wrap) or, with ``compiled=False`` or without numba, as plain Python (the same source,
  with ``mujoco.mj_step`` on the Python objects): the same writes, the same ``mj_step`` calls.
* :func:`reward_terms` — the env's reward terms, numpy's pairwise summation reproduced so that the
  compiled and the plain path agree bitwise.
* :func:`needs_check` — the guard of the one divergence rule
  (:func:`~dobc_mj.physics.simulation.divergence_of`): kernels hand an episode back to Python at the first
  period where it fires, and the rule itself reports what happened.
* :func:`env_step` — the env's step (action → force, one period, state read-back, reward terms).
* kernels of compiled control laws by kind (:data:`LAW_KERNELS`; ``"tsmc"``: the TSMC law (14) with the
  observer (6)–(7) inlined), fed by :meth:`dobc_mj.control.base.Controller.compiled_law` — this module never
  imports a controller.

The compiled paths are optional: without numba, with ``DOBC_MJ_NO_JIT=1`` in the environment, or when
``libmujoco`` cannot be opened through ctypes, :func:`available` is False and the same functions run as
plain Python.
"""

from __future__ import annotations

import ctypes
import glob
import os
import types

import mujoco
import numpy as np

__all__ = ["available", "SimKernel", "LAW_KERNELS", "reward_terms", "needs_check", "np_sum", "MAX_FORCE"]

#: N: MuJoCo treats larger controls as a numerical blow-up (mjMAXVAL) and zeroes them; a request above it
#: is reported by the divergence rule.
MAX_FORCE = 1e10
_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
_BADCTRL = int(mujoco.mjtWarning.mjWARN_BADCTRL)

# ------------------------------------------------------------------------------------------ availability
try:
    import numba
    from numba.extending import intrinsic
except ImportError:  # the compiled paths are optional
    numba = None

_STATE: dict = {}


def _load():
    """The address of ``mj_step`` (int) or None; resolved once per process."""
    if "ok" in _STATE:
        return _STATE["ok"]
    _STATE["ok"] = None
    if numba is None or os.environ.get("DOBC_MJ_NO_JIT", "").strip() not in ("", "0"):
        return None
    here = os.path.dirname(mujoco.__file__)
    names = sorted(glob.glob(os.path.join(here, "libmujoco.so*")) + glob.glob(os.path.join(here, "libmujoco*.dylib"))
                   + glob.glob(os.path.join(here, "mujoco.dll")))  # fmt: skip
    for path in names:
        try:
            lib = ctypes.CDLL(path)  # already loaded by the bindings: the same library, the same globals
            addr = ctypes.cast(lib.mj_step, ctypes.c_void_p).value
            fwd = ctypes.cast(lib.mj_forward, ctypes.c_void_p).value
        except (OSError, AttributeError):
            continue
        if addr and fwd:
            _STATE["ok"], _STATE["forward"] = int(addr), int(fwd)
            break
    return _STATE["ok"]


def available() -> bool:
    """True when the compiled kernels can be used (numba importable, libmujoco reachable, not disabled)."""
    return _load() is not None


def _mj_step_py(step, m, d):
    """The plain path's physics call: ``m``, ``d`` are the MjModel and MjData themselves (``step`` unused)."""
    mujoco.mj_step(m, d)


def _mj_forward_py(fwd, m, d):
    """The plain path's forward pass (``fwd`` unused), as :meth:`ShearFrameSim.measure` does before reading."""
    mujoco.mj_forward(m, d)


# mj_step's address is an argument (not a ctypes global) so that numba can cache the kernels on disk.
if numba is not None:
    from llvmlite import ir as _ir

    _njit = numba.njit(cache=True)

    @intrinsic
    def _call_mj_step(typingctx, fptr, m, d):
        """mj_step(m, d) through its address ``fptr`` (all three are integers)."""

        def codegen(context, builder, signature, args):
            voidptr = _ir.IntType(8).as_pointer()
            fnty = _ir.FunctionType(_ir.VoidType(), [voidptr, voidptr])
            fn = builder.inttoptr(args[0], fnty.as_pointer())
            builder.call(fn, [builder.inttoptr(args[1], voidptr), builder.inttoptr(args[2], voidptr)])
            return context.get_dummy_value()

        return numba.types.void(numba.types.intp, numba.types.intp, numba.types.intp), codegen

    _call_mj_forward = _call_mj_step  # the same call through another address (mj_forward's)
else:  # plain Python: the same functions, uncompiled

    def _njit(f):
        return f

    _call_mj_step = _mj_step_py
    _call_mj_forward = _mj_forward_py


@_njit
def _pairwise_leaf(x, lo, n):
    # numpy's pairwise_sum (umath loops_utils.h) for n <= 128: sequential below 8, else 8 accumulators.
    if n < 8:
        res = 0.0
        for i in range(n):
            res += x[lo + i]
        return res
    r0, r1, r2, r3 = x[lo], x[lo + 1], x[lo + 2], x[lo + 3]
    r4, r5, r6, r7 = x[lo + 4], x[lo + 5], x[lo + 6], x[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += x[lo + i]
        r1 += x[lo + i + 1]
        r2 += x[lo + i + 2]
        r3 += x[lo + i + 3]
        r4 += x[lo + i + 4]
        r5 += x[lo + i + 5]
        r6 += x[lo + i + 6]
        r7 += x[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += x[lo + i]
        i += 1
    return res

@_njit
def pairwise_sum(x, lo, n):
    # numpy's sum of x[lo:lo+n], bitwise: halves (split at a multiple of 8) summed recursively above 128.
    # The recursion runs on an explicit stack: numba cannot cache recursive functions.
    if n <= 128:
        return _pairwise_leaf(x, lo, n)
    s_lo = np.empty(64, np.int64)
    s_n = np.empty(64, np.int64)
    s_stage = np.empty(64, np.int64)
    s_left = np.empty(64)
    s_lo[0], s_n[0], s_stage[0] = lo, n, 0
    sp = 1
    ret = 0.0
    while sp > 0:
        i = sp - 1
        m = s_n[i]
        if m <= 128:
            ret = _pairwise_leaf(x, s_lo[i], m)
            sp -= 1
            continue
        n2 = m // 2
        n2 -= n2 % 8
        if s_stage[i] == 0:  # sum the left half first
            s_stage[i] = 1
            s_lo[sp], s_n[sp], s_stage[sp] = s_lo[i], n2, 0
            sp += 1
        elif s_stage[i] == 1:  # left done (ret): now the right half
            s_left[i] = ret
            s_stage[i] = 2
            s_lo[sp], s_n[sp], s_stage[sp] = s_lo[i] + n2, m - n2, 0
            sp += 1
        else:
            ret = s_left[i] + ret
            sp -= 1
    return ret

@_njit
def advance(step, mp, dp, lay, qpos, qvel, ctrl, act, qfrc, sens, afrc, U, set_u, lo, hi, a, slope, w0,
            base, sub, smp):  # fmt: skip
    # One control period: hold U, step `sub` times with the ground drive and ω0 of each physics step, and
    # keep what the sensors saw after the first step (t_k with U applied): smp = [acc, drift, f, ω0, ẍg].
    # U (m,) are the commands of the m devices (m <= n); f their forces, in the first m of its n slots.
    n = lay[0]
    m = lay[6]
    vadr = lay[7 + n : 7 + 2 * n]
    acc = lay[7 + 2 * n : 7 + 3 * n]
    drift = lay[7 + 3 * n : 7 + 4 * n]
    uid = lay[7 + 4 * n : 7 + 4 * n + m]
    drive, act_adr, gacc = lay[3], lay[4], lay[5]
    if set_u:
        for i in range(m):  # np.clip's semantics (a NaN passes through, as in ShearFrameSim.clip_force)
            u = U[i]
            if u < lo[i]:
                u = lo[i]
            elif u > hi[i]:
                u = hi[i]
            ctrl[uid[i]] = u
    has_w0 = w0.shape[0] > 0
    for j in range(sub):
        p = base + j
        ctrl[drive] = slope[p]
        act[act_adr] = a[p]
        if has_w0:
            for i in range(n):
                qfrc[vadr[i]] = w0[p, i]
        _call_mj_step(step, mp, dp)
        if j == 0:
            for i in range(n):
                smp[i] = sens[acc[i]]
                smp[n + i] = sens[drift[i]]
                smp[2 * n + i] = afrc[uid[i]] if i < m else 0.0
                smp[3 * n + i] = w0[p, i] if has_w0 else 0.0
            smp[4 * n] = sens[gacc]

@_njit
def needs_check(d, warn, limit):
    # The guard of the one divergence rule (simulation.divergence_of): True when MuJoCo warned or a storey
    # displacement is non-finite or beyond ``limit``. Every path asks this before trusting a period.
    if warn[_BADQACC] > 0 or warn[_BADCTRL] > 0:
        return True
    for i in range(d.shape[0]):
        if not abs(d[i]) <= limit:
            return True
    return False


@_njit
def reward_terms(drift, dref, acc, acc_ref, U, F, w_drift, w_acc, w_ctrl):
    # The env's reward terms −w·mean((x / x_ref)²) for drift, absolute acceleration and force, with numpy's
    # pairwise summation (bitwise np.mean). Returns (r_drift, r_acc, r_ctrl). U, F: (m,) of the devices.
    n = drift.shape[0]
    m = U.shape[0]
    sq = np.empty(n)
    for i in range(n):
        t = drift[i] / dref[i]
        sq[i] = t * t
    r_drift = -w_drift * (pairwise_sum(sq, 0, n) / n)
    for i in range(n):
        t = acc[i] / acc_ref
        sq[i] = t * t
    r_acc = -w_acc * (pairwise_sum(sq, 0, n) / n)
    for i in range(m):
        t = U[i] / F[i]
        sq[i] = t * t
    r_ctrl = -w_ctrl * (pairwise_sum(sq, 0, m) / m)
    return r_drift, r_acc, r_ctrl


@_njit
def env_step(step, mp, dp, lay, qpos, qvel, ctrl, act, qfrc, sens, afrc, warn, lo, hi, a, slope, w0, base, sub,
             action, F, dref, par, out):  # fmt: skip
    # The env's step: device commands U = clip(action, -1, 1) F (m,), one control period, the state after it
    # and the reward terms. out (6n + 4) = [d, ḋ, drift, acc, f (device forces in the first m of n slots), ω0
    # (n each), ẍg, r_drift, r_acc, r_ctrl]; par = [w_drift, w_acc, w_ctrl, acc_ref, unused, divergence limit].
    # Returns 1 for a non-finite action (nothing done), 2 when the divergence rule must look, else 0.
    n = lay[0]
    m = lay[6]
    for i in range(m):
        if not np.isfinite(action[i]):
            return 1
    U = np.empty(m)
    for i in range(m):
        u = action[i]
        if u < -1.0:
            u = -1.0
        elif u > 1.0:
            u = 1.0
        U[i] = u * F[i]
    smp = np.empty(4 * n + 1)
    advance(step, mp, dp, lay, qpos, qvel, ctrl, act, qfrc, sens, afrc, U, True, lo, hi, a, slope, w0, base,
            sub, smp)  # fmt: skip
    qadr = lay[7 : 7 + n]
    vadr = lay[7 + n : 7 + 2 * n]
    prev = 0.0
    for i in range(n):
        d = qpos[qadr[i]]
        out[i] = d
        out[n + i] = qvel[vadr[i]]
        out[2 * n + i] = d - prev
        prev = d
    status = 2 if needs_check(out[:n], warn, par[5]) else 0
    r_drift, r_acc, r_ctrl = reward_terms(out[2 * n : 3 * n], dref, smp[:n], par[3], smp[2 * n : 2 * n + m], F, par[0],
                                          par[1], par[2])  # fmt: skip
    for i in range(n):
        out[3 * n + i] = smp[i]
        out[4 * n + i] = smp[2 * n + i]
        out[5 * n + i] = smp[3 * n + i]
    out[6 * n] = smp[4 * n]
    out[6 * n + 1] = r_drift
    out[6 * n + 2] = r_acc
    out[6 * n + 3] = r_ctrl
    return status


@_njit
def _observe(has_obs, H, V, st, ist, x, xi, w):
    # The observer (6)–(7) of a compiled law, as DisturbanceObserver.update: ξ̂_k = H [ξ̂_{k−1}; x_{k−1}; x_k;
    # U_{k−1}] (ξ̂ = 0 at the first call), ω̂0 = V ξ̂ into w; w = 0 without an observer.
    # st = [ξ̂ (q), x_{k−1} (2n), U held (n)], ist = [started].
    n = w.shape[0]
    nx = x.shape[0]
    q = V.shape[1]
    if has_obs:
        if ist[0]:
            for r in range(q):
                acc = 0.0
                for j in range(q):
                    acc += H[r, j] * st[j]
                for j in range(nx):
                    acc += H[r, q + j] * st[q + j]
                for j in range(nx):
                    acc += H[r, q + nx + j] * x[j]
                for j in range(n):
                    acc += H[r, q + 2 * nx + j] * st[q + nx + j]
                xi[r] = acc
        else:
            for r in range(q):
                xi[r] = 0.0
        for i in range(n):
            acc = 0.0
            for j in range(q):
                acc += V[i, j] * xi[j]
            w[i] = acc
    else:
        for i in range(n):
            w[i] = 0.0


@_njit
def _requests_stop(U, lo, hi, max_force):
    # As ShearFrameSim.check: a request beyond a finite capacity is clipped, not a divergence; a non-finite
    # or huge one (after the clip) goes back to Python, which redoes the period and reports it.
    for i in range(U.shape[0]):
        u = min(max(U[i], lo[i]), hi[i])
        if not (np.isfinite(U[i]) and abs(u) <= max_force):
            return True
    return False


@_njit
def _close_period(step, mp, dp, lay, qpos, qvel, ctrl, act, qfrc, sens, afrc, lo, hi, a, slope, w0, sub, k,
                  has_obs, st, ist, x, xm, xi, U, w, od, ov, ogd, ogv, oacc, odr, oga, oU, ow, dU, dw, dxi, smp):  # fmt: skip
    # Commit a compiled law's period k: its state st = [xi (q), xm (2n), U held (n)] — ξ̂ and the x_k it read
    # for the observer laws, x̂ and the prior for the Kalman law — with xi's rows in dxi (when has_obs), the
    # rows at t_k (the true x), the physics of the period with U held, and the force applied as the law's next
    # input (Controller.applied).
    n = lay[0]
    nx = 2 * n
    q = xi.shape[0]
    if has_obs:
        for r in range(q):
            st[r] = xi[r]
            dxi[k, r] = xi[r]
    for j in range(nx):
        st[q + j] = xm[j]
    ist[0] = 1
    for i in range(n):
        od[k, i] = x[i]
        ov[k, i] = x[n + i]
        dU[k, i] = U[i]
        dw[k, i] = w[i]
    ogd[k] = qpos[lay[1]]
    ogv[k] = qvel[lay[2]]
    advance(step, mp, dp, lay, qpos, qvel, ctrl, act, qfrc, sens, afrc, U, True, lo, hi, a, slope, w0,
            k * sub, sub, smp)  # fmt: skip
    for i in range(n):
        oacc[k, i] = smp[i]
        odr[k, i] = smp[n + i]
        oU[k, i] = smp[2 * n + i]
        ow[k, i] = smp[3 * n + i]
        st[q + nx + i] = smp[2 * n + i]
    oga[k] = smp[4 * n]


@_njit
def _read_state(lay, qpos, qvel, x):
    n = lay[0]
    for i in range(n):
        x[i] = qpos[lay[7 + i]]
        x[n + i] = qvel[lay[7 + n + i]]


@_njit
def _controller_view(fwd, mp, dp, sens, sadr, nz, om, k, x, xm):
    # What the controller reads at period k: the true state x, or (sadr given) the d_i, v_i sensors after a
    # forward pass plus the testbed's noise row k, as ShearFrameSim.measure gives them (recorded in om).
    if sadr.shape[0] == 0:
        for j in range(x.shape[0]):
            xm[j] = x[j]
        return
    _call_mj_forward(fwd, mp, dp)
    for j in range(sadr.shape[0]):
        xm[j] = sens[sadr[j]] + nz[k, j]
        om[k, j] = xm[j]


@_njit
def _period_buffers(n, q):
    # A compiled law's work arrays: x (what it reads), xt (the true state), ξ̂, ω̂0, U, the period's sample.
    return np.empty(2 * n), np.empty(2 * n), np.empty(q), np.empty(n), np.empty(n), np.empty(4 * n + 1)


@_njit
def _begin_period(lay, qpos, qvel, warn, limit, fwd, mp, dp, sens, sadr, nz, om, k, has_obs, H, V, st, ist, xt,
                  x, xi, w):  # fmt: skip
    # The start of a compiled law's period k: the true state into xt; False when the divergence rule must
    # look (nothing else done); else what the law reads into x (_controller_view) and ω̂0 into w (_observe).
    _read_state(lay, qpos, qvel, xt)
    if needs_check(xt[: lay[0]], warn, limit):
        return False
    _controller_view(fwd, mp, dp, sens, sadr, nz, om, k, xt, x)
    _observe(has_obs, H, V, st, ist, x, xi, w)
    return True


@_njit
def tsmc_run(step, mp, dp, lay, qpos, qvel, ctrl, act, qfrc, sens, afrc, warn, lo, hi, a, slope, w0, sub,
             k0, k1, limit, max_force, fwd, sadr, nz, om, ckp, cki, ckv, mdiag, mpt, mix, mval, g, rho, has_obs,
             H, V, st, ist, od, ov, ogd, ogv, oacc, odr, oga, oU, ow, ds, dU, dw, dxi):  # fmt: skip
    # Control periods k0 … k1−1 of the closed loop (ShearFrameSim.run) with TSMCController.__call__ (and
    # DisturbanceObserver.update) inlined. st = [ξ̂ (q), x_{k−1} (2n), U held (n)], ist = [started].
    # The law reads x (the true state) or its sensors (_controller_view: sadr, nz, om).
    # Returns the first period not done: k1, or the period where anything unusual must go to Python.
    n = lay[0]
    q = V.shape[1]
    beta, gam, gam2, inv_bg, K1, K2 = g[0], g[1], g[2], g[3], g[4], g[5]
    x, xt, xi, w, U, smp = _period_buffers(n, q)
    s = np.empty(n)
    av = np.empty(n)
    aa = np.empty(n)
    ma = np.empty(n)
    for k in range(k0, k1):
        if not _begin_period(lay, qpos, qvel, warn, limit, fwd, mp, dp, sens, sadr, nz, om, k, has_obs, H, V, st,
                             ist, xt, x, xi, w):  # fmt: skip
            return k
        # TSMC law (14), in the order of TSMCController.__call__
        for i in range(n):
            v = x[n + i]
            av[i] = abs(v)
            s[i] = np.copysign(av[i] ** gam[i], v) * beta[i] + x[i]
        for i in range(n):
            ai = np.copysign(av[i] ** gam2[i], x[n + i]) * inv_bg[i]
            bi = np.copysign(abs(s[i]) ** rho, s[i]) * K2[i]
            ai += bi
            ai += K1[i] * s[i]
            aa[i] = ai
        if mdiag.shape[0] > 0:
            for i in range(n):
                ma[i] = aa[i] * mdiag[i]
        else:
            for i in range(n):
                acc = 0.0
                for z in range(mpt[i], mpt[i + 1]):
                    acc += mval[z] * aa[mix[z]]
                ma[i] = acc
        for i in range(n):
            acc = 0.0
            for z in range(ckp[i], ckp[i + 1]):
                acc += ckv[z] * x[cki[z]]
            U[i] = acc - (ma[i] + w[i])
        if _requests_stop(U, lo, hi, max_force):
            return k  # nothing committed: Python redoes period k and reports the divergence
        for i in range(n):
            ds[k, i] = s[i]
        _close_period(step, mp, dp, lay, qpos, qvel, ctrl, act, qfrc, sens, afrc, lo, hi, a, slope, w0, sub, k,
                      has_obs, st, ist, xt, x, xi, U, w, od, ov, ogd, ogv, oacc, odr, oga, oU, ow, dU, dw, dxi, smp)  # fmt: skip
    return k1


@_njit
def linear_run(step, mp, dp, lay, qpos, qvel, ctrl, act, qfrc, sens, afrc, warn, lo, hi, a, slope, w0, sub,
               k0, k1, limit, max_force, fwd, sadr, nz, om, Fd, Fv, has_obs, H, V, st, ist, od, ov, ogd, ogv,
               oacc, odr, oga, oU, ow, dU, dw, dxi):  # fmt: skip
    # Control periods k0 … k1−1 of the closed loop with a linear state feedback U = F_d d + F_v ḋ − ω̂0
    # (LQR, H∞, and DOBC+LQR with the observer (6)–(7)), as their __call__ computes it; as tsmc_run otherwise.
    n = lay[0]
    q = V.shape[1]
    x, xt, xi, w, U, smp = _period_buffers(n, q)
    for k in range(k0, k1):
        if not _begin_period(lay, qpos, qvel, warn, limit, fwd, mp, dp, sens, sadr, nz, om, k, has_obs, H, V, st,
                             ist, xt, x, xi, w):  # fmt: skip
            return k
        for i in range(n):
            acc_d = 0.0
            acc_v = 0.0
            for j in range(n):
                acc_d += Fd[i, j] * x[j]
                acc_v += Fv[i, j] * x[n + j]
            U[i] = (acc_d + acc_v) - w[i]
        if _requests_stop(U, lo, hi, max_force):
            return k
        _close_period(step, mp, dp, lay, qpos, qvel, ctrl, act, qfrc, sens, afrc, lo, hi, a, slope, w0, sub, k,
                      has_obs, st, ist, xt, x, xi, U, w, od, ov, ogd, ogv, oacc, odr, oga, oU, ow, dU, dw, dxi, smp)  # fmt: skip
    return k1


@_njit
def _row_products(A, x, B, u, r):
    # ((A x)_r, (B u)_r), each summed in order.
    ax = 0.0
    for j in range(x.shape[0]):
        ax += A[r, j] * x[j]
    bu = 0.0
    for j in range(u.shape[0]):
        bu += B[r, j] * u[j]
    return ax, bu


@_njit
def kalman_run(step, mp, dp, lay, qpos, qvel, ctrl, act, qfrc, sens, afrc, warn, lo, hi, a, slope, w0, sub,
               k0, k1, limit, max_force, fwd, sadr, nz, om, K, Ad, Bd, Ca, Da, Mg, st, ist, od, ov, ogd, ogv,
               oacc, odr, oga, oU, ow, dU, dw, dxh):  # fmt: skip
    # Control periods k0 … k1−1 of LQGController: the readings y (its `wants`, from the sensors: sadr, nz,
    # om), the Kalman filter (KalmanEstimator.predict, then .update) and U = −K x̂, as its __call__ computes
    # them. st = [x̂_{k−1} (2n), prior (2n), U held (n)], ist = [started]; as tsmc_run otherwise.
    n = lay[0]
    nx = 2 * n
    xt = np.empty(nx)
    y = np.empty(sadr.shape[0])
    prior = np.empty(nx)
    xh = np.empty(nx)
    U = np.empty(n)
    w = np.zeros(n)
    innov = np.empty(n)
    smp = np.empty(4 * n + 1)
    for k in range(k0, k1):
        _read_state(lay, qpos, qvel, xt)
        if needs_check(xt[:n], warn, limit):
            return k
        _controller_view(fwd, mp, dp, sens, sadr, nz, om, k, xt, y)
        held = st[2 * nx :]
        for r in range(nx):
            if ist[0]:  # predict: prior = A_d x̂_{k−1} + B_d U_{k−1}
                ax, bu = _row_products(Ad, st[:nx], Bd, held, r)
                prior[r] = ax + bu
            else:
                prior[r] = st[nx + r]
        for i in range(n):  # y − C_a prior − D_a U_{k−1}
            ax, bu = _row_products(Ca, prior, Da, held, i)
            innov[i] = (y[i] - ax) - bu
        for r in range(nx):
            acc = 0.0
            for j in range(n):
                acc += Mg[r, j] * innov[j]
            xh[r] = prior[r] + acc
        for i in range(n):
            acc = 0.0
            for j in range(nx):
                acc += K[i, j] * xh[j]
            U[i] = -acc
        if _requests_stop(U, lo, hi, max_force):
            return k
        _close_period(step, mp, dp, lay, qpos, qvel, ctrl, act, qfrc, sens, afrc, lo, hi, a, slope, w0, sub, k,
                      True, st, ist, xt, prior, xh, U, w, od, ov, ogd, ogv, oacc, odr, oga, oU, ow, dU, dw, dxh, smp)  # fmt: skip
    return k1


@_njit
def mlp_run(step, mp, dp, lay, qpos, qvel, ctrl, act, qfrc, sens, afrc, warn, lo, hi, a, slope, w0, sub,
            k0, k1, limit, max_force, fwd, sadr, nz, om, dims, Wf, bf, relu, squash_tanh, obs_scale, obs_mean,
            inv_std, obs_clip, force_limit, st, ist, od, ov, ogd, ogv, oacc, odr, oga, oU, ow, dU, da, dw):  # fmt: skip
    # Control periods k0 … k1−1 of PolicyController: z = clip(((x / scale) − mean) · inv_std, ±clip), the
    # layers h ↦ act(h W_l + b_l) (none after the last; W_l row-major in Wf, b_l in bf, widths in dims),
    # a = tanh(h) or clip(h, ±1), U = a · F, as its __call__ computes them (its matrix products are summed in
    # order here, by BLAS there: equal to round-off). The law reads x or its sensors (_controller_view).
    # st = [x_{k−1} (2n), U held (n)] (the law keeps no state), dw a scratch (N, n); as tsmc_run otherwise.
    n = lay[0]
    nx = 2 * n
    width = 0
    for l in range(dims.shape[0]):
        width = max(width, dims[l])
    x, xt, xi, w, U, smp = _period_buffers(n, 0)
    H0 = np.empty((0, 0))
    V0 = np.empty((n, 0))
    h = np.empty(width)
    g = np.empty(width)
    dxi = np.empty((0, 0))
    for k in range(k0, k1):
        if not _begin_period(lay, qpos, qvel, warn, limit, fwd, mp, dp, sens, sadr, nz, om, k, False, H0, V0, st,
                             ist, xt, x, xi, w):  # fmt: skip
            return k
        for j in range(nx):  # comparisons, not min/max: a NaN passes through, as in np.clip and np.maximum
            z = (x[j] / obs_scale[j] - obs_mean[j]) * inv_std[j]
            if z < -obs_clip:
                z = -obs_clip
            elif z > obs_clip:
                z = obs_clip
            h[j] = z
        wo = 0
        bo = 0
        last = dims.shape[0] - 2
        for l in range(dims.shape[0] - 1):
            din, dout = dims[l], dims[l + 1]
            for c in range(dout):
                acc = 0.0
                for r in range(din):
                    acc += h[r] * Wf[wo + r * dout + c]
                v = acc + bf[bo + c]
                if l < last:
                    if relu:
                        if v < 0.0:
                            v = 0.0
                    else:
                        v = np.tanh(v)
                g[c] = v
            for c in range(dout):
                h[c] = g[c]
            wo += din * dout
            bo += dout
        for i in range(n):
            ai = h[i]
            if squash_tanh:
                ai = np.tanh(ai)
            elif ai < -1.0:
                ai = -1.0
            elif ai > 1.0:
                ai = 1.0
            g[i] = ai
            U[i] = ai * force_limit[i]
            w[i] = 0.0
        if _requests_stop(U, lo, hi, max_force):
            return k  # nothing committed: Python redoes period k
        for i in range(n):
            da[k, i] = g[i]
        _close_period(step, mp, dp, lay, qpos, qvel, ctrl, act, qfrc, sens, afrc, lo, hi, a, slope, w0, sub, k,
                      False, st, ist, xt, x, xi, U, w, od, ov, ogd, ogv, oacc, odr, oga, oU, ow, dU, dw, dxi, smp)  # fmt: skip
    return k1


_KERNELS = ("pairwise_sum", "advance", "needs_check", "reward_terms", "env_step", "_observe", "_requests_stop",
            "_close_period", "_read_state", "_controller_view", "_begin_period", "_period_buffers", "tsmc_run",
            "linear_run", "_row_products", "kalman_run", "mlp_run")
_PLAIN: dict = {}


def _plain_functions() -> dict:
    """The kernels as plain Python: the same source with ``mj_step`` called on the Python objects."""
    if not _PLAIN:
        if numba is None:
            _PLAIN.update({k: globals()[k] for k in _KERNELS})
        else:
            g = dict(globals())
            g["_call_mj_step"] = _mj_step_py
            g["_call_mj_forward"] = _mj_forward_py
            for k in _KERNELS:
                f = globals()[k].py_func
                g[k] = types.FunctionType(f.__code__, g, k, f.__defaults__, f.__closure__)
            _PLAIN.update({k: g[k] for k in _KERNELS})
    return _PLAIN


def _compiled_functions() -> dict:
    return {k: globals()[k] for k in _KERNELS}


def np_sum(x) -> float:
    """Σx with numpy's pairwise summation, from the compiled kernel (for tests: it must equal ``np.sum``)."""
    if not available():
        raise RuntimeError("the compiled kernels are not available")
    x = np.ascontiguousarray(x, dtype=float).reshape(-1)
    return float(pairwise_sum(x, 0, x.size))


# ------------------------------------------------------------------------------------------ one simulation
class SimKernel:
    """The step functions bound to one model and its data: compiled, or the same source as plain Python.

    Parameters
    ----------
    model, data : MjModel, MjData
    layout : Layout
        Named addresses (:class:`~dobc_mj.physics.simulation.Layout`).
    compiled : bool
        Use the numba kernels when :func:`available` (else, or when False, the plain functions).
    """

    def __init__(self, model, data, layout, *, compiled: bool = True):
        addr = _load() if compiled else None
        self.compiled = addr is not None
        if self.compiled:
            self._step, self._mp, self._dp = addr, int(model._address), int(data._address)
            self._fwd = _STATE["forward"]
            self.fn = _compiled_functions()
        else:
            self._step, self._mp, self._dp, self._fwd = 0, model, data, 0
            self.fn = _plain_functions()
        self.n = layout.n
        self.m = layout.m
        self.lay = layout.packed()
        # Live views of MjData's buffers (MjData never reallocates them).
        self.views = (data.qpos, data.qvel, data.ctrl, data.act, data.qfrc_applied, data.sensordata,
                      data.actuator_force)  # fmt: skip
        self.warn = data.warning.number
        self.lo, self.hi = layout.force_bounds(model)
        self.smp = np.zeros(4 * self.n + 1)

    def advance(self, episode, k: int, U) -> np.ndarray:
        """Control period ``k`` of ``episode`` with the device commands ``U`` (m,) N held (None: leave the
        actuators as they are); returns the sample [acc (n), drift (n), device forces (m, in n slots), ω0 (n),
        ẍg] (a buffer reused by the next call)."""
        Uarr = np.zeros(self.m) if U is None else np.ascontiguousarray(U, dtype=float)
        self.fn["advance"](self._step, self._mp, self._dp, self.lay, *self.views, Uarr, U is not None, self.lo,
                           self.hi, episode.a, episode.slope, episode.w0_rows, k * episode.sub, episode.sub,
                           self.smp)  # fmt: skip
        return self.smp

    def env_step(self, episode, k: int, action, F, dref, par, out) -> int:
        """The env's step at period ``k`` (see :func:`env_step`)."""
        return self.fn["env_step"](self._step, self._mp, self._dp, self.lay, *self.views, self.warn, self.lo,
                                   self.hi, episode.a, episode.slope, episode.w0_rows, k * episode.sub,
                                   episode.sub, action, F, dref, par, out)  # fmt: skip

    def reward_terms(self, *args):
        """:func:`reward_terms` on the same footing (compiled or plain) as this kernel."""
        return self.fn["reward_terms"](*args)

    def needs_check(self, d, limit: float) -> bool:
        return bool(self.fn["needs_check"](d, self.warn, limit))

    def run_law(self, law, episode, k0: int, k1: int, limit: float, out: dict, rows: dict, state: np.ndarray,
                started: np.ndarray, view=None) -> int:  # fmt: skip
        """Periods k0 … k1−1 of a closed loop with a compiled ``law`` (:class:`~dobc_mj.control.base.CompiledLaw`);
        fills ``out`` (the run's rows) and ``rows`` (the law's signals), updates ``state``/``started`` in
        place; returns the first period not done (< k1 where the divergence rule must look).

        ``view`` = (sensor addresses (2n,), noise (N, 2n), readings out (N, 2n)): the law reads the d_i, v_i
        sensors plus the noise instead of the true state (None: the true state)."""
        if view is None:
            view = (np.zeros(0, np.int64), np.zeros((0, 0)), np.zeros((0, 0)))
        return LAW_KERNELS[law.kind](self, law, episode, k0, k1, limit, out, rows, state, started, view)


def _run_tsmc(kern: SimKernel, law, episode, k0, k1, limit, out, rows, state, started, view) -> int:
    dxi = rows.get("xi_hat", np.zeros((0, 0)))
    return kern.fn["tsmc_run"](kern._step, kern._mp, kern._dp, kern.lay, *kern.views, kern.warn, kern.lo, kern.hi,
                               episode.a, episode.slope, episode.w0_rows, episode.sub, k0, k1, limit, MAX_FORCE,
                               kern._fwd, *view, *law.params, state, started, out["d"], out["d_dot"], out["ground_disp"],
                               out["ground_vel"], out["acc_abs"], out["drift"], out["ground_acc"], out["U"],
                               out["omega0"], rows["s"], rows["U"], rows["omega0_hat"], dxi)  # fmt: skip


def _run_linear(kern: SimKernel, law, episode, k0, k1, limit, out, rows, state, started, view) -> int:
    dxi = rows.get("xi_hat", np.zeros((0, 0)))
    return kern.fn["linear_run"](kern._step, kern._mp, kern._dp, kern.lay, *kern.views, kern.warn, kern.lo,
                                 kern.hi, episode.a, episode.slope, episode.w0_rows, episode.sub, k0, k1, limit,
                                 MAX_FORCE, kern._fwd, *view, *law.params, state, started, out["d"], out["d_dot"], out["ground_disp"],
                                 out["ground_vel"], out["acc_abs"], out["drift"], out["ground_acc"], out["U"],
                                 out["omega0"], rows["U"], rows["omega0_hat"], dxi)  # fmt: skip


def _run_kalman(kern: SimKernel, law, episode, k0, k1, limit, out, rows, state, started, view) -> int:
    if view[0].shape[0] != kern.n:
        raise ValueError(f"the Kalman law reads {kern.n} sensors (its wants); the view gives {view[0].shape[0]}")
    return kern.fn["kalman_run"](kern._step, kern._mp, kern._dp, kern.lay, *kern.views, kern.warn, kern.lo,
                                 kern.hi, episode.a, episode.slope, episode.w0_rows, episode.sub, k0, k1, limit,
                                 MAX_FORCE, kern._fwd, *view, *law.params, state, started, out["d"], out["d_dot"],
                                 out["ground_disp"], out["ground_vel"], out["acc_abs"], out["drift"],
                                 out["ground_acc"], out["U"], out["omega0"], rows["U"],
                                 np.zeros((rows["U"].shape[0], kern.n)), rows["x_hat"])  # fmt: skip


def _run_mlp(kern: SimKernel, law, episode, k0, k1, limit, out, rows, state, started, view) -> int:
    return kern.fn["mlp_run"](kern._step, kern._mp, kern._dp, kern.lay, *kern.views, kern.warn, kern.lo, kern.hi,
                              episode.a, episode.slope, episode.w0_rows, episode.sub, k0, k1, limit, MAX_FORCE,
                              kern._fwd, *view, *law.params, state, started, out["d"], out["d_dot"],
                              out["ground_disp"], out["ground_vel"], out["acc_abs"], out["drift"], out["ground_acc"],
                              out["U"], out["omega0"], rows["U"], rows["action"],
                              np.zeros((rows["U"].shape[0], kern.n)))  # fmt: skip


#: Kernels of compiled control laws, by :attr:`CompiledLaw.kind <dobc_mj.control.base.CompiledLaw.kind>`.
LAW_KERNELS = {"tsmc": _run_tsmc, "linear": _run_linear, "kalman": _run_kalman, "mlp": _run_mlp}
