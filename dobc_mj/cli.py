"""``dobc-mj``: one command, with sub-commands for every job of the testbed."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["main", "build_parser"]


def _write_json(path: str | None, payload: dict) -> None:
    if path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(payload, indent=2, default=float) + "\n")
        print(f"wrote {p}")


def _cmd_records(args) -> int:
    from .ground_motion import list_records

    rows = list_records()
    if args.json:
        _write_json(args.json, {"records": rows})
    print(f"{'name':<20}{'dt s':>9}{'duration s':>12}{'PGA g':>9}  source")
    for r in rows:
        print(f"{r['name']:<20}{r['dt']:>9.5g}{r['duration']:>12.2f}{r['pga_g']:>9.4f}  {r['title']}; {r['source']}")
    return 0


def _cmd_validate(args) -> int:
    from .ground_motion import load_record
    from .validate import format_validation, validate

    motion = load_record(args.record)
    if args.duration:
        motion = motion.truncated(args.duration)
    v = validate(motion=motion, timestep=args.timestep)
    print(format_validation(v))
    _write_json(args.json, v)
    ok = v["max_rel_rms_error"] <= 1e-4 and max(v["matrix_rel_error"].values()) <= 1e-9
    if not ok:
        print("VALIDATION FAILED: relative RMS error > 1e-4 or a matrix error > 1e-9", file=sys.stderr)
    return 0 if ok else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dobc-mj",
        description="MuJoCo testbed for seismic vibration control: the paper's four-storey shear frame under "
        "recorded ground motion, the DOBC+TSMC controller, baselines, a Gymnasium env and Rerun replays.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("records", help="list the shipped ground motions (dt, duration, PGA, source)")
    p.add_argument("--json", metavar="FILE", help="also write the list as JSON")
    p.set_defaults(func=_cmd_records)

    p = sub.add_parser(
        "validate",
        help="check the MuJoCo model against the structure and the exact linear solution",
        description="Matrix errors of the compiled model, natural frequencies, and the uncontrolled MuJoCo run "
        "against the exact solution (matrix exponential): relative RMS error, peaks and their times per storey.",
    )
    p.add_argument("--record", default="elcentro", metavar="NAME|PATH", help="shipped record name or file (default elcentro)")
    p.add_argument("--timestep", type=float, default=1e-3, help="physics step in s (default 0.001)")
    p.add_argument("--duration", type=float, default=None, help="use only the first DURATION s of the record")
    p.add_argument("--json", metavar="FILE", help="write the numbers as JSON")
    p.set_defaults(func=_cmd_validate)

    from .compare import add_compare_parser
    from .observer_design import add_design_observer_parser
    from .paper import add_paper_parser
    from .replay import add_replay_parser

    for add in (add_paper_parser, add_design_observer_parser, add_compare_parser, add_replay_parser):
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        print(f"dobc-mj {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
