"""``dobc-mj train``: a CI-sized training run, exported, and scored through compare (needs the 'rl' extra)."""

import importlib.util
import json

import numpy as np
import pytest

from dobc_mj.cli import main
from dobc_mj.control.policy import load_policy
from dobc_mj.jobs.train import TrainConfig, require_rl

HAS_RL = importlib.util.find_spec("stable_baselines3") is not None


def test_config_rejects_a_leaky_split():
    with pytest.raises(ValueError, match="also training records"):
        TrainConfig(train_records=("elcentro",), eval_records=("elcentro", "kobe"))
    with pytest.raises(ValueError, match="algorithm"):
        TrainConfig(algorithm="dqn")


@pytest.mark.skipif(HAS_RL, reason="checks the message shown when the 'rl' extra is absent")
def test_missing_extra_is_a_clear_error(capsys):
    with pytest.raises(RuntimeError, match=r"pip install '\.\[rl\]'"):
        require_rl()
    assert main(["train", "--steps", "10"]) == 2
    assert "pip install '.[rl]'" in capsys.readouterr().err


@pytest.mark.rl
@pytest.mark.skipif(not HAS_RL, reason="the optional 'rl' extra (stable-baselines3) is not installed: "
                    "pip install '.[rl]'")
def test_smoke_training_is_scored_through_compare(tmp_path):
    out = tmp_path / "run"
    code = main(["train", "--algorithm", "ppo", "--steps", "256", "--synthetic", "3", "--window", "0.5",
                 "--eval-records", "elcentro", "--eval-duration", "1.0", "--workers", "1", "-o", str(out)])  # fmt: skip
    assert code == 0
    summary = json.loads((out / "train.json").read_text())
    assert summary["training"]["steps"] >= 256 and summary["training"]["seed"] == 0
    pol = load_policy(out / "policy.npz")
    assert pol.training["algorithm"] == "ppo" and pol.spec["control_period"] == 0.005
    rows = summary["evaluation"]
    names = {r["controller"] for r in rows}
    assert names == {"lqr", f"policy:{out / 'policy.npz'}"}
    assert len(rows) == 2 * 3 and all(r["status"] in ("ok", "diverged") for r in rows)  # 3 plants
    lqr = [r for r in rows if r["controller"] == "lqr" and r["status"] == "ok"]
    assert lqr and all(0 < r["J1"] < 1 for r in lqr)
    for f in ("learning_curve.png", "learning_curve.csv", "evaluation.md", "policy.npz", "model.zip"):
        assert (out / f).stat().st_size > 0
    assert np.all(np.isfinite(pol.act(np.zeros(8))))
