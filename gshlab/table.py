"""A run's table as columns of numpy arrays, without pandas: what a command writes when it needs nothing else of
pandas (a CSV, a JSON, the summary), so that such a command does not import it (0.2 s of a 0.5 s command).

:class:`Table` holds named 1-D columns of one length, in order (a scalar, such as a run's model label, stands for
the same value in every row). :meth:`Table.to_csv` writes the very bytes ``DataFrame.to_csv`` writes with the same
arguments (csv's minimal quoting, ``float_format`` for float columns, ``str`` for the others: tested against pandas
on every lab test), :meth:`Table.to_pandas` makes the DataFrame. :func:`write_columns` is that writer for any
columns (gshlab.io.write_csv writes a DataFrame's through it: 3-4x faster than pandas' own, the same bytes; a
long table's second half formatted at the same time by a forked copy of the process).
"""
from __future__ import annotations

import contextlib
import csv
import io
import itertools
import os

import numpy as np

#: rows formatted at once by :func:`write_columns` (bounds its memory: a few hundred bytes a row)
CHUNK_ROWS = 20_000
#: a table of at least this many rows has its second half formatted by a forked copy of this process while this one
#: formats the first (1 s of formatting for 250 000 rows of a sweep's 19 columns; a fork costs milliseconds)
PARALLEL_ROWS = 200_000
#: the stop signals a forked formatter dies of at once (their handlers in this process raise: gshlab.cli.signals)
_STOPS = ("SIGINT", "SIGTERM", "SIGHUP")


class Table:
    """Columns of one length, in order."""

    def __init__(self, data: dict):
        n = max((np.size(v) for v in data.values() if np.ndim(v)), default=1 if data else 0)
        self._n = n
        self._data = {str(k): (np.asarray(v) if np.ndim(v) else np.full(n, v, dtype=object)) for k, v in data.items()}

    @classmethod
    def joined(cls, parts: list[dict], columns: list[str]) -> "Table":
        """The rows of every part one after the other, in the given ``columns`` (each part has them)."""
        tables = [cls(p) for p in parts]
        return cls({c: np.concatenate([t[c] for t in tables]) for c in columns})

    @property
    def columns(self) -> list[str]:
        return list(self._data)

    def __len__(self) -> int:
        return self._n

    def __contains__(self, name) -> bool:
        return name in self._data

    def __getitem__(self, name: str) -> np.ndarray:
        return self._data[name]

    def head(self, n: int = 5) -> "Table":
        """The first ``n`` rows."""
        return Table({c: v[:n] for c, v in self._data.items()})

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame(self._data)

    def to_csv(self, fh, index: bool = False, float_format: str = "%.10g", lineterminator: str = "\n") -> None:
        """The table as ``DataFrame.to_csv(fh, index=False, float_format=..., lineterminator=...)`` writes it."""
        if index:
            raise ValueError("a Table has no index to write")
        write_columns(fh, self._data, float_format, lineterminator)


def write_columns(fh, columns: dict, float_format: str = "%.10g", lineterminator: str = "\n") -> None:
    """The columns (name -> 1-D array, all of one length) as CSV, the bytes ``DataFrame.to_csv(fh, index=False,
    float_format=float_format, lineterminator=lineterminator)`` writes: float columns by ``float_format``, the others
    by ``str`` (None and NaN of an object column as an empty field), csv's minimal quoting. Each chunk of rows is one
    ``%`` formatting of a row template repeated (csv.writer and pandas format field by field in Python)."""
    names = list(columns)
    fh.write(_quoted(names, lineterminator) + lineterminator)
    cols = [np.asarray(columns[c]) for c in names]
    n = len(cols[0]) if cols else 0
    if not n:
        return
    specs = [float_format if c.dtype.kind == "f" else "%d" if c.dtype.kind in "iu" else "%s" for c in cols]
    row = ",".join(specs) + lineterminator
    lone = len(cols) == 1  # a row of one field: csv quotes an empty one ("")

    def rows(a: int, b: int):
        """The text of rows a … b−1, chunk by chunk."""
        for start in range(a, b, CHUNK_ROWS):
            end = min(start + CHUNK_ROWS, b)
            part = [_texts(c[start:end], spec, lineterminator, lone) for c, spec in zip(cols, specs)]
            yield (row * (end - start)) % tuple(itertools.chain.from_iterable(zip(*part)))

    half = n // 2 if n >= PARALLEL_ROWS else n
    with _elsewhere(rows, half, n) as rest:
        for text in rows(0, half):
            fh.write(text)
        fh.write(rest())


def _can_fork() -> bool:
    """A copy of this process can format beside it: Linux (macOS's system libraries run threads Python does not
    see, which a fork would copy mid-work: multiprocessing spawns there), a second core, no other thread (a
    thread's locks are copied held)."""
    import sys
    import threading

    return (sys.platform.startswith("linux") and len(os.sched_getaffinity(0)) > 1
            and threading.active_count() == 1)


@contextlib.contextmanager
def _elsewhere(rows, a: int, b: int):
    """``rest()``: the text of rows a … b−1 (``rows(a, b)`` yields it chunk by chunk), formatted by a forked copy of
    this process meanwhile (into an anonymous temporary file) where that can be done, else here, when asked — here
    too where the copy failed. The copy never runs this process's code past its own: stop signals kill it (they
    are held off across the fork, so none reaches it with this process's handlers), it ends with os._exit, and it is
    killed if this block is left before its text is read."""
    if a >= b or not _can_fork():
        yield lambda: "".join(rows(a, b))
        return
    import signal
    import tempfile

    stops = {getattr(signal, name) for name in _STOPS if hasattr(signal, name)}
    out = tempfile.TemporaryFile()
    held = signal.pthread_sigmask(signal.SIG_BLOCK, stops)
    try:
        pid = os.fork()
    except OSError:
        pid = -1
    if pid == 0:  # the copy
        code = 1
        try:
            for sig in stops:
                signal.signal(sig, signal.SIG_DFL)
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
            with open(out.fileno(), "wb", closefd=False) as f:
                for text in rows(a, b):
                    f.write(text.encode("utf-8"))
            code = 0
        finally:
            os._exit(code)
    signal.pthread_sigmask(signal.SIG_SETMASK, held)
    child = [pid] if pid > 0 else []

    def rest() -> str:
        if child:
            _, status = os.waitpid(child[0], 0)
            child.clear()  # (reaped; a stop signal during the wait leaves it to be killed below)
            if status == 0:
                out.seek(0)
                return out.read().decode("utf-8")
        return "".join(rows(a, b))

    try:
        yield rest
    finally:
        if child:  # left early (an error, a stop signal): the copy is not needed
            with contextlib.suppress(OSError):
                os.kill(child[0], signal.SIGKILL)
                os.waitpid(child[0], 0)
        out.close()


def _texts(col: np.ndarray, spec: str, lineterminator: str, lone: bool = False) -> list:
    """A column's values as the row template's ``spec`` takes them: numbers as they are, anything else as its
    field's text (each distinct text quoted once; ``lone``: the row's only field, where csv writes an empty one
    as ``""``)."""
    if spec != "%s":
        return col.tolist()
    values = col.tolist()
    kinds = set(map(type, values))
    # one key per text: strings and bools are their own; anything else its type and str (1, 1.0 and True are one
    # dict key, and so are 0.0 and -0.0, but their texts differ)
    keys = values if kinds <= {str} or kinds == {bool} else [(type(v), str(v)) for v in values]
    fields = {k: _field(v, lineterminator, lone) for k, v in dict(zip(keys, values)).items()}
    return [fields[k] for k in keys]


def _field(v, lineterminator: str, lone: bool = False) -> str:
    """One value of an object column as its field: empty where it is missing (None, NaN, pandas' NA)."""
    try:
        missing = v is None or bool(v != v)
    except TypeError:  # pandas.NA: its truth is ambiguous
        missing = True
    except ValueError:  # an array held as a value: not missing
        missing = False
    text = "" if missing else _quoted([str(v)], lineterminator)
    return '""' if lone and not text else text


def _quoted(fields: list, lineterminator: str) -> str:
    """``fields`` joined as csv.writer writes them in a row (minimal quoting; an empty field of a row of several is
    empty: csv quotes a lone one)."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator=lineterminator, quoting=csv.QUOTE_MINIMAL).writerow([*fields, "x"])
    return buf.getvalue()[:-len(lineterminator) - 2]
