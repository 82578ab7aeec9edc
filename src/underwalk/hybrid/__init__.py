"""The hybrid simulator: continuous phases under a controller plug-in, guards paired with resets.

=====================  ==================================================================
``PhaseSimulator``     one continuous phase (compiled integrator, guards, event location)
``Guard``              a named zero-crossing function with direction, window and action
``stop_guards``        the guards of a stop rule (foot strike, scuff, phase end, falls)
``Settings``           integrator tolerances and bounds
``walk``, ``Walker``   many steps: phases joined by the impact map and the relabeling
``impact``             the rigid impact map (``underwalk.model.contact.impact``)
``relabel``            the legs swap roles (``underwalk.model.contact.relabel``)
=====================  ==================================================================
"""

from ..model.contact import ImpactResult, impact, relabel
from .guards import EVENT_NAMES, STATUS_CODES, Guard, guard_table, stop_guards
from .phase import PhaseRun, PhaseSimulator, Settings, phase_message
from .status import STATUSES, WALK_STATUSES
from .walk import Walker, WalkResult, WalkStep, walk

__all__ = ["PhaseSimulator", "PhaseRun", "Settings", "phase_message", "Guard", "guard_table", "stop_guards",
           "EVENT_NAMES", "STATUS_CODES", "STATUSES", "WALK_STATUSES", "walk", "Walker", "WalkResult", "WalkStep",
           "impact", "relabel", "ImpactResult"]
