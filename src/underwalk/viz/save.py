"""Write all figures of one step to a directory."""

from __future__ import annotations

import shutil
from pathlib import Path

from . import _style as st
from .animation import animate
from .plots import plot_angles, plot_foot, plot_overview, plot_torques, plot_tracking, plot_velocities
from .stick import step_strip

__all__ = ["save_figures"]


def save_figures(result, out_dir, animation=True, dpi=120, frames=8):
    """Write the plots (and the animation) of one step to ``out_dir``.

    Files: ``angles.png``, ``velocities.png``, ``torques.png``,
    ``tracking.png``, ``foot.png``, ``overview.png``, ``steps.png`` (the film
    strip), and with ``animation`` ``step.gif`` plus ``step.mp4`` when
    ``ffmpeg`` is on the PATH.

    Parameters
    ----------
    result : simulation result
        Needs ``model``, ``t``, ``q``, ``dq``, ``tau`` and ``error`` (see the
        plot functions).
    out_dir : str or path-like
        Directory, created if missing; existing files are overwritten.
    animation : bool or dict
        Also write the animation: ``True`` with the defaults of
        :func:`animate`, or a dict of its keyword arguments (``fps``,
        ``duration``, ``slowdown``, ...).
    dpi : float
        Resolution of the PNGs.
    frames : int
        Postures in ``steps.png``.

    Returns
    -------
    list of pathlib.Path
        The files written, in the order above.

    Notes
    -----
    The figures are Agg figures made here and not registered with pyplot,
    so nothing stays open and the caller's backend does not matter.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []

    def single(name, fn, figsize, **kw):
        fig = st.new_figure(figsize, pyplot=False)
        fn(result, fig.add_subplot(), **kw)
        p = out / name
        fig.savefig(p, dpi=dpi)
        paths.append(p)

    single("angles.png", plot_angles, (7, 4))
    single("velocities.png", plot_velocities, (7, 4))
    single("torques.png", plot_torques, (7, 4))
    single("tracking.png", plot_tracking, (7, 4))
    single("foot.png", plot_foot, (7, 4))
    fig = plot_overview(result, fig=st.new_figure((13, 11), pyplot=False))
    p = out / "overview.png"
    fig.savefig(p, dpi=dpi)
    paths.append(p)
    single("steps.png", step_strip, (min(2.5 + 1.55 * frames, 20.0), 3.6), frames=frames)
    if animation:
        kw = dict(animation) if isinstance(animation, dict) else {}
        paths.append(animate(result, out / "step.gif", **kw))
        if shutil.which("ffmpeg"):
            paths.append(animate(result, out / "step.mp4", **kw))
    return paths
