"""Ready-made robots: the Acrobot and the 4-link walkers (ideal and CTU).

=====================  ==========================================================
``acrobot()``          two-link Acrobot, Spong's parameters (chain coordinates)
``four_link_ideal()``  four equal uniform rods (thesis 3.1.6), thesis ch. 4 coords
``four_link_ctu()``    the CTU Prague testbed from its parts list (thesis 3.2)
``compass_gait()``     the passive compass gait (Goswami et al. 1998; Drake)
``three_link_walker()`` legs and a torso, point masses (Westervelt et al. 2007)
``rabbit()``           RABBIT, identified parameters (Chevallereau et al. 2003)
``rabbit_hzd2003()``   RABBIT of Westervelt, Grizzle, Koditschek 2003, Table I
``get(name)``          any of them by CLI name (``acrobot``, ``four-link-ideal``,
                       ``four-link-ctu``, ``compass-gait``, ``three-link-walker``,
                       ``rabbit``, ``rabbit-hzd2003``)
=====================  ==========================================================
"""

from . import custom
from .acrobot import acrobot
from .compass_gait import compass_gait
from .four_link import Walker, four_link_ctu, four_link_ideal
from .literature import TreeWalker, rabbit, rabbit_hzd2003, three_link_walker

__all__ = ["acrobot", "four_link_ideal", "four_link_ctu", "compass_gait", "three_link_walker", "rabbit", "rabbit_hzd2003",
           "Walker", "TreeWalker", "get", "NAMES", "custom"]

NAMES = ("acrobot", "four-link-ideal", "four-link-ctu", "compass-gait", "three-link-walker", "rabbit", "rabbit-hzd2003")


def get(name: str):
    """Robot by name (one of :data:`NAMES`)."""
    makers = {"acrobot": acrobot, "four-link-ideal": four_link_ideal, "four-link-ctu": four_link_ctu,
              "compass-gait": compass_gait, "three-link-walker": three_link_walker, "rabbit": rabbit,
              "rabbit-hzd2003": rabbit_hzd2003}
    key = name.strip().lower().replace("_", "-")
    if key not in makers:
        from ..errors import ParameterError

        raise ParameterError(f"unknown robot {name!r}: choose one of {', '.join(NAMES)}")
    return makers[key]()
