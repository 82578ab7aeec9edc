"""Controllers behind one interface, usable inside and outside the hybrid simulator.

=================================  ===========================================================
``VirtualConstraintController``    virtual constraints by feedback linearization (thesis 4.3-4.9),
                                   phase variable ``theta = c . q``
``Passive``                        zero torque (passive walking)
``PythonController``               any Python callable ``fn(t, q, dq) -> tau`` (slow path)
``TemplateController``             your own compiled controller: a template file and its data
=================================  ===========================================================

Every controller is callable as ``controller(t, q, dq) -> tau``.
"""

from .base import Controller
from .constraint import VirtualConstraintController, phase_vector
from .passive import Passive
from .python import PythonController
from .template import TemplateController

__all__ = ["Controller", "VirtualConstraintController", "Passive", "PythonController", "TemplateController",
           "phase_vector"]
