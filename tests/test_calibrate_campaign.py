"""Calibration campaigns: synthetic lab data (curves made by gshlab with known parameters, written in % and MPa with
lab headers, dilation positive, and measurement noise) fitted jointly; the start-state provenance; admissibility
penalties; the global search; every way the input can be bad."""
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import gshlab
from gshlab.errors import InputError
from gshlab.studies.calibrate import calibrate_campaign, fit_tests
from gshlab.studies.campaign import read_campaign

TRUE = {"hs": 3000.0}  # Karlsruhe sand (PHYSICS §H2) with another granulate hardness
KARLSRUHE = {"phi_c": 30.0, "hs": 5800.0, "n": 0.28, "ec0": 0.84}
TRIAXIALS = (("TD1", 50.0, 0.62), ("TD2", 100.0, 0.65), ("TD3", 200.0, 0.68))
HEADERS = {"eps_a": "Axial strain (%)", "q": "Deviator stress (MPa)", "eps_v": "Vol. strain (%) dil+",
           "p": "p' (kPa)"}

CAMPAIGN = """\
model = "vw"
material = "karlsruhe"
fit = ["phi_c", "hs", "n", "ec0"]
[bounds]
hs = [1000.0, 9000.0]
[[test]]
name = "TD1"
kind = "triaxial"
file = "td1.csv"
drained = true
p0 = 50.0
e0 = 0.62
columns = { eps_a = "Axial strain (%)", eps_v = "Vol. strain (%) dil+", q = "Deviator stress (MPa)" }
units = { eps_a = "%", eps_v = "%", q = "MPa" }
signs = { eps_v = -1 }
weight = 1.0
[[test]]
name = "TD2"
kind = "triaxial"
file = "td2.csv"
drained = true
p0 = 100.0
e0 = 0.65
columns = { eps_a = "Axial strain (%)", eps_v = "Vol. strain (%) dil+", q = "Deviator stress (MPa)" }
units = { eps_a = "%", eps_v = "%", q = "MPa" }
signs = { eps_v = -1 }
[[test]]
name = "TD3"
kind = "triaxial"
file = "td3.csv"
drained = true
e0 = 0.68
columns = { eps_a = "Axial strain (%)", eps_v = "Vol. strain (%) dil+", q = "Deviator stress (MPa)", p = "p' (kPa)" }
units = { eps_a = "%", eps_v = "%", q = "MPa" }
signs = { eps_v = -1 }
[[test]]
name = "OE1"
kind = "oedometer"
file = "oe1.csv"
sigma0 = [25.0, 12.5]
e0 = 0.73
columns = { e = "e", sig_a = "sigv_MPa" }
units = { sig_a = "MPa" }
[[test]]
name = "OE2"
kind = "oedometer"
file = "oe2.csv"
K0 = 0.5
e0 = 0.66
columns = { eps_a = "settlement (%)", sig_a = "sigv_MPa" }
units = { sig_a = "MPa", eps_a = "%" }
"""


def one_error_line(stderr: str) -> bool:
    lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
    return len(lines) == 1 and lines[0].startswith("Error:") and "Traceback" not in stderr


def engineering(strain):
    """gshlab's logarithmic strain -> the lab's nominal one (Δh/h0, ΔV/V0), compression positive."""
    return -np.expm1(-np.asarray(strain, float))


def write_lab_data(folder, params=TRUE, seed=7):
    """The campaign's five files as a lab writes them: engineering strains in %, MPa, its own headers, dilation
    positive, noise of a
    good laboratory (1 kPa on q, 0.02 % on ε_v, 2·10⁻⁴ on e and ε_a of the oedometer) except in the first row, where
    the gauges were zeroed and the start written on the test sheet."""
    rng = np.random.default_rng(seed)

    def noise(scale, n):
        return np.concatenate([[0.0], rng.normal(0.0, scale, n - 1)])

    for name, p0, e0 in TRIAXIALS:
        df = gshlab.triaxial(model="vw", material="karlsruhe", params=params, p0=p0, e0=e0, axial_strain=0.15,
                             points=30)
        q = df["q"] + noise(1.0, len(df))
        lab = pd.DataFrame({HEADERS["eps_a"]: 100.0 * engineering(df["eps_a"]), HEADERS["q"]: q / 1000.0,
                            HEADERS["eps_v"]: -100.0 * engineering(df["eps_v"] + noise(2e-4, len(df))),
                            HEADERS["p"]: p0 + q / 3.0})
        lab.round(6).to_csv(folder / f"{name.lower()}.csv", index=False)
    for name, sigma0, e0, col in (("OE1", (25.0, 12.5), 0.73, "e"), ("OE2", (20.0, 10.0), 0.66, "eps_a")):
        df = gshlab.oedometer(model="vw", material="karlsruhe", params=params, sigma0=sigma0, e0=e0,
                              sigma_max=2000.0, points=25)
        noisy = df[col] + noise(2e-4, len(df))
        lab = pd.DataFrame({"sigv_MPa": df["sig_a"] / 1000.0,
                            ("e" if col == "e" else "settlement (%)"): noisy if col == "e" else
                            100.0 * engineering(noisy)})
        lab.round(7).to_csv(folder / f"{name.lower()}.csv", index=False)
    (folder / "campaign.toml").write_text(CAMPAIGN)
    return folder / "campaign.toml"


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lab")
    return write_lab_data(folder)


@pytest.fixture(scope="module")
def fitted(lab):
    return calibrate_campaign(str(lab))


def test_joint_fit_recovers_the_parameters_within_their_standard_errors(fitted):
    rep = fitted.report
    assert rep["optimizer"]["success"], rep["optimizer"]
    truth = {**KARLSRUHE, **TRUE}
    for name, f in rep["fitted"].items():
        assert f["initial"] == KARLSRUHE[name]  # from the material's values
        se = f["std_error"]
        assert se is not None and se > 0.0, name
        assert abs(f["value"] - truth[name]) <= 3.0 * se, (name, f["value"], truth[name], se)
        # ... and the estimate is not uselessly wide: a few per cent at most (hs, the weakest, ~4 %)
        assert se <= {"phi_c": 0.01, "hs": 0.1, "n": 0.03, "ec0": 0.01}[name] * truth[name], (name, se)
    assert rep["values"] == {k: f["value"] for k, f in rep["fitted"].items()}  # SPEC: values
    assert rep["uncertainty"]["identifiable"] is True
    assert rep["quality"]["rms_scaled"] < 0.2 * rep["quality"]["rms_scaled_initial"]


def test_the_standard_errors_are_those_of_the_known_noise(fitted):
    """The reported errors against the linear theory with the noise the data were made with (first row exact):
    cov = A⁻¹ Jᵀ Σ J A⁻¹ at the fitted values — neither much smaller nor much larger."""
    from gshlab.studies.calibrate import _jacobian, _Problem

    noise = {"q": 1.0, "eps_v": 2e-4, "e": 2e-4, "eps_a": 2e-4}
    names = list(fitted.values)
    x = np.array([fitted.values[n] for n in names])
    m0 = gshlab.build_model("vw", "karlsruhe")
    prob = _Problem(fitted.tests, "vw", names, {}, dict(m0.params), "test")
    r = prob.residuals(x)
    J, _ = _jacobian(prob, x, r, np.full(4, -np.inf), np.full(4, np.inf), 1e-3)
    sigma = np.concatenate([np.r_[0.0, np.full(len(t.data) - 1, prob.weights[k][c] * noise[c] / prob.spans[k][c])]
                            for k, t in enumerate(fitted.tests) for c in t.columns])
    A = np.linalg.inv(J.T @ J)
    expected = np.sqrt(np.diag(A @ (J.T @ (sigma[:, None] ** 2 * J)) @ A))
    got = np.array([fitted.report["fitted"][n]["std_error"] for n in names])
    assert np.all(got > 0.7 * expected) and np.all(got < 1.4 * expected), dict(zip(names, got / expected))


def test_misfit_per_test_and_column_in_gshlab_units_and_the_datas(fitted):
    tests = {t["name"]: t for t in fitted.report["tests"]}
    assert list(tests) == ["TD1", "TD2", "TD3", "OE1", "OE2"]
    q = tests["TD2"]["columns"]["q"]
    assert q["unit"] == "kPa" and q["data_unit"] == "MPa"
    assert q["rms_data"] == pytest.approx(q["rms"] / 1000.0)
    assert 0.5 < q["rms"] < 2.0  # the 1 kPa noise, not more: the fit is as good as the data
    ev = tests["TD1"]["columns"]["eps_v"]
    assert ev["unit"] == "-" and ev["data_unit"] == "%" and ev["rms_data"] == pytest.approx(100.0 * ev["rms"])
    assert 1e-4 < ev["rms"] < 4e-4
    assert list(tests["TD3"]["columns"]) == ["q", "eps_v"]  # p is read for the start, not fitted
    assert list(tests["OE1"]["columns"]) == ["e"] and list(tests["OE2"]["columns"]) == ["eps_a"]
    for t in tests.values():
        for c in t["columns"].values():
            assert c["r2"] > 0.99


def test_every_start_value_says_where_it_came_from(fitted):
    start = {t["name"]: t["start"] for t in fitted.report["tests"]}
    assert start["TD1"] == {"p0": {"value": 50.0, "source": "campaign"}, "e0": {"value": 0.62, "source": "campaign"}}
    assert start["TD3"]["p0"] == {"value": 200.0, "source": "data", "column": "p, q"}  # q = 0: isotropic
    assert start["OE1"]["sigma0"] == {"value": [25.0, 12.5], "source": "campaign"}
    assert start["OE2"]["sigma0"] == {"value": [20.0, 10.0], "source": "data", "column": "sig_a", "K0": 0.5}
    sources = {e["source"] for s in start.values() for e in s.values()}
    assert sources == {"campaign", "data"}  # never assumed


def test_campaign_through_the_cli_writes_report_figure_and_curves(cli, lab, tmp_path):
    js, png, csv = tmp_path / "fit.json", tmp_path / "fit.png", tmp_path / "fit.csv"
    code, out, err = cli("calibrate", "--campaign", lab, "--json", js, "--plot", png, "--csv", csv)
    assert code == 0, err
    rep = json.loads(js.read_text())
    assert set(rep["values"]) == {"phi_c", "hs", "n", "ec0"} and rep["campaign"] == str(lab)
    assert rep["tests"][3]["columns"]["e"]["rms"] > 0.0
    assert rep["optimizer"]["model_runs"] >= 5 * rep["optimizer"]["local"]["evaluations"]
    assert png.stat().st_size > 30_000
    table = pd.read_csv(csv)
    assert list(table.columns[:3]) == ["test", "kind", "model"]
    assert set(table["test"]) == {"TD1", "TD2", "TD3", "OE1", "OE2"}
    assert "TD2" in out and "hs =" in out and "RMS" in out and "MPa" in out


def test_an_oedometer_is_fitted_on_e_at_the_measured_axial_stress(fitted):
    """σ_a is the control: the simulated e, read at each measured σ_a, is what is compared."""
    k = [t.name for t in fitted.tests].index("OE1")
    meas, sim = fitted.tests[k].data, fitted.fitted[k]
    e_at = np.interp(meas["sig_a"], sim["sig_a"], sim["e"])
    rms = float(np.sqrt(np.mean((e_at - meas["e"]) ** 2)))
    assert rms == pytest.approx(fitted.report["tests"][k]["columns"]["e"]["rms"], rel=0.05)


def test_a_weight_scales_a_tests_share_of_the_cost(lab):
    camp = read_campaign(str(lab))
    one = [t for t in camp.tests if t.name == "TD1"]
    costs, rms = [], []
    for w in (1.0, 2.5):
        one[0].weight = w
        cal = fit_tests(one, "vw", ["hs"], material="karlsruhe", max_evals=1)
        rms.append(cal.report["quality"]["rms_scaled_initial"])
        costs.append(rms[-1] ** 2 * w)  # Σ r² at the start: rms_scaled² times the summed weights
    assert costs[1] == pytest.approx(2.5 * costs[0], rel=1e-9)
    assert rms[1] == pytest.approx(rms[0], rel=1e-12)  # the misfit measure itself does not depend on the weights


# ---------------------------------------------------------------------------------------------- admissibility, budgets
def test_a_start_outside_the_void_ratio_window_is_bad_input(lab, tmp_path):
    text = lab.read_text().replace("e0 = 0.73", "e0 = 1.2")
    (tmp_path / "c.toml").write_text(text)
    for f in lab.parent.glob("*.csv"):
        (tmp_path / f.name).write_bytes(f.read_bytes())
    with pytest.raises(InputError, match=r"not admissible for vw: OE1: e0 <= e_i\(p0\)"):
        calibrate_campaign(str(tmp_path / "c.toml"))


def _far(lab, tmp_path):
    """The campaign fitting phi_c and hs from far away (40°, 20000 MPa) within wide bounds."""
    text = lab.read_text().replace('fit = ["phi_c", "hs", "n", "ec0"]', 'fit = ["phi_c", "hs"]\n[params]\n'
                                   'phi_c = 40.0\nhs = 20000.0').replace("hs = [1000.0, 9000.0]",
                                                                          "hs = [500.0, 30000.0]\nphi_c = [25.0, 42.0]")
    (tmp_path / "far.toml").write_text(text)
    for f in lab.parent.glob("*.csv"):
        (tmp_path / f.name).write_bytes(f.read_bytes())
    return tmp_path / "far.toml"


def test_a_search_on_its_budget_has_not_converged_and_writes_partials(cli, lab, tmp_path):
    js, png = tmp_path / "fit.json", tmp_path / "fit.png"
    code, _, err = cli("calibrate", "--campaign", lab, "--max-evals", "3", "--json", js, "--plot", png)
    assert code == 1 and "did not converge" in err
    assert (tmp_path / "fit.partial.json").exists() and (tmp_path / "fit.partial.png").exists()
    assert not js.exists() and not png.exists()
    rep = json.loads((tmp_path / "fit.partial.json").read_text())
    assert rep["optimizer"]["success"] is False and rep["optimizer"]["local"]["status"] == 0
    code, _, err = cli("calibrate", "--campaign", _far(lab, tmp_path), "--global", "--global-evals", "40", "--json",
                       js)
    assert code == 1 and "global search stopped at its budget of 40" in err, err
    assert not js.exists()


# ---------------------------------------------------------------------------------------------- bad input
def _variant(lab, tmp_path, old, new):
    text = lab.read_text()
    assert old in text, old
    (tmp_path / "c.toml").write_text(text.replace(old, new, 1))
    for f in lab.parent.glob("*.csv"):
        (tmp_path / f.name).write_bytes(f.read_bytes())
    return tmp_path / "c.toml"


@pytest.mark.parametrize("old, new, message", [
    ("p0 = 50.0\n", "", "campaign test 'TD1': the start state is incomplete: the start stress"),
    ("e0 = 0.62\n", "", "campaign test 'TD1': the start state is incomplete: the start void ratio"),
    ("K0 = 0.5\n", "", "campaign test 'OE2': the start state is incomplete: the start radial stress"),
    ('"Deviator stress (MPa)" }', '"q_MPa" }', r"column 'q_MPa' \(for q\) is not in .*td1.csv \(read as comma-separated\); it has: "
                                    "Axial strain"),
    ("drained = true\np0 = 50.0", "drianed = true\np0 = 50.0", "campaign test 'TD1': unknown key 'drianed'"),
    ("drained = true\np0 = 50.0", 'drained = "yes"\np0 = 50.0', "campaign test 'TD1': drained must be true or false"),
    ("p0 = 50.0", "p0 = -5.0", "campaign test 'TD1': p0 = -5 kPa is outside its range"),
    ("p0 = 50.0", "p0 = 50.0\nmaterial = \"toyoura\"", "'TD1': material is set once for the whole campaign"),
    ('units = { sig_a = "MPa" }', 'units = { sig_a = "bar" }', "units.sig_a = 'bar': a stress takes"),
    ("signs = { eps_v = -1 }", "signs = { eps_v = -2 }", "signs.eps_v must be 1 or -1"),
    ("K0 = 0.5", "K0 = 0.5\nsigma0 = [20.0, 10.0]", "'OE2': K0 and sigma0/p0 both set the start stress"),
    ("p0 = 50.0", "p0 = 50.0\nK0 = 0.5", "'TD1': K0 .* belongs to oedometer tests"),
    ('kind = "triaxial"', 'kind = "shear box"', "'TD1': kind must be one of triaxial, oedometer, cyclic"),
    ('model = "vw"', 'model = "vw"\nseed = 3', "the campaign: unknown key 'seed'"),
    ('hs = [1000.0, 9000.0]', 'beta = [1.0, 2.0]', "bounds beta: not a fitted parameter"),
    ('hs = [1000.0, 9000.0]', 'hs = [1000.0]', r"bounds.hs must be two numbers \[low, high\]"),
    ('fit = ["phi_c", "hs", "n", "ec0"]', 'fit = ["phi", "hs"]', "fit phi: model vw has no parameter 'phi'"),
    ('name = "TD2"', 'name = "TD1"', "two campaign tests are named 'TD1'"),
    ('file = "td1.csv"', 'file = "nope.csv"', "campaign test 'TD1': file not found: .*nope.csv"),
    ('weight = 1.0', 'weight = 0.0', r"'TD1': weight = 0 is outside its range \(0, 1e\+06\]"),
    ('K0 = 0.5', 'K0 = "half"', "'OE2': K0 must be a number"),
    ('weight = 1.0', 'fit_columns = ["eps_a"]', "'TD1': eps_a is the control of this test"),
])
def test_bad_campaigns_are_one_error_line_exit_2_and_write_nothing(cli, lab, tmp_path, old, new, message):
    import re

    path = _variant(lab, tmp_path, old, new)
    js = tmp_path / "fit.json"
    code, _, err = cli("calibrate", "--campaign", path, "--json", js)
    assert code == 2 and one_error_line(err), err
    assert re.search(message, err), err
    assert not js.exists() and not (tmp_path / "fit.partial.json").exists()


def test_the_global_search_needs_finite_bounds(cli, lab, tmp_path):
    path = _variant(lab, tmp_path, "hs = [1000.0, 9000.0]", "phi_c = [25.0, 40.0]")
    code, _, err = cli("calibrate", "--campaign", path, "--global")
    # the box it searches is the user's: n's admissible range (0, 1) is not a box a sand's n is looked for in
    assert code == 2 and one_error_line(err) and "finite bounds" in err and "for hs, n, ec0 (" in err, err


# ---------------------------------------------------------------------------------------------- the worked example
EXAMPLE = Path(__file__).resolve().parents[1] / "docs" / "examples" / "calibration"


def test_the_worked_examples_data_are_what_its_script_makes(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_data", EXAMPLE / "make_data.py")
    make = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make)
    make.main(tmp_path)
    for f in sorted(EXAMPLE.glob("*.csv")):
        assert (tmp_path / f.name).read_text() == f.read_text(), f.name


def test_the_worked_example_fits_all_eight_parameters(cli, tmp_path):
    """docs/calibration.md: every value within three standard errors of the parameters the data were made with."""
    truth = {"phi_c": 32.0, "hs": 3000.0, "n": 0.30, "ed0": 0.50, "ec0": 0.80, "ei0": 0.95, "alpha": 0.16, "beta": 1.2}
    code, out, err = cli("calibrate", "--campaign", EXAMPLE / "campaign.toml", "--json", tmp_path / "fit.json")
    assert code == 0, err
    rep = json.loads((tmp_path / "fit.json").read_text())
    for name, f in rep["fitted"].items():
        assert abs(f["value"] - truth[name]) <= 3.0 * f["std_error"], name
    for t in rep["tests"]:
        for col, q in t["columns"].items():
            assert q["rms_data"] < {"q": 2.0, "eps_v": 0.03, "e": 5e-4, "eps_a": 0.03}[col], (t["name"], col)
    assert "hs–ei0" in " ".join(rep["notes"])  # the correlation the docs discuss


# ---------------------------------------------------------------------------------------------- lab spreadsheets
def _european(src, dst):
    """A lab file as a European spreadsheet exports it: ';' between cells, decimal commas."""
    pd.read_csv(src).to_csv(dst, sep=";", decimal=",", index=False)


def test_a_semicolon_file_with_decimal_commas_is_read_as_such(lab, tmp_path):
    """#26 item 5: such a file gave "column 'Axial strain (%)' … is not in …; it has: Axial strain (%);Deviator
    stress (kPa);…" — the whole header was one column."""
    from gshlab.tests_lab.tables import read_table, table_spec

    folder = lab.parent
    _european(folder / "td1.csv", tmp_path / "td1.csv")
    assert ";" in (tmp_path / "td1.csv").read_text().splitlines()[0] and "0," in (tmp_path / "td1.csv").read_text()
    desc = {"file": "td1.csv", "columns": {"eps_a": HEADERS["eps_a"], "q": HEADERS["q"], "eps_v": HEADERS["eps_v"]},
            "units": {"eps_a": "%", "eps_v": "%", "q": "MPa"}, "signs": {"eps_v": -1}}
    from gshlab.studies.measured import MEASURED

    eu = read_table(table_spec(desc, MEASURED, "t", str(tmp_path)), MEASURED)
    ref = read_table(table_spec(desc, MEASURED, "t", str(folder)), MEASURED)
    pd.testing.assert_frame_equal(eu, ref)
    assert eu.attrs["dialect"] == {"separator": ";", "decimal": ","}
    # through a campaign: the report says how the file was read
    text = lab.read_text().replace('file = "td1.csv"', f'file = "{tmp_path / "td1.csv"}"')
    (tmp_path / "c.toml").write_text(text)
    cal = calibrate_campaign(str(tmp_path / "c.toml"), base_dir=str(folder), max_evals=1, starts=1)
    assert cal.report["tests"][0]["read"]["dialect"] == {"separator": ";", "decimal": ","}
    # a column that is not there: the message names the dialect it read the header with
    bad = dict(desc, columns={**desc["columns"], "eps_a": "Axial strain"})
    with pytest.raises(InputError, match=r"column 'Axial strain' \(for eps_a\) is not in .* \(read as ';'-separated "
                                         r"with decimal commas\); it has: Axial strain \(%\), "):
        read_table(table_spec(bad, MEASURED, "t", str(tmp_path)), MEASURED)


def test_blank_tail_rows_of_a_gshlab_csv_are_dropped_and_counted(cli, tmp_path):
    """#26 item 5: blank rows at the end of a --data file gave "holds non-finite values"; the campaign form dropped
    them silently. Both drop them now and say how many."""
    data = tmp_path / "d.csv"
    df = gshlab.triaxial(model="vw", axial_strain=0.05, points=10)
    df.to_csv(data, index=False)
    with open(data, "a") as fh:
        fh.write("," * (len(df.columns) - 1) + "\n" + "\n" + "," * (len(df.columns) - 1) + "\n")
    code, out, err = cli("calibrate", "--model", "vw", "--data", data, "--fit", "hs", "--param", "hs=4000",
                         "--starts", "1", "--json", tmp_path / "f.json")
    assert code == 0, err
    rep = json.loads((tmp_path / "f.json").read_text())
    assert rep["tests"][0]["rows"] == len(df) and rep["tests"][0]["read"]["blank_rows_dropped"] == 3
    assert any(n == f"{data}: 3 blank rows dropped from its end" for n in rep["notes"]), rep["notes"]
    assert rep["values"]["hs"] == pytest.approx(5800.0, rel=1e-4)
    # a cell that says nan is not a blank: it is refused, naming the place
    text = data.read_text().splitlines()
    text[3] = ",".join(["nan"] * len(df.columns))
    data.write_text("\n".join(text) + "\n")
    code, out, err = cli("calibrate", "--model", "vw", "--data", data, "--fit", "hs")
    assert code == 2 and one_error_line(err) and "row 3" in err and "'nan' is not a number" in err, err


def test_the_campaign_form_says_how_many_blank_rows_it_dropped(lab, tmp_path):
    folder = lab.parent
    text = (folder / "td2.csv").read_text()
    (tmp_path / "td2.csv").write_text(text + ",,,\n,,,\n,,,\n")
    (tmp_path / "c.toml").write_text(lab.read_text().replace('file = "td2.csv"',
                                                             f'file = "{tmp_path / "td2.csv"}"'))
    cal = calibrate_campaign(str(tmp_path / "c.toml"), base_dir=str(folder), max_evals=1, starts=1)
    td2 = next(t for t in cal.report["tests"] if t["name"] == "TD2")
    assert td2["read"]["blank_rows_dropped"] == 3
    assert any("TD2: 3 blank rows dropped from the end of" in n for n in cal.report["notes"]), cal.report["notes"]


def test_the_fit_figure_draws_a_files_strains_in_its_own_measure(fitted):
    """#26 item 5: a file's 20 % engineering strain was drawn at 22.3 % (gshlab's logarithmic strain) under the label
    "axial strain"; the figure now draws engineering strains where the file has them, and says which."""
    import matplotlib

    matplotlib.use("Agg")
    fig = fitted.figure()
    ax = next(a for a in fig.axes if a.get_title().startswith("triaxial: deviator"))
    assert "engineering" in ax.get_xlabel(), ax.get_xlabel()
    measured = [ln for ln in ax.get_lines() if ln.get_linestyle() == "None"]
    top = max(float(np.max(ln.get_xdata())) for ln in measured)
    raw = max(pd.read_csv(t.table.path)[HEADERS["eps_a"]].max() for t in fitted.tests if t.kind.name == "triaxial")
    assert top == pytest.approx(raw, rel=1e-6)  # the file's own 13.9 %, not gshlab's logarithmic 15 %
    ev = next(a for a in fig.axes if a.get_title().startswith("triaxial: volumetric"))
    assert "engineering" in ev.get_ylabel()
    # gshlab's own CSVs are logarithmic: said so
    data = gshlab.triaxial(model="vw", axial_strain=0.05, points=10)
    own = gshlab.calibrate(data, model="vw", fit="hs", params={"hs": 4000.0}, starts=1).figure()
    assert all("logarithmic" in a.get_xlabel() for a in own.axes if "ε_a" in a.get_xlabel())
