"""The CLI contract of SPEC: exit codes, one-line errors, atomic outputs, fast start-up, columns and metadata."""
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from gshlab.engine.result import BASE_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
ELASTIC = ("--model", "elastic", "--material", "reference-elastic")


def one_error_line(stderr: str) -> bool:
    lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
    return len(lines) == 1 and lines[0].startswith("Error:") and "Traceback" not in stderr


def test_import_of_the_cli_loads_no_heavy_library():
    code = ("import sys, gshlab.cli; heavy = [m for m in ('numpy', 'numba', 'pandas', 'matplotlib', 'scipy') "
            "if m in sys.modules]; print(','.join(heavy))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.stdout.strip() == ""


def test_help_and_version(cli):
    code, out, err = cli("--help")
    assert code == 0
    for cmd in ("triaxial", "oedometer", "cyclic", "run", "materials"):
        assert cmd in out
    code, out, _ = cli("--version")
    assert code == 0 and "gshlab" in out and "0.1" in out
    for cmd in ("triaxial", "oedometer", "cyclic", "run", "materials", "integrators"):
        code, out, err = cli(cmd, "--help")
        assert code == 0 and "Usage" in out, cmd


@pytest.mark.parametrize("args", [
    ("triaxial", "--model", "nosuchmodel"),
    ("triaxial", "--material", "nosuchmaterial"),
    ("triaxial", *ELASTIC, "--param", "nosuch=1"),
    ("triaxial", *ELASTIC, "--param", "nu=0.7"),
    ("triaxial", *ELASTIC, "--param", "E=-5"),
    ("triaxial", *ELASTIC, "--param", "E=abc"),
    ("triaxial", *ELASTIC, "--param", "E"),
    ("triaxial", *ELASTIC, "--p0", "-10"),
    ("triaxial", *ELASTIC, "--e0", "0"),
    ("triaxial", *ELASTIC, "--tol", "2"),
    ("triaxial", *ELASTIC, "--tol", "abc"),
    ("triaxial", *ELASTIC, "--axial-strain", "1.5"),
    ("triaxial", *ELASTIC, "--integrator", "nosuch"),
    ("triaxial", *ELASTIC, "--undrained", "--constant-p"),
    ("triaxial", "--nosuchoption"),
    ("oedometer", *ELASTIC, "--sigma0", "100"),
    ("oedometer", *ELASTIC, "--sigma-max", "50"),
    ("oedometer", *ELASTIC, "--unload-to", "5000"),
    ("cyclic", *ELASTIC, "--control", "stress"),
    ("cyclic", *ELASTIC, "--cycles", "0"),
    ("run", "no/such/file.toml"),
    ("nosuchcommand",),
])
def test_bad_input_gives_one_error_line_and_exit_2(cli, args):
    code, out, err = cli(*args)
    assert code == 2, (args, code, err)
    assert one_error_line(err), err


@pytest.mark.parametrize("text", [
    "model = [unclosed",
    "model = 'elastic'\nmaterial = 'reference-elastic'\nnosuchkey = 1\n[[segment]]\neps_a = {by = 0.01}\n"
    "sig_r = 'hold'",
    "model = 'elastic'\nmaterial = 'reference-elastic'\n[[segment]]\neps_a = {by = 0.01}",
    "model = 'elastic'\nmaterial = 'reference-elastic'\n[[segment]]\neps_a = {by = 0.01}\nsig_r = 'sometimes'",
    "model = 'elastic'\nmaterial = 'reference-elastic'\n[[segment]]\neps_a = {by = 0.01}\nsig_r = 'hold'\n"
    "stop = ['q >> 3']",
    "model = 'elastic'\nmaterial = 'reference-elastic'\n[[segment]]\neps_a = {by = 0.01}\nsig_r = 'hold'\n"
    "points = -3",
    "model = 'elastic'\nmaterial = 'reference-elastic'\n[start]\np0 = -1\n[[segment]]\neps_a = {by = 0.01}\n"
    "sig_r = 'hold'",
    "model = 'elastic'\nmaterial = 'reference-elastic'\n[[segment]]\nrepeat = 0\n[[segment.block]]\n"
    "eps_a = {by = 0.01}\nsig_r = 'hold'",
])
def test_malformed_path_files_are_refused(cli, tmp_path, text):
    f = tmp_path / "path.toml"
    f.write_text(text)
    code, out, err = cli("run", f)
    assert code == 2, err
    assert one_error_line(err), err


def test_bad_input_leaves_existing_output_untouched(cli, tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("precious\n")
    code, _, err = cli("triaxial", *ELASTIC, "--p0", "-1", "--csv", target)
    assert code == 2
    assert target.read_text() == "precious\n"


def test_numerical_failure_saves_partial_data_and_keeps_the_old_file(cli, tmp_path):
    target = tmp_path / "out.csv"
    meta = tmp_path / "out.json"
    target.write_text("precious\n")
    code, _, err = cli("triaxial", *ELASTIC, "--max-steps", "3", "--csv", target, "--json", meta)
    assert code == 1
    assert "FAILED" in err and "Traceback" not in err
    assert target.read_text() == "precious\n"
    partial = tmp_path / "out.partial.csv"
    df = pd.read_csv(partial)
    assert len(df) >= 1 and list(df.columns[:12]) == BASE_COLUMNS
    m = json.loads((tmp_path / "out.partial.json").read_text())
    assert m["stopped"]["kind"] == "failure" and m["stopped"]["reason"] == "max_steps" and m["partial"] is True
    assert not meta.exists()


def test_physical_limit_is_exit_0_with_named_stop(cli, tmp_path):
    f = tmp_path / "unload.toml"
    f.write_text("model = 'hypoelastic'\nmaterial = 'reference-elastic'\n[start]\np0 = 100\n"
                 "[[segment]]\nsig_a = {by = -300}\nsig_r = {by = -300}\npoints = 30\n")
    out_csv, out_json = tmp_path / "u.csv", tmp_path / "u.json"
    code, _, err = cli("run", f, "--csv", out_csv, "--json", out_json)
    assert code == 0
    assert "p_zero" in err and "physical limit" in err
    m = json.loads(out_json.read_text())
    assert m["stopped"]["reason"] == "p_zero" and m["stopped"]["kind"] == "limit"
    df = pd.read_csv(out_csv)
    assert df.p.iloc[-1] == pytest.approx(0.0, abs=1e-6) and (df.p >= -1e-9).all()


def test_triaxial_csv_and_json_follow_the_spec(cli, tmp_path):
    csv, meta = tmp_path / "t.csv", tmp_path / "t.json"
    code, _, err = cli("triaxial", *ELASTIC, "--axial-strain", "0.01", "--csv", csv, "--json", meta,
                       "--plot", tmp_path / "t.png")
    assert code == 0, err
    df = pd.read_csv(csv)
    assert list(df.columns[:12]) == BASE_COLUMNS
    assert (tmp_path / "t.png").stat().st_size > 10_000
    m = json.loads(meta.read_text())
    for key in ("gshlab_version", "command", "models", "params", "path", "tol", "integrator", "effects", "dropped",
                "error_estimate", "steps", "rhs_evals", "seconds"):
        assert key in m, key
    assert "stopped" not in m
    assert m["params"]["elastic"] == {"E": 100000.0, "nu": 0.25}


def test_undrained_has_u_pore_and_cyclic_has_cycle(cli, tmp_path):
    code, out, err = cli("triaxial", *ELASTIC, "--undrained", "--axial-strain", "0.01", "--csv", "-")
    assert code == 0
    from io import StringIO

    df = pd.read_csv(StringIO(out))
    assert "u_pore" in df.columns and list(df.columns[:12]) == BASE_COLUMNS
    code, out, err = cli("cyclic", *ELASTIC, "--cycles", "3", "--csv", "-")
    assert code == 0
    df = pd.read_csv(StringIO(out))
    assert sorted(df.cycle.unique()) == [1, 2, 3] and "u_pore" in df.columns


def test_stdout_csv_is_clean_and_summary_goes_to_stderr(cli):
    code, out, err = cli("oedometer", *ELASTIC, "--csv", "-")
    assert code == 0
    assert out.splitlines()[0].startswith("model,step,eps_a")
    assert "elastic" in err


def test_examples_parse_and_run_with_the_reference_model(cli, tmp_path):
    for f in sorted((ROOT / "docs" / "examples").glob("*.toml")):
        code, _, err = cli("run", f, "--model", "elastic", "--material", "reference-elastic", "--csv",
                           tmp_path / "x.csv")
        assert code == 0, (f.name, err)


def test_materials_lists_values_units_and_sources(cli):
    code, out, err = cli("materials")
    assert code == 0
    assert "karlsruhe" in out and "phi_c" in out and "[pub]" in out
    sources = [x for x in out.splitlines() if "]  source: " in x or re.match(r" {11}\S", x)]  # and continuations
    assert len(sources) > 40 and max(map(len, sources)) <= 120  # wrapped paragraphs (GSH's was one 1,700-char line)
    code, out, err = cli("materials", "--json")
    data = json.loads(out)
    gsh = next(d for d in data if d["name"] == "karlsruhe")["models"]["gsh"]["source"]
    assert len(gsh) > 1000 and " ".join(gsh.split()) in " ".join(cli("materials", "karlsruhe")[1].split())
    names = {d["name"] for d in data}
    for n in ("karlsruhe", "hochstetten", "toyoura", "hostun", "karlsruhe-fine", "wu-dense-karlsruhe", "wu-02",
              "wu-05", "wu-06"):
        assert n in names


def test_outputs_get_ordinary_file_permissions(cli, tmp_path):
    import os
    import stat

    out = tmp_path / "t.csv"
    code, _, err = cli("triaxial", *ELASTIC, "--axial-strain", "0.001", "--points", "3", "--csv", out)
    assert code == 0, err
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~umask
