"""Benchmark: one thesis-lagrange4 step (dq1 1.5, gain 100, to foot strike, rtol 1e-9).

Compares, in the same run:

* baseline: a naive implementation of the same scenario: SymPy-lambdified
  D, C dq + G and foot position, the three-constraint controller in NumPy,
  ``scipy.integrate.solve_ivp`` (RK45) with a terminal foot-strike event;
* underwalk ``Simulator.run`` (compiled controller + model + Dormand-Prince
  with event location, plus the Python that builds the result);
* underwalk ``Simulator.integrate`` (the compiled call alone);
* the compiled call with every event switched off (the cost of events);
* the closed loop's right-hand side alone: the build's ``rhs`` inlined in a
  compiled loop without reference counts (as the trial step's stage loop holds
  it) over the step's stored states, against one call of the baseline's NumPy
  right-hand side.

Run: ``python bench/bench_step.py [--json]``. Targets: >= 300x the baseline
(issue 3) and >= 450x, one step <= 0.2 ms, the RHS <= 0.2 us (issue 7), events
<= 20 % extra.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import numpy as np


def median_time(fn, repeat=7, number=None, budget=0.3):
    fn()
    if number is None:
        t0 = time.perf_counter()
        fn()
        one = max(time.perf_counter() - t0, 1e-7)
        number = max(1, int(budget / one))
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return statistics.median(times)


def naive_setup(model, cset, q0, dq0, K):
    import sympy as sp
    from scipy.integrate import solve_ivp

    sm = model.symbolic
    subs = dict(zip(sm.params, model.p.tolist()))
    args = list(sm.q) + list(sm.dq)
    fD = sp.lambdify(args, sm.D.xreplace(subs), "numpy")
    fh = sp.lambdify(args, sm.bias.xreplace(subs), "numpy")
    ffoot = sp.lambdify(args, sm.foot.xreplace(subs), "numpy")
    idx = list(cset.indices)
    B = model.input_matrix()
    funcs = [cset[i] for i in idx]

    def rhs(t, x):
        q, dq = x[:4], x[4:]
        D = np.array(fD(*x), dtype=float)
        h = np.array(fh(*x), dtype=float).ravel()
        phi = np.array([f(q[0]) for f in funcs])
        dphi = np.array([f.d1(q[0]) for f in funcs])
        ddphi = np.array([f.d2(q[0]) for f in funcs])
        v = -K * (q[idx] - phi) - K * (dq[idx] - dphi * dq[0])
        d1a = D[0, idx]
        ddq1 = -(d1a @ (ddphi * dq[0] ** 2 + v) + h[0]) / (D[0, 0] + d1a @ dphi)
        ddqa = ddphi * dq[0] ** 2 + dphi * ddq1 + v
        tau = (D @ np.r_[ddq1, ddqa] + h)[idx]
        ddq = np.linalg.solve(D, B @ tau - h)
        return np.r_[dq, ddq]

    def strike(t, x):
        foot = np.array(ffoot(*x), dtype=float).ravel()
        return foot[1] if foot[0] >= 0.05 else 1.0
    strike.terminal = True
    strike.direction = -1

    def run():
        return solve_ivp(rhs, (0, 0.25), np.r_[q0, dq0], method="RK45", rtol=1e-9, atol=1e-9,
                         events=strike)
    run.rhs = rhs
    return run


def compiled_rhs_time(phase, X):
    """Seconds per evaluation of ``phase``'s closed loop (its build's ``rhs``, inlined as in the trial step's
    stage loop) over the states X (N, 2n)."""
    from numba import njit

    mod = phase.mod
    rhs = mod.rhs

    # no reference counts, as in the simulator's hot path (the controller template's REFCOUNT_FREE)
    @njit(_nrt=False, error_model="numpy")
    def loop(X, reps, pp, same, act, cd, ws, D, h, L, f, acc, tau, out):
        s = 0.0
        for _ in range(reps):
            for j in range(X.shape[0]):
                s += rhs(0.0, X[j], pp, same, act, cd, ws, D, h, L, f, acc, tau, out) + out[-1]
        return s

    n = phase.plant.n
    arrays = (mod.make_work(phase.cd), np.empty((n, n)), np.empty(n), np.empty((n, n)), np.empty(n), np.empty(n),
              np.empty(phase.act.shape[0]), np.empty(2 * n))
    reps = 50
    t = median_time(lambda: loop(X, reps, phase.plant.p, phase.same, phase.act, phase.cd, *arrays), number=1)
    return t / (reps * X.shape[0])


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from underwalk.scenario import load_scenario
    from underwalk.sim.simulate import Gains, Simulator, StopRule

    sc = load_scenario("thesis-lagrange4")
    model, cset = sc.robot(), sc.constraints()
    q0 = np.array(sc.data["initial"]["q"])
    dq0 = np.array(sc.data["initial"]["dq"])
    go = sc.prepare(dq1=1.5, gain=100.0)
    res = go()
    sim = Simulator(model, cset, Gains.thesis(100.0), StopRule(**sc.data["stop"]), t_max=0.25)
    x0 = np.r_[q0, dq0]
    # the same integration to the same end time with every event switched off
    quiet = Simulator(model, cset, Gains.thesis(100.0),
                      StopRule(foot_strike=False, scuff="ignore", q1_reverse=False), t_max=res.t_end)

    naive = naive_setup(model, cset, q0, dq0, 100.0)
    ref = naive()
    rows = []
    t_naive = median_time(naive, repeat=3, number=3)
    rows.append(("naive lambdify + solve_ivp RK45 (baseline)", t_naive, ref.nfev))
    t_run = median_time(lambda: sim.run(q0, dq0))
    rows.append(("underwalk Simulator.run", t_run, res.stats["nfev"]))
    t_int = median_time(lambda: sim.integrate(x0))
    rows.append(("underwalk compiled integrate", t_int, res.stats["nfev"]))
    t_quiet = median_time(lambda: quiet.integrate(x0))
    rows.append(("underwalk compiled integrate, events off", t_quiet, res.stats["nfev"]))
    # the same step with DOP853 and no step cap (the cap of 2 ms, kept for plotting, limits DOP853's steps)
    from underwalk.hybrid import PhaseSimulator, Settings, stop_guards

    stop = StopRule(**sc.data["stop"])
    ph8 = PhaseSimulator(model, sim.controller, stop_guards(model, stop),
                         Settings(rtol=1e-9, atol=1e-9, max_step=1.0, method="DOP853"))
    r8 = ph8.run(q0, dq0, 0.25)
    t8 = median_time(lambda: ph8.integrate(x0, 0.0, 0.25))
    rows.append(("underwalk compiled integrate, DOP853, no step cap", t8, r8.stats["nfev"]))
    # the right-hand side alone, over the step's stored states
    X = np.ascontiguousarray(sim.phase.run(q0, dq0, 0.25).x.T)
    t_rhs = compiled_rhs_time(sim.phase, X)
    t_rhs_naive = median_time(lambda: [naive.rhs(0.0, x) for x in X[:40]], repeat=5) / 40
    out = {
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "cpus": os.cpu_count()},
        "scenario": res.label, "status": res.status, "t_end": res.t_end,
        "baseline_t_end": float(ref.t_events[0][0]) if ref.t_events[0].size else None,
        "rows": [{"what": w, "seconds": t, "nfev": n, "speedup": t_naive / t} for w, t, n in rows],
        "event_overhead": t_int / t_quiet - 1,
        "rhs": {"seconds": t_rhs, "baseline_seconds": t_rhs_naive, "speedup": t_rhs_naive / t_rhs},
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{res.label} -> {res.status} at {res.t_end:.6f} s (baseline: {out['baseline_t_end']:.6f} s)")
    print(f"{out['machine']['platform']}, {out['machine']['cpus']} cpus")
    print(f"{'':48s} {'time':>12s} {'nfev':>6s} {'vs baseline':>12s}")
    for r in out["rows"]:
        print(f"{r['what']:48s} {r['seconds'] * 1e3:9.3f} ms {r['nfev']:6d} {r['speedup']:10.0f}x")
    rh = out["rhs"]
    print(f"{'closed-loop RHS, one evaluation (baseline: 1 call)':48s} {rh['seconds'] * 1e6:9.3f} us"
          f" {'':6s} {rh['speedup']:10.0f}x   (baseline {rh['baseline_seconds'] * 1e6:.1f} us)")
    print(f"event detection overhead: {out['event_overhead'] * 100:+.1f}% (target <= 20%)")
    s = out["rows"][1]["speedup"]
    print(f"target >= 300x for Simulator.run: {'PASS' if s >= 300 else 'MISS'} ({s:.0f}x)")
    best = max(r["speedup"] for r in out["rows"][1:])
    fastest = min(r["seconds"] for r in out["rows"][1:])
    print(f"target >= 450x and <= 0.2 ms for one step: {'PASS' if best >= 450 and fastest <= 2e-4 else 'MISS'}"
          f" ({best:.0f}x, {fastest * 1e3:.3f} ms)")
    print(f"target <= 0.2 us for the RHS: {'PASS' if rh['seconds'] <= 2e-7 else 'MISS'} ({rh['seconds'] * 1e6:.3f} us)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
