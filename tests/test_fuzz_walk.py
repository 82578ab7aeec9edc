"""Fuzzing the walking commands (issues 7 and 13): ``walk``, ``gait``, ``bifurcation`` with generated flags.

The oracle of ``tests/test_fuzz_cli.py``: exit 0 with a valid result (every status in the vocabulary, every
number finite or null), exit 1 only for ``gait`` without a converged gait (with a status saying why), or exit 2
with exactly one error line; never a traceback; every call within its wall bound. Budget as there
(``UNDERWALK_FUZZ_EXAMPLES``).
"""

from __future__ import annotations

import json
import math

from hypothesis import given
from hypothesis import strategies as st
from test_fuzz_cli import FUZZ, check_outcome, numbers, run

from underwalk.hybrid.status import STATUSES, WALK_STATUSES

WALK_FLAGS = {
    "--steps": st.one_of(st.integers(-2, 4).map(str), st.sampled_from(["1e9", "99999999999", "2.5", "x", ""])),
    "--slope": numbers(0.0, 0.08),
    "--mu": numbers(0.05, 2.0),
    "--dq1": numbers(-1.0, 3.0),
    "--gain": numbers(0.0, 500.0),
}


def _finite_or_none(v):
    return v is None or (isinstance(v, (int, float)) and math.isfinite(v))


@st.composite
def walk_argv(draw):
    scenario = draw(st.sampled_from(["compass-gait", "thesis-lagrange4", "thesis-embedding", "thesis-acrobot",
                                     "nope"]))
    argv = ["walk", scenario, "--json"]
    for flag in draw(st.lists(st.sampled_from(sorted(WALK_FLAGS)), max_size=3, unique=True)):
        argv += [flag, draw(WALK_FLAGS[flag])]
    if "--steps" not in argv:
        argv += ["--steps", "2"]            # keeps every call short
    return argv


@FUZZ
@given(walk_argv())
def test_fuzz_walk_flags(capsys, argv):
    rc, out, err, dt = run(argv, capsys)
    check_outcome(argv, rc, out, err, dt)
    if rc == 0:
        d = json.loads(out)
        assert d["status"] in STATUSES or d["status"] in WALK_STATUSES
        assert 0 <= d["steps_completed"] <= d["steps_requested"]
        for s in d["steps"]:
            assert s["status"] in STATUSES
            for key in ("duration", "step_length", "speed", "impact_loss", "work"):
                assert _finite_or_none(s[key]), (key, s[key])


GAIT_FLAGS = {
    "--tol": numbers(1e-12, 1e-6),
    "--max-iter": st.one_of(st.integers(-1, 40).map(str), st.sampled_from(["1e9", "x"])),
    "--slope": numbers(0.03, 0.07),
    "--dq1": numbers(0.0, 2.0),
    "--basin-span": numbers(0.01, 0.3),
}


@FUZZ
@given(st.lists(st.sampled_from(sorted(GAIT_FLAGS)), max_size=2, unique=True), st.data())
def test_fuzz_gait_flags(capsys, flags, data):
    argv = ["gait", "compass-gait", "--json"]
    for flag in flags:
        argv += [flag, data.draw(GAIT_FLAGS[flag])]
    rc, out, err, dt = run(argv, capsys)
    check_outcome(argv, rc, out, err, dt, allowed=(0, 1, 2))
    if rc in (0, 1):
        d = json.loads(out)
        assert (rc == 0) == (d["status"] == "converged")
        if rc == 0:
            assert all(math.isfinite(v) for v in d["fixed_point"]["q"] + d["fixed_point"]["dq"])
            assert isinstance(d["stable"], bool)


@FUZZ
@given(st.sampled_from(["slope", "mu", "dq1", "gain", "x", ""]),
       st.sampled_from(["0.05:0.06:0.01", "0.05", "0.06,0.05", "0:1:1e-12", "1:0:0.1", "nan", "0.05:0.06:0"]),
       st.sampled_from(["0", "2", "-1", "x", "100000000"]))
def test_fuzz_bifurcation_flags(capsys, tmp_path_factory, param, rng, transient):
    out_dir = tmp_path_factory.mktemp("bif")
    argv = ["bifurcation", "compass-gait", "--param", param, "--range", rng, "--transient", transient, "--record", "2",
            "--out", str(out_dir)]
    rc, out, err, dt = run(argv, capsys)
    check_outcome(argv, rc, out, err, dt)
    if rc == 0:
        d = json.loads((out_dir / "bifurcation.json").read_text())
        assert len(d["params"]) == len(d["values"])
