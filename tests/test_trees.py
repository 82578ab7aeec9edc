"""Planar kinematic trees (a link on the distal end of any earlier link): model and contact.

References: Pinocchio (an independent rigid-body library; its CRBA, RNEA and ABA on the
same tree built joint by joint), energy conservation of a passive tree, the symbolic
derivation, and the impact laws with velocities from a kinematic recursion written here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from underwalk.errors import ParameterError
from underwalk.model import contact as C
from underwalk.model import planar_tree
from underwalk.model.chain import Coordinates
from underwalk.model.dynamics import Model
from underwalk.model.params import ChainParams, Link

pin = pytest.importorskip("pinocchio")

SEED = 8_2026


def _dfs(params):
    """Links in depth-first order (Pinocchio wants every subtree's joints contiguous)."""
    out, stack = [], [0]
    while stack:
        i = stack.pop()
        out.append(i)
        stack.extend(reversed(params.children(i)))
    return out


def _pin_tree(params):
    """The tree in Pinocchio's x-z plane (tests/pinocchio_reference.py): revolute joints about y,
    joint i placed at the distal end of its parent link (offset = the parent's length along z).

    Joints are added in depth-first order; ``jids[i]`` is link i's joint, and Pinocchio's
    configuration is ``theta[dfs]`` (use :func:`_pin_vec` / :func:`_from_pin`)."""
    model = pin.Model()
    jids = [0] * params.n
    for i in _dfs(params):
        link = params.links[i]
        p = params.parents[i]
        parent = 0 if p < 0 else jids[p]
        off = 0.0 if p < 0 else params.links[p].length
        jid = model.addJoint(parent, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0.0, 0.0, off])), f"j{i + 1}")
        inertia = pin.Inertia(link.mass, np.array([0.0, 0.0, link.com]), np.diag([link.inertia + 1e-3, link.inertia, 1e-3]))
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        jids[i] = jid
    model.gravity = pin.Motion(np.array([0.0, 0.0, -params.gravity, 0.0, 0.0, 0.0]))
    return model, model.createData(), jids


def _random_tree(n, rng, *, coords=False):
    parents = [-1] + [int(rng.integers(0, i)) for i in range(1, n)]
    if parents == list(range(-1, n - 1)):        # make sure it branches
        parents[-1] = 0
    L = rng.uniform(0.2, 1.0, n)
    params = ChainParams.from_arrays(L, rng.uniform(0.5, 5.0, n), L * rng.uniform(0.0, 1.0, n), rng.uniform(0.0, 0.3, n),
                                     9.81, None, None, parents, int(rng.integers(0, n)))
    co = None
    if coords:
        order = tuple(int(k) for k in rng.permutation(n))
        co = Coordinates(order, tuple(f"q{k + 1}" for k in range(n)), "permuted")
    return Model(params, co, name=f"tree-{n}")


@pytest.fixture(scope="module")
def trees():
    rng = np.random.default_rng(SEED)
    return {n: _random_tree(n, rng, coords=n % 2 == 1) for n in range(3, 9)}


def _to_tree(model, q):
    return model.coords.to_chain(q)


@pytest.mark.parametrize("n", range(3, 9))
def test_tree_against_pinocchio(trees, n):
    model = trees[n]
    params = model.params
    pm, pd, jids = _pin_tree(params)
    rng = np.random.default_rng(n)
    B = model.input_matrix()
    for _ in range(5):
        q = rng.uniform(-3, 3, n)
        dq = rng.uniform(-3, 3, n)
        tau = rng.normal(0, 5, model.m)
        th0, dth0 = _to_tree(model, q), _to_tree(model, dq)
        order = _dfs(params)
        th, dth = th0[order], dth0[order]                 # Pinocchio's joint order
        P = model.coords.permutation_matrix() @ np.eye(n)[:, order]     # q = P theta_pin
        D = pin.crba(pm, pd, th).copy()
        D = np.triu(D) + np.triu(D, 1).T
        G = pin.computeGeneralizedGravity(pm, pd, th).copy()
        h = pin.rnea(pm, pd, th, dth, np.zeros(n)).copy()
        dd = pin.aba(pm, pd, th, dth, P.T @ (B @ tau)).copy()
        # 1e-10 relative to the matrix scale: both sides are O(n^2) sums of O(1) terms, rounding ~1e-14
        sD = np.abs(D).max()
        np.testing.assert_allclose(model.mass_matrix(q), P @ D @ P.T, rtol=0, atol=1e-10 * sD)
        np.testing.assert_allclose(model.gravity_vector(q), P @ G, rtol=0, atol=1e-10 * max(1.0, np.abs(G).max()))
        np.testing.assert_allclose(model.bias(q, dq), P @ h, rtol=0, atol=1e-10 * max(1.0, np.abs(h).max()))
        np.testing.assert_allclose(model.coriolis_matrix(q, dq) @ dq + model.gravity_vector(q), P @ h,
                                   rtol=0, atol=1e-10 * max(1.0, np.abs(h).max()))
        # ddq through the Cholesky of D: cond(D) up to ~1e4 for these trees, so 1e-10 of |ddq| still holds
        np.testing.assert_allclose(model.forward_dynamics(q, dq, tau), P @ dd, rtol=0,
                                   atol=1e-10 * max(1.0, np.abs(dd).max()))
        # kinematics: every link's distal end, the COMs, the swing foot
        pin.forwardKinematics(pm, pd, th, dth)
        ends = np.zeros((n + 1, 2))
        coms = np.zeros((n, 2))
        for i, jid in enumerate(jids):
            o = pd.oMi[jid]
            ends[i + 1] = o.act(np.array([0.0, 0.0, params.links[i].length]))[[0, 2]]
            coms[i] = o.act(np.array([0.0, 0.0, params.links[i].com]))[[0, 2]]
        np.testing.assert_allclose(model.joint_positions(q), ends, rtol=0, atol=1e-12)     # O(n) sums of O(1)
        np.testing.assert_allclose(model.com_positions(q), coms, rtol=0, atol=1e-12)
        s = params.swing
        np.testing.assert_allclose(model.foot_position(q), ends[s + 1], rtol=0, atol=1e-12)
        assert model.swing_row == s + 1
        for (a, b), link in zip(model.segments, params.links):     # each drawn segment is one link long
            assert np.linalg.norm(ends[b] - ends[a]) == pytest.approx(link.length, rel=1e-12)
        pin.computeJointJacobians(pm, pd, th)
        Jf = pin.getJointJacobian(pm, pd, jids[s], pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        # the joint frame's Jacobian moved to the foot point: v_foot = v_o + w x r
        r = np.zeros(3)
        r[[0, 2]] = ends[s + 1] - pd.oMi[jids[s]].translation[[0, 2]]
        Jlin = Jf[:3] - np.cross(r, Jf[3:].T).T
        np.testing.assert_allclose(model.foot_jacobian(q), Jlin[[0, 2]] @ P.T, rtol=0, atol=1e-12)
        np.testing.assert_allclose(model.foot_velocity(q, dq), Jlin[[0, 2]] @ dth, rtol=0, atol=1e-11)
        del th0, dth0
        x, y, vx, vy = model.kernels.foot_state(q, dq, model.p)
        np.testing.assert_array_equal([x, y], model.foot_position(q))
        np.testing.assert_array_equal([vx, vy], model.foot_velocity(q, dq))
        for i in range(n + 1):
            np.testing.assert_array_equal(model.kernels.joint_point(q, model.p, i), model.joint_positions(q)[i])


def test_mass_bias_into_and_plant_solve_agree(trees):
    model = trees[6]
    rng = np.random.default_rng(3)
    q, dq, tau = rng.uniform(-2, 2, 6), rng.uniform(-2, 2, 6), rng.normal(size=model.m)
    D, h = np.empty((6, 6)), np.empty(6)
    model.kernels.mass_bias_into(q, dq, model.p, D, h)
    np.testing.assert_allclose(D, model.mass_matrix(q), rtol=1e-14, atol=1e-14)     # same sums, other order
    np.testing.assert_allclose(h, model.bias(q, dq), rtol=1e-13, atol=1e-13)
    out, out2 = np.empty(6), np.empty(6)
    model.kernels.plant_solve_into(D, h, tau, out)
    model.kernels.forward_dynamics_into(q, dq, tau, model.p, out2)
    # two Cholesky solves (robot vs absolute angles): cond(D) eps
    np.testing.assert_allclose(out, out2, rtol=0, atol=1e-10 * np.abs(out).max())


def test_passive_tree_conserves_energy(trees):
    """A passive tree (no torque): K + P constant along a 1 s DOP853 solution at rtol = atol = 1e-10."""
    model = trees[5]
    rng = np.random.default_rng(5)
    q0, dq0 = rng.uniform(-1, 1, 5), rng.uniform(-2, 2, 5)
    zero = np.zeros(model.m)

    def f(_t, x):
        return np.concatenate((x[5:], model.forward_dynamics(x[:5], x[5:], zero)))

    sol = solve_ivp(f, (0.0, 1.0), np.concatenate((q0, dq0)), method="DOP853", rtol=1e-10, atol=1e-10)
    assert sol.status == 0
    E = np.array([model.total_energy(x[:5], x[5:]) for x in sol.y.T])
    K = max(model.kinetic_energy(x[:5], x[5:]) for x in sol.y.T)
    # DOP853 at 1e-10 local error over ~1e2 steps: drift of order 1e-9 of the energy scale; 1e-7 leaves room
    # for chaotic growth of the local errors (a wrong C or G gives drifts of order 1e-1)
    assert np.abs(E - E[0]).max() <= 1e-7 * K


def test_symbolic_tree_equals_kernels():
    model = planar_tree([0.5, 0.4, 0.6, 0.3], [2.0, 1.0, 3.0, 0.7], [0.2, 0.3, 0.1, 0.15], [0.01, 0.02, 0.05, 0.0],
                        parents=[-1, 0, 0, 2], swing=1)
    sym = model.symbolic
    import sympy as sp

    rng = np.random.default_rng(9)
    q, dq = rng.uniform(-2, 2, 4), rng.uniform(-2, 2, 4)
    subs = dict(zip(sym.params, model.p)) | dict(zip(sym.q, q)) | dict(zip(sym.dq, dq))
    D = np.array(sym.D.xreplace(subs).evalf(), dtype=float)
    h = np.array(sym.bias.xreplace(subs).evalf(), dtype=float).ravel()
    foot = np.array(sym.foot.xreplace(subs).evalf(), dtype=float).ravel()
    np.testing.assert_allclose(D, model.mass_matrix(q), rtol=1e-12, atol=1e-12)      # evalf at 15 digits
    np.testing.assert_allclose(h, model.bias(q, dq), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(foot, model.foot_position(q), rtol=1e-12, atol=1e-12)
    K = float(sym.K.xreplace(subs))
    assert K == pytest.approx(model.kinetic_energy(q, dq), rel=1e-12)
    assert isinstance(sym.P, sp.Expr)


def _random_motor_map(model, rng):
    """The tree with each actuated link's motor pushing against a random other link (a valid motor map)."""
    from dataclasses import replace

    P = model.params
    n = P.n
    for _ in range(100):                       # bounded: most draws are valid (singular maps are rare)
        against = [P.parents[0]] + [int(rng.choice([j for j in range(n) if j != i])) for i in range(1, n)]
        try:
            mp = replace(P, motor_against=tuple(against))
        except ParameterError:
            continue
        if mp.has_motor_map:
            return Model(mp, model.coords, name=f"{model.name}, motor map {tuple(against)}")
    raise AssertionError("no valid motor map drawn in 100 tries")


@pytest.mark.parametrize("n", (3, 5, 6))
def test_motor_map_against_pinocchio_body_torques(trees, n):
    """A motor between links i and r applies +u to link i and -u to link r: Pinocchio's RNEA with these two
    external body torques gives the generalized force, which must be the model's B u; the motor-torque
    kernels must give the same accelerations as the identity-mapped tree driven by B u."""
    base = trees[n]
    model = _random_motor_map(base, np.random.default_rng(100 + n))
    params = model.params
    pm, pd, jids = _pin_tree(params)
    order = _dfs(params)
    P = model.coords.permutation_matrix() @ np.eye(n)[:, order]     # q = P theta_pin
    act_links = [model.coords.order[k] for k in model.actuated_indices]
    rng = np.random.default_rng(n)
    B = model.input_matrix()
    assert not np.array_equal(B, base.input_matrix())
    for _ in range(3):
        q = rng.uniform(-3, 3, n)
        dq = rng.uniform(-3, 3, n)
        u = rng.normal(0, 5, model.m)
        th = _to_tree(model, q)[order]
        fext = [pin.Force.Zero() for _ in range(pm.njoints)]
        for col, i in enumerate(act_links):
            r = params.motor_against[i]
            fext[jids[i]] = fext[jids[i]] + pin.Force(np.zeros(3), np.array([0.0, u[col], 0.0]))
            if r >= 0:
                fext[jids[r]] = fext[jids[r]] + pin.Force(np.zeros(3), np.array([0.0, -u[col], 0.0]))
        z = np.zeros(n)
        gen = pin.rnea(pm, pd, th, z, z).copy() - pin.rnea(pm, pd, th, z, z, fext).copy()
        # sums of a few +-u of O(5): round-off ~1e-14
        np.testing.assert_allclose(B @ u, P @ gen, rtol=0, atol=1e-12)
        # the kernels take motor torques: the same accelerations as the plain tree driven by the forces B u
        # (through the same Cholesky; 1e-12 of |ddq| for cond(D) up to ~1e4)
        a_map = model.forward_dynamics(q, dq, u)
        a_ref = base.forward_dynamics(q, dq, (B @ u)[list(base.actuated_indices)])
        np.testing.assert_allclose(a_map, a_ref, rtol=0, atol=1e-12 * max(1.0, np.abs(a_ref).max()))
        D, h = model.mass_matrix(q), model.bias(q, dq)
        out = np.empty(n)
        model.kernels.plant_solve_into(D, h, u, out)
        np.testing.assert_allclose(out, a_ref, rtol=0, atol=1e-12 * max(1.0, np.abs(a_ref).max()))
    # the symbolic model's B is the Jacobian of the motor angles (written separately, lagrange.derive)
    np.testing.assert_array_equal(np.array(model.symbolic.B, dtype=float), B)
    # the motor speeds S dq and B = S^T (virtual work)
    np.testing.assert_array_equal(model.motor_matrix().T, B)


def test_bad_motor_maps_are_named():
    from dataclasses import replace

    tree = planar_tree([0.5, 0.4, 0.6, 0.3], [2.0, 1.0, 3.0, 0.7], [0.2, 0.3, 0.1, 0.15], [0.01, 0.02, 0.05, 0.0],
                       parents=[-1, 0, 0, 2], swing=1).params
    with pytest.raises(ParameterError, match=r"motor_against\[2\] = 2: the motor of link 3 .* its own link"):
        replace(tree, motor_against=(-1, 0, 2, 2))
    with pytest.raises(ParameterError, match=r"motor_against\[1\] = -1: .* the ground would also turn the passive"):
        replace(tree, motor_against=(-1, -1, 0, 2))
    with pytest.raises(ParameterError, match=r"two motors turn the same relative angle"):
        replace(tree, motor_against=(-1, 2, 1, 2))
    with pytest.raises(ParameterError, match=r"link 1 .* has no motor"):
        replace(tree, motor_against=(2, 0, 0, 2))
    with pytest.raises(ParameterError, match=r"motor_against has 3 entries"):
        replace(tree, motor_against=(-1, 0, 0))


def test_chain_as_tree_is_the_chain():
    """parents = (-1, 0, 1, ...) is the serial chain: same kernels module as planar_chain."""
    from underwalk.model import planar_chain

    a = planar_chain([0.5, 0.4, 0.3], [1.0, 2.0, 3.0], [0.2, 0.2, 0.1], [0.01, 0.02, 0.03])
    b = planar_tree([0.5, 0.4, 0.3], [1.0, 2.0, 3.0], [0.2, 0.2, 0.1], [0.01, 0.02, 0.03], parents=[-1, 0, 1])
    assert b.params.is_chain and a.kernel_path == b.kernel_path
    c = planar_tree([0.5, 0.4, 0.3], [1.0, 2.0, 3.0], [0.2, 0.2, 0.1], [0.01, 0.02, 0.03], parents=[-1, 0, 0])
    assert not c.params.is_chain and c.kernel_path != a.kernel_path


@pytest.mark.parametrize("parents, swing, match", [
    ([0, 0, 1], None, r"parents\[0\] = 0"),
    ([-1, 1, 0], None, r"parents\[1\] = 1.*earlier link"),
    ([-1, 0, 2], None, r"parents\[2\] = 2"),
    ([-1, 0], None, "parents has 2 entries but there are 3 links"),
    ([-1, 0, 0], 3, "swing = 3"),
    ([-1, 0.5, 0], None, r"parents\[1\] = 0.5"),
])
def test_bad_tree_messages(parents, swing, match):
    links = tuple(Link(0.5, 1.0, 0.25, 0.01) for _ in range(3))
    with pytest.raises(ParameterError, match=match):
        ChainParams(links, 9.81, (), tuple(parents), swing)


# ----------------------------------------------------------------------------- contact


def _velocities(model, q, dq, p_dot=(0.0, 0.0)):
    """COM velocities by the recursion over the tree (v of a link's proximal point = its parent's distal point)."""
    params = model.params
    th, dth = _to_tree(model, q), _to_tree(model, dq)
    n = model.n
    phi, w = np.zeros(n), np.zeros(n)
    v_end = np.zeros((n + 1, 2))
    v_end[0] = p_dot
    v_com = np.zeros((n, 2))
    for i, link in enumerate(params.links):
        p = params.parents[i]
        phi[i] = (phi[p] if p >= 0 else 0.0) + th[i]
        w[i] = (w[p] if p >= 0 else 0.0) + dth[i]
        t = np.array([math.cos(phi[i]), -math.sin(phi[i])])
        v_com[i] = v_end[p + 1] + link.com * t * w[i]
        v_end[i + 1] = v_end[p + 1] + link.length * t * w[i]
    return v_com, w, v_end


def _momentum(model, q, dq, about, p_dot=(0.0, 0.0)):
    v, w, _ = _velocities(model, q, dq, p_dot)
    r = model.com_positions(q)
    total = scale = 0.0
    for link, ri, vi, wi in zip(model.params.links, r, v, w):
        d = ri - about
        term = link.mass * (d[0] * vi[1] - d[1] * vi[0])
        total += term - link.inertia * wi
        scale += abs(term) + abs(link.inertia * wi)
    return total, scale


def _ke(model, q, dq, p_dot=(0.0, 0.0)):
    v, w, _ = _velocities(model, q, dq, p_dot)
    return sum(0.5 * k.mass * vi @ vi + 0.5 * k.inertia * wi ** 2 for k, vi, wi in zip(model.params.links, v, w))


@pytest.mark.parametrize("n", [4, 5, 7])
def test_tree_extended_mass_matrix_and_com_jacobians(trees, n):
    model = trees[n]
    rng = np.random.default_rng(11)
    for _ in range(4):
        q, dq = rng.uniform(-2, 2, n), rng.uniform(-3, 3, n)
        De = C.extended_mass_matrix(model, q)
        np.testing.assert_allclose(De[:n, :n], model.mass_matrix(q), rtol=1e-12, atol=1e-13)    # rounding of O(1) sums
        p_dot = rng.uniform(-1, 1, 2)
        dqe = np.concatenate((dq, p_dot))
        assert 0.5 * dqe @ De @ dqe == pytest.approx(_ke(model, q, dq, p_dot), rel=1e-12)
    J = C.com_jacobians(model, q)
    h = 1e-6
    for a in range(n):
        e = np.zeros(n)
        e[a] = h
        fd = (model.com_positions(q + e) - model.com_positions(q - e)) / (2 * h)
        np.testing.assert_allclose(J[:, :, a], fd, atol=1e-8)      # central difference: h^2 + eps/h ~ 1e-10


@pytest.mark.parametrize("n", [3, 5, 8])
def test_tree_impact_laws(trees, n):
    model = trees[n]
    rng = np.random.default_rng(12)
    for _ in range(6):
        q, dq = rng.uniform(-2, 2, n), rng.uniform(-3, 3, n)
        res = C.impact(model, q, dq)
        foot = model.foot_position(q)
        La, s1 = _momentum(model, q, dq, foot)
        Lb, s2 = _momentum(model, q, res.dq, foot, res.lift_off_velocity)
        assert abs(La - Lb) <= 1e-12 * max(s1, s2)             # the impulse acts at the foot: solve rounding only
        _v, _w, ends = _velocities(model, q, res.dq, res.lift_off_velocity)
        vscale = np.abs(dq).max() * sum(k.length for k in model.params.links)
        assert np.abs(ends[model.params.swing + 1]).max() <= 1e-12 * vscale      # the new stance foot at rest
        De = C.extended_mass_matrix(model, q)
        E = np.hstack((model.foot_jacobian(q), np.eye(2)))
        dqe0 = np.concatenate((dq, [0.0, 0.0]))
        resid = De @ (res.dq_e - dqe0) - E.T @ res.impulse_world
        assert np.abs(resid).max() <= 1e-12 * np.abs(De @ dqe0).max()
        K0, K1 = model.kinetic_energy(q, dq), _ke(model, q, res.dq, res.lift_off_velocity)
        assert res.energy_loss == pytest.approx(K0 - K1, rel=1e-9, abs=1e-12 * K0)
        assert res.energy_loss >= 0


@pytest.mark.parametrize("n", [4, 6])
def test_tree_ground_reaction_newton_equals_multiplier(trees, n):
    model = trees[n]
    rng = np.random.default_rng(13)
    for _ in range(4):
        q, dq, tau = rng.uniform(-2, 2, n), rng.uniform(-3, 3, n), rng.normal(0, 3, model.m)
        F = C.ground_reaction(model, q, dq, tau, slope=0.1)
        lam, ddq = C.ground_reaction_multiplier(model, q, dq, tau, slope=0.1, return_ddq=True)
        scale = sum(k.mass for k in model.params.links) * (9.81 + np.abs(dq).max() ** 2 * 3)
        np.testing.assert_allclose(F, lam, rtol=0, atol=1e-10 * scale)                  # two solves, cond(D_e) eps
        np.testing.assert_allclose(ddq, model.forward_dynamics(q, dq, tau), rtol=0, atol=1e-9 * np.abs(ddq).max())
        along = C.ground_reaction_along(model, q[:, None], dq[:, None], ddq[:, None], slope=0.1)
        np.testing.assert_allclose(along[:, 0], F, rtol=0, atol=1e-10 * scale)


def _torso_walker(leg_links=2, torso_on=None):
    """A symmetric walker: legs of ``leg_links`` links joined at the hip, a torso (and a head) on the hip."""
    rng = np.random.default_rng(21)
    half = [Link(float(rng.uniform(0.3, 0.6)), float(rng.uniform(1, 4)), 0.0, float(rng.uniform(0, 0.1)))
            for _ in range(leg_links)]
    half = [Link(k.length, k.mass, k.length * float(rng.uniform(0.1, 0.9)), k.inertia, f"s{i}") for i, k in enumerate(half)]
    legs = half + [k.reversed(f"w{i}") for i, k in reversed(list(enumerate(half)))]
    torso = [Link(0.6, 10.0, 0.25, 0.4, "torso"), Link(0.2, 2.0, 0.1, 0.01, "head")]
    h = leg_links
    parents = [-1] + list(range(0, 2 * h - 1)) + [h - 1 if torso_on is None else torso_on, 2 * h]
    return Model(ChainParams(tuple(legs + torso), 9.81, (), tuple(parents), 2 * h - 1), name="torso-walker")


def test_relabel_tree_walker_keeps_torso_and_swaps_legs():
    model = _torso_walker()
    params = model.params
    assert C.is_symmetric(model)
    rng = np.random.default_rng(22)
    for _ in range(5):
        q, dq = rng.uniform(-1, 1, model.n), rng.uniform(-2, 2, model.n)
        q[2] += math.pi                   # the swing thigh hangs down from the hip
        qn, dqn = C.relabel(model, q, dq)
        X, Xn = model.joint_positions(q), model.joint_positions(qn)
        foot = model.foot_position(q)
        # the same posture seen from the other foot: leg points reversed, torso and head points kept
        legs = [0, 1, 2, 3, 4]                    # stance foot, knee, hip, knee, swing foot
        np.testing.assert_allclose(Xn[legs] + foot, X[legs[::-1]], atol=1e-12)
        np.testing.assert_allclose(Xn[5:] + foot, X[5:], atol=1e-12)
        # velocities: the new stance foot (old swing foot) moves with the old swing foot; the points
        # move with the same world velocities (relative to the respective stance foot)
        _v, _w, ends = _velocities(model, q, dq)
        _v, _w, ends_n = _velocities(model, qn, dqn, ends[params.swing + 1])
        np.testing.assert_allclose(ends_n[legs], ends[legs[::-1]], atol=1e-12)
        np.testing.assert_allclose(ends_n[5:], ends[5:], atol=1e-12)
        # involution (angles mod 2 pi, each kept nearest its old value)
        q2, dq2 = C.relabel(model, qn, dqn)
        np.testing.assert_allclose(q2, q, atol=1e-12)
        np.testing.assert_allclose(dq2, dq, atol=1e-12)


def test_relabel_refuses_a_link_off_the_hip():
    model = _torso_walker(torso_on=0)        # the "torso" on the stance knee
    assert not C.is_symmetric(model)
    with pytest.raises(ParameterError, match="hangs from link 1, not from the hip"):
        C.relabel(model, np.zeros(model.n))


@pytest.mark.slow
def test_twelve_link_tree_derives_compiles_and_conserves_energy():
    """12 links (the default link bound): generated, compiled, equal to Pinocchio, energy kept."""
    rng = np.random.default_rng(12)
    model = _random_tree(12, rng)
    pm, pd, _jids = _pin_tree(model.params)
    order = _dfs(model.params)
    Pm = np.eye(12)[:, order]
    for _ in range(3):
        q, dq = rng.uniform(-3, 3, 12), rng.uniform(-2, 2, 12)
        D = pin.crba(pm, pd, q[order]).copy()
        D = np.triu(D) + np.triu(D, 1).T
        h = pin.rnea(pm, pd, q[order], dq[order], np.zeros(12))
        np.testing.assert_allclose(model.mass_matrix(q), Pm @ D @ Pm.T, rtol=0, atol=1e-10 * np.abs(D).max())
        np.testing.assert_allclose(model.bias(q, dq), Pm @ h, rtol=0, atol=1e-10 * max(1.0, np.abs(h).max()))
    q0, dq0 = rng.uniform(-1, 1, 12), rng.uniform(-1, 1, 12)
    zero = np.zeros(model.m)
    sol = solve_ivp(lambda _t, x: np.concatenate((x[12:], model.forward_dynamics(x[:12], x[12:], zero))),
                    (0.0, 0.5), np.concatenate((q0, dq0)), method="DOP853", rtol=1e-10, atol=1e-10)
    assert sol.status == 0
    E = np.array([model.total_energy(x[:12], x[12:]) for x in sol.y.T])
    K = max(model.kinetic_energy(x[:12], x[12:]) for x in sol.y.T)
    assert np.abs(E - E[0]).max() <= 1e-7 * K        # as for 5 links (DOP853 at 1e-10)
