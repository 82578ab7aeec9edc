"""Bezier constraint functions in the normalized phase ``s = (q1 - q1_start) / (q1_end - q1_start)``.

Not in the thesis; the usual choice of the virtual-constraint literature
(Westervelt, Grizzle et al., "Feedback Control of Dynamic Bipedal Robot
Locomotion", CRC Press 2007): ``Phi(s) = sum_k alpha_k C(M, k) s^k (1-s)^(M-k)``,
``Phi(0) = alpha_0``, ``Phi(1) = alpha_M``, ``Phi'(0)`` proportional to
``alpha_1 - alpha_0``. It is a polynomial of degree ``M`` in ``q1``.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError, ShapeError
from ._base import _finite_number, _fmt_poly, _MonomialForm

__all__ = ["Bezier"]


def _casteljau(alpha: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Bernstein sum ``sum_k alpha_k b_{k,M}(s)`` by de Casteljau, vectorized over ``s``."""
    b = [np.full_like(s, a) for a in alpha]
    t = 1.0 - s
    for r in range(1, len(alpha)):
        b = [t * b[k] + s * b[k + 1] for k in range(len(alpha) - r)]
    return b[0]


class Bezier(_MonomialForm):
    """Bezier polynomial of degree ``M`` over ``q1`` in ``[q1_start, q1_end]``.

    Parameters
    ----------
    control_values : array_like, shape (M+1,)
        The Bezier coefficients ``alpha_0 .. alpha_M`` [rad], ``M >= 0``.
        ``Phi(q1_start) = alpha_0``, ``Phi(q1_end) = alpha_M``.
    q1_start, q1_end : float
        Phase at ``s = 0`` and ``s = 1`` [rad], distinct. ``q1_end < q1_start``
        is allowed (a phase that decreases).
    label : str, keyword-only

    Attributes
    ----------
    domain : tuple of float
        ``(min, max)`` of ``q1_start, q1_end``.

    Notes
    -----
    Evaluation uses de Casteljau's algorithm on ``alpha`` and on its forward
    differences (``dPhi/ds = M sum Delta alpha_k b_{k,M-1}``); the ppoly form
    is the equivalent monomial in ``q1``.
    """

    def __init__(self, control_values, q1_start: float, q1_end: float, *, label: str = ""):
        try:
            a = np.asarray(control_values, dtype=np.float64)
        except (TypeError, ValueError):
            raise ShapeError(f"control_values = {control_values!r}: must be a 1-D array of numbers") from None
        if a.ndim != 1 or a.size == 0:
            raise ShapeError(f"control_values must have shape (M+1,) with M >= 0, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            i = int(np.flatnonzero(~np.isfinite(a))[0])
            raise ParameterError(f"control_values[{i}] = {float(a[i])!r}: must be finite")
        q0 = _finite_number(q1_start, "q1_start")
        q1 = _finite_number(q1_end, "q1_end")
        if q0 == q1:
            raise ParameterError(f"q1_start = q1_end = {q0!r}: the phase interval is empty")
        a = a.copy()
        a.flags.writeable = False
        self.control_values = a
        self.q1_start, self.q1_end = q0, q1
        M = a.size - 1
        # monomial coefficients in s: c_j = C(M, j) sum_i (-1)^(j-i) C(j, i) alpha_i
        c = np.array([math.comb(M, j) * sum((-1) ** (j - i) * math.comb(j, i) * a[i] for i in range(j + 1))
                      for j in range(M + 1)])
        self._setup(c, q0, q1 - q0, (min(q0, q1), max(q0, q1)), label)
        d1 = M * np.diff(a) if M >= 1 else np.zeros(1)
        d2 = (M - 1) * np.diff(d1) if M >= 2 else np.zeros(1)
        self._alphas = (a, d1, d2)

    def _eval(self, x, nu):
        s = (x - self._center) / self._scale
        return _casteljau(self._alphas[nu], s) / self._scale ** nu

    def _describe(self) -> str:
        al = ", ".join(f"{v:.6g}" for v in self.control_values)
        return (f"Bezier of degree {self.control_values.size - 1}, alpha = [{al}], "
                f"s = (q1 - {self.q1_start:.6g}) / ({self.q1_end - self.q1_start:.6g}): "
                f"Phi(q1) = {_fmt_poly(self.coef)}")
