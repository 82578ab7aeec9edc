"""The batch API: many steps of a scenario in one compiled call, across all cores.

::

    from underwalk.studies import run_batch
    res = run_batch("thesis-lagrange4", [{"dq1": d, "gain": g} for d in (1.0, 1.5) for g in (100, 1000)])
    res.status, res.step_length          # NumPy arrays, one entry per run
    res.frame()                          # a pandas DataFrame: inputs, status, metrics

Each point is a ``{path: value}`` table of scenario values (the paths of
``--set``, :mod:`underwalk.studies.sampling`: ``dq1``, ``gain``,
``control.omega``, ``initial.dq[1]``, ``stop.strike_distance``,
``constraints.q2.points[1][1]``, ...). Points that differ only in their
initial state share one prepared simulator; the rest get one each, built once
per distinct set of values.

Why threads and not processes: the runs are independent calls of one compiled
function that holds no Python state and releases the GIL (``nogil``), so one
process with one thread per core (numba's thread count) runs them with no
pickling, no per-process compile or cache load and no copies of the inputs; the
Python around them (applying points, messages) is small. Python threads, not
numba's ``prange``: the parallel loop's lowering compiled the whole phase into
its gufunc a second time (about 8 s of the first batch's compile). A cluster (Dask, :mod:`underwalk.studies.distributed`)
adds processes on other machines, each running this batch on its share.

A batch run is exactly a single run: the same compiled phase, the same stored
points and the same compiled metric functions (:mod:`underwalk.hybrid._metrics`),
so its status, final state and metrics equal :meth:`Scenario.run` bit for bit
(tests/test_batch.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError

__all__ = ["run_batch", "prepare_points", "run_prepared", "Prepared", "BatchResult", "METRICS", "supports_batch"]

#: metric columns of a batch (and of a study database, :mod:`underwalk.studies.db`)
METRICS = ("t_end", "step_length", "min_clearance", "misalignment_max", "effort", "peak_torque", "peak_velocity",
           "nfev")
_SUCCESS = ("foot_strike", "phase_end")


@dataclass
class Prepared:
    """One run ready for the batch: its simulator (shared by runs with the same values but the start),
    start, target and the scenario values it came from."""

    point: dict
    data: dict
    group: str            # content hash of the values that build the simulator (all but [initial])
    sim: object           # underwalk.sim.simulate.Simulator
    x0: np.ndarray
    target: np.ndarray | None
    label: str


@dataclass
class BatchResult:
    """Results of a batch, one entry per run (plain data; :meth:`frame` and :meth:`plot`)."""

    scenario: str
    points: list
    status: np.ndarray            # (R,) str
    message: list
    success: np.ndarray           # (R,) bool
    t_end: np.ndarray
    step_length: np.ndarray
    min_clearance: np.ndarray     # nan: never in mid-swing
    misalignment_max: np.ndarray  # nan: no target
    effort: np.ndarray
    peak_torque: np.ndarray       # (R,) max over the joints [N m]
    peak_velocity: np.ndarray     # (R,) max over the joints [rad/s]
    nfev: np.ndarray
    x_end: np.ndarray             # (R, 2n)
    peak_torques: np.ndarray      # (R, m) per actuated joint
    final_error: np.ndarray       # (R, k)
    coords: list = field(default_factory=list)
    wall_time_s: float = 0.0

    def __len__(self) -> int:
        return len(self.points)

    @property
    def inputs(self) -> list[str]:
        """Names of the inputs, in the order they first appear in the points."""
        names: list[str] = []
        for p in self.points:
            names += [k for k in p if k not in names]
        return names

    def rows(self) -> list[dict]:
        """One dict per run: inputs, status, message, success and the metrics (None for nan)."""
        out = []
        for r, p in enumerate(self.points):
            row = {"inputs": dict(p), "status": str(self.status[r]), "message": self.message[r],
                   "success": bool(self.success[r])}
            for name in METRICS:
                v = getattr(self, name)[r]
                row[name] = int(v) if name == "nfev" else (None if not math.isfinite(v) else float(v))
            out.append(row)
        return out

    def frame(self):
        """A pandas DataFrame: one row per run, the inputs and the metrics as columns."""
        import pandas as pd

        cols: dict = {name: [p.get(name) for p in self.points] for name in self.inputs}
        cols.update(status=list(self.status), success=self.success.copy(), message=list(self.message))
        for name in METRICS:
            cols[name] = getattr(self, name).copy()
        return pd.DataFrame(cols)

    def plot(self, x: str | None = None, y: str | None = None, color: str | None = None):
        """A figure of the batch (:func:`underwalk.studies.plots.plot_study`)."""
        from .plots import plot_study

        return plot_study(self.frame(), {"scenario": self.scenario}, x=x, y=y, color=color)


def supports_batch(sc) -> bool:
    """Whether scenario ``sc`` runs in the batch: a three-constraint step (not the embedding, a passive walker,
    the sampled-data loop or a walk of several steps, which run one at a time)."""
    return sc.method == "three-constraints" and "realloop" not in sc.data


def prepare_points(scenario, points=None, flag: str = "point") -> list[Prepared]:
    """Apply each point to the scenario and prepare its run (every value checked before anything runs).

    Raises
    ------
    ConfigError
        A bad value (the message names the input, its value and the scenario), or a scenario
        the batch does not run (:func:`supports_batch`).
    """
    from ..scenario import Scenario, load_scenario
    from . import sampling
    from .keys import content_hash

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if not supports_batch(sc):
        raise ConfigError(f"{sc.source}: the batch runs three-constraint steps; scenario.method = {sc.method!r}"
                          + (" with [realloop]" if "realloop" in sc.data else "") + " runs one at a time")
    points = [{}] if points is None else [dict(p) for p in points]
    names: list[str] = []
    for p in points:
        names += [k for k in p if k not in names]
    base = sampling.prepare(sc.data, names, sc.source, flag) if names else sc.data
    initial = {n for n in names if sampling.parse_path(sampling.ALIASES.get(n, n), f"{flag} {n}")[0] == "initial"}
    base_id = content_hash({k: v for k, v in base.items() if k != "initial"})
    groups: dict = {}
    models: dict = {}        # robot and constraints, shared by groups that differ in other values (gains, stop, ...)
    out = []
    for p in points:
        # the simulator depends on the values outside [initial] only: one per distinct set of them
        rest = {k: v for k, v in p.items() if k not in initial}
        gid = (base_id, tuple(sorted((k, repr(v)) for k, v in rest.items())))
        if gid not in groups:
            gdata = sampling.apply(base, rest, sc.source, flag) if rest else base
            head = gdata.get("scenario", {})
            rkey = content_hash(head.get("robot"), head.get("coordinates"), gdata.get("robot"))
            ckey = content_hash(rkey, gdata.get("constraints"))
            sci = Scenario(gdata, sc.source, models.get(rkey), models.get(ckey))
            sim, _q0, _dq0, target, _label = sci.step_setup()
            models[rkey], models[ckey] = sci._robot, sci._constraints
            group = content_hash(base_id, {k: v for k, v in gdata.items() if k != "initial"})
            groups[gid] = (sci, sim, None if target is None else np.asarray(target, dtype=float), group)
        sci, sim, target, group = groups[gid]
        data = _with_initial(sci.data, {k: v for k, v in p.items() if k in initial}, sc.source, flag) \
            if len(rest) < len(p) else sci.data
        sci_p = sci if data is sci.data else Scenario(data, sc.source, sci._robot, sci._constraints)
        q0, dq0 = sci_p.initial_state(sim.constraints, sim.stop.max_velocity)
        label = " ".join(f"{k}={v:g}" if isinstance(v, (int, float)) else f"{k}={v}" for k, v in p.items())
        out.append(Prepared(p, data, group, sim, np.concatenate([q0, dq0]), target, label or sc.name))
    return out


def _with_initial(data: dict, values: dict, source: str, flag: str) -> dict:
    """``data`` with entries of its [initial] vectors set (``initial.dq[i]``, ``dq1``), checked by the scenario's
    own rule for that vector; anything else through :func:`underwalk.studies.sampling.apply`.

    The start is what changes from run to run in most studies; this costs a few microseconds where a full
    ``apply`` (deep copy and the whole scenario's check) costs a hundred.
    """
    from ..scenario import _SCHEMA
    from . import sampling

    ini = data.get("initial")
    if not isinstance(ini, dict):
        return sampling.apply(data, values, source, flag)
    new_ini = dict(ini)
    for name, v in values.items():
        tokens = sampling.parse_path(sampling.ALIASES.get(name, name), f"{flag} {name}")
        if not (len(tokens) == 3 and tokens[1] in ("q", "dq") and isinstance(tokens[2], int)
                and isinstance(new_ini.get(tokens[1]), list) and tokens[2] < len(new_ini[tokens[1]])
                and isinstance(v, (int, float)) and not isinstance(v, bool)):
            return sampling.apply(data, values, source, flag)
        vec = list(new_ini[tokens[1]])
        vec[tokens[2]] = float(v)
        try:
            _SCHEMA["initial"][tokens[1]](f"initial.{tokens[1]}", vec)
        except Exception:
            return sampling.apply(data, values, source, flag)       # its message names the flag and value
        new_ini[tokens[1]] = vec
    out = dict(data)
    out["initial"] = new_ini
    return out


def run_prepared(prepared: list[Prepared], scenario: str = "") -> BatchResult:
    """Run prepared points in as few compiled calls as their simulators allow (one per kind of phase)."""
    import time

    from ..hybrid.phase import batch_signature, run_phase_batch
    from ..sim.simulate import _message

    t0 = time.perf_counter()
    R = len(prepared)
    if R == 0:
        raise ConfigError(f"{scenario or 'batch'}: no points to run")
    n = prepared[0].sim.model.n
    kinds: dict = {}
    sigs: dict = {}           # runs share simulators: one signature per phase (10 us each)
    for r, pr in enumerate(prepared):
        ph = pr.sim.phase
        sig = sigs.get(id(ph))
        if sig is None:
            sig = sigs[id(ph)] = batch_signature(ph)
        kinds.setdefault(sig, []).append(r)
    status = np.empty(R, dtype=object)
    message = [""] * R
    cols = {name: np.empty(R) for name in ("t_end", "step_length", "min_clearance", "misalignment_max", "effort",
                                          "peak_torque", "peak_velocity")}
    nfev = np.empty(R, dtype=np.int64)
    x_end = np.empty((R, 2 * n))
    m = prepared[0].sim.phase.act.size
    k = len(prepared[0].sim.constraints.indices)
    peak_torques = np.full((R, m), np.nan)
    final_error = np.full((R, k), np.nan)
    for idx in kinds.values():
        sims = [prepared[r].sim for r in idx]
        tgt = np.array([np.full(n, np.nan) if prepared[r].target is None else prepared[r].target for r in idx])
        b = run_phase_batch([s.phase for s in sims], np.array([prepared[r].x0 for r in idx]),
                            np.array([s.t_max for s in sims]),
                            strike_distance=np.array([s.stop.strike_distance for s in sims]), target=tgt)
        for j, r in enumerate(idx):
            s = sims[j]
            st = b.status[j]
            status[r] = st
            stats = {"accepted": int(b.accepted[j])}
            if b.code[j] == 9:
                stats["non_finite"] = True
            if b.code[j] == 8:
                stats["step_limit"] = True
            message[r] = _message(st, float(b.t_end[j]), s.stop, b.x_end[j], n, stats, s.t_max, b.last_event[j],
                                  s.gains)
        ii = np.array(idx)
        cols["t_end"][ii] = b.t_end
        cols["step_length"][ii] = b.step_length
        cols["min_clearance"][ii] = b.min_clearance
        cols["misalignment_max"][ii] = b.misalignment_max
        cols["effort"][ii] = b.effort
        cols["peak_torque"][ii] = b.peak_torque.max(axis=1) if m else 0.0
        cols["peak_velocity"][ii] = b.peak_velocity.max(axis=1)
        nfev[ii] = b.nfev
        x_end[ii] = b.x_end
        peak_torques[ii] = b.peak_torque
        if b.final_output.shape[1] == k:
            final_error[ii] = b.final_output
    st_arr = status.astype(str)
    return BatchResult(scenario=scenario, points=[pr.point for pr in prepared], status=st_arr, message=message,
                       success=np.isin(st_arr, _SUCCESS), nfev=nfev, x_end=x_end, peak_torques=peak_torques,
                       final_error=final_error, coords=list(prepared[0].sim.model.coords.names),
                       wall_time_s=time.perf_counter() - t0, **cols)


def run_batch(scenario: str | Path, points=None) -> BatchResult:
    """Run ``points`` of ``scenario`` (a name, a file or a :class:`~underwalk.scenario.Scenario`) as a batch.

    Parameters
    ----------
    scenario : str, path or Scenario
    points : list of dict, optional
        ``{path: value}`` per run (default: one run of the scenario as it is).

    Returns
    -------
    BatchResult
        Status, message and metrics per run, in the order of ``points``.
    """
    from ..scenario import Scenario, load_scenario

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    return run_prepared(prepare_points(sc, points), sc.name)
