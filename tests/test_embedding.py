"""The Acrobot embedding (thesis 4.1.2): identities of the xi coordinates, the reference, the closed loop.

Every identity is checked against the model's own dynamics (forward_dynamics,
mass_matrix, gravity_vector), not against the code that implements it.
Tolerances: 1e-12 where the identity is algebraic, ~1e-8 where a central
finite difference with h ~ 1e-6 is involved (error ~ h^2 * third derivative,
plus rounding ~ 1e-16 / h), and as stated where an integrator is involved.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import underwalk.embedding as em
from underwalk import constraints as C
from underwalk.errors import ParameterError
from underwalk.sim.simulate import Gains, StopRule, simulate_step

Q0 = np.array([-0.1213, 3.5612, -0.1812, 0.2188])      # (4.27)


@pytest.fixture(scope="module")
def ctl():
    return em.build_controller()


@pytest.fixture(scope="module")
def coords(ctl):
    return ctl.coords


@pytest.fixture(scope="module")
def model(coords):
    return coords.model


@pytest.fixture(scope="module")
def nominal():
    return em.run_embedding()


def random_states(rng, n, on_manifold=False, coords=None):
    """Seeded states around the walking range (off the knee manifold unless asked)."""
    out = []
    for _ in range(n):
        q = np.array([rng.uniform(-0.2, 0.4), rng.uniform(2.6, 3.7), rng.uniform(-0.3, 0.0), rng.uniform(0.0, 0.4)])
        dq = rng.uniform(-5, 5, 4)
        if on_manifold:
            q, dq = coords.knees.state(q[0], q[1], dq[0], dq[1])
        out.append((q, dq))
    return out


# ----------------------------------------------------------------------------- knees


def test_knee_design_meets_its_conditions(coords):
    k = coords.knees
    assert k.phi3(3.5612) == pytest.approx(-0.1812, abs=1e-12)
    assert k.phi4(3.5612) == pytest.approx(0.2188, abs=1e-12)
    assert k.phi3.d1(3.5612) == pytest.approx(4.8934 / -7.9128, abs=1e-12)
    assert k.phi3(2.6787) == pytest.approx(-0.2, abs=1e-12)
    s = np.linspace(2.6, 3.7, 201)
    np.testing.assert_allclose(k.phi4(s) - k.phi3(s), 0.4, atol=1e-12)
    # the stance knee straightens mid-step (within 0.03 rad of straight), the swing knee flexes
    assert k.phi3(s).max() > -0.03
    assert k.phi4(s).max() > 0.37


# ----------------------------------------------------------------------------- coordinates


def test_gravity_term_is_the_models_G1_with_exact_derivatives(coords, model):
    rng = np.random.default_rng(1)
    h = 1e-6
    for q, _ in random_states(rng, 5):
        G1, grad, H = coords.gravity.all(q)
        assert G1 == pytest.approx(model.gravity_vector(q)[0], abs=1e-13)
        fd = np.array([(model.gravity_vector(q + h * e)[0] - model.gravity_vector(q - h * e)[0]) / (2 * h)
                       for e in np.eye(4)])
        np.testing.assert_allclose(grad, fd, atol=1e-8)
        fdH = np.array([(coords.gravity.all(q + h * e)[1] - coords.gravity.all(q - h * e)[1]) / (2 * h)
                        for e in np.eye(4)])
        np.testing.assert_allclose(H, fdH, atol=1e-8)
        # xi3 = g M x_com (physical meaning)
        assert -G1 == pytest.approx(model.params.gravity * model.p[4:8].sum() * model.centre_of_mass(q)[0], abs=1e-12)


def test_xi1_is_the_integral_of_d12bar_over_d11bar_without_branch_jump(coords):
    for q2 in (2.68, 3.0, math.pi - 1e-7, math.pi + 1e-7, 3.3, 3.5612):
        assert coords.F(q2) == pytest.approx(coords.F_quad(q2), abs=1e-12)
    # continuous across q2 = pi, where the closed-form arctan(tan(q2/2)) would jump
    assert abs(coords.F(math.pi + 1e-9) - coords.F(math.pi - 1e-9)) < 1e-9
    h = 1e-6
    for q2 in (2.7, 3.1, 3.5):
        fd = (coords.F(q2 + h) - coords.F(q2 - h)) / (2 * h)
        assert fd == pytest.approx(coords.F_prime(q2), abs=1e-8)


def test_xi2_dot_equals_xi3_exactly_in_the_full_model(coords, model):
    """Off the knee manifold, under any torque: d/dt (D dq)_1 = -G1 (q1 unactuated, D free of q1)."""
    rng = np.random.default_rng(2)
    h = 1e-6
    for q, dq in random_states(rng, 6):
        tau = rng.uniform(-3, 3, 3)
        ddq = model.forward_dynamics(q, dq, tau)
        Ddot = (model.mass_matrix(q + h * dq) - model.mass_matrix(q - h * dq)) / (2 * h)
        xi2_dot = model.mass_matrix(q)[0] @ ddq + Ddot[0] @ dq
        xi = coords.xi(q, dq)
        assert xi2_dot == pytest.approx(xi[2], abs=1e-8)
        assert coords.xi_dot(q, dq, ddq)[1] == pytest.approx(xi[2], abs=1e-12)


def test_xi2_increment_is_the_time_integral_of_xi3_along_a_forced_motion(coords, model):
    """The same identity integrated: a 0.2 s motion of the full model under arbitrary torques."""
    q0 = np.array([-0.1, 3.4, -0.15, 0.3])
    dq0 = np.array([0.5, -3.0, 2.0, -1.0])

    def f(t, y):
        q, dq = y[:4], y[4:8]
        tau = np.array([0.5 * math.sin(20 * t), -0.3 * math.cos(13 * t), 0.1 * math.sin(7 * t)])
        return np.r_[dq, model.forward_dynamics(q, dq, tau), coords.xi(q, dq)[2]]

    sol = solve_ivp(f, (0, 0.2), np.r_[q0, dq0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12)
    y = sol.y[:, -1]
    dxi2 = coords.xi(y[:4], y[4:8])[1] - coords.xi(q0, dq0)[1]
    assert dxi2 == pytest.approx(y[8], abs=1e-9)      # ~1e3 * rtol at this state scale


def test_xi1_dot_equals_xi2_over_d11bar_on_the_knee_manifold_only(coords, model):
    rng = np.random.default_rng(3)
    h = 1e-6
    for q, dq in random_states(rng, 5, on_manifold=True, coords=coords):
        xi1_dot = (coords.xi(q + h * dq, dq)[0] - coords.xi(q - h * dq, dq)[0]) / (2 * h)
        xi2 = coords.xi(q, dq)[1]
        d11bar, _ = coords.dbar(q[1])
        assert xi1_dot == pytest.approx(xi2 / d11bar, abs=1e-8)
    # off the manifold the identity fails (the thesis's "on the manifold" is needed)
    q, dq = np.array([0.0, 3.0, -0.1, 0.4]), np.array([1.0, -3.0, 2.0, -2.0])
    xi1_dot = coords.xi_dot(q, dq, np.zeros(4))[0]
    assert abs(xi1_dot - coords.xi(q, dq)[1] / coords.dbar(q[1])[0]) > 1e-2


def test_linearizing_output_and_torque_law_are_exact(coords, model):
    """(4.21) with the corrected sign gives w = (dxi4/dt, dxi6/dt, dxi8/dt); (4.23) realizes any w."""
    rng = np.random.default_rng(4)
    for q, dq in random_states(rng, 6):
        tau = rng.uniform(-2, 2, 3)
        ddq = model.forward_dynamics(q, dq, tau)
        w = coords.output(q, dq, ddq)
        xd = coords.xi_dot(q, dq, ddq)
        np.testing.assert_allclose(w, [xd[3], xd[5], xd[7]], rtol=1e-12, atol=1e-10)
        # the thesis's printed first row (beta_1 = +..., alpha_1 = +...) gives -dxi4/dt = +G1'' instead
        w_target = rng.uniform(-50, 50, 3)
        tau_w = coords.torque(q, dq, w_target)
        ddq_w = model.forward_dynamics(q, dq, tau_w)
        xd = coords.xi_dot(q, dq, ddq_w)
        np.testing.assert_allclose([xd[3], xd[5], xd[7]], w_target, rtol=1e-10, atol=1e-9)


def test_compiled_controller_agrees_with_python(ctl):
    rng = np.random.default_rng(5)
    for t in (0.0, 0.05, 0.2, 0.4):
        q = Q0 + rng.normal(0, 0.02, 4)
        dq = ctl.reference.dq_start + rng.normal(0, 0.2, 4)
        a = ctl.terms(t, q, dq)
        b = ctl.terms_compiled(t, np.r_[q, dq])
        np.testing.assert_allclose(b.xi, a.xi, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(b.xi_ref, a.xi_ref, rtol=1e-10, atol=1e-11)   # Chebyshev table of xi1_ref
        np.testing.assert_allclose(b.tau, a.tau, rtol=1e-6, atol=1e-8)           # gains: table vs the same table
        assert b.det_beta == pytest.approx(a.det_beta, rel=1e-12)


# ----------------------------------------------------------------------------- reference


def test_reference_reaches_the_final_posture_with_constant_com_speed(ctl):
    ref = ctl.reference
    q_T, _ = ref.state(ref.T)
    np.testing.assert_allclose(q_T, em.END_POSTURE, atol=1e-9)
    np.testing.assert_allclose(ref.state(0.0)[0], Q0, atol=1e-12)
    assert ref.dq_start[1] == pytest.approx(-7.9128, abs=1e-10)      # the condition that fixed T
    np.testing.assert_allclose(ref.dq_start[2:], 4.8934, atol=1e-10)  # knee slopes reproduce (4.27)
    assert ref.shooting["residual"] == pytest.approx(0.0, abs=1e-12)
    assert ref.xi1_drift() < 1e-9                                      # (4.13) integrates consistently
    model = ctl.model
    t = np.linspace(0, ref.T, 41)
    x_com = np.array([model.centre_of_mass(ref.state(tk)[0])[0] for tk in t])
    speed = ref.xi4 / (model.params.gravity * model.p[4:8].sum())
    np.testing.assert_allclose(x_com, x_com[0] + speed * t, atol=1e-9)   # w_ref = 0: x_com linear in t
    assert 0.2 < ref.T < 0.3 and ref.dq_start[0] < 0      # q1 first swings back (not one-to-one, thesis 4.2.1)


def test_reference_with_given_step_time_shoots_xi2(coords):
    ref = em.pseudo_passive_reference(coords, T=0.25)
    assert ref.T == 0.25 and ref.shooting["variable"] == "xi2(0)"
    np.testing.assert_allclose(ref.state(0.25)[0], em.END_POSTURE, atol=1e-9)
    with pytest.raises(ParameterError):
        em.pseudo_passive_reference(coords, T=0.25, dq2=-7.9)


# ----------------------------------------------------------------------------- closed loop


def test_acceptance_run_ends_with_a_foot_strike(nominal):
    r = nominal
    assert r.status == "foot_strike", r.message
    foot = r.foot_path()
    assert foot[0, -1] >= 0.05 and abs(foot[1, -1]) < 1e-9
    assert r.model.foot_velocity(r.q[:, -1], r.dq[:, -1])[1] < 0            # moving down
    m = r.metrics()
    assert m["min_clearance"] > 0.005                                       # clears the ground mid-swing
    assert foot[1, 1:-1].min() > 0.0
    assert 0.22 < m["step_duration"] < 0.25 and 0.22 < m["step_length"] < 0.25
    assert max(m["peak_torque"].values()) < 5.0
    # from the state the reference requires, every error stays at integration-error level
    assert np.abs(r.error).max() < 1e-9 and np.abs(r.xi_error[:3]).max() < 1e-9


def test_tracking_errors_decay_from_a_perturbed_start(ctl):
    """Acrobot part: the LQR cost-to-go V = e^T P(t) e falls monotonically; knees: the exact PD solution."""
    fb = ctl.feedback
    r = em.run_embedding(dq0=ctl.reference.dq_start + np.array([0.02, 0.0, 0.0, 0.0]))
    assert r.status == "foot_strike", r.message
    V = np.array([e @ fb.P(t) @ e for t, e in zip(r.t, r.xi_error.T)])
    assert np.diff(V).max() <= 1e-9 * V[0]          # dV/dt = -e^T (Q + P B R^-1 B^T P) e < 0 (linear regime)
    assert V[-1] < 0.01 * V[0]
    assert np.abs(r.error[2:, -1]).max() < 0.1 * np.abs(r.error[2:]).max()
    # knees: (4.23) makes xi5'' = -kp xi5 - kd xi6 exact; critically damped at 40 rad/s from xi5(0) = 0
    r = em.run_embedding(dq0=ctl.reference.dq_start + np.array([0.0, 0.0, 0.05, 0.05]))
    assert r.status == "foot_strike", r.message
    om = math.sqrt(ctl.knee_gains.kp)
    for row in (4, 6):
        np.testing.assert_allclose(r.xi[row], r.xi[row + 1, 0] * r.t * np.exp(-om * r.t), atol=1e-9)
    assert np.abs(r.error[:2, -1]).max() < 3e-3 * np.abs(r.error[:2]).max()       # t exp(-40 t) at the strike


def test_error_dynamics_match_the_linearization_4_14(ctl):
    """For a small perturbation the nonlinear e(t) follows de/dt = (A(t) - B K(t)) e to first order."""
    d = 1e-3
    r = em.run_embedding(dq0=ctl.reference.dq_start + np.array([d, 0, 0, 0]))
    fb = ctl.feedback
    sol = solve_ivp(lambda t, e: fb.closed_loop(t) @ e, (0, r.t[-1]), r.xi_error[:, 0], t_eval=r.t,
                    rtol=1e-10, atol=1e-14)
    scale = np.abs(r.xi_error).max(axis=1)
    rel = np.abs(sol.y - r.xi_error).max(axis=1) / scale
    assert rel.max() < 0.05          # quadratic terms: relative error ~ |e| / (state scale) ~ a few %


def test_transformed_dynamics_hold_along_the_simulated_trajectory(ctl):
    """(4.13) along a closed-loop run: pointwise (exact derivatives) and integrated (Simpson on the samples)."""
    from scipy.integrate import cumulative_simpson

    r = em.run_embedding(dq0=ctl.reference.dq_start + np.array([0.01, 0, 0, 0]))
    c = ctl.coords
    plant = r.model
    rhs = np.empty((4, r.t.size))
    lhs = np.empty((4, r.t.size))
    for j in range(r.t.size):
        q, dq = r.q[:, j], r.dq[:, j]
        ddq = plant.forward_dynamics(q, dq, r.tau[:, j])
        xd = c.xi_dot(q, dq, ddq)
        lhs[:, j] = xd[:4]
        xi = r.xi[:, j]
        rhs[:, j] = (xi[1] / c.dbar(q[1])[0], xi[2], xi[3], r.w[0, j])
    scale = np.abs(rhs).max(axis=1)
    np.testing.assert_allclose(lhs / scale[:, None], rhs / scale[:, None], atol=1e-9)
    # knees stay on the manifold (they start on it and w3 = w4 = 0 there): xi5, xi7 to 1e-9 rad; their
    # rates xi6, xi8 to 1e-8 rad/s, the integrator's error on velocities of up to 8 rad/s (rtol = atol = 1e-9)
    assert np.abs(r.xi[[4, 6]]).max() < 1e-9
    assert np.abs(r.xi[[5, 7]]).max() < 1e-8
    integ = cumulative_simpson(rhs, x=r.t, axis=1, initial=0.0)
    incr = r.xi[:4] - r.xi[:4, :1]
    np.testing.assert_allclose(incr / scale[:, None], integ / scale[:, None], atol=2e-5)


@pytest.mark.parametrize("kw, status", [
    ({"t_max": 0.05}, "time_limit"),
    ({"hip_min": 0.51}, "fall"),
    ({"singular_tol": 0.5}, "singular"),
    ({"dq0": [-0.2048, -7.9128, 4.5934, 4.5934]}, "scuff"),
    ({"dq0": [1.5, -7.9128, 4.8934, 4.8934]}, "diverged"),
    ({"max_velocity": 8.0}, "diverged"),
    ({"max_steps": 20}, "step_limit"),
])
def test_every_status_is_reachable(kw, status):
    r = em.run_embedding(**kw)
    assert r.status == status, r.message
    assert r.message


# ----------------------------------------------------------------------------- the hybrid simulator's plug-in


def test_controller_is_a_hybrid_plugin_with_det_beta_as_its_health(ctl):
    """controller(t, q, dq) runs the simulator's compiled law; it agrees with the Python implementation."""
    from underwalk.control import Controller

    assert isinstance(ctl, Controller)
    rng = np.random.default_rng(7)
    for t in (0.0, 0.07, 0.2, 0.4):
        q = Q0 + rng.normal(0, 0.02, 4)
        dq = ctl.reference.dq_start + rng.normal(0, 0.2, 4)
        tau, health, y, dy, den = ctl.evaluate(t, q, dq)
        a = ctl.terms(t, q, dq)                                            # the Python implementation
        np.testing.assert_allclose(ctl(t, q, dq), a.tau, rtol=1e-6, atol=1e-8)   # as compiled vs Python above
        assert health == den == pytest.approx(a.det_beta, rel=1e-12)      # algebraic: same formula
        np.testing.assert_allclose(y, [a.xi[4], a.xi[6]], atol=1e-12)
        np.testing.assert_allclose(dy, [a.xi[5], a.xi[7]], atol=1e-12)
        # the same compiled function as the result's per-sample terms: bit for bit
        np.testing.assert_array_equal(tau, ctl.terms_compiled(t, np.r_[q, dq]).tau)
    # and the torques and det beta the simulator applied along a phase, bit for bit
    from underwalk.hybrid import PhaseSimulator, Settings

    run = PhaseSimulator(ctl.model, ctl, [], Settings(max_step=1e-3, singular_tol=0.02)).run(
        ctl.reference.q_start, ctl.reference.dq_start + np.array([0.02, 0, 0, 0]), 0.05)
    assert run.status == "time_limit"
    ev = [ctl.evaluate(t, x[:4], x[4:]) for t, x in zip(run.t, run.x.T)]
    np.testing.assert_array_equal(np.array([e[0] for e in ev]).T, run.tau)
    np.testing.assert_array_equal([e[4] for e in ev], run.decoupling)


def test_the_step_runs_in_the_hybrid_walk(ctl, nominal):
    """The controller plugs into underwalk.hybrid.walk: the first step is the embedding's own step."""
    from underwalk.hybrid import Settings
    from underwalk.hybrid.walk import walk

    w = walk(ctl.model, ctl, ctl.reference.q_start, ctl.reference.dq_start, steps=1,
             stop=StopRule(q1_reverse=False, hip_min=0.3),
             settings=Settings(max_step=1e-3, singular_tol=0.02))
    s = w.steps[0]
    assert s.status == "foot_strike", s.message
    # the same integrator, settings and strike guard: the same strike up to rounding
    assert s.duration == pytest.approx(nominal.t[-1], abs=1e-12)
    assert s.step_length == pytest.approx(nominal.metrics()["step_length"], abs=1e-12)


def test_resampling_is_exact_for_quintics_and_below_the_integrators_own_error(ctl, nominal):
    from underwalk.embedding.simulate import resample

    # quintic Hermite interpolation reproduces any polynomial of degree 5 (up to rounding)
    rng = np.random.default_rng(8)
    c = rng.normal(size=(2, 6))
    T = np.sort(rng.uniform(0, 0.3, 9))
    T[0], T[-1] = 0.0, 0.3
    t = np.linspace(0, 0.3, 37)

    def poly(k, s):
        return sum(c[:, i:i + 1] * math.perm(i, k) * s[None, :] ** (i - k) for i in range(k, 6))

    X = np.concatenate([poly(0, T), poly(1, T)])
    Y = resample(T, X, poly(2, T), t)
    np.testing.assert_allclose(Y, np.concatenate([poly(0, t), poly(1, t)]), atol=1e-12)
    # on the nominal step: the result's 1 ms samples against a run 1e4 times tighter with 0.1 ms steps
    # (its own interpolation error is (0.1)^5 smaller); the interpolation adds less than the
    # integrator's own error at its points
    raw = em.run_embedding(sample_step=0.0)
    tight = em.run_embedding(sample_step=0.0, rtol=1e-13, atol=1e-13, max_step=1e-4)

    def truth(times):
        ok = times <= tight.t[-1]
        A = np.array([ctl.model.forward_dynamics(tight.q[:, j], tight.dq[:, j], tight.tau[:, j])
                      for j in range(tight.t.size)]).T
        return ok, resample(tight.t, tight.x, A, times[ok])

    ok, ref = truth(nominal.t)
    err_samples = np.abs(nominal.x[:, ok] - ref).max()
    ok_raw, ref_raw = truth(raw.t)
    err_own = np.abs(raw.x[:, ok_raw] - ref_raw).max()
    assert err_samples <= 1.1 * err_own                 # 10 %: rounding of the comparison itself
    # the samples: 0, 1 ms, 2 ms, ... and the strike, where the integrator's located state is kept
    np.testing.assert_allclose(np.diff(nominal.t[:-1]), 1e-3, rtol=1e-9)
    assert nominal.t[-1] == raw.t[-1] and np.array_equal(nominal.x[:, -1], raw.x[:, -1])


def test_singular_is_located_where_det_beta_crosses_the_tolerance():
    # along the nominal step |det beta| falls from 0.2312 to 0.2297 in the first ms: 0.23 is crossed
    r = em.run_embedding(singular_tol=0.23)
    assert r.status == "singular", r.message
    assert r.events[-1].name == "singular" and r.events[-1].t == r.t[-1] and 1e-3 < r.t[-1] < 1.3e-3
    # located within ~1e-9 s (two 1000-fold refinements of a 1 ms step); |d det beta/dt| ~ 1 N m/rad/s
    assert abs(r.decoupling[-1]) == pytest.approx(0.23, abs=1e-8)
    assert np.all(np.abs(r.decoupling[:-1]) > 0.23)
    # the step budget runs out while the crossing is being located: still singular, located less sharply
    short = em.run_embedding(singular_tol=0.23, max_steps=500)
    assert short.status == "singular" and short.stats["accepted"] == 500
    assert 1e-3 < short.t[-1] <= r.t[-1]


def test_leaving_the_tabulated_hip_range_is_located_and_diverges(ctl):
    r = em.run_embedding(dq0=[1.5, -7.9128, 4.8934, 4.8934])
    assert r.status == "diverged" and "left the tabulated range" in r.message
    assert r.q[1, -1] == pytest.approx(ctl.coords.q2_range[1], abs=1e-9)    # located on the guard (~1e-15)
    assert np.all(r.q[1, :-1] < ctl.coords.q2_range[1])


def test_bad_sampling_is_rejected():
    with pytest.raises(ParameterError, match="sample_step"):
        em.run_embedding(sample_step=-1e-3)
    with pytest.raises(ParameterError, match="exceeds the bound"):
        em.run_embedding(sample_step=1e-9)        # 5e8 samples in 0.5 s: more than the steps bound + 1


def test_run_embedding_rejects_unknown_options():
    with pytest.raises(ParameterError, match="unknown option"):
        em.run_embedding(gain=100)


# ----------------------------------------------------------------------------- regression refit


def test_refit_is_a_constraint_set_that_simulate_step_runs(nominal, model):
    refit = em.refit_constraints(nominal)
    assert refit.indices == (1, 2, 3)
    assert [f.degree for f in refit.functions] == [6, 5, 5]
    res = simulate_step(model, refit, Q0, [1.5, -7.9128, 4.8934, 4.8934], Gains.thesis(100.0), StopRule(),
                        t_max=0.5)
    assert res.status == "foot_strike", res.message
    cmp = em.compare_refit(refit, data=nominal)
    for k in ("q2", "q3", "q4"):
        assert len(cmp[k]["coef_thesis"]) == len(cmp[k]["coef_refit"])
        assert cmp[k]["max_diff"] >= cmp[k]["max_diff_overlap"]
    # the embedding keeps q4 - q3 = 0.4 exactly, and so does its regression (as (4.25)-(4.26) do)
    assert cmp["q4_minus_q3"]["refit_min"] == pytest.approx(0.4, abs=1e-9)
    assert cmp["q4_minus_q3"]["thesis_min"] == pytest.approx(0.4, abs=1e-5)
    assert C.preset("regression")[1].degree == 6
