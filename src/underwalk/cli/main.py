"""``underwalk`` command line: a thin ``main(argv) -> int`` over library calls."""

from __future__ import annotations

import argparse
import sys

from ..errors import UnderwalkError

__all__ = ["main", "entry"]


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
    sys.exit(main())
