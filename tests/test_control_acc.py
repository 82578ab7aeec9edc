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
