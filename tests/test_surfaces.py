"""GSH's two limit surfaces beside hypoplasticity's bound surface (issue #24 item 1): `gshlab yield`,
`gshlab.yield_surface`, the compare metrics. The GSH numbers are checked against PHYSICS §G3/§G5 written out here:
the stress → elastic-strain inversion of §G3 and b = H⁻¹Λ = −(c/(1−α))(λu⁰ + λ1 (tr u) I) of §G5 with
⟨X,Y⟩_ε = X⁰:Y⁰ + ε trX trY — without calling gshlab's GSH code."""
from __future__ import annotations

import json
import math
from io import StringIO

import numpy as np
import pandas as pd
import pytest

import gshlab
from gshlab.materials import get_material

#: the effects of PHYSICS §G5's closed form (A, B constant, no convective terms)
SEED_EFFECTS = "elasticity,relaxation,tg_stationary"
E = 0.7


def gsh_constants(material: str, e: float = E) -> dict:
    """A, B (kPa) of the §G4 void-ratio law and the transport coefficients, read off the material table."""
    par = dict(get_material(material).params["gsh"])
    A = 1000.0 * par["A0"] * (2.17 - e) ** 2 / (1.3736 * (1.0 + e))
    return dict(par, A=A, B=par["xi"] * A)


def b_norm(k: dict, p: float, ratio: float) -> float:
    """|b|_ε at the stress with mean p and σ_s/p = ratio (any Lode angle: GSH is isotropic), from §G3's inversion
    of π = σ/(1−α) and §G5's b: b⁰ = −(c/(1−α)) λ u⁰, tr b = −(c/(1−α)) 3 λ1 tr u, tr u = −Δ."""
    a = 1.0 - k["alpha"]
    P = p / a
    xs = 0.5 * (1.0 + math.sqrt(1.0 - (k["B"] / (2.0 * k["A"])) * ratio ** 2))
    mu = k["A"] * (xs * P / k["B"]) ** (1.0 / 3.0)
    delta = mu ** 2 / k["A"] ** 2
    u_s = ratio * P / (2.0 * mu)  # |u⁰| = |dev π|/(2μ)
    return (k["c"] / a) * math.sqrt((k["lam"] * u_s) ** 2 + k["epsilon"] * (3.0 * k["lam1"] * delta) ** 2)


def flow_ratio(k: dict, p: float) -> float:
    """σ_s/p on the flow surface |b|_ε = 1, by bisection inside the stability cone √(2/ξ)."""
    lo, hi = 0.0, math.sqrt(2.0 / k["xi"]) * (1.0 - 1e-12)
    assert b_norm(k, p, lo) < 1.0 < b_norm(k, p, hi)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if b_norm(k, p, mid) < 1.0 else (lo, mid)
    return 0.5 * (lo + hi)


def mc_compression(ratio: float) -> float:
    """Mohr–Coulomb angle of the triaxial-compression state with σ_s/p = ratio: σ1 = p(1 + √(2/3) r),
    σ3 = p(1 − r/√6)."""
    s1, s3 = 1.0 + math.sqrt(2.0 / 3.0) * ratio, 1.0 - ratio / math.sqrt(6.0)
    return math.degrees(math.asin((s1 - s3) / (s1 + s3)))


def saturation_pressure(k: dict) -> float:
    """The p above which even the isotropic state lies beyond the flow surface: (c/(1−α)) 3√ε λ1 Δ = 1 and
    P = B Δ^(3/2) (§G1 at u⁰ = 0), p = (1−α) P."""
    delta = (1.0 - k["alpha"]) / (3.0 * k["c"] * math.sqrt(k["epsilon"]) * k["lam1"])
    return (1.0 - k["alpha"]) * k["B"] * delta ** 1.5


def rows(df, model, surface, p=None, lode=None):
    g = df[(df.model == model) & (df.surface == surface)]
    if p is not None:
        g = g[np.isclose(g.p, p)]
    if lode is not None:
        g = g[g.lode_deg == lode]
    return g


# ---------------------------------------------------------------------------------------------- acceptance
def test_flow_surface_angle_against_phys_g5_and_the_stability_row(cli):
    """karlsruhe's seed-elastic set, e = 0.7, effects elasticity,relaxation,tg_stationary: the flow surface's
    compression angle at 200 and 400 kPa is |b|_ε = 1 to 0.2° (to 1e-6° in fact: the same closed form), the
    stability row is the cone's 33.25°, vw has bound rows."""
    k = gsh_constants("karlsruhe")
    code, out, err = cli("yield", "--model", "gsh,vw", "--material", "karlsruhe", "--e0", E, "--p0", "200,400",
                         "--effects", SEED_EFFECTS, "--lode-angles", "7", "--csv", "-")
    assert code == 0, err
    df = pd.read_csv(StringIO(out))
    assert list(df.columns[:9]) == ["model", "surface", "lode_deg", "p", "q", "ratio_s", "phi_mc_deg",
                                    "flow_angle_deg", "dilatancy"]
    assert np.isfinite(df.select_dtypes("number").to_numpy()).all()
    for p in (200.0, 400.0):
        want = mc_compression(flow_ratio(k, p))
        got = rows(df, "gsh", "flow", p, 0.0)
        assert len(got) == 1
        assert got.phi_mc_deg.iloc[0] == pytest.approx(want, abs=0.2)
        assert got.phi_mc_deg.iloc[0] == pytest.approx(want, abs=1e-6)
        assert got.ratio_s.iloc[0] == pytest.approx(flow_ratio(k, p), rel=1e-8)  # the CSV's 10 digits
        stab = rows(df, "gsh", "stability", p, 0.0)
        assert stab.phi_mc_deg.iloc[0] == pytest.approx(33.25, abs=0.005)
        assert stab.phi_mc_deg.iloc[0] == pytest.approx(mc_compression(math.sqrt(2.0 / k["xi"])), abs=1e-7)
        assert len(rows(df, "vw", "bound", p)) == 7
    # the measurement, the other way round: the flow surface lies well inside the cone and shrinks with p
    phi = [rows(df, "gsh", "flow", p, 0.0).phi_mc_deg.iloc[0] for p in (200.0, 400.0)]
    assert 20.0 < phi[0] < 33.0 and 5.0 < phi[1] < phi[0]


def test_flow_direction_and_dilatancy_on_the_flow_surface_against_phys_g5():
    """On the flow surface the D that keeps σ̇ = 0 makes u̇ = 0: (1−α)D_g = T_g(λu⁰ + λ1 tr u I), so the engine's
    (compression-positive) D ∝ λ dev π/(2μ) + λ1 Δ I — coaxial with the stress deviator and compactive; its angle to
    the normal ∇_σ|b|_ε (differences of the closed form above, in (P, σ_s)) is the flow angle."""
    k = gsh_constants("karlsruhe")
    y = gshlab.yield_surface(model="gsh", material="karlsruhe", p=300.0, e0=E, effects=SEED_EFFECTS, lode_angles=3)
    r = flow_ratio(k, 300.0)
    a = 1.0 - k["alpha"]
    P = 300.0 / a
    xs = 0.5 * (1.0 + math.sqrt(1.0 - (k["B"] / (2.0 * k["A"])) * r ** 2))
    mu = k["A"] * (xs * P / k["B"]) ** (1.0 / 3.0)
    delta = mu ** 2 / k["A"] ** 2
    # in the (volumetric, deviatoric) plane of unit vectors I/√3 and n = dev σ/|dev σ| (Mandel, orthonormal)
    D = np.array([k["lam1"] * delta * math.sqrt(3.0), k["lam"] * r * P / (2.0 * mu)])
    h = 1e-6

    def b_of(p_, s_):  # |b|_ε at mean stress p_ and σ_s = s_
        return b_norm(k, p_, s_ / p_)

    s = r * 300.0
    dP = (b_of(300.0 + h, s) - b_of(300.0 - h, s)) / (2 * h)
    dS = (b_of(300.0, s + h) - b_of(300.0, s - h)) / (2 * h)
    normal = np.array([dP / math.sqrt(3.0), dS])  # ∇ = ∂/∂p · I/3 + ∂/∂σ_s · n, in the same unit vectors
    angle = math.degrees(math.acos(D @ normal / (np.linalg.norm(D) * np.linalg.norm(normal))))
    dilatancy = -(D[0] * math.sqrt(3.0)) / (math.sqrt(2.0 / 3.0) * D[1])
    flow = rows(y, "gsh", "flow")
    assert len(flow) == 3
    assert flow.flow_angle_deg.to_numpy() == pytest.approx(angle, abs=1e-3)
    assert flow.dilatancy.to_numpy() == pytest.approx(dilatancy, rel=1e-5)
    assert dilatancy < 0.0 and angle > 20.0  # compactive and non-associated
    assert rows(y, "gsh", "stability").flow_angle_deg.abs().max() < 1e-4  # the cone's elastic flow: associated


def test_saturation_pressure_from_both_sides_and_the_notes_say_why():
    """Just below the p where (c/(1−α)) 3√ε λ1 Δ = 1 the flow surface has rows (near the isotropic axis), just
    above it none, and the JSON says so for that model, surface and p; at 100 kPa the cone comes first."""
    k = gsh_constants("ham-river", 0.66)
    p_sat = saturation_pressure(k)
    assert 500.0 < p_sat < 750.0  # the "above ~620 kPa"
    y = gshlab.yield_surface(model="gsh", material="ham-river", p=[100.0, 0.99 * p_sat, 1.01 * p_sat], e0=0.66,
                             effects=SEED_EFFECTS, lode_angles=5)
    notes = {(r["surface"], round(r["p"], 6)): r for r in y.attrs["gshlab"]["surfaces"]}
    below, above = notes[("flow", round(0.99 * p_sat, 6))], notes[("flow", round(1.01 * p_sat, 6))]
    assert below["rows"] == 5 and below["first_at_lode_deg"] == [0.0, 15.0, 30.0, 45.0, 60.0]
    assert rows(y, "gsh", "flow", 0.99 * p_sat).ratio_s.max() < 0.2  # close to the isotropic axis
    assert above["rows"] == 0 and "isotropic state already lies beyond" in above["note"]
    assert len(rows(y, "gsh", "flow", 1.01 * p_sat)) == 0
    assert len(rows(y, "gsh", "stability", 1.01 * p_sat)) == 5
    assert "beyond" in notes[("stability", round(1.01 * p_sat, 6))]["note"]
    at100 = notes[("flow", 100.0)]
    assert at100["rows"] == 0 and "cone comes first" in at100["note"]
    assert notes[("stability", 100.0)]["first_at_lode_deg"] == [0.0, 15.0, 30.0, 45.0, 60.0]
    table = y.attrs["gshlab"]["phi_against_p"]
    assert {(r["surface"], r["first_tc"]) for r in table} == {("stability", True), ("stability", False),
                                                                ("flow", True)}


def test_hypoplastic_bound_surface_hardly_depends_on_p_gsh_flow_surface_does():
    """Kolymbas's bound surface is the same at every p (degree-1 homogeneity in σ); vw's moves only through f_d at
    fixed e (under 2° over 50–800 kPa); GSH's flow surface shrinks strictly."""
    ps = [50.0, 200.0, 400.0, 800.0]
    y = gshlab.yield_surface(model="gsh,vw,kolymbas", material="karlsruhe", p=ps, e0=E, lode_angles=3)
    kol = [rows(y, "kolymbas", "bound", p, 0.0).phi_mc_deg.iloc[0] for p in ps]
    vw = [rows(y, "vw", "bound", p, 0.0).phi_mc_deg.iloc[0] for p in ps]
    assert np.ptp(kol) < 1e-9 and 0.0 < np.ptp(vw) < 2.0
    flow = rows(y, "gsh", "flow", lode=0.0).sort_values("p")
    assert list(flow.p) == [200.0, 400.0] and np.all(np.diff(flow.phi_mc_deg) < -5.0)
    table = pd.DataFrame(y.attrs["gshlab"]["phi_against_p"])
    assert set(table.surface) == {"stability", "flow", "bound"}
    assert not table.isna().any().any()


def test_yield_with_several_p_json_figure_and_table(cli, tmp_path):
    code, out, err = cli("yield", "--material", "karlsruhe", "--p0", "100,300", "--lode-angles", "4", "--csv",
                         tmp_path / "y.csv", "--json", tmp_path / "y.json", "--table", tmp_path / "t.csv", "--plot",
                         tmp_path / "y.png")
    assert code == 0, err
    meta = json.loads((tmp_path / "y.json").read_text())
    got = {(r["model"], r["surface"], r["p"]): r["rows"] for r in meta["surfaces"]}
    assert got == {("gsh", "stability", 100.0): 4, ("gsh", "flow", 100.0): 0, ("gsh", "stability", 300.0): 4,
                   ("gsh", "flow", 300.0): 4, ("vw", "bound", 100.0): 4, ("vw", "bound", 300.0): 4,
                   ("kolymbas", "bound", 100.0): 4, ("kolymbas", "bound", 300.0): 4}
    assert set(meta["surface_definitions"]) == {"stability", "flow", "bound"}
    t = pd.read_csv(tmp_path / "t.csv")
    assert len(t) == 7 and not t.isna().any().any()
    assert (tmp_path / "y.png").stat().st_size > 10_000
    assert "gsh flow at p = 100 kPa: the stability cone comes first" in out


@pytest.mark.parametrize("args", [("--p0", "0"), ("--p0", "-5"), ("--p0", "abc"), ("--p0", "100,,x"),
                                  ("--p0", "1e9"), ("--p0", "nan"), ("--p0", "inf"), ("--p0", "100,200,100"),
                                  ("--p0", ",".join(str(10 + k) for k in range(51))), ("--lode-angles", "1"),
                                  ("--model", "elastic"), ("--e0", "0")])
def test_bad_yield_options_are_one_error_line(cli, args):
    code, out, err = cli("yield", *args)
    assert code == 2 and err.startswith("Error:") and len(err.strip().splitlines()) == 1, err


# ---------------------------------------------------------------------------------------------- compare
def test_compare_metrics_carry_both_gsh_surfaces(cli, tmp_path):
    """phi_limit_* is the first surface the stress reaches (GSH: the cone at 100 kPa, its flow surface at 300 kPa);
    phi_stability_* the cone; phi_flow_* the σ̇ = 0 surface (GSH's flow, vw's bound) with the reason where it has
    none — the same numbers as `gshlab yield` at the start's p, e0 with the run's effects."""
    for p0 in (100.0, 300.0):
        code, out, err = cli("compare", "triaxial", "--model", "gsh,vw", "--material", "karlsruhe", "--p0", p0,
                             "--axial-strain", "0.002", "--metrics", tmp_path / "m.csv", "--json", tmp_path / "m.json")
        assert code == 0, err
        m = pd.read_csv(tmp_path / "m.csv")
        val = {(r.metric, r.model): r.value for r in m.itertuples()}  # 10 significant digits
        y = gshlab.yield_surface(model="gsh,vw", material="karlsruhe", p=p0, lode_angles=2)
        stab, bound = rows(y, "gsh", "stability", p0, 0.0), rows(y, "vw", "bound", p0, 0.0)
        assert val[("phi_stability_tc_deg", "gsh")] == pytest.approx(stab.phi_mc_deg.iloc[0], abs=1e-7)
        assert val[("phi_flow_tc_deg", "vw")] == pytest.approx(bound.phi_mc_deg.iloc[0], abs=1e-7)
        assert val[("phi_limit_tc_deg", "vw")] == val[("phi_flow_tc_deg", "vw")]
        assert ("phi_stability_tc_deg", "vw") not in val
        left_out = json.loads((tmp_path / "m.json").read_text()).get("metrics_left_out", {})
        if p0 == 100.0:
            assert val[("phi_limit_tc_deg", "gsh")] == val[("phi_stability_tc_deg", "gsh")]
            assert val[("flow_angle_tc_deg", "gsh")] < 1e-4
            assert ("phi_flow_tc_deg", "gsh") not in val
            assert "cone comes first" in left_out["gsh"]["phi_flow_tc_deg"]
        else:
            flow = rows(y, "gsh", "flow", p0, 0.0)
            assert val[("phi_flow_tc_deg", "gsh")] == pytest.approx(flow.phi_mc_deg.iloc[0], abs=1e-7)
            assert val[("phi_limit_tc_deg", "gsh")] == val[("phi_flow_tc_deg", "gsh")]
            assert val[("flow_angle_flow_tc_deg", "gsh")] == pytest.approx(flow.flow_angle_deg.iloc[0], abs=1e-7)
            assert val[("dilatancy_flow_tc", "gsh")] < 0.0 < val[("dilatancy_flow_tc", "vw")]
            assert val[("phi_flow_tc_deg", "gsh")] < val[("phi_stability_tc_deg", "gsh")] - 5.0


def test_the_q_p_limit_lines_follow_the_first_surface_with_p():
    """The dashed limit of the q–p panel is, at every p, the first surface of `gshlab yield` there: GSH's cone at low
    p, its flow surface above ~150 kPa (so the line bends down), vw's bound surface (nearly straight)."""
    from gshlab.tests_lab.common import build_model
    from gshlab.tests_lab.probes import limit_curve

    gsh, vw = build_model("gsh", "karlsruhe", effects=SEED_EFFECTS.split(",")), build_model("vw", "karlsruhe")
    k = gsh_constants("karlsruhe")
    c = limit_curve(gsh, 100.0, 400.0, E, points=8)
    eta = c["q_tc"][1:] / c["p"][1:]
    cone = math.sqrt(1.5) * math.sqrt(2.0 / k["xi"])
    assert eta[0] == pytest.approx(cone, rel=1e-9) and c["ratios"][0] == pytest.approx(cone, rel=1e-9)
    for p, r in zip(c["p"][1:], eta):
        want = cone if p <= 100.0 else math.sqrt(1.5) * flow_ratio(k, p)
        assert r == pytest.approx(want, rel=1e-7)
    assert np.all(np.diff(eta[2:]) < 0.0)  # it bends where the flow surface comes inside the cone
    v = limit_curve(vw, 100.0, 400.0, E, points=8)
    assert np.ptp(v["q_tc"][1:] / v["p"][1:]) < 0.05 and np.all(np.isfinite(v["q_te"]))
    far = limit_curve(gsh, 100.0, 800.0, E, points=8)
    beyond = far["p"] > saturation_pressure(k)  # 577 kPa: no limit line beyond it, one everywhere below
    assert beyond.any() and np.isnan(far["q_tc"][beyond]).all() and np.isfinite(far["q_tc"][~beyond]).all()


def test_kolymbas_isotropic_state_outside_its_bound_surface_from_both_sides():
    """At T = −pI the four-constant equation gives L:I = −p(3C1 + C2) I and N = −(C3 p/3) I, so
    |L⁻¹N| = √3|C3|/(3|3C1 + C2|), whatever p: 1941.6 is the |C3| where the isotropic state reaches the bound
    surface for wu-dense-karlsruhe's C1, C2. Just inside it the surface has rows, just outside none and a note."""
    par = get_material("karlsruhe").params["kolymbas"]
    c3 = 3.0 * abs(3.0 * par["C1"] + par["C2"]) / math.sqrt(3.0)
    r = gshlab.rates(model="gsh,kolymbas", material="karlsruhe", p0=[60.0, 300.0], samples=2)
    assert r.norm_Linv_N.to_numpy() == pytest.approx(abs(par["C3"]) / c3, rel=1e-9)
    for factor, has_rows in ((0.98, True), (1.02, False)):
        y = gshlab.yield_surface(model="gsh,kolymbas", material="karlsruhe", p=100.0, lode_angles=3,
                                 params={"kolymbas": {"C3": -factor * c3}})
        rec = next(x for x in y.attrs["gshlab"]["surfaces"] if x["model"] == "kolymbas")
        assert (rec["rows"] > 0) == has_rows and (len(rows(y, "kolymbas", "bound")) > 0) == has_rows
        assert ("isotropic state at p = 100 kPa is outside the bound surface" in rec["note"]) != has_rows
