"""Benchmark: the thesis-lagrange4 grid (dq1 0.5..2, gain 100 and 1000, to the foot strike, rtol 1e-9).

Measures, in the same run:

* baseline: the one-at-a-time loop (``Scenario.run`` and ``summary()`` per point,
  what ``underwalk sweep`` did before the batch);
* the bare compiled loop on one core (``Simulator.integrate`` per point, prepared once);
* the batch API (``underwalk.studies.run_batch``: points applied, one compiled call
  across all cores, metrics and messages), with the scenario's integrator and with
  ``run.method = "DOP853"``;
* ``underwalk sweep`` on the same grid into a fresh study database (in-process),
  when ``--sweep`` is given;
* what bounds the batch: the batch of prepared points on one thread and on all of
  them (the threads' scaling on this machine), and the closed loop alone (``rhs`` over the
  stored states of a grid step, as bench_step.py measures it) times the mean number
  of evaluations: the rate both cores would reach if the integrator cost nothing.

Run: ``python bench/bench_batch.py [--points N] [--sweep] [--json]``. Targets (issue 11):
>= 8,000 complete steps per second through the batch API and >= 5,000 through
``underwalk sweep`` on this 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time

import numpy as np


def best_rate(fn, runs: int, repeat: int = 3) -> float:
    """Runs per second, the best of ``repeat`` timings of ``fn`` (which performs ``runs`` runs)."""
    best = 0.0
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = max(best, runs / (time.perf_counter() - t0))
    return best


def thread_scaling(prepared, repeat: int = 5) -> dict:
    """Runs per second of the batch of prepared points (``run_prepared``) with 1, 2, ... numba threads,
    alternated, best of ``repeat`` each (the machine's speed drifts within minutes)."""
    import numba

    from underwalk.studies.batch import run_prepared

    top = numba.get_num_threads()
    best = dict.fromkeys(range(1, top + 1), 0.0)
    try:
        for _ in range(repeat):
            for th in best:
                numba.set_num_threads(th)
                t0 = time.perf_counter()
                run_prepared(prepared)
                best[th] = max(best[th], len(prepared) / (time.perf_counter() - t0))
    finally:
        numba.set_num_threads(top)
    return best


def rhs_time(pr) -> float:
    """Seconds per evaluation of the closed loop over the stored states of prepared run ``pr``."""
    from bench_step import compiled_rhs_time  # this folder is the script's (python bench/bench_batch.py)

    ph = pr.sim.phase
    run = ph.run(pr.x0[: ph.plant.n], pr.x0[ph.plant.n:], pr.sim.t_max)
    return compiled_rhs_time(ph, np.ascontiguousarray(run.x.T))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=301, help="dq1 values in 0.5..2 (default 301: 602 runs)")
    ap.add_argument("--sweep", action="store_true", help="also time `underwalk sweep` into a fresh database")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from underwalk.scenario import load_scenario
    from underwalk.studies.batch import prepare_points, run_batch

    sc = load_scenario("thesis-lagrange4")
    dq1s = np.linspace(0.5, 2.0, args.points)
    points = [{"dq1": float(d), "gain": g} for g in (100.0, 1000.0) for d in dq1s]
    R = len(points)
    run_batch(sc, points[:2])                                   # compile / load once
    run_batch(sc, [dict(p, **{"run.method": "DOP853"}) for p in points[:2]])

    def one_at_a_time():
        for p in points:
            sc.run(dq1=p["dq1"], gain=p["gain"]).summary()

    base = best_rate(one_at_a_time, R, repeat=1)

    prepared = prepare_points(sc, points)
    x0s = [pr.x0 for pr in prepared]
    sims = [pr.sim for pr in prepared]

    def bare():
        for s, x0 in zip(sims, x0s):
            s.integrate(x0)

    bare_rate = best_rate(bare, R)
    batch = best_rate(lambda: run_batch(sc, points), R)
    pts8 = [dict(p, **{"run.method": "DOP853"}) for p in points]
    batch8 = best_rate(lambda: run_batch(sc, pts8), R)
    res = run_batch(sc, points)
    res8 = run_batch(sc, pts8)
    scaling = thread_scaling(prepare_points(sc, pts8))
    t_rhs = rhs_time(prepared[len(prepared) // 4])
    out = {"runs": R, "machine": f"{platform.machine()} {os.cpu_count()} cores",
           "statuses": {s: int((res.status == s).sum()) for s in sorted(set(res.status))},
           "mean_nfev": float(res.nfev.mean()), "mean_nfev_dop853": float(res8.nfev.mean()),
           "one_at_a_time_steps_per_s": base, "bare_compiled_one_core_steps_per_s": bare_rate,
           "batch_steps_per_s": batch, "batch_dop853_steps_per_s": batch8,
           "batch_vs_one_at_a_time": batch / base, "batch_dop853_vs_one_at_a_time": batch8 / base,
           "dop853_compiled_steps_per_s_by_threads": scaling, "rhs_us": t_rhs * 1e6}
    threads = max(scaling)
    out["rhs_only_ceiling_steps_per_s"] = threads / (out["mean_nfev"] * t_rhs)
    out["rhs_only_ceiling_dop853_steps_per_s"] = threads / (out["mean_nfev_dop853"] * t_rhs)
    if args.sweep:
        import contextlib
        import io

        from underwalk.cli.main import main as cli

        with tempfile.TemporaryDirectory() as tmp:
            argv = ["sweep", "thesis-lagrange4", "--set", f"dq1=0.5:2.0:{1.5 / (args.points - 1)!r}",
                    "--set", "gain=100,1000", "--out", tmp, "--json"]
            t0 = time.perf_counter()
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                cli(argv)
            whole = time.perf_counter() - t0
            said = json.loads(buf.getvalue())
            assert said["runs"] == R and said["computed"] == R, said
            out["sweep_steps_per_s"] = said["steps_per_second"]          # what the command reports (the study)
            out["sweep_command_steps_per_s"] = R / whole                  # the whole command, database and CSV
            out["sweep_vs_one_at_a_time"] = out["sweep_steps_per_s"] / base
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"thesis-lagrange4 grid: {R} runs ({out['statuses']}), mean {out['mean_nfev']:.0f} RHS evaluations"
          f" ({out['mean_nfev_dop853']:.0f} with DOP853); {out['machine']}")
    print(f"  one at a time (Scenario.run + summary) {base:9.0f} steps/s   1x (baseline)")
    print(f"  bare compiled loop, one core           {bare_rate:9.0f} steps/s {bare_rate / base:5.1f}x")
    print(f"  batch API                              {batch:9.0f} steps/s {batch / base:5.1f}x   (target 8,000)")
    print(f"  batch API, run.method = DOP853         {batch8:9.0f} steps/s {batch8 / base:5.1f}x")
    sc_txt = ", ".join(f"{th} thread{'s' if th > 1 else ''} {v:.0f}" for th, v in scaling.items())
    print(f"  the DOP853 batch of prepared points (run_prepared): {sc_txt} steps/s"
          f" ({scaling[threads] / scaling[1]:.2f}x from the threads)")
    print(f"  the closed loop alone: {t_rhs * 1e6:.3f} us an evaluation; at no integrator cost, {threads} threads"
          f" would run {out['rhs_only_ceiling_steps_per_s']:.0f} steps/s (DP5)"
          f" and {out['rhs_only_ceiling_dop853_steps_per_s']:.0f} (DOP853)")
    if args.sweep:
        print(f"  underwalk sweep (fresh database)       {out['sweep_steps_per_s']:9.0f} steps/s"
              f" {out['sweep_vs_one_at_a_time']:5.1f}x   (target 5,000; --json steps_per_second)")
        print(f"    the whole command (open, plan, export sweep.csv): {out['sweep_command_steps_per_s']:.0f} steps/s")


if __name__ == "__main__":
    main()
