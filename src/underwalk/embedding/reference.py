r"""The pseudo-passive reference step of the generalized Acrobot (thesis 4.1.2, after (4.13)).

With ``w_ref = 0`` the linear part of (4.13) integrates in closed form::

    xi4_ref          = (xi3(T) - xi3(0)) / T        constant: the centre of mass moves
                                                    horizontally at constant speed
    xi3_ref(t)       = xi3(0) + xi4_ref t
    xi2_ref(t)       = xi2(0) + xi3(0) t + xi4_ref t^2 / 2
    dxi1_ref/dt      = xi2_ref(t) / d11bar(q2_ref(t))

What fixes what
---------------
* The initial and final postures (on the knee manifold) fix ``xi1(0), xi3(0)``
  and ``xi1(T), xi3(T)``.
* Given ``T``, ``xi4_ref`` follows, and ``xi3`` meets its end value by
  construction. One condition is left, ``xi1_ref(T) = xi1(final posture)``,
  and one free parameter, ``xi2(0)`` (the thesis: "the only remaining
  reference step parameter").
* ``T`` itself is a free choice in the thesis. Here one more condition picks
  it (exactly one of ``T``, ``dq1``, ``dq2``, ``xi2`` is given to
  :func:`pseudo_passive_reference`); the default is ``dq2(0) = -7.9128`` of
  (4.27), so that the reference starts from the thesis's printed hip (and,
  through the knee slopes, knee) velocities. For a trial ``T`` the initial
  velocities then follow from ``xi4_ref = dxi3/dq1 dq1 + dxi3/dq2 dq2`` (the
  unknown one of ``dq1``, ``dq2``) and ``xi2(0) = d11bar dq1 + d12bar dq2``.
* The shooting is a scalar root find (a scan for a sign change of
  ``xi1_ref(T) - xi1_end``, then Brent's method) on the trial parameter,
  ``T`` or ``xi2(0)``; nothing is tuned by hand.

The reference is integrated in ``(q1, q2)``: on the knee manifold
``(xi2, xi4) = N(q1, q2) (dq1, dq2)`` (:meth:`EmbeddingCoordinates.velocity_map`),
so ``(dq1, dq2) = N^-1 (xi2_ref(t), xi4_ref)``; ``xi3`` and ``xi1`` then
follow (4.13) automatically, and the recovered ``(q1, q2)`` needs no Newton
iteration. ``xi1`` is integrated alongside as a check. Past ``T`` the same
ODE continues for a margin (``extend``) so that a controlled step that
lands late still has a reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.polynomial import Chebyshev
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from ..errors import ParameterError
from .coordinates import EmbeddingCoordinates
from .knees import END_POSTURE, START_POSTURE, START_VELOCITY

__all__ = ["Reference", "pseudo_passive_reference"]


@dataclass
class Reference:
    """A pseudo-passive reference step (module docstring).

    Attributes
    ----------
    coords : EmbeddingCoordinates
    T : float
        Step time: the reference is at the final posture at ``t = T`` [s].
    xi0 : ndarray (4,)
        ``xi1 .. xi4`` at ``t = 0``.
    xi4 : float
        The constant ``xi4_ref`` [N m/s].
    q_start, q_end : ndarray (4,)
        Initial and final postures (on the knee manifold) [rad].
    dq_start : ndarray (4,)
        Initial velocities the reference requires [rad/s].
    t_valid : float
        The reference is integrated on ``[0, t_valid]`` (``t_valid >= T``) [s].
    fixed : dict
        The condition that fixed ``T`` (``{"dq2": -7.9128}`` by default).
    shooting : dict
        Root-finding record: trial variable, bracket, residual, evaluations.
    """

    coords: EmbeddingCoordinates
    T: float
    xi0: np.ndarray
    xi4: float
    q_start: np.ndarray
    q_end: np.ndarray
    dq_start: np.ndarray
    t_valid: float
    fixed: dict
    shooting: dict
    _sol: object = field(repr=False, default=None)
    _compiled: tuple = field(repr=False, default=None)

    @property
    def tables(self):
        """``(ref (8,), cx1 (C,))`` for the compiled controller (``_kernel_template.ref_xi``).

        ``cx1`` is a Chebyshev series of ``xi1_ref(t)`` on ``[0, t_valid]``
        (degree 80, fitted to the dense output; error below 1e-12 rad).
        """
        if self._compiled is None:
            tv = self.t_valid
            ch = Chebyshev.interpolate(lambda t: self._sol(np.atleast_1d(t))[2], 80, domain=[0.0, tv])
            y = self._sol(tv)
            x2v = self.xi0[1] + self.xi0[2] * tv + 0.5 * self.xi4 * tv * tv
            ref = np.array([self.xi0[0], self.xi0[1], self.xi0[2], self.xi4, tv, float(y[2]),
                            x2v / float(self.coords.d11bar(y[1])), 0.0])
            self._compiled = (ref, np.ascontiguousarray(ch.coef))
        return self._compiled

    # ------------------------------------------------------------------ evaluation

    def xi(self, t: float) -> np.ndarray:
        """``xi1_ref .. xi4_ref`` at time ``t``, (4,). Past ``t_valid`` ``xi1`` is extrapolated linearly."""
        t = float(t)
        x10, x20, x30, x4 = self.xi0
        x2 = x20 + x30 * t + 0.5 * x4 * t * t
        x3 = x30 + x4 * t
        if t <= self.t_valid:
            x1 = float(self._sol(max(t, 0.0))[2])
        else:
            y = self._sol(self.t_valid)
            x2v = x20 + x30 * self.t_valid + 0.5 * x4 * self.t_valid ** 2
            x1 = float(y[2]) + x2v / self.coords.d11bar(y[1]) * (t - self.t_valid)
        return np.array([x1, x2, x3, x4])

    def acrobot_state(self, t: float) -> np.ndarray:
        """``(q1, q2, dq1, dq2)`` of the reference at ``t`` in ``[0, t_valid]``."""
        t = min(max(float(t), 0.0), self.t_valid)
        y = self._sol(t)
        dq = np.linalg.solve(self.coords.velocity_map(y[0], y[1]), self._xi24(t))
        return np.array([y[0], y[1], dq[0], dq[1]])

    def acrobot_states(self, t) -> np.ndarray:
        """:meth:`acrobot_state` at many times ``t`` (N,) at once, (4, N); the velocities by the compiled
        ``reference_rhs`` (the right-hand side the reference was integrated with: the same
        ``N^-1 (xi2, xi4)`` by Cramer's rule)."""
        ts = np.clip(np.asarray(t, dtype=float).reshape(-1), 0.0, self.t_valid)
        Y = np.atleast_2d(self._sol(ts).T)                 # (N, 3): q1, q2, xi1
        c = self.coords
        tb = c.tables
        k = c.kernels
        args = (c.model.p, tb["br"], tb["nbr"], tb["cf"], tb["gb"], tb["gg"], tb["inv"], tb["order"],
                float(self.xi0[1]), float(self.xi0[2]), float(self.xi4))
        out = np.empty(3)
        res = np.empty((4, ts.size))
        for j in range(ts.size):
            y = np.ascontiguousarray(Y[j])
            k.reference_rhs(float(ts[j]), y, *args, out)
            res[:, j] = (y[0], y[1], out[0], out[1])
        return res

    def state(self, t: float):
        """``(q, dq)`` of the 4-link reference at ``t`` (knees on their constraints), two (4,) arrays."""
        q1, q2, dq1, dq2 = self.acrobot_state(t)
        return self.coords.knees.state(q1, q2, dq1, dq2)

    def _xi24(self, t):
        x20, x30, x4 = self.xi0[1], self.xi0[2], self.xi4
        return np.array([x20 + x30 * t + 0.5 * x4 * t * t, x4])

    def sample(self, n: int = 401, t_end: float | None = None):
        """``(t (N,), q (4, N), dq (4, N))`` on ``[0, t_end]`` (default ``T``)."""
        t_end = self.T if t_end is None else min(float(t_end), self.t_valid)
        t = np.linspace(0.0, t_end, n)
        qs, dqs = zip(*(self.state(tk) for tk in t))
        return t, np.array(qs).T, np.array(dqs).T

    def xi1_drift(self, n: int = 201) -> float:
        """``max |xi1(q_ref(t)) - xi1_ref(t)|`` on ``[0, T]``: the integration's consistency (4.13) [rad]."""
        c = self.coords
        return float(max(abs(self._sol(t)[0] + c.F(self._sol(t)[1]) - self._sol(t)[2])
                         for t in np.linspace(0.0, self.T, n)))

    def summary(self) -> dict:
        q1, q2, dq1, dq2 = self.acrobot_state(0.0)
        return {"T": self.T, "xi2_0": float(self.xi0[1]), "xi4": self.xi4, "dq_start": self.dq_start.tolist(),
                "fixed": dict(self.fixed), "t_valid": self.t_valid,
                "end_error": (self.state(self.T)[0] - self.q_end).tolist(),
                "com_speed": self.xi4 / (self.coords.gravity.g * self.coords.gravity.mass),
                "shooting": dict(self.shooting)}


def _integrate(coords: EmbeddingCoordinates, y0, xi0, xi4, t_end, dense=False, rtol=1e-11, atol=1e-12):
    """The reference ODE in (q1, q2, xi1) from 0 to t_end (compiled right-hand side).

    Stops where ``N`` turns singular or ``q2`` leaves the tabulated range.
    """
    k = coords.kernels
    tb = coords.tables
    args = (coords.model.p, tb["br"], tb["nbr"], tb["cf"], tb["gb"], tb["gg"], tb["inv"], tb["order"],
            float(xi0[1]), float(xi0[2]), float(xi4))
    out = np.empty(3)

    def rhs(t, y):
        k.reference_rhs(t, y, *args, out)
        return out.copy()

    def singular(t, y):
        return k.reference_rhs(t, y, *args, out)
    singular.terminal = True

    def out_of_range(t, y):
        lo, hi = coords.q2_range
        return min(y[1] - lo, hi - y[1])
    out_of_range.terminal = True

    return solve_ivp(rhs, (0.0, t_end), np.asarray(y0, float), method="DOP853", rtol=rtol, atol=atol,
                     dense_output=dense, events=(singular, out_of_range))


def _first_root(f, grid):
    """First root of ``f`` along ``grid``: a sign change between finite neighbours, or between a finite
    value and the edge of a region where ``f`` is nan (the edge found by bisection)."""
    vals = np.array([f(g) for g in grid])
    for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]):
        if np.isfinite(fa) and np.isfinite(fb):
            if fa * fb <= 0:
                return brentq(f, a, b, xtol=1e-14, rtol=1e-13, maxiter=200), (float(a), float(b)), vals
            continue
        if np.isfinite(fa) == np.isfinite(fb):
            continue
        good, bad, fg = (a, b, fa) if np.isfinite(fa) else (b, a, fb)
        for _ in range(40):                       # the finite point nearest the nan region
            mid = 0.5 * (good + bad)
            fm = f(mid)
            if np.isfinite(fm):
                if fm * fg <= 0:
                    lo, hi = sorted((good, mid))
                    return brentq(f, lo, hi, xtol=1e-14, rtol=1e-13, maxiter=200), (float(lo), float(hi)), vals
                good = mid
            else:
                bad = mid
    return None, None, vals


def pseudo_passive_reference(coords: EmbeddingCoordinates, q_start=START_POSTURE, q_end=END_POSTURE, *,
                             T: float | None = None, dq1: float | None = None, dq2: float | None = None,
                             xi2: float | None = None, T_bracket=(0.04, 0.6), extend: float = 0.5,
                             rtol: float = 1e-11) -> Reference:
    """Shoot the pseudo-passive reference step (``w_ref = 0``) between two postures.

    Parameters
    ----------
    coords : EmbeddingCoordinates
    q_start, q_end : sequence of 4 float
        Initial and final postures [rad]; only ``q1``, ``q2`` are used, the
        knees are put on their constraints (the defaults (4.27) and
        (0.3390, 2.6787, -0.2, 0.2) lie on the designed ones).
    T, dq1, dq2, xi2 : float, keyword-only
        Give at most one: the step time [s], the initial ``dq1`` or ``dq2``
        [rad/s], or ``xi2(0)`` [kg m^2/s]. Default ``dq2 = -7.9128`` (4.27).
        With ``T`` the shooting solves for ``xi2(0)``, otherwise for ``T``.
    T_bracket : (float, float)
        Range of step times scanned for a sign change [s].
    extend : float
        The reference is continued to ``(1 + extend) T`` where possible.
    rtol : float
        Integration tolerance.

    Returns
    -------
    Reference

    Raises
    ------
    ParameterError
        More than one condition, or no sign change of the shooting residual
        (the message gives the scanned range and residuals).
    """
    given = {k: v for k, v in (("T", T), ("dq1", dq1), ("dq2", dq2), ("xi2", xi2)) if v is not None}
    if len(given) > 1:
        raise ParameterError(f"give at most one of T, dq1, dq2, xi2; got {', '.join(given)}")
    if not given:
        given = {"dq2": START_VELOCITY[0]}
    (which, value), = given.items()
    value = float(value)
    qs = coords.manifold_posture(q_start[0], q_start[1])
    qe = coords.manifold_posture(q_end[0], q_end[1])
    xi3s, grad_s, d11s, d12s = coords.acrobot_terms(qs[0], qs[1])
    xi3e, _, _, _ = coords.acrobot_terms(qe[0], qe[1])
    xi1s = qs[0] + coords.F(qs[1])
    xi1e = qe[0] + coords.F(qe[1])
    Ns = np.array([[d11s, d12s], grad_s])
    y0 = np.array([qs[0], qs[1], xi1s])
    nfev = [0]

    def setup(par):
        """Trial parameter -> (T, xi0, xi4, dq_start)."""
        if which == "T":
            Tt, x20 = value, par
            x4 = (xi3e - xi3s) / Tt
        else:
            Tt = par
            x4 = (xi3e - xi3s) / Tt
            if which == "xi2":
                x20 = value
            elif which == "dq2":
                dq1_ = (x4 - grad_s[1] * value) / grad_s[0]
                x20 = d11s * dq1_ + d12s * value
            else:
                dq2_ = (x4 - grad_s[0] * value) / grad_s[1]
                x20 = d11s * value + d12s * dq2_
        return Tt, np.array([xi1s, x20, xi3s, x4]), x4

    def residual(par):
        nfev[0] += 1
        Tt, xi0, x4 = setup(par)
        sol = _integrate(coords, y0, xi0, x4, Tt, rtol=1e-9)
        if sol.status != 0 or sol.t[-1] < Tt * (1 - 1e-12):
            return math.nan
        return float(sol.y[2, -1] - xi1e)

    if which == "T":
        if not value > 0:
            raise ParameterError(f"T = {value!r} s: must be > 0")
        # xi2(0) range: from a standstill-ish momentum to a fast one; xi1(T) grows with xi2(0)
        grid = np.linspace(0.0, 2.0, 41) * d11s * 3.0
        var = "xi2(0)"
    else:
        lo, hi = (float(v) for v in T_bracket)
        if not 0 < lo < hi:
            raise ParameterError(f"T_bracket = {T_bracket!r}: needs 0 < lo < hi [s]")
        grid = np.geomspace(lo, hi, 41)
        var = "T"
    root, bracket, res = _first_root(residual, grid)
    if root is None:
        pairs = ", ".join(f"{g:.4g}: {r:.3g}" for g, r in zip(grid, res))
        raise ParameterError(f"pseudo_passive_reference: the shooting residual xi1(T) - xi1_end has no sign change"
                             f" over {var} ({pairs}; nan: the reference ODE turned singular before T); change the"
                             f" condition {which} = {value:g} or the bracket")
    Tt, xi0, x4 = setup(root)
    sol = _integrate(coords, y0, xi0, x4, Tt * (1 + extend), dense=True, rtol=rtol)
    t_valid = float(sol.t[-1])
    if t_valid < Tt:
        raise ParameterError(f"pseudo_passive_reference: the reference ODE stopped at t = {t_valid:.6g} s < T = {Tt:.6g} s")
    dq_start = np.linalg.solve(Ns, np.array([xi0[1], x4]))
    _, dq_full = coords.knees.state(qs[0], qs[1], dq_start[0], dq_start[1])
    ref = Reference(coords=coords, T=float(Tt), xi0=xi0, xi4=float(x4), q_start=qs, q_end=qe, dq_start=dq_full,
                    t_valid=t_valid, fixed={which: value},
                    shooting={"variable": var, "root": float(root), "bracket": bracket,
                              "residual": float(residual(root)), "evaluations": nfev[0]},
                    _sol=sol.sol)
    return ref
