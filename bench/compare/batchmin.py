"""The compiled batch of bench_batch.py's grid (302 prepared runs, DP5 and DOP853), the least of 8 timings.

Run it with ``NUMBA_NUM_THREADS=1`` to leave the threads' scaling (and the other tenants of the VM) out;
``ab.py batchmin.py`` does. Prints one line of steps per second.
"""

from __future__ import annotations

import time

import numpy as np


def main() -> None:
    from underwalk.scenario import load_scenario
    from underwalk.studies.batch import prepare_points, run_batch, run_prepared

    sc = load_scenario("thesis-lagrange4")
    points = [{"dq1": float(d), "gain": g} for g in (100.0, 1000.0) for d in np.linspace(0.5, 2.0, 151)]
    points8 = [dict(p, **{"run.method": "DOP853"}) for p in points]
    run_batch(sc, points[:2])                      # compile or load both batches
    run_batch(sc, points8[:2])
    p5, p8 = prepare_points(sc, points), prepare_points(sc, points8)
    b5 = b8 = float("inf")
    for _ in range(8):
        t0 = time.perf_counter()
        run_prepared(p5)
        b5 = min(b5, time.perf_counter() - t0)
        t0 = time.perf_counter()
        run_prepared(p8)
        b8 = min(b8, time.perf_counter() - t0)
    print(f"prepared batch DP5 {len(points) / b5:.0f}, DOP853 {len(points) / b8:.0f} steps/s")


if __name__ == "__main__":
    main()
