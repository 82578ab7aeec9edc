"""Benchmark: the passive compass gait walking 1,000 steps in one call.

Compares, in the same run:

* baseline: the independent compass gait of ``tests/compass_gait_reference.py``
  (closed-form model and impact map, ``scipy.integrate.solve_ivp`` RK45 with a
  terminal heel-strike event, rtol 1e-9), timed per step over 20 steps;
* underwalk ``Walker.run`` (compiled phases, impact map, relabeling, stance and
  impact checks, the whole trajectory kept), 1,000 steps in one call, with the
  scenario's settings (DP5, max_step 0.01 s) and with DOP853 and max_step 0.05 s.

Both start from the textbook's state on the 0.0525 rad slope and converge to the
same gait (the tests check it). Run: ``python bench/bench_walk.py [--json]``.
Target (issue 7): 1,000 steps well under a second.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--steps", type=int, default=1000)
    args = ap.parse_args(argv)
    from compass_gait_reference import START, CompassGait

    import underwalk as uw
    from underwalk.control import Passive
    from underwalk.hybrid import Settings
    from underwalk.hybrid.walk import Walker
    from underwalk.sim import StopRule

    ref = CompassGait()
    ref.walk(START, 2)
    t0 = time.perf_counter()
    xs, status = ref.walk(START, 20)
    t_ref = (time.perf_counter() - t0) / (len(xs) - 1)

    cg = uw.robots.compass_gait()
    stop = StopRule(strike_distance=0.05, scuff="ignore", hip_min=0.5)
    q0, dq0 = np.array([0.0, math.pi]), np.array([0.4, -2.4])
    rows = [{"what": "baseline: solve_ivp RK45 + closed-form impact (per step, 20 steps)", "seconds_per_step": t_ref,
             "steps": len(xs) - 1}]
    for label, settings in (("underwalk Walker.run, DP5, max_step 0.01 s", Settings(max_step=0.01)),
                            ("underwalk Walker.run, DOP853, max_step 0.05 s", Settings(max_step=0.05, method="DOP853"))):
        w = Walker(cg, Passive(cg), stop, settings, slope=ref.slope, mu=1.0)
        w.run(q0, dq0, 3)
        best = math.inf
        for _ in range(3):
            t0 = time.perf_counter()
            res = w.run(q0, dq0, args.steps)
            best = min(best, time.perf_counter() - t0)
        rows.append({"what": label, "seconds": best, "seconds_per_step": best / args.steps,
                     "steps": res.steps_completed, "status": res.status, "samples": int(res.t.size)})
    for r in rows:
        r["speedup"] = t_ref / r["seconds_per_step"]
    out = {"machine": {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count()},
           "rows": rows}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{out['machine']['platform']}, {out['machine']['cpus']} cpus")
    for r in rows:
        total = f"{r['seconds']:.3f} s for {r['steps']} steps, " if "seconds" in r else ""
        print(f"{r['what']:62s} {total}{r['seconds_per_step'] * 1e3:8.3f} ms/step {r['speedup']:8.0f}x")
    best = min(r["seconds"] for r in rows[1:])
    print(f"target: {args.steps} steps well under a second: {'PASS' if best < 0.5 else 'MISS'} ({best:.3f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
