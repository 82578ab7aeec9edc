"""The model: parameters, conventions, symbolic derivation, generated kernels."""

from .chain import CHAIN, THESIS_FOUR_LINK, Coordinates
from .dynamics import Model, planar_chain
from .params import ChainParams, Link

__all__ = ["ChainParams", "Link", "Coordinates", "CHAIN", "THESIS_FOUR_LINK", "Model", "planar_chain"]
