"""Studies of the realistic loop: figures of a sampled run and Monte Carlo robustness.

=========================  ===================================================================
``plot_realloop``          commanded against applied torque, estimated against true velocity
``save_realloop_figure``   the same figure written to a file
``robustness``             Monte Carlo over plant error and noise seeds (resumable, per-sample JSON)
``margins``                bisection of plant error, sample period, encoder counts, torque limit
``embedding_tolerance``    the embedding's step on perturbed plants, continuous and sampled
=========================  ===================================================================
"""

from .figures import plot_realloop, save_realloop_figure

__all__ = ["plot_realloop", "save_realloop_figure"]
