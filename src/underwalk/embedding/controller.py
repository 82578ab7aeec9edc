r"""The Acrobot-embedding controller: reference + feedback + torque law (thesis 4.14-4.23).

At time ``t`` and state ``(q, dq)``::

    e  = xi_(1..4)(q, dq) - xi_ref(t)                         Acrobot-part tracking error (4.14)
    w2 = w_ref - K(t) e           (w_ref = 0)                  time-varying LQR (feedback.py)
    w3 = -Kp xi5 - Kd xi6,  w4 = -Kp xi7 - Kd xi8               knee loops (4.18), (4.20)
    tau = Dbarbar beta^-1 (w - alpha) + Cbarbar dq + Gbarbar    (4.23), corrected (coordinates.py)

The controller uses its own model (``coords.model``); the plant it drives
may be another one of the same structure (model mismatch).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .coordinates import EmbeddingCoordinates
from .feedback import KneeGains, TrackingFeedback
from .reference import Reference

__all__ = ["EmbeddingController", "ControlTerms"]


@dataclass(frozen=True)
class ControlTerms:
    """Everything the controller computed at one instant.

    Attributes
    ----------
    tau : ndarray (3,)
        Motor torques ``(tau2, tau3, tau4)`` [N m].
    xi : ndarray (8,)
        ``xi1 .. xi8`` of the state.
    xi_ref : ndarray (4,)
        ``xi1_ref .. xi4_ref``.
    w : ndarray (3,)
        ``(w2, w3, w4)``.
    det_beta : float
        ``det beta`` of (4.21) [N m/rad]; the law is singular where it vanishes.
    """

    tau: np.ndarray
    xi: np.ndarray
    xi_ref: np.ndarray
    w: np.ndarray
    det_beta: float

    @property
    def error(self) -> np.ndarray:
        """``e = xi_(1..4) - xi_ref`` (4,)."""
        return self.xi[:4] - self.xi_ref


class EmbeddingController:
    """``tau(t, q, dq)`` of the Acrobot embedding (module docstring).

    Parameters
    ----------
    coords : EmbeddingCoordinates
    reference : Reference
    feedback : TrackingFeedback
    knee_gains : KneeGains
    """

    def __init__(self, coords: EmbeddingCoordinates, reference: Reference, feedback: TrackingFeedback,
                 knee_gains: KneeGains = KneeGains()):  # noqa: B008 (frozen, immutable)
        self.coords = coords
        self.reference = reference
        self.feedback = feedback
        self.knee_gains = knee_gains

    @property
    def model(self):
        return self.coords.model

    def compiled_args(self) -> tuple:
        """The table arguments of the compiled ``control`` / ``closed_loop_rhs`` after ``(t, x, p)``."""
        tb = self.coords.tables
        ref, cx1 = self.reference.tables
        fb = self.feedback
        return (tb["br"], tb["nbr"], tb["cf"], tb["gb"], tb["gg"], tb["inv"], tb["order"], tb["cheb_t"],
                tb["lo"], tb["hi"], ref, cx1, np.ascontiguousarray(fb._grid), np.ascontiguousarray(fb._K),
                np.array([self.knee_gains.kp, self.knee_gains.kd]))

    def terms_compiled(self, t: float, x: np.ndarray) -> ControlTerms:
        """:meth:`terms` by the compiled kernel (what the simulation uses); ``x = [q, dq]``."""
        tau = np.empty(3)
        xi = np.empty(8)
        xr = np.empty(4)
        w = np.empty(3)
        det = self.coords.kernels.control(float(t), np.ascontiguousarray(x, dtype=float), self.model.p,
                                          *self.compiled_args(), tau, xi, xr, w)
        return ControlTerms(tau, xi, xr, w, float(det))

    def terms(self, t: float, q: np.ndarray, dq: np.ndarray) -> ControlTerms:
        """All intermediate quantities at ``(t, q, dq)`` (no input checks)."""
        c = self.coords
        xi = c._xi(q, dq)
        xr = self.reference.xi(t)
        e = xi[:4] - xr
        kg = self.knee_gains
        w = np.array([-self.feedback.gain(t) @ e,
                      -kg.kp * xi[4] - kg.kd * xi[5],
                      -kg.kp * xi[6] - kg.kd * xi[7]])
        beta, alpha, sD, sh = c.decompose(q, dq)
        det = beta[0, 0] - beta[0, 1] * beta[1, 0] - beta[0, 2] * beta[2, 0]
        with np.errstate(all="ignore"):
            try:
                ddqa = np.linalg.solve(beta, w - alpha)
            except np.linalg.LinAlgError:
                ddqa = np.full(3, np.nan)
        tau = sD @ ddqa + sh
        return ControlTerms(tau, xi, xr, w, float(det))

    def __call__(self, t: float, q, dq) -> np.ndarray:
        """Torques ``(tau2, tau3, tau4)`` [N m]."""
        return self.terms(float(t), np.asarray(q, dtype=float), np.asarray(dq, dtype=float)).tau
