"""Run a child process in an empty code cache that holds only the model's generated module (from the warm cache
``UNDERWALK_CACHE_DIR``, with numba's code of it), so that the child compiles the phase and nothing else."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path


def run_with_model_only(child: str, who: str) -> None:
    """Run the Python source ``child`` in a new process whose code cache is fresh but for the model's module."""
    src = os.environ.get("UNDERWALK_CACHE_DIR")
    if not src or not any(Path(src).glob("underwalk_gen_*.py")):
        sys.exit(f"{who}: set UNDERWALK_CACHE_DIR to a code cache that holds the model's module (run a thesis step)")
    with tempfile.TemporaryDirectory(prefix="underwalk-fresh-") as d:
        (Path(d) / "__pycache__").mkdir()
        for f in Path(src).glob("underwalk_gen_*.py"):
            shutil.copy(f, d)
        for f in (Path(src) / "__pycache__").glob("underwalk_gen_*"):
            shutil.copy(f, Path(d) / "__pycache__")
        subprocess.run([sys.executable, "-c", child], env=dict(os.environ, UNDERWALK_CACHE_DIR=d, MPLBACKEND="Agg"),
                       check=True)
