"""``dobc-mj compare``: every controller scored on the same episodes with the ASCE benchmark criteria.

An *episode* is (record, scale, perturbation): the plant is the paper building perturbed as asked, shaken by
the scaled record, with the exogenous disturbance ω0 of :func:`dobc_mj.model.disturbance.paper_exosystem` applied
(unless turned off). Every other setting — control period, actuator capacity, tail — is that of the shared
:class:`dobc_mj.evaluation.episode.EpisodeSpec`, whose defaults are the Gymnasium env's: a policy trained on
the env is scored here on the problem it was trained on. Every controller runs every episode with its design on the **nominal** building, and
each episode is also run uncontrolled: that run is the reference the criteria J1–J6, J13 are normalised by
(:func:`dobc_mj.evaluation.metrics.benchmark_criteria`). Episodes run in parallel processes; a task is a small picklable
:class:`EpisodeTask` and the worker builds the plant, the record and the controller (by name) itself.

Every run is classified by :func:`dobc_mj.evaluation.failures.classify_run` (after a free-vibration tail
appended to the record, default 10 s): a run that failed has ``status`` = its failure class (``"numerical"``
— it was stopped —, ``"structural"``, ``"not settling"``, ``"controller request"``), the class's time and
detail in ``failure_at_s`` / ``reason``, and **no criteria** (every J is None): it is reported, never scored. A
failure raised inside an episode (ValueError, ArithmeticError, RuntimeError) gives ``status == "error"``; an
uncontrolled reference that was stopped gives ``status == "reference diverged"`` for the controlled runs of
that episode (J None). A reference that is valid numerically but beyond the linear model's drift limit still
normalises the criteria (as in the benchmarks); the row's ``reference_status`` says so.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import math
from math import inf, nan
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dobc_mj.atomic import atomic_folder, check_output_folder
from dobc_mj.evaluation.failures import (DEFAULT_CRITERIA, FailureCriteria, RunAssessment, classify_run,
                                         settling_failure, tail_stats)
from dobc_mj.model.units import G
from dobc_mj.evaluation.metrics import (
    CRITERIA,
    HYSTERETIC_CRITERIA,
    ResponseMetrics,
    benchmark_criteria,
    hysteretic_criteria,
    response_metrics,
)
from dobc_mj.evaluation.episode import DEFAULT_SPEC, EpisodeSpec

__all__ = [
    "DEFAULT_RECORDS",
    "PERTURBATION_PRESETS",
    "DEFAULT_PERTURBATIONS",
    "ROW_FIELDS",
    "Perturbation",
    "EpisodeTask",
    "episode_motion",
    "run_episode",
    "parse_perturbation",
    "controller_names",
    "run_suite",
    "divergence_counts",
    "failure_counts",
    "summarize",
    "DEFAULT_TAIL",
    "FAILED_STATUSES",
    "Protocol",
    "PROTOCOLS",
    "format_table",
    "write_outputs",
    "output_paths",
    "jsonable",
]

#: The four classic far- and near-field records of the structural-control benchmarks.
DEFAULT_RECORDS = ("elcentro", "hachinohe", "northridge", "kobe")
#: Default free-vibration tail appended to every record, s (the response must decay: see failures.py).
DEFAULT_TAIL = 10.0
#: Labels of ``status`` for a run that completed but is not a valid result, or was stopped.
FAILED_STATUSES = ("numerical", "structural", "not settling", "controller request")
@dataclass(frozen=True)
class Protocol:
    """A named case set with its evaluation settings (see ``docs/criteria.md``).

    Attributes
    ----------
    name : str
    cases : tuple of (record, scale)
    tail : float, s — free vibration appended to every record (part of the evaluation window)
    capacity_ratio : float — force capacity of every device over the nominal building's weight W
    placement : str — of the devices (the same for every controller)
    reference : str — where the case set comes from
    """

    name: str
    cases: tuple
    tail: float
    capacity_ratio: float
    placement: str
    reference: str

    def devices(self, nominal) -> "object":
        """The :class:`~dobc_mj.model.devices.ActuatorSpec` of every run, for the nominal building."""
        from dobc_mj.model.devices import ActuatorSpec

        W = float(np.sum(np.diag(nominal.M))) * G
        return ActuatorSpec(capacity=self.capacity_ratio * W, placement=self.placement)


#: Preset case sets. ``asce``: the earthquakes and intensities of the ASCE structural-control benchmarks'
#: evaluation (Ohtori, Christenson, Spencer & Dyke 2004): El Centro 1940 (the benchmark's 50 s record) and
#: Hachinohe 1968 at 0.5, 1.0, 1.5 of their recorded intensity, Northridge 1994 and Kobe 1995 at 0.5 and 1.0.
PROTOCOLS = {
    "asce": Protocol(
        name="asce",
        cases=tuple((r, s) for r in ("elcentro-benchmark", "hachinohe") for s in (0.5, 1.0, 1.5))
        + tuple((r, s) for r in ("northridge", "kobe") for s in (0.5, 1.0)),
        tail=20.0,
        capacity_ratio=0.10,
        placement="ground",
        reference="Ohtori, Christenson, Spencer & Dyke (2004), J. Eng. Mech. 130(4):366-385",
    ),
}

#: Default output folder of the CLI.
DEFAULT_OUTPUT = "./dobc-mj-output/compare"


@dataclass(frozen=True)
class Perturbation:
    """A plant perturbation: the matrices in ``which`` scaled by 1 + ``factor`` (see ``Structure.perturbed``).

    Attributes
    ----------
    label : str
        Name used in tables (e.g. ``"-25% MCK"``).
    factor : float
        Relative change, > −1.
    which : {"MCK", "KC", "M"}
    """

    label: str
    factor: float
    which: str = "MCK"

    def __post_init__(self):
        which = str(self.which).upper()
        if which == "CK":
            which = "KC"
        if which not in {"MCK", "KC", "M"}:
            raise ValueError(f"perturbation {self.label!r}: 'which' must be one of MCK, KC, M; got {self.which!r}")
        factor = float(self.factor)
        if not (math.isfinite(factor) and factor > -1):
            raise ValueError(f"perturbation {self.label!r}: factor must be finite and > -1, got {self.factor!r}")
        object.__setattr__(self, "which", which)
        object.__setattr__(self, "factor", factor)

    def plant(self, nominal):
        """The perturbed :class:`~dobc_mj.model.structure.Structure` (``nominal`` itself when factor = 0)."""
        return nominal if self.factor == 0 else nominal.perturbed(self.factor, self.which)


def _label(factor: float, which: str) -> str:
    return "nominal" if factor == 0 else f"{100 * factor:+g}% {which}"


#: Named perturbations: the paper's −25 % / +50 % read as all of M, C, K; K and C only; M only.
PERTURBATION_PRESETS = {
    p.label: p
    for p in [Perturbation("nominal", 0.0, "MCK")]
    + [Perturbation(_label(f, w), f, w) for w in ("MCK", "KC", "M") for f in (-0.25, 0.5)]
}
#: Default of :func:`run_suite` and the CLI: nominal and the paper's perturbations of M, C and K together.
DEFAULT_PERTURBATIONS = tuple(PERTURBATION_PRESETS[k] for k in ("nominal", "-25% MCK", "+50% MCK"))

_PERTURBATION_RE = re.compile(r"^([+-]?\d+(?:\.\d*)?|[+-]?\.\d+)%(MCK|KC|CK|M)$", re.IGNORECASE)


def parse_perturbation(spec) -> Perturbation:
    """A :class:`Perturbation` from a preset name, a ``"±P%WHICH"`` string, a (label, factor, which) tuple.

    Strings ignore spaces and case: ``"nominal"``, ``"-25% MCK"``, ``"+50%kc"``, ``"+10%M"``.
    """
    if isinstance(spec, Perturbation):
        return spec
    if isinstance(spec, str):
        text = spec.replace(" ", "").replace("\u2212", "-")
        if text.lower() == "nominal":
            return PERTURBATION_PRESETS["nominal"]
        m = _PERTURBATION_RE.match(text)
        if m is None:
            raise ValueError(
                f"unknown perturbation {spec!r}: expected 'nominal' or '±P%WHICH' with WHICH in MCK, KC, M "
                f"(presets: {', '.join(PERTURBATION_PRESETS)})"
            )
        factor = float(m.group(1)) / 100.0
        which = {"CK": "KC"}.get(m.group(2).upper(), m.group(2).upper())
        return Perturbation(_label(factor, which), factor, which)
    try:
        label, factor, which = spec
    except (TypeError, ValueError):
        raise ValueError(f"a perturbation must be a name, a Perturbation or (label, factor, which); got {spec!r}")
    return Perturbation(str(label), factor, which)


# ---------------------------------------------------------------------------------------------- controllers
def controller_names() -> tuple[str, ...]:
    """Names accepted by ``--controllers``: every controller of :mod:`dobc_mj.control.registry`."""
    from dobc_mj.control.registry import controller_names as names

    return names()


# ---------------------------------------------------------------------------------------------- episodes
@dataclass(frozen=True)
class EpisodeTask:
    """One simulation, described by names and numbers only (picklable, hashable).

    Attributes
    ----------
    controller : str or None
        Controller name; None is the uncontrolled reference (stepped by ``mujoco.rollout``).
    record : str
        Record name or path for :func:`dobc_mj.model.ground_motion.load_record`.
    scale : float
        Factor applied to the record.
    perturbation : Perturbation
        Of the plant; the controller keeps the nominal building.
    duration : float or None, s
        Keep only the first ``duration`` s of the record.
    disturbance : bool
        Apply the exogenous disturbance ω0.
    xi0 : tuple of float or None
        ξ(0) of the exosystem (None: the default).
    timestep : float, s
        Physics step.
    control_period : float or None, s
        Control period (None: the physics step).
    force_limit : float, tuple or None, N
        Actuator saturation (one value or one per storey); replaces ``force_ratio``.
    force_ratio : float or None
        Saturation per storey as a fraction of the storey's weight m_i g (None with no ``force_limit``:
        unlimited).
    tail : float, s
        Free-vibration seconds appended to the record (zero ground acceleration) before scoring.
    criteria : FailureCriteria
        Thresholds of the failure classes.
    building : str
        Name in :data:`dobc_mj.model.structure.BUILDINGS` (``"paper"``, ``"paper-bilinear"``, …): the nominal
        plant; a hysteretic building adds J7–J10, the ductility demand and the damage class to the row.
    devices : ActuatorSpec or None
        The actuators (None: the paper's ideal ones, or ``force_limit``).
    sensors : SensorSpec or None
        The instruments of output-feedback controllers.

    The episode's defaults are those of :data:`~dobc_mj.evaluation.episode.DEFAULT_SPEC` (the env's).
    """

    controller: str | None
    record: str
    scale: float
    perturbation: Perturbation
    duration: float | None = DEFAULT_SPEC.duration
    disturbance: bool = DEFAULT_SPEC.disturbance
    xi0: tuple | None = DEFAULT_SPEC.xi0
    timestep: float = DEFAULT_SPEC.timestep
    control_period: float | None = DEFAULT_SPEC.control_period
    force_limit: float | tuple | None = DEFAULT_SPEC.force_limit
    force_ratio: float | None = DEFAULT_SPEC.force_ratio
    tail: float = DEFAULT_SPEC.tail
    criteria: FailureCriteria = DEFAULT_CRITERIA
    building: str = "paper"
    devices: object = None
    sensors: object = None

    @property
    def episode(self) -> tuple:
        """The key shared by a controlled run and its uncontrolled reference."""
        return (self.record, self.scale, self.perturbation.label, self.building)

    @property
    def spec(self) -> EpisodeSpec:
        """The :class:`~dobc_mj.evaluation.episode.EpisodeSpec` of this run."""
        return EpisodeSpec(record=self.record, scale=self.scale, perturbation=self.perturbation.factor,
                           which=self.perturbation.which, disturbance=self.disturbance, xi0=self.xi0,
                           control_period=self.timestep if self.control_period is None else self.control_period,
                           timestep=self.timestep, force_ratio=self.force_ratio, force_limit=self.force_limit,
                           duration=self.duration, tail=self.tail, devices=self.devices,
                           sensors=self.sensors)  # fmt: skip

    def reference(self) -> "EpisodeTask":
        """The uncontrolled run of the same episode."""
        return dataclasses.replace(self, controller=None)


@functools.lru_cache(maxsize=None)
def _nominal(building: str = "paper"):
    from dobc_mj.model.structure import building as named_building

    return named_building(building)


def _motion(record: str, scale: float, duration: float | None, tail: float = 0.0):
    return DEFAULT_SPEC.replace(record=record, scale=scale, duration=duration, tail=tail).motion()


def episode_motion(record: str, scale: float = 1.0, duration: float | None = None):
    """The ground motion of an episode: ``record`` scaled by ``scale``, truncated to ``duration`` s (cached)."""
    return _motion(str(record), float(scale), None if duration is None else float(duration))


@functools.lru_cache(maxsize=None)
def _controller(name: str, devices=None):
    """One controller per name (and AMD) and process (designs such as H∞ solve an LMI); reset before every
    run. With an active mass damper its spec is passed as the option ``devices`` (``lqr-amd`` is designed on
    it); other devices leave the designs alone."""
    from dobc_mj.control.registry import make_controller

    if devices is not None and devices.placement == "amd":
        return make_controller(name, _nominal(), devices=devices)
    return make_controller(name, _nominal())


def run_episode(task: EpisodeTask) -> dict:
    """Simulate ``task`` and reduce it to :class:`~dobc_mj.evaluation.metrics.ResponseMetrics` (runs in a worker).

    Returns
    -------
    dict
        ``metrics`` (ResponseMetrics or None), ``assessment`` (RunAssessment or None), ``wall_time`` (s,
        simulation only) and ``error`` (str or None).
    """
    from dobc_mj.physics.simulation import ShearFrameSim

    start = time.perf_counter()
    try:
        spec = task.spec
        nominal = _nominal(task.building)
        plant = task.perturbation.plant(nominal)
        motion = spec.motion()
        record_end = motion.duration - spec.tail
        ctrl = None if task.controller is None else _controller(task.controller, task.devices)
        if task.devices is not None:  # the devices carry their own capacity (the spec's force ratio does not apply)
            limits, capacity, T = None, task.devices.capacity, task.devices.command_map(plant.n)
        else:
            limits = spec.force_limits(nominal)
            capacity, T = limits, None
        sim = ShearFrameSim(plant, timestep=spec.timestep, force_limit=limits, devices=task.devices,
                            sensors=task.sensors)  # fmt: skip
        res = sim.run_record(motion, controller=ctrl, control_period=spec.control_period, exosystem=spec.exosystem())
        # The settling test needs the uncontrolled tail too: it is completed in _row, from the tail statistics.
        assessment = classify_run(res, capacity=capacity, criteria=task.criteria, command_map=T)
        tail = tail_stats(res, record_end, task.criteria.settle_window) if spec.tail > 0 and not res.diverged else None
        out = {"metrics": response_metrics(res), "assessment": assessment, "tail": tail, "wall_time": res.wall_time,
               "error": None}  # fmt: skip
        if plant.hysteresis is not None:  # ductility, energy (J7–J10) from the storeys' equilibrium forces
            from dobc_mj.evaluation.metrics import hysteretic_response

            out["hysteretic"] = hysteretic_response(res, plant)
        return out
    except (ValueError, ArithmeticError, RuntimeError) as exc:  # numerical failure: report, do not stop the suite
        return {"metrics": None, "assessment": None, "tail": None, "wall_time": time.perf_counter() - start,
                "error": f"{type(exc).__name__}: {exc}"}  # fmt: skip


def _execute(tasks: list[EpisodeTask], executor, progress: bool) -> dict:
    """``{task: run_episode(task)}`` computed by ``executor`` (:mod:`dobc_mj.evaluation.executors`)."""
    # Longest records first so that the workers are not left waiting on one long episode at the end.
    order = sorted(tasks, key=lambda k: -k.spec.motion().duration)
    results = executor.map(run_episode, order, desc="compare", unit="episode", progress=progress)
    return dict(zip(order, results))


#: Columns of a result row, in table order.
ROW_FIELDS = (
    "controller", "record", "scale", "perturbation", "factor", "which", "duration_s", "tail_s", "disturbance",
    *CRITERIA,
    "status", "failure_at_s", "failures", "reference_status", "diverged", "diverged_at_s", "diverged_storey", "reason",
    "peak_drift_ratio", "peak_acc_abs", "peak_inertial_base_shear", "peak_force", "peak_power", "wall_time_s",
    "building", *HYSTERETIC_CRITERIA, "peak_ductility", "damage",
)  # fmt: skip

#: Damage classes by the peak storey ductility demand μ = max |δ_i| / δ_y,i of a hysteretic building (the
#: testbed's choice, after the HAZUS ductility-based damage states): upper bounds of μ, in order.
DAMAGE_CLASSES = (("elastic", 1.0), ("slight", 2.0), ("moderate", 4.0), ("extensive", 8.0), ("complete", float("inf")))


def damage_class(mu: float) -> str:
    """The :data:`DAMAGE_CLASSES` name of a peak ductility demand ``mu``."""
    for name, upper in DAMAGE_CLASSES:
        if mu <= upper:
            return name
    return DAMAGE_CLASSES[-1][0]


def _row(name: str, task: EpisodeTask, out: dict, ref: dict) -> dict:
    p = task.perturbation
    m: ResponseMetrics | None = out["metrics"]
    row = {
        "controller": name, "record": task.record, "scale": float(task.scale), "perturbation": p.label,
        "factor": p.factor, "which": p.which, "duration_s": None, "tail_s": float(task.tail),
        "disturbance": bool(task.disturbance),
    }  # fmt: skip
    J = dict.fromkeys(CRITERIA)
    div = {"diverged": False, "diverged_at_s": None, "diverged_storey": None, "reason": None}
    a: RunAssessment | None = out.get("assessment")
    ref_a: RunAssessment | None = ref.get("assessment")
    if a is not None and out is not ref:  # the uncontrolled run is the yardstick of the settling test
        a = a.with_failure(settling_failure(out.get("tail"), task.criteria, ref.get("tail")))
    fail = {"failure_at_s": None, "failures": None,
            "reference_status": None if ref_a is None else ref_a.label}  # fmt: skip
    peaks = dict.fromkeys(("peak_drift_ratio", "peak_acc_abs", "peak_inertial_base_shear", "peak_force", "peak_power"))
    if m is None:
        status, div["reason"] = "error", out["error"]
    else:
        ref_m = ref["metrics"]
        row["duration_s"] = (ref_m.duration if ref_m is not None and not ref_m.diverged else m.duration) - task.tail
        peaks.update(
            peak_drift_ratio=float(np.max(m.peak_drift_ratio)), peak_acc_abs=float(np.max(m.peak_acc_abs)),
            peak_inertial_base_shear=m.peak_inertial_base_shear, peak_force=float(np.max(m.peak_U if m.peak_device_force is None else m.peak_device_force)),
            peak_power=m.peak_power,
        )  # fmt: skip
        if m.diverged:
            d = m.divergence
            div.update(diverged=True, diverged_at_s=float(d.time), diverged_storey=int(d.storey), reason=d.reason)
        if a is not None and not a.ok:  # classified, never scored
            status = a.label
            fail.update(failure_at_s=a.primary.time, failures=str(a))
            div["reason"] = a.primary.detail
        elif ref["metrics"] is None:
            status, div["reason"] = "error", f"uncontrolled reference failed: {ref['error']}"
        elif ref["metrics"].diverged:
            status, div["reason"] = "reference diverged", f"uncontrolled reference {ref['metrics'].divergence}"
        else:
            W = float(np.sum(np.diag(_nominal(task.building).M))) * G  # the nominal building's weight, as the benchmarks
            try:
                J = {k: float(v) for k, v in benchmark_criteria(m, ref["metrics"], weight=W).as_dict().items()}
                status = "ok"
                if ref_a is not None and not ref_a.ok:
                    div["reason"] = f"uncontrolled reference: {ref_a}"
            except ValueError as exc:  # e.g. an all-zero reference: the criteria are undefined, not a number
                status, div["reason"] = "error", f"criteria undefined: {exc}"
    hy = {"building": task.building} | dict.fromkeys((*HYSTERETIC_CRITERIA, "peak_ductility", "damage"))
    h_run, h_ref = out.get("hysteretic"), ref.get("hysteretic")
    if h_run is not None:
        mu = float(np.max(h_run.peak_ductility))
        failed = status in FAILED_STATUSES
        hy.update(peak_ductility=mu, damage="complete" if failed else damage_class(mu))
        if failed:
            hy.update(dict.fromkeys(HYSTERETIC_CRITERIA, inf))
        elif status == "ok" and h_ref is not None:
            try:
                hy.update(hysteretic_criteria(h_run, h_ref, None).as_dict())
            except ValueError as exc:
                hy.update(dict.fromkeys(HYSTERETIC_CRITERIA, nan), damage=f"{hy['damage']} ({exc})")
    return row | J | {"status": status} | fail | div | peaks | {"wall_time_s": float(out["wall_time"])} | hy


def run_suite(
    controllers=None,
    records=DEFAULT_RECORDS,
    scales=(1.0,),
    perturbations=DEFAULT_PERTURBATIONS,
    duration: float | None = None,
    workers: int | None = os.cpu_count(),
    progress: bool = True,
    *,
    disturbance: bool = True,
    xi0=None,
    timestep: float = DEFAULT_SPEC.timestep,
    control_period: float | None = DEFAULT_SPEC.control_period,
    force_limit=DEFAULT_SPEC.force_limit,
    force_ratio: float | None = DEFAULT_SPEC.force_ratio,
    backend=None,
    address: str | None = None,
    tail: float = DEFAULT_TAIL,
    criteria: FailureCriteria = DEFAULT_CRITERIA,
    building: str = "paper",
    cases=None,
    devices=None,
    sensors=None,
) -> list[dict]:
    """Run every (controller × record × scale × perturbation) episode and its uncontrolled reference.

    Parameters
    ----------
    controllers : sequence of str, optional
        Names of :func:`controller_names` or ``PREFIX:ARGUMENT`` of a controller family, e.g.
        ``"policy:runs/sac/policy.npz"`` (default all registered names). ``"uncontrolled"`` is scored from the reference
        run itself (J1–J6 = 1, J11 = J13 = 0).
    records : sequence of str
        Record names or paths (:func:`dobc_mj.model.ground_motion.load_record`).
    scales : sequence of float
        Factors applied to every record.
    perturbations : sequence
        Presets, ``"±P%WHICH"`` strings, :class:`Perturbation` or (label, factor, which) tuples.
    duration : float, s, optional
        Truncate every record (quick runs).
    workers : int, optional
        Worker processes of the local backend (default ``os.cpu_count()``; 1 runs in this process); CPUs of a
        local Ray runtime.
    progress : bool
        tqdm bar over episodes.
    disturbance : bool
        Apply the exogenous disturbance ω0 (paper's W, V) in every run, controlled and uncontrolled.
    xi0 : (4,) array_like, optional
        ξ(0) of the exosystem.
    timestep, control_period : float, s
        Physics step and control period (defaults: 1 ms and 5 ms, the episode spec's; None: the physics step).
    force_limit : float or (n,) sequence, N, optional
        Actuator saturation for every controller; replaces ``force_ratio``.
    force_ratio : float or None
        Saturation per storey as a fraction of its weight m_i g (default 0.5, the env's; None: unlimited).
    backend : str or Executor, optional
        Where the episodes run: a name of :func:`dobc_mj.evaluation.executors.backend_names` (default
        ``"local"``) or an open :class:`~dobc_mj.evaluation.executors.Executor` (kept open). The rows are
        the same bit for bit on every backend.
    address : str, optional
        Ray cluster address for ``backend="ray"`` / ``"auto"``.
    tail : float, s
        Free-vibration tail appended to every record (default :data:`DEFAULT_TAIL`; 0: none, and no settling
        check). The criteria's RMS windows include it, as the benchmarks' evaluation windows do.
    criteria : FailureCriteria
        Failure thresholds (drift-ratio validity limit, request share, settling test).
    building : str
        The nominal plant by name (:data:`dobc_mj.model.structure.BUILDINGS`); controllers are designed on its
        linear (initial-stiffness) model.
    cases : sequence of (record, scale), optional
        Run these record/scale pairs instead of ``records`` × ``scales`` (e.g. :data:`PROTOCOLS` ``["asce"]``).
    devices : ActuatorSpec, optional
        The actuators of every run, the same for every controller (None: the paper's ideal ones; see also
        ``force_limit``, which is a ground-reacting capacity).
    sensors : SensorSpec, optional
        The instruments read by output-feedback controllers (None: noiseless, undelayed).

    Notes
    -----
    With ``workers > 1`` the workers are *spawned*: they import the caller's main module, so a script must
    call this under ``if __name__ == "__main__":``.

    Returns
    -------
    list of dict
        One row per controlled run with the keys :data:`ROW_FIELDS` (see the module docstring for
        ``status``). Order: controllers, records, scales, perturbations as given.
    """
    from dobc_mj.control.registry import is_controller_name, required_placement

    names = controller_names()
    placement = "ground" if devices is None else devices.placement
    if controllers is None:  # every controller that can drive these devices
        names = tuple(c for c in names if required_placement(c) in (None, placement))
    controllers = list(dict.fromkeys(names if controllers is None else controllers))
    if not controllers:
        raise ValueError("no controller to compare")
    unknown = [c for c in controllers if not is_controller_name(c)]
    if unknown:
        raise ValueError(f"unknown controller(s) {', '.join(map(repr, unknown))}; expected some of {', '.join(names)}")
    for c in controllers:
        need = required_placement(c)
        if need not in (None, placement):
            raise ValueError(f"controller {c!r} drives devices with placement {need!r} but the devices are "
                             f"{placement!r}: give devices=ActuatorSpec(placement={need!r}) (--devices {need})")  # fmt: skip
    if cases is not None:
        cases = list(dict.fromkeys((str(r), float(sc)) for r, sc in cases))
        if not cases:
            raise ValueError("no (record, scale) case to run")
        records = list(dict.fromkeys(r for r, _ in cases))
        scales = list(dict.fromkeys(sc for _, sc in cases))
    records = list(dict.fromkeys(str(r) for r in records))
    scales = list(dict.fromkeys(float(s) for s in scales))
    if cases is None:
        cases = [(r, sc) for r in records for sc in scales]
    if devices is not None and force_limit is not None:
        raise ValueError("give the capacity either as force_limit or in devices (ActuatorSpec.capacity), not both")
    if devices is not None:
        devices.check(float(timestep))
    if sensors is not None:
        sensors.check(float(timestep))
    perts = [parse_perturbation(p) for p in perturbations]
    for what, seq in (("record", records), ("scale", scales), ("perturbation", perts)):
        if not seq:
            raise ValueError(f"no {what} to run")
    labels = [p.label for p in perts]
    if len(set(labels)) != len(labels):
        raise ValueError(f"perturbation labels must be distinct, got {labels}")
    if duration is not None and not (math.isfinite(float(duration)) and float(duration) > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    h = float(timestep)
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"timestep must be a positive number of seconds, got {timestep!r}")
    if control_period is not None:
        sub = round(float(control_period) / h)
        if sub < 1 or abs(sub * h - float(control_period)) > 1e-9 * float(control_period):
            raise ValueError(f"control period {control_period} s must be a whole multiple of the timestep {h} s")
    for r, s in cases:  # fail early (and in this process) on a bad record, scale or duration
        _motion(r, s, None if duration is None else float(duration), float(tail))
    for c in controllers:  # fail early on a family name whose file does not load (e.g. a missing policy)
        if ":" in c:
            from dobc_mj.control.registry import make_controller

            make_controller(c, _nominal())
    if not (math.isfinite(float(tail)) and float(tail) >= 0):
        raise ValueError(f"tail must be a number of seconds >= 0, got {tail!r}")
    if not isinstance(criteria, FailureCriteria):
        raise ValueError(f"criteria must be a FailureCriteria, got {type(criteria).__name__}")
    workers = max(1, int(os.cpu_count() or 1) if workers is None else int(workers))
    common = dict(duration=None if duration is None else float(duration), disturbance=bool(disturbance),
                  xi0=None if xi0 is None else tuple(float(x) for x in np.ravel(xi0)), timestep=float(timestep),
                  control_period=None if control_period is None else float(control_period),
                  force_limit=_force_limit(force_limit), force_ratio=None if force_ratio is None else float(force_ratio),
                  tail=float(tail), criteria=criteria, building=str(building), devices=devices,
                  sensors=sensors)  # fmt: skip
    _nominal(str(building))  # fail early on an unknown building
    EpisodeTask(None, *cases[0], perts[0], **common).spec  # validates the settings before any run
    plan = [(c, EpisodeTask(c, r, s, p, **common)) for c in controllers for r, s in cases for p in perts]
    refs = {t.episode: t.reference() for _, t in plan}
    tasks = list(refs.values()) + [t for c, t in plan if c != "uncontrolled"]
    from dobc_mj.evaluation.executors import Executor, make_executor

    if isinstance(backend, Executor):
        results = _execute(tasks, backend, progress)
    else:
        with make_executor(backend, min(workers, len(tasks)), address=address) as executor:
            results = _execute(tasks, executor, progress)
    rows = []
    for c, t in plan:
        ref = results[refs[t.episode]]
        rows.append(_row(c, t, ref if c == "uncontrolled" else results[t], ref))
    return rows


def _force_limit(value):
    if value is None:
        return None
    F = np.ravel(np.asarray(value, float))
    return float(F[0]) if F.size == 1 else tuple(float(x) for x in F)


# ---------------------------------------------------------------------------------------------- reports
def divergence_counts(rows: list[dict]) -> dict[str, int]:
    """Number of runs stopped (numerically diverged) per controller (every controller appears, possibly 0)."""
    out: dict[str, int] = {}
    for r in rows:
        out[r["controller"]] = out.get(r["controller"], 0) + bool(r["diverged"])
    return out


def failure_counts(rows: list[dict]) -> dict[str, dict[str, int]]:
    """Per controller, the number of runs of each failure class (only the classes that occurred)."""
    out: dict[str, dict[str, int]] = {}
    for r in rows:
        mine = out.setdefault(r["controller"], {})
        if r["status"] != "ok":
            mine[r["status"]] = mine.get(r["status"], 0) + 1
    return out


def _failure_label(counts: dict[str, int]) -> str:
    """``"structural ×2, numerical ×1"``: the classes, most severe first."""
    order = {k: i for i, k in enumerate(FAILED_STATUSES + ("reference diverged", "error"))}
    return ", ".join(f"{k} ×{n}" for k, n in sorted(counts.items(), key=lambda kv: order.get(kv[0], 99)))


def summarize(rows: list[dict]) -> list[dict]:
    """Per controller: episode counts and, as in the benchmarks, the worst (max) of each J over *all* episodes.

    A failed, stopped or errored episode dominates the worst case: as soon as one episode of a controller is
    not ``ok``, its ``max_J*`` are ``inf`` and ``worst`` names the failures (e.g. ``"structural ×2"``);
    otherwise ``worst`` is ``"ok"`` and ``max_J*`` the max over the episodes.
    """
    out = []
    for name in dict.fromkeys(r["controller"] for r in rows):
        mine = [r for r in rows if r["controller"] == name]
        ok = [r for r in mine if r["status"] == "ok"]
        counts = failure_counts(mine)[name]
        s = {"controller": name, "episodes": len(mine), "ok": len(ok),
             "diverged": sum(bool(r["diverged"]) for r in mine),
             "failed": sum(r["status"] in FAILED_STATUSES for r in mine),
             "errors": sum(r["status"] in ("error", "reference diverged") for r in mine),
             "worst": _failure_label(counts) if counts else "ok"}  # fmt: skip
        for k in CRITERIA:
            s[f"max_{k}"] = float("inf") if counts else max((r[k] for r in ok), default=None)
        out.append(s)
    return out


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        if math.isnan(v):
            return "n/a"  # undefined (an error or a diverged reference): the row's status says why
        return f"{v:.4g}"
    return str(v)


def _markdown(header: list[str], body: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(_fmt(v) for v in line) + " |" for line in body]
    return "\n".join(lines)


def format_table(rows: list[dict], *, summary: bool = True) -> str:
    """Markdown: the per-controller summary (optional) and one line per run."""
    parts = []
    if summary:
        summ = summarize(rows)
        header = ["controller", "episodes", "ok", "worst"] + [f"max {k}" for k in CRITERIA]
        body = []
        for s in summ:  # a failed episode dominates: the worst case is the failure, not a number
            js = [s[f"max_{k}"] if s["worst"] == "ok" else "—" for k in CRITERIA]
            body.append([s["controller"], s["episodes"], s["ok"], s["worst"], *js])
        parts.append(_markdown(header, body))
    header = ["controller", "record", "scale", "perturbation", *CRITERIA, "status", "wall s"]
    body = []
    for r in rows:
        status = r["status"]
        if status != "ok":
            at = r["failure_at_s"] if r["failure_at_s"] is not None else r["diverged_at_s"]
            status = f"{status}{'' if at is None else f' at {at:.2f} s'}: {r['reason']}"
        elif r["reference_status"] not in (None, "ok"):
            status = f"ok (uncontrolled: {r['reference_status']})"
        js = [r[k] if r["status"] == "ok" else "—" for k in CRITERIA]  # a failed run is not scored: see status
        body.append([r["controller"], r["record"], r["scale"], r["perturbation"], *js, status,
                     r["wall_time_s"]])  # fmt: skip
    parts.append(_markdown(header, body))
    return "\n\n".join(parts)


def _csv_value(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)  # round-trips exactly ('inf' included); undefined is empty
    return str(v)


def write_outputs(rows: list[dict], folder, figure=None) -> dict[str, Path]:
    """Write ``compare.md`` (summary + table), ``compare.csv`` (every column) and, given ``figure``, ``compare.png``.

    Parameters
    ----------
    figure : callable, optional
        ``figure(rows, path)`` draws the criteria figure (the CLI passes :func:`dobc_mj.viz.figures.save_compare_figure`;
        the evaluation layer itself draws nothing).

    Returns
    -------
    dict
        ``{"markdown": Path, "csv": Path, "figure": Path}`` (no ``"figure"`` without ``figure``).
    """
    if not rows:
        raise ValueError("write_outputs: no rows to write")
    folder = check_output_folder(folder, "compare output folder")
    paths = output_paths(folder)
    r0 = rows[0]
    counts = divergence_counts(rows)
    md = [
        "# Controller comparison: ASCE benchmark criteria",
        "",
        "Criteria as defined in docs/criteria.md (Ohtori et al. 2004): J1–J6 normalised by the uncontrolled run "
        "of the same episode (J < 1: response reduced), J11 peak force / W, J13 peak power / (ḋ_max,unc · W), "
        "W the nominal building's weight. A failed run (numerical, structural, not settling, controller "
        "request: docs/criteria.md) is reported by its class, never scored; a failed episode dominates the "
        "worst case of the summary.",
        "",
        f"Exogenous disturbance ω0: {'on' if r0['disturbance'] else 'off'}; free-vibration tail {r0['tail_s']:g} s. "
        f"Runs stopped per controller: {', '.join(f'{c} {n}' for c, n in counts.items())}.",
        "",
        format_table(rows),
        "",
    ]
    failure = None
    with atomic_folder(folder) as tmp:  # the results first; the figure is an extra that may fail alone
        (tmp / paths["markdown"].name).write_text("\n".join(md))
        with (tmp / paths["csv"].name).open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(ROW_FIELDS)
            for r in rows:
                w.writerow([_csv_value(r[k]) for k in ROW_FIELDS])
        if figure is not None:
            try:
                figure(rows, tmp / paths["figure"].name)
            except Exception as exc:  # noqa: BLE001 - reported below, after the results are in place
                failure = exc
    if figure is None or failure is not None:
        del paths["figure"]
    if failure is not None:
        raise RuntimeError(f"the figure could not be drawn ({type(failure).__name__}: {failure}); "
                           f"{paths['markdown']} and {paths['csv']} are written") from failure
    return paths


def output_paths(folder) -> dict[str, Path]:
    """The files :func:`write_outputs` writes into ``folder``: ``markdown``, ``csv`` and ``figure``."""
    folder = Path(folder)
    return {"markdown": folder / "compare.md", "csv": folder / "compare.csv", "figure": folder / "compare.png"}


def jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None  # JSON has no inf/NaN: the row's status says why
    if isinstance(v, dict):
        return {k: jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, Path):
        return str(v)
    return v


# ---------------------------------------------------------------------------------------------- CLI
