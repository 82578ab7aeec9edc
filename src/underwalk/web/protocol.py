"""The tuner's WebSocket protocol: message parsing, scenario building, and result payloads.

Every message is one JSON object (UTF-8 text, at most :data:`MAX_MESSAGE_BYTES`).

From the page to the server::

    {"type": "run",  "seq": 7, "tables": {...}}   simulate with these tables
    {"type": "save", "seq": 8, "tables": {...}}   the scenario TOML of these tables

``tables`` holds the editable tables of a scenario file (:data:`EDITABLE_TABLES`:
``constraints``, ``initial``, ``control``, ``stop``, ``run``, ``walk``, ``ground``,
``target``, ``realloop``), each replacing the loaded scenario's table of that name; a table left
out keeps the loaded one, a table given as ``null`` is removed. ``[scenario]``
(robot, coordinates, method) cannot change from the page. The merged data go
through :func:`underwalk.scenario.check_scenario_data`, the scenario loader's
validation, so a value the page sends is judged exactly as the same value in a
file would be. Nothing is evaluated.

From the server to the page::

    {"type": "hello", ...}                          on connect: the scenario, its tables, limits
    {"type": "result", "seq": 7, ...}               a simulated run (see :func:`run_payload`)
    {"type": "checks", "seq": 7, "checks": {...}}   then the checks of that run (:func:`check_payload`),
                                                    unless a newer input already waits
    {"type": "saved", "seq": 8, "toml": "...", "filename": "..."}
    {"type": "error", "seq": 7 or null, "message": "..."}   invalid input or a malformed message

This module has no web framework in it: it is the part tested without a server.
"""

from __future__ import annotations

import copy
import json
import math

import numpy as np

from ..errors import ConfigError, UnderwalkError

__all__ = ["MAX_MESSAGE_BYTES", "EDITABLE_TABLES", "PAGE_SOURCE", "parse_message", "merge_tables",
           "expand_constraints", "constraint_views", "run_payload", "walk_payload", "check_payload",
           "round_rows"]

#: largest message the server reads [bytes]; a scenario's tables are a few kB (64 knots per
#: constraint at most, see underwalk.limits), so 256 KiB leaves room without letting a page send megabytes
MAX_MESSAGE_BYTES = 256 * 1024
#: tables of a scenario file that the page may replace
EDITABLE_TABLES = ("constraints", "initial", "control", "stop", "run", "walk", "ground", "target", "realloop")
#: the name validation messages give for values that came from the page
PAGE_SOURCE = "page"
#: message types the page may send
_TYPES = ("run", "save")
#: largest number of samples of each plotted series sent to the page (the plots are < 1000 px wide)
MAX_PLOT_POINTS = 600
#: stick figures in the film strip
FILM_FRAMES = 9
#: postures sent for the page's animation of the step(s) (evenly spaced in time)
ANIM_FRAMES = 48


def _reject_constant(name: str):
    raise ConfigError(f"{PAGE_SOURCE}: the message contains {name}: numbers must be finite")


def parse_message(text) -> dict:
    """Parse and check one message from the page.

    Parameters
    ----------
    text : str or bytes
        The WebSocket frame.

    Returns
    -------
    dict
        ``{"type": "run" | "save", "seq": int, "tables": dict}``.

    Raises
    ------
    ConfigError
        Too large, not JSON, not an object, unknown type, bad ``seq``, unknown
        or non-table entries in ``tables``; the message says which.
    """
    if isinstance(text, (bytes, bytearray)):
        if len(text) > MAX_MESSAGE_BYTES:
            raise ConfigError(f"{PAGE_SOURCE}: message of {len(text)} bytes is above the bound of {MAX_MESSAGE_BYTES}")
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError:
            raise ConfigError(f"{PAGE_SOURCE}: the message is not UTF-8 text") from None
    if not isinstance(text, str):
        raise ConfigError(f"{PAGE_SOURCE}: the message must be JSON text")
    size = len(text.encode("utf-8", "surrogatepass"))
    if size > MAX_MESSAGE_BYTES:
        raise ConfigError(f"{PAGE_SOURCE}: message of {size} bytes is above the bound of {MAX_MESSAGE_BYTES}")
    try:
        msg = json.loads(text, parse_constant=_reject_constant)
    except ConfigError:
        raise
    except RecursionError:
        raise ConfigError(f"{PAGE_SOURCE}: the message is nested too deeply") from None
    except ValueError as exc:          # JSONDecodeError, or an integer literal too long to convert
        raise ConfigError(f"{PAGE_SOURCE}: the message is not valid JSON: {exc}") from None
    if not isinstance(msg, dict):
        raise ConfigError(f"{PAGE_SOURCE}: the message must be a JSON object with a 'type'")
    kind = msg.get("type")
    if kind not in _TYPES:
        raise ConfigError(f"{PAGE_SOURCE}: type = {_show(kind)}: choose one of {', '.join(_TYPES)}")
    seq = msg.get("seq", 0)
    if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq < 2 ** 53:
        raise ConfigError(f"{PAGE_SOURCE}: seq = {_show(seq)}: must be an integer in [0, 2^53)")
    extra = sorted(set(msg) - {"type", "seq", "tables"})
    if extra:
        raise ConfigError(f"{PAGE_SOURCE}: unknown key {extra[0]!r} in the message (allowed: type, seq, tables)")
    tables = msg.get("tables", {})
    if not isinstance(tables, dict):
        raise ConfigError(f"{PAGE_SOURCE}: tables = {_show(tables)}: must be an object of scenario tables")
    for name, tbl in tables.items():
        if name == "scenario":
            raise ConfigError(f"{PAGE_SOURCE}: [scenario] (robot, coordinates, method) cannot be changed from the"
                              " page: start underwalk tune with another scenario file")
        if name not in EDITABLE_TABLES:
            raise ConfigError(f"{PAGE_SOURCE}: unknown table [{name}] (the page may change:"
                              f" {', '.join(EDITABLE_TABLES)})")
        if tbl is not None and not isinstance(tbl, dict):
            raise ConfigError(f"{PAGE_SOURCE}: {name} = {_show(tbl)}: must be a table (object) or null")
    return {"type": kind, "seq": seq, "tables": tables}


def _show(v) -> str:
    s = json.dumps(v) if isinstance(v, (str, int, float, bool, type(None))) else type(v).__name__
    return s if len(s) <= 60 else s[:57] + "..."


def merge_tables(base: dict, tables: dict, *, expanded: dict | None = None) -> dict:
    """The scenario data of ``base`` with the page's ``tables``, checked like a file.

    Parameters
    ----------
    base : dict
        The loaded scenario's data (not changed).
    tables : dict
        From :func:`parse_message`: table name -> table (replaces) or None (removes).
    expanded : dict, optional
        The explicit form of ``base["constraints"]`` the page was given
        (:func:`expand_constraints`): a page table equal to it is replaced by the
        file's own table (a preset stays a preset in a saved file).

    Raises
    ------
    ConfigError
        From :func:`underwalk.scenario.check_scenario_data`, naming ``page``,
        the key path and the value.
    """
    from ..scenario import check_scenario_data

    data = copy.deepcopy(base)
    for name, tbl in tables.items():
        if tbl is None:
            data.pop(name, None)
        elif name == "constraints" and expanded is not None and tbl == expanded and "constraints" in base:
            data[name] = copy.deepcopy(base["constraints"])
        else:
            data[name] = copy.deepcopy(tbl)
    check_scenario_data(data, PAGE_SOURCE)
    return data


# --------------------------------------------------------------------------- constraints


def expand_constraints(cset, names) -> dict | None:
    """The explicit ``[constraints]`` tables (one per coordinate) that rebuild ``cset`` exactly.

    Parameters
    ----------
    cset : ConstraintSet
        E.g. a preset's.
    names : sequence of str
        The robot's coordinate names (``model.coords.names``).

    Returns
    -------
    dict or None
        ``{"name": ..., "q2": {...}, ...}``; None when some member has no table form
        (then the page shows the curves without editable points).
    """
    from ..scenario import function_table

    out = {"name": cset.name} if cset.name else {}
    for idx, fn in cset.items():
        tbl = function_table(fn)
        if tbl is None:
            return None
        out[names[idx]] = tbl
    return out


def _finite_points(cset) -> list[float]:
    xs = []
    for fn in cset.functions:
        xs.extend(v for v in fn.domain if math.isfinite(v))
    return xs


def constraint_views(cset, names, tables: dict | None, q1_start: float, q1_end: float, samples: int = 121) -> dict:
    """What the page draws of the constraints: each curve over the step and its editable points.

    Parameters
    ----------
    cset : ConstraintSet
    names : sequence of str
        Robot coordinate names.
    tables : dict or None
        The explicit ``[constraints]`` tables in use (None: not editable).
    q1_start, q1_end : float
        The step's phase range [rad] (from the initial posture and the target).
    samples : int
        Points of each curve.

    Returns
    -------
    dict
        ``{"range": [lo, hi], "phase": name, "items": [{"coord", "index", "kind", "points" [[q1, value]],
        "drag" ("xy" | "y" | "none"), "q1" (samples,), "value" (samples,)}]}``, angles in rad.
    """
    xs = [q1_start, q1_end] + _finite_points(cset)
    lo, hi = min(xs), max(xs)
    if not hi > lo:
        lo, hi = lo - 0.1, hi + 0.1
    pad = 0.04 * (hi - lo)
    grid = np.linspace(lo - pad, hi + pad, samples)
    phi, _, _ = cset.evaluate(grid)
    items = []
    for row, idx in enumerate(cset.indices):
        name = names[idx]
        spec = (tables or {}).get(name)
        kind = spec.get("kind") if isinstance(spec, dict) else None
        points: list = []
        drag = "none"
        if kind in ("lagrange", "spline"):
            points, drag = [[float(a), float(b)] for a, b in spec["points"]], "xy"
        elif kind == "bezier":
            m = len(spec["control"]) - 1
            a, b = float(spec["q1_start"]), float(spec["q1_end"])
            points = [[a + (b - a) * i / max(m, 1), float(v)] for i, v in enumerate(spec["control"])]
            drag = "y"
        elif kind == "constant":
            points, drag = [[0.5 * (q1_start + q1_end), float(spec["value"])]], "y"
        items.append({"coord": name, "index": int(idx), "kind": kind or type(cset[idx]).__name__.lower(),
                      "points": points, "drag": drag, "q1": round_rows(grid), "value": round_rows(phi[row])})
    return {"range": [float(lo - pad), float(hi + pad)], "phase": names[cset.phase_index], "items": items}


# --------------------------------------------------------------------------- results


def round_rows(a, digits: int = 6):
    """Rows of ``a`` as lists rounded to ``digits`` significant digits of each row's largest magnitude.

    For plotting only (a 1000-px plot shows about 3 digits); the numbers the page
    prints come from the full-precision summaries.
    """
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        big = float(np.max(np.abs(a[np.isfinite(a)]), initial=0.0))
        dec = digits - 1 - (int(math.floor(math.log10(big))) if big > 0 else 0)
        r = np.round(a, max(min(dec, 15), 0))
        return [v if math.isfinite(v) else None for v in r.tolist()]
    return [round_rows(row, digits) for row in a]


def _pick(n: int, limit: int = MAX_PLOT_POINTS) -> np.ndarray:
    """Indices of at most ``limit`` samples out of ``n``, evenly spread, first and last kept."""
    if n <= limit:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, limit).round().astype(int))


def _frames(t: np.ndarray, count: int = FILM_FRAMES) -> np.ndarray:
    """Sample indices at ``count`` evenly spaced times over ``t``."""
    if t.size == 0:
        return np.arange(0)
    targets = np.linspace(t[0], t[-1], count)
    return np.unique(np.clip(np.searchsorted(t, targets), 0, t.size - 1))


def _series(model, t, q, dq, tau, height, error, error_names) -> dict:
    names = list(model.coords.names)
    idx = _pick(t.size)
    return {"t": round_rows(t[idx], 9), "q": round_rows(q[:, idx]), "dq": round_rows(dq[:, idx]),
            "tau": round_rows(tau[:, idx]) if tau.size else [], "height": round_rows(height[idx]),
            "error": round_rows(error[:, idx]) if error is not None and error.size else [],
            "names": names, "tau_names": [names[i] for i in model.actuated_indices],
            "error_names": list(error_names)}


def run_payload(result) -> dict:
    """The page's view of a one-step :class:`~underwalk.sim.result.StepResult`.

    ``summary`` is ``result.summary()`` at full precision: the numbers
    ``underwalk simulate --json`` prints for the same scenario (without its timing).
    """
    from ..sim.io import to_jsonable

    model = result.model
    foot = result.foot_path()
    out = {"kind": "step", "status": result.status, "message": result.message, "success": bool(result.success),
           "summary": to_jsonable(result.summary()),
           "events": [{"name": e.name, "t": float(e.t)} for e in result.events]}
    out.update(_series(model, result.t, result.q, result.dq, result.tau, foot[1], result.error, result.error_names))
    fr = _frames(result.t)
    out["frames"] = [{"t": float(result.t[j]), "P": round_rows(model.joint_positions(result.q[:, j]))} for j in fr]
    out["anim"] = [{"t": float(result.t[j]), "P": round_rows(model.joint_positions(result.q[:, j]))}
                   for j in _frames(result.t, ANIM_FRAMES)]
    out["slope"] = 0.0
    return out


def walk_payload(result, cset=None) -> dict:
    """The page's view of a :class:`~underwalk.hybrid.walk.WalkResult` (several steps).

    ``summary`` is ``result.summary()`` (what ``underwalk walk --json`` prints, without
    the scenario name). The swing-foot height is measured vertically from the ground
    line ``y = -x tan(slope)``; the constraint error is ``q_a - Phi(q1)`` in each
    step's own coordinates (``cset`` None: none, as for a passive walker).
    """
    from ..sim.io import to_jsonable

    model = result.model
    n = model.n
    foot = model.foot_path(result.q) + result.stance_foot
    height = foot[1] + foot[0] * math.tan(result.slope)
    error, error_names = None, []
    if cset is not None and cset.n == n:
        error = cset.error(result.q)
        error_names = [f"{model.coords.names[i]} - Phi" for i in cset.indices]
    out = {"kind": "walk", "status": result.status, "message": result.message, "success": bool(result.success),
           "summary": to_jsonable(result.summary()), "events": [], "slope": float(result.slope)}
    for s in result.steps:
        out["events"].append({"name": f"step {s.index}: {s.status}", "t": float(s.t_start + s.duration)})
    out.update(_series(model, result.t, result.q, result.dq, result.tau, height, error, error_names))
    fr = _frames(result.t, max(FILM_FRAMES, 2 * len(result.steps) + 1))
    out["frames"] = [{"t": float(result.t[j]),
                      "P": round_rows(model.joint_positions(result.q[:, j]) + result.stance_foot[:, j])} for j in fr]
    out["anim"] = [{"t": float(result.t[j]),
                    "P": round_rows(model.joint_positions(result.q[:, j]) + result.stance_foot[:, j])}
                   for j in _frames(result.t, max(ANIM_FRAMES, 12 * len(result.steps)))]
    return out


def check_payload(model, cset, data: dict) -> dict:
    """The checks of ``underwalk check`` on the page's scenario, and where they fail.

    The step is ``q1`` from ``initial.q[0]`` to ``target.end[0]`` (else the end of the
    set's domain) with ``stop.strike_distance`` (default 0.05 m), as ``underwalk check``
    takes it.

    Returns
    -------
    dict
        ``ok``, ``problems`` (sentences), ``summary`` (the text ``underwalk check``
        prints), ``q1`` and ``foot_y`` along the constrained motion [rad, m],
        ``below`` intervals (``q1_enter``, ``q1_exit``, ``depth``, ``before_strike``),
        ``singular`` (q1 where the decoupling term changes sign), ``domain``,
        ``in_domain``; or ``{"error": message}`` when the check cannot run.
    """
    from ..constraints import check

    q1_start = float(data.get("initial", {}).get("q", [cset.domain[0]])[0])
    target = data.get("target", {}).get("end")
    q1_end = float(target[0]) if target else float(cset.domain[1])
    dist = float(data.get("stop", {}).get("strike_distance", 0.05))
    try:
        rep = check(model, cset, q1_start, q1_end, strike_distance=dist)
    except UnderwalkError as exc:
        return {"error": str(exc), "ok": False, "problems": [str(exc)], "q1_start": q1_start, "q1_end": q1_end}
    idx = _pick(rep.q1.size, 201)
    return {"ok": bool(rep.ok), "problems": list(rep.problems), "summary": rep.summary(),
            "q1_start": q1_start, "q1_end": q1_end, "strike_distance": dist,
            "q1": round_rows(rep.q1[idx]), "foot_x": round_rows(rep.foot[0][idx]), "foot_y": round_rows(rep.foot[1][idx]),
            "below": [{"q1_enter": p.q1_enter, "q1_exit": p.q1_exit, "depth": p.depth, "before_strike": p.before_strike}
                      for p in rep.below_ground],
            "singular": list(rep.decoupling_sign_changes), "domain": [_fin(v) for v in rep.domain],
            "in_domain": bool(rep.in_domain), "min_clearance": _fin(rep.min_clearance)}


def _fin(v):
    v = float(v)
    return v if math.isfinite(v) else None
