"""The controller exported as C99 (underwalk.export) against Python (issue 10).

The exported ``uw_control`` is compiled with the system C compiler, loaded with
ctypes and compared over >= 10,000 random states near the constraint manifold
with (a) a NumPy implementation of the control law written here from
``model.mass_matrix`` / ``model.bias`` / ``ConstraintSet.evaluate`` and (b) the
simulator's compiled controller (``torques_along``). A law that needs no
reference: the C torques put into the forward dynamics give the designed error
dynamics ``e'' + k2 e' + k1 e = 0``.

Tolerance 1e-12, relative to the size of the terms of ``tau_a = (D ddq + h)_a``
(see ``rel_err``): both sides evaluate the same formulas in double precision and
differ only in the order of operations (CSE of D and h, the angle-addition
rewrite, Horner against each constraint's own evaluation): ~1e-15 relative in D
and h, amplified by the conditioning of ``ddtheta = -num / den``
(``D_uu / |den|``). Measured over 10,000 states (against NumPy / against the
compiled controller): thesis-lagrange4 1.4e-14 / 1.5e-15, thesis-acrobot
3.5e-15 / 1.1e-15, a 2-link Acrobot 2.2e-14 / 3e-16, all with
``D_uu / |den| <= 2.3``. The thesis's hip constraint on Spong's Acrobot passes
close to singular (q2 near pi, ``D_uu / |den|`` 220-330): 7.2e-13, i.e.
3e-15 per unit of ``D_uu / |den|``; there the bound is
``1e-12 max(1, D_uu / |den| / 100)``.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess

import numpy as np
import pytest

from underwalk.constraints import ConstraintSet, Polynomial, preset
from underwalk.errors import ParameterError, ShapeError
from underwalk.export import RETURN_CODES, export_c
from underwalk.scenario import load_scenario
from underwalk.sim.simulate import Gains, Simulator

CC = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on PATH: the exported C"
                                                 " cannot be compiled here")
CODES = {name: value for name, value, _ in RETURN_CODES}
STRICT = ["-std=c99", "-pedantic", "-Wall", "-Wextra"]
N_STATES = 10_000
# see the module docstring
REL_TOL = 1e-12


# --------------------------------------------------------------------------- helpers


def compile_shared(out_dir, flags=("-O2",)):
    lib = out_dir / "libunderwalk_controller.so"
    proc = subprocess.run([CC, *STRICT, *flags, "-fPIC", "-shared", "-o", str(lib),
                           str(out_dir / "underwalk_controller.c"), "-lm"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return lib, proc.stderr


class CController:
    """ctypes wrapper of one exported uw_control."""

    def __init__(self, exp):
        self.exp = exp
        lib_path, self.warnings = compile_shared(exp.out_dir)
        self.lib = ctypes.CDLL(str(lib_path))
        dp = ctypes.POINTER(ctypes.c_double)
        self.lib.uw_control.argtypes = [dp, dp, dp]
        self.lib.uw_control.restype = ctypes.c_int

    def __call__(self, q, dq):
        q = np.ascontiguousarray(q, dtype=np.float64)
        dq = np.ascontiguousarray(dq, dtype=np.float64)
        tau = np.full(self.exp.n_tau, np.nan)
        dp = ctypes.POINTER(ctypes.c_double)
        rc = self.lib.uw_control(q.ctypes.data_as(dp), dq.ctypes.data_as(dp), tau.ctypes.data_as(dp))
        return rc, tau

    def many(self, X):
        n = self.exp.n_q
        rcs = np.empty(len(X), dtype=int)
        U = np.empty((len(X), self.exp.n_tau))
        for i, x in enumerate(X):
            rcs[i], U[i] = self(x[:n], x[n:])
        return rcs, U


def reference(model, cs, gains, q, dq, c=None, margin=0.05, tol=1e-6, max_torque=None):
    """The control law in NumPy, written from the formulas (thesis 4.3-4.9, general phase c.q).

    Returns (code, tau, den / D_uu, scale): ``scale = max_a (|h_a| + sum_j |D_aj ddq_j|)``, the size
    of the terms summed into ``tau_a = (D ddq + h)_a`` (0 on an error code).
    """
    n, k = model.n, cs.k
    u = cs.phase_index
    a_idx = list(cs.indices)
    c = np.eye(n)[u] if c is None else np.asarray(c, dtype=float)
    g = gains.resized(k)
    k1, k2 = np.array(g.k1), np.array(g.k2)
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
        return CODES["UW_ERR_NONFINITE"], np.zeros(k), math.nan, 0.0
    theta, dtheta = float(c @ q), float(c @ dq)
    lo, hi = cs.domain
    if theta < lo - margin or theta > hi + margin:
        return CODES["UW_ERR_OUT_OF_RANGE"], np.zeros(k), math.nan, 0.0
    D = model.mass_matrix(q)
    h = model.bias(q, dq)
    phi, dphi, ddphi = cs.evaluate(theta)
    e = q[a_idx] - phi
    de = dq[a_idx] - dphi * dtheta
    w = ddphi * dtheta ** 2 - k1 * e - k2 * de
    ca = c[a_idx]
    den = D[u, u] * (1 - ca @ dphi) / c[u] + D[u, a_idx] @ dphi
    num = h[u] + D[u, a_idx] @ w - D[u, u] * (ca @ w) / c[u]
    if abs(den) < tol * D[u, u]:
        return CODES["UW_ERR_SINGULAR"], np.zeros(k), den / D[u, u], 0.0
    ddtheta = -num / den
    ddq = np.empty(n)
    ddq[a_idx] = w + dphi * ddtheta
    ddq[u] = (ddtheta - ca @ ddq[a_idx]) / c[u]
    tau = (D @ ddq + h)[a_idx]
    scale = float(np.max(np.abs(h[a_idx]) + np.abs(D[a_idx]) @ np.abs(ddq)))
    if max_torque is not None:
        lim = np.broadcast_to(np.asarray(max_torque, dtype=float), (k,))
        if np.any(np.abs(tau) > lim):
            return CODES["UW_SATURATED"], np.clip(tau, -lim, lim), den / D[u, u], scale
    return CODES["UW_OK"], tau, den / D[u, u], scale


def near_manifold(cs, n, npts, seed, c=None, dtheta=(0.5, 3.0), spread=0.05, vspread=0.5):
    """Random states (npts, 2n): theta uniform on the domain, errors of ~spread rad and ~vspread rad/s."""
    rng = np.random.default_rng(seed)
    u = cs.phase_index
    c = np.eye(n)[u] if c is None else np.asarray(c, dtype=float)
    lo, hi = cs.domain
    th = rng.uniform(lo, hi, npts)
    dth = rng.uniform(*dtheta, npts) * rng.choice([-1.0, 1.0], npts)
    X = np.empty((npts, 2 * n))
    phi, dphi, _ = cs.evaluate(th)
    for a, j in enumerate(cs.indices):
        X[:, j] = phi[a] + rng.normal(0.0, spread, npts)
        X[:, n + j] = dphi[a] * dth + rng.normal(0.0, vspread, npts)
    others = [j for j in range(n) if j != u]
    X[:, u] = (th - X[:, others] @ c[others]) / c[u]
    X[:, n + u] = (dth - X[:, [n + j for j in others]] @ c[others]) / c[u]
    return X


def compiled_torques(model, cs, gains, X, c=None):
    """The package's own compiled controller at the states X (npts, 2n), (npts, k), or None.

    ``underwalk.control.VirtualConstraintController`` (any phase) where it exists, else the
    step simulator's kernel ``torques_along`` (phase q1 only).
    """
    n = model.n
    try:
        from underwalk.control import VirtualConstraintController
    except ImportError:
        VirtualConstraintController = None
    if VirtualConstraintController is not None:
        ctl = VirtualConstraintController(model, cs, gains, phase=None if c is None else np.asarray(c))
        return np.array([ctl(0.0, x[:n], x[n:]) for x in X])
    s = Simulator(model, cs, gains)
    if c is not None or not hasattr(s, "sim"):
        return None
    U, _, _, _ = s.sim.torques_along(np.ascontiguousarray(X), len(X), model.p, s.idx, s.k1, s.k2, s.br, s.nbr, s.cf)
    return U.T


def rel_err(a, b, scale):
    """Relative error per state: max_a |a - b| over the size of the terms of tau (see reference()).

    This is the usual measure for a computed sum: a component-wise relative error is ill-posed
    where a torque crosses zero by cancellation (a 2-link torque of 0.008 N m from terms of 0.5).
    """
    return np.max(np.abs(a - b), axis=1) / scale


# --------------------------------------------------------------------------- fixtures


def _acrobot_toml(tmp_path_factory):
    """A 2-link (Spong) Acrobot scenario file with a curved elbow constraint, D_uu / |den| <= ~3.

    (The thesis's hip constraint, preset acrobot-2link, keeps q2 near pi where Spong's Acrobot
    has d11 + d12 Phi' ~ 0.003: close to singular on the whole domain, D_uu / |den| ~ 220-330.)
    """
    p = tmp_path_factory.mktemp("scenario") / "acrobot-2link.toml"
    p.write_text('[scenario]\nname = "acrobot-2link"\nrobot = "acrobot"\ncoordinates = "chain"\n'
                 '[constraints.q2]\nkind = "lagrange"\npoints = [[-0.4, 0.5], [0.0, 0.1], [0.4, -0.2]]\n'
                 '[initial]\nq = [-0.4, 0.5]\ndq = [1.0, -1.0]\n[control]\ngain = 150.0\n')
    return str(p)


def _acrobot_thesis_hip_toml(tmp_path_factory):
    p = tmp_path_factory.mktemp("scenario") / "acrobot-2link-hip.toml"
    p.write_text('[scenario]\nname = "acrobot-2link-hip"\nrobot = "acrobot"\ncoordinates = "chain"\n'
                 '[constraints]\npreset = "acrobot-2link"\n[initial]\nq = [-0.2, 3.5]\ndq = [1.0, -2.0]\n'
                 '[control]\ngain = 150.0\n')
    return str(p)


def _scenario_gains(sc, k):
    ctl = sc.data.get("control", {})
    return Gains.thesis(ctl.get("gain", 100.0), k)


SCENARIOS = ["thesis-lagrange4", "thesis-acrobot", "acrobot-2link", "acrobot-2link-hip"]
FILES = {"acrobot-2link": _acrobot_toml, "acrobot-2link-hip": _acrobot_thesis_hip_toml}


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    if CC is None:
        pytest.skip("no C compiler (cc, gcc or clang) on PATH: the exported C cannot be compiled here")
    out = {}
    for name in SCENARIOS:
        sc = load_scenario(FILES[name](tmp_path_factory) if name in FILES else name)
        model, cs = sc.robot(), sc.constraints()
        gains = _scenario_gains(sc, cs.k)
        exp = export_c(model, cs, gains, tmp_path_factory.mktemp(name), title=name)
        out[name] = (model, cs, gains, CController(exp))
    return out


# --------------------------------------------------------------------------- agreement


@needs_cc
@pytest.mark.parametrize("name", SCENARIOS)
def test_c_matches_numpy_reference_and_kernel(exported, name):
    model, cs, gains, ctl = exported[name]
    n = model.n
    X = near_manifold(cs, n, N_STATES, seed=10)
    rcs, U = ctl.many(X)
    ref = [reference(model, cs, gains, x[:n], x[n:]) for x in X]
    ref_rc = np.array([r[0] for r in ref])
    ref_U = np.array([r[1] for r in ref])
    np.testing.assert_array_equal(rcs, ref_rc)
    ok = rcs == 0
    assert ok.sum() >= 0.99 * N_STATES       # the samples are regular states, not singular ones
    cond = 1.0 / np.abs(np.array([r[2] for r in ref]))[ok]     # D_uu / |den|
    scale = np.array([r[3] for r in ref])[ok]
    err = rel_err(U[ok], ref_U[ok], scale)
    Uk = compiled_torques(model, cs, gains, X)      # the package's compiled controller
    assert Uk is not None
    err_k = rel_err(U[ok], Uk[ok], scale)
    # the bound of the module docstring where ddtheta = -num/den is well conditioned ...
    well = cond <= 100.0
    assert np.all(err[well] <= REL_TOL) and np.all(err_k[well] <= REL_TOL)
    # ... and beyond it the same bound grows with D_uu / |den| (measured: 5e-15 D_uu / |den|)
    bound = REL_TOL * np.maximum(1.0, cond / 100.0)
    assert np.all(err <= bound) and np.all(err_k <= bound)
    if name != "acrobot-2link-hip":
        assert np.all(well)                  # far from singular: 1e-12 on every state
    else:
        assert np.all(cond > 100.0)          # close to singular everywhere: the conditioning branch


@needs_cc
@pytest.mark.parametrize("name", ["thesis-lagrange4", "acrobot-2link"])
def test_c_torques_give_the_designed_error_dynamics(exported, name):
    """Law: with tau from C, ddq = D^-1 (B tau - h) satisfies e'' = -k1 e - k2 e' (thesis 4.3)."""
    model, cs, gains, ctl = exported[name]
    n = model.n
    X = near_manifold(cs, n, 200, seed=11)
    g = gains.resized(cs.k)
    for x in X:
        q, dq = x[:n], x[n:]
        rc, tau = ctl(q, dq)
        assert rc == 0
        ddq = model.forward_dynamics(q, dq, tau)
        phi, dphi, ddphi = cs.evaluate(q[0])
        e = q[list(cs.indices)] - phi
        de = dq[list(cs.indices)] - dphi * dq[0]
        edd = ddq[list(cs.indices)] - ddphi * dq[0] ** 2 - dphi * ddq[0]
        scale = np.abs(np.array(g.k1) * e).max() + np.abs(np.array(g.k2) * de).max() + np.abs(ddq).max()
        # one Cholesky solve of a D with condition number ~1e3: 1e-12 of the acceleration scale
        np.testing.assert_allclose(edd, -np.array(g.k1) * e - np.array(g.k2) * de, rtol=0, atol=1e-12 * scale)


@needs_cc
def test_general_phase_matches_reference_and_law(tmp_path):
    """theta = c.q with c = (1, 0.3, 0, -0.2): the C law against NumPy, and its error dynamics."""
    sc = load_scenario("thesis-lagrange4")
    model, cs = sc.robot(), sc.constraints()
    gains = Gains((100.0, 80.0, 60.0), (20.0, 18.0, 16.0))
    c = np.array([1.0, 0.3, 0.0, -0.2])
    exp = export_c(model, cs, gains, tmp_path, phase=c)
    assert exp.phase == tuple(c)
    ctl = CController(exp)
    n = model.n
    X = near_manifold(cs, n, N_STATES, seed=12, c=c)
    rcs, U = ctl.many(X)
    ref = [reference(model, cs, gains, x[:n], x[n:], c=c) for x in X]
    np.testing.assert_array_equal(rcs, [r[0] for r in ref])
    ok = rcs == 0
    assert ok.sum() >= 0.99 * N_STATES
    scale = np.array([r[3] for r in ref])[ok]
    assert np.max(rel_err(U[ok], np.array([r[1] for r in ref])[ok], scale)) <= REL_TOL
    Uk = compiled_torques(model, cs, gains, X, c=c)
    if Uk is not None:               # underwalk.control present: the package's general-phase controller
        assert np.max(rel_err(U[ok], Uk[ok], scale)) <= REL_TOL
    k1, k2 = np.array(gains.k1), np.array(gains.k2)
    a = list(cs.indices)
    for x, tau in zip(X[:200], U[:200]):
        q, dq = x[:n], x[n:]
        ddq = model.forward_dynamics(q, dq, tau)
        phi, dphi, ddphi = cs.evaluate(c @ q)
        e, de = q[a] - phi, dq[a] - dphi * (c @ dq)
        edd = ddq[a] - ddphi * (c @ dq) ** 2 - dphi * (c @ ddq)
        scale = np.abs(k1 * e).max() + np.abs(k2 * de).max() + np.abs(ddq).max()
        np.testing.assert_allclose(edd, -k1 * e - k2 * de, rtol=0, atol=1e-12 * scale)  # as above


# --------------------------------------------------------------------------- return codes


@needs_cc
def test_nonfinite_input(exported):
    model, cs, gains, ctl = exported["thesis-lagrange4"]
    q, dq = cs.posture(0.1), np.array([1.5, -3.0, 1.0, 1.0])
    for i in range(model.n):
        for bad in (math.nan, math.inf, -math.inf):
            qq, dd = q.copy(), dq.copy()
            qq[i] = bad
            rc, tau = ctl(qq, dq)
            assert rc == CODES["UW_ERR_NONFINITE"] and np.all(tau == 0.0)
            dd[i] = bad
            rc, tau = ctl(q, dd)
            assert rc == CODES["UW_ERR_NONFINITE"] and np.all(tau == 0.0)


@needs_cc
@pytest.mark.parametrize("name", ["thesis-lagrange4", "thesis-acrobot"])
def test_phase_out_of_range(exported, name):
    model, cs, gains, ctl = exported[name]
    lo, hi = cs.domain
    tlo, thi = ctl.exp.theta_range
    assert (tlo, thi) == (lo - 0.05, hi + 0.05)
    dq = np.zeros(model.n)
    dq[0] = 1.0
    for th, inside in ((thi, True), (tlo, True), (np.nextafter(thi, np.inf), False),
                       (np.nextafter(tlo, -np.inf), False), (hi + 1.0, False), (lo - 1.0, False)):
        q = cs.posture(float(np.clip(th, lo, hi)))
        q[0] = th
        rc, tau = ctl(q, dq)
        ref_rc, ref_tau, _, _ = reference(model, cs, gains, q, dq)
        assert rc == ref_rc
        if inside:
            assert rc == CODES["UW_OK"] and np.max(np.abs(tau - ref_tau)) <= REL_TOL * np.max(np.abs(ref_tau))
        else:
            assert rc == CODES["UW_ERR_OUT_OF_RANGE"] and np.all(tau == 0.0)


@needs_cc
def test_singular_controller(tmp_path):
    """A 2-link Acrobot whose constraint slope makes den = d11 + d12 Phi' vanish at q = (0, q2*)."""
    from underwalk.robots import acrobot

    model = acrobot()
    q2s = 0.5
    D = model.mass_matrix([0.0, q2s])
    slope = -D[0, 0] / D[0, 1]               # den = d11 + d12 * slope = 0 at q2 = q2*
    cs = ConstraintSet({1: Polynomial([q2s, slope], (-0.3, 0.3))}, name="singular-at-0")
    gains = Gains.thesis(50.0, 1)
    exp = export_c(model, cs, gains, tmp_path)
    ctl = CController(exp)
    dq = np.array([1.0, slope])
    rc, tau = ctl(np.array([0.0, q2s]), dq)
    assert rc == CODES["UW_ERR_SINGULAR"] and np.all(tau == 0.0)
    ref_rc, _, den_rel, _ = reference(model, cs, gains, np.array([0.0, q2s]), dq)
    assert ref_rc == CODES["UW_ERR_SINGULAR"] and abs(den_rel) < 1e-12
    # away from q2*, den grows linearly: regular again beyond |q1| ~ tol / |d(den)/dq1|
    rc_far, tau_far = ctl(np.array([0.2, q2s + 0.2 * slope]), dq)
    ref_far = reference(model, cs, gains, np.array([0.2, q2s + 0.2 * slope]), dq)
    assert rc_far == ref_far[0] == CODES["UW_OK"]
    np.testing.assert_allclose(tau_far, ref_far[1], rtol=1e-9)  # |den| / d11 ~ 1e-1 here: conditioning 10


@needs_cc
def test_overflow_is_reported(exported):
    model, cs, gains, ctl = exported["thesis-lagrange4"]
    rc, tau = ctl(cs.posture(0.1), np.array([1e200, 0.0, 0.0, 0.0]))
    assert rc == CODES["UW_ERR_OVERFLOW"] and np.all(tau == 0.0)


@needs_cc
def test_saturation(tmp_path, exported):
    model, cs, gains, free = exported["thesis-lagrange4"]
    lim = np.array([2.0, 1.0, 0.5])
    ctl = CController(export_c(model, cs, gains, tmp_path, max_torque=lim))
    n = model.n
    X = near_manifold(cs, n, 2000, seed=13)
    rcs, U = ctl.many(X)
    rcs0, U0 = free.many(X)
    assert set(rcs0) == {0}
    clipped = np.any(np.abs(U0) > lim, axis=1)
    assert 0 < clipped.sum() < len(X)       # both cases occur in the sample
    np.testing.assert_array_equal(rcs, np.where(clipped, CODES["UW_SATURATED"], CODES["UW_OK"]))
    np.testing.assert_array_equal(U, np.clip(U0, -lim, lim))   # clipping changes nothing else, exactly


# --------------------------------------------------------------------------- the generated folder


@needs_cc
def test_no_warnings_only_libm_trig_and_no_mutable_globals(tmp_path):
    """-std=c99 -pedantic -Wall -Wextra: no warning, for every template branch; the object
    needs only sin/cos from libm and holds no writable data."""
    sc = load_scenario("thesis-lagrange4")
    model, cs = sc.robot(), sc.constraints()
    variants = {"plain": {}, "saturated": {"max_torque": 3.0}, "phase": {"phase": [1.0, 0.5, 0.0, 0.0]}}
    nm = shutil.which("nm")
    for label, kw in variants.items():
        d = tmp_path / label
        export_c(model, cs, Gains.thesis(100.0), d, **kw)
        for flags in (["-O0"], ["-O2"]):
            _, stderr = compile_shared(d, flags)
            assert stderr == "", f"{label} {flags}: {stderr}"
        proc = subprocess.run([CC, *STRICT, "-O2", "-o", str(d / "uw_main"), str(d / "main.c"),
                               str(d / "underwalk_controller.c"), "-lm"], capture_output=True, text=True)
        assert proc.returncode == 0 and proc.stderr == "", proc.stderr
        if nm is None:
            continue
        obj = d / "uw.o"
        subprocess.run([CC, *STRICT, "-O0", "-c", "-o", str(obj), str(d / "underwalk_controller.c")], check=True)
        syms = subprocess.run([nm, str(obj)], capture_output=True, text=True, check=True).stdout.split("\n")
        undefined = {ln.split()[-1] for ln in syms if ln.strip().startswith("U ")}
        assert undefined <= {"sin", "cos", "sqrt"}, undefined
        writable = [ln for ln in syms if len(ln.split()) == 3 and ln.split()[1] in "dDbBcC"]
        assert writable == [], writable


@needs_cc
def test_main_round_trip(exported):
    model, cs, gains, ctl = exported["thesis-lagrange4"]
    d = ctl.exp.out_dir
    exe = d / "uw_main"
    subprocess.run([CC, "-std=c99", "-O2", "-o", str(exe), str(d / "main.c"), str(d / "underwalk_controller.c"),
                    "-lm"], check=True)
    n = model.n
    X = near_manifold(cs, n, 50, seed=14)
    X[7, 2] = math.nan
    X[9, 0] = cs.domain[1] + 1.0
    text = "\n".join(" ".join(repr(float(v)) for v in x) for x in X) + "\n"
    proc = subprocess.run([str(exe)], input=text, capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().split("\n")
    assert len(lines) == len(X)
    for x, line in zip(X, lines):
        fields = line.split()
        rc, tau = ctl(x[:n], x[n:])
        assert int(fields[0]) == rc
        np.testing.assert_array_equal([float(f) for f in fields[1:]], tau)   # %.17g round-trips a double
    assert int(lines[7].split()[0]) == CODES["UW_ERR_NONFINITE"]
    assert int(lines[9].split()[0]) == CODES["UW_ERR_OUT_OF_RANGE"]
    # an input that ends inside a state: exit status 1 and a message naming the state
    bad = subprocess.run([str(exe)], input=text + "0.1 0.2\n", capture_output=True, text=True, timeout=30)
    assert bad.returncode == 1 and "state 51" in bad.stderr
    junk = subprocess.run([str(exe)], input="0.1 abc\n", capture_output=True, text=True, timeout=30)
    assert junk.returncode == 1


@needs_cc
def test_makefile_builds(exported, tmp_path):
    make = shutil.which("make")
    if make is None:
        pytest.skip("no make on PATH: the generated Makefile is not exercised")
    d = exported["acrobot-2link"][3].exp.out_dir
    proc = subprocess.run([make, "-C", str(d), f"CC={CC}"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert (d / "uw_main").exists() and (d / "libunderwalk_controller.so").exists()
    out = subprocess.run([str(d / "uw_main")], input="0.0 0.1 1.0 -1.0\n", capture_output=True, text=True, timeout=30)
    assert out.stdout.split()[0] == "0"


def test_export_is_deterministic_and_documented(tmp_path):
    sc = load_scenario("thesis-acrobot")
    model, cs = sc.robot(), sc.constraints()
    a = export_c(model, cs, Gains.thesis(150.0), tmp_path / "a")
    b = export_c(model, cs, Gains.thesis(150.0), tmp_path / "b")
    for pa, pb in zip(a.files, b.files):
        assert pa.read_bytes() == pb.read_bytes(), pa.name
    header = (tmp_path / "a" / "underwalk_controller.h").read_text()
    assert "int uw_control(const double *q, const double *dq, double *tau);" in header
    for name, value, _ in RETURN_CODES:
        assert f"#define {name} {value if value >= 0 else f'({value})'}" in header
    readme = (tmp_path / "a" / "README.md").read_text()
    assert "q1, q2, q3, q4" in readme and "cc -std=c99" in readme
    assert (a.n_q, a.n_tau, a.actuated) == (4, 3, (1, 2, 3))


# --------------------------------------------------------------------------- bad input


def test_bad_input_is_named(tmp_path):
    sc = load_scenario("thesis-lagrange4")
    model, cs = sc.robot(), sc.constraints()
    g = Gains.thesis(100.0)
    with pytest.raises(ParameterError, match=r"phase\[0\] = 0"):
        export_c(model, cs, g, tmp_path, phase=[0.0, 1.0, 0.0, 0.0])
    with pytest.raises(ParameterError, match="phase = 2: a single coordinate"):
        export_c(model, cs, g, tmp_path, phase=2)
    assert export_c(model, cs, g, tmp_path / "int", phase=0).phase == (1.0, 0.0, 0.0, 0.0)
    shutil.rmtree(tmp_path / "int")
    with pytest.raises(ShapeError, match="phase must have 4 entries"):
        export_c(model, cs, g, tmp_path, phase=[1.0, 0.0])
    with pytest.raises(ParameterError, match=r"phase\[1\] = nan"):
        export_c(model, cs, g, tmp_path, phase=[1.0, math.nan, 0.0, 0.0])
    with pytest.raises(ParameterError, match=r"max_torque\[1\] = -1.0"):
        export_c(model, cs, g, tmp_path, max_torque=[1.0, -1.0, 1.0])
    with pytest.raises(ParameterError, match="margin = -0.1"):
        export_c(model, cs, g, tmp_path, margin=-0.1)
    with pytest.raises(ParameterError, match="singular_tol"):
        export_c(model, cs, g, tmp_path, singular_tol=2.0)
    with pytest.raises(ParameterError, match="are for 2 coordinates"):
        export_c(model, preset("acrobot-2link"), g, tmp_path)
    with pytest.raises(ParameterError, match="gains"):
        export_c(model, cs, Gains((1.0, 2.0), (1.0, 2.0)), tmp_path)
    with pytest.raises(ParameterError, match="must be an underwalk Model"):
        export_c("robot", cs, g, tmp_path)
    assert not any(tmp_path.iterdir())       # nothing written on bad input


# --------------------------------------------------------------------------- command line


def test_cli_export(tmp_path, capsys):
    from underwalk.cli.main import main

    out = tmp_path / "c"
    assert main(["export", "thesis-lagrange4", "--lang", "c", "--out", str(out), "--max-torque", "5",
                 "--phase", "1,0,0,0", "--json"]) == 0
    import json

    info = json.loads(capsys.readouterr().out)
    assert info["n_q"] == 4 and info["actuated"] == ["q2", "q3", "q4"] and info["max_torque"] == [5.0] * 3
    assert sorted(p.name for p in out.iterdir()) == sorted(["underwalk_controller.h", "underwalk_controller.c",
                                                            "main.c", "Makefile", "README.md"])
    assert "static const double uw_tau_max[UW_K] = {5.0, 5.0, 5.0};" in (out / "underwalk_controller.c").read_text()
    assert main(["export", "thesis-embedding", "--out", str(tmp_path / "e")]) == 0
    assert "uw_control_t(t, q[4], dq[4], tau[3])" in capsys.readouterr().out
    assert main(["export", "compass-gait", "--out", str(tmp_path / "g")]) == 2
    assert "'passive' has no virtual-constraint controller" in capsys.readouterr().err
    assert main(["export", "thesis-acrobot", "--out", str(tmp_path / "p"), "--phase", "1,0.5"]) == 2
    assert "phase must have 4 entries" in capsys.readouterr().err
    assert main(["export", "thesis-acrobot", "--out", str(tmp_path / "t"), "--max-torque", "1,x"]) == 2
    assert "--max-torque = '1,x': entry 2" in capsys.readouterr().err


@needs_cc
def test_other_chain_and_spline_constraints(tmp_path):
    """A 3-link chain from planar_chain (chain coordinates) with cubic-spline constraints (several pieces,
    so the binary search is exercised): C against the NumPy reference."""
    from underwalk import planar_chain
    from underwalk.constraints import Spline

    model = planar_chain([0.5, 0.4, 0.3], [2.0, 1.5, 1.0], [0.25, 0.2, 0.15], [0.04, 0.02, 0.01])
    x = np.linspace(-0.3, 0.3, 7)
    cs = ConstraintSet({1: Spline(np.c_[x, 0.4 - 0.8 * x + 0.3 * x ** 2]),
                        2: Spline(np.c_[x, -0.2 + 0.5 * np.sin(3 * x)])}, name="splines")
    gains = Gains.poles(20.0, 0.9, 2)
    ctl = CController(export_c(model, cs, gains, tmp_path))
    assert cs.packed().nbreaks.tolist() == [7, 7]
    X = near_manifold(cs, 3, 2000, seed=15)
    rcs, U = ctl.many(X)
    ref = [reference(model, cs, gains, x[:3], x[3:]) for x in X]
    np.testing.assert_array_equal(rcs, [r[0] for r in ref])
    ok = rcs == 0
    assert ok.all()
    cond = 1.0 / np.abs(np.array([r[2] for r in ref]))
    assert cond.max() <= 100.0                # well conditioned: the 1e-12 bound of the module docstring
    assert np.max(rel_err(U, np.array([r[1] for r in ref]), np.array([r[3] for r in ref]))) <= REL_TOL
