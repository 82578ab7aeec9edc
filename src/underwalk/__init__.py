"""underwalk: modeling and control of underactuated planar walkers.

Public API
----------
``planar_chain(lengths, masses, coms, inertias, gravity=9.81)``
    Any planar n-link chain pinned at the origin (chain coordinates).
``Model``
    The compiled Euler-Lagrange model: ``mass_matrix``, ``coriolis_matrix``,
    ``gravity_vector``, ``input_matrix``, ``bias``, ``forward_dynamics``,
    energies and kinematics.
``robots``
    ``acrobot()``, ``four_link_ideal()``, ``four_link_ctu()``.

Conventions (angles, state layout, units): :mod:`underwalk.model.chain`.
"""

from . import robots
from .errors import ConfigError, ParameterError, ShapeError, UnderwalkError
from .model.chain import CHAIN, THESIS_FOUR_LINK, Coordinates
from .model.dynamics import Model, planar_chain
from .model.params import ChainParams, Link

__version__ = "0.1.0"

__all__ = [
    "planar_chain", "Model", "ChainParams", "Link", "Coordinates", "CHAIN", "THESIS_FOUR_LINK",
    "robots", "UnderwalkError", "ParameterError", "ShapeError", "ConfigError", "__version__",
]
