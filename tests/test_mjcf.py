"""The generated MJCF is the structure: matrices, names, warnings, the checked-in files."""

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dobc_mj.physics.mjcf import building_xml, paper_mjcf_path, paper_scene_path, write_paper_files
from dobc_mj.physics.simulation import model_matrices
from dobc_mj.model.structure import Structure, shear_building


def rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def test_checked_in_files_are_the_generator_output(paper, tmp_path):
    written = write_paper_files(tmp_path)
    for f in written:
        shipped = paper_mjcf_path().parent / f.name
        assert shipped.read_text() == f.read_text(), f"{shipped} differs from the generator: run python -m dobc_mj.physics.mjcf mjcf"


def test_paper_model_matrices_exact(paper):
    model = mujoco.MjModel.from_xml_path(str(paper_scene_path()))
    M, C, K = model_matrices(model, paper.n)
    assert rel(M, paper.M) <= 1e-9
    assert rel(C, paper.C) <= 1e-9
    assert rel(K, paper.K) <= 1e-9


def test_every_element_is_named(paper):
    model = mujoco.MjModel.from_xml_string(building_xml(paper))
    for i in range(1, 5):
        assert model.body(f"storey_{i}").id > 0
        assert model.joint(f"x_{i}").type == mujoco.mjtJoint.mjJNT_SLIDE
        assert model.actuator(f"u_{i}").id >= 0
        for s in (f"d_{i}", f"v_{i}", f"acc_{i}", f"drift_{i}"):
            assert model.sensor(s).id >= 0
        assert model.tendon(f"drift_{i}").id >= 0
    assert model.actuator("ground_drive").dyntype == mujoco.mjtDyn.mjDYN_INTEGRATOR
    assert model.key("rest").id == 0
    scene = mujoco.MjModel.from_xml_path(str(paper_scene_path()))
    assert scene.camera("front").id >= 0 and scene.camera("iso").id >= 0


@st.composite
def structures(draw):
    """Random spring/damper networks: chains plus optional links and ground elements, n = 1 … 20."""
    n = draw(st.integers(1, 20))
    pos = st.floats(1e-2, 1e3)
    m = np.array(draw(st.lists(st.floats(1e3, 1e7), min_size=n, max_size=n)))
    k = np.array(draw(st.lists(st.floats(1e5, 1e10), min_size=n, max_size=n)))
    # A damper is absent (0) or physical (≥ 1e-2 N s/m): subnormal values would be flushed to zero by MuJoCo.
    c = np.array(draw(st.lists(st.one_of(st.just(0.0), st.floats(1e-2, 1e7)), min_size=n, max_size=n)))
    gd = np.array(draw(st.lists(st.one_of(st.just(0.0), st.floats(1e-2, 1e6)), min_size=n, max_size=n)))
    s = shear_building(m, k, c, ground_dampers=gd)
    K = s.K.copy()
    if n > 2 and draw(st.booleans()):  # a non-adjacent link (bracing)
        i, j = 0, n - 1
        kl = draw(pos) * 1e6
        K[i, i] += kl
        K[j, j] += kl
        K[i, j] -= kl
        K[j, i] -= kl
    return Structure(s.M, s.C, K)


@settings(max_examples=25, deadline=None)
@given(structures())
def test_random_structures_compile_to_their_matrices(s):
    model = mujoco.MjModel.from_xml_string(building_xml(s))
    M, C, K = model_matrices(model, s.n)
    assert rel(M, s.M) <= 1e-9
    assert rel(K, s.K) <= 1e-9
    if np.any(s.C):
        assert rel(C, s.C) <= 1e-9
    else:
        assert not np.any(C)


def test_random_forces_raise_no_warning(paper, rng):
    model = mujoco.MjModel.from_xml_path(str(paper_scene_path()))
    data = mujoco.MjData(model)
    u = [model.actuator(f"u_{i}").id for i in range(1, 5)]
    for _ in range(3000):  # 3 s
        data.ctrl[u] = rng.normal(0, 1e7, 4)
        data.ctrl[model.actuator("ground_drive").id] = rng.normal(0, 50)
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning), [(i, w.number) for i, w in enumerate(data.warning) if w.number]
    assert np.all(np.isfinite(data.qpos))
    assert np.abs(data.qpos[1:]).max() > 1e-4  # it did move


@pytest.mark.parametrize(
    "K, message",
    [
        (np.array([[2.0, 0.5], [0.5, 2.0]]), r"K\[0,1\] = 0.5 > 0"),
        (np.array([[1.0, -2.0], [-2.0, 5.0]]), "row 0 of K sums to -1"),
    ],
)
def test_unrealisable_matrices_are_rejected(K, message):
    with pytest.raises(ValueError, match=message):
        building_xml(Structure(np.eye(2), np.zeros((2, 2)), K))


def test_non_diagonal_mass_is_rejected():
    M = np.array([[2.0, 0.1], [0.1, 1.0]])
    with pytest.raises(ValueError, match=r"M must be diagonal.*M\[0,1\]"):
        building_xml(Structure(M, np.zeros((2, 2)), np.eye(2)))


def test_force_limit_clamps_the_actuator(paper):
    model = mujoco.MjModel.from_xml_string(building_xml(paper, force_limit=1e6))
    data = mujoco.MjData(model)
    data.ctrl[model.actuator("u_2").id] = 5e6
    mujoco.mj_forward(model, data)
    assert data.actuator_force[model.actuator("u_2").id] == pytest.approx(1e6)
    with pytest.raises(ValueError, match="force_limit"):
        building_xml(paper, force_limit=-1.0)


def test_scene_does_not_change_dynamics(paper):
    """The building alone and inside its scene, driven by the same ground and forces: the same states."""
    models = [mujoco.MjModel.from_xml_string(building_xml(paper)), mujoco.MjModel.from_xml_path(str(paper_scene_path()))]
    datas = [mujoco.MjData(m) for m in models]
    rng = np.random.default_rng(3)
    for _ in range(500):
        slope, forces = rng.normal(0, 50.0), rng.normal(0, 1e6, 4)
        for m, d in zip(models, datas):
            d.ctrl[m.actuator("ground_drive").id] = slope
            for i in range(4):
                d.ctrl[m.actuator(f"u_{i + 1}").id] = forces[i]
            mujoco.mj_step(m, d)
    (ma, da), (mb, db) = zip(models, datas)
    for name in ["ground_joint"] + [f"x_{i + 1}" for i in range(4)]:
        qa, qb = da.qpos[ma.joint(name).qposadr[0]], db.qpos[mb.joint(name).qposadr[0]]
        va, vb = da.qvel[ma.joint(name).dofadr[0]], db.qvel[mb.joint(name).dofadr[0]]
        assert (qa, va) == (qb, vb), name
    assert abs(da.qpos[ma.joint("x_4").qposadr[0]]) > 1e-4  # the building did move
    assert all(w.number == 0 for w in db.warning)
