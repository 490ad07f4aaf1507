"""Physics and contract checks of the hypoplastic models kolymbas and vw (PHYSICS §H1, §H2, §H4).

Reference computations live in ``tests/_hypo_reference.py`` (3×3-tensor versions of the equations, a pure
strain-control integrator and a small drained-triaxial mixed solver); nothing there is shared with the package.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from _hypo_reference import (
    drained_triaxial,
    kolymbas_rate_tensor,
    mandel_rotation,
    random_rotation,
    strain_path,
    triaxial_D,
    vw_rate_tensor,
)
from cases import DERANDOMIZE
from hypothesis import given, settings
from hypothesis import strategies as st

from gshlab.materials import get_material, vw_params
from gshlab.errors import InputError
from gshlab.materials import Material
from gshlab.engine.probe import stress_probe, tangent_moduli
from gshlab.models.hypoplastic import Kolymbas, VonWolffersdorff, bound_direction, limit_surface
from gshlab.models.registry import model_class
from gshlab.tensor import deviatoric_state, from_mandel, sigma_s_of, to_mandel

SETTINGS = settings(max_examples=40, deadline=None, derandomize=DERANDOMIZE, database=None)
VW_SANDS = ["karlsruhe", "hochstetten", "toyoura", "hostun", "karlsruhe-fine"]
KOL_SETS = ["wu-dense-karlsruhe", "wu-02", "wu-05", "wu-06"]


def vw(material="karlsruhe", effects=None, **over):
    return VonWolffersdorff({**vw_params(material), **over}, effects=effects)


def kol(material="wu-dense-karlsruhe", effects=None, **over):
    return Kolymbas({**get_material(material).params["kolymbas"], **over}, effects=effects)


def public_vw_par(model):
    """Parameters in the units of vw_rate_tensor (phi_c in degrees, hs in kPa)."""
    par = dict(model.params)
    par["hs"] *= 1000.0
    return par


def rotated_state(p, ratio, lode, angles):
    Q = random_rotation(*angles)
    return mandel_rotation(Q) @ deviatoric_state(p, ratio, lode), Q


def state_q(model, sig, h=None):
    q = np.zeros(model.nq)
    q[:6] = sig
    if h is not None:
        q[6:12] = h
    return q


def e_between(model, p, frac):
    ei, _ec, ed = model.void_ratios(p)
    return ed + frac * (ei - ed)


#: the smallest start fraction (e − e_d)/(e_i − e_d) the tensor-equation property test draws. f_d = x^α, x = (e − e_d)/
#: (e_c − e_d), has an infinite slope at e_d: the kernel and the reference each compute e_d from p their own way, and
#: the round-off between them, δ ≲ 4u·e_d (u = 2⁻⁵³; measured ≤ 2.4u·e_d), moves f_d by α x^(α−1) δ/(e_c − e_d) —
#: by (δ/(e_c − e_d))^α ≈ 1e-2 at x = 0 for α = 0.13, where the comparison asks for 1e-10. From FRAC_MIN up the shift
#: stays below 1e-12 for every sand (checked in test_vw_at_the_edge_e_d, which tests the edge itself on its own).
FRAC_MIN = 1e-4  # also the states' lower end: objectivity compares e_d(p) of a state and of its rotation (round-off)
ROUND_OFF_ED = 4.0 * np.finfo(float).eps / 2  # δ/e_d: the relative round-off of e_d(p) between two computations

angles = st.tuples(*(st.floats(0.0, 2 * math.pi) for _ in range(3)))
unit6 = st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6).map(np.array).filter(lambda d: np.linalg.norm(d) > 0.1)
states = st.fixed_dictionaries({
    "p": st.floats(5.0, 3000.0), "ratio": st.floats(0.0, 0.6), "lode": st.floats(0.0, 60.0), "angles": angles,
    "frac": st.floats(FRAC_MIN, 1.0), "D": unit6, "W": st.lists(st.floats(-1, 1), min_size=3, max_size=3).map(np.array)})


# ---------------------------------------------------------------------------------------------- the equations
@SETTINGS
@given(s=states, frac=st.floats(FRAC_MIN, 1.0), sand=st.sampled_from(VW_SANDS), density=st.booleans())
def test_vw_matches_the_tensor_equation(s, frac, sand, density):
    """The Mandel kernel reproduces PHYSICS §H2 written with 3×3 tensors in the tension-positive convention, at starts
    where the comparison is well-conditioned (frac ≥ FRAC_MIN: why there; the edge e = e_d is tested below)."""
    m = vw(sand, effects=["density"] if density else [])
    sig, _ = rotated_state(s["p"], s["ratio"], s["lode"], s["angles"])
    e = e_between(m, s["p"], frac)
    ref = vw_rate_tensor(-from_mandel(sig), e, -from_mandel(s["D"]), public_vw_par(m), density=density)
    sd, qd = m.rates(state_q(m, sig), e, s["D"])
    assert np.allclose(sd, -to_mandel(ref), rtol=1e-10, atol=1e-10 * np.abs(sd).max())
    assert np.all(qd[6:] == 0.0)  # h stays 0 without igs


@pytest.mark.parametrize("sand", VW_SANDS)
def test_vw_at_the_edge_e_d(sand):
    """The edge e = e_d (docs/physics.md §H4): f_d = 0, so the |D| term is absent and σ̇ = f_b f_e/(T̂:T̂)[F² D +
    a² T̂ (T̂:D)] with f_e = (e_c/e_d)^β = (e_c0/e_d0)^β — the equation written for the edge (the reference with
    f_d = 0 and that f_e), independent of how either side rounds e_d(p). Below e_d the kernel clamps e to e_d: the
    same rate to 1e-10. At e = e_d as computed here (it may differ from the kernel's by round-off δ) the rate is the
    edge's within the round-off band (δ/(e_c − e_d))^α of the |D| term. Above it, nothing is snapped: f_d rises as
    x^α (0.17 at x = 1e-6 for α = 0.13), matching the full reference from x = 1e-6 on, where the drawn starts of the
    property test begin to be well-conditioned (FRAC_MIN). A start at e = e_d is accepted, one below it refused."""
    m = vw(sand, effects=["density"])
    par = public_vw_par(m)
    alpha, fe_edge = par["alpha"], (par["ec0"] / par["ed0"]) ** par["beta"]
    rng = np.random.default_rng(26)
    for _ in range(8):
        p = float(np.exp(rng.uniform(math.log(5.0), math.log(3000.0))))
        sig, _ = rotated_state(p, rng.uniform(0.0, 0.6), rng.uniform(0.0, 60.0), rng.uniform(0.0, 2 * math.pi, 3))
        D = rng.normal(size=6)
        T, DT = -from_mandel(sig), -from_mandel(D)
        edge = -to_mandel(vw_rate_tensor(T, None, DT, par, fd=0.0, fe=fe_edge))
        n_term = -to_mandel(vw_rate_tensor(T, None, DT, par, fd=1.0, fe=fe_edge)) - edge  # the |D| term at f_d = 1
        scale = np.abs(edge).max()
        ei, ec, ed = m.void_ratios(p)
        delta = ROUND_OFF_ED * ed / (ec - ed)  # the round-off of x = (e − e_d)/(e_c − e_d)
        assert FRAC_MIN * (ei - ed) / (ec - ed) > (alpha * delta / 1e-12) ** (1.0 / (1.0 - alpha))  # FRAC_MIN's why

        below = m.rates(state_q(m, sig), ed * (1.0 - 1e-9), D)[0]
        assert np.allclose(below, edge, rtol=1e-10, atol=1e-10 * scale)
        at = m.rates(state_q(m, sig), ed, D)[0]
        assert np.abs(at - edge).max() <= delta ** alpha * np.abs(n_term).max() + 1e-10 * scale
        for x in (1e-6, 1e-3, 0.5):
            e = ed + x * (ec - ed)
            sd = m.rates(state_q(m, sig), e, D)[0]
            ref = -to_mandel(vw_rate_tensor(T, e, DT, par))
            assert np.allclose(sd, ref, rtol=1e-10, atol=1e-10 * np.abs(sd).max())
            if x == 1e-6:  # f_e has moved by β x (e_c − e_d)/e_d ≈ 1e-6: the jump is f_d's
                assert np.abs(sd - edge).max() / np.abs(n_term).max() == pytest.approx(x ** alpha, rel=1e-4)
    for p in (100.0, 250.0):  # 3p/3 = p exactly: the start check sees this e_d
        ed = m.void_ratios(p)[2]
        m.check_start(np.array([p, p, p, 0.0, 0.0, 0.0]), ed)
        with pytest.raises(InputError, match="outside"):
            m.check_start(np.array([p, p, p, 0.0, 0.0, 0.0]), ed * (1.0 - 1e-9))


@SETTINGS
@given(s=states, name=st.sampled_from(KOL_SETS))
def test_kolymbas_matches_the_tensor_equation(s, name):
    m = kol(name)
    sig, _ = rotated_state(s["p"], s["ratio"], s["lode"], s["angles"])
    ref = kolymbas_rate_tensor(-from_mandel(sig), -from_mandel(s["D"]), get_material(name).params["kolymbas"])
    sd, _ = m.rates(sig, 0.7, s["D"])
    assert np.allclose(sd, -to_mandel(ref), rtol=1e-10, atol=1e-10 * np.abs(sd).max())


@pytest.mark.parametrize("make", [vw, kol])
def test_compression_stiffens_and_stress_rate_signs(make):
    """Engine convention: compressing (D > 0) increases σ; at an isotropic state a pure |D| probe reduces p."""
    m = make()
    sig = np.array([100.0, 100, 100, 0, 0, 0])
    q = state_q(m, sig)
    sd, _ = m.rates(q, 0.7, np.array([1.0, 1, 1, 0, 0, 0]))
    assert np.all(sd[:3] > 0.0) and np.allclose(sd[:3], sd[0])
    sd_ext, _ = m.rates(q, 0.7, -np.array([1.0, 1, 1, 0, 0, 0]))
    assert np.all(sd_ext[:3] < 0.0) and abs(sd_ext[0]) > sd[0]  # unloading is stiffer (N|D| opposes loading)


# ---------------------------------------------------------------------------------------------- rate form
@SETTINGS
@given(s=states, which=st.sampled_from(["kolymbas", "vw", "vw-dens-off"]), jaumann=st.booleans())
def test_form_equals_rates_and_symmetric_finite(s, which, jaumann):
    """rates(D) == H:D + Λ|D| + s0 to round-off (with spin); finite; L has major symmetry; piece 0; metric 1/3."""
    extra = ["jaumann"] if jaumann else []
    m = kol(effects=extra) if which == "kolymbas" else vw(effects=(["density"] if which == "vw" else []) + extra)
    sig, _ = rotated_state(s["p"], s["ratio"], s["lode"], s["angles"])
    e = e_between(m, s["p"], s["frac"]) if isinstance(m, VonWolffersdorff) else 0.7
    q = state_q(m, sig)
    sd, _ = m.rates(q, e, s["D"], s["W"])
    H, lam, s0, metric, piece = m.form(q, e, s["D"], s["W"])
    assert piece == 0 and metric == pytest.approx(1.0 / 3.0)
    assert np.all(np.isfinite(sd)) and np.all(np.isfinite(H)) and np.all(np.isfinite(lam))
    assert np.allclose(sd, H @ s["D"] + lam * np.linalg.norm(s["D"]) + s0, rtol=1e-12, atol=1e-12 * np.abs(sd).max())
    assert np.allclose(H, H.T, rtol=1e-12, atol=1e-12 * np.abs(H).max())
    assert np.all(np.linalg.eigvalsh(H) > 0.0)  # positive stiffness inside the domain
    if not jaumann:
        assert np.all(s0 == 0.0)


@pytest.mark.parametrize("make", [vw, kol])
def test_tangent_against_finite_differences(make):
    rng = np.random.default_rng(1)
    m = make()
    for _ in range(5):
        sig = mandel_rotation(random_rotation(*rng.uniform(0, 6, 3))) @ deviatoric_state(150.0, 0.5, 20.0)
        q = state_q(m, sig)
        D = rng.normal(size=6)
        K = m.tangent(q, 0.7, D)
        K_fd = m.tangent_fd(q, 0.7, D, h=1e-6)
        assert np.allclose(K, K_fd, rtol=1e-6, atol=1e-6 * np.abs(K).max())
        assert not np.allclose(K, m.form(q, 0.7, D)[0])  # the Λ⊗n part matters


@SETTINGS
@given(s=states, k=st.floats(1e-3, 1e3), which=st.sampled_from(["kolymbas", "vw"]))
def test_rate_independence(s, k, which):
    """σ̇(T, e, kD, kW) = k σ̇(T, e, D, W) for k > 0 (PHYSICS §H2: rate independent)."""
    m = kol() if which == "kolymbas" else vw()
    sig, _ = rotated_state(s["p"], s["ratio"], s["lode"], s["angles"])
    q = state_q(m, sig)
    e = e_between(m, s["p"], s["frac"]) if which == "vw" else 0.7
    a, _ = m.rates(q, e, s["D"], s["W"])
    b, _ = m.rates(q, e, k * s["D"], k * s["W"])
    assert np.allclose(b, k * a, rtol=1e-11, atol=1e-11 * k * np.abs(a).max())


@SETTINGS
@given(s=states, k=st.floats(0.25, 20.0))  # k p stays above the floor p_min = 1 kPa
def test_kolymbas_homogeneous_of_degree_one(s, k):
    m = kol()
    sig, _ = rotated_state(s["p"], s["ratio"], s["lode"], s["angles"])
    a, _ = m.rates(sig, 0.7, s["D"])
    b, _ = m.rates(k * sig, 0.7, s["D"])
    assert np.allclose(b, k * a, rtol=1e-11, atol=1e-11 * k * np.abs(a).max())


def test_vw_is_barotropic_not_homogeneous():
    """vw: the isotropic stiffness grows like f_b ∝ (1+e_i)/e_i p^(1−n), not like p (control for the test above)."""
    m = vw(effects=[])  # density off: f_e = f_d = 1, so f_b alone carries the pressure dependence
    D = np.array([1.0, 1, 1, 0, 0, 0])
    r = []
    for p in (100.0, 1000.0):
        sd, _ = m.rates(state_q(m, np.array([p, p, p, 0, 0, 0])), 0.7, D)
        ei = m.void_ratios(p)[0]
        r.append(sd[0] / ((1 + ei) / ei * p ** (1 - m.params["n"])))
    assert r[1] == pytest.approx(r[0], rel=1e-12)


@SETTINGS
@given(s=states, rot=angles, which=st.sampled_from(["kolymbas", "vw"]))
def test_objectivity(s, rot, which):
    """Isotropy: rotating σ and D by any Q rotates σ̇ by Q (and the spin term transforms accordingly)."""
    m = kol() if which == "kolymbas" else vw()
    sig, _ = rotated_state(s["p"], s["ratio"], s["lode"], s["angles"])
    e = e_between(m, s["p"], s["frac"]) if which == "vw" else 0.7
    Q = random_rotation(*rot)
    R = mandel_rotation(Q)
    W3 = np.array([[0, s["W"][2], s["W"][1]], [-s["W"][2], 0, s["W"][0]], [-s["W"][1], -s["W"][0], 0]])
    W3r = Q @ W3 @ Q.T
    Wr = np.array([W3r[1, 2], W3r[0, 2], W3r[0, 1]])
    a, _ = m.rates(state_q(m, sig), e, s["D"], s["W"])
    b, _ = m.rates(state_q(m, R @ sig), e, R @ s["D"], Wr)
    assert np.allclose(b, R @ a, rtol=1e-10, atol=1e-10 * np.abs(a).max())


@pytest.mark.parametrize("make", [vw, kol])
def test_jaumann_rigid_rotation(make):
    """D = 0, spin W: σ̇ = W·σ − σ·W exactly, which keeps every invariant of σ; without the effect σ̇ = 0."""
    m = make()
    sig = mandel_rotation(random_rotation(0.3, 1.1, 2.0)) @ deviatoric_state(120.0, 0.4, 15.0)
    w = np.array([0.2, -0.7, 0.5])
    W3 = np.array([[0, w[2], w[1]], [-w[2], 0, w[0]], [-w[1], -w[0], 0]])
    S = from_mandel(sig)
    sd, _ = m.rates(state_q(m, sig), 0.7, np.zeros(6), w)
    assert np.allclose(sd, to_mandel(W3 @ S - S @ W3), rtol=1e-13, atol=1e-12)
    assert abs(sd[:3].sum()) < 1e-12 and abs(sig @ sd) < 1e-10  # d tr σ/dt = 0, d|σ|²/dt = 0
    m_off = make(effects=[])
    assert np.all(m_off.rates(state_q(m_off, sig), 0.7, np.zeros(6), w)[0] == 0.0)


# ---------------------------------------------------------------------------------------------- bound surface
@pytest.mark.parametrize("sand", ["karlsruhe", "hochstetten", "karlsruhe-fine"])
@pytest.mark.parametrize("p", [50.0, 2000.0])
def test_matsuoka_nakai_critical_state(sand, p):
    """At f_d = 1 (e = e_c(p)) the bound surface is Matsuoka–Nakai: I1 I2/I3 = (9 − sin²φ_c)/(1 − sin²φ_c),
    M_c = 6 sin φ_c/(3 − sin φ_c), M_e = 6 sin φ_c/(3 + sin φ_c), and the flow there is isochoric (tr D = 0)."""
    m = vw(sand)
    phi = math.radians(m.params["phi_c"])
    ec = m.void_ratios(p)[1]
    lodes = np.linspace(0.0, 60.0, 7)
    ls = limit_surface(m, p, lodes, ec)
    mn = (9.0 - math.sin(phi) ** 2) / (1.0 - math.sin(phi) ** 2)
    for th, r in zip(lodes, ls["ratio_s"]):
        s = deviatoric_state(p, r, th)[:3]
        I1, I2, I3 = s.sum(), s[0] * s[1] + s[1] * s[2] + s[0] * s[2], s.prod()
        assert I1 * I2 / I3 == pytest.approx(mn, rel=1e-9)
    assert ls["q"][0] / p == pytest.approx(6 * math.sin(phi) / (3 - math.sin(phi)), rel=1e-9)
    assert ls["q"][-1] / p == pytest.approx(6 * math.sin(phi) / (3 + math.sin(phi)), rel=1e-9)
    assert ls["phi_mc_deg"][[0, -1]] == pytest.approx([m.params["phi_c"]] * 2, rel=1e-9)
    assert np.all(np.abs(ls["dilatancy"]) < 1e-9)
    # density off: the same surface at any e
    off = vw(sand, effects=[])
    assert limit_surface(off, p, lodes, 0.9 * ec)["ratio_s"] == pytest.approx(ls["ratio_s"], rel=1e-10)


@pytest.mark.parametrize("make,e", [(vw, 0.62), (vw, 0.85), (kol, None)])
def test_flow_rule_gives_zero_stress_rate(make, e):
    """On the bound surface the kernel's σ̇ vanishes for D along B = −L⁻¹:Λ (and only there: not for −B)."""
    m = make()
    for th in (0.0, 25.0, 60.0):
        ls = limit_surface(m, 200.0, th, e)
        sig = deviatoric_state(200.0, ls["ratio_s"][0], th)
        B = bound_direction(m, sig, e or 0.0)
        assert np.linalg.norm(B) == pytest.approx(1.0, rel=1e-10)
        scale = np.abs(m.rates(state_q(m, sig), e or 0.0, -B)[0]).max()
        assert np.abs(m.rates(state_q(m, sig), e or 0.0, B)[0]).max() < 1e-8 * scale
        dil = -B[:3].sum() / (math.sqrt(2 / 3) * np.linalg.norm(B - B[:3].mean() * np.r_[1, 1, 1, 0, 0, 0]))
        assert ls["dilatancy"][0] == pytest.approx(dil, rel=1e-12)


def test_density_orders_the_bound_surface():
    """Dense (f_d < 1) sand has a larger limit ratio and dilates, loose (f_d > 1) a smaller one and contracts."""
    m = vw()
    ei, ec, ed = m.void_ratios(100.0)
    r = {k: limit_surface(m, 100.0, [0.0, 30.0, 60.0], e) for k, e in
         (("dense", ed + 0.2 * (ec - ed)), ("critical", ec), ("loose", ec + 0.5 * (ei - ec)))}
    assert np.all(r["dense"]["ratio_s"] > r["critical"]["ratio_s"])
    assert np.all(r["critical"]["ratio_s"] > r["loose"]["ratio_s"])
    assert np.all(r["dense"]["dilatancy"] > 0.05) and np.all(r["loose"]["dilatancy"] < 0.0)
    # the flow rule of hypoplasticity is not associated: the flow and the surface normal differ by tens of degrees
    assert np.all(r["critical"]["flow_angle_deg"] > 10.0)


@pytest.mark.parametrize("lode", [0.0, 30.0, 60.0])
def test_flow_angle_against_the_matsuoka_nakai_normal(lode):
    """Without density the bound surface is the cone I1 I2/I3 = const: its analytic normal ∇(I1 I2/I3) and the flow
    direction B give the angle that limit_surface finds from finite differences of |B|."""
    m = vw(effects=[])
    ls = limit_surface(m, 100.0, lode, 0.7)
    sig = deviatoric_state(100.0, ls["ratio_s"][0], lode)
    s1, s2, s3 = sig[:3]
    I1, I2, I3 = s1 + s2 + s3, s1 * s2 + s2 * s3 + s1 * s3, s1 * s2 * s3
    assert min(s1, s2, s3) > 0.0
    grad = np.zeros(6)  # shear components vanish by symmetry at a principal state
    for i, (sa, sb) in enumerate(((s2, s3), (s1, s3), (s1, s2))):
        # ∂/∂σ_i of I1 I2/I3 with ∂I1 = 1, ∂I2 = sa + sb, ∂I3 = sa sb
        grad[i] = (I2 + I1 * (sa + sb)) / I3 - I1 * I2 * sa * sb / I3 ** 2
    B = bound_direction(m, sig, 0.7)
    angle = math.degrees(math.acos(B @ grad / (np.linalg.norm(B) * np.linalg.norm(grad))))
    assert ls["flow_angle_deg"][0] == pytest.approx(angle, abs=1e-5)
    assert abs(ls["dilatancy"][0]) < 1e-9 and angle > 10.0


def test_kolymbas_bound_surface_is_a_cone():
    m = kol()
    a = limit_surface(m, 50.0, [0.0, 30.0, 60.0])
    b = limit_surface(m, 5000.0, [0.0, 30.0, 60.0])
    assert a["ratio_s"] == pytest.approx(b["ratio_s"], rel=1e-10)
    assert a["phi_mc_deg"][0] > 30.0  # dense Karlsruhe sand (Wu 1992): a dense-sand friction angle
    assert np.all(np.diff(a["ratio_s"]) < 0.0)  # the section is not a circle: largest in compression


# ---------------------------------------------------------------------------------------------- paths
@pytest.mark.parametrize("sand", ["karlsruhe", "toyoura"])
def test_isotropic_compression_stays_on_the_ei_line(sand):
    """Started at e = e_i(p0), isotropic compression follows e = e_i(p) exactly: this checks f_b (PHYSICS §H2)."""
    m = vw(sand)
    ei = m.void_ratios(100.0)[0]
    q0 = m.initial_state(np.array([100.0, 100, 100, 0, 0, 0]), ei)
    t, q, e = strain_path(m, q0, ei, [(0.02, np.array([1.0, 1, 1, 0, 0, 0]) / 3)], rtol=1e-12, atol=1e-12)
    p = q[:, :3].mean(axis=1)
    assert p[-1] > 250.0
    dev = max(abs(e[i] - m.void_ratios(p[i])[0]) for i in range(len(t)))
    assert dev < 1e-9
    # control: started below the line, the state does not follow it (the check can fail)
    t, q, e = strain_path(m, q0, ei - 0.05, [(0.02, np.array([1.0, 1, 1, 0, 0, 0]) / 3)], rtol=1e-10)
    assert abs(abs(e[-1] - m.void_ratios(q[-1, :3].mean())[0]) - 0.05) > 1e-3


def _peak_event(m):
    def dq(t, y):
        D = triaxial_D(m, y[:m.nq], y[m.nq])
        sd, _ = m.rates(y[:m.nq], y[m.nq], D)
        return sd[0] - sd[1]
    dq.direction = -1
    return dq


def test_drained_triaxial_peak_lies_on_the_bound_surface():
    """Drained triaxial compression of Karlsruhe sand (local mixed solver, σ_r = 100 kPa): dense and medium samples
    peak, and at the peak σ̇ = 0, so the state is on the bound surface at the current e and D is its flow direction;
    the peak friction angle grows with density; the loose sample hardens towards the critical state from below."""
    m = vw()
    sig0 = np.array([100.0, 100, 100, 0, 0, 0])
    phi_peak = {}
    for label, e0 in (("dense", 0.60), ("medium", 0.70), ("loose", 0.85)):
        q0 = m.initial_state(sig0, e0)
        sol = drained_triaxial(m, q0, e0, 0.25, events=[_peak_event(m)])
        y_end = sol.y[:, -1]
        assert np.allclose(y_end[1:3], 100.0, rtol=1e-8)  # the radial stress stayed constant
        if label == "loose":
            assert sol.t_events[0].size == 0
            eta = (sol.y[0] - sol.y[1]) / sol.y[:3].mean(axis=0)
            assert np.all(np.diff(eta) > 0.0)
            p_end = y_end[:3].mean()
            assert eta[-1] < 1.2 and eta[-1] > 1.1  # M_c = 1.2 for φ_c = 30°, approached from below
            assert e0 > y_end[m.nq] > m.void_ratios(p_end)[1]  # contracts towards e_c without crossing it
            continue
        assert sol.t_events[0].size == 1
        y = sol.y_events[0][0]
        sig, e = y[:6], y[m.nq]
        p = sig[:3].mean()
        ls = limit_surface(m, p, 0.0, e)
        assert sigma_s_of(sig) / p == pytest.approx(ls["ratio_s"][0], rel=1e-6)
        D = triaxial_D(m, y[:m.nq], e)
        assert -D[:3].sum() / (2 / 3 * (D[0] - D[1])) == pytest.approx(ls["dilatancy"][0], rel=1e-5)
        phi_peak[label] = math.degrees(math.asin((sig[0] - sig[1]) / (sig[0] + sig[1])))
        # after the peak the dense sample softens towards φ_c
        phi_end = math.degrees(math.asin((y_end[0] - y_end[1]) / (y_end[0] + y_end[1])))
        assert 30.0 < phi_end < phi_peak[label]
    assert phi_peak["dense"] > phi_peak["medium"] + 3.0
    assert phi_peak["medium"] > 30.0


@pytest.mark.parametrize("e0", [0.62, 0.75, 0.90])
def test_oedometric_k0_close_to_jaky(e0):
    """Oedometric compression (pure strain control) from p = 10 kPa to σ_v = 1 MPa: K0 ≈ 1 − sin φ_c (±0.04)."""
    m = vw()
    q0 = m.initial_state(np.array([10.0, 10, 10, 0, 0, 0]), e0)
    t, q, _e = strain_path(m, q0, e0, [(0.004, np.array([1.0, 0, 0, 0, 0, 0]))] * 40, rtol=1e-9)
    k = np.searchsorted(q[:, 0], 1000.0)
    assert k < len(t)
    K0 = q[k, 1] / q[k, 0]
    assert abs(K0 - (1 - math.sin(math.radians(30.0)))) < 0.04
    assert np.allclose(q[:, 1], q[:, 2]) and np.all(q[:, 3:6] == 0.0)


# ---------------------------------------------------------------------------------------------- moduli
def test_moduli_probes_reproduce_the_imposed_stress_rate():
    m = vw()
    q = state_q(m, np.array([200.0, 100, 100, 0, 0, 0]))
    for k in (0, 1, 3, 4):
        for sign in (1.0, -1.0):
            ds = np.zeros(6)
            ds[k] = sign
            D = stress_probe(m, q, 0.7, ds)
            assert np.allclose(m.rates(q, 0.7, D)[0], ds, atol=1e-12)


def test_moduli_isotropy_and_direction_dependence():
    m = vw()
    r = tangent_moduli(m, 100.0, 100.0, 0.7)
    for tag in ("", "_plus", "_minus"):
        assert r["E_v" + tag] == pytest.approx(r["E_h" + tag], rel=1e-12)
        assert r["nu_vh" + tag] == pytest.approx(r["nu_hv" + tag], rel=1e-12)
        assert r["nu_hh" + tag] == pytest.approx(r["nu_hv" + tag], rel=1e-12)
        assert r["G_vh" + tag] == pytest.approx(r["G_hh" + tag], rel=1e-12)
        # L is isotropic at p I and Λ ∝ I adds an isotropic strain only, so G = E/(2(1 + ν)) in every variant
        assert r["G_vh" + tag] == pytest.approx(r["E_v" + tag] / (2 * (1 + r["nu_vh" + tag])), rel=1e-10)
    assert r["E_v_minus"] > r["E_v"] > r["E_v_plus"] > 0.0  # unloading stiffer than loading
    a = tangent_moduli(m, 300.0, 100.0, 0.7)
    assert a["E_v"] != pytest.approx(a["E_h"], rel=1e-3)  # stress-induced anisotropy
    assert a["p"] == pytest.approx(500.0 / 3) and a["q"] == 200.0


def test_moduli_closed_form_with_igs_at_h0():
    """igs at h = 0: the response is m_R L, linear, so all three variants coincide. At p I, L = c [I + (a²/9) I⊗I]
    (F = 1, T̂ = I/3): an isotropic solid with 2G = m_R c and K = m_R c (1 + a²/3)/3. c is taken from the 3×3
    reference equation (odd part of its response to a shear probe)."""
    m = vw(effects=["density", "igs"])
    p, e = 150.0, 0.7
    T = -p * np.eye(3)
    shear = np.zeros((3, 3))
    shear[0, 1] = shear[1, 0] = 1.0
    par = public_vw_par(m)
    c = 0.5 * (vw_rate_tensor(T, e, shear, par) - vw_rate_tensor(T, e, -shear, par))[0, 1]
    sphi = math.sin(math.radians(m.params["phi_c"]))
    a2 = (math.sqrt(3) * (3 - sphi) / (2 * math.sqrt(2) * sphi)) ** 2
    G = m.params["mR"] * c / 2.0
    K = m.params["mR"] * c * (1 + a2 / 3) / 3.0
    E = 9 * K * G / (3 * K + G)
    nu = (3 * K - 2 * G) / (2 * (3 * K + G))
    r = tangent_moduli(m, p, p, e, h0=np.zeros(6))
    for tag in ("", "_plus", "_minus"):
        assert r["E_v" + tag] == pytest.approx(E, rel=1e-10)
        assert r["E_h" + tag] == pytest.approx(E, rel=1e-10)
        assert r["nu_vh" + tag] == pytest.approx(nu, rel=1e-10)
        assert r["nu_hh" + tag] == pytest.approx(nu, rel=1e-10)
        assert r["G_vh" + tag] == pytest.approx(G, rel=1e-10)
        assert r["G_hh" + tag] == pytest.approx(G, rel=1e-10)


# ---------------------------------------------------------------------------------------------- traps (§H4)
@pytest.mark.parametrize("make", [vw, kol])
def test_low_pressure_floor(make):
    m = make()
    pm = m.params["p_min"]
    dev = np.array([10.0, -5.0, -5.0, 2.0, 0.0, 1.0])
    D = np.array([0.3, -1.0, 0.2, 0.5, -0.1, 0.0])
    e = 0.7
    for p in (pm * 0.5, 0.0, -20.0):
        q = state_q(m, np.r_[p, p, p, 0, 0, 0] + dev * 0.05)
        sd, qd = m.rates(q, e, D)
        H, lam, _s0, _, _ = m.form(q, e, D)
        assert np.all(np.isfinite(sd)) and np.all(np.isfinite(qd)) and np.all(np.isfinite(H))
        assert m.margins(q, e)[0] < 0.0
        # the substitute: L and Λ of the stress lifted isotropically to p_min, both scaled by w = max(p, 0)/p_min
        lifted = q[:6] + (pm - q[:3].mean()) * np.r_[1, 1, 1, 0, 0, 0]
        L_star, lam_star = m.base_form(lifted, e)
        w = max(q[:3].mean(), 0.0) / pm
        assert w < 1.0
        assert np.allclose(H, w * L_star, rtol=1e-12, atol=1e-15)
        assert np.allclose(lam, w * lam_star, rtol=1e-12, atol=1e-15)
        if p <= 0.0:
            assert np.all(lam == 0.0) and np.all(H == 0.0)  # no stress can change below p = 0: never tensile
    # continuity of the substitute at the floor
    above = m.rates(state_q(m, np.r_[pm, pm, pm, 0, 0, 0] * (1 + 1e-9)), e, D)[0]
    below = m.rates(state_q(m, np.r_[pm, pm, pm, 0, 0, 0] * (1 - 1e-9)), e, D)[0]
    assert np.allclose(above, below, rtol=1e-6)
    assert m.margins(state_q(m, np.r_[2 * pm, 2 * pm, 2 * pm, 0, 0, 0]), e)[0] == pytest.approx(1.0)
    m4 = make(p_min=4.0)
    assert m4.margins(state_q(m4, np.r_[10.0, 10, 10, 0, 0, 0]), e)[0] == pytest.approx(1.5)  # p/p_min − 1
    # with lowp the floor is no limit
    lowp = make(effects=["lowp"])
    assert lowp.margins(state_q(lowp, np.zeros(6)), e)[0] > 0.0
    with pytest.raises(InputError, match="below its floor"):
        m.initial_state(np.r_[0.5 * pm, 0.5 * pm, 0.5 * pm, 0, 0, 0], e)


@SETTINGS
@given(sig=st.lists(st.floats(-500.0, 500.0), min_size=6, max_size=6).map(np.array), e=st.floats(0.05, 3.0),
       D=unit6, W=st.lists(st.floats(-1, 1), min_size=3, max_size=3).map(np.array),
       which=st.sampled_from(["kolymbas", "vw", "vw-igs"]))
def test_any_state_gives_finite_values(sig, e, D, W, which):
    """Outside the domain too (tension, any obliquity, any e): rates, form and margins are finite, never NaN."""
    m = kol() if which == "kolymbas" else vw(effects=["density", "jaumann"] + (["igs"] if which == "vw-igs" else []))
    q = state_q(m, sig, h=1e-4 * D if which == "vw-igs" else None)
    sd, qd = m.rates(q, e, D, W)
    H, lam, s0, _, _ = m.form(q, e, D, W)
    for x in (sd, qd, H, lam, s0, m.margins(q, e)):
        assert np.all(np.isfinite(x))


def test_void_ratio_outside_bounds():
    m = vw()
    p = 100.0
    ei, ec, ed = m.void_ratios(p)
    q = state_q(m, np.array([p, p, p, 0, 0, 0]))
    D = np.array([1.0, -0.2, 0.1, 0, 0, 0.3])
    names = list(m.limits)
    below, above = m.margins(q, ed - 0.02), m.margins(q, ei + 0.02)
    assert below[names.index("e_below_ed")] == pytest.approx(-0.02) and below[names.index("e_above_ei")] > 0
    assert above[names.index("e_above_ei")] == pytest.approx(-0.02) and above[names.index("e_below_ed")] > 0
    # clamped inside the kernels: finite and equal to the response at the bound
    assert np.allclose(m.rates(q, ed - 0.02, D)[0], m.rates(q, ed, D)[0], rtol=1e-13)
    assert np.allclose(m.rates(q, ei + 0.02, D)[0], m.rates(q, ei, D)[0], rtol=1e-13)
    assert np.all(m.form(q, ed, D)[1] == 0.0)  # f_d = 0 at e_d: no |D| term
    for e0 in (ed - 0.01, ei + 0.01):
        with pytest.raises(InputError, match=r"outside \[e_d, e_i\]"):
            m.initial_state(q[:6], e0)
    m.initial_state(q[:6], ec)
    off = vw(effects=[])  # without density e is no input: the margins are not limits and the start is accepted
    assert np.all(off.margins(q, ed - 0.1)[1:3] > 0.0)
    off.initial_state(q[:6], ed - 0.1)


def test_negative_radicand_of_F():
    m = vw()
    sig = np.array([100.0, 0.0, -30.0, 0, 0, 0])  # beyond the tension cutoff
    q = state_q(m, sig)
    assert m.margins(q, 0.7)[list(m.limits).index("F_radicand")] < 0.0
    sd, _ = m.rates(q, 0.7, np.array([1.0, 0.2, -0.5, 0, 0.1, 0]))
    assert np.all(np.isfinite(sd))
    assert m.margins(state_q(m, np.array([100.0, 100, 100, 0, 0, 0])), 0.7)[3] == pytest.approx(1.0)
    with pytest.raises(InputError, match="radicand"):
        m.check_start(sig, 0.7)


# ---------------------------------------------------------------------------------------------- parameters
def test_parameter_checks():
    good = vw_params("karlsruhe")
    for bad, msg in (({"ed0": 0.9}, "ed0 < ec0 < ei0"), ({"ei0": 0.8}, "ed0 < ec0 < ei0"),
                     ({"phi_c": 95.0}, "phi_c"), ({"n": 1.2}, "parameter n"), ({"hs": -1.0}, "hs"),
                     ({"mT": 6.0}, "mT <= mR"), ({"mR": 0.5}, "mR"), ({"alpha": 3.0}, "bound surface"),
                     ({"R": 0.0}, "parameter R"), ({"foo": 1.0}, "unknown parameter")):
        with pytest.raises(InputError, match=msg):
            VonWolffersdorff({**good, **bad})
    with pytest.raises(InputError, match="C1"):
        Kolymbas({"C1": 10.0, "C2": -1.0, "C3": -1.0, "C4": 1.0})
    with pytest.raises(InputError, match="unknown effect"):
        VonWolffersdorff(good, effects=["plasticity"])


def test_registry_effects_and_units():
    m = model_class("vw")(vw_params("karlsruhe"))
    assert m.effects_on == {"base", "density", "jaumann"}  # igs and lowp are off unless asked for
    assert model_class("vw")(vw_params("karlsruhe"), effects=[]).effects_on == {"base"}
    assert m.param_array[1] == pytest.approx(5.8e6)  # hs: MPa -> kPa
    assert m.param_array[0] == pytest.approx(math.radians(30.0))
    assert m.nq == 12 and model_class("kolymbas")(get_material("wu-02").params["kolymbas"]).nq == 6
    assert m.params["R"] == 1e-4 and m.params["p_min"] > 0.0
    with pytest.raises(InputError, match="no parameters for model vw"):
        vw_params(get_material("wu-02"))
    bare = Material("bare", "vw without igs", {"vw": dict(get_material("karlsruhe").params["vw"])})
    with pytest.raises(InputError, match="no intergranular"):
        vw_params(bare, igs=True)
    assert VonWolffersdorff(vw_params(bare, igs=False)).params["mR"] == 5.0  # documented default (typical values)


def test_jit_and_python_paths_agree():
    """The same kernels run compiled and as plain Python (the package tests run both ways); here both in-process."""
    from gshlab.models import hypoplastic as hp
    from gshlab.models.base import k_stress_rate
    m = vw(effects=["density", "igs", "jaumann"])
    q = state_q(m, deviatoric_state(80.0, 0.5, 10.0), h=np.array([3e-5, -1e-5, 0, 2e-5, 0, 0]))
    D, W = np.array([0.4, -1.0, 0.3, 0.1, 0.0, 0.2]), np.array([0.1, 0.0, -0.3])
    sd, qd, H, lam, s0 = np.zeros(6), np.zeros(12), np.zeros((6, 6)), np.zeros(6), np.zeros(6)

    def python(fn):
        return getattr(fn, "py_func", fn)

    _, metric = python(hp.form)(m.kernel_id, m.param_array, m.flags, 0.7, q, D, W, H, lam, s0)
    python(k_stress_rate)(H, lam, s0, metric, D, sd)
    python(hp.state_rates)(m.kernel_id, m.param_array, m.flags, 0.7, q, D, W, sd, qd)
    a, b = m.rates(q, 0.7, D, W)
    assert np.allclose(sd, a, rtol=1e-12) and np.allclose(qd, b, rtol=1e-12, atol=1e-18)


def test_gsh_analytic_moduli_equal_the_engine_stress_probes():
    """GSH's moduli come from the Hessian of its energy at fixed density (PHYSICS §G4); the engine's generic stress
    probes of its rate form with elasticity alone give the same numbers: two independent routes. With the density
    law on, the rate form adds the stiffening of A, B by compaction, −(1 + e)(d ln A/de) σ tr D: a small difference
    in the moduli that change the volume, none in shear."""
    from gshlab.tests_lab.common import build_model

    m = build_model("gsh", "ham-river", effects=["elasticity"])
    dense = build_model("gsh", "ham-river", effects=["elasticity", "density"])
    for sig_v, sig_h in ((200.0, 100.0), (100.0, 100.0), (150.0, 90.0)):
        a, b = m.moduli(sig_v, sig_h, 0.66), tangent_moduli(m, sig_v, sig_h, 0.66)
        for k in ("E_v", "E_h", "G_vh", "G_hh", "nu_vh", "nu_hv", "nu_hh"):
            assert b[k] == pytest.approx(a[k], rel=1e-9), (sig_v, sig_h, k)
        c = tangent_moduli(dense, sig_v, sig_h, 0.66)
        assert c["G_vh"] == pytest.approx(a["G_vh"], rel=1e-9) and c["G_hh"] == pytest.approx(a["G_hh"], rel=1e-9)
        assert 0.0 < abs(c["E_v"] / a["E_v"] - 1.0) < 1e-3
