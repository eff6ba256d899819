"""Ground motions: Sa(T) against the project's exact solver over 0.05-5 s, and the cost of reading a
2-million-row file (read once). Run from the repository root: python benchmarks/ground_motions.py"""

import pathlib
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))

from dobc_mj.model import intensity  # noqa: E402
from dobc_mj.model.ground_motion import G, load_record  # noqa: E402
from test_ground_motion_intensity import _reference_sa  # noqa: E402


def spectrum_agreement():
    m = load_record("elcentro").truncated(5.0).with_tail(0.02)
    worst = 0.0
    for T in np.geomspace(0.05, 5, 15):
        a, r = intensity.spectral_acceleration(m, T), _reference_sa(m, T)
        worst = max(worst, abs(a / r - 1))
        print(f"T = {T:6.4f} s   Sa = {a / G:.5f} g   exact solver {r / G:.5f} g   relative {a / r - 1:+.2e}")
    print(f"worst relative difference over 0.05-5 s: {worst:.2e}")
    start = time.perf_counter()
    intensity.response_spectrum(load_record("elcentro"))
    print(f"100-period spectrum of El Centro (31 s): {time.perf_counter() - start:.2f} s")


def big_file():
    with tempfile.TemporaryDirectory() as d:
        p = pathlib.Path(d) / "big.txt"
        n = 2_000_000
        t = np.arange(n) * 0.005
        a = 0.1 * np.sin(t)
        p.write_text("# time in s, acceleration in g\n" + "\n".join(f"{x:.3f} {y:.6f}" for x, y in zip(t, a)) + "\n")
        start = time.perf_counter()
        m = load_record(p)
        print(f"2,000,000-row two-column file ({p.stat().st_size / 1e6:.0f} MB): read in "
              f"{time.perf_counter() - start:.2f} s, {m.npts} samples")


if __name__ == "__main__":
    spectrum_agreement()
    big_file()
