"""The passive controller: zero torque at every actuated joint (passive walking)."""

from __future__ import annotations

from .base import HERE, Controller

__all__ = ["Passive"]


class Passive(Controller):
    """Zero torque. ``model`` is the plant it is used with (for calls outside a simulation)."""

    template = HERE / "_passive_template.py"

    def __init__(self, model):
        self.model = model
        self.name = "passive"

    def data(self, plant) -> tuple:
        return (plant.p,)

    def reuses_plant(self, plant) -> bool:
        return True
