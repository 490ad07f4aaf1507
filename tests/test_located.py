"""Issue 24 items 3-4: a run keeps its continuous solution (the steps' continuous extensions its rows come from), the
numbers read off a run are located on it — the same whatever the output rows —, and no run writes a void ratio
e <= 0 with exit code 0."""
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gshlab
from gshlab import jit
from gshlab.engine.driver import simulate
from gshlab.engine import segment
from gshlab.engine.integrators import base as integrator_base
from gshlab.tests_lab.common import build_model, start_state
from gshlab.tests_lab.triaxial import triaxial_path


def _run(name, material, points, integrator="dopri5", drained=True, keep=True, effects=None, axial_strain=0.2):
    model = build_model(name, material, effects=effects)
    start = start_state({"p0": 100.0}, model, material)
    return simulate(model, triaxial_path(drained=drained, points=points, axial_strain=axial_strain), start,
                    integrator=integrator, keep_solution=keep)


# ---------------------------------------------------------------------------------------------- the solution
@pytest.mark.parametrize("integrator", ["dopri5", "fehlberg23", "rk4", "sdirk4", "radau5", "scipy-RK45"])
@pytest.mark.parametrize("name", ["vw+igs", "gsh"])
def test_the_kept_solution_is_the_one_the_rows_were_filled_from(name, integrator):
    _check_solution(_run(name, "karlsruhe", 37, integrator))


def test_auto_keeps_dopri5_s_steps_and_then_radau5_s():
    """GSH with dynamic T_g is stiff: auto switches to radau5 inside the segment; the solution is both methods'."""
    res = _run("gsh", "karlsruhe", 20, "auto", effects="all", axial_strain=0.02)
    assert res.integrator == "dopri5+radau5"
    pieces = res.solution.pieces
    assert [p.collocation is not None for p in pieces] == [False, True]
    assert pieces[0].end == pytest.approx(res.stiff_from["time"], rel=1e-12) == pieces[1].start
    _check_solution(res)


def _check_solution(res):
    sol = res.solution
    assert sol is not None
    assert np.allclose(sol(res.t), res.y, rtol=1e-12, atol=1e-15)  # every row, the limit row included
    knots = sol.knots()
    assert knots[0] == 0.0 and knots[-1] == pytest.approx(res.t[-1], rel=1e-12)
    # its derivative is that of the interpolant (inside each step, by central differences of the solution itself)
    h = np.diff(knots)
    ok = h > 1e-6 * knots[-1]  # (the last steps before a limit can be too short for differences in double precision)
    mid, h = (0.5 * (knots[1:] + knots[:-1]))[ok], h[ok]
    num = (sol(mid + 1e-3 * h) - sol(mid - 1e-3 * h)) / (2e-3 * h)[:, None]
    roundoff = 1e-12 * np.abs(res.y).max(axis=0) / h[:, None]
    assert np.all(np.abs(sol(mid, derivative=True) - num) <= 1e-4 * np.abs(num) + roundoff)


def test_keeping_the_solution_changes_no_step_and_no_row_and_grows_past_its_first_room(monkeypatch):
    kept = _run("vw", "karlsruhe", 50)
    plain = _run("vw", "karlsruhe", 50, keep=False)
    assert plain.solution is None and np.array_equal(kept.y, plain.y) and kept.stats.steps == plain.stats.steps
    # kernel calls of 13 evaluations: room for 14 steps at first, grown between the calls
    monkeypatch.setattr(segment, "EVALS_PER_CALL", 13)
    again = _run("vw", "karlsruhe", 50)
    assert again.stats.steps > 14
    assert np.array_equal(again.y, kept.y) and len(again.solution.knots()) == len(kept.solution.knots())
    t = np.linspace(0.0, kept.t[-1], 333)
    assert np.array_equal(again.solution(t), kept.solution(t))
    # more steps than the most a segment keeps: none kept (the numbers are then read off the rows), the same rows
    monkeypatch.setattr(integrator_base, "KEPT_STEPS_MAX", 20)
    capped = _run("vw", "karlsruhe", 50)
    assert capped.stats.steps > 20 and capped.solution is None and np.array_equal(capped.y, kept.y)


def test_the_rows_do_not_steer_the_steps():
    few, many = _run("kolymbas", "karlsruhe", 10), _run("kolymbas", "karlsruhe", 1000)
    assert np.array_equal(few.solution.knots(), many.solution.knots())
    assert np.array_equal(few.y, many.y[::100])


# ---------------------------------------------------------------------------------------------- located numbers
def _numbers(df):
    return {r["model"]: r["metrics"] for r in df.attrs["gshlab"]["runs"]}


CASES = [("triaxial", dict(drained=False)), ("triaxial", {}), ("triaxial", dict(constant_p=True, axial_strain=0.1)),
         ("oedometer", dict(unload_to=100.0)), ("dss", {}), ("dss", dict(drained=False, gamma_max=0.05))]


@pytest.mark.parametrize("test,options", CASES)
def test_the_numbers_are_the_same_whatever_the_rows(test, options):
    kw = dict(model="gsh,vw,vw+igs,kolymbas", material="karlsruhe", **options)
    if test != "triaxial":
        kw["model"] = "gsh,vw,kolymbas"
    a, b = (_numbers(getattr(gshlab, test)(points=n, **kw)) for n in (100, 1000))
    for model in a:
        assert set(a[model]) == set(b[model])
        for name, x in a[model].items():
            assert b[model][name] == pytest.approx(x, rel=1e-6, abs=1e-12), (model, name)


def test_the_phase_transformation_of_vw_igs_is_located_after_its_elastic_rise(cli, tmp_path):
    """p′ rises elastically 100 → 106 kPa, falls to ~79.3 kPa at ε_a ~ 0.86 %, then rises: the transformation is
    the minimum, whatever the rows (issue 24: --points 1000 said there was none)."""
    for n in (100, 1000):
        code, out, err = cli("triaxial", "--undrained", "--model", "vw+igs", "--material", "karlsruhe", "--points",
                             str(n), "--json", tmp_path / f"t{n}.json", "--csv", tmp_path / f"t{n}.csv")
        assert code == 0, err
        assert "phase transformation at q 90.65 kPa (p′ 79.34 kPa, ε_a 0.86 %)" in out
    m100, m1000 = (json.loads((tmp_path / f"t{n}.json").read_text())["runs"][0]["metrics"] for n in (100, 1000))
    assert m100["p_min"] == pytest.approx(m1000["p_min"], rel=1e-6) and m100["p_pt"] == pytest.approx(m100["p_min"])
    import pandas as pd

    rows = pd.read_csv(tmp_path / "t1000.csv")
    k = int(rows.p.idxmin())
    assert rows.p.iloc[:k].max() > 105.0 and m1000["p_min"] <= rows.p.min() <= m1000["p_min"] * (1 + 1e-5)
    assert rows.eps_a[k - 1] <= m1000["eps_a_pt"] <= rows.eps_a[k + 1]


def test_compare_keeps_the_phase_transformation_and_agrees_with_the_test(cli, tmp_path):
    code, out, err = cli("compare", "triaxial", "--undrained", "--model", "vw,vw+igs", "--material", "karlsruhe",
                         "--metrics", tmp_path / "m.csv", "--json", tmp_path / "m.json")
    assert code == 0, err
    import pandas as pd

    m = pd.read_csv(tmp_path / "m.csv").pivot(index="model", columns="metric", values="value")
    assert {"q_pt", "p_pt", "eps_a_pt"} <= set(m.columns) and not m.loc["vw+igs", ["q_pt", "p_pt"]].isna().any()
    runs = {r["model"]: r["metrics"] for r in json.loads((tmp_path / "m.json").read_text())["runs"]}
    single = _numbers(gshlab.triaxial(model="vw,vw+igs", material="karlsruhe", drained=False))
    for model in ("vw", "vw+igs"):  # compare runs the test's own path: the same numbers to the last digit
        assert runs[model] == single[model]
        for name in ("p_pt", "q_pt", "eps_a_pt", "p_min"):
            assert m.loc[model, name] == pytest.approx(single[model][name], rel=1e-9)


def test_a_plateau_reports_where_it_is_reached_in_the_test_and_in_compare(cli, tmp_path):
    """kolymbas's drained triaxial stress ratio reaches its limit and stays there to 1e-6: its φ_peak strain is where
    it first comes within 1e-4 of it (issue 24: 12.40 % in triaxial, 18.81 % in compare)."""
    code, out, err = cli("triaxial", "--model", "vw,kolymbas", "--material", "karlsruhe")
    assert code == 0, err
    code, out2, err = cli("compare", "triaxial", "--model", "vw,kolymbas", "--material", "karlsruhe", "--metrics",
                          tmp_path / "m.csv")
    assert code == 0, err
    lines = {ln.split()[0]: ln for ln in out.splitlines()[:2]}
    lines2 = {ln.split()[0]: ln for ln in out2.splitlines()[:2]}
    assert lines == lines2 and "(a plateau to the end)" in lines["kolymbas"] and "plateau" not in lines["vw"]
    import pandas as pd

    m = pd.read_csv(tmp_path / "m.csv").pivot(index="model", columns="metric", values="value")
    df = gshlab.triaxial(model="kolymbas", material="karlsruhe", points=2000)
    eta = np.abs(df.eta.to_numpy())
    first = df.eps_a.to_numpy()[np.argmax(eta >= eta.max() * (1 - 1e-4))]
    assert m.loc["kolymbas", "eps_a_peak"] == pytest.approx(first, abs=1e-4)
    assert np.all(eta[df.eps_a.to_numpy() >= first] >= eta.max() * (1 - 1e-4))  # within the band to the end
    assert f"at ε_a {100 * m.loc['kolymbas', 'eps_a_peak']:.2f} %" in lines["kolymbas"]


def test_the_peak_of_a_smooth_curve_is_its_maximum_on_the_solution():
    df = gshlab.triaxial(model="vw", material="karlsruhe", points=4000)
    eta = df.eta.to_numpy()
    k = int(eta.argmax())
    v = _numbers(gshlab.triaxial(model="vw", material="karlsruhe", points=20))["vw"]
    assert v["eta_peak"] >= eta.max() and v["eta_peak"] == pytest.approx(eta.max(), rel=1e-7)
    assert df.eps_a[k - 1] <= v["eps_a_peak"] <= df.eps_a[k + 1]
    assert not v["peak_plateau"] and not v["peak_rising"]


def test_small_strain_secants_from_the_solution_match_a_refined_run():
    """E_sec_1e-5 needs no row at 1e-5: on the solution it equals the secant of a run that ends there."""
    v = _numbers(gshlab.triaxial(model="gsh,vw+igs", material="karlsruhe", points=5))
    for model in ("gsh", "vw+igs"):
        short = gshlab.triaxial(model=model, material="karlsruhe", axial_strain=1e-5, points=1, tol=1e-9)
        assert v[model]["E_sec_1e-5"] == pytest.approx(short.q.iloc[-1] / 1e-5, rel=1e-4), model


def test_the_summary_line_the_json_and_the_metrics_table_are_one_computation(cli, tmp_path):
    code, out, err = cli("compare", "triaxial", "--model", "vw,kolymbas", "--material", "karlsruhe", "--points",
                         "30", "--metrics", tmp_path / "m.csv", "--json", tmp_path / "m.json")
    assert code == 0, err
    import pandas as pd

    m = pd.read_csv(tmp_path / "m.csv")
    runs = {r["model"]: r["metrics"] for r in json.loads((tmp_path / "m.json").read_text())["runs"]}
    for row in m.itertuples():
        if row.metric in runs[row.model]:
            assert row.value == pytest.approx(runs[row.model][row.metric], rel=1e-9)
    for line in out.splitlines()[:2]:
        model = line.split()[0]
        assert f"φ_peak {runs[model]['phi_peak_deg']:5.2f}° at ε_a {100 * runs[model]['eps_a_peak']:.2f} %" in line


# ---------------------------------------------------------------------------------------------- void ratio
def test_gsh_s_oedometer_stops_where_its_void_ratio_reaches_zero(cli, tmp_path):
    """Issue 24 item 3 / issue 27 item 4: e = −0.489 at 5 MPa and −0.96 at 100 MPa, both with exit 0."""
    for sigma in ("5000", "100000"):
        code, out, err = cli("oedometer", "--model", "gsh", "--material", "karlsruhe", "--sigma-max", sigma, "--csv",
                             tmp_path / "o.csv", "--json", tmp_path / "o.json")
        assert code == 0, err
        meta = json.loads((tmp_path / "o.json").read_text())
        assert meta["stopped"]["reason"] == "void_ratio" and "reached 0" in meta["stopped"]["message"]
        import pandas as pd

        e = pd.read_csv(tmp_path / "o.csv").e
        assert e.min() > 0.0 and e.iloc[-1] == pytest.approx(0.0, abs=1e-8)
        assert "stopped at a physical limit: void_ratio" in err and "[stopped: void_ratio]" in out


def test_gsh_s_void_ratio_law_is_a_limit_where_a_vanishes():
    model = build_model("gsh", "karlsruhe")
    q = model.initial_state(np.array([100.0, 100, 100, 0, 0, 0]), 0.7)
    k = model.limits.index("void_ratio")
    assert model.margins(q, 2.17)[k] == pytest.approx(0.0, abs=1e-15) and model.margins(q, 2.2)[k] < 0
    assert model.margins(q, 1e-3)[k] > 0.99  # e -> 0 is the engine's limit, for every model
    with pytest.raises(gshlab.InputError, match=r"\(0, 2.17\)"):
        model.check_start(np.array([100.0, 100, 100, 0, 0, 0]), 2.2)


MODELS = ["gsh", "vw", "vw+igs", "kolymbas", "elastic", "hypoelastic"]


@settings(max_examples=80, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(model=st.sampled_from(MODELS), test=st.sampled_from(["oedometer", "triaxial", "triaxial-undrained",
                                                              "isotropic"]),
       e0=st.floats(0.05, 1.2), stress=st.floats(1e3, 1e4))
def test_no_run_writes_a_void_ratio_of_zero_or_less_with_exit_code_0(model, test, e0, stress):
    """Oedometer, triaxial and isotropic paths to 10 MPa, every model, any start void ratio: a run either ends
    with e > 0 everywhere, or stops at a named limit with e > 0 in every row it wrote, or is refused."""
    from gshlab.engine.path import Control, Path, Segment, Start

    material = {"elastic": "reference-elastic", "hypoelastic": "reference-elastic"}.get(model, "karlsruhe")
    m = build_model(model, material)
    p0 = 100.0
    if test == "oedometer":
        seg = Segment([Control("sig_a", "by", stress - p0), Control("eps_r", "hold")], duration=1.0, points=20)
    elif test == "isotropic":
        seg = Segment([Control("p", "by", stress - p0), Control("q", "hold")], duration=1.0, points=20)
    elif test == "triaxial":
        seg = Segment([Control("eps_a", "by", 0.6), Control("sig_r", "by", stress - p0)], duration=1.0, points=20)
    else:
        seg = Segment([Control("eps_a", "by", 0.6), Control("eps_v", "hold")], duration=1.0, points=20)
    try:
        res = simulate(m, Path([seg]), Start(np.array([p0, p0, p0, 0, 0, 0]), e0), keep_solution=True)
    except gshlab.InputError:
        return  # refused at the start (e0 outside what the model takes)
    assert res.stopped is None or res.stopped.kind in ("limit", "failure")
    if res.stopped is None or res.stopped.kind == "limit":  # exit 0
        assert np.all(res.void_ratio > 0.0), (res.stopped, res.void_ratio.min())
        assert np.all(np.isfinite(res.y))


# ---------------------------------------------------------------------------------------------- fair partners
def test_small_strain_numbers_of_a_model_without_small_strain_stiffness_are_labelled(cli, tmp_path):
    code, out, err = cli("compare", "triaxial", "--model", "gsh,vw,vw+igs", "--material", "karlsruhe", "--metrics",
                         tmp_path / "m.csv", "--json", tmp_path / "m.json", "--plot", tmp_path / "m.png")
    assert code == 0, err
    import pandas as pd

    m = pd.read_csv(tmp_path / "m.csv")
    assert not m.isna().any().any()  # the note of a row without one is "-", never an empty cell
    labelled = set(map(tuple, m[m.note == "without small-strain stiffness"][["model", "metric"]].to_numpy()))
    assert labelled == {("vw", "E_sec_1e-5"), ("vw", "G0")}  # not gsh, not vw+igs, not vw's E50 or strength
    assert "* vw: E_sec_1e-5, G0 without small-strain stiffness" in out and "vw+igs has one" in out
    table = next(ln for ln in out.splitlines() if ln.startswith("G0 "))
    assert table.split()[3].endswith("*") and not table.split()[2].endswith("*")  # vw's value marked, gsh's not
    meta = json.loads((tmp_path / "m.json").read_text())
    assert {(r["model"], r["metric"]) for r in meta["metrics"] if r["note"] != "-"} == labelled


def test_a_set_calibrated_at_one_density_says_so_where_it_runs_far_from_it(cli, tmp_path):
    from gshlab.materials import CALIBRATION_E_TOLERANCE, MATERIALS, WU_DENSE_KARLSRUHE_E

    assert MATERIALS["karlsruhe"].calibrated_at["kolymbas"][0] == WU_DENSE_KARLSRUHE_E
    assert MATERIALS["wu-dense-karlsruhe"].e0 == WU_DENSE_KARLSRUHE_E  # its default start is the density it describes
    code, out, err = cli("compare", "triaxial", "--model", "vw,kolymbas", "--material", "karlsruhe", "--metrics",
                         tmp_path / "m.csv", "--json", tmp_path / "m.json")
    assert code == 0, err
    assert "kolymbas: its parameter set (material karlsruhe) was calibrated at one density, e = 0.55" in err
    meta = json.loads((tmp_path / "m.json").read_text())
    cal = {r["model"]: r.get("calibrated_at") for r in meta["runs"]}
    assert cal["vw"] is None and cal["kolymbas"]["far"] and cal["kolymbas"]["e0"] == 0.7
    assert any("calibrated at one density" in w for w in meta["warnings"])
    import pandas as pd

    m = pd.read_csv(tmp_path / "m.csv")
    assert (m[m.model == "kolymbas"].note.str.contains("set calibrated at e = 0.55, run from e0 = 0.7")).all()
    assert (m[m.model == "vw"].note.isin(["-", "without small-strain stiffness"])).all()
    assert "† kolymbas: its parameter set describes the sand at e = 0.55" in out
    # near the density it was calibrated at: recorded, not warned of
    df = gshlab.triaxial(model="kolymbas", material="karlsruhe", e0=WU_DENSE_KARLSRUHE_E + 0.9 *
                         CALIBRATION_E_TOLERANCE, axial_strain=0.01, points=5)
    (run,) = df.attrs["gshlab"]["runs"]
    assert not run["calibrated_at"]["far"] and not df.attrs["gshlab"]["warnings"]
    code, out, _ = cli("materials", "wu-dense-karlsruhe")
    assert "calibrated at e = 0.55: [pub] Wu (1992)" in out


def test_the_calibration_density_is_where_vw_on_the_same_sand_has_the_set_s_peak_friction():
    """wu-dense-karlsruhe's e = 0.55 [derived]: vw with the karlsruhe set reaches the Kolymbas set's φ_peak there."""
    from gshlab.materials import WU_DENSE_KARLSRUHE_E

    kol = _numbers(gshlab.triaxial(model="kolymbas", material="karlsruhe", points=10))["kolymbas"]["phi_peak_deg"]
    phi = {e: _numbers(gshlab.triaxial(model="vw", material="karlsruhe", e0=e, points=10))["vw"]["phi_peak_deg"]
           for e in (WU_DENSE_KARLSRUHE_E - 0.01, WU_DENSE_KARLSRUHE_E, WU_DENSE_KARLSRUHE_E + 0.01)}
    assert phi[WU_DENSE_KARLSRUHE_E] == pytest.approx(kol, abs=1.0)
    assert phi[WU_DENSE_KARLSRUHE_E - 0.01] > kol > phi[WU_DENSE_KARLSRUHE_E + 0.01]  # the nearest hundredth


def test_a_turn_is_a_change_beyond_the_run_s_accuracy_not_a_wiggle_of_its_interpolant():
    """Fixed-step Euler's quadratic extension wiggles by less than tol near the start; its phase transformation is
    the one dopri5 locates (to Euler's accuracy), not a dip of 1e-7 kPa at ε_a = 0."""
    ref = _numbers(gshlab.triaxial(model="vw+igs", material="karlsruhe", drained=False))["vw+igs"]
    euler = _numbers(gshlab.triaxial(model="vw+igs", material="karlsruhe", drained=False, integrator="euler"))
    assert euler["vw+igs"]["eps_a_pt"] == pytest.approx(ref["eps_a_pt"], rel=0.02)
    assert euler["vw+igs"]["p_pt"] == pytest.approx(ref["p_pt"], rel=0.01)


# ---------------------------------------------------------------------------------------------- the root finder and maximiser
class _Counted:
    def __init__(self, f):
        self.f, self.n = f, 0

    def __call__(self, x):
        self.n += 1
        return self.f(x)


@pytest.mark.parametrize("f, a, b, root", [
    (lambda x: x ** 3 - 2.0, 1.0, 2.0, 2.0 ** (1 / 3)),
    (lambda x: -np.sin(x), 2.0, 4.0, np.pi),
    (lambda x: x ** 10 - 0.5, 0.0, 1.0, 0.5 ** 0.1),  # convex: plain regula falsi keeps b = 1 and never shrinks the bracket
    (lambda x: 1.0 - np.exp(-40.0 * (x - 0.999)), 0.0, 1.0, 0.999),  # the root at one end of its bracket
])
def test_the_root_finder_finds_known_roots_to_its_tolerance_and_stays_on_the_upper_side(f, a, b, root):
    from gshlab.tests_lab.metrics import LOCATE_TOL, _root

    g = _Counted(f)
    x = _root(g, a, b, float(f(a)), float(f(b)))
    assert abs(x - root) <= 2 * LOCATE_TOL * (b - a) + 1e-15
    assert f(x) >= 0.0  # the returned place is where the curve has reached the level
    assert g.n <= 40  # Illinois: superlinear on both sides (plain regula falsi: > 5000 on x^10, bracket still 0.07)


def test_the_root_finder_confirms_a_step_that_lands_on_the_root_at_once():
    """|ε_a| of a strain-controlled path is linear in t: regula falsi lands on its crossing in one step (a hair below
    it); the next step is half the tolerance above, not 41 bisections from the far end of the bracket."""
    from gshlab.tests_lab.metrics import LOCATE_TOL, _root

    g = _Counted(lambda x: x * 1e-5 - 1e-5 - 3e-21)
    x = _root(g, 0.0, 20.0, -1e-5, 19e-5)
    assert g.n <= 3 and 1.0 <= x <= 1.0 + 20.0 * LOCATE_TOL


def test_the_root_finder_returns_an_exact_end_and_ends_on_a_bracket_narrower_than_its_tolerance():
    from gshlab.tests_lab.metrics import _root

    assert _root(lambda x: x - 0.25, 0.0, 0.25, -0.25, 0.0) == 0.25
    a, b = 1.0, 1.0 + 1e-7  # a step's bracket late in a run: 1e-12 of it is below the float spacing at t = 1
    x = _root(lambda x: x - (1.0 + 3e-8), a, b, -3e-8, 7e-8)
    assert x == pytest.approx(1.0 + 3e-8, abs=1e-15) and x >= 1.0 + 3e-8


@pytest.mark.parametrize("f, a, b, top", [
    (lambda x: 1.0 - (x - 0.3) ** 2, 0.0, 1.0, 0.3),
    (lambda x: np.sin(x), 0.5, 3.0, np.pi / 2),
    (lambda x: -np.cosh(x - 0.7), -2.0, 5.0, 0.7),
    (lambda x: x, 0.0, 1.0, 1.0),  # one-sided: the largest value at an end of the bracket
    (lambda x: -x, 0.0, 1.0, 0.0),
    (lambda x: -(x - 1.00003) ** 2, 1.0, 1.0001, 1.00003),  # a bracket of 1e-4 at t = 1 (golden section hung)
])
def test_the_maximiser_finds_known_maxima_to_its_tolerance(f, a, b, top):
    from gshlab.tests_lab.metrics import EXTREME_TOL, _largest

    g = _Counted(f)
    x, v = _largest(g, a, b)
    assert a <= x <= b and v == f(x)
    # at a smooth maximum f is flat to round-off within √eps of it; at an end it is off by its slope (here <= 1)
    # times the tolerance (the caller compares with its sample there)
    assert v >= f(top) - 4 * np.finfo(float).eps * max(1.0, abs(f(top))) - 2 * EXTREME_TOL * (b - a)
    assert abs(x - top) <= 1e-7 * (b - a) + 1e-12
    assert g.n <= 8  # 64 places a call, the bracket 32.5x narrower: 6 calls to 1e-9 of it (golden section: 45)


def test_a_curve_still_rising_at_its_end_has_its_largest_value_there_not_an_ulp_before():
    """GSH's seed-elastic drained triaxial on karlsruhe still hardens at 20 %: the solution an ulp before the end is
    as high to round-off, and the refinement must not move the peak off the end."""
    m = _numbers(gshlab.triaxial(model="gsh", material="karlsruhe", points=10))["gsh"]
    assert m["peak_rising"] and not m["peak_plateau"] and m["eps_a_peak"] == pytest.approx(0.2, abs=1e-15)


@pytest.mark.skipif(not jit.active(), reason="the interpreted kernels only (GSHLAB_JIT=0 or no numba)")
@pytest.mark.parametrize("form", ["quadratic", "hermite", "collocation"])
def test_the_compiled_evaluation_of_kept_steps_is_their_array_form_bit_for_bit(form, monkeypatch):
    """StepPieces evaluates a compiled loop (gshlab.engine.solution.pieces_at) where the kernels are compiled and its
    array form where they are not: the located numbers are the same either way, to the last bit."""
    from gshlab.engine import solution
    from gshlab.engine.solution import StepPieces

    rng = np.random.default_rng(11)
    n, ny = 40, 19
    h = 10.0 ** rng.uniform(-6, 0, n)
    t0 = np.concatenate([[0.0], np.cumsum(h)[:-1]])
    Q = rng.standard_normal((n, 5, ny)) * 10.0 ** rng.uniform(-8, 3, (n, 5, ny))
    nodes = np.array([0.155, 0.645, 0.8, -1.3, 1.9, -0.7]) if form == "collocation" else None
    pieces = StepPieces(t0, h, t0 + h, Q, form == "hermite", nodes)
    t = np.sort(np.concatenate([rng.uniform(0.0, t0[-1] + h[-1], 300), t0, t0 + h]))
    for derivative in (False, True):
        compiled = pieces(t, derivative)
        with monkeypatch.context() as m:
            m.setattr(solution.jit, "active", lambda: False)
            array = pieces(t, derivative)
        assert np.array_equal(compiled, array), (form, derivative, np.max(np.abs(compiled - array)))


@pytest.mark.skipif(not jit.active(), reason="the interpreted kernels only (GSHLAB_JIT=0 or no numba)")
@pytest.mark.parametrize("test,options", [
    ("triaxial", dict(model="vw,gsh,kolymbas", material="karlsruhe")),
    ("triaxial", dict(model="vw,vw+igs,gsh", material="karlsruhe", drained=False)),
    ("triaxial", dict(model="vw", material="toyoura", compression=False, p0=50.0)),
    ("triaxial", dict(model="gsh,vw", material="karlsruhe", effects="all", axial_strain=0.002)),
    ("triaxial", dict(model="vw", material="karlsruhe", integrator="rk4")),
    ("triaxial", dict(model="vw", material="karlsruhe", integrator="sdirk4", drained=False)),
    ("triaxial", dict(model="vw", material="karlsruhe", integrator="radau5")),
    ("oedometer", dict(model="vw,gsh", material="karlsruhe", unload_to=100.0)),
])
def test_the_compiled_refinements_find_what_the_rounds_find_bit_for_bit(test, options, monkeypatch):
    """Where the kernels are compiled, a located number's refinement runs in one call (gshlab.engine.locate) instead
    of round by round through the searches: every headline number and metric is the same to the last bit, and the
    compiled refinement ran for most of them (the undrained u_pore, the stiff scene's collocation steps, the
    oedometer's two segments and a bracket across their boundary included; the void-ratio check's crossing is
    refined in rounds)."""
    from gshlab.tests_lab import metrics
    from gshlab.tests_lab.oedometer import OEDOMETER
    from gshlab.tests_lab.triaxial import TRIAXIAL

    lab = {"triaxial": TRIAXIAL, "oedometer": OEDOMETER}[test]

    def bits(d):
        return {k: float(v).hex() if isinstance(v, float) else v for k, v in d.items()}

    def found():  # a fresh run each time: a result keeps the numbers found on it
        return [(bits(metrics.headline(test, r)), bits(metrics.numbers(test, r)[0]), metrics.numbers(test, r)[1])
                for r in lab.lab_run(dict(options)).results]

    ran = []
    refine = metrics.Curve._compiled

    def spy(self, *args, **kwargs):
        out = refine(self, *args, **kwargs)
        ran.append(out is not None)
        return out

    monkeypatch.setattr(metrics, "_numbers_on_kernel", lambda test, g: None)  # the whole search compiled: below
    monkeypatch.setattr(metrics.Curve, "_compiled", spy)
    compiled = found()
    monkeypatch.setattr(metrics.Curve, "_compiled", lambda self, *args, **kwargs: None)
    assert compiled == found()
    assert sum(ran) > 0.5 * len(ran) and len(ran) >= 4 * len(compiled)


#: runs whose numbers the compiled searches find: triaxial drained and undrained, dense and loose, extension, a run
#: too short for the small-strain modulus, the stiff scene's collocation steps, every kind of step, steps of two kinds
#: in one solution (vw+igs: its segment goes on with radau5's collocation steps where dopri5's grew stiff); oedometer
#: loading and unloading (two segments), loading alone
_SEARCHED = [
    ("triaxial", dict(model="vw,gsh,kolymbas,vw+igs", material="karlsruhe")),
    ("triaxial", dict(model="vw,gsh,kolymbas,vw+igs", material="karlsruhe", drained=False)),
    ("triaxial", dict(model="vw,kolymbas", material="karlsruhe", e0=0.9)),
    ("triaxial", dict(model="vw,kolymbas", material="karlsruhe", e0=0.9, drained=False)),
    ("triaxial", dict(model="gsh", material="karlsruhe", drained=False, p0=300.0)),
    ("triaxial", dict(model="vw", material="toyoura", compression=False, p0=50.0)),
    ("triaxial", dict(model="vw", material="karlsruhe", axial_strain=5e-6)),
    ("triaxial", dict(model="gsh,vw", material="karlsruhe", effects="all", axial_strain=0.002)),
    ("triaxial", dict(model="vw", material="karlsruhe", integrator="rk4")),
    ("triaxial", dict(model="vw", material="karlsruhe", integrator="sdirk4", drained=False)),
    ("triaxial", dict(model="vw", material="karlsruhe", integrator="radau5")),
    ("triaxial", dict(model="elastic,hypoelastic")),
    ("oedometer", dict(model="vw,gsh,kolymbas,vw+igs", material="karlsruhe", unload_to=100.0)),
    ("oedometer", dict(model="vw,gsh", material="toyoura", e0=0.9)),
]


@pytest.mark.skipif(not jit.active(), reason="the interpreted kernels only (GSHLAB_JIT=0 or no numba)")
def test_the_compiled_searches_find_what_the_searches_find_bit_for_bit(monkeypatch):
    """Where the kernels are compiled, a triaxial or oedometer run's located numbers — the headline's and the test's —
    are found in one call (gshlab.engine.locate.triaxial, .oedometer): every one is the same to the last bit as the
    searches' in Python (with their compiled refinements, and round by round), on every run here, and the runs take
    every branch of them (a peak, a plateau, a rise to the end; a phase transformation found and not; no
    small-strain modulus; an oedometer's Cc and Cs)."""
    from gshlab.tests_lab import metrics
    from gshlab.tests_lab.oedometer import OEDOMETER
    from gshlab.tests_lab.triaxial import TRIAXIAL

    def bits(d):
        return {k: float(v).hex() if isinstance(v, float) else v for k, v in d.items()}

    def found(test, options, on_kernel):
        out = []
        lab = {"triaxial": TRIAXIAL, "oedometer": OEDOMETER}[test]
        for r in lab.lab_run(dict(options)).results:  # a fresh run: a result keeps the numbers found on it
            out.append((bits(metrics.headline(test, r)), bits(metrics.numbers(test, r)[0]),
                        metrics.numbers(test, r)[1]))
            assert (r.__dict__["_kernel_numbers"][test][0] is not None) == on_kernel, (options, r.model.label)
        return out

    seen = set()
    for test, options in _SEARCHED:
        compiled = found(test, options, True)
        for _, nums, missing in compiled:
            seen.update(k for k in ("peak_plateau", "peak_rising") if nums.get(k))
            seen.update(k for k in ("q_pt", "E_sec_1e-5", "dilatancy_max", "Cc", "Cs") if k in nums)
            seen.update(f"{k} missing" for k in ("q_pt", "E_sec_1e-5") if k in missing)
        with monkeypatch.context() as m:
            m.setitem(metrics._KERNEL_SEARCHES, test, lambda g: None)
            assert compiled == found(test, options, False), options
            m.setattr(metrics.Curve, "_compiled", lambda self, *args, **kwargs: None)
            assert compiled == found(test, options, False), options
    assert seen >= {"peak_plateau", "peak_rising", "q_pt", "q_pt missing", "E_sec_1e-5", "E_sec_1e-5 missing",
                    "dilatancy_max", "Cc", "Cs"}, seen
