"""The virtual-constraint controller: exact feedback linearization (thesis 4.3-4.9).

Every actuated coordinate ``q_a`` is driven onto a function of the phase
variable, ``q_a = Phi_a(theta)``, with error dynamics
``e'' + k2 e' + k1 e = 0`` for ``e_a = q_a - Phi_a(theta)``. The phase variable
is any linear combination of the coordinates, ``theta = c . q`` (thesis: q1;
HZD walkers: the stance-leg angle), with ``c_u != 0`` for the unactuated
coordinate ``u``. The law and its derivation are written out in
``underwalk/control/_vc_template.py``; for ``c = e_u`` it is the thesis's (4.9)
operation for operation.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from .base import HERE, Controller

__all__ = ["VirtualConstraintController", "phase_vector"]


def phase_vector(model, constraints, phase=None) -> np.ndarray:
    """The phase weights ``c`` (n,) with ``theta = c . q``.

    ``phase=None`` takes the constraint set's phase coordinate
    (``ConstraintSet.phase_index``); an int names a coordinate; an array gives
    the weights. The unactuated coordinate must have a nonzero weight.
    """
    n = model.n
    if phase is None:
        phase = getattr(constraints, "phase_index", 0)
    if isinstance(phase, (int, np.integer)) and not isinstance(phase, bool):
        if not 0 <= int(phase) < n:
            raise ParameterError(f"phase = {phase!r}: a coordinate index 0..{n - 1}")
        c = np.zeros(n)
        c[int(phase)] = 1.0
    else:
        try:
            c = np.array(phase, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise ParameterError(f"phase = {phase!r}: an int or {n} weights") from None
        if c.shape != (n,) or not all(map(math.isfinite, c.tolist())):
            raise ParameterError(f"phase = {phase!r}: must be {n} finite weights (theta = c . q)")
    u = unactuated_index(model, constraints)
    if c[u] == 0.0:
        raise ParameterError(f"phase weights {c.tolist()}: the unactuated coordinate {model.coords.names[u]}"
                             " must have a nonzero weight")
    return c


def unactuated_index(model, constraints) -> int:
    idx = set(int(i) for i in constraints.indices)
    rest = [i for i in range(model.n) if i not in idx]
    if len(rest) != 1:
        raise ParameterError(f"constraints on {sorted(idx)} leave {len(rest)} coordinates free: need exactly one")
    return rest[0]


def _law(finite_time) -> np.ndarray:
    if finite_time is None:
        return np.zeros(3)
    try:
        alpha, eps = (float(v) for v in finite_time)
    except (TypeError, ValueError):
        raise ParameterError(f"finite_time = {finite_time!r}: a pair (alpha, epsilon)") from None
    if not (0.0 < alpha < 1.0):
        raise ParameterError(f"finite_time alpha = {alpha!r}: must be in (0, 1)")
    if not (math.isfinite(eps) and eps > 0.0):
        raise ParameterError(f"finite_time epsilon = {eps!r}: must be finite and > 0")
    return np.array([1.0, alpha, eps])


class VirtualConstraintController(Controller):
    """Virtual constraints by feedback linearization.

    Parameters
    ----------
    model : Model
        The model the controller computes with (pass a perturbed copy to study
        model error; the plant is given to the simulator).
    constraints : ConstraintSet
        One function of the phase per actuated coordinate.
    gains : Gains
        ``k1``, ``k2`` per constraint (one value is repeated).
    phase : int or array (n,), optional
        The phase variable (see :func:`phase_vector`).
    finite_time : (alpha, epsilon), optional
        Replace the linear error dynamics by the finite-time law of Bhat and
        Bernstein as used by Westervelt et al. (2007, section 6.5.2):
        ``e'' = psi(e, epsilon e') / epsilon^2`` with ``0 < alpha < 1``, ``epsilon > 0``
        (the book example: 0.9, 0.1); the errors reach zero in finite time.
        ``gains`` are then unused.
    """

    template = HERE / "_vc_template.py"

    def __init__(self, model, constraints, gains, *, phase=None, finite_time=None):
        idx = np.array(constraints.indices, dtype=np.int64)
        if tuple(int(i) for i in idx) != tuple(model.actuated_indices):
            raise ParameterError(
                f"constraints {constraints.name!r} constrain coordinates {tuple(int(i) for i in idx)}"
                f" but {model.name} actuates {model.actuated_indices}: one constraint per actuated joint")
        self.model = model
        self.constraints = constraints
        self.gains = gains.resized(idx.size) if hasattr(gains, "resized") else gains
        self.phase = phase_vector(model, constraints, phase)
        self.u = unactuated_index(model, constraints)
        self.name = f"virtual constraints {constraints.name}".strip()
        br, nbr, cf = constraints.packed()
        self._packed = (
            idx,
            np.array(self.gains.k1, dtype=np.float64),
            np.array(self.gains.k2, dtype=np.float64),
            np.ascontiguousarray(self.phase),
            np.array([self.u], dtype=np.int64),
            np.ascontiguousarray(br, dtype=np.float64),
            np.ascontiguousarray(nbr, dtype=np.int64),
            np.ascontiguousarray(cf, dtype=np.float64),
            _law(finite_time),
        )
        self.finite_time = None if finite_time is None else tuple(float(v) for v in self._packed[-1][1:])

    def data(self, plant) -> tuple:
        return (self.model.p,) + self._packed

    @property
    def output_names(self) -> list[str]:
        names = self.model.coords.names
        return [f"{names[i]} - Phi{i + 1}" for i in self.constraints.indices]

    def theta(self, q) -> float:
        """The phase variable ``c . q`` [rad]."""
        return float(self.phase @ np.asarray(q, dtype=float))

    def decoupling(self, q, dq) -> float:
        """The decoupling term (the controller is singular where it vanishes)."""
        return self.evaluate(0.0, q, dq)[4]
