# ruff: noqa: F821  (names come from the header prepended at build time)
# Controller plug-in template: passive (zero torque).  NOT imported as is; see _vc_template.py
# for the plug-in interface.  cd = (pp,): the plant's packed parameters (D, h are the plant's).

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
    n = N
    mass_bias_into(x[:n], x[n:], cd[0], D, h)
    for a in range(tau.shape[0]):
        tau[a] = 0.0
    return 1.0


@njit(cache=True, error_model="numpy", inline="always")
def outputs(t, x, cd, ws, y, dy):
    return np.nan
