"""Issue 13: the two GSH families of each sand, the void-ratio range every model is held to, and the table of what
each preset reproduces."""
import json
import re

import numpy as np
import pytest

import gshlab
from gshlab.materials import FITTED_TO_VW, MATERIALS
from gshlab.materials_view import materials_table
from gshlab.tests_lab.common import build_model

SANDS = sorted(FITTED_TO_VW)


def void_warnings(df):
    return [w for w in df.attrs["gshlab"]["warnings"] if "void ratio leaves the range" in w]


def e_d_and_e_i(material, p):
    """The bounds from the material's vw model itself (not from the range's own formula)."""
    vw = build_model("vw", material)
    pairs = [vw.void_ratios(x) for x in np.atleast_1d(p)]
    return np.array([x[2] for x in pairs]), np.array([x[0] for x in pairs])


# ---------------------------------------------------------------------------------------------- families
@pytest.mark.parametrize("name", SANDS)
def test_each_sand_has_a_seed_elastic_and_a_vw_fitted_gsh_set_with_the_same_other_models(name):
    seed, fit = MATERIALS[name], MATERIALS[name + "-gshfit"]
    assert seed.params["gsh"]["A0"] == fit.params["gsh"]["A0"] == 5100.0 and seed.params["gsh"]["alpha"] == 0.0
    assert seed.source["gsh"].startswith("Seed-elastic GSH set") and name + "-gshfit" in seed.source["gsh"]
    assert fit.source["gsh"].startswith("vw-fitted GSH set") and f"elasticity: {name}." in fit.source["gsh"]
    for model in set(seed.params) - {"gsh"}:
        assert fit.params[model] == seed.params[model] and fit.source[model] == seed.source[model]
    assert seed.e0 == fit.e0 and seed.void_ratio_range == fit.void_ratio_range
    # the elasticity the fit gives up, as its text states it
    a = fit.params["gsh"]["alpha"]
    assert f"A0 = {(1 - a) ** 2.5 * 5100:.3g} MPa" in fit.source["gsh"]
    assert f"(1 - alpha)^(5/3) = {100 * (1 - a) ** (5 / 3):.2g} %" in fit.source["gsh"]
    for text in (seed.source["gsh"], fit.source["gsh"]):
        assert "stress saturates" in text and "every amplitude" in text and "scale with pressure" in text


def test_a_comparison_without_a_material_runs_on_the_seed_elastic_karlsruhe():
    df = gshlab.triaxial(model="gsh,vw", axial_strain=1e-3, points=2)
    assert set(df.material) == {"karlsruhe"}
    assert df.attrs["gshlab"]["params"]["gsh"]["alpha"] == 0.0


def test_the_fitted_set_s_small_strain_moduli_are_the_stated_share_of_the_seed_elastic_set_s():
    # (α, A0) and (0, (1 − α)^(5/2) A0) respond alike (PHYSICS §G5), so G ∝ A^(2/3) scales by (1 − α)^(5/3)
    seed, fit = (gshlab.moduli(model="gsh", material=m, sigma_v=200.0, sigma_h=100.0)
                 for m in ("karlsruhe", "karlsruhe-gshfit"))
    share = (1 - MATERIALS["karlsruhe-gshfit"].params["gsh"]["alpha"]) ** (5 / 3)
    for col in ("E_v", "E_h", "G_vh", "G_hh"):
        assert fit[col].iloc[0] == pytest.approx(share * seed[col].iloc[0], rel=1e-9), col


# ---------------------------------------------------------------------------------------------- void-ratio range
def test_the_range_of_a_vw_sand_is_e_d_and_e_i_of_its_vw_set():
    p = np.array([1.0, 100.0, 1000.0, 5000.0])
    low, high = MATERIALS["hostun"].void_ratio_range.at(p)
    ed, ei = e_d_and_e_i("hostun", p)
    assert np.allclose(low, ed, rtol=1e-12) and np.allclose(high, ei, rtol=1e-12)
    low, high = MATERIALS["ballotini"].void_ratio_range.at(p)  # no vw set: constants (sphere packings)
    assert np.all(low == 0.36 / 0.64) and np.all(high == 0.45 / 0.55)


def test_a_gsh_oedometer_to_1_mpa_on_the_seed_elastic_set_says_it_left_the_sand_s_range(cli, tmp_path):
    code, out, err = cli("oedometer", "--model", "gsh", "--material", "karlsruhe", "--sigma-max", "1000", "--csv",
                         tmp_path / "o.csv", "--json", tmp_path / "o.json")
    assert code == 0, err
    meta = json.loads((tmp_path / "o.json").read_text())
    (w,) = [x for x in meta["warnings"] if "void ratio" in x]
    assert err.count("void ratio leaves the range") == 1 and w in err  # once, on stderr and in the JSON
    import pandas as pd

    df = pd.read_csv(tmp_path / "o.csv")
    ed, _ = e_d_and_e_i("karlsruhe", df.p.to_numpy())
    k = int(np.argmax(df.e.to_numpy() < ed))
    assert k > 0 and np.all(df.e.to_numpy()[:k] >= ed[:k])
    # the crossing is located on the run's solution, between the rows on either side of it, e = e_d(p) there
    at = meta["runs"][0]["void_ratio_range"]
    assert at["policy"] == "warning" and at["bound"] == "e_d(p)" and at["side"] == "below" and at["located"]
    leave = at["leaves"]
    assert df.eps_a[k - 1] < leave["eps_a"] < df.eps_a[k] and leave["e"] == pytest.approx(leave["bound"], abs=1e-12)
    ed_there, _ = e_d_and_e_i("karlsruhe", leave["p"])
    assert leave["bound"] == pytest.approx(ed_there[0], rel=1e-12)
    assert f"at eps_a = {leave['eps_a']:.4g}: e = e_d(p) = {leave['e']:.4f} at p = {leave['p']:.4g} kPa" in w
    assert f"furthest out at e = {df.e.iloc[-1]:.4f}" in w and df.e.iloc[-1] < 0.3  # 0.70 -> 0.28 at 1 MPa
    assert "[e < e_d(p) from ε_a" in out  # the summary line says so too


def test_the_vw_fitted_set_stays_inside_the_range_to_1_mpa_and_says_nothing():
    df = gshlab.oedometer(model="gsh", material="karlsruhe-gshfit", sigma_max=1000.0)
    ed, ei = e_d_and_e_i("karlsruhe", df.p.to_numpy())
    assert np.all((ed < df.e) & (df.e < ei)) and not void_warnings(df)


def test_ham_river_the_default_gsh_material_warns_against_its_stated_stand_in_range():
    df = gshlab.oedometer(model="gsh", sigma_max=1000.0)
    assert set(df.material) == {"ham-river"} and df.e.iloc[-1] < 0.25  # the 0.66 -> 0.20
    (w,) = void_warnings(df)
    assert f"e_min = {0.36 / 0.64:.4f}" in w and "[unverified]" in MATERIALS["ham-river"].void_ratio_range.source


def test_vw_stops_at_e_d_itself_and_is_not_warned_twice():
    df = gshlab.cyclic(model="vw", material="karlsruhe", e0=0.505, drained=True, amplitude=2e-3, cycles=30)
    assert df.attrs["gshlab"]["stopped"]["reason"] == "e_below_ed"
    ed, _ = e_d_and_e_i("karlsruhe", df.p.iloc[-1])
    assert df.e.iloc[-1] == pytest.approx(ed[0], abs=1e-9) and not void_warnings(df)


def test_any_model_is_held_to_the_range_kolymbas_above_e_i_and_a_start_outside_it():
    df = gshlab.triaxial(model="kolymbas", material="karlsruhe", axial_strain=0.4, points=20)
    (w,) = void_warnings(df)
    _, ei = e_d_and_e_i("karlsruhe", df.p.to_numpy())
    assert re.search(r"kolymbas: .* at eps_a = [0-9.]+: e = e_i\(p\) = [0-9.]+", w) and df.e.iloc[-1] > ei[-1]
    df = gshlab.triaxial(model="gsh", material="karlsruhe", e0=0.45, axial_strain=1e-3, points=2)
    (w,) = void_warnings(df)
    assert "at the start: e = 0.4500 < e_d(p)" in w


def test_a_material_without_a_range_is_not_checked():
    assert MATERIALS["wu-05"].void_ratio_range is None
    df = gshlab.triaxial(model="kolymbas", material="wu-05", axial_strain=0.4, points=5)
    assert df.e.iloc[-1] > 0.99 and not void_warnings(df)  # as loose as kolymbas on karlsruhe, where it warns


def test_the_range_is_listed_with_every_value_unit_and_source():
    data = {m["name"]: m for m in json.loads(materials_table(as_json=True))}
    block = data["karlsruhe"]["void_ratio_range"]
    assert block["source"].startswith("[pub] e_d(p) and e_i(p)")
    assert {k: v["value"] for k, v in block["params"].items()} == {"e_min": 0.53, "e_max": 1.0, "hs": 5800.0,
                                                                   "n": 0.28}
    assert block["params"]["hs"]["unit"] == "MPa" and "void_ratio_range" not in data["wu-02"]


# ---------------------------------------------------------------------------------------------- reproduction table
@pytest.fixture(scope="module")
def karlsruhe_table():
    from gshlab.studies.gsh_fit import reproduction

    return {r["set"]: r for r in reproduction("karlsruhe-gshfit")["rows"]}  # either name gives the sand's table


def test_the_reproduction_table_has_both_families_vw_and_kuwano_jardine(karlsruhe_table):
    assert list(karlsruhe_table) == ["vw", "vw+igs", "GSH seed-elastic", "GSH vw-fitted", "Kuwano & Jardine"]
    assert karlsruhe_table["GSH seed-elastic"]["material"] == "karlsruhe"
    assert karlsruhe_table["GSH vw-fitted"]["material"] == "karlsruhe-gshfit"


@pytest.mark.parametrize("label", ["vw", "vw+igs", "GSH seed-elastic", "GSH vw-fitted"])
def test_the_reproduction_table_is_what_independent_runs_give(karlsruhe_table, label):
    row = karlsruhe_table[label]
    kw = dict(model=row["model"], material=row["material"])
    m = gshlab.moduli(sigma_v=100.0, sigma_h=100.0, **kw)
    assert row["G0_MPa"] == pytest.approx(m.G_hh.iloc[0] / 1000, rel=1e-9)  # isotropic: G_vh = G_hh
    assert row["E_v_MPa"] == pytest.approx(m.E_h.iloc[0] / 1000, rel=1e-9)
    oed = gshlab.oedometer(sigma0=(100.0, 50.0), sigma_max=400.0, points=3, **kw)  # loading that ends at 400 kPa
    assert row["K0"] == pytest.approx(oed.K0.iloc[-1], rel=1e-4)
    oed = gshlab.oedometer(sigma0=(100.0, 50.0), sigma_max=1000.0, **kw)
    assert row["e_1MPa"] == pytest.approx(oed.e.iloc[-1], rel=1e-4)
    tx = gshlab.triaxial(drained=True, p0=100.0, axial_strain=0.2, points=100, **kw)
    table = gshlab.compare_metrics(tx, "triaxial")
    value = dict(zip(table.metric, table.value))
    assert row["phi_peak_deg"] == pytest.approx(value["phi_peak_deg"], rel=1e-9)
    phi_end = np.degrees(np.arcsin(3 * value["eta_end"] / (6 + value["eta_end"])))
    assert row["phi_end_deg"] == pytest.approx(phi_end, rel=1e-9)
    assert row["eps_v_end"] == pytest.approx(tx.eps_v.iloc[-1], rel=1e-9)
    stop = tx.attrs["gshlab"].get("stopped")
    assert row["stopped"] == (stop and stop["reason"])
    assert (row["eps_a_end"] == pytest.approx(0.2, rel=1e-12)) == (stop is None)
    if row["model"] == "gsh":  # the fit's own measure: calibrate's rms at the set's values
        fit = "lam,lam1" if label == "GSH seed-elastic" else "alpha,lam,lam1"  # alpha = 0 is on its bound
        vw = gshlab.triaxial(model="vw", material="karlsruhe", points=80)
        cal = gshlab.calibrate(vw, model="gsh", fit=fit, material=row["material"], max_evals=1)
        assert row["rms"] == pytest.approx(cal.report["quality"]["rms_scaled_initial"], rel=1e-9)
    else:
        assert row["rms"] is None


def test_the_reproduction_table_s_kuwano_jardine_row_is_the_moduli_command_s(karlsruhe_table):
    m = gshlab.moduli(model="gsh", material="karlsruhe", sigma_v=100.0, sigma_h=100.0)
    row = karlsruhe_table["Kuwano & Jardine"]
    assert row["G0_MPa"] == pytest.approx(m.KJ_G_vh.iloc[0] / 1000) and row["E_v_MPa"] == pytest.approx(
        m.KJ_E_v.iloc[0] / 1000)


def test_what_the_families_reproduce(karlsruhe_table):
    """The choice of docs/materials.md in numbers: the seed-elastic set keeps the seed's (Kuwano–Jardine-level)
    moduli and leaves the sand's range under oedometric loading; the fitted set follows vw's curve, stays in range,
    and has a few percent of the moduli."""
    seed, fit, vw, kj = (karlsruhe_table[k] for k in ("GSH seed-elastic", "GSH vw-fitted", "vw", "Kuwano & Jardine"))
    assert 0.8 < seed["G0_MPa"] / kj["G0_MPa"] < 1.5 and fit["G0_MPa"] / kj["G0_MPa"] < 0.05
    assert seed["e_1MPa"] < seed["e_low_1MPa"] < fit["e_1MPa"]
    assert fit["rms"] < 0.15 < 1.0 < seed["rms"] and abs(fit["eps_v_end"] - vw["eps_v_end"]) < 0.005


def test_gshlab_materials_name_shows_the_table_and_json_carries_it(cli):
    code, out, err = cli("materials", "karlsruhe")
    assert code == 0, err
    assert "What the GSH sets of karlsruhe reproduce" in out and "GSH vw-fitted     karlsruhe-gshfit" in out
    assert "void ratio" not in err  # the table's own runs do not warn
    code, out, _ = cli("materials", "ham-river", "--json")
    rows = json.loads(out)[0]["reproduction"]["rows"]
    assert [r["set"] for r in rows] == ["GSH seed-elastic", "Kuwano & Jardine"]
    code, out, _ = cli("materials", "karlsruhe", "--model", "vw")
    assert "reproduce" not in out
    code, out, _ = cli("materials", "--json")  # the listing of every material runs nothing
    assert all("reproduction" not in m for m in json.loads(out))


# ---------------------------------------------------------------------------------------------- the docs' numbers
DOCS = __import__("pathlib").Path(__file__).resolve().parents[1] / "docs"
NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def same_up_to_the_last_digit(doc: str, fresh: str) -> bool:
    """The texts agree, numbers to one unit in the last digit the doc prints (a rerun may flip it)."""
    if NUMBER.sub("#", doc) != NUMBER.sub("#", fresh):
        return False
    for a, b in zip(NUMBER.findall(doc), NUMBER.findall(fresh)):
        mantissa = a.lower().split("e")[0]
        unit = 10.0 ** -(len(mantissa.split(".")[1]) if "." in mantissa else 0)
        if "e" in a.lower():
            unit *= 10.0 ** int(a.lower().split("e")[1])
        if abs(float(a) - float(b)) > 1.01 * unit:
            return False
    return True


@pytest.fixture(scope="module")
def tables():
    from gshlab.studies.gsh_fit import reproduction

    return {name: reproduction(name) for name in [*SANDS, "ham-river", "ballotini"]}


def test_the_materials_page_holds_the_tables_gshlab_computes(tables):
    from gshlab.studies.gsh_fit import reproduction_table

    paragraphs = (DOCS / "materials.md").read_text().split("\n\n")
    for name, table in tables.items():
        k = paragraphs.index(f"**{name}** (e0 = {table['e0']:g})")
        assert same_up_to_the_last_digit(paragraphs[k + 1], reproduction_table(table, markdown=True)), name


def _span(values, fmt="{:.2f}"):
    return f"{fmt.format(min(values))}–{fmt.format(max(values))}"


def test_the_materials_page_s_prose_numbers_are_the_tables(tables):
    doc = " ".join((DOCS / "materials.md").read_text().split())
    rows = [r for t in tables.values() for r in t["rows"]]
    sand_rows = [r for n in SANDS for r in tables[n]["rows"]]
    seed = [r for r in rows if r["set"] == "GSH seed-elastic"]
    seed_sands = [r for r in sand_rows if r["set"] == "GSH seed-elastic"]
    fit = [r for r in rows if r["set"] == "GSH vw-fitted"]
    vw = [r for r in sand_rows if r["set"] == "vw"]
    igs = [r for r in sand_rows if r["set"] == "vw+igs"]
    kj = {t["sand"]: t["rows"][-1] for t in tables.values()}
    ratio = [r["G0_MPa"] / kj[r["material"]]["G0_MPa"] for r in seed if r["material"] != "ballotini"]
    assert all(r["stopped"] is None for r in seed)  # every seed-elastic set shears on to 20 % (issue 24 item 6)
    stops = [r for r in seed if r["undrained_stop"] and r["dss_stop"]]
    assert stops == seed and all(r["undrained_stop"][0] == r["dss_stop"][0] == "stability" for r in seed)
    expected = [
        f"G0 = {_span([r['G0_MPa'] for r in seed], '{:.0f}')} MPa", f"{_span(ratio, '{:.1f}')} times",
        f"have {_span([r['G0_MPa'] for r in fit], '{:.1f}')} MPa",
        f"hypoplastic L ({_span([r['G0_MPa'] for r in vw], '{:.1f}')} MPa)",
        f"vw+igs ({_span([r['G0_MPa'] for r in igs], '{:.0f}')} MPa)",
        f"seed-elastic sets give {_span([r['K0'] for r in seed_sands])} at 400 kPa",
        f"close to vw's {_span([r['K0'] for r in vw])}", f"vw-fitted sets {_span([r['K0'] for r in fit])} at 400",
        f"φ_peak is {_span([r['phi_peak_deg'] for r in seed_sands], '{:.1f}')}° seed-elastic and "
        f"{_span([r['phi_peak_deg'] for r in fit], '{:.1f}')}° vw-fitted, against vw's "
        f"{_span([r['phi_peak_deg'] for r in vw], '{:.1f}')}°",
        f"ratio climbs to {_span([r['phi_end_deg'] for r in seed_sands], '{:.1f}')}° there",
        f"undrained triaxial at ε_a = {_span([100 * r['undrained_stop'][1] for r in seed], '{:.3f}')} %",
        f"simple shear at γ = {_span([100 * r['dss_stop'][1] for r in seed])} %",
        f"stop in simple shear at γ = {_span([100 * r['dss_stop'][1] for r in fit], '{:.1f}')} %",
        f"compact by {_span([100 * r['eps_v_end'] for r in seed], '{:.1f}')} % by 20 %",
        f"vw dilates by {_span([-100 * r['eps_v_end'] for r in vw], '{:.1f}')} %",
        f"dilation ({_span([-100 * r['eps_v_end'] for r in fit], '{:.2f}')} %)",
        f"e = {_span([r['e_1MPa'] for r in seed])} at 1 MPa", f"inside the range ({_span([r['e_1MPa'] for r in fit])})",
        f"rms {_span([r['rms'] for r in fit])} for the vw-fitted",
        f"{_span([r['rms'] for r in seed if r['rms'] is not None], '{:.1f}')} for the seed-elastic sets",
    ]
    assert all(r["undrained_stop"] is None for r in fit)
    for phrase in expected:
        assert phrase in doc, phrase
    assert all(r["e_1MPa"] < r["e_low_1MPa"] for r in seed) and all(r["e_1MPa"] > r["e_low_1MPa"] for r in fit)


def test_the_parameter_tables_of_the_docs_are_the_stored_sets():
    from gshlab.models.gsh_steady import oedometric_K0

    mat_doc = (DOCS / "materials.md").read_text()
    phys = (DOCS / "physics.md").read_text()
    for name in [*SANDS, *(s + "-gshfit" for s in SANDS)]:
        g = MATERIALS[name].params["gsh"]
        share = 100 * (1 - g["alpha"]) ** (5 / 3)
        row = (f"| {name} | {g['alpha']:g} | {g['lam']:g} | {g['lam1']:g} | {(1 - g['alpha']) ** 2.5 * g['A0']:.3g} | "
               f"{share:.2g} % | {oedometric_K0(g['xi'], g['lam1'] / g['lam']):.3f} |")
        assert row.replace("5.1e+03", "5100").replace("1e+02 %", "100 %") in mat_doc, row
        assert (f"| {name} | {g['A0']:g} | 5/3 | {g['alpha']:g} | {g['lam']:g} | {g['lam1']:g} | {g['c']:g} | "
                f"{g['epsilon']:g} | 2e-5 | {g['gamma']:g} | {MATERIALS[name].e0:.2f} |") in phys, name
    for name, (_, rms) in FITTED_TO_VW.items():
        assert f"{name} {rms:g}" in " ".join(phys.split()), name


def test_the_materials_page_s_example_warning_is_what_the_run_prints():
    df = gshlab.oedometer(model="gsh", material="karlsruhe", sigma_max=1000.0)
    (w,) = void_warnings(df)
    doc = (DOCS / "materials.md").read_text()
    line = next(x for x in doc.splitlines() if x.startswith("gshlab: warning: gsh: the void ratio"))
    assert same_up_to_the_last_digit(line, "gshlab: warning: " + w)


def test_the_numbers_physics_g6_and_dss_md_quote_for_the_two_karlsruhe_sets():
    # physics.md §G6: undrained triaxial; the seed-elastic set liquefies, the vw-fitted one does not by 20 %
    seed = gshlab.triaxial(model="gsh", material="karlsruhe", drained=False, points=200)
    assert seed.attrs["gshlab"]["stopped"]["reason"] == "stability"
    assert (f"{seed.eps_a.iloc[-1]:.1e}", f"{seed.q.iloc[-1]:.1f}", f"{seed.p.iloc[-1]:.1f}") == ("6.3e-04", "85.7",
                                                                                                  "63.9")
    for effects, p_end in (("elasticity,relaxation,tg_stationary,density", 157), ("auto", 253)):
        fit = gshlab.triaxial(model="gsh", material="karlsruhe-gshfit", drained=False, points=200, effects=effects)
        assert "stopped" not in fit.attrs["gshlab"] and round(fit.p.iloc[-1]) == p_end
    # dss.md: monotonic DSS to γ = 0.2
    def stop(material, drained, **kw):
        df = gshlab.dss(model="gsh", material=material, drained=drained, gamma_max=0.2, points=400, **kw)
        return df.attrs["gshlab"].get("stopped", {}).get("reason"), df.gamma.iloc[-1], df
    for material, drained, gamma in (("karlsruhe", True, "0.13"), ("ham-river", True, "0.15"),
                                     ("karlsruhe", False, "0.08"), ("ham-river", False, "0.08")):
        reason, g, _ = stop(material, drained)
        assert reason == "stability" and f"{100 * g:.2f}" == gamma, (material, drained)
    reason, g, _ = stop("karlsruhe-gshfit", True)
    assert reason == "stability" and f"{100 * g:.1f}" == "5.5"
    reason, g, df = stop("karlsruhe-gshfit", True, k0=0.5)
    assert f"{100 * g:.1f}" == "5.7" and round(np.degrees(np.arctan(df.tau.iloc[-1] / df.sig_v.iloc[-1]))) == 37
    assert stop("karlsruhe-gshfit", False)[0] is None
