"""Generated kernels: large chains, the link bound, and a cache that never keeps a broken module."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio_reference as pin_ref  # noqa: E402  (test helper beside the tests; needs pinocchio)
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

import underwalk as uw
from underwalk.cli.main import main
from underwalk.errors import ConfigError, ParameterError
from underwalk.model import codegen
from underwalk.model.chain import Coordinates
from underwalk.model.lagrange import derive


def _chain(n, seed):
    rng = np.random.default_rng(seed)
    lengths = rng.uniform(0.2, 0.6, n)
    return uw.planar_chain(lengths, rng.uniform(0.2, 2.0, n), lengths * rng.uniform(0.1, 0.9, n),
                           rng.uniform(0.001, 0.05, n), gravity=9.81)


def _passive_swing(model, t_end):
    """Integrate the zero-torque chain from a bent posture at rest; return (E0, E(t), K(t))."""
    n = model.n
    q0 = 0.4 * np.sin(np.arange(1, n + 1))          # a bent, non-symmetric posture
    x0 = np.r_[q0, np.zeros(n)]
    sol = solve_ivp(lambda t, x: np.r_[x[n:], model.forward_dynamics(x[:n], x[n:])], (0.0, t_end), x0,
                    method="DOP853", rtol=1e-10, atol=1e-10, t_eval=np.linspace(0.0, t_end, 41))
    assert sol.success, sol.message
    E = np.array([model.total_energy(x[:n], x[n:]) for x in sol.y.T])
    K = np.array([model.kinetic_energy(x[:n], x[n:]) for x in sol.y.T])
    return E[0], E, K


def _check_large_chain(n, seed):
    t0 = time.perf_counter()
    model = _chain(n, seed)
    # a fresh structure may come from the cache (another test run): the bound is on a cold build
    # of at most 60 s at 10 links (issue 8); here generation + import is a fraction of a second
    assert time.perf_counter() - t0 < 60.0
    # independent reference: Pinocchio's CRBA / RNEA on the same chain (chain coordinates)
    pm, pd = pin_ref.build(model.params)
    rng = np.random.default_rng(seed + 1)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, n)
        dq = rng.uniform(-3, 3, n)
        D_ref, Cdq_ref, G_ref = pin_ref.dynamics(pm, pd, q, dq)
        scale = np.abs(D_ref).max()
        # both exact up to rounding; sums of ~n^4 terms: 1e-10 relative is ~1e5 ulps of slack
        np.testing.assert_allclose(model.mass_matrix(q), D_ref, rtol=0, atol=1e-10 * scale)
        np.testing.assert_allclose(model.coriolis_matrix(q, dq) @ dq, Cdq_ref, rtol=0,
                                   atol=1e-10 * max(scale, np.abs(Cdq_ref).max()))
        np.testing.assert_allclose(model.gravity_vector(q), G_ref, rtol=0, atol=1e-10 * np.abs(G_ref).max())
        tau = rng.uniform(-1, 1, model.m)
        ddq = model.forward_dynamics(q, dq, tau)
        resid = D_ref @ ddq + Cdq_ref + G_ref - model.input_matrix() @ tau
        # Cholesky backward error ~ cond(D) eps |rhs|; cond(D) of these chains < 1e5
        assert np.abs(resid).max() < 1e-9 * max(1.0, np.abs(Cdq_ref + G_ref).max())

    E0, E, K = _passive_swing(model, 1.0)
    assert K.max() > 10.0       # [J]: the chain really falls and swings (measured: 400-550 J)
    # DOP853 at rtol = atol = 1e-10: local errors ~1e-10 of |x| per step, accumulated over a few
    # hundred steps; measured drift ~1e-10 of the peak kinetic energy, bound 1e-7 (1000x margin).
    # A wrong Coriolis or gravity term breaks conservation at the 1e-2 level or worse.
    assert np.abs(E - E0).max() < 1e-7 * K.max()

    # the symbolic derivation (LaTeX, tests) handles the size too and agrees with the kernels
    sm = model.symbolic
    q = rng.uniform(-np.pi, np.pi, n)
    dq = rng.uniform(-3, 3, n)
    subs = dict(zip(sm.params, model.p.tolist())) | dict(zip(sm.q, q.tolist())) | dict(zip(sm.dq, dq.tolist()))
    D_sym = np.array(sm.D.xreplace(subs).evalf(), dtype=float)
    h_sym = np.array(sm.bias.xreplace(subs).evalf(), dtype=float).ravel()
    np.testing.assert_allclose(D_sym, model.mass_matrix(q), rtol=0, atol=1e-10 * np.abs(D_sym).max())
    np.testing.assert_allclose(h_sym, model.bias(q, dq), rtol=0, atol=1e-10 * max(1.0, np.abs(h_sym).max()))


def test_ten_link_chain_derives_compiles_and_conserves_energy():
    _check_large_chain(10, 10)


@pytest.mark.slow
def test_twelve_link_chain_derives_compiles_and_conserves_energy():
    _check_large_chain(12, 12)


def test_closed_form_matches_textbook_lagrange_with_permuted_coordinates():
    """The closed form (lagrange.py) against D = Hessian of K built from the COM velocities.

    The textbook route: positions of the COMs, their velocities by the chain
    rule, K = sum 1/2 m |v|^2 + 1/2 I dphi^2, D = d^2K/ddq^2, G = dP/dq;
    compared numerically at random states for a 3-link chain in a permuted
    robot order (so the coordinate map is exercised as well).
    """
    coords = Coordinates((1, 2, 0), ("a", "b", "c"), "test")
    sm = derive(coords, (False, True, True))
    n = 3
    inv = coords.inverse
    th = [sm.q[inv[j]] for j in range(n)]
    dth = [sm.dq[inv[j]] for j in range(n)]
    K = 0
    P = 0
    for i in range(n):
        phi = sum(th[: i + 1])
        x = sum(sm.lengths[j] * sp.sin(sum(th[: j + 1])) for j in range(i)) + sm.coms[i] * sp.sin(phi)
        y = sum(sm.lengths[j] * sp.cos(sum(th[: j + 1])) for j in range(i)) + sm.coms[i] * sp.cos(phi)
        vx = sum(sp.diff(x, t) * dt for t, dt in zip(th, dth))
        vy = sum(sp.diff(y, t) * dt for t, dt in zip(th, dth))
        K += sp.Rational(1, 2) * sm.masses[i] * (vx**2 + vy**2) + sp.Rational(1, 2) * sm.inertias[i] * sum(dth[: i + 1])**2
        P += sm.masses[i] * sm.g * y
    D_ref = sp.hessian(K, sm.dq)
    G_ref = sp.Matrix([sp.diff(P, qi) for qi in sm.q])
    rng = np.random.default_rng(4)
    for _ in range(5):
        vals = dict(zip(sm.params, rng.uniform(0.1, 2.0, len(sm.params)))) | dict(zip(sm.q, rng.uniform(-3, 3, n)))
        vals |= dict(zip(sm.dq, rng.uniform(-3, 3, n)))
        for a, b in ((sm.D, D_ref), (sm.G, G_ref), (sp.Matrix([sm.K]), sp.Matrix([K]))):
            # evaluation of the same polynomial-trigonometric functions in different forms: ~1e-15
            np.testing.assert_allclose(np.array(a.xreplace(vals).evalf(), dtype=float),
                                       np.array(b.xreplace(vals).evalf(), dtype=float), rtol=1e-12, atol=1e-12)


def test_generated_statements_stay_short_for_large_chains(monkeypatch):
    # the 10-link failure was one 45,000-character sum: Python's compiler recursed per term.
    # Every statement here is a sum over at most n (or n^2 for the kinetic energy) short terms.
    n = 24
    monkeypatch.setenv("UNDERWALK_MAX_LINKS", str(n))      # past the default bound, deliberately
    text = codegen.generate_source(tuple(range(n)), (False,) + (True,) * (n - 1))
    longest = max(len(line) for line in text.splitlines())
    assert longest < 12_000, longest
    compile(text, "<24-link>", "exec")          # would raise RecursionError on a deep expression


def test_link_bound_is_enforced_with_a_clear_message(monkeypatch):
    monkeypatch.setenv("UNDERWALK_MAX_LINKS", "3")
    with pytest.raises(ParameterError, match=r"4-link chain .* is above the bound links = 3.*UNDERWALK_MAX_LINKS=N"):
        uw.planar_chain([1.0] * 4, [1.0] * 4, [0.5] * 4, [0.1] * 4)
    with pytest.raises(ParameterError, match="UNDERWALK_MAX_LINKS"):
        derive(uw.CHAIN(4), (False, True, True, True))
    monkeypatch.setenv("UNDERWALK_MAX_LINKS", "lots")
    with pytest.raises(ConfigError, match=r"\$UNDERWALK_MAX_LINKS = 'lots'"):
        codegen.max_links()
    monkeypatch.delenv("UNDERWALK_MAX_LINKS")
    assert codegen.max_links() >= 12          # the 12-link target of issue 8 is within the default bound


def _fresh_cache(monkeypatch, tmp_path):
    d = tmp_path / "cache"
    monkeypatch.setenv("UNDERWALK_CACHE_DIR", str(d))
    return d


@pytest.mark.parametrize("breakage", ["recursion", "syntax", "import"])
def test_module_that_fails_to_compile_is_never_cached(monkeypatch, tmp_path, breakage):
    cache = _fresh_cache(monkeypatch, tmp_path)
    real = codegen.generate_source

    def broken(order, actuated):
        text = real(order, actuated)
        if breakage == "recursion":      # what the old generator did at 10 links: one enormous sum
            return text + "X = " + " + ".join(["q"] * 200_000) + "\n"
        if breakage == "syntax":          # a truncated statement
            return text[: len(text) // 2] + "\nx = (1 +\n"
        return "import underwalk_no_such_module_xyz\n" + text

    monkeypatch.setattr(codegen, "generate_source", broken)
    # a structure no other test uses, one per case (a loaded module stays imported in this process)
    order, act = (1, 0), {"recursion": (True, False), "syntax": (False, False), "import": (True, True)}[breakage]
    with pytest.raises(codegen.CodegenError, match="does not compile or import.*not cached"):
        codegen.load_kernels(order, act)
    assert not list(cache.glob("underwalk_gen_*.py"))
    assert not [p for p in cache.iterdir() if p.name.endswith(".tmp")]     # no temporary left behind
    monkeypatch.setattr(codegen, "generate_source", real)
    module, path, generated = codegen.load_kernels(order, act)
    assert generated and path.exists() and module.N == 2


# ----------------------------------------------------------------------------- damaged and read-only caches

PROBE = """
import json, sys
import numpy as np
import underwalk as uw
m = uw.planar_chain([0.5, 0.4, 0.3], [1.0, 0.8, 0.5], [0.25, 0.2, 0.1], [0.02, 0.01, 0.005])
a = m.forward_dynamics(np.array([0.3, -0.2, 0.5]), np.array([1.0, -0.5, 0.2]), np.array([0.1, -0.1]))
print(json.dumps({"generated": m.generated, "a": a.tolist(), "path": str(m.kernel_path)}))
"""


def _run(cache, **env_extra):
    env = {k: v for k, v in os.environ.items() if k != "UNDERWALK_CACHE_READONLY"}
    env.update(UNDERWALK_CACHE_DIR=str(cache), **env_extra)
    res = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout.strip().splitlines()[-1])
    warnings = [ln for ln in res.stderr.splitlines() if ln.startswith("underwalk:")]
    assert "Traceback" not in res.stderr, res.stderr
    return out, warnings


def _snapshot(d: Path):
    return sorted((str(p.relative_to(d)), p.stat().st_size, p.stat().st_mtime_ns) for p in d.rglob("*"))


def _truncate(path: Path, keep: float = 0.4):
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


@pytest.fixture(scope="module")
def built_cache(tmp_path_factory):
    """A complete cache for the probe chain, and the probe's reference result."""
    d = tmp_path_factory.mktemp("cache")
    first, warns = _run(d)
    assert first["generated"] and not warns
    return d, first["a"]


def _copy_cache(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, copy_function=shutil.copy2)    # keep mtimes: numba's staleness stamps
    return dst


def test_truncated_generated_module_is_regenerated_with_one_warning(built_cache, tmp_path):
    src, ref = built_cache
    d = _copy_cache(src, tmp_path / "c")
    (module,) = d.glob("underwalk_gen_*.py")
    _truncate(module)
    out, warns = _run(d)
    assert out["a"] == ref and out["generated"]
    assert len(warns) == 1 and "was damaged" in warns[0] and module.name in warns[0], warns
    out, warns = _run(d)                          # repaired: quiet, from the cache
    assert out["a"] == ref and not out["generated"] and not warns


@pytest.mark.parametrize("suffix", [".nbc", ".nbi"])
def test_truncated_numba_file_is_recompiled_with_one_warning(built_cache, tmp_path, suffix):
    src, ref = built_cache
    d = _copy_cache(src, tmp_path / "c")
    files = sorted((d / "__pycache__").glob(f"underwalk_gen_*forward_dynamics*{suffix}"))
    assert files, "the probe's forward dynamics was not cached by numba"
    _truncate(files[0])
    assert "DAMAGED" in codegen_report(d)
    out, warns = _run(d)
    assert out["a"] == ref and not out["generated"]
    assert len(warns) == 1 and "numba's compiled code" in warns[0] and "damaged" in warns[0], warns
    out, warns = _run(d)
    assert out["a"] == ref and not warns
    assert "DAMAGED" not in codegen_report(d)


def codegen_report(d: Path) -> str:
    env = dict(os.environ, UNDERWALK_CACHE_DIR=str(d))
    res = subprocess.run([sys.executable, "-m", "underwalk", "cache", "info"], env=env, capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    return res.stdout


def test_read_only_complete_cache_is_used_as_is(built_cache, tmp_path):
    src, ref = built_cache
    d = _copy_cache(src, tmp_path / "c")
    before = _snapshot(d)
    # UNDERWALK_CACHE_READONLY makes underwalk treat the cache as a read-only mount would (the tests
    # may run as root, for whom chmod does not stop writes); the chmod makes it real for other users
    for p in [d, *d.rglob("*")]:
        p.chmod(p.stat().st_mode & ~0o222)
    try:
        out, warns = _run(d, UNDERWALK_CACHE_READONLY="1")
        assert out["a"] == ref and not out["generated"] and not warns
        assert _snapshot(d) == before                  # nothing written, nothing touched
        assert "read-only" in codegen_report(d).splitlines()[0] or os.geteuid() == 0
    finally:
        for p in [d, *d.rglob("*")]:
            p.chmod(p.stat().st_mode | 0o200)


def test_read_only_incomplete_cache_is_bypassed_with_one_warning(built_cache, tmp_path):
    src, ref = built_cache
    d = _copy_cache(src, tmp_path / "c")
    (module,) = d.glob("underwalk_gen_*.py")
    _truncate(module)
    before = _snapshot(d)
    out, warns = _run(d, UNDERWALK_CACHE_READONLY="1")
    assert out["a"] == ref and out["generated"]
    assert not out["path"].startswith(str(d))
    assert len(warns) == 1 and "read-only" in warns[0] and "temporary directory" in warns[0], warns
    assert _snapshot(d) == before


def test_cache_dir_that_is_a_file_is_bypassed_and_reported(built_cache, tmp_path, monkeypatch, capsys):
    _src, ref = built_cache
    f = tmp_path / "not-a-dir"
    f.write_text("I am a file\n")
    out, warns = _run(f)
    assert out["a"] == ref and out["generated"]
    assert len(warns) == 1 and "not a directory" in warns[0] and "temporary directory" in warns[0], warns
    assert f.read_text() == "I am a file\n"
    monkeypatch.setenv("UNDERWALK_CACHE_DIR", str(f))
    assert main(["cache", "info"]) == 0
    assert "not a directory" in capsys.readouterr().out
    assert main(["cache", "clear"]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert f.read_text() == "I am a file\n"


def test_plant_solve_and_mass_bias_kernels_agree_with_the_model():
    """The compiled-code kernels: mass_bias_into = (D, C dq + G); plant_solve_into solves D a = B u - h."""
    model = uw.robots.four_link_ctu()
    k, p, B = model.kernels, model.p, model.input_matrix()
    rng = np.random.default_rng(21)
    D, h, a = np.empty((4, 4)), np.empty(4), np.empty(4)
    for _ in range(50):
        q, dq, u = rng.uniform(-np.pi, np.pi, 4), rng.uniform(-8, 8, 4), rng.uniform(-3, 3, 3)
        k.mass_bias_into(q, dq, p, D, h)
        assert np.array_equal(D, model.mass_matrix(q)) and np.array_equal(D, D.T)
        np.testing.assert_allclose(h, model.bias(q, dq), rtol=0, atol=1e-13 * max(1.0, np.abs(h).max()))
        k.plant_solve_into(D, h, u, a)
        # Cholesky of a 4x4 with cond(D) < 1e3: residual ~ cond * eps * |B u - h|
        assert np.abs(D @ a + h - B @ u).max() < 1e-11 * max(1.0, np.abs(h).max())
        # forward_dynamics solves in the absolute angles: the same answer to round-off
        np.testing.assert_allclose(a, model.forward_dynamics(q, dq, u), rtol=0, atol=1e-11 * max(1.0, np.abs(a).max()))


def test_scalar_kernels_equal_the_array_kernels():
    """foot_state and joint_point (no allocation, for compiled guards) give the array kernels' numbers exactly."""
    model = uw.robots.four_link_ctu()
    k, p = model.kernels, model.p
    rng = np.random.default_rng(22)
    for _ in range(50):
        q, dq = rng.uniform(-np.pi, np.pi, 4), rng.uniform(-8, 8, 4)
        x, y, vx, vy = k.foot_state(q, dq, p)
        # same statements in the same order as foot_position / foot_velocity: bit-identical
        assert [x, y] == model.foot_position(q).tolist() and [vx, vy] == model.foot_velocity(q, dq).tolist()
        X = model.joint_positions(q)
        assert [list(k.joint_point(q, p, i)) for i in range(5)] == X.tolist()


def test_progress_lines_for_big_models(monkeypatch, tmp_path, capfd):
    """One stderr line per derivation phase, one for the generation, one per kernel numba compiles."""
    lines = []
    derive(uw.CHAIN(8), (False,) + (True,) * 7, progress=lines.append)
    assert [ln.split(" (")[0] for ln in lines] == ["kinetic energy", "mass matrix", "Coriolis matrix", "done"]
    derive(uw.CHAIN(8), (False,) + (True,) * 7)          # default: on stderr from 8 links on
    err = capfd.readouterr().err
    assert err.count("underwalk: 8-link model:") == 4
    # the kernel messages: lower the threshold instead of compiling a big model here
    _fresh_cache(monkeypatch, tmp_path)
    monkeypatch.setattr(codegen, "PROGRESS_MIN_LINKS", 2)
    module, path, generated = codegen.load_kernels((2, 0, 1), (False, True, True))   # a structure of its own
    assert generated
    module.forward_dynamics(np.zeros(3), np.zeros(3), np.zeros(2), np.ones(13))
    err = capfd.readouterr().err.splitlines()
    assert len([ln for ln in err if "generated the 3-link model kernels" in ln]) == 1, err
    assert len([ln for ln in err if "compiling forward_dynamics of the 3-link model" in ln]) == 1, err
