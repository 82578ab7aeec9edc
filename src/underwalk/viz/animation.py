"""A stick-figure animation of one step, written as GIF (Pillow) or MP4 (ffmpeg)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
from matplotlib.animation import FFMpegWriter, PillowWriter
from matplotlib.lines import Line2D
from PIL import Image

from ..errors import UnderwalkError
from . import _style as st
from ._data import as_run, layout, positions
from .stick import draw_ground, hip_index

__all__ = ["animate", "AnimationWriterError"]


class AnimationWriterError(UnderwalkError, RuntimeError):
    """The animation cannot be written in the asked format (e.g. MP4 without ffmpeg)."""


class _GifWriter(PillowWriter):
    """matplotlib's PillowWriter, fast for stick figures.

    Two costs dominate PillowWriter on short animations: redrawing the
    whole figure for every frame, and Pillow quantizing every frame anew
    (about 20 ms each). This writer grabs the canvas as it is (the caller
    blits the moving artists onto a cached background) and maps every frame
    onto one palette made from a representative frame (:meth:`make_palette`).
    """

    def setup(self, fig, outfile, dpi=None):
        super().setup(fig, outfile, dpi=dpi)
        self._images = []
        self._palette = None

    def _grab(self):
        rgba = np.asarray(self.fig.canvas.buffer_rgba())
        return Image.fromarray(rgba[..., :3].copy(), "RGB")

    def make_palette(self):
        """Take the palette (255 colours) from the canvas as it is drawn now."""
        self._palette = self._grab().quantize(255, method=Image.Quantize.FASTOCTREE)

    def grab_frame(self, **savefig_kwargs):
        im = self._grab()
        if self._palette is None:
            self._palette = im.quantize(255, method=Image.Quantize.FASTOCTREE)
        self._images.append(im.quantize(palette=self._palette, dither=Image.Dither.NONE))

    def finish(self):
        self._images[0].save(self.outfile, save_all=True, append_images=self._images[1:],
                             duration=int(round(1000 / self.fps)), loop=0)


def _frame_count(span: float, fps: float, duration, slowdown: float) -> int:
    play = float(duration) if duration is not None else span * float(slowdown)
    return max(2, int(round(play * fps)))


def animate(result, path, fps=30, duration=None, slowdown=20.0, dpi=80, figsize=(6.4, 3.8)):
    """Write a stick-figure animation of a step.

    The step is resampled at ``n_frames = max(2, round(fps * duration))``
    evenly spaced times from ``result.t[0]`` to ``result.t[-1]`` (``q``
    linearly interpolated), and played in slow motion: by default the
    playing time is ``slowdown`` times the simulated time (a 0.12 s step
    lasts 2.4 s, 72 frames). Each frame shows the ground, the stance leg
    (blue) and swing leg (green), the swing-foot trace so far (red where the
    foot is below the ground), the dashed target end posture if given, the
    simulated time, the events passed and the status.

    Parameters
    ----------
    result : simulation result
        Needs ``model``, ``t`` ``(N,)`` [s] and ``q`` ``(n, N)`` [rad]; uses
        ``events``, ``status``, ``label`` and ``target_end`` when present.
    path : str or path-like
        Output file, ending in ``.gif`` (Pillow) or ``.mp4`` (needs
        ``ffmpeg`` on the PATH).
    fps : float
        Frames per second of the output.
    duration : float, optional
        Playing time [s]; overrides ``slowdown``.
    slowdown : float
        Playing time / simulated time when ``duration`` is not given.
    dpi : float
        Resolution; the frame is ``figsize * dpi`` pixels.
    figsize : (float, float)
        Frame size [in].

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    AnimationWriterError
        MP4 asked for and ``ffmpeg`` is not installed.
    ValueError
        Unknown file suffix, or non-positive ``fps``, ``duration`` or ``slowdown``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"path = {str(path)!r}: the animation is written as .gif or .mp4")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise AnimationWriterError(f"cannot write {path}: MP4 needs ffmpeg on the PATH and it was not found; "
                                   "install ffmpeg or write a .gif instead")
    for nm, v in (("fps", fps), ("slowdown", slowdown), ("duration", duration)):
        if v is not None and not (np.isfinite(v) and v > 0):
            raise ValueError(f"{nm} = {v!r}: must be > 0")

    run = as_run(result)
    n_frames = _frame_count(run.t[-1] - run.t[0], fps, duration, slowdown)
    times = np.linspace(run.t[0], run.t[-1], n_frames)
    P = positions(run.model, run.q_at(times))                 # (F, n+1, 2)
    foot = run.foot()                                         # (2, N), full resolution for the trace
    target = positions(run.model, run.target_end)[0] if run.target_end is not None else None
    lay = layout(run.model)
    if lay is not None:                                       # a tree: its two legs (the torso is not drawn here)
        P = P[:, lay[0]]
        target = None if target is None else target[lay[0]]
    h = hip_index(P.shape[1] - 1)
    real = (run.t[-1] - run.t[0]) / max(n_frames / fps, 1e-12)

    pts = np.concatenate([P.reshape(-1, 2), foot.T] + ([target] if target is not None else []))
    xmin, xmax = pts[:, 0].min(), pts[:, 0].max()
    ymin, ymax = min(pts[:, 1].min(), 0.0), max(pts[:, 1].max(), 0.0)
    width = max(xmax - xmin, 1e-9)
    height = max(ymax, 0.2 * width)
    depth = max(0.08 * height, 1.5 * -ymin)

    fig = st.new_figure(figsize, pyplot=False, layout=None, dpi=dpi)
    rect = (0.02, 0.02, 0.96, 0.80)
    ax = fig.add_axes(rect)
    # limits with the aspect of the axes box, so that equal scaling fills the frame
    box_w, box_h = figsize[0] * rect[2], figsize[1] * rect[3]
    need_w, need_h = 1.24 * width, depth + ymax + 0.08 * height
    scale = max(need_w / box_w, need_h / box_h)
    xc = 0.5 * (xmin + xmax)
    ax.set_xlim(xc - 0.5 * box_w * scale, xc + 0.5 * box_w * scale)
    ax.set_ylim(-depth, -depth + box_h * scale)
    ax.set_aspect("equal", adjustable="box")
    ax.axis("off")

    # static layer: ground, target, pivot, titles
    draw_ground(ax, xmin - width, xmax + width, depth)
    if target is not None:
        ax.plot(target[:, 0], target[:, 1], color=st.TARGET, lw=1.3, ls="--", zorder=2, label="target end")
    ax.plot(0, 0, "^", color="0.15", ms=8, zorder=5)
    fig.text(0.5, 0.97, run.label or getattr(run.model, "name", ""), ha="center", va="top", fontsize=10)
    fig.text(0.97, 0.90, f"status: {run.status or '?'}", ha="right", va="top", fontsize=9,
             color="black" if run.success or not run.status else "firebrick")
    handles = [Line2D([], [], color=st.STANCE, lw=3, label="stance leg"),
               Line2D([], [], color=st.SWING, lw=3, label="swing leg"),
               Line2D([], [], color=st.TRACE, lw=1.1, ls=(0, (3, 2)), label="swing-foot trace")]
    if np.any(foot[1] < -st.GROUND_TOL):
        handles.append(Line2D([], [], color=st.PENETRATION, lw=2.4, label="below the ground"))
    if target is not None:
        handles.append(Line2D([], [], color=st.TARGET, lw=1.3, ls="--", label="target end posture"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.0, 1.0), fontsize=7, frameon=False,
              borderaxespad=0.2)

    # moving layer; for GIF it is blitted onto the cached static layer (animated artists are
    # left out of a full draw), for MP4 the writer redraws the whole figure
    blit = suffix == ".gif"
    kw = dict(animated=blit)
    trace, = ax.plot([], [], color=st.TRACE, lw=1.1, ls=(0, (3, 2)), zorder=2, **kw)
    pen, = ax.plot([], [], color=st.PENETRATION, lw=2.4, zorder=4, **kw)
    stance, = ax.plot([], [], color=st.STANCE, lw=3.2, marker="o", ms=4, mec="white", mew=0.6,
                      solid_capstyle="round", zorder=3, **kw)
    swing, = ax.plot([], [], color=st.SWING, lw=3.2, marker="o", ms=4, mec="white", mew=0.6,
                     solid_capstyle="round", zorder=3, **kw)
    hip, = ax.plot([], [], "o", color="0.15", ms=6, zorder=5, **kw)
    footdot, = ax.plot([], [], "o", color=st.PENETRATION, ms=7, zorder=6, **kw)
    clock = fig.text(0.03, 0.90, "", ha="left", va="top", fontsize=9, family="monospace", **kw)
    evtext = ax.text(0.99, 0.98, "", transform=ax.transAxes, ha="right", va="top", fontsize=8, color=st.EVENT,
                     **kw)
    moving = [trace, pen, stance, swing, hip, footdot, clock, evtext]
    background = None

    def draw(k):
        tk = times[k]
        Pk = P[k]
        stance.set_data(Pk[: h + 1, 0], Pk[: h + 1, 1])
        swing.set_data(Pk[h:, 0], Pk[h:, 1])
        hip.set_data([Pk[h, 0]], [Pk[h, 1]])
        upto = run.t <= tk + 1e-12
        fx, fy = foot[0, upto], foot[1, upto]
        trace.set_data(fx, fy)
        below = fy < -st.GROUND_TOL
        show = below | np.r_[below[1:], False] | np.r_[False, below[:-1]]
        pen.set_data(np.ma.masked_where(~show, fx), np.ma.masked_where(~show, fy))
        footdot.set_data(([Pk[-1, 0]], [Pk[-1, 1]]) if Pk[-1, 1] < -st.GROUND_TOL else ([], []))
        clock.set_text(f"t = {tk:.3f} s   ({1 / real:.0f}x slower)" if real < 1 else f"t = {tk:.3f} s")
        evtext.set_text("\n".join(f"{e.name} at {e.t:.3f} s" for e in run.events if e.t <= tk + 1e-12))
        if blit:
            fig.canvas.restore_region(background)
            for artist in moving:
                fig.draw_artist(artist)

    path.parent.mkdir(parents=True, exist_ok=True)
    if blit:
        writer = _GifWriter(fps=fps)
        fig.canvas.draw()
        background = fig.canvas.copy_from_bbox(fig.bbox)
    else:
        writer = FFMpegWriter(fps=fps)
    with writer.saving(fig, str(path), dpi):
        if blit:
            draw(n_frames - 1)   # the last frame has every colour: full trace, penetration, events
            writer.make_palette()
        for k in range(n_frames):
            draw(k)
            writer.grab_frame()
    return path
