r"""The restricted Poincare map on the hybrid zero dynamics (Westervelt, Grizzle, Koditschek 2003).

Virtual constraints ``q_a = Phi_a(theta)`` on every actuated coordinate, with a
phase variable ``theta = c . q`` (``c_u != 0`` for the unactuated coordinate
``u``), leave one degree of freedom. On the constraint surface::

    q_a(theta) = Phi_a(theta),     q_u(theta) = (theta - sum_a c_a Phi_a(theta)) / c_u,
    dq = q'(theta) dtheta,         ddq = q''(theta) dtheta^2 + q'(theta) ddtheta.

The unactuated row ``u`` of ``D ddq + C dq + G = B tau`` (``B`` has a zero row
there) is the zero dynamics::

    alpha(theta) ddtheta + beta(theta) dtheta^2 + gamma(theta) = 0,
    alpha = D_u(q) . q',   beta = D_u(q) . q'' + [C(q, q') q']_u,   gamma = G_u(q),

with ``[C(q, q') q']_u = bias_u(q, q') - G_u(q)`` (``bias = C dq + G`` is
quadratic in ``dq``). Since ``d/dtheta (dtheta^2 / 2) = ddtheta``,
``z = dtheta^2 / 2`` obeys the *linear* ODE::

    dz/dtheta = -(2 beta z + gamma) / alpha,

so over a step from ``theta+`` to ``theta-`` ``z- = a z+ + b``: ``a = w(theta-)``
from ``w' = -2 beta w / alpha, w(theta+) = 1`` and ``b = p(theta-)`` from the
same ODE with ``p(theta+) = 0`` (integrated with ``solve_ivp``, rtol 1e-11).
The impact, at ``q- = q(theta-)`` along ``dq- = q'(theta-) dtheta-``, is linear
in ``dtheta-``: ``dtheta+ = delta dtheta-`` with ``delta = c . R(dq+)`` from
:func:`underwalk.model.contact.impact` and :func:`~underwalk.model.contact.relabel`.
Hence the restricted Poincare map (WGK 2003, Theorem 3 / eq. (60))::

    z-_{k+1} = a delta^2 z-_k + b,

fixed point ``z* = b / (1 - a delta^2)``, exponentially stable iff
``0 < a delta^2 < 1``, and it exists iff ``z* > 0`` and ``z(theta) > 0`` all
along the step (the walker gets over the top).

Correspondence with the paper's form. When the kinetic energy does not depend
on ``q_u`` (chain coordinates: ``q_u`` the absolute stance angle, the others
relative), ``sigma = dK/d dq_u = alpha dtheta`` is the angular momentum about
the stance foot, ``beta = alpha'`` and ``zeta = sigma^2 / 2`` obeys
``dzeta/dtheta = -alpha gamma``: ``zeta(theta) = zeta+ - V_zero(theta)`` with
``V_zero(theta) = int_{theta+}^{theta} alpha gamma``. Then
``a = (alpha+ / alpha-)^2``, ``b = -V_zero(theta-) / alpha-^2`` and
``a delta^2 = delta_zero^2`` with ``delta_zero = sigma+ / sigma- = delta alpha+ / alpha-``:
the paper's ``rho(zeta-) = delta_zero^2 zeta- - V_zero(theta-)``. The result
carries both forms and their difference.

When the constraints are impact invariant (the post-impact state lies on the
surface: :attr:`RestrictedMap.invariance_error` zero) the closed loop's full
Poincare map leaves the surface invariant and ``a delta^2`` is one of its
multipliers (WGK 2003, Theorem 2 and Corollary 2); otherwise the restricted
map is only the zero dynamics' own map. :func:`impact_invariant_bezier` sets
the first two Bezier coefficients so that it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from ..errors import ParameterError, ShapeError

__all__ = ["RestrictedMap", "ZeroDynamics", "restricted_map", "impact_invariant_bezier"]


class ZeroDynamics:
    """The constrained posture and ``alpha, beta, gamma`` of the zero dynamics along ``theta``.

    Parameters
    ----------
    model : Model
        Planar chain with exactly one unactuated coordinate ``u``.
    constraints : ConstraintSet
        One constraint per actuated coordinate (``constraints.indices`` = the
        model's actuated coordinates), evaluated at ``theta``.
    c : array_like (n,), optional
        Phase weights, ``theta = c . q``; default the unit vector of ``u``.
    """

    def __init__(self, model, constraints, c=None):
        n = model.n
        idx = tuple(int(i) for i in constraints.indices)
        if idx != tuple(model.actuated_indices):
            raise ParameterError(f"constraints on {idx} but {model.name} actuates {model.actuated_indices}: "
                                 "one constraint per actuated coordinate")
        rest = [i for i in range(n) if i not in idx]
        if len(rest) != 1:
            raise ParameterError(f"{model.name}: {len(rest)} unactuated coordinates; the zero dynamics here need one")
        u = rest[0]
        if c is None:
            c = np.zeros(n)
            c[u] = 1.0
        try:
            c = np.array(c, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ShapeError(f"c = {c!r}: must be {n} phase weights") from None
        if c.shape != (n,) or not np.all(np.isfinite(c)):
            raise ShapeError(f"c = {c!r}: must be {n} finite phase weights (theta = c . q)")
        if c[u] == 0.0:
            raise ParameterError(f"c = {c.tolist()}: the unactuated coordinate {u} needs a nonzero weight")
        self.model, self.constraints, self.c, self.u, self.idx = model, constraints, c, u, list(idx)

    def posture(self, theta: float):
        """``q(theta), q'(theta), q''(theta)``, each (n,)."""
        phi, dphi, ddphi = self.constraints.evaluate(float(theta))
        c, u, idx = self.c, self.u, self.idx
        q, d1, d2 = np.empty(self.model.n), np.empty(self.model.n), np.empty(self.model.n)
        q[idx], d1[idx], d2[idx] = phi, dphi, ddphi
        ca = c[idx]
        q[u] = (theta - ca @ phi) / c[u]
        d1[u] = (1.0 - ca @ dphi) / c[u]
        d2[u] = -(ca @ ddphi) / c[u]
        return q, d1, d2

    def coefficients(self, theta: float) -> tuple[float, float, float]:
        """``alpha`` [kg m^2], ``beta`` [kg m^2 / rad], ``gamma`` [N m] at ``theta`` (module docstring)."""
        m = self.model
        q, d1, d2 = self.posture(theta)
        Du = m.mass_matrix(q)[self.u]
        Gu = float(m.gravity_vector(q)[self.u])
        cq = float(m.bias(q, d1)[self.u]) - Gu
        return float(Du @ d1), float(Du @ d2) + cq, Gu


@dataclass(frozen=True, eq=False)
class RestrictedMap:
    """The restricted Poincare map ``z-_{k+1} = a delta^2 z-_k + b`` and its fixed point.

    Attributes
    ----------
    theta_plus, theta_minus : float
        Phase at the start (after impact and relabeling) and at the end of a step [rad].
    delta : float
        ``dtheta+ / dtheta-`` of the impact.
    a, b : float
        ``z- = a z+ + b`` over the continuous phase [1, rad^2/s^2].
    slope : float
        ``a delta^2`` (= ``delta_zero^2`` of WGK 2003).
    z_star : float or None
        Fixed point ``z-* = dtheta-^2 / 2`` [rad^2/s^2] (None if ``slope = 1``).
    dtheta_minus, dtheta_plus : float or None
        Phase rates at the fixed point just before / after the impact [rad/s].
    exists : bool
        ``z* > 0``, ``z(theta) > 0`` over the whole step and no early strike.
    stable : bool
        ``exists`` and ``0 <= slope < 1``.
    status, message : str
        ``"ok"``, ``"no_fixed_point"`` (no positive ``z*``), ``"stalls"`` (``z`` reaches 0 within the
        step: the walker does not get over the top), ``"early_strike"`` (the swing foot strikes
        before ``theta-``) or ``"singular"`` (``alpha`` vanishes on the step).
    theta, alpha, beta, gamma, V_zero, z_orbit : ndarray (N,)
        On a grid from ``theta+`` to ``theta-``; ``V_zero = int alpha gamma`` [J kg m^2];
        ``z_orbit`` the fixed point's ``z(theta)`` (NaN without a fixed point).
    delta_zero : float
        ``delta alpha(theta+) / alpha(theta-)``.
    correspondence_error : float
        ``max(|a - (alpha+/alpha-)^2|, |b + V_zero(theta-)/alpha-^2| / max(1, |b|))``: zero
        (to the integration tolerance) when ``beta = alpha'`` (module docstring).
    invariance_error : tuple of float
        ``(max |q+ - q(theta+)|, max |dq+ / dtheta- - q'(theta+) delta|)`` [rad, rad/rad]:
        zero for impact-invariant constraints.
    strike_height : float
        Swing-foot height above the ground at ``q(theta-)`` [m] (zero if the step ends at a strike).
    q_minus, q_plus : ndarray (n,)
        Posture before the impact and after it (relabeled) [rad].
    w, p : ndarray (N,)
        Homogeneous (``w(theta+) = 1``) and particular (``p(theta+) = 0``) solutions of the
        ``z`` ODE on :attr:`theta`: every step's ``z(theta) = w z+ + p``.
    """

    theta_plus: float
    theta_minus: float
    delta: float
    a: float
    b: float
    slope: float
    z_star: float | None
    dtheta_minus: float | None
    dtheta_plus: float | None
    exists: bool
    stable: bool
    status: str
    message: str
    theta: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray
    V_zero: np.ndarray
    z_orbit: np.ndarray
    delta_zero: float
    correspondence_error: float
    invariance_error: tuple[float, float]
    strike_height: float
    q_minus: np.ndarray
    q_plus: np.ndarray
    w: np.ndarray
    p: np.ndarray

    def map(self, z_minus: float) -> float:
        """One step of the restricted map: ``a delta^2 z- + b``."""
        return self.slope * float(z_minus) + self.b

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary (without the grids)."""
        def f(v):
            return None if v is None or not math.isfinite(v) else float(v)
        return {
            "status": self.status, "message": self.message,
            "theta_plus": self.theta_plus, "theta_minus": self.theta_minus, "delta": self.delta,
            "a": self.a, "b": self.b, "slope": self.slope, "delta_zero": self.delta_zero,
            "z_star": f(self.z_star), "dtheta_minus": f(self.dtheta_minus), "dtheta_plus": f(self.dtheta_plus),
            "exists": self.exists, "stable": self.stable,
            "correspondence_error": self.correspondence_error,
            "invariance_error": list(self.invariance_error), "strike_height": self.strike_height,
            "V_zero_minus": float(self.V_zero[-1]), "V_zero_max": float(np.max(self.V_zero)),
        }

    def plot(self, fig=None, n_curves: int = 5):
        """Phase portrait of the zero dynamics: ``V_zero(theta)`` and ``dtheta(theta)`` orbits; returns the figure."""
        from matplotlib.figure import Figure

        fig = fig or Figure(figsize=(6.4, 6.0))
        ax1, ax2 = fig.subplots(2, 1, sharex=True)
        ax1.plot(self.theta, self.V_zero, color="k")
        ax1.set_ylabel("V_zero [J kg m^2]")
        ax1.set_title(f"hybrid zero dynamics: slope a delta^2 = {self.slope:.4g} ({self.status})", fontsize=9)
        sgn = 1.0 if self.theta_minus >= self.theta_plus else -1.0
        if self.z_star is not None and self.z_star > 0:
            zp0 = self.delta ** 2 * self.z_star
            for s in np.linspace(0.5, 1.5, n_curves):
                zc = self._z_along(s * zp0)
                # a start that stalls (z <= 0 on the way) ends where z reaches 0
                stop = np.flatnonzero(zc <= 0)
                k = stop[0] if stop.size else zc.size
                ax2.plot(self.theta[:k], sgn * np.sqrt(2 * zc[:k]), color="0.7", lw=0.8)
        ok = np.isfinite(self.z_orbit) & (self.z_orbit > 0)
        ax2.plot(self.theta[ok], sgn * np.sqrt(2 * self.z_orbit[ok]), color="C0", lw=2, label="periodic orbit")
        if self.dtheta_plus is not None:
            ax2.plot([self.theta_minus, self.theta_plus], [self.dtheta_minus, self.dtheta_plus], "C3--", lw=1,
                     label="impact")
        ax2.set_xlabel("theta [rad]")
        ax2.set_ylabel("dtheta [rad/s]")
        ax2.legend(fontsize=8)
        return fig

    def _z_along(self, z_plus: float) -> np.ndarray:
        return self.w * z_plus + self.p


def restricted_map(model, constraints, c=None, *, theta_minus: float, slope: float = 0.0, n_grid: int = 401,
                   rtol: float = 1e-11, strike_distance: float = 0.05) -> RestrictedMap:
    """Restricted Poincare map of the hybrid zero dynamics (module docstring; WGK 2003).

    Parameters
    ----------
    model : Model
        The walker (symmetric: relabeling swaps its legs).
    constraints : ConstraintSet
        ``q_a = Phi_a(theta)`` on every actuated coordinate.
    c : array_like (n,), optional
        Phase weights ``theta = c . q`` (default: the unactuated coordinate).
    theta_minus : float
        Phase at the end of the step (the switching surface) [rad]; ``theta+`` is
        ``c . q+`` of the relabeled posture ``q(theta-)``.
    slope : float
        Ground slope [rad] (enters the strike height and the impulse's frame).
    n_grid : int
        Points of the returned grids (3..100000).
    rtol : float
        Relative tolerance of the ``theta`` integration.
    strike_distance : float
        [m]. A swing foot at or under the ground at least this far ahead of the
        stance foot (along the ground) before ``theta-`` is an early strike
        (the step would end there, not at ``theta-``; as ``StopRule.strike_distance``).

    Returns
    -------
    RestrictedMap
    """
    from ..model.contact import impact, relabel, swing_foot_height

    if not (isinstance(theta_minus, (int, float)) and math.isfinite(theta_minus)):
        raise ParameterError(f"theta_minus = {theta_minus!r}: must be a finite phase [rad]")
    if isinstance(n_grid, bool) or not isinstance(n_grid, int) or not 3 <= n_grid <= 100_000:
        raise ParameterError(f"n_grid = {n_grid!r}: an int in 3..100000")
    zd = ZeroDynamics(model, constraints, c)
    c = zd.c
    th_m = float(theta_minus)
    q_m, d1_m, _ = zd.posture(th_m)
    res = impact(model, q_m, d1_m, slope=slope)
    q_p, dq_p = relabel(model, q_m, res.dq)
    th_p = float(c @ q_p)
    delta = float(c @ dq_p)
    qs_p, d1s_p, _ = zd.posture(th_p)
    inv = (float(np.max(np.abs(q_p - qs_p))), float(np.max(np.abs(dq_p - d1s_p * delta))))
    height = float(swing_foot_height(model, q_m, slope))
    if th_p == th_m:
        raise ParameterError(f"theta+ = theta- = {th_m!r}: the step has no length in theta")

    singular = []

    def rhs(th, y):
        al, be, ga = zd.coefficients(th)
        if abs(al) < 1e-12:
            singular.append(th)
            al = math.copysign(1e-12, al) if al else 1e-12
        # y = (w, p, V): homogeneous and particular solutions of dz/dth = -(2 be z + ga)/al, and V_zero
        return [-2.0 * be * y[0] / al, -(2.0 * be * y[1] + ga) / al, al * ga]

    grid = np.linspace(th_p, th_m, n_grid)
    sol = solve_ivp(rhs, (th_p, th_m), [1.0, 0.0, 0.0], t_eval=grid, method="DOP853", rtol=rtol, atol=1e-13)
    coef = np.array([zd.coefficients(t) for t in grid])
    al, be, ga = coef[:, 0], coef[:, 1], coef[:, 2]
    w, p, V = sol.y
    a, b = float(w[-1]), float(p[-1])
    sl = a * delta ** 2
    dzero = float(delta * al[0] / al[-1])
    corr = max(abs(a - (al[0] / al[-1]) ** 2), abs(b + V[-1] / al[-1] ** 2) / max(1.0, abs(b)))
    sgn = 1.0 if th_m > th_p else -1.0
    z_star = dm = dp = None
    z_orbit = np.full(n_grid, np.nan)
    exists = False
    if not sol.success or singular or np.any(np.sign(al) != np.sign(al[0])):
        status = "singular"
        message = (f"alpha (the decoupling term) vanishes on the step (near theta = "
                   f"{(singular or [grid[np.argmin(np.abs(al))]])[0]:.6g} rad): the zero dynamics are singular")
    elif sl == 1.0:
        status, message = "no_fixed_point", "a delta^2 = 1: the restricted map has no isolated fixed point"
    else:
        z_star = b / (1.0 - sl)
        if not z_star > 0:
            status = "no_fixed_point"
            message = f"z* = b / (1 - a delta^2) = {z_star:.6g} <= 0: no walking fixed point (b = {b:.6g})"
        else:
            zp = delta ** 2 * z_star
            z_orbit = w * zp + p
            dm, dp = sgn * math.sqrt(2 * z_star), sgn * delta * math.sqrt(2 * z_star)
            if np.min(z_orbit) <= 0:
                k = int(np.argmin(z_orbit))
                status = "stalls"
                message = (f"z reaches {z_orbit[k]:.4g} <= 0 at theta = {grid[k]:.6g} rad: the walker does not get "
                           "over the top of V_zero on the fixed point's step")
            else:
                exists = True
                status = "ok"
                message = f"fixed point dtheta- = {dm:.6g} rad/s, slope a delta^2 = {sl:.6g}"
    # the step must end at theta-: no strike in the strike window before it
    early = None
    for th in grid[:-1]:
        qg = zd.posture(th)[0]
        fx, fy = model.foot_position(qg)
        ahead = fx * math.cos(slope) - fy * math.sin(slope)
        if ahead >= strike_distance and swing_foot_height(model, qg, slope) < -1e-12:
            early = float(th)
            break
    if early is not None and status in ("ok", "stalls"):
        exists = False
        status = "early_strike"
        message = (f"the swing foot reaches the ground {strike_distance:g} m or more ahead at theta = {early:.6g} rad, "
                   f"before theta- = {th_m:.6g} rad: the step would end there")
    stable = bool(exists and 0.0 <= sl < 1.0)
    out = RestrictedMap(th_p, th_m, delta, a, b, sl, z_star, dm, dp, exists, stable, status, message, grid, al, be, ga,
                        V, z_orbit, dzero, float(corr), inv, height, q_m, q_p, w, p)
    return out


def impact_invariant_bezier(model, coefficients, theta_minus: float, c=None, *, phase_index: int | None = None,
                            slope: float = 0.0, name: str = "impact-invariant Bezier"):
    """Bezier constraints whose first two coefficients make the zero dynamics impact invariant.

    WGK 2003, section V-B (and Westervelt et al. 2007, ch. 6): with the last
    coefficients fixing the pre-impact posture ``q- = q(theta-)`` and velocity
    direction ``q'(theta-)``, choose ``alpha_0 = (q+)_a`` (position: the
    relabeled pre-impact posture lies on the surface) and
    ``alpha_1 = alpha_0 + Phi'_a(theta+) (theta- - theta+) / M`` with
    ``Phi'_a(theta+) = (dq+)_a / delta`` (velocity: the post-impact velocity is
    tangent to it). ``theta+ = c . q+`` depends only on ``q-``, so the
    construction is explicit.

    Parameters
    ----------
    model : Model
    coefficients : array_like (k, M+1)
        Bezier coefficients of the ``k`` actuated coordinates (model order), ``M >= 3``;
        columns 0 and 1 are replaced.
    theta_minus : float
        Phase at the end of the step [rad].
    c : array_like (n,), optional
        Phase weights (default: the unactuated coordinate).
    phase_index : int, optional
        The ConstraintSet's phase index (default: the unactuated coordinate).
    slope : float

    Returns
    -------
    ConstraintSet
        Bezier in ``s = (theta - theta+) / (theta- - theta+)``.
    """
    from ..constraints.bezier import Bezier
    from ..constraints.cset import ConstraintSet
    from ..model.contact import impact, relabel

    A = np.array(coefficients, dtype=float)
    act = list(model.actuated_indices)
    if A.ndim != 2 or A.shape[0] != len(act) or A.shape[1] < 4 or not np.all(np.isfinite(A)):
        raise ShapeError(f"coefficients must be finite with shape ({len(act)}, M+1), M >= 3; got shape {A.shape}")
    n = model.n
    u = [i for i in range(n) if i not in act]
    if len(u) != 1:
        raise ParameterError(f"{model.name}: needs exactly one unactuated coordinate")
    u = u[0]
    if c is None:
        c = np.zeros(n)
        c[u] = 1.0
    c = np.asarray(c, dtype=float)
    if c.shape != (n,) or c[u] == 0:
        raise ParameterError(f"c = {c!r}: {n} weights with a nonzero weight on coordinate {u}")
    M = A.shape[1] - 1
    th_m = float(theta_minus)
    ca = c[act]
    q_m = np.empty(n)
    q_m[act] = A[:, -1]
    q_m[u] = (th_m - ca @ A[:, -1]) / c[u]
    q_p = relabel(model, q_m)
    th_p = float(c @ q_p)
    if th_p == th_m:
        raise ParameterError(f"theta+ = theta- = {th_m!r}: no step")
    dphi_m = M * (A[:, -1] - A[:, -2]) / (th_m - th_p)
    d1 = np.empty(n)
    d1[act] = dphi_m
    d1[u] = (1.0 - ca @ dphi_m) / c[u]
    res = impact(model, q_m, d1, slope=slope)
    _, dq_p = relabel(model, q_m, res.dq)
    delta = float(c @ dq_p)
    if delta == 0:
        raise ParameterError("the impact stops the phase variable (delta = 0): no invariant surface")
    A[:, 0] = q_p[act]
    A[:, 1] = A[:, 0] + (dq_p[act] / delta) * (th_m - th_p) / M
    fns = {j: Bezier(A[r], th_p, th_m, label=f"{model.coords.names[j]} (impact invariant)") for r, j in enumerate(act)}
    return ConstraintSet(fns, phase_index=u if phase_index is None else phase_index, n=n, name=name,
                         description="Bezier virtual constraints, alpha_0 and alpha_1 from the impact map (WGK 2003)")
