"""Ground motions: shipped records, readers (round trips and every bad-input case), operations, integration."""

from __future__ import annotations

import dataclasses
import importlib.resources
import itertools
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dobc_mj.model.ground_motion import (
    DT_RTOL,
    G,
    RECORDS,
    UNITS,
    GroundMotion,
    list_records,
    load_record,
    read_at2,
    read_one_column,
    read_two_column,
    record_path,
)

RECORD_DIR = importlib.resources.files("dobc_mj.model") / "records"
FAST = settings(max_examples=40, deadline=None, database=None)


@pytest.fixture(scope="module")
def new_file(tmp_path_factory):
    """new_file(text, suffix) -> path of a fresh file holding ``text`` (module-scoped: usable in @given)."""
    root = tmp_path_factory.mktemp("gm")
    counter = itertools.count()

    def make(text: str, suffix: str = ".txt"):
        p = root / f"rec{next(counter)}{suffix}"
        p.write_text(text)
        return p

    return make


def raises_at(path, line: int, *fragments: str):
    """Context manager: ValueError whose message names ``path``, ``line <line>`` and each fragment."""
    return pytest.raises(
        ValueError, match=re.escape(str(path)) + f".*line {line}\\b" + "".join(".*" + re.escape(f) for f in fragments)
    )


def _half_ulp(printed: str) -> float:
    """Half a unit of the last printed decimal of ``printed``."""
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    return 0.5 * 10.0**-decimals


# -------------------------------------------------------------------- shipped records
@pytest.mark.parametrize("name", list(RECORDS))
def test_shipped_record_matches_header_and_file(name):
    file = RECORD_DIR / RECORDS[name]
    header = file.read_text().splitlines()[0]
    assert header.startswith("# ")
    m = load_record(name)
    assert m.name == name and m.source_units == "g"
    assert m.provenance.splitlines()[0] == header[2:]  # header kept verbatim in provenance
    printed_dt = re.search(r"dt=([0-9.]+) s", header).group(1)
    assert abs(m.dt - float(printed_dt)) <= _half_ulp(printed_dt)
    # independent parse of the same file
    raw = np.loadtxt(str(file), comments="#")
    assert m.npts == raw.shape[0]
    assert m.t[0] == 0 and m.duration == raw[-1, 0]
    np.testing.assert_array_equal(m.acceleration, raw[:, 1] * G)
    assert m.pga_g == pytest.approx(np.max(np.abs(raw[:, 1])), rel=1e-14)
    k = int(np.argmax(np.abs(raw[:, 1])))
    assert m.t_pga == m.t[k] and abs(m.t_pga - raw[k, 0]) <= 0.5 * m.dt
    np.testing.assert_allclose(np.diff(m.t), m.dt, rtol=1e-9)


def test_elcentro_is_the_default_and_matches_its_header():
    m = load_record()
    header = (RECORD_DIR / RECORDS["elcentro"]).read_text().splitlines()[0]
    npts, t_end = re.search(r"(\d+) points, 0 to ([0-9.]+) s", header).groups()
    pga, t_pga = re.search(r"PGA (-?[0-9.]+) g at ([0-9.]+) s", header).groups()
    assert m.name == "elcentro"
    assert m.npts == int(npts) == 1560
    assert m.dt == pytest.approx(0.02, rel=1e-12)
    assert m.duration == pytest.approx(float(t_end), abs=1e-12)
    assert abs(m.pga_g - abs(float(pga))) <= _half_ulp(pga)
    assert m.t_pga == pytest.approx(float(t_pga), abs=1e-12)
    assert np.sign(m.at(m.t_pga)) == np.sign(float(pga))
    assert "regularised" not in m.provenance  # an exactly uniform file is not touched


@pytest.mark.parametrize("name", ["kobe", "northridge"])
def test_slightly_non_uniform_records_are_regularised_not_resampled(name):
    m = load_record(name)
    raw = np.loadtxt(str(RECORD_DIR / RECORDS[name]), comments="#")
    assert np.ptp(np.diff(raw[:, 0])) > 1e-6  # the file really is non-uniform
    np.testing.assert_array_equal(m.acceleration, raw[:, 1] * G)  # values untouched
    assert abs(m.t - raw[:, 0]).max() < 0.5 * m.dt
    assert "regularised" in m.provenance


def test_list_records():
    rows = list_records()
    assert [r["name"] for r in rows] == list(RECORDS)
    for r in rows:
        m = load_record(r["name"])
        assert (r["npts"], r["dt"], r["duration"], r["pga_g"], r["t_pga"]) == (
            m.npts, m.dt, m.duration, m.pga_g, m.t_pga
        )
        assert r["source"] and r["source"] in (RECORD_DIR / r["file"]).read_text().splitlines()[0]
        assert r["units"] == "g"
    assert rows[0]["pga_g"] == pytest.approx(0.3188, abs=5e-5)


def test_load_record_names_and_errors(new_file):
    assert load_record("Elcentro_1940_NS".lower()) is load_record("elcentro")
    assert str(record_path("kobe")).endswith("kobe_1995_jma_ns.txt")
    with pytest.raises(ValueError, match="unknown record 'nowhere'.*elcentro"):
        load_record("nowhere")
    with pytest.raises(ValueError, match="header declares acceleration in g.*units='cm/s\\^2'"):
        load_record("elcentro", units="cm/s^2")
    assert load_record("elcentro", units="g").pga == load_record("elcentro").pga
    with pytest.raises(ValueError, match="dt=0.01 s was passed.*0.02"):
        load_record("elcentro", dt=0.01)
    # a path: one column with dt, two columns with a consistent dt
    one = new_file("# acceleration in cm/s^2\n1\n2\n3\n")
    m = load_record(one, dt=0.5)
    np.testing.assert_array_equal(m.t, [0, 0.5, 1.0])
    np.testing.assert_array_equal(m.acceleration, [0.01, 0.02, 0.03])
    with raises_at(one, 2, "pass dt="):
        load_record(one)
    two = new_file("0 1\n0.5 2\n")
    assert load_record(two, units="g", dt=0.5).acceleration[1] == 2 * G


# -------------------------------------------------------------------- round trips (hypothesis)
values_st = st.floats(-15, 15, allow_nan=False, allow_infinity=False)  # within the 20 g plausibility bound
dt_st = st.floats(1e-3, 0.2)
unit_st = st.sampled_from(sorted(UNITS))


@st.composite
def records(draw, min_size=2, max_size=60):
    n = draw(st.integers(min_size, max_size))
    return draw(dt_st), draw(st.lists(values_st, min_size=n, max_size=n))


@FAST
@given(rec=records(), unit=unit_st, in_header=st.booleans(), sep=st.sampled_from([" ", "\t", ", "]))
def test_two_column_round_trip(new_file, rec, unit, in_header, sep):
    dt, vals = rec
    header = f"# test record; time in s, acceleration in {unit}\n" if in_header else "# no unit here\n"
    path = new_file(header + "".join(f"{k * dt!r}{sep}{v!r}\n" for k, v in enumerate(vals)))
    m = read_two_column(path, None if in_header else unit)
    assert m.source_units == unit and m.name == path.stem
    np.testing.assert_array_equal(m.acceleration, np.array(vals) * UNITS[unit])
    np.testing.assert_allclose(m.t, np.arange(len(vals)) * dt, rtol=1e-12, atol=1e-15)
    assert m.dt == pytest.approx(dt, rel=1e-12)


@FAST
@given(rec=records(), unit=unit_st)
def test_one_column_round_trip(new_file, rec, unit):
    dt, vals = rec
    path = new_file("".join(f"{v!r}\n" for v in vals))
    for m in (read_one_column(path, dt, unit), load_record(path, unit, dt)):
        np.testing.assert_array_equal(m.acceleration, np.array(vals) * UNITS[unit])
        np.testing.assert_array_equal(m.t, np.arange(len(vals)) * dt)


@FAST
@given(
    rec=records(),
    unit=st.sampled_from([("G", "g"), ("CM/S/S", "cm/s^2"), ("CM/SEC/SEC", "cm/s^2"), ("M/S/S", "m/s^2")]),
    old_style=st.booleans(),
    peer_format=st.booleans(),
    per_line=st.integers(1, 8),
)
def test_at2_round_trip(new_file, rec, unit, old_style, peer_format, per_line):
    dt, vals = rec
    text_unit, unit = unit
    npts_line = f"{len(vals):7d} {dt!r:>10}    NPTS, DT" if old_style else f"NPTS= {len(vals):6d}, DT= {dt!r} SEC"
    tokens = [f"{v:15.7E}" if peer_format else f" {v!r}" for v in vals]
    body = "\n".join("".join(tokens[i : i + per_line]) for i in range(0, len(tokens), per_line))
    path = new_file(
        "PEER NGA STRONG MOTION DATABASE RECORD\nTEST 01/01/2000, STATION, 090\n"
        f"ACCELERATION TIME SERIES IN UNITS OF {text_unit}\n{npts_line}\n{body}\n",
        ".AT2",
    )
    for m in (read_at2(path), load_record(path)):
        assert m.source_units == unit
        np.testing.assert_array_equal(m.acceleration, np.array([float(t) for t in tokens]) * UNITS[unit])
        np.testing.assert_array_equal(m.t, np.arange(len(vals)) * dt)
        assert "UNITS OF" in m.provenance


# -------------------------------------------------------------------- operations
def _motion(rec) -> GroundMotion:
    dt, vals = rec
    return GroundMotion.from_dt(vals, dt, name="r")


@FAST
@given(rec=records(), factor=st.floats(-5, 5, allow_nan=False), target=st.floats(0, 20))
def test_scaling(rec, factor, target):
    m = _motion(rec)
    s = m.scaled(factor)
    np.testing.assert_array_equal(s.acceleration, m.acceleration * factor)
    assert s.pga == pytest.approx(abs(factor) * m.pga, rel=1e-15)
    if m.pga > 0:
        assert m.scaled_to_pga(target).pga == pytest.approx(target, rel=1e-12)
        assert m.scaled_to_pga(9.81 * 0.4).pga_g == pytest.approx(9.81 * 0.4 / G, rel=1e-12)
    else:
        with pytest.raises(ValueError, match="all-zero"):
            m.scaled_to_pga(target)
    assert s.t is m.t or np.array_equal(s.t, m.t)


@FAST
@given(rec=records(max_size=30), m_ref=st.integers(2, 5), probe=st.lists(st.floats(0, 1), min_size=1, max_size=10))
def test_resample_refinement_keeps_interpolant_and_integral(rec, m_ref, probe):
    g = _motion(rec)
    r = g.resampled(g.dt / m_ref)
    assert r.npts == (g.npts - 1) * m_ref + 1
    assert r.duration == g.duration  # end time kept exactly
    tt = np.array(probe) * g.duration
    scale = max(g.pga, 1e-300)
    np.testing.assert_allclose(r.at(tt), g.at(tt), rtol=0, atol=1e-9 * scale)
    vg, xg = g.integrate(baseline=None)
    vr, xr = r.integrate(baseline=None)
    np.testing.assert_allclose(vr[::m_ref], vg, rtol=0, atol=1e-9 * scale * g.duration)
    np.testing.assert_allclose(xr[::m_ref], xg, rtol=0, atol=1e-9 * scale * g.duration**2)


def test_resample_end_time_and_coarsening():
    m = load_record()
    assert m.resampled(0.01).duration == m.duration
    r = m.resampled(0.015)  # 31.18 is not a multiple of 0.015: ends at 2078*0.015 = 31.17
    assert r.duration == pytest.approx(31.17, abs=1e-12) and "instead of 31.18" in r.provenance
    c = m.resampled(0.04)
    np.testing.assert_array_equal(c.acceleration, m.acceleration[::2])
    with pytest.raises(ValueError, match="longer than the record"):
        m.resampled(40.0)


@FAST
@given(c0=st.floats(-10, 10), c1=st.floats(-3, 3), dt=dt_st, n=st.integers(3, 400))
def test_integrate_linear_acceleration_is_exact(c0, c1, dt, n):
    t = np.arange(n) * dt
    m = GroundMotion(t, c0 + c1 * t)
    v, x = m.integrate(baseline=None)
    v_ref = c0 * t + c1 * t**2 / 2
    x_ref = c0 * t**2 / 2 + c1 * t**3 / 6
    np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-11 * (1 + np.max(np.abs(v_ref))))
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-11 * (1 + np.max(np.abs(x_ref))))
    # a quadratic velocity baseline is exactly such a record: correction removes all of it
    corrected = m.baseline_corrected(2)
    np.testing.assert_allclose(corrected.acceleration, 0, atol=1e-8 * (1 + abs(c0) + abs(c1) * t[-1]))
    v_c, _ = m.integrate("quadratic")
    np.testing.assert_allclose(v_c, 0, atol=1e-8 * (1 + np.max(np.abs(v_ref))))
    if c1 == 0:
        np.testing.assert_allclose(m.baseline_corrected(1).acceleration, 0, atol=1e-10 * (1 + abs(c0)))


@FAST
@given(rec=records(min_size=5), order=st.sampled_from(["linear", "quadratic"]))
def test_baseline_corrected_velocity_is_the_least_squares_residual(rec, order):
    m = _motion(rec)
    p = {"linear": 1, "quadratic": 2}[order]
    c = m.baseline_corrected(p)
    assert "baseline-corrected" in c.provenance
    v_raw, _ = m.integrate(baseline=None)
    v, x = m.integrate(order)
    v2, x2 = c.integrate(baseline=None)  # the same corrected record can drive a simulation
    np.testing.assert_array_equal(v, v2)
    np.testing.assert_array_equal(x, x2)
    tau = (c.t / c.duration)[:, None] ** np.arange(1, p + 1)
    scale = np.linalg.norm(tau) * max(np.linalg.norm(v_raw), 1e-300)
    assert np.all(np.abs(tau.T @ v) <= 1e-9 * scale)
    # correction = derivative of a degree-p polynomial with no constant term, i.e. degree p-1
    diff = m.acceleration - c.acceleration
    fit = np.polyval(np.polyfit(m.t, diff, p - 1), m.t)
    np.testing.assert_allclose(fit, diff, atol=1e-9 * (1 + np.abs(diff).max()))


def test_baseline_removes_an_added_baseline_exactly():
    m = load_record()
    t = m.t
    drifted = GroundMotion(t, m.acceleration + 0.05 + 0.002 * t)  # offset and trend, m/s^2
    offset = GroundMotion(t, m.acceleration + 0.05)
    # the correction is a projection: order 2 removes c0 + c1 t completely, order 1 removes c0
    np.testing.assert_allclose(
        drifted.baseline_corrected(2).acceleration, m.baseline_corrected(2).acceleration, rtol=0, atol=1e-9
    )
    np.testing.assert_allclose(
        offset.baseline_corrected(1).acceleration, m.baseline_corrected(1).acceleration, rtol=0, atol=1e-9
    )
    assert not np.allclose(drifted.baseline_corrected(1).acceleration, m.baseline_corrected(1).acceleration)
    _, x_drift = drifted.integrate(baseline=None)
    _, x_q = drifted.integrate()  # default: quadratic
    _, x_ref = m.integrate()
    assert abs(x_drift[-1]) > 10  # 0.05 t^2/2 + 0.002 t^3/6 ≈ 34 m at 31 s
    np.testing.assert_allclose(x_q, x_ref, rtol=0, atol=1e-7)
    assert np.max(np.abs(x_q)) < 1.0
    with pytest.raises(ValueError, match="baseline must be"):
        m.integrate("cubic")
    with pytest.raises(ValueError, match="baseline order"):
        m.baseline_corrected(0)
    with pytest.raises(ValueError, match="at least 3 samples"):
        GroundMotion.from_dt([0.0, 1.0], 0.1).baseline_corrected(2)


def test_at_is_the_piecewise_linear_interpolant():
    m = GroundMotion.from_dt([1.0, 3.0, -1.0], 0.5)
    assert m.at(0.0) == 1.0 and m.at(0.25) == 2.0 and m.at(0.75) == 1.0 and m.at(1.0) == -1.0
    assert isinstance(m.at(0.1), float)
    np.testing.assert_array_equal(m.at(np.array([[0.5, 1.0000001], [2.0, 0.0]])), [[3.0, 0.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match="before t = 0"):
        m.at([0.1, -1e-9])
    with pytest.raises(ValueError, match="before t = 0"):
        m.at(-0.5)
    kobe = load_record("kobe")  # scalar fast path == vectorised np.interp path
    tt = np.concatenate([np.random.default_rng(3).uniform(0, kobe.duration + 1, 2000), kobe.t[::7], [kobe.duration]])
    np.testing.assert_allclose([kobe.at(float(x)) for x in tt], kobe.at(tt), rtol=0, atol=1e-14)
    with pytest.raises(ValueError, match="NaN"):
        m.at(np.nan)


def test_truncated_and_tail():
    m = load_record()
    tr = m.truncated(10.0)
    assert tr.npts == 501 and tr.duration == pytest.approx(10.0, abs=1e-12)
    np.testing.assert_array_equal(tr.acceleration, m.acceleration[:501])
    assert m.truncated(100.0) is m
    tail = m.with_tail(5.0)
    assert tail.npts == 1560 + 250 and tail.duration == pytest.approx(36.18, abs=1e-9)
    assert np.all(tail.acceleration[1560:] == 0) and tail.pga == m.pga
    np.testing.assert_array_equal(tail.acceleration[:1560], m.acceleration)
    np.testing.assert_allclose(np.diff(tail.t), 0.02, rtol=1e-9)
    assert m.with_tail(0) is m
    with pytest.raises(ValueError, match="fewer than 2 samples"):
        m.truncated(0.01)


def test_groundmotion_is_frozen_and_validated():
    m = GroundMotion.from_dt([0.0, 1.0], 0.1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.name = "x"
    with pytest.raises(ValueError, match="read-only"):
        m.acceleration[0] = 1.0
    with pytest.raises(ValueError, match="acceleration\\[1\\] is not finite"):
        GroundMotion([0, 1], [0, np.inf])
    with pytest.raises(ValueError, match="start at 0"):
        GroundMotion([1, 2], [0, 0])
    with pytest.raises(ValueError, match="t must increase: t\\[2\\]"):
        GroundMotion([0, 1, 1], [0, 0, 0])
    with pytest.raises(ValueError, match="t must be uniform: t\\[1\\]"):
        GroundMotion([0, 1.1, 2], [0, 0, 0])
    with pytest.raises(ValueError, match="shape"):
        GroundMotion([0, 1, 2], [0, 0])
    with pytest.raises(ValueError, match="unknown acceleration unit 'ft/s\\^2'"):
        GroundMotion([0, 1], [0, 0], source_units="ft/s^2")


# -------------------------------------------------------------------- bad input: file and line named
GOOD = "# time in s, acceleration in g\n0.00 0.1\n0.02 0.2\n"


@pytest.mark.parametrize(
    "text, line, fragment",
    [
        ("", 1, "no data"),
        ("# acceleration in g\n\n", 3, "no data"),
        ("# acceleration in g\n0.0 0.1\n", 2, "at least 2 samples"),
        (GOOD + "0.04 nan\n", 4, "not a finite number"),
        (GOOD + "0.04 -inf\n", 4, "not a finite number"),
        (GOOD + "0.04 abc\n", 4, "'abc' is not a number"),
        (GOOD + "0.04 1_0\n", 4, "is not a number"),
        (GOOD + "0.04x 0.1\n", 4, "time '0.04x' is not a number"),
        (GOOD + "0.04 0.1 0.3\n", 4, "expected 2 columns"),
        (GOOD + "0.04\n", 4, "found 1"),
        (GOOD + "0.02 0.3\n", 4, "does not increase"),
        (GOOD + "0.01 0.3\n", 4, "does not increase"),
        (GOOD + "0.04 0.3\n0.07 0.1\n0.09 0.0\n0.11 0.0\n", 5, "non-uniform time step: sample 3"),
        ("# acceleration in g\n0.01 0.1\n0.03 0.2\n", 2, "must start at 0"),
        ("# acceleration in furlongs\n0 0\n0.1 0\n", 1, "unknown acceleration unit 'furlongs'"),
        ("# time in ms, acceleration in g\n0 0\n1 0\n", 1, "time unit 'ms'"),
        ("# no unit\n0 0\n0.1 0\n", 1, "no acceleration unit"),
    ],
)
def test_two_column_bad_input(new_file, text, line, fragment):
    path = new_file(text)
    with raises_at(path, line, fragment):
        read_two_column(path)
    with raises_at(path, line, fragment):
        load_record(path)


def test_drift_beyond_tolerance_is_an_error(new_file):
    # every step within DT_RTOL, but the time column drifts away from any uniform grid
    n = 2001
    h = np.where(np.arange(n - 1) < 1000, 0.02 * (1 - 0.9 * DT_RTOL), 0.02 * (1 + 0.9 * DT_RTOL))
    t = np.concatenate([[0.0], np.cumsum(h)])
    path = new_file("# acceleration in g\n" + "".join(f"{float(x)!r} 0.0\n" for x in t))
    with raises_at(path, 1002, "non-uniform time column: sample 1000"):
        read_two_column(path)


def test_jitter_within_tolerance_is_regularised(new_file):
    rng = np.random.default_rng(0)
    t = np.arange(200) * 0.02
    t[1:-1] += rng.uniform(-1e-5, 1e-5, 198)  # steps within 1e-3 relative, shifts << dt
    a = rng.standard_normal(200)
    path = new_file("# acceleration in m/s^2\n" + "".join(f"{x:.6f} {float(y)!r}\n" for x, y in zip(t, a)))
    m = read_two_column(path)
    np.testing.assert_array_equal(m.acceleration, a)
    np.testing.assert_allclose(m.t, np.arange(200) * 0.02, rtol=1e-12, atol=1e-14)
    assert "regularised" in m.provenance and "largest shift" in m.provenance


def test_units_argument_errors(new_file):
    path = new_file("0 1\n0.1 2\n")
    with pytest.raises(ValueError, match=re.escape(str(path)) + ".*unknown acceleration unit 'mm/s\\^2'"):
        read_two_column(path, "mm/s^2")
    declared = new_file(GOOD)
    with raises_at(declared, 1, "declares acceleration in g", "units='m/s^2'"):
        read_two_column(declared, "m/s^2")
    assert read_two_column(path, "gal").acceleration[1] == pytest.approx(0.02)


def test_one_column_bad_input(new_file):
    path = new_file("# acceleration in g\n0.1\n0.2 0.3\n")
    with raises_at(path, 3, "expected 1 column"):
        read_one_column(path, 0.01)
    path = new_file("0.1\nNaN\n")
    with raises_at(path, 2, "not a finite number"):
        read_one_column(path, 0.01, "g")
    with pytest.raises(ValueError, match="dt must be a positive"):
        read_one_column(path, 0.0, "g")


AT2_HEAD = "TITLE\n01/01/2000, STATION, 090\nACCELERATION TIME SERIES IN UNITS OF G\n"


@pytest.mark.parametrize(
    "text, line, fragment",
    [
        ("", 1, "4 header lines"),
        ("TITLE\nDATE\n", 3, "4 header lines"),
        (AT2_HEAD + "NPTS=     4, DT=   .0100 SEC\n  .1  .2  .3\n", 5, "ends after 3 values but line 4 says NPTS = 4"),
        (AT2_HEAD + "     3    .0100    NPTS, DT\n  .1  .2\n  .3  .4\n", 6, "more values than NPTS = 3"),
        (AT2_HEAD + "NPTS=     2, DT=   .0100 SEC\n  .1  x.2\n", 5, "'x.2' is not a number"),
        (AT2_HEAD + "NPTS=     2, DT=   .0100 SEC\n  .1  NaN\n", 5, "not a finite number"),
        (AT2_HEAD + "NPTS=     2 DX=   .0100 SEC\n  .1  .2\n", 4, "expected 'NPTS= <n>, DT= <dt> SEC'"),
        (AT2_HEAD + "NPTS=   2.5, DT=   .0100 SEC\n  .1  .2\n", 4, "NPTS '2.5' is not an integer"),
        (AT2_HEAD + "NPTS=     2, DT=   -.010 SEC\n  .1  .2\n", 4, "DT > 0"),
        (AT2_HEAD.replace("ACCELERATION", "VELOCITY") + "NPTS= 2, DT= .01 SEC\n.1 .2\n", 3, "expected 'ACCELERATION"),
        (AT2_HEAD.replace("OF G", "OF FURLONGS") + "NPTS= 2, DT= .01 SEC\n.1 .2\n", 3, "unknown acceleration unit"),
    ],
)
def test_at2_bad_input(new_file, text, line, fragment):
    path = new_file(text, ".AT2")
    with raises_at(path, line, fragment):
        read_at2(path)
    with raises_at(path, line, fragment):
        load_record(path)


def test_at2_touching_fields_and_fortran_exponents(new_file):
    body = "NPTS=     5, DT=   .0050 SEC\n  .1000000E-01-.2000000E-01  .3D-01\n-4.0E+00+5.0\n"
    path = new_file(AT2_HEAD.replace("OF G", "OF M/S/S") + body, ".AT2")
    np.testing.assert_array_equal(read_at2(path).acceleration, [0.01, -0.02, 0.03, -4.0, 5.0])
    bad = new_file(AT2_HEAD + "NPTS=     2, DT=   .0050 SEC\n  1.2.3  .1\n", ".AT2")
    with raises_at(bad, 5, "'1.2.3' is not a number"):
        read_at2(bad)


def test_at2_units_conflict(new_file):
    path = new_file(AT2_HEAD + "NPTS= 2, DT= .01 SEC\n.1 .2\n", ".at2")
    with raises_at(path, 3, "declares acceleration in g", "units='cm/s^2'"):
        read_at2(path, "cm/s^2")
    assert load_record(path, units="g").acceleration[1] == pytest.approx(0.2 * G)
    with pytest.raises(ValueError, match="dt=0.02 s was passed"):
        load_record(path, dt=0.02)


@pytest.mark.parametrize("name", ["elcentro", "hachinohe", "northridge", "kobe", "elcentro-benchmark"])
def test_endpoint_baseline_returns_the_ground_to_rest_at_its_origin(name):
    g = load_record(name)
    kin = g.integrate("endpoint")
    assert abs(kin.velocity[-1]) < 1e-12 and abs(kin.displacement[-1]) < 1e-10
    corrected = g.baseline_corrected()
    assert np.max(np.abs(corrected.acceleration - g.acceleration)) < 0.01 * g.pga  # a small change
    np.testing.assert_allclose(corrected.integrate(None).displacement, kin.displacement, atol=1e-12)
