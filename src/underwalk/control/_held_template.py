# ruff: noqa: F821  (names come from the header prepended at build time)
# Controller plug-in template: a HELD torque (zero-order hold of a sampled-data controller) with the
# actuator's continuous-time losses.  NOT imported as is; see _vc_template.py for the plug-in interface.
#
# cd = (tau_hold, pp, dmot, visc, coul, veps, aidx):
#   tau_hold (m,)  the motor torque held over the sample interval [N m], joint side; the Python loop
#                  (underwalk.hybrid.sampled) writes it in place before each interval
#   pp (P,)        the plant's packed parameters: D, h here are the plant's (REUSES_MODEL)
#   dmot (m,)      reflected rotor inertia G^2 J_m [kg m^2] added to D[a, a] of each actuated coordinate
#   visc (m,)      viscous friction b [N m s/rad]; coul (m,) Coulomb friction F_c [N m]
#   veps (1,)      velocity scale of the smoothed Coulomb law [rad/s]
#   aidx (m,)      int64, the actuated coordinates
#
# Applied motor torque (the losses act on the true motor speed w = S dq, continuously, between samples;
# S = MOTOR_S of the model's generated module, rows of the identity unless the robot has a motor map):
#   tau_a = tau_hold_a - b_a w_a - F_c,a tanh(w_a / veps)
# Plant: (D(q) + S^T diag(G^2 J_m) S) ddq + h(q, dq) = B tau,  B = S^T   (Spong's reflected-inertia
# model: the rotor turns at G w_a; its gyroscopic coupling with the carrying link is neglected, so the
# added inertia is constant and brings no Coriolis terms).

import math

import numpy as np
from numba import njit

REUSES_MODEL = True
REFCOUNT_FREE = True     # inlined, allocating nothing: the integrator's hot path needs no reference counts


@njit(cache=True, error_model="numpy")
def make_work(cd):
    return (np.empty(1),)


@njit(cache=True, error_model="numpy")
def n_outputs(cd):
    return 0


@njit(cache=True, error_model="numpy", inline="always")
def control(t, x, cd, ws, D, h, tau):
    hold, pp, dmot, visc, coul, veps, aidx = cd
    n = N
    mass_bias_into(x[:n], x[n:], pp, D, h)
    ok = True
    for a in range(tau.shape[0]):
        if MOTOR_IDENTITY:
            j = aidx[a]
            D[j, j] += dmot[a]
            v = x[n + j]
        else:
            v = 0.0
            for i in range(n):
                v += MOTOR_S[a, i] * x[n + i]
                if MOTOR_S[a, i] != 0.0:
                    for j in range(n):
                        D[i, j] += dmot[a] * MOTOR_S[a, i] * MOTOR_S[a, j]
        tau[a] = hold[a] - visc[a] * v - coul[a] * math.tanh(v / veps[0])
        if not math.isfinite(tau[a]):
            ok = False
    return 1.0 if ok else math.nan


@njit(cache=True, error_model="numpy", inline="always")
def outputs(t, x, cd, ws, y, dy):
    return np.nan
