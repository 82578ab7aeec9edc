"""Actuators of a sampled-data loop: torque limits, a gear-motor model, and the held torque.

:class:`Actuator` turns the controller's commanded joint torques into the
motor torques the plant receives at a sample (saturation per joint, the limit
being the smaller of ``max_torque`` and the motor's ``G k_t i_max``), and says
what acts continuously between samples: the rotor inertia reflected through
the gearbox and the joint friction.

:class:`HeldTorque` is the controller plug-in the compiled phase integrates
between two samples (``underwalk/control/_held_template.py``): the motor torque
held constant (zero-order hold) minus the friction at the true velocity,

    tau_a = tau_hold_a - b_a dq_a - F_c,a tanh(dq_a / v_eps),

with ``(D(q) + diag_act(G^2 J_m)) ddq + h(q, dq) = B tau`` (Spong, Hutchinson,
Vidyasagar, Robot Modeling and Control, 2006, sec. 6.5: the reflected rotor
inertia of a geared joint motor, gyroscopic coupling neglected). The rotor
inertia enters the continuous phases only: the impact map
(:func:`underwalk.model.contact.impact`) uses the plant's D without it.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from .base import HERE, Controller
from .sensors import _per_joint

__all__ = ["Actuator", "HeldTorque"]


class Actuator:
    """Torque limits and a gear-motor model for ``m`` actuated joints (values: one, or one per joint).

    Parameters
    ----------
    m : int
        Number of actuated joints.
    max_torque : float or array (m,), optional
        Joint-side torque limit [N m] (None: none). RABBIT: 35 N m (Chevallereau et al. 2003).
    gear_ratio : float or array (m,), optional
        G (motor turns per joint turn) for the motor limit and the reflected inertia.
    torque_constant : float or array (m,), optional
        k_t [N m / A]; with ``max_current`` the limit ``G k_t i_max`` [N m].
    max_current : float or array (m,), optional
        i_max [A].
    rotor_inertia : float or array (m,), optional
        J_m [kg m^2] about the motor axis; ``G^2 J_m`` is added to D at the joint.
    viscous : float or array (m,)
        Joint-side viscous friction b [N m s/rad].
    coulomb : float or array (m,)
        Joint-side Coulomb friction F_c [N m] (smoothed: ``F_c tanh(dq / coulomb_velocity)``).
    coulomb_velocity : float
        v_eps [rad/s] of the smoothed Coulomb law (smaller: closer to sign(dq), stiffer ODE).
    """

    def __init__(self, m: int, *, max_torque=None, gear_ratio=None, torque_constant=None, max_current=None,
                 rotor_inertia=None, viscous=0.0, coulomb=0.0, coulomb_velocity: float = 0.01):
        if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < 0:
            raise ParameterError(f"m = {m!r}: the number of actuated joints, an int >= 0")
        self.m = int(m)
        self.max_torque = _per_joint(max_torque, m, "max_torque", lo=0.0, lo_open=True)
        self.gear_ratio = _per_joint(gear_ratio, m, "gear_ratio", lo=0.0, lo_open=True)
        self.torque_constant = _per_joint(torque_constant, m, "torque_constant", lo=0.0, lo_open=True)
        self.max_current = _per_joint(max_current, m, "max_current", lo=0.0, lo_open=True)
        self.rotor_inertia = _per_joint(rotor_inertia, m, "rotor_inertia")
        self.viscous = _per_joint(viscous, m, "viscous", allow_none=False)
        self.coulomb = _per_joint(coulomb, m, "coulomb", allow_none=False)
        if not (isinstance(coulomb_velocity, (int, float)) and not isinstance(coulomb_velocity, bool)
                and math.isfinite(coulomb_velocity) and coulomb_velocity > 0):
            raise ParameterError(f"coulomb_velocity = {coulomb_velocity!r} rad/s: must be finite and > 0")
        self.coulomb_velocity = float(coulomb_velocity)
        if self.max_current is not None and (self.torque_constant is None or self.gear_ratio is None):
            raise ParameterError("max_current needs torque_constant and gear_ratio (limit = G k_t i_max)")
        if self.rotor_inertia is not None and self.gear_ratio is None:
            raise ParameterError("rotor_inertia needs gear_ratio (reflected inertia G^2 J_m)")
        lim = np.full(m, math.inf)
        if self.max_torque is not None:
            lim = np.minimum(lim, self.max_torque)
        if self.max_current is not None:
            lim = np.minimum(lim, self.gear_ratio * self.torque_constant * self.max_current)
        self.limit = lim

    @property
    def reflected_inertia(self) -> np.ndarray:
        """``G^2 J_m`` (m,) [kg m^2] (zeros without a rotor)."""
        if self.rotor_inertia is None:
            return np.zeros(self.m)
        return self.gear_ratio ** 2 * self.rotor_inertia

    @property
    def ideal(self) -> bool:
        """True when the motor torque is the command and nothing acts between samples."""
        return (not np.any(np.isfinite(self.limit)) and not np.any(self.reflected_inertia)
                and not np.any(self.viscous) and not np.any(self.coulomb))

    def apply(self, tau_cmd) -> tuple[np.ndarray, np.ndarray]:
        """Motor torques ``clip(tau_cmd, -limit, limit)`` (m,) [N m] and which joints saturated (m,) bool."""
        tau = np.asarray(tau_cmd, dtype=np.float64)
        sat = np.abs(tau) > self.limit
        return np.clip(tau, -self.limit, self.limit), sat

    def describe(self) -> dict:
        """The settings, JSON-ready."""
        def lst(a):
            return None if a is None else [float(v) for v in a]

        return {"max_torque": lst(self.max_torque), "limit": [float(v) if math.isfinite(v) else None for v in self.limit],
                "gear_ratio": lst(self.gear_ratio), "torque_constant": lst(self.torque_constant),
                "max_current": lst(self.max_current), "rotor_inertia": lst(self.rotor_inertia),
                "reflected_inertia": lst(self.reflected_inertia), "viscous": lst(self.viscous),
                "coulomb": lst(self.coulomb), "coulomb_velocity": self.coulomb_velocity}


class HeldTorque(Controller):
    """The held motor torque plus the actuator's losses (see the module docstring).

    ``hold`` (m,) is written by the sampled loop before each interval; the
    compiled phase reads the same array (it is part of :meth:`data`).

    Parameters
    ----------
    plant : Model
    actuator : Actuator, optional
    """

    template = HERE / "_held_template.py"

    def __init__(self, plant, actuator: Actuator | None = None):
        actuator = actuator or Actuator(plant.m)
        if actuator.m != plant.m:
            raise ParameterError(f"the actuator has {actuator.m} joints, {plant.name} has {plant.m} actuated joints")
        self.model = plant
        self.actuator = actuator
        self.name = "held torque"
        self.hold = np.zeros(plant.m)
        self._cd = (self.hold, plant.p, np.ascontiguousarray(actuator.reflected_inertia, dtype=np.float64),
                    np.ascontiguousarray(actuator.viscous, dtype=np.float64),
                    np.ascontiguousarray(actuator.coulomb, dtype=np.float64),
                    np.array([actuator.coulomb_velocity]), np.array(plant.actuated_indices, dtype=np.int64))

    def data(self, plant) -> tuple:
        if plant is not self.model and not np.array_equal(plant.p, self.model.p):
            raise ParameterError("HeldTorque.data: built for another plant")
        return self._cd

    def reuses_plant(self, plant) -> bool:
        return True
