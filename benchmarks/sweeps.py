"""Benchmarks of the jobs and of the sweep backends (items 8 and 9 of ``python -m benchmarks``).

(8) the whole main job ``dobc-mj paper`` on a first run (an empty numba cache: ``NUMBA_CACHE_DIR`` pointed
    at a new folder, as after an install) and warm, and ``dobc-mj compare``'s default suite, each as a
    subprocess; wall time and the CPU time of the processes (user + system of all children), against the
    targets (paper warm ≤ 10 s, first run ≤ 20 s, compare ≤ 30 s on 2 cores).
(9) one sweep of DOBC+TSMC episodes on perturbed plants through every backend (serial, the local pool and
    Ray on 2 workers, warm) and through the batched path (``run_batch``, 1 and 2 threads): episodes per
    second, and the parallel efficiency (serial time / (workers × parallel time), target ≥ 0.8).

On a shared machine wall times depend on the load (recorded beside every number); CPU times much less.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGETS = {"paper_warm_s": 10.0, "paper_cold_s": 20.0, "compare_s": 30.0, "efficiency": 0.8}
#: The CPU time of a job over the cores is the wall time it could take with no idle core and no overhead.
CORES = os.cpu_count() or 1


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _run(args: list[str], env: dict | None = None) -> dict:
    """Run ``python -m dobc_mj.cli ARGS`` from the checkout; wall and CPU time."""
    cpu0, t0, load0 = _children_cpu(), time.perf_counter(), os.getloadavg()[0]
    proc = subprocess.run([sys.executable, "-m", "dobc_mj.cli", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True)  # fmt: skip
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 1):
        raise RuntimeError(f"dobc-mj {' '.join(args)} failed:\n{proc.stderr[-2000:]}")
    return {"wall_s": wall, "cpu_s": _children_cpu() - cpu0, "load_before": load0, "load_after": os.getloadavg()[0],
            "command": "dobc-mj " + " ".join(args)}  # fmt: skip


def physics_floor(summary: dict) -> dict:
    """What the job's physics alone costs: its physics steps (every episode up to its end or its stop) × the
    measured cost of one MuJoCo step of the paper's model (an uncontrolled episode stepped in C by
    ``mujoco.rollout``), and that over the cores — the wall time no scheduling can go below."""
    from dobc_mj.model.ground_motion import load_record
    from dobc_mj.model.structure import paper_building
    from dobc_mj.physics.simulation import ShearFrameSim

    cfg = summary["config"]
    h, T = cfg["timestep"], summary["record"]["duration_s"]
    full = round(T / h)
    steps = 0
    for row in summary["cases"].values():
        div = row.get("divergence")
        steps += full + (full if div is None else round(div["time"] / h))  # uncontrolled + controlled
    for row in summary["robustness_map"]:
        if (row["factor"], row["reading"]) not in {(c["factor"], c["reading"]) for c in summary["cases"].values()}:
            steps += full if not row["diverged"] else round(row["diverged_at_s"] / h)
    realism = summary.get("realism")
    if realism:  # its cells and the uncontrolled reference, each over the record and the free-vibration tail
        steps += (len(realism["cells"]) + 1) * round((T + realism["config"]["tail"]) / h)
    motion = load_record(cfg["record"])
    motion = motion.truncated(cfg["duration"]) if cfg["duration"] else motion
    sim = ShearFrameSim(paper_building(), timestep=h)
    best = min(_timed(lambda: sim.run_record(motion)) for _ in range(3))
    per_step = best / full
    return {"physics_steps": steps, "step_us": per_step * 1e6, "physics_cpu_s": steps * per_step,
            "physics_wall_floor_s": steps * per_step / CORES}


def compare_floor(table: Path, step_us: float, h: float = 1e-3) -> dict:
    """What ``compare``'s physics alone costs: the physics steps of every row of its table (record + tail,
    or up to the stop of a diverged run) × the measured step cost (:func:`physics_floor`), over the cores."""
    import csv

    steps = 0
    for row in csv.DictReader(table.open()):
        T = float(row["duration_s"]) + float(row["tail_s"] or 0)
        if row["diverged"] == "True" and row["diverged_at_s"]:
            T = float(row["diverged_at_s"])
        steps += round(T / h)
    return {"physics_steps": steps, "step_us": step_us, "physics_cpu_s": steps * step_us * 1e-6,
            "physics_wall_floor_s": steps * step_us * 1e-6 / CORES}


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def bench_jobs(quick: bool) -> dict:
    import json

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        extra = ["--duration", "5"] if quick else []
        paper = ["paper", "-o", f"{tmp}/paper", "--recordings", f"{tmp}/rec", *extra]
        env = dict(os.environ, NUMBA_CACHE_DIR=f"{tmp}/numba-cache")  # an empty cache: the first run
        out["paper_cold"] = _run(paper, env)
        out["paper_warm"] = _run(paper, env)
        out["paper_floor"] = physics_floor(json.loads(Path(f"{tmp}/paper/summary.json").read_text()))
        out["paper_warm_no_replays"] = _run([*paper, "--no-replays"], env)
        out["paper_warm_no_sweep_no_replays"] = _run([*paper, "--no-replays", "--no-sweep"], env)
        out["compare_default"] = _run(["compare", "-o", f"{tmp}/compare", "--no-progress", *extra])
        out["compare_floor"] = compare_floor(Path(f"{tmp}/compare/compare.csv"), out["paper_floor"]["step_us"])
    return out


def _sweep_tasks(n: int, duration: float):
    from dobc_mj.evaluation.compare import EpisodeTask, Perturbation

    return [EpisodeTask("dobc-tsmc", "elcentro", 1.0, Perturbation(f"+{i}", 0.3 * i / max(1, n - 1), "MCK"),
                        duration=duration) for i in range(n)]  # fmt: skip


def bench_sweep(quick: bool, workers: int = 2) -> dict:
    from dobc_mj.evaluation.compare import episode_motion, run_episode
    from dobc_mj.evaluation.executors import make_executor, ray_available

    n, duration = (8, 5.0) if quick else (16, 15.0)
    tasks = _sweep_tasks(n, duration)
    R = {"episodes": n, "duration_s": duration, "workers": workers, "load_before": os.getloadavg()[0]}

    def timed(ex):
        ex.map(run_episode, tasks[:workers], progress=False)  # warm: workers started, kernels loaded
        t0 = time.perf_counter()
        res = ex.map(run_episode, tasks, progress=False)
        return time.perf_counter() - t0, res

    with make_executor("serial") as ex:
        t_serial, ref = timed(ex)
    R["serial"] = {"s": t_serial, "episodes_per_s": n / t_serial}
    t0 = time.perf_counter()
    with make_executor("local", workers) as ex:
        t_local, res = timed(ex)
    R["local"] = {"s": t_local, "episodes_per_s": n / t_local, "efficiency": t_serial / (workers * t_local),
                  "with_startup_s": time.perf_counter() - t0,
                  "same_results": all(a["metrics"].as_dict() == b["metrics"].as_dict() for a, b in zip(ref, res))}  # fmt: skip
    print(f"    serial {R['serial']}\n    local {R['local']}", flush=True)
    if ray_available():
        t0 = time.perf_counter()
        try:
            with make_executor("ray", workers) as ex:
                t_ray, res = timed(ex)
            R["ray"] = {"s": t_ray, "episodes_per_s": n / t_ray, "efficiency": t_serial / (workers * t_ray),
                        "with_startup_s": time.perf_counter() - t0,
                        "same_results": all(a["metrics"].as_dict() == b["metrics"].as_dict() for a, b in zip(ref, res))}  # fmt: skip
        except Exception as exc:  # e.g. the runtime does not start in time on an overloaded machine
            R["ray"] = {"skipped": f"Ray failed: {type(exc).__name__}: {str(exc)[:200]}"}
        print(f"    ray {R['ray']}", flush=True)
    else:
        R["ray"] = {"skipped": "ray not installed (pip install \".[ray]\")"}
    # the batched path: the same plants in lockstep, one DOBC+TSMC law over all of them
    from dobc_mj.control.registry import make_controller
    from dobc_mj.model.disturbance import paper_exosystem
    from dobc_mj.model.structure import paper_building
    from dobc_mj.physics.simulation import ShearFrameSim

    from dobc_mj.physics.batch import run_batch
    nominal = paper_building()
    plants = [t.perturbation.plant(nominal) for t in tasks]
    _, ground = ShearFrameSim(nominal).ground_on_grid(episode_motion("elcentro", 1.0, duration))
    for threads in (1, workers):
        run_batch(plants[:2], ground[:500], make_controller("dobc-tsmc", nominal), exosystem=paper_exosystem(),
                  nthread=threads)  # fmt: skip
        t0 = time.perf_counter()
        run_batch(plants, ground, make_controller("dobc-tsmc", nominal), exosystem=paper_exosystem(), nthread=threads)
        t = time.perf_counter() - t0
        R[f"batch_{threads}"] = {"s": t, "episodes_per_s": n / t}
    R["load_after"] = os.getloadavg()[0]
    return R


def _floor_line(label: str, f: dict) -> str:
    """A physics floor (:func:`physics_floor`, :func:`compare_floor`) as one report line."""
    return (f"(8) {label}: {f['physics_steps']} MuJoCo steps × {f['step_us']:.1f} µs = {f['physics_cpu_s']:.1f} "
            f"CPU-s → ≥ {f['physics_wall_floor_s']:.1f} s on {CORES} cores")


def report(jobs: dict | None, sweep: dict | None) -> list[str]:
    lines = []
    if jobs:
        for key, target in (("paper_cold", "paper_cold_s"), ("paper_warm", "paper_warm_s"),
                            ("paper_warm_no_replays", "paper_warm_s"), ("paper_warm_no_sweep_no_replays", "paper_warm_s"),
                            ("compare_default", "compare_s")):  # fmt: skip
            j = jobs.get(key)
            if j is None:
                continue
            if key == "paper_warm_no_replays" and "paper_floor" in jobs:
                lines.append(_floor_line("the paper job's physics", jobs["paper_floor"]))
            if key == "compare_default" and "compare_floor" in jobs:
                lines.append(_floor_line("compare's physics", jobs["compare_floor"]))
            ok = j["wall_s"] <= TARGETS[target]
            lines.append(f"(8) {j['command'][:60]:<60} wall {j['wall_s']:7.1f} s  cpu {j['cpu_s']:7.1f} s "
                         f"(÷ {CORES} cores = {j['cpu_s'] / CORES:5.1f} s)  target ≤ {TARGETS[target]:g} s: "
                         f"{'met' if ok else 'MISSED'}  (load {j['load_before']:.1f})")
    if sweep:
        for key in ("serial", "local", "ray", "batch_1", f"batch_{sweep['workers']}"):
            s = sweep.get(key, {})
            if "skipped" in s:
                lines.append(f"(9) {key:<8} {s['skipped']}")
            elif s:
                eff = f"  efficiency {s['efficiency']:.2f} (target ≥ 0.8: {'met' if s['efficiency'] >= 0.8 else 'MISSED'})" \
                    if "efficiency" in s else ""
                lines.append(f"(9) {key:<8} {s['episodes_per_s']:6.2f} episodes/s ({s['s']:.1f} s for "
                             f"{sweep['episodes']} × {sweep['duration_s']:g} s){eff}")
        lines.append(f"(9) load average {sweep['load_before']:.1f} → {sweep['load_after']:.1f}")
    return lines


def main(argv=None) -> int:
    import argparse
    import json

    ap = argparse.ArgumentParser(prog="python -m benchmarks.sweeps", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", default="8,9")
    args = ap.parse_args(argv)
    only = {int(x) for x in args.only.split(",")}
    jobs = bench_jobs(args.quick) if 8 in only else None
    sweep = bench_sweep(args.quick) if 9 in only else None
    print("\n".join(report(jobs, sweep)))
    print(json.dumps({"jobs": jobs, "sweep": sweep}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
