"""``dobc-mj validate``: the MuJoCo building against the structure it claims to be and the exact solution."""

from __future__ import annotations

import numpy as np
import mujoco

from dobc_mj.model.ground_motion import GroundMotion, load_record
from dobc_mj.physics.mjcf import building_xml, paper_mjcf_path, scene_xml, paper_scene_path
from dobc_mj.physics.reference import simulate_reference
from dobc_mj.physics.simulation import DEFAULT_TIMESTEP, ShearFrameSim, model_matrices
from dobc_mj.model.structure import Structure, paper_building

__all__ = ["validate", "relative_rms_error", "format_validation"]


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
