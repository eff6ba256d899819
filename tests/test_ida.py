"""IDA: hunt-and-fill finds and brackets the collapse intensity, capacities and fractiles are read off the
curves, the episode table round-trips and resumes, and a sweep interrupted by SIGINT leaves whole rows only
and resumes where it stopped."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from dobc_mj.evaluation.ida import (
    HuntFill,
    IDAPoint,
    curve_capacities,
    fractiles,
    im_given_edp,
    intensity_measure,
    next_intensities,
)
from dobc_mj.evaluation.sweep_table import SweepTable

ROOT = Path(__file__).resolve().parents[1]


def trace(response, rule):
    """Run hunt-and-fill against ``response(im) -> (edp, failed)`` to the end; return points in run order."""
    pts = []
    while True:
        nxt = next_intensities(pts, rule)
        if not nxt:
            return pts
        for x in nxt:
            edp, failed = response(x)
            pts.append(IDAPoint(x, None if failed else edp, failed))


def test_hunt_and_fill_brackets_a_divergence_and_fills_below_it():
    rule = HuntFill(start=0.1, step=0.1, step_increment=0.05, max_runs=12, tolerance=0.05)
    pts = trace(lambda x: (0.01 * x, x >= 0.93), rule)  # linear up to a divergence at 0.93 g
    ims = [p.im for p in pts]
    assert ims[:6] == pytest.approx([0.1, 0.2, 0.35, 0.55, 0.8, 1.1])  # hunt: steps 0.1, 0.15, 0.2, ...
    assert len(pts) == 12 and len(set(ims)) == 12
    cap = curve_capacities(pts, rule)
    lo, hi = cap["collapse_bracket"]
    assert lo < 0.93 <= hi and hi - lo <= 0.05 * hi
    assert cap["capacities"][0.025] == lo  # collapse capacity: the highest IM that did not collapse
    assert cap["capacities"][0.005] == pytest.approx(0.5)  # EDP = 0.01 × IM reaches 0.5 % at 0.5 g
    # the fill phase put the runs left into the widest gaps below collapse
    assert max(np.diff(sorted([0.0] + [x for x in ims if x < lo]))) < 0.25


def test_a_curve_that_never_collapses_is_censored_at_the_last_intensity():
    rule = HuntFill(max_runs=5)
    pts = trace(lambda x: (0.001 * x, False), rule)
    cap = curve_capacities(pts, rule)
    assert cap["collapse_bracket"] is None and cap["capacities"] == {0.005: None, 0.01: None, 0.025: None}
    assert cap["censored_at"] == pytest.approx(max(p.im for p in pts))


def test_drift_limit_collapse_and_im_given_edp():
    rule = HuntFill(max_runs=10, tolerance=0.02)
    pts = trace(lambda x: (0.02 * x**2, False), rule)  # softening curve: 2.5 % at IM = sqrt(1.25)
    cap = curve_capacities(pts, rule)
    lo, hi = cap["collapse_bracket"]
    assert lo <= np.sqrt(1.25) <= hi
    grid = np.array([0.005, 0.01, 0.02])
    got = im_given_edp(pts, rule, grid)
    np.testing.assert_allclose(got, np.sqrt(grid / 0.02), rtol=0.08)  # linear interpolation of x²
    assert np.all(np.diff(got) > 0)


def test_fractiles_with_censored_values():
    assert fractiles([1.0, 2.0, 3.0, 4.0, 5.0]) == pytest.approx([1.64, 3.0, 4.36])
    q16, q50, q84 = fractiles([1.0, 2.0, None, None])
    assert q16 == pytest.approx(1.48) and q50 is None and q84 is None


def test_bad_rules_and_names_are_refused():
    with pytest.raises(ValueError, match="limit states must be increasing"):
        HuntFill(limit_states=(0.01, 0.005))
    with pytest.raises(ValueError, match="max_runs"):
        HuntFill(max_runs=1)
    with pytest.raises(ValueError, match="unknown intensity measure 'sa'"):
        intensity_measure("sa")


def test_sweep_table_round_trips_and_ignores_a_torn_last_line(tmp_path):
    cols = {"controller": str, "im": float, "ok": bool, "storey": int, "reason": str}
    t = SweepTable(tmp_path / "t.csv", cols, ("controller", "im"))
    rows = [{"controller": "lqr", "im": 0.1 + 0.2, "ok": True, "storey": None, "reason": "a, \"quoted\" line"},
            {"controller": "hinf", "im": float("inf"), "ok": False, "storey": 3, "reason": None}]
    for r in rows:
        t.append(r)
    with open(tmp_path / "t.csv", "ab") as f:
        f.write(b"lqr,0.7,tr")  # a row torn by a hard kill
    again = SweepTable(tmp_path / "t.csv", cols, ("controller", "im"))
    assert again.rows() == rows  # exact floats, None, bools, quoting
    assert again.done() == {("lqr", 0.1 + 0.2), ("hinf", "inf")}
    again.append({"controller": "x", "im": 1.0, "ok": True, "storey": 1, "reason": "two\nlines"})
    assert again.rows()[-1]["reason"] == "two lines"  # one row, one line
    assert len(again.rows()) == 3 and (tmp_path / "t.csv").read_text().count("\n") == 4
    with pytest.raises(ValueError, match="columns"):
        SweepTable(tmp_path / "t.csv", {"other": str}, ("other",))


SCRIPT = textwrap.dedent("""
    import sys, time
    from dobc_mj.control.base import Controller
    from dobc_mj.control.registry import make_controller, register_controller
    from dobc_mj.cli import main

    class Slow(Controller):
        name = "slow-lqr"
        def __init__(self, structure):
            self.inner = make_controller("lqr", structure)
            self.n = self.inner.n
        def reset(self, dt):
            time.sleep(float(sys.argv[2]))
            self.inner.reset(dt)
        def __call__(self, t, d, d_dot):
            return self.inner(t, d, d_dot)

    register_controller("slow-lqr", lambda structure, **options: Slow(structure))
    sys.exit(main(["ida", "--controllers", "uncontrolled,slow-lqr", "--records", "elcentro", "--duration", "1",
                   "--max-runs", "5", "--backend", "serial", "--no-progress", "-o", sys.argv[1]]))
""")


def test_sigint_leaves_whole_rows_and_the_rerun_resumes(tmp_path):
    out = tmp_path / "ida"
    table = out / "ida_episodes.csv"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = [sys.executable, "-c", SCRIPT, str(out)]
    proc = subprocess.Popen(cmd + ["0.4"], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if table.exists() and table.read_text().count("\n") >= 4:  # header + 3 episodes
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "run the same command again to resume" in err, err
    text = table.read_text()
    assert text.endswith("\n")
    first = list(csv.reader(text.splitlines()))
    assert all(len(r) == len(first[0]) for r in first)  # whole rows only
    kept = len(first) - 1
    assert 3 <= kept < 10
    done = subprocess.run(cmd + ["0"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "resumed from the table" in done.stdout and f", {kept} resumed" in done.stdout
    final = list(csv.reader(table.read_text().splitlines()))
    assert final[: len(first)] == first  # the finished episodes were kept, not rerun
    keys = [(r[0], r[1], r[3]) for r in final[1:]]
    assert len(keys) == len(set(keys)) == 10  # 2 curves × 5 runs, none twice
    assert (out / "ida.md").exists() and (out / "ida_curves.png").stat().st_size > 10_000


def test_a_table_made_with_other_settings_is_refused_before_any_simulation(tmp_path):
    from dobc_mj.evaluation.ida import TABLE_COLUMNS, TABLE_KEY
    from dobc_mj.jobs.ida import TABLE_NAME, run_ida_job

    (tmp_path / "ida_config.json").write_text('{"im": "pga", "duration": 9.0}')
    SweepTable(tmp_path / TABLE_NAME, TABLE_COLUMNS, TABLE_KEY).append(
        {"controller": "lqr", "record": "elcentro", "im_name": "pga", "im": 0.1, "status": "ok"})
    with pytest.raises(ValueError, match="made with other settings"):
        run_ida_job(["lqr"], ["elcentro"], output=tmp_path, executor="serial", duration=1.0, progress=False)
