"""Scenario files and the simulate / reproduce commands."""

from __future__ import annotations

import json

import numpy as np
import pytest

from underwalk.cli.main import main
from underwalk.errors import ConfigError
from underwalk.sim.io import load_trajectory
from underwalk.sim.scenario import load_scenario, scenario_names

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
    n_runs = len(list((out / "runs").glob("*.json")))
    assert n_runs > 50
    # an interrupted sweep resumes: remove some runs and run again
    for p in sorted((out / "runs").glob("*.json"))[:5]:
        p.unlink()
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
    assert len(rows) == 5 and rows[0].startswith("dq1,gain,t_max,status")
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
