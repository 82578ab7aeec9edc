"""A set of virtual constraints: every actuated coordinate as a function of the phase.

Thesis section 4.1.1: with ``q1`` as phase variable the actuated
coordinates follow ``q2 = Phi2(q1)``, ``q3 = Phi3(q1)``, ``q4 = Phi4(q1)``,
which reduces the 4-link walker to one degree of freedom. The errors
``qbar_i = q_i - Phi_i``, ``dqbar_i = dq_i - Phi_i' dq1`` are what the
controller (4.3)-(4.9) drives to zero.

Indices are 0-based robot coordinates (:mod:`underwalk.model.chain`): for
the 4-link walker in the thesis's chapter-4 order the phase is index 0
(``q1``) and the constraints are on 1, 2, 3 (``q2`` hip, ``q3`` stance
knee, ``q4`` swing knee); for the Acrobot the phase is 0 and the single
constraint is on 1.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from ..errors import ParameterError, ShapeError
from ._base import ConstraintFunction, _as_q1

__all__ = ["ConstraintSet", "Packed"]


class Packed(NamedTuple):
    """Piecewise-polynomial data of a :class:`ConstraintSet`, for compiled evaluation.

    Row ``i`` belongs to the ``i``-th constraint (in :attr:`ConstraintSet.indices`
    order). Evaluate with :func:`underwalk.constraints._compiled.eval_packed`.

    Attributes
    ----------
    breaks : ndarray, shape (k, B), float64
        Row ``i`` holds ``nbreaks[i]`` increasing breaks [rad]; the rest is
        padding (copies of the last break).
    nbreaks : ndarray, shape (k,), int64
        Number of breaks of each constraint (pieces + 1, >= 2).
    coefs : ndarray, shape (k, P, order), float64
        ``coefs[i, j, p]`` multiplies ``(q1 - breaks[i, j])**p`` on piece ``j``;
        unused pieces and powers are zero.
    """

    breaks: np.ndarray
    nbreaks: np.ndarray
    coefs: np.ndarray


class ConstraintSet(Mapping):
    """Ordered mapping ``actuated coordinate index -> ConstraintFunction``.

    Parameters
    ----------
    constraints : mapping or iterable of (int, ConstraintFunction)
        One constraint per actuated robot coordinate (0-based index). Stored
        in increasing index order.
    phase_index : int, keyword-only
        Robot-coordinate index of the phase variable (default 0, ``q1``).
    n : int, keyword-only
        Number of robot coordinates; default ``len(constraints) + 1``. The
        phase and the constraint indices must cover ``0 .. n-1`` exactly
        (underactuation degree one, thesis 4.1.1).
    name : str, keyword-only
    description : str, keyword-only
        Where the constraints come from (cite the thesis equations).

    Attributes
    ----------
    indices : tuple of int
        The constrained coordinates, increasing.
    domain : tuple of float
        ``(q1_lo, q1_hi)`` [rad]: the **intersection** of the members'
        domains, i.e. where every constraint is used as designed. (A union
        would let some constraint extrapolate unnoticed; a :class:`Constant`
        has domain ``(-inf, inf)`` and does not restrict it.)

    Raises
    ------
    ParameterError
        Bad indices, a value that is not a ConstraintFunction, or disjoint
        domains.
    """

    def __init__(self, constraints, *, phase_index: int = 0, n: int | None = None,
                 name: str = "", description: str = ""):
        items = list(constraints.items()) if isinstance(constraints, Mapping) else list(constraints)
        if not items:
            raise ParameterError("a ConstraintSet needs at least one constraint")
        table: dict[int, ConstraintFunction] = {}
        for entry in items:
            try:
                idx, fn = entry
            except (TypeError, ValueError):
                raise ParameterError(f"constraint entry {entry!r}: must be a pair (index, ConstraintFunction)") from None
            if isinstance(idx, bool) or not isinstance(idx, (int, np.integer)):
                raise ParameterError(f"constraint index {idx!r}: must be an int (0-based robot coordinate)")
            idx = int(idx)
            if not isinstance(fn, ConstraintFunction):
                raise ParameterError(f"constraint for index {idx}: {fn!r} is not a ConstraintFunction")
            if idx in table:
                raise ParameterError(f"constraint index {idx} given twice")
            table[idx] = fn
        if isinstance(phase_index, bool) or not isinstance(phase_index, (int, np.integer)):
            raise ParameterError(f"phase_index = {phase_index!r}: must be an int")
        phase_index = int(phase_index)
        n = len(table) + 1 if n is None else n
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
            raise ParameterError(f"n = {n!r}: must be an int >= 2")
        n = int(n)
        if phase_index in table:
            raise ParameterError(f"index {phase_index} is the phase variable and cannot be constrained")
        covered = sorted(table) + [phase_index]
        if sorted(covered) != list(range(n)):
            raise ParameterError(
                f"phase index {phase_index} and constraint indices {sorted(table)} must cover "
                f"the robot coordinates 0..{n - 1} exactly once"
            )
        self._table = {i: table[i] for i in sorted(table)}
        self.indices = tuple(self._table)
        self.phase_index = phase_index
        self.n = n
        self.name = str(name)
        self.description = str(description)
        lo = max(f.domain[0] for f in self._table.values())
        hi = min(f.domain[1] for f in self._table.values())
        if not lo < hi:
            raise ParameterError(
                f"the constraint domains do not overlap (intersection [{lo:.6g}, {hi:.6g}]): "
                + "; ".join(f"q{i + 1}: [{f.domain[0]:.6g}, {f.domain[1]:.6g}]" for i, f in self._table.items())
            )
        self.domain = (float(lo), float(hi))

    # ------------------------------------------------------------------ mapping

    def __getitem__(self, index: int) -> ConstraintFunction:
        try:
            return self._table[index]
        except KeyError:
            raise KeyError(f"no constraint on index {index!r}; constrained: {self.indices}") from None

    def __iter__(self):
        return iter(self._table)

    def __len__(self) -> int:
        return len(self._table)

    @property
    def k(self) -> int:
        """Number of constraints."""
        return len(self._table)

    @property
    def functions(self) -> tuple[ConstraintFunction, ...]:
        """The constraint functions in :attr:`indices` order."""
        return tuple(self._table.values())

    # ------------------------------------------------------------------ evaluation

    def evaluate(self, q1):
        """``(Phi, Phi', Phi'')`` of all constraints at the phase ``q1`` [rad].

        Parameters
        ----------
        q1 : float or array_like, shape (N,) (any shape S)

        Returns
        -------
        Phi, dPhi, ddPhi : ndarray, shape (k,) or (k, N) (``(k,) + S``)
            Values [rad], first [rad/rad] and second derivatives [1/rad], row
            ``i`` for coordinate ``indices[i]``.
        """
        x, _ = _as_q1(q1)
        out = np.empty((3, self.k) + x.shape)
        for i, f in enumerate(self._table.values()):
            for nu in range(3):
                out[nu, i] = f._eval(x, nu)
        return out[0], out[1], out[2]

    def posture(self, q1):
        """The constrained posture ``q(q1)`` in robot order [rad].

        Parameters
        ----------
        q1 : float or array_like, shape (N,)

        Returns
        -------
        q : ndarray, shape (n,) or (n, N)
            ``q[phase_index] = q1``, ``q[indices[i]] = Phi_i(q1)``.
        """
        x, _ = _as_q1(q1)
        q = np.empty((self.n,) + x.shape)
        q[self.phase_index] = x
        for i, f in self._table.items():
            q[i] = f._eval(x, 0)
        return q

    def state(self, q1, dq1):
        """State ``x = [q, dq]`` on the constraint surface, (2n,) or (2n, N).

        ``dq[indices[i]] = Phi_i'(q1) dq1`` (thesis 4.1.1), ``dq[phase] = dq1`` [rad/s].
        ``q1`` and ``dq1`` broadcast against each other.
        """
        x, _ = _as_q1(q1)
        v, _ = _as_q1(dq1)
        x, v = np.broadcast_arrays(x, v)
        out = np.empty((2 * self.n,) + x.shape)
        out[: self.n] = self.posture(x)
        out[self.n + self.phase_index] = v
        for i, f in self._table.items():
            out[self.n + i] = f._eval(x, 1) * v
        return out

    def error(self, q, dq=None):
        """Constraint errors ``qbar = q_a - Phi(q1)`` and ``dqbar = dq_a - Phi'(q1) dq1``.

        The outputs the controller of thesis (4.3) drives to zero.

        Parameters
        ----------
        q : array_like, shape (n,) or (n, N)
        dq : array_like, same shape as ``q``, optional

        Returns
        -------
        qbar : ndarray, shape (k,) or (k, N)
            Or ``(qbar, dqbar)`` when ``dq`` is given [rad, rad/s].
        """
        q = self._coords(q, "q")
        phi, dphi, _ = self.evaluate(q[self.phase_index])
        qbar = q[list(self.indices)] - phi
        if dq is None:
            return qbar
        dq = self._coords(dq, "dq")
        if dq.shape != q.shape:
            raise ShapeError(f"dq has shape {dq.shape} but q has shape {q.shape}")
        return qbar, dq[list(self.indices)] - dphi * dq[self.phase_index]

    def _coords(self, a, name: str) -> np.ndarray:
        try:
            a = np.asarray(a, dtype=np.float64)
        except (TypeError, ValueError):
            raise ShapeError(f"{name} = {a!r}: must be an array of numbers") from None
        if a.ndim not in (1, 2) or a.shape[0] != self.n:
            raise ShapeError(f"{name} must have shape ({self.n},) or ({self.n}, N), got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ShapeError(f"{name} contains non-finite values")
        return a

    # ------------------------------------------------------------------ compiled form

    def packed(self) -> Packed:
        """All constraints as padded piecewise-polynomial arrays (see :class:`Packed`).

        Computed once per set (the set does not change) and handed out as fresh copies.
        """
        cached = getattr(self, "_packed_cache", None)
        if cached is None:
            cached = self._pack()
            self._packed_cache = cached
        return Packed(cached.breaks.copy(), cached.nbreaks.copy(), cached.coefs.copy())

    def _pack(self) -> Packed:
        forms = [f.to_ppoly() for f in self._table.values()]
        B = max(b.size for b, _ in forms)
        order = max(c.shape[1] for _, c in forms)
        breaks = np.empty((self.k, B))
        nbreaks = np.empty(self.k, dtype=np.int64)
        coefs = np.zeros((self.k, B - 1, order))
        for i, (b, c) in enumerate(forms):
            nbreaks[i] = b.size
            breaks[i, : b.size] = b
            breaks[i, b.size:] = b[-1]
            coefs[i, : c.shape[0], : c.shape[1]] = c
        return Packed(breaks, nbreaks, coefs)

    # ------------------------------------------------------------------ display

    def describe(self) -> str:
        """Multi-line text: name, description, domain [rad] and every constraint."""
        lo, hi = self.domain
        head = self.name or "constraint set"
        lines = [f"{head}: {self.k} virtual constraints, phase q{self.phase_index + 1}, "
                 f"domain q{self.phase_index + 1} in [{lo:.6g}, {hi:.6g}] rad"]
        if self.description:
            lines.append(f"  {self.description}")
        for i, f in self._table.items():
            lines.append(f"  q{i + 1} = Phi{i + 1}(q{self.phase_index + 1}): {f.describe()}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        lo, hi = self.domain
        return (f"<ConstraintSet {self.name!r}: indices {self.indices}, phase {self.phase_index}, "
                f"domain [{lo:.6g}, {hi:.6g}]>")
