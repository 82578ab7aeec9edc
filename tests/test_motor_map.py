"""Motor maps: motors that push against another link than the one their joint joins (issue 9).

RABBIT's hip motors sit between the torso and each femur, and so do the three-link walker's between the torso
and each leg, while the tree joins the swing femur (leg) to the stance one. ``motor_against`` in a robot file
(``ChainParams.motor_against``) says so; the model's input matrix ``B = S^T`` then has non-identity columns, the
kernels take motor torques, the virtual-constraint controller returns motor torques, and the friction and rotor
inertia of the sampled loop act on the motors' speeds ``S dq``.

What is checked here, each against something written separately:

* ``B`` by virtual work from the kinematics alone: the motors' speeds are finite differences of the links'
  absolute angles read off the joint positions (tests/test_trees.py checks ``B`` against Pinocchio's RNEA with
  the motors' two body torques on random trees);
* feedback linearization does not depend on where the motors are: the closed-loop motion of the three-link
  walker with its motor map equals that of the same robot with motors on the tree's joints, and the torques
  map by ``B`` exactly;
* the laws of the sampled loop: friction dissipates ``sum b (S dq)^2``; with rotor inertia
  ``K + P + 1/2 sum G^2 J (S dq)^2`` is conserved;
* the exported C controller gives the compiled controller's motor torques;
* a robot file's bad ``motor_against`` gets one message naming the file and key.
"""

from __future__ import annotations

import math
import shutil
from dataclasses import replace

import numpy as np
import pytest

from underwalk import robots
from underwalk.control import Passive
from underwalk.control.actuators import Actuator
from underwalk.control.constraint import VirtualConstraintController
from underwalk.errors import ConfigError
from underwalk.hybrid import Guard, PhaseSimulator, Settings
from underwalk.hybrid.sampled import SampledPhase
from underwalk.robots.links import data_path, load_link_file
from underwalk.scenario import load_scenario
from underwalk.sim import Gains


@pytest.fixture(scope="module")
def three():
    return robots.get("three-link-walker")


def _twin(model):
    """The same robot with every motor on its tree joint (no motor map)."""
    p = replace(model.params, motor_against=model.params.parents)
    return type(model)(p, model.coords, name=f"{model.name}, motors on the tree's joints")


def _absolute_angles(model, q):
    """Each link's absolute angle from the vertical, read off the joint positions (e = (sin phi, cos phi))."""
    X = model.joint_positions(q)
    out = []
    for a, b in model.segments:
        d = X[b] - X[a]
        out.append(math.atan2(d[0], d[1]))
    return np.unwrap(np.array(out))


@pytest.mark.parametrize("name, pairs", [
    # (link, the link its motor pushes against), 0-based, from the sources' motor placement
    ("three-link-walker", ((1, 2), (2, 0))),            # swing leg - torso, torso - stance leg
    ("rabbit", ((1, 0), (2, 4), (3, 2), (4, 1))),       # stance knee, swing hip on the torso, swing knee, stance hip
    ("rabbit-hzd2003", ((1, 0), (2, 4), (3, 2), (4, 1))),
])
def test_input_matrix_is_virtual_work_of_the_motors(name, pairs):
    model = robots.get(name)
    assert model.has_motor_map
    rng = np.random.default_rng(3)
    B = model.input_matrix()
    act_links = [model.coords.order[k] for k in model.actuated_indices]
    assert sorted(act_links) == sorted(i for i, _ in pairs)
    against = dict(pairs)
    h = 1e-6
    for _ in range(5):
        q = model.coords.from_chain(rng.uniform(-0.6, 0.6, model.n)) + np.pi * (rng.random(model.n) < 0.3)
        dq = rng.uniform(-2, 2, model.n)
        u = rng.normal(0, 10, model.m)
        # central differences of the absolute angles along dq: error ~h^2 |phi'''| ~ 1e-12, rounding 1e-16 / h
        w = (_absolute_angles(model, q + h * dq) - _absolute_angles(model, q - h * dq)) / (2 * h)
        speeds = np.array([w[i] - w[against[i]] for i in act_links])
        # motor power u . (motor speeds) = generalized power (B u) . dq
        assert u @ speeds == pytest.approx((B @ u) @ dq, rel=1e-8, abs=1e-8)
        np.testing.assert_allclose(model.motor_matrix() @ dq, speeds, rtol=0, atol=1e-8)


def test_link_file_messages(tmp_path):
    base = data_path("rabbit.toml").read_text()
    cases = [
        ('motor_against = "torso"', 'motor_against = "pelvis"', r"robot\.links\[2\]\.motor_against = 'pelvis': no link"),
        ('motor_against = "torso"', 'motor_against = "swing femur"', r"cannot push against its own link"),
        ('motor_against = "torso"', "motor_against = 9", r"robot\.links\[2\]\.motor_against = 9: a link name or"),
        ('motor_against = "torso"', "motor_against = true", r"robot\.links\[2\]\.motor_against = True: a link name"),
        ('actuated = false              # the point foot', 'actuated = false\nmotor_against = "torso"',
         r"robot\.links\[0\]\.motor_against = 'torso': 'stance tibia' has no motor"),
    ]
    for k, (old, new, match) in enumerate(cases):
        assert old in base
        path = tmp_path / f"bad{k}.toml"
        path.write_text(base.replace(old, new, 1))
        with pytest.raises(ConfigError, match=match) as exc:
            load_link_file(path)
        assert str(path) in str(exc.value)
    # two motors on one relative angle: the torso's against the swing femur while the swing femur's pushes on the
    # torso
    path = tmp_path / "singular.toml"
    assert 'name = "torso"\n' in base
    path.write_text(base.replace('name = "torso"\n', 'name = "torso"\nmotor_against = "swing femur"\n', 1))
    with pytest.raises(ConfigError, match="singular") as exc:
        load_link_file(path)
    assert str(path) in str(exc.value)


def test_closed_loop_motion_does_not_depend_on_the_motor_map(three):
    """Feedback linearization enforces the same outputs whatever the input matrix (B[act] invertible): the
    closed loop's vector field is the same, only the torques differ, by u = B[act]^-1 Q. Checked state by
    state against the same robot with its motors on the tree's joints (its controller alone is compiled,
    not a second simulator), then along a simulated step of the robot with its map."""
    sc = load_scenario("three-link-walker")
    cs = sc.constraints()
    twin = _twin(three)
    assert not twin.has_motor_map
    gains = Gains.poles(20.0, 1.0, 2)
    c_map = VirtualConstraintController(three, cs, gains)
    c_id = VirtualConstraintController(twin, cs, gains)
    Bact = three.input_matrix()[list(three.actuated_indices)]
    np.testing.assert_array_equal(Bact, np.array([[1.0, 0.0], [-1.0, 1.0]]))
    rng = np.random.default_rng(11)
    q0 = np.array(sc.data["initial"]["q"], dtype=float)
    for _ in range(200):
        q = q0.copy()
        q[0] = rng.uniform(-0.4, 0.4)
        q[1:] = [phi(q[0]) for _, phi in cs.items()] + rng.normal(0, 0.05, 2)
        dq = rng.uniform(-2, 2, 3)
        u, Q = c_map(0.0, q, dq), c_id(0.0, q, dq)
        # the torques map exactly: Q = B[act] u (entries 0, +-1: one rounding per sum)
        np.testing.assert_allclose(Bact @ u, Q, rtol=1e-13, atol=1e-13 * np.abs(Q).max())
        # the same accelerations (through each model's own Cholesky solve; cond(D) ~ 10: 1e-12 of |ddq|)
        a_map, a_id = three.forward_dynamics(q, dq, u), twin.forward_dynamics(q, dq, Q)
        np.testing.assert_allclose(a_map, a_id, rtol=0, atol=1e-12 * max(1.0, np.abs(a_id).max()))
    # along a step of the robot with its map, the stored torques are the controller's motor torques
    guards = [Guard("phase_end", "phase", +1, "stop", "phase_end", math.pi / 8)]
    dq0 = np.array(sc.data["initial"]["dq"], dtype=float)
    run = PhaseSimulator(three, c_map, guards, Settings(rtol=1e-10, atol=1e-10, max_step=0.01)).run(q0, dq0, 2.0)
    assert run.status == "phase_end"
    for j in range(0, run.t.size, max(1, run.t.size // 25)):
        ref = c_map(run.t[j], run.x[:3, j], run.x[3:, j])
        np.testing.assert_allclose(run.tau[:, j], ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


def test_friction_and_rotor_inertia_act_on_the_motor_speeds(three):
    q0 = np.array([-0.3, 3.6, 0.5])
    dq0 = np.array([1.0, -2.0, 1.5])
    s = Settings(rtol=1e-11, atol=1e-11, max_step=1e-3)
    S = three.motor_matrix()
    assert not np.array_equal(S, np.eye(3)[list(three.actuated_indices)])
    b = np.array([0.3, 0.1])
    ph = SampledPhase(three, Passive(three), [], s, rate=1e-2, actuator=Actuator(three.m, viscous=b))
    r = ph.run(q0, dq0, 0.3)
    assert r.status == "time_limit"
    E = np.array([three.total_energy(r.x[:3, j], r.x[3:, j]) for j in range(r.t.size)])
    # dE/dt = u . S dq = -sum b (S dq)^2, integrated by the trapezoid on the stored points (as
    # tests/test_realloop.py: error ~1e-7 of the loss, 1e-5 relative with margin)
    P = -(b[:, None] * (S @ r.x[3:]) ** 2).sum(axis=0)
    t, i = np.unique(r.t, return_index=True)
    lost = np.sum(0.5 * (P[i][1:] + P[i][:-1]) * np.diff(t))
    assert lost < 0
    assert abs((E[-1] - E[0]) - lost) < 1e-5 * abs(lost)
    # friction on the joints' own rates instead would lose a measurably different amount
    act = list(three.actuated_indices)
    P_joint = -(b[:, None] * r.x[3:][act] ** 2).sum(axis=0)
    assert abs(np.sum(0.5 * (P_joint[i][1:] + P_joint[i][:-1]) * np.diff(t)) - lost) > 1e-2 * abs(lost)
    # rotor inertia, no friction: K + P + 1/2 sum G^2 J (S dq)^2 is conserved (the tolerance of the passive swing)
    G, J = np.array([50.0, 50.0]), np.array([2e-5, 1e-5])
    ph = SampledPhase(three, Passive(three), [], s, rate=1e-2, actuator=Actuator(three.m, gear_ratio=G, rotor_inertia=J))
    r = ph.run(q0, dq0, 0.3)
    w = S @ r.x[3:]
    Er = np.array([three.total_energy(r.x[:3, j], r.x[3:, j]) + 0.5 * np.sum(G ** 2 * J * w[:, j] ** 2)
                   for j in range(r.t.size)])
    scale = abs(three.kinetic_energy(q0, dq0)) + abs(three.potential_energy(q0))
    assert np.max(np.abs(Er - Er[0])) < 1e-8 * scale
    E0 = np.array([three.total_energy(r.x[:3, j], r.x[3:, j]) for j in range(r.t.size)])
    assert np.max(np.abs(E0 - E0[0])) > 1e-4 * scale      # the rotors' share does move


def test_walk_work_is_motor_torque_times_motor_speed():
    from underwalk.walking import walk_scenario

    sc = load_scenario("three-link-walker")
    res = walk_scenario(sc, steps=2)
    assert res.steps_completed == 2, res.message
    S = res.model.motor_matrix()
    for k in range(2):
        m = res.step == k
        t, dq, tau = res.t[m], res.dq[:, m], res.tau[:, m]
        p = np.abs(tau * (S @ dq)).sum(axis=0)
        work = float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t)))
        # the same trapezoid on the same samples, summed in another order
        assert res.steps[k].work == pytest.approx(work, rel=1e-10)
        # not the joints' rates: the swing hip's motor speed is q2 - q3's, not q2's
        p_joint = np.abs(tau * dq[list(res.model.actuated_indices)]).sum(axis=0)
        assert abs(float(np.sum(0.5 * (p_joint[1:] + p_joint[:-1]) * np.diff(t))) - work) > 1e-3 * work


CC = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")


@pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on PATH")
def test_c_export_returns_motor_torques(three, tmp_path):
    import ctypes
    import subprocess

    from underwalk.export import export_c

    sc = load_scenario("three-link-walker")
    cs = sc.constraints()
    gains = Gains.poles(20.0, 1.0, 2)
    exp = export_c(three, cs, gains, tmp_path / "c")
    text = (tmp_path / "c" / "underwalk_controller.c").read_text()
    assert "uw_motor_inv" in text
    lib = tmp_path / "c" / "libuw.so"
    proc = subprocess.run([CC, "-std=c99", "-pedantic", "-Wall", "-Wextra", "-O2", "-fPIC", "-shared", "-o", str(lib),
                           str(tmp_path / "c" / "underwalk_controller.c"), "-lm"], capture_output=True, text=True)
    assert proc.returncode == 0 and not proc.stderr, proc.stderr
    c = ctypes.CDLL(str(lib))
    dp = ctypes.POINTER(ctypes.c_double)
    c.uw_control.argtypes = [dp, dp, dp]
    c.uw_control.restype = ctypes.c_int
    ctrl = VirtualConstraintController(three, cs, gains)
    rng = np.random.default_rng(5)
    q0 = np.array(sc.data["initial"]["q"], dtype=float)
    worst = 0.0
    for _ in range(2000):
        q = q0 + rng.uniform(-0.05, 0.05, 3)
        q[0] = rng.uniform(-0.35, 0.35)
        q[1:] = [phi(q[0]) for _, phi in cs.items()] + rng.normal(0, 0.02, 2)
        dq = rng.uniform(-1.5, 1.5, 3)
        tau = np.full(exp.n_tau, np.nan)
        qq, dd = np.ascontiguousarray(q), np.ascontiguousarray(dq)
        rc = c.uw_control(qq.ctypes.data_as(dp), dd.ctypes.data_as(dp), tau.ctypes.data_as(dp))
        assert rc == 0
        ref = ctrl(0.0, q, dq)
        worst = max(worst, float(np.max(np.abs(tau - ref)) / max(1.0, np.max(np.abs(ref)))))
    # the same formulas in another order of operations (tests/test_export.py: ~1e-14 measured)
    assert worst <= 1e-12, worst


def test_a_materialized_robot_keeps_its_motor_map():
    # sweeps over robot values (--set robot.links[...]) write the robot out as a link table and read it back
    from underwalk.robots.links import parse_links
    from underwalk.studies.sampling import link_table, materialize_robot

    for name in ("rabbit", "three-link-walker"):
        model = robots.get(name)
        back = parse_links(link_table(model.params, name), "<memory>").params
        assert back.motor_against == model.params.motor_against and back.has_motor_map
    table = materialize_robot({"scenario": {"robot": "rabbit"}})["robot"]
    assert parse_links(table, "<memory>").params.motor_against == robots.get("rabbit").params.motor_against


def test_fuzz_motor_against_values():
    """Any value of motor_against on any link loads or gets one ConfigError naming the key (never another error)."""
    import tomllib

    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from underwalk.robots.links import parse_links

    base = tomllib.loads(data_path("rabbit.toml").read_text())["robot"]
    names = [d["name"] for d in base["links"]]
    value = st.one_of(st.sampled_from(names), st.text(max_size=8), st.integers(-3, 8), st.booleans(),
                      st.floats(allow_nan=True), st.lists(st.integers(0, 5), max_size=2), st.none())

    @settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(st.lists(st.tuples(st.integers(0, len(names) - 1), value), min_size=1, max_size=3))
    def check(edits):
        table = {**base, "links": [dict(d) for d in base["links"]]}
        for i, v in edits:
            if v is None:
                table["links"][i].pop("motor_against", None)
            else:
                table["links"][i]["motor_against"] = v
        try:
            params = parse_links(table, "fuzz.toml").params
        except ConfigError as exc:
            assert "fuzz.toml" in str(exc) and "motor_against" in str(exc), str(exc)
            return
        S = params.motor_matrix()
        assert S.shape == (4, 5) and abs(np.linalg.det(S[:, 1:])) >= 0.5

    check()


def test_a_motor_against_the_ground_is_written_and_read_as_0():
    # a fully actuated arm (link 1 has a motor): link 3's motor pushes against the ground, so its angle is
    # the link's absolute angle, the sum of the three joint angles (row [1, 1, 1] of S, written here by hand)
    from underwalk.robots.links import parse_links
    from underwalk.studies.sampling import link_table

    def link(name, **kw):
        return dict(name=name, length=0.5, mass=1.0, com=0.25, inertia=0.02, **kw)

    arm = parse_links({"links": [link("a", actuated=True), link("b"), link("c", motor_against=0)]}, "arm.toml").params
    assert arm.motor_against == (-1, 0, -1)
    np.testing.assert_array_equal(arm.motor_matrix(), [[1, 0, 0], [0, 1, 0], [1, 1, 1]])
    table = link_table(arm, "arm")
    assert table["links"][2]["motor_against"] == 0
    assert parse_links(table, "<memory>").params == arm             # a swept robot keeps it
    # on a point-footed walker the same motor would turn the passive foot joint: one message, the file named
    with pytest.raises(ConfigError, match=r"walker\.toml: .*against the ground would also turn the passive joint"):
        parse_links({"links": [link("a"), link("b"), link("c", motor_against=0)]}, "walker.toml")
    with pytest.raises(ConfigError, match=r"motor_against = -1: a link name or a 1-based link index \(or 0, the"):
        parse_links({"links": [link("a"), link("b"), link("c", motor_against=-1)]}, "walker.toml")
