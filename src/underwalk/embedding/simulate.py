r"""Simulate the full 4-link plant under the Acrobot-embedding controller, one step.

The plant is the model's forward dynamics ``D ddq + C dq + G = B tau`` with
``tau`` from :class:`~underwalk.embedding.controller.EmbeddingController`
(not a closed-loop shortcut). Integrator: scipy's ``DOP853`` stepper, driven
here step by step so that every guard is checked on each accepted step and
located on the step's dense output (Brent's method).

Guards (each paired with the status it ends the run with):

==============  ================================================================  ===============
guard           crossing                                                          status
==============  ================================================================  ===============
strike          swing-foot height - strike_tolerance, downward, foot x >= d       ``foot_strike``
ground          swing-foot height, downward, foot x < d                           ``scuff``
hip             hip height - hip_min, downward                                    ``fall``
decoupling      ``|det beta| - singular_tol`` of (4.21), downward                  ``singular``
==============  ================================================================  ===============

plus ``diverged`` (non-finite state or torque, ``|dq| > max_velocity``, or
the step size collapsed), ``time_limit`` (``t_max`` reached) and
``step_limit`` (the bound of ``max_steps`` accepted steps or of
``max_wall_time`` seconds of computing, :mod:`underwalk.limits`, reached first:
e.g. ``max_step = 1e-300`` or a very stiff knee loop). Every run ends with one
of them, in bounded time.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import DOP853
from scipy.optimize import brentq

from ..errors import ParameterError
from ..model.dynamics import _vec
from ..sim.result import Event, StepResult
from .controller import EmbeddingController

__all__ = ["EmbeddingResult", "simulate_embedding", "ERROR_NAMES"]

#: ``error`` rows of an :class:`EmbeddingResult` (``derror``: their rates).
ERROR_NAMES = ["q3 - Phi3bar(q2)", "q4 - Phi4bar(q2)", "q1 - q1_ref(t)", "q2 - q2_ref(t)"]


@dataclass
class EmbeddingResult(StepResult):
    """A :class:`~underwalk.sim.result.StepResult` with the embedding's own signals.

    ``error`` rows (:data:`ERROR_NAMES`): the knee constraint errors
    ``xi5``, ``xi7`` [rad] and the Acrobot part's joint tracking errors
    ``q1 - q1_ref(t)``, ``q2 - q2_ref(t)`` [rad]; ``derror``: ``xi6``,
    ``xi8`` and ``dq1 - dq1_ref``, ``dq2 - dq2_ref`` [rad/s].
    ``decoupling``: ``det beta`` of (4.21) [N m/rad].

    Extra attributes
    ----------------
    xi : ndarray (8, N)
        ``xi1 .. xi8`` along the run.
    xi_error : ndarray (4, N)
        ``e = xi_(1..4) - xi_ref(t)``, the state of (4.14).
    w : ndarray (3, N)
        ``(w2, w3, w4)``.
    controller : EmbeddingController
    """

    xi: np.ndarray = None
    xi_error: np.ndarray = None
    w: np.ndarray = None
    controller: EmbeddingController = field(default=None, repr=False)

    @property
    def reference(self):
        return self.controller.reference

    def error_decay(self) -> dict:
        """Initial, peak and final absolute tracking errors, per error row and for ``e`` (4.14)."""
        out = {}
        for nm, row, drow in zip(self.error_names, self.error, self.derror):
            out[nm] = {"initial": float(abs(row[0])), "peak": float(abs(row).max()), "final": float(abs(row[-1])),
                       "rate_initial": float(abs(drow[0])), "rate_final": float(abs(drow[-1]))}
        for i in range(4):
            row = self.xi_error[i]
            out[f"e{i + 1}"] = {"initial": float(abs(row[0])), "peak": float(abs(row).max()),
                                "final": float(abs(row[-1]))}
        return out


def _message(status, t, info, t_max, d):
    if status == "foot_strike":
        return f"foot strike at t = {t:.6f} s"
    if status == "scuff":
        return (f"the swing foot went below the ground at t = {t:.6f} s, before the strike window"
                f" (x < {d:g} m); try other knee constraints or a reference with more clearance")
    if status == "fall":
        return f"the walker fell at t = {t:.6f} s (hip below {info:g} m)"
    if status == "time_limit":
        return f"time limit t_max = {t_max:g} s reached before the step ended; try a larger t_max"
    if status == "step_limit":
        return f"stopped at t = {t:.6f} s before the step ended: {info}"
    if status == "singular":
        return (f"|det beta| of (4.21) fell below singular_tol = {info:g} N m/rad at t = {t:.6f} s: the output"
                " xi4 can hardly be controlled there (the torque law (4.23) is near-singular)")
    return f"diverged at t = {t:.6f} s: {info}"


def _start_hint(ref, x0) -> str:
    """Why a failed run may have failed: how far it started from the reference's state."""
    off = np.abs(np.asarray(x0[4:]) - ref.dq_start)
    if off.max() < 0.05:
        return ""
    j = int(np.argmax(off))
    return (f"; the run started {off[j]:.3g} rad/s away from the reference in dq{j + 1}"
            f" ({x0[4 + j]:.4g} vs {ref.dq_start[j]:.4g}): this controller only recovers from small"
            " offsets (docs/embedding.md, section 6); start from the reference's velocities")


def simulate_embedding(controller: EmbeddingController, q0, dq0, *, plant=None, t_max: float = 0.5,
                       strike_distance: float = 0.05, strike_tolerance: float = 0.0, hip_min: float = 0.3,
                       max_velocity: float = 200.0, singular_tol: float = 0.02, rtol: float = 1e-9,
                       atol: float = 1e-9, max_step: float = 1e-3, target_end=None, label: str = "",
                       options: dict | None = None, max_steps: int | None = None,
                       max_wall_time: float | None = None) -> EmbeddingResult:
    """One step of the full 4-link plant under ``controller`` from ``(q0, dq0)``.

    Parameters
    ----------
    controller : EmbeddingController
    q0, dq0 : array (4,)
        Initial state [rad, rad/s], thesis chapter-4 coordinates.
    plant : Model, optional
        The simulated robot (default: the controller's model).
    t_max : float
        Time limit [s].
    strike_distance, strike_tolerance : float
        The foot strikes when it comes down to ``strike_tolerance`` [m] above
        the ground at least ``strike_distance`` [m] ahead of the stance foot.
    hip_min : float
        ``fall`` when the hip drops below this height [m].
    max_velocity : float
        ``diverged`` when any ``|dq|`` exceeds it [rad/s].
    singular_tol : float
        ``singular`` when ``|det beta| < singular_tol`` [N m/rad] (along the
        nominal step ``det beta`` runs from -0.23 to -1.04; the torque grows
        like ``1 / det beta``).
    rtol, atol, max_step : float
        DOP853 tolerances and largest step [s].
    target_end : array (4,), optional
        End posture for the misalignment metric (default: the reference's).
    label : str
    options : dict, optional
        Recorded in the result.
    max_steps : int, optional
        Bound on accepted integrator steps (default: the ``steps`` bound of
        :mod:`underwalk.limits`, 200 000); reaching it ends the run as
        ``step_limit``.
    max_wall_time : float, optional
        Bound on the run's wall-clock time [s] (default: the ``wall_time``
        bound, 300 s); reaching it ends the run as ``step_limit``.

    Returns
    -------
    EmbeddingResult
        Always; ``status`` says why the run ended.
    """
    plant = plant or controller.model
    if plant.kernel_path != controller.model.kernel_path:
        raise ParameterError("plant must have the same structure as the controller's model")
    for nm, v in (("t_max", t_max), ("rtol", rtol), ("atol", atol), ("max_step", max_step),
                  ("max_velocity", max_velocity)):
        if not (math.isfinite(v) and v > 0):
            raise ParameterError(f"{nm} = {v!r}: must be finite and > 0")
    if not (strike_tolerance >= 0):
        raise ParameterError(f"strike_tolerance = {strike_tolerance!r} m: must be >= 0")
    if not (strike_distance >= 0):
        raise ParameterError(f"strike_distance = {strike_distance!r} m: must be >= 0")
    from .. import _validate as V
    from .. import limits

    max_steps = V.integer(limits.get("steps") if max_steps is None else max_steps, "max_steps", lo=1)
    max_wall_time = V.number(limits.get("wall_time") if max_wall_time is None else max_wall_time,
                             "max_wall_time", lo=0.0, lo_open=True, unit="s")
    deadline = time.monotonic() + max_wall_time
    x0 = np.concatenate([_vec(q0, 4, "q0"), _vec(dq0, 4, "dq0")])
    kern, p = plant.kernels, plant.p
    ek = controller.coords.kernels
    pc = controller.model.p
    args = controller.compiled_args()
    lo, hi = controller.coords.q2_range
    nfev = [0]
    out = np.empty(8)

    def rhs(t, x):
        nfev[0] += 1
        ek.closed_loop_rhs(t, x, p, pc, *args, out)
        return out.copy()

    def foot(x):
        return kern.foot_position(np.ascontiguousarray(x[:4]), p)

    def hip(x):
        return kern.joint_positions(np.ascontiguousarray(x[:4]), p)[2, 1]

    tau_s, xi_s, xr_s, w_s = np.empty(3), np.empty(8), np.empty(4), np.empty(3)

    def det_margin(t, x):
        return abs(ek.control(t, x, pc, *args, tau_s, xi_s, xr_s, w_s)) - singular_tol

    guards = {
        "strike": lambda t, x: foot(x)[1] - strike_tolerance,
        "ground": lambda t, x: foot(x)[1],
        "hip": lambda t, x: hip(x) - hip_min,
        "decoupling": det_margin,
    }

    def fires(name, t, x, before, after):
        """Whether a guard crossing located at (t, x) ends the run, and with which status."""
        if name == "strike":
            if before > 0 >= after and foot(x)[0] >= strike_distance:
                return "foot_strike"
            return None
        if name == "ground":
            if before > 0 >= after and foot(x)[0] < strike_distance:
                return "scuff"
            return None
        if name == "hip":
            return "fall" if before > 0 >= after else None
        return "singular" if before > 0 >= after else None

    T = [0.0]
    X = [x0.copy()]
    events = []
    status = None
    info = ""
    g_prev = {k: g(0.0, x0) for k, g in guards.items()}
    if g_prev["decoupling"] <= 0:
        status, info = "singular", singular_tol
    solver = DOP853(rhs, 0.0, x0, t_max, max_step=max_step, rtol=rtol, atol=atol)
    nsteps = 0
    while status is None:
        if nsteps >= max_steps:
            status, info = "step_limit", (f"the bound of {max_steps} integrator steps was reached (max_steps; a"
                                          f" smaller max_step or a stiffer loop needs more; {limits.LIMITS['steps'].env})")
            break
        if time.monotonic() > deadline:
            status, info = "step_limit", (f"the bound of {max_wall_time:g} s of wall-clock time was reached after"
                                          f" {nsteps} steps (max_wall_time; {limits.LIMITS['wall_time'].env})")
            break
        nsteps += 1
        msg = solver.step()
        if solver.status == "failed":
            status, info = "diverged", f"the integrator failed ({msg})"
            break
        t, x = solver.t, solver.y.copy()
        if not np.all(np.isfinite(x)):
            status, info = "diverged", "the state became non-finite"
            break
        dense = solver.dense_output()
        g_now = {k: g(t, x) for k, g in guards.items()}
        hits = []
        for name, g in guards.items():
            a, b = g_prev[name], g_now[name]
            if not a > 0 >= b:
                continue
            try:
                ts = brentq(lambda s: g(s, dense(s)), solver.t_old, t, xtol=1e-14, rtol=1e-14)  # noqa: B023 (called here, inside the loop)
            except ValueError:
                ts = t
            xs = dense(ts)
            st = fires(name, ts, xs, a, b)
            if st is not None:
                hits.append((ts, st, name, xs))
        if hits:
            ts, st, name, xs = min(hits, key=lambda h: h[0])
            T.append(ts)
            X.append(xs)
            status = st
            events.append(Event(st if st != "fall" else "fall_hip", float(ts), xs.copy()))
            if st == "fall":
                info = hip_min
            elif st == "singular":
                info = singular_tol
            break
        T.append(t)
        X.append(x)
        g_prev = g_now
        if not lo <= x[1] <= hi:
            status, info = "diverged", f"the hip angle q2 = {x[1]:.4g} rad left the tabulated range [{lo:.4g}, {hi:.4g}]"
            break
        if np.abs(x[4:]).max() > max_velocity:
            status, info = "diverged", f"max |dq| = {np.abs(x[4:]).max():.4g} rad/s exceeds {max_velocity:g}"
            break
        if solver.status == "finished":
            status = "time_limit"
            break
    T = np.array(T)
    Xa = np.array(X).T.copy()
    return _build_result(controller, plant, T, Xa, events, status, info, t_max, strike_distance,
                         target_end, label, {"nfev": nfev[0], "accepted": len(T) - 1 - (1 if events else 0)},
                         dict(options or {}, t_max=t_max, strike_distance=strike_distance,
                              strike_tolerance=strike_tolerance, hip_min=hip_min, max_velocity=max_velocity,
                              rtol=rtol, atol=atol, max_step=max_step, x0=x0.tolist()))


def _build_result(controller, plant, T, X, events, status, info, t_max, d, target_end, label, stats, options):
    N = T.size
    tau = np.empty((3, N))
    xi = np.empty((8, N))
    xr = np.empty((4, N))
    w = np.empty((3, N))
    det = np.empty(N)
    err = np.empty((4, N))
    derr = np.empty((4, N))
    ref = controller.reference
    for j in range(N):
        q, dq = X[:4, j], X[4:, j]
        c = controller.terms_compiled(T[j], X[:, j])
        tau[:, j], xi[:, j], xr[:, j], w[:, j], det[j] = c.tau, c.xi, c.xi_ref, c.w, c.det_beta
        r1, r2, rd1, rd2 = ref.acrobot_state(T[j])
        err[:, j] = (c.xi[4], c.xi[6], q[0] - r1, q[1] - r2)
        derr[:, j] = (c.xi[5], c.xi[7], dq[0] - rd1, dq[1] - rd2)
    if target_end is None:
        target_end = ref.q_end
    target_end = _vec(target_end, 4, "target_end")
    return EmbeddingResult(
        model=plant, t=T, x=X, tau=tau, error=err, derror=derr, decoupling=det, events=events,
        status=status,
        message=_message(status, float(T[-1]), info, t_max, d)
        + ("" if status == "foot_strike" else _start_hint(ref, X[:, 0])), label=label,
        target_end=target_end, stats=stats, error_names=list(ERROR_NAMES), options=options,
        strike_distance=d, xi=xi, xi_error=xi[:4] - xr, w=w, controller=controller)
