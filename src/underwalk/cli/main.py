"""``underwalk`` command line: a thin ``main(argv) -> int`` over library calls.

Commands live here or in their own modules: each name in :data:`COMMANDS` is a
module ``underwalk.cli.<name>`` providing ``register(subparsers)``, which adds
its subparser and sets ``func`` (a callable ``args -> int``). Adding a command
is one new module and one line in :data:`COMMANDS`.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

from ..errors import UnderwalkError

__all__ = ["main", "entry", "build_parser", "COMMANDS"]

#: Modules under ``underwalk.cli`` that register further commands (one per line, in help order).
COMMANDS: list[str] = [
]


def _check_command_modules(names) -> None:
    """Fail at import if a listed command module does not exist (a typo in :data:`COMMANDS`)."""
    for name in names:
        if importlib.util.find_spec(f"{__package__}.{name}") is None:
            raise ImportError(f"underwalk.cli.COMMANDS lists {name!r} but underwalk/cli/{name}.py does not exist")


_check_command_modules(COMMANDS)


def _robot_show(args) -> int:
    from .. import robots

    model = robots.get(args.name)
    print(model.describe())
    if args.latex:
        tex = model.latex(numeric=args.numeric)
        print()
        print(f"% Equations of motion of {model.name}: D(q) ddq + C(q, dq) dq + G(q) = B tau")
        print(f"% coordinates: {', '.join(model.coords.names)} ({model.coords.label});"
              " l_i length, l_ci centre of mass from the proximal joint, I_i inertia about it")
        for key, label in (("D", "D(q)"), ("C", r"C(q,\dot{q})"), ("G", "G(q)"),
                           ("K", "K"), ("P", "P")):
            print(f"{label} = {tex[key]}")
            print()
    return 0


def _robot_parts(args) -> int:
    from ..robots.parts import load_parts

    if args.file:
        spec = load_parts(args.file)
    else:
        if args.name.replace("_", "-") != "four-link-ctu":
            raise UnderwalkError(f"robot {args.name!r} is not built from parts: only four-link-ctu is"
                                 " (or give --file PARTS.toml)")
        spec = load_parts()
    print(spec.table())
    return 0


def _simulate(args) -> int:
    import json
    import statistics
    import time

    from ..sim.io import save_run, to_jsonable
    from ..sim.scenario import load_scenario

    sc = load_scenario(args.scenario)
    overrides = {}
    if args.no_strike:
        overrides = {"foot_strike": False, "scuff": "continue"}
    if args.omega is not None:
        sc = sc.with_changes(control={"omega": args.omega, "zeta": args.zeta})
    run = sc.prepare(dq1=args.dq1, gain=args.gain, t_max=args.t_max, stop_overrides=overrides)
    result = run()                      # compiles on the first call
    times = []
    for _ in range(max(1, args.repeat)):
        t0 = time.perf_counter()
        result = run()
        times.append(time.perf_counter() - t0)
    summary = result.summary()
    summary["wall_time_s"] = statistics.median(times)
    summary["repeat"] = max(1, args.repeat)
    if args.out:
        paths = save_run(result, args.out, figures=not args.no_figures, animation=not args.no_figures)
        summary["files"] = [str(p) for p in paths]
    if args.json:
        print(json.dumps(to_jsonable(summary)))
    else:
        m = summary
        print(f"{result.label}: {result.status}: {result.message}")
        print(f"  step length {m['step_length']:.4f} m, duration {m['t_end']:.4f} s,"
              f" min clearance {m['min_clearance'] if m['min_clearance'] is None else round(m['min_clearance'] * 1e3, 3)} mm")
        if m["misalignment"]:
            print("  end misalignment [rad]: " + ", ".join(f"{k} {v:+.4f}" for k, v in m["misalignment"].items()))
        print("  peak torque [N m]: " + ", ".join(f"{k} {v:.3f}" for k, v in m["peak_torque"].items())
              + f"; effort {m['effort']:.4g} N^2 m^2 s")
        print(f"  wall time {summary['wall_time_s'] * 1e3:.3f} ms (median of {summary['repeat']})")
        if args.out:
            print(f"  wrote {len(summary['files'])} files to {args.out}")
    return 0


def _check(args) -> int:
    from ..constraints import check
    from ..sim.scenario import load_scenario

    sc = load_scenario(args.scenario)
    model, cset = sc.robot(), sc.constraints()
    q1_start = sc.data.get("initial", {}).get("q", [cset.domain[0]])[0]
    target = sc.data.get("target", {}).get("end")
    q1_end = args.q1_end if args.q1_end is not None else (target[0] if target else cset.domain[1])
    dist = sc.data.get("stop", {}).get("strike_distance", 0.05)
    report = check(model, cset, q1_start, q1_end, strike_distance=dist)
    print(f"{sc.name}: constraints {cset.name!r} over q1 = {q1_start:g} -> {q1_end:g} rad")
    print(report.summary())
    return 0 if report.ok else 1


def _compare(args) -> int:
    import json

    from ..report.compare import write_comparison
    from ..sim.io import to_jsonable

    summary = write_comparison(args.out, dq1=args.dq1, gain=args.gain,
                               log=(lambda m: None) if args.json else print)
    if args.json:
        print(json.dumps(to_jsonable({"table": summary["table"], "statements": summary["statements"]})))
    return 0


def _values(text: str, what: str) -> list[float]:
    """``0.5,1,1.5`` or ``START:STOP:STEP`` (STOP included) -> floats; no expression is evaluated."""
    try:
        if ":" in text:
            a, b, step = (float(v) for v in text.split(":"))
            if step <= 0 or b < a:
                raise ValueError
            n = int(round((b - a) / step))
            return [round(a + i * step, 12) for i in range(n + 1)]
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UnderwalkError(f"--{what} = {text!r}: give numbers separated by commas, or START:STOP:STEP"
                             " with STEP > 0") from None


def _sweep(args) -> int:
    import csv
    from pathlib import Path

    from ..report.reproduce import RunSpec, run_sweep
    from ..sim.scenario import load_scenario

    load_scenario(args.scenario)                    # fail early on a bad file
    dq1s = _values(args.dq1, "dq1") if args.dq1 else [None]
    gains = _values(args.gain, "gain") if args.gain else [None]
    t_maxs = _values(args.t_max, "t-max") if args.t_max else [None]
    specs = [RunSpec(args.scenario, d, g, t, position_stop=not args.no_strike, why="sweep")
             for d in dq1s for g in gains for t in t_maxs]
    out = Path(args.out)
    summaries = run_sweep(specs, out / "runs", resume=not args.fresh)
    cols = ["dq1", "gain", "t_max", "status", "t_end", "step_length", "min_clearance", "misalignment_max",
            "effort", "message"]
    with open(out / "sweep.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for spec, sm in summaries.items():
            w.writerow([spec.dq1, spec.gain, spec.t_max] + [sm.get(c) for c in cols[3:]])
    width = max(len(sp.label()) for sp in summaries)
    for spec, sm in summaries.items():
        mis = sm["misalignment_max"]
        print(f"{spec.label():{width}s}  {sm['status']:12s} t_end {sm['t_end']:.4f} s  step {sm['step_length']:.4f} m"
              + ("" if mis is None else f"  misalignment {mis:.4f} rad"))
    print(f"{len(specs)} runs; table: {out / 'sweep.csv'}")
    return 0


def _cache(args) -> int:
    from ..model.codegen import cache_dir, cache_entries, clear_cache

    if args.action == "clear":
        print(f"removed {clear_cache()} files from {cache_dir()}")
    else:
        entries = cache_entries()
        print(f"{cache_dir()}: {len(entries)} generated modules")
        for p in entries:
            print(f"  {p.name}  {p.stat().st_size / 1024:.0f} kB")
    return 0


def _reproduce(args) -> int:
    from ..report import reproduce

    reproduce(args.out, resume=not args.fresh, animation=not args.no_animation)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="underwalk", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    robot = sub.add_parser("robot", help="inspect a robot model")
    rsub = robot.add_subparsers(dest="robot_command", required=True)
    show = rsub.add_parser("show", help="parameters (and with --latex the equations D, C, G)")
    show.add_argument("name", help="acrobot, four-link-ideal or four-link-ctu")
    show.add_argument("--latex", action="store_true", help="print D, C, G, K, P as LaTeX")
    show.add_argument("--numeric", action="store_true",
                      help="with --latex: substitute the robot's parameter values (6 digits)")
    show.set_defaults(func=_robot_show)
    parts = rsub.add_parser("parts", help="mass-properties breakdown per part")
    parts.add_argument("name", help="four-link-ctu")
    parts.add_argument("--file", help="a parts TOML file instead of the shipped one")
    parts.set_defaults(func=_robot_parts)

    sim = sub.add_parser("simulate", help="simulate one step of a scenario")
    sim.add_argument("scenario", help="a shipped scenario name (thesis-lagrange4, ...) or a TOML file")
    sim.add_argument("--dq1", type=float, help="initial dq1 [rad/s] (thesis scenarios: 1.5)")
    sim.add_argument("--gain", type=float, help="the thesis's gain K: k1 = k2 = K (thesis scenarios: 100)")
    sim.add_argument("--omega", type=float, help="pole placement instead: natural frequency [rad/s]")
    sim.add_argument("--zeta", type=float, default=1.0, help="pole placement damping (default 1)")
    sim.add_argument("--t-max", type=float, dest="t_max", help="time limit [s]")
    sim.add_argument("--no-strike", action="store_true",
                     help="remove the stop by position (foot strikes and scuffs are only reported)")
    sim.add_argument("--out", help="write trajectory.csv/.npz, summary.json, plots and animation here")
    sim.add_argument("--no-figures", action="store_true", help="with --out: trajectory files only")
    sim.add_argument("--json", action="store_true", help="print one JSON object")
    sim.add_argument("--repeat", type=int, default=1, help="time N runs after compilation (median)")
    sim.set_defaults(func=_simulate)

    chk = sub.add_parser("check", help="check a scenario's constraints before simulating"
                         " (foot clearance, singular controller)")
    chk.add_argument("scenario", help="a shipped scenario name or a TOML file")
    chk.add_argument("--q1-end", type=float, dest="q1_end", help="end of the phase (default: the target end posture)")
    chk.set_defaults(func=_check)

    cmp_ = sub.add_parser("compare", help="three virtual constraints against the Acrobot embedding"
                          " (thesis 4.3): figures, table, statements")
    cmp_.add_argument("--out", default="compare", help="output directory (default: compare)")
    cmp_.add_argument("--dq1", type=float, help="initial dq1 of both runs (default: the embedding reference's)")
    cmp_.add_argument("--gain", type=float, default=100.0, help="gain K of the three-constraint run (default 100)")
    cmp_.add_argument("--json", action="store_true", help="print the table and statements as JSON")
    cmp_.set_defaults(func=_compare)

    swp = sub.add_parser("sweep", help="run a scenario over dq1 / gain / t_max values (resumable)")
    swp.add_argument("scenario", help="a shipped scenario name or a TOML file")
    swp.add_argument("--dq1", help="values: 0.5,1,1.5 or START:STOP:STEP")
    swp.add_argument("--gain", help="values of the thesis's gain K")
    swp.add_argument("--t-max", dest="t_max", help="values of the time limit [s]")
    swp.add_argument("--no-strike", action="store_true", help="remove the stop by position")
    swp.add_argument("--out", default="sweep", help="output directory (default: sweep); reruns resume")
    swp.add_argument("--fresh", action="store_true", help="recompute every run")
    swp.set_defaults(func=_sweep)

    cache = sub.add_parser("cache", help="the generated-code cache ($UNDERWALK_CACHE_DIR)")
    cache.add_argument("action", choices=("info", "clear"))
    cache.set_defaults(func=_cache)

    rep = sub.add_parser("reproduce", help="run the thesis experiments (4.1.1, 4.2) and write the report")
    rep.add_argument("--out", default="report", help="output directory (default: report)")
    rep.add_argument("--fresh", action="store_true", help="recompute every run (default: resume)")
    rep.add_argument("--no-animation", action="store_true", help="skip the GIF")
    rep.set_defaults(func=_reproduce)
    for name in COMMANDS:
        importlib.import_module(f"{__package__}.{name}").register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except UnderwalkError as exc:
        print(f"underwalk: error: {exc}", file=sys.stderr)
        return 2


def entry() -> None:
    try:
        code = main()
        sys.stdout.flush()
    except BrokenPipeError:          # e.g. `underwalk ... | head`
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        code = 0
    sys.exit(code)
