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
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dobc_mj import library_versions
from dobc_mj.model.disturbance import DEFAULT_XI0, paper_exosystem
from dobc_mj.model.ground_motion import load_record
from dobc_mj.evaluation.failures import classify_run
from dobc_mj.evaluation.metrics import benchmark_criteria, response_metrics
from dobc_mj.physics.simulation import ShearFrameSim, SimResult
from dobc_mj.model.structure import Structure, paper_building
from dobc_mj.model.units import G
from dobc_mj.viz.figures import paper_figures, save_figure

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


def _simulate(config: PaperConfig, progress: bool) -> tuple[list[PaperCase], object, object]:
    from dobc_mj.control.registry import make_controller, make_observer_design

    nominal = paper_building()
    motion = load_record(config.record)
    if config.duration:
        motion = motion.truncated(config.duration)
    exo = paper_exosystem(np.asarray(config.xi0, float))
    design = make_observer_design(nominal, config.observer)
    specs = _cases(config)
    out = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(specs), desc="dobc-mj paper", unit="case")
    for key, label, factor, reading in specs:
        plant = nominal if factor == 0 else nominal.perturbed(factor, reading)
        sim = ShearFrameSim(plant, timestep=config.timestep, force_limit=config.force_limit)
        unc = sim.run_record(motion, exosystem=exo)
        ctl = make_controller("dobc-tsmc", nominal, observer=config.observer)
        res = sim.run_record(motion, controller=ctl, control_period=config.control_period, exosystem=exo)
        out.append(PaperCase(key, label, factor, reading, plant, unc, res))
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return out, motion, design


def _robustness_map(config: PaperConfig, cases: list[PaperCase], motion, progress: bool) -> list[dict]:
    """Stability and peak response of DOBC+TSMC over perturbation factors × readings (controlled runs only)."""
    from dobc_mj.control.registry import make_controller

    nominal = paper_building()
    exo = paper_exosystem(np.asarray(config.xi0, float))
    done = {(c.factor, c.reading): c.controlled for c in cases}
    factors = sorted(set(config.sweep) | {c.factor for c in cases})
    todo = [(f, r) for f in factors for r in config.readings if (f, r) not in done and not (f == 0 and (0.0, "MCK") in done)]
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc="robustness map", unit="run")
    rows = []
    for f in factors:
        for r in config.readings:
            res = done.get((f, r)) or (done.get((0.0, "MCK")) if f == 0 else None)
            if res is None:
                plant = nominal.perturbed(f, r)
                sim = ShearFrameSim(plant, timestep=config.timestep, force_limit=config.force_limit)
                res = sim.run_record(motion, controller=make_controller("dobc-tsmc", nominal, observer=config.observer),
                                     control_period=config.control_period, exosystem=exo)
                if bar is not None:
                    bar.update(1)
            div = res.divergence
            rows.append({
                "factor": f, "reading": r, "diverged": div is not None,
                "diverged_at_s": None if div is None else div.time,
                "diverged_storey": None if div is None else div.storey,
                "peak_d4_m": None if div is not None else float(np.max(np.abs(res.d[:, -1]))),
                "peak_U_MN": None if div is not None else float(np.max(np.abs(res.U)) / 1e6),
            })
    if bar is not None:
        bar.close()
    return rows


# ------------------------------------------------------------------------------------------- analysis
def _first_time_inside(t: np.ndarray, inside: np.ndarray) -> float | None:
    """First time after which ``inside`` holds until the end (None if it never settles)."""
    if inside.size == 0 or not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    return float(t[0] if outside.size == 0 else t[min(outside[-1] + 1, t.size - 1)])


def _chattering_fraction(U: np.ndarray, dt: float, cutoff_hz: float) -> float:
    """Share of the (mean-removed) control power above ``cutoff_hz``, worst storey."""
    worst = 0.0
    for u in U.T:
        spec = np.abs(np.fft.rfft(u - u.mean())) ** 2
        f = np.fft.rfftfreq(u.size, dt)
        total = spec.sum()
        if total > 0:
            worst = max(worst, float(spec[f > cutoff_hz].sum() / total))
    return worst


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
                  f"({singular['max_U_ratio']:.2f} × the storey weight)"),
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
def _report(summary: dict, figures: dict[str, str]) -> str:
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
              recordings: Path | str | None = "recordings", progress: bool = True) -> dict:
    """Run the paper's simulation section and write figures, report, JSON and replays into ``output``.

    Returns the summary dict written to ``summary.json``.
    """
    start = time.perf_counter()
    folder = Path(output)
    folder.mkdir(parents=True, exist_ok=True)
    cases, motion, design = _simulate(config, progress)
    robustness = _robustness_map(config, cases, motion, progress) if config.sweep else []
    by_key = {c.key: c for c in cases}
    nom = by_key["nominal"]
    rows = {c.key: {"label": c.label, "factor": c.factor, "reading": c.reading} | metrics_row(c) for c in cases}
    th2 = _theorem2(nom, design, motion) if not nom.controlled.diverged else {}
    obs = _observer_quality(nom.controlled)
    chat = _chattering_fraction(nom.controlled.U, config.control_period, CLAIM_THRESHOLDS["chattering_cutoff_hz"])
    allU = np.concatenate([c.controlled.U for c in cases])
    ratios = [np.max(np.abs(c.controlled.U) / (np.diag(c.plant.M) * G)) for c in cases if not c.controlled.diverged]
    singular = {"samples": int(allU.size), "finite": bool(np.all(np.isfinite(allU))),
                "max_U": float(np.max(np.abs(nom.controlled.U))), "max_U_ratio": float(max(ratios) if ratios else np.nan)}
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
        "robustness_map": robustness,
        "versions": library_versions(),
        "command": " ".join(sys.argv),
    }
    figures = {}
    for name, fig in paper_figures(cases, th2, config.factors).items():
        save_figure(fig, folder / name)
        figures[name.removesuffix(".png")] = name
    summary["figures"] = figures
    if config.replays and recordings is not None:
        summary["recordings"] = _replays(cases, Path(recordings))
    summary["wall_time_s"] = time.perf_counter() - start
    (folder / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_default) + "\n")
    (folder / "report.md").write_text(_report(summary, figures))
    return summary


def _replays(cases: list[PaperCase], folder: Path) -> list[str]:
    from dobc_mj.viz.replay import save_run

    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for c in cases:
        path = folder / f"paper_{c.key}.rrd"
        save_run(path, c.controlled, uncontrolled=c.uncontrolled)
        out.append(str(path))
    return out


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(f"not JSON serialisable: {type(o)}")


# ------------------------------------------------------------------------------------------- CLI
