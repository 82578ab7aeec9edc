"""Margins of a gait under the realistic loop: how far one setting can go before the gait stops walking K steps.

:func:`margins` bisects one setting of the ``[realloop]`` table at a time (the
others as the scenario and the overrides give them) between a value at which
the gait walks K steps and one at which it does not:

==============  ======================================  ==========================  =====================
setting         searched                                 walks at                    fails at (tried)
==============  ======================================  ==========================  =====================
plant_error     the largest relative model error         0 (the nominal plant)       0.5
rate            the longest sample period T_s [s]        1e-5 s                      0.1 s
counts          the coarsest encoder [counts/rev]        2^40                        16
max_torque      the lowest torque limit [N m]            the run's peak command      1e-3 N m
==============  ======================================  ==========================  =====================

``plant_error`` moves along one fixed direction: ``perturbed_plant`` scales
its ``U(-1, 1)`` draws (fixed by the seed) by the tolerance, so the bisection is
over the size of one perturbation. ``rate`` and ``counts`` are bisected in log
space (``counts`` rounded to integers), the others linearly. The outcome
"walks K steps" is assumed monotone in the setting; where it is not (a gait
with little margin, docs/realloop.md) the bisection returns one boundary
bracket, and ``non_monotone`` counts the failing values tested beyond the
walking end of the bracket's side (evidence against monotonicity; 0 does not
prove it). Every search is bounded (``iterations`` bisection steps plus the two
end checks).
"""

from __future__ import annotations

import math

from .. import _validate as V
from ..errors import ConfigError

__all__ = ["margins", "margins_table", "MARGIN_SETTINGS"]

#: setting -> (walking end, failing end, log-space bisection, integer, unit, meaning)
MARGIN_SETTINGS = {
    "plant_error": (0.0, 0.5, False, False, "", "largest relative error of every link parameter"),
    "rate": (1e-5, 0.1, True, False, "s", "longest sample period T_s"),
    "counts": (2.0 ** 40, 16.0, True, True, "counts/rev", "coarsest encoder"),
    "max_torque": (None, 1e-3, False, False, "N m", "lowest torque limit (every joint)"),
}


def margins(sc, *, steps: int, seed: int = 0, settings=tuple(MARGIN_SETTINGS), realloop: dict | None = None,
            dq1: float | None = None, gain: float | None = None, iterations: int = 10, progress=None) -> dict:
    """Bisect each of ``settings`` (keys of :data:`MARGIN_SETTINGS`) for the gait of ``sc``.

    Returns
    -------
    dict
        JSON-ready: per setting ``{"walks": v_ok, "fails": v_bad, "meaning", "unit", "trials": [(v, steps,
        status), ...]}`` (``fails`` None when even the failing end walks: the margin is beyond the range),
        plus the base settings. ``progress(setting, value, steps, status)`` after each walk.
    """
    from ..hybrid.sampled import REALLOOP_KEYS
    from ..walking import walker_from_scenario
    from .robustness import _study_scenario

    K = V.integer(steps, "--steps", lo=1, hi=1000)
    seed = V.integer(seed, "--seed", lo=0, hi=2 ** 63 - 1)
    iters = V.integer(iterations, "--iterations", lo=1, hi=40)
    for s in settings:
        if s not in MARGIN_SETTINGS:
            raise ConfigError(f"margin setting {s!r}: one of {', '.join(MARGIN_SETTINGS)}")
    sc = _study_scenario(sc, dq1, gain)
    base = {**sc.data.get("realloop", {}), **(realloop or {}), "seed": seed}
    base.setdefault("rate", 1e-3)
    for key, val in base.items():
        REALLOOP_KEYS[key](f"realloop.{key}", val)

    def walk(table):
        setup = walker_from_scenario(sc, steps=K, realloop=table)
        res = setup.run()
        return res, setup.walker.phase

    out = {"scenario": sc.name, "steps": K, "seed": seed, "base": dict(base), "margins": {}}
    for s in settings:
        ok, bad, logsp, integer, unit, meaning = MARGIN_SETTINGS[s]
        trials = []

        def test(v, s=s, trials=trials, integer=integer):
            res, _ = walk({**base, s: (int(round(v)) if integer else v)})
            trials.append([v, res.steps_completed, res.status])
            if progress is not None:
                progress(s, v, res.steps_completed, res.status)
            return res.status == "completed"

        if s == "max_torque":
            res, phase = walk({k: v for k, v in base.items() if k != "max_torque"})
            ok = 1.001 * max(phase.report()["peak_command"] or [0.0])
            trials.append([math.inf, res.steps_completed, res.status])
            good_ok = res.status == "completed"
            if ok <= 0:
                out["margins"][s] = {"walks": 0.0, "fails": None, "meaning": meaning, "unit": unit, "trials": trials}
                continue
        else:
            good_ok = test(ok)
        if not good_ok:
            out["margins"][s] = {"walks": None, "fails": ok, "meaning": meaning, "unit": unit, "trials": trials,
                                 "note": "does not walk even at the walking end"}
            continue
        if test(bad):
            out["margins"][s] = {"walks": bad, "fails": None, "meaning": meaning, "unit": unit, "trials": trials,
                                 "note": "walks even at the failing end of the range"}
            continue
        lo, hi = ok, bad          # lo walks, hi fails
        for _ in range(iters):
            mid = math.sqrt(lo * hi) if logsp else 0.5 * (lo + hi)
            if integer and int(round(mid)) in (int(round(lo)), int(round(hi))):
                break
            if test(mid):
                lo = mid
            else:
                hi = mid
        walked = sorted(v for v, _, st in trials if st == "completed" and math.isfinite(v))
        failed = sorted(v for v, _, st in trials if st != "completed" and math.isfinite(v))
        # monotone in the direction "ok -> bad": a failure closer to ok than some walker contradicts it
        if ok < bad:
            contra = sum(1 for f in failed if any(w > f for w in walked))
        else:
            contra = sum(1 for f in failed if any(w < f for w in walked))
        out["margins"][s] = {"walks": int(round(lo)) if integer else lo, "fails": int(round(hi)) if integer else hi,
                             "meaning": meaning, "unit": unit, "trials": trials, "non_monotone": contra}
    return out


def margins_table(result: dict) -> str:
    """The margins as a Markdown table (one row per setting)."""
    rows = [f"margins of {result['scenario']} ({result['steps']} steps, seed {result['seed']})", "",
            "| setting | walks at | fails at | meaning |", "|---|---|---|---|"]
    for s, m in result["margins"].items():
        def fmt(v, unit=m["unit"]):
            return "-" if v is None else f"{v:.4g} {unit}".strip()

        note = f" ({m['note']})" if m.get("note") else (" (not monotone)" if m.get("non_monotone") else "")
        rows.append(f"| {s} | {fmt(m['walks'])} | {fmt(m['fails'])} | {m['meaning']}{note} |")
    return "\n".join(rows)
