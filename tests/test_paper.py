"""`dobc-mj paper` end to end on a shortened record: every file exists and says what the JSON says."""

import json

import numpy as np
import pytest

from dobc_mj.cli import main
from dobc_mj.control.registry import make_controller
from dobc_mj.model.disturbance import paper_exosystem
from dobc_mj.model.ground_motion import load_record
from dobc_mj.physics.simulation import ShearFrameSim


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    code = main(["paper", "--duration", "3", "-o", str(out / "out"), "--recordings", str(out / "rec")])
    assert code == 0
    return out / "out", out / "rec", json.loads((out / "out" / "summary.json").read_text())


def test_every_output_file_exists(paper_run):
    out, rec, summary = paper_run
    for name in summary["figures"].values():
        png = out / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert {"fig1_displacement_nominal", "fig2_displacement_minus25pct", "fig3_displacement_plus50pct",
            "fig4a_observer_error", "fig4b_sliding_variable", "fig5_trajectory", "fig6_control_forces"} <= set(summary["figures"])
    assert (out / "report.md").stat().st_size > 2000
    assert len(summary["recordings"]) == 7
    for r in summary["recordings"]:
        assert r.endswith(".rrd") and (rec / r.split("/")[-1]).stat().st_size > 1000
    assert len(summary["cases"]) == 7
    assert set(summary["versions"]) >= {"python", "mujoco", "numpy", "dobc-mj"}  # provenance recorded
    assert summary["config"]["duration"] == 3.0 and summary["record"]["name"] == "elcentro"


def test_report_says_what_the_json_says(paper_run):
    out, _, summary = paper_run
    report = (out / "report.md").read_text()
    for c in summary["claims"]:
        assert f"| {c['claim']} | {c['criterion']} | {c['measured']} | **{c['verdict']}** |" in report
        assert c["verdict"] in ("holds", "partly holds", "holds only vacuously", "does not hold")
    nom = summary["cases"]["nominal"]
    for i in range(4):
        cell = f"{100 * nom['uncontrolled']['peak_d'][i]:.2f} → {100 * nom['controlled']['peak_d'][i]:.2f}"
        assert cell in report
    for name in summary["figures"].values():
        assert f"({name})" in report


def test_json_numbers_are_the_simulation(paper_run, paper):
    """Re-run the nominal case directly: the JSON's peaks are those of the simulation."""
    _, _, summary = paper_run
    motion = load_record("elcentro").truncated(3.0)
    sim = ShearFrameSim(paper)
    unc = sim.run_record(motion, exosystem=paper_exosystem())
    ctl = sim.run_record(motion, controller=make_controller("dobc-tsmc", paper), exosystem=paper_exosystem())
    nom = summary["cases"]["nominal"]
    np.testing.assert_allclose(nom["uncontrolled"]["peak_d"], np.max(np.abs(unc.d), axis=0), rtol=1e-12)
    np.testing.assert_allclose(nom["controlled"]["peak_d"], np.max(np.abs(ctl.d), axis=0), rtol=1e-12)
    red = 100 * (1 - np.max(np.abs(ctl.d), axis=0) / np.max(np.abs(unc.d), axis=0))
    np.testing.assert_allclose(nom["reduction_percent"]["peak_d"], red, rtol=1e-9)
    np.testing.assert_allclose(nom["controlled"]["peak_U"], np.max(np.abs(ctl.U), axis=0), rtol=1e-12)


def test_softened_plant_divergence_is_reported_not_crashed(paper_run):
    """−25 % on K and C leaves −0.25 K uncancelled by U0: the run diverges, and the report says when and where."""
    out, _, summary = paper_run
    case = summary["cases"]["KC-25pct"]
    assert case["divergence"] is not None
    assert 0 < case["divergence"]["time"] <= 3.0 and 1 <= case["divergence"]["storey"] <= 4
    assert "Diverging cases" in (out / "report.md").read_text()
    robust = [c for c in summary["claims"] if c["claim"].startswith("Robust to -25%")][0]
    assert robust["verdict"] != "holds"


def test_robustness_map_covers_every_factor_and_reading(paper_run):
    out, _, summary = paper_run
    rm = summary["robustness_map"]
    factors = {r["factor"] for r in rm}
    assert {-0.25, 0.0, 0.5} <= factors and len(rm) == 3 * len(factors)
    for r in rm:
        assert r["diverged"] == (r["peak_d4_m"] is None) == (r["diverged_at_s"] is not None)
    # The −25 % K, C run of the map is the same run as the case reported above.
    kc = next(r for r in rm if r["factor"] == -0.25 and r["reading"] == "KC")
    assert kc["diverged_at_s"] == summary["cases"]["KC-25pct"]["divergence"]["time"]
    assert "### Robustness map" in (out / "report.md").read_text()


def test_realism_section_is_in_every_output(paper_run):
    """The realism section's cells are in summary.json, its map and verdicts in the report, its figure saved; a
    failed cell is reported by class and never scored."""
    out, _, summary = paper_run
    section = summary["realism"]
    cells = {(c["capacity_ratio"], c["impairment"]): c for c in section["cells"]}
    assert set(cells) >= {(None, "none"), (0.25, "none"), (0.1, "none"), (0.05, "none"), (None, "noise")}
    for c in cells.values():
        assert (c["status"] == "ok") == (c["attenuation_peak_d4_percent"] is not None)
    assert cells[(0.05, "none")]["status"] == "controller request"  # the law asks for ~1.1 m_1 g
    report = (out / "report.md").read_text()
    assert "## Realism: DOBC+TSMC with real actuators and sensors" in report and "controller request" in report
    assert "realism" in summary["figures"] and (out / summary["figures"]["realism"]).stat().st_size > 10_000


def test_no_realism_skips_the_section(tmp_path):
    assert main(["paper", "--duration", "0.5", "--no-sweep", "--no-realism", "--no-replays", "-o", str(tmp_path / "o")]) == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert "realism" not in summary and summary["config"]["realism"] is None and "realism" not in summary["figures"]


def test_figures_fit_their_canvas_without_overlaps(figure_fits):
    """The paper figures use fixed margins (drawn once, not measured by a layout engine first): every label,
    title and the foot note stay inside the canvas, and no two panels' labels overlap."""
    from dobc_mj.jobs.paper import PaperConfig, _figure_note, _simulate, _theorem2
    from dobc_mj.viz.figures import paper_figures

    config = PaperConfig(duration=3.0, realism=None, sweep=())
    cases, motion, design, _ = _simulate(config, False, "serial")
    nom = next(c for c in cases if c.key == "nominal")
    figures = paper_figures(cases, _theorem2(nom, design, motion), config.factors, note=_figure_note(config, motion))
    for name, fig in figures.items():
        figure_fits(fig, name)
        assert any("PGA" in t.get_text() for t in fig.texts), name  # the record/PGA/ω0 note


@pytest.mark.ray
def test_paper_job_on_ray_writes_every_figure(tmp_path):
    """On Ray the extras run in Ray workers (a figure handed over by Ray's own pickling would arrive with
    read-only arrays and fail to draw): every figure and replay is written, nothing is reported failed."""
    from dobc_mj.evaluation.executors import ray_available

    if not ray_available():
        pytest.skip('Ray is an optional extra: pip install ".[ray]"')
    out, rec = tmp_path / "out", tmp_path / "rec"
    code = main(["paper", "--backend", "ray", "--workers", "2", "--duration", "2", "--no-sweep", "--no-realism",
                 "-o", str(out), "--recordings", str(rec)])  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    assert code == 0 and summary["failed_extras"] == {}
    assert len(summary["figures"]) == 7 and len(summary["recordings"]) == 7
    assert all((out / name).stat().st_size > 10_000 for name in summary["figures"].values())
