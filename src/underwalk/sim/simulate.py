"""Simulate one step of a walker under virtual-constraint control, compiled end to end.

The plant is the full model driven by the controller's torques (not a
closed-loop shortcut); the controller may use another parameter vector than
the plant (``controller_model``), which is how model mismatch is studied.

Integrator: Dormand-Prince 5(4) with Shampine's dense output and the step
size control of scipy's RK45, written in numba so that no Python runs per
step. Events are located on the dense output (Illinois root finding).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .. import _validate as V
from ..errors import ParameterError
from .result import Event, StepResult

__all__ = ["Gains", "StopRule", "Simulator", "simulate_step", "project_velocities"]

_STATUS = {1: "foot_strike", 2: "phase_end", 3: "scuff", 4: "fall", 5: "time_limit",
           6: "diverged", 7: "singular", 8: "diverged"}
_EVENTS = {1: "foot_strike", 2: "scuff", 3: "scuff_end", 4: "phase_end", 5: "fall_hip",
           6: "fall_reverse"}


@dataclass(frozen=True)
class Gains:
    """Error-dynamics gains per constraint: ``e'' + k2 e' + k1 e = 0`` (thesis 4.3).

    Use :meth:`thesis` for the thesis's "gain K" (``k1 = k2 = K``, notes
    section 4) and :meth:`poles` for a natural frequency and damping, which the
    docs recommend: with ``k1 = k2 = K`` the slow pole sits near -1 1/s for any
    large K, so errors decay over about a second while a step lasts 0.1-0.2 s.
    """

    k1: tuple
    k2: tuple

    def __post_init__(self) -> None:
        k1 = _gain_tuple(self.k1, "gains.k1")
        k2 = _gain_tuple(self.k2, "gains.k2")
        if len(k1) != len(k2):
            raise ParameterError(f"gains: k1 has {len(k1)} entries, k2 has {len(k2)}")
        object.__setattr__(self, "k1", k1)
        object.__setattr__(self, "k2", k2)

    @classmethod
    def thesis(cls, K: float, k: int = 3) -> Gains:
        """The thesis's "gain K": ``k1 = k2 = K`` for each of ``k`` constraints."""
        K = V.number(K, "gain K", lo=0.0)
        k = V.integer(k, "gains: k", lo=1)
        return cls((K,) * k, (K,) * k)

    @classmethod
    def poles(cls, omega: float, zeta: float = 1.0, k: int = 3) -> Gains:
        """Natural frequency ``omega`` [rad/s] and damping ``zeta``: ``k1 = omega^2``, ``k2 = 2 zeta omega``."""
        omega = V.number(omega, "poles: omega", lo=0.0, lo_open=True, unit="rad/s")
        zeta = V.number(zeta, "poles: zeta", lo=0.0)
        k = V.integer(k, "poles: k", lo=1)
        return cls((omega * omega,) * k, (2 * zeta * omega,) * k)

    def resized(self, k: int) -> Gains:
        if len(self.k1) == k:
            return self
        if len(set(self.k1)) == 1 and len(set(self.k2)) == 1:   # the same gain for every joint
            return Gains(self.k1[:1] * k, self.k2[:1] * k)
        raise ParameterError(f"gains k1, k2 have {len(self.k1)} entries but there are {k} constraints"
                             " (one per actuated joint; or give one value for all)")


@dataclass(frozen=True)
class StopRule:
    """When a step ends (each ending gets its own status).

    Parameters
    ----------
    foot_strike : bool
        Stop when the swing foot comes down to ``strike_tolerance`` above the
        ground at least ``strike_distance`` ahead of the stance foot (the
        thesis's "stop by position").
    strike_tolerance : float
        [m], >= 0. Thesis scenarios: 0.
    strike_distance : float
        [m]. Thesis scenarios: 0.05.
    scuff : {"stop", "continue", "ignore"}
        What a ground crossing outside the strike window does: end the step
        with status ``scuff``, or record an event and go on, or nothing.
    phase_end : float or None
        Stop when q1 reaches this value [rad].
    hip_min : float or None
        ``fall`` when the hip drops below this height [m].
    q1_reverse : bool
        ``fall`` when dq1 changes sign from + to - (q1 turning back).
    max_velocity : float
        ``diverged`` when any |dq| exceeds this [rad/s].
    singular_tol : float
        ``singular`` when ``|d11 + d1a.Phi'| < singular_tol * d11``.
    """

    foot_strike: bool = True
    strike_tolerance: float = 0.0
    strike_distance: float = 0.05
    scuff: str = "stop"
    phase_end: float | None = None
    hip_min: float | None = None
    q1_reverse: bool = True
    max_velocity: float = 200.0
    singular_tol: float = 1e-6

    def __post_init__(self) -> None:
        w = "stop."
        for name in ("foot_strike", "q1_reverse"):
            object.__setattr__(self, name, V.flag(getattr(self, name), w + name))
        V.choice(self.scuff, w + "scuff", ("stop", "continue", "ignore"))
        checked = {
            "strike_tolerance": V.number(self.strike_tolerance, w + "strike_tolerance", lo=0.0, unit="m"),
            "strike_distance": V.number(self.strike_distance, w + "strike_distance", lo=0.0, unit="m"),
            "max_velocity": V.number(self.max_velocity, w + "max_velocity", lo=0.0, lo_open=True, unit="rad/s"),
            "singular_tol": V.number(self.singular_tol, w + "singular_tol", lo=0.0),
        }
        if self.phase_end is not None:
            checked["phase_end"] = V.number(self.phase_end, w + "phase_end", unit="rad")
        if self.hip_min is not None:
            checked["hip_min"] = V.number(self.hip_min, w + "hip_min", lo=0.0, unit="m")
        for name, v in checked.items():
            object.__setattr__(self, name, v)

    def config(self) -> np.ndarray:
        return np.array([
            1.0 if self.foot_strike else 0.0,
            self.strike_tolerance,
            self.strike_distance,
            {"ignore": 0.0, "stop": 1.0, "continue": 2.0}[self.scuff],
            0.0 if self.phase_end is None else 1.0,
            0.0 if self.phase_end is None else float(self.phase_end),
            math.nan if self.hip_min is None else float(self.hip_min),
            1.0 if self.q1_reverse else 0.0,
            float(self.max_velocity),
            float(self.singular_tol),
        ])


def _gain_tuple(values, what: str) -> tuple:
    """Gains as a tuple of real, finite, non-negative floats within the ``gain`` bound (limits.py)."""
    from .. import limits

    if isinstance(values, (str, bytes, dict)) or values is None:
        raise ParameterError(f"{what} = {V.show(values)}: must be a number or a list of numbers")
    arr = np.atleast_1d(np.asarray(values, dtype=object))
    if arr.ndim != 1 or arr.size == 0:
        raise ParameterError(f"{what} = {V.show(values)}: must be a flat, non-empty list of numbers")
    out = tuple(V.number(v, f"{what}[{i}]", lo=0.0) for i, v in enumerate(arr))
    for i, v in enumerate(out):
        limits.check("gain", v, f"{what}[{i}] = {v:g}")
    return out


def _constraint_arrays(model, constraints):
    idx = np.array(constraints.indices, dtype=np.int64)
    if tuple(idx) != tuple(model.actuated_indices):
        raise ParameterError(
            f"constraints {constraints.name!r} constrain coordinates {tuple(int(i) for i in idx)}"
            f" but {model.name} actuates {model.actuated_indices}: one constraint per actuated joint")
    br, nbr, cf = constraints.packed()
    return idx, np.ascontiguousarray(br, dtype=np.float64), np.ascontiguousarray(nbr, dtype=np.int64), \
        np.ascontiguousarray(cf, dtype=np.float64)


def project_velocities(constraints, q, dq) -> np.ndarray:
    """Velocities on the constraint manifold: ``dq_a = Phi_a'(q1) dq1``, dq1 kept."""
    dq = np.array(dq, dtype=float)
    _, dphi, _ = constraints.evaluate(float(q[0]))
    for a, j in enumerate(constraints.indices):
        dq[j] = dphi[a] * dq[0]
    return dq


def _message(status, t, stop, x, n, stats, t_max, last_event="", gains=None):
    if status == "foot_strike":
        return f"foot strike at t = {t:.6f} s"
    if status == "phase_end":
        return f"q1 reached {stop.phase_end:g} rad at t = {t:.6f} s"
    if status == "scuff":
        return (f"the swing foot went below the ground at t = {t:.6f} s, before the strike window"
                f" (x < {stop.strike_distance:g} m); try other constraint functions or scuff = 'continue'")
    if status == "fall":
        if last_event == "fall_hip":
            return f"the walker fell at t = {t:.6f} s: the hip dropped below hip_min = {stop.hip_min:g} m"
        return (f"the walker fell at t = {t:.6f} s: q1 turned back (dq1 changed sign); try a larger dq1"
                " or set stop.q1_reverse = false")
    if status == "time_limit":
        return f"time limit t_max = {t_max:g} s reached before the step ended"
    if status == "singular":
        return (f"the decoupling term d11 + d1a.Phi' vanished near q1 = {x[0]:.6f} rad at t = {t:.6f} s:"
                " the constraints cannot be enforced there")
    if stats.get("non_finite"):
        return (f"diverged at t = {t:.6f} s: the controller's torques became non-finite (overflow) at"
                f" max |dq| = {float(np.abs(x[n:]).max()):.4g} rad/s; check the gains and the initial state")
    finite = bool(np.all(np.isfinite(x)))
    vmax = float(np.abs(x[n:]).max()) if finite else math.inf
    if stats.get("step_limit"):
        head = f"stopped after {stats['accepted']} steps at t = {t:.6f} s (max_points reached): "
        if gains is not None and max(max(gains.k2), math.sqrt(max(gains.k1))) > 1e4:
            return head + (f"the gains (k1 up to {max(gains.k1):.3g}, k2 up to {max(gains.k2):.3g}) make the"
                           " error dynamics too stiff for an explicit integrator; lower them")
        return head + "the motion is too fast or stiff; try a shorter t_max or a larger max_points"
    if t == 0.0 and finite and vmax > stop.max_velocity:
        return (f"the initial state already exceeds max_velocity = {stop.max_velocity:g} rad/s"
                f" (max |dq0| = {vmax:.4g})")
    if not finite:
        bad = [("q" if i < n else "dq") + str(i % n + 1) for i in np.flatnonzero(~np.isfinite(x))]
        return (f"diverged at t = {t:.6f} s: the state is no longer finite ({', '.join(bad[:4])}"
                f"{', ...' if len(bad) > 4 else ''} = {x[np.flatnonzero(~np.isfinite(x))[0]]!r})")
    if vmax > stop.max_velocity:
        return (f"diverged at t = {t:.6f} s: max |dq| = {vmax:.4g} rad/s exceeds max_velocity ="
                f" {stop.max_velocity:g} (the thesis's 'velocities go to infinity')")
    return f"diverged at t = {t:.6f} s: the step size collapsed (max |dq| = {vmax:.4g} rad/s)"


class Simulator:
    """A prepared step simulation: model, constraints, gains and stop rule fixed.

    Preparing packs the constraints and compiles (or loads) the simulator
    once; :meth:`run` then costs the integration and little else, which is
    what sweeps and ``--repeat`` timings use. Parameters as in
    :func:`simulate_step`. The step is one continuous phase of the hybrid
    simulator (:class:`underwalk.hybrid.PhaseSimulator`) with the
    virtual-constraint controller (:class:`underwalk.control.VirtualConstraintController`)
    and the stop rule's guards (:func:`underwalk.hybrid.stop_guards`).
    """

    def __init__(self, model, constraints, gains: Gains, stop: StopRule | None = None,
                 t_max: float = 1.0, rtol: float = 1e-9, atol: float = 1e-9, max_step: float = 2e-3,
                 controller_model=None, max_points: int = 200_000, phase=None, slope: float = 0.0,
                 finite_time=None, method: str = "auto"):
        from ..control import VirtualConstraintController
        from ..hybrid import PhaseSimulator, Settings, stop_guards

        stop = stop or StopRule()
        if not (t_max > 0 and math.isfinite(t_max)):
            raise ParameterError(f"t_max = {t_max!r} s: must be finite and > 0")
        for nm, v in (("rtol", rtol), ("atol", atol), ("max_step", max_step)):
            if not (v > 0 and math.isfinite(v)):
                raise ParameterError(f"{nm} = {v!r}: must be finite and > 0")
        ctrl = controller_model or model
        if ctrl.kernel_path != model.kernel_path:
            raise ParameterError("controller_model must have the same structure as the plant")
        self.model, self.controller_model, self.constraints = model, ctrl, constraints
        self.idx, self.br, self.nbr, self.cf = _constraint_arrays(model, constraints)
        self.gains = gains.resized(self.idx.size)
        self.k1 = np.array(self.gains.k1)
        self.k2 = np.array(self.gains.k2)
        self.stop = stop
        self.t_max, self.rtol, self.atol, self.max_step = float(t_max), float(rtol), float(atol), float(max_step)
        self.max_points = int(max_points)
        self.controller = VirtualConstraintController(ctrl, constraints, self.gains, phase=phase,
                                                      finite_time=finite_time)
        self.settings = Settings(rtol=self.rtol, atol=self.atol, max_step=self.max_step, max_points=self.max_points,
                                 max_velocity=float(stop.max_velocity), singular_tol=float(stop.singular_tol),
                                 method=method)
        self.phase = PhaseSimulator(model, self.controller, stop_guards(model, stop), self.settings, slope=slope)
        self.same = self.phase.same
        # what the run was asked to do, built once (dataclasses.asdict costs ~0.3 ms a call)
        self._options = {"gains": asdict(self.gains), "stop": asdict(self.stop), "t_max": self.t_max,
                         "rtol": self.rtol, "atol": self.atol, "constraints": self.constraints.name}

    def integrate(self, x0):
        """The raw compiled call: returns the phase integrator's output tuple."""
        return self.phase.integrate(x0, 0.0, self.t_max)

    def run(self, q0, dq0, target_end=None, label: str = "") -> StepResult:
        """Simulate from ``(q0, dq0)``; always returns a StepResult with a status."""
        from ..model.dynamics import _vec

        model = self.model
        run = self.phase.run(q0, dq0, self.t_max)
        x0 = run.x[:, 0]
        status = run.status
        stats = dict(run.stats)
        if run.code == 9:
            stats["non_finite"] = True
        events = [Event(name, t, x) for name, t, x in run.events]
        if target_end is not None:
            target_end = _vec(target_end, model.n, "target_end")
        return StepResult(
            model=model, t=run.t, x=run.x, tau=run.tau, error=run.error, derror=run.derror,
            decoupling=run.decoupling, events=events, status=status,
            message=_message(status, float(run.t[-1]), self.stop, run.x[:, -1], model.n, stats, self.t_max,
                             events[-1].name if events else "", self.gains),
            label=label, target_end=target_end, stats=stats,
            error_names=self.controller.output_names,
            options={**self._options, "gains": dict(self._options["gains"]), "stop": dict(self._options["stop"]),
                     "x0": x0.tolist()},
            strike_distance=self.stop.strike_distance,
        )


def simulate_step(model, constraints, q0, dq0, gains: Gains, stop: StopRule | None = None,
                  t_max: float = 1.0, rtol: float = 1e-9, atol: float = 1e-9,
                  max_step: float = 2e-3, controller_model=None, target_end=None,
                  label: str = "", max_points: int = 200_000) -> StepResult:
    """Simulate one step from ``(q0, dq0)`` with the virtual-constraint controller.

    Parameters
    ----------
    model : Model
        The plant.
    constraints : ConstraintSet
        One function of q1 per actuated coordinate.
    q0, dq0 : array (n,)
        Initial state, robot coordinates [rad, rad/s].
    gains : Gains
    stop : StopRule
    t_max : float
        Time limit [s]; the run ends with ``time_limit`` there.
    rtol, atol : float
        Integrator tolerances (scipy's RK45 error norm).
    max_step : float
        Largest step [s] (keeps the stored trajectory fine enough to plot).
    controller_model : Model, optional
        The model the controller believes in (default: the plant). Must have
        the same structure.
    target_end : array (n,), optional
        Target end posture for the misalignment metric.
    max_points : int
        Storage for accepted steps; running out ends the run as ``diverged``.

    Returns
    -------
    StepResult
        Always; ``status`` says why the run ended.
    """
    sim = Simulator(model, constraints, gains, stop, t_max, rtol, atol, max_step, controller_model,
                    max_points)
    return sim.run(q0, dq0, target_end=target_end, label=label)
