"""Writing study tables: CSV (atomic, no NaN) or Parquet by suffix.

A long table gathered from many runs can hold columns that do not apply to every row. Two rules keep the CSV free of
NaN without inventing numbers:

* ``u_pore`` (and ``u_pore_*`` summary columns) is 0 where missing: it is only written for undrained tests, and a
  drained test has no excess pore pressure by definition;
* any other column that is missing in some rows (a model-state column such as ``rho_h`` when only some models have
  that state) is left out, and its name is returned so the caller can report it.
"""
from __future__ import annotations

from ..io import atomic_write, write_csv
from ..errors import InputError

ZERO_WHEN_MISSING = ("u_pore", "u_pore_end", "u_pore_max")


def complete(df):
    """(table without NaN, names of the columns left out); ``df`` itself where it has no NaN (a sweep's long table
    of a million rows is not copied: 0.5 s)."""
    filled, dropped = {}, []
    for col in list(df.columns):
        s = df[col]
        if not s.isna().any():
            continue
        if col in ZERO_WHEN_MISSING:
            filled[col] = s.fillna(0.0)
        elif s.dtype == object and not s.map(lambda v: isinstance(v, float)).any():
            filled[col] = s.fillna("")
        else:
            dropped.append(col)
    if not filled and not dropped:
        return df, dropped
    df = df.copy()
    for col, s in filled.items():
        df[col] = s
    return df.drop(columns=dropped), dropped


def write_table(df, path) -> list[str]:
    """Write ``df`` to ``path`` (``-`` = stdout CSV, ``*.parquet`` = Parquet); return the columns left out."""
    df, dropped = complete(df)
    if str(path).lower().endswith(".parquet"):
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise InputError(f"writing {path} needs pyarrow (pip install pyarrow), or give a .csv name") from None
        with atomic_write(path, "wb") as fh:
            df.to_parquet(fh, index=False)
    else:
        write_csv(df, path)
    return dropped
