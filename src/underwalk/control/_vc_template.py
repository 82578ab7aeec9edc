# ruff: noqa: F821  (names come from the header prepended at build time)
# Controller plug-in template: virtual constraints enforced by feedback linearization
# (thesis (4.3)-(4.9)), with a general phase variable theta = c . q.  NOT imported as is:
# underwalk.hybrid.compiled puts it before the integrator template, behind a header that
# imports the model's generated kernels (N, mass_bias_into, ...) and eval_packed.
#
# The plug-in interface every controller template provides (see underwalk.control.base):
#   REUSES_MODEL            True if control() leaves the controller model's D, h in D, h
#   make_work(cd)           scratch arrays for one integration (allocated once)
#   n_outputs(cd)           number of controlled outputs k
#   control(t, x, cd, ws, D, h, tau) -> r
#                           fills tau (m,); returns a health number r: the run is singular where
#                           |r| < singular_tol, diverged where r is not finite (1.0 when n/a)
#   outputs(t, x, cd, ws, y, dy) -> den
#                           after control() at the same state: outputs y, dy (k,) and the
#                           decoupling term (nan when n/a)
# and, optionally (the integrator template defaults them to False / none):
#   REFCOUNT_FREE           True if control() and outputs() are inlined (inline="always"), allocate
#                           nothing, call no object mode and only read cd: the integrator's trial steps,
#                           guards and event location are then compiled without reference counting
#                           (faster), and the runs of a batch that share a phase share one copy of cd
#   CONTROL_ACC             True if control() also finds the accelerations of its model's closed loop
#   control_acc(cd, ws, acc) -> bool
#                           after control(): fills acc (N,) with them and returns True where they
#                           are the solution of the plant's D ddq + h = B tau (its model's D, h and
#                           the torques just computed), else False (the plant then solves it itself)
#
# Controller data cd = (pc, idx, k1, k2, c, ui, br, nbr, cf, law):
#   pc (P,) packed parameters of the controller's model; idx (k,) int64 constrained (= actuated)
#   coordinates; k1, k2 (k,) gains of e'' + k2 e' + k1 e = 0; c (N,) phase weights, theta = c . q;
#   ui (1,) int64 the unactuated coordinate u (c[u] != 0); br, nbr, cf the packed constraints;
#   law (3,): [0, -, -] the linear error dynamics e'' = -k1 e - k2 e', or [1, alpha, epsilon] the finite-time
#   law of Bhat & Bernstein as in Westervelt et al. 2007 (eq. 6.44-6.45): e'' = psi(e, epsilon e') / epsilon^2,
#   psi(x1, x2) = -sign(x2)|x2|^alpha - sign(phi)|phi|^(alpha/(2-alpha)), phi = x1 + sign(x2)|x2|^(2-alpha)/(2-alpha).
#
# With theta = c.q and q_a = Phi_a(theta) enforced, the unactuated row of D ddq + h = B tau gives
#   den    = D_uu (1 - sum_a c_a Phi_a') / c_u + sum_a D_ua Phi_a'
#   ddth   = -(h_u + sum_a D_ua w_a - D_uu (sum_a c_a w_a) / c_u) / den,
#   w_a    = Phi_a'' dth^2 - k1_a e_a - k2_a de_a,  ddq_a = w_a + Phi_a' ddth,
#   ddq_u  = (ddth - sum_a c_a ddq_a) / c_u,          gen_a = (D ddq + h)_a,
# which for c = e_u is exactly the thesis's (4.9) (and the same floating-point operations).
# These ddq solve D ddq + h = B tau exactly (in exact arithmetic) whenever no motor acts on q_u
# (B's row u is zero): the actuated rows by the definition of gen, row u by that of ddth. So where
# the plant is the controller's model (REUSES_MODEL and the simulator's `same`), control_acc hands
# them to the plant instead of a second solve (a Cholesky factorization: a third of the RHS); the
# two agree to round-off (tests/test_control_acc.py).
# The motor torques are tau = gen where every motor turns its own joint (MOTOR_IDENTITY), else
# tau = MOTOR_INV gen (the motor map of the model's generated module: (B tau)[idx] = gen).

import numpy as np
from numba import njit

REUSES_MODEL = True
REFCOUNT_FREE = True     # inlined, allocating nothing: the integrator's hot path needs no reference counts
CONTROL_ACC = True
#: the coordinates no motor acts on (zero columns of MOTOR_S: B = MOTOR_S^T has a zero row there)
_UNDRIVEN = np.array([not np.any(MOTOR_S[:, i] != 0.0) for i in range(N)])
#: the constrained coordinates, constants of the build: they are the model's actuated ones and u the one
#: left (VirtualConstraintController checks both), so the loops over them have known trip counts and indices,
#: and LLVM unrolls them (cd's idx and ui hold the same numbers, for the Python side)
_K = len(ACTUATED)
_IDX = np.array(ACTUATED, dtype=np.int64)
_U = ([i for i in range(N) if i not in ACTUATED] + [-1])[0]


@njit(cache=True, error_model="numpy")
def make_work(cd):
    k = cd[1].shape[0]
    return (np.empty(k), np.empty(k), np.empty(k), np.empty(k), np.empty(3), np.empty(k), np.empty(N))


@njit(cache=True, error_model="numpy")
def n_outputs(cd):
    return cd[1].shape[0]


@njit(cache=True, error_model="numpy", inline="always")
def _finite_time(e, de, alpha, eps):
    """The finite-time output law psi(e, eps de) / eps^2 (Bhat & Bernstein 1998; Westervelt et al. 2007)."""
    x2 = eps * de
    a2 = abs(x2)
    s2 = 1.0 if x2 > 0.0 else (-1.0 if x2 < 0.0 else 0.0)
    phi = e + s2 * a2 ** (2.0 - alpha) / (2.0 - alpha)
    sp = 1.0 if phi > 0.0 else (-1.0 if phi < 0.0 else 0.0)
    return (-s2 * a2 ** alpha - sp * abs(phi) ** (alpha / (2.0 - alpha))) / (eps * eps)


@njit(cache=True, error_model="numpy", inline="always")
def control(t, x, cd, ws, D, h, tau):
    pc, idx, k1, k2, c, ui, br, nbr, cf, law = cd
    phi, dphi, ddphi, w, sc, gen, dd = ws
    n = N
    k = _K
    q = x[:n]
    dq = x[n:]
    mass_bias_into(q, dq, pc, D, h)
    u = _U
    cu = c[u]
    th = 0.0
    dth = 0.0
    for i in range(n):
        th += c[i] * q[i]
        dth += c[i] * dq[i]
    eval_packed(br, nbr, cf, th, phi, dphi, ddphi)
    cphi = 0.0
    for a in range(k):
        cphi += c[_IDX[a]] * dphi[a]
    num = h[u]
    den = D[u, u] * (1.0 - cphi) / cu
    cw = 0.0
    for a in range(k):
        j = _IDX[a]
        e = q[j] - phi[a]
        de = dq[j] - dphi[a] * dth
        if law[0] == 0.0:
            w[a] = ddphi[a] * dth * dth - k1[a] * e - k2[a] * de
        else:
            w[a] = ddphi[a] * dth * dth + _finite_time(e, de, law[1], law[2])
        num += D[u, j] * w[a]
        den += D[u, j] * dphi[a]
        cw += c[j] * w[a]
    num -= D[u, u] * cw / cu
    ddth = -num / den
    cdd = 0.0
    for a in range(k):
        dd[_IDX[a]] = w[a] + dphi[a] * ddth
        cdd += c[_IDX[a]] * dd[_IDX[a]]
    ddqu = (ddth - cdd) / cu
    dd[u] = ddqu
    for a in range(k):
        j = _IDX[a]
        s = D[j, u] * ddqu + h[j]
        for b in range(k):
            s += D[j, _IDX[b]] * dd[_IDX[b]]
        gen[a] = s
    # the motor torques: the generalized forces themselves, or through the motor map (B u)[idx] = gen
    if MOTOR_IDENTITY:
        for a in range(k):
            tau[a] = gen[a]
    else:
        for a in range(k):
            s = 0.0
            for b in range(k):
                s += MOTOR_INV[a, b] * gen[b]
            tau[a] = s
    sc[0] = den
    sc[1] = th
    sc[2] = dth
    return den / D[u, u]


@njit(cache=True, error_model="numpy", inline="always")
def control_acc(cd, ws, acc):
    if not _UNDRIVEN[_U]:
        return False
    dd = ws[6]
    for i in range(N):
        acc[i] = dd[i]
    return True


@njit(cache=True, error_model="numpy", inline="always")
def outputs(t, x, cd, ws, y, dy):
    idx = cd[1]
    phi, dphi, ddphi, w, sc, gen, dd = ws
    n = N
    for a in range(idx.shape[0]):
        y[a] = x[idx[a]] - phi[a]
        dy[a] = x[n + idx[a]] - dphi[a] * sc[2]
    return sc[0]
