"""Compiled evaluation of packed constraints (:meth:`ConstraintSet.packed`).

Called from compiled controllers and integrators, without Python in between.
"""

from __future__ import annotations

from numba import njit

__all__ = ["eval_packed"]


@njit(cache=True, error_model="numpy", inline="always")
def eval_packed(breaks, nbreaks, coefs, q1, phi, dphi, ddphi):
    """Fill ``Phi``, ``Phi'``, ``Phi''`` of all packed constraints at one phase ``q1``.

    Parameters
    ----------
    breaks : ndarray, shape (k, B), float64
    nbreaks : ndarray, shape (k,), int64
    coefs : ndarray, shape (k, P, order), float64
        As returned by :meth:`underwalk.constraints.ConstraintSet.packed`.
    q1 : float
        Phase [rad].
    phi, dphi, ddphi : ndarray, shape (k,), float64
        Outputs [rad, rad/rad, 1/rad], overwritten.

    Notes
    -----
    The piece is found by binary search: the last ``j`` with
    ``breaks[i, j] <= q1`` among the ``nbreaks[i] - 1`` pieces, the first
    piece below the first break (extrapolation at both ends). The polynomial
    and its two derivatives come from one Horner pass.
    """
    k = nbreaks.shape[0]
    order = coefs.shape[2]
    for i in range(k):
        lo = 0
        hi = nbreaks[i] - 2
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if breaks[i, mid] <= q1:
                lo = mid
            else:
                hi = mid - 1
        t = q1 - breaks[i, lo]
        p = coefs[i, lo, order - 1]
        d = 0.0
        dd = 0.0
        for j in range(order - 2, -1, -1):
            dd = dd * t + d
            d = d * t + p
            p = p * t + coefs[i, lo, j]
        phi[i] = p
        dphi[i] = d
        ddphi[i] = 2.0 * dd
