"""``underwalk reproduce``: the experiments of thesis 4.1.1 and 4.2, with a report.

Every constraint family (regression, Lagrange, Lagrange with 4 points) runs at
dq1 in {0.5, 1, 1.4, 1.5, 2} and gain in {100, 1000} with the stop by
position, plus the runs the thesis tried without it and with its time
limits, plus the Acrobot-like test of 4.1.1. The report (``report.md`` and a
self-contained ``report.html``) sets each observation of the thesis (notes
section 5) against what underwalk computes.

The sweep resumes: each finished run is kept in the study database
``study.sqlite`` (:mod:`underwalk.studies.db`; list it with ``underwalk runs
report/study.sqlite``) under a key that hashes everything deciding its result
(:meth:`RunSpec.key`, :mod:`underwalk.studies.keys`: the specification, the
scenario's values, the robot data, the constraints and the simulation-path
sources); an interrupted ``reproduce`` picks up where it stopped (``--fresh``
recomputes).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from ..scenario import load_scenario
from ..sim.io import to_jsonable
from ..studies.keys import content_hash, scenario_fingerprint, source_hash
from ._figures import save_figure as _save
from .document import Document

__all__ = ["RunSpec", "thesis_runs", "run_sweep", "reproduce"]

FAMILIES = ("regression", "lagrange", "lagrange4")
DQ1S = (0.5, 1.0, 1.4, 1.5, 2.0)
GAINS = (100.0, 1000.0)


@dataclass(frozen=True)
class RunSpec:
    """One simulation of the reproduction."""

    scenario: str
    dq1: float | None = None
    gain: float | None = None
    t_max: float | None = None
    position_stop: bool = True
    omega: float | None = None
    zeta: float = 1.0
    why: str = ""

    def key(self) -> str:
        """The resume key: :func:`~underwalk.studies.keys.content_hash` of the specification, the
        scenario's values, robot data and constraints, the simulation-path sources and the version
        (module :mod:`underwalk.studies.keys`)."""
        from .. import __version__

        d = asdict(self)
        d.pop("why")
        return content_hash(d, __version__, source_hash(), scenario_fingerprint(self.scenario))[:20]

    def label(self) -> str:
        parts = [self.scenario]
        if self.dq1 is not None:
            parts.append(f"dq1={self.dq1:g}")
        if self.omega is not None:
            parts.append(f"omega={self.omega:g} zeta={self.zeta:g}")
        elif self.gain is not None:
            parts.append(f"K={self.gain:g}")
        if self.t_max is not None:
            parts.append(f"t_max={self.t_max:g}")
        if not self.position_stop:
            parts.append("no position stop")
        return " ".join(parts)

    def run(self):
        sc = load_scenario(self.scenario)
        if self.omega is not None:
            sc = sc.with_changes(control={"omega": self.omega, "zeta": self.zeta}, replace=("control",))
        overrides = {} if self.position_stop else {"foot_strike": False, "scuff": "continue"}
        return sc.run(dq1=self.dq1, gain=self.gain, t_max=self.t_max, stop_overrides=overrides,
                      label=self.label())


def thesis_runs() -> list[RunSpec]:
    """The runs of thesis 4.1.1 and 4.2 (grid plus the variations the thesis tried)."""
    runs = [RunSpec("thesis-acrobot", why="4.1.1: the 4-link as an Acrobot, gain 150")]
    for fam in FAMILIES:
        for dq1 in DQ1S:
            for gain in GAINS:
                runs.append(RunSpec(f"thesis-{fam}", dq1, gain, why="grid"))
    R, L, L4 = "thesis-regression", "thesis-lagrange", "thesis-lagrange4"
    runs += [
        RunSpec(R, 1.5, 100.0, 0.115, why="4.2.1: time limit 0.115 s, satisfactory"),
        RunSpec(R, 2.0, 100.0, 0.115, position_stop=False, why="4.2.1: no position stop, ~30% longer step"),
        RunSpec(R, 1.0, 100.0, 0.115, why="4.2.1: 0.115 s, unfinished"),
        RunSpec(R, 1.0, 100.0, 0.130, why="4.2.1: good step at 0.130 s"),
        RunSpec(R, 0.5, 100.0, 0.115, why="4.2.1: unfinished"),
        RunSpec(R, 0.5, 100.0, 0.140, why="4.2.1: almost finished, big misalignment"),
        RunSpec(R, 0.5, 100.0, 0.150, why="4.2.1: a little longer"),
        RunSpec(L, 1.5, 100.0, 0.25, position_stop=False, why="4.2.2: without position stop, velocities blow up after ~0.13 s"),
        RunSpec(L, 1.5, 100.0, 0.120, position_stop=False, why="4.2.2: time limit 0.120 s: shorter step, misaligned"),
        RunSpec(L, 1.5, 100.0, 0.121, position_stop=False, why="4.2.2: 0.121 s: small misalignment"),
        RunSpec(L, 1.5, 100.0, 0.125, position_stop=False, why="4.2.2: 0.125 s: too long"),
        RunSpec(L, 1.5, 1000.0, 0.121, position_stop=False, why="4.2.2: gain 1000: better, not satisfactory"),
        RunSpec(L, 1.4, 100.0, 0.125, position_stop=False, why="4.2.2: feet correct, knees misaligned"),
        RunSpec(L, 2.0, 100.0, 0.105, position_stop=False, why="4.2.2: 0.105 s: shorter than required"),
        RunSpec(L, 2.0, 100.0, 0.115, position_stop=False, why="4.2.2: 0.115 s: long step"),
        RunSpec(L, 1.0, 100.0, 0.139, position_stop=False, why="4.2.2: best step at 0.139 s, misaligned"),
        RunSpec(L, 0.5, 100.0, 0.161, position_stop=False, why="4.2.2: best step at 0.161 s, misaligned"),
        RunSpec(L4, 1.1, 100.0, why="4.2.3: the best step (figures 4.23-4.25)"),
        RunSpec(L4, 0.5, 100.0, 0.145, why="4.2.3: 0.145 s: proper length, misaligned"),
        RunSpec(L4, 0.5, 1000.0, 0.145, why="4.2.3: gain 1000: almost proper, small misalignment"),
    ]
    for fam in FAMILIES:
        for omega in (20.0, 60.0):
            runs.append(RunSpec(f"thesis-{fam}", 1.5, None, omega=omega, zeta=1.0,
                                why="pole placement (notes section 4)"))
    return runs


def run_sweep(specs, db_path: Path, resume: bool = True, log=print):
    """Run every spec (or reuse its stored summary); returns {spec: summary}.

    The runs are kept in the study database ``db_path`` (:mod:`underwalk.studies.db`, the
    whole summary in its ``summary`` column): a stored run is reused only if its key
    (:meth:`RunSpec.key`) matches; each run is written in a transaction of its own as soon
    as it ends, so an interrupted reproduction (even ``kill -9``) resumes where it stopped.
    """
    from ..progress import progress
    from ..studies.db import StudyDB

    out = {}
    with StudyDB(db_path, source="--out") as db:
        if "scenario" not in db.meta():
            db.set_meta(scenario="underwalk reproduce (thesis 4.1.1, 4.2)")
        keys = {spec: spec.key() for spec in specs}
        stored = db.get(set(keys.values())) if resume else {}
        done = 0
        with progress(len(specs), "reproduce") as bar:
            for spec in specs:
                row = stored.get(keys[spec])
                if row is not None and isinstance(row.get("summary"), dict):
                    out[spec] = row["summary"]
                    done += 1
                    bar.update(1)
                    continue
                summary = to_jsonable(spec.run().summary())
                db.put([_row(spec, keys[spec], summary)])
                out[spec] = summary
                bar.update(1)
    if done:
        log(f"  resumed {done} of {len(specs)} runs from {db_path}")
    return out


def _row(spec: RunSpec, key: str, sm: dict) -> dict:
    """The study-database row of one reproduction run (its inputs, the metrics, the whole summary)."""
    inputs = {k: v for k, v in asdict(spec).items() if k not in ("scenario", "why") and v is not None}
    peak_t = list((sm.get("peak_torque") or {}).values())
    peak_v = list((sm.get("peak_velocity") or {}).values())
    return {"key": key, "scenario": spec.scenario, "status": sm["status"], "message": sm["message"],
            "success": bool(sm["success"]), "inputs": inputs, "t_end": sm["t_end"], "step_length": sm["step_length"],
            "min_clearance": sm["min_clearance"], "misalignment_max": sm["misalignment_max"], "effort": sm["effort"],
            "peak_torque": max(peak_t) if peak_t else None, "peak_velocity": max(peak_v) if peak_v else None,
            "nfev": (sm.get("integrator") or {}).get("nfev"), "steps": 1, "summary": sm}


# ---------------------------------------------------------------------------- observations


def _mm(metres: float) -> str:
    """[mm] to 2 decimals; a clearance that rounds to zero prints as 0.00 whatever the sign of its round-off."""
    v = round(metres * 1e3, 2)
    return f"{v if v != 0 else 0.0:.2f}"


def _get(summaries, **kw):
    for spec, s in summaries.items():
        if all(getattr(spec, k) == v for k, v in kw.items()):
            return s
    raise KeyError(kw)


def _pct(ours, theirs):
    return f"{(ours - theirs) / theirs * 100:+.0f}%"


def observations(S) -> list[dict]:
    """Each observation of notes section 5 against the runs."""
    rows = []

    def add(where, thesis, ours, agrees, by=""):
        rows.append({"where": where, "thesis": thesis, "ours": ours, "agrees": agrees, "by": by})

    a = _get(S, scenario="thesis-acrobot")
    q2_end = a["events"][-1]["q"]["q2"] if a["events"] else None
    add("4.1.1 Acrobot-like, gain 150",
        "completes with the expected end posture; straight swing leg skims the ground (within ~5 mm,"
        " partly below) all step; ~0.65 s; ends at q1 = 0.2 with q2 ~ 2.70",
        f"{a['status']} at {a['t_end']:.3f} s; q2 at the end {q2_end:.3f}; lowest swing-foot height"
        f" {a['min_clearance'] * 1e3:.1f} mm; {len(a['scuffs'])} ground contact(s) reported",
        a["status"] == "phase_end" and abs(a["t_end"] - 0.65) < 0.1 and a["min_clearance"] < 0
        and abs(q2_end - 2.70) < 0.02,
        _pct(a["t_end"], 0.65))

    R = "thesis-regression"
    for dq1, t_th, text in ((1.5, 0.115, "good step, stop near 0.115 s"), (2.0, 0.110, "stop near 0.110 s"),
                            (1.0, 0.130, "needs about 0.130 s")):
        s = _get(S, scenario=R, dq1=dq1, gain=100.0, t_max=None, position_stop=True, omega=None)
        add(f"4.2.1 regression dq1 = {dq1:g}, K = 100", text,
            f"{s['status']} at {s['t_end']:.3f} s, length {s['step_length']:.3f} m,"
            f" misalignment {s['misalignment_max']:.3f} rad",
            s["status"] == "foot_strike", _pct(s["t_end"], t_th))
    s100 = _get(S, scenario=R, dq1=0.5, gain=100.0, t_max=None, position_stop=True, omega=None)
    s1000 = _get(S, scenario=R, dq1=0.5, gain=1000.0, t_max=None, position_stop=True, omega=None)
    s15 = _get(S, scenario=R, dq1=1.5, gain=100.0, t_max=None, position_stop=True, omega=None)
    add("4.2.1 regression dq1 = 0.5", "unfinished or misaligned whatever the gain",
        f"K=100: {s100['status']} at {s100['t_end']:.3f} s, misalignment {s100['misalignment_max']:.3f} rad;"
        f" K=1000: misalignment {s1000['misalignment_max']:.3f} rad (dq1 = 1.5: {s15['misalignment_max']:.3f})",
        s100["status"] != "foot_strike" or s100["misalignment_max"] > 2 * s15["misalignment_max"],
        (f"completes the step here; misalignment {s100['misalignment_max'] / s15['misalignment_max']:.1f}x"
         " that at dq1 = 1.5") if s100["status"] == "foot_strike" else "")
    s_ns = _get(S, scenario=R, dq1=2.0, t_max=0.115, position_stop=False)
    s_st = _get(S, scenario=R, dq1=2.0, gain=100.0, t_max=None, position_stop=True, omega=None)
    ratio = s_ns["step_length"] / s_st["step_length"] - 1
    add("4.2.1 regression dq1 = 2, no position stop, 0.115 s", "a very long step, ~30% longer",
        f"{s_ns['status']}; step {s_ns['step_length']:.3f} m vs {s_st['step_length']:.3f} m with the stop",
        ratio > 0, f"{ratio * 100:+.0f}% (thesis +30%)")

    L = "thesis-lagrange"
    s = _get(S, scenario=L, dq1=1.5, gain=100.0, t_max=None, position_stop=True, omega=None)
    add("4.2.2 Lagrange dq1 = 1.5, K = 100",
        "the swing foot dips below the ground in mid-step (feet overlap), stop ~0.090 s",
        f"{s['status']} at {s['t_end']:.3f} s, swing foot {s['step_length'] * 100:.1f} cm ahead of the stance foot",
        s["status"] == "scuff" and s["step_length"] < 0.1, _pct(s["t_end"], 0.090))
    b = _get(S, scenario=L, dq1=1.5, gain=100.0, t_max=0.25, position_stop=False)
    add("4.2.2 Lagrange, no position stop", "velocities blow up after about 0.13 s",
        f"{b['status']} at {b['t_end']:.3f} s ({b['message']})",
        b["status"] == "diverged", _pct(b["t_end"], 0.13))
    lens = {t: _get(S, scenario=L, dq1=1.5, gain=100.0, t_max=t, position_stop=False)["step_length"]
            for t in (0.120, 0.121, 0.125)}
    add("4.2.2 Lagrange time limits 0.120 / 0.121 / 0.125 s", "0.120: shorter step; 0.125: too long;"
        " small changes in time give large changes",
        "step length " + " / ".join(f"{v:.3f}" for v in lens.values()) + " m",
        lens[0.120] < lens[0.121] < lens[0.125], "")

    L4 = "thesis-lagrange4"
    for dq1, t_th in ((1.5, 0.110), (1.0, 0.130), (0.5, 0.155)):
        s = _get(S, scenario=L4, dq1=dq1, gain=100.0, t_max=None, position_stop=True, omega=None)
        add(f"4.2.3 Lagrange 4 points dq1 = {dq1:g}, K = 100", f"stops by position near {t_th:.3f} s",
            f"{s['status']} at {s['t_end']:.3f} s, length {s['step_length']:.3f} m",
            s["status"] == "foot_strike", _pct(s["t_end"], t_th))
    a, b = (_get(S, scenario=L4, dq1=1.5, gain=g, t_max=None, position_stop=True, omega=None) for g in GAINS)
    add("4.2.3 Lagrange 4 points, gain 1000", "a slightly longer step",
        f"{a['step_length']:.3f} m (K=100) -> {b['step_length']:.3f} m (K=1000)",
        b["step_length"] > a["step_length"], f"{(b['step_length'] / a['step_length'] - 1) * 100:+.0f}%")
    ts = [_get(S, scenario=L4, dq1=d, gain=100.0, t_max=None, position_stop=True, omega=None) for d in DQ1S]
    mono_t = all(x["t_end"] > y["t_end"] for x, y in zip(ts, ts[1:]))
    mono_l = all(x["step_length"] > y["step_length"] for x, y in zip(ts, ts[1:]))
    add("4.2.3 trend", "higher velocity makes a shorter step in size and time",
        "t_end " + ", ".join(f"{x['t_end']:.3f}" for x in ts) + " s; length "
        + ", ".join(f"{x['step_length']:.3f}" for x in ts) + f" m for dq1 = {', '.join(map(str, DQ1S))}",
        mono_t and mono_l, "time" + ("" if mono_t else " not") + " monotone, size" + ("" if mono_l else " not") + " monotone")
    return rows


# ---------------------------------------------------------------------------- figures


def _sweep_figure(S, path):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharey=True)
    for ax, fam in zip(axes, FAMILIES):
        for gain, ls in zip(GAINS, ("-", "--")):
            pts = [_get(S, scenario=f"thesis-{fam}", dq1=d, gain=gain, t_max=None, position_stop=True, omega=None)
                   for d in DQ1S]
            t = [p["t_end"] for p in pts]
            ax.plot(DQ1S, t, ls, marker="o", color="k", label=f"K = {gain:g}")
            for d, p in zip(DQ1S, pts):
                if p["status"] != "foot_strike":
                    ax.annotate(p["status"], (d, p["t_end"]), fontsize=7, color="#a31515",
                                textcoords="offset points", xytext=(3, 4))
        ax.set_title(f"{fam}: step end time")
        ax.set_xlabel("initial dq1 [rad/s]")
        ax.grid(alpha=0.3)
        ax.legend()
    axes[0].set_ylabel("t_end [s]")
    return _save(fig, path)


def _embedding_sections(doc, figs, log):
    """The Acrobot embedding's step, the regression approach closed, and the comparison."""
    from .. import constraints as C
    from .. import viz
    from ..embedding import compare_refit, refit_constraints
    from .compare import add_comparison_section, run_comparison

    three, emb = run_comparison()
    doc.h(2, "The Acrobot embedding (thesis 4.1.2)")
    m = emb.metrics()
    doc.p(f"`thesis-embedding`: {emb.status}: {emb.message}. Step length {m['step_length']:.4f} m,"
          f" duration {m['step_duration']:.4f} s, peak torques "
          + ", ".join(f"{k} {v:.2f}" for k, v in m["peak_torque"].items())
          + f" N m, effort {m['effort']:.3g} N^2 m^2 s; start dq1 = {emb.x[4, 0]:.4f} rad/s (found by the"
          " reference's shooting). Method, corrections to the thesis's equations and the knee design:"
          " docs/embedding.md.")
    doc.figure(_save(viz.step_strip(emb), figs / "embedding_steps.png"), "The embedding's step")
    doc.figure(_save(viz.plot_velocities(emb), figs / "embedding_velocities.png"), "The embedding's velocities")

    doc.h(2, "The regression approach, closed (thesis 4.2.1)")
    refit = refit_constraints(emb)
    cmp = compare_refit(refit, data=emb)
    doc.p("The thesis's regression constraints (4.24)-(4.26) were fitted to the embedding's trajectory."
          " Fitting q2, q3, q4 against q1 on underwalk's embedding step with the same degrees (6, 5, 5)"
          " gives the set below (available as the constraint preset `embedding-refit` in scenario files).")
    rows = []
    for c in ("q2", "q3", "q4"):
        e = cmp[c]
        rows.append([c, ", ".join(f"{v:.4g}" for v in e["coef_thesis"]), ", ".join(f"{v:.4g}" for v in e["coef_refit"]),
                     f"{e['max_diff']:.3f} (at q1 = {e['at_q1']:.3f})", f"{e['rms_diff']:.3f}",
                     f"{e['fit_residual_max']:.3f}", f"{e['thesis_vs_data_max']:.3f}"])
    doc.table(["", "thesis (ascending powers of q1)", "refit", "max |difference| [rad]", "rms [rad]",
               "refit residual on the data [rad]", "thesis vs the data [rad]"], rows)
    ref = (emb.q[0], emb.q[1:])
    fig = viz.plot_constraint_functions({"thesis regression (4.24-4.26)": C.preset("regression"),
                                         "refit on underwalk's embedding": refit}, (-0.15, 0.35), reference=ref)
    doc.figure(_save(fig, figs / "refit.png"),
               "Regression against q1 (thesis figures 4.6-4.7): the embedding's trajectory in red; it is not"
               " one-to-one in q1 at the start, where q1 first moves back.")
    add_comparison_section(doc, figs, three, emb, level=2)


def reproduce(out_dir="report", resume: bool = True, animation: bool = True, log=print) -> Path:
    """Run the thesis experiments and write ``report.md`` and ``report.html`` to ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from .. import constraints as C
    from .. import viz
    from ..sim.io import atomic_write, prepare_out_dir

    t0 = time.perf_counter()
    out = prepare_out_dir(out_dir)
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    specs = thesis_runs()
    log(f"running {len(specs)} simulations ...")
    resumed = []
    S = run_sweep(specs, out / "study.sqlite", resume=resume, log=lambda m: (resumed.append(m), log(m)))
    t_sweep = time.perf_counter() - t0
    doc = Document("underwalk: reproduction of the thesis experiments (4.1.1, 4.1.2, 4.2, 4.3)", out)
    doc.p("Generated by `underwalk reproduce`. Plant: the CTU 4-link (parameters from its parts list,"
          " thesis 3.2); controller: exact feedback linearization onto three virtual constraints"
          " (thesis 4.3-4.9) applied as torques to the full model; integrator: compiled Dormand-Prince"
          " 5(4), rtol = atol = 1e-9; stop by position: swing foot at the ground, moving down, at least"
          " 5 cm ahead of the stance foot. Initial state (4.27) with dq1 varied; gain K means k1 = k2 = K.")
    doc.p(f"{len(specs)} runs in {t_sweep:.1f} s"
          + (f" ({resumed[0].strip()})." if resumed else " (including compilation on a cold cache)."))

    doc.h(2, "The thesis's observations against underwalk")
    obs = observations(S)
    doc.table(["where", "thesis (notes section 5)", "underwalk", "same trend", "by how much"],
              [[o["where"], o["thesis"], o["ours"], "yes" if o["agrees"] else "no", o["by"]] for o in obs],
              classes=["ok" if o["agrees"] else "no" for o in obs])
    n_ok = sum(o["agrees"] for o in obs)
    doc.p(f"{n_ok} of {len(obs)} observations show the same trend. Exact times differ from the thesis's:"
          " it does not give its stop tolerance or integrator, and its Simulink stop block acted on a"
          " sampled signal; the orderings (which set scuffs, which strikes, faster = sooner) are what"
          " a reproduction can check.")

    doc.h(2, "All runs")
    for fam in ("acrobot",) + FAMILIES:
        rows = []
        for spec, s in S.items():
            if spec.scenario != f"thesis-{fam}":
                continue
            pk = s.get("peak_torque") or {}
            rows.append([spec.label(), s["status"], f"{s['t_end']:.4f}", f"{s['step_length']:.4f}",
                         "" if s["min_clearance"] is None else _mm(s["min_clearance"]),
                         "" if s["misalignment_max"] is None else f"{s['misalignment_max']:.4f}",
                         ", ".join(f"{v:.2f}" for v in pk.values()), f"{s['effort']:.3g}", spec.why])
        doc.h(3, f"thesis-{fam}")
        doc.table(["run", "status", "t_end [s]", "step [m]", "min clearance [mm]", "max misalignment [rad]",
                   "peak torque q2,q3,q4 [N m]", "effort [N^2 m^2 s]", "why"], rows)

    log("drawing figures ...")
    doc.h(2, "Figures")
    doc.figure(_sweep_figure(S, figs / "sweep_t_end.png"),
               "Step end time against the initial dq1 for each family and gain (failures annotated).")
    q1r = (-0.15, 0.35)
    fams = {"regression (4.24-4.26)": C.preset("regression"), "Lagrange (4.28-4.30)": C.preset("lagrange"),
            "Lagrange 4 points (4.31, 4.32)": C.preset("lagrange4")}
    fig = viz.plot_constraint_functions(fams, q1r)
    doc.figure(_save(fig, figs / "constraints.png"),
               "The constraint functions against each other (thesis figures 4.12-4.14, 4.20-4.22).")
    picks = [
        (RunSpec("thesis-acrobot"), "acrobot", "4.1-4.4: the 4-link as an Acrobot"),
        (RunSpec("thesis-regression", 1.5, 100.0), "regression", "4.8-4.11: regression, dq1 = 1.5"),
        (RunSpec("thesis-lagrange", 1.5, 100.0), "lagrange", "4.19: simple Lagrange, dq1 = 1.5: the foot goes under the ground"),
        (RunSpec("thesis-lagrange", 1.5, 100.0, 0.25, position_stop=False), "lagrange_nostop",
         "4.18: simple Lagrange without the position stop: velocities blow up"),
        (RunSpec("thesis-lagrange4", 1.5, 100.0), "lagrange4", "4.26: Lagrange with 4 points, dq1 = 1.5"),
        (RunSpec("thesis-lagrange4", 1.1, 100.0), "lagrange4_best", "4.23-4.25: Lagrange with 4 points, dq1 = 1.1"),
    ]
    for spec, tag, caption in picks:
        res = spec.run()
        doc.h(3, caption)
        doc.p(f"`{res.label}`: {res.status}: {res.message}")
        doc.figure(_save(viz.step_strip(res), figs / f"{tag}_steps.png"), f"{caption}: step sequence")
        doc.figure(_save(viz.plot_angles(res), figs / f"{tag}_angles.png"), f"{caption}: angles")
        doc.figure(_save(viz.plot_velocities(res), figs / f"{tag}_velocities.png"), f"{caption}: velocities")
        if tag == "lagrange4" and animation:
            viz.animate(res, figs / "lagrange4_step.gif")
            doc.figure(figs / "lagrange4_step.gif", "Lagrange with 4 points, dq1 = 1.5: animation")

    doc.h(2, "The gain reading (notes section 4)")
    doc.p("With k1 = k2 = K, each error obeys e'' + K e' + K e = 0, whose slow pole is near -1 1/s for"
          " any large K: errors decay over about a second while a step lasts 0.1-0.2 s. That is the"
          " thesis's misalignment and why K = 1000 helped little. Placing both poles at -omega"
          " (k1 = omega^2, k2 = 2 omega) removes it; the docs recommend that form.")
    rows = []
    for fam in FAMILIES:
        for spec, s in S.items():
            if spec.scenario == f"thesis-{fam}" and spec.dq1 == 1.5 and spec.t_max is None and spec.position_stop:
                gains = f"omega = {spec.omega:g}, zeta = 1" if spec.omega else f"K = {spec.gain:g}"
                rows.append([fam, gains, s["status"], f"{s['t_end']:.4f}", f"{s['step_length']:.4f}",
                             "" if s["misalignment_max"] is None else f"{s['misalignment_max']:.4f}",
                             ", ".join(f"{abs(v):.4f}" for v in (s.get("final_error") or {}).values()),
                             f"{s['effort']:.3g}"])
    doc.table(["family", "gains", "status", "t_end [s]", "step [m]", "max misalignment [rad]",
               "|final constraint error| [rad]", "effort"], rows)
    thesis_g = RunSpec("thesis-lagrange4", 1.5, 100.0).run()
    poles_g = RunSpec("thesis-lagrange4", 1.5, None, omega=60.0).run()
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8), sharey=True)
    viz.plot_tracking(thesis_g, ax=axes[0])
    axes[0].set_title("K = 100 (k1 = k2 = 100)")
    viz.plot_tracking(poles_g, ax=axes[1])
    axes[1].set_title("poles at -60 (k1 = 3600, k2 = 120)")
    doc.figure(_save(fig, figs / "gain_reading.png"),
               "Constraint errors, Lagrange 4 points, dq1 = 1.5: the thesis's gain against pole placement.")

    log("embedding and comparison (thesis 4.1.2, 4.3) ...")
    _embedding_sections(doc, figs, log)

    from .walking import add_walking_section

    add_walking_section(doc, log)

    doc.h(2, "How to rerun")
    doc.code("underwalk reproduce --out report\nunderwalk simulate thesis-lagrange4 --dq1 1.5 --gain 100 --out run --json\n"
             "underwalk simulate thesis-embedding --json --out run-embedding\nunderwalk compare --out compare\n"
             "underwalk walk thesis-lagrange4 --steps 20 --json")
    total = time.perf_counter() - t0
    doc.p(f"Whole reproduction: {total:.1f} s.")
    atomic_write(out / "report.md", doc.markdown())
    atomic_write(out / "report.html", doc.html())
    atomic_write(out / "observations.json", json.dumps(to_jsonable(obs), indent=2))
    log(f"{n_ok}/{len(obs)} thesis observations reproduced in trend; report: {out / 'report.html'}"
        f" ({total:.1f} s)")
    return out / "report.md"
