"""Write the real-layout fixtures of this folder (run once; the files are committed and read back by
tests/test_ground_motion_formats.py, which checks them against the same closed-form signal).

Every file holds the same motion, a(t) = A sin(2π f t) exp(−t/τ) + B t, A = 0.25 g, f = 2.5 Hz, τ = 1.5 s,
B = 0.004 g/s, sampled every 0.01 s from t = 0 (400 samples), each written the way its database writes it:

* ``nga_west2.AT2`` — PEER NGA-West2: 4 header lines, line 4 ``NPTS=    400, DT=   .0100 SEC,`` with the
  trailing comma, five values per line in ``E15.7`` fields with a leading-dot mantissa (``  .2424128E-02``),
  CRLF line ends and trailing spaces.
* ``nga_west1.at2`` — the older PEER header ``    400    .0100    NPTS, DT``, six ``E12.6`` fields per line
  (a negative value touches its neighbour: ``.1234567E-01-.2345678E-01``).
* ``cosmos.V2c`` — COSMOS V1.20 volume 2: 13 text lines, 100 integer-header values (10I8), 100 real-header
  values (6F13.6, value 34 = dt), comment lines, ``400 acceleration pts, approx 4 secs, units=cm/sec2(04),
  Format=(8F10.5)``, the values in cm/s², ``End-of-data for Chan  1 acceleration``.
* ``knet.EW`` — NIED K-NET ASCII (NIED's current layout: ``Lon.``, ``Max Acc. (gal)``): 17 header lines with
  keys in columns 1–18, ``Sampling Freq(Hz) 100Hz``, ``Scale Factor      3920(gal)/6182761``, integer counts
  eight per line (``    8009     9006``; an offset of 1234 counts added).
* ``esm.ASC`` — ESM ASCII: 64 ``KEY: value`` header lines (``SAMPLING_INTERVAL_S: 0.010000``, ``NDATA: 400``,
  ``UNITS: cm/s^2``), one value per line.
* ``table.csv`` — a header row ``time (s),acceleration (m/s^2)``.
* ``bom_crlf.txt`` — a UTF-8 BOM before a ``#`` header, CRLF, Fortran ``D`` exponents, unit ``m / s^2``.
"""

import math
import pathlib

HERE = pathlib.Path(__file__).parent
G = 9.80665
N, DT = 400, 0.01


def signal(k: int) -> float:
    """The motion in g at sample k."""
    t = k * DT
    return 0.25 * math.sin(2 * math.pi * 2.5 * t) * math.exp(-t / 1.5) + 0.004 * t


def fortran_e(x: float, width: int = 15, digits: int = 7) -> str:
    """Fortran Ew.d without the leading zero: '  .2424128E-02'."""
    if x == 0:
        mant, exp = 0.0, 0
    else:
        exp = math.floor(math.log10(abs(x))) + 1
        mant = abs(x) / 10**exp
        if round(mant, digits) >= 1.0:
            mant, exp = mant / 10, exp + 1
    body = f"{'-' if x < 0 else ''}.{round(mant * 10**digits):0{digits}d}E{'-' if exp < 0 else '+'}{abs(exp):02d}"
    return body.rjust(width)


def write(name: str, text: str, newline: str = "\n") -> None:
    (HERE / name).write_bytes(text.replace("\n", newline).encode("utf-8"))


def at2_west2():
    head = ("PEER NGA STRONG MOTION DATABASE RECORD\nSynthetic fixture, 01/01/2000, TEST STATION, 090\n"
            "ACCELERATION TIME SERIES IN UNITS OF G\nNPTS=    400, DT=   .0100 SEC,\n")  # fmt: skip
    vals = [fortran_e(signal(k)) for k in range(N)]
    rows = ["".join(vals[i : i + 5]) + "  " for i in range(0, N, 5)]
    write("nga_west2.AT2", head + "\n".join(rows) + "\n", "\r\n")


def at2_west1():
    head = ("PEER STRONG MOTION DATABASE RECORD. PROCESSING BY PACIFIC ENGINEERING.\n"
            "SYNTHETIC FIXTURE 01/01/00, TEST STATION, 090\nACCELERATION TIME SERIES IN UNITS OF G\n"
            "    400    .0100    NPTS, DT\n")  # fmt: skip
    vals = [fortran_e(signal(k), 12, 6) for k in range(N)]  # negative values touch their neighbour
    rows = ["".join(vals[i : i + 6]) for i in range(0, N, 6)]
    write("nga_west1.at2", head + "\n".join(rows) + "\n")


def cosmos():
    text = [
        "Corrected acceleration    (Format v01.20 with 13 text lines) Src: synthetic fixture",
        "Synthetic fixture earthquake              January 1, 2000 00:00 UTC",
        "Hypocenter: 38.215   -122.312   H= 11km(NCSN) M=6.0",
        "Origin: 01/01/2000, 00:00:00.0 UTC (NCSN)",
        "Statn No: 02-    0  Code:NP-9999   USGS TEST STATION",
        "Coords: 38.2667 -122.6576  Site geology:Unknown",
        "Recorder:        s/n:     (  3 Chns of  3 at Sta) Sensor:K2 Epise   s/n",
        "Rcrd start time:01/01/2000, 00:00:03.695 UTC (Q=0) RcrdId:NP.9999.HNE.",
        "Sta Chan   1: 90 deg (Rcrdr Chan  1) Location:",
        "Raw record length =   4.000 sec, Uncor max =    0.000        at    0.000 sec",
        f"Processed:                               Max = {max(abs(signal(k)) for k in range(N)) * G * 100:9.3f} cm/s^2",
        "Record filtered below  0.01 Hz (periods over  68.3 secs)  and above 75.0 Hz",
        "Values used when parameter or data value is unknown/unspecified:   -999 -999.0",
    ]
    ints = [-999] * 100
    ints[0:5] = [2, 1, 4, 120, 1]
    lines = text + [" 100  Integer-header values follow on  10 lines, Format= (10I8)"]
    lines += ["".join(f"{v:8d}" for v in ints[i : i + 10]) for i in range(0, 100, 10)]
    real = [-999.0] * 100
    real[0:3] = [38.26666, -122.65759, 9.0]
    real[33], real[34] = DT, N * DT  # value 34: sampling interval, s; value 35: series length, s
    lines += [" 100  Real-header values follow on  17 lines, Format= (6F13.6)"]
    lines += ["".join(f"{v:13.6f}" for v in real[i : i + 6]) for i in range(0, 100, 6)]
    lines += ['   2 Comment line(s) follow, each starting with a "|":', "| RcrdId: NP.9999.HNE.",
              "| Synthetic fixture written from the COSMOS v1.20 format description"]  # fmt: skip
    lines += [f"     {N} acceleration pts, approx    4 secs, units=cm/sec2(04), Format=(8F10.5)"]
    vals = [f"{signal(k) * G * 100:10.5f}" for k in range(N)]
    lines += ["".join(vals[i : i + 8]) for i in range(0, N, 8)]
    lines += ["End-of-data for Chan  1 acceleration"]
    write("cosmos.V2c", "\n".join(lines) + "\n", "\r\n")


SCALE = 3920 / 6182761  # gal per count
OFFSET = 1234  # counts


def knet():
    counts = [round(signal(k) * G * 100 / SCALE) + OFFSET for k in range(N)]
    peak = max(abs(c - sum(counts) / N) for c in counts) * SCALE
    head = [
        ("Origin Time", "2000/01/01 00:00:00"), ("Lat.", "38.103"), ("Lon.", "142.860"),
        ("Depth. (km)", "24"), ("Mag.", "6.0"), ("Station Code", "TST001"), ("Station Lat.", "38.7284"),
        ("Station Lon.", "141.0217"), ("Station Height(m)", "230"), ("Record Time", "2000/01/01 00:00:15"),
        ("Sampling Freq(Hz)", "100Hz"), ("Duration Time(s)", "4"), ("Dir.", "E-W"),
        ("Scale Factor", "3920(gal)/6182761"), ("Max Acc. (gal)", f"{peak:.3f}"),
        ("Last Correction", "2000/01/01 00:00:00"), ("Memo.", ""),
    ]  # fmt: skip
    lines = [f"{k:<18}{v}" for k, v in head]
    lines += ["".join(f"{c:9d}" for c in counts[i : i + 8]).removeprefix(" ") for i in range(0, N, 8)]
    write("knet.EW", "\n".join(lines) + "\n")


def esm():
    keys = [
        ("EVENT_NAME", "SYNTHETIC_FIXTURE"), ("EVENT_ID", "EMSC-20000101_0000001"), ("EVENT_DATE_YYYYMMDD", "20000101"),
        ("EVENT_TIME_HHMMSS", "000000"), ("EVENT_LATITUDE_DEGREE", "42.8322"), ("EVENT_LONGITUDE_DEGREE", "13.1107"),
        ("EVENT_DEPTH_KM", "9.2"), ("HYPOCENTER_REFERENCE", "EMSC"), ("MAGNITUDE_W", "6.5"),
        ("MAGNITUDE_W_REFERENCE", "INGV"), ("MAGNITUDE_L", "6.1"), ("MAGNITUDE_L_REFERENCE", "INGV"),
        ("FOCAL_MECHANISM", "normal faulting"), ("NETWORK", "IT"), ("STATION_CODE", "TST"),
        ("STATION_NAME", "TEST STATION"), ("STATION_LATITUDE_DEGREE", "42.792"), ("STATION_LONGITUDE_DEGREE", "13.096"),
        ("STATION_ELEVATION_M", "600"), ("LOCATION", ""), ("SENSOR_DEPTH_M", ""), ("VS30_M/S", "498"),
        ("SITE_CLASSIFICATION_EC8", "B*"), ("MORPHOLOGIC_CLASSIFICATION", "T1"), ("EPICENTRAL_DISTANCE_KM", "4.6"),
        ("EARTHQUAKE_BACKAZIMUTH_DEGREE", "11.9"), ("DATE_TIME_FIRST_SAMPLE_YYYYMMDD_HHMMSS", "20000101_000009.000"),
        ("DATE_TIME_FIRST_SAMPLE_PRECISION", "milliseconds"), ("SAMPLING_INTERVAL_S", f"{DT:.6f}"),
        ("NDATA", str(N)), ("DURATION_S", f"{N * DT:.3f}"), ("STREAM", "HGE"), ("UNITS", "cm/s^2"),
        ("INSTRUMENT", "sensor = Unknown [Unknown] | Digitizer = Unknown[Unknown]"),
        ("INSTRUMENT_ANALOG/DIGITAL", "D"), ("INSTRUMENTAL_FREQUENCY_HZ", ""), ("INSTRUMENTAL_DAMPING", ""),
        ("FULL_SCALE_G", ""), ("N_BIT_DIGITAL_CONVERTER", ""),
        ("PGA_CM/S^2", f"{max(abs(signal(k)) for k in range(N)) * G * 100:.6f}"), ("TIME_PGA_S", ""),
        ("BASELINE_CORRECTION", "BASELINE REMOVED"), ("FILTER_TYPE", "BUTTERWORTH"), ("FILTER_ORDER", "2"),
        ("LOW_CUT_FREQUENCY_HZ", "0.050"), ("HIGH_CUT_FREQUENCY_HZ", "40.000"), ("LATE/NORMAL_TRIGGERED", "NT"),
        ("DATABASE_VERSION", "ESM 2018"), ("HEADER_FORMAT", "DYNA 1.2"), ("DATA_TYPE", "ACCELERATION"),
        ("PROCESSING", "manual (Paolucci et al., 2011)"), ("DATA_TIMESTAMP_YYYYMMDD_HHMMSS", "20180302_104327.418"),
        ("DATA_LICENSE", "U (unknown license)"), ("DATA_CITATION", "synthetic fixture"), ("DATA_CREATOR", ""),
        ("ORIGINAL_DATA_MEDIATOR_CITATION", ""), ("ORIGINAL_DATA_MEDIATOR", ""),
        ("ORIGINAL_DATA_CREATOR_CITATION", ""), ("ORIGINAL_DATA_CREATOR", ""), ("USER1", ""), ("USER2", ""),
        ("USER3", ""), ("USER4", ""), ("USER5", ""),
    ]  # fmt: skip
    assert len(keys) == 64
    lines = [f"{k}: {v}" for k, v in keys] + [f"{signal(k) * G * 100:.6E}" for k in range(N)]
    write("esm.ASC", "\n".join(lines) + "\n")


def csv():
    lines = ["time (s),acceleration (m/s^2)"] + [f"{k * DT:.2f},{signal(k) * G:.9f}" for k in range(N)]
    write("table.csv", "\n".join(lines) + "\n")


def bom_crlf():
    lines = ["# synthetic fixture; time in s, acceleration in m / s^2"]
    lines += [f"{k * DT:.2f}  {signal(k) * G:.9E}".replace("E", "D") for k in range(N)]
    (HERE / "bom_crlf.txt").write_bytes(b"\xef\xbb\xbf" + ("\r\n".join(lines) + "\r\n").encode())


if __name__ == "__main__":
    at2_west2()
    at2_west1()
    cosmos()
    knet()
    esm()
    csv()
    bom_crlf()
