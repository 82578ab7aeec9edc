"""Export the k-constraint virtual-constraint controller as plain C99.

The generated ``uw_control(q, dq, tau)`` is the controller of thesis
(4.3)-(4.9) with a general phase variable ``theta = c . q``. With ``u`` the
unactuated coordinate (``ConstraintSet.phase_index``), ``a`` running over the
constrained (actuated) coordinates and ``h = C(q, dq) dq + G(q)``::

    theta = c.q,  dtheta = c.dq;  Phi, Phi', Phi'' at theta
    e_a = q_a - Phi_a,  de_a = dq_a - Phi_a' dtheta
    w_a = Phi_a'' dtheta^2 - k1_a e_a - k2_a de_a                    (4.3)-(4.5)
    den = D_uu (1 - sum_a c_a Phi_a') / c_u + sum_a D_ua Phi_a'
    num = h_u + sum_a D_ua w_a - D_uu (sum_a c_a w_a) / c_u
    ddtheta = -num / den                                             (4.9)
    ddq_a = w_a + Phi_a' ddtheta,  ddq_u = (ddtheta - sum_a c_a ddq_a) / c_u
    tau_a = (D ddq + h)_a                                            (4.8)

The unactuated row of ``D ddq + h = B tau`` (zero torque) gives ``ddtheta``;
for ``c = e_u`` (the default) this is exactly (4.9), ``den = d11 + d1a.Phi'``.
The mass matrix and the bias come from the SymPy model
(:attr:`underwalk.model.dynamics.Model.symbolic`), common-subexpression
eliminated and printed with SymPy's C99 printer; the sines and cosines of sums
of joint angles are rewritten through the absolute link angles (n sine/cosine
pairs per call). The parameters are one ``static const`` array printed with 17
significant digits (exact round trip of the doubles). The constraints are the
piecewise polynomials of :meth:`ConstraintSet.packed`, evaluated with the same
binary search and Horner pass as :func:`underwalk.constraints._compiled.eval_packed`.

The generated code allocates nothing, has no mutable globals and calls only
``sin`` and ``cos`` from libm (``isfinite`` is a C99 classification macro).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ParameterError, ShapeError
from ._cgen import (
    MAKEFILE,
    c_array,
    check_torque_limits,
    codes_defines,
    codes_table,
    fill,
    lit,
    model_function,
    number,
    piecewise_function,
    saturation_code,
    vector,
    write_folder,
)

__all__ = ["export_c", "CExport", "RETURN_CODES"]

#: Return codes of ``uw_control`` (name, value, meaning). ``>= 0``: ``tau`` is valid.
RETURN_CODES = (
    ("UW_OK", 0, "tau holds the controller torques"),
    ("UW_SATURATED", 1, "tau is valid but at least one torque was clipped to +-max_torque"
                        " (only returned when exported with max_torque)"),
    ("UW_ERR_NONFINITE", -1, "an entry of q or dq is NaN or infinite; tau set to zero"),
    ("UW_ERR_OUT_OF_RANGE", -2, "theta = c.q is outside the constraints' domain widened by the margin;"
                                " tau set to zero"),
    ("UW_ERR_SINGULAR", -3, "abs(den) < singular_tol * D_uu: the constraints cannot be enforced at this"
                            " state (thesis 4.1.1); tau set to zero"),
    ("UW_ERR_OVERFLOW", -4, "a torque came out non-finite (finite but huge inputs); tau set to zero"),
)

FILES = ("underwalk_controller.h", "underwalk_controller.c", "main.c", "Makefile", "README.md")


@dataclass(frozen=True)
class CExport:
    """What :func:`export_c` wrote.

    Attributes
    ----------
    out_dir : Path
    files : tuple of Path
        The generated files (header, source, ``main.c``, ``Makefile``, ``README.md``).
    n_q, n_tau : int
        Lengths of ``q``/``dq`` and of ``tau``.
    coordinates : tuple of str
        Robot coordinate names, the order of ``q`` and ``dq``.
    actuated : tuple of int
        0-based robot coordinates driven by ``tau[0..n_tau-1]``, in order.
    phase : tuple of float
        ``c`` of ``theta = c . q``, length ``n_q``.
    domain : tuple of float
        The constraints' domain ``(lo, hi)`` in ``theta`` [rad].
    theta_range : tuple of float
        ``(lo - margin, hi + margin)``: outside it ``uw_control`` returns ``UW_ERR_OUT_OF_RANGE``.
    singular_tol : float
    max_torque : tuple of float or None
        Per actuated joint [N m].
    """

    out_dir: Path
    files: tuple
    n_q: int
    n_tau: int
    coordinates: tuple
    actuated: tuple
    phase: tuple
    domain: tuple
    theta_range: tuple
    singular_tol: float
    max_torque: tuple | None


# --------------------------------------------------------------------------- validation


def _check_inputs(model, constraints, gains, phase, max_torque, margin, singular_tol):
    from ..constraints import ConstraintSet
    from ..model.dynamics import Model

    if not isinstance(model, Model):
        raise ParameterError(f"model = {model!r}: must be an underwalk Model")
    if not isinstance(constraints, ConstraintSet):
        raise ParameterError(f"constraints = {constraints!r}: must be a ConstraintSet")
    n = model.n
    if constraints.n != n:
        raise ParameterError(f"constraints {constraints.name!r} are for {constraints.n} coordinates;"
                             f" {model.name} has {n}")
    if tuple(constraints.indices) != tuple(model.actuated_indices):
        raise ParameterError(
            f"constraints {constraints.name!r} constrain coordinates {constraints.indices} but {model.name}"
            f" actuates {model.actuated_indices}: one constraint per actuated joint")
    k = constraints.k
    try:
        k1, k2 = gains.k1, gains.k2
    except AttributeError:
        raise ParameterError(f"gains = {gains!r}: must have k1 and k2 (underwalk.sim.simulate.Gains)") from None
    if hasattr(gains, "resized"):
        gains = gains.resized(k)
        k1, k2 = gains.k1, gains.k2
    k1 = vector(k1, k, "gains.k1")
    k2 = vector(k2, k, "gains.k2")
    for name, arr in (("gains.k1", k1), ("gains.k2", k2)):
        for i, v in enumerate(arr):
            if v < 0:
                raise ParameterError(f"{name}[{i}] = {v!r}: must be >= 0")
    u = constraints.phase_index
    if isinstance(phase, (int, np.integer)) and not isinstance(phase, bool):
        if int(phase) != u:
            raise ParameterError(f"phase = {phase!r}: a single coordinate as phase must be the unactuated one,"
                                 f" {u} ({model.coords.names[u]}); give weights c for theta = c . q otherwise")
        phase = None
    if phase is None:
        c = tuple(1.0 if j == u else 0.0 for j in range(n))
    else:
        c = vector(phase, n, "phase")
        if np.ndim(phase) == 0:
            raise ShapeError(f"phase = {phase!r}: must be a vector c of {n} numbers (theta = c . q)")
        if c[u] == 0.0:
            raise ParameterError(f"phase[{u}] = 0: the phase theta = c . q must depend on the unactuated"
                                 f" coordinate {model.coords.names[u]} (c_u != 0)")
    lim = check_torque_limits(max_torque, k)
    margin = number(margin, "margin")
    if margin < 0:
        raise ParameterError(f"margin = {margin!r} rad: must be >= 0")
    singular_tol = number(singular_tol, "singular_tol")
    if not 0 <= singular_tol < 1:
        raise ParameterError(f"singular_tol = {singular_tol!r}: must be in [0, 1)")
    return k1, k2, c, lim, margin, singular_tol


# --------------------------------------------------------------------------- templates

_HEADER = """\
/* underwalk_controller.h: virtual-constraint controller @TITLE@.
 * Generated by underwalk @VERSION@ (underwalk.export.export_c): do not edit, export again.
 *
 * Robot: @ROBOT@; constraints: @CONSTRAINTS@.
 * q and dq are in the robot's coordinates, in this order: @COORDS@ [rad, rad/s].
 * tau[i] is the torque of the actuated joint @ACTUATED@ [N m].
 * Phase variable: theta = @THETA@ [rad]; designed domain [@LO@, @HI@] rad,
 * accepted with a margin of @MARGIN@ rad.
 */
#ifndef UNDERWALK_CONTROLLER_H
#define UNDERWALK_CONTROLLER_H

#ifdef __cplusplus
extern "C" {
#endif

#define UW_N_Q @NQ@
#define UW_N_TAU @NTAU@
static const int uw_n_q = UW_N_Q;      /* length of q and dq */
static const int uw_n_tau = UW_N_TAU;  /* length of tau */

/* Return codes of uw_control: >= 0 means tau is valid, < 0 means tau was set to zero. */
@CODES@

/* Torques of the virtual-constraint controller (thesis 4.3-4.9) at the state (q, dq).
 *
 * q, dq: UW_N_Q entries each, read only; tau: UW_N_TAU entries, written.
 * Returns @RETURNS@ or one of the UW_ERR_* codes above.
 * Pure function: no allocation, no global state; safe to call from any thread.
 */
int uw_control(const double *q, const double *dq, double *tau);

#ifdef __cplusplus
}
#endif

#endif /* UNDERWALK_CONTROLLER_H */
"""

_SOURCE = """\
/* underwalk_controller.c: virtual-constraint controller @TITLE@.
 * Generated by underwalk @VERSION@ (underwalk.export.export_c): do not edit, export again.
 *
 * Control law (thesis 4.3-4.9 with the phase theta = c.q; u the unactuated coordinate,
 * a over the constrained ones, h = C(q, dq) dq + G(q)):
 *   e_a = q_a - Phi_a(theta), de_a = dq_a - Phi_a'(theta) dtheta
 *   w_a = Phi_a'' dtheta^2 - k1_a e_a - k2_a de_a
 *   den = D_uu (1 - sum_a c_a Phi_a') / c_u + sum_a D_ua Phi_a'
 *   num = h_u + sum_a D_ua w_a - D_uu (sum_a c_a w_a) / c_u
 *   ddtheta = -num / den, ddq_a = w_a + Phi_a' ddtheta, ddq_u = (ddtheta - sum_a c_a ddq_a) / c_u
 *   tau_a = (D ddq + h)_a@MOTORDOC@
 * Only sin and cos are called from libm; nothing is allocated; every global is const.
 */
#include <math.h>

#include "underwalk_controller.h"

#define UW_K @NTAU@       /* number of constraints = actuated joints */
#define UW_U @U@       /* the unactuated coordinate (0-based) */
#define UW_NB @NB@      /* breaks per constraint (padded) */
#define UW_ORDER @ORDER@   /* polynomial order (degree + 1, padded) */

/* Constrained coordinates, in the order of tau. */
static const int uw_idx[UW_K] = @IDX@;
/* Phase theta = sum_j uw_c[j] q[j]; c_u = uw_c[UW_U] != 0. */
static const double uw_c[UW_N_Q] = @C@;
/* Error-dynamics gains e'' + k2 e' + k1 e = 0 per constraint (thesis 4.3). */
static const double uw_k1[UW_K] = @K1@;
static const double uw_k2[UW_K] = @K2@;
@LIMITS@
/* The constraints Phi_a(theta) as piecewise polynomials (ConstraintSet.packed()):
 * on piece j, Phi_a = sum_p uw_coefs[a][j][p] (theta - uw_breaks[a][j])^p. */
static const int uw_nbreaks[UW_K] = @NBR@;
static const double uw_breaks[UW_K][UW_NB] = @BREAKS@;
static const double uw_coefs[UW_K][UW_NB - 1][UW_ORDER] = @COEFS@;
@MOTORCONST@
@PARAMS@
@MODEL@
@PIECEWISE@

int uw_control(const double *q, const double *dq, double *tau)
{
    double D[UW_N_Q][UW_N_Q], h[UW_N_Q], ddq[UW_N_Q];
    double phi[UW_K], dphi[UW_K], ddphi[UW_K], w[UW_K];
    double theta = 0.0, dtheta = 0.0, cw = 0.0, cdphi = 0.0;
    double duu, num, den, ddtheta, s, e, de;
    int i, j, a, b;
@MOTORDECL@@SATDECL@
    for (a = 0; a < UW_K; ++a) {
        tau[a] = 0.0;
    }
    for (i = 0; i < UW_N_Q; ++i) {
        if (!isfinite(q[i]) || !isfinite(dq[i])) {
            return UW_ERR_NONFINITE;
        }
        theta += uw_c[i] * q[i];
        dtheta += uw_c[i] * dq[i];
    }
@RANGE@
    uw_mass_bias(q, dq, D, h);
    uw_constraints(theta, phi, dphi, ddphi);
    for (a = 0; a < UW_K; ++a) {
        j = uw_idx[a];
        e = q[j] - phi[a];
        de = dq[j] - dphi[a] * dtheta;
        w[a] = ddphi[a] * dtheta * dtheta - uw_k1[a] * e - uw_k2[a] * de;
        cw += uw_c[j] * w[a];
        cdphi += uw_c[j] * dphi[a];
    }
    duu = D[UW_U][UW_U];
    num = h[UW_U];
    den = duu * (1.0 - cdphi) / uw_c[UW_U];
    for (a = 0; a < UW_K; ++a) {
        j = uw_idx[a];
        num += D[UW_U][j] * w[a];
        den += D[UW_U][j] * dphi[a];
    }
    num -= duu * cw / uw_c[UW_U];
    if ((den < 0.0 ? -den : den) < @TOL@ * duu) {
        return UW_ERR_SINGULAR;
    }
    ddtheta = -num / den;
    s = ddtheta;
    for (a = 0; a < UW_K; ++a) {
        j = uw_idx[a];
        ddq[j] = w[a] + dphi[a] * ddtheta;
        s -= uw_c[j] * ddq[j];
    }
    ddq[UW_U] = s / uw_c[UW_U];
    for (a = 0; a < UW_K; ++a) {
        j = uw_idx[a];
        s = D[j][UW_U] * ddq[UW_U] + h[j];
        for (b = 0; b < UW_K; ++b) {
            s += D[j][uw_idx[b]] * ddq[uw_idx[b]];
        }
        @STORE@
    }
@MOTORMAP@    for (a = 0; a < UW_K; ++a) {
        if (!isfinite(tau[a])) {
            for (b = 0; b < UW_K; ++b) {
                tau[b] = 0.0;
            }
            return UW_ERR_OVERFLOW;
        }
    }
@SATURATE@
}
"""

_MAIN = """\
/* main.c: example use of uw_control. Reads states from stdin and prints torques.
 *
 * Input: whitespace-separated numbers, UW_N_Q values of q then UW_N_Q values of dq per state
 * (robot coordinates @COORDS@; "nan" and "inf" are read as such).
 * Output: one line per state: the return code of uw_control, then the UW_N_TAU torques [N m]
 * with 17 significant digits. Exit status 0, or 1 when the input ends inside a state or holds
 * something that is not a number.
 * Build: cc -std=c99 -O2 -o uw_main main.c underwalk_controller.c -lm
 */
#include <stdio.h>

#include "underwalk_controller.h"

int main(void)
{
    double x[2 * UW_N_Q], tau[UW_N_TAU];
    long state = 0;
    int i, got, rc;
    for (;;) {                      /* one pass per state; ends at the end of the input */
        for (i = 0; i < 2 * UW_N_Q; ++i) {
            got = scanf("%lf", &x[i]);
            if (got != 1) {
                break;
            }
        }
        if (i == 0 && got == EOF) {
            return 0;
        }
        if (i < 2 * UW_N_Q) {
            fprintf(stderr, "uw_main: state %ld: expected %d numbers (q then dq), read %d\\n",
                    state + 1, 2 * uw_n_q, i);
            return 1;
        }
        rc = uw_control(x, x + UW_N_Q, tau);
        printf("%d", rc);
        for (i = 0; i < uw_n_tau; ++i) {
            printf(" %.17g", tau[i]);
        }
        printf("\\n");
        ++state;
    }
}
"""

_README = """\
# Exported controller: @TITLE@

Generated by underwalk @VERSION@ (`underwalk export ... --lang c`). Do not edit:
export again. Plain C99; no allocation, no mutable globals, only `sin`/`cos`
from libm.

* Robot: @ROBOT@
* Constraints: @CONSTRAINTS@ (@K@ constraints, piecewise polynomials)
* Gains (e'' + k2 e' + k1 e = 0, thesis 4.3): k1 = @K1LIST@, k2 = @K2LIST@
* Phase variable: theta = @THETA@ [rad]; designed domain [@LO@, @HI@] rad;
  `uw_control` accepts theta in [@TLO@, @THI@] (margin @MARGIN@ rad)
* Singularity test: abs(den) < @TOLREPR@ * D_uu
* Saturation: @SAT@

## Files

| file | what |
|---|---|
| `underwalk_controller.h` | `uw_control`, the sizes `uw_n_q`, `uw_n_tau` (`UW_N_Q`, `UW_N_TAU`), the return codes |
| `underwalk_controller.c` | the controller: model D(q), C dq + G, the constraints, the feedback law |
| `main.c` | example: reads states (q then dq) from stdin, prints the return code and the torques |
| `Makefile` | `make` builds `libunderwalk_controller.so` and `uw_main` |

## Interface

`q`, `dq`: @NQ@ entries in the robot's coordinates, in this order: @COORDS@ [rad, rad/s].
`tau`: @NTAU@ torques [N m] of the actuated coordinates @ACTUATED@, in this order.

| code | value | meaning |
|---|---|---|
@CODETABLE@

## Build

    cc -std=c99 -O2 -fPIC -shared -o libunderwalk_controller.so underwalk_controller.c -lm
    cc -std=c99 -O2 -o uw_main main.c underwalk_controller.c -lm

or `make`. Example:

    echo "@EXAMPLE@" | ./uw_main
"""


def _theta_text(c, names) -> str:
    terms = []
    for cj, nm in zip(c, names):
        if cj == 0.0:
            continue
        terms.append(nm if cj == 1.0 else f"{cj:.17g}*{nm}")
    return " + ".join(terms)


def _motor_map_code(model) -> dict:
    """The C text of the motor map: none where every motor turns its own joint (the generalized forces
    on the actuated coordinates are the motor torques), else ``tau = inv(B[idx]) gen`` with the model's
    ``input_matrix()`` (a motor pushing against another link than its parent, e.g. RABBIT's hips)."""
    if not model.has_motor_map:
        return {"@MOTORDOC@": "", "@MOTORCONST@": "", "@MOTORDECL@": "", "@STORE@": "tau[a] = s;", "@MOTORMAP@": ""}
    idx = list(model.actuated_indices)
    inv = np.linalg.inv(np.asarray(model.input_matrix(), dtype=float)[idx])
    return {
        "@MOTORDOC@": ("\n *   motor torques: tau = uw_motor_inv gen, gen_a = (D ddq + h)_a (the motor map: a motor"
                       "\n *   pushing against another link than its parent turns several joint coordinates)"),
        "@MOTORCONST@": ("/* Motor torques from the generalized forces on the constrained coordinates:\n"
                         " * tau = uw_motor_inv gen (inverse of the rows uw_idx of the input matrix B). */\n"
                         f"static const double uw_motor_inv[UW_K][UW_K] = {c_array(inv)};\n"),
        "@MOTORDECL@": "    double gen[UW_K];\n",
        "@STORE@": "gen[a] = s;",
        "@MOTORMAP@": ("    for (a = 0; a < UW_K; ++a) {\n        s = 0.0;\n        for (b = 0; b < UW_K; ++b) {\n"
                       "            s += uw_motor_inv[a][b] * gen[b];\n        }\n        tau[a] = s;\n    }\n"),
    }


def export_c(model, constraints, gains, out_dir, *, phase=None, max_torque=None, margin: float = 0.05,
             singular_tol: float = 1e-6, title: str = "") -> CExport:
    """Write the virtual-constraint controller as a C99 library with an example program.

    Parameters
    ----------
    model : Model
        The robot the controller believes in (its D(q), C dq + G and parameters).
    constraints : ConstraintSet
        One constraint per actuated coordinate (thesis 4.1.1); evaluated at ``theta``.
    gains : Gains
        ``k1``, ``k2`` per constraint (a single value is repeated, as in
        :meth:`underwalk.sim.simulate.Gains.resized`).
    out_dir : str or Path
        Folder to write (created; the five generated files are overwritten).
    phase : array_like, shape (n,), or int, optional
        ``c`` of the phase ``theta = c . q``; default ``e_u`` (the unactuated
        coordinate, the thesis's ``q1``; an int must name it). ``c_u`` must be
        nonzero.
    max_torque : float or array_like, shape (k,), optional
        Torque limit per actuated joint [N m]; torques are clipped to
        ``[-max_torque, max_torque]`` and ``uw_control`` returns ``UW_SATURATED``.
    margin : float
        [rad] ``uw_control`` accepts ``theta`` in ``[lo - margin, hi + margin]``
        of ``constraints.domain`` (the polynomials extrapolate that far); outside
        it returns ``UW_ERR_OUT_OF_RANGE``. Default 0.05 rad (about 3 degrees).
    singular_tol : float
        ``UW_ERR_SINGULAR`` when ``|den| < singular_tol * D_uu``; default as
        :class:`underwalk.sim.simulate.StopRule`.
    title : str
        Shown in the generated comments (e.g. the scenario name).

    Returns
    -------
    CExport
        The files written and the interface (sizes, coordinate names, ranges).

    Raises
    ------
    ParameterError, ShapeError
        Constraints that do not match the model's actuation, bad gains, a phase
        with ``c_u = 0``, a non-positive torque limit, a negative margin.
    """
    import underwalk

    k1, k2, c, lim, margin, singular_tol = _check_inputs(model, constraints, gains, phase, max_torque, margin,
                                                         singular_tol)
    n = model.n
    k = constraints.k
    u = constraints.phase_index
    names = tuple(model.coords.names)
    idx = tuple(int(i) for i in constraints.indices)
    br, nbr, cf = constraints.packed()
    lo, hi = constraints.domain
    tlo, thi = lo - margin, hi + margin
    title = title or f"{model.name}, {constraints.name or 'constraints'}"
    theta_txt = _theta_text(c, names)
    func, params = model_function(model)

    codes = codes_defines(RETURN_CODES)
    range_lines = []
    if math.isfinite(tlo):
        range_lines.append(f"theta < {lit(tlo)}")
    if math.isfinite(thi):
        range_lines.append(f"theta > {lit(thi)}")
    rng = ""
    if range_lines:
        rng = (f"    /* designed domain [{lo!r}, {hi!r}] rad, margin {margin!r} rad */\n"
               f"    if ({' || '.join(range_lines)}) {{\n        return UW_ERR_OUT_OF_RANGE;\n    }}")
    limits, satdecl, saturate = saturation_code(lim)
    motor = _motor_map_code(model)
    actuated = ", ".join(names[i] for i in idx)
    subs = {
        "@TITLE@": title, "@VERSION@": underwalk.__version__, "@ROBOT@": model.name,
        "@CONSTRAINTS@": constraints.name or "(unnamed)", "@COORDS@": ", ".join(names), "@ACTUATED@": actuated,
        "@THETA@": theta_txt, "@LO@": repr(lo), "@HI@": repr(hi), "@MARGIN@": repr(margin),
        "@TLO@": repr(tlo), "@THI@": repr(thi),
        "@NQ@": str(n), "@NTAU@": str(k), "@U@": str(u), "@NB@": str(br.shape[1]), "@ORDER@": str(cf.shape[2]),
        "@IDX@": "{" + ", ".join(map(str, idx)) + "}", "@C@": c_array(np.array(c)), "@K1@": c_array(np.array(k1)),
        "@K2@": c_array(np.array(k2)), "@LIMITS@": limits, "@NBR@": "{" + ", ".join(str(int(v)) for v in nbr) + "}",
        "@BREAKS@": c_array(br), "@COEFS@": c_array(cf), "@PARAMS@": params, "@MODEL@": func,
        "@SATDECL@": satdecl, "@RANGE@": rng, "@TOL@": lit(singular_tol), "@TOLREPR@": repr(singular_tol),
        "@K1LIST@": repr(list(k1)), "@K2LIST@": repr(list(k2)), "@SATURATE@": saturate,
        "@CODES@": codes, "@K@": str(k),
        "@RETURNS@": "UW_OK" if lim is None else "UW_OK, UW_SATURATED",
        "@SAT@": "none" if lim is None else "|tau_i| <= " + ", ".join(f"{v:g}" for v in lim) + " N m",
        "@CODETABLE@": codes_table(RETURN_CODES),
        "@PIECEWISE@": piecewise_function("uw_constraints", "Phi, Phi', Phi'' of every constraint at theta"),
        **motor,
    }
    theta_mid = 0.5 * (lo + hi) if math.isfinite(lo + hi) else 0.0
    q_mid = np.array(constraints.posture(theta_mid), dtype=float)
    q_mid[u] = (theta_mid - sum(c[j] * q_mid[j] for j in range(n) if j != u)) / c[u]
    subs["@EXAMPLE@"] = " ".join(f"{v:.6g}" for v in np.r_[np.asarray(q_mid, dtype=float), np.zeros(n)])

    texts = {"underwalk_controller.h": fill(_HEADER, subs), "underwalk_controller.c": fill(_SOURCE, subs),
             "main.c": fill(_MAIN, subs), "Makefile": MAKEFILE, "README.md": fill(_README, subs)}
    out, paths = write_folder(out_dir, texts, FILES)
    return CExport(out, paths, n, k, names, idx, c, (float(lo), float(hi)), (float(tlo), float(thi)),
                   singular_tol, lim)
