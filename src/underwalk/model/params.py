"""Physical parameters of a planar chain or kinematic tree: what a robot *is*.

Frozen dataclasses with units and validation. They know nothing about how the
model is evaluated; :mod:`underwalk.model.dynamics` turns them into numbers.

All quantities are SI: lengths in m, masses in kg, moments of inertia in
kg m^2 about the link's centre of mass, gravity in m/s^2.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .._validate import finite_float
from ..errors import ParameterError

__all__ = ["Link", "ChainParams"]


_finite = finite_float


@dataclass(frozen=True)
class Link:
    """One rigid link of a planar chain.

    Parameters
    ----------
    length : float
        Distance from the proximal joint to the distal joint [m], > 0.
    mass : float
        Mass [kg], > 0.
    com : float
        Distance of the centre of mass from the proximal joint along the link
        [m], in ``[0, length]``.
    inertia : float
        Moment of inertia about the centre of mass, axis normal to the plane
        [kg m^2], >= 0.
    name : str
        Label used in tables and error messages.
    """

    length: float
    mass: float
    com: float
    inertia: float
    name: str = ""

    def __post_init__(self) -> None:
        where = (self.name if self.name.isidentifier() else f"link {self.name!r}") if self.name else "link"
        L = _finite(self.length, f"{where}.length")
        m = _finite(self.mass, f"{where}.mass")
        c = _finite(self.com, f"{where}.com")
        J = _finite(self.inertia, f"{where}.inertia")
        if L <= 0:
            raise ParameterError(f"{where}.length = {L!r} m: must be > 0")
        if m <= 0:
            raise ParameterError(f"{where}.mass = {m!r} kg: must be > 0")
        if not (0.0 <= c <= L):
            raise ParameterError(
                f"{where}.com = {c!r} m: the centre of mass must lie on the link, in [0, length = {L!r}]"
            )
        if J < 0:
            raise ParameterError(f"{where}.inertia = {J!r} kg m^2: must be >= 0")
        for attr, v in (("length", L), ("mass", m), ("com", c), ("inertia", J)):
            object.__setattr__(self, attr, v)

    def reversed(self, name: str | None = None) -> Link:
        """The same body walked from the other end (centre of mass ``length - com``)."""
        return Link(self.length, self.mass, self.length - self.com, self.inertia,
                    self.name if name is None else name)


@dataclass(frozen=True)
class ChainParams:
    """Parameters of a planar serial chain or kinematic tree pinned at the origin.

    Parameters
    ----------
    links : sequence of Link
        Links from the ground pivot (link 1) to the free end (link n); for a
        tree, in topological order (every link after its parent).
    gravity : float
        Gravitational acceleration [m/s^2], >= 0, acting along -y.
    actuated : sequence of bool, optional
        Which joints carry a motor (joint ``i`` is the proximal joint of link
        ``i``). Default: the ground pivot is passive, all other joints are
        actuated (the walker's stance foot is a point foot).
    parents : sequence of int, optional
        0-based parent of each link: link ``i`` hangs from the distal end of
        link ``parents[i]``; ``parents[0] = -1`` (link 1's proximal end is the
        stance foot at the origin) and ``0 <= parents[i] < i``. Default: the
        serial chain ``(-1, 0, 1, ..., n-2)``. Stored normalized (always the
        full tuple).
    swing : int, optional
        0-based index of the link whose distal end is the swing foot (the
        "free end" of the foot kernels and of the impact). Default ``n - 1``.
    motor_against : sequence of int, optional
        0-based index of the link the motor of link ``i`` pushes against
        (``-1``: the ground). Default: its parent, so that the motor turns the
        link's own joint coordinate. Another link makes a motor map: RABBIT's
        swing-hip motor sits between the torso and the swing femur, not between
        the two femurs the tree joins at the hip. The motor's angle is then
        ``phi_i - phi_r`` (absolute angles) and its torque acts on every joint
        coordinate that difference depends on (:meth:`motor_matrix`). Entries
        of passive links must keep the default. Stored normalized (the full
        tuple).
    """

    links: tuple[Link, ...]
    gravity: float = 9.81
    actuated: tuple[bool, ...] = field(default=())
    parents: tuple[int, ...] = field(default=())
    swing: int | None = None
    motor_against: tuple[int, ...] = field(default=())

    def __post_init__(self) -> None:
        links = tuple(self.links)
        if len(links) < 1:
            raise ParameterError("links: a chain needs at least one link")
        for i, link in enumerate(links):
            if not isinstance(link, Link):
                raise ParameterError(f"links[{i}] = {link!r}: must be a Link")
        g = _finite(self.gravity, "gravity")
        if g < 0:
            raise ParameterError(f"gravity = {g!r} m/s^2: must be >= 0")
        act = tuple(self.actuated) if len(self.actuated) else (False,) + (True,) * (len(links) - 1)
        if len(act) != len(links):
            raise ParameterError(
                f"actuated has {len(act)} entries but the chain has {len(links)} links"
            )
        act = tuple(bool(a) for a in act)
        n = len(links)
        par = tuple(self.parents) if len(self.parents) else tuple(range(-1, n - 1))
        if len(par) != n:
            raise ParameterError(f"parents has {len(par)} entries but there are {n} links")
        for i, p in enumerate(par):
            if isinstance(p, bool) or not isinstance(p, (int, np.integer)):
                raise ParameterError(f"parents[{i}] = {p!r}: must be an integer link index")
        par = tuple(int(p) for p in par)
        if par[0] != -1:
            raise ParameterError(f"parents[0] = {par[0]!r}: the first link hangs from the stance foot, parent -1")
        for i in range(1, n):
            if not (0 <= par[i] < i):
                raise ParameterError(f"parents[{i}] = {par[i]!r}: link {i + 1} must hang from an earlier link,"
                                     f" a 0-based index in 0..{i - 1} (links in topological order)")
        sw = n - 1 if self.swing is None else self.swing
        if isinstance(sw, bool) or not isinstance(sw, (int, np.integer)) or not 0 <= sw < n:
            raise ParameterError(f"swing = {sw!r}: the swing-foot link must be a 0-based link index in 0..{n - 1}")
        object.__setattr__(self, "parents", par)
        object.__setattr__(self, "swing", int(sw))
        object.__setattr__(self, "links", links)
        object.__setattr__(self, "gravity", g)
        object.__setattr__(self, "actuated", act)
        ma = tuple(self.motor_against) if len(self.motor_against) else par
        if len(ma) != n:
            raise ParameterError(f"motor_against has {len(ma)} entries but there are {n} links")
        for i, r in enumerate(ma):
            if isinstance(r, bool) or not isinstance(r, (int, np.integer)) or not -1 <= r < n:
                raise ParameterError(f"motor_against[{i}] = {r!r}: must be a 0-based link index in 0..{n - 1}"
                                     " or -1 (the ground)")
        ma = tuple(int(r) for r in ma)
        nm = [k.name or f"link {i + 1}" for i, k in enumerate(links)]
        for i, r in enumerate(ma):
            if r == par[i]:
                continue
            if not act[i]:
                raise ParameterError(f"motor_against[{i}] = {r}: link {i + 1} ({nm[i]}) has no motor (actuated ="
                                     " false); a passive link keeps its parent")
            if r == i:
                raise ParameterError(f"motor_against[{i}] = {r}: the motor of link {i + 1} ({nm[i]}) cannot push"
                                     " against its own link")
        object.__setattr__(self, "motor_against", ma)
        S = self.motor_matrix()
        passive = [j for j in range(n) if not act[j]]
        for j in passive:
            col = np.flatnonzero(S[:, j])
            if col.size:
                i = [k for k in range(n) if act[k]][int(col[0])]
                raise ParameterError(
                    f"motor_against[{i}] = {ma[i]}: the motor of link {i + 1} ({nm[i]}) pushing against"
                    f" {'the ground' if ma[i] < 0 else f'link {ma[i] + 1} ({nm[ma[i]]})'} would also turn the passive"
                    f" joint of link {j + 1} ({nm[j]}); motors must act between links whose relative angle"
                    " involves actuated joints only")
        Sa = S[:, [j for j in range(n) if act[j]]]
        if Sa.size and abs(np.linalg.det(Sa)) < 0.5:   # entries are 0, +-1: the determinant is an integer
            raise ParameterError(f"motor_against = {ma}: two motors turn the same relative angle (the motor map"
                                 " is singular)")

    @property
    def has_motor_map(self) -> bool:
        """Whether some motor pushes against another link than its parent (:attr:`motor_against`)."""
        return self.motor_against != self.parents

    def motor_matrix(self) -> np.ndarray:
        """``S`` (m, n), motor angles ``= S theta`` (tree coordinates); one row per actuated link, in link order.

        Row ``i``: ``T[i] - T[r]`` with ``T`` the :meth:`ancestor_table` and
        ``r = motor_against[i]`` (``T[-1] = 0``, the ground); for the default
        ``r = parents[i]`` it is the unit row ``e_i``. The generalized force of
        motor torques ``u`` is ``S^T u`` (virtual work: ``u . S dtheta``).
        """
        T = self.ancestor_table()
        rows = []
        for i in range(self.n):
            if not self.actuated[i]:
                continue
            r = self.motor_against[i]
            rows.append(T[i] - (T[r] if r >= 0 else 0.0))
        return np.array(rows, dtype=float).reshape(len(rows), self.n)

    @property
    def n(self) -> int:
        """Number of links (= degrees of freedom)."""
        return len(self.links)

    @property
    def is_chain(self) -> bool:
        """Whether this is the serial chain (every link on the previous one, swing foot at link n's end)."""
        n = self.n
        return self.parents == tuple(range(-1, n - 1)) and self.swing == n - 1

    def ancestors(self, i: int) -> tuple[int, ...]:
        """Strict ancestors of link ``i`` (0-based), from the stance foot's link up (increasing)."""
        out = []
        p = self.parents[i]
        while p >= 0:
            out.append(p)
            p = self.parents[p]
        return tuple(reversed(out))

    def children(self, i: int) -> tuple[int, ...]:
        """Links hanging from the distal end of link ``i`` (0-based)."""
        return tuple(k for k, p in enumerate(self.parents) if p == i)

    def ancestor_table(self) -> np.ndarray:
        """``T[i, j] = 1`` if link ``j`` is link ``i`` or one of its ancestors, (n, n).

        The absolute angles are ``phi = T theta`` (tree coordinates: ``theta_1``
        absolute, ``theta_i`` relative to the parent link); for a chain ``T`` is
        the lower-triangular matrix of ones.
        """
        n = self.n
        T = np.eye(n)
        for i in range(n):
            for j in self.ancestors(i):
                T[i, j] = 1.0
        return T

    def path(self) -> tuple[int, ...]:
        """Links from the stance foot to the swing foot (link 1 .. the swing link), 0-based."""
        return self.ancestors(self.swing) + (self.swing,)

    def vector(self) -> np.ndarray:
        """Packed parameter vector used by the compiled kernels.

        Layout (length 4 n + 1): ``[l_1..l_n, m_1..m_n, c_1..c_n, I_1..I_n, g]``.
        """
        L = [k.length for k in self.links]
        m = [k.mass for k in self.links]
        c = [k.com for k in self.links]
        J = [k.inertia for k in self.links]
        return np.array(L + m + c + J + [self.gravity], dtype=np.float64)

    @classmethod
    def from_arrays(cls, lengths: Sequence[float], masses: Sequence[float],
                    coms: Sequence[float], inertias: Sequence[float],
                    gravity: float = 9.81, actuated: Sequence[bool] | None = None,
                    names: Sequence[str] | None = None, parents: Sequence[int] | None = None,
                    swing: int | None = None, motor_against: Sequence[int] | None = None) -> ChainParams:
        """Build from per-link arrays; the arrays must all have length n (``parents``, ``swing``: a tree)."""
        arrays = {"lengths": lengths, "masses": masses, "coms": coms, "inertias": inertias}
        sizes = {}
        for key, arr in arrays.items():
            a = np.atleast_1d(np.asarray(arr, dtype=object))
            if a.ndim != 1:
                raise ParameterError(f"{key} must be a 1-D sequence, got shape {a.shape}")
            sizes[key] = a.size
        if len(set(sizes.values())) != 1:
            raise ParameterError(f"per-link arrays differ in length: {sizes}")
        n = sizes["lengths"]
        names = list(names) if names is not None else [f"link{i + 1}" for i in range(n)]
        links = tuple(
            Link(lengths[i], masses[i], coms[i], inertias[i], names[i]) for i in range(n)
        )
        return cls(links, gravity, tuple(actuated) if actuated is not None else (),
                   tuple(parents) if parents is not None else (), swing,
                   tuple(motor_against) if motor_against is not None else ())

    def table(self) -> str:
        """Plain-text table of the parameters with units (a tree adds the parent of each link, 1-based)."""
        tree = not self.is_chain
        rows = [("link", "length [m]", "mass [kg]", "com [m]", "inertia [kg cm^2]", "actuated")
                + (("hangs from",) if tree else ())]
        for i, (k, a) in enumerate(zip(self.links, self.actuated)):
            par = ("stance foot" if self.parents[i] < 0 else f"end of link {self.parents[i] + 1}",) if tree else ()
            rows.append((f"{i + 1} {k.name}", f"{k.length:.6g}", f"{k.mass:.6g}",
                         f"{k.com:.6g}", f"{k.inertia * 1e4:.6g}", "yes" if a else "no") + par)
        widths = [max(len(r[j]) for r in rows) for j in range(len(rows[0]))]
        lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
        lines.insert(1, "  ".join("-" * w for w in widths))
        lines.append(f"gravity g = {self.gravity:g} m/s^2 (along -y)")
        if tree:
            lines.append(f"swing foot: distal end of link {self.swing + 1}")
        for i, r in enumerate(self.motor_against):
            if r != self.parents[i]:
                lines.append(f"motor of link {i + 1} pushes against "
                             + ("the ground" if r < 0 else f"link {r + 1} ({self.links[r].name})"))
        return "\n".join(lines)
