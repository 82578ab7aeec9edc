r"""The walkers of the literature with a torso: planar trees (:mod:`underwalk.model.params`).

=========================  ==================================================================
``three_link_walker()``    legs and a torso, point masses (Westervelt et al. 2007, the book
                           "Feedback Control of Dynamic Bipedal Robot Locomotion")
``rabbit()``               RABBIT, identified parameters (Chevallereau et al. 2003;
                           FROST's ``five_link_walker.urdf``)
``rabbit_hzd2003()``       RABBIT as in Westervelt, Grizzle, Koditschek 2003, Table I
=========================  ==================================================================

Parameters and their sources: ``underwalk/data/three_link_walker.toml``,
``rabbit.toml``, ``rabbit_hzd2003.toml`` (each says from which joint its COM
distances are measured).

Coordinates are tree coordinates (:func:`underwalk.model.planar_tree`):
``q1`` the stance leg's (tibia's) absolute angle from the upward vertical,
clockwise positive; every other ``q_i`` the angle of link ``i`` relative to the
link it hangs from. Three-link walker::

    q1  stance leg, absolute from the upward vertical
    q2  swing leg relative to the stance leg (pi with the legs together)
    q3  torso relative to the stance leg (0 along the stance leg's line; upright: q1 + q3 = 0)

The book's example uses absolute angles; the stance leg's is ``q1``, the
torso's ``q1 + q3``, the swing leg's (hip to foot) ``q1 + q2``.

RABBIT: q1 stance tibia (absolute), q2 stance knee, q3 hip (swing femur relative
to stance femur, about pi), q4 swing knee, q5 torso relative to the stance femur.

:class:`TreeWalker` gives them the walker interface (``is_symmetric``,
``relabel``, ``hip_position``, ``hip_joint`` for the hybrid simulator's hip
guard): the legs swap at each impact, the torso stays
(:func:`underwalk.model.contact.relabel`).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from .. import _validate as V
from ..errors import ConfigError, ParameterError
from ..model import contact
from ..model.chain import Coordinates
from ..model.dynamics import Model
from ..model.params import ChainParams, Link
from .links import LinkTable, data_path, load_link_file

__all__ = ["TreeWalker", "three_link_walker", "rabbit", "rabbit_hzd2003", "tree_walker", "load_three_link"]


class TreeWalker(Model):
    """A planar tree used as a walker: link 1's proximal end the stance foot, ``params.swing``'s distal end the swing foot.

    ``hip_joint`` is the row of :meth:`joint_positions` at the hip (the
    distal end of the stance leg's last link), used by the hip-height guard.
    """

    def __init__(self, params: ChainParams, coords: Coordinates | None = None, name: str = ""):
        super().__init__(params, coords, name)
        path = params.path()
        if len(path) >= 2:
            try:
                _path, hip, _others = contact.walker_legs(params)
            except ParameterError:
                hip = path[len(path) // 2 - 1]
            self.hip_joint = hip + 1
        else:
            self.hip_joint = 1

    def is_symmetric(self, rtol: float = 1e-9) -> bool:
        """Whether the legs swap cleanly (:func:`underwalk.model.contact.is_symmetric`)."""
        return contact.is_symmetric(self, rtol)

    def relabel(self, q, dq=None):
        """Swap stance and swing leg (:func:`underwalk.model.contact.relabel`)."""
        return contact.relabel(self, q, dq)

    def hip_position(self, q) -> np.ndarray:
        """The hip, (2,) [m]."""
        return self.joint_positions(q)[self.hip_joint]


def _coords(params: ChainParams, names=None) -> Coordinates:
    n = params.n
    return Coordinates(tuple(range(n)), tuple(names or (f"q{i + 1}" for i in range(n))), "tree")


def tree_walker(table: LinkTable, name: str | None = None) -> TreeWalker:
    """The :class:`TreeWalker` of a link table (:mod:`underwalk.robots.links`), tree coordinates."""
    model = TreeWalker(table.params, _coords(table.params), name=name or table.name)
    model.source = table.source
    model.description = table.description
    return model


def load_three_link(path: str | Path | None = None) -> dict:
    """The book's point-mass parameters ``{r, m, Mh, Mt, L, g}`` from ``three_link_walker.toml`` (or ``path``)."""
    path = Path(path) if path is not None else data_path("three_link_walker.toml")
    src = str(path)
    text = V.read_text_file(path, "three-link walker file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{src}: not valid TOML: {exc}") from None
    par = data.get("parameters")
    if not isinstance(par, dict):
        raise ConfigError(f"{src}: [parameters] is missing")
    keys = ("r", "m", "Mh", "Mt", "L", "g")
    extra = sorted(set(par) - set(keys))
    if extra:
        raise ConfigError(f"{src}: unknown key parameters.{extra[0]} (allowed: {', '.join(keys)})")
    out = {}
    for k in keys:
        if k not in par:
            raise ConfigError(f"{src}: parameters.{k} is missing")
        try:
            out[k] = V.number(par[k], f"{src}: parameters.{k}", lo=0.0, lo_open=k != "g")
        except ParameterError as exc:
            raise ConfigError(str(exc)) from None
    out["source"] = src
    return out


def three_link_walker(params_file: str | Path | None = None) -> TreeWalker:
    """The three-link walker with a torso of Westervelt et al. (2007), a symmetric 3-link tree.

    Point masses (``data/three_link_walker.toml``): ``m`` at ``r/2`` on each leg,
    ``Mh`` at the hip, ``Mt`` at ``L`` from the hip on the torso. As links
    (stance leg from the foot, swing leg on the hip, torso on the hip), half of
    ``Mh`` on each leg's hip end::

        legs: length r, mass m + Mh/2, COM (m r/2 + Mh/2 r)/(m + Mh/2) from the foot (stance),
              inertia m (r/2 - d)^2 + Mh/2 (r - d)^2 about it (point masses, parallel axis);
        torso: length L, mass Mt, COM L (the point mass at its end), inertia 0.

    The kinetic and potential energy equal the book's three-point-mass model
    (tests/test_literature_walkers.py checks this against the point masses
    directly). Hips actuated, the stance foot passive.
    """
    p = load_three_link(params_file)
    r, m, Mh, Mt, L, g = p["r"], p["m"], p["Mh"], p["Mt"], p["L"], p["g"]
    M = m + 0.5 * Mh
    d = (m * r / 2 + 0.5 * Mh * r) / M                 # COM of a leg from its foot
    inertia = m * (r / 2 - d) ** 2 + 0.5 * Mh * (r - d) ** 2
    stance = Link(r, M, d, inertia, "stance leg")
    swing = Link(r, M, r - d, inertia, "swing leg")
    torso = Link(L, Mt, L, 0.0, "torso")
    # both hip motors act between the torso and a leg (Grizzle et al. 2001; Westervelt et al. 2007, 3.4):
    # the swing leg's motor pushes against the torso, not against the stance leg the tree hangs it from
    params = ChainParams((stance, swing, torso), g, (False, True, True), (-1, 0, 0), 1, (-1, 2, 0))
    model = TreeWalker(params, _coords(params), name="three-link-walker")
    model.point_masses = p
    model.source = p["source"]
    return model


def rabbit(path: str | Path | None = None) -> TreeWalker:
    """RABBIT with its identified parameters (Chevallereau et al. 2003; ``data/rabbit.toml``)."""
    return tree_walker(load_link_file(path if path is not None else data_path("rabbit.toml")), "rabbit")


def rabbit_hzd2003(path: str | Path | None = None) -> TreeWalker:
    """RABBIT as modelled by Westervelt, Grizzle, Koditschek 2003, Table I (``data/rabbit_hzd2003.toml``)."""
    return tree_walker(load_link_file(path if path is not None else data_path("rabbit_hzd2003.toml")),
                       "rabbit-hzd2003")
