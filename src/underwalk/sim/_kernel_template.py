# ruff: noqa: F821  (names come from the header prepended at build time)
# Template of the compiled step simulator; NOT imported as is.
#
# underwalk.sim.compiled prepends an import of one generated model module
# (mass_bias_into, forward_dynamics_into, foot_position, foot_velocity,
# joint_positions, N) and of the constraint evaluator, writes the result to the
# code cache and imports it, so that the whole step (controller, model,
# Dormand-Prince 5(4) with dense output, event location) runs compiled, with
# numba's on-disk cache.
#
# Argument conventions (all float64 unless said):
#   x (2N,) state [q, dq] in robot coordinates
#   pp, pc   packed parameters of the plant and of the controller's model
#   idx (k,) int64 constrained (= actuated) coordinates; the phase variable is q[0]
#   k1, k2 (k,) gains: e'' + k2 e' + k1 e = 0 for e = q_a - Phi_a(q1)
#   br, nbr, cf  packed constraint functions (underwalk.constraints)
#   cfg: see CFG_* below

import math

import numpy as np
from numba import njit

# --- event configuration slots (cfg array)
CFG_STRIKE_ON = 0      # 1: stop at foot strike
CFG_STRIKE_TOL = 1     # height above ground that counts as a strike [m]
CFG_STRIKE_DIST = 2    # the swing foot must be at least this far ahead of the stance foot [m]
CFG_SCUFF = 3          # 0: ignore, 1: stop, 2: record and continue
CFG_PHASE_ON = 4       # 1: stop when q1 reaches CFG_Q1_END
CFG_Q1_END = 5
CFG_HIP_MIN = 6        # fall if the hip drops below this height [m] (nan: off)
CFG_BACK_ON = 7        # 1: fall if dq1 changes sign from + to -
CFG_VMAX = 8           # diverged if any |dq| exceeds this [rad/s]
CFG_SING_TOL = 9       # singular if |d11 + d1a.Phi'| < CFG_SING_TOL * d11
CFG_SIZE = 10

# --- guards (event functions)
G_STRIKE = 0
G_GROUND = 1
G_PHASE = 2
G_HIP = 3
G_BACK = 4
N_GUARDS = 5

# --- event codes recorded
EV_STRIKE = 1
EV_SCUFF = 2
EV_SCUFF_END = 3
EV_PHASE = 4
EV_FALL_HIP = 5
EV_FALL_BACK = 6

# --- statuses
ST_RUNNING = 0
ST_FOOT_STRIKE = 1
ST_PHASE_END = 2
ST_SCUFF = 3
ST_FALL = 4
ST_TIME_LIMIT = 5
ST_DIVERGED = 6
ST_SINGULAR = 7
ST_STEP_LIMIT = 8

_C2, _C3, _C4, _C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
_A21 = 1 / 5
_A31, _A32 = 3 / 40, 9 / 40
_A41, _A42, _A43 = 44 / 45, -56 / 15, 32 / 9
_A51, _A52, _A53, _A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
_A61, _A62, _A63, _A64, _A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
_B1, _B3, _B4, _B5, _B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
_E1, _E3, _E4, _E5, _E6, _E7 = -71 / 57600, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40
# Shampine's quartic dense output, as in scipy.integrate.RK45 (rows: stages, cols: s^1..s^4)
_P = np.array([
    [1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
    [0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0.0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
    [0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
])


@njit(cache=True, error_model="numpy", inline="always")
def control(x, pc, idx, k1, k2, br, nbr, cf, D, h, phi, dphi, ddphi, tau, w):
    """Three- (or k-) constraint feedback linearization, thesis (4.3)-(4.9).

    Fills tau (k,) (and the scratch w (k,)) and returns the decoupling term
    d11 + d1a . Phi'. D, h hold the controller model's D(q) and C dq + G after.
    """
    n = N
    k = idx.shape[0]
    q = x[:n]
    dq = x[n:]
    mass_bias_into(q, dq, pc, D, h)
    q1 = q[0]
    dq1 = dq[0]
    eval_packed(br, nbr, cf, q1, phi, dphi, ddphi)
    # v = -k1 e - k2 e'  (4.3); w_a = Phi'' dq1^2 + v
    num = h[0]
    den = D[0, 0]
    for a in range(k):
        j = idx[a]
        e = q[j] - phi[a]
        de = dq[j] - dphi[a] * dq1
        w[a] = ddphi[a] * dq1 * dq1 - k1[a] * e - k2[a] * de
        num += D[0, j] * w[a]
        den += D[0, j] * dphi[a]
    ddq1 = -num / den                                  # (4.9)
    for a in range(k):
        j = idx[a]
        s = D[j, 0] * ddq1 + h[j]
        for b in range(k):
            s += D[j, idx[b]] * (w[b] + dphi[b] * ddq1)  # (4.5) in (4.8)
        tau[a] = s
    return den


@njit(cache=True, error_model="numpy", inline="always")
def _plant_from(D, h, idx, tau, L, f, acc):
    """acc = D^-1 (B tau - h) by Cholesky, for a plant whose D, h are already evaluated."""
    n = D.shape[0]
    for i in range(n):
        f[i] = -h[i]
    for a in range(idx.shape[0]):
        f[idx[a]] += tau[a]
    for j in range(n):
        s = D[j, j]
        for c in range(j):
            s -= L[j, c] * L[j, c]
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = D[i, j]
            for c in range(j):
                s -= L[i, c] * L[j, c]
            L[i, j] = s / L[j, j]
    for i in range(n):
        s = f[i]
        for c in range(i):
            s -= L[i, c] * acc[c]
        acc[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = acc[i]
        for c in range(i + 1, n):
            s -= L[c, i] * acc[c]
        acc[i] = s / L[i, i]


@njit(cache=True, error_model="numpy")
def rhs(x, pp, pc, same, idx, k1, k2, br, nbr, cf, sing_tol, S, phi, dphi, ddphi, tau, w, out):
    """x' = f(x) of the closed loop; returns False where the controller is singular.

    The plant is the full model driven by the torques: D(q) ddq = B tau - h.
    When the controller's parameters equal the plant's (``same``), D and h
    evaluated by the controller at this state are the plant's and are reused.
    S: scratch (2n+3, n) holding D, L, and rows for h, f, acc.
    """
    n = N
    D = S[:n]
    L = S[n:2 * n]
    h = S[2 * n]
    f = S[2 * n + 1]
    acc = S[2 * n + 2]
    den = control(x, pc, idx, k1, k2, br, nbr, cf, D, h, phi, dphi, ddphi, tau, w)
    ok = abs(den) >= sing_tol * D[0, 0]
    if same:
        _plant_from(D, h, idx, tau, L, f, acc)
    else:
        forward_dynamics_into(x[:n], x[n:], tau, pp, acc)
    for i in range(n):
        out[i] = x[n + i]
        out[n + i] = acc[i]
    return ok


@njit(cache=True, error_model="numpy")
def guards(x, pp, cfg, g):
    """Values of the guard functions at state x (see G_*)."""
    n = N
    q = x[:n]
    foot = foot_position(q, pp)
    g[G_STRIKE] = foot[1] - cfg[CFG_STRIKE_TOL]
    g[G_GROUND] = foot[1]
    g[G_PHASE] = q[0] - cfg[CFG_Q1_END]
    if n >= 3:
        hip = joint_positions(q, pp)[2, 1]
    else:
        hip = joint_positions(q, pp)[1, 1]
    g[G_HIP] = hip - cfg[CFG_HIP_MIN]
    g[G_BACK] = x[n]
    return foot[0]


@njit(cache=True, error_model="numpy")
def _interp(x0, hstep, K, s, out):
    m = x0.shape[0]
    s2 = s * s
    s3 = s2 * s
    s4 = s3 * s
    for i in range(m):
        acc = 0.0
        for r in range(7):
            acc += K[r, i] * (_P[r, 0] * s + _P[r, 1] * s2 + _P[r, 2] * s3 + _P[r, 3] * s4)
        out[i] = x0[i] + hstep * acc


@njit(cache=True, error_model="numpy")
def _locate(gi, x0, hstep, K, pp, cfg, g0):
    """Root in s of guard gi on the dense output over the step (Illinois, ~1e-15 in s)."""
    m = x0.shape[0]
    xs = np.empty(m)
    g = np.empty(N_GUARDS)
    a, b = 0.0, 1.0
    fa = g0
    _interp(x0, hstep, K, 1.0, xs)
    guards(xs, pp, cfg, g)
    fb = g[gi]
    side = 0
    c = 1.0
    for _ in range(200):
        if fb == fa:
            c = 0.5 * (a + b)
        else:
            c = (a * fb - b * fa) / (fb - fa)
        if not (a < c < b):
            c = 0.5 * (a + b)
        _interp(x0, hstep, K, c, xs)
        guards(xs, pp, cfg, g)
        fc = g[gi]
        if fc == 0.0 or (b - a) < 1e-15:
            break
        if (fc > 0) == (fb > 0):
            b, fb = c, fc
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = c, fc
            if side == 1:
                fb *= 0.5
            side = 1
        if abs(fc) < 1e-14:
            break
    return c


@njit(cache=True, error_model="numpy")
def simulate(x0, t_max, rtol, atol, h_init, h_max, pp, pc, same, idx, k1, k2, br, nbr, cf, cfg,
             max_points, max_events):
    """Integrate one step. Returns (n_points, T, X, status, n_events, EC, ET, EX, stats)."""
    n = N
    m = 2 * n
    k = idx.shape[0]
    T = np.empty(max_points)
    X = np.empty((max_points, m))
    EC = np.zeros(max_events, dtype=np.int64)
    ET = np.zeros(max_events)
    EX = np.zeros((max_events, m))
    stats = np.zeros(4, dtype=np.int64)   # nfev, accepted, rejected, singular flag
    S = np.empty((2 * n + 3, n))
    phi = np.empty(k)
    dphi = np.empty(k)
    ddphi = np.empty(k)
    tau = np.empty(k)
    w = np.empty(k)
    K = np.empty((7, m))
    xs = np.empty(m)
    xn = np.empty(m)
    err = np.empty(m)
    g_old = np.empty(N_GUARDS)
    g_new = np.empty(N_GUARDS)
    sing_tol = cfg[CFG_SING_TOL]
    vmax = cfg[CFG_VMAX]

    t = 0.0
    x = x0.copy()
    T[0] = t
    X[0] = x
    npts = 1
    nev = 0
    status = ST_RUNNING
    ok = rhs(x, pp, pc, same, idx, k1, k2, br, nbr, cf, sing_tol, S, phi, dphi, ddphi, tau, w, K[0])
    stats[0] += 1
    if not ok:
        stats[3] = 1
        return npts, T, X, ST_SINGULAR, nev, EC, ET, EX, stats
    foot_x0 = guards(x, pp, cfg, g_old)
    # a swing foot that starts below the ground, outside the strike window, is a scuff at t = 0
    if cfg[CFG_SCUFF] != 0 and g_old[G_GROUND] < 0.0 and foot_x0 < cfg[CFG_STRIKE_DIST]:
        EC[0] = EV_SCUFF
        ET[0] = 0.0
        EX[0] = x
        nev = 1
        if cfg[CFG_SCUFF] == 1:
            return npts, T, X, ST_SCUFF, nev, EC, ET, EX, stats

    # initial step (Hairer's heuristic, as in scipy)
    if h_init > 0:
        hs = h_init
    else:
        d0 = 0.0
        d1 = 0.0
        for i in range(m):
            sc = atol + abs(x[i]) * rtol
            d0 += (x[i] / sc) ** 2
            d1 += (K[0, i] / sc) ** 2
        d0 = math.sqrt(d0 / m)
        d1 = math.sqrt(d1 / m)
        hs = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    hs = min(hs, h_max, t_max)
    h_min_abs = 1e-14

    while status == ST_RUNNING:
        if npts >= max_points:
            status = ST_STEP_LIMIT
            break
        if t + hs > t_max:
            hs = t_max - t
        accepted = False
        while not accepted:
            if hs < h_min_abs:
                status = ST_DIVERGED
                break
            for i in range(m):
                xs[i] = x[i] + hs * _A21 * K[0, i]
            ok = rhs(xs, pp, pc, same, idx, k1, k2, br, nbr, cf, sing_tol, S, phi, dphi, ddphi, tau, w, K[1])
            for i in range(m):
                xs[i] = x[i] + hs * (_A31 * K[0, i] + _A32 * K[1, i])
            ok &= rhs(xs, pp, pc, same, idx, k1, k2, br, nbr, cf, sing_tol, S, phi, dphi, ddphi, tau, w, K[2])
            for i in range(m):
                xs[i] = x[i] + hs * (_A41 * K[0, i] + _A42 * K[1, i] + _A43 * K[2, i])
            ok &= rhs(xs, pp, pc, same, idx, k1, k2, br, nbr, cf, sing_tol, S, phi, dphi, ddphi, tau, w, K[3])
            for i in range(m):
                xs[i] = x[i] + hs * (_A51 * K[0, i] + _A52 * K[1, i] + _A53 * K[2, i] + _A54 * K[3, i])
            ok &= rhs(xs, pp, pc, same, idx, k1, k2, br, nbr, cf, sing_tol, S, phi, dphi, ddphi, tau, w, K[4])
            for i in range(m):
                xs[i] = x[i] + hs * (_A61 * K[0, i] + _A62 * K[1, i] + _A63 * K[2, i]
                                     + _A64 * K[3, i] + _A65 * K[4, i])
            ok &= rhs(xs, pp, pc, same, idx, k1, k2, br, nbr, cf, sing_tol, S, phi, dphi, ddphi, tau, w, K[5])
            for i in range(m):
                xn[i] = x[i] + hs * (_B1 * K[0, i] + _B3 * K[2, i] + _B4 * K[3, i]
                                     + _B5 * K[4, i] + _B6 * K[5, i])
            ok &= rhs(xn, pp, pc, same, idx, k1, k2, br, nbr, cf, sing_tol, S, phi, dphi, ddphi, tau, w, K[6])
            stats[0] += 6
            if not ok:
                # the decoupling term vanished inside this step: end at the last good state
                stats[3] = 1
                status = ST_SINGULAR
                break
            enorm = 0.0
            finite = True
            for i in range(m):
                err[i] = hs * (_E1 * K[0, i] + _E3 * K[2, i] + _E4 * K[3, i] + _E5 * K[4, i]
                               + _E6 * K[5, i] + _E7 * K[6, i])
                sc = atol + max(abs(x[i]), abs(xn[i])) * rtol
                enorm += (err[i] / sc) ** 2
                if not math.isfinite(xn[i]) or not math.isfinite(K[6, i]):
                    finite = False
            enorm = math.sqrt(enorm / m) if finite else math.inf
            if enorm <= 1.0:
                accepted = True
                fac = 10.0 if enorm == 0.0 else min(10.0, 0.9 * enorm ** -0.2)
                h_next = min(hs * fac, h_max)
            else:
                stats[2] += 1
                fac = 0.2 if not math.isfinite(enorm) else max(0.2, 0.9 * enorm ** -0.2)
                hs = hs * fac
        if status != ST_RUNNING:
            break
        stats[1] += 1

        # events on this step: earliest terminal root wins, earlier non-terminal ones recorded
        guards(xn, pp, cfg, g_new)
        s_stop = 2.0
        code_stop = 0
        for gi in range(N_GUARDS):
            go = g_old[gi]
            gn = g_new[gi]
            if gi == G_BACK and cfg[CFG_BACK_ON] == 0:
                continue
            if gi == G_PHASE and cfg[CFG_PHASE_ON] == 0:
                continue
            if gi == G_HIP and not math.isfinite(cfg[CFG_HIP_MIN]):
                continue
            if gi == G_STRIKE and cfg[CFG_STRIKE_ON] == 0:
                continue
            if gi == G_GROUND and cfg[CFG_SCUFF] == 0:
                continue
            down = go > 0.0 and gn <= 0.0
            up = go < 0.0 and gn >= 0.0
            if gi == G_PHASE:
                if up:
                    s = _locate(gi, x, hs, K, pp, cfg, go)
                    if s < s_stop:
                        s_stop, code_stop = s, EV_PHASE
                continue
            if gi == G_GROUND and up and cfg[CFG_SCUFF] == 2:
                s = _locate(gi, x, hs, K, pp, cfg, go)
                if nev < max_events:
                    _interp(x, hs, K, s, xs)
                    EC[nev] = EV_SCUFF_END
                    ET[nev] = t + s * hs
                    EX[nev] = xs
                    nev += 1
                continue
            if not down:
                continue
            s = _locate(gi, x, hs, K, pp, cfg, go)
            _interp(x, hs, K, s, xs)
            if gi == G_STRIKE or gi == G_GROUND:
                foot = foot_position(xs[:n], pp)
                vel = foot_velocity(xs[:n], xs[n:], pp)
                in_window = foot[0] >= cfg[CFG_STRIKE_DIST]
                if gi == G_STRIKE:
                    if in_window and vel[1] < 0.0 and s < s_stop:
                        s_stop, code_stop = s, EV_STRIKE
                    continue
                # ground crossing outside the strike window (or with strikes off) is a scuff
                if in_window and cfg[CFG_STRIKE_ON] != 0:
                    continue
                if cfg[CFG_SCUFF] == 1:
                    if s < s_stop:
                        s_stop, code_stop = s, EV_SCUFF
                elif nev < max_events:
                    EC[nev] = EV_SCUFF
                    ET[nev] = t + s * hs
                    EX[nev] = xs
                    nev += 1
                continue
            code = EV_FALL_HIP if gi == G_HIP else EV_FALL_BACK
            if s < s_stop:
                s_stop, code_stop = s, code
        if code_stop != 0:
            _interp(x, hs, K, s_stop, xs)
            t = t + s_stop * hs
            x[:] = xs
            T[npts] = t
            X[npts] = x
            npts += 1
            if nev < max_events:
                EC[nev] = code_stop
                ET[nev] = t
                EX[nev] = x
                nev += 1
            if code_stop == EV_STRIKE:
                status = ST_FOOT_STRIKE
            elif code_stop == EV_SCUFF:
                status = ST_SCUFF
            elif code_stop == EV_PHASE:
                status = ST_PHASE_END
            else:
                status = ST_FALL
            break

        t = t + hs
        x[:] = xn
        T[npts] = t
        X[npts] = x
        npts += 1
        for i in range(m):
            K[0, i] = K[6, i]
        g_old[:] = g_new
        vbig = False
        for i in range(n, m):
            if not abs(x[i]) <= vmax:
                vbig = True
        if vbig:
            status = ST_DIVERGED
            break
        if t >= t_max:
            status = ST_TIME_LIMIT
            break
        hs = h_next
    return npts, T, X, status, nev, EC, ET, EX, stats


@njit(cache=True, error_model="numpy")
def torques_along(X, npts, pc, idx, k1, k2, br, nbr, cf):
    """Controller torques (k, npts) and decoupling term (npts,) at stored states."""
    n = N
    k = idx.shape[0]
    D = np.empty((n, n))
    h = np.empty(n)
    phi = np.empty(k)
    dphi = np.empty(k)
    ddphi = np.empty(k)
    tau = np.empty(k)
    w = np.empty(k)
    U = np.empty((k, npts))
    E = np.empty((k, npts))
    dE = np.empty((k, npts))
    den = np.empty(npts)
    for j in range(npts):
        x = X[j]
        den[j] = control(x, pc, idx, k1, k2, br, nbr, cf, D, h, phi, dphi, ddphi, tau, w)
        for a in range(k):
            U[a, j] = tau[a]
            E[a, j] = x[idx[a]] - phi[a]
            dE[a, j] = x[n + idx[a]] - dphi[a] * x[n]
    return U, E, dE, den
