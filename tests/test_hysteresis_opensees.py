"""The hysteretic frame in MuJoCo against OpenSees (optional extra: pip install ".[opensees]")."""

import importlib.util

import numpy as np
import pytest

from dobc_mj.evaluation.metrics import storey_energy, storey_forces
from dobc_mj.model.ground_motion import load_record
from dobc_mj.model.structure import paper_hysteretic
from dobc_mj.physics import opensees
from dobc_mj.physics.simulation import ShearFrameSim

# Only look for the package at collection: importing OpenSeesPy preloads its own BLAS into the process
# (RTLD_GLOBAL), which crashes torch's triton when the rl tests run in the same process afterwards.
_WHY = None if importlib.util.find_spec("openseespy") else "openseespy is not installed; pip install '.[opensees]'"
pytestmark = [pytest.mark.opensees, pytest.mark.skipif(_WHY is not None, reason=str(_WHY))]


@pytest.mark.parametrize("kind", ["bilinear", "bouc-wen"])
@pytest.mark.parametrize("record, scale", [("elcentro", 1.5), ("northridge", 1.0)])
def test_mujoco_agrees_with_opensees(kind, record, scale):
    """Peak drift and dissipated energy per storey within 1 % (different integrators: RK4 vs Newmark)."""
    s = paper_hysteretic(kind)
    mo = load_record(record).scaled(scale)
    sim = ShearFrameSim(s, timestep=1e-3)
    _, a = sim.ground_on_grid(mo, 4.0)
    r = sim.run(a)
    o = opensees.run_opensees(s, a, 1e-3)
    peak_m, peak_o = np.abs(r.drift).max(0), np.abs(o.drift).max(0)
    E_m = storey_energy(r.drift, storey_forces(r, s))
    E_o = storey_energy(o.drift, o.storey_force)
    assert np.max(peak_m / s.yield_drift()) > 1.5  # a storey yielded
    np.testing.assert_allclose(peak_o, peak_m, rtol=0.01)
    np.testing.assert_allclose(E_o, E_m, rtol=0.01)


def test_opensees_materials_reproduce_the_laws():
    from dobc_mj.model.hysteresis import bilinear_path

    s = paper_hysteretic("bilinear")
    sim = ShearFrameSim(s)
    _, a = sim.ground_on_grid(load_record("elcentro").scaled(1.5), 3.0)
    o = opensees.run_opensees(s, a, 1e-3)
    k = s.storey_stiffness()
    for i, hm in enumerate(s.hysteresis):  # Steel01 = the bilinear return map, along OpenSees's own path
        F, _ = bilinear_path(o.drift[:, i], k[i], hm)
        np.testing.assert_allclose(o.storey_force[:, i], F, rtol=0, atol=1e-6 * hm.yield_force)
