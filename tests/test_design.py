"""Gait design (underwalk.design): periodic in the full model, constraints hold between grid points, impact
invariance to round-off, 50 steps with a bounded constraint error, infeasible targets named.

The designs are made once per module (compass gait at 0.3 m/s on flat ground, the CTU 4-link at 0.3 m/s with a
5 N m torque limit), one optimizer start each to keep the file fast; the three-link walker and RABBIT (WGK 2003
parameters at 1.05 m/s) once each at the end.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from underwalk.analysis.hzd import impact_invariant_bezier
from underwalk.design import Limits, design_gait
from underwalk.design.gaitfile import gait_data, write_gait
from underwalk.design.problem import chebyshev_nodes
from underwalk.design.solve import FEAS_TOL
from underwalk.errors import ConfigError, ParameterError, UnderwalkError
from underwalk.scenario import load_scenario
from underwalk.walking import find_gait, walker_from_scenario


@pytest.fixture(scope="module")
def compass():
    r = design_gait("compass-gait", speed=0.3, starts=1, progress=False)
    assert r.feasible, r.message
    return r


@pytest.fixture(scope="module")
def ctu():
    r = design_gait("four-link-ctu", speed=0.3, limits=Limits(max_torque=5.0), starts=1, progress=False)
    assert r.feasible, r.message
    return r


@pytest.fixture(scope="module")
def compass_file(compass, tmp_path_factory):
    return write_gait(compass, tmp_path_factory.mktemp("cg") / "gait.toml")


@pytest.fixture(scope="module")
def ctu_file(ctu, tmp_path_factory):
    return write_gait(ctu, tmp_path_factory.mktemp("ctu") / "gait.toml")


def test_chebyshev_quadrature_is_exact_for_polynomials_and_converges():
    s, w, Q = chebyshev_nodes(12)
    # degree <= N: exact to round-off (cumulative and total)
    f = 3 * s ** 7 - s ** 2 + 1
    F = 3 * s ** 8 / 8 - s ** 3 / 3 + s
    assert np.max(np.abs(Q @ f - F)) <= 1e-14
    assert abs(w @ f - F[-1]) <= 1e-14
    # an analytic integrand: spectral convergence (error falls by orders of magnitude from N = 8 to 16)
    errs = []
    for N in (8, 16):
        s, w, _ = chebyshev_nodes(N)
        errs.append(abs(w @ np.exp(3 * s) - (math.exp(3) - 1) / 3))
    assert errs[1] <= 1e-13 and errs[0] > 1e3 * errs[1]


def _step_from_file(path, steps):
    sc = load_scenario(path)
    return walker_from_scenario(sc, steps=steps)


@pytest.mark.parametrize("which", ["compass", "ctu"])
def test_designed_gait_is_periodic_in_the_full_model(which, request):
    res = request.getfixturevalue(which)
    setup = _step_from_file(request.getfixturevalue(f"{which}_file"), 1)
    # the gait file's start is the designed fixed point
    q0, dq0 = res.fixed_point()
    assert np.array_equal(setup.q0, q0) and np.array_equal(setup.dq0, dq0)
    w = setup.run(1)
    s = w.steps[0]
    assert s.status == "foot_strike", s.message
    x0, x1 = np.r_[q0, dq0], np.r_[s.post_impact_q, s.post_impact_dq]
    # one step of the full model (outputs at poles -40, integrated at rtol 1e-10) from the zero dynamics' fixed
    # point: the orbit quantities are spectrally accurate on the design grid (they agree with solve_ivp's
    # restricted map to ~1e-11, below), so what is left is the integration: 1e-8 keeps 100x headroom
    assert np.max(np.abs(x1 - x0)) <= 1e-8
    assert s.duration == pytest.approx(res.orbit.period, rel=1e-8)
    assert s.step_length == pytest.approx(res.orbit.step_length, abs=1e-9)
    assert s.speed == pytest.approx(res.problem.targets.speed, rel=1e-7)


def test_full_model_multiplier_is_the_designed_map_slope(compass, compass_file):
    # WGK 2003 Theorem 2: with impact invariance the restricted map's slope is a multiplier of the full map
    fp = find_gait(load_scenario(compass_file))
    assert fp.converged, fp.message
    mu = fp.multipliers
    k = int(np.argmin(np.abs(mu - compass.orbit.delta_zero2)))
    # central differences of a map integrated at rtol 1e-10: ~1e-7; 1e-6 allowed
    assert abs(mu[k] - compass.orbit.delta_zero2) <= 1e-6
    assert fp.stable


@pytest.mark.parametrize("which", ["compass", "ctu"])
def test_every_constraint_holds_on_a_dense_orbit(which, request):
    res = request.getfixturevalue(which)
    p = res.problem
    # 257 Chebyshev intervals: 8x the optimization grid's 32, nodes between the optimization nodes
    od = p.orbit(res.x, p.dense(257))
    assert od.ok
    for name, v in od.constraints.items():
        assert np.min(v) >= -FEAS_TOL, f"{name} violated between grid points: {np.min(v)}"
    for name, v in od.equalities.items():
        assert np.max(np.abs(v)) <= 1e-7, name
    # the restricted map of analysis.hzd (adaptive solve_ivp at rtol 1e-11, an independent integration of the
    # zero dynamics) agrees with the Chebyshev quadrature of the design
    rm = res.restricted_map()
    assert rm.status == "ok" and rm.stable, rm.message
    assert rm.slope == pytest.approx(res.orbit.delta_zero2, rel=1e-9)
    assert rm.dtheta_minus == pytest.approx(res.orbit.dtheta[-1], rel=1e-8)
    assert abs(rm.strike_height) <= 1e-9
    # physical limits, read back in their units
    lim = p.limits
    assert np.max(np.abs(od.tau)) <= lim.max_torque
    assert np.min(od.force[1]) > 0
    assert np.max(np.abs(od.force[0] / od.force[1])) <= lim.mu
    assert od.impulse[1] > 0 and abs(od.impulse[0]) <= lim.mu * od.impulse[1]
    assert 0 < od.delta_zero2 < 1
    if p.spec.clearance:
        inner = (od.s > 0) & (od.s < 1)
        assert np.all(od.height[inner] >= lim.clearance * 4 * od.s[inner] * (1 - od.s[inner]) - 1e-9)
    for j, sign in p.spec.knees:
        assert np.max(sign * od.q[j]) <= lim.knee_limit + 1e-12


@pytest.mark.parametrize("which", ["compass", "ctu"])
def test_orbit_torques_and_forces_against_the_controller_and_newton(which, request):
    # independent computations along the dense orbit: the virtual-constraint controller's torque at zero
    # output error (the compiled feedback-linearization law) and the Newton ground reaction with forward dynamics
    from underwalk.control import VirtualConstraintController
    from underwalk.model.contact import ground_reaction
    from underwalk.sim.simulate import Gains

    res = request.getfixturevalue(which)
    p = res.problem
    od = p.orbit(res.x, p.dense(64))
    ctl = VirtualConstraintController(p.model, res.constraint_set(), Gains.poles(40.0, 1.0, k=p.k), phase=p.c)
    scale = max(1.0, float(np.max(np.abs(od.tau))))
    for j in range(0, od.s.size, 7):
        tau = ctl(0.0, od.q[:, j], od.dq[:, j])
        # the same equations in two codes: agreement to round-off amplified by the dynamics (~1e-12 relative)
        assert np.max(np.abs(tau - od.tau[:, j])) <= 1e-9 * scale
        F = ground_reaction(p.model, od.q[:, j], od.dq[:, j], od.tau[:, j], slope=p.targets.slope)
        assert np.max(np.abs(F - od.force[:, j])) <= 1e-9 * p.weight


@pytest.mark.parametrize("which", ["compass", "ctu"])
def test_impact_invariance_to_round_off(which, request):
    res = request.getfixturevalue(which)
    p, o = res.problem, res.orbit
    # the design's first two coefficients are those of analysis.hzd.impact_invariant_bezier
    cs = impact_invariant_bezier(p.model, o.A, o.theta_minus, p.c, slope=p.targets.slope)
    for r, j in enumerate(p.act):
        assert np.max(np.abs(cs[j].control_values - o.A[r])) <= 1e-14
    rm = res.restricted_map()
    # post-impact state on the surface: position and velocity direction to round-off
    assert rm.invariance_error[0] <= 1e-13 and rm.invariance_error[1] <= 1e-12


@pytest.mark.parametrize("which", ["compass", "ctu"])
def test_fifty_steps_keep_the_constraint_error_bounded(which, request):
    res = request.getfixturevalue(which)
    p = res.problem
    setup = _step_from_file(request.getfixturevalue(f"{which}_file"), 50)
    w = setup.run(50)
    assert w.status == "completed", w.message
    assert w.steps_completed == 50
    cs = res.constraint_set()
    theta = p.c @ w.q
    err = np.array([w.q[p.act, j] - cs.evaluate(theta[j])[0] for j in range(theta.size)])
    # started on the surface; integration errors (rtol 1e-10) are damped by the output dynamics each step
    assert np.max(np.abs(err)) <= 1e-6
    # and the last step is still the designed one
    last = w.steps[-1]
    x0 = np.r_[res.fixed_point()]
    assert np.max(np.abs(np.r_[last.post_impact_q, last.post_impact_dq] - x0)) <= 1e-7


def test_torque_limit_below_gravity_is_infeasible_and_named():
    # flat ground: only the hip torque can restore the energy the impact takes; 0.01 N m cannot
    r = design_gait("compass-gait", speed=0.3, limits=Limits(max_torque=0.01), starts=1, progress=False)
    assert r.status == "infeasible" and not r.feasible
    assert r.blocking == "torque"
    assert "torque" in r.message and "0.01" in r.message


def test_gait_file_round_trip_and_bad_files(compass, compass_file, tmp_path):
    import tomli_w

    data = gait_data(compass)
    g = data["gait"]
    assert g["robot"] == "compass-gait" and g["degree"] == 5 and len(g["bezier"]["theta2"]) == 6
    assert set(g["margins"]) >= {"torque", "friction", "impact_normal", "lift_off", "strike", "speed"}
    sc = load_scenario(compass_file)
    assert sc.data["constraints"]["phase"] == [1.0, 0.0]
    bad = json.loads(json.dumps(data))
    bad["gait"]["bezier"]["theta2"] = bad["gait"]["bezier"]["theta2"][:4]
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(bad))
    with pytest.raises(ConfigError, match=r"gait\.bezier\.theta2 has 4 coefficients"):
        load_scenario(path)
    bad = json.loads(json.dumps(data))
    bad["gait"]["fixed_point"]["q"] = [0.1, "x"]
    path.write_text(tomli_w.dumps(bad))
    with pytest.raises(ConfigError, match=r"gait\.fixed_point\.q"):
        load_scenario(path)


def test_bad_arguments_are_named():
    with pytest.raises(UnderwalkError, match="speed"):
        design_gait("compass-gait", speed=-1.0)
    with pytest.raises(ParameterError, match="asimo"):
        design_gait("asimo", speed=1.05)
    with pytest.raises(ParameterError, match="degree"):
        design_gait("compass-gait", speed=0.3, degree=2)


def test_cli_design_json(tmp_path, capsys):
    from underwalk.cli.main import main

    rc = main(["design", "compass-gait", "--speed", "0.3", "--starts", "1", "--film-steps", "2", "--animation",
               "--quiet", "--json", "--out", str(tmp_path)])
    assert rc == 0
    captured = capsys.readouterr()
    assert "walk.gif was not written" not in captured.err
    d = json.loads(captured.out.strip().splitlines()[-1])
    for key in ("cost", "speed", "step_length", "period", "margins", "solve_time_s", "iterations", "gait_file"):
        assert key in d
    assert d["speed"] == pytest.approx(0.3, rel=1e-6)
    assert d["walk"]["status"] == "completed"
    for name in ("gait.toml", "constraints.png", "torques.png", "ground.png", "clearance.png", "phase_portrait.png",
                 "restricted_map.png", "film.png"):
        assert (tmp_path / name).stat().st_size > 0
    from PIL import Image

    with Image.open(tmp_path / "walk.gif") as gif:           # --animation: the two steps as an animation
        assert gif.format == "GIF" and gif.n_frames > 10


@pytest.mark.parametrize("robot, kw", [
    ("three-link-walker", {"speed": 0.5, "step_length": 0.4}),
    # WGK 2003's RABBIT target: 1.05 m/s, Bezier degree 6, their Table I parameters, 150 N m peak torque
    ("rabbit-hzd2003", {"speed": 1.05, "degree": 6, "limits": Limits(max_torque=150.0)}),
])
def test_walkers_with_a_torso_are_designed_and_walk(robot, kw):
    from underwalk.control import VirtualConstraintController
    from underwalk.hybrid import Settings
    from underwalk.hybrid.walk import Walker
    from underwalk.sim.simulate import Gains, StopRule

    r = design_gait(robot, starts=1, progress=False, **kw)
    assert r.feasible, r.message
    p = r.problem
    od = p.orbit(r.x, p.dense(257))
    for name, v in od.constraints.items():
        assert np.min(v) >= -FEAS_TOL, f"{name} violated between grid points: {np.min(v)}"
    rm = r.restricted_map()
    assert rm.status == "ok" and max(rm.invariance_error) <= 1e-12, rm.message
    assert rm.slope == pytest.approx(r.orbit.delta_zero2, rel=1e-9)
    ctl = VirtualConstraintController(p.model, r.constraint_set(), Gains.poles(40.0, 1.0, k=p.k), phase=p.c)
    # the walk checks the stance ground reaction (normal force > 0, friction ratio <= the design's mu) at every
    # stored point: lift_off or slip would end it
    wk = Walker(p.model, ctl, StopRule(strike_distance=p.limits.strike_distance, scuff="ignore", q1_reverse=False),
                Settings(rtol=1e-10, atol=1e-10, max_step=5e-3), t_max=3.0, mu=p.limits.mu)
    q0, dq0 = r.fixed_point()
    w = wk.run(q0, dq0, 10)
    assert w.status == "completed", w.message
    s = w.steps[0]
    # the walk's stance forces are the design's: its smallest normal force and largest friction ratio over the
    # step agree with the designed orbit's (Newton on the same states; the orbit is on a 257-node grid, the walk
    # on its integration points: 1 % of the values)
    Fn, Ft = od.force[1], od.force[0]
    assert s.min_normal_force == pytest.approx(float(Fn.min()), rel=1e-2)
    assert s.max_friction_ratio == pytest.approx(float(np.max(np.abs(Ft / Fn))), rel=1e-2)
    # as for the compass gait: integration at rtol 1e-10 over one step, 100x headroom
    assert np.max(np.abs(np.r_[s.post_impact_q, s.post_impact_dq] - np.r_[q0, dq0])) <= 1e-8
    assert s.speed == pytest.approx(kw["speed"], rel=1e-7)


def test_sweep_continues_from_the_neighbour(compass):
    from underwalk.design import design_sweep

    # the middle speed (0.31) is designed first, then 0.3 is warm-started from it
    res = design_sweep("compass-gait", [0.3, 0.31], starts=1, progress=False)
    assert all(r.feasible for r in res), [r.message for r in res]
    assert [r.orbit.speed for r in res] == pytest.approx([0.3, 0.31], rel=1e-7)
    # the same problem as the module's design at 0.3 m/s from another start: the same optimum (SLSQP's ftol 1e-9
    # on the scaled cost; 1e-5 allows a warm start that stops on its iteration bound close to it)
    assert res[0].orbit.cost == pytest.approx(compass.orbit.cost, rel=1e-5)
    with pytest.raises(ParameterError, match="speeds"):
        design_sweep("compass-gait", [])


def test_each_objective_is_best_at_its_own_cost(compass):
    # optimality from the same start: the torque design has the lower J, the cost-of-transport design the lower CoT
    # (strictly: a local optimum of one objective is not one of the other; 1e-6 relative covers SLSQP's ftol)
    cot = design_gait("compass-gait", speed=0.3, starts=1, progress=False, objective="cot")
    assert cot.feasible, cot.message
    assert compass.orbit.cost <= cot.orbit.cost * (1 + 1e-6)
    assert cot.orbit.cot <= compass.orbit.cot * (1 + 1e-6)
    assert cot.orbit.cot < compass.orbit.cot and compass.orbit.cost < cot.orbit.cost
    with pytest.raises(ParameterError, match="objective"):
        design_gait("compass-gait", speed=0.3, objective="energy")
