"""What the C exports share: checked numbers, exact literals, the model's D and h as C, the files.

:mod:`underwalk.export.c` (the k-constraint controller) and
:mod:`underwalk.export.embedding_c` (the Acrobot embedding) print their
controllers with these pieces, so both write the model the same way: the
parameters as one ``static const`` array with 17 significant digits (an exact
round trip of the doubles), ``uw_mass_bias`` from the SymPy model
(common-subexpression eliminated, powers as products, the sines and cosines
of sums of joint angles rewritten through the absolute link angles), the
piecewise polynomials with the binary search and Horner pass of
:func:`underwalk.constraints._compiled.eval_packed`, the optional torque
saturation, the ``Makefile`` and the writing of the folder.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from ..errors import ParameterError, ShapeError

#: C functions the generated model code may call (anything else is refused at export time).
ALLOWED_CALLS = {"sin", "cos", "sqrt", "isfinite", "uw_mass_bias", "uw_constraints", "uw_control"}

# --------------------------------------------------------------------------- validation


def number(v, what: str) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} = {v!r}: must be a number") from None
    if not math.isfinite(x):
        raise ParameterError(f"{what} = {x!r}: must be finite")
    return x


def vector(v, size: int, what: str) -> tuple[float, ...]:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise ShapeError(f"{what} = {v!r}: must be {size} numbers") from None
    if a.ndim == 0:
        a = np.full(size, float(a))
    if a.shape != (size,):
        raise ShapeError(f"{what} must have {size} entries, got shape {a.shape}")
    for i, x in enumerate(a.tolist()):
        if not math.isfinite(x):
            raise ParameterError(f"{what}[{i}] = {x!r}: must be finite")
    return tuple(float(x) for x in a)


def lit(x: float) -> str:
    """A double literal that reads back to exactly ``x`` (17 significant digits)."""
    s = format(float(x), ".17g")
    if not any(ch in s for ch in ".eEn"):
        s += ".0"
    return s


def c_printer():
    from sympy.printing.c import C99CodePrinter

    class _Printer(C99CodePrinter):
        """C99 printer whose powers are products (no ``pow`` from libm)."""

        def _print_Pow(self, expr):
            base, ex = expr.as_base_exp()
            if ex.is_Integer and int(ex) != 0:
                e = int(ex)
                b = self.parenthesize(base, 100)
                prod = "*".join([b] * abs(e))
                return f"({prod})" if e > 0 else f"(1.0/({prod}))"
            if ex == 0.5 or (ex.is_Rational and ex.p == 1 and ex.q == 2):
                return f"sqrt({self._print(base)})"
            raise ParameterError(f"export: the model has a power {expr} that the C export cannot print"
                                 " without pow()")

    return _Printer()


def absolute_trig(exprs, sm):
    """Rewrite sin/cos of sums of consecutive chain angles through the absolute link angles.

    ``theta_{a+1} + ... + theta_b = phi_b - phi_a`` with ``phi_i`` the absolute
    angle of link ``i`` (``phi_{-1} = 0``), then the angle-difference formulas.
    Returns the new expressions and ``(name, expression)`` pairs for ``ph_i``,
    ``s_i = sin(ph_i)``, ``c_i = cos(ph_i)``.
    """
    import sympy as sp

    n = sm.n
    inv = sm.coords.inverse
    chain_of = {sm.q[inv[j]]: j for j in range(n)}
    S = [sp.Symbol(f"s{i}") for i in range(n)]
    Cs = [sp.Symbol(f"c{i}") for i in range(n)]
    used: set[int] = set()

    def split(arg):
        idx = []
        for t in sp.Add.make_args(arg):
            if t not in chain_of:
                return None
            idx.append(chain_of[t])
        idx.sort()
        if idx != list(range(idx[0], idx[-1] + 1)):
            return None
        return idx[0] - 1, idx[-1]

    reps = {}
    for e in exprs:
        for f in e.atoms(sp.sin, sp.cos):
            if f in reps:
                continue
            ab = split(f.args[0])
            if ab is None:
                continue
            a, b = ab
            used.add(b)
            if a < 0:
                reps[f] = S[b] if isinstance(f, sp.sin) else Cs[b]
            else:
                used.add(a)
                reps[f] = (S[b] * Cs[a] - Cs[b] * S[a]) if isinstance(f, sp.sin) else (Cs[b] * Cs[a] + S[b] * S[a])
    new = [e.xreplace(reps) for e in exprs]
    header = []
    for i in sorted(used):
        ph = sp.Symbol(f"ph{i}")
        header.append((ph, sp.Add(*[sm.q[inv[j]] for j in range(i + 1)])))
        header.append((S[i], sp.sin(ph)))
        header.append((Cs[i], sp.cos(ph)))
    return new, header


def model_function(model) -> tuple[str, str]:
    """C source of ``uw_mass_bias`` and of the parameter array (D upper triangle + h, CSE)."""
    import sympy as sp

    sm = model.symbolic
    n = sm.n
    upper = [(i, j) for i in range(n) for j in range(i, n)]
    exprs = [sm.D[i, j] for i, j in upper] + list(sm.bias)
    exprs, header = absolute_trig(exprs, sm)
    names = {}
    for i, s in enumerate(sm.q):
        names[s] = sp.Symbol(f"q[{i}]")
    for i, s in enumerate(sm.dq):
        names[s] = sp.Symbol(f"dq[{i}]")
    for i, s in enumerate(sm.params):
        names[s] = sp.Symbol(f"uw_p[{i}]")
    exprs = [e.xreplace(names) for e in exprs]
    header = [(s, e.xreplace(names)) for s, e in header]
    reps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("x"), optimizations="basic")
    pr = c_printer()
    body = [f"    const double {s} = {pr.doprint(e)};" for s, e in header]
    body += [f"    const double {s} = {pr.doprint(e)};" for s, e in reps]
    for (i, j), e in zip(upper, reduced[: len(upper)]):
        body.append(f"    D[{i}][{j}] = {pr.doprint(e)};")
        if i != j:
            body.append(f"    D[{j}][{i}] = D[{i}][{j}];")
    for i, e in enumerate(reduced[len(upper):]):
        body.append(f"    h[{i}] = {pr.doprint(e)};")
    text = "\n".join(body)
    calls = set(re.findall(r"\b([A-Za-z_]\w*)\s*\(", text))
    if not calls <= ALLOWED_CALLS:
        raise ParameterError(f"export: the model code calls {sorted(calls - ALLOWED_CALLS)}, outside sin/cos/sqrt")
    func = ("/* D(q) and h = C(q, dq) dq + G(q) of the Euler-Lagrange model (thesis 3.53, 4.1), robot coordinates. */\n"
            "static void uw_mass_bias(const double *q, const double *dq, double D[UW_N_Q][UW_N_Q], double h[UW_N_Q])\n"
            "{\n" + text + "\n}\n")
    vec = model.p
    labels = ([f"l_{i + 1} [m]" for i in range(n)] + [f"m_{i + 1} [kg]" for i in range(n)]
              + [f"c_{i + 1} [m]" for i in range(n)] + [f"I_{i + 1} [kg m^2]" for i in range(n)] + ["g [m/s^2]"])
    if len(labels) != vec.size:
        raise ParameterError(f"export: {model.name} has {vec.size} packed parameters, expected {len(labels)}")
    rows = [f"    {lit(v)}{',' if i + 1 < vec.size else ''}  /* {lab} */"
            for i, (v, lab) in enumerate(zip(vec.tolist(), labels))]
    params = (f"/* Model parameters (ChainParams.vector(): lengths, masses, centres of mass, inertias in chain order,"
              f" gravity). */\nstatic const double uw_p[{vec.size}] = {{\n" + "\n".join(rows) + "\n};\n")
    return func, params


def c_array(values, fmt=lit) -> str:
    if isinstance(values, np.ndarray) and values.ndim > 1:
        return "{" + ", ".join(c_array(v, fmt) for v in values) + "}"
    return "{" + ", ".join(fmt(v) for v in np.asarray(values).tolist()) + "}"


MAKEFILE = """\
# Generated by underwalk.export: builds the shared library and the stdin/stdout example.
CC ?= cc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -pedantic

all: libunderwalk_controller.so uw_main

libunderwalk_controller.so: underwalk_controller.c underwalk_controller.h
\t$(CC) $(CFLAGS) -fPIC -shared -o $@ underwalk_controller.c -lm

uw_main: main.c underwalk_controller.c underwalk_controller.h
\t$(CC) $(CFLAGS) -o $@ main.c underwalk_controller.c -lm

clean:
\trm -f libunderwalk_controller.so uw_main

.PHONY: all clean
"""


# --------------------------------------------------------------------------- shared C pieces


def piecewise_function(name: str, what: str) -> str:
    """C source of ``static void NAME(double x, phi[UW_K], dphi[UW_K], ddphi[UW_K])``.

    Evaluates the ``UW_K`` piecewise polynomials ``uw_breaks``, ``uw_coefs``,
    ``uw_nbreaks`` (layout of :meth:`underwalk.constraints.ConstraintSet.packed`)
    and their first two derivatives at ``x`` ("theta" in the comment ``what``):
    the algorithm of :func:`underwalk.constraints._compiled.eval_packed`.
    """
    return f"""/* {what}: binary search for the piece (the first piece
 * below the first break, the last above the last break), then one Horner pass. */
static void {name}(double theta, double phi[UW_K], double dphi[UW_K], double ddphi[UW_K])
{{
    int i, j, lo, hi, mid;
    double t, p, d, dd;
    for (i = 0; i < UW_K; ++i) {{
        lo = 0;
        hi = uw_nbreaks[i] - 2;
        while (lo < hi) {{              /* hi - lo at least halves: at most log2(UW_NB) passes */
            mid = (lo + hi + 1) / 2;
            if (uw_breaks[i][mid] <= theta) {{
                lo = mid;
            }} else {{
                hi = mid - 1;
            }}
        }}
        t = theta - uw_breaks[i][lo];
        p = uw_coefs[i][lo][UW_ORDER - 1];
        d = 0.0;
        dd = 0.0;
        for (j = UW_ORDER - 2; j >= 0; --j) {{
            dd = dd * t + d;
            d = d * t + p;
            p = p * t + uw_coefs[i][lo][j];
        }}
        phi[i] = p;
        dphi[i] = d;
        ddphi[i] = 2.0 * dd;
    }}
}}"""


def saturation_code(lim, k_macro: str = "UW_K") -> tuple[str, str, str]:
    """``(table, declaration, clipping + return)`` C fragments for the torque limits ``lim`` (or None)."""
    if lim is None:
        return "", "", "    return UW_OK;"
    table = (f"/* Torque limits [N m] per actuated joint. */\nstatic const double uw_tau_max[{k_macro}] ="
             f" {c_array(lim)};\n")
    decl = "    int saturated = 0;"
    clip = (f"    for (a = 0; a < {k_macro}; ++a) {{\n"
            "        if (tau[a] > uw_tau_max[a]) {\n            tau[a] = uw_tau_max[a];\n            saturated = 1;\n"
            "        } else if (tau[a] < -uw_tau_max[a]) {\n            tau[a] = -uw_tau_max[a];\n"
            "            saturated = 1;\n        }\n    }\n"
            "    return saturated ? UW_SATURATED : UW_OK;")
    return table, decl, clip


def codes_defines(codes) -> str:
    """``#define NAME VALUE  /* meaning */`` lines of return codes ``(name, value, meaning)``."""
    return "\n".join(f"#define {nm} {val if val >= 0 else f'({val})'}  /* {text} */" for nm, val, text in codes)


def codes_table(codes) -> str:
    """The Markdown table rows of return codes ``(name, value, meaning)``."""
    return "\n".join(f"| `{nm}` | {val} | {text} |" for nm, val, text in codes)


def check_torque_limits(max_torque, k: int):
    """``max_torque`` as a k-tuple of positive numbers, or None."""
    if max_torque is None:
        return None
    lim = vector(max_torque, k, "max_torque")
    for i, v in enumerate(lim):
        if not v > 0:
            raise ParameterError(f"max_torque[{i}] = {v!r} N m: must be > 0")
    return lim


def fill(text: str, subs: dict) -> str:
    """Replace every ``@FIELD@`` of a template; an unfilled field is a bug of the exporter."""
    for key, val in subs.items():
        text = text.replace(key, val)
    left = re.findall(r"@[A-Z0-9]+@", text)
    if left:
        raise RuntimeError(f"export: unfilled template fields {left}")  # a bug in this package, not user input
    return text


def write_folder(out_dir, texts: dict, order) -> tuple:
    """Create ``out_dir`` and write ``texts[name]`` for each name of ``order``; the paths written."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"out_dir = {str(out)!r}: cannot create it ({exc.strerror})") from None
    paths = []
    for name in order:
        p = out / name
        p.write_text(texts[name])
        paths.append(p)
    return out, tuple(paths)
