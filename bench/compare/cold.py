"""The cold build: CPU seconds of a fresh process's first thesis run, with the model's kernels warm.

Copies the generated model module (and numba's cache of it) from ``UNDERWALK_CACHE_DIR`` into an empty
code cache, so that the run compiles the phase (controller, integrator, guards) and nothing else, then
runs ``Scenario.run`` there in a new process. Prints one line. Warm the cache first (any thesis run).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

_CHILD = r"""
import time
t0 = time.process_time()
from underwalk.scenario import load_scenario
sc = load_scenario("thesis-lagrange4")
t1 = time.process_time()
r = sc.run()
t2 = time.process_time()
print(f"cold first thesis run {t2 - t1:.2f} s CPU (import and load {t1 - t0:.2f} s), {r.status}")
"""


def main() -> None:
    src = os.environ.get("UNDERWALK_CACHE_DIR")
    if not src or not any(Path(src).glob("underwalk_gen_*.py")):
        sys.exit("cold.py: set UNDERWALK_CACHE_DIR to a code cache that holds the model's module (run a thesis step)")
    with tempfile.TemporaryDirectory(prefix="underwalk-cold-") as d:
        (Path(d) / "__pycache__").mkdir()
        for f in Path(src).glob("underwalk_gen_*.py"):
            shutil.copy(f, d)
        for f in (Path(src) / "__pycache__").glob("underwalk_gen_*"):
            shutil.copy(f, Path(d) / "__pycache__")
        env = dict(os.environ, UNDERWALK_CACHE_DIR=d, MPLBACKEND="Agg")
        subprocess.run([sys.executable, "-c", _CHILD], env=env, check=True)


if __name__ == "__main__":
    main()
