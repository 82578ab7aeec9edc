"""The model: parameters, conventions, symbolic derivation, generated kernels."""

from .chain import CHAIN, THESIS_FOUR_LINK, Coordinates
from .contact import (
    ImpactResult,
    extended_mass_matrix,
    ground_reaction,
    ground_reaction_multiplier,
    impact,
    relabel,
    swing_foot_height,
)
from .dynamics import Model, planar_chain, planar_tree
from .params import ChainParams, Link

__all__ = ["ChainParams", "Link", "Coordinates", "CHAIN", "THESIS_FOUR_LINK", "Model", "planar_chain", "planar_tree",
           "ImpactResult", "extended_mass_matrix", "impact", "relabel", "ground_reaction", "ground_reaction_multiplier",
           "swing_foot_height"]
