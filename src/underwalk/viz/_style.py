"""Shared look of the plots: colours, figure creation, event lines, titles."""

from __future__ import annotations

import matplotlib
from matplotlib.figure import Figure

STANCE = "tab:blue"      # stance leg
SWING = "tab:green"      # swing leg
TRACE = "0.45"           # swing-foot trace
PENETRATION = "red"      # swing foot below the ground
TARGET = "black"         # target end posture (dashed)
GROUND = "0.35"          # ground line
GROUND_FILL = "0.88"     # ground below the line
EVENT = "0.35"           # event lines

TIME_LABEL = "time t [s]"

#: A swing foot lower than this [m] counts as below the ground: round-off of a foot that
#: rests exactly on the ground (y ~ -1e-16 m) is not flagged.
GROUND_TOL = 1e-6


def new_figure(figsize, pyplot: bool = True, layout="constrained", **kw) -> Figure:
    """A new Figure with constrained layout.

    With ``pyplot`` it is registered with pyplot (shown in notebooks, closed
    with ``plt.close``); otherwise a bare Agg figure that nothing else keeps
    alive, for batch work.
    """
    if pyplot:
        import matplotlib.pyplot as plt

        return plt.figure(figsize=figsize, layout=layout, **kw)
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = Figure(figsize=figsize, layout=layout, **kw)
    FigureCanvasAgg(fig)
    return fig


def axes_or_new(ax, figsize=(7.0, 4.0)):
    """``(fig, ax)``: the given Axes and its figure, or a new pyplot figure with one Axes."""
    if ax is None:
        fig = new_figure(figsize)
        ax = fig.add_subplot()
    return ax.figure, ax


def mark_events(ax, events, label: bool = True) -> None:
    """Dashed vertical lines at the event times, their names as ticks on a top axis.

    Call after the x limits are set. Events closer than 3 % of the time span
    share one tick (names joined by " / ").
    """
    events = sorted(events, key=lambda e: e.t)
    for ev in events:
        ax.axvline(ev.t, color=EVENT, ls="--", lw=0.9, zorder=1)
    if not (label and events):
        return
    lo, hi = ax.get_xlim()
    groups = []
    for ev in events:
        if groups and ev.t - groups[-1][0] < 0.03 * (hi - lo):
            groups[-1][1].append(ev.name)
        else:
            groups.append((ev.t, [ev.name]))
    top = ax.secondary_xaxis("top")
    top.set_xticks([g[0] for g in groups], labels=[" / ".join(g[1]) for g in groups])
    top.tick_params(axis="x", labelsize=8, labelcolor=EVENT, color=EVENT, length=3, pad=1)


def time_axis(ax, run) -> None:
    ax.set_xlabel(TIME_LABEL)
    ax.set_xlim(run.t[0], run.t[-1])
    ax.grid(True, alpha=0.3)


def title(ax, run, what: str) -> None:
    """``what`` and the run's label with its status; the status in red when the step failed."""
    ax.set_title(f"{what}\n{run.title}", fontsize=10, color="black" if run.success or not run.status else "firebrick")


def legend(ax, **kw) -> None:
    handles, _ = ax.get_legend_handles_labels()
    if handles:
        kw.setdefault("fontsize", 8)
        kw.setdefault("framealpha", 0.85)
        ax.legend(**kw)


def empty(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.4")


def color_cycle():
    return matplotlib.rcParams["axes.prop_cycle"].by_key().get("color", ["C0", "C1", "C2", "C3"])
