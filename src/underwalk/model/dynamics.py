"""Numeric model of a planar chain: what a robot *does* at a state.

:class:`Model` joins a :class:`~underwalk.model.params.ChainParams` (what the
robot is) to compiled kernels (how it is evaluated; see
:mod:`underwalk.model.codegen`). Methods check their inputs and name the bad
argument; the raw kernels in :attr:`Model.kernels` skip the checks and are
what compiled code (the integrator) calls, with :attr:`Model.p` as the
parameter vector.

Coordinates and conventions: :mod:`underwalk.model.chain`.
Equation of motion (thesis 3.53 / 4.1)::

    D(q) ddq + C(q, dq) dq + G(q) = B tau
"""

from __future__ import annotations

import math
from dataclasses import replace
from functools import cached_property

import numpy as np

from ..errors import ParameterError, ShapeError
from .chain import CHAIN, Coordinates
from .params import ChainParams

__all__ = ["Model", "planar_chain", "planar_tree"]


def _vec(x, n: int, name: str) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ShapeError(f"{name} = {x!r}: must be an array of {n} numbers") from None
    if a.shape != (n,):
        raise ShapeError(f"{name} must have shape ({n},), got shape {a.shape}")
    # math.isfinite over a short list is ~5x cheaper than np.isfinite(a).all() for n ~ 4
    if not all(map(math.isfinite, a.tolist())):
        bad = [i for i in range(n) if not math.isfinite(a[i])]
        raise ShapeError(f"{name}[{bad[0]}] = {float(a[bad[0]])!r}: must be finite")
    return a


class Model:
    """Euler-Lagrange model of a planar serial chain or kinematic tree, compiled.

    Parameters
    ----------
    params : ChainParams
        Links, gravity and actuation, in chain order.
    coords : Coordinates, optional
        Robot ordering of the chain coordinates (default: chain order).
    name : str
        Name shown in tables.

    Notes
    -----
    The first construction of a chain *structure* (number of links, order,
    actuation) derives the model with SymPy and generates code; later
    constructions, in this or another process, load it from the cache.
    """

    def __init__(self, params: ChainParams, coords: Coordinates | None = None, name: str = ""):
        if not isinstance(params, ChainParams):
            raise ParameterError(f"params = {params!r}: must be a ChainParams")
        coords = coords or CHAIN(params.n)
        if coords.n != params.n:
            raise ParameterError(
                f"coordinates {coords.label!r} have {coords.n} entries but the chain has {params.n} links"
            )
        self.params = params
        self.coords = coords
        self.name = name or f"{params.n}-link chain"
        self._p = params.vector()
        self._p.flags.writeable = False
        from .codegen import load_kernels

        ag = params.motor_against if params.has_motor_map else None
        if params.is_chain and ag is None:
            self.kernels, self.kernel_path, self.generated = load_kernels(coords.order, params.actuated)
        else:
            self.kernels, self.kernel_path, self.generated = load_kernels(coords.order, params.actuated,
                                                                          params.parents, params.swing, ag)
        act = [k for k in range(self.n) if params.actuated[coords.order[k]]]
        # motor angles S q: the rows of params.motor_matrix() (tree coordinates, actuated links in link
        # order) in robot coordinates, one per actuated robot coordinate in robot order
        S_tree = params.motor_matrix()
        links_act = [i for i in range(self.n) if params.actuated[i]]
        S = np.zeros((len(act), self.n))
        for col, k in enumerate(act):
            S[col] = S_tree[links_act.index(coords.order[k])][list(coords.order)]
        S.flags.writeable = False
        B = np.ascontiguousarray(S.T)
        B.flags.writeable = False
        self._S = S
        self._B = B
        self.actuated_indices = tuple(act)

    # ------------------------------------------------------------------ structure

    @property
    def n(self) -> int:
        """Degrees of freedom."""
        return self.params.n

    @property
    def m(self) -> int:
        """Number of actuated joints (inputs)."""
        return self._B.shape[1]

    @property
    def p(self) -> np.ndarray:
        """Packed parameter vector passed to the kernels (read-only)."""
        return self._p

    @cached_property
    def symbolic(self):
        """The :class:`~underwalk.model.lagrange.SymbolicModel` (derived on first use)."""
        from .lagrange import derive

        ag = self.params.motor_against if self.params.has_motor_map else None
        if self.params.is_chain and ag is None:
            return derive(self.coords, self.params.actuated)
        return derive(self.coords, self.params.actuated, parents=self.params.parents, swing=self.params.swing,
                      motor_against=ag)

    def with_params(self, params: ChainParams, name: str | None = None) -> Model:
        """Same structure, other parameters: reuses the compiled kernels."""
        if params.n != self.n or params.actuated != self.params.actuated:
            raise ParameterError("with_params needs the same number of links and actuation")
        if params.parents != self.params.parents or params.swing != self.params.swing:
            raise ParameterError("with_params needs the same tree (parents and swing link)")
        if params.motor_against != self.params.motor_against:
            raise ParameterError("with_params needs the same motor map (motor_against)")
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new.__dict__.pop("symbolic", None)
        if "symbolic" in self.__dict__:
            new.__dict__["symbolic"] = self.__dict__["symbolic"]
        new.params = params
        new.name = name or self.name
        new._p = params.vector()
        new._p.flags.writeable = False
        return new

    def with_gravity(self, gravity: float) -> Model:
        return self.with_params(replace(self.params, gravity=gravity))

    def to_chain(self, q) -> np.ndarray:
        """Robot coordinates -> chain coordinates (first axis)."""
        return self.coords.to_chain(q)

    def from_chain(self, theta) -> np.ndarray:
        """Chain coordinates -> robot coordinates (first axis)."""
        return self.coords.from_chain(theta)

    # ------------------------------------------------------------------ dynamics

    def mass_matrix(self, q) -> np.ndarray:
        """D(q), symmetric positive definite, (n, n) [kg m^2]."""
        return self.kernels.mass_matrix(_vec(q, self.n, "q"), self._p)

    def coriolis_matrix(self, q, dq) -> np.ndarray:
        """C(q, dq) from the Christoffel symbols of D, (n, n)."""
        return self.kernels.coriolis_matrix(_vec(q, self.n, "q"), _vec(dq, self.n, "dq"), self._p)

    def gravity_vector(self, q) -> np.ndarray:
        """G(q) = dP/dq, (n,) [N m]."""
        return self.kernels.gravity_vector(_vec(q, self.n, "q"), self._p)

    def input_matrix(self) -> np.ndarray:
        """B, (n, m): generalized force = B tau (read-only).

        Columns of the identity unless a motor pushes against another link than
        its parent (``ChainParams.motor_against``); always ``B = S^T`` with
        :meth:`motor_matrix` (virtual work).
        """
        return self._B

    def motor_matrix(self) -> np.ndarray:
        """S, (m, n): the motors' angles are ``S q`` and their speeds ``S dq`` (read-only)."""
        return self._S

    @property
    def has_motor_map(self) -> bool:
        """Whether some motor turns more than its own joint coordinate (B is not identity columns)."""
        return self.params.has_motor_map

    def bias(self, q, dq) -> np.ndarray:
        """C(q, dq) dq + G(q), (n,)."""
        return self.kernels.bias(_vec(q, self.n, "q"), _vec(dq, self.n, "dq"), self._p)

    def forward_dynamics(self, q, dq, tau=None) -> np.ndarray:
        """ddq = D^-1 (B tau - C dq - G), (n,).

        ``tau`` holds one torque per actuated joint [N m]; ``None`` means zero.
        """
        t = np.zeros(self.m) if tau is None else _vec(tau, self.m, "tau")
        dq = _vec(dq, self.n, "dq")
        ddq = self.kernels.forward_dynamics(_vec(q, self.n, "q"), dq, t, self._p)
        if not all(map(math.isfinite, ddq.tolist())):
            raise ParameterError(f"forward_dynamics: the accelerations overflow at dq = {dq.tolist()!r}, tau ="
                                 f" {t.tolist()!r} (the squared velocities or the torques exceed the float range)")
        return ddq

    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        """Generalized forces D ddq + C dq + G, (n,) (all joints, actuated or not)."""
        q = _vec(q, self.n, "q")
        dq = _vec(dq, self.n, "dq")
        ddq = _vec(ddq, self.n, "ddq")
        return self.kernels.mass_matrix(q, self._p) @ ddq + self.kernels.bias(q, dq, self._p)

    # ------------------------------------------------------------------ energy

    def kinetic_energy(self, q, dq) -> float:
        """K = 1/2 dq^T D dq [J]."""
        return float(self.kernels.kinetic_energy(_vec(q, self.n, "q"), _vec(dq, self.n, "dq"), self._p))

    def potential_energy(self, q) -> float:
        """P = sum m_i g y_ci [J] (zero at the pivot height)."""
        return float(self.kernels.potential_energy(_vec(q, self.n, "q"), self._p))

    def total_energy(self, q, dq) -> float:
        """K + P [J]."""
        return self.kinetic_energy(q, dq) + self.potential_energy(q)

    # ------------------------------------------------------------------ kinematics

    def joint_positions(self, q) -> np.ndarray:
        """Joint positions p_0 (pivot) .. p_n (free end), (n+1, 2) [m].

        Row 0 is the stance foot (link 1's proximal end) and row ``i`` (1..n)
        the *distal end of link i* (chain order). For a chain these are the
        joints in order and row n the swing foot; for a tree the swing foot
        is row ``params.swing + 1`` and a link's proximal joint is row
        ``params.parents[i] + 1``.
        """
        return self.kernels.joint_positions(_vec(q, self.n, "q"), self._p)

    @property
    def segments(self) -> tuple[tuple[int, int], ...]:
        """Rows of :meth:`joint_positions` joined by each link, ``(proximal, distal)`` per link (for drawing).

        A chain is ``((0, 1), (1, 2), ..., (n-1, n))``; a tree's link ``i`` joins
        row ``parents[i] + 1`` to row ``i + 1``.
        """
        return tuple((p + 1, i + 1) for i, p in enumerate(self.params.parents))

    @property
    def swing_row(self) -> int:
        """Row of :meth:`joint_positions` that is the swing foot (``n`` for a chain, ``swing + 1`` for a tree)."""
        return self.params.swing + 1

    def com_positions(self, q) -> np.ndarray:
        """Centres of mass of the links, chain order, (n, 2) [m]."""
        return self.kernels.com_positions(_vec(q, self.n, "q"), self._p)

    def centre_of_mass(self, q) -> np.ndarray:
        """Centre of mass of the whole chain, (2,) [m]."""
        masses = self._p[self.n: 2 * self.n]
        return masses @ self.com_positions(q) / masses.sum()

    def foot_position(self, q) -> np.ndarray:
        """Free end (swing foot) position, (2,) [m]."""
        return self.kernels.foot_position(_vec(q, self.n, "q"), self._p)

    def foot_path(self, Q) -> np.ndarray:
        """Free end positions at N states, (2, N) [m]: ``Q`` (n, N) angles, one state per column.

        One compiled loop, the same numbers as :meth:`foot_position` at each column.
        """
        try:
            Q = np.asarray(Q, dtype=np.float64)
        except (TypeError, ValueError):
            raise ShapeError(f"Q = {Q!r}: must be an array of angles, ({self.n}, N)") from None
        if Q.ndim != 2 or Q.shape[0] != self.n:
            raise ShapeError(f"Q must have shape ({self.n}, N), one state per column, got shape {Q.shape}")
        if not np.all(np.isfinite(Q)):
            i, j = np.argwhere(~np.isfinite(Q))[0]
            raise ShapeError(f"Q[{i}, {j}] = {float(Q[i, j])!r}: must be finite")
        out = np.empty((2, Q.shape[1]))
        self.kernels.foot_path_into(np.ascontiguousarray(Q.T), self._p, out)
        return out

    def foot_velocity(self, q, dq) -> np.ndarray:
        """Free end velocity, (2,) [m/s]."""
        return self.kernels.foot_velocity(_vec(q, self.n, "q"), _vec(dq, self.n, "dq"), self._p)

    def foot_jacobian(self, q) -> np.ndarray:
        """d(foot position)/dq, (2, n) [m]."""
        return self.kernels.foot_jacobian(_vec(q, self.n, "q"), self._p)

    # ------------------------------------------------------------------ display

    def latex(self, numeric: bool = False) -> dict[str, str]:
        """LaTeX of D, C, G, K, P in robot coordinates.

        With ``numeric=True`` the robot's parameter values are substituted
        (6 significant digits); otherwise the parameters stay symbolic.
        """
        return self.symbolic.latex(values=self._p if numeric else None)

    def describe(self) -> str:
        """Parameter table with units and the coordinate convention."""
        lines = [f"{self.name}: {self.n} links, {self.m} actuated joints",
                 self.params.table(),
                 f"coordinates ({self.coords.label}): "
                 + ", ".join(f"{nm} = theta{j + 1}" for nm, j in zip(self.coords.names, self.coords.order))]
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"<Model {self.name!r}: n={self.n}, coords={self.coords.label}>"


def planar_chain(lengths, masses, coms, inertias, gravity: float = 9.81, actuated=None,
                 names=None) -> Model:
    """Any planar chain pinned at the origin, in chain coordinates.

    Parameters
    ----------
    lengths, masses, coms, inertias : sequence of float, length n
        Per-link length [m], mass [kg], centre-of-mass distance from the
        proximal joint [m] and moment of inertia about the centre of mass
        [kg m^2].
    gravity : float
        [m/s^2].
    actuated : sequence of bool, optional
        Default: ground pivot passive, all other joints actuated.
    names : sequence of str, optional
        Link names.
    """
    params = ChainParams.from_arrays(lengths, masses, coms, inertias, gravity, actuated, names)
    return Model(params)


def planar_tree(lengths, masses, coms, inertias, parents, swing: int | None = None, gravity: float = 9.81,
                actuated=None, names=None) -> Model:
    """A planar kinematic tree pinned at the origin, in tree coordinates.

    Parameters
    ----------
    lengths, masses, coms, inertias : sequence of float, length n
        As :func:`planar_chain`.
    parents : sequence of int, length n
        0-based parent link of each link (``-1`` for link 1, whose proximal end
        is the stance foot); ``parents[i] < i``. Link ``i`` hangs from the
        distal end of its parent (:class:`~underwalk.model.params.ChainParams`).
    swing : int, optional
        0-based link whose distal end is the swing foot (default the last).

    Notes
    -----
    Coordinates: ``theta_1`` is link 1's absolute angle from the upward
    vertical (clockwise positive), ``theta_i`` the angle of link ``i`` relative
    to its parent link; ``phi = T theta`` with the ancestor table ``T``
    (:meth:`ChainParams.ancestor_table`).
    """
    params = ChainParams.from_arrays(lengths, masses, coms, inertias, gravity, actuated, names, parents, swing)
    return Model(params)
