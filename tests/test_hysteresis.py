"""Hysteretic storeys: the laws (textbook loops), their MuJoCo model, and the independent ODE solution."""

import mujoco
import numpy as np
import pytest

from dobc_mj.evaluation.metrics import hysteretic_criteria, hysteretic_response, storey_energy, storey_forces
from dobc_mj.model.ground_motion import load_record
from dobc_mj.model.hysteresis import Bilinear, BoucWen, bilinear_path, boucwen_path, boucwen_skeleton
from dobc_mj.model.structure import building, paper_building, paper_hysteretic
from dobc_mj.physics import hysteresis as H
from dobc_mj.physics.mjcf import building_xml, paper_mjcf_path
from dobc_mj.physics.reference import simulate_hysteretic_reference
from dobc_mj.physics.simulation import ShearFrameSim
from dobc_mj.physics.validate import relative_rms_error

K = 0.7e9  # N/m
FY = 10.5e6  # N
DY = FY / K


# ------------------------------------------------------------------ declaration and validation
@pytest.mark.parametrize(
    "models, match",
    [
        ([Bilinear(0.0, 0.1)] + [None] * 3, "storey 1: yield_force must be > 0"),
        ([None, Bilinear(1e6, 1.0), None, None], "storey 2: hardening_ratio must be in \\[0, 1\\)"),
        ([None, None, Bilinear(1e6, -0.1), None], "storey 3: hardening_ratio"),
        ([None, None, None, BoucWen(1e6, 0.1, n=0.5)], "storey 4: n must be >= 1"),
        ([BoucWen(-1.0)] * 4, "storey 1: yield_force must be > 0"),
        ([None, BoucWen(1e6, post_yield_ratio=1.2), None, None], "storey 2: post_yield_ratio"),
        ([Bilinear(float("nan"))] + [None] * 3, "storey 1: yield_force must be finite"),
        ([Bilinear(1e6)] * 3, "one model \\(or None\\) per storey: 4 storeys, got 3"),
    ],
)
def test_bad_hysteresis_is_a_clear_error(models, match):
    with pytest.raises(ValueError, match=match):
        paper_building().with_hysteresis(models)


def test_hysteresis_needs_a_shear_building():
    s = paper_building()
    K2 = s.K.copy()
    K2[0, 2] = K2[2, 0] = -1e7
    K2[0, 0] += 1e7
    K2[2, 2] += 1e7
    from dobc_mj.model.structure import Structure

    with pytest.raises(ValueError, match="shear building: K links floors 1 and 3"):
        Structure(s.M, s.C, K2, hysteresis=Bilinear(1e6))


def test_linear_default_is_unchanged():
    s = paper_building()
    assert s.hysteresis is None and not s.is_hysteretic
    assert building_xml(s) == paper_mjcf_path().read_text()
    assert np.all(np.isinf(s.yield_drift()))


def test_paper_hysteretic_buildings():
    s = building("paper-bilinear")
    np.testing.assert_allclose(s.yield_drift(), 0.015)
    np.testing.assert_allclose([h.yield_force for h in s.hysteresis], [10.5e6, 10.5e6, 5.25e6, 5.25e6])
    p = s.perturbed(-0.25, "KC")  # strength follows stiffness: the yield drift is the storey's
    np.testing.assert_allclose(p.yield_drift(), 0.015)
    with pytest.raises(ValueError, match="unknown building 'tower'"):
        building("tower")


# ------------------------------------------------------------------ textbook quasi-static loops
def test_bilinear_loop_matches_closed_form():
    a = 0.1
    m = Bilinear(FY, a)
    u = np.concatenate([np.linspace(0, 4 * DY, 401), np.linspace(4 * DY, -4 * DY, 801), np.linspace(-4 * DY, 0, 401)])
    F, _ = bilinear_path(u, K, m)
    up = u[:401]
    exact = np.where(up <= DY, K * up, FY + a * K * (up - DY))  # elastic, then the hardening slope αk
    np.testing.assert_allclose(F[:401], exact, rtol=0, atol=1e-6 * FY)
    # unloading from 4δy: elastic (slope k) over 2δy, then reverse yielding on the shifted line (kinematic)
    F_top = FY + a * K * 3 * DY
    down = u[401:1202]
    el = F_top - K * (4 * DY - down)
    exact_down = np.maximum(el, a * K * down - (1 - a) * FY)
    np.testing.assert_allclose(F[401:1202], exact_down, rtol=0, atol=1e-6 * FY)
    # yield force and hardening slope read off the loop
    assert F[100] == pytest.approx(FY, rel=1e-12)  # u = δy
    assert np.diff(F[200:400]).mean() / np.diff(up[200:400]).mean() == pytest.approx(a * K, rel=1e-9)


@pytest.mark.parametrize("n", [1.0, 2.0])
def test_bouc_wen_virgin_loading_matches_closed_form(n):
    m = BoucWen(FY, 0.1, n=n)
    u = np.linspace(0, 5 * DY, 101)
    F, z = boucwen_path(u, K, m)
    np.testing.assert_allclose(F, boucwen_skeleton(u, K, m), rtol=0, atol=1e-6 * FY)
    assert z[-1] <= m.z_max


def test_bouc_wen_unloading_branch_n1_closed_form():
    # n = 1, δ decreasing from z0 > 0: dz/dδ = (A − (β − γ) z)/δy while z > 0, then (A − (β + γ)|z|... ) below
    m = BoucWen(FY, 0.0, A=1.0, beta=0.7, gamma=0.3, n=1.0)
    up = np.linspace(0, 3 * DY, 301)
    _, zu = boucwen_path(up, K, m)
    z0 = zu[-1]
    down = np.linspace(3 * DY, 3 * DY - 0.5 * DY, 51)
    _, zd = boucwen_path(down, K, m, z0=z0)
    # while z > 0 and δ̇ < 0: dz/d(−δ) = −(A + (β − γ) z)/δy  →  z = (z0 + A/c) exp(−c s/δy) − A/c, c = β − γ
    c = m.beta - m.gamma
    s = 3 * DY - down
    exact = (z0 + m.A / c) * np.exp(-c * s / DY) - m.A / c
    keep = exact > 0
    np.testing.assert_allclose(zd[keep], exact[keep], rtol=0, atol=1e-6)


# ------------------------------------------------------------------ the MuJoCo model
@pytest.mark.parametrize("kind", ["bilinear", "bouc-wen"])
def test_model_compiles_and_holds_the_hysteretic_state(kind):
    s = paper_hysteretic(kind)
    sim = ShearFrameSim(s)
    m = sim.model
    assert H.callback_kind() == "compiled"
    assert [m.actuator(f"hyst_{i + 1}").id >= 0 for i in range(4)]
    full = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    if kind == "bilinear":
        assert m.nplastic == 8  # two entries (lower, upper reference) per yield_i tendon
        assert mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_PLASTIC) == 8
    else:
        assert m.na == 5  # ground drive + z per storey
    assert full > 1 + m.nq + m.nv
    # initial stiffness of the compiled model = the structure's K (the plastic part is elastic at rest)
    from dobc_mj.physics.simulation import model_matrices

    _, _, Km = model_matrices(m, 4)
    lin = s.storey_stiffness() * 0.1
    assert np.all(np.isfinite(Km)) and Km[0, 0] >= lin[0] - 1


@pytest.fixture(scope="module")
def runs():
    """3 s of El Centro ×1.5 on both hysteretic frames at 1 ms RK4 (MuJoCo) and their independent ODE solutions."""
    mo = load_record("elcentro").scaled(1.5)
    out = {}
    for kind in ("bilinear", "bouc-wen"):
        s = paper_hysteretic(kind)
        sim = ShearFrameSim(s, timestep=1e-3)
        t, a = sim.ground_on_grid(mo, 3.0)
        res = sim.run(a)
        ref = simulate_hysteretic_reference(s, mo.t, mo.acceleration, t, rtol=1e-9)
        out[kind] = (s, sim, res, ref, mo)
    return out


@pytest.mark.parametrize("kind", ["bilinear", "bouc-wen"])
def test_mujoco_matches_the_independent_ode(runs, kind):
    s, _, res, ref, _ = runs[kind]
    err = relative_rms_error(res.drift, ref.drift)
    assert np.all(err < 1e-4), err
    assert np.max(np.abs(res.drift)) > 2 * DY  # the frame did yield
    V = storey_forces(res, s)
    np.testing.assert_allclose(V, ref.storey_force, rtol=0, atol=3e-4 * np.max(np.abs(ref.storey_force)))


@pytest.mark.parametrize("kind, ratio", [("bilinear", 16), ("bouc-wen", 8)])
def test_converges_as_the_step_is_halved(runs, kind, ratio):
    """Two halvings (4 ms → 1 ms): ≥ second order overall; the kinks (yield/unloading, the |δ̇| of Bouc–Wen at
    each velocity reversal) cost RK4 its fourth order."""
    s, _, res1, ref, mo = runs[kind]
    sim = ShearFrameSim(s, timestep=4e-3)
    _, a = sim.ground_on_grid(mo, 3.0)
    res4 = sim.run(a)
    e1 = np.max(relative_rms_error(res1.drift, ref.drift))
    e4 = np.max(relative_rms_error(res4.drift, ref.drift[::4]))
    assert e4 / e1 > ratio


def test_smooth_bouc_wen_converges_at_fourth_order():
    """β = 0 removes the |δ̇| kink: MuJoCo's RK4 then integrates z with the structure at its full order (16×)."""
    base = paper_building()
    fy = base.storey_stiffness() * 0.015
    s = base.with_hysteresis([BoucWen(float(f), 0.1, beta=0.0, gamma=0.5, n=2.0) for f in fy])
    mo = load_record("elcentro").scaled(1.5)
    errs = []
    sim = ShearFrameSim(s, timestep=1e-3)
    t, _ = sim.ground_on_grid(mo, 2.0)
    ref = simulate_hysteretic_reference(s, mo.t, mo.acceleration, t, rtol=1e-11)
    for h in (2e-3, 1e-3):
        sim = ShearFrameSim(s, timestep=h)
        _, a = sim.ground_on_grid(mo, 2.0)
        r = sim.run(a)
        errs.append(np.max(relative_rms_error(r.drift, ref.drift[:: int(round(h / 1e-3))])))
    assert errs[0] / errs[1] > 12, errs


@pytest.mark.parametrize("kind", ["bilinear", "bouc-wen"])
def test_mujoco_loop_follows_the_law(runs, kind):
    """The (drift, force) pairs MuJoCo produced lie on the law's loop for that drift history."""
    s, _, res, _, _ = runs[kind]
    V = storey_forces(res, s)
    k = s.storey_stiffness()
    for i, hm in enumerate(s.hysteresis):
        x = res.drift[:, i]
        if kind == "bilinear":
            F, _ = bilinear_path(x, k[i], hm)  # exact return map at the step ends = MuJoCo's
            np.testing.assert_allclose(V[:, i], F, rtol=0, atol=1e-6 * hm.yield_force)
        else:  # virgin loading up to the first reversal lies on the closed-form skeleton
            j = 1
            while j < x.size and np.sign(x[j] - x[j - 1]) == np.sign(x[1] - x[0]):
                j += 1
            sk = np.sign(x[:j]) * boucwen_skeleton(np.abs(x[:j]), k[i], hm)
            np.testing.assert_allclose(V[:j, i], sk, rtol=0, atol=1e-6 * hm.yield_force)


def test_storey_forces_from_equilibrium_equal_the_model_state(runs):
    s, sim, res, _, _ = runs["bouc-wen"]
    # the final sample was taken after mj_forward at the final state
    np.testing.assert_allclose(storey_forces(res, s)[-1], H.storey_forces(sim.model, sim.data, s),
                               rtol=0, atol=1e-6 * FY)
    lin = ShearFrameSim(paper_building()).run_record(load_record(), duration=1.0)
    V = storey_forces(lin, paper_building())
    np.testing.assert_allclose(V, lin.drift * paper_building().storey_stiffness(), rtol=0, atol=1e-6 * FY)


def test_state_round_trip_includes_the_hysteretic_state(runs):
    s, _, _, _, mo = runs["bilinear"]
    sim = ShearFrameSim(s)
    t, a = sim.ground_on_grid(mo, 3.0)
    sim.begin(a)
    for _ in range(2000):
        sim.advance()
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    st = np.zeros(mujoco.mj_stateSize(sim.model, spec))
    mujoco.mj_getState(sim.model, sim.data, st, spec)
    assert np.any(sim.data.plastic != 0)  # it yielded
    d1 = [sim.advance()["drift"] for _ in range(100)]
    mujoco.mj_setState(sim.model, sim.data, st, spec)
    sim.k = 2000
    d2 = [sim.advance()["drift"] for _ in range(100)]
    np.testing.assert_array_equal(d1, d2)


def test_hysteretic_criteria(runs):
    s, _, res, _, _ = runs["bilinear"]
    r = hysteretic_response(res, s)
    assert r.plastic_storeys >= 1 and np.all(r.energy > 0)
    c = hysteretic_criteria(res, res, s)
    assert (c.J7, c.J8, c.J9, c.J10) == (1.0, 1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="no hysteretic storeys"):
        hysteretic_response(res, paper_building())
    # energy of a closed elastic cycle is zero
    x = np.sin(np.linspace(0, 2 * np.pi, 1001))[:, None]
    assert abs(storey_energy(x, 3.0 * x)[0]) < 1e-12


@pytest.mark.parametrize("controller", ["lqr", "dobc-tsmc"])
def test_closed_loop_through_the_env_equals_the_simulation(controller):
    """The env steps the hysteretic frame with MuJoCo's state only: its trajectory is the simulation's."""
    from dobc_mj.control.registry import make_controller
    from dobc_mj.envs.shear_frame_v0 import ShearFrameEnv

    s = paper_hysteretic("bilinear")
    ctrl = make_controller(controller, paper_building())  # the controller keeps the linear nominal model
    env = ShearFrameEnv(structure=s, record="elcentro", scale=2.0, duration=3.0, force_limit=1e9, disturbance=False)
    obs, _ = env.reset(seed=0)
    F = env.force_limit
    ctrl.reset(env.control_period)
    d_env = []
    for k in range(600):
        n = s.n
        U = ctrl(k * env.control_period, obs[:n].copy(), obs[n : 2 * n].copy())
        obs, _, term, trunc, info = env.step(np.asarray(U) / F)
        ctrl.applied(info["U"])  # as the simulation does: the observer is fed the force applied
        d_env.append(info["d"])
        if term or trunc:
            break
    sim = ShearFrameSim(s, force_limit=1e9)
    res = sim.run_record(load_record("elcentro").scaled(2.0), duration=3.0, controller=ctrl,
                         control_period=env.control_period)
    m = min(len(d_env), len(res.d) - 1)  # DOBC+TSMC runs away on the yielding frame: the shorter run decides
    assert m > 300
    np.testing.assert_allclose(np.array(d_env[:m]), res.d[1 : m + 1], rtol=1e-9, atol=1e-12)
    assert np.any(env.sim.data.plastic != 0)  # a storey yielded
