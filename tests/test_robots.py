"""The robots: CTU mass properties against the thesis, geometry, relabeling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from underwalk import robots
from underwalk.robots.parts import load_parts

Q_START = np.array([-0.1213, 3.6025, -0.2, 0.2])   # thesis 4.2.2, chapter-4 coordinates
Q_END = np.array([0.3390, 2.6787, -0.2, 0.2])


def test_ctu_parts_reproduce_thesis_numbers():
    # The thesis prints 4 decimals in cm and kg cm^2: agree to half a unit of the last digit.
    spec = load_parts()
    shank, thigh = spec.segments["shank"], spec.segments["thigh"]
    assert shank.length == pytest.approx(0.268)
    assert thigh.length == pytest.approx(0.25)
    assert shank.mass == pytest.approx(0.2645, abs=1e-12)
    assert thigh.mass == pytest.approx(0.5915, abs=1e-12)
    assert shank.com * 100 == pytest.approx(20.1497, abs=5e-5)
    assert thigh.com * 100 == pytest.approx(16.7794, abs=5e-5)
    assert (shank.length - shank.com) * 100 == pytest.approx(6.6503, abs=5e-5)
    assert (thigh.length - thigh.com) * 100 == pytest.approx(8.2206, abs=5e-5)
    assert shank.inertia * 1e4 == pytest.approx(19.6306, abs=5e-5)
    assert thigh.inertia * 1e4 == pytest.approx(68.7128, abs=5e-5)


def test_ctu_robot_links_mirrored():
    w = robots.four_link_ctu()
    l1, l2, l3, l4 = w.params.links
    assert (l3.com * 100, l4.com * 100) == (pytest.approx(8.2206, abs=5e-5), pytest.approx(6.6503, abs=5e-5))
    assert l1.inertia == l4.inertia and l2.inertia == l3.inertia
    assert w.params.actuated == (False, True, True, True)
    assert w.is_symmetric()


def test_thesis_postures_step_geometry():
    """Notes section 1: the start posture puts the swing foot 0.235 m behind at ground
    height, the end posture 0.236 m ahead about 3 mm below the ground."""
    w = robots.four_link_ctu()
    x0, y0 = w.foot_position(Q_START)
    xf, yf = w.foot_position(Q_END)
    assert x0 == pytest.approx(-0.235, abs=1e-3) and abs(y0) < 4e-3
    assert xf == pytest.approx(0.236, abs=1e-3) and -4e-3 < yf < 0
    # the hip is above both feet
    assert w.hip_position(Q_START)[1] > 0.45


def test_relabel_swaps_legs():
    w = robots.four_link_ctu()
    q_new = w.relabel(Q_END)
    # the end posture is the start posture with the legs swapped (to the thesis's 4 decimals)
    np.testing.assert_allclose(q_new, Q_START, atol=3e-3)
    assert q_new[1] == pytest.approx(2 * math.pi - Q_END[1])
    assert (q_new[2], q_new[3]) == (-Q_END[3], -Q_END[2])
    # joints seen from the new stance foot are the old ones reversed, shifted by the foot
    old = w.joint_positions(Q_END)
    new = w.joint_positions(q_new)
    np.testing.assert_allclose(new, old[::-1] - old[-1], atol=1e-12)
    # relabeling twice is the identity, and velocities map by the derivative of the map
    rng = np.random.default_rng(2)
    q, dq = Q_END + rng.normal(0, 0.1, 4), rng.normal(0, 2, 4)
    q2, dq2 = w.relabel(*w.relabel(q, dq))
    np.testing.assert_allclose(q2, q, atol=1e-12)
    np.testing.assert_allclose(dq2, dq, atol=1e-12)
    h = 1e-6
    _, dq_new = w.relabel(q, dq)
    fd = (w.relabel(q + h * dq) - w.relabel(q - h * dq)) / (2 * h)
    np.testing.assert_allclose(dq_new, fd, atol=1e-8)
    # kinetic energy is the same motion seen from the other foot... only up to the moving
    # pivot, so check the invariant that does hold: the foot-to-foot vector flips sign
    np.testing.assert_allclose(w.foot_position(q_new), -w.foot_position(Q_END), atol=1e-12)


def test_chain_and_thesis_coordinates_describe_the_same_robot():
    thesis = robots.four_link_ctu()
    chain = robots.four_link_ctu(coordinates="chain")
    rng = np.random.default_rng(4)
    P = thesis.coords.permutation_matrix()
    for _ in range(10):
        q, dq = rng.uniform(-3, 3, 4), rng.uniform(-3, 3, 4)
        th, dth = thesis.to_chain(q), thesis.to_chain(dq)
        np.testing.assert_array_equal(thesis.from_chain(th), q)
        np.testing.assert_allclose(thesis.joint_positions(q), chain.joint_positions(th), atol=1e-14)
        np.testing.assert_allclose(thesis.mass_matrix(q), P @ chain.mass_matrix(th) @ P.T, atol=1e-14)
        np.testing.assert_allclose(thesis.bias(q, dq), P @ chain.bias(th, dth), atol=1e-12)
    # inputs follow the robot's own coordinate order: tau = (tau2, tau3, tau4) of thesis (4.7)
    np.testing.assert_array_equal(thesis.input_matrix(), np.vstack([np.zeros(3), np.eye(3)]))
    np.testing.assert_array_equal(chain.input_matrix(), np.vstack([np.zeros(3), np.eye(3)]))


def test_ideal_four_link_uniform_rods():
    w = robots.four_link_ideal(length=0.3, mass=0.4)
    for link in w.params.links:
        assert link.com == pytest.approx(0.15) and link.inertia == pytest.approx(0.4 * 0.09 / 12)
    assert w.is_symmetric()


def test_acrobot_parameters_documented_defaults():
    a = robots.acrobot()
    assert [k.length for k in a.params.links] == [1.0, 2.0]
    assert a.input_matrix().tolist() == [[0.0], [1.0]]


def test_get_by_name():
    assert robots.get("four-link-ctu").name == "four-link-ctu"
    with pytest.raises(ValueError, match="unknown robot 'bogus'"):
        robots.get("bogus")
