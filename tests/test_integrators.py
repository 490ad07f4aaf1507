"""Every integrator against its declared order, on a smooth nonlinear test model with a closed form.

The model is power-law hypoelasticity, K, G ∝ sqrt(p/p_ref): along isotropic paths p(ε_v) and ε_v(p) are known in
closed form. The order is fitted (log-log slope) from fixed-step runs of each tableau (explicit and implicit, adaptive
ones included); the adaptive pairs must also keep their summed error estimate above the true error and the true
error below tol. The scipy baselines (whose tol is a per-step bound, see gshlab.engine.integrators.scipy_ivp) are
checked to converge. Stiff behaviour is tested in tests/test_stiff.py.
"""
import numpy as np
import pytest

from gshlab.engine.driver import simulate
from gshlab.engine.integrators import RungeKutta, get_integrator, registry
from gshlab.engine.integrators.scipy_ivp import ScipyIVP
from gshlab.engine.path import Control, Path, Segment, Start
from gshlab.models.hypoelastic import PowerHypoelastic

MODEL = PowerHypoelastic({"K0": 6e4, "G0": 4e4, "p_ref": 100.0, "n": 0.5})
TABLEAU = [n for n, i in registry().items() if isinstance(i, RungeKutta)]  # explicit and implicit (SDIRK) pairs
EXPLICIT = [n for n in TABLEAU if not registry()[n].implicit]
ADAPTIVE = [n for n in TABLEAU if registry()[n].adaptive]
SCIPY = [n for n, i in registry().items() if isinstance(i, ScipyIVP)]


def fixed_variant(integ: RungeKutta) -> RungeKutta:
    dense = integ.dense if integ.dense.any() else None
    return type(integ)(integ.name + "-fixed", integ.order, integ.est_order, False, integ.c, integ.A, integ.b,
                       integ.b_hat, error_per_step=integ.error_per_step, dense=dense,
                       dense_order=integ.dense_order if dense is not None else None)


def run_with(integ, controls, steps=None, tol=1e-6, points=None):
    reg = registry()
    reg[integ.name] = integ
    try:
        seg = Segment(controls, points=points or (1 if steps else 10), steps=steps)
        return simulate(MODEL, Path([seg]), Start.isotropic(100.0, 0.7), integrator=integ.name, tol=tol)
    finally:
        if integ.name.endswith("-fixed"):
            reg.pop(integ.name)


def strain_error(integ, steps=None, tol=1e-6):
    r = run_with(integ, [Control("eps_a", "by", 0.05 / 3), Control("eps_r", "by", 0.05 / 3)], steps, tol)
    p = r.frame().p.to_numpy()[-1]
    exact = float(MODEL.isotropic_p(100.0, 0.05))
    return abs(p - exact) / exact, r


def stress_error(integ, steps=None, tol=1e-6):
    r = run_with(integ, [Control("sig_a", "to", 400.0), Control("sig_r", "to", 400.0)], steps, tol)
    ev = r.frame().eps_v.to_numpy()[-1]
    exact = (100.0 ** 0.5 / 6e4) * (400.0 ** 0.5 - 100.0 ** 0.5) / 0.5  # ∫ dp / (K0 sqrt(p/p_ref))
    return abs(ev - exact) / exact, r


def slope(ns, errs):
    return -np.polyfit(np.log(ns), np.log(errs), 1)[0]


def exact_on_the_strain_path(integ) -> bool:
    """p(t) on the isotropic strain path is a quadratic in t (dp/dε_v ∝ √p): a collocation method of stage order
    ≥ 2 reproduces it to round-off, so its order shows on the stress path alone."""
    return getattr(integ, "stage_order", 1) >= 2


def test_every_integrator_is_covered_by_an_order_or_convergence_test():
    assert set(TABLEAU) | set(SCIPY) == set(registry())
    assert any(registry()[n].implicit for n in TABLEAU), "an implicit tableau method is registered"
    assert {"scipy-RK45", "scipy-DOP853", "scipy-Radau", "scipy-BDF", "scipy-LSODA"} <= set(SCIPY)


@pytest.mark.parametrize("name", TABLEAU)
def test_observed_order_matches_declared_order(name):
    integ = fixed_variant(get_integrator(name))
    ns = [32, 64, 128] if integ.order > 1 else [256, 512, 1024]
    if integ.order >= 5:
        ns = [48, 96, 192]
    if integ.implicit:  # its error constant is small but it enters the asymptotic range later
        ns = [64, 128, 256]
    e_strain = [strain_error(integ, n)[0] for n in ns]
    e_stress = [stress_error(integ, n)[0] for n in [n // 4 for n in ns]]
    if exact_on_the_strain_path(integ):
        assert max(e_strain) < 1e-12, e_strain
    else:
        assert abs(slope(ns, e_strain) - integ.order) < 0.3, (e_strain, slope(ns, e_strain))
    assert abs(slope(ns, e_stress) - integ.order) < 0.3, (e_stress, slope(ns, e_stress))


@pytest.mark.parametrize("name", TABLEAU)
def test_output_points_between_the_steps_converge_with_the_declared_order(name):
    # 7 output points, none on a step (the step counts are not multiples of 7): every row comes from the
    # continuous extension, whose order (≥ order − 1) keeps the error at the rows that of the method's solution
    integ = fixed_variant(get_integrator(name))
    assert integ.dense_order >= integ.order - 1
    ns = [32, 64, 128] if integ.order > 1 else [256, 512, 1024]
    if integ.order >= 5:
        ns = [48, 96, 192]
    if integ.implicit:
        ns = [64, 128, 256]
    errs = []
    for n in ns:
        res = run_with(integ, [Control("eps_a", "by", 0.05 / 3), Control("eps_r", "by", 0.05 / 3)], n, points=7)
        df = res.frame()
        assert len(df) == 8 and res.stats.steps == n
        exact = MODEL.isotropic_p(100.0, df.eps_v.to_numpy())
        errs.append(float(np.max(np.abs(df.p.to_numpy() - exact) / exact)))
    if exact_on_the_strain_path(integ):
        # exact there (its continuous extension too): the rows of the stress path, ε_v(p) in closed form
        assert max(errs) < 1e-12, errs
        errs = []
        for n in [n // 4 for n in ns]:
            res = run_with(integ, [Control("sig_a", "to", 400.0), Control("sig_r", "to", 400.0)], n, points=7)
            df = res.frame()
            assert len(df) == 8 and res.stats.steps == n
            exact = (100.0 ** 0.5 / 6e4) * (df.p.to_numpy() ** 0.5 - 100.0 ** 0.5) / 0.5
            errs.append(float(np.max(np.abs(df.eps_v.to_numpy() - exact)) / exact[-1]))
        ns = [n // 4 for n in ns]
    assert abs(slope(ns, errs) - integ.order) < 0.3, (errs, slope(ns, errs))


def _continuous_weights(integ, theta):
    """b(θ) of the continuous extension in the stages (explicit tableaus: f0 is the first stage; FSAL: f1 the last),
    as gshlab.engine.steppers.dense_at forms it."""
    s = len(integ.b)
    e1, es = np.eye(s)[0], np.eye(s)[-1]
    if integ.fsal:
        a = theta * (theta - 1.0)
        return theta * integ.b + a * ((1 - 2 * theta) * integ.b + (theta - 1) * e1 + theta * es) + a * a * integ.dense
    return theta * e1 + theta ** 2 * (integ.b - e1)


@pytest.mark.parametrize("name", EXPLICIT)
def test_continuous_extension_meets_the_order_conditions_of_its_declared_order(name):
    integ = get_integrator(name)
    A, c = integ.A, integ.c
    Ac = A @ c
    trees = [(1, np.ones_like(c), 1), (2, c, 2), (3, c ** 2, 3), (3, Ac, 6), (4, c ** 3, 4), (4, c * Ac, 8),
             (4, A @ c ** 2, 12), (4, A @ Ac, 24)]  # (order ρ, elementary weight Φ, γ): Σ b_i(θ) Φ_i = θ^ρ/γ
    p = min(integ.order, integ.dense_order)
    for theta in (0.1, 0.37, 0.5, 0.81):
        b = _continuous_weights(integ, theta)
        for rho, phi, gamma in trees:
            if rho <= p:
                assert abs(b @ phi - theta ** rho / gamma) < 1e-14, (name, theta, rho, gamma)
    assert np.allclose(_continuous_weights(integ, 1.0), integ.b, atol=1e-15)
    if integ.dense_order < 4:  # its order is not higher than declared: some condition of the next order fails
        b = _continuous_weights(integ, 0.37)
        assert max(abs(b @ phi - 0.37 ** r / g) for r, phi, g in trees if r == integ.dense_order + 1) > 1e-4


@pytest.mark.parametrize("name", ADAPTIVE)
@pytest.mark.parametrize("tol", [1e-4, 1e-6])
def test_adaptive_error_is_near_tol(name, tol):
    # tol is a target for the global relative error, not a guarantee: a pair that propagates its lower-order
    # solution (fehlberg23) lands within a small factor of it; none may miss it badly
    integ = get_integrator(name)
    for err_fn in (strain_error, stress_error):
        err, res = err_fn(integ, tol=tol)
        assert res.stopped is None
        assert err <= 3.0 * tol, (err, tol)


@pytest.mark.parametrize("tol", [1e-3, 1e-4, 1e-6, 1e-8])
def test_dopri5_error_estimate_bounds_true_error(tol):
    # in the asymptotic range the summed estimate bounds the true error; at loose tolerances the stress path (a
    # fourfold isotropic stress increase) takes 3-4 steps, where the embedded estimate is optimistic by up to ~6x
    # (measured: 3.4e-5 against 6.2e-6 at tol 1e-3) while the error stays 30x below tol
    integ = get_integrator("dopri5")
    for err_fn in (strain_error, stress_error):
        err, res = err_fn(integ, tol=tol)
        assert err <= tol
        assert err <= (1.0 if tol <= 1e-6 else 10.0) * res.stats.error_estimate, (err, res.stats.error_estimate)


def test_adaptive_reaches_tight_tolerance_and_error_falls_with_tol():
    integ = get_integrator("dopri5")
    errs = [strain_error(integ, tol=t)[0] for t in (1e-4, 1e-6, 1e-8, 1e-10)]
    assert errs[-1] < 1e-9
    assert all(a > b for a, b in zip(errs, errs[1:]))


def test_fixed_step_error_estimate_tracks_true_error():
    # for the fixed-step methods the estimate is that of the propagated (or embedded) solution: same order of size
    for name in ("euler", "rk4"):
        integ = get_integrator(name)
        err, res = strain_error(integ, steps=64 if name == "rk4" else 512)
        assert 0.1 * err < res.stats.error_estimate < 100.0 * err + 1e-14, (name, err, res.stats.error_estimate)


def test_tableaus_are_consistent():
    for name in TABLEAU:
        integ = get_integrator(name)
        assert np.isclose(integ.b.sum(), 1.0) and np.isclose(integ.b_hat.sum(), 1.0)
        assert integ.order >= 1 and integ.est_order >= 1


def _order_conditions(A, b, c):
    """Residuals of the Runge-Kutta order conditions up to order 5 (Butcher: 1, 1, 2, 4 and 9 trees), in order of
    the trees."""
    Ac = A @ c
    Ac2, AAc = A @ c ** 2, A @ Ac
    return np.array([b.sum() - 1, b @ c - 1 / 2, b @ c ** 2 - 1 / 3, b @ Ac - 1 / 6, b @ c ** 3 - 1 / 4,
                     b @ (c * Ac) - 1 / 8, b @ Ac2 - 1 / 12, b @ AAc - 1 / 24,
                     b @ c ** 4 - 1 / 5, b @ (c ** 2 * Ac) - 1 / 10, b @ (c * Ac2) - 1 / 15, b @ (c * AAc) - 1 / 30,
                     b @ Ac ** 2 - 1 / 20, b @ (A @ c ** 3) - 1 / 20, b @ (A @ (c * Ac)) - 1 / 40,
                     b @ (A @ Ac2) - 1 / 60, b @ (A @ AAc) - 1 / 120])


@pytest.mark.parametrize("name", [n for n in TABLEAU if registry()[n].implicit])
def test_implicit_tableau_order_conditions_and_l_stability(name):
    integ = get_integrator(name)
    n_cond = {1: 1, 2: 2, 3: 4, 4: 8, 5: 17}
    assert np.abs(_order_conditions(integ.A, integ.b, integ.c)[:n_cond[integ.order]]).max() < 1e-14
    assert np.abs(_order_conditions(integ.A, integ.b_hat, integ.c)[:n_cond[integ.est_order]]).max() < 1e-14
    # the embedded solution is genuinely of lower order (else the estimate would vanish)
    assert np.abs(_order_conditions(integ.A, integ.b_hat, integ.c)[:n_cond[integ.order]]).max() > 1e-3
    # stability function R(z) = 1 + z bᵀ(I − zA)⁻¹ 1: |R| ≤ 1 on the imaginary axis, R(−∞) = 0 (L-stable)
    s = len(integ.b)

    def R(z):
        return 1.0 + z * integ.b @ np.linalg.solve(np.eye(s) - z * integ.A, np.ones(s))

    assert all(abs(R(1j * w)) <= 1.0 + 1e-12 for w in np.logspace(-3, 4, 50))
    assert all(abs(R(-x)) < 1.0 for x in np.logspace(-3, 6, 50))
    assert abs(R(-1e12)) < 1e-9


@pytest.mark.parametrize("name", SCIPY)
def test_scipy_baselines_converge(name):
    # tol is scipy's per-step rtol here: no claim that the global error stays below it, only that it falls with tol
    integ = get_integrator(name)
    for err_fn in (strain_error, stress_error):
        errs = []
        for tol in (1e-4, 1e-7, 1e-10):
            err, res = err_fn(integ, tol=tol)
            assert res.stopped is None
            assert res.stats.steps > 0 and res.stats.rhs_evals > res.stats.steps
            errs.append(err)
        assert errs[0] < 1e-2 and errs[-1] < 1e-7, (name, errs)
        assert errs[-1] < errs[0], (name, errs)


def test_implicit_error_estimate_tracks_true_error():
    integ = get_integrator("sdirk4")
    for tol in (1e-4, 1e-6, 1e-8):
        for err_fn in (strain_error, stress_error):
            err, res = err_fn(integ, tol=tol)
            assert err <= tol
            assert err <= 10.0 * res.stats.error_estimate, (tol, err, res.stats.error_estimate)
            assert res.stats.error_estimate <= 10.0 * tol


def test_intergranular_strain_cycles_converge_with_the_tolerance():
    # h sets the stiffness of every later step: left out of the error control it drifts unseen (runs at any tol
    # then disagree by ~1e-5); controlled, with the short-step rule for its square-root start, they converge —
    # to the answer of fixed-step RK4 with many steps (an independent method, first order here: kinks in h)
    from gshlab.studies.bench import _with_steps, path_error
    from gshlab.tests_lab.common import build_model, start_state
    from gshlab.tests_lab.cyclic import cyclic_path

    model = build_model("vw+igs")
    path = cyclic_path(control="strain", drained=False, amplitude=1e-4, cycles=2, points_per_cycle=12)
    start = start_state({"p0": 100.0}, model, None)
    runs = {tol: simulate(model, path, start, tol=tol) for tol in (1e-5, 1e-7, 1e-10)}
    assert all(r.stopped is None for r in runs.values())
    ref = runs[1e-10]
    errs = [path_error(runs[t], ref) for t in (1e-5, 1e-7)]
    assert errs[0] < 1e-5 and errs[1] < 1e-7, errs
    rk4 = simulate(model, _with_steps(path, 30_000), start, integrator="rk4")
    assert path_error(rk4, ref) < 3e-7


def test_radau5_is_radau_iia_with_radau5s_constants():
    # the tableau is the three-stage Radau IIA collocation method (nodes: the Radau points, A from the collocation
    # conditions Σ_j a_ij c_j^(k−1) = c_i^k / k), and what the stepper derives from it is RADAU5's published
    # transformation, eigenvalues and error weights (Hairer & Wanner's Fortran code, to its 20 digits)
    integ = get_integrator("radau5")
    A, c = integ.A[1:, 1:], integ.c[1:]
    assert np.allclose(c, [(4 - np.sqrt(6)) / 10, (4 + np.sqrt(6)) / 10, 1.0], rtol=0, atol=1e-16)
    for k in (1, 2, 3):
        assert np.allclose(A @ c ** (k - 1), c ** k / k, rtol=0, atol=1e-15)
    k = integ.constants
    T = np.array([[9.1232394870892942792e-02, -0.14125529502095420843, -3.0029194105147424492e-02],
                  [0.24171793270710701896, 0.20412935229379993199, 0.38294211275726193779],
                  [0.96604818261509293619, 1.0, 0.0]])
    TI = np.array([[4.3255798900631553510, 0.33919925181580986954, 0.54177053993587487119],
                   [-4.1787185915519047273, -0.32768282076106238708, 0.47662355450055045196],
                   [-0.50287263494578687595, 2.5719269498556054292, -0.59603920482822492497]])
    assert np.allclose(k["T"], T, rtol=0, atol=1e-14) and np.allclose(k["TI"], TI, rtol=0, atol=1e-13)
    cube = (81.0 ** (1 / 3), 9.0 ** (1 / 3))
    u1, alph, beta = (6 + cube[0] - cube[1]) / 30, (12 - cube[0] + cube[1]) / 60, (cube[0] + cube[1]) * 3 ** 0.5 / 60
    cno = alph ** 2 + beta ** 2
    assert np.isclose(k["gamma"], 1 / u1, rtol=1e-14) and np.isclose(k["gamma0"], u1, rtol=1e-14)
    assert np.isclose(k["alpha"], alph / cno, rtol=1e-14) and np.isclose(k["beta"], beta / cno, rtol=1e-14)
    assert np.allclose(k["Lambda"], [[k["gamma"], 0, 0], [0, k["alpha"], -k["beta"]], [0, k["beta"], k["alpha"]]],
                       rtol=0, atol=1e-13)
    s6 = np.sqrt(6.0)
    assert np.allclose(k["dd"], [-(13 + 7 * s6) / 3, (-13 + 7 * s6) / 3, -1 / 3], rtol=1e-13)
    # the nodes are a Radau quadrature: Ω(1) = ∫₀¹ (t − c1)(t − c2)(t − 1) dt = 0 (the dense output's correction
    # vanishes at both ends of a step)
    assert abs(np.polyval(np.concatenate([k["omega"][::-1], [0.0]]), 1.0)) < 1e-15


def _collocation_weights(integ, theta):
    """b(θ) over (f0, K1, K2, K3) of radau5's continuous extension (gshlab.engine.steppers._prepare_collocation_dense)
    without its filter (the non-stiff limit h‖J‖ → 0): y(θ) = y0 + h Σ b_j(θ) K_j, Z = h A K."""
    A = integ.A[1:, 1:]
    c1, c2 = integ.c[1], integ.c[2]
    om = integ.constants["omega"]
    rows = []
    for j in range(4):  # the weights are linear in the K_j: one unit K at a time (h = 1)
        K = np.eye(4)[j]
        z1, z2, z3 = A @ K[1:]
        ak = (z1 - z2) / (c1 - c2)
        q1 = (z2 - z3) / (c2 - 1)
        q2 = (ak - q1) / (c1 - 1)
        q3 = q2 - (ak - z1 / c1) / c2
        s = theta - 1.0
        poly = z3 + s * (q1 + (s - c2 + 1) * (q2 + (s - c1 + 1) * q3))
        slope0 = q1 - (1 + c2) * q2 + (c1 * c2 + c1 + c2) * q3
        a = (K[0] - slope0) / integ.constants["omega0"]
        rows.append(poly + a * theta * (om[0] + theta * (om[1] + theta * (om[2] + theta * om[3]))))
    return np.array(rows)


def test_radau5_continuous_extension_meets_the_order_conditions_of_order_4():
    # y(θ) = y0 + h Σ b_j(θ) K_j must satisfy Σ b_j(θ) Φ_j(τ) = θ^ρ(τ)/γ(τ) for every tree of order ≤ 4 (dense
    # order 4: local error O(h⁵)), and reproduce the step at θ = 1; the collocation polynomial alone (without the
    # slope at θ = 0) meets them only to order 3
    integ = get_integrator("radau5")
    A, c = integ.A, integ.c
    Ac = A @ c
    trees = [(1, np.ones_like(c), 1), (2, c, 2), (3, c ** 2, 3), (3, Ac, 6), (4, c ** 3, 4), (4, c * Ac, 8),
             (4, A @ c ** 2, 12), (4, A @ Ac, 24)]
    for theta in (0.1, 0.37, 0.5, 0.81, 1.0):
        b = _collocation_weights(integ, theta)
        for rho, phi, gamma in trees:
            assert abs(b @ phi - theta ** rho / gamma) < 1e-13, (theta, rho, gamma)
    assert np.allclose(_collocation_weights(integ, 1.0), integ.b, atol=1e-14)
    b = _collocation_weights(integ, 0.37)
    assert max(abs(b @ (c ** 4) - 0.37 ** 5 / 5), abs(b @ (A @ c ** 3) - 0.37 ** 5 / 20)) > 1e-5
