"""Gait design by optimization: impact-invariant Bezier virtual constraints, shooting on the hybrid zero dynamics.

See docs/design.md. :func:`design_gait` returns a :class:`DesignResult`; :func:`write_gait` /
:func:`read_gait` store it as a gait file (TOML) that ``underwalk walk`` and ``underwalk gait`` accept.
"""

from .problem import GaitProblem, Limits, Orbit, RobotSpec, Targets
from .solve import ROBOTS, DesignResult, design_gait, design_sweep

__all__ = ["GaitProblem", "Limits", "Orbit", "RobotSpec", "Targets", "ROBOTS", "DesignResult", "design_gait",
           "design_sweep"]
