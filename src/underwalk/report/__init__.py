"""Reports: the thesis reproduction (``underwalk reproduce``)."""

from .reproduce import reproduce, thesis_runs

__all__ = ["reproduce", "thesis_runs"]
