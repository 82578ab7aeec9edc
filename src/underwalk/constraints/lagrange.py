"""Lagrange interpolating polynomials: thesis (4.10), (4.28)-(4.32).

The thesis writes each constraint in Lagrange form,
``Phi(q1) = sum_i y_i prod_{j != i} (q1 - x_j) / (x_i - x_j)``.
:class:`Lagrange` builds exactly that polynomial, but in the shifted and
scaled variable ``s = (q1 - mid) / half_width`` of the node range, so that
the monomial coefficients stay well conditioned; derivatives are exact.
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import polynomial as P

from ._base import _domain, _fmt_poly, _MonomialForm, _points

__all__ = ["Lagrange"]


class Lagrange(_MonomialForm):
    """The polynomial of degree ``m - 1`` through ``m`` points ``(q1_i, value_i)``.

    Parameters
    ----------
    points : array_like, shape (m, 2)
        ``(q1 [rad], value [rad])`` pairs, ``m >= 1``; the ``q1`` nodes must be
        finite and strictly increasing (no duplicates).
    domain : tuple of float, optional
        Default: the node range ``(q1_0, q1_{m-1})`` (thesis 4.2.2: from the
        initial to the final ``q1`` of the step). With a single point the
        default is ``(-inf, inf)``.
    label : str, keyword-only

    Notes
    -----
    High-degree interpolation through equispaced nodes oscillates (Runge);
    the thesis uses at most 4 points. The basis stays well conditioned up to
    about 15 nodes on ``[-1, 1]``.

    Examples
    --------
    Thesis (4.11)::

        >>> phi2 = Lagrange([(-0.2, 3.5), (0.2, 2.7)])
        >>> float(phi2(0.0))
        3.1
    """

    def __init__(self, points, domain=None, *, label: str = ""):
        x, y = _points(points, "Lagrange", 1)
        self.nodes, self.values = x, y
        if x.size == 1:
            center, half = 0.0, 1.0
            c = np.array([y[0]])
            dom = _domain(domain) if domain is not None else (-np.inf, np.inf)
        else:
            center, half = 0.5 * (x[0] + x[-1]), 0.5 * (x[-1] - x[0])
            s = (x - center) / half
            c = np.zeros(x.size)
            for i in range(x.size):
                others = np.delete(s, i)
                basis = P.polyfromroots(others) / np.prod(s[i] - others)
                c += y[i] * basis
            dom = _domain(domain) if domain is not None else (float(x[0]), float(x[-1]))
        self._setup(c, center, half, dom, label)

    @property
    def points(self) -> np.ndarray:
        """The interpolation points, shape (m, 2)."""
        return np.column_stack([self.nodes, self.values])

    def _describe(self) -> str:
        pts = ", ".join(f"({a:.6g}, {b:.6g})" for a, b in zip(self.nodes, self.values))
        return (f"Lagrange polynomial of degree {self.nodes.size - 1} through {pts}: "
                f"Phi(q1) = {_fmt_poly(self.coef)}")
