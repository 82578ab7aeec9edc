r"""The gait-design problem in CasADi: exact derivatives (automatic differentiation) and IPOPT.

:class:`~underwalk.design.problem.GaitProblem` evaluates a design vector with numpy and the compiled
kernels; this module states the same formulation (the same Bezier parameterization, impact map,
relabeling, zero-dynamics orbit, Clenshaw-Curtis quadrature, objective and every named constraint)
as one CasADi ``SX`` expression graph of the design vector ``x`` and a parameter vector ``p`` (the
targets, the limits and the motor constants), so that gradients and Jacobians are exact (algorithmic
differentiation) instead of forward finite differences.

Where the expressions come from
-------------------------------
The robot's model is the package's own SymPy derivation (:attr:`underwalk.model.dynamics.Model.symbolic`,
:mod:`underwalk.model.lagrange`): the mass matrix ``D(q)``, the bias ``C(q, dq) dq + G(q)``, the gravity
vector ``G(q)``, the swing-foot position and the links' centres of mass. :func:`sympy_to_casadi` walks
those expression trees (``Add``, ``Mul``, ``Pow``, ``sin``, ``cos``, symbols, numbers; nothing is
evaluated as text) into ``SX``, with the robot's parameter values substituted as constants. From them,
with CasADi's differentiation:

* the swing-foot velocity ``J_foot(q) dq`` and the stance ground reaction ``F = d^2/dt^2 (sum m_i r_ci)
  + (0, M g)`` (Newton on the centre of mass, :func:`underwalk.model.contact.ground_reaction_along`);
* the impact map of Hurmuzlu-Marghitu in extended coordinates (:func:`underwalk.model.contact.impact`):
  ``[[D_e, E^T], [E, 0]] (dq_e+, -F) = (D_e dq_e-, 0)`` with ``D_e = [[D, W^T], [W, M I]]``,
  ``W = d(sum m_i r_ci)/dq``, ``E = [J_foot, I]``, one symbolic linear solve;
* the relabeling (:func:`underwalk.model.contact.relabel`): linear in the angles plus multiples of
  ``2 pi`` (a ``floor``, whose derivative is zero).

Functions are built once per robot and problem shape and kept in memory (:func:`functions`; the
:data:`CACHE_SHAPES` most recently used): a second design of the same robot, degree, grid and objective,
at another speed or with other limits, reuses them (the targets and limits are parameters, not constants).

:func:`solve_ipopt` runs IPOPT (``casadi.nlpsol``) on the problem with the exact Jacobian of the
constraints and the exact Hessian of the Lagrangian (docs/design.md, "Solvers").
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .problem import POWER_SMOOTHING, GaitProblem

__all__ = ["available", "require", "sympy_to_casadi", "ADFunctions", "functions", "parameters", "solve_ipopt",
           "IpoptOutcome", "HESSIAN", "CACHE_SHAPES"]

#: the Hessian of the Lagrangian IPOPT uses: "exact" (CasADi's second derivatives) or "limited-memory" (L-BFGS
#: from the exact gradients). Exact is the default: measured on the CTU walker at 0.3 m/s, 18 iterations against
#: more than 1000 (not converged) with L-BFGS; on RABBIT at 1.05 m/s 15 iterations (docs/design.md, "Solvers")
HESSIAN = "exact"

_INSTALL = "pip install underwalk[design]"


def available() -> bool:
    """Whether CasADi (and with it IPOPT) can be imported."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        return False
    return True


def require(flag: str = "--solver ipopt"):
    """The ``casadi`` module, or a ParameterError naming ``flag`` and the install command."""
    try:
        import casadi
    except ImportError:
        raise ParameterError(f"{flag}: needs CasADi (which ships IPOPT), not installed here: {_INSTALL}"
                             " (or use --solver slsqp)") from None
    return casadi


# ----------------------------------------------------------------------------- SymPy -> CasADi


def sympy_to_casadi(expr, env: dict, memo: dict | None = None):
    """A CasADi ``SX`` of a SymPy expression, by walking its tree (never by printing and evaluating text).

    Parameters
    ----------
    expr : sympy.Expr
        Built from ``Add``, ``Mul``, ``Pow``, ``sin``, ``cos``, symbols and numbers (what
        :mod:`underwalk.model.lagrange` derives).
    env : dict
        Each free symbol to an ``SX`` or a float.
    memo : dict, optional
        Shared translations of common subexpressions (pass one dict for many expressions).

    Raises
    ------
    ParameterError
        A node type or a symbol the translator does not know (named in the message).
    """
    import casadi as ca
    import sympy as sp

    memo = {} if memo is None else memo

    def walk(e):
        hit = memo.get(e)
        if hit is not None:
            return hit
        if e.is_Symbol:
            if e not in env:
                raise ParameterError(f"sympy_to_casadi: symbol {e} has no value")
            out = env[e]
        elif e.is_Number or e is sp.pi or isinstance(e, sp.NumberSymbol):
            out = float(e)
        elif e.is_Add:
            args = [walk(a) for a in e.args]
            out = args[0]
            for a in args[1:]:
                out = out + a
        elif e.is_Mul:
            args = [walk(a) for a in e.args]
            out = args[0]
            for a in args[1:]:
                out = out * a
        elif e.is_Pow:
            base, ex = e.args
            b = walk(base)
            if ex.is_Integer:
                k = int(ex)
                out = b ** k if k >= 0 else 1.0 / (b ** (-k))
            elif ex == sp.Rational(1, 2):
                out = ca.sqrt(b)
            else:
                out = b ** walk(ex)
        elif isinstance(e, sp.sin):
            out = ca.sin(walk(e.args[0]))
        elif isinstance(e, sp.cos):
            out = ca.cos(walk(e.args[0]))
        else:
            raise ParameterError(f"sympy_to_casadi: no translation for {type(e).__name__} ({e})")
        memo[e] = out
        return out

    return walk(expr)


# ----------------------------------------------------------------------------- the model in SX


class _ModelSX:
    """``SX`` Functions of one robot (its SymPy model with the parameter values substituted)."""

    def __init__(self, model):
        import casadi as ca

        S = model.symbolic
        n = model.n
        p = np.asarray(model.p, dtype=float)
        env = {sym: float(v) for sym, v in zip(S.params, p)}
        q = ca.SX.sym("q", n)
        dq = ca.SX.sym("dq", n)
        env.update({s: q[i] for i, s in enumerate(S.q)})
        env.update({s: dq[i] for i, s in enumerate(S.dq)})
        memo: dict = {}

        def mat(Msym):
            rows, cols = Msym.shape
            out = ca.SX(rows, cols)
            for a in range(rows):
                for b in range(cols):
                    out[a, b] = sympy_to_casadi(Msym[a, b], env, memo)
            return out

        D = mat(S.D)
        G = mat(S.G)
        bias = mat(S.bias)
        foot = mat(S.foot)
        masses = p[n:2 * n]
        com = ca.SX.zeros(2, 1)
        for i, (cx, cy) in enumerate(S.coms_xy):
            com += masses[i] * ca.vertcat(sympy_to_casadi(cx, env, memo), sympy_to_casadi(cy, env, memo))
        self.n = n
        self.total_mass = float(masses.sum())
        self.weight = float(masses.sum() * p[4 * n])
        self.D = ca.Function("D", [q], [D])
        self.G = ca.Function("G", [q], [G])
        self.bias = ca.Function("bias", [q, dq], [bias])
        self.foot = ca.Function("foot", [q], [foot])
        self.foot_velocity = ca.Function("foot_velocity", [q, dq], [ca.jtimes(foot, q, dq)])
        self.com_jacobian = ca.Function("W", [q], [ca.jacobian(com, q)])      # d(sum m_i r_ci)/dq (2, n)
        self.foot_jacobian = ca.Function("J_foot", [q], [ca.jacobian(foot, q)])
        ddq = ca.SX.sym("ddq", n)
        vel = ca.jtimes(com, q, dq)
        acc = ca.jtimes(vel, q, dq) + ca.jtimes(com, q, ddq)                  # M a_G = sum m_i a_ci
        self.mass_accel = ca.Function("MaG", [q, dq, ddq], [acc])
        self.model = model
        self._relabel_setup(model)

    # relabeling: q' = R q + (multiples of pi from floor); dq' = R dq (contact.relabel, contact._relabel_tree)
    def _relabel_setup(self, model):
        from ..model.contact import relabel

        n = model.n
        q0 = np.zeros(n)
        self.Rv = np.column_stack([relabel(model, q0, np.eye(n)[i])[1] for i in range(n)])
        self.params = model.params
        self.order = list(model.coords.order)
        self.inverse = list(model.coords.inverse)

    def relabel(self, q):
        """Relabeled posture of ``q`` (SX (n,)): the same branches of ``2 pi`` as :func:`contact.relabel`."""
        import casadi as ca

        two_pi = 2.0 * math.pi

        def near(v, ref):              # the representative of v mod 2 pi nearest ref
            return v + two_pi * ca.floor((ref - v) / two_pi + 0.5)

        def wrap(v):                   # into (-pi, pi] (math.remainder with the tie moved to +pi)
            r = v - two_pi * ca.floor(v / two_pi + 0.5)
            return ca.if_else(r <= -math.pi, r + two_pi, r)

        n, P = self.n, self.params
        th = [q[self.inverse[j]] for j in range(n)]
        new = list(th)
        if P.is_chain:
            total = th[0]
            for v in th[1:]:
                total = total + v
            new[0] = wrap(total - math.pi)
            for j in range(1, n):
                new[j] = near(-th[n - j], th[n - j])
        else:
            from ..model.contact import walker_legs

            path, hip, others = walker_legs(P)
            T = P.ancestor_table()
            L = len(path)
            last = path[-1]
            phi = 0
            for j in range(n):
                if T[last, j]:
                    phi = phi + th[j]
            new[path[0]] = wrap(phi - math.pi)
            for j in range(1, L):
                new[path[j]] = near(-th[path[L - j]], th[path[L - j]])
            first = path[L // 2]
            for t in others:
                if P.parents[t] == hip:
                    new[t] = near(th[t] - th[first] - math.pi, th[t])
        return ca.vertcat(*[new[self.order[k]] for k in range(n)])

    def impact(self, q, dq, slope):
        """``(dq+ before relabeling, impulse (tangential, normal), lift-off velocity ground frame)`` (SX)."""
        import casadi as ca

        n = self.n
        D = self.D(q)
        W = self.com_jacobian(q)
        Jf = self.foot_jacobian(q)
        De = ca.vertcat(ca.horzcat(D, W.T), ca.horzcat(W, self.total_mass * ca.SX.eye(2)))
        E = ca.horzcat(Jf, ca.SX.eye(2))
        K = ca.vertcat(ca.horzcat(De, E.T), ca.horzcat(E, ca.SX.zeros(2, 2)))
        rhs = ca.vertcat(De[:, :n] @ dq, ca.SX.zeros(2, 1))
        sol = ca.solve(K, rhs)
        dqe = sol[:n + 2]
        fx, fy = -sol[n + 2], -sol[n + 3]
        cg, sg = ca.cos(slope), ca.sin(slope)
        vx, vy = dqe[n], dqe[n + 1]
        imp = ca.vertcat(cg * fx - sg * fy, sg * fx + cg * fy)
        lift = ca.vertcat(cg * vx - sg * vy, sg * vx + cg * vy)
        return dqe[:n], imp, lift


_MODELS: OrderedDict = OrderedDict()
_LOCK = threading.Lock()

#: built shapes kept per process (least recently used dropped first): a RABBIT solver with its exact Hessian
#: holds some 100 MB of expression graph, so a long session over many shapes must not keep them all
CACHE_SHAPES = 6


def _remember(cache: OrderedDict, key, value):
    with _LOCK:
        cache[key] = value
        cache.move_to_end(key)
        while len(cache) > CACHE_SHAPES:
            cache.popitem(last=False)
    return value


def _recall(cache: OrderedDict, key):
    with _LOCK:
        hit = cache.get(key)
        if hit is not None:
            cache.move_to_end(key)
        return hit


def _model_sx(model) -> _ModelSX:
    from .robot import fingerprint

    key = fingerprint(model)
    ms = _recall(_MODELS, key)
    return ms if ms is not None else _remember(_MODELS, key, _ModelSX(model))


# ----------------------------------------------------------------------------- the problem in SX

#: the limits in the parameter vector, in this order (then the targets, then the motor constants)
_LIMIT_FIELDS = ("max_torque", "mu", "clearance", "min_normal", "knee_limit", "max_map_slope", "min_map_slope",
                 "min_phase_rate", "min_decoupling", "strike_distance")


def parameters(problem: GaitProblem) -> np.ndarray:
    """The parameter vector ``p`` of :func:`functions` for ``problem``: limits, targets, motor constants."""
    lim, tg = problem.limits, problem.targets
    vals = [float(getattr(lim, f)) for f in _LIMIT_FIELDS]
    vals += [float(tg.speed), float(tg.slope), float(tg.step_length) if tg.step_length is not None else 0.0]
    if problem._motor is not None:
        for arr in problem._motor:
            vals += [float(v) for v in arr]
    return np.array(vals)


@dataclass(eq=False)
class ADFunctions:
    """CasADi Functions of one problem shape.

    Attributes
    ----------
    values : casadi.Function
        ``(x, p) -> (objective, g, h)``: the objective (:attr:`Orbit.objective`), every inequality
        (``>= 0`` holds) and every equality, concatenated in the order of ``Orbit.constraints`` and
        ``Orbit.equalities``.
    jacobians : casadi.Function
        ``(x, p) -> (d objective/dx (1, nx), dg/dx, dh/dx)`` by algorithmic differentiation.
    extras : casadi.Function
        ``(x, p) -> (cost J, cot, electrical, z (N+1,), zeta*)`` for the tests and the verdict.
    ineq, eq : list of (name, size)
        The blocks of ``g`` and ``h`` with their names.
    x, p : casadi.SX
        The symbols, and ``f``, ``g``, ``h`` the expressions (for :func:`casadi.nlpsol`).
    """

    values: object
    jacobians: object
    extras: object
    ineq: list
    eq: list
    x: object
    p: object
    f: object
    g: object
    h: object
    build_s: float = 0.0

    def slices(self, which: str = "ineq") -> dict:
        """``name -> slice`` of the blocks of ``g`` (``"ineq"``) or ``h`` (``"eq"``)."""
        out, k = {}, 0
        for name, size in (self.ineq if which == "ineq" else self.eq):
            out[name] = slice(k, k + size)
            k += size
        return out


def _shape_key(problem: GaitProblem) -> tuple:
    from .robot import fingerprint

    sp_ = problem.spec
    mot = problem.motor
    return (fingerprint(problem.model), tuple(problem.c.tolist()), tuple(sp_.knees), bool(sp_.clearance),
            problem.M, problem.N, problem.objective, mot is not None, bool(mot.regeneration) if mot else False,
            problem.targets.step_length is None)


_FUNCTIONS: OrderedDict = OrderedDict()


def functions(problem: GaitProblem) -> ADFunctions:
    """The CasADi Functions of ``problem``'s shape (built on first use, then kept in memory).

    The shape is the robot (its fingerprint), the phase weights, the knees and clearance rule, the
    degree, the grid, the objective, whether there is a motor (and regeneration) and whether the step
    length is a target; targets, limits and motor constants are parameters (:func:`parameters`).
    """
    require()
    key = _shape_key(problem)
    fn = _recall(_FUNCTIONS, key)
    return fn if fn is not None else _remember(_FUNCTIONS, key, _build(problem))


def _build(problem: GaitProblem) -> ADFunctions:
    import time

    import casadi as ca

    t0 = time.perf_counter()
    ms = _model_sx(problem.model)
    n, k, M = problem.model.n, problem.k, problem.M
    act, u, c = problem.act, problem.u, problem.c
    spec = problem.spec
    x = ca.SX.sym("x", problem.nx)
    nmot = 3 * k if problem._motor is not None else 0
    p = ca.SX.sym("p", len(_LIMIT_FIELDS) + 3 + nmot)
    lim = {f: p[i] for i, f in enumerate(_LIMIT_FIELDS)}
    speed_t, slope, step_t = p[len(_LIMIT_FIELDS)], p[len(_LIMIT_FIELDS) + 1], p[len(_LIMIT_FIELDS) + 2]
    s, w, Q = problem.s, problem.w, problem.Q
    B0, B1, B2 = problem.B0, problem.B1, problem.B2
    npts = s.size

    # ---- complete(): the impact-invariant columns
    th_m = x[-1]
    A = [[None] * (M + 1) for _ in range(k)]
    for a in range(k):
        for j in range(2, M + 1):
            A[a][j] = x[a * (M - 1) + (j - 2)]
    qm = [None] * n
    for a, jq in enumerate(act):
        qm[jq] = A[a][M]
    qm[u] = (th_m - sum(c[jq] * A[a][M] for a, jq in enumerate(act))) / c[u]
    q_m = ca.vertcat(*qm)
    q_p = ms.relabel(q_m)
    th_p = ca.dot(ca.DM(c), q_p)
    Dth = th_m - th_p
    d1 = [None] * n
    for a, jq in enumerate(act):
        d1[jq] = M * (A[a][M] - A[a][M - 1]) / Dth
    d1[u] = (1.0 - sum(c[jq] * d1[jq] for jq in act)) / c[u]
    d1_m = ca.vertcat(*d1)
    dq_imp, impulse, lift_g = ms.impact(q_m, d1_m, slope)
    dq_p = ca.DM(ms.Rv) @ dq_imp
    delta = ca.dot(ca.DM(c), dq_p)
    for a, jq in enumerate(act):
        A[a][0] = q_p[jq]
        A[a][1] = A[a][0] + dq_p[jq] / delta * Dth / M
    Am = ca.vertcat(*[ca.horzcat(*row) for row in A])              # (k, M+1)

    # ---- the orbit on the grid
    P0 = Am @ ca.DM(B0.T)                                          # (k, npts)
    P1 = Am @ ca.DM(B1.T) / Dth
    P2 = Am @ ca.DM(B2.T) / (Dth ** 2)
    theta = th_p + ca.DM(s).T * Dth                                # (1, npts)
    ca_ = ca.DM(c[act]).T                                          # (1, k)
    rows_q, rows_q1, rows_q2 = [None] * n, [None] * n, [None] * n
    for a, jq in enumerate(act):
        rows_q[jq], rows_q1[jq], rows_q2[jq] = P0[a, :], P1[a, :], P2[a, :]
    rows_q[u] = (theta - ca_ @ P0) / c[u]
    rows_q1[u] = (1.0 - ca_ @ P1) / c[u]
    rows_q2[u] = -(ca_ @ P2) / c[u]
    q = ca.vertcat(*rows_q)
    q1 = ca.vertcat(*rows_q1)
    q2 = ca.vertcat(*rows_q2)
    alpha, beta, gamma, Ds = [], [], [], []
    for j in range(npts):
        D = ms.D(q[:, j])
        Gu = ms.G(q[:, j])[u]
        Ds.append(D)
        alpha.append(ca.dot(D[u, :].T, q1[:, j]))
        beta.append(ca.dot(D[u, :].T, q2[:, j]) + ms.bias(q[:, j], q1[:, j])[u] - Gu)
        gamma.append(Gu)
    alpha, beta, gamma = ca.vertcat(*alpha), ca.vertcat(*beta), ca.vertcat(*gamma)
    V = Dth * (ca.DM(Q) @ (alpha * gamma))
    a_p, a_m = alpha[0], alpha[-1]
    dz2 = (delta * a_p / a_m) ** 2
    zeta_star = -V[-1] / (1.0 - dz2)
    zeta = dz2 * zeta_star - V
    z = zeta / alpha ** 2
    sgn = ca.sign(Dth)
    zz = ca.fmax(z, 1e-12)
    dth = sgn * ca.sqrt(2.0 * zz)
    ddth = -(beta * dth ** 2 + gamma) / alpha
    dq = q1 * ca.repmat(dth.T, n, 1)
    ddq = q2 * ca.repmat((dth ** 2).T, n, 1) + q1 * ca.repmat(ddth.T, n, 1)
    Binv = np.linalg.inv(problem.Bact) if problem.Bact.shape[0] == problem.Bact.shape[1] \
        else np.linalg.pinv(problem.Bact)
    taus, fts, fns, heights, aheads = [], [], [], [], []
    cg, sg = ca.cos(slope), ca.sin(slope)
    for j in range(npts):
        gen = Ds[j] @ ddq[:, j] + ms.bias(q[:, j], dq[:, j])
        taus.append(ca.DM(Binv) @ gen[act])
        F = ms.mass_accel(q[:, j], dq[:, j], ddq[:, j]) + ca.vertcat(0.0, ms.weight)
        fts.append(cg * F[0] - sg * F[1])
        fns.append(sg * F[0] + cg * F[1])
        ft = ms.foot(q[:, j])
        aheads.append(ft[0] * cg - ft[1] * sg)
        heights.append(ft[1] * cg + ft[0] * sg)
    tau = ca.horzcat(*taus)                                        # (k, npts)
    Ft, Fn = ca.vertcat(*fts), ca.vertcat(*fns)
    height, ahead = ca.vertcat(*heights), ca.vertcat(*aheads)
    dtds = ca.fabs(Dth) / ca.sqrt(2.0 * zz)
    wv = ca.DM(w)
    T = ca.dot(wv, dtds)
    L = ahead[-1]
    speed = L / T
    tau2 = ca.sum1(tau ** 2).T                                     # (npts, 1)
    cost = ca.dot(wv, tau2 * dtds) / L
    dq_act = (ca.sparsify(ca.DM(problem.B.T)) @ dq if problem.motor_map     # the motors' speeds
              else ca.vertcat(*[dq[jq, :] for jq in act]))
    power = tau * dq_act
    cot = ca.dot(wv, ca.sum1(ca.sqrt(power ** 2 + POWER_SMOOTHING ** 2)).T * dtds) / (problem.weight * L)
    elec = ca.SX(math.nan)
    if problem._motor is not None:
        base = len(_LIMIT_FIELDS) + 3
        R, G, kt = p[base:base + k], p[base + k:base + 2 * k], p[base + 2 * k:base + 3 * k]
        omega = ca.DM(problem.B.T) @ dq
        cur = tau / ca.repmat(G * kt, 1, npts)
        Pw = tau * omega + ca.repmat(R, 1, npts) * cur ** 2
        if not problem.motor.regeneration:
            Pw = 0.5 * (Pw + ca.sqrt(Pw ** 2 + POWER_SMOOTHING ** 2))
        elec = ca.dot(wv, ca.sum1(Pw).T * dtds) / (problem.weight * L)
    objective = {"torque": cost, "cot": cot, "electrical": elec}[problem.objective]

    # ---- the named constraints, in Orbit.constraints' order
    Wt = problem.weight
    cons, eqs = [], []
    cons.append(("fixed_point", zeta_star / ca.fmax(a_m ** 2, 1e-12)))
    cons.append(("map_slope_min", dz2 - lim["min_map_slope"]))
    cons.append(("map_slope_max", lim["max_map_slope"] - dz2))
    half = 0.5 * lim["min_phase_rate"] ** 2
    cons.append(("phase_rate", (z - half) / ca.fmax(half, 1e-6)))
    am = ca.sum1(ca.fabs(alpha)) / npts
    cons.append(("decoupling", ca.sign(a_p) * alpha / am - lim["min_decoupling"]))
    tm = lim["max_torque"]
    cons.append(("torque", ca.vertcat(ca.reshape((tm - tau).T, -1, 1), ca.reshape((tm + tau).T, -1, 1)) / tm))
    cons.append(("normal_force", Fn / Wt - lim["min_normal"]))
    cons.append(("friction", ca.vertcat(lim["mu"] * Fn - Ft, lim["mu"] * Fn + Ft) / Wt))
    imp1 = impulse * sgn
    cons.append(("impact_normal", imp1[1] / (Wt * 0.01)))
    cons.append(("impact_friction", ca.vertcat(lim["mu"] * imp1[1] - imp1[0], lim["mu"] * imp1[1] + imp1[0])
                 / (Wt * 0.01)))
    cons.append(("lift_off", lift_g[1] * sgn / 0.1))
    fv1 = ms.foot_velocity(q_m, d1_m * sgn)
    cons.append(("strike_descending", -(fv1[1] * cg + fv1[0] * sg) / 0.1))
    inner = slice(1, npts - 1)
    if spec.clearance:       # on the finer clearance grid, its postures from the Bezier curves (problem.py)
        sc = problem.s_clear
        Pc = Am @ ca.DM(problem.B0_clear.T)                       # (k, nc)
        thc = th_p + ca.DM(sc).T * Dth
        rows = [None] * n
        for a, jq in enumerate(act):
            rows[jq] = Pc[a, :]
        rows[u] = (thc - ca_ @ Pc) / c[u]
        qc = ca.vertcat(*rows)
        hcs = []
        for j in range(sc.size):
            fc = ms.foot(qc[:, j])
            hcs.append(fc[1] * cg + fc[0] * sg)
        prof = lim["clearance"] * 4.0 * ca.DM(sc * (1.0 - sc))
        cons.append(("clearance", (ca.vertcat(*hcs) - prof) / 0.01))
    else:
        gate = ca.fmax(0.8 * lim["strike_distance"] - ahead[inner], 0.0) ** 2 / 1e-3
        cons.append(("no_early_strike", (height[inner] + gate) / 0.01))
    names = problem.model.coords.names
    for j, sign in spec.knees:
        cons.append((f"knee_{names[j]}", (lim["knee_limit"] - sign * Am[act.index(j), :].T) / 0.05))
    if problem.targets.step_length is None:
        cons.append(("step_length_min", (L - 2 * lim["strike_distance"]) / 0.1))
    eqs.append(("strike", height[-1] / 0.01))
    eqs.append(("speed", (speed - speed_t) / 0.05))
    if problem.targets.step_length is not None:
        eqs.append(("step_length", (L - step_t) / 0.05))
    g = ca.vertcat(*[v for _, v in cons])
    h = ca.vertcat(*[v for _, v in eqs])
    values = ca.Function("values", [x, p], [objective, g, h], ["x", "p"], ["f", "g", "h"])
    jacs = ca.Function("jacobians", [x, p], [ca.jacobian(objective, x), ca.jacobian(g, x), ca.jacobian(h, x)],
                       ["x", "p"], ["df", "dg", "dh"])
    extras = ca.Function("extras", [x, p], [cost, cot, elec, z, zeta_star, speed, L, T],
                         ["x", "p"], ["cost", "cot", "electrical", "z", "zeta_star", "speed", "L", "T"])
    return ADFunctions(values, jacs, extras, [(nm, int(v.numel())) for nm, v in cons],
                       [(nm, int(v.numel())) for nm, v in eqs], x, p, objective, g, h,
                       build_s=time.perf_counter() - t0)


# ----------------------------------------------------------------------------- IPOPT


@dataclass(eq=False)
class IpoptOutcome:
    """One IPOPT run: ``x``, ``success`` (IPOPT's ``Solve_Succeeded`` or ``Solved_To_Acceptable_Level``),
    IPOPT's ``return_status``, its iteration count and the wall time [s]."""

    x: np.ndarray
    success: bool
    status: str
    iterations: int
    time_s: float


_SOLVERS: OrderedDict = OrderedDict()


def _solver(problem: GaitProblem, fn: ADFunctions, margin: float, max_iter: int, hessian: str):
    import casadi as ca

    key = (_shape_key(problem), float(margin), int(max_iter), hessian)
    sol = _recall(_SOLVERS, key)
    if sol is not None:
        return sol
    scale = ca.SX.sym("cost_scale")
    nlp = {"x": fn.x, "p": ca.vertcat(fn.p, scale), "f": fn.f / scale, "g": ca.vertcat(fn.g - margin, fn.h)}
    opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_iter": int(max_iter),
            "ipopt.tol": 1e-9, "ipopt.constr_viol_tol": 1e-9, "ipopt.acceptable_tol": 1e-6,
            "ipopt.acceptable_constr_viol_tol": 1e-8, "ipopt.hessian_approximation": hessian,
            "ipopt.mu_strategy": "adaptive", "error_on_fail": False}
    return _remember(_SOLVERS, key, ca.nlpsol("gait", "ipopt", nlp, opts))


def solve_ipopt(problem: GaitProblem, x0, bounds, cost_scale: float, *, margin: float, max_iter: int = 150,
                hessian: str | None = None) -> IpoptOutcome:
    """IPOPT on ``problem`` from ``x0``: exact gradient and constraint Jacobian (CasADi), inside ``bounds``.

    Parameters
    ----------
    problem : GaitProblem
    x0 : array_like (nx,)
        Start (clipped into the bounds).
    bounds : sequence of (lo, hi)
        Box on ``x``.
    cost_scale : float
        The objective is divided by it (O(1) at the start).
    margin : float
        Every scaled inequality is asked for this much (``g >= margin``; solve.GRID_MARGIN).
    max_iter : int
        IPOPT iterations (1..2000).
    hessian : str, optional
        ``"limited-memory"`` or ``"exact"`` (default :data:`HESSIAN`).
    """
    import time

    hessian = HESSIAN if hessian is None else hessian
    if hessian not in ("limited-memory", "exact"):
        raise ParameterError(f"hessian = {hessian!r}: 'limited-memory' or 'exact'")
    fn = functions(problem)
    sol = _solver(problem, fn, margin, max_iter, hessian)
    lo = np.array([b[0] for b in bounds], dtype=float)
    hi = np.array([b[1] for b in bounds], dtype=float)
    ng, nh = sum(sz for _, sz in fn.ineq), sum(sz for _, sz in fn.eq)
    lbg = np.r_[np.zeros(ng), np.zeros(nh)]
    ubg = np.r_[np.full(ng, np.inf), np.zeros(nh)]
    t0 = time.perf_counter()
    r = sol(x0=np.clip(np.asarray(x0, dtype=float), lo, hi), p=np.r_[parameters(problem), float(cost_scale)],
            lbx=lo, ubx=hi, lbg=lbg, ubg=ubg)
    st = sol.stats()
    status = str(st.get("return_status", "unknown"))
    return IpoptOutcome(np.asarray(r["x"], dtype=float).reshape(-1),
                        status in ("Solve_Succeeded", "Solved_To_Acceptable_Level"), status,
                        int(st.get("iter_count", 0)), time.perf_counter() - t0)
