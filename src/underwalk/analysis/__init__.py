"""Periodic gaits and their stability: Poincare maps, basins, bifurcations, hybrid zero dynamics.

The analysis layer sits above the hybrid simulator: everything here works on a
step-to-step map (:class:`~underwalk.analysis.poincare.StepMap`), whatever
produces it.
"""

from .poincare import FixedPoint, MapJacobian, Section, StepMap, fixed_point, foot_height_section, jacobian

__all__ = ["FixedPoint", "MapJacobian", "Section", "StepMap", "fixed_point", "foot_height_section", "jacobian"]
