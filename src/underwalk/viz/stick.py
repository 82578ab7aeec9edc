"""Stick figures of a step: a film strip of postures, or all postures in place.

The thesis shows a step as a sequence of stick figures (figures 4.4, 4.11,
4.19, 4.26) and compares two methods' steps drawn over each other (figure
4.31). Postures come from ``model.joint_positions(q)`` only.

The stance leg is the chain from the stance foot (joint 0) to the hip (joint
``n // 2``), the swing leg from the hip to the swing foot (joint ``n``): for
the 4-link walker links 1-2 and 3-4, for the Acrobot link 1 and link 2.
"""

from __future__ import annotations

import numpy as np
from matplotlib.lines import Line2D

from . import _style as st
from ._data import as_run, positions, swing_row
from ._data import layout as _layout

__all__ = ["step_strip"]


def hip_index(n: int) -> int:
    """Index of the joint between stance and swing leg: ``n // 2``."""
    return max(1, n // 2)


def draw_posture(ax, P, dx=0.0, stance=st.STANCE, swing=st.SWING, lw=2.6, alpha=1.0, ls="-", zorder=3,
                 joints=True, layout=None):
    """Draw one posture ``P`` ``(n+1, 2)`` shifted by ``dx`` along x; returns the two leg lines.

    ``layout`` (:func:`underwalk.viz._data.layout`) for a tree: the legs along its path from the stance
    foot to the swing foot, the other links (a torso) in grey.
    """
    P = np.asarray(P, dtype=float)
    if layout is not None:
        path, extras = layout
        for p0, p1 in extras:
            ax.plot([P[p0, 0] + dx, P[p1, 0] + dx], [P[p0, 1], P[p1, 1]], color="0.35", lw=lw, alpha=alpha, ls=ls,
                    zorder=zorder, solid_capstyle="round")
        P = P[path]
    h = hip_index(P.shape[0] - 1)
    mk = dict(marker="o", ms=3.2 if joints else 0, mec="white", mew=0.6) if joints else {}
    a = ax.plot(P[: h + 1, 0] + dx, P[: h + 1, 1], color=stance, lw=lw, alpha=alpha, ls=ls, zorder=zorder,
                solid_capstyle="round", **mk)[0]
    b = ax.plot(P[h:, 0] + dx, P[h:, 1], color=swing, lw=lw, alpha=alpha, ls=ls, zorder=zorder,
                solid_capstyle="round", **mk)[0]
    if joints:
        # the hip, and the stance foot as a pivot on the ground
        ax.plot(P[h, 0] + dx, P[h, 1], "o", color="0.15", ms=4.5, alpha=alpha, zorder=zorder + 0.1)
        ax.plot(P[0, 0] + dx, P[0, 1], "^", color="0.15", ms=6, alpha=alpha, zorder=zorder + 0.1)
    return a, b


def draw_ground(ax, x0, x1, depth) -> None:
    """Ground line ``y = 0`` from ``x0`` to ``x1`` with a shaded band of ``depth`` below it."""
    ax.fill_between([x0, x1], [-depth, -depth], [0, 0], color=st.GROUND_FILL, zorder=0, lw=0)
    ax.plot([x0, x1], [0, 0], color=st.GROUND, lw=1.4, zorder=1)


def draw_trace(ax, foot, dx=0.0, color=st.TRACE, alpha=1.0, lw=1.1, below_color=st.PENETRATION):
    """Swing-foot trace ``foot`` ``(2, N)``, the part below the ground over-drawn in ``below_color``.

    Returns whether any part is below the ground.
    """
    x, y = foot[0] + dx, foot[1]
    ax.plot(x, y, color=color, lw=lw, ls=(0, (3, 2)), alpha=alpha, zorder=2)
    below = y < -st.GROUND_TOL
    if np.any(below):
        # widen the mask by one sample so isolated points still draw a segment
        show = below | np.r_[below[1:], False] | np.r_[False, below[:-1]]
        ax.plot(np.ma.masked_where(~show, x), np.ma.masked_where(~show, y), color=below_color, lw=2.4,
                alpha=alpha, zorder=4, solid_capstyle="round")
        return True
    return False


def _legend_handles(single, colors, labels, penetration, target, trace, below_color, target_color):
    hs = []
    if single:
        hs += [Line2D([], [], color=st.STANCE, lw=2.6, label="stance leg"),
               Line2D([], [], color=st.SWING, lw=2.6, label="swing leg")]
    else:
        hs += [Line2D([], [], color=c, lw=2.6, label=lab) for c, lab in zip(colors, labels)]
    if trace:
        hs.append(Line2D([], [], color=st.TRACE if single else "0.3", lw=1.1, ls=(0, (3, 2)),
                         label="swing-foot trace"))
    if penetration:
        hs.append(Line2D([], [], color=below_color, lw=2.4, marker="o", ms=5, label="below the ground"))
    if target:
        hs.append(Line2D([], [], color=target_color, lw=1.5, ls="--", label="target end posture"))
    return hs


_REDS = {"red", "r", "tab:red", "#ff0000", "#d62728", "c3"}


def draw_steps(ax, runs, frames=8, overlay=False, colors=None, labels=None, trace=True, spacing=None,
               legend=True):
    """Draw the steps of several runs at common times (the engine of :func:`step_strip`).

    With one run and ``colors=None`` the legs get the stance/swing colours;
    otherwise each run is drawn in its colour (figure 4.31), its swing-foot
    trace too, the target end posture in grey, and ground penetration in
    dark orange when red is one of the run colours. Frames are at ``frames``
    evenly spaced times over the union of the runs' time spans; a run is not
    drawn after it ends. Returns the frame times and the spacing [m].
    """
    single = colors is None
    if single:
        colors = [None] * len(runs)
        below_color, target_color = st.PENETRATION, st.TARGET
    else:
        below_color = "darkorange" if any(str(c).lower() in _REDS for c in colors) else st.PENETRATION
        target_color = "0.5"
    labels = list(labels) if labels is not None else [r.label or f"run {i + 1}" for i, r in enumerate(runs)]
    t0, t1 = min(r.t[0] for r in runs), max(r.t[-1] for r in runs)
    times = np.linspace(t0, t1, frames) if frames > 1 else np.array([t1])

    # extents of every posture of every run: a common spacing and the limits
    allP = [r.positions() for r in runs]
    targets = [positions(r.model, r.target_end)[0] if r.target_end is not None else None for r in runs]
    pts = np.concatenate([P.reshape(-1, 2) for P in allP] + [T for T in targets if T is not None])
    xmin, xmax = pts[:, 0].min(), pts[:, 0].max()
    ymax = max(pts[:, 1].max(), 0.0)
    ymin = min(pts[:, 1].min(), 0.0)
    width = max(xmax - xmin, 1e-9)
    height = max(ymax, width * 0.2)
    if overlay:
        spacing = 0.0
    elif spacing is None:
        spacing = width * 1.15
    offsets = spacing * np.arange(len(times))
    depth = max(0.07 * height, 1.25 * -ymin)

    penetration = False
    for run, color, T in zip(runs, colors, targets):
        stance = st.STANCE if color is None else color
        swing = st.SWING if color is None else color
        tcolor = st.TRACE if color is None else color
        foot = run.foot()
        lay = _layout(run.model)
        sw = swing_row(run.model)
        drawn = [k for k, tk in enumerate(times) if run.t[0] - 1e-12 <= tk <= run.t[-1] + 1e-12]
        Pk = positions(run.model, run.q_at(times[drawn]))
        m = len(drawn)
        if overlay and trace:
            penetration |= draw_trace(ax, foot, color=tcolor, below_color=below_color)
        for j, (k, P) in enumerate(zip(drawn, Pk)):
            dx = offsets[k]
            if overlay:
                a = 0.22 + 0.78 * (j + 1) / m    # older postures fainter
                draw_posture(ax, P, 0.0, stance, swing, lw=2.0 if j < m - 1 else 2.8, alpha=a,
                             zorder=3 + j / m, joints=(j == m - 1) or color is None, layout=lay)
            else:
                a = 1.0
                if trace:
                    upto = run.t <= times[k] + 1e-12
                    penetration |= draw_trace(ax, foot[:, upto], dx, color=tcolor, below_color=below_color)
                draw_posture(ax, P, dx, stance, swing, lw=2.6 if color is None else 2.2, layout=lay)
            if P[sw, 1] < -st.GROUND_TOL:
                penetration = True
                ax.plot(P[sw, 0] + dx, P[sw, 1], "o", color=below_color, ms=6, alpha=a, zorder=5)
        if T is not None and drawn and drawn[-1] == len(times) - 1:
            draw_posture(ax, T, offsets[-1], target_color, target_color, lw=1.5, ls="--", zorder=6,
                         joints=False, layout=lay)

    pad = 0.08 * width
    x0, x1 = xmin + offsets[0] - pad, xmax + offsets[-1] + pad
    draw_ground(ax, x0 - 5 * width, x1 + 5 * width, depth)
    top = ymax + 0.08 * height
    if not overlay:
        for k, tk in enumerate(times):
            ax.text(offsets[k] + 0.5 * (xmin + xmax), top, f"{tk:.3f} s", ha="center", va="bottom",
                    fontsize=8, color="0.2")
        top += 0.14 * height
    ax.set_xlim(x0, x1)
    ax.set_ylim(-depth, top)
    ax.set_aspect("equal", adjustable="box")
    ax.set_ylabel("y [m]")
    ax.set_xlabel("x [m]" if overlay else f"x [m]  (frame k drawn at x + {spacing:.3g} k m)")
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    if legend:
        has_target = any(T is not None for T in targets)
        handles = _legend_handles(single, colors, labels, penetration, has_target, trace, below_color,
                                  target_color)
        if overlay:
            ax.legend(handles=handles, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), framealpha=0.9)
        else:
            ax.legend(handles=handles, fontsize=8, loc="upper center", ncol=len(handles), framealpha=0.9,
                      bbox_to_anchor=(0.5, -0.22))
    return times, spacing


def step_strip(result, ax=None, frames=8, overlay=False, trace=True, legend=True):
    """Stick figures of one step, as a film strip or overlaid in place.

    The thesis's figures 4.4, 4.11, 4.19 and 4.26. Postures at ``frames``
    evenly spaced times from ``result.t[0]`` to ``result.t[-1]`` (linear
    interpolation of ``q``) are drawn side by side, frame ``k`` shifted by
    ``k * spacing`` along x so that no two overlap; the spacing is the width
    of the widest posture plus 15 %. Each frame carries its time and the
    swing-foot trace up to that time.

    Parameters
    ----------
    result : simulation result
        Needs ``model``, ``t`` ``(N,)`` [s] and ``q`` ``(n, N)`` [rad]; uses
        ``target_end`` ``(n,)`` (drawn dashed on the last frame) and
        ``label``/``status`` (the title) when present.
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure when omitted.
    frames : int
        Number of postures, at least 1.
    overlay : bool
        Draw all postures in place, on top of each other (one step seen from
        the side), older ones fainter.
    trace : bool
        Draw the swing-foot trace.
    legend : bool
        Add the legend (stance leg, swing leg, trace, ground penetration,
        target).

    Returns
    -------
    matplotlib.axes.Axes

    Notes
    -----
    Ground penetration (swing foot below ``y = 0``) is drawn in red: on the
    trace and as a red dot on the swing foot of the frames where it is below.
    """
    run = as_run(result)
    frames = int(frames)
    if frames < 1:
        raise ValueError(f"frames = {frames}: must be >= 1")
    if ax is None:
        figsize = (7.5, 4.2) if overlay else (min(2.5 + 1.55 * frames, 20.0), 3.6)
        fig, ax = st.axes_or_new(None, figsize)
    times, _ = draw_steps(ax, [run], frames=frames, overlay=overlay, trace=trace, legend=legend)
    what = "step seen from the side" if overlay else f"step in {frames} frames"
    st.title(ax, run, f"{what}, {run.t[-1] - run.t[0]:.3f} s")
    return ax
