"""The cold build: CPU seconds of a fresh process's first thesis run, with the model's kernels warm.

Copies the generated model module (and numba's cache of it) from ``UNDERWALK_CACHE_DIR`` into an empty
code cache, so that the run compiles the phase (controller, integrator, guards) and nothing else, then
runs ``Scenario.run`` there in a new process. Prints one line. Warm the cache first (any thesis run).
"""

from __future__ import annotations

from _fresh import run_with_model_only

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
    run_with_model_only(_CHILD, "cold.py")


if __name__ == "__main__":
    main()
