"""The result of a simulated step: trajectory, events, status and metrics."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..hybrid._metrics import clearance_of, effort_of
from ..hybrid.status import STATUSES  # the one status vocabulary (re-exported here)

__all__ = ["Event", "StepResult", "STATUSES"]


@dataclass(frozen=True)
class Event:
    """Something that happened during a step.

    Attributes
    ----------
    name : str
        ``foot_strike``, ``scuff``, ``scuff_end``, ``phase_end``, ``fall_hip``, ``fall_reverse``.
    t : float
        Time [s].
    x : ndarray (2n,)
        State ``[q, dq]`` at the event.
    """

    name: str
    t: float
    x: np.ndarray

    def as_dict(self, names) -> dict:
        n = len(names)
        return {"name": self.name, "t": self.t,
                "q": dict(zip(names, self.x[:n].tolist())),
                "dq": dict(zip(names, self.x[n:].tolist()))}


@dataclass
class StepResult:
    """One simulated step.

    Attributes
    ----------
    model : Model
        The plant.
    t : ndarray (N,)
        Times of the accepted integrator steps (and of a terminal event) [s].
    x : ndarray (2n, N)
        States ``[q; dq]``, state-major, robot coordinates [rad, rad/s].
    tau : ndarray (m, N)
        Motor torques of the actuated joints [N m].
    error, derror : ndarray (k, N)
        Constraint errors ``q_a - Phi_a(q1)`` [rad] and ``dq_a - Phi_a' dq1`` [rad/s].
    decoupling : ndarray (N,)
        ``d11 + d1a . Phi'`` along the step (the controller is singular where it vanishes).
    events : list of Event
    status, message : str
        Why the step ended (one of :data:`STATUSES`) and a sentence for people.
    label : str
        Name of the run.
    target_end : ndarray (n,) or None
        The end posture the step aims at (for the misalignment metric).
    stats : dict
        Integrator counters: ``nfev``, ``accepted``, ``rejected``.
    error_names : list of str
    options : dict
        What the run was asked to do (scenario, gains, stop rule).
    """

    model: object
    t: np.ndarray
    x: np.ndarray
    tau: np.ndarray
    error: np.ndarray
    derror: np.ndarray
    decoupling: np.ndarray
    events: list
    status: str
    message: str
    label: str = ""
    target_end: np.ndarray | None = None
    stats: dict = field(default_factory=dict)
    error_names: list = field(default_factory=list)
    options: dict = field(default_factory=dict)
    strike_distance: float = 0.05

    @property
    def n(self) -> int:
        return self.model.n

    @property
    def q(self) -> np.ndarray:
        """(n, N) angles [rad]."""
        return self.x[: self.n]

    @property
    def dq(self) -> np.ndarray:
        """(n, N) velocities [rad/s]."""
        return self.x[self.n:]

    @property
    def success(self) -> bool:
        """A step that ended as intended: foot strike or phase end."""
        return self.status in ("foot_strike", "phase_end")

    @property
    def t_end(self) -> float:
        return float(self.t[-1])

    def foot_path(self) -> np.ndarray:
        """Swing-foot positions along the step, (2, N) [m]."""
        # the model's compiled loop over the stored states (the raw kernel: a state is what the integrator
        # stored, checked already), the same numbers as foot_position at each of them
        out = np.empty((2, self.t.size))
        self.model.kernels.foot_path_into(np.ascontiguousarray(self.q.T), self.model.p, out)
        return out

    def metrics(self) -> dict:
        """Step length and duration, end misalignment, clearance, torques, effort, velocities.

        ``min_clearance`` is the lowest swing-foot height in mid-swing: at least
        the strike distance ahead of where the foot started and not yet in the
        strike window. ``effort`` is the integral of the summed squared torques
        [N^2 m^2 s] by the trapezoidal rule on the integrator's steps. Both are
        computed by the compiled functions the batch uses (:mod:`underwalk.hybrid._metrics`),
        so a batch run's metrics equal the single run's bit for bit.
        ``misalignment`` is the end posture minus the target end posture [rad].
        """
        names = list(self.model.coords.names)
        foot = self.foot_path()
        n = self.n
        out = {
            "t_end": self.t_end,
            "step_duration": self.t_end,
            "step_length": float(foot[0, -1]),
            "foot_height_end": float(foot[1, -1]),
        }
        # mid-swing: farther than the strike distance from where the foot lifted off, and not
        # yet in the strike window (the foot starts and ends at the ground by design)
        fx = np.ascontiguousarray(foot[0])
        best, j = clearance_of(fx, np.ascontiguousarray(foot[1]), fx.size, float(self.strike_distance))
        if j >= 0:
            j = int(j)
            out["min_clearance"] = float(best)
            out["min_clearance_at"] = {"t": float(self.t[j]), "x": float(foot[0, j]),
                                       "q1": float(self.q[0, j])}
        else:
            out["min_clearance"] = None
            out["min_clearance_at"] = None
        if self.target_end is not None:
            mis = self.q[:, -1] - self.target_end
            out["misalignment"] = dict(zip(names, mis.tolist()))
            out["misalignment_max"] = float(np.abs(mis).max())
        else:
            out["misalignment"] = None
            out["misalignment_max"] = None
        act = [names[i] for i in self.model.actuated_indices]
        if self.tau.size:
            out["peak_torque"] = dict(zip(act, np.abs(self.tau).max(axis=1).tolist()))
            tau = np.ascontiguousarray(self.tau, dtype=np.float64)
            out["effort"] = float(effort_of(np.ascontiguousarray(self.t, dtype=np.float64), tau, self.t.size))
        else:
            out["peak_torque"] = {}
            out["effort"] = 0.0
        out["peak_velocity"] = dict(zip(names, np.abs(self.dq).max(axis=1).tolist()))
        if self.error.size:
            out["final_error"] = dict(zip(self.error_names, self.error[:, -1].tolist()))
        out["scuffs"] = [e.t for e in self.events if e.name == "scuff"]
        del n
        return out

    def summary(self) -> dict:
        """A JSON-ready summary: status, message, and the metrics."""
        d = {"label": self.label, "status": self.status, "message": self.message,
             "success": self.success}
        d.update(self.metrics())
        d["events"] = [e.as_dict(self.model.coords.names) for e in self.events]
        d["integrator"] = dict(self.stats)
        return d

    def plot(self, **kw):
        """Overview figure (delegates to :func:`underwalk.viz.plot_overview`)."""
        from ..viz import plot_overview

        return plot_overview(self, **kw)
