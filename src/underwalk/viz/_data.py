"""Reading a simulation result for plotting: checked once, at the boundary.

The plotting layer duck-types the result of one step (``underwalk.sim``):
it needs ``model``, ``t`` and ``q`` and reads the other fields when a plot
asks for them. Nothing here integrates or differentiates the dynamics; the
only model call is :meth:`Model.joint_positions` (kinematics).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ShapeError

#: Statuses that mean the step ended as intended.
GOOD_STATUSES = frozenset({"foot_strike", "phase_end"})


@dataclass(frozen=True)
class Event:
    """One event of a result: its name and time [s]."""

    name: str
    t: float


@dataclass(frozen=True)
class Run:
    """A result, checked and normalised for plotting (private to ``underwalk.viz``).

    Arrays are state-major ``(rows, N)`` with ``N = len(t)``; optional fields
    a result does not have are ``None`` (``tau``, ``dq``) or empty.
    """

    model: object
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray | None
    tau: np.ndarray | None
    tau_names: tuple[str, ...]
    error: np.ndarray
    derror: np.ndarray | None
    error_names: tuple[str, ...]
    events: tuple[Event, ...]
    status: str
    message: str
    label: str
    target_end: np.ndarray | None
    success: bool
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n(self) -> int:
        return self.q.shape[0]

    @property
    def names(self) -> tuple[str, ...]:
        return self.coord_names(self.model, self.n)

    @staticmethod
    def coord_names(model, n: int) -> tuple[str, ...]:
        coords = getattr(model, "coords", None)
        names = tuple(getattr(coords, "names", ()) or ())
        return names if len(names) == n else tuple(f"q{i + 1}" for i in range(n))

    @property
    def title(self) -> str:
        """``label: status`` (status always shown)."""
        head = self.label or getattr(self.model, "name", "") or "step"
        return f"{head}  [{self.status}]" if self.status else head

    def positions(self) -> np.ndarray:
        """Joint positions at every sample, ``(N, n+1, 2)`` [m] (cached)."""
        if "P" not in self._cache:
            self._cache["P"] = positions(self.model, self.q)
        return self._cache["P"]

    def foot(self) -> np.ndarray:
        """Swing-foot position at every sample, ``(2, N)`` [m] (the last joint of a chain, ``swing_row`` of a tree)."""
        return self.positions()[:, swing_row(self.model), :].T

    def q_at(self, times) -> np.ndarray:
        """``q`` linearly interpolated at ``times`` (clipped to the run), ``(n, len(times))``."""
        times = np.clip(np.atleast_1d(np.asarray(times, dtype=float)), self.t[0], self.t[-1])
        return np.vstack([np.interp(times, self.t, row) for row in self.q])


def swing_row(model) -> int:
    """Row of ``joint_positions`` that is the swing foot (the last for a chain)."""
    return int(getattr(model, "swing_row", -1))


def layout(model):
    """How to draw a posture: ``(path, extras)``.

    ``path``: the rows of ``joint_positions`` from the stance foot to the swing foot (the two legs);
    ``extras``: the other links as ``(proximal row, distal row)`` (a torso). A chain is all path.
    """
    segs = getattr(model, "segments", None)
    if segs is None:
        return None
    segs = tuple(segs)
    if segs == tuple((i, i + 1) for i in range(len(segs))):
        return None
    parent = {d: p for p, d in segs}
    path = [swing_row(model)]
    while path[-1] != 0:
        path.append(parent[path[-1]])
    path = path[::-1]
    on = set(zip(path[:-1], path[1:]))
    return path, [sg for sg in segs if sg not in on]


def positions(model, q) -> np.ndarray:
    """Joint positions of ``model`` for each column of ``q`` ``(n, N)``: ``(N, n+1, 2)`` [m]."""
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        q = q[:, None]
    return np.stack([np.asarray(model.joint_positions(q[:, j]), dtype=float) for j in range(q.shape[1])])


def _rows(value, rows, N, name, allow_none=False):
    """``value`` as a float array of shape ``(rows, N)``; ``rows=None`` accepts any row count."""
    if value is None:
        if allow_none:
            return None
        raise ShapeError(f"{name} is missing")
    a = np.asarray(value, dtype=float)
    if a.ndim == 1 and rows in (None, 1) and a.shape[0] == N:
        a = a[None, :]
    if a.size == 0 and rows in (None, 0):
        return np.zeros((0, N))
    want = f"({'k' if rows is None else rows}, {N})"
    if a.ndim != 2 or a.shape[1] != N or (rows is not None and a.shape[0] != rows):
        hint = ""
        if a.ndim == 2 and a.shape[0] == N:
            hint = " (trajectories are state-major: rows are coordinates, columns are samples; transpose it)"
        raise ShapeError(f"{name} has shape {a.shape}: expected {want} with N = len(result.t){hint}")
    return a


def as_run(result, name: str = "result") -> Run:
    """Check a result object once and return the :class:`Run` the plots use.

    Parameters
    ----------
    result : object
        Anything with ``model``, ``t`` ``(N,)`` and ``q`` ``(n, N)``; read
        when present: ``dq`` ``(n, N)``, ``tau`` ``(m, N)``, ``error`` and
        ``derror`` ``(k, N)``, ``error_names``, ``events`` (objects with
        ``name`` and ``t``), ``status``, ``message``, ``label``,
        ``target_end`` ``(n,)``, ``success``.
    name : str
        How the argument is called in error messages.

    Raises
    ------
    ShapeError
        An array has the wrong shape or ``t`` is not increasing; the message
        names the field.
    """
    if isinstance(result, Run):
        return result
    model = getattr(result, "model", None)
    if model is None or not hasattr(model, "joint_positions"):
        raise ShapeError(f"{name}.model is missing or has no joint_positions(q)")
    t = np.asarray(getattr(result, "t", None), dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ShapeError(f"{name}.t has shape {t.shape}: expected (N,) with N >= 2 samples")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0) or t[-1] <= t[0]:
        raise ShapeError(f"{name}.t must be finite and non-decreasing with t[-1] > t[0]")
    N = t.size
    n = int(getattr(model, "n", np.asarray(result.q).shape[0]))
    q = _rows(getattr(result, "q", None), n, N, f"{name}.q")
    dq = _rows(getattr(result, "dq", None), n, N, f"{name}.dq", allow_none=True)
    tau = _rows(getattr(result, "tau", None), None, N, f"{name}.tau", allow_none=True)
    names = Run.coord_names(model, n)
    tau_names = tuple(getattr(result, "tau_names", ()) or ())
    if tau is not None and len(tau_names) != tau.shape[0]:
        tau_names = names[n - tau.shape[0]:] if tau.shape[0] <= n else tuple(f"u{i + 1}" for i in range(tau.shape[0]))
    err = getattr(result, "error", None)
    error = np.zeros((0, N)) if err is None else _rows(err, None, N, f"{name}.error")
    k = error.shape[0]
    derror = _rows(getattr(result, "derror", None), k, N, f"{name}.derror", allow_none=True)
    error_names = tuple(str(s) for s in (getattr(result, "error_names", None) or ()))
    if len(error_names) != k:
        error_names = tuple(f"e{i + 1}" for i in range(k))
    events = []
    for i, ev in enumerate(getattr(result, "events", None) or ()):
        te = float(getattr(ev, "t", np.nan))
        if np.isfinite(te):
            events.append(Event(str(getattr(ev, "name", f"event {i}")), te))
    status = str(getattr(result, "status", "") or "")
    success = getattr(result, "success", None)
    success = (status in GOOD_STATUSES) if success is None else bool(success)
    target = getattr(result, "target_end", None)
    if target is not None:
        target = np.asarray(target, dtype=float).reshape(-1)
        if target.shape != (n,):
            raise ShapeError(f"{name}.target_end has shape {target.shape}: expected ({n},) = (model.n,)")
    return Run(model=model, t=t, q=q, dq=dq, tau=tau, tau_names=tau_names, error=error, derror=derror,
               error_names=error_names, events=tuple(events), status=status,
               message=str(getattr(result, "message", "") or ""), label=str(getattr(result, "label", "") or ""),
               target_end=target, success=success)
