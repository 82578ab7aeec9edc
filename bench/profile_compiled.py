"""Profile underwalk's compiled code with Linux ``perf``: name numba's functions for it, then run a workload.

``perf`` sees numba's machine code as bare addresses. This script compiles the phase in this process (in a
code cache of its own, so that numba builds the code here instead of loading it), writes
``/tmp/perf-<pid>.map`` with the address and name of every function numba built for the phase, then runs
the workload for ``--seconds``. Meanwhile, in another shell:

    python bench/profile_compiled.py batch &              # or: step
    perf record -e cpu-clock -F 4000 -p <pid> -o perf.data -- sleep 15
    perf report -i perf.data --no-children --sort symbol

``cpu-clock`` samples work where the VM has no hardware counters. A function's size in the map is the
distance to the next known address: a callee that numba inlined is counted in its caller. The names come
from numba's code libraries (``_final_module``, an internal attribute). docs/benchmarks.md shows what it found.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def perf_map(prefixes=("underwalk_hyb", "underwalk_grd", "underwalk_gen")) -> int:
    """Write /tmp/perf-<pid>.map for the compiled functions of the loaded generated modules; returns their count."""
    from numba.core.registry import CPUDispatcher

    names: dict[int, str] = {}
    for modname, mod in list(sys.modules.items()):
        if not modname.startswith(prefixes):
            continue
        for attr in dir(mod):
            disp = getattr(mod, attr)
            if not isinstance(disp, CPUDispatcher):
                continue
            for cres in disp.overloads.values():
                lib = cres.library
                final = getattr(lib, "_final_module", None)
                if final is None:
                    continue
                for fn in final.functions:
                    if fn.is_declaration:
                        continue
                    try:
                        addr = lib.get_pointer_to_function(fn.name)
                    except Exception:      # a symbol the engine did not emit
                        continue
                    if addr:
                        names[addr] = f"{attr}:{fn.name[:120]}"
    addrs = sorted(names)
    with open(f"/tmp/perf-{os.getpid()}.map", "w") as fh:
        for i, a in enumerate(addrs):
            size = min(addrs[i + 1] - a if i + 1 < len(addrs) else 1 << 16, 1 << 20)
            fh.write(f"{a:x} {size:x} {names[a]}\n")
    return len(addrs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("workload", choices=("batch", "step"),
                    help="batch: bench_batch.py's grid (302 prepared runs) again and again; step: one thesis step"
                         " at gain 1000")
    ap.add_argument("--method", choices=("DP5", "DOP853"), default="DP5")
    ap.add_argument("--seconds", type=float, default=25.0)
    args = ap.parse_args()
    cache = Path(tempfile.mkdtemp(prefix="underwalk-profile-"))
    warm = os.environ.get("UNDERWALK_CACHE_DIR")
    if warm:                                   # the model's kernels from a warm cache: only the phase compiles here
        for f in Path(warm).glob("underwalk_gen_*.py"):
            shutil.copy(f, cache)
    os.environ["UNDERWALK_CACHE_DIR"] = str(cache)
    os.environ["NUMBA_CACHE_DIR"] = str(cache / "numba")

    from underwalk.scenario import load_scenario

    sc = load_scenario("thesis-lagrange4")
    if args.workload == "batch":
        from underwalk.studies.batch import prepare_points, run_prepared

        points = [{"dq1": float(d), "gain": g, "run.method": args.method}
                  for g in (100.0, 1000.0) for d in np.linspace(0.5, 2.0, 151)]
        prepared = prepare_points(sc, points)
        run_prepared(prepared)

        def work():
            run_prepared(prepared)
    else:
        from underwalk.hybrid import PhaseSimulator, Settings, stop_guards
        from underwalk.sim.simulate import Gains, Simulator, StopRule

        model, cset = sc.robot(), sc.constraints()
        x0 = np.r_[sc.data["initial"]["q"], sc.data["initial"]["dq"]]
        stop = StopRule(**sc.data["stop"])
        ctl = Simulator(model, cset, Gains.thesis(1000.0), stop, t_max=0.25).controller
        ph = PhaseSimulator(model, ctl, stop_guards(model, stop), Settings(method=args.method))
        ph.integrate(x0, 0.0, 0.25)

        def work():
            ph.integrate(x0, 0.0, 0.25)
    n = perf_map()
    print(f"pid {os.getpid()}: {n} compiled functions in /tmp/perf-{os.getpid()}.map; running {args.workload}"
          f" ({args.method}) for {args.seconds:g} s", flush=True)
    t_end = time.time() + args.seconds
    rounds = 0
    while time.time() < t_end:
        work()
        rounds += 1
    print(f"{rounds} rounds")
    shutil.rmtree(cache, ignore_errors=True)


if __name__ == "__main__":
    main()
