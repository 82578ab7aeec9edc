"""Pictures of a walk of many steps (``underwalk.hybrid.walk.WalkResult``).

=====================================  ===================================================
``walk_strip(result, ax=None)``        film strip: postures of every step walking across
                                       the page over the sloped ground
``plot_limit_cycle(result, ax=None)``  stance angle q1 against its rate over all steps
``plot_step_metrics(result)``          step length, duration, speed, impact loss per step
``animate_walk(result, path)``         GIF of the walk in world coordinates
``save_walk_figures(result, out)``     all of them as files
=====================================  ===================================================

Drawing never computes physics: positions come from ``model.joint_positions``
plus each sample's stance-foot position stored in the result.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import _style as st
from ._data import layout
from .stick import draw_posture

__all__ = ["walk_strip", "plot_limit_cycle", "plot_step_metrics", "animate_walk", "save_walk_figures", "plot_walk"]


def _world(result, j: int) -> np.ndarray:
    return result.model.joint_positions(result.q[:, j]) + result.stance_foot[:, j]


def _ground(ax, result, x0: float, x1: float) -> None:
    g = np.tan(result.slope)
    ax.fill_between([x0, x1], [-x0 * g - 0.08, -x1 * g - 0.08], [-x0 * g, -x1 * g], color=st.GROUND_FILL, lw=0,
                    zorder=0)
    ax.plot([x0, x1], [-x0 * g, -x1 * g], color=st.GROUND, lw=1.4, zorder=1)


def walk_strip(result, ax=None, frames_per_step: int = 4, max_steps: int = 12):
    """Film strip of the walk: ``frames_per_step`` postures of each of the first ``max_steps`` steps."""
    fig, ax = st.axes_or_new(ax, figsize=(10.0, 3.2))
    steps = np.unique(result.step)[:max_steps]
    lay = layout(result.model)
    xs = []
    for k in steps:
        idx = np.flatnonzero(result.step == k)
        picks = idx[np.linspace(0, idx.size - 1, frames_per_step).round().astype(int)]
        for i, j in enumerate(picks):
            P = _world(result, j)
            draw_posture(ax, P, alpha=0.35 + 0.65 * (i + 1) / frames_per_step, lw=2.0, layout=lay)
            xs.extend(P[:, 0])
    x0, x1 = min(xs) - 0.1, max(xs) + 0.1
    _ground(ax, result, x0, x1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{result.model.name}: {result.steps_completed} steps, {result.status}")
    return ax


def plot_limit_cycle(result, ax=None):
    """q1 (the stance angle) against dq1 over all steps: a closed curve when the gait is periodic."""
    fig, ax = st.axes_or_new(ax, figsize=(5.0, 4.0))
    th, dth = result.limit_cycle()
    steps = np.unique(result.step)
    colors = st.color_cycle()
    for k in steps:
        m = result.step == k
        ax.plot(th[m], dth[m], lw=1.0, color=colors[int(k) % len(colors)] if len(steps) <= 10 else "C0",
                alpha=0.4 + 0.6 * (k + 1) / len(steps))
    ax.set_xlabel(f"{result.model.coords.names[0]} [rad]")
    ax.set_ylabel(f"d{result.model.coords.names[0]} [rad/s]")
    ax.set_title("limit cycle (stance angle and rate, all steps)")
    return ax


def plot_step_metrics(result, fig=None):
    """Step length, duration, speed and impact loss against the step index."""
    fig = fig or st.new_figure((8.0, 5.0))
    axes = fig.subplots(2, 2, sharex=True)
    done = [s for s in result.steps if s.status == "foot_strike"]
    k = [s.index for s in done]
    for ax, key, label in ((axes[0, 0], "step_length", "step length [m]"), (axes[0, 1], "duration", "duration [s]"),
                           (axes[1, 0], "speed", "speed [m/s]"), (axes[1, 1], "impact_loss", "impact loss [J]")):
        ax.plot(k, [getattr(s, key) for s in done], "o-", ms=3)
        ax.set_ylabel(label)
    for ax in axes[1]:
        ax.set_xlabel("step")
    fig.suptitle(f"{result.model.name}: per step ({result.status})")
    return fig


def animate_walk(result, path, fps: int = 20, max_frames: int = 400, dpi: int = 70):
    """GIF of the walk (real time, at most ``max_frames`` frames)."""
    import matplotlib.animation as manim

    path = Path(path)
    span = float(result.t[-1] - result.t[0])
    nfr = int(max(2, min(max_frames, round(span * fps))))
    times = np.linspace(result.t[0], result.t[-1], nfr)
    idx = np.minimum(np.searchsorted(result.t, times), result.t.size - 1)
    allP = np.array([_world(result, j) for j in idx])
    fig = st.new_figure((7.0, 3.0), pyplot=False)
    ax = fig.add_subplot()
    x0, x1 = allP[..., 0].min() - 0.3, allP[..., 0].max() + 0.3
    y1 = allP[..., 1].max() + 0.2
    _ground(ax, result, x0, x1)
    ax.set_xlim(x0, x1)
    ax.set_ylim(min(allP[..., 1].min(), -x1 * np.tan(result.slope)) - 0.1, y1)
    ax.set_aspect("equal")
    lay = layout(result.model)
    rows, extras = lay if lay is not None else (list(range(result.model.n + 1)), [])
    lines = draw_posture(ax, allP[0][rows])
    others = [ax.plot([], [], color="0.35", lw=2.6, solid_capstyle="round")[0] for _ in extras]
    txt = ax.text(0.01, 0.95, "", transform=ax.transAxes, va="top", fontsize=8)
    h = max(1, (len(rows) - 1) // 2)

    def frame(i):
        P = allP[i]
        L = P[rows]
        lines[0].set_data(L[: h + 1, 0], L[: h + 1, 1])
        lines[1].set_data(L[h:, 0], L[h:, 1])
        for ln, (p0, p1) in zip(others, extras):
            ln.set_data([P[p0, 0], P[p1, 0]], [P[p0, 1], P[p1, 1]])
        txt.set_text(f"t = {times[i]:.2f} s, step {int(result.step[idx[i]])}")
        return (*lines, *others, txt)

    anim = manim.FuncAnimation(fig, frame, frames=nfr, blit=False)
    anim.save(str(path), writer=manim.PillowWriter(fps=fps), dpi=dpi)
    return path


def save_walk_figures(result, out_dir, animation: bool = True, dpi: int = 110) -> list[Path]:
    """Write ``walk_strip.png``, ``limit_cycle.png``, ``steps.png`` (and ``walk.gif``) into ``out_dir``."""
    out = Path(out_dir)
    paths = []
    for name, draw in (("walk_strip.png", lambda: walk_strip(result).figure),
                       ("limit_cycle.png", lambda: plot_limit_cycle(result).figure),
                       ("steps.png", lambda: plot_step_metrics(result))):
        fig = draw()
        fig.savefig(out / name, dpi=dpi)
        paths.append(out / name)
        import matplotlib.pyplot as plt

        plt.close(fig)
    if animation:
        paths.append(animate_walk(result, out / "walk.gif"))
    return paths


def plot_walk(result, kind: str = "film", **kw):
    """Dispatch for ``WalkResult.plot``: ``film``, ``limit_cycle`` or ``steps``."""
    kinds = {"film": walk_strip, "limit_cycle": plot_limit_cycle, "steps": plot_step_metrics}
    if kind not in kinds:
        raise ValueError(f"kind = {kind!r}: one of {', '.join(kinds)}")
    return kinds[kind](result, **kw)
