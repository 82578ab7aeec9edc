"""The study database: one SQLite file per study, one row per run, keyed by a content hash.

A study (a sweep, a Monte Carlo robustness study, a gait library) writes its runs
here; a rerun looks its keys up and computes only the missing ones. The file is
an ordinary SQLite database (``sqlite3 study.sqlite``, pandas, DuckDB read it)
in WAL mode, so readers never block the writer and several processes can write
one study at once (each waits up to :data:`BUSY_TIMEOUT_S` for the others).

Schema version 1::

    meta (name TEXT PRIMARY KEY, value TEXT NOT NULL)      -- values are JSON text
        schema: 1; underwalk: the version that created the file; created: unix time;
        anything the study adds (scenario, inputs, ...) with set_meta
    runs (key TEXT PRIMARY KEY, scenario, status, message, success,
          t_end, step_length, min_clearance, misalignment_max, effort,
          peak_torque, peak_velocity, nfev, steps,          -- NULL where not applicable
          trajectory,                                       -- npz path relative to the file's folder, or NULL
          inputs,                                           -- JSON {name: value} of the run's swept inputs
          written,                                          -- unix time
          "<input name>" ...)                               -- one column per swept input, added when it
                                                            -- first appears (REAL for numbers, else TEXT)

Crash safety: every :meth:`StudyDB.put` is one transaction (``BEGIN IMMEDIATE``
... ``COMMIT``) of ``INSERT OR REPLACE`` by key, so a process killed at any
moment leaves each batch either complete or absent, and writing a key twice
keeps one row (the newer). With ``synchronous = NORMAL`` in WAL mode a commit
survives a crash of the process; a power cut can lose the last commits (never
corrupt the file), which a rerun recomputes.

Filters (:meth:`StudyDB.rows` ``where=``) are parsed, never pasted into SQL:
``NAME OP VALUE`` with ``OP`` one of ``= == != < <= > >=``, ``NAME`` a column
of the table (checked), ``VALUE`` a number, a text, ``null``, or a comma list
(``status=foot_strike,phase_end``: any of them). Values are bound as SQL
parameters. Numbers compare with a tolerance of ``1e-9 |v| + 1e-12`` (see
:data:`REL_TOL`), so ``dq1=0.3`` finds the grid value 0.30000000000000004 and
any value as ``underwalk runs`` prints it (10 significant digits).
"""

from __future__ import annotations

import contextlib
import functools
import io
import json
import math
import os
import re
import sqlite3
import tempfile
import threading
import time
from collections.abc import Iterable
from numbers import Integral, Real
from pathlib import Path

import numpy as np

from ..errors import ConfigError, ParameterError

__all__ = ["StudyDB", "METRICS", "SCHEMA_VERSION", "FIXED_COLUMNS", "SUCCESS_STATUSES", "parse_filter",
           "BUSY_TIMEOUT_S", "REL_TOL", "ABS_TOL", "Where"]

#: the schema this module reads and writes (``meta.schema``)
SCHEMA_VERSION = 2
#: what each schema added: 2, the column ``code`` (:func:`underwalk.studies.keys.code_id` of the code that
#: computed the run; a version-1 database gets it, empty for its old runs, when first opened)
_MIGRATIONS = {1: ("ALTER TABLE runs ADD COLUMN code TEXT",)}

#: metric columns of ``runs`` (REAL, ``nfev`` and ``steps`` INTEGER), NULL where not applicable
METRICS = ("t_end", "step_length", "min_clearance", "misalignment_max", "effort", "peak_torque", "peak_velocity",
           "nfev", "steps")
_INTEGER_METRICS = ("nfev", "steps")

#: statuses that count as a successful run (``success = 1``) when a row does not say
SUCCESS_STATUSES = ("foot_strike", "phase_end", "completed", "optimal", "feasible")

#: the fixed columns of ``runs`` with their SQL types, in table order
_FIXED = (("key", "TEXT PRIMARY KEY"), ("scenario", "TEXT NOT NULL"), ("status", "TEXT NOT NULL"),
          ("message", "TEXT NOT NULL"), ("success", "INTEGER NOT NULL"),
          *((m, "INTEGER" if m in _INTEGER_METRICS else "REAL") for m in METRICS),
          ("trajectory", "TEXT"), ("inputs", "TEXT NOT NULL"), ("written", "REAL NOT NULL"),
          # the run's whole summary as JSON (events, per-joint peaks, ...) for the commands that report more than
          # the metrics (reproduce); NULL where not kept
          ("summary", "TEXT"),
          # the code that computed the run (package version and simulation source: keys.code_id); NULL if unknown
          ("code", "TEXT"))
FIXED_COLUMNS = tuple(name for name, _ in _FIXED)
_TEXT_FIXED = ("key", "scenario", "status", "message", "trajectory", "code")
#: row keys :meth:`StudyDB.put` accepts (``written`` too, so that a row of :meth:`StudyDB.get` can be put back;
#: put sets it to the time of writing)
_ROW_KEYS = frozenset(("key", "scenario", "status", "message", "success", "inputs", "trajectory", "written", "summary",
                       "code", *METRICS))
#: names SQLite gives the row id (an input column of that name would hide it)
_RESERVED = frozenset(("rowid", "oid", "_rowid_"))

#: how long a writer waits for another process's transaction before giving up [s]; a put of a few hundred
#: rows takes milliseconds, so 60 s means a writer that is stuck, not one that is busy
BUSY_TIMEOUT_S = 60.0
#: tolerance of numeric filters: |column - value| <= REL_TOL |value| + ABS_TOL counts as equal. 1e-9 is
#: above the round-off of grid values built as lo + i step (~1e-15 relative) and of values printed with
#: 10 significant digits (<= 5e-10 relative), and far below any spacing a study uses; ABS_TOL covers
#: values that should be 0 but come out as 1e-17 from round-off.
REL_TOL, ABS_TOL = 1e-9, 1e-12

_SQLITE_HEADER = b"SQLite format 3\x00"
_BAD_NAME = re.compile(r'["\x00-\x1f\x7f=<>!]')
_MAX_NAME = 200
_KEY_FILE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,199}$")
_EXPR = re.compile(r"^\s*(?P<name>[^=<>!]+?)\s*(?P<op>==|!=|<=|>=|=|<|>)\s*(?P<value>.*?)\s*$", re.S)
_OPS = ("=", "==", "!=", "<", "<=", ">", ">=")

#: a filter: a condition text ``NAME OP VALUE``, a dict ``{column: value or values}``, or a list of them (AND)
Where = str | dict | list | tuple | None


def _locked(method):
    """Run a method holding the database's lock: one connection, used by one thread at a time (a transaction
    of one thread is never interleaved with another thread's statements)."""
    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with self._lock:
            return method(self, *args, **kwargs)
    return wrapper


def _rollback(conn: sqlite3.Connection) -> None:
    """Undo the open transaction, if any; a failing rollback must not hide the error that led to it."""
    with contextlib.suppress(sqlite3.Error):
        if conn.in_transaction:
            conn.execute("ROLLBACK")


def _q(name: str) -> str:
    """A quoted SQL identifier (names are validated to hold no quote; doubling is the belt to those braces)."""
    return '"' + name.replace('"', '""') + '"'


def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:60] + f"... ({len(text)} characters)"


def _path_text(path) -> str:
    """A path for a message: long ones shortened, control characters escaped (one line)."""
    text = str(path)
    text = re.sub(r"[\x00-\x1f\x7f]", lambda m: repr(m.group())[1:-1], text)
    return text if len(text) <= 160 else text[:100] + f"... ({len(text)} characters)"


def _plain(value):
    """numpy scalars and arrays as Python values (for JSON and SQLite)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


def _is_number(value) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool)


def _is_missing(v) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


def _csv_column(values: list, force_float: bool = False) -> list:
    """One column's CSV fields, as pandas writes the column it infers from these values (see
    :meth:`StudyDB._write_csv`)."""
    def as_float(v):
        if _is_missing(v):
            return ""
        try:
            return repr(float(v))
        except (TypeError, ValueError, OverflowError):
            return ""                                    # pd.to_numeric(errors="coerce"): not a number

    if force_float:
        return [as_float(v) for v in values]
    if values and all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return [str(v) for v in values]
    if all(_is_missing(v) or (isinstance(v, (int, float)) and not isinstance(v, bool)) for v in values) \
            and not all(v is None for v in values):
        return [as_float(v) for v in values]
    return ["" if _is_missing(v) else v for v in values]


def _column_value(value):
    """An input value as stored in its column: numbers (and bools) as float, text as is, anything else JSON."""
    if isinstance(value, bool):
        return float(value)
    if _is_number(value):
        return float(value)
    if value is None or isinstance(value, str):
        return value
    return json.dumps(value)


def _status_names() -> dict:
    from ..hybrid.status import DESIGN_STATUSES, STATUSES, WALK_STATUSES

    return {**STATUSES, **WALK_STATUSES, **DESIGN_STATUSES}


def parse_filter(expr: Where, columns: dict[str, str], source: str = "where") -> list[tuple[str, str, list]]:
    """Parse filter conditions into ``(column, op, values)`` triples, checked against ``columns``.

    Parameters
    ----------
    expr : None, str, dict or list of them
        ``"status=foot_strike"``, ``"dq1>=1.0"``, ``"gain!=100"``, ``"status=scuff,fall"`` (any of),
        ``"min_clearance=null"``; a dict ``{column: value or list of values}`` means equality; a list
        means all of its conditions (AND).
    columns : dict
        Column name -> ``"REAL"``, ``"INTEGER"`` or ``"TEXT"`` (:meth:`StudyDB.columns`).
    source : str
        Where the filter came from, for messages (``--where``).

    Returns
    -------
    list of (str, str, list)
        Column, operator (``= != < <= > >=``) and values (floats, strings or ``None`` for null).

    Raises
    ------
    ConfigError
        One message naming the condition: not ``NAME OP VALUE``, an unknown column, an operator the
        column's type does not have, a value that is not a number for a number column, an unknown status.
    """
    if expr is None:
        return []
    items = list(expr) if isinstance(expr, (list, tuple)) else [expr]
    out = []
    for item in items:
        if isinstance(item, dict):
            for name, value in item.items():
                values = list(value) if isinstance(value, (list, tuple, set)) else [value]
                shown = f"{source} {{{name!r}: {_show(value)}}}"
                out.append(_condition(str(name), "=", values, columns, shown, parsed=False))
        elif isinstance(item, str):
            m = _EXPR.match(item)
            shown = f"{source} {_show(item)}"
            if m is None or not m.group("value"):
                raise ConfigError(f"{shown}: expected NAME OP VALUE with OP one of {' '.join(_OPS)}"
                                  " (e.g. status=foot_strike, dq1>=1.0, gain!=100)")
            values = [v.strip() for v in m.group("value").split(",")]
            out.append(_condition(m.group("name"), m.group("op"), values, columns, shown, parsed=True))
        else:
            raise ConfigError(f"{source} = {_show(item)}: a condition is a text NAME OP VALUE or a dict"
                              " {column: value}")
    return out


def _condition(name: str, op: str, values: list, columns: dict, shown: str, parsed: bool):
    if op == "==":
        op = "="
    if name not in columns or name == "inputs":
        cols = [c for c in columns if c != "inputs"]
        listed = ", ".join(cols) if len(cols) <= 40 else ", ".join(cols[:40]) + ", ..."
        raise ConfigError(f"{shown}: unknown column {_show(name)} (columns: {listed})")
    kind = columns[name]
    if len(values) > 1000:
        raise ConfigError(f"{shown}: {len(values)} values; at most 1000 in one condition")
    if any(v == "" for v in values):
        raise ConfigError(f"{shown}: an empty value (give a number, a text, or null)")
    out = []
    for v in values:
        if v is None or (parsed and v.lower() in ("null", "none")):
            if op not in ("=", "!="):
                raise ConfigError(f"{shown}: null compares only with = or !=")
            out.append(None)
        elif kind == "TEXT":
            if op not in ("=", "!="):
                raise ConfigError(f"{shown}: {name} is a text column: use = or != (not {op})")
            out.append(str(v))
        else:
            out.append(_number(v, name, shown, parsed))
    if None in out and len(out) > 1:
        raise ConfigError(f"{shown}: null cannot be one of a list of values")
    if op not in ("=", "!=") and len(out) > 1:
        raise ConfigError(f"{shown}: a list of values needs = or != (not {op})")
    if name == "status":
        known = _status_names()
        for v in out:
            if v is not None and v not in known:
                raise ConfigError(f"{shown}: unknown status {_show(v)} (statuses: {', '.join(known)})")
    return name, op, out


def _number(v, name: str, shown: str, parsed: bool) -> float:
    if isinstance(v, str):
        text = v.strip().lower()
        if name == "success" and text in ("true", "false"):
            return float(text == "true")
        try:
            f = float(text)
        except ValueError:
            raise ConfigError(f"{shown}: {_show(v)} is not a number ({name} is a number column)") from None
    elif _is_number(v) or isinstance(v, bool):
        f = float(v)
    else:
        raise ConfigError(f"{shown}: {_show(v)} is not a number ({name} is a number column)")
    if math.isnan(f):
        raise ConfigError(f"{shown}: nan compares with nothing (a missing value is null)")
    return f


def _sql_condition(name: str, op: str, values: list, kind: str) -> tuple[str, list]:
    """SQL text with ``?`` placeholders and its parameters for one parsed condition."""
    c = _q(name)
    if values == [None]:
        return (f"{c} IS NULL" if op == "=" else f"{c} IS NOT NULL"), []
    if kind == "TEXT":
        marks = ", ".join("?" * len(values))
        return (f"{c} IN ({marks})" if op == "=" else f"({c} IS NULL OR {c} NOT IN ({marks}))"), list(values)

    def tol(v):
        return REL_TOL * abs(v) + ABS_TOL if math.isfinite(v) else 0.0

    if op in ("=", "!="):
        parts, params = [], []
        for v in values:
            parts.append(f"{c} BETWEEN ? AND ?")
            params += [v - tol(v), v + tol(v)]
        equal = "(" + " OR ".join(parts) + ")"
        return (equal if op == "=" else f"({c} IS NULL OR NOT {equal})"), params
    v = values[0]
    bound = {"<": v - tol(v), "<=": v + tol(v), ">": v + tol(v), ">=": v - tol(v)}[op]
    # SQLite orders any text above every number: a text stored in a number column is never "> 5"
    return f"({c} {op} ? AND typeof({c}) IN ('integer', 'real'))", [bound]


class StudyDB:
    """The results database of one study (an SQLite file, schema version 1).

    Parameters
    ----------
    path : str or Path
        The database file. Created (with its folder) if missing and ``create`` is true.
    create : bool
        Create the file if it does not exist; with ``False`` a missing file is an error.
    source : str
        Where ``path`` came from (``--db``), for messages: ``--db study.sqlite: not an underwalk study
        database (...)``; ``""`` names the path alone.

    Raises
    ------
    ConfigError
        The file is missing (``create=False``), a directory, not SQLite, an SQLite database of another
        program, of another schema version, or cannot be opened or created.

    Examples
    --------
    >>> with StudyDB("out/study.sqlite") as db:                       # doctest: +SKIP
    ...     done = db.keys()
    ...     db.put([{"key": k, "scenario": "thesis-lagrange4", "status": "foot_strike", "message": "...",
    ...              "inputs": {"dq1": 1.5, "gain": 100}, "t_end": 0.41, "step_length": 0.32}])
    ...     frame = db.dataframe(where=["status=foot_strike", "dq1>=1.0"])
    """

    def __init__(self, path: str | os.PathLike, *, create: bool = True, source: str = "--db"):
        self.path = Path(path)
        self.source = source
        self._label = f"{source} {_path_text(path)}" if source else _path_text(path)
        self._conn: sqlite3.Connection | None = None
        self._lock = threading.RLock()
        try:
            self._check_file(create)
        except (OSError, ValueError) as exc:       # a name too long, a NUL byte, ...
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(f"{self._label}: not a usable path ({getattr(exc, 'strerror', None) or exc})") from None
        try:
            self._conn = sqlite3.connect(str(self.path), timeout=BUSY_TIMEOUT_S, isolation_level=None,
                                         check_same_thread=False)       # any thread, one at a time (_locked)
        except sqlite3.Error as exc:
            raise ConfigError(f"{self._label}: cannot open the database ({exc})") from None
        try:
            self._open(create)
        except BaseException:
            self._conn.close()
            self._conn = None
            raise

    # -- opening -------------------------------------------------------------------------------------

    def _check_file(self, create: bool) -> None:
        p = self.path
        if str(p) == "" or "\x00" in str(p):
            raise ConfigError(f"{self._label}: not a usable path")
        if p.is_dir():
            raise ConfigError(f"{self._label}: is a directory, not a study database file")
        if p.exists():
            try:
                with open(p, "rb") as f:
                    head = f.read(len(_SQLITE_HEADER))
            except OSError as exc:
                raise ConfigError(f"{self._label}: cannot read the file ({exc.strerror or exc})") from None
            if head and head != _SQLITE_HEADER:
                raise ConfigError(f"{self._label}: not an underwalk study database (not an SQLite file)")
            return
        if not create:
            raise ConfigError(f"{self._label}: no such file")
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"{self._label}: cannot create its folder {p.parent} ({exc.strerror or exc})") from None

    def _open(self, create: bool) -> None:
        conn = self._conn
        try:
            conn.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
            conn.execute("BEGIN IMMEDIATE" if create else "BEGIN")
            try:
                tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
                if {"meta", "runs"} <= tables:
                    pass
                elif tables:
                    shown = ", ".join(sorted(tables)[:8])
                    raise ConfigError(f"{self._label}: not an underwalk study database (an SQLite database with"
                                      f" the tables {shown}, no meta and runs tables)")
                elif not create:
                    raise ConfigError(f"{self._label}: not an underwalk study database (an empty file)")
                else:
                    self._create_schema()
                conn.execute("COMMIT")
            except BaseException:
                _rollback(conn)
                raise
            schema = self._meta_value("schema")
            if schema in _MIGRATIONS:
                schema = self._migrate(schema)
            if schema != SCHEMA_VERSION:
                made = self._meta_value("underwalk")
                if schema is None:
                    raise ConfigError(f"{self._label}: not an underwalk study database (its meta table has no"
                                      " schema version)")
                raise ConfigError(f"{self._label}: a study database of schema version {_show(schema)} (written by"
                                  f" underwalk {made}); this underwalk reads version {SCHEMA_VERSION}: open it"
                                  " with the version that wrote it, or start a new study")
            mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
            self.journal_mode = str(mode).lower()      # "wal", or what the file system allows (network disks)
            conn.execute("PRAGMA synchronous = NORMAL")
        except sqlite3.DatabaseError as exc:
            raise ConfigError(self._sqlite_message(exc, "open")) from None

    def _migrate(self, schema: int) -> int:
        """Bring a database of an older schema to this one (each step one transaction); returns the schema."""
        conn = self._conn
        while schema in _MIGRATIONS:
            conn.execute("BEGIN IMMEDIATE")
            try:
                if self._meta_value("schema") == schema:      # not migrated meanwhile by another process
                    for statement in _MIGRATIONS[schema]:
                        conn.execute(statement)
                    conn.execute("UPDATE meta SET value = ? WHERE name = 'schema'", (json.dumps(schema + 1),))
                conn.execute("COMMIT")
            except BaseException:
                _rollback(conn)
                raise
            schema = self._meta_value("schema")
        return schema

    def _create_schema(self) -> None:
        from .. import __version__

        cols = ", ".join(f"{_q(n)} {t}" for n, t in _FIXED)
        self._conn.execute("CREATE TABLE meta (name TEXT PRIMARY KEY, value TEXT NOT NULL)")
        self._conn.execute(f"CREATE TABLE runs ({cols})")
        self._conn.executemany("INSERT INTO meta (name, value) VALUES (?, ?)",
                               [("schema", json.dumps(SCHEMA_VERSION)), ("underwalk", json.dumps(__version__)),
                                ("created", json.dumps(time.time()))])

    def _meta_value(self, name: str):
        row = self._conn.execute("SELECT value FROM meta WHERE name = ?", (name,)).fetchone()
        if row is None:
            return None
        try:
            return json.loads(row[0])
        except (TypeError, ValueError):
            return row[0]

    def _sqlite_message(self, exc: sqlite3.Error, doing: str) -> str:
        text = str(exc)
        if "locked" in text or "busy" in text:
            return (f"{self._label}: the database is locked by another writer ({doing}; a writer waits up to"
                    f" {BUSY_TIMEOUT_S:g} s for the others): is a process stuck holding it?")
        if "not a database" in text or "malformed" in text:
            return f"{self._label}: not an underwalk study database (SQLite: {text})"
        return f"{self._label}: cannot {doing} ({text})"

    @contextlib.contextmanager
    def _errors(self, doing: str):
        try:
            yield
        except sqlite3.Error as exc:
            raise ConfigError(self._sqlite_message(exc, doing)) from None

    # -- life cycle ----------------------------------------------------------------------------------

    @_locked
    def close(self) -> None:
        """Close the connection (the last connection also folds the WAL file into the database)."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def __enter__(self) -> StudyDB:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @_locked
    def __len__(self) -> int:
        with self._errors("count the runs"):
            return int(self._db.execute("SELECT COUNT(*) FROM runs").fetchone()[0])

    def __repr__(self) -> str:
        return f"StudyDB({str(self.path)!r})"

    @property
    def _db(self) -> sqlite3.Connection:
        if self._conn is None:
            raise ConfigError(f"{self._label}: the study database is closed")
        return self._conn

    # -- columns -------------------------------------------------------------------------------------

    @_locked
    def columns(self) -> dict[str, str]:
        """Column name -> ``"TEXT"``, ``"REAL"`` or ``"INTEGER"``, in table order (fixed columns, then inputs)."""
        with self._errors("read the columns"):
            info = self._db.execute("PRAGMA table_info(runs)").fetchall()
        return {r[1]: (str(r[2]).split()[0].upper() if r[2] else "TEXT") for r in info}

    def inputs(self) -> list[str]:
        """Names of the input columns, in the order they first appeared."""
        return [c for c in self.columns() if c not in FIXED_COLUMNS]

    def _check_input_name(self, name, existing: dict[str, str]) -> str:
        where = f"input name {_show(name)}"
        if not isinstance(name, str) or not name.strip():
            raise ConfigError(f"{where}: an input name is a non-empty text (a scenario path such as dq1 or"
                              " robot.links[0].mass)")
        if _BAD_NAME.search(name) or name != name.strip():
            raise ConfigError(f"{where}: an input name (a column of {self.path.name}) may not contain quotes,"
                              " control characters, = < > ! or surrounding spaces")
        if len(name) > _MAX_NAME:
            raise ConfigError(f"{where}: longer than {_MAX_NAME} characters")
        low = name.lower()
        if low in FIXED_COLUMNS or low in _RESERVED:
            raise ConfigError(f"{where}: is the name of a fixed column of the runs table ({', '.join(FIXED_COLUMNS)})")
        for col in existing:
            if col.lower() == low and col != name:
                raise ConfigError(f"{where}: differs from the input column {col!r} only in case (SQLite column"
                                  " names ignore case)")
        return name

    # -- writing -------------------------------------------------------------------------------------

    def _row_values(self, row: dict, names: list[str]) -> tuple[list, dict]:
        if not isinstance(row, dict):
            raise ParameterError(f"StudyDB.put: a row is a dict, not {type(row).__name__}")
        key = row.get("key")
        if not isinstance(key, str) or not key:
            raise ParameterError(f"StudyDB.put: row key = {_show(key)}: must be a non-empty text")
        where = f"StudyDB.put: row {key[:20]}"
        unknown = set(row) - _ROW_KEYS
        if unknown:
            raise ParameterError(f"{where}: unknown fields {sorted(unknown)} (a row has {', '.join(sorted(_ROW_KEYS))})")
        status = row.get("status")
        if status not in _status_names():
            raise ParameterError(f"{where}: status = {_show(status)}: not a status of underwalk.hybrid.status")
        scenario = row.get("scenario")
        if not isinstance(scenario, str) or not scenario:
            raise ParameterError(f"{where}: scenario = {_show(scenario)}: must be a non-empty text")
        message = row.get("message", "")
        if not isinstance(message, str):
            raise ParameterError(f"{where}: message = {_show(message)}: must be a text")
        success = row.get("success", status in SUCCESS_STATUSES)
        if not isinstance(success, (bool, np.bool_, Integral)) or int(success) not in (0, 1):
            raise ParameterError(f"{where}: success = {_show(success)}: must be true or false")
        metrics = []
        for m in METRICS:
            v = _plain(row.get(m))
            if v is None:
                metrics.append(None)
                continue
            if not _is_number(v):
                raise ParameterError(f"{where}: {m} = {_show(v)}: must be a number or None")
            if m in _INTEGER_METRICS:
                if not (math.isfinite(v) and float(v) == int(v)):
                    raise ParameterError(f"{where}: {m} = {_show(v)}: must be a whole number")
                metrics.append(int(v))
            else:
                metrics.append(None if math.isnan(v) else float(v))
        traj = row.get("trajectory")
        if traj is not None and not isinstance(traj, (str, os.PathLike)):
            raise ParameterError(f"{where}: trajectory = {_show(traj)}: must be a path relative to the database")
        inputs = _plain(row.get("inputs") or {})
        if not isinstance(inputs, dict):
            raise ParameterError(f"{where}: inputs = {_show(inputs)}: must be a dict {{name: value}}")
        try:
            inputs_json = json.dumps(inputs)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"{where}: inputs = {_show(inputs)}: not JSON data ({exc})") from None
        summary = row.get("summary")
        if summary is not None:
            try:
                summary = json.dumps(_plain(summary), allow_nan=False)
            except (TypeError, ValueError) as exc:
                raise ParameterError(f"{where}: summary: not JSON data ({exc})") from None
        code = row.get("code", self._code)
        if code is not None and not isinstance(code, str):
            raise ParameterError(f"{where}: code = {_show(code)}: must be a text (keys.code_id) or None")
        values = [key, scenario, status, message, int(success), *metrics,
                  None if traj is None else Path(traj).as_posix(), inputs_json, time.time(), summary, code]
        return values + [_column_value(inputs.get(n)) for n in names], inputs

    @_locked
    def put(self, rows: Iterable[dict]) -> int:
        """Write runs in one transaction (``INSERT OR REPLACE`` by key): all of them or, if killed, none.

        Parameters
        ----------
        rows : list of dict
            Each ``{"key", "scenario", "status", "message", "success", "inputs": {name: value},
            <metrics>..., "trajectory"}``; ``message`` defaults to ``""``, ``success`` to the status being
            one of :data:`SUCCESS_STATUSES`, metrics and ``trajectory`` to NULL; ``written`` is set to
            the time of writing (a row from :meth:`get` can be changed and put back). An input name seen
            for the first time becomes a new column (REAL if its value is a number or bool, else TEXT).

        Returns
        -------
        int
            The number of distinct keys written (a key already stored is replaced, not duplicated).

        Raises
        ------
        ParameterError
            A row with a missing or malformed field (the message names the row's key and the field).
        ConfigError
            An input name that cannot be a column; the database stayed locked or cannot be written.
        """
        rows = list(rows)
        if not rows:
            return 0
        from .keys import code_id

        self._code = code_id()                       # rows put by this process were computed by this code
        names: list[str] = []
        first: dict = {}
        for row in rows:
            for n, v in (_plain(row.get("inputs") or {}) if isinstance(row, dict) else {}).items():
                if n not in first:
                    first[n] = v
                    names.append(n)
        conn = self._db
        before = self.columns()
        for n in names:                                   # checked before taking the write lock, and again in it
            self._check_input_name(n, before)
        values = [self._row_values(r, names)[0] for r in rows]
        with self._errors("write runs"):
            conn.execute("BEGIN IMMEDIATE")
            try:
                existing = self.columns()                 # another process may have added columns meanwhile
                for n in names:
                    self._check_input_name(n, existing)
                for n in names:
                    if n not in existing:
                        v = first[n]
                        kind = "REAL" if (_is_number(v) or isinstance(v, bool)) else "TEXT"
                        conn.execute(f"ALTER TABLE runs ADD COLUMN {_q(n)} {kind}")
                cols = ", ".join(_q(c) for c in (*FIXED_COLUMNS, *names))
                marks = ", ".join("?" * (len(FIXED_COLUMNS) + len(names)))
                conn.executemany(f"INSERT OR REPLACE INTO runs ({cols}) VALUES ({marks})", values)
                conn.execute("COMMIT")
            except BaseException:
                _rollback(conn)
                raise
        return len({r["key"] for r in rows})

    @_locked
    def code_counts(self) -> dict:
        """How many runs each code computed: ``{code id or None (not recorded): count}``."""
        with self._errors("count runs"):
            return {c: int(n) for c, n in self._db.execute("SELECT code, COUNT(*) FROM runs GROUP BY code")}

    @_locked
    def delete(self, keys: Iterable[str]) -> int:
        """Remove the runs of ``keys`` (one transaction); returns how many were there."""
        keys = list(keys)
        conn = self._db
        n = 0
        with self._errors("delete runs"):
            conn.execute("BEGIN IMMEDIATE")
            try:
                for i in range(0, len(keys), 500):
                    chunk = keys[i:i + 500]
                    n += conn.execute(f"DELETE FROM runs WHERE key IN ({', '.join('?' * len(chunk))})", chunk).rowcount
                conn.execute("COMMIT")
            except BaseException:
                _rollback(conn)
                raise
        return n

    # -- reading -------------------------------------------------------------------------------------

    @_locked
    def keys(self) -> set[str]:
        """Every stored key."""
        with self._errors("read the keys"):
            return {r[0] for r in self._db.execute("SELECT key FROM runs")}

    def _to_dict(self, cols: list[str], r: tuple) -> dict:
        d = dict(zip(cols, r))
        out = {c: d[c] for c in FIXED_COLUMNS}
        out["success"] = bool(out["success"])
        try:
            out["inputs"] = json.loads(out["inputs"])
        except (TypeError, ValueError):
            raise ConfigError(f"{self._label}: run {out['key']}: its inputs are not JSON: {_show(out['inputs'])}") from None
        if out.get("summary") is not None:
            try:
                out["summary"] = json.loads(out["summary"])
            except (TypeError, ValueError):
                out["summary"] = None          # a damaged summary is not used: the run counts as not stored
        return out

    @_locked
    def get(self, keys: Iterable[str]) -> dict[str, dict]:
        """The stored runs of ``keys`` (missing keys are left out): key -> row dict (see :meth:`rows`)."""
        keys = list(keys)
        out = {}
        cols = list(FIXED_COLUMNS)
        sel = ", ".join(_q(c) for c in cols)
        with self._errors("read runs"):
            for i in range(0, len(keys), 500):
                chunk = keys[i:i + 500]
                for r in self._db.execute(f"SELECT {sel} FROM runs WHERE key IN ({', '.join('?' * len(chunk))})",
                                          chunk):
                    d = self._to_dict(cols, r)
                    out[d["key"]] = d
        return out

    @_locked
    def _select(self, what: str, where: Where, limit: int | None, source: str, order: bool = True, group: str = ""):
        columns = self.columns()
        conds = parse_filter(where, columns, source)
        sql_parts, params = [], []
        for name, op, values in conds:
            text, p = _sql_condition(name, op, values, columns[name])
            sql_parts.append(text)
            params += p
        sql = f"SELECT {what} FROM runs"
        if sql_parts:
            sql += " WHERE " + " AND ".join(sql_parts)
        if group:
            sql += f" GROUP BY {_q(group)}"
        if order:
            sql += " ORDER BY " + ", ".join(_q(c) for c in [*self.inputs(), "key"])
        if limit is not None:
            if isinstance(limit, bool) or not isinstance(limit, Integral) or limit < 0:
                raise ParameterError(f"limit = {_show(limit)}: must be a whole number >= 0")
            sql += " LIMIT ?"
            params.append(min(int(limit), 2 ** 63 - 1))        # SQLite's largest integer (more runs cannot be)
        with self._errors("read runs"):
            return self._db.execute(sql, params).fetchall()

    def rows(self, where: Where = None, *, limit: int | None = None, source: str = "where") -> list[dict]:
        """The stored runs that match ``where``, ordered by the inputs (in column order), then the key.

        Parameters
        ----------
        where : None, str, dict or list of them
            Conditions, all of which must hold: ``"status=foot_strike"``, ``"dq1>=1.0"``, ``"gain!=100"``,
            ``{"status": ["scuff", "fall"]}`` (see :func:`parse_filter`).
        limit : int, optional
            At most this many runs.
        source : str
            Where ``where`` came from, for messages (``--where``).

        Returns
        -------
        list of dict
            ``key, scenario, status, message, success`` (bool), the metrics (None where NULL),
            ``trajectory``, ``inputs`` (dict, the values as given to :meth:`put`), ``written``.
        """
        cols = list(FIXED_COLUMNS)
        return [self._to_dict(cols, r) for r in self._select(", ".join(_q(c) for c in cols), where, limit, source)]

    def count(self, where: Where = None, *, source: str = "where") -> dict[str, int]:
        """The number of runs matching ``where`` per status, most frequent first (ties by name)."""
        rows = self._select("status, COUNT(*)", where, None, source, order=False, group="status")
        return dict(sorted(((str(s), int(n)) for s, n in rows), key=lambda t: (-t[1], t[0])))

    def dataframe(self, where: Where = None, *, limit: int | None = None, source: str = "where"):
        """The runs as a pandas DataFrame, one row per run, inputs and metrics as columns.

        Columns: ``key, scenario``, the inputs (in the order they appeared), ``status, success, message``,
        the metrics (:data:`METRICS`, NaN where NULL), ``trajectory, written``. Input values are the
        ones given to :meth:`put` (from the ``inputs`` JSON: integers stay integers).
        """
        import pandas as pd

        columns, records = self._records(where, limit, source)
        frame = pd.DataFrame.from_records(records, columns=columns)
        for m in METRICS:
            frame[m] = pd.to_numeric(frame[m], errors="coerce").astype(float)
        return frame

    def _records(self, where, limit, source) -> tuple[list[str], list[dict]]:
        """The columns and one dict per run of :meth:`dataframe` (and of the CSV export)."""
        names = self.inputs()
        records = []
        for r in self.rows(where, limit=limit, source=source):
            rec = {"key": r["key"], "scenario": r["scenario"]}
            rec.update({n: r["inputs"].get(n) for n in names})
            rec.update({c: r[c] for c in ("status", "success", "message", *METRICS, "trajectory", "written")})
            records.append(rec)
        return ["key", "scenario", *names, "status", "success", "message", *METRICS, "trajectory", "written"], records

    def _write_csv(self, path, where, limit, source) -> None:
        """:meth:`dataframe` as ``DataFrame.to_csv(path, index=False)`` writes it, without importing pandas.

        pandas costs a quarter to a third of a second to import, which was a sixth of a fresh
        ``underwalk sweep``. Each column is written as pandas types it (tests/test_studydb.py compares
        the two files byte for byte): the metrics and ``written`` as floats; an input column of ints, or of
        numbers and blanks, as int or float; anything else (bools included) as text. Floats print as
        ``repr`` (what numpy's ``astype(str)`` gives), missing values as empty fields, through the
        csv module with pandas' settings.
        """
        import csv

        columns, records = self._records(where, limit, source)
        cells = [_csv_column([rec[c] for rec in records], force_float=c in METRICS or c == "written")
                 for c in columns]
        with open(path, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh, lineterminator="\n", quoting=csv.QUOTE_MINIMAL, quotechar='"', doublequote=True)
            w.writerow(columns)
            w.writerows(zip(*cells) if records else [])

    # -- meta ----------------------------------------------------------------------------------------

    @_locked
    def meta(self) -> dict:
        """The meta table as a dict (values decoded from JSON): schema, underwalk, created, ..."""
        with self._errors("read the meta table"):
            rows = self._db.execute("SELECT name, value FROM meta ORDER BY name").fetchall()
        out = {}
        for name, value in rows:
            try:
                out[name] = json.loads(value)
            except (TypeError, ValueError):
                out[name] = value
        return out

    @_locked
    def set_meta(self, **values) -> None:
        """Store ``name = value`` pairs (JSON data) in the meta table, in one transaction.

        ``schema`` cannot be set (it is the file's format, written when the file is created).
        """
        if "schema" in values:
            raise ParameterError("StudyDB.set_meta: schema is the file's format version and cannot be set")
        items = []
        for name, value in values.items():
            try:
                items.append((name, json.dumps(_plain(value))))
            except (TypeError, ValueError) as exc:
                raise ParameterError(f"StudyDB.set_meta: {name} = {_show(value)}: not JSON data ({exc})") from None
        conn = self._db
        with self._errors("write the meta table"):
            conn.execute("BEGIN IMMEDIATE")
            try:
                conn.executemany("INSERT OR REPLACE INTO meta (name, value) VALUES (?, ?)", items)
                conn.execute("COMMIT")
            except BaseException:
                _rollback(conn)
                raise

    # -- export --------------------------------------------------------------------------------------

    def export(self, path: str | os.PathLike, where: Where = None, *, limit: int | None = None, source: str = "--export",
               where_source: str = "where") -> Path:
        """Write the runs (:meth:`dataframe`) to ``path``: ``.csv``, or ``.parquet`` (needs pyarrow).

        The file is written atomically (a temporary file in the same folder, then renamed).

        Raises
        ------
        ConfigError
            Another suffix, a missing folder, Parquet without pyarrow (the message says how to install it).
        """
        p = Path(path)
        label = f"{source} {_path_text(path)}" if source else _path_text(path)
        suffix = p.suffix.lower()
        if suffix not in (".csv", ".parquet"):
            raise ConfigError(f"{label}: export to .csv or .parquet (not {p.suffix or 'a file without suffix'})")
        try:
            if "\x00" in str(p):
                raise ValueError("a NUL character")
            if p.is_dir():
                raise ConfigError(f"{label}: is a directory")
            if not p.parent.is_dir():
                raise ConfigError(f"{label}: the folder {p.parent} does not exist")
        except (OSError, ValueError) as exc:
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(f"{label}: not a usable path ({getattr(exc, 'strerror', None) or exc})") from None
        if suffix == ".parquet":
            try:
                import pyarrow  # noqa: F401
            except ImportError:
                raise ConfigError(f"{label}: Parquet needs pyarrow, which is not installed (pip install pyarrow,"
                                  " or underwalk[parquet]); .csv needs nothing") from None
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
        except OSError as exc:
            raise ConfigError(f"{label}: cannot write in {p.parent} ({exc.strerror or exc})") from None
        os.close(fd)
        try:
            if suffix == ".csv":
                self._write_csv(tmp, where, limit, where_source)
            else:
                _parquet_safe(self.dataframe(where, limit=limit, source=where_source)).to_parquet(
                    tmp, index=False, engine="pyarrow")
            os.chmod(tmp, 0o644)
            os.replace(tmp, p)
        except BaseException as exc:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            if isinstance(exc, OSError):
                raise ConfigError(f"{label}: cannot write ({exc.strerror or exc})") from None
            raise
        return p

    # -- trajectories --------------------------------------------------------------------------------

    @property
    def trajectory_dir(self) -> Path:
        """The folder of the trajectories: ``<db stem>-trajectories`` beside the database."""
        return self.path.parent / f"{self.path.stem}-trajectories"

    def _key_file(self, key) -> str:
        if not isinstance(key, str) or not _KEY_FILE.match(key):
            raise ParameterError(f"trajectory key = {_show(key)}: must be letters, digits, '_', '.', '-' (at most"
                                 " 200, not starting with '.' or '-'): it names a file")
        return f"{key}.npz"

    def save_trajectory(self, key: str, arrays: dict) -> str:
        """Write ``arrays`` (name -> array) as ``<db stem>-trajectories/<key>.npz``, atomically.

        Returns
        -------
        str
            The path relative to the database's folder (POSIX form), to store in the run's
            ``trajectory`` field.
        """
        name = self._key_file(key)
        if not isinstance(arrays, dict) or not arrays:
            raise ParameterError(f"save_trajectory({key}): arrays must be a non-empty dict name -> array")
        for k in arrays:
            if not isinstance(k, str) or not k.isidentifier():
                raise ParameterError(f"save_trajectory({key}): array name {_show(k)} must be an identifier")
        folder = self.trajectory_dir
        buf = io.BytesIO()
        np.savez_compressed(buf, **{k: np.asarray(v) for k, v in arrays.items()})
        try:
            folder.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=folder)
            try:
                with os.fdopen(fd, "wb") as f:
                    f.write(buf.getvalue())
                os.chmod(tmp, 0o644)
                os.replace(tmp, folder / name)
            except BaseException:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
                raise
        except OSError as exc:
            raise ConfigError(f"{self._label}: cannot write the trajectory {folder / name} ({exc.strerror or exc})") from None
        return f"{folder.name}/{name}"

    def load_trajectory(self, key: str) -> dict[str, np.ndarray]:
        """The arrays of a run's trajectory: the file its row names, else ``<db stem>-trajectories/<key>.npz``.

        Raises
        ------
        ConfigError
            No trajectory is stored for ``key``, or its file cannot be read.
        """
        name = self._key_file(key)
        row = self.get([key]).get(key)
        rel = row["trajectory"] if row and row["trajectory"] else f"{self.trajectory_dir.name}/{name}"
        p = self.path.parent / rel
        if not p.is_file():
            raise ConfigError(f"{self._label}: no trajectory stored for run {key} ({p} does not exist)")
        try:
            with np.load(p, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{self._label}: the trajectory {p} of run {key} cannot be read ({exc})") from None


def _parquet_safe(frame):
    """Object columns of mixed types (an input given as a number in one run, as text in another) as text."""
    out = frame.copy()
    for c in out.columns:
        if out[c].dtype == object:
            types = {type(v) for v in out[c] if v is not None and not (isinstance(v, float) and math.isnan(v))}
            if len(types) > 1:
                out[c] = [None if v is None else str(v) for v in out[c]]
    return out
