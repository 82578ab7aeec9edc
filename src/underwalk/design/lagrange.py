r"""The thesis's Lagrange constraints (4.28)-(4.32) with their knots optimized: a periodic gait in the thesis's form.

The thesis writes every actuated coordinate of the CTU 4-link as a Lagrange interpolant of the
stance shank angle ``q1`` through a few hand-picked knots (4.2.3: four per joint,
``constraints.preset("lagrange4")``) and finds no periodic step. :func:`design_lagrange` keeps that
form -- phase ``q1``, each of ``q2, q3, q4`` the Lagrange polynomial through ``K`` knots -- and lets the
gait designer (:mod:`underwalk.design.solve`) choose the knot values and the end of the step so that
the gait is exactly periodic on the hybrid zero dynamics, exponentially stable, at a target speed and
inside the designer's named limits.

Why the Bezier designer, unchanged
----------------------------------
A Lagrange interpolant through ``K`` distinct knots is a polynomial of degree ``K - 1`` in ``q1``; with
the phase ``theta = q1`` (``c = e1``) the normalized phase ``s = (q1 - q1+) / (q1- - q1+)`` is affine in
``q1``, so it is also exactly a Bezier polynomial of degree ``M = K - 1`` in ``s``. Fixing the knot
abscissae as fractions ``f_0 = 0 < f_1 < ... < f_{K-1} = 1`` of the step, ``x_i = q1+ + f_i (q1- - q1+)``,
the knot values are ``y_i = sum_k A_k B_{k,M}(f_i)``: a fixed invertible linear map of the Bezier
coefficients (the Bernstein collocation matrix at distinct nodes is nonsingular). Optimizing the
knots is therefore the same problem as optimizing the coefficients; the designer's impact invariance
(the first two coefficients from the impact map, :class:`~underwalk.design.problem.GaitProblem`) becomes
"the first knot is the relabeled pre-impact posture and the slope at ``q1+`` the post-impact velocity
direction", and holds for every knot set. :func:`design_lagrange` runs
:func:`~underwalk.design.solve.design_gait` with ``c = e1`` and degree ``K - 1`` and converts the optimum
to knots (:func:`lagrange_points`).

The knot abscissae move with the step (``q1+`` and ``q1-`` are results of the design: ``q1-`` is a
decision variable and ``q1+`` the relabeled ``q1-`` posture's phase), so they are fixed as fractions of
the step: for ``K = 4`` the thesis's own positions (4.31)-(4.32), ``(q1 - q1i) / (q1f - q1i)`` of its
knots ``q1 = -0.1213, 0, 0.2, 0.339`` (``q2``) and ``-0.1213, 0, 0.15, 0.339`` (``q3``, ``q4``); for other
``K`` the Chebyshev-Lobatto points ``(1 - cos(pi i / (K - 1))) / 2`` (well conditioned interpolation);
or your own. For ``K = 4`` the designer's start is the thesis's ``lagrange4`` itself (a cubic is a
degree-3 Bezier exactly), so the optimizer starts from the thesis's constraints and makes them periodic.

Output
------
:func:`write_lagrange` writes the gait file (:func:`underwalk.design.gaitfile.write_gait`: ``underwalk
walk``, ``underwalk gait`` take it) and a scenario in the thesis's form (:func:`scenario_text`: the
layout of the shipped ``thesis-lagrange4`` with ``[constraints.q2]`` ... ``kind = "lagrange"``,
``points = [[q1, value], ...]`` and the thesis's knots in comments beside the designed ones), which
``underwalk walk``, ``underwalk simulate`` and ``underwalk gait`` read like any scenario.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigError, ParameterError
from .problem import Limits, Motor
from .solve import MAX_REFINE, DesignResult, design_gait, robot_spec

__all__ = ["LagrangeDesign", "design_lagrange", "check_robot", "lagrange_points", "thesis_fractions", "default_fractions",
           "scenario_data", "scenario_text", "write_lagrange_scenario", "write_lagrange", "knot_table",
           "MIN_KNOTS", "MAX_KNOTS"]

#: knots per joint: at least the thesis's four (degree 3: two coefficients are fixed by impact invariance, two stay
#: free per joint), at most 13 (the designer's Bezier degree bound 12)
MIN_KNOTS, MAX_KNOTS = 4, 13

#: the thesis's canonical coordinate names (chapter 4: q1 stance shank, q2 hip, q3 stance knee, q4 swing knee)
_THESIS = ("q1", "q2", "q3", "q4")


def _bernstein(s: np.ndarray, M: int) -> np.ndarray:
    """Bernstein basis of degree ``M`` at ``s``: (len(s), M+1)."""
    s = np.asarray(s, dtype=float)
    return np.stack([math.comb(M, k) * s ** k * (1.0 - s) ** (M - k) for k in range(M + 1)], axis=1)


def default_fractions(knots: int) -> np.ndarray:
    """Chebyshev-Lobatto fractions ``(1 - cos(pi i / (K - 1))) / 2``, ``i = 0..K-1`` (both ends included)."""
    i = np.arange(knots)
    f = 0.5 * (1.0 - np.cos(np.pi * i / (knots - 1)))
    f[0], f[-1] = 0.0, 1.0
    return f


def thesis_fractions() -> dict[str, np.ndarray]:
    """The thesis's knot positions (4.31), (4.32), (4.30) as fractions of its step, per thesis coordinate.

    ``q2``: ``q1 = -0.1213, 0, 0.2, 0.339``; ``q3`` and ``q4``: ``-0.1213, 0, 0.15, 0.339``, each
    ``(q1 - q1i) / (q1f - q1i)`` (``constraints.preset("lagrange4")``).
    """
    from ..constraints import preset

    cs = preset("lagrange4")
    out = {}
    for idx, fn in cs.items():
        x = np.asarray(fn.nodes, dtype=float)
        out[_THESIS[idx]] = (x - x[0]) / (x[-1] - x[0])
    return out


def thesis_points() -> dict[str, np.ndarray]:
    """The thesis's knots ``(q1, value)`` of ``lagrange4`` per thesis coordinate, (4, 2) each [rad]."""
    from ..constraints import preset

    return {_THESIS[idx]: np.column_stack([fn.nodes, fn.values]) for idx, fn in preset("lagrange4").items()}


def _check_fractions(f, knots: int, what: str) -> np.ndarray:
    try:
        a = np.asarray(f, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} = {f!r}: a sequence of {knots} numbers in [0, 1]") from None
    if a.size != knots:
        raise ParameterError(f"{what} has {a.size} fractions; knots = {knots} needs {knots}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{what} = {a.tolist()}: every fraction must be finite")
    if a[0] != 0.0 or a[-1] != 1.0:
        raise ParameterError(f"{what} = {a.tolist()}: the first fraction must be 0 and the last 1 (the knots include"
                             " the start and the end of the step, as the thesis's do)")
    if not np.all(np.diff(a) > 0):
        raise ParameterError(f"{what} = {a.tolist()}: the fractions must increase strictly (distinct knots)")
    return a


def lagrange_points(A, theta_plus: float, theta_minus: float, fractions) -> list[np.ndarray]:
    """Knots ``(q1_i, value_i)`` of Bezier rows ``A`` (k, M+1) in ``s``, at ``q1_i = q1+ + f_i (q1- - q1+)``.

    Parameters
    ----------
    A : array_like (k, M+1)
        Bezier coefficients [rad] of the ``k`` constrained coordinates in ``s = (q1 - q1+) / (q1- - q1+)``.
    theta_plus, theta_minus : float
        ``q1+``, ``q1-`` [rad] (the phase is ``q1``).
    fractions : sequence of (M+1,) arrays
        Per row, the knot positions as fractions of the step (0 first, 1 last, increasing).

    Returns
    -------
    list of ndarray (M+1, 2)
        Per row, the knots sorted by increasing ``q1`` (the Lagrange interpolant through them is the
        Bezier polynomial exactly: both have degree ``M`` and agree at ``M + 1`` distinct points).
    """
    A = np.asarray(A, dtype=float)
    M = A.shape[1] - 1
    out = []
    for row, f in zip(A, fractions):
        f = np.asarray(f, dtype=float)
        if f.size != M + 1:
            raise ParameterError(f"{f.size} fractions for a Bezier polynomial of degree {M}: needs {M + 1}")
        y = _bernstein(f, M) @ row
        x = theta_plus + f * (theta_minus - theta_plus)
        order = np.argsort(x)
        out.append(np.column_stack([x[order], y[order]]))
    return out


@dataclass(eq=False)
class LagrangeDesign:
    """A gait in the thesis's Lagrange form (:func:`design_lagrange`).

    Attributes
    ----------
    design : DesignResult
        The designer's result (phase ``c = e1``, Bezier degree ``knots - 1``): its orbit, margins, status.
    knots : int
        Knots per constrained coordinate (``K``).
    fractions : dict of str -> ndarray (K,)
        Per constrained coordinate (by the model's name), the knot positions as fractions of the step.
    points : dict of str -> ndarray (K, 2)
        Per constrained coordinate, the knots ``(q1, value)`` [rad], increasing in ``q1``: the thesis's
        (4.31)-(4.32) form of the designed constraints.
    """

    design: DesignResult
    knots: int
    fractions: dict
    points: dict

    @property
    def status(self) -> str:
        return self.design.status

    @property
    def feasible(self) -> bool:
        return self.design.feasible

    @property
    def message(self) -> str:
        return self.design.message

    def constraint_set(self):
        """The designed constraints as a ConstraintSet of :class:`~underwalk.constraints.Lagrange` in ``q1``."""
        from ..constraints import ConstraintSet, Lagrange

        p = self.design.problem
        names = p.model.coords.names
        funcs = {j: Lagrange(self.points[names[j]], label=f"Phi{j + 1}, designed ({self.knots} knots)")
                 for j in p.act}
        return ConstraintSet(funcs, phase_index=p.u, n=p.model.n, name=f"designed lagrange{self.knots}",
                             description=f"thesis (4.31)-(4.32) form, {self.knots} knots per joint, optimized and"
                                         " impact invariant (underwalk.design.lagrange)")

    def summary(self) -> dict:
        """The design's summary (:meth:`DesignResult.summary`) with ``form``, ``knots`` and the knots."""
        d = self.design.summary()
        d.update({"form": "lagrange", "knots": self.knots,
                  "points": {k: v.tolist() for k, v in self.points.items()},
                  "fractions": {k: v.tolist() for k, v in self.fractions.items()}})
        return d


def _resolve_fractions(fractions, knots: int, names: list[str], canon: list[str]) -> dict:
    """Fractions per constrained coordinate (model names ``names``, thesis names ``canon``)."""
    if fractions is None:
        if knots == 4:
            th = thesis_fractions()
            return {n: th[c] for n, c in zip(names, canon)}
        f = default_fractions(knots)
        return {n: f.copy() for n in names}
    if isinstance(fractions, dict):
        unknown = [k for k in fractions if k not in names]
        if unknown:
            raise ParameterError(f"fractions: no constrained coordinate {unknown[0]!r} (they are {', '.join(names)})")
        base = _resolve_fractions(None, knots, names, canon)
        base.update({k: _check_fractions(v, knots, f"fractions[{k!r}]") for k, v in fractions.items()})
        return base
    f = _check_fractions(fractions, knots, "fractions")
    return {n: f.copy() for n in names}


def check_robot(robot: str | Path):
    """``(model, spec)`` of ``robot`` if it can take the thesis's Lagrange form (the CTU 4-link's structure).

    Raises
    ------
    ConfigError
        A robot of another family (the form needs the stance shank ``q1`` as the phase and
        constraints on ``q2, q3, q4``).
    """
    model, spec = robot_spec(robot)
    if (spec.family or spec.name) != "four-link-ctu":
        raise ConfigError(f"robot {str(robot)!r} is designed as {spec.family or spec.name}: the thesis's Lagrange form"
                          " (phase q1, constraints on q2, q3, q4) is for the CTU 4-link walker (four-link-ctu or a robot"
                          " file of its structure)")
    return model, spec


def design_lagrange(robot: str | Path = "four-link-ctu", *, speed: float, knots: int = 4, fractions=None,
                    step_length: float | None = None, limits: Limits | None = None, slope: float = 0.0,
                    starts: int = 3, max_iter: int = 150, nodes: int = 32, seed: int = 0,
                    progress: bool | None = None, x0=None, objective: str = "torque",
                    motor: Motor | dict | None = None, solver: str | None = None,
                    refine: int = MAX_REFINE) -> LagrangeDesign:
    """Design a periodic gait in the thesis's Lagrange form: phase ``q1``, ``K`` optimized knots per joint.

    Parameters
    ----------
    robot : str or Path
        ``four-link-ctu`` or a robot file of the CTU 4-link's structure (:mod:`underwalk.design.robot`):
        the thesis's form needs its stance shank ``q1`` as the phase.
    speed : float
        Target average speed [m/s].
    knots : int
        Knots per constrained coordinate, ``K`` in 4..13 (the thesis: 4); the polynomials have degree ``K - 1``.
    fractions : sequence or dict, optional
        Knot positions as fractions of the step (first 0, last 1, increasing): one sequence for every joint,
        or a dict ``{coordinate name: sequence}`` for some. Default: the thesis's positions for ``K = 4``
        (:func:`thesis_fractions`), Chebyshev-Lobatto points otherwise (:func:`default_fractions`).
    step_length, limits, slope, starts, max_iter, nodes, seed, progress, x0, objective, motor, solver, refine
        As :func:`underwalk.design.design_gait` (``x0``: a previous design's ``design.x`` of the same ``K``).

    Returns
    -------
    LagrangeDesign
        ``design`` (the :class:`DesignResult`, also for an infeasible design), ``points`` (the knots).

    Raises
    ------
    ParameterError
        ``knots`` outside 4..13, bad ``fractions``, or the designer's own checks.
    ConfigError
        A robot that is not of the CTU 4-link's structure.
    """
    if isinstance(knots, bool) or not isinstance(knots, (int, np.integer)) or not MIN_KNOTS <= int(knots) <= MAX_KNOTS:
        raise ParameterError(f"knots = {knots!r}: an int in {MIN_KNOTS}..{MAX_KNOTS} (Lagrange knots per joint; the"
                             " thesis uses 4)")
    knots = int(knots)
    model, spec = check_robot(robot)
    perm = list(spec.perm) or list(range(model.n))
    u = perm[0]                               # the model coordinate of the thesis's q1 (stance shank)
    act = [j for j in range(model.n) if j != u]
    names = [model.coords.names[j] for j in act]
    canon = [_THESIS[perm.index(j)] for j in act]
    fr = _resolve_fractions(fractions, knots, names, canon)
    c = np.zeros(model.n)
    c[u] = 1.0
    res = design_gait(robot, speed=speed, step_length=step_length, limits=limits, degree=knots - 1, slope=slope,
                      c=c, starts=starts, max_iter=max_iter, nodes=nodes, seed=seed, progress=progress, x0=x0,
                      objective=objective, motor=motor, solver=solver, refine=refine)
    o = res.orbit
    pts = lagrange_points(o.A, o.theta_plus, o.theta_minus, [fr[n] for n in names])
    return LagrangeDesign(res, knots, fr, dict(zip(names, pts)))


def knot_table(result: LagrangeDesign) -> list[dict]:
    """Rows ``{coordinate, knot, q1, value, thesis_q1, thesis_value}`` (thesis columns for ``K = 4`` only, else NaN).

    The thesis's knots are those of ``lagrange4`` (4.31), (4.32), (4.30); the designed knots sit at the same
    fractions of the (designed) step when the default fractions are used.
    """
    p = result.design.problem
    perm = list(p.spec.perm) or list(range(p.model.n))
    th = thesis_points() if result.knots == 4 else {}
    rows = []
    for j in p.act:
        name = p.model.coords.names[j]
        ref = th.get(_THESIS[perm.index(j)])
        for i, (x, y) in enumerate(result.points[name]):
            rows.append({"coordinate": name, "knot": i, "q1": float(x), "value": float(y),
                         "thesis_q1": float(ref[i, 0]) if ref is not None else math.nan,
                         "thesis_value": float(ref[i, 1]) if ref is not None else math.nan})
    return rows


# ---------------------------------------------------------------------------------------------- the scenario


def scenario_data(result: LagrangeDesign, *, omega: float = 40.0, steps: int = 10, src: str = "<memory>") -> dict:
    """Scenario tables of the design in the thesis's form (the gait file's tables with Lagrange constraints).

    Everything but ``[constraints]`` is what the gait file gives a scenario
    (:func:`underwalk.design.gaitfile.gait_to_scenario`: the fixed point as ``[initial]``, output poles at
    ``-omega``, the walking stop rule, rtol 1e-10); ``[constraints]`` holds one ``kind = "lagrange"`` table per
    constrained coordinate (phase ``q1``, the scenario default), and ``[target] end`` is the pre-impact posture.
    """
    from .gaitfile import gait_data, gait_to_scenario

    if not result.feasible:
        raise ParameterError(f"the design is {result.status}: no gait to write ({result.message})")
    res = result.design
    sc = gait_to_scenario(gait_data(res, omega=omega, steps=steps), src)
    p = res.problem
    if p.u != 0:
        raise ConfigError(f"{p.spec.name}: the stance shank is coordinate {p.u + 1}; a scenario's Lagrange constraints"
                          " are functions of coordinate 1")
    cons = {"name": f"designed lagrange{result.knots} ({p.spec.name}, {p.targets.speed:g} m/s)"}
    for name, pts in result.points.items():
        cons[name] = {"kind": "lagrange", "points": [[float(a), float(b)] for a, b in pts]}
    sc["constraints"] = cons
    sc["scenario"]["name"] = f"designed-lagrange{result.knots}"
    sc["scenario"]["description"] = (f"the thesis's Lagrange constraints (4.31)-(4.32), {result.knots} knots per joint,"
                                     f" optimized by underwalk design: periodic at {res.orbit.speed:.4g} m/s")
    sc["target"] = {"end": [float(v) for v in res.orbit.q[:, -1]]}
    return sc


def _toml(v) -> str:
    """One TOML value: bool, int, float (round-trip repr), str (JSON escapes are TOML's), or a list of these."""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if not math.isfinite(f):
            raise ParameterError(f"value {f!r} cannot be written to a scenario file")
        return repr(f)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    raise ParameterError(f"value {v!r} of type {type(v).__name__} cannot be written to a scenario file")


_ORDER = ("scenario", "constraints", "initial", "control", "ground", "walk", "stop", "run", "target")


def scenario_text(result: LagrangeDesign, **kw) -> str:
    """The scenario file (TOML) of :func:`scenario_data`, laid out like the shipped ``thesis-lagrange4``.

    Comments give the design's figures and, beside each designed knot, the thesis's knot of the same index
    (``K = 4``), so ``diff`` against ``underwalk/scenarios/thesis-lagrange4.toml`` reads as the thesis's
    constraints made periodic.
    """
    sc = scenario_data(result, **kw)
    res = result.design
    o = res.orbit
    th = {r["coordinate"]: [] for r in knot_table(result)}
    for r in knot_table(result):
        th[r["coordinate"]].append(r)
    eq = {"q2": "(4.31)", "q3": "(4.32)", "q4": "(4.30)"}
    lines = [
        f"# The thesis's Lagrange constraints, {result.knots} knots per joint, with the knots optimized by underwalk",
        "# design (underwalk.design.lagrange): impact invariant and periodic on the hybrid zero dynamics.",
        f"# {res.message}; peak torque {float(np.max(np.abs(o.tau))):.4g} N m.",
        "# Phase q1 (stance shank), knots as (q1, value) [rad]; the thesis's (4.31), (4.32), (4.30) in comments.",
        "# Walk it: underwalk walk THIS.toml --steps 50 (start: the designed fixed point, poles -omega).",
    ]
    for table in _ORDER:
        if table not in sc:
            continue
        body = sc[table]
        lines.append("")
        lines.append(f"[{table}]")
        subs = []
        for key, val in body.items():
            if isinstance(val, dict):
                subs.append((key, val))
                continue
            lines.append(f"{key} = {_toml(val)}")
        for key, val in subs:
            lines.append("")
            ref = th.get(key, [])
            if ref and math.isfinite(ref[0]["thesis_q1"]):
                pts = "[" + ", ".join(f"({r['thesis_q1']:g}, {r['thesis_value']:g})" for r in ref) + "]"
                lines.append(f"# thesis {eq.get(key, '')}: {pts}".replace("  ", " "))
            lines.append(f"[{table}.{key}]")
            for k2, v2 in val.items():
                if k2 == "points":
                    lines.append("points = [")
                    for i, pair in enumerate(v2):
                        note = ""
                        if i < len(ref) and math.isfinite(ref[i]["thesis_q1"]):
                            note = f"   # thesis ({ref[i]['thesis_q1']:g}, {ref[i]['thesis_value']:g})"
                        lines.append(f"    {_toml(list(pair))},{note}")
                    lines.append("]")
                else:
                    lines.append(f"{k2} = {_toml(v2)}")
    return "\n".join(lines) + "\n"


def write_lagrange_scenario(result: LagrangeDesign, path, **kw) -> Path:
    """Write :func:`scenario_text` to ``path`` atomically (``underwalk.sim.io.atomic_write``)."""
    from ..sim.io import atomic_write

    return atomic_write(path, scenario_text(result, src=str(path), **kw))


def write_lagrange(result: LagrangeDesign, out_dir, *, omega: float = 40.0, steps: int = 10) -> list[Path]:
    """Write ``gait.toml`` (the gait file) and ``lagrange.toml`` (the thesis-form scenario) into ``out_dir``.

    Raises
    ------
    ParameterError
        The design is infeasible (nothing is written).
    """
    from .gaitfile import write_gait

    if not result.feasible:
        raise ParameterError(f"the design is {result.status}: no gait to write ({result.message})")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    g = write_gait(result.design, out / "gait.toml", omega=omega, steps=steps)
    s = write_lagrange_scenario(result, out / "lagrange.toml", omega=omega, steps=steps)
    return [Path(g), Path(s)]
