"""Bounds on everything a user can make huge, and how to raise them deliberately.

Every size a user controls (runs in a sweep, ``--repeat``, points of a
constraint, polynomial degree, links, input file size) and every loop a run
can spend time in (integrator steps) has a bound here. Going past a bound is
an error (for the step bound of a running simulation: the status
``step_limit``) whose message names the bound and the environment variable
that raises it, e.g.::

    UNDERWALK_MAX_SWEEP_RUNS=50000 underwalk sweep ...

The bounds are generous for the thesis's work (the reproduction has 80 runs of
at most a few thousand steps, constraints of at most 7 points and degree 6, a
4-link robot) and small enough that a mistyped value (``0:1:1e-300``,
``--repeat 1000000000000``) ends at once instead of hanging. docs/limits.md
lists them.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from .errors import ConfigError, ParameterError

__all__ = ["Limit", "LIMITS", "get", "check", "describe"]


@dataclass(frozen=True)
class Limit:
    """One bound: its default, the environment variable that overrides it, and what it bounds."""

    name: str
    default: float
    env: str
    meaning: str
    integer: bool = True


LIMITS: dict[str, Limit] = {lim.name: lim for lim in (
    # a study of a few minutes at the batch's rate (thousands of steps per second); its points are held in memory
    Limit("sweep_runs", 1_000_000, "UNDERWALK_MAX_SWEEP_RUNS", "runs in one sweep, the product of its value lists"),
    Limit("repeat", 10_000, "UNDERWALK_MAX_REPEAT", "timed repetitions of simulate --repeat"),
    Limit("knots", 64, "UNDERWALK_MAX_KNOTS",
          "points of a Lagrange or spline constraint, control points of a Bezier constraint"),
    Limit("degree", 20, "UNDERWALK_MAX_DEGREE", "degree of a polynomial or Bezier constraint"),
    Limit("knee_degree", 8, "UNDERWALK_MAX_KNEE_DEGREE",
          "degree of the embedding's knee polynomials; 4 to 8 give a controller, 9 to 16 fail at once in the"
          " reference's shooting, 20 runs its shooting ODE for many minutes"),
    Limit("links", 12, "UNDERWALK_MAX_LINKS",
          "links of a robot (parts file, planar_chain, derived and generated model)"),
    Limit("parts", 1_000, "UNDERWALK_MAX_PARTS", "parts in one segment of a parts file"),
    Limit("file_bytes", 1 << 20, "UNDERWALK_MAX_FILE_BYTES", "size of a scenario or parts file [bytes]"),
    Limit("steps", 200_000, "UNDERWALK_MAX_STEPS",
          "integrator steps of one run (also t_max / max_step, checked before the run)"),
    Limit("gain", 1e9, "UNDERWALK_MAX_GAIN",
          "error-dynamics gains k1 [1/s^2] and k2 [1/s], also omega^2 and knee_omega^2: poles faster than"
          " an explicit integrator can follow within a step", integer=False),
)}


def get(name: str) -> float:
    """The bound ``name`` (:data:`LIMITS`), from its environment variable if set.

    Raises
    ------
    ConfigError
        The environment variable is set but not a positive number.
    """
    lim = LIMITS[name]
    text = os.environ.get(lim.env)
    if text is None or not text.strip():
        return lim.default
    try:
        v = int(text) if lim.integer else float(text)
    except ValueError:
        raise ConfigError(f"${lim.env} = {text!r}: must be a positive {'integer' if lim.integer else 'number'}"
                          f" (the bound on {lim.meaning})") from None
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"${lim.env} = {text!r}: must be a positive number (the bound on {lim.meaning})")
    return v


def check(name: str, value: float, what: str) -> None:
    """Raise ParameterError if ``value`` exceeds the bound ``name``; the message says how to raise it.

    Parameters
    ----------
    name : str
        A key of :data:`LIMITS`.
    value : float
        The size asked for (a count, a degree, a gain, ...).
    what : str
        The value and where it came from, e.g. ``"--repeat = 1000000000000"``; the
        message is ``WHAT is above the bound NAME = BOUND (meaning); to go further ...``.
    """
    bound = get(name)
    if value > bound:
        lim = LIMITS[name]
        raise ParameterError(f"{what} is above the bound {name} = {bound:g} ({lim.meaning}); to go further on"
                             f" purpose set {lim.env}=N (docs/limits.md)")


def describe() -> str:
    """A table of the bounds in force (name, value, environment variable, meaning)."""
    rows = [f"{'bound':12s} {'value':>10s}  {'environment variable':26s} what it bounds"]
    for lim in LIMITS.values():
        v = get(lim.name)
        shown = f"{int(v):>10d}" if lim.integer else f"{v:>10g}"
        rows.append(f"{lim.name:12s} {shown}  {lim.env:26s} {lim.meaning}")
    return "\n".join(rows)
