r"""Conventions of underwalk: written down here once.

Frame and chain
---------------
The walker moves in the vertical plane. ``x`` is horizontal, positive in the
walking direction; ``y`` is vertical, positive up; gravity acts along ``-y``.
A chain of ``n`` links is pinned at the origin (the stance foot). Link ``i``
runs from joint ``i`` (proximal) to joint ``i+1`` (distal); joint 1 is the
ground pivot, the end of link ``n`` is the free end (the swing foot).

Chain coordinates ``theta``
---------------------------
* ``theta_1`` is the absolute angle of link 1 measured from the **upward
  vertical**, positive clockwise (tilting toward ``+x``).
* ``theta_i`` (``i > 1``) is the angle of link ``i`` relative to link
  ``i-1``, positive clockwise.
* The absolute angle of link ``i`` is ``phi_i = theta_1 + ... + theta_i`` and
  its unit direction is ``e_i = (sin phi_i, cos phi_i)``. Joint positions are
  ``p_0 = 0``, ``p_i = p_{i-1} + l_i e_i``; the centre of mass of link ``i``
  is ``p_{i-1} + c_i e_i``.

The figure ``docs/figures/conventions.png`` (made by
``python docs/make_figures.py``) draws a posture with these angles marked.

Robot coordinates ``q``
-----------------------
A robot may order the same angles differently. Its coordinates are a
permutation of the chain coordinates: ``q[k] = theta[order[k]]``. The 4-link
walkers use the thesis's chapter-4 order by default::

    q1 = theta_1   stance shank, absolute from the vertical (passive)
    q2 = theta_3   hip, relative (close to pi when the legs hang together)
    q3 = theta_2   stance knee
    q4 = theta_4   swing knee

so ``order = (0, 2, 1, 3)``. Every matrix and vector a model returns is in
its robot coordinates; :meth:`Coordinates.to_chain` and
:meth:`Coordinates.from_chain` convert.

State and callbacks
-------------------
The state is ``x = [q, dq]`` (length ``2 n``); functions take
``(q, dq, tau)`` in that order. Torques ``tau`` are the motor torques of the
actuated joints, in robot-coordinate order; the generalized force is
``B tau`` with the input matrix ``B`` (``n x m``).
Trajectories are stored state-major, ``(n_states, n_points)``, like scipy's
``solve_ivp``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

__all__ = ["Coordinates", "CHAIN", "THESIS_FOUR_LINK"]


@dataclass(frozen=True)
class Coordinates:
    """A named ordering of the chain coordinates.

    Parameters
    ----------
    order : tuple of int
        ``q[k] = theta[order[k]]`` (0-based chain indices).
    names : tuple of str
        One short name per robot coordinate, used in tables and plots.
    label : str
        Name of the convention.
    """

    order: tuple[int, ...]
    names: tuple[str, ...]
    label: str = "chain"

    def __post_init__(self) -> None:
        order = tuple(int(i) for i in self.order)
        if sorted(order) != list(range(len(order))):
            raise ParameterError(f"coordinate order {order} is not a permutation of 0..{len(order) - 1}")
        if len(self.names) != len(order):
            raise ParameterError(f"{len(self.names)} coordinate names for {len(order)} coordinates")
        object.__setattr__(self, "order", order)
        object.__setattr__(self, "names", tuple(self.names))

    @property
    def n(self) -> int:
        return len(self.order)

    @property
    def inverse(self) -> tuple[int, ...]:
        """``theta[j] = q[inverse[j]]``."""
        inv = [0] * self.n
        for k, j in enumerate(self.order):
            inv[j] = k
        return tuple(inv)

    def permutation_matrix(self) -> np.ndarray:
        """``P`` with ``q = P theta``; then ``D_q = P D_theta P^T``."""
        P = np.zeros((self.n, self.n))
        for k, j in enumerate(self.order):
            P[k, j] = 1.0
        return P

    def to_chain(self, q) -> np.ndarray:
        """Robot coordinates -> chain coordinates, along the first axis."""
        q = np.asarray(q, dtype=float)
        return q[list(self.inverse), ...]

    def from_chain(self, theta) -> np.ndarray:
        """Chain coordinates -> robot coordinates, along the first axis."""
        theta = np.asarray(theta, dtype=float)
        return theta[list(self.order), ...]

    @property
    def is_identity(self) -> bool:
        return self.order == tuple(range(self.n))


def CHAIN(n: int) -> Coordinates:
    """Chain coordinates of an ``n``-link chain: ``q = theta``."""
    return Coordinates(tuple(range(n)), tuple(f"theta{i + 1}" for i in range(n)), "chain")


#: The thesis's chapter-4 coordinates of the 4-link walker.
THESIS_FOUR_LINK = Coordinates((0, 2, 1, 3), ("q1", "q2", "q3", "q4"), "thesis-ch4")
