r"""Sweeping any scenario value: ``--set PATH=SPEC``, grids, random and Latin-hypercube samples.

A PATH names one value of a scenario file, the way it is written in the TOML::

    control.omega                  [control] omega
    initial.dq[0]                  the first entry of [initial] dq (0-based)
    stop.strike_distance, run.t_max, ground.slope, walk.steps, realloop.rate, ...
    constraints.q2.points[1][1]    the value of the second knot of the q2 constraint
    robot.links[0].mass            mass of link 1 (also length, com, inertia; robot.gravity)
    robot.links[0,1].mass          the same value into links 1 and 2 (both legs: a symmetric walker)

Aliases of the old sweep flags: ``dq1`` = ``initial.dq[0]``, ``gain`` =
``control.gain``, ``t_max`` = ``run.t_max``. A study keeps each input under
the name it was given (``dq1`` stays ``dq1``).

A SPEC is ``v`` (one value), ``a,b,c`` (a list), ``lo:hi:step`` (a grid
``lo + i step`` up to and including ``hi`` to round-off) or ``lo..hi`` (a
range, for ``sample="random"`` or ``"lhs"``). Several specs make a grid by
their Cartesian product, or ``n`` points sampled in the box of their ranges.

:func:`apply` writes one point's values into a copy of the scenario data and
checks the result with the scenario loader's own checker
(:func:`underwalk.scenario.check_scenario_data`), so a swept value is judged
exactly as the same value in a file. Where a value switches the scenario to
another form, :func:`apply` rewrites the scenario first (:func:`notes` says
what it did):

* **control**: ``gain``, ``k1``/``k2``, ``omega``/``zeta`` and ``finite_time``
  are four ways to give the feedback, one at a time. Setting a key of one way
  removes the keys of the others (``control.omega`` in a scenario with
  ``gain = 100`` drops the gain; ``zeta`` is then 1 unless set too).
  Setting two ways at once is an error naming both.
* **robot**: a robot named in ``[scenario] robot`` (``four-link-ctu`` from its
  parts file, ``rabbit`` and the other literature walkers, ``compass-gait``, a
  robot file) is first written out as its own link table ``[[robot.links]]``
  (the links as the model has them: tree order, ``com`` from each link's
  proximal end, inertia about the centre of mass), with the same parameter
  vector ``p`` bit for bit; then ``robot.links[i].mass`` etc. change it. A
  robot whose coordinates an inline table cannot keep (four-link walkers in
  the thesis's coordinates: the loader builds inline tables in tree
  coordinates) gives one message saying so.
* **constraints**: a path into ``[constraints.qN]`` of a scenario with a
  ``preset`` first writes the preset out as its tables (same floats; the
  constraint functions evaluate bit for bit the same), then sets the value.

Nothing is evaluated: paths and values are parsed by regular expressions.
"""

from __future__ import annotations

import copy
import functools
import itertools
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import _validate as V
from .. import limits
from ..errors import ConfigError, UnderwalkError

__all__ = ["ALIASES", "SetSpec", "parse_set", "parse_path", "points", "apply", "notes", "prepare",
           "materialize_robot", "link_table", "expand_preset", "inputs_meta", "SAMPLES"]

#: the old sweep flags and the paths they stand for
ALIASES = {"dq1": "initial.dq[0]", "gain": "control.gain", "t_max": "run.t_max"}
#: the sampling methods of :func:`points`
SAMPLES = ("grid", "random", "lhs")
#: ways to give the feedback in [control] (underwalk.scenario: one of them at a time)
_CONTROL_WAYS = ({"gain"}, {"k1", "k2"}, {"omega", "zeta"}, {"finite_time"})

_KEY = r"[A-Za-z_][A-Za-z0-9_]*"
_SEGMENT = re.compile(rf"({_KEY})((?:\[[0-9]{{1,6}}(?:,[0-9]{{1,6}}){{0,63}}\])*)")
_INDEX = re.compile(r"\[([0-9,]+)\]")
_INT = re.compile(r"[+-]?[0-9]{1,30}")
_FLOAT = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]{1,3})?")
_NONFINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_WORD = re.compile(r"[^\x00-\x1f\x7f,=]{1,200}")
#: longest accepted ``--set`` text (a list of values included)
MAX_TEXT = 100_000
#: most parts (keys and indices) of a path: the deepest value of a scenario is 5 deep
MAX_DEPTH = 8
#: most values one path with index lists may name (``links[0,1,2]``: 3); a robot has at most 12 links
MAX_TARGETS = 1024


def _copy(obj):
    """A deep copy of TOML-like data (tables, lists, immutable scalars); several times faster than copy.deepcopy."""
    if isinstance(obj, dict):
        return {k: _copy(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_copy(v) for v in obj]
    if isinstance(obj, tuple):
        return tuple(_copy(v) for v in obj)
    return obj if isinstance(obj, (str, int, float, bool, type(None))) else copy.deepcopy(obj)


def _show(v) -> str:
    """A value as a user would write it (true/false for bools, repr for floats)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


# ---------------------------------------------------------------------------------------------- paths

#: a key, an index, or several indices (``links[0,3]``: the same value into each)
Token = str | int | tuple


def parse_path(path: str, what: str = "--set") -> tuple[Token, ...]:
    """The keys (str), indices (int) and index lists (tuple of int) of a PATH, after resolving an alias.

    Parameters
    ----------
    path : str
        ``table.key``, ``table.key[i]``, ``robot.links[i].mass``, or an alias of :data:`ALIASES`.
    what : str
        Where it came from, for messages (``--set dq1=1``).

    Raises
    ------
    ConfigError
        Malformed path (the message shows the form).
    """
    if isinstance(path, str) and isinstance(what, str):
        return _parse_path_cached(path, what)        # a batch parses the same few paths for every point
    return _parse_path(path, what)


@functools.lru_cache(maxsize=4096)
def _parse_path_cached(path: str, what: str) -> tuple[Token, ...]:
    return _parse_path(path, what)


def _parse_path(path, what: str) -> tuple[Token, ...]:
    text = ALIASES.get(path, path)
    if not isinstance(text, str) or not text or len(text) > 300:
        raise ConfigError(f"{what}: the path {V.show(path)} must be a key path like control.omega or initial.dq[0]")
    tokens: list[Token] = []
    for part in text.split("."):
        m = _SEGMENT.fullmatch(part)
        if m is None:
            raise ConfigError(f"{what}: path {V.one_line(text)!r}: {V.one_line(part)!r} is not a key with optional"
                              " [index] parts (form: table.key, table.key[i], robot.links[i].mass; aliases "
                              + ", ".join(ALIASES) + ")")
        tokens.append(m.group(1))
        for group in _INDEX.findall(m.group(2)):
            idx = tuple(int(i) for i in group.split(","))
            if len(set(idx)) != len(idx):
                raise ConfigError(f"{what}: path {text!r}: [{group}] names an index twice")
            tokens.append(idx[0] if len(idx) == 1 else idx)
    if len(tokens) < 2 or not isinstance(tokens[1], str):
        raise ConfigError(f"{what}: path {text!r} names a whole table: give table.key (e.g. control.omega)")
    if len(tokens) > MAX_DEPTH:
        raise ConfigError(f"{what}: path {text!r} has {len(tokens)} parts; a scenario value is at most {MAX_DEPTH} deep")
    many = math.prod(len(t) for t in tokens if isinstance(t, tuple))
    if many > MAX_TARGETS:
        raise ConfigError(f"{what}: path {text!r} names {many} values; at most {MAX_TARGETS} at once")
    return tuple(tokens)


def _path_text(tokens: Sequence[Token]) -> str:
    out = ""
    for t in tokens:
        if isinstance(t, tuple):
            out += "[" + ",".join(map(str, t)) + "]"
        else:
            out += f"[{t}]" if isinstance(t, int) else (f".{t}" if out else t)
    return out


# ---------------------------------------------------------------------------------------------- specs

@dataclass(frozen=True)
class SetSpec:
    """One parsed ``--set PATH=SPEC``.

    Attributes
    ----------
    name : str
        The input's name as given (``dq1``, ``control.omega``): the key of its values in
        :func:`points` and the column of a study.
    path : str
        The key path (aliases resolved).
    kind : {"value", "list", "grid", "range"}
    values : tuple
        The values of "value", "list" and "grid" (numbers, bools or strings; a grid's are
        ``lo + i step``, ints when lo, hi and step are all integers).
    lo, hi : float or None
        A range's bounds ("range" only).
    text : str
        The whole ``PATH=SPEC``; ``flag`` the option it came with.
    """

    name: str
    path: str
    kind: str
    values: tuple = ()
    lo: float | None = None
    hi: float | None = None
    text: str = ""
    flag: str = "--set"
    tokens: tuple = field(default=(), repr=False)

    @property
    def where(self) -> str:
        """``--set PATH=SPEC``, for messages."""
        return f"{self.flag} {self.text}"


def _scalar(item: str, where: str):
    s = item.strip()
    if not s:
        raise ConfigError(f"{where}: an empty value (two commas, or nothing after '=')")
    if s in ("true", "false"):
        return s == "true"
    if _INT.fullmatch(s):
        return int(s)
    if _FLOAT.fullmatch(s):
        v = float(s)
        if not math.isfinite(v):
            raise ConfigError(f"{where}: {s!r} is too large for a float (|value| > 1.8e308)")
        return v
    if _NONFINITE.fullmatch(s):
        raise ConfigError(f"{where}: {s!r}: values must be finite")
    if not _WORD.fullmatch(s):
        raise ConfigError(f"{where}: {V.one_line(s)[:60]!r} is neither a number nor true/false nor plain text")
    return s


def _number(item: str, where: str, role: str) -> float | int:
    v = _scalar(item, where)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{where}: {role} = {item.strip()!r} must be a number")
    return v


def _grid(lo, hi, step, where: str) -> tuple:
    if not step > 0:
        raise ConfigError(f"{where}: step = {_show(step)} must be > 0 (lo:hi:step with lo <= hi)")
    if hi < lo:
        raise ConfigError(f"{where}: hi = {_show(hi)} is below lo = {_show(lo)} (lo:hi:step with lo <= hi)")
    r = (float(hi) - float(lo)) / float(step)
    bound = limits.get("sweep_runs")
    if not math.isfinite(r) or r + 1 > bound:
        limits.check("sweep_runs", r + 1 if math.isfinite(r) else math.inf, f"{where}: {r + 1:.4g} values")
    k = round(r)
    # hi counts when (hi - lo) / step is a whole number to a relative 1e-9: far above the round-off of
    # decimal input (a few ulps, 1e-16 relative) and far below a fraction of a step a user would mean
    last = k if abs(r - k) <= 1e-9 * max(1.0, abs(r)) else math.floor(r)
    count = int(last) + 1
    if all(isinstance(v, int) for v in (lo, hi, step)):
        return tuple(lo + i * step for i in range(count))
    return tuple(float(lo) + i * float(step) for i in range(count))


def parse_set(text: str, flag: str = "--set") -> SetSpec:
    """Parse ``PATH=SPEC`` (module docstring).

    Parameters
    ----------
    text : str
        E.g. ``"control.omega=20:80:5"``, ``"dq1=0.5..2"``, ``"stop.scuff=stop,continue"``.
    flag : str
        The option it came with, for messages.

    Returns
    -------
    SetSpec

    Raises
    ------
    ConfigError
        Naming the flag and the text: no ``=``, a malformed path, a malformed or
        non-finite value, ``step <= 0``, ``hi < lo``, more values than the
        ``sweep_runs`` bound (:mod:`underwalk.limits`).
    """
    if not isinstance(text, str):
        raise ConfigError(f"{flag} {V.show(text)}: must be text PATH=SPEC")
    if len(text) > MAX_TEXT:
        raise ConfigError(f"{flag}: {len(text)} characters, more than the {MAX_TEXT} accepted")
    shown = V.one_line(text)
    where = f"{flag} {shown}"
    if "=" not in text:
        raise ConfigError(f"{where}: give PATH=SPEC, e.g. {flag} control.omega=20:80:5 (SPEC: v, a,b,c, lo:hi:step"
                          " or lo..hi)")
    name, spec = (s.strip() for s in text.split("=", 1))
    tokens = parse_path(name, where)
    path = _path_text(tokens)
    if not spec:
        raise ConfigError(f"{where}: nothing after '=' (SPEC: v, a,b,c, lo:hi:step or lo..hi)")
    base = {"name": name, "path": path, "text": shown, "flag": flag, "tokens": tokens}
    if ".." in spec:
        parts = spec.split("..")
        if len(parts) != 2:
            raise ConfigError(f"{where}: a range is lo..hi, got {spec!r}")
        lo, hi = (_number(p, where, r) for p, r in zip(parts, ("lo", "hi")))
        if not float(lo) < float(hi):
            raise ConfigError(f"{where}: the range {spec!r} needs lo < hi")
        return SetSpec(kind="range", lo=float(lo), hi=float(hi), **base)
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise ConfigError(f"{where}: a grid is lo:hi:step, got {spec!r}")
        lo, hi, step = (_number(p, where, r) for p, r in zip(parts, ("lo", "hi", "step")))
        return SetSpec(kind="grid", values=_grid(lo, hi, step, where), **base)
    if "," in spec:
        items = spec.split(",")
        limits.check("sweep_runs", len(items), f"{where}: {len(items)} values")
        return SetSpec(kind="list", values=tuple(_scalar(s, where) for s in items), **base)
    return SetSpec(kind="value", values=(_scalar(spec, where),), **base)


def _check_unique(specs: Sequence[SetSpec]) -> None:
    seen: dict[str, SetSpec] = {}
    for s in specs:
        if s.path in seen:
            o = seen[s.path]
            raise ConfigError(f"{s.where}: {s.path} is already set by {o.where}: give each value once")
        seen[s.path] = s


def points(specs: Sequence[SetSpec], sample: str = "grid", n: int | None = None, seed: int = 0) -> list[dict]:
    """The points of a study: one ``{name: value}`` per run.

    Parameters
    ----------
    specs : sequence of SetSpec
        From :func:`parse_set`.
    sample : {"grid", "random", "lhs"}
        ``grid``: the Cartesian product of the specs' values (the last spec varies fastest);
        every spec must have values (``lo..hi`` is for sampling). ``random``: ``n`` points
        uniform in the box of the ranges (numpy ``Generator``, PCG64); ``lhs``: ``n``
        points of a Latin hypercube in that box (``scipy.stats.qmc.LatinHypercube``,
        scrambled: each of the ``n`` equal strata of every range holds exactly one
        point, at a random place inside it). For these every spec is a range or one
        fixed value (a constant of every point).
    n : int
        Number of samples (random, lhs).
    seed : int
        Seed of the sample: the same seed gives the same points (with the same numpy / scipy).

    Returns
    -------
    list of dict
        ``[{name: value, ...}, ...]``, values as Python numbers (JSON-ready).

    Raises
    ------
    ConfigError
        Naming the flag: a range in a grid, a list in a sample, no range to sample, a bad
        ``n`` or ``seed``, a path given twice, more points than the ``sweep_runs`` bound.
    """
    specs = list(specs)
    if sample not in SAMPLES:
        raise ConfigError(f"--sample {V.show(sample)}: choose one of {', '.join(SAMPLES)}")
    if not specs:
        raise ConfigError("--set: nothing to sweep (give --set PATH=SPEC at least once)")
    _check_unique(specs)
    if sample == "grid":
        for s in specs:
            if s.kind == "range":
                raise ConfigError(f"{s.where}: lo..hi is a range for --sample random or lhs; a grid needs"
                                  " values: lo:hi:step or a,b,c")
        total = math.prod(len(s.values) for s in specs)
        limits.check("sweep_runs", total, "--set: the grid of " + " x ".join(str(len(s.values)) for s in specs)
                     + f" = {total} runs")
        names = [s.name for s in specs]
        return [dict(zip(names, combo)) for combo in itertools.product(*(s.values for s in specs))]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError(f"--samples {V.show(n)}: --sample {sample} needs a whole number of samples >= 1")
    limits.check("sweep_runs", n, f"--samples {n}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2 ** 63:
        raise ConfigError(f"--seed {V.show(seed)}: must be a whole number in [0, 2^63)")
    ranges = [s for s in specs if s.kind == "range"]
    for s in specs:
        if s.kind in ("list", "grid"):
            raise ConfigError(f"{s.where}: --sample {sample} draws from ranges lo..hi; give a range (or one fixed"
                              " value), or use --sample grid for a list or grid")
    if not ranges:
        raise ConfigError(f"--sample {sample}: no range to sample: give at least one --set PATH=lo..hi")
    d = len(ranges)
    if sample == "random":
        unit = np.random.default_rng(seed).random((n, d))
    else:
        from scipy.stats import qmc

        unit = qmc.LatinHypercube(d=d, rng=np.random.default_rng(seed)).random(n)
    lo = np.array([s.lo for s in ranges])
    hi = np.array([s.hi for s in ranges])
    box = lo + unit * (hi - lo)
    # u in [0, 1) maps into [lo, hi); round-off can reach hi at most, never beyond (clip for certainty)
    box = np.minimum(np.maximum(box, lo), hi)
    fixed = {s.name: s.values[0] for s in specs if s.kind == "value"}
    out = []
    for row in box:
        pt = {}
        k = 0
        for s in specs:
            if s.kind == "range":
                pt[s.name] = float(row[k])
                k += 1
            else:
                pt[s.name] = fixed[s.name]
        out.append(pt)
    return out


def inputs_meta(specs: Sequence[SetSpec], sample: str = "grid", seed: int = 0) -> list[dict]:
    """The ``inputs`` entry of a study's meta table: one ``{"name", "path", "kind", ...}`` per spec.

    ``kind`` is the sample (``grid``, ``random``, ``lhs``); a grid input has ``values``,
    a sampled range ``lo``, ``hi``, ``seed``, a fixed value of a sample ``values`` (one).
    """
    out = []
    for s in specs:
        row = {"name": s.name, "path": s.path, "kind": sample, "spec": s.text.split("=", 1)[1].strip()}
        if s.kind == "range":
            row.update(lo=s.lo, hi=s.hi, seed=seed)
        else:
            row["values"] = list(s.values)
        out.append(row)
    return out


# ---------------------------------------------------------------------------------------------- robots

def link_table(params, name: str = "robot", description: str = "") -> dict:
    """A ``[robot]`` table (``[[robot.links]]``, underwalk.robots.links) that rebuilds ``params`` exactly.

    Parameters
    ----------
    params : ChainParams
        A robot's links (tree order), gravity, actuation, parents, swing link.

    Returns
    -------
    dict
        ``{"name", "description", "gravity", "swing", "links": [...]}``; each link has
        ``name, length, mass, com`` (from its proximal end), ``inertia`` (about its centre of
        mass), ``actuated`` and, after the first, ``parent`` (1-based). The same floats as
        ``params``: :func:`underwalk.robots.links.parse_links` of it gives ``params.vector()``
        bit for bit.
    """
    names = [lk.name for lk in params.links]
    if any(not isinstance(nm, str) or not nm.strip() for nm in names) or len(set(names)) != len(names):
        names = [f"link{i + 1}" for i in range(params.n)]
    links = []
    for i, lk in enumerate(params.links):
        d = {"name": names[i], "length": float(lk.length), "mass": float(lk.mass), "com": float(lk.com),
             "inertia": float(lk.inertia), "actuated": bool(params.actuated[i])}
        if i > 0:
            d["parent"] = int(params.parents[i]) + 1
        if params.motor_against[i] != params.parents[i]:
            d["motor_against"] = int(params.motor_against[i]) + 1      # 1-based; 0: the ground
        links.append(d)
    out = {"name": name, "gravity": float(params.gravity), "swing": int(params.swing) + 1, "links": links}
    if description:
        out["description"] = description
    return out


#: materialized robots: (scenario table as JSON, source) -> (the [robot] table, None) or (None, reason)
_ROBOTS: dict[tuple[str, str], tuple[dict | None, str | None]] = {}
_CACHE_SIZE = 64


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    a = np.ascontiguousarray(a, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    return a.shape == b.shape and bool(np.array_equal(a.view(np.uint64), b.view(np.uint64)))


def materialize_robot(data: dict, source: str = "<memory>", what: str = "robot") -> dict:
    """The scenario with its named robot written out as its own ``[robot]`` link table.

    ``[scenario] robot`` (a shipped name or a robot file) is replaced by the table of
    :func:`link_table` of the robot it names; ``scenario.coordinates`` stays. A scenario
    that already has a ``[robot]`` table is returned as a copy. The result is checked
    once per robot (and cached): the loader must build from it a robot with the same
    parameter vector ``p`` (bit for bit) and the same coordinates.

    Raises
    ------
    ConfigError
        Naming ``what`` (e.g. ``--set robot.links[0].mass``): the method is the
        embedding (its controller builds its own four-link-ctu), the robot cannot be
        built, or the loader would build the table in other coordinates (the four-link
        walkers in thesis coordinates, today).
    """
    new = _copy(data)
    _materialize_into(new, source, what)
    return new


def _materialize_into(new: dict, source: str, what: str) -> None:
    if "robot" in new:
        return
    sc = new.get("scenario", {})
    if sc.get("method") == "embedding":
        raise ConfigError(f"{what}: the robot of method = 'embedding' is fixed (the embedding's controller and"
                          " plant are built from four-link-ctu in underwalk.embedding), robot values cannot be set")
    key = (json.dumps(sc, sort_keys=True, default=str), json.dumps(new.get("constraints"), sort_keys=True, default=str),
           str(source))
    if key not in _ROBOTS:
        if len(_ROBOTS) >= _CACHE_SIZE:
            _ROBOTS.pop(next(iter(_ROBOTS)))
        _ROBOTS[key] = _materialize(new, source)
    table, reason = _ROBOTS[key]
    if table is None:
        raise ConfigError(f"{what}: {reason}")
    new["scenario"] = {k: v for k, v in sc.items() if k != "robot"}
    new["robot"] = _copy(table)


def _materialize(data: dict, source: str) -> tuple[dict | None, str | None]:
    from ..scenario import Scenario

    try:
        model = Scenario(data, source).robot()
    except UnderwalkError as exc:
        return None, f"the scenario's robot cannot be built: {V.one_line(str(exc))}"
    name = data.get("scenario", {}).get("robot", "four-link-ctu")
    table = link_table(model.params, name=model.name or name,
                       description=f"{name} written out as its link table (underwalk.studies.sampling)")
    trial = _copy(data)
    trial["scenario"] = {k: v for k, v in trial.get("scenario", {}).items() if k != "robot"}
    trial["robot"] = table
    try:
        rebuilt = Scenario(trial, source).robot()
    except UnderwalkError as exc:
        return None, f"{name} cannot be written out as a [robot] link table: {V.one_line(str(exc))}"
    coords = data.get("scenario", {}).get("coordinates")
    if rebuilt.coords.order != model.coords.order:
        return None, (f"{name} in coordinates {model.coords.label!r} (order {model.coords.order}) cannot be written"
                      f" out as a [robot] link table: the scenario loader builds an inline table in"
                      f" {rebuilt.coords.label!r} coordinates (order {rebuilt.coords.order})"
                      + (f" and ignores scenario.coordinates = {coords!r}" if coords else "")
                      + "; robot values of this scenario cannot be swept until it keeps them (docs/studies.md)")
    cons = data.get("constraints", {})
    tables = [k for k, v in cons.items() if isinstance(v, dict)] if isinstance(cons, dict) else []
    if tables and rebuilt.coords.names != model.coords.names:
        return None, (f"{name} as a link table names its coordinates {', '.join(rebuilt.coords.names)}, not"
                      f" {', '.join(model.coords.names)} as [constraints.{tables[0]}] expects")
    if not _same_bits(rebuilt.p, model.p):
        return None, f"{name} as a link table does not give the same parameter vector p (a bug: please report it)"
    return table, None


# ---------------------------------------------------------------------------------------------- constraints

#: expanded presets: (constraints, robot, scenario tables as JSON, source) -> (tables, None) or (None, reason)
_PRESETS: dict[tuple, tuple[dict | None, str | None]] = {}


def expand_preset(data: dict, source: str = "<memory>", what: str = "constraints") -> dict:
    """The scenario with ``constraints.preset`` written out as one ``[constraints.qN]`` table per coordinate.

    The tables rebuild the preset's functions from the same floats (checked once per
    preset and robot, and cached: values and first and second derivatives bit for bit
    across the domain). A scenario without a preset is returned as a copy.

    Raises
    ------
    ConfigError
        Naming ``what``: the preset has a member with no table form, or is
        ``embedding-refit`` (built from a run).
    """
    new = _copy(data)
    _expand_into(new, source, what)
    return new


def _expand_into(new: dict, source: str, what: str) -> None:
    cons = new.get("constraints")
    if not isinstance(cons, dict) or "preset" not in cons:
        return
    key = (json.dumps(cons, sort_keys=True, default=str), json.dumps(new.get("robot"), sort_keys=True, default=str),
           json.dumps(new.get("scenario"), sort_keys=True, default=str), str(source))
    if key not in _PRESETS:
        if len(_PRESETS) >= _CACHE_SIZE:
            _PRESETS.pop(next(iter(_PRESETS)))
        _PRESETS[key] = _expand(new, source)
    tables, reason = _PRESETS[key]
    if tables is None:
        raise ConfigError(f"{what}: {reason}")
    new["constraints"] = _copy(tables)


def _expand(data: dict, source: str) -> tuple[dict | None, str | None]:
    from .. import constraints as C
    from ..scenario import Scenario, function_table

    cons = data["constraints"]
    preset = str(cons["preset"]).strip().lower().replace("_", "-")
    if preset not in C.PRESETS:
        return None, (f"constraints.preset = {cons['preset']!r} is built from a run (not a fixed set of values):"
                      " its tables cannot be written out")
    try:
        names = tuple(Scenario(data, source).robot().coords.names)
    except UnderwalkError as exc:
        return None, V.one_line(str(exc))
    cset = C.preset(preset)
    tables: dict[str, Any] = {"name": cset.name} if cset.name else {}
    for idx, fn in cset.items():
        tbl = function_table(fn)
        if tbl is None:
            return None, (f"constraints.preset = {preset!r}: its {names[idx]} is a {type(fn).__name__} with no"
                          f" table form (scaled coefficients); write your own [constraints.{names[idx]}] tables")
        tables[names[idx]] = tbl
    trial = _copy(data)
    trial["constraints"] = tables
    try:
        reason = _same_constraints(cset, Scenario(trial, source).constraints())
    except UnderwalkError as exc:
        return None, f"constraints.preset = {preset!r} as tables: {V.one_line(str(exc))}"
    return (None, reason) if reason else (tables, None)


def _same_constraints(a, b) -> str | None:
    """None if the sets evaluate bit for bit alike (values, first and second derivatives) across the domain."""
    if a.indices != b.indices:
        return f"the tables constrain {b.indices}, the preset {a.indices} (a bug: please report it)"
    lo, hi = a.domain
    lo, hi = (lo, hi) if math.isfinite(lo) and math.isfinite(hi) else (-1.0, 1.0)
    xs = np.linspace(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), 41)
    for idx in a.indices:
        fa, fb = a[idx], b[idx]
        va = np.array([fa(xs), fa.d1(xs), fa.d2(xs)], dtype=float)
        vb = np.array([fb(xs), fb.d1(xs), fb.d2(xs)], dtype=float)
        if not _same_bits(va, vb):
            return f"the tables of coordinate {idx} differ from the preset (a bug: please report it)"
    return None


# ---------------------------------------------------------------------------------------------- apply

def _canonical(values: Mapping) -> list[tuple[str, tuple, Any]]:
    out, seen = [], {}
    for name, v in values.items():
        tokens = parse_path(name, f"--set {name}")
        path = _path_text(tokens)
        if path in seen:
            raise ConfigError(f"--set {name}: {path} is already set by --set {seen[path]}: give each value once")
        seen[path] = name
        out.append((name, tokens, v))
    return out


def _needs_preset_expansion(data: dict, tokens: tuple) -> bool:
    cons = data.get("constraints")
    return (tokens[0] == "constraints" and isinstance(cons, dict) and "preset" in cons and len(tokens) > 2
            and tokens[1] not in ("preset", "name", "phase"))


def prepare(data: dict, names, source: str = "<memory>", flag: str = "--set") -> dict:
    """The scenario data rewritten so that the paths ``names`` can be set (module docstring).

    Writes out a named robot (:func:`materialize_robot`) for ``robot.*`` paths and a
    constraint preset (:func:`expand_preset`) for paths into ``[constraints.qN]``. The
    feedback rewrite of ``[control]`` happens in :func:`apply` (it depends on which keys
    are set). Idempotent; :func:`apply` calls it.
    """
    new = _copy(data)
    for name in names:
        tokens = parse_path(name, f"{flag} {name}")
        if tokens[0] == "robot":
            _materialize_into(new, source, f"{flag} {name}")
        if _needs_preset_expansion(new, tokens):
            _expand_into(new, source, f"{flag} {name}")
    return new


def notes(data: dict, names, source: str = "<memory>") -> list[str]:
    """What :func:`apply` rewrites in ``data`` to set ``names`` (one sentence each), for a command to print."""
    out = []
    toks = [parse_path(n, f"--set {n}") for n in names]
    sc = data.get("scenario", {})
    if any(t[0] == "robot" for t in toks) and "robot" not in data:
        out.append(f"robot {sc.get('robot', 'four-link-ctu')!r} written out as its link table [robot] (same p, bit for"
                   " bit) so that robot.links[i].* can be set")
    cons = data.get("constraints")
    if any(_needs_preset_expansion(data, t) for t in toks):
        out.append(f"constraints.preset = {cons['preset']!r} written out as its [constraints.qN] tables (same floats)")
    ctl = data.get("control", {}) if isinstance(data.get("control"), dict) else {}
    set_keys = {t[1] for t in toks if t[0] == "control" and isinstance(t[1], str)}
    for way in _CONTROL_WAYS:
        if set_keys & way:
            dropped = sorted(k for k in ctl if k not in way and k not in set_keys)
            if dropped:
                given = ", ".join(sorted(set_keys & way))
                out.append(f"control.{given} replaces " + ", ".join(f"control.{k} = {_show(ctl[k])}" for k in dropped)
                           + " (one way of giving the feedback at a time)")
    return out


def _coerce(old, v, where: str, path: str):
    """``v`` in the type of the value it replaces (``old``; ``_MISSING`` if the key is new)."""
    if old is _MISSING:
        return v
    if isinstance(old, bool):
        if not isinstance(v, bool):
            raise ConfigError(f"{where}: {path} is {_show(old)} in the scenario: give true or false, not {_show(v)}")
        return v
    if isinstance(old, (int, float)):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{where}: {path} = {V.show(v)}: must be a number (the scenario has {_show(old)})")
        if isinstance(old, float):
            return float(v)
        return int(v) if isinstance(v, float) and v.is_integer() and abs(v) < 2 ** 53 else v
    if isinstance(old, str):
        if not isinstance(v, str):
            raise ConfigError(f"{where}: {path} = {_show(v)}: must be text (the scenario has {old!r})")
        return v
    return v


class _Missing:
    def __repr__(self) -> str:
        return "<missing>"


_MISSING = _Missing()


def _concrete(tokens: tuple) -> list[tuple]:
    """The single-index paths of a path with index lists (``links[0,3].mass``: ``links[0].mass``, ``links[3].mass``)."""
    choices = [t if isinstance(t, tuple) else (t,) for t in tokens]
    return [tuple(c) for c in itertools.product(*choices)]


def _set(data: dict, tokens: tuple, v, where: str) -> None:
    for one in _concrete(tokens):
        _set_one(data, one, v, where)


def _set_one(data: dict, tokens: tuple, v, where: str) -> None:
    node: Any = data
    for k, tok in enumerate(tokens):
        here = _path_text(tokens[:k + 1])
        last = k == len(tokens) - 1
        if isinstance(tok, int):
            if not isinstance(node, list):
                raise ConfigError(f"{where}: {_path_text(tokens[:k])} is not a list: it has no entry [{tok}]")
            if tok >= len(node):
                raise ConfigError(f"{where}: {here}: index out of range ({_path_text(tokens[:k])} has {len(node)}"
                                  f" entr{'y' if len(node) == 1 else 'ies'}: 0..{len(node) - 1})")
        else:
            if not isinstance(node, dict):
                raise ConfigError(f"{where}: {_path_text(tokens[:k])} is not a table: it has no key {tok!r}")
            if tok not in node:
                if last:
                    node[tok] = v
                    return
                if isinstance(tokens[k + 1], int):
                    raise ConfigError(f"{where}: {here} is not in the scenario: there is no list to index")
                node[tok] = {}
        child = node[tok]
        if last:
            if isinstance(child, dict):
                raise ConfigError(f"{where}: {here} is a table: name one of its keys ({', '.join(map(str, child))})")
            if isinstance(child, list):
                raise ConfigError(f"{where}: {here} is a list of {len(child)}: set one entry, e.g. {here}[0]")
            node[tok] = _coerce(child, v, where, here)
            return
        node = child


def apply(data: dict, values: Mapping[str, Any], source: str = "<memory>", flag: str = "--set") -> dict:
    """A new scenario data dict with ``values`` set, checked by the scenario's own checker.

    Parameters
    ----------
    data : dict
        Scenario data (``Scenario.data``); not modified.
    values : mapping
        ``{name: value}``: a point of :func:`points` (names are paths or aliases).
    source : str
        The scenario's file or name (the checker resolves relative robot files from it).
    flag : str
        The option the values came with, for messages.

    Returns
    -------
    dict
        A deep copy with the values set, rewritten as the module docstring says (named
        robot written out, preset written out, one way of giving the feedback).

    Raises
    ------
    ConfigError
        One message naming the flag, the path and the value, e.g.
        ``--set control.gain=-5: control.gain = -5.0: must be >= 0``: an unknown table or
        key, an index out of range, a number where text is needed (or the reverse), a value
        out of range, a conflict (both named).
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: scenario data must be a table (dict), got {type(data).__name__}")
    items = _canonical(values)
    new = prepare(data, [n for n, _, _ in items], source, flag)
    set_keys = {t[1] for _, t, _ in items if t[0] == "control" and isinstance(t[1], str)}
    ctl = new.get("control")
    if set_keys and isinstance(ctl, dict):
        for way in _CONTROL_WAYS:
            if set_keys & way:
                for k in [k for k in ctl if k not in way and k not in set_keys]:
                    del ctl[k]
    for name, tokens, v in items:
        where = f"{flag} {name}={_show(v)}"
        if (tokens[:2] == ("initial", "dq") and new.get("scenario", {}).get("method") == "embedding"
                and "dq" not in new.get("initial", {})):
            raise ConfigError(f"{where}: initial.dq is not in the scenario: the embedding starts from its reference's"
                              " velocity (dq1 is found by shooting); give initial.dq in the file to set its entries, or"
                              " override dq1 with Scenario.run(dq1=...)")
        _set(new, tokens, v, where)
    try:
        from ..scenario import check_scenario_data

        check_scenario_data(new, source)
    except UnderwalkError as exc:
        msg = V.one_line(str(exc))
        if msg.startswith(f"{source}: "):
            msg = msg[len(source) + 2:]
        blamed = [(n, t, v) for n, t, v in items
                  if any(re.search(re.escape(_path_text(c)) + r"(?![A-Za-z0-9_\[])", msg) for c in _concrete(t))]
        who = blamed or items
        raise ConfigError(" ".join(f"{flag} {n}={_show(v)}" for n, _, v in who) + f": {msg}") from None
    return new
