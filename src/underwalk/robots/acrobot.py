"""The Acrobot: two links, passive ground pivot, actuated elbow.

Default parameters are Spong's (M. W. Spong, "The swing up control problem for
the Acrobot", IEEE Control Systems Magazine 15(1), 1995, Table 1), the values
most textbook Acrobot examples use:

======  ==========  ========  ==========  ================
link    length [m]  mass [kg] com [m]     inertia [kg m^2]
======  ==========  ========  ==========  ================
1       1           1         0.5         0.083
2       2           1         1.0         0.33
======  ==========  ========  ==========  ================

Coordinates are chain coordinates (:mod:`underwalk.model.chain`): ``q1`` of
link 1 from the upward vertical, ``q2`` of link 2 relative to link 1. Spong
measures ``q1`` from the horizontal; the mass matrix is the same, gravity is
rotated by 90 degrees.
"""

from __future__ import annotations

from ..model.chain import Coordinates
from ..model.dynamics import Model
from ..model.params import ChainParams, Link

__all__ = ["acrobot"]


def acrobot(l1: float = 1.0, l2: float = 2.0, m1: float = 1.0, m2: float = 1.0,
            lc1: float = 0.5, lc2: float = 1.0, I1: float = 0.083, I2: float = 0.33,
            gravity: float = 9.81) -> Model:
    """Two-link Acrobot (Spong 1995 parameters by default); ``q = (q1, q2)``."""
    params = ChainParams((Link(l1, m1, lc1, I1, "link1"), Link(l2, m2, lc2, I2, "link2")), gravity)
    return Model(params, Coordinates((0, 1), ("q1", "q2"), "chain"), name="acrobot")
