"""Code generation: symbolic model -> numba-compiled numeric kernels.

The symbolic expressions of :mod:`underwalk.model.lagrange` are common-
subexpression-eliminated with SymPy and printed as a plain Python module whose
functions are decorated with ``numba.njit(cache=True)``. Physical parameters
are a run-time argument (the packed vector of
:meth:`underwalk.model.params.ChainParams.vector`), so changing a mass never
re-derives anything.

The module is written to a cache directory, keyed by the chain's *structure*
(number of links, coordinate order, actuated joints) and by the source of the
derivation and of this generator. A second process finds it there and imports
it without importing SymPy; numba's own cache (``cache=True``) then skips the
LLVM compilation as well.

Cache directory: ``$UNDERWALK_CACHE_DIR``, else ``$XDG_CACHE_HOME/underwalk``,
else ``~/.cache/underwalk``.

Generated kernels (all arrays float64, ``p`` the packed parameter vector):

=============================================  =====================================
``mass_matrix(q, p)``                          D(q), (n, n)
``coriolis_matrix(q, dq, p)``                  C(q, dq), (n, n), Christoffel form
``gravity_vector(q, p)``                       G(q), (n,)
``bias(q, dq, p)``                             C dq + G, (n,)
``mass_bias_into(q, dq, p, D, h)``             fills D (n, n) and h = C dq + G (n,)
``forward_dynamics(q, dq, u, p)``              ddq = D^-1 (B u - h), (n,)
``forward_dynamics_into(q, dq, u, p, out)``    same, into ``out``; no allocation
``kinetic_energy(q, dq, p)``                   K, scalar
``potential_energy(q, p)``                     P, scalar
``joint_positions(q, p)``                      p_0..p_n, (n+1, 2)
``com_positions(q, p)``                        centres of mass, (n, 2)
``foot_position(q, p)``                        free end, (2,)
``foot_velocity(q, dq, p)``                    free end velocity, (2,)
``foot_jacobian(q, p)``                        d foot / dq, (2, n)
=============================================  =====================================

``u`` has one entry per actuated joint (robot-coordinate order). The linear
solve is an unrolled Cholesky factorization (D is symmetric positive definite).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
from pathlib import Path

__all__ = ["cache_dir", "structure_key", "load_kernels", "generate_source", "cache_entries", "clear_cache",
           "templated_module"]

CODEGEN_VERSION = "5"
_HERE = Path(__file__).resolve().parent


def cache_dir() -> Path:
    """Directory where generated model modules are cached."""
    env = os.environ.get("UNDERWALK_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "underwalk"


def structure_key(order: tuple[int, ...], actuated: tuple[bool, ...]) -> str:
    """Hash of everything the generated code depends on."""
    h = hashlib.sha256()
    h.update(f"v{CODEGEN_VERSION}|order={order}|act={actuated}".encode())
    for name in ("lagrange.py", "codegen.py"):
        h.update((_HERE / name).read_bytes())
    return h.hexdigest()[:16]


# --------------------------------------------------------------------------- printing


def _printer():
    from sympy.printing.pycode import PythonCodePrinter

    class _Printer(PythonCodePrinter):
        def _print_Pow(self, expr, rational=False):
            base, ex = expr.as_base_exp()
            if ex.is_Integer and 2 <= int(ex) <= 4:
                b = self.parenthesize(base, 100)
                return "*".join([b] * int(ex))
            return super()._print_Pow(expr, rational=rational)

    return _Printer({"fully_qualified_modules": True, "standard": "python3"})


def _trig_rewrite(exprs, sm):
    """Express every sin/cos of a sum of consecutive chain angles through the
    sines and cosines of the absolute link angles phi_i.

    The derivation leaves terms like cos(q2 + q3 + q4); each is
    ``cos(phi_b - phi_a)`` for absolute angles phi. Rewriting with the
    angle-addition formulas leaves n sine/cosine pairs to evaluate instead of
    one per distinct argument (about 20 for the 4-link), which halves the cost
    of the kernels. Returns the new expressions and the header lines that
    compute ``_ph_i``, ``_S_i``, ``_C_i``.
    """
    import sympy as sp

    n = sm.n
    chain_of = {sm.q[sm.coords.inverse[j]]: j for j in range(n)}
    S = [sp.Symbol(f"_S_{i}") for i in range(n)]
    Cc = [sp.Symbol(f"_C_{i}") for i in range(n)]
    used = set()

    def split(arg):
        terms = sp.Add.make_args(arg)
        idx = []
        for t in terms:
            if t not in chain_of:
                return None
            idx.append(chain_of[t])
        idx.sort()
        if idx != list(range(idx[0], idx[-1] + 1)):
            return None
        return idx[0] - 1, idx[-1]       # arg = phi_b - phi_a (phi_-1 = 0)

    def sc(i):
        used.add(i)
        return S[i], Cc[i]

    def rewrite(e):
        reps = {}
        for f in e.atoms(sp.sin, sp.cos):
            ab = split(f.args[0])
            if ab is None:
                continue
            a, b = ab
            Sb, Cb = sc(b)
            if a < 0:
                reps[f] = Sb if isinstance(f, sp.sin) else Cb
            else:
                Sa, Ca = sc(a)
                reps[f] = (Sb * Ca - Cb * Sa) if isinstance(f, sp.sin) else (Cb * Ca + Sb * Sa)
        return e.xreplace(reps) if reps else e

    new = [rewrite(e) for e in exprs]
    header = []
    inv = sm.coords.inverse
    for i in sorted(used):
        header.append(f"_ph_{i} = " + " + ".join(f"q[{inv[j]}]" for j in range(i + 1)))
        header.append(f"_S_{i} = math.sin(_ph_{i})")
        header.append(f"_C_{i} = math.cos(_ph_{i})")
    return new, header


def _body(exprs, header, emit_outputs, printer, sm=None):
    """CSE ``exprs`` and return code lines: temporaries, then outputs."""
    import sympy as sp

    lines = list(header)
    if sm is not None:
        exprs, trig = _trig_rewrite(exprs, sm)
        lines += trig
    # optimizations=None: "basic" spends most of the code generation in factor_terms
    # (about 1 s of the 4-link's cold start) for kernels no smaller (341 vs 357 operations)
    reps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_x"), optimizations=None)
    for sym, val in reps:
        lines.append(f"{sym} = {printer.doprint(val)}")
    lines.extend(emit_outputs([printer.doprint(e) for e in reduced]))
    return lines


def _unpack(sm, with_dq):
    n = sm.n
    lines = [f"{s} = q[{i}]" for i, s in enumerate(sm.q)]
    if with_dq:
        lines += [f"{s} = dq[{i}]" for i, s in enumerate(sm.dq)]
    lines += [f"{s} = p[{i}]" for i, s in enumerate(sm.params)]
    del n
    return lines


def _function(name, args, lines, ret=None):
    # the *_into kernels are called from compiled loops: inline them there (no call
    # boundary, so no reference counting of the array arguments on every call)
    inline = ', inline="always"' if name.endswith("_into") else ""
    out = ["", "", f"@njit(cache=True, error_model=\"numpy\"{inline})", f"def {name}({', '.join(args)}):"]
    out += ["    " + ln for ln in lines]
    if ret is not None:
        out.append(f"    return {ret}")
    return out


def _cholesky_solve(n, Dname, fname, outname):
    """Unrolled Cholesky solve D a = f with scalars ``Dname_i_j`` and ``fname_i``."""
    lines = []
    for j in range(n):
        s = f"{Dname}_{j}_{j}" + "".join(f" - L_{j}_{k}*L_{j}_{k}" for k in range(j))
        lines.append(f"L_{j}_{j} = math.sqrt({s})")
        for i in range(j + 1, n):
            s = f"{Dname}_{i}_{j}" if i >= j else f"{Dname}_{j}_{i}"
            s += "".join(f" - L_{i}_{k}*L_{j}_{k}" for k in range(j))
            lines.append(f"L_{i}_{j} = ({s}) / L_{j}_{j}")
    for i in range(n):
        s = f"{fname}_{i}" + "".join(f" - L_{i}_{k}*z_{k}" for k in range(i))
        lines.append(f"z_{i} = ({s}) / L_{i}_{i}")
    for i in reversed(range(n)):
        s = f"z_{i}" + "".join(f" - L_{k}_{i}*a_{k}" for k in range(i + 1, n))
        lines.append(f"a_{i} = ({s}) / L_{i}_{i}")
    for i in range(n):
        lines.append(f"{outname}[{i}] = a_{i}")
    return lines


def generate_source(sm) -> str:
    """Python/numba source of the kernels of a :class:`SymbolicModel`."""
    import sympy as sp

    n = sm.n
    pr = _printer()
    upper = [(i, j) for i in range(n) for j in range(i, n)]
    src = [
        '"""Generated by underwalk.model.codegen: do not edit (regenerated when stale)."""',
        "import math",
        "import numpy as np",
        "from numba import njit",
        f"N = {n}",
        f"ORDER = {sm.coords.order!r}",
    ]

    # mass matrix
    def emit_D(vals, target="D"):
        ls = [f"{target} = np.empty(({n}, {n}))"]
        for (i, j), v in zip(upper, vals):
            ls.append(f"{target}[{i}, {j}] = {v}")
            if i != j:
                ls.append(f"{target}[{j}, {i}] = {target}[{i}, {j}]")
        return ls

    src += _function("mass_matrix", ["q", "p"],
                     _body([sm.D[i, j] for i, j in upper], _unpack(sm, False), emit_D, pr, sm), "D")

    def emit_mat(name, rows, cols):
        def emit(vals):
            ls = [f"{name} = np.empty(({rows}, {cols}))"]
            for k, v in enumerate(vals):
                ls.append(f"{name}[{k // cols}, {k % cols}] = {v}")
            return ls
        return emit

    def emit_vec(name, size):
        def emit(vals):
            return [f"{name} = np.empty({size})"] + [f"{name}[{k}] = {v}" for k, v in enumerate(vals)]
        return emit

    src += _function("coriolis_matrix", ["q", "dq", "p"],
                     _body(list(sm.C), _unpack(sm, True), emit_mat("C", n, n), pr, sm), "C")
    src += _function("gravity_vector", ["q", "p"],
                     _body(list(sm.G), _unpack(sm, False), emit_vec("G", n), pr, sm), "G")
    h = list(sm.bias)
    src += _function("bias", ["q", "dq", "p"],
                     _body(h, _unpack(sm, True), emit_vec("h", n), pr, sm), "h")

    def emit_into(vals):
        ls = []
        for (i, j), v in zip(upper, vals[: len(upper)]):
            ls.append(f"D[{i}, {j}] = {v}")
            if i != j:
                ls.append(f"D[{j}, {i}] = D[{i}, {j}]")
        ls += [f"h[{k}] = {v}" for k, v in enumerate(vals[len(upper):])]
        return ls

    src += _function("mass_bias_into", ["q", "dq", "p", "D", "h"],
                     _body([sm.D[i, j] for i, j in upper] + h, _unpack(sm, True), emit_into, pr, sm))

    # forward dynamics: scalars D_i_j (i >= j), f_i = (B u - h)_i, then Cholesky.
    lower = [(i, j) for i in range(n) for j in range(i + 1)]
    Bu = [sp.Integer(0)] * n
    u_syms = sp.symbols(f"_u0:{max(sm.B.shape[1], 1)}")
    for col in range(sm.B.shape[1]):
        for row in range(n):
            if sm.B[row, col] != 0:
                Bu[row] += sm.B[row, col] * u_syms[col]

    def emit_fd(vals):
        ls = [f"Dm_{i}_{j} = {v}" for (i, j), v in zip(lower, vals[: len(lower)])]
        ls += [f"f_{k} = {v}" for k, v in enumerate(vals[len(lower):])]
        return ls + _cholesky_solve(n, "Dm", "f", "out")

    fd_header = _unpack(sm, True) + [f"_u{k} = u[{k}]" for k in range(sm.B.shape[1])]
    fd_exprs = [sm.D[i, j] for i, j in lower] + [Bu[k] - h[k] for k in range(n)]
    src += _function("forward_dynamics_into", ["q", "dq", "u", "p", "out"],
                     _body(fd_exprs, fd_header, emit_fd, pr, sm))
    src += _function("forward_dynamics", ["q", "dq", "u", "p"],
                     [f"out = np.empty({n})", "forward_dynamics_into(q, dq, u, p, out)"], "out")

    src += _function("kinetic_energy", ["q", "dq", "p"],
                     _body([sm.K], _unpack(sm, True), lambda v: [f"K = {v[0]}"], pr, sm), "K")
    src += _function("potential_energy", ["q", "p"],
                     _body([sm.P], _unpack(sm, False), lambda v: [f"P = {v[0]}"], pr, sm), "P")
    jp = [e for pt in sm.joints for e in pt]
    src += _function("joint_positions", ["q", "p"],
                     _body(jp, _unpack(sm, False), emit_mat("X", n + 1, 2), pr, sm), "X")
    cp = [e for pt in sm.coms_xy for e in pt]
    src += _function("com_positions", ["q", "p"],
                     _body(cp, _unpack(sm, False), emit_mat("X", n, 2), pr, sm), "X")
    src += _function("foot_position", ["q", "p"],
                     _body(list(sm.foot), _unpack(sm, False), emit_vec("X", 2), pr, sm), "X")
    Jf = sm.foot_jacobian
    src += _function("foot_jacobian", ["q", "p"],
                     _body(list(Jf), _unpack(sm, False), emit_mat("J", 2, n), pr, sm), "J")
    vf = list(Jf * sp.Matrix(sm.dq))
    src += _function("foot_velocity", ["q", "dq", "p"],
                     _body(vf, _unpack(sm, True), emit_vec("V", 2), pr, sm), "V")
    return "\n".join(src) + "\n"


# --------------------------------------------------------------------------- cache


def _write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.chmod(tmp, 0o644)          # mkstemp makes 0600; a shared cache must be readable by all
    os.replace(tmp, path)


def cache_entries() -> list[Path]:
    """The generated modules in the cache (model kernels and simulators)."""
    d = cache_dir()
    return sorted(d.glob("underwalk_*.py")) if d.exists() else []


def clear_cache() -> int:
    """Delete the generated modules and numba's compiled code for them; returns files removed."""
    import shutil

    d = cache_dir()
    n = 0
    for p in cache_entries():
        p.unlink(missing_ok=True)
        n += 1
    pyc = d / "__pycache__"
    if pyc.exists():
        n += sum(1 for _ in pyc.iterdir())
        shutil.rmtree(pyc, ignore_errors=True)
    return n


def _import(path: Path, name: str):
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception:
        del sys.modules[name]
        raise
    return module


_TEMPLATED: dict = {}


def templated_module(model, template: Path, prefix: str, imports: str, extra_sources=()):
    """A compiled module built from a template for one model structure.

    The template's text gets a header that imports ``imports`` from the
    model's generated kernel module (and the constraint evaluator); it is
    written to the cache under a name hashing the model structure, the
    template and ``extra_sources`` (files it depends on), and imported, so
    numba's cache sits beside it. Used by the step simulator and the
    Acrobot-embedding controller.
    """
    gen_name = model.kernel_path.stem
    templates = (template,) if isinstance(template, (str, Path)) else tuple(template)
    key = (gen_name, tuple(str(t) for t in templates))
    if key in _TEMPLATED:
        return _TEMPLATED[key]
    # several templates are concatenated in order (e.g. a controller, then the integrator that calls it)
    text = "\n\n".join(Path(t).read_text() for t in templates)
    template = templates[-1]
    h = hashlib.sha256()
    h.update(gen_name.encode())
    h.update(text.encode())
    for extra in extra_sources:
        h.update(Path(extra).read_bytes())
    name = f"{prefix}_{h.hexdigest()[:16]}"
    path = cache_dir() / f"{name}.py"
    if not path.exists():
        header = (f'"""Generated from {Path(template).name} for {gen_name}: do not edit."""\n'
                  f"from {gen_name} import ({imports})\n"
                  "from underwalk.constraints._compiled import eval_packed\n")
        _write_atomic(path, header + text)
    module = _import(path, name)
    _TEMPLATED[key] = module
    return module


def load_kernels(order: tuple[int, ...], actuated: tuple[bool, ...], symbolic=None):
    """Return the compiled kernel module for a chain structure.

    Parameters
    ----------
    order, actuated
        Structure of the chain (see :class:`underwalk.model.chain.Coordinates`).
    symbolic : callable, optional
        Returns the :class:`SymbolicModel`; called only on a cache miss.

    Returns
    -------
    module, path, bool
        The imported module, the path of its source, and whether it was
        generated in this call (cache miss).
    """
    key = structure_key(order, actuated)
    name = f"underwalk_gen_{key}"
    path = cache_dir() / f"{name}.py"
    generated = False
    if not path.exists():
        sm = symbolic()
        _write_atomic(path, generate_source(sm))
        generated = True
    return _import(path, name), path, generated
