"""`underwalk sweep` of bench_batch.py's grid (dq1 0.5..2 by 0.005, gain 100 and 1000: 602 runs) into a fresh
database, run in this process three times after a warm-up; prints the best of the rates the command reports
(``--json``'s ``steps_per_second``: the study, from planning to the last database write).
"""

from __future__ import annotations

import contextlib
import io
import json
import tempfile


def main() -> None:
    from underwalk.cli.main import main as cli

    def once() -> float:
        with tempfile.TemporaryDirectory() as tmp:
            argv = ["sweep", "thesis-lagrange4", "--set", f"dq1=0.5:2.0:{1.5 / 300!r}", "--set", "gain=100,1000",
                    "--out", tmp, "--json"]
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                cli(argv)
            said = json.loads(buf.getvalue())
            assert said["runs"] == 602, said
            return float(said["steps_per_second"])

    once()                                   # compile or load the batch; first imports
    print(f"underwalk sweep {max(once() for _ in range(3)):.0f} steps/s")


if __name__ == "__main__":
    main()
