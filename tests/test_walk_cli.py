"""``underwalk walk``, ``underwalk gait`` and ``underwalk bifurcation`` through main(argv)."""

from __future__ import annotations

import json
import math

import numpy as np

from underwalk.cli.main import main


def _json(capsys):
    out = capsys.readouterr().out.strip().splitlines()
    return json.loads(out[-1])


def test_walk_json_and_files(tmp_path, capsys):
    assert main(["walk", "compass-gait", "--steps", "4", "--json", "--out", str(tmp_path), "--no-figures"]) == 0
    d = _json(capsys)
    assert d["status"] == "completed" and d["steps_completed"] == 4
    for s in d["steps"]:
        assert {"t_end", "step_length", "post_impact_q", "post_impact_dq"} <= set(s)
        assert s["step_length"] > 0.3          # the passive gait's steps are ~0.54 m long
    z = np.load(tmp_path / "trajectory.npz")
    for key in ("t", "q", "dq", "tau", "step", "stance_foot"):
        assert key in z
    n = z["t"].size
    assert z["q"].shape == (2, n) and z["tau"].shape == (1, n) and z["stance_foot"].shape == (2, n)
    assert np.all(np.diff(z["t"]) >= 0) and set(np.unique(z["step"])) == {0, 1, 2, 3}
    # the stance foot moves down the slope, one step length at a time
    xs = [z["stance_foot"][0, z["step"] == k][0] for k in range(4)]
    assert np.allclose(np.diff(xs), [d["steps"][k]["step_length"] * math.cos(0.0525) for k in range(3)], rtol=1e-9)
    rows = (tmp_path / "steps.csv").read_text().splitlines()
    assert len(rows) == 5 and rows[0].startswith("index,status")
    assert json.loads((tmp_path / "summary.json").read_text())["steps_completed"] == 4


def test_walk_bad_flag_is_one_message(capsys):
    assert main(["walk", "compass-gait", "--steps", "0"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--steps" in err[0] and "Traceback" not in err[0]


def test_gait_json(capsys, tmp_path):
    assert main(["gait", "compass-gait", "--json", "--out", str(tmp_path)]) == 0
    d = _json(capsys)
    assert d["status"] == "converged" and d["stable"] is True
    assert len(d["fixed_point"]["q"]) == 2 and len(d["fixed_point"]["dq"]) == 2
    assert all(len(m) == 2 for m in d["multipliers"])
    assert d["period"] > 0 and d["speed"] > 0 and d["step_length"] > 0
    assert (tmp_path / "fixed_point.json").exists() and (tmp_path / "multipliers.png").exists()


def test_bifurcation_files(tmp_path, capsys):
    assert main(["bifurcation", "compass-gait", "--param", "slope", "--range", "0.05:0.06:0.01",
                 "--transient", "5", "--record", "3", "--out", str(tmp_path)]) == 0
    d = json.loads((tmp_path / "bifurcation.json").read_text())
    assert d["params"] == [0.05, 0.06] and len(d["values"]) == 2 and len(d["values"][0]) == 3
    assert (tmp_path / "bifurcation.png").exists()


def test_bifurcation_summary_names_failures(tmp_path, capsys):
    # from the scenario's start the compass gait falls on a slope of 0.01 rad and walks period one on 0.05
    # (docs/walking.md: period one up to 0.0766 rad); the summary says which, not a bare 0
    assert main(["bifurcation", "compass-gait", "--param", "slope", "--range", "0.01,0.05",
                 "--transient", "20", "--record", "4", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "periods 0.01:fall, 0.05:1" in out


def test_gait_basin(tmp_path, capsys):
    assert main(["gait", "compass-gait", "--basin", "3", "--basin-span", "0.05", "--basin-steps", "3", "--json",
                 "--out", str(tmp_path)]) == 0
    d = _json(capsys)
    # a 3x3 box of +-0.05 rad/s around a stable gait whose basin is about +-0.1 rad/s wide in dq1 (docs): the
    # centre walks, so at least one of nine starts walks all its steps
    assert d["basin"]["fraction_walked"] >= 1 / 9 and d["basin"]["steps"] == 3
    assert (tmp_path / "basin.png").exists()
