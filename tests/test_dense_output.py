"""Output points come from the continuous extension of the controller's steps (issue 14: a run costs what its
accuracy needs, not what its output asks for): more points cost no more evaluations and are as accurate, the rows
honour the tolerance against a converged reference, a stop condition's row is the located state, and fixed-step
methods take exactly the steps asked for."""
import numpy as np
import pytest

from gshlab.studies.bench import SCENES, path_error
from gshlab.engine.driver import simulate
from gshlab.engine.path import Control, Path, Segment, Start
from gshlab.tests_lab.common import build_model
from gshlab.tests_lab.cyclic import cyclic_path
from gshlab.tests_lab.common import start_state
from gshlab.tests_lab.triaxial import triaxial_path


def _triaxial(points):
    return triaxial_path(drained=True, compression=True, axial_strain=0.2, points=points)


def _cycles(points_per_cycle):
    return cyclic_path(control="strain", drained=False, amplitude=1e-4, cycles=3, points_per_cycle=points_per_cycle)


CASES = [("vw", False, _triaxial, (50, 1000)), ("vw", True, _cycles, (4, 80)), ("gsh", False, _triaxial, (50, 1000))]


def rows_error(res, ref, every=1) -> float:
    """gshlab.studies.bench.path_error over every ``every``-th row of ``res`` (the rows it shares with ``ref``)."""
    out = 0.0
    for a, b in ((res.stress[::every], ref.stress), (res.strain[::every], ref.strain)):
        out = max(out, float(np.max(np.linalg.norm(a - b, axis=1)) / np.max(np.linalg.norm(b, axis=1))))
    return out


@pytest.mark.parametrize("name,igs,path_for,points", CASES)
@pytest.mark.parametrize("integrator", ["dopri5", "sdirk4", "radau5"])
def test_many_output_points_cost_no_more_and_are_as_accurate_at_the_shared_points(name, igs, path_for, points,
                                                                                  integrator):
    material = "karlsruhe-gshfit" if name == "gsh" else None  # the GSH set that shears to 20 %
    model = build_model(name + ("+igs" if igs else ""), material)
    start = start_state({"p0": 100.0}, model, material)
    few, many = points
    tol = 1e-6
    ref = simulate(model, path_for(few), start, tol=1e-12)  # dopri5, converged
    r_few = simulate(model, path_for(few), start, integrator=integrator, tol=tol)
    r_many = simulate(model, path_for(many), start, integrator=integrator, tol=tol)
    assert r_few.stopped is None and r_many.stopped is None
    every = many // few
    assert np.allclose(r_many.t[::every], ref.t, rtol=1e-12, atol=1e-15)  # the shared points
    assert r_many.stats.rhs_evals < 1.5 * r_few.stats.rhs_evals
    # the true error at the shared output points (not the estimate): the same, and within tol
    e_few, e_shared = rows_error(r_few, ref), rows_error(r_many, ref, every)
    assert e_few <= tol and e_shared <= tol
    assert abs(e_shared - e_few) <= 0.05 * e_few + 1e-13, (e_few, e_shared)


def _with_points(path, total):
    T = path.duration
    return Path([Segment(s.controls, s.duration, max(1, round(total * s.duration / T)), s.stops, s.spin, s.name,
                         s.cycle, s.steps) for s in path.segments], path.name)


@pytest.mark.parametrize("scene", ["triaxial", "oedometer", "stiff"])
@pytest.mark.parametrize("points", [50, 1000])
def test_output_rows_honour_the_tolerance_on_the_bench_scenes(scene, points):
    # tol is a target, not a bound: the rows inside a step carry the extension's error (order 4 for dopri5), which at
    # the few large steps of a smooth path exceeds the steps' own: measured worst 1.2 tol (oedometer, kolymbas,
    # dopri5, tol 1e-6; benchmarks/dense_output.py), the path error being relative to the largest |σ|, |ε| of the path
    sc = next(s for s in SCENES if s.name == scene)
    bm = sc.models[0]
    model = bm.build()
    start = sc.start(bm, model)
    path = _with_points(sc.path(), points)
    ref = simulate(model, path, start, integrator="dopri5", tol=1e-12)
    for integrator in ("dopri5", "sdirk4", "radau5"):
        for tol in (1e-4, 1e-6, 1e-8):
            res = simulate(model, path, start, integrator=integrator, tol=tol)
            assert res.stopped is None and len(res.t) == len(ref.t)
            assert path_error(res, ref) <= 1.5 * tol, (integrator, tol, path_error(res, ref))


@pytest.mark.parametrize("integrator", ["dopri5", "radau5"])
def test_a_stop_condition_row_is_the_located_state_and_the_rows_before_it_are_interpolated(integrator):
    model = build_model("vw")
    start = start_state({"p0": 100.0}, model, None)
    seg = Segment([Control("eps_a", "by", 0.2), Control("sig_r", "hold")], points=1000, stops=["q >= 150"])
    res = simulate(model, Path([seg]), start, integrator=integrator, tol=1e-8)
    df = res.frame()
    assert df.q.iloc[-1] == pytest.approx(150.0, rel=1e-9)
    assert (df.q.iloc[:-1] < 150.0).all() and np.all(np.diff(res.t) > 0.0)
    # the rows before the event lie on the output grid, the last one where q reached 150
    assert np.allclose(res.t[1:-1], np.arange(1, len(res.t) - 1) / 1000.0, rtol=1e-12)
    assert res.t[-2] < res.t[-1] <= res.t[-2] + 1e-3
    ref = simulate(model, Path([seg]), start, tol=1e-12)
    assert np.abs(res.stress - ref.stress).max() <= 1e-7 * np.abs(ref.stress).max()


def test_fixed_step_methods_take_exactly_the_steps_asked_for_whatever_the_points():
    model = build_model("vw")
    start = start_state({"p0": 100.0}, model, None)
    for integrator in ("rk4", "euler"):
        for steps, points in ((40, 100), (100, 7), (64, 64)):
            seg = Segment([Control("eps_a", "by", 0.05), Control("sig_r", "hold")], points=points, steps=steps)
            res = simulate(model, Path([seg]), start, integrator=integrator)
            assert res.stopped is None and res.stats.steps == steps and len(res.t) == points + 1
            assert np.allclose(res.t[1:], np.arange(1, points + 1) / points, rtol=1e-12)


def test_the_segment_end_is_a_real_step_so_segments_restart_from_an_integrated_state():
    # closed elastic loop: each segment ends on a step (not an interpolated row), so nothing is lost between them
    model = build_model("elastic", "reference-elastic")
    segs = [Segment([Control("eps_a", "by", 1e-3), Control("sig_r", "hold")], points=7),
            Segment([Control("eps_a", "by", -1e-3), Control("sig_r", "hold")], points=7)]
    res = simulate(model, Path(segs), Start.isotropic(100.0, 0.7), tol=1e-9)
    assert np.abs(res.stress[-1] - res.stress[0]).max() < 1e-9
    assert np.abs(res.strain[-1]).max() < 1e-15


@pytest.mark.parametrize("integrator", ["dopri5", "sdirk4", "radau5"])
def test_undrained_vw_reversals_crossing_the_isotropic_axis_keep_the_tolerance(integrator):
    # vw's rate form has a kink at an isotropic stress (its Lode-angle function F), which an undrained reversal
    # crosses mid-segment; the embedded estimates and the continuous extension miss it (steps across it: 10 tol for
    # dopri5 at tol 1e-6, 38 tol for sdirk4 at 1e-8), so a step that passes through it ends there
    model = build_model("vw")
    start = start_state({"p0": 100.0}, model, None)
    path = cyclic_path(control="strain", drained=False, amplitude=1e-4, cycles=5)
    ref = simulate(model, path, start, tol=1e-12)
    for tol in (1e-5, 1e-6, 1e-7, 1e-8):
        res = simulate(model, path, start, integrator=integrator, tol=tol)
        assert path_error(res, ref) <= 0.1 * tol, (tol, path_error(res, ref))


@pytest.mark.parametrize("name", ["gsh", "vw"])
def test_a_stop_placed_on_an_output_time_gives_one_row_there(name):
    # q rises 10 kPa per output interval and the stop is at 60 kPa: the sixth row is the located event (GSH's
    # stress is nonlinear in its state, so the root lies a little off the output time; no near-duplicate row)
    model = build_model(name, "karlsruhe")
    start = Start.isotropic(100.0, 0.7)
    seg = Segment([Control("sig_a", "by", 200.0), Control("sig_r", "hold")], points=20, stops=["q >= 60"])
    res = simulate(model, Path([seg]), start)
    df = res.frame()
    assert len(df) == 7 and df.q.iloc[-1] == pytest.approx(60.0, rel=1e-9)
    assert res.t[-1] == pytest.approx(0.3, rel=1e-5)
    # the prescribed q at the rows before: exact for vw (its stress is state), to the tolerance (default 1e-5 of
    # the path's stress, ≈ 160 kPa) for GSH's interpolated elastic strain
    assert np.allclose(df.q.iloc[1:-1], [10.0, 20.0, 30.0, 40.0, 50.0], rtol=0.0, atol=1e-5 * 160.0)
