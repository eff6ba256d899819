"""``dobc-mj validate --study``: integrators × steps against the exact / independent solutions (a short variant)."""

import json

import pytest

from dobc_mj.cli import main
from dobc_mj.physics.validate import _step_for


def test_study_cli_short(tmp_path, capsys):
    out = tmp_path / "study"
    rc = main(["validate", "--study", "--duration", "1.5", "--frames", "linear,bouc-wen", "--integrators", "Euler,RK4",
               "--steps", "1,2,5", "--opensees", "no", "-o", str(out)])  # fmt: skip
    assert rc == 0
    table = (out / "validation_study.md").read_text()
    assert "| MuJoCo RK4 |" in table and "### bouc-wen frame" in table
    assert (out / "validation_study.png").stat().st_size > 10_000
    study = json.loads((out / "validation_study.json").read_text())
    lin = study["frames"]["linear"]["engines"]
    rk4, euler = lin["MuJoCo RK4"], lin["MuJoCo Euler"]
    assert rk4["order"][0] == pytest.approx(4.0, abs=0.3)  # 1 → 2 ms on the smooth linear frame
    assert euler["order"][0] == pytest.approx(1.0, abs=0.2)  # semi-implicit Euler: first order
    assert rk4["error"][0] < 1e-7 and all(c > 0 for c in rk4["cost_per_step_s"])
    assert rk4["step_for"]["0.0001"] == {"timestep_s": 0.005, "bound": ">="}
    bw = study["frames"]["bouc-wen"]["engines"]["MuJoCo RK4"]
    assert bw["error"][0] < 1e-4  # 1 ms RK4 vs the independent ODE
    assert "not included: not requested" in study["opensees"]


def test_study_rejects_bad_options(capsys):
    assert main(["validate", "--study", "--frames", "tower"]) == 2
    assert "--frames: unknown tower" in capsys.readouterr().err
    assert main(["validate", "--study", "--steps", "1,x"]) == 2
    assert "--steps must be comma-separated" in capsys.readouterr().err


def test_step_needed_for_a_target():
    h = [1e-3, 2e-3, 4e-3]
    assert _step_for(h, [1e-6, 1e-5, 1e-4], 1e-5) == (pytest.approx(2e-3), "=")
    assert _step_for(h, [1e-9, 1e-8, 1e-7], 1e-6) == (4e-3, ">=")
    assert _step_for(h, [1e-3, 1e-2, 1e-1], 1e-6) == (None, None)
