"""The constraint-function contract and the helpers the families share.

A constraint function ``Phi(q1)`` maps the phase variable ``q1`` [rad] to a
desired actuated angle [rad] (thesis section 4.1.1: ``q_i = Phi_i(q1)``).
Every family implements :class:`ConstraintFunction`: exact value, first and
second derivative, vectorized over arrays of ``q1``, and an exact
piecewise-polynomial form (:meth:`ConstraintFunction.to_ppoly`) that compiled
code evaluates.
"""

from __future__ import annotations

import abc
import math

import numpy as np
from numpy.polynomial import polynomial as P

from .._validate import finite_float
from ..errors import ParameterError, ShapeError

__all__ = ["ConstraintFunction"]


# --------------------------------------------------------------------------- validation


def _as_q1(q1) -> tuple[np.ndarray, bool]:
    """``q1`` as a float array and whether it was a scalar; rejects non-finite values."""
    try:
        x = np.asarray(q1, dtype=np.float64)
    except (TypeError, ValueError):
        raise ShapeError(f"q1 = {q1!r}: must be a number or an array of numbers [rad]") from None
    if not np.all(np.isfinite(x)):
        bad = np.flatnonzero(~np.isfinite(x.ravel()))[0]
        where = "" if x.ndim == 0 else f"[{bad}]"
        raise ShapeError(f"q1{where} = {float(x.ravel()[bad])!r}: must be finite")
    return x, x.ndim == 0


def _out(v: np.ndarray, scalar: bool):
    return np.float64(v[()]) if scalar else v


_finite_number = finite_float


def _domain(domain, what: str = "domain", allow_infinite: bool = True) -> tuple[float, float]:
    """A validated ``(lo, hi)`` with ``lo < hi`` [rad]."""
    try:
        lo, hi = (float(d) for d in domain)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} = {domain!r}: must be a pair (q1_lo, q1_hi) of numbers [rad]") from None
    for name, v in (("lo", lo), ("hi", hi)):
        if math.isnan(v) or (not allow_infinite and math.isinf(v)):
            raise ParameterError(f"{what} = {domain!r}: q1_{name} = {v!r} must be finite")
    if not lo < hi:
        raise ParameterError(f"{what} = ({lo!r}, {hi!r}): needs q1_lo < q1_hi")
    return lo, hi


def _points(points, what: str, min_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Validated ``(q1 nodes, values)`` from ``points`` of shape (m, 2), nodes strictly increasing."""
    try:
        a = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise ShapeError(f"{what} points = {points!r}: must be a sequence of (q1, value) pairs") from None
    if a.ndim != 2 or a.shape[1] != 2:
        raise ShapeError(f"{what} points must have shape (m, 2) as (q1, value) pairs, got shape {a.shape}")
    if a.shape[0] < min_points:
        raise ShapeError(f"{what} needs at least {min_points} points, got {a.shape[0]}")
    a = a.tolist()
    for i in range(len(a)):
        for j, name in ((0, "q1"), (1, "value")):
            if not math.isfinite(a[i][j]):
                raise ParameterError(f"{what} points[{i}] = ({a[i][0]!r}, {a[i][1]!r}): {name} must be finite")
    for i in range(1, len(a)):
        if not a[i][0] > a[i - 1][0]:
            kind = "duplicate" if a[i][0] == a[i - 1][0] else "unsorted"
            raise ParameterError(
                f"{what} points[{i}] has q1 = {a[i][0]!r} after points[{i - 1}] q1 = {a[i - 1][0]!r} "
                f"({kind} node): the q1 nodes must be strictly increasing"
            )
    x, y = np.array([p[0] for p in a]), np.array([p[1] for p in a])
    x.flags.writeable = False
    y.flags.writeable = False
    return x, y


def _ppoly_breaks(domain: tuple[float, float]) -> np.ndarray:
    """Finite breaks ``[b0, b1]`` for a one-piece ppoly of a function meant for ``domain``.

    Infinite ends are replaced by a finite point: the one piece extrapolates
    anyway, so only the expansion point ``b0`` matters.
    """
    lo, hi = domain
    if math.isinf(lo) and math.isinf(hi):
        lo, hi = 0.0, 1.0
    elif math.isinf(lo):
        lo = hi - 1.0
    elif math.isinf(hi):
        hi = lo + 1.0
    return np.array([lo, hi])


def _fmt_poly(coef_ascending: np.ndarray, var: str = "q1", digits: int = 5) -> str:
    """``c_n var^n + ... + c_0``, highest power first, as the thesis prints (4.24)."""
    terms = []
    for j in range(len(coef_ascending) - 1, -1, -1):
        c = float(coef_ascending[j])
        if c == 0.0 and len(coef_ascending) > 1:
            continue
        mag = f"{abs(c):.{digits}g}"
        pw = "" if j == 0 else (f" {var}" if j == 1 else f" {var}^{j}")
        sign = "-" if c < 0 else "+"
        terms.append((sign, mag + pw))
    if not terms:
        return "0"
    first = ("-" if terms[0][0] == "-" else "") + terms[0][1]
    return " ".join([first] + [f"{s} {t}" for s, t in terms[1:]])


# --------------------------------------------------------------------------- contract


class ConstraintFunction(abc.ABC):
    """A constraint function ``Phi(q1)`` [rad -> rad] with exact derivatives.

    The contract every family implements (thesis section 4.1.1:
    ``q_i = Phi_i(q1)``, ``dq_i = Phi_i' dq1``,
    ``ddq_i = Phi_i'' dq1^2 + Phi_i' ddq1``).

    Attributes
    ----------
    domain : tuple of float
        ``(q1_lo, q1_hi)`` [rad], the range of ``q1`` the function is meant
        for. Evaluation outside it is allowed (it extrapolates) but
        :func:`underwalk.constraints.checks.check` reports it.
    label : str
        Free text shown by :meth:`describe` (e.g. ``"Phi2, thesis (4.24)"``).

    Notes
    -----
    All evaluation methods accept a scalar or an array of any shape and
    return the same shape (a scalar input gives a ``numpy.float64``).
    Non-finite ``q1`` raises :class:`~underwalk.errors.ShapeError`.
    """

    domain: tuple[float, float]
    label: str = ""

    @abc.abstractmethod
    def _eval(self, x: np.ndarray, nu: int) -> np.ndarray:
        """The ``nu``-th derivative (0, 1, 2) at the validated float array ``x``."""

    @abc.abstractmethod
    def to_ppoly(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact piecewise-polynomial form ``(breaks (k+1,), coefs (k, order))``.

        On piece ``i``, for ``breaks[i] <= q1 < breaks[i+1]``,
        ``Phi(q1) = sum_j coefs[i, j] * (q1 - breaks[i])**j`` (ascending
        powers). Outside the breaks the first / last piece extrapolates.
        """

    @abc.abstractmethod
    def _describe(self) -> str:
        """One line: the family and its data."""

    def __call__(self, q1):
        """``Phi(q1)`` [rad]; same shape as ``q1``."""
        x, s = _as_q1(q1)
        return _out(self._eval(x, 0), s)

    def d1(self, q1):
        """``dPhi/dq1`` [rad/rad]; same shape as ``q1``."""
        x, s = _as_q1(q1)
        return _out(self._eval(x, 1), s)

    def d2(self, q1):
        """``d^2 Phi/dq1^2`` [1/rad]; same shape as ``q1``."""
        x, s = _as_q1(q1)
        return _out(self._eval(x, 2), s)

    def eval3(self, q1):
        """``(Phi, Phi', Phi'')`` at ``q1``, each the shape of ``q1``."""
        x, s = _as_q1(q1)
        return tuple(_out(self._eval(x, nu), s) for nu in (0, 1, 2))

    def describe(self) -> str:
        """Readable one-line description: label, family, data, domain [rad]."""
        lo, hi = self.domain
        head = f"{self.label}: " if self.label else ""
        return f"{head}{self._describe()}; domain q1 in [{lo:.6g}, {hi:.6g}] rad"

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.describe()}>"


class _MonomialForm(ConstraintFunction):
    """Shared machinery of the one-piece families: a polynomial in ``s = (q1 - center) / scale``.

    ``_c`` holds ascending coefficients in ``s``; the shift and scale keep the
    monomial basis well conditioned on the domain (``|s| <= 1``).
    """

    _c: np.ndarray
    _center: float
    _scale: float

    def _setup(self, c_s, center: float, scale: float, domain, label: str) -> None:
        c = np.atleast_1d(np.asarray(c_s, dtype=np.float64)).copy()
        c.flags.writeable = False
        self._c = c
        self._center = float(center)
        self._scale = float(scale)
        # derivative coefficients with respect to q1 (still in powers of s)
        d1 = P.polyder(c) / self._scale if c.size > 1 else np.zeros(1)
        d2 = P.polyder(d1) / self._scale if d1.size > 1 else np.zeros(1)
        self._dc = (c, d1, d2)
        self.domain = domain
        self.label = str(label)

    def _eval(self, x, nu):
        s = (x - self._center) / self._scale
        return P.polyval(s, self._dc[nu])

    @property
    def degree(self) -> int:
        """Degree of the polynomial (trailing zero coefficients included)."""
        return self._c.size - 1

    def to_ppoly(self):
        breaks = _ppoly_breaks(self.domain)
        return breaks, self._taylor(breaks[0])[None, :]

    def _taylor(self, x0: float) -> np.ndarray:
        """Ascending coefficients of the same polynomial in powers of ``(q1 - x0)``."""
        s0 = (x0 - self._center) / self._scale
        out = np.empty(self._c.size)
        c = self._c
        fact = 1.0
        for j in range(self._c.size):
            out[j] = P.polyval(s0, c) / (fact * self._scale ** j)
            c = P.polyder(c) if c.size > 1 else np.zeros(1)
            fact *= j + 1
        return out

    @property
    def coef(self) -> np.ndarray:
        """Ascending coefficients in powers of ``q1`` itself (as the thesis prints them).

        For a fit or an interpolant on a wide or offset domain this monomial
        form can be ill-conditioned; evaluation never uses it.
        """
        return self._taylor(0.0)
