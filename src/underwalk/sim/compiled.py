"""Build (and cache) the compiled step simulator of one model structure.

The simulator's source is ``_kernel_template.py`` with an import of the
model's generated kernels and of the constraint evaluator prepended
(:func:`underwalk.model.codegen.templated_module`): written to the code
cache under a name that hashes the model structure, the template and the
evaluator, and imported; numba caches the machine code beside it.
"""

from __future__ import annotations

from pathlib import Path

from ..model.codegen import templated_module

__all__ = ["simulator_module"]

_HERE = Path(__file__).resolve().parent


def simulator_module(model):
    """The compiled simulator module for ``model``'s structure."""
    return templated_module(
        model, _HERE / "_kernel_template.py", "underwalk_sim",
        "N, mass_bias_into, forward_dynamics_into, foot_position, foot_velocity, joint_positions",
        extra_sources=(_HERE.parent / "constraints" / "_compiled.py",))
