"""The electrical cost of transport of DC gear-motors (``objective="electrical"``, ``underwalk design --cost electrical``).

One J-optimal CTU 4-link gait (0.3 m/s, 5 N m limit, one start) with a motor model of a small geared DC motor
(R = 1 ohm, G = 50, k_t = 0.02 N m / A at every joint) is made once; its electrical cost is checked against an
independent quadrature of its orbit samples, against the energy balance of the orbit when the motor is ideal and
regenerative, and against the gait designed for the electrical cost itself.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from underwalk.design import Limits, design_gait
from underwalk.design.problem import POWER_SMOOTHING, GaitProblem, Motor
from underwalk.errors import ParameterError

MOTOR = {"resistance": 1.0, "gear_ratio": 50.0, "torque_constant": 0.02}
LIMITS = Limits(max_torque=5.0)


@pytest.fixture(scope="module")
def ctu_j():
    r = design_gait("four-link-ctu", speed=0.3, limits=LIMITS, starts=1, progress=False, motor=MOTOR)
    assert r.feasible, r.message
    return r


def _with_motor(problem: GaitProblem, **motor) -> GaitProblem:
    """The same design problem with another motor model."""
    return GaitProblem(problem.model, problem.spec, problem.targets, problem.limits, degree=problem.M, c=problem.c,
                       nodes=problem.N, motor=motor)


def _richardson_trapezoid(f: np.ndarray, s: np.ndarray) -> float:
    """Trapezoid on the nested Chebyshev grid and on every other node, extrapolated (error O(h^2) -> O(h^4))."""
    fine, coarse = np.trapezoid(f, s), np.trapezoid(f[::2], s[::2])
    return (4.0 * fine - coarse) / 3.0


def test_electrical_cost_matches_an_independent_quadrature_of_the_orbit(ctu_j):
    p, x = ctu_j.problem, ctu_j.x
    o = p.orbit(x, p.dense(512))                   # orbit samples on 513 Chebyshev points of s
    R, G, kt = MOTOR["resistance"], MOTOR["gear_ratio"], MOTOR["torque_constant"]
    # the DC motor model written out: P = tau omega + R i^2, i = tau / (G k_t); omega the actuated joint rates
    P = o.tau * o.dq[p.act] + R * (o.tau / (G * kt)) ** 2
    dtds = (o.theta_minus - o.theta_plus) / o.dtheta
    eps = POWER_SMOOTHING
    smooth = _richardson_trapezoid(np.sum(0.5 * (P + np.sqrt(P ** 2 + eps ** 2)), axis=0) * dtds, o.s)
    exact = _richardson_trapezoid(np.sum(np.maximum(P, 0.0), axis=0) * dtds, o.s)
    mgl = p.weight * o.step_length
    smooth, exact = smooth / mgl, exact / mgl
    # on 513 points Clenshaw-Curtis and the extrapolated trapezoid agree to ~1e-9 (measured); 1e-6 leaves room for
    # the trapezoid's remaining error at the near-kinks of the smoothed max(0, P)
    assert o.electrical == pytest.approx(smooth, rel=1e-6)
    # on the optimization grid (33 points) the near-kinks cost accuracy: measured 2.8e-4 relative; 1e-3 bounds it
    assert ctu_j.orbit.electrical == pytest.approx(smooth, rel=1e-3)
    # the smoothing only adds: at most eps / 2 per joint at every instant
    bound = p.k * eps / 2 * o.period / mgl
    assert 0.0 < smooth - exact <= bound
    # and the report carries it, whatever the objective
    d = ctu_j.summary()
    assert d["objective"] == "torque" and d["electrical_cost"] == ctu_j.orbit.electrical
    assert d["motor"] == {"resistance": [1.0], "gear_ratio": [50.0], "torque_constant": [0.02], "regeneration": False}


def test_ideal_regenerative_motor_gives_the_net_mechanical_work(ctu_j):
    # R = 0 and regeneration: E = int sum tau omega dt, the net work of the joints over a step; on the periodic orbit
    # it equals the energy the impact takes, E(q-, dq-) - E(q+, dq+) (total energy, model.total_energy)
    p0 = _with_motor(ctu_j.problem, **MOTOR | {"resistance": 0.0, "regeneration": True})
    o = p0.orbit(ctu_j.x)
    m = p0.model
    loss = m.total_energy(o.q[:, -1], o.dq[:, -1]) - m.total_energy(o.q[:, 0], o.dq[:, 0])
    assert loss > 0
    # both sides are spectral quadratures of analytic integrands on the same 33 nodes: measured 3e-14 relative;
    # 1e-9 is far above round-off and far below any modelling difference (a copper loss of 1e-3 ohm is 1e-4)
    assert o.electrical == pytest.approx(loss / (p0.weight * o.step_length), rel=1e-9)
    # with copper losses the cost is larger, by the integral of R i^2 >= 0
    o1 = _with_motor(ctu_j.problem, **MOTOR | {"regeneration": True}).orbit(ctu_j.x)
    assert o1.electrical > o.electrical
    # without regeneration (per-joint max(0, P)) it is larger again
    assert ctu_j.orbit.electrical > o1.electrical


def test_cli_cost_electrical_beats_the_torque_optimal_gait(ctu_j, tmp_path, capsys):
    from underwalk.cli.main import main

    rc = main(["design", "four-link-ctu", "--speed", "0.3", "--max-torque", "5", "--starts", "1", "--film-steps", "0",
               "--cost", "electrical", "--motor-resistance", "1", "--gear-ratio", "50,50,50", "--torque-constant",
               "0.02", "--quiet", "--json", "--out", str(tmp_path)])
    assert rc == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert d["status"] in ("optimal", "feasible") and d["objective"] == "electrical"
    assert d["motor"]["gear_ratio"] == [50.0, 50.0, 50.0]
    # a local optimum of the electrical cost is no worse than the J-optimal gait of the same robot and targets
    # (1e-6 relative: SLSQP's ftol 1e-9 on the scaled cost, with room); measured 0.032 against 0.072
    assert d["electrical_cost"] <= ctu_j.orbit.electrical * (1 + 1e-6)
    assert d["cost"] >= ctu_j.orbit.cost * (1 - 1e-6)           # and J pays for it
    assert d["speed"] == pytest.approx(0.3, rel=1e-6)
    text = (tmp_path / "gait.toml").read_text()
    assert "[gait.motor]" in text and "electrical_cost" in text


@pytest.mark.parametrize("flags, message", [
    ([], "--cost electrical needs the motor model: --motor-resistance R"),
    (["--motor-resistance", "1", "--gear-ratio", "50"], "--cost electrical needs --torque-constant too"),
    (["--motor-resistance", "-1", "--gear-ratio", "50", "--torque-constant", "0.02"],
     "--motor-resistance '-1': motor resistance = -1.0: must be finite and >= 0"),
    (["--motor-resistance", "1", "--gear-ratio", "50,x", "--torque-constant", "0.02"], "--gear-ratio '50,x'"),
    (["--motor-resistance", "1", "--gear-ratio", "0", "--torque-constant", "0.02"], "--gear-ratio '0'.*> 0"),
    (["--motor-resistance", "1", "--gear-ratio", "50,50", "--torque-constant", "0.02"],
     r"gear_ratio \(--gear-ratio\) has 2 values; the robot has 3 actuated joints \(q2, q3, q4\)"),
])
def test_cli_bad_motor_flags_are_named(flags, message, tmp_path, capsys):
    from underwalk.cli.main import main

    rc = main(["design", "four-link-ctu", "--speed", "0.3", "--starts", "1", "--max-iter", "1", "--film-steps", "0",
               "--cost", "electrical", *flags, "--quiet", "--out", str(tmp_path / "out")])
    assert rc == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    import re
    assert re.search(message, err), err


def test_cli_partial_motor_with_another_cost_is_named(tmp_path, capsys):
    from underwalk.cli.main import main

    rc = main(["design", "compass-gait", "--speed", "0.3", "--gear-ratio", "50", "--quiet", "--out", str(tmp_path)])
    assert rc == 2
    assert "the motor model needs --motor-resistance, --torque-constant too" in capsys.readouterr().err


def test_python_api_motor_is_validated_and_immutable():
    with pytest.raises(ParameterError, match="objective = 'electrical' needs a motor"):
        design_gait("compass-gait", speed=0.3, objective="electrical")
    with pytest.raises(ParameterError, match="unknown key 'inductance'"):
        design_gait("compass-gait", speed=0.3, motor=MOTOR | {"inductance": 1e-3})
    with pytest.raises(ParameterError, match="torque_constant missing"):
        design_gait("compass-gait", speed=0.3, motor={"resistance": 1.0, "gear_ratio": 50.0})
    with pytest.raises(ParameterError, match=r"motor gear_ratio\[1\] = nan"):
        Motor(1.0, (50.0, float("nan")), 0.02)
    with pytest.raises(ParameterError, match="motor resistance = True: must be a number"):
        Motor(True, 50.0, 0.02)
    with pytest.raises(ParameterError, match="regeneration = 'yes'"):
        Motor(1.0, 50.0, 0.02, regeneration="yes")
    m = Motor.of(MOTOR)
    assert m.resistance == (1.0,) and m.gear_ratio == (50.0,) and Motor.of(m) is m and Motor.of(None) is None
    with pytest.raises(AttributeError):
        m.resistance = (2.0,)
