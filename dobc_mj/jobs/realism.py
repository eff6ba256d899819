"""The paper job's realism section: the paper's verdicts re-evaluated on a real control problem.

``dobc-mj paper`` reproduces the paper with ideal actuators (unlimited, instantaneous) and noiseless
full-state feedback; DOBC+TSMC then asks for 1.1 × the weight of storey 1. This section runs the same
controller (``make_controller("dobc-tsmc", nominal, observer=...)``) on the nominal building, with the paper
job's record and exosystem, over a grid

* **capacity** of each storey's actuator: a share of the storey weight m_i g (nominal masses; default 25, 10,
  5 %), and the ideal (unlimited) actuators as the reference column;
* **impairment** (:data:`IMPAIRMENTS`, extensible with :func:`register_impairment`): none, a first-order
  actuator lag, an input delay, sensor noise on d and ḋ (seeded);

and classifies every run with :func:`dobc_mj.evaluation.failures.classify_run` after a free-vibration tail
(the settling test against the uncontrolled building's tail, as ``compare`` does). A failed run is reported
by class, time, storey and reason, never scored; a valid one gets the paper's verdicts re-measured:
attenuation of peak d4 and d1 against the uncontrolled building, chattering (share of the control power
above 50 Hz, :func:`dobc_mj.evaluation.metrics.chattering_fraction`, and the RMS force change per control
step, :func:`dobc_mj.evaluation.metrics.force_increment_rms`), peak and RMS applied force against the
capacity.

Used by the paper job in three steps: :func:`realism_tasks` (small picklable tasks with ``.run()``, for the
job's executor), then :func:`realism_section` on their results (rows for ``summary.json``, a markdown
section, a figure). The choices (τ, delay, noise levels and their sources) are in ``docs/paper.md``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from dobc_mj.evaluation.compare import DEFAULT_TAIL
from dobc_mj.evaluation.failures import DEFAULT_CRITERIA, FailureCriteria, classify_run, settling_failure, tail_stats
from dobc_mj.evaluation.metrics import chattering_fraction, force_increment_rms
from dobc_mj.model.devices import ActuatorSpec, SensorSpec
from dobc_mj.model.disturbance import DEFAULT_XI0
from dobc_mj.model.units import G

__all__ = ["RealismConfig", "RealismTask", "Impairment", "IMPAIRMENTS", "register_impairment", "realism_tasks",
           "realism_section", "REFERENCE_CAPACITY", "FIGURE_NAME", "SUMMARY_KEY"]

#: The capacity of the reference column: unlimited actuators (the paper's).
REFERENCE_CAPACITY = None
#: File name of the section's figure in the paper job's output, and its key in ``summary.json``.
FIGURE_NAME = "realism.png"
SUMMARY_KEY = "realism"


# ------------------------------------------------------------------------------------------- impairments
@dataclass(frozen=True)
class Impairment:
    """What one impairment changes in a run.

    Attributes
    ----------
    name : str
        Its key in :data:`IMPAIRMENTS` and in the config's ``impairments``.
    actuator : callable
        ``actuator(config) -> dict`` of :class:`~dobc_mj.model.devices.ActuatorSpec` fields (capacity apart).
    sensors : callable
        ``sensors(config) -> SensorSpec or None``: the instruments a full-state controller reads (None: the
        true, noiseless state); the simulation's compiled kernel reads them as ``ShearFrameSim.measure`` does.
    describe : callable
        ``describe(config) -> str``: one line for tables.
    """

    name: str
    actuator: Callable
    sensors: Callable
    describe: Callable


#: Registered impairments by name (see :func:`register_impairment`).
IMPAIRMENTS: dict[str, Impairment] = {}


def register_impairment(impairment: Impairment) -> Impairment:
    """Add ``impairment`` to :data:`IMPAIRMENTS` (its functions must be module-level: tasks are pickled and
    the worker looks the impairment up by name)."""
    if not isinstance(impairment, Impairment):
        raise TypeError(f"register_impairment takes an Impairment, got {type(impairment).__name__}")
    IMPAIRMENTS[impairment.name] = impairment
    return impairment


def _no_actuator_change(config) -> dict:
    return {}


def _no_sensors(config) -> None:
    return None


def _lag(config) -> dict:
    return {"time_constant": config.time_constant}


def _delay(config) -> dict:
    return {"delay": config.delay}


def _noisy_state(config) -> SensorSpec:
    # one seed for every noisy cell: the cells differ by their capacity, not by their noise draw
    return SensorSpec(noise_disp=config.noise_disp, noise_vel=config.noise_vel, seed=config.seed,
                      state_from_sensors=True)  # fmt: skip


def _describe_none(config) -> str:
    return "none"


def _describe_lag(config) -> str:
    return f"lag τ = {1e3 * config.time_constant:g} ms ({1 / (2 * math.pi * config.time_constant):.3g} Hz)"


def _describe_delay(config) -> str:
    return f"delay {1e3 * config.delay:g} ms"


def _describe_noise(config) -> str:
    return f"noise {1e3 * config.noise_disp:g} mm, {1e3 * config.noise_vel:g} mm/s RMS (seed {config.seed})"


for _imp in (Impairment("none", _no_actuator_change, _no_sensors, _describe_none),
             Impairment("lag", _lag, _no_sensors, _describe_lag),
             Impairment("delay", _delay, _no_sensors, _describe_delay),
             Impairment("noise", _no_actuator_change, _noisy_state, _describe_noise)):  # fmt: skip
    register_impairment(_imp)


# ------------------------------------------------------------------------------------------- configuration
def _positive(name: str, value, *, zero_ok: bool = False) -> float:
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0 or (value == 0 and not zero_ok):
        raise ValueError(f"RealismConfig.{name} must be a finite number {'>= 0' if zero_ok else '> 0'}, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class RealismConfig:
    """The realism section's grid and impairments (defaults and their sources: ``docs/paper.md``).

    Attributes
    ----------
    capacities : tuple of float
        Actuator capacity of storey i as a share of its weight m_i g (nominal masses), e.g. 0.10 = 10 %.
        The ideal (unlimited) column is always run: it is the reference.
    impairments : tuple of str
        Names of :data:`IMPAIRMENTS`, in column order.
    time_constant : float, s
        τ of the first-order actuator lag τ ḟ + f = f_cmd (``"lag"``). Default 0.02 s: an 8 Hz bandwidth.
    delay : float, s
        Input delay of the actuators (``"delay"``); a whole multiple of the physics step. Default 5 ms.
    noise_disp, noise_vel : float, m and m/s
        RMS of the white Gaussian noise on the d and ḋ the controller reads (``"noise"``). Defaults 1 mm and
        7.5 mm/s (ω1 × 1 mm, ω1 = 7.45 rad/s the first mode).
    seed : int
        Seed of the sensor noise (the same seed, the same numbers).
    impaired_at : tuple of (float or None)
        The rows (capacities; None: the ideal actuators) in which the impairments other than ``"none"`` run;
        the other rows run ``"none"`` only. Default: the ideal row only — every capacity row of the default
        grid already fails by ``controller request`` unimpaired (the law asks for 1.1 m_1 g).
    tail : float, s
        Free vibration after the record for the settling test (0: no test); at least two of the criteria's
        settling windows. Default: ``compare``'s (:data:`dobc_mj.evaluation.compare.DEFAULT_TAIL`).
    criteria : FailureCriteria
        Thresholds of the failure classes (2.5 % drift, 10 % of the samples beyond capacity, settling).
    attenuation_percent : float
        The paper's "attenuates very well" made measurable: peak d1 and d4 reduced by at least this (the paper
        job's threshold).
    chattering_cutoff_hz, chattering_limit : float
        "Chattering-free": at most ``chattering_limit`` of the control power above ``chattering_cutoff_hz``
        (the paper job's thresholds).
    """

    capacities: tuple = (0.25, 0.10, 0.05)
    impairments: tuple = ("none", "lag", "delay", "noise")
    time_constant: float = 0.02
    delay: float = 0.005
    noise_disp: float = 1e-3
    noise_vel: float = 7.5e-3
    seed: int = 0
    impaired_at: tuple = (None,)
    tail: float = DEFAULT_TAIL
    criteria: FailureCriteria = DEFAULT_CRITERIA
    attenuation_percent: float = 50.0
    chattering_cutoff_hz: float = 50.0
    chattering_limit: float = 0.01

    def __post_init__(self):
        set_ = functools.partial(object.__setattr__, self)
        caps = self.capacities
        if isinstance(caps, (str, bytes)) or not hasattr(caps, "__iter__"):
            raise ValueError(f"RealismConfig.capacities must be a sequence of shares of m_i g, got {caps!r}")
        caps = tuple(_positive("capacities", c) for c in caps)
        if len(set(caps)) != len(caps):
            raise ValueError(f"RealismConfig.capacities has repeated values: {caps}")
        set_("capacities", caps)
        imps = self.impairments
        if isinstance(imps, str) or not hasattr(imps, "__iter__") or not tuple(imps):
            raise ValueError(f"RealismConfig.impairments must be a non-empty sequence of names, got {imps!r}")
        imps = tuple(imps)
        unknown = [i for i in imps if i not in IMPAIRMENTS]
        if unknown:
            raise ValueError(f"RealismConfig.impairments: unknown {', '.join(map(repr, unknown))}; "
                             f"expected some of {', '.join(IMPAIRMENTS)}")  # fmt: skip
        if len(set(imps)) != len(imps):
            raise ValueError(f"RealismConfig.impairments has repeated names: {imps}")
        if "none" not in imps:
            raise ValueError(f"RealismConfig.impairments must include 'none' (the unimpaired runs), got {imps}")
        set_("impairments", imps)
        set_("time_constant", _positive("time_constant", self.time_constant))
        set_("delay", _positive("delay", self.delay))
        set_("noise_disp", _positive("noise_disp", self.noise_disp, zero_ok=True))
        set_("noise_vel", _positive("noise_vel", self.noise_vel, zero_ok=True))
        if not isinstance(self.seed, (int, np.integer)) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"RealismConfig.seed must be a non-negative integer, got {self.seed!r}")
        set_("seed", int(self.seed))
        at = self.impaired_at
        if isinstance(at, (str, bytes)) or not hasattr(at, "__iter__"):
            raise ValueError(f"RealismConfig.impaired_at must be a sequence of capacities (None: ideal), got {at!r}")
        at = tuple(None if c is None else _positive("impaired_at", c) for c in at)
        stray = [c for c in at if c is not None and c not in caps]
        if stray:
            raise ValueError(f"RealismConfig.impaired_at: {stray} not among the capacities {caps} (or None: ideal)")
        set_("impaired_at", at)
        if not isinstance(self.criteria, FailureCriteria):
            raise ValueError(f"RealismConfig.criteria must be a FailureCriteria, got {type(self.criteria).__name__}")
        tail = _positive("tail", self.tail, zero_ok=True)
        if 0 < tail < 2 * self.criteria.settle_window:
            raise ValueError(f"RealismConfig.tail must be 0 or at least two settling windows "
                             f"({2 * self.criteria.settle_window:g} s), got {self.tail!r}")  # fmt: skip
        set_("tail", tail)
        set_("attenuation_percent", _positive("attenuation_percent", self.attenuation_percent))
        set_("chattering_cutoff_hz", _positive("chattering_cutoff_hz", self.chattering_cutoff_hz))
        lim = _positive("chattering_limit", self.chattering_limit)
        if lim >= 1:
            raise ValueError(f"RealismConfig.chattering_limit must be a share in (0, 1), got {self.chattering_limit!r}")
        set_("chattering_limit", lim)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def cells(self) -> list[tuple[float | None, str]]:
        """The (capacity, impairment) cells run, ideal first then the capacities, in column order."""
        out = []
        for cap in (REFERENCE_CAPACITY, *self.capacities):
            for name in self.impairments:
                if name == "none" or cap in self.impaired_at:
                    out.append((cap, name))
        return out


# ------------------------------------------------------------------------------------------- tasks
@dataclass(frozen=True)
class _Episode:
    """The paper job's episode settings (names and numbers only)."""

    record: str
    duration: float | None
    xi0: tuple
    timestep: float
    control_period: float
    observer: str


@functools.lru_cache(maxsize=4)
def _inputs(ep: _Episode, tail: float):
    from dobc_mj.model.disturbance import paper_exosystem
    from dobc_mj.model.ground_motion import load_record
    from dobc_mj.model.structure import paper_building

    motion = load_record(ep.record)
    if ep.duration:
        motion = motion.truncated(ep.duration)
    record = motion
    if tail > 0:
        motion = motion.with_tail(tail)
    return paper_building(), record, motion, paper_exosystem(np.asarray(ep.xi0, float))


@dataclass(frozen=True)
class RealismTask:
    """One run of the section: the uncontrolled building (``impairment`` None) or DOBC+TSMC in one cell.

    ``run()`` simulates it in the calling process and returns a small dict (peaks, RMS, failure assessment,
    the tail's statistics, storey 1's applied force and storey 4's displacement for the figure).
    """

    config: RealismConfig
    episode: _Episode
    capacity: float | None
    impairment: str | None

    @property
    def key(self) -> tuple:
        return (self.capacity, self.impairment)

    def run(self) -> dict:
        from dobc_mj.physics.simulation import ShearFrameSim

        cfg, ep = self.config, self.episode
        nominal, record, motion, exo = _inputs(ep, cfg.tail)
        start, cpu = time.perf_counter(), time.process_time()
        weight = np.diag(nominal.M) * G
        capacity = None if self.capacity is None else self.capacity * weight
        if self.impairment is None:
            res = ShearFrameSim(nominal, timestep=ep.timestep).run_record(motion, exosystem=exo)
        else:
            from dobc_mj.control.registry import make_controller

            imp = IMPAIRMENTS[self.impairment]
            devices = ActuatorSpec(capacity=None if capacity is None else tuple(capacity), **imp.actuator(cfg))
            sim = ShearFrameSim(nominal, timestep=ep.timestep, devices=None if devices.ideal else devices,
                                sensors=imp.sensors(cfg))  # fmt: skip
            ctrl = make_controller("dobc-tsmc", nominal, observer=ep.observer)
            res = sim.run_record(motion, controller=ctrl, control_period=ep.control_period, exosystem=exo)
        # the settling test needs the uncontrolled tail: realism_section completes it (as compare does)
        assessment = classify_run(res, capacity=capacity, criteria=cfg.criteria)
        tail = None
        if cfg.tail > 0 and not res.diverged:
            tail = tail_stats(res, record.duration, cfg.criteria.settle_window)
        on = res.t <= record.duration + 1e-9  # the record: the paper's window for every verdict
        U = res.U[on]
        out = {
            "capacity": self.capacity, "impairment": self.impairment, "assessment": assessment, "tail": tail,
            "record": {"name": record.name, "duration_s": record.duration, "pga_g": record.pga_g},
            "peak_d": np.max(np.abs(res.d[on]), axis=0, initial=0.0), "weight": weight,
            "peak_U": np.max(np.abs(U), axis=0, initial=0.0), "rms_U": np.sqrt(np.mean(U**2, axis=0)),
            "chattering": chattering_fraction(U, ep.control_period, cfg.chattering_cutoff_hz) if U.size else 0.0,
            "dU_rms": force_increment_rms(U), "t": res.t[on], "U1": U[:, 0].copy(), "d4": res.d[on][:, -1].copy(),
            "cpu_s": time.process_time() - cpu, "wall_s": time.perf_counter() - start,
        }  # fmt: skip
        return out


def realism_tasks(config: RealismConfig, *, record: str = "elcentro", duration: float | None = None,
                  xi0=tuple(float(x) for x in DEFAULT_XI0), timestep: float = 1e-3, control_period: float = 1e-3,
                  observer: str = "paper") -> list[RealismTask]:  # fmt: skip
    """The section's runs as picklable tasks (``task.run()``), the sensed ones first.

    Parameters
    ----------
    config : RealismConfig
    record, duration, xi0, timestep, control_period, observer
        The paper job's episode (:class:`~dobc_mj.jobs.paper.PaperConfig` fields of the same names).

    Returns
    -------
    list of RealismTask
        The uncontrolled reference and one task per :meth:`RealismConfig.cells`; pass their results, in
        any order, to :func:`realism_section`.
    """
    if not isinstance(config, RealismConfig):
        raise TypeError(f"config must be a RealismConfig, got {type(config).__name__}")
    h, dt = float(timestep), float(control_period)
    if not (math.isfinite(h) and h > 0 and math.isfinite(dt) and dt > 0):
        raise ValueError(f"timestep and control_period must be positive, got {timestep!r}, {control_period!r}")
    k = round(config.delay / h)
    if k < 1 or abs(k * h - config.delay) > 1e-9 * config.delay:
        raise ValueError(f"RealismConfig.delay = {config.delay:g} s must be a whole multiple of the physics step {h:g} s")
    if config.chattering_cutoff_hz >= 0.5 / dt:
        raise ValueError(f"RealismConfig.chattering_cutoff_hz = {config.chattering_cutoff_hz:g} Hz must be below the "
                         f"Nyquist frequency {0.5 / dt:g} Hz of the control period {dt:g} s")  # fmt: skip
    ep = _Episode(str(record), None if duration is None else float(duration), tuple(float(x) for x in xi0), h, dt,
                  str(observer))  # fmt: skip
    _inputs(ep, config.tail)  # a bad record or duration fails here, before any simulation
    cells = config.cells()
    slow = [c for c in cells if IMPAIRMENTS[c[1]].sensors(config) is not None]
    fast = [c for c in cells if c not in slow]
    return [RealismTask(config, ep, cap, imp) for cap, imp in slow + fast] + [RealismTask(config, ep, None, None)]


# ------------------------------------------------------------------------------------------- the section
def _cap_label(cap: float | None) -> str:
    return "ideal (unlimited)" if cap is None else f"{100 * cap:g} % m_i g"


def _cell_row(cfg: RealismConfig, out: dict, ref: dict, ideal: dict | None) -> dict:
    """One cell's row: failure class, time, storey and reason, or the paper's verdicts re-measured."""
    a = out["assessment"].with_failure(settling_failure(out["tail"], cfg.criteria, ref["tail"]))
    cap, name = out["capacity"], out["impairment"]
    row = {"capacity_ratio": cap, "capacity": _cap_label(cap), "impairment": name,
           "impairment_detail": IMPAIRMENTS[name].describe(cfg), "status": a.label,
           "failure_at_s": None, "failure_storey": None, "reason": None, "failures": None, "control_signal": None,
           "cpu_s": float(out["cpu_s"])}  # fmt: skip
    scores = dict.fromkeys(("attenuation_peak_d4_percent", "attenuation_peak_d1_percent", "chattering_fraction",
                            "force_increment_rms_N", "force_increment_vs_ideal", "peak_U_N", "rms_U_N",
                            "peak_U_over_weight", "rms_U_over_weight", "peak_U_over_capacity", "verdicts"))  # fmt: skip
    valid_ideal = ideal is not None and ideal["assessment"].ok and np.all(ideal["dU_rms"] > 0)
    dU = out["dU_rms"]
    dU_ratio = float(np.max(dU / ideal["dU_rms"])) if valid_ideal else None
    if not a.ok:  # classified, never scored
        p = a.primary
        row.update(failure_at_s=p.time, failure_storey=p.storey, reason=p.detail, failures=str(a))
        if all(f.kind.value != "numerical" for f in a.failures):  # what the actuators did: why it failed
            row["control_signal"] = {"chattering_fraction": float(out["chattering"]), "force_increment_vs_ideal": dU_ratio}
        return row | scores
    att = 100 * (1 - out["peak_d"] / ref["peak_d"])
    w = out["weight"]
    scores.update(
        attenuation_peak_d4_percent=float(att[-1]), attenuation_peak_d1_percent=float(att[0]),
        chattering_fraction=float(out["chattering"]), force_increment_rms_N=dU.tolist(),
        force_increment_vs_ideal=dU_ratio,
        peak_U_N=out["peak_U"].tolist(), rms_U_N=out["rms_U"].tolist(),
        peak_U_over_weight=float(np.max(out["peak_U"] / w)), rms_U_over_weight=float(np.max(out["rms_U"] / w)),
        peak_U_over_capacity=None if cap is None else float(np.max(out["peak_U"] / (cap * w))),
    )  # fmt: skip
    scores["verdicts"] = {
        "attenuates": bool(min(att[0], att[-1]) >= cfg.attenuation_percent),
        "chattering_free": bool(out["chattering"] <= cfg.chattering_limit),
    }
    return row | scores


def _cell_text(row: dict) -> str:
    if row["status"] != "ok":  # the class and the time only: a failed run is not scored
        at = "" if row["failure_at_s"] is None else f" at {row['failure_at_s']:.2f} s"
        return f"**{row['status']}**{at}"
    parts = [f"d4 −{row['attenuation_peak_d4_percent']:.0f} %, d1 −{row['attenuation_peak_d1_percent']:.0f} %",
             f"HF {100 * row['chattering_fraction']:.2g} %, ΔU {max(row['force_increment_rms_N']) / 1e3:.3g} kN"
             + ("" if row["force_increment_vs_ideal"] is None else f" ({row['force_increment_vs_ideal']:.2g}×)"),
             f"peak U {row['peak_U_over_weight']:.2g} m_i g"]  # fmt: skip
    return "<br>".join(parts)


def _verdict_lines(cfg: RealismConfig, rows: list[dict]) -> list[str]:
    def where(sel) -> str:
        return ", ".join(f"{r['capacity']} / {r['impairment']}" for r in sel) or "no cell"

    ok = [r for r in rows if r["status"] == "ok"]
    failed = [r for r in rows if r["status"] != "ok"]
    unevaluable = "" if not failed else f"; not evaluable (failed runs) in {where(failed)}"

    def verdict(key: str) -> str:
        yes = [r for r in ok if r["verdicts"][key]]
        no = [r for r in ok if r not in yes]
        parts = ([f"holds in {where(yes)}"] if yes else []) + ([f"does not hold in {where(no)}"] if no else [])
        return "; ".join(parts or ["no valid cell"]) + f"{unevaluable}."

    lines = [
        f"* **Runs that are results**: {len(ok)} of {len(rows)} cells"
        + ("." if not failed else "; failed: " + "; ".join(f"{r['capacity']} / {r['impairment']} ({r['status']})"
                                                         for r in failed) + "."),  # fmt: skip
        f"* *Attenuates very well* (peak d1 and d4 reduced by ≥ {cfg.attenuation_percent:g} %): {verdict('attenuates')}",
        f"* *Chattering-free* (≤ {100 * cfg.chattering_limit:g} % of the control power above "
        f"{cfg.chattering_cutoff_hz:g} Hz): {verdict('chattering_free')}",
    ]
    ratios = [r for r in ok if r["force_increment_vs_ideal"] is not None and (r["capacity_ratio"], r["impairment"])
              != (REFERENCE_CAPACITY, "none")]  # fmt: skip
    if ratios:
        lines.append("* RMS force change per control step against the ideal run (worst storey): "
                     + ", ".join(f"{r['capacity']} / {r['impairment']} {r['force_increment_vs_ideal']:.2g}×"
                                 for r in ratios) + ".")  # fmt: skip
    req = [r for r in failed if r["status"] == "controller request"]
    if req:
        lines.append(f"* At {', '.join(dict.fromkeys(r['capacity'] for r in req))} the law commands more than the "
                     "capacity too often to be the law that was designed: its verdicts are not re-evaluated there.")
    return lines


def realism_section(config: RealismConfig, results, *, heading: str = "##"):
    """The section from the results of :func:`realism_tasks` (any order).

    Returns
    -------
    rows : list of dict
        One per cell (``summary.json``): capacity, impairment, ``status`` (``"ok"`` or the failure class),
        failure time / storey / reason, and for a valid run only: attenuation of peak d4 and d1 (%),
        chattering fraction, RMS force change per step (N, per storey, and × the ideal run's), peak and RMS
        applied force (N, and over m_i g and the capacity), the paper's verdicts. Failed runs: every score None.
    markdown : str
        The section: the map capacity × impairment, the failures, the verdict lines.
    figure : matplotlib.figure.Figure
    """
    from dobc_mj.viz.figures import realism_figure

    by_key = {(r["capacity"], r["impairment"]): r for r in results}
    ref = by_key.get((REFERENCE_CAPACITY, None))
    if ref is None:
        raise ValueError("realism_section: the uncontrolled reference is missing from the results")
    if not ref["assessment"].ok and any(f.kind.value == "numerical" for f in ref["assessment"].failures):
        raise ValueError(f"realism_section: the uncontrolled reference failed ({ref['assessment']})")
    cells = config.cells()
    missing = [c for c in cells if c not in by_key]
    if missing:
        raise ValueError(f"realism_section: no result for the cells {missing}")
    ideal = by_key.get((REFERENCE_CAPACITY, "none"))
    rows = [_cell_row(config, by_key[c], ref, ideal) for c in cells]
    rec = ref["record"]
    cpu = sum(float(r["cpu_s"]) for r in results)
    h = heading
    md = [f"{h} Realism: DOBC+TSMC with real actuators and sensors", "",
          f"The paper's controller on the nominal building ({rec['name']}, {rec['duration_s']:.2f} s, ω0 on) with "
          f"each storey's actuator limited to a share of its weight m_i g, and with one impairment per column: "
          + "; ".join(f"*{n}*: {IMPAIRMENTS[n].describe(config)}" for n in config.impairments)
          + f". A free-vibration tail of {config.tail:g} s follows the record for the settling test. Each run is "
          "classified (docs/criteria.md: numerical, structural = drift ratio beyond "
          f"{100 * config.criteria.drift_ratio_limit:g} %, not settling, controller request = commanded force "
          f"beyond capacity in more than {100 * config.criteria.request_share:g} % of the samples); a failed run "
          "shows its class and time, never a number. Valid cells: reduction of peak d4, d1 against the "
          f"uncontrolled building; HF = share of the control power above {config.chattering_cutoff_hz:g} Hz; "
          "ΔU = RMS force change per control step, worst storey (× the ideal run's); peak applied U over m_i g. "
          "Choices and sources: docs/paper.md.", ""]  # fmt: skip
    md += ["| capacity | " + " | ".join(config.impairments) + " |", "| --- |" + " --- |" * len(config.impairments)]
    for cap in (REFERENCE_CAPACITY, *config.capacities):
        cells_txt = []
        for name in config.impairments:
            row = next((r for r in rows if (r["capacity_ratio"], r["impairment"]) == (cap, name)), None)
            cells_txt.append("not run" if row is None else _cell_text(row))
        md.append(f"| {_cap_label(cap)} | " + " | ".join(cells_txt) + " |")
    md.append("")
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        md += [f"{h}# Failed cells", ""]
        for r in failed:
            line = f"* **{r['capacity']} / {r['impairment']}**: {r['failures']}"
            line += "" if r["failure_storey"] is None else f" (storey {r['failure_storey']})"
            sig = r["control_signal"]
            if sig is not None:  # the force the actuators applied, to tell why (the run is not scored)
                line += (f". Its control signal: {100 * sig['chattering_fraction']:.2g} % of the power above "
                         f"{config.chattering_cutoff_hz:g} Hz")
                if sig["force_increment_vs_ideal"] is not None:
                    line += f", RMS force change per step {sig['force_increment_vs_ideal']:.2g} × the ideal run's"
            md.append(line + ".")
        md.append("")
    if any(c not in config.impaired_at for c in (REFERENCE_CAPACITY, *config.capacities)) and any(
            n != "none" for n in config.impairments):  # fmt: skip
        md += [f"Impairments run at {', '.join(_cap_label(c) for c in config.impaired_at)} only "
               "(RealismConfig.impaired_at; *not run* elsewhere).", ""]  # fmt: skip
    md += [f"{h}# Verdicts re-evaluated", ""] + _verdict_lines(config, rows)
    md += ["", f"Uncontrolled peak d1 {100 * ref['peak_d'][0]:.2f} cm, d4 {100 * ref['peak_d'][-1]:.2f} cm. "
           f"CPU time of the section's {len(results)} runs: {cpu:.1f} s.", ""]  # fmt: skip
    note = (f"DOBC+TSMC with real actuators and sensors: {rec['name']}, PGA {rec['pga_g']:.3f} g, "
            f"{rec['duration_s']:.2f} s + {config.tail:g} s tail, ω0 on; "
            + "; ".join(IMPAIRMENTS[n].describe(config) for n in config.impairments if n != "none"))
    fig = realism_figure(rows, {k: v for k, v in by_key.items() if k[1] is not None}, ref, config.capacities,
                         config.impairments, note=note)  # fmt: skip
    return rows, "\n".join(md), fig
