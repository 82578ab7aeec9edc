"""``underwalk compare``: three virtual constraints against the Acrobot embedding (thesis 4.3).

Both controllers start from the same state: the (4.27) posture with the
velocities the embedding's reference requires (dq1 = -0.2048 rad/s) unless
``dq1`` is given. The three-constraint method uses the 4-point Lagrange set
(4.31, 4.32) with the thesis's gain 100, as the thesis compared. Figures like
4.27-4.31 (three constraints in black, the embedding in red), a table of step
time, length, peak velocities and torques, effort and end misalignment, and
each statement of the thesis's 4.3 set against the two runs.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..sim.io import save_trajectory, to_jsonable
from ._figures import save_figure as _save
from .document import Document

__all__ = ["run_comparison", "comparison_statements", "write_comparison", "add_comparison_section"]


def run_comparison(dq1: float | None = None, gain: float = 100.0):
    """The two steps from the same initial state: ``(three_constraints, embedding)``."""
    from ..scenario import load_scenario

    emb_sc = load_scenario("thesis-embedding")
    emb = emb_sc.prepare(dq1=dq1)()
    x0 = emb.x[:, 0]
    three = load_scenario("thesis-lagrange4").with_changes(
        initial={"q": x0[:4].tolist(), "dq": x0[4:].tolist()}).run(
        gain=gain, label=f"three constraints, Lagrange 4 points, K = {gain:g}")
    emb.label = "Acrobot embedding (two constraints)"
    return three, emb


def _phase_rms(a, b, rows):
    """RMS difference of two runs' coordinates over the normalised time t / t_end."""
    s = np.linspace(0, 1, 201)
    out = []
    for r in rows:
        ya = np.interp(s * a.t_end, a.t, a.q[r])
        yb = np.interp(s * b.t_end, b.t, b.q[r])
        out.append(float(np.sqrt(np.mean((ya - yb) ** 2))))
    return out


def _accel(res):
    return np.gradient(res.dq, res.t, axis=1)


def comparison_statements(three, emb) -> list[dict]:
    """The statements of thesis 4.3, each checked on the two runs."""
    rows = []

    def add(thesis, ours, agrees):
        rows.append({"thesis": thesis, "ours": ours, "agrees": bool(agrees)})

    both_ok = three.status == emb.status == "foot_strike"
    add("both methods work (a full step)", f"three constraints: {three.status} at {three.t_end:.3f} s;"
        f" embedding: {emb.status} at {emb.t_end:.3f} s", both_ok)
    r12 = _phase_rms(three, emb, (0, 1))
    r34 = _phase_rms(three, emb, (2, 3))
    add("q1, q2: not much difference; q3, q4: not equal through time but a similar path",
        f"RMS difference over normalised time: q1 {r12[0]:.3f}, q2 {r12[1]:.3f}, q3 {r34[0]:.3f},"
        f" q4 {r34[1]:.3f} rad", max(r12) < 0.1 and max(r34) < 0.15)
    a3, ae = _accel(three), _accel(emb)
    k3 = max(1, int(0.1 * three.t.size))
    ke = max(1, int(0.1 * emb.t.size))
    early3 = float(np.abs(a3[:2, :k3]).max())
    earlye = float(np.abs(ae[:2, :ke]).max())
    add("three constraints accelerate harder at the very beginning (slopes of dq1, dq2)",
        f"max |ddq1|, |ddq2| in the first 10% of the step: three constraints {early3:.1f},"
        f" embedding {earlye:.1f} rad/s^2", early3 > earlye)
    dq1_peak3 = float(three.dq[0].max())
    dq1_peake = float(emb.dq[0].max())
    add("the embedding accelerates more slowly to a higher velocity, then decelerates smoothly",
        f"peak dq1: embedding {dq1_peake:.2f}, three constraints {dq1_peak3:.2f} rad/s",
        dq1_peake > dq1_peak3)
    smooth3 = float(np.abs(a3).max())
    smoothe = float(np.abs(ae).max())
    add("the transition of velocities is smoother with the embedding",
        f"max |ddq| over the step: embedding {smoothe:.1f}, three constraints {smooth3:.1f} rad/s^2",
        smoothe < smooth3)
    end3 = float(np.abs(three.dq[3, int(0.6 * three.t.size):]).max())
    ende = float(np.abs(emb.dq[3, int(0.6 * emb.t.size):]).max())
    add("at the end the bigger effort is by three constraints: a second (negative) velocity peak",
        f"max |dq4| in the last 40%: three constraints {end3:.2f}, embedding {ende:.2f} rad/s;"
        f" effort {three.metrics()['effort']:.3g} vs {emb.metrics()['effort']:.3g} N^2 m^2 s",
        end3 > ende)
    tm = 0.5 * min(three.t_end, emb.t_end)
    x3 = float(np.interp(tm, three.t, three.foot_path()[0]))
    xe = float(np.interp(tm, emb.t, emb.foot_path()[0]))
    add("mid-step the embedding goes ahead in the step (red ahead of black)",
        f"swing-foot x at t = {tm:.3f} s: embedding {xe:+.3f} m, three constraints {x3:+.3f} m", xe > x3)
    return rows


def _table(three, emb):
    rows = []
    for res in (three, emb):
        m = res.metrics()
        rows.append([res.label, res.status, f"{m['step_duration']:.4f}", f"{m['step_length']:.4f}",
                     ", ".join(f"{v:.2f}" for v in m["peak_velocity"].values()),
                     ", ".join(f"{v:.2f}" for v in m["peak_torque"].values()),
                     f"{m['effort']:.3g}",
                     "" if m["misalignment"] is None else ", ".join(f"{v:+.3f}" for v in m["misalignment"].values())])
    header = ["method", "status", "step time [s]", "step length [m]", "peak |dq| q1..q4 [rad/s]",
              "peak |tau| q2..q4 [N m]", "effort [N^2 m^2 s]", "end misalignment q1..q4 [rad]"]
    return header, rows


def add_comparison_section(doc: Document, figs: Path, three, emb, level: int = 2) -> list[dict]:
    """Append the comparison (figures, table, statements) to a report."""
    from .. import viz

    x0 = emb.x[:, 0]
    doc.h(level, "Three virtual constraints against the Acrobot embedding (thesis 4.3)")
    doc.p("Both steps start from the same state: q = (" + ", ".join(f"{v:.4f}" for v in x0[:4])
          + "), dq = (" + ", ".join(f"{v:.4f}" for v in x0[4:]) + ") (the (4.27) posture with the"
          " embedding reference's dq1). Three constraints: the 4-point Lagrange set (4.31, 4.32), gain"
          " 100; embedding: knees on Phi3bar(q2), Phi4bar(q2), time-varying LQR on the generalized"
          " Acrobot (docs/embedding.md). Black: three constraints, red: embedding, as in the thesis.")
    header, rows = _table(three, emb)
    doc.table(header, rows)
    figures = viz.plot_comparison([three, emb], colors=("black", "red"))
    captions = {"q12": "q1 and q2 (thesis figure 4.27)", "q34": "q3 and q4 (figure 4.28)",
                "dq12": "dq1 and dq2 (figure 4.29)", "dq34": "dq3 and dq4 (figure 4.30)",
                "steps": "the two steps overlaid, embedding red, three constraints black (figure 4.31)"}
    for key, cap in captions.items():
        if key in figures:
            doc.figure(_save(figures[key], figs / f"compare_{key}.png"), cap)
    stm = comparison_statements(three, emb)
    doc.table(["thesis 4.3 says", "underwalk finds", "same"],
              [[s["thesis"], s["ours"], "yes" if s["agrees"] else "no"] for s in stm],
              classes=["ok" if s["agrees"] else "no" for s in stm])
    return stm


def write_comparison(out_dir="compare", dq1: float | None = None, gain: float = 100.0, log=print) -> dict:
    """``underwalk compare``: figures, table and statements in ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from ..sim.io import atomic_write, prepare_out_dir

    out = prepare_out_dir(out_dir)
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    three, emb = run_comparison(dq1, gain)
    doc = Document("underwalk: three virtual constraints against the Acrobot embedding", out)
    stm = add_comparison_section(doc, figs, three, emb, level=2)
    for res, name in ((three, "three_constraints"), (emb, "embedding")):
        save_trajectory(res, out / name)
    atomic_write(out / "comparison.md", doc.markdown())
    atomic_write(out / "comparison.html", doc.html())
    header, rows = _table(three, emb)
    summary = {"table": [dict(zip(header, r)) for r in rows], "statements": stm,
               "three_constraints": three.summary(), "embedding": emb.summary()}
    atomic_write(out / "comparison.json", json.dumps(to_jsonable(summary), indent=2))
    log(f"{sum(s['agrees'] for s in stm)}/{len(stm)} statements of thesis 4.3 hold;"
        f" report: {out / 'comparison.html'}")
    return summary
