"""Rooms with one-way doors: the control side never imports MuJoCo; only the simulation layer touches MjData."""

import ast
import pathlib
import subprocess
import sys

import pytest

import dobc_mj

PKG = pathlib.Path(dobc_mj.__file__).parent
CONTROL_SIDE = ["control", "tsmc", "observer", "observer_design", "baselines", "disturbance", "structure",
                "metrics", "controllers", "reference", "systems", "ground_motion"]


@pytest.mark.parametrize("module", CONTROL_SIDE)
def test_control_side_does_not_import_mujoco(module):
    code = f"import sys, dobc_mj.{module}; sys.exit(1 if any(m.split('.')[0] == 'mujoco' for m in sys.modules) else 0)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0, f"dobc_mj.{module} pulls in mujoco"


def test_only_the_simulation_layer_and_env_touch_mjdata():
    allowed = {"simulation.py", "fast.py"}
    for path in PKG.glob("*.py"):
        if path.name in allowed:
            continue
        tree = ast.parse(path.read_text())
        names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)} | {
            a.attr for a in ast.walk(tree) if isinstance(a, ast.Attribute)}
        assert "MjData" not in names and "mj_step" not in names, f"{path.name} touches MjData"
