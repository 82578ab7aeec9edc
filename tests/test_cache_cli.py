"""Generated-code cache across processes, and the CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from underwalk.cli.main import main

PROBE = """
import json, sys
import underwalk.robots as r
m = r.four_link_ctu()
import numpy as np
a = m.forward_dynamics(np.array([0.1, 3.0, -0.2, 0.2]), np.zeros(4), np.zeros(3))
print(json.dumps({"generated": m.generated, "sympy": "sympy" in sys.modules, "a": a.tolist()}))
"""


def test_second_process_loads_from_cache_without_sympy(tmp_path):
    env = dict(os.environ, UNDERWALK_CACHE_DIR=str(tmp_path))
    runs = [json.loads(subprocess.run([sys.executable, "-c", PROBE], env=env, check=True,
                                      capture_output=True, text=True).stdout) for _ in range(2)]
    # the kernels are printed from the chain structure: not even a cold start needs SymPy
    assert runs[0]["generated"] and not runs[0]["sympy"]
    assert not runs[1]["generated"] and not runs[1]["sympy"]
    assert runs[0]["a"] == runs[1]["a"]
    assert len(list(tmp_path.glob("underwalk_gen_*.py"))) == 1


def test_robot_show_latex(capsys):
    assert main(["robot", "show", "four-link-ctu", "--latex"]) == 0
    out = capsys.readouterr().out
    assert "0.2645" in out and "19.6306" in out and "68.7128" in out
    assert r"D(q) = \left[\begin{matrix}" in out
    assert r"\cos{\left(q_{2} + q_{3} + q_{4} \right)}" in out
    assert "G(q) =" in out and r"C(q,\dot{q}) =" in out


def test_robot_show_numeric(capsys):
    assert main(["robot", "show", "acrobot", "--latex", "--numeric"]) == 0
    out = capsys.readouterr().out
    assert "l_{1}" not in out.split("D(q) =")[1].split("\n")[0]


def test_robot_parts(capsys):
    assert main(["robot", "parts", "four-link-ctu"]) == 0
    out = capsys.readouterr().out
    assert "COM 20.1497 cm from the foot" in out and "MOI about COM 68.7128 kg cm^2" in out


def test_cli_errors(capsys):
    assert main(["robot", "show", "bogus"]) == 2
    assert "unknown robot 'bogus'" in capsys.readouterr().err
    assert main(["robot", "frobnicate"]) == 2
    assert "invalid choice: 'frobnicate'" in capsys.readouterr().err


def test_cache_command(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("UNDERWALK_CACHE_DIR", str(tmp_path))
    (tmp_path / "underwalk_gen_0000.py").write_text("# stale\n")
    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert "1 generated modules" in out
    assert "DAMAGED: no content hash" in out          # not written by the generator: reported, not trusted
    assert main(["cache", "clear"]) == 0
    assert not list(tmp_path.glob("underwalk_*.py"))
