"""Bad input gets a clear error naming the field and the value."""

from __future__ import annotations

import numpy as np
import pytest

import underwalk as uw
from underwalk import robots
from underwalk.errors import ConfigError, ParameterError, ShapeError
from underwalk.robots.parts import load_parts

GOOD = dict(lengths=[1.0, 1.0], masses=[1.0, 1.0], coms=[0.5, 0.5], inertias=[0.1, 0.1])


@pytest.mark.parametrize("key, value, match", [
    ("masses", [1.0, -0.1], r"link2.mass = -0.1 kg: must be > 0"),
    ("masses", [0.0, 1.0], r"link1.mass = 0.0 kg: must be > 0"),
    ("lengths", [1.0, 0.0], r"link2.length = 0.0 m: must be > 0"),
    ("inertias", [-1e-3, 0.1], r"link1.inertia = -0.001 kg m\^2: must be >= 0"),
    ("coms", [0.5, 1.5], r"link2.com = 1.5 m: the centre of mass must lie on the link"),
    ("coms", [-0.1, 0.5], r"link1.com = -0.1 m"),
    ("masses", [1.0, float("nan")], r"link2.mass = nan: must be finite"),
    ("lengths", [1.0, "a"], r"link2.length = 'a': must be a number"),
    ("masses", [1.0], r"per-link arrays differ in length"),
])
def test_bad_parameters(key, value, match):
    kw = dict(GOOD)
    kw[key] = value
    with pytest.raises(ParameterError, match=match):
        uw.planar_chain(**kw)


def test_bad_gravity_and_actuation():
    with pytest.raises(ParameterError, match="gravity = -9.81"):
        uw.planar_chain(**GOOD, gravity=-9.81)
    with pytest.raises(ParameterError, match="actuated has 3 entries but the chain has 2 links"):
        uw.planar_chain(**GOOD, actuated=[False, True, True])


def test_bad_state_arrays():
    m = robots.four_link_ctu()
    with pytest.raises(ShapeError, match=r"q must have shape \(4,\), got shape \(3,\)"):
        m.mass_matrix([0.0, 0.0, 0.0])
    with pytest.raises(ShapeError, match=r"dq must have shape \(4,\), got shape \(2, 4\)"):
        m.bias(np.zeros(4), np.zeros((2, 4)))
    with pytest.raises(ShapeError, match=r"q\[2\] = nan: must be finite"):
        m.gravity_vector([0.0, 3.0, np.nan, 0.0])
    with pytest.raises(ShapeError, match=r"tau must have shape \(3,\), got shape \(4,\)"):
        m.forward_dynamics(np.zeros(4), np.zeros(4), np.zeros(4))
    with pytest.raises(ShapeError, match=r"dq\[0\] = inf"):
        m.kinetic_energy(np.zeros(4), [np.inf, 0, 0, 0])
    with pytest.raises(ShapeError, match="q = 'abc'"):
        m.foot_position("abc")


def write(tmp_path, text):
    p = tmp_path / "robot.toml"
    p.write_text(text)
    return p


BASE = """
[robot]
name = "r"
chain = [{ segment = "a" }, { segment = "a", reversed = true }]
[segments.a]
length = 0.3
parts = [{ name = "rod", mass = 0.1, position = 0.15, shape = "bar", bar_length = 0.3 }, %s]
"""


@pytest.mark.parametrize("extra, match", [
    ('{ name = "m", mass = -1.0, position = 0.1 }', r"segments.a.parts\[1\].mass = -1.0: must be > 0"),
    ('{ name = "m", mass = 1.0, position = 0.5 }', r"segments.a.parts\[1\].position = 0.5 m: must lie on the segment"),
    ('{ name = "m", mass = 1.0, position = 0.1, shape = "cube" }', r"segments.a.parts\[1\].shape = 'cube'"),
    ('{ name = "m", mass = 1.0, position = 0.1, colour = "red" }', r"unknown key segments.a.parts\[1\].colour"),
    ('{ name = "m", mass = "heavy", position = 0.1 }', r"segments.a.parts\[1\].mass = 'heavy': must be a finite number"),
    ('{ name = "m", position = 0.1 }', r"segments.a.parts\[1\].mass is missing"),
])
def test_bad_parts_file_names_file_and_key(tmp_path, extra, match):
    p = write(tmp_path, BASE % extra)
    with pytest.raises(ConfigError, match=match) as info:
        load_parts(p)
    assert str(p) in str(info.value)


def test_parts_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="no such parts file"):
        load_parts(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_parts(write(tmp_path, "[robot\n"))
    bad_chain = BASE.replace('segment = "a" }', 'segment = "b" }') % '{ name = "m", mass = 1.0, position = 0.1 }'
    with pytest.raises(ConfigError, match=r"robot.chain\[0\].segment = 'b': no such segment"):
        load_parts(write(tmp_path, bad_chain))


def test_custom_parts_file_builds_a_robot(tmp_path):
    p = write(tmp_path, BASE % '{ name = "m", mass = 0.2, position = 0.3 }')
    spec = load_parts(p)
    seg = spec.segments["a"]
    assert seg.mass == pytest.approx(0.3)
    assert seg.com == pytest.approx((0.1 * 0.15 + 0.2 * 0.3) / 0.3)
    links = spec.links()
    assert links[1].com == pytest.approx(0.3 - seg.com)


# ---------------------------------------------------------------------------- issue 13: hostile input


def test_parts_bar_must_lie_on_its_segment(tmp_path):
    bar = '{ name = "m", mass = 1.0, position = 0.134, shape = "bar", bar_length = 50.0 }'
    text = (BASE % bar).replace("length = 0.3\n", "length = 0.268\n").replace(
        "position = 0.15, shape = \"bar\", bar_length = 0.3 }", "position = 0.134, shape = \"bar\", bar_length = 0.25 }")
    with pytest.raises(ConfigError, match=r"segments.a.parts\[1\].bar_length = 50.0 m: a bar centred at 0.134 m"
                       r" spans \[-24.866, 25.134\] m, off the segment \[0, 0.268\] m"):
        load_parts(write(tmp_path, text))
    load_parts(None)                       # the shipped CTU file's bars (0.25 m rods) do lie on their segments


@pytest.mark.parametrize("extra, match", [
    ("{ name = 'm', mass = 1%s, position = 0.1 }" % ("0" * 400), r"mass = -?<an integer of about 401 digits>: too large"),
    ("{ name = 'm', mass = true, position = 0.1 }", r"mass = True: must be a finite number, not a bool"),
    ("{ name = 'm', mass = nan, position = 0.1 }", r"mass = nan: must be finite"),
    ("{ name = 3, mass = 1.0, position = 0.1 }", r"parts\[1\].name = 3: must be a string"),
    ("{ name = 'm', mass = 1.0, position = 0.1, bar_length = 0.1 }", r"bar_length applies only to shape = 'bar'"),
])
def test_parts_file_types_and_huge_numbers(tmp_path, extra, match):
    with pytest.raises(ConfigError, match=match):
        load_parts(write(tmp_path, BASE % extra))


def test_parts_file_links_are_bounded(tmp_path, monkeypatch):
    chain = ", ".join(['{ segment = "a" }'] * 13)
    text = (BASE % '{ name = "m", mass = 1.0, position = 0.1 }').replace(
        'chain = [{ segment = "a" }, { segment = "a", reversed = true }]', f"chain = [{chain}]")
    with pytest.raises(ConfigError, match=r"robot.chain has 13 links, which is above the bound links = 12.*"
                       r"UNDERWALK_MAX_LINKS"):
        load_parts(write(tmp_path, text))
    monkeypatch.setenv("UNDERWALK_MAX_LINKS", "13")        # raised deliberately: accepted
    assert len(load_parts(write(tmp_path, text)).chain) == 13


def test_stop_rule_and_gains_types():
    from underwalk.sim import Gains, StopRule

    with pytest.raises(ParameterError, match=r"stop.foot_strike = 'no': must be a bool"):
        StopRule(foot_strike="no")
    with pytest.raises(ParameterError, match=r"stop.q1_reverse = 1: must be a bool"):
        StopRule(q1_reverse=1)
    with pytest.raises(ParameterError, match=r"stop.strike_distance = nan: must be finite"):
        StopRule(strike_distance=float("nan"))
    with pytest.raises(ParameterError, match=r"stop.strike_distance = -0.05 m: must be >= 0"):
        StopRule(strike_distance=-0.05)
    with pytest.raises(ParameterError, match=r"stop.hip_min = inf: must be finite"):
        StopRule(hip_min=float("inf"))
    with pytest.raises(ParameterError, match=r"gains.k1\[0\] = \(1\+1j\): must be a finite number, not a complex"):
        Gains([1 + 1j], [1])
    with pytest.raises(ParameterError, match=r"gains.k2\[0\] = True: must be a finite number, not a bool"):
        Gains([1.0], [True])
    with pytest.raises(ParameterError, match=r"gains.k1 = None"):
        Gains(None, [1.0])
    with pytest.raises(ParameterError, match=r"gains.k1\[0\] = 1e\+308 is above the bound gain = 1e\+09"):
        Gains([1e308], [1.0])
    s = StopRule(strike_distance=1, hip_min=0)          # integers are numbers: stored as floats
    assert isinstance(s.strike_distance, float) and s.foot_strike is True


def test_validation_layer_messages():
    from underwalk import _validate as V

    with pytest.raises(ParameterError, match=r"x = 'a': must be a finite number, not a str"):
        V.number("a", "x")
    with pytest.raises(ParameterError, match=r"x = <an integer of about 401 digits>: too large for a float"):
        V.number(10 ** 400, "x")
    with pytest.raises(ParameterError, match=r"x = 0.0 m: must be > 0"):
        V.number(0.0, "x", lo=0.0, lo_open=True, unit="m")
    with pytest.raises(ParameterError, match=r"n = 2.5: must be a whole number"):
        V.integer(2.5, "n")
    with pytest.raises(ParameterError, match=r"v\[1\] = \[1\]: must be a finite number, not a list"):
        V.vector([0, [1]], "v")
    assert V.integer(3.0, "n") == 3 and V.flag(np.bool_(True), "f") is True
