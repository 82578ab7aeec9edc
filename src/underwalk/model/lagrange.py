"""Symbolic Euler-Lagrange derivation of a planar n-link chain or tree (thesis ch. 3).

Trees (a link hanging from the distal end of any earlier link) use the same
closed form with the ancestor table: :func:`tree_inertia_coefficients`,
``phi = T theta`` and subtree sums instead of suffix sums.

The kinetic energy of a serial chain, written in the absolute link angles
``phi_j = theta_1 + ... + theta_j``, has a closed form (product-to-sum, no
``trigsimp``)::

    K = 1/2 sum_{j,k} M_jk cos(phi_j - phi_k) dphi_j dphi_k
    M_jk = l_j g_k  (j < k),   M_jj = m_j c_j^2 + I_j + l_j^2 R_{j+1}
    g_k = m_k c_k + l_k R_{k+1},   R_k = m_k + ... + m_n  (R_{n+1} = 0)

(``|v_ci|^2 = sum_{j,k <= i} a_j a_k dphi_j dphi_k cos(phi_j - phi_k)`` with
``a_j = l_j`` for ``j < i`` and ``a_i = c_i``, summed over the links with
weights m_i, plus the rotational terms). The potential energy is
``P = g sum_j g_j cos phi_j``. In the absolute angles the mass matrix is
``D_phi[j, k] = M_jk cos(phi_j - phi_k)`` and the Christoffel matrix (first
kind) is ``C_phi[j, k] = M_jk sin(phi_j - phi_k) dphi_k`` (zero diagonal).
Since ``phi = T theta`` with the constant lower-triangular matrix of ones
``T``, the relative-angle quantities are ``D = T^T D_phi T``,
``C = T^T C_phi T`` (Christoffel symbols transform as tensors under a linear
change of coordinates, so dD/dt - 2C stays skew) and ``G = T^T G_phi``, i.e.
suffix sums ``D[r, s] = sum_{j >= r, k >= s} D_phi[j, k]``.

D and C are therefore built directly from the kinetic-energy terms, never by
differentiating an expanded K (which doubled in cost per link and gave a
45,000-character K at 10 links). D, C, G are expanded into monomials for
chains of up to ``EXPAND_MAX_LINKS`` links (readable LaTeX); longer chains
keep the sums of products, which stay polynomial in n. D is never inverted
symbolically. The numeric kernels (:mod:`underwalk.model.codegen`) use the
same closed form and do not need SymPy at all.

This module imports SymPy; nothing on the numeric hot path imports it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import sympy as sp

from .chain import Coordinates

__all__ = ["SymbolicModel", "derive", "inertia_coefficients", "tree_inertia_coefficients"]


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


def tree_inertia_coefficients(L, m, c, J, parents):
    """Absolute-angle inertia and gravity coefficients of a planar kinematic tree.

    Link ``i`` hangs from the distal end of ``parents[i]`` (``-1``: the stance
    foot). The COM of link ``i`` is ``sum_{k in anc(i)} l_k e_k + c_i e_i``, so
    ``|v_ci|^2`` pairs only links on one path from the stance foot and::

        M_jk = l_j g_k   (j a strict ancestor of k),   0 for links on different branches,
        M_jj = m_j c_j^2 + I_j + l_j^2 R_j,   g_k = m_k c_k + l_k R_k,

    with ``R_k`` the mass hanging from the distal end of link k (all its
    strict descendants). A chain is ``parents = (-1, 0, ..., n-2)``.

    Returns ``(M, gk)`` as :func:`inertia_coefficients`.
    """
    n = len(L)
    sub = list(m)
    for k in reversed(range(1, n)):
        sub[parents[k]] = sub[parents[k]] + sub[k]
    below = [sub[k] - m[k] for k in range(n)]
    gk = [m[k] * c[k] + L[k] * below[k] for k in range(n)]
    anc = _ancestors(parents)
    M = [[0] * n for _ in range(n)]
    for j in range(n):
        M[j][j] = m[j] * c[j] ** 2 + J[j] + L[j] ** 2 * below[j]
    for k in range(n):
        for j in anc[k]:
            M[j][k] = M[k][j] = L[j] * gk[k]
    return M, gk


def _ancestors(parents):
    out = []
    for i in range(len(parents)):
        a, p = [], parents[i]
        while p >= 0:
            a.append(p)
            p = parents[p]
        out.append(sorted(a))
    return out


def inertia_coefficients(L, m, c, J):
    """Absolute-angle inertia and gravity coefficients of a serial chain.

    Works on SymPy symbols and on floats alike.

    Parameters
    ----------
    L, m, c, J : sequence, length n
        Link lengths [m], masses [kg], COM distances from the proximal joint
        [m] and inertias about the COM [kg m^2], chain order.

    Returns
    -------
    M : list of lists, (n, n)
        ``M_jk`` of ``K = 1/2 sum M_jk cos(phi_j - phi_k) dphi_j dphi_k`` [kg m^2].
    gk : list, (n,)
        ``g_k = m_k c_k + l_k R_{k+1}`` [kg m]: ``P = g sum_k g_k cos phi_k``.
    """
    n = len(L)
    R = [0] * (n + 1)
    for k in reversed(range(n)):
        R[k] = R[k + 1] + m[k]
    gk = [m[k] * c[k] + L[k] * R[k + 1] for k in range(n)]
    M = [[0] * n for _ in range(n)]
    for j in range(n):
        M[j][j] = m[j] * c[j] ** 2 + J[j] + L[j] ** 2 * R[j + 1]
        for k in range(j + 1, n):
            M[j][k] = M[k][j] = L[j] * gk[k]
    return M, gk


def _suffix2(A, n, parents=None):
    """``B[r][s] = sum_{j >= r, k >= s} A[j][k]`` (the congruence T^T A T).

    For a tree (``parents``) the sums run over the subtrees ``sub(r)``,
    ``sub(s)`` (a link and its descendants) instead of the suffixes.
    """
    if parents is None:
        parents = tuple(range(-1, n - 1))
    kids = [[i for i in range(n) if parents[i] == j] for j in range(n)]
    col = [[None] * n for _ in range(n)]
    for k in range(n):
        for j in reversed(range(n)):
            col[j][k] = sp.Add(*[col[c][k] for c in kids[j]], A[j][k])
    out = [[None] * n for _ in range(n)]
    for r in range(n):
        for s in reversed(range(n)):
            out[r][s] = sp.Add(*[out[r][c] for c in kids[s]], col[r][s])
    return out


#: Chains up to this many links get D, C, G, K, P expanded into monomials.
EXPAND_MAX_LINKS = 6


def derive(coords: Coordinates, actuated: tuple[bool, ...], progress=None, *, parents=None,
           swing: int | None = None, motor_against=None) -> SymbolicModel:
    """Derive D, C, G, energies and kinematics for a chain or a tree.

    Parameters
    ----------
    coords : Coordinates
        Robot ordering of the chain coordinates; ``coords.n`` is the number of links.
    actuated : tuple of bool
        Which chain joints are actuated (chain order).
    progress : callable, optional
        Called with one line of text per phase (e.g. ``print`` to stderr).
        By default chains of 8 or more links report their phases on stderr.
    parents : tuple of int, optional
        A tree's parent table (:class:`underwalk.model.params.ChainParams`);
        default the chain. ``joints`` are then the stance foot followed by the
        distal end of each link (link order), and ``foot`` is the distal end
        of link ``swing`` (default the last).
    motor_against : tuple of int, optional
        The link each link's motor pushes against (default: its parent). ``B``
        is then the Jacobian of the motor angles ``phi_i - phi_r`` (absolute
        angles, the ground's 0), transposed: virtual work, written here
        independently of the generated kernels' motor map.

    Notes
    -----
    Closed form of the module docstring; the cost grows as n^4 (C) instead
    of doubling per link. Bounded by :func:`underwalk.model.codegen.max_links`.
    """
    import time

    from .codegen import check_links

    n = coords.n
    check_links(n, "derive")
    if progress is None and n >= 8:
        import sys

        def progress(msg):
            print(f"underwalk: {n}-link model: {msg}", file=sys.stderr, flush=True)
    t0 = time.perf_counter()

    def say(msg):
        if progress is not None:
            progress(f"{msg} ({time.perf_counter() - t0:.1f} s)")

    q = list(sp.symbols(f"q_1:{n + 1}", real=True))
    dq = list(sp.symbols(f"dq_1:{n + 1}", real=True))
    L = list(sp.symbols(f"l_1:{n + 1}", positive=True))
    m = list(sp.symbols(f"m_1:{n + 1}", positive=True))
    c = list(sp.symbols(f"c_1:{n + 1}", nonnegative=True))
    J = list(sp.symbols(f"I_1:{n + 1}", nonnegative=True))
    g = sp.Symbol("g", nonnegative=True)
    expand = sp.expand if n <= EXPAND_MAX_LINKS else (lambda e: e)

    inv = coords.inverse
    order = coords.order
    par = tuple(range(-1, n - 1)) if parents is None else tuple(int(p) for p in parents)
    anc = _ancestors(par)
    th = [q[inv[j]] for j in range(n)]       # chain angle j in robot symbols
    dth = [dq[inv[j]] for j in range(n)]
    phi = [sp.Add(*[th[k] for k in anc[i] + [i]]) for i in range(n)]
    dphi = [sp.Add(*[dth[k] for k in anc[i] + [i]]) for i in range(n)]
    M, gk = tree_inertia_coefficients(L, m, c, J, par) if parents is not None else inertia_coefficients(L, m, c, J)
    M = [[sp.expand(e) for e in row] for row in M]
    gk = [sp.expand(e) for e in gk]

    # cos/sin(phi_j - phi_k) for k an ancestor of j: the sum of the relative angles from k (exclusive) to j
    def _between(j, k):
        return [th[i] for i in anc[j] + [j] if i > k and i not in anc[k] and i != k]
    cos_d = {(j, k): _cos_sum(_between(j, k)) for j in range(n) for k in anc[j]}
    sin_d = {(j, k): sp.sin(sp.Add(*_between(j, k))) for j in range(n) for k in anc[j]}

    def cphi(j, k):
        if j == k:
            return sp.Integer(1)
        a, b = max(j, k), min(j, k)
        return cos_d[a, b] if (a, b) in cos_d else sp.Integer(0)

    def sphi(j, k):  # sin(phi_j - phi_k)
        if j == k:
            return sp.Integer(0)
        if (j, k) in sin_d:
            return sin_d[j, k]
        return -sin_d[k, j] if (k, j) in sin_d else sp.Integer(0)

    K = sp.Rational(1, 2) * sp.Add(*[M[j][k] * cphi(j, k) * dphi[j] * dphi[k]
                                     for j in range(n) for k in range(n)])
    K = expand(K)
    say("kinetic energy")

    joints = [(sp.Integer(0), sp.Integer(0))]
    coms_xy = []
    for i in range(n):
        x, y = joints[par[i] + 1]
        coms_xy.append((x + c[i] * sp.sin(phi[i]), y + c[i] * sp.cos(phi[i])))
        joints.append((x + L[i] * sp.sin(phi[i]), y + L[i] * sp.cos(phi[i])))
    P = expand(g * sp.Add(*[gk[j] * sp.cos(phi[j]) for j in range(n)]))

    Dphi = [[M[j][k] * cphi(j, k) for k in range(n)] for j in range(n)]
    Dth = _suffix2(Dphi, n, par)
    D = sp.Matrix(n, n, lambda a, b: sp.expand(Dth[order[a]][order[b]]) if a <= b else 0)
    for a in range(n):
        for b in range(a):
            D[a, b] = D[b, a]
    say("mass matrix")

    Cphi = [[M[j][k] * sphi(j, k) * dphi[k] for k in range(n)] for j in range(n)]
    Cth = _suffix2(Cphi, n, par)
    C = sp.Matrix(n, n, lambda a, b: expand(Cth[order[a]][order[b]]))
    say("Coriolis matrix")
    Gphi = [-g * gk[j] * sp.sin(phi[j]) for j in range(n)]
    Gth = [sp.Add(*[Gphi[k] for k in range(n) if k == r or r in anc[k]]) for r in range(n)]
    G = sp.Matrix([expand(Gth[order[a]]) for a in range(n)])

    act_robot = [k for k in range(n) if actuated[coords.order[k]]]
    B = sp.zeros(n, len(act_robot))
    for col, k in enumerate(act_robot):
        i = coords.order[k]
        r = par[i] if motor_against is None else int(motor_against[i])
        angle = phi[i] - (phi[r] if r >= 0 else 0)
        for a in range(n):
            B[a, col] = sp.diff(angle, q[a])
    say("done")
    model = SymbolicModel(q, dq, L, m, c, J, g, D, C, G, K, P, joints, coms_xy, B, coords)
    if swing is not None and swing != n - 1:
        model.__dict__["foot"] = sp.Matrix(joints[swing + 1])
    return model
