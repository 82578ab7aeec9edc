r"""Partially linearizing coordinates of the generalized Acrobot (thesis 4.12, 4.16, 4.21-4.23, corrected).

The 4-link walker (thesis chapter-4 coordinates ``q = (q1, q2, q3, q4)``:
stance shank, hip, stance knee, swing knee; ``q1`` passive) with the knees on
the constraints ``q3 = Phi3bar(q2)``, ``q4 = Phi4bar(q2)``
(:mod:`underwalk.embedding.knees`) is the *generalized Acrobot*. A bar marks
a quantity evaluated on that knee manifold; since ``D`` does not depend on
``q1`` (kinetic symmetry), the barred inertia terms are functions of ``q2``
only::

    d11bar(q2) = d11(q2, Phi3bar, Phi4bar)
    d12bar(q2) = d12 + d13 Phi3bar' + d14 Phi4bar'            (at (q2, Phi3bar, Phi4bar))

Coordinates (:meth:`EmbeddingCoordinates.xi`)::

    xi1 = q1 + F(q2),   F(q2) = int_pi^q2 d12bar(s) / d11bar(s) ds
    xi2 = p1 = (D(q) dq)_1              angular momentum about the stance foot [kg m^2/s]
    xi3 = -G1(q) = g M x_com           [N m]
    xi4 = -dG1/dt = g M dx_com/dt      [N m/s]
    xi5 = q3 - Phi3bar(q2),  xi6 = dq3 - Phi3bar'(q2) dq2
    xi7 = q4 - Phi4bar(q2),  xi8 = dq4 - Phi4bar'(q2) dq2

Corrections to the thesis's printed equations (notes ``walker-literature.md``
section 3.2, each checked by a test in ``tests/test_embedding.py``):

1. (4.12) prints the ``xi1`` integrand as ``d11^-1 d22``; it is
   ``d12bar / d11bar``. ``F`` is integrated numerically (a Chebyshev
   interpolant of the integrand of degree 64 on ``q2`` in [pi - 1, pi + 1],
   integrated term by term, adaptive quadrature outside), from the lower
   limit ``pi``: there is no ``arctan(tan(q2/2))`` and so no branch jump at
   ``q2 = pi``.
2. ``xi2`` is the full-model momentum ``(D dq)_1``, which equals
   ``d11bar dq1 + d12bar dq2`` on the manifold. Then ``dxi2/dt = -G1 = xi3``
   holds **exactly in the full 4-DOF model**, on or off the knee manifold
   (``q1`` unactuated, ``D`` independent of ``q1``).
3. (4.12) has ``xi3 = -G1`` but ``xi4 = +dG1/dt``, and the first rows of
   ``beta``, ``alpha`` in (4.21) give ``w2 = +d2G1/dt2``: inconsistent by a
   sign. Here ``xi3 = -G1``, ``xi4 = -dG1/dt``, ``w2 = dxi4/dt``, so the first
   rows of ``beta`` and ``alpha`` are the thesis's with the sign flipped::

       beta_1a = -(dG1/dq_a - dG1/dq1 d1a / d11)                   a = 2, 3, 4
       alpha_1 = dG1/dq1 (C dq + G)_1 / d11 - dq^T (d2G1/dq2) dq

4. The garbled ``Dbarbar`` of (4.22) is the Schur complement
   ``d_ij - d_i1 d_1j / d11`` (i, j = 2..4); likewise ``Cbarbar dq + Gbarbar
   = h_a - d_a1 h_1 / d11`` with ``h = C dq + G``. The torque (4.23) is then
   ``tau = Dbarbar beta^-1 (w - alpha) + h_a - d_a1 h_1 / d11``.

``beta`` (4.21) is invertible where ``det beta = beta_12 + beta_13 Phi3bar' +
beta_14 Phi4bar'`` does not vanish (:meth:`EmbeddingCoordinates.decoupling`);
the simulation ends as ``singular`` where it does.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.polynomial import Chebyshev

from ..errors import ParameterError
from ..model.chain import THESIS_FOUR_LINK
from ..model.dynamics import _vec
from ._gravity import GravityTerm
from .knees import KneeConstraints

__all__ = ["EmbeddingCoordinates", "XI_NAMES"]

#: Names of xi1..xi8 with units.
XI_NAMES = ("xi1 [rad]", "xi2 [kg m^2/s]", "xi3 [N m]", "xi4 [N m/s]",
            "xi5 = q3 - Phi3bar [rad]", "xi6 [rad/s]", "xi7 = q4 - Phi4bar [rad]", "xi8 [rad/s]")


class EmbeddingCoordinates:
    """The xi coordinates, the linearizing output (4.21) and the torque law (4.23) for one model.

    Parameters
    ----------
    model : Model
        A 4-link walker in the thesis's chapter-4 coordinates
        (:data:`~underwalk.model.chain.THESIS_FOUR_LINK`), ``q1`` passive and
        ``q2, q3, q4`` actuated, e.g. :func:`underwalk.robots.four_link_ctu`.
    knees : KneeConstraints
    q2_range : (float, float)
        Where ``F`` and ``d11bar`` are tabulated (Chebyshev) [rad]; outside it
        ``F`` falls back to adaptive quadrature.
    degree : int
        Chebyshev degree of the tabulation.
    """

    def __init__(self, model, knees: KneeConstraints, q2_range=(math.pi - 1.0, math.pi + 1.0), degree: int = 64):
        if model.n != 4 or model.coords.order != THESIS_FOUR_LINK.order:
            raise ParameterError(f"{model.name}: the Acrobot embedding needs a 4-link walker in the thesis's"
                                 f" chapter-4 coordinates {THESIS_FOUR_LINK.names}, got {model.coords.names}")
        if tuple(model.actuated_indices) != (1, 2, 3):
            raise ParameterError(f"{model.name}: needs q1 passive and q2, q3, q4 actuated,"
                                 f" got actuated indices {model.actuated_indices}")
        if model.has_motor_map:
            raise ParameterError(f"{model.name}: the Acrobot embedding needs every motor on its own joint"
                                 f" (motor_against = {model.params.motor_against} is a motor map)")
        if not isinstance(knees, KneeConstraints):
            raise ParameterError(f"knees = {knees!r}: must be a KneeConstraints")
        self.model = model
        self.knees = knees
        self.gravity = GravityTerm(model)
        self._k = model.kernels
        self._p = model.p
        lo, hi = (float(v) for v in q2_range)
        if not lo < hi:
            raise ParameterError(f"q2_range = {q2_range!r}: needs lo < hi")
        self.q2_range = (lo, hi)
        q2s = Chebyshev.basis(degree + 1, domain=[lo, hi]).roots()     # Chebyshev points
        d11 = np.empty(q2s.size)
        ratio = np.empty(q2s.size)
        for j, s in enumerate(q2s):
            d11[j], d12 = self.dbar(s)
            ratio[j] = d12 / d11[j]
        self._d11 = Chebyshev.fit(q2s, d11, degree, domain=[lo, hi])
        self._d11d = self._d11.deriv()
        self._ratio = Chebyshev.fit(q2s, ratio, degree, domain=[lo, hi])
        F = self._ratio.integ(lbnd=lo)
        self._F = F - F(math.pi)        # lower limit pi (legs together)
        self._tables = None

    # ------------------------------------------------------------------ compiled form

    @property
    def tables(self) -> dict:
        """The arrays the compiled kernels take (``_kernel_template.py``): knees, gravity, Chebyshev tables."""
        if self._tables is None:
            br, nbr, cf = self.knees.packed()
            series = [self._F, self._ratio, self._d11, self._d11d]
            C = max(s.coef.size for s in series)
            cheb_t = np.zeros((4, C))
            for i, s in enumerate(series):
                cheb_t[i, : s.coef.size] = s.coef
            g = self.gravity
            self._tables = dict(br=br, nbr=nbr, cf=cf, gb=np.ascontiguousarray(g.b), gg=float(g.g),
                                inv=np.ascontiguousarray(g.inverse), order=np.ascontiguousarray(g.order),
                                cheb_t=cheb_t, lo=self.q2_range[0], hi=self.q2_range[1])
        return self._tables

    @property
    def kernels(self):
        """The compiled embedding module for this model's structure (:mod:`underwalk.embedding._compiled`)."""
        from ._compiled import embedding_module

        return embedding_module(self.model)

    # ------------------------------------------------------------------ generalized-Acrobot inertia

    def manifold_posture(self, q1, q2) -> np.ndarray:
        """``(q1, q2, Phi3bar(q2), Phi4bar(q2))``, (4,) [rad]."""
        return self.knees.posture(q1, q2)

    def dbar(self, q2):
        """``(d11bar(q2), d12bar(q2))`` exactly, from the model's mass matrix [kg m^2]."""
        q2 = float(q2)
        phi, dphi, _ = self.knees.evaluate(q2)
        D = self._k.mass_matrix(np.array([0.0, q2, phi[0], phi[1]]), self._p)
        return float(D[0, 0]), float(D[0, 1] + D[0, 2] * dphi[0] + D[0, 3] * dphi[1])

    def d11bar(self, q2, derivative: bool = False):
        """``d11bar(q2)`` (tabulated), or its derivative ``d d11bar / d q2`` with ``derivative=True``."""
        return (self._d11d if derivative else self._d11)(q2)

    def F(self, q2) -> float:
        """``F(q2) = int_pi^q2 d12bar / d11bar ds`` [rad] (correction 1 of the module docstring)."""
        q2 = float(q2)
        lo, hi = self.q2_range
        if lo <= q2 <= hi:
            return float(self._F(q2))
        return self.F_quad(q2)

    def F_quad(self, q2) -> float:
        """``F(q2)`` by adaptive quadrature (scipy ``quad``): the independent check of :meth:`F`."""
        from scipy.integrate import quad

        def f(s):
            a, b = self.dbar(s)
            return b / a

        val, _ = quad(f, math.pi, float(q2), epsabs=1e-13, epsrel=1e-13, limit=200)
        return float(val)

    def F_prime(self, q2) -> float:
        """``F'(q2) = d12bar / d11bar`` (exact) [1]."""
        a, b = self.dbar(q2)
        return b / a

    # ------------------------------------------------------------------ coordinates

    def xi(self, q, dq) -> np.ndarray:
        """``xi1 .. xi8`` of (4.12), (4.16) with the corrections, (8,). Units: :data:`XI_NAMES`."""
        q = _vec(q, 4, "q")
        dq = _vec(dq, 4, "dq")
        return self._xi(q, dq)

    def _xi(self, q, dq) -> np.ndarray:
        D = self._k.mass_matrix(q, self._p)
        G1, dG1, _ = self.gravity.all(q)
        phi, dphi, _ = self.knees.evaluate(q[1])
        out = np.empty(8)
        out[0] = q[0] + self.F(q[1])
        out[1] = D[0] @ dq
        out[2] = -G1
        out[3] = -dG1 @ dq
        out[4] = q[2] - phi[0]
        out[5] = dq[2] - dphi[0] * dq[1]
        out[6] = q[3] - phi[1]
        out[7] = dq[3] - dphi[1] * dq[1]
        return out

    def xi_dot(self, q, dq, ddq) -> np.ndarray:
        """Exact time derivative of ``xi1 .. xi8`` along a motion with acceleration ``ddq``, (8,).

        Uses ``dD/dt = C + C^T`` (Christoffel form of the model's C) for
        ``xi2`` and the closed-form Hessian of ``G1`` for ``xi4``.
        """
        q = _vec(q, 4, "q")
        dq = _vec(dq, 4, "dq")
        ddq = _vec(ddq, 4, "ddq")
        D = self._k.mass_matrix(q, self._p)
        Cm = self._k.coriolis_matrix(q, dq, self._p)
        _, dG1, HG1 = self.gravity.all(q)
        phi, dphi, ddphi = self.knees.evaluate(q[1])
        out = np.empty(8)
        out[0] = dq[0] + self.F_prime(q[1]) * dq[1]
        out[1] = D[0] @ ddq + (Cm + Cm.T)[0] @ dq
        out[2] = -dG1 @ dq
        out[3] = -dG1 @ ddq - dq @ HG1 @ dq
        out[4] = dq[2] - dphi[0] * dq[1]
        out[5] = ddq[2] - dphi[0] * ddq[1] - ddphi[0] * dq[1] ** 2
        out[6] = dq[3] - dphi[1] * dq[1]
        out[7] = ddq[3] - dphi[1] * ddq[1] - ddphi[1] * dq[1] ** 2
        return out

    # ------------------------------------------------------------------ linearizing output and torque

    def decompose(self, q, dq):
        """The pieces of (4.21)-(4.23) at ``(q, dq)`` (no input checks; arrays of float64).

        Returns
        -------
        beta : ndarray (3, 3)
        alpha : ndarray (3,)
        schur_D : ndarray (3, 3)
            ``Dbarbar`` of (4.22), the Schur complement.
        schur_h : ndarray (3,)
            ``Cbarbar dq + Gbarbar``.
        """
        D = self._k.mass_matrix(q, self._p)
        h = self._k.bias(q, dq, self._p)
        _, dG1, HG1 = self.gravity.all(q)
        phi, dphi, ddphi = self.knees.evaluate(q[1])
        d11 = D[0, 0]
        d1a = D[0, 1:]
        beta = np.zeros((3, 3))
        beta[0] = -(dG1[1:] - dG1[0] * d1a / d11)
        beta[1] = (-dphi[0], 1.0, 0.0)
        beta[2] = (-dphi[1], 0.0, 1.0)
        alpha = np.array([dG1[0] * h[0] / d11 - dq @ HG1 @ dq,
                          -ddphi[0] * dq[1] ** 2,
                          -ddphi[1] * dq[1] ** 2])
        schur_D = D[1:, 1:] - np.outer(d1a, d1a) / d11
        schur_h = h[1:] - d1a * h[0] / d11
        return beta, alpha, schur_D, schur_h

    def decoupling(self, q) -> float:
        """``det beta(q)`` of (4.21) [N m/rad]: where it vanishes the output ``xi4`` cannot be controlled."""
        q = _vec(q, 4, "q")
        beta, _, _, _ = self.decompose(q, np.zeros(4))
        # beta = [[b1, b2, b3], [-Phi3', 1, 0], [-Phi4', 0, 1]]: det = b1 + b2 Phi3' + b3 Phi4'
        return float(beta[0, 0] - beta[0, 1] * beta[1, 0] - beta[0, 2] * beta[2, 0])

    def torque(self, q, dq, w) -> np.ndarray:
        """Motor torques ``(tau2, tau3, tau4)`` realizing ``w = (w2, w3, w4)`` (thesis 4.23, corrected), (3,) [N m]."""
        q = _vec(q, 4, "q")
        dq = _vec(dq, 4, "dq")
        w = _vec(w, 3, "w")
        beta, alpha, sD, sh = self.decompose(q, dq)
        return sD @ np.linalg.solve(beta, w - alpha) + sh

    def output(self, q, dq, ddq) -> np.ndarray:
        """``w = beta ddq_a + alpha`` (4.21) for an acceleration that satisfies row 1 of the dynamics, (3,)."""
        q = _vec(q, 4, "q")
        dq = _vec(dq, 4, "dq")
        ddq = _vec(ddq, 4, "ddq")
        beta, alpha, _, _ = self.decompose(q, dq)
        return beta @ ddq[1:] + alpha

    # ------------------------------------------------------------------ the generalized Acrobot (on the manifold)

    def acrobot_terms(self, q1, q2):
        """On the knee manifold at ``(q1, q2)``: ``xi3``, its gradient ``(dxi3/dq1, dxi3/dq2)``, ``d11bar``, ``d12bar``.

        ``xi3bar(q1, q2) = -G1(q1, q2, Phi3bar(q2), Phi4bar(q2))``; the
        ``q2``-derivative includes the knees' motion.
        """
        q = self.manifold_posture(q1, q2)
        G1, dG1, _ = self.gravity.all(q)
        _, dphi, _ = self.knees.evaluate(q2)
        grad = -np.array([dG1[0], dG1[1] + dG1[2] * dphi[0] + dG1[3] * dphi[1]])
        d11, d12 = self.dbar(q2)
        return -G1, grad, d11, d12

    def velocity_map(self, q1, q2) -> np.ndarray:
        """``N`` with ``(xi2, xi4) = N (dq1, dq2)`` on the knee manifold, (2, 2)."""
        _, grad, d11, d12 = self.acrobot_terms(q1, q2)
        return np.array([[d11, d12], grad])

    def posture_from_xi(self, xi1: float, xi3: float, guess, tol: float = 1e-13, maxiter: int = 30):
        """Solve ``xi1(q1, q2) = xi1``, ``xi3bar(q1, q2) = xi3`` for ``(q1, q2)`` by Newton from ``guess``.

        Raises
        ------
        ParameterError
            No convergence (the map is singular near the solution).
        """
        q1, q2 = (float(v) for v in guess)
        for _ in range(maxiter):
            x3, grad, d11, d12 = self.acrobot_terms(q1, q2)
            r = np.array([q1 + self.F(q2) - xi1, x3 - xi3])
            J = np.array([[1.0, d12 / d11], grad])
            step = np.linalg.solve(J, r)
            q1 -= step[0]
            q2 -= step[1]
            if abs(step).max() < tol:
                return q1, q2
        raise ParameterError(f"posture_from_xi: no convergence for xi1 = {xi1!r}, xi3 = {xi3!r} from {tuple(guess)!r}")
