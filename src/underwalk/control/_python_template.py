# ruff: noqa: F821  (names come from the header prepended at build time)
# Controller plug-in template: a controller written in Python (the slow path).  NOT imported
# as is; see _vc_template.py for the plug-in interface.  The integrator stays compiled and
# calls back into Python once per right-hand-side evaluation through numba's object mode.
# cd = (key,): key (1,) int64, the registry key of the callable in underwalk.control.python.

import numpy as np
from numba import njit, objmode

REUSES_MODEL = False


def _py_control(key, t, x, tau):
    from underwalk.control.python import call_registered

    return call_registered(int(key), float(t), x, tau)


@njit(cache=True)
def make_work(cd):
    return (np.empty(1),)


@njit(cache=True)
def n_outputs(cd):
    return 0


@njit(cache=True)
def control(t, x, cd, ws, D, h, tau):
    key = cd[0][0]
    with objmode(r="float64"):
        r = _py_control(key, t, x, tau)
    return r


@njit(cache=True)
def outputs(t, x, cd, ws, y, dy):
    return np.nan
