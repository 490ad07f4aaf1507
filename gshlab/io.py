"""Writing results: CSV and JSON, atomically (a temporary file in the target's folder, then a rename), so an
existing file is only ever replaced by a complete new one; and all the outputs of a command together
(:func:`committed_together`): every one written to its temporary file first, the renames only once all are
complete, so that an output that cannot be written (a full disk) leaves every other one untouched."""
from __future__ import annotations

import contextlib
import contextvars
import json
import math
import os
import stat
import sys
import tempfile
from pathlib import Path

from .errors import InputError


#: the outputs of the command being written (:func:`committed_together`), None outside
_STAGE: contextvars.ContextVar = contextvars.ContextVar("gshlab_outputs", default=None)
_renaming = False


def committing() -> bool:
    """Whether the outputs of a command are being renamed into place now (a stop signal waits until they are)."""
    return _renaming


class _Stage:
    """The outputs of one command: temporary files waiting for their rename, and what goes to stdout after it."""

    def __init__(self):
        self.files: list = []  # (temporary, target, permissions)
        self.stdout: list = []  # callables writing to stdout, in order

    def commit(self) -> None:
        """Rename every temporary over its target — the outputs are replaced together, within microseconds: the
        command line's stop signals wait for the last rename (:func:`committing`) — then write what goes to
        stdout."""
        global _renaming
        _renaming = True
        try:
            while self.files:
                tmp, path, perm = self.files[0]
                os.chmod(tmp, perm)
                os.replace(tmp, path)
                self.files.pop(0)
        finally:
            _renaming = False
        for write in self.stdout:
            write()

    def discard(self) -> None:
        for tmp, _, _ in self.files:
            with contextlib.suppress(OSError):
                os.remove(tmp)
        self.files.clear()


@contextlib.contextmanager
def committed_together():
    """The outputs written inside this block (:func:`atomic_write`, :func:`write_csv`, :func:`write_json`, figures)
    are committed together at its end: each is written to its temporary file beside its target, and only when every
    one is complete are they renamed into place (then the output that goes to stdout, if any, is written). An error
    or a signal before that renames nothing and removes every temporary file: the targets are left as they were.
    A target that is not a regular file (/dev/null, a FIFO) is written directly, at its turn."""
    stage = _Stage()
    token = _STAGE.set(stage)
    try:
        yield stage
        stage.commit()
    except BaseException:
        stage.discard()
        raise
    finally:
        _STAGE.reset(token)


def _to_stdout(write) -> None:
    """Write to stdout now, or after the renames when the outputs are committed together."""
    stage = _STAGE.get()
    if stage is None:
        write()
    else:
        stage.stdout.append(write)


@contextlib.contextmanager
def atomic_write(path, mode: str = "w"):
    """Open a temporary file beside ``path``; on success rename it over ``path`` (inside
    :func:`committed_together`: when every output of the command is complete), on any error or interrupt delete
    it, so ``path`` is only ever replaced by a complete file. A symbolic link is written through (its target is
    replaced); a file that is not a regular one (``/dev/null``, a FIFO) is written directly: there is nothing to
    clobber."""
    path = Path(os.path.realpath(path))
    newline = "" if "b" not in mode else None
    if path.exists() and not path.is_dir() and not stat.S_ISREG(path.stat().st_mode):
        with open(path, mode, newline=newline) as fh:
            yield fh
        return
    folder = path.parent
    if not folder.is_dir():
        raise InputError(f"cannot write {path}: folder {folder} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, mode, newline=newline) as fh:
            yield fh
        # mkstemp creates 0600: give the file the mode an ordinary open() would (or keep the replaced file's)
        try:
            perm = path.stat().st_mode & 0o777
        except FileNotFoundError:
            umask = os.umask(0)
            os.umask(umask)
            perm = 0o666 & ~umask
        stage = _STAGE.get()
        if stage is not None:
            stage.files.append((tmp, path, perm))
            return
        os.chmod(tmp, perm)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise


def check_finite(df) -> None:
    """Refuse a table (DataFrame or :class:`gshlab.table.Table`) with a non-finite number."""
    import numpy as np

    for name in df.columns:
        col = np.asarray(df[name])
        if col.dtype.kind in "fc" and not np.isfinite(col).all():
            r = int(np.argmin(np.isfinite(col)))
            raise RuntimeError(f"internal error: non-finite value in column {name!r}, row {r} "
                               "(refusing to write it)")


def write_csv(df, path) -> None:
    """CSV readable by ``pandas.read_csv(path)`` with no options; ``-`` writes to stdout. ``df``: a DataFrame, or a
    :class:`gshlab.table.Table` (the same bytes, without pandas)."""
    from .table import write_columns

    check_finite(df)
    if hasattr(df, "iloc") and _plain_columns(df):
        def write_to(fh):  # the bytes DataFrame.to_csv writes, 3-4x faster (gshlab.table.write_columns)
            write_columns(fh, {c: df[c].to_numpy() for c in df.columns}, "%.10g", "\n")
    else:
        def write_to(fh):  # a gshlab.table.Table (write_columns), or columns only pandas knows how to write
            df.to_csv(fh, index=False, float_format="%.10g", lineterminator="\n")
    if str(path) == "-":
        def write():
            write_to(sys.stdout)
            sys.stdout.flush()

        _to_stdout(write)
        return
    with atomic_write(path) as fh:
        write_to(fh)


def _plain_columns(df) -> bool:
    """Whether a DataFrame's columns are what :func:`gshlab.table.write_columns` writes as pandas does: distinct
    string names; NumPy numbers, bools and objects, or strings (not dates, durations, categories, ...)."""
    import numpy as np
    import pandas as pd

    return (not df.columns.duplicated().any() and all(isinstance(c, str) for c in df.columns)
            and all(isinstance(t, pd.StringDtype) or (isinstance(t, np.dtype) and t.kind in "fiubO")
                    for t in df.dtypes))


def _jsonable(x):
    import numpy as np

    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def write_json(meta: dict, path) -> None:
    text = json.dumps(_jsonable(meta), indent=2, allow_nan=False) + "\n"
    if str(path) == "-":
        _to_stdout(lambda: sys.stdout.write(text))
        return
    with atomic_write(path) as fh:
        fh.write(text)


def partial_path(path) -> Path:
    """Where the partial data of a failed run goes, leaving ``path`` untouched: ``name.partial.ext``."""
    p = Path(path)
    return p.with_name(f"{p.stem}.partial{p.suffix}")


#: figure formats (matplotlib's, by suffix)
FIGURE_FORMATS = ("png", "pdf", "svg", "jpg", "jpeg", "eps", "ps", "tif", "tiff", "webp")


class OutputPlan:
    """The output files of one command, checked before any work: at most one of them on stdout (``-``, which must be
    open), no file named twice (also through a link, or as another output's partial name), no output that is a
    folder or a read-only file, every folder existing and writable (tried by creating a file there), figures with a
    known format.

    :meth:`target` gives where an output goes: its path, or ``NAME.partial.EXT`` when the run failed (the
    requested file is then left untouched)."""

    def __init__(self, paths: dict, figures=("plot",), flag: str = "--"):
        self.paths = {k: str(v) for k, v in paths.items() if v is not None}
        spell = {k: flag + k.replace("_", "-") for k in self.paths}
        stdout = [k for k, v in self.paths.items() if v == "-"]
        if len(stdout) > 1:
            raise InputError(f"{' and '.join(spell[k] for k in stdout)} both write to stdout (-): stdout holds one "
                             "output; name a file for the others")
        if any(k in figures for k in stdout):
            raise InputError(f"{spell[stdout[0]]} -: a figure cannot go to stdout; name a file")
        if stdout and not _stdout_open():
            raise InputError(f"{spell[stdout[0]]} -: stdout is closed; name a file")
        seen: dict = {}
        files = {k: v for k, v in self.paths.items() if v != "-"}
        for k, v in files.items():
            if not v.strip():
                raise InputError(f"{spell[k]} needs a file name, got {v!r}")
            if k in figures:
                suffix = Path(v).suffix.lower().lstrip(".")
                if suffix not in FIGURE_FORMATS:
                    raise InputError(f"{spell[k]} {v}: unknown figure format {Path(v).suffix or '(no suffix)'!r} "
                                     f"(use one of .{', '.join(FIGURE_FORMATS[:4])}, ...)")
            elif Path(v).suffix.lower() == ".parquet":
                import importlib.util

                if importlib.util.find_spec("pyarrow") is None:
                    raise InputError(f"writing {v} needs pyarrow (pip install pyarrow), or give a .csv name")
            key = _identity(v)
            if key in seen:
                raise InputError(f"{spell[seen[key]]} and {spell[k]} name the same file {v}: give each its own")
            seen[key] = k
            problem = _unwritable(v)
            if problem:
                raise InputError(f"cannot write {spell[k]} {v}: {problem}")
        for k, v in files.items():
            other = seen.get(_identity(partial_path(v)))
            if other is not None:
                raise InputError(f"{spell[other]} {files[other]} is where {spell[k]} {v} keeps its partial results "
                                 "if the run fails: name it differently")

    @property
    def stdout_taken(self) -> bool:
        """Whether one output goes to stdout (summaries then go to stderr)."""
        return "-" in self.paths.values()

    def get(self, name: str):
        return self.paths.get(name)

    def target(self, name: str, failed: bool = False):
        path = self.paths.get(name)
        if path is None or path == "-" or not failed:
            return path
        return partial_path(path)


def _stdout_open() -> bool:
    out = sys.stdout
    if out is None or getattr(out, "closed", False):
        return False
    try:
        fd = out.fileno()
    except (AttributeError, ValueError, OSError):  # a stream without a descriptor (tests, notebooks)
        return True
    try:
        os.fstat(fd)
    except OSError:
        return False
    return True


def _identity(path: str):
    """What makes two names the same file: the existing file itself, else its resolved absolute path."""
    try:
        st = os.stat(path)
        return (st.st_dev, st.st_ino)
    except OSError:
        return os.path.realpath(path)


def _unwritable(path: str) -> str | None:
    """Why ``path`` cannot be written (None if it can): checked by creating a file in its folder, the way
    :func:`atomic_write` will. A name the system refuses (too long, a loop of links) is a reason too."""
    try:
        return _why_unwritable(path)
    except OSError as e:
        return e.strerror or str(e)


def _why_unwritable(path: str) -> str | None:
    p = Path(os.path.realpath(path))
    if p.is_dir():
        return "it is a folder"
    if p.exists():
        if not stat.S_ISREG(p.stat().st_mode):
            return None  # /dev/null, a FIFO: written directly
        if not os.access(p, os.W_OK) or not p.stat().st_mode & 0o222:
            return "the file is read-only"
    folder = p.parent
    # where a link points elsewhere, name the folder the file would really go to
    via = f"it is a link to {os.readlink(path)}, and " if os.path.islink(path) else ""
    shown_folder = folder if via else Path(path).parent
    if not folder.is_dir():
        return f"{via}{shown_folder} {'is not a folder' if folder.exists() else 'does not exist'}"
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=folder)
    except OSError as e:
        return f"{via}cannot create a file in {shown_folder} ({e.strerror or e})"
    os.close(fd)
    with contextlib.suppress(OSError):
        os.remove(probe)
    return None
