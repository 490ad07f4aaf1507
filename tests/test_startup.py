"""What a short command loads: only what its run needs (issue #28 item 2).

A warm ``gshlab triaxial --model vw --csv q.csv`` imports neither numba (its run is cheaper interpreted than loading
the compiled kernels: gshlab.jit) nor pandas (its table is written from numpy columns: gshlab.table), nor scipy or
matplotlib; the bytes it writes are the ones pandas writes (held here for every lab test that takes that path, and
for random tables). The timing itself is a benchmark (benchmarks/startup.py), never a test.
"""
import io
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gshlab.table import Table
from gshlab.tests_lab.catalog import TESTS
from gshlab.tests_lab.runfile import read_run_file, run_file

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numba", "pandas", "scipy", "matplotlib")


def _imported(tmp_path, *args) -> set:
    """The top-level packages a gshlab command imports (python -X importtime), run in the default mode."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), GSHLAB_JIT="auto", GSHLAB_BACKGROUND_COMPILE="0",
               GSHLAB_CACHE_DIR=str(tmp_path / "cache"))
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "gshlab", *args], capture_output=True,
                          text=True, env=env, cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr
    return {line.split("|")[-1].strip().split(".")[0] for line in done.stderr.splitlines()
            if line.startswith("import time:") and "|" in line}


@pytest.mark.parametrize("args", [
    ("triaxial", "--model", "vw", "--material", "karlsruhe", "--points", "20", "--csv", "q.csv"),
    ("triaxial", "--model", "gsh,vw", "--material", "karlsruhe", "--points", "20", "--csv", "q.csv", "--json",
     "q.json", "--verbose"),
    ("oedometer", "--model", "vw", "--unload-to", "100", "--points", "10", "--csv", "-"),
])
def test_a_short_command_loads_neither_numba_nor_pandas(tmp_path, args):
    loaded = _imported(tmp_path, *args)
    assert "numpy" in loaded and "gshlab" in loaded
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))


def test_a_figure_still_gets_pandas_and_matplotlib(tmp_path):
    loaded = _imported(tmp_path, "triaxial", "--model", "vw", "--points", "5", "--axial-strain", "0.01", "--plot",
                       "t.png")
    assert {"pandas", "matplotlib"} <= loaded and "numba" not in loaded


# ------------------------------------------------------------------------------------------------ the same bytes
def _runs():
    """Lab runs of every test the pandas-free path writes (triaxial, oedometer, run files): several models sharing
    a table (columns left out), undrained (u_pore), unloading segments, a path with shear (the full tensors)."""
    yield TESTS["triaxial"].lab_run({"model": "gsh,vw,kolymbas", "material": "karlsruhe", "points": 7})
    yield TESTS["triaxial"].lab_run({"model": "vw+igs", "drained": False, "axial_strain": 0.02, "points": 5})
    yield TESTS["triaxial"].lab_run({"model": "vw,kolymbas", "compression": False, "constant_p": True,
                                     "axial_strain": 0.02, "points": 5})
    yield TESTS["oedometer"].lab_run({"model": "gsh,vw", "material": "karlsruhe", "unload_to": 100.0,
                                      "reload_to": 400.0, "points": 5})
    for name in ("constant_p_shear", "stress_cycles_with_stops", "undrained_triaxial"):
        doc = read_run_file(str(ROOT / "docs" / "examples" / f"{name}.toml"))
        yield run_file(doc, "api", name)


def _csv(table) -> str:
    out = io.StringIO()
    table.to_csv(out, index=False, float_format="%.10g", lineterminator="\n")
    return out.getvalue()


def test_the_pandas_free_table_writes_what_pandas_writes():
    for run in _runs():
        frame, table = run.frame(), run.table()
        assert table.columns == list(frame.columns) and len(table) == len(frame)
        assert _csv(table) == _csv(frame)
        pd.testing.assert_frame_equal(table.to_pandas(), frame)


_FLOATS = st.floats(allow_nan=False, allow_infinity=False, width=64)
_TEXT = st.text(alphabet=st.sampled_from(list('ab ,"\'\n;é+-_.')), max_size=6)


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(st.integers(1, 6).flatmap(lambda n: st.tuples(
    st.lists(_FLOATS, min_size=n, max_size=n), st.lists(st.integers(-2**62, 2**62), min_size=n, max_size=n),
    st.lists(_TEXT, min_size=n, max_size=n), st.lists(st.booleans(), min_size=n, max_size=n), _TEXT)))
def test_random_tables_are_written_as_pandas_writes_them(columns):
    floats, ints, text, flags, label = columns
    data = {"model": label, "x": np.array(floats), "k": np.array(ints, dtype=np.int64), "name": np.array(text,
            dtype=object), "flag": np.array(flags), "odd, name": np.array(floats) * -1.0}
    assert _csv(Table(data)) == _csv(pd.DataFrame(data))


def _written(df) -> str:
    import tempfile

    from gshlab.io import write_csv

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "t.csv"
        write_csv(df, path)
        with open(path, encoding="utf-8", newline="") as fh:  # the bytes as they are (a \r stays a \r)
            return fh.read()


_ANY_TEXT = st.text(max_size=6)  # any unicode, \r and the separators included
_CELLS = st.one_of(st.none(), _FLOATS, _ANY_TEXT, st.integers(-5, 5), st.booleans(), st.just(float("nan")))


@settings(max_examples=40, deadline=None, derandomize=True, database=None)
@given(st.integers(0, 5).flatmap(lambda n: st.tuples(
    st.lists(_FLOATS, min_size=n, max_size=n), st.lists(st.integers(0, 2**63), min_size=n, max_size=n),
    st.lists(st.one_of(st.none(), _ANY_TEXT), min_size=n, max_size=n), st.lists(_CELLS, min_size=n, max_size=n),
    st.lists(st.booleans(), min_size=n, max_size=n))), _ANY_TEXT.filter(bool))
def test_write_csv_writes_a_data_frame_as_pandas_does(columns, name):
    floats, uints, text, mixed, flags = columns
    df = pd.DataFrame({"x": np.array(floats, dtype=float), "u": np.array(uints, dtype=np.uint64),
                       "s": pd.array(text, dtype="string"), "o": pd.Series(mixed, dtype=object),
                       "flag": np.array(flags, dtype=bool), f"{name} ": np.array(floats, dtype=float) / 3.0})
    assert _written(df) == _csv(df)
    # an object column's 1, 1.0 and True are three texts (one key of a dict); a table of one column writes its
    # empty fields as "" (csv's lone field): both found by hypothesis
    odd = pd.DataFrame({"o": pd.Series([1, True, 1.0, 0, False, 0.0, None, ""], dtype=object)})
    assert _written(odd) == _csv(odd)
    assert _written(odd.assign(x=1.5)) == _csv(odd.assign(x=1.5))


def test_write_csv_writes_long_tables_chunk_by_chunk_as_pandas_does(monkeypatch):
    import gshlab.table

    monkeypatch.setattr(gshlab.table, "CHUNK_ROWS", 7)
    rng = np.random.default_rng(1)
    df = pd.DataFrame({"model": np.repeat(["vw", "gsh,x"], 25), "step": np.arange(50), "q": rng.normal(size=50) * 1e3})
    assert _written(df) == _csv(df)
    # columns it does not know are written by pandas itself (a categorical, duplicate names)
    assert _written(df.astype({"model": "category"})) == _csv(df)
    twice = pd.concat([df, df["q"]], axis=1)
    assert _written(twice) == _csv(twice)
    dated = df.assign(when=pd.Timestamp("2026-12-22") + pd.to_timedelta(df["step"], unit="s"))
    assert _written(dated) == _csv(dated)


def _long_frame(n: int = 50):
    rng = np.random.default_rng(2)
    return pd.DataFrame({"model": np.repeat(["vw", "gsh,x"], n // 2), "step": np.arange(n),
                         "q": rng.normal(size=n) * 1e3, "note": ["é\n\"x\""] * n})


def test_a_long_table_s_second_half_formatted_by_a_forked_copy_is_the_same(monkeypatch):
    import gshlab.table

    monkeypatch.setattr(gshlab.table, "PARALLEL_ROWS", 10)
    monkeypatch.setattr(gshlab.table, "CHUNK_ROWS", 7)
    monkeypatch.setattr(gshlab.table, "_can_fork", lambda: True)  # (this process may hold threads of other tests)
    forks = []
    fork = os.fork
    monkeypatch.setattr(os, "fork", lambda: forks.append(1) or fork())
    df = _long_frame()
    assert _written(df) == _csv(df) and forks == [1]


def test_a_forked_formatter_that_fails_or_is_not_needed_costs_nothing_but_time(monkeypatch):
    import gshlab.table

    monkeypatch.setattr(gshlab.table, "PARALLEL_ROWS", 10)
    monkeypatch.setattr(gshlab.table, "_can_fork", lambda: True)
    parent, texts = os.getpid(), gshlab.table._texts

    def failing_in(where):
        def texts_(*a):
            if (os.getpid() != parent) == (where == "copy"):
                raise RuntimeError(f"fails in the {where}")
            return texts(*a)
        return texts_

    pids = []
    fork = os.fork
    monkeypatch.setattr(os, "fork", lambda: pids.append(fork()) or pids[-1])
    df = _long_frame()
    monkeypatch.setattr(gshlab.table, "_texts", failing_in("copy"))
    assert _written(df) == _csv(df)  # the copy failed: its half formatted here
    monkeypatch.setattr(gshlab.table, "_texts", failing_in("parent"))
    with pytest.raises(RuntimeError, match="fails in the parent"):
        _written(df)
    assert len(pids) == 2
    for pid in pids:  # each copy ended and was reaped (the second killed: its text was not needed)
        with pytest.raises(ChildProcessError):
            os.waitpid(pid, os.WNOHANG)


def test_no_copy_of_the_process_formats_beside_another_thread():
    import threading

    from gshlab.table import _can_fork

    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        assert not _can_fork()  # its locks would be copied held
    finally:
        stop.set()
        other.join()
