r"""Periodic gaits as fixed points of the step-to-step (Poincare) map, and their stability.

A walking step maps a post-impact state ``x_k = [q, dq]`` (robot coordinates,
after relabeling) to the next one: ``x_{k+1} = P(x_k)``. A period-one gait is a
fixed point ``x* = P(x*)``; it is locally exponentially stable when every
eigenvalue (multiplier) of the Jacobian of ``P`` restricted to the section has
modulus below one (Grizzle, Abba, Plestan, IEEE TAC 46(1), 2001, section IV;
Westervelt et al., *Feedback Control of Dynamic Bipedal Robot Locomotion*,
2007, ch. 4).

Everything here is generic over the step map: anything satisfying
:class:`StepMap` (the passive compass gait, a virtual-constraint controller,
the test reference) and a :class:`Section` ``g(x) = 0`` that every post-impact
state satisfies (e.g. the swing-foot height at the impact).

Dimension reduction
-------------------
Post-impact states lie on the hypersurface ``S = {g(x) = 0}`` of dimension
``2n - 1``. Near ``x0`` the implicit function theorem writes one coordinate
``x_k`` as a function of the others wherever ``dg/dx_k != 0``; we choose ``k``
with the largest ``|dg/dx_k|`` at the start (the best-conditioned chart: the
derivative ``-grad_free g / (dg/dx_k)`` of the eliminated coordinate has the
smallest entries) and keep it for the whole computation. The *section
coordinates* are ``y = x[free]``; :meth:`Chart.lift` recovers ``x_k`` from
``g = 0`` by a bounded Newton solve. Working on ``S`` removes the trivial zero
multiplier of the full-state map (a state moved along the flow ends at the same
impact) and keeps every perturbed start a genuine post-impact state (a state
off ``S`` may, e.g., start with the swing foot under the ground).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..errors import ParameterError, ShapeError

__all__ = ["StepMap", "Section", "Chart", "MapJacobian", "FixedPoint", "fixed_point", "jacobian",
           "call_step", "foot_height_section", "walker_step_map"]

_EPS = np.finfo(float).eps


@runtime_checkable
class StepMap(Protocol):
    """One walking step from a post-impact state.

    ``step(x) -> (x_next, status)`` or ``(x_next, status, metrics)``:

    * ``x`` : ndarray (2n,), post-impact state ``[q, dq]`` [rad, rad/s], robot coordinates;
    * ``x_next`` : ndarray (2n,), the next post-impact state (after the impact and relabeling);
    * ``status`` : ``"ok"`` or the failing step's status (``"fell"``, ``"slip"``, ...);
    * ``metrics`` : optional mapping of floats, e.g. ``period`` [s], ``step_length`` [m],
      ``speed`` [m/s]; they are carried into :class:`FixedPoint` as reported.
    """

    def __call__(self, x: np.ndarray, /) -> tuple: ...


def call_step(step: StepMap, x: np.ndarray) -> tuple[np.ndarray, str, dict[str, float]]:
    """Call ``step`` and normalize its answer to ``(x_next, status, metrics)``.

    A non-finite ``x_next`` with status ``"ok"`` becomes status ``"non_finite"``.
    """
    out = step(x)
    if not isinstance(out, tuple) or len(out) not in (2, 3):
        raise ShapeError(f"step map returned {type(out).__name__}: must return (x_next, status) or "
                         "(x_next, status, metrics)")
    xn = np.asarray(out[0], dtype=float)
    status = str(out[1])
    metrics = dict(out[2]) if len(out) == 3 and out[2] is not None else {}
    if xn.shape != x.shape:
        raise ShapeError(f"step map returned x_next of shape {xn.shape} for x of shape {x.shape}")
    if status == "ok" and not np.all(np.isfinite(xn)):
        status = "non_finite"
    return xn, status, metrics


def _state(x, name: str, n: int | None = None) -> np.ndarray:
    try:
        a = np.array(x, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(f"{name} = {x!r}: must be an array of numbers") from None
    if a.ndim != 1 or (n is not None and a.size != n) or a.size < 2:
        want = f"({n},)" if n is not None else "(2n,)"
        raise ShapeError(f"{name} must have shape {want}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        i = int(np.flatnonzero(~np.isfinite(a))[0])
        raise ShapeError(f"{name}[{i}] = {a[i]!r}: must be finite")
    return a


# --------------------------------------------------------------------------- section


@dataclass(frozen=True)
class Section:
    """A Poincare section ``g(x) = 0`` of post-impact states.

    Parameters
    ----------
    guard : callable ``g(x) -> float``
        Zero on every post-impact state ``x`` (2n,); e.g. the swing-foot height [m].
    gradient : callable ``dg/dx (x) -> ndarray (2n,)``, optional
        Default: central differences with step ``eps^(1/3) max(1, |x_i|)``
        (the guard is a closed-form function, so its noise is round-off).
    name : str
    """

    guard: Callable[[np.ndarray], float]
    gradient: Callable[[np.ndarray], np.ndarray] | None = None
    name: str = ""

    def value(self, x: np.ndarray) -> float:
        return float(self.guard(x))

    def grad(self, x: np.ndarray) -> np.ndarray:
        """``dg/dx`` at ``x``, (2n,)."""
        if self.gradient is not None:
            g = np.asarray(self.gradient(x), dtype=float)
            if g.shape != x.shape:
                raise ShapeError(f"section gradient has shape {g.shape}, the state {x.shape}")
            return g
        g = np.empty_like(x)
        for i in range(x.size):
            h = _EPS ** (1 / 3) * max(1.0, abs(x[i]))
            xp, xm = x.copy(), x.copy()
            xp[i] += h
            xm[i] -= h
            g[i] = (self.value(xp) - self.value(xm)) / (2 * h)
        return g

    def chart(self, x0: np.ndarray) -> Chart:
        """The chart that eliminates the coordinate with the largest ``|dg/dx_k|`` at ``x0``."""
        g = self.grad(x0)
        k = int(np.argmax(np.abs(g)))
        if not abs(g[k]) > 0 or not np.all(np.isfinite(g)):
            raise ParameterError(f"the section gradient at x0 is {g.tolist()}: no coordinate can be eliminated")
        return Chart(self, k, tuple(i for i in range(x0.size) if i != k), x0.size)


def foot_height_section(model, slope: float = 0.0) -> Section:
    """Section of a walker's post-impact states: swing-foot height above the ground line = 0.

    Uses :func:`underwalk.model.contact.swing_foot_height` on ``x[:n]`` of the
    *relabeled* state (the old stance foot, now swinging, is on the ground at
    the impact).
    """
    from ..model.contact import swing_foot_height

    n = model.n
    return Section(lambda x: swing_foot_height(model, x[:n], slope), name=f"swing-foot height = 0 (slope {slope:g} rad)")


def walker_step_map(walker) -> StepMap:
    """The step map of a prepared hybrid walk (:class:`underwalk.hybrid.walk.Walker`).

    ``step(x)`` walks one step from ``x = [q, dq]`` (robot coordinates) and
    returns the post-impact, relabeled state with status ``"ok"``, or the
    step's own status (``fall``, ``lift_off``, ``impact_slip``, ...). Metrics:
    ``period`` (the step's duration) [s], ``step_length`` [m], ``speed`` [m/s],
    ``impact_loss`` [J]. Its ``rel_noise`` attribute is the walker's integrator
    tolerance (``max(rtol, atol)``), which :func:`jacobian` uses for its step.
    """
    n = walker.plant.n

    def step(x):
        res = walker.run(x[:n], x[n:], 1)
        s = res.steps[0]
        if res.status != "completed" or s.post_impact_q is None:
            return np.asarray(x, dtype=float), str(res.status)
        return (np.concatenate([s.post_impact_q, s.post_impact_dq]), "ok",
                {"period": s.duration, "step_length": s.step_length, "speed": s.speed, "impact_loss": s.impact_loss})
    # the integrator's tolerance is the map's accuracy: jacobian() picks its difference step from it
    step.rel_noise = float(max(walker.settings.rtol, walker.settings.atol))
    return step


@dataclass(frozen=True)
class Chart:
    """Section coordinates: all state coordinates but ``eliminated``.

    Attributes
    ----------
    section : Section
    eliminated : int
        Index ``k`` of the state coordinate recovered from ``g = 0``.
    free : tuple of int
        The section coordinates (indices into the state).
    n_state : int
        ``2n``.
    """

    section: Section
    eliminated: int
    free: tuple[int, ...]
    n_state: int

    def reduce(self, x: np.ndarray) -> np.ndarray:
        return x[list(self.free)]

    def lift(self, y: np.ndarray, guess: np.ndarray, tol: float = 1e-14, max_iter: int = 30,
             max_move: float = 0.5) -> tuple[np.ndarray, str]:
        """State on the section with free coordinates ``y``; ``x_k`` by bounded Newton from ``guess[k]``.

        Newton on ``g(x_k) = 0`` with a finite-difference ``dg/dx_k``, each move
        bounded by ``max_move`` (units of ``x_k``). Returns ``(x, status)``,
        status ``"ok"`` when ``|dx_k| <= tol max(1, |x_k|)`` or ``g`` is zero,
        else ``"lift_failed"``.
        """
        k = self.eliminated
        x = np.empty(self.n_state)
        x[list(self.free)] = y
        x[k] = guess[k]
        for _ in range(max_iter):
            g0 = self.section.value(x)
            if g0 == 0.0:
                return x, "ok"
            h = _EPS ** (1 / 3) * max(1.0, abs(x[k]))
            xp, xm = x.copy(), x.copy()
            xp[k] += h
            xm[k] -= h
            d = (self.section.value(xp) - self.section.value(xm)) / (2 * h)
            if not (d != 0 and math.isfinite(d) and math.isfinite(g0)):
                return x, "lift_failed"
            move = max(-max_move, min(max_move, -g0 / d))
            x[k] += move
            if abs(move) <= tol * max(1.0, abs(x[k])):
                return x, "ok"
        return x, "lift_failed"


# --------------------------------------------------------------------------- Jacobian


@dataclass(frozen=True, eq=False)
class MapJacobian:
    """Jacobian of the step map in section coordinates.

    Attributes
    ----------
    matrix : ndarray (2n-1, 2n-1)
        ``dy_{k+1}/dy_k``; rows and columns over :attr:`free`. With
        :attr:`richardson` the extrapolation ``(4 J(h) - J(2h)) / 3`` (central)
        or ``2 J(h) - J(2h)`` (forward), else the plain difference ``J(h)``.
    free : tuple of int
        The section coordinates (state indices).
    eliminated : int
    method : str
        ``"central"`` or ``"forward"``.
    h : ndarray (2n-1,)
        The difference steps used, per coordinate (units of the coordinate).
    error_estimate : float or None
        Richardson estimate of the error of the plain difference ``J(h)``:
        ``max |J(h) - J(2h)| / 3`` (central, error ~ h^2) or ``max |J(h) - J(2h)|``
        (forward, ~ h). The extrapolated :attr:`matrix` removes that leading
        term, so this is a conservative figure for it (on the compass gait,
        3.6e-4 against an actual 8e-8 with the default step).
    evaluations : int
        Calls of the step map.
    status : str
        ``"ok"`` or the status of a step that failed (then ``matrix`` is NaN).
    """

    matrix: np.ndarray
    free: tuple[int, ...]
    eliminated: int
    method: str
    h: np.ndarray
    error_estimate: float | None
    evaluations: int
    status: str = "ok"
    richardson: bool = False

    @property
    def multipliers(self) -> np.ndarray:
        """Eigenvalues of :attr:`matrix`, sorted by decreasing modulus."""
        ev = np.linalg.eigvals(self.matrix)
        return ev[np.argsort(-np.abs(ev), kind="stable")]


def _noise(step, rel_noise) -> float:
    """The map's relative accuracy: the argument, else ``step.rel_noise``, else 1e-10 (validated)."""
    if rel_noise is None:
        rel_noise = getattr(step, "rel_noise", 1e-10)
    if isinstance(rel_noise, bool) or not (isinstance(rel_noise, (int, float)) and 0 < rel_noise < 1):
        raise ParameterError(f"rel_noise = {rel_noise!r}: must be a number in (0, 1)")
    return float(rel_noise)


def _default_h(y: np.ndarray, method: str, rel_noise: float) -> np.ndarray:
    power = 1 / 3 if method == "central" else 1 / 2
    return rel_noise ** power * np.maximum(1.0, np.abs(y))


def _reduced_map(step, chart: Chart, guess: np.ndarray, counter: list[int]):
    def F(y):
        x, st = chart.lift(y, guess)
        if st != "ok":
            return None, st, {}
        counter[0] += 1
        xn, status, metrics = call_step(step, x)
        if status != "ok":
            return None, status, metrics
        return chart.reduce(xn), "ok", metrics
    return F


def _differences(F, y: np.ndarray, h: np.ndarray, method: str, f0: np.ndarray | None):
    m = y.size
    J = np.empty((m, m))
    for j in range(m):
        yp = y.copy()
        yp[j] += h[j]
        fp, st, _ = F(yp)
        if st != "ok":
            return None, st
        if method == "central":
            ym = y.copy()
            ym[j] -= h[j]
            fm, st, _ = F(ym)
            if st != "ok":
                return None, st
            J[:, j] = (fp - fm) / (2 * h[j])
        else:
            J[:, j] = (fp - f0) / h[j]
    return J, "ok"


def jacobian(step: StepMap, x, section: Section, *, method: str = "central", h=None, rel_noise: float | None = None,
             richardson: bool = True, chart: Chart | None = None) -> MapJacobian:
    r"""Jacobian of the step map on the section, by finite differences of the map.

    Parameters
    ----------
    step : StepMap
    x : array_like (2n,)
        A post-impact state on the section (usually the fixed point).
    section : Section
    method : {"central", "forward"}
    h : float or array_like (2n-1,), optional
        Difference steps on the section coordinates. Default
        ``rel_noise^(1/3) max(1, |y_j|)`` (central) or ``rel_noise^(1/2) max(1, |y_j|)`` (forward).
    rel_noise : float, optional
        Relative accuracy of one evaluation of the step map (about the
        integrator's tolerance; round-off ``eps`` only for a closed-form map).
        Default: the step map's ``rel_noise`` attribute if it has one
        (:func:`walker_step_map` sets the walker's ``rtol``), else 1e-10.
    richardson : bool
        Also difference with ``2h`` and report the Richardson error estimate.
    chart : Chart, optional
        Section coordinates to use (default: :meth:`Section.chart` at ``x``).

    Returns
    -------
    MapJacobian

    Notes
    -----
    Why this step: a central difference of a map evaluated with absolute error
    ``e`` has error ``h^2 |P'''| / 6 + e / h``, smallest at
    ``h ~ (3 e / |P'''|)^(1/3)``, giving an error ~ ``e^(2/3)``. The error of an
    adaptive integration does not vary smoothly with the start (the step
    sequence changes), so ``e`` is the integration tolerance, not round-off:
    ``rel_noise = 1e-10`` gives ``h ~ 5e-4`` and a Jacobian good to about
    ``1e-7``; the machine-epsilon choice ``h ~ 6e-6`` would leave an error
    ``e / h ~ 2e-5``. Forward differences balance ``h |P''| / 2`` against
    ``e / h``: ``h ~ e^(1/2)``. The Richardson check (``J(h)`` against
    ``J(2h)``) measures the actual truncation error and exposes a bad scale;
    the extrapolated matrix is then returned (its error is ``O(h^4) + e / h``:
    on the compass gait at rtol 1e-11 and the default step, 8e-8 against the
    variational-equation Jacobian, where the plain ``J(h)`` is off by 3.6e-4 -
    a strongly curved map).
    Cost: ``2 (2n - 1)`` steps (central), twice that with ``richardson``.
    """
    if method not in ("central", "forward"):
        raise ParameterError(f"method = {method!r}: must be 'central' or 'forward'")
    rel_noise = _noise(step, rel_noise)
    x = _state(x, "x")
    chart = chart or section.chart(x)
    y = chart.reduce(x)
    if h is None:
        hv = _default_h(y, method, rel_noise)
    else:
        hv = np.broadcast_to(np.asarray(h, dtype=float), y.shape).copy()
        if not np.all(np.isfinite(hv)) or np.any(hv <= 0):
            raise ParameterError(f"h = {h!r}: difference steps must be positive and finite")
    counter = [0]
    F = _reduced_map(step, chart, x, counter)
    f0 = None
    if method == "forward":
        f0, st, _ = F(y)
        if st != "ok":
            return _failed_jacobian(chart, method, hv, counter[0], st)
    J, st = _differences(F, y, hv, method, f0)
    if st != "ok":
        return _failed_jacobian(chart, method, hv, counter[0], st)
    err = None
    if richardson:
        J2, st = _differences(F, y, 2 * hv, method, f0)
        if st != "ok":
            return _failed_jacobian(chart, method, hv, counter[0], st)
        if method == "central":  # J(h) = J + c h^2 + O(h^4): eliminate the h^2 term
            err = float(np.max(np.abs(J - J2)) / 3.0)
            J = (4.0 * J - J2) / 3.0
        else:  # J(h) = J + c h + O(h^2)
            err = float(np.max(np.abs(J - J2)))
            J = 2.0 * J - J2
    return MapJacobian(J, chart.free, chart.eliminated, method, hv, err, counter[0], richardson=richardson)


def _failed_jacobian(chart, method, h, evals, status):
    m = len(chart.free)
    return MapJacobian(np.full((m, m), np.nan), chart.free, chart.eliminated, method, h, None, evals, status)


# --------------------------------------------------------------------------- fixed point


@dataclass(frozen=True, eq=False)
class FixedPoint:
    """A period-one gait: fixed point of the step map and its stability.

    Attributes
    ----------
    x : ndarray (2n,)
        The post-impact state ``[q, dq]`` [rad, rad/s] (the last iterate if not converged).
    status : str
        ``"converged"``, ``"max_iter"``, ``"step_failed"``, ``"singular"`` or ``"stalled"``.
    message : str
    iterations : int
        Newton iterations.
    residual : float
        ``max |P(x) - x|`` over the full state at :attr:`x` (NaN if the step failed).
    history : tuple of float
        Residual (section coordinates, max norm) before each iteration.
    evaluations : int
        Step-map calls in total.
    free, eliminated :
        The section chart (see :class:`Chart`).
    jacobian : MapJacobian or None
        At :attr:`x`, when converged.
    metrics : dict
        What the step map reported for the step from :attr:`x` (``period``, ``step_length``, ``speed``, ...).
    """

    x: np.ndarray
    status: str
    message: str
    iterations: int
    residual: float
    history: tuple[float, ...]
    evaluations: int
    free: tuple[int, ...]
    eliminated: int
    jacobian: MapJacobian | None = None
    metrics: Mapping[str, float] = field(default_factory=dict)

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def q(self) -> np.ndarray:
        return self.x[: self.x.size // 2]

    @property
    def dq(self) -> np.ndarray:
        return self.x[self.x.size // 2:]

    @property
    def multipliers(self) -> np.ndarray | None:
        """Eigenvalues of the section Jacobian, decreasing modulus (None without a Jacobian)."""
        if self.jacobian is None or self.jacobian.status != "ok":
            return None
        return self.jacobian.multipliers

    @property
    def max_multiplier(self) -> float | None:
        mu = self.multipliers
        return None if mu is None else float(np.max(np.abs(mu)))

    @property
    def stable(self) -> bool | None:
        """``max |lambda| < 1`` (local exponential stability); None without multipliers."""
        r = self.max_multiplier
        return None if r is None else bool(r < 1.0)

    @property
    def period(self) -> float | None:
        """Step duration [s] if the step map reports ``period``."""
        v = self.metrics.get("period")
        return None if v is None else float(v)

    @property
    def step_length(self) -> float | None:
        v = self.metrics.get("step_length")
        return None if v is None else float(v)

    @property
    def speed(self) -> float | None:
        v = self.metrics.get("speed")
        if v is None and self.period and self.step_length is not None:
            v = self.step_length / self.period
        return None if v is None else float(v)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary (multipliers as ``[re, im]`` pairs)."""
        mu = self.multipliers
        jac = self.jacobian
        return {
            "status": self.status,
            "message": self.message,
            "fixed_point": {"q": self.q.tolist(), "dq": self.dq.tolist()},
            "residual": _num(self.residual),
            "iterations": self.iterations,
            "evaluations": self.evaluations,
            "period": self.period,
            "step_length": self.step_length,
            "speed": self.speed,
            "multipliers": None if mu is None else [[float(z.real), float(z.imag)] for z in mu],
            "max_multiplier": self.max_multiplier,
            "stable": self.stable,
            "section": {"free": list(self.free), "eliminated": self.eliminated},
            "jacobian": None if jac is None else {
                "method": jac.method, "h": jac.h.tolist(), "error_estimate": jac.error_estimate,
                "matrix": jac.matrix.tolist() if jac.status == "ok" else None, "status": jac.status},
            "metrics": {k: _num(v) for k, v in self.metrics.items()},
        }

    def plot(self, ax=None):
        """The multipliers in the complex plane with the unit circle; returns the figure."""
        from matplotlib.figure import Figure

        if ax is None:
            fig = Figure(figsize=(4.2, 4.2))
            ax = fig.add_subplot()
        else:
            fig = ax.figure
        t = np.linspace(0, 2 * np.pi, 361)
        ax.plot(np.cos(t), np.sin(t), color="0.6", lw=1, label="|lambda| = 1")
        mu = self.multipliers
        if mu is not None:
            ax.plot(mu.real, mu.imag, "x", ms=9, mew=2, color="C3" if not self.stable else "C0", label="multipliers")
        ax.axhline(0, color="0.85", lw=0.8)
        ax.axvline(0, color="0.85", lw=0.8)
        ax.set_aspect("equal")
        r = max(1.1, 1.1 * (self.max_multiplier or 0))
        ax.set_xlim(-r, r)
        ax.set_ylim(-r, r)
        ax.set_xlabel("Re")
        ax.set_ylabel("Im")
        verdict = {True: "stable", False: "unstable", None: "no multipliers"}[self.stable]
        ax.set_title(f"Poincare multipliers ({verdict})")
        ax.legend(loc="upper right", fontsize=8)
        return fig


def _num(v):
    v = float(v)
    return v if math.isfinite(v) else None


def fixed_point(step: StepMap, x0, section: Section, *, tol: float = 1e-10, max_iter: int = 30,
                max_move: float = 0.5, h=None, rel_noise: float | None = None, with_jacobian: bool = True,
                presteps: int = 1) -> FixedPoint:
    r"""Period-one gait by damped Newton on the section coordinates.

    Solves ``F(y) = y_+(y) - y = 0``, ``y`` the section coordinates
    (module docstring: one coordinate is eliminated through ``g = 0``), with the
    Jacobian of ``F`` by central differences (:func:`jacobian`, no Richardson
    inside the loop): ``(J - I) d = -F``. Each move is bounded
    (``max |d| <= max_move``) and damped by backtracking (halving up to 8
    times until ``|F|`` decreases, or a failed trial step is avoided).

    Parameters
    ----------
    step : StepMap
    x0 : array_like (2n,)
        Start: any state from which the walker reaches a strike.
    presteps : int
        Steps taken from ``x0`` before Newton (default 1), so that the
        iteration starts from a genuine post-impact state. With 0, ``x0``
        must be post-impact; one off the section (``|g(x0)| > 1e-9``) is still
        mapped onto it by one step. Why the default: a section such as the
        swing-foot height also vanishes on states that are not post-impact
        (the compass gait's legs together at mid-stance, the textbook's start).
    section : Section
    tol : float
        Convergence: ``max |F| <= tol`` [units of the state: rad, rad/s].
    max_iter : int
        Newton iterations at most.
    max_move : float
        Largest Newton move per coordinate.
    h, rel_noise :
        Difference steps; see :func:`jacobian`.
    with_jacobian : bool
        At convergence, the Jacobian with the Richardson check, the
        multipliers and the verdict.

    Returns
    -------
    FixedPoint
        ``status``: ``"converged"``; ``"max_iter"``; ``"step_failed"`` (the
        map fails at the iterate, or at every damped trial); ``"singular"``
        (the smallest singular value of ``J - I`` below ``10 rel_noise^(2/3) max(1, max|J|)``,
        the accuracy of the difference Jacobian: a multiplier at 1, e.g. a
        neutral direction); ``"stalled"`` (no decrease of ``|F|`` along the
        Newton direction, e.g. at the noise floor of the map above ``tol``).
    """
    for nm, v in (("tol", tol), ("max_move", max_move)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ParameterError(f"{nm} = {v!r}: must be a positive number")
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
        raise ParameterError(f"max_iter = {max_iter!r}: must be an int >= 1")
    rel_noise = _noise(step, rel_noise)
    x = _state(x0, "x0")
    if isinstance(presteps, bool) or not isinstance(presteps, int) or not 0 <= presteps <= 10_000:
        raise ParameterError(f"presteps = {presteps!r}: an int in 0..10000")
    evals = 0
    free_default = tuple(range(1, x.size))

    def failed(status, msg, x, hist=(), it=0, free=free_default, elim=0):
        return FixedPoint(x, status, msg, it, float("nan"), tuple(hist), evals, free, elim)

    for k in range(max(presteps, 1 if abs(section.value(x)) > 1e-9 else 0)):
        xn, st, _ = call_step(step, x)
        evals += 1
        if st != "ok":
            return failed("step_failed", f"step {k + 1} from x0 (before Newton) ends with status {st!r}", x)
        x = xn
    chart = section.chart(x)
    x, st = chart.lift(chart.reduce(x), x)
    if st != "ok":
        return failed(st, "could not put x0 on the section", x, free=chart.free, elim=chart.eliminated)
    counter = [0]
    F = _reduced_map(step, chart, x, counter)
    y = chart.reduce(x)
    fy, st, metrics = F(y)
    if st != "ok":
        evals += counter[0]
        return failed("step_failed", f"the step from x0 ends with status {st!r}", x, free=chart.free,
                      elim=chart.eliminated)
    r = fy - y
    nr = float(np.max(np.abs(r)))
    hist = [nr]
    status, msg, it = "max_iter", f"no convergence to {tol:g} in {max_iter} iterations", 0
    for it in range(1, max_iter + 1):
        if nr <= tol:
            status, msg, it = "converged", f"|P(x) - x| = {nr:.2e} <= {tol:g}", it - 1
            break
        hv = _default_h(y, "central", rel_noise) if h is None else np.broadcast_to(np.asarray(h, float), y.shape)
        J, st = _differences(F, y, hv, "central", None)
        if st != "ok":
            status, msg = "step_failed", f"a difference step near the iterate ends with status {st!r}"
            break
        A = J - np.eye(y.size)
        sv = np.linalg.svd(A, compute_uv=False)
        # a difference Jacobian is good to ~ rel_noise^(2/3) (see jacobian): below 10x that,
        # J - I cannot be told from singular
        if not sv[-1] > 10.0 * rel_noise ** (2 / 3) * max(1.0, float(np.max(np.abs(J)))):
            status, msg = "singular", (f"J - I is singular to the accuracy of the difference Jacobian (smallest "
                                       f"singular value {sv[-1]:.2e}): a multiplier at 1, no isolated fixed point here")
            break
        d = np.linalg.solve(A, -r)
        big = float(np.max(np.abs(d)))
        if big > max_move:
            d *= max_move / big
        lam, accepted, last = 1.0, False, "ok"
        for _ in range(9):
            ft, st, mt = F(y + lam * d)
            if st == "ok":
                rt = ft - (y + lam * d)
                nt = float(np.max(np.abs(rt)))
                if nt < nr:
                    y, fy, r, nr, metrics, accepted = y + lam * d, ft, rt, nt, mt, True
                    break
            last = st
            lam *= 0.5
        hist.append(nr)
        if not accepted:
            if last != "ok":
                status, msg = "step_failed", f"every damped Newton trial failed (last status {last!r})"
            else:
                status, msg = "stalled", f"|P(x) - x| = {nr:.2e} does not decrease along the Newton direction"
            break
    else:
        if nr <= tol:
            status, msg, it = "converged", f"|P(x) - x| = {nr:.2e} <= {tol:g}", max_iter
    x, _ = chart.lift(y, x)
    # the full-state residual, including the eliminated coordinate
    counter[0] += 1
    xn, st, metrics_x = call_step(step, x)
    residual = float(np.max(np.abs(xn - x))) if st == "ok" else float("nan")
    if st == "ok":
        metrics = metrics_x
    evals += counter[0]
    jac = None
    if status == "converged" and with_jacobian:
        jac = jacobian(step, x, section, method="central", h=h, rel_noise=rel_noise, richardson=True, chart=chart)
        evals += jac.evaluations
    return FixedPoint(x, status, msg, it, residual, tuple(hist), evals, chart.free, chart.eliminated, jac, metrics)
