"""MuJoCo against the exact linear solution: the physics is validated, not assumed."""

import numpy as np
import pytest

from dobc_mj.control.base import Controller, Uncontrolled
from dobc_mj.model.disturbance import paper_exosystem
from dobc_mj.physics.reference import simulate_reference
from dobc_mj.physics.simulation import ShearFrameSim
from dobc_mj.physics.validate import relative_rms_error


@pytest.fixture(scope="module")
def default_run(paper, elcentro):
    sim = ShearFrameSim(paper)
    t, a = sim.ground_on_grid(elcentro)
    return sim, t, a, sim.run(a), simulate_reference(paper, -a, sim.h)


def test_el_centro_matches_exact_solution(default_run):
    sim, t, a, res, ref = default_run
    err = relative_rms_error(res.d, ref.d)
    assert np.all(err <= 1e-4), err
    # What the default actually reaches (RK4 at 1 ms): ~3e-9. Keep a margin but catch regressions.
    assert np.all(err <= 1e-7), err
    np.testing.assert_allclose(np.abs(ref.d).max(axis=0), [0.0404, 0.0744, 0.1205, 0.1455], atol=5e-4)
    assert res.t[-1] == pytest.approx(31.18)


def test_absolute_acceleration_and_drift_sensors(default_run):
    sim, t, a, res, ref = default_run
    acc_exact = ref.d_ddot + a[:, None]
    assert np.max(np.abs(res.acc_abs - acc_exact)) <= 1e-6 * np.max(np.abs(acc_exact))
    drift_exact = np.diff(np.hstack([np.zeros((len(t), 1)), ref.d]), axis=1)
    assert np.max(np.abs(res.drift - drift_exact)) <= 1e-7 * np.max(np.abs(drift_exact))


def test_the_ground_moves_with_the_record(default_run, elcentro):
    sim, t, a, res, ref = default_run
    np.testing.assert_allclose(res.ground_acc, a, atol=1e-9)
    kin = elcentro.integrate(baseline=None)
    every = round(elcentro.dt / sim.h)
    np.testing.assert_allclose(res.ground_vel[::every], kin.velocity, atol=1e-9)
    np.testing.assert_allclose(res.ground_disp[::every], kin.displacement, atol=1e-8)
    assert np.max(np.abs(res.ground_disp)) > 0.1  # it really moves (El Centro: ~0.2 m)
    np.testing.assert_allclose(res.d_abs, res.d + res.ground_disp[:, None])


def test_rk4_converges_at_fourth_order(paper, elcentro):
    motion = elcentro.truncated(8.0)
    errors = []
    for h in (4e-3, 2e-3):
        sim = ShearFrameSim(paper, timestep=h)
        t, a = sim.ground_on_grid(motion)
        errors.append(relative_rms_error(sim.run(a).d, simulate_reference(paper, -a, h).d).max())
    order = np.log2(errors[0] / errors[1])
    assert 3.6 <= order <= 4.4, (errors, order)


def test_python_loop_equals_rollout(paper, elcentro):
    """The closed-loop path with U = 0 and the C rollout are the same simulation."""
    motion = elcentro.truncated(3.0)
    exo = paper_exosystem()
    sim = ShearFrameSim(paper)
    r1 = sim.run_record(motion, exosystem=exo)
    r2 = sim.run_record(motion, exosystem=exo, controller=Uncontrolled(4))
    for k in ("d", "d_dot", "acc_abs", "drift", "omega0", "ground_disp", "ground_acc"):
        np.testing.assert_allclose(getattr(r2, k), getattr(r1, k), rtol=1e-9, atol=1e-12, err_msg=k)


def test_exogenous_disturbance_matches_exact(paper, elcentro):
    motion = elcentro.truncated(5.0)
    exo = paper_exosystem()
    sim = ShearFrameSim(paper)
    t, a = sim.ground_on_grid(motion)
    res = sim.run(a, exosystem=exo)
    ref = simulate_reference(paper, -a, sim.h, exosystem=exo)
    np.testing.assert_allclose(res.omega0[:-1], exo.omega0(t[:-1] + sim.h / 2), rtol=1e-9, atol=1e-6)
    assert relative_rms_error(res.d, ref.d).max() <= 1e-6


class _Unstable(Controller):
    """Negative stiffness: a controller that destabilises the building."""

    name = "unstable"

    def __init__(self, K):
        self.n = K.shape[0]
        self.K = K

    def __call__(self, t, d, d_dot):
        return 3.0 * self.K @ d


def test_divergence_is_reported_not_nan(paper, elcentro):
    sim = ShearFrameSim(paper)
    res = sim.run_record(elcentro.truncated(10.0), controller=_Unstable(paper.K))
    assert res.diverged
    div = res.divergence
    assert 0 < div.time < 10.0 and 1 <= div.storey <= 4
    assert ("divergence limit" in div.reason or "huge force" in div.reason) and "storey" in str(div)
    assert np.all(np.isfinite(res.d)) and res.t[-1] < div.time + 1e-12
    assert np.max(np.abs(res.d)) <= sim.divergence_limit


def test_divergence_limit_is_detected(paper, elcentro):
    sim = ShearFrameSim(paper, divergence_limit=0.05)  # storey 4 exceeds 5 cm at ~2.5 s under El Centro
    res = sim.run_record(elcentro.truncated(10.0), controller=Uncontrolled(4))
    assert res.divergence.storey in (3, 4) and "exceeds the divergence limit 0.05 m" in res.divergence.reason
    assert np.max(np.abs(res.d)) <= 0.05
    res2 = sim.run_record(elcentro.truncated(10.0))  # the C rollout path reports the same
    assert res2.divergence.time == pytest.approx(res.divergence.time) and res2.divergence.storey == res.divergence.storey


def test_bad_ground_input():
    from dobc_mj.model.structure import paper_building

    sim = ShearFrameSim(paper_building())
    with pytest.raises(ValueError, match="non-finite sample at index 2"):
        sim.run(np.array([0.0, 1.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="whole multiple"):
        sim.run(np.zeros(10), control_period=1.5e-3)


def _full_model_sim(structure, **kwargs) -> ShearFrameSim:
    """A simulation stepping the MJCF as written: every geom, every pipeline stage."""
    import mujoco

    from dobc_mj.physics.simulation import Layout

    sim = ShearFrameSim(structure, **kwargs)
    sim.model = mujoco.MjModel.from_xml_string(sim.xml)
    sim.data = mujoco.MjData(sim.model)
    sim.layout = Layout.of(sim.model, structure.n)
    sim._kernels = {}
    return sim


@pytest.mark.parametrize("controlled", [False, True])
def test_the_stepped_model_is_bit_identical_to_the_mjcf(paper, elcentro, controlled):
    """Dropping drawing-only geoms and stages that produce nothing changes no bit of any result."""
    from dobc_mj.control.registry import make_controller

    motion = elcentro.truncated(4.0)
    lean, full = ShearFrameSim(paper), _full_model_sim(paper)
    assert lean.model.ngeom == 5 < full.model.ngeom == 21  # ground + 4 slabs; the 16 columns are drawn only
    runs = [sim.run_record(motion, exosystem=paper_exosystem(),
                           controller=make_controller("dobc-tsmc", paper) if controlled else None) for sim in (lean, full)]  # fmt: skip
    for k in ("d", "d_dot", "acc_abs", "drift", "U", "ground_disp", "ground_acc"):
        np.testing.assert_array_equal(getattr(runs[0], k), getattr(runs[1], k), err_msg=k)
    assert np.max(np.abs(runs[0].d)) > 1e-3


def test_stages_stay_on_when_the_model_can_use_them(paper):
    import mujoco

    from dobc_mj.model.devices import ActuatorSpec
    from dobc_mj.physics.simulation import skip_unused_stages

    D = mujoco.mjtDisableBit
    off = ShearFrameSim(paper).model.opt.disableflags
    assert off & D.mjDSBL_CONTACT and off & D.mjDSBL_CONSTRAINT
    amd = ActuatorSpec(placement="amd", amd_mass_ratio=0.02, amd_frequency=0.9, amd_damping_ratio=0.07, stroke=0.5)
    flags = ShearFrameSim(paper, devices=amd).model.opt.disableflags  # the stroke is a joint limit
    assert flags & D.mjDSBL_CONTACT and not flags & D.mjDSBL_CONSTRAINT
    touching = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><geom type="plane" size="1 1 1"/><body pos="0 0 1"><freejoint/>'
        '<geom type="sphere" size="0.1"/></body></worldbody></mujoco>')  # fmt: skip
    assert skip_unused_stages(touching) == 0 and touching.opt.disableflags == 0


def test_a_referenced_or_massive_geom_is_kept_in_the_stepped_model():
    from dobc_mj.physics.simulation import physics_model

    xml = ('<mujoco><worldbody><body><joint type="slide"/><geom name="slab" size="1" mass="1"/>'
           '<geom name="drawn" size="0.1" mass="0" contype="0" conaffinity="0"/>'
           '<geom name="seen" size="0.1" mass="0" contype="0" conaffinity="0"/>'
           '<geom size="0.1" mass="0" contype="0" conaffinity="0"/></body></worldbody>'
           '<contact><pair geom1="seen" geom2="slab"/></contact></mujoco>')  # fmt: skip
    import mujoco

    model = physics_model(xml)
    names = {model.geom(i).name for i in range(model.ngeom)}
    assert names == {"slab", "seen"}  # "drawn" and the unnamed one only draw; the pair names "seen"
    assert not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT  # the pair can touch
