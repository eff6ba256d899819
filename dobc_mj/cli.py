"""``dobc-mj``: one command, with a sub-command for every job of the testbed.

This module owns the command line: every sub-command's arguments, their checks and the printing. The work is
done by the library (``dobc_mj.jobs``, ``dobc_mj.evaluation``, ``dobc_mj.physics``, ``dobc_mj.viz``), which
never parses arguments.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time

import numpy as np
from pathlib import Path

from dobc_mj.control.observer_design import (
    DEFAULT_MARGIN,
    INTERPRETATIONS,
    ObserverDesignError,
    compare_designs,
    design_observer_gain,
    paper_observer_design,
)
from dobc_mj.control.registry import controller_names, make_controller
from dobc_mj.evaluation.failures import DEFAULT_CRITERIA, FailureCriteria
from dobc_mj.model.units import G
from dobc_mj.evaluation.compare import (
    DEFAULT_OUTPUT,
    DEFAULT_PERTURBATIONS,
    DEFAULT_RECORDS,
    PERTURBATION_PRESETS,
    PROTOCOLS,
    DEFAULT_TAIL,
    divergence_counts,
    failure_counts,
    format_table,
    jsonable,
    parse_perturbation,
    run_suite,
    summarize,
    write_outputs,
)
from dobc_mj.jobs.paper import PaperConfig, run_paper
from dobc_mj.model.disturbance import DEFAULT_XI0, paper_exosystem
from dobc_mj.model.ground_motion import list_records, load_record
from dobc_mj.model.structure import paper_building
from dobc_mj.physics.simulation import ShearFrameSim
from dobc_mj.physics.validate import format_validation, validate
from dobc_mj.viz.figures import save_compare_figure
from dobc_mj.viz.replay import EXAGGERATION, save_run

__all__ = ["main", "build_parser"]


# ---------------------------------------------------------------------------------------------- records, validate
def _write_json(path: str | None, payload: dict) -> None:
    if path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(payload, indent=2, default=float) + "\n")
        print(f"wrote {p}")


def _cmd_records(args) -> int:
    rows = list_records()
    if args.json:
        _write_json(args.json, {"records": rows})
    print(f"{'name':<20}{'dt s':>9}{'duration s':>12}{'PGA g':>9}  source")
    for r in rows:
        print(f"{r['name']:<20}{r['dt']:>9.5g}{r['duration']:>12.2f}{r['pga_g']:>9.4f}  {r['title']}; {r['source']}")
    return 0


def _cmd_validate(args) -> int:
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



# ---------------------------------------------------------------------------------------------- paper
def add_paper_parser(subparsers):
    p = subparsers.add_parser(
        "paper",
        help="the main job: the paper's simulation section in MuJoCo, with figures, report and replays",
        description="Uncontrolled and DOBC+TSMC runs of the paper's building under El Centro, nominal and with "
        "the plant perturbed by -25 %% and +50 %% (M, C, K / K, C / M); writes figures equivalent to Fig. 1-5, "
        "report.md (claim -> measured -> verdict), summary.json and Rerun replays.",
    )
    p.add_argument("--record", default="elcentro", metavar="NAME|PATH", help="ground motion (default elcentro)")
    p.add_argument("--duration", type=float, default=None, help="only the first DURATION s of the record")
    p.add_argument("--observer", choices=("paper", "lmi"), default="paper",
                   help="observer gain: the paper's printed L (default) or our Theorem 1 design")
    p.add_argument("--xi0", default=",".join(f"{x:g}" for x in DEFAULT_XI0), help="ξ(0), comma separated (default 1,1,1,1)")
    p.add_argument("--control-period", type=float, default=1e-3, help="controller period in s (default 0.001)")
    p.add_argument("--timestep", type=float, default=1e-3, help="physics step in s (default 0.001)")
    p.add_argument("--force-limit", type=float, default=None, help="actuator saturation in N (default none)")
    p.add_argument("-o", "--output", default="dobc-mj-output/paper", help="output folder (default dobc-mj-output/paper)")
    p.add_argument("--recordings", default="recordings", help="folder for the .rrd replays (default recordings)")
    p.add_argument("--no-replays", action="store_true", help="do not write Rerun replays")
    p.add_argument("--no-sweep", action="store_true", help="skip the robustness map (extra perturbation factors)")
    p.add_argument("--json", metavar="FILE", help="also copy summary.json to FILE")
    p.set_defaults(func=_cmd_paper)
    return p


def _cmd_paper(args) -> int:
    try:
        xi0 = tuple(float(x) for x in args.xi0.split(","))
    except ValueError:
        raise ValueError(f"--xi0 must be comma-separated numbers, got {args.xi0!r}") from None
    config = PaperConfig(record=args.record, duration=args.duration, timestep=args.timestep,
                         control_period=args.control_period, observer=args.observer, xi0=xi0,
                         force_limit=args.force_limit, replays=not args.no_replays,
                         **({"sweep": ()} if args.no_sweep else {}))
    out = Path(args.output)
    print(f"dobc-mj paper: writing into {out.resolve()}")
    summary = run_paper(config, out, recordings=args.recordings, progress=True)
    print()
    for c in summary["claims"]:
        print(f"[{c['verdict']}] {c['claim']}\n    {c['measured']}")
    print()
    print(f"report:  {out / 'report.md'}")
    print(f"summary: {out / 'summary.json'}")
    print(f"figures: {', '.join(str(out / f) for f in summary['figures'].values())}")
    for r in summary.get("recordings", []):
        print(f"replay:  rerun {r}")
    print(f"done in {summary['wall_time_s']:.1f} s")
    if args.json:
        Path(args.json).write_text((out / "summary.json").read_text())
    return 0




# ---------------------------------------------------------------------------------------------- design-observer
def add_design_observer_parser(subparsers):
    """Register the ``design-observer`` sub-command on an argparse ``subparsers`` object."""
    p = subparsers.add_parser(
        "design-observer",
        help="solve Theorem 1 (LMIs (9)-(11)) for the observer gain L and verify it",
        description=(
            "Solve Theorem 1 for P, T and the smallest attenuation level lam (L = P^-1 T), verify the result "
            "without the solver (poles, LMIs, H-inf norm) and compare it with the paper's printed P, L."
        ),
    )
    p.add_argument(
        "--theta",
        default="8,10,8,6",
        help="diagonal of Theta in (11), comma-separated, 1/s (default: the paper's 8,10,8,6)",
    )
    p.add_argument(
        "--interpretation",
        choices=INTERPRETATIONS,
        default="sym",
        help="reading of Theta*P in (11): sym = (Theta P + P Theta)/2 (default); scalar_min / scalar_max = "
        "min/max(theta)*P, i.e. the half plane Re s < -theta/2",
    )
    p.add_argument("--margin", type=float, default=DEFAULT_MARGIN, help="LMI margin eps (lam >= sqrt(eps))")
    p.add_argument("--solver", default="CLARABEL", help="cvxpy SDP solver (default CLARABEL)")
    p.add_argument("--json", metavar="FILE", help="also write both designs and the comparison to FILE as JSON")
    p.set_defaults(func=_run_design_observer)
    return p


def _run_design_observer(args) -> int:
    try:
        theta = [float(t) for t in str(args.theta).split(",") if t.strip()]
    except ValueError:
        print(f"error: --theta must be comma-separated numbers, got {args.theta!r}", file=sys.stderr)
        return 2
    try:
        ours = design_observer_gain(
            Theta=theta, interpretation=args.interpretation, margin=args.margin, solver=args.solver
        )
    except (ObserverDesignError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    paper = paper_observer_design(interpretation=args.interpretation)
    cmp_ = compare_designs(ours, paper)
    print(ours.summary())
    print()
    print(paper.summary())
    print()
    print(cmp_.table())
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"ours": ours.to_dict(), "paper": paper.to_dict(), "comparison": cmp_.to_dict()}, fh, indent=2)
    return 0 if ours.certificate.holds and paper.certificate.holds else 1



# ---------------------------------------------------------------------------------------------- compare
def _csv_list(text: str, what: str) -> list[str]:
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise ValueError(f"--{what}: empty list")
    return items


def _failure_criteria(args) -> FailureCriteria:
    try:
        return FailureCriteria(drift_ratio_limit=args.drift_limit / 100.0, request_share=args.request_share / 100.0)
    except ValueError as exc:
        raise ValueError(f"--drift-limit / --request-share: {exc}") from exc


def _devices_and_sensors(args, protocol):
    """(ActuatorSpec or None, SensorSpec or None) from the device/sensor options (and a protocol's defaults)."""
    from dobc_mj.model.devices import ActuatorSpec, SensorSpec

    if args.capacity is not None and args.capacity_ratio is not None:
        raise ValueError("--capacity and --capacity-ratio: give one of them")
    if args.force_limit is not None and (args.capacity is not None or args.capacity_ratio is not None
                                         or protocol is not None):  # fmt: skip
        raise ValueError("--force-limit: give the capacity with --capacity/--capacity-ratio (or the protocol's)")
    W = float(np.sum(np.diag(paper_building().M))) * G
    capacity = args.capacity
    if args.capacity_ratio is not None:
        capacity = args.capacity_ratio * W
    placement = args.placement
    if protocol is not None:
        capacity = protocol.capacity_ratio * W if capacity is None else capacity
        placement = placement or protocol.placement
    fields = dict(capacity=capacity, time_constant=args.time_constant, delay=args.actuator_delay or 0.0,
                  placement=placement or "ground")  # fmt: skip
    try:
        dev = ActuatorSpec(**fields)
        sen = SensorSpec(noise_acc=args.sensor_noise_acc, noise_disp=args.sensor_noise_disp, delay=args.sensor_delay,
                         interval=args.sensor_interval, seed=args.seed)  # fmt: skip
    except ValueError as exc:
        raise ValueError(f"device/sensor options: {exc}") from exc
    return (None if dev.ideal else dev), (None if sen == SensorSpec(seed=args.seed) else sen)


def _cmd_compare(args) -> int:
    names = controller_names()
    ctrls = names if args.controllers.strip().lower() == "all" else _csv_list(args.controllers, "controllers")
    protocol = None if args.protocol is None else PROTOCOLS[args.protocol]
    if args.perturbations is None:
        args.perturbations = "nominal" if protocol is not None else ",".join(x.label.replace(" ", "")
                                                                             for x in DEFAULT_PERTURBATIONS)
    tail = args.tail if args.tail is not None else (protocol.tail if protocol is not None else DEFAULT_TAIL)
    devices, sensors = _devices_and_sensors(args, protocol)
    pert_items = _csv_list(args.perturbations, "perturbations")
    perts = []
    for item in pert_items:
        perts += list(PERTURBATION_PRESETS.values()) if item.lower() == "all" else [parse_perturbation(item)]
    perts = list(dict.fromkeys(perts))
    try:
        scales = [float(s) for s in _csv_list(args.scales, "scales")]
    except ValueError as exc:
        raise ValueError(f"--scales must be a comma list of numbers, got {args.scales!r}") from exc
    start = time.perf_counter()
    rows = run_suite(ctrls, _csv_list(args.records, "records"), scales, perts, duration=args.duration,
                     workers=args.workers, progress=not args.no_progress, disturbance=not args.no_disturbance,
                     timestep=args.timestep, control_period=args.control_period,
                     force_limit=args.force_limit, tail=tail, criteria=_failure_criteria(args),
                     cases=None if protocol is None else protocol.cases, devices=devices, sensors=sensors)  # fmt: skip
    if devices is not None:
        print(f"devices (every controller): {devices.describe()}")
    elapsed = time.perf_counter() - start
    paths = write_outputs(rows, args.output, figure=save_compare_figure)
    print(format_table(rows))
    counts = divergence_counts(rows)
    fails = failure_counts(rows)
    print(f"\n{len(rows)} runs in {elapsed:.1f} s; failures: "
          + "; ".join(f"{c} {', '.join(f'{k} {n}' for k, n in f.items()) or 'none'}" for c, f in fails.items()))
    for kind, p in paths.items():
        print(f"wrote {p}  ({kind})")
    if args.json:
        payload = {"rows": rows, "summary": summarize(rows), "divergences": counts, "failures": fails,
                   "files": {k: str(v) for k, v in paths.items()}, "elapsed_s": elapsed}  # fmt: skip
        p = Path(args.json)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(jsonable(payload), indent=2) + "\n")
        print(f"wrote {p}  (json)")
    errors = sum(r["status"] in ("error", "reference diverged") for r in rows)
    return 1 if errors else 0


def add_compare_parser(subparsers):
    """Register the ``compare`` sub-command on an ``argparse`` sub-parsers object."""
    names = controller_names()
    p = subparsers.add_parser(
        "compare",
        help="score every controller on the same episodes with the ASCE benchmark criteria J1-J6, J11, J13",
        description="Runs every (controller x record x scale x perturbation) episode and its uncontrolled "
        "reference in parallel, then writes a Markdown and a CSV table and a PNG figure of the criteria. "
        "Controllers always keep the nominal building; the plant is perturbed. Diverged runs get J = inf "
        "and are counted per controller.",
    )
    p.add_argument("--controllers", default="all", metavar="LIST",
                   help=f"comma list of {', '.join(names)} (default all)")
    p.add_argument("--records", default=",".join(DEFAULT_RECORDS), metavar="LIST",
                   help=f"comma list of record names or files (default {','.join(DEFAULT_RECORDS)})")
    p.add_argument("--scales", default="1.0", metavar="LIST",
                   help="comma list of record scale factors, e.g. 0.5,1.0,1.5")
    presets = ", ".join(k.replace(" ", "").replace("%", "%%") for k in PERTURBATION_PRESETS)  # argparse escapes %
    default = ",".join(x.label.replace(" ", "") for x in DEFAULT_PERTURBATIONS)
    p.add_argument("--perturbations", default=None, metavar="LIST",
                   help=f"comma list of presets ({presets}), 'all' for every preset, or any ±P%%MCK|KC|M "
                   f"(default: {default.replace('%', '%%')}; nominal with --protocol)")
    p.add_argument("--duration", type=float, default=None, help="use only the first DURATION s of each record")
    p.add_argument("--workers", type=int, default=os.cpu_count(), help="worker processes (default: CPU count)")
    p.add_argument("--no-disturbance", action="store_true", help="do not apply the exogenous disturbance ω0")
    p.add_argument("--timestep", type=float, default=1e-3, help="physics step, s (default 0.001)")
    p.add_argument("--control-period", type=float, default=None, help="control period, s (default: the physics step)")
    p.add_argument("--force-limit", type=float, default=None, help="actuator saturation, N (default none)")
    p.add_argument("--tail", type=float, default=None,
                   help=f"free-vibration seconds after each record; the response must decay (default {DEFAULT_TAIL:g}, "
                        "the protocol's with --protocol; 0: no tail, no settling check)")  # fmt: skip
    p.add_argument("--protocol", choices=sorted(PROTOCOLS), default=None,
                   help="a preset case set: 'asce' = El Centro (50 s benchmark record) and Hachinohe at 0.5/1/1.5, "
                        "Northridge and Kobe at 0.5/1 (Ohtori et al. 2004), 20 s of free vibration, the same "
                        "devices (capacity 10 %% of the building weight each) for every controller; replaces "
                        "--records/--scales (see docs/criteria.md)")  # fmt: skip
    g = p.add_argument_group("devices and sensors (the same for every controller)")
    g.add_argument("--capacity", type=float, default=None, metavar="N", help="force capacity of each device, N")
    g.add_argument("--capacity-ratio", type=float, default=None, metavar="R",
                   help="force capacity of each device as a fraction of the building weight W (61.8 MN)")
    g.add_argument("--placement", choices=("ground", "interstorey"), default=None,
                   help="devices push each storey against the ground (default) or sit between floors")
    g.add_argument("--time-constant", type=float, default=None, metavar="S", help="first-order actuator lag, s")
    g.add_argument("--actuator-delay", type=float, default=None, metavar="S",
                   help="actuator input delay, s (a multiple of the timestep)")
    g.add_argument("--sensor-noise-acc", type=float, default=0.0, metavar="M/S2",
                   help="accelerometer noise std (output-feedback controllers, e.g. lqg)")
    g.add_argument("--sensor-noise-disp", type=float, default=0.0, metavar="M", help="displacement sensor noise std")
    g.add_argument("--sensor-delay", type=float, default=0.0, metavar="S", help="sensor delay, s")
    g.add_argument("--sensor-interval", type=float, default=0.0, metavar="S", help="sensor sampling period, s")
    g.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (default 0)")
    p.add_argument("--drift-limit", type=float, default=100 * DEFAULT_CRITERIA.drift_ratio_limit, metavar="PERCENT",
                   help="peak drift ratio above which the linear model is invalid: the run is 'structural' "
                        f"(default {100 * DEFAULT_CRITERIA.drift_ratio_limit:g} %%)")  # fmt: skip
    p.add_argument("--request-share", type=float, default=100 * DEFAULT_CRITERIA.request_share, metavar="PERCENT",
                   help="share of samples the commanded force may exceed the capacity before the run is "
                        f"'controller request' (default {100 * DEFAULT_CRITERIA.request_share:g} %%)")  # fmt: skip
    p.add_argument("-o", "--output", default=DEFAULT_OUTPUT, help=f"output folder (default {DEFAULT_OUTPUT})")
    p.add_argument("--json", metavar="FILE", help="also write rows, summary and divergence counts as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_compare)




# ---------------------------------------------------------------------------------------------- replay
def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-") or "run"


def add_replay_parser(subparsers):
    """Register the ``replay`` sub-command on ``subparsers`` (from ``ArgumentParser.add_subparsers``)."""
    names = controller_names()
    p = subparsers.add_parser(
        "replay",
        help="simulate a run and write a Rerun replay (.rrd) of it",
        description="Simulate the paper's building under a ground motion with a controller (and the paper's "
        "exogenous disturbance ω0), plus the uncontrolled run for comparison, and write a Rerun replay: a 3D "
        f"building (displacements ×{EXAGGERATION:g}), the storey responses, control forces, ω0 and its "
        "estimate, and the sliding variables, laid out ready to read. Open it with `rerun PATH`.",
    )
    p.add_argument("--controller", default="dobc-tsmc", metavar="NAME",
                   help=f"controller: {', '.join(names)} (default dobc-tsmc)")
    p.add_argument("--record", default="elcentro", metavar="NAME|PATH",
                   help="shipped record name or file (default elcentro)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="use only the first S seconds of the record")
    p.add_argument("--exaggeration", type=float, default=EXAGGERATION,
                   help=f"displacement scale of the 3D view (default {EXAGGERATION:g})")
    p.add_argument("--series-rate", type=float, default=None, metavar="HZ",
                   help="decimate the time series to HZ (default: every sample; a 31 s run at 1 kHz is ~24 MB)")
    p.add_argument("--no-exosystem", action="store_true",
                   help="no exogenous disturbance ω0 (default: the paper's exosystem acts on every run)")
    p.add_argument("-o", "--output", default=None, metavar="FILE.rrd",
                   help="output file (default recordings/<controller>_<record>.rrd in the current directory)")
    p.set_defaults(func=_cmd_replay)
    return p


def _cmd_replay(args) -> int:
    name = (args.controller or "uncontrolled").strip()
    names = controller_names()
    if name not in names:
        raise ValueError(f"unknown controller {name!r}; expected one of {', '.join(names)}")
    motion = load_record(args.record)
    if args.duration is not None:
        motion = motion.truncated(args.duration)
    structure = paper_building()
    exosystem = None if args.no_exosystem else paper_exosystem()
    sim = ShearFrameSim(structure)
    progress = sys.stderr.isatty()
    uncontrolled = sim.run_record(motion, exosystem=exosystem)
    if name == "uncontrolled":
        result, compare = uncontrolled, None
    else:
        result = sim.run_record(motion, controller=make_controller(name, structure), exosystem=exosystem,
                                progress=progress)
        compare = uncontrolled
    out = Path(args.output) if args.output else Path("recordings") / f"{_safe(name)}_{_safe(motion.name)}.rrd"
    start = time.perf_counter()
    save_run(out, result, uncontrolled=compare, exaggeration=args.exaggeration, series_rate=args.series_rate)
    log_time = time.perf_counter() - start
    for run in (result, compare):
        if run is not None and run.diverged:
            print(f"warning: {run.controller} {run.divergence}", file=sys.stderr)
    size = out.stat().st_size
    sim_time = result.wall_time + (compare.wall_time if compare is not None else 0.0)
    print(f"wrote {out} ({size / 1e6:.1f} MB; {result.t.size} samples, simulated in {sim_time:.2f} s, "
          f"logged in {log_time:.2f} s)")
    print(f"open it with: rerun {out}")
    return 0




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
