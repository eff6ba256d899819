"""Figures of the jobs, built as :class:`matplotlib.figure.Figure` objects.

No backend is selected and pyplot is never imported: a user's notebook backend is left alone, and the jobs
save the figures they get (``Figure.savefig`` renders with Agg on its own).
"""

from __future__ import annotations

import matplotlib
import matplotlib.transforms as mtransforms
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle

from dobc_mj.evaluation.metrics import CRITERIA
from dobc_mj.model.structure import paper_building
from dobc_mj.model.units import G

__all__ = ["paper_figures", "compare_figure", "ida_figure", "fragility_figure", "save_figure",
           "save_compare_figure", "envelope", "validation_study_figure", "hysteresis_loops_figure",
           "learning_curve_figure", "realism_figure"]


def _subplots(*args, constrained_layout: bool = False, **kwargs):
    figsize = kwargs.pop("figsize", None)
    fig = Figure(figsize=figsize, layout="constrained" if constrained_layout else None)
    return fig, fig.subplots(*args, **kwargs)


def _fixed_margins(fig: Figure, rows: int = 1, cols: int = 1, foot: float = 0.0, *, left: float = 0.8,
                   right: float = 0.2, top: float = 0.35, bottom: float = 0.55, hgap: float = 0.8,
                   wgap: float = 0.85) -> None:  # fmt: skip
    """Place a ``rows`` × ``cols`` grid with margins and gaps in inches (``foot``: extra room at the bottom,
    for a note). A fixed layout is drawn once; a tight or constrained one draws the figure twice (once to
    measure its texts), which is most of a figure's cost here."""
    W, H = fig.get_size_inches()
    aw = (W - left - right - (cols - 1) * wgap) / cols
    ah = (H - top - bottom - foot - (rows - 1) * hgap) / rows
    fig.subplots_adjust(left=left / W, right=1 - right / W, bottom=(bottom + foot) / H, top=1 - top / H,
                        wspace=wgap / aw, hspace=hgap / ah)  # fmt: skip


def _note_lines(fig: Figure, note: str, fontsize: float) -> tuple[str, float]:
    """``note`` broken into lines that fit the width of ``fig`` (done here: matplotlib's ``wrap=True``
    measures the text word by word at every draw), and the height they take, inches."""
    import textwrap

    W = fig.get_size_inches()[0]
    text = textwrap.fill(note, max(40, int(W * 72 / (0.52 * fontsize))))  # a glyph is about half its size wide
    return text, (text.count("\n") + 1) * 1.25 * fontsize / 72 + 0.05


def _foot_note(fig: Figure, note: str, fontsize: float = 6.5) -> float:
    """``note`` at the foot of ``fig`` (:func:`_note_lines`); returns the height it takes, inches."""
    text, height = _note_lines(fig, note, fontsize)
    fig.text(0.005, 0.005, text, fontsize=fontsize, color="0.35", ha="left", va="bottom")
    return height


def save_figure(fig: Figure, path, dpi: int = 110) -> None:
    """Write ``fig`` to ``path`` (format from the suffix)."""
    fig.savefig(path, dpi=dpi)


#: Time series longer than this are drawn through their min/max envelope (:func:`envelope`).
ENVELOPE_BINS = 2000
#: Phase-plane curves longer than this are drawn through every k-th sample.
CURVE_POINTS = 8000


def envelope(t: np.ndarray, y: np.ndarray, bins: int = ENVELOPE_BINS) -> tuple[np.ndarray, np.ndarray]:
    """The samples of ``y(t)`` a plot can show: in each of ``bins`` consecutive slices, its min and its max.

    A line through them covers exactly the pixels of the full line as long as a slice is narrower than a
    pixel column (2000 slices for a figure < 2000 px wide), at a fraction of the drawing cost. Short series
    are returned as they are.

    Parameters
    ----------
    t : (N,) ndarray
    y : (N,) ndarray

    Returns
    -------
    t, y : (M,) ndarray, M ≤ 2 · bins + 2
    """
    t, y = np.asarray(t), np.asarray(y)
    N = y.size
    if N <= 4 * bins:
        return t, y
    width = -(-N // bins)
    rows = -(-N // width)
    padded = np.concatenate([y, np.full(rows * width - N, y[-1])]).reshape(rows, width)  # pad: a real value
    base = np.arange(rows) * width
    keep = np.unique(np.concatenate([[0, N - 1], base + np.argmin(padded, axis=1), base + np.argmax(padded, axis=1)]))
    keep = keep[keep < N]
    return t[keep], y[keep]


def _thin(*arrays, points: int = CURVE_POINTS):
    """Every k-th sample (and the last) of parametric curves, so that at most ~``points`` remain."""
    N = arrays[0].shape[0]
    k = max(1, -(-N // points))
    if k == 1:
        return arrays
    idx = np.unique(np.append(np.arange(0, N, k), N - 1))
    return tuple(a[idx] for a in arrays)


def _series(ax, t, y, **kwargs):
    """A dense time series: its envelope, rasterised in vector outputs."""
    return ax.plot(*envelope(t, y), rasterized=True, **kwargs)


def paper_figures(cases, th2: dict, factors, *, note: str | None = None,
                  force_limit: float | None = None) -> dict[str, Figure]:  # fmt: skip
    """The paper job's figures (Fig. 1–5 equivalents and the control forces), by file name.

    ``cases`` are the paper job's cases (``key``, ``label``, ``factor``, ``controlled``, ``uncontrolled``),
    ``th2`` its Theorem 2 numbers (``Delta``, ``region_d_m``, ``region_d_dot_mps``), ``factors`` the
    perturbation factors of Fig. 2 and 3. ``note`` (e.g. record, PGA, ω0) is printed at the foot of every
    figure; ``force_limit`` (N) draws the actuator capacity on the control-force figure.

    Dense series are drawn through their min/max envelope (:func:`envelope`: the same pixels, ~15 × fewer
    points) and rasterised in vector formats.
    """

    by_key = {c.key: c for c in cases}
    nom = by_key["nominal"]
    figures: dict[str, Figure] = {}

    def save(fig, name, rows=1, cols=1, **gaps):
        _fixed_margins(fig, rows, cols, _foot_note(fig, note) if note else 0.0, **gaps)
        figures[name] = fig

    def disp(ax, case, i, title):
        _series(ax, case.uncontrolled.t, case.uncontrolled.d[:, i] * 100, color="0.6", lw=0.8, label="uncontrolled")
        _series(ax, case.controlled.t, case.controlled.d[:, i] * 100, color="C3", lw=0.9, label="DOBC+TSMC")
        if case.controlled.diverged:
            ax.axvline(case.controlled.divergence.time, color="k", ls=":", lw=1)
            ax.text(case.controlled.divergence.time, 0, " diverged", fontsize=8, va="bottom")
            lim = 1.3 * np.max(np.abs(case.uncontrolled.d[:, i])) * 100
            ax.set_ylim(-lim, lim)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"d{i + 1} (cm)")
        ax.grid(alpha=0.3)

    fig, axes = _subplots(2, 1, figsize=(8, 5.5), sharex=True)
    disp(axes[0], nom, 3, "(a) storey 4, nominal plant")
    disp(axes[1], nom, 0, "(b) storey 1, nominal plant")
    axes[0].legend(fontsize=8)
    save(fig, "fig1_displacement_nominal.png", 2, 1, hgap=0.45)

    for fig_no, f in ((2, min(factors)), (3, max(factors))):
        sub = [c for c in cases if c.factor == f]
        if not sub:
            continue
        fig, axes = _subplots(2, len(sub), figsize=(4 * len(sub), 5.5), squeeze=False)
        for j, c in enumerate(sub):
            disp(axes[0, j], c, 3, f"storey 4, {c.label}")
            disp(axes[1, j], c, 0, f"storey 1, {c.label}")
        axes[0, 0].legend(fontsize=8)
        save(fig, f"fig{fig_no}_displacement_{'minus' if f < 0 else 'plus'}{abs(f):.0%}.png".replace("%", "pct"), 2,
             len(sub))

    res = nom.controlled
    fig, axes = _subplots(2, 1, figsize=(8, 5.5), sharex=True)
    e = res.omega0 - res.diagnostics["omega0_hat"]
    # (a) on a log scale: the transient of the first second and the small error after it both show.
    for i in range(e.shape[1]):
        _series(axes[0], res.t, np.maximum(np.abs(e[:, i]), 1e-3) / 1e3, lw=0.8, label=f"storey {i + 1}")
        _series(axes[1], res.t, res.omega0[:, i] / 1e3, lw=0.8, color=f"C{i}")
        _series(axes[1], res.t, res.diagnostics["omega0_hat"][:, i] / 1e3, lw=0.8, ls="--", color=f"C{i}")
    axes[0].set_yscale("log")
    axes[0].set_ylabel("|ω0 − ω̂0| (kN, log)")
    axes[0].set_title("(a) estimation error of the disturbance observer (inset: the first second, linear)", fontsize=9)
    axes[0].legend(fontsize=7, ncol=4, loc="upper right")
    first = res.t <= min(1.0, res.t[-1])
    inset = axes[0].inset_axes((0.08, 0.08, 0.36, 0.5))
    for i in range(e.shape[1]):
        inset.plot(res.t[first], e[first, i] / 1e3, lw=0.7, color=f"C{i}")
    inset.set_xlim(0, res.t[first][-1])
    inset.tick_params(labelsize=6)
    inset.set_xlabel("t (s)", fontsize=6, labelpad=1)
    inset.set_ylabel("ω0 − ω̂0 (kN)", fontsize=6, labelpad=1)
    inset.grid(alpha=0.3)
    axes[1].set_ylabel("ω0 (solid), ω̂0 (dashed) (kN)")
    axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    save(fig, "fig4a_observer_error.png", 2, 1, hgap=0.45)

    fig, ax = _subplots(figsize=(8, 3.5))
    s = res.diagnostics["s"]
    for i in range(s.shape[1]):
        _series(ax, res.t, s[:, i], lw=0.8, label=f"s{i + 1}")
    _series(ax, res.t, np.linalg.norm(s, axis=1), color="k", lw=1, label="‖s‖")
    if "Delta" in th2:  # absent when the nominal controlled run diverged
        ax.axhline(th2["Delta"], color="k", ls=":", lw=1, label=f"Δ = {th2['Delta']:.3g}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("s (m)")
    ax.set_title(r"(b) sliding variables $s = d + \beta\,\mathrm{sig}(\dot d)^\gamma$ (12)", fontsize=9)
    ax.legend(fontsize=8, ncol=6)
    ax.grid(alpha=0.3)
    save(fig, "fig4b_sliding_variable.png")

    fig, axes = _subplots(1, 2, figsize=(9, 4))
    for ax, i in zip(axes, (3, 0)):
        ax.plot(*_thin(nom.uncontrolled.d[:, i] * 100, nom.uncontrolled.d_dot[:, i]), color="0.7", lw=0.5,
                label="uncontrolled", rasterized=True)
        ax.plot(*_thin(res.d[:, i] * 100, res.d_dot[:, i]), color="C3", lw=0.7, label="DOBC+TSMC", rasterized=True)
        if "region_d_m" not in th2:  # the nominal controlled run diverged: no Theorem 2 region
            ax.set_xlabel(f"d{i + 1} (cm)")
            ax.set_title(f"storey {i + 1}: phase-plane trajectory", fontsize=9)
            continue
        dm, vm = th2["region_d_m"][i] * 100, th2["region_d_dot_mps"][i]
        ax.add_patch(Rectangle((-dm, -vm), 2 * dm, 2 * vm, fill=False, ls=":", lw=1, label="region (15)"))
        xl = 1.2 * np.max(np.abs(nom.uncontrolled.d[:, i])) * 100
        yl = 1.2 * np.max(np.abs(nom.uncontrolled.d_dot[:, i]))
        if dm > xl or vm > yl:  # keep the trajectories readable; say where the region is
            ax.set_xlim(-xl, xl)
            ax.set_ylim(-yl, yl)
            ax.text(0.02, 0.02, f"region (15): |d| ≤ {dm:.0f} cm, |v| ≤ {vm:.2f} m/s\n(beyond the axes: it contains the whole trajectory)"
                    if dm > xl and vm > yl else f"region (15): |d| ≤ {dm:.3g} cm, |v| ≤ {vm:.3g} m/s",
                    transform=ax.transAxes, fontsize=7, va="bottom")
        ax.set_xlabel(f"d{i + 1} (cm)")
        ax.set_ylabel(rf"$\dot d_{i + 1}$ (m/s)")
        ax.set_title(f"storey {i + 1}: phase-plane trajectory", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper right")
    save(fig, "fig5_trajectory.png", 1, 2)

    fig, ax = _subplots(figsize=(8, 3.5))
    w = np.diag(paper_building().M) * G
    for i in range(res.U.shape[1]):
        _series(ax, res.t, res.U[:, i] / 1e6, lw=0.8, label=f"u{i + 1} (peak {np.max(np.abs(res.U[:, i])) / w[i]:.2f} m{i + 1}g)")
    if force_limit is not None:
        for sign in (1, -1):
            ax.axhline(sign * force_limit / 1e6, color="k", ls="--", lw=0.9,
                       label=f"capacity ±{force_limit / 1e6:.3g} MN" if sign > 0 else None)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("U (MN)")
    ax.set_title("control forces, nominal plant", fontsize=9)
    ax.legend(fontsize=8, ncol=2)
    ax.grid(alpha=0.3)
    save(fig, "fig6_control_forces.png")
    return figures


def compare_figure(rows: list[dict]) -> Figure:
    """Grouped bars: one panel per criterion, controllers on x, one bar per record.

    Bars show the first perturbation and scale of the suite (nominal by default); whiskers span all
    perturbations and scales; a red × marks a controller/record with a diverged run.
    """
    ctrls = list(dict.fromkeys(r["controller"] for r in rows))
    recs = list(dict.fromkeys(r["record"] for r in rows))
    base_pert, base_scale = rows[0]["perturbation"], rows[0]["scale"]
    multi = len({(r["perturbation"], r["scale"]) for r in rows}) > 1
    fig, axes = _subplots(2, 4, figsize=(17, 7.5), constrained_layout=True)
    width = 0.8 / len(recs)
    colors = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, k in zip(axes.flat, CRITERIA):
        trans = mtransforms.blended_transform_factory(ax.transData, ax.transAxes)
        finite = []
        for j, rec in enumerate(recs):
            xs = np.arange(len(ctrls)) + (j - (len(recs) - 1) / 2) * width
            for x, c in zip(xs, ctrls):
                sel = [r for r in rows if r["controller"] == c and r["record"] == rec]
                vals = [r[k] for r in sel if r["status"] == "ok"]
                finite += vals
                base = [r[k] for r in sel if r["perturbation"] == base_pert and r["scale"] == base_scale
                        and r["status"] == "ok"]  # fmt: skip
                if base:
                    ax.bar(x, base[0], width, color=colors[j % len(colors)])
                if multi and vals:
                    ax.plot([x, x], [min(vals), max(vals)], color="k", lw=1)
                if any(r["status"] not in ("ok", "error", "reference diverged") for r in sel):  # failed runs
                    ax.plot(x, 0.96, "x", color="red", ms=8, mew=2, transform=trans, clip_on=False)
        pos = [v for v in finite if v > 0]
        if pos and max(pos) / min(pos) > 50:
            ax.set_yscale("log")
        if k in CRITERIA[:6]:
            ax.axhline(1.0, color="0.4", ls="--", lw=0.8)
        ax.set_title(k)
        ax.set_xticks(np.arange(len(ctrls)), ctrls, rotation=30, ha="right")
        ax.grid(axis="y", alpha=0.3)
    handles = [Patch(color=colors[j % len(colors)], label=rec) for j, rec in enumerate(recs)]
    axes.flat[0].legend(handles=handles, fontsize=8)
    note = f"bars: {base_pert}, scale {base_scale:g}"
    if multi:
        note += "; whiskers: range over perturbations and scales"
    fig.suptitle(f"ASCE benchmark criteria (J < 1: response reduced vs uncontrolled). {note}; red x: failed run (class in compare.md)")
    return fig


def save_compare_figure(rows: list[dict], path) -> None:
    """:func:`compare_figure` of ``rows`` written to ``path``."""
    save_figure(compare_figure(rows), path)


# ---------------------------------------------------------------------------------------------- IDA
def ida_figure(summary: dict, im_label: str = "PGA (g)", note: str | None = None) -> Figure:
    """IDA curves (IM against peak drift ratio) per controller: every record, the 16/50/84 % fractiles,
    the limit states; a cross marks a collapsed (diverged or beyond the last limit state) run.

    ``summary`` is :func:`dobc_mj.evaluation.ida.summarize_ida`'s result.
    """
    ctrls = list(summary["controllers"])
    cols = min(4, len(ctrls))
    rows = -(-len(ctrls) // cols)
    fig, axes = _subplots(rows, cols, figsize=(4.2 * cols, 3.8 * rows), squeeze=False, sharey=True,
                          constrained_layout=True)  # fmt: skip
    edp = np.asarray(summary["edp_grid"]) * 100
    limit_states = summary["limit_states"]
    for ax, c in zip(axes.flat, ctrls):
        s = summary["controllers"][c]
        for j, (rec, cur) in enumerate(s["records"].items()):
            pts = cur["points"]
            ok = [p for p in pts if not p["failed"] and p["edp"] is not None and p["edp"] < limit_states[-1]]
            x = [0.0] + [100 * p["edp"] for p in ok]
            y = [0.0] + [p["im"] for p in ok]
            ax.plot(x, y, "o-", ms=2.5, lw=0.8, color=f"C{j}", alpha=0.8, label=rec)
            down = [p for p in pts if p not in ok]
            if down:
                ax.plot([100 * limit_states[-1] * 1.02] * len(down), [p["im"] for p in down], "x", color=f"C{j}", ms=5)
        for q, ls in (("16", ":"), ("50", "-"), ("84", "--")):
            y = np.array([np.nan if v is None else v for v in s["fractile_curves"][q]], float)
            ax.plot(edp, y, color="k", ls=ls, lw=1.4 if q == "50" else 1.0, label=f"{q} %")
        for ls in limit_states:
            ax.axvline(100 * ls, color="0.5", lw=0.7, ls="-.")
        med = s["median_collapse_im"]
        ax.set_title(f"{c}: median collapse {'> traced range' if med is None else f'{med:.3g}'}", fontsize=9)
        ax.set_xlabel("peak drift ratio (%)")
        ax.set_xlim(0, 100 * limit_states[-1] * 1.06)
        ax.grid(alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel(im_label)
    for ax in list(axes.flat)[len(ctrls):]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=7, loc="upper left")
    if note:
        fig.suptitle(note, fontsize=8)
    return fig


def fragility_figure(summary: dict, im_label: str = "PGA (g)", note: str | None = None) -> Figure:
    """Fitted lognormal fragility curves, one panel per limit state, a curve per controller; the records'
    capacities as an empirical step (dots)."""
    from scipy.stats import norm

    limit_states = summary["limit_states"]
    ctrls = list(summary["controllers"])
    fig, axes = _subplots(1, len(limit_states), figsize=(4.2 * len(limit_states), 3.6), squeeze=False,
                          sharey=True, constrained_layout=True)  # fmt: skip
    top = max([x for c in ctrls for ls in limit_states
               for x in summary["controllers"][c]["limit_states"][f"{ls:g}"]["capacities"] if x is not None] or [1.0])
    grid = np.linspace(1e-3, 1.6 * top, 300)
    for ax, ls in zip(axes.flat, limit_states):
        for j, c in enumerate(ctrls):
            st = summary["controllers"][c]["limit_states"][f"{ls:g}"]
            fit = st["fragility"]
            caps = sorted(x for x in st["capacities"] if x is not None)
            n = len(st["capacities"])
            if caps:
                ax.plot(caps, (np.arange(len(caps)) + 1) / n, "o", ms=3.5, color=f"C{j}")
            if "theta" in fit:
                ax.plot(grid, norm.cdf(np.log(grid / fit["theta"]) / fit["beta"]), color=f"C{j}", lw=1.2,
                        label=f"{c}: θ = {fit['theta']:.3g}, β = {fit['beta']:.2f}")
            else:
                ax.plot([], [], color=f"C{j}", label=f"{c}: {st['reached']}/{n} reached, no fit")
        ax.set_title(f"drift ratio > {100 * ls:g} %" + (" (collapse)" if ls == limit_states[-1] else ""), fontsize=9)
        ax.set_xlabel(im_label)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6.5, loc="lower right")
    axes[0, 0].set_ylabel("P(exceedance)")
    if note:
        fig.suptitle(note, fontsize=8)
    return fig


# ------------------------------------------------------------------ engine-validation study, hysteresis loops
def validation_study_figure(study: dict) -> Figure:
    """Error vs cost of :func:`dobc_mj.physics.validate.integrator_study`: a panel per frame, a line per engine.

    x: wall time per simulated second (cost per step / h); y: relative RMS drift error of the worst storey.
    Each marker is one time step (labelled in ms on the RK4 line).
    """
    frames = list(study["frames"].items())
    fig, axes = _subplots(1, len(frames), figsize=(5.2 * len(frames), 4.2), squeeze=False, constrained_layout=True)
    for ax, (fname, fr) in zip(axes[0], frames):
        for j, (eng, row) in enumerate(fr["engines"].items()):
            h = np.asarray(row["timestep_s"])
            e = np.asarray(row["error"], float)
            cost = np.asarray(row["cost_per_step_s"], float) / h
            ok = np.isfinite(e) & np.isfinite(cost) & (e > 0)
            ax.loglog(cost[ok], e[ok], marker="o", ms=4, lw=1.2, color=f"C{j}", label=eng,
                      ls="--" if eng.startswith("OpenSees") else "-")
            if eng.endswith("RK4"):
                for hh, x, y in zip(h[ok], cost[ok], e[ok]):
                    ax.annotate(f"{hh * 1e3:g}", (x, y), textcoords="offset points", xytext=(3, 3), fontsize=7)
        for t in study["targets"]:
            ax.axhline(t, color="0.5", lw=0.8, ls=":")
        ax.set_title(f"{fname} frame — reference: {fr['reference'].split(' (')[0]}", fontsize=9)
        ax.set_xlabel("wall time per simulated second (s)")
        ax.set_ylabel("relative RMS drift error (worst storey)")
        ax.grid(alpha=0.3, which="both")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"{study['record']}, {study['duration_s']:g} s: error vs cost (labels: RK4 step in ms)", fontsize=10)
    return fig


def hysteresis_loops_figure(runs: dict, structure, *, title: str = "") -> Figure:
    """Storey force vs inter-storey drift, a panel per storey, a loop per run.

    Parameters
    ----------
    runs : dict of label → SimResult (or any object with ``t``, ``drift``, ``d_dot``, ``acc_abs``, ``U``,
        ``omega0``): the storey forces come from equilibrium (:func:`dobc_mj.evaluation.metrics.storey_forces`).
    structure : Structure
        The simulated plant (hysteretic storeys mark their yield drift).
    """
    from dobc_mj.evaluation.metrics import storey_forces

    n = structure.n
    fig, axes = _subplots(1, n, figsize=(3.3 * n, 3.3), squeeze=False, constrained_layout=True)
    dy = structure.yield_drift()
    lim = np.zeros((n, 2))  # axis half-ranges from the runs that did not diverge (a run-away would hide the loops)
    for j, (label, run) in enumerate(runs.items()):
        V = storey_forces(run, structure)
        x = np.asarray(run.drift)
        diverged = getattr(run, "divergence", None) is not None
        for i in range(n):
            axes[0][i].plot(x[:, i] * 1e3, V[:, i] / 1e6, lw=0.7, color=f"C{j}",
                            label=label + (" (diverged)" if diverged else ""))
            if not diverged:
                lim[i] = np.maximum(lim[i], [np.max(np.abs(x[:, i])) * 1e3, np.max(np.abs(V[:, i])) / 1e6])
    for i in range(n):
        ax = axes[0][i]
        if np.all(lim[i] > 0):
            ax.set_xlim(-1.3 * lim[i, 0], 1.3 * lim[i, 0])
            ax.set_ylim(-1.3 * lim[i, 1], 1.3 * lim[i, 1])
        if np.isfinite(dy[i]):
            for sgn in (-1, 1):
                ax.axvline(sgn * dy[i] * 1e3, color="0.5", lw=0.6, ls=":")
        ax.set_title(f"storey {i + 1}", fontsize=9)
        ax.set_xlabel("drift δ (mm)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("storey force V (MN)")
    axes[0][0].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


# ---------------------------------------------------------------------------------------------- training
def learning_curve_figure(rows: list[dict]) -> Figure:
    """Mean reward per step of every finished training episode against training steps (``dobc-mj train``).

    ``rows`` have ``timesteps`` and ``reward_per_step``; a running mean over 10 episodes is drawn on top.
    """
    fig, ax = _subplots(figsize=(6.4, 3.6), constrained_layout=True)
    x = np.array([r["timesteps"] for r in rows], float)
    y = np.array([r["reward_per_step"] for r in rows], float)
    if x.size:
        ax.plot(x, y, ".", color="0.6", ms=3, label="episode")
        k = min(10, x.size)
        smooth = np.convolve(y, np.ones(k) / k, mode="valid")
        ax.plot(x[k - 1 :], smooth, color="C0", lw=1.5, label=f"mean of {k}")
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no finished episode", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("training steps (control periods)")
    ax.set_ylabel("reward per step")
    ax.set_title("learning curve", fontsize=10)
    ax.grid(alpha=0.3)
    return fig


# ---------------------------------------------------------------------------------------------- realism
def realism_figure(rows: list[dict], runs: dict, reference: dict, capacities, impairments, *,
                   note: str | None = None) -> Figure:  # fmt: skip
    """The paper job's realism section (:mod:`dobc_mj.jobs.realism`) in four panels.

    (a) the map capacity × impairment: reduction of peak d4 in the valid cells, the failure class and time in
    the failed ones (grey); (b) storey 1's applied force over m_1 g without impairment, per capacity (the
    capacity as a dotted line); (c) d4 of the same runs against the uncontrolled building; (d) storey 1's force
    in the ideal run and under each impairment, over the second of the ideal run's largest force.

    Parameters
    ----------
    rows : list of dict
        :func:`~dobc_mj.jobs.realism.realism_section`'s rows.
    runs : dict
        (capacity, impairment) → a task result with ``t`` (N,) s, ``U1`` (N,) N, ``d4`` (N,) m, ``weight``
        (n,) N.
    reference : dict
        The uncontrolled run's result (``t``, ``d4``).
    capacities, impairments : sequence
        The grid's rows (after the ideal one) and columns.
    note : str, optional
        Printed as the figure's title (record, settings).
    """
    caps = [None, *capacities]
    imps = list(impairments)
    by_cell = {(r["capacity_ratio"], r["impairment"]): r for r in rows}
    label = {c: "ideal" if c is None else f"{100 * c:g} %" for c in caps}
    fig, axes = _subplots(2, 2, figsize=(12, 8))
    ax = axes[0, 0]
    grid = np.full((len(caps), len(imps)), np.nan)
    for i, c in enumerate(caps):
        for j, name in enumerate(imps):
            r = by_cell.get((c, name))
            if r is None:
                ax.text(j, i, "not run", ha="center", va="center", fontsize=8, color="0.5")
            elif r["status"] != "ok":
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, color="0.8"))
                at = "" if r["failure_at_s"] is None else f"\n{r['failure_at_s']:.2f} s"
                ax.text(j, i, f"{r['status']}{at}", ha="center", va="center", fontsize=8)
            else:
                grid[i, j] = r["attenuation_peak_d4_percent"]
                ax.text(j, i, f"−{grid[i, j]:.0f} %", ha="center", va="center", fontsize=9)
    im = ax.imshow(grid, cmap="Greens", vmin=0, vmax=100, aspect="auto")
    fig.colorbar(im, ax=ax, label="reduction of peak d4 (%)")
    ax.set_xticks(range(len(imps)), imps)
    ax.set_yticks(range(len(caps)), [label[c] for c in caps])
    ax.set_xlabel("impairment")
    ax.set_ylabel("capacity (share of m_i g)")
    ax.set_title("(a) valid runs: peak d4 reduction; grey: failed (class, time)", fontsize=9)

    def status(c, name):
        r = by_cell.get((c, name))
        return "" if r is None or r["status"] == "ok" else f" ({r['status']})"

    base = imps[0]
    ax_u, ax_d = axes[0, 1], axes[1, 0]
    _series(ax_d, reference["t"], 100 * reference["d4"], color="0.6", lw=0.8, label="uncontrolled")
    for k, c in enumerate(caps):
        run = runs.get((c, base))
        if run is None:
            continue
        ls = "-" if not status(c, base) else "--"
        _series(ax_u, run["t"], run["U1"] / run["weight"][0], color=f"C{k}", lw=0.7, ls=ls,
                label=label[c] + status(c, base))  # fmt: skip
        if c is not None:
            ax_u.axhline(c, color=f"C{k}", ls=":", lw=0.8)
            ax_u.axhline(-c, color=f"C{k}", ls=":", lw=0.8)
        _series(ax_d, run["t"], 100 * run["d4"], color=f"C{k}", lw=0.7, ls=ls, label=label[c] + status(c, base))
    ax_u.set_xlim(0, min(12.0, float(reference["t"][-1])))
    ax_u.set_title(f"(b) storey 1's applied force (first 12 s), impairment: {base}; dotted: capacity", fontsize=9)
    ax_u.set_ylabel("U1 / m_1 g")
    ax_d.set_title(f"(c) storey 4, impairment: {base} (dashed: failed run)", fontsize=9)
    ax_d.set_ylabel("d4 (cm)")
    ax = axes[1, 1]
    ideal = runs.get((None, base))
    if ideal is not None:
        k0 = int(np.argmax(np.abs(ideal["U1"])))
        t0 = max(0.0, float(ideal["t"][k0]) - 0.5)
        for j, name in enumerate(imps):
            run = runs.get((None, name))
            if run is None:
                continue
            on = (run["t"] >= t0) & (run["t"] <= t0 + 1.0)
            top = name == base  # the unimpaired run on top of the others
            ax.plot(run["t"][on], run["U1"][on] / run["weight"][0], color="k" if top else f"C{j}",
                    lw=1.2 if top else 0.7, zorder=3 if top else 2, label=name + status(None, name))  # fmt: skip
    ax.set_title("(d) ideal actuators: storey 1's force per impairment (1 s)", fontsize=9)
    ax.set_ylabel("U1 / m_1 g")
    for ax in (ax_u, ax_d, axes[1, 1]):
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    head = 0.0
    if note:  # above the panels
        text, head = _note_lines(fig, note, 9)
        fig.suptitle(text, fontsize=9, y=1 - 0.08 / fig.get_size_inches()[1], va="top")
    _fixed_margins(fig, 2, 2, top=0.4 + head, wgap=0.9)  # fixed: drawn once (the colorbar takes its share of (a))
    return fig
