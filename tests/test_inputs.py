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
