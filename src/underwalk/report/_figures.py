"""Saving figures for the reports (shared by ``reproduce`` and ``compare``)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["save_figure"]


def save_figure(drawn, path) -> Path:
    """Save what a viz function returned (a Figure, an Axes, or a list of Axes) as ``path`` and close it."""
    if isinstance(drawn, (list, tuple)):
        drawn = drawn[0]
    fig = drawn if hasattr(drawn, "savefig") else drawn.figure
    fig.savefig(path, dpi=110, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return Path(path)
