"""The model contract (gshlab/models/base.py), checked for every registered model — one suite for all of them.

Parametrised over gshlab.models.registry.MODELS and, per model, its effect sets (the defaults, the full model, and
the defaults with each effect added or removed; sets a model refuses are left out), so a new model is picked up
with no edit here. Models are built as the lab builds them: tests_lab.common.build_model, default material.

States are random and admissible (hypothesis): a start stress (mean stress, σ_s/p, Lode angle, orientation) and
void ratio that ``initial_state`` accepts, then a short history at a constant strain rate integrated with the
model's own rates, so that every internal variable (intergranular strain, equilibrium stress, granular
temperature, elastic strain) has moved off its start value; a draw whose margins do not all stay ≥ 0 is rejected.
Every property counts the cases that reached its assertions and requires each drawn case to have run.
"""
from __future__ import annotations

import math
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from gshlab.errors import InputError
from gshlab.models import dispatch, registry
from gshlab.models.base import Kernels, ModelContractError
from gshlab.models.registry import MODELS
from gshlab.tensor import deviatoric_state, from_mandel, k_spin_term, metric_norm, to_mandel
from gshlab.tests_lab.common import build_model, default_e0

from cases import cases_run

#: drawn cases per property and model configuration
CASES = 10


# ---------------------------------------------------------------------------------------------- configurations
def _effect_sets(cls):
    default = set(cls.resolve_effects(None))
    yield None
    yield "all"
    for name in cls.effect_names():
        yield sorted(default ^ {name})


def _configurations():
    out, seen = [], set()
    for name, cls in MODELS.items():
        for effects in _effect_sets(cls):
            try:
                model = build_model(name, effects=effects)
            except InputError:  # a combination the model refuses (two T_g modes, viscosity): not a configuration
                continue
            key = (name, frozenset(model.effects_on))
            if key not in seen:
                seen.add(key)
                out.append(pytest.param(name, effects, id=f"{name}[{'+'.join(sorted(model.effects_on)) or '-'}]"))
    return out


CONFIGURATIONS = _configurations()


def test_every_registered_model_has_a_configuration():
    assert {c.values[0] for c in CONFIGURATIONS} == set(MODELS)


# ---------------------------------------------------------------------------------------------- states
def rotation(a, b, c) -> np.ndarray:
    def rz(t):
        return np.array([[math.cos(t), -math.sin(t), 0.0], [math.sin(t), math.cos(t), 0.0], [0.0, 0.0, 1.0]])

    def ry(t):
        return np.array([[math.cos(t), 0.0, math.sin(t)], [0.0, 1.0, 0.0], [-math.sin(t), 0.0, math.cos(t)]])
    return rz(a) @ ry(b) @ rz(c)


def rotate(Q, v) -> np.ndarray:
    """Q·X·Qᵀ of a Mandel 6-vector."""
    return to_mandel(Q @ from_mandel(v) @ Q.T)


def rotate_spin(Q, w) -> np.ndarray:
    """The spin (w23, w13, w12) of Q·W·Qᵀ (W_ij = w_ij for i < j, as gshlab.tensor.k_spin_term)."""
    W = np.array([[0.0, w[2], w[1]], [-w[2], 0.0, w[0]], [-w[1], -w[0], 0.0]])
    R = Q @ W @ Q.T
    return np.array([R[1, 2], R[0, 2], R[0, 1]])


def rotate_state(model, Q, q) -> np.ndarray:
    """The state of the rotated material: tensor variables rotate, scalar ones stay."""
    out = np.array(q, dtype=float)
    for var, sl in zip(model.internal, model.slices().values()):
        if var.size == 6:
            out[sl] = rotate(Q, q[sl])
    return out


def assert_close_by_block(model, a, b, rtol):
    """|a − b| ≤ rtol·max|b| in each state variable's block of q (each judged on its own scale)."""
    for var, sl in zip(model.internal, model.slices().values()):
        assert np.abs(a[sl] - b[sl]).max() <= rtol * np.abs(b[sl]).max(), var.name


def spin_terms(model, q, e, W) -> tuple[np.ndarray, np.ndarray]:
    """W·X − X·W of the stress and of every tensor state variable (0 for scalar ones)."""
    sd = np.zeros(6)
    k_spin_term(model.stress(q, e), W, sd)
    qd = np.zeros(model.nq)
    for var, sl in zip(model.internal, model.slices().values()):
        if var.size == 6:
            k_spin_term(np.ascontiguousarray(q[sl]), W, qd[sl])
    return sd, qd


#: a strain rate D (Mandel, 1/s) of order 1, and a spin W
rate = st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6).map(np.array).filter(lambda v: np.linalg.norm(v) > 0.1)
spin = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).map(np.array)
angles = st.tuples(st.floats(0.0, 2 * math.pi), st.floats(0.0, math.pi), st.floats(0.0, 2 * math.pi))


@st.composite
def starts(draw, model):
    """(σ0, e0, q0): a start stress and void ratio that initial_state accepts, and the state it gives."""
    p = draw(st.floats(20.0, 400.0))
    sig = rotate(rotation(*draw(angles)), deviatoric_state(p, draw(st.floats(0.0, 0.45)), draw(st.floats(0.0, 60.0))))
    e = default_e0(model.name, None) + draw(st.floats(-0.03, 0.03))
    try:
        q = model.initial_state(sig, e)
    except InputError:
        assume(False)
    return sig, e, q


@st.composite
def states(draw, model):
    """(q, e): an admissible state after a short history at a constant strain rate from an accepted start."""
    _, e0, q0 = draw(starts(model))
    d = draw(rate) + 0.5 * np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])  # mostly compressive
    D = draw(st.floats(0.0, 3e-4)) * d / np.linalg.norm(d)  # strain per second, for one second
    W = draw(st.floats(0.0, 3e-4)) * draw(spin)
    q, e = history(model, q0, e0, D, W)
    assume(np.all(np.isfinite(q)) and np.all(model.margins(q, e) >= 0.0))
    return q, e


def history(model, q0, e0, D, W):
    """Integrate the model's own rates (dq/dt, de/dt = −(1 + e) tr D) over one second at constant (D, W)."""
    if not np.any(D) and not np.any(W):
        return q0, e0
    trD = D[0] + D[1] + D[2]

    def f(t, y):
        return np.append(model.rates(y[:-1], y[-1], D, W)[1], -(1.0 + y[-1]) * trD)

    atol = np.concatenate([np.full(v.size, 1e-6 * v.scale) for v in model.internal] + [[1e-9]])
    sol = solve_ivp(f, (0.0, 1.0), np.append(q0, e0), method="LSODA", rtol=1e-6, atol=atol)
    assume(sol.success)
    return sol.y[:-1, -1], sol.y[-1, -1]


def run_cases(check, *strategies) -> int:
    return cases_run(check, strategies, CASES)


# ---------------------------------------------------------------------------------------------- properties
@pytest.mark.parametrize("name, effects", CONFIGURATIONS)
def test_initial_state_carries_the_start_stress_inside_every_limit(name, effects):
    model = build_model(name, effects=effects)

    def check(start):
        sig, e, q = start
        assert q.shape == (model.nq,)
        assert np.abs(model.stress(q, e) - sig).max() <= 1e-10 * np.abs(sig).max()
        assert np.all(model.margins(q, e) >= 0.0), dict(zip(model.limits, model.margins(q, e)))

    assert run_cases(check, starts(model)) == CASES


def _twins_starting_as_the_run(model) -> list:
    plans = [(eff, model.audit_plan(eff, spin)) for eff in model.effect_names() if eff not in model.effects_on
             for spin in (False, True)]
    return [(eff, p.twin) for eff, p in plans if p is not None and p.start_as_run]


@pytest.mark.parametrize("name, effects", [c for c in CONFIGURATIONS if _twins_starting_as_the_run(
    build_model(c.values[0], effects=c.values[1]))])
def test_an_audit_twin_said_to_start_as_the_run_does_start_from_the_run_s_start_state(name, effects):
    """AuditPlan.start_as_run spares the audit the twin's initial_state: it must give the run's own start state."""
    model = build_model(name, effects=effects)
    twins = _twins_starting_as_the_run(model)

    def check(start):
        sig, e, q = start
        for eff, twin in twins:
            assert np.array_equal(twin.initial_state(sig, e), q), eff

    assert run_cases(check, starts(model)) == CASES


def test_audit_twins_are_shared_only_by_models_with_the_same_kind_label_parameters_and_effects():
    a, b = build_model("vw"), build_model("vw")
    assert a is not b and a.audit_twin("igs") is b.audit_twin("igs")
    assert "igs" in a.audit_twin("igs").effects_on and a.audit_twin("igs").label == a.label
    other = build_model("vw", params={"hs": 2e6})
    assert other.audit_twin("igs") is not a.audit_twin("igs")
    assert other.audit_twin("igs").params["hs"] == 2e6
    relabelled = build_model("vw")
    relabelled.label = "vw-b"
    assert relabelled.audit_twin("igs").label == "vw-b"


@pytest.mark.parametrize("name, effects", CONFIGURATIONS)
def test_tangent_of_the_rate_form_matches_finite_differences_and_the_form_is_constant_on_its_piece(name, effects):
    """∂σ̇/∂D = H + Λ⊗n against central differences of σ̇ in D (step 1e-6 |D|, all points on D's piece), and
    H, Λ, s0 are the same anywhere on the piece (the engine's closed-form solve relies on it)."""
    model = build_model(name, effects=effects)

    def check(state, D, W):
        q, e = state
        H, lam, s0, _, piece = model.form(q, e, D, W)
        h = 1e-6 * np.linalg.norm(D)
        fd = np.zeros((6, 6))
        for j in range(6):
            dD = np.zeros(6)
            dD[j] = h
            for sign in (1.0, -1.0):
                H2, lam2, s02, _, piece2 = model.form(q, e, D + sign * dD, W)
                assume(piece2 == piece)
                assert np.array_equal(H2, H) and np.array_equal(lam2, lam) and np.array_equal(s02, s0)
            fd[:, j] = (model.rates(q, e, D + dD, W)[0] - model.rates(q, e, D - dD, W)[0]) / (2.0 * h)
        K = model.tangent(q, e, D, W)
        assert np.abs(K - fd).max() <= 1e-6 * np.abs(K).max()

    assert run_cases(check, states(model), rate, spin) == CASES


@pytest.mark.parametrize("name, effects", CONFIGURATIONS)
def test_stress_rate_of_the_form_is_the_time_derivative_of_the_stress_along_the_state_rates(name, effects):
    """σ̇ from the rate form against d/dt σ(e(t), q(t)) along (ė, q̇) of state_rates, by a central difference in
    time sized so that σ moves by 1e-5 of itself (a slice of q for hypoplasticity, (1−α)π(u) for GSH)."""
    model = build_model(name, effects=effects)

    def check(state, D, W):
        q, e = state
        sd, qd = model.rates(q, e, D, W)
        ed = -(1.0 + e) * (D[0] + D[1] + D[2])
        H, lam, s0, m, _ = model.form(q, e, D, W)
        size = np.abs(H @ D).max() + np.abs(lam).max() * metric_norm(D, m) + np.abs(s0).max()  # σ̇'s terms
        dt = 1e-5 * np.abs(model.stress(q, e)).max() / size
        fd = (model.stress(q + dt * qd, e + dt * ed) - model.stress(q - dt * qd, e - dt * ed)) / (2.0 * dt)
        assert np.abs(fd - sd).max() <= 1e-6 * size

    assert run_cases(check, states(model), rate, spin) == CASES


@pytest.mark.parametrize("name, effects", CONFIGURATIONS)
def test_rates_are_objective_a_rotated_material_gives_the_rotated_rates(name, effects):
    model = build_model(name, effects=effects)

    def check(state, D, W, turn):
        q, e = state
        Q = rotation(*turn)
        sd, qd = model.rates(q, e, D, W)
        sd_r, qd_r = model.rates(rotate_state(model, Q, q), e, rotate(Q, D), rotate_spin(Q, W))
        assert np.abs(sd_r - rotate(Q, sd)).max() <= 1e-9 * np.abs(sd).max()
        assert_close_by_block(model, qd_r, rotate_state(model, Q, qd), 1e-9)

    assert run_cases(check, states(model), rate, spin, angles) == CASES


@pytest.mark.parametrize("name, effects", CONFIGURATIONS)
def test_spin_adds_exactly_the_declared_corotational_terms(name, effects):
    """rates(D, W) − rates(D, 0) = (W·σ − σ·W, W·X − X·W of each tensor variable) with the model's spin effect on
    (``spin_effect``, or always when it is ""), and 0 without it."""
    model = build_model(name, effects=effects)
    corotational = not model.spin_effect or model.spin_effect in model.effects_on

    def check(state, D, W):
        q, e = state
        sd, qd = model.rates(q, e, D, W)
        sd0, qd0 = model.rates(q, e, D, np.zeros(3))
        expect_sd, expect_qd = spin_terms(model, q, e, W) if corotational else (np.zeros(6), np.zeros(model.nq))
        w = np.abs(W).max()
        assert np.abs(sd - sd0 - expect_sd).max() <= 1e-10 * (np.abs(sd0).max() + np.abs(model.stress(q, e)).max() * w)
        for sl in model.slices().values():
            assert np.abs(qd[sl] - qd0[sl] - expect_qd[sl]).max() <= 1e-10 * (np.abs(qd0[sl]).max()
                                                                              + np.abs(q[sl]).max() * w)

    assert run_cases(check, states(model), rate, spin) == CASES


@pytest.mark.parametrize("name, effects", CONFIGURATIONS)
def test_declared_rate_independence_is_true_both_ways(name, effects):
    """rate_independent: σ̇ and q̇ homogeneous of degree 1 in (D, W) in every case; rate dependent: not in some."""
    model = build_model(name, effects=effects)
    homogeneous = []

    def check(state, D, W, k):
        q, e = state
        sd, qd = model.rates(q, e, D, W)
        sdk, qdk = model.rates(q, e, k * D, k * W)
        ok = (np.abs(sdk - k * sd).max() <= 1e-12 * k * np.abs(sd).max()
              and np.abs(qdk - k * qd).max() <= 1e-12 * k * np.abs(qd).max())
        if model.rate_independent:
            assert ok
        homogeneous.append(ok)

    assert run_cases(check, states(model), rate, spin, st.floats(1e-3, 1e3).filter(lambda k: abs(k - 1) > 0.1)) \
        == CASES
    assert all(homogeneous) if model.rate_independent else not all(homogeneous)


@pytest.mark.parametrize("name, effects", CONFIGURATIONS)
def test_outputs_and_margins_are_finite_and_pieces_declared(name, effects):
    model = build_model(name, effects=effects)
    pieces = set()

    def check(state, D, W, size):
        q, e = state
        D = size * D
        H, lam, s0, metric, piece = model.form(q, e, D, W)
        sd, qd = model.rates(q, e, D, W)
        margins = model.margins(q, e)
        for out in (model.stress(q, e), H, lam, s0, sd, qd, margins, model.tangent(q, e, D, W)):
            assert np.all(np.isfinite(out))
        assert margins.shape == (len(model.limits),)
        assert math.isfinite(metric) and metric >= 0.0 and int(piece) == piece >= 0
        pieces.add(piece)

    assert run_cases(check, states(model), rate, spin, st.sampled_from([0.0, 1e-9, 1.0, 1e3])) == CASES
    assert len(pieces) == 1 or model.piecewise, pieces  # several pieces must be declared (the engine iterates them)


# ---------------------------------------------------------------------------------------------- routing and registry
@pytest.mark.parametrize("name, effects", CONFIGURATIONS)
def test_dispatch_routes_the_model_to_its_own_kernels(name, effects):
    """The engine's dispatch by kernel_id gives bit for bit what the class's kernels give, and its generic
    ``rates`` what Model.rates gives."""
    model = build_model(name, effects=effects)
    rng = np.random.default_rng(1)
    q = model.initial_state(deviatoric_state(150.0, 0.3, 20.0), default_e0(name, None))
    e = default_e0(name, None)
    D, W = rng.normal(size=6), rng.normal(size=3)
    args = (model.kernel_id, model.param_array, model.flags, e, q)
    for fn, n in (("stress", 6), ("margins", len(model.limits))):
        a, b = np.zeros(n), np.zeros(n)
        getattr(dispatch, fn)(*args, a)
        getattr(model.kernels, fn)(*args, b)
        assert np.array_equal(a, b), fn
    outs = [[np.zeros((6, 6)), np.zeros(6), np.zeros(6)] for _ in range(2)]
    assert dispatch.form(*args, D, W, *outs[0]) == model.kernels.form(*args, D, W, *outs[1])
    assert all(np.array_equal(x, y) for x, y in zip(*outs))
    sd, qd = np.zeros(6), np.zeros(model.nq)
    dispatch.rates(*args, D, W, sd, qd)
    sd_m, qd_m = model.rates(q, e, D, W)
    assert np.array_equal(sd, sd_m) and np.array_equal(qd, qd_m)
    qd2 = np.zeros(model.nq)
    dispatch.state_rates(*args, D, W, sd, qd2)
    assert np.array_equal(qd2, qd)


def test_an_unknown_kernel_id_gives_nan_and_piece_minus_one_never_zeros():
    unknown = max(cls.kernel_id for cls in MODELS.values()) + 1
    par, q, D, W = np.ones(14), np.ones(12), np.ones(6), np.zeros(3)
    sig, marg = np.zeros(6), np.zeros(4)
    dispatch.stress(unknown, par, 0, 0.7, q, sig)
    dispatch.margins(unknown, par, 0, 0.7, q, marg)
    H, lam, s0 = np.zeros((6, 6)), np.zeros(6), np.zeros(6)
    piece, _ = dispatch.form(unknown, par, 0, 0.7, q, D, W, H, lam, s0)
    sd, qd = np.zeros(6), np.zeros(12)
    dispatch.rates(unknown, par, 0, 0.7, q, D, W, sd, qd)
    assert piece == -1
    for out in (sig, marg, H, lam, s0, sd, qd):
        assert np.all(np.isnan(out))


def test_the_generated_routing_is_up_to_date_with_the_registry():
    assert registry.ROUTING_FILE.read_text() == registry.routing_source(), \
        f"regenerate it: {registry.REGENERATE}"


def test_the_routing_check_fails_loudly_for_an_unrouted_or_stale_id():
    registry.check_routed(dict(dispatch.ROUTED))
    gsh_id = MODELS["gsh"].kernel_id
    missing = {k: v for k, v in dispatch.ROUTED.items() if k != gsh_id}
    with pytest.raises(ModelContractError, match="out of date.*python -m gshlab.models.registry"):
        registry.check_routed(missing)
    with pytest.raises(ModelContractError, match="out of date"):
        registry.check_routed({**dispatch.ROUTED, gsh_id: "elastic"})


def _copy_of(cls, **changes):
    return type(cls.__name__, (cls,), {"__module__": cls.__module__, **changes})  # a model of cls's module


def test_the_registry_refuses_duplicate_names_and_ids_and_kernels_off_contract():
    gsh, vw = MODELS["gsh"], MODELS["vw"]
    with pytest.raises(ModelContractError, match=r"kernel_id 2 is taken by model gsh \(the lowest free id is 0\)"):
        registry.register(gsh, _copy_of(vw, name="vw2", kernel_id=gsh.kernel_id))
    with pytest.raises(ModelContractError, match="two models are named"):
        registry.register(gsh, _copy_of(gsh, kernel_id=99))
    with pytest.raises(ModelContractError, match="kernels.margins must be the module global gshlab.models.gsh.margins"):
        registry.register(_copy_of(gsh, kernels=gsh.kernels._replace(margins=vw.kernels.margins)))
    with pytest.raises(ModelContractError, match="kernels must be Kernels"):
        registry.register(_copy_of(gsh, kernels=(gsh.kernels.stress,)))
    with pytest.raises(ModelContractError, match="must be defined in a module of gshlab.models"):
        registry.register(_copy_of(gsh, __module__="elsewhere"))

    fake = types.ModuleType("gshlab.models._contract_test_fake")  # a model file whose stress forgot ``mid``
    exec("def stress(par, flags, e, q, out): pass\ndef form(): pass\ndef state_rates(): pass\ndef margins(): pass",
         fake.__dict__)
    sys.modules[fake.__name__] = fake
    try:
        kernels = Kernels(fake.stress, fake.form, fake.state_rates, fake.margins)
        with pytest.raises(ModelContractError, match=r"stress takes \(par, flags, e, q, out\), the contract says "
                                                     r"\(mid, par, flags, e, q, out\)"):
            registry.register(_copy_of(gsh, __module__=fake.__name__, kernels=kernels))
    finally:
        del sys.modules[fake.__name__]


def test_the_adding_a_model_page_shows_the_real_example_file_and_its_registry_line():
    """docs/adding_a_model.md lists gshlab/models/hypoelastic.py in full: the listing must be the file, and the
    model it shows must be registered from that file."""
    root = Path(__file__).resolve().parents[1]
    page = (root / "docs" / "adding_a_model.md").read_text()
    listing = page.split("<!-- the file gshlab/models/hypoelastic.py, in full -->\n```python\n", 1)[1]
    assert listing.split("```\n", 1)[0] == (root / "gshlab" / "models" / "hypoelastic.py").read_text()
    assert MODELS["hypoelastic"].__module__ == "gshlab.models.hypoelastic"
    assert "    PowerHypoelastic,\n" in (root / "gshlab" / "models" / "registry.py").read_text()
