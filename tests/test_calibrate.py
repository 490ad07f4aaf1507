"""Calibration: known parameters recovered from synthetic curves made by gshlab, options inferred from the curves,
the uncertainty estimate against the textbook regression formula, non-identifiable parameters, bad input."""
import json

import numpy as np
import pandas as pd
import pytest

import gshlab
from gshlab.errors import InputError
from gshlab.studies.calibrate import infer_test

ELASTIC = {"model": "elastic", "material": "reference-elastic"}


def one_error_line(stderr: str) -> bool:
    lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
    return len(lines) == 1 and lines[0].startswith("Error:") and "Traceback" not in stderr


def test_elastic_E_and_nu_recovered_from_a_drained_triaxial_curve():
    data = gshlab.triaxial(**ELASTIC, axial_strain=0.01, points=20)
    cal = gshlab.calibrate(data, **ELASTIC, fit="E,nu", params={"E": 3e4, "nu": 0.1})
    assert cal.values["E"] == pytest.approx(1e5, rel=1e-7)
    assert cal.values["nu"] == pytest.approx(0.25, rel=1e-5)
    rep = cal.report
    assert rep["optimizer"]["success"] and rep["tests"][0]["kind"] == "triaxial"
    assert rep["uncertainty"]["identifiable"]
    for col in ("q", "eps_v"):
        assert rep["quality"]["per_column"][col]["r2"] > 1 - 1e-10
    assert rep["quality"]["rms_scaled"] < 1e-3 * rep["quality"]["rms_scaled_initial"]
    # what was read off the curve
    read = rep["tests"][0]["from_data"]
    assert read["p0"] == 100.0 and read["drained"] is True and read["axial_strain"] == 0.01
    assert rep["tests"][0]["start"]["p0"] == {"value": 100.0, "source": "data", "column": "sig_a, sig_r"}


def test_vw_hs_and_n_recovered_end_to_end_through_the_cli(cli, tmp_path):
    data, fit, png = tmp_path / "vw.csv", tmp_path / "fit.json", tmp_path / "fit.png"
    code, _, err = cli("triaxial", "--model", "vw", "--p0", "150", "--e0", "0.65", "--axial-strain", "0.1",
                       "--points", "50", "--csv", data)
    assert code == 0, err
    # no test name: the columns say triaxial; p0, e0, drained, axial strain are inferred from the curve
    code, out, err = cli("calibrate", "--model", "vw", "--data", data, "--fit", "hs,n", "--param", "hs=2000",
                         "--param", "n=0.4", "--json", fit, "--plot", png, "--csv", tmp_path / "fitted.csv")
    assert code == 0, err
    rep = json.loads(fit.read_text())
    assert rep["fitted"]["hs"]["value"] == pytest.approx(5800.0, rel=1e-4)
    assert rep["fitted"]["n"]["value"] == pytest.approx(0.28, rel=1e-4)
    assert rep["fitted"]["hs"]["initial"] == 2000.0 and rep["fitted"]["hs"]["unit"] == "MPa"
    inf = rep["tests"][0]["from_data"]
    assert inf["p0"] == 150.0 and inf["e0"] == 0.65 and inf["drained"] is True and inf["axial_strain"] == 0.1
    assert png.stat().st_size > 10_000
    fitted = pd.read_csv(tmp_path / "fitted.csv")
    assert list(fitted.columns[:2]) == ["test", "kind"] and len(fitted) > 50
    assert "hs =" in out and "R²" in out


def test_kolymbas_four_constants_recovered():
    data = gshlab.triaxial(model="kolymbas", axial_strain=0.08, points=40)
    cal = gshlab.calibrate(data, model="kolymbas", fit=["C1", "C2", "C3", "C4"],
                           params={"C1": -80.0, "C2": -650.0, "C3": -900.0, "C4": 900.0})
    true = {"C1": -106.5, "C2": -801.5, "C3": -797.1, "C4": 1077.7}
    for k, v in true.items():
        assert cal.values[k] == pytest.approx(v, rel=1e-4), k


def test_several_curves_at_different_pressures_each_inferred():
    curves = [gshlab.triaxial(model="vw", p0=p0, axial_strain=0.1, points=40) for p0 in (50.0, 300.0)]
    cal = gshlab.calibrate(curves, model="vw", fit="phi_c,hs", params={"phi_c": 35.0, "hs": 2000.0})
    assert [t["from_data"]["p0"] for t in cal.report["tests"]] == [50.0, 300.0]
    assert cal.values["phi_c"] == pytest.approx(30.0, rel=1e-5)
    assert cal.values["hs"] == pytest.approx(5800.0, rel=1e-3)


def test_oedometer_load_unload_inferred_and_fitted():
    data = gshlab.oedometer(model="vw", sigma0=(80.0, 40.0), sigma_max=600.0, unload_to=150.0)
    assert infer_test(data) == "oedometer"
    cal = gshlab.calibrate(data, model="vw", fit="hs,n", params={"hs": 2500.0, "n": 0.4})
    inf = cal.report["tests"][0]["from_data"]
    assert inf["sigma0"] == [80.0, 40.0] and inf["sigma_max"] == 600.0
    assert inf["unload_to"] == pytest.approx(150.0, rel=1e-12) and "reload_to" not in inf
    assert cal.columns == ["eps_a", "sig_r"]
    assert cal.values["hs"] == pytest.approx(5800.0, rel=1e-4) and cal.values["n"] == pytest.approx(0.28, rel=1e-4)


def test_standard_error_matches_the_linear_regression_formula():
    """q = E ε_a + noise is linear in E: the fit is the regression slope Σxq/Σx² and its standard error
    s/√Σx² with s² = SS/(m − 1) — the Jacobian estimate must reproduce both."""
    data = gshlab.triaxial(**ELASTIC, axial_strain=0.01, points=60)
    rng = np.random.default_rng(4)
    noisy = data.copy()
    noisy["q"] = data["q"] + rng.normal(0.0, 5.0, len(data))
    cal = gshlab.calibrate(noisy, **ELASTIC, fit="E", columns="q", params={"E": 7e4})
    x, y = data["eps_a"].to_numpy(), noisy["q"].to_numpy()
    slope = float(x @ y / (x @ x))
    s2 = float(np.sum((y - slope * x) ** 2)) / (len(x) - 1)
    se = float(np.sqrt(s2 / (x @ x)))
    assert cal.values["E"] == pytest.approx(slope, rel=1e-6)
    got = cal.report["fitted"]["E"]["std_error"]
    assert got == pytest.approx(se, rel=1e-3)


def test_parameters_the_data_cannot_see_are_reported_not_identifiable():
    # drained triaxial q = E ε_a does not depend on ν: with q alone, ν is invisible
    data = gshlab.triaxial(**ELASTIC, axial_strain=0.01, points=10)
    cal = gshlab.calibrate(data, **ELASTIC, fit="E,nu", columns="q", params={"E": 5e4, "nu": 0.3})
    u = cal.report["uncertainty"]
    assert u["identifiable"] is False
    assert all(f["std_error"] is None for f in cal.report["fitted"].values())
    assert cal.values["E"] == pytest.approx(1e5, rel=1e-6)
    assert any("not resolved" in n for n in cal.report["notes"])


def test_bounds_narrow_the_search():
    data = gshlab.triaxial(**ELASTIC, axial_strain=0.01, points=10)
    cal = gshlab.calibrate(data, **ELASTIC, fit="E", columns="q", params={"E": 5e4}, bounds={"E": (1e4, 8e4)})
    assert cal.values["E"] == pytest.approx(8e4, rel=1e-6)
    assert cal.report["fitted"]["E"]["at_bound"] is True
    assert any("bound" in n for n in cal.report["notes"])


def test_cyclic_curve_with_intergranular_strain():
    data = gshlab.cyclic(model="vw", igs=True, cycles=2, amplitude=2e-4)
    cal = gshlab.calibrate(data, model="vw", igs=True, fit="mR,chi", params={"mR": 3.0, "chi": 3.0})
    inf = cal.report["tests"][0]["from_data"]
    assert inf["h0"] == 0.0 and inf["cycles"] == 2 and inf["drained"] is False
    assert inf["amplitude"] == pytest.approx(2e-4)
    assert cal.values["mR"] == pytest.approx(5.0, rel=1e-4) and cal.values["chi"] == pytest.approx(6.0, rel=1e-4)


def test_gsh_relaxation_coefficients_recovered_and_the_c_lambda_degeneracy_detected():
    """Quasi-static GSH relaxes with λT_g, λ1T_g and T_g = c|D| (PHYSICS §G5): only cλ and cλ1 are observable, so
    (λ, λ1) are recovered from a GSH curve while (λ, λ1, c) must be reported as not identifiable."""
    data = gshlab.triaxial(model="gsh", axial_strain=0.05, points=40)
    true = gshlab.calibrate(data, model="gsh", fit="lam,lam1").initial  # the default set the data were made with
    cal = gshlab.calibrate(data, model="gsh", fit="lam,lam1", params={"lam": 1000.0, "lam1": 200.0})
    for k in ("lam", "lam1"):
        assert cal.values[k] == pytest.approx(true[k], rel=1e-5), k
    assert cal.report["uncertainty"]["identifiable"]
    deg = gshlab.calibrate(data, model="gsh", fit="lam,lam1,c", params={"lam": 1000.0, "lam1": 200.0, "c": 2.0})
    assert deg.report["uncertainty"]["identifiable"] is False
    v = deg.values
    assert v["c"] != pytest.approx(1.0, rel=0.1)  # somewhere along the valley, not at c = 1 ...
    assert v["lam"] * v["c"] == pytest.approx(true["lam"], rel=1e-6)  # ... where c·λ is that of the data (c = 1)
    assert v["lam1"] * v["c"] == pytest.approx(true["lam1"], rel=1e-6)


def test_a_start_on_a_bound_is_moved_inside_and_the_fit_still_moves():
    # GSH's default alpha is 0, its lower (closed) bound: the trust-region method would be stuck there
    data = gshlab.triaxial(model="gsh", axial_strain=0.05, points=40, params={"alpha": 0.2})
    cal = gshlab.calibrate(data, model="gsh", fit="alpha")
    assert cal.initial["alpha"] == pytest.approx(1e-3, rel=1e-3)
    assert cal.values["alpha"] == pytest.approx(0.2, rel=1e-6)
    assert any(n.startswith("the start value alpha = 0 lay on (or within 0.1 % of) a bound of [0, 0.9999]") and
               n.endswith(f"the search started at {cal.initial['alpha']:.6g}") for n in cal.report["notes"]), cal.report["notes"]


def test_gsh_transport_coefficients_fitted_to_a_vw_curve_through_the_cli(cli, tmp_path):
    vw, fit = tmp_path / "vw.csv", tmp_path / "gsh_fit.json"
    code, _, err = cli("triaxial", "--model", "vw", "--material", "karlsruhe", "--axial-strain", "0.1", "--points",
                       "40", "--csv", vw)
    assert code == 0, err
    code, out, err = cli("calibrate", "--model", "gsh", "--material", "karlsruhe", "--data", vw, "--fit",
                         "alpha,lam,lam1", "--json", fit, "--plot", tmp_path / "gsh_fit.png")
    assert code == 0, err
    rep = json.loads(fit.read_text())
    assert set(rep["fitted"]) == {"alpha", "lam", "lam1"} and rep["optimizer"]["success"]
    assert rep["quality"]["rms_scaled"] <= rep["quality"]["rms_scaled_initial"]
    assert rep["tests"][0]["from_data"]["p0"] == 100.0 and rep["tests"][0]["kind"] == "triaxial"


@pytest.mark.parametrize("extra", [
    ("--fit", "nosuch"),
    ("--fit", "E", "--bounds", "E=1e4"),
    ("--fit", "E", "--bounds", "E=a:b"),
    ("--fit", "E", "--bounds", "nu=0:0.4"),
    ("--fit", "E", "--columns", "nosuch"),
    ("--fit", "E,E"),
    ("--fit", ""),
])
def test_bad_calibration_input_is_one_error_line_exit_2(cli, tmp_path, extra):
    data = tmp_path / "d.csv"
    gshlab.triaxial(**ELASTIC, axial_strain=0.01, points=5).to_csv(data, index=False)
    code, _, err = cli("calibrate", "triaxial", "--model", "elastic", "--material", "reference-elastic",
                       "--data", data, *extra)
    assert code == 2, (extra, err)
    assert one_error_line(err), err


def test_data_problems_are_one_error_line_exit_2(cli, tmp_path):
    two = tmp_path / "two.csv"
    gshlab.triaxial(model="vw,kolymbas", axial_strain=0.01, points=5).to_csv(two, index=False)
    for args in (("--data", tmp_path / "missing.csv"), ("--data", two),
                 ("--data", two, "--data-model", "elastic")):
        code, _, err = cli("calibrate", "--model", "vw", "--fit", "hs", *args)
        assert code == 2 and one_error_line(err), (args, err)
    code, out, err = cli("calibrate", "--model", "vw", "--fit", "hs", "--param", "hs=1000", "--data", two,
                         "--data-model", "vw", "--max-evals", "2", "--json", tmp_path / "fit.json")
    assert code == 1 and "did not converge" in err  # stopped by the evaluation budget: a numerical failure
    assert (tmp_path / "fit.partial.json").exists() and not (tmp_path / "fit.json").exists()


def test_calibration_rejects_a_start_that_cannot_run():
    data = gshlab.triaxial(model="vw", axial_strain=0.01, points=5)
    with pytest.raises(InputError, match="ed0 < ec0 < ei0"):
        gshlab.calibrate(data, model="vw", fit="ec0", params={"ec0": 1.2})


# ---------------------------------------------------------------------------------------------- no silent assumptions
def test_lab_headers_in_the_data_form_are_bad_input_listing_the_columns(cli, tmp_path):
    """The issue's first contact: a lab file given to --data was an internal error (KeyError), exit 1."""
    (tmp_path / "lab.csv").write_text("Axial strain (%),Deviator (MPa)\n0,0\n1,0.1\n")
    code, _, err = cli("calibrate", "triaxial", "--model", "vw", "--data", tmp_path / "lab.csv", "--fit", "hs")
    assert code == 2 and one_error_line(err), err
    assert "needs the column eps_a" in err and "Axial strain (%)" in err and "--campaign" in err


def test_the_data_form_never_assumes_a_start_state(cli, tmp_path):
    """eps_a, q, eps_v and no --p0/--e0 silently ran from p0 = 100, e0 = 0.70 before: now it says what is missing."""
    df = gshlab.triaxial(model="vw", p0=150.0, e0=0.65, axial_strain=0.05, points=10)
    df[["eps_a", "q", "eps_v"]].to_csv(tmp_path / "d.csv", index=False)
    code, _, err = cli("calibrate", "triaxial", "--model", "vw", "--data", tmp_path / "d.csv", "--fit", "hs")
    assert code == 2 and one_error_line(err), err
    assert "the start stress (give --p0 or --sigma0" in err and "the start void ratio (give --e0" in err
    code, _, err = cli("calibrate", "triaxial", "--model", "vw", "--data", tmp_path / "d.csv", "--fit", "hs",
                       "--p0", "150", "--e0", "0.65", "--param", "hs=4000", "--json", tmp_path / "f.json")
    assert code == 0, err
    rep = json.loads((tmp_path / "f.json").read_text())
    assert rep["tests"][0]["start"] == {"p0": {"value": 150.0, "source": "command line"},
                                        "e0": {"value": 0.65, "source": "command line"}}
    assert rep["values"]["hs"] == pytest.approx(5800.0, rel=1e-3)


def test_an_intergranular_strain_start_is_read_or_given_never_assumed():
    data = gshlab.cyclic(model="vw", igs=True, cycles=1, amplitude=1e-4)
    lab = data.drop(columns=["rho_h"])
    with pytest.raises(InputError, match="the start intergranular strain \\(give h0"):
        gshlab.calibrate(lab, model="vw", igs=True, fit="mR")
    cal = gshlab.calibrate(lab, model="vw", igs=True, fit="mR", h0=0.0, max_evals=1)
    assert cal.report["tests"][0]["start"]["h0"] == {"value": 0.0, "source": "keyword"}


# ---------------------------------------------------------------------------------------------- admissibility
def _two_curves():
    return [gshlab.triaxial(model="vw", p0=100.0, e0=0.65, axial_strain=0.1, points=20),
            gshlab.oedometer(model="vw", sigma0=(50.0, 25.0), e0=0.72, sigma_max=800.0, points=20)]


def test_inadmissible_trials_get_a_finite_penalty_growing_with_the_violation():
    from gshlab.studies.calibrate import PENALTY, _Problem, curve_tests
    from gshlab.studies.measured import resolve

    tests = curve_tests(_two_curves(), None, {}, None, "api")
    for t in tests:
        resolve(t, {"model": "vw"}, False)
    m0 = gshlab.build_model("vw", "karlsruhe")
    prob = _Problem(tests, "vw", ["ec0", "ei0"], {}, dict(m0.params), "test")
    ok = prob.residuals([0.84, 1.0])
    assert float(ok @ ok) < 1e-12  # the curves' own parameters
    levels = []
    for ec0 in (1.01, 1.1, 1.3):  # ec0 ≥ ei0: not admissible, never simulated
        r = prob.residuals([ec0, 1.0])
        assert np.all(np.isfinite(r)) and r.shape == ok.shape
        levels.append(float(r @ r))
    assert prob.penalised == 3 and prob.simulations == len(tests)
    assert PENALTY ** 2 * 2 < levels[0] < levels[1] < levels[2]  # two tests of weight 1
    # e0 = 0.72 of the oedometer above e_i(50 kPa) once ei0 = 0.73: also penalised, not an exception
    r = prob.residuals([0.6, 0.73])
    assert prob.penalised == 4 and float(r @ r) > PENALTY ** 2 * 2


def test_the_void_ratio_window_is_the_models_own():
    """admissible.py's e_d, e_i agree with the model's (PHYSICS §H2), tested on both sides of each bound."""
    from gshlab.studies.admissible import margins, violation

    m = gshlab.build_model("vw", "karlsruhe", params={"hs": 3000.0})
    ei, _, ed = m.void_ratios(100.0)
    sig = np.array([100.0] * 3 + [0.0] * 3)
    for e0, inside in ((ei * (1 - 1e-9), True), (ei * (1 + 1e-6), False), (ed * (1 + 1e-9), True),
                       (ed * (1 - 1e-6), False)):
        assert violation(margins("vw", dict(m.params), [("T", 100.0, e0)]))[0] is inside, e0
        if inside:
            m.check_start(sig, e0)
        else:
            with pytest.raises(InputError, match="outside"):
                m.check_start(sig, e0)


def test_a_start_outside_the_void_ratio_window_is_bad_input():
    data = gshlab.triaxial(model="vw", p0=100.0, e0=0.65, axial_strain=0.05, points=10)
    # ed0 = 0.7 puts e_d(100 kPa) = 0.657 above the curve's e0 = 0.65 (its first row)
    with pytest.raises(InputError, match=r"not admissible for vw: curve 1: e0 >= e_d\(p0\)"):
        gshlab.calibrate(data, model="vw", fit="ed0", params={"ed0": 0.7})


# ---------------------------------------------------------------------------------------------- global search
def test_global_search_from_a_far_start_finds_the_optimum():
    curves = _two_curves()
    cal = gshlab.calibrate(curves, model="vw", fit="phi_c,hs", params={"phi_c": 40.0, "hs": 20000.0},
                           bounds={"phi_c": (25.0, 42.0), "hs": (500.0, 30000.0)}, global_search=True, seed=1,
                           global_evals=1000)
    rep = cal.report
    glob = rep["optimizer"]["global"]
    assert rep["optimizer"]["success"] and glob["success"] and glob["seed"] == 1
    assert 0 < glob["evaluations"] <= 1000 and glob["population"] == 20
    assert cal.values["phi_c"] == pytest.approx(30.0, rel=1e-5) and cal.values["hs"] == pytest.approx(5800.0, rel=1e-4)
    # the start, the global search, least squares, the fitted point, the report's Jacobian (two steps, two sides)
    assert rep["optimizer"]["evaluations"] == 1 + glob["evaluations"] + rep["optimizer"]["local"]["evaluations"] + \
        1 + 4 * 2
    opt = rep["optimizer"]
    assert opt["model_runs"] == 2 * (opt["evaluations"] - opt["penalised_evaluations"])  # two tests per evaluation


def test_a_global_search_on_its_budget_has_not_converged(cli, tmp_path):
    data = tmp_path / "d.csv"
    gshlab.triaxial(model="vw", axial_strain=0.05, points=10).to_csv(data, index=False)
    args = ("calibrate", "--model", "vw", "--data", data, "--fit", "phi_c,hs", "--bounds", "phi_c=25:42",
            "--bounds", "hs=500:30000", "--global")
    code, _, err = cli(*args, "--global-evals", "40", "--json", tmp_path / "f.json")
    assert code == 1 and "global search stopped at its budget of 40" in err, err
    assert (tmp_path / "f.partial.json").exists() and not (tmp_path / "f.json").exists()
    code, _, err = cli(*args, "--global-evals", "39")
    assert code == 2 and "at least 40 evaluations" in err and one_error_line(err), err
    code, _, err = cli("calibrate", "--model", "vw", "--data", data, "--fit", "hs", "--global")
    assert code == 2 and "finite bounds" in err and one_error_line(err), err
