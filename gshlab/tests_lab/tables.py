"""Measured tables: a CSV in the lab's own columns, units and signs, read into gshlab's names and conventions
(PHYSICS §0: compression positive, stresses in kPa, strains dimensionless).

A table is described where it is used (a calibration campaign's ``[[test]]``, a ``table`` segment of a run file) by
a file and optional keys:

* ``columns = {gshlab name = "the file's column"}`` — default: the file's columns that are gshlab names;
* ``units = {name = unit}`` — strains ``-`` (default) or ``%``; stresses ``kPa`` (default), ``MPa`` or ``Pa``;
  time ``s`` (default), ``min`` or ``h``; void ratio and stress ratios ``-`` only;
* ``signs = {name = -1}`` — the file's sign against gshlab's (a lab that writes dilation positive has ε_v with
  sign −1);
* ``strain_measure`` — ``"engineering"`` (default: a laboratory's nominal strains, Δh/h₀ and ΔV/V₀) or
  ``"logarithmic"`` (gshlab's own: the integral of the stretching, ε = −ln(h/h₀) compression positive, so that
  1 + e = (1 + e₀) exp(−ε_v)). Engineering normal strains are converted, ε = −ln(1 − ε_eng); at 15 % axial strain
  the two differ by 1.3 % strain. ε_q and the shear components have no such conversion of their own: with
  engineering strains give the normal components instead.

gshlab's value = sign × unit factor × the file's value (then, for an engineering normal strain, the conversion).
Every problem is bad input naming where it was described and the column: a missing file, a mapped column that is
not in the file (with the columns it has), a unit that does not fit the quantity, a sign other than ±1, a cell that
is not a number (``nan`` included). Rows that are empty in every mapped column (the blank tail of a spreadsheet
export) are dropped and counted; a row empty in only some of them is an error. The file's dialect is detected
(:func:`sniff`): comma-separated, or ``;``- or tab-separated with decimal commas, as spreadsheets export it.
"""
from __future__ import annotations

import io
from dataclasses import dataclass

from ..errors import InputError

#: the kinds of quantity that are not stresses ("sig_*", p, q, u_pore) or strains ("eps_*")
_OTHER_KINDS = {"e": "ratio", "eta": "ratio", "K0": "ratio", "time": "time", "cycle": "count"}


def kind(name: str) -> str:
    """A quantity's kind (stress, strain, ratio, time, count), which fixes its units."""
    if name in _OTHER_KINDS:
        return _OTHER_KINDS[name]
    return "stress" if name.startswith("sig_") or name in ("p", "q", "u_pore") else "strain"


#: a kind's units -> factor to gshlab's unit
UNITS = {"stress": {"kPa": 1.0, "MPa": 1000.0, "Pa": 0.001}, "strain": {"-": 1.0, "%": 0.01},
         "ratio": {"-": 1.0}, "time": {"s": 1.0, "min": 60.0, "h": 3600.0}, "count": {"-": 1.0}}
GSHLAB_UNIT = {"stress": "kPa", "strain": "-", "ratio": "-", "time": "s", "count": "-"}
#: the normal strains, whose engineering values convert to logarithmic ones one by one
NORMAL_STRAINS = ("eps_a", "eps_r", "eps_v", "eps_11", "eps_22", "eps_33")
STRAIN_MEASURES = ("engineering", "logarithmic")


@dataclass(frozen=True)
class TableSpec:
    """Where a table is and how its columns map to gshlab's: ``columns`` {gshlab name: file column} (None: the
    file's columns that are among the allowed names), ``units`` and ``signs`` {gshlab name: ...} as given."""

    path: str
    where: str
    columns: dict | None
    units: dict
    signs: dict
    strain_measure: str = "engineering"

    def unit(self, name: str) -> str:
        return self.units.get(name, GSHLAB_UNIT[kind(name)])

    def factor(self, name: str) -> float:
        """gshlab's value per unit of the file's (the sign included)."""
        return UNITS[kind(name)][self.unit(name)] * self.signs.get(name, 1.0)


#: the keys of a table description (besides the file's)
TABLE_KEYS = ("columns", "units", "signs", "strain_measure")


def table_spec(d: dict, names, where: str, base_dir: str | None = None, file_key: str = "file") -> TableSpec:
    """The table described by ``d[file_key]`` and ``d``'s TABLE_KEYS (other keys are the caller's); ``names``: the
    gshlab names this table may give. The file itself is read by :func:`read_table`."""
    import os

    allowed = tuple(names)
    path = d.get(file_key)
    if not isinstance(path, str) or not path.strip():
        raise InputError(f"{where}: {file_key} must be the name of a CSV file, got {path!r}")
    path = path.strip()
    if base_dir and not os.path.isabs(path):
        path = os.path.join(base_dir, path)
    columns = d.get("columns")
    if columns is not None:
        columns = _name_table(columns, "columns", allowed, where)
        for k, v in columns.items():
            if not isinstance(v, str) or not v:
                raise InputError(f"{where}: columns.{k} must be the file's column name (text), got {v!r}")
        if not columns:
            raise InputError(f"{where}: columns is empty: map at least one gshlab name to a file column")
    units = _name_table(d.get("units", {}), "units", allowed, where)
    for k, u in units.items():
        what = kind(k)
        if u not in UNITS[what]:
            raise InputError(f"{where}: units.{k} = {u!r}: a {what} takes {', '.join(repr(x) for x in UNITS[what])}")
    signs = _name_table(d.get("signs", {}), "signs", allowed, where)
    for k, s in signs.items():
        if isinstance(s, bool) or s not in (1, -1):
            raise InputError(f"{where}: signs.{k} must be 1 or -1, got {s!r}")
    signs = {k: float(s) for k, s in signs.items()}
    if columns is not None:
        for key, table in (("units", units), ("signs", signs)):
            stray = [k for k in table if k not in columns]
            if stray:
                raise InputError(f"{where}: {key}.{stray[0]} names a quantity that columns does not map")
    measure = d.get("strain_measure", "engineering")
    if measure not in STRAIN_MEASURES:
        raise InputError(f"{where}: strain_measure must be one of {', '.join(STRAIN_MEASURES)}, got {measure!r}")
    return TableSpec(path, where, columns, units, signs, measure)


def _name_table(value, key: str, allowed: tuple, where: str) -> dict:
    if not isinstance(value, dict):
        raise InputError(f"{where}: {key} must be a table {{gshlab name = ...}}, got {value!r}")
    for k in value:
        if k not in allowed:
            raise InputError(f"{where}: {key}: {k!r} is not a quantity here (known: {', '.join(allowed)})")
    return dict(value)


#: how much of a file the dialect is judged on
SNIFF_BYTES = 65536


def sniff(path) -> tuple[str, str]:
    """(separator, decimal mark) of a CSV as spreadsheets export it: ',' and '.', or ';' (or a tab) with decimal
    commas — what a spreadsheet writes where the comma is the decimal mark. The separator is the one of ';', tab
    and ',' the header line holds most of (a header with none is one column: ','); the decimal mark is ',' where
    the separator is not a comma and a data cell reads digits, comma, digits."""
    import re

    if isinstance(path, (bytes, bytearray)):  # the file's bytes, already read
        head = bytes(path[:SNIFF_BYTES]).decode("utf-8-sig", errors="ignore")
    else:
        with open(path, "rb") as fh:
            head = fh.read(SNIFF_BYTES).decode("utf-8-sig")
    lines = [ln for ln in head.splitlines() if ln.strip()]
    if not lines:
        return ",", "."
    counts = {sep: lines[0].count(sep) for sep in (";", "\t", ",")}
    sep = max(counts, key=lambda k: (counts[k], k == ","))
    if counts[sep] == 0:
        sep = ","
    decimal = "."
    if sep != ",":
        cell = re.compile(r"^\s*[-+]?\d+,\d+(?:[eE][-+]?\d+)?\s*$")
        if any(cell.match(c) for ln in lines[1:200] for c in ln.split(sep)):
            decimal = ","
    return sep, decimal


def dialect_text(sep: str, decimal: str) -> str:
    name = {",": "comma", ";": "';'", "\t": "tab"}[sep]
    return f"{name}-separated" + (" with decimal commas" if decimal == "," else "")


def read_csv_text(path: str, where: str):
    """A CSV as text cells (empty cells NaN, nothing else guessed: a cell 'nan' stays text), in its own dialect
    (:func:`sniff`); the frame's ``attrs["dialect"]`` says which. Bad input names ``where``."""
    import pandas as pd

    from .. import inputs

    try:  # a regular file within the size cap (a FIFO or /dev/zero is refused unread), read once
        data = inputs.read_input(path, "CSV file", inputs.MAX_TABLE_BYTES)
    except InputError as e:
        raise InputError(f"{where}: {e}") from None
    try:
        sep, decimal = sniff(data)
        raw = pd.read_csv(io.BytesIO(data), sep=sep, dtype=str, keep_default_na=False, na_values=[""],
                          skipinitialspace=True, skip_blank_lines=False, encoding="utf-8-sig")
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as e:
        raise InputError(f"{where}: cannot read {path} as CSV: {' '.join(str(e).split())}") from None
    raw.columns = [str(c) for c in raw.columns]
    raw.attrs["dialect"] = {"separator": sep, "decimal": decimal}
    return raw


def numbers(text, decimal: str = "."):
    """A column of text cells as floats (NaN where empty) and the mask of cells that are text but not a number."""
    import pandas as pd

    cells = text.astype("string").str.strip()
    if decimal == ",":
        cells = cells.str.replace(",", ".", regex=False)
    blank = cells.isna() | (cells == "")
    values = pd.to_numeric(cells.where(~blank), errors="coerce")
    words = cells.str.lower().isin(["nan", "+nan", "-nan"])  # to_numeric takes these for a number: not here
    return values.where(~words), (values.isna() | words) & ~blank


def blank_rows(frame) -> tuple:
    """The mask of the rows empty in every column of ``frame``, and ``{"blank_rows_dropped": count,
    "blank_rows_at_end": whether they all follow the last row with data}`` (a spreadsheet's blank tail)."""
    import numpy as np

    empty = frame.isna().to_numpy().all(axis=1)
    full = np.flatnonzero(~empty)
    at_end = bool(not empty.any() or (len(full) and np.all(np.flatnonzero(empty) > full[-1])))
    return empty, {"blank_rows_dropped": int(empty.sum()), "blank_rows_at_end": at_end}


def read_table(spec: TableSpec, allowed):
    """The table in gshlab's names, units and signs (a DataFrame, float columns, rows renumbered from 0); its
    ``attrs``: ``dialect`` (separator and decimal mark, :func:`sniff`) and ``blank_rows_dropped``."""
    import numpy as np
    import pandas as pd

    where, path = spec.where, spec.path
    raw = read_csv_text(path, where)
    dialect = raw.attrs["dialect"]
    header = list(raw.columns)
    columns = spec.columns
    if columns is None:
        columns = {c: c for c in header if c in allowed}
        if not columns:
            raise InputError(f"{where}: {path} has none of gshlab's column names ({', '.join(allowed)}); map its "
                             f"columns with columns = {{gshlab name = \"file column\"}} (it has: {', '.join(header)})")
    if spec.strain_measure == "engineering":
        other = [k for k in columns if kind(k) == "strain" and k not in NORMAL_STRAINS]
        if other:
            raise InputError(f"{where}: {other[0]} has no logarithmic counterpart of its own: with engineering "
                             f"strains give the normal components ({', '.join(NORMAL_STRAINS[:3])}), or declare "
                             "strain_measure = \"logarithmic\"")
    missing = [(k, c) for k, c in columns.items() if c not in header]
    if missing:
        k, c = missing[0]
        raise InputError(f"{where}: column {c!r} (for {k}) is not in {path} (read as "
                         f"{dialect_text(dialect['separator'], dialect['decimal'])}); it has: {', '.join(header)}")
    data = {}
    for name, col in columns.items():
        values, bad = numbers(raw[col], dialect["decimal"])
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise InputError(f"{where}: {path}, column {col!r}, row {row + 1}: {raw[col].iloc[row]!r} is not a "
                             "number")
        data[name] = values.to_numpy(float)
    frame = pd.DataFrame(data)
    gaps = frame.isna().to_numpy()
    partial = gaps & ~gaps.all(axis=1)[:, None]
    if partial.any():
        r, c = np.argwhere(partial)[0]
        raise InputError(f"{where}: {path}, column {columns[frame.columns[c]]!r} has no value in data row {r + 1}")
    empty, blank = blank_rows(frame)
    frame = frame[~empty].reset_index(drop=True)
    if not np.all(np.isfinite(frame.to_numpy(float))):
        raise InputError(f"{where}: {path} holds an infinite value")
    if len(frame) < 2:
        raise InputError(f"{where}: {path} needs at least two rows of data, has {len(frame)}")
    for name in frame.columns:
        frame[name] = frame[name] * spec.factor(name) + 0.0  # + 0.0: no negative zeros from a sign flip
        if spec.strain_measure == "engineering" and name in NORMAL_STRAINS:
            if frame[name].max() >= 1.0:
                raise InputError(f"{where}: {path}, column {columns[name]!r}: an engineering strain of 100 % or "
                                 "more (compression) is not a strain of a sample")
            frame[name] = -np.log1p(-frame[name]) + 0.0
    frame.attrs.update(dialect=dialect, **blank)
    return frame
