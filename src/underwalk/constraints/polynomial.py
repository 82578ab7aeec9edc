"""Polynomial constraint functions, their least-squares fit, and constants.

* :class:`Polynomial`: given coefficients, as the regression approach of the
  thesis prints them (section 4.2.1, eq. 4.24-4.26).
* :func:`fit_polynomial`: the regression itself, so that the coefficients can
  be regenerated from any sampled trajectory ``(q1, q_i)``.
* :class:`Constant`: ``Phi = c``, e.g. the locked knees ``q3 = q4 = 0`` of the
  acrobot-like test (section 4.1.1).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError, ShapeError
from ._base import _domain, _finite_number, _fmt_poly, _MonomialForm

__all__ = ["Polynomial", "fit_polynomial", "Constant"]


class Polynomial(_MonomialForm):
    """``Phi(q1) = sum_j c_j s**j`` with ``s = (q1 - center) / scale``.

    Parameters
    ----------
    coefs : array_like, shape (d+1,)
        Coefficients [rad per unit s^j]. With the defaults ``center = 0``,
        ``scale = 1`` they are the coefficients of ``q1`` itself, e.g. the
        printed (4.24).
    domain : tuple of float
        ``(q1_lo, q1_hi)`` [rad], the range the polynomial is meant for
        (thesis 4.2.1: ``q1`` in [-0.15, 0.35]).
    order : {"ascending", "descending"}
        ``"ascending"``: ``coefs[j]`` multiplies ``s**j``. ``"descending"``:
        highest power first, as MATLAB's ``polyfit`` and the thesis print
        them.
    center, scale : float, keyword-only
        Shift and scale of the variable [rad]; ``scale`` must be nonzero.
        :func:`fit_polynomial` uses the centre and half-width of the domain
        to keep the basis well conditioned.
    label : str, keyword-only
        Shown by :meth:`describe`.

    Examples
    --------
    >>> phi = Polynomial([2.9859, -2.2207], (-0.15, 0.35))
    >>> float(phi(0.0))
    2.9859
    """

    def __init__(self, coefs, domain, order: str = "ascending", *, center: float = 0.0,
                 scale: float = 1.0, label: str = ""):
        if order not in ("ascending", "descending"):
            raise ParameterError(f"order = {order!r}: choose 'ascending' or 'descending'")
        try:
            c = np.asarray(coefs, dtype=np.float64)
        except (TypeError, ValueError):
            raise ShapeError(f"coefs = {coefs!r}: must be a 1-D array of numbers") from None
        if c.ndim != 1 or c.size == 0:
            raise ShapeError(f"coefs must have shape (d+1,) with d >= 0, got shape {c.shape}")
        if not np.all(np.isfinite(c)):
            i = int(np.flatnonzero(~np.isfinite(c))[0])
            raise ParameterError(f"coefs[{i}] = {float(c[i])!r}: must be finite")
        if order == "descending":
            c = c[::-1]
        center = _finite_number(center, "center")
        scale = _finite_number(scale, "scale")
        if scale == 0.0:
            raise ParameterError("scale = 0.0: must be nonzero")
        self._setup(c, center, scale, _domain(domain), label)

    @property
    def coefs_scaled(self) -> tuple[np.ndarray, float, float]:
        """``(c, center, scale)``: ascending coefficients in ``s = (q1 - center) / scale``."""
        return self._c, self._center, self._scale

    def _describe(self) -> str:
        return f"polynomial of degree {self.degree}: Phi(q1) = {_fmt_poly(self.coef)}"


def fit_polynomial(q1_samples, values, degree: int, domain=None, *, label: str = "") -> Polynomial:
    """Least-squares polynomial fit ``Phi(q1) ~ values``: the regression of thesis 4.2.1.

    The thesis fitted (4.24)-(4.26) with MATLAB's tools to the trajectories
    of the Acrobot-embedding controller (section 4.1.2); this regenerates
    such coefficients from any sampled trajectory.

    Parameters
    ----------
    q1_samples : array_like, shape (N,)
        Phase samples [rad].
    values : array_like, shape (N,)
        The actuated angle at those samples [rad].
    degree : int
        Polynomial degree, ``0 <= degree < number of distinct samples``.
    domain : tuple of float, optional
        ``(q1_lo, q1_hi)`` of the result [rad]; default the sample range.
        The fit is done in ``s = (q1 - mid) / half_width`` of this domain
        (``numpy.polynomial.Polynomial.fit``), which keeps the normal
        equations well conditioned.
    label : str, keyword-only

    Returns
    -------
    Polynomial
        Its :attr:`~Polynomial.coef` gives the coefficients in powers of
        ``q1`` (ascending), to compare with printed ones.

    Raises
    ------
    ShapeError
        Samples not 1-D, of different lengths, or non-finite.
    ParameterError
        ``degree`` negative, not an integer, or too high for the samples.
    """
    try:
        x = np.asarray(q1_samples, dtype=np.float64)
        y = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ShapeError("q1_samples and values must be 1-D arrays of numbers") from None
    if x.ndim != 1 or y.ndim != 1:
        raise ShapeError(f"q1_samples and values must be 1-D, got shapes {x.shape} and {y.shape}")
    if x.shape != y.shape:
        raise ShapeError(f"q1_samples has shape {x.shape} but values has shape {y.shape}")
    for name, a in (("q1_samples", x), ("values", y)):
        if not np.all(np.isfinite(a)):
            i = int(np.flatnonzero(~np.isfinite(a))[0])
            raise ShapeError(f"{name}[{i}] = {float(a[i])!r}: must be finite")
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 0:
        raise ParameterError(f"degree = {degree!r}: must be an integer >= 0")
    n_distinct = np.unique(x).size
    if degree >= n_distinct:
        raise ParameterError(
            f"degree = {degree} is too high for {n_distinct} distinct q1 samples: "
            f"a least-squares fit needs degree <= {n_distinct - 1}"
        )
    if domain is None:
        if n_distinct < 2:
            raise ParameterError("a single distinct q1 sample gives no domain: pass domain=(q1_lo, q1_hi)")
        domain = (float(x.min()), float(x.max()))
    lo, hi = _domain(domain, allow_infinite=False)
    fit = np.polynomial.Polynomial.fit(x, y, int(degree), domain=[lo, hi], window=[-1.0, 1.0])
    c = np.zeros(degree + 1)
    c[: fit.coef.size] = fit.coef
    rms = float(np.sqrt(np.mean((fit(x) - y) ** 2)))
    text = label or "least-squares fit"
    text += f" (N = {x.size}, rms residual {rms:.3g} rad)"
    return Polynomial(c, (lo, hi), center=0.5 * (lo + hi), scale=0.5 * (hi - lo), label=text)


class Constant(_MonomialForm):
    """``Phi(q1) = value`` [rad], e.g. the locked knees of thesis 4.1.1 (``q3 = q4 = 0``).

    Parameters
    ----------
    value : float
        [rad].
    domain : tuple of float
        Default ``(-inf, inf)``: a constant does not restrict the domain of a
        :class:`~underwalk.constraints.ConstraintSet`.
    label : str, keyword-only
    """

    def __init__(self, value: float, domain=(-math.inf, math.inf), *, label: str = ""):
        v = _finite_number(value, "value")
        self.value = v
        self._setup([v], 0.0, 1.0, _domain(domain), label)

    def _describe(self) -> str:
        return f"constant: Phi(q1) = {self.value:.6g}"
