"""TSMC of Theorem 2 (dobc_mj.control.tsmc) against closed-form behaviour."""

from __future__ import annotations

import math

import numpy as np
import pytest
from oracle import exact_step
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from dobc_mj.model.disturbance import paper_exosystem
from dobc_mj.model.structure import Structure, paper_building
from dobc_mj.control.tsmc import (
    TSMCController,
    TSMCGains,
    delta_bounds,
    entry_time,
    in_region,
    omega1_norm,
    region_bounds,
    settling_time_bound,
    sig,
    sliding_variable,
    tsmc_control,
)

N_ST = 4
GAINS = TSMCGains()
#: γ ≠ 1.5 per storey: with the paper's γ = 1.5 the exponents 2 − γ and γ − 1 coincide.
GAINS_MIXED = TSMCGains(gamma=[1.2, 1.4, 1.7, 1.9], rho=0.3)


def _expected_d_ddot(d, v, g: TSMCGains):
    """Closed-loop d̈ on the nominal model without disturbance, element by element with math."""
    out = []
    for i in range(len(d)):
        b, gm, k1, k2, r = g.beta[i], g.gamma[i], g.K1[i], g.K2[i], g.rho
        s = d[i] + b * math.copysign(abs(v[i]) ** gm, v[i])
        sg_v = math.copysign(abs(v[i]) ** (2 - gm), v[i]) if v[i] != 0 else 0.0
        sg_s = math.copysign(abs(s) ** r, s) if s != 0 else 0.0
        out.append(-sg_v / (b * gm) - k1 * s - k2 * sg_s)
    return np.array(out)


# ---------------------------------------------------------------------------------------- sig, gains
def test_sig_matches_definition_5():
    x = np.array([-2.0, -0.25, 0.0, 0.25, 2.0])
    assert np.allclose(sig(x, 1.5), [-(2**1.5), -(0.25**1.5), 0.0, 0.25**1.5, 2**1.5], rtol=1e-15)
    assert np.allclose(sig(x, 0.5), -sig(-x, 0.5))
    g = np.array([1.2, 1.4, 1.6, 1.8, 1.9])
    assert np.allclose(sig(x, g), [math.copysign(abs(a) ** e, a) if a else 0.0 for a, e in zip(x, g)])
    assert sig(0.0, 0.3) == 0.0


def test_gains_defaults_are_the_papers():
    g = TSMCGains()
    assert np.array_equal(g.beta, [2, 3, 2.5, 2])
    assert np.array_equal(g.K1, [4, 3, 4, 5])
    assert np.array_equal(g.K2, [3, 5, 3, 6])
    assert np.array_equal(g.gamma, [1.5] * 4) and g.rho == 0.5 and g.n == 4
    with pytest.raises(ValueError):
        g.beta[0] = 1.0  # read-only
    assert np.array_equal(TSMCGains(beta=np.diag([2.0, 3.0, 2.5, 2.0])).beta, g.beta)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"beta": [2, 0, 2.5, 2]}, "beta"),
        ({"beta": [2, 3, -1, 2]}, "beta"),
        ({"K1": [4, 3, 0, 5]}, "K1"),
        ({"K2": [3, 5, 3, -6]}, "K2"),
        ({"gamma": 1.0}, "gamma"),
        ({"gamma": 2.0}, "gamma"),
        ({"gamma": [1.5, 1.5, 2.5, 1.5]}, "gamma"),
        ({"rho": 0.0}, "rho"),
        ({"rho": 1.0}, "rho"),
        ({"K1": [4, 3, 4]}, "K1"),
        ({"gamma": [1.5, 1.5]}, "gamma"),
        ({"K2": [[3, 1], [0, 5]]}, "K2"),
        ({"beta": [2, np.nan, 2.5, 2]}, "beta"),
    ],
)
def test_bad_gains_raise_naming_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        TSMCGains(**kwargs)


def test_gains_must_match_the_structure(paper):
    g3 = TSMCGains(beta=[1, 1, 1], K1=[1, 1, 1], K2=[1, 1, 1])
    with pytest.raises(ValueError, match="3 storeys"):
        tsmc_control(np.zeros(4), np.zeros(4), None, paper, g3)
    with pytest.raises(ValueError, match="3 storeys"):
        TSMCController(paper, g3)
    with pytest.raises(ValueError, match="d_dot"):
        tsmc_control(np.zeros(4), np.zeros(3), None, paper, GAINS)


# ---------------------------------------------------------------------------------------- the law (14)
@pytest.mark.parametrize("g", [GAINS, GAINS_MIXED], ids=["paper gains", "mixed gamma"])
def test_U0_cancels_stiffness_and_damping(paper, rng, g):
    for _ in range(20):
        d = rng.normal(scale=0.05, size=N_ST)
        v = rng.normal(scale=0.2, size=N_ST)
        v[rng.integers(N_ST)] = 0.0
        w = rng.normal(scale=5e4, size=N_ST)
        out = tsmc_control(d, v, w, paper, g)
        tail = [-math.copysign(abs(x) ** (2 - e), x) / (b * e) if x else 0.0 for x, b, e in zip(v, g.beta, g.gamma)]
        assert np.allclose(out.U0 - paper.C @ v - paper.K @ d, paper.M @ tail, rtol=1e-12, atol=1e-6)
        assert np.array_equal(out.U1, -w)
        assert np.allclose(out.U, out.U0 + out.U1 + out.U2, rtol=0, atol=1e-6)
        # On the nominal model with ω0 = ω̂0 the closed loop is d̈ = −β⁻¹γ⁻¹sig(ḋ)^(2−γ) − K1 s − K2 sig(s)^ρ.
        ddot = np.linalg.solve(paper.M, out.U + w - paper.C @ v - paper.K @ d)
        assert np.allclose(ddot, _expected_d_ddot(d, v, g), rtol=1e-7, atol=1e-9)


def test_nominal_matrices_are_used_not_diagonal_only(rng):
    # A non-diagonal M exercises the matvec path of the controller.
    base = paper_building()
    M = base.M.copy()
    M[0, 1] = M[1, 0] = 3e5
    S = Structure(M, base.C, base.K)
    ctl = TSMCController(S)
    ctl.reset(1e-3)
    d, v = rng.normal(scale=0.05, size=4), rng.normal(scale=0.2, size=4)
    out = tsmc_control(d, v, None, S)
    assert np.allclose(ctl(0.0, d, v), out.U, rtol=1e-13, atol=1e-6)
    assert np.allclose(out.U2, -M @ (GAINS.K1 * out.s + GAINS.K2 * sig(out.s, 0.5)), rtol=1e-13)


def test_batched_law_equals_row_by_row(paper, rng):
    D = rng.normal(scale=0.05, size=(7, 4))
    Vd = rng.normal(scale=0.2, size=(7, 4))
    Wh = rng.normal(scale=1e4, size=(7, 4))
    batch = tsmc_control(D, Vd, Wh, paper)
    for k in range(7):
        row = tsmc_control(D[k], Vd[k], Wh[k], paper)
        for a, b in zip(batch, row):
            assert np.allclose(a[k], b, rtol=1e-14, atol=0)
    assert np.allclose(batch.s, sliding_variable(D, Vd), rtol=1e-15)


def _norm(a):
    return np.linalg.norm(a, 2)


@pytest.mark.parametrize("base_v", [np.zeros(4), np.array([0.0, 0.1, -0.2, 0.0])])
def test_U_is_continuous_across_zero_velocity(paper, base_v):
    d = np.array([0.01, -0.02, 0.0, 0.03])
    U_ref = tsmc_control(d, base_v, None, paper).U
    g = GAINS
    b, m = np.max(g.beta), _norm(paper.M)
    prev = np.inf
    for k in range(2, 13):
        eps = 10.0**-k
        # Hölder bound from (14) for a change ε in two components of ḋ (sig(·)^a is a-Hölder, constant ≤ 2):
        # C ε + M [β⁻¹γ⁻¹ 2ε^(2−γ) + K1 β ε^γ + K2 2(β ε^γ)^ρ] — it goes to 0 like √ε, no blow-up.
        inner = 2 * np.max(1 / (g.beta * g.gamma)) * eps**0.5 + np.max(g.K1) * b * eps**1.5
        inner += 2 * np.max(g.K2) * (b * eps**1.5) ** 0.5
        bound = math.sqrt(2) * (_norm(paper.C) * eps + m * inner)
        for sgn in (1.0, -1.0):
            v = base_v.copy()
            v[[0, 3]] += sgn * eps  # the components at ḋ = 0
            dU = np.linalg.norm(tsmc_control(d, v, None, paper).U - U_ref)
            assert np.isfinite(dU) and dU <= bound, (eps, dU, bound)
        assert dU < prev
        prev = dU
    assert prev < 10.0  # N, at ε = 1e-12 (U itself is ~1e7 N here)


def test_U_is_continuous_across_the_sliding_surface(paper):
    v = np.array([0.05, -0.1, 0.0, 0.2])
    d = -GAINS.beta * sig(v, GAINS.gamma)  # s = 0 exactly
    out0 = tsmc_control(d, v, None, paper)
    assert np.allclose(out0.s, 0.0, atol=1e-17)
    m = _norm(paper.M)
    prev = np.inf
    for k in range(2, 13):
        eps = 10.0**-k
        # ΔU = K Δd − M (K1 Δs + K2 Δsig(s)^ρ) with Δd = Δs = ε·1 and sig(s)^ρ at s = 0: ≲ √ε.
        bound = 2 * ((_norm(paper.K) + m * np.max(GAINS.K1)) * eps + m * np.max(GAINS.K2) * eps**0.5)
        for sgn in (1.0, -1.0):
            dU = np.linalg.norm(tsmc_control(d + sgn * eps, v, None, paper).U - out0.U)
            assert np.isfinite(dU) and dU <= bound, (eps, dU, bound)
        assert dU < prev
        prev = dU
    assert prev < 100.0


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.one_of(st.just(0.0), st.floats(-0.5, 0.5)), min_size=4, max_size=4),
    st.lists(st.one_of(st.just(0.0), st.floats(-2.0, 2.0)), min_size=4, max_size=4),
)
def test_U_is_finite_everywhere(d, v):
    out = tsmc_control(np.array(d), np.array(v), None, paper_building())
    assert all(np.all(np.isfinite(a)) for a in out)


# --------------------------------------------------------------------- closed loop in continuous time
def _closed_loop_rhs(plant: Structure, nominal: Structure, omega0, omega0_hat, gains=GAINS):
    n = plant.n
    Minv = np.linalg.inv(plant.M)

    def rhs(t, y):
        d, v = y[:n], y[n:]
        U = tsmc_control(d, v, omega0_hat(t), nominal, gains).U
        return np.concatenate((v, Minv @ (U + omega0(t) - plant.C @ v - plant.K @ d)))

    return rhs


_AMP = np.array([8.0, 2.0, 3.0, 5.0]) * 1e4  # N, the paper's V diagonal
_W0 = math.sqrt(30.0)  # rad/s, the harmonic of the paper's W


def _harmonic(t):
    return 0.3 * _AMP + _AMP * np.sin(_W0 * t + np.array([0.0, 1.0, 2.0, 3.0]))


def _zero(t):
    return np.zeros(N_ST)


_NOM = paper_building()
_CASES = {
    # name: (plant, ω0(t), ω̂0(t), lumped force f(t, d, ḋ) = ω0 − ω̂0 + model error, N)
    "no disturbance": (_NOM, _zero, _zero, lambda t, d, v: np.zeros(4)),
    "no disturbance, mixed gamma": (_NOM, _zero, _zero, lambda t, d, v: np.zeros(4), GAINS_MIXED),
    "harmonic, exact estimate": (_NOM, _harmonic, _harmonic, lambda t, d, v: np.zeros(4)),
    "harmonic, no estimate": (_NOM, _harmonic, _zero, lambda t, d, v: _harmonic(t)),
    "K and C +50 %, nominal controller": (
        _NOM.perturbed(0.5, "KC"),
        _zero,
        _zero,
        lambda t, d, v: -0.5 * (_NOM.K @ d + _NOM.C @ v),
    ),
}


@pytest.mark.parametrize("case", list(_CASES))
def test_s_dynamics_are_eq_20(case):
    """ṡ = βγ diag(|ḋ|^(γ−1)) (−K1 s − K2 sig(s)^ρ + M⁻¹ f), checked by differentiating s along the ODE."""
    plant, w0, w0_hat, lumped, *rest = _CASES[case]
    g = rest[0] if rest else GAINS
    y0 = np.r_[[0.1, -0.08, 0.12, 0.1], [0.0, 0.1, -0.3, 0.05]]
    s0 = sliding_variable(y0[:4], y0[4:], g)

    def reached(t, y):  # stop before the first storey reaches s_i = 0 (the vector field is not Lipschitz there)
        return np.min(np.abs(sliding_variable(y[:4], y[4:], g)) / np.abs(s0)) - 1e-4

    reached.terminal = True
    sol = solve_ivp(
        _closed_loop_rhs(plant, _NOM, w0, w0_hat, g), (0, 2), y0, method="RK45", rtol=1e-11, atol=1e-13,
        dense_output=True, events=reached,
    )
    assert sol.status == 1, sol.message
    t_end = sol.t_events[0][0]
    t = np.linspace(0, t_end, 400)[1:-1]
    h = 1e-6

    def s_at(tt):
        y = sol.sol(tt)
        return sliding_variable(y[:4].T, y[4:].T, g)

    s_dot_num = (s_at(t + h) - s_at(t - h)) / (2 * h)
    y = sol.sol(t)
    d, v = y[:4].T, y[4:].T
    s = s_at(t)
    f = np.array([lumped(tk, dk, vk) for tk, dk, vk in zip(t, d, v)])
    reach = -g.K1 * s - g.K2 * sig(s, g.rho) + f @ np.linalg.inv(_NOM.M).T
    s_dot = g.beta * g.gamma * np.abs(v) ** (g.gamma - 1) * reach
    scale = np.max(np.abs(s_dot))
    assert scale > 0.1
    # Central differences lose accuracy where ṡ ~ √(t − t0) (ḋ_i = 0 at t0); a wrong factor would be O(scale).
    assert np.max(np.abs(s_dot_num - s_dot)) < 1e-4 * scale
    # The window covers points where the factor |ḋ_i|^(γ−1) vanishes: ḋ_1(0) = 0, and ḋ_4 changes sign
    # except on the stiffer perturbed plant, whose window is shorter.
    assert np.any(np.diff(np.sign(v[:, 3])) != 0) or case.startswith("K and C")
    if np.allclose(f, 0):  # without net disturbance every |s_i| (hence ‖s‖) is non-increasing
        S = np.abs(s_at(np.linspace(0, t_end, 2000)))
        assert np.all(np.diff(S, axis=0) <= 1e-12)


@pytest.mark.parametrize("case", ["no disturbance", "harmonic, exact estimate"])
def test_closed_loop_converges_to_zero(case):
    """‖s‖ decreases monotonically, s reaches 0 and d, ḋ → 0 in finite time (nominal model, exact ω̂0)."""
    plant, w0, w0_hat, *_ = _CASES[case]
    y0 = np.r_[[0.05, -0.03, 0.08, 0.02], [0.0, 0.1, -0.05, 0.2]]
    sol = solve_ivp(
        _closed_loop_rhs(plant, _NOM, w0, w0_hat), (0, 3), y0, method="RK45", rtol=1e-6, atol=1e-9, dense_output=True
    )
    assert sol.status == 0
    t = np.linspace(0, 3, 3001)
    y = sol.sol(t)
    s_norm = np.linalg.norm(sliding_variable(y[:4].T, y[4:].T), axis=1)
    assert np.all(np.diff(s_norm) <= 1e-6)  # integrator tolerance near s = 0
    assert s_norm[0] > 0.19 and np.max(s_norm[t >= 1.0]) < 1e-6
    assert np.max(np.abs(y[:4, t >= 2.9])) < 1e-8
    assert np.max(np.abs(y[4:, t >= 2.9])) < 1e-6


# --------------------------------------------------------------------------- sampled controller class
def _zoh(structure: Structure, dt: float, exo=None):
    """Exact zero-order-hold discretisation of plant (3) (+ exosystem ξ̇ = Wξ feeding ω0 = Vξ): (Φ, Γ_U)."""
    W, V = (None, None) if exo is None else (exo.W, exo.V)
    return exact_step(structure, dt, W, V)[:2]


def _run(ctl, structure, z0, dt, steps, exo=None):
    Ad, Bd = _zoh(structure, dt, exo)
    n = structure.n
    z = np.array(z0, dtype=float)
    ctl.reset(dt)
    Z, U, W = [], [], []
    for k in range(steps):
        u = ctl(k * dt, z[:n], z[n : 2 * n])
        Z.append(z.copy())
        U.append(u)
        W.append(ctl.diagnostics()["omega0_hat"])
        z = Ad @ z + Bd @ u
    return np.array(Z), np.array(U), np.array(W)


@pytest.fixture(scope="module")
def design():
    from dobc_mj.control.observer_design import paper_observer_design

    return paper_observer_design()


def test_controller_names_and_errors(paper, design):
    from dobc_mj.control.observer import DisturbanceObserver

    assert TSMCController(paper).name == "TSMC"
    assert TSMCController(paper, observer_design=design).name == "DOBC+TSMC"
    obs = DisturbanceObserver.from_design(design, 1e-3)
    assert TSMCController(paper, observer=obs).name == "DOBC+TSMC"
    assert TSMCController(paper, name="mine").name == "mine"
    with pytest.raises(ValueError, match="not both"):
        TSMCController(paper, observer=obs, observer_design=design)
    ctl = TSMCController(paper, observer=obs)
    with pytest.raises(ValueError, match="reset"):
        ctl(0.0, np.zeros(4), np.zeros(4))
    with pytest.raises(ValueError, match="observer samples every"):
        ctl.reset(2e-3)
    ctl.reset(1e-3)
    with pytest.raises(ValueError, match="shape"):
        ctl(0.0, np.zeros(3), np.zeros(5))
    with pytest.raises(ValueError, match="U_applied"):
        ctl.notify_applied(np.zeros(3))


@pytest.mark.parametrize("g", [GAINS, GAINS_MIXED], ids=["paper gains", "mixed gamma"])
def test_controller_matches_the_law(paper, rng, g):
    ctl = TSMCController(paper, g)
    ctl.reset(1e-3)
    assert ctl.diagnostics() == {}
    states = [(rng.normal(scale=0.05, size=4), rng.normal(scale=0.2, size=4)) for _ in range(5)]
    states[0][1][2] = 0.0
    for k, (d, v) in enumerate(states):
        U = ctl(k * 1e-3, d, v)
        ref = tsmc_control(d, v, None, paper, g)
        assert np.allclose(U, ref.U, rtol=1e-13, atol=1e-6)
        diag = ctl.diagnostics()
        for key in ("U0", "U1", "U2", "s"):
            assert np.allclose(diag[key], getattr(ref, key), rtol=1e-13, atol=1e-6)
        assert np.array_equal(diag["omega0_hat"], np.zeros(4)) and "xi_hat" not in diag
        diag["s"][:] = 99.0  # diagnostics are copies
        assert not np.any(ctl.diagnostics()["s"] == 99.0)
        U[:] = 0.0  # so is the returned force
        assert np.allclose(ctl.diagnostics()["U"], ref.U, rtol=1e-13)


def test_observer_is_advanced_with_the_held_force(paper, design):
    """reset(x0) on the first call, then update(x_k, U_{k−1}) before each law evaluation."""
    from dobc_mj.control.observer import DisturbanceObserver

    dt, steps = 1e-3, 300
    exo = paper_exosystem()
    ctl = TSMCController(paper, observer_design=design)
    Z, U, W = _run(ctl, paper, np.r_[np.zeros(8), exo.xi0], dt, steps, exo)
    twin = DisturbanceObserver.from_design(design, dt)
    X = Z[:, :8]
    twin.reset(X[0])
    assert np.array_equal(W[0], twin.omega0_hat)
    for k in range(1, steps):
        assert np.allclose(W[k], twin.update(X[k], U[k - 1]), rtol=1e-13, atol=1e-9)
        ref = tsmc_control(X[k, :4], X[k, 4:], W[k], paper).U
        assert np.allclose(U[k], ref, rtol=1e-12, atol=1e-5)
    assert "xi_hat" in ctl.diagnostics()
    # A second episode after reset starts from scratch and repeats the first exactly.
    Z2, U2, W2 = _run(ctl, paper, np.r_[np.zeros(8), exo.xi0], dt, steps, exo)
    assert np.array_equal(U2, U) and np.array_equal(W2, W)


def test_notify_applied_feeds_the_observer(paper, design):
    from dobc_mj.control.observer import DisturbanceObserver

    ctl = TSMCController(paper, observer_design=design)
    ctl.reset(1e-3)
    x0, x1 = np.r_[0.01, 0, 0, 0, 0, 0, 0, 0.0], np.r_[0.0099, 0, 0, 0, -0.1, 0, 0, 0.0]
    ctl(0.0, x0[:4], x0[4:])
    clipped = np.full(4, 1e5)
    ctl.notify_applied(clipped)
    ctl(1e-3, x1[:4], x1[4:])
    twin = DisturbanceObserver.from_design(design, 1e-3)
    twin.reset(x0)
    assert np.allclose(ctl.diagnostics()["omega0_hat"], twin.update(x1, clipped), rtol=1e-13)


def test_sampled_tsmc_brings_the_building_to_rest(paper):
    Z, U, _ = _run(TSMCController(paper), paper, np.r_[[0.05, -0.03, 0.08, 0.02], [0.0, 0.1, -0.05, 0.2]], 1e-3, 3500)
    assert np.max(np.abs(Z[:500, :4])) > 0.05
    assert np.max(np.abs(Z[3000:, :4])) < 1e-8
    assert np.max(np.abs(Z[3000:, 4:])) < 1e-5
    assert np.all(np.isfinite(U))


def test_observer_compensation_beats_tsmc_alone(paper, design):
    """Under the paper's exosystem disturbance, DOBC+TSMC removes what TSMC alone leaves (sampled, 1 ms)."""
    exo = paper_exosystem()
    z0 = np.r_[np.zeros(8), exo.xi0]
    Z_d, _, W_d = _run(TSMCController(paper, observer_design=design), paper, z0, 1e-3, 3000, exo)
    Z_t, _, _ = _run(TSMCController(paper), paper, z0, 1e-3, 3000, exo)
    w0 = Z_d[:, 8:] @ exo.V.T
    late = slice(2000, None)
    assert np.max(np.abs(w0[late] - W_d[late])) < 1e-3 * np.max(np.abs(w0))  # ω̂0 → ω0
    peak_t = np.max(np.abs(Z_t[late, :4]))
    peak_d = np.max(np.abs(Z_d[late, :4]))
    assert peak_t > 1e-5  # TSMC alone: a residual motion ~ (M⁻¹ω0 / K2)^(1/ρ) remains
    assert peak_d < 1e-3 * peak_t


# ------------------------------------------------------------------------------- Theorem 2 quantities
def _two_storey():
    S = Structure(np.diag([2.0, 4.0]), np.zeros((2, 2)), np.zeros((2, 2)))
    g = TSMCGains(beta=[1.0, 1.0], K1=[3.0, 5.0], K2=[2.0, 4.0], gamma=1.5, rho=0.5)
    return S, g


def test_delta_bounds_by_hand():
    S, g = _two_storey()
    V = np.diag([8.0, 4.0])  # M⁻¹V = diag(4, 1): spectral norm 4 (Frobenius would be √17)
    lam, w = 0.5, 0.3
    c = 0.5 * 4.0 + math.sqrt(2.0)  # ‖λM⁻¹V‖ + ‖M⁻¹Bω‖ with Bω = M·1 → M⁻¹Bω = (1, 1)
    D1, D2, D = delta_bounds(S, V, lam, w, g)
    assert D1 == pytest.approx(c * w / 3.0, rel=1e-14)
    assert D2 == pytest.approx((c * w / 2.0) ** 2, rel=1e-14)
    assert D == min(D1, D2) and isinstance(D, float)
    D1a, D2a, Da = delta_bounds(S, V, lam, np.array([0.0, w, 2 * w]), g)
    assert np.allclose(Da, [0.0, D, min(2 * D1, 4 * D2)], rtol=1e-14)
    with pytest.raises(ValueError, match="V must be"):
        delta_bounds(S, np.ones((3, 2)), lam, w, g)
    with pytest.raises(ValueError, match="lam"):
        delta_bounds(S, V, -1.0, w, g)


def test_omega1_norm_readings():
    w = np.array([0.1, -0.5, 0.2])
    assert omega1_norm(w) == 0.5
    assert np.array_equal(omega1_norm(w, "instantaneous"), [0.1, 0.5, 0.2])
    w2 = np.array([[3.0, 4.0], [0.0, -1.0]])
    assert np.allclose(omega1_norm(w2, "instantaneous"), [5.0, 1.0]) and omega1_norm(w2) == 5.0
    with pytest.raises(ValueError, match="kind"):
        omega1_norm(w, "l2")


def test_region_bounds_and_membership():
    Dd, Dv = region_bounds(0.5, GAINS)
    assert Dd == 1.0  # 2Δ, the proof's last line
    assert region_bounds(0.5, GAINS, d_factor=1.0)[0] == 0.5  # the statement's "2Δ_d = Δ"
    assert np.allclose(Dv, (0.5 / GAINS.beta) ** (1 / 1.5), rtol=1e-15)
    assert in_region(np.full(4, 0.99), 0.99 * Dv, 0.5, GAINS)
    assert not in_region(np.r_[0.99, 0.99, 1.01, 0.99], 0.99 * Dv, 0.5, GAINS)
    assert not in_region(np.zeros(4), np.r_[0, 0, 0, 1.01 * Dv[3]], 0.5, GAINS)
    d = np.zeros((3, 4))
    d[0, 0] = 0.8
    mask = in_region(d, np.zeros((3, 4)), np.array([0.3, 0.3, 0.3]), GAINS)
    assert mask.tolist() == [False, True, True]


def test_entry_time():
    t = np.arange(6) * 0.5
    assert entry_time(t, [False, True, False, True, True, True]) == 1.5
    assert entry_time(t, [True] * 6) == 0.0
    assert entry_time(t, [True, True, True, True, True, False]) is None
    assert entry_time([], []) is None
    with pytest.raises(ValueError):
        entry_time(t, [True])


def _one_storey():
    S = Structure([[2.0]], [[0.0]], [[0.0]])  # Bω = M·1 = 2 kg
    g = TSMCGains(beta=[2.0], K1=[4.0], K2=[3.0], gamma=1.5, rho=0.5)
    return S, g


def test_settling_time_bound_by_hand():
    S, g = _one_storey()
    v, d = 0.04, 0.1
    s = d + 2.0 * v**1.5  # 0.116 m
    err, w1 = 0.2, 0.01  # ω0 − ω̂0 (N), ω1 (m/s²)
    r = (err + 2.0 * w1) / 2.0  # M⁻¹(ω0 − ω̂0 + Bω ω1)
    k1 = 2.0 * 1.5 * math.sqrt(v) * (4.0 - r / s)
    k2 = 2.0 * 1.5 * math.sqrt(v) * 3.0
    Vl = s**2 / 2
    c = 2 ** ((1 - 0.5) / 2)
    T_paper = 1 / (k1 * 0.5) * math.log((k1 * Vl**0.25 + c * k2) / (c * k2))
    T_derived = 1 / (k1 * 0.5) * math.log(1 + k1 * s**0.5 / k2)
    out = settling_time_bound([v], [s], [err], [w1], S, g, full_output=True)
    assert float(out.k1) == pytest.approx(k1, rel=1e-14) and float(out.k2) == pytest.approx(k2, rel=1e-14)
    assert float(out.V) == pytest.approx(Vl, rel=1e-14) and bool(out.applies)
    assert float(out.T) == pytest.approx(T_paper, rel=1e-13)
    assert settling_time_bound([v], [s], [err], [w1], S, g) == pytest.approx(T_paper, rel=1e-13)
    assert settling_time_bound([v], [s], [err], [w1], S, g, form="derived") == pytest.approx(T_derived, rel=1e-13)
    # Arrays over time in, arrays out.
    T = settling_time_bound(np.full((3, 1), v), np.full((3, 1), s), np.full((3, 1), err), np.full(3, w1), S, g)
    assert T.shape == (3,) and np.allclose(T, T_paper, rtol=1e-13)


def test_settling_time_bound_where_it_does_not_apply():
    S, g = _one_storey()
    cases = {
        "d_dot = 0": ([0.0], [0.1], [0.0], None),
        "K1 underline <= 0": ([0.04], [0.01], [2.0 * 4.0 * 0.01 * 1.01], None),  # M⁻¹ω̃ / s > k_11
    }
    for name, (v, s, err, w1) in cases.items():
        out = settling_time_bound(v, s, err, w1, S, g, full_output=True)
        assert not bool(out.applies) and np.isinf(out.T), name
    on = settling_time_bound([0.0], [0.0], None, None, S, g, full_output=True)  # on the TSM: T = 0
    assert float(on.T) == 0.0 and bool(on.applies)
    S2, g2 = _two_storey()
    out = settling_time_bound(
        np.array([[0.1, 0.1], [0.0, 0.2], [0.1, 0.1]]), np.array([[0.1, 0.0], [0.1, 0.1], [0.1, 0.1]]),
        None, None, S2, g2, full_output=True,
    )
    assert out.applies.tolist() == [False, False, True]
    assert np.isinf(out.T[:2]).all() and np.isfinite(out.T[2]) and out.k1[0] == -np.inf
    assert not any(np.isnan(a).any() for a in (out.T, out.k1, out.k2, out.V))
    with pytest.raises(ValueError, match="form"):
        settling_time_bound([0.1], [0.1], None, None, S, g, form="other")
    with pytest.raises(ValueError, match="omega1"):
        settling_time_bound([0.1], [0.1], None, np.zeros((1, 3)), S, g)


def test_derived_settling_time_is_the_reaching_time_of_eq_24():
    """V̇ = −2k̲1V − 2^((ρ+1)/2) k̲2 V^((ρ+1)/2) reaches 0 at the "derived" T; the printed (17) is shorter."""
    S, g = _one_storey()
    args = ([0.04], [0.116], [0.2], [0.01], S, g)
    b = settling_time_bound(*args, full_output=True, form="derived")
    k1, k2, V0, rho = float(b.k1), float(b.k2), float(b.V), g.rho
    eta = (rho + 1) / 2

    def rhs(t, y):
        return [-2 * k1 * y[0] - 2**eta * k2 * max(y[0], 0.0) ** eta]

    eps = 1e-12

    def small(t, y):
        return y[0] - eps * V0

    small.terminal = True
    sol = solve_ivp(rhs, (0, 10), [V0], rtol=1e-12, atol=1e-20, events=small)
    t_hit = sol.t_events[0][0]
    # From V = eps·V0 the remaining time is at most the same formula evaluated there.
    rest = np.log1p(2 ** ((1 - rho) / 2) * k1 * (eps * V0) ** ((1 - rho) / 2) / k2) / (k1 * (1 - rho))
    assert t_hit <= float(b.T) <= t_hit + rest + 1e-9
    T_paper = settling_time_bound(*args)
    assert T_paper < 0.9 * t_hit  # the printed (17) under-estimates the reaching time of (24)
