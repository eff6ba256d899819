"""``dobc-mj compare``: the suite end to end on short episodes, its files, divergences and the CLI."""

import csv
import json
import math

import pytest

from dobc_mj.evaluation.failures import FailureCriteria

from dobc_mj.cli import build_parser
from dobc_mj.viz.figures import save_compare_figure
from dobc_mj.evaluation.compare import (
    CRITERIA,
    PERTURBATION_PRESETS,
    ROW_FIELDS,
    Perturbation,
    divergence_counts,
    parse_perturbation,
    run_suite,
    summarize,
    write_outputs,
)

RECORDS = ("elcentro", "hachinohe")
PERTS = ("nominal", "-25% MCK")
CONTROLLERS = ("uncontrolled", "lqr")


def _parse(argv):
    return build_parser().parse_args(["compare", *argv])


def _read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _same(cell: str, value) -> bool:
    """A CSV cell equals the row value exactly (floats round-trip through repr)."""
    if value is None:
        return cell == ""
    if isinstance(value, bool):
        return cell == str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return cell == ""  # no NaN in a table: an undefined value is an empty cell
        return float(cell) == value
    if isinstance(value, int):
        return int(cell) == value
    return cell == value


def test_parse_perturbation():
    assert parse_perturbation("nominal") == Perturbation("nominal", 0.0, "MCK")
    assert parse_perturbation("-25%MCK") == parse_perturbation("-25% mck") == PERTURBATION_PRESETS["-25% MCK"]
    p = parse_perturbation("+10%ck")
    assert (p.label, p.factor, p.which) == ("+10% KC", 0.1, "KC")
    assert parse_perturbation(("soft", -0.3, "KC")).factor == -0.3
    for bad in ("-25%", "25%XYZ", "-150%M", "big"):
        with pytest.raises(ValueError):
            parse_perturbation(bad)


def test_bad_suite_arguments_raise():
    with pytest.raises(ValueError, match="unknown controller"):
        run_suite(["nope"], records=("elcentro",), duration=1.0, workers=1, progress=False)
    with pytest.raises(ValueError, match="unknown record"):
        run_suite(["lqr"], records=("atlantis",), duration=1.0, workers=1, progress=False)
    with pytest.raises(ValueError, match="distinct"):
        run_suite(["lqr"], records=("elcentro",), perturbations=("nominal", "+0%M"), duration=1.0, workers=1,
                  progress=False)


@pytest.fixture(scope="module")
def parallel_rows():
    """2 records truncated to 2 s × 2 controllers × (nominal, −25 % MCK), in 2 worker processes."""
    return run_suite(CONTROLLERS, records=RECORDS, perturbations=PERTS, duration=2.0, workers=2, progress=False,
                     tail=0.0)  # the free-vibration tail is tested in test_failures.py


def test_suite_rows(parallel_rows):
    rows = parallel_rows
    assert len(rows) == len(CONTROLLERS) * len(RECORDS) * len(PERTS)
    assert [(r["controller"], r["record"], r["perturbation"]) for r in rows] == [
        (c, rec, p) for c in CONTROLLERS for rec in RECORDS for p in PERTS
    ]
    for r in rows:
        assert set(r) == set(ROW_FIELDS)
        assert r["status"] == "ok" and r["diverged"] is False
        assert r["duration_s"] == pytest.approx(2.0, abs=1e-9)
        assert all(math.isfinite(r[k]) for k in CRITERIA)
        assert r["wall_time_s"] > 0
    for r in rows:
        if r["controller"] == "uncontrolled":  # the reference against itself
            assert [r[k] for k in CRITERIA] == [1.0] * 6 + [0.0, 0.0]
        else:
            assert r["J1"] < 0.9 and r["J4"] < 0.9 and r["J11"] > 0 and r["J13"] > 0
    # The perturbed plant is a different episode: a different uncontrolled response and different J.
    unc = {(r["record"], r["perturbation"]): r for r in rows if r["controller"] == "uncontrolled"}
    lqr = {(r["record"], r["perturbation"]): r for r in rows if r["controller"] == "lqr"}
    for rec in RECORDS:
        assert unc[(rec, "nominal")]["peak_drift_ratio"] != unc[(rec, "-25% MCK")]["peak_drift_ratio"]
        assert lqr[(rec, "nominal")]["J1"] != lqr[(rec, "-25% MCK")]["J1"]
    assert divergence_counts(rows) == {"uncontrolled": 0, "lqr": 0}
    s = {x["controller"]: x for x in summarize(rows)}
    assert s["lqr"]["episodes"] == 4 and s["lqr"]["max_J1"] == max(lqr[k]["J1"] for k in lqr)


def test_outputs_match_rows(parallel_rows, tmp_path):
    paths = write_outputs(parallel_rows, tmp_path / "out", figure=save_compare_figure)
    for kind in ("markdown", "csv", "figure"):
        assert paths[kind].is_file() and paths[kind].stat().st_size > 0, kind
    assert paths["figure"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = paths["markdown"].read_text()
    assert "| controller | record |" in md and "J13" in md and "lqr" in md
    table = _read_csv(paths["csv"])
    assert len(table) == len(parallel_rows)
    assert list(table[0]) == list(ROW_FIELDS)
    for cells, row in zip(table, parallel_rows):
        for k in ROW_FIELDS:
            assert _same(cells[k], row[k]), (k, cells[k], row[k])


def test_cli_serial_equals_parallel(parallel_rows, tmp_path, capsys):
    """The CLI in one process: same episodes, bit-identical criteria; files and JSON written."""
    out, js = tmp_path / "cli", tmp_path / "rows.json"
    args = _parse(["--controllers", ",".join(CONTROLLERS), "--records", ",".join(RECORDS), "--perturbations",
                   "nominal,-25%MCK", "--duration", "2", "--tail", "0", "--workers", "1", "-o", str(out), "--json", str(js),
                   "--no-progress"])  # fmt: skip
    assert args.func(args) == 0
    printed = capsys.readouterr().out
    assert "| lqr | elcentro |" in printed and str(out / "compare.csv") in printed
    payload = json.loads(js.read_text())
    assert payload["divergences"] == {"uncontrolled": 0, "lqr": 0}
    assert len(payload["rows"]) == len(parallel_rows)
    for a, b in zip(payload["rows"], parallel_rows):
        assert [a[k] for k in CRITERIA] == [b[k] for k in CRITERIA]
    assert (out / "compare.png").is_file() and (out / "compare.md").is_file()


def test_divergence_is_reported_not_raised(tmp_path):
    """El Centro × 100 drives the uncontrolled roof past the divergence limit (the building's 12 m height)."""
    rows = run_suite(["uncontrolled", "lqr"], records=("elcentro",), scales=(100.0,), perturbations=("nominal",),
                     duration=6.0, workers=1, progress=False, disturbance=False, tail=0.0,
                     force_ratio=None)  # fmt: skip  (unlimited: LQR must stay bounded against 32 g)
    unc, lqr = rows
    assert unc["status"] == "numerical" and unc["diverged"] is True
    assert all(unc[k] is None for k in CRITERIA)  # a failed run is classified, never scored
    assert 0 < unc["diverged_at_s"] < 6.0 and 1 <= unc["diverged_storey"] <= 4 and "divergence limit" in unc["reason"]
    # LQR stays bounded but far beyond the linear model's drift limit: classified, not scored.
    assert lqr["status"] == "structural" and lqr["diverged"] is False and lqr["reference_status"] == "numerical"
    assert all(lqr[k] is None for k in CRITERIA)
    assert lqr["peak_drift_ratio"] > 0
    assert divergence_counts(rows) == {"uncontrolled": 1, "lqr": 0}
    # Only the reference diverged, LQR within the drift limit: its criteria are undefined, flagged.
    mild = run_suite(["lqr"], records=("elcentro",), scales=(100.0,), perturbations=("nominal",), duration=6.0,
                     workers=1, progress=False, disturbance=False, tail=0.0, force_ratio=None,
                     criteria=FailureCriteria(drift_ratio_limit=10.0))  # fmt: skip
    assert mild[0]["status"] == "reference diverged" and all(mild[0][k] is None for k in CRITERIA)
    paths = write_outputs(rows, tmp_path)
    table = _read_csv(paths["csv"])
    assert table[0]["J1"] == "" and table[1]["J1"] == ""
    assert "numerical at" in paths["markdown"].read_text()
