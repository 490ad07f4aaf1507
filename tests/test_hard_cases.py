"""The hard cases (issue 7): each has its expected outcome asserted, not merely "did not crash".

A run either gives correct numbers or stops at a named physical limit with its data saved and finite; bad input is
refused before anything runs.
"""
import numpy as np
import pandas as pd
import pytest

import gshlab
from gshlab.engine.driver import simulate
from gshlab.engine.path import Control, Path, Segment, Start, repeat
from gshlab.errors import InputError
from gshlab.studies.audit_check import within_bounds
from gshlab.tests_lab.common import build_model


def finite(df) -> bool:
    return bool(np.isfinite(df.select_dtypes("number").to_numpy()).all())


def stop(df):
    return df.attrs["gshlab"].get("stopped", {})


# ------------------------------------------------------------------------------------------------ GSH
@pytest.mark.parametrize("effects", [None, ["elasticity"]])
def test_gsh_driven_beyond_its_coulomb_limit_under_stress_control_stops_there(effects):
    doc = {"model": "gsh", "material": "ham-river", "effects": effects, "start": {"p0": 100.0},
           "segment": [{"sig_a": {"by": 1000.0}, "sig_r": "hold", "points": 50}]}
    df = gshlab.run(doc)
    s = stop(df)
    assert s["kind"] == "limit" and s["reason"] in ("stability", "flow_surface")
    # the cone in triaxial compression: q/p = 3 sqrt(2/ξ)/(sqrt(6) ... ) = 1.341641 for ξ = 5/3 (PHYSICS §G3)
    assert df.eta.iloc[-1] == pytest.approx(1.341641, abs=2e-4)
    assert df.eta.max() <= 1.341641 + 1e-6
    assert finite(df) and (df.p > 0).all()


def test_gsh_undrained_shear_runs_into_the_energetic_instability():
    df = gshlab.triaxial(model="gsh", material="ham-river", drained=False, axial_strain=0.2)
    s = stop(df)
    assert s["reason"] == "stability" and s["kind"] == "limit"  # static liquefaction at seed level (§G6)
    last = df.iloc[-1]
    assert last.eta == pytest.approx(1.341641, abs=1e-3)  # on the Coulomb cone, where det M = 0
    assert last.Delta > 0 and finite(df) and (df.eps_v.abs() < 1e-12).all()


def test_gsh_unloading_to_zero_pressure_stops_at_delta_zero():
    doc = {"model": "gsh", "material": "ham-river", "start": {"p0": 100.0},
           "segment": [{"sig_a": {"by": -150.0}, "sig_r": {"by": -150.0}, "points": 30}]}
    df = gshlab.run(doc)
    assert stop(df)["reason"] == "delta"
    assert finite(df) and df.p.iloc[-1] < 1e-6 and (df.p >= -1e-9).all()


@pytest.mark.parametrize("sigma", [[-10.0, 50.0, 50.0, 0, 0, 0], [0.0, 0.0, 0.0, 0, 0, 0], [300.0, 1.0, 1.0, 0, 0, 0]])
def test_gsh_refuses_a_tensile_zero_or_outside_the_cone_start(sigma):
    m = build_model("gsh", "ham-river")
    with pytest.raises(InputError):
        simulate(m, Path([Segment([Control("eps_a", "by", 0.01), Control("sig_r", "hold")])]),
                 Start(np.array(sigma), 0.66))


def test_stiff_full_tg_gsh_explicit_methods_refine_or_fail_cleanly(cli, tmp_path):
    # dopri5 resolves the fast T_g relaxation by taking many small steps: correct, only costly; the default
    # integrator finds them held by stability and goes on with radau5, for less than half of that
    auto = gshlab.triaxial(model="gsh", axial_strain=0.02, points=20)
    full = gshlab.triaxial(model="gsh", axial_strain=0.02, points=20, effects="all")
    explicit = gshlab.triaxial(model="gsh", axial_strain=0.02, points=20, effects="all", integrator="dopri5")
    assert explicit.attrs["gshlab"]["rhs_evals"] > 10 * auto.attrs["gshlab"]["rhs_evals"]
    assert full.attrs["gshlab"]["integrator"] == "dopri5+radau5"
    assert 2 * full.attrs["gshlab"]["rhs_evals"] < explicit.attrs["gshlab"]["rhs_evals"]
    # what the audit says T_g dynamics would add, against what they add: the relative change of the stress path
    # (docs/effects.md; axisymmetric, |σ| = √(σ_a² + 2σ_r²)), within the audit's bounds on both sides
    estimate = auto.attrs["gshlab"]["dropped"]["gsh"]["tg_dynamic"]
    size = np.sqrt(auto.sig_a ** 2 + 2.0 * auto.sig_r ** 2).max()
    change = np.sqrt((full.sig_a - auto.sig_a) ** 2 + 2.0 * (full.sig_r - auto.sig_r) ** 2).max() / size
    assert within_bounds(estimate, change), (estimate, change)
    # a fixed-step explicit method with steps far beyond its stability limit fails cleanly: exit 1, no NaN, no
    # traceback, the partial data saved beside the untouched target file
    target = tmp_path / "stiff.csv"
    target.write_text("old\n")
    code, out, err = cli("triaxial", "--model", "gsh", "--effects", "all", "--integrator", "rk4", "--tol", "1e-2",
                         "--axial-strain", "0.02", "--points", "5", "--csv", target)
    assert code == 1 and "Traceback" not in err and "FAILED" in err
    assert target.read_text() == "old\n"
    part = pd.read_csv(tmp_path / "stiff.partial.csv")
    assert finite(part)


def test_purely_elastic_gsh_returns_to_its_start_stress_after_1000_closed_cycles():
    m = build_model("gsh", "ham-river", effects=["elasticity"])
    block = [Segment([Control("eps_a", "by", 1e-7), Control("sig_r", "hold")], points=1),
             Segment([Control("eps_a", "by", -2e-7), Control("sig_r", "hold")], points=1),
             Segment([Control("eps_a", "by", 1e-7), Control("sig_r", "hold")], points=1)]
    start = Start.axisymmetric(150.0, 100.0, 0.66)
    res = simulate(m, Path(repeat(block, 1000)), start, tol=1e-10)
    assert res.stopped is None
    sig = res.stress
    assert np.abs(sig[-1] - sig[0]).max() <= 1e-9 * np.abs(sig[0]).max()
    assert np.all(np.isfinite(sig)) and set(np.unique(res.cycle[1:])) == set(range(1, 1001))


# ------------------------------------------------------------------------------------------------ hypoplasticity
def test_loose_vw_under_large_undrained_cycles_stops_at_its_pressure_floor():
    df = gshlab.cyclic(model="vw", e0=0.9, amplitude=1e-3, cycles=30)
    s = stop(df)
    assert s["reason"] == "p_floor" and s["kind"] == "limit"
    assert df.p.iloc[-1] == pytest.approx(1.0, rel=1e-6)  # p_min = 1 kPa, located inside the step
    assert (df.p >= 1.0 - 1e-9).all() and finite(df)


def test_loose_vw_continues_on_the_low_pressure_substitute_without_tension():
    df = gshlab.cyclic(model="vw+lowp", e0=0.9, amplitude=1e-3, cycles=30)
    assert "stopped" not in df.attrs["gshlab"]
    assert (df.p >= 0.0).all() and df.p.iloc[-1] < 1e-3 and finite(df)  # liquefied, never tensile
    assert df.cycle.max() == 30


@pytest.mark.parametrize("e0", [0.45, 1.2])
def test_vw_refuses_a_start_outside_its_void_ratio_bounds(cli, e0):
    code, out, err = cli("triaxial", "--model", "vw", "--e0", e0)
    assert code == 2 and "outside [e_d, e_i]" in err and err.count("\n") == 1


def test_vw_stress_controlled_to_its_bound_surface_stops_at_the_flow_surface():
    df = gshlab.cyclic(model="vw", e0=0.9, control="stress", q_amplitude=40.0, cycles=3)
    s = stop(df)
    assert s["reason"] == "flow_surface" and s["kind"] == "limit"
    assert finite(df) and df.q.max() < 40.0


def test_very_small_amplitudes_and_many_cycles_with_intergranular_strain():
    df = gshlab.cyclic(model="vw+igs", amplitude=1e-7, cycles=1000, points_per_cycle=4)
    assert "stopped" not in df.attrs["gshlab"] and finite(df)
    # inside the elastic range of the intergranular strain (R = 1e-4) the loops barely drift
    assert abs(df.p.iloc[-1] - 100.0) < 0.01
    assert df.cycle.max() == 1000


def test_reversal_exactly_at_a_segment_boundary_closes_the_elastic_loop():
    m = build_model("elastic", "reference-elastic")
    segs = [Segment([Control("eps_a", "by", 1e-3), Control("sig_r", "hold")], points=3),
            Segment([Control("eps_a", "by", -1e-3), Control("sig_r", "hold")], points=3)]
    res = simulate(m, Path(segs), Start.isotropic(100.0, 0.7), tol=1e-9)
    sig = res.stress
    assert np.abs(sig[-1] - sig[0]).max() < 1e-9 and res.stats.rejected == 0


@pytest.mark.parametrize("model", ["vw", "kolymbas"])
def test_starting_at_the_edge_of_the_bound_surface(model):
    from gshlab.tensor import deviatoric_state

    m = build_model(model, None)
    e0 = 0.70 if model == "vw" else 0.60
    r = float(m.limit_surface(100.0, np.array([0.0]), e0)["ratio_s"][0])
    start = Start(deviatoric_state(100.0, 0.999 * r, 0.0), e0)
    # strain control goes on: the stress stays finite and at most grazes the bound surface
    res = simulate(m, Path([Segment([Control("eps_a", "by", 0.05), Control("sig_r", "hold")], points=20)]), start)
    assert res.stopped is None and np.all(np.isfinite(res.stress))
    # pushing the stress outwards under stress control is a named limit at once, not a crash
    res = simulate(m, Path([Segment([Control("sig_a", "by", 50.0), Control("sig_r", "hold")], points=5)]), start)
    assert res.stopped is not None and res.stopped.reason == "flow_surface" and res.stopped.kind == "limit"
    assert np.all(np.isfinite(res.stress))


# ------------------------------------------------------------------------------------------------ input validation
@pytest.mark.parametrize("param", ["phi_c=0", "phi_c=95", "hs=-1", "n=1.5", "ed0=0.9", "ei0=0.5", "alpha=-1",
                                   "R=0", "mR=0.5", "nosuch=1"])
def test_vw_parameters_out_of_range_are_refused(cli, param):
    code, out, err = cli("triaxial", "--model", "vw", "--param", param)
    assert code == 2 and err.startswith("Error:") and err.count("\n") == 1


@pytest.mark.parametrize("param", ["A0=-5", "xi=0", "alpha=1.5", "lam=-1", "c=-1"])
def test_gsh_parameters_out_of_range_are_refused(cli, param):
    code, out, err = cli("triaxial", "--model", "gsh", "--param", param)
    assert code == 2 and err.startswith("Error:") and err.count("\n") == 1


def test_kolymbas_needs_a_negative_C1(cli):
    code, out, err = cli("triaxial", "--model", "kolymbas", "--param", "C1=10")
    assert code == 2 and "C1" in err


def test_a_stress_growing_without_bound_stops_at_the_engine_stress_range():
    # the dense Wu set of the four-constant equation dilates so strongly that undrained p grows exponentially
    df = gshlab.triaxial(model="kolymbas", drained=False, axial_strain=0.2)
    s = stop(df)
    assert s["reason"] == "stress_range" and s["kind"] == "limit"
    last = df.iloc[-1]
    assert np.hypot(last.sig_a, np.sqrt(2.0) * last.sig_r) == pytest.approx(1e6, rel=1e-6)
    assert finite(df)
