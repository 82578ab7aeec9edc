"""Gait design of robots given as files (underwalk.design.robot): parts files, link tables, URDF.

A robot file is designed in the family its structure matches, with the spec computed from its own
parameters. An unchanged copy of a shipped robot's file is the shipped robot: the same model in the same
coordinates and the same spec, so the deterministic designer (one start from the reference posture, the
seeded perturbations unused) repeats the same floating-point operations and the design is the same bit
for bit. A file that lists the same robot in other coordinates (a link table of the CTU walker: tree
coordinates; RABBIT with its torso listed third) is the same optimization problem with its variables and
constraints permuted: SLSQP (ftol 1e-9 on the scaled cost) then stops at the same optimum to its
accuracy, not bit for bit. Small problems (one start, 16 nodes for RABBIT) as in tests/test_design.py.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import tomli_w

from underwalk import robots
from underwalk.cli.main import main
from underwalk.design import Limits, design_gait, load_robot
from underwalk.design.gaitfile import gait_data, write_gait
from underwalk.errors import ConfigError
from underwalk.robots.links import data_path
from underwalk.scenario import load_scenario
from underwalk.walking import walker_from_scenario

CTU = dict(speed=0.3, limits=Limits(max_torque=5.0), starts=1, progress=False)
RABBIT = dict(speed=0.8, degree=5, nodes=16, max_iter=40, limits=Limits(max_torque=150.0), starts=1, progress=False)
#: a permuted problem: the cost agrees to 100x SLSQP's ftol (1e-9); the optimum is flat along the cost, so the
#: angles agree only to about sqrt(ftol) ~ 3e-5 rad (measured: 2e-6 rad): 1e-4 rad
PERMUTED_COST_RTOL, PERMUTED_Q_ATOL = 1e-7, 1e-4

HIP = '{ name = "hip actuator",       mass = 0.151,'


def _link_table(model, order=None, name="copy") -> str:
    """A link-table file of ``model``'s links (COMs from the proximal end), in the given tree order."""
    P = model.params
    order = list(range(P.n)) if order is None else order
    names = [f"link{i + 1}" for i in range(P.n)]
    out = [f'[robot]\nname = "{name}"\ngravity = {P.gravity!r}\nswing = "{names[P.swing]}"\n']
    for i in order:
        k = P.links[i]
        out.append(f'[[robot.links]]\nname = "{names[i]}"\nlength = {k.length!r}\nmass = {k.mass!r}\ncom = {k.com!r}\n'
                   f'inertia = {k.inertia!r}\n' + (f'parent = "{names[P.parents[i]]}"\n' if P.parents[i] >= 0 else "")
                   + (f'motor_against = "{names[P.motor_against[i]]}"\n' if P.motor_against[i] != P.parents[i] else ""))
    return "\n".join(out)


def _urdf(model) -> str:
    """A planar URDF of RABBIT rooted at the torso, frames at the upper joints (FROST's layout, tests/test_urdf.py)."""
    L = {k.name: k for k in model.params.links}
    ti, fe, to = L["stance tibia"], L["stance femur"], L["torso"]

    def link(name, com, k):
        return (f'<link name="{name}"><inertial><origin xyz="0 0 {com!r}"/><mass value="{k.mass!r}"/>'
                f'<inertia ixx="0" ixy="0" ixz="0" iyy="{k.inertia!r}" iyz="0" izz="0"/></inertial>'
                f'<visual><origin xyz="0 0 {k.length / 2!r}"/><geometry><cylinder length="{k.length!r}" radius="0.02"/>'
                f'</geometry></visual></link>\n')

    def joint(name, parent, child, z):
        return (f'<joint name="{name}" type="continuous"><origin xyz="0 0 {z!r}"/><axis xyz="0 1 0"/>'
                f'<parent link="{parent}"/><child link="{child}"/></joint>\n')

    return ('<?xml version="1.0"?>\n<robot name="rabbit-urdf">\n' + link("torso", to.com, to)
            + "".join(link(f"{s}_thigh", fe.length - fe.com, fe) + link(f"{s}_shin", ti.length - ti.com, ti)
                      for s in ("right", "left"))
            + "".join(joint(f"hip_{s}", "torso", f"{s}_thigh", 0.0) + joint(f"knee_{s}", f"{s}_thigh", f"{s}_shin",
                                                                              fe.length) for s in ("right", "left"))
            + "</robot>\n")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("robots").resolve()         # the designer records resolved absolute paths
    text = data_path("four_link_ctu.toml").read_text()
    assert text.count(HIP) == 1
    (d / "ctu_same.toml").write_text(text)
    (d / "ctu_heavy.toml").write_text(text.replace(HIP, HIP.replace("0.151", "0.2")))    # both hips: one segment
    shutil.copy(data_path("rabbit.toml"), d / "rabbit_copy.toml")
    rabbit = robots.get("rabbit")
    (d / "rabbit_torso_third.toml").write_text(_link_table(rabbit, [0, 1, 4, 2, 3], "rabbit-torso-third"))
    (d / "rabbit.urdf").write_text(_urdf(rabbit))
    (d / "ctu_links.toml").write_text(_link_table(robots.four_link_ctu(), name="ctu-links"))
    return d


@pytest.fixture(scope="module")
def ctu():
    r = design_gait("four-link-ctu", **CTU)
    assert r.feasible, r.message
    return r


@pytest.fixture(scope="module")
def rabbit():
    r = design_gait("rabbit", **RABBIT)
    assert r.feasible, r.message
    return r


@pytest.fixture(scope="module")
def heavy(files):
    r = design_gait(files / "ctu_heavy.toml", **CTU)
    assert r.feasible, r.message
    return r


def _same_design(a, b):
    assert a.status == b.status and a.problem.spec.c == b.problem.spec.c
    assert np.array_equal(a.x, b.x) and a.orbit.cost == b.orbit.cost


def _permuted_design(r, ref):
    perm = list(r.problem.spec.perm)
    assert r.feasible, r.message
    assert r.orbit.cost == pytest.approx(ref.orbit.cost, rel=PERMUTED_COST_RTOL)
    assert np.max(np.abs(r.orbit.q[perm] - ref.orbit.q)) <= PERMUTED_Q_ATOL
    assert np.allclose(np.asarray(r.problem.spec.c)[perm], ref.problem.spec.c, rtol=0, atol=1e-15)


def test_unchanged_parts_copy_is_the_named_robot_bit_for_bit(files, ctu):
    r = design_gait(str(files / "ctu_same.toml"), **CTU)
    _same_design(r, ctu)
    assert r.problem.spec.family == "four-link-ctu" and r.problem.spec.source == str(files / "ctu_same.toml")


def test_heavier_parts_design_their_own_feasible_gait(files, ctu, heavy):
    p = heavy.problem.model.p
    # the model designed is the file's, not the named robot's: two hip actuators of 0.049 kg more
    assert np.array_equal(p, robots.custom.resolve(str(files / "ctu_heavy.toml")).p)
    assert np.sum(p[4:8]) == pytest.approx(np.sum(ctu.problem.model.p[4:8]) + 2 * 0.049, rel=1e-12)
    assert heavy.problem.spec.c == ctu.problem.spec.c              # the same lengths: the same phase
    assert heavy.orbit.cost != ctu.orbit.cost
    # its gait file walks in the full model and returns to the designed fixed point (tests/test_design.py: 1e-8)
    path = write_gait(heavy, files / "heavy_gait.toml")
    setup = walker_from_scenario(load_scenario(path), steps=3)
    assert np.array_equal(setup.scenario.robot().p, p)
    w = setup.run(3)
    assert w.status == "completed", w.message
    last = w.steps[-1]
    assert np.max(np.abs(np.r_[last.post_impact_q, last.post_impact_dq] - np.r_[heavy.fixed_point()])) <= 1e-8


def test_gait_of_an_edited_robot_file_is_refused(files, heavy, tmp_path):
    robot = tmp_path / "robot.toml"
    shutil.copy(files / "ctu_heavy.toml", robot)
    data = gait_data(heavy)
    assert data["gait"]["robot_file"] == str(files / "ctu_heavy.toml")
    data["gait"]["robot_file"] = "robot.toml"              # relative: from the gait file's directory
    gait = tmp_path / "gait.toml"
    gait.write_text(tomli_w.dumps(data))
    assert load_scenario(gait).robot().p.tolist() == data["gait"]["robot_p"]
    robot.write_text(robot.read_text().replace('mass = 0.2,', 'mass = 0.25,'))
    with pytest.raises(ConfigError, match=r"gait\.toml: the robot file .*robot\.toml changed since this gait was"
                                          r" designed.*mass of link 2 "):
        load_scenario(gait)
    robot.unlink()
    with pytest.raises(ConfigError, match=r"gait\.robot_file = .*robot\.toml.*no such robot file"):
        load_scenario(gait)
    del data["gait"]["robot_fingerprint"]
    gait.write_text(tomli_w.dumps(data))
    with pytest.raises(ConfigError, match=r"gait\.robot_fingerprint"):
        load_scenario(gait)


def test_rabbit_files_design_like_rabbit(files, rabbit):
    _same_design(design_gait(files / "rabbit_copy.toml", **RABBIT), rabbit)
    # the torso listed before the swing leg: tree coordinates (q1, q2, torso, swing hip, swing knee)
    r = design_gait(files / "rabbit_torso_third.toml", **RABBIT)
    assert r.problem.spec.family == "rabbit" and r.problem.spec.perm == (0, 1, 3, 4, 2)
    _permuted_design(r, rabbit)
    # a URDF rooted at the torso (the importer's lengths and COMs agree with the data file to a few ulp)
    u = design_gait(files / "rabbit.urdf", **RABBIT)
    assert u.problem.spec.family == "rabbit"
    _permuted_design(u, rabbit)


def test_ctu_link_table_in_tree_coordinates_designs_like_the_ctu(files, ctu):
    r = design_gait(files / "ctu_links.toml", **CTU)
    spec = r.problem.spec
    assert spec.coordinates == "tree" and spec.perm == (0, 2, 1, 3) and spec.knees == ((1, 1), (3, -1))
    _permuted_design(r, ctu)
    setup = walker_from_scenario(load_scenario(write_gait(r, files / "ctu_links_gait.toml")), steps=2)
    assert setup.run(2).status == "completed"


@pytest.mark.parametrize("name, order, kw", [
    ("compass-gait", [0, 1], dict(speed=0.3)),
    # the torso listed before the swing leg: q2 torso, q3 swing leg
    ("three-link-walker", [0, 2, 1], dict(speed=0.5, step_length=0.4)),
])
def test_straight_legged_link_tables_design_like_their_family(name, order, kw, tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text(_link_table(robots.get(name), order))
    ref = design_gait(name, starts=1, progress=False, **kw)
    r = design_gait(path, starts=1, progress=False, **kw)
    assert r.problem.spec.family == name and r.problem.spec.coordinates == "tree"
    _permuted_design(r, ref)


def test_structures_the_designer_does_not_handle_are_named(tmp_path):
    def links(n, change=None):
        s = '[robot]\nname = "x"\ngravity = 9.81\n'
        for i in range(n):
            d = {"name": f"l{i}", "length": 0.2, "mass": 1.0, "com": 0.1, "inertia": 0.01}
            d.update((change or {}).get(i, {}))
            s += "\n[[robot.links]]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in d.items())
        return s

    cases = {
        "six.toml": (links(6), r"six\.toml: a 6-link serial chain: the gait designer handles a 2-link serial chain"
                               r".*a 4-link serial chain.*a 3-link tree.*a 5-link tree"),
        "lopsided.toml": (links(2, {1: {"mass": 2.0}}), r"lopsided\.toml: the legs are not mirror images"),
        "passive.toml": (links(2, {1: {"actuated": False}}), r"passive\.toml: passive joints of links \[1, 2\]"),
        # two links on the stance foot's link besides the swing leg: no torso on a hip
        "stool.toml": (links(4, {3: {"parent": "l0"}}), r"stool\.toml: a 4-link tree \(parents foot, 1, 2, 1\)"),
    }
    for name, (text, match) in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(ConfigError, match=match):
            load_robot(tmp_path / name)


def test_cli_designs_a_robot_file_relative_to_the_working_directory(files, heavy, tmp_path, monkeypatch, capsys):
    tmp_path = tmp_path.resolve()
    shutil.copy(files / "ctu_heavy.toml", tmp_path / "mine.toml")
    monkeypatch.chdir(tmp_path)
    rc = main(["design", "mine.toml", "--speed", "0.3", "--max-torque", "5", "--starts", "1", "--film-steps", "2",
               "--quiet", "--json", "--out", "out"])
    assert rc == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert d["walk"]["status"] == "completed"
    assert d["robot_file"] == str(tmp_path / "mine.toml") and d["family"] == "four-link-ctu"
    assert d["cost"] == heavy.orbit.cost                       # the same file content: the same design
    g = load_scenario(d["gait_file"]).data["scenario"]
    assert g["robot"] == str(tmp_path / "mine.toml")
    assert main(["walk", d["gait_file"], "--steps", "3", "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["steps_completed"] == 3
    assert main(["design", "missing.toml", "--speed", "0.3", "--out", "out2"]) == 2
    assert "ROBOT = 'missing.toml'" in capsys.readouterr().err and not (tmp_path / "out2").exists()
