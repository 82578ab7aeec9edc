"""Time plots of one step, their overview, constraint functions and method comparison.

Every function takes ``ax=None`` (or makes its own figure) and returns what
it drew on. Plotting never computes physics: the only model call is
``model.joint_positions(q)`` (kinematics), for the swing foot and the stick
figures.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..errors import ShapeError
from . import _style as st
from ._data import as_run
from .stick import draw_steps, step_strip

__all__ = [
    "plot_angles", "plot_velocities", "plot_torques", "plot_tracking", "plot_foot", "plot_overview",
    "plot_constraint_functions", "plot_comparison",
]


def _series(ax, run, Y, names, ylabel, what, unit_fmt="{}"):
    for y, nm in zip(Y, names):
        ax.plot(run.t, y, lw=1.6, label=unit_fmt.format(nm))
    st.time_axis(ax, run)
    st.mark_events(ax, run.events)
    ax.set_ylabel(ylabel)
    st.title(ax, run, what)


def plot_angles(result, ax=None):
    """Joint angles ``q`` against time, with the target end posture.

    Parameters
    ----------
    result : simulation result
        Needs ``model``, ``t`` ``(N,)`` [s], ``q`` ``(n, N)`` [rad]; marks
        ``events`` and, when given, ``target_end`` ``(n,)`` at the end time.
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure when omitted.

    Returns
    -------
    matplotlib.axes.Axes
    """
    run = as_run(result)
    fig, ax = st.axes_or_new(ax)
    _series(ax, run, run.q, run.names, "angle [rad]", "joint angles q")
    if run.target_end is not None:
        colors = [ln.get_color() for ln in ax.get_lines()[: run.n]]
        for c, v in zip(colors, run.target_end):
            ax.plot(run.t[-1], v, marker="x", ms=9, mew=2.2, color=c, clip_on=False, zorder=5)
        ax.plot([], [], "x", color="0.2", ms=8, mew=2, label="target end")
    st.legend(ax, loc="best")
    return ax


def plot_velocities(result, ax=None):
    """Joint velocities ``dq`` [rad/s] against time.

    Parameters
    ----------
    result : simulation result
        Needs ``model``, ``t`` ``(N,)`` [s] and ``dq`` ``(n, N)`` [rad/s].
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure when omitted.

    Returns
    -------
    matplotlib.axes.Axes
    """
    run = as_run(result)
    if run.dq is None:
        raise ShapeError("result.dq is missing: plot_velocities needs the joint velocities (n, N)")
    fig, ax = st.axes_or_new(ax)
    _series(ax, run, run.dq, run.names, "angular velocity [rad/s]", "joint velocities dq", "d{}")
    st.legend(ax, loc="best")
    return ax


def plot_torques(result, ax=None):
    """Motor torques ``tau`` [N m] against time, one line per actuated joint.

    Parameters
    ----------
    result : simulation result
        Needs ``model``, ``t`` ``(N,)`` [s] and ``tau`` ``(m, N)`` [N m]; the
        lines are named after the actuated coordinates ``model.coords.names[1:]``
        (or ``result.tau_names``).
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure when omitted.

    Returns
    -------
    matplotlib.axes.Axes
    """
    run = as_run(result)
    if run.tau is None:
        raise ShapeError("result.tau is missing: plot_torques needs the motor torques (m, N)")
    fig, ax = st.axes_or_new(ax)
    _series(ax, run, run.tau, run.tau_names, "motor torque [N m]", "motor torques", "tau at {}")
    ax.axhline(0, color="0.6", lw=0.8, zorder=0)
    st.legend(ax, loc="best")
    return ax


def plot_tracking(result, ax=None, log=False, rates=False):
    """Virtual-constraint errors ``q_a - Phi_a(q1)`` against time.

    Parameters
    ----------
    result : simulation result
        Needs ``t`` ``(N,)`` [s] and ``error`` ``(k, N)`` [rad] (``k`` may be
        0), named by ``error_names``; ``derror`` ``(k, N)`` [rad/s] with
        ``rates=True``.
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure when omitted.
    log : bool
        Plot ``|e|`` on a logarithmic axis (shows the convergence rate).
    rates : bool
        Plot the error rates ``derror`` instead of the errors.

    Returns
    -------
    matplotlib.axes.Axes
    """
    run = as_run(result)
    fig, ax = st.axes_or_new(ax)
    E = run.derror if rates else run.error
    if rates and E is None:
        raise ShapeError("result.derror is missing: plot_tracking(rates=True) needs the error rates (k, N)")
    unit = "rad/s" if rates else "rad"
    sym = "d/dt (q_a - Phi_a(q1))" if rates else "q_a - Phi_a(q1)"
    if E.shape[0] == 0:
        st.empty(ax, "no virtual constraints (k = 0)")
    elif log:
        floor = np.finfo(float).tiny
        for e, nm in zip(E, run.error_names):
            ax.semilogy(run.t, np.maximum(np.abs(e), floor), lw=1.6, label=nm)
        # at most 10 decades below the peak: zero crossings would otherwise stretch the axis to 1e-300
        A = np.abs(E)
        ax.set_ylim(bottom=max(0.5 * A[A > 0].min(initial=A.max()), 1e-10 * A.max(), floor))
    else:
        for e, nm in zip(E, run.error_names):
            ax.plot(run.t, e, lw=1.6, label=nm)
        ax.axhline(0, color="0.6", lw=0.8, zorder=0)
    st.time_axis(ax, run)
    st.mark_events(ax, run.events)
    ax.set_ylabel(f"|{sym}| [{unit}]" if log else f"{sym} [{unit}]")
    st.title(ax, run, "constraint error rates" if rates else "constraint errors")
    st.legend(ax, loc="best")
    return ax


def plot_foot(result, ax=None):
    """Swing-foot height against time, with the ground and the events.

    Parameters
    ----------
    result : simulation result
        Needs ``model``, ``t`` ``(N,)`` [s] and ``q`` ``(n, N)`` [rad]; the
        height is ``model.joint_positions(q)[-1, 1]`` [m].
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure when omitted.

    Returns
    -------
    matplotlib.axes.Axes

    Notes
    -----
    Time below the ground (height < 0) is shaded red and the lowest point of
    the swing (after the first 10 % of the step, where the foot lifts off)
    is annotated in mm.
    """
    run = as_run(result)
    fig, ax = st.axes_or_new(ax)
    y = run.foot()[1]
    ax.plot(run.t, y, color=st.SWING, lw=1.8, label="swing foot height")
    ax.axhline(0, color=st.GROUND, lw=1.4, label="ground (y = 0)")
    below = y < -st.GROUND_TOL
    if np.any(below):
        ax.fill_between(run.t, y, 0, where=below, color=st.PENETRATION, alpha=0.35, lw=0,
                        interpolate=True, label="below the ground")
    lo, hi = min(y.min(), 0.0), max(y.max(), 0.0)
    span = max(hi - lo, 1e-3)
    ax.axhspan(lo - 0.5 * span, 0, color=st.GROUND_FILL, zorder=0)
    ax.set_ylim(lo - 0.12 * span, hi + 0.18 * span)
    mid = run.t >= run.t[0] + 0.1 * (run.t[-1] - run.t[0])
    j = np.flatnonzero(mid)[np.argmin(y[mid])]
    low_mm = 1e3 * y[j] if abs(y[j]) > st.GROUND_TOL else 0.0
    ax.annotate(f"min {low_mm:.1f} mm", (run.t[j], y[j]), xytext=(0, -14), textcoords="offset points",
                ha="center", fontsize=8, color=st.PENETRATION if y[j] < -st.GROUND_TOL else "0.25")
    st.time_axis(ax, run)
    st.mark_events(ax, run.events)
    ax.set_ylabel("swing-foot height [m]")
    st.title(ax, run, "swing foot")
    st.legend(ax, loc="upper right")
    return ax


def plot_overview(result, fig=None):
    """All plots of one step on one figure.

    Panels: angles, velocities, torques, constraint errors, swing-foot
    height and the step seen from the side (:func:`step_strip` with
    ``overlay=True``); the suptitle carries the label, status and message.

    Parameters
    ----------
    result : simulation result
        Needs everything the panels need (``t``, ``q``, ``dq``, ``tau``,
        ``error``).
    fig : matplotlib.figure.Figure, optional
        An empty figure to draw on; a new 13 x 11 in pyplot figure when omitted.

    Returns
    -------
    matplotlib.figure.Figure
    """
    run = as_run(result)
    if fig is None:
        fig = st.new_figure((13, 11))
    axs = fig.subplots(3, 2)
    plot_angles(run, axs[0, 0])
    plot_velocities(run, axs[0, 1])
    plot_torques(run, axs[1, 0])
    plot_tracking(run, axs[1, 1])
    plot_foot(run, axs[2, 0])
    step_strip(run, axs[2, 1], frames=8, overlay=True)
    for ax in axs.flat:  # the run is in the suptitle; keep the panel titles short
        ax.set_title(ax.get_title().split("\n")[0], fontsize=10)
    for ax in axs.flat[:5]:
        ax.sharex(axs[0, 0])
    head = run.title
    msg = f"\n{run.message}" if run.message else ""
    fig.suptitle(f"{head}{msg}", fontsize=12, color="black" if run.success or not run.status else "firebrick")
    if fig.get_layout_engine() is None:
        fig.tight_layout()
    return fig


# --------------------------------------------------------------- constraints

def _evaluate(family, name, q1):
    if hasattr(family, "evaluate"):
        out = family.evaluate(q1)
        Phi = out[0] if isinstance(out, tuple) else out
    elif callable(family):
        Phi = family(q1)
    else:
        raise TypeError(f"families[{name!r}] has no .evaluate(q1) and is not callable")
    Phi = np.asarray(Phi, dtype=float)
    if Phi.ndim == 1:
        Phi = Phi[None, :]
    if Phi.ndim != 2 or Phi.shape[1] != q1.size:
        raise ShapeError(f"families[{name!r}] returned Phi of shape {Phi.shape}: expected (k, {q1.size}) "
                         f"for {q1.size} samples of q1")
    return Phi


def plot_constraint_functions(families, q1_range, coords=("q2", "q3", "q4"), ax=None, reference=None,
                              samples=300):
    """Virtual-constraint functions ``Phi(q1)`` of several families, one panel per coordinate.

    The thesis's figures 4.6-4.7 (regression against the desired curve) and
    4.20-4.22 (the 4-point Lagrange polynomial).

    Parameters
    ----------
    families : dict of str to object
        Name -> constraint family: an object with ``.evaluate(q1)``
        returning ``(Phi, dPhi, ddPhi)`` with ``Phi`` ``(k, N)`` [rad] for a
        vector ``q1`` ``(N,)``, or a callable ``q1 -> Phi`` ``(k, N)``.
    q1_range : (float, float) or array_like
        ``(low, high)`` [rad], sampled at ``samples`` points, or the q1
        samples themselves (more than 2 values).
    coords : sequence of str
        Names of the constrained coordinates, one per row of ``Phi``
        (``k = len(coords)``).
    ax : Axes or sequence of Axes, optional
        ``k`` axes to draw on (one Axes when ``k = 1``); a new figure with
        ``k`` panels side by side when omitted.
    reference : (array_like, array_like), optional
        ``(q1 (M,), values (k, M))``, e.g. a trajectory to be fitted, drawn
        in red.
    samples : int
        Number of q1 samples for a ``(low, high)`` range.

    Returns
    -------
    list of matplotlib.axes.Axes
    """
    if not isinstance(families, Mapping) or not families:
        raise TypeError("families must be a non-empty dict name -> constraint family")
    q1r = np.asarray(q1_range, dtype=float).reshape(-1)
    if q1r.size == 2:
        q1 = np.linspace(q1r[0], q1r[1], int(samples))
    elif q1r.size > 2:
        q1 = q1r
    else:
        raise ShapeError(f"q1_range has {q1r.size} values: give (low, high) or the q1 samples")
    coords = tuple(coords)
    k = len(coords)
    if ax is None:
        fig = st.new_figure((4.3 * k + 0.6, 3.9))
        axes = list(np.atleast_1d(fig.subplots(1, k)))
    else:
        axes = [ax] if not isinstance(ax, (Sequence, np.ndarray)) else list(np.ravel(ax))
        if len(axes) != k:
            raise ShapeError(f"{len(axes)} axes given for {k} coordinates {coords}")
    cycle = [c for c in st.color_cycle() if c not in ("tab:red", "#d62728", "C3")]
    for i, (name, fam) in enumerate(families.items()):
        Phi = _evaluate(fam, name, q1)
        if Phi.shape[0] != k:
            raise ShapeError(f"families[{name!r}] has {Phi.shape[0]} constraint rows, coords has {k}: {coords}")
        for a, row in zip(axes, Phi):
            a.plot(q1, row, color=cycle[i % len(cycle)], lw=1.8, label=name)
    if reference is not None:
        rq1, rv = reference
        rq1 = np.asarray(rq1, dtype=float).reshape(-1)
        rv = np.asarray(rv, dtype=float)
        rv = rv[None, :] if rv.ndim == 1 else rv
        if rv.shape != (k, rq1.size):
            raise ShapeError(f"reference values have shape {rv.shape}: expected ({k}, {rq1.size})")
        for a, row in zip(axes, rv):
            a.plot(rq1, row, color="red", lw=1.4, ls="--", label="reference", zorder=4)
    for a, c in zip(axes, coords):
        a.set_xlabel("q1 [rad]")
        a.set_ylabel(f"Phi for {c} [rad]")
        a.set_title(f"{c} as a function of q1", fontsize=10)
        a.grid(True, alpha=0.3)
        st.legend(a, loc="best")
    return axes


# --------------------------------------------------------------- comparison

def plot_comparison(results, colors=("black", "red"), labels=None, frames=8):
    """Several results over each other: the method comparison of thesis 4.3.

    Parameters
    ----------
    results : sequence of simulation results
        Of the same robot; each needs ``t``, ``q`` and ``dq``.
    colors : sequence of matplotlib colours
        One per result (continued with the default cycle when too few).
        The thesis draws three constraints in black and the Acrobot
        embedding in red.
    labels : sequence of str, optional
        Legend names (default: each result's ``label``).
    frames : int
        Postures in the ``"steps"`` figure.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        ``"q12"`` (q1, q2 against time, fig 4.27), ``"q34"`` (fig 4.28),
        ``"dq12"`` (fig 4.29), ``"dq34"`` (fig 4.30) and ``"steps"`` (the
        steps' stick figures at common times over each other, fig 4.31).
        The q34/dq34 figures exist only for robots with 4 coordinates. The
        figures are pyplot figures; close them with ``plt.close(fig)``.
    """
    runs = [as_run(r, f"results[{i}]") for i, r in enumerate(results)]
    if not runs:
        raise ValueError("results is empty")
    n = min(r.n for r in runs)
    colors = list(colors) + [c for c in st.color_cycle() if c not in colors]
    colors = [colors[i % len(colors)] for i in range(len(runs))]
    labels = list(labels) if labels is not None else [r.label or f"run {i + 1}" for i, r in enumerate(runs)]
    if len(labels) != len(runs):
        raise ValueError(f"{len(labels)} labels for {len(runs)} results")
    names = runs[0].names
    out = {}

    def panels(key, idx, vel):
        fig = st.new_figure((11, 4))
        axs = fig.subplots(1, len(idx))
        for a, i in zip(np.atleast_1d(axs), idx):
            for r, c, lab in zip(runs, colors, labels):
                Y = r.dq if vel else r.q
                if Y is None:
                    raise ShapeError(f"result {lab!r} has no dq: plot_comparison needs joint velocities")
                a.plot(r.t, Y[i], color=c, lw=1.7, label=lab)
                for ev in r.events:
                    a.axvline(ev.t, color=c, ls=":", lw=0.9)
            a.set_xlabel(st.TIME_LABEL)
            a.set_ylabel(f"d{names[i]} [rad/s]" if vel else f"{names[i]} [rad]")
            a.set_title(f"d{names[i]}" if vel else names[i], fontsize=10)
            a.grid(True, alpha=0.3)
            st.legend(a, loc="best")
        kind = "velocities" if vel else "angles"
        fig.suptitle(f"comparison of {kind} " + ", ".join(("d" if vel else "") + names[i] for i in idx),
                     fontsize=11)
        out[key] = fig

    panels("q12", (0, 1), False)
    if n >= 4:
        panels("q34", (2, 3), False)
    panels("dq12", (0, 1), True)
    if n >= 4:
        panels("dq34", (2, 3), True)

    fig = st.new_figure((min(2.5 + 1.55 * frames, 20.0), 3.8))
    ax = fig.add_subplot()
    draw_steps(ax, runs, frames=frames, colors=colors, labels=labels)
    ax.set_title("comparison of steps (postures at common times)", fontsize=10)
    out["steps"] = fig
    return out
