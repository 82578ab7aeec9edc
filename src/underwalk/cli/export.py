"""``underwalk export SCENARIO --lang c --out DIR``: a scenario's controller as plain C99.

The command line twin of :func:`underwalk.export.export_c`: the scenario gives
the robot, the constraints and the gains (the ``[control]`` table, as
``underwalk simulate`` reads it); the options give the phase variable, the
torque limits and the phase margin. A scenario with ``method = "embedding"``
is exported with :func:`underwalk.export.export_embedding_c`: its controller
is built from the ``[embedding]`` table as ``underwalk simulate`` builds it,
and the C function is ``uw_control_t(t, q, dq, tau)`` (the law is indexed by
time). See ``docs/export.md``.
"""

from __future__ import annotations

import json
import math

from ..errors import ConfigError

__all__ = ["register"]


def _numbers(text: str, what: str) -> list[float]:
    out = []
    for i, part in enumerate(str(text).split(",")):
        try:
            v = float(part)
        except ValueError:
            raise ConfigError(f"{what} = {text!r}: entry {i + 1} ({part.strip()!r}) is not a number") from None
        if not math.isfinite(v):
            raise ConfigError(f"{what} = {text!r}: entry {i + 1} must be finite")
        out.append(v)
    return out


def _run(args) -> int:
    from ..export import export_c
    from ..scenario import gains_from, load_scenario
    from ..sim.io import prepare_out_dir

    sc = load_scenario(args.scenario)
    if sc.method == "embedding":
        return _run_embedding(sc, args)
    if args.time_margin is not None:
        raise ConfigError(f"--time-margin = {args.time_margin!r}: applies only to an embedding scenario"
                          f" (scenario.method = 'embedding'); {sc.source} has method = {sc.method!r}")
    if sc.method != "three-constraints":
        raise ConfigError(f"{sc.source}: scenario.method = {sc.method!r} has no virtual-constraint controller to"
                          " export (only method = 'three-constraints' does)")
    model, cs = sc.robot(), sc.constraints()
    gains = gains_from(sc.data.get("control", {}), cs.k, args.gain)
    phase = None if args.phase is None else _numbers(args.phase, "--phase")
    lim = None
    if args.max_torque is not None:
        lim = _numbers(args.max_torque, "--max-torque")
        if len(lim) == 1:
            lim = lim * cs.k
    tol = args.singular_tol
    if tol is None:
        tol = float(sc.data.get("stop", {}).get("singular_tol", 1e-6))
    out = prepare_out_dir(args.out, "--out")
    margin = 0.05 if args.margin is None else args.margin
    exp = export_c(model, cs, gains, out, phase=phase, max_torque=lim, margin=margin, singular_tol=tol,
                   title=sc.name)
    if args.json:
        info = {"out_dir": str(exp.out_dir), "files": [str(p) for p in exp.files], "n_q": exp.n_q,
                "n_tau": exp.n_tau, "coordinates": list(exp.coordinates),
                "actuated": [exp.coordinates[i] for i in exp.actuated], "phase": list(exp.phase),
                "domain": list(exp.domain), "theta_range": list(exp.theta_range), "singular_tol": exp.singular_tol,
                "max_torque": None if exp.max_torque is None else list(exp.max_torque),
                "gains": {"k1": list(gains.k1), "k2": list(gains.k2)},
                "input_matrix": model.input_matrix().tolist()}
        print(json.dumps(info))
        return 0
    names = exp.coordinates
    theta = " + ".join((nm if c == 1.0 else f"{c:g}*{nm}") for c, nm in zip(exp.phase, names) if c != 0.0)
    print(f"{sc.name}: {model.name}, constraints {cs.name}, k1 = {list(gains.k1)}, k2 = {list(gains.k2)}")
    print(f"  uw_control(q[{exp.n_q}], dq[{exp.n_q}], tau[{exp.n_tau}]): q = ({', '.join(names)}),"
          f" tau for {', '.join(names[i] for i in exp.actuated)}")
    print(f"  phase theta = {theta}, accepted in [{exp.theta_range[0]:.6g}, {exp.theta_range[1]:.6g}] rad"
          f" (domain [{exp.domain[0]:.6g}, {exp.domain[1]:.6g}] + margin {margin:g})")
    if model.has_motor_map:
        P = model.params
        moved = [f"{names[k]}'s against {P.links[P.motor_against[model.coords.order[k]]].name}"
                 for k in model.actuated_indices
                 if P.motor_against[model.coords.order[k]] != P.parents[model.coords.order[k]]]
        print(f"  motors: {', '.join(moved)} (motor map: tau = uw_motor_inv (D ddq + h)[q_a])")
    return _print_files(exp)


def _print_files(exp) -> int:
    """The end of an export's report: saturation, the files written, how to build them."""
    print("  saturation: " + ("none" if exp.max_torque is None
                              else ", ".join(f"{v:g}" for v in exp.max_torque) + " N m"))
    for p in exp.files:
        print(f"  wrote {p}")
    print(f"  build: cd {exp.out_dir} && make   (or: cc -std=c99 -O2 -o uw_main main.c underwalk_controller.c -lm)")
    return 0


def _embedding_controller(sc):
    """The scenario's Acrobot-embedding controller, built from ``[embedding]`` as ``underwalk simulate`` builds it."""
    return sc.embedding_controller()


def _run_embedding(sc, args) -> int:
    import inspect

    from ..embedding import simulate_embedding
    from ..export import export_embedding_c
    from ..sim.io import prepare_out_dir

    for flag, value in (("--gain", args.gain), ("--phase", args.phase), ("--margin", args.margin)):
        if value is not None:
            raise ConfigError(f"{flag} = {value!r}: does not apply to {sc.source} (scenario.method = 'embedding':"
                              " its feedback is a time-varying LQR along a reference in time; see --time-margin)")
    lim = None
    if args.max_torque is not None:
        lim = _numbers(args.max_torque, "--max-torque")
        if len(lim) == 1:
            lim = lim * 3
    tol = args.singular_tol
    if tol is None:
        default = inspect.signature(simulate_embedding).parameters["singular_tol"].default
        tol = float(sc.data.get("stop", {}).get("singular_tol", default))
    margin = 0.0 if args.time_margin is None else args.time_margin
    if not (math.isfinite(margin) and margin >= 0):
        raise ConfigError(f"--time-margin = {margin!r}: must be a finite number of seconds >= 0")
    ctl = _embedding_controller(sc)
    out = prepare_out_dir(args.out, "--out")
    exp = export_embedding_c(ctl, out, max_torque=lim, singular_tol=tol, time_margin=margin, title=sc.name)
    if args.json:
        phased = exp.design == "transverse-lqr"
        info = {"out_dir": str(exp.out_dir), "files": [str(p) for p in exp.files],
                "function": "uw_control" if phased else "uw_control_t", "design": exp.design,
                "n_q": exp.n_q, "n_tau": exp.n_tau, "coordinates": list(exp.coordinates),
                "actuated": [exp.coordinates[i] for i in exp.actuated], "step_time": exp.step_time,
                "t_valid": exp.t_valid, "t_range": list(exp.t_range), "q2_range": list(exp.q2_range),
                "singular_tol": exp.singular_tol, "gain_points": exp.gain_points,
                "max_torque": None if exp.max_torque is None else list(exp.max_torque),
                "knee_gains": {"kp": ctl.knee_gains.kp, "kd": ctl.knee_gains.kd}}
        print(json.dumps(info))
        return 0
    names = exp.coordinates
    print(f"{sc.name}: {ctl.model.name}, Acrobot embedding, reference step T = {exp.step_time:.6g} s"
          f" (defined on [0, {exp.t_valid:.6g}] s)")
    coords = f"q = ({', '.join(names)}), tau for {', '.join(names[i] for i in exp.actuated)}"
    knees = f"knee PD kp = {ctl.knee_gains.kp:g}, kd = {ctl.knee_gains.kd:g}"
    if exp.design == "transverse-lqr":
        print(f"  uw_control(q[{exp.n_q}], dq[{exp.n_q}], tau[{exp.n_tau}]) (and uw_control_t, whose t is not read):"
              f" {coords}")
        print(f"  accepted: q2 in [{exp.q2_range[0]:.6g}, {exp.q2_range[1]:.6g}] rad")
        print(f"  feedback (design transverse-lqr): reference and LQR gain read at the phase of the centre of mass"
              f" ({exp.gain_points}-point table); {knees}; singular when |det beta| < {exp.singular_tol:g} N m/rad")
    else:
        print(f"  uw_control_t(t, q[{exp.n_q}], dq[{exp.n_q}], tau[{exp.n_tau}]): t since the start of the step [s],"
              f" {coords}")
        print(f"  accepted: t in [{exp.t_range[0]:.6g}, {exp.t_range[1]:.6g}] s (time margin {margin:g}),"
              f" q2 in [{exp.q2_range[0]:.6g}, {exp.q2_range[1]:.6g}] rad")
        print(f"  feedback: LQR gain K(t) from a {exp.gain_points}-point table; {knees};"
              f" singular when |det beta| < {exp.singular_tol:g} N m/rad")
    return _print_files(exp)


def register(sub) -> None:
    """Add the ``export`` subcommand to ``sub`` (the subparsers of :func:`underwalk.cli.main.build_parser`)."""
    p = sub.add_parser("export", help="write a scenario's controller as plain C99 (uw_control, main.c, Makefile)",
                       description="Write the virtual-constraint controller of a scenario (thesis 4.3-4.9: the"
                       " model's D and C dq + G, the constraints with their derivatives, the feedback law,"
                       " optional saturation) as a C99 library: underwalk_controller.h/.c with"
                       " int uw_control(const double *q, const double *dq, double *tau), an example main.c that"
                       " reads states from stdin and prints torques, a Makefile and a README. An embedding"
                       " scenario (method = 'embedding', thesis 4.1.2) is exported as"
                       " int uw_control_t(double t, const double *q, const double *dq, double *tau), t the time"
                       " since the start of the step.")
    p.add_argument("scenario", help="scenario name (e.g. thesis-lagrange4) or TOML file")
    p.add_argument("--lang", choices=["c"], default="c", help="target language (only c)")
    p.add_argument("--out", required=True, help="directory to write (created)")
    p.add_argument("--gain", type=float, default=None,
                   help="thesis gain K (k1 = k2 = K) instead of the scenario's (not for an embedding scenario)")
    p.add_argument("--phase", default=None,
                   help="phase variable weights c1,...,cn (theta = c.q; default: the unactuated coordinate)")
    p.add_argument("--max-torque", default=None,
                   help="torque limit [N m]: one value for every actuated joint or one per joint, comma-separated")
    p.add_argument("--margin", type=float, default=None,
                   help="[rad] accept the phase this far outside the constraints' domain (default 0.05)")
    p.add_argument("--time-margin", type=float, default=None,
                   help="[s] embedding only: accept t this far outside the reference's [0, t_valid] (default 0)")
    p.add_argument("--singular-tol", type=float, default=None,
                   help="singular when |den| < tol * D_uu (embedding: |det beta| < tol N m/rad; default: the"
                        " scenario's stop.singular_tol, else 1e-6, embedding 0.02)")
    p.add_argument("--json", action="store_true", help="print what was written as one JSON line")
    p.set_defaults(func=_run)
