"""The audit of left-out effects (gshlab.engine.audit, docs/effects.md): its estimates against the rerun with the
effect switched on, from both sides, on the cases that were 20-200 times off and on paths chosen to stress it
(reversals, dense and loose states, undrained and stress-controlled cycles, spin); its warnings spelled for where
they are read; its cost recorded in the JSON. The lab scenes' standard tests are checked in tests/test_lab.py."""
from __future__ import annotations

import json

import pytest

import gshlab
from gshlab.studies.audit_check import effect_rows, path_change, within_bounds

K = {"material": "karlsruhe"}
G = {"material": "karlsruhe-gshfit"}
CASES = {
    # the issue's cases: estimates were 4.66 (rerun 0.12-0.15), 4.4 (0.19) and 1.0 (0.0047)
    "vw triaxial, the quick start": ("triaxial", dict(K, model="vw")),
    "vw undrained strain cycles ±5e-5": ("cyclic", dict(K, model="vw", amplitude=5e-5)),
    "gsh drained strain cycles ±3e-5": ("cyclic", dict(K, model="gsh", amplitude=3e-5, drained=True)),
    # reversals, states, controls
    "vw oedometer load-unload-reload": ("oedometer", dict(K, model="vw", sigma_max=500.0, unload_to=100.0,
                                                          reload_to=800.0)),
    "vw undrained triaxial, dense": ("triaxial", dict(K, model="vw", drained=False, axial_strain=0.05, e0=0.6)),
    "vw drained stress cycles": ("cyclic", dict(K, model="vw", control="stress", q_amplitude=30.0, drained=True,
                                                cycles=3)),
    "gsh undrained triaxial (vw-fitted)": ("triaxial", dict(G, model="gsh", drained=False, axial_strain=0.05)),
    # effects the user left out by an explicit list, spin included
    "vw DSS without jaumann": ("dss", dict(K, model="vw", gamma_max=0.05, k0=0.5, effects="base,density")),
    "gsh triaxial without density": ("triaxial", dict(G, model="gsh", axial_strain=0.05,
                                                      effects="elasticity,relaxation,tg_stationary,convective")),
}


@pytest.mark.parametrize("case", list(CASES))
def test_every_estimate_is_within_a_factor_3_of_the_rerun(case):
    test, options = CASES[case]
    rows = effect_rows(case, test, options)
    assert rows
    checked = [r for r in rows if r["within_bounds"] is not None]
    assert checked
    for r in checked:
        assert r["within_bounds"], r
    for r in rows:  # the audit recorded what it cost
        assert 0.0 < r["audit_seconds"] and 0 <= r["audit_rhs"]


def test_the_issue_s_cases_are_now_informative():
    """The quick start's vw: the variant vw+igs changes the path by 0.12-0.15 (its run) and the estimate says so, not
    4.66; it is a variant's note (kind "variant"), not an effect left out."""
    r = {x["effect"]: x for x in effect_rows("vw", "triaxial", dict(K, model="vw"))}["igs"]
    assert r["kind"] == "variant" and 0.1 < r["rerun"] < 0.2 and 0.05 < r["estimate"] < 0.45
    r = {x["effect"]: x for x in effect_rows("gsh", "cyclic", dict(K, model="gsh", amplitude=3e-5,
                                                                 drained=True))}["tg_dynamic"]
    assert 1e-3 < r["rerun"] < 1e-2 and r["rerun"] / 3 < r["estimate"] < 3 * r["rerun"]


def _compare_triaxial(**options):
    """The first result of ``gshlab compare triaxial`` (the test's own path, its solution kept for the located
    numbers), GSH on karlsruhe, its warnings kept in the result."""
    import contextlib
    import io

    from gshlab.tests_lab.compare import COMPARE

    with contextlib.redirect_stderr(io.StringIO()):
        return COMPARE["triaxial"].lab_run(dict(model="gsh", material="karlsruhe", **options), "api").results[0]


@pytest.mark.parametrize("effect", ["tg_dynamic", "ext_density_B"])
def test_compare_triaxial_s_gsh_estimates_stay_within_bounds_of_the_rerun(effect):
    """Found by the golden outputs (estimates of 3e20 and 2e15 against reruns of 2e-3 and 5e-2): on this path one
    piece spans the long segment's 95 rows, where the Jacobian taken earlier made δ grow without bound, and the
    estimate went on past the rows the twin's run has. A piece whose δ grows under an aged Jacobian is now done
    again with a fresh one, and the estimate stops where the twin leaves its limits."""
    off = _compare_triaxial()
    on = _compare_triaxial(effects=f"auto,{effect}")
    rerun = path_change(off, on)
    assert rerun / 3 < off.dropped[effect] < 3 * rerun, (off.dropped[effect], rerun)


def test_an_estimate_covers_the_rows_the_run_with_the_effect_would_have():
    """GSH on its default material (ham-river), drained: with ext_density_B the run reaches its flow surface at
    row 54 of 101, and the twin's perturbed state leaves one of its limits at row 11; the estimate stops there,
    within bounds of the rerun (it was 8e3 against 0.11), and the JSON says how many rows it covers."""
    checked = {r["effect"]: r for r in effect_rows("gsh", "triaxial", {"model": "gsh"})}["ext_density_B"]
    assert checked["within_bounds"], checked
    df = gshlab.triaxial(model="gsh")
    run = df.attrs["gshlab"]["runs"][0]
    covered = run["dropped_rows"]["ext_density_B"]
    assert 0 < covered < len(df) and set(run["dropped_rows"]) <= set(run["dropped"])
    assert any("'ext_density_B' changes the stress path by about" in w and f"over its first {covered} rows" in w
               for w in df.attrs["gshlab"]["warnings"])  # the warning says over how many rows, too


def test_within_bounds_is_two_sided():
    assert within_bounds(0.1, 0.1) and within_bounds(0.3, 0.1) and within_bounds(0.034, 0.1)
    assert not within_bounds(0.31, 0.1) and not within_bounds(0.03, 0.1)  # far above and far below
    assert within_bounds(2.9e-3, 1e-4) and not within_bounds(3.1e-3, 1e-4)
    assert within_bounds(1.0, None) is None


def test_the_json_records_the_audit_and_its_cost(cli, tmp_path):
    code, out, err = cli("triaxial", "--model", "vw,gsh", "--material", "karlsruhe", "--json", tmp_path / "r.json",
                         "--csv", tmp_path / "r.csv")
    assert code == 0, err
    meta = json.loads((tmp_path / "r.json").read_text())
    for run in meta["runs"]:
        assert set(run["dropped"]) and run["audit_seconds"] > 0.0
        assert 0 < run["audit_rhs_evals"] <= run["rhs_evals"], run["model"]
    assert "igs" not in meta["dropped"]["vw"] and meta["variant_changes"]["vw"]["vw+igs"] > 0.01
    assert set(meta["variant_changes"]) == {"vw"}  # GSH has no variant effect


def test_the_quick_start_prints_no_warning_and_vw_igs_is_a_variant_not_a_left_out_effect(cli, tmp_path, capsys):
    """The lead's decision (issue #26): vw is what the user asked for, vw+igs a model variant. The README's first
    command prints its summary and no warning; the audit's estimate of what vw+igs would change is a note — in the
    JSON's variant_changes (not dropped), on stderr only with --verbose, one line, no advice — and vw+igs itself
    (or --igs) runs intergranular strain and has no such note; --effects all of vw does not include it."""
    code, out, err = cli("triaxial", "--model", "gsh,vw", "--material", "karlsruhe", "--csv", tmp_path / "t.csv",
                         "--plot", tmp_path / "t.png", "--json", tmp_path / "t.json")
    assert code == 0 and "warning" not in err and "note" not in err and "igs" not in err, err
    meta = json.loads((tmp_path / "t.json").read_text())
    assert not meta["warnings"] and meta["effects"]["vw"] == ["base", "density"]
    assert "igs" not in meta["dropped"]["vw"] and 0.05 < meta["variant_changes"]["vw"]["vw+igs"] < 0.45
    code, out, err = cli("triaxial", "--model", "gsh,vw", "--material", "karlsruhe", "--csv", tmp_path / "t.csv",
                         "--verbose")
    notes = [line for line in err.splitlines() if "note:" in line]
    assert code == 0 and "warning" not in err and len(notes) == 1, err
    assert notes[0].startswith("gshlab: note: vw: the model variant vw+igs (intergranular strain) would change this "
                               "stress path by about 0.")
    assert not any(word in notes[0] for word in ("rerun", "pass ", "set ", "--igs", "accepted"))  # no advice

    for options in (["--igs"], ["--model", "vw+igs"]):
        args = ["--model", "vw", *options] if options == ["--igs"] else options
        code, out, err = cli("triaxial", *args, "--json", tmp_path / "i.json", "--csv", tmp_path / "i.csv",
                             "--verbose")
        meta = json.loads((tmp_path / "i.json").read_text())
        assert code == 0 and "note:" not in err and "variant_changes" not in meta["runs"][0]
        assert "igs" in next(iter(meta["effects"].values()))
    full = gshlab.triaxial(model="vw", effects="all", axial_strain=0.02).attrs["gshlab"]
    assert "igs" not in full["effects"]["vw"] and "igs" not in full["dropped"]["vw"]
    gshlab.triaxial(model="vw", axial_strain=0.02)
    err = capsys.readouterr().err
    assert "warning" not in err and "note" not in err  # Python: neither


def test_a_warning_s_advice_works_where_it_is_read(cli, tmp_path, capsys):
    """GSH on its default material (ham-river) leaves out the labelled extension ext_density_B, which changes the
    path by about 0.29 over the rows the run with it has (more than the 10 % the scenes accept for it): the CLI names
    the option, Python the keyword, a run file its key; each of them then runs, and without that warning."""
    code, out, err = cli("triaxial", "--model", "gsh", "--csv", tmp_path / "a.csv")
    assert code == 0 and "leaving out 'ext_density_B'" in err and "rerun with --effects auto,ext_density_B" in err
    code, out, err = cli("triaxial", "--model", "gsh", "--effects", "auto,ext_density_B", "--csv", tmp_path / "b.csv")
    assert code == 0 and "leaving out" not in err

    df = gshlab.triaxial(model="gsh")
    err = capsys.readouterr().err
    assert 'pass effects="auto,ext_density_B"' in err and "--effects" not in err
    assert any('effects="auto,ext_density_B"' in w for w in df.attrs["gshlab"]["warnings"])
    gshlab.triaxial(model="gsh", effects="auto,ext_density_B")
    assert "leaving out" not in capsys.readouterr().err

    f = tmp_path / "p.toml"
    f.write_text('model = "gsh"\n[[segment]]\neps_a = {by = 0.2}\nsig_r = "hold"\n')
    code, out, err = cli("run", f, "--csv", tmp_path / "c.csv")
    assert code == 0 and ('set effects = "auto,ext_density_B" in the run file (or rerun with --effects '
                          'auto,ext_density_B)') in err
    f.write_text('model = "gsh"\neffects = "auto,ext_density_B"\n[[segment]]\neps_a = {by = 0.2}\nsig_r = "hold"\n')
    code, out, err = cli("run", f, "--csv", tmp_path / "d.csv")
    assert code == 0 and "leaving out" not in err


def test_an_effect_switched_off_by_the_user_is_reported_not_warned(cli, tmp_path):
    code, out, err = cli("triaxial", "--model", "vw", "--effects", "base", "--axial-strain", "0.05", "--json",
                         tmp_path / "r.json", "--csv", tmp_path / "r.csv")
    assert code == 0 and "leaving out" not in err
    meta = json.loads((tmp_path / "r.json").read_text())
    assert meta["dropped"]["vw"]["density"] > 0.01 and not meta["warnings"]


def test_no_effect_is_reported_without_a_warning_threshold(cli):
    code, out, err = cli("scenes")
    assert code == 0 and "not warned" not in out and "accepted contributions" in out


def test_bench_writes_the_audit_table_without_nan(cli, tmp_path):
    code, out, err = cli("bench", "--quick", "--scene", "triaxial", "--integrator", "dopri5", "--csv",
                         tmp_path / "b.csv", "--audit-csv", tmp_path / "a.csv")
    assert code == 0, err
    assert "estimates within a factor 3 of the rerun" in err
    text = (tmp_path / "a.csv").read_text()
    assert "nan" not in text.lower() and "inf" not in text.lower().replace("info", "")
    import pandas as pd

    df = pd.read_csv(tmp_path / "a.csv")
    assert {"estimate", "rerun", "within_bounds", "audit_seconds", "seconds_all"} <= set(df.columns)
    assert df.loc[df.effect == "viscosity", "rerun"].isna().all()  # never fed back: no rerun, an empty cell


def test_the_plans_belong_to_the_model_s_parameters_and_effects():
    """audit_plans is made once per kind of model, label, parameters, effects and spin: the same for a model built
    again, another for other parameters (ext_alpha1 with alpha1 = 0 adds nothing: an exact zero; else a twin) or
    other effects."""
    from gshlab.engine.audit import audit_plans
    from gshlab.tests_lab.common import build_model

    a, b = (build_model("gsh", "karlsruhe", {}, None) for _ in range(2))
    assert audit_plans(a, False) is audit_plans(b, False)
    assert audit_plans(a, False).exact.get("ext_alpha1") == 0.0
    other = build_model("gsh", "karlsruhe", {"alpha1": 0.1}, None)
    assert "ext_alpha1" in dict(audit_plans(other, False).twins)
    fewer = build_model("gsh", "karlsruhe", {}, ["elasticity", "relaxation", "tg_stationary"])
    assert "density" in dict(audit_plans(fewer, False).twins) and "density" not in audit_plans(a, False).off


def test_a_linear_direct_stress_is_estimated_as_its_map_says():
    """The viscous stress's estimate from its linear map (a kernel) equals the one from the rows of stress the model
    computes with NumPy (strain cycles: the rate turns at every reversal)."""
    from gshlab.tests_lab.common import _direct_contribution

    from gshlab.studies.audit_check import quiet_run

    r = quiet_run("cyclic", dict(K, model="gsh", amplitude=3e-5, drained=True, cycles=1))
    n = len(r.t)
    viscous = r.model.audit_plan("viscosity", False).direct
    assert viscous.shape == (6, 6)
    by_map = _direct_contribution(r, n, viscous)
    assert by_map > 0.0 and by_map == pytest.approx(_direct_contribution(r, n, r.model.viscous_stresses), rel=1e-12)


def test_the_walk_unpacks_its_arrays_in_the_order_scratch_names_them():
    """perturbations builds Scratch by name; _walk unpacks it by position: a swapped name there would hand one
    array of the same shape to the other silently."""
    import ast
    import inspect
    import textwrap

    from gshlab.engine import audit

    fn = getattr(audit._walk, "py_func", audit._walk)
    tree = ast.parse(textwrap.dedent(inspect.getsource(fn)))
    unpack = next(node for node in ast.walk(tree) if isinstance(node, ast.Assign)
                  and isinstance(node.value, ast.Name) and node.value.id == "arrays")
    assert [t.id for t in unpack.targets[0].elts] == list(audit.Scratch._fields)
