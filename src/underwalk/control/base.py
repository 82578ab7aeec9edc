"""The controller interface: what the hybrid simulator needs from a controller plug-in.

A controller is a Python object with a compiled core. The simulator never calls
Python per step for the built-in controllers: each controller names a template
(``template``, a numba source file under ``underwalk/control/``) that the hybrid
simulator compiles together with its integrator, and packs its data into a tuple
of arrays (:meth:`Controller.data`) that the compiled code receives. The same
compiled ``control`` function answers :meth:`Controller.__call__`, so the torques
a user computes outside the simulator (for export to a robot, or a test) are
bit-for-bit the simulator's.

The template interface (``underwalk/control/_vc_template.py`` documents it):
``REUSES_MODEL``, ``make_work(cd)``, ``n_outputs(cd)``,
``control(t, x, cd, ws, D, h, tau) -> r`` and ``outputs(t, x, cd, ws, y, dy) -> den``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ShapeError
from ..model.dynamics import _vec

__all__ = ["Controller"]

HERE = Path(__file__).resolve().parent
#: what a plug-in template may use from the model's generated module (imported in the template's header)
TEMPLATE_IMPORTS = ("N, mass_bias_into, forward_dynamics_into, plant_solve_into, foot_position, foot_velocity,"
                    " joint_positions, foot_state, joint_point, ACTUATED, MOTOR_IDENTITY, MOTOR_S, MOTOR_INV")


class Controller:
    """Base class of controller plug-ins.

    Subclasses set :attr:`template`, :attr:`model` (the model the controller
    computes with; its structure must be the plant's), :attr:`name`, and
    implement :meth:`data` and :attr:`output_names`.

    Calling a controller, ``controller(t, q, dq) -> tau``, gives the motor torques
    of the actuated joints [N m] at one state (robot coordinates).
    """

    template: Path
    #: optional: several template files concatenated in order before the integrator (the last one
    #: provides the plug-in interface; earlier ones, e.g. the controller's own kernels, it may call)
    templates: tuple = ()
    model = None
    name: str = "controller"

    def data(self, plant) -> tuple:
        """The controller's packed data for the compiled core (a tuple of arrays)."""
        raise NotImplementedError

    @property
    def output_names(self) -> list[str]:
        """Names of the controlled outputs (empty when the controller has none)."""
        return []

    def reuses_plant(self, plant) -> bool:
        """Whether the plant may reuse the controller's D(q), h(q, dq) (same parameters)."""
        return self.model is not None and bool(np.array_equal(self.model.p, plant.p))

    def compile_error(self, exc: Exception) -> Exception | None:
        """The error to raise when numba cannot compile this controller's template with the integrator
        (None: re-raise numba's own; the built-in templates are tested and a failure there is a bug)."""
        return None

    def all_templates(self) -> tuple:
        """The template files of this controller, in order (the last provides the plug-in interface)."""
        return tuple(self.templates or (self.template,))

    def _module(self):
        """The controller alone, compiled (the simulator compiles the same source with its integrator)."""
        from ..model.codegen import templated_module

        return templated_module(self.model, self.all_templates(), "underwalk_ctl", TEMPLATE_IMPORTS,
                                extra_sources=(HERE.parent / "constraints" / "_compiled.py",))

    def __call__(self, t: float, q, dq) -> np.ndarray:
        """Torques ``tau`` (m,) [N m] at time ``t`` [s] and state ``(q, dq)`` (robot coordinates)."""
        out = self.evaluate(t, q, dq)
        return out[0]

    def evaluate(self, t: float, q, dq):
        """``(tau, health, outputs, output_rates, decoupling)`` at one state.

        ``health`` is the number the simulator compares with ``singular_tol``
        (the decoupling term divided by D_uu for virtual constraints).
        """
        model = self.model
        if model is None:
            raise ShapeError(f"{self.name}: this controller has no model to evaluate with")
        x = np.concatenate([_vec(q, model.n, "q"), _vec(dq, model.n, "dq")])
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise ShapeError(f"t = {t!r}: must be a number") from None
        mod = self._module()
        cd = self._data_cached(model)
        ws = mod.make_work(cd)
        n = model.n
        D = np.empty((n, n))
        h = np.empty(n)
        tau = np.empty(model.m)
        r = mod.control(t, x, cd, ws, D, h, tau)
        k = mod.n_outputs(cd)
        y = np.empty(k)
        dy = np.empty(k)
        den = mod.outputs(t, x, cd, ws, y, dy)
        return tau, float(r), y, dy, float(den)

    def _data_cached(self, plant):
        cache = self.__dict__.setdefault("_data_cache", {})
        key = id(plant)
        if key not in cache:
            cache[key] = (plant, self.data(plant))
        return cache[key][1]
