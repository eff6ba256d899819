"""Nothing lost, nothing silent: every bad input is one clear line (exit 2) found before any simulation,
outputs are complete or absent, and a failed run is reported, never scored.

One test (or one parameter) per finding of the hostile-input catalogue; the property tests that throw random
bytes and option values at the readers and the sub-commands are in ``test_errors_property.py``.
"""

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from dobc_mj.atomic import INCOMPLETE, MANIFEST, atomic_folder, check_output_file, check_output_folder, write_text
from dobc_mj.cli import main
from dobc_mj.model.ground_motion import load_record
from dobc_mj.model.structure import Structure, paper_building
from dobc_mj.physics.mjcf import building_xml
from dobc_mj.physics.simulation import ShearFrameSim

ROOT = os.geteuid() == 0
OLD = b"an earlier output that must survive\n"


def run(argv, capsys):
    """(exit status, stdout, stderr) of ``dobc-mj argv``, in this process."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code, err, *words):
    """Exit 2, and stderr's last line is ``dobc-mj CMD: error: ...`` naming ``words``; no traceback."""
    assert code == 2, err
    assert "Traceback" not in err
    line = err.strip().splitlines()[-1]
    assert line.startswith("dobc-mj ") and ": error: " in line, err
    for w in words:
        assert w in line, (w, line)


@pytest.fixture
def existing(tmp_path):
    """A file with known content where an output is going to be asked for."""

    def make(name):
        p = tmp_path / name
        p.write_bytes(OLD)
        return p

    return make


@pytest.fixture(scope="module")
def short_run():
    """A 0.2 s uncontrolled run of the paper's building (a SimResult for the replay writer)."""
    sim = ShearFrameSim(paper_building())
    return sim.run_record(load_record("elcentro").truncated(0.2))


# ---------------------------------------------------------------------------------------------- data loss
def test_bad_exaggeration_leaves_an_existing_replay_untouched(existing, capsys):
    old = existing("old.rrd")
    code, _, err = run(["replay", "--duration", "0.05", "--exaggeration", "nan", "-o", old], capsys)
    assert_one_line_error(code, err, "--exaggeration")
    assert old.read_bytes() == OLD


@pytest.mark.parametrize("option", [{"exaggeration": math.nan}, {"series_rate": -1.0}, {"view_rate": 0.0}])
def test_save_run_checks_options_before_touching_the_file(short_run, existing, option):
    from dobc_mj.viz.replay import save_run

    old = existing("old.rrd")
    with pytest.raises(ValueError, match=next(iter(option))):
        save_run(old, short_run, **option)
    assert old.read_bytes() == OLD
    assert sorted(p.name for p in old.parent.iterdir()) == ["old.rrd"]  # no temporary file left either


def test_save_run_replaces_a_file_only_when_complete(short_run, existing):
    from rerun.chunk import RrdReader

    from dobc_mj.viz.replay import save_run

    old = existing("old.rrd")
    save_run(old, short_run)
    assert old.read_bytes() != OLD and any(True for _ in RrdReader(old).stream().to_chunks())
    assert sorted(p.name for p in old.parent.iterdir()) == ["old.rrd"]


def test_series_rate_is_bounded(short_run, tmp_path, capsys):
    code, _, err = run(["replay", "--duration", "0.05", "--series-rate", "1e9", "-o", tmp_path / "r.rrd"], capsys)
    assert_one_line_error(code, err, "--series-rate", "1000 Hz")
    assert not (tmp_path / "r.rrd").exists()
    from dobc_mj.viz.replay import save_run

    # The library caps the ticks at the samples (memory bounded by the run): this finishes at once.
    save_run(tmp_path / "fast.rrd", short_run, series_rate=1e9, view_rate=1e12)
    assert (tmp_path / "fast.rrd").stat().st_size > 1000


def test_paper_recordings_file_is_refused_before_simulating(existing, tmp_path, capsys):
    rec = existing("recordings")
    code, out, err = run(["paper", "--duration", "0.05", "--no-sweep", "-o", tmp_path / "out", "--recordings", rec],
                         capsys)  # fmt: skip
    assert_one_line_error(code, err, "--recordings", "is a file")
    assert out == "" and not (tmp_path / "out").exists() and rec.read_bytes() == OLD  # refused before the work


def test_run_paper_checks_its_folders_first(existing, tmp_path):
    from dobc_mj.jobs.paper import PaperConfig, run_paper

    with pytest.raises(ValueError, match="recordings folder"):
        run_paper(PaperConfig(duration=0.05, sweep=()), tmp_path / "out", recordings=existing("rec"))
    with pytest.raises(ValueError, match="paper output folder"):
        run_paper(PaperConfig(duration=0.05, sweep=()), existing("out"), recordings=None)
    with pytest.raises(ValueError, match="duration"):
        PaperConfig(duration=0)


def test_paper_failing_replays_never_lose_the_results(tmp_path):
    """A replay that cannot be written (a folder in the way of the .rrd) is recorded after the results."""
    from dobc_mj.jobs.paper import PaperConfig, run_paper

    rec = tmp_path / "rec"
    (rec / "paper_nominal.rrd").mkdir(parents=True)
    out = tmp_path / "out"
    config = PaperConfig(duration=0.05, sweep=(), factors=(), readings=("MCK",))  # the nominal case only
    summary = run_paper(config, out, recordings=rec, progress=False)
    assert "is a folder" in summary["failed_extras"]["replays"] and summary["claims"]
    assert json.loads((out / "summary.json").read_text())["failed_extras"] == summary["failed_extras"]
    assert "could not be written" in (out / "report.md").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "rec"]


@pytest.mark.parametrize("target", ["file", "json-folder"])
def test_compare_outputs_are_checked_before_the_episodes(target, existing, tmp_path, capsys):
    argv = ["compare", "--controllers", "lqr", "--records", "elcentro", "--duration", "0.05", "--workers", "1",
            "--no-progress"]  # fmt: skip
    if target == "file":
        blocker = existing("compare-out")
        argv += ["-o", blocker]
    else:
        blocker = tmp_path / "rows.json"
        blocker.mkdir()
        argv += ["-o", tmp_path / "out", "--json", blocker]
    code, out, err = run(argv, capsys)
    assert_one_line_error(code, err, "-o/--output" if target == "file" else "--json")
    assert out == ""  # refused before the episodes (the table comes after them)
    assert not (tmp_path / "out").exists()


def test_compare_results_are_written_before_the_figure(tmp_path):
    """write_outputs: a figure that fails leaves the tables in place and says so."""
    from dobc_mj.evaluation.compare import run_suite, write_outputs

    rows = run_suite(["uncontrolled"], ("elcentro",), (1.0,), ("nominal",), duration=0.05, workers=1, progress=False)

    def broken_figure(rows, path):
        raise OSError("no space left for the figure")

    with pytest.raises(RuntimeError, match="compare.md"):
        write_outputs(rows, tmp_path / "c", figure=broken_figure)
    assert (tmp_path / "c" / "compare.csv").read_text().startswith("controller,")
    assert not (tmp_path / "c" / "compare.png").exists()


# ---------------------------------------------------------------------------------------------- atomic folders
def test_interrupted_folder_leaves_the_old_run(tmp_path):
    out = tmp_path / "paper"
    out.mkdir()
    (out / "summary.json").write_bytes(OLD)
    with pytest.raises(KeyboardInterrupt):
        with atomic_folder(out) as tmp:
            (tmp / "fig1.png").write_bytes(b"new figure")
            raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == ["paper"]  # no partial sibling left
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"] and (out / "summary.json").read_bytes() == OLD


def test_interrupted_new_folder_leaves_nothing(tmp_path):
    with pytest.raises(ValueError):
        with atomic_folder(tmp_path / "a" / "b" / "out") as tmp:
            (tmp / "x").write_text("x")
            raise ValueError("stop")
    assert list(tmp_path.iterdir()) == []  # not even the parents created for it


def test_a_new_run_replaces_the_previous_one_and_nothing_else(tmp_path):
    out = tmp_path / "out"
    with atomic_folder(out) as tmp:
        for name in ("summary.json", "fig_old.png"):
            (tmp / name).write_text("run 1")
    (out / "notes.txt").write_text("the user's own file")
    with atomic_folder(out) as tmp:
        (tmp / "summary.json").write_text("run 2")
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([MANIFEST, "notes.txt", "summary.json"])  # fig_old.png of run 1 removed
    assert (out / "summary.json").read_text() == "run 2" and INCOMPLETE not in names
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_write_text_is_all_or_nothing(existing):
    old = existing("x.json")
    with pytest.raises(KeyboardInterrupt):
        from dobc_mj.atomic import atomic_path

        with atomic_path(old) as tmp:
            tmp.write_text("half")
            raise KeyboardInterrupt
    assert old.read_bytes() == OLD and sorted(p.name for p in old.parent.iterdir()) == ["x.json"]
    write_text(old, "new")
    assert old.read_text() == "new"


def test_paper_after_an_error_leaves_no_empty_folder(tmp_path, capsys):
    code, _, err = run(["paper", "--duration", "0", "-o", tmp_path / "new" / "paper"], capsys)
    assert_one_line_error(code, err, "--duration")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_ctrl_c_exits_130_with_one_line_and_keeps_the_old_output(tmp_path):
    out = tmp_path / "paper"
    out.mkdir()
    (out / "summary.json").write_bytes(OLD)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "dobc_mj.cli", "paper", "--no-replays", "-o", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            cwd=os.path.dirname(os.path.dirname(__file__)))  # fmt: skip
    try:
        assert proc.stdout.readline().startswith("dobc-mj paper: writing into")  # loaded, now simulating
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "dobc-mj paper: interrupted"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["paper"]
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"] and (out / "summary.json").read_bytes() == OLD


# ---------------------------------------------------------------------------------------------- silent acceptance
@pytest.mark.parametrize("spike", [1e9, 1e300])
def test_uncontrolled_run_reports_mujoco_rejecting_a_huge_sample(spike):
    sim = ShearFrameSim(paper_building())
    a = np.zeros(1001)
    a[400] = spike
    res = sim.run(a)
    assert res.diverged and "ground acceleration" in res.divergence.reason
    assert res.divergence.time == pytest.approx(0.4, abs=2e-3) and res.t.size <= 402
    assert np.all(np.isfinite(res.d))
    ok = sim.run(np.zeros(1001))  # the next run on the same simulation is clean again
    assert not ok.diverged and ok.t.size == 1001


def test_validate_all_zero_record_is_zero_error(tmp_path, capsys):
    rec = tmp_path / "zero.txt"
    rec.write_text("# all zero; time in s, acceleration in g\n" + "".join(f"{0.02 * k:.2f} 0\n" for k in range(26)))
    js = tmp_path / "v.json"
    code, out, err = run(["validate", "--record", rec, "--json", js], capsys)
    assert code == 0, err
    assert "nan" not in out.lower() and "FAILED" not in err
    v = json.loads(js.read_text())
    assert v["max_rel_rms_error"] == 0.0 and all(s["rel_rms_error"] == 0.0 for s in v["storeys"])


@pytest.mark.parametrize("argv, word", [
    (["validate", "--duration", "0"], "--duration"),
    (["paper", "--duration", "0", "--no-replays"], "--duration"),
    (["compare", "--duration", "0"], "--duration"),
    (["replay", "--duration", "0"], "--duration"),
    (["replay", "--controller", "", "--duration", "0.05"], "controller ''"),
    (["replay", "--controller", "  ", "--duration", "0.05"], "controller ''"),
    (["compare", "--force-limit", "-1", "--duration", "0.05"], "--force-limit"),
    (["compare", "--force-limit", "nan", "--duration", "0.05"], "--force-limit"),
    (["paper", "--force-limit", "0", "--duration", "0.05"], "--force-limit"),
    (["paper", "--timestep", "0", "--duration", "0.05"], "--timestep"),
    (["paper", "--control-period", "0.0015", "--duration", "0.05"], "--control-period"),
    (["compare", "--control-period", "-0.001", "--duration", "0.05"], "--control-period"),
    (["compare", "--timestep", "1e-9", "--duration", "10", "--records", "elcentro"], "physics steps"),
    (["compare", "--workers", "0", "--duration", "0.05"], "--workers"),
    (["compare", "--scales", "nan", "--duration", "0.05"], "--scales"),
    (["compare", "--controllers", "lqr,nope", "--duration", "0.05"], "nope"),
    (["paper", "--xi0", "1,2", "--duration", "0.05"], "--xi0"),
    (["paper", "--xi0", "1,nan,1,1", "--duration", "0.05"], "--xi0"),
    (["replay", "--exaggeration", "0", "--duration", "0.05"], "--exaggeration"),
    (["replay", "--series-rate", "inf", "--duration", "0.05"], "--series-rate"),
    (["design-observer", "--margin", "nan"], "--margin"),
    (["design-observer", "--solver", "NOSUCH"], "NOSUCH"),
    (["design-observer", "--theta", "-8,10,8,6"], "positive"),
    (["design-observer", "--theta=-8,10,8,6"], "positive"),
    (["validate", "--record", "", "--duration", "1"], "--record"),
])  # fmt: skip
def test_bad_option_is_one_line_before_any_simulation(argv, word, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(argv, capsys)
    assert_one_line_error(code, err, word)
    assert out == ""  # refused up front: every command prints its results (or "writing into") after the checks
    assert list(tmp_path.iterdir()) == []  # and nothing written


def test_negative_perturbation_parses_as_a_value(capsys, tmp_path):
    """``--perturbations -25%MCK`` is a value (argparse would call it an unknown option)."""
    code, out, err = run(["compare", "--perturbations", "-25%MCK", "--controllers", "uncontrolled", "--records", "elcentro",
                          "--duration", "0.05", "--workers", "1", "--no-progress", "-o", tmp_path / "c"], capsys)
    assert code == 0, err
    assert "-25% MCK" in out


# ---------------------------------------------------------------------------------------------- the env
def test_env_refuses_actions_of_the_wrong_shape_or_type():
    from dobc_mj.envs.shear_frame_v0 import ShearFrameEnv

    env = ShearFrameEnv(duration=0.1)
    env.reset()
    with pytest.raises(ValueError, match=r"action must have shape \(4,\).*\(2, 2\)"):
        env.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="action must be 4 numbers"):
        env.step(np.array(["a", "b", "c", "d"]))
    with pytest.raises(ValueError, match="action must be 4 numbers"):
        env.step([None, 0, 0, 0])
    env.step(np.zeros(4, dtype=np.float32))  # the right shape and a number type still works


@pytest.mark.parametrize("options, word", [
    ({"scale": "abc"}, "scale"), ({"duration": "x"}, "duration"), ({"perturbation": [1, 2]}, "perturbation"),
    ({"record": 123}, "record"), ({"d0": "x"}, "d0"), ({"tail": None}, "tail"), (["record"], "reset options"),
    ({"xi0": [1, 2], "disturbance": True}, "xi0"), ({"nope": 1}, "nope"),
])  # fmt: skip
def test_failed_reset_names_the_option_and_ends_the_episode(options, word):
    from dobc_mj.envs.shear_frame_v0 import ShearFrameEnv

    env = ShearFrameEnv(duration=0.1)
    env.reset()
    env.step(np.zeros(4))
    with pytest.raises((TypeError, ValueError), match=word):
        env.reset(options=options)
    with pytest.raises(RuntimeError, match=r"call reset\(\)"):
        env.step(np.zeros(4))  # the old episode does not continue
    env.reset()
    env.step(np.zeros(4))


@pytest.mark.parametrize("value", [math.nan, math.inf, 0.0, -1.0, "big"])
def test_env_render_magnification_must_be_finite_and_positive(value):
    from dobc_mj.envs.shear_frame_v0 import ShearFrameEnv

    with pytest.raises(ValueError, match="render_magnification"):
        ShearFrameEnv(duration=0.1, render_magnification=value)


# ---------------------------------------------------------------------------------------------- output paths
def _output_cases(tmp_path):
    folder = tmp_path / "a-folder"
    folder.mkdir()
    file = tmp_path / "a-file"
    file.write_bytes(OLD)
    return folder, file


@pytest.mark.parametrize("command", [
    ["validate", "--duration", "0.05", "--json", "{folder}"],
    ["validate", "--duration", "0.05", "--json", "{file}/x.json"],
    ["records", "--json", "{folder}"],
    ["paper", "--duration", "0.05", "--no-replays", "--json", "{folder}"],
    ["paper", "--duration", "0.05", "--no-replays", "-o", "{file}"],
    ["paper", "--duration", "0.05", "--no-replays", "-o", "{file}/sub"],
    ["design-observer", "--json", "{folder}"],
    ["design-observer", "--json", "{file}/x.json"],
    ["compare", "--duration", "0.05", "-o", "{file}"],
    ["compare", "--duration", "0.05", "--json", "{folder}"],
    ["replay", "--duration", "0.05", "-o", "{file}/x.rrd"],
    ["replay", "--duration", "0.05", "-o", "{folder}.rrd"],
])  # fmt: skip
def test_output_path_mistakes_are_one_line(command, tmp_path, capsys):
    folder, file = _output_cases(tmp_path)
    if "{folder}.rrd" in command:
        (tmp_path / "a-folder.rrd").mkdir()
    argv = [a.format(folder=folder, file=file) for a in command]
    code, _, err = run(argv, capsys)
    assert_one_line_error(code, err)
    assert file.read_bytes() == OLD and list(folder.iterdir()) == []


@pytest.mark.skipif(ROOT, reason="root may write anywhere: a permission cannot be denied to it")
def test_unwritable_and_unreadable_paths_are_one_line(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    secret = tmp_path / "secret.txt"
    secret.write_text("# time in s, acceleration in g\n0 0\n0.02 0.1\n0.04 0\n")
    secret.chmod(0)
    try:
        code, _, err = run(["validate", "--duration", "0.05", "--json", locked / "v.json"], capsys)
        assert_one_line_error(code, err, "not writable")
        code, _, err = run(["validate", "--record", secret], capsys)
        assert_one_line_error(code, err, "secret.txt")
    finally:
        locked.chmod(0o700)
        secret.chmod(0o600)


def test_check_output_helpers(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(ValueError, match="--json .* is a folder"):
        check_output_file(tmp_path, "--json")
    with pytest.raises(ValueError, match="is a file, not a folder"):
        check_output_file(tmp_path / "f" / "x.json", "--json")
    with pytest.raises(ValueError, match="must end in .rrd"):
        check_output_file(tmp_path / "x.txt", "-o", suffix=".rrd")
    with pytest.raises(ValueError, match="is a file; expected a folder"):
        check_output_folder(tmp_path / "f", "-o")
    assert check_output_folder(tmp_path / "new" / "deeper", "-o") == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()  # a check creates nothing


# ---------------------------------------------------------------------------------------------- API errors
@pytest.mark.parametrize("call, error, word", [
    (lambda: load_record(123), TypeError, "name_or_path"),
    (lambda: load_record(None), TypeError, "name_or_path"),
    (lambda: paper_building().perturbed(0.1, None), ValueError, "which"),
    (lambda: paper_building().perturbed(None), ValueError, "factor"),
    (lambda: paper_building().perturbed(math.nan), ValueError, "factor"),
    (lambda: Structure([["a"]], [[1.0]], [[1.0]]), ValueError, "M must be a square matrix of numbers"),
    (lambda: Structure([[1.0]], [["a"]], [[1.0]]), ValueError, "C must be a square matrix of numbers"),
    (lambda: Structure(np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0))), ValueError, "at least one storey"),
    (lambda: Structure([[1.0]], [[1.0]], [[1.0]], heights=["x"]), ValueError, "heights"),
    (lambda: building_xml(paper_building(), force_limit=[1, 2]), ValueError, "force_limit"),
    (lambda: building_xml(paper_building(), force_limit="big"), ValueError, "force_limit"),
])  # fmt: skip
def test_api_errors_name_the_argument(call, error, word):
    with pytest.raises(error, match=word):
        call()


@pytest.mark.parametrize("name", ['evil --> <x a="b"> & \x00 --', "a-", '"', "<!--"])
def test_structure_and_model_names_are_escaped_in_the_mjcf(name):
    s = dataclasses.replace(paper_building(), name=name)
    xml = building_xml(s, model_name=name + " model")
    ET.fromstring(xml)  # well-formed
    model = mujoco.MjModel.from_xml_string(xml)
    assert model.nu == 5 and mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, 1) == "u_1"


def test_force_limit_of_one_value_per_storey_still_works():
    xml = building_xml(paper_building(), force_limit=[1e6, 2e6, 3e6, 4e6])
    model = mujoco.MjModel.from_xml_string(xml)
    assert model.actuator_forcerange[model.actuator("u_4").id].tolist() == [-4e6, 4e6]


# ---------------------------------------------------------------------------------------------- small ones
def test_paper_help_has_no_doubled_percent(capsys):
    code, out, _ = run(["paper", "--help"], capsys)
    assert code == 0 and "%%" not in out and "-25 %" in out


def test_design_observer_exit_codes(tmp_path, capsys):
    code, _, err = run(["design-observer", "--theta", "8,10"], capsys)
    assert_one_line_error(code, err, "Theta")  # a bad argument: 2, not the 1 of a failing certificate


def test_debug_shows_the_traceback(capsys):
    with pytest.raises(ValueError, match="--duration"):
        main(["--debug", "validate", "--duration", "0"])
    with pytest.raises(ValueError, match="--duration"):
        main(["validate", "--duration", "0", "--debug"])


def test_debug_in_a_subprocess_prints_the_traceback():
    """``dobc-mj --debug``: the exception leaves main() and Python prints its traceback (status 1)."""
    cwd = os.path.dirname(os.path.dirname(__file__))
    debug = subprocess.run([sys.executable, "-m", "dobc_mj.cli", "--debug", "validate", "--duration", "-1"],
                           capture_output=True, text=True, cwd=cwd)  # fmt: skip
    assert debug.returncode == 1 and "Traceback" in debug.stderr and "ValueError: --duration" in debug.stderr


def test_argparse_errors_exit_2(capsys):
    code, _, err = run(["compare", "--duration", "abc"], capsys)
    assert code == 2 and "invalid float value" in err and "Traceback" not in err
    code, _, err = run(["no-such-command"], capsys)
    assert code == 2 and "invalid choice" in err
