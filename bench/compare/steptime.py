"""One thesis step's compiled integration (DP5 at gains 100 and 1000, DOP853 at 1000) and the closed loop.

Each figure is the least of many timings (the VM's speed drifts; the least is the run it disturbed least).
Prints one line; ``ab.py steptime.py`` alternates it between two trees.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np


def least(fn, n: int) -> float:
    best = float("inf")
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))   # bench/, for bench_step
    from bench_step import compiled_rhs_time

    from underwalk.hybrid import PhaseSimulator, Settings, stop_guards
    from underwalk.scenario import load_scenario
    from underwalk.sim.simulate import Gains, Simulator, StopRule

    sc = load_scenario("thesis-lagrange4")
    model, cset = sc.robot(), sc.constraints()
    q0, dq0 = np.array(sc.data["initial"]["q"]), np.array(sc.data["initial"]["dq"])
    x0 = np.r_[q0, dq0]
    stop = StopRule(**sc.data["stop"])
    sim = Simulator(model, cset, Gains.thesis(100.0), stop, t_max=0.25)
    sim1k = Simulator(model, cset, Gains.thesis(1000.0), stop, t_max=0.25)
    ph8 = PhaseSimulator(model, sim1k.controller, stop_guards(model, stop),
                         Settings(rtol=1e-9, atol=1e-9, method="DOP853"))
    X = np.ascontiguousarray(sim.phase.run(q0, dq0, 0.25).x.T)
    rows = []
    for _ in range(3):
        rows.append((least(lambda: sim.integrate(x0), 300), least(lambda: sim1k.integrate(x0), 100),
                     least(lambda: ph8.integrate(x0, 0.0, 0.25), 100), compiled_rhs_time(sim.phase, X)))
    r = np.min(np.array(rows), axis=0)
    print(f"step DP5 gain 100 {r[0] * 1e3:.4f} ms, DP5 gain 1000 {r[1] * 1e3:.4f} ms,"
          f" DOP853 gain 1000 {r[2] * 1e3:.4f} ms; closed loop {r[3] * 1e6:.4f} us")


if __name__ == "__main__":
    main()
