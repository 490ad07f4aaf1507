"""The numbers an engineer reads first, each defined once (gshlab.tests_lab.metrics): the comparison table of
`gshlab compare`, the summary lines and the sweep summary agree; the definitions hold on closed forms and on a vw
run that shows a phase transformation."""
import json
import math
import re
from io import StringIO

import numpy as np
import pandas as pd
import pytest

import gshlab
from gshlab.tests_lab.metrics import phase_transformation, phi_from_eta, triaxial_numbers


def _cols(df):
    return {c: df[c].to_numpy() for c in df.columns}


def _wide(path):
    return pd.read_csv(path).pivot(index="model", columns="metric", values="value")


def test_mohr_coulomb_angle_of_the_stress_ratio():
    assert phi_from_eta(1.2) == pytest.approx(30.0)  # sin φ = 3η/(6 + η) = 1/2
    assert phi_from_eta(-6.0 / 7.0) == pytest.approx(30.0)  # extension: 3|η|/(6 − |η|) = 1/2
    assert phi_from_eta(0.0) == 0.0


def test_phase_transformation_is_where_p_stops_falling_and_starts_rising():
    assert phase_transformation({"p": np.array([100.0, 90, 80, 80, 85, 95])}) == 2
    assert phase_transformation({"p": np.array([100.0, 90, 80, 70])}) is None  # falls to the end
    assert phase_transformation({"p": np.array([100.0, 101, 99, 120])}) == 2  # an elastic rise first is passed over
    assert phase_transformation({"p": np.array([100.0, 101, 105, 120])}) is None  # never falls
    assert phase_transformation({"p": np.array([100.0, 100 - 1e-12, 100.0, 90, 95])}) == 3  # round-off is no turn


def test_phase_transformation_of_an_undrained_vw_run():
    df = gshlab.triaxial(model="vw", material="karlsruhe", drained=False, p0=200.0, axial_strain=0.05, points=200)
    v, missing = triaxial_numbers(_cols(df))
    j = phase_transformation(_cols(df))
    p = df.p.to_numpy()
    assert j is not None and 0 < j < len(p) - 1 and "q_pt" not in missing
    assert np.all(np.diff(p[: j + 1]) < 0) and np.all(np.diff(p[j:]) > 0)  # contractive, then dilative
    assert v["p_pt"] == p[j] == v["p_min"] and v["q_pt"] == df.q.iloc[j] and 0 < v["eps_a_pt"] < 0.05
    assert 80.0 < v["p_min"] < 120.0 and v["u_pore_max"] == pytest.approx(df.u_pore.max())
    # loose and at a higher pressure, p′ falls throughout the first 2 %: no phase transformation, and it says why
    loose = gshlab.triaxial(model="vw", material="karlsruhe", drained=False, p0=300.0, e0=0.9, axial_strain=0.02)
    v, missing = triaxial_numbers(_cols(loose))
    assert np.all(np.diff(loose.p) < 0) and "q_pt" not in v and "phase transformation" in missing["q_pt"]


def test_the_secant_moduli_and_dilatancy_of_the_elastic_reference_are_exact():
    df = gshlab.triaxial(model="elastic", material="reference-elastic", axial_strain=0.01, points=50)
    v, _ = triaxial_numbers(_cols(df))
    assert v["E50"] == pytest.approx(1e5, rel=1e-9)  # q = E ε_a at constant σ_r
    assert v["dilatancy_max"] == pytest.approx(-(1 - 2 * 0.25), rel=1e-9)  # −dε_v/dε_a = −(1 − 2ν)
    assert v["eta_peak"] == pytest.approx(df.eta.max()) and v["eps_a_peak"] == pytest.approx(0.01)


def test_compare_table_is_long_with_the_difference_to_the_first_model_and_no_nan(cli, tmp_path):
    code, out, err = cli("compare", "triaxial", "--model", "vw,elastic,kolymbas", "--material",
                         "vw=karlsruhe,elastic=reference-elastic,kolymbas=karlsruhe", "--axial-strain", "0.02",
                         "--metrics", tmp_path / "m.csv", "--json", tmp_path / "m.json")
    assert code == 0, err
    m = pd.read_csv(tmp_path / "m.csv")
    assert list(m.columns) == ["metric", "model", "value", "unit", "reference", "difference", "note"]
    assert not m.drop(columns="note").isna().any().any()
    for metric, g in m.groupby("metric"):
        ref = g[g.model == g.reference.iloc[0]].value.iloc[0]
        # the CSV keeps 10 significant digits of each number: the difference is exact to that of the largest
        assert np.allclose(g.difference, g.value - ref, rtol=0, atol=1e-9 * max(1.0, g.value.abs().max())), metric
    # the elastic reference has no limit surface: left out of those rows, and the JSON says why
    limits = m[m.metric == "phi_limit_tc_deg"]
    assert list(limits.model) == ["vw", "kolymbas"]
    left = json.loads((tmp_path / "m.json").read_text())["metrics_left_out"]
    assert set(left) == {"elastic"} and "limit surface" in left["elastic"]["phi_limit_tc_deg"]
    assert "elastic: no phi_limit_tc_deg" in out  # the printed table says so too


def test_the_probe_metrics_are_those_of_gshlab_moduli_and_yield(cli, tmp_path):
    code, out, err = cli("compare", "triaxial", "--model", "gsh,vw,vw+igs,kolymbas", "--material", "karlsruhe",
                         "--sigma0", "150,75", "--e0", "0.68", "--axial-strain", "0.01", "--metrics",
                         tmp_path / "m.csv")
    assert code == 0, err
    m = _wide(tmp_path / "m.csv")
    mod = gshlab.moduli(model="gsh,vw,vw+igs,kolymbas", material="karlsruhe", sigma_v=150.0, sigma_h=75.0, e0=0.68)
    y = gshlab.yield_surface(model="gsh,vw,vw+igs,kolymbas", material="karlsruhe", p0=100.0, e0=0.68, lode_angles=2)
    for model in ("gsh", "vw", "vw+igs", "kolymbas"):
        assert m.loc[model, "G0"] == pytest.approx(mod[mod.model == model].G_vh.iloc[0], rel=1e-9), model
        lim = y[y.model == model]
        assert m.loc[model, "phi_limit_tc_deg"] == pytest.approx(lim.phi_mc_deg.iloc[0], rel=1e-9), model
        assert m.loc[model, "phi_limit_te_deg"] == pytest.approx(lim.phi_mc_deg.iloc[1], rel=1e-9), model
        assert m.loc[model, "flow_angle_tc_deg"] == pytest.approx(lim.flow_angle_deg.iloc[0], rel=1e-9, abs=1e-9)
    assert m.loc["vw+igs", "G0"] > 3 * m.loc["vw", "G0"]  # m_R L at h = 0


def _number(line: str, label: str) -> float:
    return float(re.search(re.escape(label) + r"\s+([-+\d.]+)", line).group(1))


def test_summary_lines_compare_table_and_sweep_summary_share_one_definition(cli, tmp_path):
    args = ("--model", "vw,kolymbas", "--axial-strain", "0.1")
    code, out, err = cli("compare", "triaxial", *args, "--metrics", tmp_path / "m.csv")
    assert code == 0, err
    m = _wide(tmp_path / "m.csv")
    lines = {ln.split()[0]: ln for ln in out.splitlines()[:2]}
    for model, line in lines.items():
        assert "°" in line and "%" in line and "kPa" in line and "ε_v,end" in line
        assert _number(line, "φ_peak") == pytest.approx(m.loc[model, "phi_peak_deg"], abs=0.005)
        assert _number(line, "at ε_a") == pytest.approx(100 * m.loc[model, "eps_a_peak"], abs=0.005)
        assert _number(line, "ε_v,end") == pytest.approx(100 * m.loc[model, "eps_v_end"], abs=0.005)
    res = gshlab.sweep("triaxial", grid={"p0": [100.0]}, model="vw,kolymbas", axial_strain=0.1)
    s = res.summary.set_index("model")
    single = gshlab.compare_metrics(gshlab.triaxial(model="vw,kolymbas", axial_strain=0.1), "triaxial")
    single = single.pivot(index="model", columns="metric", values="value")
    for model in ("vw", "kolymbas"):
        assert s.loc[model, "phi_peak_deg"] == single.loc[model, "phi_peak_deg"]
        # compare runs the test's own path and reads the same located numbers: equal to the last digit
        assert s.loc[model, "phi_peak_deg"] == pytest.approx(m.loc[model, "phi_peak_deg"], rel=1e-9)
        assert s.loc[model, "eps_a_peak"] == pytest.approx(m.loc[model, "eps_a_peak"], rel=1e-9)


@pytest.mark.parametrize("test,args,words", [
    ("triaxial", ("--undrained", "--p0", "200", "--axial-strain", "0.05"),
     ("p′_min", "u_max", "phase transformation at q", "kPa", "ε_a")),
    ("oedometer", ("--sigma-max", "800", "--unload-to", "200"), ("K0", "end of loading", "C_c", "C_s")),
    ("cyclic", ("--cycles", "3"), ("3 cycles", "p 100.00 →", "kPa/cycle", "u_end", "G_sec", "MPa", "damping")),
    ("cyclic", ("--cycles", "2", "--drained"), ("2 cycles", "ε_v,acc", "%")),
])
def test_summary_lines_name_the_numbers_of_each_test_with_their_units(cli, test, args, words):
    code, out, err = cli(test, "--model", "vw", *args)
    assert code == 0, err
    line = out.splitlines()[0]
    for w in words:
        assert w in line, (w, line)


def test_summary_line_and_table_of_an_oedometer_agree(cli, tmp_path):
    code, out, err = cli("compare", "oedometer", "--model", "vw", "--metrics", tmp_path / "m.csv")
    m = _wide(tmp_path / "m.csv")
    assert _number(out.splitlines()[0], "C_c") == pytest.approx(m.loc["vw", "Cc"], abs=5e-5)
    assert _number(out.splitlines()[0], "K0") == pytest.approx(m.loc["vw", "K0_end_of_loading"], abs=5e-4)
    assert math.isclose(m.loc["vw", "K0_end_of_loading"], 0.5, abs_tol=0.1)


def test_compare_metrics_from_python_leave_the_probes_out():
    df = gshlab.triaxial(model="vw", axial_strain=0.01, points=5)
    m = gshlab.compare_metrics(df, "triaxial")
    assert "phi_peak_deg" in set(m.metric) and "G0" not in set(m.metric)
    assert pd.read_csv(StringIO(m.to_csv(index=False))).notna().all().all()
