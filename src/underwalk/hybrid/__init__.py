"""The hybrid simulator: continuous phases under a controller plug-in, guards paired with resets.

=====================  ==================================================================
``PhaseSimulator``     one continuous phase (compiled integrator, guards, event location)
``Guard``              a named zero-crossing function with direction, window and action
``stop_guards``        the guards of a stop rule (foot strike, scuff, phase end, falls)
``Settings``           integrator tolerances and bounds
=====================  ==================================================================
"""

from .guards import EVENT_NAMES, STATUS_CODES, Guard, guard_table, stop_guards
from .phase import PhaseRun, PhaseSimulator, Settings

__all__ = ["PhaseSimulator", "PhaseRun", "Settings", "Guard", "guard_table", "stop_guards", "EVENT_NAMES",
           "STATUS_CODES"]
