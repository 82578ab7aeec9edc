"""Fuzzing the command line (issue 13): every input ends in a valid result or one clear error line.

The oracle, for every generated command line run in process through
``main(argv)``:

* the exit code is 0 (done), 1 (only ``check``: problems found) or 2 (bad
  input); never a traceback, never the internal-error code 3;
* exit 2 comes with exactly one line on stderr that names the offending flag,
  file or value;
* exit 0 of ``simulate --json`` prints a summary whose status is one of
  ``STATUSES`` and whose numbers are finite;
* no command runs longer than ``WALL`` seconds.

Budget: ``UNDERWALK_FUZZ_EXAMPLES`` examples per test (default 25, which
keeps the fuzz files under a minute together); set it to e.g. 2000 for a long
run: ``UNDERWALK_FUZZ_EXAMPLES=2000 python -m pytest -q tests/test_fuzz_cli.py``.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from underwalk.cli.main import main
from underwalk.sim.result import STATUSES

N = int(os.environ.get("UNDERWALK_FUZZ_EXAMPLES", "25"))
#: generous: a call simulates at most 0.3 s of motion (milliseconds of work), but the first call of a
#: kernel on a cold code cache also derives and compiles it (tens of seconds on a shared 2-core machine)
WALL = 300.0
FUZZ = settings(max_examples=N, deadline=None, database=None, derandomize=os.environ.get("UNDERWALK_FUZZ_RANDOM") is None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                       HealthCheck.data_too_large])

HOSTILE = ["", "abc", "nan", "-nan", "inf", "-inf", "1e400", "-1e400", "1e-320", "0x10", "1_000", "10**12",
           "__import__('os').system('echo pwned')", "1;2", " 1.5", "1.5 ", "--json", "-", "--", "1,2", "0:1:0.5",
           "\x00", "１.５", "1e308", "-1e308", "0", "-0.0", "999999999999999999999999999999"]


def numbers(lo, hi):
    """Text of a number: mostly in [lo, hi] (so that runs succeed), sometimes anything, sometimes hostile."""
    return st.one_of(
        st.floats(lo, hi).map(lambda v: f"{v:.6g}"),
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.integers(-(10 ** 30), 10 ** 30).map(str),
        st.sampled_from(HOSTILE),
        st.text(max_size=6),
    )


def check_outcome(argv, rc, out, err, dt, allowed=(0, 2)):
    assert "Traceback" not in err and "Traceback" not in out, (argv, err)
    assert rc in allowed, (argv, rc, err)
    assert dt < WALL, (argv, dt)
    if rc == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "error" in lines[0], (argv, err)
        return lines[0]
    return None


def run(argv, capsys):
    t0 = time.monotonic()
    rc = main(argv)
    dt = time.monotonic() - t0
    out, err = capsys.readouterr()
    return rc, out, err, dt


def check_summary(s: dict) -> None:
    assert s["status"] in STATUSES
    for key in ("t_end", "step_length", "effort", "wall_time_s"):
        assert isinstance(s[key], (int, float)) and math.isfinite(s[key]), (key, s[key])
    assert s["t_end"] >= 0 and s["effort"] >= 0
    assert s["min_clearance"] is None or math.isfinite(s["min_clearance"])


FLAGS = {
    "--dq1": numbers(-3.0, 3.0),
    "--gain": numbers(0.0, 2000.0),
    "--omega": numbers(1.0, 200.0),
    "--zeta": numbers(0.0, 3.0),
    "--t-max": numbers(0.001, 0.3),
    "--repeat": st.one_of(st.integers(-3, 3).map(str), st.sampled_from(["1000000000000", "10**12", "2.5", "x"])),
}


@st.composite
def simulate_argv(draw):
    scenario = draw(st.sampled_from(["thesis-lagrange4", "thesis-lagrange", "thesis-acrobot", "thesis-regression",
                                     "nope", "thesis-lagrange4.toml", "/", "-x"]))
    argv = ["simulate", scenario, "--json"]
    used = []
    for flag in draw(st.lists(st.sampled_from(sorted(FLAGS)), max_size=4, unique=True)):
        value = draw(FLAGS[flag])
        argv += [flag, value] if draw(st.booleans()) else [f"{flag}={value}"]
        used.append(flag)
    if draw(st.booleans()):
        argv.append("--no-strike")
    if "--t-max" not in used:
        argv += ["--t-max", "0.3"]            # keeps every run short (the thesis steps end by 0.25 s)
    return argv, used, scenario


@FUZZ
@given(simulate_argv())
def test_fuzz_simulate_flags(capsys, case):
    argv, used, scenario = case
    rc, out, err, dt = run(argv, capsys)
    line = check_outcome(argv, rc, out, err, dt)
    if rc == 0:
        check_summary(json.loads(out))
    else:
        assert any(f in line for f in used) or scenario in line or "argument" in line or "--t-max" in line, (argv, line)


OUT_KINDS = ["fresh", "nested", "existing_file", "under_file", "too_long", "long_name", "empty", "dot", "nul"]


def make_out(kind: str, root: Path) -> str:
    if kind == "fresh":
        return str(root / "o")
    if kind == "nested":
        return str(root / "a" / "b" / "c")
    if kind == "existing_file":
        (root / "f").write_text("x")
        return str(root / "f")
    if kind == "under_file":
        (root / "f").write_text("x")
        return str(root / "f" / "sub")
    if kind == "too_long":
        return str(root / "/".join(["d" * 200] * 25))
    if kind == "long_name":
        return str(root / ("n" * 300))
    if kind == "empty":
        return ""
    if kind == "dot":
        return str(root / "." / "x" / "..")
    return str(root / "a\x00b")


@FUZZ
@given(st.sampled_from(OUT_KINDS), st.sampled_from(["simulate", "sweep"]))
def test_fuzz_out_paths(capsys, kind, command):
    with tempfile.TemporaryDirectory() as tmp:
        out = make_out(kind, Path(tmp))
        argv = [command, "thesis-lagrange4", "--t-max", "0.02", "--out", out]
        if command == "simulate":
            argv.append("--no-figures")
        else:
            argv += ["--dq1", "1.5"]
        rc, o, err, dt = run(argv, capsys)
        line = check_outcome(argv, rc, o, err, dt)
        if rc == 2:
            assert "--out" in line, line
        else:
            assert kind in ("fresh", "nested", "dot")
            assert (Path(out) / ("trajectory.npz" if command == "simulate" else "sweep.csv")).exists()


def grammar_values():
    num = st.one_of(st.floats(-2, 2).map(lambda v: f"{v:.3g}"), st.sampled_from(HOSTILE[:12]))
    return st.one_of(
        st.tuples(num, num, num).map(":".join),
        st.lists(num, min_size=1, max_size=5).map(",".join),
        st.sampled_from(["0:1:1e-300", "0:1e9:1", "1:0:0.1", "0:1:-1", "0:0:1", "1::2", "::", ",,,", "0.5,1.5",
                         "-0.5:0.5:0.5"]),
        st.text(max_size=8),
    )


@FUZZ
@given(st.sampled_from(["--dq1", "--gain", "--t-max"]), grammar_values())
def test_fuzz_sweep_values(capsys, flag, values):
    os.environ["UNDERWALK_MAX_SWEEP_RUNS"] = "3"          # bounded budget: at most 3 runs per example
    try:
        with tempfile.TemporaryDirectory() as tmp:
            argv = ["sweep", "thesis-lagrange4", flag, values, "--out", str(Path(tmp) / "sw")]
            if flag != "--t-max":
                argv += ["--t-max", "0.02"]
            rc, out, err, dt = run(argv, capsys)
            line = check_outcome(argv, rc, out, err, dt)
            if rc == 2:
                assert flag in line or "argument" in line or "sweep" in line, line
                assert not (Path(tmp) / "sw" / "runs").exists() or flag == "--t-max"
            else:
                rows = (Path(tmp) / "sw" / "sweep.csv").read_text().splitlines()
                assert 2 <= len(rows) <= 4
    finally:
        del os.environ["UNDERWALK_MAX_SWEEP_RUNS"]


@FUZZ
@given(st.lists(st.sampled_from(["robot", "show", "parts", "cache", "info", "check", "compare", "sweep", "--help",
                                 "-h", "--latex", "--numeric", "--file", "four-link-ctu", "acrobot", "nope",
                                 "--q1-end", "0.3", "-0.3", "nan", "thesis-lagrange4", "--bogus", ""]),
                max_size=5))
def test_fuzz_other_commands(capsys, words):
    argv = [w for w in words if w not in ("compare", "sweep", "clear")]     # (no long runs, no cache clearing)
    if argv[:1] == ["check"] and len(argv) > 1 and argv[1] not in ("thesis-lagrange4", "nope"):
        argv = argv[:1]
    rc, out, err, dt = run(argv, capsys)
    check_outcome(argv, rc, out, err, dt, allowed=(0, 1, 2))


WALK_FLAGS = {
    "walk": ["--slope", "--mu", "--dq1", "--gain", "--rate", "--delay", "--quantization", "--noise", "--velocity",
             "--max-torque", "--plant-error", "--seed"],
    "gait": ["--slope", "--dq1", "--gain", "--tol", "--basin", "--basin-span", "--basin-steps"],
    "export": ["--gain", "--phase", "--max-torque", "--margin", "--singular-tol"],
}
WALK_VALUES = ["-1", "0", "1e308", "nan", "inf", "abc", "1e-300", "0.5", "2", "100", "-0.3", "1000000000000", "3"]


@st.composite
def walking_argv(draw):
    cmd = draw(st.sampled_from(sorted(WALK_FLAGS)))
    argv = [cmd, draw(st.sampled_from(["thesis-lagrange4", "compass-gait"]))]
    if cmd == "walk":
        argv += ["--steps", draw(st.sampled_from(["1", "2", "-1", "1e9", "x"]))]
    if cmd == "gait":
        argv += ["--max-iter", "3"]                   # (a bounded Newton budget per example)
    for flag in draw(st.lists(st.sampled_from(WALK_FLAGS[cmd]), max_size=3, unique=True)):
        argv += [flag, draw(st.one_of(st.sampled_from(WALK_VALUES), numbers(-1.0, 2.0)))]
    return argv


@settings(FUZZ, max_examples=max(3, N // 3))
@given(walking_argv())
def test_fuzz_walking_commands(capsys, argv):
    # walk / gait / export: fewer examples (a walk of two steps takes up to a second)
    with tempfile.TemporaryDirectory() as tmp:
        if argv[0] == "export":
            argv = [*argv, "--out", str(Path(tmp) / "c")]
        rc, out, err, dt = run(argv, capsys)
        check_outcome(argv, rc, out, err, dt, allowed=(0, 1, 2))
