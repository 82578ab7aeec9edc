"""The study database (underwalk.studies.db) and ``underwalk runs``.

Crash safety and concurrency are tested with real processes: a writer (a small
script using the public API) is SIGKILLed at seeded random moments, and two
writers share one study. The rest checks the schema, the filters (parsed, never
SQL text), the messages for files that are not study databases, the exports and
the command's output (parsed, not compared with a snapshot).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from underwalk.errors import ConfigError, ParameterError, UnderwalkError
from underwalk.studies.db import FIXED_COLUMNS, METRICS, StudyDB

# -- the writer process ----------------------------------------------------------------------------------

#: rows the writer writes, in chunks of CHUNK (one put each)
N_ROWS, CHUNK = 200, 5

# argv: db first last attempt sleep resume with_gain payload
WRITER = r"""
import sys, time
from underwalk.studies.db import StudyDB
path, first, last, attempt, sleep, resume, with_gain, payload = sys.argv[1:9]
first, last, sleep, payload = int(first), int(last), float(sleep), int(payload)
db = StudyDB(path)
done = db.keys() if resume == "1" else set()
print("ready", flush=True)
sys.stdin.readline()                                  # the parent's go
todo = [i for i in range(first, last) if f"run{i:04d}" not in done]
chunks = {}
for i in todo:
    chunks.setdefault(i // 5, []).append(i)
for c, idx in sorted(chunks.items()):
    rows = []
    for i in idx:
        inputs = {"dq1": round(0.01 * i, 12)}
        if with_gain == "1":
            inputs["gain"] = 100 + i
        rows.append({"key": f"run{i:04d}", "scenario": "writer", "status": "foot_strike" if i % 3 else "scuff",
                     "message": f"attempt {attempt} " + "x" * payload, "inputs": inputs, "t_end": float(i),
                     "nfev": i})
    db.put(rows)
    print(f"committed {c} {time.time()!r}", flush=True)
    if c == todo[0] // 5 and resume == "0":
        sys.stdin.readline()                              # concurrent writers: wait until both are under way
    time.sleep(sleep)
db.close()
print("done", flush=True)
"""


def _start_writer(tmp_path, db, first, last, attempt, *, sleep=0.002, resume=True, with_gain=False, payload=0):
    script = tmp_path / "writer.py"
    if not script.exists():
        script.write_text(WRITER)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, str(script), str(db), str(first), str(last), str(attempt), str(sleep),
                             "1" if resume else "0", "1" if with_gain else "0", str(payload)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    line = proc.stdout.readline()
    if line.strip() != "ready":
        proc.kill()
        pytest.fail(f"writer did not start: {line!r} {proc.stderr.read()}")
    return proc


def _go(proc):
    proc.stdin.write("go\n")
    proc.stdin.flush()


def _stored(db_path) -> dict:
    """key -> attempt number of the stored row, after checking the file's integrity and uniqueness."""
    with StudyDB(db_path, create=False) as db:
        conn = db._conn
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        n, distinct = conn.execute("SELECT COUNT(*), COUNT(DISTINCT key) FROM runs").fetchone()
        assert n == distinct, f"{n - distinct} duplicated keys"
        return {r["key"]: int(r["message"].split()[1]) for r in db.rows()}


def test_resume_after_kill_9_at_random_points(tmp_path):
    """SIGKILL the writer at seeded random moments: every chunk it reported committed is there, no chunk is
    partial, no key is duplicated; rerunning writes only the missing keys, each once."""
    rng = np.random.default_rng(20261219)
    db = tmp_path / "study.sqlite"
    first_attempt: dict[str, int] = {}
    kills = 0
    for attempt in range(1, 13):                               # bounded: 12 writers at most
        stored = _stored(db) if db.exists() else {}
        remaining = N_ROWS // CHUNK - len(stored) // CHUNK
        if kills == 8 or remaining < 4:
            break
        # 100 kB messages make a put take ~10 ms against a 2 ms sleep, so most kills land inside a transaction
        proc = _start_writer(tmp_path, db, 0, N_ROWS, attempt, payload=100_000)
        target = int(rng.integers(0, min(remaining - 3, 4) + 1))  # chunks to let commit, then a random delay
        _go(proc)
        committed = set()
        for _ in range(target):
            line = proc.stdout.readline()
            assert line.startswith("committed"), (line, proc.stderr.read())
            committed.add(int(line.split()[1]))
        time.sleep(float(rng.uniform(0.0, 0.012)))
        if proc.poll() is not None:                            # finished first (a loaded machine): not a kill
            proc.communicate(timeout=30)
        else:
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=30)
            assert proc.returncode == -signal.SIGKILL
            kills += 1
        stored = _stored(db)                                  # the file opens after the kill
        chunks = {}
        for k in stored:
            chunks.setdefault(int(k[3:]) // CHUNK, []).append(k)
        partial = {c: len(v) for c, v in chunks.items() if len(v) != CHUNK}
        assert not partial, f"attempt {attempt}: partial chunks {partial}"
        ids = {int(k[3:]) // CHUNK for k in stored if stored[k] == attempt}
        assert committed <= ids, f"committed chunks lost: {sorted(committed - ids)}"
        for k, a in first_attempt.items():                    # a resumed writer never rewrites a stored key
            assert stored[k] == a, f"{k} rewritten by attempt {stored[k]} (first {a})"
        first_attempt.update({k: a for k, a in stored.items() if k not in first_attempt})
    assert kills >= 6
    proc = _start_writer(tmp_path, db, 0, N_ROWS, 99)         # the rerun to completion
    _go(proc)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0 and out.strip().endswith("done"), err
    stored = _stored(db)
    assert sorted(stored) == [f"run{i:04d}" for i in range(N_ROWS)]
    for k, a in first_attempt.items():
        assert stored[k] == a
    assert sum(a == 99 for a in stored.values()) == N_ROWS - len(first_attempt)
    with StudyDB(db) as d:
        got = d.get(["run0007"])["run0007"]
    assert got["t_end"] == 7.0 and got["nfev"] == 7 and got["inputs"] == {"dq1": 0.07}


def test_two_processes_write_one_study(tmp_path):
    """Two writers create and write one new study at once (overlapping keys, one adds a column): no
    'database is locked', every row once, the writes interleaved in time."""
    db = tmp_path / "shared.sqlite"
    a = _start_writer(tmp_path, db, 0, 150, 1, sleep=0.003, resume=False)
    b = _start_writer(tmp_path, db, 50, N_ROWS, 2, sleep=0.003, resume=False, with_gain=True)
    _go(a)
    _go(b)
    firsts = [p.stdout.readline() for p in (a, b)]             # each committed its first chunk (and waits)
    assert all(line.startswith("committed") for line in firsts), firsts
    _go(a)
    _go(b)
    outs = [p.communicate(timeout=120) for p in (a, b)]
    outs = [(first + out, err) for first, (out, err) in zip(firsts, outs)]
    for p, (out, err) in zip((a, b), outs):
        assert p.returncode == 0, err
        assert "locked" not in err and err.strip() == "", err
        assert out.strip().endswith("done")
    stored = _stored(db)
    assert sorted(stored) == [f"run{i:04d}" for i in range(N_ROWS)]
    with StudyDB(db) as d:
        assert d.inputs() == ["dq1", "gain"]                 # B's first row has dq1 before gain
        rows = {r["key"]: r for r in d.rows()}
    for k, r in rows.items():
        i = int(k[3:])
        writer = stored[k]
        assert (writer == 1 and i < 150) or (writer == 2 and i >= 50)
        assert ("gain" in r["inputs"]) == (writer == 2)
        assert r["t_end"] == float(i)
    # the commit times each writer printed: the two sequences interleave (both wrote at the same time)
    wa, wb = ([float(line.split()[2]) for line in out.splitlines() if line.startswith("committed")] for out, _ in outs)
    assert len(wa) == len(wb) == 30
    assert min(wb) < max(wa) and min(wa) < max(wb), "the writers did not overlap in time"


def test_threads_share_one_connection(tmp_path):
    """Four threads putting through one StudyDB (a Dask client's callbacks run in another thread): every row,
    no transaction inside another."""
    import threading

    errors = []
    with StudyDB(tmp_path / "threads.sqlite") as db:
        def work(t):
            try:
                for c in range(25):
                    db.put([{"key": f"t{t}-{c}-{j}", "scenario": "s", "status": "foot_strike", "inputs": {"dq1": c}}
                            for j in range(4)])
                    db.keys()
            except Exception as exc:                               # noqa: BLE001 (collected, asserted below)
                errors.append(exc)

        threads = [threading.Thread(target=work, args=(t,)) for t in range(4)]
        for th in threads:
            th.start()
        for th in threads:
            th.join(timeout=60)
        assert not errors, errors[:3]
        assert len(db) == 4 * 25 * 4


# -- the schema and the API --------------------------------------------------------------------------------


def _row(i, **inputs):
    return {"key": f"k{i:03d}", "scenario": "thesis-lagrange4", "status": ("foot_strike", "scuff", "fall")[i % 3],
            "message": f"run {i}", "inputs": inputs, "t_end": 0.1 * i, "step_length": 0.3 + 0.001 * i,
            "min_clearance": None if i % 2 else 0.01 * i, "nfev": 1000 + i}


@pytest.fixture
def small(tmp_path):
    """12 runs on a grid dq1 = 0, 0.1, ..., 0.5 (as i * 0.1: 0.30000000000000004) x gain 100, 1000."""
    path = tmp_path / "small.sqlite"
    with StudyDB(path) as db:
        db.set_meta(scenario="thesis-lagrange4", inputs=[{"name": "dq1", "kind": "grid"}])
        db.put([_row(i, dq1=(i // 2) * 0.1, gain=(100, 1000)[i % 2]) for i in range(12)])
    return path


def test_schema_meta_and_rows(small):
    with StudyDB(small) as db:
        meta = db.meta()
        assert meta["schema"] == 2 and meta["scenario"] == "thesis-lagrange4" and "underwalk" in meta
        assert db.journal_mode == "wal"
        assert list(db.columns())[:len(FIXED_COLUMNS)] == list(FIXED_COLUMNS)
        assert db.inputs() == ["dq1", "gain"]
        assert len(db) == 12 and db.keys() == {f"k{i:03d}" for i in range(12)}
        r = db.get(["k004", "nope"])
        assert list(r) == ["k004"]
        r = r["k004"]
        assert r["status"] == "scuff" and r["success"] is False and r["inputs"] == {"dq1": 0.2, "gain": 100}
        assert r["min_clearance"] == pytest.approx(0.04, rel=0, abs=1e-15) and r["steps"] is None
        assert db.get(["k000"])["k000"]["success"] is True
        # INSERT OR REPLACE: rewriting a key replaces the row
        assert db.put([dict(_row(4, dq1=0.2, gain=100), status="phase_end", message="again")]) == 1
        assert len(db) == 12 and db.get(["k004"])["k004"]["message"] == "again"
        back = dict(db.get(["k004"])["k004"], trajectory="small-trajectories/k004.npz")    # a stored row, changed
        assert db.put([back]) == 1
        again = db.get(["k004"])["k004"]
        assert again["trajectory"] == back["trajectory"] and again["written"] >= back["written"]
        assert {k: v for k, v in again.items() if k not in ("trajectory", "written")} == {
            k: v for k, v in back.items() if k not in ("trajectory", "written")}
        with pytest.raises(ParameterError, match="schema"):
            db.set_meta(schema=3)
        counts = db.count()
        assert counts == {"foot_strike": 4, "phase_end": 1, "fall": 4, "scuff": 3}
        assert list(counts) == ["fall", "foot_strike", "scuff", "phase_end"]      # most first, ties by name


def test_new_input_column(tmp_path):
    path = tmp_path / "cols.sqlite"
    with StudyDB(path) as db, StudyDB(path) as other:        # a second connection opened before the ALTER
        db.put([_row(0, dq1=1.0)])
        db.put([_row(1, dq1=1.5, **{"robot.links[0].mass": 0.25, "control.omega": 20})])
        db.put([_row(2, dq1=2.0, variant="soft")])
        assert db.inputs() == ["dq1", "robot.links[0].mass", "control.omega", "variant"]
        assert other.inputs() == db.inputs()
        cols = db.columns()
        assert cols["robot.links[0].mass"] == "REAL" and cols["variant"] == "TEXT"
        frame = other.dataframe()
        assert list(frame.columns[2:6]) == db.inputs()
        assert frame.loc[frame.key == "k001", "robot.links[0].mass"].item() == 0.25
        assert pd.isna(frame.loc[frame.key == "k000", "robot.links[0].mass"].item())
        assert [r["key"] for r in other.rows("robot.links[0].mass>=0.25")] == ["k001"]
        assert [r["key"] for r in other.rows("variant=soft")] == ["k002"]
        db.put([_row(3, dq1="fast")])                                 # a text in a number column
        assert db.get(["k003"])["k003"]["inputs"] == {"dq1": "fast"}
        assert "k003" not in {r["key"] for r in db.rows("dq1>0")}      # SQLite orders text above numbers
        assert "k003" in {r["key"] for r in db.rows("dq1!=1")}
        db.delete(["k003"])
        for bad, why in (('a"b', "quotes"), ("a\nb", "control"), ("dq1>0", "quotes"), ("status", "fixed column"),
                         ("DQ1", "only in case"), ("", "non-empty"), (" x", "spaces")):
            with pytest.raises(ConfigError, match=why):
                db.put([_row(5, **{bad: 1.0}), _row(6, dq1=3.0)])
        assert len(db) == 3 and "k006" not in db.keys()        # a failed put writes none of its rows
        for row, field in ((dict(_row(7), statuss="x"), "unknown fields"), (dict(_row(7), status="walked"), "status"),
                           (dict(_row(7), nfev=1.5), "nfev"), (dict(_row(7), t_end="fast"), "t_end"),
                           (dict(_row(7), key=""), "key")):
            with pytest.raises(ParameterError, match=field):
                db.put([row])
        assert len(db) == 3


def test_filters(small):
    with StudyDB(small) as db:
        def keys(where):
            return [r["key"] for r in db.rows(where)]

        assert 0.30000000000000004 in {r["inputs"]["dq1"] for r in db.rows()}     # the grid value, not 0.3
        assert keys("dq1=0.3") == ["k006", "k007"]                  # equal within 1e-9 relative
        assert keys("dq1==0.3") == keys("dq1=0.3")
        assert set(keys("dq1<0.3")) == {f"k{i:03d}" for i in range(6)}    # 0.30000000000000004 is not < 0.3
        assert set(keys("dq1<=0.3")) == {f"k{i:03d}" for i in range(8)}
        assert set(keys("dq1>0.3")) == {f"k{i:03d}" for i in range(8, 12)}
        assert set(keys("dq1>=0.3")) == {f"k{i:03d}" for i in range(6, 12)}
        assert set(keys("gain!=100")) == {f"k{i:03d}" for i in range(1, 12, 2)}
        assert set(keys("status=foot_strike")) == {f"k{i:03d}" for i in range(0, 12, 3)}
        assert set(keys("status=scuff,fall")) == {f"k{i:03d}" for i in range(12) if i % 3}
        assert set(keys(["status=foot_strike", "gain=1000"])) == {"k003", "k009"}
        assert set(keys({"status": ["scuff", "fall"], "gain": 100})) == {"k002", "k004", "k008", "k010"}
        assert set(keys("min_clearance=null")) == {f"k{i:03d}" for i in range(1, 12, 2)}
        assert set(keys("min_clearance!=null")) == {f"k{i:03d}" for i in range(0, 12, 2)}
        assert set(keys("min_clearance!=0.02")) == {f"k{i:03d}" for i in range(12)} - {"k002"}   # != keeps NULL
        assert set(keys("success=true")) == set(keys("status=foot_strike"))
        assert keys("dq1 >= 0.5") == keys("dq1>=0.5") and len(keys("dq1>=0.5")) == 2
        assert len(db.rows(limit=3)) == 3
        # the order: by the inputs, then the key
        got = [(r["inputs"]["dq1"], r["inputs"]["gain"]) for r in db.rows()]
        assert got == sorted(got)
        assert db.count("gain=1000") == {"foot_strike": 2, "scuff": 2, "fall": 2}


@pytest.mark.parametrize("expr, words", [
    ("speed>1", "unknown column 'speed'"),
    ("dq1~1", "expected NAME OP VALUE"),
    ("dq1=>1", "not a number"),
    ("dq1<>1", "not a number"),
    ("status>foot_strike", "text column"),
    ("status=foot_strke", "unknown status 'foot_strke'"),
    ("dq1=abc", "not a number"),
    ("dq1=", "expected NAME OP VALUE"),
    ("dq1<null", "null compares only"),
    ("dq1<0.1,0.2", "list of values"),
    ("inputs=1", "unknown column 'inputs'"),
    ("status=x' OR '1'='1", "unknown status"),
    ("dq1; DROP TABLE runs --=1", "unknown column 'dq1; DROP TABLE runs --'"),
    ("1=1 OR dq1", "unknown column '1'"),
    ("dq1=nan", "nan compares with nothing"),
])
def test_bad_filters(small, expr, words):
    with StudyDB(small) as db:
        with pytest.raises(ConfigError) as exc:
            db.rows(expr, source="--where")
        text = str(exc.value)
        assert words in text and text.startswith(f"--where {expr!r}:") and "\n" not in text
        assert len(db) == 12                                         # nothing was executed


def test_injection_text_is_a_value(small):
    with StudyDB(small) as db:
        assert db.rows("key=x'; DROP TABLE runs; --") == []
        assert db.rows({"key": "k000' OR '1'='1"}) == []
        assert db.rows({"scenario": "thesis-lagrange4\"; DELETE FROM runs; --"}) == []
        assert len(db) == 12 and [r["key"] for r in db.rows("key=k000")] == ["k000"]


def test_not_a_study_database(tmp_path):
    text = tmp_path / "notes.sqlite"
    text.write_text("these are not runs\n")
    other = tmp_path / "other.sqlite"
    conn = sqlite3.connect(other)
    conn.execute("CREATE TABLE samples (x REAL)")
    conn.commit()
    conn.close()
    empty = tmp_path / "empty.sqlite"
    empty.write_bytes(b"")
    corrupt = tmp_path / "corrupt.sqlite"                             # an SQLite header, then garbage
    corrupt.write_bytes(b"SQLite format 3\x00" + b"\xff" * 5000)
    StudyDB(tmp_path / "whole.sqlite").close()
    truncated = tmp_path / "truncated.sqlite"                         # a study cut after 100 bytes
    truncated.write_bytes((tmp_path / "whole.sqlite").read_bytes()[:100])
    cases = [(corrupt, True, "not an underwalk study database (SQLite: file is not a database)"),
             (truncated, True, "not an underwalk study database (SQLite: database disk image is malformed)"),
             (text, True, "not an underwalk study database (not an SQLite file)"),
             (other, True, "not an underwalk study database (an SQLite database with the tables samples"),
             (empty, False, "not an underwalk study database (an empty file)"),
             (tmp_path / "missing.sqlite", False, "no such file"),
             (tmp_path, True, "is a directory")]
    for path, create, words in cases:
        with pytest.raises(ConfigError) as exc:
            StudyDB(path, create=create, source="--db")
        assert str(exc.value) == f"--db {path}: {words}" or str(exc.value).startswith(f"--db {path}: {words}")
    assert text.read_text() == "these are not runs\n"               # nothing was written to them
    conn = sqlite3.connect(other)
    assert [r[0] for r in conn.execute("SELECT name FROM sqlite_master")] == ["samples"]
    conn.close()
    assert not (tmp_path / "missing.sqlite").exists()


def test_other_schema_version(tmp_path):
    path = tmp_path / "future.sqlite"
    StudyDB(path).close()
    conn = sqlite3.connect(path)
    conn.execute("UPDATE meta SET value = '3' WHERE name = 'schema'")
    conn.commit()
    conn.close()
    with pytest.raises(ConfigError) as exc:
        StudyDB(path, source="--db")
    text = str(exc.value)
    assert text.startswith(f"--db {path}: a study database of schema version 3") and "reads version 2" in text
    conn = sqlite3.connect(path)
    conn.execute("DELETE FROM meta WHERE name = 'schema'")
    conn.commit()
    conn.close()
    with pytest.raises(ConfigError, match="no schema version"):
        StudyDB(path)


def test_each_run_records_the_code_that_computed_it_and_a_schema_1_database_is_migrated(tmp_path):
    from underwalk.studies.keys import code_id

    path = tmp_path / "old.sqlite"
    with StudyDB(path) as db:
        db.put([_row(0, dq1=0.5, gain=100)])
        db.put([dict(_row(1, dq1=0.6, gain=100), code="0123456789abcdef")])     # a row from other code, copied in
        assert db.get(["k000"])["k000"]["code"] == code_id() and len(code_id()) == 16
        assert db.code_counts() == {code_id(): 1, "0123456789abcdef": 1}
        with pytest.raises(ParameterError, match="code = 5"):
            db.put([dict(_row(2, dq1=0.7, gain=100), code=5)])
    # the same database as schema 1 wrote it: no code column
    conn = sqlite3.connect(path)
    conn.execute("ALTER TABLE runs DROP COLUMN code")
    conn.execute("UPDATE meta SET value = '1' WHERE name = 'schema'")
    conn.commit()
    conn.close()
    with StudyDB(path, create=False) as db:
        assert db.meta()["schema"] == 2 and "code" in db.columns()
        assert db.code_counts() == {None: 2}                 # old runs: not recorded, nothing lost
        assert sorted(db.keys()) == ["k000", "k001"]
        db.put([_row(2, dq1=0.7, gain=100)])
        assert db.code_counts() == {None: 2, code_id(): 1}


def test_the_csv_export_is_pandas_to_csv_byte_for_byte(tmp_path):
    # the export writes CSV without importing pandas; every kind of column pandas can infer from a study's
    # inputs (ints, floats, numbers with blanks, bools, bools with blanks, text, text with commas, quotes and
    # newlines, lists, mixed, all blank) and floats at the ends of the range must come out as to_csv has them
    rng = np.random.default_rng(3)
    specials = [0.1, 1 / 3, -0.0, 1e-5, 1e16, 5e-324, 1.7976931348623157e308, 2.5e-7, 123456.789]
    rows = []
    for i in range(24):
        inputs = {"n": i, "x": specials[i % len(specials)] * (1 + i), "gap": (None, math.nan)[i % 2] if i % 3 == 0 else i * 0.5,
                  "intgap": None if i % 4 == 0 else i, "flag": bool(i % 2), "maybe": None if i % 5 == 0 else bool(i % 2),
                  "label": ("plain", 'say "hi"', "a, b", "two\nlines", "")[i % 5], "vec": [i, 0.5],
                  "mixed": (1, "one", 2.5, None, math.nan)[i % 5], "blank": None, "big": 2**70 + i,
                  "rnd": float(rng.normal()) * 10.0 ** int(rng.integers(-12, 12))}
        row = dict(_row(i, **inputs), effort=None if i % 7 == 0 else float(rng.uniform()))
        if i % 6 == 0:
            row["message"] = 'a message, with "quotes"\nand a second line'
        rows.append(row)
    with StudyDB(tmp_path / "s.sqlite") as db:
        db.put(rows)
        mine = db.export(tmp_path / "mine.csv").read_bytes()
        db.dataframe().to_csv(tmp_path / "pandas.csv", index=False)
        assert mine == (tmp_path / "pandas.csv").read_bytes()
        # a filtered export, and an empty one (the header alone)
        sub = db.export(tmp_path / "sub.csv", "status=scuff").read_bytes()
        db.dataframe("status=scuff").to_csv(tmp_path / "sub_pd.csv", index=False)
        assert sub == (tmp_path / "sub_pd.csv").read_bytes()
        none = db.export(tmp_path / "none.csv", "status=singular").read_bytes()
        db.dataframe("status=singular").to_csv(tmp_path / "none_pd.csv", index=False)
        assert none == (tmp_path / "none_pd.csv").read_bytes()


def test_export_round_trip(small, tmp_path, monkeypatch):
    with StudyDB(small) as db:
        db.put([dict(_row(20, dq1=0.7, gain=100, variant="soft, wide"), trajectory=db.save_trajectory(
            "k020", {"t": np.linspace(0, 1, 5)}))])
        frame = db.dataframe()
        csv = db.export(tmp_path / "out.csv")
        back = pd.read_csv(csv, keep_default_na=True)
        assert list(back.columns) == list(frame.columns) and len(back) == 13
        for c in frame.columns:
            if not pd.api.types.is_numeric_dtype(frame[c]) or pd.api.types.is_bool_dtype(frame[c]):
                want = frame[c].where(frame[c].notna(), None).tolist()
                got = back[c].where(back[c].notna(), None).tolist()
                assert got == want, c
            else:
                # CSV prints floats with repr (shortest round trip): equal exactly
                np.testing.assert_array_equal(back[c].to_numpy(float), frame[c].to_numpy(float), err_msg=c)
        pq = db.export(tmp_path / "out.parquet", "status=foot_strike")
        back = pd.read_parquet(pq)
        pd.testing.assert_frame_equal(back, db.dataframe("status=foot_strike"))
        assert len(back) == 4                                          # k000, k003, k006, k009 (k020 is a fall)
        assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
        for bad, words in ((tmp_path / "out.xlsx", "export to .csv or .parquet"),
                           (tmp_path / "nowhere" / "out.csv", "does not exist")):
            with pytest.raises(ConfigError, match=words):
                db.export(bad)
        monkeypatch.setitem(sys.modules, "pyarrow", None)            # as if pyarrow were not installed
        with pytest.raises(ConfigError, match=r"Parquet needs pyarrow.*pip install pyarrow"):
            db.export(tmp_path / "again.parquet")
        assert not (tmp_path / "again.parquet").exists()


def test_trajectories(small, tmp_path, monkeypatch):
    arrays = {"t": np.linspace(0.0, 0.4, 41), "q": np.random.default_rng(0).normal(size=(4, 41))}
    with StudyDB(small) as db:
        rel = db.save_trajectory("k001", arrays)
        assert rel == "small-trajectories/k001.npz" and (tmp_path / rel).is_file()
        db.put([dict(_row(1, dq1=0.0, gain=1000), trajectory=rel)])
        assert db.get(["k001"])["k001"]["trajectory"] == rel
        assert not [p for p in (tmp_path / "small-trajectories").iterdir() if p.suffix != ".npz"]
        for bad in ("../k", "a/b", ".hidden", ""):
            with pytest.raises(ParameterError, match="names a file"):
                db.save_trajectory(bad, arrays)
        with pytest.raises(ConfigError, match="no trajectory stored for run k002"):
            db.load_trajectory("k002")
    monkeypatch.chdir(tmp_path.parent)                                # relative to the database, not the cwd
    with StudyDB(small, create=False) as db:
        got = db.load_trajectory("k001")
    assert set(got) == {"t", "q"}
    for k in arrays:
        np.testing.assert_array_equal(got[k], arrays[k])


# -- underwalk runs --------------------------------------------------------------------------------------


def _cli(argv: list[str], capsys) -> tuple[int, str, str]:
    """Run ``underwalk runs`` through the real main() once the lead registered it, else a parser of our own."""
    from underwalk.cli import main as cli_main

    if "runs" in cli_main.COMMANDS:
        code = cli_main.main(["runs", *argv])
    else:
        from underwalk.cli import runs

        parser = argparse.ArgumentParser(prog="underwalk")
        runs.register(parser.add_subparsers(dest="command"))
        args = parser.parse_args(["runs", *argv])
        try:
            code = args.func(args)
        except UnderwalkError as exc:
            print(f"underwalk: error: {' '.join(str(exc).split())}", file=sys.stderr)
            code = 2
    out, err = capsys.readouterr()
    return code, out, err


def _parse_listing(out: str):
    lines = out.strip().splitlines()
    header = lines[1].split()
    table = [dict(zip(header, line.split(), strict=True)) for line in lines[2:-1]]
    return lines[0], header, table, lines[-1]


def test_runs_command(small, capsys):
    code, out, err = _cli([str(small)], capsys)
    assert code == 0 and err == ""
    title, header, table, last = _parse_listing(out)
    assert title.startswith(f"{small}: 12 runs, scenario thesis-lagrange4, inputs dq1, gain")
    assert header[:4] == ["key", "dq1", "gain", "status"] and {"t_end", "step_length", "nfev"} <= set(header)
    assert "steps" not in header                                      # no run has a value: not shown
    with StudyDB(small) as db:
        rows = db.rows()
    assert [t["key"] for t in table] == [r["key"] for r in rows]
    for t, r in zip(table, rows):
        assert t["status"] == r["status"] and float(t["dq1"]) == pytest.approx(r["inputs"]["dq1"], rel=1e-9)
        assert float(t["t_end"]) == pytest.approx(r["t_end"], rel=1e-5)   # 6 significant digits printed
        if r["min_clearance"] is None:
            assert t["min_clearance"] == "-"
        else:
            assert float(t["min_clearance"]) == pytest.approx(r["min_clearance"], rel=1e-5)
    assert last.startswith("12 runs: ")
    counts = dict(item.rsplit(" ", 1) for item in last.split(": ", 1)[1].split(", "))
    assert {k: int(v) for k, v in counts.items()} == {"foot_strike": 4, "scuff": 4, "fall": 4}

    # every printed input value finds its run again through --where
    code, out, _ = _cli([str(small), "--where", f"dq1={table[6]['dq1']}", "--where", "status!=fall"], capsys)
    _, _, sub, last = _parse_listing(out)
    assert code == 0 and {t["dq1"] for t in sub} == {table[6]["dq1"]} and all(t["status"] != "fall" for t in sub)
    assert last.startswith(f"{len(sub)} of 12 runs match --where dq1={table[6]['dq1']} --where status!=fall")

    code, out, _ = _cli([str(small), "--where", "gain>=1000", "--limit", "2"], capsys)
    _, _, sub, last = _parse_listing(out)
    assert code == 0 and len(sub) == 2 and "6 of 12 runs match" in last and "(listed 2: --limit 2)" in last

    code, out, _ = _cli([str(small), "--json", "--where", "status=scuff"], capsys)
    doc = json.loads(out)
    assert code == 0 and doc["total"] == 12 and doc["matching"] == 4 and doc["counts"] == {"scuff": 4}
    assert {r["key"] for r in doc["runs"]} == {"k001", "k004", "k007", "k010"}
    assert set(doc["runs"][0]) >= {"key", "status", "inputs", *METRICS}


def test_runs_command_tells_runs_of_other_code_apart(small, capsys):
    from underwalk.studies.keys import code_id

    with StudyDB(small) as db:
        db.put([dict(_row(20, dq1=9.0, gain=100), code="0123456789abcdef")])    # computed by another version
    code, out, _ = _cli([str(small)], capsys)
    lines = out.strip().splitlines()
    assert code == 0 and lines[-2].startswith("13 runs: ")
    assert lines[-1].startswith("1 of 13 runs were computed by other code") and "--current" in lines[-1]
    code, out, _ = _cli([str(small), "--current"], capsys)
    lines = out.strip().splitlines()
    assert code == 0 and lines[-2].startswith("12 of 13 runs match --current: ")
    assert "k020" not in out and "--current lists" not in lines[-1]
    code, out, _ = _cli([str(small), "--json", "--current"], capsys)
    doc = json.loads(out)
    assert doc["matching"] == 12 and doc["other_code"] == 1 and doc["code"] == code_id()


def test_runs_command_empty(tmp_path, capsys):
    StudyDB(tmp_path / "empty.sqlite").close()
    code, out, _ = _cli([str(tmp_path / "empty.sqlite")], capsys)
    assert code == 0 and out.splitlines()[1:] == ["0 runs: none"]
    code, out, _ = _cli([str(tmp_path / "empty.sqlite"), "--json"], capsys)
    assert code == 0 and json.loads(out)["runs"] == [] and json.loads(out)["counts"] == {}


def test_runs_command_export_and_errors(small, tmp_path, capsys):
    target = tmp_path / "fs.csv"
    code, out, _ = _cli([str(small), "--where", "status=foot_strike", "--export", str(target)], capsys)
    assert code == 0 and out.strip().splitlines()[-1] == f"wrote 4 runs to {target}"
    back = pd.read_csv(target)
    assert set(back["status"]) == {"foot_strike"} and len(back) == 4
    assert list(back.columns[:4]) == ["key", "scenario", "dq1", "gain"]
    notdb = tmp_path / "notes.txt"
    notdb.write_text("x")
    for argv, words in (([str(small), "--where", "speed>1"], "--where 'speed>1': unknown column 'speed'"),
                        ([str(small), "--where", "dq1;DROP TABLE runs"], "expected NAME OP VALUE"),
                        ([str(small), "--limit", "0"], "--limit = 0: must be >= 1"),
                        ([str(small), "--export", str(tmp_path / "x.json")], "export to .csv or .parquet"),
                        ([str(notdb)], f"{notdb}: not an underwalk study database"),
                        ([str(tmp_path / "none.sqlite")], "no such file")):
        code, out, err = _cli(argv, capsys)
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and words in err, (argv, err)
    assert not (tmp_path / "none.sqlite").exists()


_HOSTILE = ["", "abc", "nan", "inf", "-inf", "1e400", "0x10", "1;2", " 1.5", "-", "1,2", "\x00", "１.５", "'", '"',
            "999999999999999999999999999999", "a" * 300, "/", ".", "/proc/self/mem", "status=x' OR 1=1 --",
            "dq1>=1.0", "status=foot_strike", "gain!=100", "dq1=null", "key=k000", "success=true"]


@settings(max_examples=int(os.environ.get("UNDERWALK_FUZZ_EXAMPLES", "25")), deadline=None, database=None,
          derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(where=st.lists(st.one_of(st.sampled_from(_HOSTILE), st.text(max_size=12)), max_size=3),
       export=st.one_of(st.none(), st.sampled_from(_HOSTILE), st.text(max_size=8)).map(
           lambda t: t if t is None else t + st_suffix(t)),
       limit=st.one_of(st.none(), st.integers(-3, 10 ** 30)), study=st.sampled_from(["small", "missing", "text"]))
def test_fuzz_runs_command(small, tmp_path, capsys, where, export, limit, study):
    """Any --where, --export, --limit and study path: exit 0 or one error line (exit 2), never a traceback."""
    path = {"small": small, "missing": tmp_path / "missing.sqlite", "text": tmp_path / "text.sqlite"}[study]
    if study == "text":
        path.write_text("not a database")
    (tmp_path / "out").mkdir(exist_ok=True)
    argv = [str(path)] + [a for w in where for a in ("--where", w)]
    if export is not None:
        argv += ["--export", str(tmp_path / "out" / export) if export[:1] not in "/." else export]
    if limit is not None:
        argv += ["--limit", str(limit)]
    try:
        code, out, err = _cli(argv, capsys)
    except SystemExit as exc:                                          # argparse (our own parser): a usage error
        code, err = exc.code, capsys.readouterr().err
        assert code == 2
        return
    assert code in (0, 2), (argv, err)
    assert "Traceback" not in err
    if code == 2:
        assert len(err.strip().splitlines()) == 1, err
    with StudyDB(small) as db:
        assert len(db) == 12                                           # nothing a filter says is executed


def st_suffix(text: str) -> str:
    """Most generated export names get a suffix the command accepts, so that the export itself runs."""
    return (".csv", ".parquet", "", ".txt")[len(text) % 4]
