"""The virtual-constraint controller exported as plain C99 (issue 10, "The controller as C code").

:func:`export_c` writes a folder with ``underwalk_controller.h``,
``underwalk_controller.c``, an example ``main.c``, a ``Makefile`` and a
``README.md``; ``underwalk export SCENARIO --lang c --out DIR`` is the command
line twin. See ``docs/export.md``.

Only the three- (k-) constraint controller of thesis (4.3)-(4.9) is exported;
the Acrobot-embedding controller (thesis 4.1.2) has no C export.
"""

from .c import RETURN_CODES, CExport, export_c

__all__ = ["export_c", "CExport", "RETURN_CODES"]
