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
computed is lost. :func:`save_run` holds a lock on the folder
(``.underwalk.lock``) while it writes, so two runs saved into one folder at
the same time do not mix their files.

Every file is written atomically (:func:`atomic_write`): to a temporary file
with a unique name in the same directory, then renamed over the target, so a
reader or a concurrent writer never sees half a file and two writers never
share a temporary name. :func:`prepare_out_dir` checks an output directory
before any work; :func:`locked` serializes writers of one shared file.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import ConfigError

__all__ = ["save_run", "save_trajectory", "load_trajectory", "to_jsonable", "atomic_write", "prepare_out_dir",
           "locked"]

#: the longest path and file name component POSIX systems commonly accept
_PATH_MAX, _NAME_MAX = 4096, 255


def prepare_out_dir(path, what: str = "--out") -> Path:
    """Create ``path`` as a writable directory, or raise one ConfigError saying why not.

    Checked before any computing: the path is not an existing file, not too
    long (4096 bytes, 255 per component), every parent is a directory, the
    directory can be created and a file can be created in it.

    Returns
    -------
    Path
        The directory.
    """
    if path is None or str(path) == "":
        raise ConfigError(f"{what} = '': give a directory")
    p = Path(path)
    text = str(p)
    shown = text if len(text) <= 120 else text[:80] + f"... ({len(text)} characters)"
    if not text or "\x00" in text:
        raise ConfigError(f"{what} = {shown!r}: not a usable path")
    if len(os.fsencode(text)) >= _PATH_MAX or any(len(os.fsencode(c)) > _NAME_MAX for c in p.parts):
        raise ConfigError(f"{what} = {shown}: the path is too long (at most {_PATH_MAX} bytes, {_NAME_MAX} per name)")
    try:
        if p.exists() and not p.is_dir():
            raise ConfigError(f"{what} = {shown}: exists and is not a directory")
        p.mkdir(parents=True, exist_ok=True)
    except ConfigError:
        raise
    except FileExistsError:
        raise ConfigError(f"{what} = {shown}: a part of the path is an existing file, not a directory") from None
    except OSError as exc:
        raise ConfigError(f"{what} = {shown}: cannot create the directory: {exc.strerror or exc}") from None
    try:
        fd, probe = tempfile.mkstemp(prefix=".underwalk-probe-", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(f"{what} = {shown}: cannot write in the directory: {exc.strerror or exc}") from None
    return p


def atomic_write(path, data, mode: int = 0o644) -> Path:
    """Write ``data`` (str or bytes) to ``path`` atomically (unique temporary file, then rename).

    The temporary file is ``.<name>.<random>.tmp`` in the same directory, so
    concurrent writers of the same target never collide and the last rename
    wins with a complete file.
    """
    path = Path(path)
    raw = data.encode() if isinstance(data, str) else bytes(data)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(raw)
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


@contextlib.contextmanager
def _atomic_target(path):
    """Yield a unique temporary path next to ``path``; on success it replaces ``path``."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def locked(path, what: str = "output"):
    """Hold an exclusive ``fcntl`` lock on ``path`` (created if needed) for the ``with`` block.

    Writers of one shared file (``sweep.csv``) take it around read-merge-write,
    so concurrent runs cannot lose each other's rows. The lock is released
    when the block ends or the process dies (also on ``kill -9``).
    """
    import fcntl

    try:
        fd = os.open(str(path), os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot open the lock file of the {what}: {exc.strerror or exc}") from None
    try:
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)
                break
            except OSError as exc:           # EINTR: retry
                if exc.errno != errno.EINTR:
                    raise
        yield
    finally:
        with contextlib.suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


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
    with _atomic_target(npz) as tmp, open(tmp, "wb") as f:
        np.savez(f, t=result.t, q=result.q, dq=result.dq, tau=result.tau, error=result.error,
                 derror=result.derror, names=np.array(names), tau_names=np.array(tau_names))
    header = (["t"] + names + [f"d{nm}" for nm in names] + [f"tau_{nm}" for nm in tau_names]
              + [f"err_{i}" for i in range(result.error.shape[0])])
    cols = [result.t[None, :], result.q, result.dq, result.tau, result.error]
    table = np.vstack([c for c in cols if c.size]).T
    csv = out / "trajectory.csv"
    with _atomic_target(csv) as tmp:
        np.savetxt(tmp, table, delimiter=",", header=",".join(header[: table.shape[1]]), comments="", fmt="%.12g")
    return [npz, csv]


def load_trajectory(path) -> dict:
    """Read ``trajectory.npz`` back into a dict of arrays."""
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def save_run(result, out_dir, figures: bool = True, animation: bool = True) -> list[Path]:
    """Trajectory, summary and (optionally) the figures and animation of a step.

    A run that ended at its first sample (e.g. ``t_max`` below the first
    step, or a fall detected at t = 0) is saved all the same: its trajectory
    and summary are written, the figures (which need two samples) are left
    out.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with locked(out / ".underwalk.lock", "run folder"):      # one writer at a time: the files belong to one run
        paths = save_trajectory(result, out)
        summary = out / "summary.json"
        atomic_write(summary, json.dumps(to_jsonable(result.summary()), indent=2))
        paths.append(summary)
        if figures and np.asarray(result.t).size >= 2:
            from ..viz import save_figures

            paths += [Path(p) for p in save_figures(result, out, animation=animation)]
    return paths
