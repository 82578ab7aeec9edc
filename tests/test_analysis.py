"""Periodic gaits: fixed point, Jacobian, basin and bifurcation (underwalk.analysis) against an independent reference.

The reference (tests/compass_gait_reference.py) is the passive compass gait of
Goswami et al. 1998 written from the literature with scipy; its Jacobian comes
from the variational equations and the saltation matrix, not from differences.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from compass_gait_reference import START, CompassGait

from underwalk.analysis import Section, fixed_point, jacobian
from underwalk.analysis.basin import basin, walk_steps
from underwalk.analysis.bifurcation import bifurcation, detect_period
from underwalk.errors import ParameterError, ShapeError

REF = CompassGait()                          # rtol 1e-11: the accurate reference
FAST = CompassGait(rtol=1e-9, atol=1e-10)    # for the many-step studies (basin, bifurcation)


def ramp_section(cg: CompassGait) -> Section:
    """Post-impact states of the reference: both toes on the ramp, st + sw = 2 slope."""
    return Section(lambda x: 2 * cg.slope - x[0] - x[1], gradient=lambda x: np.array([-1.0, -1.0, 0.0, 0.0]))


@pytest.fixture(scope="module")
def gait():
    return fixed_point(REF.step, START, ramp_section(REF))


@pytest.fixture(scope="module")
def reference_jacobian(gait):
    return REF.section_jacobian(gait.x)


# --------------------------------------------------------------------------- fixed point


def test_fixed_point_of_the_textbook_start_converges_and_is_stable(gait):
    assert gait.status == "converged", gait.message
    assert gait.stable is True
    # Goswami et al. 1998: a stable period-one gait at this small slope; the step is
    # shorter than the leg and lasts a fraction of a second
    assert 0.3 < gait.step_length < 1.0 and 0.3 < gait.period < 1.5
    assert gait.speed == pytest.approx(gait.step_length / gait.period, rel=1e-12)


def test_fixed_point_satisfies_the_map(gait):
    # the reference's own step, evaluated afresh: |P(x*) - x*| <= 1e-10 (the brief's bound)
    xn, status, _ = REF.step(gait.x)
    assert status == "ok"
    assert np.max(np.abs(xn - gait.x)) <= 1e-10
    assert gait.residual <= 1e-10
    # on the section
    assert abs(2 * REF.slope - gait.x[0] - gait.x[1]) <= 1e-14


def test_fixed_point_agrees_with_fsolve(gait):
    x_ref, info = REF.fixed_point(START)
    assert info["ier"] == 1, info["message"]
    # both solve the same map to a residual <= 1e-10; the distance between the
    # solutions is at most residual / (1 - max|lambda|) ~ 1e-10 / 0.4: allow 1e-9
    assert np.max(np.abs(gait.x - x_ref)) <= 1e-9


def test_dimension_reduction_eliminates_the_steepest_coordinate():
    sec = Section(lambda x: 0.1 * x[0] - 3.0 * x[2] + x[1] ** 2)
    x = np.array([0.3, 0.2, 0.5, -1.0])
    chart = sec.chart(x)
    assert chart.eliminated == 2 and chart.free == (0, 1, 3)
    y = np.array([0.4, -0.1, 2.0])
    xl, status = chart.lift(y, x)
    assert status == "ok"
    assert xl[[0, 1, 3]].tolist() == y.tolist()
    # g = 0 recovered to round-off (|dg/dx_2| = 3, so x_2 to ~1e-16)
    assert abs(sec.value(xl)) <= 1e-14


# --------------------------------------------------------------------------- Jacobian


def test_fd_multipliers_match_variational_saltation(gait, reference_jacobian):
    mu_fd = np.sort_complex(gait.multipliers)
    mu_ref = np.sort_complex(np.linalg.eigvals(reference_jacobian))
    # Richardson-extrapolated central differences: error O(h^4) + e/h with h ~ 5e-4 and the
    # map's noise e ~ 1e-11 (rtol 1e-11) -> about 1e-7 in the matrix; 1e-6 leaves a factor 10
    assert np.max(np.abs(mu_fd - mu_ref)) <= 1e-6
    assert np.max(np.abs(gait.jacobian.matrix - reference_jacobian)) <= 1e-6
    # the 4x4 map Jacobian has the same multipliers plus the trivial 0 (the flow direction),
    # and the monodromy matrix the same plus 1: three ways to the same numbers
    mu4 = np.linalg.eigvals(REF.map_jacobian(gait.x))
    assert np.min(np.abs(mu4)) <= 1e-10
    mono = np.linalg.eigvals(REF.monodromy(gait.x))
    assert np.min(np.abs(mono - 1)) <= 1e-8
    for mu in mu_ref:
        assert np.min(np.abs(mu4 - mu)) <= 1e-8 and np.min(np.abs(mono - mu)) <= 1e-8


def test_central_differences_converge_at_second_order(gait, reference_jacobian):
    # in the truncation-dominated range of h the plain central difference's error falls 4x per halving
    errs = []
    for h in (4e-3, 2e-3, 1e-3):
        J = jacobian(REF.step, gait.x, ramp_section(REF), h=h, richardson=False)
        errs.append(np.max(np.abs(J.matrix - reference_jacobian)))
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(3.5 < r < 4.5 for r in ratios), (errs, ratios)


def test_richardson_estimate_measures_the_plain_error(gait, reference_jacobian):
    J = jacobian(REF.step, gait.x, ramp_section(REF), h=2e-3)
    plain = jacobian(REF.step, gait.x, ramp_section(REF), h=2e-3, richardson=False)
    actual = np.max(np.abs(plain.matrix - reference_jacobian))
    # the estimate is |J(h) - J(2h)| / 3: exact for a pure h^2 error, so within a factor 1.5
    assert actual / 1.5 <= J.error_estimate <= 1.5 * actual
    # and the extrapolated matrix is far better than the plain one
    assert np.max(np.abs(J.matrix - reference_jacobian)) <= actual / 100


def affine_map(A, center, bound=np.inf, fail="fell"):
    """Synthetic step map on R^4 with the section x[3] = 0: y -> center + A (y - center)."""
    A = np.asarray(A, dtype=float)

    def step(x):
        y = x[:3]
        if np.max(np.abs(y - center)) > bound:
            return x, fail
        yn = center + A @ (y - center)
        return np.r_[yn, 0.0], "ok", {"period": 0.5, "step_length": 0.25}
    return step


FLAT = Section(lambda x: x[3], gradient=lambda x: np.array([0.0, 0.0, 0.0, 1.0]))


def test_affine_map_is_solved_exactly():
    A = np.array([[0.5, 0.2, 0.0], [-0.1, 0.3, 0.4], [0.0, 0.0, -0.7]])
    c = np.array([0.1, -0.2, 0.3])
    fp = fixed_point(affine_map(A, c), np.array([0.5, 0.5, 0.5, 0.0]), FLAT, max_move=10.0)
    assert fp.status == "converged"
    # Newton on an affine map: one step, then the residual is round-off
    assert fp.iterations == 1
    assert np.max(np.abs(fp.x[:3] - c)) <= 1e-12
    # central differences of an affine map are exact up to round-off / h (h ~ 5e-4)
    assert np.max(np.abs(fp.jacobian.matrix - A)) <= 1e-10
    assert np.allclose(np.sort_complex(fp.multipliers), np.sort_complex(np.linalg.eigvals(A)), atol=1e-10)
    assert fp.stable is True and fp.speed == pytest.approx(0.5)
    d = json.loads(json.dumps(fp.as_dict()))
    assert d["status"] == "converged" and len(d["multipliers"]) == 3
    assert all(len(pair) == 2 for pair in d["multipliers"])
    assert d["fixed_point"]["q"] == fp.q.tolist()


def test_unstable_verdict():
    A = np.diag([1.5, 0.2, 0.1])
    fp = fixed_point(affine_map(A, np.zeros(3)), np.array([0.1, 0.1, 0.1, 0.0]), FLAT)
    assert fp.status == "converged" and fp.stable is False
    assert fp.max_multiplier == pytest.approx(1.5, abs=1e-10)


def test_statuses():
    c = np.zeros(3)
    # a neutral direction (multiplier 1): no isolated fixed point
    fp = fixed_point(affine_map(np.diag([1.0, 0.5, 0.5]), c), np.array([0.1, 0.1, 0.1, 0.0]), FLAT)
    assert fp.status == "singular" and fp.stable is None
    # the step fails at the start
    fp = fixed_point(affine_map(np.eye(3) * 0.5, c, bound=0.01), np.array([0.1, 0.1, 0.1, 0.0]), FLAT)
    assert fp.status == "step_failed" and "fell" in fp.message
    # too few iterations for a nonlinear map
    fp = fixed_point(REF.step, START, ramp_section(REF), max_iter=1)
    assert fp.status == "max_iter" and fp.jacobian is None and len(fp.history) == 2
    fig = fp.plot()
    assert fig.axes


def test_bad_inputs_name_the_value():
    step = affine_map(np.eye(3) * 0.5, np.zeros(3))
    with pytest.raises(ShapeError, match="x0"):
        fixed_point(step, [0.1, np.nan, 0, 0], FLAT)
    with pytest.raises(ParameterError, match="tol"):
        fixed_point(step, [0.1, 0, 0, 0], FLAT, tol=-1)
    with pytest.raises(ParameterError, match="max_iter"):
        fixed_point(step, [0.1, 0, 0, 0], FLAT, max_iter=0)
    with pytest.raises(ParameterError, match="method"):
        jacobian(step, [0.1, 0, 0, 0], FLAT, method="complex")
    with pytest.raises(ParameterError, match="h ="):
        jacobian(step, [0.1, 0, 0, 0], FLAT, h=-1e-3)
    with pytest.raises(ShapeError, match="step map returned"):
        fixed_point(lambda x: x, [0.1, 0, 0, 0], FLAT)


# --------------------------------------------------------------------------- basin


def test_basin_of_a_contraction_is_the_box_where_the_map_is_defined():
    # the map contracts to 0 and fails outside max|y| <= 1: exactly the grid points inside walk
    step = affine_map(np.eye(3) * 0.5, np.zeros(3), bound=1.0)
    b = basin(step, np.zeros(4), FLAT, coords=(0, 2), span=(2.0, 2.0), n=(9, 9), steps=5, conv_tol=0.1)
    inside = (np.abs(b.offsets_j)[:, None] <= 1.0) & (np.abs(b.offsets_i)[None, :] <= 1.0)
    assert np.array_equal(b.steps_walked == 5, inside)
    assert np.all(b.steps_walked[~inside] == 0)
    assert b.fraction_walked == pytest.approx(inside.mean())
    # after 5 halvings |y| <= 1/32 < conv_tol wherever it walked
    assert np.array_equal(b.converged, inside)
    assert json.loads(json.dumps(b.as_dict()))["fraction_walked"] == b.fraction_walked
    assert b.plot().axes
    with pytest.raises(ParameterError, match="eliminates"):
        basin(step, np.zeros(4), FLAT, coords=(0, 3), span=(1, 1))
    with pytest.raises(ParameterError, match="at most"):
        basin(step, np.zeros(4), FLAT, coords=(0, 1), span=(1, 1), n=(1000, 1000))


def test_basin_of_the_compass_gait(gait):
    sec = ramp_section(FAST)
    b = basin(FAST.step, gait, sec, coords=(2, 3), span=(0.6, 0.6), n=(3, 3), steps=8, conv_tol=1e-2,
              names=("dst [rad/s]", "dsw [rad/s]"))
    # the unperturbed gait walks and converges (multipliers ~0.58: 8 steps shrink an error 80x)
    assert b.steps_walked[1, 1] == 8 and b.converged[1, 1]
    # Drake's note: the basin is small; 0.6 rad/s off in the stance rate is outside it somewhere on the box
    assert b.fraction_walked < 1.0
    # every start that fails reports why
    assert set(b.final_status[b.steps_walked < 8]) <= {"fell", "trip", "no_strike"}
    # consistency: the walk from one grid point, redone by hand
    x = gait.x.copy()
    x[2] += b.offsets_i[0]
    x[3] += b.offsets_j[2]
    _, k, _ = walk_steps(FAST.step, x, 8)
    assert k == b.steps_walked[2, 0]


# --------------------------------------------------------------------------- bifurcation


def test_detect_period():
    assert detect_period([0.2] * 8) == 1
    assert detect_period([0.1, 0.3] * 4) == 2
    assert detect_period([0.1, 0.2, 0.3, 0.4] * 3) == 4
    assert detect_period(np.sin(np.arange(12.0))) == 0
    assert detect_period([0.1, np.nan, 0.1]) == 0


def test_compass_gait_period_doubles_with_the_slope(gait):
    b = bifurcation(lambda s: replace(FAST, slope=s).step, [0.0525, 0.085], START, transient=60, record=8,
                    param_name="slope [rad]", observable_name="stance angle after impact [rad]")
    assert b.status == ("ok", "ok")
    # Goswami et al. 1998: period one at small slopes, period two beyond the first flip
    # bifurcation (the reference's multiplier crosses -1 between 0.07 and 0.08 rad)
    assert b.period.tolist() == [1, 2]
    assert b.first_doubling() == pytest.approx(0.085)
    # the period-one attractor is the fixed point (FAST's rtol 1e-9 moves it by ~1e-8)
    assert np.max(np.abs(b.values[0] - gait.x[0])) <= 1e-6
    d = json.loads(json.dumps(b.as_dict()))
    assert d["period"] == [1, 2]
    assert len(b.plot().axes) >= 2


# --------------------------------------------------------------------------- underwalk's hybrid walk against the reference


def to_robot(x):
    """Reference (st, sw, dst, dsw) -> underwalk chain coordinates (theta1 = st, theta2 = pi + sw - st)."""
    st, sw, dst, dsw = x
    return np.array([st, np.pi + sw - st, dst, dsw - dst])


def underwalk_step(slope, rtol):
    """Step map of underwalk's passive compass gait (hybrid Walker) on ``slope``."""
    from underwalk.analysis import walker_step_map
    from underwalk.control import Passive
    from underwalk.hybrid import Settings
    from underwalk.hybrid.walk import Walker
    from underwalk.robots import compass_gait
    from underwalk.sim.simulate import StopRule

    model = compass_gait()
    wk = Walker(model, Passive(model), StopRule(strike_distance=0.05, scuff="ignore", hip_min=0.5),
                Settings(rtol=rtol, atol=rtol, max_step=0.01), slope=slope, mu=1.0, t_max=2.0)
    return walker_step_map(wk), model


@pytest.fixture(scope="module")
def underwalk_gait():
    from underwalk.analysis import foot_height_section

    # tolerances as the reference's, so that the two maps agree to ~1e-10
    step, model = underwalk_step(REF.slope, 1e-11)
    # the textbook start has the legs together (on the foot-height section's degenerate branch):
    # the default presteps = 1 turns it into a post-impact state first
    return fixed_point(step, to_robot(START), foot_height_section(model, REF.slope), rel_noise=1e-11), step


def test_underwalk_compass_gait_fixed_point_matches_the_reference(gait, underwalk_gait):
    fp, step = underwalk_gait
    assert fp.status == "converged", fp.message
    # the same ODE and impact integrated by two codes at ~1e-11: measured 3e-11 apart; allow 1e-9
    assert np.max(np.abs(fp.x - to_robot(gait.x))) <= 1e-9
    xn, status, _ = step(fp.x)
    assert status == "ok" and np.max(np.abs(xn - fp.x)) <= 1e-10
    assert fp.period == pytest.approx(gait.period, abs=1e-9)
    assert fp.step_length == pytest.approx(gait.step_length, abs=1e-9)


def test_underwalk_compass_gait_multipliers_match_variational(underwalk_gait, reference_jacobian):
    fp, _ = underwalk_gait
    # multipliers are invariant under the coordinate change; Richardson central differences at
    # rel_noise 1e-11 (h ~ 2e-4): ~1e-8 measured, 1e-6 allowed (as for the reference's own map)
    mu = np.sort_complex(fp.multipliers)
    mu_ref = np.sort_complex(np.linalg.eigvals(reference_jacobian))
    assert np.max(np.abs(mu - mu_ref)) <= 1e-6
    assert fp.stable is True


def test_underwalk_period_two_gait_matches_the_reference():
    # past the flip bifurcation both codes settle on the same period-two attractor (continued from
    # 0.0525 rad: from the textbook start itself both trip at 0.085 rad)
    slopes = [0.0525, 0.085]
    ref = bifurcation(lambda s: replace(REF, slope=s).step, slopes, START, transient=60, record=4)
    uw = bifurcation(lambda s: underwalk_step(s, 1e-11)[0], slopes, to_robot(START), transient=60, record=4)
    assert ref.period.tolist() == [1, 2] and uw.period.tolist() == [1, 2]
    # theta1 = st: the same observable in both coordinates. The same 128-step walk integrated by two
    # codes at rtol 1e-11: measured 3e-12 apart; 1e-8 allows for growth of the differences along the walk
    assert np.max(np.abs(uw.values - ref.values)) <= 1e-8
    assert np.max(np.abs(uw.durations - ref.durations)) <= 1e-8
