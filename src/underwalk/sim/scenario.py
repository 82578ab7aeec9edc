"""Scenario files (TOML): a robot, constraints, initial state, gains, stop rule, time limit.

The thesis experiments ship as ``thesis-acrobot``, ``thesis-regression``,
``thesis-lagrange`` and ``thesis-lagrange4`` (``underwalk/scenarios/``).
A scenario file has the tables::

    [scenario]     name, description, robot, coordinates ("thesis" | "chain")
    [constraints]  preset = NAME (underwalk.constraints.PRESETS, or "embedding-refit": the
                   regression of q2..q4 on q1 redone on the embedding's step), or one
                   table per constrained coordinate:
                   [constraints.q2] kind = "lagrange", points = [[q1, q2], ...]
                   kind = "polynomial": coefs, order ("ascending"|"descending"), domain
                   kind = "bezier": control, q1_start, q1_end
                   kind = "spline": points, bc ("not-a-knot"|"natural"|"clamped")
                   kind = "constant": value
    [initial]      q, dq (rad, rad/s, robot coordinates), project (bool)
    [control]      gain (thesis reading k1 = k2 = gain), or k1, k2 (lists), or omega, zeta
    [stop]         see StopRule
    [run]          t_max, rtol, atol, max_step
    [target]       end (the target end posture)

Unknown keys and wrong types are rejected with the key path and the file.
No value is ever evaluated as code.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import ConfigError, UnderwalkError

__all__ = ["Scenario", "load_scenario", "scenario_names", "scenario_path"]

_SCHEMA = {
    "scenario": {"name": str, "description": str, "robot": str, "coordinates": str, "method": str},
    "constraints": None,  # checked separately
    "initial": {"q": "vec", "dq": "vec", "project": bool},
    "control": {"gain": "num", "k1": "vec", "k2": "vec", "omega": "num", "zeta": "num"},
    "stop": {"foot_strike": bool, "strike_tolerance": "num", "strike_distance": "num",
             "scuff": str, "phase_end": "num", "hip_min": "num", "q1_reverse": bool,
             "max_velocity": "num", "singular_tol": "num"},
    "run": {"t_max": "num", "rtol": "num", "atol": "num", "max_step": "num"},
    "target": {"end": "vec"},
    # the Acrobot-embedding controller (method = "embedding"), see underwalk.embedding
    "embedding": {"knee_omega": "num", "knee_zeta": "num", "w_scale": "num", "scales": "vec",
                  "knee_degree": "num", "reference_T": "num"},
}
METHODS = ("three-constraints", "embedding")
_CONSTRAINT_KEYS = {
    "lagrange": {"kind", "points"},
    "polynomial": {"kind", "coefs", "order", "domain"},
    "bezier": {"kind", "control", "q1_start", "q1_end"},
    "spline": {"kind", "points", "bc"},
    "constant": {"kind", "value"},
}


def scenario_names() -> list[str]:
    """Names of the scenarios shipped with underwalk."""
    root = resources.files("underwalk") / "scenarios"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def scenario_path(name: str) -> Path:
    return Path(str(resources.files("underwalk") / "scenarios" / f"{name}.toml"))


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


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
            kind = fields[key]
            if kind == "num":
                if not _is_num(val):
                    raise ConfigError(f"{src}: {path} = {val!r}: must be a finite number")
            elif kind == "vec":
                if not isinstance(val, list) or not val or not all(_is_num(v) for v in val):
                    raise ConfigError(f"{src}: {path} = {val!r}: must be a list of finite numbers")
            elif not isinstance(val, kind):
                raise ConfigError(f"{src}: {path} = {val!r}: must be a {kind.__name__}")
    method = data.get("scenario", {}).get("method", "three-constraints")
    if method not in METHODS:
        raise ConfigError(f"{src}: scenario.method = {method!r}: choose one of {', '.join(METHODS)}")
    if method == "embedding":
        if "constraints" in data:
            raise ConfigError(f"{src}: [constraints] does not apply to method = 'embedding'"
                              " (its knee constraints are designed by underwalk.embedding)")
        return
    if "embedding" in data:
        raise ConfigError(f"{src}: [embedding] applies only to scenario.method = 'embedding'")
    cons = data.get("constraints")
    if cons is None:
        raise ConfigError(f"{src}: [constraints] is missing")
    if not isinstance(cons, dict):
        raise ConfigError(f"{src}: constraints must be a table")
    for key, val in cons.items():
        path = f"constraints.{key}"
        if key == "preset":
            if not isinstance(val, str):
                raise ConfigError(f"{src}: {path} = {val!r}: must be a string")
            continue
        if key == "name":
            continue
        if not isinstance(val, dict):
            raise ConfigError(f"{src}: unknown key {path} (a preset name or one table per coordinate)")
        kind = val.get("kind")
        if kind not in _CONSTRAINT_KEYS:
            raise ConfigError(f"{src}: {path}.kind = {kind!r}: choose one of {', '.join(_CONSTRAINT_KEYS)}")
        extra = sorted(set(val) - _CONSTRAINT_KEYS[kind])
        if extra:
            raise ConfigError(f"{src}: unknown key {path}.{extra[0]} for kind {kind!r}"
                              f" (allowed: {', '.join(sorted(_CONSTRAINT_KEYS[kind]))})")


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
            from .. import robots
            from ..robots.four_link import four_link_ctu, four_link_ideal

            sc = self.data.get("scenario", {})
            name = sc.get("robot", "four-link-ctu")
            coords = sc.get("coordinates", "thesis")
            try:
                if name == "four-link-ctu":
                    self._robot = four_link_ctu(coordinates=coords)
                elif name == "four-link-ideal":
                    self._robot = four_link_ideal(coordinates=coords)
                else:
                    self._robot = robots.get(name)
            except UnderwalkError as exc:
                raise ConfigError(f"{self.source}: scenario.robot / scenario.coordinates: {exc}") from None
        return self._robot

    def constraints(self):
        """The ConstraintSet this scenario uses."""
        from .. import constraints as C

        if self.method == "embedding":
            raise ConfigError(f"{self.source}: the embedding method has no three-constraint set"
                              " (its knees follow Phi3bar(q2), Phi4bar(q2); see underwalk.embedding)")
        cons = self.data["constraints"]
        model = self.robot()
        try:
            if cons.get("preset") == "embedding-refit":
                # (4.24)-(4.26) redone: regression on underwalk's embedding step
                from ..embedding import refit_constraints, run_embedding

                return refit_constraints(run_embedding())
            if "preset" in cons:
                return C.preset(cons["preset"])
            funcs = {}
            names = list(model.coords.names)
            for key, spec in cons.items():
                if key in ("preset", "name"):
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

    def prepare(self, dq1: float | None = None, gain: float | None = None, t_max: float | None = None,
                stop_overrides: dict | None = None, label: str | None = None, **kwargs):
        """A zero-argument callable that runs the scenario (prepared once, for repeated timing)."""
        if self.method == "embedding":
            return self._prepare_embedding(dq1, gain, t_max, stop_overrides, label, **kwargs)
        from .simulate import Gains, Simulator, StopRule, project_velocities

        d = self.data
        model = self.robot()
        cset = self.constraints()
        ini = d.get("initial", {})
        q0 = np.array(ini.get("q", [0.0] * model.n), dtype=float)
        dq0 = np.array(ini.get("dq", [0.0] * model.n), dtype=float)
        for key, arr in (("initial.q", q0), ("initial.dq", dq0)):
            if arr.size != model.n:
                raise ConfigError(f"{self.source}: {key} has {arr.size} entries; {model.name} has {model.n}")
        if dq1 is not None:
            dq0[0] = float(dq1)
        if ini.get("project", False):
            dq0 = project_velocities(cset, q0, dq0)
        ctl = dict(d.get("control", {}))
        k = len(cset.indices)
        if gain is not None:
            gains = Gains.thesis(float(gain), k)
        elif "omega" in ctl:
            gains = Gains.poles(ctl["omega"], ctl.get("zeta", 1.0), k)
        elif "k1" in ctl or "k2" in ctl:
            gains = Gains(ctl.get("k1"), ctl.get("k2")).resized(k)
        else:
            gains = Gains.thesis(ctl.get("gain", 100.0), k)
        stop_d = dict(d.get("stop", {}))
        stop_d.update(stop_overrides or {})
        try:
            stop = StopRule(**stop_d)
        except UnderwalkError as exc:
            raise ConfigError(f"{self.source}: {exc}") from None
        run = dict(d.get("run", {}))
        if t_max is not None:
            run["t_max"] = float(t_max)
        run.update(kwargs)
        target = d.get("target", {}).get("end")
        if label is None:
            if "omega" in ctl and gain is None:
                label = f"{self.name} dq1={dq0[0]:g} omega={ctl['omega']:g} zeta={ctl.get('zeta', 1.0):g}"
            else:
                label = f"{self.name} dq1={dq0[0]:g} gain={gains.k1[0]:g}"
        try:
            sim = Simulator(model, cset, gains, stop, **run)
        except TypeError as exc:
            raise ConfigError(f"{self.source}: [run]: {exc}") from None
        except ConfigError:
            raise
        except UnderwalkError as exc:
            raise ConfigError(f"{self.source}: {exc}") from None

        def go():
            return sim.run(q0, dq0, target_end=target, label=label)

        return go

    def _prepare_embedding(self, dq1, gain, t_max, stop_overrides, label, **kwargs):
        from ..embedding import build_controller, run_embedding

        d = self.data
        if gain is not None:
            raise ConfigError(f"{self.source}: a gain does not apply to the embedding method"
                              " (its feedback is a time-varying LQR; see [embedding] knee_omega, w_scale)")
        if stop_overrides:
            raise ConfigError(f"{self.source}: the embedding method always stops at the foot strike")
        emb = dict(d.get("embedding", {}))
        build = {k: emb[k] for k in ("knee_omega", "knee_zeta", "w_scale") if k in emb}
        if "scales" in emb:
            build["scales"] = tuple(emb["scales"])
        if "knee_degree" in emb:
            build["knee_degree"] = int(emb["knee_degree"])
        if "reference_T" in emb:
            build["reference"] = {"T": float(emb["reference_T"])}
        try:
            ctl = build_controller(**build)
        except UnderwalkError as exc:
            raise ConfigError(f"{self.source}: [embedding]: {exc}") from None
        ini = d.get("initial", {})
        q0 = np.array(ini.get("q", ctl.reference.q_start), dtype=float)
        dq0 = np.array(ini.get("dq", ctl.reference.dq_start), dtype=float)
        if dq1 is not None:
            dq0[0] = float(dq1)
        stop = d.get("stop", {})
        unknown = sorted(set(stop) - {"strike_tolerance", "strike_distance", "hip_min", "max_velocity",
                                      "singular_tol"})
        if unknown:
            raise ConfigError(f"{self.source}: stop.{unknown[0]} does not apply to the embedding method")
        run = dict(d.get("run", {}))
        if t_max is not None:
            run["t_max"] = float(t_max)
        run.update(kwargs)
        opts = {k: stop[k] for k in ("hip_min", "max_velocity", "singular_tol") if k in stop}
        opts.update({k: run[k] for k in ("rtol", "atol", "max_step") if k in run})
        target = d.get("target", {}).get("end")
        if target is not None:
            opts["target_end"] = np.array(target, dtype=float)
        if label is None:
            label = f"{self.name} dq1={dq0[0]:.4g}"

        def go():
            try:
                return run_embedding(q0, dq0, t_max=run.get("t_max", 0.5),
                                     strike_distance=stop.get("strike_distance", 0.05),
                                     strike_tolerance=stop.get("strike_tolerance", 0.0), label=label,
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

    def with_changes(self, **tables) -> Scenario:
        """A copy with some tables updated, e.g. ``with_changes(control={"gain": 1000})``."""
        data = copy.deepcopy(self.data)
        for table, values in tables.items():
            data.setdefault(table, {}).update(values)
        _check(data, self.source)
        return Scenario(data, self.source)


def _function(spec: dict):
    from .. import constraints as C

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


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A shipped scenario by name (``thesis-lagrange4``) or a TOML file by path."""
    p = Path(name_or_path)
    if not p.suffix and not p.exists():
        if str(name_or_path) not in scenario_names():
            raise ConfigError(f"unknown scenario {str(name_or_path)!r}: give a file or one of"
                              f" {', '.join(scenario_names())}")
        p = scenario_path(str(name_or_path))
    src = str(p)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{src}: no such scenario file") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{src}: not valid TOML: {exc}") from None
    _check(data, src)
    return Scenario(data, src)
