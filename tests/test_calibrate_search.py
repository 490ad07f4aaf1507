"""The calibration's search (gshlab.studies.search): a campaign with a known local minimum that the default search
gets out of, the coordinates that make the admissible order a box, the faster runs against the lab's own, reading
a simulation at the measured rows, the progress line, and a summary that says what the fit is."""
import io
import json

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import gshlab
from gshlab.errors import InputError
from gshlab.studies.calibrate import _bounds, _Problem, calibrate_campaign, parse_bounds, read_at, summary_head
from gshlab.studies.campaign import read_campaign
from gshlab.studies.measured import resolve
from gshlab.studies.search import Coordinates, Progress

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True, database=None)
#: a loose sand (the data's truth): far from the Karlsruhe values the fits start at
TRUTH = {"phi_c": 33.0, "hs": 2000.0, "n": 0.35, "ed0": 0.55, "ec0": 0.95, "ei0": 1.15, "alpha": 0.2, "beta": 1.0}
VW_ORDERS = ((("ed0", "ec0", "ei0"), True), (("mT", "mR"), False))


def engineering(strain):
    return -np.expm1(-np.asarray(strain, float))


def logger_rows(x, n: int) -> np.ndarray:
    """n rows of a monotone record, dense at the start (as a logger writes them)."""
    targets = np.concatenate([[0.0], np.geomspace(x[-1] / 300.0, x[-1], n - 1)])
    return np.unique(np.searchsorted(x, targets).clip(0, len(x) - 1))


def wall_campaign(folder, fit=("hs", "ec0", "ei0")) -> dict:
    """A drained triaxial test at 100 kPa and an oedometer test on the loose sand TRUTH, written as a lab writes them
    (engineering strains in %, dilation positive, MPa, seeded scatter), fitted from the Karlsruhe values on ``fit``
    (the other parameters at TRUTH)."""
    rng = np.random.default_rng(2024)

    def noise(scale, n):
        return np.concatenate([[0.0], rng.normal(0.0, scale, n - 1)])

    df = gshlab.triaxial(model="vw", params=TRUTH, p0=100.0, e0=0.60, axial_strain=0.15, points=600)
    df = df.iloc[logger_rows(df["eps_a"].to_numpy(), 36)].reset_index(drop=True)
    pd.DataFrame({"ea": (100 * engineering(df["eps_a"])).round(4), "q": (df["q"] + noise(1.5, len(df))).round(1),
                  "ev": (-100 * engineering(df["eps_v"] + noise(2e-4, len(df)))).round(4) + 0.0}
                 ).to_csv(folder / "tx.csv", index=False)
    df = gshlab.oedometer(model="vw", params=TRUTH, sigma0=(25.0, 12.5), e0=0.62, sigma_max=3000.0, points=200)
    df = df.iloc[logger_rows(df["sig_a"].to_numpy(), 18)].reset_index(drop=True)
    pd.DataFrame({"sv": (df["sig_a"] / 1000).round(5), "e": (df["e"] + noise(3e-4, len(df))).round(4)}
                 ).to_csv(folder / "oed.csv", index=False)
    return {"model": "vw", "material": "karlsruhe", "fit": list(fit),
            "params": {k: v for k, v in TRUTH.items() if k not in fit},
            "test": [{"name": "TX100", "kind": "triaxial", "file": "tx.csv", "drained": True, "p0": 100.0, "e0": 0.60,
                      "columns": {"eps_a": "ea", "q": "q", "eps_v": "ev"}, "units": {"eps_a": "%", "eps_v": "%"},
                      "signs": {"eps_v": -1}},
                     {"name": "OED", "kind": "oedometer", "file": "oed.csv", "K0": 0.5,
                      "columns": {"sig_a": "sv", "e": "e"}, "units": {"sig_a": "MPa"}}]}


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return repr(v)


def toml(doc: dict) -> str:
    """The campaign dict as a TOML file (its top keys, [params], [[test]] tables)."""
    lines = [f"{k} = {_value(v)}" for k, v in doc.items() if k not in ("params", "test", "bounds")]
    for table in ("params", "bounds"):
        if doc.get(table):
            lines += [f"[{table}]"] + [f"{k} = {_value(v)}" for k, v in doc[table].items()]
    for t in doc["test"]:
        lines += ["[[test]]"] + [f"{k} = {_value(v)}" for k, v in t.items()]
    return "\n".join(lines) + "\n"


def problem_of(doc, folder):
    """The campaign's residual function, as the fit builds it."""
    c = read_campaign(doc, str(folder))
    for t in c.tests:
        resolve(t, {"model": "vw", "material": "karlsruhe", "params": doc["params"]}, False)
    m0 = gshlab.build_model("vw", "karlsruhe", doc["params"])
    return _Problem(c.tests, "vw", doc["fit"], doc["params"], dict(m0.params), "test"), m0


@pytest.fixture(scope="module")
def wall(tmp_path_factory):
    folder = tmp_path_factory.mktemp("wall")
    return wall_campaign(folder), folder


def test_the_default_search_leaves_the_local_minimum_at_the_order_wall(wall):
    """#26: least squares in the parameters themselves — the default before — walks e_i0 down onto e_c0 and stops
    there ("converged, xtol") at several times the cost of the parameters the data were made with; the default
    search reaches that cost (the global minimum lies at or below it)."""
    from scipy.optimize import least_squares

    doc, folder = wall
    prob, m0 = problem_of(doc, folder)
    names = doc["fit"]
    x0 = np.array([m0.params[n] for n in names])
    lo, hi, _ = _bounds(type(m0), names, parse_bounds({}, "toml"), "api")
    old = least_squares(prob.residuals, x0, bounds=(lo, hi), x_scale=np.abs(x0), diff_step=1e-3, method="trf",
                        max_nfev=300)
    truth = prob.cost(np.array([TRUTH[n] for n in names]))
    ec0, ei0 = old.x[1], old.x[2]
    assert old.success and abs(ei0 - ec0) < 1e-3 * ei0, old.x  # stopped at the wall e_i0 = e_c0 ...
    assert old.cost > 3.0 * truth, (old.cost, truth)  # ... a local minimum of the search, not of the data

    cal = calibrate_campaign(doc, base_dir=str(folder))
    rep = cal.report
    assert rep["optimizer"]["success"]
    assert rep["quality"]["cost"] <= 1.1 * truth, (rep["quality"]["cost"], truth)
    for name, f in rep["fitted"].items():  # the data's parameters within three standard errors
        assert abs(f["value"] - TRUTH[name]) <= 3.0 * f["std_error"], (name, f)
    starts = rep["optimizer"]["starts"]
    assert starts["reached_best"] >= 2 and starts["exploration"]["points"] >= 16
    assert "best of" in summary_head(rep) and "reached it" in summary_head(rep)
    assert rep["optimizer"]["failed_runs"] == 0


def test_one_start_says_the_fit_is_local_and_how_to_search_wider(wall, cli, tmp_path):
    doc, folder = wall
    path = folder / "wall.toml"
    path.write_text(toml(doc))
    code, out, err = cli("calibrate", "--campaign", path, "--starts", "1", "--json", tmp_path / "f.json")
    assert code == 0, err
    first = out.splitlines()[0]
    assert "a local fit from the start values only: to search wider, --starts 8 or --global" in first, first
    rep = json.loads((tmp_path / "f.json").read_text())
    assert rep["optimizer"]["starts"]["exploration"] is None and len(rep["optimizer"]["starts"]["fits"]) == 1
    code, _, err = cli("calibrate", "--campaign", path, "--starts", "0")
    assert code == 2 and "Error" in err


def test_a_parameter_at_the_edge_of_the_admissible_set_is_named_in_the_summary(cli, tmp_path):
    """The data want e_i0 = 0.96 below the fixed e_c0 = 0.97: the fit ends at e_i0 ≈ e_c0, and the summary line says
    so (#26: not only in a note); a parameter on a bound is named there too."""
    data = gshlab.triaxial(model="vw", params={"ec0": 0.95, "ei0": 0.96}, p0=100.0, e0=0.7, axial_strain=0.05,
                           points=20)
    cal = gshlab.calibrate(data, model="vw", fit="ei0", params={"ec0": 0.97, "ei0": 1.1}, starts=1)
    head = summary_head(cal.report)
    assert cal.values["ei0"] == pytest.approx(0.97, abs=1e-3)
    assert "at the edge of the admissible set: ec0 ≈ ei0" in head, head
    assert cal.report["edges"][0]["condition"] == "ec0 < ei0"
    bounded = gshlab.calibrate(data, model="vw", fit="hs", params={"hs": 2000.0}, bounds={"hs": (1000.0, 3000.0)},
                               starts=1)
    assert bounded.values["hs"] == pytest.approx(3000.0, rel=1e-6)  # the data's 5800 lies beyond
    assert "on a bound: hs (upper, 3000)" in summary_head(bounded.report), summary_head(bounded.report)



def test_a_value_fitted_onto_a_bound_of_zero_is_on_that_bound():
    """A bound of 0 has no size of its own: GSH's lam1 fitted from 329.6 to 4.5e-16 (range [0, 1e6]) was not named
    as on its bound, since its nearness was measured against the value itself. The start gives the scale."""
    from gshlab.studies.calibrate import _on_bound

    assert _on_bound(4.5e-16, 0.0, 1e6, 329.6) == "lower"
    assert _on_bound(4.5e-16, 0.0, 1e6) is None  # without a start, a tiny value is its own scale
    assert _on_bound(1.0, 0.0, 1e6, 329.6) is None  # the edge: 1e-3 of the start's scale, 0.33
    assert _on_bound(2999.0, 1000.0, 3000.0, 2000.0) == "upper" and _on_bound(2900.0, 1000.0, 3000.0) is None


# ---------------------------------------------------------------------------------------------- coordinates
@SETTINGS
@given(u=st.lists(st.floats(0.0, 1.0), min_size=5, max_size=5), hs=st.floats(1.0, 1e5))
def test_every_point_of_the_box_is_ordered_and_inside_the_bounds(u, hs):
    names = ["hs", "ed0", "ec0", "ei0", "mT"]
    lo = np.array([1.0, 0.3, 0.5, 0.6, 1.0])
    hi = np.array([1e5, 0.8, 1.0, 1.5, 8.0])
    c = Coordinates(names, lo, hi, VW_ORDERS, {"mR": 5.0})
    a, b = c.bounds
    v = np.where(np.arange(5) == 0, hs, a + np.array(u) * (b - a))
    x = c.to_x(v)
    assert np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12)
    assert x[1] <= x[2] <= x[3] and x[4] <= 5.0  # the order, mT within [1, mR] (mR fixed)
    assert np.allclose(c.to_x(c.to_u(x)), x, rtol=1e-12, atol=1e-12)
    assert c.bounds[1][4] == 5.0  # mT's coordinate is its own, bounded by the fixed mR


def test_fixed_members_of_a_chain_bound_the_fitted_ones_and_an_empty_order_is_bad_input():
    c = Coordinates(["ed0", "ei0"], [0.1, 0.1], [2.0, 2.0], VW_ORDERS, {"ec0": 0.8})
    lo, hi = c.bounds
    assert hi[0] == 0.8 and lo[1] == 0.8 and not c.fraction.any()  # both are boxes: below and above e_c0
    with pytest.raises(InputError, match="no admissible value of ed0: it must lie above 0.6 and below 0.5"):
        Coordinates(["ed0", "ec0"], [0.6, 0.1], [0.9, 0.5], VW_ORDERS, {"ei0": 1.0})


def test_a_start_on_or_outside_a_bound_is_moved_only_off_it():
    c = Coordinates(["hs"], [1e-9], [1e300])
    assert c.interior([5800.0])[0] == 5800.0  # #27: far from both bounds, whatever their width
    assert c.interior([1e-9])[0] == pytest.approx(1e-9 * 1.001)
    c = Coordinates(["n"], [0.0], [1.0])
    assert c.interior([0.0])[0] == pytest.approx(1e-3) and c.interior([2.0])[0] == pytest.approx(1.0 - 1e-3)


# ---------------------------------------------------------------------------------------------- the runs
def test_the_faster_runs_equal_the_lab_runs_to_the_last_digit(tmp_path):
    """The search runs each test from the path and start its first lab run built (tests_lab.batch); the lab
    function is the reference: drained and undrained triaxial tests (u_pore), an oedometer, a cyclic test."""
    from gshlab.studies.calibrate import curve_tests

    tests = curve_tests([gshlab.triaxial(model="vw", p0=150.0, e0=0.66, axial_strain=0.05, points=15)], None, {}, None,
                        "api")
    tests += curve_tests([gshlab.triaxial(model="vw", drained=False, axial_strain=0.03, points=15)], None, {},
                         "q,u_pore", "api")
    tests += curve_tests([gshlab.oedometer(model="vw", sigma0=(50.0, 25.0), e0=0.7, sigma_max=600.0, unload_to=100.0,
                                           points=15)], None, {}, None, "api")
    tests += curve_tests([gshlab.cyclic(model="vw", cycles=2, amplitude=2e-4)], None, {}, None, "api")
    for k, t in enumerate(tests):
        t.name = f"T{k}"
        resolve(t, {"model": "vw"}, False)
    m0 = gshlab.build_model("vw", "karlsruhe")
    fit = ["hs", "n", "beta"]
    lab = _Problem(tests, "vw", fit, {}, dict(m0.params), "test")
    fast = _Problem(tests, "vw", fit, {}, dict(m0.params), "test")
    x = np.array([4000.0, 0.3, 1.1])
    fast.residuals(x)  # the first evaluation leaves the recipes
    for trial in (x * 1.01, x * np.array([0.5, 1.2, 0.9])):
        ref = lab.residuals_many([trial], keep=[])[0]  # by the lab functions (tables kept)
        assert np.array_equal(fast.residuals_many([trial])[0], ref)
    assert all(r is not None for r in fast.recipes) and fast.recipes[1].pore_pressure


def test_reading_a_simulation_at_the_measured_rows_is_exact_there_and_fourth_order_between():
    def err(n):
        s = np.linspace(0.0, 1.0, n)
        frame = {"y": np.sin(3.0 * s), "segment": np.r_[-1, np.zeros(n - 1, int)]}
        q = np.linspace(0.0, 1.0, 97)
        return float(np.max(np.abs(read_at(s, frame, ["y"], q)[:, 0] - np.sin(3.0 * q)))), s, frame

    e1, s, frame = err(21)
    e2, _, _ = err(41)
    assert np.array_equal(read_at(s, frame, ["y"], s)[:, 0], frame["y"])
    assert e1 < 2e-5 and 12.0 < e1 / e2 < 20.0  # halving the spacing divides the error by about 2⁴
    # a reversal is a segment boundary: nothing is read across it
    s = np.r_[0.0, np.linspace(0.1, 1.0, 10), np.linspace(1.1, 2.0, 10)]
    frame = {"y": np.where(s <= 1.0, s, 2.0 - s), "segment": np.r_[-1, np.zeros(10, int), np.ones(10, int)]}
    q = np.linspace(0.0, 2.0, 41)
    assert np.allclose(read_at(s, frame, ["y"], q)[:, 0], np.where(q <= 1.0, q, 2.0 - q), atol=1e-12)


# ---------------------------------------------------------------------------------------------- progress
class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_is_drawn_on_a_terminal_only():
    tty, pipe = _Terminal(), io.StringIO()
    for stream in (tty, pipe):
        bar = Progress(True, stream, delay=0.0)
        bar.set_stage("exploring 64 points")
        bar.tick(12, 0.5, force=True)
        bar.set_stage("least squares")
        bar.close()
    assert "calibrate: exploring 64 points: 0 evaluations" in tty.getvalue() and tty.getvalue().endswith("\r\x1b[K")
    assert "calibrate: least squares: 12 evaluations, best cost 0.5" in tty.getvalue()  # the count carries on
    assert pipe.getvalue() == ""
    quiet = _Terminal()
    bar = Progress(False, quiet, delay=0.0)
    bar.set_stage("x")
    bar.close()
    assert quiet.getvalue() == ""
    late = _Terminal()
    bar = Progress(True, late, delay=60.0)  # a fit shorter than the delay shows nothing
    bar.set_stage("x")
    bar.close()
    assert late.getvalue() == ""


def test_the_advice_to_fit_with_intergranular_strain_is_runnable(wall, tmp_path):
    """#26: a note said ``set igs = true``, which a campaign refuses; what it says now is accepted as written."""
    from gshlab.studies.calibrate import _with_effect

    doc, folder = wall
    prob, _ = problem_of(doc, folder)
    advice = _with_effect("igs", prob)
    assert advice.startswith('model = "vw+igs" at the top of the campaign and h0 = 0.0')
    igs = dict(doc, model="vw+igs", test=[dict(t, h0=0.0) for t in doc["test"]])
    cal = calibrate_campaign(igs, base_dir=str(folder), max_evals=1, starts=1)
    assert cal.model == "vw+igs" and cal.report["tests"][0]["start"]["h0"]["value"] == 0.0
    with pytest.raises(InputError, match="unknown key 'igs'"):  # what the note said before
        read_campaign(dict(doc, igs=True), str(folder))


def test_the_summary_says_when_only_one_fit_reached_the_best_cost():
    """A search whose local fits disagree says the fit may be local and how to search wider (spelled for the
    command line or Python)."""
    from gshlab.studies.calibrate import _wider

    fits = [{"cost": c} for c in (1.0, 2.0, 3.0, 4.0)]
    rep = {"model": "vw", "tests": [{"kind": "triaxial"}], "seconds": 1.0, "fitted": {}, "edges": [],
           "optimizer": {"global": None, "success": True, "message": "ok", "evaluations": 10, "model_runs": 10,
                         "local": {"evaluations": 8, "fits": 4},
                         "starts": {"fits": fits, "reached_best": 1, "exploration": {"evaluations": 1},
                                    "wider": _wider(4, False, "cli")}}}
    head = summary_head(rep)
    assert ("only 1 of 4 local fits reached this cost, so it may be a local minimum: to search wider, --starts 8 "
            "or --global (with --bounds for every parameter)") in head, head
    assert _wider(4, False, "api") == "starts=8 or global_search=True (with bounds for every parameter)"
