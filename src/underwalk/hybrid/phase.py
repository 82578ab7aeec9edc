"""One continuous phase of the hybrid system: the plant under a controller until a guard stops it.

:class:`PhaseSimulator` fixes the plant, the controller, the guards, the ground
and the integrator settings once (packing arrays, loading the compiled module);
:meth:`PhaseSimulator.run` then costs the integration and little else. The
integrator is Dormand-Prince 5(4) with Shampine's dense output and the step-size
control of scipy's RK45, compiled with the controller; events are located on the
dense output (Illinois). Every run ends with a status code (``ST_*`` of the
template), mapped to the status vocabulary by :data:`underwalk.hybrid.guards.STATUS_CODES`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..model.dynamics import _vec
from .compiled import phase_module
from .guards import EVENT_NAMES, STATUS_CODES, guard_table

__all__ = ["PhaseSimulator", "PhaseRun", "Settings", "phase_message"]


@dataclass(frozen=True)
class Settings:
    """Integrator settings and bounds of a phase.

    Parameters
    ----------
    rtol, atol : float
        Tolerances (scipy's error norms of RK45 and DOP853).
    method : {"auto", "DP5", "DOP853"}
        Dormand-Prince 5(4) (scipy's RK45, Shampine's dense output) or 8(5,3)
        (scipy's DOP853, 7th-degree dense output, 3 extra evaluations only on
        steps where a guard crosses). ``auto`` takes DOP853 where it is
        cheaper: ``rtol < 1e-10`` or ``max_step >= 0.02`` s. Measured
        (docs/benchmarks.md): a thesis step at rtol 1e-9 costs DP5 727
        evaluations and DOP853 460 without a step cap, but 772 with the
        thesis's ``max_step = 2e-3`` (the cap, not the error, limits DOP853's
        steps); at rtol 1e-12 DOP853 needs 3x fewer.
    max_step : float
        Largest step [s] (keeps stored trajectories fine enough to plot).
    max_points : int
        Bound on accepted steps per phase; reaching it ends the phase as ``diverged``.
    max_velocity : float
        ``diverged`` when any |dq| exceeds it [rad/s].
    singular_tol : float
        ``singular`` when the controller's health number falls below it.
    min_step : float
        ``diverged`` when the step size collapses below it [s].
    """

    rtol: float = 1e-9
    atol: float = 1e-9
    method: str = "auto"
    max_step: float = 2e-3
    max_points: int = 200_000
    max_velocity: float = 200.0
    singular_tol: float = 1e-6
    min_step: float = 1e-14

    @property
    def integrator(self) -> str:
        """The integrator used: ``DP5`` or ``DOP853`` (``auto`` resolved)."""
        if self.method != "auto":
            return self.method
        return "DOP853" if (self.rtol < 1e-10 or self.max_step >= 0.02) else "DP5"

    def __post_init__(self) -> None:
        for nm in ("rtol", "atol", "max_step", "max_velocity", "min_step"):
            v = getattr(self, nm)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ParameterError(f"{nm} = {v!r}: must be a finite number > 0")
        if self.method not in ("auto", "DP5", "DOP853"):
            raise ParameterError(f"method = {self.method!r}: 'auto', 'DP5' or 'DOP853'")
        if not (self.singular_tol >= 0 and math.isfinite(self.singular_tol)):
            raise ParameterError(f"singular_tol = {self.singular_tol!r}: must be finite and >= 0")
        if isinstance(self.max_points, bool) or not isinstance(self.max_points, (int, np.integer)) \
                or not 2 <= self.max_points <= 50_000_000:
            raise ParameterError(f"max_points = {self.max_points!r}: an int in 2..50,000,000")


@dataclass
class PhaseRun:
    """Raw output of one phase (arrays are state-major like scipy's ``y``)."""

    t: np.ndarray             # (N,) [s]
    x: np.ndarray             # (2n, N)
    tau: np.ndarray           # (m, N) [N m]
    error: np.ndarray         # (k, N) controlled outputs
    derror: np.ndarray        # (k, N) their rates
    decoupling: np.ndarray    # (N,)
    ddq: np.ndarray           # (n, N) the plant's accelerations
    events: list              # (name, t, x) tuples
    status: str
    code: int                 # the integrator's ST_* code (which kind of "diverged", ...)
    stats: dict


class PhaseSimulator:
    """A prepared continuous phase.

    Parameters
    ----------
    plant : Model
    controller : Controller
        A plug-in of :mod:`underwalk.control` (its model must have the plant's structure).
    guards : sequence of Guard
    settings : Settings
    slope : float
        Ground slope [rad], the ground descending in +x.
    phase : array (n,), optional
        ``c`` of the phase guards (``theta = c . q``); default: the controller's, else q1.
    """

    def __init__(self, plant, controller, guards, settings: Settings | None = None, *, slope: float = 0.0,
                 phase=None):
        settings = settings or Settings()
        if controller.model is not None and controller.model.kernel_path != plant.kernel_path:
            raise ParameterError("the controller's model must have the same structure as the plant")
        if not (math.isfinite(slope) and abs(slope) < math.pi / 2):
            raise ParameterError(f"slope = {slope!r} rad: must be finite with |slope| < pi/2")
        self.plant, self.controller, self.guards, self.settings = plant, controller, list(guards), settings
        self.slope = float(slope)
        c = phase if phase is not None else getattr(controller, "phase", None)
        if c is None:
            c = np.zeros(plant.n)
            c[0] = 1.0
        self.c = np.ascontiguousarray(c, dtype=np.float64)
        self.ground = np.array([math.cos(self.slope), math.sin(self.slope)])
        self.gk, self.gp = guard_table(self.guards)
        if not self.guards:
            self.gk[0, 2] = 0     # one inactive row: the compiled code wants a non-empty table
        self.lim = np.array([settings.max_velocity, settings.singular_tol, settings.min_step])
        self.act = np.array(plant.actuated_indices, dtype=np.int64)
        self.cd = controller.data(plant)
        self.same = bool(controller.reuses_plant(plant))
        self.mod = phase_module(plant, controller)

    def integrate(self, x0, t0: float, t_max: float):
        """The raw compiled call."""
        s = self.settings
        method = 5 if s.integrator == "DP5" else 8
        return self.mod.simulate(method, x0, float(t0), float(t_max), s.rtol, s.atol, 0.0, s.max_step, self.plant.p,
                                 self.same, self.act, self.cd, self.c, self.ground, self.gk, self.gp, self.lim,
                                 s.max_points, 64)

    def run(self, q0, dq0, t_max: float, t0: float = 0.0) -> PhaseRun:
        """Integrate from ``(q0, dq0)`` at ``t0`` to a stopping guard or ``t_max`` [s]."""
        n = self.plant.n
        x0 = np.concatenate([_vec(q0, n, "q0"), _vec(dq0, n, "dq0")])
        if not (math.isfinite(t_max) and t_max > t0):
            raise ParameterError(f"t_max = {t_max!r} s: must be finite and > t0 = {t0!r}")
        npts, T, X, code, nev, EC, ET, EX, EG, st = self.integrate(x0, t0, t_max)
        T = T[:npts].copy()
        Xs = np.ascontiguousarray(X[:npts])
        U, E, dE, den, A = self.mod.along(T, Xs, npts, self.plant.p, self.same, self.act, self.cd)
        code = int(code)
        events = [(EVENT_NAMES[int(EC[i])], float(ET[i]), EX[i].copy()) for i in range(nev)]
        stats = {"nfev": int(st[0]), "accepted": int(st[1]), "rejected": int(st[2])}
        if code == 8:
            stats["step_limit"] = True
        return PhaseRun(T, Xs.T.copy(), U, E, dE, den, A, events, STATUS_CODES[code], code, stats)


def phase_message(run: PhaseRun, settings: Settings) -> str:
    """A sentence saying why a phase ended (which guard, which bound, what went non-finite)."""
    t = float(run.t[-1])
    last = run.events[-1][0] if run.events else ""
    x = run.x[:, -1]
    n = x.size // 2
    vmax = float(np.abs(x[n:]).max()) if np.all(np.isfinite(x)) else math.inf
    texts = {
        "foot_strike": f"foot strike at t = {t:.6f} s",
        "phase_end": f"the phase variable reached its end at t = {t:.6f} s",
        "scuff": f"the swing foot went below the ground before the strike window at t = {t:.6f} s",
        "fall": (f"fell at t = {t:.6f} s: " + ("the hip dropped below its minimum height" if last == "fall_hip"
                                               else "the phase variable turned back")),
        "time_limit": f"the time limit was reached at t = {t:.6f} s before the step ended",
        "singular": f"the controller became singular (decoupling term ~ 0) at t = {t:.6f} s",
    }
    if run.status in texts:
        return texts[run.status]
    why = {8: f"the bound of {settings.max_points} integrator steps was used up",
           9: "the state or the controller's torques became non-finite (overflow)",
           10: "the step size collapsed below the minimal step",
           11: f"max |dq| = {vmax:.4g} rad/s exceeded max_velocity = {settings.max_velocity:g}"}.get(run.code, "")
    return f"diverged at t = {t:.6f} s: {why}" if why else f"{run.status} at t = {t:.6f} s"
