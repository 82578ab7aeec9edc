"""Step simulation: controller exactness, zero dynamics, events, statuses, thesis trends."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from underwalk import constraints as C
from underwalk import robots
from underwalk.scenario import load_scenario
from underwalk.sim.simulate import Gains, Simulator, StopRule, project_velocities, simulate_step

Q0 = np.array([-0.1213, 3.5612, -0.1812, 0.2188])         # (4.27)
DQ0 = np.array([1.5, -7.9128, 4.8934, 4.8934])
Q_END = np.array([0.3390, 2.6787, -0.2, 0.2])


@pytest.fixture(scope="module")
def ctu():
    return robots.four_link_ctu()


@pytest.fixture(scope="module")
def l4():
    return C.preset("lagrange4")


def reference_accelerations(model, cset, gains, q, dq):
    """The controller written out again from thesis (4.3)-(4.9), in numpy, and the plant's response."""
    idx = list(cset.indices)
    D = model.mass_matrix(q)
    h = model.bias(q, dq)
    phi, dphi, ddphi = cset.evaluate(q[0])
    e = q[idx] - phi
    de = dq[idx] - dphi * dq[0]
    v = -np.array(gains.k1) * e - np.array(gains.k2) * de
    d1a = D[0, idx]
    ddq1 = -(d1a @ (ddphi * dq[0] ** 2 + v) + h[0]) / (D[0, 0] + d1a @ dphi)
    ddqa = ddphi * dq[0] ** 2 + dphi * ddq1 + v
    ddq = np.r_[ddq1, ddqa]
    tau = (D @ ddq + h)[idx]
    return ddq, tau, (D @ ddq + h)


def test_error_dynamics_follow_the_linear_ode_exactly(ctu, l4):
    # e'' + k2 e' + k1 e = 0 with distinct real roots: e(t) = A exp(r1 t) + B exp(r2 t).
    for gains in (Gains.thesis(100.0), Gains.poles(40.0, 0.7)):
        res = simulate_step(ctu, l4, Q0, DQ0, gains, StopRule(), t_max=0.25, rtol=1e-11, atol=1e-11)
        assert res.status == "foot_strike"
        k1, k2 = gains.k1[0], gains.k2[0]
        r = np.roots([1.0, k2, k1])
        e0, de0 = res.error[:, 0], res.derror[:, 0]
        # solve A + B = e0, r1 A + r2 B = de0 (complex roots for the underdamped case)
        A = (de0 - r[1] * e0) / (r[0] - r[1])
        B = e0 - A
        t = res.t
        exact = np.real(np.outer(A, np.exp(r[0] * t)) + np.outer(B, np.exp(r[1] * t)))
        # global integration error ~ 1e2 * rtol relative to the state scale (~10 rad/s)
        np.testing.assert_allclose(res.error, exact, atol=1e-8)


def test_controller_matches_thesis_equations_and_passive_torque_is_zero(ctu, l4):
    gains = Gains.thesis(100.0)
    res = simulate_step(ctu, l4, Q0, DQ0, gains, StopRule(), t_max=0.25)
    B = ctu.input_matrix()
    for j in range(0, res.t.size, 7):
        q, dq = res.q[:, j], res.dq[:, j]
        ddq_ref, tau_ref, gen = reference_accelerations(ctu, l4, gains, q, dq)
        np.testing.assert_allclose(res.tau[:, j], tau_ref, rtol=1e-9, atol=1e-9)
        # the plant driven by those torques has exactly the controller's accelerations ...
        np.testing.assert_allclose(ctu.forward_dynamics(q, dq, res.tau[:, j]), ddq_ref, rtol=1e-8, atol=1e-8)
        # ... and needs no torque on the passive pivot
        assert abs(gen[0]) < 1e-10 * max(1.0, np.abs(gen).max())
        np.testing.assert_allclose(gen, B @ tau_ref, atol=1e-10)


def test_closed_loop_q1_matches_zero_dynamics(ctu, l4):
    """On the manifold the motion is the 1-DOF zero dynamics. Since K does not depend on
    q1 (kinetic symmetry), sigma = d11 dq1 + d1a dq_a obeys sigma' = -G1: only D and G."""
    q0 = l4.posture(Q0[0])
    dq0 = project_velocities(l4, q0, DQ0)
    res = simulate_step(ctu, l4, q0, dq0, Gains.thesis(100.0), StopRule(), t_max=0.25,
                        rtol=1e-11, atol=1e-11)
    assert np.abs(res.error).max() < 1e-9

    def zero_dynamics(t, z):
        q1, sigma = z
        q = l4.posture(q1)
        _, dphi, _ = l4.evaluate(q1)
        D = ctu.mass_matrix(q)
        m = D[0, 0] + D[0, 1:] @ dphi
        return [sigma / m, -ctu.gravity_vector(q)[0]]

    D0 = ctu.mass_matrix(q0)
    sigma0 = D0[0] @ dq0
    ref = solve_ivp(zero_dynamics, (0, res.t[-1]), [q0[0], sigma0], rtol=1e-12, atol=1e-12,
                    dense_output=True)
    np.testing.assert_allclose(res.q[0], ref.sol(res.t)[0], atol=1e-8)


def test_compiled_integrator_agrees_with_scipy(ctu, l4):
    gains = Gains.thesis(100.0)
    res = simulate_step(ctu, l4, Q0, DQ0, gains, StopRule(foot_strike=False, scuff="ignore"),
                        t_max=0.1, rtol=1e-10, atol=1e-10)
    assert res.status == "time_limit" and res.t[-1] == pytest.approx(0.1, abs=1e-15)

    def f(t, x):
        ddq, _, _ = reference_accelerations(ctu, l4, gains, x[:4], x[4:])
        return np.r_[x[4:], ddq]

    ref = solve_ivp(f, (0, 0.1), np.r_[Q0, DQ0], method="DOP853", rtol=1e-12, atol=1e-12)
    # tolerance-normalised: both errors well inside 1e3 * rtol of the state scale
    np.testing.assert_allclose(res.x[:, -1], ref.y[:, -1], atol=1e-7 * np.abs(ref.y[:, -1]).max())


@pytest.mark.parametrize("tol", [0.0, 0.002])
def test_foot_strike_event_is_located_precisely(ctu, l4, tol):
    res = simulate_step(ctu, l4, Q0, DQ0, Gains.thesis(100.0), StopRule(strike_tolerance=tol), t_max=0.25)
    assert res.status == "foot_strike"
    ev = res.events[-1]
    assert ev.name == "foot_strike" and ev.t == res.t[-1]
    foot = ctu.foot_position(ev.x[:4])
    assert abs(foot[1] - tol) < 1e-9
    assert foot[0] >= 0.05
    assert ctu.foot_velocity(ev.x[:4], ev.x[4:])[1] < 0


def test_every_status_is_reachable(ctu, l4):
    g = Gains.thesis(100.0)
    statuses = {}
    statuses["foot_strike"] = simulate_step(ctu, l4, Q0, DQ0, g, t_max=0.25).status
    statuses["time_limit"] = simulate_step(ctu, l4, Q0, DQ0, g, t_max=0.05).status
    statuses["phase_end"] = load_scenario("thesis-acrobot").run().status
    statuses["scuff"] = load_scenario("thesis-lagrange").run().status
    # q1 turns back when the walker is launched too slowly
    slow = np.r_[0.05, DQ0[1:] * 0.0]
    statuses["fall"] = simulate_step(ctu, l4, l4.posture(Q0[0]), slow, g, StopRule(hip_min=0.3),
                                     t_max=2.0).status
    no_stop = StopRule(foot_strike=False, scuff="continue")
    diverged = simulate_step(ctu, C.preset("lagrange"), Q0, DQ0, g, no_stop, t_max=1.0)
    statuses["diverged"] = diverged.status
    assert diverged.t[-1] < 0.2 and np.all(np.isfinite(diverged.x))
    # a hip constraint whose slope makes d11 + d12 Phi' vanish at the start
    acro = robots.acrobot()
    q0 = np.array([0.1, 0.2])
    D = acro.mass_matrix(q0)
    slope = -D[0, 0] / D[0, 1]
    cset = C.ConstraintSet({1: C.Polynomial([q0[1] - slope * q0[0], slope], (-1.0, 1.0))})
    sing = simulate_step(acro, cset, q0, np.array([1.0, slope]), g.resized(1), StopRule(foot_strike=False),
                         t_max=1.0)
    statuses["singular"] = sing.status
    assert "decoupling" in sing.message
    assert statuses == {s: s for s in statuses}


def test_results_always_end_with_a_message(ctu, l4):
    res = simulate_step(ctu, l4, Q0, DQ0, Gains.thesis(100.0), t_max=0.05)
    assert res.status == "time_limit" and "t_max = 0.05" in res.message
    s = res.summary()
    for key in ("status", "message", "t_end", "step_length", "min_clearance", "misalignment",
                "peak_torque", "effort"):
        assert key in s


def test_thesis_trends(ctu):
    """Notes section 5: the simple Lagrange set scuffs mid-step, the 4-point set strikes,
    a higher dq1 ends sooner, gain 1000 gives a slightly longer 4-point step."""
    lag = load_scenario("thesis-lagrange").run(dq1=1.5, gain=100)
    assert lag.status == "scuff" and 0.05 < lag.t_end < 0.12
    assert lag.metrics()["step_length"] < 0.1            # feet overlap in mid-step
    sc4 = load_scenario("thesis-lagrange4")
    t = {dq1: sc4.run(dq1=dq1, gain=100) for dq1 in (0.5, 1.0, 1.5)}
    assert all(r.status == "foot_strike" for r in t.values())
    assert t[0.5].t_end > t[1.0].t_end > t[1.5].t_end
    g1000 = sc4.run(dq1=1.5, gain=1000)
    assert g1000.metrics()["step_length"] > t[1.5].metrics()["step_length"]
    reg = load_scenario("thesis-regression")
    r15, r2 = reg.run(dq1=1.5), reg.run(dq1=2.0)
    assert r15.status == r2.status == "foot_strike" and r2.t_end < r15.t_end
    # without the position stop the simple Lagrange set blows up (in bounded time)
    blow = load_scenario("thesis-lagrange").run(stop_overrides={"foot_strike": False, "scuff": "continue"},
                                                t_max=1.0)
    assert blow.status == "diverged" and 0.12 < blow.t_end < 0.2


def test_controller_model_mismatch_changes_the_run(ctu, l4):
    heavier = ctu.with_params(type(ctu.params)(
        tuple(type(k)(k.length, k.mass * 1.2, k.com, k.inertia, k.name) for k in ctu.params.links),
        ctu.params.gravity, ctu.params.actuated))
    exact = simulate_step(ctu, l4, Q0, DQ0, Gains.thesis(100.0), t_max=0.25)
    wrong = simulate_step(ctu, l4, Q0, DQ0, Gains.thesis(100.0), t_max=0.25, controller_model=heavier)
    assert wrong.status == "foot_strike"
    assert abs(wrong.t_end - exact.t_end) > 1e-4


def test_simulator_reuse_is_deterministic(ctu, l4):
    sim = Simulator(ctu, l4, Gains.thesis(100.0), StopRule(), t_max=0.25)
    a, b = sim.run(Q0, DQ0), sim.run(Q0, DQ0)
    np.testing.assert_array_equal(a.x, b.x)


def test_bad_simulation_input(ctu, l4):
    with pytest.raises(ValueError, match=r"t_max = -1"):
        simulate_step(ctu, l4, Q0, DQ0, Gains.thesis(100.0), t_max=-1)
    with pytest.raises(ValueError, match=r"q0 must have shape \(4,\)"):
        simulate_step(ctu, l4, Q0[:3], DQ0, Gains.thesis(100.0))
    with pytest.raises(ValueError, match=r"gains.k1\[0\] = -1.0"):
        Gains((-1.0,), (1.0,))
    with pytest.raises(ValueError, match="stop.scuff = 'maybe'"):
        StopRule(scuff="maybe")
    with pytest.raises(ValueError, match="one constraint per actuated joint"):
        simulate_step(ctu, C.ConstraintSet({1: C.Constant(3.0)}, n=2), Q0, DQ0, Gains.thesis(1.0))


def test_diverged_messages_say_why(ctu, l4):
    fast = simulate_step(ctu, l4, Q0, np.r_[1e6, DQ0[1:]], Gains.thesis(100.0), t_max=0.25)
    assert fast.status == "diverged" and "initial state already exceeds max_velocity" in fast.message
    stiff = simulate_step(ctu, l4, Q0, DQ0, Gains.thesis(1e9), t_max=0.25, max_points=5000)
    assert stiff.status == "diverged" and "too stiff for an explicit integrator" in stiff.message
    blow = load_scenario("thesis-lagrange").run(stop_overrides={"foot_strike": False, "scuff": "continue"},
                                                t_max=1.0)
    assert "velocities go to infinity" in blow.message
    over = load_scenario("thesis-lagrange4").run(stop_overrides={"foot_strike": False, "scuff": "continue"},
                                                 t_max=5.0)
    assert over.status == "fall" and "hip dropped below hip_min = 0.3 m" in over.message


def test_the_dop853_coefficients_are_scipys():
    # the integrator template reads DOP853's tables from a copy (underwalk/data/dop853.json) so that loading a
    # simulator does not import scipy.integrate: the copy must be scipy's, number for number
    import json
    from importlib import resources

    from scipy.integrate import DOP853

    tab = json.loads((resources.files("underwalk") / "data" / "dop853.json").read_text())
    for name in ("A", "B", "C", "E3", "E5", "A_EXTRA", "C_EXTRA", "D"):
        ref = np.asarray(getattr(DOP853, name), dtype=np.float64)
        assert np.array_equal(np.array(tab[name], dtype=np.float64), ref), name


def test_runs_that_differ_only_in_the_start_share_one_simulator():
    # Scenario.step_setup keeps the simulators it built by their settings: a loop over dq1 builds one
    sc = load_scenario("thesis-lagrange4")
    s1 = sc.step_setup(dq1=1.2)[0]
    assert sc.step_setup(dq1=1.4)[0] is s1
    assert sc.step_setup(dq1=1.2, gain=1000.0)[0] is not s1
    assert sc.step_setup(dq1=1.2, stop_overrides={"foot_strike": False})[0] is not s1
    assert sc.step_setup(dq1=1.2, t_max=0.2)[0] is not s1
    assert sc.step_setup(dq1=1.2, method="DOP853")[0] is not s1
    # sharing changes nothing: the same numbers as a fresh scenario's, after other runs on the shared one
    sc.run(dq1=0.9)
    a, b = sc.run(dq1=1.4), load_scenario("thesis-lagrange4").run(dq1=1.4)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.tau, b.tau) and a.summary() == b.summary()
    # bounded: a long sweep of gains keeps at most 32
    for g in np.linspace(100.0, 200.0, 40):
        sc.step_setup(dq1=1.2, gain=float(g))
    assert len(sc._sims) <= 32


def test_a_changed_copy_of_a_scenario_builds_its_own_simulator():
    # dataclasses.replace with other data (another robot) must not reuse the original's cached simulator
    import dataclasses

    sc = load_scenario("thesis-lagrange4")
    s1 = sc.step_setup(dq1=1.2)[0]
    data = copy.deepcopy(sc.data)
    data["scenario"]["robot"] = "four-link-ideal"
    other = dataclasses.replace(sc, data=data, _robot=None, _constraints=None)
    s2 = other.step_setup(dq1=1.2)[0]
    assert s2 is not s1 and s2.model is not s1.model and s2.model.name != s1.model.name
