"""Failure classes of finished runs, the summary's worst case, and J11's weight."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from dobc_mj.evaluation.compare import format_table, run_suite, summarize
from dobc_mj.evaluation.failures import (FailureClass, FailureCriteria, classify_run, settling_failure,
                                         tail_stats)  # fmt: skip
from dobc_mj.evaluation.metrics import benchmark_criteria, response_metrics
from dobc_mj.physics.simulation import Divergence, ShearFrameSim


def _run(drift, dt=0.01, U_request=None, divergence=None, h=3.0):
    drift = np.asarray(drift, float)
    N, n = drift.shape
    return SimpleNamespace(t=np.arange(N) * dt, drift=drift, heights=np.full(n, h), U_request=U_request,
                           divergence=divergence)  # fmt: skip


def test_structural_limit_is_the_drift_ratio():
    d = np.zeros((100, 2))
    d[40, 1] = 0.026 * 3.0  # 2.6 % on storey 2 at 0.40 s
    a = classify_run(_run(d))
    assert a.label == "structural" and a.primary.storey == 2 and a.primary.time == pytest.approx(0.40)
    assert classify_run(_run(d), criteria=FailureCriteria(drift_ratio_limit=0.03)).ok
    with pytest.raises(ValueError, match="drift_ratio_limit"):
        FailureCriteria(drift_ratio_limit=-1)


def test_numerical_dominates_and_request_share():
    d = np.full((100, 2), 0.001)
    div = Divergence(0.5, 1, 13.0, "|d_1| beyond the limit")
    assert classify_run(_run(d, divergence=div)).label == "numerical"
    U = np.zeros((100, 2))
    U[:20, 0] = 2e6  # beyond a 1 MN capacity in 20 % of the samples
    a = classify_run(_run(d, U_request=U), capacity=1e6)
    assert a.label == "controller request" and a.primary.value == pytest.approx(0.2)
    assert classify_run(_run(d, U_request=U), capacity=1e6, criteria=FailureCriteria(request_share=0.25)).ok
    assert classify_run(_run(d, U_request=U)).ok  # unlimited actuators: nothing is beyond capacity
    both = classify_run(_run(d, U_request=U, divergence=div), capacity=1e6)
    assert [f.kind for f in both.failures] == [FailureClass.NUMERICAL, FailureClass.CONTROLLER_REQUEST]


def test_settling_needs_decay_and_compares_with_the_uncontrolled():
    t = np.arange(0, 20, 0.01)
    end = 10.0
    decaying = np.where(t <= end, np.sin(2 * np.pi * t), np.exp(-(t - end)) * np.sin(2 * np.pi * t))
    cycle = np.sin(2 * np.pi * 0.37 * t)  # a limit cycle: the same amplitude to the end
    run = lambda y: _run(np.c_[y, y], dt=0.01)  # noqa: E731
    assert settling_failure(tail_stats(run(decaying), end)) is None
    f = settling_failure(tail_stats(run(cycle), end))
    assert f.kind is FailureClass.NOT_SETTLING and f.value > 0.5 and f.time == end
    # A persistent disturbance that keeps the uncontrolled building moving as much is not a failure.
    assert settling_failure(tail_stats(run(cycle), end), reference=tail_stats(run(1.2 * cycle), end)) is None
    assert settling_failure(tail_stats(run(cycle), end), reference=tail_stats(run(decaying), end)) is not None
    assert tail_stats(run(cycle), 19.0) is None  # a tail shorter than two windows: no test


def test_summary_worst_case_is_dominated_by_failures():
    rows = [
        {"controller": "a", "status": "ok", "diverged": False, **{k: 0.5 for k in ("J1", "J2", "J3", "J4", "J5", "J6", "J11", "J13")}},
        {"controller": "a", "status": "structural", "diverged": False, **dict.fromkeys(("J1", "J2", "J3", "J4", "J5", "J6", "J11", "J13"))},
        {"controller": "b", "status": "ok", "diverged": False, **{k: 0.7 for k in ("J1", "J2", "J3", "J4", "J5", "J6", "J11", "J13")}},
    ]  # fmt: skip
    s = {x["controller"]: x for x in summarize(rows)}
    assert s["a"]["worst"] == "structural ×1" and s["a"]["max_J1"] == math.inf and s["a"]["failed"] == 1
    assert s["b"]["worst"] == "ok" and s["b"]["max_J1"] == 0.7


def test_j11_uses_the_nominal_weight(paper, elcentro):
    from dobc_mj.control.registry import make_controller

    plant = paper.perturbed(0.5, "MCK")
    sim = ShearFrameSim(plant)
    unc = sim.run_record(elcentro, duration=1.0)
    lqr = sim.run_record(elcentro, duration=1.0, controller=make_controller("lqr", paper))
    W = float(np.sum(np.diag(paper.M))) * 9.80665
    c = benchmark_criteria(lqr, unc, weight=W)
    peak = float(np.max(np.abs(lqr.U)))
    assert c.J11 == pytest.approx(peak / W, rel=1e-12)
    assert benchmark_criteria(lqr, unc).J11 == pytest.approx(peak / (1.5 * W), rel=1e-12)  # the plant's
    assert response_metrics(lqr).weight == pytest.approx(1.5 * W, rel=1e-12)


def test_compare_reports_an_invalid_reference_by_class():
    """Northridge: the uncontrolled building goes past the linear model's 2.5 % drift limit (3.6 %): it is
    reported by class, never scored, and the controlled rows say their reference is beyond the limit."""
    rows = run_suite(["uncontrolled", "lqr"], records=("northridge",), scales=(1.0,), perturbations=("nominal",),
                     duration=8.0, tail=4.0, workers=1, progress=False)  # fmt: skip
    unc, lqr = rows
    assert unc["status"] == "structural" and unc["J1"] is None and unc["failure_at_s"] > 0
    assert lqr["reference_status"] == "structural"
    table = format_table(rows)
    assert "structural at" in table and "structural ×1" in table
    unc_line = next(line for line in table.splitlines() if line.startswith("| uncontrolled | northridge"))
    cells = [c.strip() for c in unc_line.strip("|").split("|")]
    assert cells[4:12] == ["—"] * 8  # J1 … J13: no number from an invalid run


def test_asce_protocol_runs_end_to_end_shortened(tmp_path, capsys):
    """`dobc-mj compare --protocol asce`, shortened: the 10 cases, equal-capacity devices, failure classes."""
    import csv

    from dobc_mj.cli import build_parser
    from dobc_mj.evaluation.compare import PROTOCOLS

    out = tmp_path / "asce"
    args = build_parser().parse_args(["compare", "--protocol", "asce", "--controllers", "dobc-tsmc", "--duration", "1",
                                      "--tail", "4", "--workers", "1", "--no-progress", "-o", str(out)])  # fmt: skip
    assert args.func(args) == 0
    printed = capsys.readouterr().out
    assert "devices (every controller): ground, capacity 6.178e+06 N" in printed
    with open(out / "compare.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["record"], float(r["scale"])) for r in rows] == list(PROTOCOLS["asce"].cases)
    for r in rows:
        assert r["perturbation"] == "nominal" and float(r["tail_s"]) == 4.0
        assert float(r["peak_force"]) <= 0.1 * 61803000.0 * (1 + 1e-12)  # the protocol's capacity held
        assert (r["status"] == "ok") == (r["J1"] != "")
