"""The figure of a sampled-data walk: what the controller commanded and saw against what happened."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_realloop", "save_realloop_figure"]


def plot_realloop(phase, names=None, pyplot: bool = False):
    """Commanded against applied (motor) torque and estimated against true velocity, per joint.

    Parameters
    ----------
    phase : SampledPhase
        After a walk: its ``traces`` (one per step) hold the sample arrays.
    names : list of str, optional
        Coordinate names (default: the plant's).
    pyplot : bool
        Register the figure with pyplot.

    Returns
    -------
    matplotlib.figure.Figure
        Left column: tau_cmd (dots) and the held motor torque (steps) [N m] of each actuated
        joint; right column: dq_est (steps) and the true dq (line) [rad/s] of each coordinate,
        both at the sample instants over all steps.
    """
    from ..viz._style import TIME_LABEL, new_figure

    plant = phase.plant
    names = list(names or plant.coords.names)
    act = list(plant.actuated_indices)
    rows = max(len(act), plant.n)
    fig = new_figure((11, 1.9 * rows + 0.6), pyplot=pyplot)
    axes = fig.subplots(rows, 2, squeeze=False, sharex=True)
    if not phase.traces:
        fig.suptitle("no samples")
        return fig
    S = np.concatenate([tr[0] for tr in phase.traces])
    C = np.concatenate([tr[1] for tr in phase.traces], axis=1)
    M = np.concatenate([tr[2] for tr in phase.traces], axis=1)
    E = np.concatenate([tr[3] for tr in phase.traces], axis=1)
    V = np.concatenate([tr[4] for tr in phase.traces], axis=1)
    for a, j in enumerate(act):
        ax = axes[a, 0]
        ax.plot(S, C[a], ".", ms=2, color="tab:orange", label="commanded")
        ax.step(S, M[a], where="post", lw=0.9, color="tab:blue", label="applied (held)")
        lim = phase.actuator.limit[a]
        if np.isfinite(lim):
            for sgn in (-1, 1):
                ax.axhline(sgn * lim, color="red", lw=0.6, ls="--")
        ax.set_ylabel(f"tau {names[j]} [N m]")
    for j in range(plant.n):
        ax = axes[j, 1]
        ax.plot(S, V[j], lw=0.9, color="black", label="true")
        ax.step(S, E[j], where="post", lw=0.7, color="tab:green", label="estimated")
        ax.set_ylabel(f"d{names[j]} [rad/s]")
    for ax in axes[len(act):, 0]:
        ax.set_visible(False)
    axes[0, 0].legend(fontsize=7, loc="best")
    axes[0, 1].legend(fontsize=7, loc="best")
    for ax in (axes[len(act) - 1, 0], axes[-1, 1]):
        ax.set_xlabel(TIME_LABEL)
        ax.tick_params(labelbottom=True)
    rep = phase.report()
    fig.suptitle(f"sampled loop: T_s = {phase.period:g} s, delay {phase.delay}, velocity {phase.sensor.estimator},"
                 f" {rep['saturated_samples']} of {rep['samples']} samples saturated", fontsize=9)
    return fig


def save_realloop_figure(phase, path, dpi: int = 110) -> Path:
    """Write :func:`plot_realloop` to ``path`` (PNG); returns the path."""
    fig = plot_realloop(phase)
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    return path
