"""A compiled controller of your own: a template file plus its data.

Write a numba source file with the plug-in interface (documented at the top of
``underwalk/control/_vc_template.py``): ``REUSES_MODEL``, ``make_work(cd)``,
``n_outputs(cd)``, ``control(t, x, cd, ws, D, h, tau) -> r`` and
``outputs(t, x, cd, ws, y, dy) -> den``, and optionally ``REFCOUNT_FREE = True``
where those functions are ``inline="always"``, allocate nothing and use no object
mode (the simulator's hot path then runs without reference counting: faster,
docs/benchmarks.md; leave it out otherwise). The file may use the model's generated
kernels (``N``, ``mass_bias_into``, ``forward_dynamics_into``, ``foot_state``,
...) and ``eval_packed``, which its header imports. The hybrid simulator compiles
it with its integrator, so no Python runs per step; ``controller(t, q, dq)``
compiles it alone.

Example (a PD controller holding the actuated joints at set points)::

    # my_pd.py
    import numpy as np
    from numba import njit
    REUSES_MODEL = False
    @njit(cache=True)
    def make_work(cd): return (np.empty(1),)
    @njit(cache=True)
    def n_outputs(cd): return 0
    @njit(cache=True)
    def control(t, x, cd, ws, D, h, tau):
        idx, ref, kp, kd = cd
        for a in range(idx.shape[0]):
            tau[a] = kp[0] * (ref[a] - x[idx[a]]) - kd[0] * x[N + idx[a]]
        return 1.0
    @njit(cache=True)
    def outputs(t, x, cd, ws, y, dy): return np.nan

    ctrl = TemplateController(robot, "my_pd.py", (idx, ref, np.array([50.0]), np.array([5.0])))
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import ConfigError, ParameterError
from .base import Controller

__all__ = ["TemplateController"]


class TemplateController(Controller):
    """A controller plug-in from a user's template file.

    Parameters
    ----------
    model : Model
        The model the controller computes with (its structure is the plant's).
    template : str or Path
        The numba source file with the plug-in interface.
    data : tuple of arrays
        ``cd``, passed to every function of the template (read-only there).
    reuses_model : bool
        Whether ``control`` leaves this model's ``D``, ``h`` in ``D``, ``h`` (then
        the plant reuses them when its parameters are the model's); must match the
        template's ``REUSES_MODEL``.
    name : str
    """

    def __init__(self, model, template, data: tuple, *, reuses_model: bool = False, name: str = ""):
        path = Path(template)
        if not path.is_file():
            raise ParameterError(f"template = {str(template)!r}: no such file")
        text = path.read_text()
        for fn in ("make_work", "n_outputs", "control", "outputs"):
            if f"def {fn}(" not in text:
                raise ParameterError(f"template {path}: defines no {fn}() (the plug-in interface:"
                                     " underwalk/control/_vc_template.py)")
        if "REUSES_MODEL" not in text:
            raise ParameterError(f"template {path}: sets no REUSES_MODEL")
        if not isinstance(data, tuple) or not all(isinstance(a, np.ndarray) for a in data):
            raise ParameterError("data: a tuple of numpy arrays (the controller data cd)")
        self.model = model
        self.template = path.resolve()
        self._data = data
        self._reuses = bool(reuses_model)
        self.name = name or path.stem

    def data(self, plant) -> tuple:
        return self._data

    def compile_error(self, exc: Exception) -> Exception:
        """numba's compile error for this template as one message naming the file (and what
        ``REFCOUNT_FREE`` forbids, when the template sets it)."""
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        why = "; ".join(lines[:3])
        why = why if len(why) <= 400 else why[:400] + " ..."
        hint = ""
        if re.search(r"^REFCOUNT_FREE\s*=\s*True", self.template.read_text(), re.M):
            hint = (" The template sets REFCOUNT_FREE = True: its functions are then compiled without"
                    " reference counting and may not allocate arrays (np.empty, ...) or use object mode;"
                    " allocate in make_work, or leave REFCOUNT_FREE out.")
        return ConfigError(f"template {self.template}: numba cannot compile it with the integrator: {why}.{hint}")

    def reuses_plant(self, plant) -> bool:
        return self._reuses and super().reuses_plant(plant)
