"""Monte Carlo robustness of a gait under the realistic loop: perturbed plants and noise seeds.

:func:`robustness` walks ``samples`` copies of a scenario for ``steps`` steps,
each under the sampled-data loop of the scenario's ``[realloop]`` table (plus
overrides) with its own seed: sample ``i`` has seed
``s_i = SeedSequence([seed, i])`` (one 63-bit integer), which fixes both its
perturbed plant (each link parameter scaled by ``1 + U(-plant_error,
plant_error)``) and its sensor noise (:func:`underwalk.hybrid.sampled.child_seeds`).
A sample is therefore its scenario plus ``realloop.seed = s_i``: the worst
cases are written as such scenario files, and ``underwalk walk FILE``
reproduces them.

Output folder::

    study.json              the study's settings and their key (SHA-256)
    study.sqlite            the study database (underwalk.studies.db): one row per sample, written in a
                            transaction of its own when it is done (``underwalk runs DIR/study.sqlite``)
    summary.json            fraction that walked K steps, quantiles of the metrics, worst cases
    worst/sample-NNNNN.toml the worst samples as scenario files
    robustness.png          distributions

Resumable: a sample stored in the database with the study's key is read, not
recomputed; a folder holding another study (other key) is refused. An
interrupted study (Ctrl-C, a killed process) loses at most the sample that was
running.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import _validate as V
from .. import limits
from ..errors import ConfigError, UnderwalkError

__all__ = ["robustness", "RobustnessResult", "sample_seed", "DEFAULT_PLANT_ERROR", "STUDY_VERSION"]

#: the plant error of a study whose scenario and overrides give none (5 %: the embedding's failure point, docs/embedding.md)
DEFAULT_PLANT_ERROR = 0.05
#: bumped when a sample's content changes meaning (part of the study key)
STUDY_VERSION = 1
_METRICS = ("steps_completed", "mean_step_length", "mean_speed", "peak_torque", "max_output_error",
            "saturated_samples")


def sample_seed(seed: int, index: int) -> int:
    """The seed of sample ``index`` of a study with seed ``seed`` (numpy SeedSequence([seed, index]), 63 bits)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1, np.uint64)[0] >> np.uint64(1))


@dataclass
class RobustnessResult:
    """A finished study: ``records`` (one dict per sample, by index), ``summary`` (JSON-ready), ``out``."""

    out: Path
    records: list
    summary: dict
    computed: int
    reused: int

    @property
    def fraction_walked(self) -> float:
        return self.summary["fraction_walked"]


def _study_scenario(sc, dq1, gain):
    from ..scenario import Scenario, check_scenario_data

    data = copy.deepcopy(sc.data)
    if dq1 is not None:
        data["initial"]["dq"][0] = V.number(dq1, "--dq1", unit="rad/s")
    if gain is not None:
        data["control"] = {"gain": V.number(gain, "--gain", lo=0.0)}
    check_scenario_data(data, sc.source)
    return Scenario(data, sc.source)


def _record(index: int, seed_i: int, res, phase, key: str) -> dict:
    done = [s for s in res.steps if s.status == "foot_strike"]
    rep = phase.report()
    peak = max((float(np.max(s.peak_torque)) for s in res.steps if s.peak_torque.size), default=0.0)
    return {"index": index, "seed": seed_i, "key": key, "status": res.status, "message": res.message,
            "steps_completed": res.steps_completed, "walked": res.status == "completed",
            "t_end": float(res.t[-1]), "step_lengths": [s.step_length for s in done],
            "speeds": [s.speed for s in done],
            "mean_step_length": float(np.mean([s.step_length for s in done])) if done else None,
            "mean_speed": float(np.mean([s.speed for s in done])) if done else None,
            "peak_torque": peak, "max_output_error": rep["max_output_error"],
            "saturated_samples": rep["saturated_samples"], "samples": rep["samples"],
            "plant": [float(v) for v in phase.plant.p]}


def _row(key: str, sc, rec: dict) -> dict:
    """The study-database row of one sample (its inputs, the metrics, the whole record)."""
    return {"key": key, "scenario": sc.source, "status": rec["status"], "message": rec["message"],
            "success": bool(rec["walked"]), "inputs": {"sample": rec["index"], "seed": rec["seed"]},
            "t_end": rec["t_end"], "step_length": rec["mean_step_length"], "peak_torque": rec["peak_torque"],
            "steps": rec["steps_completed"], "summary": rec}


def _quantiles(vals) -> dict | None:
    v = np.array([x for x in vals if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return None
    q = np.quantile(v, [0.0, 0.05, 0.5, 0.95, 1.0])
    return {"n": int(v.size), "min": q[0], "p05": q[1], "median": q[2], "p95": q[3], "max": q[4],
            "mean": float(v.mean())}


def robustness(sc, *, samples: int, steps: int, out, seed: int = 0, realloop: dict | None = None,
               dq1: float | None = None, gain: float | None = None, worst: int = 3, figures: bool = True,
               progress=None) -> RobustnessResult:
    """Monte Carlo study of scenario ``sc`` (see the module docstring).

    Parameters
    ----------
    sc : Scenario
    samples : int
        N, the number of perturbed plants / noise seeds (bounded by ``sweep_runs``, underwalk.limits).
    steps : int
        K, the steps each sample should walk (1..1000).
    out : path
        The study folder (created; resumed when it holds this study).
    seed : int
        The study's seed (>= 0).
    realloop : dict, optional
        Overrides of the [realloop] table (its keys); ``plant_error`` defaults to
        :data:`DEFAULT_PLANT_ERROR` when neither gives one. ``seed`` is the sample's own.
    dq1, gain : float, optional
        Overrides of the scenario (written into the worst-case files).
    worst : int
        How many worst samples to save as scenario files.
    progress : callable, optional
        ``progress(done, total, record, reused)`` after each sample.

    Returns
    -------
    RobustnessResult
    """
    from ..hybrid.sampled import REALLOOP_FLAGS, REALLOOP_KEYS
    from ..scenario import Scenario
    from ..sim.io import atomic_write, prepare_out_dir, to_jsonable
    from ..walking import walker_from_scenario

    N = V.integer(samples, "--samples", lo=1)
    limits.check("sweep_runs", N, f"--samples = {N}")
    K = V.integer(steps, "--steps", lo=1, hi=1000)
    seed = V.integer(seed, "--seed", lo=0, hi=2 ** 63 - 1)
    n_worst = V.integer(worst, "--worst", lo=0, hi=1000)
    if sc.method == "embedding":
        raise ConfigError(f"{sc.source}: robustness walks a gait; method = 'embedding' does not walk (see underwalk walk)")
    sc = _study_scenario(sc, dq1, gain)
    over = dict(realloop or {})
    if "seed" in over:
        raise ConfigError("--seed of a robustness study is the study's seed; each sample derives its own")
    for key, val in over.items():
        if key not in REALLOOP_KEYS:
            raise ConfigError(f"unknown realloop option {key!r} (allowed: {', '.join(REALLOOP_KEYS)})")
        try:
            REALLOOP_KEYS[key](REALLOOP_FLAGS.get(key, key), val)
        except UnderwalkError as exc:
            raise ConfigError(str(exc)) from None
    base = {**sc.data.get("realloop", {}), **over}
    base.pop("seed", None)
    if base.get("plant_parts"):
        # absolute, so that the worst-case files (in another folder) read the same parts file
        from pathlib import Path as _P

        from ..hybrid.sampled import parts_path

        src = sc.source
        base["plant_parts"] = str(parts_path(base["plant_parts"], None if src.startswith("<") else _P(src).parent)
                                  .resolve())
    base.setdefault("plant_error", DEFAULT_PLANT_ERROR)
    config = {"version": STUDY_VERSION, "scenario": sc.data, "steps": K, "seed": seed, "realloop": base}
    key = hashlib.sha256(json.dumps(to_jsonable(config), sort_keys=True).encode()).hexdigest()
    out = prepare_out_dir(out)
    study = out / "study.json"
    if study.exists():
        try:
            old = json.loads(study.read_text())
        except (OSError, ValueError):
            old = {}
        if old.get("key") != key:
            raise ConfigError(f"{out}: holds another study (study.json key {str(old.get('key'))[:12]}..., this one"
                              f" {key[:12]}...): use another --out, or remove the folder to start over")
    else:
        atomic_write(study, json.dumps(to_jsonable({"key": key, **config, "samples": N}), indent=1))

    from .db import StudyDB
    from .keys import content_hash

    records = []
    computed = reused = 0
    with StudyDB(out / "study.sqlite", source="--out") as db:
        if "scenario" not in db.meta():
            db.set_meta(scenario=sc.source, study="robustness", study_key=key,
                        inputs=[{"name": "sample", "kind": "grid", "values": [0, N - 1]}])
        keys = [content_hash("robustness-sample", key, i) for i in range(N)]
        stored = db.get(set(keys))
        for i in range(N):
            row = stored.get(keys[i])
            rec = row.get("summary") if row else None
            if not isinstance(rec, dict) or rec.get("key") != key or rec.get("index") != i:
                rec = None
            was_reused = rec is not None
            if rec is None:
                s_i = sample_seed(seed, i)
                setup = walker_from_scenario(sc, steps=K, realloop={**base, "seed": s_i})
                res = setup.run()
                rec = to_jsonable(_record(i, s_i, res, setup.walker.phase, key))
                db.put([_row(keys[i], sc, rec)])      # one transaction: a killed study loses only the running sample
                computed += 1
            else:
                reused += 1
            records.append(rec)
            if progress is not None:
                progress(i + 1, N, rec, was_reused)

    walked = [r for r in records if r["walked"]]
    # worst: fewest steps, then the earliest end; among those that walked, the largest constraint error, then
    # the step length farthest from the median
    failed = sorted((r for r in records if not r["walked"]), key=lambda r: (r["steps_completed"], r["t_end"]))
    med = float(np.median([r["mean_step_length"] for r in walked])) if walked else 0.0

    def badness(r):
        e = r["max_output_error"]
        return (-(e if e is not None and math.isfinite(e) else -math.inf), -abs(r["mean_step_length"] - med))

    rest = sorted(walked, key=badness)
    worst_recs = (failed + rest)[:n_worst]
    wdir = out / "worst"
    worst_files = []
    if worst_recs:
        wdir.mkdir(exist_ok=True)
    for r in worst_recs:
        data = copy.deepcopy(sc.data)
        data["realloop"] = {**base, "seed": int(r["seed"])}
        data.setdefault("walk", {})["steps"] = K
        data.setdefault("scenario", {})["description"] = (
            f"robustness sample {r['index']} of {sc.name} (study seed {seed}): {r['status']} after"
            f" {r['steps_completed']} of {K} steps")
        text = Scenario(data, sc.source).to_toml()
        worst_files.append(str(atomic_write(wdir / f"sample-{r['index']:05d}.toml", text)))
    statuses: dict[str, int] = {}
    for r in records:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    summary = {"scenario": sc.name, "samples": N, "steps": K, "seed": seed, "realloop": base, "key": key,
               "fraction_walked": len(walked) / N, "walked": len(walked), "statuses": statuses,
               "distributions": {m: _quantiles([r[m] for r in records]) for m in _METRICS},
               "worst": [{"index": r["index"], "seed": r["seed"], "status": r["status"],
                          "steps_completed": r["steps_completed"], "file": f} for r, f in zip(worst_recs, worst_files)],
               "computed": computed, "reused": reused}
    files = [atomic_write(out / "summary.json", json.dumps(to_jsonable(summary), indent=1))]
    if figures:
        files.append(_figure(records, K, out / "robustness.png", summary))
    summary["files"] = [str(p) for p in files] + worst_files
    return RobustnessResult(out, records, summary, computed, reused)


def _figure(records, K, path, summary):
    from ..viz._style import new_figure

    fig = new_figure((10, 6), pyplot=False)
    axes = fig.subplots(2, 2)
    panels = (("steps_completed", "steps walked"), ("mean_step_length", "mean step length [m]"),
              ("peak_torque", "peak |tau| [N m]"), ("max_output_error", "max |constraint error| [rad]"))
    for ax, (m, label) in zip(axes.ravel(), panels):
        v = [r[m] for r in records if r[m] is not None and math.isfinite(r[m])]
        if m == "steps_completed":
            ax.hist(v, bins=np.arange(-0.5, K + 1.5, 1.0), color="tab:blue")
        elif v:
            ax.hist(v, bins=min(30, max(5, len(v) // 3)), color="tab:blue")
        else:
            ax.text(0.5, 0.5, "n/a", ha="center", transform=ax.transAxes)
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
    fig.suptitle(f"{summary['scenario']}: {summary['walked']} of {summary['samples']} samples walked {K} steps"
                 f" (plant error {summary['realloop'].get('plant_error', 0):g}, seed {summary['seed']})", fontsize=9)
    fig.savefig(path, dpi=110)
    return Path(path)
