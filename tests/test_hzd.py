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


def build_design(X, c):
    """Bezier constraint q2 = Phi(theta), theta = c . q, fitted to the passive orbit X (4, N), made impact invariant."""
    th = c @ X[:2]
    dth = c @ X[2:]
    q2, dq2 = X[1], X[3]
    thp, thm = th[0], th[-1]
    s = (th - thp) / (thm - thp)
    B = np.stack([math.comb(M, k) * s ** k * (1 - s) ** (M - k) for k in range(M + 1)], axis=1)
    al = np.zeros(M + 1)
    al[M] = q2[-1]
    al[M - 1] = al[M] - (dq2[-1] / dth[-1]) * (thm - thp) / M
    al[0] = q2[0]
    al[1] = al[0] + (dq2[0] / dth[0]) * (thm - thp) / M
    fixed, free = [0, 1, M - 1, M], [2, 3, 4]
    al[free] = np.linalg.lstsq(B[:, free], q2 - B[:, fixed] @ al[fixed], rcond=None)[0]
    model = compass_gait()
    cs = impact_invariant_bezier(model, al[None, :], thm, c, slope=REF.slope)
    return model, cs, al, thm


#: phase variables: the stance angle (c = e_u), and a combination with the hip angle
PHASES = {"stance": np.array([1.0, 0.0]), "mixed": np.array([1.0, -0.5])}


@pytest.fixture(scope="module")
def design(passive_orbit):
    return build_design(passive_orbit, PHASES["stance"])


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


def closed_loop_map(model, cs, c):
    from underwalk.control import VirtualConstraintController
    from underwalk.hybrid.walk import Walker
    from underwalk.sim.simulate import Gains, StopRule

    ctl = VirtualConstraintController(model, cs, Gains.poles(30.0, 1.0, k=1), phase=c)
    wk = Walker(model, ctl, StopRule(strike_distance=0.1, scuff="ignore"), slope=REF.slope, t_max=3.0)
    return walker_step_map(wk)


@pytest.fixture(scope="module")
def full_map(design):
    model, cs, _, _ = design
    return closed_loop_map(model, cs, PHASES["stance"])


@pytest.mark.parametrize("phase", sorted(PHASES))
def test_full_map_agrees_with_the_restricted_map(phase, passive_orbit):
    # WGK 2003 Theorem 2: with impact-invariant constraints the closed loop's periodic orbit is
    # the zero dynamics' one and a delta^2 is a multiplier of the full Poincare map; for the
    # general phase theta = c . q as for the stance angle
    c = PHASES[phase]
    model, cs, _, thm = build_design(passive_orbit, c)
    rm = restricted_map(model, cs, c, theta_minus=thm, slope=REF.slope)
    assert rm.status == "ok", rm.message
    assert max(rm.invariance_error) <= 1e-12
    full = closed_loop_map(model, cs, c)
    zd = ZeroDynamics(model, cs, c)
    qp, d1p, _ = zd.posture(rm.theta_plus)
    assert c @ qp == pytest.approx(rm.theta_plus, abs=1e-14)
    x_hzd = np.r_[qp, d1p * rm.dtheta_plus]
    xn, status, _ = full(x_hzd)
    assert status == "ok"
    # the HZD prediction is a fixed point of the full map (integrations at ~1e-9)
    assert np.max(np.abs(xn - x_hzd)) <= 1e-7
    fp = fixed_point(full, x_hzd, foot_height_section(model, REF.slope))
    assert fp.status == "converged", fp.message
    assert np.max(np.abs(fp.x - x_hzd)) <= 1e-7
    mu = fp.multipliers
    k = int(np.argmin(np.abs(mu - rm.slope)))
    # Richardson central differences of a map integrated at rtol 1e-9 (h ~ 1e-3): ~1e-7; 1e-6 allowed
    assert abs(mu[k] - rm.slope) <= 1e-6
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


def test_slope_depends_only_on_the_impact(passive_orbit):
    # a delta^2 = delta_zero^2 = (sigma+/sigma-)^2 depends only on the pre-impact posture and
    # velocity direction, which both designs take from the passive orbit's ends: the same slope
    # for two different phase variables (and different surfaces in between, hence other rates)
    maps = []
    for c in PHASES.values():
        model, cs, _, thm = build_design(passive_orbit, c)
        maps.append(restricted_map(model, cs, c, theta_minus=thm, slope=REF.slope))
    assert maps[0].slope == pytest.approx(maps[1].slope, rel=1e-9)
    assert abs(maps[0].dtheta_minus - maps[1].dtheta_minus) > 0.1
