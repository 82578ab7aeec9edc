"""Plots and animations of simulation results (one walking step).

Functions take a simulation result (duck-typed: ``model``, ``t``, ``q``,
``dq``, ``tau``, ``error``, ``derror``, ``error_names``, ``events``,
``status``, ``message``, ``label``, ``target_end``; see
:func:`underwalk.viz._data.as_run`), draw on ``ax`` when given, and return
what they drew on. Drawing never computes physics: positions come from
``model.joint_positions(q)``.

=====================================  =============================================
``plot_angles(result, ax=None)``       q against time (target end marked)
``plot_velocities(result, ax=None)``   dq against time
``plot_torques(result, ax=None)``      motor torques against time
``plot_tracking(result, ax=None)``     constraint errors (``log=True``: abs, log axis)
``plot_foot(result, ax=None)``         swing-foot height, ground, penetration
``plot_overview(result)``              all of the above and the step, one figure
``step_strip(result, ax=None)``        film strip of stick figures (thesis 4.4,
                                       4.11, 4.19, 4.26); ``overlay=True`` in place
``animate(result, path)``              GIF (Pillow) or MP4 (ffmpeg), slow motion
``plot_constraint_functions(...)``     Phi(q1) of several families (4.6-4.7, 4.20-4.22)
``plot_comparison(results)``           method comparison, figures 4.27-4.31
``save_figures(result, out_dir)``      all PNGs and the animation of one step
=====================================  =============================================

Use a non-interactive backend for batch work (``MPLBACKEND=Agg``);
:func:`save_figures` and :func:`animate` draw on Agg figures of their own
whatever the backend.
"""

from .animation import AnimationWriterError, animate
from .plots import (
                    plot_angles,
                    plot_comparison,
                    plot_constraint_functions,
                    plot_foot,
                    plot_overview,
                    plot_torques,
                    plot_tracking,
                    plot_velocities,
)
from .save import save_figures
from .stick import step_strip

__all__ = [
    "plot_angles", "plot_velocities", "plot_torques", "plot_tracking", "plot_foot", "plot_overview",
    "step_strip", "animate", "plot_constraint_functions", "plot_comparison", "save_figures",
    "AnimationWriterError",
]
