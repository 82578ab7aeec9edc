"""Controllers exported as plain C99 (issue 10, "The controller as C code").

:func:`export_c` writes the three- (k-) constraint controller of thesis
(4.3)-(4.9) as ``uw_control(q, dq, tau)``; :func:`export_embedding_c` writes
the Acrobot-embedding controller (thesis 4.1.2, 4.14-4.23), which is indexed
by time, as ``uw_control_t(t, q, dq, tau)``. Each writes a folder with
``underwalk_controller.h``, ``underwalk_controller.c``, an example ``main.c``,
a ``Makefile`` and a ``README.md``; ``underwalk export SCENARIO --lang c --out
DIR`` is the command line twin of both. See ``docs/export.md``.
"""

from .c import RETURN_CODES, CExport, export_c
from .embedding_c import EMBEDDING_RETURN_CODES, EmbeddingCExport, export_embedding_c

__all__ = ["export_c", "CExport", "RETURN_CODES", "export_embedding_c", "EmbeddingCExport", "EMBEDDING_RETURN_CODES"]
