# ruff: noqa: F821  (names come from the header prepended at build time)
# Template of the compiled continuous phase of the hybrid simulator; NOT imported as is.
#
# underwalk.hybrid.compiled concatenates a controller plug-in template (underwalk/control/
# _*_template.py: REUSES_MODEL, make_work, n_outputs, control, outputs) and this file, behind
# a header importing one generated model module (N, mass_bias_into, forward_dynamics_into,
# plant_solve_into, foot_state, joint_point) and eval_packed, writes the result to the
# code cache and imports it: the whole phase (controller, plant, Dormand-Prince 5(4) with
# dense output, guards, event location) runs compiled, with numba's on-disk cache. The guards,
# the event location and the plant's own solve depend on the model alone and come from the
# model's guards module (_guards_template.py, one per model structure, shared by its controllers).
#
# Argument conventions (float64 unless said):
#   x (2N,)      state [q, dq] in robot coordinates
#   pp           packed parameters of the plant
#   act (m,)     int64, actuated coordinates (B = columns of the identity)
#   cd           controller data (a tuple; its layout belongs to the controller plug-in)
#   c (N,)       phase weights, theta = c . q (guards PHASE and DPHASE)
#   ground (2,)  cos, sin of the ground slope (the ground descends by the slope in +x)
#   gk (G, 8)    int64 guard table, columns GK_*;  gp (G, 2) guard parameters, columns GP_*
#   lim (3,)     max |dq| [rad/s] (diverged above), singular_tol, minimal step [s]
#
# A guard is a zero-crossing function with a direction and an activity condition, paired with
# an action (stop with a status, or record an event and go on); the resets (impact,
# relabeling) are applied by the caller (underwalk.hybrid.walk) after a stopping guard.

import math

import numpy as np
from numba import njit
from numba.typed import List

from underwalk.hybrid import _butcher
from underwalk.hybrid._metrics import clearance_of, effort_of

# the guard table's columns (GK_*, GP_*), guard kinds (K_*), actions (A_*), windows (W_*), the
# integrators' codes (M_DP5, M_DOP853), the guards, the event location and the plant's own solve:
# the model's guards module (underwalk/hybrid/_guards_template.py), imported here
# @@GUARDS@@ (underwalk.hybrid.compiled: from underwalk_grd_<hash> import (...))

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
ST_NON_FINITE = 9
ST_STEP_COLLAPSE = 10
ST_VELOCITY = 11

# The Butcher tableaus of DOP853's dense output (underwalk.hybrid._butcher), frozen into the compiled code
# as constants (DP5's is in the guards module, with _interp); the trial steps are written out from both
# tableaus (the marker below, filled by underwalk.hybrid.compiled).
_AX8 = _butcher.DOP853["A_EXTRA"]       # (3, 16) the stages of DOP853's dense output
_CX8 = _butcher.DOP853["C_EXTRA"]       # (3,)
_D8 = _butcher.DOP853["D"]              # (4, 16)


def _per_method(method, **options):
    """``njit(cache=True, **options)`` for a closure made once per integrator, under a name of its own.

    numba names a compiled function's symbols by its qualified name, its argument types and a counter
    of the compiling process. The DP5 and DOP853 closures of one maker share the first two, so two
    processes that each compiled one of them (the thesis run, then a DOP853 study) could write the same
    symbol names into the cache, and a third process that loaded both got one's symbols bound to the
    other's code ("NRT_adapt_ndarray_to_python: 'descr' is NULL"; tests/test_phase_cache.py). A
    qualified name per integrator (``simulate_dp5``, ``simulate_dop853``) keeps the symbols apart and
    gives each closure its own index in the cache.
    """
    suffix = "dp5" if method == M_DP5 else "dop853"

    def wrap(fn):
        fn.__qualname__ = f"{fn.__name__}_{suffix}"
        return njit(cache=True, **options)(fn)
    return wrap


# the optional items of the plug-in interface (see _vc_template.py): a controller that finds its own
# model's closed-loop accelerations sets CONTROL_ACC and defines control_acc; the others get these
CONTROL_ACC = globals().get("CONTROL_ACC", False)
if "control_acc" not in globals():
    @njit(cache=True, error_model="numpy", inline="always")
    def control_acc(cd, ws, acc):
        return False

# REFCOUNT_FREE (a controller's promise: its functions are inlined, allocate nothing and call no object
# mode) compiles the trial steps and the dense output's extra stages without numba's reference counting
# (_nrt=False; the guards and the event location, in the model's guards module, never count them). The
# arrays they get are their caller's, alive for the whole call, so counting their references is pure
# cost: every inlined layer (rhs, control, the model's kernels) counted each array argument on every
# evaluation, about half of the closed loop's time (docs/benchmarks.md). The functions that allocate
# (simulate, along, the batch) keep it.
_REFCOUNTS = not globals().get("REFCOUNT_FREE", False)


@njit(cache=True, error_model="numpy", inline="always")
def rhs(t, x, pp, same, act, cd, ws, D, h, L, f, acc, tau, out):
    """x' = f(t, x) of the closed loop; returns the controller's health number r.

    The plant is the full model driven by the torques: D(q) ddq = B tau - h. When the
    controller leaves its model's D, h behind and that model's parameters are the plant's
    (``same``), they are reused for the plant; and where the controller has found that
    system's solution itself (``CONTROL_ACC``, ``control_acc``), the plant takes it.
    """
    n = N
    r = control(t, x, cd, ws, D, h, tau)
    if REUSES_MODEL and same:
        if not (CONTROL_ACC and control_acc(cd, ws, acc)):
            plant_solve_into(D, h, tau, acc)
    else:
        _plant_other(x, tau, pp, acc)
    for i in range(n):
        out[i] = x[n + i]
        out[n + i] = acc[i]
    return r


# @@TRIAL_STEPS@@ (underwalk.hybrid._butcher.trial_steps_source: _try_dp5, _try_dop853)


def _make_eval(method):
    """:func:`_eval` for one integrator: the closed loop evaluated by that integrator's trial step.

    Inlined into its callers (a few lines around one call of the trial step): numba links every callee's
    code into each caller's library and emits it again there, so an ``_eval`` of its own was one more
    machine-code copy of the whole trial step and its closed loop, about 3 s of a cold build.
    """
    @_per_method(method, error_model="numpy", _nrt=_REFCOUNTS, inline="always")
    def _eval(t, x, pp, same, act, cd, ws, D, h, L, f, acc, tau, W, ws1, out):
        """x' = f(t, x) of the closed loop into ``out``; returns the controller's health number.

        W (16, 2N) and ws1 (2N,) are scratch. The evaluation is the trial step's own (a step of 0),
        so it is the same arithmetic as every stage's.
        """
        if method == M_DP5:
            r, _fin, _e = _try_dp5(t, x, 0.0, W, ws1, ws1, 0.0, 0.0, pp, same, act, cd, ws, D, h, L, f, acc, tau)
        else:
            r, _fin, _e = _try_dop853(t, x, 0.0, W, ws1, ws1, 0.0, 0.0, pp, same, act, cd, ws, D, h, L, f, acc,
                                      tau)
        for i in range(x.shape[0]):
            out[i] = W[0, i]
        return r
    return _eval


_eval_dp5 = _make_eval(M_DP5)
_eval_dop853 = _make_eval(M_DOP853)


@njit(cache=True, error_model="numpy", _nrt=_REFCOUNTS, **COMPILED_ONLY)
def _dense_dop853(t, x, xn, hs, K, F, xs, pp, same, act, cd, ws, D, h, L, f, acc, tau, W, ws1):
    """The three extra stages of DOP853's dense output and its coefficients F (7, m); W, ws1 scratch."""
    m = 2 * N       # a constant of the build (see _butcher._stage_loop)
    for s in range(13, 16):
        row = s - 13
        for i in range(m):
            a = 0.0
            for j in range(s):
                a += _AX8[row, j] * K[j, i]
            xs[i] = x[i] + hs * a
        _eval_dop853(t + _CX8[row] * hs, xs, pp, same, act, cd, ws, D, h, L, f, acc, tau, W, ws1, K[s])
    for i in range(m):
        dy = xn[i] - x[i]
        F[0, i] = dy
        F[1, i] = hs * K[0, i] - dy
        F[2, i] = 2.0 * dy - hs * (K[12, i] + K[0, i])
        for r in range(4):
            a = 0.0
            for j in range(16):
                a += _D8[r, j] * K[j, i]
            F[3 + r, i] = hs * a


@njit(cache=True, error_model="numpy", _nrt=_REFCOUNTS, **COMPILED_ONLY)
def _record_event(EC, EG, ET, EX, nev, gk, gi, t, x):
    """Record guard gi's event at (t, x) as event nev while the table has room; returns the new count
    (the table holds the first max_events = EC.shape[0] events)."""
    if nev >= EC.shape[0]:
        return nev
    EC[nev] = gk[gi, GK_EVENT]
    EG[nev] = gi
    ET[nev] = t
    for i in range(x.shape[0]):
        EX[nev, i] = x[i]
    return nev + 1


def _make_simulate(method):
    """:func:`simulate` for one integrator (``method``: M_DP5 or M_DOP853), a constant of the closure.

    numba drops the branches of the other integrator before it types the function, so a build
    compiles only its own trial step (the DP5 and DOP853 steps each hold their copies of the
    closed loop inlined, about a fifth of a cold build each). Each closure has a name and a cache
    index of its own (:func:`_per_method`).
    """
    @_per_method(method, error_model="numpy")
    def simulate(x0, t0, t_max, rtol, atol, h_init, h_max, pp, same, act, cd, c, ground, gk, gp, lim,
                 max_points, max_events, with_outputs):
        """Integrate one continuous phase from (t0, x0) until a stopping guard, t_max or a failure.

        Returns (n_points, T, X, status, n_events, EC, ET, EX, EG, stats, U, FXY, AU, AE, AdE, Aden, AA):
        EC event codes, EG the guard that produced each event, stats = nfev, accepted, rejected,
        U (n_points, m) the torques at the stored points (those of the last stage of each step, which
        evaluates the step's end: the same numbers as a new evaluation there), FXY the swing foot where
        the guards computed it. With ``with_outputs``, AU .. AA are :func:`_outputs_at`'s results at the stored
        points, computed here after the integration (the same calls on the same states: one compiled
        entry point instead of two, and one machine-code copy of the trial step fewer in the build);
        else they are empty.
        """
        n = N
        m = 2 * n
        nu = act.shape[0]
        ng = gk.shape[0]
        # storage grows by doubling up to max_points (a short phase allocates little)
        cap = min(max_points, 256)
        T = np.empty(cap)
        X = np.empty((cap, m))
        U = np.empty((cap, nu))
        FXY = np.full((cap, 2), np.nan)   # the swing foot at the stored points, where the guards computed it
        fxy = np.empty(2)
        EC = np.zeros(max_events, dtype=np.int64)
        EG = np.zeros(max_events, dtype=np.int64)
        ET = np.zeros(max_events)
        EX = np.zeros((max_events, m))
        stats = np.zeros(3, dtype=np.int64)   # nfev, accepted, rejected
        ws = make_work(cd)
        D = np.empty((n, n))
        L = np.empty((n, n))
        h = np.empty(n)
        f = np.empty(n)
        acc = np.empty(n)
        tau = np.empty(nu)
        tau_n = np.empty(nu)           # the torques at the end of the accepted step
        K = np.empty((16, m))          # stages (DP5: 7, DOP853: 13 and 3 for the dense output)
        W = np.empty((16, m))          # scratch of the single evaluations (_eval)
        ws1 = np.empty(m)
        F = np.empty((7, m))           # DOP853 dense-output coefficients
        xs = np.empty(m)
        xn = np.empty(m)
        g_old = np.empty(ng)
        g_new = np.empty(ng)
        vmax = lim[0]
        sing_tol = lim[1]
        h_min_abs = lim[2]

        t = t0
        x = np.empty(m)
        for i in range(m):
            x[i] = x0[i]
            X[0, i] = x0[i]
        T[0] = t
        npts = 1
        # (np.int64 and np.bool_ below, not the bare literals: numba types a literal argument as a type of its
        # own and compiled _record_event and guard_active once more for each, about 0.3 s of a cold build)
        nev = np.int64(0)
        status = ST_RUNNING
        if method == M_DP5:
            r = _eval_dp5(t, x, pp, same, act, cd, ws, D, h, L, f, acc, tau, W, ws1, K[0])
        else:
            r = _eval_dop853(t, x, pp, same, act, cd, ws, D, h, L, f, acc, tau, W, ws1, K[0])
        stats[0] += 1
        for a in range(nu):
            U[0, a] = tau[a]
        # a failure at the start ends the phase there (the integration loop below does not run)
        if not math.isfinite(r):
            status = ST_NON_FINITE
        elif abs(r) < sing_tol:
            status = ST_SINGULAR
        else:
            for i in range(m):
                if not (math.isfinite(x[i]) and math.isfinite(K[0, i])):
                    # e.g. dq = 1e308: the squared velocities overflow at once
                    status = ST_NON_FINITE
                    break
        if status == ST_RUNNING:
            guard_values(x, pp, c, ground, gk, gp, g_old, fxy)
            FXY[0, 0] = fxy[0]
            FXY[0, 1] = fxy[1]
            # a start already past a guard that checks the start (e.g. the swing foot below the ground
            # outside the strike window: a scuff at t = 0)
            for gi in range(ng):
                at_start = gk[gi, GK_AT_START]
                if at_start == 0 or gk[gi, GK_ACTION] == A_OFF or gk[gi, GK_DIR] > 0 or not g_old[gi] < -START_TOL:
                    continue
                if at_start == 2:   # checked against the strike window, whatever the guard's own window
                    fx, fy, vx, vy = _foot(x, pp)
                    if fx * ground[0] - fy * ground[1] >= gp[gi, GP_WINDOW]:
                        continue
                elif not guard_active(gi, x, pp, ground, gk, gp, np.bool_(False)):
                    continue
                nev = _record_event(EC, EG, ET, EX, nev, gk, gi, t, x)
                if gk[gi, GK_ACTION] == A_STOP:
                    status = gk[gi, GK_STATUS]
                    break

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
        hs = min(hs, h_max, t_max - t0)
        h_next = hs

        while status == ST_RUNNING:
            if npts >= max_points:
                status = ST_STEP_LIMIT
                break
            if npts >= cap:
                cap = min(max_points, 2 * cap)
                T2 = np.empty(cap)
                X2 = np.empty((cap, m))
                U2 = np.empty((cap, nu))
                FXY2 = np.full((cap, 2), np.nan)
                for j in range(npts):
                    T2[j] = T[j]
                    for i in range(m):
                        X2[j, i] = X[j, i]
                    for a in range(nu):
                        U2[j, a] = U[j, a]
                    FXY2[j, 0] = FXY[j, 0]
                    FXY2[j, 1] = FXY[j, 1]
                T = T2
                X = X2
                U = U2
                FXY = FXY2
            if t_max - t < h_min_abs:
                # what is left of the time limit is below the smallest step: the time limit is reached
                status = ST_TIME_LIMIT
                break
            if t + hs > t_max:
                hs = t_max - t
            accepted = False
            tries = 0
            while not accepted:
                tries += 1
                # (not >=: a NaN step size collapses too); 60 rejections in a row shrink any step below the
                # minimum (each at least x0.2), so the bound only ends what cannot succeed
                if not hs >= h_min_abs or tries > 60:
                    status = ST_STEP_COLLAPSE
                    break
                if method == M_DP5:
                    rmin, rfin, enorm = _try_dp5(t, x, hs, K, xs, xn, rtol, atol, pp, same, act, cd, ws, D, h, L, f,
                                                 acc, tau)
                    stats[0] += 6
                else:
                    rmin, rfin, enorm = _try_dop853(t, x, hs, K, xs, xn, rtol, atol, pp, same, act, cd, ws, D, h, L,
                                                    f, acc, tau)
                    stats[0] += 12
                if not rfin:
                    # a controller value overflowed inside this step: end at the last good state
                    status = ST_NON_FINITE
                    break
                if rmin < sing_tol:
                    # the controller became singular inside this step: end at the last good state
                    status = ST_SINGULAR
                    break
                expo = -0.2 if method == M_DP5 else -0.125    # -1 / (error estimator order + 1)
                if enorm <= 1.0:
                    accepted = True
                    fac = 10.0 if enorm == 0.0 else min(10.0, 0.9 * enorm ** expo)
                    h_next = min(hs * fac, h_max)
                else:
                    stats[2] += 1
                    fac = 0.2 if not math.isfinite(enorm) else max(0.2, 0.9 * enorm ** expo)
                    hs = hs * fac
            if status != ST_RUNNING:
                break
            stats[1] += 1
            for a in range(nu):
                tau_n[a] = tau[a]          # the last stage evaluated the step's end (DOP853's dense output may follow)

            # events on this step: the earliest stopping root wins; recording guards log their roots
            guard_values(xn, pp, c, ground, gk, gp, g_new, fxy)
            s_stop = 2.0
            g_stop = np.int64(-1)
            dense = method == M_DP5      # DOP853's dense output costs 3 more evaluations: only when needed
            for gi in range(ng):
                action = gk[gi, GK_ACTION]
                if action == A_OFF:
                    continue
                go = g_old[gi]
                gn = g_new[gi]
                if gk[gi, GK_DIR] < 0:
                    crossed = go > 0.0 and gn <= 0.0
                else:
                    crossed = go < 0.0 and gn >= 0.0
                if not crossed:
                    continue
                if method == M_DOP853:       # (a test of the constant alone: DP5's build never compiles this call)
                    if not dense:
                        _dense_dop853(t, x, xn, hs, K, F, xs, pp, same, act, cd, ws, D, h, L, f, acc, tau, W, ws1)
                        stats[0] += 3
                        dense = True
                s = _locate(method, gi, x, hs, K, F, pp, c, ground, gk, gp, go, xs)
                _interp(method, x, hs, K, F, s, xs)
                if not guard_active(gi, xs, pp, ground, gk, gp, np.bool_(True)):
                    continue
                if action == A_STOP:
                    if s < s_stop:
                        s_stop, g_stop = s, gi
                else:
                    nev = _record_event(EC, EG, ET, EX, nev, gk, gi, t + s * hs, xs)
            if g_stop >= 0:
                _interp(method, x, hs, K, F, s_stop, xs)
                t = t + s_stop * hs
                for i in range(m):
                    x[i] = xs[i]
                    X[npts, i] = x[i]
                T[npts] = t
                if method == M_DP5:
                    _eval_dp5(t, X[npts], pp, same, act, cd, ws, D, h, L, f, acc, tau, W, ws1, xs)
                else:
                    _eval_dop853(t, X[npts], pp, same, act, cd, ws, D, h, L, f, acc, tau, W, ws1, xs)
                for a in range(nu):
                    U[npts, a] = tau[a]
                npts += 1
                nev = _record_event(EC, EG, ET, EX, nev, gk, g_stop, t, x)
                status = gk[g_stop, GK_STATUS]
                break

            t = t + hs
            for i in range(m):
                x[i] = xn[i]
                X[npts, i] = x[i]
            T[npts] = t
            for a in range(nu):
                U[npts, a] = tau_n[a]
            FXY[npts, 0] = fxy[0]
            FXY[npts, 1] = fxy[1]
            npts += 1
            last = 6 if method == M_DP5 else 12     # first same as last
            for i in range(m):
                K[0, i] = K[last, i]
            for gi in range(ng):
                g_old[gi] = g_new[gi]
            vbig = False
            for i in range(n, m):
                if not abs(x[i]) <= vmax:
                    vbig = True
            if vbig:
                status = ST_VELOCITY
                break
            if t >= t_max:
                status = ST_TIME_LIMIT
                break
            hs = h_next
        # (the DP5 build calls only DP5's: method is a constant of this closure)
        if method == M_DP5:
            AU, AE, AdE, Aden, AA = _outputs_at_dp5(T, X, npts if with_outputs else 0, pp, same, act, cd)
        else:
            AU, AE, AdE, Aden, AA = _outputs_at_dop853(T, X, npts if with_outputs else 0, pp, same, act, cd)
        return npts, T, X, status, nev, EC, ET, EX, EG, stats, U, FXY, AU, AE, AdE, Aden, AA

    return simulate


#: the phase integrated with Dormand-Prince 5(4), and with DOP853 (the same arguments)
simulate_dp5 = _make_simulate(M_DP5)
simulate_dop853 = _make_simulate(M_DOP853)


@njit(cache=True, error_model="numpy", inline="always")
def _eval_work(cd, nu):
    """Scratch for single evaluations of the closed loop and the outputs after them (:func:`_eval`, ``outputs``):
    (ws, D, L, h, f, acc, tau (nu,), y, dy (k,), xd, W (16, 2N), ws1). For the passes over stored points of
    :func:`_outputs_at` and the batch."""
    n = N
    k = n_outputs(cd)
    return (make_work(cd), np.empty((n, n)), np.empty((n, n)), np.empty(n), np.empty(n), np.empty(n), np.empty(nu),
            np.empty(k), np.empty(k), np.empty(2 * n), np.empty((16, 2 * n)), np.empty(2 * n))


def _make_outputs_at(method):
    """:func:`_outputs_at` for one integrator (a constant of the closure, as for :func:`_eval`: the other
    integrator's trial step is never compiled into a build)."""
    @_per_method(method, error_model="numpy", inline="always")
    def _outputs_at(T, X, npts, pp, same, act, cd):
        """At the stored states X[:npts]: torques (m, npts), outputs and their rates (k, npts), decoupling
        term (npts,) and the plant's accelerations ddq (N, npts), each from one evaluation of the closed loop
        by the integrator's trial step (:func:`_eval`). Inlined into :func:`simulate`, after its integration."""
        n = N
        nu = act.shape[0]
        k = n_outputs(cd)
        ws, D, L, h, f, acc, tau, y, dy, xd, W, ws1 = _eval_work(cd, nu)
        U = np.empty((nu, npts))
        E = np.empty((k, npts))
        dE = np.empty((k, npts))
        A = np.empty((n, npts))
        den = np.empty(npts)
        for j in range(npts):
            x = X[j]
            if method == M_DP5:
                _eval_dp5(T[j], x, pp, same, act, cd, ws, D, h, L, f, acc, tau, W, ws1, xd)
            else:
                _eval_dop853(T[j], x, pp, same, act, cd, ws, D, h, L, f, acc, tau, W, ws1, xd)
            den[j] = outputs(T[j], x, cd, ws, y, dy)
            for a in range(nu):
                U[a, j] = tau[a]
            for a in range(k):
                E[a, j] = y[a]
                dE[a, j] = dy[a]
            for i in range(n):
                A[i, j] = xd[n + i]
        return U, E, dE, den, A
    return _outputs_at


_outputs_at_dp5 = _make_outputs_at(M_DP5)
_outputs_at_dop853 = _make_outputs_at(M_DOP853)


# --- the batch: many runs of one module in one call, across the cores (numba threads)
#: columns of the batch's integer outputs OI (R, BI_SIZE)
BI_STATUS = 0
BI_NPTS = 1
BI_NEV = 2
BI_NFEV = 3
BI_ACCEPTED = 4
BI_REJECTED = 5
BI_LAST_EVENT = 6             # code of the last event (0: none)
BI_SIZE = 7
#: columns of the batch's float outputs OF (R, BF_SIZE)
BF_T_END = 0
BF_STEP_LENGTH = 1
BF_FOOT_HEIGHT_END = 2
BF_MIN_CLEARANCE = 3          # nan: the foot was never in mid-swing
BF_MIN_CLEARANCE_T = 4
BF_MIN_CLEARANCE_X = 5
BF_MIN_CLEARANCE_Q1 = 6
BF_MISALIGNMENT_MAX = 7       # nan: no target
BF_EFFORT = 8
BF_SIZE = 9
#: columns of the per-run settings S (R, BS_SIZE)
BS_T0 = 0
BS_T_MAX = 1
BS_RTOL = 2
BS_ATOL = 3
BS_H_INIT = 4
BS_H_MAX = 5
BS_VMAX = 6                   # BS_VMAX .. BS_MIN_STEP: the lim array of simulate()
BS_SING_TOL = 7
BS_MIN_STEP = 8
BS_STRIKE_DISTANCE = 9
BS_HAS_TARGET = 10
BS_SIZE = 11


@njit(cache=True)
def cd_list(cd):
    """A typed list of controller data holding ``cd`` (for :func:`simulate_batch`'s CDS).

    Built here, in cached compiled code, with :func:`cd_push` for the further runs: a ``numba.typed.List``
    made from Python compiles its methods for the item type in every new process (0.85 s), uncached.
    """
    out = List()
    out.append(cd)
    return out


@njit(cache=True)
def cd_push(out, cd):
    """Append one run's controller data to :func:`cd_list`'s list."""
    out.append(cd)


def _make_simulate_batch(method):
    """:func:`simulate_batch` for one integrator (see :func:`_make_simulate`)."""
    @_per_method(method, error_model="numpy", nogil=True)
    def simulate_batch(lo, hi, X0, S, PP, SAME, act_in, CDS, C, G, gk_in, GP, TGT, max_points, max_events, ev_scuff,
                       OI, OF, XE, PT, PV, FE, SC):
        """Runs lo .. hi-1 of a batch of R runs of this module's phase, each as :func:`simulate` and the
        metrics of a single run. ``underwalk.hybrid.phase.run_phase_batch`` calls it from several Python
        threads at once, each on the blocks of runs it takes in turn (``batch_blocks``); it holds no GIL
        (``nogil``).

        Inputs: X0 (R, 2N) starts, S (R, BS_SIZE) settings, PP (R, P) plant parameters, SAME (R,) bool,
        CDS a typed list of R controller data, C (R, N) phase weights, G (R, 2) ground, GP (R, G, 2) guard
        parameters, TGT (R, N) targets; ev_scuff is the scuff's event code. Outputs (filled, each call its
        own rows): OI, OF, XE (R, 2N) final states, PT (R, m) peak |torque|, PV (R, N) peak |velocity|,
        FE (R, k) final outputs, SC (R, w) scuff times (nan-padded by the caller).

        Each run: the phase, then the metrics of StepResult.metrics at its stored points. The per-run code is
        written here, in the loop, and not in a function of its own that the loop calls: numba emits every
        callee's code again in its caller's library, so that function was one more copy of simulate and the
        trial step to optimize and emit, about 2 s of the first batch's build (docs/benchmarks.md).

        Python threads and not numba's ``prange``: the parallel loop's own lowering compiled the whole phase
        into its gufunc again, about 8 s of the batch's first compile (docs/benchmarks.md)."""
        n = N
        m = 2 * n
        for r in range(lo, hi):
            # copies of this run's inputs: arrays of its own, so that the threads never touch the reference
            # counts of shared arrays (contended atomics on one cache line cost more than the copies)
            s = S[r].copy()
            pp = PP[r].copy()
            cd = CDS[r]
            act = act_in.copy()
            gk = gk_in.copy()
            lim = s[BS_VMAX:BS_MIN_STEP + 1].copy()
            # False (the metrics below need no outputs at every point), as a plain bool computed at run time: a
            # literal False is a type of its own for numba and would compile a second simulate beside the one
            # single runs compiled and cached
            no_outputs = max_points < 0
            if method == M_DP5:
                npts, T, X, status, nev, EC, ET, EX, EG, st, US, FXY, _au, _ae, _ade, _aden, _aa = simulate_dp5(
                    X0[r].copy(), s[BS_T0], s[BS_T_MAX], s[BS_RTOL], s[BS_ATOL], s[BS_H_INIT], s[BS_H_MAX], pp, SAME[r],
                    act, cd, C[r].copy(), G[r].copy(), gk, GP[r].copy(), lim, max_points, max_events, no_outputs)
            else:
                npts, T, X, status, nev, EC, ET, EX, EG, st, US, FXY, _au, _ae, _ade, _aden, _aa = simulate_dop853(
                    X0[r].copy(), s[BS_T0], s[BS_T_MAX], s[BS_RTOL], s[BS_ATOL], s[BS_H_INIT], s[BS_H_MAX], pp, SAME[r],
                    act, cd, C[r].copy(), G[r].copy(), gk, GP[r].copy(), lim, max_points, max_events, no_outputs)
            OI[r, BI_STATUS] = status
            OI[r, BI_NPTS] = npts
            OI[r, BI_NEV] = nev
            OI[r, BI_NFEV] = st[0]
            OI[r, BI_ACCEPTED] = st[1]
            OI[r, BI_REJECTED] = st[2]
            OI[r, BI_LAST_EVENT] = EC[nev - 1] if nev > 0 else 0
            # the scuff times (the summary's "scuffs"), up to the table's width
            ns = 0
            for e in range(nev):
                if EC[e] == ev_scuff and ns < SC.shape[1]:
                    SC[r, ns] = ET[e]
                    ns += 1
            # torques, outputs and the foot along the stored points, as _outputs_at and StepResult.metrics compute them
            nu = act.shape[0]
            k = n_outputs(cd)
            ws, D, L, h, f, acc, tau, y, dy, xd, W, ws1 = _eval_work(cd, nu)
            U = np.empty((nu, npts))
            FX = np.empty(npts)
            FY = np.empty(npts)
            for a in range(nu):
                PT[r, a] = 0.0
            for i in range(n):
                PV[r, i] = 0.0
            for j in range(npts):
                x = X[j]
                if j == npts - 1:
                    if method == M_DP5:
                        _eval_dp5(T[j], x, pp, SAME[r], act, cd, ws, D, h, L, f, acc, tau, W, ws1, xd)
                    else:
                        _eval_dop853(T[j], x, pp, SAME[r], act, cd, ws, D, h, L, f, acc, tau, W, ws1, xd)
                    outputs(T[j], x, cd, ws, y, dy)
                    for a in range(k):
                        FE[r, a] = y[a]
                for a in range(nu):
                    U[a, j] = US[j, a]
                    v = abs(US[j, a])
                    if v > PT[r, a] or v != v:
                        PT[r, a] = v
                for i in range(n):
                    v = abs(x[n + i])
                    if v > PV[r, i] or v != v:
                        PV[r, i] = v
                if FXY[j, 0] == FXY[j, 0]:         # the guards' foot at this point: the same call, the same state
                    FX[j] = FXY[j, 0]
                    FY[j] = FXY[j, 1]
                else:
                    fx, fy, _vx, _vy = _foot(x, pp)     # (the position as foot_position computes it)
                    FX[j] = fx
                    FY[j] = fy
            last = npts - 1
            for i in range(m):
                XE[r, i] = X[last, i]
            OF[r, BF_T_END] = T[last]
            OF[r, BF_STEP_LENGTH] = FX[last]
            OF[r, BF_FOOT_HEIGHT_END] = FY[last]
            best, jb = clearance_of(FX, FY, npts, s[BS_STRIKE_DISTANCE])
            if jb >= 0:
                OF[r, BF_MIN_CLEARANCE] = best
                OF[r, BF_MIN_CLEARANCE_T] = T[jb]
                OF[r, BF_MIN_CLEARANCE_X] = FX[jb]
                OF[r, BF_MIN_CLEARANCE_Q1] = X[jb, 0]
            else:
                for col in range(BF_MIN_CLEARANCE, BF_MIN_CLEARANCE_Q1 + 1):
                    OF[r, col] = np.nan
            if s[BS_HAS_TARGET] != 0.0:
                mis = 0.0
                for i in range(n):
                    v = abs(X[last, i] - TGT[r, i])
                    if v > mis or v != v:
                        mis = v
                OF[r, BF_MISALIGNMENT_MAX] = mis
            else:
                OF[r, BF_MISALIGNMENT_MAX] = np.nan
            OF[r, BF_EFFORT] = effort_of(T, U, npts)
    return simulate_batch


simulate_batch_dp5 = _make_simulate_batch(M_DP5)
simulate_batch_dop853 = _make_simulate_batch(M_DOP853)
