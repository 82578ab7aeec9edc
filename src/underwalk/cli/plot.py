"""``underwalk plot STUDY.sqlite --x COL [--y COL] [--color COL] --out fig.png``: a figure of a whole study."""

from __future__ import annotations

import json

__all__ = ["register", "FORMATS"]

#: Output formats, by the suffix of ``--out``.
FORMATS = (".png", ".pdf", ".svg")


def _save(fig, out, dpi: float) -> None:
    """Write the figure atomically: a temporary file in the same folder, then renamed over ``out``."""
    import contextlib
    import os
    import tempfile

    from ..errors import ConfigError

    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=out.suffix, dir=out.parent)
        os.close(fd)
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot write in {out.parent} ({exc.strerror or exc})") from None
    try:
        fig.savefig(tmp, dpi=dpi, format=out.suffix[1:].lower())
        os.chmod(tmp, 0o644)
        os.replace(tmp, out)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise ConfigError(f"--out {out}: cannot write ({exc.strerror or exc})") from None
        raise


def _run(args) -> int:
    import os
    from pathlib import Path

    from .. import _validate as V
    from ..errors import ConfigError
    from ..sim.io import prepare_out_dir, to_jsonable
    from ..studies.db import StudyDB
    from ..studies.plots import choose_plot, draw

    out = Path(args.out)
    if out.suffix.lower() not in FORMATS:
        raise ConfigError(f"--out {args.out}: the suffix says the format: {', '.join(FORMATS)}"
                          f" (not {out.suffix or 'a name without suffix'})")
    if len(os.fsencode(out.name)) > 255:
        raise ConfigError(f"--out {str(out)[:80]}...: the file name is too long (at most 255 bytes)")
    prepare_out_dir(out.parent, "--out (its folder)")        # too long, under a file, not writable: before any work
    if out.is_dir():
        raise ConfigError(f"--out {args.out}: is a directory (give a file name such as fig.png)")
    dpi = V.number(args.dpi, "--dpi", lo=20.0, hi=1200.0)
    where = list(args.where or [])
    with StudyDB(args.study, create=False, source="") as db:
        total = len(db)
        frame = db.dataframe(where, source="--where")
        meta = db.meta()
    if total == 0:
        raise ConfigError(f"{args.study}: the study has no runs yet: nothing to plot")
    if len(frame) == 0:
        raise ConfigError(f"{args.study}: none of its {total} runs matches "
                          + " ".join(f"--where {w!r}" for w in where))
    choice = choose_plot(frame, meta, args.x, args.y, args.color, source=str(args.study))
    fig = draw(choice, frame, meta, source=str(args.study))
    _save(fig, out, dpi)
    counts = {str(k): int(v) for k, v in frame["status"].value_counts().items()}
    if args.json:
        print(json.dumps(to_jsonable({"out": str(out), "kind": choice.kind, "x": choice.x, "y": choice.y,
                                      "color": choice.color, "columns": list(choice.columns), "runs": len(frame),
                                      "total": total, "counts": counts})))
    else:
        of = f" of {total} (--where)" if where else ""
        print(f"wrote {out}: {choice.describe()}; {len(frame)} runs{of}: "
              + ", ".join(f"{s} {n}" for s, n in counts.items()))
    return 0


def register(sub) -> None:
    p = sub.add_parser("plot", help="a figure of a study database: a metric against a swept value, a heat map,"
                       " a scatter matrix",
                       description="Draw a study (an .sqlite file written by underwalk sweep and the other studies)."
                       " --x only: a metric (--y or --color, default step_length) against the input, one line per"
                       " status. --x and --y two inputs: a heat map of their grid (a scatter for a random or LHS"
                       " sample) coloured by --color (a metric, or status: the default). Neither: the scatter"
                       " matrix of every input. Failed runs carry an X. docs/studies.md.")
    p.add_argument("study", help="the study database (an .sqlite file)")
    p.add_argument("--x", default=None, metavar="COL", help="the column on the horizontal axis (a swept input)")
    p.add_argument("--y", default=None, metavar="COL",
                   help="a second input (heat map or scatter), or a metric against --x (lines)")
    p.add_argument("--color", default=None, metavar="COL",
                   help="a metric (t_end, step_length, ...) or status (categorical); in a line plot, the metric")
    p.add_argument("--where", action="append", metavar="EXPR",
                   help="only the runs where EXPR holds, as in underwalk runs: gain=100, status!=scuff,"
                   " dq1>=1.0 (repeat: all must hold)")
    p.add_argument("--out", required=True, metavar="FILE", help="the figure: FILE.png, FILE.pdf or FILE.svg")
    p.add_argument("--dpi", type=float, default=120.0, help="resolution of a PNG (default 120)")
    p.add_argument("--json", action="store_true", help="print what was drawn as one JSON object")
    p.set_defaults(func=_run)
