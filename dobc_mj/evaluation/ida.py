"""Incremental dynamic analysis (Vamvatsikos & Cornell 2002): each record scaled up until a limit state.

For every (record, controller) pair an *IDA curve* is traced: the record is scaled to a sequence of
intensities (IM, e.g. PGA) and the response (EDP: the peak inter-storey drift ratio, max over storeys) is
recorded, until the structure reaches the highest limit state or the run fails (diverges / errors: the
run's failure class). The intensities are chosen by the **hunt-and-fill** algorithm:

* *hunt up*: IM_1 = ``start``, then steps that grow by ``step_increment`` (IM_{k+1} = IM_k + ``step`` +
  (k − 1) ``step_increment``) until the first "collapse" (the highest limit state exceeded, or a failure);
* *bracket*: bisect between the highest IM that did not collapse and the lowest that did, until the gap is
  below ``tolerance`` × that IM;
* *fill*: the runs left of the budget ``max_runs`` go to the midpoints of the widest gaps below collapse.

The next intensities of a curve are a function of its finished episodes only (:func:`next_intensities`),
so a sweep advances all curves together, round by round, through any executor, and an interrupted sweep
resumes from its table (:class:`dobc_mj.evaluation.sweep_table.SweepTable`) exactly where it stopped.

The model of the building is linear elastic: it has no collapse of its own. Its "collapse" here is the
highest limit state (a 2.5 % drift ratio by default) or a diverged/failed run.

Intensity measures are pluggable (:func:`register_intensity_measure`); the built-in is PGA in g. An IM must
scale linearly with the record's amplitude (PGA, Sa(T1), PGV do): a target IM x is reached by
``GroundMotion.scaled(x / im(record))``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

__all__ = [
    "IntensityMeasure",
    "INTENSITY_MEASURES",
    "register_intensity_measure",
    "intensity_measure",
    "HuntFill",
    "IDAPoint",
    "DEFAULT_LIMIT_STATES",
    "DEFAULT_IDA_CONTROLLERS",
    "next_intensities",
    "curve_capacities",
    "fractiles",
    "im_given_edp",
    "IDAEpisode",
    "TABLE_COLUMNS",
    "TABLE_KEY",
    "run_ida",
    "run_ida_episode",
    "summarize_ida",
]

#: Peak drift ratios of the limit states (0.5 %, 1 %, 2.5 %); the last one stands for collapse.
DEFAULT_LIMIT_STATES = (0.005, 0.01, 0.025)
#: Controllers of ``dobc-mj ida`` by default.
DEFAULT_IDA_CONTROLLERS = ("uncontrolled", "lqr", "hinf", "dobc-tsmc")


# ---------------------------------------------------------------------------------------------- IM
@dataclass(frozen=True)
class IntensityMeasure:
    """An intensity measure of a ground motion, linear in the record's amplitude.

    Attributes
    ----------
    name : str
    unit : str
    of : callable
        ``of(motion) -> float`` for a :class:`~dobc_mj.model.ground_motion.GroundMotion`.
    label : str
        Axis label.
    """

    name: str
    unit: str
    of: Callable
    label: str = ""

    def scale_for(self, motion, target: float) -> float:
        """The factor that brings ``motion`` to intensity ``target`` (``motion.scaled(factor)``)."""
        value = float(self.of(motion))
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"intensity measure {self.name} of record {motion.name!r} is {value!r}: cannot scale")
        return float(target) / value


def _pga_g(motion) -> float:
    return float(motion.pga_g)


INTENSITY_MEASURES: dict[str, IntensityMeasure] = {
    "pga": IntensityMeasure("pga", "g", _pga_g, "PGA (g)"),
}


def register_intensity_measure(im: IntensityMeasure, *, replace: bool = False) -> None:
    """Make ``im`` available by its name (e.g. a Sa(T1) from the model layer's spectra)."""
    key = im.name.strip().lower()
    if key in INTENSITY_MEASURES and not replace:
        raise ValueError(f"intensity measure {key!r} is already registered (pass replace=True)")
    INTENSITY_MEASURES[key] = im


def intensity_measure(name: str) -> IntensityMeasure:
    key = str(name).strip().lower()
    if key not in INTENSITY_MEASURES:
        raise ValueError(f"unknown intensity measure {name!r}; expected one of {', '.join(INTENSITY_MEASURES)}")
    return INTENSITY_MEASURES[key]


# ---------------------------------------------------------------------------------------------- hunt & fill
@dataclass(frozen=True)
class HuntFill:
    """Parameters of the hunt-and-fill tracing (IM units of the intensity measure, e.g. g).

    Attributes
    ----------
    start, step, step_increment : float
        First IM, first step, growth of the step at every hunt run.
    max_runs : int
        Episodes per curve at most.
    tolerance : float
        Stop bracketing when (IM_collapse − IM_last_ok) ≤ tolerance × IM_collapse.
    limit_states : tuple of float
        Peak drift ratios; exceeding the last one is collapse.
    """

    start: float = 0.1
    step: float = 0.1
    step_increment: float = 0.05
    max_runs: int = 14
    tolerance: float = 0.05
    limit_states: tuple = DEFAULT_LIMIT_STATES

    def __post_init__(self):
        for name in ("start", "step", "tolerance"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"hunt-and-fill {name} must be a positive number, got {getattr(self, name)!r}")
        if not (math.isfinite(float(self.step_increment)) and float(self.step_increment) >= 0):
            raise ValueError(f"hunt-and-fill step_increment must be ≥ 0, got {self.step_increment!r}")
        if int(self.max_runs) < 2:
            raise ValueError(f"hunt-and-fill max_runs must be ≥ 2, got {self.max_runs!r}")
        ls = tuple(float(x) for x in self.limit_states)
        if not ls or any(not (math.isfinite(x) and x > 0) for x in ls) or list(ls) != sorted(set(ls)):
            raise ValueError(f"limit states must be increasing positive drift ratios, got {self.limit_states!r}")
        object.__setattr__(self, "limit_states", ls)
        object.__setattr__(self, "max_runs", int(self.max_runs))

    @property
    def collapse_drift(self) -> float:
        return self.limit_states[-1]

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class IDAPoint:
    """One finished episode of a curve: intensity, response and whether it counts as collapse.

    ``edp`` is the peak drift ratio (None when the run failed before a response could be measured);
    ``failed`` is True for a diverged or failed run.
    """

    im: float
    edp: float | None
    failed: bool = False
    status: str = "ok"

    def collapsed(self, rule: HuntFill) -> bool:
        return self.failed or self.edp is None or not (self.edp < rule.collapse_drift)


def _key(x: float) -> float:
    """IM values are compared rounded (a table written as text gives them back to ~1e-15)."""
    return round(float(x), 10)


def next_intensities(points: list[IDAPoint], rule: HuntFill) -> list[float]:
    """The intensities to run next for a curve with ``points`` finished ([] when the curve is done).

    Hunt and bracket propose one intensity (each depends on the last result); the fill phase proposes all
    its remaining runs at once.
    """
    pts = sorted(points, key=lambda p: p.im)
    n = len(pts)
    if n >= rule.max_runs:
        return []
    if n == 0:
        return [_key(rule.start)]
    seen = {_key(p.im) for p in pts}
    down = [p for p in pts if p.collapsed(rule)]
    if not down:  # hunt up: the step grows at every run
        return [_key(pts[-1].im + rule.step + (n - 1) * rule.step_increment)]
    first = down[0].im
    below = [p.im for p in pts if not p.collapsed(rule) and p.im < first]
    lo = max(below, default=0.0)
    if first - lo > rule.tolerance * first:  # bracket the collapse intensity
        mid = _key(0.5 * (lo + first))
        if mid not in seen:
            return [mid]
    # fill: the widest gaps below collapse (from 0), all at once
    grid = [0.0] + sorted(x for x in below)
    gaps = sorted(((b - a, 0.5 * (a + b)) for a, b in zip(grid, grid[1:] + [first])), reverse=True)
    out = []
    for _, mid in gaps:
        if len(out) >= rule.max_runs - n:
            break
        mid = _key(mid)
        if mid not in seen and mid > 0:
            out.append(mid)
            seen.add(mid)
    return sorted(out)


def curve_capacities(points: list[IDAPoint], rule: HuntFill) -> dict:
    """IM capacities of one IDA curve.

    Returns
    -------
    dict
        ``capacities``: limit state → IM at which the curve first reaches it (linear interpolation on the
        IM–EDP curve; for collapse, the highest IM that did not collapse), or None when not reached within
        the traced range (right-censored); ``censored_at``: the highest IM traced; ``collapse_bracket``:
        (last IM without collapse, first IM with collapse) or None.
    """
    pts = sorted(points, key=lambda p: p.im)
    down = [p for p in pts if p.collapsed(rule)]
    first = down[0].im if down else math.inf
    ok = [p for p in pts if not p.collapsed(rule) and p.im < first]
    lo = ok[-1].im if ok else 0.0
    caps = {}
    for ls in rule.limit_states[:-1]:
        cap = None
        prev_im, prev_edp = 0.0, 0.0
        for p in ok:
            if p.edp >= ls:
                cap = prev_im + (ls - prev_edp) * (p.im - prev_im) / (p.edp - prev_edp) if p.edp > prev_edp else p.im
                break
            prev_im, prev_edp = p.im, p.edp
        if cap is None and down:  # the curve collapsed before reaching ls: flatline at lo
            cap = lo
        caps[ls] = cap
    caps[rule.collapse_drift] = lo if down else None
    return {
        "capacities": caps,
        "censored_at": max((p.im for p in pts), default=None),
        "collapse_bracket": (lo, first) if down else None,
    }


def im_given_edp(points: list[IDAPoint], rule: HuntFill, edp_grid: np.ndarray) -> np.ndarray:
    """The curve read as IM(EDP): the lowest IM at which the EDP reaches each grid value (inf: never)."""
    pts = sorted(points, key=lambda p: p.im)
    out = np.full(len(edp_grid), np.inf)
    ims = [0.0]
    edps = [0.0]
    for p in pts:
        if p.collapsed(rule):
            ims.append(ims[-1])
            edps.append(math.inf)  # flatline: every EDP beyond is reached at the last IM
            break
        ims.append(p.im)
        edps.append(p.edp)
    for j, x in enumerate(edp_grid):
        for k in range(1, len(ims)):
            if edps[k] >= x:
                if math.isinf(edps[k]):
                    out[j] = ims[k]
                elif edps[k] > edps[k - 1]:
                    out[j] = ims[k - 1] + (x - edps[k - 1]) * (ims[k] - ims[k - 1]) / (edps[k] - edps[k - 1])
                else:
                    out[j] = ims[k]
                break
    return out


def fractiles(values, qs=(0.16, 0.5, 0.84)) -> list[float | None]:
    """Empirical fractiles (linear interpolation of the order statistics); censored values are +inf.

    A fractile that falls among the censored values is None (not reached within the traced range).
    """
    v = np.sort(np.asarray([math.inf if x is None else float(x) for x in values], float))
    if v.size == 0:
        return [None for _ in qs]
    out = []
    for q in qs:
        pos = q * (v.size - 1)
        a, b = v[int(math.floor(pos))], v[int(math.ceil(pos))]
        x = a + (pos - math.floor(pos)) * (b - a) if math.isfinite(b) else (a if pos == math.floor(pos) else math.inf)
        out.append(float(x) if math.isfinite(x) else None)
    return out


@dataclass
class Curve:
    """The episodes of one (record, controller) IDA curve."""

    controller: str
    record: str
    points: list = field(default_factory=list)


# ---------------------------------------------------------------------------------------------- the study
#: Columns of the IDA table (one row per episode) and their types.
TABLE_COLUMNS = {
    "controller": str, "record": str, "im_name": str, "im": float, "scale": float, "duration_s": float,
    "disturbance": bool, "force_limit_N": float, "status": str, "peak_drift_ratio": float,
    "diverged_at_s": float, "diverged_storey": int, "reason": str, "peak_acc_abs": float, "peak_force_N": float,
    "wall_time_s": float,
}  # fmt: skip
#: The columns that identify an episode of the table.
TABLE_KEY = ("controller", "record", "im_name", "im")


@dataclass(frozen=True)
class IDAEpisode:
    """One episode of an IDA: a compare episode (record scaled to ``im``) and the row fields it reports."""

    controller: str
    record: str
    im_name: str
    im: float
    task: object  # dobc_mj.evaluation.compare.EpisodeTask


def run_ida_episode(ep: IDAEpisode) -> dict:
    """Simulate ``ep`` (in a worker) and reduce it to a table row."""
    from dobc_mj.evaluation.compare import run_episode

    out = run_episode(ep.task)
    m = out["metrics"]
    t = ep.task
    row = {"controller": ep.controller, "record": ep.record, "im_name": ep.im_name, "im": float(ep.im),
           "scale": float(t.scale), "duration_s": None, "disturbance": bool(t.disturbance),
           "force_limit_N": t.force_limit, "status": "error", "peak_drift_ratio": None, "diverged_at_s": None,
           "diverged_storey": None, "reason": out["error"], "peak_acc_abs": None, "peak_force_N": None,
           "wall_time_s": float(out["wall_time"])}  # fmt: skip
    if m is not None:
        row.update(duration_s=float(m.duration), peak_drift_ratio=float(np.max(m.peak_drift_ratio)),
                   peak_acc_abs=float(np.max(m.peak_acc_abs)), peak_force_N=float(np.max(m.peak_U)),
                   status="diverged" if m.diverged else "ok")  # fmt: skip
        if m.diverged:
            d = m.divergence
            row.update(diverged_at_s=float(d.time), diverged_storey=int(d.storey), reason=d.reason)
    return row


def point_of(row: dict) -> IDAPoint:
    failed = row["status"] != "ok"
    return IDAPoint(float(row["im"]), None if failed else row["peak_drift_ratio"], failed, row["status"])


def run_ida(
    controllers=DEFAULT_IDA_CONTROLLERS,
    records=None,
    *,
    im: str = "pga",
    rule: HuntFill = HuntFill(),
    table,
    executor,
    duration: float | None = None,
    disturbance: bool = True,
    force_limit: float | None = None,
    progress: bool = True,
) -> dict:
    """Trace the IDA curve of every (record, controller), appending each episode to ``table`` as it ends.

    Parameters
    ----------
    controllers : sequence of str
        Controller names (``"uncontrolled"`` included).
    records : sequence of str, optional
        Record names or files (default: compare's four records).
    im : str
        Intensity measure name (:data:`INTENSITY_MEASURES`).
    rule : HuntFill
    table : SweepTable
        With :data:`TABLE_COLUMNS` and :data:`TABLE_KEY`; episodes already in it are not run again.
    executor : Executor
    duration : float, s, optional
        Truncate every record (quick runs).
    disturbance : bool
        Apply the exogenous disturbance ω0 (not scaled with the record).
    force_limit : float, N, optional
        Actuator capacity of every controller.

    Returns
    -------
    dict
        ``curves`` (per controller, per record: points and capacities), ``summary`` (per controller:
        capacity fractiles per limit state, median collapse IM, lognormal fragility per limit state),
        ``episodes_run`` and ``episodes_resumed``.
    """
    from dobc_mj.evaluation.compare import DEFAULT_RECORDS, EpisodeTask, Perturbation, controller_names
    from dobc_mj.evaluation.compare import episode_motion as _motion

    measure = intensity_measure(im)
    names = controller_names()
    controllers = list(dict.fromkeys(controllers))
    unknown = [c for c in controllers if c not in names]
    if unknown or not controllers:
        raise ValueError(f"unknown controller(s) {', '.join(map(repr, unknown)) or '(none)'}; expected some of "
                         f"{', '.join(names)}")  # fmt: skip
    records = list(dict.fromkeys(str(r) for r in (DEFAULT_RECORDS if records is None else records)))
    if not records:
        raise ValueError("no record to run")
    if duration is not None and not (math.isfinite(float(duration)) and float(duration) > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    dur = None if duration is None else float(duration)
    base_im = {r: float(measure.of(_motion(r, 1.0, dur))) for r in records}  # also validates every record
    for r, v in base_im.items():
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"record {r!r}: its {measure.name} is {v!r}; cannot scale it")
    nominal = Perturbation("nominal", 0.0, "MCK")
    curves = {(c, r): [] for c in controllers for r in records}
    resumed = 0
    for row in table.rows():
        k = (row["controller"], row["record"])
        if k in curves and row["im_name"] == measure.name:
            curves[k].append(point_of(row))
            resumed += 1
    ran = 0
    rounds = 0
    while True:
        todo = []
        for (c, r), pts in curves.items():
            for x in next_intensities(pts, rule):
                task = EpisodeTask(None if c == "uncontrolled" else c, r, x / base_im[r], nominal, dur,
                                   bool(disturbance), None, 1e-3, None,
                                   None if force_limit is None else float(force_limit))  # fmt: skip
                todo.append(IDAEpisode(c, r, measure.name, x, task))
        if not todo:
            break
        rounds += 1
        todo.sort(key=lambda e: (-_motion(e.record, 1.0, dur).duration, e.controller == "uncontrolled"))
        for _, row in executor.as_completed(run_ida_episode, todo, desc=f"ida round {rounds}", unit="episode",
                                            progress=progress):  # fmt: skip
            table.append(row)
            curves[(row["controller"], row["record"])].append(point_of(row))
            ran += 1
    return {"curves": curves, "summary": summarize_ida(curves, controllers, records, rule),
            "episodes_run": ran, "episodes_resumed": resumed, "rounds": rounds, "im": measure}


def summarize_ida(curves: dict, controllers, records, rule: HuntFill, n_edp: int = 25) -> dict:
    """Capacities per curve; per controller their fractiles, the IDA fractile curves and the fragilities."""
    from dobc_mj.evaluation.fragility import fit_capacities

    edp_grid = np.linspace(0.0, rule.collapse_drift, n_edp + 1)[1:]
    out = {"edp_grid": edp_grid.tolist(), "limit_states": list(rule.limit_states), "controllers": {}}
    for c in controllers:
        per_record = {}
        ims_at = []
        for r in records:
            pts = curves[(c, r)]
            cap = curve_capacities(pts, rule)
            per_record[r] = {"points": [asdict(p) for p in sorted(pts, key=lambda p: p.im)], **cap,
                             "capacities": {f"{ls:g}": v for ls, v in cap["capacities"].items()}}  # fmt: skip
            ims_at.append(im_given_edp(pts, rule, edp_grid))
        ims_at = np.array(ims_at)
        frac_curves = {f"{int(q * 100)}": [fractiles(ims_at[:, j], (q,))[0] for j in range(edp_grid.size)]
                       for q in (0.16, 0.5, 0.84)}  # fmt: skip
        states = {}
        for ls in rule.limit_states:
            caps = [per_record[r]["capacities"][f"{ls:g}"] for r in records]
            cens = [per_record[r]["censored_at"] for r in records]
            q16, q50, q84 = fractiles(caps)
            try:
                fit = fit_capacities(caps, cens).to_dict()
            except ValueError as exc:
                fit = {"error": str(exc)}
            states[f"{ls:g}"] = {"capacities": caps, "fractiles": {"16": q16, "50": q50, "84": q84},
                                 "reached": sum(x is not None for x in caps), "fragility": fit}  # fmt: skip
        out["controllers"][c] = {
            "records": per_record, "fractile_curves": frac_curves, "limit_states": states,
            "median_collapse_im": states[f"{rule.collapse_drift:g}"]["fractiles"]["50"],
            "episodes": sum(len(curves[(c, r)]) for r in records),
        }  # fmt: skip
    return out
