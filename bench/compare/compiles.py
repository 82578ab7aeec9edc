"""What numba compiles for a fresh phase, and how long each piece takes on its own.

Copies the model's generated module from ``UNDERWALK_CACHE_DIR`` into an empty code cache (so the model's
kernels are not part of it), then in a new process listens to numba's compile events
(``numba.core.event``, "numba:compile") during the first thesis run and then a first batch of two runs.
Prints, for each, the compiles sorted by their own CPU time (a function's time less its callees'), and their
count. A function that shows up twice was compiled for two argument types (a literal, a read-only array).
"""

from __future__ import annotations

from _fresh import run_with_model_only

_CHILD = r"""
import time
from numba.core import event
from underwalk.scenario import load_scenario
from underwalk.studies.batch import run_batch

stack, rows = [], []

class Listener(event.Listener):
    def on_start(self, ev):
        stack.append((ev.data["dispatcher"].py_func.__qualname__, time.process_time(), []))

    def on_end(self, ev):
        name, t0, kids = stack.pop()
        total = time.process_time() - t0
        if stack:
            stack[-1][2].append(total)
        rows.append((total - sum(kids), name))

event.register("numba:compile", Listener())
sc = load_scenario("thesis-lagrange4")
for what, go in (("first thesis run", sc.run), ("first batch", lambda: run_batch(sc, [{"dq1": 1.0}, {"dq1": 1.5}]))):
    rows.clear()
    t0 = time.process_time()
    go()
    print(f"{what}: {time.process_time() - t0:.2f} s CPU, {len(rows)} compiles")
    for own, name in sorted(rows, reverse=True)[:12]:
        print(f"  {own:6.2f} s  {name}")
"""


def main() -> None:
    run_with_model_only(_CHILD, "compiles.py")


if __name__ == "__main__":
    main()
