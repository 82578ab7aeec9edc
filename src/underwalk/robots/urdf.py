"""Planar robots from URDF: links in one plane, revolute joints about one axis, re-rooted at the stance foot.

What is read (URDF, http://wiki.ros.org/urdf/XML): ``<link>`` with
``<inertial>`` (``origin xyz`` the COM in the link frame, ``mass``,
``inertia``) and ``<visual>`` cylinders (only to find the free end of a link
that has no joint there, e.g. a shin without a foot frame or a torso);
``<joint>`` of type ``revolute`` or ``continuous`` (a degree of freedom) or
``fixed`` to a massless link (a marker, e.g. a foot frame: the end of its
parent link). ``<transmission>``, ``<gazebo>``, materials and ``limit`` are
ignored.

Planarity checks, each a :class:`~underwalk.errors.ConfigError` naming the
element: every revolute joint turns about the same axis ``a`` (either sign),
``a`` horizontal (perpendicular to URDF's z, which is taken as up); every
joint origin, COM and visual origin lies in the plane (no component along
``a``) and every ``rpy`` is zero; a link's joints sit at no more than two
points and its COM on the segment between them. The in-plane coordinates are
``(x, y) = (p . (a x z), p . z)``, so a positive rotation about ``a`` is
clockwise in underwalk's convention (:mod:`underwalk.model.chain`).

The URDF tree (rooted anywhere, e.g. at the torso as in FROST) is re-rooted
at the stance foot: the links from the stance foot to the swing foot come
first (stance leg, swing leg), then the rest (the torso) hangs from the
point where it is attached; a link walked against the URDF's direction has
its COM measured from its other end. Masses, COMs and inertias about the axis
``a`` (``a^T I a``, the inertia about the COM) are those of the file; lengths
are distances between joint points (a free end: the far end of the link's
visual cylinder or its massless fixed child). Coordinates are underwalk's
tree coordinates, not the URDF's joint angles (they differ by constant
offsets and, for links walked backwards, by sign); every joint but the
stance foot's is actuated. The motors are the URDF's joints: where the
re-rooted tree hangs a link from another link than its URDF joint's partner
(RABBIT's swing femur hangs from the stance femur, its joint is on the
torso), the motor pushes against the partner (``motor_against``).

Safety: the file is read with the ``file_bytes`` bound of
:mod:`underwalk.limits`; a ``<!DOCTYPE`` or ``<!ENTITY`` anywhere is refused
before parsing (no entity expansion can happen), and the parser is
:mod:`xml.etree.ElementTree` on that bounded text.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import _validate as V
from .. import limits
from ..errors import ConfigError, ParameterError
from ..model.params import ChainParams, Link
from .links import LinkTable

__all__ = ["UrdfLink", "parse_urdf", "load_urdf", "urdf_walker"]

_TOL = 1e-9          # [m] / [-]: coordinates of a URDF are written with ~6-10 digits; planarity within this
_DTD = re.compile(r"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)


@dataclass(frozen=True)
class UrdfLink:
    """One link of the imported tree: the URDF link and how it was walked."""

    name: str
    reversed: bool          # walked from the URDF child end toward its frame origin
    entry_joint: str        # the URDF joint at its proximal end ("" for the stance link)


def _floats(text, what, n=3):
    try:
        vals = [float(v) for v in (text or "").split()]
    except ValueError:
        raise ConfigError(f"{what} = {text!r}: must be {n} numbers") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise ConfigError(f"{what} = {text!r}: must be {n} finite numbers")
    return np.array(vals)


def _origin(el, what):
    o = el.find("origin") if el is not None else None
    if o is None:
        return np.zeros(3)
    rpy = _floats(o.get("rpy", "0 0 0"), f"{what} origin rpy")
    if np.abs(rpy).max() > _TOL:
        raise ConfigError(f"{what} origin rpy = {o.get('rpy')!r}: only rpy = 0 is supported for a planar robot"
                          " (rotate the frames so that all joints share one orientation)")
    return _floats(o.get("xyz", "0 0 0"), f"{what} origin xyz")


def parse_urdf(text: str, src: str = "<urdf>", *, stance: str | None = None, swing: str | None = None,
               gravity: float = 9.81) -> tuple[LinkTable, tuple[UrdfLink, ...]]:
    """A planar URDF as a link table (module docstring).

    Parameters
    ----------
    text : str
        The URDF.
    src : str
        Where it came from, for messages.
    stance, swing : str, optional
        Names of the URDF links whose free ends are the stance and the swing
        foot (default: the two links with a single joint, in file order, when
        there are exactly two).
    gravity : float
        [m/s^2] (URDF has none).

    Returns
    -------
    LinkTable, tuple of UrdfLink
        The tree (links in underwalk order) and, per link, the URDF link it is.

    Raises
    ------
    ConfigError
        Naming ``src`` and the element: not a planar robot, a DOCTYPE or
        entity declaration, malformed XML, a link without mass, ...
    """
    if _DTD.search(text):
        raise ConfigError(f"{src}: contains a <!DOCTYPE or <!ENTITY declaration: refused (no entity expansion)")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ConfigError(f"{src}: not well-formed XML: {exc}") from None
    if root.tag != "robot":
        raise ConfigError(f"{src}: the root element is <{root.tag}>, not <robot>")
    links: dict[str, ET.Element] = {}
    for el in root.findall("link"):
        nm = el.get("name")
        if not nm or nm in links:
            raise ConfigError(f"{src}: <link name={nm!r}>: missing or repeated name")
        links[nm] = el
    limits.check("links", len(links), f"{src}: {len(links)} <link> elements, which")
    joints = []
    markers: dict[str, tuple[str, np.ndarray]] = {}     # massless fixed child -> (parent link, point)
    axis = None
    for el in root.findall("joint"):
        nm, typ = el.get("name", "?"), el.get("type", "?")
        w = f"{src}: <joint name={nm!r}>"
        p, c = el.find("parent"), el.find("child")
        if p is None or c is None or p.get("link") not in links or c.get("link") not in links:
            raise ConfigError(f"{w}: parent and child must name links of the file")
        pl, cl = p.get("link"), c.get("link")
        xyz = _origin(el, w)
        if typ == "fixed":
            inert = links[cl].find("inertial")
            mass = float(inert.find("mass").get("value", "0")) if inert is not None and inert.find("mass") is not None else 0.0
            if mass > 0:
                raise ConfigError(f"{w}: a fixed joint to the link {cl!r} with mass {mass:g} kg; merge it into"
                                  f" {pl!r} first (only massless fixed children, e.g. foot frames, are read)")
            markers[cl] = (pl, xyz)
            continue
        if typ not in ("revolute", "continuous"):
            raise ConfigError(f"{w}: type {typ!r}: a planar walker has revolute or continuous joints only")
        ax_el = el.find("axis")
        ax = _floats(ax_el.get("xyz", "1 0 0") if ax_el is not None else "1 0 0", f"{w} axis xyz")
        if np.linalg.norm(ax) < _TOL:
            raise ConfigError(f"{w}: axis xyz = 0 0 0")
        ax = ax / np.linalg.norm(ax)
        if axis is None:
            axis = ax
            if abs(axis[2]) > _TOL:
                raise ConfigError(f"{w}: axis {ax_el.get('xyz')!r} is not horizontal: the walking plane must be"
                                  " vertical (URDF's z is taken as up)")
        elif np.linalg.norm(np.cross(axis, ax)) > _TOL:
            raise ConfigError(f"{w}: axis {ax_el.get('xyz')!r} is not parallel to the first joint's axis"
                              f" {' '.join(f'{v:g}' for v in axis)}: not a planar robot")
        joints.append((nm, pl, cl, xyz))
    if axis is None:
        raise ConfigError(f"{src}: no revolute or continuous joint")
    up = np.array([0.0, 0.0, 1.0])
    fwd = np.cross(axis, up)

    def plane(v, what):
        if abs(float(v @ axis)) > _TOL:
            raise ConfigError(f"{what} = {' '.join(f'{x:g}' for x in v)}: off the plane of the joints"
                              f" (component {float(v @ axis):g} m along the axis)")
        return np.array([float(v @ fwd), float(v @ up)])

    # per link: mass, COM, inertia about the axis, joint points (2-D, link frame), end candidates
    info = {}
    for nm, el in links.items():
        if nm in markers:
            continue
        w = f"{src}: <link name={nm!r}>"
        inert = el.find("inertial")
        if inert is None or inert.find("mass") is None:
            raise ConfigError(f"{w}: no <inertial> mass (every link of the model needs mass > 0)")
        try:
            mass = V.number(float(inert.find("mass").get("value", "nan")), f"{w} mass", lo=0.0, lo_open=True, unit="kg")
        except (ParameterError, ValueError) as exc:
            raise ConfigError(str(exc) if isinstance(exc, ParameterError) else f"{w}: mass is not a number") from None
        com = plane(_origin(inert, f"{w} <inertial>"), f"{w} <inertial> origin xyz")
        I_el = inert.find("inertia")
        if I_el is None:
            raise ConfigError(f"{w}: <inertial> has no <inertia>")
        vals = {}
        for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            try:
                vals[k] = float(I_el.get(k, "0"))
            except ValueError:
                raise ConfigError(f"{w}: inertia {k} = {I_el.get(k)!r}: not a number") from None
        Imat = np.array([[vals["ixx"], vals["ixy"], vals["ixz"]], [vals["ixy"], vals["iyy"], vals["iyz"]],
                         [vals["ixz"], vals["iyz"], vals["izz"]]])
        inertia = float(axis @ Imat @ axis)
        if not (math.isfinite(inertia) and inertia >= 0):
            raise ConfigError(f"{w}: inertia about the joint axis = {inertia!r}: must be finite and >= 0")
        ends = []
        for vis in el.findall("visual"):
            cyl = vis.find("geometry/cylinder")
            if cyl is None:
                continue
            c = plane(_origin(vis, f"{w} <visual>"), f"{w} <visual> origin xyz")
            half = 0.5 * float(cyl.get("length", "0"))
            ends += [c + half * np.array([0.0, 1.0]), c - half * np.array([0.0, 1.0])]
        info[nm] = {"mass": mass, "com": com, "inertia": inertia, "ends": ends, "joints": []}
    for mk, (pl, xyz) in markers.items():
        if pl in info:
            info[pl]["marker"] = plane(xyz, f"{src}: <joint> to {mk!r} origin xyz")
    # undirected joint graph: each joint is a point of the parent (its origin) and of the child (0)
    for nm, pl, cl, xyz in joints:
        if pl in markers or cl in markers:
            ml = cl if cl in markers else pl
            raise ConfigError(f"{src}: <joint name={nm!r}>: a revolute joint on the massless link {ml!r}")
        info[pl]["joints"].append((nm, cl, plane(xyz, f"{src}: <joint name={nm!r}> origin xyz")))
        info[cl]["joints"].append((nm, pl, np.zeros(2)))
    if len(joints) != len(info) - 1:
        raise ConfigError(f"{src}: {len(joints)} revolute joints for {len(info)} links: the joints of a URDF form a"
                          " tree (one fewer than the links with mass)")
    leaves = [nm for nm in info if len(info[nm]["joints"]) == 1]
    if stance is None or swing is None:
        if len(leaves) != 2:
            raise ConfigError(f"{src}: {len(leaves)} links with a single joint ({', '.join(leaves) or 'none'}):"
                              " name the stance and swing foot links")
        stance = stance or leaves[0]
        swing = swing or next(x for x in leaves if x != stance)
    for role, nm in (("stance", stance), ("swing", swing)):
        if nm not in info:
            raise ConfigError(f"{src}: {role} foot link {nm!r}: no such link (links: {', '.join(info)})")
        if len(info[nm]["joints"]) != 1:
            raise ConfigError(f"{src}: {role} foot link {nm!r} has {len(info[nm]['joints'])} joints: a foot link"
                              " has one (its free end is the foot)")
    # undirected path stance -> swing (bounded BFS over the links)
    prev = {stance: None}
    queue = [stance]
    for cur in queue:
        for _j, other, _pt in info[cur]["joints"]:
            if other not in prev:
                prev[other] = cur
                queue.append(other)
    if len(prev) != len(info):
        missing = sorted(set(info) - set(prev))
        raise ConfigError(f"{src}: links {', '.join(missing)} are not connected to {stance!r} by joints")

    def free_end(nm, entry):
        d = info[nm]
        if "marker" in d:
            return d["marker"]
        if not d["ends"]:
            raise ConfigError(f"{src}: <link name={nm!r}> has a free end but neither a massless fixed child nor a"
                              " <visual> cylinder to say where it is")
        return max(d["ends"], key=lambda p: float(np.linalg.norm(p - entry)))

    # pass 1: walk from the stance foot; each link: entry point E, distal point D, attachments
    geo, wparent = {}, {stance: None}
    partner: dict = {}          # the link at the other side of the URDF joint a link was reached through
    foot_entry = free_end(stance, info[stance]["joints"][0][2])
    todo = [(stance, foot_entry, "")]
    visited = set()
    while todo:
        nm, E, via = todo.pop(0)
        visited.add(nm)
        d = info[nm]
        w = f"{src}: <link name={nm!r}>"
        others = [(j, o, pt) for j, o, pt in d["joints"] if j != via]
        far = [pt for _j, _o, pt in others if np.linalg.norm(pt - E) > _TOL]
        if far:
            D = far[0]
            if any(np.linalg.norm(pt - D) > _TOL for pt in far):
                raise ConfigError(f"{w}: joints at more than two points: a link of a planar tree is a segment"
                                  " with joints at its two ends")
        else:
            D = free_end(nm, E)
        length = float(np.linalg.norm(D - E))
        if length <= _TOL:
            raise ConfigError(f"{w}: its two ends coincide (length 0)")
        u = (D - E) / length
        rc = d["com"] - E
        t = float(rc @ u)
        off = abs(float(rc[0] * u[1] - rc[1] * u[0]))
        if off > 1e-6 or not (-1e-9 <= t <= length + 1e-9):
            raise ConfigError(f"{w}: the centre of mass ({d['com'][0]:g}, {d['com'][1]:g}) is not on the segment from"
                              f" ({E[0]:g}, {E[1]:g}) to ({D[0]:g}, {D[1]:g}) (off by {off:.3g} m): not a link of"
                              " underwalk's model")
        geo[nm] = (length, min(max(t, 0.0), length), d["inertia"], d["mass"],
                   bool(np.linalg.norm(E) > _TOL), via)
        for j, o, pt in others:
            if o in visited:
                continue
            at_entry = np.linalg.norm(pt - E) <= _TOL
            if at_entry and wparent[nm] is None:
                raise ConfigError(f"{src}: <joint name={j!r}> sits at the stance foot: nothing may hang from the foot")
            wparent[o] = wparent[nm] if at_entry else nm
            partner[o] = nm     # the URDF joint's motor pushes against nm, wherever the tree hangs o
            # the child's entry point, in its own frame: 0 if it is the URDF child of this joint, else its origin
            ce = next(p2 for j2, _o2, p2 in info[o]["joints"] if j2 == j)
            todo.append((o, ce, j))
    # pass 2: order (the walker's path to the swing foot first), parents
    on_path, cur = set(), swing
    while cur is not None:
        on_path.add(cur)
        cur = wparent[cur]
    kids: dict = {nm: [] for nm in geo}
    for nm, p in wparent.items():
        if p is not None:
            kids[p].append(nm)
    order, stack = [], [stance]
    while stack:
        nm = stack.pop()
        order.append(nm)
        stack.extend(sorted(kids[nm], key=lambda k: (k in on_path, -list(info).index(k))))
    index = {nm: i for i, nm in enumerate(order)}
    out_links, parents, urdf_links, against = [], [], [], []
    for nm in order:
        length, com, inertia, mass, rev, via = geo[nm]
        out_links.append(Link(length, mass, com, inertia, nm))
        parents.append(-1 if wparent[nm] is None else index[wparent[nm]])
        against.append(-1 if wparent[nm] is None else index[partner[nm]])
        urdf_links.append(UrdfLink(nm, rev, via))
    try:
        params = ChainParams(tuple(out_links), gravity, (False,) + (True,) * (len(order) - 1), tuple(parents),
                             index[swing], tuple(against))
    except ParameterError as exc:
        raise ConfigError(f"{src}: {exc}") from None
    name = root.get("name") or Path(src).stem
    return LinkTable(params, name, f"imported from {src}", src), tuple(urdf_links)


def load_urdf(path: str | Path, *, stance: str | None = None, swing: str | None = None,
              gravity: float = 9.81) -> tuple[LinkTable, tuple[UrdfLink, ...]]:
    """:func:`parse_urdf` of a file, read with the ``file_bytes`` bound."""
    text = V.read_text_file(path, "URDF file")
    return parse_urdf(text, str(path), stance=stance, swing=swing, gravity=gravity)


def urdf_walker(path: str | Path, *, stance: str | None = None, swing: str | None = None, gravity: float = 9.81):
    """The :class:`~underwalk.robots.literature.TreeWalker` of a planar URDF (tree coordinates)."""
    from .literature import tree_walker

    table, ulinks = load_urdf(path, stance=stance, swing=swing, gravity=gravity)
    model = tree_walker(table)
    model.urdf_links = ulinks
    return model
