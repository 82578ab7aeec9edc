"""Figures of the documentation.

    python docs/make_figures.py            # writes docs/figures/*.png
    python docs/make_figures.py --out DIR

``conventions.png``: the CTU 4-link walker in the thesis's chapter-4 start
posture, with every angle of :mod:`underwalk.model.chain` marked. The
posture comes from the model itself (``Model.joint_positions``), so the
figure shows the convention the code implements, not a drawing of it.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import FancyArrowPatch  # noqa: E402

import underwalk as uw  # noqa: E402

HERE = Path(__file__).resolve().parent
Q_START = np.array([-0.1213, 3.6025, -0.2, 0.2])   # thesis 4.2.2, chapter-4 coordinates

STANCE = "#1f4e9a"
SWING = "#b5462b"
REF = "0.45"
ANGLE_COLORS = {"q1": "#2a8c3a", "q2": "#7b3fa0", "q3": "#c07a00", "q4": "#0a8a8a"}


def _math_angle(phi: float) -> float:
    """Math angle (counter-clockwise from +x) of the link direction (sin phi, cos phi)."""
    return math.pi / 2 - phi


def _unit(a: float) -> np.ndarray:
    return np.array([math.cos(a), math.sin(a)])


def _angle_arc(ax, centre, a_ref: float, theta: float, radius: float, label: str, color: str,
               at: str = "end", offset=(0.0, 0.0), ha: str = "center", va: str = "center") -> None:
    """Arc from the reference direction ``a_ref`` (math angle) sweeping the clockwise-positive
    angle ``theta``; it ends on the link, with an arrowhead there.

    The label sits next to the arc's ``"start"``, ``"mid"`` or ``"end"``, moved by ``offset``.
    """
    a_end = a_ref - theta  # clockwise positive: the math angle decreases
    t = np.linspace(a_ref, a_end, max(20, int(abs(theta) * 80)))
    pts = centre + radius * np.column_stack([np.cos(t), np.sin(t)])
    ax.plot(pts[:, 0], pts[:, 1], color=color, lw=2.0, solid_capstyle="butt", zorder=4)
    # arrowhead tangent to the arc at its end
    back = centre + radius * _unit(a_end + math.copysign(0.012 / radius, theta))
    ax.add_patch(FancyArrowPatch(back, pts[-1], arrowstyle="-|>", mutation_scale=14,
                                 color=color, lw=0.0, shrinkA=0, shrinkB=0, zorder=4))
    a_lab = {"start": a_ref, "mid": 0.5 * (a_ref + a_end), "end": a_end}[at]
    pos = centre + radius * _unit(a_lab) + np.asarray(offset)
    ax.text(pos[0], pos[1], label, color=color, fontsize=11.5, ha=ha, va=va, zorder=6,
            bbox=dict(boxstyle="round,pad=0.12", fc="white", ec="none", alpha=0.9))


def _leader_label(ax, xy, text_xy, text, color, ha="left", va="center", fontsize=9.5):
    ax.annotate(text, xy=xy, xytext=text_xy, color=color, fontsize=fontsize, ha=ha, va=va,
                arrowprops=dict(arrowstyle="-", color=color, lw=0.7, shrinkA=2, shrinkB=3), zorder=6)


def conventions_figure(path: Path) -> Path:
    """The angle conventions drawn on the CTU 4-link (``docs/figures/conventions.png``)."""
    w = uw.robots.four_link_ctu()
    q = Q_START
    P = w.joint_positions(q)                 # (5, 2): foot, knee, hip, swing knee, swing foot
    th = w.to_chain(q)                       # chain angles theta_1..theta_4
    phi = np.cumsum(th)                      # absolute link angles from the upward vertical
    alpha = [_math_angle(f) for f in phi]    # math angles of the link directions
    names = dict(zip(w.coords.names, w.coords.order))  # q-name -> chain index

    fig, ax = plt.subplots(figsize=(9.0, 9.6))
    ax.set_aspect("equal")
    x_lo, x_hi = -0.37, 0.24
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(-0.075, 0.62)
    ax.axis("off")

    # ground, hatched below
    ax.plot([x_lo, x_hi], [0, 0], color="k", lw=1.4, zorder=1)
    for x0 in np.arange(x_lo + 0.015, x_hi, 0.02):
        ax.plot([x0, x0 - 0.013], [0, -0.013], color="0.35", lw=0.7, zorder=1)
    ax.text(x_hi - 0.003, 0.006, "ground, y = 0", ha="right", va="bottom", fontsize=9, color="0.25")

    # reference lines: the upward vertical at the stance foot, and each link's extension past
    # its distal joint (a relative angle is measured from it)
    ax.plot([0, 0], [0, 0.24], ls="--", color=REF, lw=1.2, zorder=2)
    ax.text(0.007, 0.115, "upward vertical", fontsize=9, color="0.3", ha="left", va="center",
            rotation=90)
    ext = 0.2
    for i in range(3):
        a, b = P[i + 1], P[i + 1] + ext * _unit(alpha[i])
        ax.plot([a[0], b[0]], [a[1], b[1]], ls="--", color=REF, lw=1.0, zorder=2)
    ax.text(*(P[3] + (ext + 0.004) * _unit(alpha[2]) + np.array([0.004, 0.0])),
            "extension of link 3", fontsize=8, color="0.35", ha="left", va="top")

    # links
    colors = [STANCE, STANCE, SWING, SWING]
    for i in range(4):
        ax.plot(P[i:i + 2, 0], P[i:i + 2, 1], color=colors[i], lw=6, solid_capstyle="round", zorder=3)
    ax.scatter(P[:, 0], P[:, 1], s=55, color="white", edgecolor="k", lw=1.3, zorder=5)
    coms = w.com_positions(q)
    ax.scatter(coms[:, 0], coms[:, 1], s=22, color="k", marker="o", zorder=5)

    # link names, leaders to a point along each link
    link_labels = [
        ("link 1: stance shank", 0.45, (0.05, 0.085)),
        ("link 2: stance thigh", 0.45, (0.05, 0.35)),
        ("link 3: swing thigh", 0.3, (-0.355, 0.45)),
        ("link 4: swing shank", 0.5, (-0.355, 0.085)),
    ]
    for i, (txt, frac, xy) in enumerate(link_labels):
        anchor = P[i] + frac * (P[i + 1] - P[i])
        _leader_label(ax, anchor, xy, txt, colors[i], fontsize=10.5)

    # joint names
    _leader_label(ax, P[0], (0.04, -0.045), "stance foot = origin\n(passive pivot)", "k", fontsize=9)
    _leader_label(ax, P[1], (0.05, 0.27), "stance knee", "k", fontsize=9)
    _leader_label(ax, P[2], (-0.2, 0.575), "hip", "k", fontsize=9, ha="right")
    _leader_label(ax, P[3], (-0.355, 0.27), "swing knee", "k", fontsize=9)
    _leader_label(ax, P[4], (-0.355, -0.045), "swing foot (free end)", "k", fontsize=9)

    # the angles: q1 absolute from the vertical at the foot; the others relative to the
    # extension of the previous link, at the proximal joint of their link
    c = ANGLE_COLORS
    _angle_arc(ax, P[0], math.pi / 2, th[0], 0.2, f"q1 = {q[0]:.4f}", c["q1"],
               at="mid", offset=(-0.012, 0.0), ha="right")
    k3 = names["q3"]   # stance knee: link 2 relative to link 1
    _angle_arc(ax, P[1], alpha[k3 - 1], th[k3], 0.16, f"q3 = {q[2]:.1f}", c["q3"],
               at="start", offset=(0.012, 0.0), ha="left")
    k2 = names["q2"]   # hip: link 3 relative to link 2
    _angle_arc(ax, P[2], alpha[k2 - 1], th[k2], 0.055, f"q2 = {q[1]:.4f}", c["q2"],
               at="mid", offset=(0.012, 0.0), ha="left")
    k4 = names["q4"]   # swing knee: link 4 relative to link 3
    _angle_arc(ax, P[3], alpha[k4 - 1], th[k4], 0.16, f"q4 = {q[3]:.1f}", c["q4"],
               at="start", offset=(0.012, 0.0), ha="left")

    # axes, gravity and the positive sense of rotation, on the right
    o = np.array([0.10, 0.43])
    L = 0.075
    for d in ((L, 0.0), (0.0, L)):
        ax.add_patch(FancyArrowPatch(o, o + np.array(d), arrowstyle="-|>", mutation_scale=14,
                                     color="k", lw=1.4))
    ax.text(o[0] + L + 0.006, o[1], "x", fontsize=12, style="italic", ha="left", va="center")
    ax.text(o[0], o[1] + L + 0.006, "y", fontsize=12, style="italic", ha="center", va="bottom")
    ax.text(o[0] - 0.005, o[1] - 0.012, "x: walking direction\ny: up", fontsize=9, ha="left", va="top")
    g0 = np.array([0.205, 0.525])
    ax.add_patch(FancyArrowPatch(g0, g0 + np.array([0, -0.06]), arrowstyle="-|>",
                                 mutation_scale=14, color="k", lw=1.4))
    ax.text(g0[0] + 0.008, g0[1] - 0.03, "g", fontsize=12, style="italic", va="center")
    cw = np.array([0.175, 0.215])
    t = np.linspace(math.radians(150), math.radians(-120), 40)
    pts = cw + 0.026 * np.column_stack([np.cos(t), np.sin(t)])
    ax.plot(pts[:, 0], pts[:, 1], color="k", lw=1.4)
    ax.add_patch(FancyArrowPatch(cw + 0.026 * _unit(math.radians(-110)), pts[-1], arrowstyle="-|>",
                                 mutation_scale=13, color="k", lw=0.0))
    ax.text(cw[0], cw[1], "+", fontsize=14, ha="center", va="center")
    ax.text(cw[0], cw[1] - 0.038, "positive angles:\nclockwise", fontsize=9, ha="center", va="top")

    ax.set_title("Angle conventions of underwalk: the CTU 4-link, thesis chapter-4 coordinates",
                 fontsize=12)
    caption = (
        f"Posture q = (q1, q2, q3, q4) = ({q[0]:.4f}, {q[1]:.4f}, {q[2]:.1f}, {q[3]:.1f}) rad, the thesis's "
        "start posture (section 4.2.2). All angles are clockwise positive.\n"
        "q1 is the stance shank's absolute angle from the upward vertical at the stance foot; q3 (stance knee), "
        "q2 (hip) and q4 (swing knee)\nare relative: from the dashed extension of the previous link to the link "
        "itself. Arrows run from the reference line to the link,\nso q1 and q3 (negative here) are drawn "
        "counter-clockwise. Chain order: q = (theta1, theta3, theta2, theta4). Dots: centres of mass."
    )
    fig.text(0.5, 0.035, caption, ha="center", va="bottom", fontsize=8.6, wrap=False)
    fig.subplots_adjust(left=0.02, right=0.98, top=0.95, bottom=0.13)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Generate the documentation figures.")
    ap.add_argument("--out", type=Path, default=HERE / "figures", help="output directory")
    args = ap.parse_args(argv)
    for p in (conventions_figure(args.out / "conventions.png"),):
        print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
