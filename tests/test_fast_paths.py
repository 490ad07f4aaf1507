"""The short ways a run and a sweep point take give what the long ways give, to the last digit (and fail where the
long way fails): the start vector checked once, the segment's control arrays made once, the control's start pivot
in one kernel, a sweep's labels and axisymmetric columns made once per batch, the option tables of a lab test."""
import re

import numpy as np
import pytest

import gshlab
from gshlab.engine.control import control_pivot
from gshlab.engine.driver import build_problem, initial_vector, simulate
from gshlab.engine.linalg import lu_factor6
from gshlab.engine.path import Control, Path, Segment, Start
from gshlab.errors import InputError
from gshlab.studies.sweep import sweep
from gshlab.tensor import axisym_columns
from gshlab.tests_lab.common import Labels, build_model, model_specs
from gshlab.tests_lab.options import Option
from gshlab.tests_lab.triaxial import TRIAXIAL, run_triaxial, triaxial_path


def vw(**effects):
    return build_model(model_specs("vw", bool(effects.get("igs")))[0], "karlsruhe", {}, None)


# ------------------------------------------------------------------------------------------------ the run
def test_simulate_with_the_checked_start_vector_equals_simulate_without_it():
    m, path = vw(), triaxial_path(axial_strain=0.05, points=20)
    start = Start.isotropic(150.0, 0.65)
    a = simulate(m, path, start)
    b = simulate(m, path, start, y0=initial_vector(m, start))
    assert np.array_equal(a.y, b.y) and np.array_equal(a.t, b.t)
    assert np.array_equal(a.segment, b.segment) and a.segment.dtype == b.segment.dtype == np.int64
    assert np.array_equal(a.cycle, b.cycle) and a.stats.rhs_evals == b.stats.rhs_evals


def test_rows_of_several_segments_keep_their_segment_and_cycle():
    m = vw()
    segs = [Segment([Control("eps_a", "by", 0.002), Control("sig_r", "hold")], duration=200.0, points=4, cycle=1),
            Segment([Control("eps_a", "by", -0.001), Control("sig_r", "hold")], duration=100.0, points=3, cycle=2)]
    res = simulate(m, Path(segs), Start.isotropic(100.0, 0.65))
    assert list(res.segment) == [-1, 0, 0, 0, 0, 1, 1, 1]
    assert list(res.cycle) == [1, 1, 1, 1, 1, 2, 2, 2]
    assert np.allclose(res.t, [0, 50, 100, 150, 200, 200 + 100 / 3, 200 + 200 / 3, 300])
    assert res.y[-1, 0] == pytest.approx(0.001, rel=1e-9)  # the second segment starts where the first ended


def test_the_vw_start_is_refused_as_before_with_one_check():
    m, mi = vw(), vw(igs=True)
    cases = [(m, Start.isotropic(100.0, 2.0), "outside [e_d, e_i]"),
             (m, Start(np.array([100.0, 100.0, 100.0, 0.0, 0.0, np.inf]), 0.65), "finite"),
             (m, Start.isotropic(1e-9, 0.65), "below its floor"),
             (mi, Start.isotropic(100.0, 0.65, h0=np.array([1.0, 0, 0, 0, 0, 0])), "exceeds R"),
             (m, Start.isotropic(100.0, 0.65, h0=np.array([1e-5, 0, 0, 0, 0, 0])), "needs the effect igs")]
    for model, start, why in cases:
        with pytest.raises(InputError, match=re.escape(why)):
            initial_vector(model, start)
    assert initial_vector(mi, Start.isotropic(100.0, 0.65, h0=np.array([5e-5, 0, 0, 0, 0, 0])))[13] == 5e-5


def test_control_arrays_are_the_rows_and_a_to_target_follows_the_start():
    seg = Segment([Control("eps_a", "by", 0.01), Control("p", "to", 150.0)], duration=100.0, points=5)
    S, E, xdot, targets = seg.control_arrays()
    rows = seg.rows()
    assert np.array_equal(S, np.array([c[:6] for c, _ in rows])) and np.array_equal(E, [c[6:12] for c, _ in rows])
    assert xdot[0] == 0.01 / 100.0 and [k for k, _, _ in targets] == [k for k, (_, c) in enumerate(rows)
                                                                       if c.mode == "to"]
    m = vw()
    for p0 in (100.0, 120.0):
        y = initial_vector(m, Start.isotropic(p0, 0.65))
        prob = build_problem(m, seg, y)
        for k, _, _ in targets:
            assert prob.control.xdot[k] == pytest.approx((150.0 - p0) / 100.0, rel=1e-12)
    assert prob.control.S is not S and prob.control.xdot is not xdot  # each problem its own arrays
    seg.duration = 50.0  # a changed segment gets its own rates, and output times
    assert seg.control_arrays()[2][0] == 0.01 / 50.0
    assert np.array_equal(seg.output_times(), 50.0 * np.arange(1, 6) / 5)
    seg.points = 4
    assert np.array_equal(seg.output_times(), 50.0 * np.arange(1, 5) / 4)


def _pivot_numpy(model, cp, y, D):
    """The pivot as the driver computed it before the kernel (numpy)."""
    H = model.form(y[7:], y[6], D, cp.spin)[0]
    J = cp.S @ H + cp.E
    J = J / np.maximum(np.abs(J).max(axis=1, keepdims=True), 1e-300)
    return float(lu_factor6(J, np.empty((6, 6)), np.empty(6, dtype=np.int64)))


@pytest.mark.parametrize("name", ["vw", "gsh", "kolymbas"])
def test_the_start_pivot_kernel_is_the_numpy_formulation(name):
    m = build_model(model_specs(name, False)[0], None, {}, None)
    rng = np.random.default_rng(7)
    drained = Segment([Control("eps_a", "by", 0.01), Control("sig_r", "hold")], duration=100.0)
    undrained = Segment([Control("eps_a", "by", 0.01), Control("eps_v", "hold")], duration=100.0)
    for seg in (drained, undrained):
        for p0 in (30.0, 100.0, 400.0):
            y = initial_vector(m, Start.axisymmetric(p0 * (1 + rng.uniform(0, 0.5)), p0, 0.65 if name != "gsh"
                                                     else 0.7))
            cp = build_problem(m, seg, y).control
            D = rng.normal(size=6) * 1e-5
            got = float(control_pivot(cp, float(y[6]), y[7:].copy(), D))
            assert got == pytest.approx(_pivot_numpy(m, cp, y, D), rel=1e-12) and got > 0.0
    # all six stresses held on an elastic-plastic model is followable; a control that fixes nothing is singular
    y = initial_vector(m, Start.isotropic(100.0, 0.65 if name != "gsh" else 0.7))
    cp = build_problem(m, drained, y).control._replace(S=np.zeros((6, 6)), E=np.zeros((6, 6)))
    assert float(control_pivot(cp, float(y[6]), y[7:].copy(), np.zeros(6))) == 0.0


# ------------------------------------------------------------------------------------------------ a sweep's tables
def test_labels_are_the_object_column_of_one_value_per_run():
    a, b = Labels(("vw", "gsh"), (3, 2)), Labels(("vw",), (4,))
    assert len(a) == 5 and a.array().dtype == object and list(a.array()) == ["vw"] * 3 + ["gsh"] * 2
    j = Labels.joined([a, b])
    assert np.array_equal(j.array(), np.concatenate([np.full(3, "vw", object), np.full(2, "gsh", object),
                                                     np.full(4, "vw", object)]))
    assert len(Labels((), ()).array()) == 0


def test_a_lab_runs_columns_are_its_frame():
    run = run_triaxial(model="gsh,vw,vw+igs", axial_strain=0.02, points=10)
    cols, df = run.columns(), run.frame()
    assert list(cols) == list(df.columns)
    for c in df.columns:
        v = cols[c].array() if isinstance(cols[c], Labels) else cols[c]
        assert np.array_equal(v, df[c].to_numpy()) and v.dtype == df[c].to_numpy().dtype, c
    assert isinstance(cols["model"], Labels) and cols["model"].counts == tuple(len(r.t) for r in run.results)


def test_axisymmetric_columns_of_a_batch_are_each_runs_own():
    runs = [run_triaxial(model="vw,kolymbas", p0=p0, axial_strain=0.03, points=7 + k).results
            for k, p0 in enumerate((50.0, 300.0))]
    results = [r for rs in runs for r in rs]
    joined = axisym_columns(np.concatenate([r.stress for r in results]), np.concatenate([r.strain for r in results]))
    end = 0
    for r in results:
        own = axisym_columns(r.stress, r.strain)
        for c, v in own.items():
            assert np.array_equal(joined[c][end:end + len(r.t)], v), c
        end += len(r.t)


def test_a_sweep_of_two_models_equals_their_single_runs_labels_included():
    res = sweep("triaxial", grid={"p0": [50.0, 200.0]}, model="vw,kolymbas", axial_strain=0.05, points=13)
    for p0 in (50.0, 200.0):
        single = gshlab.triaxial(model="vw,kolymbas", p0=p0, axial_strain=0.05, points=13)
        got = res.frame[res.frame["p0"] == p0].reset_index(drop=True)
        for c in single.columns:
            assert np.array_equal(got[c].to_numpy(), single[c].to_numpy()), c
        assert got["model"].dtype == single["model"].dtype and set(got["status"]) == {"ok"}
    assert list(res.summary["model"]) == ["vw", "kolymbas"] * 2


def test_a_point_whose_input_is_bad_is_an_error_row_and_the_others_run():
    res = sweep("triaxial", grid={"e0": [0.3, 0.65]}, model="vw", axial_strain=0.02, points=5)
    assert res.metadata["status"]["error"] == 1 and res.metadata["status"]["ok"] == 1
    (row,) = res.errors.to_dict(orient="records")
    assert row["reason"] == "bad_input" and "outside [e_d, e_i]" in row["message"] and row["model"] == "vw"
    assert set(res.frame["e0"]) == {0.65}


# ------------------------------------------------------------------------------------------------ options
def test_a_variant_of_a_lab_test_binds_its_own_options():
    extra = Option("metrics", "path", None, "a table", metavar="PATH")
    v = TRIAXIAL.variant("triaxial-x", "with one more option", (extra,))
    assert v.bind({"metrics": "m.csv"})["metrics"] == "m.csv"
    with pytest.raises(InputError, match="unknown option metrics"):
        TRIAXIAL.bind({"metrics": "m.csv"})
    assert TRIAXIAL.bind({"sig_a0": 120.0, "sig_r0": 100.0})["sigma0"] == (120.0, 100.0)  # the halves of a pair
    with pytest.raises(InputError, match=r"is outside its range \(0, 100000\]"):
        TRIAXIAL.bind({"p0": 2e5})


def test_the_rows_mean_stress_is_the_mean_numpy_takes():
    # check_void_ratio reads p as (s1 + s2 + s3) / 3, the table's p column: the same numbers as numpy's mean
    rng = np.random.default_rng(3)
    for n in (1, 7, 101, 1000):
        s = rng.normal(size=(n, 6)) * 10 ** rng.uniform(-3, 5)
        assert np.array_equal((s[:, 0] + s[:, 1] + s[:, 2]) / 3.0, s[:, :3].mean(axis=1))


def test_a_batch_runs_without_the_cycle_collector_and_restores_it():
    import gc

    from gshlab.studies.sweep import _without_cyclic_gc

    assert gc.isenabled()
    with _without_cyclic_gc():
        assert not gc.isenabled()
    assert gc.isenabled()
    gc.disable()
    try:
        with _without_cyclic_gc():
            pass
        assert not gc.isenabled()  # as it was
    finally:
        gc.enable()
    with pytest.raises(ZeroDivisionError), _without_cyclic_gc():
        1 / 0
    assert gc.isenabled()


def test_a_refused_start_names_the_parameters_given_and_the_effects_choice_is_read_once():
    from gshlab.tests_lab.common import _is_auto

    with pytest.raises(InputError, match=r"outside \[e_d, e_i\].*\(with the parameters given: hs = 2 MPa\)"):
        gshlab.triaxial(model="vw", params={"hs": 2.0})
    with pytest.raises(InputError, match=r"outside \[e_d, e_i\] = \[[0-9.]+, [0-9.]+\] at p = 100 kPa$"):
        gshlab.triaxial(model="vw", e0=3.0)  # no parameters given: the message as the model says it
    assert _is_auto(("auto",)) and _is_auto(("auto", "igs")) and not _is_auto(("all",)) and not _is_auto(("igs",))
    assert _is_auto(["auto"])  # a list (unhashable) too
