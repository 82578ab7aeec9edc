"""The gait designer's exact derivatives (CasADi, underwalk.design.ad) and IPOPT (issue 9).

What is checked: the CasADi model and problem are the numpy ones (values to round-off, for every robot
family, every objective, a robot file with permuted coordinates, a slope and a step-length target); the
AD Jacobian is the derivative of the numpy formulation (against central differences); IPOPT designs are
periodic in the full model, pass the dense-grid check and reach SLSQP's optimum; infeasible targets are
named; the solver is recorded, and a missing CasADi gives one clear message naming the flag.
"""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
import sympy as sp

casadi = pytest.importorskip("casadi")

from underwalk import robots  # noqa: E402
from underwalk.cli.main import main  # noqa: E402
from underwalk.design import (  # noqa: E402
    Limits,
    Motor,
    ad,  # noqa: E402
    design_gait,
)
from underwalk.design.problem import GaitProblem, Targets  # noqa: E402
from underwalk.design.solve import FEAS_TOL, initial_guess, resolve_solver, robot_spec  # noqa: E402
from underwalk.errors import ParameterError  # noqa: E402

#: CasADi against numpy: the same formulas and the same quadrature, in another order of operations (and the
#: impact solved by CasADi's QR instead of LAPACK's LU), so they differ by round-off amplified by the
#: conditioning of the orbit (the fixed point divides by 1 - delta_zero^2, z by alpha^2): measured <= 4e-11
#: relative to max(1, |value|) at random points of all four families; 1e-9 leaves a 25x margin
VALUE_RTOL = 1e-9

#: AD against central differences of the numpy orbit, Richardson-extrapolated from the steps h = 1e-5 and h/2
#: (relative to max(1, |x|)): truncation O(h^4). The test point is the restored start, at the edge of where the
#: orbit exists (z small), where the derivatives are large (|d speed/dx| ~ 2e3) and change fast: plain central
#: differences there err by 5e-5 of the row's scale at h = 1e-5, falling as h^2 (measured; the AD value is the
#: limit). Extrapolated: measured <= 4e-9 of max(1, |row|), round-off 1e-16 |f| / h ~ 2e-11; 1e-7 leaves 25x
JAC_RTOL = 1e-7

#: IPOPT against SLSQP at the same optimum: both stop at the KKT point, SLSQP with forward-difference gradients
#: (error ~1e-7 relative) and its ftol 1e-9 on the scaled cost; measured |dJ| / J = 1e-6 (compass gait), 2e-8
#: (CTU): 1e-5
SAME_OPTIMUM_RTOL = 1e-5

#: one step of the full model from the designed fixed point returns to it (bench/bench_design.py): the orbit is
#: exact up to the spectral quadrature error and the integrator's tolerance 1e-10
PERIODIC_ATOL = 1e-8

CTU = dict(speed=0.3, limits=Limits(max_torque=5.0))
MOTOR = Motor(resistance=1.0, gear_ratio=50.0, torque_constant=0.05)


def _link_table(model, order, name) -> str:
    """A link-table file of ``model`` with its links in ``order`` (so the model's coordinates are permuted)."""
    P = model.params
    names = [f"link{i + 1}" for i in range(P.n)]
    out = [f'[robot]\nname = "{name}"\ngravity = {P.gravity!r}\nswing = "{names[P.swing]}"\n']
    for i in order:
        k = P.links[i]
        out.append(f'[[robot.links]]\nname = "{names[i]}"\nlength = {k.length!r}\nmass = {k.mass!r}\ncom = {k.com!r}\n'
                   f'inertia = {k.inertia!r}\n' + (f'parent = "{names[P.parents[i]]}"\n' if P.parents[i] >= 0 else ""))
    return "\n".join(out)


def _problem(robot, speed=0.4, objective="torque", slope=0.0, step_length=None, nodes=16, degree=5):
    m, spec = robot_spec(robot)
    return GaitProblem(m, spec, Targets(speed, step_length, slope), Limits(), degree=degree, nodes=nodes,
                       objective=objective, motor=MOTOR)


def _numpy_values(problem, x):
    o = problem.orbit(x)
    return o, np.concatenate([v.ravel() for v in o.constraints.values()]), \
        np.concatenate([v.ravel() for v in o.equalities.values()])


@pytest.fixture(scope="module")
def torso_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("robots") / "rabbit_torso_third.toml"
    path.write_text(_link_table(robots.get("rabbit-hzd2003"), [0, 1, 4, 2, 3], "rabbit-torso-third"))
    return path


def _cases(torso_file):
    return [("compass-gait", {}), ("four-link-ctu", {"slope": 0.03}), ("three-link-walker", {"step_length": 0.4}),
            ("rabbit-hzd2003", {"speed": 0.8}), (str(torso_file), {"speed": 0.8})]


def test_sympy_translation_is_the_expression():
    a, b = sp.symbols("a b", real=True)
    e = sp.Rational(3, 7) * a ** 2 * sp.cos(a + b) - sp.sin(b) / (1 + a ** 2) + sp.sqrt(1 + b ** 2) + sp.pi
    xa, xb = casadi.SX.sym("a"), casadi.SX.sym("b")
    f = casadi.Function("f", [xa, xb], [ad.sympy_to_casadi(e, {a: xa, b: xb})])
    rng = np.random.default_rng(0)
    for va, vb in rng.normal(size=(5, 2)):
        # the same operations in another order: agreement to a few ulp of the O(1) terms
        assert float(f(va, vb)) == pytest.approx(float(e.subs({a: va, b: vb})), rel=1e-14, abs=1e-14)
    with pytest.raises(ParameterError, match="no translation for tan"):
        ad.sympy_to_casadi(sp.tan(a), {a: xa})
    with pytest.raises(ParameterError, match="symbol b has no value"):
        ad.sympy_to_casadi(a + b, {a: xa})


@pytest.mark.parametrize("robot", ["compass-gait", "four-link-ctu", "three-link-walker", "rabbit-hzd2003"])
def test_model_relabel_and_impact_are_the_packages(robot):
    from underwalk.model.contact import impact, relabel

    m, _ = robot_spec(robot)
    ms = ad._model_sx(m)
    q = casadi.SX.sym("q", m.n)
    dq = casadi.SX.sym("dq", m.n)
    sl = casadi.SX.sym("slope")
    dqi, imp, lift = ms.impact(q, dq, sl)
    f = casadi.Function("f", [q, dq, sl], [ms.D(q), ms.bias(q, dq), ms.foot(q), ms.relabel(q), dqi, imp, lift])
    rng = np.random.default_rng(1)
    for _ in range(5):
        qv = rng.normal(0.0, 0.5, m.n)
        qv[list(m.actuated_indices)[0]] += np.pi        # wrap branches of the relabeling taken both ways
        dqv = rng.normal(0.0, 1.0, m.n)
        D, bias, foot, qr, dqp, im, lo = (np.asarray(v).ravel() for v in f(qv, dqv, 0.05))
        res = impact(m, qv, dqv, slope=0.05)
        # closed forms against the compiled kernels and the numpy impact (LU against QR): round-off of O(1..10)
        # entries, 1e-12
        np.testing.assert_allclose(D, m.mass_matrix(qv).ravel(), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(bias, m.bias(qv, dqv), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(foot, m.foot_position(qv), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(qr, relabel(m, qv), rtol=0, atol=1e-12)
        np.testing.assert_allclose(dqp, res.dq, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(im, res.impulse, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(lo, res.lift_off_velocity_ground, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("objective", ["torque", "cot", "electrical"])
def test_casadi_values_equal_the_numpy_formulation(objective, torso_file):
    rng = np.random.default_rng(2)
    for robot, kw in _cases(torso_file):
        p = _problem(robot, objective=objective, **kw)
        fn = ad.functions(p)
        par = ad.parameters(p)
        x0 = initial_guess(p)
        for _ in range(3):
            x = x0 + np.r_[rng.normal(0.0, 0.03, x0.size - 1), 0.0]
            o, g, h = _numpy_values(p, x)
            if not o.step_length > 0:
                continue
            f, ga, ha = (np.asarray(v).ravel() for v in fn.values(x, par))
            assert f[0] == pytest.approx(o.objective, rel=VALUE_RTOL), (robot, objective)
            assert np.all(np.abs(ga - g) <= VALUE_RTOL * np.maximum(1.0, np.abs(g))), (robot, objective)
            assert np.all(np.abs(ha - h) <= VALUE_RTOL * np.maximum(1.0, np.abs(h))), (robot, objective)
            for name, sl in fn.slices("ineq").items():        # the same names in the same order
                assert ga[sl].shape == o.constraints[name].ravel().shape
            assert [n for n, _ in fn.eq] == list(o.equalities)


@pytest.mark.parametrize("robot,objective", [("compass-gait", "torque"), ("four-link-ctu", "cot"),
                                             ("rabbit-hzd2003", "electrical")])
def test_ad_jacobian_is_the_derivative_of_the_numpy_formulation(robot, objective):
    p = _problem(robot, speed=0.8 if robot.startswith("rabbit") else 0.3, objective=objective)
    fn = ad.functions(p)
    par = ad.parameters(p)
    # a point where the orbit exists (the derivatives of the clipped z are not the formulation's): the
    # least-squares restoration from the reference start, with the exact Jacobians
    from underwalk.design.solve import _ADEvaluator, _restore

    x0 = initial_guess(p)
    bounds = [(a, b) for a, b in zip(np.r_[x0[:-1] - 1.5, 0.02], np.r_[x0[:-1] + 1.5, 1.2])]
    x, _ = _restore(_ADEvaluator(p, 1.0), x0, bounds, 60)
    assert p.orbit(x).ok
    df, dg, dh = (np.asarray(v) for v in fn.jacobians(x, par))
    J = np.vstack([df.reshape(1, -1), dg, dh])

    def central(h):
        F = np.empty_like(J)
        for i in range(x.size):
            step = h * max(1.0, abs(x[i]))
            xp, xm = x.copy(), x.copy()
            xp[i] += step
            xm[i] -= step
            (op, gp, hp), (om, gm, hm) = _numpy_values(p, xp), _numpy_values(p, xm)
            F[:, i] = (np.r_[op.objective, gp, hp] - np.r_[om.objective, gm, hm]) / (2 * step)
        return F

    F = (4.0 * central(0.5e-5) - central(1e-5)) / 3.0
    scale = np.maximum(1.0, np.max(np.abs(F), axis=1, keepdims=True))
    err = np.abs(J - F) / scale
    assert np.max(err) <= JAC_RTOL, (robot, objective, float(np.max(err)))


@pytest.fixture(scope="module")
def designs():
    out = {}
    for robot, kw in (("compass-gait", dict(speed=0.3)), ("four-link-ctu", CTU)):
        out[robot] = {s: design_gait(robot, starts=1, progress=False, solver=s, **kw) for s in ("ipopt", "slsqp")}
    return out


@pytest.mark.parametrize("robot", ["compass-gait", "four-link-ctu"])
def test_ipopt_design_is_periodic_dense_feasible_and_slsqps_optimum(robot, designs):
    from underwalk.control import VirtualConstraintController
    from underwalk.hybrid import Settings
    from underwalk.hybrid.walk import Walker
    from underwalk.sim.simulate import Gains, StopRule

    res, ref = designs[robot]["ipopt"], designs[robot]["slsqp"]
    assert res.status == "optimal" and res.solver == "ipopt" and ref.solver == "slsqp", res.message
    assert min(res.dense_margins.values()) >= -FEAS_TOL
    assert res.orbit.cost == pytest.approx(ref.orbit.cost, rel=SAME_OPTIMUM_RTOL)
    p = res.problem
    ctl = VirtualConstraintController(p.model, res.constraint_set(), Gains.poles(40.0, 1.0, k=p.k), phase=p.c)
    # the walk checks the stance forces too (lift-off, slip at the design's mu)
    wk = Walker(p.model, ctl, StopRule(strike_distance=p.limits.strike_distance, scuff="ignore", q1_reverse=False),
                Settings(rtol=1e-10, atol=1e-10, max_step=5e-3), slope=p.targets.slope, t_max=3.0, mu=p.limits.mu)
    q0, dq0 = res.fixed_point()
    step = wk.run(q0, dq0, 1).steps[0]
    assert step.status == "foot_strike"
    assert np.max(np.abs(np.r_[step.post_impact_q, step.post_impact_dq] - np.r_[q0, dq0])) <= PERIODIC_ATOL


def test_infeasible_torque_limit_is_named_with_ipopt():
    # flat ground: only the hip torque restores the energy the impact takes; 0.01 N m cannot
    r = design_gait("compass-gait", speed=0.3, limits=Limits(max_torque=0.01), starts=1, progress=False, solver="ipopt")
    assert r.status == "infeasible" and r.blocking == "torque", r.message
    assert "0.01" in r.message and r.solver == "ipopt"


def test_functions_are_cached_per_shape():
    a, b = _problem("four-link-ctu", speed=0.3), _problem("four-link-ctu", speed=0.5)
    assert ad.functions(a) is ad.functions(b)          # targets and limits are parameters
    assert ad.functions(_problem("four-link-ctu", nodes=24)) is not ad.functions(a)
    assert ad.parameters(a)[10] == 0.3 and ad.parameters(b)[10] == 0.5


def test_solver_is_recorded_and_missing_casadi_is_one_message(tmp_path, capsys, monkeypatch):
    out = tmp_path / "cg"
    rc = main(["design", "compass-gait", "--speed", "0.3", "--starts", "1", "--solver", "ipopt", "--film-steps", "0",
               "--quiet", "--json", "--out", str(out)])
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0 and d["solver"] == "ipopt"
    assert 'solver = "ipopt"' in (out / "gait.toml").read_text()
    with pytest.raises(ParameterError, match="solver = 'newton'"):
        resolve_solver("newton")
    monkeypatch.setitem(sys.modules, "casadi", None)      # import casadi now raises ImportError
    with pytest.raises(ParameterError, match=r"--solver ipopt: needs CasADi.*pip install underwalk\[design\]"):
        resolve_solver("ipopt", flag="--solver")
    notes = []
    assert resolve_solver(None, notice=notes.append) == "slsqp"
    assert "pip install underwalk[design]" in notes[0]
    rc = main(["design", "compass-gait", "--speed", "0.3", "--solver", "ipopt", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc != 0 and "--solver ipopt" in err and "pip install underwalk[design]" in err


def test_a_constraint_failing_only_between_nodes_is_named_and_refined():
    # measured: the CTU's optimum at 0.3 m/s with 2 N m torques on a 16-node grid dips under the clearance profile
    # near the end of the swing (outside the mid-swing phases where clearance is also imposed on the 4x grid):
    # scaled -3e-5 on the 4x grid, while every constraint holds on the grid
    kw = dict(speed=0.3, limits=Limits(max_torque=2.0), starts=1, nodes=16, progress=False, solver="ipopt")
    r = design_gait("four-link-ctu", refine=0, **kw)                # no retry: the verdict on 16 nodes alone
    assert r.status == "infeasible" and r.blocking == "clearance", r.message
    assert min(r.margins.values()) >= -FEAS_TOL and r.dense_margins["clearance"] < -FEAS_TOL
    assert "fails between its nodes" in r.message
    r = design_gait("four-link-ctu", **kw)                          # refined on 32 (and 64) nodes: a gait
    assert r.feasible and r.problem.N in (32, 64), r.message
    assert "(the 16-node optimum failed 'clearance' between the nodes" in r.message
    assert f"solved on {r.problem.N} nodes)" in r.message
    assert min(r.dense_margins.values()) >= -FEAS_TOL


def test_refine_flag_reaches_the_designer(tmp_path, capsys):
    # the case above from the command line: --refine 0 gives the 16-node verdict alone, and the flag is checked
    args = ["design", "four-link-ctu", "--speed", "0.3", "--max-torque", "2", "--starts", "1", "--nodes", "16",
            "--solver", "ipopt", "--film-steps", "0", "--quiet", "--json"]
    main(args + ["--refine", "0", "--out", str(tmp_path / "r0")])
    said = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert said["status"] == "infeasible" and said["blocking"] == "clearance", said["message"]
    assert "fails between its nodes" in said["message"]
    assert main(args + ["--refine", "5", "--out", str(tmp_path / "r5")]) != 0
    assert "--refine = 5: must be <= 4" in capsys.readouterr().err


def test_nodes_flag_is_checked(tmp_path, capsys):
    assert main(["design", "compass-gait", "--speed", "0.3", "--nodes", "4", "--out", str(tmp_path / "n")]) != 0
    assert "--nodes" in capsys.readouterr().err


def test_regenerating_motors_and_per_joint_constants_are_the_numpy_cost():
    m, spec = robot_spec("four-link-ctu")
    motor = Motor(resistance=(1.0, 2.0, 0.5), gear_ratio=(50.0, 80.0, 30.0), torque_constant=0.05, regeneration=True)
    p = GaitProblem(m, spec, Targets(0.3), Limits(), nodes=16, objective="electrical", motor=motor)
    x = initial_guess(p)
    o = p.orbit(x)
    f = float(np.asarray(ad.functions(p).values(x, ad.parameters(p))[0]).ravel()[0])
    assert o.ok and f == pytest.approx(o.electrical, rel=VALUE_RTOL)
    assert ad.functions(p) is not ad.functions(_problem("four-link-ctu", objective="electrical"))   # regeneration
