"""The paper job's realism section: capacity-limited, lagged, delayed and noisy DOBC+TSMC runs, classified."""

import pickle
import re

import numpy as np
import pytest
from matplotlib.figure import Figure

from dobc_mj.evaluation.failures import FailureCriteria
from dobc_mj.evaluation.metrics import chattering_fraction, force_increment_rms
from dobc_mj.jobs.realism import RealismConfig, realism_section, realism_tasks
from dobc_mj.model.devices import ActuatorSpec

SHORT = dict(duration=4.0)  # a short El Centro: the strong motion starts at ~1 s
CONFIG = RealismConfig(capacities=(0.10,), impairments=("none", "lag", "noise"), tail=4.0)


@pytest.fixture(scope="module")
def section():
    tasks = realism_tasks(CONFIG, **SHORT)
    results = [pickle.loads(pickle.dumps(t)).run() for t in tasks]  # tasks travel to worker processes
    rows, md, fig = realism_section(CONFIG, [pickle.loads(pickle.dumps(r)) for r in reversed(results)])
    return tasks, results, rows, md, fig


def test_figure_fits_its_canvas(section, figure_fits):
    fig = section[4]
    figure_fits(fig, "realism")
    assert "PGA" in fig.get_suptitle()


def test_grid_follows_the_config(section):
    tasks, _, rows, _, _ = section
    cells = [(r["capacity_ratio"], r["impairment"]) for r in rows]
    assert cells == [(None, "none"), (None, "lag"), (None, "noise"), (0.10, "none")]  # impairments at ideal only
    assert tasks[0].impairment == "noise"  # the slow (Python-loop) run first
    assert tasks[-1].impairment is None  # and the uncontrolled reference


def test_capacity_limited_run_never_exceeds_capacity_and_is_classified(section):
    _, results, rows, _, _ = section
    out = next(r for r in results if r["capacity"] == 0.10)
    cap = 0.10 * out["weight"]  # per storey: storeys 3, 4 weigh half of storeys 1, 2
    assert np.all(out["peak_U"] <= cap * (1 + 1e-12))
    assert np.allclose(out["peak_U"], cap, rtol=1e-9)  # the law saturates every storey at its own capacity
    row = next(r for r in rows if r["capacity_ratio"] == 0.10)
    assert row["status"] == "controller request" and row["failure_at_s"] > 0 and "beyond capacity" in row["reason"]
    assert row["attenuation_peak_d4_percent"] is None and row["peak_U_N"] is None  # never scored
    ideal = next(r for r in rows if (r["capacity_ratio"], r["impairment"]) == (None, "none"))
    assert ideal["status"] == "ok" and ideal["attenuation_peak_d4_percent"] > 50
    assert ideal["peak_U_over_weight"] > 1.0  # the paper's law: more than storey 1's weight


def test_per_storey_capacity_in_the_mjcf():
    from dobc_mj.model.structure import paper_building
    from dobc_mj.physics.mjcf import building_xml

    b = paper_building()
    cap = tuple(0.05 * np.diag(b.M) * 9.80665)
    xml = building_xml(b, devices=ActuatorSpec(capacity=cap, time_constant=0.02))
    ranges = re.findall(r'name="u_\d" joint="x_\d" ctrlrange="[^"]+" forcerange="-([^ ]+) ', xml)
    assert np.allclose([float(x) for x in ranges], cap, rtol=1e-15) and cap[2] == cap[0] / 2
    with pytest.raises(ValueError, match="ActuatorSpec.capacity has 3 values"):
        building_xml(b, devices=ActuatorSpec(capacity=cap[:3]))
    with pytest.raises(ValueError, match="ActuatorSpec.capacity"):
        ActuatorSpec(capacity=(1.0, -2.0))


def test_markdown_never_prints_a_number_for_a_failed_cell(section):
    _, _, rows, md, _ = section
    table = [line for line in md.splitlines() if line.startswith("| ") and "---" not in line]
    header = [c.strip() for c in table[0].strip("|").split("|")]
    failed = [r for r in rows if r["status"] != "ok"]
    assert failed
    for r in failed:
        line = next(x for x in table if x.startswith(f"| {r['capacity']} |"))
        cell = [c.strip() for c in line.strip("|").split("|")][header.index(r["impairment"])]
        assert re.fullmatch(r"\*\*[a-z ]+\*\*( at \d+\.\d\d s)?", cell), cell
    ok = next(x for x in table if x.startswith("| ideal"))
    assert "d4 −" in ok and "HF" in ok


def _noisy_run(seed: int) -> dict:
    cfg = RealismConfig(capacities=(), impairments=("none", "noise"), tail=0.0, seed=seed)
    return next(t for t in realism_tasks(cfg, duration=1.0) if t.impairment == "noise").run()


def test_noise_is_deterministic_per_seed():
    run = {seed: _noisy_run(seed) for seed in (3, 4)}
    again = _noisy_run(3)
    assert np.array_equal(again["U1"], run[3]["U1"]) and np.array_equal(again["d4"], run[3]["d4"])
    assert not np.array_equal(run[3]["U1"], run[4]["U1"])


def test_noise_shows_in_the_verdicts(section):
    _, _, rows, md, fig = section
    noisy = next(r for r in rows if r["impairment"] == "noise")
    ideal = next(r for r in rows if (r["capacity_ratio"], r["impairment"]) == (None, "none"))
    if noisy["status"] == "ok":
        assert noisy["force_increment_vs_ideal"] > 3 and noisy["chattering_fraction"] > ideal["chattering_fraction"]
    assert "### Verdicts re-evaluated" in md and "*Chattering-free*" in md
    assert isinstance(fig, Figure) and len(fig.axes) >= 4


@pytest.mark.parametrize("field, value, match", [
    ("capacities", (0.1, -0.05), "RealismConfig.capacities"),
    ("capacities", "0.1", "RealismConfig.capacities"),
    ("capacities", (0.1, 0.1), "RealismConfig.capacities has repeated"),
    ("impairments", ("none", "wind"), "RealismConfig.impairments: unknown 'wind'"),
    ("impairments", ("lag",), "must include 'none'"),
    ("time_constant", 0.0, "RealismConfig.time_constant"),
    ("delay", float("nan"), "RealismConfig.delay"),
    ("noise_disp", -1e-3, "RealismConfig.noise_disp"),
    ("seed", -1, "RealismConfig.seed"),
    ("seed", 1.5, "RealismConfig.seed"),
    ("impaired_at", (0.5,), "RealismConfig.impaired_at"),
    ("tail", 1.0, "RealismConfig.tail"),
    ("criteria", {"drift_ratio_limit": 0.02}, "RealismConfig.criteria"),
    ("chattering_limit", 1.5, "RealismConfig.chattering_limit"),
])  # fmt: skip
def test_bad_config_fields_are_clear_errors(field, value, match):
    with pytest.raises(ValueError, match=re.escape(match) if "'" not in match else match):
        RealismConfig(**{field: value})


def test_bad_episode_settings_fail_before_any_simulation():
    with pytest.raises(ValueError, match=r"RealismConfig.delay = 0.0025 s must be a whole multiple"):
        realism_tasks(RealismConfig(delay=0.0025), timestep=2e-3, control_period=2e-3)
    with pytest.raises(ValueError, match="Nyquist"):
        realism_tasks(RealismConfig(chattering_cutoff_hz=120.0), timestep=1e-3, control_period=5e-3)
    with pytest.raises(ValueError, match="no-such-record"):
        realism_tasks(RealismConfig(), record="no-such-record")
    RealismConfig(criteria=FailureCriteria(settle_window=1.0), tail=2.0)  # two windows: accepted


def test_chattering_and_force_increment_closed_forms():
    dt = 1e-3
    t = np.arange(2000) * dt
    low, high = np.sin(2 * np.pi * 2 * t), 0.5 * np.sin(2 * np.pi * 100 * t)  # whole periods: no leakage
    U = np.column_stack([low, low + high])
    assert chattering_fraction(U, dt, 50.0) == pytest.approx(0.25 / (1 + 0.25), rel=1e-9)
    assert chattering_fraction(np.ones((10, 2)), dt, 50.0) == 0.0
    step = np.column_stack([np.arange(5.0), 2 * np.arange(5.0)])
    assert np.allclose(force_increment_rms(step), [1.0, 2.0])
