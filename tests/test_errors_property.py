"""Property tests: random bytes at the record readers, random option values at every sub-command.

Whatever comes in, the outcome is a result or a clear error: a reader raises ``ValueError`` (never another
exception); a command exits 0, 1 or 2 without a traceback, an exit 2 ends with one ``... error: ...`` line,
a JSON output holds no NaN, and a file or folder that existed before an error is exactly as it was.
Runs are tiny (0.05 s of record) and the examples few, so this stays fast.
"""

import contextlib
import json
import os
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dobc_mj.cli import main
from dobc_mj.model.ground_motion import GroundMotion, load_record

SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
                derandomize=True)  # fmt: skip
OLD = b"a file that was here before\n"

# ---------------------------------------------------------------------------------------------- readers
_number = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6)).map(repr)
_token = st.one_of(_number, st.sampled_from(["g", "m/s^2", "cm/s^2", "#", ",", "NPTS=", "DT=", "SEC", "nan", "1e300",
                                             "\t", "\ufeff", "-", "1,2"]))  # fmt: skip
_text_line = st.lists(_token, max_size=5).map(" ".join)
_header = st.sampled_from(["", "# time in s, acceleration in g\n", "# acceleration in m/s^2; time in s\n",
                           "PEER STRONG MOTION DATABASE\nrecord\nACCELERATION TIME SERIES IN UNITS OF G\n"
                           "NPTS=    4, DT=   .0100 SEC\n"])  # fmt: skip
_text_file = st.tuples(_header, st.lists(_text_line, max_size=30)).map(lambda x: (x[0] + "\n".join(x[1])).encode())


@settings(max_examples=60, **SETTINGS)
@given(data=st.one_of(st.binary(max_size=600), _text_file), suffix=st.sampled_from([".txt", ".AT2", ".csv", ""]))
def test_readers_give_a_record_or_a_value_error(tmp_path_factory, data, suffix):
    path = tmp_path_factory.mktemp("rec") / f"record{suffix}"
    path.write_bytes(data)
    try:
        motion = load_record(path)
    except ValueError as exc:
        assert str(exc).strip(), "an empty error message"
        return
    assert isinstance(motion, GroundMotion)
    assert np.all(np.isfinite(motion.acceleration)) and np.all(np.diff(motion.t) > 0)


# ---------------------------------------------------------------------------------------------- sub-commands
_HOSTILE = ["0", "-1", "nan", "inf", "-inf", "abc", "", " ", "1,2", "1e300", "-8,10,8,6", "%", "1e-9"]
_BAD_ONLY = ["0", "-1", "nan", "inf", "abc", "", "1,2", "-1e-3"]  # invalid for every numeric option used below
_NUMBER = _HOSTILE + ["0.05", "0.001", "0.002", "1e6", "2.5"]
#: Output targets: {file} and {folder} exist before the run (and must survive an error); the others do not.
_FILE_OUT = ["{file}", "{folder}", "{file}/x.json", "new/out.json", "out.json"]
_FOLDER_OUT = ["{file}", "{folder}", "{file}/sub", "new/sub"]
_RRD_OUT = ["{file}", "{folder}", "{file}/x.rrd", "new/x.rrd", "x.txt", "{rrd}"]

#: Per command: options always given (tiny runs; a drawn option given again wins), and the options drawn, each
#: with its candidate values.
COMMANDS = {
    "validate": (["--duration", "0.05"], {
        "--record": ["elcentro", "{file}", "{folder}", "", "nope"], "--timestep": _NUMBER, "--duration": _NUMBER,
        "--json": _FILE_OUT}),
    "records": ([], {"--json": _FILE_OUT}),
    "paper": (["--duration", "0.05", "--no-replays", "--no-sweep"], {
        "--timestep": _BAD_ONLY, "--control-period": _BAD_ONLY, "--force-limit": _BAD_ONLY, "--xi0": _BAD_ONLY,
        "--duration": _BAD_ONLY, "--record": ["{file}", "{folder}", "", "nope"], "-o": ["{file}", "{file}/sub"],
        "--json": ["{folder}", "{file}/x.json"]}),
    "design-observer": ([], {
        "--theta": _NUMBER + ["8,10,8,6", "8,x"], "--margin": _NUMBER, "--interpretation": ["sym", "bogus"],
        "--solver": ["CLARABEL", "NOSUCH", ""], "--json": _FILE_OUT}),
    "compare": (["--duration", "0.05", "--workers", "1", "--no-progress", "--records", "elcentro", "--controllers",
                 "uncontrolled", "--perturbations", "nominal"], {
        "--controllers": ["uncontrolled", "lqr", "", "bogus", "lqr,bogus"], "--records": ["elcentro", "{file}", ""],
        "--scales": _NUMBER, "--perturbations": ["nominal", "-25%MCK", "+10%KC", "bogus", "", "-200%M"],
        "--duration": _NUMBER, "--timestep": _NUMBER, "--control-period": _NUMBER, "--force-limit": _NUMBER,
        "--workers": ["0", "-3", "x"], "-o": _FOLDER_OUT, "--json": _FILE_OUT}),
    "replay": (["--duration", "0.05"], {
        "--controller": ["uncontrolled", "lqr", "", " ", "bogus"], "--duration": _NUMBER, "--exaggeration": _NUMBER,
        "--series-rate": _NUMBER, "--record": ["elcentro", "{file}", ""], "-o": _RRD_OUT}),
}
#: Commands whose drawn options must include at least one bad value (their successful run is too slow here and
#: is tested elsewhere: tests/test_paper.py).
ALWAYS_BAD = {"paper"}


def _argv(draw, command):
    fixed, options = COMMANDS[command]
    names = sorted(options)
    chosen = draw(st.lists(st.sampled_from(names), unique=True, min_size=1 if command in ALWAYS_BAD else 0,
                           max_size=4))  # fmt: skip
    argv = [command, *fixed]
    for name in chosen:
        argv += [name, draw(st.sampled_from(options[name]))]
    return argv


@contextlib.contextmanager
def _in(folder):
    old = os.getcwd()
    os.chdir(folder)
    try:
        yield
    finally:
        os.chdir(old)


def _snapshot(root):
    return {p: p.read_bytes() if p.is_file() else None for p in sorted(root.rglob("*"))}


def _no_nan(text: str) -> None:
    def refuse(token):
        raise AssertionError(f"{token} in a JSON output")

    json.loads(text, parse_constant=refuse)


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_random_options_give_a_result_or_one_clear_line(command, tmp_path_factory, capsys):
    examples = {"paper": 12, "design-observer": 6, "compare": 6}.get(command, 10)

    @settings(max_examples=examples, **SETTINGS)
    @given(data=st.data())
    def check(data):
        argv = _argv(data.draw, command)
        root = tmp_path_factory.mktemp(command)
        (root / "existing.txt").write_bytes(OLD)
        (root / "existing-folder").mkdir()
        (root / "existing-folder" / "keep.txt").write_bytes(OLD)
        (root / "existing.rrd").write_bytes(OLD)
        fields = {"file": "existing.txt", "folder": "existing-folder", "rrd": "existing.rrd"}
        argv = [a.format(**fields) for a in argv]
        before = _snapshot(root)
        with _in(root):
            code = main(argv)
        out, err = capsys.readouterr()
        assert code in (0, 1, 2), (argv, code, err)
        assert "Traceback" not in err, (argv, err)
        if code == 2:
            last = err.strip().splitlines()[-1]
            assert last.startswith("dobc-mj") and "error:" in last, (argv, err)
            assert _snapshot(root) == before, (argv, "an error changed a file or left one behind")
            return
        outputs = {argv[i + 1] for i, a in enumerate(argv[:-1]) if a in ("--json", "-o")}
        for p, content in before.items():  # what existed and was not an output is untouched
            if not any(str(p.relative_to(root)).startswith(o) for o in outputs if o):
                assert p.exists() and (content is None or p.read_bytes() == content), (argv, p)
        for p in root.rglob("*.json"):
            if not p.name.startswith("."):
                _no_nan(p.read_text())
        assert "nan" not in re.findall(r"[a-z]+", out.lower()), (argv, "NaN printed", out)

    check()


def test_the_strategy_reaches_every_option():
    """Every drawn option is one the sub-command knows (a typo here would only ever test argparse)."""
    from dobc_mj.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for command, (fixed, options) in COMMANDS.items():
        known = {s for a in sub.choices[command]._actions for s in a.option_strings}
        assert set(options) <= known and {a for a in fixed if a.startswith("-")} <= known, command
    assert set(COMMANDS) <= set(sub.choices)
