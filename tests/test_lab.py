"""The lab tests on real soil models: physical consistency of each test, identical paths in compare, the
small-amplitude story, yield and moduli tables, scenes and the audit of left-out effects."""
import json
from io import StringIO

import numpy as np
import pandas as pd
import pytest

import gshlab
from gshlab.models.registry import MODELS
from gshlab.scenes import SCENES
from gshlab.tests_lab.probes import MODULI_COLUMNS, YIELD_COLUMNS

HYPO = "vw,kolymbas"


def test_drained_triaxial_keeps_radial_stress():
    df = gshlab.triaxial(model=HYPO, p0=120, axial_strain=0.05, points=40)
    for _, g in df.groupby("model"):
        assert np.allclose(g.sig_r, 120.0, rtol=1e-9, atol=1e-7)
        assert np.allclose(g.q, g.sig_a - g.sig_r)
        assert np.allclose(g.p, (g.sig_a + 2 * g.sig_r) / 3)
        assert g.eps_a.iloc[-1] == pytest.approx(0.05)


def test_undrained_triaxial_keeps_volume_and_total_radial_stress():
    df = gshlab.triaxial(model=HYPO, drained=False, p0=200, axial_strain=0.03, points=40)
    for _, g in df.groupby("model"):
        assert np.abs(g.eps_v).max() < 1e-12
        assert np.allclose(g.eps_r, -0.5 * g.eps_a, atol=1e-12)
        # the total radial stress σ_r + u stays at its start value (constant cell pressure)
        assert np.allclose(g.sig_r + g.u_pore, 200.0, rtol=1e-10)
        assert g.u_pore.iloc[0] == 0.0


def test_extension_and_constant_p():
    ext = gshlab.triaxial(model="vw", compression=False, axial_strain=0.05, points=30)
    assert (ext.q.iloc[1:] < 0).all() and ext.eps_a.iloc[-1] == pytest.approx(-0.05)
    cp = gshlab.triaxial(model="vw", constant_p=True, p0=150, axial_strain=0.05, points=30)
    assert np.allclose(cp.p, 150.0, rtol=1e-10)


def test_oedometer_has_no_lateral_strain_and_a_K0_column():
    df = gshlab.oedometer(model=HYPO, sigma0=(100, 50), sigma_max=800, unload_to=200, reload_to=600)
    for _, g in df.groupby("model"):
        assert np.abs(g.eps_r).max() < 1e-13
        assert np.allclose(g.K0, g.sig_r / g.sig_a)
        assert g.sig_a.max() == pytest.approx(800.0, rel=1e-9)
        assert g.sig_a.iloc[-1] == pytest.approx(600.0, rel=1e-9)
        assert set(g.segment) == {-1, 0, 1, 2}


def test_compare_drives_every_model_through_the_same_strain_path(cli, tmp_path):
    code, out, err = cli("compare", "triaxial", "--model", "vw,kolymbas,vw+igs", "--csv", tmp_path / "c.csv",
                         "--metrics", tmp_path / "m.csv", "--plot", tmp_path / "c.png", "--axial-strain", "0.05")
    assert code == 0, err
    df = pd.read_csv(tmp_path / "c.csv")
    groups = [g.reset_index(drop=True) for _, g in df.groupby("model", sort=False)]
    assert [g.model.iloc[0] for g in groups] == ["vw", "kolymbas", "vw+igs"]
    for g in groups[1:]:
        assert np.array_equal(g.eps_a.to_numpy(), groups[0].eps_a.to_numpy())
        assert np.allclose(g.sig_r, groups[0].sig_r)
    m = pd.read_csv(tmp_path / "m.csv").pivot(index="model", columns="metric", values="value")
    assert {"eta_peak", "phi_peak_deg", "dilatancy_max", "E50", "E_sec_1e-5", "G0"} <= set(m.columns)
    assert (m["E_sec_1e-5"] > 0).all()
    # intergranular strain stiffens the small-strain response (m_R L at h = 0)
    assert m.loc["vw+igs", "E_sec_1e-5"] > 2.0 * m.loc["vw", "E_sec_1e-5"]


def test_small_amplitude_story_vw_ratchets_igs_barely_drifts(cli, tmp_path):
    code, out, err = cli("compare", "cyclic", "--model", "vw,vw+igs", "--undrained", "--amplitude", "1e-4",
                         "--cycles", "10", "--metrics", tmp_path / "m.csv", "--plot", tmp_path / "story.png")
    assert code == 0, err
    m = pd.read_csv(tmp_path / "m.csv").pivot(index="model", columns="metric", values="value")
    assert m.loc["vw", "p_end"] < 80.0  # plain hypoplasticity ratchets: p falls by > 20 % in 10 cycles
    assert abs(m.loc["vw+igs", "dp_per_cycle"]) < 0.05 * abs(m.loc["vw", "dp_per_cycle"])
    assert m.loc["vw+igs", "p_end"] > 97.0
    assert (tmp_path / "story.png").stat().st_size > 20_000


def test_cycle_metrics_of_the_elastic_reference_are_exact():
    df = gshlab.cyclic(model="elastic", material="reference-elastic", drained=True, amplitude=1e-4, cycles=2)
    m = pd.DataFrame(df.attrs["gshlab"]["cycles"])
    E = 1e5
    assert np.allclose(m.E_sec, E, rtol=1e-9)
    assert np.allclose(m.damping, 0.0, atol=1e-9)  # no loop area without dissipation
    assert np.allclose(m.dp_cycle, 0.0, atol=1e-9)


def test_yield_table_columns_and_matsuoka_nakai_at_the_critical_state(cli, tmp_path):
    vw = MODELS["vw"]
    # at e = e_c(p) the vw bound surface is Matsuoka-Nakai with φ_c in compression and extension (PHYSICS §H2)
    from gshlab.tests_lab.common import build_model

    m = build_model("vw", "karlsruhe")
    ec = m.void_ratios(100.0)[1]
    code, out, err = cli("yield", "--model", "vw", "--p", "100", "--lode-angles", "7", "--e0", ec, "--csv",
                         tmp_path / "y.csv", "--plot", tmp_path / "y.png")
    assert code == 0, err
    df = pd.read_csv(tmp_path / "y.csv")
    assert list(df.columns[:len(YIELD_COLUMNS)]) == YIELD_COLUMNS
    assert df.phi_mc_deg.iloc[0] == pytest.approx(30.0, abs=1e-6)
    assert df.phi_mc_deg.iloc[-1] == pytest.approx(30.0, abs=1e-6)
    assert np.abs(df.dilatancy).max() < 1e-6  # tr D = 0 at the critical state
    assert vw is not None


def test_moduli_table_columns(cli):
    code, out, err = cli("moduli", "--model", "vw,vw+igs", "--sigma-v", "100,200", "--sigma-h", "45,90", "--csv", "-")
    assert code == 0, err
    df = pd.read_csv(StringIO(out))
    assert list(df.columns[:12]) == MODULI_COLUMNS
    assert len(df) == 4 and (df[["E_v", "E_h", "G_vh", "G_hh"]] > 0).all().all()


def test_every_scene_names_existing_effects():
    known = {e for cls in MODELS.values() for e in cls.effect_names()}
    for sc in SCENES.values():
        named = set(sc.on or ()) | set(sc.off) | set(sc.allowance)
        assert named <= known, (sc.name, named - known)
        assert set(sc.why) <= known, (sc.name, set(sc.why) - known)
        for cls in MODELS.values():  # every model gets a valid effect set from every scene
            cls.resolve_effects(sc.effects_for(cls))


def test_scenes_command(cli):
    """Every scene, its effects per model, and each reason once (it repeated the same block of reasons for every
    scene: 294 lines); igs is no scene's left-out effect but vw's variant vw+igs."""
    code, out, err = cli("scenes")
    assert code == 0 and "triaxial-drained" in out and "why" in out
    lines = out.splitlines()
    assert len(lines) < 200 and sum(line.lstrip().startswith("tg_stationary:") for line in lines) == 1
    assert sum(line.startswith("  why: below") for line in lines) == len(SCENES)
    assert not any("igs" in line for line in lines if line.lstrip().startswith(("on:", "off:", "vw  on:", "accepted")))
    assert "         vw+igs: intergranular strain" in out


@pytest.mark.parametrize("test,kw", [
    ("triaxial", dict(axial_strain=0.05, points=30)),
    ("oedometer", dict(sigma_max=500.0)),
    ("cyclic", dict(cycles=2, amplitude=1e-4)),
])
def test_auto_and_all_agree_within_the_dropped_estimates(test, kw):
    fn = getattr(gshlab, test)
    auto = fn(model="vw", **kw)
    full = fn(model="vw", effects="all", **kw)
    meta = auto.attrs["gshlab"]
    assert meta["effects"]["vw"] == ["base", "density"]
    assert "jaumann" in full.attrs["gshlab"]["effects"]["vw"]
    # the only standard effect auto leaves out here is the Jaumann rate, whose audit says 0 without spin
    assert meta["dropped"]["vw"]["jaumann"] == 0.0
    q_scale = max(np.abs(full.q).max(), 1.0)
    assert np.abs(auto.q.to_numpy() - full.q.to_numpy()).max() <= 1e-9 * q_scale


def test_run_scene_switches_the_jaumann_terms_by_the_path_and_reports_a_user_choice():
    seg = {"eps_12": {"by": 0.01}, "sig_a": "hold", "sig_r": "hold", "points": 20}
    coaxial = gshlab.run({"model": "vw", "start": {"p0": 100}, "segment": [dict(seg)]})
    assert coaxial.attrs["gshlab"]["effects"]["vw"] == ["base", "density"]
    assert coaxial.attrs["gshlab"]["dropped"]["vw"]["jaumann"] == 0.0  # no spin: exactly nothing left out
    spun = gshlab.run({"model": "vw", "start": {"p0": 100}, "segment": [dict(seg, spin=[0, 0, 0.01])]})
    assert "jaumann" in spun.attrs["gshlab"]["effects"]["vw"]  # with spin the scene keeps them
    # the user may still leave them out: the audit reports what that costs (no warning: the user chose)
    chosen = gshlab.run({"model": "vw", "effects": ["base", "density"], "start": {"p0": 100},
                         "segment": [dict(seg, spin=[0, 0, 0.01])]})
    meta = chosen.attrs["gshlab"]
    assert not meta["warnings"]
    assert np.abs(chosen.eps_v.to_numpy() - spun.eps_v.to_numpy()).max() > 1e-9  # and it does change the response
    # by as much as the audit says: the rerun is the same path with the Jaumann terms (full stress tensors)
    from gshlab.tests_lab.runfile import run_file

    doc = {"model": "vw", "start": {"p0": 100}, "segment": [dict(seg, spin=[0, 0, 0.01])]}
    off, on = (run_file(dict(doc, effects=e)).results[0].stress for e in (["base", "density"], ["base", "density",
                                                                                                  "jaumann"]))
    rerun = np.linalg.norm(on - off, axis=1).max() / np.linalg.norm(off, axis=1).max()
    assert 1 / 3 <= meta["dropped"]["vw"]["jaumann"] / rerun <= 3


def test_cyclic_vw_notes_what_its_variant_vw_igs_would_change_without_a_warning():
    """Small cycles are where intergranular strain matters most (near-elastic loops instead of ratcheting): the
    audit says how much vw+igs would change the path (variant_changes; within bounds of the run of vw+igs:
    test_every_scene_s_audit_is_within_bounds_of_the_rerun...), and warns about nothing: vw is what was asked for."""
    df = gshlab.cyclic(model="vw", cycles=2, amplitude=1e-4)
    meta = df.attrs["gshlab"]
    assert meta["variant_changes"]["vw"]["vw+igs"] > 0.1 and "igs" not in meta["dropped"]["vw"]
    assert not meta["warnings"]
    df = gshlab.cyclic(model="vw", igs=True, cycles=2, amplitude=1e-4)
    assert "igs" not in df.attrs["gshlab"]["dropped"]["vw"] and not df.attrs["gshlab"]["variant_changes"]


def test_json_of_a_cyclic_run_holds_per_cycle_metrics(cli, tmp_path):
    code, out, err = cli("cyclic", "--model", "vw+igs", "--cycles", "3", "--json", tmp_path / "c.json", "--table",
                         tmp_path / "t.csv")
    assert code == 0, err
    meta = json.loads((tmp_path / "c.json").read_text())
    assert [c["cycle"] for c in meta["cycles"]] == [1, 2, 3]
    t = pd.read_csv(tmp_path / "t.csv")
    assert {"eps_a_acc", "eps_v_acc", "dp_cycle", "G_sec", "damping", "u_pore_end"} <= set(t.columns)


# ------------------------------------------------------------------------------------------------ with GSH
def test_compare_gsh_and_vw_through_the_same_path_on_one_material(cli, tmp_path):
    code, out, err = cli("compare", "triaxial", "--model", "gsh,vw", "--material", "karlsruhe", "--axial-strain",
                         "0.05", "--csv", tmp_path / "c.csv", "--metrics", tmp_path / "m.csv")
    assert code == 0, err
    df = pd.read_csv(tmp_path / "c.csv")
    g, v = (x.reset_index(drop=True) for _, x in df.groupby("model", sort=False))
    n = min(len(g), len(v))
    assert np.array_equal(g.eps_a[:n], v.eps_a[:n])
    assert np.allclose(g.sig_r, 100.0) and np.allclose(v.sig_r, 100.0)
    m = pd.read_csv(tmp_path / "m.csv")
    assert set(m.model) == {"gsh", "vw"}


def test_gsh_auto_and_all_agree_within_the_dropped_estimates_and_auto_is_cheaper():
    kw = dict(model="gsh", axial_strain=0.05, points=40)
    auto, full = gshlab.triaxial(**kw), gshlab.triaxial(effects="all", **kw)
    ma, mf = auto.attrs["gshlab"], full.attrs["gshlab"]
    assert "tg_stationary" in ma["effects"]["gsh"] and "tg_dynamic" in mf["effects"]["gsh"]
    dropped = ma["dropped"]["gsh"]
    assert {"tg_dynamic", "viscosity"} <= set(dropped)
    diff = np.abs(auto.q.to_numpy() - full.q.to_numpy()).max() / np.abs(full.q).max()
    assert diff <= sum(dropped.values())
    assert ma["rhs_evals"] < mf["rhs_evals"] / 3  # the stationary limit spares the stiff T_g equation


def test_gsh_audit_warns_when_loading_is_fast():
    slow = gshlab.triaxial(model="gsh", axial_strain=0.02, points=20)
    fast = gshlab.triaxial(model="gsh", axial_strain=0.02, points=20, rate=1.0)
    assert not slow.attrs["gshlab"]["warnings"]
    assert fast.attrs["gshlab"]["dropped"]["gsh"]["viscosity"] > 1e3 * slow.attrs["gshlab"]["dropped"]["gsh"][
        "viscosity"]
    assert any("viscosity" in w and "a smaller rate" in w for w in fast.attrs["gshlab"]["warnings"])


def test_gsh_moduli_and_yield_in_the_lab_tables(cli):
    code, out, err = cli("moduli", "--model", "gsh", "--material", "ham-river", "--sigma-v", "200", "--sigma-h", "200",
                         "--csv", "-")
    assert code == 0, err
    df = pd.read_csv(StringIO(out))
    assert df.E_v.iloc[0] == pytest.approx(df.E_h.iloc[0], rel=1e-9)  # isotropic state: no induced anisotropy
    code, out, err = cli("yield", "--model", "gsh", "--material", "ham-river", "--csv", "-")
    y = pd.read_csv(StringIO(out))
    assert np.allclose(y.ratio_s, np.sqrt(2.0 / (5.0 / 3.0)))
    assert np.abs(y.flow_angle_deg).max() < 0.1  # associated


def test_small_amplitude_story_with_gsh_beside(cli, tmp_path):
    code, out, err = cli("compare", "cyclic", "--model", "vw,vw+igs,gsh", "--amplitude", "1e-4", "--cycles", "6",
                         "--metrics", tmp_path / "m.csv", "--json", tmp_path / "m.json")
    assert code == 0, err
    m = pd.read_csv(tmp_path / "m.csv").pivot(index="model", columns="metric", values="value")
    assert set(m.index) == {"vw", "vw+igs", "gsh"}
    # seed-level GSH relaxes at a fixed rate per unit strain (T_g = c|D|): undrained, its p falls too
    assert m.loc["gsh", "dp_per_cycle"] < 0.0


def test_every_scene_s_audit_is_within_bounds_of_the_rerun_and_auto_is_not_dearer():
    """Each lab scene's standard test, per model: every left-out effect's estimate against the rerun with it on
    (within a factor 3, or below 3e-3 where the rerun is below 1e-3); the audit evaluates fewer right-hand sides
    than the run itself; auto evaluates no more than all (strictly fewer where GSH drops its stiff T_g equation)."""
    from gshlab.scenes import SCENE_RUNS
    from gshlab.studies.audit_check import audit_table

    t = audit_table(models=("gsh", "vw", "kolymbas"))
    assert set(t.scene) == set(SCENE_RUNS)
    checked = t[t.within_bounds.notna()]
    assert len(checked) >= 2 * len(SCENE_RUNS)
    bad = checked[~checked.within_bounds.astype(bool)]
    assert bad.empty, bad[["scene", "model", "effect", "estimate", "rerun"]].to_string()
    for _, r in t.drop_duplicates(["scene", "model"]).iterrows():
        assert r.audit_rhs <= r.rhs_auto, (r.scene, r.model)
        assert r.rhs_auto <= r.rhs_all, (r.scene, r.model)
        if r.effects_auto != r.effects_all and r.model == "gsh":
            assert r.rhs_auto < r.rhs_all  # auto dropped the stiff T_g equation: strictly cheaper
    assert (t.audit_seconds > 0).sum() >= len(SCENE_RUNS)


def test_python_api_moduli_and_yield_surface_mirror_the_cli(cli):
    df = gshlab.moduli(model="gsh", material="ham-river", sigma_v=200.0, sigma_h=90.0)
    assert list(df.columns[:12]) == MODULI_COLUMNS
    code, out, err = cli("moduli", "--model", "gsh", "--material", "ham-river", "--sigma-v", "200", "--sigma-h", "90",
                         "--csv", "-")
    assert np.allclose(pd.read_csv(StringIO(out))[MODULI_COLUMNS[1:]].to_numpy(), df[MODULI_COLUMNS[1:]].to_numpy())
    y = gshlab.yield_surface(model="vw,kolymbas", p=150.0, lode_angles=5)
    assert list(y.columns[:len(YIELD_COLUMNS)]) == YIELD_COLUMNS and len(y) == 10 and np.allclose(y.p, 150.0)
