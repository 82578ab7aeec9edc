r"""The regression approach, closed: refit (4.24)-(4.26) to the embedding's own step.

Thesis 4.2.1 fitted ``q2, q3, q4`` against ``q1`` on the trajectory of the
Acrobot-embedding controller of [9] (MATLAB, degrees 6, 5, 5) and printed
the coefficients (4.24)-(4.26) (:func:`underwalk.constraints.preset`
``"regression"``). :func:`refit_constraints` does the same regression with
:func:`underwalk.constraints.fit_polynomial` on a step simulated here, and
returns a :class:`~underwalk.constraints.ConstraintSet` that
:func:`underwalk.sim.simulate.simulate_step` runs (the three-constraint
controller of 4.1.1). :func:`compare_refit` sets the refit against the
printed polynomials; :func:`compare_methods` sets the embedding's step beside
three-constraint steps (thesis 4.3).
"""

from __future__ import annotations

import numpy as np

from ..constraints import ConstraintSet, fit_polynomial, preset
from ..errors import ParameterError

__all__ = ["refit_constraints", "compare_refit", "compare_methods"]


def refit_constraints(result, degrees=(6, 5, 5), *, name: str = "embedding-refit") -> ConstraintSet:
    """Least-squares polynomials ``q2(q1)``, ``q3(q1)``, ``q4(q1)`` fitted to a simulated step.

    Parameters
    ----------
    result : StepResult
        A step (normally :func:`~underwalk.embedding.run_embedding`'s); its
        samples are the integrator's accepted steps (about 1 ms apart with
        the default ``max_step``) and the terminal event.
    degrees : (int, int, int)
        Degrees for ``q2``, ``q3``, ``q4`` (thesis: 6, 5, 5).
    name : str, keyword-only

    Returns
    -------
    ConstraintSet
        Indices 1, 2, 3 (``q2, q3, q4``), phase ``q1``; the domain is the
        sampled ``q1`` range (the polynomials extrapolate outside it).

    Notes
    -----
    ``q1`` is not monotonic along the embedding's step (it first dips back
    from -0.1213 to about -0.125 rad, because the reference starts with
    ``dq1 < 0``), so near the start the data are double-valued in ``q1`` and
    the regression averages the two branches, as the thesis's did (its
    figures 4.6-4.7).
    """
    degs = tuple(degrees)
    if len(degs) != 3:
        raise ParameterError(f"degrees = {degrees!r}: needs three degrees (q2, q3, q4)")
    q = np.asarray(result.q)
    if q.shape[0] != 4 or q.shape[1] < max(degs) + 2:
        raise ParameterError(f"result.q has shape {q.shape}: needs 4 rows and more samples than the degree")
    q1 = q[0]
    funcs = {}
    for j, d in zip((1, 2, 3), degs):
        funcs[j] = fit_polynomial(q1, q[j], int(d), label=f"Phi{j + 1}: refit to the embedding step (deg {d})")
    label = getattr(result, "label", "")
    return ConstraintSet(funcs, name=name,
                         description=f"thesis 4.2.1 regression redone (degrees {degs}) on the simulated "
                                     f"Acrobot-embedding step {label!r} ({q1.size} samples, q1 in "
                                     f"[{q1.min():.4f}, {q1.max():.4f}] rad)")


def compare_refit(refit: ConstraintSet, thesis: ConstraintSet | None = None, q1_range=(-0.15, 0.35),
                  n: int = 1001, data=None) -> dict:
    """Coefficients and curve differences of a refit against the thesis's (4.24)-(4.26).

    Parameters
    ----------
    refit : ConstraintSet
        From :func:`refit_constraints`.
    thesis : ConstraintSet, optional
        Default ``preset("regression")``.
    q1_range : (float, float)
        Where the curves are compared [rad] (the thesis's regression domain).
    n : int
        Comparison points.
    data : StepResult, optional
        The step the refit came from: adds each fit's residual to it and the
        thesis polynomials' deviation from it.

    Returns
    -------
    dict
        Per coordinate ``"q2"``, ``"q3"``, ``"q4"``: ``coef_refit``,
        ``coef_thesis`` (ascending powers of ``q1``), ``max_diff`` and
        ``rms_diff`` over ``q1_range`` with ``at_q1`` (where the largest
        difference is), ``max_diff_overlap`` over the part of ``q1_range``
        inside the refit's sampled domain, and with ``data``:
        ``fit_residual_max`` and ``thesis_vs_data_max``. Also ``q4_minus_q3``
        (the constant offset of each set: the thesis's is 0.40000) and
        ``q1_range``, ``overlap``.
    """
    thesis = thesis or preset("regression")
    lo, hi = (float(v) for v in q1_range)
    x = np.linspace(lo, hi, int(n))
    olo, ohi = max(lo, refit.domain[0]), min(hi, refit.domain[1])
    inside = (x >= olo) & (x <= ohi)
    out = {"q1_range": [lo, hi], "overlap": [olo, ohi]}
    for j in (1, 2, 3):
        fr, ft = refit[j], thesis[j]
        d = fr(x) - ft(x)
        k = int(np.argmax(np.abs(d)))
        entry = {"coef_refit": fr.coef.tolist(), "coef_thesis": ft.coef.tolist(),
                 "max_diff": float(np.abs(d).max()), "at_q1": float(x[k]),
                 "rms_diff": float(np.sqrt(np.mean(d ** 2))),
                 "max_diff_overlap": float(np.abs(d[inside]).max()) if inside.any() else None}
        if data is not None:
            q = np.asarray(data.q)
            entry["fit_residual_max"] = float(np.abs(fr(q[0]) - q[j]).max())
            entry["thesis_vs_data_max"] = float(np.abs(ft(q[0]) - q[j]).max())
        out[f"q{j + 1}"] = entry
    off_r = refit[3](x) - refit[2](x)
    off_t = thesis[3](x) - thesis[2](x)
    out["q4_minus_q3"] = {"refit_min": float(off_r.min()), "refit_max": float(off_r.max()),
                          "thesis_min": float(off_t.min()), "thesis_max": float(off_t.max())}
    return out


def compare_methods(result, *, constraint_sets=None, dq1: float = 1.5, gain: float = 100.0,
                    t_max: float = 0.5) -> dict:
    """The embedding's step beside three-constraint steps from the same (4.27) posture (thesis 4.3).

    Parameters
    ----------
    result : StepResult
        The embedding's step (:func:`~underwalk.embedding.run_embedding`).
    constraint_sets : mapping of str -> ConstraintSet, optional
        Default: the thesis's ``"regression"`` (4.24)-(4.26) and
        ``"lagrange4"`` (4.31)-(4.32) presets and the refit of ``result``.
    dq1 : float
        Initial ``dq1`` of the three-constraint runs [rad/s] (thesis: 1.5);
        ``dq2 .. dq4`` are (4.27)'s.
    gain : float
        The thesis's gain ``K`` (``k1 = k2 = K``).
    t_max : float
        Time limit [s].

    Returns
    -------
    dict
        ``{"table": {label: metrics}, "results": {label: StepResult}}``;
        the metrics are ``status``, ``step_duration``, ``step_length``,
        ``peak_torque``, ``peak_velocity``, ``effort``,
        ``misalignment_max``, ``min_clearance``.
    """
    from ..sim.simulate import Gains, StopRule, simulate_step

    model = result.model
    q0 = np.asarray(result.q[:, 0], dtype=float)
    dq0 = np.array([dq1, -7.9128, 4.8934, 4.8934])
    sets = dict(constraint_sets) if constraint_sets is not None else {
        "three constraints, regression (4.24)-(4.26)": preset("regression"),
        "three constraints, lagrange4 (4.31)-(4.32)": preset("lagrange4"),
        "three constraints, refit to the embedding": refit_constraints(result),
    }
    results = {"acrobot embedding (two constraints)": result}
    for label, cs in sets.items():
        results[label] = simulate_step(model, cs, q0, dq0, Gains.thesis(gain, 3), StopRule(), t_max=t_max,
                                       target_end=result.target_end, label=f"{label}, dq1 = {dq1:g}")
    keys = ("step_duration", "step_length", "peak_torque", "peak_velocity", "effort", "misalignment_max",
            "min_clearance")
    table = {}
    for label, r in results.items():
        m = r.metrics()
        table[label] = {"status": r.status, **{k: m[k] for k in keys}}
    return {"table": table, "results": results}
