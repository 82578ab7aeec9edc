"""Test-suite setup: helper modules on ``sys.path``, the Agg backend, and two worker processes by default.

Parallel runs (docs/testing.md): when pytest-xdist is installed (the ``test`` extra) and the command
names neither ``-n`` nor ``--dist``, a run of more than one test file uses two worker processes with
``--dist loadfile``: a file's tests stay in one process, so the kernels a file compiles and its
module-scoped fixtures are built once, and the two workers share the generated-code cache on disk
(``$UNDERWALK_CACHE_DIR``; writes there are atomic, numba's staleness stamp is a content hash).
Two, not one per core: CI has two cores, and each worker already runs numba's threads and, in the
cluster tests, Dask worker processes of its own. A single file (or test) runs in this process as
before, and so does a run with ``--pdb``, ``--trace`` or ``-s``; ``-n 0`` or ``-p no:xdist`` runs
everything in this process; ``-n N`` chooses N workers.
"""

import os
import sys
from pathlib import Path

import pytest

# the Pinocchio reference model is a test helper module beside the tests
sys.path.insert(0, str(Path(__file__).parent))
os.environ.setdefault("MPLBACKEND", "Agg")

#: worker processes of a default run (at most this many, and at most the usable cores)
DEFAULT_WORKERS = 2


def _usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:          # not Linux
        return os.cpu_count() or 1


def _one_file(args: list[str]) -> bool:
    """Whether the command's paths name test files (or tests in them) of one file only."""
    files = {a.split("::", 1)[0] for a in args if not a.startswith("-")}
    return len(files) == 1 and next(iter(files)).endswith(".py")


@pytest.hookimpl(tryfirst=True)
def pytest_cmdline_main(config):
    """Default to ``-n 2 --dist loadfile`` (see the module docstring); runs before pytest-xdist reads ``-n``."""
    opt = config.option
    if not config.pluginmanager.hasplugin("xdist") or hasattr(config, "workerinput"):
        return None                 # xdist absent or disabled (-p no:xdist), or this is a worker
    if getattr(opt, "numprocesses", None) is not None or getattr(opt, "dist", "no") != "no":
        return None                 # the developer chose (-n, --dist)
    if opt.usepdb or getattr(opt, "trace", False) or opt.capture == "no":
        return None                 # a debugger, or -s (output as it comes), needs this process
    if opt.collectonly or _one_file(config.args):
        return None
    n = min(DEFAULT_WORKERS, _usable_cores())
    if n >= 2:
        opt.numprocesses = n
        opt.dist = "loadfile"
    return None
