"""The walkers of the literature: three-link walker (Westervelt et al. 2007) and RABBIT (two parameter sets).

Checked against their sources' own descriptions: the book's three point masses (energies
written out here), the COM distances from the joints the data files name, and the walker
interface (legs swap, torso stays).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from underwalk import robots
from underwalk.errors import ConfigError
from underwalk.model import contact as C
from underwalk.robots.links import data_path, load_link_file


@pytest.fixture(scope="module")
def three():
    return robots.get("three-link-walker")


@pytest.fixture(scope="module")
def rabbit():
    return robots.get("rabbit")


@pytest.fixture(scope="module")
def rabbit03():
    return robots.get("rabbit-hzd2003")


def test_three_link_walker_is_the_books_point_mass_model(three):
    """K and P of the tree equal those of the book's point masses m (r/2 on each leg), Mh (hip), Mt (L from the hip)."""
    pm = three.point_masses
    r, m, Mh, Mt, L, g = (pm[k] for k in ("r", "m", "Mh", "Mt", "L", "g"))
    assert (r, m, Mh, Mt, L, g) == (1.0, 5.0, 15.0, 10.0, 0.5, 9.8)      # the book's numbers, read from the data file
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, dq = rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3)
        q[1] += math.pi
        a1, a2, a3 = q[0], q[0] + q[1], q[0] + q[2]              # absolute angles of stance leg, swing leg, torso
        w1, w2, w3 = dq[0], dq[0] + dq[1], dq[0] + dq[2]

        def e(a):
            return np.array([math.sin(a), math.cos(a)])

        def t(a):
            return np.array([math.cos(a), -math.sin(a)])

        hip, vhip = r * e(a1), r * t(a1) * w1
        pts = [(m, r / 2 * e(a1), r / 2 * t(a1) * w1), (Mh, hip, vhip),
               (m, hip + r / 2 * e(a2), vhip + r / 2 * t(a2) * w2), (Mt, hip + L * e(a3), vhip + L * t(a3) * w3)]
        K = sum(0.5 * mi * v @ v for mi, _p, v in pts)
        P = sum(mi * g * p[1] for mi, p, _v in pts)
        assert three.kinetic_energy(q, dq) == pytest.approx(K, rel=1e-13)    # sums of 4-10 terms: rounding
        assert three.potential_energy(q) == pytest.approx(P, rel=1e-13, abs=1e-12)
    assert three.m == 2 and three.actuated_indices == (1, 2)
    assert three.hip_joint == 1
    np.testing.assert_allclose(three.hip_position(np.array([0.1, math.pi, 0.0])), [r * math.sin(0.1), r * math.cos(0.1)])


@pytest.mark.parametrize("name", ["three-link-walker", "rabbit", "rabbit-hzd2003"])
def test_walkers_are_symmetric_and_relabel_keeps_the_torso(name):
    model = robots.get(name)
    assert model.is_symmetric()
    n = model.n
    rng = np.random.default_rng(2)
    q, dq = rng.uniform(-0.5, 0.5, n), rng.uniform(-1, 1, n)
    hip = model.hip_joint - 1 + 1       # the swing thigh is the link after the hip link
    q[hip] += math.pi
    qn, dqn = model.relabel(q, dq)
    X, Xn = model.joint_positions(q), model.joint_positions(qn)
    foot = model.foot_position(q)
    torso = n - 1
    # the torso's tip stays where it is; the hip stays the hip
    np.testing.assert_allclose(Xn[torso + 1] + foot, X[torso + 1], atol=1e-12)
    np.testing.assert_allclose(Xn[model.hip_joint] + foot, X[model.hip_joint], atol=1e-12)
    q2, dq2 = model.relabel(qn, dqn)
    np.testing.assert_allclose(q2, q, atol=1e-12)
    np.testing.assert_allclose(dq2, dq, atol=1e-12)
    # impact at a posture with both feet down: the new stance foot at rest
    res = C.impact(model, q, dq)
    v = res.lift_off_velocity + model.foot_jacobian(q) @ res.dq
    assert np.abs(v).max() <= 1e-12 * np.abs(dq).max() * 5       # solve rounding


def _com_from(model, q, link, joint):
    return float(np.linalg.norm(model.com_positions(q)[link] - model.joint_positions(q)[joint]))


def test_rabbit_com_distances_from_the_joints_the_source_names(rabbit, rabbit03):
    """Chevallereau et al. 2003: torso 0.24 from the hip, femur 0.11 from the hip, tibia 0.24 from the knee;
    Table I of the HZD paper: 0.2, 0.163, 0.128 measured the same way (data files say so)."""
    q = np.array([0.2, -0.3, math.pi + 0.4, 0.5, 0.1])
    # points: 0 stance foot, 1 stance knee, 2 hip, 3 swing knee, 4 swing foot, 5 torso tip
    for model, (torso, femur, tibia) in ((rabbit, (0.24, 0.11, 0.24)), (rabbit03, (0.2, 0.163, 0.128))):
        assert _com_from(model, q, 0, 1) == pytest.approx(tibia, abs=1e-14)      # stance tibia from the knee
        assert _com_from(model, q, 1, 2) == pytest.approx(femur, abs=1e-14)      # stance femur from the hip
        assert _com_from(model, q, 2, 2) == pytest.approx(femur, abs=1e-14)      # swing femur from the hip
        assert _com_from(model, q, 3, 3) == pytest.approx(tibia, abs=1e-14)      # swing tibia from the knee
        assert _com_from(model, q, 4, 2) == pytest.approx(torso, abs=1e-14)      # torso from the hip
    assert sum(k.mass for k in rabbit.params.links) == pytest.approx(32.0)        # 12 + 2 (6.8 + 3.2)
    assert sum(k.mass for k in rabbit03.params.links) == pytest.approx(40.0)      # 20 + 2 (6.8 + 3.2)
    assert rabbit.params.parents == (-1, 0, 1, 2, 1) and rabbit.params.swing == 3
    assert rabbit.actuated_indices == (1, 2, 3, 4) and rabbit.hip_joint == 2


def test_link_file_messages(tmp_path):
    base = (data_path("rabbit.toml")).read_text()
    cases = [
        (base.replace('parent = "swing femur"', 'parent = "nope"'), r"robot.links\[3\].parent = 'nope': no earlier link"),
        (base.replace("mass = 12.0", "mass = -12.0"), r"robot.links\[4\].mass = -12.0 kg: must be > 0"),
        (base.replace('swing = "swing tibia"', 'swing = "foot"'), r"robot.swing = 'foot': no link of that name"),
        (base.replace("com = 0.11                    # from the hip", "com = 0.5"),
         r"robot.links\[2\].com = 0.5 m: must be <= 0.4"),
        (base.replace('com_from = "distal"           # 0.11 m from the hip', 'com_from = "knee"'),
         r"robot.links\[1\].com_from = 'knee'"),
        (base.replace("inertia = 1.33", "inertia = 1.33\ncolour = 1"), r"robot.links\[4\].colour: unknown key"),
    ]
    for i, (text, match) in enumerate(cases):
        p = tmp_path / f"bad{i}.toml"
        p.write_text(text)
        with pytest.raises(ConfigError, match=str(p).replace(".", r"\.") + ": " + match):
            load_link_file(p)


# ----------------------------------------------------------------------------- custom robots in scenarios

_INLINE = """
[scenario]
name = "inline-three-link"
method = "passive"
{robot_line}

{robot_table}

[initial]
q = [0.1, 3.0, -0.2]
dq = [0.5, -1.0, 0.0]

[stop]
foot_strike = true
strike_distance = 0.05
scuff = "ignore"

[run]
t_max = 0.6
"""


def _three_link_links(model, mass0=None):
    rows = []
    for i, k in enumerate(model.params.links):
        par = "" if i == 0 else f"parent = {model.params.parents[i] + 1}\n"
        mass = mass0 if i == 1 and mass0 is not None else k.mass
        rows.append(f"[[robot.links]]\nname = {k.name!r}\nlength = {k.length!r}\nmass = {mass!r}\n"
                    f"com = {k.com!r}\ninertia = {k.inertia!r}\n{par}" + ("actuated = false\n" if i == 0 else ""))
    return (f"[robot]\nname = \"mine\"\ngravity = {model.params.gravity!r}\nswing = 2\n\n" + "\n".join(rows))


def _scenario(tmp_path, name, robot_line="", robot_table=""):
    from underwalk.scenario import load_scenario

    p = tmp_path / name
    p.write_text(_INLINE.format(robot_line=robot_line, robot_table=robot_table))
    return load_scenario(p), p


def test_scenario_robot_inline_files_and_urdf(tmp_path, three, rabbit):
    import shutil

    q3 = np.array([0.1, 3.0, -0.2])
    sc, _p = _scenario(tmp_path, "inline.toml", robot_table=_three_link_links(three))
    model = sc.robot()
    assert model.params.parents == (-1, 0, 0) and model.params.swing == 1
    np.testing.assert_allclose(model.mass_matrix(q3), three.mass_matrix(q3), rtol=1e-14, atol=1e-14)   # same numbers
    # a link-table file and a parts file, relative to the scenario's directory
    (tmp_path / "robots").mkdir()
    shutil.copy(data_path("rabbit.toml"), tmp_path / "robots" / "rabbit.toml")
    shutil.copy(data_path("four_link_ctu.toml"), tmp_path / "robots" / "ctu.toml")
    q5 = np.array([0.1, -0.2, 3.3, 0.4, 0.05])
    sc, _p = _scenario(tmp_path, "file.toml", robot_line='robot = "robots/rabbit.toml"')
    np.testing.assert_allclose(sc.robot().mass_matrix(q5), rabbit.mass_matrix(q5), rtol=1e-14, atol=1e-14)
    sc, _p = _scenario(tmp_path, "parts.toml", robot_line='robot = "robots/ctu.toml"')
    ctu = robots.four_link_ctu()
    q4 = np.array([0.1, 3.0, -0.2, 0.3])
    np.testing.assert_allclose(sc.robot().mass_matrix(q4), ctu.mass_matrix(q4), rtol=1e-14, atol=1e-14)
    # a URDF (written by tests/test_urdf.py's helper from the RABBIT data file)
    from test_urdf import _frost_like

    (tmp_path / "robots" / "rabbit.urdf").write_text(_frost_like(load_link_file(data_path("rabbit.toml"))))
    sc, _p = _scenario(tmp_path, "urdf.toml", robot_line='robot = "robots/rabbit.urdf"')
    np.testing.assert_allclose(sc.robot().mass_matrix(q5), rabbit.mass_matrix(q5), rtol=1e-12, atol=1e-12)


def test_scenario_robot_messages(tmp_path, three):
    with pytest.raises(ConfigError, match=r"bad\.toml: robot\.links\[1\]\.mass = -1\.0 kg: must be > 0"):
        _scenario(tmp_path, "bad.toml", robot_table=_three_link_links(three, mass0=-1.0))
    with pytest.raises(ConfigError, match="scenario.robot conflicts with the .robot. table"):
        _scenario(tmp_path, "both.toml", robot_line='robot = "rabbit"', robot_table=_three_link_links(three))
    sc, p = _scenario(tmp_path, "missing.toml", robot_line='robot = "nowhere/robot.urdf"')
    with pytest.raises(ConfigError, match=r"missing\.toml: scenario\.robot.*nowhere/robot\.urdf: no such URDF file"):
        sc.robot()


def test_walk_command_takes_an_inline_tree_robot(tmp_path, three):
    """`underwalk walk` on a scenario whose robot is given inline (a passive step of the three-link tree)."""
    import json
    import subprocess
    import sys

    _sc, p = _scenario(tmp_path, "walk.toml", robot_table=_three_link_links(three))
    out = subprocess.run([sys.executable, "-m", "underwalk", "walk", str(p), "--steps", "1", "--json"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode in (0, 1), out.stderr
    res = json.loads(out.stdout)
    assert res["scenario"] == "inline-three-link" and res["steps_requested"] == 1
    assert res["steps"][0]["duration"] > 0.1          # it integrated the tree's dynamics, not an immediate error


# ----------------------------------------------------------------------------- the book's example (three-link walker)

#: the book's example (Westervelt et al. 2007; walker_main.m of the book's code): constraint coefficients,
#: switching angle th1d = pi/8, and the demo's pre-impact stance-leg velocity omega1 = 1.55 rad/s
BOOK_A = (0.512, 0.073, 0.035, -0.819, -2.27, 3.26, 3.11, 1.89)
TH1D = math.pi / 8
OMEGA1 = 1.55


def _book_constraints(model, a=BOOK_A, th1d=TH1D):
    """h1 = th3 - P1(th1), h2 = th2 + th1 - P2(th1)(th1 - th1d)(th1 + th1d) in tree coordinates.

    The book's angles are absolute: th1 = q1 (stance leg), th2 = q1 + q2 - pi (the swing leg as a line
    from its foot to the hip: foot = hip - r (sin th2, cos th2)), th3 = q1 + q3 (torso). So
    q3 = P1(q1) - q1 and q2 = pi - 2 q1 + P2(q1) (q1^2 - th1d^2), both polynomials in the phase q1.
    """
    from numpy.polynomial import polynomial as P

    from underwalk.constraints import ConstraintSet, Polynomial

    p3 = np.array(a[:4]) - np.array([0.0, 1.0, 0.0, 0.0])
    p2 = P.polyadd([math.pi, -2.0], P.polymul(a[4:], [-th1d * th1d, 0.0, 1.0]))
    dom = (-th1d - 0.05, th1d + 0.05)
    return ConstraintSet({1: Polynomial(p2, dom), 2: Polynomial(p3, dom)}, n=3, name="book example")


def _book_pre_impact(omega1, a=BOOK_A, th1d=TH1D):
    """The book's sigma_three_link: the state just before impact at th1 = th1d on the constraints, tree coordinates."""
    a01, a11, a21, a31, a02, a12, a22, a32 = a
    th1, dth1 = th1d, omega1
    th3 = a01 + a11 * th1 + a21 * th1 ** 2 + a31 * th1 ** 3
    dth2 = -(1 - 3 * a12 * th1 ** 2 + a12 * th1d ** 2 - 4 * a22 * th1 ** 3 + 2 * a22 * th1 * th1d ** 2
             - 5 * a32 * th1 ** 4 + 3 * a32 * th1 ** 2 * th1d ** 2 - 2 * a02 * th1) * dth1
    dth3 = (a11 + 2 * a21 * th1 + 3 * a31 * th1 ** 2) * dth1
    return (np.array([th1, math.pi - 2 * th1, th3 - th1]), np.array([dth1, dth2 - dth1, dth3 - dth1]))


def test_book_example_start_is_on_the_constraints_with_both_feet_down(three):
    cs = _book_constraints(three)
    q, dq = _book_pre_impact(OMEGA1)
    np.testing.assert_allclose(cs.error(q), 0.0, atol=1e-15)                  # h1 = h2 = 0 (one rounding)
    x, y = three.foot_position(q)
    assert y == pytest.approx(0.0, abs=1e-15) and x == pytest.approx(2 * math.sin(TH1D), rel=1e-15)
    # the velocity is tangent to the constraints: d/dt (q_a - Phi_a(q1)) = 0
    for i, phi in cs.items():
        assert dq[i] - phi.d1(q[0]) * dq[0] == pytest.approx(0.0, abs=1e-12)


def test_book_example_walks_to_its_periodic_gait(three):
    """The book's example with its switching at th1 = pi/8 (the phase variable), PD virtual constraints.

    Not the book's finite-time controller: high-gain PD error dynamics (omega = 20 rad/s, zeta = 1,
    poles near the book's own linear gain, place(..., [-10 -11 -12 -13])). Steps end when q1 reaches
    pi/8 (the book's event; its swing foot dips ~2 cm below the ground mid-step, which the book's
    model ignores), then impact and relabeling. The pre-impact stance velocity converges
    (stable Poincare map) to a fixed point within 0.5% of the demo's start omega1 = 1.55 rad/s.
    """
    from underwalk.control.constraint import VirtualConstraintController
    from underwalk.hybrid import Guard, PhaseSimulator, Settings
    from underwalk.sim import Gains

    ctrl = VirtualConstraintController(three, _book_constraints(three), Gains.poles(20.0, 1.0, 2))
    guards = [Guard("phase_end", "phase", +1, "stop", "phase_end", TH1D),
              Guard("fall_hip", "joint_height", -1, "stop", "fall", 0.5, joint=three.hip_joint)]
    sim = PhaseSimulator(three, ctrl, guards, Settings(rtol=1e-10, atol=1e-10, max_step=0.01))
    qm, dqm = _book_pre_impact(OMEGA1)
    omegas, periods, states = [], [], []
    for _k in range(40):
        res = C.impact(three, qm, dqm)
        assert res.impulse[1] > 0 and res.lift_off_velocity_ground[1] > 0     # a valid impact every step
        q0, dq0 = C.relabel(three, qm, res.dq)
        run = sim.run(q0, dq0, 5.0)
        assert run.status == "phase_end", run.status
        qm, dqm = run.x[:3, -1], run.x[3:, -1]
        omegas.append(dqm[0])
        periods.append(run.t[-1] - run.t[0])
        states.append(run.x[:, -1].copy())
    w = np.array(omegas)
    d = np.abs(np.diff(w))
    # contraction: every later difference at most 0.8 of the one before it (measured ratio ~0.55),
    # until the differences reach the integrator's noise (1e-10 tolerances: ~1e-9)
    big = d > 1e-8
    assert np.all(d[1:][big[1:]] <= 0.8 * d[:-1][big[1:]])
    assert d[-1] < 1e-8
    np.testing.assert_allclose(states[-1], states[-2], atol=1e-7)               # periodic: the same state
    assert abs(w[-1] - OMEGA1) < 0.005 * OMEGA1
    assert 1.0 < periods[-1] < 1.3                                               # s; measured 1.1459
