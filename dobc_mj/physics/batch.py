"""The batched sweep: many plants in lockstep in ``mujoco.batch.Batch``, one nominal controller.

The controller's law is evaluated over (nsim, n) arrays (:meth:`dobc_mj.control.base.Controller.batched`);
the physics inputs of each step are those of :class:`~dobc_mj.physics.simulation.EpisodeInput`, so each
simulation equals ``ShearFrameSim.run`` of its plant to round-off (tested).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco.batch
import numpy as np

from dobc_mj.physics.kernels import MAX_FORCE
from dobc_mj.physics.simulation import ShearFrameSim

__all__ = ["BatchResult", "run_batch"]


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
    controller : Controller
        The nominal controller, offering a batched law (:meth:`~dobc_mj.control.base.Controller.batched`,
        e.g. DOBC+TSMC or TSMC); evaluated over all plants at once.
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
    ep, lay = ref.episode, ref.layout
    sub, a, slope, w0 = ep.sub, ep.a, ep.slope, ep.w0
    nsim = len(plants)
    controller.reset(ref.control_period)
    law = controller.batched(nsim)
    if law is None:
        raise ValueError(f"controller {getattr(controller, 'name', controller)!r} has no batched law "
                         "(Controller.batched); run its episodes one by one with ShearFrameSim.run")
    start = time.perf_counter()
    b = mujoco.batch.Batch(ref.model, nsim, nthread)
    b.set_models([s.model for s in sims])
    b.reset()
    qpos, qvel, ctrl, act = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl"), b.bind("act")
    qfrc = b.bind("qfrc_applied")
    sens, afrc = b.bind("sensordata"), b.bind("actuator_force")
    act[:, lay.drive_act] = a[0]
    qadr, vadr, uid = lay.qadr, lay.vadr, lay.u_ids
    lo, hi = lay.force_bounds(ref.model)
    N = nctrl + 1
    D, Dv = np.zeros((nsim, N, n)), np.zeros((nsim, N, n))
    Uc, Ua, Acc, W = (np.zeros((nsim, N, n)) for _ in range(4))
    alive = np.ones(nsim, bool)
    ids = None
    limit = ref.divergence_limit
    for k in range(nctrl):
        d, v = qpos[:, qadr], qvel[:, vadr]
        U = law(d, v)
        # the divergence rule's guard on every row (MuJoCo's warnings are per simulation and not exposed by
        # the batch: a non-finite state shows here at the next period)
        bad = ~(np.abs(d).max(axis=1) <= limit) | ~(np.abs(np.minimum(np.maximum(U, lo), hi)).max(axis=1) <= MAX_FORCE)
        if (bad & alive).any():  # those stop here; their rows keep their last state
            alive &= ~bad
            ids = np.flatnonzero(alive)
            if ids.size == 0:
                break
        D[:, k], Dv[:, k], Uc[:, k], W[:, k] = d, v, U, law.omega0_hat
        ctrl[:, uid] = np.minimum(np.maximum(U, lo), hi)
        for j in range(sub):
            p = k * sub + j
            ctrl[:, lay.drive_id] = slope[p]
            act[:, lay.drive_act] = a[p]
            if w0 is not None:
                qfrc[:, vadr] = w0[p]
            b.step(ids)
            if j == 0:
                Acc[:, k] = sens[:, lay.acc_adr]
                Ua[:, k] = afrc[:, uid]
        law.applied(Ua[:, k])  # the observers' input is what the actuators delivered (Controller.applied)
    else:
        D[:, nctrl], Dv[:, nctrl] = qpos[:, qadr], qvel[:, vadr]
    wall = time.perf_counter() - start
    t = np.arange(N) * ref.control_period
    return BatchResult(t, D, Dv, Uc, Ua, Acc, W, ~alive, wall, nctrl * sub)
