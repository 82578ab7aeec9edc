"""Progress bars for long commands (sweeps, reproduce, robustness, design): tqdm, quiet off a terminal.

::

    from underwalk.progress import progress

    with progress(len(points), "sweep thesis-lagrange4") as bar:
        for chunk in chunks:
            ...
            bar.update(len(chunk))

On a terminal the bar shows the count, the rate and the time left
(``sweep thesis-lagrange4:  40%|####      | 400/1000 [00:05<00:07, 80.1run/s]``).
It writes nothing at all when its stream is not a terminal (a pipe, a file, a
CI log), so scripted output stays clean. The environment variable
``UNDERWALK_PROGRESS`` overrides the check: ``0`` always quiet, ``1`` always
on (tests use it to see the bar in a ``StringIO``).
"""

from __future__ import annotations

import os
import sys
from typing import IO

from .errors import ConfigError

__all__ = ["Progress", "progress", "progress_enabled", "ENV"]

#: the environment variable: "0" never draws a bar, "1" always does, unset or empty: only on a terminal
ENV = "UNDERWALK_PROGRESS"


def progress_enabled(file: IO | None = None) -> bool:
    """Whether a bar on ``file`` (default ``sys.stderr``) would be drawn (:data:`ENV`, else ``file.isatty()``).

    Raises
    ------
    ConfigError
        :data:`ENV` is set to something other than ``0``, ``1`` or empty.
    """
    text = os.environ.get(ENV, "").strip()
    if text == "0":
        return False
    if text == "1":
        return True
    if text:
        raise ConfigError(f"${ENV} = {text!r}: use 0 (no progress bars) or 1 (always), or leave it unset"
                          " (bars only on a terminal)")
    stream = sys.stderr if file is None else file
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):   # no isatty, or a closed stream
        return False


class Progress:
    """A progress bar or, when quiet, an object with the same methods that does nothing.

    Use :func:`progress` to make one. Methods: :meth:`update`, :meth:`note`,
    :meth:`write`, :meth:`close`; a context manager (closes on exit, also on an exception).

    Attributes
    ----------
    enabled : bool
        Whether a bar is drawn.
    n : int
        Units counted so far (also when quiet).
    total : int or None
    """

    def __init__(self, total: int | None, desc: str, unit: str = "run", file: IO | None = None,
                 enabled: bool | None = None):
        if total is not None and (isinstance(total, bool) or not isinstance(total, int) or total < 0):
            raise ConfigError(f"progress total = {total!r}: must be a whole number >= 0 or None")
        stream = sys.stderr if file is None else file
        self.enabled = progress_enabled(stream) if enabled is None else bool(enabled)
        self.total = total
        self.n = 0
        self._stream = stream
        self._bar = None
        if self.enabled:
            from tqdm import tqdm

            # smoothing 0.1: the rate and time left follow the recent chunks (runs near the end of a
            # sweep can be slower or faster than at its start) without jumping with every update
            self._bar = tqdm(total=total, desc=desc, unit=unit, file=stream, dynamic_ncols=True,
                             smoothing=0.1, leave=True)

    def update(self, n: int = 1) -> None:
        """Count ``n`` more units done."""
        self.n += int(n)
        if self._bar is not None:
            self._bar.update(n)

    def note(self, text: str) -> None:
        """Show ``text`` after the bar (e.g. ``"3 failed"``); nothing when quiet."""
        if self._bar is not None:
            self._bar.set_postfix_str(text, refresh=False)

    def write(self, text: str) -> None:
        """Print a line to the bar's stream without breaking the bar (printed also when the bar is quiet)."""
        if self._bar is not None:
            self._bar.write(text, file=self._stream)
        else:
            print(text, file=self._stream, flush=True)

    def close(self) -> None:
        """End the bar (idempotent)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def progress(total: int | None, desc: str, unit: str = "run", file: IO | None = None) -> Progress:
    """A progress bar over ``total`` units on ``file`` (default ``sys.stderr``), quiet off a terminal.

    Parameters
    ----------
    total : int or None
        Units expected (None: unknown, the bar counts without a percentage).
    desc : str
        Shown before the bar, e.g. ``"sweep thesis-lagrange4"``.
    unit : str
        Name of one unit in the rate (``run/s``).
    file : text stream, optional
        Default ``sys.stderr`` (looked up at the call, so a redirected stderr is honoured).

    Returns
    -------
    Progress
        ``update(n)``, ``note(text)``, ``write(text)``, ``close()``; a context manager.

    Raises
    ------
    ConfigError
        A bad ``total`` or a bad value of ``$UNDERWALK_PROGRESS`` (:data:`ENV`).
    """
    return Progress(total, desc, unit, sys.stderr if file is None else file)
