"""A run's table as columns of numpy arrays, without pandas: what a command writes when it needs nothing else of
pandas (a CSV, a JSON, the summary), so that such a command does not import it (0.2 s of a 0.5 s command).

:class:`Table` holds named 1-D columns of one length, in order (a scalar, such as a run's model label, stands for
the same value in every row). :meth:`Table.to_csv` writes the very bytes ``DataFrame.to_csv`` writes with the same
arguments (csv's minimal quoting, ``float_format`` for float columns, ``str`` for the others: tested against pandas
on every lab test), :meth:`Table.to_pandas` makes the DataFrame.
"""
from __future__ import annotations

import csv

import numpy as np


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
        writer = csv.writer(fh, lineterminator=lineterminator, quoting=csv.QUOTE_MINIMAL)
        writer.writerow(self.columns)
        text = []
        for col in self._data.values():
            if col.dtype.kind == "f":
                text.append([float_format % x for x in col.tolist()])
            else:
                text.append([str(x) for x in col.tolist()])
        writer.writerows(zip(*text))
