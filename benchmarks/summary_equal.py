"""Compare two ``dobc-mj paper`` summary.json files number by number (relative tolerance, default 1e-12).

    python -m benchmarks.summary_equal BEFORE/summary.json AFTER/summary.json [--rtol 1e-12]

Keys that describe the run rather than its results (wall time, command line, library versions, figure and
recording lists) are skipped. Prints every difference and exits 1 if any exceeds the tolerance.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

SKIP = {"wall_time_s", "command", "versions", "figures", "recordings"}


def differences(a, b, rtol: float, path: str = "") -> list[tuple[str, object, object, float]]:
    """(path, a, b, relative difference) for every leaf where ``a`` and ``b`` differ beyond ``rtol``."""
    out = []
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if not path and k in SKIP:
                continue
            if k not in a or k not in b:
                out.append((f"{path}/{k}", a.get(k, "<missing>"), b.get(k, "<missing>"), math.inf))
            else:
                out += differences(a[k], b[k], rtol, f"{path}/{k}")
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            out += differences(x, y, rtol, f"{path}[{i}]")
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        scale = max(abs(a), abs(b))
        rel = 0.0 if a == b else abs(a - b) / scale
        if rel > rtol:
            out.append((path, a, b, rel))
    elif a != b:
        out.append((path, a, b, math.inf))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("before")
    p.add_argument("after")
    p.add_argument("--rtol", type=float, default=1e-12)
    args = p.parse_args(argv)
    a, b = (json.load(open(f)) for f in (args.before, args.after))
    diffs = differences(a, b, args.rtol)
    for path, x, y, rel in diffs:
        print(f"{path}: {x!r} vs {y!r} (relative {rel:.3g})")
    largest = max((r for *_, r in differences(a, b, 0.0)), default=0.0)
    print(f"{len(diffs)} difference(s) beyond rtol = {args.rtol:g}; largest relative difference {largest:.3g}")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
