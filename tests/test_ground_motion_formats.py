"""Ground-motion files as the databases write them: real-layout fixtures of every format, content detection,
the bad-input catalogue (one test per row: file, line and problem named), the plausibility bound, and the
record options reaching the CLI and the env."""

from __future__ import annotations

import gzip
import math
import pathlib
import re
import shutil

import numpy as np
import pytest

from dobc_mj.model import readers
from dobc_mj.model.ground_motion import FORMATS, G, load_record, read_at2, read_record

DATA = pathlib.Path(__file__).parent / "data" / "ground_motions"
N, DT = 400, 0.01


def signal_g(k):
    """The documented content of every fixture (tests/data/ground_motions/make_fixtures.py), in g."""
    t = np.asarray(k) * DT
    return 0.25 * np.sin(2 * np.pi * 2.5 * t) * np.exp(-t / 1.5) + 0.004 * t


EXPECTED = signal_g(np.arange(N)) * G  # m/s^2

# file -> (detected format, (rtol, atol m/s^2) from the printed precision, offset removed?)
FIXTURES = {
    "nga_west2.AT2": ("at2", (5.1e-7, 0), False),  # E15.7: 7 significant digits
    "nga_west1.at2": ("at2", (5.1e-6, 0), False),  # E12.6
    "cosmos.V2c": ("cosmos", (0, 5.1e-8), False),  # F10.5 cm/s^2
    "knet.EW": ("knet", (0, 0.51 * 3920 / 6182761 * 0.01), True),  # half a count
    "esm.ASC": ("esm", (5.1e-7, 0), False),  # %.6E
    "table.csv": ("csv", (0, 5.1e-10), False),  # 9 decimals of m/s^2
    "bom_crlf.txt": ("text", (5.1e-10, 0), False),  # %.9E
}


@pytest.mark.parametrize("file", list(FIXTURES))
def test_real_layout_fixture_reads_to_its_documented_content(file):
    fmt, (rtol, atol), demeaned = FIXTURES[file]
    path = DATA / file
    lines = readers.read_lines(path)[1]
    assert readers.detect_format(lines, path.suffix).name == fmt
    m = load_record(path)
    assert (m.npts, m.t[0]) == (N, 0.0) and m.dt == pytest.approx(DT, rel=1e-12)
    expected = EXPECTED - EXPECTED.mean() if demeaned else EXPECTED
    np.testing.assert_allclose(m.acceleration, expected, rtol=rtol, atol=atol + 1e-15)
    assert f"file: {path}" in m.provenance
    forced = read_record(path, format=fmt)
    np.testing.assert_array_equal(forced.acceleration, m.acceleration)


def test_nga_west2_line_4_has_the_trailing_comma_and_crlf():
    raw = (DATA / "nga_west2.AT2").read_bytes()
    assert raw.split(b"\r\n")[3] == b"NPTS=    400, DT=   .0100 SEC,"
    assert b"   .3888876E-01" in raw and raw.count(b"\r\n") == 4 + N // 5
    assert read_at2(DATA / "nga_west2.AT2").source_units == "g"


def test_provenance_keeps_station_component_event(tmp_path):
    assert "TEST STATION, 090" in load_record(DATA / "nga_west2.AT2").provenance
    knet = load_record(DATA / "knet.EW").provenance
    assert "Station Code TST001" in knet and "Dir. E-W" in knet and "mean of the record removed" in knet
    older = (DATA / "knet.EW").read_text().replace("Lon.  ", "Long. ").replace("Max Acc. (gal) ", "Max. Acc. (gal)")
    older = older.replace("Dir.              E-W", "Dir.              4")  # KiK-net: channel 4 (surface N-S)
    kik = tmp_path / "TCGH130007210339.NS2"
    kik.write_text(older)
    np.testing.assert_array_equal(load_record(kik).acceleration, load_record(DATA / "knet.EW").acceleration)
    esm = load_record(DATA / "esm.ASC").provenance
    assert "STATION_CODE: TST" in esm and "STREAM: HGE" in esm and "EVENT_ID: EMSC-20000101_0000001" in esm
    assert "Statn No: 02-    0  Code:NP-9999" in load_record(DATA / "cosmos.V2c").provenance


def test_at2_content_under_a_txt_name_is_detected(tmp_path):
    p = tmp_path / "download.txt"
    shutil.copy(DATA / "nga_west2.AT2", p)
    np.testing.assert_array_equal(load_record(p).acceleration, load_record(DATA / "nga_west2.AT2").acceleration)
    q = tmp_path / "noext"
    shutil.copy(DATA / "esm.ASC", q)
    assert "ESM" in load_record(q).provenance


# -------------------------------------------------------------------- the bad-input catalogue
AT2 = "T\nE, 01/01/2000, S, 090\nACCELERATION TIME SERIES IN UNITS OF G\nNPTS=      3, DT=   .0100 SEC,\n"
ESM_HEAD = (DATA / "esm.ASC").read_text().splitlines()[:64]


def esm(ndata=3, values=(".1", ".2", ".3"), units="cm/s^2"):
    head = [ln if not ln.startswith("NDATA:") else f"NDATA: {ndata}" for ln in ESM_HEAD]
    head = [ln if not ln.startswith("UNITS:") else f"UNITS: {units}" for ln in head]
    return "\n".join(head + list(values)) + "\n"


CATALOGUE = [
    # (id, file name, content (str or bytes), line, fragment of the error)
    ("empty", "r.txt", "", 1, "no data (the file is empty)"),
    ("header only", "r.txt", "# time in s, acceleration in g\n# nothing else\n", 3, "has only comments"),
    ("nan", "r.txt", "# acceleration in g\n0 0.1\n0.01 nan\n", 3, "not a finite number"),
    ("inf", "r.txt", "# acceleration in g\n0 0.1\n0.01 -inf\n", 3, "not a finite number"),
    ("text in a number", "r.txt", "# acceleration in g\n0 0.1\n0.01 0.2x\n", 3, "'0.2x' is not a number"),
    ("wrong column count", "r.txt", "# acceleration in g\n0 0.1\n0.01 0.2 0.3\n", 3, "expected 2 columns"),
    ("three columns first", "r.txt", "# acceleration in g\n0 0.1 5\n", 2, "expected 1 or 2 columns"),
    ("non-increasing time", "r.txt", "# acceleration in g\n0 0.1\n0.01 0.2\n0.01 0.3\n", 4, "does not increase"),
    ("non-uniform dt", "r.txt", "# acceleration in g\n0 0\n0.01 0\n0.02 0\n0.04 0\n0.05 0\n", 5,
     "non-uniform time step: sample 3"),
    ("AT2 NPTS too many values", "r.AT2", AT2 + "  .1  .2  .3  .4\n", 5, "more values than NPTS = 3"),
    ("AT2 NPTS too few values", "r.AT2", AT2 + "  .1  .2\n", 5,
     "the file ends after 2 values but line 4 says NPTS = 3"),
    ("ESM NDATA too few", "r.ASC", esm(ndata=4), 67, "ends after 3 values but line 30 says NDATA = 4"),
    ("ESM NDATA too many", "r.ASC", esm(ndata=2), 67, "more values than NDATA = 2"),
    ("unknown unit", "r.txt", "# acceleration in furlongs/fortnight^2\n0 0\n0.1 0\n", 1, "unknown acceleration unit"),
    ("ESM unknown unit", "r.ASC", esm(units="mm/s^2"), 33, "unknown acceleration unit 'mm/s^2'"),
    ("no unit", "r.txt", "0 0.1\n0.01 0.2\n", 1, "no acceleration unit"),
    ("one column, no dt", "r.txt", "# acceleration in g\n0.1\n0.2\n", 2, "one column of data: pass dt="),
    ("UTF-16", "r.txt", "# acceleration in g\n0 0\n0.1 0\n".encode("utf-16"), 1, "UTF-16 text: unsupported encoding"),
    ("UTF-16 without BOM", "r.txt", "# acceleration in g\n0 0\n".encode("utf-16-le"), 1, "UTF-16 text"),
    ("gzip", "r.AT2", gzip.compress(AT2.encode()), 1, "gzip-compressed file: unsupported compression"),
    ("binary", "r.txt", b"\x00\x01\x02\x03", 1, "binary data"),
    ("latin-1 bytes", "r.txt", "# acceleration in g \xb5\n".encode("latin-1"), 1, "not UTF-8 text"),
    ("1e300 g sample", "r.txt", "# acceleration in g\n0 0.1\n0.01 1e300\n0.02 0\n", 3, "sample 1 is 1e+300 g"),
    ("1e9 m/s^2 sample", "r.AT2", AT2.replace("OF G", "OF M/S/S") + " .1 .2\n 1.0E+09\n", 6,
     "sample 2 is 1e+09 m/s^2"),
    ("K-NET scale factor", "r.EW", (DATA / "knet.EW").read_text().replace("3920(gal)/6182761", "3920/6182761"), 14,
     "scale factor '3920/6182761'"),
    ("K-NET truncated", "r.EW", "\n".join((DATA / "knet.EW").read_text().splitlines()[:-20]) + "\n", 12,
     "the header says 4 s but the data hold 240 samples"),
    ("COSMOS dt unknown", "r.V2c", (DATA / "cosmos.V2c").read_text().replace("     0.010000", "  -999.000000"), 31,
     "real-header value 34 (sampling interval, s) is -999.0"),
    ("COSMOS pts mismatch", "r.V2c", (DATA / "cosmos.V2c").read_text().replace("     400 acceleration",
     "     401 acceleration"), 96, "the data block ends after 400 values but line 46 says the number of pts = 401"),
    ("CSV bad header", "r.csv", "time (s),velocity (m/s)\n0,1\n", 1, "expected a header row"),
    ("CSV time in ms", "r.csv", "time (ms),acceleration (g)\n0,1\n", 1, "time unit 'ms'"),
]  # fmt: skip


@pytest.mark.parametrize("name, content, line, fragment", [c[1:] for c in CATALOGUE], ids=[c[0] for c in CATALOGUE])
def test_bad_input_names_file_line_and_problem(tmp_path, name, content, line, fragment):
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(ValueError) as exc:
        load_record(path)
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}, line {line}:"), msg
    assert fragment in msg, msg


def test_directory_and_missing_file(tmp_path):
    with pytest.raises(ValueError, match=re.escape(f"{tmp_path}: is a directory, not a record file")):
        load_record(tmp_path)
    with pytest.raises(ValueError, match="not a shipped record.*no such file"):
        load_record(tmp_path / "missing.AT2")
    with pytest.raises(ValueError, match="no such file"):
        read_at2(tmp_path / "missing.AT2")
    with pytest.raises(TypeError, match="name_or_path must be a shipped name.*int 123"):
        load_record(123)


@pytest.mark.parametrize(
    "id, text, expected_g",
    [
        ("BOM before # header", "\ufeff# time in s, acceleration in g\n0 0.1\n0.01 0.2\n", [0.1, 0.2]),
        ("CRLF", "# time in s, acceleration in g\r\n0 0.1\r\n0.01 0.2\r\n", [0.1, 0.2]),
        ("Fortran D exponents", "# acceleration in g\n0 1.0D-01\n0.01 2.0d-01\n", [0.1, 0.2]),
        ("unit with spaces", "# acceleration in m / s^2\n0 0.980665\n0.01 1.96133\n", [0.1, 0.2]),
        ("unit Gal", "# acceleration in Gal\n0 98.0665\n0.01 196.133\n", [0.1, 0.2]),
        ("semicolons", "# acceleration in g\n0;0.1\n0.01;0.2\n", [0.1, 0.2]),
    ],
)
def test_accepted_variants(tmp_path, id, text, expected_g):
    path = tmp_path / "r.txt"
    path.write_bytes(text.encode("utf-8"))
    np.testing.assert_allclose(load_record(path).acceleration / G, expected_g, rtol=1e-12)


def test_plausibility_bound_is_documented_and_overridable(tmp_path):
    assert readers.MAX_ABS_ACCELERATION == 20 * G
    path = tmp_path / "big.txt"
    path.write_text("# acceleration in g\n0 0\n0.01 25\n0.02 0\n")
    with pytest.raises(ValueError, match="sample 1 is 25 g .* above the plausibility bound 20 g"):
        load_record(path)
    assert load_record(path, max_abs=30 * G).pga_g == pytest.approx(25)
    assert load_record(path, max_abs=None).pga_g == pytest.approx(25)
    assert load_record(f"{path}?max_accel=30").pga_g == pytest.approx(25)
    with pytest.raises(ValueError, match="max_abs must be a positive bound"):
        load_record(path, max_abs=math.nan)


def test_a_file_is_read_once(tmp_path, monkeypatch):
    path = tmp_path / "one.txt"
    path.write_text("\n".join(str(x % 7) for x in range(2000)) + "\n")
    calls = []
    real = pathlib.Path.read_bytes

    def counting(self):
        calls.append(self)
        return real(self)

    monkeypatch.setattr(pathlib.Path, "read_bytes", counting)
    m = load_record(path, units="m/s^2", dt=0.01)
    assert m.npts == 2000 and calls == [path]


def test_unknown_format_and_forced_format(tmp_path):
    with pytest.raises(ValueError, match="unknown record format 'sac'; expected one of at2, cosmos"):
        read_record(DATA / "esm.ASC", format="sac")
    with pytest.raises(ValueError, match=r"esm.ASC, line 1: an AT2 file has|esm.ASC, line 3: expected 'ACCELERATION"):
        read_record(DATA / "esm.ASC", format="at2")
    assert set(FORMATS) >= {"at2", "cosmos", "knet", "esm", "csv", "text"}


def test_query_options_and_their_errors(tmp_path):
    path = tmp_path / "one.txt"
    path.write_text("0.1\n0.2\n0.3\n")
    m = load_record(f"{path}?dt=0.02&units=g")
    np.testing.assert_allclose(m.t, [0, 0.02, 0.04])
    with pytest.raises(ValueError, match="'speed=3' is not one of dt="):
        load_record(f"{path}?speed=3")
    s = load_record(f"{path}?dt=0.02&units=g&scale_to=pga=0.6g")
    assert s.pga_g == pytest.approx(0.6, rel=1e-12)


# -------------------------------------------------------------------- every format through the CLI and the env
@pytest.mark.parametrize("file", list(FIXTURES))
def test_cli_validate_reads_every_format(file, capsys):
    from dobc_mj.cli import main

    assert main(["validate", "--record", str(DATA / file), "--duration", "1"]) == 0
    assert "MuJoCo warnings: 0" in capsys.readouterr().out


def test_cli_record_options(tmp_path, capsys):
    from dobc_mj.cli import main, split_records

    path = tmp_path / "one.txt"
    path.write_text("\n".join(f"{0.1 * math.sin(k / 5):.6f}" for k in range(300)) + "\n")
    assert main(["validate", "--record", str(path), "--duration", "1"]) == 2
    assert "no acceleration unit" in capsys.readouterr().err
    assert main(["validate", "--record", str(path), "--units", "g", "--duration", "1"]) == 2
    assert "pass dt=" in capsys.readouterr().err
    assert main(["validate", "--record", str(path), "--units", "g", "--dt", "0.01", "--duration", "1"]) == 0
    capsys.readouterr()
    assert main(["validate", "--record", str(DATA / "esm.ASC"), "--format", "at2"]) == 2
    assert "esm.ASC, line" in capsys.readouterr().err
    assert main(["records", "--measures", f"{DATA / 'nga_west2.AT2'},kt:seed=2,pga=0.2g,duration=5",
                 "--scale-to", "sa:T1=0.4g"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert out.count("0.4000") >= 2  # Sa(T1) of both records hits the target
    assert split_records("kt:seed=1,pga=0.3g,elcentro,x.AT2") == ["kt:seed=1,pga=0.3g", "elcentro", "x.AT2"]


def test_env_reset_accepts_a_file_of_every_format_and_a_scale_target():
    import gymnasium

    import dobc_mj.envs  # noqa: F401  (registers the env)

    env = gymnasium.make("dobc_mj/ShearFrame-v0", duration=0.2)
    try:
        for file in FIXTURES:
            obs, info = env.reset(options={"record": str(DATA / file)})
            assert np.all(np.isfinite(obs)) and info["record"] == pathlib.Path(file).stem
        env.reset(options={"record": "kt:seed=4,pga=0.2g,duration=2", "scale_to": "sa:T1=0.3g"})
        u = env.unwrapped
        T1 = float(u.structure.modal().periods.max())
        m = load_record("kt:seed=4,pga=0.2g,duration=2").scaled_to("sa:T1=0.3g", T1=T1)
        assert u.record_name == m.name
    finally:
        env.close()


# -------------------------------------------------------------------- random bytes: a clear error or a record
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_SEEDS = [(DATA / f).read_bytes()[:600] for f in FIXTURES] + [b"", b"# acceleration in g\n0 0.1\n0.01 0.2\n"]


@settings(max_examples=60, deadline=None, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.sampled_from(_SEEDS), cut=st.integers(0, 600), junk=st.binary(max_size=40),
       suffix=st.sampled_from([".txt", ".AT2", ".V2c", ".EW", ".ASC", ".csv", ""]))  # fmt: skip
def test_random_bytes_give_a_clear_error_or_a_record(tmp_path, seed, cut, junk, suffix):
    path = tmp_path / f"r{suffix}"
    path.write_bytes(seed[:cut] + junk + seed[cut:])
    try:
        m = load_record(path, units="g", dt=0.01) if suffix == ".txt" else load_record(path)
    except ValueError as exc:
        assert str(exc).startswith(str(path)) and "\n" not in str(exc), str(exc)
    else:
        assert np.all(np.isfinite(m.acceleration)) and m.npts >= 2


def test_env_draws_a_new_stochastic_motion_every_reset_from_its_seed():
    import gymnasium

    import dobc_mj.envs  # noqa: F401

    def names(seed):
        env = gymnasium.make("dobc_mj/ShearFrame-v0", record="kt:pga=0.2g,duration=2", duration=0.1)
        try:
            env.reset(seed=seed)
            return [env.unwrapped.record_name] + [env.reset()[1]["record"] for _ in range(2)]
        finally:
            env.close()

    first = names(5)
    assert len(set(first)) == 3 and all(n.startswith("kt-pga0.2g-duration2-seed") for n in first)
    assert names(5) == first and names(6) != first


def test_a_registered_format_is_detected_and_read(tmp_path):
    from dobc_mj.model import ground_motion
    from dobc_mj.model.motion import GroundMotion

    def parse(label, lines, *, units=None, dt=None, name=None, max_abs=None):
        values = [float(x) for x in lines[1].split()]
        return GroundMotion.from_dt(values, float(lines[0].split()[1]), name=name or "mine", provenance=label)

    fmt = readers.RecordFormat("mine", "a test format", (".mine",), lambda lines: lines[:1] == ["MINE 0.5"] or
                               bool(lines) and lines[0].startswith("MINE "), parse)  # fmt: skip
    readers.register_format(fmt, before="csv")
    try:
        path = tmp_path / "r.dat"
        path.write_text("MINE 0.5\n1 2 3\n")
        assert "mine" in ground_motion.FORMATS and list(FORMATS).index("mine") < list(FORMATS).index("csv")
        np.testing.assert_array_equal(load_record(path).t, [0, 0.5, 1.0])
    finally:
        del readers.FORMATS["mine"]
