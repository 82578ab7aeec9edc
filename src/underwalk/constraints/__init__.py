"""Virtual constraints ``q_a = Phi(q1)`` for the walkers (thesis chapter 4).

Constraint functions (each with exact ``phi(q1)``, ``phi.d1``, ``phi.d2``,
``phi.eval3``, ``domain``, ``describe()`` and ``to_ppoly()``):

=======================================  ===============================================
``Polynomial(coefs, domain, order)``     given coefficients (thesis 4.24-4.26)
``fit_polynomial(q1, values, degree)``   least-squares regression (thesis 4.2.1)
``Lagrange(points)``                     interpolating polynomial (4.10, 4.28-4.32)
``Bezier(alpha, q1_start, q1_end)``      Bezier polynomial in normalized phase
``Spline(points, bc_type)``              cubic spline (scipy ``CubicSpline``)
``Constant(value)``                      e.g. locked knees ``q3 = q4 = 0`` (4.1.1)
=======================================  ===============================================

``ConstraintSet`` maps actuated robot-coordinate indices to constraint
functions (phase ``q1`` = index 0), evaluates them together
(``evaluate``, ``posture``, ``state``, ``error``) and packs them for
compiled code (``packed()`` with ``_compiled.eval_packed``).
``preset(name)`` / ``PRESETS``: the thesis's sets ("acrobot",
"acrobot-2link", "regression", "lagrange", "lagrange4"); see
:mod:`underwalk.constraints.presets`. ``check(model, cset, q1_start,
q1_end)`` (:mod:`underwalk.constraints.checks`): foot clearance and
decoupling-term sign changes found before simulating.

Angles are in rad, in robot coordinates (:mod:`underwalk.model.chain`).
"""

from ._base import ConstraintFunction
from .bezier import Bezier
from .checks import CheckReport, check
from .cset import ConstraintSet, Packed
from .lagrange import Lagrange
from .polynomial import Constant, Polynomial, fit_polynomial
from .presets import PRESETS, preset
from .spline import Spline

__all__ = [
    "ConstraintFunction", "Polynomial", "fit_polynomial", "Lagrange", "Bezier", "Spline", "Constant",
    "ConstraintSet", "Packed", "preset", "PRESETS", "check", "CheckReport",
]
