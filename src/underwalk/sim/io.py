"""Writing a step to disk: trajectory files and the summary.

Files written by :func:`save_run` into ``out_dir``:

``trajectory.npz``
    ``t`` (N,) [s]; ``q``, ``dq`` (n, N) [rad, rad/s] in the robot's
    coordinates (state-major); ``tau`` (m, N) [N m]; ``error``, ``derror``
    (k, N); ``names`` (n,) coordinate names; ``tau_names`` (m,).
``trajectory.csv``
    One row per time: ``t``, the angles, the velocities (``d`` + name), the
    torques (``tau_`` + name), the constraint errors.
``summary.json``
    :meth:`StepResult.summary`.

A failed step (scuff, diverged, ...) is written all the same: nothing it
computed is lost.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

__all__ = ["save_run", "save_trajectory", "load_trajectory", "to_jsonable"]


def to_jsonable(obj):
    """Replace non-finite floats by None and numpy scalars by Python ones."""
    if isinstance(obj, dict):
        return {k: to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def save_trajectory(result, out_dir) -> list[Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = list(result.model.coords.names)
    tau_names = [names[i] for i in result.model.actuated_indices]
    npz = out / "trajectory.npz"
    np.savez(npz, t=result.t, q=result.q, dq=result.dq, tau=result.tau, error=result.error,
             derror=result.derror, names=np.array(names), tau_names=np.array(tau_names))
    header = (["t"] + names + [f"d{nm}" for nm in names] + [f"tau_{nm}" for nm in tau_names]
              + [f"err_{i}" for i in range(result.error.shape[0])])
    cols = [result.t[None, :], result.q, result.dq, result.tau, result.error]
    table = np.vstack([c for c in cols if c.size]).T
    csv = out / "trajectory.csv"
    np.savetxt(csv, table, delimiter=",", header=",".join(header[: table.shape[1]]), comments="", fmt="%.12g")
    return [npz, csv]


def load_trajectory(path) -> dict:
    """Read ``trajectory.npz`` back into a dict of arrays."""
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def save_run(result, out_dir, figures: bool = True, animation: bool = True) -> list[Path]:
    """Trajectory, summary and (optionally) the figures and animation of a step."""
    out = Path(out_dir)
    paths = save_trajectory(result, out)
    summary = out / "summary.json"
    summary.write_text(json.dumps(to_jsonable(result.summary()), indent=2))
    paths.append(summary)
    if figures:
        from ..viz import save_figures

        paths += [Path(p) for p in save_figures(result, out, animation=animation)]
    return paths
