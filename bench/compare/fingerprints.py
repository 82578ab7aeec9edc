"""Fingerprints of several runs at full precision: the same output from two trees means the same numbers.

Covers the thesis step (DP5 and DOP853, gains 100 and 1000), the three-link walker, the embedding, the
regression and Acrobot scenarios, five compass-gait steps and a batch of eight. Run it under each tree
(``ab.py fingerprints.py``) and compare the lines; a speed change that keeps the arithmetic prints the same.
"""

from __future__ import annotations

import hashlib

import numpy as np


def digest(a) -> str:
    return hashlib.sha1(np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes()).hexdigest()[:16]


def main() -> None:
    from underwalk.scenario import load_scenario
    from underwalk.studies.batch import run_batch
    from underwalk.walking import walk_scenario

    out = []
    sc = load_scenario("thesis-lagrange4")
    for gain in (100.0, 1000.0):
        for method in ("DP5", "DOP853"):
            r = (sc if method == "DP5" else sc.with_changes(run={"method": "DOP853"})).run(dq1=1.4, gain=gain)
            out.append(f"lagrange4 {gain} {method} {r.status} {r.t_end!r} {digest(r.x)} {digest(r.tau)}"
                       f" {digest(r.error)} {r.stats}")
    for name in ("three-link-walker", "thesis-embedding", "thesis-regression", "thesis-acrobot"):
        r = load_scenario(name).run()
        out.append(f"{name} {r.status} {r.t_end!r} {digest(r.x)} {r.stats}")
    w = walk_scenario(load_scenario("compass-gait"), steps=5)
    out.append(f"compass-gait walk {w.status} {digest(w.q)} {w.steps[-1]}")
    points = [{"dq1": d, "gain": g} for g in (100.0, 1000.0) for d in (0.5, 1.0, 1.5, 2.0)]
    res = run_batch(sc, points)
    out.append(f"batch {digest(res.nfev)} {[str(s) for s in res.status]}")
    print("\n".join(out))


if __name__ == "__main__":
    main()
