# ruff: noqa: F821  (names come from the header prepended at build time)
# Template of the compiled guards of the hybrid simulator; NOT imported as is.
#
# underwalk.hybrid.compiled builds one module from this file per model structure (behind a header
# importing the model's generated kernels: N, foot_state, joint_point, forward_dynamics_into), and the
# integrator template of every controller on that model imports it (the marker line there): the
# guards, the event location on the dense output and the plant's own solve depend on the model alone,
# so a second controller on a model loads them from numba's cache instead of compiling them again
# (docs/benchmarks.md). Their functions allocate nothing and are compiled without numba's reference
# counting (_nrt=False); the argument conventions are the integrator template's.

import numpy as np
from numba import njit

from underwalk.hybrid import _butcher

#: what the integrator template imports from this module (underwalk.hybrid.compiled writes the import)
__all__ = ["GK_KIND", "GK_DIR", "GK_ACTION", "GK_JOINT", "GK_EVENT", "GK_STATUS", "GK_WINDOW", "GK_AT_START",
           "GK_SIZE", "START_TOL", "GP_OFFSET", "GP_WINDOW", "K_FOOT_HEIGHT", "K_PHASE", "K_JOINT_HEIGHT",
           "K_DPHASE", "A_OFF", "A_STOP", "A_RECORD", "W_ALWAYS", "W_AHEAD_DOWN", "W_BEHIND", "M_DP5",
           "M_DOP853", "_plant_other", "_foot", "_joint", "guard_value", "guard_values", "guard_active",
           "_interp", "_locate", "COMPILED_ONLY"]

#: the options of a function that only compiled code calls: no entry point from Python and no C-callable
#: wrapper. numba builds both for every function it compiles; for the dozen that only ``simulate`` calls that
#: was 2.1 s of a 27.5 s profiled cold build, about 5% of the real one (docs/benchmarks.md). Such a function
#: must never be called from Python: numba gives it no entry point, and the call crashes the process.
COMPILED_ONLY = {"no_cpython_wrapper": True, "no_cfunc_wrapper": True}

# --- guard table columns
GK_KIND = 0        # K_*
GK_DIR = 1         # -1: fires when the value falls through zero; +1: when it rises through zero
GK_ACTION = 2      # A_*
GK_JOINT = 3       # joint index for K_JOINT_HEIGHT
GK_EVENT = 4       # event code recorded
GK_STATUS = 5      # status code when the guard stops the phase
GK_WINDOW = 6      # W_*
GK_AT_START = 7    # 1: a start below zero (and the guard active) fires at t = 0; 2: ... behind the window
GK_SIZE = 8
#: a start counts as past a guard only beyond this margin: a swing foot that starts on the ground (after an
#: impact, or as written in a file) sits there to round-off (1e-16 m), not 1 nm below it
START_TOL = 1e-9
GP_OFFSET = 0      # value subtracted (strike tolerance, final phase, minimal hip height)
GP_WINDOW = 1      # strike window distance along the ground [m]

K_FOOT_HEIGHT = 0  # swing-foot height above the ground line through the stance foot
K_PHASE = 1        # c . q
K_JOINT_HEIGHT = 2 # height of joint GK_JOINT above the ground line
K_DPHASE = 3       # c . dq

A_OFF = 0
A_STOP = 1
A_RECORD = 2

W_ALWAYS = 0
W_AHEAD_DOWN = 1   # swing foot at least GP_WINDOW ahead along the ground, moving toward it
W_BEHIND = 2       # swing foot less than GP_WINDOW ahead

#: integrators: DP5 = Dormand-Prince 5(4) (scipy RK45), DOP853 = Dormand-Prince 8(5,3) (scipy DOP853)
M_DP5 = 5
M_DOP853 = 8

# Shampine's quartic dense output of Dormand-Prince 5(4) (underwalk.hybrid._butcher), for _interp
_P = _butcher.DP5["P"]   # (7, 4)


@njit(cache=True, error_model="numpy", _nrt=False, **COMPILED_ONLY)
def _plant_other(x, tau, pp, acc):
    """acc = D^-1 (B tau - h) of the plant with its own parameters (not inlined: one copy of the model)."""
    n = N
    forward_dynamics_into(x[:n], x[n:], tau, pp, acc)


@njit(cache=True, error_model="numpy", _nrt=False, **COMPILED_ONLY)
def _foot(x, pp):
    """The swing foot's position and velocity at state x: the generated foot_state, compiled once and called.

    (It is inlined into nothing here: a guard evaluates it once per accepted step, against six
    or more evaluations of the closed loop, and each inlined copy cost the cold build about half
    a second.)
    """
    n = N
    return foot_state(x[:n], x[n:], pp)


@njit(cache=True, error_model="numpy", _nrt=False, **COMPILED_ONLY)
def _joint(x, pp, j):
    """The position of joint point j at state x (the generated joint_point, compiled once and called)."""
    return joint_point(x[:N], pp, j)


@njit(cache=True, error_model="numpy", _nrt=False, **COMPILED_ONLY)
def guard_value(gi, x, pp, c, ground, gk, gp):
    """Value of guard gi at state x."""
    n = N
    kind = gk[gi, GK_KIND]
    if kind == K_FOOT_HEIGHT:
        fx, fy, vx, vy = _foot(x, pp)
        return fx * ground[1] + fy * ground[0] - gp[gi, GP_OFFSET]
    if kind == K_PHASE:
        s = 0.0
        for i in range(n):
            s += c[i] * x[i]
        return s - gp[gi, GP_OFFSET]
    if kind == K_JOINT_HEIGHT:
        jx, jy = _joint(x, pp, gk[gi, GK_JOINT])
        return jx * ground[1] + jy * ground[0] - gp[gi, GP_OFFSET]
    s = 0.0
    for i in range(n):
        s += c[i] * x[n + i]
    return s - gp[gi, GP_OFFSET]


@njit(cache=True, error_model="numpy", _nrt=False, **COMPILED_ONLY)
def guard_values(x, pp, c, ground, gk, gp, out, fxy):
    """Values of all guards at state x (as :func:`guard_value`; the swing foot's position computed once).

    A guard that is off gets 0 (its value is never read). ``fxy`` (2,) gets the swing foot's position
    where a guard needed it, else nan (the batch's metrics take it from there).
    """
    have_foot = False
    fx = np.nan
    fy = np.nan
    for gi in range(gk.shape[0]):
        if gk[gi, GK_ACTION] == A_OFF:
            out[gi] = 0.0
        elif gk[gi, GK_KIND] == K_FOOT_HEIGHT:
            if not have_foot:
                fx, fy, vx, vy = _foot(x, pp)
                have_foot = True
            out[gi] = fx * ground[1] + fy * ground[0] - gp[gi, GP_OFFSET]
        else:
            out[gi] = guard_value(gi, x, pp, c, ground, gk, gp)
    fxy[0] = fx
    fxy[1] = fy


@njit(cache=True, error_model="numpy", _nrt=False, **COMPILED_ONLY)
def guard_active(gi, x, pp, ground, gk, gp, with_velocity):
    """The activity condition of guard gi at state x."""
    w = gk[gi, GK_WINDOW]
    if w == W_ALWAYS:
        return True
    fx, fy, vx, vy = _foot(x, pp)
    along = fx * ground[0] - fy * ground[1]
    ahead = along >= gp[gi, GP_WINDOW]
    if w == W_BEHIND:
        return not ahead
    if not ahead:
        return False
    if not with_velocity:
        return True
    return vx * ground[1] + vy * ground[0] < 0.0


@njit(cache=True, error_model="numpy", _nrt=False, **COMPILED_ONLY)
def _interp(method, x0, hstep, K, F, s, out):
    """The dense output at fraction s of the step from x0: Shampine's quartic (DP5), degree 7 (DOP853)."""
    m = 2 * N       # the state's size, a constant of the build (see _butcher._stage_loop)
    if method == M_DP5:
        s2 = s * s
        s3 = s2 * s
        s4 = s3 * s
        for i in range(m):
            acc = 0.0
            for r in range(7):
                acc += K[r, i] * (_P[r, 0] * s + _P[r, 1] * s2 + _P[r, 2] * s3 + _P[r, 3] * s4)
            out[i] = x0[i] + hstep * acc
        return
    for i in range(m):
        y = 0.0
        for j in range(7):
            y += F[6 - j, i]
            if j % 2 == 0:
                y *= s
            else:
                y *= 1.0 - s
        out[i] = y + x0[i]


@njit(cache=True, error_model="numpy", _nrt=False, **COMPILED_ONLY)
def _locate(method, gi, x0, hstep, K, F, pp, c, ground, gk, gp, g0, xs):
    """Root in s of guard gi on the dense output over the step (Illinois, ~1e-15 in s)."""
    a, b = 0.0, 1.0
    fa = g0
    _interp(method, x0, hstep, K, F, 1.0, xs)
    fb = guard_value(gi, xs, pp, c, ground, gk, gp)
    side = 0
    cc = 1.0
    for _ in range(200):
        if fb == fa:
            cc = 0.5 * (a + b)
        else:
            cc = (a * fb - b * fa) / (fb - fa)
        if not (a < cc < b):
            cc = 0.5 * (a + b)
        _interp(method, x0, hstep, K, F, cc, xs)
        fc = guard_value(gi, xs, pp, c, ground, gk, gp)
        if fc == 0.0 or (b - a) < 1e-15:
            break
        if (fc > 0) == (fb > 0):
            b, fb = cc, fc
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = cc, fc
            if side == 1:
                fb *= 0.5
            side = 1
        if abs(fc) < 1e-14:
            break
    return cc
