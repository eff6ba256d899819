"""CPU cost of the paper job's realism section (``dobc_mj.jobs.realism``), warm, run by run.

Run from the repository root::

    python -m benchmarks.realism            # the default grid on the whole El Centro record (~35 CPU s)
    python -m benchmarks.realism --quick    # 5 s of the record

A short warm-up run first (numba kernels compiled or loaded, the Python loop's imports done), then every task
of :func:`~dobc_mj.jobs.realism.realism_tasks` in this process: its CPU time (``time.process_time``) and the
total, then the section's markdown. Not part of the test suite.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

if __package__ in (None, ""):  # `python benchmarks/realism.py`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dobc_mj.jobs.realism import RealismConfig, realism_section, realism_tasks  # noqa: E402


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="5 s of the record instead of the whole one")
    args = parser.parse_args(argv)
    duration = 5.0 if args.quick else None
    config = RealismConfig()
    for task in realism_tasks(RealismConfig(capacities=(0.1,), tail=0.0), duration=1.0):  # warm-up
        task.run()
    tasks = realism_tasks(config, duration=duration)
    cpu, wall = time.process_time(), time.perf_counter()
    results = [task.run() for task in tasks]
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    for r in results:
        cap = "ideal" if r["capacity"] is None else f"{100 * r['capacity']:g} %"
        print(f"{cap:>6} {str(r['impairment'] or 'uncontrolled'):>13}  {r['cpu_s']:6.2f} CPU s")
    print(f"total {cpu:.1f} CPU s, {wall:.1f} s wall, {len(results)} runs")
    print(realism_section(config, results)[1])


if __name__ == "__main__":
    main()
