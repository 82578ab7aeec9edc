"""Fuzzing the public API (issue 13) and the bounds of every loop.

``StopRule``, ``Gains``, ``Scenario.run`` overrides and the limit variables
get arbitrary Python values; the oracle: either the documented error
(ParameterError / ConfigError, one line naming the argument) or an object
whose fields have the documented types (bools are bools, numbers finite
floats). The embedding's integration loop ends with ``step_limit`` at its
step bound.

Budget: ``UNDERWALK_FUZZ_EXAMPLES`` (default 25) examples per test.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from underwalk.errors import ConfigError, ParameterError
from underwalk.scenario import load_scenario
from underwalk.sim import Gains, StopRule
from underwalk.sim.result import STATUSES

N = int(os.environ.get("UNDERWALK_FUZZ_EXAMPLES", "25"))
FUZZ = settings(max_examples=N, deadline=None, database=None, derandomize=os.environ.get("UNDERWALK_FUZZ_RANDOM") is None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

anything = st.one_of(
    st.none(), st.booleans(), st.integers(-(10 ** 400), 10 ** 400), st.floats(allow_nan=True, allow_infinity=True),
    st.complex_numbers(max_magnitude=10), st.text(max_size=5), st.lists(st.floats(-10, 10), max_size=4),
    st.just(np.float64(0.05)), st.just(np.bool_(True)), st.just(np.array([1.0, 2.0])), st.just(object()),
    st.floats(0, 1),
)

STOP_FIELDS = ["foot_strike", "strike_tolerance", "strike_distance", "scuff", "phase_end", "hip_min", "q1_reverse",
               "max_velocity", "singular_tol"]


@FUZZ
@given(st.dictionaries(st.sampled_from(STOP_FIELDS), st.one_of(anything, st.sampled_from(["stop", "ignore", "no"])),
                       max_size=4))
def test_fuzz_stop_rule(kwargs):
    try:
        s = StopRule(**kwargs)
    except ParameterError as exc:
        bad = [k for k in kwargs if f"stop.{k}" in str(exc)]
        assert bad and "\n" not in str(exc), str(exc)
        return
    assert s.foot_strike in (True, False) and type(s.foot_strike) is bool and type(s.q1_reverse) is bool
    for name in ("strike_tolerance", "strike_distance", "max_velocity", "singular_tol"):
        v = getattr(s, name)
        assert type(v) is float and math.isfinite(v) and v >= 0
    assert s.max_velocity > 0 and s.scuff in ("stop", "continue", "ignore")
    for name in ("phase_end", "hip_min"):
        v = getattr(s, name)
        assert v is None or (type(v) is float and math.isfinite(v))


@FUZZ
@given(anything, anything)
def test_fuzz_gains(k1, k2):
    try:
        g = Gains(k1, k2)
    except ParameterError as exc:
        assert "gains" in str(exc) and "\n" not in str(exc)
        return
    assert len(g.k1) == len(g.k2) >= 1
    assert all(type(v) is float and math.isfinite(v) and v >= 0 for v in g.k1 + g.k2)


@FUZZ
@given(anything, anything)
def test_fuzz_gain_constructors(a, b):
    for make, name in ((lambda: Gains.poles(a, b), "poles"), (lambda: Gains.thesis(a), "gain K")):
        try:
            g = make()
        except ParameterError as exc:
            assert name in str(exc) or "gains" in str(exc), str(exc)
            continue
        assert all(math.isfinite(v) and v >= 0 for v in g.k1 + g.k2)


SC = load_scenario("thesis-lagrange4")


@FUZZ
@given(st.dictionaries(st.sampled_from(["dq1", "gain", "t_max"]), anything, max_size=3),
       st.dictionaries(st.sampled_from(["rtol", "atol", "max_step", "bogus"]), anything, max_size=2))
def test_fuzz_scenario_overrides(over, run_opts):
    over.setdefault("t_max", 0.05)               # short runs
    t0 = time.monotonic()
    try:
        res = SC.run(**over, **run_opts)
    except ConfigError as exc:
        assert SC.source in str(exc) and "\n" not in str(exc), str(exc)
        return
    assert res.status in STATUSES and np.all(np.isfinite(res.t))
    assert time.monotonic() - t0 < 60          # a 0.05 s step takes milliseconds


@pytest.mark.parametrize("text", ["abc", "-1", "0", "1.5", "inf", "nan", "1e3"])
def test_limit_variables_are_checked(monkeypatch, capsys, text):
    from underwalk.cli.main import main

    monkeypatch.setenv("UNDERWALK_MAX_REPEAT", text)
    rc = main(["simulate", "thesis-lagrange4", "--t-max", "0.01", "--repeat", "2"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "UNDERWALK_MAX_REPEAT" in err, err


def test_limit_variable_raises_the_bound(monkeypatch, capsys):
    from underwalk import limits
    from underwalk.cli.main import main

    assert limits.get("repeat") == limits.LIMITS["repeat"].default
    monkeypatch.setenv("UNDERWALK_MAX_REPEAT", "2")
    assert main(["simulate", "thesis-lagrange4", "--t-max", "0.01", "--repeat", "3"]) == 2
    assert "--repeat = 3 is above the bound repeat = 2" in capsys.readouterr().err
    assert main(["simulate", "thesis-lagrange4", "--t-max", "0.01", "--repeat", "2"]) == 0


@pytest.fixture(scope="module")
def controller():
    from underwalk.embedding import build_controller

    return build_controller()


def test_embedding_loop_ends_at_its_step_bound(controller):
    from underwalk.embedding.simulate import simulate_embedding

    ref = controller.reference
    res = simulate_embedding(controller, ref.q_start, ref.dq_start, max_steps=40, max_step=1e-5)
    assert res.status == "step_limit" and "40" in res.message
    assert 0 < res.t_end < 40 * 1e-5 + 1e-12                 # 40 steps of at most max_step each


def test_embedding_default_bounds_come_from_limits(controller, monkeypatch):
    from underwalk.embedding.simulate import simulate_embedding

    monkeypatch.setenv("UNDERWALK_MAX_STEPS", "300")
    ref = controller.reference
    # 0.002 s in steps of at most 1e-6 s needs 2000 steps: the bound of 300 ends the run first
    res = simulate_embedding(controller, ref.q_start, ref.dq_start, t_max=0.002, max_step=1e-6, sample_step=1e-5)
    assert res.status == "step_limit" and res.t_end < 300 * 1e-6 + 1e-12


def test_limits_command_lists_every_bound_in_force(monkeypatch, capsys):
    from underwalk import limits
    from underwalk.cli.main import main

    monkeypatch.setenv("UNDERWALK_MAX_KNOTS", "7")
    assert main(["limits"]) == 0
    out = capsys.readouterr().out
    for lim in limits.LIMITS.values():
        assert lim.env in out
    assert any(line.split()[:2] == ["knots", "7"] for line in out.splitlines())
