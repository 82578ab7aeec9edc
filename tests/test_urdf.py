"""The planar URDF importer (underwalk.robots.urdf) against the RABBIT data file.

FROST's ``example/rabbit/urdf/five_link_walker.urdf`` (github.com/ayonga/frost-dev,
commit e5dc0624) was read, not vendored: :func:`_frost_like` writes a URDF with the same
structure (torso as the root link with frames at the hip, thighs and shins with frames at
their upper joints, COMs as <inertial> origins along +z, inertias as iyy, joints about +y,
shin and torso ends only as <visual> cylinders, transmissions) from the numbers of
``data/rabbit.toml``; the importer must give back the data file's model.
"""

from __future__ import annotations

import numpy as np
import pytest

from underwalk import robots
from underwalk.errors import ConfigError
from underwalk.robots.links import data_path, load_link_file
from underwalk.robots.urdf import load_urdf, parse_urdf, urdf_walker


def _frost_like(table, axis="0 1 0", extra_joint="", tweak=None):
    L = {k.name: k for k in table.params.links}
    ti, fe, to = L["stance tibia"], L["stance femur"], L["torso"]
    tib_from_knee = ti.length - ti.com               # the data file measures the stance tibia from the foot
    fem_from_hip = fe.length - fe.com

    def link(name, com, mass, iyy, vis_len):
        return (f'  <link name="{name}">\n    <inertial>\n      <origin xyz="0 0 {com!r}" rpy="0 0 0"/>\n'
                f'      <mass value="{mass!r}"/>\n      <inertia ixx="0" ixy="0" ixz="0" iyy="{iyy!r}" iyz="0" izz="0"/>\n'
                f'    </inertial>\n    <visual>\n      <origin xyz="0 0 {vis_len / 2!r}"/>\n      <geometry>\n'
                f'        <cylinder length="{vis_len!r}" radius="0.025"/>\n      </geometry>\n    </visual>\n  </link>\n')

    def joint(name, parent, child, z):
        return (f'  <joint name="{name}" type="continuous">\n    <origin xyz="0 0 {z!r}" rpy="0 0 0"/>\n'
                f'    <axis xyz="{axis}"/>\n    <parent link="{parent}"/>\n    <child link="{child}"/>\n  </joint>\n')

    text = ('<?xml version="1.0" ?>\n<robot name="five_link_walker" xmlns:xacro="http://ros.org/wiki/xacro">\n'
            + link("torso", to.com, to.mass, to.inertia, to.length)
            + "".join(link(f"{s}_thigh", fem_from_hip, fe.mass, fe.inertia, fe.length) for s in ("right", "left"))
            + "".join(link(f"{s}_shin", tib_from_knee, ti.mass, ti.inertia, ti.length) for s in ("right", "left"))
            + joint("q1_right", "torso", "right_thigh", 0.0) + joint("q2_right", "right_thigh", "right_shin", fe.length)
            + joint("q1_left", "torso", "left_thigh", 0.0) + joint("q2_left", "left_thigh", "left_shin", fe.length)
            + extra_joint
            + '<transmission name="q1_right_trans" type="pr2_mechanism_model/SimpleTransmission">\n'
              '  <joint name="q1_right"/><actuator name="m"/><mechanicalReduction>50</mechanicalReduction>\n'
              '</transmission>\n</robot>\n')
    return tweak(text) if tweak else text


@pytest.fixture(scope="module")
def rabbit_table():
    return load_link_file(data_path("rabbit.toml"))


def test_urdf_import_equals_the_rabbit_data_file(tmp_path, rabbit_table):
    path = tmp_path / "five_link_walker.urdf"
    path.write_text(_frost_like(rabbit_table))
    table, ulinks = load_urdf(path, stance="right_shin", swing="left_shin", gravity=rabbit_table.params.gravity)
    ref = rabbit_table.params
    got = table.params
    assert [u.name for u in ulinks] == ["right_shin", "right_thigh", "left_thigh", "left_shin", "torso"]
    assert got.parents == ref.parents and got.swing == ref.swing and got.actuated == ref.actuated
    for a, b in zip(got.links, ref.links):
        for attr in ("length", "mass", "com", "inertia"):
            # lengths and COMs come out of differences and norms of the file's numbers: a few ulp
            assert getattr(a, attr) == pytest.approx(getattr(b, attr), rel=1e-12, abs=1e-15), (a.name, attr)
    # the same model: the walker built from the URDF and robots.rabbit() agree to rounding
    walker, ref_model = urdf_walker(path, stance="right_shin", swing="left_shin"), robots.rabbit()
    q = np.array([0.1, -0.2, 3.3, 0.4, 0.05])
    np.testing.assert_allclose(walker.mass_matrix(q), ref_model.mass_matrix(q), rtol=1e-12, atol=1e-12)
    assert walker.is_symmetric() and walker.hip_joint == 2
    # defaults: the two single-joint links in file order (right_shin stance, left_shin swing)
    table2, _ = parse_urdf(_frost_like(rabbit_table), "frost-like")
    assert table2.params.parents == ref.parents


def _bad(text, match):
    with pytest.raises(ConfigError, match=match):
        parse_urdf(text, "bad.urdf")


def test_urdf_errors(rabbit_table):
    base = _frost_like(rabbit_table)
    _bad('<?xml version="1.0"?>\n<!DOCTYPE r [<!ENTITY a "aaaa">]>\n<robot name="x"/>', "DOCTYPE or <!ENTITY.*refused")
    _bad("<robot><link name='a'>", "not well-formed XML")
    _bad("<robt/>", "root element is <robt>")
    _bad(_frost_like(rabbit_table, axis="1 0 0", tweak=lambda t: t.replace('<axis xyz="1 0 0"/>', '<axis xyz="0 1 0"/>', 1)),
         "not parallel to the first joint's axis")
    _bad(_frost_like(rabbit_table, axis="0 0 1"), "not horizontal")
    _bad(base.replace('type="continuous"', 'type="prismatic"', 1), "type 'prismatic'")
    _bad(base.replace('<origin xyz="0 0 0.4" rpy="0 0 0"/>', '<origin xyz="0 0.1 0.4" rpy="0 0 0"/>', 1),
         "off the plane of the joints")
    _bad(base.replace('<origin xyz="0 0 0.4" rpy="0 0 0"/>', '<origin xyz="0 0 0.4" rpy="0 0.3 0"/>', 1),
         "only rpy = 0 is supported")
    _bad(base.replace('<origin xyz="0 0 0.24" rpy="0 0 0"/>', '<origin xyz="0.05 0 0.24" rpy="0 0 0"/>', 1),
         "torso.*centre of mass .* is not on the segment")
    _bad(base.replace('<mass value="12.0"/>', '<mass value="-1"/>'), "mass = -1.0 kg: must be > 0")
    with pytest.raises(ConfigError, match="stance foot link 'torso' has 2 joints"):
        parse_urdf(base, "x.urdf", stance="torso", swing="left_shin")
    with pytest.raises(ConfigError, match="swing foot link 'foot': no such link"):
        parse_urdf(base, "x.urdf", stance="right_shin", swing="foot")


def test_urdf_file_size_bound(tmp_path, monkeypatch, rabbit_table):
    monkeypatch.setenv("UNDERWALK_MAX_FILE_BYTES", "1000")
    p = tmp_path / "big.urdf"
    p.write_text(_frost_like(rabbit_table))
    with pytest.raises(ConfigError, match="big.urdf"):
        load_urdf(p)


def test_robot_show_reads_urdf_and_link_files(tmp_path, capsys, rabbit_table):
    from underwalk.cli.main import main

    p = tmp_path / "walker.urdf"
    p.write_text(_frost_like(rabbit_table))
    assert main(["robot", "show", str(p)]) == 0
    out = capsys.readouterr().out
    assert "5 links, 4 actuated joints" in out and "end of link 2" in out and "swing foot: distal end of link 4" in out
    assert main(["robot", "show", str(data_path("rabbit_hzd2003.toml"))]) == 0
    assert "rabbit-hzd2003: 5 links" in capsys.readouterr().out
    assert main(["robot", "show", str(tmp_path / "missing.urdf")]) == 2
    assert "missing.urdf: no such URDF file" in capsys.readouterr().err
