"""The one input-checking layer: types, finiteness, ranges, conflicts, bounded reads.

Used by the command line, the scenario and parts loaders and the public API
(``Gains``, ``StopRule``, ...), so that every surface rejects the same values
with the same words. Every message has the form ``WHAT = VALUE: REASON``, where
``WHAT`` names the value and where it came from (``file.toml: control.gain``,
``--dq1``, ``StopRule.strike_distance``). Nothing here evaluates text as code.
"""

from __future__ import annotations

import math
import os
import re
import stat
from numbers import Complex, Integral, Real

import numpy as np

from .errors import ConfigError, ParameterError

__all__ = ["finite_float", "number", "integer", "flag", "vector", "choice", "conflict", "show",
           "read_text_file", "one_line"]

_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def one_line(message: str) -> str:
    """``message`` with control characters (newlines in a key, NUL, ...) shown as escapes: one line."""
    return _CONTROL.sub(lambda m: repr(m.group())[1:-1], message)


def show(value) -> str:
    """A short, safe rendering of a user value for a message (huge integers and long text abbreviated)."""
    if isinstance(value, Integral) and not isinstance(value, bool):
        v = int(value)
        if abs(v).bit_length() > 64:
            digits = int(abs(v).bit_length() * math.log10(2)) + 1
            return f"{'-' if v < 0 else ''}<an integer of about {digits} digits>"
        return str(v)
    try:
        text = repr(value)
    except Exception:                      # noqa: BLE001 (a hostile __repr__ must not hide the real error)
        text = f"<{type(value).__name__}>"
    return text if len(text) <= 80 else text[:60] + f"... ({len(text)} characters)"


def number(value, what: str, *, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
           unit: str = "") -> float:
    """A finite real number as a float, within ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``).

    Booleans, strings, ``None``, complex numbers and arrays are rejected, and so
    are integers too large for a float (no ``OverflowError`` escapes).

    Raises
    ------
    ParameterError
        Naming ``what`` and the value.
    """
    u = f" {unit}" if unit else ""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, Real):
        kind = ("a bool" if isinstance(value, (bool, np.bool_)) else "a complex number" if isinstance(value, Complex)
                else f"a {type(value).__name__}")
        raise ParameterError(f"{what} = {show(value)}: must be a finite number, not {kind}")
    try:
        v = float(value)
    except OverflowError:
        raise ParameterError(f"{what} = {show(value)}: too large for a float (|value| > 1.8e308)") from None
    if not math.isfinite(v):
        raise ParameterError(f"{what} = {v!r}: must be finite")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ParameterError(f"{what} = {v!r}{u}: must be {'>' if lo_open else '>='} {lo:g}")
    if hi is not None and v > hi:
        raise ParameterError(f"{what} = {v!r}{u}: must be <= {hi:g}")
    return v


def finite_float(value, what: str) -> float:
    """``float(value)``, or a ParameterError naming ``what`` if it is not a finite real number.

    Unlike :func:`number`, numeric text such as ``"1.5"`` is accepted (this is
    the check of the numeric parameters of the model and constraint classes).
    """
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise ParameterError(f"{what} = {show(value)}: must be a number") from None
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if not isinstance(value, (Real, Complex)) or isinstance(value, (bool, np.bool_)):
        raise ParameterError(f"{what} = {show(value)}: must be a number")
    return number(value, what)


def integer(value, what: str, *, lo: int | None = None, hi: int | None = None) -> int:
    """An integer (a float with an integral value is accepted, ``True`` is not) within ``[lo, hi]``."""
    if isinstance(value, (bool, np.bool_)):
        raise ParameterError(f"{what} = {value!r}: must be an integer, not a bool")
    if isinstance(value, Integral):
        v = int(value)
    else:
        f = number(value, what)
        if f != int(f):
            raise ParameterError(f"{what} = {f!r}: must be a whole number")
        v = int(f)
    if lo is not None and v < lo:
        raise ParameterError(f"{what} = {show(v)}: must be >= {lo}")
    if hi is not None and v > hi:
        raise ParameterError(f"{what} = {show(v)}: must be <= {hi}")
    return v


def flag(value, what: str) -> bool:
    """A real boolean (``True``/``False``): ``'no'``, ``0`` and ``1`` are rejected, not read as truthy."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ParameterError(f"{what} = {show(value)}: must be a bool (true or false)")


def vector(value, what: str, n: int | None = None, *, min_len: int = 1, max_len: int | None = None) -> np.ndarray:
    """A flat list of finite real numbers as a float array, of length ``n`` (or within the bounds)."""
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__len__"):
        raise ParameterError(f"{what} = {show(value)}: must be a list of numbers")
    if max_len is not None and len(value) > max_len:
        raise ParameterError(f"{what}: {len(value)} entries, at most {max_len} allowed")
    # a plain finite float passes as it is (what number() returns for it); anything else goes through number()
    vals = [v if type(v) is float and math.isfinite(v) else number(v, f"{what}[{i}]") for i, v in enumerate(value)]
    if n is not None and len(vals) != n:
        raise ParameterError(f"{what} has {len(vals)} entries, needs {n}")
    if len(vals) < min_len:
        raise ParameterError(f"{what} = {show(value)}: needs at least {min_len} number{'s' * (min_len > 1)}")
    return np.array(vals, dtype=float)


def choice(value, what: str, options) -> str:
    """One of ``options`` (strings)."""
    if not isinstance(value, str) or value not in options:
        raise ParameterError(f"{what} = {show(value)}: choose one of {', '.join(map(repr, options))}")
    return value


def conflict(a: str, b: str, why: str = "") -> ParameterError:
    """The error for two settings that cannot be given together (both named)."""
    return ParameterError(f"{a} conflicts with {b}: give one of them" + (f" ({why})" if why else ""))


def read_text_file(path, what: str = "file", max_bytes: int | None = None) -> str:
    """The UTF-8 text of a regular file, read safely: one clear ConfigError for anything else.

    Checked before reading: the path exists and is a regular file (not a
    directory, FIFO, socket or device such as ``/dev/zero``; symlink loops and
    missing permissions are reported), its size is within ``max_bytes``
    (default: the ``file_bytes`` bound of :mod:`underwalk.limits`). The file is
    opened non-blocking and at most ``max_bytes + 1`` bytes are read, so even a
    file that changes type between the check and the read cannot hang or
    exhaust memory. Text that is not UTF-8 (UTF-16, binary) or holds NUL
    bytes is rejected.
    """
    from . import limits

    src = str(path)
    bound = int(limits.get("file_bytes") if max_bytes is None else max_bytes)
    try:
        st = os.stat(src)
    except FileNotFoundError:
        raise ConfigError(f"{src}: no such {what}") from None
    except OSError as exc:                  # ELOOP (symlink loop), EACCES on a parent, ENAMETOOLONG, ...
        raise ConfigError(f"{src}: cannot read the {what}: {exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"{src}: is a directory, not a {what}")
    if not stat.S_ISREG(st.st_mode):
        kind = ("a FIFO" if stat.S_ISFIFO(st.st_mode) else "a device" if stat.S_ISCHR(st.st_mode)
                or stat.S_ISBLK(st.st_mode) else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
        raise ConfigError(f"{src}: is {kind}, not a regular {what}")
    if st.st_size > bound:
        raise ConfigError(f"{src}: the {what} has {st.st_size} bytes, more than the bound of {bound}"
                          f" (file_bytes; to read larger files set {limits.LIMITS['file_bytes'].env})")
    try:
        fd = os.open(src, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except OSError as exc:
        raise ConfigError(f"{src}: cannot read the {what}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "rb") as f:
            raw = f.read(bound + 1)
    except OSError as exc:
        raise ConfigError(f"{src}: cannot read the {what}: {exc.strerror or exc}") from None
    if len(raw) > bound:
        raise ConfigError(f"{src}: the {what} is larger than the bound of {bound} bytes (file_bytes)")
    if b"\x00" in raw:
        raise ConfigError(f"{src}: the {what} holds NUL bytes: not a text file (binary or UTF-16?)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{src}: the {what} is not UTF-8 text (byte {exc.start}); TOML files are UTF-8") from None
