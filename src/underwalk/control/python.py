"""Controllers written in Python: the slow path, any callable ``fn(t, q, dq) -> tau``.

The integrator stays compiled; it calls back into Python once per right-hand-side
evaluation (numba object mode), which costs about a microsecond or more per call
instead of a fraction of one. For speed, write the controller as a template (see
``underwalk/control/_vc_template.py``) instead.
"""

from __future__ import annotations

import itertools
import math
import weakref

import numpy as np

from ..errors import ParameterError
from .base import HERE, Controller

__all__ = ["PythonController", "call_registered"]

_REGISTRY: dict[int, weakref.ref] = {}
_KEYS = itertools.count(1)


def call_registered(key: int, t: float, x, tau) -> float:
    """Called from compiled code: fill ``tau`` from the registered Python controller ``key``."""
    ctrl = _REGISTRY[key]()
    n = ctrl.model.n
    out = np.asarray(ctrl.fn(t, x[:n].copy(), x[n:].copy()), dtype=np.float64).reshape(-1)
    if out.shape != tau.shape:
        ctrl.error = (f"{ctrl.name}: returned {out.shape[0]} torques at t = {t:.6g} s,"
                      f" the robot has {tau.shape[0]} actuated joints")
        tau[:] = math.nan
        return math.nan
    tau[:] = out
    return 1.0 if all(map(math.isfinite, out.tolist())) else math.nan


class PythonController(Controller):
    """A controller given as a Python callable.

    Parameters
    ----------
    model : Model
        The plant it drives (its structure fixes the compiled integrator).
    fn : callable
        ``fn(t, q, dq) -> tau``: t [s], q, dq (n,) robot coordinates, tau (m,) [N m].
        A non-finite torque ends a simulation as ``diverged``.
    name : str
    """

    template = HERE / "_python_template.py"

    def __init__(self, model, fn, name: str = ""):
        if not callable(fn):
            raise ParameterError(f"fn = {fn!r}: must be callable as fn(t, q, dq) -> tau")
        self.model = model
        self.fn = fn
        self.name = name or getattr(fn, "__name__", "python controller")
        self.error = ""
        self.key = next(_KEYS)
        _REGISTRY[self.key] = weakref.ref(self)
        weakref.finalize(self, _REGISTRY.pop, self.key, None)

    def data(self, plant) -> tuple:
        return (np.array([self.key], dtype=np.int64),)

    def reuses_plant(self, plant) -> bool:
        return False

    def __call__(self, t: float, q, dq) -> np.ndarray:
        return np.asarray(self.fn(float(t), np.asarray(q, float), np.asarray(dq, float)), dtype=np.float64)
