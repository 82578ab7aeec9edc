"""The compass-gait robot against the point-mass model of Goswami, Thuilot & Espiau (1998).

The reference formulas are written out here from the paper's model (hip mass mH,
leg masses m at a from the foot and b from the hip, l = a + b) in the paper's
coordinates: absolute leg angles from the upward vertical, counter-clockwise
positive, q = (theta_ns, theta_s) (swing, support). Conversion from underwalk's
chain coordinates (theta1 stance leg clockwise from the vertical, theta2 swing
leg relative, link 2 pointing from the hip to the swing foot)::

    theta_s = -theta1,   theta_ns = pi - theta1 - theta2
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from underwalk import robots
from underwalk.errors import ConfigError, ParameterError
from underwalk.model import contact as C
from underwalk.robots.compass_gait import CompassGait, compass_gait_path, load_compass_gait

MH, M, L, B, G = 10.0, 5.0, 1.0, 0.5, 9.81     # Goswami et al. 1998 / Drake compass_gait_params
A = L - B


@pytest.fixture(scope="module")
def cg():
    return robots.compass_gait()


def _goswami(q, dq):
    th1, th2 = q
    d1, d2 = dq
    return np.array([math.pi - th1 - th2, -th1]), np.array([-(d1 + d2), -d1])


def _goswami_mass(qg):
    ns, s = qg
    c = math.cos(s - ns)
    return np.array([[M * B ** 2, -M * L * B * c],
                     [-M * L * B * c, (MH + M) * L ** 2 + M * A ** 2]])


def test_parameters_from_file(cg):
    cp = load_compass_gait()
    assert (cp.mass_hip, cp.mass_leg, cp.length_leg, cp.center_of_mass_leg, cp.gravity) == (MH, M, L, B, G)
    assert cg.default_slope == 0.0525 and cp.slope == 0.0525
    assert str(compass_gait_path()).endswith("compass_gait.toml")
    l1, l2 = cg.params.links
    # half the hip mass on each leg's hip end: 10 kg, COM 0.75 m from the foot, I = 2 * 5 * 0.25^2
    # a few products and sums of short binary fractions: exact up to one rounding
    assert (l1.mass, l1.com, l1.length) == (pytest.approx(10.0, rel=1e-15), pytest.approx(0.75, rel=1e-15), 1.0)
    assert (l2.mass, l2.com) == (pytest.approx(10.0, rel=1e-15), pytest.approx(0.25, rel=1e-15))
    assert l1.inertia == pytest.approx(0.625, rel=1e-15) and l2.inertia == pytest.approx(0.625, rel=1e-15)
    assert cg.is_symmetric() and C.is_symmetric(cg)
    assert cg.params.gravity == G
    np.testing.assert_array_equal(cg.input_matrix(), [[0.0], [1.0]])   # hip torque only
    assert isinstance(cg, CompassGait) and isinstance(cg, robots.Walker)
    assert robots.get("compass-gait").name == "compass-gait"
    assert robots.get("compass_gait").n == 2
    assert "compass-gait" in robots.NAMES
    text = cg.describe()
    assert "mH = 10 kg" in text and "a = 0.5 m" in text and "compass_gait.toml" in text


def test_energies_match_point_mass_formulas(cg):
    rng = np.random.default_rng(11)
    for _ in range(20):
        q, dq = rng.uniform(-3, 3, 2), rng.uniform(-4, 4, 2)
        qg, dqg = _goswami(q, dq)
        ns, s = qg
        K_ref = 0.5 * dqg @ _goswami_mass(qg) @ dqg
        P_ref = G * ((M * A + M * L + MH * L) * math.cos(s) - M * B * math.cos(ns))
        # the same sums in another order: rounding of O(100) J values
        assert cg.kinetic_energy(q, dq) == pytest.approx(K_ref, rel=1e-12, abs=1e-12)
        assert cg.potential_energy(q) == pytest.approx(P_ref, rel=1e-12, abs=1e-11)
        # and from the point positions directly: hip, both leg masses
        hip = L * np.array([-math.sin(s), math.cos(s)])
        y = (M * A * math.cos(s) + MH * hip[1] + M * (hip[1] - B * math.cos(ns)))
        assert cg.potential_energy(q) == pytest.approx(G * y, rel=1e-12, abs=1e-11)
        # the hip of the paper's picture is underwalk's joint 1 (same world frame after the conversion)
        np.testing.assert_allclose(cg.hip_position(q), hip, rtol=1e-15, atol=1e-15)


def test_forward_dynamics_matches_goswami_equations(cg):
    """The paper's equation of motion: M(q) ddq + N(q, dq) dq + g(q) = Q, q = (theta_ns, theta_s)::

        N = [[0, m l b sin(s - ns) ds], [-m l b sin(s - ns) dns, 0]]
        g = [m b g sin ns, -(mH l + m a + m l) g sin s]

    A hip torque tau on theta2 = pi - ns + s (virtual work tau d theta2) is Q = (-tau, tau).
    """
    rng = np.random.default_rng(12)
    for _ in range(20):
        q, dq = rng.uniform(-3, 3, 2), rng.uniform(-4, 4, 2)
        tau = rng.uniform(-10, 10, 1)
        ddq = cg.forward_dynamics(q, dq, tau)
        qg, dqg = _goswami(q, dq)
        ddqg = np.array([-(ddq[0] + ddq[1]), -ddq[0]])
        ns, s = qg
        dns, ds = dqg
        sn = math.sin(s - ns)
        N = np.array([[0.0, M * L * B * sn * ds], [-M * L * B * sn * dns, 0.0]])
        grav = np.array([M * B * G * math.sin(ns), -(MH * L + M * A + M * L) * G * math.sin(s)])
        resid = _goswami_mass(qg) @ ddqg + N @ dqg + grav - np.array([-tau[0], tau[0]])
        # terms of O(100-1000) N m summed: 1e-10 relative to their size
        scale = np.abs(_goswami_mass(qg) @ ddqg).max() + np.abs(grav).max() + abs(tau[0])
        assert np.abs(resid).max() <= 1e-10 * scale


def _goswami_impact(qg_minus, dqg_minus):
    """The paper's impact map: Q+(alpha) dq+ = Q-(alpha) dq-, q = (ns, s), legs swapped after.

    Q- (angular momentum before, about the impact point / of the trailing leg about the hip):
        [[-m a b, -m a b + (mH l^2 + 2 m a l) cos 2 alpha], [0, -m a b]]
    Q+ (after, new labels):
        [[m b (b - l cos 2 alpha), m l (l - b cos 2 alpha) + m a^2 + mH l^2], [m b^2, -m b l cos 2 alpha]]
    with 2 alpha the inter-leg angle, cos 2 alpha = cos(ns - s).
    """
    ns, s = qg_minus
    c2 = math.cos(ns - s)
    Qm = np.array([[-M * A * B, -M * A * B + (MH * L ** 2 + 2 * M * A * L) * c2],
                   [0.0, -M * A * B]])
    Qp = np.array([[M * B * (B - L * c2), M * L * (L - B * c2) + M * A ** 2 + MH * L ** 2],
                   [M * B ** 2, -M * B * L * c2]])
    return np.linalg.solve(Qp, Qm @ dqg_minus)


def test_impact_matches_goswami_closed_form(cg):
    rng = np.random.default_rng(13)
    for gamma in (0.0, 0.0525, 0.1):
        for alpha in (0.15, 0.2, 0.3):
            # heel strike on the slope: isosceles triangle about the ground normal
            q = np.array([gamma + alpha, math.pi - 2 * alpha])
            assert abs(C.swing_foot_height(cg, q, gamma)) < 1e-14     # cosines of O(1) angles: rounding
            # walking toward +x: the stance leg rotates clockwise (dtheta1 > 0), the swing leg swings
            # forward (its absolute angle phi2 = theta1 + theta2 decreases)
            d1, dphi2 = rng.uniform(0.5, 2.0), rng.uniform(-3.0, -0.5)
            dq = np.array([d1, dphi2 - d1])
            res = C.impact(cg, q, dq, slope=gamma)
            qg, dqg = _goswami(q, dq)
            dqg_plus = _goswami_impact(qg, dqg)      # (new ns = old stance leg, new s = old swing leg)
            # underwalk's post-impact velocities in the old labels -> the paper's new labels:
            #   new ns = old stance leg: rate -dtheta1+;  new s = old swing leg: rate -(dtheta1+ + dtheta2+)
            ours = np.array([-res.dq[0], -(res.dq[0] + res.dq[1])])
            # two 2x2 solves of well-conditioned systems: rounding only
            np.testing.assert_allclose(ours, dqg_plus, rtol=1e-11, atol=1e-12 * np.abs(dqg).max())
            # the same through relabel: new theta1' = -s+, theta2' follows
            _qn, dqn = C.relabel(cg, q, res.dq)
            np.testing.assert_allclose(-dqn[0], dqg_plus[1], rtol=1e-11, atol=1e-12 * np.abs(dqg).max())
            # a walking strike: the normal impulse pushes up, the trailing foot lifts off
            assert res.impulse[1] > 0
            assert res.lift_off_velocity_ground[1] > 0


def test_relabel_on_the_strike_posture(cg):
    # the isosceles strike posture relabels to its mirror image: theta1' = -alpha on flat ground
    alpha = 0.2
    q = np.array([alpha, math.pi - 2 * alpha])
    qn = C.relabel(cg, q)
    np.testing.assert_allclose(qn, [-alpha, math.pi + 2 * alpha], atol=1e-15)    # sums of angles ~ pi: rounding
    np.testing.assert_array_equal(qn, cg.relabel(q))


def test_overrides_and_file_errors(tmp_path):
    w = robots.compass_gait(mass_hip=20.0, center_of_mass_leg=0.3)
    l1, l2 = w.params.links
    # the formulas of the module docstring, evaluated in another order: a few roundings
    assert l1.mass == pytest.approx(15.0, rel=1e-14)
    assert l2.com == pytest.approx(5 * 0.3 / 15, rel=1e-14)            # m b / (m + mH/2) from the hip
    assert l1.com == pytest.approx((5 * 0.7 + 10 * 1.0) / 15, rel=1e-14)
    # the point-mass inertia about the COM of the swing link: m (b - c)^2 + (mH / 2) c^2
    c = 5 * 0.3 / 15
    assert l2.inertia == pytest.approx(5 * (0.3 - c) ** 2 + 10 * c ** 2, rel=1e-14)
    assert w.is_symmetric()
    with pytest.raises(ParameterError, match=r"center_of_mass_leg = 1.5 m"):
        robots.compass_gait(center_of_mass_leg=1.5)
    text = compass_gait_path().read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("mass_leg = 5.0", "mass_leg = -5.0"))
    with pytest.raises(ConfigError, match=r"bad.toml: parameters.mass_leg = -5.0"):
        load_compass_gait(bad)
    bad.write_text(text.replace("mass_leg = 5.0", "mass_legs = 5.0"))
    with pytest.raises(ConfigError, match=r"unknown key parameters.mass_legs"):
        load_compass_gait(bad)
    bad.write_text(text.replace("gravity = 9.81", ""))
    with pytest.raises(ConfigError, match=r"parameters.gravity is missing"):
        load_compass_gait(bad)
    bad.write_text(text.replace("slope = 0.0525", "slope = 3.0"))
    with pytest.raises(ConfigError, match=r"slope = 3.0 rad"):
        load_compass_gait(bad)
    with pytest.raises(ConfigError, match=r"no such compass-gait parameter file"):
        load_compass_gait(tmp_path / "missing.toml")
