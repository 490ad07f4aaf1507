"""GSH statics and the rate-form contract (PHYSICS §G1–§G5): energy, stress, stiffness, stability, inversion, moduli,
the Kuwano–Jardine comparison, the limit surface, the presets, and form/rates/tangent consistency of the kernels."""
from __future__ import annotations

import math

import numpy as np
import pytest
from gsh_helpers import preset
from cases import DERANDOMIZE
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gshlab.materials import FITTED_TO_VW, MATERIALS, SEED_ELASTIC
from gshlab.models import gsh
from gshlab.errors import InputError
from gshlab.models.base import k_stress_rate
from gshlab.models.gsh import GSH
from gshlab.models.registry import model_class
from gshlab.tensor import I6, axisym, deviatoric_state, from_mandel, k_spin_term, to_mandel

A_KPA = 4.72e6  # a typical A (kPa): Ham River A0 at e = 0.7
XI = 5.0 / 3.0
HYP = settings(max_examples=60, deadline=None, derandomize=DERANDOMIZE, database=None,
               suppress_health_check=[HealthCheck.too_slow])


def rotation(angles) -> np.ndarray:
    a, b, c = angles
    Rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    Ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    Rx = np.array([[1, 0, 0], [0, math.cos(c), -math.sin(c)], [0, math.sin(c), math.cos(c)]])
    return Rz @ Ry @ Rx


def rotated_state(p, ratio, lode, angles) -> np.ndarray:
    """A principal stress state (p, σ_s/P, Lode angle) turned by three angles: all six Mandel components nonzero."""
    Q = rotation(angles)
    return to_mandel(Q @ from_mandel(deviatoric_state(p, ratio, lode)) @ Q.T)


def random_stable_strains(n, xi=XI, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        sig = rotated_state(rng.uniform(10, 1000), rng.uniform(0, 0.97) * gsh.cone_ratio(xi), rng.uniform(0, 60),
                            rng.uniform(0, math.pi, 3))
        out.append(gsh.elastic_strain_from_stress(sig, A_KPA, xi * A_KPA))
    return out


# ---------------------------------------------------------------------------------------------- §G1, §G2
@pytest.mark.parametrize("u", random_stable_strains(6))
def test_elastic_stress_is_minus_energy_gradient(u):
    A, B = A_KPA, XI * A_KPA
    h = 1e-6 * np.abs(u).max()
    fd = np.array([-(gsh.energy(u + h * e, A, B) - gsh.energy(u - h * e, A, B)) / (2 * h) for e in np.eye(6)])
    pi = gsh.elastic_stress(u, A, B)
    assert np.abs(fd - pi).max() < 1e-7 * np.abs(pi).max()


@pytest.mark.parametrize("u", random_stable_strains(6, seed=1))
def test_stiffness_is_stress_gradient_and_symmetric(u):
    A, B = A_KPA, XI * A_KPA
    h = 1e-6 * np.abs(u).max()
    fd = np.column_stack([(gsh.elastic_stress(u + h * e, A, B) - gsh.elastic_stress(u - h * e, A, B)) / (2 * h)
                          for e in np.eye(6)])
    M = gsh.stiffness(u, A, B)
    assert np.abs(fd - M).max() < 1e-7 * np.abs(M).max()
    assert np.allclose(M, M.T, rtol=0, atol=1e-12 * np.abs(M).max())


def test_stiffness_eigenvalues_at_zero_shear():
    A, B = A_KPA, XI * A_KPA
    delta = 7e-4
    w = np.sort(np.linalg.eigvalsh(-gsh.stiffness(-delta / 3 * I6, A, B)))
    sd = math.sqrt(delta)
    assert np.allclose(w[:5], 2 * A * sd, rtol=1e-12)  # deviatoric, five times
    assert w[5] == pytest.approx(4.5 * B * sd, rel=1e-12)  # isotropic, once


@pytest.mark.parametrize("xi", [1.0, 5.0 / 3.0, 3.0])
def test_stiffness_negative_definite_inside_and_singular_on_the_cone(xi):
    A, B = A_KPA, xi * A_KPA
    for lode in (0.0, 25.0, 60.0):
        for f, sign in ((0.9, -1), (1.0, 0)):
            sig = deviatoric_state(200.0, f * gsh.cone_ratio(xi), lode)
            u = gsh.elastic_strain_from_stress(sig, A, B) if f < 1 else gsh.on_cone_strain(sig, A, B)
            if f == 1:
                assert np.allclose(gsh.elastic_stress(u, A, B), sig, rtol=1e-12, atol=1e-12 * 200)
            M = gsh.stiffness(u, A, B)
            w = np.linalg.eigvalsh(M)
            # det(M) in Mandel form is 8x the seed's closed form 9A^5(2BΔ²−Au_s²)Δ (three shear rows differ)
            assert np.linalg.det(M) == pytest.approx(8 * gsh.det_stiffness_seed(u, A, B), rel=1e-9,
                                                    abs=1e-9 * np.abs(w).max() ** 6)
            if sign < 0:
                assert w.max() < 0 and gsh.stability(u, xi) > 0
            else:
                assert abs(w).min() < 1e-9 * abs(w).max() and gsh.stability(u, xi) == pytest.approx(0, abs=1e-12)


def test_stability_changes_sign_across_the_cone():
    A, B = A_KPA, XI * A_KPA
    u_in = gsh.elastic_strain_from_stress(deviatoric_state(100, 0.99 * gsh.cone_ratio(XI), 30), A, B)
    u_out = gsh.elastic_strain_from_stress(deviatoric_state(100, 0.99 * gsh.cone_ratio(XI), 30), A, B,
                                           branch="unstable")
    assert gsh.stability(u_in, XI) > 0 > gsh.stability(u_out, XI)
    assert np.linalg.eigvalsh(gsh.stiffness(u_out, A, B)).max() > 0  # an unstable direction


# ---------------------------------------------------------------------------------------------- §G3 inversion
@HYP
@given(p=st.floats(1.0, 5000.0), f=st.floats(0.0, 0.999), lode=st.floats(0.0, 60.0),
       angles=st.tuples(*[st.floats(0.0, math.pi)] * 3), xi=st.floats(0.5, 5.0),
       branch=st.sampled_from(["stable", "unstable"]))
def test_inversion_round_trip(p, f, lode, angles, xi, branch):
    if branch == "unstable" and f < 0.05:
        f = 0.05  # the unstable branch starts at Δ → 0 for zero shear
    A, B = A_KPA, xi * A_KPA
    sig = rotated_state(p, f * gsh.cone_ratio(xi), lode, angles)
    u = gsh.elastic_strain_from_stress(sig, A, B, branch)
    assert np.abs(gsh.elastic_stress(u, A, B) - sig).max() < 1e-9 * p
    s = gsh.stability(u, xi)
    assert (s >= -1e-12) if branch == "stable" else (s <= 1e-12)


def test_inversion_branches_meet_on_the_cone():
    A, B = A_KPA, XI * A_KPA
    sig = deviatoric_state(150.0, gsh.cone_ratio(XI), 12.0)
    # the square root of the inversion vanishes there: both branches agree to ~sqrt(machine epsilon)
    stable, unstable = gsh.elastic_strain_from_stress(sig, A, B), gsh.elastic_strain_from_stress(sig, A, B, "unstable")
    assert np.allclose(stable, unstable, rtol=1e-6, atol=0)
    assert np.allclose(stable, gsh.on_cone_strain(sig, A, B), rtol=1e-6, atol=0)


def test_inversion_refuses_outside_the_cone_and_tension():
    A, B = A_KPA, XI * A_KPA
    with pytest.raises(InputError, match="cone"):
        gsh.elastic_strain_from_stress(deviatoric_state(100, 1.01 * gsh.cone_ratio(XI), 0), A, B)
    with pytest.raises(InputError, match="compressive"):
        gsh.elastic_strain_from_stress(-I6 * 10, A, B)


def test_initial_state_checks():
    m = preset()
    for sig, msg in [(deviatoric_state(100, 1.2, 0), "cone"), (-10 * I6, "compressive"),
                     (axisym(100, 0.0) - 5 * I6, "tension")]:
        with pytest.raises(InputError, match=msg):
            m.initial_state(sig, 0.7)
    with pytest.raises(InputError, match="2.17"):
        m.initial_state(100 * I6, 2.5)
    with pytest.raises(InputError, match="Tg0"):
        m.initial_state(100 * I6, 0.7, Tg0=-1.0)
    with pytest.raises(InputError, match="unknown start option"):
        m.initial_state(100 * I6, 0.7, temperature=1.0)
    # a small xi opens the cone wide enough to hold tension: the start is refused on the tension check
    soft = preset(xi=1.0)
    with pytest.raises(InputError, match="tension"):
        soft.initial_state(deviatoric_state(100, 1.3, 60), 0.7)
    q = m.initial_state(axisym(180.0, 90.0), 0.7, Tg0=0.5)
    assert np.allclose(m.stress(q, 0.7), axisym(180.0, 90.0), rtol=1e-12, atol=1e-9)
    assert q[6] == 0.5 and q[7] == 0.7


# ---------------------------------------------------------------------------------------------- §G4 moduli
@pytest.mark.parametrize("sig_v,sig_h", [(100, 100), (100, 45), (300, 120), (50, 90), (400, 250)])
def test_closed_form_moduli_equal_inverted_stiffness(sig_v, sig_h):
    num = gsh.moduli(sig_v, sig_h)
    cf = gsh.moduli_closed_form(sig_v, sig_h)
    for k in num:
        assert num[k] == pytest.approx(cf[k], rel=1e-10), k
    # Eq 36 (Maxwell symmetry) in CSV naming, and Eq 37 with its ν_hh corollary ν_hh = E_h/(2μ) − 1
    assert num["nu_vh"] / num["E_v"] == pytest.approx(num["nu_hv"] / num["E_h"], rel=1e-10)
    mu, Ev, Eh = cf["mu"], num["E_v"], num["E_h"]
    for Ei, Ej, nu_ij in [(Ev, Eh, num["nu_hv"]), (Eh, Ev, num["nu_vh"]), (Eh, Eh, num["nu_hh"])]:
        assert Ei * (6 * mu * nu_ij - Ej) ** 2 == pytest.approx(4 * Ej * (3 * mu - Ei) * (3 * mu - Ej), rel=1e-9,
                                                                abs=1e-12 * (3 * mu) ** 3)
    assert num["nu_hh"] == pytest.approx(Eh / (2 * mu) - 1.0, rel=1e-10)


def test_isotropic_moduli_and_shear_dependence():
    A = 5100e3 * gsh.kj_factor(0.66)
    B = XI * A
    P = 130.0
    iso = gsh.isotropic_moduli(P, A, B)
    num = gsh.moduli(P, P)
    for k in ("E_v", "E_h"):
        assert num[k] == pytest.approx(iso["E_sec"], rel=1e-10)
    assert num["G_vh"] == pytest.approx(iso["mu"], rel=1e-10) and num["G_hh"] == pytest.approx(iso["mu"], rel=1e-10)
    for k in ("nu_vh", "nu_hv", "nu_hh"):
        assert num[k] == pytest.approx(iso["nu"], rel=1e-10)
    # Eq 22 against the numerically inverted stiffness: μ = G, and K, E, ν of the isotropic part of the compliance
    ratio = 0.8
    sig = deviatoric_state(P, ratio, 0.0)
    dep = gsh.shear_dependence(ratio)
    m = gsh.moduli(sig[0], sig[1])
    assert m["G_vh"] / iso["mu"] == pytest.approx(dep["mu"], rel=1e-10)
    u = gsh.elastic_strain_from_stress(sig, A, B)
    delta, us = gsh.compression_and_shear(u)
    K = math.sqrt(delta) * (B + 0.5 * A * us ** 2 / delta ** 2)  # seed Eq 20
    assert K / iso["K"] == pytest.approx(dep["K"], rel=1e-10)


def test_kuwano_jardine_comparison_at_stress_ratio_045():
    """The seed's Fig 6 claim, checked against our own evaluation of the KJ fits (50–400 kPa, e = 0.66).

    Found: the orderings E_v > E_h, ν_vh > ν_hh agree; G_vh = G_hh in the model (KJ: within 20%); magnitudes within
    0.7–1.5 of the fits; but the model's E_v/E_h = 1.30 is weaker than KJ's ≈ 1.78, and its moduli grow as P^(1/3)
    where the fits grow as ≈ P^0.5 (the seed says so for Fig 7).
    """
    P = np.array([50.0, 100.0, 200.0, 400.0])
    model, fits = [], []
    for p in P:
        sv = 3 * p / (1 + 2 * 0.45)
        model.append(gsh.moduli(sv, 0.45 * sv))
        fits.append(gsh.kuwano_jardine(sv, 0.45 * sv))
    for m, k in zip(model, fits):
        assert m["E_v"] > m["E_h"] and k["E_v"] > k["E_h"]
        assert m["nu_vh"] > m["nu_hh"]
        assert m["G_vh"] == pytest.approx(m["G_hh"], rel=1e-12)
        assert abs(k["G_vh"] / k["G_hh"] - 1) < 0.25  # the fits' own split (fabric anisotropy)
        for key in k:
            assert 0.7 < m[key] / k[key] < 1.5, (key, m[key] / k[key])
        assert 1.25 < m["E_v"] / m["E_h"] < 1.35  # the model's stress-induced anisotropy ...
        assert 1.7 < k["E_v"] / k["E_h"] < 1.85  # ... is weaker than the fits
    slope = np.polyfit(np.log(P), np.log([m["E_v"] for m in model]), 1)[0]
    slope_kj = np.polyfit(np.log(P), np.log([k["E_v"] for k in fits]), 1)[0]
    assert slope == pytest.approx(1 / 3, abs=1e-9) and slope_kj == pytest.approx(0.52, abs=1e-9)


def test_model_moduli_scale_with_alpha():
    """With σ = (1−α)π and du = (1−α)dε only (1−α)^(5/2) A0 is observable: the moduli scale as (1−α)^(5/3)."""
    base = gsh.moduli(150, 80)
    soft = gsh.moduli(150, 80, alpha=0.3)
    assert soft["E_v"] / base["E_v"] == pytest.approx(0.7 ** (5 / 3), rel=1e-10)
    assert soft["nu_vh"] == pytest.approx(base["nu_vh"], rel=1e-10)
    m = preset(alpha=0.3)
    A, B = m.stiffness_constants(0.66)
    assert m.moduli(150, 80, 0.66)["G_vh"] == pytest.approx(gsh.moduli_at(150, 80, A, B, 0.3)["G_vh"], rel=1e-10)


# ---------------------------------------------------------------------------------------------- §G3 limit surface
@pytest.mark.parametrize("xi", [1.0, 5.0 / 3.0, 2.5])
def test_limit_surface_every_lode_angle(xi):
    for lode in np.linspace(0.0, 60.0, 7):
        r = gsh.limit_surface(100.0, lode, xi=xi)
        assert r["ratio_s"] == pytest.approx(math.sqrt(2 / xi), rel=1e-12)
        assert r["flow_angle_deg"] < 0.1  # associated flow [seed]
        assert r["dilatancy"] == pytest.approx(math.sqrt(3 / xi), rel=1e-6)  # Drucker–Prager normal
        assert abs(r["null_eigenvalue"]) < 1e-9
        assert r["q"] == pytest.approx(math.sqrt(1.5 * 2 / xi) * 100.0, rel=1e-12)


def test_limit_surface_mohr_coulomb_angle_with_tension_is_capped():
    """ξ < 4/3 puts tension on the cone in extension: sin φ = (σ1−σ3)/(σ1+σ3) > 1 is reported as 90°."""
    assert gsh.limit_surface(100.0, 60.0, xi=1.0)["phi_mc_deg"] == 90.0
    assert gsh.limit_surface(100.0, 0.0, xi=1.0)["phi_mc_deg"] < 90.0


def test_limit_surface_mohr_coulomb_angles_for_xi_5_3():
    assert gsh.limit_surface(100.0, 0.0)["phi_mc_deg"] == pytest.approx(33.2458, abs=1e-3)
    assert gsh.limit_surface(100.0, 60.0)["phi_mc_deg"] == pytest.approx(59.7712, abs=1e-3)
    assert preset().limit_surface(250.0, 30.0, 0.7)["ratio_s"] == pytest.approx(1.0954451, rel=1e-7)


def test_flow_direction_is_the_seed_formula():
    """Seed §III.F: du ∥ (sqrt(B/2A) σ⁰/σ_s − I/3) dΔ at yield, a null vector of M."""
    A, B = A_KPA, XI * A_KPA
    sig = deviatoric_state(100.0, gsh.cone_ratio(XI), 20.0)
    u = gsh.on_cone_strain(sig, A, B)
    dev = sig - sig[:3].mean() * I6
    du = math.sqrt(B / (2 * A)) * dev / np.linalg.norm(dev) - I6 / 3
    M = gsh.stiffness(u, A, B)
    assert np.linalg.norm(M @ du) < 1e-9 * np.abs(M).max() * np.linalg.norm(du)


def test_flow_surface_is_the_derived_steady_state():
    """|H⁻¹Λ|_ε = 1 (§G5) found by root search reproduces the steady drained state the presets were derived from."""
    d = gsh.derive_transport_defaults(30.0, e0=0.7)
    m = preset(effects=["relaxation"], **d.params)
    r = m.flow_surface(100.0 / (1.0 - d.M_c / 3.0), 0.0, 0.7)
    assert r["bounded_by"] == "flow"
    assert r["ratio_s"] == pytest.approx(math.sqrt(2 / 3) * d.M_c, rel=1e-9)
    D = d.D_direction
    assert r["dilatancy"] == pytest.approx(-D[:3].sum() / (math.sqrt(2 / 3) * np.linalg.norm(D - D[:3].mean() * I6)),
                                           rel=1e-7)
    assert r["phi_mc_deg"] == pytest.approx(30.0, abs=1e-7)
    assert 20.0 < r["flow_angle_deg"] < 45.0  # non-associated, unlike the elastic flow at the stability cone


def test_flow_surface_shrinks_with_pressure_until_stress_saturation():
    m = preset(**gsh.derive_transport_defaults(30.0, e0=0.7).params)  # the steady-state derivation of §G6
    low, mid, high = (m.flow_surface(p, 30.0, 0.7) for p in (50.0, 200.0, 400.0))
    assert low["bounded_by"] == "stability" and low["ratio_s"] == pytest.approx(gsh.cone_ratio(XI), rel=1e-12)
    assert mid["bounded_by"] == high["bounded_by"] == "flow"
    assert gsh.cone_ratio(XI) > mid["ratio_s"] > high["ratio_s"] > 0
    with pytest.raises(InputError, match="saturation"):
        m.flow_surface(2000.0, 0.0, 0.7)
    with pytest.raises(InputError, match="tg_stationary"):
        preset(effects=["relaxation", "tg_dynamic"]).flow_surface(100.0, 0.0, 0.7)


# ---------------------------------------------------------------------------------------------- model class
def test_registry_and_effect_rules():
    assert model_class("gsh") is GSH
    m = preset()
    assert m.effects_on == {"elasticity", "relaxation", "tg_stationary", "density", "convective"}
    assert preset(effects=["relaxation"]).effects_on == {"elasticity", "relaxation", "tg_stationary"}
    assert preset(effects=["relaxation", "tg_dynamic"]).effects_on == {"elasticity", "relaxation", "tg_dynamic"}
    with pytest.raises(InputError, match="not both"):
        preset(effects=["relaxation", "tg_dynamic", "tg_stationary"])
    with pytest.raises(InputError, match="viscosity"):
        preset(effects=["viscosity"])
    with pytest.raises(InputError, match="unknown effect"):
        preset(effects=["plasticity"])
    labels = {e.name: e.label for e in GSH.effects}
    assert "[unverified]" in labels["ext_density_B"] and "[unverified]" in labels["ext_alpha1"]
    assert not any(e.default for e in GSH.effects if e.name.startswith("ext_") or e.name in ("viscosity",
                                                                                             "tg_dynamic"))
    with pytest.raises(InputError, match="e_close < e_loose"):
        preset(e_close=1.2, e_loose=1.0)
    with pytest.raises(InputError, match="outside"):
        preset(alpha=1.0)


def test_viscous_stress_for_the_audit():
    m = preset(eta=3.0, zeta=5.0)
    D = np.array([2.0, -0.5, 0.3, 0.1, -0.2, 0.4])
    tr = D[:3].sum()
    eta_g = m.params["gamma"] * m.params["c"] ** 2
    dev = D - tr / 3 * I6
    expect = (3.0 + eta_g) * dev + (5.0 + m.params["epsilon"] * eta_g) * tr * I6
    assert np.allclose(m.viscous_stress(D), expect, rtol=1e-13)


# ---------------------------------------------------------------------------------------------- presets
SANDS = ["karlsruhe", "hochstetten", "toyoura", "hostun", "karlsruhe-fine"]


@pytest.mark.parametrize("name", SANDS + ["ham-river", "ballotini"] + [s + "-gshfit" for s in SANDS])
def test_every_preset_carries_gsh_and_its_derivation_holds(name):
    mat = MATERIALS[name]
    m = GSH(mat.params["gsh"])
    phi_c = mat.params["vw"]["phi_c"] if "vw" in mat.params else 28.0
    d = gsh.derive_transport_defaults(phi_c, xi=m.params["xi"], A0=m.params["A0"], e0=mat.e0)
    # the vw-fitted sets: FITTED_TO_VW's values instead of the derivation's; the seed-elastic sets: the closed form,
    # but λ, λ1 derived with the effects of a lab run (SEED_ELASTIC, checked by tests/test_gsh_fit.py) at its λ1/λ
    fitted = FITTED_TO_VW[name.removesuffix("-gshfit")][0] if name.endswith("-gshfit") else {}
    lam, lam1, _, _ = SEED_ELASTIC[name.removesuffix("-gshfit")]
    for k, v in d.params.items():
        assert m.params[k] == pytest.approx(fitted.get(k, {"lam": lam, "lam1": lam1}.get(k, v)), rel=6e-4), k
    assert lam1 / lam == pytest.approx(d.q_r, rel=2e-4)
    assert "[derived]" in mat.source["gsh"] and "[seed" in mat.source["gsh"]
    assert mat.source["gsh"].startswith("vw-fitted GSH set" if fitted else "Seed-elastic GSH set")
    # the derivation's steady drained state: rates vanish there, σ_r = 100 kPa and q/p = M_c
    fixed = preset(name, effects=["relaxation"], **d.params)
    u0, delta = gsh.steady_state_constant_D(d.D_direction, **{k: d.params[k] for k in
                                                               ("alpha", "lam", "lam1", "c", "epsilon")})
    q = np.concatenate([u0 - delta / 3 * I6, [0.0, mat.e0]])
    sig = fixed.stress(q, mat.e0)
    assert sig[1] == pytest.approx(100.0, rel=1e-10)
    assert (sig[0] - sig[1]) / sig[:3].mean() == pytest.approx(d.M_c, rel=1e-10)
    sd, qd = fixed.rates(q, mat.e0, d.D_direction)
    assert np.abs(sd).max() < 1e-9 * np.abs(fixed.form(q, mat.e0, d.D_direction)[0]).max()
    assert np.abs(qd[:6]).max() < 1e-12
    assert d.M_c == pytest.approx(gsh.mc_triaxial_ratio(phi_c)) and d.K0 == pytest.approx(1 - math.sin(math.radians(
        phi_c)))
    if not fitted:
        assert gsh.oedometric_K0(m.params["xi"], m.params["lam1"] / m.params["lam"]) == pytest.approx(d.K0,
                                                                                                    rel=2e-3)


def test_derivation_refuses_a_critical_state_outside_the_cone():
    with pytest.raises(InputError, match="cone"):
        gsh.derive_transport_defaults(36.0)


# ---------------------------------------------------------------------------------------------- kernels
ALL_FLAGS = [e.name for e in GSH.effects if e.name != "viscosity"]


def _model_with(effects) -> GSH:
    effects = [e for e in effects if e != "tg_stationary" or "tg_dynamic" not in effects]
    return preset(effects=effects, alpha=0.2, alpha1=150.0)


finite = st.floats(-1.0, 1.0)


@HYP
@given(u=st.lists(finite, min_size=6, max_size=6), tg=st.floats(-1.0, 1e3), e=st.floats(-0.99, 3.0),
       D=st.lists(st.floats(-1e3, 1e3), min_size=6, max_size=6), W=st.lists(st.floats(-1e3, 1e3), min_size=3,
                                                                             max_size=3),
       bits=st.integers(0, (1 << 9) - 1))
def test_kernels_stay_finite_for_any_finite_input(u, tg, e, D, W, bits):
    """No NaN or inf even far outside the physical domain (Δ ≤ 0, tension, e beyond the void-ratio law)."""
    m = preset()
    flags = bits & ~(1 << gsh.VISCOSITY)
    q = np.array(u + [tg, e])
    D, W = np.array(D), np.array(W)
    out = [np.zeros(6), np.zeros(8), np.zeros((6, 6)), np.zeros(6), np.zeros(6), np.zeros(4), np.zeros(6)]
    mid = m.kernel_id
    gsh.stress(mid, m.param_array, flags, e, q, out[0])
    piece, metric = gsh.form(mid, m.param_array, flags, e, q, D, W, out[2], out[4], out[6])
    k_stress_rate(out[2], out[4], out[6], metric, D, out[3])
    gsh.state_rates(mid, m.param_array, flags, e, q, D, W, out[3], out[1])
    gsh.margins(mid, m.param_array, flags, e, q, out[5])
    for o in out:
        assert np.all(np.isfinite(o))
    assert math.isfinite(metric) and piece == 0


def _admissible(draw_f, lode, angles, p, e, tg):
    sig = rotated_state(p, draw_f * gsh.cone_ratio(XI), lode, angles)
    return sig, e, tg


state = st.tuples(st.floats(0.0, 0.95), st.floats(0.0, 60.0), st.tuples(*[st.floats(0.0, math.pi)] * 3),
                  st.floats(5.0, 2000.0), st.floats(0.55, 1.0), st.floats(0.0, 5.0))
rate = st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6).filter(lambda d: np.linalg.norm(d) > 1e-3)
spin = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3)
effect_sets = st.lists(st.sampled_from(ALL_FLAGS), unique=True)


@HYP
@given(s=state, D=rate, W=spin, effects=effect_sets)
def test_rate_form_has_one_piece_the_metric_epsilon_and_a_cone_term_with_stationary_relaxation(s, D, W, effects):
    m = _model_with(effects)
    sig, e, tg = _admissible(*s)
    if "ext_density_B" in m.effects_on and not m.params["e_close"] < e < m.params["e_loose"]:
        e = 0.5 * (m.params["e_close"] + m.params["e_loose"])
    q = m.initial_state(sig, e, Tg0=tg)
    H, lam, s0, metric, piece = m.form(q, e, np.array(D), np.array(W))
    assert metric == m.params["epsilon"] and piece == 0
    if "relaxation" in m.effects_on and "tg_dynamic" not in m.effects_on:
        assert np.abs(lam).max() > 0
    else:
        assert not np.any(lam)


@HYP
@given(s=state, D=rate, W=spin, effects=effect_sets)
def test_analytic_tangent_matches_finite_differences(s, D, W, effects):
    m = _model_with(effects)
    sig, e, tg = _admissible(*s)
    if "ext_density_B" in m.effects_on:
        e = 0.8
    q = m.initial_state(sig, e, Tg0=tg)
    K = m.tangent(q, e, np.array(D), np.array(W))
    K_fd = m.tangent_fd(q, e, np.array(D), np.array(W), h=1e-6)
    assert np.abs(K - K_fd).max() < 1e-6 * np.abs(K).max()


@HYP
@given(s=state, D=rate, W=spin, k=st.floats(1e-3, 1e3))
def test_stationary_rates_are_homogeneous_of_degree_one(s, D, W, k):
    """Rate independence of the stationary limit: (D, W) → k(D, W) scales every rate by k."""
    m = preset()
    sig, e, _ = _admissible(*s)
    q = m.initial_state(sig, e)
    D, W = np.array(D), np.array(W)
    sd, qd = m.rates(q, e, D, W)
    sdk, qdk = m.rates(q, e, k * D, k * W)
    assert np.allclose(sdk, k * sd, rtol=1e-12, atol=1e-12 * k * np.abs(sd).max())
    assert np.allclose(qdk, k * qd, rtol=1e-12, atol=1e-12 * k * np.abs(qd).max())


@HYP
@given(s=state, W=spin)
def test_pure_spin_rotates_the_stress(s, W):
    """Objectivity of the convective term: D = 0 gives dσ/dt = W·σ − σ·W exactly."""
    m = preset(effects=["relaxation", "density", "convective", "ext_alpha1"], alpha1=200.0)
    sig, e, _ = _admissible(*s)
    q = m.initial_state(sig, e)
    W = np.array(W)
    sd, _ = m.rates(q, e, np.zeros(6), W)
    expect = np.zeros(6)
    k_spin_term(m.stress(q, e), W, expect)
    assert np.abs(sd - expect).max() <= 1e-11 * np.abs(sig).max() * (np.abs(W).max() + 1e-300)


@pytest.mark.parametrize("effects", [None, ["relaxation", "tg_dynamic", "density", "convective"],
                                     ["relaxation", "density", "ext_density_B", "ext_alpha1"]])
def test_rates_are_the_time_derivative_of_the_stress_function(effects):
    """dσ/dt from ``rates`` against a central difference of σ(e(t), q(t)) along the model's own q̇, ė."""
    m = preset(effects=effects, alpha=0.25, alpha1=120.0)
    e = 0.8
    q = m.initial_state(rotated_state(140.0, 0.6, 17.0, (0.3, 1.1, 2.0)), e, Tg0=0.7)
    D = np.array([0.8, -0.3, 0.1, 0.2, -0.4, 0.25])
    W = np.array([0.3, -0.2, 0.5])
    sd, qd = m.rates(q, e, D, W)
    ed = -(1 + e) * D[:3].sum()
    h = 1e-7
    fd = (m.stress(q + h * qd, e + h * ed) - m.stress(q - h * qd, e - h * ed)) / (2 * h)
    assert np.abs(fd - sd).max() < 1e-6 * np.abs(sd).max()


def test_alpha_is_degenerate_with_A0():
    """(α, A0) and (α', A0 ((1−α)/(1−α'))^(5/2)) give the same stress and stress rate, with u' = u (1−α')/(1−α)."""
    a1, a2 = 0.0, 0.45
    m1 = preset(alpha=a1, alpha1=80.0, effects=["relaxation", "density", "convective", "ext_alpha1"])
    m2 = preset(alpha=a2, A0=m1.params["A0"] * ((1 - a1) / (1 - a2)) ** 2.5, alpha1=80.0,
                effects=["relaxation", "density", "convective", "ext_alpha1"])
    sig = rotated_state(220.0, 0.7, 40.0, (0.1, 0.7, 1.3))
    q1, q2 = m1.initial_state(sig, 0.7), m2.initial_state(sig, 0.7)
    assert np.allclose(q2[:6], q1[:6] * (1 - a2) / (1 - a1), rtol=1e-9)
    D = np.array([1.0, -0.2, -0.5, 0.3, 0.0, -0.1])
    W = np.array([0.2, 0.0, -0.4])
    (s1, d1), (s2, d2) = m1.rates(q1, 0.7, D, W), m2.rates(q2, 0.7, D, W)
    assert np.allclose(s1, s2, rtol=1e-9, atol=1e-9 * np.abs(s1).max())
    assert np.allclose(d2[:6], d1[:6] * (1 - a2) / (1 - a1), rtol=1e-9, atol=1e-12)


def test_margins():
    m = preset()
    names = dict(zip(GSH.limits, m.margins(m.initial_state(axisym(150, 100), 0.7), 0.7)))
    assert set(names) == {"delta", "stability", "tension", "void_ratio"} and min(names.values()) > 0
    A, B = m.stiffness_constants(0.7)
    # delta margin: Δ in units of the isotropic compression at atmospheric pressure
    q = m.initial_state(gsh.P_ATM * I6, 0.7)
    assert m.margins(q, 0.7)[0] == pytest.approx(1.0, rel=1e-12)
    # stability: bounded, 0 on the cone, negative beyond it
    sig_cone = deviatoric_state(100.0, gsh.cone_ratio(XI), 0.0)
    q = np.concatenate([gsh.on_cone_strain(sig_cone, A, B), [0.0, 0.7]])
    assert m.margins(q, 0.7)[1] == pytest.approx(0.0, abs=1e-12)
    q = np.concatenate([gsh.elastic_strain_from_stress(deviatoric_state(100.0, 1.0, 0.0), A, B, "unstable"),
                        [0.0, 0.7]])
    assert -1.0 <= m.margins(q, 0.7)[1] < 0
    # tension margin crosses zero with the smallest principal stress (possible when xi < 4/3)
    soft = preset(xi=1.0)
    A1, B1 = soft.stiffness_constants(0.7)
    for ratio, sign in ((1.3, -1), (1.15, 1)):  # tension beyond sqrt(3/2) in extension
        q = np.concatenate([gsh.elastic_strain_from_stress(deviatoric_state(100.0, ratio, 60.0), A1, B1),
                            [0.0, 0.7]])
        assert np.sign(soft.margins(q, 0.7)[2]) == sign
    # Δ < 0 (the stress-free state crossed): the delta margin is negative and every kernel finite
    q = np.concatenate([1e-4 * I6, [0.0, 0.7]])
    assert m.margins(q, 0.7)[0] < 0 and np.all(np.isfinite(m.rates(q, 0.7, np.ones(6))[0]))
