"""RABBIT at the choices of Westervelt, Grizzle, Koditschek 2003 (WGK), beside the numbers the paper reports.

The design: robot ``rabbit-hzd2003`` (WGK Table I), 1.05 m/s, Bezier degree 6, outputs the four actuated joints,
phase the linearized stance foot-to-hip angle, one optimizer start (about 10 s warm). The paper's numbers
(``PAPER``) are those a summary of the paper gives (docs/design.md, section "table2": Table II itself could not be
read here). Run ``python tests/test_design_table2.py`` to print the side-by-side table of docs/design.md.

WGK's RABBIT has its hip motors between the torso and each femur, and so has ``rabbit-hzd2003``: its swing femur's
motor pushes against the torso (``motor_against``), so the designer's torques, J and limits are on RABBIT's motors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from underwalk.design import Limits, design_gait
from underwalk.design.problem import chebyshev_nodes

#: the paper's numbers for its 1.05 m/s RABBIT design, as a summary of WGK 2003 gives them (not Table II itself)
PAPER = {"speed": 1.05, "free_parameters": 20, "delta_zero2": 0.638, "zeta_star": 979.0, "zeta_bound": 408.2,
         "peak_torque_stance_hip": 47.0, "peak_power_stance_hip": 267.0, "solve_time_s": 1240.0}

#: WGK's motors u = (stance knee, swing hip, swing knee, stance hip), the hips between the torso and each femur, as
#: generalized forces on our tree's actuated coordinates (q2 stance knee, q3 swing femur - stance femur, q4 swing
#: knee, q5 torso - stance femur): virtual work u_sh dq5 + u_swh (dq3 - dq5) gives Q3 = u_swh, Q5 = u_sh - u_swh.
#: Written here from the paper's motor placement, independently of the robot file's motor map.
WGK_B = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 1.0]])


def motor_rates(orbit) -> np.ndarray:
    """WGK's motor speeds (4, npts) [rad/s]: stance knee, swing femur - torso, swing knee, torso - stance femur."""
    dq = orbit.dq
    return np.vstack([dq[1], dq[2] - dq[4], dq[3], dq[4]])


def side_by_side(res) -> dict:
    """Our figures, named like ``PAPER``, measured on the 4x finer grid (torques are RABBIT's motor torques)."""
    p, o = res.problem, res.orbit
    od = p.orbit(res.x, p.dense(4 * p.N))
    u, rates = od.tau, motor_rates(od)
    return {"speed": o.speed, "free_parameters": p.nx - 1, "delta_zero2": o.delta_zero2, "zeta_star": o.zeta_star,
            "zeta_bound": float(np.max(o.V)) / o.delta_zero2, "J": o.cost,
            "step_length": o.step_length, "period": o.period, "nodes": p.N,
            "peak_torque_stance_hip": float(np.max(np.abs(u[3]))), "peak_torque_swing_hip": float(np.max(np.abs(u[1]))),
            "peak_torque_knees": [float(np.max(np.abs(u[0]))), float(np.max(np.abs(u[2])))],
            "peak_power_stance_hip": float(np.max(np.abs(u[3] * rates[3]))), "solve_time_s": res.solve_time_s}


@pytest.fixture(scope="module")
def rabbit():
    r = design_gait("rabbit-hzd2003", speed=1.05, degree=6, limits=Limits(max_torque=150.0), starts=1, progress=False)
    assert r.feasible, r.message
    return r


def test_the_same_problem_size_as_the_paper(rabbit):
    # degree 6, four outputs, two coefficients each fixed by impact invariance: 4 x 5 = 20 free coefficients (WGK's
    # count); our design vector adds the end of the step theta-
    assert rabbit.problem.nx - 1 == PAPER["free_parameters"]
    assert rabbit.orbit.speed == pytest.approx(PAPER["speed"], rel=1e-7)


def test_fixed_point_exists_and_is_stable_like_the_papers(rabbit):
    o = rabbit.orbit
    ours = side_by_side(rabbit)
    # WGK's existence and stability condition of the restricted map's fixed point: 0 < delta_zero^2 < 1 and
    # delta_zero^2 zeta-* > max V over the step (their 979.0 > 408.2)
    assert 0.0 < o.delta_zero2 < 1.0
    assert ours["zeta_star"] > ours["zeta_bound"]
    # not a tolerance of the method: the paper's gait is another local optimum (their solver DIRCOL, their
    # constraint set not ours), so only "the same kind of gait" is checked: measured 0.563 against 0.638,
    # 1083 against 979 and 450 against 408 (12 %, 11 %, 10 %); the bounds (25 %) say "the same order", no more
    assert o.delta_zero2 == pytest.approx(PAPER["delta_zero2"], rel=0.25)
    assert ours["zeta_star"] == pytest.approx(PAPER["zeta_star"], rel=0.25)
    assert ours["zeta_bound"] == pytest.approx(PAPER["zeta_bound"], rel=0.25)


def test_the_designers_torques_are_wgks_motor_torques(rabbit):
    # the robot file's motor map is the paper's motor placement
    p = rabbit.problem
    np.testing.assert_array_equal(p.Bact, WGK_B)
    # power is conserved through the map: the motors' powers sum to the generalized power Q . dq (virtual work),
    # to round-off of O(100 W) sums
    od = p.orbit(rabbit.x, p.dense(4 * p.N))
    P_motors = np.sum(od.tau * motor_rates(od), axis=0)
    P_joints = np.sum((WGK_B @ od.tau) * od.dq[1:], axis=0)
    assert np.max(np.abs(P_motors - P_joints)) <= 1e-10 * max(1.0, float(np.max(np.abs(P_joints))))
    # the designer's J is the quadrature of the motor torques squared over the step length (Clenshaw-Curtis
    # on the 4x finer grid against the design grid: both converge spectrally, agreement to 1e-6)
    s, w, _ = chebyshev_nodes(4 * p.N)
    dtds = abs(od.theta[-1] - od.theta[0]) / np.abs(od.dtheta)
    J = float(w @ (np.sum(od.tau ** 2, axis=0) * dtds)) / od.step_length
    assert J == pytest.approx(rabbit.orbit.cost, rel=1e-6)
    # the torque limit holds on the motors
    assert np.max(np.abs(od.tau)) <= 150.0 * (1 + 1e-9)


def _table(res) -> str:
    ours = side_by_side(res)
    rows = [("speed [m/s]", PAPER["speed"], ours["speed"]),
            ("free parameters", PAPER["free_parameters"], ours["free_parameters"]),
            ("delta_zero^2", PAPER["delta_zero2"], ours["delta_zero2"]),
            ("zeta-* (fixed point)", PAPER["zeta_star"], ours["zeta_star"]),
            ("lower bound max V / delta_zero^2", PAPER["zeta_bound"], ours["zeta_bound"]),
            ("J, on RABBIT's motors [N^2 m]", math.nan, ours["J"]),
            ("step length [m]", math.nan, ours["step_length"]),
            ("period [s]", math.nan, ours["period"]),
            ("peak torque, stance hip [N m]", PAPER["peak_torque_stance_hip"], ours["peak_torque_stance_hip"]),
            ("peak torque, swing hip [N m]", math.nan, ours["peak_torque_swing_hip"]),
            ("peak power, stance hip [W]", PAPER["peak_power_stance_hip"], ours["peak_power_stance_hip"]),
            ("solve time [s]", PAPER["solve_time_s"], ours["solve_time_s"])]
    out = [f"| {'quantity':<44} | {'WGK 2003':>9} | {'underwalk':>10} |", f"|{'-' * 46}|{'-' * 10}:|{'-' * 11}:|"]
    for name, a, b in rows:
        fa = "n/a" if isinstance(a, float) and math.isnan(a) else f"{a:.4g}"
        out.append(f"| {name:<44} | {fa:>9} | {b:>10.4g} |")
    knees = ", ".join(f"{v:.4g}" for v in ours["peak_torque_knees"])
    out.append(f"peak torques of the knees (stance, swing) [N m]: {knees}; design grid {ours['nodes']} nodes")
    return "\n".join(out)


if __name__ == "__main__":
    r = design_gait("rabbit-hzd2003", speed=1.05, degree=6, limits=Limits(max_torque=150.0), starts=1, progress=False)
    print(r.message)
    print(_table(r))
