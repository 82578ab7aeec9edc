"""Symbolic Euler-Lagrange derivation of a planar n-link chain (thesis ch. 3).

Kinetic and potential energy are built link by link, D(q) is the Hessian of K
in dq (thesis 3.53), C(q, dq) comes from the Christoffel symbols of D, so
that dD/dt - 2C is skew-symmetric, and G(q) = dP/dq. D is never inverted
symbolically.

Speed: instead of expanding the velocities into products of sines and cosines
and calling ``trigsimp`` (about 34 s for the 4-link), the translational
kinetic energy is written directly in product-to-sum form,

    |v_ci|^2 = sum_{j,k <= i} a_j a_k dphi_j dphi_k cos(phi_j - phi_k),

with ``a_j = l_j`` for ``j < i`` and ``a_i = c_i``; ``phi_j - phi_k`` is a
sum of relative angles, so D comes out already simplified.

This module imports SymPy; nothing on the numeric hot path imports it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import sympy as sp

from .chain import Coordinates

__all__ = ["SymbolicModel", "derive"]


@dataclass
class SymbolicModel:
    """The symbolic model of a chain in robot coordinates.

    Attributes
    ----------
    q, dq : list of sympy.Symbol
        Coordinates and velocities in robot order.
    lengths, masses, coms, inertias : list of sympy.Symbol
        Per-link parameters in chain order (``l_i, m_i, c_i, I_i``).
    g : sympy.Symbol
        Gravity.
    D, C : sympy.Matrix (n x n)
    G : sympy.Matrix (n x 1)
    K, P : sympy.Expr
        Kinetic and potential energy.
    joints : list of (x, y)
        Joint positions p_0 .. p_n (p_0 = origin).
    coms_xy : list of (x, y)
        Centre-of-mass positions of the links.
    B : sympy.Matrix (n x m)
        Input matrix.
    coords : Coordinates
    """

    q: list
    dq: list
    lengths: list
    masses: list
    coms: list
    inertias: list
    g: sp.Symbol
    D: sp.Matrix
    C: sp.Matrix
    G: sp.Matrix
    K: sp.Expr
    P: sp.Expr
    joints: list
    coms_xy: list
    B: sp.Matrix
    coords: Coordinates

    @property
    def n(self) -> int:
        return len(self.q)

    @property
    def params(self) -> list:
        """Parameter symbols in the packed-vector order of ChainParams.vector()."""
        return [*self.lengths, *self.masses, *self.coms, *self.inertias, self.g]

    @cached_property
    def foot(self) -> sp.Matrix:
        """Position of the free end (swing foot), 2 x 1."""
        return sp.Matrix(self.joints[-1])

    @cached_property
    def foot_jacobian(self) -> sp.Matrix:
        """d(foot)/dq, 2 x n."""
        return self.foot.jacobian(sp.Matrix(self.q))

    @cached_property
    def bias(self) -> sp.Matrix:
        """C dq + G."""
        return self.C * sp.Matrix(self.dq) + self.G

    def latex(self, values=None) -> dict[str, str]:
        """LaTeX strings of D, C, G, K and P (velocities printed with dots).

        ``values``: optional packed parameter vector to substitute (6 digits).
        """
        names = {}
        for i, (qi, dqi) in enumerate(zip(self.q, self.dq)):
            names[qi] = f"q_{{{i + 1}}}"
            names[dqi] = rf"\dot{{q}}_{{{i + 1}}}"
        for i in range(self.n):
            names[self.lengths[i]] = f"l_{{{i + 1}}}"
            names[self.masses[i]] = f"m_{{{i + 1}}}"
            names[self.coms[i]] = f"l_{{c{i + 1}}}"
            names[self.inertias[i]] = f"I_{{{i + 1}}}"
        names[self.g] = "g"
        out = {}
        subs = dict(zip(self.params, [sp.Float(float(v), 6) for v in values])) if values is not None else None
        for key in ("D", "C", "G", "K", "P"):
            expr = getattr(self, key)
            if subs is not None:
                expr = expr.xreplace(subs)
                expr = expr.applyfunc(sp.expand) if hasattr(expr, "applyfunc") else sp.expand(expr)
            out[key] = sp.latex(expr, symbol_names=names)
        return out


def _cos_sum(angles):
    return sp.cos(sp.Add(*angles)) if angles else sp.Integer(1)


def derive(coords: Coordinates, actuated: tuple[bool, ...]) -> SymbolicModel:
    """Derive D, C, G, energies and kinematics for a chain.

    Parameters
    ----------
    coords : Coordinates
        Robot ordering of the chain coordinates; ``coords.n`` is the number of links.
    actuated : tuple of bool
        Which chain joints are actuated (chain order).
    """
    n = coords.n
    q = list(sp.symbols(f"q_1:{n + 1}", real=True))
    dq = list(sp.symbols(f"dq_1:{n + 1}", real=True))
    L = list(sp.symbols(f"l_1:{n + 1}", positive=True))
    m = list(sp.symbols(f"m_1:{n + 1}", positive=True))
    c = list(sp.symbols(f"c_1:{n + 1}", nonnegative=True))
    J = list(sp.symbols(f"I_1:{n + 1}", nonnegative=True))
    g = sp.Symbol("g", nonnegative=True)

    inv = coords.inverse
    th = [q[inv[j]] for j in range(n)]       # chain angle j in robot symbols
    dth = [dq[inv[j]] for j in range(n)]
    phi = [sp.Add(*th[: i + 1]) for i in range(n)]
    dphi = [sp.Add(*dth[: i + 1]) for i in range(n)]

    # Kinetic energy, product-to-sum form (module docstring).
    K = sp.Integer(0)
    for i in range(n):
        a = [L[j] for j in range(i)] + [c[i]]
        v2 = sp.Integer(0)
        for j in range(i + 1):
            for k in range(i + 1):
                lo, hi = min(j, k), max(j, k)
                v2 += a[j] * a[k] * dphi[j] * dphi[k] * _cos_sum(th[lo + 1: hi + 1])
        K += sp.Rational(1, 2) * m[i] * v2 + sp.Rational(1, 2) * J[i] * dphi[i] ** 2
    K = sp.expand(K)

    joints = [(sp.Integer(0), sp.Integer(0))]
    coms_xy = []
    P = sp.Integer(0)
    x = sp.Integer(0)
    y = sp.Integer(0)
    for i in range(n):
        coms_xy.append((x + c[i] * sp.sin(phi[i]), y + c[i] * sp.cos(phi[i])))
        P += m[i] * g * coms_xy[-1][1]
        x = x + L[i] * sp.sin(phi[i])
        y = y + L[i] * sp.cos(phi[i])
        joints.append((x, y))
    P = sp.expand(P)

    D = sp.Matrix(n, n, lambda r, s: sp.expand(sp.diff(K, dq[r], dq[s])))
    # Christoffel symbols of the first kind: C_kj = sum_i G_kji dq_i.
    dD = [D.diff(qi) for qi in q]
    C = sp.zeros(n, n)
    for k in range(n):
        for j in range(n):
            expr = sp.Integer(0)
            for i in range(n):
                expr += sp.Rational(1, 2) * (dD[i][k, j] + dD[j][k, i] - dD[k][i, j]) * dq[i]
            C[k, j] = sp.expand(expr)
    G = sp.Matrix([sp.expand(sp.diff(P, qi)) for qi in q])

    act_robot = [k for k in range(n) if actuated[coords.order[k]]]
    B = sp.zeros(n, len(act_robot))
    for col, k in enumerate(act_robot):
        B[k, col] = 1
    return SymbolicModel(q, dq, L, m, c, J, g, D, C, G, K, P, joints, coms_xy, B, coords)
