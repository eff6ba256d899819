"""``dobc-mj paper``: the paper's simulation section (Section 4), run in MuJoCo and checked claim by claim.

Runs, all on the same record (El Centro 1940 N-S by default) with the exogenous disturbance ω0 = V ξ on:

* the nominal building, uncontrolled and with DOBC+TSMC;
* the plant perturbed by −25 % and +50 % under three readings of "parametric perturbations" (M, C, K all
  scaled; K and C only; M only), uncontrolled and with DOBC+TSMC — the controller and observer always keep the
  nominal model.

Writes figures equivalent to Fig. 1–5 (plus the control forces), ``report.md`` (claim → measured → verdict,
and a metrics table per run), ``summary.json`` (the same numbers, the configuration and library versions) and
Rerun replays of the controlled runs.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import numbers
import pickle
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dobc_mj import library_versions
from dobc_mj.atomic import atomic_folder, check_output_folder, jsonable
from dobc_mj.model.disturbance import DEFAULT_XI0, paper_exosystem
from dobc_mj.model.ground_motion import load_record
from dobc_mj.evaluation.failures import classify_run
from dobc_mj.evaluation.metrics import benchmark_criteria, chattering_fraction, response_metrics
from dobc_mj.jobs.realism import FIGURE_NAME as REALISM_FIGURE, SUMMARY_KEY as REALISM_KEY
from dobc_mj.jobs.realism import RealismConfig, realism_section, realism_tasks
from dobc_mj.physics.simulation import ShearFrameSim, SimResult
from dobc_mj.model.structure import Structure, paper_building
from dobc_mj.model.units import G

__all__ = ["PaperConfig", "PaperCase", "run_paper", "metrics_row", "CLAIM_THRESHOLDS"]

#: What the report counts as the paper's qualitative words, made measurable (documented in the report).
CLAIM_THRESHOLDS = {
    # "attenuate the vibration ... very well": peak and RMS displacement of storeys 1 and 4 reduced by ≥ 50 %.
    "attenuation_percent": 50.0,
    # "converge to the small regions ... in 2.12 second": measured entry time ≤ 2.12 s.
    "convergence_time_s": 2.12,
    # "estimate the unknown disturbances very well in a short time": |ω0 − ω̂0| ≤ 5 % of max|ω0| per storey
    # from 1 s on.
    "observer_error_fraction": 0.05,
    "observer_time_s": 1.0,
    # "chattering-free": share of the control signal's power above 50 Hz (10× the highest mode) ≤ 1 %.
    "chattering_cutoff_hz": 50.0,
    "chattering_power_fraction": 0.01,
}



@dataclass(frozen=True)
class PaperConfig:
    """Everything ``dobc-mj paper`` runs with; the defaults are the paper's (see docs/paper.md for choices).

    Attributes
    ----------
    record : str
        Shipped record name or file path.
    duration : float or None, s
        Truncate the record (tests use a short one); None = the whole record.
    timestep, control_period : float, s
        Physics step and controller sampling period (zero-order hold).
    observer : {"paper", "lmi"}
        The printed P, L (default) or our Theorem 1 design.
    xi0 : tuple of float
        ξ(0) of the exosystem (not given in the paper).
    factors : tuple of float
        Relative perturbations of the plant (−25 %, +50 %).
    readings : tuple of str
        Which matrices a perturbation scales: "MCK", "KC", "M".
    force_limit : float or None, N
        Actuator saturation; None = unlimited (the paper has none).
    replays : bool
        Write Rerun recordings of the controlled runs.
    sweep : tuple of float
        Extra perturbation factors run controlled-only for every reading, to locate where the closed loop
        stops being stable (the report's robustness map); () to skip.
    building : str
        The simulated building (:data:`dobc_mj.model.structure.BUILDINGS`): ``"paper"`` (default) or a
        hysteretic variant such as ``"paper-bilinear"``; the controller and observer keep the linear frame.
    realism : RealismConfig or None
        The realism section (:mod:`dobc_mj.jobs.realism`: DOBC+TSMC with actuator capacity, lag, delay and
        sensor noise, every run classified); None to skip. It always runs the paper's linear frame.
    """

    record: str = "elcentro"
    duration: float | None = None
    timestep: float = 1e-3
    control_period: float = 1e-3
    observer: str = "paper"
    xi0: tuple = tuple(float(x) for x in DEFAULT_XI0)
    factors: tuple = (-0.25, 0.5)
    readings: tuple = ("MCK", "KC", "M")
    force_limit: float | None = None
    replays: bool = True
    sweep: tuple = (-0.20, -0.10, -0.05, -0.02, 0.10, 0.25)
    building: str = "paper"
    realism: RealismConfig | None = RealismConfig()

    def __post_init__(self):
        for name in ("duration", "timestep", "control_period", "force_limit"):
            v = getattr(self, name)
            if (v is not None or name in ("timestep", "control_period")) and not (
                    isinstance(v, numbers.Real) and math.isfinite(v) and v > 0):  # fmt: skip
                raise ValueError(f"PaperConfig.{name} must be a finite number > 0, got {v!r}")
        if self.realism is not None and not isinstance(self.realism, RealismConfig):
            raise TypeError(f"PaperConfig.realism must be a RealismConfig or None, got {type(self.realism).__name__}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class PaperCase:
    """One plant: its uncontrolled and DOBC+TSMC runs."""

    key: str
    label: str
    factor: float
    reading: str
    plant: Structure
    uncontrolled: SimResult
    controlled: SimResult


def _cases(config: PaperConfig) -> list[tuple[str, str, float, str]]:
    cases = [("nominal", "nominal", 0.0, "MCK")]
    for f in config.factors:
        for r in config.readings:
            cases.append((f"{r}{f:+.0%}".replace("%", "pct"), f"{f:+.0%} {r}", f, r))
    return cases


def _plant_base(config: PaperConfig) -> Structure:
    """The simulated building before perturbation: the paper's frame or a hysteretic variant
    (:data:`dobc_mj.model.structure.BUILDINGS`); controllers keep the paper's linear frame as their model."""
    from dobc_mj.model.structure import building

    return building(config.building)


# ------------------------------------------------------------------------------------------- simulations
# Every simulation of the job is a small picklable task run by an executor (dobc_mj.evaluation.executors):
# the cases' uncontrolled and controlled episodes one by one, the robustness map's extra plants (same
# building, the one compiled DOBC+TSMC law) one by one, each reduced to its map row in the worker.
@functools.lru_cache(maxsize=4)
def _inputs(record: str, duration: float | None, xi0: tuple):
    motion = load_record(record)
    if duration:
        motion = motion.truncated(duration)
    return paper_building(), motion, paper_exosystem(np.asarray(xi0, float))


def _controller(config: PaperConfig, nominal: Structure):
    from dobc_mj.control.registry import make_controller

    return make_controller("dobc-tsmc", nominal, observer=config.observer)


@dataclass(frozen=True)
class _Episode:
    """One run of a case: the plant ``nominal.perturbed(factor, reading)``, uncontrolled or DOBC+TSMC."""

    config: PaperConfig
    factor: float
    reading: str
    controlled: bool

    def run(self) -> SimResult:
        cfg = self.config
        nominal, motion, exo = _inputs(cfg.record, cfg.duration, tuple(cfg.xi0))
        base = _plant_base(cfg)
        plant = base if self.factor == 0 else base.perturbed(self.factor, self.reading)
        sim = ShearFrameSim(plant, timestep=cfg.timestep, force_limit=cfg.force_limit)
        if not self.controlled:
            return sim.run_record(motion, exosystem=exo)
        return sim.run_record(motion, controller=_controller(cfg, nominal), control_period=cfg.control_period,
                              exosystem=exo)  # fmt: skip


def _map_row(factor: float, reading: str, res: SimResult) -> dict:
    div = res.divergence
    return {
        "factor": factor, "reading": reading, "diverged": div is not None,
        "diverged_at_s": None if div is None else div.time,
        "diverged_storey": None if div is None else div.storey,
        "peak_d4_m": None if div is not None else float(np.max(np.abs(res.d[:, -1]))),
        "peak_U_MN": None if div is not None else float(np.max(np.abs(res.U)) / 1e6),
    }  # fmt: skip


@dataclass(frozen=True)
class _MapPlant:
    """A robustness-map plant: its DOBC+TSMC run reduced, in the worker, to the map's row (so only the row
    travels back). Run as a single compiled episode: at this size (≤ a few dozen plants) the batched path
    (:func:`dobc_mj.physics.batch.run_batch`) is slower per episode than compiled episodes on the pool's
    workers (``benchmarks/sweeps.py`` measures both)."""

    config: PaperConfig
    factor: float
    reading: str

    def run(self) -> dict:
        return _map_row(self.factor, self.reading, _Episode(self.config, self.factor, self.reading, True).run())


def _run_task(task):
    """Executor entry point (module level, picklable)."""
    return task.run()


def _map_plan(config: PaperConfig) -> tuple[list[float], list[tuple[float, str]]]:
    """The robustness map's factors, and the (factor, reading) plants the cases do not already run."""
    done = {(f, r) for _, _, f, r in _cases(config)}
    factors = sorted(set(config.sweep) | {f for f, _ in done})
    todo = [(f, r) for f in factors for r in config.readings if (f, r) not in done and f != 0]
    return factors, todo


def _simulate(config: PaperConfig, progress: bool, executor=None) -> tuple[list[PaperCase], object, object, list]:
    """The simulations the figures, replays and claims need (the cases and the realism section), through
    ``executor`` (default: the local pool). The robustness map's extra plants run later, beside the figures
    and replays (:func:`_write_outputs`).

    Returns the cases, the record, the observer design and the realism section's results.
    """
    from dobc_mj.control.registry import make_observer_design
    from dobc_mj.evaluation.executors import Executor, make_executor

    nominal, motion, _ = _inputs(config.record, config.duration, tuple(config.xi0))
    design = make_observer_design(nominal, config.observer)
    specs = _cases(config)
    own = not isinstance(executor, Executor)
    ex = make_executor(executor) if own else executor
    try:
        episodes = [_Episode(config, f, r, c) for _, _, f, r in specs for c in (True, False)]
        # The first controlled run compiles the closed-loop kernel on a cold cache (numba, seconds); the
        # uncontrolled runs (stepped by mujoco.rollout, nothing to compile) keep the other workers busy
        # meanwhile, and every later controlled run finds the kernel in the cache.
        order = [episodes[0]] + episodes[1::2] + episodes[2::2]
        real = [] if config.realism is None else realism_tasks(
            config.realism, record=config.record, duration=config.duration, xi0=config.xi0,
            timestep=config.timestep, control_period=config.control_period, observer=config.observer)
        tasks = order[: len(specs) + 1] + real + order[len(specs) + 1 :]
        results = dict(zip(map(id, tasks), ex.map(_run_task, tasks, desc="dobc-mj paper", unit="task",
                                                  progress=progress)))  # fmt: skip
    finally:
        if own:
            ex.close()
    runs = {(e.factor, e.reading, e.controlled): results[id(e)] for e in order}
    base = _plant_base(config)
    out = [PaperCase(key, label, f, r, base if f == 0 else base.perturbed(f, r), runs[(f, r, False)],
                     runs[(f, r, True)]) for key, label, f, r in specs]  # fmt: skip
    realism = [results[id(t)] for t in real]
    return out, motion, design, realism


def _robustness_map(config: PaperConfig, cases: list[PaperCase], extra: list[dict]) -> list[dict]:
    """Stability and peak response of DOBC+TSMC over perturbation factors × readings (controlled runs only)."""
    done = {(c.factor, c.reading): c.controlled for c in cases}
    ran = {(row["factor"], row["reading"]): row for row in extra}
    factors, _ = _map_plan(config)
    rows = []
    for f in factors:
        for r in config.readings:
            res = done.get((f, r)) or (done.get((0.0, "MCK")) if f == 0 else None)
            rows.append(dict(ran[(f, r)]) if res is None else _map_row(f, r, res))
    return rows


# ------------------------------------------------------------------------------------------- analysis
def _first_time_inside(t: np.ndarray, inside: np.ndarray) -> float | None:
    """First time after which ``inside`` holds until the end (None if it never settles)."""
    if inside.size == 0 or not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    return float(t[0] if outside.size == 0 else t[min(outside[-1] + 1, t.size - 1)])


def _theorem2(case: PaperCase, design, motion) -> dict:
    """Theorem 2 along the nominal controlled trajectory: Δ (16), region (15), entry time, bound T (17)."""
    from dobc_mj.control.tsmc import TSMCGains, delta_bounds, region_bounds, settling_time_bound

    gains = TSMCGains()
    res = case.controlled
    nominal = paper_building()
    omega1_sup = float(np.max(np.abs(motion.acceleration)))
    Delta1, Delta2, Delta = delta_bounds(nominal, design.V, design.lam, omega1_sup, gains)
    d_max, v_max = region_bounds(Delta, gains)
    s = res.diagnostics["s"]
    s_norm = np.linalg.norm(s, axis=1)
    inside_s = s_norm <= Delta
    inside_d = np.all(np.abs(res.d) <= d_max, axis=1) & np.all(np.abs(res.d_dot) <= v_max, axis=1)
    omega_err = res.omega0 - res.diagnostics.get("omega0_hat", np.zeros_like(res.omega0))
    omega1 = -np.asarray(motion.at(res.t), float)
    T = settling_time_bound(res.d_dot, s, omega_err, omega1, nominal, gains)
    _, _, Delta_t = delta_bounds(nominal, design.V, design.lam, np.abs(omega1), gains)
    k_peak = int(np.argmax(s_norm))
    return {
        "omega1_sup_mps2": omega1_sup,
        "lam": float(design.lam),
        "Delta1": float(Delta1),
        "Delta2": float(Delta2),
        "Delta": float(Delta),
        "region_d_m": np.broadcast_to(np.asarray(d_max, float), (nominal.n,)).tolist(),
        "region_d_dot_mps": np.asarray(v_max, float).tolist(),
        "max_s_norm": float(s_norm.max()),
        "t_max_s_norm": float(res.t[k_peak]),
        "entry_time_s_region": _first_time_inside(res.t, inside_s),
        "entry_time_state_region": _first_time_inside(res.t, inside_d),
        "entry_time_instantaneous": _first_time_inside(res.t, s_norm <= Delta_t),
        "T_bound_at_peak_s": _finite(T[k_peak]),
        "T_bound_finite_fraction": float(np.mean(np.isfinite(T))),
        "T_bound_max_s": _finite(np.max(T[np.isfinite(T)])) if np.any(np.isfinite(T)) else None,
    }


def _finite(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def _observer_quality(res: SimResult) -> dict:
    th = CLAIM_THRESHOLDS
    e = res.omega0 - res.diagnostics["omega0_hat"]
    amp = np.max(np.abs(res.omega0), axis=0)
    frac = np.abs(e) / np.where(amp > 0, amp, 1.0)
    inside = np.all(frac <= th["observer_error_fraction"], axis=1)
    after = res.t >= th["observer_time_s"]
    return {
        "max_error_N": np.max(np.abs(e), axis=0).tolist(),
        "max_error_after_1s_N": np.max(np.abs(e[after]), axis=0).tolist() if after.any() else None,
        "max_relative_error_after_1s": float(np.max(frac[after])) if after.any() else None,
        "time_within_5pct_s": _first_time_inside(res.t, inside),
        "max_omega0_N": amp.tolist(),
    }


def metrics_row(case: PaperCase) -> dict:
    m_u = response_metrics(case.uncontrolled)
    m_c = response_metrics(case.controlled)
    row = {"uncontrolled": m_u.as_dict(), "controlled": m_c.as_dict()}
    if not case.controlled.diverged:
        with np.errstate(divide="ignore", invalid="ignore"):
            row["reduction_percent"] = {
                "peak_d": (100 * (1 - m_c.peak_d / m_u.peak_d)).tolist(),
                "rms_d": (100 * (1 - m_c.rms_d / m_u.rms_d)).tolist(),
                "peak_drift": (100 * (1 - m_c.peak_drift / m_u.peak_drift)).tolist(),
                "rms_drift": (100 * (1 - m_c.rms_drift / m_u.rms_drift)).tolist(),
            }
        W = float(np.sum(np.diag(paper_building().M))) * G  # the nominal building's weight (benchmark W)
        row["criteria"] = benchmark_criteria(case.controlled, case.uncontrolled, weight=W).as_dict()
    row["divergence"] = None if case.controlled.divergence is None else dataclasses.asdict(case.controlled.divergence)
    a = classify_run(case.controlled)  # class and time of every failure (docs/criteria.md)
    row["failures"] = [{"class": f.kind.value, "time_s": f.time, "storey": f.storey, "detail": f.detail}
                       for f in a.failures]  # fmt: skip
    return row


def _attenuated(row: dict) -> tuple[bool, bool]:
    """(storey 4 meets the attenuation criterion, storey 1 meets it)."""
    if row["divergence"] is not None:
        return False, False
    red = row["reduction_percent"]
    thr = CLAIM_THRESHOLDS["attenuation_percent"]
    return tuple(all(red[k][i] >= thr for k in ("peak_d", "rms_d")) for i in (3, 0))


def _robust(row: dict) -> bool:
    if row["divergence"] is not None:
        return False
    red = row["reduction_percent"]
    return _attenuated(row)[0] and all(red[k][0] > 0 for k in ("peak_d", "rms_d"))


def _verdict(flags) -> str:
    flags = list(flags)
    return "holds" if all(flags) else ("partly holds" if any(flags) else "does not hold")


def _claims(cases: list[PaperCase], rows: dict, th2: dict, obs: dict, chat: float, singular: dict) -> list[dict]:
    thr = CLAIM_THRESHOLDS
    nom = rows["nominal"]
    claims = []
    if nom["divergence"] is None:
        red = nom["reduction_percent"]
        meas = (
            f"peak |d| reduced by {red['peak_d'][3]:.1f} % (storey 4) and {red['peak_d'][0]:.1f} % (storey 1); "
            f"RMS by {red['rms_d'][3]:.1f} % and {red['rms_d'][0]:.1f} %"
        )
    else:
        meas = f"the nominal run {nom['divergence']}"
    claims.append(dict(
        claim="DOBC+TSMC attenuates the seismic vibration very well (Fig. 1)",
        criterion=f"peak and RMS |d| of storeys 1 and 4 reduced by ≥ {thr['attenuation_percent']:.0f} %",
        measured=meas, verdict=_verdict(_attenuated(nom))))
    if not th2:  # the nominal controlled run diverged: Theorem 2 has no trajectory to be checked on
        claims.append(dict(
            claim="The trajectory converges into the region of Theorem 2 in 2.12 s (Fig. 1, 4b)",
            criterion="‖s‖ ≤ Δ of (16) from t ≤ 2.12 s to the end",
            measured=f"the nominal run {nom['divergence']}", verdict="does not hold"))
    else:
        entry = th2["entry_time_s_region"]
        entry_d = th2["entry_time_state_region"]
        if th2["Delta"] >= th2["max_s_norm"]:
            verdict = "holds only vacuously"
            why = " — Δ exceeds ‖s‖ everywhere, so the region says nothing about 2.12 s"
        else:
            verdict = "holds" if entry is not None and entry <= thr["convergence_time_s"] else "does not hold"
            why = ""
        inst = th2["entry_time_instantaneous"]
        claims.append(dict(
            claim="The trajectory converges into the region of Theorem 2 in 2.12 s (Fig. 1, 4b)",
            criterion="‖s‖ ≤ Δ of (16), ‖ω1‖ = sup|ẍg|, from t ≤ 2.12 s to the end (and the state region (15))",
            measured=(f"Δ = {th2['Delta']:.3g} m (Δ1 = {th2['Delta1']:.3g}, Δ2 = {th2['Delta2']:.3g}), region (15): "
                      f"|d_i| ≤ {th2['region_d_m'][0]:.3g} m; max ‖s‖ = {th2['max_s_norm']:.3g} m at "
                      f"{th2['t_max_s_norm']:.2f} s; ‖s‖ ≤ Δ from {_fmt_t(entry)}, state region from {_fmt_t(entry_d)}"
                      f"{why}. With the instantaneous ‖ω1(t)‖ instead, ‖s(t)‖ ≤ Δ(t) from {_fmt_t(inst)}"),
            verdict=verdict))
    for f in sorted({c.factor for c in cases if c.factor != 0}):
        sub = [c for c in cases if c.factor == f]
        parts = []
        for c in sub:
            r = rows[c.key]
            if r["divergence"] is not None:
                d = r["divergence"]
                parts.append(f"{c.reading}: diverged at {d['time']:.2f} s (storey {d['storey']})")
            else:
                parts.append(f"{c.reading}: peak d4 −{r['reduction_percent']['peak_d'][3]:.0f} %")
        claims.append(dict(
            claim=f"Robust to {f:+.0%} parametric perturbations (Fig. {2 if f < 0 else 3})",
            criterion=("for every reading (M, C, K / K, C / M): no divergence, storey 4 meets the attenuation "
                       "criterion and storey 1 is not amplified (peak and RMS)"),
            measured="; ".join(parts),
            verdict=_verdict(_robust(rows[c.key]) for c in sub)))
    claims.append(dict(
        claim="The observer estimates the disturbance very well in a short time (Fig. 4a)",
        criterion=(f"|ω0 − ω̂0| ≤ {thr['observer_error_fraction']:.0%} of max|ω0| on every storey from "
                   f"t ≤ {thr['observer_time_s']:g} s to the end (nominal run)"),
        measured=(f"within 5 % from {_fmt_t(obs['time_within_5pct_s'])}; largest relative error after 1 s "
                  f"{_pct(obs['max_relative_error_after_1s'])}"),
        verdict=_verdict([obs["time_within_5pct_s"] is not None and obs["time_within_5pct_s"] <= thr["observer_time_s"]])))
    claims.append(dict(
        claim="The control is chattering-free (Remark 4)",
        criterion=(f"share of the control power above {thr['chattering_cutoff_hz']:g} Hz ≤ "
                   f"{thr['chattering_power_fraction']:.0%} (worst storey, nominal run)"),
        measured=f"{chat:.2e} of the power above {thr['chattering_cutoff_hz']:g} Hz",
        verdict=_verdict([chat <= thr["chattering_power_fraction"]])))
    claims.append(dict(
        claim="The control is singularity-free (Remark 4)",
        criterion="U finite at every sample of every run, including where ḋ = 0 and s = 0",
        measured=(f"all {singular['samples']} control samples finite; max |U| = {singular['max_U'] / 1e6:.3g} MN "
                  + ("(every controlled run diverged)" if singular["max_U_ratio"] is None
                     else f"({singular['max_U_ratio']:.2f} × the storey weight)")),
        verdict=_verdict([singular["finite"]])))
    for c in claims:
        c["holds"] = c["verdict"] == "holds"
    return claims


def _fmt_t(t) -> str:
    return "never (not settled by the end)" if t is None else f"{t:.3f} s"


def _fmt_force(f) -> str:
    return "none" if f is None else f"{f:.3g} N"


def _fmt_T(T) -> str:
    return "not applicable there (K̲1 not positive definite)" if T is None else f"{T:.3g} s"


def _pct(x) -> str:
    return "n/a" if x is None else f"{100 * x:.2f} %"


# ------------------------------------------------------------------------------------------- report
def _report(summary: dict, figures: dict[str, str], realism_md: str = "") -> str:
    cfg = summary["config"]
    lines = [
        "# DOBC+TSMC on the paper's four-storey frame — reproduction report",
        "",
        f"Record: **{summary['record']['name']}** ({summary['record']['duration_s']:.2f} s, PGA "
        f"{summary['record']['pga_g']:.4f} g). Physics: MuJoCo RK4, h = {cfg['timestep'] * 1e3:g} ms; control "
        f"period {cfg['control_period'] * 1e3:g} ms (zero-order hold); observer: **{cfg['observer']}** "
        f"(λ = {summary['observer']['lam']:.3g}); ξ(0) = {list(cfg['xi0'])}; force limit: "
        f"{_fmt_force(cfg['force_limit'])}. Every perturbed plant is "
        "controlled with the nominal model.",
        "",
        "## The paper's claims",
        "",
        "| paper's claim | criterion used here | what we measured | verdict |",
        "| --- | --- | --- | --- |",
    ]
    for c in summary["claims"]:
        lines.append(f"| {c['claim']} | {c['criterion']} | {c['measured']} | **{c['verdict']}** |")
    lines += ["", "Where a claim does not hold, the numbers and the figures below show why; nothing was tuned to make it hold.", ""]
    failing = [c for c in summary["cases"].values() if c["divergence"] is not None]
    if failing:
        lines += ["### Diverging cases", ""]
        for c in failing:
            d = c["divergence"]
            lines.append(f"* **{c['label']}**: diverged at t = {d['time']:.3f} s on storey {d['storey']} — {d['reason']}.")
        lines.append("")
        softer = sorted({-c["factor"] for c in failing if c["factor"] < 0 and "K" in c["reading"]})
        if softer:  # the mechanism of these cases, stated only for the cases it explains
            share = " / ".join(f"{f:.0%}" for f in softer)
            lines += [
                f"U0 of (14) cancels the *nominal* C ḋ + K d. Where the plant's K is softer than the model's (by {share} "
                f"here), the residual (K_nom − K) d acts as a negative stiffness of {share} of K, which the reaching "
                "law's gains (K1, K2 ≈ 3–6 s⁻²) are too small to restore.",
                "",
            ]
    classified = [c for c in summary["cases"].values() if c.get("failures")]
    if classified:
        lines += ["### Failure classes", "",
                  "Every case whose run is not a valid result (docs/criteria.md: numerical, structural = peak drift "
                  "ratio beyond the linear model's 2.5 %, not settling, controller request):", ""]  # fmt: skip
        for c in classified:
            parts = [f"{f['class']}" + ("" if f["time_s"] is None else f" at {f['time_s']:.2f} s") + f" ({f['detail']})"
                     for f in c["failures"]]  # fmt: skip
            lines.append(f"* **{c['label']}**: " + "; ".join(parts) + ".")
        lines.append("")
    if summary.get("robustness_map"):
        rm = summary["robustness_map"]
        readings = list(dict.fromkeys(r["reading"] for r in rm))
        lines += [
            "### Robustness map",
            "",
            "DOBC+TSMC (nominal model) on plants perturbed by a factor f under each reading: peak |d4| when stable, "
            "the time and storey of divergence otherwise.",
            "",
            "| f | " + " | ".join(readings) + " |",
            "| --- |" + " --- |" * len(readings),
        ]
        for f in sorted({r["factor"] for r in rm}):
            cells = []
            for rd in readings:
                r = next(x for x in rm if x["factor"] == f and x["reading"] == rd)
                cells.append(f"diverges at {r['diverged_at_s']:.2f} s (storey {r['diverged_storey']})" if r["diverged"]
                             else f"stable, peak d4 {100 * r['peak_d4_m']:.2f} cm")
            lines.append(f"| {f:+.0%} | " + " | ".join(cells) + " |")
        lines.append("")
    if realism_md:
        lines += [realism_md, ""]
    th = summary["theorem2"]
    if not th:  # the nominal controlled run diverged
        lines += ["## Theorem 2 on the nominal run", "", "* Not evaluated: the nominal controlled run diverged.", ""]
    else:
        lines += [
            "## Theorem 2 on the nominal run",
            "",
            f"* ‖ω1‖ taken as sup |ẍg| = {summary['theorem2']['omega1_sup_mps2']:.3f} m/s², λ = {summary['theorem2']['lam']:.3g}.",
            f"* Δ1 = {summary['theorem2']['Delta1']:.4g}, Δ2 = {summary['theorem2']['Delta2']:.4g}, Δ = {summary['theorem2']['Delta']:.4g} (16).",
            f"* Region (15): |d_i| ≤ {', '.join(f'{x:.3g}' for x in summary['theorem2']['region_d_m'])} m, "
            f"|ḋ_i| ≤ {', '.join(f'{x:.3g}' for x in summary['theorem2']['region_d_dot_mps'])} m/s.",
            f"* ‖s‖ ≤ Δ from {_fmt_t(summary['theorem2']['entry_time_s_region'])}; state region from "
            f"{_fmt_t(summary['theorem2']['entry_time_state_region'])}.",
            f"* Settling-time bound (17) evaluated at the peak of ‖s‖: {_fmt_T(summary['theorem2']['T_bound_at_peak_s'])}; "
            f"applicable on {100 * summary['theorem2']['T_bound_finite_fraction']:.1f} % of the samples.",
            "",
        ]
    if "hysteresis" in summary:
        lines += ["## Hysteretic storeys: ductility demand and J7–J10", "",
                  "μ_i = max |δ_i| / δ_y,i (uncontrolled → controlled); J7–J10 of the nonlinear benchmark (Ohtori et "
                  "al. 2004) with the storeys as the plastic connections. Loops: `hysteresis_loops.png`.", "",
                  "| run | peak μ per storey | plastic storeys | J7 | J8 | J9 | J10 |", "| --- | --- | --- | --- | --- | --- | --- |"]
        for key, h in summary["hysteresis"].items():
            mu_u = ", ".join(f"{x:.2f}" for x in h["uncontrolled_peak_ductility"])
            mu_c = ", ".join(f"{x:.3g}" for x in h.get("controlled_peak_ductility", []))
            J = " | ".join(f"{h.get(k, float('nan')):.3g}" for k in ("J7", "J8", "J9", "J10"))
            lines.append(f"| {summary['cases'][key]['label']} | {mu_u} → {mu_c} | {h['uncontrolled_plastic_storeys']} → "
                         f"{h.get('controlled_plastic_storeys', '—')} | {J} |")
        lines.append("")
    lines += [
        "## Metrics per run",
        "",
        "Peaks over the record; reductions against the uncontrolled run of the same plant; U as a fraction of the storey weight m_i g.",
        "",
        "| run | storey | peak d (cm) | reduction | RMS d (cm) | reduction | peak drift (cm) | reduction | RMS drift (cm) | reduction | peak abs. acc. (m/s²) | peak U (MN) | U / m_i g |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for key, c in summary["cases"].items():
        mu, mc = c["uncontrolled"], c["controlled"]
        red = c.get("reduction_percent")
        for i in range(len(mu["peak_d"])):
            lab = (c["label"] + (" (diverged: values up to the stop)" if c["divergence"] else "")) if i == 0 else ""
            r = {k: "—" if red is None else f"{red[k][i]:.1f} %" for k in ("peak_d", "rms_d", "peak_drift", "rms_drift")}
            lines.append(
                f"| {lab} | {i + 1} | {100 * mu['peak_d'][i]:.2f} → {100 * mc['peak_d'][i]:.2f} | "
                f"{r['peak_d']} | {100 * mu['rms_d'][i]:.2f} → {100 * mc['rms_d'][i]:.2f} | "
                f"{r['rms_d']} | {100 * mu['peak_drift'][i]:.2f} → {100 * mc['peak_drift'][i]:.2f} | "
                f"{r['peak_drift']} | {100 * mu['rms_drift'][i]:.2f} → {100 * mc['rms_drift'][i]:.2f} | {r['rms_drift']} | "
                f"{mu['peak_acc_abs'][i]:.2f} → {mc['peak_acc_abs'][i]:.3g} | {mc['peak_U'][i] / 1e6:.3g} | {mc['peak_U_ratio'][i]:.2f} |"
            )
        lines.append(
            f"| | base | base shear {mu['peak_base_shear'] / 1e6:.2f} → {mc['peak_base_shear'] / 1e6:.3g} MN (structural), "
            f"{mu['peak_inertial_base_shear'] / 1e6:.2f} → {mc['peak_inertial_base_shear'] / 1e6:.3g} MN (Σ m ẍa) | | | | | | | | | | |"
        )
    lines += ["", "## Figures", ""]
    for name, file in figures.items():
        lines += [f"![{name}]({file})", ""]
    for extra, why in (summary.get("failed_extras") or {}).items():
        lines += [f"**The {extra} could not be written**: {why}", ""]
    if summary.get("recordings"):
        lines += ["## Replays", ""] + [f"* `rerun {p}`" for p in summary["recordings"]] + [""]
    lines += [
        "## How the paper's words were made measurable",
        "",
        "* *attenuates very well*: peak and RMS displacement of storeys 1 and 4 (the storeys of Fig. 1) reduced by at least 50 % (one of the two: *partly holds*).",
        "* *robust to −25 % / +50 %*: for every reading of the perturbation, no divergence, storey 4 attenuated as above and storey 1 not amplified.",
        "* *converges in 2.12 s*: the first time after which ‖s‖ ≤ Δ holds to the end of the record, Δ from (16) with ‖ω1‖ = sup |ẍg| (*holds only vacuously* when Δ exceeds ‖s‖ at every instant: then the region never constrains the trajectory). The instantaneous reading ‖ω1(t)‖ is reported too.",
        "* *estimates very well in a short time*: |ω0 − ω̂0| within 5 % of the disturbance amplitude on every storey from 1 s on.",
        "* *chattering-free*: less than 1 % of the control power above 50 Hz (the highest mode is 5.1 Hz; a chattering law puts its power near the 500 Hz Nyquist frequency).",
        "* *singularity-free*: every control sample finite.",
        "",
        f"Library versions: {', '.join(f'{k} {v}' for k, v in summary['versions'].items())}.",
        "",
    ]
    return "\n".join(lines)


def run_paper(config: PaperConfig = PaperConfig(), output: Path | str = "dobc-mj-output/paper", *,
              recordings: Path | str | None = "recordings", progress: bool = True, executor=None) -> dict:
    """Run the paper's simulation section and write figures, report, JSON and replays into ``output``.

    ``executor`` runs the simulations: a backend name of :mod:`dobc_mj.evaluation.executors` or an open
    :class:`~dobc_mj.evaluation.executors.Executor` (default: the local process pool). The numbers do not
    depend on it.

    Returns the summary dict written to ``summary.json``.
    """
    start = time.perf_counter()
    folder = check_output_folder(output, "paper output folder")  # before any simulation
    replay_folder = None
    if config.replays and recordings is not None:
        replay_folder = check_output_folder(recordings, "recordings folder")
    from dobc_mj.evaluation.executors import Executor, make_executor

    own_executor = not isinstance(executor, Executor)
    executor = make_executor(executor) if own_executor else executor  # one warm pool for simulations and figures
    try:
        return _run(config, folder, replay_folder, progress, executor, start)
    finally:
        if own_executor:
            executor.close()


def _run(config: PaperConfig, folder: Path, replay_folder, progress: bool, executor, start: float) -> dict:
    cases, motion, design, realism = _simulate(config, progress, executor)
    nom = next(c for c in cases if c.key == "nominal")
    th2 = _theorem2(nom, design, motion) if not nom.controlled.diverged else {}  # the figures need it
    section = realism_rows = None
    if config.realism is not None:
        realism_rows, md, fig = realism_section(config.realism, realism, heading="##")
        section = (md, fig)
    summary: dict = {}

    def analyse() -> None:  # called while the pool works on the robustness map and the extras
        summary.update(_summary(config, cases, motion, design, th2))
        if realism_rows is not None:
            summary[REALISM_KEY] = {"config": config.realism.to_dict(), "cells": realism_rows}

    _write_outputs(summary, analyse, folder, cases, th2, config, motion, replay_folder, executor, section, start,
                   progress)  # fmt: skip
    return summary


def _summary(config: PaperConfig, cases: list[PaperCase], motion, design, th2: dict) -> dict:
    """The job's numbers (summary.json without the robustness map's rows and the outputs' names)."""
    nom = next(c for c in cases if c.key == "nominal")
    rows = {c.key: {"label": c.label, "factor": c.factor, "reading": c.reading} | metrics_row(c) for c in cases}
    obs = _observer_quality(nom.controlled)
    chat = chattering_fraction(nom.controlled.U, config.control_period, CLAIM_THRESHOLDS["chattering_cutoff_hz"])
    allU = np.concatenate([c.controlled.U for c in cases])
    ratios = [np.max(np.abs(c.controlled.U) / (np.diag(c.plant.M) * G)) for c in cases if not c.controlled.diverged]
    singular = {"samples": int(allU.size), "finite": bool(np.all(np.isfinite(allU))),
                "max_U": float(np.max(np.abs(nom.controlled.U))), "max_U_ratio": float(max(ratios)) if ratios else None}
    claims = _claims(cases, rows, th2, obs, chat, singular)
    summary = {
        "config": config.to_dict(),
        "record": {"name": motion.name, "duration_s": motion.duration, "dt_s": motion.dt, "pga_g": motion.pga_g},
        "observer": {"name": config.observer, "lam": float(design.lam),
                     "poles": [[float(p.real), float(p.imag)] for p in design.certificate.poles],
                     "certificate_holds": bool(design.certificate.holds)},
        "claims": claims,
        "theorem2": th2,
        "observer_quality": obs,
        "chattering_power_fraction": chat,
        "singularity": singular,
        "cases": rows,
        "robustness_map": [],  # its rows come from the pool's second pass (_write_outputs)
        "versions": library_versions(),
        "command": " ".join(sys.argv),
    }
    if nom.plant.hysteresis is not None:  # a yielding building: ductility and J7–J10 of every case
        summary["hysteresis"] = _hysteresis_summary(cases)
    return summary


def _write_outputs(summary: dict, analyse, folder: Path, cases, th2: dict, config: PaperConfig, motion,
                   replay_folder, executor, realism=None, start: float | None = None,
                   progress: bool = False) -> None:  # fmt: skip
    """The robustness map's extra plants and the extras (figures, replays) in one pass of the pool — the
    extras need only the cases, so they fill the workers beside the map's episodes, and ``analyse()`` fills
    ``summary`` in this process meanwhile — then the results (summary.json, report.md), all into a temporary
    folder that becomes ``folder`` when complete (:func:`dobc_mj.atomic.atomic_folder`). A failing extra is
    recorded in ``summary["failed_extras"]`` (and the report) instead of losing the results."""
    failed: dict[str, str] = {}
    with atomic_folder(folder) as tmp:
        extras = []  # drawn (figures: here) and written (figures and replays) by the pool's workers
        try:
            from dobc_mj.viz.figures import hysteresis_loops_figure, paper_figures

            drawn = paper_figures(cases, th2, config.factors, note=_figure_note(config, motion),
                                  force_limit=config.force_limit)  # fmt: skip
            nom = next(c for c in cases if c.key == "nominal")
            if nom.plant.hysteresis is not None:
                drawn["hysteresis_loops.png"] = hysteresis_loops_figure(
                    {"uncontrolled": nom.uncontrolled, "DOBC+TSMC": nom.controlled}, nom.plant,
                    title=f"{nom.plant.name}: storey force vs drift (nominal case)")
            if realism is not None:
                drawn[REALISM_FIGURE] = realism[1]
            extras += [_Extra("figures", name, _save_pickled_figure, (pickle.dumps(fig), tmp / name))
                       for name, fig in drawn.items()]  # fmt: skip
        except Exception as exc:  # noqa: BLE001 - an extra: report it, keep the results
            failed["figures"] = f"{type(exc).__name__}: {exc}"
        if replay_folder is not None:
            extras += [_Extra("replays", str(replay_folder / f"paper_{c.key}.rrd"), _save_replay,
                              (replay_folder / f"paper_{c.key}.rrd", c)) for c in cases]  # fmt: skip
        plants = [_MapPlant(config, f, r) for f, r in _map_plan(config)[1]] if config.sweep else []
        tasks = extras + plants
        results = [None] * len(tasks)
        analysed = False
        # Every task is queued before the first result arrives: the analysis runs while the workers work.
        for i, result in executor.as_completed(_run_task, tasks, desc="robustness map, figures, replays",
                                               unit="task", progress=progress and bool(plants)):  # fmt: skip
            results[i] = result
            if not analysed:
                analyse()
                analysed = True
        if not analysed:
            analyse()
        written = {"figures": [], "replays": []}
        for kind, name, error in results[: len(extras)]:
            if error is None:
                written[kind].append(name)
            else:
                failed.setdefault(kind, error)
        if config.sweep:
            summary["robustness_map"] = _robustness_map(config, cases, results[len(extras) :])
        if start is not None:
            summary["wall_time_s"] = time.perf_counter() - start
        summary["figures"] = {name.removesuffix(".png"): name for name in written["figures"]}
        summary["failed_extras"] = failed
        if replay_folder is not None and "replays" not in failed:
            summary["recordings"] = written["replays"]
        (tmp / "summary.json").write_text(json.dumps(jsonable(summary), indent=2, allow_nan=False) + "\n")
        (tmp / "report.md").write_text(_report(summary, summary["figures"], "" if realism is None else realism[0]))


@dataclass(frozen=True)
class _Extra:
    """A figure or a replay to write: ``function(*arguments)``. :meth:`run` returns (kind, name, error or
    None): an extra that fails is reported, never allowed to lose the results."""

    kind: str
    name: str
    function: object
    arguments: tuple

    def run(self) -> tuple[str, str, str | None]:
        try:
            self.function(*self.arguments)
        except Exception as exc:  # noqa: BLE001
            return self.kind, self.name, f"{type(exc).__name__}: {exc}"
        return self.kind, self.name, None


def _save_pickled_figure(blob: bytes, path: Path) -> None:
    """Save the figure pickled in ``blob``. A figure travels to the worker as bytes: unpickled there its
    arrays are the worker's own (Ray would hand a pickled Figure over with read-only numpy arrays, which
    matplotlib writes into while drawing)."""
    from dobc_mj.viz.figures import save_figure

    save_figure(pickle.loads(blob), path)


def _save_replay(path: Path, case: PaperCase) -> None:
    from dobc_mj.viz.replay import save_run

    save_run(path, case.controlled, uncontrolled=case.uncontrolled)


def _figure_note(config: PaperConfig, motion) -> str:
    """What every figure was run with: record, PGA, ω0, model, step."""
    xi0 = ", ".join(f"{x:g}" for x in config.xi0)
    return (f"{motion.name}, PGA {motion.pga_g:.3f} g, {motion.duration:.2f} s · ω0 = V ξ (the paper's W, V), "
            f"ξ(0) = ({xi0}) · observer {config.observer} · RK4, h = {config.timestep * 1e3:g} ms, control "
            f"{config.control_period * 1e3:g} ms · force limit {_fmt_force(config.force_limit)} · design: nominal model")


def _hysteresis_summary(cases: list[PaperCase]) -> dict:
    """Per case: peak ductility demand per storey (uncontrolled, controlled), storeys that yielded, J7–J10."""
    from dobc_mj.evaluation.metrics import hysteretic_criteria, hysteretic_response

    out = {}
    for c in cases:
        u = hysteretic_response(c.uncontrolled, c.plant)
        row = {"uncontrolled_peak_ductility": u.peak_ductility.tolist(), "uncontrolled_plastic_storeys": u.plastic_storeys}
        if not c.uncontrolled.diverged:
            r = hysteretic_response(c.controlled, c.plant)
            row |= {"controlled_peak_ductility": r.peak_ductility.tolist(), "controlled_plastic_storeys": r.plastic_storeys}
            try:
                row |= hysteretic_criteria(r, u, c.plant).as_dict()
            except ValueError as exc:
                row["criteria_error"] = str(exc)
        out[c.key] = row
    return out


# ------------------------------------------------------------------------------------------- CLI
