"""Fast paths (dobc_mj.physics.kernels): the batched sweep equals the per-episode runs, and the compiled kernels compute
what the Python paths compute (physics bitwise, controls to round-off), divergences included."""

import gymnasium
import numpy as np
import pytest

import dobc_mj.envs  # noqa: F401  (registers the env ids)
from dobc_mj.control.tsmc import BatchTSMC
from dobc_mj.physics import kernels as fast
from dobc_mj.physics.batch import run_batch
from dobc_mj.control.registry import make_controller
from dobc_mj.model.disturbance import paper_exosystem
from dobc_mj.physics.simulation import ShearFrameSim
from dobc_mj.control.tsmc import TSMCController
from dobc_mj.envs.shear_frame_v0 import run_episode

needs_jit = pytest.mark.skipif(not fast.available(), reason="compiled kernels not available (numba missing)")


def rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.fixture(scope="module")
def ground(paper, elcentro):
    return ShearFrameSim(paper).ground_on_grid(elcentro.truncated(2.5))[1]


def python_sim(structure, **kw):
    return ShearFrameSim(structure, compiled=False, **kw)  # the plain-Python step, the controller called each period


# ---------------------------------------------------------------------------------------------- batch
@pytest.mark.parametrize("control_period", [None, 0.005])
def test_batch_equals_the_per_episode_runs(paper, ground, control_period):
    """Perturbed plants stepped together in mujoco.batch with the vectorised DOBC+TSMC: each row is its own
    ShearFrameSim.run to 1e-9 (one of them diverges and is stopped at the same step)."""
    exo = paper_exosystem()
    factors = [0.0, 0.15, 0.3, -0.3]  # MCK × (1 + f); −30 % makes DOBC+TSMC blow up after ~1.8 s
    plants = [paper.perturbed(f) for f in factors]
    res = run_batch(plants, ground, make_controller("dobc-tsmc", paper), exosystem=exo,
                         control_period=control_period, nthread=2)  # fmt: skip
    assert res.diverged.tolist() == [False, False, False, True]
    for i, p in enumerate(plants):
        r = ShearFrameSim(p).run(ground, controller=make_controller("dobc-tsmc", paper), exosystem=exo,
                                 control_period=control_period)  # fmt: skip
        N = r.t.size
        assert r.diverged == res.diverged[i]
        np.testing.assert_array_equal(res.t[:N], r.t)
        last = N if r.diverged else N - 1  # U, accelerations and ω̂0 rows exist up to t_{N-1}
        for got, want, what in (
            (res.d[i, :N], r.d, "d"),
            (res.d_dot[i, :N], r.d_dot, "d_dot"),
            (res.U[i, :last], r.diagnostics["U"][:last], "U"),
            (res.U_applied[i, :last], r.U[:last], "U applied"),
            (res.acc_abs[i, :last], r.acc_abs[:last], "acc_abs"),
            (res.omega0_hat[i, :last], r.diagnostics["omega0_hat"][:last], "omega0_hat"),
        ):
            assert rel(got, want) <= 1e-9, (factors[i], what, rel(got, want))
    assert np.max(np.abs(res.d[0])) > 1e-3  # a real response was compared


def test_batch_law_rows_equal_the_scalar_controller(paper, rng):
    """BatchTSMC over (nsim, n) equals TSMCController.__call__ row by row, observer included (3 calls)."""
    nsim = 5
    proto = make_controller("dobc-tsmc", paper)
    proto.reset(1e-3)
    law = BatchTSMC(proto, nsim)
    scalars = [make_controller("dobc-tsmc", paper) for _ in range(nsim)]
    for c in scalars:
        c.reset(1e-3)
    for _ in range(3):
        d = rng.normal(0, 0.02, (nsim, 4))
        v = rng.normal(0, 0.2, (nsim, 4))
        U = law(d, v)
        for i, c in enumerate(scalars):
            Ui = c(0.0, d[i], v[i])
            np.testing.assert_allclose(U[i], Ui, rtol=1e-12, atol=1e-9 * np.max(np.abs(Ui)))
            np.testing.assert_allclose(law.omega0_hat[i], c.diagnostics()["omega0_hat"], rtol=1e-9, atol=1e-6)


def test_batch_rejects_bad_input(paper, ground):
    ctrl = make_controller("dobc-tsmc", paper)
    with pytest.raises(ValueError, match="at least one plant"):
        run_batch([], ground, ctrl)
    from dobc_mj.model.structure import shear_building

    with pytest.raises(ValueError, match="4 storeys"):
        run_batch([paper, shear_building([1e6] * 3, [1e9] * 3, [1e6] * 3)], ground, ctrl)
    with pytest.raises(ValueError, match="reset"):
        BatchTSMC(make_controller("dobc-tsmc", paper), 2)


# ---------------------------------------------------------------------------------------------- kernels
@needs_jit
def test_numpy_pairwise_sum_is_reproduced_bitwise(rng):
    for n in [0, 1, 3, 7, 8, 9, 15, 16, 127, 128, 129, 255, 256, 257, 1000, 4099]:
        x = rng.standard_normal(n) * 10.0 ** rng.uniform(-8, 8, n)
        assert fast.np_sum(x) == np.sum(x), n


@needs_jit
@pytest.mark.parametrize("name", ["dobc-tsmc", "tsmc", "lqr", "hinf", "dobc-lqr"])
@pytest.mark.parametrize("control_period", [None, 0.005])
def test_compiled_closed_loop_equals_the_python_loop(paper, ground, name, control_period):
    exo = paper_exosystem()
    kw = {"controller": None, "exosystem": exo, "control_period": control_period}
    sim_c = ShearFrameSim(paper)
    r_c = sim_c.run(ground, **(kw | {"controller": make_controller(name, paper)}))
    assert sim_c.kernel.compiled and r_c.compiled_periods == r_c.t.size - 1  # the compiled path ran every period
    r_p = python_sim(paper).run(ground, **(kw | {"controller": make_controller(name, paper)}))
    assert r_c.divergence is None and r_p.divergence is None and r_p.compiled_periods == 0
    for key in ("d", "d_dot", "acc_abs", "drift", "U", "omega0", "ground_acc", "ground_disp", "base_shear"):
        assert rel(getattr(r_c, key), getattr(r_p, key)) <= 1e-12, key
    assert list(r_c.diagnostics) == list(r_p.diagnostics)
    for key, val in r_p.diagnostics.items():
        scale = max(np.max(np.abs(val)), np.max(np.abs(r_p.U)) * 1e-6)  # ω̂0 is tiny without ω1's excitation
        assert np.max(np.abs(r_c.diagnostics[key] - val)) <= 1e-9 * scale, key


@needs_jit
@pytest.mark.parametrize("name", ["dobc-tsmc", "dobc-lqr", "lqr"])
def test_compiled_loop_leaves_the_controller_as_its_own_calls_would(paper, ground, name):
    """After the run, the next call and diagnostics() are those of the Python loop's controller."""
    exo = paper_exosystem()
    c_c, c_p = make_controller(name, paper), make_controller(name, paper)
    ShearFrameSim(paper).run(ground, controller=c_c, exosystem=exo, progress=True)  # chunked kernel calls
    python_sim(paper).run(ground, controller=c_p, exosystem=exo)
    d, v = np.full(4, 1e-3), np.full(4, -1e-2)
    U_c, U_p = c_c(0.0, d, v), c_p(0.0, d, v)
    np.testing.assert_allclose(U_c, U_p, rtol=1e-12, atol=1e-9 * np.max(np.abs(U_p)))
    for key, val in c_p.diagnostics().items():
        np.testing.assert_allclose(c_c.diagnostics()[key], val, rtol=1e-9, atol=1e-6, err_msg=key)


@needs_jit
@pytest.mark.parametrize(("factor", "limit", "reason"), [(-0.3, None, "huge force"), (0.0, 0.004, "divergence limit")])
def test_divergence_is_handed_back_and_reported_the_same(paper, ground, factor, limit, reason):
    plant = paper.perturbed(factor)
    exo = paper_exosystem()
    r_c = ShearFrameSim(plant, divergence_limit=limit).run(ground, controller=make_controller("dobc-tsmc", paper),
                                                           exosystem=exo)  # fmt: skip
    r_p = python_sim(plant, divergence_limit=limit).run(ground, controller=make_controller("dobc-tsmc", paper),
                                                        exosystem=exo)  # fmt: skip
    assert r_c.diverged and r_p.diverged and reason in r_c.divergence.reason
    assert (r_c.divergence.time, r_c.divergence.storey, r_c.divergence.reason) == (
        r_p.divergence.time, r_p.divergence.storey, r_p.divergence.reason)
    assert r_c.t.size == r_p.t.size and rel(r_c.d, r_p.d) <= 1e-9


@needs_jit
def test_compiled_env_step_is_bitwise_the_python_step(paper):
    """Same actions (saturating ones included), same observations, rewards, infos — to the last bit."""
    kw = {"duration": 1.0, "disturbance": True, "perturbation": 0.1, "force_limit": 2e6}
    env_c = gymnasium.make("dobc_mj/ShearFrame-v0", **kw)
    env_p = gymnasium.make("dobc_mj/ShearFrame-v0", compiled=False, **kw)
    rng = np.random.default_rng(0)
    obs_c, _ = env_c.reset(seed=1)
    obs_p, _ = env_p.reset(seed=1)
    assert env_c.unwrapped.sim.kernel.compiled and not env_p.unwrapped.sim.kernel.compiled
    k = 0
    while True:
        a = rng.uniform(-1.5, 1.5, 4)
        oc, rc, tc, trc, ic = env_c.step(a)
        op, rp, tp, trp, ip = env_p.step(a)
        np.testing.assert_array_equal(oc, op)
        assert (rc, tc, trc) == (rp, tp, trp)
        assert ic.keys() == ip.keys()
        for key in ic:
            np.testing.assert_array_equal(ic[key], ip[key], err_msg=key)
        k += 1
        if tc or trc:
            break
    assert k == env_c.unwrapped.n_steps
    with pytest.raises(ValueError, match="non-finite"):
        env_c.reset()
        env_c.step([0.0, np.nan, 0.0, 0.0])


@needs_jit
def test_env_episode_with_a_controller_matches_the_python_path(paper):
    out_c = run_episode(gymnasium.make("dobc_mj/ShearFrame-v0", duration=1.0), make_controller("lqr", paper))
    env_p = gymnasium.make("dobc_mj/ShearFrame-v0", duration=1.0, compiled=False)
    out_p = run_episode(env_p, make_controller("lqr", paper))
    for key in ("d", "d_dot", "U", "reward", "acc_abs"):
        np.testing.assert_array_equal(out_c[key], out_p[key], err_msg=key)


def test_only_the_exact_tsmc_law_offers_a_compiled_and_a_batched_law(paper):
    class Custom(TSMCController):
        def __call__(self, t, d, d_dot):
            return super().__call__(t, d, d_dot) * 0.5

    def ready(c):
        c.reset(1e-3)
        return c

    for name in ("dobc-tsmc", "tsmc"):
        c = ready(make_controller(name, paper))
        assert c.compiled_law().kind == "tsmc" and isinstance(c.batched(3), BatchTSMC)
    for c in (ready(Custom(paper)),):
        assert c.compiled_law() is None and c.batched(3) is None
    assert make_controller("tsmc", paper).compiled_law() is None  # not reset: no control period yet


def test_only_the_exact_linear_laws_offer_a_compiled_law(paper):
    """LQR, H∞ and DOBC+LQR run in the "linear" kernel; a subclass that changes the law runs from Python."""
    from dobc_mj.control.baselines import DOBCLQRController, LQRController

    class Halved(LQRController):
        def __call__(self, t, d, d_dot):
            return super().__call__(t, d, d_dot) * 0.5

    class Biased(DOBCLQRController):
        def __call__(self, t, d, d_dot):
            return super().__call__(t, d, d_dot) + 1.0

    for name in ("lqr", "hinf", "dobc-lqr"):
        c = make_controller(name, paper)
        c.reset(1e-3)
        law = c.compiled_law()
        assert law.kind == "linear" and ("xi_hat" in law.rows) == (name == "dobc-lqr")
        assert c.batched(3) is None
    for c in (Halved(paper), Biased(paper)):
        c.reset(1e-3)
        assert c.compiled_law() is None
    assert make_controller("lqr", paper).compiled_law() is None  # not reset: no control period yet


@needs_jit
@pytest.mark.parametrize("name", ["dobc-tsmc", "dobc-lqr"])
@pytest.mark.parametrize("delay", [0.0, 0.002])
def test_compiled_loop_reads_the_noisy_sensors_like_the_python_loop(paper, ground, name, delay):
    """A state-feedback law fed by the d_i, v_i sensors (noise, delay): the compiled kernel reads them after a
    forward pass with the same seeded noise as ShearFrameSim.measure, so it equals the Python loop."""
    from dobc_mj.model.devices import SensorSpec

    sensors = SensorSpec(noise_disp=1e-3, noise_vel=7.5e-3, delay=delay, seed=7, state_from_sensors=True)
    exo = paper_exosystem()
    runs = []
    for compiled in (True, False):
        sim = ShearFrameSim(paper, sensors=sensors, compiled=compiled)
        runs.append(sim.run(ground, controller=make_controller(name, paper), exosystem=exo, control_period=0.002))
    r_c, r_p = runs
    assert r_c.compiled_periods == r_c.t.size - 1 and r_p.compiled_periods == 0
    for key in ("d", "d_dot", "acc_abs", "U"):
        assert rel(getattr(r_c, key), getattr(r_p, key)) <= 1e-12, key
    for key in ("d", "v"):
        # the same noise: equal up to the states' round-off (a noise draw out of step would differ by ~1e-3)
        np.testing.assert_allclose(r_c.measurements[key], r_p.measurements[key], rtol=0, atol=1e-12)
    assert np.std(r_c.measurements["d"][:, 0] - r_c.d[:, 0]) > 5e-4  # the law really read noisy sensors
    for key, val in r_p.diagnostics.items():
        assert np.max(np.abs(r_c.diagnostics[key] - val)) <= 1e-9 * max(np.max(np.abs(val)), 1.0), key


@needs_jit
def test_a_noisy_compiled_run_that_stops_hands_the_noise_stream_back_in_step(paper, ground):
    """The kernel stops where the divergence rule must look; the Python loop goes on with the generator
    where it would have been, so the divergence and every reading before it are the Python loop's."""
    from dobc_mj.model.devices import SensorSpec

    sensors = SensorSpec(noise_disp=1e-3, noise_vel=7.5e-3, seed=3, state_from_sensors=True)
    plant = paper.perturbed(-0.3)  # DOBC+TSMC diverges after ~1.8 s
    runs = [ShearFrameSim(plant, sensors=sensors, compiled=c).run(ground, controller=make_controller("dobc-tsmc", paper),
                                                                  exosystem=paper_exosystem()) for c in (True, False)]  # fmt: skip
    r_c, r_p = runs
    assert r_c.divergence is not None and r_c.divergence.time == r_p.divergence.time
    assert 0 < r_c.compiled_periods <= r_c.t.size  # the kernel ran until the rule had to look
    for key in ("d", "v"):
        np.testing.assert_allclose(r_c.measurements[key], r_p.measurements[key], rtol=0, atol=1e-9)


@pytest.mark.parametrize("control_period", [None, 0.005])
@pytest.mark.parametrize("devices", [None, "amd"])
def test_uncontrolled_rollout_equals_the_period_loop(paper, ground, control_period, devices):
    """Uncontrolled episodes are stepped in C by mujoco.rollout at any control period; their rows are the
    ones the period loop (a zero-force controller called every period) records."""
    from dobc_mj.control.base import Uncontrolled
    from dobc_mj.model.devices import ActuatorSpec

    spec = None if devices is None else ActuatorSpec(placement="amd", capacity=1e6, amd_frequency=0.8)
    kw = {"exosystem": paper_exosystem(), "control_period": control_period}
    r_roll = ShearFrameSim(paper, devices=spec).run(ground, **kw)
    r_loop = ShearFrameSim(paper, devices=spec).run(ground, controller=Uncontrolled(paper.n), **kw)
    assert r_roll.t.size == r_loop.t.size and r_roll.divergence is None and r_loop.divergence is None
    for key in ("t", "d", "d_dot", "acc_abs", "drift", "U", "omega0", "ground_acc", "ground_disp", "ground_vel",
                "base_shear", "device_force", "device_stroke"):
        a, b = np.asarray(getattr(r_roll, key)), np.asarray(getattr(r_loop, key))
        assert a.shape == b.shape, key
        assert np.max(np.abs(a - b), initial=0.0) <= 1e-12 * max(np.max(np.abs(b), initial=0.0), 1e-30), key


def test_uncontrolled_rollout_reports_a_divergence_at_the_period_the_loop_does(paper, ground):
    from dobc_mj.control.base import Uncontrolled

    kw = {"control_period": 0.005}
    r_roll = ShearFrameSim(paper, divergence_limit=0.004).run(ground, **kw)
    r_loop = ShearFrameSim(paper, divergence_limit=0.004).run(ground, controller=Uncontrolled(paper.n), **kw)
    assert r_roll.divergence is not None and r_roll.divergence == r_loop.divergence
    assert r_roll.t.size == r_loop.t.size
    np.testing.assert_allclose(r_roll.d, r_loop.d, rtol=0, atol=1e-12 * np.max(np.abs(r_loop.d)))


@needs_jit
@pytest.mark.parametrize("sensors", [None, {"noise_acc": 0.05, "delay": 0.002, "seed": 5}])
def test_compiled_lqg_reads_its_accelerometers_like_the_python_loop(paper, ground, sensors):
    """LQG (Kalman filter on the floor accelerometers) in its compiled kernel equals the Python loop that
    calls measure() and the controller every period, with noisy, delayed accelerometers too."""
    from dobc_mj.model.devices import SensorSpec

    spec = None if sensors is None else SensorSpec(**sensors)
    runs = []
    for compiled in (True, False):
        sim = ShearFrameSim(paper, sensors=spec, compiled=compiled)
        runs.append(sim.run(ground, controller=make_controller("lqg", paper), exosystem=paper_exosystem(),
                            control_period=0.005))  # fmt: skip
    r_c, r_p = runs
    assert r_c.compiled_periods == r_c.t.size - 1 and r_p.compiled_periods == 0
    for key in ("d", "d_dot", "acc_abs", "U"):
        assert rel(getattr(r_c, key), getattr(r_p, key)) <= 1e-11, key
    np.testing.assert_allclose(r_c.measurements["acc_abs"], r_p.measurements["acc_abs"], rtol=0,
                               atol=1e-11 * np.max(np.abs(r_p.measurements["acc_abs"])))  # fmt: skip
    for key, val in r_p.diagnostics.items():
        assert np.max(np.abs(r_c.diagnostics[key] - val)) <= 1e-9 * max(np.max(np.abs(val)), 1e-12), key
    assert np.max(np.abs(r_c.U)) > 1e3  # the filter drove real forces


def _policies():
    from dobc_mj.control.policy import PolicyController, load_policy, shipped_policy_path
    from dobc_mj.model.structure import paper_building

    rng = np.random.default_rng(11)
    sizes = [8, 16, 8, 4]
    W = [rng.normal(0, 0.5, (a, b)) for a, b in zip(sizes[:-1], sizes[1:])]
    b = [rng.normal(0, 0.1, s) for s in sizes[1:]]
    F = 0.2 * np.diag(paper_building().M) * 9.80665
    scale = np.r_[0.015, 0.03, 0.045, 0.06, 0.11, 0.22, 0.33, 0.45]
    relu = PolicyController(W, b, activation="relu", squash="tanh", obs_scale=scale, force_limit=F,
                            obs_mean=rng.normal(0, 0.1, 8), obs_var=rng.uniform(0.5, 2, 8), obs_clip=3.0)  # fmt: skip
    return {"relu-tanh": relu, "shipped ppo": load_policy(shipped_policy_path("ppo"))}


@needs_jit
@pytest.mark.parametrize("which", ["relu-tanh", "shipped ppo"])
@pytest.mark.parametrize("noisy", [False, True])
def test_compiled_policy_equals_the_python_loop(paper, ground, which, noisy):
    """An exported MLP policy in the compiled kernel: the same episode as its numpy forward pass called each
    period (to round-off: BLAS sums the matrix products in its own order), its action rows included."""
    from dobc_mj.model.devices import SensorSpec

    sensors = SensorSpec(noise_disp=1e-3, noise_vel=7.5e-3, seed=5, state_from_sensors=True) if noisy else None
    policy = _policies()[which]
    runs, last = [], []
    for compiled in (True, False):
        sim = ShearFrameSim(paper, compiled=compiled, force_limit=policy.force_limit, sensors=sensors)
        runs.append(sim.run(ground, controller=policy, exosystem=paper_exosystem(), control_period=0.005))
        last.append(policy.diagnostics()["action"])  # the controller left as its own last call leaves it
    r_c, r_p = runs
    np.testing.assert_allclose(last[0], last[1], rtol=0, atol=1e-12)
    assert r_c.compiled_periods == r_c.t.size - 1 and r_p.compiled_periods == 0
    assert r_c.divergence is None and r_p.divergence is None
    for key in ("d", "d_dot", "acc_abs", "U", "U_request"):
        assert rel(getattr(r_c, key), getattr(r_p, key)) <= 1e-12, key
    assert list(r_c.diagnostics) == list(r_p.diagnostics) == ["action"]
    assert np.max(np.abs(r_c.diagnostics["action"] - r_p.diagnostics["action"])) <= 1e-12
    assert np.max(np.abs(r_p.U)) > 1e5  # the policy really pushes (N)


def test_only_a_state_policy_offers_a_compiled_law():
    from dobc_mj.control.policy import PolicyController

    p = _policies()["relu-tanh"]
    assert p.compiled_law().kind == "mlp"
    arrays = p.arrays()
    wide = PolicyController([np.zeros((9, 4))], [np.zeros(4)], force_limit=p.force_limit,
                            channels=[*p.channels, "ground_acc"])  # fmt: skip
    assert wide.compiled_law() is None and arrays["format"]

    class Shifted(PolicyController):
        def __call__(self, t, d, d_dot):
            return super().__call__(t, d, d_dot) + 1.0

    assert Shifted([np.zeros((8, 4))], [np.zeros(4)], force_limit=p.force_limit).compiled_law() is None


@needs_jit
def test_a_policy_asking_for_a_huge_force_is_stopped_and_reported_the_same(paper, ground):
    from dobc_mj.control.policy import PolicyController

    push = PolicyController([np.zeros((8, 4))], [np.full(4, 5.0)], squash="clip", force_limit=np.full(4, 1e15))
    runs = [ShearFrameSim(paper, compiled=c).run(ground, controller=push, control_period=0.005) for c in (True, False)]
    r_c, r_p = runs
    assert r_c.diverged and r_p.diverged and "huge force" in r_c.divergence.reason
    assert (r_c.divergence.time, r_c.divergence.reason) == (r_p.divergence.time, r_p.divergence.reason)
    assert r_c.t.size == r_p.t.size and r_c.compiled_periods == 0  # the kernel handed period 0 back at once
