"""Guards: named zero-crossing functions with a direction and an activity condition,
each paired with what happens when it fires (stop the phase with a status, or record an
event and go on). The resets that follow a stopping guard (the impact map and the
relabeling of the legs) are applied by :func:`underwalk.hybrid.walk`.

The compiled integrator evaluates guards from a table (``_integrator_template.py``,
``GK_*`` columns); :func:`guard_table` builds it from :class:`Guard` objects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

__all__ = ["Guard", "guard_table", "stop_guards", "EVENT_NAMES", "STATUS_CODES"]

_KINDS = {"foot_height": 0, "phase": 1, "joint_height": 2, "phase_rate": 3}
_ACTIONS = {"off": 0, "stop": 1, "record": 2}
_WINDOWS = {"always": 0, "ahead_down": 1, "behind": 2}

#: status codes of the compiled integrator (``ST_*`` in the template) -> status names
STATUS_CODES = {1: "foot_strike", 2: "phase_end", 3: "scuff", 4: "fall", 5: "time_limit", 6: "diverged",
                7: "singular", 8: "diverged", 9: "diverged", 10: "diverged", 11: "diverged"}
_STATUS_OF = {"foot_strike": 1, "phase_end": 2, "scuff": 3, "fall": 4}
#: event codes -> names
EVENT_NAMES = {1: "foot_strike", 2: "scuff", 3: "scuff_end", 4: "phase_end", 5: "fall_hip", 6: "fall_reverse"}
_EVENT_OF = {v: k for k, v in EVENT_NAMES.items()}


@dataclass(frozen=True)
class Guard:
    """One guard of a continuous phase.

    Parameters
    ----------
    name : str
        The event it records (``foot_strike``, ``scuff``, ``scuff_end``, ``phase_end``,
        ``fall_hip``, ``fall_reverse``).
    kind : {"foot_height", "phase", "joint_height", "phase_rate"}
        The function: swing-foot height above the ground line [m], ``theta = c . q`` [rad],
        height of ``joint`` above the ground line [m], ``c . dq`` [rad/s]; minus ``offset``.
    direction : {-1, +1}
        Fires when the value falls (-1) or rises (+1) through zero.
    action : {"stop", "record", "off"}
    status : str
        The phase's status when the guard stops it.
    offset : float
    window : {"always", "ahead_down", "behind"}
        Activity condition at the root: always; the swing foot at least ``distance``
        ahead along the ground and moving toward it; or less than ``distance`` ahead.
    distance : float
        [m], for the window.
    joint : int
        Joint index for ``joint_height`` (0 = stance foot).
    at_start : {0, 1, 2}
        1: a start already below zero (guard active) fires at t = 0; 2: the same, with the
        activity judged by "behind the strike window".
    """

    name: str
    kind: str
    direction: int = -1
    action: str = "stop"
    status: str = ""
    offset: float = 0.0
    window: str = "always"
    distance: float = 0.0
    joint: int = 0
    at_start: int = 0

    def __post_init__(self) -> None:
        if self.name not in _EVENT_OF:
            raise ParameterError(f"guard name {self.name!r}: one of {', '.join(_EVENT_OF)}")
        if self.kind not in _KINDS:
            raise ParameterError(f"guard {self.name}: kind {self.kind!r}: one of {', '.join(_KINDS)}")
        if self.direction not in (-1, 1):
            raise ParameterError(f"guard {self.name}: direction {self.direction!r}: -1 or +1")
        if self.action not in _ACTIONS:
            raise ParameterError(f"guard {self.name}: action {self.action!r}: one of {', '.join(_ACTIONS)}")
        if self.action == "stop" and self.status not in _STATUS_OF:
            raise ParameterError(f"guard {self.name}: status {self.status!r}: one of {', '.join(_STATUS_OF)}")
        if self.window not in _WINDOWS:
            raise ParameterError(f"guard {self.name}: window {self.window!r}: one of {', '.join(_WINDOWS)}")
        for nm in ("offset", "distance"):
            if not math.isfinite(getattr(self, nm)):
                raise ParameterError(f"guard {self.name}: {nm} = {getattr(self, nm)!r}: must be finite")


def guard_table(guards) -> tuple[np.ndarray, np.ndarray]:
    """The compiled integrator's guard arrays ``(gk (G, 8) int64, gp (G, 2) float64)``."""
    gk = np.zeros((max(1, len(guards)), 8), dtype=np.int64)
    gp = np.zeros((max(1, len(guards)), 2))
    for i, g in enumerate(guards):
        gk[i] = (_KINDS[g.kind], g.direction, _ACTIONS[g.action], g.joint, _EVENT_OF[g.name],
                 _STATUS_OF.get(g.status, 0), _WINDOWS[g.window], g.at_start)
        gp[i] = (g.offset, g.distance)
    return gk, gp


def hip_joint(model) -> int:
    """Index of the hip joint in ``joint_positions`` (the 4-link's p_2, a 2-link's p_1)."""
    return int(getattr(model, "hip_joint", 2 if model.n >= 3 else 1))


def stop_guards(model, stop) -> list[Guard]:
    """The guards of a step under a stop rule (``underwalk.sim.StopRule``).

    The foot strike fires when the swing foot comes down to ``strike_tolerance``
    above the ground at least ``strike_distance`` ahead of the stance foot; a
    ground crossing outside that window is a scuff (stop, record, or ignore);
    ``phase_end``, ``hip_min`` and ``q1_reverse`` (the phase variable turning back)
    end the step too.
    """
    out = []
    if stop.foot_strike:
        out.append(Guard("foot_strike", "foot_height", -1, "stop", "foot_strike", stop.strike_tolerance,
                         "ahead_down", stop.strike_distance))
    if stop.scuff != "ignore":
        action = "stop" if stop.scuff == "stop" else "record"
        out.append(Guard("scuff", "foot_height", -1, action, "scuff", 0.0,
                         "behind" if stop.foot_strike else "always", stop.strike_distance, at_start=2))
        if stop.scuff == "continue":
            out.append(Guard("scuff_end", "foot_height", +1, "record", "", 0.0))
    if stop.phase_end is not None:
        out.append(Guard("phase_end", "phase", +1, "stop", "phase_end", float(stop.phase_end)))
    if stop.hip_min is not None:
        # a start with the hip already below hip_min is a fall at t = 0 (it cannot cross from above)
        out.append(Guard("fall_hip", "joint_height", -1, "stop", "fall", float(stop.hip_min),
                         joint=hip_joint(model), at_start=1))
    if stop.q1_reverse:
        out.append(Guard("fall_reverse", "phase_rate", -1, "stop", "fall"))
    return out
