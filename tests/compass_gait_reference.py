"""Independent reference of the passive compass gait on a slope (test reference and benchmark baseline).

Written from the literature, not from underwalk's model: Goswami, Thuilot,
Espiau, "A study of the passive gait of a compass-like biped robot: symmetry
and chaos", IJRR 17(12), 1998; Tedrake, *Underactuated Robotics*, chapter
"Simple models of walking" (the compass gait). Nothing of ``underwalk`` is
imported here.

Coordinates (the textbook's / Drake's): ``q = (st, sw)``, both absolute leg
angles from the vertical of the level world frame. The hip is at
``l (sin st, cos st)`` from the stance toe (``st > 0`` leans the hip down the
slope, toward ``+x``); the swing toe is at ``hip - l (sin sw, cos sw)``. The
ramp descends toward ``+x`` at the angle ``slope``. State ``x = (st, sw, dst, dsw)``.

Continuous phase (Lagrange, point masses ``m`` at ``a`` from the toe = ``b``
from the hip on each leg, ``mh`` at the hip, ``l = a + b``)::

    M(q) ddq + C(q, dq) dq + tau_g(q) = 0
    M = [[(mh + m) l^2 + m a^2,   -m l b cos(st - sw)],
         [-m l b cos(st - sw),     m b^2            ]]
    C dq = [-m l b sin(st - sw) dsw^2,  m l b sin(st - sw) dst^2]
    tau_g = [-(mh l + m a + m l) g sin st,  m b g sin sw]

Heel strike: the swing toe's height above the ramp is
``l (cos(st - slope) - cos(sw - slope))``; it vanishes on ``st = sw`` (the toe
passes the stance toe, ignored as in every implementation) and on
``st + sw = 2 slope`` (the isosceles triangle with the ramp, the strike). The
event function ``max(2 slope - st - sw, sw - st)`` is positive while the toe is
above the ramp or behind, and crosses zero only at a strike with the swing leg
ahead.

Impact (Goswami 1998 eq. 3-4): plastic, instantaneous, no slip; conservation of
the whole walker's angular momentum about the impacting toe and of the
trailing leg's about the hip gives ``Q+ (dst+, dsw+) = Q- (dst-, dsw-)`` with,
``c = cos(st - sw)`` (angles are unchanged at the impact; the legs swap)::

    Q- = [[m a b - (mh l^2 + 2 m a l) c,   m a b],
          [m a b,                            0  ]]
    Q+ = [[m l b c - m a^2 - (m + mh) l^2,  m b (l c - b)],
          [m l b c,                         -m b^2      ]]

(the textbook's matrices up to the sign of the angular momentum and the order
of the columns). After the impact ``st+ = sw-``, ``sw+ = st-``.

The one-step map goes from a post-impact state to the next post-impact state
(on the section ``st + sw = 2 slope``). Its fixed point is found with
``scipy.optimize.fsolve``; its Jacobian by the variational equations
``dPhi/dt = A(x(t)) Phi`` along the step and the saltation matrix at the
impact (Aizerman-Gantmacher; Leine & Nijmeijer 2004) for the monodromy matrix::

    S = DDelta + (f+ - DDelta f-) grad_g^T / (grad_g . f-)

where ``A`` and ``DDelta`` are taken by complex-step differentiation (exact to
round-off, no difference step to choose).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

__all__ = ["CompassGait", "START"]

#: The textbook's start state (st, sw, dst, dsw) [rad, rad/s] (Underactuated, compass gait example).
START = np.array([0.0, 0.0, 0.4, -2.0])


@dataclass(frozen=True)
class CompassGait:
    """Passive compass gait with Goswami's / Drake's parameters.

    Parameters
    ----------
    m : float
        Leg mass [kg] (point mass at ``a`` from the toe).
    mh : float
        Hip mass [kg].
    a, b : float
        Toe-to-leg-mass and leg-mass-to-hip distances [m]; ``l = a + b``.
    g : float
        Gravity [m/s^2].
    slope : float
        Ramp angle [rad], descending toward ``+x``.
    rtol, atol : float
        ``solve_ivp`` tolerances (DOP853).
    """

    m: float = 5.0
    mh: float = 10.0
    a: float = 0.5
    b: float = 0.5
    g: float = 9.81
    slope: float = 0.0525
    rtol: float = 1e-11
    atol: float = 1e-12
    t_max: float = 5.0

    @property
    def l(self) -> float:  # noqa: E743 (the literature's leg length)
        return self.a + self.b

    # ------------------------------------------------------------------ continuous phase

    def mass_matrix(self, q):
        m, mh, a, b, l = self.m, self.mh, self.a, self.b, self.l
        c = np.cos(q[0] - q[1])
        return np.array([[(mh + m) * l * l + m * a * a, -m * l * b * c],
                         [-m * l * b * c, m * b * b]])

    def bias(self, q, dq):
        """``C dq + tau_g``, (2,)."""
        m, mh, a, b, l, g = self.m, self.mh, self.a, self.b, self.l, self.g
        s = np.sin(q[0] - q[1])
        return np.array([-m * l * b * s * dq[1] ** 2 - (mh * l + m * a + m * l) * g * np.sin(q[0]),
                         m * l * b * s * dq[0] ** 2 + m * b * g * np.sin(q[1])])

    def rhs(self, t, x):
        """``dx/dt`` (complex-safe: explicit 2x2 inverse)."""
        M = self.mass_matrix(x[:2])
        h = self.bias(x[:2], x[2:])
        det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
        dd0 = (-M[1, 1] * h[0] + M[0, 1] * h[1]) / det
        dd1 = (M[1, 0] * h[0] - M[0, 0] * h[1]) / det
        return np.array([x[2], x[3], dd0, dd1])

    def energy(self, x) -> float:
        """Kinetic + potential energy [J], potential zero at the stance toe's height."""
        m, mh, a, b, l, g = self.m, self.mh, self.a, self.b, self.l, self.g
        q, dq = x[:2], x[2:]
        K = 0.5 * dq @ self.mass_matrix(q) @ dq
        P = g * ((m * a + mh * l + m * l) * math.cos(q[0]) - m * b * math.cos(q[1]))
        return float(K + P)

    def swing_height(self, q) -> float:
        """Height of the swing toe above the ramp [m]."""
        return self.l * (math.cos(q[0] - self.slope) - math.cos(q[1] - self.slope))

    def guard(self, x) -> float:
        """Strike event: ``max(2 slope - st - sw, sw - st)`` [rad], zero-crossing downward at heel strike."""
        return max(2.0 * self.slope - x[0] - x[1], x[1] - x[0])

    # ------------------------------------------------------------------ impact

    def impact(self, x):
        """Post-impact, relabeled state from the pre-impact state (complex-safe)."""
        m, mh, a, b, l = self.m, self.mh, self.a, self.b, self.l
        c = np.cos(x[0] - x[1])
        Qm = np.array([[m * a * b - (mh * l * l + 2 * m * a * l) * c, m * a * b],
                       [m * a * b, 0.0 * c]])
        Qp = np.array([[m * l * b * c - m * a * a - (m + mh) * l * l, m * b * (l * c - b)],
                       [m * l * b * c, -m * b * b + 0.0 * c]])
        r = Qm @ x[2:]
        det = Qp[0, 0] * Qp[1, 1] - Qp[0, 1] * Qp[1, 0]
        w1 = (Qp[1, 1] * r[0] - Qp[0, 1] * r[1]) / det
        w2 = (-Qp[1, 0] * r[0] + Qp[0, 0] * r[1]) / det
        return np.array([x[1], x[0], w1, w2])

    # ------------------------------------------------------------------ one step

    def _events(self):
        def strike(t, x):
            return self.guard(x)
        strike.terminal = True
        strike.direction = -1

        def fall(t, x):  # the hip reaches the ramp's level: the walker has fallen
            return math.cos(x[0] - self.slope)
        fall.terminal = True
        fall.direction = -1
        return [strike, fall]

    def step(self, x):
        """One step from a post-impact state.

        Returns
        -------
        x_next : ndarray, shape (4,)
            The next post-impact (relabeled) state.
        status : str
            ``"ok"``, ``"fell"`` (hip down to the ramp), ``"trip"`` (the swing toe goes under the
            ramp as the legs cross) or ``"no_strike"`` (no strike within ``t_max``).
        metrics : dict
            ``period`` [s], ``step_length`` (toe to toe along the ramp) [m], ``speed`` [m/s].
        """
        x = np.asarray(x, dtype=float)
        sol = solve_ivp(self.rhs, (0.0, self.t_max), x, method="DOP853", rtol=self.rtol, atol=self.atol,
                        events=self._events())
        if sol.t_events[1].size:
            return sol.y[:, -1], "fell", {}
        if not sol.t_events[0].size:
            return sol.y[:, -1], "no_strike", {}
        t = float(sol.t_events[0][0])
        xm = sol.y_events[0][0]
        if 2.0 * self.slope - xm[0] - xm[1] < -1e-9:
            # the guard fired on its st = sw branch: the legs cross with the hip past the ramp
            # normal, so the swing toe passes under the ramp (a trip, not a step)
            return xm, "trip", {}
        length = 2.0 * self.l * abs(math.sin(0.5 * (xm[0] - xm[1])))
        return self.impact(xm), "ok", {"period": t, "step_length": length, "speed": length / t}

    def walk(self, x, steps: int):
        """Up to ``steps`` steps; returns the post-impact states (k+1, 4) and the last status."""
        xs = [np.asarray(x, dtype=float)]
        status = "ok"
        for _ in range(int(steps)):
            xn, status, _ = self.step(xs[-1])
            if status != "ok":
                break
            xs.append(xn)
        return np.array(xs), status

    # ------------------------------------------------------------------ fixed point (fsolve)

    def lift(self, y):
        """Section coordinates ``(sw, dst, dsw)`` -> post-impact state, ``st = 2 slope - sw``."""
        return np.array([2.0 * self.slope - y[0], y[0], y[1], y[2]])

    def fixed_point(self, x0=START):
        """Period-one gait by ``fsolve`` on the section coordinates ``(sw, dst, dsw)``.

        ``x0`` off the section (the textbook start) is first mapped onto it by one step.
        Returns ``(x*, info)`` with ``info`` fsolve's ``ier`` and message.
        """
        x0 = np.asarray(x0, dtype=float)
        if abs(x0[0] + x0[1] - 2.0 * self.slope) > 1e-12:
            x0, status, _ = self.step(x0)
            if status != "ok":
                raise RuntimeError(f"the start state {x0} does not reach a strike ({status})")

        def F(y):
            xn, status, _ = self.step(self.lift(y))
            if status != "ok":
                return np.full(3, 1e3)
            return xn[1:] - y

        y, info, ier, msg = fsolve(F, x0[1:], xtol=1e-13, full_output=True)
        return self.lift(y), {"ier": int(ier), "message": msg, "nfev": int(info["nfev"])}

    # ------------------------------------------------------------------ Jacobian (variational + saltation)

    def _A(self, x):
        """``df/dx`` (4, 4) by complex step (exact to round-off)."""
        h = 1e-30
        A = np.empty((4, 4))
        for j in range(4):
            xc = x.astype(complex)
            xc[j] += 1j * h
            A[:, j] = self.rhs(0.0, xc).imag / h
        return A

    def _Dimpact(self, x):
        h = 1e-30
        D = np.empty((4, 4))
        for j in range(4):
            xc = x.astype(complex)
            xc[j] += 1j * h
            D[:, j] = self.impact(xc).imag / h
        return D

    def _variational(self, x):
        """State and fundamental matrix ``Phi`` (4, 4) at the strike, from the post-impact state ``x``."""
        x = np.asarray(x, dtype=float)

        def rhs(t, z):
            xx = z[:4]
            Phi = z[4:].reshape(4, 4)
            return np.concatenate([self.rhs(t, xx), (self._A(xx) @ Phi).ravel()])

        strike = self._events()[0]

        def ev(t, z):
            return strike(t, z[:4])
        ev.terminal = True
        ev.direction = -1
        sol = solve_ivp(rhs, (0.0, self.t_max), np.concatenate([x, np.eye(4).ravel()]), method="DOP853",
                        rtol=self.rtol, atol=self.atol, events=[ev])
        if not sol.t_events[0].size:
            raise RuntimeError("no strike while integrating the variational equations")
        z = sol.y_events[0][0]
        return z[:4], z[4:].reshape(4, 4)

    #: gradient of the active branch ``2 slope - st - sw`` of the guard at a strike
    _GRAD = np.array([-1.0, -1.0, 0.0, 0.0])

    def monodromy(self, x):
        """Monodromy matrix (4, 4) of the periodic orbit through the post-impact state ``x``.

        ``S Phi(T)`` with the saltation matrix ``S`` (module docstring):
        perturbations compared at equal times. On a periodic orbit it has the
        eigenvalue 1 along the flow; its other eigenvalues are the Poincare
        multipliers.
        """
        xm, Phi = self._variational(x)
        fm = self.rhs(0.0, xm)
        fp = self.rhs(0.0, self.impact(xm))
        D = self._Dimpact(xm)
        g = self._GRAD
        return (D + np.outer(fp - D @ fm, g) / (g @ fm)) @ Phi

    def map_jacobian(self, x):
        """Jacobian (4, 4) of the one-step (Poincare) map ``x+ -> x+_next`` on all of R^4.

        Perturbations compared at the impacts: ``DDelta (I - f- grad_g^T / (grad_g . f-)) Phi(T)``.
        The flow direction at ``x`` goes to zero (a step started later along the
        same orbit ends at the same impact), so one eigenvalue is 0.
        """
        xm, Phi = self._variational(x)
        fm = self.rhs(0.0, xm)
        D = self._Dimpact(xm)
        g = self._GRAD
        return D @ (np.eye(4) - np.outer(fm, g) / (g @ fm)) @ Phi

    def section_jacobian(self, x):
        """Jacobian (3, 3) of the map in the section coordinates ``(sw, dst, dsw)``: ``Pi DP L``."""
        L = np.array([[-1.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
        return self.map_jacobian(x)[1:, :] @ L
