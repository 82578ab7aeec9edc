"""``underwalk walk SCENARIO --steps N``: walk many steps (impacts, relabeling, contact checks)."""

from __future__ import annotations

import json

__all__ = ["register"]


def _run(args) -> int:
    import numpy as np

    from ..scenario import load_scenario
    from ..sim.io import atomic_write, prepare_out_dir, to_jsonable
    from ..walking import walker_from_scenario

    out = prepare_out_dir(args.out) if args.out else None
    sc = load_scenario(args.scenario)
    loop = {k: getattr(args, k) for k in ("rate", "delay", "counts", "noise_std", "velocity", "max_torque",
                                          "plant_error", "seed") if getattr(args, k, None) is not None}
    setup = walker_from_scenario(sc, steps=args.steps, slope=args.slope, mu=args.mu, dq1=args.dq1, gain=args.gain,
                                 realloop=loop or None)
    result = setup.run()
    summary = result.summary()
    summary["scenario"] = sc.name
    sampled = getattr(setup.walker.phase, "report", None)
    if sampled is not None:
        summary["realloop"] = sampled()
    if out is not None:
        import io

        buf = io.BytesIO()
        np.savez_compressed(buf, t=result.t, q=result.q, dq=result.dq, tau=result.tau, step=result.step,
                            stance_foot=result.stance_foot, names=np.array(result.model.coords.names))
        files = [atomic_write(out / "trajectory.npz", buf.getvalue())]
        cols = ["index", "status", "t_start", "duration", "step_length", "speed", "impact_loss", "work",
                "cost_of_transport", "min_normal_force", "max_friction_ratio"]
        rows = [",".join(cols)]
        for s in result.steps:
            d = s.as_dict()
            rows.append(",".join(str(d[c]) for c in cols))
        files.append(atomic_write(out / "steps.csv", "\n".join(rows) + "\n"))
        if not args.no_figures:
            from ..viz.walk import save_walk_figures

            files.extend(save_walk_figures(result, out, animation=True))
            if sampled is not None:
                from ..studies.figures import save_realloop_figure

                files.append(save_realloop_figure(setup.walker.phase, out / "realloop.png"))
        summary["files"] = [str(p) for p in files] + [str(out / "summary.json")]
        atomic_write(out / "summary.json", json.dumps(to_jsonable(summary), indent=1))
    if args.json:
        print(json.dumps(to_jsonable(summary)))
    else:
        print(f"{sc.name}: {result.status}: {result.message}")
        print(f"  {result.steps_completed} of {result.steps_requested} steps, distance {summary['distance']:.4f} m"
              + (f", average speed {summary['average_speed']:.4f} m/s" if summary["average_speed"] else ""))
        last = [s for s in result.steps if s.status == "foot_strike"][-1:] or result.steps[-1:]
        for s in last:
            print(f"  last step: {s.duration:.4f} s, length {s.step_length:.4f} m, impact loss {s.impact_loss:.4g} J")
            if s.post_impact_q is not None:
                print("  post-impact q  = [" + ", ".join(f"{v:.6f}" for v in s.post_impact_q) + "]")
                print("  post-impact dq = [" + ", ".join(f"{v:.6f}" for v in s.post_impact_dq) + "]")
        if sampled is not None:
            r = summary["realloop"]
            print(f"  sampled loop: T_s = {r['rate']:g} s, delay {r['delay_samples']}, velocity"
                  f" {r['sensor']['estimator']}, {r['saturated_samples']} of {r['samples']} samples saturated,"
                  f" plant error {setup.walker.phase.table.get('plant_error', 0.0):g}")
        if out is not None:
            print(f"  wrote {out}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("walk", help="walk a scenario for many steps (impact map, relabeling, contact checks)",
                       description="Walk a scenario for many steps: each step ends at a foot strike, the rigid"
                       " impact map and the relabeling of the legs start the next. Stops at the first step that"
                       " does not end in a valid strike and says why.")
    p.add_argument("scenario", help="scenario name (e.g. compass-gait, thesis-lagrange4) or TOML file")
    p.add_argument("--steps", type=int, default=None, help="number of steps (default: [walk] steps, else 10)")
    p.add_argument("--slope", type=float, default=None, help="ground slope [rad] (default: [ground] slope)")
    p.add_argument("--mu", type=float, default=None, help="friction coefficient (default: [ground] mu, else no limit)")
    p.add_argument("--dq1", type=float, default=None, help="initial dq1 [rad/s]")
    p.add_argument("--gain", type=float, default=None, help="thesis gain K (k1 = k2 = K)")
    g = p.add_argument_group("sampled-data loop (any of these, or a [realloop] table, turns it on; docs/realloop.md)")
    g.add_argument("--rate", type=float, default=None, help="sample period T_s [s] (1e-3: 1 kHz)")
    g.add_argument("--delay", type=int, default=None, help="samples of computation delay (0 or 1)")
    g.add_argument("--quantization", dest="counts", type=float, default=None,
                   help="encoder counts per revolution (every coordinate)")
    g.add_argument("--noise", dest="noise_std", type=float, default=None, help="std of the noise on q [rad]")
    g.add_argument("--velocity", default=None, help="velocity estimator: true, backward, five_point, lowpass,"
                   " butterworth")
    g.add_argument("--max-torque", dest="max_torque", type=float, default=None, help="torque limit [N m] per joint")
    g.add_argument("--plant-error", dest="plant_error", type=float, default=None,
                   help="relative error of every link parameter of the plant, U(-e, e)")
    g.add_argument("--seed", type=int, default=None, help="seed of the plant error and the noise")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    p.add_argument("--out", default=None, help="directory for trajectory.npz, steps.csv, summary.json and figures")
    p.add_argument("--no-figures", action="store_true", help="with --out: no figures or animation")
    p.set_defaults(func=_run)
