"""Periodic gaits and their stability: Poincare maps, basins, bifurcations, hybrid zero dynamics.

=============================  ================================================================
``fixed_point``                period-one gait by Newton on the post-impact section, multipliers
``jacobian``                   the step map's Jacobian on the section (central differences)
``basin``                      grid of perturbations of a gait, the share that keeps walking
``bifurcation``                a parameter sweep following the attractor (period doubling)
``restricted_map``             the restricted Poincare map on the hybrid zero dynamics (WGK 2003)
``impact_invariant_bezier``    Bezier constraints made impact invariant
``walker_step_map``            the step map of an ``underwalk.hybrid`` walk
=============================  ================================================================

Everything works on a step-to-step map (:class:`~underwalk.analysis.poincare.StepMap`),
whatever produces it.
"""

from .basin import Basin, basin
from .bifurcation import Bifurcation, bifurcation
from .hzd import RestrictedMap, ZeroDynamics, impact_invariant_bezier, restricted_map
from .poincare import FixedPoint, MapJacobian, Section, StepMap, fixed_point, foot_height_section, jacobian, walker_step_map

__all__ = ["FixedPoint", "MapJacobian", "Section", "StepMap", "fixed_point", "foot_height_section", "jacobian",
           "walker_step_map", "Basin", "basin", "Bifurcation", "bifurcation", "RestrictedMap", "ZeroDynamics",
           "restricted_map", "impact_invariant_bezier"]
