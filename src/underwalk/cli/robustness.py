"""``underwalk robustness SCENARIO --samples N --steps K --out DIR``: Monte Carlo over plant error and noise seeds."""

from __future__ import annotations

import json
import sys

__all__ = ["register"]


def _run(args) -> int:
    from ..errors import ConfigError
    from ..scenario import load_scenario
    from ..sim.io import to_jsonable
    from ..studies.robustness import robustness

    sc = load_scenario(args.scenario)
    loop = {k: getattr(args, k) for k in ("rate", "delay", "counts", "noise_std", "velocity", "max_torque",
                                          "plant_error") if getattr(args, k, None) is not None}

    if args.margins is not None:
        return _margins(args, sc, loop)
    if args.samples is None:
        raise ConfigError("--samples is needed (or --margins for the bisection of the settings)")
    from ..progress import progress as bar_of

    failed = [0]
    with bar_of(args.samples if not args.quiet else 0, f"robustness {sc.name}", unit="sample") as bar:
        def progress(done, total, rec, reused):
            # a bar with the rate and time left on a terminal, nothing in a pipe or a log (or with --quiet)
            if not args.quiet:
                failed[0] += 0 if rec["walked"] else 1
                bar.update(1)
                bar.note(f"{failed[0]} did not walk {args.steps} steps")

        res = robustness(sc, samples=args.samples, steps=args.steps, out=args.out, seed=args.seed, realloop=loop,
                         dq1=args.dq1, gain=args.gain, worst=args.worst, figures=not args.no_figures,
                         progress=progress)
    s = res.summary
    if args.json:
        print(json.dumps(to_jsonable(s)))
        return 0
    print(f"{s['scenario']}: {s['walked']} of {s['samples']} samples walked {s['steps']} steps"
          f" ({100 * s['fraction_walked']:.1f} %), plant error {s['realloop'].get('plant_error'):g},"
          f" seed {s['seed']} ({res.computed} computed, {res.reused} reused)")
    print("  statuses: " + ", ".join(f"{k} {v}" for k, v in sorted(s["statuses"].items())))
    for m, q in s["distributions"].items():
        if q is not None:
            print(f"  {m:>18}: median {q['median']:.4g}, 5-95 % [{q['p05']:.4g}, {q['p95']:.4g}], max {q['max']:.4g}")
    for w in s["worst"]:
        print(f"  worst: sample {w['index']} {w['status']} after {w['steps_completed']} steps -> {w['file']}")
    print(f"  wrote {res.out}")
    return 0


def _margins(args, sc, loop) -> int:
    from ..sim.io import atomic_write, prepare_out_dir, to_jsonable
    from ..studies.margins import MARGIN_SETTINGS, margins, margins_table

    out = prepare_out_dir(args.out)
    which = tuple(MARGIN_SETTINGS) if args.margins == "all" else tuple(w.strip() for w in args.margins.split(","))

    def progress(setting, value, steps, status):
        if not args.quiet:
            print(f"  {setting} = {value:.6g}: {status}, {steps} steps", file=sys.stderr, flush=True)

    res = margins(sc, steps=args.steps, seed=args.seed, settings=which, realloop=loop, dq1=args.dq1, gain=args.gain,
                  iterations=args.iterations, progress=progress)
    table = margins_table(res)
    atomic_write(out / "margins.json", json.dumps(to_jsonable(res), indent=1))
    atomic_write(out / "margins.md", table + "\n")
    if args.json:
        print(json.dumps(to_jsonable(res)))
    else:
        print(table)
        print(f"  wrote {out}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("robustness", help="Monte Carlo over perturbed plants and noise seeds (sampled-data loop)",
                       description="Walk N copies of a scenario for K steps under the sampled-data loop, each with"
                       " its own seed for the plant error and the sensor noise; report the fraction that walks K"
                       " steps, the distributions, and save the worst samples as scenario files that reproduce"
                       " them. Resumable: rerun the same command to continue an interrupted study.")
    p.add_argument("scenario", help="scenario name or TOML file (its [realloop] table, if any, is the base)")
    p.add_argument("--samples", type=int, default=None, help="number of samples N (the Monte Carlo study)")
    p.add_argument("--steps", type=int, required=True, help="steps K each sample should walk")
    p.add_argument("--out", required=True, help="study folder (resumed when it holds the same study)")
    p.add_argument("--seed", type=int, default=0, help="the study's seed (default 0)")
    p.add_argument("--worst", type=int, default=3, help="worst samples saved as scenario files (default 3)")
    p.add_argument("--dq1", type=float, default=None, help="initial dq1 [rad/s]")
    p.add_argument("--gain", type=float, default=None, help="thesis gain K (k1 = k2 = K)")
    g = p.add_argument_group("the loop (override the scenario's [realloop] table)")
    g.add_argument("--plant-error", dest="plant_error", type=float, default=None,
                   help="relative error of every link parameter, U(-e, e) (default: the table's, else 0.05)")
    g.add_argument("--rate", type=float, default=None, help="sample period T_s [s] (default 1e-3)")
    g.add_argument("--delay", type=int, default=None, help="samples of computation delay (0 or 1)")
    g.add_argument("--quantization", dest="counts", type=float, default=None, help="encoder counts per revolution")
    g.add_argument("--noise", dest="noise_std", type=float, default=None, help="std of the noise on q [rad]")
    g.add_argument("--velocity", default=None, help="velocity estimator (true, backward, five_point, lowpass,"
                   " butterworth)")
    g.add_argument("--max-torque", dest="max_torque", type=float, default=None, help="torque limit [N m]")
    p.add_argument("--margins", nargs="?", const="all", default=None,
                   help="instead of the Monte Carlo study: bisect plant_error, rate, counts, max_torque (or a comma"
                   " list of them) for the limit at which the gait still walks K steps (margins.json, margins.md)")
    p.add_argument("--iterations", type=int, default=10, help="bisection steps per margin (default 10)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--no-figures", action="store_true", help="no robustness.png")
    p.set_defaults(func=_run)
