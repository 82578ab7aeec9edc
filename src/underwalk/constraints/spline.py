"""Cubic-spline constraint functions (``scipy.interpolate.CubicSpline``).

Not in the thesis; a piecewise-cubic alternative to the Lagrange polynomials
of 4.2.2-4.2.3 that passes through many points without Runge oscillation.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ._base import ConstraintFunction, _points

__all__ = ["Spline"]


class Spline(ConstraintFunction):
    """Cubic spline through ``(q1_i, value_i)``, twice continuously differentiable in ``q1``.

    Parameters
    ----------
    points : array_like, shape (m, 2)
        ``(q1 [rad], value [rad])`` pairs, ``m >= 2``, ``q1`` strictly increasing.
    bc_type : str or tuple
        Passed to :class:`scipy.interpolate.CubicSpline`: ``"not-a-knot"``
        (default), ``"natural"`` (zero second derivative at both ends),
        ``"clamped"`` (zero first derivative at both ends), ``"periodic"``, or
        ``((order, value), (order, value))`` for given end derivatives, e.g.
        ``((1, -2.0), (1, -2.0))`` for ``Phi' = -2`` at both ends.
    label : str, keyword-only

    Attributes
    ----------
    domain : tuple of float
        The node range ``(q1_0, q1_{m-1})``.

    Notes
    -----
    Outside the nodes the first / last cubic extrapolates, exactly as the
    ppoly form (:meth:`to_ppoly`) does.
    """

    def __init__(self, points, bc_type="not-a-knot", *, label: str = ""):
        from scipy.interpolate import CubicSpline

        x, y = _points(points, "Spline", 2)
        try:
            self._cs = CubicSpline(x, y, bc_type=bc_type, extrapolate=True)
        except ValueError as exc:
            raise ParameterError(f"Spline bc_type = {bc_type!r}: {exc}") from None
        self.nodes, self.values = x, y
        self.bc_type = bc_type
        self.domain = (float(x[0]), float(x[-1]))
        self.label = str(label)

    def _eval(self, x, nu):
        return np.asarray(self._cs(x, nu), dtype=np.float64)

    def to_ppoly(self):
        breaks = np.array(self._cs.x, dtype=np.float64)
        coefs = np.ascontiguousarray(self._cs.c[::-1].T, dtype=np.float64)
        return breaks, coefs

    def _describe(self) -> str:
        return (f"cubic spline ({self.bc_type}) through {self.nodes.size} points, "
                f"values {self.values[0]:.6g} .. {self.values[-1]:.6g}")
