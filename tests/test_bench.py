"""The work-precision benchmark (gshlab bench): its table, its reference, and what the acceptance asks of it —
error falling with cost, the error estimates tracking the true error on the bench scenes, the stiff scene favouring
the implicit method. A reduced set of scenes and integrators keeps this fast; the full run is benchmarks/."""
import math

import numpy as np
import pandas as pd
import pytest

from gshlab.studies.bench import COLUMNS, SCENES, path_error, run_bench
from gshlab.engine.driver import simulate

SPEC_COLUMNS = ["scene", "model", "integrator", "tol", "steps", "rhs_evals", "seconds", "error"]


@pytest.fixture(scope="module")
def table():
    # every run kept (no time budget), so the table does not depend on the speed of the machine or the JIT mode
    return run_bench(quick=True, scenes=["triaxial", "stiff"],
                     integrators=["dopri5", "sdirk4", "radau5", "rk4", "scipy-Radau"], budget=math.inf)


def test_table_has_the_spec_columns_and_no_nan(table):
    assert list(table.columns[:len(SPEC_COLUMNS)]) == SPEC_COLUMNS
    assert list(table.columns) == COLUMNS
    num = table.select_dtypes(include="number").to_numpy(dtype=float)
    assert np.all(np.isfinite(num))
    assert set(table["scene"]) == {"triaxial", "stiff"}
    assert {"vw", "kolymbas", "relaxation"} <= set(table["model"])
    assert (table["seconds"] > 0).all() and (table["rhs_evals"] >= table["steps"]).all()


def test_reference_is_converged(table):
    # the cross-check (an independent run against the reference) resolves errors far below the plotted ones
    assert table["reference_check"].max() < 1e-9


def test_error_falls_with_cost_for_every_integrator(table):
    for (scene, model, integ), g in table[table.status == "ok"].groupby(["scene", "model", "integrator"]):
        g = g.sort_values(["tol", "steps"], ascending=[False, True])
        if len(g) < 2:
            continue
        err = np.maximum(g["error"].to_numpy(), 10 * g["reference_check"].to_numpy())  # below that: unresolved
        assert err[-1] < err[0] or err[0] <= 10 * g["reference_check"].iloc[0], (scene, model, integ, err)


def test_adaptive_integrators_reach_1e8(table):
    ok = table[(table.status == "ok") & (table.integrator.isin(["dopri5", "sdirk4"]))]
    for (scene, model, integ), g in ok.groupby(["scene", "model", "integrator"]):
        assert g["error"].min() < 1e-8, (scene, model, integ)


def test_error_estimate_tracks_true_error_on_the_bench_scenes(table):
    # the engine's own adaptive methods: the summed local estimate is no less than a tenth of the true error (it
    # may be pessimistic, most on the stiff scene, where damped errors are counted as they are made) ...
    own = table[(table.status == "ok") & (table.integrator.isin(["dopri5", "sdirk4", "radau5"]))]
    for _, row in own.iterrows():
        floor = 10 * row["reference_check"]
        assert row["error"] <= max(10.0 * row["error_estimate"], floor), row.to_dict()
        # ... and the true error stays below the tolerance asked for
        assert row["error"] <= max(row["tol"], floor), row.to_dict()
    # fixed-step RK4 (no error control; its estimate is the embedded third-order solution's, pessimistic by a
    # factor growing like 1/h): never an underestimate
    rk4 = table[(table.status == "ok") & (table.integrator == "rk4") & (table.scene == "triaxial")]
    assert len(rk4) >= 2
    for _, row in rk4.iterrows():
        assert row["error"] <= max(row["error_estimate"], 10 * row["reference_check"]), row.to_dict()


def test_stiff_scene_explicit_methods_pay_for_stability_and_implicit_ones_win(table):
    st = table[table.scene == "stiff"]
    dop = st[st.integrator == "dopri5"]
    sd = st[(st.integrator == "sdirk4") & (st.status == "ok")]
    # dopri5's cost hardly depends on the tolerance: its steps are set by stability (h ≲ 3.3 τ)
    assert dop["rhs_evals"].max() < 1.5 * dop["rhs_evals"].min()
    assert dop["steps"].min() > 0.3 * 60.0 / (3.3 * 2e-3)
    # fixed-step RK4 with steps far above τ blows up
    assert (st[st.integrator == "rk4"]["status"] != "ok").any()
    # the implicit method: errors within tol; dopri5's accuracy at its cheapest (≈ 1e-7) reached at a tenth of its
    # cost; at the tightest tolerance still cheaper than dopri5 there, and as accurate (to the reference's
    # resolution)
    assert (sd["error"] <= sd["tol"]).all()
    assert sd[sd.error < 1e-7]["rhs_evals"].min() * 10 < dop["rhs_evals"].min()
    tight = sd.sort_values("tol").iloc[0]
    dtight = dop[dop.tol == tight["tol"]].iloc[0]
    assert tight["rhs_evals"] < dtight["rhs_evals"]
    assert tight["error"] <= max(dtight["error"], 10 * tight["reference_check"], 1e-12)


def test_radau5_reaches_every_error_scipys_radau_reaches_and_costs_a_fraction_of_sdirk4(table):
    # the stiff scene: every error level scipy's Radau IIA reaches (resolved down to ten times the reference's
    # own) radau5 reaches too, within tol (its cost against scipy's is measured in benchmarks/, not timed here); at
    # its tightest tolerance it is as accurate as sdirk4 at its own for a third of the right-hand sides
    st = table[(table.scene == "stiff") & (table.status == "ok")]
    ours = st[st.integrator == "radau5"]
    assert len(ours) >= 3 and (ours["error"] <= ours["tol"]).all()
    for _, row in st[st.integrator == "scipy-Radau"].iterrows():
        assert (ours["error"] <= max(row["error"], 10 * row["reference_check"])).any(), row.to_dict()
    sd = st[st.integrator == "sdirk4"].sort_values("tol").iloc[0]
    rad = ours.sort_values("tol").iloc[0]
    assert rad["error"] <= max(sd["error"], 10 * rad["reference_check"]) and 3 * rad["rhs_evals"] < sd["rhs_evals"]


def test_path_error_measures_the_largest_relative_deviation():
    scene = SCENES[0]
    bm = scene.models[0]
    model, path = bm.build(), scene.path()
    start = scene.start(bm, model)
    ref = simulate(model, path, start, tol=1e-10)
    assert path_error(ref, ref) == 0.0
    res = simulate(model, path, start, tol=1e-10)
    shift = 1e-3 * np.abs(ref.stress).max()
    res.__dict__["_stress"] = ref.stress.copy()
    res.__dict__["_stress"][50, 1] += shift
    assert math.isclose(path_error(res, ref), 1e-3 * np.abs(ref.stress).max()
                        / np.linalg.norm(ref.stress, axis=1).max(), rel_tol=1e-9)


def test_cli_writes_csv_and_plot(cli, tmp_path):
    csv = tmp_path / "bench.csv"
    png = tmp_path / "wp.png"
    code, _, err = cli("bench", "--quick", "--scene", "oedometer", "--integrator", "dopri5", "--integrator",
                         "euler", "--csv", csv, "--plot", png)
    assert code == 0, err
    df = pd.read_csv(csv)
    assert list(df.columns[:8]) == SPEC_COLUMNS
    assert set(df.integrator) == {"dopri5", "euler"} and set(df.scene) == {"oedometer"}
    assert png.stat().st_size > 10_000
    assert "warm-up" in err


def test_cli_rejects_unknown_scene(cli):
    code, _, err = cli("bench", "--scene", "nope")
    assert code == 2 and err.startswith("Error:") and "nope" in err
