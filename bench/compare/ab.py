"""Run one of this folder's scripts under two source trees, alternated or side by side, and print each line.

    git worktree add ../underwalk-old <commit>
    python bench/compare/ab.py ../underwalk-old/src src steptime.py --rounds 3
    python bench/compare/ab.py ../underwalk-old/src src cold.py --side-by-side

Each tree imports from its own ``src`` (``PYTHONPATH``) and keeps a code cache of its own (kept between
invocations, under the system's temporary folder), so that both compile their own code once. Every run gets
one numba thread unless ``--threads`` says more. The VM's speed swings up to 1.6x within minutes.
Alternating old and new, or running them at once, one per core (``--side-by-side``), compares them at the
same state; a difference smaller than the spread of the rounds is not one.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def cache_of(src: Path) -> Path:
    tag = hashlib.sha1(str(src).encode()).hexdigest()[:10]
    return Path(tempfile.gettempdir()) / f"underwalk-ab-{tag}"


def start(label: str, src: Path, script: Path, threads: int) -> tuple[str, subprocess.Popen]:
    env = dict(os.environ, PYTHONPATH=str(src), UNDERWALK_CACHE_DIR=str(cache_of(src)), NUMBA_NUM_THREADS=str(threads),
               MPLBACKEND="Agg")
    return label, subprocess.Popen([sys.executable, str(script)], env=env, stdout=subprocess.PIPE, text=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path, help="the old tree's src folder")
    ap.add_argument("new", type=Path, help="the new tree's src folder")
    ap.add_argument("script", help="a script of bench/compare (steptime.py, batchmin.py, cold.py, fingerprints.py)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--side-by-side", action="store_true", help="run old and new at once, one per core")
    ap.add_argument("--threads", type=int, default=1, help="numba's thread count in each run (default 1)")
    args = ap.parse_args()
    script = HERE / args.script
    if args.threads < 1 or (args.side_by_side and args.threads > 1):
        sys.exit("ab.py: --threads must be >= 1, and 1 with --side-by-side (one core each)")
    if not script.is_file():
        sys.exit(f"ab.py: no script {args.script!r} in {HERE}")
    trees = [("old", args.old.resolve()), ("new", args.new.resolve())]
    for label, src in trees:
        if not (src / "underwalk" / "__init__.py").is_file():
            sys.exit(f"ab.py: {label} = {src} holds no underwalk package")
    for _ in range(args.rounds):
        batches = [trees] if args.side_by_side else [[t] for t in trees]
        for batch in batches:
            procs = [start(label, src, script, args.threads) for label, src in batch]
            for label, p in procs:
                out, _ = p.communicate()
                for line in out.splitlines():
                    print(f"{label}: {line}", flush=True)
                if p.returncode:
                    sys.exit(f"ab.py: {label} exited with {p.returncode}")


if __name__ == "__main__":
    main()
