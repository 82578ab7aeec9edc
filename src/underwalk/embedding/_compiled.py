"""Build (and cache) the compiled Acrobot-embedding kernels of one model structure (the reference's).

The same pattern as :mod:`underwalk.hybrid.compiled`
(:func:`underwalk.model.codegen.templated_module`): ``_kernel_template.py``
with an import of the model's generated kernels and of the constraint
evaluator prepended, cached under a name that hashes the model structure,
the template and the evaluator; numba caches the machine code beside it.
Used for the pseudo-passive reference (``reference_rhs``); the controller's
law runs in the hybrid simulator's module, where the same template is
concatenated with the plug-in ``_plugin_template.py``
(:class:`~underwalk.embedding.controller.EmbeddingController`).
"""

from __future__ import annotations

from pathlib import Path

from ..model.codegen import templated_module

__all__ = ["embedding_module"]

_HERE = Path(__file__).resolve().parent


def embedding_module(model):
    """The compiled embedding module for ``model``'s structure."""
    return templated_module(model, _HERE / "_kernel_template.py", "underwalk_embed",
                            "N, mass_bias_into, forward_dynamics_into",
                            extra_sources=(_HERE.parent / "constraints" / "_compiled.py",))
