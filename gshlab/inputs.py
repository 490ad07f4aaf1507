"""What comes in from outside, checked one way whatever its source: numbers, flags and input files.

* :func:`number` — every number a user gives (Python keywords, TOML run files and ``--params`` files, campaigns,
  a path's controls, the command line's text once parsed) goes through it: a real number, never a boolean, a
  string or bytes (``"0.1"`` and ``b"0.1"`` are not 0.1), finite, and inside its range — an integer too large for a
  float (a 401-digit ``p0``) is outside the range, not an internal error.
* :func:`text_number` — a number typed as text (the command line, ``--grid``, ``--param``), parsed by the same
  rules.
* :func:`flag` — true or false, nothing else (``"yes"`` is not true).
* :func:`read_input` — an input file (run file, parameters, campaign, measured table): a regular file (not a FIFO, a
  device such as /dev/zero, a folder) of at most a stated size, read with one call.

Each failure is an :class:`~gshlab.errors.InputError` naming the value as the user spelled it. Only the standard
library is imported here (the command line checks its options with it before anything heavy loads).
"""
from __future__ import annotations

import math
import numbers

from .errors import InputError

#: the largest input files read: run files, parameter files and campaigns (TOML), and measured tables (CSV)
MAX_TOML_BYTES = 16 * 2**20
MAX_TABLE_BYTES = 256 * 2**20


def _fmt(x) -> str:
    return "inf" if x == math.inf else f"{x:g}"


def range_text(low=None, high=None, low_open: bool = False, high_open: bool = False) -> str:
    """``[0, 1e+05]``, ``(0, inf)``: a range as the help texts and the messages write it."""
    if low is None and high is None:
        return ""
    lo = "-inf" if low is None else _fmt(low)
    hi = "inf" if high is None else _fmt(high)
    return f"{'(' if low_open else '['}{lo}, {hi}{')' if high_open else ']'}"


def shown(v) -> str:
    """A number for a message: ``1e+400`` digits are not printed (a 401-digit integer is named by its length)."""
    if isinstance(v, numbers.Integral) and abs(v) >= 10**21:
        text = str(abs(int(v)))
        return f"{'-' if v < 0 else ''}{text[:6]}… ({len(text)} digits)"
    return f"{v:g}"


def is_number(v) -> bool:
    """A real number (also NumPy's), not a boolean, text or bytes."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and type(v).__name__ != "bool_"


def number(v, where: str, low=None, high=None, low_open: bool = False, high_open: bool = False,
           integer: bool = False, unit: str = ""):
    """``v`` as a float (an int with ``integer``: whole numbers keep every digit) inside the range, else
    InputError naming ``where``. ``unit``: shown beside the value in the message."""
    exact = type(v) is float  # the usual case: no need to ask the number ABCs
    if not exact and not is_number(v):
        raise InputError(f"{where} must be a {'whole ' if integer else ''}number, got {v!r}")
    if not exact and isinstance(v, numbers.Integral):
        x = int(v)
    else:
        x = float(v)
        if not math.isfinite(x):
            raise InputError(f"{where} must be a finite number, got {v!r}")
        if integer:
            if x != int(x):
                raise InputError(f"{where} must be a whole number, got {v!r}")
            x = int(x)
    bad = (low is not None and (x <= low if low_open else x < low)) or \
          (high is not None and (x >= high if high_open else x > high))
    if not bad and not integer and isinstance(x, int):
        try:
            x = float(x)
        except OverflowError:  # beyond any float: outside every range, also an unbounded one
            bad = True
    if bad:
        u = f" {unit}" if unit and unit != "-" else ""
        rng = range_text(low, high, low_open, high_open)
        where_range = f"its range {rng}" if rng else "the numbers gshlab can compute with"
        raise InputError(f"{where} = {shown(x)}{u} is outside {where_range}")
    return x


def text_number(s: str, where: str, integer: bool = False):
    """A number typed as text -> int (``integer`` and all digits) or float; range checks are :func:`number`'s. A
    number written beyond what a float holds (``1e400``, ``1e-400``) is refused, not taken as inf or 0."""
    s = s.strip()
    try:
        x = int(s) if integer and s.lstrip("+-").isdigit() else float(s)
    except ValueError:
        raise InputError(f"{where} must be a {'whole ' if integer else ''}number, got {s!r}") from None
    mantissa = s.lower().split("e")[0]
    if isinstance(x, float) and ((math.isinf(x) and "inf" not in s.lower()) or
                                 (x == 0.0 and any(c in mantissa for c in "123456789"))):
        raise InputError(f"{where} = {s} is outside the numbers gshlab can compute with")
    return x


def flag(v, where: str) -> bool:
    """True or false (also NumPy's), never a number or text."""
    if not isinstance(v, bool) and type(v).__name__ != "bool_":
        raise InputError(f"{where} must be true or false, got {v!r}")
    return bool(v)


def read_input(path, what: str, limit: int) -> bytes:
    """The bytes of the input file ``path`` (``what`` names it in messages: "run file", ...): a regular file of at
    most ``limit`` bytes. A FIFO, a device (/dev/zero), a socket or a folder is refused before anything is read
    (opened without blocking, checked on the open file); a file larger than the limit is refused without reading
    it all."""
    import os
    import stat

    if not isinstance(path, (str, os.PathLike)) or not str(path).strip():
        raise InputError(f"{what}: a file name, got {path!r}")
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise InputError(f"file not found: {path}") from None
    except IsADirectoryError:
        raise InputError(f"{path} is a folder, not a {what}") from None
    except PermissionError:
        raise InputError(f"cannot read {path}: permission denied") from None
    except OSError as e:
        raise InputError(f"cannot read {path}: {e.strerror or e}") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise InputError(f"{path} is a folder, not a {what}")
        if not stat.S_ISREG(st.st_mode):
            kind = "a FIFO" if stat.S_ISFIFO(st.st_mode) else "a device" if (
                stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)) else "not a regular file"
            raise InputError(f"{path} is {kind}: a {what} must be a regular file")
        if st.st_size > limit:
            raise InputError(f"{path} is {st.st_size / 2**20:.1f} MiB: a {what} may have at most "
                             f"{limit / 2**20:g} MiB")
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        chunks, size = [], 0
        while True:  # the size may have been wrong (a file of /proc): read to the limit, not beyond
            chunk = os.read(fd, min(limit + 1 - size, 1 << 20))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
            if size > limit:
                raise InputError(f"{path} holds more than {limit / 2**20:g} MiB: too large for a {what}")
        return b"".join(chunks)
    except IsADirectoryError:
        raise InputError(f"{path} is a folder, not a {what}") from None
    except OSError as e:
        raise InputError(f"cannot read {path}: {e.strerror or e}") from None
    finally:
        os.close(fd)
