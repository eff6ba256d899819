"""Actuators: capacity, and what observer-based controllers are told was applied."""

import numpy as np
import pytest

from dobc_mj.control.observer import DisturbanceObserver
from dobc_mj.control.registry import make_controller
from dobc_mj.physics.simulation import ShearFrameSim

LIMIT = 1.5e6  # N: well below what DOBC+TSMC and DOBC+LQR ask on El Centro (they saturate)


def _twin(ctl, paper, dt):
    """A fresh observer equal to the controller's, to replay the run offline."""
    if getattr(ctl, "observer_design", None) is not None:
        return DisturbanceObserver.from_design(ctl.observer_design, dt)
    A, B = paper.state_space()
    return DisturbanceObserver(A, B, ctl.W, ctl.V, ctl.L, dt)


@pytest.mark.parametrize("name", ["dobc-tsmc", "dobc-lqr"])
def test_saturated_observer_sees_the_applied_force(paper, elcentro, name):
    ctl = make_controller(name, paper)
    sim = ShearFrameSim(paper, force_limit=LIMIT)
    res = sim.run_record(elcentro, duration=4.0, controller=ctl)
    assert not res.diverged
    request, applied = res.U_request, res.U
    assert np.max(np.abs(applied)) <= LIMIT * (1 + 1e-15)
    saturated = np.abs(request[:-1]) > LIMIT
    assert saturated.mean() > 0.05  # the test means something: the actuators clip often
    assert np.array_equal(applied[:-1][saturated], np.sign(request[:-1][saturated]) * LIMIT)
    # Replay the observer sample by sample on the recorded states and *applied* forces.
    x = np.hstack([res.d, res.d_dot])
    xi = res.diagnostics["xi_hat"]
    twin = _twin(ctl, paper, sim.control_period)
    twin.reset(x[0])
    err_applied, err_request = 0.0, 0.0
    wrong = _twin(ctl, paper, sim.control_period)
    wrong.reset(x[0])
    for k in range(1, res.t.size - 1):
        ref = twin.update(x[k], applied[k - 1])
        err_applied = max(err_applied, float(np.max(np.abs(xi[k] - twin.xi_hat)) / (1e-12 + np.max(np.abs(ref)))))
        wrong.update(x[k], request[k - 1])
        err_request = max(err_request, float(np.max(np.abs(xi[k] - wrong.xi_hat)) / (1e-12 + np.max(np.abs(ref)))))
    assert err_applied < 1e-9
    assert err_request > 1e-3  # fed with the request, the observer would have estimated something else


# ------------------------------------------------------------------------------------------ MJCF elements
import mujoco  # noqa: E402

from dobc_mj.model.devices import ActuatorSpec, SensorSpec  # noqa: E402
from dobc_mj.physics.mjcf import building_xml, paper_mjcf_path  # noqa: E402

CAP, TAU, H = 1e6, 0.02, 1e-3
STEP = np.array([5e6, -5e6, 2e5, 0.0])  # N: two requests beyond the capacity, one within, one zero


def _step_response(paper, devices, integrator, steps=120):
    """(actuator force at every step start t_j, activation) for a constant command from t = 0."""
    m = mujoco.MjModel.from_xml_string(building_xml(paper, integrator=integrator, devices=devices))
    d = mujoco.MjData(m)
    ids = [m.actuator(f"u_{i + 1}").id for i in range(4)]
    F = np.zeros((steps, 4))
    for j in range(steps):
        d.ctrl[ids] = STEP
        mujoco.mj_forward(m, d)
        F[j] = d.actuator_force[ids]
        mujoco.mj_step(m, d)
    return F


def test_defaults_give_the_paper_file(paper):
    assert building_xml(paper, devices=ActuatorSpec()) == paper_mjcf_path().read_text()
    assert building_xml(paper, devices=None, sensors=None) == paper_mjcf_path().read_text()


def test_delayed_lagged_saturated_step_matches_the_closed_form(paper):
    """Euler (semi-implicit) + filterexact: f(t) = clip(c) (1 − e^{−(t−D)/τ}) for t ≥ D, exactly."""
    D = 0.005
    F = _step_response(paper, ActuatorSpec(capacity=CAP, time_constant=TAU, delay=D), "Euler")
    t = np.arange(F.shape[0]) * H
    target = np.clip(STEP, -CAP, CAP)
    ref = np.where(t[:, None] >= D - 1e-12, 1 - np.exp(-(t[:, None] - D) / TAU), 0.0) * target
    assert np.max(np.abs(F - ref)) <= 1e-9 * CAP
    assert np.all(F[: round(D / H)] == 0) and np.max(np.abs(F)) <= CAP


def test_rk4_lag_and_delay_closed_forms(paper):
    """RK4: the lag follows RK4's own amplification r of the filter (→ e^{−h/τ} to (h/τ)⁵/120) and a delayed
    motor applies exactly the command of D/h steps before."""
    x = H / TAU
    r = 1 - x + x**2 / 2 - x**3 / 6 + x**4 / 24
    F = _step_response(paper, ActuatorSpec(capacity=CAP, time_constant=TAU), "RK4")
    j = np.arange(F.shape[0])[:, None]
    target = np.clip(STEP, -CAP, CAP)
    assert np.max(np.abs(F - (1 - r**j) * target)) <= 1e-9 * CAP
    assert np.max(np.abs(F - (1 - np.exp(-j * x)) * target)) <= 1e-7 * CAP  # the continuous lag, to RK4's error
    D = 0.007
    F = _step_response(paper, ActuatorSpec(capacity=CAP, delay=D), "RK4")
    k = round(D / H)
    assert np.all(F[:k] == 0) and np.all(F[k:] == target)


def test_interstorey_devices_realise_the_storey_forces(paper, elcentro):
    """Unlimited inter-storey devices deliver the commanded net storey forces: the same response as the
    ground-reacting ones; with a capacity, every device force stays within it."""
    from dobc_mj.control.registry import make_controller

    ground = ShearFrameSim(paper).run_record(elcentro, duration=2.0, controller=make_controller("lqr", paper))
    inter = ShearFrameSim(paper, devices=ActuatorSpec(placement="interstorey")).run_record(
        elcentro, duration=2.0, controller=make_controller("lqr", paper))
    assert np.allclose(inter.d, ground.d, rtol=0, atol=1e-9 * np.max(np.abs(ground.d)))
    assert np.allclose(inter.U, ground.U, rtol=0, atol=1e-6 * np.max(np.abs(ground.U)))
    cap = 0.5 * np.max(np.abs(np.triu(np.ones((4, 4))) @ ground.U.T))
    lim = ShearFrameSim(paper, devices=ActuatorSpec(placement="interstorey", capacity=cap)).run_record(
        elcentro, duration=2.0, controller=make_controller("lqr", paper))
    f = lim.U @ np.triu(np.ones((4, 4))).T  # device forces from the delivered storey forces
    assert np.max(np.abs(f)) <= cap * (1 + 1e-12) and np.max(np.abs(f)) >= cap * (1 - 1e-12)


def test_amd_element(paper):
    dev = ActuatorSpec(placement="amd", amd_mass_ratio=0.02, amd_frequency=1.0, amd_damping_ratio=0.05, stroke=0.5)
    m = mujoco.MjModel.from_xml_string(building_xml(paper, devices=dev))
    d = mujoco.MjData(m)
    mass = 0.02 * np.sum(np.diag(paper.M))
    assert m.body("amd").mass[0] == pytest.approx(mass)
    assert m.jnt_stiffness[m.joint("amd_joint").id] == pytest.approx(mass * (2 * np.pi) ** 2)
    # A force f on the AMD pushes the roof back with −f (the reaction): qfrc on x_4 is −f.
    d.ctrl[m.actuator("u_amd").id] = 1e5
    mujoco.mj_forward(m, d)
    assert d.qfrc_actuator[m.jnt_dofadr[m.joint("amd_joint").id]] == pytest.approx(1e5)
    assert d.actuator_force[m.actuator("u_amd").id] == pytest.approx(1e5)


@pytest.mark.parametrize("kwargs, field", [
    ({"capacity": -1.0}, "capacity"),
    ({"placement": "roof"}, "placement"),
    ({"placement": "amd", "amd_mass_ratio": 0.0}, "amd_mass_ratio"),
    ({"time_constant": float("nan")}, "time_constant"),
    ({"stroke": 0.1}, "stroke"),
])  # fmt: skip
def test_bad_device_specs_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        ActuatorSpec(**kwargs)


def test_delay_must_be_a_multiple_of_the_step(paper):
    with pytest.raises(ValueError, match=r"ActuatorSpec.delay = 0.0015 s must be a whole multiple"):
        ShearFrameSim(paper, devices=ActuatorSpec(delay=0.0015))
    with pytest.raises(ValueError, match=r"SensorSpec.interval"):
        ShearFrameSim(paper, sensors=SensorSpec(interval=0.0025))
    with pytest.raises(ValueError, match="SensorSpec.noise_disp"):
        SensorSpec(noise_disp=-1e-3)
