"""Fuzzing scenario and parts files (issue 13): a valid result or one ConfigError naming the file.

Scenario files are the shipped ``thesis-lagrange4`` (or ``thesis-embedding``)
with random tables and keys removed, added or given hostile values (wrong
types, NaN, huge integers, nested lists, long strings), and raw bytes. The
oracle: ``load_scenario`` and running it either raise ConfigError whose one-
line message names the file, or return a result with a known status and
finite numbers; nothing else escapes, nothing runs longer than ``WALL``.
Parts files: the shipped CTU file mutated the same way; a loaded file has
positive finite masses, centres of mass on their links and inertias >= 0.

Budget: ``UNDERWALK_FUZZ_EXAMPLES`` (default 25) examples per test.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from underwalk.errors import ConfigError
from underwalk.robots.parts import ctu_parts_path, load_parts
from underwalk.scenario import _SCHEMA, load_scenario
from underwalk.sim.result import STATUSES

N = int(os.environ.get("UNDERWALK_FUZZ_EXAMPLES", "25"))
#: generous: a call simulates at most 0.3 s of motion (milliseconds of work), but the first call of a
#: kernel on a cold code cache also derives and compiles it (tens of seconds on a shared 2-core machine)
WALL = 300.0
FUZZ = settings(max_examples=N, deadline=None, database=None, derandomize=os.environ.get("UNDERWALK_FUZZ_RANDOM") is None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                       HealthCheck.data_too_large])

BASE = load_scenario("thesis-lagrange4").data
EMBEDDING = load_scenario("thesis-embedding").data

leaf = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-5, 5),
    st.integers(-(10 ** 400), 10 ** 400),
    st.integers(-5, 5),
    st.booleans(),
    st.text(max_size=10),
    st.sampled_from(["lagrange", "polynomial", "bezier", "spline", "constant", "stop", "continue", "lagrange4",
                     "embedding", "three-constraints", "four-link-ideal", "acrobot", "__import__('os')"]),
)
value = st.recursive(leaf, lambda kids: st.one_of(st.lists(kids, max_size=5),
                                                  st.dictionaries(st.text(max_size=5), kids, max_size=3)),
                     max_leaves=12)


@st.composite
def mutated(draw, base):
    data = {t: dict(v) if isinstance(v, dict) else v for t, v in base.items()}
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["set", "set", "set", "drop_key", "drop_table", "new_table"]))
        table = draw(st.sampled_from(sorted(set(_SCHEMA) | set(data))))
        if op == "drop_table":
            data.pop(table, None)
        elif op == "new_table":
            data[draw(st.sampled_from([table, "bogus", "constraints"]))] = draw(value)
        else:
            tbl = data.setdefault(table, {})
            if not isinstance(tbl, dict):
                continue
            known = sorted(_SCHEMA.get(table) or {"preset": 0, "q2": 0, "q3": 0, "name": 0})
            key = draw(st.one_of(st.sampled_from(known), st.text(min_size=1, max_size=5)))
            if op == "drop_key":
                tbl.pop(key, None)
            else:
                tbl[key] = draw(value)
    return data


def _finite_result(res) -> None:
    assert res.status in STATUSES, res.status
    assert np.all(np.isfinite(res.t)) and res.t[0] == 0.0
    m = res.summary()
    for key in ("t_end", "step_length", "effort"):
        assert isinstance(m[key], float) and math.isfinite(m[key]), (key, m[key])


def _check_file(text_or_bytes, run: bool = True):
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "fuzz.toml"
        if isinstance(text_or_bytes, bytes):
            p.write_bytes(text_or_bytes)
        else:
            p.write_text(text_or_bytes)
        t0 = time.monotonic()
        try:
            sc = load_scenario(p)
            if run:
                res = sc.run(t_max=min(0.3, float(sc.data.get("run", {}).get("t_max", 0.3))))
                _finite_result(res)
        except ConfigError as exc:
            msg = str(exc)
            assert str(p) in msg and "\n" not in msg.strip(), msg
        assert time.monotonic() - t0 < WALL


def _dump(data) -> str | None:
    try:
        return tomli_w.dumps(data)
    except (TypeError, ValueError):
        return None


@FUZZ
@given(mutated(BASE))
def test_fuzz_scenario_tables(data):
    text = _dump(data)
    if text is not None:
        _check_file(text)


@settings(FUZZ, max_examples=max(3, N // 5))
@given(mutated(EMBEDDING))
def test_fuzz_embedding_scenario_tables(data):
    # the embedding controller is rebuilt for new [embedding] values (seconds each): fewer examples
    text = _dump(data)
    if text is not None:
        _check_file(text)


@FUZZ
@given(st.one_of(st.binary(max_size=300), st.text(max_size=300),
                 st.text(alphabet="[]={}.,\"'#\n 0123456789abcdeq_-+", max_size=200)))
def test_fuzz_scenario_raw_text(raw):
    _check_file(raw, run=False)


PARTS = tomllib.loads(ctu_parts_path().read_text())


@st.composite
def mutated_parts(draw):
    data = {"robot": dict(PARTS["robot"]), "segments": {k: dict(v) for k, v in PARTS["segments"].items()}}
    data["segments"]["shank"]["parts"] = [dict(p) for p in data["segments"]["shank"]["parts"]]
    for _ in range(draw(st.integers(1, 3))):
        where = draw(st.sampled_from(["robot", "shank", "thigh", "part", "top"]))
        if where == "top":
            data[draw(st.sampled_from(["robot", "segments", "extra"]))] = draw(value)
            continue
        if not isinstance(data.get("robot"), dict) or not isinstance(data.get("segments"), dict) \
                or not isinstance(data["segments"].get("shank"), dict) \
                or not isinstance(data["segments"]["shank"].get("parts"), list) \
                or len(data["segments"]["shank"]["parts"]) < 5:
            continue                          # (an earlier mutation replaced the table this one would edit)
        tbl = (data["robot"] if where == "robot" else data["segments"]["shank"]["parts"][draw(st.integers(0, 4))]
               if where == "part" else data["segments"].get(where))
        if not isinstance(tbl, dict):
            continue
        keys = {"robot": ["name", "gravity", "chain", "description"], "shank": ["length", "origin", "parts"],
                "thigh": ["length", "origin", "parts"], "part": ["mass", "position", "shape", "bar_length", "name"]}
        key = draw(st.one_of(st.sampled_from(keys[where]), st.text(min_size=1, max_size=4)))
        if draw(st.booleans()) and key in tbl:
            del tbl[key]
        else:
            tbl[key] = draw(st.one_of(value, st.floats(-1, 60)))
    return data


@FUZZ
@given(mutated_parts())
def test_fuzz_parts_files(data):
    text = _dump(data)
    if text is None:
        return
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "parts.toml"
        p.write_text(text)
        try:
            spec = load_parts(p)
        except ConfigError as exc:
            assert str(p) in str(exc) and "\n" not in str(exc)
            return
        for seg in spec.segments.values():
            assert seg.mass > 0 and math.isfinite(seg.mass)
            assert 0 <= seg.com <= seg.length and seg.inertia >= 0
            for part in seg.parts:           # bars lie on their segment (up to the loader's 1e-9 m slack)
                assert part.position - part.bar_length / 2 >= -1e-9
                assert part.position + part.bar_length / 2 <= seg.length + 1e-9
        assert len(spec.chain) >= 1


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files without permission")
def test_scenario_without_permission(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(tomli_w.dumps(BASE))
    p.chmod(0)
    with pytest.raises(ConfigError, match="cannot read the scenario file: Permission denied"):
        load_scenario(p)
