"""Physics checks of the model: structure of D and C, energy, independent reference."""

from __future__ import annotations

import numpy as np
import pinocchio_reference as pin_ref  # noqa: E402  (needs pinocchio, the test extra: a hard failure if missing)
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

import underwalk as uw
from underwalk import robots
from underwalk.errors import ShapeError


def random_chain(rng, n):
    lengths = rng.uniform(0.2, 1.5, n)
    return uw.ChainParams.from_arrays(
        lengths, rng.uniform(0.1, 3.0, n), lengths * rng.uniform(0.0, 1.0, n),
        rng.uniform(0.0, 0.2, n), gravity=rng.uniform(1.0, 12.0))


MODELS = {}


def chain_model(n):
    """One compiled model per structure; random parameters go in through with_params."""
    if n not in MODELS:
        MODELS[n] = uw.Model(uw.ChainParams.from_arrays([1.0] * n, [1.0] * n, [0.5] * n, [0.1] * n))
    return MODELS[n]


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_agrees_with_pinocchio_random_chains(n):
    # Pinocchio's CRBA/RNEA are an independent O(n) recursive implementation;
    # both are exact up to rounding, so 1e-10 relative leaves ~1e5 ulps of slack
    # for the different orders of summation.
    rng = np.random.default_rng(100 + n)
    base = chain_model(n)
    for _trial in range(20):
        params = random_chain(rng, n)
        model = base.with_params(params)
        pm, pd = pin_ref.build(params)
        q = rng.uniform(-np.pi, np.pi, n)
        dq = rng.uniform(-5, 5, n)
        D_ref, Cdq_ref, G_ref = pin_ref.dynamics(pm, pd, q, dq)
        D = model.mass_matrix(q)
        Cdq = model.coriolis_matrix(q, dq) @ dq
        G = model.gravity_vector(q)
        scale = np.abs(D_ref).max()
        np.testing.assert_allclose(D, D_ref, rtol=0, atol=1e-10 * scale)
        np.testing.assert_allclose(Cdq, Cdq_ref, rtol=0, atol=1e-10 * max(np.abs(Cdq_ref).max(), scale))
        np.testing.assert_allclose(G, G_ref, rtol=0, atol=1e-10 * max(np.abs(G_ref).max(), 1e-12))
        np.testing.assert_allclose(model.bias(q, dq), Cdq + G, rtol=0, atol=1e-10 * scale * 25)


@pytest.mark.parametrize("make", [robots.four_link_ctu, robots.four_link_ideal])
def test_four_link_robots_agree_with_pinocchio(make):
    model = make()
    pm, pd = pin_ref.build(model.params)
    rng = np.random.default_rng(7)
    P = model.coords.permutation_matrix()
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 4)
        dq = rng.uniform(-5, 5, 4)
        th, dth = model.to_chain(q), model.to_chain(dq)
        D_ref, Cdq_ref, G_ref = pin_ref.dynamics(pm, pd, th, dth)
        scale = np.abs(D_ref).max()
        # robot coordinates are a permutation q = P theta: D_q = P D_theta P^T
        np.testing.assert_allclose(model.mass_matrix(q), P @ D_ref @ P.T, rtol=0, atol=1e-10 * scale)
        np.testing.assert_allclose(model.coriolis_matrix(q, dq) @ dq, P @ Cdq_ref, rtol=0,
                                   atol=1e-10 * max(np.abs(Cdq_ref).max(), scale))
        np.testing.assert_allclose(model.gravity_vector(q), P @ G_ref, rtol=0,
                                   atol=1e-10 * np.abs(G_ref).max())


@pytest.mark.parametrize("make", [robots.acrobot, robots.four_link_ctu, robots.four_link_ideal])
def test_mass_matrix_symmetric_positive_definite(make):
    model = make()
    rng = np.random.default_rng(1)
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, model.n)
        D = model.mass_matrix(q)
        assert np.array_equal(D, D.T)
        assert np.linalg.eigvalsh(D).min() > 0


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_ddot_minus_2c_is_skew_symbolically(n):
    sm = chain_model(n).symbolic
    Ddot = sp.zeros(n, n)
    for qi, dqi in zip(sm.q, sm.dq):
        Ddot += sm.D.diff(qi) * dqi
    N = Ddot - 2 * sm.C
    assert sp.expand(N + N.T) == sp.zeros(n, n)


def test_ddot_minus_2c_is_skew_along_a_trajectory():
    model = robots.four_link_ctu()
    sol = solve_ivp(lambda t, x: np.r_[x[4:], model.forward_dynamics(x[:4], x[4:])],
                    (0, 0.5), np.r_[0.1, 3.0, -0.2, 0.3, 1.0, -2.0, 1.0, 0.5],
                    rtol=1e-10, atol=1e-10, dense_output=True)
    h = 1e-5
    for t in np.linspace(0.05, 0.45, 9):
        x = sol.sol(t)
        q, dq = x[:4], x[4:]
        # dD/dt by central difference along the motion: error O(h^2 |dq|^3 D) ~ 1e-9
        Ddot = (model.mass_matrix(q + h * dq) - model.mass_matrix(q - h * dq)) / (2 * h)
        N = Ddot - 2 * model.coriolis_matrix(q, dq)
        assert np.abs(N + N.T).max() < 1e-7 * max(1.0, np.abs(N).max())


def test_energy_conserved_passive_four_link():
    """Passive CTU 4-link released from a tilted posture: K + P constant over 5 s.

    DOP853 at rtol = atol = 1e-13 keeps the accumulated local error well
    below the 1e-9 relative target (measured ~1e-11).
    """
    base = robots.four_link_ctu()
    passive = uw.Model(uw.ChainParams(base.params.links, base.params.gravity,
                                      (False, False, False, False)), base.coords)
    q0 = np.array([0.3, 3.0, -0.3, 0.4])
    dq0 = np.zeros(4)
    E0 = passive.total_energy(q0, dq0)
    sol = solve_ivp(lambda t, x: np.r_[x[4:], passive.forward_dynamics(x[:4], x[4:])],
                    (0, 5.0), np.r_[q0, dq0], method="DOP853", rtol=1e-13, atol=1e-13,
                    t_eval=np.linspace(0, 5, 201))
    assert sol.success
    E = np.array([passive.total_energy(x[:4], x[4:]) for x in sol.y.T])
    K = np.array([passive.kinetic_energy(x[:4], x[4:]) for x in sol.y.T])
    assert K.max() > 1.0 * abs(E0)  # the walker really moved: energy changed form
    assert np.abs(E - E0).max() / abs(E0) < 1e-9


def test_acrobot_matches_textbook_closed_form():
    """Spong's Acrobot equations, with q1 measured from the upward vertical."""
    l1, lc1, lc2, m1, m2, I1, I2, g = 1.0, 0.5, 1.0, 1.0, 1.0, 0.083, 0.33, 9.81
    model = robots.acrobot()
    rng = np.random.default_rng(3)
    for _ in range(50):
        q1, q2 = rng.uniform(-np.pi, np.pi, 2)
        dq1, dq2 = rng.uniform(-4, 4, 2)
        c2 = np.cos(q2)
        d11 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + I1 + I2
        d12 = m2 * (lc2**2 + l1 * lc2 * c2) + I2
        d22 = m2 * lc2**2 + I2
        hh = -m2 * l1 * lc2 * np.sin(q2)
        Cdq = np.array([hh * (2 * dq1 * dq2 + dq2**2), -hh * dq1**2])
        G = np.array([-(m1 * lc1 + m2 * l1) * g * np.sin(q1) - m2 * lc2 * g * np.sin(q1 + q2),
                      -m2 * lc2 * g * np.sin(q1 + q2)])
        q, dq = np.array([q1, q2]), np.array([dq1, dq2])
        np.testing.assert_allclose(model.mass_matrix(q), [[d11, d12], [d12, d22]], rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(model.coriolis_matrix(q, dq) @ dq, Cdq, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(model.gravity_vector(q), G, rtol=1e-13, atol=1e-12)


def test_forward_dynamics_solves_the_equation_of_motion():
    model = robots.four_link_ctu()
    rng = np.random.default_rng(5)
    B = model.input_matrix()
    for _ in range(50):
        q, dq = rng.uniform(-np.pi, np.pi, 4), rng.uniform(-5, 5, 4)
        tau = rng.uniform(-2, 2, 3)
        ddq = model.forward_dynamics(q, dq, tau)
        resid = model.mass_matrix(q) @ ddq + model.bias(q, dq) - B @ tau
        # Cholesky of a 4x4 with cond(D) < 1e3: residual ~ cond * eps * |B tau - h|
        assert np.abs(resid).max() < 1e-11 * max(1.0, np.abs(model.bias(q, dq)).max())


def test_foot_jacobian_and_velocity_consistent():
    model = robots.four_link_ctu()
    rng = np.random.default_rng(9)
    h = 1e-6
    for _ in range(20):
        q, dq = rng.uniform(-np.pi, np.pi, 4), rng.uniform(-3, 3, 4)
        J = model.foot_jacobian(q)
        Jfd = np.column_stack([(model.foot_position(q + h * e) - model.foot_position(q - h * e)) / (2 * h)
                               for e in np.eye(4)])
        np.testing.assert_allclose(J, Jfd, atol=1e-9)  # central difference: O(h^2 l) ~ 1e-12
        np.testing.assert_allclose(model.foot_velocity(q, dq), J @ dq, atol=1e-13)
        np.testing.assert_allclose(model.joint_positions(q)[-1], model.foot_position(q), atol=1e-15)


def test_kinetic_energy_is_quadratic_form_of_mass_matrix():
    model = robots.four_link_ideal()
    rng = np.random.default_rng(11)
    for _ in range(20):
        q, dq = rng.uniform(-np.pi, np.pi, 4), rng.uniform(-3, 3, 4)
        assert model.kinetic_energy(q, dq) == pytest.approx(0.5 * dq @ model.mass_matrix(q) @ dq, rel=1e-13)
        masses = model.p[4:8]
        P = model.params.gravity * masses @ model.com_positions(q)[:, 1]
        assert model.potential_energy(q) == pytest.approx(P, rel=1e-12, abs=1e-14)


@pytest.mark.parametrize("name", ["four_link_ctu", "compass_gait", "three_link_walker", "rabbit", "acrobot"])
def test_the_foot_path_is_foot_position_at_every_state(name):
    # Model.foot_path (one compiled loop, kernels.foot_path_into) must give foot_position's numbers at every
    # column, bit for bit: StepResult's metrics come from it, and the batch's from the integrator's foot_state
    model = getattr(robots, name)()
    rng = np.random.default_rng(5)
    Q = rng.uniform(-np.pi, np.pi, size=(model.n, 300))
    got = model.foot_path(Q)
    want = np.array([model.foot_position(Q[:, j]) for j in range(Q.shape[1])]).T
    assert got.shape == (2, 300) and np.array_equal(got, want)
    assert model.foot_path(Q[:, :0]).shape == (2, 0)
    Q[1, 7] = np.nan
    with pytest.raises(ShapeError, match=r"Q\[1, 7\] = nan"):
        model.foot_path(Q)
    with pytest.raises(ShapeError, match="one state per column"):
        model.foot_path(Q.T)
