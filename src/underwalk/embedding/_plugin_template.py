# ruff: noqa: F821  (names come from the header and from _kernel_template.py, prepended at build time)
# Controller plug-in template: the Acrobot embedding (thesis 4.1.2, (4.14)-(4.23)).  NOT imported
# as is: underwalk.hybrid.compiled concatenates the embedding's kernels (_kernel_template.py, which
# defines embedding_control), this file and the hybrid simulator's integrator template, behind a
# header importing the model's generated kernels.  The plug-in interface is documented at the top
# of underwalk/control/_vc_template.py.
#
# Controller data cd = (pc, br, nbr, cf, gb, sc, inv, order, cheb_t, ref, cx1, tg, kg, kk):
#   pc (P,) packed parameters of the controller's model; br, nbr, cf the packed knee functions
#   Phi3bar, Phi4bar of q2; gb (4,) gravity weights; sc (3,) = (g, lo, hi): gravity [m/s^2] and the
#   tabulated q2 range [rad]; inv, order (4,) int64 chain permutations; cheb_t (4, C) Chebyshev
#   tables of F, F', d11bar, d11bar'; ref (8,), cx1 (C1,) the reference; tg (M,), kg (M, 4) the
#   LQR gain table K(t); kk (2,) knee PD gains.  (Layouts: _kernel_template.py.)
#
# Health number r = det beta of (4.21) [N m/rad] (signed): the torque law (4.23) divides by it, so
# the run is `singular` where |det beta| < Settings.singular_tol (the embedding passes its own
# singular_tol, 0.02 N m/rad by default); r = nan (-> diverged) when a torque is not finite.
# Outputs (k = 2): the knee constraint errors xi5 = q3 - Phi3bar(q2), xi7 = q4 - Phi4bar(q2) [rad],
# rates xi6, xi8 [rad/s]; den = det beta.

import math

import numpy as np
from numba import njit

REUSES_MODEL = True
REFCOUNT_FREE = True     # allocating nothing, no object mode: the integrator's hot path needs no reference counts


@njit(cache=True, error_model="numpy")
def make_work(cd):
    # xi (8,), xi_ref (4,), w (3,), grad (4,), H (4, 4), phi, dphi, ddphi (2,), dd (3,), gs (4, 4), det (1,)
    return (np.empty(8), np.empty(4), np.empty(3), np.empty(4), np.empty((4, 4)), np.empty(2), np.empty(2),
            np.empty(2), np.empty(3), np.empty((4, 4)), np.empty(1))


@njit(cache=True, error_model="numpy")
def n_outputs(cd):
    return 2


@njit(cache=True, error_model="numpy", inline="always")
def control(t, x, cd, ws, D, h, tau):
    pc, br, nbr, cf, gb, sc, inv, order, cheb_t, ref, cx1, tg, kg, kk = cd
    xi, xr, w, grad, H, phi, dphi, ddphi, dd, gs, dt = ws
    det = embedding_control(t, x, pc, br, nbr, cf, gb, sc[0], inv, order, cheb_t, sc[1], sc[2], ref, cx1, tg,
                            kg, kk, tau, xi, xr, w, D, h, grad, H, phi, dphi, ddphi, dd, gs)
    dt[0] = det
    if not math.isfinite(tau[0] + tau[1] + tau[2]):
        return math.nan
    return det


@njit(cache=True, error_model="numpy", inline="always")
def outputs(t, x, cd, ws, y, dy):
    xi = ws[0]
    y[0] = xi[4]
    dy[0] = xi[5]
    y[1] = xi[6]
    dy[1] = xi[7]
    return ws[10][0]
