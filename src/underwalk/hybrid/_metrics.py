"""Compiled step metrics, one implementation for a single run and for the batch.

:meth:`underwalk.sim.result.StepResult.metrics` calls these from Python; the
batch entry point of the compiled phase (``simulate_batch`` of
``_integrator_template.py``) calls them from compiled code, so a run's metrics
are the same floating-point numbers either way (tests/test_batch.py).
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["effort_of", "clearance_of"]


@njit(cache=True, error_model="numpy")
def effort_of(T, U, npts):
    """Integral of the summed squared torques [N^2 m^2 s], trapezoidal rule on the first ``npts`` points.

    ``U`` is (m, N), torques of the actuated joints. Sums run in index order.
    """
    m = U.shape[0]
    if npts < 2 or m == 0:
        return 0.0
    s = 0.0
    prev = 0.0
    for r in range(m):
        prev += U[r, 0] * U[r, 0]
    for j in range(1, npts):
        cur = 0.0
        for r in range(m):
            cur += U[r, j] * U[r, j]
        s += (T[j] - T[j - 1]) * (cur + prev) / 2.0
        prev = cur
    return s


@njit(cache=True, error_model="numpy")
def clearance_of(FX, FY, npts, d):
    """Lowest swing-foot height in mid-swing and its index (``inf``, -1 if the foot never is in mid-swing).

    Mid-swing: at least ``d`` ahead of where the foot started and not yet in the
    strike window (``x < d``); the first index of the minimum.
    """
    best = math.inf
    jbest = -1
    x0 = FX[0]
    for j in range(npts):
        if FX[j] >= x0 + d and FX[j] < d and FY[j] < best:
            best = FY[j]
            jbest = j
    return best, jbest
