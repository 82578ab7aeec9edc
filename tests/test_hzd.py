"""Hybrid zero dynamics (underwalk.analysis.hzd): the restricted Poincare map of WGK 2003.

The gait: the compass gait (underwalk.robots.compass_gait, hip actuated) on
Drake's slope with one Bezier constraint ``theta2 = Phi(theta1)``, phase the
stance angle. The constraint follows the passive gait of the independent
reference (tests/compass_gait_reference.py): its ends and end slopes from the
passive orbit, the interior coefficients by least squares; the first two
coefficients are then set from underwalk's impact map (impact invariance).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from compass_gait_reference import CompassGait
from scipy.integrate import solve_ivp

from underwalk.analysis import fixed_point, foot_height_section, walker_step_map
from underwalk.analysis.hzd import ZeroDynamics, impact_invariant_bezier, restricted_map
from underwalk.errors import ParameterError
from underwalk.model.contact import impact, relabel
from underwalk.robots import compass_gait

REF = CompassGait()
M = 6


def to_robot(x):
    """Reference (st, sw, dst, dsw) -> underwalk chain coordinates (theta1, theta2 = sw + pi - st)."""
    st, sw, dst, dsw = x
    return np.array([st, sw + math.pi - st, dst, dsw - dst])


@pytest.fixture(scope="module")
def passive_orbit():
    xf, info = REF.fixed_point()
    assert info["ier"] == 1
    sol = solve_ivp(REF.rhs, (0, 5), xf, method="DOP853", rtol=1e-11, atol=1e-12, events=REF._events(),
                    dense_output=True)
    T = float(sol.t_events[0][0])
    X = np.array([to_robot(x) for x in sol.sol(np.linspace(0, T, 300)).T]).T
    return X


@pytest.fixture(scope="module")
def design(passive_orbit):
    X = passive_orbit
    th1, th2, d1, d2 = X
    thp, thm = th1[0], th1[-1]
    s = (th1 - thp) / (thm - thp)
    B = np.stack([math.comb(M, k) * s ** k * (1 - s) ** (M - k) for k in range(M + 1)], axis=1)
    al = np.zeros(M + 1)
    al[M] = th2[-1]
    al[M - 1] = al[M] - (d2[-1] / d1[-1]) * (thm - thp) / M
    al[0] = th2[0]
    al[1] = al[0] + (d2[0] / d1[0]) * (thm - thp) / M
    fixed, free = [0, 1, M - 1, M], [2, 3, 4]
    al[free] = np.linalg.lstsq(B[:, free], th2 - B[:, fixed] @ al[fixed], rcond=None)[0]
    model = compass_gait()
    cs = impact_invariant_bezier(model, al[None, :], thm, slope=REF.slope)
    return model, cs, al, thm


@pytest.fixture(scope="module")
def rmap(design):
    model, cs, _, thm = design
    return restricted_map(model, cs, theta_minus=thm, slope=REF.slope)


def test_passive_orbit_is_impact_invariant(design, passive_orbit):
    # the passive gait's post-impact state is its own start, so underwalk's impact map
    # (applied to the reference's pre-impact state) must return the passive orbit's own
    # alpha_0 and alpha_1: an independent check of impact + relabel + the Bezier algebra
    _, cs, al, _ = design
    got = cs[1].control_values
    # the passive orbit comes from the reference at rtol 1e-11: agreement to ~1e-10
    assert abs(got[0] - al[0]) <= 1e-9
    assert abs(got[1] - al[1]) <= 1e-8
    assert np.array_equal(got[2:], al[2:])


def test_restricted_map_fixed_point_and_stability(rmap, passive_orbit):
    assert rmap.status == "ok", rmap.message
    assert rmap.exists and rmap.stable
    assert 0 < rmap.slope < 1
    assert rmap.invariance_error[0] <= 1e-12 and rmap.invariance_error[1] <= 1e-12
    assert abs(rmap.strike_height) <= 1e-12
    # the fixed point is a fixed point of the affine map
    assert rmap.map(rmap.z_star) == pytest.approx(rmap.z_star, rel=1e-13)
    # near the passive gait (the constraint fits the passive orbit to ~0.03 rad), so the
    # pre-impact stance rate is close to the passive one
    assert rmap.dtheta_minus == pytest.approx(passive_orbit[2, -1], rel=0.02)
    assert np.all(rmap.z_orbit > 0)
    d = json.loads(json.dumps(rmap.as_dict()))
    assert d["stable"] is True
    assert rmap.plot().axes


def test_zero_dynamics_against_time_integration(design, rmap):
    # direct integration of alpha ddtheta + beta dtheta^2 + gamma = 0 in time, off the fixed point
    model, cs, _, thm = design
    zd = ZeroDynamics(model, cs)

    def rhs(t, y):
        al, be, ga = zd.coefficients(y[0])
        return [y[1], -(be * y[1] ** 2 + ga) / al]

    def end(t, y):
        return y[0] - thm
    end.terminal = True
    for dth_plus in (0.9 * rmap.dtheta_plus, 1.3 * rmap.dtheta_plus):
        sol = solve_ivp(rhs, (0, 5), [rmap.theta_plus, dth_plus], method="DOP853", rtol=1e-11, atol=1e-12,
                        events=end)
        assert sol.t_events[0].size == 1
        z_time = 0.5 * sol.y_events[0][0][1] ** 2
        z_theta = rmap.a * 0.5 * dth_plus ** 2 + rmap.b
        # two integrations at rtol 1e-11 of the same ODE: agreement far below 1e-8
        assert z_time == pytest.approx(z_theta, rel=1e-8)


def test_sigma_form_of_the_paper(design, rmap):
    # chain coordinates: K does not depend on theta1, so beta = alpha' and the paper's
    # zeta = sigma^2/2 form holds: a = (alpha+/alpha-)^2, b = -V_zero(theta-)/alpha-^2
    assert rmap.correspondence_error <= 1e-9
    # delta_zero = sigma+/sigma-, with sigma = D_u . dq the angular momentum about the stance foot
    model, cs, _, thm = design
    zd = ZeroDynamics(model, cs)
    q_m, d1_m, _ = zd.posture(thm)
    res = impact(model, q_m, d1_m, slope=REF.slope)
    q_p, dq_p = relabel(model, q_m, res.dq)
    sigma_m = model.mass_matrix(q_m)[0] @ d1_m
    sigma_p = model.mass_matrix(q_p)[0] @ dq_p
    assert rmap.delta_zero == pytest.approx(sigma_p / sigma_m, rel=1e-12)
    assert rmap.slope == pytest.approx(rmap.delta_zero ** 2, rel=1e-9)
    # the continuous phase conserves sigma^2/2 + V_zero: alpha^2 z + V_zero is constant along an orbit
    zeta = rmap.alpha ** 2 * rmap.z_orbit + rmap.V_zero
    assert np.ptp(zeta) <= 1e-8 * np.max(np.abs(rmap.V_zero))


@pytest.fixture(scope="module")
def full_map(design, rmap):
    from underwalk.control import VirtualConstraintController
    from underwalk.hybrid.walk import Walker
    from underwalk.sim.simulate import Gains, StopRule

    model, cs, _, _ = design
    ctl = VirtualConstraintController(model, cs, Gains.poles(30.0, 1.0, k=1), phase=np.array([1.0, 0.0]))
    wk = Walker(model, ctl, StopRule(strike_distance=0.1, scuff="ignore"), slope=REF.slope, t_max=3.0)
    return walker_step_map(wk)


def test_full_map_agrees_with_the_restricted_map(design, rmap, full_map):
    # WGK 2003 Theorem 2: with impact-invariant constraints the closed loop's periodic orbit is
    # the zero dynamics' one and a delta^2 is a multiplier of the full Poincare map
    model, cs, _, _ = design
    zd = ZeroDynamics(model, cs)
    qp, d1p, _ = zd.posture(rmap.theta_plus)
    x_hzd = np.r_[qp, d1p * rmap.dtheta_plus]
    xn, status, _ = full_map(x_hzd)
    assert status == "ok"
    # the HZD prediction is a fixed point of the full map (integrations at ~1e-10)
    assert np.max(np.abs(xn - x_hzd)) <= 1e-8
    fp = fixed_point(full_map, x_hzd, foot_height_section(model, REF.slope))
    assert fp.status == "converged", fp.message
    assert np.max(np.abs(fp.x - x_hzd)) <= 1e-8
    mu = fp.multipliers
    k = int(np.argmin(np.abs(mu - rmap.slope)))
    # Richardson central differences of the full map: ~1e-7 (poincare.jacobian); 1e-6 leaves a margin
    assert abs(mu[k] - rmap.slope) <= 1e-6
    # the other two belong to the output dynamics e'' + 60 e' + 900 e = 0, decayed over a step
    others = np.delete(mu, k)
    assert np.all(np.abs(others) <= 1e-3)


def test_restricted_map_off_the_fixed_point_matches_one_full_step(design, rmap, full_map):
    # the restricted map is affine in z; one full closed-loop step from the surface must follow it
    model, cs, _, _ = design
    zd = ZeroDynamics(model, cs)
    qp, d1p, _ = zd.posture(rmap.theta_plus)
    dthp = 1.15 * rmap.dtheta_plus
    xn, status, _ = full_map(np.r_[qp, d1p * dthp])
    assert status == "ok"
    z_minus_predicted = rmap.a * 0.5 * dthp ** 2 + rmap.b
    z_plus_next = rmap.delta ** 2 * z_minus_predicted
    assert 0.5 * xn[2] ** 2 == pytest.approx(z_plus_next, rel=1e-7)


def test_non_invariant_constraints_and_statuses(design):
    model, cs, al, thm = design
    from underwalk.constraints.bezier import Bezier
    from underwalk.constraints.cset import ConstraintSet

    bad = al.copy()
    bad[1] += 0.2
    cs_bad = ConstraintSet({1: Bezier(bad, cs[1].q1_start, thm)}, phase_index=0)
    r = restricted_map(model, cs_bad, theta_minus=thm, slope=REF.slope)
    assert r.invariance_error[1] > 1e-2 and r.invariance_error[0] <= 1e-12
    # on flat ground the same gait gains no energy from gravity over a step: no walking fixed point
    flat = restricted_map(model, cs, theta_minus=thm, slope=0.0)
    assert flat.status in ("no_fixed_point", "stalls", "early_strike") and not flat.exists and not flat.stable
    with pytest.raises(ParameterError, match="nonzero weight"):
        restricted_map(model, cs, np.array([0.0, 1.0]), theta_minus=thm)
    with pytest.raises(ParameterError, match="theta_minus"):
        restricted_map(model, cs, theta_minus=float("nan"))
