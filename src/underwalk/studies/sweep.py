"""The study engine: points of a scenario -> content keys -> the study database -> the missing runs.

:func:`run_study` is what ``underwalk sweep`` runs:

1. every point is applied to the scenario and checked before anything runs
   (:func:`underwalk.studies.batch.prepare_points`);
2. each point gets its content key (:func:`run_key` of its simulator's
   :func:`group_digest` and its start): the package version, the
   source of the simulation path, the robot the point builds (structure and
   parameter vector), the constraint functions as the simulator sees them and
   every scenario value of the point;
3. runs whose key the database holds are reused (nothing recomputed, nothing
   duplicated); the rest run in chunks, locally as one batch per chunk across
   the cores, or on a Dask cluster (:mod:`underwalk.studies.distributed`), and
   each chunk is written to the database in one transaction as soon as it
   ends, so an interrupted study (even ``kill -9``) loses at most the chunks
   in flight.

Scenarios the batch does not run (the embedding, a walk, the sampled-data loop)
go through :meth:`Scenario.run` one at a time, with the same keys and database.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError

__all__ = ["run_study", "plan_study", "run_key", "group_digest", "StudyReport", "DEFAULT_CHUNK", "run_chunk",
           "run_shipped_chunk", "robot_file_of"]

#: runs per chunk: one batch call and one database transaction
DEFAULT_CHUNK = 512


@dataclass
class StudyReport:
    """What a study did: every point's row (in the order of the points) and the counts."""

    rows: list
    keys: list
    computed: int
    reused: int
    wall_time_s: float
    counts: dict = field(default_factory=dict)

    @property
    def runs(self) -> int:
        return len(self.rows)

    @property
    def steps_per_second(self) -> float:
        """Runs per second of wall time, the reused ones included (a fresh study: the simulation rate)."""
        return self.runs / self.wall_time_s if self.wall_time_s > 0 else math.inf


@functools.lru_cache(maxsize=1)
def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("underwalk")
    except PackageNotFoundError:
        return "unknown"


def _group_fingerprint(sim) -> dict:
    """What a prepared simulator decides beyond the scenario's values: the robot and the packed constraints."""
    from .keys import robot_fingerprint

    br, nbr, cf = sim.constraints.packed()
    return {"robot": robot_fingerprint(sim.model), "structure": sim.model.kernel_path.stem,
            "constraints": {"indices": list(sim.constraints.indices), "breaks": np.asarray(br, dtype=float),
                            "pieces": np.asarray(nbr, dtype=np.int64), "coefs": np.asarray(cf, dtype=float)}}


def group_digest(group: str, fingerprint: dict) -> str:
    """What the runs of one simulator share in their keys, hashed once: the package version, the simulation
    source, the simulator's values (``group``) and its fingerprint (robot data, packed constraints)."""
    from .keys import content_hash, source_hash

    return content_hash("underwalk-group-1", _version(), source_hash(), group, fingerprint)


def run_key(digest: str, initial: dict) -> str:
    """The content key of one run: its simulator's :func:`group_digest` and its start.

    (The digest is hashed once per simulator, not once per run: the fingerprint's arrays cost a
    tenth of a millisecond to hash, as much as a whole step of the batch.)
    """
    from .keys import content_hash

    return content_hash("underwalk-run-2", digest, initial)


def _rows_of(result, keys, scenario: str) -> list[dict]:
    rows = []
    for key, row in zip(keys, result.rows()):
        row.update(key=key, scenario=scenario, steps=1)
        rows.append(row)
    return rows


def run_chunk(source: str, data: dict, points: list, keys: list, scenario: str) -> list[dict]:
    """Run one chunk of a study (locally or on a Dask worker) and return its database rows.

    Takes scenario values, not compiled code: a worker rebuilds the scenario and loads (or
    compiles) the simulator from its own code cache.
    """
    from ..scenario import Scenario
    from .batch import prepare_points, run_prepared, supports_batch

    sc = Scenario(data, source)
    if supports_batch(sc):
        return _rows_of(run_prepared(prepare_points(sc, points), scenario), keys, scenario)
    from . import sampling

    rows = []
    for key, p in zip(keys, points):
        values, dq1 = _split(sc, p)
        res = Scenario(sampling.apply(sc.data, values, source, "--set") if values else sc.data, source).run(dq1=dq1)
        sm = res.summary()
        peak_t = list(sm.get("peak_torque", {}).values())
        peak_v = list(sm.get("peak_velocity", {}).values())
        rows.append({"key": key, "scenario": scenario, "status": sm["status"], "message": sm["message"],
                     "success": bool(sm["success"]), "inputs": dict(p), "t_end": sm["t_end"],
                     "step_length": sm["step_length"], "min_clearance": sm["min_clearance"],
                     "misalignment_max": sm["misalignment_max"], "effort": sm["effort"],
                     "peak_torque": max(peak_t) if peak_t else None, "peak_velocity": max(peak_v) if peak_v else None,
                     "nfev": sm.get("integrator", {}).get("nfev"), "steps": 1})
    return rows


def robot_file_of(source: str, data: dict) -> tuple[str, bytes] | None:
    """The scenario's robot file (``[scenario] robot`` naming a parts, link-table or URDF file) as (name, bytes).

    None when the robot is a shipped name or an inline ``[robot]`` table. A relative path is taken
    from the scenario file's folder, as the loader does (the loader has read it already: a file
    that cannot be read here is left to its message).
    """
    from pathlib import Path

    from ..robots.custom import is_path

    spec = data.get("scenario", {}).get("robot")
    if "robot" in data or not isinstance(spec, str) or not is_path(spec):
        return None
    path = Path(spec).expanduser()
    if not path.is_absolute():
        path = (Path(source).parent if Path(source).is_file() else Path.cwd()) / path
    try:
        return path.name, path.read_bytes()
    except OSError:
        return None


def run_shipped_chunk(robot_file: tuple[str, bytes] | None, source: str, data: dict, points: list, keys: list,
                      scenario: str) -> list[dict]:
    """:func:`run_chunk` on a worker that need not share the client's files: the robot file comes as content.

    The content is written once per worker machine under the temporary folder, in a folder
    named by its hash (the file keeps its name, so its suffix still says parts file or URDF),
    and the scenario is pointed at it. Without a robot file this is :func:`run_chunk`.
    """
    import os
    import tempfile
    from pathlib import Path

    from .keys import content_hash

    if robot_file is not None:
        name, content = robot_file
        name = Path(name).name
        if name in ("", ".", ".."):
            raise ConfigError(f"robot file name {robot_file[0]!r}: not a file name")
        folder = Path(tempfile.gettempdir()) / "underwalk-robot-files" / content_hash(content)[:20]
        path = folder / name
        if not (path.is_file() and path.read_bytes() == content):
            folder.mkdir(parents=True, exist_ok=True)
            part = folder / f".{name}.{os.getpid()}.part"
            part.write_bytes(content)
            os.replace(part, path)             # atomic: another process on the worker sees the old or the whole file
        data = {**data, "scenario": {**data["scenario"], "robot": str(path)}}
    return run_chunk(source, data, points, keys, scenario)


def plan_study(sc, points) -> tuple[list, list | None]:
    """The content keys of the points (and their prepared runs where the batch runs them); every value checked."""
    return _keys(sc, points)


def _keys(sc, points) -> tuple[list, list]:
    """(keys, prepared or None) of the points; every value checked."""
    from ..scenario import Scenario
    from .batch import prepare_points, supports_batch
    from .keys import content_hash, scenario_fingerprint

    if supports_batch(sc):
        prepared = prepare_points(sc, points, "--set")
        digests: dict = {}
        keys = []
        for pr in prepared:
            if pr.group not in digests:
                digests[pr.group] = group_digest(pr.group, _group_fingerprint(pr.sim))
            keys.append(run_key(digests[pr.group], pr.data.get("initial", {})))
        return keys, prepared
    from . import sampling

    keys = []
    digests: dict = {}
    for p in points:
        values, dq1 = _split(sc, p)
        data = sampling.apply(sc.data, values, sc.source, "--set") if values else sc.data
        group = content_hash({k: v for k, v in data.items() if k != "initial"})
        if group not in digests:
            digests[group] = group_digest(group, {"scenario": scenario_fingerprint(Scenario(data, sc.source))})
        keys.append(run_key(digests[group], {"initial": data.get("initial", {}), "dq1": dq1}))
    return keys, None


def _split(sc, point: dict):
    """The point's values for :func:`~underwalk.studies.sampling.apply` and its ``dq1`` for ``Scenario.run``
    (the embedding takes its start velocity as an override, not from [initial])."""
    if sc.method == "embedding" and "dq1" in point:
        rest = {k: v for k, v in point.items() if k != "dq1"}
        return rest, float(point["dq1"])
    return point, None


def run_study(sc, points, db, *, fresh: bool = False, chunk: int = DEFAULT_CHUNK, scheduler: str | None = None,
              workers: int | None = None, progress: bool = True, log=print, plan=None) -> StudyReport:
    """Run the points of scenario ``sc`` into study database ``db`` (a :class:`~underwalk.studies.db.StudyDB`).

    Parameters
    ----------
    sc : Scenario
    points : list of dict
        ``{input name: value}`` per run (:func:`underwalk.studies.sampling.points`).
    db : StudyDB
    fresh : bool
        Recompute every run (their rows are replaced).
    chunk : int
        Runs per batch call and per database transaction.
    scheduler, workers
        Run the chunks on a Dask cluster (:func:`underwalk.studies.distributed.run_chunks`).
    progress : bool
        A progress bar on a terminal (:mod:`underwalk.progress`).
    plan : tuple, optional
        :func:`plan_study` of the same points, if already made (the command plans before it opens the database).

    Returns
    -------
    StudyReport
        Every point's row, in the order of ``points``.
    """
    from ..progress import progress as bar_of

    t0 = time.perf_counter()
    if not isinstance(chunk, int) or isinstance(chunk, bool) or chunk < 1:
        raise ConfigError(f"--chunk = {chunk!r}: must be a whole number >= 1")
    keys, prepared = plan if plan is not None else _keys(sc, points)
    have = {} if fresh else db.get(set(keys))
    todo = [i for i, k in enumerate(keys) if k not in have]
    # a key twice in one study (the same values given twice) runs once
    seen: set = set()
    todo = [i for i in todo if not (keys[i] in seen or seen.add(keys[i]))]
    chunks = [todo[a:a + chunk] for a in range(0, len(todo), chunk)]
    name = sc.source              # the rows name the scenario by its file (names can repeat: a copy keeps its name)
    done: dict = {}
    with bar_of(len(todo), f"sweep {sc.name}") if progress else _NoBar() as bar:
        def write(_index, rows):
            db.put(rows)
            for row in rows:
                done[row["key"]] = row
            bar.update(len(rows))

        args = [(sc.source, sc.data, [points[i] for i in c], [keys[i] for i in c], name) for c in chunks]
        if scheduler is not None or workers is not None:
            from .distributed import run_chunks

            # the robot file travels with each chunk: a worker on another machine has not got the client's files
            robot = robot_file_of(sc.source, sc.data)
            run_chunks(run_shipped_chunk, [(robot, *a) for a in args], scheduler=scheduler, workers=workers,
                       on_result=write, keep=False)
        elif prepared is not None:
            from .batch import run_prepared

            for i, c in enumerate(chunks):
                write(i, _rows_of(run_prepared([prepared[j] for j in c], name), [keys[j] for j in c], name))
        else:
            for i, a in enumerate(args):
                write(i, run_chunk(*a))
    if have:
        log(f"  resumed {len(set(keys) & set(have))} of {len(set(keys))} runs from {db.path}")
    rows = []
    for k in keys:
        row = done.get(k) or have.get(k)
        rows.append(row)
    counts: dict = {}
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    return StudyReport(rows=rows, keys=keys, computed=len(done), reused=len(keys) - len(todo) - (len(keys) - len(set(keys))),
                       wall_time_s=time.perf_counter() - t0, counts=counts)


class _NoBar:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def update(self, n: int = 1) -> None:
        pass
