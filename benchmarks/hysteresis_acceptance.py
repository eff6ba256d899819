"""Acceptance figures of the hysteretic frames (docs/hysteresis.md): MuJoCo RK4 at 1 ms vs the independent ODE
and vs OpenSees, whole El Centro x1.5 and Northridge records. An accuracy measurement, not a speed benchmark;
needs the [opensees] extra. Run from the repository root: ``python -m benchmarks.hysteresis_acceptance``
(several minutes: the ODE is the slow part). Prints one JSON line per case and writes
benchmarks/results/hysteresis_acceptance.json.
"""
import json, time, numpy as np
from dobc_mj.model.structure import paper_hysteretic
from dobc_mj.model.ground_motion import load_record
from dobc_mj.physics.simulation import ShearFrameSim
from dobc_mj.physics.reference import simulate_hysteretic_reference
from dobc_mj.physics.opensees import run_opensees
from dobc_mj.physics.validate import relative_rms_error
from dobc_mj.evaluation.metrics import storey_forces, storey_energy
out = {}
for rec, scale in [("elcentro", 1.5), ("northridge", 1.0)]:
    mo = load_record(rec).scaled(scale)
    for kind in ["bilinear", "bouc-wen"]:
        s = paper_hysteretic(kind)
        sim = ShearFrameSim(s, timestep=1e-3); t, a = sim.ground_on_grid(mo); r = sim.run(a)
        t0 = time.perf_counter(); ref = simulate_hysteretic_reference(s, mo.t, mo.acceleration, t, rtol=1e-10); tode = time.perf_counter() - t0
        o = run_opensees(s, a, 1e-3)
        V = storey_forces(r, s)
        pm, po = np.abs(r.drift).max(0), np.abs(o.drift).max(0)
        Em, Eo = storey_energy(r.drift, V), storey_energy(o.drift, o.storey_force)
        row = {"ode_rel_rms_drift": relative_rms_error(r.drift, ref.drift).tolist(), "ode_events": ref.events, "ode_wall_s": tode,
               "mujoco_wall_s": r.wall_time, "opensees_wall_s": o.wall_time,
               "peak_ductility": (pm / s.yield_drift()).tolist(),
               "opensees_peak_drift_rel_diff": ((po - pm) / pm).tolist(), "opensees_energy_rel_diff": ((Eo - Em) / Em).tolist(),
               "energy_J": Em.tolist()}
        out[f"{rec} x{scale:g} {kind}"] = row
        print(rec, kind, json.dumps(row), flush=True)
from pathlib import Path
res = Path(__file__).resolve().parent / "results"
res.mkdir(exist_ok=True)
json.dump(out, open(res / "hysteresis_acceptance.json", "w"), indent=1)
