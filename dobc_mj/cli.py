"""``dobc-mj``: one command, with a sub-command for every job of the testbed.

This module owns the command line: every sub-command's arguments, their checks and the printing. The work is
done by the library (``dobc_mj.jobs``, ``dobc_mj.evaluation``, ``dobc_mj.physics``, ``dobc_mj.viz``), which
never parses arguments.
"""
# ruff: noqa: E402 - the imports below load under a Ctrl-C handler (see _quiet_interrupt)

from __future__ import annotations

import argparse
import gc
import math
import multiprocessing
import os
import re
import signal
import sys
import threading
import time
from pathlib import Path


def _quiet_interrupt(signum, frame):  # Ctrl-C while the libraries below load (seconds): one line, status 130
    if multiprocessing.parent_process() is None:  # a worker process of ours says nothing: its parent reports
        print("\ndobc-mj: interrupted", file=sys.stderr)
    raise SystemExit(130)


_LOADING = threading.current_thread() is threading.main_thread() and (
    signal.getsignal(signal.SIGINT) is signal.default_int_handler)
if _LOADING:
    signal.signal(signal.SIGINT, _quiet_interrupt)

import numpy as np

from dobc_mj.atomic import check_output_file, check_output_folder, write_json, write_text

from dobc_mj.control.observer_design import (
    DEFAULT_MARGIN,
    INTERPRETATIONS,
    ObserverDesignError,
    SolverUnavailableError,
    compare_designs,
    design_observer_gain,
    paper_observer_design,
)
from dobc_mj.control.registry import controller_names, family_names, is_controller_name, make_controller
from dobc_mj.evaluation.failures import DEFAULT_CRITERIA, FailureCriteria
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
    output_paths,
    parse_perturbation,
    run_suite,
    summarize,
    write_outputs,
)
from dobc_mj.evaluation.executors import DEFAULT_BACKEND, backend_names, make_executor
from dobc_mj.evaluation.episode import DEFAULT_SPEC
from dobc_mj.model.disturbance import DEFAULT_XI0, paper_exosystem
from dobc_mj.model.ground_motion import (
    FORMATS,
    MAX_ABS_ACCELERATION,
    RECORDS,
    G,
    ScaleTarget,
    is_generator_spec,
    list_records,
    load_record,
)
from dobc_mj.model.intensity import SPECTRUM_PERIODS
from dobc_mj.model.intensity import measures as intensity_measures
from dobc_mj.model.structure import BUILDINGS, paper_building
from dobc_mj.viz import EXAGGERATION

if _LOADING:  # loaded: Ctrl-C raises KeyboardInterrupt again, which main() reports
    signal.signal(signal.SIGINT, signal.default_int_handler)

__all__ = ["main", "build_parser"]


# ---------------------------------------------------------------------------------------------- argument checks
#: Most physics steps one run may take (duration / timestep): the arrays of a run grow with it (~1 GB here).
MAX_PHYSICS_STEPS = 5_000_000


def _finite_positive(option: str, value, *, unit: str = "") -> float | None:
    """``value`` as a float > 0 and finite (None stays None), else ValueError naming ``option``."""
    if value is None:
        return None
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{option} must be a finite number > 0{f' ({unit})' if unit else ''}, got {value!r}")
    return v


def _timing(timestep, control_period, duration=None) -> None:
    """The physics step, the control period (a whole multiple of the step) and the run length, checked."""
    h = _finite_positive("--timestep", timestep, unit="s")
    dc = _finite_positive("--control-period", control_period, unit="s")
    if dc is not None:
        sub = round(dc / h)
        if sub < 1 or abs(sub * h - dc) > 1e-9 * dc:
            raise ValueError(f"--control-period {dc:g} s must be a whole multiple (1, 2, ...) of --timestep {h:g} s")
    if duration is not None and duration / h > MAX_PHYSICS_STEPS:
        raise ValueError(f"{duration:g} s at --timestep {h:g} s is {duration / h:.3g} physics steps; at most "
                         f"{MAX_PHYSICS_STEPS:,} are allowed (pass a larger --timestep or a shorter --duration)")


def _record(record, duration):
    """The ground motion of ``--record``, truncated to ``--duration`` (> 0) when given."""
    duration = _finite_positive("--duration", duration, unit="s")
    if not str(record).strip():
        raise ValueError("--record: empty name; pass a shipped record name or a file")
    motion = load_record(record)
    if duration is not None:
        motion = motion.truncated(duration)
    return motion


def _output_file(option: str, path, *, suffix: str | None = None) -> Path | None:
    return None if path is None else check_output_file(path, option, suffix=suffix)


def _output_folder(option: str, path) -> Path | None:
    return None if path is None else check_output_folder(path, option)


def _xi0(text: str) -> tuple[float, ...]:
    try:
        xi0 = tuple(float(x) for x in str(text).split(","))
    except ValueError:
        raise ValueError(f"--xi0 must be comma-separated numbers, got {text!r}") from None
    if not all(math.isfinite(x) for x in xi0):
        raise ValueError(f"--xi0 must be finite numbers, got {text!r}")
    try:
        paper_exosystem(np.asarray(xi0))
    except ValueError as exc:
        raise ValueError(f"--xi0 {text!r}: {exc}") from None
    return xi0


# ---------------------------------------------------------------------------------------------- records, validate
def _write_json(path: str | None, payload: dict) -> None:
    if path:
        print(f"wrote {write_json(path, payload, default=float)}")


# ---------------------------------------------------------------------------------------------- record options
def add_record_options(p) -> None:
    """The options of every sub-command that takes a record by name, path or generator spec (one definition)."""
    g = p.add_argument_group("record options (for a record given by path; applied to every record)")
    g.add_argument("--format", default=None, choices=list(FORMATS), help="force a file format (default: detected "
                   "from the content)")
    g.add_argument("--dt", type=float, default=None, metavar="S", help="time step of a one-column file, s")
    g.add_argument("--units", default=None, metavar="UNIT",
                   help="acceleration unit when the file declares none: g, m/s^2 or cm/s^2")
    g.add_argument("--max-accel", type=float, default=None, metavar="G",
                   help=f"plausibility bound on every sample, g (default {MAX_ABS_ACCELERATION / G:g})")
    g.add_argument("--scale-to", default=None, metavar="TARGET",
                   help="scale each record to a target: pga=0.3g, sa:T1=0.4g (T1: the paper building's "
                   "fundamental period) or sa:<T s>=<a>")


def split_records(text: str) -> list[str]:
    """Split a comma list of records, keeping a generator spec's own ``key=value`` items with it
    (``kt:seed=1,pga=0.3g,elcentro`` → ``["kt:seed=1,pga=0.3g", "elcentro"]``)."""
    out: list[str] = []
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        if out and "=" in item and ":" not in item.split("=", 1)[0] and is_generator_spec(out[-1].split("?")[0]):
            out[-1] += "," + item
        else:
            out.append(item)
    if not out:
        raise ValueError("--records: empty list")
    return out


def record_arg(args, record: str) -> str:
    """``record`` with the record options of ``args`` attached (``NAME?dt=..&units=..``), so that every layer
    and worker process loads it the same way. The options are checked here; the record itself is loaded (once)
    by the command or job before any simulation starts."""
    opts = []
    for key, value in (("dt", args.dt), ("units", args.units), ("format", args.format),
                       ("max_accel", args.max_accel)):  # fmt: skip
        if value is not None:
            opts.append(f"{key}={value!r}" if isinstance(value, float) else f"{key}={value}")
    if args.dt is not None and not (args.dt > 0 and args.dt < float("inf")):
        raise ValueError(f"--dt must be a positive time step in s, got {args.dt!r}")
    if args.max_accel is not None and not (args.max_accel > 0):
        raise ValueError(f"--max-accel must be a positive bound in g, got {args.max_accel!r}")
    if args.scale_to:
        target = ScaleTarget.parse(args.scale_to)
        T1 = float(paper_building().modal().periods.max())
        period = target.resolved_period(T1)
        text = f"pga={target.value:.12g}m/s^2" if period is None else f"sa:{period:.12g}={target.value:.12g}m/s^2"
        opts.append(f"scale_to={text}")
    return f"{record}?{'&'.join(opts)}" if opts else str(record)


def _cmd_records(args) -> int:
    if args.measures is not None:
        return _cmd_measures(args)
    rows = list_records()
    if args.json:
        _write_json(args.json, {"records": rows})
    print(f"{'name':<20}{'dt s':>9}{'duration s':>12}{'PGA g':>9}  source")
    for r in rows:
        print(f"{r['name']:<20}{r['dt']:>9.5g}{r['duration']:>12.2f}{r['pga_g']:>9.4f}  {r['title']}; {r['source']}")
    return 0


def _cmd_measures(args) -> int:
    names = list(RECORDS) if args.measures == "all" else split_records(args.measures)
    T1 = float(paper_building().modal().periods.max())
    periods = sorted(set(SPECTRUM_PERIODS) | {round(T1, 4)})
    rows = []
    for name in names:
        motion = load_record(record_arg(args, name))
        m = intensity_measures(motion, periods)
        rows.append({"record": name, "name": motion.name, "npts": motion.npts, "dt": motion.dt,
                     "duration": motion.duration, **m, "T1": T1})  # fmt: skip
    if args.json:
        _write_json(args.json, {"measures": rows})
    print(f"{'record':<24}{'PGA g':>8}{'PGV m/s':>9}{'PGD m':>8}{'Ia m/s':>8}{'D5-95 s':>9}  "
          + "".join(f"{'Sa(' + format(T, 'g') + ')':>11}" for T in periods) + "   (Sa in g, 5 %)")  # fmt: skip
    for r in rows:
        print(f"{r['record'][:23]:<24}{r['pga_g']:>8.4f}{r['pgv']:>9.4f}{r['pgd']:>8.4f}{r['arias']:>8.4f}"
              f"{r['d5_95']:>9.3f}  " + "".join(f"{r['sa_g'][float(T)]:>11.4f}" for T in periods))  # fmt: skip
    print(f"T1 = {T1:.4f} s is the paper building's fundamental period.")
    return 0


def _cmd_validate_study(args) -> int:
    from dobc_mj.physics.validate import STUDY_FRAMES, STUDY_INTEGRATORS, format_study_markdown, integrator_study
    from dobc_mj.viz.figures import save_figure, validation_study_figure

    frames = _csv_choices(args.frames, STUDY_FRAMES, "--frames") if args.frames else STUDY_FRAMES
    integrators = _csv_choices(args.integrators, STUDY_INTEGRATORS, "--integrators") if args.integrators else STUDY_INTEGRATORS
    steps = None
    if args.steps:
        try:
            steps = tuple(float(x) * 1e-3 for x in args.steps.split(","))
        except ValueError:
            raise ValueError(f"--steps must be comma-separated step sizes in ms, got {args.steps!r}") from None
        if any(not h > 0 for h in steps):
            raise ValueError(f"--steps must be positive, got {args.steps!r}")
    motion = load_record(record_arg(args, args.record))
    duration = None if args.duration == 0 else (args.duration or 10.0)
    kwargs = {"timesteps": steps} if steps else {}
    opensees = {"auto": None, "yes": True, "no": False}[args.opensees]
    study = integrator_study(motion, duration=duration, frames=frames, integrators=integrators, opensees=opensees,
                             progress=lambda msg: print("  " + msg, file=sys.stderr), **kwargs)  # fmt: skip
    table = format_study_markdown(study)
    print(table)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    (out / "validation_study.md").write_text(table + "\n")
    save_figure(validation_study_figure(study), out / "validation_study.png")
    _write_json(str(out / "validation_study.json"), study)
    print(f"wrote {out / 'validation_study.md'} and {out / 'validation_study.png'}")
    _write_json(args.json, study)
    return 0


def _csv_choices(text: str, allowed, option: str) -> tuple:
    items = tuple(x.strip() for x in text.split(",") if x.strip())
    bad = [x for x in items if x not in allowed]
    if bad or not items:
        raise ValueError(f"{option}: unknown {', '.join(bad) or 'empty list'}; choose from {', '.join(allowed)}")
    return items


def _cmd_validate(args) -> int:
    if args.study:
        return _cmd_validate_study(args)
    from dobc_mj.physics.validate import format_validation, validate

    _timing(args.timestep, None)
    json_path = _output_file("--json", args.json)
    motion = _record(record_arg(args, args.record), args.duration)
    _timing(args.timestep, None, motion.duration)
    v = validate(motion=motion, timestep=args.timestep)
    print(format_validation(v))
    _write_json(json_path, v)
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
        "the plant perturbed by -25 % and +50 % (M, C, K / K, C / M); writes figures equivalent to Fig. 1-5, "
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
    p.add_argument("--no-realism", action="store_true",
                   help="skip the realism section (DOBC+TSMC with actuator capacity, lag, delay and sensor noise)")
    p.add_argument("--building", default="paper", choices=tuple(BUILDINGS),
                   help="simulated building: the paper's linear frame (default) or a hysteretic variant; the "
                   "controller keeps the linear model")
    p.add_argument("--json", metavar="FILE", help="also copy summary.json to FILE")
    add_record_options(p)
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: CPU count)")
    add_backend_arguments(p)
    p.set_defaults(func=_cmd_paper)
    return p


def _cmd_paper(args) -> int:
    xi0 = _xi0(args.xi0)
    _timing(args.timestep, args.control_period)
    _finite_positive("--force-limit", args.force_limit, unit="N")
    out = _output_folder("-o/--output", args.output)
    if not args.no_replays:
        _output_folder("--recordings", args.recordings)
    json_path = _output_file("--json", args.json)
    record = record_arg(args, args.record)
    motion = _record(record, args.duration)
    _timing(args.timestep, args.control_period, motion.duration)
    with make_executor(args.backend, args.workers, address=args.address) as executor:
        # the workers load MuJoCo and the kernels while this process does (and then checks the configuration)
        executor.start(preload=("dobc_mj.jobs.paper",))
        from dobc_mj.jobs.paper import PaperConfig, run_paper

        config = PaperConfig(record=record, duration=args.duration, timestep=args.timestep,
                             control_period=args.control_period, observer=args.observer, xi0=xi0,
                             force_limit=args.force_limit, replays=not args.no_replays, building=args.building,
                             **({"sweep": ()} if args.no_sweep else {}),
                             **({"realism": None} if args.no_realism else {}))  # fmt: skip
        print(f"dobc-mj paper: writing into {out.resolve()}")
        summary = run_paper(config, out, recordings=args.recordings, progress=True, executor=executor)
    print()
    for c in summary["claims"]:
        print(f"[{c['verdict']}] {c['claim']}\n    {c['measured']}")
    print()
    print(f"report:  {out / 'report.md'}")
    print(f"summary: {out / 'summary.json'}")
    if summary["figures"]:
        print(f"figures: {', '.join(str(out / f) for f in summary['figures'].values())}")
    for r in summary.get("recordings", []):
        print(f"replay:  rerun {r}")
    print(f"done in {summary['wall_time_s']:.1f} s")
    if json_path is not None:
        write_text(json_path, (out / "summary.json").read_text())
        print(f"wrote {json_path}")
    for extra, why in summary["failed_extras"].items():
        print(f"dobc-mj paper: error: the {extra} could not be written ({why}); the results are in {out}",
              file=sys.stderr)
    return EXIT_ERROR if summary["failed_extras"] else 0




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
        raise ValueError(f"--theta must be comma-separated numbers, got {args.theta!r}") from None
    _finite_positive("--margin", args.margin)
    json_path = _output_file("--json", args.json)
    try:
        ours = design_observer_gain(
            Theta=theta, interpretation=args.interpretation, margin=args.margin, solver=args.solver
        )
    except (ValueError, SolverUnavailableError):  # bad arguments (Theta, margin, solver): exit 2 through main
        raise
    except ObserverDesignError as exc:  # the LMIs have no solution or the certificate fails: the result fails
        print(f"dobc-mj design-observer: the design fails: {exc}", file=sys.stderr)
        return 1
    paper = paper_observer_design(interpretation=args.interpretation)
    cmp_ = compare_designs(ours, paper)
    print(ours.summary())
    print()
    print(paper.summary())
    print()
    print(cmp_.table())
    if json_path is not None:
        write_json(json_path, {"ours": ours.to_dict(), "paper": paper.to_dict(), "comparison": cmp_.to_dict()})
        print(f"wrote {json_path}")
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
    if (placement or "ground") == "amd":  # the active mass damper's own parameters
        fields |= dict(amd_mass_ratio=args.amd_mass_ratio, amd_frequency=args.amd_frequency, stroke=args.amd_stroke)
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
    unknown = [c for c in ctrls if not is_controller_name(c)]
    if unknown:
        raise ValueError(f"--controllers: unknown {', '.join(map(repr, unknown))}; expected some of {', '.join(names)}")
    protocol = None if args.protocol is None else PROTOCOLS[args.protocol]
    if args.perturbations is None:
        args.perturbations = "nominal" if protocol is not None else ",".join(x.label.replace(" ", "")
                                                                             for x in DEFAULT_PERTURBATIONS)
    tail = args.tail if args.tail is not None else (protocol.tail if protocol is not None else DEFAULT_TAIL)
    devices, sensors = _devices_and_sensors(args, protocol)
    pert_items = _csv_list(args.perturbations, "perturbations")
    perts = []
    for item in pert_items:
        try:
            perts += list(PERTURBATION_PRESETS.values()) if item.lower() == "all" else [parse_perturbation(item)]
        except ValueError as exc:
            raise ValueError(f"--perturbations: {exc}") from None
    perts = list(dict.fromkeys(perts))
    try:
        scales = [float(s) for s in _csv_list(args.scales, "scales")]
    except ValueError as exc:
        raise ValueError(f"--scales must be a comma list of numbers, got {args.scales!r}") from exc
    if not all(math.isfinite(s) for s in scales):
        raise ValueError(f"--scales must be finite numbers, got {args.scales!r}")
    _finite_positive("--duration", args.duration, unit="s")
    _timing(args.timestep, args.control_period)
    _finite_positive("--force-limit", args.force_limit, unit="N")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be at least 1, got {args.workers}")
    out = _output_folder("-o/--output", args.output)
    json_path = _output_file("--json", args.json)
    records = [record_arg(args, r) for r in split_records(args.records)]
    for r in records:
        motion = _record(r, args.duration)
        _timing(args.timestep, args.control_period, motion.duration)
    start = time.perf_counter()
    every = args.controllers.strip().lower() == "all"  # run_suite keeps those that can drive the devices
    rows = run_suite(None if every else ctrls, records, scales, perts, duration=args.duration,
                     workers=args.workers, progress=not args.no_progress, disturbance=not args.no_disturbance,
                     timestep=args.timestep, control_period=args.control_period,
                     force_limit=args.force_limit, force_ratio=_force_ratio(args.force_ratio), tail=tail,
                     criteria=_failure_criteria(args), backend=args.backend, address=args.address,
                     building=args.building, cases=None if protocol is None else protocol.cases, devices=devices,
                     sensors=sensors)  # fmt: skip
    if devices is not None:
        print(f"devices (every controller): {devices.describe()}")
    elapsed = time.perf_counter() - start
    print(format_table(rows))
    counts = divergence_counts(rows)
    fails = failure_counts(rows)
    print(f"\n{len(rows)} runs in {elapsed:.1f} s; failures: "
          + "; ".join(f"{c} {', '.join(f'{k} {n}' for k, n in f.items()) or 'none'}" for c, f in fails.items()))
    if json_path is not None:  # the results, before the figure (an extra) can fail
        payload = {"rows": rows, "summary": summarize(rows), "divergences": counts, "failures": fails,
                   "files": {k: str(v) for k, v in output_paths(out).items()}, "elapsed_s": elapsed}  # fmt: skip
        write_json(json_path, payload)
        print(f"wrote {json_path}  (json)")
    from dobc_mj.viz.figures import save_compare_figure

    paths = write_outputs(rows, out, figure=save_compare_figure)
    for kind, p in paths.items():
        print(f"wrote {p}  ({kind})")
    errors = sum(r["status"] in ("error", "reference diverged") for r in rows)
    return 1 if errors else 0


def _force_ratio(text: str):
    if text.strip().lower() == "none":
        return None
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"--force-ratio must be a number or 'none', got {text!r}") from None


def add_backend_arguments(p) -> None:
    """``--backend`` and ``--address`` of every sweep (compare, paper, ida)."""
    p.add_argument("--backend", default=DEFAULT_BACKEND, choices=backend_names(),
                   help="where the episodes run: serial (this process), local (a process pool, default), ray "
                   "(a Ray cluster or a local Ray runtime; pip install \"dobc-mj[ray]\"), auto (Ray when a "
                   "cluster is reachable, else local). Results are the same on every backend")
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="Ray cluster address for --backend ray/auto (e.g. auto, ray://head:10001; default: "
                   "start a local Ray runtime)")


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
    fams = "".join(f", {f}:PATH" for f in family_names())
    p.add_argument("--controllers", default="all", metavar="LIST",
                   help=f"comma list of {', '.join(names)}{fams} (default all)")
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
    add_backend_arguments(p)
    p.add_argument("--no-disturbance", action="store_true", help="do not apply the exogenous disturbance ω0")
    p.add_argument("--timestep", type=float, default=1e-3, help="physics step, s (default 0.001)")
    p.add_argument("--control-period", type=float, default=DEFAULT_SPEC.control_period,
                   help=f"control period, s (default {DEFAULT_SPEC.control_period:g}, the env's)")
    p.add_argument("--force-ratio", default=str(DEFAULT_SPEC.force_ratio), metavar="R|none",
                   help=f"actuator capacity per storey, R × m_i g (default {DEFAULT_SPEC.force_ratio:g}, the env's; "
                   "'none': unlimited)")
    p.add_argument("--force-limit", type=float, default=None, help="actuator capacity of every storey, N "
                   "(replaces --force-ratio)")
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
    g.add_argument("--placement", "--devices", dest="placement", choices=("ground", "interstorey", "amd"),
                   default=None,
                   help="devices push each storey against the ground (default), sit between floors, or are one "
                        "active mass damper on the roof ('amd': drive it with --controllers lqr-amd; storey-force "
                        "controllers are mapped to the roof's force)")  # fmt: skip
    g.add_argument("--amd-mass-ratio", type=float, default=0.01, metavar="R",
                   help="AMD mass over the building's mass (with --devices amd; default 0.01)")
    g.add_argument("--amd-frequency", type=float, default=None, metavar="HZ",
                   help="frequency of the AMD's spring to the roof (with --devices amd; default: no spring)")
    g.add_argument("--amd-stroke", type=float, default=None, metavar="M",
                   help="AMD travel limit relative to the roof, m (with --devices amd; default: none)")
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
    p.add_argument("--building", default="paper", choices=tuple(BUILDINGS),
                   help="the plant: the paper's linear frame (default) or a hysteretic variant (adds J7-J10, "
                   "the ductility demand and the damage class)")
    p.add_argument("-o", "--output", default=DEFAULT_OUTPUT, help=f"output folder (default {DEFAULT_OUTPUT})")
    p.add_argument("--json", metavar="FILE", help="also write rows, summary and divergence counts as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_record_options(p)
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
    fams = "".join(f", {f}:PATH" for f in family_names())
    p.add_argument("--controller", default="dobc-tsmc", metavar="NAME",
                   help=f"controller: {', '.join(names)}{fams} (default dobc-tsmc)")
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
    add_record_options(p)
    p.set_defaults(func=_cmd_replay)
    return p


def _cmd_replay(args) -> int:
    from dobc_mj.physics.simulation import DEFAULT_TIMESTEP, ShearFrameSim
    from dobc_mj.viz.replay import save_run

    name = str(args.controller).strip()
    names = controller_names()
    if not is_controller_name(name):
        fams = "".join(f", {f}:PATH" for f in family_names())
        raise ValueError(f"unknown controller {name!r}; expected one of {', '.join(names)}{fams}")
    _finite_positive("--exaggeration", args.exaggeration)
    rate = _finite_positive("--series-rate", args.series_rate, unit="Hz")
    sample_rate = 1.0 / DEFAULT_TIMESTEP
    if rate is not None and rate > sample_rate:
        raise ValueError(f"--series-rate {rate:g} Hz is above the simulation's sample rate {sample_rate:g} Hz; "
                         "omit it to keep every sample")
    motion = _record(record_arg(args, args.record), args.duration)
    _timing(DEFAULT_TIMESTEP, None, motion.duration)
    out = Path(args.output) if args.output else Path("recordings") / f"{_safe(name)}_{_safe(motion.name)}.rrd"
    check_output_file(out, "-o/--output", suffix=".rrd")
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
    start = time.perf_counter()
    save_run(out, result, uncontrolled=compare, exaggeration=args.exaggeration, series_rate=rate)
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




# ---------------------------------------------------------------------------------------------- ida
def _floats(text: str, what: str) -> list[float]:
    try:
        return [float(x) for x in _csv_list(text, what)]
    except ValueError:
        raise ValueError(f"--{what} must be a comma list of numbers, got {text!r}") from None


def add_ida_parser(subparsers):
    """Register the ``ida`` sub-command."""
    from dobc_mj.evaluation.ida import DEFAULT_IDA_CONTROLLERS, DEFAULT_LIMIT_STATES, INTENSITY_MEASURES, HuntFill
    from dobc_mj.jobs.ida import DEFAULT_OUTPUT as IDA_OUTPUT

    d = HuntFill()
    p = subparsers.add_parser(
        "ida",
        help="incremental dynamic analysis (hunt-and-fill) and lognormal fragility curves per controller",
        description="Scales every record step by step (hunt-and-fill on the intensity measure, Vamvatsikos & "
        "Cornell 2002) until the peak drift ratio passes the last limit state or the run fails, for every "
        "controller; writes a tidy per-episode CSV (resumable: rerun the same command after an interruption), "
        "IDA curves with 16/50/84 %% fractiles, the median collapse intensity and fragility curves (lognormal, "
        "maximum likelihood).",
    )
    p.add_argument("--controllers", default=",".join(DEFAULT_IDA_CONTROLLERS), metavar="LIST",
                   help=f"comma list of controllers (default {','.join(DEFAULT_IDA_CONTROLLERS)})")
    p.add_argument("--records", default=",".join(DEFAULT_RECORDS), metavar="LIST",
                   help=f"comma list of record names or files (default {','.join(DEFAULT_RECORDS)})")
    p.add_argument("--im", default="pga", choices=tuple(INTENSITY_MEASURES), help="intensity measure (default pga, in g)")
    p.add_argument("--start", type=float, default=d.start, help=f"first intensity (default {d.start:g})")
    p.add_argument("--step", type=float, default=d.step, help=f"first hunt step (default {d.step:g})")
    p.add_argument("--step-increment", type=float, default=d.step_increment,
                   help=f"growth of the hunt step per run (default {d.step_increment:g})")
    p.add_argument("--max-runs", type=int, default=d.max_runs, help=f"episodes per curve at most (default {d.max_runs})")
    p.add_argument("--tolerance", type=float, default=d.tolerance,
                   help=f"relative width of the collapse bracket (default {d.tolerance:g})")
    p.add_argument("--limit-states", default=",".join(f"{x:g}" for x in DEFAULT_LIMIT_STATES), metavar="LIST",
                   help="peak drift ratios, increasing; the last is collapse (default 0.005,0.01,0.025)")
    p.add_argument("--duration", type=float, default=None, help="use only the first DURATION s of each record")
    p.add_argument("--no-disturbance", action="store_true", help="do not apply the exogenous disturbance ω0")
    p.add_argument("--force-limit", type=float, default=None, help="actuator capacity of every controller, N")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: CPU count)")
    add_backend_arguments(p)
    p.add_argument("-o", "--output", default=IDA_OUTPUT, help=f"output folder (default {IDA_OUTPUT})")
    p.add_argument("--fresh", action="store_true", help="discard the folder's table instead of resuming from it")
    p.add_argument("--json", metavar="FILE", help="also write the summary JSON to FILE")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_ida)
    return p


def _cmd_ida(args) -> int:
    from dobc_mj.evaluation.ida import HuntFill
    from dobc_mj.jobs.ida import TABLE_NAME, run_ida_job

    rule = HuntFill(start=args.start, step=args.step, step_increment=args.step_increment, max_runs=args.max_runs,
                    tolerance=args.tolerance, limit_states=tuple(_floats(args.limit_states, "limit-states")))
    ctrls = _csv_list(args.controllers, "controllers")
    records = _csv_list(args.records, "records")
    out = Path(args.output)
    start = time.perf_counter()
    try:
        with make_executor(args.backend, args.workers, address=args.address) as executor:
            payload = run_ida_job(ctrls, records, im=args.im, rule=rule, output=out, executor=executor,
                                  duration=args.duration, disturbance=not args.no_disturbance,
                                  force_limit=args.force_limit, fresh=args.fresh, progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"\ndobc-mj ida: interrupted; the finished episodes are in {out / TABLE_NAME} — run the same command "
              "again to resume", file=sys.stderr)
        return 130
    s = payload["summary"]
    print(f"{'controller':<14} {'episodes':>8}  median collapse {args.im}  " + "  ".join(
        f"θ@{100 * float(ls):g}%" for ls in s["limit_states"]))
    for c, cs in s["controllers"].items():
        med = cs["median_collapse_im"]
        thetas = [cs["limit_states"][f"{ls:g}"]["fragility"].get("theta") for ls in s["limit_states"]]
        print(f"{c:<14} {cs['episodes']:>8}  {'> traced' if med is None else f'{med:.3g}':>20}  "
              + "  ".join("—" if t is None else f"{t:.3g}" for t in thetas))
    print(f"\n{payload['episodes_run']} episodes run, {payload['episodes_resumed']} resumed from the table, "
          f"{time.perf_counter() - start:.1f} s")
    for kind, path in payload["files"].items():
        print(f"wrote {path}  ({kind})")
    if args.json:
        Path(args.json).write_text((out / "ida.json").read_text())


# ---------------------------------------------------------------------------------------------- train
def add_train_parser(subparsers):
    """Register the ``train`` sub-command (needs the optional 'rl' extra; imported only when it runs)."""
    from dobc_mj.jobs.train import ALGORITHMS, DEFAULT_OUTPUT as TRAIN_OUTPUT, TrainConfig

    d = TrainConfig()
    p = subparsers.add_parser(
        "train",
        help="train an RL policy (SAC or PPO) on the env and score it with compare on held-out records",
        description="Trains on a seeded distribution of training episodes (synthetic Kanai-Tajimi motions by "
        "default, random scale and plant perturbation, the env's normalised observation and drift-led reward), "
        "exports the policy as a numpy weights file (policy.npz: use it as --controllers policy:PATH), then scores "
        "it next to the baselines on held-out records with compare's machinery, at the same actuator capacity. "
        "Needs: pip install '.[rl]'. See docs/rl.md.",
    )
    p.add_argument("--algorithm", choices=ALGORITHMS, default=d.algorithm, help=f"default {d.algorithm}")
    p.add_argument("--steps", type=int, default=d.steps, help=f"training env steps (default {d.steps})")
    p.add_argument("--seed", type=int, default=d.seed, help=f"seed (default {d.seed})")
    p.add_argument("--synthetic", type=int, default=d.synthetic,
                   help=f"synthetic training motions (default {d.synthetic})")
    p.add_argument("--train-records", default="", metavar="LIST", help="comma list of real training records (default none)")
    p.add_argument("--eval-records", default=",".join(d.eval_records), metavar="LIST",
                   help=f"held-out records (default {','.join(d.eval_records)})")
    p.add_argument("--eval-duration", type=float, default=None, metavar="S", help="cut the evaluation records to S s")
    p.add_argument("--baselines", default=",".join(d.baselines), metavar="LIST",
                   help=f"controllers scored next to the policy (default {','.join(d.baselines)})")
    p.add_argument("--window", type=float, default=d.window, help=f"training episode length, s (default {d.window:g})")
    p.add_argument("--n-envs", type=int, default=d.n_envs, help=f"training envs (default {d.n_envs})")
    p.add_argument("--net", default=",".join(map(str, d.net)), metavar="LIST",
                   help=f"hidden layer sizes (default {','.join(map(str, d.net))})")
    p.add_argument("--normalize", action="store_true", help="VecNormalize the observations (baked into the file)")
    p.add_argument("--gamma", type=float, default=d.gamma, help=f"discount (default {d.gamma})")
    p.add_argument("--max-minutes", type=float, default=None, metavar="MIN", help="stop training after MIN minutes")
    p.add_argument("--workers", type=int, default=os.cpu_count(), help="evaluation worker processes")
    p.add_argument("--no-eval", action="store_true", help="train and export only")
    p.add_argument("-o", "--output", default=TRAIN_OUTPUT, help=f"output folder (default {TRAIN_OUTPUT})")
    p.set_defaults(func=_cmd_train)


def _cmd_train(args) -> int:
    from dobc_mj.jobs.train import TrainConfig, require_rl, train

    require_rl()
    try:
        net = tuple(int(x) for x in _csv_list(args.net, "net"))
    except ValueError as exc:
        raise ValueError(f"--net must be a comma list of layer sizes, got {args.net!r}") from exc
    config = TrainConfig(
        algorithm=args.algorithm, steps=args.steps, seed=args.seed, synthetic=args.synthetic,
        train_records=tuple(s.strip() for s in args.train_records.split(",") if s.strip()),
        eval_records=tuple(_csv_list(args.eval_records, "eval-records")), eval_duration=args.eval_duration,
        baselines=tuple(_csv_list(args.baselines, "baselines")), window=args.window, n_envs=args.n_envs, net=net,
        normalize=args.normalize, gamma=args.gamma, max_minutes=args.max_minutes,
    )  # fmt: skip
    command = "dobc-mj " + " ".join(sys.argv[1:]) if sys.argv and sys.argv[0].endswith(("dobc-mj", "cli.py")) else None
    result = train(config, args.output, workers=args.workers, progress=sys.stderr.isatty(), command=command,
                   evaluate=not args.no_eval)  # fmt: skip
    print(f"trained {config.algorithm} for {result['steps']} steps in {result['train_s']:.0f} s "
          f"({result['steps_per_s']:.0f} steps/s, env + update)")  # fmt: skip
    if "table" in result:
        print(result["table"])
    for kind, path in result["files"].items():
        print(f"wrote {path}  ({kind})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dobc-mj",
        description="MuJoCo testbed for seismic vibration control: the paper's four-storey shear frame under "
        "recorded ground motion, the DOBC+TSMC controller, baselines, a Gymnasium env and Rerun replays.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("records", help="list the shipped ground motions; --measures: their intensity measures",
                       description="List the shipped records (dt, duration, PGA, source), or with --measures the "
                       "intensity measures of records (shipped names, files of any supported format, generator "
                       "specs): PGA, PGV, PGD, Arias intensity, D5-95 and the 5 % pseudo-acceleration spectrum.")
    p.add_argument("--measures", nargs="?", const="all", default=None, metavar="NAME|PATH,...",
                   help="intensity measures of these records (default: every shipped record)")
    p.add_argument("--json", metavar="FILE", help="also write the list as JSON")
    add_record_options(p)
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
    add_record_options(p)
    # engine-validation study (dobc_mj.physics.validate.integrator_study)
    p.add_argument("--study", action="store_true",
                   help="integrators x time steps on the linear and hysteretic frames: error vs the exact / "
                   "independent ODE solution, convergence order, cost per step, the step needed for 1e-4 and "
                   "1e-6; plus OpenSees when installed. Writes a Markdown table, a figure and JSON to --output")
    p.add_argument("--frames", default=None, help="study: comma-separated frames (linear,bilinear,bouc-wen)")
    p.add_argument("--integrators", default=None, help="study: comma-separated MuJoCo integrators (default all four)")
    p.add_argument("--steps", default=None, help="study: comma-separated physics steps in ms (default 0.1,0.2,0.5,1,2,5,10)")
    p.add_argument("--opensees", choices=("auto", "yes", "no"), default="auto",
                   help="study: include OpenSees (Newmark average acceleration); auto = when installed")
    p.add_argument("-o", "--output", default="dobc-mj-output/validate", help="study: output folder")
    p.set_defaults(func=_cmd_validate)

    for add in (add_paper_parser, add_design_observer_parser, add_compare_parser, add_replay_parser,
                add_ida_parser, add_train_parser):
        add(sub)
    _add_debug_flag(parser, sub)
    return parser


#: Exit status of a command that failed on bad input or an error (argparse uses it too), and on Ctrl-C.
EXIT_ERROR, EXIT_INTERRUPTED = 2, 130
_NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d|inf|nan)", re.IGNORECASE)


def _join_negative_values(argv: list[str]) -> list[str]:
    """``--opt -8,10`` → ``--opt=-8,10``: argparse takes a value that starts with '-' but is not a plain
    number for an option, so comma lists and perturbations such as ``-25%MCK`` would fail as "expected one
    argument". No option of ours looks like a negative number, so the join is unambiguous."""
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if (a.startswith("--") and "=" not in a and a != "--" and i + 1 < len(argv)
                and _NEGATIVE_VALUE.match(argv[i + 1])):  # fmt: skip
            out.append(f"{a}={argv[i + 1]}")
            i += 2
        else:
            out.append(a)
            i += 1
    return out


def _add_debug_flag(parser: argparse.ArgumentParser, subparsers) -> None:
    """``--debug`` on the top-level parser and on every sub-command (before or after the command name)."""
    help_ = "show the full Python traceback when a command fails (default: one line)"
    parser.add_argument("--debug", action="store_true", help=help_)
    for sub in subparsers.choices.values():
        try:
            sub.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=help_)
        except argparse.ArgumentError:  # the sub-command defines it itself
            pass


def _one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line, with the OS error's file name where there is one."""
    if isinstance(exc, OSError) and exc.filename is not None:
        text = f"{exc.strerror or type(exc).__name__}: {exc.filename}"
    else:
        text = str(exc) or type(exc).__name__
        if isinstance(exc, (TypeError, KeyError, AttributeError, IndexError)):
            text = f"{type(exc).__name__}: {text}"
    return " ".join(text.split())


def main(argv: list[str] | None = None) -> int:
    """Run ``dobc-mj`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status.

    0 success; 1 the command ran but its result fails (a validation, a certificate, an episode in error);
    2 bad input or an error, reported as one line ``dobc-mj COMMAND: error: ...`` (the traceback with
    ``--debug``); 130 interrupted (Ctrl-C).
    """
    argv = _join_negative_values(list(sys.argv[1:] if argv is None else argv))
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2, already printed)
        return int(exc.code or 0)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    command = f"dobc-mj {args.command}"
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        if args.debug:
            raise
    except (SystemExit, GeneratorExit):
        raise
    except Exception as exc:  # noqa: BLE001 - every failure becomes one line; --debug shows the traceback
        if args.debug:
            raise
        print(f"{command}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_ERROR
    # Interrupted. The interrupted frames are gone with the exception: collecting them closes their progress
    # bars (which draw a last time) before the one line that says what happened.
    gc.collect()
    print(f"\n{command}: interrupted", file=sys.stderr)
    return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
