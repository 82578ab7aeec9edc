"""The gait designer: SLSQP or IPOPT on the impact-invariant Bezier coefficients, multiple starts, a named verdict.

:func:`design_gait` builds a :class:`~underwalk.design.problem.GaitProblem`, runs
an NLP solver from a deterministic start (the robot's reference posture) and from
seeded perturbations of it, each bounded in iterations, and returns a
:class:`DesignResult`. Two solvers (``solver=``):

* ``"ipopt"``: IPOPT (``casadi.nlpsol``) on the same formulation written in CasADi
  (:mod:`underwalk.design.ad`): the gradient of the cost and the Jacobian of every
  constraint are exact (algorithmic differentiation of the SymPy-derived model), and so
  is the Hessian of the Lagrangian.
* ``"slsqp"``: ``scipy.optimize.minimize(method="SLSQP")`` with forward finite
  differences of the smooth zero-dynamics formulation (one pass of ``nx + 1`` orbit
  evaluations gives the gradients of the cost and of every constraint), never of a
  simulation. The fallback when CasADi is not installed.

Either way an infeasible start is first brought near the feasible set by a least-squares
restoration (exact Jacobians with CasADi, finite differences without), and the verdict is
the same: a design is ``optimal`` (the solver converged, every constraint holds on the
optimization grid and on a 4x finer one), ``feasible`` (constraints hold, the solver
stopped on its iteration bound) or ``infeasible`` with the name of the blocking
constraint (the largest violation at the least-violating point found).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ParameterError
from .problem import GaitProblem, Limits, Motor, Targets
from .robot import ROBOTS, load_robot

__all__ = ["DesignResult", "design_gait", "design_sweep", "robot_spec", "ROBOTS", "FEAS_TOL", "SOLVERS",
           "DEFAULT_SOLVER", "resolve_solver"]

#: constraint values are scaled to O(1); a violation below this counts as satisfied (SLSQP's accuracy 1e-9)
FEAS_TOL = 1e-6

#: the optimizer asks every scaled inequality for this much more on its grid, so that it still holds between the
#: grid points (checked on a 4x finer grid: the orbit's quantities are smooth, their variation between Chebyshev
#: nodes is far below this)
GRID_MARGIN = 2e-3
#: how many times a design that fails only between its grid's nodes is solved again on a grid twice as fine
#: (the violation between nodes shrank about 5x per doubling on RABBIT's swing-foot clearance)
MAX_REFINE = 2

#: the NLP solvers of :func:`design_gait` (``solver=``, ``underwalk design --solver``)
SOLVERS = ("ipopt", "slsqp")

#: the solver used when none is named: IPOPT with exact derivatives (docs/design.md, "Solvers": measured
#: faster on the CTU walker, RABBIT and the speed sweep); SLSQP with finite differences when CasADi is absent
DEFAULT_SOLVER = "ipopt"


_NOTICE_GIVEN: list = []      # the fallback notice is printed once per process


def resolve_solver(solver: str | None, *, flag: str = "solver", notice=None) -> str:
    """The solver to use: ``solver`` checked, or :data:`DEFAULT_SOLVER` (``slsqp`` with a notice without CasADi).

    Parameters
    ----------
    solver : str or None
        ``"ipopt"``, ``"slsqp"`` or None (the default).
    flag : str
        How the caller names the option in messages (``solver``, ``--solver``).
    notice : callable, optional
        Called with one line when the default falls back to SLSQP (default: print it to stderr, once per
        process).

    Raises
    ------
    ParameterError
        An unknown solver, or ``ipopt`` asked for without CasADi (the message says how to install it).
    """
    from . import ad

    if solver is None:
        if DEFAULT_SOLVER == "ipopt" and not ad.available():
            if notice is not None or not _NOTICE_GIVEN:
                _NOTICE_GIVEN.append(True)
                (notice or (lambda m: print(m, file=sys.stderr)))(
                    "underwalk design: CasADi is not installed, so the designer uses SLSQP with finite differences"
                    " (slower); for IPOPT with exact derivatives: pip install underwalk[design]")
            return "slsqp"
        return DEFAULT_SOLVER
    if solver not in SOLVERS:
        raise ParameterError(f"{flag} = {solver!r}: one of {', '.join(SOLVERS)}")
    if solver == "ipopt":
        ad.require(f"{flag} ipopt" if flag.startswith("--") else f"{flag}='ipopt'")
    return solver

def robot_spec(robot):
    """``(model, RobotSpec)`` of a named robot (:data:`ROBOTS`) or a robot file (:func:`underwalk.design.robot.load_robot`)."""
    return load_robot(robot)


def _fit(s, Y, M):
    """Least-squares Bezier coefficients (k, M+1) of the samples ``Y`` (k, len(s)) at ``s``."""
    B = np.stack([math.comb(M, j) * s ** j * (1 - s) ** (M - j) for j in range(M + 1)], axis=1)
    return np.linalg.lstsq(B, Y.T, rcond=None)[0].T


def _perm(problem: GaitProblem) -> list[int]:
    """The model coordinate of each of the family's canonical coordinates (``RobotSpec.perm``; identity if empty)."""
    return list(problem.spec.perm) or list(range(problem.model.n))


def _to_model(perm: list[int], v_can) -> np.ndarray:
    """A vector (or rows) in the family's canonical coordinates, in the model's coordinates."""
    v_can = np.asarray(v_can, dtype=float)
    v = np.empty_like(v_can)
    v[perm, ...] = v_can
    return v


def _rabbit_guess(problem: GaitProblem, L: float):
    """A symmetric RABBIT step of length ``L``: knees bent 0.15 rad, torso leaning 0.1 rad, the swing knee
    folding mid-swing; the hip angle at the strike from the swing foot on the ground (bisection).

    Written in RABBIT's coordinates (q1 stance tibia, q2 stance knee, q3 hip, q4 swing knee, q5 torso) and
    mapped to the model's by ``RobotSpec.perm``.
    """
    from ..model.contact import relabel

    m, M, perm = problem.model, problem.M, _perm(problem)
    c = problem.c[perm]                       # canonical phase weights
    lt, lf = m.params.links[0].length, m.params.links[m.params.path()[1]].length
    thm = math.asin(min(0.9, L / (2 * (lt + lf))))
    knee, lean = 0.15, 0.1
    q = np.zeros(5)
    q[1], q[3] = -knee, knee
    q[0] = thm - c[1] * q[1]
    q[4] = lean - (q[0] + q[1])

    def h(q3):
        q[2] = q3
        return float(m.foot_position(_to_model(perm, q))[1])

    lo, hi = math.pi - 1.5, math.pi - 1e-3    # the swing foot ahead: hip angle below pi (pi: the feet together)
    for _ in range(80):                  # bisection on the swing-foot height (bounded)
        mid = 0.5 * (lo + hi)
        if h(mid) * h(hi) <= 0:
            lo = mid
        else:
            hi = mid
    q[2] = 0.5 * (lo + hi)
    qm = _to_model(perm, q)
    q_p = relabel(m, qm)
    act = problem.act
    A = np.array([np.linspace(q_p[j], qm[j], M + 1) for j in act])
    A[act.index(perm[3]), 1:M] += 0.6 * np.sin(np.pi * np.arange(1, M) / M)    # fold the swing knee mid-swing
    return A, float(problem.c @ qm)


def initial_guess(problem: GaitProblem) -> np.ndarray:
    """The deterministic start: the family's reference posture as Bezier coefficients of degree ``M``.

    compass gait: the symmetric step of the target length (stance angle ``theta-`` = asin(L / 2l)), the swing
    leg moving linearly between the mirrored postures. Three-link walker: the same with the torso leaning
    0.1 rad forward. RABBIT: :func:`_rabbit_guess`. CTU 4-link: the thesis's Lagrange constraints
    (4.31), (4.32), (4.30) from the posture (4.27), sampled in ``q1`` and refitted in ``s`` of ``theta = c . q``.
    Each is written in the family's canonical coordinates and mapped to the model's (``RobotSpec.perm``).
    """
    M, spec, m = problem.M, problem.spec, problem.model
    L = problem.targets.step_length
    family = spec.family or ("rabbit" if spec.name == "rabbit-hzd2003" else spec.name)
    perm, act = _perm(problem), problem.act
    if family == "compass-gait":
        leg = m.params.links[0].length
        thm = math.asin(min(0.9, (0.5 if L is None else L) / (2 * leg)))
        A = np.zeros((2, M + 1))
        A[1] = np.linspace(math.pi + 2 * thm, math.pi - 2 * thm, M + 1)
        return problem.pack(_to_model(perm, A)[act], thm)
    if family == "three-link-walker":
        leg = m.params.links[0].length
        thm = math.asin(min(0.9, (0.5 if L is None else L) / (2 * leg)))
        lean = 0.1                         # torso absolute angle q1 + q3 [rad], leaning forward
        A = np.zeros((3, M + 1))
        A[1] = np.linspace(math.pi + 2 * thm, math.pi - 2 * thm, M + 1)
        A[2] = np.linspace(lean + thm, lean - thm, M + 1)
        return problem.pack(_to_model(perm, A)[act], thm)
    if family == "rabbit":
        return problem.pack(*_rabbit_guess(problem, 0.4 if L is None else L))
    if family != "four-link-ctu":
        raise ParameterError(f"{spec.name}: no reference start for design family {family!r}")
    from ..constraints import preset

    cs = preset("lagrange4")
    q1 = np.linspace(-0.1213, 0.3390, 60)
    Y = np.array([cs.evaluate(v)[0] for v in q1]).T           # (3, 60): thesis q2, q3, q4
    Qm = _to_model(perm, np.vstack([q1, Y]))                   # (4, 60) in the model's coordinates
    c, u = problem.c, problem.u
    theta = c[u] * Qm[u] + c[act] @ Qm[act]
    s = (theta - theta[0]) / (theta[-1] - theta[0])
    return problem.pack(_fit(s, Qm[act], M), float(theta[-1]))


@dataclass(eq=False)
class DesignResult:
    """Outcome of :func:`design_gait`.

    Attributes
    ----------
    status : str
        ``optimal``, ``feasible`` or ``infeasible``.
    message : str
    blocking : str or None
        The constraint that blocks an infeasible design (largest scaled violation).
    problem : GaitProblem
    x : ndarray (nx,)
        Design vector (the best found).
    orbit : Orbit
        On the optimization grid.
    dense_margins : dict
        Each constraint's minimum scaled value on a 4x finer grid (>= 0 holds).
    margins : dict
        Each constraint's minimum scaled value on the grid; equalities as ``-|residual|``.
    solve_time_s : float
    iterations : int
        Solver iterations (and restoration evaluations) summed over the starts.
    starts : list of dict
        Per start: status, iterations, cost, max violation.
    solver : str
        ``ipopt`` (exact derivatives) or ``slsqp`` (finite differences).
    """

    status: str
    message: str
    blocking: str | None
    problem: GaitProblem
    x: np.ndarray
    orbit: object
    margins: dict
    dense_margins: dict
    solve_time_s: float
    iterations: int
    starts: list = field(default_factory=list)
    solver: str = "slsqp"

    @property
    def feasible(self) -> bool:
        return self.status in ("optimal", "feasible")

    def constraint_set(self):
        """The designed constraints as a ConstraintSet (built by analysis.hzd.impact_invariant_bezier)."""
        from ..analysis.hzd import impact_invariant_bezier

        o = self.orbit
        return impact_invariant_bezier(self.problem.model, o.A, o.theta_minus, self.problem.c,
                                       slope=self.problem.targets.slope, name=f"designed {self.problem.spec.name}")

    def restricted_map(self, n_grid: int = 801):
        """The restricted Poincare map of the design, by analysis.hzd.restricted_map (solve_ivp, rtol 1e-11)."""
        from ..analysis.hzd import restricted_map

        p = self.problem
        return restricted_map(p.model, self.constraint_set(), p.c, theta_minus=self.orbit.theta_minus,
                              slope=p.targets.slope, n_grid=n_grid, strike_distance=p.limits.strike_distance)

    def fixed_point(self) -> tuple[np.ndarray, np.ndarray]:
        """Post-impact state ``(q+, dq+)`` of the periodic orbit (robot coordinates)."""
        o = self.orbit
        return o.q[:, 0].copy(), o.dq[:, 0].copy()

    def summary(self) -> dict:
        o = self.orbit
        return {"status": self.status, "message": self.message, "blocking": self.blocking,
                "robot": self.problem.spec.name, "objective": self.problem.objective, "cost": float(o.cost),
                "cost_of_transport": float(o.cot), **self._electrical(), "speed": float(o.speed),
                "step_length": float(o.step_length), "period": float(o.period), "map_slope": float(o.delta_zero2),
                "peak_torque": float(np.max(np.abs(o.tau))), "margins": {k: float(v) for k, v in self.margins.items()},
                "dense_margins": {k: float(v) for k, v in self.dense_margins.items()},
                "solve_time_s": self.solve_time_s, "iterations": self.iterations, "solver": self.solver}


    def _electrical(self) -> dict:
        """``electrical_cost`` and the motor constants, when the problem has a motor (else empty)."""
        m = self.problem.motor
        if m is None:
            return {}
        return {"electrical_cost": float(self.orbit.electrical),
                "motor": {"resistance": list(m.resistance), "gear_ratio": list(m.gear_ratio),
                          "torque_constant": list(m.torque_constant), "regeneration": m.regeneration}}


def _margins(orbit) -> dict:
    d = {k: float(np.min(v)) for k, v in orbit.constraints.items()}
    d.update({k: -float(np.max(np.abs(v))) for k, v in orbit.equalities.items()})
    return d


class _Evaluator:
    """Orbit evaluations with the last point and its finite-difference Jacobians cached."""

    def __init__(self, problem: GaitProblem, cost_scale: float, drop=()):
        self.p, self.cs, self.drop = problem, cost_scale, frozenset(drop)
        self._x = self._v = self._jx = self._jac = None
        self.evals = 0

    def values(self, x):
        x = np.asarray(x, float)
        if self._x is None or not np.array_equal(x, self._x):
            try:
                o = self.p.orbit(x)
                f = o.objective / self.cs if math.isfinite(o.objective) and o.ok else 1e3
                g = np.concatenate([v.ravel() for k, v in o.constraints.items() if k not in self.drop]
                                   + [np.zeros(0)]) - GRID_MARGIN
                h = np.concatenate([v.ravel() for k, v in o.equalities.items() if k not in self.drop] + [np.zeros(0)])
                if not (np.all(np.isfinite(g)) and np.all(np.isfinite(h))):
                    raise FloatingPointError
            except (FloatingPointError, np.linalg.LinAlgError, ParameterError, ValueError):
                f, g, h = 1e3, np.full(self._ng(), -1e3), np.full(self._nh(), 1e3)
            self._x, self._v = x.copy(), (f, g, h)
            self.evals += 1
        return self._v

    def _ng(self):
        return self._shape[0]

    def _nh(self):
        return self._shape[1]

    def jac(self, x):
        x = np.asarray(x, float)
        if self._jx is None or not np.array_equal(x, self._jx):
            f0, g0, h0 = (np.copy(v) if isinstance(v, np.ndarray) else v for v in self.values(x))
            n = x.size
            Jf, Jg, Jh = np.empty(n), np.empty((g0.size, n)), np.empty((h0.size, n))
            for i in range(n):
                hstep = 1e-7 * max(1.0, abs(x[i]))
                xp = x.copy()
                xp[i] += hstep
                f, g, h = self.values(xp)
                Jf[i], Jg[:, i], Jh[:, i] = (f - f0) / hstep, (g - g0) / hstep, (h - h0) / hstep
            self.values(x)
            self._jx, self._jac = x.copy(), (Jf, Jg, Jh)
        return self._jac


class _ADEvaluator(_Evaluator):
    """:class:`_Evaluator` with exact Jacobians: the CasADi functions of :mod:`underwalk.design.ad`.

    The values are the same as the numpy orbit's (to round-off: the same formulation and quadrature,
    tests/test_design_ad.py), with the same penalties where the orbit does not exist or is not finite.
    """

    def __init__(self, problem: GaitProblem, cost_scale: float, drop=()):
        from . import ad

        super().__init__(problem, cost_scale, drop)
        self.fn = ad.functions(problem)
        self.par = ad.parameters(problem)
        self._gk = np.concatenate([np.full(sz, name not in self.drop) for name, sz in self.fn.ineq])
        self._hk = np.concatenate([np.full(sz, name not in self.drop) for name, sz in self.fn.eq])
        self._shape = (int(self._gk.sum()), int(self._hk.sum()))
        self._fi = self.fn.slices()["fixed_point"].start
        self._zi = self.fn.slices()["phase_rate"]

    def _ok(self, g) -> bool:
        """The orbit exists: ``zeta-* > 0`` and ``z > 0`` on the grid (Orbit.ok), from the scaled constraints."""
        half = 0.5 * self.p.limits.min_phase_rate ** 2
        z = g[self._zi] * max(half, 1e-6) + half
        return bool(g[self._fi] > 0 and np.all(z > 0))

    def values(self, x):
        x = np.asarray(x, float)
        if self._x is None or not np.array_equal(x, self._x):
            f, g, h = (np.asarray(v, dtype=float).ravel() for v in self.fn.values(x, self.par))
            f = float(f[0])
            if np.all(np.isfinite(g)) and np.all(np.isfinite(h)):
                f = f / self.cs if math.isfinite(f) and self._ok(g) else 1e3
                g, h = g[self._gk] - GRID_MARGIN, h[self._hk]
            else:
                f, g, h = 1e3, np.full(self._shape[0], -1e3), np.full(self._shape[1], 1e3)
            self._x, self._v = x.copy(), (f, g, h)
            self.evals += 1
        return self._v

    def jac(self, x):
        x = np.asarray(x, float)
        if self._jx is None or not np.array_equal(x, self._jx):
            f, _, _ = self.values(x)
            df, dg, dh = (np.nan_to_num(np.asarray(v, dtype=float), nan=0.0, posinf=0.0, neginf=0.0)
                          for v in self.fn.jacobians(x, self.par))
            Jf = df.ravel() / self.cs if f != 1e3 else np.zeros(x.size)
            self._jx, self._jac = x.copy(), (Jf, dg[self._gk], dh[self._hk])
        return self._jac


def _evaluator(solver: str):
    """The evaluator class of a solver: exact Jacobians with IPOPT (CasADi present), finite differences else."""
    return _ADEvaluator if solver == "ipopt" else _Evaluator


def _violation(o) -> tuple[float, str | None]:
    worst, name = 0.0, None
    for k, v in o.constraints.items():
        if -float(np.min(v)) > worst:
            worst, name = -float(np.min(v)), k
    for k, v in o.equalities.items():
        if float(np.max(np.abs(v))) > worst:
            worst, name = float(np.max(np.abs(v))), k
    return worst, name


def _restore(ev: _Evaluator, x0, bounds, max_iter: int):
    """Phase 1: least squares of the violations ``(min(g, 0), h)`` from an infeasible start (bounded).

    SLSQP from a start whose orbit does not exist stalls easily; the smooth least-squares problem
    (trust-region reflective, the same finite-difference Jacobians) brings the start to (or near) the
    feasible set first. Returns ``(x, iterations)``.
    """
    from scipy.optimize import least_squares

    lo, hi = np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])

    def res(x):
        _, g, h = ev.values(x)
        return np.r_[np.minimum(g, 0.0), h]

    def jac(x):
        _, g, h = ev.values(x)
        _, Jg, Jh = ev.jac(x)
        return np.vstack([Jg * (g < 0)[:, None], Jh])

    x0 = np.clip(x0, lo, hi)
    with np.errstate(all="ignore"):
        r = least_squares(res, x0, jac=jac, bounds=(lo, hi), method="trf", max_nfev=max_iter, xtol=1e-12,
                          ftol=1e-12, gtol=1e-12)
    return r.x, int(r.nfev)


def _diagnose(problem: GaitProblem, x, bounds, cost_scale: float, orbit, max_groups: int = 5,
              evaluator=None) -> list[str]:
    """Which constraint blocks: the groups violated or active at ``x`` whose removal lets the restoration succeed.

    Each candidate (at most ``max_groups``, the most violated first) is dropped in turn and the
    least-squares restoration is run from ``x`` (bounded); the names that then reach a feasible
    orbit are returned, the one with the smallest remaining cost first. Empty if none does.
    """
    cand = []
    for k, v in orbit.constraints.items():
        cand.append((float(np.min(v)), k))
    for k, v in orbit.equalities.items():
        cand.append((-float(np.max(np.abs(v))), k))
    cand = [k for val, k in sorted(cand) if val < 10 * GRID_MARGIN][:max_groups]
    found = []
    for k in cand:
        ev = (evaluator or _Evaluator)(problem, cost_scale, drop=(k,))
        _, g, h = ev.values(x)
        ev._shape = (g.size, h.size)
        xr, _ = _restore(ev, x, bounds, 60)
        _, g, h = ev.values(xr)
        if max(float(np.max(-g, initial=0.0)), float(np.max(np.abs(h), initial=0.0))) <= FEAS_TOL \
                and problem.orbit(xr).ok:
            found.append(k)
    return found


def design_gait(robot: str | Path = "compass-gait", *, speed: float, step_length: float | None = None,
                limits: Limits | None = None, degree: int = 5, slope: float = 0.0, c=None, starts: int = 3,
                max_iter: int = 150, nodes: int = 32, seed: int = 0, progress: bool | None = None,
                x0=None, objective: str = "torque", motor: Motor | dict | None = None,
                solver: str | None = None, refine: int = MAX_REFINE, _refined: tuple = ()) -> DesignResult:
    """Design a periodic gait: minimize ``J = (1/L) int |tau|^2 dt`` over impact-invariant Bezier constraints.

    Parameters
    ----------
    robot : str or Path
        A name of :data:`ROBOTS`, or a robot file (parts file, link table, URDF; relative to the working
        directory): designed in the family its structure matches (:mod:`underwalk.design.robot`).
    speed : float
        Target average speed [m/s] (> 0).
    step_length : float, optional
        Target step length [m]; free if omitted.
    limits : Limits, optional
        Torque, friction, clearance, knee, map-slope, phase-rate and decoupling limits.
    degree : int
        Bezier degree ``M``.
    slope : float
        Ground slope [rad].
    c : array_like, optional
        Phase weights (default: the stance foot-to-hip angle of the robot).
    starts : int
        Number of starts (1..20): the reference start, then seeded perturbations of it; it stops early
        when two converged starts reach the same cost (to 1e-6).
    max_iter : int
        Solver iterations per start (1..2000).
    nodes : int
        Chebyshev intervals of the optimization grid (8..2000). A design that holds on it but fails a
        constraint between its nodes (checked on a 4x finer grid) is solved again, from there, on a grid
        twice as fine (at most ``refine`` times); if that fails too the constraint is named as the
        blocking one.
    refine : int
        How many times such a design is refined (0..4; default ``MAX_REFINE`` = 2).
    seed : int
        Seed of the perturbed starts.
    progress : bool, optional
        One stderr line per iteration (default: when stderr is a terminal).
    x0 : array_like, optional
        A start of your own (a previous design's ``x``); replaces the reference start.
    objective : str
        ``torque`` (default: ``J = (1/L) int |tau|^2 dt`` [N^2 m]), ``cot`` (mechanical cost of transport) or
        ``electrical`` (electrical cost of transport of DC gear-motors; needs ``motor``).
    motor : Motor or dict, optional
        The joints' DC gear-motors (:class:`~underwalk.design.problem.Motor`, or a dict with keys
        ``resistance`` [ohm], ``gear_ratio``, ``torque_constant`` [N m / A], optionally ``regeneration``):
        each one value or one per actuated joint. With a motor the electrical cost is reported whatever
        the objective (``summary()["electrical_cost"]``).
    solver : str, optional
        ``"ipopt"`` (IPOPT with exact derivatives by CasADi, :mod:`underwalk.design.ad`) or ``"slsqp"``
        (scipy's SLSQP with finite differences). Default :data:`DEFAULT_SOLVER`; without CasADi installed
        the default falls back to ``slsqp`` with a notice on stderr, and ``"ipopt"`` is a ParameterError.

    Returns
    -------
    DesignResult
    """
    from scipy.optimize import minimize

    from .. import _validate as V

    V.number(speed, "speed", lo=0.0, lo_open=True, hi=10.0, unit="m/s")
    if step_length is not None:
        V.number(step_length, "step_length", lo=0.0, lo_open=True, hi=3.0, unit="m")
    V.number(slope, "slope", lo=-0.5, hi=0.5, unit="rad")
    starts = V.integer(starts, "starts", lo=1, hi=20)
    max_iter = V.integer(max_iter, "max_iter", lo=1, hi=2000)
    refine = V.integer(refine, "refine", lo=0, hi=4)
    limits = limits or Limits()
    for key in ("max_torque", "mu", "min_phase_rate"):
        V.number(getattr(limits, key), key, lo=0.0, lo_open=True)
    V.number(limits.clearance, "clearance", lo=0.0, hi=1.0, unit="m")
    if not 0.0 <= limits.min_map_slope < limits.max_map_slope <= 1.0:
        raise ParameterError(f"map slope bounds [{limits.min_map_slope}, {limits.max_map_slope}]: need 0 <= min < max <= 1")
    solver = resolve_solver(solver)
    Ev = _evaluator(solver)
    model, spec = robot_spec(robot)
    problem = GaitProblem(model, spec, Targets(float(speed), None if step_length is None else float(step_length),
                                               float(slope)), limits, degree=degree, c=c, nodes=nodes,
                          objective=objective, motor=motor)
    if progress is None:
        progress = bool(getattr(sys.stderr, "isatty", lambda: False)())
    base = initial_guess(problem) if x0 is None else np.asarray(x0, dtype=float).reshape(-1)
    if base.size != problem.nx:
        raise ParameterError(f"x0 has {base.size} entries; this problem has {problem.nx}")
    bounds = [(a, b) for a, b in zip(np.r_[base[:-1] - 1.5, 0.02], np.r_[base[:-1] + 1.5, 1.2])]
    o0 = problem.orbit(base)
    cost_scale = max(1.0, (problem.weight * 0.1) ** 2)
    if o0.ok and math.isfinite(o0.objective) and o0.objective > 0:
        cost_scale = o0.objective
    from ..progress import progress as bar_of

    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    best = None            # (rank, x)
    records, total_iter = [], 0
    bar = bar_of(starts, f"design {robot}", unit="start") if progress else None
    for k in range(starts):
        xs = base.copy()
        if k > 0:
            xs[:-1] += rng.normal(0.0, 0.08, xs.size - 1)
            xs[-1] *= float(rng.uniform(0.85, 1.15))
        ev = Ev(problem, cost_scale)
        f0, g0, h0 = ev.values(xs)
        ev._shape = (g0.size, h0.size)
        it = [0]

        def cb(xk, k=k, ev=ev, it=it):
            it[0] += 1
            if bar is not None:
                f, g, h = ev.values(xk)
                viol = max(float(np.max(-g, initial=0.0)), float(np.max(np.abs(h), initial=0.0)))
                unit = " N^2 m" if problem.objective == "torque" else ""
                bar.note(f"start {k + 1}/{starts} iteration {it[0]}: cost {f * cost_scale:.6g}{unit},"
                         f" max violation {viol:.3g}")

        if max(float(np.max(-g0, initial=0.0)), float(np.max(np.abs(h0), initial=0.0))) > FEAS_TOL:
            xs, n1 = _restore(ev, xs, bounds, max_iter)
            total_iter += n1
        if solver == "ipopt":
            r = _ipopt(problem, xs, bounds, cost_scale, max_iter)
            if bar is not None:
                bar.note(f"start {k + 1}/{starts}: IPOPT {r.message}, {r.nit} iterations")
        else:
            cons = [{"type": "ineq", "fun": lambda x, ev=ev: ev.values(x)[1], "jac": lambda x, ev=ev: ev.jac(x)[1]},
                    {"type": "eq", "fun": lambda x, ev=ev: ev.values(x)[2], "jac": lambda x, ev=ev: ev.jac(x)[2]}]
            with np.errstate(all="ignore"):
                r = minimize(lambda x, ev=ev: ev.values(x)[0], xs, jac=lambda x, ev=ev: ev.jac(x)[0], method="SLSQP",
                             bounds=bounds, constraints=cons, callback=cb,
                             options={"maxiter": max_iter, "ftol": 1e-9})
        total_iter += int(r.nit)
        o = problem.orbit(r.x)
        viol, name = _violation(o)
        ok = viol <= FEAS_TOL and o.ok
        records.append({"start": k + 1, "success": bool(r.success), "message": str(r.message), "iterations": int(r.nit),
                        "cost": float(o.cost), "max_violation": viol, "worst": name})
        rank = (0 if ok else 1, o.objective if ok else viol)
        again = ok and best is not None and best[0][0] == 0 and bool(r.success) and best[2] \
            and abs(o.objective - best[0][1]) <= 1e-6 * abs(best[0][1])
        if best is None or rank < best[0]:
            best = (rank, r.x.copy(), bool(r.success), o)
        if bar is not None:
            bar.update(1)
        if again:              # two converged starts found the same optimum: the remaining starts are skipped
            records[-1]["note"] = "same optimum as an earlier start; remaining starts skipped"
            break
    if bar is not None:
        bar.close()
    elapsed = time.perf_counter() - t0
    _, x, success, o = best
    margins = _margins(o)
    od = problem.orbit(x, problem.dense(4 * problem.N))
    dense = _margins(od)
    viol, name = _violation(o)
    dviol, dname = _violation(od)
    if viol <= FEAS_TOL and o.ok and dviol <= FEAS_TOL and od.ok:
        status = "optimal" if success else "feasible"
        blocking = None
        msg = (f"{status}: J = {o.cost:.6g} N^2 m at {o.speed:.4g} m/s, step {o.step_length:.4g} m, period"
               f" {o.period:.4g} s, map slope {o.delta_zero2:.4g}")
        if _refined:      # (nodes, constraint) of the coarser grids whose optimum failed between their nodes
            msg += (" (" + "; ".join(f"the {n}-node optimum failed {d!r} between the nodes" for n, d in _refined)
                    + f": solved on {problem.N} nodes)")
    elif viol <= FEAS_TOL and o.ok:
        # every constraint holds on the grid, but one fails between its nodes (the 4x finer grid): that one is
        # named (dropping constraints on the grid, as the diagnosis does, cannot tell which). Up to ``refine``
        # times, the design is solved again from this point on a grid twice as fine.
        dname = dname or "fixed_point"
        tried = None
        if len(_refined) < refine and 2 * problem.N <= 2000:
            finer = design_gait(robot, speed=speed, step_length=step_length, limits=limits, degree=degree, slope=slope,
                                c=c, starts=1, max_iter=max_iter, nodes=2 * problem.N, seed=seed, progress=False,
                                x0=x, objective=objective, motor=motor, solver=solver, refine=refine,
                                _refined=_refined + ((problem.N, dname),))
            finer.starts = records + [dict(r, note=f"refined on {2 * problem.N} nodes: {dname!r} failed between the"
                                           f" {problem.N}-node grid's nodes") for r in finer.starts]
            finer.solve_time_s += elapsed
            finer.iterations += total_iter
            if finer.feasible:
                return finer
            tried = finer
        status, blocking = "infeasible", dname
        msg = (f"infeasible: the design holds on the {problem.N}-node grid but {dname!r} fails between its nodes"
               f" (on the 4x finer grid, scaled violation {dviol:.3g}); the blocking constraint is {dname!r}")
        if tried is not None:
            msg += f"; solved again on {tried.problem.N} nodes from there: {tried.message}"
            records = tried.starts
            total_iter, elapsed = tried.iterations, tried.solve_time_s
        elif len(_refined) < refine:
            msg += f"; try nodes={2 * problem.N} (--nodes)"
    else:
        status = "infeasible"
        blocking = name if viol > FEAS_TOL or o.ok else "fixed_point"
        freed = _diagnose(problem, x, bounds, cost_scale, o, evaluator=Ev)
        how = "largest violation at the least-violating design"
        if freed:
            blocking = freed[0]
            how = "without it the restoration finds a gait" + (f"; so it does without {', '.join(map(repr, freed[1:]))}"
                                                              if len(freed) > 1 else "")
        msg = (f"infeasible: no start of {starts} found a gait; the blocking constraint is {blocking!r}"
               f" ({how}; scaled violation {max(viol, dviol):.3g})")
        if blocking == "torque":
            msg += f": peak torque {np.max(np.abs(o.tau)):.4g} N m needed, limit {problem.limits.max_torque:.4g} N m"
    return DesignResult(status, msg, blocking, problem, x, o, margins, dense, elapsed, total_iter, records, solver)


def _orbit_or_none(problem: GaitProblem, x):
    """``problem.orbit(x)``, or None where the formulation is undefined (theta+ = theta-, a singular impact)."""
    try:
        with np.errstate(all="ignore"):
            return problem.orbit(x)
    except (FloatingPointError, np.linalg.LinAlgError, ParameterError, ValueError):
        return None


def _ipopt(problem: GaitProblem, xs, bounds, cost_scale: float, max_iter: int):
    """IPOPT from ``xs`` as a scipy-like result (``x``, ``success``, ``nit``, ``message``).

    The objective is scaled by its value at ``xs`` where the orbit exists there (IPOPT's tolerances are
    absolute: a cost of 1e-4 of its scale would be optimized only loosely). The exact Hessian is tried
    first; if IPOPT does not converge with it (the smoothed ``|P|`` of the cost of transport makes the
    Lagrangian's curvature change fast), the limited-memory one from the same start (docs/design.md,
    "Solvers"). Each run is bounded by ``max_iter``.
    """
    from types import SimpleNamespace

    from .ad import HESSIAN, solve_ipopt

    o = _orbit_or_none(problem, xs)
    if o is not None and o.ok and math.isfinite(o.objective) and o.objective > 0:
        cost_scale = o.objective
    runs = []
    for hess in (HESSIAN, "limited-memory" if HESSIAN == "exact" else "exact"):
        out = solve_ipopt(problem, xs, bounds, cost_scale, margin=GRID_MARGIN, max_iter=max_iter, hessian=hess)
        x = out.x if np.all(np.isfinite(out.x)) else np.asarray(xs, dtype=float)
        runs.append((out, x, hess))
        if out.success:
            break
    nit = sum(r[0].iterations for r in runs)
    out, x, hess = runs[-1]
    if not out.success and len(runs) == 2:         # neither converged: the one nearer the feasible set
        viol = [_violation(o)[0] if (o := _orbit_or_none(problem, r[1])) is not None else math.inf for r in runs]
        out, x, hess = runs[int(np.argmin(viol))]
    note = f"{out.status} ({hess} Hessian" + (", after the exact one did not converge)" if len(runs) == 2 else ")")
    return SimpleNamespace(x=x, success=out.success, nit=nit, message=note)


def _chain(robot: str, speeds, starts: int, kw: dict, progress, label: str = "", x_start=None, on_result=None) -> list:
    """Serial continuation over ``speeds``: each warm-started from the previous feasible design (the first
    from ``x_start``), falling back to ``starts`` fresh starts; ``on_result(k, result)`` after each."""
    out, prev = [], None
    if x_start is not None:
        prev = type("Start", (), {"x": np.asarray(x_start, float)})()
    from ..progress import progress as bar_of

    bar = bar_of(len(speeds), f"design sweep {robot}{label}", unit="speed") if progress else None
    for v in speeds:
        if bar is not None:
            bar.note(f"speed {v:g} m/s")
        res = None
        if prev is not None:
            res = design_gait(robot, speed=v, starts=1, x0=prev.x, progress=False, **kw)
        if res is None or not res.feasible:
            res = design_gait(robot, speed=v, starts=starts, progress=False, **kw)
        out.append(res)
        if on_result is not None:
            on_result(len(out) - 1, res)
        if res.feasible:
            prev = res
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return out


def _chain_portable(args) -> list:
    """A worker process's chain, returned as plain data (the models' compiled kernels do not pickle)."""
    robot, speeds, starts, kw, x_start = args
    return [{"x": r.x, "status": r.status, "message": r.message, "blocking": r.blocking, "margins": r.margins,
             "dense_margins": r.dense_margins, "solve_time_s": r.solve_time_s, "iterations": r.iterations,
             "starts": r.starts, "solver": r.solver} for r in _chain(robot, speeds, starts, kw, False, x_start=x_start)]


def _rebuild(robot: str, speed: float, kw: dict, d: dict) -> DesignResult:
    model, spec = robot_spec(robot)
    sl = kw.get("step_length")
    problem = GaitProblem(model, spec, Targets(float(speed), None if sl is None else float(sl),
                                               float(kw.get("slope", 0.0))), kw.get("limits") or Limits(),
                          degree=kw.get("degree", 5), c=kw.get("c"), nodes=kw.get("nodes", 32),
                          objective=kw.get("objective", "torque"), motor=kw.get("motor"))
    return DesignResult(d["status"], d["message"], d["blocking"], problem, d["x"], problem.orbit(d["x"]),
                        d["margins"], d["dense_margins"], d["solve_time_s"], d["iterations"], d["starts"],
                        d.get("solver", "slsqp"))


def design_sweep(robot: str | Path, speeds, *, progress: bool | None = None, workers: int = 1, on_result=None,
                 **kw) -> list[DesignResult]:
    """A gait library: :func:`design_gait` at each speed by continuation, from the middle speed outward.

    The middle speed is designed first (``starts`` starts); from it one chain goes up and one down,
    each speed warm-started from its chain's previous feasible design (falling back to one fresh start
    from the reference). With ``workers = 2`` the two chains run in two processes.

    Parameters
    ----------
    robot : str or Path
        As :func:`design_gait`.
    speeds : sequence of float
        Target speeds [m/s] (1..200 of them).
    workers : int
        1 (serial) or 2 (the two chains in parallel).
    on_result : callable, optional
        ``on_result(i, result)`` as each speed's design ends (index ``i`` into ``speeds``; with two
        workers, when their chains end), e.g. to store it at once.
    **kw
        As :func:`design_gait`.

    Returns
    -------
    list of DesignResult, one per speed in the given order (infeasible ones with their blocking constraint).
    """
    from .. import _validate as V
    from ..robots.custom import is_path

    if isinstance(robot, Path) or is_path(str(robot)):
        robot = str(Path(robot).expanduser().resolve())    # the worker processes see the same file
    speeds = [float(v) for v in speeds]
    if not 1 <= len(speeds) <= 200:
        raise ParameterError(f"{len(speeds)} speeds: give 1..200")
    workers = V.integer(workers, "workers", lo=1, hi=2)
    if progress is None:
        progress = bool(getattr(sys.stderr, "isatty", lambda: False)())
    starts = kw.pop("starts", 3)
    kw.pop("x0", None)
    kw["solver"] = resolve_solver(kw.get("solver"))     # resolved once (one notice), the same in both workers
    mid = len(speeds) // 2
    def report(index):
        return None if on_result is None else (lambda k, r: on_result(index[k], r))

    first = _chain(robot, [speeds[mid]], starts, kw, progress, " (middle)", on_result=report([mid]))[0]
    results = {mid: first}
    x_start = first.x if first.feasible else None
    up, down = list(range(mid + 1, len(speeds))), list(range(mid - 1, -1, -1))
    chains = [c for c in (up, down) if c]
    if workers == 2 and len(chains) == 2:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=2) as pool:
            parts = list(pool.map(_chain_portable, [(robot, [speeds[i] for i in c], 1, kw, x_start) for c in chains]))
        for c, part in zip(chains, parts):
            for i, d in zip(c, part):
                results[i] = _rebuild(robot, speeds[i], kw, d)
                if on_result is not None:
                    on_result(i, results[i])
    else:
        for c, label in zip(chains, (" (up)", " (down)")):
            for i, r in zip(c, _chain(robot, [speeds[i] for i in c], 1, kw, progress, label, x_start=x_start,
                                      on_result=report(c))):
                results[i] = r
    return [results[i] for i in range(len(speeds))]
