"""Rerun replays: written to .rrd, read back with rerun's own reader, and compared with the simulation."""

import os
import subprocess
import sys

import numpy as np

from dobc_mj.cli import build_parser
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from dobc_mj.viz import replay
from dobc_mj.control.base import Controller
from dobc_mj.model.disturbance import paper_exosystem
from dobc_mj.physics.simulation import ShearFrameSim


class _Proportional(Controller):
    """U = −g K d (extra stiffness), with made-up but traceable diagnostics."""

    name = "proportional"

    def __init__(self, K, g=0.2):
        self.K = np.asarray(K, float)
        self.n = self.K.shape[0]
        self.g = g

    def __call__(self, t, d, d_dot):
        self._s = d_dot + 3.0 * d
        self._U = -self.g * self.K @ d
        return self._U

    def diagnostics(self):
        return {"s": self._s.copy(), "omega0_hat": -0.5 * self._U}


def _ns(t):
    return np.round(np.asarray(t) * 1e9).astype(np.int64)


def _read(path):
    """(recording chunks by entity path, blueprint chunks, reader)."""
    reader = RrdReader(path)
    by_entity = {}
    for chunk in reader.stream().to_chunks():
        by_entity.setdefault(chunk.entity_path, []).append(chunk)
    blueprints = reader.blueprints()
    bp_chunks = reader.stream(store=blueprints[0]).to_chunks() if blueprints else []
    return by_entity, bp_chunks, reader


def _temporal(chunks, entity, component):
    """(times ns, values) of one component over every temporal chunk of ``entity``, sorted by time."""
    times, values = [], []
    for chunk in chunks[entity]:
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        if component not in batch.schema.names:
            continue
        times.append(np.asarray(batch.column("sim_time").cast("int64")))
        col = batch.column(component)
        while hasattr(col, "flatten"):  # list<...> and fixed_size_list<...> down to the numbers
            col = col.flatten()
        values.append(col.to_numpy(zero_copy_only=False).reshape(len(times[-1]), -1))
    t = np.concatenate(times)
    v = np.concatenate(values)
    order = np.argsort(t, kind="stable")
    v = v[order]
    return t[order], v[:, 0] if v.shape[1] == 1 else v


def _static_components(chunks, entity):
    return {name for c in chunks[entity] if c.is_static for name in c.to_record_batch().schema.names}


def _view_origins(bp_chunks):
    """{space origin: view class} of every view in the blueprint store."""
    out = {}
    for chunk in bp_chunks:
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "ViewBlueprint:space_origin" in names:
            for origin, cls in zip(batch.column("ViewBlueprint:space_origin").to_pylist(),
                                   batch.column("ViewBlueprint:class_identifier").to_pylist()):
                out[origin[0]] = cls[0]
    return out


@pytest.fixture(scope="module")
def short_runs(paper, elcentro):
    sim = ShearFrameSim(paper)
    motion = elcentro.truncated(3.0)
    exo = paper_exosystem()
    controlled = sim.run_record(motion, controller=_Proportional(paper.K), exosystem=exo)
    uncontrolled = sim.run_record(motion, exosystem=exo)
    return controlled, uncontrolled


@pytest.fixture(scope="module")
def short_file(short_runs, tmp_path_factory):
    controlled, uncontrolled = short_runs
    path = tmp_path_factory.mktemp("replay") / "short.rrd"
    out = replay.save_run(path, controlled, uncontrolled=uncontrolled, recording_id="test-short")
    assert out == path and path.stat().st_size > 0
    return path, _read(path)


def test_entity_paths_use_the_mjcf_names(short_file):
    _, (chunks, _, _) = short_file
    expected = {"/world/ground", "/world/columns", "/plots/ground_acc", "/world/uncontrolled/storey_4"}
    for i in range(1, 5):
        expected |= {
            f"/world/storey_{i}",
            f"/plots/displacement/storey_{i}/controlled",
            f"/plots/displacement/storey_{i}/uncontrolled",
            f"/plots/drift/storey_{i}/controlled",
            f"/plots/drift/storey_{i}/uncontrolled",
            f"/plots/force/storey_{i}",
            f"/plots/disturbance/storey_{i}/omega0",
            f"/plots/disturbance/storey_{i}/omega0_hat",
            f"/plots/sliding/storey_{i}",
        }
    missing = expected - set(chunks)
    assert not missing, sorted(missing)
    # geometry and styles are static, motion and series are not
    assert "Boxes3D:half_sizes" in _static_components(chunks, "/world/storey_4")
    assert "SeriesLines:names" in _static_components(chunks, "/plots/displacement/storey_4/controlled")
    assert "LineStrips3D:radii" in _static_components(chunks, "/world/columns")


def test_storey_4_displacement_equals_the_simulation(short_file, short_runs):
    _, (chunks, _, _) = short_file
    for run, leaf in zip(short_runs, ("controlled", "uncontrolled")):
        t, v = _temporal(chunks, f"/plots/displacement/storey_4/{leaf}", "Scalars:scalars")
        np.testing.assert_array_equal(t, _ns(run.t))
        np.testing.assert_array_equal(v, run.d[:, 3])
    controlled = short_runs[0]
    t, v = _temporal(chunks, "/plots/drift/storey_2/controlled", "Scalars:scalars")
    np.testing.assert_array_equal(v, controlled.drift[:, 1])
    assert abs(controlled.d[:, 3]).max() > 0.01  # a real response, not zeros


def test_forces_disturbance_and_diagnostics_are_logged(short_file, short_runs):
    _, (chunks, _, _) = short_file
    c = short_runs[0]
    assert abs(c.U).max() > 1e5  # the test controller really pushed
    for i in (1, 4):
        _, U = _temporal(chunks, f"/plots/force/storey_{i}", "Scalars:scalars")
        np.testing.assert_array_equal(U, c.U[:, i - 1])
        _, w = _temporal(chunks, f"/plots/disturbance/storey_{i}/omega0", "Scalars:scalars")
        np.testing.assert_array_equal(w, c.omega0[:, i - 1])
        _, w_hat = _temporal(chunks, f"/plots/disturbance/storey_{i}/omega0_hat", "Scalars:scalars")
        np.testing.assert_array_equal(w_hat, c.diagnostics["omega0_hat"][:, i - 1])
        _, s = _temporal(chunks, f"/plots/sliding/storey_{i}", "Scalars:scalars")
        np.testing.assert_array_equal(s, c.diagnostics["s"][:, i - 1])
    _, a = _temporal(chunks, "/plots/ground_acc", "Scalars:scalars")
    np.testing.assert_array_equal(a, c.ground_acc)


def test_3d_slabs_move_with_the_exaggerated_absolute_displacement(short_file, short_runs):
    _, (chunks, _, _) = short_file
    c, u = short_runs
    t, tr = _temporal(chunks, "/world/storey_4", "Transform3D:translation")
    # decimated to ~VIEW_RATE Hz, first and last sample kept
    assert t[0] == 0 and t[-1] == _ns(c.t[-1])
    assert np.median(np.diff(t)) * 1e-9 == pytest.approx(1 / replay.VIEW_RATE, rel=0.05)
    k = np.searchsorted(_ns(c.t), t)
    np.testing.assert_array_equal(_ns(c.t[k]), t)
    np.testing.assert_allclose(tr[:, 0], replay.EXAGGERATION * c.d_abs[k, 3], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(tr[:, 2], np.sum(c.heights), rtol=1e-7)
    _, tg = _temporal(chunks, "/world/ground", "Transform3D:translation")
    np.testing.assert_allclose(tg[:, 0], replay.EXAGGERATION * c.ground_disp[k], rtol=1e-6, atol=1e-6)
    # the uncontrolled building stands beside, moving with its own response
    _, tu = _temporal(chunks, "/world/uncontrolled/storey_4", "Transform3D:translation")
    offset = tu[:, 0] - replay.EXAGGERATION * u.d_abs[k, 3]
    assert np.ptp(offset) < 1e-5 and offset[0] > 10
    # columns: 4 per storey, from the top of slab i-1 to the bottom of slab i, moving with both ends
    tc, strips = _temporal(chunks, "/world/columns", "LineStrips3D:strips")
    np.testing.assert_array_equal(tc, t)
    strips = strips.reshape(t.size, 4, 4, 2, 3)  # (time, storey, column, end, xyz)
    z = np.cumsum(c.heights)
    assert np.all(strips[:, 3, :, 1, 2] < z[3]) and np.all(strips[:, 3, :, 0, 2] > z[2])
    centre_top = strips[:, 3, :, 1, 0].mean(axis=1)
    centre_bottom = strips[:, 3, :, 0, 0].mean(axis=1)
    np.testing.assert_allclose(centre_top, replay.EXAGGERATION * c.d_abs[k, 3], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(centre_bottom, replay.EXAGGERATION * c.d_abs[k, 2], rtol=1e-5, atol=1e-5)


def test_blueprint_is_in_the_file(short_file):
    path, (_, bp_chunks, reader) = short_file
    (rec,) = reader.recordings()
    assert rec.kind == "recording" and rec.application_id == replay.APPLICATION_ID
    assert rec.recording_id == "test-short"
    (bp,) = reader.blueprints()
    assert bp.kind == "blueprint" and bp.application_id == replay.APPLICATION_ID
    views = _view_origins(bp_chunks)
    assert views["/world"] == "3D"
    assert views["/plots/ground_acc"] == "TimeSeries"
    for i in range(1, 5):
        for group in ("displacement", "drift", "force", "disturbance", "sliding"):
            assert views[f"/plots/{group}/storey_{i}"] == "TimeSeries"


def test_rerun_cli_verifies_the_file(short_file):
    """``rerun rrd verify``: the viewer's own loader reads and interprets every chunk."""
    path, _ = short_file
    proc = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(path)], capture_output=True,
                          text=True, timeout=120, env={**os.environ, "RERUN_ANALYTICS": "false"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "verified without error" in proc.stdout + proc.stderr


def test_uncontrolled_alone_and_prefix(short_runs, tmp_path):
    _, u = short_runs
    path = replay.save_run(tmp_path / "u.rrd", u, prefix="nominal", series_rate=100.0)
    chunks, bp_chunks, _ = _read(path)
    assert "/nominal/plots/displacement/storey_4/uncontrolled" in chunks
    assert "/nominal/plots/displacement/storey_4/controlled" not in chunks
    assert not any("sliding" in e or "omega0_hat" in e or "world/uncontrolled" in e for e in chunks)
    t, v = _temporal(chunks, "/nominal/plots/displacement/storey_4/uncontrolled", "Scalars:scalars")
    assert np.median(np.diff(t)) == 10_000_000  # 100 Hz
    k = np.searchsorted(_ns(u.t), t)
    np.testing.assert_array_equal(v, u.d[k, 3])
    views = _view_origins(bp_chunks)
    assert views["/nominal/world"] == "3D" and "/nominal/plots/sliding/storey_1" in views


def test_log_run_into_a_memory_stream_and_bad_input(short_runs, tmp_path):
    c, u = short_runs
    rec = rr.RecordingStream("dobc_mj_test", recording_id="mem")
    mem = rec.memory_recording()
    replay.log_run(rec, c, uncontrolled=u, send_blueprint=False)
    rec.flush()
    assert len(mem.drain_as_bytes()) > 10_000
    with pytest.raises(ValueError, match="result.U"):
        replay.log_run(rec, replace(c, U=c.U[:, :3]))
    with pytest.raises(ValueError, match="uncontrolled has 3 storeys"):
        bad = replace(u, d=u.d[:, :3], drift=u.drift[:, :3], U=u.U[:, :3], omega0=u.omega0[:, :3],
                      heights=u.heights[:3])
        replay.log_run(rec, c, uncontrolled=bad)
    with pytest.raises(ValueError, match="diagnostics\\['s'\\]"):
        replay.log_run(rec, replace(c, diagnostics={"s": c.diagnostics["s"][:10]}))
    with pytest.raises(ValueError, match="exaggeration"):
        replay.log_run(rec, c, exaggeration=-1)
    with pytest.raises(ValueError, match=r"\.rrd"):
        replay.save_run(tmp_path / "x.txt", c)
    with pytest.raises(ValueError, match="storey"):
        replay.blueprint(0)
    rec.disconnect()


def replace(result, **changes):
    import dataclasses

    return dataclasses.replace(result, **changes)


def test_full_el_centro_file_is_small(paper, elcentro, tmp_path):
    """31 181 samples, controlled-style result plus its uncontrolled comparison: the file stays small.
    (How long logging takes is measured in benchmarks/, not asserted here.)"""
    sim = ShearFrameSim(paper)
    u = sim.run_record(elcentro, exosystem=paper_exosystem())
    assert u.t.size == 31181
    c = replace(u, controller="copy", diagnostics={"s": u.d_dot + u.d, "omega0_hat": u.omega0})
    path = replay.save_run(tmp_path / "full.rrd", c, uncontrolled=u)
    size_mb = path.stat().st_size / 1e6
    assert 5 < size_mb < 40, size_mb


def test_cli_replay_writes_a_file(tmp_path, capsys):
    parser = build_parser()
    out = tmp_path / "cli.rrd"
    args = parser.parse_args(["replay", "--duration", "2", "-o", str(out)])
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert str(out) in text and f"rerun {out}" in text and "MB" in text
    chunks, _, _ = _read(out)
    t, v = _temporal(chunks, "/plots/displacement/storey_4/uncontrolled", "Scalars:scalars")
    assert t[-1] == 2_000_000_000 and np.abs(v).max() > 0
    args = parser.parse_args(["replay", "--controller", "no-such-controller", "-o", str(out)])
    with pytest.raises(ValueError, match="unknown controller 'no-such-controller'"):
        args.func(args)


def test_cli_default_output_is_relative_to_cwd(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    parser = build_parser()
    args = parser.parse_args(["replay", "--duration", "0.5", "--series-rate", "50"])
    assert args.func(args) == 0
    assert (tmp_path / "recordings" / "dobc-tsmc_elcentro.rrd").is_file()  # the paper's controller by default


def test_cli_with_a_project_controller(tmp_path, capsys):
    from dobc_mj.control.registry import controller_names

    assert "dobc-lqr" in controller_names()
    parser = build_parser()
    out = tmp_path / "ctrl.rrd"
    args = parser.parse_args(["replay", "--controller", "dobc-lqr", "--duration", "1", "-o", str(out)])
    assert args.func(args) == 0
    chunks, _, _ = _read(out)
    assert "/plots/displacement/storey_4/uncontrolled" in chunks
    _, d_c = _temporal(chunks, "/plots/displacement/storey_4/controlled", "Scalars:scalars")
    _, d_u = _temporal(chunks, "/plots/displacement/storey_4/uncontrolled", "Scalars:scalars")
    assert d_c.size == d_u.size == 1001 and not np.array_equal(d_c, d_u)
    _, w_hat = _temporal(chunks, "/plots/disturbance/storey_1/omega0_hat", "Scalars:scalars")
    assert np.abs(w_hat).max() > 0  # the observer's estimate, from the controller's diagnostics


def test_gym_wrapper_records_each_episode(paper, elcentro, tmp_path):
    import gymnasium

    from dobc_mj.envs.shear_frame_v0 import run_episode

    env = gymnasium.make("dobc_mj/ShearFrame-v0", duration=2.0, disturbance=True)
    controller = _Proportional(paper.K)
    rec_env = replay.RerunRecorder(env, str(tmp_path / "ep_{episode:02d}.rrd"), controller=controller)
    out = run_episode(rec_env, controller)
    assert out["truncated"] and len(rec_env.paths) == 1
    N = out["U"].shape[0]
    chunks, bp_chunks, _ = _read(rec_env.paths[0])
    t, v = _temporal(chunks, "/plots/displacement/storey_4/controlled", "Scalars:scalars")
    np.testing.assert_array_equal(t, _ns(out["t"][:N]))
    np.testing.assert_array_equal(v, out["d"][:N, 3])
    _, U = _temporal(chunks, "/plots/force/storey_3", "Scalars:scalars")
    np.testing.assert_array_equal(U, out["U"][:, 2])
    _, s = _temporal(chunks, "/plots/sliding/storey_1", "Scalars:scalars")
    np.testing.assert_array_equal(s, out["diagnostics"]["s"][:, 0])
    assert _view_origins(bp_chunks)["/world"] == "3D"
    # the integrated ground displacement equals the simulated one (El Centro's 0.02 s is 4 control periods)
    sim = ShearFrameSim(paper)
    direct = sim.run_record(elcentro.truncated(2.0), controller=_Proportional(paper.K), control_period=5e-3,
                            exosystem=paper_exosystem())
    tg, tr = _temporal(chunks, "/world/ground", "Transform3D:translation")
    k = np.searchsorted(_ns(direct.t), tg)
    np.testing.assert_array_equal(_ns(direct.t[k]), tg)
    np.testing.assert_allclose(tr[:, 0] / replay.EXAGGERATION, direct.ground_disp[k], rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(v, direct.d[:N, 3], rtol=1e-9, atol=1e-12)
    # an episode cut short by reset, and one left open at close, are written too
    rec_env.reset()
    for _ in range(10):
        rec_env.step(np.zeros(4))
    rec_env.reset()
    rec_env.step(np.zeros(4))
    rec_env.close()
    assert [p.name for p in rec_env.paths] == ["ep_00.rrd", "ep_01.rrd", "ep_02.rrd"]
    chunks, _, _ = _read(rec_env.paths[1])
    t, _ = _temporal(chunks, "/plots/displacement/storey_4/controlled", "Scalars:scalars")
    assert t.size == 10


def test_gym_wrapper_rejects_bad_settings():
    import gymnasium

    env = gymnasium.make("dobc_mj/ShearFrame-v0", duration=0.1)
    with pytest.raises(ValueError, match="episode"):
        replay.RerunRecorder(env, "recordings/run.rrd")
    with pytest.raises(ValueError, match=r"\.rrd"):
        replay.RerunRecorder(env, "recordings/run_{episode}.txt")
    with pytest.raises(RuntimeError, match="reset"):
        replay.RerunRecorder(env, "x_{episode}.rrd").step(np.zeros(4))
