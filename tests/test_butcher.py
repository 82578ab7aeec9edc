"""The integrators' tableaus and their written-out trial steps (underwalk.hybrid._butcher).

The compiled trial steps are generated source with one literal per nonzero coefficient. Here that
source runs as plain Python (numba's decorator replaced by the identity) on a test ODE and is checked
against (1) the same step computed by loops over the tables, written here: equal bit for bit, the claim
that lets the simulator's trajectories stay the same numbers; (2) scipy's own RK45 / DOP853 step
functions: equal to round-off (scipy sums the stages as a dot product, in another order).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import DOP853, RK45

from underwalk.hybrid import _butcher


def test_the_dp5_tableau_is_scipys():
    t = _butcher.DP5
    assert np.array_equal(t["A"], RK45.A) and np.array_equal(t["B"], RK45.B) and np.array_equal(t["E"], RK45.E)
    assert np.array_equal(t["C"][:6], RK45.C) and t["C"][6] == 1.0
    assert np.array_equal(t["P"], RK45.P)


def _ode(t, x):
    # a nonlinear, time-varying test system (a pendulum with a forcing term): every state and stage differs
    n = x.size // 2
    q, dq = x[:n], x[n:]
    return np.concatenate([dq, -np.sin(q) * (1.0 + 0.3 * np.arange(n)) + 0.5 * np.cos(3.0 * t) - 0.1 * dq])


def _generated(m: int):
    """The written-out trial steps as plain Python functions for a state of size ``m`` (the build's 2 N),
    calling :func:`_ode` as the closed loop."""
    def rhs(ts, xs, pp, same, act, cd, ws, D, h, L, f, acc, tau, out):
        out[:] = _ode(ts, xs)
        return 1.0 + ts          # the health number: finite, varies by stage

    env = {"njit": lambda **kw: (lambda fn: fn), "_REFCOUNTS": False, "COMPILED_ONLY": {}, "N": m // 2, "math": math,
           "rhs": rhs}
    exec(compile(_butcher.trial_steps_source(), "<trial steps>", "exec"), env)   # our own generated code
    return env["_try_dp5"], env["_try_dop853"]


def _sum_from_zero(coefs, ks) -> float:
    a = 0.0
    for c, k in zip(coefs, ks):
        a += c * k
    return a


def _loop_step(tab, x, t, hs, dp5_first_stage=False):
    """The stages and the solution by loops over the table (each sum from 0.0, zeros included).

    ``dp5_first_stage``: DP5's stage 1 is x + (hs a21) k0, the association its code always had.
    """
    A, B, C = tab["A"], tab["B"], tab["C"]
    s_n, m = len(B), x.size
    K = np.zeros((s_n + 1, m))
    K[0] = _ode(t, x)
    for s in range(1, s_n):
        if s == 1 and dp5_first_stage:
            xs = np.array([x[i] + hs * A[1][0] * K[0, i] for i in range(m)])
        else:
            xs = np.array([x[i] + hs * _sum_from_zero(A[s][:s], K[:s, i]) for i in range(m)])
        K[s] = _ode(t + C[s] * hs, xs)
    xn = np.array([x[i] + hs * _sum_from_zero(B, K[:s_n, i]) for i in range(m)])
    K[s_n] = _ode(t + hs, xn)
    return xn, K


@pytest.mark.parametrize("method", ["DP5", "DOP853"])
def test_the_written_out_step_is_the_tables_step_bit_for_bit(method):
    try_dp5, try_dop853 = _generated(8)
    rng = np.random.default_rng(7)
    rtol, atol, m = 1e-9, 1e-9, 8
    for _ in range(20):
        x = rng.normal(size=m)
        t, hs = rng.uniform(0, 1), 10.0 ** rng.uniform(-4, -1)
        K = np.zeros((16, m))
        K[0] = _ode(t, x)
        xs, xn = np.empty(m), np.empty(m)
        if method == "DP5":
            rmin, fin, enorm = try_dp5(t, x, hs, K, xs, xn, rtol, atol, *([None] * 11))
            ref_xn, ref_K = _loop_step(_butcher.DP5, x, t, hs, dp5_first_stage=True)
            sc = atol + np.maximum(np.abs(x), np.abs(ref_xn)) * rtol
            err = [hs * _sum_from_zero(_butcher.DP5["E"], ref_K[:, i]) for i in range(m)]
            ref_enorm = math.sqrt(sum((err[i] / sc[i]) ** 2 for i in range(m)) / m)
        else:
            tab = _butcher.DOP853
            rmin, fin, enorm = try_dop853(t, x, hs, K, xs, xn, rtol, atol, *([None] * 11))
            ref_xn, ref_K = _loop_step(tab, x, t, hs)
            sc = atol + np.maximum(np.abs(x), np.abs(ref_xn)) * rtol
            e5 = sum((_sum_from_zero(tab["E5"], ref_K[:, i]) / sc[i]) ** 2 for i in range(m))
            e3 = sum((_sum_from_zero(tab["E3"], ref_K[:, i]) / sc[i]) ** 2 for i in range(m))
            ref_enorm = hs * e5 / math.sqrt((e5 + 0.01 * e3) * m)
        assert np.array_equal(xn, ref_xn)
        assert np.array_equal(K[:len(ref_K)], ref_K)
        c1 = (_butcher.DP5 if method == "DP5" else _butcher.DOP853)["C"][1]
        assert enorm == ref_enorm and fin and rmin == 1.0 + (t + c1 * hs)     # the stages' least health


@pytest.mark.parametrize("method", ["DP5", "DOP853"])
def test_the_written_out_step_is_scipys_step(method):
    try_dp5, try_dop853 = _generated(6)
    rng = np.random.default_rng(11)
    cls = RK45 if method == "DP5" else DOP853
    for _ in range(10):
        m = 6
        x = rng.normal(size=m)
        t, hs = rng.uniform(0, 1), 10.0 ** rng.uniform(-3, -1)
        K = np.zeros((16, m))
        K[0] = _ode(t, x)
        xs, xn = np.empty(m), np.empty(m)
        fn = try_dp5 if method == "DP5" else try_dop853
        fn(t, x, hs, K, xs, xn, 1e-9, 1e-9, *([None] * 11))
        # one step of scipy's solver from its public interface: the first step hs, tolerances it cannot miss
        ref = cls(_ode, t, x, t + 1.0, first_step=hs, rtol=1e3, atol=1e3)
        ref.step()
        assert ref.t == t + hs
        y_new, f_new = ref.y, ref.f
        # scipy sums a stage as one dot product (another order of the same terms): round-off of the sum,
        # a few ulp of |hs k| on each component
        assert np.allclose(xn, y_new, rtol=0, atol=1e-14 * max(1.0, np.abs(x).max()))
        assert np.allclose(K[cls.n_stages], f_new, rtol=1e-12, atol=1e-12)


def test_a_template_fill_needs_exactly_one_marker_line(tmp_path):
    # templated_module puts generated source in place of one marker line; none, or two, is an error that
    # names the marker (the integrator would otherwise be built without its trial steps, or with two)
    import underwalk as uw
    from underwalk.model.codegen import CodegenError, templated_module

    model = uw.robots.compass_gait()
    for text in ("x = 1\n", "# @@FILL@@\n# @@FILL@@\n"):
        tpl = tmp_path / f"t{len(text)}.py"
        tpl.write_text(text)
        with pytest.raises(CodegenError, match="@@FILL@@"):
            templated_module(model, tpl, "underwalk_t", "N", fill={"# @@FILL@@": "y = 2"})
