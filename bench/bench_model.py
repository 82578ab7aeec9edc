"""Speed of the CTU 4-link forward dynamics, against a naive baseline measured in the same run.

Run from the repository root::

    python bench/bench_model.py            # table, PASS/MISS per target
    python bench/bench_model.py --json     # the same numbers as JSON
    python bench/bench_model.py --quick    # fewer repeats (a smoke run)
    python bench/bench_model.py --large 10,12   # also cold builds of 10- and 12-link chains
    python bench/bench_model.py --compile 3     # also numba compile times of the kernels

Every per-call row is the median over ``--repeat`` repeats of a timeit loop
whose length is chosen by ``timeit.Timer.autorange`` (at least 0.2 s per
repeat). The ratio column is ``baseline time / row time`` (how many times
faster than the naive SymPy-lambdify forward dynamics, timed in this run on
this machine), so the ratios stay meaningful on another machine even when the
absolute numbers do not.

Rows
----
baseline   ``sympy.lambdify`` of the symbolic D and C dq + G (CTU parameter
           values substituted), then ``np.linalg.solve``; called from Python.
method     ``model.forward_dynamics(q, dq, tau)``: input checks + kernel.
kernel     ``model.kernels.forward_dynamics(q, dq, u, model.p)`` from Python:
           no checks, one numba dispatch, one allocation.
mass_bias  ``kernels.mass_bias_into`` (D and C dq + G, what a computed-torque
           controller evaluates) in the same kind of loop, and followed by
           ``kernels.plant_solve_into`` (the plant's Cholesky solve reusing them).
njit loop  ``kernels.forward_dynamics_into`` called N times from an
           ``@numba.njit`` loop (q varied every call, the result accumulated,
           so nothing state-dependent is hoisted): the cost inside compiled
           code, e.g. an integrator. The generated ``*_into`` kernels are
           ``inline="always"``, so the call is inlined into the loop (as it
           is into the simulator); only parameter-only products can move out.
pinocchio  ``pinocchio.aba`` from Python (only if ``import pinocchio`` works;
           PyPI package ``pin``): an independent rigid-body library.
cold start a fresh Python process with an empty ``UNDERWALK_CACHE_DIR``:
           from the first line of the script (``time.perf_counter`` before any
           import) to the first forward-dynamics result. Includes SymPy
           derivation, code generation and numba compilation.
warm start the same in a second process with the same cache directory
           (generated module and numba's compiled code found on disk).
compile    (``--compile 3``) numba's compile time (process CPU) of the kernels
           as a simulator uses them: ``mass_bias_into`` and
           ``forward_dynamics_into`` inlined into a caller, the three
           allocating kinematics kernels, ``plant_solve_into``, and the
           allocation-free ``foot_state`` / ``joint_point``; after numba's
           own one-time start-up; fresh process and cache per run.
large      (``--large 10,12``) a cold build of an n-link ``planar_chain`` in a
           fresh process: generation, numba compilation of the forward
           dynamics and of the mass matrix, and the symbolic derivation.

Start-up rows report the time measured inside the subprocess (the target
applies to it) and the whole subprocess wall time seen by this process (adds
the interpreter start-up). The benchmark never exits non-zero for a missed
target; it reports it.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
import timeit

import numpy as np

import underwalk as uw

# Targets, seconds per call / per start.
TARGETS = {
    "kernel": 1.0e-6,
    "njit_loop": 0.3e-6,
    "cold_start": 3.0,
    "warm_start": 1.0,
}

# Thesis 4.2.2 start posture (chapter-4 coordinates), a typical speed, some torques.
Q = np.array([-0.1213, 3.6025, -0.2, 0.2])
DQ = np.array([1.5, -7.9128, 4.8934, 4.8934])
TAU = np.array([0.3, -0.2, 0.1])


# ----------------------------------------------------------------------------- machine


def source_info() -> dict:
    """Which code was measured: git commit, whether src/ had local edits, the cache key."""
    from underwalk.model import codegen

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    info = {"structure_key": None, "commit": None, "src_dirty": None}
    try:
        w = uw.robots.four_link_ctu()
        info["structure_key"] = codegen.structure_key(w.coords.order, w.params.actuated)
    except Exception:  # pragma: no cover
        pass
    try:
        info["commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root,
                                        capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "src"], cwd=root,
                               capture_output=True, text=True, check=True).stdout.strip()
        info["src_dirty"] = bool(dirty)
    except Exception:
        pass
    return info


def machine_info() -> dict:
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    versions = {}
    for mod in ("numpy", "numba", "sympy", "pinocchio"):
        try:
            versions[mod] = __import__(mod).__version__
        except Exception:  # pragma: no cover - optional
            versions[mod] = None
    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "cpus_usable": usable,
        "python": platform.python_version(),
        "versions": versions,
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }


# ----------------------------------------------------------------------------- timing


def per_call(fn, repeat: int, min_time: float) -> dict:
    """Median seconds per call of ``fn()`` over ``repeat`` timeit repeats."""
    timer = timeit.Timer(fn)
    number = 1
    while True:  # like Timer.autorange, but with our own minimum
        t = timer.timeit(number)
        if t >= min_time:
            break
        number = max(number * 2, int(number * min_time / max(t, 1e-9) * 1.1))
    runs = [t / number for t in timer.repeat(repeat=repeat, number=number)]
    return {"median": statistics.median(runs), "min": min(runs), "max": max(runs),
            "repeat": repeat, "number": number}


# ----------------------------------------------------------------------------- the contenders


def naive_lambdify(model):
    """Forward dynamics the obvious way: lambdify D and C dq + G, then np.linalg.solve."""
    import sympy as sp

    sm = model.symbolic
    values = dict(zip(sm.params, (sp.Float(float(v)) for v in model.p)))
    D_num = sm.D.xreplace(values)
    h_num = sm.bias.xreplace(values)
    fD = sp.lambdify([sm.q], D_num, "numpy")
    fh = sp.lambdify([sm.q, sm.dq], h_num, "numpy")
    B = np.array(model.input_matrix())

    def forward(q, dq, tau):
        D = fD(q)
        h = fh(q, dq).ravel()
        return np.linalg.solve(D, B @ tau - h)

    return forward


def njit_loop(kernels):
    """An @njit loop calling ``forward_dynamics_into`` N times, q varied each time."""
    import numba

    fdi = kernels.forward_dynamics_into

    @numba.njit(cache=False)
    def loop(q, dq, u, p, out, N):
        qq = q.copy()
        vv = dq.copy()
        acc = 0.0
        for k in range(N):
            e = 1e-7 * (k & 1023)  # a different state every call: every entry of q and dq moves
            for i in range(qq.size):
                qq[i] = q[i] + e
                vv[i] = dq[i] - e
            fdi(qq, vv, u, p, out)
            acc += out[0] + out[1] + out[2] + out[3]
        return acc

    @numba.njit(cache=False)
    def empty(q, dq, u, p, out, N):
        # the same loop without the call: its cost is included in the loop row
        qq = q.copy()
        vv = dq.copy()
        acc = 0.0
        for k in range(N):
            e = 1e-7 * (k & 1023)
            for i in range(qq.size):
                qq[i] = q[i] + e
                vv[i] = dq[i] - e
            out[0] = qq[0] * vv[1]
            acc += out[0]
        return acc

    return loop, empty


def njit_loop_mass_bias(kernels, with_solve: bool):
    """An @njit loop calling ``mass_bias_into`` (and then ``plant_solve_into``) N times, q varied each time.

    ``mass_bias_into`` is what a computed-torque controller evaluates per
    right-hand side; ``plant_solve_into`` then solves the plant with the same
    D and h (the simulator's path when controller and plant share parameters).
    """
    import numba

    mbi = kernels.mass_bias_into
    psi = kernels.plant_solve_into

    @numba.njit(cache=False)
    def loop(q, dq, u, p, D, h, out, N):
        qq = q.copy()
        vv = dq.copy()
        acc = 0.0
        for k in range(N):
            e = 1e-7 * (k & 1023)
            for i in range(qq.size):
                qq[i] = q[i] + e
                vv[i] = dq[i] - e
            mbi(qq, vv, p, D, h)
            if with_solve:
                psi(D, h, u, out)
                acc += out[0] + out[3]
            acc += D[0, 1] + h[2]
        return acc

    return loop


def pinocchio_aba(model):
    """``pinocchio.aba`` on the same chain (chain coordinates), or None without pinocchio.

    The chain is built in Pinocchio's x-z plane as in tests/pinocchio_reference.py:
    our y (up) is Pinocchio's z and a rotation by phi about +y maps z to
    (sin phi, 0, cos phi), our link direction, so angles agree one to one.
    """
    try:
        import pinocchio as pin
    except Exception:
        return None
    params = model.params
    pm = pin.Model()
    parent, offset = 0, 0.0
    for i, link in enumerate(params.links):
        jid = pm.addJoint(parent, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0.0, 0.0, offset])),
                          f"joint{i + 1}")
        inertia = pin.Inertia(link.mass, np.array([0.0, 0.0, link.com]),
                              np.diag([link.inertia + 1e-3, link.inertia, 1e-3]))
        pm.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        parent, offset = jid, link.length
    pm.gravity = pin.Motion(np.array([0.0, 0.0, -params.gravity, 0.0, 0.0, 0.0]))
    pd = pm.createData()
    return pin, pm, pd


# ----------------------------------------------------------------------------- start-up

STARTUP_SCRIPT = textwrap.dedent("""
    import time
    t0 = time.perf_counter()
    import json, sys
    import numpy as np
    import underwalk
    t1 = time.perf_counter()
    w = underwalk.robots.four_link_ctu()
    t2 = time.perf_counter()
    a = w.forward_dynamics(np.array({q}), np.array({dq}), np.array({tau}))
    t3 = time.perf_counter()
    print(json.dumps({{"import": t1 - t0, "construct": t2 - t1, "first_call": t3 - t2,
                      "inside": t3 - t0, "generated": bool(w.generated),
                      "sympy_imported": "sympy" in sys.modules, "ddq": a.tolist()}}))
""").format(q=Q.tolist(), dq=DQ.tolist(), tau=TAU.tolist())


def run_startup(cache: str) -> dict:
    env = dict(os.environ, UNDERWALK_CACHE_DIR=cache)
    env.pop("NUMBA_CACHE_DIR", None)  # numba's cache must live beside the generated module
    env.pop("NUMBA_DISABLE_JIT", None)
    t = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", STARTUP_SCRIPT], env=env, capture_output=True, text=True)
    whole = time.perf_counter() - t
    if res.returncode != 0:
        raise RuntimeError(f"start-up subprocess failed:\n{res.stderr}")
    out = json.loads(res.stdout.strip().splitlines()[-1])
    out["whole"] = whole
    return out


def startup(n_cold: int, n_warm: int, attempts: int = 3) -> dict:
    """Median cold and warm start over fresh cache directories.

    The cache key hashes the source of lagrange.py and codegen.py, so editing
    either between the cold and the warm process makes the warm one regenerate:
    that pair is discarded and measured again (up to ``attempts`` times).
    """
    cold, warm = [], []
    for i in range(n_cold):
        for _attempt in range(attempts):
            with tempfile.TemporaryDirectory(prefix="underwalk-bench-") as cache:
                c = run_startup(cache)
                if not c["generated"]:
                    raise RuntimeError("cold start found a cache: UNDERWALK_CACHE_DIR not honoured?")
                ws = [run_startup(cache) for _ in range(n_warm if i == 0 else 0)]
            if not any(w["generated"] for w in ws):
                break
            print("note: the model source changed during the start-up runs (cache key changed);"
                  " measuring again", file=sys.stderr)
        else:
            raise RuntimeError("warm starts kept regenerating the model: is someone editing"
                               " src/underwalk/model/ while the benchmark runs?")
        cold.append(c)
        warm.extend(ws)

    def summary(runs):
        keys = ("import", "construct", "first_call", "inside", "whole")
        s = {k: statistics.median(r[k] for r in runs) for k in keys}
        s["runs"] = len(runs)
        s["inside_all"] = [r["inside"] for r in runs]
        s["sympy_imported"] = runs[-1]["sympy_imported"]
        s["ddq"] = runs[-1]["ddq"]
        return s

    return {"cold": summary(cold), "warm": summary(warm)}


LARGE_SCRIPT = textwrap.dedent("""
    import time
    t0 = time.perf_counter()
    import json
    import numpy as np
    import underwalk as uw
    n = {n}
    t1 = time.perf_counter()
    m = uw.planar_chain([0.3] * n, [1.0] * n, [0.15] * n, [0.01] * n)
    t2 = time.perf_counter()
    q = np.linspace(0.1, 0.5, n)
    dq = np.linspace(-1.0, 1.0, n)
    m.forward_dynamics(q, dq)
    t3 = time.perf_counter()
    m.mass_matrix(q)
    t4 = time.perf_counter()
    m.symbolic
    t5 = time.perf_counter()
    print(json.dumps({{"n": n, "import": t1 - t0, "generate": t2 - t1, "compile_forward_dynamics": t3 - t2,
                      "compile_mass_matrix": t4 - t3, "derive_symbolic": t5 - t4,
                      "module_kB": m.kernel_path.stat().st_size / 1024, "generated": bool(m.generated)}}))
""")


COMPILE_SCRIPT = textwrap.dedent("""
    import json, math, time
    import numpy as np
    from numba import njit
    import underwalk as uw

    @njit(cache=False, error_model="numpy")
    def _warm(x):          # numba's one-time start-up (target context, np.empty, math) outside the timings
        a = np.empty(2)
        a[0] = math.sin(x[0])
        a[1] = math.sqrt(x[1])
        return a

    _warm(np.ones(2))
    k = uw.robots.four_link_ctu().kernels
    mbi, fdi, psi, fs, jp = (k.mass_bias_into, k.forward_dynamics_into, k.plant_solve_into, k.foot_state,
                             k.joint_point)

    @njit(cache=False, error_model="numpy")
    def uses_dynamics(q, dq, u, p, D, h, out):
        mbi(q, dq, p, D, h)
        fdi(q, dq, u, p, out)
        return out[0] + D[0, 0] + h[0]

    @njit(cache=False, error_model="numpy")
    def uses_solve(D, h, u, out):
        psi(D, h, u, out)

    @njit(cache=False, error_model="numpy")
    def uses_scalar(q, dq, p):
        x, y, vx, vy = fs(q, dq, p)
        a, b = jp(q, p, 2)
        return x + y + vx + vy + a + b

    q, p, u = np.zeros(4), np.ones(17), np.zeros(3)
    D, h, out = np.zeros((4, 4)), np.zeros(4), np.zeros(4)
    t = [time.process_time()]
    uses_dynamics(q, q, u, p, D, h, out); t.append(time.process_time())
    k.foot_position(q, p); k.joint_positions(q, p); k.foot_velocity(q, q, p); t.append(time.process_time())
    uses_solve(D, h, u, out); t.append(time.process_time())
    uses_scalar(q, q, p); t.append(time.process_time())
    keys = ("mass_bias_into + forward_dynamics_into, inlined", "foot_position + joint_positions + foot_velocity",
            "plant_solve_into, inlined", "foot_state + joint_point, inlined")
    print(json.dumps({key: t[i + 1] - t[i] for i, key in enumerate(keys)}))
""")


def compile_times(runs: int) -> dict:
    """numba compile CPU time of the CTU kernels as a simulator uses them; fresh process and cache each run."""
    rows: dict = {}
    for _ in range(runs):
        with tempfile.TemporaryDirectory(prefix="underwalk-bench-") as cache:
            env = dict(os.environ, UNDERWALK_CACHE_DIR=cache)
            env.pop("NUMBA_CACHE_DIR", None)
            res = subprocess.run([sys.executable, "-c", COMPILE_SCRIPT], env=env, capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"compile-time subprocess failed:\n{res.stderr}")
        for key, v in json.loads(res.stdout.strip().splitlines()[-1]).items():
            rows.setdefault(key, []).append(v)
    return {key: {"median": statistics.median(v), "min": min(v), "max": max(v), "runs": len(v)}
            for key, v in rows.items()}


def large_chains(sizes) -> list[dict]:
    """Cold build of n-link chains, each in a fresh process with an empty cache: generate, compile, derive."""
    out = []
    for n in sizes:
        with tempfile.TemporaryDirectory(prefix="underwalk-bench-") as cache:
            env = dict(os.environ, UNDERWALK_CACHE_DIR=cache, UNDERWALK_MAX_LINKS=str(max(n, 12)))
            env.pop("NUMBA_CACHE_DIR", None)
            t = time.perf_counter()
            res = subprocess.run([sys.executable, "-c", LARGE_SCRIPT.format(n=n)], env=env, capture_output=True,
                                 text=True)
            whole = time.perf_counter() - t
        if res.returncode != 0:
            raise RuntimeError(f"{n}-link subprocess failed:\n{res.stderr}")
        row = json.loads(res.stdout.strip().splitlines()[-1])
        row["whole"] = whole
        out.append(row)
    return out


# ----------------------------------------------------------------------------- main


def fmt_time(s: float) -> str:
    if s < 1e-6:
        return f"{s * 1e9:.0f} ns"
    if s < 1e-3:
        return f"{s * 1e6:.2f} us"
    if s < 1.0:
        return f"{s * 1e3:.0f} ms"
    return f"{s:.2f} s"


def run(args) -> dict:
    model = uw.robots.four_link_ctu()
    kernels, p = model.kernels, model.p
    B = model.input_matrix()
    q, dq, tau = Q.copy(), DQ.copy(), TAU.copy()
    out = np.empty(4)

    # Contenders, warmed up (compiled) before timing, and checked against each other.
    naive = naive_lambdify(model)
    loop, empty = njit_loop(kernels)
    ref = kernels.forward_dynamics(q, dq, tau, p)
    loop(q, dq, tau, p, out, 10)
    empty(q, dq, tau, p, out, 10)
    results = {"rows": {}, "agreement": {}}
    results["agreement"]["baseline"] = float(np.abs(naive(q, dq, tau) - ref).max())
    results["agreement"]["method"] = float(np.abs(model.forward_dynamics(q, dq, tau) - ref).max())
    pin_parts = None if args.no_pinocchio else pinocchio_aba(model)

    rows = results["rows"]
    rows["baseline"] = per_call(lambda: naive(q, dq, tau), args.repeat, args.min_time)
    rows["method"] = per_call(lambda: model.forward_dynamics(q, dq, tau), args.repeat, args.min_time)
    fd = kernels.forward_dynamics
    rows["kernel"] = per_call(lambda: fd(q, dq, tau, p), args.repeat, args.min_time)

    N = args.loop_n
    runs = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        loop(q, dq, tau, p, out, N)
        runs.append((time.perf_counter() - t) / N)
    rows["njit_loop"] = {"median": statistics.median(runs), "min": min(runs), "max": max(runs),
                         "repeat": args.repeat, "number": N}
    runs = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        empty(q, dq, tau, p, out, N)
        runs.append((time.perf_counter() - t) / N)
    rows["njit_loop"]["loop_overhead"] = statistics.median(runs)
    D, h = np.empty((4, 4)), np.empty(4)
    for key, with_solve in (("mass_bias_loop", False), ("mass_bias_solve_loop", True)):
        fn = njit_loop_mass_bias(kernels, with_solve)
        fn(q, dq, tau, p, D, h, out, 10)
        runs = []
        for _ in range(args.repeat):
            t = time.perf_counter()
            fn(q, dq, tau, p, D, h, out, N)
            runs.append((time.perf_counter() - t) / N)
        rows[key] = {"median": statistics.median(runs), "min": min(runs), "max": max(runs),
                     "repeat": args.repeat, "number": N}
    kernels.mass_bias_into(q, dq, p, D, h)
    kernels.plant_solve_into(D, h, tau, out)
    results["agreement"]["plant_solve"] = float(np.abs(out - ref).max())

    if pin_parts is not None:
        pin, pm, pd = pin_parts
        th, dth = model.to_chain(q), model.to_chain(dq)
        tau_chain = model.to_chain(B @ tau)
        aba = pin.aba
        ddth = aba(pm, pd, th, dth, tau_chain).copy()
        results["agreement"]["pinocchio"] = float(np.abs(model.from_chain(ddth) - ref).max())
        rows["pinocchio"] = per_call(lambda: aba(pm, pd, th, dth, tau_chain), args.repeat, args.min_time)

    if not args.no_startup:
        st = startup(args.cold_runs, args.warm_runs)
        results["startup"] = st
        results["agreement"]["cold_start"] = float(np.abs(np.array(st["cold"]["ddq"]) - ref).max())
        for key in ("cold", "warm"):
            st[key].pop("ddq")

    if args.large:
        results["large"] = large_chains(args.large)
    if args.compile:
        results["compile"] = compile_times(args.compile)

    base = rows["baseline"]["median"]
    for r in rows.values():
        r["speedup"] = base / r["median"]

    checks = [
        ("kernel from Python <= 1 us", rows["kernel"]["median"], TARGETS["kernel"]),
        ("kernel in njit loop <= 0.3 us", rows["njit_loop"]["median"], TARGETS["njit_loop"]),
    ]
    if "startup" in results:
        st = results["startup"]
        checks += [
            ("cold start <= 3 s (inside process)", st["cold"]["inside"], TARGETS["cold_start"]),
            ("cold start <= 3 s (whole process)", st["cold"]["whole"], TARGETS["cold_start"]),
            ("warm start <= 1 s (inside process)", st["warm"]["inside"], TARGETS["warm_start"]),
            ("warm start <= 1 s (whole process)", st["warm"]["whole"], TARGETS["warm_start"]),
        ]
    results["targets"] = [{"target": name, "measured": v, "limit": lim, "pass": bool(v <= lim)}
                          for name, v, lim in checks]
    return results


def print_table(info: dict, res: dict) -> None:
    m = info["machine"]
    print(f"underwalk model benchmark: {info['robot']}, {info['date']}")
    print(f"machine: {m['platform']}; {m['cpu']}; cpu_count {m['cpu_count']} ({m['cpus_usable']} usable)")
    if m.get("load_average"):
        print("load average at start (1, 5, 15 min): " + ", ".join(f"{x:.2f}" for x in m["load_average"]))
    print("python " + m["python"] + "; " + ", ".join(f"{k} {v}" for k, v in m["versions"].items() if v))
    src = info["source"]
    print(f"code: commit {src['commit']}{' + local edits in src/' if src['src_dirty'] else ''},"
          f" model cache key {src['structure_key']}")
    print(f"state: q = {Q.tolist()}, dq = {DQ.tolist()}, tau = {TAU.tolist()}")
    print()
    labels = {
        "baseline": "baseline: sympy.lambdify D, h + np.linalg.solve (Python)",
        "method": "model.forward_dynamics(q, dq, tau) (Python)",
        "kernel": "kernels.forward_dynamics(q, dq, u, p) (Python)",
        "njit_loop": "kernels.forward_dynamics_into in @njit loop",
        "mass_bias_loop": "kernels.mass_bias_into in @njit loop",
        "mass_bias_solve_loop": "mass_bias_into + plant_solve_into, @njit loop",
        "pinocchio": "pinocchio.aba (Python, reference)",
    }
    rows = res["rows"]
    w = max(len(v) for v in labels.values())
    print(f"{'forward dynamics, per call':<{w}}  {'median':>9}  {'min':>9}  {'vs baseline':>12}")
    print(f"{'-' * w}  {'-' * 9}  {'-' * 9}  {'-' * 12}")
    for key, label in labels.items():
        if key in rows:
            r = rows[key]
            print(f"{label:<{w}}  {fmt_time(r['median']):>9}  {fmt_time(r['min']):>9}  "
                  f"{r['speedup']:>10.1f} x")
    if "loop_overhead" in rows["njit_loop"]:
        print(f"  (the njit row includes {fmt_time(rows['njit_loop']['loop_overhead'])} per iteration of loop"
              " bookkeeping, measured with the call removed)")
    base = rows["baseline"]["median"]
    if "startup" in res:
        st = res["startup"]
        print()
        hdr = "start-up, to the first forward dynamics"
        print(f"{hdr:<{w}}  {'inside':>9}  {'whole':>9}  {'= baseline calls':>16}")
        print(f"{'-' * w}  {'-' * 9}  {'-' * 9}  {'-' * 16}")
        for key, label in (("cold", "cold: empty cache (derive + generate + compile)"),
                           ("warm", "warm: same cache dir (load module + numba cache)")):
            s = st[key]
            print(f"{label:<{w}}  {fmt_time(s['inside']):>9}  {fmt_time(s['whole']):>9}  "
                  f"{s['inside'] / base:>16,.0f}")
        for key in ("cold", "warm"):
            s = st[key]
            print(f"  {key} ({s['runs']} runs, median): import {fmt_time(s['import'])}, "
                  f"construct {fmt_time(s['construct'])}, first call {fmt_time(s['first_call'])}; "
                  f"sympy imported: {s['sympy_imported']}")
    if res.get("compile"):
        print()
        print(f"{'numba compile, process CPU time (fresh cache each run)':<{w}}  {'median':>9}  {'min':>9}  {'max':>9}")
        for key, r in res["compile"].items():
            print(f"{key:<{w}}  {fmt_time(r['median']):>9}  {fmt_time(r['min']):>9}  {fmt_time(r['max']):>9}")
    if res.get("large"):
        print()
        print("large chains, cold (fresh process, empty cache)   generate  compile fd  compile D  derive (SymPy)"
              "  whole process")
        for r in res["large"]:
            print(f"  {r['n']:2d} links ({r['module_kB']:.0f} kB module){'':21s}{fmt_time(r['generate']):>8}"
                  f"  {fmt_time(r['compile_forward_dynamics']):>10}  {fmt_time(r['compile_mass_matrix']):>9}"
                  f"  {fmt_time(r['derive_symbolic']):>14}  {fmt_time(r['whole']):>13}")
    print()
    print("agreement with the kernel, max |ddq - ddq_kernel| [rad/s^2]: "
          + ", ".join(f"{k} {v:.1e}" for k, v in res["agreement"].items()))
    if info.get("load_average_end"):
        print("load average at end (1, 5, 15 min): " + ", ".join(f"{x:.2f}" for x in info["load_average_end"]))
    if info.get("busy"):
        print("WARNING: other processes were using the CPUs (1-min load above half the cores):"
              " the times are upper bounds; rerun on a quiet machine")
    print()
    for t in res["targets"]:
        print(f"{'PASS' if t['pass'] else 'MISS'}  {t['target']:<36}  measured {fmt_time(t['measured'])}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print the results as JSON instead of a table")
    ap.add_argument("--repeat", type=int, default=7, help="timeit repeats per row (median reported)")
    ap.add_argument("--min-time", type=float, default=0.2, help="seconds per repeat at least")
    ap.add_argument("--loop-n", type=int, default=1_000_000, help="calls per repeat in the njit loop")
    ap.add_argument("--cold-runs", type=int, default=3, help="cold-start processes (fresh cache each)")
    ap.add_argument("--warm-runs", type=int, default=5, help="warm-start processes")
    ap.add_argument("--no-startup", action="store_true", help="skip the start-up subprocesses")
    ap.add_argument("--no-pinocchio", action="store_true", help="skip the Pinocchio row")
    ap.add_argument("--quick", action="store_true", help="fewer repeats: a smoke run, not a measurement")
    ap.add_argument("--compile", type=int, default=0, metavar="RUNS",
                    help="also time numba's compilation of the kernels as a simulator uses them (RUNS processes)")
    ap.add_argument("--large", type=lambda t: [int(v) for v in t.split(",") if v], default=[],
                    metavar="N,N", help="also time a cold build of these chain sizes, e.g. --large 10,12")
    args = ap.parse_args(argv)
    if args.quick:
        args.repeat, args.min_time, args.loop_n, args.cold_runs, args.warm_runs = 3, 0.05, 100_000, 1, 1

    info = {"robot": "four-link-ctu", "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
            "command": " ".join([os.path.basename(sys.executable), *sys.argv]), "machine": machine_info(),
            "source": source_info()}
    res = run(args)
    if hasattr(os, "getloadavg"):
        info["load_average_end"] = list(os.getloadavg())
        busy = max(info["machine"]["load_average"][0], info["load_average_end"][0])
        info["busy"] = bool(busy > 0.5 * (info["machine"]["cpus_usable"] or 1))
    if args.json:
        print(json.dumps({**info, **res, "targets_limits": TARGETS}, indent=2))
    else:
        print_table(info, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
