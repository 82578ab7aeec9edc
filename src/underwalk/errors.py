"""Exceptions raised by underwalk.

They subclass the builtins so that callers can catch ``ValueError`` as usual,
and every message names the offending value and where it came from.
"""

from __future__ import annotations

__all__ = ["UnderwalkError", "ParameterError", "ShapeError", "ConfigError"]


class UnderwalkError(Exception):
    """Base class of all underwalk errors."""


class ParameterError(UnderwalkError, ValueError):
    """A physical parameter is out of range (non-positive mass, COM off the link, ...)."""


class ShapeError(UnderwalkError, ValueError):
    """An array has the wrong shape or contains non-finite values."""


class ConfigError(UnderwalkError, ValueError):
    """A data or scenario file is malformed; the message names the file and key path."""
