"""Direct simple shear: the kinematics and their sign (the Jaumann closed form), rate independence, the control of
each kind of test, the spin under stress control, friction mobilised against the triaxial peak, liquefaction under
cyclic stress, the scenes' effects, the per-model outcomes, the command line, compare and the CSR–N sweep."""
import json
import math
import re

import numpy as np
import pandas as pd
import pytest

import gshlab
from gshlab.engine.driver import simulate
from gshlab.engine.path import Path, Start
from gshlab.tests_lab import dss
from gshlab.tests_lab.common import build_model
from gshlab.tests_lab.metrics import GAMMA_DA_LIQUEFIED, RU_LIQUEFIED, triaxial_numbers

SPEC_BASE = ["model", "step", "eps_a", "eps_r", "eps_v", "eps_q", "sig_a", "sig_r", "p", "q", "eta", "e"]
TENSORS = [f"{x}_{ij}" for x in ("sig", "eps") for ij in ("11", "22", "33", "23", "13", "12")]
LOOSE = dict(model="vw+igs", material="karlsruhe", e0=0.85)  # e_c ≈ 0.79 at the start pressures: loose


# ---------------------------------------------------------------------------------------------- kinematics
@pytest.mark.parametrize("k0", [1.0, 0.5])
def test_hypoelastic_constant_volume_shear_to_gamma_1_is_the_jaumann_closed_form(k0):
    """Simple shear with W_12 = +γ̇/2 of a hypoelastic material at constant volume: σ_11 + σ_22, σ_33 and so p and G
    stay constant, and with d = σ_11 − σ_22 the Jaumann rate gives dd/dγ = 2τ, dτ/dγ = G − d/2, i.e.
    τ = (G − d0/2) sin γ, d = 2G + (d0 − 2G) cos γ — for an isotropic start τ = G sin γ, σ_11 − σ_0 = G(1 − cos γ).
    The opposite spin would give σ_11 − σ_0 = −G(1 − cos γ): the sign convention is tested here."""
    sv = 100.0
    df = gshlab.dss(model="hypoelastic", drained=False, sigma_v=sv, k0=k0, gamma_max=1.0, points=40, tol=1e-10)
    m = df.attrs["gshlab"]["params"]["hypoelastic"]
    p0 = sv * (1.0 + 2.0 * k0) / 3.0
    G = m["G0"] * (p0 / m["p_ref"]) ** m["n"]
    gamma, d0 = df.gamma.to_numpy(), sv * (1.0 - k0)
    assert gamma[-1] == pytest.approx(1.0, rel=1e-12)
    assert np.abs(df[["eps_11", "eps_22", "eps_33"]].to_numpy()).max() < 1e-15  # constant volume, no normal strain
    scale = G * 1e-9
    assert np.abs(df.tau - (G - 0.5 * d0) * np.sin(gamma)).max() < scale
    assert np.abs(df.sig_11 - df.sig_22 - (2.0 * G + (d0 - 2.0 * G) * np.cos(gamma))).max() < scale
    assert np.abs(df.sig_11 + df.sig_22 - sv * (1.0 + k0)).max() < scale
    assert np.abs(df.sig_33 - k0 * sv).max() < scale and np.abs(df.p - p0).max() < scale
    if k0 == 1.0:
        assert np.abs(df.sig_11 - sv - G * (1.0 - np.cos(gamma))).max() < scale
    # u_pore = σ_v0 − σ_v, here the Jaumann rate's rise of σ_11
    assert np.allclose(df.u_pore, sv - df.sig_v, rtol=0, atol=1e-9)


def test_columns_tensors_and_the_drained_and_undrained_constraints():
    sv, k0 = 150.0, 0.45
    for drained in (True, False):
        df = gshlab.dss(model="vw,kolymbas", drained=drained, sigma_v=sv, k0=k0, gamma_max=0.05, points=20)
        assert list(df.columns[:12]) == SPEC_BASE
        assert {"tau", "gamma", "sig_v", "sig_h", *TENSORS} <= set(df.columns)
        assert ("u_pore" in df) is (not drained) and "cycle" not in df
        assert np.isfinite(df.select_dtypes("number").to_numpy()).all()
        for _, g in df.groupby("model"):
            assert np.allclose(g.tau, g.sig_12) and np.allclose(g.gamma, 2.0 * g.eps_12)
            assert np.allclose(g.sig_v, g.sig_11) and np.allclose(g.sig_h, 0.5 * (g.sig_22 + g.sig_33))
            assert g.sig_v.iloc[0] == sv and g.sig_h.iloc[0] == pytest.approx(k0 * sv, rel=1e-14)
            assert np.abs(g[["eps_22", "eps_33", "eps_23", "eps_13"]].to_numpy()).max() < 1e-14
            assert np.abs(g[["sig_23", "sig_13"]].to_numpy()).max() < 1e-9
            assert g.gamma.iloc[-1] == pytest.approx(0.05, rel=1e-12)
            if drained:
                assert np.allclose(g.sig_v, sv, rtol=1e-10)
            else:
                assert np.abs(g.eps_11).max() < 1e-14
                assert np.allclose(g.u_pore, sv - g.sig_v, rtol=0, atol=1e-9)


@pytest.mark.parametrize("model,material", [("vw", "karlsruhe"), ("gsh", "karlsruhe-gshfit"), ("kolymbas", None)])
def test_rate_independence(model, material):
    """γ̇ and with it the spin scale with --rate: a rate-independent model gives the same curves at 1e-6 and 1e-2."""
    kw = dict(model=model, material=material, drained=False, gamma_max=0.03, points=30, tol=1e-8)
    slow, fast = gshlab.dss(rate=1e-6, **kw), gshlab.dss(rate=1e-2, **kw)
    assert len(slow) == len(fast) == 31
    scale = np.abs(slow[["sig_11", "sig_22", "sig_33", "sig_12"]].to_numpy()).max()
    assert np.abs(slow.time.iloc[-1] / fast.time.iloc[-1] - 1e4) < 1e-6
    for col in ("sig_11", "sig_22", "sig_33", "sig_12"):
        assert np.abs(slow[col] - fast[col]).max() < 1e-6 * scale, col


def test_stress_controlled_cycles_are_driven_at_the_exact_spin():
    """A stress-controlled branch is γ driven at ±γ̇ with a stop at each τ level, so its spin is exactly γ̇/2: the
    state where it reaches τ_a equals monotonic strain-controlled shear to the same γ (to the tolerance), while true
    stress control with the spin left at 0 would differ by 1e-3 of the stress and percents of γ."""
    from gshlab.engine.path import Control, Segment

    model = build_model("vw", material="karlsruhe", effects=["base", "density", "jaumann"])
    start = Start.axisymmetric(100.0, 50.0, 0.7)
    for drained, tau_a in ((True, 55.0), (False, 30.0)):
        branch = dss.stress_cycles_path(drained, tau_a, cycles=1, points_per_cycle=160, rate=1e-5)
        first = Path(branch.segments[:40])  # 0 → τ_a
        r = simulate(model, first, start, tol=1e-8)
        assert np.all(np.diff(r.stress[1:, 5]) > 0) and r.stress[-1, 5] / math.sqrt(2) == pytest.approx(tau_a)
        gamma = math.sqrt(2) * r.strain[-1, 5]
        mono = simulate(model, dss.monotonic_path(drained, gamma, points=10, rate=1e-5), start, tol=1e-8)
        sig = mono.stress[-1]
        assert np.linalg.norm(r.stress[-1] - sig) < 1e-8 * np.linalg.norm(sig)
        spinless = simulate(model, Path([Segment(dss._sides(drained) + [Control("sig_12", "to", tau_a)],
                                                 duration=gamma / 1e-5, points=10)]), start, tol=1e-8)
        assert np.linalg.norm(spinless.stress[-1] - sig) > 1e-3 * np.linalg.norm(sig)


# ---------------------------------------------------------------------------------------------- physics of soils
@pytest.mark.parametrize("e0", [0.6, 0.7, 0.8])
def test_drained_dss_of_vw_mobilises_friction_in_the_range_its_triaxial_peak_implies(e0):
    """In simple shear the horizontal plane is not the plane of greatest obliquity: with φ the friction angle of the
    peak, τ/σ_v lies between sin φ (no dilatancy, Davis) and tan φ (the largest ratio on any plane). vw's Lode
    dependence (Matsuoka–Nakai) lifts its plane-strain angle above the triaxial one, so the window taken with the
    triaxial compression peak φ_tc, [atan(sin φ_tc), φ_tc], is a strict test."""
    tx = gshlab.triaxial(model="vw", material="karlsruhe", e0=e0, p0=100.0, axial_strain=0.3, points=300)
    phi_tc = triaxial_numbers({c: tx[c].to_numpy() for c in tx.columns})[0]["phi_peak_deg"]
    df = gshlab.dss(model="vw", material="karlsruhe", e0=e0, sigma_v=100.0, gamma_max=0.4, points=400)
    phi = math.degrees(math.atan((df.tau / df.sig_v).max()))
    assert math.degrees(math.atan(math.sin(math.radians(phi_tc)))) < phi < phi_tc
    assert "stopped" not in df.attrs["gshlab"]


def test_undrained_cyclic_dss_of_loose_vw_igs_liquefies_sooner_at_higher_csr():
    n_liq = []
    for csr in (0.08, 0.10, 0.15):
        df = gshlab.dss(drained=False, cyclic=True, csr=csr, cycles=40, **LOOSE)
        liq = df.attrs["gshlab"]["liquefaction"][0]
        cycles = pd.DataFrame(df.attrs["gshlab"]["cycles"])
        assert liq["liquefied"] and 1 <= liq["N_liq"] < 40
        first = cycles[cycles.cycle == liq["N_liq"]].iloc[0]
        assert first.gamma_da >= GAMMA_DA_LIQUEFIED or first.r_u_max >= RU_LIQUEFIED
        assert (cycles[cycles.cycle < liq["N_liq"]].gamma_da < GAMMA_DA_LIQUEFIED).all()
        assert np.abs(df.tau).max() == pytest.approx(csr * 100.0, rel=1e-9)  # τ reversed at ±τ_a
        n_liq.append(liq["N_liq"])
    assert n_liq[0] > n_liq[1] > n_liq[2], n_liq


def test_a_sample_that_cannot_carry_tau_ends_at_gamma_max_with_nothing_after_it():
    df = gshlab.dss(drained=False, cyclic=True, csr=0.2, cycles=5, gamma_max=0.1, **LOOSE)
    meta = df.attrs["gshlab"]
    assert meta["stopped"]["reason"] == "gamma_max" and meta["stopped"]["kind"] == "limit"
    assert np.abs(df.gamma).max() == pytest.approx(0.1, rel=1e-9) and abs(df.gamma.iloc[-1]) == np.abs(df.gamma).max()
    assert df.cycle.iloc[-1] == meta["liquefaction"][0]["cycles_done"] == 1
    assert np.all(np.diff(df.time) > 0)  # no repeated rows of the segments that never ran
    assert meta["cycles"][-1]["complete"] is False


def test_strain_controlled_cycles_and_the_per_cycle_table():
    df = gshlab.dss(model="vw+igs", drained=False, cyclic=True, gamma_amplitude=2e-4, cycles=4, points_per_cycle=40)
    assert sorted(df.cycle.unique()) == [1, 2, 3, 4]
    assert np.abs(df.gamma).max() == pytest.approx(2e-4, rel=1e-12) and abs(df.gamma.iloc[-1]) < 1e-15
    c = pd.DataFrame(df.attrs["gshlab"]["cycles"])
    assert np.allclose(c.gamma_da, 4e-4, rtol=1e-12) and c.complete.all()
    assert (c.G_sec > 0).all() and (c.damping > 0).all() and (np.diff(c.r_u_end) > 0).all()
    assert np.allclose(c.r_u_end, [(df.u_pore[df.cycle == k].iloc[-1]) / 100.0 for k in c.cycle])


# ---------------------------------------------------------------------------------------------- start and effects
def test_default_k0_is_one_minus_sin_phi_of_each_kind_of_model():
    def k0(model, **kw):
        df = gshlab.dss(model=model, gamma_max=1e-3, points=2, **kw)
        o = df.attrs["gshlab"]["options"]
        assert df.sig_h.iloc[0] / df.sig_v.iloc[0] == pytest.approx(o["k0"], rel=1e-14)
        return o["k0"], o["k0_source"]

    assert k0("vw", material="hochstetten")[0] == pytest.approx(1.0 - math.sin(math.radians(33.0)))
    assert k0("gsh,vw", material="karlsruhe")[0] == pytest.approx(0.5)  # vw's φ_c for both: one start
    value, how = k0("gsh")  # the Mohr–Coulomb angle of GSH's Coulomb cone in compression, 33.25° at ξ = 5/3
    assert value == pytest.approx(1.0 - 3.0 * math.sqrt(1.8) / (6.0 + math.sqrt(1.8))) and "limit surface" in how
    kol = build_model("kolymbas")
    phi = kol.limit_surface(100.0, np.array([0.0]), 0.6)["phi_mc_deg"][0]
    assert k0("kolymbas")[0] == pytest.approx(1.0 - math.sin(math.radians(phi)))
    assert k0("vw", k0=0.7) == (0.7, "given")
    iso = gshlab.dss(model="vw", p0=80.0, gamma_max=1e-3, points=2)
    o = iso.attrs["gshlab"]["options"]
    assert iso.sig_v.iloc[0] == iso.sig_h.iloc[0] == 80.0 and o["k0"] == 1.0 and o["sigma_v"] == 80.0
    with pytest.raises(gshlab.InputError, match="give --k0"):
        gshlab.dss(model="hypoelastic")


def test_the_dss_scenes_switch_the_spin_terms_on_and_leaving_them_out_changes_the_path():
    for model, material, without, left_out in (
            ("vw", "karlsruhe", "base,density", "jaumann"), ("kolymbas", None, "base", "jaumann"),
            ("gsh", "karlsruhe-gshfit", "elasticity,relaxation,tg_stationary,density", "convective")):
        kw = dict(model=model, material=material, gamma_max=0.05, points=30, k0=0.5, tol=1e-9)
        on, off = gshlab.dss(**kw), gshlab.dss(effects=without, **kw)
        assert left_out in on.attrs["gshlab"]["effects"][model], model
        assert left_out not in off.attrs["gshlab"]["effects"][model] and len(on) == len(off) == 31
        assert off.attrs["gshlab"]["dropped"][model][left_out] > 1e-3, model
        assert not off.attrs["gshlab"]["warnings"]  # the user chose: reported, not warned
        sig = ["sig_11", "sig_22", "sig_33", "sig_12"]
        diff = np.abs(on[sig].to_numpy() - off[sig].to_numpy()).max() / np.abs(on[sig].to_numpy()).max()
        assert diff > 1e-3, model  # far beyond the integration error (tol 1e-9)
    # a coaxial scene leaves the Jaumann terms out and its audit says exactly nothing was lost
    tx = gshlab.triaxial(model="vw", axial_strain=0.05, points=10)
    assert "jaumann" not in tx.attrs["gshlab"]["effects"]["vw"] and tx.attrs["gshlab"]["dropped"]["vw"]["jaumann"] == 0


def test_each_model_s_outcome_in_monotonic_dss():
    """vw and kolymbas shear to the end; seed-level GSH stops at its energetic instability (PHYSICS §G3, §G6) — a
    valid outcome, not a failure."""
    for drained in (True, False):
        # one material carries all three (karlsruhe): GSH's seed-elastic set reaches its instability by γ ≈ 0.13 %
        # drained and ≈ 0.08 % undrained
        df = gshlab.dss(model="gsh,vw,kolymbas", material=None, drained=drained, k0=0.5, gamma_max=0.2, points=50)
        runs = {r["model"]: r for r in df.attrs["gshlab"]["runs"]}
        assert {r["material"] for r in runs.values()} == {"karlsruhe"}
        assert runs["gsh"]["stopped"]["reason"] == "stability" and runs["gsh"]["stopped"]["kind"] == "limit"
        for m in ("vw", "kolymbas"):
            assert "stopped" not in runs[m] and df[df.model == m].gamma.iloc[-1] == pytest.approx(0.2)


# ---------------------------------------------------------------------------------------------- command line
def test_cli_dss_writes_its_tables_and_names_a_limit(cli, tmp_path):
    code, out, err = cli("dss", "--model", "gsh,vw", "--material", "karlsruhe", "--gamma-max", "0.1", "--csv",
                         tmp_path / "d.csv", "--json", tmp_path / "d.json", "--plot", tmp_path / "d.png")
    assert code == 0, err
    assert "stability" in err and "gsh" in err  # GSH's instability named on stderr, exit 0
    df = pd.read_csv(tmp_path / "d.csv")
    assert list(df.columns[:12]) == SPEC_BASE and {"tau", "gamma", *TENSORS} <= set(df.columns)
    meta = json.loads((tmp_path / "d.json").read_text())
    assert meta["scene"] == "dss-drained" and meta["options"]["k0"] == pytest.approx(0.5)
    assert meta["path"][0]["spin"] == [0.0, 0.0, 0.5 * 1e-5]
    assert (tmp_path / "d.png").stat().st_size > 0 and "φ_mob" in out


def test_cli_cyclic_dss_summary_table_and_json(cli, tmp_path):
    code, out, err = cli("dss", "--undrained", "--cyclic", "--csr", "0.15", "--cycles", "6", "--model", "vw+igs",
                         "--material", "karlsruhe", "--e0", "0.85", "--csv", tmp_path / "c.csv", "--table",
                         tmp_path / "t.csv", "--json", tmp_path / "c.json", "--plot", tmp_path / "c.png")
    assert code == 0, err
    t = pd.read_csv(tmp_path / "t.csv")
    meta = json.loads((tmp_path / "c.json").read_text())
    liq = meta["liquefaction"][0]
    assert liq["liquefied"] and f"N_liq {liq['N_liq']}" in out
    assert list(t.cycle) == list(range(1, liq["cycles_done"] + 1)) and {"gamma_da", "r_u_max", "G_sec"} <= set(t)
    c = pd.read_csv(tmp_path / "c.csv")
    assert set(c.cycle) == set(t.cycle) and "u_pore" in c and np.isfinite(c.select_dtypes("number")).all().all()
    assert meta["options"]["csr"] == 0.15 and meta["options"]["tau_amplitude"] == pytest.approx(15.0)


def test_a_criterion_not_reached_is_said_so_null_in_the_json_and_strains_are_in_percent(cli, tmp_path):
    """Issue #26's newcomer: the summary printed "at γ 0.001291" where terminal strains are in %, "not liquefied …
    [stopped: stability]" for GSH at r_u 0.9 (which the README calls static liquefaction) and "in to
    +tau_amplitude"; N_liq = 0 stood for "not reached". Now: γ in %, "N_liq not reached in 4 cycles" (the cyclic
    criteria; the stop is named apart), null in the JSON, left out of the comparison table with the reason, and the
    limit message names the phase ("in shearing to +tau_amplitude")."""
    args = ("dss", "--undrained", "--cyclic", "--csr", "0.1", "--cycles", "30", "--model", "gsh", "--material",
            "karlsruhe", "--e0", "0.85")
    code, out, err = cli(*args, "--json", tmp_path / "g.json", "--csv", tmp_path / "g.csv")
    meta = json.loads((tmp_path / "g.json").read_text())
    (liq,) = meta["liquefaction"]
    assert code == 0 and meta["stopped"]["reason"] == "stability" and not liq["liquefied"]
    n = liq["cycles_done"]
    assert liq["N_liq"] is None and liq["N_liq_gamma"] is None and liq["N_liq_ru"] is None and 1 <= n < 30
    assert f"N_liq not reached in {n} cycles (γ_DA ≥ 3.75 % not reached; r_u ≥ 0.95 not reached" in out
    assert "not liquefied" not in out and "[stopped: stability]" in out
    # (which half-cycle it stops in depends on the set: -tau_amplitude with the checked seed-elastic lambda_c)
    assert re.search(r"reached the limit 'stability' in shearing to [+-]tau_amplitude", err) and " in to " not in err
    gamma = pd.read_csv(tmp_path / "g.csv").gamma.to_numpy()
    peak = gamma[np.argmax(np.abs(pd.read_csv(tmp_path / "g.csv").tau.to_numpy()))]
    assert f"at γ {100 * peak:.4g} %" in out
    code, out, err = cli("compare", *args)
    assert code == 0 and f"gsh: no N_liq (not reached in the {n} cycles run)" in out


@pytest.mark.parametrize("args", [
    ("--p0", "100", "--sigma-v", "50"), ("--p0", "100", "--k0", "0.5"), ("--cycles", "3"), ("--csr", "0.1"),
    ("--cyclic",), ("--cyclic", "--csr", "0.1", "--tau-amplitude", "5"),
    ("--cyclic", "--gamma-amplitude", "1e-3", "--gamma-max", "0.1"), ("--cyclic", "--csr", "0.1", "--points", "9"),
    ("--k0", "0"), ("--gamma-max", "1.5"), ("--model", "hypoelastic"), ("--sigma-v", "abc"),
])
def test_bad_dss_input_is_one_error_line_exit_2_and_nothing_written(cli, tmp_path, args):
    code, out, err = cli("dss", *args, "--csv", tmp_path / "x.csv", "--plot", tmp_path / "x.png")
    assert code == 2 and err.startswith("Error:") and len(err.strip().splitlines()) == 1, err
    assert not list(tmp_path.iterdir())


def test_python_api_signature_and_compare_dss(cli, tmp_path):
    import inspect

    params = inspect.signature(gshlab.dss).parameters
    assert {"sigma_v", "k0", "drained", "cyclic", "gamma_max", "gamma_amplitude", "tau_amplitude", "csr",
            "cycles"} <= set(params)
    code, out, err = cli("compare", "dss", "--model", "vw,kolymbas", "--undrained", "--gamma-max", "0.02",
                         "--k0", "0.5", "--metrics", tmp_path / "m.csv", "--csv", tmp_path / "c.csv")
    assert code == 0, err
    m = pd.read_csv(tmp_path / "m.csv").pivot(index="model", columns="metric", values="value")
    assert set(m.index) == {"vw", "kolymbas"} and (m["G_sec_1e-5"] > 0).all() and (m.u_pore_max > 0).all()
    c = pd.read_csv(tmp_path / "c.csv")
    g = [x.gamma.to_numpy() for _, x in c.groupby("model", sort=False)]
    # one path, the test's own (its rows never reach 1e-5 > 0: G_sec_1e-5 is located on each run's solution)
    assert np.array_equal(g[0], g[1]) and len(g[0]) == 101 and g[0][1] > 1e-5


def test_csr_n_sweep_preset_plots_every_point_liquefied_or_not(cli, tmp_path):
    code, out, err = cli("sweep", "dss", "--undrained", "--cyclic", "--model", "vw+igs", "--material", "karlsruhe",
                         "--e0", "0.85", "--cycles", "8", "--grid", "csr=0.04,0.1,0.15", "--jobs", "1", "-q",
                         "--summary", tmp_path / "s.csv", "--table", tmp_path / "t.csv", "--plot", tmp_path / "n.png")
    assert code == 0, err
    s = pd.read_csv(tmp_path / "s.csv").set_index("csr")
    assert not s.loc[0.04, "liquefied"] and s.loc[0.04, "N_liq"] == 0 and s.loc[0.04, "cycles_done"] == 8
    assert s.loc[0.1, "N_liq"] > s.loc[0.15, "N_liq"] >= 1 and s.loc[[0.1, 0.15], "liquefied"].all()
    single = gshlab.dss(drained=False, cyclic=True, csr=0.1, cycles=8, **LOOSE)
    assert s.loc[0.1, "N_liq"] == single.attrs["gshlab"]["liquefaction"][0]["N_liq"]
    assert {"csr", "point", "gamma_da"} <= set(pd.read_csv(tmp_path / "t.csv").columns)
    assert (tmp_path / "n.png").stat().st_size > 0


def test_csr_n_points_carry_what_ran():
    """The CSR–N figure's points: a point that did not liquefy keeps its place (open marker, the cycles it ran)."""
    from gshlab.studies.figures import csr_n_figure
    from gshlab.studies.sweep import sweep

    res = sweep("dss", grid={"csr": [0.04, 0.15]}, drained=False, cyclic=True, cycles=5, **LOOSE)
    fig = csr_n_figure(res.frame, res.summary, res.axes)
    right = fig.axes[1]
    xs = np.concatenate([ln.get_xdata() for ln in right.lines if len(ln.get_xdata())])
    assert 5 in set(xs)  # the non-liquefied point drawn at the 5 cycles it ran
    assert any("not liquefied in 5 cycles" in t.get_text() for t in right.texts)
