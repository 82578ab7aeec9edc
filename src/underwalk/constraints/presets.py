"""The constraint sets of the thesis, as printed (chapter 4), by function and by name.

All 4-link presets are in the thesis's chapter-4 coordinates
(:data:`underwalk.model.chain.THESIS_FOUR_LINK`): phase ``q1`` (index 0,
stance shank from the vertical), constraints on ``q2`` hip (1), ``q3``
stance knee (2), ``q4`` swing knee (3); angles in rad.

==================  ===================================================  =====================
name                constraints                                          domain of q1 [rad]
==================  ===================================================  =====================
``acrobot``         4.1.1 (4.10)-(4.11): Phi2 line 3.5 -> 2.7, knees 0    [-0.2, 0.2]
``acrobot-2link``   the same Phi2 alone, for the 2-link Acrobot           [-0.2, 0.2]
``regression``      4.2.1 (4.24)-(4.26): degree 6 / 5 / 5 polynomials     [-0.15, 0.35]
``lagrange``        4.2.2 (4.28)-(4.30): Lagrange with 2 / 3 / 4 points   [-0.1213, 0.3390]
``lagrange4``       4.2.3 (4.31), (4.32), (4.30): 4 / 4 / 4 points        [-0.1213, 0.3390]
==================  ===================================================  =====================

Typos fixed (``../shared/notes/thesis-notes.md`` section 3): (4.31)-(4.32)
print garbled node subscripts (``q_122``, ``q_12``, ``q_2n22``, a misplaced
parenthesis); the nodes used here are those the text lists. 4.2.2 calls
``q1i = -0.1213`` an "initial velocity": it is the initial angle.
"""

from __future__ import annotations

from types import MappingProxyType

from ..errors import ParameterError
from .cset import ConstraintSet
from .lagrange import Lagrange
from .polynomial import Constant, Polynomial

__all__ = ["acrobot", "acrobot_2link", "regression", "lagrange", "lagrange4", "preset", "PRESETS"]

#: Start and end phase of the step of 4.2.2-4.2.3 [rad].
Q1_START, Q1_END = -0.1213, 0.3390


def _acrobot_phi2() -> Lagrange:
    return Lagrange([(-0.2, 3.5), (0.2, 2.7)], label="Phi2, thesis (4.10)-(4.11)")


def acrobot() -> ConstraintSet:
    """The acrobot-like test of thesis 4.1.1: knee-less 4-link walker.

    ``Phi2`` is the line (4.10)-(4.11) from ``q2 = 3.5`` at ``q1 = -0.2`` to
    ``q2 = 2.7`` at ``q1 = 0.2``; ``Phi3 = Phi4 = 0`` (locked knees).
    Thesis initial state: ``q = (-0.2, 3.5, 0, 0)``, ``dq = (1, -3, 0, 0)``.
    """
    return ConstraintSet(
        {1: _acrobot_phi2(), 2: Constant(0.0, label="Phi3 = 0 (4.1.1)"), 3: Constant(0.0, label="Phi4 = 0 (4.1.1)")},
        name="acrobot",
        description="thesis 4.1.1, eq. (4.10)-(4.11): q2 linear from 3.5 at q1 = -0.2 to 2.7 at q1 = 0.2; "
                    "knees locked, q3 = q4 = 0",
    )


def acrobot_2link() -> ConstraintSet:
    """The single constraint ``q2 = Phi2(q1)`` of (4.10)-(4.11) for a 2-link Acrobot, ``n = 2``."""
    return ConstraintSet(
        {1: _acrobot_phi2()},
        name="acrobot-2link",
        description="thesis 4.1.1, eq. (4.10)-(4.11) on a 2-link Acrobot: q2 linear from 3.5 at q1 = -0.2 "
                    "to 2.7 at q1 = 0.2",
    )


def regression() -> ConstraintSet:
    """The regression constraints (4.24)-(4.26) of thesis 4.2.1, coefficients as printed.

    Domain ``q1`` in [-0.15, 0.35] as printed. Thesis initial state (4.27):
    ``q = (-0.1213, 3.5612, -0.1812, 0.2188)``,
    ``dq = (dq1, -7.9128, 4.8934, 4.8934)``.
    """
    dom = (-0.15, 0.35)
    phi2 = Polynomial([-2733.1, 1837.2, -228.04, -72.828, 19.186, -2.2207, 2.9859], dom,
                      order="descending", label="Phi2, thesis (4.24)")
    phi3 = Polynomial([78.943, -94.443, 41.297, -6.4298, -0.40561, -0.039581], dom,
                      order="descending", label="Phi3, thesis (4.25)")
    phi4 = Polynomial([78.943, -94.443, 41.297, -6.4298, -0.40561, 0.36042], dom,
                      order="descending", label="Phi4, thesis (4.26)")
    return ConstraintSet(
        {1: phi2, 2: phi3, 3: phi4},
        name="regression",
        description="thesis 4.2.1, eq. (4.24)-(4.26): least-squares polynomials (degree 6, 5, 5) fitted to the "
                    "Acrobot-embedding trajectories of 4.1.2; q1 in [-0.15, 0.35]",
    )


def _lagrange_phi4() -> Lagrange:
    return Lagrange([(Q1_START, 0.2), (0.0, 0.3525), (0.15, 0.25), (Q1_END, 0.2)],
                    label="Phi4, thesis (4.30)")


def lagrange() -> ConstraintSet:
    """The simple Lagrange constraints (4.28)-(4.30) of thesis 4.2.2 (2, 3 and 4 points).

    Start posture ``(-0.1213, 3.6025, -0.2, 0.2)``, end posture
    ``(0.3390, 2.6787, -0.2, 0.2)``. The thesis saw the swing foot go under
    the ground in mid-step (figure 4.19); :func:`~underwalk.constraints.checks.check`
    finds it without simulating.
    """
    phi2 = Lagrange([(Q1_START, 3.6025), (Q1_END, 2.6787)], label="Phi2, thesis (4.28)")
    phi3 = Lagrange([(Q1_START, -0.2), (0.0, -0.0475), (Q1_END, -0.2)], label="Phi3, thesis (4.29)")
    return ConstraintSet(
        {1: phi2, 2: phi3, 3: _lagrange_phi4()},
        name="lagrange",
        description="thesis 4.2.2, eq. (4.28)-(4.30): Lagrange polynomials through 2, 3 and 4 points; "
                    "q1 from -0.1213 to 0.3390",
    )


def lagrange4() -> ConstraintSet:
    """The 4-point Lagrange constraints of thesis 4.2.3: (4.31), (4.32) and Phi4 of (4.30)."""
    phi2 = Lagrange([(Q1_START, 3.6025), (0.0, 3.0), (0.2, 2.8), (Q1_END, 2.6787)], label="Phi2, thesis (4.31)")
    phi3 = Lagrange([(Q1_START, -0.2), (0.0, -0.0475), (0.15, -0.15), (Q1_END, -0.2)], label="Phi3, thesis (4.32)")
    return ConstraintSet(
        {1: phi2, 2: phi3, 3: _lagrange_phi4()},
        name="lagrange4",
        description="thesis 4.2.3, eq. (4.31), (4.32) and Phi4 of (4.30): Lagrange polynomials through 4 points "
                    "each; q1 from -0.1213 to 0.3390",
    )


#: Preset name -> function that builds it (read-only).
PRESETS = MappingProxyType({
    "acrobot": acrobot,
    "acrobot-2link": acrobot_2link,
    "regression": regression,
    "lagrange": lagrange,
    "lagrange4": lagrange4,
})


def preset(name: str) -> ConstraintSet:
    """A thesis constraint set by name (one of :data:`PRESETS`; case and ``_``/``-`` ignored).

    Raises
    ------
    ParameterError
        Unknown name; the message lists the choices.
    """
    key = str(name).strip().lower().replace("_", "-")
    if key not in PRESETS:
        raise ParameterError(f"unknown constraint preset {name!r}: choose one of {', '.join(PRESETS)}")
    return PRESETS[key]()
