"""Scenario files and the simulate / reproduce commands."""

from __future__ import annotations

import json

import numpy as np
import pytest

from underwalk.cli.main import main
from underwalk.errors import ConfigError
from underwalk.scenario import load_scenario, scenario_names
from underwalk.sim.io import load_trajectory

THESIS = ["thesis-acrobot", "thesis-lagrange", "thesis-lagrange4", "thesis-regression"]


def test_shipped_scenarios():
    assert set(THESIS) <= set(scenario_names())


@pytest.mark.parametrize("name", THESIS)
def test_scenarios_round_trip(tmp_path, name):
    sc = load_scenario(name)
    p = tmp_path / f"{name}.toml"
    p.write_text(sc.to_toml())
    again = load_scenario(p)
    assert again.data == sc.data
    a, b = sc.run(), again.run()
    assert a.status == b.status and np.array_equal(a.x, b.x)


BAD = [
    ("[scenario]\nname = 'x'\ncolour = 'red'\n[constraints]\npreset = 'lagrange4'\n", r"unknown key scenario.colour"),
    ("[scenario]\nname = 'x'\n[constraints]\npreset = 'lagrange4'\n[initial]\nq = [1, 'a', 0, 0]\n",
     r"initial.q\[1\] = 'a': must be a finite number, not a str"),
    ("[constraints]\npreset = 'lagrange4'\n[control]\ngain = 'high'\n", r"control.gain = 'high': must be a finite number"),
    ("[constraints]\npreset = 'lagrange4'\n[stop]\nfoot_strike = 1\n", r"stop.foot_strike = 1: must be a bool"),
    ("[constraints]\npreset = 'lagrange4'\n[bogus]\nx = 1\n", r"unknown table \[bogus\]"),
    ("[constraints.q2]\nkind = 'magic'\n", r"constraints.q2.kind = 'magic'"),
    ("[constraints.q2]\nkind = 'lagrange'\npoints = [[0, 1], [1, 2]]\nextra = 3\n", r"unknown key constraints.q2.extra"),
    ("[scenario]\nname = 'x'\n", r"\[constraints\] is missing"),
    ("[constraints\n", r"not valid TOML"),
]


@pytest.mark.parametrize("text, match", BAD)
def test_bad_scenario_files_name_file_and_key(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match) as info:
        load_scenario(p)
    assert str(p) in str(info.value)


def test_bad_values_found_when_running(tmp_path):
    base = load_scenario("thesis-lagrange4").data
    sc = load_scenario("thesis-lagrange4").with_changes(initial={"q": [0.0, 3.0]})
    with pytest.raises(ConfigError, match="initial.q has 2 entries"):
        sc.run()
    with pytest.raises(ConfigError, match="stop.scuff = 'sometimes'"):      # found when the tables change
        load_scenario("thesis-lagrange4").with_changes(stop={"scuff": "sometimes"})
    with pytest.raises(ConfigError, match="unknown scenario 'nope'"):
        load_scenario("nope")
    assert base["constraints"]["preset"] == "lagrange4"


def test_custom_constraints_from_file(tmp_path):
    p = tmp_path / "mine.toml"
    text = load_scenario("thesis-lagrange4").to_toml().replace('preset = "lagrange4"', "")
    text += """
[constraints.q2]
kind = "lagrange"
points = [[-0.1213, 3.6025], [0.0, 3.0], [0.2, 2.8], [0.339, 2.6787]]
[constraints.q3]
kind = "lagrange"
points = [[-0.1213, -0.2], [0.0, -0.0475], [0.15, -0.15], [0.339, -0.2]]
[constraints.q4]
kind = "lagrange"
points = [[-0.1213, 0.2], [0.0, 0.3525], [0.15, 0.25], [0.339, 0.2]]
"""
    p.write_text(text)
    mine = load_scenario(p).run()
    ref = load_scenario("thesis-lagrange4").run()
    assert mine.status == ref.status == "foot_strike"
    assert mine.t_end == pytest.approx(ref.t_end, abs=1e-9)


def test_simulate_json(capsys):
    assert main(["simulate", "thesis-lagrange4", "--json", "--repeat", "3"]) == 0
    s = json.loads(capsys.readouterr().out)
    for key in ("status", "message", "t_end", "step_length", "min_clearance", "misalignment",
                "peak_torque", "effort", "wall_time_s"):
        assert key in s
    assert s["status"] == "foot_strike" and s["repeat"] == 3 and s["wall_time_s"] > 0


def test_simulate_overrides_and_out(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "thesis-lagrange", "--dq1", "1.4", "--gain", "1000", "--t-max", "0.3",
                 "--out", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["label"] == "thesis-lagrange dq1=1.4 gain=1000" and s["status"] == "scuff"
    tr = load_trajectory(out / "trajectory.npz")
    n = tr["t"].size
    assert tr["q"].shape == (4, n) and tr["dq"].shape == (4, n) and tr["tau"].shape == (3, n)
    csv = (out / "trajectory.csv").read_text().splitlines()
    assert csv[0].startswith("t,q1,q2,q3,q4,dq1") and len(csv) == n + 1
    for f in ("angles.png", "velocities.png", "torques.png", "tracking.png", "steps.png", "step.gif",
              "summary.json"):
        assert (out / f).stat().st_size > 0
    # a failed step keeps what it computed
    assert json.loads((out / "summary.json").read_text())["status"] == "scuff"


def test_simulate_no_strike_and_poles(capsys):
    assert main(["simulate", "thesis-lagrange", "--no-strike", "--t-max", "1.0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["status"] == "diverged"
    assert main(["simulate", "thesis-lagrange4", "--omega", "60", "--json"]) == 0
    assert "omega=60" in json.loads(capsys.readouterr().out)["label"]


def test_simulate_bad_file(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text("[constraints]\npreset = 'lagrange4'\n[run]\nt_max = -1.0\n")
    assert main(["simulate", str(p)]) == 2
    err = capsys.readouterr().err
    assert "t_max = -1.0" in err and str(p) in err


def test_reproduce_writes_report_and_resumes(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "rep"
    assert main(["reproduce", "--out", "rep", "--no-animation"]) == 0      # relative, as in the README
    md = (out / "report.md").read_text()
    assert "](figures/sweep_t_end.png)" in md
    assert "The thesis's observations against underwalk" in md
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 10
    obs = json.loads((out / "observations.json").read_text())
    assert len(obs) >= 12 and all(o["agrees"] for o in obs if "Lagrange 4 points" in o["where"])
    from underwalk.studies.db import StudyDB

    with StudyDB(out / "study.sqlite", create=False) as db:
        n_runs = len(db)
        assert n_runs > 50
        # an interrupted sweep resumes: remove some runs and run again
        assert db.delete(sorted(db.keys())[:5]) == 5
    capsys.readouterr()
    assert main(["reproduce", "--out", str(out), "--no-animation"]) == 0
    assert f"resumed {n_runs - 5} of {n_runs}" in capsys.readouterr().out


def test_check_command(capsys):
    assert main(["check", "thesis-lagrange"]) == 1          # the figure 4.19 problem, found before simulating
    out = capsys.readouterr().out
    assert "below ground" in out and "scuff" in out
    assert main(["check", "thesis-lagrange4"]) == 0
    assert "problems: none" in capsys.readouterr().out


def test_embedding_scenario(tmp_path, capsys):
    out = tmp_path / "emb"
    assert main(["simulate", "thesis-embedding", "--json", "--out", str(out), "--no-figures"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["status"] == "foot_strike" and s["step_length"] > 0.2
    for key in ("status", "message", "t_end", "step_length", "min_clearance", "misalignment",
                "peak_torque", "effort", "wall_time_s"):
        assert key in s
    tr = load_trajectory(out / "trajectory.npz")
    assert tr["q"].shape == (4, tr["t"].size)
    assert main(["simulate", "thesis-embedding", "--gain", "100"]) == 2
    assert "does not apply to the embedding" in capsys.readouterr().err


def test_embedding_scenario_rejects_constraints(tmp_path):
    p = tmp_path / "e.toml"
    p.write_text("[scenario]\nmethod = 'embedding'\n[constraints]\npreset = 'lagrange4'\n")
    with pytest.raises(ConfigError, match="does not apply to method = 'embedding'"):
        load_scenario(p)
    p.write_text("[scenario]\nmethod = 'walking'\n")
    with pytest.raises(ConfigError, match="scenario.method = 'walking'"):
        load_scenario(p)


def test_compare_command(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "--out", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert len(s["table"]) == 2 and all(r["status"] == "foot_strike" for r in s["table"])
    assert s["statements"][0]["agrees"]                 # both methods walk the step from the same state
    for f in ("compare_q12.png", "compare_q34.png", "compare_dq12.png", "compare_dq34.png", "compare_steps.png"):
        assert (out / "figures" / f).stat().st_size > 0
    assert (out / "comparison.html").exists()
    a = load_trajectory(out / "three_constraints" / "trajectory.npz")
    b = load_trajectory(out / "embedding" / "trajectory.npz")
    np.testing.assert_allclose(a["q"][:, 0], b["q"][:, 0])
    np.testing.assert_allclose(a["dq"][:, 0], b["dq"][:, 0])


def test_refit_preset_runs():
    sc = load_scenario("thesis-lagrange4").with_changes(constraints={"preset": "embedding-refit"})
    res = sc.run()
    assert res.status in ("foot_strike", "scuff", "fall", "time_limit")
    assert sc.constraints().name == "embedding-refit"


def test_sweep_command_resumes_and_notices_edited_files(tmp_path, capsys):
    sc = tmp_path / "mine.toml"
    sc.write_text(load_scenario("thesis-lagrange4").to_toml())
    out = tmp_path / "sw"
    args = ["sweep", str(sc), "--dq1", "1:1.5:0.5", "--gain", "100,1000", "--out", str(out)]
    assert main(args) == 0
    rows = (out / "sweep.csv").read_text().splitlines()
    head = rows[0].split(",")
    assert len(rows) == 5 and {"dq1", "gain", "status", "step_length"} <= set(head)
    capsys.readouterr()
    assert main(args) == 0
    assert "resumed 4 of 4" in capsys.readouterr().out
    sc.write_text(sc.read_text().replace("t_max = 0.25", "t_max = 0.05"))     # edited: rerun, not resumed
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "resumed" not in text and "time_limit" in text
    assert main(["sweep", str(sc), "--dq1", "1;2"]) == 2


def test_command_registry_catches_a_missing_module():
    from underwalk.cli import main as cli_main

    cli_main._check_command_modules(cli_main.COMMANDS)          # every listed module exists
    with pytest.raises(ImportError, match="'no_such_command'"):
        cli_main._check_command_modules(["no_such_command"])
    helptext = cli_main.build_parser().format_help()
    for name in cli_main.COMMANDS:                               # and each registered a subcommand
        assert name.replace("_", "-") in helptext


# ---------------------------------------------------------------------------- issue 13: hostile input

L4 = load_scenario("thesis-lagrange4").to_toml()


def _err(capsys):
    """stderr of the last command: exactly one line, no traceback."""
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1, err
    return err


@pytest.mark.parametrize("make, match", [
    (lambda p: p.mkdir(), "is a directory, not a scenario file"),
    (lambda p: p.write_bytes(bytes(range(256))), "holds NUL bytes"),
    (lambda p: p.write_text(L4, encoding="utf-16"), "holds NUL bytes"),
    (lambda p: p.write_bytes(b"[scenario]\nname = '\xff\xfe'\n"), "is not UTF-8 text"),
    (lambda p: (p.with_name("b").symlink_to(p), p.symlink_to(p.with_name("b"))), "Too many levels of symbolic links"),
    (lambda p: __import__("os").mkfifo(p), "is a FIFO, not a regular scenario file"),
    (lambda p: p.write_text("[initial]\nq = " + "[" * 50_000 + "]" * 50_000 + "\n"), "nested too deeply"),
    (lambda p: p.write_text(L4.replace("gain = 100.0", "gain = 1" + "0" * 400)),
     r"control.gain = <an integer of about 401 digits>: too large for a float"),
    (lambda p: p.write_text("x" * (1 << 20) + "\n"), r"has 1048577 bytes, more than the bound of 1048576"),
])
def test_unreadable_scenario_files_one_line(tmp_path, capsys, make, match):
    p = tmp_path / "s.toml"
    make(p)
    assert main(["simulate", str(p)]) == 2
    err = _err(capsys)
    assert str(p) in err
    assert __import__("re").search(match, err), err


def test_device_is_not_read(capsys):
    assert main(["simulate", "/dev/zero"]) == 2
    assert "/dev/zero: is a device" in _err(capsys)


@pytest.mark.parametrize("edit, match", [
    (lambda t: t[:t.index("[initial]")] + t[t.index("[control]"):], r"\[initial\] is missing"),
    (lambda t: t.replace("gain = 100.0", "gain = 100.0\nomega = 20.0"), "control.omega conflicts with control.gain"),
    (lambda t: t.replace("gain = 100.0", "zeta = 0.5"), "control.zeta = 0.5 is given without control.omega"),
    (lambda t: t.replace("gain = 100.0", "k1 = [100.0]"), "control.k1 is given without control.k2"),
    (lambda t: t + '\n[constraints.q2]\nkind = "constant"\nvalue = 3.0\n',
     r"constraints.preset conflicts with the table \[constraints.q2\]"),
    (lambda t: t.replace('preset = "lagrange4"', "") + '\n[constraints.q2]\nkind = "lagrange"\n',
     r"constraints.q2.points is missing"),
    (lambda t: t.replace("strike_distance = 0.05", "strike_distance = -0.05"), r"stop.strike_distance = -0.05 m"),
    (lambda t: t.replace("strike_distance = 0.05", "strike_distance = nan"), r"stop.strike_distance = nan"),
    (lambda t: t.replace("foot_strike = true", 'foot_strike = "no"'), r"stop.foot_strike = 'no': must be a bool"),
    (lambda t: t.replace("t_max = 0.25", "t_max = 0.25\nmax_step = 1e-300"), r"needs at least 2.5e\+299 steps"),
    (lambda t: t.replace("t_max = 0.25", "t_max = 0.25\nrtol = 1e-300"), r"run.rtol = 1e-300: must be >= 2.2"),
    (lambda t: t.replace("gain = 100.0", "gain = 1e308"), r"control.gain = 1e\+308 is above the bound gain"),
    (lambda t: t.replace("1.5,", "1e308,", 1), r"initial.dq\[0\] = 1e\+308 rad/s is above stop.max_velocity"),
])
def test_meaningless_scenarios_are_errors(tmp_path, capsys, edit, match):
    p = tmp_path / "s.toml"
    p.write_text(edit(L4))
    assert main(["simulate", str(p)]) == 2
    err = _err(capsys)
    assert str(p) in err and __import__("re").search(match, err), err


@pytest.mark.parametrize("argv, match", [
    (["--zeta", "0.5"], "--zeta = 0.5 is given without --omega"),
    (["--omega", "60", "--gain", "100"], "--omega conflicts with --gain"),
    (["--repeat", "1000000000000"], r"--repeat = 1000000000000 is above the bound repeat = 10000.*UNDERWALK_MAX_REPEAT"),
    (["--repeat", "10**12"], r"argument --repeat: invalid int value: '10\*\*12'"),
    (["--repeat", "0"], "--repeat = 0: must be >= 1"),
    (["--dq1", "nan"], "--dq1 = nan: must be finite"),
    (["--gain", "1e308"], r"--gain = 1e\+308 is above the bound gain"),
    (["--t-max", "-1"], r"--t-max = -1.0 s: must be > 0"),
    (["--no-figures"], "--no-figures applies only with --out"),
])
def test_cli_conflicts_and_bounds(capsys, argv, match):
    assert main(["simulate", "thesis-lagrange4", *argv]) == 2
    assert __import__("re").search(match, _err(capsys))


def test_cli_embedding_rejects_three_constraint_options(capsys):
    assert main(["simulate", "thesis-embedding", "--omega", "60"]) == 2
    assert "--omega does not apply to" in _err(capsys)
    assert main(["sweep", "thesis-embedding", "--gain", "100,200"]) == 2
    assert "--gain gain=100: [control] does not apply to method = 'embedding'" in _err(capsys)


def test_negative_values_need_no_equals_sign(capsys):
    assert main(["simulate", "thesis-lagrange4", "--dq1", "-0.3", "--t-max", "0.01", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["label"] == "thesis-lagrange4 dq1=-0.3 gain=100"


@pytest.mark.parametrize("values, match", [
    ("0:1:1e-300", r"--dq1 dq1=0:1:1e-300: 1e\+300 values is above the bound sweep_runs = 1e\+06"),
    ("0:1e9:1", r"1e\+09 values is above the bound sweep_runs"),
    ("0:1:0", r"step = 0 must be > 0"),
    ("1:0:0.1", r"hi = 0 is below lo = 1"),
    ("0:inf:1", r"--dq1 dq1=0:inf:1: 'inf': values must be finite"),
    ("1,nan", r"'nan': values must be finite"),
    ("__import__('os')", "give numbers separated by commas"),
])
def test_sweep_values_bounded_before_anything_runs(tmp_path, capsys, values, match):
    assert main(["sweep", "thesis-lagrange4", "--dq1", values, "--out", str(tmp_path / "sw")]) == 2
    assert __import__("re").search(match, _err(capsys))
    assert not (tmp_path / "sw").exists()                  # nothing was started


def test_help_has_no_markup(capsys):
    from underwalk.cli.main import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name in [None, *sub.choices]:
        assert main(["--help"] if name is None else [name, "--help"]) == 0
        text = capsys.readouterr().out
        assert "usage:" in text
        for markup in ("``", ":data:", ":func:", ":class:", ":mod:", ":meth:"):
            assert markup not in text, (name, markup)


def _a_file(p):
    p.write_text("x")
    return p


def _under_a_file(p):
    _a_file(p)
    return p / "sub"


@pytest.mark.parametrize("make, match", [
    (_a_file, "exists and is not a directory"),
    (_under_a_file, "Not a directory"),
    (lambda p: p / "/".join(["d" * 200] * 25), "the path is too long"),
])
def test_out_checked_before_any_work(tmp_path, capsys, monkeypatch, make, match):
    from underwalk.scenario import Scenario

    def no_work(*a, **k):
        raise AssertionError("the simulation ran before --out was checked")

    monkeypatch.setattr(Scenario, "prepare", no_work)
    out = make(tmp_path / "o")
    for cmd in (["simulate", "thesis-lagrange4"], ["sweep", "thesis-lagrange4", "--dq1", "1"]):
        assert main([*cmd, "--out", str(out)]) == 2
        assert match in _err(capsys)


def test_sweep_refuses_a_foreign_database_and_keeps_what_a_failed_sweep_finished(tmp_path, capsys, monkeypatch):
    out = tmp_path / "sw"
    out.mkdir()
    (out / "study.sqlite").write_text("not a database")
    assert main(["sweep", "thesis-lagrange4", "--dq1", "1", "--t-max", "0.05", "--out", str(out)]) == 2
    assert "study.sqlite" in _err(capsys)
    assert (out / "study.sqlite").read_text() == "not a database"          # nothing overwritten
    # a sweep that fails in its second chunk keeps the first chunk's runs (one transaction per chunk)
    from underwalk.studies import batch as S
    from underwalk.studies.db import StudyDB

    real, calls = S.run_prepared, []

    def failing(*a):
        calls.append(a)
        if len(calls) == 2:
            raise RuntimeError("stop here")
        return real(*a)

    monkeypatch.setattr(S, "run_prepared", failing)
    out2 = tmp_path / "sw2"
    args = ["sweep", "thesis-lagrange4", "--dq1", "0.5,1,1.5,2", "--t-max", "0.05", "--chunk", "2", "--out", str(out2)]
    assert main(args) == 3
    assert len(StudyDB(out2 / "study.sqlite", create=False)) == 2
    monkeypatch.setattr(S, "run_prepared", real)
    capsys.readouterr()
    assert main(args) == 0
    assert "resumed 2 of 4" in capsys.readouterr().out
    assert len(StudyDB(out2 / "study.sqlite", create=False)) == 4


def test_resume_key_covers_robot_parts_and_constraints(tmp_path, monkeypatch):
    from underwalk.report.reproduce import RunSpec
    from underwalk.robots import parts
    from underwalk.studies import keys

    p = tmp_path / "s.toml"
    p.write_text(L4)
    spec = RunSpec(str(p), 1.5, 100.0)
    k0 = spec.key()
    assert RunSpec(str(p), 1.5, 100.0).key() == k0                    # deterministic
    p.write_text(L4.replace('robot = "four-link-ctu"', 'robot = "four-link-ideal"'))
    k_robot = spec.key()
    p.write_text(L4.replace('preset = "lagrange4"', 'preset = "lagrange"'))
    k_cons = spec.key()
    p.write_text(L4 + "\n# a comment changes no value\n")
    assert spec.key() == k0
    edited = tmp_path / "ctu.toml"
    edited.write_text(parts.ctu_parts_path().read_text().replace("mass = 0.151", "mass = 0.251"))
    monkeypatch.setattr(parts, "ctu_parts_path", lambda: edited)
    keys._FINGERPRINTS.clear()
    k_parts = spec.key()
    assert len({k0, k_robot, k_cons, k_parts}) == 4


def test_concurrent_sweeps_into_one_folder_keep_every_row(tmp_path):
    import os
    import subprocess
    import sys

    out = tmp_path / "sw"
    env = dict(os.environ)
    cmd = [sys.executable, "-m", "underwalk", "sweep", "thesis-lagrange4", "--t-max", "0.05", "--out", str(out)]
    procs = [subprocess.Popen([*cmd, "--dq1", v], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for v in ("0.5,1.0,1.5", "0.6,1.1,1.6")]
    results = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], results
    rows = (out / "sweep.csv").read_text().splitlines()
    assert len(rows) == 7                                             # header + 3 + 3: nobody's rows lost
    import csv

    dq1 = sorted(float(r["dq1"]) for r in csv.DictReader(rows))
    assert dq1 == [0.5, 0.6, 1.0, 1.1, 1.5, 1.6]


def test_a_run_that_ends_at_its_first_sample_is_saved(tmp_path, capsys):
    out = tmp_path / "one"
    assert main(["simulate", "thesis-lagrange4", "--t-max", "1e-300", "--out", str(out), "--json"]) == 0
    cap = capsys.readouterr()
    s = json.loads(cap.out)
    assert s["t_end"] == 0.0 and "no figures" in cap.err
    tr = load_trajectory(out / "trajectory.npz")
    assert tr["t"].size == 1 and tr["q"].shape == (4, 1)
    assert json.loads((out / "summary.json").read_text())["status"] == s["status"]
