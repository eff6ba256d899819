"""Speed and scale of dobc-mj, measured side by side in one run (not part of the test suite).

Run from the repository root::

    python -m benchmarks            # full: the whole El Centro record (31.18 s), ~3–5 min on 2 cores
    python -m benchmarks --quick    # 5 s of the record, fewer repeats, ~1 min

It prints a table and writes ``benchmarks/results/<UTC time>.json`` (and ``latest.json``). Every number is the
best of several repeats (the machine may be shared); ratios are formed from numbers of the same run. What
is measured, and why, is in ``benchmarks/README.md``.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # `python benchmarks/run.py`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium  # noqa: E402
import mujoco  # noqa: E402
import mujoco.rollout  # noqa: E402

import dobc_mj.envs  # noqa: E402,F401  (registers the env ids)
from dobc_mj import library_versions  # noqa: E402
from dobc_mj.physics import kernels  # noqa: E402
from dobc_mj.physics.batch import run_batch  # noqa: E402
from dobc_mj.control.registry import make_controller  # noqa: E402
from dobc_mj.model.disturbance import PAPER_V, PAPER_W, DEFAULT_XI0, Exosystem, paper_exosystem  # noqa: E402
from dobc_mj.model.ground_motion import load_record  # noqa: E402
from dobc_mj.control.observer_design import design_observer_gain  # noqa: E402
from dobc_mj.physics.reference import simulate_reference  # noqa: E402
from dobc_mj.physics.simulation import ShearFrameSim  # noqa: E402
from dobc_mj.model.structure import paper_building, shear_building  # noqa: E402
from dobc_mj.control.tsmc import TSMCController, TSMCGains  # noqa: E402
from dobc_mj.physics.validate import relative_rms_error  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
TARGETS = {
    "closed_loop_over_uncontrolled": 1.5,  # (3) ≤ 1.5 × (2)
    "uncontrolled_over_floor": 1.3,  # (2) ≤ 1.3 × (1)
    "env_over_inverted_pendulum": 1.0,  # (4) ShearFrame steps/s ≥ InvertedPendulum-v5's
    "batch_over_floor": 2.0,  # (5) per episode-step ≤ 2 × the floor's per-step
    "scale_loglog_slope": 1.0,  # (6) cost per step grows no faster than linearly in n (least-squares log-log slope)
    "peer_speedup": 50.0,  # (7) ≥ 50 × faster than solve_ivp at equal or better accuracy
}


# ------------------------------------------------------------------------------------------ timing
def best_of(fn, repeat: int, warmup: int = 1) -> dict:
    """Run ``fn`` ``warmup`` + ``repeat`` times; wall times (s) of the timed runs."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return {"best": min(times), "median": statistics.median(times), "runs": times}


# ------------------------------------------------------------------------------------------ scenarios
def storey_building(n: int):
    """The paper's frame generalised to n storeys: the lower ⌊n/2⌋ storeys like storeys 1–2 (2.1e6 kg, 0.7e9 N/m),
    the others like storeys 3–4 (1.05e6 kg, 0.35e9 N/m), c_i = 1.575e6 N s/m and the extra damper from the
    top storey to the ground. n = 4 is :func:`paper_building` exactly."""
    lower = np.arange(n) < n // 2
    c = 1.575e6
    return shear_building(np.where(lower, 2.1e6, 1.05e6), np.where(lower, 0.7e9, 0.35e9), np.full(n, c),
                          ground_dampers=np.r_[np.zeros(n - 1), c], name=f"{n}-storey frame")  # fmt: skip


def storey_exosystem(n: int) -> Exosystem:
    """The paper's W (q = 4) with V (n × 4): column j acts on the j-th quarter of the storeys (from the ground
    up) with the paper's amplitude V_jj, so every mode of ξ reaches the building and (W, B V) stays
    observable. n = 4 is the paper's V."""
    V = np.zeros((n, 4))
    for i in range(n):
        j = (4 * i) // n
        V[i, j] = PAPER_V[j, j]
    return Exosystem(PAPER_W, V, DEFAULT_XI0)


def storey_controller(structure, exo):
    """DOBC+TSMC for n storeys: the paper's gains repeated storey by storey, the observer gain from Theorem 1."""
    n = structure.n
    p = TSMCGains()
    gains = TSMCGains(beta=np.resize(p.beta, n), K1=np.resize(p.K1, n), K2=np.resize(p.K2, n), gamma=1.5, rho=0.5)
    design = design_observer_gain(structure, exo.W, exo.V)
    return TSMCController(structure, gains, observer_design=design), design


# ------------------------------------------------------------------------------------------ (1)–(3)
def bench_episode(motion, exo, repeat: int) -> dict:
    building = paper_building()
    sim = ShearFrameSim(building)
    t, a = sim.ground_on_grid(motion)
    steps = a.size - 1
    out = {"steps": steps, "record": motion.name, "duration_s": float(t[-1])}

    # (1) the floor: the same uncontrolled episode as (2), only mujoco.rollout timed (inputs prepared outside)
    sim.begin(a, exosystem=exo)
    m, d = sim.model, sim.data
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state0, spec)
    control, cspec = sim.episode.rollout_controls(m, sim.layout)
    control = control[None]
    data = [mujoco.MjData(m)]
    floor = best_of(lambda: mujoco.rollout.rollout(m, data, state0, control, control_spec=cspec), repeat)
    out["floor"] = floor | {"us_per_step": floor["best"] / steps * 1e6}

    # (2) the project's uncontrolled episode, everything included (ground on the grid, ω0, rollout, outputs)
    unc = best_of(lambda: sim.run_record(motion, exosystem=exo), repeat)
    out["uncontrolled"] = unc | {"us_per_step": unc["best"] / steps * 1e6}

    # (3) the closed loop, DOBC+TSMC at the default 1 ms control rate, same physics
    ctrl = make_controller("dobc-tsmc", building)
    res = {}

    def closed():
        res["r"] = sim.run_record(motion, controller=ctrl, exosystem=exo)

    cl = best_of(closed, repeat)
    out["closed_loop"] = cl | {"us_per_step": cl["best"] / steps * 1e6, "compiled": sim.kernel.compiled,
                               "max_abs_d_m": float(np.abs(res["r"].d).max())}  # fmt: skip
    sim_py = ShearFrameSim(building, compiled=False)  # the plain-Python step, the controller called each period
    py = best_of(lambda: sim_py.run_record(motion, controller=ctrl, exosystem=exo), max(1, repeat // 2))
    ref_r = sim_py.run_record(motion, controller=ctrl, exosystem=exo)
    out["closed_loop_python_path"] = py | {"us_per_step": py["best"] / steps * 1e6}
    r = res["r"]
    out["compiled_vs_python_path"] = {
        "d_max_rel_diff": float(np.abs(r.d - ref_r.d).max() / np.abs(ref_r.d).max()),
        "U_max_rel_diff": float(np.abs(r.U - ref_r.U).max() / np.abs(ref_r.U).max()),
    }
    return out


# ------------------------------------------------------------------------------------------ (8)
def bench_hysteretic(motion, exo, repeat: int) -> dict:
    """(8) Closed loop (LQR, DOBC+TSMC) on the hysteretic frames: cost per step over the linear frame's.

    Target: ≤ 1.5 × (the hysteretic state is integrated by MuJoCo through compiled callbacks). The controllers
    keep the linear nominal model; the runs stop early when the plant runs away (the cost per step is still
    comparable), and the peak ductility demand is reported.
    """
    from dobc_mj.model.structure import paper_hysteretic
    from dobc_mj.physics import hysteresis

    out = {"callbacks": None}
    for name in ("lqr", "dobc-tsmc"):
        ctrl = make_controller(name, paper_building())
        row = {}
        for frame in ("linear", "bilinear", "bouc-wen"):
            s = paper_building() if frame == "linear" else paper_hysteretic(frame)
            sim = ShearFrameSim(s)
            res = {}

            def run(sim=sim):
                res["r"] = sim.run_record(motion, controller=ctrl, exosystem=exo)

            b = best_of(run, repeat)
            r = res["r"]
            row[frame] = b | {"us_per_step": b["best"] / max(1, len(r.t) - 1) * 1e6, "steps": len(r.t) - 1,
                              "diverged": r.diverged,
                              "peak_ductility": float(np.max(np.abs(r.drift).max(0) / s.yield_drift()))}  # fmt: skip
        for frame in ("bilinear", "bouc-wen"):
            row[frame]["over_linear"] = row[frame]["us_per_step"] / row["linear"]["us_per_step"]
        out[name] = row
    out["callbacks"] = hysteresis.callback_kind()
    return out


# ------------------------------------------------------------------------------------------ (4)
def _env_rate(env, nsteps: int, action) -> dict:
    env.reset(seed=0)
    step_time = 0.0
    resets = 0
    t_all = time.perf_counter()
    for _ in range(nsteps):
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(action)
        step_time += time.perf_counter() - t0
        if term or trunc:
            env.reset()
            resets += 1
    total = time.perf_counter() - t_all
    return {"steps_per_s": nsteps / step_time, "steps_per_s_with_resets": nsteps / total, "resets": resets}


def bench_env(nsteps: int, repeat: int) -> dict:
    out = {"steps": nsteps, "action": "zeros"}
    cases = {
        "ShearFrame-v0 (control_period=1 ms)": (lambda: gymnasium.make("dobc_mj/ShearFrame-v0", control_period=1e-3),
                                                 np.zeros(4)),  # fmt: skip
        "ShearFrame-v0 (control_period=5 ms, default)": (
            lambda: gymnasium.make("dobc_mj/ShearFrame-v0", control_period=5e-3), np.zeros(4)),
        "InvertedPendulum-v5": (lambda: gymnasium.make("InvertedPendulum-v5"), np.zeros(1)),
    }
    envs_ = {k: (make(), act) for k, (make, act) in cases.items()}
    py_env = gymnasium.make("dobc_mj/ShearFrame-v0", control_period=1e-3, compiled=False)
    envs_["ShearFrame-v0 (control_period=1 ms), Python path"] = (py_env, np.zeros(4))
    for name, (env, act) in envs_.items():
        _env_rate(env, min(nsteps, 2000), act)  # warm-up
    for name, (env, act) in envs_.items():
        python = "Python path" in name
        runs = [_env_rate(env, nsteps, act) for _ in range(repeat if not python else max(1, repeat // 2))]
        best = max(runs, key=lambda r: r["steps_per_s"])
        physics = env.unwrapped.frame_skip if name.startswith("Inverted") else round(
            env.unwrapped.control_period / env.unwrapped.timestep)
        out[name] = best | {"physics_steps_per_env_step": physics, "runs": [r["steps_per_s"] for r in runs]}
        env.close()
    return out


# ------------------------------------------------------------------------------------------ (8)
def bench_vector_env(nsteps: int, repeat: int, num_envs: int = 16) -> dict:
    """Steps/s of N envs: the natively batched vector env (mujoco.batch) against SyncVectorEnv of single envs.

    Both step N = ``num_envs`` sub-envs with random actions in [−1, 1] (the same for both) and autoreset
    (NEXT_STEP); env steps/s counts every sub-env (N per ``step`` call). The target: ≥ 5 × SyncVectorEnv.
    """
    kw = dict(duration=5.0, observation="normalised", reward_preset="drift")
    cases = {
        "vector_entry_point (mujoco.batch)": lambda: gymnasium.make_vec(
            "dobc_mj/ShearFrame-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", **kw),
        "SyncVectorEnv": lambda: gymnasium.make_vec("dobc_mj/ShearFrame-v0", num_envs=num_envs,
                                                    vectorization_mode="sync", **kw),
    }  # fmt: skip
    actions = np.random.default_rng(0).uniform(-1, 1, (nsteps, num_envs, 4)).astype(np.float32)
    out = {"num_envs": num_envs, "steps": nsteps, "env_kwargs": kw}
    for name, make in cases.items():
        venv = make()
        venv.reset(seed=0)
        for a in actions[: min(200, nsteps)]:  # warm-up (compiled kernels, caches)
            venv.step(a)
        runs = []
        for _ in range(repeat):
            venv.reset(seed=0)
            t0 = time.perf_counter()
            for a in actions:
                venv.step(a)
            runs.append(nsteps * num_envs / (time.perf_counter() - t0))
        out[name] = {"env_steps_per_s": max(runs), "runs": runs}
        venv.close()
    out["speedup"] = out["vector_entry_point (mujoco.batch)"]["env_steps_per_s"] / out["SyncVectorEnv"]["env_steps_per_s"]
    return out


# ------------------------------------------------------------------------------------------ (5)
def bench_batch(motion, exo, nsim: int, repeat: int, floor_us: float) -> dict:
    building = paper_building()
    factors = np.linspace(0.0, 0.3, nsim)  # MCK scaled by 1 + f: heavier, stiffer plants (see README)
    plants = [building.perturbed(float(f)) for f in factors]
    t, a = ShearFrameSim(building).ground_on_grid(motion)
    out = {"nsim": nsim, "perturbation": "MCK x (1 + f), f = linspace(0, 0.3, nsim)"}
    for nthread in sorted({1, min(2, os.cpu_count() or 1)}):
        results = []
        for _ in range(repeat):
            results.append(run_batch(plants, a, make_controller("dobc-tsmc", building), exosystem=exo,
                                          nthread=nthread))  # fmt: skip
        best = min(r.wall_time for r in results)
        res = results[-1]
        us = best / (nsim * res.steps) * 1e6
        out[f"nthread={nthread}"] = {"best": best, "runs": [r.wall_time for r in results],
                                     "us_per_episode_step": us, "over_floor": us / floor_us,
                                     "diverged": int(res.diverged.sum())}  # fmt: skip
    # the batched law gives the scalar runs' numbers
    diffs = []
    for i in (0, nsim // 2, nsim - 1):
        r = ShearFrameSim(plants[i]).run(a, controller=make_controller("dobc-tsmc", building), exosystem=exo)
        diffs.append(float(np.abs(res.d[i] - r.d).max() / np.abs(r.d).max()))
    out["max_rel_diff_vs_scalar_runs"] = max(diffs)
    return out


# ------------------------------------------------------------------------------------------ (6)
def bench_scale(motion, sizes, repeat: int) -> dict:
    p, s4, e4 = paper_building(), storey_building(4), storey_exosystem(4)
    same = all(np.array_equal(getattr(p, k), getattr(s4, k)) for k in ("M", "C", "K")) and np.array_equal(
        e4.V, paper_exosystem().V)
    out = {"sizes": list(sizes), "rows": [], "n4_is_the_paper_building_and_V": bool(same)}
    for n in sizes:
        s = storey_building(n)
        exo = storey_exosystem(n)
        t0 = time.perf_counter()
        ctrl, design = storey_controller(s, exo)
        t_design = time.perf_counter() - t0
        sim = ShearFrameSim(s)
        t, a = sim.ground_on_grid(motion)
        steps = a.size - 1
        res = {}

        def closed():
            res["r"] = sim.run(a, controller=ctrl, exosystem=exo)

        cl = best_of(closed, repeat)
        unc = best_of(lambda: sim.run(a, exosystem=exo), repeat)
        r = res["r"]
        out["rows"].append({
            "n": n, "us_per_step": cl["best"] / steps * 1e6, "uncontrolled_us_per_step": unc["best"] / steps * 1e6,
            "design_s": t_design, "lam": float(design.lam), "diverged": r.diverged,
            "max_abs_d_m": float(np.abs(r.d).max()), "runs": cl["runs"],
        })  # fmt: skip
    ns = np.array([row["n"] for row in out["rows"]], float)
    cost = np.array([row["us_per_step"] for row in out["rows"]])
    out["loglog_slopes"] = [float(x) for x in np.diff(np.log(cost)) / np.diff(np.log(ns))]
    out["loglog_slope_overall"] = float(np.polyfit(np.log(ns), np.log(cost), 1)[0])
    fit = np.polyfit(ns, cost, 1)
    out["linear_fit_us"] = {"per_storey": float(fit[0]), "constant": float(fit[1])}
    return out


# ------------------------------------------------------------------------------------------ (7)
def peer_solve_ivp(structure, exo, t, a, controller, *, method: str, rtol: float, atol: float) -> tuple:
    """What a researcher would write: the plant [x; ξ] integrated by ``solve_ivp`` over each 1 ms control period
    with the control held (ZOH), the record interpolated linearly; the same controller object called at t_k.
    Returns d (N, n) and U (N, n)."""
    from scipy.integrate import solve_ivp

    n = structure.n
    A, B = structure.state_space()
    Bw = (B @ structure.B_omega)[:, 0]
    BV = B @ exo.V
    W = exo.W

    def f(tt, z, U):
        x, xi = z[: 2 * n], z[2 * n :]
        w1 = -np.interp(tt, t, a)
        return np.concatenate((A @ x + B @ U + BV @ xi + Bw * w1, W @ xi))

    h = t[1] - t[0]
    controller.reset(h)
    z = np.concatenate((np.zeros(2 * n), exo.xi0))
    D = np.zeros((t.size, n))
    Us = np.zeros((t.size, n))
    for k in range(t.size):
        D[k] = z[:n]
        U = np.asarray(controller(t[k], z[:n].copy(), z[n : 2 * n].copy()), float)
        Us[k] = U
        if k + 1 < t.size:
            z = solve_ivp(f, (t[k], t[k + 1]), z, method=method, rtol=rtol, atol=atol, args=(U,)).y[:, -1]
    return D, Us


def bench_peer(motion, exo, repeat: int, tolerances) -> dict:
    building = paper_building()
    sim = ShearFrameSim(building)
    t, a = sim.ground_on_grid(motion)
    steps = a.size - 1
    ref = simulate_reference(building, -a, sim.h, controller=make_controller("dobc-tsmc", building), exosystem=exo)
    ctrl = make_controller("dobc-tsmc", building)
    res = {}

    def ours():
        res["r"] = sim.run(a, controller=ctrl, exosystem=exo)

    tm = best_of(ours, repeat)
    err_ours = float(relative_rms_error(res["r"].d, ref.d).max())
    err_ours_U = float(relative_rms_error(res["r"].U[:-1], ref.U[:-1]).max())
    out = {"window_s": float(t[-1]), "steps": steps, "ours": {"us_per_step": tm["best"] / steps * 1e6,
           "err_d": err_ours, "err_U": err_ours_U, "runs": tm["runs"]}, "peer": []}  # fmt: skip
    # Where our error comes from: without ω0 (held at mid-step over each physics step) it is ~100× smaller.
    ref0 = simulate_reference(building, -a, sim.h, controller=make_controller("dobc-tsmc", building))
    r0 = sim.run(a, controller=make_controller("dobc-tsmc", building))
    out["ours"]["err_d_without_exosystem"] = float(relative_rms_error(r0.d, ref0.d).max())
    chosen = None
    for rtol in tolerances:  # loosest first: the first that is at least as accurate as ours is the fair peer
        atol = rtol * 1e-3
        peer_ctrl = make_controller("dobc-tsmc", building)
        t0 = time.perf_counter()
        D, Us = peer_solve_ivp(building, exo, t, a, peer_ctrl, method="RK45", rtol=rtol, atol=atol)
        wall = time.perf_counter() - t0
        err = float(relative_rms_error(D, ref.d).max())
        row = {"method": "RK45", "rtol": rtol, "atol": atol, "err_d": err,
               "err_U": float(relative_rms_error(Us[:-1], ref.U[:-1]).max()), "runs": [wall]}  # fmt: skip
        out["peer"].append(row)
        if err <= err_ours:
            for _ in range(max(0, repeat - 1)):
                t0 = time.perf_counter()
                peer_solve_ivp(building, exo, t, a, make_controller("dobc-tsmc", building), method="RK45", rtol=rtol,
                               atol=atol)  # fmt: skip
                row["runs"].append(time.perf_counter() - t0)
            chosen = row
            break
    if chosen is not None:
        chosen["us_per_step"] = min(chosen["runs"]) / steps * 1e6
        out["chosen"] = chosen
        out["speedup"] = chosen["us_per_step"] / out["ours"]["us_per_step"]
    return out


# ------------------------------------------------------------------------------------------ report
def _fmt(x, unit=""):
    return "—" if x is None else f"{x:,.1f}{unit}" if abs(x) >= 10 else f"{x:.2f}{unit}"


def summarise(R: dict) -> tuple[list[tuple], dict]:
    ep, env, batch, scale, peer = R.get("episode"), R.get("env"), R.get("batch"), R.get("scale"), R.get("peer")
    rows, checks = [], {}
    if ep:
        f, u, c, p = (ep[k]["us_per_step"] for k in ("floor", "uncontrolled", "closed_loop", "closed_loop_python_path"))
        rows += [
            ("(1) floor: mujoco.rollout, uncontrolled", f"{f:.2f} µs/step", "1.00 × (1)"),
            ("(2) ShearFrameSim.run_record, uncontrolled", f"{u:.2f} µs/step", f"{u / f:.2f} × (1)"),
            ("(3) closed loop DOBC+TSMC, 1 ms (compiled)", f"{c:.2f} µs/step", f"{c / u:.2f} × (2)"),
            ("    same, Python path (DOBC_MJ_NO_JIT=1)", f"{p:.2f} µs/step", f"{p / u:.2f} × (2)"),
        ]
        checks["closed_loop_over_uncontrolled"] = c / u
        checks["uncontrolled_over_floor"] = u / f
    if env:
        ip = env["InvertedPendulum-v5"]["steps_per_s"]
        for name, v in env.items():
            if isinstance(v, dict):
                rows.append((f"(4) {name}", f"{v['steps_per_s']:,.0f} steps/s", f"{v['steps_per_s'] / ip:.2f} × IP-v5"))
        checks["env_over_inverted_pendulum"] = env["ShearFrame-v0 (control_period=1 ms)"]["steps_per_s"] / ip
    if batch:
        for key, v in batch.items():
            if key.startswith("nthread"):
                rows.append((f"(5) batch N={batch['nsim']}, {key}", f"{v['us_per_episode_step']:.2f} µs/ep-step",
                             f"{v['over_floor']:.2f} × (1)"))  # fmt: skip
        checks["batch_over_floor"] = min(v["over_floor"] for k, v in batch.items() if k.startswith("nthread"))
    if scale:
        for row in scale["rows"]:
            rows.append((f"(6) n = {row['n']} storeys, closed loop", f"{row['us_per_step']:.2f} µs/step",
                         f"{row['us_per_step'] / row['n']:.2f} µs/storey"))  # fmt: skip
        rows.append(("(6) log-log slope of cost vs n", f"{scale['loglog_slope_overall']:.2f}",
                     "max local " + f"{max(scale['loglog_slopes']):.2f}"))  # fmt: skip
        checks["scale_loglog_slope"] = scale["loglog_slope_overall"]
    if peer:
        o = peer["ours"]
        rows.append(("(7) ours on the peer window", f"{o['us_per_step']:.2f} µs/step", f"err {o['err_d']:.1e}"))
        for p in peer["peer"]:
            us = min(p["runs"]) / peer["steps"] * 1e6
            rows.append((f"(7) solve_ivp RK45 rtol={p['rtol']:g}", f"{us:,.1f} µs/step", f"err {p['err_d']:.1e}"))
        if "speedup" in peer:
            rows.append(("(7) speed-up at equal or better accuracy", f"{peer['speedup']:.1f} ×", ""))
            checks["peer_speedup"] = peer["speedup"]
    verdict = {}
    for key, value in checks.items():
        target = TARGETS[key]
        ok = value >= target if key in ("env_over_inverted_pendulum", "peer_speedup") else value <= target
        verdict[key] = {"value": value, "target": target, "met": bool(ok)}
    return rows, verdict


def print_table(rows, verdict) -> None:
    if not rows:  # e.g. only item (8), which prints its own lines
        return
    w = max(len(r[0]) for r in rows) + 2
    print()
    for a, b, c in rows:
        print(f"{a:<{w}}{b:>22}   {c}")
    print("\nTargets:")
    for key, v in verdict.items():
        sign = "≥" if key in ("env_over_inverted_pendulum", "peer_speedup") else "≤"
        print(f"  {key:<34} {v['value']:8.2f}  (target {sign} {v['target']:g})  {'met' if v['met'] else 'MISSED'}")


def machine() -> dict:
    cpu = ""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return library_versions() | {
        "platform": platform.platform(), "cpu": cpu, "cpu_count": os.cpu_count(),
        "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
    }  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="5 s of the record, fewer repeats (about a minute)")
    ap.add_argument("--repeat", type=int, default=None, help="timed repeats per measurement (default 5, quick 2)")
    ap.add_argument("--only", default="1,2,3,4,5,6,7,8,9,10,11", help="comma-separated items to run, e.g. 1,2,3 (default all)")
    ap.add_argument("--out", type=Path, default=None, help="JSON file (default benchmarks/results/<UTC time>.json)")
    args = ap.parse_args(argv)
    only = {int(x) for x in args.only.split(",") if x.strip()}
    repeat = args.repeat or (2 if args.quick else 5)
    record = load_record("elcentro")
    motion = record.truncated(5.0) if args.quick else record
    peer_motion = record.truncated(2.0 if args.quick else 10.0)
    exo = paper_exosystem()
    if not kernels.available():
        print("note: the compiled kernels are not available (numba missing or DOBC_MJ_NO_JIT set): Python paths")
    R: dict = {"machine": machine(), "quick": args.quick, "repeat": repeat, "compiled": kernels.available(),
               "started": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}  # fmt: skip
    t_all = time.perf_counter()
    if only & {1, 2, 3}:
        print("(1)–(3) episodes …", flush=True)
        R["episode"] = bench_episode(motion, exo, max(repeat, 5))  # short runs: more repeats
    if 4 in only:
        print("(4) env throughput …", flush=True)
        R["env"] = bench_env(5000 if args.quick else 20000, repeat)
    if 5 in only:
        print("(5) batched sweep …", flush=True)
        floor = R.get("episode", {}).get("floor", {}).get("us_per_step")
        if floor is None:
            floor = bench_episode(motion, exo, repeat)["floor"]["us_per_step"]
        R["batch"] = bench_batch(motion, exo, 64, max(1, repeat // 2), floor)
    if 6 in only:
        print("(6) scale …", flush=True)
        R["scale"] = bench_scale(motion, (4, 10, 20, 50, 100), max(2, repeat // 2))
    if 7 in only:
        print("(7) solve_ivp peer …", flush=True)
        R["peer"] = bench_peer(peer_motion, exo, max(1, repeat // 2), (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-10))
    # (8) the jobs end to end and (9) the sweep backends: benchmarks/sweeps.py
    from benchmarks import sweeps

    if 8 in only:
        print("(8) paper (first run, warm) and compare's default suite …", flush=True)
        R["jobs"] = sweeps.bench_jobs(args.quick)
    if 9 in only:
        print("(9) sweep backends …", flush=True)
        R["sweep"] = sweeps.bench_sweep(args.quick)
    if 10 in only:
        print("(10) hysteretic frames, closed loop …", flush=True)
        R["hysteretic"] = bench_hysteretic(motion, exo, max(1, repeat // 2))
        for name in ("lqr", "dobc-tsmc"):
            for frame in ("bilinear", "bouc-wen"):
                h = R["hysteretic"][name][frame]
                print(f"    {name:<10}{frame:<10}{h['us_per_step']:8.1f} µs/step  {h['over_linear']:.2f} × linear "
                      f"(target ≤ 1.5)  peak ductility {h['peak_ductility']:.1f}{'  diverged' if h['diverged'] else ''}")
    if 11 in only:
        print("(11) vector env, N = 16 …", flush=True)
        R["vector_env"] = v = bench_vector_env(500 if args.quick else 2000, max(1, repeat // 2))
        print(f"    batched {v['vector_entry_point (mujoco.batch)']['env_steps_per_s']:.0f} env steps/s, "
              f"SyncVectorEnv {v['SyncVectorEnv']['env_steps_per_s']:.0f}: {v['speedup']:.1f} × (target ≥ 5 ×)")
    R["total_s"] = time.perf_counter() - t_all
    rows, verdict = summarise(R)
    R["targets"] = verdict
    print_table(rows, verdict)
    for line in sweeps.report(R.get("jobs"), R.get("sweep")):
        print(line)
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = args.out or RESULTS / (_dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ") + ".json")
    text = json.dumps(R, indent=1, default=lambda o: o.item() if hasattr(o, "item") else str(o))
    path.write_text(text)
    if args.out is None:
        (RESULTS / "latest.json").write_text(text)
    print(f"\nwrote {path}  ({R['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
