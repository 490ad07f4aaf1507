"""One units convention: every column of every table a command writes has its unit in the one mapping
(gshlab.tests_lab.units), the JSON of every command lists the units of the tables it wrote, and the printed tables
show them."""
import json

import pandas as pd
import pytest

from gshlab.tests_lab.metrics import METRIC_NAMES, PROBE_METRICS
from gshlab.tests_lab.units import STIFFNESSES, STRAINS, UNITS, printed_table, unknown

SHEAR_FILE = """name = "shear"
model = ["gsh", "vw"]
material = "karlsruhe"
u_pore = true
[start]
p0 = 100.0
[[segment]]
eps_12 = { by = 0.002 }
sig_a = "hold"
eps_r = "hold"
points = 5
"""

#: (command, the table options it writes); every table and the JSON go to files
COMMANDS = [
    (("triaxial", "--model", "gsh,vw", "--axial-strain", "0.01", "--points", "3"), ()),
    (("triaxial", "--undrained", "--model", "gsh", "--effects", "all", "--axial-strain", "0.001", "--points", "3"),
     ()),
    (("triaxial", "--model", "vw+igs", "--axial-strain", "0.001", "--points", "3"), ()),
    (("oedometer", "--model", "vw", "--sigma-max", "200", "--unload-to", "150", "--points", "3"), ()),
    (("cyclic", "--model", "vw", "--cycles", "2", "--points-per-cycle", "8"), ("--table",)),
    (("dss", "--model", "vw", "--gamma-max", "0.01", "--points", "3"), ()),
    (("dss", "--model", "vw+igs", "--undrained", "--cyclic", "--csr", "0.1", "--cycles", "2", "--e0", "0.85"),
     ("--table",)),
    (("moduli", "--model", "gsh,vw+igs"), ()),
    (("yield", "--model", "gsh,vw", "--lode-angles", "3"), ()),
    (("envelope", "--model", "vw", "--directions", "8"), ()),
    (("compare", "triaxial", "--model", "vw,elastic", "--material", "vw=karlsruhe,elastic=reference-elastic",
      "--axial-strain", "0.01", "--points", "3"), ("--metrics",)),
    (("compare", "triaxial", "--undrained", "--model", "vw", "--axial-strain", "0.02", "--points", "10"),
     ("--metrics",)),
    (("compare", "oedometer", "--model", "vw", "--sigma-max", "200", "--unload-to", "150", "--points", "3"),
     ("--metrics",)),
    (("compare", "cyclic", "--model", "vw", "--cycles", "2", "--drained"), ("--metrics", "--table")),
    (("compare", "dss", "--model", "vw", "--undrained", "--gamma-max", "0.001", "--points", "3"), ("--metrics",)),
]


def _written(tmp_path, cli, args, tables):
    paths = {"--csv": tmp_path / "t.csv", **{t: tmp_path / f"{t[2:]}.csv" for t in tables}}
    extra = [x for k, v in paths.items() for x in (k, v)]
    code, out, err = cli(*args, *extra, "--json", tmp_path / "t.json")
    assert code == 0, err
    return [pd.read_csv(p) for p in paths.values()], json.loads((tmp_path / "t.json").read_text())


@pytest.mark.parametrize("args,tables", COMMANDS, ids=lambda x: " ".join(x[:3]) if x else "")
def test_every_column_of_every_table_has_its_unit_in_the_json(cli, tmp_path, args, tables):
    frames, meta = _written(tmp_path, cli, args, tables)
    for df in frames:
        assert not unknown(df.columns), unknown(df.columns)
        assert {c: meta["units"][c] for c in df.columns} == {c: UNITS[c] for c in df.columns}
    if "--metrics" in tables:  # the comparison's metrics too: value and difference are in each row's unit
        m = frames[1]
        assert all(meta["units"][name] == unit for name, unit in zip(m.metric, m.unit))


def test_a_run_file_with_shear_and_u_pore_has_every_unit(cli, tmp_path):
    f = tmp_path / "p.toml"
    f.write_text(SHEAR_FILE)
    (df,), meta = _written(tmp_path, cli, ("run", f), ())
    assert not unknown(df.columns) and set(df.columns) <= set(meta["units"])


def test_the_python_metadata_has_the_units_too():
    import gshlab

    df = gshlab.cyclic(model="vw", cycles=2)
    meta = df.attrs["gshlab"]
    assert meta["units"]["p"] == "kPa" and meta["units"]["eps_a"] == "-" and meta["units"]["time"] == "s"
    assert meta["units"]["G_sec"] == "kPa"  # the per-cycle table (meta["cycles"]) is described as well


def test_sweep_tables_and_keys_have_their_units(cli, tmp_path):
    out = {k: tmp_path / f"{k}.csv" for k in ("csv", "summary", "table")}
    code, _, err = cli("sweep", "cyclic", "--model", "vw", "--cycles", "2", "--grid", "p0=50,100", "--grid",
                       "hs=1000,2000", "-q", "--jobs", "1", *[x for k, v in out.items() for x in (f"--{k}", v)],
                       "--json", tmp_path / "s.json")
    assert code == 0, err
    units = json.loads((tmp_path / "s.json").read_text())["units"]
    assert units["p0"] == "kPa" and units["hs"] == "MPa"  # the keys, from their declarations
    for path in out.values():
        cols = [c for c in pd.read_csv(path).columns if c not in ("p0", "hs")]
        assert not unknown(cols) and {c: units[c] for c in cols} == {c: UNITS[c] for c in cols}


def test_every_metric_has_a_unit_and_every_printed_conversion_is_of_a_known_column():
    names = {m for names in METRIC_NAMES.values() for m in names} | set(PROBE_METRICS)
    assert not unknown(names)
    assert all(UNITS[c] == "-" for c in STRAINS) and all(UNITS[c] == "kPa" for c in STIFFNESSES)


def test_printed_tables_name_their_units(cli):
    code, out, err = cli("moduli", "--model", "vw")
    assert code == 0, err
    header = out.splitlines()[0]
    assert "E_v [MPa]" in header and "sig_v [kPa]" in header and "nu_vh" in header
    code, out, err = cli("yield", "--model", "vw", "--lode-angles", "2")
    assert "phi_tc_deg [°]" in out.splitlines()[0] and "p [kPa]" in out.splitlines()[0]
    t = printed_table(pd.DataFrame({"eps_a": [0.01], "E50": [2.5e4], "p": [100.0]}))
    assert t.split() == ["eps_a", "[%]", "E50", "[MPa]", "p", "[kPa]", "1", "25", "100"]
