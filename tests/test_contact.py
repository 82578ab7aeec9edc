"""Rigid impact, relabeling and stance ground reaction (underwalk.model.contact).

Physics laws checked against quantities computed here independently of
contact.py: link velocities by the forward kinematic recursion, positions and
Jacobians from the compiled kernels, angular momentum written out per link.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from underwalk import robots
from underwalk.errors import ParameterError, ShapeError
from underwalk.model import contact as C
from underwalk.model import planar_chain
from underwalk.model.params import ChainParams, Link
from underwalk.robots.four_link import Walker

RNG_SEED = 20261215


# ----------------------------------------------------------------------------- robots under test


def _random_chain(n: int, rng) -> Walker:
    """A random n-link chain (not symmetric), chain coordinates, default actuation."""
    L = rng.uniform(0.2, 1.0, n)
    params = ChainParams.from_arrays(L, rng.uniform(0.5, 5.0, n), L * rng.uniform(0.1, 0.9, n),
                                     rng.uniform(0.0, 0.3, n))
    return Walker(params, name=f"random-{n}")


def _symmetric_chain(n: int, rng) -> Walker:
    """A random symmetric n-link chain: link i = link n+1-i reversed."""
    half = [Link(float(rng.uniform(0.3, 1.0)), float(rng.uniform(0.5, 3.0)), 0.0, float(rng.uniform(0, 0.2)))
            for _ in range(n // 2)]
    half = [Link(k.length, k.mass, k.length * float(rng.uniform(0.1, 0.9)), k.inertia, f"l{i}")
            for i, k in enumerate(half)]
    mid = []
    if n % 2:
        length = float(rng.uniform(0.3, 1.0))
        mid = [Link(length, float(rng.uniform(0.5, 3.0)), length / 2, float(rng.uniform(0, 0.2)), "mid")]
    links = half + mid + [k.reversed(f"r{i}") for i, k in reversed(list(enumerate(half)))]
    return Walker(ChainParams(tuple(links), 9.81), name=f"symmetric-{n}")


@pytest.fixture(scope="module")
def walkers():
    rng = np.random.default_rng(RNG_SEED)
    return {
        "compass-gait": robots.compass_gait(),
        "four-link-ideal": robots.four_link_ideal(),
        "four-link-ctu": robots.four_link_ctu(),
        "four-link-ctu-chain": robots.four_link_ctu(coordinates="chain"),
        "random-3": _random_chain(3, rng),
        "random-5": _random_chain(5, rng),
    }


ALL = ["compass-gait", "four-link-ideal", "four-link-ctu", "four-link-ctu-chain", "random-3", "random-5"]


def _states(model, rng, k=5):
    """Random states: angles within a few radians, velocities a few rad/s.

    The impact laws are algebraic identities of the impact equations and hold at any configuration
    (the swing foot's position only fixes the point the momentum is taken about), so the foot need
    not be on the ground; the compass-gait tests also use real strike postures.
    """
    for _ in range(k):
        yield rng.uniform(-2.0, 2.0, model.n), rng.uniform(-3.0, 3.0, model.n)


# ----------------------------------------------------------------------------- independent kinematics


def _link_kinematics(model, q, dq, p_dot=(0.0, 0.0)):
    """Per-link COM positions (kernels), COM velocities (recursion), absolute angular rates.

    Velocity recursion: v_joint_0 = dp, v_joint_i = v_joint_{i-1} + l_i (cos phi_i, -sin phi_i) dphi_i,
    v_com_i = v_joint_{i-1} + c_i (cos phi_i, -sin phi_i) dphi_i. Written as a loop, not from Jacobians.
    """
    th = model.to_chain(q)
    dth = model.to_chain(dq)
    links = model.params.links
    phi = 0.0
    dphi = 0.0
    vj = np.array(p_dot, dtype=float)
    v_com, rates = [], []
    for i, link in enumerate(links):
        phi += th[i]
        dphi += dth[i]
        t = np.array([math.cos(phi), -math.sin(phi)])
        v_com.append(vj + link.com * t * dphi)
        vj = vj + link.length * t * dphi
        rates.append(dphi)
    return model.com_positions(q), np.array(v_com), np.array(rates)


def _angular_momentum(model, q, dq, about, p_dot=(0.0, 0.0)):
    """Angular momentum of the robot about a fixed point (z component), and a scale for tolerances."""
    r, v, w = _link_kinematics(model, q, dq, p_dot)
    total, scale = 0.0, 0.0
    for link, ri, vi, wi in zip(model.params.links, r, v, w):
        d = ri - about
        term = link.mass * (d[0] * vi[1] - d[1] * vi[0])
        total += term - link.inertia * wi      # phi is clockwise: angular velocity (ccw) = -dphi
        scale += abs(term) + abs(link.inertia * wi)
    return total, scale


def _kinetic_energy(model, q, dq, p_dot=(0.0, 0.0)):
    _r, v, w = _link_kinematics(model, q, dq, p_dot)
    return sum(0.5 * k.mass * vi @ vi + 0.5 * k.inertia * wi ** 2 for k, vi, wi in zip(model.params.links, v, w))


# ----------------------------------------------------------------------------- extended mass matrix


@pytest.mark.parametrize("name", ALL)
def test_extended_mass_matrix_blocks(walkers, name):
    model = walkers[name]
    n = model.n
    rng = np.random.default_rng(1)
    for q, dq in _states(model, rng):
        De = C.extended_mass_matrix(model, q)
        assert De.shape == (n + 2, n + 2)
        # same quantity as the compiled SymPy-derived D(q), only the rounding of O(1) sums differs
        np.testing.assert_allclose(De[:n, :n], model.mass_matrix(q), rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(De, De.T, rtol=0, atol=1e-14)      # built symmetric, rounding only
        assert np.linalg.eigvalsh(De).min() > 0
        M = sum(k.mass for k in model.params.links)
        np.testing.assert_allclose(De[n:, n:], M * np.eye(2), rtol=1e-15)    # a sum of n masses: one rounding
        # the KE form with a moving pivot against the per-link velocity recursion
        p_dot = rng.uniform(-1, 1, 2)
        dqe = np.concatenate((dq, p_dot))
        # both are sums of O(10) J terms: 1e-12 relative covers the rounding
        assert 0.5 * dqe @ De @ dqe == pytest.approx(_kinetic_energy(model, q, dq, p_dot), rel=1e-12)


@pytest.mark.parametrize("name", ["four-link-ctu", "random-5", "compass-gait"])
def test_com_jacobians_against_finite_differences(walkers, name):
    model = walkers[name]
    rng = np.random.default_rng(2)
    q = rng.uniform(-2, 2, model.n)
    J = C.com_jacobians(model, q)
    h = 1e-6
    for a in range(model.n):
        e = np.zeros(model.n)
        e[a] = h
        fd = (model.com_positions(q + e) - model.com_positions(q - e)) / (2 * h)
        # central difference: truncation h^2 ~ 1e-12, rounding eps/h ~ 1e-10
        np.testing.assert_allclose(J[:, :, a], fd, atol=1e-8)
    # the cross block of D_e is M times the Jacobian of the whole robot's COM
    De = C.extended_mass_matrix(model, q)
    masses = np.array([k.mass for k in model.params.links])
    np.testing.assert_allclose(De[model.n:, :model.n], np.tensordot(masses, J, axes=1), rtol=1e-12, atol=1e-13)


# ----------------------------------------------------------------------------- impact


@pytest.mark.parametrize("name", ALL)
def test_impact_laws(walkers, name):
    model = walkers[name]
    n = model.n
    rng = np.random.default_rng(3)
    for q, dq in _states(model, rng, k=8):
        res = C.impact(model, q, dq)
        foot = model.foot_position(q)       # the impact point (pivot at the origin)
        # 1. angular momentum about the impact point: the impulse passes through it, the old stance foot
        #    leaves without interaction. Only solve rounding (backward stable, cond ~1e3) remains.
        L_before, scale = _angular_momentum(model, q, dq, foot)
        L_after, scale2 = _angular_momentum(model, q, res.dq, foot, res.lift_off_velocity)
        assert abs(L_after - L_before) <= 1e-12 * max(scale, scale2)
        # 2. the new stance foot is at rest: pivot velocity + J_foot dq (compiled Jacobian) = 0
        v_new = res.lift_off_velocity + model.foot_jacobian(q) @ res.dq
        vscale = np.abs(dq).max() * sum(k.length for k in model.params.links)
        assert np.abs(v_new).max() <= 1e-12 * vscale
        # 3. the solution satisfies the momentum balance D_e (dq_e+ - dq_e-) = E^T F, E built from kernels
        De = C.extended_mass_matrix(model, q)
        E = np.hstack((model.foot_jacobian(q), np.eye(2)))
        dqe_minus = np.concatenate((dq, [0.0, 0.0]))
        resid = De @ (res.dq_e - dqe_minus) - E.T @ res.impulse_world
        # relative to the momentum scale |D_e dq_e-|; solve rounding only
        assert np.abs(resid).max() <= 1e-12 * np.abs(De @ dqe_minus).max()
        np.testing.assert_array_equal(res.dq, res.dq_e[:n])
        np.testing.assert_array_equal(res.lift_off_velocity, res.dq_e[n:])
        # 4. kinetic energy does not increase; energy_loss is the difference (recursion-based K after)
        K_before = model.kinetic_energy(q, dq)
        K_after = _kinetic_energy(model, q, res.dq, res.lift_off_velocity)
        assert K_after <= K_before * (1 + 1e-13)       # rounding of K sums
        assert res.energy_loss >= 0
        # K- - K+ cancels when the loss is small: absolute 1e-12 K-, relative 1e-9 for the rest
        assert res.energy_loss == pytest.approx(K_before - K_after, rel=1e-9, abs=1e-12 * K_before)


def test_impact_solves_system_by_direct_assembly(walkers):
    """The documented KKT system, assembled here with numpy from D_e and the kernels' foot Jacobian."""
    model = walkers["four-link-ctu"]
    n = model.n
    rng = np.random.default_rng(4)
    q, dq = rng.uniform(-1, 1, n), rng.uniform(-2, 2, n)
    De = C.extended_mass_matrix(model, q)
    E = np.hstack((model.foot_jacobian(q), np.eye(2)))
    A = np.block([[De, -E.T], [E, np.zeros((2, 2))]])
    b = np.concatenate((De @ np.concatenate((dq, [0, 0])), [0, 0]))
    x = np.linalg.lstsq(A, b, rcond=None)[0]
    res = C.impact(model, q, dq)
    # two solvers of a system with condition ~1e3: agree to 1e-12 relative
    np.testing.assert_allclose(res.dq_e, x[:n + 2], rtol=1e-11, atol=1e-12 * np.abs(x).max())
    np.testing.assert_allclose(res.impulse_world, x[n + 2:], rtol=1e-11, atol=1e-12 * np.abs(x).max())


def test_impact_single_rod_closed_form():
    """One rod pinned at one end strikes with the other: the closed form of a plastic impact.

    Angular momentum about the striking end (z, counter-clockwise; phi is clockwise so the rod's
    angular velocity is -dphi; e x t = -1 for e = (sin, cos), t = (cos, -sin)):
    before, pivot fixed, v_com = c t w-:      L = -I w- - m c (c - l) w-
    after, striking end fixed, v_com = (c - l) t w+:  L = -I w+ - m (c - l)^2 w+
    so w+ = w- (I + m c (c - l)) / (I + m (l - c)^2).
    """
    l, m, c, inertia = 1.0, 2.0, 0.3, 0.1
    model = planar_chain([l], [m], [c], [inertia], actuated=[False])
    th, om = 0.7, -1.3
    res = C.impact(model, [th], [om])
    w = om * (inertia + m * c * (c - l)) / (inertia + m * (l - c) ** 2)
    assert res.dq[0] == pytest.approx(w, rel=1e-12)     # a 1-link system: rounding only
    # the old pivot (now free) moves with the rod: v_p = -l t w+
    t = np.array([math.cos(th), -math.sin(th)])
    np.testing.assert_allclose(res.lift_off_velocity, -l * t * w, rtol=1e-12, atol=1e-15)   # rounding only


@pytest.mark.parametrize("name", ["compass-gait", "four-link-ctu", "random-3"])
def test_impact_ground_frame_invariant_under_rotating_the_picture(walkers, name):
    """A slope gamma is the flat picture rotated clockwise by gamma: theta1 += gamma, relative angles
    and velocities unchanged. The ground-frame impulse and lift-off velocity must not change, the
    joint velocities neither; the world impulse rotates by -gamma."""
    model = walkers[name]
    rng = np.random.default_rng(5)
    k1 = model.coords.inverse[0]          # robot index of chain coordinate theta1
    for q, dq in _states(model, rng, k=4):
        flat = C.impact(model, q, dq)
        for gamma in (0.0525, -0.2, 0.6):
            q_s = q.copy()
            q_s[k1] += gamma
            sl = C.impact(model, q_s, dq, slope=gamma)
            scale = np.abs(flat.impulse).max() + 1e-300
            # the same linear system up to an orthogonal change of frame: rounding only
            np.testing.assert_allclose(sl.impulse, flat.impulse, atol=1e-12 * scale)
            np.testing.assert_allclose(sl.dq, flat.dq, atol=1e-12 * np.abs(flat.dq).max())
            np.testing.assert_allclose(sl.lift_off_velocity_ground, flat.lift_off_velocity_ground,
                                       atol=1e-12 * np.abs(flat.lift_off_velocity).max())
            c, s = math.cos(gamma), math.sin(gamma)
            np.testing.assert_allclose(sl.impulse_world, np.array([[c, s], [-s, c]]) @ flat.impulse_world,
                                       atol=1e-12 * scale)


def test_ground_frame_components():
    # a vertical push on a slope: its normal component is cos(gamma), the tangential one -sin(gamma)
    # (the same products of the same cosines: exact up to one rounding, atol 1e-16 for the zeros)
    g = 0.3
    np.testing.assert_allclose(C.to_ground_frame([0.0, 1.0], g), [-math.sin(g), math.cos(g)], rtol=1e-15)
    # the ground's own downhill tangent (cos g, -sin g) is (1, 0) in the ground frame, its normal (0, 1)
    np.testing.assert_allclose(C.to_ground_frame([math.cos(g), -math.sin(g)], g), [1, 0], atol=1e-16)
    np.testing.assert_allclose(C.to_ground_frame([math.sin(g), math.cos(g)], g), [0, 1], atol=1e-16)


def test_swing_foot_height_on_slope(walkers):
    cg = walkers["compass-gait"]
    for gamma in (0.0, 0.0525, -0.1):
        for alpha in (0.1, 0.25):
            # isosceles triangle about the ground normal (tilted clockwise by gamma): both feet on the line
            q = np.array([gamma + alpha, math.pi - 2 * alpha])
            assert abs(C.swing_foot_height(cg, q, gamma)) < 1e-15     # rounding of cosines ~ 1
            # the swing leg rotated forward (counter-clockwise, legs further apart): its foot rises
            q2 = np.array([gamma + alpha, math.pi - 2 * alpha - 0.05])
            assert C.swing_foot_height(cg, q2, gamma) > 0
            q3 = np.array([gamma + alpha, math.pi - 2 * alpha + 0.05])
            assert C.swing_foot_height(cg, q3, gamma) < 0
    # flat ground: the height is the y coordinate
    q = np.array([0.3, 2.0])
    assert C.swing_foot_height(cg, q) == cg.foot_position(q)[1]


# ----------------------------------------------------------------------------- relabel


SYMMETRIC = ["compass-gait", "four-link-ideal", "four-link-ctu", "four-link-ctu-chain"]


def _sym_models(walkers):
    rng = np.random.default_rng(6)
    return [walkers[k] for k in SYMMETRIC] + [_symmetric_chain(3, rng), _symmetric_chain(5, rng)]


def test_relabel_matches_walker_relabel_and_is_an_involution(walkers):
    rng = np.random.default_rng(7)
    for model in _sym_models(walkers):
        assert C.is_symmetric(model) and model.is_symmetric()
        for _ in range(20):
            q, dq = rng.uniform(-3, 3, model.n), rng.uniform(-3, 3, model.n)
            qn, dqn = C.relabel(model, q, dq)
            qw, dqw = model.relabel(q, dq)
            # the same map, the same arithmetic: bit-identical (away from the -pi tie, see below)
            np.testing.assert_array_equal(qn, qw)
            np.testing.assert_array_equal(dqn, dqw)
            assert -math.pi < qn[model.coords.inverse[0]] <= math.pi
            q2, dq2 = C.relabel(model, qn, dqn)
            # relabel twice: the identity up to rounding of sums of n angles of a few rad
            k1 = model.coords.inverse[0]
            q_wrapped = q.copy()
            q_wrapped[k1] = math.remainder(q[k1], 2 * math.pi)
            np.testing.assert_allclose(q2, q_wrapped, atol=1e-13)
            np.testing.assert_allclose(dq2, dq, atol=1e-14)
            assert C.relabel(model, q).shape == (model.n,)


def test_relabel_is_the_same_robot_walked_from_the_other_end(walkers):
    """Joint positions of the relabeled posture are the old ones in reverse order, seen from the old
    swing foot: p'_k = p_{n-k} - p_n; velocities likewise (finite differences of the kernels)."""
    rng = np.random.default_rng(8)
    for model in _sym_models(walkers):
        q, dq = rng.uniform(-2, 2, model.n), rng.uniform(-2, 2, model.n)
        P = model.joint_positions(q)
        qn, dqn = C.relabel(model, q, dq)
        Pn = model.joint_positions(qn)
        np.testing.assert_allclose(Pn, P[::-1] - P[-1], atol=1e-13)     # rounding of O(1) m positions
        h = 1e-6
        V = (model.joint_positions(q + h * dq) - model.joint_positions(q - h * dq)) / (2 * h)
        qp = C.relabel(model, q + h * dq)
        qm = C.relabel(model, q - h * dq)
        Vn = (model.joint_positions(qp) - model.joint_positions(qm)) / (2 * h)
        np.testing.assert_allclose(Vn, V[::-1] - V[-1], atol=1e-8)      # central differences ~1e-10
        # and the relabeled velocities move the relabeled chain the same way (linear in dq: exact map)
        Vd = (model.joint_positions(qn + h * dqn) - model.joint_positions(qn - h * dqn)) / (2 * h)
        np.testing.assert_allclose(Vd, V[::-1] - V[-1], atol=1e-8)      # central differences ~1e-10


def test_relabel_wraps_the_tie_into_the_half_open_interval(walkers):
    cg = walkers["compass-gait"]
    # phi_2 = 0 (the swing leg pointing up): phi_2 + pi = pi, not -pi
    qn = C.relabel(cg, [0.4, -0.4])
    assert qn[0] == math.pi


def test_relabel_refuses_an_asymmetric_chain(walkers):
    model = walkers["random-3"]
    assert not C.is_symmetric(model)
    with pytest.raises(ParameterError, match=r"symmetric walker.*link 1"):
        C.relabel(model, np.zeros(3))


# ----------------------------------------------------------------------------- ground reaction


@pytest.mark.parametrize("name", ALL)
def test_ground_reaction_newton_equals_multiplier(walkers, name):
    model = walkers[name]
    rng = np.random.default_rng(9)
    for q, dq in _states(model, rng, k=4):
        tau = rng.uniform(-2, 2, model.m)
        for slope in (0.0, 0.0525):
            f_newton = C.ground_reaction(model, q, dq, tau, slope=slope)
            f_mult, ddq = C.ground_reaction_multiplier(model, q, dq, tau, slope=slope, return_ddq=True)
            # two derivations (compiled forward dynamics + COM kinematics vs. the extended model's own
            # Christoffel symbols and one KKT solve): rounding through cond(D) ~1e3 -> 1e-9 relative
            scale = np.abs(f_newton).max()
            np.testing.assert_allclose(f_mult, f_newton, rtol=1e-9, atol=1e-9 * scale)
            fd = model.forward_dynamics(q, dq, tau)
            np.testing.assert_allclose(ddq, fd, rtol=1e-9, atol=1e-9 * np.abs(fd).max())


def test_ground_reaction_static_and_frames(walkers):
    cg = walkers["compass-gait"]
    M = sum(k.mass for k in cg.params.links)
    # legs together, vertical, at rest: an equilibrium (unstable); the ground carries the weight
    f = C.ground_reaction(cg, [0.0, math.pi], [0.0, 0.0])
    np.testing.assert_allclose(f, [0.0, M * 9.81], atol=1e-10)      # M g ~ 200 N, rounding only
    # on a slope the same world force splits into components by the rotation
    q, dq = np.array([0.2, 2.5]), np.array([-1.0, 0.5])
    fw = C.ground_reaction(cg, q, dq)
    g = 0.1
    # the same rotation applied in two places: a few roundings
    np.testing.assert_allclose(C.ground_reaction(cg, q, dq, slope=g), C.to_ground_frame(fw, g), rtol=1e-14)


def test_ground_reaction_falling_rod_closed_form():
    """A rod on a pivot (a 1-link inverted pendulum) at angle th from the upward vertical, rate w:
    a_com = c (t ddphi - e w^2), ddphi from (I + m c^2) ddphi = m g c sin th; F = m (a_com + g e_y)."""
    l, m, c, inertia, g = 1.0, 3.0, 0.5, 0.25, 9.81
    model = planar_chain([l], [m], [c], [inertia], gravity=g, actuated=[False])
    th, w = 0.8, 1.7
    dd = m * g * c * math.sin(th) / (inertia + m * c * c)
    e = np.array([math.sin(th), math.cos(th)])
    t = np.array([math.cos(th), -math.sin(th)])
    F = m * (c * (t * dd - e * w * w) + np.array([0.0, g]))
    # closed form vs two implementations: rounding only
    np.testing.assert_allclose(C.ground_reaction(model, [th], [w]), F, rtol=1e-12)
    np.testing.assert_allclose(C.ground_reaction_multiplier(model, [th], [w]), F, rtol=1e-12)


# ----------------------------------------------------------------------------- bad input


def test_bad_input_messages(walkers):
    model = walkers["four-link-ctu"]
    with pytest.raises(ShapeError, match=r"q must have shape \(4,\)"):
        C.impact(model, np.zeros(3), np.zeros(4))
    with pytest.raises(ShapeError, match=r"dq\[2\] = nan"):
        C.impact(model, np.zeros(4), [0, 0, float("nan"), 0])
    with pytest.raises(ParameterError, match=r"slope = 2.0 rad"):
        C.impact(model, np.zeros(4), np.zeros(4), slope=2.0)
    with pytest.raises(ParameterError, match=r"slope = 'steep'"):
        C.swing_foot_height(model, np.zeros(4), "steep")
    with pytest.raises(ShapeError, match=r"tau must have shape \(3,\)"):
        C.ground_reaction(model, np.zeros(4), np.zeros(4), [1.0])
    with pytest.raises(ParameterError, match=r"must be an underwalk Model"):
        C.extended_mass_matrix("four-link", np.zeros(4))
    with pytest.raises(ShapeError, match=r"q must have shape \(4,\)"):
        C.relabel(model, np.zeros(5))
