"""Benchmark: one compass-gait fixed point with its multipliers (issue 7, "Speed").

Compares, in the same run, from the textbook start [0, 0, 0.4, -2.0] on Drake's
slope 0.0525 rad, both at rtol = atol = 1e-11:

* baseline: the independent scipy reference (tests/compass_gait_reference.py):
  ``solve_ivp`` (DOP853) with a heel-strike event for the step map,
  ``scipy.optimize.fsolve`` for the fixed point, then the multipliers from
  central differences of that map (the same method and steps as underwalk);
  also, for information, the variational-equation + saltation Jacobian;
* underwalk: ``analysis.fixed_point`` on ``analysis.walker_step_map`` of the
  hybrid ``Walker`` (compiled integrator, passive controller), Newton on the
  section coordinates with the Richardson-checked Jacobian and multipliers.

Both fixed points and multiplier sets are compared (they must agree to 1e-9 and
1e-6, as tests/test_analysis.py checks).

Run: ``python bench/bench_gait.py [--json]``. Target: underwalk's fixed point
with multipliers in at most 1 s ("seconds at most").
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

TARGET_SECONDS = 1.0


def median_time(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def to_robot(x):
    st, sw, dst, dsw = x
    return np.array([st, math.pi + sw - st, dst, dsw - dst])


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from compass_gait_reference import START, CompassGait

    from underwalk.analysis import Section, fixed_point, foot_height_section, jacobian, walker_step_map
    from underwalk.control import Passive
    from underwalk.hybrid import Settings
    from underwalk.hybrid.walk import Walker
    from underwalk.robots import compass_gait
    from underwalk.sim.simulate import StopRule

    ref = CompassGait(rtol=1e-11, atol=1e-11)
    ref_section = Section(lambda x: 2 * ref.slope - x[0] - x[1], gradient=lambda x: np.array([-1.0, -1.0, 0, 0]))

    def baseline():
        x, info = ref.fixed_point(START)
        J = jacobian(ref.step, x, ref_section, rel_noise=1e-11)
        return x, np.linalg.eigvals(J.matrix), info["nfev"] + J.evaluations

    def baseline_variational():
        x, _ = ref.fixed_point(START)
        return np.linalg.eigvals(ref.section_jacobian(x))

    t0 = time.perf_counter()
    model = compass_gait()
    walker = Walker(model, Passive(model), StopRule(strike_distance=0.05, scuff="ignore", hip_min=0.5),
                    Settings(rtol=1e-11, atol=1e-11, max_step=0.01), slope=ref.slope, mu=1.0, t_max=2.0)
    step = walker_step_map(walker)
    section = foot_height_section(model, ref.slope)

    def ours():
        return fixed_point(step, to_robot(START), section, rel_noise=1e-11)

    fp = ours()
    t_cold = time.perf_counter() - t0
    xb, mub, nb = baseline()
    t_base = median_time(baseline, args.repeat)
    t_var = median_time(baseline_variational, args.repeat)
    t_ours = median_time(ours, args.repeat)
    dx = float(np.max(np.abs(fp.x - to_robot(xb))))
    dmu = float(np.max(np.abs(np.sort_complex(fp.multipliers) - np.sort_complex(mub))))
    out = {
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count()},
        "status": fp.status,
        "fixed_point": {"q": fp.q.tolist(), "dq": fp.dq.tolist()},
        "multipliers": [[float(z.real), float(z.imag)] for z in fp.multipliers],
        "stable": fp.stable,
        "agreement": {"fixed_point_max_abs": dx, "multipliers_max_abs": dmu},
        "rows": [
            {"what": "scipy solve_ivp DOP853 + fsolve + central differences (baseline)", "seconds": t_base,
             "steps": nb, "speedup": 1.0},
            {"what": "scipy solve_ivp + fsolve, variational + saltation Jacobian", "seconds": t_var,
             "steps": None, "speedup": t_base / t_var},
            {"what": "underwalk analysis.fixed_point on the hybrid Walker", "seconds": t_ours,
             "steps": fp.evaluations, "speedup": t_base / t_ours},
        ],
        "cold_seconds": t_cold,
        "target_seconds": TARGET_SECONDS,
        "pass": bool(t_ours <= TARGET_SECONDS and fp.status == "converged"),
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"compass gait, slope {ref.slope} rad, from {START.tolist()}: {fp.status}, stable = {fp.stable}")
    print(f"{out['machine']['platform']}, {out['machine']['cpus']} cpus")
    print(f"{'':66s} {'time':>10s} {'steps':>6s} {'vs baseline':>12s}")
    for r in out["rows"]:
        steps = "" if r["steps"] is None else str(r["steps"])
        print(f"{r['what']:66s} {r['seconds'] * 1e3:7.1f} ms {steps:>6s} {r['speedup']:11.1f}x")
    print(f"first call including the walker's build and compiled-code load: {t_cold:.2f} s")
    print(f"agreement with the baseline: fixed point {dx:.1e}, multipliers {dmu:.1e}")
    verdict = "PASS" if out["pass"] else "MISS"
    print(f"target <= {TARGET_SECONDS:g} s for a fixed point with multipliers: {verdict} ({t_ours:.3f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
