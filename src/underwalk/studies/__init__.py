"""Studies: many runs at once, their database, clusters, plots; robustness of the realistic loop.

=========================  ===================================================================
``run_batch``              many steps of a scenario in one compiled call across all cores (batch.py)
``BatchResult``            its results: NumPy arrays, ``frame()`` (pandas), ``rows()``, ``plot()``
``run_study``              points -> content keys -> the study database -> the missing runs (sweep.py)
``StudyDB``                the SQLite study database, one file per study (db.py)
``parse_set``, ``points``  ``--set PATH=SPEC`` and grid / random / Latin-hypercube points (sampling.py)
``plot_study``             figures of a whole study (plots.py)
``run_chunks``             a study's chunks on a Dask cluster (distributed.py, needs the cluster extra)
``plot_realloop``          commanded against applied torque, estimated against true velocity
``save_realloop_figure``   the same figure written to a file
``robustness``             Monte Carlo over plant error and noise seeds (resumable, in the study database)
``margins``                bisection of plant error, sample period, encoder counts, torque limit
``embedding_tolerance``    the embedding's step on perturbed plants, continuous and sampled
=========================  ===================================================================

Heavy parts (pandas, matplotlib, dask) are imported when a function needs them.
"""

from .batch import BatchResult, run_batch
from .db import StudyDB
from .figures import plot_realloop, save_realloop_figure
from .plots import plot_study
from .sampling import parse_set, points
from .sweep import run_study

__all__ = ["run_batch", "BatchResult", "run_study", "StudyDB", "parse_set", "points", "plot_study", "plot_realloop",
           "save_realloop_figure"]
