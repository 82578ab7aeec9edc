"""Benchmark: the exported C controller (``uw_control``) per call, against the 1 ms control budget.

Exports thesis-lagrange4 (four-link-ctu, three Lagrange constraints, gain 100)
with :func:`underwalk.export.export_c`, compiles it with the system C
compiler together with a small timing harness (written here), and times
``uw_control`` in C: ``clock_gettime(CLOCK_MONOTONIC)`` around ``--passes``
sweeps over ``--states`` random states near the constraint manifold, median of
``--repeat`` repeats. In the same run it times the package's own controller:

* compiled: the numba ``control`` function of
  :class:`underwalk.control.VirtualConstraintController` called from an
  ``@njit`` loop over the same states (no Python per call); where
  ``underwalk.control`` does not exist, the step simulator's ``torques_along``;
* Python: ``controller(t, q, dq)`` called from Python (checks, dispatch).

and prints the ratios. Then the same for the Acrobot-embedding controller
(thesis-embedding, :func:`underwalk.export.export_embedding_c`):
``uw_control_t(t, q, dq, tau)`` over ``--states`` random ``(t, q, dq)`` near
the reference step, against the numba ``control`` of
:class:`underwalk.embedding.EmbeddingController` from an ``@njit`` loop and
``controller(t, q, dq)`` from Python, in the same run. Target (issue 10): one
call well inside the 1 ms sample period of the CTU walker's controller
(PASS/MISS), for each controller.

Run: ``python bench/bench_export.py [--json] [--cflags "-O2"]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

BUDGET_NS = 1e6  # the 1 ms sample period (RABBIT 1.5 ms, MABEL 1 ms; issue 10)

HARNESS = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "underwalk_controller.h"

#ifndef UW_ROW
#define UW_ROW (2 * UW_N_Q)                               /* doubles per state: q, dq */
#define UW_CALL(xi, tau) uw_control((xi), (xi) + UW_N_Q, (tau))
#endif

/* bench_harness STATES_FILE NSTATES PASSES REPEATS: prints one ns/call per repeat. */
int main(int argc, char **argv)
{
    FILE *f;
    double *x, tau[UW_N_TAU];
    volatile double sink = 0.0;
    long nstates, passes, repeats, r, p, i;
    int bad = 0, k;
    struct timespec t0, t1;
    if (argc != 5) {
        fprintf(stderr, "usage: %s STATES_FILE NSTATES PASSES REPEATS\n", argv[0]);
        return 2;
    }
    nstates = atol(argv[2]);
    passes = atol(argv[3]);
    repeats = atol(argv[4]);
    x = malloc(sizeof(double) * UW_ROW * (size_t)nstates);
    f = fopen(argv[1], "rb");
    if (x == NULL || f == NULL || fread(x, sizeof(double), UW_ROW * (size_t)nstates, f)
        != UW_ROW * (size_t)nstates) {
        fprintf(stderr, "cannot read %ld states from %s\n", nstates, argv[1]);
        return 2;
    }
    fclose(f);
    for (r = 0; r < repeats; ++r) {
        double acc = 0.0;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (p = 0; p < passes; ++p) {
            for (i = 0; i < nstates; ++i) {
                const double *xi = x + UW_ROW * i;
                bad |= UW_CALL(xi, tau) != 0;
                for (k = 0; k < UW_N_TAU; ++k) {
                    acc += tau[k];
                }
            }
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        sink += acc;
        printf("%.3f\n", ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / ((double)passes * nstates));
    }
    fprintf(stderr, "checksum %.17g, any nonzero return code: %d\n", (double)sink, bad);
    free(x);
    return bad;
}
"""


def states_near_manifold(cs, n, npts, seed=0):
    """(npts, 2n): q1 uniform on the domain, errors ~0.05 rad and ~0.5 rad/s, dq1 in [0.5, 3] rad/s."""
    rng = np.random.default_rng(seed)
    lo, hi = cs.domain
    q1 = rng.uniform(lo, hi, npts)
    dq1 = rng.uniform(0.5, 3.0, npts)
    phi, dphi, _ = cs.evaluate(q1)
    X = np.empty((npts, 2 * n))
    X[:, 0], X[:, n] = q1, dq1
    for a, j in enumerate(cs.indices):
        X[:, j] = phi[a] + rng.normal(0.0, 0.05, npts)
        X[:, n + j] = dphi[a] * dq1 + rng.normal(0.0, 0.5, npts)
    return X


#: the harness's row and call for the embedding's uw_control_t: a state is (t, q, dq)
EMBEDDING_HARNESS = ("#define UW_ROW (1 + 2 * UW_N_Q)\n"
                     "#define UW_CALL(xi, tau) uw_control_t((xi)[0], (xi) + 1, (xi) + 1 + UW_N_Q, (tau))\n")


def time_c(cc, cflags, out_dir, X, passes, repeat, prefix=""):
    harness = out_dir / "bench_harness.c"
    harness.write_text(prefix + HARNESS)
    exe = out_dir / "bench_harness"
    cmd = [cc, "-std=c99", *cflags.split(), "-o", str(exe), str(harness), str(out_dir / "underwalk_controller.c"),
           "-lm"]
    subprocess.run(cmd, check=True)
    data = out_dir / "states.bin"
    np.ascontiguousarray(X, dtype="<f8").tofile(data)
    proc = subprocess.run([str(exe), str(data), str(len(X)), str(passes), str(repeat)], capture_output=True,
                          text=True, timeout=600)
    if proc.returncode != 0:
        raise RuntimeError(f"harness failed ({proc.returncode}): {proc.stderr.strip()}")
    ns = [float(v) for v in proc.stdout.split()]
    return statistics.median(ns), ns, " ".join(cmd)


def compiled_loop(model, cs, gains):
    """A function timing the package's compiled controller per state from a compiled loop, and its name."""
    n = model.n
    try:
        from underwalk.control import VirtualConstraintController
    except ImportError:
        VirtualConstraintController = None
    if VirtualConstraintController is None:
        from underwalk.sim.simulate import Simulator

        s = Simulator(model, cs, gains)

        def run(X, passes):
            X = np.ascontiguousarray(X)
            t0 = time.perf_counter()
            for _ in range(passes):
                s.sim.torques_along(X, len(X), model.p, s.idx, s.k1, s.k2, s.br, s.nbr, s.cf)
            return (time.perf_counter() - t0) / (passes * len(X)) * 1e9
        return run, "numba step-simulator kernel torques_along (compiled loop over states)", None

    from numba import njit

    ctl = VirtualConstraintController(model, cs, gains)
    mod = ctl._module()
    cd = ctl.data(model)
    ws = mod.make_work(cd)
    control = mod.control
    m = model.m

    @njit
    def loop(X, cd, ws, passes):
        D = np.empty((n, n))
        h = np.empty(n)
        tau = np.empty(m)
        acc = 0.0
        for _ in range(passes):
            for i in range(X.shape[0]):
                control(0.0, X[i], cd, ws, D, h, tau)
                for a in range(tau.shape[0]):
                    acc += tau[a]
        return acc

    def run(X, passes):
        X = np.ascontiguousarray(X)
        loop(X[:2], cd, ws, 1)               # compile outside the timing
        t0 = time.perf_counter()
        loop(X, cd, ws, passes)
        return (time.perf_counter() - t0) / (passes * len(X)) * 1e9
    return run, "numba VirtualConstraintController.control from an @njit loop", ctl


def states_near_reference(ctl, npts, seed=0):
    """(npts, 9) rows (t, q, dq): t uniform on [0, T], the reference state plus ~0.02 rad, ~0.2 rad/s errors."""
    rng = np.random.default_rng(seed)
    ref = ctl.reference
    ts = rng.uniform(0.0, ref.T, npts)
    S = ref.acrobot_states(ts)
    X = np.empty((npts, 9))
    X[:, 0] = ts
    for k in range(npts):
        q, dq = ctl.coords.knees.state(*S[:, k])
        X[k, 1:5] = q + rng.normal(0.0, 0.02, 4)
        X[k, 5:] = dq + rng.normal(0.0, 0.2, 4)
    return X


def embedding_loop(ctl):
    """A function timing the embedding's compiled plug-in ``control`` per state from an @njit loop."""
    from numba import njit

    mod = ctl._module()
    cd = ctl.data(ctl.model)
    ws = mod.make_work(cd)
    control = mod.control

    @njit
    def loop(X, cd, ws, passes):
        D = np.empty((4, 4))
        h = np.empty(4)
        tau = np.empty(3)
        x = np.empty(8)
        acc = 0.0
        for _ in range(passes):
            for i in range(X.shape[0]):
                x[:] = X[i, 1:]
                control(X[i, 0], x, cd, ws, D, h, tau)
                for a in range(3):
                    acc += tau[a]
        return acc

    def run(X, passes):
        X = np.ascontiguousarray(X)
        loop(X[:2], cd, ws, 1)               # compile outside the timing
        t0 = time.perf_counter()
        loop(X, cd, ws, passes)
        return (time.perf_counter() - t0) / (passes * len(X)) * 1e9
    return run


def python_calls(ctl, X, calls, row_t):
    """Median ns per ``ctl(t, q, dq)`` from Python over 3 rounds of ``calls`` calls."""
    n = ctl.model.n
    idx = np.arange(calls) % len(X)
    off = 1 if row_t else 0
    ts = X[:, 0].copy() if row_t else np.zeros(len(X))
    qs, dqs = X[:, off:off + n].copy(), X[:, off + n:].copy()
    ctl(ts[0], qs[0], dqs[0])
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        for i in idx:
            ctl(ts[i], qs[i], dqs[i])
        times.append((time.perf_counter() - t0) / calls * 1e9)
    return statistics.median(times)


def bench_embedding(args, cc):
    """The embedding's uw_control_t against its numba plug-in and its Python call, in this run."""
    from underwalk.embedding import build_controller
    from underwalk.export import export_embedding_c

    ctl = build_controller()
    X = states_near_reference(ctl, args.states)
    with tempfile.TemporaryDirectory(prefix="uw-bench-export-") as tmp:
        out = Path(tmp)
        export_embedding_c(ctl, out, title="thesis-embedding")
        c_ns, c_all, cmd = time_c(cc, args.cflags, out, X, args.passes, args.repeat, prefix=EMBEDDING_HARNESS)
    run = embedding_loop(ctl)
    nb = statistics.median(run(X, max(1, args.passes // 4)) for _ in range(args.repeat))
    rows = [{"what": f"C uw_control_t ({args.cflags}), harness loop", "ns_per_call": c_ns},
            {"what": "numba EmbeddingController control from an @njit loop", "ns_per_call": nb},
            {"what": "Python controller(t, q, dq) (underwalk.embedding)",
             "ns_per_call": python_calls(ctl, X, args.python_calls, True)}]
    for r in rows:
        r["vs_C"] = r["ns_per_call"] / c_ns
    return {"scenario": "thesis-embedding", "compile": cmd, "c_ns_repeats": c_all, "c_ns_min": min(c_all),
            "rows": rows, "budget_fraction": c_ns / BUDGET_NS, "pass": c_ns < BUDGET_NS}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--states", type=int, default=1000, help="distinct states per pass (default 1000)")
    ap.add_argument("--passes", type=int, default=200, help="passes over the states per repeat (default 200)")
    ap.add_argument("--repeat", type=int, default=7, help="repeats; the median is reported (default 7)")
    ap.add_argument("--cflags", default="-O2", help='compiler flags (default "-O2")')
    ap.add_argument("--python-calls", type=int, default=20000, help="calls of controller(t, q, dq) from Python")
    args = ap.parse_args(argv)
    for name in ("states", "passes", "repeat", "python_calls"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} = {getattr(args, name)}: must be >= 1")

    from underwalk.export import export_c
    from underwalk.scenario import load_scenario
    from underwalk.sim.simulate import Gains

    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        print("no C compiler (cc, gcc or clang) on PATH: nothing to measure")
        return 0
    sc = load_scenario("thesis-lagrange4")
    model, cs = sc.robot(), sc.constraints()
    gains = Gains.thesis(100.0, cs.k)
    n = model.n
    X = states_near_manifold(cs, n, args.states)
    with tempfile.TemporaryDirectory(prefix="uw-bench-export-") as tmp:
        out = Path(tmp)
        export_c(model, cs, gains, out, title="thesis-lagrange4")
        c_ns, c_all, cmd = time_c(cc, args.cflags, out, X, args.passes, args.repeat)
    run, compiled_what, ctl = compiled_loop(model, cs, gains)
    nb = statistics.median(run(X, max(1, args.passes // 4)) for _ in range(args.repeat))
    rows = [{"what": f"C uw_control ({args.cflags}), harness loop", "ns_per_call": c_ns},
            {"what": compiled_what, "ns_per_call": nb}]
    if ctl is not None:
        rows.append({"what": "Python controller(t, q, dq) (underwalk.control)",
                     "ns_per_call": python_calls(ctl, X, args.python_calls, False)})
    for r in rows:
        r["vs_C"] = r["ns_per_call"] / c_ns
    result = {
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count(),
                    "cc": subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.split("\n")[0]},
        "scenario": "thesis-lagrange4 (gain 100)", "states": args.states, "passes": args.passes,
        "repeat": args.repeat, "compile": cmd, "c_ns_repeats": c_all, "c_ns_min": min(c_all), "rows": rows,
        "budget_ns": BUDGET_NS, "budget_fraction": c_ns / BUDGET_NS, "pass": c_ns < BUDGET_NS,
        "embedding": bench_embedding(args, cc),
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    m = result["machine"]
    print(f"{m['platform']}, {m['cpus']} cpus, {m['cc']}")
    print(f"{args.states} states near the lagrange4 constraints x {args.passes} passes, median of {args.repeat}")
    print(f"{'':64s} {'ns/call':>10s} {'vs C':>8s}")
    for r in rows:
        print(f"{r['what']:64s} {r['ns_per_call']:10.1f} {r['vs_C']:7.1f}x")
    verdict = "PASS" if result["pass"] else "MISS"
    print(f"C repeats: {', '.join(f'{v:.0f}' for v in c_all)} ns (min {min(c_all):.0f}; a loaded machine spreads them)")
    print(f"1 ms budget: {verdict} (uw_control takes {c_ns:.0f} ns = {100 * c_ns / BUDGET_NS:.3f} % of it)")
    e = result["embedding"]
    e_ns = e["rows"][0]["ns_per_call"]
    print()
    print(f"{args.states} (t, q, dq) near the thesis-embedding reference x {args.passes} passes, median of {args.repeat}")
    print(f"{'':64s} {'ns/call':>10s} {'vs C':>8s}")
    for r in e["rows"]:
        print(f"{r['what']:64s} {r['ns_per_call']:10.1f} {r['vs_C']:7.1f}x")
    print(f"C repeats: {', '.join(f'{v:.0f}' for v in e['c_ns_repeats'])} ns (min {e['c_ns_min']:.0f})")
    print(f"1 ms budget: {'PASS' if e['pass'] else 'MISS'} (uw_control_t takes {e_ns:.0f} ns ="
          f" {100 * e_ns / BUDGET_NS:.3f} % of it)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
