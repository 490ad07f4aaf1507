"""The stiff reference model ``relaxation`` against its closed forms, and the implicit integrator on it.

dσ/dt = C:D − (σ − σ_eq)/τ, dσ_eq/dt = C_∞:D (gshlab.models.elastic). Closed forms: constant strain rate from
equilibrium, and creep under constant stress. With τ far below the path's duration the system is stiff: explicit
methods are held to steps of order τ, the L-stable SDIRK is not.
"""
import numpy as np
import pytest

from gshlab.engine.driver import simulate
from gshlab.engine.path import Control, Path, Segment, Start
from gshlab.errors import InputError
from gshlab.models.elastic import StressRelaxation, isotropic_stiffness

SQ2 = np.sqrt(2.0)
D_CONST = np.array([1e-4, -0.3e-4, -0.2e-4, 0.2e-4, -0.1e-4, 0.05e-4])  # Mandel, compression positive, 1/s
SIG0 = np.array([100.0, 100.0, 100.0, 0.0, 0.0, 0.0])


def model(tau, E=1e5, E_inf=2e4, nu=0.25):
    return StressRelaxation({"E": E, "nu": nu, "E_inf": E_inf, "tau": tau})


def strain_rate_segment(D, duration, points=20, steps=None):
    names = ("11", "22", "33", "23", "13", "12")
    ctrl = [Control(f"eps_{ij}", "rate", D[k] if k < 3 else D[k] / SQ2) for k, ij in enumerate(names)]
    return Segment(ctrl, duration=duration, points=points, steps=steps)


def run_constant_rate(m, integrator, tol=1e-8, duration=10.0, steps=None, points=20):
    seg = strain_rate_segment(D_CONST, duration, points, steps)
    return simulate(m, Path([seg]), Start.isotropic(100.0, 0.7), integrator=integrator, tol=tol)


def closed_form_stress(m, t):
    """σ(t) under D_CONST from equilibrium at SIG0."""
    eq = SIG0 + np.outer(t, isotropic_stiffness(m.params["E_inf"], m.params["nu"]) @ D_CONST)
    return eq + m.overstress_closed_form(D_CONST, t), eq


def stress_error(res, m):
    sig, _ = closed_form_stress(m, res.t)
    return np.abs(res.stress - sig).max() / np.abs(sig).max()


@pytest.mark.parametrize("integrator", ["dopri5", "sdirk4", "radau5", "auto", "scipy-Radau"])
def test_constant_strain_rate_matches_closed_form(integrator):
    m = model(tau=1.0)  # not stiff: every method resolves it
    res = run_constant_rate(m, integrator, tol=1e-9)
    assert res.stopped is None
    sig, eq = closed_form_stress(m, res.t)
    over = res.y[:, 7:13] - res.y[:, 13:19]
    scale = np.abs(sig).max()
    assert np.abs(res.stress - sig).max() <= 1e-7 * scale
    assert np.abs(res.y[:, 13:19] - eq).max() <= 1e-7 * scale
    # the overstress is a sizeable part of the answer (τ(E − E_inf)|D| ≈ 8 kPa), so this is not a trivial check
    assert np.abs(over).max() > 5.0
    assert np.abs(over - m.overstress_closed_form(D_CONST, res.t)).max() <= 1e-6 * np.abs(over).max()


@pytest.mark.parametrize("integrator", ["sdirk4", "radau5"])
def test_creep_under_constant_stress_matches_closed_form(integrator):
    # load at a constant strain rate, then hold every stress component: the overstress s decays as
    # exp(−(E_inf/E) t/τ) and the strain creeps by C⁻¹ s0 (E/E_inf)(1 − exp(−(E_inf/E) t/τ))
    m = model(tau=2.0)
    load = strain_rate_segment(D_CONST, 5.0, points=5)
    names = ("11", "22", "33", "23", "13", "12")
    hold = Segment([Control(f"sig_{ij}", "hold") for ij in names], duration=20.0, points=40)
    res = simulate(m, Path([load, hold]), Start.isotropic(100.0, 0.7), integrator=integrator, tol=1e-10)
    assert res.stopped is None
    k0 = 5  # last row of the loading segment
    s0 = res.y[k0, 7:13] - res.y[k0, 13:19]
    t = res.t[k0:] - res.t[k0]
    rate = m.params["E_inf"] / m.params["E"] / m.params["tau"]
    C_inv = np.linalg.inv(isotropic_stiffness(m.params["E"], m.params["nu"]))
    over = res.y[k0:, 7:13] - res.y[k0:, 13:19]
    assert np.abs(over - np.outer(np.exp(-rate * t), s0)).max() <= 1e-8 * np.abs(s0).max()
    creep = res.strain[k0:] - res.strain[k0]
    expect = np.outer(-np.expm1(-rate * t) / (rate * m.params["tau"]), C_inv @ s0)
    assert np.abs(creep - expect).max() <= 1e-8 * np.abs(expect).max()
    assert np.abs(res.stress[k0:] - res.stress[k0]).max() <= 1e-9 * np.abs(res.stress).max()


def test_relaxation_parameters_are_checked():
    with pytest.raises(InputError, match="E_inf <= E"):
        model(tau=1.0, E=1e4, E_inf=2e4)
    with pytest.raises(InputError, match="tau"):
        model(tau=0.0)


def test_stiff_problem_costs_explicit_methods_stability_not_accuracy():
    # τ = T/10⁴: dopri5's step is limited by stability (h ≲ 3.3 τ) at any tolerance, sdirk4's only by accuracy
    m = model(tau=1e-3)
    runs = {}
    for integ in ("dopri5", "sdirk4"):
        for tol in (1e-4, 1e-8):
            res = run_constant_rate(m, integ, tol=tol)
            assert res.stopped is None
            runs[integ, tol] = (stress_error(res, m), res.stats)
    _, st_lo = runs["dopri5", 1e-4]
    _, st_hi = runs["dopri5", 1e-8]
    assert st_lo.steps > 0.2 * 10.0 / (3.3 * 1e-3)  # thousands of steps even at the loose tolerance
    assert st_hi.rhs_evals < 3 * st_lo.rhs_evals  # ... and hardly more at the tight one: stability, not accuracy
    for tol in (1e-4, 1e-8):
        err, st = runs["sdirk4", tol]
        assert err <= tol
        assert st.rhs_evals * 5 < runs["dopri5", tol][1].rhs_evals, (tol, st.rhs_evals)


def test_radau5_costs_a_fraction_of_sdirk4_on_the_stiff_model_and_auto_finds_it_stiff():
    # the same stiff problem: radau5 (order 5, three coupled stages) reaches the tolerance with fewer evaluations
    # than sdirk4 at tight tolerances; auto starts with dopri5, finds its steps held by stability and goes on with
    # radau5 (dopri5+radau5), at a fraction of dopri5's cost and within tol
    m = model(tau=1e-3)
    for tol in (1e-4, 1e-8):
        rad = run_constant_rate(m, "radau5", tol=tol)
        sd = run_constant_rate(m, "sdirk4", tol=tol)
        dop = run_constant_rate(m, "dopri5", tol=tol)
        auto = run_constant_rate(m, "auto", tol=tol)
        assert rad.stopped is None and auto.stopped is None
        assert stress_error(rad, m) <= tol and stress_error(auto, m) <= tol
        assert rad.stats.error_estimate >= stress_error(rad, m)  # an upper bound (its embedded solution's)
        if tol == 1e-8:
            assert 3 * rad.stats.rhs_evals < sd.stats.rhs_evals, (rad.stats.rhs_evals, sd.stats.rhs_evals)
        assert auto.integrator == "dopri5+radau5" and auto.stiff_from["segment"] == 0
        assert 0.0 < auto.stiff_from["time"] < 1.0  # found within the first tenth of the 10 s segment
        assert 10 * auto.stats.rhs_evals < dop.stats.rhs_evals, (auto.stats.rhs_evals, dop.stats.rhs_evals)


def test_auto_is_dopri5_to_the_last_digit_where_the_path_is_not_stiff():
    m = model(tau=1.0)  # τ = T/10: dopri5's steps are held by accuracy
    auto, dop = run_constant_rate(m, "auto", tol=1e-6), run_constant_rate(m, "dopri5", tol=1e-6)
    assert auto.integrator == "dopri5" and auto.stiff_from is None
    assert np.array_equal(auto.y, dop.y) and auto.stats.rhs_evals == dop.stats.rhs_evals


def test_l_stable_fixed_steps_stay_accurate_where_explicit_ones_explode():
    from gshlab.engine.integrators import get_integrator, registry

    m = model(tau=1e-4)
    rk4 = run_constant_rate(m, "rk4", steps=40)  # h = 0.25 s = 2500 τ: far outside RK4's stability interval
    assert rk4.stopped is not None or stress_error(rk4, m) > 1.0
    reg = registry()
    for name in ("sdirk4", "radau5"):
        base = get_integrator(name)
        fixed = type(base)(name + "-fixed-test", base.order, base.est_order, False, base.c, base.A, base.b,
                           base.b_hat)
        reg[fixed.name] = fixed
        try:
            res = run_constant_rate(m, fixed.name, steps=40)
            assert res.stopped is None
            assert stress_error(res, m) < 1e-6, name
        finally:
            reg.pop(fixed.name)


@pytest.mark.parametrize("tau", [1e-4, 1.0])
@pytest.mark.parametrize("integrator", ["sdirk4", "radau5"])
def test_implicit_error_estimate_tracks_true_error_on_the_stiff_model(tau, integrator):
    m = model(tau=tau)
    for tol in (1e-5, 1e-7, 1e-9):
        res = run_constant_rate(m, integrator, tol=tol)
        err = stress_error(res, m)
        assert err <= tol
        assert err <= 10.0 * res.stats.error_estimate + 1e-13, (tol, err, res.stats.error_estimate)


def test_the_lab_default_auto_says_where_it_went_on_with_radau5():
    # GSH with its dynamic granular temperature (--effects all) is stiff at lab rates: the default integrator finds
    # dopri5 held by stability and goes on with radau5, and the metadata says so; what was asked stays in options
    import gshlab

    df = gshlab.triaxial(model="gsh", effects="all", axial_strain=0.01, points=10)
    meta = df.attrs["gshlab"]
    run = meta["runs"][0]
    assert meta["options"]["integrator"] == "auto" and run["integrator"] == "dopri5+radau5"
    assert run["stiff_from"]["segment"] == 0 and run["stiff_from"]["time"] > 0.0
    fixed = gshlab.triaxial(model="gsh", effects="all", axial_strain=0.01, points=10, integrator="radau5", tol=1e-7)
    scale = np.abs(fixed[["sig_a", "sig_r"]].to_numpy()).max()
    assert np.abs(df[["sig_a", "sig_r"]].to_numpy() - fixed[["sig_a", "sig_r"]].to_numpy()).max() <= 1e-5 * scale
    with pytest.raises(InputError, match="auto"):
        gshlab.triaxial(model="vw", integrator="nosuch")
