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

__all__ = ["paper_figures", "compare_figure", "save_figure", "save_compare_figure"]


def _subplots(*args, constrained_layout: bool = False, **kwargs):
    figsize = kwargs.pop("figsize", None)
    fig = Figure(figsize=figsize, layout="constrained" if constrained_layout else None)
    return fig, fig.subplots(*args, **kwargs)


def save_figure(fig: Figure, path, dpi: int = 110) -> None:
    """Write ``fig`` to ``path`` (format from the suffix)."""
    fig.savefig(path, dpi=dpi)


def paper_figures(cases, th2: dict, factors) -> dict[str, Figure]:
    """The paper job's figures (Fig. 1–5 equivalents and the control forces), by file name.

    ``cases`` are the paper job's cases (``key``, ``label``, ``factor``, ``controlled``, ``uncontrolled``),
    ``th2`` its Theorem 2 numbers (``Delta``, ``region_d_m``, ``region_d_dot_mps``), ``factors`` the
    perturbation factors of Fig. 2 and 3.
    """

    by_key = {c.key: c for c in cases}
    nom = by_key["nominal"]
    figures: dict[str, Figure] = {}

    def save(fig, name):
        fig.tight_layout()
        figures[name] = fig

    def disp(ax, case, i, title):
        ax.plot(case.uncontrolled.t, case.uncontrolled.d[:, i] * 100, color="0.6", lw=0.8, label="uncontrolled")
        ax.plot(case.controlled.t, case.controlled.d[:, i] * 100, color="C3", lw=0.9, label="DOBC+TSMC")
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
    save(fig, "fig1_displacement_nominal.png")

    for fig_no, f in ((2, min(factors)), (3, max(factors))):
        sub = [c for c in cases if c.factor == f]
        if not sub:
            continue
        fig, axes = _subplots(2, len(sub), figsize=(4 * len(sub), 5.5), squeeze=False)
        for j, c in enumerate(sub):
            disp(axes[0, j], c, 3, f"storey 4, {c.label}")
            disp(axes[1, j], c, 0, f"storey 1, {c.label}")
        axes[0, 0].legend(fontsize=8)
        save(fig, f"fig{fig_no}_displacement_{'minus' if f < 0 else 'plus'}{abs(f):.0%}.png".replace("%", "pct"))

    res = nom.controlled
    fig, axes = _subplots(2, 1, figsize=(8, 5.5), sharex=True)
    e = res.omega0 - res.diagnostics["omega0_hat"]
    for i in range(e.shape[1]):
        axes[0].plot(res.t, e[:, i] / 1e3, lw=0.8, label=f"storey {i + 1}")
        axes[1].plot(res.t, res.omega0[:, i] / 1e3, lw=0.8, color=f"C{i}")
        axes[1].plot(res.t, res.diagnostics["omega0_hat"][:, i] / 1e3, lw=0.8, ls="--", color=f"C{i}")
    axes[0].set_ylabel("ω0 − ω̂0 (kN)")
    axes[0].set_title("(a) estimation error of the disturbance observer", fontsize=9)
    axes[0].legend(fontsize=8, ncol=4)
    axes[1].set_ylabel("ω0 (solid), ω̂0 (dashed) (kN)")
    axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    save(fig, "fig4a_observer_error.png")

    fig, ax = _subplots(figsize=(8, 3.5))
    s = res.diagnostics["s"]
    for i in range(s.shape[1]):
        ax.plot(res.t, s[:, i], lw=0.8, label=f"s{i + 1}")
    ax.plot(res.t, np.linalg.norm(s, axis=1), color="k", lw=1, label="‖s‖")
    ax.axhline(th2["Delta"], color="k", ls=":", lw=1, label=f"Δ = {th2['Delta']:.3g}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("s (m)")
    ax.set_title(r"(b) sliding variables $s = d + \beta\,\mathrm{sig}(\dot d)^\gamma$ (12)", fontsize=9)
    ax.legend(fontsize=8, ncol=6)
    ax.grid(alpha=0.3)
    save(fig, "fig4b_sliding_variable.png")

    fig, axes = _subplots(1, 2, figsize=(9, 4))
    for ax, i in zip(axes, (3, 0)):
        ax.plot(nom.uncontrolled.d[:, i] * 100, nom.uncontrolled.d_dot[:, i], color="0.7", lw=0.5, label="uncontrolled")
        ax.plot(res.d[:, i] * 100, res.d_dot[:, i], color="C3", lw=0.7, label="DOBC+TSMC")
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
    save(fig, "fig5_trajectory.png")

    fig, ax = _subplots(figsize=(8, 3.5))
    w = np.diag(paper_building().M) * G
    for i in range(res.U.shape[1]):
        ax.plot(res.t, res.U[:, i] / 1e6, lw=0.8, label=f"u{i + 1} (peak {np.max(np.abs(res.U[:, i])) / w[i]:.2f} m{i + 1}g)")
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
