"""The hybrid simulator: controller plug-ins, the general phase variable, statuses, walking.

Physics checks: energy conservation of a passive swing, the exact linear error
dynamics of feedback linearization with a general phase (an analytic solution),
the Python slow path against the compiled controller, the compass gait's limit
cycle against an independent derivation (tests/compass_gait_reference.py), the
vectorized ground reaction against the per-state one, and the contact statuses.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from compass_gait_reference import CompassGait

import underwalk as uw
from underwalk import constraints as C
from underwalk.control import Passive, PythonController, VirtualConstraintController
from underwalk.control.actuators import HeldTorque
from underwalk.hybrid import PhaseSimulator, Settings
from underwalk.hybrid.walk import Walker, walk
from underwalk.model import contact
from underwalk.scenario import load_scenario
from underwalk.sim import Gains, StopRule
from underwalk.walking import walker_from_scenario

CG_STOP = StopRule(strike_distance=0.05, scuff="ignore", hip_min=0.5)


@pytest.fixture(scope="module")
def cg():
    return uw.robots.compass_gait()


@pytest.fixture(scope="module")
def ctu():
    return uw.robots.four_link_ctu()


def _ref_to_chain(x):
    """Reference (st, sw, dst, dsw), absolute leg angles -> chain (theta1, theta2) = (st, pi + sw - st)."""
    st, sw, dst, dsw = x
    return np.array([st, math.pi + sw - st]), np.array([dst, dsw - dst])


def test_passive_swing_conserves_energy(ctu):
    # no guards, zero torque: K + P is a first integral; rtol = atol = 1e-11 bounds the drift over 0.5 s
    # to about 1e-8 of the energy scale (RK45 error per unit time ~ tol, no systematic growth over 300 steps).
    # The zero torque is the sampled loop's held torque at zero (a lossless actuator): the same compiled
    # integrator and 4-link model as Passive(ctu), bit for bit, in a kernel the sampled-loop tests compile
    # anyway; Passive's own (model-independent) template walks the compass gait below
    ph = PhaseSimulator(ctu, HeldTorque(ctu), [], Settings(rtol=1e-11, atol=1e-11, max_step=2e-3))
    q0 = np.array([0.2, 2.9, -0.3, 0.4])
    dq0 = np.array([1.0, -2.0, 0.5, 1.5])
    run = ph.run(q0, dq0, 0.5)
    assert run.status == "time_limit"
    E = np.array([ctu.total_energy(run.x[:4, j], run.x[4:, j]) for j in range(run.t.size)])
    scale = abs(ctu.kinetic_energy(q0, dq0)) + abs(ctu.potential_energy(q0))
    assert np.max(np.abs(E - E[0])) < 1e-8 * scale
    assert np.all(run.tau == 0.0)


def test_general_phase_error_dynamics_are_exactly_linear(ctu):
    # with theta = c . q (c not a unit vector) the closed loop makes e'' + k2 e' + k1 e = 0 exactly, so the
    # outputs follow the analytic solution; the bound is the integrator's (rtol 1e-10) times the error scale
    cset = C.preset("lagrange4")
    c = np.array([1.0, 0.0, 0.5, 0.0])       # theta = q1 + q3 / 2 (a stance-leg-like angle)
    omega = 20.0
    ctrl = VirtualConstraintController(ctu, cset, Gains.poles(omega, 1.0), phase=c)
    stop = StopRule(foot_strike=False, scuff="ignore", q1_reverse=False)
    from underwalk.hybrid import stop_guards

    ph = PhaseSimulator(ctu, ctrl, stop_guards(ctu, stop), Settings(rtol=1e-10, atol=1e-10))
    q0 = np.array([-0.12, 3.56, -0.18, 0.22])
    dq0 = np.array([1.5, -7.9, 4.9, 4.9])
    run = ph.run(q0, dq0, 0.08)
    assert run.status == "time_limit"
    th0 = c @ q0
    phi, dphi, _ = cset.evaluate(th0)
    e0 = q0[[1, 2, 3]] - phi
    de0 = dq0[[1, 2, 3]] - dphi * (c @ dq0)
    t = run.t
    # critically damped: e = (e0 + (de0 + omega e0) t) exp(-omega t)
    expect = (e0[:, None] + (de0 + omega * e0)[:, None] * t) * np.exp(-omega * t)
    assert np.max(np.abs(run.error - expect)) < 1e-7 * max(1.0, np.abs(e0).max(), np.abs(de0).max() / omega)
    # and the controller called outside the simulator gives the simulator's torques
    j = t.size // 2
    assert np.array_equal(ctrl(t[j], run.x[:4, j], run.x[4:, j]), run.tau[:, j])


def test_python_controller_matches_compiled(ctu):
    # the slow path (a Python callable) drives the same integrator: the same trajectory to round-off
    # propagated over one step (1e-9 rad, far above 1e-15 per evaluation, far below any physical effect)
    cset = C.preset("lagrange4")
    ctrl = VirtualConstraintController(ctu, cset, Gains.poles(60.0))
    py = PythonController(ctu, lambda t, q, dq: ctrl(t, q, dq), name="wrapped")
    stop = StopRule()
    from underwalk.hybrid import stop_guards

    q0 = np.array([-0.1213, 3.5612, -0.1812, 0.2188])
    dq0 = np.array([1.5, -7.9128, 4.8934, 4.8934])
    a = PhaseSimulator(ctu, ctrl, stop_guards(ctu, stop)).run(q0, dq0, 0.25)
    b = PhaseSimulator(ctu, py, stop_guards(ctu, stop)).run(q0, dq0, 0.25)
    assert a.status == b.status == "foot_strike"
    assert abs(a.t[-1] - b.t[-1]) < 1e-9
    assert np.max(np.abs(a.x[:, -1] - b.x[:, -1])) < 1e-7


def test_compass_gait_limit_cycle_matches_reference(cg):
    # the passive compass gait from the textbook start converges to the period-1 gait of an independent
    # derivation (Goswami's closed-form model and impact map, scipy). Both integrate at tight tolerances;
    # 1e-6 covers the two integrators' errors and the remaining transient after 60 steps (contraction ~0.5/step)
    ref = CompassGait()
    xs, info = ref.fixed_point()
    q_ref, dq_ref = _ref_to_chain(xs)
    slope = ref.slope
    settings = Settings(rtol=1e-11, atol=1e-11, max_step=1e-2)
    w = walk(cg, Passive(cg), np.array([0.0, math.pi]), np.array([0.4, -2.4]), stop=CG_STOP, steps=60,
             settings=settings, slope=slope, mu=1.0)
    assert w.status == "completed", w.message
    last = w.steps[-1]
    assert np.allclose(last.post_impact_q, q_ref, atol=1e-6)
    assert np.allclose(last.post_impact_dq, dq_ref, atol=1e-6)
    # the stance foot advances down the slope by one step length per step
    sf = w.stance_foot[:, w.step == 59][:, 0] - w.stance_foot[:, w.step == 58][:, 0]
    assert abs(math.hypot(*sf) - last.step_length) < 1e-9 * 10
    assert abs(math.atan2(-sf[1], sf[0]) - slope) < 1e-9
    # impacts lose energy; the slope gives it back each step (periodic orbit)
    assert all(s.impact_loss > 0 for s in w.steps)


def test_ground_reaction_along_matches_per_state(ctu):
    rng = np.random.default_rng(3)
    q = rng.uniform(-0.5, 0.5, (4, 7)) + np.array([[0.0], [math.pi], [0.0], [0.0]])
    dq = rng.normal(0, 2, (4, 7))
    tau = rng.normal(0, 5, (3, 7))
    ddq = np.stack([ctu.forward_dynamics(q[:, j], dq[:, j], tau[:, j]) for j in range(7)], axis=1)
    F = contact.ground_reaction_along(ctu, q, dq, ddq, slope=0.1)
    for j in range(7):
        ref = contact.ground_reaction(ctu, q[:, j], dq[:, j], tau[:, j], slope=0.1)
        # the same Newton-Euler sum in another order: round-off of the 100 N scale
        assert np.allclose(F[:, j], ref, rtol=1e-12, atol=1e-10)


def test_contact_statuses(cg):
    start = (np.array([0.0, math.pi]), np.array([0.4, -2.4]))
    # a tiny friction coefficient: the stance foot slips at once (the passive gait needs |Ft/Fn| ~ 0.05-0.2)
    w = walk(cg, Passive(cg), *start, stop=CG_STOP, steps=3, slope=0.0525, mu=1e-3)
    assert w.status == "slip" and "friction ratio" in w.message
    # friction enough for stance but not for the impact: the impulse ratio of this gait is ~0.2-0.4
    w = walk(cg, Passive(cg), *start, stop=CG_STOP, steps=3, slope=0.0525, mu=0.15, check_stance=False)
    assert w.status == "impact_slip"
    assert w.steps_completed == 0


def test_walk_bounds_and_messages(cg):
    with pytest.raises(uw.ParameterError, match="steps"):
        walk(cg, Passive(cg), [0.0, math.pi], [0.4, -2.4], stop=CG_STOP, steps=0)
    with pytest.raises(uw.ParameterError, match="foot_strike"):
        Walker(cg, Passive(cg), StopRule(foot_strike=False))
    with pytest.raises(uw.ParameterError, match="symmetric"):
        Walker(uw.robots.acrobot(), Passive(uw.robots.acrobot()), CG_STOP)


def test_tiny_time_limit_and_overflow_statuses(ctu, monkeypatch):
    cset = C.preset("lagrange4")
    from underwalk.sim import simulate_step

    q0 = np.array([-0.1213, 3.5612, -0.1812, 0.2188])
    dq0 = np.array([1.5, -7.9128, 4.8934, 4.8934])
    r = simulate_step(ctu, cset, q0, dq0, Gains.thesis(100.0), t_max=1e-300)
    assert r.status == "time_limit"
    monkeypatch.setenv("UNDERWALK_MAX_GAIN", "1e308")     # past the bound on purpose: an overflow inside the step
    r = simulate_step(ctu, cset, q0, dq0, Gains.thesis(1e300))
    assert r.status == "diverged", r.message
    assert "singular" not in r.message


def test_walk_scenario_compass_gait_and_thesis():
    setup = walker_from_scenario(load_scenario("compass-gait"), steps=5)
    res = setup.run()
    assert res.status == "completed" and res.steps_completed == 5
    d = res.summary()
    assert len(d["steps"]) == 5 and d["steps"][0]["post_impact_q"] is not None
    # a thesis gait: it ends with a named status and a message, whatever it is
    res = walker_from_scenario(load_scenario("thesis-lagrange4"), steps=3).run()
    assert res.status in uw.sim.STATUSES and res.message


def test_dop853_and_dp5_converge_to_the_same_strike(ctu):
    # both integrators with their dense outputs locate the foot strike; errors shrink with the tolerance
    # (the reference is DOP853 at rtol 1e-13): DP5 at 1e-9 within 1e-10 s, DOP853 at 1e-9 within 1e-11 s
    # (its 8th order: measured 4e-13), and the error falls by >= 10x from rtol 1e-7 to 1e-10 for each
    cset = C.preset("lagrange4")
    ctrl = VirtualConstraintController(ctu, cset, Gains.thesis(100.0))
    from underwalk.hybrid import stop_guards

    guards = stop_guards(ctu, StopRule(hip_min=0.3))
    q0 = np.array([-0.1213, 3.5612, -0.1812, 0.2188])
    dq0 = np.array([1.5, -7.9128, 4.8934, 4.8934])

    def t_end(method, tol):
        run = PhaseSimulator(ctu, ctrl, guards, Settings(rtol=tol, atol=tol, max_step=1.0, method=method)).run(
            q0, dq0, 0.25)
        assert run.status == "foot_strike"
        return run.t[-1], run.stats["nfev"]

    ref, _ = t_end("DOP853", 1e-13)
    errs = {m: [abs(t_end(m, tol)[0] - ref) for tol in (1e-7, 1e-10)] for m in ("DP5", "DOP853")}
    assert abs(t_end("DP5", 1e-9)[0] - ref) < 1e-10
    assert abs(t_end("DOP853", 1e-9)[0] - ref) < 1e-11
    for m, (coarse, fine) in errs.items():
        assert fine < coarse / 10, (m, coarse, fine)
    # without a step cap DOP853 needs fewer evaluations at rtol 1e-9 (measured 460 against 727)
    assert t_end("DOP853", 1e-9)[1] < t_end("DP5", 1e-9)[1]
    assert Settings().integrator == "DP5" and Settings(rtol=1e-11, atol=1e-11).integrator == "DOP853"


def test_thesis_walks_section_is_consistent():
    # the stance checks only ever end a walk earlier on the same trajectory: never more steps with them
    from underwalk.report.walking import thesis_walks

    rows = thesis_walks(steps=4)
    assert len(rows) == 3 * 4 * 2 * 2
    by = {}
    for r in rows:
        assert r["status"] in uw.sim.STATUSES or r["status"] == "completed"
        assert 0 <= r["steps"] <= 4 and r["message"]
        by.setdefault((r["scenario"], r["dq1"], r["gain"]), {})[r["stance_checks"]] = r["steps"]
    assert all(v[True] <= v[False] for v in by.values())


PD_TEMPLATE = '''
import numpy as np
from numba import njit

REUSES_MODEL = False


@njit(cache=True)
def make_work(cd):
    return (np.empty(1),)


@njit(cache=True)
def n_outputs(cd):
    return 0


@njit(cache=True)
def control(t, x, cd, ws, D, h, tau):
    idx, ref, kp, kd = cd
    for a in range(idx.shape[0]):
        tau[a] = kp[0] * (ref[a] - x[idx[a]]) - kd[0] * x[N + idx[a]]
    return 1.0


@njit(cache=True)
def outputs(t, x, cd, ws, y, dy):
    return np.nan
'''


def test_user_template_controller_matches_python(ctu, tmp_path):
    # a user's compiled PD controller (a template file) and the same law in Python drive the same trajectory:
    # the same arithmetic, so the states agree to round-off propagated over 0.3 s (1e-9)
    from underwalk.control import TemplateController

    path = tmp_path / "my_pd.py"
    path.write_text(PD_TEMPLATE)
    idx = np.array(ctu.actuated_indices, dtype=np.int64)
    ref = np.array([3.0, -0.1, 0.1])
    kp, kd = 50.0, 5.0
    ctrl = TemplateController(ctu, path, (idx, ref, np.array([kp]), np.array([kd])))
    py = PythonController(ctu, lambda t, q, dq: kp * (ref - q[idx]) - kd * dq[idx])
    q0 = np.array([0.05, 3.1, -0.05, 0.1])
    dq0 = np.zeros(4)
    assert np.allclose(ctrl(0.0, q0, dq0), py(0.0, q0, dq0), rtol=0, atol=1e-12)
    runs = [PhaseSimulator(ctu, c, [], Settings(rtol=1e-10, atol=1e-10)).run(q0, dq0, 0.3) for c in (ctrl, py)]
    assert runs[0].status == runs[1].status == "time_limit"
    assert np.max(np.abs(runs[0].x[:, -1] - runs[1].x[:, -1])) < 1e-9
    with pytest.raises(uw.ParameterError, match="no such file"):
        TemplateController(ctu, tmp_path / "missing.py", ())


def test_a_template_that_breaks_its_refcount_free_promise_gets_one_message(ctu, tmp_path):
    # REFCOUNT_FREE = True compiles the integrator's hot path without reference counts, where numba cannot
    # allocate: a control() that does is refused at its first run with one message naming the file and the
    # promise (not numba's page of typing errors)
    from underwalk.control import TemplateController

    src = PD_TEMPLATE.replace("REUSES_MODEL = False", "REUSES_MODEL = False\nREFCOUNT_FREE = True")
    src = src.replace("@njit(cache=True)\ndef control", "@njit(cache=True, inline=\"always\")\ndef control")
    src = src.replace("    idx, ref, kp, kd = cd\n", "    idx, ref, kp, kd = cd\n    scratch = np.empty(idx.shape[0])\n")
    src = src.replace("x[N + idx[a]]\n", "x[N + idx[a]]\n        scratch[a] = tau[a]\n")
    assert "scratch[a] = tau[a]" in src and "REFCOUNT_FREE = True" in src
    path = tmp_path / "my_pd_alloc.py"
    path.write_text(src)
    idx = np.array(ctu.actuated_indices, dtype=np.int64)
    ctrl = TemplateController(ctu, path, (idx, np.zeros(3), np.array([50.0]), np.array([5.0])))
    with pytest.raises(uw.ConfigError, match=r"my_pd_alloc\.py: numba cannot compile it.*REFCOUNT_FREE = True"):
        PhaseSimulator(ctu, ctrl, [], Settings()).run(np.array([0.05, 3.1, -0.05, 0.1]), np.zeros(4), 0.1)


def test_overflowing_start_ends_at_once(cg):
    # dq = 1e308 squares to inf in the first evaluation: the phase ends as diverged at t = 0 (it used to spin on
    # a NaN step size); the walk reports that, not a stance-check status computed from non-finite forces
    ph = PhaseSimulator(cg, Passive(cg), [], Settings())
    run = ph.run([0.0, math.pi], [1e308, 0.0], 1.0)
    assert run.status == "diverged" and run.code == 9
    w = walk(cg, Passive(cg), [0.0, math.pi], [1e308, 0.0], stop=CG_STOP, steps=2, mu=1.0)
    assert w.status == "diverged" and "non-finite" in w.message


def test_three_link_walker_scenario_walks_its_book_gait():
    # the book's example (Westervelt et al. 2007) through the scenario file, with its finite-time controller:
    # steps switch at q1 = pi/8 with both feet down, so every step is 2 r sin(pi/8) long (r = 1; to the
    # constraint error left at the switch, ~1e-9 rad: bound 1e-7 m), the stance is valid with mu = 1 (the tree's
    # ground reaction), and the demo's
    # pre-impact velocity omega1 = 1.55 rad/s is (to the 3 digits the book gives) that of the periodic gait:
    # the walk started from it stays within 0.05 % of it
    res = walker_from_scenario(load_scenario("three-link-walker"), steps=12).run()
    assert res.status == "completed", res.message
    for s in res.steps:
        assert abs(s.step_length - 2 * math.sin(math.pi / 8)) < 1e-7
        assert s.min_normal_force > 0 and s.max_friction_ratio < 1.0
        assert abs(s.pre_impact_dq[0] - 1.55) < 5e-4 * 1.55
    assert 1.0 < res.steps[-1].duration < 1.3


def test_finite_time_law_is_the_closed_loop_error_dynamics(ctu):
    # with the finite-time law the outputs obey e'' = psi(e, eps e') / eps^2 exactly: integrate that scalar ODE
    # independently (scipy, rtol 1e-12) from the same initial errors and compare (bound: the simulator's rtol
    # 1e-10 times the error scale; with alpha = 0.9 the settling time of a 0.02 rad error is ~0.7 s, longer than
    # this 0.15 s phase, so only the law is checked here)
    from scipy.integrate import solve_ivp

    from underwalk.hybrid import stop_guards

    alpha, eps = 0.9, 0.1
    cset = C.preset("lagrange4")
    ctrl = VirtualConstraintController(ctu, cset, Gains.thesis(1.0), finite_time=(alpha, eps))
    stop = StopRule(foot_strike=False, scuff="ignore", q1_reverse=False)
    # start 0.02 rad off the constraints with matching velocities plus 0.1 rad/s
    th0, dth0 = -0.12, 1.5
    phi, dphi, _ = cset.evaluate(th0)
    q0 = np.r_[th0, phi + 0.02]
    dq0 = np.r_[dth0, dphi * dth0 + 0.1]
    run = PhaseSimulator(ctu, ctrl, stop_guards(ctu, stop), Settings(rtol=1e-10, atol=1e-10)).run(q0, dq0, 0.15)
    assert run.status == "time_limit"

    def psi(x1, x2):
        phi = x1 + np.sign(x2) * abs(x2) ** (2 - alpha) / (2 - alpha)
        return -np.sign(x2) * abs(x2) ** alpha - np.sign(phi) * abs(phi) ** (alpha / (2 - alpha))

    for a in range(3):
        e0, de0 = run.error[a, 0], run.derror[a, 0]
        ref = solve_ivp(lambda t, z: [z[1], psi(z[0], eps * z[1]) / eps ** 2], (0, run.t[-1]), [e0, de0],
                        t_eval=run.t, rtol=1e-12, atol=1e-14, method="DOP853")
        assert np.max(np.abs(ref.y[0] - run.error[a])) < 1e-7 * max(1.0, abs(e0))
        assert abs(run.error[a, -1]) < 0.5 * abs(e0)          # and it is converging
    with pytest.raises(uw.ParameterError, match="alpha"):
        VirtualConstraintController(ctu, cset, Gains.thesis(1.0), finite_time=(1.5, 0.1))


def test_a_foot_on_the_ground_at_the_start_is_not_a_scuff(ctu):
    # after an impact the new swing foot sits on the ground to round-off (1e-16 m below it, say); only a start
    # clearly below the ground (beyond the 1 nm margin) is a scuff at t = 0
    from underwalk.hybrid import Guard

    scuff = [Guard("scuff", "foot_height", -1, "stop", "scuff", 0.0, "behind", 0.05, at_start=2)]
    ph = PhaseSimulator(ctu, HeldTorque(ctu), scuff, Settings())      # zero torque (see the energy test)
    q = np.array([-0.1136, 3.5555, -0.1974, 0.2026])
    for depth, expect in ((1e-13, "time_limit"), (1e-6, "scuff")):
        # lower the whole robot's swing foot by moving the stance angle a little: find q1 with foot height -depth
        from scipy.optimize import brentq

        def h(a, d=depth):
            qq = q.copy()
            qq[0] = a
            return ctu.foot_position(qq)[1] + d
        a0 = brentq(h, -0.3, 0.1)
        qq = q.copy()
        qq[0] = a0
        run = ph.run(qq, np.zeros(4), 1e-3)
        assert run.status == expect, (depth, run.status)
    with pytest.raises(uw.ParameterError, match="overflow"):
        ctu.forward_dynamics(q, [1e200, 0, 0, 0])
