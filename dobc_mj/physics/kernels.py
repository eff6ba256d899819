"""Fast paths of the simulation layer: compiled inner loops (numba) and the batched closed-loop sweep.

Why
---
A physics step of the paper's building costs ~10 µs in C; one pass of the plain-Python closed loop (read the
state, advance the observer, evaluate the TSMC law, check for divergence, write the controls, step, record)
costs ~80 µs. The kernels here run the *same sequence of operations* from numba-compiled code: the same
``mj_step`` (called through its C address, looked up with ctypes, on the very ``MjData`` the Python
objects wrap), the same inputs written
before every step, the controller's arithmetic in the same order. Physics and sensors are therefore bitwise
those of the Python loop for the same controls; controls agree to round-off (a matrix-vector product is
summed in another order than BLAS sums it, ~1e-16 relative).

* :class:`SimKernel` — bound to one :class:`~dobc_mj.physics.simulation.ShearFrameSim`: ``advance`` (one control
  period, what :meth:`ShearFrameSim.advance` does), ``env_step`` (the env's step with its rewards) and
  ``run_tsmc`` (a whole DOBC+TSMC / TSMC episode, :class:`~dobc_mj.control.tsmc.TSMCController` with or without its
  :class:`~dobc_mj.control.observer.DisturbanceObserver`).
* :class:`BatchTSMC` and :func:`run_batch` — many perturbed plants in lockstep in ``mujoco.batch.Batch``
  with the DOBC+TSMC law and the observer evaluated over (nsim, n) arrays (numpy only, no numba needed).

The compiled paths are optional: without numba, with ``DOBC_MJ_NO_JIT=1`` in the environment, or when
``libmujoco`` cannot be opened through ctypes, :func:`available` is False and the callers use their
plain-Python paths, which compute the same numbers.

Kernels stop *before* anything unusual (a MuJoCo warning, a non-finite or too large displacement or force)
and hand the episode back to the Python path at that step, so divergences are reported by the one
:meth:`ShearFrameSim.check`.
"""

from __future__ import annotations

import ctypes
import glob
import os
from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["available", "SimKernel", "BatchTSMC", "BatchResult", "run_batch", "np_sum"]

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
        except (OSError, AttributeError):
            continue
        if addr:
            _STATE["ok"] = int(addr)
            break
    return _STATE["ok"]


def available() -> bool:
    """True when the compiled kernels can be used (numba importable, libmujoco reachable, not disabled)."""
    return _load() is not None


# ------------------------------------------------------------------------------------------ the kernels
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
        # keep what the sensors saw after the first step (t_k with U applied): smp = [acc, drift, U, ω0, ẍg].
        n = lay[0]
        uid = lay[6 + 2 * n : 6 + 3 * n]
        vadr = lay[6 + n : 6 + 2 * n]
        acc = lay[6 + 3 * n : 6 + 4 * n]
        drift = lay[6 + 4 * n : 6 + 5 * n]
        drive, act_adr, gacc = lay[3], lay[4], lay[5]
        if set_u:
            for i in range(n):  # np.clip's semantics (a NaN passes through, as in ShearFrameSim.clip_force)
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
                    smp[2 * n + i] = afrc[uid[i]]
                    smp[3 * n + i] = w0[p, i] if has_w0 else 0.0
                smp[4 * n] = sens[gacc]

    @_njit
    def env_step(step, mp, dp, lay, qpos, qvel, ctrl, act, qfrc, sens, afrc, warn, lo, hi, a, slope, w0, base, sub,
                 action, F, dref, par, out):  # fmt: skip
        # The env's step: U = clip(action, -1, 1) F, one control period, the state after it and the reward terms
        # exactly as numpy computes them. out (6n + 4) = [d, ḋ, drift, acc, U, ω0 (n each), ẍg, r_drift, r_acc, r_ctrl].
        # Returns 1 for a non-finite action (nothing done), 2 when ShearFrameSim.check must look, else 0.
        n = lay[0]
        for i in range(n):
            if not np.isfinite(action[i]):
                return 1
        U = np.empty(n)
        for i in range(n):
            u = action[i]
            if u < -1.0:
                u = -1.0
            elif u > 1.0:
                u = 1.0
            U[i] = u * F[i]
        smp = np.empty(4 * n + 1)
        advance(step, mp, dp, lay, qpos, qvel, ctrl, act, qfrc, sens, afrc, U, True, lo, hi, a, slope, w0, base,
                sub, smp)  # fmt: skip
        qadr = lay[6 : 6 + n]
        vadr = lay[6 + n : 6 + 2 * n]
        status = 0
        if warn[_BADQACC] > 0 or warn[_BADCTRL] > 0:
            status = 2
        limit = par[5]
        prev = 0.0
        sq = np.empty(n)
        for i in range(n):
            d = qpos[qadr[i]]
            if not abs(d) <= limit:
                status = 2
            out[i] = d
            out[n + i] = qvel[vadr[i]]
            out[2 * n + i] = d - prev
            prev = d
            t = out[2 * n + i] / dref[i]
            sq[i] = t * t
        r_drift = -par[0] * (pairwise_sum(sq, 0, n) / n)
        for i in range(n):
            t = smp[i] / par[3]
            sq[i] = t * t
        r_acc = -par[1] * (pairwise_sum(sq, 0, n) / n)
        for i in range(n):
            t = smp[2 * n + i] / F[i]
            sq[i] = t * t
        r_ctrl = -par[2] * (pairwise_sum(sq, 0, n) / n)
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
    def tsmc_run(step, mp, dp, lay, qpos, qvel, ctrl, act, qfrc, sens, afrc, warn, lo, hi, a, slope, w0, sub,
                 k0, k1, limit, max_force, ckp, cki, ckv, mdiag, mpt, mix, mval, g, rho, has_obs, H, V, st, ist,
                 od, ov, ogd, ogv, oacc, odr, oga, oU, ow, ds, dU, dw, dxi):  # fmt: skip
        # Control periods k0 … k1−1 of ShearFrameSim._run_loop with TSMCController.__call__ (and
        # DisturbanceObserver.update) inlined. st = [ξ̂ (q), x_{k−1} (2n), U held (n)], ist = [started].
        # Returns the first period not done: k1, or the period where anything unusual must go to Python.
        n = lay[0]
        nx = 2 * n
        q = V.shape[1]
        qadr = lay[6 : 6 + n]
        vadr = lay[6 + n : 6 + 2 * n]
        gq, gv = lay[1], lay[2]
        beta, gam, gam2, inv_bg, K1, K2 = g[0], g[1], g[2], g[3], g[4], g[5]
        x = np.empty(nx)
        xi = np.empty(q)
        w = np.empty(n)
        s = np.empty(n)
        av = np.empty(n)
        aa = np.empty(n)
        ma = np.empty(n)
        U = np.empty(n)
        smp = np.empty(4 * n + 1)
        for k in range(k0, k1):
            if warn[_BADQACC] > 0 or warn[_BADCTRL] > 0:
                return k
            for i in range(n):
                x[i] = qpos[qadr[i]]
                x[n + i] = qvel[vadr[i]]
                if not abs(x[i]) <= limit:
                    return k
            # observer: ξ̂_{k} = H [ξ̂_{k−1}; x_{k−1}; x_k; U_{k−1}]  (or reset at the first call: ξ̂ = 0)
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
            bad = False
            for i in range(n):
                acc = 0.0
                for z in range(ckp[i], ckp[i + 1]):
                    acc += ckv[z] * x[cki[z]]
                U[i] = acc - (ma[i] + w[i])
                if not abs(U[i]) <= max_force:
                    bad = True
            if bad:
                return k  # nothing committed: Python redoes period k and reports the divergence
            # commit the controller's state
            if has_obs:
                for r in range(q):
                    st[r] = xi[r]
                    dxi[k, r] = xi[r]
            for j in range(nx):
                st[q + j] = x[j]
            for i in range(n):
                st[q + nx + i] = U[i]
            ist[0] = 1
            # record the state at t_k and the controller's signals
            for i in range(n):
                od[k, i] = x[i]
                ov[k, i] = x[n + i]
                ds[k, i] = s[i]
                dU[k, i] = U[i]
                dw[k, i] = w[i]
            ogd[k] = qpos[gq]
            ogv[k] = qvel[gv]
            advance(step, mp, dp, lay, qpos, qvel, ctrl, act, qfrc, sens, afrc, U, True, lo, hi, a, slope, w0,
                    k * sub, sub, smp)  # fmt: skip
            for i in range(n):
                oacc[k, i] = smp[i]
                odr[k, i] = smp[n + i]
                oU[k, i] = smp[2 * n + i]
                ow[k, i] = smp[3 * n + i]
            oga[k] = smp[4 * n]
        return k1


    _K = {"pairwise_sum": pairwise_sum, "advance": advance, "env_step": env_step, "tsmc_run": tsmc_run}
else:
    _K = {}


def np_sum(x) -> float:
    """Σx with numpy's pairwise summation, from the compiled kernel (for tests: it must equal ``np.sum``)."""
    if not available():
        raise RuntimeError("the compiled kernels are not available")
    x = np.ascontiguousarray(x, dtype=float).reshape(-1)
    return float(_K["pairwise_sum"](x, 0, x.size))


def _csr(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row pointers, column indices and values of the non-zeros of A, columns ascending per row."""
    A = np.asarray(A, float)
    ptr = np.zeros(A.shape[0] + 1, np.int64)
    idx, val = [], []
    for i, row in enumerate(A):
        nz = np.flatnonzero(row)
        idx.extend(nz.tolist())
        val.extend(row[nz].tolist())
        ptr[i + 1] = len(idx)
    return ptr, np.array(idx, np.int64), np.array(val, float)


# ------------------------------------------------------------------------------------------ one simulation
class SimKernel:
    """The compiled kernels bound to one :class:`~dobc_mj.physics.simulation.ShearFrameSim` (its model and data).

    Build with :meth:`for_sim`, which returns None when the kernels are not :func:`available`.
    """

    def __init__(self, sim, mj_step_address: int):
        m, d = sim.model, sim.data
        n = sim.n
        self.sim = sim
        self._step = mj_step_address
        self._mp, self._dp = int(m._address), int(d._address)
        lay = [n, sim._g_qadr, sim._g_vadr, sim._drive_id, sim._drive_act, sim._gacc_adr]
        for arr in (sim._qadr, sim._vadr, sim._u_ids, sim._acc_adr, sim._drift_adr):
            lay.extend(int(i) for i in arr)
        self.lay = np.array(lay, np.int64)
        # Live views of MjData's buffers (MjData never reallocates them).
        self.views = (d.qpos, d.qvel, d.ctrl, d.act, d.qfrc_applied, d.sensordata, d.actuator_force)
        self.warn = d.warning.number
        lim = m.actuator_forcelimited[sim._u_ids].astype(bool)
        rng = m.actuator_forcerange[sim._u_ids]
        self.lo = np.where(lim, rng[:, 0], -np.inf)
        self.hi = np.where(lim, rng[:, 1], np.inf)
        self._no_w0 = np.zeros((0, n))
        self.smp = np.zeros(4 * n + 1)

    @classmethod
    def for_sim(cls, sim) -> "SimKernel | None":
        addr = _load()
        return None if addr is None else cls(sim, addr)

    def _episode(self):
        sim = self.sim
        return sim._a, sim._slope, (self._no_w0 if sim._w0 is None else sim._w0)

    def advance(self, U) -> np.ndarray:
        """One control period from the sim's current period (as ``ShearFrameSim.advance``); returns the sample
        [acc (n), drift (n), U applied (n), ω0 (n), ẍg] (a buffer reused by the next call)."""
        sim = self.sim
        a, slope, w0 = self._episode()
        Uarr = np.zeros(sim.n) if U is None else U
        _K["advance"](self._step, self._mp, self._dp, self.lay, *self.views, Uarr, U is not None, self.lo, self.hi,
                      a, slope, w0, sim.k * sim.sub, sim.sub, self.smp)  # fmt: skip
        return self.smp

    def env_step(self, action: np.ndarray, F: np.ndarray, dref: np.ndarray, par: np.ndarray, out: np.ndarray) -> int:
        """The env's step (see the kernel); ``par`` = [w_drift, w_acc, w_ctrl, acc_ref, unused, divergence limit]."""
        sim = self.sim
        a, slope, w0 = self._episode()
        return _K["env_step"](self._step, self._mp, self._dp, self.lay, *self.views, self.warn, self.lo, self.hi, a,
                              slope, w0, sim.k * sim.sub, sim.sub, action, F, dref, par, out)  # fmt: skip

    # ------------------------------------------------------------------ a TSMC episode
    @staticmethod
    def supports(controller) -> bool:
        """True for a :class:`~dobc_mj.control.tsmc.TSMCController` (exact type) whose observer, if any, is a
        :class:`~dobc_mj.control.observer.DisturbanceObserver` (exact type) — what :meth:`run_tsmc` inlines."""
        from dobc_mj.control.observer import DisturbanceObserver
        from dobc_mj.control.tsmc import TSMCController

        if type(controller) is not TSMCController:
            return False
        obs = controller.observer
        return obs is None or type(obs) is DisturbanceObserver

    def tsmc_parameters(self, controller) -> tuple:
        """The arrays the kernel needs, from the controller's nominal model, gains and observer."""
        st = controller.structure
        gn = controller.gains
        n = st.n
        ck = _csr(np.hstack([st.K, st.C]))
        M = np.asarray(st.M, float)
        diag = np.count_nonzero(M - np.diag(np.diag(M))) == 0
        mdiag = np.diag(M).copy() if diag else np.zeros(0)
        mcsr = _csr(M) if not diag else (np.zeros(n + 1, np.int64), np.zeros(0, np.int64), np.zeros(0))
        g = np.ascontiguousarray(np.vstack([gn.beta, gn.gamma, 2.0 - gn.gamma, 1.0 / (gn.beta * gn.gamma), gn.K1,
                                            gn.K2]))  # fmt: skip
        obs = controller.observer
        if obs is None:
            H, V = np.zeros((0, 0)), np.zeros((n, 0))
        else:
            H = np.ascontiguousarray(np.hstack([obs.Phi, obs.H_k, obs.H_k1, obs.Gamma_U]))
            V = np.ascontiguousarray(obs.V)
        return ck, mdiag, mcsr, g, float(gn.rho), obs is not None, H, V

    def run_tsmc(self, controller, k0: int, k1: int, out: dict, diag: dict, params: tuple, max_force: float) -> int:
        """Periods k0 … k1−1 of the closed loop with ``controller`` (already reset, its last call at k0 − 1 if
        k0 > 0); fills ``out`` (ShearFrameSim._alloc rows) and ``diag`` (``s``, ``U``, ``omega0_hat``,
        ``xi_hat``) and leaves the controller and its observer exactly as if they had been called; returns the
        first period not done."""
        sim = self.sim
        n = sim.n
        ck, mdiag, mcsr, g, rho, has_obs, H, V = params
        q = V.shape[1]
        obs = controller.observer
        st = np.zeros(q + 3 * n)
        ist = np.zeros(1, np.int64)
        if controller._started:
            if has_obs:
                st[:q] = obs._xi_hat
                st[q : q + 2 * n] = obs._x
            st[q + 2 * n :] = controller._U_held
            ist[0] = 1
        a, slope, w0 = self._episode()
        dxi = diag["xi_hat"] if has_obs else np.zeros((0, 0))
        k = _K["tsmc_run"](self._step, self._mp, self._dp, self.lay, *self.views, self.warn, self.lo, self.hi, a, slope,
                           w0, sim.sub, k0, k1, sim.divergence_limit, max_force, *ck, mdiag, *mcsr, g, rho, has_obs, H,
                           V, st, ist, out["d"], out["d_dot"], out["ground_disp"], out["ground_vel"], out["acc_abs"],
                           out["drift"], out["ground_acc"], out["U"], out["omega0"], diag["s"], diag["U"],
                           diag["omega0_hat"], dxi)  # fmt: skip
        sim.k = k
        if k > k0:  # leave the controller as its own calls would have
            x = np.concatenate((out["d"][k - 1], out["d_dot"][k - 1]))
            if has_obs:
                obs.reset(x, st[:q])
            controller._restore_last_call(x, diag["s"][k - 1].copy(), diag["omega0_hat"][k - 1].copy(),
                                          diag["U"][k - 1].copy())  # fmt: skip
        return k


# ------------------------------------------------------------------------------------------ batched sweep
class BatchTSMC:
    """The DOBC+TSMC law (14) and the observer update over (nsim, n) arrays: many episodes in lockstep.

    Every simulation uses the same nominal controller (a :class:`~dobc_mj.control.tsmc.TSMCController`, reset for
    the control period); the operations are those of ``TSMCController.__call__`` and
    ``DisturbanceObserver.update``, elementwise on rows, so each row equals the scalar controller's output
    to round-off.

    Parameters
    ----------
    controller : TSMCController
        Its ``structure``, ``gains`` and observer (built by ``reset(dt)``) are used; it is not called.
    nsim : int
    """

    def __init__(self, controller, nsim: int):
        if not hasattr(controller, "dt"):
            raise ValueError("BatchTSMC needs a controller that has been reset(dt) for the control period")
        st, gn = controller.structure, controller.gains
        n = st.n
        self.n, self.nsim = n, int(nsim)
        M = np.asarray(st.M, float)
        self._m_diag = np.diag(M).copy() if np.count_nonzero(M - np.diag(np.diag(M))) == 0 else None
        self._MT = M.T.copy()
        self._CKT = np.ascontiguousarray(np.hstack([st.K, st.C]).T)  # x (nsim, 2n) @ [K C]ᵀ
        self._beta, self._gamma, self._gamma2 = gn.beta, gn.gamma, 2.0 - gn.gamma
        self._inv_bg = 1.0 / (gn.beta * gn.gamma)
        self._K1, self._K2, self._rho = gn.K1, gn.K2, gn.rho
        obs = controller.observer
        self.has_observer = obs is not None
        if obs is not None:
            self._HT = np.ascontiguousarray(np.hstack([obs.Phi, obs.H_k, obs.H_k1, obs.Gamma_U]).T)
            self._VT = np.ascontiguousarray(obs.V.T)
            self.q = obs.q
            self._z = np.zeros((self.nsim, self._HT.shape[0]))
        self._started = False
        self.s = self.U = self.omega0_hat = self.xi_hat = None

    def __call__(self, d: np.ndarray, d_dot: np.ndarray) -> np.ndarray:
        """U (nsim, n) N for the measured d, ḋ (nsim, n) at t_k (the observer first advanced to t_k)."""
        from dobc_mj.control.tsmc import reaching_terms

        n = self.n
        x = np.concatenate((d, d_dot), axis=1)
        if self.has_observer:
            q, z = self.q, self._z
            if self._started:
                z[:, q + 2 * n : q + 4 * n] = x
                z[:, q + 4 * n :] = self.U
                z[:, :q] = z @ self._HT
            else:
                z[:, :q] = 0.0
            z[:, q : q + 2 * n] = x
            xi = z[:, :q]
            w = xi @ self._VT
            self.xi_hat = xi.copy()
        else:
            w = np.zeros((self.nsim, n))
        self._started = True
        s, a = reaching_terms(x[:, :n], x[:, n:], self)
        if self._m_diag is None:
            a = a @ self._MT
        else:
            a *= self._m_diag
        a += w
        U = x @ self._CKT
        U -= a
        self.s, self.U, self.omega0_hat = s, U, w
        return U


@dataclass
class BatchResult:
    """A batched sweep, sampled at the control period: arrays are (nsim, N, ...) with N = nctrl + 1.

    ``d``, ``d_dot`` (m, m/s) at t_0 … t_N; ``U`` (commanded, N), ``U_applied`` (after force limits, N),
    ``acc_abs`` (m/s²), ``omega0_hat`` (N) at t_0 … t_{N−1} (the last row is zero); ``t`` (N,) s;
    ``diverged`` (nsim,) bool: |d| exceeded the divergence limit or a force was non-finite/huge, after which
    that simulation's rows repeat its last state; ``wall_time`` s; ``steps`` physics steps per simulation.
    """

    t: np.ndarray
    d: np.ndarray
    d_dot: np.ndarray
    U: np.ndarray
    U_applied: np.ndarray
    acc_abs: np.ndarray
    omega0_hat: np.ndarray
    diverged: np.ndarray
    wall_time: float
    steps: int


def run_batch(plants, ground_acc, controller, *, exosystem=None, control_period=None, timestep=1e-3,
              force_limit=None, divergence_limit=None, nthread: int = 0) -> BatchResult:  # fmt: skip
    """Closed-loop episodes of many plants in lockstep (``mujoco.batch.Batch``), one nominal controller.

    Parameters
    ----------
    plants : sequence of Structure
        The simulated plants (e.g. perturbed copies of the nominal structure), all with the same n.
    ground_acc : (N,) ndarray, m/s²
        Ground acceleration on the physics grid (``ShearFrameSim.ground_on_grid``).
    controller : TSMCController
        The nominal DOBC+TSMC (or TSMC) controller; evaluated over all plants at once by :class:`BatchTSMC`.
    exosystem : Exosystem, optional
        ω0 applied to every plant.
    control_period, timestep, force_limit, divergence_limit
        As for :class:`~dobc_mj.physics.simulation.ShearFrameSim` and :meth:`ShearFrameSim.run`.
    nthread : int
        Threads of the batch (0: all CPUs).

    Returns
    -------
    BatchResult
        Row i equals ``ShearFrameSim(plants[i]).run(ground_acc, controller=..., ...)`` to round-off.
    """
    import time

    import mujoco.batch

    from dobc_mj.physics.simulation import _MAX_FORCE, ShearFrameSim

    plants = list(plants)
    if not plants:
        raise ValueError("run_batch needs at least one plant")
    n = plants[0].n
    if any(p.n != n for p in plants):
        raise ValueError(f"every plant must have {n} storeys like plants[0]")
    sims = [ShearFrameSim(p, timestep=timestep, force_limit=force_limit, divergence_limit=divergence_limit)
            for p in plants]  # fmt: skip
    ref = sims[0]
    nctrl = ref.begin(ground_acc, control_period=control_period, exosystem=exosystem)
    sub, a, slope, w0 = ref.sub, ref._a, ref._slope, ref._w0
    nsim = len(plants)
    controller.reset(ref.control_period)
    law = BatchTSMC(controller, nsim)
    start = time.perf_counter()
    b = mujoco.batch.Batch(ref.model, nsim, nthread)
    b.set_models([s.model for s in sims])
    b.reset()
    qpos, qvel, ctrl, act = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl"), b.bind("act")
    qfrc = b.bind("qfrc_applied")
    sens, afrc = b.bind("sensordata"), b.bind("actuator_force")
    act[:, ref._drive_act] = a[0]
    qadr, vadr, uid = ref._qadr, ref._vadr, ref._u_ids
    lim = ref.model.actuator_forcelimited[uid].astype(bool)
    rng = ref.model.actuator_forcerange[uid]
    lo, hi = np.where(lim, rng[:, 0], -np.inf), np.where(lim, rng[:, 1], np.inf)
    N = nctrl + 1
    D, Dv = np.zeros((nsim, N, n)), np.zeros((nsim, N, n))
    Uc, Ua, Acc, W = (np.zeros((nsim, N, n)) for _ in range(4))
    alive = np.ones(nsim, bool)
    ids = None
    limit = ref.divergence_limit
    for k in range(nctrl):
        d, v = qpos[:, qadr], qvel[:, vadr]
        U = law(d, v)
        bad = ~(np.abs(d).max(axis=1) <= limit) | ~(np.abs(U).max(axis=1) <= _MAX_FORCE)
        if (bad & alive).any():  # those stop here; their rows keep their last state
            alive &= ~bad
            ids = np.flatnonzero(alive)
            if ids.size == 0:
                break
        D[:, k], Dv[:, k], Uc[:, k], W[:, k] = d, v, U, law.omega0_hat
        ctrl[:, uid] = np.minimum(np.maximum(U, lo), hi)
        for j in range(sub):
            p = k * sub + j
            ctrl[:, ref._drive_id] = slope[p]
            act[:, ref._drive_act] = a[p]
            if w0 is not None:
                qfrc[:, vadr] = w0[p]
            b.step(ids)
            if j == 0:
                Acc[:, k] = sens[:, ref._acc_adr]
                Ua[:, k] = afrc[:, uid]
    else:
        D[:, nctrl], Dv[:, nctrl] = qpos[:, qadr], qvel[:, vadr]
    wall = time.perf_counter() - start
    t = np.arange(N) * ref.control_period
    return BatchResult(t, D, Dv, Uc, Ua, Acc, W, ~alive, wall, nctrl * sub)
