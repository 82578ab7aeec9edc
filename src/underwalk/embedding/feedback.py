r"""Stabilizing feedback: time-varying LQR for the Acrobot part (4.14), PD loops for the knees (4.18), (4.20).

Tracking-error dynamics (thesis 4.14)
-------------------------------------
With ``e = xi_(1..4) - xi_ref(t)`` and the knees on their constraints, (4.13)
linearized along the reference is::

    de1/dt = mu1(t) e1 + mu2(t) e2 + mu3(t) e3,   de2/dt = e3,  de3/dt = e4,  de4/dt = w2 - w_ref

(``w_ref = 0``). It is the linearization of ``dxi1/dt = xi2 / d11bar(q2(xi1, xi3))``,
where ``(q1, q2)(xi1, xi3)`` inverts ``xi1 = q1 + F(q2)``, ``xi3 = xi3bar(q1, q2)``::

    mu2 = 1 / d11bar(q2_ref)
    mu1 = -xi2_ref d11bar'(q2_ref) / d11bar^2 * dq2/dxi1
    mu3 = -xi2_ref d11bar'(q2_ref) / d11bar^2 * dq2/dxi3

with ``(dq2/dxi1, dq2/dxi3) = (-a, 1) / (b - F' a)``, ``(a, b)`` the gradient of
``xi3bar`` and ``F' = d12bar / d11bar`` (:meth:`TrackingFeedback.mu`).

Feedback
--------
``w2 = w_ref - K(t) e`` with ``K(t) = R^-1 B^T P(t)`` from the Riccati
differential equation ``-dP/dt = A^T P + P A - P B R^-1 B^T P + Q``,
integrated backward from ``P(t_f) = P_inf``, the stabilizing solution of the
algebraic Riccati equation of the frozen ``A(t_f)`` (so the gain does not
collapse near the horizon) with ``t_f`` the end of the reference
(``Reference.t_valid``); past ``t_f`` the gain is held.

Default weights (Bryson's rule): ``Q = diag(1/s1^2, 1/s2^2, 1/s3^2, 0)``,
``R = 1/sw^2`` with the tolerated sizes ``s1 = 0.003 rad`` (phase ``xi1``),
``s2 = 0.01 kg m^2/s`` (angular momentum, about 1.5 % of ``xi2(0)``),
``s3 = 0.1 N m`` (``g M x_com``: a centre-of-mass offset of 6 mm), ``e4``
unweighted, and ``sw = 100 N m/s^2`` (``w2 = g M x_com''``: a centre-of-mass
acceleration of 6 m/s^2). This was chosen from a perturbation study
(docs/embedding.md): weighting the phase ``e1`` alone leaves a slow
closed-loop pole near the transmission zero ``-mu2/mu3`` of (4.14) (the
frozen-time zero runs from -7.7 1/s at the start to +5.3 1/s at the end of the
step) and lets the hip swing far to shift the centre of mass, because the
map ``(q1, q2) -> (xi1, xi3)`` is badly conditioned early in the step
(``det = det beta = -0.23`` at (4.27), against -1.04 at the end).

Knees: ``w3 = -Kp xi5 - Kd xi6``, ``w4 = -Kp xi7 - Kd xi8`` with
``Kp = omega_k^2``, ``Kd = 2 zeta_k omega_k`` (default 40 rad/s, 1.0): exact
second-order error dynamics, because (4.23) realizes ``w`` exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import solve_continuous_are

from ..errors import ParameterError
from .reference import Reference

__all__ = ["TrackingFeedback", "KneeGains", "lqr_feedback", "DEFAULT_SCALES", "DEFAULT_W_SCALE"]

_B = np.array([0.0, 0.0, 0.0, 1.0])


@dataclass(frozen=True)
class KneeGains:
    """PD gains of the knee loops (4.18), (4.20): ``w = -kp e - kd de``.

    Use :meth:`poles` for a natural frequency [rad/s] and damping.
    """

    kp: float = 1600.0
    kd: float = 80.0

    def __post_init__(self) -> None:
        for nm in ("kp", "kd"):
            v = getattr(self, nm)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"KneeGains.{nm} = {v!r}: must be finite and >= 0")

    @classmethod
    def poles(cls, omega: float, zeta: float = 1.0) -> KneeGains:
        if not (omega > 0 and zeta >= 0):
            raise ParameterError(f"KneeGains.poles: omega = {omega!r} must be > 0 and zeta = {zeta!r} >= 0")
        return cls(omega * omega, 2.0 * zeta * omega)


def _mu(ref: Reference, t: float) -> np.ndarray:
    c = ref.coords
    q1, q2, _, _ = ref.acrobot_state(t)
    xi2 = ref.xi(t)[1]
    _, (a, b), d11, d12 = c.acrobot_terms(q1, q2)
    Fp = d12 / d11
    det = b - Fp * a
    d11p = float(c.d11bar(q2, derivative=True))
    k = -xi2 * d11p / d11 ** 2
    return np.array([k * (-a / det), 1.0 / d11, k / det])


def _A(mu) -> np.ndarray:
    A = np.zeros((4, 4))
    A[0, :3] = mu
    A[1, 2] = A[2, 3] = 1.0
    return A


@dataclass
class TrackingFeedback:
    """``w2 = -K(t) e`` for the error dynamics (4.14) along a reference (module docstring).

    Attributes
    ----------
    reference : Reference
    Q : ndarray (4, 4)
    R : float
    t_final : float
        Horizon of the Riccati solution [s]; the gain is held after it.
    """

    reference: Reference
    Q: np.ndarray
    R: float
    t_final: float
    _P: object = field(repr=False, default=None)
    _grid: np.ndarray = field(repr=False, default=None)
    _K: np.ndarray = field(repr=False, default=None)

    def mu(self, t: float) -> np.ndarray:
        """``(mu1, mu2, mu3)`` of (4.14) at ``t``."""
        return _mu(self.reference, min(max(float(t), 0.0), self.reference.t_valid))

    def A(self, t: float) -> np.ndarray:
        """The (4, 4) matrix of (4.14) at ``t``."""
        return _A(self.mu(t))

    def P(self, t: float) -> np.ndarray:
        """Riccati solution at ``t`` (held past ``t_final``), (4, 4)."""
        t = min(max(float(t), 0.0), self.t_final)
        return self._P(self.t_final - t).reshape(4, 4)

    def gain(self, t: float) -> np.ndarray:
        """``K(t)`` (4,), interpolated from a fine grid of the Riccati solution (held past ``t_final``)."""
        t = min(max(float(t), 0.0), self.t_final)
        return np.array([np.interp(t, self._grid, self._K[:, j]) for j in range(4)])

    def closed_loop(self, t: float) -> np.ndarray:
        """``A(t) - B K(t)``, (4, 4)."""
        return self.A(t) - np.outer(_B, self.gain(t))


#: Default Bryson scales of (e1, e2, e3, e4) (None: unweighted) and of w2 (module docstring).
DEFAULT_SCALES = (0.003, 0.01, 0.1, None)
DEFAULT_W_SCALE = 100.0


def lqr_feedback(reference: Reference, *, scales=DEFAULT_SCALES, w_scale: float = DEFAULT_W_SCALE, Q=None,
                 R: float | None = None, grid_points: int = 2001) -> TrackingFeedback:
    """Time-varying LQR for (4.14) along ``reference`` (module docstring).

    Parameters
    ----------
    reference : Reference
    scales : sequence of 4 (float or None), keyword-only
        Bryson scales of ``e1 .. e4`` [rad, kg m^2/s, N m, N m/s]; ``None``
        leaves a component unweighted. Ignored when ``Q`` is given.
    w_scale : float
        Bryson scale of ``w2`` [N m/s^2]: ``R = 1 / w_scale^2`` (ignored when
        ``R`` is given).
    Q : array (4, 4), optional
        State weight (symmetric, positive semidefinite).
    R : float, optional
        Input weight, > 0.
    grid_points : int
        The gain is tabulated on this many points of ``[0, t_final]`` and
        interpolated linearly (the Riccati solution is smooth).
    """
    if Q is None:
        sc = list(scales)
        if len(sc) != 4:
            raise ParameterError(f"scales = {scales!r}: needs 4 entries (None for unweighted)")
        diag = []
        for i, v in enumerate(sc):
            if v is None:
                diag.append(0.0)
            elif not (math.isfinite(v) and v > 0):
                raise ParameterError(f"scales[{i}] = {v!r}: must be > 0 or None")
            else:
                diag.append(1.0 / v ** 2)
        Q = np.diag(diag)
    else:
        Q = np.asarray(Q, dtype=float)
        if Q.shape != (4, 4) or not np.allclose(Q, Q.T) or np.linalg.eigvalsh(Q).min() < -1e-12 * abs(Q).max():
            raise ParameterError("Q must be a symmetric positive semidefinite (4, 4) matrix")
    if R is None:
        if not (math.isfinite(w_scale) and w_scale > 0):
            raise ParameterError(f"w_scale = {w_scale!r}: must be > 0")
        R = 1.0 / w_scale ** 2
    if not R > 0:
        raise ParameterError(f"R = {R!r}: must be > 0")
    tf = reference.t_valid
    Af = _A(_mu(reference, tf))
    Pf = solve_continuous_are(Af, _B[:, None], Q, np.array([[R]]))

    def rhs(s, p):                         # s = tf - t (backward time)
        P = p.reshape(4, 4)
        A = _A(_mu(reference, tf - s))
        PB = P @ _B
        dP = A.T @ P + P @ A - np.outer(PB, PB) / R + Q
        return 0.5 * (dP + dP.T).ravel()

    scale = abs(Pf).max()
    sol = solve_ivp(rhs, (0.0, tf), Pf.ravel(), method="DOP853", rtol=1e-10, atol=1e-12 * scale,
                    dense_output=True)
    if sol.status != 0:
        raise ParameterError(f"lqr_feedback: the Riccati equation failed to integrate: {sol.message}")
    grid = np.linspace(0.0, tf, int(grid_points))
    K = np.array([(sol.sol(tf - t).reshape(4, 4) @ _B) / R for t in grid])
    return TrackingFeedback(reference, Q, float(R), tf, sol.sol, grid, K)
