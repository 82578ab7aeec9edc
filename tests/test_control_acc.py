"""The virtual-constraint controller's own accelerations are the plant's.

Where the plant is the controller's model, the simulator takes the closed loop's accelerations from
the controller (``control_acc`` of ``underwalk/control/_vc_template.py``) instead of solving
D ddq + h = B tau a second time. That is exact in exact arithmetic; here it is checked in floating
point against the plant's equations (their residual), against the plant's own solve
(``Model.forward_dynamics``, an unrolled Cholesky factorization), and along a simulated step against
a run forced through that solve.
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from underwalk import robots
from underwalk.control.constraint import VirtualConstraintController
from underwalk.hybrid import PhaseSimulator, Settings, stop_guards
from underwalk.scenario import load_scenario
from underwalk.sim import Gains
from underwalk.sim.simulate import StopRule

EPS = np.finfo(float).eps

CASES = {
    # the thesis's 4-link (motors on its joints), theta = q1 and a theta that is not one coordinate
    "ctu": ("thesis-lagrange4", "ctu", None),
    "ctu, theta = q1 + q3/2": ("thesis-lagrange4", "ctu", np.array([1.0, 0.0, 0.5, 0.0])),
    # the three-link walker: a motor map (the hip motor pushes against the torso), B[act] not the identity
    "three-link": ("three-link-walker", "three-link-walker", None),
}


def _setup(case):
    scen, robot, c = CASES[case]
    sc = load_scenario(scen)
    model = robots.get(robot) if robot != "ctu" else sc.robot()
    cs = sc.constraints()
    k = len(model.actuated_indices)
    ctrl = VirtualConstraintController(model, cs, Gains.poles(40.0, 1.0, k), phase=c)
    return sc, model, ctrl


def _states(sc, model, ctrl, count, seed):
    """Random states about the scenario's start: q1 spread, the other angles near their constraints."""
    rng = np.random.default_rng(seed)
    q0 = np.array(sc.data["initial"]["q"], dtype=float)
    for _ in range(count):
        q = q0 + rng.normal(0.0, 0.15, model.n)
        dq = rng.uniform(-3.0, 3.0, model.n)
        yield q, dq


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_controllers_accelerations_solve_the_plants_equations(case):
    sc, model, ctrl = _setup(case)
    mod = ctrl._module()
    cd = ctrl._data_cached(model)
    ws = mod.make_work(cd)
    n, m = model.n, model.m
    D, h, tau, acc = np.empty((n, n)), np.empty(n), np.empty(m), np.empty(n)
    B = model.input_matrix()
    for q, dq in _states(sc, model, ctrl, 300, seed=zlib.crc32(case.encode())):
        x = np.r_[q, dq]
        mod.control(0.0, x, cd, ws, D, h, tau)
        # every walker's unactuated coordinate is free of motors, so the controller always hands them over
        assert mod.control_acc(cd, ws, acc)
        # the plant's own quantities, from the model's Python API (not the controller's work arrays)
        Dp, hp, Bu = model.mass_matrix(q), model.bias(q, dq), B @ tau
        # backward error: the residual of D ddq + h = B tau is a few roundings of its largest term (n terms a
        # row, each product and sum rounded once: 4 n eps of the magnitude, doubled for D, h's own rounding)
        scale = np.abs(Dp) @ np.abs(acc) + np.abs(hp) + np.abs(B) @ np.abs(tau)
        res = Dp @ acc + hp - Bu
        assert np.all(np.abs(res) <= 8 * n * EPS * scale), (case, res / scale)
        # forward error against the plant's own solve: the backward error times cond(D)
        ref = model.forward_dynamics(q, dq, tau)
        bound = 16 * n * EPS * np.linalg.cond(Dp) * max(np.abs(ref).max(), np.abs(np.linalg.solve(Dp, hp)).max())
        assert np.abs(acc - ref).max() <= bound, (case, np.abs(acc - ref).max(), bound)


@pytest.mark.parametrize("case", ["ctu", "three-link"])
def test_a_step_with_the_controllers_accelerations_is_the_step_with_the_plants_solve(case):
    # the same step, once as the simulator runs it (same model: the controller's accelerations) and once
    # forced through the plant's own solve; they differ by round-off carried along the step. The bound,
    # 1e-8 of the state's scale, is the integrator's tolerance (rtol 1e-10) times the ~100 steps' growth,
    # far above the 1e-15 difference per evaluation and far below the gait's features
    sc, model, ctrl = _setup(case)
    stop = StopRule(foot_strike=True, scuff="ignore", q1_reverse=False)
    settings = Settings(rtol=1e-10, atol=1e-10)
    a = PhaseSimulator(model, ctrl, stop_guards(model, stop), settings)
    b = PhaseSimulator(model, ctrl, stop_guards(model, stop), settings)
    assert a.same and b.same
    b.same = False            # the plant solves D ddq + h = B tau itself
    q0 = np.array(sc.data["initial"]["q"], dtype=float)
    dq0 = np.array(sc.data["initial"]["dq"], dtype=float)
    ra, rb = a.run(q0, dq0, 0.6), b.run(q0, dq0, 0.6)
    assert ra.status == rb.status
    assert ra.t.size > 50
    assert abs(ra.t[-1] - rb.t[-1]) <= 1e-8
    scale = max(1.0, np.abs(rb.x).max())
    assert np.abs(ra.x[:, -1] - rb.x[:, -1]).max() <= 1e-8 * scale
    assert np.abs(ra.tau[:, -1] - rb.tau[:, -1]).max() <= 1e-6 * max(1.0, np.abs(rb.tau).max())
    # and the runs did differ in how they got there (the controller's accelerations are not the solve's bits)
    assert not np.array_equal(ra.x, rb.x)


def _pendubot():
    """A 2-link chain with its motor on the first joint and the second joint free: the constrained
    coordinate is q1 and the free one q2, the other way round from every walker, so the controller's
    constants of the build (the model's ACTUATED = (0,), the free coordinate u = 1) are not the usual ones."""
    from underwalk.constraints.cset import ConstraintSet
    from underwalk.constraints.polynomial import Polynomial
    from underwalk.model import Model
    from underwalk.model.chain import Coordinates
    from underwalk.model.params import ChainParams, Link

    params = ChainParams((Link(1.0, 1.0, 0.5, 0.083, "link1"), Link(2.0, 1.0, 1.0, 0.33, "link2")), 9.81,
                         actuated=(True, False))
    model = Model(params, Coordinates((0, 1), ("q1", "q2"), "chain"), name="pendubot")
    phi = Polynomial([0.1, 0.5, -0.2], (-3.0, 3.0))          # q1 = 0.1 + 0.5 q2 - 0.2 q2^2
    cs = ConstraintSet({0: phi}, phase_index=1, n=2)
    return model, phi, VirtualConstraintController(model, cs, Gains.poles(30.0, 1.0, 1))


def test_the_controller_enforces_its_error_dynamics_with_the_motor_on_the_first_joint():
    model, phi, ctrl = _pendubot()
    assert model.actuated_indices == (0,) and ctrl.u == 1
    k1, k2 = ctrl.gains.k1[0], ctrl.gains.k2[0]
    rng = np.random.default_rng(5)
    for _ in range(200):
        q = rng.uniform(-1.5, 1.5, 2)
        dq = rng.uniform(-3.0, 3.0, 2)
        tau = ctrl(0.0, q, dq)                      # the compiled controller, through its public call
        ddq = model.forward_dynamics(q, dq, tau)    # the plant's own solve, not the controller's arithmetic
        th, dth, ddth = q[1], dq[1], ddq[1]
        p0, p1, p2 = float(phi(th)), float(phi.d1(th)), float(phi.d2(th))
        e, de = q[0] - p0, dq[0] - p1 * dth
        dde = ddq[0] - p2 * dth * dth - p1 * ddth
        resid = dde + k2 * de + k1 * e
        # exact in exact arithmetic; in floating point a few roundings of the largest term, times the
        # mass matrix's condition number (the plant's solve)
        scale = abs(ddq[0]) + abs(p2) * dth * dth + abs(p1 * ddth) + k2 * abs(de) + k1 * abs(e)
        cond = np.linalg.cond(model.mass_matrix(q))
        assert abs(resid) <= 64 * EPS * cond * scale, (q, dq, resid, scale)


def test_a_phase_on_the_first_joints_constraint_stays_on_it():
    # from a state on the constraint (e = de = 0), the closed loop keeps e = 0 up to the integrator's error;
    # the simulator's torques are the controller's at the stored states
    model, phi, ctrl = _pendubot()
    ph = PhaseSimulator(model, ctrl, [], Settings(rtol=1e-10, atol=1e-10))
    q2, dq2 = 0.4, -0.8
    q0 = np.array([float(phi(q2)), q2])
    dq0 = np.array([phi.d1(q2) * dq2, dq2])
    run = ph.run(q0, dq0, 1.0)
    assert run.status == "time_limit" and run.t.size > 20
    q, dq = run.x[:2], run.x[2:]
    e = q[0] - np.array([float(phi(v)) for v in q[1]])
    assert np.abs(e).max() <= 1e-7                   # rtol 1e-10 over ~100 steps, far below any motion here
    assert np.abs(run.error[0]).max() <= 1e-7        # the simulator's own output says the same
    for j in range(0, run.t.size, 7):
        ref = ctrl(run.t[j], q[:, j], dq[:, j])
        assert np.allclose(run.tau[:, j], ref, rtol=1e-12, atol=1e-12)
