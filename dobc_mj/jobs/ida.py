"""``dobc-mj ida``: incremental dynamic analysis and fragility curves of every controller.

Writes into the output folder:

* ``ida_episodes.csv`` — the tidy table, a row per episode (inputs and metrics), appended as episodes
  finish; rerunning the same command resumes from it (finished episodes are skipped);
* ``ida_config.json`` — the settings the table was made with (a rerun with other settings is refused);
* ``ida.md`` and ``ida.json`` — capacities per record, 16/50/84 % fractiles, median collapse intensity and
  lognormal fragility (θ, β) per controller and limit state;
* ``ida_curves.png`` and ``fragility.png``.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

from dobc_mj import library_versions
from dobc_mj.evaluation.ida import (
    DEFAULT_IDA_CONTROLLERS,
    TABLE_COLUMNS,
    TABLE_KEY,
    HuntFill,
    intensity_measure,
    run_ida,
)
from dobc_mj.evaluation.sweep_table import SweepTable
from dobc_mj.viz.figures import fragility_figure, ida_figure, save_figure

__all__ = ["run_ida_job", "DEFAULT_OUTPUT", "TABLE_NAME"]

DEFAULT_OUTPUT = "dobc-mj-output/ida"
TABLE_NAME = "ida_episodes.csv"


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _fmt(x, digits: int = 3) -> str:
    return "—" if x is None else (f"{x:.{digits}g}" if isinstance(x, float) else str(x))


def _markdown(result: dict, config: dict) -> str:
    s = result["summary"]
    im = result["im"]
    lines = [
        "# Incremental dynamic analysis and fragility",
        "",
        f"IM: **{im.name}** ({im.unit}); EDP: peak inter-storey drift ratio (max over storeys). Limit states: "
        + ", ".join(f"{100 * x:g} %" for x in s["limit_states"])
        + " — the last stands for collapse (the frame is linear elastic; a diverged or failed run also counts "
        "as collapse). Hunt-and-fill (Vamvatsikos & Cornell 2002): "
        f"start {config['rule']['start']:g}, step {config['rule']['step']:g} + {config['rule']['step_increment']:g} "
        f"per run, ≤ {config['rule']['max_runs']} runs per curve, collapse bracketed to "
        f"{100 * config['rule']['tolerance']:g} %. Exogenous disturbance ω0: "
        f"{'on (not scaled)' if config['disturbance'] else 'off'}; force limit: "
        f"{'none' if config['force_limit'] is None else format(config['force_limit'], '.3g') + ' N'}.",
        "",
        "## Median collapse intensity and capacity fractiles",
        "",
        "| controller | episodes | limit state | records reaching it | 16 % | 50 % | 84 % | fragility θ | β |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for c, cs in s["controllers"].items():
        for k, (ls, st) in enumerate(cs["limit_states"].items()):
            fr, fit = st["fractiles"], st["fragility"]
            lines.append(
                f"| {c if k == 0 else ''} | {cs['episodes'] if k == 0 else ''} | {100 * float(ls):g} % | "
                f"{st['reached']}/{len(st['capacities'])} | {_fmt(fr['16'])} | {_fmt(fr['50'])} | {_fmt(fr['84'])} | "
                f"{_fmt(fit.get('theta'))} | {_fmt(fit.get('beta'), 2)} |"
            )
    lines += ["", "A fractile shown as — lies beyond the traced range (records that never reached the limit state "
              "within the run budget are right-censored there; the fragility fit treats them as censored).", "",
              "## Capacities per record", "",
              "| controller | record | " + " | ".join(f"{100 * x:g} %" for x in s["limit_states"])
              + " | collapse bracket | traced up to |",
              "| --- | --- |" + " --- |" * (len(s["limit_states"]) + 2)]  # fmt: skip
    for c, cs in s["controllers"].items():
        for r, cur in cs["records"].items():
            br = cur["collapse_bracket"]
            lines.append(f"| {c} | {r} | " + " | ".join(_fmt(v) for v in cur["capacities"].values())
                         + f" | {'—' if br is None else f'{br[0]:.3g} – {br[1]:.3g}'} | {_fmt(cur['censored_at'])} |")
    lines += ["", "![IDA curves](ida_curves.png)", "", "![fragility](fragility.png)", "",
              f"Episodes: {result['episodes_run']} run now, {result['episodes_resumed']} taken from the table "
              f"(`{TABLE_NAME}`).", ""]  # fmt: skip
    return "\n".join(lines)


def _jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def run_ida_job(controllers=DEFAULT_IDA_CONTROLLERS, records=None, *, im: str = "pga", rule: HuntFill = HuntFill(),
                output=DEFAULT_OUTPUT, executor=None, duration: float | None = None, disturbance: bool = True,
                force_limit: float | None = None, fresh: bool = False, progress: bool = True) -> dict:  # fmt: skip
    """Run (or resume) the IDA in ``output`` and write its table, report, JSON and figures.

    ``executor``: a backend name or an open :class:`~dobc_mj.evaluation.executors.Executor` (default: the
    local pool). ``fresh`` starts a new table instead of resuming. Returns the JSON payload (dict).
    Interrupting (KeyboardInterrupt) leaves the table with whole rows only; the same call resumes.
    """
    from dobc_mj.evaluation.compare import DEFAULT_RECORDS
    from dobc_mj.evaluation.executors import Executor, make_executor

    start = time.perf_counter()
    measure = intensity_measure(im)
    records = list(DEFAULT_RECORDS if records is None else records)
    folder = Path(output)
    folder.mkdir(parents=True, exist_ok=True)
    config = {"im": measure.name, "rule": rule.to_dict(), "duration": duration, "disturbance": bool(disturbance),
              "force_limit": force_limit}  # fmt: skip
    cfg_path, table_path = folder / "ida_config.json", folder / TABLE_NAME
    if fresh:
        table_path.unlink(missing_ok=True)
    if table_path.exists() and cfg_path.exists() and SweepTable(table_path, TABLE_COLUMNS, TABLE_KEY).rows():
        old = json.loads(cfg_path.read_text())
        if _jsonable(old) != _jsonable(json.loads(json.dumps(config))):
            raise ValueError(f"{table_path} was made with other settings ({cfg_path}); pass --fresh to start over "
                             "or choose another output folder")  # fmt: skip
    _write_atomic(cfg_path, json.dumps(config, indent=2) + "\n")
    table = SweepTable(table_path, TABLE_COLUMNS, TABLE_KEY)
    own = not isinstance(executor, Executor)
    ex = make_executor(executor) if own else executor
    try:
        result = run_ida(controllers, records, im=measure.name, rule=rule, table=table, executor=ex,
                         duration=duration, disturbance=disturbance, force_limit=force_limit, progress=progress)  # fmt: skip
    finally:
        if own:
            ex.close()
    summary = result["summary"]
    note = (f"records: {', '.join(records)}{'' if duration is None else f' (first {duration:g} s)'} · IM {measure.name} "
            f"· ω0 {'on' if disturbance else 'off'} · force limit "
            f"{'none' if force_limit is None else format(force_limit, '.3g') + ' N'}")  # fmt: skip
    label = measure.label or f"{measure.name} ({measure.unit})"
    save_figure(ida_figure(summary, label, note), folder / "ida_curves.png")
    save_figure(fragility_figure(summary, label, note), folder / "fragility.png")
    _write_atomic(folder / "ida.md", _markdown(result, config))
    payload = {"config": config, "records": records, "controllers": list(summary["controllers"]),
               "summary": summary, "episodes_run": result["episodes_run"],
               "episodes_resumed": result["episodes_resumed"], "rounds": result["rounds"],
               "files": {k: str(folder / v) for k, v in (("table", TABLE_NAME), ("markdown", "ida.md"),
                         ("curves", "ida_curves.png"), ("fragility", "fragility.png"))},
               "versions": library_versions(), "wall_time_s": time.perf_counter() - start}  # fmt: skip
    _write_atomic(folder / "ida.json", json.dumps(_jsonable(payload), indent=2) + "\n")
    return payload
