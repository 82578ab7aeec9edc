"""``underwalk design ROBOT_OR_FILE --speed V ...``: a periodic gait by optimization, its gait file and figures."""

from __future__ import annotations

import json
import math
import sys

__all__ = ["register"]


def _design(args) -> int:
    from .. import _validate as V
    from ..design import Limits, design_gait
    from ..design.figures import design_figures
    from ..design.gaitfile import write_gait
    from ..design.solve import resolve_solver
    from ..errors import ConfigError
    from ..scenario import load_scenario
    from ..sim.io import prepare_out_dir, to_jsonable
    from ..walking import walker_from_scenario

    robot = _robot(args.robot)
    motor = _motor(args)              # checked before any output is written
    args.solver = resolve_solver(args.solver, flag="--solver")
    V.integer(args.nodes, "--nodes", lo=8, hi=2000)
    refine = _refine(args)
    if args.form == "lagrange":
        if args.degree is not None:
            raise V.conflict("--degree", "--form lagrange", "a Lagrange form of K knots has degree K - 1: give --knots K")
        if args.sweep is not None:
            raise ConfigError("--form lagrange designs one speed (--speed V); --sweep builds Bezier gait libraries")
        args.knots = V.integer(4 if args.knots is None else args.knots, "--knots", lo=4, hi=13)
        from ..design.lagrange import check_robot

        try:
            check_robot(robot)
        except ConfigError as exc:
            raise ConfigError(f"--form lagrange: {exc}") from None
    elif args.knots is not None:
        raise ConfigError(f"--knots {args.knots}: applies to --form lagrange (the thesis's knots); a Bezier design"
                          " takes --degree M")
    args.degree = 5 if args.degree is None else args.degree
    if args.sweep is None and (args.db is not None or args.fresh):
        raise ConfigError(f"{'--db' if args.db is not None else '--fresh'}: applies to a gait library (--sweep"
                          " speed=...); one design writes its gait file to --out")
    out = prepare_out_dir(args.out)
    lim = Limits()
    kw = {}
    for flag, key, lo in (("max_torque", "max_torque", 0.0), ("mu", "mu", 0.0), ("clearance", "clearance", None),
                          ("knee_limit", "knee_limit", None)):
        v = getattr(args, flag)
        if v is not None:
            kw[key] = V.number(v, f"--{flag.replace('_', '-')}", lo=lo if lo is not None else -1.0,
                               lo_open=lo is not None, hi=1e6)
    lim = Limits(**{**vars(lim), **kw})
    lagrange = args.form == "lagrange"
    if args.sweep is not None:
        return _sweep(args, robot, lim, out, motor)
    if args.speed is None:
        raise ConfigError("--speed is required (or --sweep speed=A:B:STEP)")
    V.number(args.speed, "--speed", lo=0.0, lo_open=True, hi=10.0, unit="m/s")
    if args.step_length is not None:
        V.number(args.step_length, "--step-length", lo=0.0, lo_open=True, hi=3.0, unit="m")
    V.integer(args.degree, "--degree", lo=3, hi=12)
    V.integer(args.starts, "--starts", lo=1, hi=20)
    V.integer(args.max_iter, "--max-iter", lo=1, hi=2000)
    V.integer(args.film_steps, "--film-steps", lo=0, hi=1000)
    common = dict(speed=args.speed, step_length=args.step_length, limits=lim, slope=args.slope, starts=args.starts,
                  max_iter=args.max_iter, progress=None if not args.quiet else False, objective=args.cost,
                  motor=motor, solver=args.solver, nodes=args.nodes, **refine)
    if lagrange:
        from ..design.lagrange import design_lagrange, write_lagrange

        lres = design_lagrange(robot, knots=args.knots, **common)
        res, d = lres.design, lres.summary()
    else:
        res = design_gait(robot, degree=args.degree, **common)
        d = res.summary()
    files = []
    gait_file = out / "gait.toml"
    if res.feasible:
        if lagrange:
            gait, scen = write_lagrange(lres, out)
            files += [str(gait), str(scen)]
            d["scenario_file"] = str(scen)
        else:
            write_gait(res, gait_file)
            files.append(str(gait_file))
        walk = None
        if args.film_steps > 0:
            setup = walker_from_scenario(load_scenario(gait_file), steps=args.film_steps)
            walk = setup.run()
            d["walk"] = {"status": walk.status, "steps_completed": walk.steps_completed,
                         "steps_requested": walk.steps_requested}
        files += design_figures(res, out, walk=walk, animation=args.animation)
    if res.problem.spec.source is not None:
        d["robot_file"], d["family"] = res.problem.spec.source, res.problem.spec.family
    d["gait_file"] = str(gait_file) if res.feasible else None
    d["files"] = files
    d["starts"] = res.starts
    if args.json:
        keep = ("status", "message", "blocking", "objective", "cost", "cost_of_transport", "electrical_cost", "motor",
                "speed", "step_length",
                "period", "margins", "solve_time_s",
                "iterations", "solver", "gait_file", "map_slope", "peak_torque", "walk", "files", "robot", "robot_file",
                "family", "form", "knots", "points", "scenario_file")
        print(json.dumps(to_jsonable({k: d[k] for k in keep if k in d})))
    else:
        spec = res.problem.spec
        label = args.robot if spec.source is None else f"{args.robot} ({spec.name}, designed as {spec.family})"
        print(f"{label}: {res.message}")
        if res.feasible:
            print(f"  J = {d['cost']:.6g} N^2 m, speed {d['speed']:.4f} m/s, step {d['step_length']:.4f} m,"
                  f" period {d['period']:.4f} s, restricted-map slope {d['map_slope']:.4f},"
                  f" peak torque {d['peak_torque']:.4g} N m")
            el = f", electrical CoT {d['electrical_cost']:.6g}" if "electrical_cost" in d else ""
            print(f"  mechanical CoT {d['cost_of_transport']:.6g}{el} (objective: {d['objective']})")
            tight = sorted(res.margins.items(), key=lambda kv: kv[1])[:4]
            print("  tightest constraints (scaled margin): " + ", ".join(f"{k} {v:.3g}" for k, v in tight))
            if lagrange:
                print(f"  the thesis's form (4.31)-(4.32), {args.knots} knots (q1, value) [rad] per joint:")
                for name, pts in d["points"].items():
                    print(f"    {name}: " + ", ".join(f"({a:.6f}, {b:.6f})" for a, b in pts))
            if "walk" in d:
                print(f"  full model: {d['walk']['status']}, {d['walk']['steps_completed']} of"
                      f" {d['walk']['steps_requested']} steps")
            print(f"  solved in {res.solve_time_s:.2f} s, {res.iterations} iterations ({_SOLVER_LABEL[res.solver]});"
                  f" wrote {', '.join(files)}")
    if not res.feasible:
        print(f"underwalk design: {res.message}", file=sys.stderr)
        return 1
    return 0 if math.isfinite(d["cost"]) else 1


_SOLVER_LABEL = {"ipopt": "IPOPT, exact derivatives", "slsqp": "SLSQP, finite differences"}

_MOTOR_FLAGS = (("motor_resistance", "resistance", "--motor-resistance"), ("gear_ratio", "gear_ratio", "--gear-ratio"),
                ("torque_constant", "torque_constant", "--torque-constant"))


def _refine(args) -> dict:
    """``--refine N`` as the designer's keyword, checked; empty when not given (a gait library's keys hold the
    options passed, so the default keeps the keys of libraries designed before the flag)."""
    from .. import _validate as V

    return {} if args.refine is None else {"refine": V.integer(args.refine, "--refine", lo=0, hi=4)}


def _motor(args):
    """The ``Motor`` of ``--motor-resistance``, ``--gear-ratio``, ``--torque-constant`` (``--regeneration``), or None.

    Each flag is one number or comma-separated numbers, one per actuated joint. ``--cost electrical`` needs all
    three; giving some of them without the others is a ConfigError naming the missing flags.
    """
    from ..design.problem import Motor
    from ..errors import ConfigError, ParameterError

    given = {key: getattr(args, attr) for attr, key, _ in _MOTOR_FLAGS if getattr(args, attr) is not None}
    missing = [flag for attr, key, flag in _MOTOR_FLAGS if getattr(args, attr) is None]
    if not given:
        if args.cost == "electrical":
            raise ConfigError("--cost electrical needs the motor model: --motor-resistance R [ohm], --gear-ratio G,"
                              " --torque-constant KT [N m / A] (each one value or one per actuated joint)")
        if args.regeneration:
            raise ConfigError("--regeneration needs the motor model: --motor-resistance, --gear-ratio,"
                              " --torque-constant")
        return None
    if missing:
        why = "--cost electrical needs" if args.cost == "electrical" else "the motor model needs"
        raise ConfigError(f"{why} {', '.join(missing)} too (given: "
                          f"{', '.join(flag for attr, _, flag in _MOTOR_FLAGS if getattr(args, attr) is not None)})")
    vals = {}
    for attr, key, flag in _MOTOR_FLAGS:
        text = getattr(args, attr)
        try:
            vals[key] = tuple(float(t) for t in text.split(","))
        except ValueError:
            raise ConfigError(f"{flag} {text!r}: a number or comma-separated numbers (one per actuated joint)") from None
    try:
        return Motor(**vals, regeneration=bool(args.regeneration))
    except ParameterError as exc:
        flag = next(f for _, key, f in _MOTOR_FLAGS if f"motor {key}" in str(exc))
        raise ConfigError(f"{flag} {getattr(args, flag[2:].replace('-', '_'))!r}: {exc}") from None


def _robot(robot: str) -> str:
    """The ROBOT argument checked: a name of ``underwalk.design.ROBOTS`` or a robot file (relative to the working
    directory), returned as the name or the file's absolute path; a ConfigError names the argument and the file."""
    from pathlib import Path

    from ..design.robot import ROBOTS, load_robot
    from ..errors import ConfigError, UnderwalkError
    from ..robots.custom import is_path

    if robot in ROBOTS:
        return robot
    if not is_path(robot):
        raise ConfigError(f"ROBOT = {robot!r}: the designer knows {', '.join(ROBOTS)}, or give a robot file (a parts"
                          " file or a link table, .toml; a planar URDF, .urdf)")
    path = Path(robot).expanduser().resolve()
    try:
        load_robot(path)              # the file is read and its structure checked before any output is written
    except UnderwalkError as exc:
        raise ConfigError(f"ROBOT = {robot!r}: {exc}") from None
    return str(path)


def _sweep(args, robot, lim, out, motor=None) -> int:
    """``--sweep speed=A:B:STEP``: a gait library in the study database, sweep.csv, sweep.png and a gait file per
    feasible speed; a rerun reuses the stored feasible designs (underwalk.studies.library)."""
    from pathlib import Path

    from ..errors import ConfigError
    from ..sim.io import atomic_write, to_jsonable
    from ..studies.db import StudyDB
    from ..studies.library import design_library
    from .main import _values

    key, _, rng = args.sweep.partition("=")
    if key.strip() != "speed" or not rng:
        raise ConfigError(f"--sweep {args.sweep!r}: give speed=A:B:STEP (m/s) or speed=V1,V2,...")
    speeds = _values(rng, "--sweep speed")
    if min(speeds) <= 0:
        raise ConfigError(f"--sweep {args.sweep!r}: speeds must be > 0 m/s")
    db_path = Path(args.db) if args.db is not None else out / "study.sqlite"
    with StudyDB(db_path, source="--db" if args.db is not None else "") as db:
        db.set_meta(scenario=f"design {args.robot}", inputs=[{"name": "speed", "kind": "grid", "values": speeds,
                                                              "spec": rng}])
        rows, _new = design_library(
            robot, speeds, db, out, robot_label=args.robot, fresh=args.fresh,
            log=None if args.json else print, progress=None if not args.quiet else False, workers=args.workers,
            step_length=args.step_length, limits=lim, degree=args.degree, slope=args.slope, starts=args.starts,
            max_iter=args.max_iter, objective=args.cost, motor=motor, solver=args.solver, nodes=args.nodes,
            **_refine(args))
    base = db_path.parent
    cols = ["speed", "status", "cost", "step_length", "period", "map_slope", "peak_torque", "solve_time_s",
            "iterations", "blocking", "gait_file", "solver"]
    lines, table = [",".join(cols)], []
    for v, row in zip(speeds, rows):
        d = dict(row["summary"])
        d["speed_target"] = v
        d["gait_file"] = str(base / d["gait_file"]) if d.get("gait_file") else None
        table.append(d)
        lines.append(",".join(str(x) for x in (v, d["status"], f"{d['cost']:.8g}", f"{d['step_length']:.6g}",
                                               f"{d['period']:.6g}", f"{d['map_slope']:.6g}",
                                               f"{d['peak_torque']:.6g}", f"{d['solve_time_s']:.3f}",
                                               d["iterations"], d["blocking"] or "", d["gait_file"] or "",
                                               d["solver"])))
    atomic_write(out / "sweep.csv", "\n".join(lines) + "\n")
    from ..design.figures import plot_sweep

    ok = [d for d in table if d["status"] in ("optimal", "feasible")]
    fig = plot_sweep(table, f"{args.robot}: gaits against speed ({len(ok)} of {len(table)} feasible)",
                     max_torque=lim.max_torque)
    fig.savefig(out / "sweep.png", dpi=110)
    total = sum(d["solve_time_s"] for i, d in enumerate(table) if i in _new)
    if args.json:
        print(json.dumps(to_jsonable({"robot": args.robot, "speeds": speeds, "feasible": len(ok),
                                      "designed": len(_new), "reused": len(speeds) - len(_new),
                                      "solve_time_s": total, "table": str(out / "sweep.csv"),
                                      "plot": str(out / "sweep.png"), "db": str(db_path),
                                      "gaits": [{k: d[k] for k in ("speed_target", "status", "cost", "blocking",
                                                                   "gait_file")} for d in table]})))
    else:
        for d in table:
            print(f"  {d['speed_target']:.3f} m/s: {d['message']}")
        print(f"{args.robot}: {len(ok)} of {len(table)} speeds feasible ({len(_new)} designed in {total:.1f} s,"
              f" {len(speeds) - len(_new)} reused); database: {db_path}; wrote {out / 'sweep.csv'}, {out / 'sweep.png'}")
    return 0 if ok else 1


def register(sub) -> None:
    p = sub.add_parser("design", help="design a periodic gait by optimization (HZD, Bezier constraints)",
                       description="Design a periodic gait: Bezier virtual constraints of degree M in the normalized"
                       " phase, impact invariant by construction, the periodic orbit from the 2-D hybrid zero dynamics,"
                       " J = (1/L) int |tau|^2 dt minimized by IPOPT with exact derivatives (CasADi) or SLSQP with finite"
                       " differences under named constraints (docs/design.md). Writes"
                       " gait.toml (usable by 'underwalk walk' and 'underwalk gait') and figures.")
    p.add_argument("robot", help="compass-gait, four-link-ctu, three-link-walker, rabbit, rabbit-hzd2003, or a robot"
                   " file (parts file or link table .toml, planar .urdf; relative to the working directory) designed"
                   " in the family its structure matches: 2-link chain, 4-link chain with knees, 3-link tree with a"
                   " torso, 5-link tree with a torso")
    p.add_argument("--speed", type=float, default=None, help="target average speed [m/s]")
    p.add_argument("--sweep", default=None, metavar="speed=A:B:STEP",
                   help="a gait library over speeds (each warm-started from the previous) in a study database"
                   " (--db, resumable): sweep.csv, sweep.png, gait_vSPEED.toml files")
    p.add_argument("--step-length", type=float, default=None, help="target step length [m] (default: free)")
    p.add_argument("--max-torque", type=float, default=None, help="peak torque per joint [N m] (default 50)")
    p.add_argument("--mu", type=float, default=None, help="friction coefficient (default 0.8)")
    p.add_argument("--clearance", type=float, default=None, help="mid-swing foot clearance [m] (default 0.01)")
    p.add_argument("--knee-limit", type=float, default=None, help="knee hyperextension allowed [rad] (default 0)")
    p.add_argument("--cost", choices=("torque", "cot", "electrical"), default="torque",
                   help="objective: torque (J = int |tau|^2 dt / L, N^2 m; default), cot (mechanical cost of transport)"
                   " or electrical (electrical cost of transport of DC gear-motors: needs the three motor flags)")
    p.add_argument("--motor-resistance", default=None, metavar="R",
                   help="winding resistance [ohm], one value or comma-separated per actuated joint (motor model)")
    p.add_argument("--gear-ratio", default=None, metavar="G", help="gear ratio (motor turns per joint turn), one value"
                   " or one per actuated joint (motor model)")
    p.add_argument("--torque-constant", default=None, metavar="KT", help="motor torque constant [N m / A], one value"
                   " or one per actuated joint (motor model)")
    p.add_argument("--regeneration", action="store_true", help="electrical cost: braking joints return energy to a"
                   " shared supply (default: negative electrical power is lost in the drive)")
    p.add_argument("--degree", type=int, default=None, help="Bezier degree M (default 5)")
    p.add_argument("--form", choices=("bezier", "lagrange"), default="bezier",
                   help="bezier (default): Bezier constraints in the normalized phase; lagrange: the thesis's form"
                   " (4.31)-(4.32) for four-link-ctu, phase q1 and --knots K Lagrange knots per joint, optimized"
                   " (also writes lagrange.toml, a thesis-form scenario)")
    p.add_argument("--knots", type=int, default=None, help="--form lagrange: knots per joint, 4..13 (default 4, at the"
                   " thesis's positions)")
    p.add_argument("--slope", type=float, default=0.0, help="ground slope [rad] (default 0)")
    p.add_argument("--starts", type=int, default=3, help="optimizer starts (default 3)")
    p.add_argument("--max-iter", type=int, default=150, help="solver iterations per start (default 150)")
    p.add_argument("--nodes", type=int, default=32, help="Chebyshev intervals N of the quadrature grid, 8..2000"
                   " (default 32; every constraint is re-checked on 4N)")
    p.add_argument("--refine", type=int, default=None, metavar="N",
                   help="how many times an optimum that fails a constraint between the grid's nodes is designed"
                   " again on a grid twice as fine, 0..4 (default 2)")
    p.add_argument("--solver", choices=("ipopt", "slsqp"), default=None,
                   help="ipopt: IPOPT with exact derivatives (CasADi; pip install underwalk[design]); slsqp: scipy's"
                   " SLSQP with finite differences. Default ipopt, or slsqp with a notice when CasADi is missing")
    p.add_argument("--film-steps", type=int, default=10, help="steps walked in the full model for film.png (0: none)")
    p.add_argument("--animation", action="store_true", help="also walk.gif of the --film-steps steps (slower)")
    p.add_argument("--workers", type=int, default=1, help="--sweep: 1 or 2 processes (two continuation chains)")
    p.add_argument("--db", default=None, metavar="PATH", help="--sweep: the study database of the gait library"
                   " (default OUT/study.sqlite); a rerun reuses its feasible designs (underwalk runs lists them)")
    p.add_argument("--fresh", action="store_true", help="--sweep: design every speed again (the stored designs are"
                   " replaced)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--json", action="store_true", help="print the result as one JSON line")
    p.add_argument("--out", required=True, help="directory for gait.toml and the figures")
    p.set_defaults(func=_design)
