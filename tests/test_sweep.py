"""Sweeps: a point equals the single run bit for bit (in process, local processes, Dask), failed points are recorded,
bad grid/random specifications are one-line errors, the table layout; response envelopes against closed forms."""
import io
import json
import math

import numpy as np
import pandas as pd
import pytest
from cases import DERANDOMIZE
from hypothesis import given, settings
from hypothesis import strategies as st

import gshlab
from gshlab.engine.result import BASE_COLUMNS
from gshlab.studies.grid import expand
from gshlab.studies.sweep import sweep
from gshlab.tensor import SQRT2, axisym
from gshlab.tests_lab.envelope import direction, run_envelope

ELASTIC = ("--model", "elastic", "--material", "reference-elastic")


def one_error_line(stderr: str) -> bool:
    lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
    return len(lines) == 1 and lines[0].startswith("Error:") and "Traceback" not in stderr


def numeric_equal(a: pd.DataFrame, b: pd.DataFrame) -> bool:
    """Every column of the single run ``b`` in the sweep rows ``a``, equal bit for bit (strings equal)."""
    a = a.reset_index(drop=True)
    for c in b.columns:
        x, y = a[c].to_numpy(), b[c].to_numpy()
        if x.dtype.kind in "fi" or y.dtype.kind in "fi":
            if not np.array_equal(x.astype(float), y.astype(float)):  # exact, no tolerance
                return False
        elif list(x) != list(y):
            return False
    return True


def rows_of(frame, **keys):
    sel = np.ones(len(frame), bool)
    for k, v in keys.items():
        sel &= frame[k].to_numpy() == v
    return frame[sel]


# ------------------------------------------------------------------------------------------------ bit for bit
def test_sweep_point_equals_single_run_bit_for_bit_in_process():
    res = sweep("triaxial", grid={"p0": [50, 200], "hs": [1000, 5800]}, model="vw,kolymbas", axial_strain=0.05,
                points=20)
    assert res.metadata["points"] == 4 and res.metadata["runs"] == 8
    for p0 in (50.0, 200.0):
        for hs in (1000.0, 5800.0):
            single = gshlab.triaxial(model="vw,kolymbas", p0=p0, axial_strain=0.05, points=20, params={"hs": hs})
            got = rows_of(res.frame, p0=p0, hs=hs)
            assert len(got) == len(single)
            assert numeric_equal(got, single), (p0, hs)
    # and a different point is really different (the comparison can fail)
    other = gshlab.triaxial(model="vw,kolymbas", p0=50.0, axial_strain=0.05, points=20, params={"hs": 1000.0})
    assert not numeric_equal(rows_of(res.frame, p0=200.0, hs=1000.0), other)


@pytest.mark.parametrize("start_seconds, where", [(1e9, "this process: shorter than starting 2 worker processes"),
                                                  (0.0, "2 local processes")])
def test_a_sweep_left_to_the_cores_starts_workers_only_where_they_pay(monkeypatch, start_seconds, where):
    """Without jobs, a sweep runs on the cores, unless its points after the first, at the first one's pace, would take
    less than starting the workers does: then in this process, and ``where`` says why. The numbers are the same."""
    from gshlab.studies import sweep as sw

    monkeypatch.setattr(sw, "default_jobs", lambda: 2)
    monkeypatch.setattr(sw, "WORKERS_START_SECONDS", start_seconds)
    grid = {"p0": [50.0, 100.0, 200.0]}
    res = sweep("triaxial", grid=grid, model="vw", axial_strain=0.01, points=5, jobs=None)
    assert res.metadata["where"] == where and res.metadata["jobs"] == 2
    alone = sweep("triaxial", grid=grid, model="vw", axial_strain=0.01, points=5, jobs=1)
    assert numeric_equal(res.frame, alone.frame) and res.metadata["status"]["ok"] == 3


def test_a_sweep_with_its_jobs_given_starts_them_however_short():
    res = sweep("triaxial", grid={"p0": [50.0, 100.0]}, model="vw", axial_strain=0.01, points=5, jobs=2)
    assert res.metadata["where"] == "2 local processes"


def test_sweep_in_local_processes_equals_single_runs_bit_for_bit():
    res = sweep("cyclic", grid={"e0": [0.65, 0.75]}, random={"amplitude": (5e-5, 2e-4)}, samples=2, seed=3,
                model="vw", igs=True, cycles=2, jobs=2, batch=1)
    assert res.metadata["where"] == "2 local processes"
    assert res.metadata["status"]["ok"] == 4
    for point in range(4):
        g = res.frame[res.frame["point"] == point]
        e0, amp = float(g["e0"].iloc[0]), float(g["amplitude"].iloc[0])
        single = gshlab.cyclic(model="vw", igs=True, cycles=2, e0=e0, amplitude=amp)
        assert numeric_equal(g, single), point
    # the environment of every worker was checked against this process's
    assert res.metadata["workers"] and all(w["kernels"] == res.metadata["environment"]["kernels"]
                                           for w in res.metadata["workers"])


def test_sweep_on_a_dask_local_cluster_equals_single_runs_bit_for_bit():
    distributed = pytest.importorskip("distributed")
    import logging

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=logging.ERROR) as cluster:
        res = sweep("triaxial", grid={"p0": [80, 160], "drained": [True, False]}, model="vw", axial_strain=0.05,
                    points=25, scheduler=cluster.scheduler_address, batch=1)
    assert res.metadata["where"].startswith("dask")
    assert res.metadata["status"]["ok"] == 4
    for p0 in (80.0, 160.0):
        for drained in (True, False):
            single = gshlab.triaxial(model="vw", p0=p0, drained=drained, axial_strain=0.05, points=25)
            assert numeric_equal(rows_of(res.frame, p0=p0, drained=drained)[single.columns], single)


def test_cli_sweep_csv_equals_the_single_run_csv(cli, tmp_path):
    sw, single = tmp_path / "sweep.csv", tmp_path / "single.csv"
    code, out, err = cli("sweep", "triaxial", *ELASTIC, "--undrained", "--axial-strain", "0.01", "--points", "7",
                         "--grid", "p0=50,150", "--grid", "nu=0.2,0.3", "--jobs", "1", "--csv", sw, "-q")
    assert code == 0, err
    code, _, err = cli("triaxial", *ELASTIC, "--undrained", "--axial-strain", "0.01", "--points", "7", "--p0", "150",
                       "--param", "nu=0.3", "--csv", single)
    assert code == 0, err
    a, b = pd.read_csv(sw, dtype=str), pd.read_csv(single, dtype=str)
    got = a[(a["p0"] == "150") & (a["nu"] == "0.3")]
    assert len(got) == len(b) and (got[b.columns].to_numpy() == b.to_numpy()).all()  # the same text


# ------------------------------------------------------------------------------------------------ layout
def test_table_layout_keys_first_then_spec_columns_then_status(cli, tmp_path):
    csv, summary, meta = tmp_path / "s.csv", tmp_path / "sum.csv", tmp_path / "s.json"
    code, out, err = cli("sweep", "triaxial", *ELASTIC, "--points", "5", "--grid", "axial-strain=0.01,0.02",
                         "--grid", "E=5e4,1e5", "-j", "1", "--csv", csv, "--summary", summary, "--json", meta,
                         "--plot", tmp_path / "s.png")
    assert code == 0, err
    df = pd.read_csv(csv)
    assert list(df.columns[:3]) == ["axial_strain", "E", "point"]
    assert list(df.columns[3:3 + len(BASE_COLUMNS)]) == BASE_COLUMNS
    assert df.columns[-1] == "status" and set(df["status"]) == {"ok"}
    assert not df.isna().any().any()
    assert sorted(df["point"].unique()) == [0, 1, 2, 3]
    # the first key varies slowest
    firsts = df.groupby("point")[["axial_strain", "E"]].first()
    assert firsts.to_numpy().tolist() == [[0.01, 5e4], [0.01, 1e5], [0.02, 5e4], [0.02, 1e5]]
    s = pd.read_csv(summary)
    assert len(s) == 4 and {"q_max", "q_end", "p_end", "e_end", "status", "steps"} <= set(s.columns)
    # drained elastic triaxial: q_max = E · axial strain (the closed form, through the whole chain)
    assert np.allclose(s["q_max"], s["E"] * s["axial_strain"], rtol=1e-9)
    assert (tmp_path / "s.errors.csv").exists() and len(pd.read_csv(tmp_path / "s.errors.csv")) == 0
    assert (tmp_path / "s.png").stat().st_size > 10_000
    import json

    m = json.loads(meta.read_text())
    assert m["points"] == 4 and m["status"]["ok"] == 4 and [k["key"] for k in m["keys"]] == ["axial_strain", "E"]


def test_drained_and_undrained_points_share_one_table_without_nan(cli, tmp_path):
    csv = tmp_path / "s.csv"
    code, _, err = cli("sweep", "triaxial", *ELASTIC, "--axial-strain", "0.01", "--points", "4", "--grid",
                       "drained=true,false", "-j", "1", "-q", "--csv", csv)
    assert code == 0, err
    df = pd.read_csv(csv)
    assert not df.isna().any().any()
    # u_pore is only produced by undrained runs; a drained test has none by definition (0)
    assert (df.loc[df["drained"], "u_pore"] == 0).all()
    und = df[~df["drained"]]
    assert np.allclose(und["u_pore"], und["q"] / 3.0, rtol=1e-9, atol=1e-9)  # elasticity: u = q/3


def test_failed_points_are_recorded_and_the_sweep_goes_on(cli, tmp_path):
    csv = tmp_path / "s.csv"
    # e0 = 5 lies above e_i of Karlsruhe sand (bad input for that point); max_steps = 3 cannot finish (failure)
    code, out, err = cli("sweep", "triaxial", "--model", "vw", "--axial-strain", "0.02", "--points", "10",
                         "--grid", "e0=0.7,5", "--grid", "max-steps=3,200000", "-j", "1", "-q", "--csv", csv)
    assert code == 0, err
    assert "could not run" in out
    df = pd.read_csv(csv)
    errors = pd.read_csv(tmp_path / "s.errors.csv")
    assert set(errors["status"]) == {"error", "failed"}
    bad = errors[errors["status"] == "error"]
    assert set(bad["e0"]) == {5.0} and len(bad) == 2 and bad["message"].str.contains("e_d, e_i").all()
    fail = errors[errors["status"] == "failed"]
    assert fail[["e0", "max_steps"]].to_numpy().tolist() == [[0.7, 3]]
    assert fail["reason"].iloc[0] == "max_steps"
    # the partial curve of the failed point is kept and marked; the good point is complete
    assert set(df.loc[df["max_steps"] == 3, "status"]) == {"failed"}
    good = df[(df["max_steps"] == 200000)]
    assert set(good["status"]) == {"ok"} and len(good) == 11
    assert set(df["e0"]) == {0.7}


def test_a_sweep_where_nothing_runs_exits_1(cli, tmp_path):
    code, out, err = cli("sweep", "triaxial", "--model", "vw", "--grid", "e0=4,5", "-j", "1", "-q")
    assert code == 1 and "no point" in err


@pytest.mark.parametrize("args", [
    ("--grid", "p0"),
    ("--grid", "p0="),
    ("--grid", "p0=50,,100"),
    ("--grid", "=1,2"),
    ("--grid", "nosuch=1,2"),
    ("--grid", "p0=a,b"),
    ("--grid", "nu=0.2,0.7"),  # outside the admissible range of nu
    ("--grid", "E=-5"),
    ("--grid", "vw.hs=1000"),  # model not part of the run
    ("--grid", "elastic.hs=1000"),
    ("--grid", "model=vw,elastic"),
    ("--grid", "p0=50,100", "--grid", "p0=200"),
    ("--grid", "p0=50,100", "--p0", "80"),
    ("--grid", "drained=maybe"),
    ("--grid", "points=2.5"),
    ("--random", "p0=10"),
    ("--random", "p0=100:50", "--samples", "3"),
    ("--random", "p0=10:100"),
    ("--random", "p0=10:100:sqrt", "--samples", "3"),
    ("--random", "p0=-1:100:log", "--samples", "3"),
    ("--random", "material=a:b", "--samples", "3"),
    ("--random", "drained=0:1", "--samples", "3"),
    ("--grid", "p0=50", "--samples", "3"),
    ("--random", "p0=10:100", "--samples", "0"),
    ("--grid", "p0=50,100", "--jobs", "0"),
    ("--grid", "p0=50,100", "--batch", "0"),
    ("--grid", "p0=50,100", "--csv", "no/such/folder/s.csv"),
    (),
])
def test_bad_sweep_specifications_are_one_error_line_exit_2(cli, args):
    code, out, err = cli("sweep", "triaxial", *ELASTIC, "-q", *args)
    assert code == 2, (args, code, out, err)
    assert one_error_line(err), err


def test_without_dask_the_scheduler_option_is_one_error_line(cli, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "distributed", None)  # as if dask.distributed were not installed
    code, _, err = cli("sweep", "triaxial", *ELASTIC, "-q", "--grid", "p0=50,100", "--scheduler", "local")
    assert code == 2 and one_error_line(err) and 'pip install ".[dask]"' in err  # as the README installs it


def test_parquet_output_needs_pyarrow(cli, tmp_path):
    import importlib.util

    code, _, err = cli("sweep", "triaxial", *ELASTIC, "-q", "-j", "1", "--points", "3", "--axial-strain", "0.001",
                       "--grid", "p0=50,100", "--csv", tmp_path / "s.parquet")
    if importlib.util.find_spec("pyarrow") is None:
        assert code == 2 and one_error_line(err) and "pyarrow" in err
    else:
        assert code == 0 and len(pd.read_parquet(tmp_path / "s.parquet")) == 8


def test_oedometer_sweep_over_the_start_pair(cli, tmp_path):
    csv = tmp_path / "o.csv"
    code, _, err = cli("sweep", "oedometer", *ELASTIC, "-q", "-j", "1", "--sigma-max", "400", "--points", "5",
                       "--grid", "sigma0=100/50,200/100", "--csv", csv)
    assert code == 0, err
    df = pd.read_csv(csv)
    assert set(df["sigma0"]) == {"100/50", "200/100"}  # as written
    code, _, err = cli("sweep", "oedometer", *ELASTIC, "-q", "--grid", "sigma0=100/50,100")
    assert code == 2 and one_error_line(err) and "A/R" in err
    first = df.groupby("point").first()
    assert first[["sig_a", "sig_r"]].to_numpy().tolist() == [[100.0, 50.0], [200.0, 100.0]]
    # linear elasticity, zero lateral strain: Δσ_r = ν/(1−ν) Δσ_a
    last = df.groupby("point").last()
    assert np.allclose(last["sig_r"] - first["sig_r"], (last["sig_a"] - first["sig_a"]) / 3.0, rtol=1e-8)


def test_a_lost_batch_and_a_foreign_worker_become_error_rows_not_a_crash():
    from gshlab.studies.sweep import Batch, Progress, _accept, execute_local, pack, worker_environment

    bad = Batch("nosuchtest", {"model": "vw"}, [], [(0, ()), (1, ())])  # raises inside the worker process
    packs, _ = execute_local([bad], 1, Progress(2, 1, enabled=False))
    assert [e["point"] for e in packs[0].errors] == [0, 1]
    assert all(e["status"] == "error" and "worker process failed" in e["message"] for e in packs[0].errors)
    foreign = dict(worker_environment(), kernels="0000000000000000", host="elsewhere")
    refused = _accept({"env": foreign, "packed": pack([])}, bad, worker_environment())
    assert len(refused.errors) == 2 and "different environment: kernels" in refused.errors[0]["message"]


def test_unknown_sweep_test_is_exit_2(cli):
    code, _, err = cli("sweep", "nosuchtest", "--grid", "p0=1")
    assert code == 2 and one_error_line(err)


def test_random_samples_are_reproducible_within_range_and_crossed_with_the_grid():
    a = sweep("envelope", grid={"p0": [50, 100]}, random={"e0": (0.6, 0.8), "vw.hs": (100.0, 10000.0, "log")},
              samples=5, seed=7, model="vw", directions=8)
    b = sweep("envelope", grid={"p0": [50, 100]}, random={"e0": (0.6, 0.8), "vw.hs": (100.0, 10000.0, "log")},
              samples=5, seed=7, model="vw", directions=8)
    c = sweep("envelope", grid={"p0": [50, 100]}, random={"e0": (0.6, 0.8), "vw.hs": (100.0, 10000.0, "log")},
              samples=5, seed=8, model="vw", directions=8)
    s = a.summary
    assert len(s) == 10 and s[["p0", "e0", "vw.hs"]].equals(b.summary[["p0", "e0", "vw.hs"]])
    assert not np.array_equal(s["e0"], c.summary["e0"])
    assert s["e0"].between(0.6, 0.8).all() and s["vw.hs"].between(100.0, 10000.0).all()
    # every grid value carries the same samples
    assert np.array_equal(s.loc[s["p0"] == 50, "e0"], s.loc[s["p0"] == 100, "e0"])
    # log-uniform: the logarithms spread evenly, so their mean is near the middle of the log range (5 samples: loose)
    assert abs(np.log10(s["vw.hs"]).mean() - 3.0) < 0.8


def test_integer_options_are_sampled_as_integers():
    res = sweep("envelope", random={"directions": (4, 9)}, samples=12, seed=1, model="elastic",
                material="reference-elastic")
    d = res.summary["directions"].to_numpy()
    assert d.dtype.kind == "i" and d.min() >= 4 and d.max() <= 9
    counts = res.frame.groupby("point").size().to_numpy()
    assert np.array_equal(counts, d)  # each point really used its number of directions


def test_the_python_api_works_as_the_first_import_of_a_fresh_interpreter():
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    code = ("import gshlab; r = gshlab.sweep('envelope', grid={'p0': [50.0, 80.0]}, model='elastic', "
            "material='reference-elastic', directions=4); print(len(r.frame))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root,
                         env={**os.environ, "PYTHONPATH": str(root)})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "8"


def test_audit_warnings_are_those_of_the_single_run_and_no_audit_keeps_the_curves():
    opts = dict(model="gsh", axial_strain=0.05, points=40, rate=1.0)  # fast: the left-out viscous stress matters
    res = sweep("triaxial", grid={"p0": [100.0]}, **opts)
    single = gshlab.triaxial(p0=100.0, **opts)
    assert single.attrs["gshlab"]["warnings"], "this case is chosen because the audit warns"
    assert res.summary["warnings"].iloc[0] == " | ".join(single.attrs["gshlab"]["warnings"])
    quick = sweep("triaxial", grid={"p0": [100.0]}, audit=False, **opts)
    assert quick.summary["warnings"].iloc[0] == "" and quick.metadata["audit"] is False
    assert numeric_equal(quick.frame, single)


def test_without_numbers_the_tables_are_the_same_and_the_summary_says_status_and_cost():
    opts = dict(model="vw,gsh", grid={"p0": [50.0, 200.0]}, points=30)
    full, bare = sweep("triaxial", **opts), sweep("triaxial", numbers=False, **opts)
    assert full.metadata["numbers"] is True and bare.metadata["numbers"] is False
    assert numeric_equal(full.frame, bare.frame) and (full.frame["model"] == bare.frame["model"]).all()
    kept = ["p0", "point", "model", "status", "reason", "steps", "rhs_evals", "error_estimate", "warnings"]
    assert set(bare.summary.columns) == set(kept) | {"seconds"}  # (seconds: each run's own time, not compared)
    assert (full.summary[kept].astype(str).to_numpy() == bare.summary[kept].astype(str).to_numpy()).all()
    assert {"q_max", "phi_peak_deg", "E50"} <= set(full.summary.columns)
    assert not {"q_max", "phi_peak_deg", "E50"} & set(bare.summary.columns)


def test_without_numbers_runs_keep_no_solution_but_where_the_void_ratio_check_locates_on_one(monkeypatch):
    import gshlab.tests_lab.common as common

    kept = []
    simulate = common.simulate
    monkeypatch.setattr(common, "simulate", lambda *a, **k: kept.append(k["keep_solution"]) or simulate(*a, **k))
    sweep("triaxial", model="vw", grid={"p0": [50.0, 100.0]}, points=20, numbers=False)
    assert kept == [False, False]  # vw has density bounds of its own: nothing located on its solution
    # GSH on the seed-elastic karlsruhe set leaves the sand's range below 1 MPa (tests/test_presets.py): the
    # crossing is located on the solution with or without the numbers, the warning the same
    opts = dict(model="gsh", material="karlsruhe", grid={"sigma_max": [1000.0]})
    kept.clear()
    bare, full = sweep("oedometer", numbers=False, **opts), sweep("oedometer", **opts)
    assert kept == [True, True]
    (w,) = bare.summary["warnings"]
    assert "void ratio leaves the range" in w and "at eps_a = " in w and w == full.summary["warnings"].iloc[0]


def test_the_command_line_locates_numbers_where_an_output_shows_them(cli, tmp_path):
    base = ("sweep", "triaxial", "--model", "vw", "--grid", "p0=50,100", "--points", "20", "-q", "--jobs", "1")
    for extra, numbers in (((), False), (("--summary", tmp_path / "s.csv"), True),
                           (("--summary", tmp_path / "n.csv", "--no-numbers"), False),
                           (("--numbers",), True)):
        code, _, err = cli(*base, "--json", tmp_path / "m.json", *extra)
        assert code == 0, err
        assert json.loads((tmp_path / "m.json").read_text())["numbers"] is numbers, extra
    assert "q_max" in pd.read_csv(tmp_path / "s.csv").columns
    assert "q_max" not in pd.read_csv(tmp_path / "n.csv").columns


def test_expand_orders_points_first_key_slowest():
    from gshlab.studies.grid import Axis

    axes = [Axis("a", "option", "a", values=(1, 2)), Axis("b", "option", "b", values=("x", "y", "z"))]
    assert expand(axes) == [(1, "x"), (1, "y"), (1, "z"), (2, "x"), (2, "y"), (2, "z")]


def test_cyclic_sweep_writes_per_cycle_metrics_with_keys(cli, tmp_path):
    table = tmp_path / "cycles.csv"
    code, _, err = cli("sweep", "cyclic", *ELASTIC, "--cycles", "3", "--grid", "amplitude=1e-4,2e-4", "-j", "1", "-q",
                       "--table", table)
    assert code == 0, err
    t = pd.read_csv(table)
    assert len(t) == 6 and list(t.columns[:2]) == ["amplitude", "point"]
    # linear elasticity, undrained: the secant Young's modulus of every cycle is 3G (ν_u = 1/2): E/(1+ν)·3/2
    G = 1e5 / (2 * 1.25)
    assert np.allclose(t["E_sec"], 3 * G, rtol=1e-6)


# ------------------------------------------------------------------------------------------------ envelopes
def elastic_matrix(E=1e5, nu=0.25):
    K, G = E / (3 * (1 - 2 * nu)), E / (2 * (1 + nu))
    lam = K - 2 * G / 3
    return np.array([[lam + 2 * G, SQRT2 * lam], [SQRT2 * lam, 2 * lam + 2 * G]]), K, G


def test_elastic_envelope_is_the_closed_form_ellipse():
    run = run_envelope(model="elastic", material="reference-elastic", sig_a0=150.0, sig_r0=80.0, directions=36)
    df = run.frame()
    A, K, G = elastic_matrix()
    a = np.radians(df["alpha_deg"].to_numpy())
    expect = (A @ np.vstack([np.cos(a), np.sin(a)])).T
    got = df[["rendulic_x", "rendulic_y"]].to_numpy()
    assert np.allclose(got, expect, rtol=0, atol=1e-9 * 3 * K)
    # the ellipse's semi-axes: 3K along the hydrostatic axis, 2G across it (eigenvalues of the map fitted to the points)
    X = np.vstack([np.cos(a), np.sin(a)]).T
    M = np.linalg.lstsq(X, got, rcond=None)[0].T
    assert np.allclose(np.linalg.eigvalsh(M), [2 * G, 3 * K], rtol=1e-9)
    r = df["response"].to_numpy()
    assert r.min() >= 2 * G * (1 - 1e-12) and r.max() <= 3 * K * (1 + 1e-12)
    iso = run_envelope(model="elastic", material="reference-elastic", p0=100.0, directions=4)
    hyd = direction(math.atan(SQRT2))  # D ∝ I: the hydrostatic direction answers with 3K D
    assert np.allclose(iso.envelopes[0].model.rates(iso.envelopes[0].sigma, 0.7, hyd)[0], 3 * K * hyd)


def test_envelope_columns_and_dp_dq_consistency():
    df = gshlab.envelope(model="vw,kolymbas", sig_a0=180.0, sig_r0=100.0, directions=24)
    assert list(df.columns[:4]) == ["model", "alpha_deg", "deps_a", "deps_r"]
    assert np.allclose(df["deps_a"] ** 2 + 2 * df["deps_r"] ** 2, 1.0)  # unit strain rates
    assert np.allclose(df["dp"], (df["dsig_a"] + 2 * df["dsig_r"]) / 3)
    assert np.allclose(df["dq"], df["dsig_a"] - df["dsig_r"])
    assert np.allclose(df["response"], np.hypot(df["rendulic_x"], df["rendulic_y"]))  # no shear components
    assert set(df["model"]) == {"vw", "kolymbas"} and len(df) == 48


states = st.tuples(st.floats(20.0, 400.0), st.floats(-0.5, 1.0))  # p [kPa], η-like ratio q/p


@settings(max_examples=25, deadline=None, derandomize=DERANDOMIZE, database=None)
@given(s=states, which=st.sampled_from(["kolymbas", "vw"]))
def test_hypoplastic_envelope_is_an_ellipse_centred_on_the_nonlinear_term(s, which):
    """σ̇(α) = L:D(α) + N|D(α)|: opposite directions sum to 2N and differ by 2L:D (Gudehus' envelope)."""
    p, eta = s
    q = eta * p
    sa, sr = p + 2 * q / 3, p - q / 3
    run = run_envelope(model=which, sig_a0=sa, sig_r0=sr, directions=16)
    env = run.envelopes[0]
    m = env.model
    qstate = m.initial_state(axisym(sa, sr), env.e)
    H, lam, _, metric, _ = m.form(qstate, env.e, direction(0.3))
    r = env.rates
    for k in range(8):
        D = direction(math.radians(env.alpha_deg[k]))
        assert np.allclose(r[k] + r[k + 8], 2 * lam, rtol=1e-9, atol=1e-9 * np.abs(r).max())
        assert np.allclose(r[k] - r[k + 8], 2 * H @ D, rtol=1e-9, atol=1e-9 * np.abs(r).max())


def test_envelope_probe_agrees_with_a_small_strain_increment_through_the_engine():
    """Δσ/|Δε| of an engine run over a strain increment along D(α) tends to the probe σ̇(α) at first order in |Δε|."""
    from gshlab.engine.driver import simulate
    from gshlab.engine.path import Control, Path, Segment, Start
    from gshlab.tests_lab.common import build_model

    m = build_model("vw")
    run = run_envelope(model="vw", sig_a0=150.0, sig_r0=100.0, directions=8)
    env = run.envelopes[0]
    scale = np.abs(env.rates).max()

    def secant(D, d):
        seg = Segment([Control("eps_a", "by", D[0] * d), Control("eps_r", "by", D[1] * d)], duration=1.0, points=1)
        res = simulate(m, Path([seg]), Start.axisymmetric(150.0, 100.0, env.e), tol=1e-10)
        return (res.stress[-1] - res.stress[0]) / d

    for k, a in enumerate(env.alpha_deg):
        D = direction(math.radians(a))
        e1 = np.abs(secant(D, 1e-7) - env.rates[k]).max() / scale
        e2 = np.abs(secant(D, 1e-8) - env.rates[k]).max() / scale
        assert e2 < 1e-5, a
        assert 5.0 < e1 / e2 < 20.0, (a, e1, e2)  # first order: ten times smaller for a ten times smaller step


def test_envelope_sweep_preset_equals_the_single_probe_and_plots(cli, tmp_path):
    csv, png = tmp_path / "e.csv", tmp_path / "e.png"
    code, _, err = cli("sweep", "envelope", "--model", "vw,kolymbas", "--sig-r0", "100", "--grid",
                       "sig-a0=100,200", "--directions", "12", "-j", "1", "-q", "--csv", csv, "--plot", png)
    assert code == 0, err
    df = pd.read_csv(csv)
    single = gshlab.envelope(model="vw,kolymbas", sig_a0=200.0, sig_r0=100.0, directions=12)
    got = df[df["sig_a0"] == 200].reset_index(drop=True)
    assert np.allclose(got[single.columns[1:]].to_numpy(float), single[single.columns[1:]].to_numpy(float),
                       rtol=1e-9, atol=0)  # the CSV keeps 10 digits
    assert png.stat().st_size > 10_000


def test_envelope_command_default_is_the_soil_models(cli, tmp_path):
    code, out, err = cli("envelope", "--csv", "-", "--directions", "8")
    assert code == 0, err
    df = pd.read_csv(io.StringIO(out))
    assert list(dict.fromkeys(df["model"])) == ["gsh", "vw", "kolymbas"]
    assert set(df["e"]) == {0.7}  # one start for all of them (karlsruhe carries every soil model)
    code, _, err = cli("envelope", "--directions", "2")
    assert code == 2 and one_error_line(err)


def test_a_sweep_figure_without_numbers_says_why_its_headline_panel_is_empty():
    from gshlab.studies.figures import sweep_figure

    res = sweep("triaxial", model="vw", grid={"p0": [50.0, 100.0]}, points=20, numbers=False)
    fig = sweep_figure("triaxial", res.frame, res.summary, res.axes, res.metadata)
    texts = [t.get_text() for a in fig.axes for t in a.texts]
    assert any("q_max against p0: not made" in t and "--no-numbers" in t for t in texts), texts
    full = sweep("triaxial", model="vw", grid={"p0": [50.0, 100.0]}, points=20)
    fig = sweep_figure("triaxial", full.frame, full.summary, full.axes, full.metadata)
    assert not any("not made" in t.get_text() for a in fig.axes for t in a.texts)


def test_a_worker_s_batch_needs_no_pandas(tmp_path):
    """A worker runs its batch and packs its table as columns without importing pandas (0.2 s of its start-up);
    the sweep's process joins them into the same table as ever."""
    import subprocess
    import sys
    from pathlib import Path

    script = tmp_path / "batch.py"
    script.write_text("""
import sys
sys.modules["pandas"] = None  # any import of pandas fails
from gshlab.studies.sweep import Batch, _items, prepare, run_batch
lab, base, axes, points, _ = prepare("triaxial", {"model": "vw,gsh"}, _items({"p0": [50.0, 100.0]}, "grid"), [],
                                     None, 0, "api")
packed = run_batch(Batch(lab.name, base, axes, list(enumerate(points)), True, "api", "x", True))["packed"]
assert isinstance(packed.frame, dict) and not packed.errors and len(packed.summary) == 4, packed.errors
""")
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300,
                          env=dict(__import__("os").environ, PYTHONPATH=str(root)))
    assert done.returncode == 0, done.stderr
