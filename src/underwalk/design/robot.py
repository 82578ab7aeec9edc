"""Which robots the gait designer handles: a family chosen by the robot's structure, its spec from its parameters.

The designer knows four families of walkers (one passive stance foot, every other joint
actuated, legs that are mirror images of each other). A robot, named or read from a file
(a parts file, a link table or a planar URDF: :func:`underwalk.robots.custom.resolve`),
belongs to the family its *structure* matches, and the family's :class:`RobotSpec` is
computed from *its* parameters::

    compass-gait        a 2-link serial chain (two straight legs)
    four-link-ctu       a 4-link serial chain: stance shank, stance thigh, swing thigh, swing shank (knees)
    three-link-walker   a 3-link tree: two straight legs and a torso on the hip
    rabbit              a 5-link tree: two 2-link legs (tibia, femur) and a torso on the hip

Each family has canonical coordinates (the ones its named robot uses: chain order for the
compass gait, the thesis's chapter-4 order for the 4-link, tree coordinates for the trees);
``RobotSpec.perm`` maps them to the model's own coordinates, so that a 4-link link table
(tree coordinates) is designed like the CTU walker (thesis coordinates) and a tree whose torso
is listed before the swing leg like RABBIT. The named robots map to themselves (``perm`` the
identity), so their designs are what they always were.

:func:`fingerprint` is the content hash a gait file keeps of the robot it was designed for.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from ..errors import ConfigError, ParameterError
from .problem import RobotSpec

__all__ = ["FAMILIES", "STRUCTURES", "ROBOTS", "load_robot", "spec_of", "family_of", "fingerprint", "coordinates_of"]

#: robots the designer knows by name
ROBOTS = ("compass-gait", "four-link-ctu", "three-link-walker", "rabbit", "rabbit-hzd2003")

#: the design families, each the structure it takes
FAMILIES = ("compass-gait", "four-link-ctu", "three-link-walker", "rabbit")
STRUCTURES = {
    "compass-gait": "a 2-link serial chain (two straight legs: the compass gait)",
    "four-link-ctu": "a 4-link serial chain (stance shank, stance thigh, swing thigh, swing shank: the CTU 4-link"
                     " walker)",
    "three-link-walker": "a 3-link tree (two straight legs and a torso on the hip: the three-link walker)",
    "rabbit": "a 5-link tree (two 2-link legs and a torso on the hip: RABBIT)",
}

_LABELS = {"thesis-ch4": "thesis", "chain": "chain", "tree": "tree"}


def _structure(params) -> str:
    """A short description of a robot's structure for messages."""
    n = params.n
    if params.is_chain:
        return f"a {n}-link serial chain"
    return f"a {n}-link tree (parents {', '.join(str(p + 1) if p >= 0 else 'foot' for p in params.parents)})"


def family_of(model) -> tuple[str, tuple[int, ...]] | None:
    """``(family, links)`` of a model's structure, or None when it matches no family.

    ``links[i]`` is the (0-based) link whose joint angle is the family's canonical coordinate ``i``.
    Only the tree's shape is looked at here (actuation and symmetry: :func:`spec_of`).
    """
    from ..model.contact import walker_legs

    P = model.params
    n = P.n
    if P.is_chain and n == 2:
        return "compass-gait", (0, 1)
    if P.is_chain and n == 4:
        return "four-link-ctu", (0, 2, 1, 3)     # thesis order: shank, hip (swing thigh), stance knee, swing knee
    if P.is_chain or n not in (3, 5):
        return None
    try:
        path, hip, others = walker_legs(P)
    except ParameterError:
        return None
    if len(others) != 1 or P.parents[others[0]] != hip:
        return None
    if n == 3 and len(path) == 2:
        return "three-link-walker", (path[0], path[1], others[0])
    if n == 5 and len(path) == 4:
        return "rabbit", (*path, others[0])
    return None


def coordinates_of(model) -> str:
    """The model's coordinates as a scenario's ``coordinates`` names them (``chain``, ``thesis``, ``tree``)."""
    return _LABELS.get(model.coords.label, model.coords.label)


def spec_of(model, name: str | None = None, source: str | None = None) -> RobotSpec:
    """The :class:`RobotSpec` of ``model`` from its structure (:func:`family_of`) and its parameters.

    Parameters
    ----------
    model : Model
        A walker (``underwalk.robots``): link 1 from the stance foot, ``params.swing`` the swing foot.
    name : str, optional
        The name in reports and gait files (default ``model.name``).
    source : str, optional
        The robot file, named in the messages (and kept in the spec).

    Raises
    ------
    ConfigError
        The structure matches no family, the stance foot is actuated or a joint is not, or the legs
        are not mirror images (the message names ``source`` and says what the designer handles).
    """
    P = model.params
    where = source or model.name
    fam = family_of(model)
    if fam is None:
        raise ConfigError(f"{where}: {_structure(P)}: the gait designer handles " + "; ".join(STRUCTURES.values()))
    family, links = fam
    if tuple(P.actuated) != (False,) + (True,) * (P.n - 1):
        passive = [i + 1 for i, a in enumerate(P.actuated) if not a]
        raise ConfigError(f"{where}: passive joints of links {passive}: the gait designer needs the stance foot"
                          " (link 1) passive and every other joint actuated")
    if not model.is_symmetric():
        raise ConfigError(f"{where}: the legs are not mirror images of each other (link i and its partner read"
                          " from the other end differ): the designer's gaits swap the legs at every step")
    inv = model.coords.inverse
    perm = tuple(int(inv[j]) for j in links)
    lk = [P.links[j] for j in links]
    if family == "compass-gait":
        c_can, knees, clearance = (1.0, 0.0), (), False
    elif family == "four-link-ctu":
        l1, l2 = lk[0].length, lk[2].length       # stance shank, stance thigh
        # theta = q1 + l2/(l1+l2) q3: the stance-foot-to-hip angle to first order in the knee angle
        # (exact for l1 = l2); stance knee q3 <= limit, swing knee -q4 <= limit (no hyperextension)
        c_can, knees, clearance = (1.0, 0.0, l2 / (l1 + l2), 0.0), ((2, 1), (3, -1)), True
    elif family == "rabbit":
        lt, lf = lk[0].length, lk[1].length
        # q1 stance tibia, q2 stance knee, q3 hip, q4 swing knee, q5 torso: theta = q1 + lf/(lt+lf) q2, the
        # stance foot-to-hip angle to first order in the knee (exact for equal tibia and femur, as on RABBIT)
        c_can, knees, clearance = (1.0, lf / (lt + lf), 0.0, 0.0, 0.0), ((1, 1), (3, -1)), True
    else:                                          # three-link walker
        c_can, knees, clearance = (1.0, 0.0, 0.0), (), False
    c = [0.0] * P.n
    for i, v in enumerate(c_can):
        c[perm[i]] = v
    return RobotSpec(name or model.name, tuple(c), knees=tuple((perm[i], s) for i, s in knees), clearance=clearance,
                     coordinates=coordinates_of(model), family=family, perm=perm, source=source)


def load_robot(robot: str | Path, base: str | Path | None = None):
    """``(model, RobotSpec)`` of a named robot (:data:`ROBOTS`) or a robot file.

    Parameters
    ----------
    robot : str or Path
        A name of :data:`ROBOTS`, or a parts file, link-table file or URDF
        (:func:`underwalk.robots.custom.resolve`; a 4-link parts file in thesis coordinates).
    base : path, optional
        Directory a relative file path is taken from (default: the working directory).

    Raises
    ------
    ParameterError
        An unknown robot name.
    ConfigError
        A file that cannot be read, or whose structure the designer does not handle (:func:`spec_of`).
    """
    from .. import robots
    from ..robots.custom import is_path, resolve

    spec = str(robot)
    if isinstance(robot, Path) or is_path(spec):
        path = Path(spec).expanduser()
        if not path.is_absolute():
            path = Path(base) / path if base is not None else Path.cwd() / path
        path = path.resolve()
        model = resolve(str(path), None, "thesis")
        return model, spec_of(model, model.name or path.stem, str(path))
    if spec not in ROBOTS:
        raise ParameterError(f"robot {spec!r}: the designer knows {', '.join(ROBOTS)} or a robot file (a parts file,"
                             " a link table or a URDF)")
    model = robots.four_link_ctu() if spec == "four-link-ctu" else robots.get(spec)
    return model, spec_of(model, spec)


def fingerprint(model) -> str:
    """``sha256:HEX`` of the model's parameter vector ``p`` (float64 bytes) and its tree and coordinates.

    Two models with the same fingerprint have the same dynamics in the same coordinates; any edit of
    a robot file that changes a length, mass, COM, inertia, gravity, the tree or the actuation changes it.
    """
    P = model.params
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(model.p, dtype="<f8").tobytes())
    h.update(repr((tuple(P.parents), int(P.swing), tuple(bool(a) for a in P.actuated),
                   tuple(model.coords.order))).encode())
    if P.has_motor_map:                 # (absent for the default, so that older fingerprints stay valid)
        h.update(repr(("motor_against", tuple(P.motor_against))).encode())
    return "sha256:" + h.hexdigest()
