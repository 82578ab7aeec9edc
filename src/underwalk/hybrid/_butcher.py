"""The two integrators' Butcher tableaus, and the source of their trial steps written out from them.

Dormand-Prince 5(4) (scipy's RK45, Shampine's quartic dense output) and 8(5,3) (scipy's DOP853, from
``underwalk/data/dop853.json``: importing scipy.integrate costs every process that loads a simulator a
quarter of a second; tests/test_sim.py checks the copy against scipy's).

:func:`trial_steps_source` writes the compiled trial steps ``_try_dp5`` and ``_try_dop853`` of
``_integrator_template.py`` with every stage's sum spelled out: a literal coefficient per nonzero term,
added in the order of the table. Read from an array in a loop over the stages, the same sums made the
DOP853 trial step 1.09x slower (3.02 against 2.75 us at thesis states, the closed loop itself about 2.3 us
of it, in one of the VM's slow states; docs/benchmarks.md): the loop's coefficients are loads, its trip
counts vary by stage, and its zero terms are multiplied. The numbers are the same bit for bit: a sum
that starts at ``0.0`` and adds ``c * k`` for each coefficient, zeros included, gives the same float as
the written-out sum of the nonzero terms (for finite k), and the stage formulas keep their association.
"""

from __future__ import annotations

import functools
import json
from importlib import resources

import numpy as np

__all__ = ["DP5", "DOP853", "trial_steps_source"]


def _dp5() -> dict:
    c2, c3, c4, c5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
    a = [[0.0] * 5,
         [1 / 5, 0.0, 0.0, 0.0, 0.0],
         [3 / 40, 9 / 40, 0.0, 0.0, 0.0],
         [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0],
         [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0],
         [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]]
    b = [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84]
    e = [-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40]
    # Shampine's quartic dense output, as in scipy.integrate.RK45 (rows: stages, cols: s^1..s^4)
    p = [[1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
         [0.0, 0.0, 0.0, 0.0],
         [0.0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
         [0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
         [0.0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
         [0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
         [0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423]]
    return {"A": np.array(a), "B": np.array(b), "C": np.array([0.0, c2, c3, c4, c5, 1.0, 1.0]),
            "E": np.array(e), "P": np.array(p)}


def _dop853() -> dict:
    raw = json.loads((resources.files("underwalk") / "data" / "dop853.json").read_text())
    return {k: np.ascontiguousarray(v, dtype=np.float64) for k, v in raw.items() if k != "source"}


#: Dormand-Prince 5(4): A (6, 5), B (6,), C (7,: the stages' and the solution's times), E (7,), P (7, 4)
DP5 = _dp5()
#: Dormand-Prince 8(5,3): A (12, 12), B (12,), C (12,), E3 and E5 (13,), A_EXTRA (3, 16), C_EXTRA (3,), D (4, 16)
DOP853 = _dop853()

_DECORATOR = '@njit(cache=True, error_model="numpy", _nrt=_REFCOUNTS, **COMPILED_ONLY)'


def _sum(coefs, rows) -> str:
    """``c0 * K[0, i] + c2 * K[2, i] + ...`` over the nonzero coefficients, in the table's order."""
    terms = [f"{float(c)!r} * K[{j}, i]" for j, c in zip(rows, coefs) if c != 0.0]
    return " + ".join(terms)


def _stage_loop(tab, dp5_first_stage: bool, solution_note: str = "") -> list[str]:
    """The stage loop both trial steps share: stage s (0 .. S, S = len(B)) forms its state, the closed
    loop is evaluated there into K[s]; stage S is the solution xn (first same as last).

    ``dp5_first_stage``: DP5's stage 1 keeps the association its code always had, x + (hs a21) k0.
    """
    A, B, C = tab["A"], tab["B"], tab["C"]
    S = len(B)
    out = ["    m = 2 * N",
           "    rmin = math.inf",
           "    rsum = 0.0",
           "    single = hs == 0.0",
           f"    for s in range(0 if single else 1, {S + 1}):",
           "        if s == 0:",
           "            for i in range(m):",
           "                xs[i] = x[i]",
           "            ts = t"]
    for s in range(1, S):
        term = (f"hs * {float(A[1, 0])!r} * K[0, i]" if s == 1 and dp5_first_stage
                else f"hs * ({_sum(A[s, :s], range(s))})")
        out += [f"        elif s == {s}:",
                "            for i in range(m):",
                f"                xs[i] = x[i] + {term}",
                f"            ts = t + {float(C[s])!r} * hs"]
    out += ["        else:" + solution_note,
            "            for i in range(m):",
            f"                xn[i] = x[i] + hs * ({_sum(B, range(S))})",
            "            ts = t + hs",
            f"        r = rhs(ts, xn if s == {S} else xs, pp, same, act, cd, ws, D, h, L, f, acc, tau, K[s])",
            "        if single:",
            "            return r, math.isfinite(r), 0.0",
            "        rmin = min(rmin, abs(r))",
            "        rsum += r"]
    return out


def _dp5_source() -> str:
    E = DP5["E"]
    out = [_DECORATOR,
           "def _try_dp5(t, x, hs, K, xs, xn, rtol, atol, pp, same, act, cd, ws, D, h, L, f, acc, tau):",
           '    """One Dormand-Prince 5(4) trial step: xn, K[1..6]; returns (min |health|, health finite, error norm).',
           "",
           "    Written out from underwalk.hybrid._butcher.DP5 (its trial_steps_source). Stage s = 6 evaluates at",
           "    xn (first same as last).",
           "",
           "    ``hs == 0``: evaluate the closed loop once, at (t, x), into K[0], and return (health, finite, 0)",
           "    (:func:`_eval`). A step is never 0 (the integrator stops below ``min_step`` > 0), and the sentinel",
           "    keeps one signature (a flag argument, a constant at each call site, made numba compile the",
           "    function once per value). The stage loop holds the build's only inlined copy of the closed loop:",
           "    every other evaluation of a DP5 build comes here (each copy cost the cold build 4-5 s).",
           '    """']
    out += _stage_loop(DP5, dp5_first_stage=True)
    out += ["    enorm = 0.0",
            "    finite = True",
            "    for i in range(m):",
            f"        err = hs * ({_sum(E, range(7))})",
            "        sc = atol + max(abs(x[i]), abs(xn[i])) * rtol",
            "        enorm += (err / sc) ** 2",
            "        if not math.isfinite(xn[i]) or not math.isfinite(K[6, i]):",
            "            finite = False",
            "    enorm = math.sqrt(enorm / m) if finite else math.inf",
            "    return rmin, math.isfinite(rsum), enorm"]
    return "\n".join(out)


def _dop853_source() -> str:
    E5, E3 = DOP853["E5"], DOP853["E3"]
    out = [_DECORATOR,
           "def _try_dop853(t, x, hs, K, xs, xn, rtol, atol, pp, same, act, cd, ws, D, h, L, f, acc, tau):",
           '    """One DOP853 trial step: xn, K[1..12]; returns (min |health|, health finite, error norm).',
           "",
           "    Written out from underwalk.hybrid._butcher.DOP853 (its trial_steps_source). The error norm is",
           "    scipy's: the 5th- and 3rd-order estimates combined as |h| e5^2 / sqrt((e5^2 + 0.01 e3^2) m).",
           "    ``hs == 0``: one evaluation, as :func:`_try_dp5`'s.",
           '    """']
    out += _stage_loop(DOP853, dp5_first_stage=False,
                       solution_note="   # the solution, and its derivative (first same as last)")
    out += ["    e5 = 0.0",
            "    e3 = 0.0",
            "    finite = True",
            "    for i in range(m):",
            "        sc = atol + max(abs(x[i]), abs(xn[i])) * rtol",
            f"        a5 = {_sum(E5, range(13))}",
            f"        a3 = {_sum(E3, range(13))}",
            "        e5 += (a5 / sc) ** 2",
            "        e3 += (a3 / sc) ** 2",
            "        if not math.isfinite(xn[i]) or not math.isfinite(K[12, i]):",
            "            finite = False",
            "    if not finite:",
            "        enorm = math.inf",
            "    elif e5 == 0.0 and e3 == 0.0:",
            "        enorm = 0.0",
            "    else:",
            "        enorm = hs * e5 / math.sqrt((e5 + 0.01 * e3) * m)",
            "    return rmin, math.isfinite(rsum), enorm"]
    return "\n".join(out)


@functools.lru_cache(maxsize=1)
def trial_steps_source() -> str:
    """Python source of ``_try_dp5`` and ``_try_dop853`` (numba functions of the integrator template).

    Written once per process (every simulator's construction asks for it: 0.3 ms to write).
    """
    return _dp5_source() + "\n\n\n" + _dop853_source() + "\n"
