"""Bifurcation diagram: follow a gait's attractor while a parameter changes.

For each parameter value ``p`` (e.g. the slope of the compass gait) the step
map ``make_step(p)`` is iterated ``transient`` steps from the previous value's
last state (natural continuation; from ``x0`` at the first value or after a
failure), then ``record`` steps are recorded: an observable of each post-impact
state (default the stance angle ``x[0]``) and, when the step map reports it,
the step period. The recorded values show the attractor: one point per
parameter for a period-one gait, two after a period doubling, a cloud in chaos
(Goswami, Thuilot, Espiau, IJRR 17(12), 1998, figs. 8-10, for the compass gait
against the slope).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ParameterError
from .poincare import StepMap, _state, call_step

__all__ = ["Bifurcation", "bifurcation", "detect_period", "MAX_BIFURCATION_STEPS"]

#: Largest total number of steps (parameters x (transient + record)) :func:`bifurcation` accepts.
MAX_BIFURCATION_STEPS = 500_000


def detect_period(values: np.ndarray, max_period: int = 8, tol: float = 1e-6) -> int:
    """Smallest ``k <= max_period`` with ``|v[i+k] - v[i]| <= tol`` over the record; 0 if none.

    Needs at least ``2 k`` recorded values to call a period ``k``; a
    record containing NaN (a failed walk) has period 0.
    """
    v = np.asarray(values, dtype=float)
    if v.size < 2 or not np.all(np.isfinite(v)):
        return 0
    for k in range(1, max_period + 1):
        if v.size < 2 * k:
            break
        if float(np.max(np.abs(v[k:] - v[:-k]))) <= tol:
            return k
    return 0


@dataclass(frozen=True, eq=False)
class Bifurcation:
    """Result of :func:`bifurcation`.

    Attributes
    ----------
    params : ndarray (P,)
        Parameter values, in the order swept.
    values : ndarray (P, N)
        Observable of the ``N`` recorded post-impact states (NaN where the walk failed).
    durations : ndarray (P, N)
        Step periods [s] the step map reported (NaN if not reported or failed).
    status : tuple of str
        ``"ok"`` or the status that ended the walk at each parameter.
    period : ndarray of int (P,)
        Detected period of the attractor (:func:`detect_period`; 0 = none up to ``max_period``:
        chaos, a slow transient, or a failure).
    param_name, observable_name : str
    """

    params: np.ndarray
    values: np.ndarray
    durations: np.ndarray
    status: tuple[str, ...]
    period: np.ndarray
    param_name: str
    observable_name: str
    transient: int
    record: int

    def first_doubling(self) -> float | None:
        """First parameter (in sweep order) whose attractor has period 2 after period 1 (None if none)."""
        seen1 = False
        for p, k in zip(self.params, self.period):
            if k == 1:
                seen1 = True
            elif seen1 and k == 2:
                return float(p)
        return None

    def as_dict(self) -> dict[str, Any]:
        def clean(a):
            return [[None if not math.isfinite(v) else float(v) for v in row] for row in a]
        return {
            "param": self.param_name, "observable": self.observable_name,
            "params": self.params.tolist(), "values": clean(self.values), "durations": clean(self.durations),
            "status": list(self.status), "period": self.period.tolist(),
            "transient": self.transient, "record": self.record, "first_doubling": self.first_doubling(),
        }

    def plot(self, ax=None):
        """Recorded observable (and step period, if reported) against the parameter; returns the figure."""
        from matplotlib.figure import Figure

        has_t = bool(np.isfinite(self.durations).any())
        if ax is None:
            fig = Figure(figsize=(6.4, 6.0 if has_t else 3.6))
            axes = fig.subplots(2 if has_t else 1, 1, sharex=True, squeeze=False)[:, 0]
        else:
            fig, axes = ax.figure, [ax]
        P = np.repeat(self.params[:, None], self.values.shape[1], axis=1)
        axes[0].plot(P.ravel(), self.values.ravel(), ".", ms=2.5, color="k")
        axes[0].set_ylabel(self.observable_name)
        if has_t and len(axes) > 1:
            axes[1].plot(P.ravel(), self.durations.ravel(), ".", ms=2.5, color="C0")
            axes[1].set_ylabel("step period [s]")
        axes[-1].set_xlabel(self.param_name)
        p2 = self.first_doubling()
        title = f"attractor after {self.transient} steps ({self.record} recorded)"
        if p2 is not None:
            title += f"; period 2 from {self.param_name} = {p2:.4g}"
            for a in axes:
                a.axvline(p2, color="C3", lw=0.8, ls="--")
        axes[0].set_title(title, fontsize=9)
        return fig


def bifurcation(make_step: Callable[[float], StepMap], params, x0, *, transient: int = 100, record: int = 16,
                observe: Callable[[np.ndarray], float] | None = None, continuation: bool = True,
                max_period: int = 8, period_tol: float = 1e-6, param_name: str = "parameter",
                observable_name: str = "x[0] after impact") -> Bifurcation:
    """Sweep a parameter and record the attractor of the step map.

    Parameters
    ----------
    make_step : callable ``p -> StepMap``
        The step map at parameter value ``p``.
    params : array_like (P,)
        Parameter values, swept in the given order (continuation follows it).
    x0 : array_like (2n,)
        Start state (first value, and after a failed walk).
    transient, record : int
        Steps discarded (M >= 0), then recorded (N >= 1).
    observe : callable ``x -> float``, optional
        Observable of a post-impact state; default ``x[0]``.
    continuation : bool
        Start each value from the previous value's last state when that walk succeeded.
    max_period, period_tol :
        See :func:`detect_period` (``period_tol`` in units of the observable).

    Returns
    -------
    Bifurcation
    """
    try:
        p = np.array(params, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"params = {params!r}: must be an array of numbers") from None
    if p.size == 0 or not np.all(np.isfinite(p)):
        raise ParameterError(f"params = {params!r}: need at least one finite value")
    for nm, v, lo in (("transient", transient, 0), ("record", record, 1), ("max_period", max_period, 1)):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise ParameterError(f"{nm} = {v!r}: must be an int >= {lo}")
    if p.size * (transient + record) > MAX_BIFURCATION_STEPS:
        raise ParameterError(f"{p.size} values x {transient + record} steps exceeds {MAX_BIFURCATION_STEPS} steps")
    start = _state(x0, "x0")
    obs = observe or (lambda x: float(x[0]))
    values = np.full((p.size, record), np.nan)
    durations = np.full((p.size, record), np.nan)
    status: list[str] = []
    period = np.zeros(p.size, dtype=int)
    last = start
    for a, pv in enumerate(p):
        step = make_step(float(pv))
        x = last if continuation else start
        st = "ok"
        for _ in range(transient):
            x, st, _ = call_step(step, x)
            if st != "ok":
                break
        if st == "ok":
            for r in range(record):
                x, st, met = call_step(step, x)
                if st != "ok":
                    break
                values[a, r] = obs(x)
                if "period" in met:
                    durations[a, r] = float(met["period"])
        status.append(st)
        period[a] = detect_period(values[a], max_period, period_tol) if st == "ok" else 0
        last = x if (st == "ok" and continuation) else start
    return Bifurcation(p, values, durations, tuple(status), period, param_name, observable_name, transient, record)
