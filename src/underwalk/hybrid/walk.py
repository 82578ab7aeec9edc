"""Walking: continuous phases joined by the impact map and the relabeling of the legs.

Each step is one continuous phase (:class:`~underwalk.hybrid.phase.PhaseSimulator`)
that ends at a guard. A foot strike is followed by its reset: the rigid impact
(:func:`underwalk.model.contact.impact`) gives the post-impact velocities, and the
relabeling (:func:`underwalk.model.contact.relabel`) makes the swing leg the new
stance leg; the stance foot advances to where the swing foot struck. Any other
ending stops the walk with that step's status.

Checked at every step (each a status when it fails, :mod:`underwalk.hybrid.status`):
during stance, the ground reaction on the stance foot from the dynamics (normal
force > 0: ``lift_off``; friction ratio <= mu: ``slip``), judged at the stored
integrator points; at each impact, normal impulse >= 0 (``impact_pull``),
``|tangential| <= mu normal`` (``impact_slip``), and the old stance foot leaving
the ground (``no_lift_off``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError
from ..model import contact
from ..model.dynamics import _vec
from .guards import stop_guards
from .phase import PhaseSimulator, Settings, phase_message

__all__ = ["Walker", "WalkStep", "WalkResult", "walk"]


@dataclass(frozen=True)
class WalkStep:
    """One step of a walk (all in the step's own robot coordinates unless said).

    Attributes
    ----------
    index : int
    status : str
        How the step ended: ``foot_strike`` followed by a valid impact, or the failure.
    message : str
    t_start, duration : float
        [s].
    step_length : float
        Swing-foot position at the strike along the ground from the stance foot [m].
    speed : float
        step_length / duration [m/s].
    pre_impact_q, pre_impact_dq : ndarray (n,)
        State at the strike (None if the step did not strike).
    post_impact_q, post_impact_dq : ndarray (n,)
        State after impact and relabeling: the next step's start.
    impulse : ndarray (2,)
        (tangential, normal) impulse at the new stance foot [N s].
    impact_loss : float
        Kinetic energy lost at the impact [J].
    peak_torque : ndarray (m,)
        max |tau| per actuated joint [N m].
    work : float
        Integral of sum |tau_a w_a| over the step [J], ``w = S dq`` the motors' speeds (positive and
        negative work alike).
    cost_of_transport : float
        work / (M g step_length) (dimensionless; nan without a step length).
    min_normal_force, max_friction_ratio : float
        Over the stored points of the stance [N], [-].
    """

    index: int
    status: str
    message: str
    t_start: float
    duration: float
    step_length: float
    speed: float
    pre_impact_q: np.ndarray | None
    pre_impact_dq: np.ndarray | None
    post_impact_q: np.ndarray | None
    post_impact_dq: np.ndarray | None
    impulse: np.ndarray | None
    impact_loss: float
    peak_torque: np.ndarray
    work: float
    cost_of_transport: float
    min_normal_force: float
    max_friction_ratio: float

    def as_dict(self) -> dict:
        def arr(a):
            return None if a is None else [float(v) for v in a]

        return {"index": self.index, "status": self.status, "message": self.message,
                "t_start": self.t_start, "t_end": self.t_start + self.duration, "duration": self.duration,
                "step_length": self.step_length, "speed": self.speed,
                "pre_impact_q": arr(self.pre_impact_q), "pre_impact_dq": arr(self.pre_impact_dq),
                "post_impact_q": arr(self.post_impact_q), "post_impact_dq": arr(self.post_impact_dq),
                "impulse": arr(self.impulse), "impact_loss": self.impact_loss,
                "peak_torque": arr(self.peak_torque), "work": self.work,
                "cost_of_transport": self.cost_of_transport, "min_normal_force": self.min_normal_force,
                "max_friction_ratio": self.max_friction_ratio}


@dataclass
class WalkResult:
    """A walk of many steps.

    Attributes
    ----------
    model : Model
    status : str
        ``completed`` when every requested step ended in a valid strike and impact, else
        the failing step's status.
    message : str
    steps : list of WalkStep
    t : ndarray (N,)
        Time [s], continuous over the walk.
    q, dq : ndarray (n, N)
        States in the robot coordinates of each sample's own step.
    tau : ndarray (m, N)
        Torques of the actuated joints [N m].
    step : ndarray (N,) int
        Step index of each sample.
    stance_foot : ndarray (2, N)
        World position (x, y) of each sample's stance foot [m].
    slope : float
        Ground slope [rad].
    steps_requested : int
    """

    model: object
    status: str
    message: str
    steps: list
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    step: np.ndarray
    stance_foot: np.ndarray
    slope: float
    steps_requested: int
    options: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.status == "completed"

    @property
    def steps_completed(self) -> int:
        """Steps that ended in a valid foot strike and impact."""
        return sum(1 for s in self.steps if s.status == "foot_strike")

    def joint_positions_world(self) -> np.ndarray:
        """World positions of the joints at every sample, (N, n+1, 2) [m]."""
        out = np.empty((self.t.size, self.model.n + 1, 2))
        for j in range(self.t.size):
            out[j] = self.model.joint_positions(self.q[:, j]) + self.stance_foot[:, j]
        return out

    def summary(self) -> dict:
        """JSON-ready numbers: status, steps completed and one entry per step."""
        done = [s for s in self.steps if s.status == "foot_strike"]
        dist = sum(s.step_length for s in done)
        dur = sum(s.duration for s in done)
        return {"status": self.status, "message": self.message, "steps_completed": self.steps_completed,
                "steps_requested": self.steps_requested, "distance": dist, "duration": float(self.t[-1] - self.t[0]),
                "average_speed": dist / dur if dur > 0 else None, "slope": self.slope,
                "steps": [s.as_dict() for s in self.steps]}

    def limit_cycle(self):
        """(theta, dtheta) of every sample: the stance angle q1 and its rate (for the limit-cycle plot)."""
        return self.q[0], self.dq[0]

    def plot(self, kind: str = "film", **kw):
        """Draw the walk (``film``, ``limit_cycle``, ``steps``); see :mod:`underwalk.viz.walk`."""
        from ..viz import walk as vw

        return vw.plot_walk(self, kind=kind, **kw)


class Walker:
    """A prepared walk: plant, controller, stop rule, ground and settings fixed.

    Parameters
    ----------
    plant : Model
        A symmetric walker (its legs swap at every impact).
    controller : Controller
    stop : StopRule
        Guards of each step (``underwalk.sim.StopRule``; the foot strike must be on).
    settings : Settings
    slope : float
        Ground slope [rad], descending in +x.
    mu : float
        Friction coefficient of the ground (``inf``: no friction checks).
    t_max : float
        Time limit of one step [s].
    check_stance : bool
        Judge the stance ground reaction (``lift_off``, ``slip``).
    switch : {"foot_strike", "phase_end"}
        What ends a step and triggers the impact: the swing foot striking the ground
        (the default), or the phase variable reaching ``stop.phase_end`` (walkers whose
        gait is designed with both feet on the ground at that phase, e.g. the three-link
        walker of Westervelt et al. 2007, whose swing foot may graze the ground mid-step).
    phase : object, optional
        What runs each step's continuous phase: anything with
        ``run(q0, dq0, t_max, t0) -> PhaseRun`` (default: a :class:`PhaseSimulator`
        of ``plant``, ``controller``, the stop rule's guards, ``settings`` and ``slope``;
        a sampled-data loop plugs in here).
    """

    def __init__(self, plant, controller, stop, settings: Settings | None = None, *, slope: float = 0.0,
                 mu: float = math.inf, t_max: float = 2.0, check_stance: bool = True, phase=None,
                 switch: str = "foot_strike"):
        if switch not in ("foot_strike", "phase_end"):
            raise ParameterError(f"switch = {switch!r}: 'foot_strike' or 'phase_end' (what ends a step)")
        if switch == "foot_strike" and not stop.foot_strike:
            raise ParameterError("walking needs stop.foot_strike = true (each step ends at a foot strike),"
                                 " or switch = 'phase_end' with stop.phase_end")
        if switch == "phase_end" and stop.phase_end is None:
            raise ParameterError("switch = 'phase_end' needs stop.phase_end (the phase at which the step ends)")
        self.switch = switch
        if not (mu > 0):
            raise ParameterError(f"mu = {mu!r}: the friction coefficient must be > 0 (inf: unlimited)")
        if not (math.isfinite(t_max) and t_max > 0):
            raise ParameterError(f"t_max = {t_max!r} s: the time limit of one step must be finite and > 0")
        if not contact.is_symmetric(plant):
            raise ParameterError(f"{plant.name}: walking needs a symmetric walker (the legs swap at each impact)")
        self.plant, self.controller, self.stop = plant, controller, stop
        self.settings = settings or Settings(max_velocity=float(stop.max_velocity),
                                             singular_tol=float(stop.singular_tol))
        self.slope, self.mu, self.t_max, self.check_stance = float(slope), float(mu), float(t_max), check_stance
        self.phase = phase if phase is not None else PhaseSimulator(plant, controller, stop_guards(plant, stop),
                                                                    self.settings, slope=slope)
        self.total_mass = float(sum(lk.mass for lk in plant.params.links))

    def run(self, q0, dq0, steps: int) -> WalkResult:
        """Walk ``steps`` steps from ``(q0, dq0)`` (robot coordinates of the first stance leg)."""
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or not 1 <= steps <= 1_000_000:
            raise ParameterError(f"steps = {steps!r}: an int in 1..1,000,000")
        model = self.plant
        n = model.n
        q = _vec(q0, n, "q0")
        dq = _vec(dq0, n, "dq0")
        cg, sg = math.cos(self.slope), math.sin(self.slope)
        foot = np.zeros(2)
        t0 = 0.0
        out_steps: list[WalkStep] = []
        chunks = []
        status, message = "completed", f"walked {steps} steps"
        for k in range(int(steps)):
            run = self.phase.run(q, dq, t0 + self.t_max, t0)
            st, msg = run.status, ""
            npts = run.t.size
            cut = npts
            fn_min, fr_max = math.nan, math.nan
            if self.check_stance and npts:
                with np.errstate(all="ignore"):
                    F = contact.ground_reaction_along(model, run.x[:n], run.x[n:], run.ddq, self.slope)
                    ratio = np.abs(F[0]) / F[1]
                # judged where the state is finite: a phase that diverged ends with its own status
                ok = np.isfinite(F).all(axis=0)
                fn_min = float(F[1][ok].min()) if ok.any() else math.nan
                bad_n = np.flatnonzero(ok & (F[1] <= 0.0))
                bad_f = (np.flatnonzero(ok & (F[1] > 0) & ~(ratio <= self.mu)) if math.isfinite(self.mu)
                         else np.array([], int))
                pos = ok & (F[1] > 0)
                fr_max = float(ratio[pos].max()) if pos.any() else math.inf
                first = min(bad_n[0] if bad_n.size else npts, bad_f[0] if bad_f.size else npts)
                if first < npts:
                    cut = first + 1
                    tb = float(run.t[first])
                    if bad_n.size and bad_n[0] == first:
                        st = "lift_off"
                        msg = (f"step {k}: the ground's normal force on the stance foot fell to {F[1, first]:.4g} N"
                               f" at t = {tb:.6f} s: the foot would leave the ground")
                    else:
                        st = "slip"
                        msg = (f"step {k}: the friction ratio |Ft/Fn| = {ratio[first]:.4g} exceeded mu = {self.mu:g}"
                               f" at t = {tb:.6f} s")
            t = run.t[:cut]
            x = run.x[:, :cut]
            tau = run.tau[:, :cut]
            xe = x[:, -1]
            dur = float(t[-1] - t[0])
            # work of the motors (torque times motor speed S dq) and peak torques over the step
            act = list(model.actuated_indices)
            speed = model.motor_matrix() @ x[n:] if model.has_motor_map else x[n:][act]
            power = np.abs(tau * speed).sum(axis=0) if act else np.zeros(t.size)
            work = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t))) if t.size > 1 else 0.0
            peak = np.abs(tau).max(axis=1) if tau.size else np.zeros(model.m)
            pre_q = pre_dq = post_q = post_dq = imp = None
            loss = math.nan
            length = math.nan
            if st == self.switch:
                st = "foot_strike"           # the step ended at its switching event: the impact follows
                pre_q, pre_dq = xe[:n].copy(), xe[n:].copy()
                sw = model.foot_position(pre_q)
                length = float(sw[0] * cg - sw[1] * sg)
                res = contact.impact(model, pre_q, pre_dq, slope=self.slope)
                imp = res.impulse
                loss = float(res.energy_loss)
                lift = res.lift_off_velocity[0] * sg + res.lift_off_velocity[1] * cg
                if not imp[1] >= 0.0:
                    st = "impact_pull"
                    msg = f"step {k}: at the impact the normal impulse is {imp[1]:.4g} N s < 0 (the ground would pull)"
                elif math.isfinite(self.mu) and abs(imp[0]) > self.mu * imp[1]:
                    st = "impact_slip"
                    msg = (f"step {k}: at the impact |Ft| = {abs(imp[0]):.4g} N s exceeds mu Fn ="
                           f" {self.mu * imp[1]:.4g} N s")
                elif not lift > 0.0:
                    st = "no_lift_off"
                    msg = (f"step {k}: after the impact the old stance foot moves at {lift:.4g} m/s normal to the"
                           " ground: it does not lift off")
                else:
                    post_q, post_dq = contact.relabel(model, pre_q, res.dq)
            elif not msg:
                msg = f"step {k}: {phase_message(run, self.settings)}"
            speed = length / dur if (dur > 0 and math.isfinite(length)) else math.nan
            cot = work / (self.total_mass * model.params.gravity * length) if length and length > 0 else math.nan
            out_steps.append(WalkStep(k, st, msg, float(t[0]), dur, length, speed, pre_q, pre_dq, post_q, post_dq,
                                      imp, loss, peak, work, cot, fn_min, fr_max))
            chunks.append((t, x, tau, np.full(t.size, k), np.repeat(foot[:, None], t.size, axis=1)))
            if st != "foot_strike" or post_q is None:
                status, message = st, msg or f"step {k} ended with {st}"
                break
            # the stance foot advances to where the swing foot struck
            foot = foot + sw
            q, dq = post_q, post_dq
            t0 = float(t[-1])
        T = np.concatenate([c[0] for c in chunks])
        X = np.concatenate([c[1] for c in chunks], axis=1)
        return WalkResult(model, status, message, out_steps, T, X[:n].copy(), X[n:].copy(),
                          np.concatenate([c[2] for c in chunks], axis=1), np.concatenate([c[3] for c in chunks]),
                          np.concatenate([c[4] for c in chunks], axis=1), self.slope, int(steps),
                          {"mu": self.mu, "t_max": self.t_max, "controller": self.controller.name})


def walk(plant, controller, q0, dq0, *, stop, steps: int = 10, settings: Settings | None = None,
         slope: float = 0.0, mu: float = math.inf, t_max: float = 2.0, check_stance: bool = True,
         switch: str = "foot_strike") -> WalkResult:
    """Walk ``steps`` steps from ``(q0, dq0)``: phases joined by impact and relabeling.

    Parameters as in :class:`Walker` (``stop``: a ``StopRule``). Returns a
    :class:`WalkResult` (always, with a status).
    """
    return Walker(plant, controller, stop, settings, slope=slope, mu=mu, t_max=t_max,
                  check_stance=check_stance, switch=switch).run(q0, dq0, steps)
