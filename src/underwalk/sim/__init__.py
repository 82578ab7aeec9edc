"""Step simulation under virtual-constraint control.

``simulate_step(model, constraints, q0, dq0, gains, stop, t_max)`` and the
prepared ``Simulator`` (for repeated runs), ``Gains`` (thesis reading or pole
placement), ``StopRule`` (the events and what they do), ``StepResult`` (the
trajectory, events, status, metrics). Scenario files: :mod:`underwalk.scenario`.
"""

from .result import STATUSES, Event, StepResult
from .simulate import Gains, Simulator, StopRule, project_velocities, simulate_step

__all__ = ["simulate_step", "Simulator", "Gains", "StopRule", "StepResult", "Event", "STATUSES",
           "project_velocities"]
