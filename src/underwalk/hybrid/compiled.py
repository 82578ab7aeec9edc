"""Build (and cache) the compiled continuous phase for one model structure and controller kind.

The module's source is the controller's template followed by
``_integrator_template.py`` (its trial steps written out from the Butcher tableaus,
:mod:`underwalk.hybrid._butcher`), behind an import of the model's generated kernels
and of the constraint evaluator (:func:`underwalk.model.codegen.templated_module`),
written to the code cache under a name hashing all of them; numba caches the
machine code beside it. One module per (model structure, controller template).

What depends on the model alone (the guards, the event location on the dense output,
the plant's own solve: ``_guards_template.py``) is a module of its own, one per model
structure, which every phase module of that model imports: a second controller on a
model loads it from numba's cache instead of compiling it again.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..control.base import TEMPLATE_IMPORTS
from ..model.codegen import templated_module
from . import _butcher

__all__ = ["phase_module", "guards_module", "announce_batch_compile", "INTEGRATOR_TEMPLATE", "GUARDS_TEMPLATE"]

_HERE = Path(__file__).resolve().parent
INTEGRATOR_TEMPLATE = _HERE / "_integrator_template.py"
GUARDS_TEMPLATE = _HERE / "_guards_template.py"
_IMPORTS = TEMPLATE_IMPORTS
_GUARD_IMPORTS = "N, foot_state, joint_point, forward_dynamics_into"
_SEEN: set = set()
_SEEN_BATCH: set = set()


def phase_module(model, controller):
    """The compiled phase module for ``model``'s structure and ``controller``'s template."""
    # a controller may bring several template files (``templates``, concatenated in order, the last
    # one providing the plug-in interface), e.g. its own compiled kernels and then the plug-in
    templates = controller.all_templates()
    key = (model.kernel_path.stem, tuple(str(t) for t in templates))
    guards = guards_module(model)
    mod = templated_module(model, templates + (INTEGRATOR_TEMPLATE,), "underwalk_hyb", _IMPORTS,
                           extra_sources=(_HERE.parent / "constraints" / "_compiled.py", _HERE / "_metrics.py",
                                          _HERE / "_butcher.py", _HERE.parent / "data" / "dop853.json"),
                           fill={"# @@TRIAL_STEPS@@": _butcher.trial_steps_source(),
                                 "# @@GUARDS@@": f"from {guards.__name__} import ({', '.join(guards.__all__)})"})
    if key not in _SEEN and sys.stderr.isatty() and not _machine_code_cached(mod):
        # said on a terminal only: scripts and tests read stderr for messages of their own
        print(f"underwalk: compiling the simulator for {model.name} / {controller.name} (once, 10-30 s;"
              " later runs load it from the cache)", file=sys.stderr, flush=True)
    _SEEN.add(key)
    return mod


def guards_module(model):
    """The compiled guards module of ``model``'s structure (``_guards_template.py``; its name hashes the
    model's kernels and the template's text, so the phase modules that import it change with it)."""
    return templated_module(model, GUARDS_TEMPLATE, "underwalk_grd", _GUARD_IMPORTS,
                            extra_sources=(_HERE / "_butcher.py", _HERE.parent / "data" / "dop853.json"))


def announce_batch_compile(mod, integrator: str, stream=None) -> bool:
    """Say once per process, on a terminal, that the batch simulator of phase module ``mod`` for
    ``integrator`` ("DP5" or "DOP853") is about to be compiled (its numba cache holds no index for it yet);
    returns whether it said so. A first batch compiles 4-10 s beyond the single-run simulator, and a sweep's
    progress bar would stand still meanwhile."""
    stream = sys.stderr if stream is None else stream
    key = (mod.__name__, integrator)
    if key in _SEEN_BATCH or not stream.isatty():
        return False
    _SEEN_BATCH.add(key)
    cache = Path(mod.__file__).parent / "__pycache__"
    if any(cache.glob(f"{mod.__name__}.simulate_batch_{integrator.lower()}-*.nbi")):
        return False
    print(f"underwalk: compiling the batch simulator ({integrator}; once, 4-10 s; later runs load it from the"
          " cache)", file=stream, flush=True)
    return True


def _machine_code_cached(mod) -> bool:
    """Whether numba's on-disk cache beside the module holds an integrator's machine code (DP5's or
    DOP853's ``simulate``; each has an index of its own)."""
    cache = Path(mod.__file__).parent / "__pycache__"
    return any(cache.glob(f"{mod.__name__}.simulate_d*-*.nbi"))
