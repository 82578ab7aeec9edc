"""The 4-link walker with knees: ideal rods and the CTU Prague testbed.

Both use the thesis's chapter-4 coordinates by default
(:data:`underwalk.model.chain.THESIS_FOUR_LINK`)::

    q1  stance shank, absolute from the upward vertical (passive pivot at the foot)
    q2  hip: swing thigh relative to stance thigh (about pi with legs together)
    q3  stance knee: stance thigh relative to stance shank
    q4  swing knee: swing shank relative to swing thigh

Chain order (thesis ch. 3): link 1 stance shank, 2 stance thigh, 3 swing
thigh, 4 swing shank, so ``q = (theta1, theta3, theta2, theta4)``. Pass
``coordinates="chain"`` for chain order.

After a step the legs swap roles; :meth:`Walker.relabel` maps the state to
the new stance leg (notes section 1)::

    q1' = phi4 - pi,  q2' = 2 pi - q2,  q3' = -q4,  q4' = -q3

with ``phi4 = q1 + q2 + q3 + q4`` the absolute angle of the swing shank.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from ..model.chain import CHAIN, THESIS_FOUR_LINK, Coordinates
from ..model.dynamics import Model, _vec
from ..model.params import ChainParams, Link
from .parts import load_parts

__all__ = ["Walker", "four_link_ideal", "four_link_ctu"]


def _coords(coordinates: str) -> Coordinates:
    if coordinates in ("thesis", "thesis-ch4"):
        return THESIS_FOUR_LINK
    if coordinates == "chain":
        return CHAIN(4)
    raise ParameterError(f"coordinates = {coordinates!r}: choose 'thesis' or 'chain'")


class Walker(Model):
    """A planar chain used as a walker: the pivot is the stance foot, the free end the swing foot."""

    def is_symmetric(self, rtol: float = 1e-9) -> bool:
        """Whether the chain read from the free end has the same parameters (legs swap cleanly)."""
        links = self.params.links
        rev = [k.reversed() for k in reversed(links)]
        for a, b in zip(links, rev):
            for attr in ("length", "mass", "com", "inertia"):
                x, y = getattr(a, attr), getattr(b, attr)
                if abs(x - y) > rtol * max(abs(x), abs(y), 1e-300):
                    return False
        return True

    def relabel(self, q, dq=None):
        """Swap stance and swing leg: the state in the new stance leg's coordinates.

        The swing foot becomes the pivot. Positions map as in the module
        docstring; velocities by the derivative of that map (a relabeling only:
        the impact that changes velocities at foot strike is a separate map).
        Requires a symmetric walker (:meth:`is_symmetric`).

        Returns ``q_new`` or, with ``dq``, ``(q_new, dq_new)``.
        """
        if not self.is_symmetric():
            raise ParameterError(f"{self.name}: relabel needs a symmetric walker (link i = link n+1-i reversed)")
        th = self.to_chain(_vec(q, self.n, "q"))
        n = self.n
        new = np.empty(n)
        new[0] = math.remainder(th.sum() - math.pi, 2 * math.pi)
        for k in range(1, n):
            v = -th[n - k]
            # the representative of -theta (mod 2 pi) nearest theta: keeps the hip near pi
            v += 2 * math.pi * round((th[n - k] - v) / (2 * math.pi))
            new[k] = v
        q_new = self.from_chain(new)
        if dq is None:
            return q_new
        dth = self.to_chain(_vec(dq, self.n, "dq"))
        dnew = np.empty(n)
        dnew[0] = dth.sum()
        for k in range(1, n):
            dnew[k] = -dth[n - k]
        return q_new, self.from_chain(dnew)

    def hip_position(self, q) -> np.ndarray:
        """Hip joint (between links 2 and 3), (2,) [m]."""
        return self.joint_positions(q)[2]


def four_link_ideal(length: float = 0.25, mass: float = 0.5, gravity: float = 9.81,
                    coordinates: str = "thesis") -> Walker:
    """Four equal uniform rods (thesis 3.1.6): COM at mid-link, ``I = m l^2 / 12``.

    The thesis gives no numbers for the ideal walker; the defaults (0.25 m,
    0.5 kg per link) are of the CTU testbed's size.
    """
    links = tuple(Link(length, mass, length / 2, mass * length ** 2 / 12, nm)
                  for nm in ("stance shank", "stance thigh", "swing thigh", "swing shank"))
    return Walker(ChainParams(links, gravity), _coords(coordinates), name="four-link-ideal")


def four_link_ctu(parts_file=None, coordinates: str = "thesis") -> Walker:
    """The CTU Prague 4-link testbed, parameters computed from its parts list.

    Parameters
    ----------
    parts_file : path, optional
        A parts TOML file (default: the shipped ``data/four_link_ctu.toml``,
        thesis Table 3.1). See :mod:`underwalk.robots.parts`.
    coordinates : {"thesis", "chain"}

    Notes
    -----
    Reproduces the thesis's section 3.2.2: shank 0.268 m, 0.2645 kg, COM
    20.1497 cm from the foot, MOI 19.6306 kg cm^2; thigh 0.25 m, 0.5915 kg,
    COM 16.7794 cm from the knee, MOI 68.7128 kg cm^2.
    """
    spec = load_parts(parts_file)
    if len(spec.chain) != 4:
        raise ParameterError(f"{spec.source}: a 4-link walker needs 4 links in robot.chain, got {len(spec.chain)}")
    model = Walker(spec.chain_params(), _coords(coordinates), name=spec.name)
    model.parts = spec
    return model
