"""Scenario files (TOML): a robot, constraints, initial state, gains, stop rule, time limit.

The thesis experiments ship as ``thesis-acrobot``, ``thesis-regression``,
``thesis-lagrange`` and ``thesis-lagrange4`` (``underwalk/scenarios/``).
A scenario file has the tables::

    [scenario]     name, description, robot, coordinates ("thesis" | "chain"); robot is a
                   shipped name or a parts / link-table / URDF file (underwalk.robots.custom)
    [robot]        instead of scenario.robot: the links inline, [[robot.links]] with length,
                   mass, com, inertia, parent (underwalk.robots.links)
    [constraints]  preset = NAME (underwalk.constraints.PRESETS, or "embedding-refit": the
                   regression of q2..q4 on q1 redone on the embedding's step), or one
                   table per constrained coordinate:
                   [constraints.q2] kind = "lagrange", points = [[q1, q2], ...]
                   kind = "polynomial": coefs, order ("ascending"|"descending"), domain
                   kind = "bezier": control, q1_start, q1_end
                   kind = "spline": points, bc ("not-a-knot"|"natural"|"clamped")
                   kind = "constant": value
    [initial]      q, dq (rad, rad/s, robot coordinates; both required), project (bool)
    [control]      one of: gain (thesis reading k1 = k2 = gain); k1 and k2 (lists); omega
                   (and optionally zeta) for pole placement
    [stop]         see StopRule
    [run]          t_max, rtol, atol, max_step
    [target]       end (the target end posture)
    [realloop]     rate, delay, counts, noise_std, velocity, max_torque, ..., plant_error, seed:
                   walk with a sampled-data controller (docs/realloop.md)

Unknown keys and wrong types are rejected with the key path and the file,
and so are values out of their physical range, settings that conflict (both
named: ``omega`` with ``gain``, ``preset`` beside a ``[constraints.qN]``
table, ...) and sizes above the bounds of :mod:`underwalk.limits`. The file is
read safely (no FIFO, device or oversized file; see
:func:`underwalk._validate.read_text_file`). docs/limits.md lists every check.
No value is ever evaluated as code.
"""

from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from . import _validate as V
from . import limits
from .errors import ConfigError, UnderwalkError
from .hybrid.sampled import REALLOOP_KEYS

__all__ = ["Scenario", "load_scenario", "scenario_names", "scenario_path", "check_scenario_data"]

METHODS = ("three-constraints", "embedding", "passive")
#: scipy's floor on rtol (its RK45/DOP853 raise smaller values to 100 eps): no integrator can do better.
RTOL_MIN = 100 * np.finfo(float).eps
#: defaults of [run] per method (Simulator, simulate_embedding)
_RUN_DEFAULTS = {"three-constraints": {"t_max": 1.0, "max_step": 2e-3}, "embedding": {"t_max": 0.5, "max_step": 1e-3},
                 "passive": {"t_max": 2.0, "max_step": 1e-2}}


def _gain(what, v):
    V.number(v, what, lo=0.0)
    limits.check("gain", float(v), f"{what} = {float(v):g}")


def _omega(what, v):
    w = V.number(v, what, lo=0.0, lo_open=True, unit="rad/s")
    limits.check("gain", w * w, f"{what} = {w:g} rad/s (omega^2)")


def _knee_degree(what, v):
    d = V.integer(v, what, lo=1)
    limits.check("knee_degree", d, f"{what} = {d}")


def _gain_vec(what, v):
    arr = V.vector(v, what, max_len=64)
    for i, g in enumerate(arr):
        _gain(f"{what}[{i}]", g)


def _positive_vec(what, v):
    arr = V.vector(v, what)
    for i, g in enumerate(arr):
        V.number(g, f"{what}[{i}]", lo=0.0, lo_open=True)


def _num(lo=None, lo_open=False, hi=None, unit=""):
    return lambda what, v: V.number(v, what, lo=lo, lo_open=lo_open, hi=hi, unit=unit)


def _str(what, v):
    if not isinstance(v, str):
        raise ConfigError(f"{what} = {V.show(v)}: must be a string")


def _vec(what, v):
    V.vector(v, what, max_len=64)


_SCHEMA = {
    "scenario": {"name": _str, "description": _str, "robot": _str, "coordinates": _str,
                 "method": lambda w, v: V.choice(v, w, METHODS)},
    "constraints": None,  # checked separately
    "robot": None,        # inline [[robot.links]]: checked by underwalk.robots.links.parse_links
    "initial": {"q": _vec, "dq": _vec, "project": lambda w, v: V.flag(v, w)},
    "control": {"gain": _gain, "k1": _gain_vec, "k2": _gain_vec, "omega": _omega, "zeta": _num(lo=0.0),
                # the finite-time output law (Westervelt et al. 2007) instead of linear error dynamics
                "finite_time": lambda w, v: _finite_time_pair(w, v)},
    "stop": {"foot_strike": lambda w, v: V.flag(v, w), "strike_tolerance": _num(lo=0.0, unit="m"),
             "strike_distance": _num(lo=0.0, unit="m"), "scuff": lambda w, v: V.choice(v, w, ("stop", "continue", "ignore")),
             "phase_end": _num(unit="rad"), "hip_min": _num(lo=0.0, unit="m"), "q1_reverse": lambda w, v: V.flag(v, w),
             "max_velocity": _num(lo=0.0, lo_open=True, unit="rad/s"), "singular_tol": _num(lo=0.0)},
    "run": {"t_max": _num(lo=0.0, lo_open=True, unit="s"), "rtol": _num(lo=RTOL_MIN, hi=1.0),
            "atol": _num(lo=0.0, lo_open=True), "max_step": _num(lo=0.0, lo_open=True, unit="s"),
            # the integrator (underwalk.hybrid.Settings.method): auto, DP5 (Dormand-Prince 5(4)) or DOP853
            "method": lambda w, v: V.choice(v, w, ("auto", "DP5", "DOP853"))},
    "target": {"end": _vec},
    # walking (underwalk walk / gait): the ground and the number of steps
    "ground": {"slope": _num(lo=-1.5, hi=1.5, unit="rad"), "mu": _num(lo=0.0, lo_open=True)},
    "walk": {"steps": lambda w, v: V.integer(v, w, lo=1, hi=1_000_000), "check_stance": lambda w, v: V.flag(v, w),
             "switch": lambda w, v: V.choice(v, w, ("foot_strike", "phase_end"))},
    # the sampled-data loop with sensors, actuators and model error (underwalk.hybrid.sampled, docs/realloop.md)
    "realloop": REALLOOP_KEYS,
    # the Acrobot-embedding controller (method = "embedding"), see underwalk.embedding
    "embedding": {"knee_omega": _omega, "knee_zeta": _num(lo=0.0), "w_scale": _num(lo=0.0, lo_open=True),
                  "scales": _positive_vec, "knee_degree": _knee_degree,
                  # the tracking design (underwalk.embedding.feedback.DESIGNS): the reference and gain read at the clock
                  # (time-lqr, the default) or at the phase of the centre of mass (transverse-lqr)
                  "design": lambda w, v: V.choice(v, w, ("time-lqr", "transverse-lqr")),
                  # a step lasts 0.1-0.5 s; a longer reference would integrate the shooting ODE for ages
                  "reference_T": _num(lo=0.0, lo_open=True, hi=10.0, unit="s")},
}
#: keys of [stop] the embedding method uses
_EMBEDDING_STOP = ("strike_tolerance", "strike_distance", "hip_min", "max_velocity", "singular_tol")


def _points(what, v, min_len=1):
    if not isinstance(v, list):
        raise ConfigError(f"{what} = {V.show(v)}: must be a list of [q1, value] pairs")
    limits.check("knots", len(v), f"{what} has {len(v)} points")
    if len(v) < min_len:
        raise ConfigError(f"{what} has {len(v)} points: needs at least {min_len}")
    for i, pt in enumerate(v):
        V.vector(pt, f"{what}[{i}]", n=2)


def _coefs(what, v):
    c = V.vector(v, what, max_len=10_000)
    limits.check("degree", c.size - 1, f"{what} has {c.size} coefficients (degree {c.size - 1})")


def _control_points(what, v):
    c = V.vector(v, what, max_len=10_000)
    limits.check("knots", c.size, f"{what} has {c.size} control points")
    limits.check("degree", c.size - 1, f"{what} has {c.size} control points (degree {c.size - 1})")


def _domain(what, v):
    d = V.vector(v, what, n=2)
    if not d[0] < d[1]:
        raise ConfigError(f"{what} = {V.show(v)}: needs low < high")


#: per kind: {key: (required, check)}
_CONSTRAINT_KEYS = {
    "lagrange": {"kind": (True, None), "points": (True, _points)},
    "polynomial": {"kind": (True, None), "coefs": (True, _coefs),
                   "order": (False, lambda w, v: V.choice(v, w, ("ascending", "descending"))),
                   "domain": (False, _domain)},
    "bezier": {"kind": (True, None), "control": (True, _control_points), "q1_start": (True, _num(unit="rad")),
               "q1_end": (True, _num(unit="rad"))},
    "spline": {"kind": (True, None), "points": (True, lambda w, v: _points(w, v, 2)),
               "bc": (False, lambda w, v: V.choice(v, w, ("not-a-knot", "natural", "clamped")))},
    "constant": {"kind": (True, None), "value": (True, _num(unit="rad"))},
}


def scenario_names() -> list[str]:
    """Names of the scenarios shipped with underwalk."""
    root = resources.files("underwalk") / "scenarios"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def scenario_path(name: str) -> Path:
    """Path of the shipped scenario ``name``."""
    return Path(str(resources.files("underwalk") / "scenarios" / f"{name}.toml"))


def _check_constraints(cons, src: str) -> None:
    if not isinstance(cons, dict):
        raise ConfigError(f"{src}: constraints must be a table")
    tables = [k for k, v in cons.items() if isinstance(v, dict)]
    if "preset" in cons and tables:
        raise ConfigError(f"{src}: constraints.preset conflicts with the table [constraints.{tables[0]}]:"
                          " give a preset or one table per coordinate, not both")
    for key, val in cons.items():
        path = f"constraints.{key}"
        if key == "preset":
            _str(f"{src}: {path}", val)
            from .constraints import PRESETS

            if val.strip().lower().replace("_", "-") not in set(PRESETS) | {"embedding-refit"}:
                raise ConfigError(f"{src}: {path} = {val!r}: unknown preset (choose one of"
                                  f" {', '.join(list(PRESETS) + ['embedding-refit'])})")
            continue
        if key == "name":
            _str(f"{src}: {path}", val)
            continue
        if key == "phase":  # phase weights c of theta = c . q (gait files; default the constraint set's phase)
            _vec(f"{src}: {path}", val)
            continue
        if not isinstance(val, dict):
            raise ConfigError(f"{src}: unknown key {path} (a preset name or one table per coordinate)")
        kind = val.get("kind")
        if kind not in _CONSTRAINT_KEYS:
            raise ConfigError(f"{src}: {path}.kind = {V.show(kind)}: choose one of {', '.join(_CONSTRAINT_KEYS)}")
        allowed = _CONSTRAINT_KEYS[kind]
        extra = sorted(set(val) - set(allowed))
        if extra:
            raise ConfigError(f"{src}: unknown key {path}.{extra[0]} for kind {kind!r}"
                              f" (allowed: {', '.join(sorted(allowed))})")
        for k, (required, chk) in allowed.items():
            if k not in val:
                if required:
                    raise ConfigError(f"{src}: {path}.{k} is missing (kind {kind!r} needs"
                                      f" {', '.join(a for a, (r, _) in allowed.items() if r)})")
                continue
            if chk is not None:
                chk(f"{src}: {path}.{k}", val[k])
        if kind == "bezier" and float(val["q1_start"]) == float(val["q1_end"]):
            raise ConfigError(f"{src}: {path}.q1_start = {val['q1_start']!r} equals {path}.q1_end: the interval is empty")


def _finite_time_pair(what, v):
    vec = V.vector(v, what, max_len=2)
    if len(vec) != 2:
        raise ConfigError(f"{what} = {V.show(v)}: give [alpha, epsilon] (the book example: [0.9, 0.1])")
    V.number(vec[0], f"{what}[0] (alpha)", lo=0.0, lo_open=True, hi=1.0)
    if not vec[0] < 1.0:
        raise ConfigError(f"{what}[0] (alpha) = {vec[0]!r}: must be < 1")
    V.number(vec[1], f"{what}[1] (epsilon)", lo=0.0, lo_open=True)


def finite_time_of(ctl: dict):
    """The ``(alpha, epsilon)`` of a [control] table's finite-time law, or None."""
    ft = ctl.get("finite_time")
    return None if ft is None else (float(ft[0]), float(ft[1]))


def _check_control(ctl: dict, src: str) -> None:
    def both(a, b, why=""):
        if a in ctl and b in ctl:
            raise ConfigError(f"{src}: control.{a} conflicts with control.{b}: give one of them" + (f" ({why})" if why else ""))

    both("omega", "gain", "omega sets k1 = omega^2, k2 = 2 zeta omega; gain sets k1 = k2 = gain")
    for k in ("gain", "omega", "k1", "k2"):
        both("finite_time", k, "the finite-time law replaces the linear error dynamics")
    for k in ("k1", "k2"):
        both("omega", k)
        both("gain", k)
    if "zeta" in ctl and "omega" not in ctl:
        raise ConfigError(f"{src}: control.zeta = {V.show(ctl['zeta'])} is given without control.omega"
                          " (the damping belongs to pole placement: give omega too)")
    if ("k1" in ctl) != ("k2" in ctl):
        have, miss = ("k1", "k2") if "k1" in ctl else ("k2", "k1")
        raise ConfigError(f"{src}: control.{have} is given without control.{miss}: give both")
    if "k1" in ctl and len(ctl["k1"]) != len(ctl["k2"]):
        raise ConfigError(f"{src}: control.k1 has {len(ctl['k1'])} entries, control.k2 has {len(ctl['k2'])}")
    if "omega" in ctl:
        k2 = 2.0 * float(ctl.get("zeta", 1.0)) * float(ctl["omega"])
        limits.check("gain", k2, f"{src}: control.zeta, control.omega: k2 = 2 zeta omega = {k2:g}")


def _check_steps(data: dict, src: str, method: str, names=("run.t_max", "run.max_step")) -> None:
    run = {**_RUN_DEFAULTS[method], **data.get("run", {})}
    n = float(run["t_max"]) / float(run["max_step"])
    bound = limits.get("steps")
    if n > bound:
        raise ConfigError(f"{src}: {names[0]} = {run['t_max']:g} s with {names[1]} = {run['max_step']:g} s needs at"
                          f" least {n:.3g} steps, above the bound of {bound:g} integrator steps; raise max_step,"
                          f" lower t_max, or set {limits.LIMITS['steps'].env} (docs/limits.md)")


def check_scenario_data(data, src: str = "<memory>") -> None:
    """Check a scenario's tables (types, finiteness, ranges, conflicts, bounds).

    Raises
    ------
    ConfigError
        Naming ``src``, the key path and the value.
    """
    try:
        _check(data, src)
    except UnderwalkError as exc:
        msg = V.one_line(str(exc))
        raise ConfigError(msg if msg.startswith(src) else f"{src}: {msg}") from None


def _check(data: dict, src: str) -> None:
    if not isinstance(data, dict):
        raise ConfigError(f"{src}: the file must hold tables")
    for key in data:
        if key not in _SCHEMA:
            raise ConfigError(f"{src}: unknown table [{key}] (allowed: {', '.join(_SCHEMA)})")
    for table, fields in _SCHEMA.items():
        if table not in data or fields is None:
            continue
        tbl = data[table]
        if not isinstance(tbl, dict):
            raise ConfigError(f"{src}: {table} must be a table")
        for key, val in tbl.items():
            path = f"{table}.{key}"
            if key not in fields:
                raise ConfigError(f"{src}: unknown key {path} (allowed: {', '.join(fields)})")
            fields[key](f"{src}: {path}", val)
    if "robot" in data:
        from .robots.links import parse_links

        if "robot" in data.get("scenario", {}):
            raise ConfigError(f"{src}: scenario.robot conflicts with the [robot] table: give one of them")
        parse_links(data["robot"], src, "robot")
    method = data.get("scenario", {}).get("method", "three-constraints")
    _check_steps(data, src, method)
    if method == "embedding":
        if "constraints" in data:
            raise ConfigError(f"{src}: [constraints] does not apply to method = 'embedding'"
                              " (its knee constraints are designed by underwalk.embedding)")
        if "control" in data:
            raise ConfigError(f"{src}: [control] does not apply to method = 'embedding'"
                              " (its feedback is an LQR along its reference; see [embedding] design, knee_omega, w_scale)")
        unknown = sorted(set(data.get("stop", {})) - set(_EMBEDDING_STOP))
        if unknown:
            raise ConfigError(f"{src}: stop.{unknown[0]} does not apply to method = 'embedding'"
                              f" (it uses {', '.join(_EMBEDDING_STOP)})")
        if "project" in data.get("initial", {}):
            raise ConfigError(f"{src}: initial.project does not apply to method = 'embedding'")
        return
    if "embedding" in data:
        raise ConfigError(f"{src}: [embedding] applies only to scenario.method = 'embedding'")
    if method == "passive":
        for tbl in ("constraints", "control"):
            if tbl in data:
                raise ConfigError(f"{src}: [{tbl}] does not apply to method = 'passive' (zero torque)")
    else:
        cons = data.get("constraints")
        if cons is None:
            raise ConfigError(f"{src}: [constraints] is missing")
        _check_constraints(cons, src)
    ini = data.get("initial")
    if ini is None or "q" not in ini or "dq" not in ini:
        miss = "[initial] is missing" if ini is None else f"initial.{'q' if 'q' not in ini else 'dq'} is missing"
        raise ConfigError(f"{src}: {miss}: give the start state initial.q [rad] and initial.dq [rad/s]"
                          " (there is no default posture)")
    _check_control(data.get("control", {}), src)


@dataclass
class Scenario:
    """A runnable experiment, read from a TOML file.

    Attributes
    ----------
    data : dict
        The file's content (validated).
    source : str
        Where it came from (file path or ``<name>``).
    """

    data: dict
    source: str = "<memory>"
    _robot: object = field(default=None, repr=False)
    _constraints: object = field(default=None, repr=False)
    #: simulators built by step_setup, by their settings (a loop over the start builds one)
    _sims: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def name(self) -> str:
        return self.data.get("scenario", {}).get("name", Path(self.source).stem)

    @property
    def method(self) -> str:
        """``three-constraints`` (thesis 4.1.1) or ``embedding`` (thesis 4.1.2)."""
        return self.data.get("scenario", {}).get("method", "three-constraints")

    def robot(self):
        """The plant (built once per scenario)."""
        if self._robot is None:
            from . import robots
            from .robots.four_link import four_link_ctu, four_link_ideal

            sc = self.data.get("scenario", {})
            name = sc.get("robot", "four-link-ctu")
            coords = sc.get("coordinates", "thesis")
            try:
                if "robot" in self.data:      # inline [[robot.links]] (underwalk.robots.links)
                    self._robot = robots.custom.inline(self.data["robot"], self.source, sc.get("coordinates"))
                elif name == "four-link-ctu":
                    self._robot = four_link_ctu(coordinates=coords)
                elif name == "four-link-ideal":
                    self._robot = four_link_ideal(coordinates=coords)
                else:                         # a shipped name, a parts / link-table / URDF file
                    base = Path(self.source).parent if Path(self.source).is_file() else None
                    self._robot = robots.custom.resolve(name, base, sc.get("coordinates"))
            except UnderwalkError as exc:
                raise ConfigError(f"{self.source}: scenario.robot / scenario.coordinates: {exc}") from None
        return self._robot

    def constraints(self):
        """The ConstraintSet this scenario uses (built once per scenario)."""
        if self.method == "embedding":
            raise ConfigError(f"{self.source}: the embedding method has no three-constraint set"
                              " (its knees follow Phi3bar(q2), Phi4bar(q2); see underwalk.embedding)")
        if self._constraints is not None:
            return self._constraints
        self._constraints = self._build_constraints()
        return self._constraints

    def _build_constraints(self):
        from . import constraints as C

        cons = self.data["constraints"]
        model = self.robot()
        try:
            if str(cons.get("preset", "")).strip().lower().replace("_", "-") == "embedding-refit":
                # (4.24)-(4.26) redone: regression on underwalk's embedding step
                from .embedding import refit_constraints, run_embedding

                return refit_constraints(run_embedding())
            if "preset" in cons:
                return C.preset(cons["preset"])
            funcs = {}
            names = list(model.coords.names)
            for key, spec in cons.items():
                if key in ("preset", "name", "phase"):
                    continue
                if key not in names:
                    raise ConfigError(f"{self.source}: constraints.{key}: {model.name} has no coordinate"
                                      f" {key!r} (coordinates: {', '.join(names)})")
                funcs[names.index(key)] = _function(spec)
            return C.ConstraintSet(funcs, name=cons.get("name", self.name))
        except ConfigError:
            raise
        except UnderwalkError as exc:
            raise ConfigError(f"{self.source}: constraints: {exc}") from None

    def run(self, dq1: float | None = None, gain: float | None = None, t_max: float | None = None,
            stop_overrides: dict | None = None, label: str | None = None, **kwargs):
        """Simulate the scenario; the arguments override the file.

        Returns
        -------
        StepResult
        """
        return self.prepare(dq1, gain, t_max, stop_overrides, label, **kwargs)()

    def _overrides(self, dq1, gain, t_max, kwargs) -> dict:
        """Check the call's overrides with the file's rules; returns the effective [run] table."""
        src = self.source
        try:
            if dq1 is not None:
                V.number(dq1, "dq1 (override)", unit="rad/s")
            if gain is not None:
                _gain("gain (override)", gain)
            run = dict(self.data.get("run", {}))
            if t_max is not None:
                run["t_max"] = V.number(t_max, "t_max (override)", lo=0.0, lo_open=True, unit="s")
            for key, val in kwargs.items():
                if key not in _SCHEMA["run"]:
                    raise ConfigError(f"{src}: unknown run option {key!r} (allowed: {', '.join(_SCHEMA['run'])})")
                _SCHEMA["run"][key](f"{key} (override)", val)
                run[key] = val if key == "method" else float(val)
            _check_steps({"run": run}, src, self.method,
                         ("t_max (override)" if t_max is not None else "run.t_max",
                          "max_step (override)" if "max_step" in kwargs else "run.max_step"))
        except ConfigError:
            raise
        except UnderwalkError as exc:
            raise ConfigError(f"{src}: {exc}") from None
        return run

    def prepare(self, dq1: float | None = None, gain: float | None = None, t_max: float | None = None,
                stop_overrides: dict | None = None, label: str | None = None, **kwargs):
        """A zero-argument callable that runs the scenario (prepared once, for repeated timing).

        Every value is checked before anything is simulated; the callable
        always returns a StepResult with a status.
        """
        if self.method == "embedding":
            return self._prepare_embedding(dq1, gain, t_max, stop_overrides, label, **kwargs)
        if self.method == "passive":
            raise ConfigError(f"{self.source}: scenario.method = 'passive' has no constraints to simulate a"
                              f" controlled step with; walk it: underwalk walk {self.name} --steps 1")
        sim, q0, dq0, target, label = self.step_setup(dq1, gain, t_max, stop_overrides, label, **kwargs)

        def go():
            return sim.run(q0, dq0, target_end=target, label=label)

        return go

    def step_setup(self, dq1: float | None = None, gain: float | None = None, t_max: float | None = None,
                   stop_overrides: dict | None = None, label: str | None = None, **kwargs):
        """The prepared pieces of a three-constraint step: ``(Simulator, q0, dq0, target_end, label)``.

        What :meth:`prepare` runs, and what the batch (:mod:`underwalk.studies.batch`) groups
        runs by: every value is checked here, before anything is simulated.
        """
        if self.method in ("embedding", "passive"):
            raise ConfigError(f"{self.source}: scenario.method = {self.method!r} has no three-constraint step")
        from .sim.simulate import Simulator, StopRule

        run = self._overrides(dq1, gain, t_max, kwargs)
        d = self.data
        model = self.robot()
        cset = self.constraints()
        ctl = dict(d.get("control", {}))
        k = len(cset.indices)
        stop_d = dict(d.get("stop", {}))
        stop_d.update(stop_overrides or {})
        try:
            gains = gains_from(ctl, k, gain)
            stop = StopRule(**stop_d)
        except ConfigError:
            raise
        except UnderwalkError as exc:
            raise ConfigError(f"{self.source}: {exc}") from None
        q0, dq0 = self.initial_state(cset, stop.max_velocity, dq1)
        target = d.get("target", {}).get("end")
        if label is None:
            if "omega" in ctl and gain is None:
                label = f"{self.name} dq1={dq0[0]:g} omega={ctl['omega']:g} zeta={ctl.get('zeta', 1.0):g}"
            else:
                label = f"{self.name} dq1={dq0[0]:g} gain={gains.k1[0]:g}"
        phase = d.get("constraints", {}).get("phase")
        finite = finite_time_of(ctl)
        # a Simulator is immutable and holds no run's state: calls that differ only in the start share one
        # (the model and constraint set by identity: the cached simulator holds them, so their ids stay theirs)
        key = (id(model), id(cset), repr((gains, stop, phase, finite, sorted(run.items()))))
        sim = self._sims.get(key)
        if sim is not None:
            return sim, q0, dq0, target, label
        try:
            sim = Simulator(model, cset, gains, stop, phase=phase, finite_time=finite, **run)
        except TypeError as exc:
            raise ConfigError(f"{self.source}: [run]: {exc}") from None
        except ConfigError:
            raise
        except UnderwalkError as exc:
            raise ConfigError(f"{self.source}: {exc}") from None
        if target is not None and len(target) != model.n:
            raise ConfigError(f"{self.source}: target.end has {len(target)} entries; {model.name} has {model.n}")
        if len(self._sims) >= 32:
            self._sims.pop(next(iter(self._sims)))
        self._sims[key] = sim
        return sim, q0, dq0, target, label

    def initial_state(self, cset, max_velocity: float, dq1: float | None = None):
        """The start ``(q0, dq0)`` of ``[initial]`` (projected on the constraints ``cset`` if asked), checked."""
        from .sim.simulate import project_velocities

        model = self.robot()
        ini = self.data["initial"]
        q0 = np.array(ini["q"], dtype=float)
        dq0 = np.array(ini["dq"], dtype=float)
        for key, arr in (("initial.q", q0), ("initial.dq", dq0)):
            if arr.size != model.n:
                raise ConfigError(f"{self.source}: {key} has {arr.size} entries; {model.name} has {model.n}")
        if dq1 is not None:
            dq0[0] = float(dq1)
        if ini.get("project", False):
            try:
                dq0 = project_velocities(cset, q0, dq0)
            except UnderwalkError as exc:
                raise ConfigError(f"{self.source}: {exc}") from None
        vmax = float(np.abs(dq0).max())
        if vmax > max_velocity:
            j = int(np.argmax(np.abs(dq0)))
            who = "dq1 (override)" if (j == 0 and dq1 is not None) else f"initial.dq[{j}]"
            raise ConfigError(f"{self.source}: {who} = {dq0[j]:g} rad/s is above stop.max_velocity ="
                              f" {max_velocity:g} rad/s: the run would end at once as diverged")
        return q0, dq0

    def embedding_controller(self):
        """The Acrobot-embedding controller of ``[embedding]`` (method = "embedding"), as ``simulate`` and
        ``export`` build it."""
        from .embedding import build_controller

        emb = dict(self.data.get("embedding", {}))
        build = {k: float(emb[k]) for k in ("knee_omega", "knee_zeta", "w_scale") if k in emb}
        if "scales" in emb:
            build["scales"] = tuple(float(v) for v in emb["scales"])
        if "knee_degree" in emb:
            build["knee_degree"] = int(emb["knee_degree"])
        if "reference_T" in emb:
            build["reference"] = {"T": float(emb["reference_T"])}
        if "design" in emb:
            build["design"] = str(emb["design"])
        try:
            return build_controller(**build)
        except UnderwalkError as exc:
            raise ConfigError(f"{self.source}: [embedding]: {exc}") from None

    def _prepare_embedding(self, dq1, gain, t_max, stop_overrides, label, **kwargs):
        from .embedding import run_embedding

        d = self.data
        if gain is not None:
            raise ConfigError(f"{self.source}: a gain does not apply to the embedding method"
                              " (its feedback is an LQR along its reference; see [embedding] design, knee_omega, w_scale)")
        if stop_overrides:
            raise ConfigError(f"{self.source}: the embedding method always stops at the foot strike")
        run = self._overrides(dq1, None, t_max, kwargs)
        ctl = self.embedding_controller()
        ini = d.get("initial", {})
        q0 = np.array(ini.get("q", ctl.reference.q_start), dtype=float)
        dq0 = np.array(ini.get("dq", ctl.reference.dq_start), dtype=float)
        for key, arr in (("initial.q", q0), ("initial.dq", dq0)):
            if arr.size != 4:
                raise ConfigError(f"{self.source}: {key} has {arr.size} entries; the embedding's 4-link has 4")
        if dq1 is not None:
            dq0[0] = float(dq1)
        stop = d.get("stop", {})
        opts = {k: float(stop[k]) for k in ("hip_min", "max_velocity", "singular_tol") if k in stop}
        opts.update({k: float(run[k]) for k in ("rtol", "atol", "max_step") if k in run})
        target = d.get("target", {}).get("end")
        if target is not None:
            if len(target) != 4:
                raise ConfigError(f"{self.source}: target.end has {len(target)} entries; the embedding's 4-link has 4")
            opts["target_end"] = np.array(target, dtype=float)
        if label is None:
            label = f"{self.name} dq1={dq0[0]:.4g}"

        def go():
            try:
                return run_embedding(q0, dq0, t_max=float(run.get("t_max", 0.5)),
                                     strike_distance=float(stop.get("strike_distance", 0.05)),
                                     strike_tolerance=float(stop.get("strike_tolerance", 0.0)), label=label,
                                     controller=ctl, **opts)
            except ConfigError:
                raise
            except UnderwalkError as exc:
                raise ConfigError(f"{self.source}: {exc}") from None

        return go

    def to_toml(self) -> str:
        """The scenario as TOML text (round-trips through :func:`load_scenario`)."""
        import tomli_w

        return tomli_w.dumps(self.data)

    def with_changes(self, *, replace=(), **tables) -> Scenario:
        """A copy with some tables updated, e.g. ``with_changes(control={"gain": 1000})``.

        Tables named in ``replace`` are replaced instead of updated, e.g.
        ``with_changes(control={"omega": 60}, replace=("control",))`` drops
        the file's ``gain`` (which would conflict with ``omega``). The result
        is checked like a file.
        """
        data = copy.deepcopy(self.data)
        for table, values in tables.items():
            if table in replace:
                data[table] = dict(values)
            else:
                data.setdefault(table, {}).update(values)
        check_scenario_data(data, self.source)
        return Scenario(data, self.source)


def gains_from(ctl: dict, k: int, gain: float | None = None):
    """The Gains of a [control] table (a ``gain`` override wins): thesis K, poles, or k1/k2."""
    from .sim.simulate import Gains

    if gain is not None:
        return Gains.thesis(float(gain), k)
    if "omega" in ctl:
        return Gains.poles(ctl["omega"], ctl.get("zeta", 1.0), k)
    if "k1" in ctl:
        return Gains(ctl["k1"], ctl["k2"]).resized(k)
    return Gains.thesis(ctl.get("gain", 100.0), k)


def _function(spec: dict):
    from . import constraints as C

    kind = spec["kind"]
    if kind == "lagrange":
        return C.Lagrange(spec["points"])
    if kind == "polynomial":
        return C.Polynomial(spec["coefs"], spec.get("domain"), order=spec.get("order", "ascending"))
    if kind == "bezier":
        return C.Bezier(spec["control"], spec["q1_start"], spec["q1_end"])
    if kind == "spline":
        return C.Spline(spec["points"], bc_type=spec.get("bc", "not-a-knot"))
    return C.Constant(spec["value"])


def function_table(fn) -> dict | None:
    """A ``[constraints.qN]`` table that builds exactly ``fn`` (same floats), or None if there is none: the
    inverse of reading a constraint table (used to write presets out as tables)."""
    from . import constraints as C

    if isinstance(fn, C.Lagrange):
        return {"kind": "lagrange", "points": [[float(a), float(b)] for a, b in zip(fn.nodes, fn.values)]}
    if isinstance(fn, C.Bezier):
        return {"kind": "bezier", "control": [float(v) for v in fn.control_values],
                "q1_start": float(fn.q1_start), "q1_end": float(fn.q1_end)}
    if isinstance(fn, C.Spline):
        return {"kind": "spline", "points": [[float(a), float(b)] for a, b in zip(fn.nodes, fn.values)],
                "bc": str(fn.bc_type)}
    if isinstance(fn, C.Constant):
        return {"kind": "constant", "value": float(fn(0.0))}
    if isinstance(fn, C.Polynomial):
        c, center, scale = fn.coefs_scaled
        if center == 0.0 and scale == 1.0:
            return {"kind": "polynomial", "coefs": [float(v) for v in c], "order": "ascending",
                    "domain": [float(fn.domain[0]), float(fn.domain[1])]}
    return None


def _parse_toml(text: str, src: str) -> dict:
    """``tomllib.loads`` with every failure (syntax, nesting too deep for the parser) as one ConfigError."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{src}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{src}: not valid TOML here: arrays or tables nested too deeply for the parser") from None


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A shipped scenario by name (``thesis-lagrange4``) or a TOML file by path.

    Raises
    ------
    ConfigError
        Unknown name; a path that is not a readable UTF-8 regular file within
        the ``file_bytes`` bound; invalid TOML; any invalid value (the message
        names the file, the key and the value).
    """
    text_name = str(name_or_path)
    if isinstance(name_or_path, str) and "/" not in text_name and not text_name.endswith(".toml") \
            and not Path(text_name).suffix:
        if text_name in scenario_names():
            p = scenario_path(text_name)
        elif not _exists(text_name):
            raise ConfigError(f"unknown scenario {text_name!r}: give a file or one of {', '.join(scenario_names())}")
        else:
            p = Path(text_name)
    else:
        p = Path(name_or_path)
    src = str(p)
    data = _parse_toml(V.read_text_file(p, "scenario file"), src)
    if isinstance(data, dict) and "gait" in data:  # a gait file (underwalk design): its scenario tables
        from .design.gaitfile import gait_to_scenario

        data = gait_to_scenario(data, src)
    check_scenario_data(data, src)
    return Scenario(data, src)


def _exists(path: str) -> bool:
    try:
        Path(path).lstat()
        return True
    except (OSError, ValueError):
        return False
