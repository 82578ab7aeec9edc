"""``underwalk sweep SCENARIO --set PATH=SPEC ... --out DIR``: a study into its database (docs/studies.md)."""

from __future__ import annotations

import json
import sys
import time

from ..errors import UnderwalkError

_HELP = ("Run a scenario over any of its values into a study database (SQLite, resumable: rerun and only what is"
         " missing or changed runs). Values: --set PATH=SPEC (repeat; PATH a scenario key such as control.omega,"
         " initial.dq[1], robot.links[0].mass, stop.strike_distance; SPEC v, a,b,c, lo:hi:step or lo..hi for"
         " --sample random|lhs); --dq1, --gain, --t-max are short for --set dq1=..., gain=..., t_max=....")


def register(sub) -> None:
    p = sub.add_parser("sweep", help="run a scenario over any of its values into a study database (resumable)",
                       description=_HELP + " docs/studies.md.")
    p.add_argument("scenario", help="a shipped scenario name or a TOML file")
    p.add_argument("--set", action="append", default=[], metavar="PATH=SPEC", dest="sets",
                   help="a swept value: PATH=v, PATH=a,b,c, PATH=lo:hi:step (hi included), PATH=lo..hi (sampled)")
    p.add_argument("--dq1", help="values of the initial dq1 [rad/s]: 0.5,1,1.5 or START:STOP:STEP")
    p.add_argument("--gain", help="values of the thesis's gain K")
    p.add_argument("--t-max", dest="t_max", help="values of the time limit [s]")
    p.add_argument("--no-strike", action="store_true", help="remove the stop by position (stop.foot_strike = false)")
    p.add_argument("--sample", choices=("grid", "random", "lhs"), default="grid",
                   help="grid: every combination (default); random / lhs: --samples points in the box of the ranges")
    p.add_argument("--samples", type=int, help="number of points of --sample random|lhs")
    p.add_argument("--seed", type=int, default=0, help="seed of --sample random|lhs (default 0)")
    p.add_argument("--out", default="sweep", help="output directory (default: sweep); reruns resume")
    p.add_argument("--db", help="the study database (default: OUT/study.sqlite)")
    p.add_argument("--fresh", action="store_true", help="recompute every run")
    p.add_argument("--chunk", type=int, default=None, help="runs per batch and per database transaction (default 512)")
    p.add_argument("--scheduler", help="run on a Dask cluster: the scheduler's address (tcp://host:8786)")
    p.add_argument("--workers", type=int, help="run on a local Dask cluster of N worker processes")
    p.add_argument("--trajectories", action="store_true",
                   help="also store each computed run's trajectory (npz beside the database; runs one at a time)")
    p.add_argument("--json", action="store_true", help="print runs, wall_time_s, steps_per_second and the counts as JSON")
    p.set_defaults(func=_run)


def _specs(args):
    from ..studies import sampling

    specs = [sampling.parse_set(text, "--set") for text in args.sets]
    for flag, name, text in (("--dq1", "dq1", args.dq1), ("--gain", "gain", args.gain), ("--t-max", "t_max", args.t_max)):
        if text is not None:
            spec = sampling.parse_set(f"{name}={text}", flag)
            vals = list(spec.values or ()) + [v for v in (spec.lo, spec.hi) if v is not None]
            if any(isinstance(v, (str, bool)) for v in vals):
                raise UnderwalkError(f"{flag} = {text!r}: give numbers separated by commas, or START:STOP:STEP")
            specs.append(spec)
    if args.no_strike:
        specs.append(sampling.parse_set("stop.foot_strike=false", "--no-strike"))
    return specs


def _run(args) -> int:
    from ..scenario import load_scenario
    from ..sim.io import prepare_out_dir
    from ..studies import sampling
    from ..studies.db import StudyDB
    from ..studies.sweep import DEFAULT_CHUNK, plan_study, run_study

    sc = load_scenario(args.scenario)                    # fail early on a bad file
    specs = _specs(args)
    if args.samples is not None and args.sample == "grid":
        raise UnderwalkError(f"--samples = {args.samples} is for --sample random or lhs (a grid has every combination)")
    if args.chunk is not None and args.chunk < 1:
        raise UnderwalkError(f"--chunk = {args.chunk}: must be a whole number >= 1")
    if args.scheduler is not None and args.workers is not None:
        raise UnderwalkError("--scheduler and --workers cannot be given together: --scheduler uses a running"
                             " cluster, --workers starts a local one")
    points = sampling.points(specs, args.sample, args.samples, args.seed) if specs else [{}]
    for line in sampling.notes(sc.data, [s.name for s in specs], sc.source):
        print(f"  note: {line}", file=sys.stderr)
    out = prepare_out_dir(args.out, "--out")
    t_plan = time.perf_counter()
    try:
        plan = plan_study(sc, points)                     # every value checked before the database is opened
    except UnderwalkError as exc:
        raise _with_flags(exc, args) from None
    db_path = args.db if args.db else out / "study.sqlite"
    with StudyDB(db_path, source="--db" if args.db else "--out") as db:
        meta = db.meta()
        inputs = sampling.inputs_meta(specs, args.sample, args.seed)
        if "scenario" not in meta:
            db.set_meta(scenario=sc.source, inputs=inputs)
        elif meta.get("inputs") != inputs:
            known = {i.get("name") for i in meta.get("inputs", [])}
            db.set_meta(inputs=list(meta.get("inputs", [])) + [i for i in inputs if i.get("name") not in known])
        try:
            report = run_study(sc, points, db, fresh=args.fresh, chunk=DEFAULT_CHUNK if args.chunk is None else args.chunk,
                               scheduler=args.scheduler, workers=args.workers, log=print if not args.json else _quiet,
                               plan=plan)
        except UnderwalkError as exc:
            raise _with_flags(exc, args) from None
        report.wall_time_s = time.perf_counter() - t_plan      # the study: planning (every point checked) and runs
        if args.trajectories:
            _save_trajectories(sc, points, report, db)
        table = db.export(out / "sweep.csv")
    if args.json:
        print(json.dumps({"runs": report.runs, "computed": report.computed, "reused": report.reused,
                          "wall_time_s": report.wall_time_s, "steps_per_second": report.steps_per_second,
                          "counts": report.counts, "db": str(db_path)}))
        return 0
    if report.runs <= 50:
        names = [s.name for s in specs]
        for p, row in zip(points, report.rows):
            label = " ".join(f"{n}={p[n]:g}" if isinstance(p.get(n), float) else f"{n}={p.get(n)}" for n in names)
            mis = row.get("misalignment_max")
            print(f"{label or sc.name:24s} {row['status']:12s} t_end {row['t_end']:.4f} s  step {row['step_length']:.4f} m"
                  + ("" if mis is None else f"  misalignment {mis:.4f} rad"))
    counts = ", ".join(f"{n} {s}" for s, n in sorted(report.counts.items()))
    print(f"{report.runs} runs ({counts}); {report.computed} computed, {report.reused} reused in"
          f" {report.wall_time_s:.2f} s; database: {db_path}" + (f"; table: {table}" if table else ""))
    return 0


def _with_flags(exc: UnderwalkError, args) -> UnderwalkError:
    """The error with ``--set dq1=...`` written as the flag it came from (``--dq1 dq1=...``)."""
    text = str(exc)
    for flag, name, given in (("--dq1", "dq1", args.dq1), ("--gain", "gain", args.gain), ("--t-max", "t_max", args.t_max)):
        if given is not None:
            text = text.replace(f"--set {name}=", f"{flag} {name}=")
    return type(exc)(text)


def _quiet(*_a, **_k) -> None:
    pass


def _save_trajectories(sc, points, report, db) -> None:
    """Store the trajectory of every run that has none yet (single runs: the batch keeps no trajectories)."""
    from ..scenario import Scenario
    from ..studies import sampling

    stored = db.get(set(report.keys))
    todo = {}
    for k, p in zip(report.keys, points):
        if k not in todo and not (stored.get(k) or {}).get("trajectory"):
            todo[k] = p
    rows = []
    for k, p in todo.items():
        res = Scenario(sampling.apply(sc.data, p, sc.source, "--set") if p else sc.data, sc.source).run()
        rel = db.save_trajectory(k, {"t": res.t, "q": res.q, "dq": res.dq, "tau": res.tau, "error": res.error})
        row = dict(stored[k])
        row["trajectory"] = rel
        rows.append(row)
    if rows:
        db.put(rows)
