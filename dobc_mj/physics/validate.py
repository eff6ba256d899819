"""``dobc-mj validate``: the MuJoCo building against the structure it claims to be and the exact solution."""

from __future__ import annotations

import numpy as np
import mujoco

from dobc_mj.model.ground_motion import GroundMotion, load_record
from dobc_mj.physics.mjcf import building_xml, paper_mjcf_path, scene_xml, paper_scene_path
from dobc_mj.physics.reference import simulate_reference
from dobc_mj.physics.simulation import DEFAULT_TIMESTEP, ShearFrameSim, model_matrices
from dobc_mj.model.structure import Structure, paper_building

__all__ = ["validate", "relative_rms_error", "format_validation", "integrator_study", "format_study_markdown",
           "STUDY_INTEGRATORS", "STUDY_TIMESTEPS", "STUDY_FRAMES", "STUDY_TARGETS"]


def relative_rms_error(x: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Per-column ‖x − ref‖_rms / ‖ref‖_rms; 0 where both are zero (an all-zero record: no error), inf where
    only the reference is zero."""
    return _ratio(np.sqrt(np.mean((x - ref) ** 2, axis=0)), np.sqrt(np.mean(ref**2, axis=0)))


def _ratio(err, scale):
    """err / scale with 0/0 = 0 (nothing to get wrong, nothing wrong) and e/0 = inf for e > 0."""
    err, scale = np.asarray(err, float), np.asarray(scale, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(scale > 0, err / np.where(scale > 0, scale, 1.0), np.where(err > 0, np.inf, 0.0))


def _rel_fro(a, b) -> float:
    return float(_ratio(np.linalg.norm(a - b), np.linalg.norm(b)))


def validate(
    structure: Structure | None = None,
    motion: GroundMotion | None = None,
    *,
    timestep: float = DEFAULT_TIMESTEP,
) -> dict:
    """Compare the compiled MuJoCo model and its uncontrolled response with the structure and the exact solution.

    Returns a JSON-ready dict: matrix errors (relative Frobenius), natural frequencies (structure and model),
    whether the shipped MJCF equals the generator output (paper building only), and per storey: relative RMS
    error of d, peak |d| and its time (MuJoCo and exact), peak drift; peak base shear.
    """
    structure = structure or paper_building()
    motion = motion or load_record()
    n = structure.n
    sim = ShearFrameSim(structure, timestep=timestep)
    M, C, K = model_matrices(sim.model, n)
    out: dict = {
        "structure": structure.name,
        "record": motion.name,
        "timestep_s": timestep,
        "integrator": "RK4",
        "matrix_rel_error": {"M": _rel_fro(M, structure.M), "C": _rel_fro(C, structure.C), "K": _rel_fro(K, structure.K)},
        "frequencies_hz": structure.modal().frequencies.tolist(),
    }
    lam = np.sort(np.linalg.eigvals(np.linalg.solve(M, K)).real)
    out["model_frequencies_hz"] = (np.sqrt(np.clip(lam, 0, None)) / (2 * np.pi)).tolist()
    paper = paper_building()
    if all(np.array_equal(getattr(structure, k), getattr(paper, k)) for k in ("M", "C", "K", "heights")):
        shipped = paper_mjcf_path()
        out["shipped_mjcf"] = str(shipped)
        out["shipped_mjcf_matches_generator"] = shipped.read_text() == building_xml(structure) and (
            paper_scene_path().read_text() == scene_xml(shipped.name, n, float(np.sum(structure.heights)))
        )
        Ms, Cs, Ks = model_matrices(mujoco.MjModel.from_xml_path(str(paper_scene_path())), n)
        out["shipped_matrix_rel_error"] = {
            "M": _rel_fro(Ms, structure.M), "C": _rel_fro(Cs, structure.C), "K": _rel_fro(Ks, structure.K)
        }
    t, a = sim.ground_on_grid(motion)
    res = sim.run(a)
    ref = simulate_reference(structure, -a, timestep)
    if res.diverged:
        raise RuntimeError(f"the uncontrolled run {res.divergence}")
    err = relative_rms_error(res.d, ref.d)
    drift_ref = np.diff(np.hstack([np.zeros((ref.d.shape[0], 1)), ref.d]), axis=1)
    bs_ref = sim.base_shear(ref.d, ref.d_dot)
    kpk = np.argmax(np.abs(res.d), axis=0)
    kpk_ref = np.argmax(np.abs(ref.d), axis=0)
    out["storeys"] = [
        {
            "storey": i + 1,
            "rel_rms_error": float(err[i]),
            "peak_d_m": float(abs(res.d[kpk[i], i])),
            "peak_d_time_s": float(t[kpk[i]]),
            "peak_d_exact_m": float(abs(ref.d[kpk_ref[i], i])),
            "peak_d_exact_time_s": float(t[kpk_ref[i]]),
            "peak_drift_m": float(np.max(np.abs(res.drift[:, i]))),
            "peak_drift_exact_m": float(np.max(np.abs(drift_ref[:, i]))),
        }
        for i in range(n)
    ]
    out["peak_base_shear_N"] = float(np.max(np.abs(res.base_shear)))
    out["peak_base_shear_exact_N"] = float(np.max(np.abs(bs_ref)))
    out["max_rel_rms_error"] = float(np.max(err))
    out["ground_acc_max_error_mps2"] = float(np.max(np.abs(res.ground_acc - a)))
    out["mujoco_warnings"] = int(sum(w.number for w in sim.data.warning))
    out["wall_time_s"] = res.wall_time
    return out


def format_validation(v: dict) -> str:
    """Human-readable report of :func:`validate`."""
    lines = [
        f"Structure: {v['structure']}   record: {v['record']}   RK4, h = {v['timestep_s'] * 1e3:g} ms",
        "",
        "Matrices of the compiled model vs the structure (relative Frobenius error):",
        "  " + "   ".join(f"{k}: {e:.2e}" for k, e in v["matrix_rel_error"].items()),
    ]
    if "shipped_mjcf" in v:
        lines.append(
            f"  shipped {v['shipped_mjcf']}: equals generator output: {'yes' if v['shipped_mjcf_matches_generator'] else 'NO'}; "
            + "   ".join(f"{k}: {e:.2e}" for k, e in v["shipped_matrix_rel_error"].items())
        )
    lines += [
        "",
        "Natural frequencies (Hz):  structure " + ", ".join(f"{f:.4f}" for f in v["frequencies_hz"]),
        "                           model     " + ", ".join(f"{f:.4f}" for f in v["model_frequencies_hz"]),
        "",
        "Uncontrolled response, MuJoCo vs exact (matrix exponential, first-order hold on the record):",
        "  storey  rel.RMS err   peak|d| m (t s)      exact peak|d| m (t s)   peak drift m",
    ]
    for s in v["storeys"]:
        lines.append(
            f"  {s['storey']:>6}  {s['rel_rms_error']:10.2e}   {s['peak_d_m']:.5f} ({s['peak_d_time_s']:6.3f})"
            f"     {s['peak_d_exact_m']:.5f} ({s['peak_d_exact_time_s']:6.3f})       {s['peak_drift_m']:.5f}"
        )
    lines += [
        f"  peak base shear: {v['peak_base_shear_N'] / 1e6:.4f} MN (exact {v['peak_base_shear_exact_N'] / 1e6:.4f} MN)",
        f"  ground acceleration tracking error: {v['ground_acc_max_error_mps2']:.1e} m/s^2;"
        f" MuJoCo warnings: {v['mujoco_warnings']}; wall time {v['wall_time_s']:.2f} s",
    ]
    return "\n".join(lines)


# ------------------------------------------------------------------ the engine-validation study
#: MuJoCo's integrators compared by :func:`integrator_study`.
STUDY_INTEGRATORS = ("Euler", "implicit", "implicitfast", "RK4")
#: Physics steps of the study (s): all divide the 20 ms sampling of the shipped El Centro record.
STUDY_TIMESTEPS = (1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2)
#: Accuracy targets (relative RMS of drift, worst storey) for which the study reports the step needed.
STUDY_TARGETS = (1e-4, 1e-6)
#: Frames of the study: the linear paper frame and its hysteretic variants.
STUDY_FRAMES = ("linear", "bilinear", "bouc-wen")


def _frame(name: str) -> Structure:
    from dobc_mj.model.structure import paper_hysteretic

    if name == "linear":
        return paper_building()
    return paper_hysteretic(name)


def _timed_run(structure, motion, duration, h, integrator, repeat: int = 3):
    """Drift (N, n) on the grid k h and the wall time per step (best of ``repeat`` runs; uncontrolled, in C)."""
    import time

    sim = ShearFrameSim(structure, timestep=h, integrator=integrator)
    _, a = sim.ground_on_grid(motion, duration)
    sim.run(a[: min(a.size, 200)])  # warm-up (callbacks, caches)
    wall = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        res = sim.run(a)
        wall = min(wall, time.perf_counter() - start)
    return res, wall / max(1, a.size - 1)


def _order(h, e):
    """Observed orders log(e_{j+1}/e_j)/log(h_{j+1}/h_j) between consecutive finite errors."""
    out = []
    for j in range(len(h) - 1):
        a, b = e[j], e[j + 1]
        out.append(float(np.log(b / a) / np.log(h[j + 1] / h[j])) if (np.isfinite(a) and np.isfinite(b) and a > 0 and b > 0) else None)
    return out


def _step_for(h, e, target):
    """``(step, bound)``: the largest step (s) whose worst-storey error is ≤ target, by log-log interpolation
    between the study's steps. ``bound`` is ``"="`` (interpolated), ``">="`` (even the largest studied step
    reaches the target) or ``None`` with step None (no studied step reaches it)."""
    pairs = sorted((hh, ee) for hh, ee in zip(h, e) if np.isfinite(ee) and ee > 0)
    if not pairs:
        return None, None
    if pairs[-1][1] <= target and all(ee <= target for _, ee in pairs):
        return pairs[-1][0], ">="
    best = None
    for (h0, e0), (h1, e1) in zip(pairs, pairs[1:]):
        if e0 <= target < e1:
            best = float(np.exp(np.log(h0) + (np.log(target) - np.log(e0)) * (np.log(h1) - np.log(h0)) / (np.log(e1) - np.log(e0))))
    return (best, "=") if best is not None else (None, None)


def integrator_study(
    motion: GroundMotion | None = None,
    *,
    duration: float | None = 10.0,
    frames=STUDY_FRAMES,
    integrators=STUDY_INTEGRATORS,
    timesteps=STUDY_TIMESTEPS,
    opensees: bool | None = None,
    progress=None,
) -> dict:
    """MuJoCo's integrators × time steps on the paper's frame (linear and hysteretic) against a reference.

    Reference: the exact solution (:func:`~dobc_mj.physics.reference.simulate_reference`, matrix exponential on
    each step's grid) for the linear frame; the independent ODE solution
    (:func:`~dobc_mj.physics.reference.simulate_hysteretic_reference`, DOP853 at rtol 1e-11 with yield
    events, on the finest grid) for the hysteretic frames. Error: relative RMS of the inter-storey drift per
    storey (and its worst storey); cost: wall time per physics step of an uncontrolled run stepped in C
    (``mujoco.rollout``). With OpenSees installed (``opensees`` None: when available) its Newmark average
    acceleration solution is added at the same steps.

    Parameters
    ----------
    motion : GroundMotion, optional
        Default El Centro.
    duration : float or None, s
        Seconds of the record (None: all).
    progress : callable, optional
        Called with a short text before each run.

    Returns
    -------
    dict
        JSON-ready: ``frames[name][engine]`` → ``{"timestep_s", "error" (worst storey), "error_per_storey",
        "cost_per_step_s", "order", "step_for"}``; ``diverged`` marks runs that blew up (error inf).
    """
    from dobc_mj.physics.reference import simulate_hysteretic_reference

    motion = motion or load_record()
    if duration is not None:
        motion = motion.truncated(duration)
    dur = motion.duration
    hs = sorted(float(h) for h in timesteps)
    for h in hs:
        if not h > 0:
            raise ValueError(f"time steps must be positive, got {h}")
    if opensees is None or opensees:
        from dobc_mj.physics import opensees as ops_mod

        why = ops_mod.unavailable_reason()
        if opensees and why:
            raise RuntimeError(why)
        use_ops = why is None
    else:
        use_ops, why = False, "not requested"
    say = progress or (lambda _msg: None)
    out = {"record": motion.name, "duration_s": dur, "timesteps_s": hs, "targets": list(STUDY_TARGETS),
           "opensees": "included" if use_ops else f"not included: {why}", "frames": {}}  # fmt: skip
    for fname in frames:
        s = _frame(fname)
        h_min = hs[0]
        t_fine = np.arange(int(round(dur / h_min)) + 1) * h_min
        t_fine = t_fine[t_fine <= dur + 1e-12]
        if s.hysteresis is None:
            refs = {}
        else:
            say(f"{fname}: independent ODE reference")
            ode = simulate_hysteretic_reference(s, motion.t, motion.acceleration, t_fine, rtol=1e-11)
        engines = {}

        def reference_drift(h):
            if s.hysteresis is None:
                if h not in refs:
                    sim = ShearFrameSim(s, timestep=h)
                    _, a = sim.ground_on_grid(motion, dur)
                    r = simulate_reference(s, -a, h)
                    refs[h] = np.diff(np.hstack([np.zeros((r.d.shape[0], 1)), r.d]), axis=1)
                return refs[h]
            stride = int(round(h / h_min))
            return ode.drift[::stride]

        def record(engine, h, drift, cost):
            ref = reference_drift(h)
            m = min(len(ref), len(drift))
            row = engines.setdefault(engine, {"timestep_s": [], "error": [], "error_per_storey": [], "cost_per_step_s": [],
                                              "diverged": []})  # fmt: skip
            bad = drift is None or m < len(ref) - 1 or not np.all(np.isfinite(drift[:m]))
            err = np.full(s.n, np.inf) if bad else relative_rms_error(drift[:m], ref[:m])
            row["timestep_s"].append(h)
            row["error"].append(float(np.max(err)))
            row["error_per_storey"].append([float(x) for x in err])
            row["cost_per_step_s"].append(float(cost))
            row["diverged"].append(bool(bad))

        for integ in integrators:
            for h in hs:
                say(f"{fname}: MuJoCo {integ}, h = {h * 1e3:g} ms")
                res, cost = _timed_run(s, motion, dur, h, integ)
                record(f"MuJoCo {integ}", h, None if res.diverged else res.drift, cost)
        if use_ops:
            from dobc_mj.physics.opensees import run_opensees

            for h in hs:
                say(f"{fname}: OpenSees Newmark, h = {h * 1e3:g} ms")
                sim = ShearFrameSim(s, timestep=h)
                _, a = sim.ground_on_grid(motion, dur)
                try:
                    o = run_opensees(s, a, h)
                    record("OpenSees Newmark", h, o.drift, o.wall_time / max(1, a.size - 1))
                except RuntimeError:
                    record("OpenSees Newmark", h, None, float("nan"))
        for row in engines.values():
            row["order"] = _order(row["timestep_s"], row["error"])
            row["step_for"] = {}
            for t in STUDY_TARGETS:
                h_t, bound = _step_for(row["timestep_s"], row["error"], t)
                row["step_for"][f"{t:g}"] = {"timestep_s": h_t, "bound": bound}
        out["frames"][fname] = {"structure": s.name, "reference": "exact (matrix exponential)" if s.hysteresis is None
                                else "independent ODE (scipy DOP853, rtol 1e-11, yield events)", "engines": engines}  # fmt: skip
    return out


def format_study_markdown(study: dict) -> str:
    """The study as Markdown: one table per frame (error, order and cost per engine and step)."""
    hs = study["timesteps_s"]
    lines = [
        f"Record: {study['record']}, first {study['duration_s']:g} s. Error: relative RMS of the inter-storey drift, "
        "worst storey, against the reference. Order: between the step nearest 1 ms and the next larger one (all "
        "pairs in the JSON). Cost: wall time per physics step (uncontrolled, stepped in C; noisy on a shared machine).",
        f"OpenSees: {study['opensees']}.",
        "",
    ]
    for fname, fr in study["frames"].items():
        lines += [f"### {fname} frame ({fr['structure']}); reference: {fr['reference']}", ""]
        head = "| engine | " + " | ".join(f"{h * 1e3:g} ms" for h in hs) + " | order (1 → 2 ms) | cost/step µs (1 ms) | "
        head += " | ".join(f"h for {t:g}" for t in study["targets"]) + " |"
        lines += [head, "|" + "---|" * (len(hs) + 3 + len(study["targets"]))]
        for eng, row in fr["engines"].items():
            errs = ["diverged" if dv else f"{e:.1e}" for e, dv in zip(row["error"], row["diverged"])]
            j1 = min(range(len(row["timestep_s"])), key=lambda j: abs(row["timestep_s"][j] - 1e-3))
            # the order between the step nearest 1 ms and the next larger one (the finest pairs may sit on round-off)
            orders = [row["order"][j1]] if j1 < len(row["order"]) and row["order"][j1] is not None else []
            steps = []
            for t in study["targets"]:
                v = row["step_for"][f"{t:g}"]
                if v["timestep_s"] is None:
                    steps.append(f"< {hs[0] * 1e3:g} ms")
                else:
                    steps.append(("≥ " if v["bound"] == ">=" else "") + f"{v['timestep_s'] * 1e3:.2g} ms")
            lines.append(f"| {eng} | " + " | ".join(errs) + (f" | {orders[0]:.2f} |" if orders else " | – |"))
            lines[-1] += f" {row['cost_per_step_s'][j1] * 1e6:.1f} | " + " | ".join(steps) + " |"
        lines.append("")
    return "\n".join(lines)
