"""Code generation: chain structure -> numba-compiled numeric kernels.

The kernels are straight-line code of the closed-form Lagrangian dynamics of
a planar serial chain derived in :mod:`underwalk.model.lagrange` (absolute
link angles ``phi_j``, inertia coefficients ``M_jk``, first moments ``g_k``;
``D = T^T D_phi T``, ``C = T^T C_phi T``, ``G = T^T G_phi``), printed
directly by this module as a plain Python module whose functions are
decorated with ``numba.njit(cache=True)``. SymPy is not needed: generating
the 12-link module takes about 0.3 s, and every statement is a short sum (no
expression grows with the chain, so Python's compiler never recurses deeply).
Physical parameters are a run-time argument (the packed vector of
:meth:`underwalk.model.params.ChainParams.vector`), so changing a mass never
regenerates anything.

Cost per call is O(n^2) for D, C and h (n sine/cosine pairs, then pairwise
products and suffix sums) and O(n^3) for the unrolled Cholesky solve of the
forward dynamics, which is done in the absolute angles (``D_phi ddphi =
T^-T B u - h_phi``, then ``ddtheta = T^-1 ddphi``), so D never needs its
suffix sums there.

The module is written to a cache directory, keyed by the chain's *structure*
(number of links, coordinate order, actuated joints) and by the source of
this generator; it is published atomically (unique temporary file, compile
and import check, then ``os.replace``), so a module that fails to compile is
never cached. numba's own cache (``cache=True``) then skips the LLVM
compilation in later processes.

Cache directory: ``$UNDERWALK_CACHE_DIR``, else ``$XDG_CACHE_HOME/underwalk``,
else ``~/.cache/underwalk``. Bound on the chain size: :func:`max_links`
(``$UNDERWALK_MAX_LINKS``, default 12, :mod:`underwalk.limits`).

Generated kernels (all arrays float64, ``p`` the packed parameter vector):

=============================================  =====================================
``mass_matrix(q, p)``                          D(q), (n, n)
``coriolis_matrix(q, dq, p)``                  C(q, dq), (n, n), Christoffel form
``gravity_vector(q, p)``                       G(q), (n,)
``bias(q, dq, p)``                             C dq + G, (n,)
``mass_bias_into(q, dq, p, D, h)``             fills D (n, n) and h = C dq + G (n,)
``forward_dynamics(q, dq, u, p)``              ddq = D^-1 (B u - h), (n,)
``forward_dynamics_into(q, dq, u, p, out)``    same, into ``out``; no allocation
``plant_solve_into(D, h, u, out)``             out = D^-1 (B u - h) for D, h already evaluated
``foot_state(q, dq, p)``                       (x, y, vx, vy) of the free end; no allocation
``joint_point(q, p, i)``                       (x, y) of joint i (0 pivot .. n free end); no allocation
``kinetic_energy(q, dq, p)``                   K, scalar
``potential_energy(q, p)``                     P, scalar
``joint_positions(q, p)``                      p_0..p_n, (n+1, 2)
``com_positions(q, p)``                        centres of mass, (n, 2)
``foot_position(q, p)``                        free end, (2,)
``foot_path_into(Q, p, out)``                  free end at the N states of Q (N, n) into out (2, N)
``foot_velocity(q, dq, p)``                    free end velocity, (2,)
``foot_jacobian(q, p)``                        d foot / dq, (2, n)
=============================================  =====================================

``u`` has one entry per actuated joint (robot-coordinate order). The linear
solve is an unrolled Cholesky factorization (D is symmetric positive definite).
"""

from __future__ import annotations

import hashlib
import os
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..errors import UnderwalkError

__all__ = ["cache_dir", "structure_key", "load_kernels", "generate_source", "cache_entries", "clear_cache",
           "templated_module", "max_links", "check_links", "CodegenError", "cache_report"]

CODEGEN_VERSION = "8"
_HERE = Path(__file__).resolve().parent


def cache_dir() -> Path:
    """Directory where generated model modules are cached."""
    env = os.environ.get("UNDERWALK_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "underwalk"


def structure_key(order: tuple[int, ...], actuated: tuple[bool, ...], parents: tuple[int, ...] | None = None,
                  swing: int | None = None, motor_against: tuple[int, ...] | None = None) -> str:
    """Hash of everything the generated code depends on (a tree's parents and swing link, a motor map)."""
    h = hashlib.sha256()
    n = len(order)
    tree = "" if _is_chain(n, parents, swing) else f"|parents={tuple(parents)}|swing={swing}"
    if _has_motor_map(n, parents, motor_against):
        tree += f"|motor_against={tuple(motor_against)}"
    h.update(f"v{CODEGEN_VERSION}|order={order}|act={actuated}{tree}".encode())
    h.update((_HERE / "codegen.py").read_bytes())   # the generator; lagrange.py is not used by it
    return h.hexdigest()[:16]


def _is_chain(n: int, parents, swing) -> bool:
    return (parents is None or tuple(parents) == tuple(range(-1, n - 1))) and (swing is None or swing == n - 1)


def _has_motor_map(n: int, parents, motor_against) -> bool:
    """Whether some motor pushes against another link than its parent."""
    par = tuple(range(-1, n - 1)) if parents is None else tuple(parents)
    return motor_against is not None and tuple(motor_against) != par


# --------------------------------------------------------------------------- limits


def max_links() -> int:
    """Largest chain that is derived or generated: the bound ``links`` of :mod:`underwalk.limits`.

    ``$UNDERWALK_MAX_LINKS`` (default 12). The generated forward dynamics
    grows as n^3 statements (the unrolled Cholesky solve) and numba's compile
    time with it: about 1 s per kernel at 4 links, 2-5 s at 10-12 links
    (docs/benchmarks.md); the symbolic derivation grows as n^4.
    """
    from .. import limits

    return int(limits.get("links"))


def check_links(n: int, what: str = "model") -> None:
    """Raise :class:`ParameterError` if an ``n``-link chain exceeds :func:`max_links`.

    The message names the bound and the environment variable that raises it.
    """
    from .. import limits

    limits.check("links", n, f"a {n}-link chain ({what}; generated code and its compile time grow as n^3)")


# --------------------------------------------------------------------------- generation


class _Gen:
    """Straight-line code of the closed-form tree dynamics (lagrange.py docstring).

    A serial chain is the tree ``parents = (-1, 0, 1, ..., n-2)``; for it the
    printed statements are those of the chain generator (same sums, same
    order, so the same floating-point results).

    Names in the generated code (link index j, k = 0..n-1):
    ``l_j, m_j, c_j, J_j, g`` parameters; ``R_j`` subtree masses (link j and
    everything hanging from it); ``gk_j`` first moments; ``M_j`` = M_jj;
    ``ph_j, S_j, C_j`` absolute angles and their sine and cosine; ``w_j``
    absolute rates; ``cd_j_k, sd_j_k`` cos/sin(phi_j - phi_k) for j a strict
    ancestor of k (no other pair couples); ``Dp_j_k`` = D_phi; ``hp_j`` =
    h_phi; ``Dt_r_s``, ``ht_r`` in relative (tree) coordinates.
    """

    def __init__(self, order, actuated, parents=None, swing=None, motor_against=None):
        self.n = n = len(order)
        self.order = tuple(order)
        inv = [0] * n
        for k, j in enumerate(order):
            inv[j] = k
        self.inv = inv
        # actuated robot coordinates in robot order -> column of u
        self.act = [k for k in range(n) if actuated[order[k]]]
        par = tuple(range(-1, n - 1)) if parents is None else tuple(int(p) for p in parents)
        if len(par) != n or par[0] != -1 or any(not (0 <= par[i] < i) for i in range(1, n)):
            raise CodegenError(f"parents = {par}: need parents[0] = -1 and 0 <= parents[i] < i (topological order)")
        self.par = par
        self.swing = n - 1 if swing is None else int(swing)
        self.children = [[i for i in range(n) if par[i] == j] for j in range(n)]
        anc = []
        for i in range(n):
            a, p = [], par[i]
            while p >= 0:
                a.append(p)
                p = par[p]
            anc.append(sorted(a))
        self.anc = anc                                                  # strict ancestors, increasing
        self.desc = [sorted(k for k in range(n) if j in anc[k]) for j in range(n)]   # strict descendants
        self.path = anc[self.swing] + [self.swing]                      # links from the stance foot to the swing foot
        self.is_chain = par == tuple(range(-1, n - 1))
        # the motor map: motor col (robot coordinate act[col], link i) turns phi_i - phi_r, r = against[i];
        # its torque acts on the tree coordinates +(i and its ancestors) -(r and its ancestors)
        ag = par if motor_against is None else tuple(int(r) for r in motor_against)
        if len(ag) != n or any(not -1 <= r < n for r in ag):
            raise CodegenError(f"motor_against = {ag}: one link index (or -1, the ground) per link")
        self.against = ag
        self.motor = []                                                 # per column: {tree coordinate: +-1}
        for a in self.act:
            i = order[a]
            r = ag[i]
            up_i = set(anc[i]) | {i}
            up_r = (set(anc[r]) | {r}) if r >= 0 else set()
            self.motor.append({**{j: 1 for j in up_i - up_r}, **{j: -1 for j in up_r - up_i}})
        self.identity_motors = all(m == {order[a]: 1} for m, a in zip(self.motor, self.act))
        tt = ["0.0"] * n                                                # generalized force per tree coordinate
        for j in range(n):
            terms = [(sg, col) for col, m in enumerate(self.motor) for jj, sg in m.items() if jj == j]
            if not terms:
                continue
            e = "".join((f"u[{c}]" if k == 0 and sg > 0 else f"-u[{c}]" if k == 0 else
                         f" + u[{c}]" if sg > 0 else f" - u[{c}]") for k, (sg, c) in enumerate(terms))
            tt[j] = e if len(terms) == 1 and terms[0][0] > 0 else f"({e})"
        self.tau_theta = tt

    def motor_matrices(self):
        """``S`` (m, n): motor angles = S q (robot coordinates); ``Binv`` (m, m): motor torques from the
        generalized forces on the actuated coordinates, ``u = Binv (B u)[act]``."""
        n, m = self.n, len(self.act)
        S = np.zeros((m, n))
        for col, mot in enumerate(self.motor):
            for j, sg in mot.items():
                S[col, self.inv[j]] = float(sg)
        Bact = S[:, self.act].T
        return S, np.linalg.inv(Bact) if m else np.zeros((0, 0))

    def related(self, j, k):
        """Whether links j < k couple in K: j is an ancestor of k."""
        return j in self.anc[k]

    def pairs(self):
        return [(j, k) for k in range(self.n) for j in self.anc[k]] if not self.is_chain else \
            [(j, k) for j in range(self.n) for k in range(j + 1, self.n)]

    def _pairs_sorted(self):
        return sorted(self.pairs())

    @staticmethod
    def _sum(terms):
        return " + ".join(terms) if terms else "0.0"

    # ---- pieces
    def params(self):
        n = self.n
        ls = []
        for j in range(n):
            ls += [f"l_{j} = p[{j}]", f"m_{j} = p[{n + j}]", f"c_{j} = p[{2 * n + j}]", f"J_{j} = p[{3 * n + j}]"]
        ls.append(f"g = p[{4 * n}]")
        for k in reversed(range(n)):
            ch = self.children[k]
            ls.append(f"R_{k} = " + "".join(f"R_{c} + " for c in ch) + f"m_{k}" if ch else f"R_{k} = m_{k}")
        for k in range(n):
            ls.append(f"gk_{k} = m_{k}*c_{k}" + (f" + l_{k}*{self._below(k)}" if self.children[k] else ""))
        return ls

    def _below(self, k):
        """Mass hanging from the distal end of link k (an expression)."""
        ch = self.children[k]
        return f"R_{ch[0]}" if len(ch) == 1 else "(" + " + ".join(f"R_{c}" for c in ch) + ")"

    def diag(self):
        return [f"M_{j} = m_{j}*c_{j}*c_{j} + J_{j}" + (f" + l_{j}*l_{j}*{self._below(j)}" if self.children[j] else "")
                for j in range(self.n)]

    def _prox(self, j):
        """Index of the point at the proximal end of link j (0 the stance foot, i+1 the distal end of link i)."""
        return self.par[j] + 1

    def angles(self):
        inv = self.inv
        ls = [f"ph_0 = q[{inv[0]}]"]
        ls += [f"ph_{j} = ph_{self.par[j]} + q[{inv[j]}]" for j in range(1, self.n)]
        for j in range(self.n):
            ls += [f"S_{j} = math.sin(ph_{j})", f"C_{j} = math.cos(ph_{j})"]
        return ls

    def rates(self):
        inv = self.inv
        ls = [f"w_0 = dq[{inv[0]}]"]
        ls += [f"w_{j} = w_{self.par[j]} + dq[{inv[j]}]" for j in range(1, self.n)]
        return ls

    def pairs_cos(self):
        return [f"cd_{j}_{k} = C_{j}*C_{k} + S_{j}*S_{k}" for j, k in self._pairs_sorted()]

    def pairs_sin(self):
        return [f"sd_{j}_{k} = S_{j}*C_{k} - C_{j}*S_{k}" for j, k in self._pairs_sorted()]

    def dphi_offdiag(self):
        return [f"Dp_{j}_{k} = l_{j}*gk_{k}*cd_{j}_{k}" for j, k in self._pairs_sorted()]

    def dp(self, j, k):
        if j == k:
            return f"M_{j}"
        a, b = min(j, k), max(j, k)
        return f"Dp_{a}_{b}" if self.related(a, b) else None

    def hphi(self):
        """h_phi_j = sum_{k ~ j} M_jk sin(phi_j - phi_k) w_k^2 - g g_j S_j (C_phi dphi + G_phi), k over relatives."""
        n = self.n
        ls = [f"ww_{k} = w_{k}*w_{k}" for k in range(n)]
        ls += [f"a_{k} = gk_{k}*ww_{k}" for k in range(1, n)]
        ls += [f"b_{k} = l_{k}*ww_{k}" for k in range(n - 1) if self.children[k]]
        for j in range(n):
            terms = []
            up = " + ".join(f"a_{k}*sd_{j}_{k}" for k in self.desc[j])
            if up:
                terms.append(f"l_{j}*({up})")
            lo = " + ".join(f"b_{k}*sd_{k}_{j}" for k in self.anc[j])
            if lo:
                terms.append(f"- gk_{j}*({lo})")
            terms.append(f"- g*gk_{j}*S_{j}")
            e = " ".join(terms)
            ls.append(f"hp_{j} = " + ("-" + e[2:] if e.startswith("- ") else e))
        return ls

    def suffix_matrix(self, src, dst, symmetric):
        """dst_r_s = sum_{j in sub(r), k in sub(s)} src(j, k) (T^T A T); ``src`` maps (j, k) to a name or None (zero).

        ``sub(r)`` is link r and its descendants; for a chain these are suffix sums.
        """
        n, ch = self.n, self.children
        ls = []
        # U_j_k = sum_{i in sub(j)} src(i, k)
        for k in range(n):
            for j in reversed(range(n)):
                s = src(j, k)
                ls.append(f"U_{j}_{k} = " + self._sum([f"U_{c}_{k}" for c in ch[j]] + ([s] if s else [])))
        for r in range(n):
            s_lo = r if symmetric else 0
            for s in reversed(range(s_lo, n)):
                ls.append(f"{dst}_{r}_{s} = " + self._sum([f"{dst}_{r}_{c}" for c in ch[s]] + [f"U_{r}_{s}"]))
        return ls

    def suffix_vector(self, src, dst):
        ch = self.children
        return [f"{dst}_{r} = " + self._sum([f"{dst}_{c}" for c in ch[r]] + [f"{src}_{r}"]) for r in reversed(range(self.n))]

    def dtheta(self):
        return self.suffix_matrix(self.dp, "Dt", True)

    def robot_matrix(self, name, dst, symmetric):
        """Write the tree-coordinate scalars ``dst_r_s`` into array ``name`` in robot order."""
        n, o = self.n, self.order
        ls = []
        for a in range(n):
            for b in range(n):
                r, s = o[a], o[b]
                if symmetric and r > s:
                    r, s = s, r
                ls.append(f"{name}[{a}, {b}] = {dst}_{r}_{s}")
        return ls

    def robot_vector(self, name, dst):
        return [f"{name}[{a}] = {dst}_{self.order[a]}" for a in range(self.n)]

    def torque_phi(self):
        """f_j = (T^-T B u)_j - hp_j with (T^-T tau)_j = tau_theta_j - sum_{children c of j} tau_theta_c."""
        n = self.n
        tt = self.tau_theta
        ls = []
        for j in range(n):
            pos = [] if tt[j] == "0.0" else [tt[j]]
            neg = [tt[c] for c in self.children[j] if tt[c] != "0.0"]
            e = " - ".join(pos + neg) if pos else "".join(f"-{x}" if i == 0 else f" - {x}" for i, x in enumerate(neg))
            ls.append(f"f_{j} = {e} - hp_{j}" if e else f"f_{j} = -hp_{j}")
        return ls

    def cholesky(self, A, f, x):
        """Solve A x = f (A SPD, lower entries ``A(i, j)``, i >= j; None = 0) in unrolled straight-line code."""
        n = self.n
        ls = []
        for j in range(n):
            s = A(j, j) + "".join(f" - L_{j}_{k}*L_{j}_{k}" for k in range(j))
            ls.append(f"L_{j}_{j} = math.sqrt({s})")
            ls.append(f"r_{j} = 1.0 / L_{j}_{j}")
            for i in range(j + 1, n):
                s = (A(i, j) or "0.0") + "".join(f" - L_{i}_{k}*L_{j}_{k}" for k in range(j))
                ls.append(f"L_{i}_{j} = ({s})*r_{j}")
        for i in range(n):
            s = f(i) + "".join(f" - L_{i}_{k}*z_{k}" for k in range(i))
            ls.append(f"z_{i} = ({s})*r_{i}")
        for i in reversed(range(n)):
            s = f"z_{i}" + "".join(f" - L_{k}_{i}*{x}_{k}" for k in range(i + 1, n))
            ls.append(f"{x}_{i} = ({s})*r_{i}")
        return ls

    # ---- kernels
    def mass_bias_body(self, D="D", h="h"):
        return (self.params() + self.diag() + self.angles() + self.rates() + self.pairs_cos() + self.pairs_sin()
                + self.dphi_offdiag() + self.hphi() + self.dtheta() + self.suffix_vector("hp", "ht")
                + self.robot_matrix(D, "Dt", True) + self.robot_vector(h, "ht"))

    def forward_body(self, out="out"):
        n = self.n
        ls = (self.params() + self.diag() + self.angles() + self.rates() + self.pairs_cos() + self.pairs_sin()
              + self.dphi_offdiag() + self.hphi() + self.torque_phi())
        ls += self.cholesky(lambda i, j: self.dp(i, j), lambda i: f"f_{i}", "ap")
        # ddtheta_r = ddphi_r - ddphi_parent(r); robot order
        ls.append(f"{out}[{self.inv[0]}] = ap_0")
        for r in range(1, n):
            ls.append(f"{out}[{self.inv[r]}] = ap_{r} - ap_{self.par[r]}")
        return ls


_NAME = re.compile(r"[A-Za-z_][A-Za-z_0-9]*")


def _prune(lines, ret=None):
    """Drop assignments to scalars nothing reads (numba's compile time grows with every statement).

    ``lines`` are straight-line statements ``target = expr``; a target with
    an index (``D[0, 1] = ...``) is an output and always kept, as is what
    ``ret`` names.
    """
    needed = set(_NAME.findall(ret or ""))
    kept = []
    for ln in reversed(lines):
        target, _, expr = ln.partition(" = ")
        if "[" in target or target.strip() in needed or not _:      # (strip: assignments inside an if block)
            kept.append(ln)
            needed.update(_NAME.findall(expr if _ else ln))
            if "[" in target:
                needed.update(_NAME.findall(target))
    return kept[::-1]


def _function(name, args, lines, ret=None, inline=False):
    # the *_into kernels are called from compiled loops: inline them there (no call
    # boundary, so no reference counting of the array arguments on every call)
    opt = ', inline="always"' if inline else ""
    out = ["", "", f"@njit(cache=True, error_model=\"numpy\"{opt})", f"def {name}({', '.join(args)}):"]
    out += ["    " + ln for ln in _prune(lines, ret)]
    if ret is not None:
        out.append(f"    return {ret}")
    return out


def generate_source(order: tuple[int, ...], actuated: tuple[bool, ...], parents: tuple[int, ...] | None = None,
                    swing: int | None = None, motor_against: tuple[int, ...] | None = None) -> str:
    """Python/numba source of the kernels of a chain or tree structure.

    Parameters
    ----------
    order : tuple of int
        Robot ordering of the tree coordinates (``q[k] = theta[order[k]]``).
    actuated : tuple of bool
        Actuated joints (link order).
    parents : tuple of int, optional
        ``parents[i]``: the link whose distal end link ``i`` hangs from
        (``-1`` for link 0, the stance foot's link; ``parents[i] < i``).
        Default: the serial chain ``(-1, 0, ..., n-2)``.
    swing : int, optional
        Link whose distal end is the swing foot (default ``n - 1``).
    motor_against : tuple of int, optional
        The link each link's motor pushes against (default: its parent; see
        :class:`underwalk.model.params.ChainParams`). The kernels take motor
        torques; the module's ``MOTOR_S`` (motor angles ``= S q``) and
        ``MOTOR_INV`` (motor torques from the generalized forces on the
        actuated coordinates) serve the controllers.

    Returns
    -------
    str
        The module text: straight-line code of the closed form of
        :mod:`underwalk.model.lagrange` (O(n^2) statements per kernel, O(n^3)
        for the unrolled Cholesky solve), no loops, no slice assignments.
        For a chain the text is that of the chain generator.
    """
    G = _Gen(order, actuated, parents, swing, motor_against)
    n = G.n
    S, Binv = G.motor_matrices()
    check_links(n, "generated kernels")
    src = [
        '"""Generated by underwalk.model.codegen: do not edit (regenerated when stale)."""',
        "import math",
        "import numpy as np",
        "from numba import njit",
        f"N = {n}",
        f"ORDER = {G.order!r}",
        f"ACTUATED = {tuple(G.act)!r}",
        "# the motor map: motor angles = MOTOR_S q; motor torques u = MOTOR_INV (B u)[ACTUATED]",
        f"MOTOR_IDENTITY = {G.identity_motors!r}",
        f"MOTOR_S = np.array({S.tolist()!r}).reshape({S.shape[0]}, {n})",
        f"MOTOR_INV = np.array({Binv.tolist()!r}).reshape({Binv.shape[0]}, {Binv.shape[0]})",
    ]
    if not G.is_chain or G.swing != n - 1:
        src += [f"PARENTS = {G.par!r}", f"SWING = {G.swing}"]
    base = G.params() + G.diag() + G.angles()
    src += _function("mass_matrix", ["q", "p"],
                     base + G.pairs_cos() + G.dphi_offdiag() + G.dtheta()
                     + [f"D = np.empty(({n}, {n}))"] + G.robot_matrix("D", "Dt", True), "D")

    # C_phi[j, k] = M_jk sin(phi_j - phi_k) w_k; M_jk = l_j gk_k for j an ancestor of k, 0 for unrelated links
    def cphi(j, k):
        if j == k:
            return "0.0"
        if not G.related(min(j, k), max(j, k)):
            return None
        if j < k:
            return f"l_{j}*gk_{k}*sd_{j}_{k}*w_{k}"
        return f"(-l_{k}*gk_{j}*sd_{k}_{j}*w_{k})"
    src += _function("coriolis_matrix", ["q", "dq", "p"],
                     base + G.rates() + G.pairs_sin() + G.suffix_matrix(cphi, "Ct", False)
                     + [f"C = np.empty(({n}, {n}))"] + G.robot_matrix("C", "Ct", False), "C")
    src += _function("gravity_vector", ["q", "p"],
                     G.params() + G.angles() + [f"gp_{j} = -g*gk_{j}*S_{j}" for j in range(n)]
                     + G.suffix_vector("gp", "gt") + [f"G = np.empty({n})"] + G.robot_vector("G", "gt"), "G")
    src += _function("bias", ["q", "dq", "p"],
                     base + G.rates() + G.pairs_sin() + G.hphi() + G.suffix_vector("hp", "ht")
                     + [f"h = np.empty({n})"] + G.robot_vector("h", "ht"), "h")
    src += _function("mass_bias_into", ["q", "dq", "p", "D", "h"], G.mass_bias_body(), inline=True)
    src += _function("forward_dynamics_into", ["q", "dq", "u", "p", "out"], G.forward_body(), inline=True)
    # the plant's solve when D and h are already evaluated (the controller's): robot coordinates
    ps = [f"f_{a} = " + (f"{G.tau_theta[G.order[a]]} - h[{a}]" if G.tau_theta[G.order[a]] != "0.0" else f"-h[{a}]")
          for a in range(n)]
    ps += G.cholesky(lambda i, j: f"D[{i}, {j}]", lambda i: f"f_{i}", "x")
    ps += [f"out[{a}] = x_{a}" for a in range(n)]
    src += _function("plant_solve_into", ["D", "h", "u", "out"], ps, inline=True)
    src += _function("forward_dynamics", ["q", "dq", "u", "p"],
                     [f"out = np.empty({n})", "forward_dynamics_into(q, dq, u, p, out)"], "out")
    kin = " + ".join([f"M_{j}*w_{j}*w_{j}" for j in range(n)]
                     + [f"2.0*Dp_{j}_{k}*w_{j}*w_{k}" for j, k in G._pairs_sorted()])
    src += _function("kinetic_energy", ["q", "dq", "p"],
                     base + G.rates() + G.pairs_cos() + G.dphi_offdiag() + [f"K = 0.5*({kin})"], "K")
    src += _function("potential_energy", ["q", "p"],
                     G.params() + G.angles() + ["P = g*(" + " + ".join(f"gk_{j}*C_{j}" for j in range(n)) + ")"], "P")
    # points: x_0 the stance foot (link 0's proximal end), x_{j+1} the distal end of link j
    jp = [f"X = np.empty(({n + 1}, 2))", "X[0, 0] = 0.0", "X[0, 1] = 0.0", "x_0 = 0.0", "y_0 = 0.0"]
    for j in range(n):
        a = G._prox(j)
        jp += [f"x_{j + 1} = x_{a} + l_{j}*S_{j}", f"y_{j + 1} = y_{a} + l_{j}*C_{j}",
               f"X[{j + 1}, 0] = x_{j + 1}", f"X[{j + 1}, 1] = y_{j + 1}"]
    src += _function("joint_positions", ["q", "p"], G.params() + G.angles() + jp, "X")
    cp = [f"X = np.empty(({n}, 2))", "x_0 = 0.0", "y_0 = 0.0"]
    for j in range(n):
        a = G._prox(j)
        cp += [f"X[{j}, 0] = x_{a} + c_{j}*S_{j}", f"X[{j}, 1] = y_{a} + c_{j}*C_{j}"]
        if G.children[j]:
            cp += [f"x_{j + 1} = x_{a} + l_{j}*S_{j}", f"y_{j + 1} = y_{a} + l_{j}*C_{j}"]
    src += _function("com_positions", ["q", "p"], G.params() + G.angles() + cp, "X")
    path = G.path
    src += _function("foot_position", ["q", "p"],
                     G.params() + G.angles()
                     + ["X = np.empty(2)", "X[0] = " + " + ".join(f"l_{j}*S_{j}" for j in path),
                        "X[1] = " + " + ".join(f"l_{j}*C_{j}" for j in path)], "X")
    # d foot / d theta_r = sum_{j on the path, j in sub(r)} l_j (C_j, -S_j): zero off the path
    s0 = path[-1]
    fj = [f"jx_{s0} = l_{s0}*C_{s0}", f"jy_{s0} = -l_{s0}*S_{s0}"]
    for r, nxt in zip(reversed(path[:-1]), reversed(path[1:])):
        fj += [f"jx_{r} = jx_{nxt} + l_{r}*C_{r}", f"jy_{r} = jy_{nxt} - l_{r}*S_{r}"]
    fj.append(f"Jf = np.empty((2, {n}))")
    for a in range(n):
        r = G.order[a]
        fj += ([f"Jf[0, {a}] = jx_{r}", f"Jf[1, {a}] = jy_{r}"] if r in path
               else [f"Jf[0, {a}] = 0.0", f"Jf[1, {a}] = 0.0"])
    src += _function("foot_jacobian", ["q", "p"], G.params() + G.angles() + fj, "Jf")
    src += _function("foot_velocity", ["q", "dq", "p"],
                     G.params() + G.angles() + G.rates()
                     + ["V = np.empty(2)", "V[0] = " + " + ".join(f"l_{j}*w_{j}*C_{j}" for j in path),
                        "V[1] = -(" + " + ".join(f"l_{j}*w_{j}*S_{j}" for j in path) + ")"], "V")
    # the free end at many states (rows of Q, (N, n)) into out (2, N): foot_position's arithmetic in one loop
    src += _function("foot_path_into", ["Q", "p", "out"],
                     G.params() + ["for k in range(Q.shape[0]):", "    q = Q[k]"] + ["    " + ln for ln in G.angles()]
                     + ["    out[0, k] = " + " + ".join(f"l_{j}*S_{j}" for j in path),
                        "    out[1, k] = " + " + ".join(f"l_{j}*C_{j}" for j in path)])
    # allocation-free scalar variants for guards and event functions in compiled loops
    src += _function("foot_state", ["q", "dq", "p"],
                     G.params() + G.angles() + G.rates()
                     + ["x = " + " + ".join(f"l_{j}*S_{j}" for j in path),
                        "y = " + " + ".join(f"l_{j}*C_{j}" for j in path),
                        "vx = " + " + ".join(f"l_{j}*w_{j}*C_{j}" for j in path),
                        "vy = -(" + " + ".join(f"l_{j}*w_{j}*S_{j}" for j in path) + ")"],
                     "(x, y, vx, vy)", inline=True)
    nosc = [ln for ln in G.params() + G.angles() if not ln.startswith(("S_", "C_"))]
    if G.is_chain:
        jp1 = ["x = 0.0", "y = 0.0"]
        for j in range(n):
            jp1 += [f"if i > {j}:", f"    x += l_{j}*math.sin(ph_{j})", f"    y += l_{j}*math.cos(ph_{j})"]
    else:     # point i > 0 is the distal end of link i-1: the sum over that link's path from the stance foot
        jp1 = ["x = 0.0", "y = 0.0"]
        for i in range(1, n + 1):
            links = G.anc[i - 1] + [i - 1]
            jp1 += [f"{'if' if i == 1 else 'elif'} i == {i}:",
                    "    x = " + " + ".join(f"l_{j}*math.sin(ph_{j})" for j in links),
                    "    y = " + " + ".join(f"l_{j}*math.cos(ph_{j})" for j in links)]
    src += _function("joint_point", ["q", "p", "i"], nosc + jp1, "(x, y)", inline=True)
    return "\n".join(src) + "\n"


# --------------------------------------------------------------------------- cache


class CodegenError(UnderwalkError, RuntimeError):
    """Generated code failed to compile or import; nothing was cached."""


#: First line of every generated module: the SHA-256 of the rest of the file.
_SEAL = "# underwalk-sha256: "


def _seal(text: str) -> str:
    """Prefix ``text`` with its content hash (checked by :func:`_read_sealed` on every load)."""
    return f"{_SEAL}{hashlib.sha256(text.encode()).hexdigest()}\n{text}"


def _read_sealed(path: Path) -> tuple[str | None, str]:
    """The module text if ``path`` is complete and unmodified, else ``(None, reason)``."""
    try:
        raw = path.read_bytes()
    except OSError as e:
        return None, f"unreadable ({e.strerror})"
    head, sep, body = raw.partition(b"\n")
    if not head.startswith(_SEAL.encode()) or not sep:
        return None, "no content hash (truncated, edited, or written by an older version)"
    if hashlib.sha256(body).hexdigest() != head[len(_SEAL):].decode(errors="replace").strip():
        return None, f"content hash mismatch ({len(raw)} bytes: truncated or edited)"
    try:
        return body.decode(), "ok"
    except UnicodeDecodeError:
        return None, "not UTF-8"


def _check_source(text: str, path: Path, name: str | None = None) -> None:
    """Byte-compile and execute ``text`` (written at ``path``) in a scratch namespace; raise CodegenError if it fails.

    Catches what a bad generator produces: SyntaxError, RecursionError or
    MemoryError of Python's compiler on a huge expression, and import errors.
    """
    try:
        code = compile(text, str(path), "exec")
        exec(code, {"__name__": f"_underwalk_check_{path.stem}", "__file__": str(path)})
    except (SyntaxError, RecursionError, MemoryError, ImportError, NameError, TypeError, ValueError) as e:
        raise CodegenError(f"generated module {name or path.name} does not compile or import"
                           f" ({type(e).__name__}: {e}); it was not cached") from e


def _publish(path: Path, text: str) -> None:
    """Write ``text`` (sealed with its hash) to a unique temporary file beside ``path``, check it, rename it into place.

    A module that fails :func:`_check_source` never reaches ``path``, so no
    later process finds a broken module in the cache.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    sealed = _seal(text)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(sealed)
        os.chmod(tmp, 0o644)          # mkstemp makes 0600; a shared cache must be readable by all
        _check_source(sealed, Path(tmp), path.name)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# ---- numba's files beside a module: <dir>/__pycache__/<module>.<function>-<line>.py311[.k].nbi|.nbc


def _numba_files(d: Path, name: str) -> list[Path]:
    pyc = d / "__pycache__"
    if not pyc.is_dir():
        return []
    return sorted(f for f in pyc.glob(f"{name}.*") if f.suffix in (".nbi", ".nbc"))


def _numba_file_ok(f: Path) -> bool:
    """Whether numba can read ``f``.

    An index (``.nbi``) is unpickled as numba does (its version, then
    ``(stamp, overloads)``; plain data) and every data file it names must
    exist. A data file (``.nbc``) is walked opcode by opcode
    (:func:`pickletools.genops`, nothing executed: unpickling it for real
    would import the module) and must end exactly at its STOP opcode, which a
    truncated file does not.
    """
    import pickle
    import pickletools

    try:
        with open(f, "rb") as fh:
            if f.suffix == ".nbi":
                pickle.load(fh)
                _stamp, overloads = pickle.loads(fh.read())
                return all((f.parent / str(data_name)).is_file() for data_name in dict(overloads).values())
            raw = fh.read()
        last = None
        for op, _arg, pos in pickletools.genops(raw):
            last = (op.name, pos)
        return last is not None and last[0] == "STOP" and last[1] == len(raw) - 1
    except Exception:       # UnpicklingError, EOFError, ValueError, ... of a truncated or garbled file
        return False


def _damaged_numba_files(d: Path, name: str) -> list[Path]:
    """Files of the functions of module ``name`` with at least one unreadable file (index or data)."""
    files = _numba_files(d, name)
    bad_groups = {f.name.split(".py", 1)[0] for f in files if not _numba_file_ok(f)}
    return [f for f in files if f.name.split(".py", 1)[0] in bad_groups]


def _install_numba_guard() -> None:
    """Make numba treat an unreadable cache file of a generated module as a cache miss.

    numba unpickles its index (``.nbi``) and data (``.nbc``) files lazily, on
    a function's first call, and a truncated file raised ``UnpicklingError``
    / ``EOFError`` on every later run. This wraps the two readers of
    :class:`numba.core.caching.IndexDataCacheFile` (numba's own API for its
    cache files): for files of underwalk's generated modules only
    (``__pycache__/underwalk_*``), a file that does not load is removed with
    one warning and reported as missing, so numba recompiles and overwrites
    it. Checking at the point of use costs nothing on a healthy cache
    (validating every file up front cost 0.3 s per warm start).
    """
    try:       # numba's cache-file reader (numba 0.68); another numba without it: no guard, numba's behaviour
        from numba.core import caching

        cls = caching.IndexDataCacheFile
        load_index, load_data = cls._load_index, cls._load_data
        cls._data_path  # noqa: B018  (used below: fail here, not on the first damaged file)
    except (ImportError, AttributeError):
        return
    if getattr(cls, "_underwalk_guard", False):
        return

    def ours(path) -> bool:
        path = Path(path)
        return path.parent.name == "__pycache__" and path.name.startswith("underwalk_")

    def damaged(path, err) -> None:
        path = Path(path)
        _warn(("numba", str(path)), f"numba's compiled code {path} was damaged ({type(err).__name__}: {err});"
              " removed it, numba recompiles")
        path.unlink(missing_ok=True)

    def _load_index(self):
        try:
            return load_index(self)
        except Exception as e:
            if not ours(self._index_path):
                raise
            damaged(self._index_path, e)
            return {}

    def _load_data(self, name):
        try:
            return load_data(self, name)
        except OSError:
            raise
        except Exception as e:
            path = self._data_path(name)
            if not ours(path):
                raise
            damaged(path, e)
            raise FileNotFoundError(path) from e      # IndexDataCacheFile.load: OSError -> cache miss

    cls._load_index = _load_index
    cls._load_data = _load_data
    cls._underwalk_guard = True


# ---- where the cache is, and whether it can be written


_STATE: dict = {}      # cache dir (str) -> (kind, detail); kind in ok | readonly | unusable
_OVERLAY: dict = {}    # cache dir (str) -> temporary directory used instead (this process only)
_WARNED: set = set()


def _warn(key, msg: str) -> None:
    """One line on stderr, once per process and ``key``."""
    if key not in _WARNED:
        _WARNED.add(key)
        _say(msg)


def _probe(d: Path) -> tuple[str, str]:
    """Classify the cache directory: ``ok`` (writable), ``readonly`` or ``unusable`` (with the reason)."""
    if os.environ.get("UNDERWALK_CACHE_READONLY", "").strip() not in ("", "0"):
        return ("readonly", "UNDERWALK_CACHE_READONLY is set") if d.is_dir() else \
            ("unusable", "UNDERWALK_CACHE_READONLY is set and the directory does not exist")
    if d.exists() and not d.is_dir():
        return "unusable", "it is not a directory"
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        return "unusable", f"it cannot be created ({e.strerror})"
    try:
        (d / "__pycache__").mkdir(exist_ok=True)
        for sub in (d, d / "__pycache__"):
            tempfile.TemporaryFile(dir=sub).close()
    except OSError as e:
        return "readonly", f"it is not writable ({e.strerror})"
    return "ok", "writable"


def _state(d: Path) -> tuple[str, str]:
    key = str(d)
    if key not in _STATE:
        _STATE[key] = _probe(d)
    return _STATE[key]


def _overlay(d: Path) -> Path:
    """This process's temporary cache used instead of ``d`` (removed at exit)."""
    key = str(d)
    if key not in _OVERLAY:
        import atexit
        import shutil

        tmp = Path(tempfile.mkdtemp(prefix="underwalk-cache-"))
        atexit.register(shutil.rmtree, tmp, True)
        _OVERLAY[key] = tmp
    return _OVERLAY[key]


def cache_entries() -> list[Path]:
    """The generated modules in the cache (model kernels and simulators)."""
    d = cache_dir()
    return sorted(d.glob("underwalk_*.py")) if d.is_dir() else []


def cache_report() -> str:
    """What ``underwalk cache info`` prints: the directory's state and every module with its check.

    Each generated module is checked against its content hash and its numba
    files by unpickling them (what numba does when it loads them), so a
    damaged entry is reported as such instead of counted.
    """
    d = cache_dir()
    if not d.exists():
        return f"{d}: does not exist yet (0 generated modules); it is created on first use"
    if not d.is_dir():
        return (f"{d}: not a directory (a file of {d.stat().st_size} bytes): not usable as the cache;"
                " underwalk generates code in a temporary directory instead (one warning per run)."
                " Remove the file or set UNDERWALK_CACHE_DIR to a directory.")
    kind, why = _probe(d)
    entries = cache_entries()
    head = {"ok": "writable", "readonly": f"read-only ({why}): modules found here are used as they are,"
            " missing or damaged ones are generated in a temporary directory for each run",
            "unusable": f"not usable ({why})"}[kind]
    lines = [f"{d}: {len(entries)} generated modules; {head}"]
    for p in entries:
        text, reason = _read_sealed(p)
        nb = _numba_files(d, p.stem)
        bad = [f for f in nb if not _numba_file_ok(f)]
        status = "ok" if text is not None else f"DAMAGED: {reason}"
        nbs = f"{len(nb)} numba files" + (f", {len(bad)} DAMAGED ({', '.join(f.name for f in bad)})" if bad else "")
        size = p.stat().st_size / 1024
        lines.append(f"  {p.name}  {size:.0f} kB  {status}; {nbs}")
    if any("DAMAGED" in ln for ln in lines[1:]):
        lines.append("damaged entries are removed and regenerated by the next run that needs them"
                     " (or now: underwalk cache clear)")
    return "\n".join(lines)


def clear_cache() -> int:
    """Delete the generated modules and numba's compiled code for them; returns files removed."""
    import shutil

    d = cache_dir()
    if not d.is_dir():
        return 0
    n = 0
    for p in [*cache_entries(), *d.glob(".underwalk_*.tmp")]:
        p.unlink(missing_ok=True)
        n += 1
    pyc = d / "__pycache__"
    if pyc.is_dir():
        n += sum(1 for _ in pyc.iterdir())
        shutil.rmtree(pyc, ignore_errors=True)
    return n


def _exec_module(path: Path, name: str, text: str):
    """Import the verified ``text`` as module ``name`` with ``__file__ = path`` (numba caches beside it)."""
    import types

    module = types.ModuleType(name)
    module.__file__ = str(path)
    sys.modules[name] = module
    try:
        exec(compile(text, str(path), "exec"), module.__dict__)
    except BaseException:
        del sys.modules[name]
        raise
    return module


def _remove_entry(d: Path, name: str) -> None:
    (d / f"{name}.py").unlink(missing_ok=True)
    for f in _numba_files(d, name):
        f.unlink(missing_ok=True)


def _load(name: str, make_text) -> tuple[object, Path, bool]:
    """Import the generated module ``name`` from the cache, (re)generating it when missing or damaged.

    Parameters
    ----------
    name : str
        Module name (also the file name without ``.py``).
    make_text : callable
        Returns the module source (without the hash line); called only when
        the module has to be generated.

    Returns
    -------
    module, path, generated

    Notes
    -----
    * Writable cache: a module whose content hash does not match, or that
      fails to import, is removed with its numba files and regenerated, with
      one warning; numba files that do not load are removed when numba first
      reads them (numba then recompiles), with one warning
      (:func:`_install_numba_guard`).
    * Read-only cache (or ``UNDERWALK_CACHE_READONLY=1``): a complete, valid
      module and its valid numba files are copied (times preserved, so
      numba's staleness stamps still match) into a per-process temporary
      directory and used from there, silently; a missing or damaged module is
      generated there, with one warning. Nothing is written to the cache.
    * A cache path that is a file or cannot be created: everything happens in
      the temporary directory, with one warning.
    """
    if name in sys.modules:
        mod = sys.modules[name]
        return mod, Path(mod.__file__), False
    d = cache_dir()
    kind, why = _state(d)
    src = d / f"{name}.py"
    if kind == "unusable":
        _warn(("unusable", str(d)), f"the code cache {d} is not usable ({why}); using the temporary directory"
              f" {_overlay(d)} for this run (set UNDERWALK_CACHE_DIR to a writable directory to keep the code)")
        d = _overlay(d)
        src = d / f"{name}.py"
        kind = "ok"
    text, reason = (_read_sealed(src) if src.exists() else (None, "missing"))
    if kind == "readonly":
        dst_dir = _overlay(d)
        dst = dst_dir / f"{name}.py"
        if dst.exists():
            text, reason = _read_sealed(dst)
        elif text is not None:
            import shutil

            (dst_dir / "__pycache__").mkdir(exist_ok=True)
            shutil.copy2(src, dst)
            for f in _numba_files(d, name):
                if _numba_file_ok(f):
                    shutil.copy2(f, dst_dir / "__pycache__" / f.name)
        else:
            _warn(("readonly", str(d)), f"the code cache {d} is read-only ({why}) and its {name}.py is {reason};"
                  f" generating it in the temporary directory {dst_dir} for this run")
        d, src = dst_dir, dst
    elif text is None and src.exists():
        _warn(("damaged", name), f"the cached module {src} was damaged ({reason}); removed it and its compiled"
              " code, regenerating")
        _remove_entry(d, name)
    _install_numba_guard()
    if text is not None:
        try:
            return _exec_module(src, name, text), src, False
        except Exception as e:          # valid bytes that no longer import (e.g. a changed numba)
            _warn(("import", name), f"the cached module {src} does not import ({type(e).__name__}: {e});"
                  " regenerating it")
            _remove_entry(d, name)
    _publish(src, make_text())
    text, reason = _read_sealed(src)
    if text is None:                   # pragma: no cover - the file was just written and checked
        raise CodegenError(f"{src}: {reason} right after writing it (is another process corrupting the cache?)")
    return _exec_module(src, name, text), src, True


_TEMPLATED: dict = {}


def templated_module(model, template, prefix: str, imports: str, extra_sources=(), fill=None):
    """A compiled module built from a template for one model structure.

    ``template`` is a path or a sequence of paths (concatenated in order);
    ``fill`` maps marker lines of the text (``# @@NAME@@ ...``) to generated
    source put in their place (the integrator's written-out trial steps).
    The text gets a header that imports ``imports`` from the
    model's generated kernel module (and the constraint evaluator); it is
    written to the cache under a name hashing the model structure, the
    template and ``extra_sources`` (files it depends on), and imported, so
    numba's cache sits beside it. Used by the step simulator and the
    Acrobot-embedding controller.
    """
    gen_name = model.kernel_path.stem
    templates = (template,) if isinstance(template, (str, Path)) else tuple(template)
    fill = dict(fill or {})
    key = (gen_name, tuple(str(t) for t in templates), tuple(sorted(fill.items())))
    if key in _TEMPLATED:
        return _TEMPLATED[key]
    # several templates are concatenated in order (e.g. a controller, then the integrator that calls it)
    text = "\n\n".join(Path(t).read_text() for t in templates)
    for marker, generated in fill.items():
        lines = text.split("\n")
        at = [i for i, line in enumerate(lines) if line.startswith(marker)]
        if len(at) != 1:
            raise CodegenError(f"{templates[-1]}: {len(at)} lines start with the marker {marker!r} (expected one)")
        lines[at[0]] = generated
        text = "\n".join(lines)
    template = templates[-1]
    h = hashlib.sha256()
    h.update(gen_name.encode())
    h.update(text.encode())
    for extra in extra_sources:
        h.update(Path(extra).read_bytes())
    name = f"{prefix}_{h.hexdigest()[:16]}"
    header = (f'"""Generated from {Path(template).name} for {gen_name}: do not edit."""\n'
              f"from {gen_name} import ({imports})\n"
              "from underwalk.constraints._compiled import eval_packed\n")
    module, _path, _generated = _load(name, lambda: header + text)
    _TEMPLATED[key] = module
    return module


def _say(msg: str) -> None:
    print(f"underwalk: {msg}", file=sys.stderr, flush=True)


#: Chains with at least this many links report code generation on stderr.
PROGRESS_MIN_LINKS = 8


_BIG: dict = {}        # generated module name -> number of links, for the compile progress lines


def _announce_compiles(name: str, n: int) -> None:
    """One stderr line when numba starts compiling a kernel of a big model (its first call, no cache yet).

    numba compiles lazily; at 10-12 links a kernel takes seconds, so the
    user is told which one and that it is cached afterwards. Uses numba's
    event API (``numba:compile``); kernels found in numba's cache stay quiet.
    """
    from numba.core import event

    _BIG[name] = n
    if getattr(_announce_compiles, "installed", False):
        return

    class _Listener(event.Listener):
        def on_start(self, ev):
            disp = ev.data.get("dispatcher")
            func = getattr(disp, "py_func", None)
            mod = getattr(func, "__module__", "")
            if mod not in _BIG:
                return
            src = Path(func.__code__.co_filename)
            if any((src.parent / "__pycache__").glob(f"{mod}.{func.__qualname__}-*.nbi")):
                return
            _say(f"compiling {func.__qualname__} of the {_BIG[mod]}-link model (first use; seconds at this size,"
                 " cached for later runs)")

        def on_end(self, ev):
            pass

    event.register("numba:compile", _Listener())
    _announce_compiles.installed = True


def load_kernels(order: tuple[int, ...], actuated: tuple[bool, ...], parents: tuple[int, ...] | None = None,
                 swing: int | None = None, motor_against: tuple[int, ...] | None = None):
    """Return the compiled kernel module for a chain or tree structure.

    Parameters
    ----------
    order, actuated
        Structure of the chain (see :class:`underwalk.model.chain.Coordinates`).
    parents, swing
        A tree's parent table and swing-foot link (:func:`generate_source`);
        default the serial chain.
    motor_against
        The motor map (:func:`generate_source`); default every motor on its own joint.

    Returns
    -------
    module, path, bool
        The imported module, the path of its source, and whether it was
        generated in this call (cache miss).

    Raises
    ------
    ParameterError
        The chain has more links than :func:`max_links`.
    CodegenError
        The generated module does not compile (nothing is cached).
    """
    import time

    n = len(order)
    check_links(n, "generated kernels")
    chain = _is_chain(n, parents, swing)
    mmap = _has_motor_map(n, parents, motor_against)
    ag = tuple(int(r) for r in motor_against) if mmap else None
    if not chain:
        parents, swing = tuple(int(p) for p in parents), (n - 1 if swing is None else int(swing))
    if not chain or mmap:
        _Gen(order, actuated, parents, swing, ag)    # check the tables before anything is hashed or written
    key = structure_key(order, actuated, None if chain else parents, None if chain else swing, ag)
    name = f"underwalk_gen_{key}"
    t0 = time.perf_counter()
    if chain and not mmap:
        def make():
            return generate_source(order, actuated)
    else:
        def make():
            return generate_source(order, actuated, parents, swing, ag)
    module, path, generated = _load(name, make)
    if n >= PROGRESS_MIN_LINKS:
        _announce_compiles(name, n)
    if generated and n >= PROGRESS_MIN_LINKS:
        _say(f"generated the {n}-link model kernels ({path.stat().st_size // 1024} kB, {time.perf_counter() - t0:.2f} s);"
             " numba compiles each kernel on its first call (seconds each at this size)")
    return module, path, generated
