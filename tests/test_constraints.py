"""Virtual constraints: exact derivatives, ppoly / packed / compiled forms, thesis presets, checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.polynomial import Polynomial as NpPoly
from scipy.interpolate import CubicSpline, PPoly

import underwalk.constraints as uc
from underwalk import robots
from underwalk.constraints import (
    Bezier,
    Constant,
    ConstraintSet,
    Lagrange,
    Polynomial,
    Spline,
    check,
    fit_polynomial,
    preset,
)
from underwalk.constraints._compiled import eval_packed
from underwalk.errors import ParameterError, ShapeError

Q1_START, Q1_END = -0.1213, 0.3390          # thesis 4.2.2
RNG = np.random.default_rng(20260512)


def _families():
    """One instance of every family (and two fits), with a q1 range to test on."""
    return {
        "polynomial": Polynomial([2.9859, -2.2207, 19.186, -72.828, -228.04, 1837.2, -2733.1], (-0.15, 0.35)),
        "polynomial-desc": Polynomial([1.0, -2.0, 0.5], (-1.0, 1.0), order="descending"),
        "polynomial-scaled": Polynomial([0.1, -0.3, 0.2, 0.05], (0.0, 2.0), center=1.0, scale=1.0),
        "fit": fit_polynomial(np.linspace(-0.2, 0.4, 31), np.sin(3 * np.linspace(-0.2, 0.4, 31)), 5),
        "lagrange": Lagrange([(Q1_START, 0.2), (0.0, 0.3525), (0.15, 0.25), (Q1_END, 0.2)]),
        "lagrange-1pt": Lagrange([(0.1, 0.7)]),
        "bezier": Bezier([0.2, 0.5, -0.1, 0.3, 0.25], -0.1, 0.3),
        "bezier-reversed": Bezier([1.0, 0.0, 2.0], 0.3, -0.1),
        "spline": Spline([(-0.1, 3.6), (0.0, 3.0), (0.1, 2.95), (0.2, 2.8), (0.34, 2.68)]),
        "spline-natural": Spline([(-0.1, 0.0), (0.05, 0.3), (0.1, 0.2), (0.3, -0.1)], bc_type="natural"),
        "spline-clamped": Spline([(-0.1, 0.0), (0.05, 0.3), (0.1, 0.2), (0.3, -0.1)], bc_type="clamped"),
        "constant": Constant(-0.3),
    }


FAMILIES = _families()


def _test_points(f, n=41):
    lo, hi = f.domain
    if not (math.isfinite(lo) and math.isfinite(hi)):
        lo, hi = -0.5, 0.5
    w = hi - lo
    # inside the domain and a little outside (extrapolation), avoiding the exact spline knots
    return np.linspace(lo - 0.1 * w, hi + 0.1 * w, n) + 1e-7


# ---------------------------------------------------------------------------- derivatives


@pytest.mark.parametrize("name", FAMILIES)
def test_derivatives_match_central_differences(name):
    f = FAMILIES[name]
    h = 1e-5
    x = _test_points(f)
    knots = f.to_ppoly()[0][1:-1]     # a spline's third derivative jumps there: keep the stencil off them
    x = x[np.all(np.abs(x[:, None] - knots[None, :]) > 2 * h, axis=1)]
    v, d1, d2 = f.eval3(x)
    np.testing.assert_array_equal(v, f(x))
    np.testing.assert_array_equal(d1, f.d1(x))
    np.testing.assert_array_equal(d2, f.d2(x))
    scale = 1.0 + np.max(np.abs(v))
    # central differences: truncation h^2 |f'''| / 6 plus rounding eps |f| / h; bounds below are ~100x both
    np.testing.assert_allclose(d1, (f(x + h) - f(x - h)) / (2 * h), atol=1e-6 * scale * (1 + np.max(np.abs(d2))))
    np.testing.assert_allclose(d2, (f.d1(x + h) - f.d1(x - h)) / (2 * h), atol=1e-5 * scale * (1 + np.max(np.abs(d2))))


def test_polynomial_derivatives_exact_against_numpy():
    c = RNG.normal(size=7)
    f = Polynomial(c, (-1.0, 1.0))
    p = NpPoly(c)
    x = RNG.uniform(-1.2, 1.2, size=50)
    np.testing.assert_allclose(f(x), p(x), rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(f.d1(x), p.deriv(1)(x), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(f.d2(x), p.deriv(2)(x), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(f.coef, c, rtol=1e-14)
    # descending order and a shifted, scaled variable describe the same polynomial
    g = Polynomial(c[::-1], (-1.0, 1.0), order="descending")
    np.testing.assert_allclose(g(x), f(x), rtol=1e-14, atol=1e-14)
    s = Polynomial([1.0, 2.0, 3.0], (0, 1), center=0.5, scale=0.25)   # 1 + 2 s + 3 s^2, s = 4 q1 - 2
    q = NpPoly([1.0, 2.0, 3.0])(NpPoly([-2.0, 4.0]))
    np.testing.assert_allclose(s(x), q(x), rtol=1e-13)
    np.testing.assert_allclose(s.d2(x), q.deriv(2)(x), rtol=1e-13)
    np.testing.assert_allclose(s.coef, q.coef, rtol=1e-13)


def test_lagrange_is_the_thesis_product_form_with_exact_derivatives():
    pts = np.array([(Q1_START, 0.2), (0.0, 0.3525), (0.15, 0.25), (Q1_END, 0.2)])
    f = Lagrange(pts)
    x = np.linspace(-0.2, 0.4, 25)
    # (4.30) written out: sum_i y_i prod_{j != i} (q1 - x_j) / (x_i - x_j)
    direct = sum(yi * np.prod([(x - xj) / (xi - xj) for j, xj in enumerate(pts[:, 0]) if j != i], axis=0)
                 for i, (xi, yi) in enumerate(pts))
    np.testing.assert_allclose(f(x), direct, rtol=1e-13, atol=1e-14)
    p = NpPoly.fit(pts[:, 0], pts[:, 1], 3)   # the same cubic, independently
    np.testing.assert_allclose(f.d1(x), p.deriv(1)(x), rtol=1e-10, atol=1e-11)
    np.testing.assert_allclose(f.d2(x), p.deriv(2)(x), rtol=1e-10, atol=1e-11)
    assert f.degree == 3 and f.domain == (Q1_START, Q1_END)


def test_bezier_bernstein_sum_and_end_derivatives():
    alpha = np.array([0.2, 0.5, -0.1, 0.3, 0.25])
    a, b = -0.1, 0.3
    f = Bezier(alpha, a, b)
    M = alpha.size - 1
    x = np.linspace(a, b, 17)
    s = (x - a) / (b - a)
    direct = sum(alpha[k] * math.comb(M, k) * s ** k * (1 - s) ** (M - k) for k in range(M + 1))
    np.testing.assert_allclose(f(x), direct, rtol=1e-13, atol=1e-14)
    # classic Bezier end properties
    assert f(a) == pytest.approx(alpha[0], abs=1e-15) and f(b) == pytest.approx(alpha[-1], abs=1e-14)
    assert f.d1(a) == pytest.approx(M * (alpha[1] - alpha[0]) / (b - a), rel=1e-13)
    assert f.d1(b) == pytest.approx(M * (alpha[-1] - alpha[-2]) / (b - a), rel=1e-13)
    assert f.d2(a) == pytest.approx(M * (M - 1) * (alpha[2] - 2 * alpha[1] + alpha[0]) / (b - a) ** 2, rel=1e-12)
    # exact derivatives against the monomial form
    p = NpPoly(f.coef)
    np.testing.assert_allclose(f.d2(x), p.deriv(2)(x), rtol=1e-10, atol=1e-10)
    r = Bezier([1.0, 0.0, 2.0], 0.3, -0.1)    # decreasing phase
    assert r.domain == (-0.1, 0.3) and r(0.3) == 1.0 and r(-0.1) == pytest.approx(2.0)


def test_spline_boundary_conditions_and_exact_derivatives():
    pts = [(-0.1, 0.0), (0.05, 0.3), (0.1, 0.2), (0.3, -0.1)]
    nat, cl = Spline(pts, bc_type="natural"), Spline(pts, bc_type="clamped")
    assert abs(nat.d2(-0.1)) < 1e-12 and abs(nat.d2(0.3)) < 1e-12
    assert abs(cl.d1(-0.1)) < 1e-12 and abs(cl.d1(0.3)) < 1e-12
    given = Spline(pts, bc_type=((1, -2.0), (1, 1.5)))
    assert given.d1(-0.1) == pytest.approx(-2.0) and given.d1(0.3) == pytest.approx(1.5)
    cs = CubicSpline(*np.array(pts).T)
    x = np.linspace(-0.1, 0.3, 11)
    np.testing.assert_allclose(Spline(pts).d2(x), cs(x, 2), rtol=1e-14)


def test_scalar_in_scalar_out_and_shapes_preserved():
    f = FAMILIES["lagrange"]
    assert isinstance(f(0.1), np.floating) and np.ndim(f.d2(0.1)) == 0
    X = np.linspace(-0.1, 0.3, 12).reshape(3, 4)
    for fam in FAMILIES.values():
        for out in fam.eval3(X):
            assert out.shape == (3, 4)


# ---------------------------------------------------------------------------- ppoly, packed, compiled


def _ppoly_eval(breaks, coefs, x, nu):
    """The to_ppoly contract written out directly."""
    i = np.clip(np.searchsorted(breaks, x, side="right") - 1, 0, breaks.size - 2)
    t = x - breaks[i]
    out = np.zeros_like(x)
    for j in range(nu, coefs.shape[1]):
        out += coefs[i, j] * math.perm(j, nu) * t ** (j - nu)
    return out


@pytest.mark.parametrize("name", FAMILIES)
def test_ppoly_form_agrees_with_direct_evaluation(name):
    f = FAMILIES[name]
    breaks, coefs = f.to_ppoly()
    assert breaks.ndim == 1 and coefs.shape[0] == breaks.size - 1 and np.all(np.diff(breaks) > 0)
    x = _test_points(f, 61)
    pp = PPoly(coefs[:, ::-1].T.copy(), breaks, extrapolate=True)   # scipy: descending powers
    for nu, ref in enumerate(f.eval3(x)):
        scale = 1.0 + np.max(np.abs(ref))
        np.testing.assert_allclose(_ppoly_eval(breaks, coefs, x, nu), ref, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(pp(x, nu), ref, rtol=0, atol=1e-12 * scale)


def _mixed_set():
    return ConstraintSet({
        1: FAMILIES["spline"], 2: FAMILIES["bezier"], 3: Constant(0.1), 4: FAMILIES["lagrange"],
    }, name="mixed")


@pytest.mark.parametrize("cset", [preset(n) for n in uc.PRESETS] + [_mixed_set()], ids=lambda c: c.name)
def test_packed_compiled_evaluation_agrees(cset):
    pk = cset.packed()
    k = cset.k
    assert pk.breaks.shape[0] == k and pk.nbreaks.dtype == np.int64 and pk.nbreaks.shape == (k,)
    assert pk.coefs.shape[:2] == (k, pk.breaks.shape[1] - 1)
    phi, dphi, ddphi = np.empty(k), np.empty(k), np.empty(k)
    lo, hi = cset.domain
    qs = np.concatenate([np.linspace(lo - 0.05, hi + 0.05, 57), pk.breaks.ravel()])   # breaks exactly, too
    for q1 in qs:
        eval_packed(pk.breaks, pk.nbreaks, pk.coefs, float(q1), phi, dphi, ddphi)
        ref = cset.evaluate(q1)
        for got, want in zip((phi, dphi, ddphi), ref):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * (1 + np.max(np.abs(want))))


# ---------------------------------------------------------------------------- regression fit


def test_fit_recovers_a_known_polynomial_exactly():
    c = np.array([0.3, -1.2, 4.0, 2.5, -7.0])
    x = np.linspace(-0.15, 0.35, 40)
    f = fit_polynomial(x, NpPoly(c)(x), 4)
    np.testing.assert_allclose(f.coef, c, rtol=1e-9, atol=1e-10)
    assert f.domain == (-0.15, 0.35)
    # regenerate the printed (4.24) from samples of it: the degree-6 fit gives it back
    phi2 = preset("regression")[1]
    x = np.linspace(-0.15, 0.35, 200)
    g = fit_polynomial(x, phi2(x), 6, domain=(-0.15, 0.35))
    np.testing.assert_allclose(g.coef, phi2.coef, rtol=1e-8, atol=1e-9)
    # a lower degree is a true least-squares fit: the residual is orthogonal to the basis
    h = fit_polynomial(x, phi2(x), 3)
    r = h(x) - phi2(x)
    V = np.vander((x - 0.1) / 0.25, 4)
    assert np.max(np.abs(V.T @ r)) < 1e-10 * np.sum(np.abs(phi2(x)))


# ---------------------------------------------------------------------------- presets


PRINTED_POINTS = {
    "acrobot": {1: [(-0.2, 3.5), (0.2, 2.7)], 2: [(-0.2, 0.0), (0.0, 0.0), (0.2, 0.0)],
                3: [(-0.2, 0.0), (0.2, 0.0)]},
    "lagrange": {1: [(-0.1213, 3.6025), (0.3390, 2.6787)],
                 2: [(-0.1213, -0.2), (0.0, -0.0475), (0.3390, -0.2)],
                 3: [(-0.1213, 0.2), (0.0, 0.3525), (0.15, 0.25), (0.3390, 0.2)]},
    "lagrange4": {1: [(-0.1213, 3.6025), (0.0, 3.0), (0.2, 2.8), (0.3390, 2.6787)],
                  2: [(-0.1213, -0.2), (0.0, -0.0475), (0.15, -0.15), (0.3390, -0.2)],
                  3: [(-0.1213, 0.2), (0.0, 0.3525), (0.15, 0.25), (0.3390, 0.2)]},
}


@pytest.mark.parametrize("name", PRINTED_POINTS)
def test_presets_pass_through_their_printed_points(name):
    cs = preset(name)
    assert cs.indices == (1, 2, 3) and cs.phase_index == 0 and cs.n == 4
    for idx, pts in PRINTED_POINTS[name].items():
        for q1, val in pts:
            assert cs[idx](q1) == pytest.approx(val, abs=1e-13), (name, idx, q1)


def test_acrobot_preset_is_4_11():
    cs = preset("acrobot")
    x = np.linspace(-0.2, 0.2, 9)
    np.testing.assert_allclose(cs[1](x), 3.5 * (x - 0.2) / -0.4 + 2.7 * (x + 0.2) / 0.4, rtol=1e-14)
    np.testing.assert_allclose(cs[1].d1(x), -2.0, rtol=1e-13)
    assert cs.domain == (-0.2, 0.2)
    two = preset("acrobot-2link")
    assert (two.n, two.indices) == (2, (1,))
    np.testing.assert_allclose(two.posture(x)[1], cs[1](x))


def test_regression_preset_matches_initial_state_4_27():
    cs = preset("regression")
    assert cs.domain == (-0.15, 0.35)
    phi, dphi, _ = cs.evaluate(-0.1213)
    # (4.27) prints 4 decimals; the printed polynomials reproduce them to a few 1e-5
    np.testing.assert_allclose(phi, [3.5612, -0.1812, 0.2188], atol=5e-5)
    # and the (4.27) velocities lie on the constraint surface for one dq1 (~1.31 rad/s)
    ratio = np.array([-7.9128, 4.8934, 4.8934]) / dphi
    assert np.ptp(ratio) < 2e-3 and ratio[0] == pytest.approx(1.31, abs=5e-3)
    # the swing knee is the stance knee plus 0.4 rad (4.26) = (4.25) + 0.40000
    x = np.linspace(-0.15, 0.35, 11)
    np.testing.assert_allclose(cs[3](x) - cs[2](x), 0.400001, atol=1e-12)


def test_constraint_set_posture_state_error():
    cs = preset("lagrange4")
    q1 = np.linspace(Q1_START, Q1_END, 7)
    Q = cs.posture(q1)
    assert Q.shape == (4, 7) and cs.posture(0.1).shape == (4,)
    np.testing.assert_array_equal(Q[0], q1)
    np.testing.assert_allclose(cs.posture(Q1_START), [-0.1213, 3.6025, -0.2, 0.2], atol=1e-13)
    phi, dphi, ddphi = cs.evaluate(q1)
    assert phi.shape == dphi.shape == ddphi.shape == (3, 7)
    X = cs.state(q1, 1.5)
    assert X.shape == (8, 7)
    e, de = cs.error(X[:4], X[4:])
    assert np.max(np.abs(e)) == 0.0 and np.max(np.abs(de)) < 1e-15
    np.testing.assert_allclose(X[5:], dphi * 1.5)
    q = cs.posture(0.1) + np.array([0, 0.01, -0.02, 0.03])
    np.testing.assert_allclose(cs.error(q), [0.01, -0.02, 0.03], atol=1e-15)
    assert list(cs) == [1, 2, 3] and len(cs) == 3 and "4.31" in cs.description and "4.31" in cs.describe()


def test_constraint_set_domain_is_the_intersection():
    cs = ConstraintSet({1: Lagrange([(-0.2, 1.0), (0.3, 2.0)]), 2: Polynomial([0.0], (0.0, 0.5)),
                        3: Constant(0.0)})
    assert cs.domain == (0.0, 0.3)
    with pytest.raises(ParameterError, match="do not overlap"):
        ConstraintSet({1: Polynomial([0.0], (0.0, 0.1)), 2: Polynomial([0.0], (0.2, 0.3)), 3: Constant(0.0)})


# ---------------------------------------------------------------------------- checks


@pytest.fixture(scope="module")
def ctu():
    return robots.four_link_ctu()


def test_check_lagrange_foot_goes_below_ground_mid_step(ctu):
    """Notes section 5 / thesis figure 4.19: the simple Lagrange set puts the swing foot
    under the ground in mid-step (feet overlapping), found here without simulating."""
    r = check(ctu, preset("lagrange"), Q1_START, Q1_END)
    assert r.in_domain and not r.ok
    assert len(r.scuffs) == 1
    s = r.scuffs[0]
    # enters the ground while the feet overlap (x about 2 cm), stays below to the end, ~1 cm deep
    assert 0.17 < s.q1_enter < 0.19 and abs(s.x_enter) < 0.03 and s.q1_exit == Q1_END
    assert 0.009 < s.depth < 0.012
    assert abs(ctu.foot_position(preset("lagrange").posture(s.q1_enter))[1]) < 1e-10   # brentq-refined
    assert r.min_clearance < -0.003 and r.min_clearance_x == pytest.approx(0.05, abs=1e-9)
    assert not r.decoupling_sign_changes and r.min_abs_decoupling > 0.1
    assert "below the ground" in r.summary()


def test_check_lagrange4_clears_the_ground(ctu):
    r = check(ctu, preset("lagrange4"), Q1_START, Q1_END)
    assert r.ok, r.summary()
    assert r.min_clearance > 0.002 and r.max_height > 0.011
    # the end posture is ~2.6 mm below the ground: the strike, not a scuff (notes section 1)
    assert len(r.below_ground) == 1 and not r.below_ground[0].before_strike
    assert r.below_ground[0].x_enter > 0.2
    assert r.min_abs_decoupling == pytest.approx(0.1746, abs=1e-3)


def test_check_regression_and_acrobot(ctu):
    r = check(ctu, preset("regression"), Q1_START, Q1_END)
    assert r.ok and r.min_clearance > 0.003
    # acrobot-like test (notes section 5): the knee-less swing leg skims the ground within 5 mm
    a = check(ctu, preset("acrobot"), -0.2, 0.2)
    assert np.max(np.abs(a.foot[1])) < 5e-3
    assert a.scuffs and a.scuffs[0].q1_enter == -0.2 and a.scuffs[0].depth < 5e-3
    # Phi2' = -2 exactly: d11 - 2 d12 is constant for a locked-knee walker (its cos q2 terms cancel)
    assert np.ptp(a.decoupling) < 1e-12
    # out of domain is reported
    assert not check(ctu, preset("lagrange4"), -0.15, Q1_END, samples=21).in_domain


def test_check_finds_decoupling_sign_change(ctu):
    # a steep rising hip, Phi2' = +12: with locked knees d11 + 12 d12 > 0 at q2 = 2.54, < 0 at q2 = 3.26
    # (d12 < 0 and -d11/d12 falls from ~17 to ~9 over that range), one root in between
    cs = ConstraintSet({1: Lagrange([(-0.03, 2.54), (0.03, 3.26)]), 2: Constant(0.0), 3: Constant(0.0)},
                       name="steep")
    r = check(ctu, cs, -0.03, 0.03, samples=61)
    assert len(r.decoupling_sign_changes) == 1
    root = r.decoupling_sign_changes[0]
    assert -0.03 < root < 0.03
    D = ctu.mass_matrix(cs.posture(root))
    assert abs(D[0, 0] + D[0, 1:] @ cs.evaluate(root)[1]) < 1e-10
    assert r.min_abs_decoupling < 1e-10 and any("singular" in p for p in r.problems)


# ---------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("make, exc, match", [
    (lambda: Lagrange([(0.0, 1.0), (float("nan"), 2.0)]), ParameterError, r"points\[1\] = \(nan, 2.0\)"),
    (lambda: Lagrange([(0.0, 1.0), (0.2, 2.0), (0.1, 0.0)]), ParameterError, r"q1 = 0.1 after .*unsorted node"),
    (lambda: Lagrange([(0.0, 1.0), (0.0, 2.0)]), ParameterError, r"q1 = 0.0 after .*duplicate node"),
    (lambda: Lagrange([1.0, 2.0, 3.0]), ShapeError, r"shape \(m, 2\).*got shape \(3,\)"),
    (lambda: Spline([(0.0, 1.0)]), ShapeError, r"at least 2 points, got 1"),
    (lambda: Spline([(0.0, 1.0), (1.0, 2.0)], bc_type="bogus"), ParameterError, r"bc_type = 'bogus'"),
    (lambda: Polynomial([[1.0, 2.0]], (0, 1)), ShapeError, r"shape \(d\+1,\).*\(1, 2\)"),
    (lambda: Polynomial([1.0, np.inf], (0, 1)), ParameterError, r"coefs\[1\] = inf"),
    (lambda: Polynomial([1.0], (1.0, 0.0)), ParameterError, r"domain = \(1.0, 0.0\): needs q1_lo < q1_hi"),
    (lambda: Polynomial([1.0], (0, 1), order="up"), ParameterError, r"order = 'up'"),
    (lambda: fit_polynomial([0.0, 0.1, 0.2], [1.0, 2.0, 3.0], 3), ParameterError,
     r"degree = 3 is too high for 3 distinct q1 samples"),
    (lambda: fit_polynomial([0.0, 0.1, 0.1, 0.1], [1, 2, 3, 4], 2), ParameterError, r"for 2 distinct"),
    (lambda: fit_polynomial([0.0, 0.1], [1.0], 1), ShapeError, r"shape \(2,\) but values has shape \(1,\)"),
    (lambda: fit_polynomial([0.0, 0.1], [1.0, 2.0], -1), ParameterError, r"degree = -1"),
    (lambda: Bezier([0.0, 1.0], 0.2, 0.2), ParameterError, r"q1_start = q1_end = 0.2"),
    (lambda: preset("zigzag"), ParameterError, r"unknown constraint preset 'zigzag': choose one of acrobot"),
    (lambda: ConstraintSet({1: Constant(0.0), 3: Constant(0.0)}), ParameterError, r"cover the robot coordinates"),
    (lambda: ConstraintSet({0: Constant(0.0)}), ParameterError, r"index 0 is the phase variable"),
    (lambda: ConstraintSet({1: 3.0}), ParameterError, r"3.0 is not a ConstraintFunction"),
    (lambda: FAMILIES["lagrange"](np.array([0.0, np.nan])), ShapeError, r"q1\[1\] = nan: must be finite"),
    (lambda: preset("lagrange").error(np.zeros(3)), ShapeError, r"shape \(4,\) or \(4, N\), got shape \(3,\)"),
])
def test_bad_input_names_the_value(make, exc, match):
    with pytest.raises(exc, match=match):
        make()


def test_check_rejects_mismatched_model_and_bad_range(ctu):
    with pytest.raises(ShapeError, match="has 4 coordinates but constraint set 'acrobot-2link' has 2"):
        check(ctu, preset("acrobot-2link"), -0.2, 0.2)
    with pytest.raises(ParameterError, match="needs q1_start < q1_end"):
        check(ctu, preset("lagrange"), 0.3, 0.1)


def test_preset_names_and_public_api():
    assert set(uc.PRESETS) == {"acrobot", "acrobot-2link", "regression", "lagrange", "lagrange4"}
    assert preset(" LAGRANGE4 ").name == "lagrange4"
    assert preset("ACROBOT_2LINK").name == "acrobot-2link"
    assert len(uc.__all__) <= 15 and all(hasattr(uc, n) for n in uc.__all__)
    for fam in FAMILIES.values():
        assert "domain q1 in" in fam.describe()
