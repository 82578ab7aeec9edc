r"""The knee constraints of the generalized Acrobot: ``q3 = Phi3bar(q2)``, ``q4 = Phi4bar(q2)``.

Thesis 4.1.2 embeds the Acrobot into the 4-link walker by putting the two
knees on virtual constraints of the **hip angle** ``q2`` (not of ``q1``);
the remaining two degrees of freedom ``(q1, q2)`` form the "generalized
Acrobot". The thesis does not print ``Phi3bar``, ``Phi4bar`` (they are in its
reference [9], which could not be read), so they are designed here.

Design (:func:`design_knees`)
-----------------------------
``Phi3bar`` is a polynomial in ``s = q2 - pi`` (legs together at ``s = 0``),
``Phi4bar = Phi3bar + 0.4``, fitted by **equality-constrained least squares**:

* exact: the (4.27) start, ``Phi3bar(3.5612) = -0.1812`` (so
  ``Phi4bar = 0.2188``), with the slope that (4.27)'s velocities imply,
  ``Phi3bar'(3.5612) = dq3 / dq2 = 4.8934 / (-7.9128) = -0.61842``; and the end
  posture's knee, ``Phi3bar(2.6787) = -0.2`` (``Phi4bar = 0.2``), the end
  posture of thesis 4.2.2-4.2.3 that the issue names as the step's target;
* least squares: the ``(q2, q3)`` curve that the thesis's regression
  constraints (4.24)-(4.25) trace when ``q1`` is eliminated between them
  (``Phi2`` of (4.24) is strictly decreasing, so the elimination is well
  defined), sampled over ``q1`` in [-0.1213, 0.339]. These regressions were
  fitted to [9]'s own trajectory, so this is the closest available
  reconstruction of [9]'s knee shape (notes ``walker-literature.md`` section 4
  give the unconstrained version of this fit as the fallback).
* ``q4 - q3 = 0.4`` exactly: the thesis's (4.25) and (4.26) differ only in
  the constant, 0.36042 - (-0.039581) = 0.40000, and (4.27) has
  ``dq3 = dq4``. It also makes the swing knee's start value 0.2188.

With the default degree 4 the result is (coefficients in powers of ``s``)
about ``-0.0251 + 0.0573 s - 1.177 s^2 - 0.305 s^3 + 1.602 s^4``: the stance
knee straightens to -0.024 rad near ``q2 = 3.17`` (mid-step) while the swing
knee flexes to 0.376 rad, which lifts the swing foot; the fit residual to the
regression curve is at most 0.026 rad. Ground clearance is not a property
of the knees alone (it depends on ``q1`` too); it is checked along the
reference trajectory (:mod:`underwalk.embedding.reference`) and reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..constraints import ConstraintFunction, Polynomial
from ..constraints.presets import regression
from ..errors import ParameterError

__all__ = ["KneeConstraints", "design_knees", "START_POSTURE", "END_POSTURE", "START_VELOCITY"]

#: Thesis (4.27): the initial posture ``q = (q1, q2, q3, q4)`` [rad].
START_POSTURE = (-0.1213, 3.5612, -0.1812, 0.2188)
#: Thesis (4.27): ``(dq2, dq3, dq4)`` [rad/s] (``dq1`` is free there).
START_VELOCITY = (-7.9128, 4.8934, 4.8934)
#: End posture of the step (thesis 4.2.2-4.2.3, the issue's ``target_end``) [rad].
END_POSTURE = (0.3390, 2.6787, -0.2, 0.2)


@dataclass(frozen=True)
class KneeConstraints:
    """``q3 = Phi3bar(q2)``, ``q4 = Phi4bar(q2)``: the knees as functions of the hip angle.

    Attributes
    ----------
    phi3, phi4 : ConstraintFunction
        Functions of ``q2`` [rad -> rad] with exact first and second
        derivatives (the constraint classes name their argument ``q1``; here it
        is the hip angle).
    description : str
        How they were made.
    """

    phi3: ConstraintFunction
    phi4: ConstraintFunction
    description: str = ""

    def __post_init__(self) -> None:
        for name in ("phi3", "phi4"):
            if not isinstance(getattr(self, name), ConstraintFunction):
                raise ParameterError(f"KneeConstraints.{name} = {getattr(self, name)!r}: must be a ConstraintFunction")

    def evaluate(self, q2):
        """``(Phi, Phi', Phi'')`` of both knees at hip angle ``q2``: three arrays of shape (2,) (or (2, N))."""
        f3 = self.phi3.eval3(q2)
        f4 = self.phi4.eval3(q2)
        return tuple(np.array([a, b]) for a, b in zip(f3, f4))

    def posture(self, q1, q2) -> np.ndarray:
        """The 4-link posture ``(q1, q2, Phi3bar(q2), Phi4bar(q2))`` on the knee manifold, (4,) [rad]."""
        return np.array([float(q1), float(q2), float(self.phi3(q2)), float(self.phi4(q2))])

    def state(self, q1, q2, dq1, dq2):
        """``(q, dq)`` on the knee manifold: ``dq3 = Phi3bar' dq2``, ``dq4 = Phi4bar' dq2``."""
        q = self.posture(q1, q2)
        dq = np.array([float(dq1), float(dq2), float(self.phi3.d1(q2)) * dq2, float(self.phi4.d1(q2)) * dq2])
        return q, dq

    def packed(self):
        """``(breaks, nbreaks, coefs)``: both functions as padded ppoly arrays for compiled code.

        Same layout as :meth:`underwalk.constraints.ConstraintSet.packed`
        (row 0 ``Phi3bar``, row 1 ``Phi4bar``), evaluated by
        :func:`underwalk.constraints._compiled.eval_packed` at ``q2``.
        """
        forms = [self.phi3.to_ppoly(), self.phi4.to_ppoly()]
        B = max(b.size for b, _ in forms)
        order = max(c.shape[1] for _, c in forms)
        breaks = np.empty((2, B))
        nbreaks = np.empty(2, dtype=np.int64)
        coefs = np.zeros((2, B - 1, order))
        for i, (b, c) in enumerate(forms):
            nbreaks[i] = b.size
            breaks[i, : b.size] = b
            breaks[i, b.size:] = b[-1]
            coefs[i, : c.shape[0], : c.shape[1]] = c
        return np.ascontiguousarray(breaks), nbreaks, np.ascontiguousarray(coefs)

    def describe(self) -> str:
        """The design sentence and both functions (as polynomials in ``s = q2 - pi`` where they are)."""
        lines = [self.description]
        for name, f in (("Phi3bar", self.phi3), ("Phi4bar", self.phi4)):
            if isinstance(f, Polynomial) and f.coefs_scaled[1] == math.pi and f.coefs_scaled[2] == 1.0:
                c = f.coefs_scaled[0]
                terms = " ".join(f"{v:+.5g} s^{j}" if j else f"{v:.5g}" for j, v in enumerate(c))
                lines.append(f"  {name}(q2) = {terms},  s = q2 - pi;  domain q2 in"
                             f" [{f.domain[0]:.4f}, {f.domain[1]:.4f}] rad (extrapolated outside)")
            else:
                lines.append(f"  {name}: {f.describe()}")
        return "\n".join(lines)


def _regression_curve(q1_lo: float, q1_hi: float, n: int = 400):
    """The ``(q2, q3)`` curve traced by the thesis's (4.24)-(4.25) for ``q1`` in [q1_lo, q1_hi]."""
    reg = regression()
    q1 = np.linspace(q1_lo, q1_hi, n)
    return reg[1](q1), reg[2](q1)


def design_knees(*, degree: int = 4, start=START_POSTURE, start_velocity=START_VELOCITY, end=END_POSTURE,
                 data_q1=(-0.1213, 0.339)) -> KneeConstraints:
    """Design ``Phi3bar(q2)``, ``Phi4bar(q2) = Phi3bar(q2) + offset`` (module docstring).

    Parameters
    ----------
    degree : int, keyword-only
        Degree of ``Phi3bar`` in ``s = q2 - pi``; at least 3 (three equality
        conditions leave ``degree - 2`` coefficients to the least squares).
    start : sequence of 4 float
        Start posture [rad]; ``Phi3bar(start[1]) = start[2]`` and the offset is
        ``start[3] - start[2]`` (0.4 for (4.27)).
    start_velocity : sequence of 3 float
        ``(dq2, dq3, dq4)`` at the start [rad/s]; the start slope is
        ``dq3 / dq2``. ``dq4`` must equal ``dq3`` (the offset is constant).
    end : sequence of 4 float
        End posture [rad]; ``Phi3bar(end[1]) = end[2]``; ``end[3] - end[2]``
        must equal the offset.
    data_q1 : (float, float)
        The ``q1`` range over which the regression curve (4.24)-(4.25) is
        sampled for the least squares [rad].

    Returns
    -------
    KneeConstraints
    """
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 3:
        raise ParameterError(f"degree = {degree!r}: must be an integer >= 3")
    start = np.asarray(start, dtype=float)
    end = np.asarray(end, dtype=float)
    dq2, dq3, dq4 = (float(v) for v in start_velocity)
    offset = float(start[3] - start[2])
    if abs((end[3] - end[2]) - offset) > 1e-9:
        raise ParameterError(f"end posture knees differ by {end[3] - end[2]:.6g} but the start's by {offset:.6g}:"
                             " Phi4bar = Phi3bar + offset needs the same difference")
    if abs(dq3 - dq4) > 1e-9 or dq2 == 0.0:
        raise ParameterError(f"start_velocity = {tuple(start_velocity)!r}: needs dq3 = dq4 and dq2 != 0")
    slope = dq3 / dq2
    s0, s1 = start[1] - math.pi, end[1] - math.pi
    q2d, q3d = _regression_curve(*data_q1)
    s = q2d - math.pi
    d = int(degree)
    k = np.arange(d + 1)
    V = s[:, None] ** k
    A = np.array([s0 ** k, np.r_[0.0, k[1:] * s0 ** (k[1:] - 1)], s1 ** k])
    b = np.array([start[2], slope, end[2]])
    kkt = np.block([[2 * V.T @ V, A.T], [A, np.zeros((3, 3))]])
    c = np.linalg.solve(kkt, np.r_[2 * V.T @ q3d, b])[: d + 1]
    resid = float(np.abs(V @ c - q3d).max())
    dom = (float(min(s0, s1) + math.pi), float(max(s0, s1) + math.pi))
    c4 = c.copy()
    c4[0] += offset
    phi3 = Polynomial(c, dom, center=math.pi, label="Phi3bar(q2), stance knee (designed)")
    phi4 = Polynomial(c4, dom, center=math.pi, label=f"Phi4bar(q2) = Phi3bar(q2) + {offset:.4g}, swing knee")
    desc = (f"knee constraints of the generalized Acrobot: degree-{d} polynomial in s = q2 - pi, "
            f"Phi3bar({start[1]:.4f}) = {start[2]:.4f} with slope {slope:.5f} (4.27), "
            f"Phi3bar({end[1]:.4f}) = {end[2]:.4f} (end posture), least squares to the (q2, q3) curve of "
            f"(4.24)-(4.25) over q1 in [{data_q1[0]:g}, {data_q1[1]:g}] (max residual {resid:.3g} rad); "
            f"Phi4bar = Phi3bar + {offset:.4g}")
    return KneeConstraints(phi3, phi4, desc)
