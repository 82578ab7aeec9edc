"""Checks of a constraint set on a robot, before any simulation.

:func:`check` follows the constrained motion ``q(q1) = posture(q1)`` over a
step ``q1_start -> q1_end`` and reports what would spoil a simulation:

* **Domain**: the step must lie in the set's domain (else some constraint
  extrapolates).
* **Swing-foot clearance**: the height of the swing foot along the motion.
  Before the foot is ``strike_distance`` ahead of the stance foot it must
  stay above the ground; the thesis found its simple Lagrange set (4.28)-(4.30)
  putting the foot under the ground in mid-step only by animation
  (figure 4.19). Every ``q1`` interval with the foot below the ground is
  listed, marked whether it starts before the strike region.
* **Decoupling term**: ``d11 + d1a . Phi'`` (row of the phase coordinate of
  the mass matrix, ``d1a`` at the actuated columns), the denominator of the
  thesis's (4.9). Where it vanishes the controller is singular; its sign
  changes are bracketed on the grid and refined with
  :func:`scipy.optimize.brentq`.

Resolution: features narrower than the grid spacing
``(q1_end - q1_start) / (samples - 1)`` can be missed; raise ``samples``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import finite_float
from ..errors import ParameterError, ShapeError
from .cset import ConstraintSet

__all__ = ["check", "CheckReport", "GroundPenetration"]

_XTOL = 1e-12   # [rad] root and minimum refinement tolerance


@dataclass(frozen=True)
class GroundPenetration:
    """One ``q1`` interval where the swing foot is below the ground (``y < 0``).

    Attributes
    ----------
    q1_enter, q1_exit : float
        Interval ends [rad] (the step's ends if it starts or ends below).
    x_enter, x_exit : float
        Swing-foot ``x`` at those ends [m].
    depth : float
        Largest depth ``-y`` inside [m], > 0.
    q1_deepest, x_deepest : float
        Where [rad, m].
    before_strike : bool
        Whether the interval begins with the foot less than ``strike_distance``
        ahead of the stance foot (a scuff, not the foot strike).
    """

    q1_enter: float
    q1_exit: float
    x_enter: float
    x_exit: float
    depth: float
    q1_deepest: float
    x_deepest: float
    before_strike: bool

    def describe(self) -> str:
        kind = "before the strike region (scuff)" if self.before_strike else "in the strike region"
        return (f"q1 in [{self.q1_enter:.4f}, {self.q1_exit:.4f}] rad (foot x {self.x_enter:+.4f} .. "
                f"{self.x_exit:+.4f} m), deepest {self.depth * 1e3:.2f} mm at q1 = {self.q1_deepest:.4f} "
                f"(x = {self.x_deepest:+.4f} m), {kind}")


@dataclass(frozen=True, eq=False)
class CheckReport:
    """What :func:`check` found; :meth:`summary` prints it.

    Attributes
    ----------
    model_name, set_name : str
    q1_start, q1_end : float
        The checked step [rad].
    domain : tuple of float
        The constraint set's domain [rad].
    in_domain : bool
        ``[q1_start, q1_end]`` lies in ``domain``.
    strike_distance : float
        [m]: the foot counts as reaching the strike region once ``x >= strike_distance``.
    q1 : ndarray, shape (N,)
        The sampling grid [rad].
    foot : ndarray, shape (2, N)
        Swing-foot position ``(x, y)`` along the motion [m].
    min_clearance : float
        Minimum foot height over the samples with ``x < strike_distance``
        (refined between samples) [m]; negative = below the ground; ``nan``
        if the foot never is behind the strike region.
    min_clearance_q1, min_clearance_x : float
        Where [rad, m].
    max_height, max_height_q1 : float
        Highest foot point of the motion [m] and where [rad].
    below_ground : tuple of GroundPenetration
        Every interval with the foot below the ground, in ``q1`` order.
    decoupling : ndarray, shape (N,)
        ``d11 + d1a . Phi'`` along the motion [kg m^2] (denominator of 4.9).
    min_abs_decoupling, min_abs_decoupling_q1 : float
        Its smallest magnitude [kg m^2] and where [rad].
    decoupling_sign_changes : tuple of float
        The ``q1`` values where it changes sign [rad] (brentq, ``xtol = 1e-12``).
    """

    model_name: str
    set_name: str
    q1_start: float
    q1_end: float
    domain: tuple[float, float]
    in_domain: bool
    strike_distance: float
    q1: np.ndarray
    foot: np.ndarray
    min_clearance: float
    min_clearance_q1: float
    min_clearance_x: float
    max_height: float
    max_height_q1: float
    below_ground: tuple[GroundPenetration, ...]
    decoupling: np.ndarray
    min_abs_decoupling: float
    min_abs_decoupling_q1: float
    decoupling_sign_changes: tuple[float, ...]

    @property
    def scuffs(self) -> tuple[GroundPenetration, ...]:
        """The below-ground intervals that begin before the strike region."""
        return tuple(p for p in self.below_ground if p.before_strike)

    @property
    def problems(self) -> tuple[str, ...]:
        """One sentence per problem found, each saying what to try."""
        out = []
        if not self.in_domain:
            out.append(f"the step q1 in [{self.q1_start:.6g}, {self.q1_end:.6g}] leaves the set's domain "
                       f"[{self.domain[0]:.6g}, {self.domain[1]:.6g}]: some constraint extrapolates; "
                       f"shorten the step or extend the constraints")
        for p in self.scuffs:
            out.append(f"swing foot below the ground before the strike region, {p.describe()}: "
                       f"raise the swing foot there (e.g. more swing-knee flexion in mid-step)")
        if self.decoupling_sign_changes:
            roots = ", ".join(f"{r:.6g}" for r in self.decoupling_sign_changes)
            out.append(f"the decoupling term d11 + d1a.Phi' changes sign at q1 = {roots}: the controller (4.9) "
                       f"is singular there; change Phi' (e.g. a flatter hip constraint)")
        return tuple(out)

    @property
    def ok(self) -> bool:
        """No problem found (see :attr:`problems`)."""
        return not self.problems

    def summary(self) -> str:
        """Readable multi-line text of the findings."""
        x, y = self.foot
        lines = [f"check of {self.set_name!r} on {self.model_name}, q1 from {self.q1_start:.6g} to "
                 f"{self.q1_end:.6g} rad ({self.q1.size} samples)"]
        lo, hi = self.domain
        lines.append(f"  domain [{lo:.6g}, {hi:.6g}] rad: " + ("contains the step" if self.in_domain
                                                            else "does NOT contain the step"))
        lines.append(f"  swing foot: starts at x = {x[0]:+.4f} m, y = {y[0] * 1e3:+.2f} mm; ends at "
                     f"x = {x[-1]:+.4f} m, y = {y[-1] * 1e3:+.2f} mm; highest {self.max_height * 1e3:.2f} mm "
                     f"at q1 = {self.max_height_q1:.4f}")
        if math.isnan(self.min_clearance):
            lines.append(f"  clearance before the strike region (x < {self.strike_distance:g} m): "
                         f"the foot is never behind it")
        else:
            lines.append(f"  clearance before the strike region (x < {self.strike_distance:g} m): min "
                         f"{self.min_clearance * 1e3:+.2f} mm at q1 = {self.min_clearance_q1:.4f} "
                         f"(x = {self.min_clearance_x:+.4f} m)")
        if self.below_ground:
            for p in self.below_ground:
                lines.append(f"  below ground: {p.describe()}")
        else:
            lines.append("  below ground: never")
        sc = ("changes sign at q1 = " + ", ".join(f"{r:.6g}" for r in self.decoupling_sign_changes)
              if self.decoupling_sign_changes else "no sign change")
        lines.append(f"  decoupling d11 + d1a.Phi' (4.9): min |.| = {self.min_abs_decoupling:.5g} kg m^2 at "
                     f"q1 = {self.min_abs_decoupling_q1:.4f}; {sc}")
        probs = self.problems
        lines.append("  problems: none" if not probs else "  problems:")
        lines.extend(f"    - {p}" for p in probs)
        return "\n".join(lines)


_scalar = finite_float


def check(model, cset: ConstraintSet, q1_start: float, q1_end: float, strike_distance: float = 0.05,
          samples: int = 401) -> CheckReport:
    """Check a constraint set on a robot along the constrained step, without simulating.

    Parameters
    ----------
    model : Model
        E.g. :func:`underwalk.robots.four_link_ctu` (uses ``foot_position``
        and ``mass_matrix``); ``model.n`` must equal ``cset.n``.
    cset : ConstraintSet
    q1_start, q1_end : float
        The step's phase range [rad], ``q1_start < q1_end``.
    strike_distance : float
        [m] How far ahead of the stance foot (``x``) the swing foot must be
        before touching the ground counts as the foot strike, not a scuff.
    samples : int
        Grid points over ``[q1_start, q1_end]`` (>= 3); extrema and roots are
        refined between them.

    Returns
    -------
    CheckReport

    Raises
    ------
    ShapeError
        ``model`` and ``cset`` have different numbers of coordinates.
    ParameterError
        Bad ``q1_start``, ``q1_end``, ``strike_distance`` or ``samples``.
    """
    from scipy.optimize import brentq, minimize_scalar

    if not isinstance(cset, ConstraintSet):
        raise ParameterError(f"cset = {cset!r}: must be a ConstraintSet")
    if model.n != cset.n:
        raise ShapeError(f"model {model.name!r} has {model.n} coordinates but constraint set "
                         f"{cset.name!r} has {cset.n}")
    a = _scalar(q1_start, "q1_start")
    b = _scalar(q1_end, "q1_end")
    if not a < b:
        raise ParameterError(f"q1_start = {a!r}, q1_end = {b!r}: needs q1_start < q1_end")
    strike = _scalar(strike_distance, "strike_distance")
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 3:
        raise ParameterError(f"samples = {samples!r}: must be an int >= 3")

    lo, hi = cset.domain
    tol = 1e-12 * max(1.0, abs(a), abs(b))
    in_domain = bool(lo - tol <= a and b <= hi + tol)

    p, idx = cset.phase_index, list(cset.indices)

    def foot(s: float) -> np.ndarray:
        return model.foot_position(cset.posture(s))

    def height(s: float) -> float:
        return float(foot(s)[1])

    def foot_x(s: float) -> float:
        return float(foot(s)[0])

    def decoupling(s: float) -> float:
        D = model.mass_matrix(cset.posture(s))
        _, dphi, _ = cset.evaluate(s)
        return float(D[p, p] + D[p, idx] @ dphi)

    grid = np.linspace(a, b, int(samples))
    Q = cset.posture(grid)
    _, dPhi, _ = cset.evaluate(grid)
    F = model.foot_path(Q)
    dec = np.empty(grid.size)
    for j in range(grid.size):
        D = model.mass_matrix(Q[:, j])
        dec[j] = D[p, p] + D[p, idx] @ dPhi[:, j]
    x, y = F

    def refine_min(f, j: int) -> tuple[float, float]:
        """Minimum of f near grid point j (bounded Brent on the neighbouring cell pair)."""
        best = (float(f(grid[j])), float(grid[j]))
        if 0 < j < grid.size - 1:
            r = minimize_scalar(f, bounds=(grid[j - 1], grid[j + 1]), method="bounded",
                                options={"xatol": _XTOL})
            if r.success and r.fun < best[0]:
                best = (float(r.fun), float(r.x))
        return best

    # -------- clearance before the strike region
    pre = x < strike
    if np.any(pre):
        j = int(np.flatnonzero(pre)[np.argmin(y[pre])])
        cands = [(float(y[j]), float(grid[j]))]
        v, s = refine_min(height, j)
        if foot_x(s) < strike:
            cands.append((v, s))
        # the region's edges, where x crosses strike_distance
        for i in np.flatnonzero(pre[:-1] != pre[1:]):
            s = brentq(lambda t: foot_x(t) - strike, grid[i], grid[i + 1], xtol=_XTOL)
            cands.append((height(s), float(s)))
        min_clear, min_q1 = min(cands)
        min_x = foot_x(min_q1)
    else:
        min_clear = min_q1 = min_x = math.nan

    jmax = int(np.argmax(y))
    neg_h, max_q1 = refine_min(lambda t: -height(t), jmax)
    max_height = -neg_h

    # -------- below-ground intervals
    below = y < 0
    intervals = []
    j = 0
    while j < grid.size:
        if not below[j]:
            j += 1
            continue
        start = j
        while j + 1 < grid.size and below[j + 1]:
            j += 1
        end = j
        q_in = float(grid[0]) if start == 0 else float(brentq(height, grid[start - 1], grid[start], xtol=_XTOL))
        q_out = float(grid[-1]) if end == grid.size - 1 else float(brentq(height, grid[end], grid[end + 1],
                                                                           xtol=_XTOL))
        jd = start + int(np.argmin(y[start:end + 1]))
        d, qd = refine_min(height, jd)
        qd = min(max(qd, q_in), q_out)
        fin, fout, fd = foot(q_in), foot(q_out), foot(qd)
        intervals.append(GroundPenetration(
            q1_enter=q_in, q1_exit=q_out, x_enter=float(fin[0]), x_exit=float(fout[0]),
            depth=float(-min(d, y[jd])), q1_deepest=qd, x_deepest=float(fd[0]),
            before_strike=bool(fin[0] < strike),
        ))
        j += 1

    # -------- decoupling term
    sgn = np.sign(dec)
    roots = []
    for i in range(grid.size - 1):
        if sgn[i] == 0.0:
            roots.append(float(grid[i]))
        elif sgn[i] * sgn[i + 1] < 0:
            roots.append(float(brentq(decoupling, grid[i], grid[i + 1], xtol=_XTOL)))
    if sgn[-1] == 0.0:
        roots.append(float(grid[-1]))
    if roots:
        min_dec_q1 = roots[0]
        min_dec = abs(decoupling(min_dec_q1))
    else:
        jd = int(np.argmin(np.abs(dec)))
        min_dec, min_dec_q1 = refine_min(lambda t: abs(decoupling(t)), jd)

    return CheckReport(
        model_name=str(getattr(model, "name", type(model).__name__)), set_name=cset.name or "constraint set",
        q1_start=a, q1_end=b, domain=cset.domain, in_domain=in_domain, strike_distance=strike,
        q1=grid, foot=F, min_clearance=float(min_clear), min_clearance_q1=float(min_q1),
        min_clearance_x=float(min_x), max_height=float(max_height), max_height_q1=float(max_q1),
        below_ground=tuple(intervals), decoupling=dec, min_abs_decoupling=float(min_dec),
        min_abs_decoupling_q1=float(min_dec_q1), decoupling_sign_changes=tuple(roots),
    )
