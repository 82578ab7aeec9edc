"""Basin of attraction of a gait: a grid of perturbations of its fixed point, walked for K steps.

For each grid point the fixed point's state is moved in two chosen state
coordinates (neither the one the section eliminates; that one is recovered
from ``g = 0`` so every start is a genuine post-impact state), then walked
with the step map for at most ``steps`` steps. Recorded: the steps walked
before a step failed (``steps`` if none failed) and whether the walk ended
within ``conv_tol`` of the fixed point. The walked fraction estimates the
basin's share of the box (Schwab & Wisse, "Basin of attraction of the simplest
walking model", ASME DETC 2001, compute it the same way on a grid).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ParameterError
from .poincare import FixedPoint, Section, StepMap, _state, call_step

__all__ = ["Basin", "basin", "walk_steps", "MAX_BASIN_POINTS"]

#: Largest grid (points) :func:`basin` accepts: every point costs up to ``steps`` steps.
MAX_BASIN_POINTS = 40_000


def walk_steps(step: StepMap, x, steps: int) -> tuple[np.ndarray, int, str]:
    """Walk at most ``steps`` steps from ``x``.

    Returns
    -------
    x_last : ndarray (2n,)
        The last post-impact state reached.
    walked : int
        Steps completed.
    status : str
        ``"ok"`` if all were walked, else the failing step's status.
    """
    x = np.asarray(x, dtype=float)
    for k in range(steps):
        xn, st, _ = call_step(step, x)
        if st != "ok":
            return x, k, st
        x = xn
    return x, steps, "ok"


@dataclass(frozen=True, eq=False)
class Basin:
    """Result of :func:`basin`.

    Attributes
    ----------
    coords : tuple of int
        The two perturbed state coordinates ``(i, j)``.
    offsets_i, offsets_j : ndarray (ni,), (nj,)
        Perturbations added to ``x*[i]`` and ``x*[j]`` (state units).
    steps_walked : ndarray of int, (nj, ni)
        Steps completed from each start (row = offset in ``j``).
    converged : ndarray of bool, (nj, ni)
        Walked all steps and ended within ``conv_tol`` (max norm) of the fixed point.
    final_status : ndarray of str, (nj, ni)
    steps : int
        Steps asked for (K).
    conv_tol : float
    center : ndarray (2n,)
        The fixed point.
    names : tuple of str
        Labels of the two coordinates for plots.
    """

    coords: tuple[int, int]
    offsets_i: np.ndarray
    offsets_j: np.ndarray
    steps_walked: np.ndarray
    converged: np.ndarray
    final_status: np.ndarray
    steps: int
    conv_tol: float
    center: np.ndarray
    names: tuple[str, str]

    @property
    def fraction_walked(self) -> float:
        """Share of the starts that walked all K steps."""
        return float(np.mean(self.steps_walked == self.steps))

    @property
    def fraction_converged(self) -> float:
        return float(np.mean(self.converged))

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready data."""
        return {
            "coords": list(self.coords), "names": list(self.names),
            "offsets_i": self.offsets_i.tolist(), "offsets_j": self.offsets_j.tolist(),
            "steps": self.steps, "conv_tol": self.conv_tol, "center": self.center.tolist(),
            "steps_walked": self.steps_walked.tolist(), "converged": self.converged.tolist(),
            "final_status": self.final_status.tolist(),
            "fraction_walked": self.fraction_walked, "fraction_converged": self.fraction_converged,
        }

    def plot(self, ax=None):
        """Image of the steps walked (colour) with the converged starts outlined; returns the figure."""
        from matplotlib.figure import Figure

        if ax is None:
            fig = Figure(figsize=(5.6, 4.4))
            ax = fig.add_subplot()
        else:
            fig = ax.figure
        xi = self.center[self.coords[0]] + self.offsets_i
        xj = self.center[self.coords[1]] + self.offsets_j
        im = ax.pcolormesh(xi, xj, self.steps_walked, shading="nearest", cmap="viridis", vmin=0, vmax=self.steps)
        fig.colorbar(im, ax=ax, label=f"steps walked (of {self.steps})")
        if self.converged.any() and self.converged.shape[0] > 1 and self.converged.shape[1] > 1:
            ax.contour(xi, xj, self.converged.astype(float), levels=[0.5], colors="w", linewidths=1.2)
        ax.plot(self.center[self.coords[0]], self.center[self.coords[1]], "r+", ms=12, mew=2, label="fixed point")
        ax.set_xlabel(self.names[0])
        ax.set_ylabel(self.names[1])
        ax.set_title(f"basin: {100 * self.fraction_walked:.0f}% walk {self.steps} steps, "
                     f"{100 * self.fraction_converged:.0f}% converge")
        ax.legend(loc="upper right", fontsize=8)
        return fig


def basin(step: StepMap, fixed_point: FixedPoint | np.ndarray, section: Section, coords: tuple[int, int],
          span: tuple[float, float], n: tuple[int, int] = (11, 11), *, steps: int = 20, conv_tol: float = 1e-3,
          names: tuple[str, str] | None = None) -> Basin:
    """Grid of perturbations of a fixed point, each walked ``steps`` steps.

    Parameters
    ----------
    step : StepMap
    fixed_point : FixedPoint or array_like (2n,)
        The gait (its post-impact state).
    section : Section
        Post-impact section; the coordinate its chart eliminates at the fixed
        point is recomputed from ``g = 0`` for each start.
    coords : (int, int)
        State indices to perturb (distinct, neither the eliminated one).
    span : (float, float)
        Half-widths of the box in each coordinate (state units), > 0.
    n : (int, int)
        Grid points per coordinate, each >= 1; ``n[0] n[1] <= MAX_BASIN_POINTS``.
    steps : int
        K, steps to walk (>= 1).
    conv_tol : float
        Max-norm distance to the fixed point counted as converged after K steps.
    names : (str, str), optional
        Axis labels; default ``x[i]``.

    Returns
    -------
    Basin
    """
    x0 = _state(fixed_point.x if isinstance(fixed_point, FixedPoint) else fixed_point, "fixed_point")
    try:
        i, j = (int(c) for c in coords)
    except (TypeError, ValueError):
        raise ParameterError(f"coords = {coords!r}: must be two state indices") from None
    chart = section.chart(x0)
    for c in (i, j):
        if not 0 <= c < x0.size:
            raise ParameterError(f"coords = {coords!r}: index {c} outside the state (0..{x0.size - 1})")
        if c == chart.eliminated:
            raise ParameterError(f"coords = {coords!r}: index {c} is the coordinate the section eliminates "
                                 "(it follows from g = 0); perturb two others")
    if i == j:
        raise ParameterError(f"coords = {coords!r}: the two coordinates must differ")
    try:
        si, sj = (float(s) for s in span)
        ni, nj = (int(k) for k in n)
    except (TypeError, ValueError):
        raise ParameterError(f"span = {span!r}, n = {n!r}: must be two numbers and two ints") from None
    if not (si > 0 and sj > 0 and math.isfinite(si) and math.isfinite(sj)):
        raise ParameterError(f"span = {span!r}: half-widths must be positive and finite")
    if ni < 1 or nj < 1 or ni * nj > MAX_BASIN_POINTS:
        raise ParameterError(f"n = {n!r}: need >= 1 point per coordinate and at most {MAX_BASIN_POINTS} in all")
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ParameterError(f"steps = {steps!r}: must be an int >= 1")
    if not (conv_tol > 0 and math.isfinite(conv_tol)):
        raise ParameterError(f"conv_tol = {conv_tol!r}: must be positive")
    oi = np.linspace(-si, si, ni) if ni > 1 else np.zeros(1)
    oj = np.linspace(-sj, sj, nj) if nj > 1 else np.zeros(1)
    walked = np.zeros((nj, ni), dtype=int)
    conv = np.zeros((nj, ni), dtype=bool)
    final = np.empty((nj, ni), dtype=object)
    for b, dj in enumerate(oj):
        for a, di in enumerate(oi):
            x = x0.copy()
            x[i] += di
            x[j] += dj
            x, st = chart.lift(chart.reduce(x), x0)
            if st != "ok":
                walked[b, a], final[b, a] = 0, st
                continue
            xl, k, st = walk_steps(step, x, steps)
            walked[b, a], final[b, a] = k, st
            conv[b, a] = st == "ok" and float(np.max(np.abs(xl - x0))) <= conv_tol
    labels = names or (f"x[{i}]", f"x[{j}]")
    return Basin((i, j), oi, oj, walked, conv, final.astype(str), steps, float(conv_tol), x0, tuple(labels))
