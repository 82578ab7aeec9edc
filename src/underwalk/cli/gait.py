"""``underwalk gait SCENARIO`` (the periodic gait and its stability) and ``underwalk bifurcation``."""

from __future__ import annotations

import json

from ..errors import UnderwalkError

__all__ = ["register"]


def _gait(args) -> int:
    from .. import _validate as V
    from ..scenario import load_scenario
    from ..sim.io import atomic_write, prepare_out_dir, to_jsonable
    from ..walking import find_gait

    for flag, val in (("--basin-span", args.basin_span), ("--basin-steps", args.basin_steps)):
        if val is not None and not args.basin:
            raise UnderwalkError(f"{flag} = {val:g} applies only with --basin N")
    args.basin_span = 0.5 if args.basin_span is None else args.basin_span
    args.basin_steps = 20 if args.basin_steps is None else args.basin_steps
    max_iter = V.integer(args.max_iter, "--max-iter", lo=1, hi=1000)
    out = prepare_out_dir(args.out) if args.out else None
    sc = load_scenario(args.scenario)
    fp = find_gait(sc, tol=args.tol, max_iter=max_iter, slope=args.slope, dq1=args.dq1, gain=args.gain)
    d = fp.as_dict()
    d["scenario"] = sc.name
    if args.basin and fp.converged:
        from ..walking import gait_basin

        b = gait_basin(sc, fp, grid=V.integer(args.basin, "--basin", lo=2, hi=41),
                       span=V.number(args.basin_span, "--basin-span", lo=0.0, lo_open=True, hi=5.0, unit="rad/s"),
                       steps=V.integer(args.basin_steps, "--basin-steps", lo=1, hi=1000), slope=args.slope,
                       dq1=args.dq1, gain=args.gain)
        d["basin"] = {"coords": list(b.coords), "fraction_walked": b.fraction_walked,
                      "fraction_converged": b.fraction_converged, "steps": b.steps}
    if out is not None:
        atomic_write(out / "fixed_point.json", json.dumps(to_jsonable(d), indent=1))
        fig = fp.plot()
        fig.savefig(out / "multipliers.png", dpi=110)
        d["files"] = [str(out / "fixed_point.json"), str(out / "multipliers.png")]
        if args.basin and fp.converged:
            b.plot().savefig(out / "basin.png", dpi=110)
            d["files"].append(str(out / "basin.png"))
    if args.json:
        print(json.dumps(to_jsonable(d)))
    else:
        print(f"{sc.name}: {fp.status}: {fp.message}")
        if fp.converged:
            print("  fixed point q  = [" + ", ".join(f"{v:.8f}" for v in fp.q) + "]")
            print("  fixed point dq = [" + ", ".join(f"{v:.8f}" for v in fp.dq) + "]")
            print(f"  period {fp.period:.6f} s, step length {fp.step_length:.6f} m, speed {fp.speed:.6f} m/s")
            if fp.multipliers is not None:
                mus = ", ".join(f"{z.real:+.5f}{z.imag:+.5f}j" for z in fp.multipliers)
                print(f"  multipliers: {mus}")
                print(f"  {'stable' if fp.stable else 'unstable'} (max |lambda| = {fp.max_multiplier:.5f})")
            if "basin" in d:
                bd = d["basin"]
                print(f"  basin: {100 * bd['fraction_walked']:.0f}% of the perturbed starts walk {bd['steps']} steps,"
                      f" {100 * bd['fraction_converged']:.0f}% converge to the gait")
    return 0 if fp.converged else 1


def _bifurcation(args) -> int:
    from .. import _validate as V
    from ..scenario import load_scenario
    from ..sim.io import atomic_write, prepare_out_dir, to_jsonable
    from ..walking import bifurcation_scenario
    from .main import _values

    out = prepare_out_dir(args.out)
    sc = load_scenario(args.scenario)
    values = _values(args.range, "--range")
    transient = V.integer(args.transient, "--transient", lo=0, hi=100_000)
    record = V.integer(args.record, "--record", lo=1, hi=10_000)
    b = bifurcation_scenario(sc, args.param, values, transient=transient, record=record)
    d = b.as_dict()
    atomic_write(out / "bifurcation.json", json.dumps(to_jsonable(d), indent=1))
    fig = b.plot()
    fig.savefig(out / "bifurcation.png", dpi=110)
    # per value: the attractor's period, "none" (no period up to detect_period's bound: aperiodic or not yet
    # settled) or, where the walk failed, its status (e.g. "fall")
    marks = [str(p) if st == "ok" and p else ("none" if st == "ok" else st)
             for p, st in zip(d["period"], d["status"])]
    print(f"{sc.name}: {args.param} over {len(values)} values; periods "
          + ", ".join(f"{v:g}:{m}" for v, m in zip(values, marks)))
    print(f"  wrote {out / 'bifurcation.json'}, {out / 'bifurcation.png'}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("gait", help="the periodic gait of a scenario: fixed point, multipliers, stability",
                       description="Find the period-one gait of a walking scenario by Newton on the post-impact"
                       " Poincare section, starting from the scenario's initial state, with the multipliers of the"
                       " step map (central differences on the section coordinates).")
    p.add_argument("scenario", help="scenario name (e.g. compass-gait) or TOML file")
    p.add_argument("--slope", type=float, default=None, help="ground slope [rad] (default: [ground] slope)")
    p.add_argument("--dq1", type=float, default=None, help="initial dq1 [rad/s] (the Newton start)")
    p.add_argument("--gain", type=float, default=None, help="thesis gain K (k1 = k2 = K)")
    p.add_argument("--tol", type=float, default=1e-10, help="residual tolerance on the section (default 1e-10)")
    p.add_argument("--max-iter", type=int, default=30, help="Newton iterations at most (default 30)")
    p.add_argument("--basin", type=int, default=0, metavar="N",
                   help="also the basin of attraction: an N x N grid of perturbations of the post-impact velocities")
    p.add_argument("--basin-span", type=float, default=None, help="half-width of the basin grid [rad/s] (default 0.5)")
    p.add_argument("--basin-steps", type=int, default=None, help="steps each perturbed start walks (default 20)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON line")
    p.add_argument("--out", default=None, help="directory for fixed_point.json, multipliers.png (and basin.png)")
    p.set_defaults(func=_gait)

    b = sub.add_parser("bifurcation", help="sweep a parameter and follow the gait's attractor (period doubling)",
                       description="Sweep a scenario parameter, walk transient steps at each value (continuing from"
                       " the previous value's state), record the post-impact stance angle of the next steps, and"
                       " draw the bifurcation diagram.")
    b.add_argument("scenario")
    b.add_argument("--param", required=True, help="slope, mu, dq1 or gain")
    b.add_argument("--range", required=True, help="A:B:STEP (inclusive) or a comma-separated list")
    b.add_argument("--transient", type=int, default=60, help="steps discarded at each value (default 60)")
    b.add_argument("--record", type=int, default=16, help="steps recorded at each value (default 16)")
    b.add_argument("--out", required=True, help="directory for bifurcation.json and bifurcation.png")
    b.set_defaults(func=_bifurcation)
