"""Stored runs of a sweep: the resume key, reading stored summaries safely, the shared table.

The resume key
--------------
A stored run is reused only if its key matches; the key is
:func:`content_hash` of everything that decides the result:

* the run's specification (scenario name or path, dq1, gain, t_max, stop by
  position, omega, zeta);
* the scenario's values (the parsed tables, so an edited file is a new key);
* the robot data: the model's name, coordinates and parameter vector ``p``,
  and the bytes of the shipped parts file (``data/*.toml``);
* the constraint functions as the simulator sees them (indices and packed
  polynomial pieces, :meth:`ConstraintSet.packed`), so a changed preset or
  constraint table is a new key;
* :func:`source_hash`: the package's simulation path, every source and data
  file of underwalk except the command line, the reports, the plots, the web
  tuner and the C export;
* the package version.

Editing any of these makes resumed sweeps recompute the affected runs.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from ..studies.keys import content_hash, scenario_fingerprint, source_hash

__all__ = ["content_hash", "source_hash", "scenario_fingerprint", "read_stored_run", "write_sweep_table",
           "SWEEP_COLUMNS"]

#: columns of ``sweep.csv``
SWEEP_COLUMNS = ["dq1", "gain", "t_max", "status", "t_end", "step_length", "min_clearance", "misalignment_max",
                 "effort", "message", "scenario", "no_strike", "key"]
_IDENTITY = ("scenario", "dq1", "gain", "t_max", "no_strike")


_SUMMARY_FIELDS = {"status": str, "message": str, "t_end": "num", "step_length": "num", "effort": "num",
                   "min_clearance": "num?", "misalignment_max": "num?"}


def _shape_problem(record, key: str) -> str | None:
    """Why ``record`` is not a stored run with this key (None if it is one)."""
    from ..sim.result import STATUSES

    if not isinstance(record, dict):
        return f"holds a {type(record).__name__}, not a table"
    if record.get("key", key) != key:
        return "belongs to another key"
    sm = record.get("summary")
    if not isinstance(sm, dict):
        return "has no summary table"
    for name, kind in _SUMMARY_FIELDS.items():
        v = sm.get(name)
        if kind is str:
            ok = isinstance(v, str)
        else:
            ok = (v is None and kind == "num?") or (isinstance(v, (int, float)) and not isinstance(v, bool)
                                                    and math.isfinite(v))
        if not ok:
            return f"summary.{name} = {v!r} is not a {'text' if kind is str else 'number'}"
    if sm["status"] not in STATUSES:
        return f"summary.status = {sm['status']!r} is not a status"
    return None


def read_stored_run(path: Path, key: str, log=print) -> dict | None:
    """The summary stored at ``path`` for ``key``, or None (missing, damaged or of the wrong shape: reported)."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as exc:
        log(f"  {path}: unreadable stored run ({exc}); recomputing it")
        return None
    try:
        record = json.loads(text)
    except (ValueError, RecursionError):
        log(f"  {path}: not valid JSON (a damaged stored run); recomputing it")
        return None
    problem = _shape_problem(record, key)
    if problem is not None:
        log(f"  {path}: not a stored run of underwalk ({problem}); recomputing it")
        return None
    return record["summary"]


def _cell(v) -> str:
    return "" if v is None else str(v)


def write_sweep_table(out_dir: Path, rows: list[dict], log=print) -> Path:
    """Merge ``rows`` into ``out_dir/sweep.csv`` under an exclusive lock, then replace it atomically.

    The table keeps one row per parameter point (scenario, dq1, gain, t_max,
    no_strike) ever swept into ``out_dir``, the newest result each: two
    sweeps writing into one folder at the same time both keep their rows.
    """
    from ..sim.io import atomic_write, locked

    out_dir = Path(out_dir)
    path = out_dir / "sweep.csv"
    with locked(out_dir / ".sweep.lock", "sweep table"):
        merged: dict = {}
        try:
            old = path.read_text()
        except FileNotFoundError:
            old = ""
        except (OSError, UnicodeDecodeError) as exc:
            log(f"  {path}: unreadable ({exc}); writing a new table")
            old = ""
        if old:
            reader = csv.DictReader(io.StringIO(old))
            if reader.fieldnames != SWEEP_COLUMNS:
                log(f"  {path}: written by another version (columns {reader.fieldnames}); starting a new table")
            else:
                for r in reader:
                    merged[tuple(r.get(c) or "" for c in _IDENTITY)] = r
        for r in rows:
            r = {c: _cell(r.get(c)) for c in SWEEP_COLUMNS}
            merged[tuple(r[c] for c in _IDENTITY)] = r
        buf = io.StringIO()
        w = csv.DictWriter(buf, SWEEP_COLUMNS, lineterminator="\n")
        w.writeheader()
        for r in merged.values():
            w.writerow({c: r.get(c) or "" for c in SWEEP_COLUMNS})
        atomic_write(path, buf.getvalue())
    return path
