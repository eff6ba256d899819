"""The active mass damper: MuJoCo's AMD episode against the exact solution of the augmented linear model."""

import mujoco
import numpy as np
import pytest

from oracle import exact_step

from dobc_mj.control.registry import make_controller
from dobc_mj.model.devices import ActuatorSpec
from dobc_mj.model.disturbance import paper_exosystem
from dobc_mj.model.structure import Structure
from dobc_mj.physics.simulation import ShearFrameSim
from dobc_mj.physics.validate import relative_rms_error

AMD = ActuatorSpec(placement="amd", amd_mass_ratio=0.02, amd_frequency=0.9, amd_damping_ratio=0.07)


def _augmented(paper, dev):
    """Building + AMD written out here (q = [d; x_a], x_a relative to the roof), independent of the product's."""
    n = paper.n
    m_a = dev.amd_mass_ratio * np.trace(paper.M)
    w = 2 * np.pi * dev.amd_frequency
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = paper.M
    M[n - 1 :, n - 1 :] += m_a  # the AMD moves with the roof: its absolute acceleration is ẍg + d̈_n + ẍ_a
    C = np.zeros_like(M)
    C[:n, :n] = paper.C
    C[n, n] = 2 * dev.amd_damping_ratio * m_a * w
    K = np.zeros_like(M)
    K[:n, :n] = paper.K
    K[n, n] = m_a * w * w
    return Structure(M, C, K, B_omega=M @ np.append(np.ones(n), 0.0), heights=np.append(paper.heights, 1.0))


def test_mujoco_mass_matrix_is_the_augmented_model(paper):
    sim = ShearFrameSim(paper, devices=AMD)
    aug = _augmented(paper, AMD)
    m, d = sim.model, sim.data
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    dofs = np.append(sim.layout.vadr, sim.layout.amd_vadr)
    np.testing.assert_allclose(full[np.ix_(dofs, dofs)], aug.M, rtol=1e-12, atol=1e-6)
    product = AMD.augmented(paper)
    for X in ("M", "C", "K", "B_omega"):
        np.testing.assert_allclose(getattr(product, X), getattr(aug, X), rtol=1e-12, atol=1e-9)


def test_amd_lqr_episode_equals_the_exact_reference(paper, elcentro):
    """lqr-amd in MuJoCo (RK4, 1 ms, control every 5 ms, ω0 on) vs the matrix-exponential solution of the
    augmented model with the same controller, the same zero-order hold and the same record."""
    h, sub, n = 1e-3, 5, paper.n
    exo = paper_exosystem()
    sim = ShearFrameSim(paper, devices=AMD)
    _, a = sim.ground_on_grid(elcentro, 8.0)
    res = sim.run(a, controller=make_controller("lqr-amd", paper, devices=AMD), control_period=h * sub,
                  exosystem=exo)  # fmt: skip
    assert not res.diverged
    aug = _augmented(paper, AMD)
    V = np.vstack([exo.V, np.zeros((1, exo.V.shape[1]))])  # ω0 acts on the storeys only
    Phi, GU, G0, G1 = exact_step(aug, h, exo.W, V)
    ctl = make_controller("lqr-amd", paper, devices=AMD)
    ctl.reset(h * sub)
    z = np.concatenate([np.zeros(2 * (n + 1)), exo.xi0])
    nctrl = (a.size - 1) // sub
    Z, F = np.zeros((nctrl + 1, z.size)), np.zeros(nctrl)
    u = np.zeros(n + 1)
    for p in range(nctrl * sub):
        if p % sub == 0:
            k = p // sub
            Z[k] = z
            ctl.measure({"amd_disp": z[n : n + 1], "amd_vel": z[2 * n + 1 : 2 * n + 2]})
            F[k] = u[n] = ctl(k * h * sub, z[:n], z[n + 1 : 2 * n + 1])[0]
        z = Phi @ z + GU @ u + G0 * (-a[p]) + G1 * (-a[p + 1])
    Z[nctrl] = z
    err_d = relative_rms_error(res.d, Z[:, :n])
    err_stroke = relative_rms_error(res.device_stroke, Z[:, n : n + 1])
    err_f = np.max(np.abs(res.device_force[:-1, 0] - F)) / np.max(np.abs(F))
    # Measured: d 1.8e-8 … 2.8e-8 and stroke 2.1e-8 relative RMS, force 3.1e-8 and AMD velocity 1.5e-8 of
    # their peaks (RK4's and the mid-step ω0's errors); the bounds leave a 10× regression margin.
    assert np.all(err_d <= 3e-7), err_d
    assert err_stroke.max() <= 3e-7, err_stroke
    assert err_f <= 3e-7, err_f
    np.testing.assert_allclose(res.device_velocity[:, 0], Z[:, 2 * n + 1], rtol=0,
                               atol=2e-7 * np.max(np.abs(Z[:, 2 * n + 1])))  # fmt: skip
    # the roof takes −f, the other storeys nothing
    np.testing.assert_array_equal(res.U[:, -1], -res.device_force[:, 0])
    assert np.all(res.U[:, :-1] == 0)


def test_lqr_amd_reduces_the_response_within_its_capacity(paper, elcentro):
    cap = 2.0e6
    dev = ActuatorSpec(placement="amd", capacity=cap)
    sim = ShearFrameSim(paper, devices=dev)
    motion = elcentro.truncated(10.0)
    unc = sim.run_record(motion, control_period=5e-3)
    res = sim.run_record(motion, controller=make_controller("lqr-amd", paper, devices=dev), control_period=5e-3)
    assert not res.diverged
    ratio = np.max(np.abs(res.drift_ratio)) / np.max(np.abs(unc.drift_ratio))
    assert ratio < 0.8, ratio
    assert np.max(np.abs(res.device_force)) <= cap * (1 + 1e-12)
    assert np.max(np.abs(res.device_stroke)) < 1.0  # m
    assert np.max(np.abs(res.U_request[:-1, -1])) > cap  # it asks for more than the capacity: the clip is tested


def test_storey_force_controllers_run_through_the_documented_mapping(paper, elcentro):
    sim = ShearFrameSim(paper, devices=ActuatorSpec(placement="amd"))
    res = sim.run_record(elcentro.truncated(2.0), controller=make_controller("lqr", paper), control_period=5e-3)
    # the AMD is asked for f = −U_n (ActuatorSpec.command_map); the roof receives U_n, the others nothing
    np.testing.assert_allclose(res.device_force[:-1, 0], -res.U_request[:-1, -1], rtol=1e-12)
    np.testing.assert_allclose(res.U[:, -1], -res.device_force[:, 0], rtol=1e-12)
    assert np.all(res.U[:, :-1] == 0) and np.max(np.abs(res.U)) > 0


def test_lqr_amd_needs_an_amd(paper, elcentro):
    with pytest.raises(ValueError, match="no active mass damper"):
        ShearFrameSim(paper).run_record(elcentro.truncated(0.5), controller=make_controller("lqr-amd", paper))
    with pytest.raises(ValueError, match="placement must be 'amd'"):
        from dobc_mj.control.baselines import AMDLQRController

        AMDLQRController(paper, ActuatorSpec(placement="interstorey"))
    with pytest.raises(ValueError, match="amd_mass_ratio"):
        ActuatorSpec(placement="amd", amd_mass_ratio=-0.01)


def test_compare_keeps_amd_controllers_to_amd_devices():
    from dobc_mj.control.registry import required_placement
    from dobc_mj.evaluation.compare import run_suite

    assert required_placement("lqr-amd") == "amd" and required_placement("lqr") is None
    with pytest.raises(ValueError, match="placement 'amd'.*--devices amd"):
        run_suite(["lqr", "lqr-amd"], ["elcentro"], duration=1.0, workers=1, progress=False)
    rows = run_suite(["lqr-amd"], ["elcentro"], perturbations=["nominal"], duration=2.0, tail=0.0, workers=1,
                     progress=False, devices=ActuatorSpec(placement="amd", capacity=3e6), force_ratio=None)  # fmt: skip
    assert [r["status"] for r in rows] == ["ok"] and 0 < rows[0]["J1"] < 1
    assert rows[0]["peak_force"] <= 3e6 * (1 + 1e-12)
