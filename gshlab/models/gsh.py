"""Granular Solid Hydrodynamics (Jiang & Liu) at a homogeneous material point (PHYSICS §G1–§G6).

Physics
-------
Energy w = sqrt(Δ)(2/5 B Δ² + A u_s²) of the elastic strain u (§G1); elastic stress π = −∂w/∂u; stiffness
M = ∂π/∂u (§G2); stability (convex w) iff u_s²/Δ² ≤ 2B/A, the Drucker–Prager cone σ_s/P = sqrt(2A/B) (§G3).
Transient elasticity (§G5)::

    du/dt = (1−α) D_g − λ T_g u⁰ − λ1 T_g (tr u) I − (u L + Lᵀ u),     σ = (1−α) π(u; A(e), B(e))

with T_g either stationary, T_g = c |D_g|_ε (rate independent), or dynamic, h dT_g/dt = η_g D⁰:D⁰ + ζ_g (tr D)² − γ T_g²
(η_g = γ c², ζ_g = ε η_g; stiff).

Conventions
-----------
At the engine boundary (base.py): Mandel 6-vectors, stress and strain rate compression positive, kPa. GSH's own
convention [seed] has stress compression positive and strain *extension* positive, so only the strain rate flips:
D_g = −D. The spin W = (w23, w13, w12) is the physical one, skew(∇v), as in :func:`gshlab.tensor.k_spin_term`.
The state q = [u (6), T_g (1), e_s (1)]:

* ``elastic_strain`` u, stored in the **GSH convention** (extension positive, Δ = −tr u > 0 in compression);
* ``granular_temperature`` T_g in 1/s (the seed leaves its energy scale open; with c dimensionless T_g = |D|_ε in
  the stationary limit). It evolves only in the ``tg_dynamic`` mode and is unused otherwise;
* ``stiffness_void_ratio`` e_s: the void ratio at which A, B are taken when ``density`` is off (constant = e0), so
  that the stress σ(e, q) and its rate stay consistent; with ``density`` on A, B follow the current e.

Units: A0 in MPa publicly (kPa in the kernels), λ, λ1, c, ε, α, α1 dimensionless (only λc, λ1c matter in the
stationary limit), h, γ, η, ζ in kPa·s (h/(2γc) is the strain over which T_g settles).

Rate form (engine convention, D compression positive), for the model contract::

    dσ/dt = H:D + Λ |D|_ε + s0,   u̇ = J:D + T_g r + W·u − u·W,   σ̇ = N:u̇ − (1+e) (d ln A/de) σ tr D

N = ∂σ/∂u = (1−α) M (plus the ext_alpha1 partner), J = −(1−α) 1 [+ u D + D u convective] [+ α1 I ⊗ u⁰],
r = −(λ u⁰ + λ1 (tr u) I). Stationary T_g: H = N J + density, Λ = c N r, metric ε. Dynamic T_g: Λ = 0 and the T_g
term goes into s0.

Viscous stress, (η + η_g) D⁰ + (ζ + ζ_g)(tr D) I, depends on D itself and not on the state, so no state-based rate
form can carry it exactly (its rate would need dD/dt). It is therefore **not** fed back: ``viscous_stress`` gives
its size for the audit of a run, and the effect ``viscosity`` refuses to be switched on.

The effects ``ext_density_B`` and ``ext_alpha1`` are **[unverified] later literature** (PHYSICS §G6), off by default.
"""
from __future__ import annotations

import math

import numpy as np

from ..jit import kernel, scratch6, scratch66
from ..tensor import (I6, SQRT2, axisym, dev_of, deviatoric_state, k_metric_norm, k_spin_term, metric_norm,
                      principal_values)
from .base import AuditPlan, Effect, Kernels, Model, Param, Variable, limit_state, offsets
from ..errors import InputError
from .gsh_steady import (  # noqa: F401  (re-exported: the closed forms of §G6 belong to this model's API)
    KJ_E_MAX,
    KJ_F_REF,
    TransportDefaults,
    cone_ratio,
    critical_state_alpha1,
    derive_transport_defaults,
    elastic_uniaxial_K0,
    jaky_K0,
    kj_factor,
    mc_triaxial_ratio,
    oedometric_K0,
    oedometric_qr,
    ratio_of_x,
    steady_state_constant_D,
    x_of_ratio,
)

# the parameters in the order of the packed array par, and where each one is in it (par[GSH_PAR.alpha])
#: the ranges (Param.why) where the model is numerically meaningful, each probed at both ends (tests/test_promises.py)
_RATE_WHY = ("above it the relaxation is stiff against the loading (λ = 1e7: 1.5e5 steps in 5 % drained triaxial "
             "strain); published and derived values up to about 2000")
_VISC_WHY = "a viscous stress of 1 GPa (the engine's stress range) at a strain rate of 1/s"
GSH_PARAMETERS = (
    Param("A0", "MPa", 1e-3, 1e7, "energy coefficient A at e = 0.66 (A = A0 (2.17-e)^2/(1.3736(1+e)))",
          internal_scale=1000.0, low_open=False, high_open=False,
          why="from the error control's stress floor (1 kPa) to a stiffer-than-diamond 10 TPa"),
    Param("xi", "-", 1e-3, 1e3, "B/A; stability cone sigma_s/P = sqrt(2/xi)", low_open=False, high_open=False,
          why="the stability cone σ_s/P = √(2/ξ) between 0.045 and 45: narrower than the stress resolution, or "
              "wider than any stress state reaches"),
    Param("alpha", "-", 0.0, 0.9999, "sigma = (1-alpha) pi, du/dt = (1-alpha) D + ...", low_open=False,
          high_open=False, why="(1 − α)^(5/2) scales the stiffness a material point sees: 1e-10 at the upper end"),
    Param("lam", "-", 0.0, 1e6, "deviatoric relaxation rate / T_g (1/tau = lam T_g)", low_open=False,
          high_open=False, why=_RATE_WHY),
    Param("lam1", "-", 0.0, 1e6, "volumetric relaxation rate / T_g (1/tau1 = lam1 T_g)", low_open=False,
          high_open=False, why=_RATE_WHY),
    Param("c", "-", 0.0, 1e4, "stationary T_g = c |D|_eps (c = sqrt(eta_g/gamma))", low_open=False,
          high_open=False, why="λc and λ1c are what a material point sees (PHYSICS §G5): c = 1 by convention"),
    Param("epsilon", "-", 0.0, 1e4, "zeta_g/eta_g: weight of tr D in |D|_eps", low_open=False, high_open=False,
          why="|D|_eps weighs tr D by ε: beyond 1e4 the deviatoric part no longer enters in double precision"),
    Param("h", "kPa s", 1e-12, 1e6, "T_g heat capacity (tg_dynamic); T_g settles within h/(2 gamma c)",
          low_open=False, high_open=False,
          why="T_g settles within h/(2γc) of strain: below 1e-12 kPa s faster than any step resolves, above 1e6 "
              "slower than any test"),
    Param("gamma", "kPa s", 1e-6, 1e6, "T_g dissipation (tg_dynamic); eta_g = gamma c^2", low_open=False,
          high_open=False, why="with h, the time T_g settles in: see h"),
    Param("eta", "kPa s", 0.0, 1e9, "shear viscosity (audit only)", low_open=False, high_open=False,
          why=_VISC_WHY),
    Param("zeta", "kPa s", 0.0, 1e9, "bulk viscosity (audit only)", low_open=False, high_open=False,
          why=_VISC_WHY),
    Param("alpha1", "-", 0.0, 1e4, "[unverified] cross coefficient of ext_alpha1", low_open=False,
          high_open=False, why="[unverified] effect: probed up to 1e4"),
    Param("e_loose", "-", 0.0, 10.0, "[unverified] void ratio of random loose packing (ext_density_B)",
          high_open=False, why="a void ratio of a granular packing (the loosest sands reach about 2)"),
    Param("e_close", "-", 0.0, 10.0, "[unverified] void ratio of random close packing (ext_density_B)",
          high_open=False, why="a void ratio of a granular packing"),
)
GSH_PAR = offsets(GSH_PARAMETERS)
# the state variables in the order of q, and where each one starts in it
GSH_STATE_VARIABLES = (
    Variable("elastic_strain", 6, "-", 1e-5, "u, GSH convention: extension positive, Delta = -tr u > 0"),
    Variable("granular_temperature", 1, "1/s", 1e-3, "T_g (evolves in tg_dynamic only)"),
    Variable("stiffness_void_ratio", 1, "-", 1.0, "void ratio of A, B while density is off (= e0, constant)"),
)
GSH_STATE = offsets(GSH_STATE_VARIABLES)
_TG, _ES = GSH_STATE.granular_temperature, GSH_STATE.stiffness_void_ratio
# effect bits and masks
(ELASTICITY, RELAXATION, TG_STATIONARY, TG_DYNAMIC, DENSITY, CONVECTIVE, VISCOSITY, EXT_DENSITY_B,
 EXT_ALPHA1) = range(9)
_F_RELAX = 1 << RELAXATION
_F_TGDYN = 1 << TG_DYNAMIC
_F_DENSITY = 1 << DENSITY
_F_CONV = 1 << CONVECTIVE
_F_EXTB = 1 << EXT_DENSITY_B
_F_ALPHA1 = 1 << EXT_ALPHA1

#: exponent of the packing law of ext_density_B [unverified]
PACKING_EXPONENT = 0.15
#: atmospheric pressure (kPa), the scale of the ``delta`` margin
P_ATM = 101.325
# Δ is floored (only outside the physical domain) so that every kernel stays finite for any finite input
_DELTA_REL_FLOOR = 1e-9
_DELTA_ABS_FLOOR = 1e-30


# ---------------------------------------------------------------------------------------------- elastic kernels
@kernel(inline=True)
def k_shear(u):
    """(tr u / 3, Δ, Δ floored for the energy, u_s) without storing u⁰ = u − (tr u / 3) I. Δ = −tr u (GSH
    convention)."""
    m = (u[0] + u[1] + u[2]) / 3.0
    us = 0.0
    for i in range(6):
        d = u[i] - m if i < 3 else u[i]
        us += d * d
    us = math.sqrt(us)
    delta = -3.0 * m
    return m, delta, max(delta, _DELTA_REL_FLOOR * us, _DELTA_ABS_FLOOR), us


@kernel(counted=False)
def k_energy(u, A, B):
    """w = sqrt(Δ)(2/5 B Δ² + A u_s²) [seed Eq 7, PHYSICS §G1] (kPa when A, B are)."""
    _, _, d, us = k_shear(u)
    return math.sqrt(d) * (0.4 * B * d * d + A * us * us)


@kernel(inline=True)
def k_elastic_stress(u, A, B, out):
    """π = −∂w/∂u = sqrt(Δ)(B Δ I − 2A u⁰) + A u_s²/(2 sqrt(Δ)) I, compression positive [seed Eq 8, §G1]."""
    m, _, d, us = k_shear(u)
    sd = math.sqrt(d)
    iso = B * d * sd + A * us * us / (2.0 * sd)
    for i in range(6):
        out[i] = -2.0 * A * sd * (u[i] - m if i < 3 else u[i])
    for i in range(3):
        out[i] += iso


@kernel(counted=False)
def k_stiffness(u, A, B, out):
    """M = ∂π/∂u (Mandel 6x6) [seed Eq 25, §G2]: negative definite where stable (π compression +, u extension +).

    M = sqrt(Δ)[(A u_s²/(4Δ²) + 4A/3 − 3B/2) I⊗I − 2A 1 + A (u⊗I + I⊗u)/Δ], u the full elastic strain.
    """
    _, _, d, us = k_shear(u)
    sd = math.sqrt(d)
    c0 = A * us * us / (4.0 * d * d) + 4.0 * A / 3.0 - 1.5 * B
    for a in range(6):
        for b in range(6):
            out[a, b] = 0.0
        out[a, a] = -2.0 * A * sd
    for a in range(3):
        for b in range(3):
            out[a, b] += sd * c0
    for a in range(6):
        for b in range(3):
            out[a, b] += sd * A * u[a] / d
            out[b, a] += sd * A * u[a] / d


@kernel(inline=True)
def k_kj_factor(e):
    """(A/A0, d ln A/de) of the seed's void-ratio law (PHYSICS §G4), guarded to stay finite for any e."""
    g = KJ_E_MAX - e
    one = max(1.0 + e, 1e-12)
    return g * g / (KJ_F_REF * one), -2.0 * g / max(g * g, 1e-24) - 1.0 / one


@kernel(inline=True)
def k_packing_factor(e, e_loose, e_close):
    """(B/B0, d ln B/de) of the [unverified] packing law ((ρ − ρ_ℓ)/(ρ_cp − ρ))^0.15, ρ ∝ 1/(1+e) (PHYSICS §G6).

    (ρ − ρ_ℓ)/(ρ_cp − ρ) = (e_ℓ − e)(1 + e_cp)/((e − e_cp)(1 + e_ℓ)); A = B/ξ takes the same factor.
    """
    num = max(e_loose - e, 1e-12)
    den = max(e - e_close, 1e-12)
    ratio = num * (1.0 + e_close) / (den * (1.0 + e_loose))
    return ratio ** PACKING_EXPONENT, PACKING_EXPONENT * (-1.0 / num - 1.0 / den)


@kernel(counted=False)
def k_sym_product(a, b, out):
    """out = a·b + b·a of two symmetric tensors (Mandel in and out)."""
    r = 1.0 / SQRT2
    a11, a22, a33, a23, a13, a12 = a[0], a[1], a[2], a[3] * r, a[4] * r, a[5] * r
    b11, b22, b33, b23, b13, b12 = b[0], b[1], b[2], b[3] * r, b[4] * r, b[5] * r
    out[0] = 2.0 * (a11 * b11 + a12 * b12 + a13 * b13)
    out[1] = 2.0 * (a12 * b12 + a22 * b22 + a23 * b23)
    out[2] = 2.0 * (a13 * b13 + a23 * b23 + a33 * b33)
    out[3] = SQRT2 * (a12 * b13 + a22 * b23 + a23 * b33 + b12 * a13 + b22 * a23 + b23 * a33)
    out[4] = SQRT2 * (a11 * b13 + a12 * b23 + a13 * b33 + b11 * a13 + b12 * a23 + b13 * a33)
    out[5] = SQRT2 * (a11 * b12 + a12 * b22 + a13 * b23 + b11 * a12 + b12 * a22 + b13 * a23)


@kernel(counted=False)
def k_min_principal(s):
    """Smallest eigenvalue of a symmetric tensor (Mandel), closed trigonometric form."""
    r = 1.0 / SQRT2
    s11, s22, s33, s23, s13, s12 = s[0], s[1], s[2], s[3] * r, s[4] * r, s[5] * r
    p1 = s12 * s12 + s13 * s13 + s23 * s23
    if p1 == 0.0:
        return min(s11, s22, s33)
    qm = (s11 + s22 + s33) / 3.0
    p = math.sqrt(((s11 - qm) ** 2 + (s22 - qm) ** 2 + (s33 - qm) ** 2 + 2.0 * p1) / 6.0)
    b11, b22, b33, b23, b13, b12 = (s11 - qm) / p, (s22 - qm) / p, (s33 - qm) / p, s23 / p, s13 / p, s12 / p
    det = b11 * (b22 * b33 - b23 * b23) - b12 * (b12 * b33 - b23 * b13) + b13 * (b12 * b23 - b22 * b13)
    phi = math.acos(min(1.0, max(-1.0, 0.5 * det))) / 3.0
    return qm + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)


# ---------------------------------------------------------------------------------------------- model kernels
@kernel(inline=True)
def _stiffness_law(par, flags, e, q):
    """(A, B, d ln A/de) in kPa for the active void-ratio law, at e (density on) or at the frozen e_s (off)."""
    es = e if (flags & _F_DENSITY) != 0 else q[_ES]
    if (flags & _F_EXTB) != 0:
        f, dlnf = k_packing_factor(es, par[GSH_PAR.e_loose], par[GSH_PAR.e_close])
    else:
        f, dlnf = k_kj_factor(es)
    A = par[GSH_PAR.A0] * f
    return A, par[GSH_PAR.xi] * A, dlnf


@kernel(inline=True)
def _stress(par, flags, A, B, u, sig):
    """σ = (1−α)π(u) [− α1 (tr π) u⁰ with ext_alpha1]; returns tr π."""
    k_elastic_stress(u, A, B, sig)  # π, scaled below
    tr_pi = sig[0] + sig[1] + sig[2]
    a = 1.0 - par[GSH_PAR.alpha]
    for i in range(6):
        sig[i] = a * sig[i]
    if (flags & _F_ALPHA1) != 0:
        m = (u[0] + u[1] + u[2]) / 3.0
        for i in range(6):
            sig[i] -= par[GSH_PAR.alpha1] * tr_pi * (u[i] - m if i < 3 else u[i])
    return tr_pi


@kernel(counted=False)
def _tangent(par, flags, A, B, u, tr_pi, N):
    """N = ∂σ/∂u of :func:`_stress` (tr_pi = tr π, which it returns)."""
    a = 1.0 - par[GSH_PAR.alpha]
    k_stiffness(u, A, B, N)  # M = ∂π/∂u, scaled below
    if (flags & _F_ALPHA1) == 0:
        for i in range(6):
            for j in range(6):
                N[i, j] = a * N[i, j]
        return
    m = (u[0] + u[1] + u[2]) / 3.0
    for j in range(6):
        col = N[0, j] + N[1, j] + N[2, j]  # ∂ tr π/∂u_j
        for i in range(6):
            N[i, j] = a * N[i, j] - par[GSH_PAR.alpha1] * (u[i] - m if i < 3 else u[i]) * col
    for i in range(6):
        N[i, i] -= par[GSH_PAR.alpha1] * tr_pi
    for i in range(3):
        for j in range(3):
            N[i, j] += par[GSH_PAR.alpha1] * tr_pi / 3.0


def _stress_tangent(par, flags, A, B, u, sig, N):
    """σ and N = ∂σ/∂u (Python level: the start state's Newton solve)."""
    _tangent(par, flags, A, B, u, _stress(par, flags, A, B, u, sig), N)


@kernel(inline=True)
def _relaxation_direction(par, u, m, i):
    """Component i of r = −(λ u⁰ + λ1 (tr u) I), m = tr u / 3: u̇ ∋ T_g r (PHYSICS §G5)."""
    r = -par[GSH_PAR.lam] * u[i]
    if i < 3:
        r += par[GSH_PAR.lam] * m - 3.0 * par[GSH_PAR.lam1] * m
    return r


@kernel(counted=False)
def _elastic_strain_rate(par, flags, u, T, D, W, out):
    """u̇ for the engine's D (compression +): −(1−α)D + T r [+ α1 (u⁰:D) I] [+ uD + Du + W·u − u·W]."""
    a = 1.0 - par[GSH_PAR.alpha]
    for i in range(6):
        out[i] = -a * D[i]
    if (flags & _F_RELAX) != 0:
        m = (u[0] + u[1] + u[2]) / 3.0
        for i in range(6):
            out[i] += T * _relaxation_direction(par, u, m, i)
    if (flags & _F_ALPHA1) != 0:
        trD = D[0] + D[1] + D[2]
        ud = -trD * (u[0] + u[1] + u[2]) / 3.0  # u⁰:D = u:D − (tr u)(tr D)/3
        for i in range(6):
            ud += u[i] * D[i]
        for i in range(3):
            out[i] += par[GSH_PAR.alpha1] * ud
    if (flags & _F_CONV) != 0:
        tmp = scratch6()
        k_sym_product(u, D, tmp)
        for i in range(6):
            out[i] += tmp[i]
        k_spin_term(u, W, tmp)
        for i in range(6):
            out[i] += tmp[i]


@kernel(inline=True)
def _granular_temperature(par, flags, q, D):
    """T_g that drives the relaxation: the state (dynamic mode, floored at 0) or c|D|_ε (stationary)."""
    if (flags & _F_TGDYN) != 0:
        return max(q[_TG], 0.0)
    return par[GSH_PAR.c] * k_metric_norm(D, par[GSH_PAR.epsilon])


@kernel(counted=False)
def stress(mid, par, flags, e, q, out):
    A, B, _ = _stiffness_law(par, flags, e, q)
    _stress(par, flags, A, B, q[0:6], out)


@kernel(counted=False)
def state_rates(mid, par, flags, e, q, D, W, sd, qd):
    """dq/dt at D: u̇ (§G5) and the T_g balance; it needs neither the stiffness nor the stress rate ``sd``."""
    T = 0.0
    if (flags & _F_RELAX) != 0:
        T = _granular_temperature(par, flags, q, D)
    _elastic_strain_rate(par, flags, q[0:6], T, D, W, qd[0:6])
    qd[_TG] = 0.0
    if (flags & _F_TGDYN) != 0:
        c = par[GSH_PAR.c]
        n = k_metric_norm(D, par[GSH_PAR.epsilon])
        Tq = q[_TG]
        # h dT/dt = γ(c²|D|_ε² − T|T|): the heat balance of §G5 for T ≥ 0, restoring for round-off T < 0
        qd[_TG] = par[GSH_PAR.gamma] * (c * c * n * n - Tq * abs(Tq)) / par[GSH_PAR.h]
    qd[_ES] = 0.0


@kernel(counted=False)
def form(mid, par, flags, e, q, D, W, H, lam, s0):
    u = q[0:6]
    A, B, dlnf = _stiffness_law(par, flags, e, q)
    sig = scratch6()
    N = scratch66()
    _tangent(par, flags, A, B, u, _stress(par, flags, A, B, u, sig), N)
    a = 1.0 - par[GSH_PAR.alpha]
    J = scratch66()
    for i in range(6):
        for j in range(6):
            J[i, j] = 0.0
        J[i, i] = -a
    if (flags & _F_ALPHA1) != 0:
        m = (u[0] + u[1] + u[2]) / 3.0
        for i in range(3):
            for j in range(6):
                J[i, j] += par[GSH_PAR.alpha1] * (u[j] - m if j < 3 else u[j])
    s_u = scratch6()
    for i in range(6):
        s_u[i] = 0.0
    if (flags & _F_CONV) != 0:
        ej = scratch6()
        for i in range(6):
            ej[i] = 0.0
        col = scratch6()
        for j in range(6):
            ej[j] = 1.0
            k_sym_product(u, ej, col)
            ej[j] = 0.0
            for i in range(6):
                J[i, j] += col[i]
        k_spin_term(u, W, s_u)
    for i in range(6):
        for j in range(6):
            s = 0.0
            for k in range(6):
                s += N[i, k] * J[k, j]
            H[i, j] = s
    if (flags & _F_DENSITY) != 0:
        k = -(1.0 + e) * dlnf
        for i in range(6):
            for j in range(3):
                H[i, j] += k * sig[i]
    r = scratch6()
    for i in range(6):
        r[i] = 0.0
    if (flags & _F_RELAX) != 0:
        m = (u[0] + u[1] + u[2]) / 3.0
        for i in range(6):
            r[i] = _relaxation_direction(par, u, m, i)
    T = 0.0
    if (flags & _F_RELAX) != 0 and (flags & _F_TGDYN) != 0:
        T = max(q[_TG], 0.0)
    stationary = (flags & _F_RELAX) != 0 and (flags & _F_TGDYN) == 0
    for i in range(6):
        nr = 0.0
        ns = 0.0
        for k in range(6):
            nr += N[i, k] * r[k]
            ns += N[i, k] * s_u[k]
        s0[i] = ns + T * nr
        lam[i] = par[GSH_PAR.c] * nr if stationary else 0.0
    return 0, par[GSH_PAR.epsilon]


@kernel(counted=False)
def margins(mid, par, flags, e, q, out):
    """delta, stability, tension, void_ratio (see GSH.limits)."""
    u = q[0:6]
    _, delta, _, us = k_shear(u)
    A, B, _ = _stiffness_law(par, flags, e, q)
    out[0] = delta * (max(B, 0.0) / P_ATM) ** (2.0 / 3.0)
    two_xi_d2 = 2.0 * par[GSH_PAR.xi] * delta * delta
    den = two_xi_d2 + us * us
    out[1] = (two_xi_d2 - us * us) / den if den > 0.0 else 1.0
    sig = scratch6()
    _stress(par, flags, A, B, u, sig)
    nrm = 0.0
    for i in range(6):
        nrm += sig[i] * sig[i]
    nrm = math.sqrt(nrm)
    out[2] = k_min_principal(sig) / nrm if nrm > 0.0 else 0.0
    es = e if (flags & _F_DENSITY) != 0 else q[_ES]
    if (flags & _F_EXTB) != 0:
        el = par[GSH_PAR.e_loose]
        ec = par[GSH_PAR.e_close]
        out[3] = min(el - es, es - ec) / (el - ec)
    else:
        out[3] = (KJ_E_MAX - es) / KJ_E_MAX


# ---------------------------------------------------------------------------------------------- Python level
def energy(u, A: float, B: float) -> float:
    """w(u) (GSH convention u, A and B in kPa) [§G1]."""
    return float(k_energy(np.ascontiguousarray(u, dtype=float), float(A), float(B)))


def elastic_stress(u, A: float, B: float) -> np.ndarray:
    """π(u), compression positive kPa [§G1]."""
    out = np.empty(6)
    k_elastic_stress(np.ascontiguousarray(u, dtype=float), float(A), float(B), out)
    return out


def stiffness(u, A: float, B: float) -> np.ndarray:
    """M = ∂π/∂u, Mandel 6x6, negative definite where stable [§G2]."""
    out = np.empty((6, 6))
    k_stiffness(np.ascontiguousarray(u, dtype=float), float(A), float(B), out)
    return out


def compression_and_shear(u) -> tuple[float, float]:
    """(Δ, u_s) of a GSH-convention elastic strain."""
    u = np.asarray(u, dtype=float)
    return -(u[0] + u[1] + u[2]), float(np.linalg.norm(dev_of(u)))


def stability(u, xi: float) -> float:
    """1 − u_s²/(2ξΔ²) for Δ > 0: ≥ 0 where w is convex (§G3); 0 on the yield cone, where det M = 0."""
    delta, us = compression_and_shear(u)
    return 1.0 - us * us / (2.0 * xi * delta * delta)


def det_stiffness_seed(u, A: float, B: float) -> float:
    """The seed's closed form det M̂ = 9A⁵(2BΔ² − A u_s²)Δ [seed §III.F], of the seed's own 6x6 matrix (Eq 28);
    the Mandel matrix of :func:`stiffness` has 8 times this determinant (its three shear rows differ)."""
    delta, us = compression_and_shear(u)
    return 9.0 * A ** 5 * (2.0 * B * delta ** 2 - A * us ** 2) * delta


def _compressive_mean_and_deviator(sig) -> tuple[float, np.ndarray]:
    """(P, σ⁰) of a stress; InputError unless P > 0."""
    sig = np.asarray(sig, dtype=float)
    P = (sig[0] + sig[1] + sig[2]) / 3.0
    if not P > 0.0:
        raise InputError(f"GSH needs a compressive mean stress, got p = {P:g} kPa")
    dev = sig.copy()
    dev[:3] -= P
    return P, dev


def elastic_strain_from_stress(pi, A: float, B: float, branch: str = "stable") -> np.ndarray:
    """Invert §G1: the GSH-convention u that carries the elastic stress π (compression positive kPa) [§G3].

    ξ_s = ½[1 ± sqrt(1 − (B/2A)(σ_s/P)²)], μ = A(ξ_s P/B)^(1/3), Δ = μ²/A², u⁰ = −π⁰/(2μ); ``branch`` "stable" takes
    the + sign, "unstable" the − sign (the two meet on the cone).
    """
    P, dev = _compressive_mean_and_deviator(pi)
    ratio = math.sqrt(float(dev @ dev)) / P
    disc = 1.0 - (B / (2.0 * A)) * ratio * ratio
    if disc < -1e-12:
        raise InputError(f"stress ratio sigma_s/p = {ratio:.6g} is outside the GSH stability cone "
                         f"sqrt(2A/B) = {math.sqrt(2.0 * A / B):.6g}")
    root = math.sqrt(max(disc, 0.0))
    if branch == "stable":
        xi_s = 0.5 * (1.0 + root)
    elif branch == "unstable":
        xi_s = 0.5 * (1.0 - root)
    else:
        raise InputError(f"branch must be 'stable' or 'unstable', got {branch!r}")
    mu = A * (xi_s * P / B) ** (1.0 / 3.0)
    delta = mu * mu / (A * A)
    u = -dev / (2.0 * mu)
    u[:3] -= delta / 3.0
    return u


def on_cone_strain(sig, A: float, B: float) -> np.ndarray:
    """The elastic strain on the stability cone (u_s = sqrt(2B/A) Δ) whose stress has the direction of ``sig``.

    Exact where the inversion loses half the digits (its square root vanishes on the cone): P = 2BΔ^(3/2) there.
    """
    P, dev = _compressive_mean_and_deviator(sig)
    n = np.linalg.norm(dev)
    if n == 0.0:
        raise InputError("a state on the stability cone needs a deviatoric stress direction")
    delta = (P / (2.0 * B)) ** (2.0 / 3.0)
    u = -math.sqrt(2.0 * B / A) * delta * dev / n
    u[:3] -= delta / 3.0
    return u


# ---- moduli (PHYSICS §G4)
def moduli_from_stiffness(K) -> dict:
    """Cross-anisotropic moduli (axis 1 = v) of an engine-convention 6x6 stiffness dσ = K:dε, kPa.

    CSV naming of PHYSICS §G4: nu_vh = −Δε_h/Δε_v under a vertical stress increment, nu_hv = −Δε_v/Δε_h under a
    horizontal one, nu_hh = −Δε_h'/Δε_h; G from the Mandel shear compliance, G = 1/(2 C_mandel).
    """
    C = np.linalg.inv(np.asarray(K, dtype=float))
    out = {"E_v": 1.0 / C[0, 0], "E_h": 1.0 / C[1, 1], "G_vh": 1.0 / (2.0 * C[5, 5]),
           "G_hh": 1.0 / (2.0 * C[3, 3]), "nu_vh": -C[1, 0] / C[0, 0], "nu_hv": -C[0, 1] / C[1, 1],
           "nu_hh": -C[2, 1] / C[1, 1]}
    return {k: float(v) for k, v in out.items()}


def _elastic_constants(e: float, A0: float, xi: float) -> tuple[float, float]:
    A = A0 * 1000.0 * kj_factor(e)
    return A, xi * A


def moduli(sig_v: float, sig_h: float, e: float = 0.66, A0: float = 5100.0, xi: float = 5.0 / 3.0,
           alpha: float = 0.0, branch: str = "stable") -> dict:
    """Small-strain moduli (kPa) at the axisymmetric stress (σ_v along 1, σ_h), by inverting the stiffness (§G4).

    The elastic tangent at T_g = 0 is dσ = −(1−α)² M(u) dε with u carrying σ/(1−α); α = 0 is the seed's statics.
    A0 in MPa, the void-ratio law of §G4.
    """
    A, B = _elastic_constants(e, A0, xi)
    return moduli_at(sig_v, sig_h, A, B, alpha, branch)


def moduli_at(sig_v: float, sig_h: float, A: float, B: float, alpha: float = 0.0, branch: str = "stable") -> dict:
    """:func:`moduli` for given A, B in kPa."""
    a = 1.0 - alpha
    u = elastic_strain_from_stress(axisym(sig_v, sig_h) / a, A, B, branch)
    return moduli_from_stiffness(-a * a * stiffness(u, A, B))


def moduli_closed_form(sig_v: float, sig_h: float, e: float = 0.66, A0: float = 5100.0,
                       xi: float = 5.0 / 3.0) -> dict:
    """The seed's closed forms Eq 31–33 (α = 0), mapped onto the CSV naming.

    μ = A(ξ_s P/B)^(1/3), s_i = 3A²σ⁰_i − 4μ³, D0 = 9A⁵σ_s² − 72μ⁶B:
    E_i = 27μ(A⁵σ_s² − 8μ⁶B)/(D0 − A s_i²), ν_ij = ½(D0 + 2A s_i s_j)/(D0 − A s_j²), G = μ.
    The seed's ν_ij is the strain along i caused by a stress along j, so nu_vh (CSV) = ν_hv (seed) etc.
    """
    A, B = _elastic_constants(e, A0, xi)
    P = (sig_v + 2.0 * sig_h) / 3.0
    s0 = np.array([sig_v - P, sig_h - P, sig_h - P])
    sig_s = float(np.linalg.norm(s0))
    xi_s = 0.5 * (1.0 + math.sqrt(1.0 - (B / (2.0 * A)) * (sig_s / P) ** 2))
    mu = A * (xi_s * P / B) ** (1.0 / 3.0)
    s = 3.0 * A * A * s0 - 4.0 * mu ** 3
    d0 = 9.0 * A ** 5 * sig_s ** 2 - 72.0 * mu ** 6 * B
    E = 27.0 * mu * (A ** 5 * sig_s ** 2 - 8.0 * mu ** 6 * B) / (d0 - A * s * s)

    def nu(i, j):
        return 0.5 * (d0 + 2.0 * A * s[i] * s[j]) / (d0 - A * s[j] ** 2)

    return {"E_v": float(E[0]), "E_h": float(E[1]), "G_vh": mu, "G_hh": mu, "nu_vh": float(nu(1, 0)),
            "nu_hv": float(nu(0, 1)), "nu_hh": float(nu(2, 1)), "mu": mu}


def isotropic_moduli(P: float, A: float, B: float) -> dict:
    """Zero-shear closed forms [seed Eq 23, 34, 35]: μ̃, K̃, Ẽ, E_sec = 27AB/(2A+9B)(P/B)^(1/3), ν̃* (kPa, A, B kPa)."""
    s = (P / B) ** (1.0 / 3.0)
    return {"mu": A * s, "K": B * s, "E": 9.0 * A * B / (3.0 * B + A) * s,
            "E_sec": 27.0 * A * B / (2.0 * A + 9.0 * B) * s, "nu": 0.5 * (9.0 * B - 4.0 * A) / (9.0 * B + 2.0 * A)}


def shear_dependence(ratio, xi: float = 5.0 / 3.0, branch: str = "stable") -> dict:
    """K/K̃, μ/μ̃, E/Ẽ and ν against σ_s/P [seed Eq 22, 24] (the seed's Fig 5)."""
    ratio = np.asarray(ratio, dtype=float)
    root = np.sqrt(np.maximum(1.0 - 0.5 * xi * ratio ** 2, 0.0))
    xs = 0.5 * (1.0 + root) if branch == "stable" else 0.5 * (1.0 - root)
    with np.errstate(divide="ignore"):  # K/K̃ → ∞ where the unstable branch reaches zero shear
        K = xs ** (-2.0 / 3.0)
    return {"K": K, "mu": xs ** (1.0 / 3.0), "E": (3.0 * xi + 1.0) / (3.0 * xi + xs) * xs ** (1 / 3),
            "nu": (3.0 * xi - 2.0 * xs) / (6.0 * xi + 2.0 * xs)}


def kuwano_jardine(sig_v: float, sig_h: float, e: float = 0.66) -> dict:
    """Kuwano & Jardine (2002) empirical fits for Ham River sand [seed, PHYSICS §G4], stresses and moduli in kPa."""
    pa = 101.3
    f = (2.17 - e) ** 2 / (1.0 + e)
    v, h = sig_v / pa, sig_h / pa
    return {"E_v": 1000.0 * 204.0 * f * v ** 0.52, "E_h": 1000.0 * 174.0 * f * h ** 0.53,
            "G_vh": 1000.0 * 72.0 * f * v ** 0.32 * h ** 0.2, "G_hh": 1000.0 * 81.0 * f * v ** -0.04 * h ** 0.53}


# ---- limit surface (PHYSICS §G3)
def limit_surface(p: float, lode_deg: float, e: float = 0.66, A0: float = 5100.0, xi: float = 5.0 / 3.0) -> dict:
    """The stability (yield) limit at mean stress p (kPa) and Lode angle θ (0° compression, 60° extension) [§G3].

    ratio_s = σ_s/P = sqrt(2A/B); phi_mc_deg from sin φ = (σ1 − σ3)/(σ1 + σ3) (90 where the limit state holds
    tension, ξ < 4/3 in extension); flow_angle_deg the angle between the
    elastic flow direction (the null eigenvector of M, taken as the strain increment −du in the engine convention,
    oriented along the deviatoric stress as the seed does) and the outward normal σ⁰/σ_s − sqrt(2A/B) I/3 of the
    cone; dilatancy = −dε_v/dε_q of that direction, ε_q = sqrt(2/3)|dev ε|. A0 in MPa.
    """
    A, B = _elastic_constants(e, A0, xi)
    return limit_surface_at(p, lode_deg, A, B)


def limit_surface_at(p: float, lode_deg: float, A: float, B: float) -> dict:
    """:func:`limit_surface` for given A, B in kPa."""
    return cone_state(p, lode_deg, A, B)[0]


def cone_state(p: float, lode_deg: float, A: float, B: float) -> tuple[dict, np.ndarray]:
    """(the SPEC yield columns of :func:`limit_surface` with ``null_eigenvalue``, the elastic flow direction there as
    a unit engine strain rate) on the stability cone at mean stress p and Lode angle θ; A, B in kPa."""
    if not p > 0.0:
        raise InputError(f"the limit surface needs p > 0, got {p:g} kPa")
    ratio = math.sqrt(2.0 * A / B)
    sig = deviatoric_state(p, ratio, lode_deg)
    flow, null = cone_flow_direction(sig, A, B)
    dev = dev_of(sig)
    normal = dev / np.linalg.norm(dev)
    normal[:3] -= ratio / 3.0
    return {**limit_state(lode_deg, p, ratio, flow, normal), "null_eigenvalue": null}, flow


def cone_flow_direction(sig, A: float, B: float) -> tuple[np.ndarray, float]:
    """The elastic flow direction at a stress on the Coulomb cone (§G3): the null eigenvector of M, as a unit engine
    strain rate in the sense along the stress deviator (dilative), and its eigenvalue relative to the largest."""
    u = on_cone_strain(sig, A, B)
    w, v = np.linalg.eigh(stiffness(u, A, B))
    k = int(np.argmin(np.abs(w)))
    flow = -v[:, k]
    if flow @ dev_of(sig) < 0.0:
        flow = -flow
    return flow, float(w[k] / np.abs(w).max())


def _surface_entry(rows: list, flows: list, first: list, note: str) -> dict:
    """One surface of :meth:`GSH.limit_surfaces`: rows as column arrays (None when there are none)."""
    if not rows:
        return {"rows": None, "flow": None, "first": None, "note": note}
    return {"rows": {k: np.array([r[k] for r in rows], dtype=float) for k in rows[0]}, "flow": np.array(flows),
            "first": np.array(first, dtype=bool), "note": note}


def _span(values) -> str:
    """'0.8685' or '0.8685…0.8721' (4 digits)."""
    lo, hi = f"{min(values):.4g}", f"{max(values):.4g}"
    return lo if lo == hi else f"{lo}…{hi}"


def _angles_text(lodes) -> str:
    """'0°, 5°, 10°', or '40–60° (5 angles)' for more."""
    lodes = sorted(lodes)
    if len(lodes) > 3:
        return f"{lodes[0]:g}–{lodes[-1]:g}° ({len(lodes)} angles)"
    return ", ".join(f"{x:g}°" for x in lodes)


# ---------------------------------------------------------------------------------------------- the model class
class GSH(Model):
    """GSH at a material point: state u (GSH convention), T_g, e_s; see the module docstring."""

    name = "gsh"
    kernel_id = 2
    kernels = Kernels(stress, form, state_rates, margins)
    title = "Granular Solid Hydrodynamics (Jiang & Liu): granular elasticity with transient relaxation"
    reference = "PHYSICS §G1-§G6"
    parameters = GSH_PARAMETERS
    internal = GSH_STATE_VARIABLES
    effects = (
        Effect("elasticity", ELASTICITY, "granular elasticity w(u), sigma = (1-alpha) pi (always on)"),
        Effect("relaxation", RELAXATION, "transient elasticity: -lam T_g u0 - lam1 T_g tr(u) I in du/dt"),
        Effect("tg_stationary", TG_STATIONARY, "T_g = c |D|_eps (rate independent)", in_all=False),
        Effect("tg_dynamic", TG_DYNAMIC, "h dT_g/dt = eta_g D0:D0 + zeta_g trD^2 - gamma T_g^2 (stiff)",
               default=False, label="stiff; instead of tg_stationary", in_all=True, replaces="tg_stationary"),
        Effect("density", DENSITY, "A, B follow the void ratio (PHYSICS §G4 law)"),
        Effect("convective", CONVECTIVE, "-(u L + L^T u) in du/dt (spin and O(u D) terms)"),
        Effect("viscosity", VISCOSITY, "viscous stress (eta+eta_g) D0 + (zeta+zeta_g) trD I", default=False,
               label="not fed back (depends on D, not on state): sized by GSH.viscous_stress for the audit"),
        Effect("ext_density_B", EXT_DENSITY_B, "A, B ∝ ((rho-rho_l)/(rho_cp-rho))^0.15 instead of the §G4 law",
               default=False, label="[unverified] later literature"),
        Effect("ext_alpha1", EXT_ALPHA1, "du/dt ∋ -alpha1 (u0:D) I with its Onsager partner -alpha1 tr(pi) u0 in "
               "sigma", default=False, label="[unverified] later literature"),
    )
    # Margins (>= 0 admissible), all dimensionless: delta = Δ/Δ_atm, Δ_atm = (P_atm/B)^(2/3) the compression that
    # carries atmospheric pressure isotropically (α = 0); stability = (2ξΔ² − u_s²)/(2ξΔ² + u_s²), the sign of
    # 1 − u_s²/(2ξΔ²) bounded to [−1, 1] (0 on the cone, where det M = 0: Coulomb yield / energetic instability);
    # tension = smallest principal stress/|σ| (the cone holds tension only for ξ < 4/3); void_ratio = distance to
    # the end of the active void-ratio law relative to its range: e = 2.17, where A ∝ (2.17 − e)² vanishes (PHYSICS
    # §G4), or with ext_density_B the packing range (e_close, e_loose). (e reaching 0 ends every model's run: the
    # engine's own limit of the same name, gshlab.engine.events.ENGINE_LIMITS.)
    limits = ("delta", "stability", "tension", "void_ratio")
    spin_effect = "convective"
    #: the limit surfaces of :meth:`limit_surfaces` (gshlab yield's ``surface`` column)
    surfaces = ("stability", "flow")

    @property
    def rate_independent(self) -> bool:
        """Rate independent with T_g stationary (§G5); the dynamic T_g balance has a time scale of its own."""
        return "tg_dynamic" not in self.effects_on

    # ----------------------------------------------------------------------------------- declarations
    @classmethod
    def resolve_effects(cls, effects) -> frozenset:
        """Base resolution plus GSH's rules: elasticity always on; relaxation needs exactly one T_g mode
        (tg_stationary when none is named); viscosity cannot be fed back and is refused."""
        on = set(super().resolve_effects(effects))
        on.add("elasticity")
        if "viscosity" in on:
            raise InputError("effect viscosity of model gsh cannot be switched on: the viscous stress depends on "
                             "the strain rate itself, which the rate form cannot feed back; its size is reported "
                             "by the audit instead")
        if {"tg_stationary", "tg_dynamic"} <= on:
            raise InputError("model gsh takes one granular-temperature mode: tg_stationary or tg_dynamic, not both")
        if "relaxation" in on and not on & {"tg_stationary", "tg_dynamic"}:
            on.add("tg_stationary")
        return frozenset(on)

    def check_params(self, params: dict) -> None:
        if not params["e_close"] < params["e_loose"]:
            raise InputError(f"model gsh needs e_close < e_loose, got {params['e_close']:g} >= {params['e_loose']:g}")

    # ----------------------------------------------------------------------------------- state
    def stiffness_constants(self, e: float) -> tuple[float, float]:
        """(A, B) in kPa at void ratio e for the active void-ratio law."""
        q = np.zeros(self.nq)
        q[_ES] = e
        A, B, _ = _stiffness_law(self.param_array, self.flags, float(e), q)
        return float(A), float(B)

    def check_start(self, sigma0, e0) -> None:
        e0 = float(e0)
        if (self.flags & _F_EXTB) and not self.params["e_close"] < e0 < self.params["e_loose"]:
            raise InputError(f"e0 = {e0:g} is outside the packing range (e_close, e_loose) = "
                             f"({self.params['e_close']:g}, {self.params['e_loose']:g}) of ext_density_B")
        if not 0.0 < e0 < KJ_E_MAX:
            raise InputError(f"e0 = {e0:g} is outside the range (0, 2.17) of the GSH void-ratio law")
        sig = np.asarray(sigma0, dtype=float)
        p = (sig[0] + sig[1] + sig[2]) / 3.0
        if not p > 0.0:
            raise InputError(f"GSH needs a compressive start, got p = {p:g} kPa")
        if k_min_principal(sig) > 1e-6 * p:  # clearly none in tension (the closed form is good to ~1e-8 p)
            return
        smin = principal_values(sig)[-1]
        if smin < 0.0:
            raise InputError(f"GSH cannot start in tension (smallest principal stress {smin:g} kPa)")

    def initial_state(self, sigma0, e0, Tg0: float = 0.0, **options) -> np.ndarray:
        """q0 = [u, T_g, e0] carrying the compression-positive stress ``sigma0`` (kPa) on the stable branch (§G3)."""
        if options:
            raise InputError(f"unknown start option(s) for model gsh: {', '.join(sorted(options))}")
        try:
            Tg0 = float(Tg0)
        except (TypeError, ValueError):
            raise InputError(f"granular temperature Tg0 must be a number, got {Tg0!r}") from None
        if not (math.isfinite(Tg0) and Tg0 >= 0.0):
            raise InputError(f"granular temperature Tg0 must be >= 0, got {Tg0!r}")
        sig = np.asarray(sigma0, dtype=float)
        self.check_start(sig, e0)
        A, B = self.stiffness_constants(e0)
        q = np.zeros(self.nq)
        q[_TG], q[_ES] = Tg0, e0
        q[:6] = elastic_strain_from_stress(sig / (1.0 - self.params["alpha"]), A, B)
        if self.flags & _F_ALPHA1:
            self._newton_stress(q, float(e0), sig)
        if self.margins(q, e0)[1] <= 0.0:
            raise InputError("the start stress is on or outside the GSH stability cone")
        return q

    def _newton_stress(self, q, e, sig, tol=1e-12, maxit=50) -> None:
        """Solve σ(u) = sig for u in place (needed with the ext_alpha1 stress partner)."""
        N = np.empty((6, 6))
        s = np.empty(6)
        for _ in range(maxit):
            A, B, _ = _stiffness_law(self.param_array, self.flags, e, q)
            _stress_tangent(self.param_array, self.flags, A, B, q[:6], s, N)
            r = s - sig
            if np.linalg.norm(r) <= tol * np.linalg.norm(sig):
                return
            q[:6] -= np.linalg.solve(N, r)
        raise InputError("model gsh: no elastic strain carries the start stress with ext_alpha1 (Newton failed)")

    def extra_columns(self, q, e) -> dict:
        q = np.atleast_2d(q)
        out = {"Delta": -(q[:, 0] + q[:, 1] + q[:, 2]), "u_s": np.linalg.norm(dev_of(q[:, :6]), axis=1)}
        if self.flags & _F_TGDYN:
            out["T_g"] = q[:, _TG].copy()
        return out

    # ----------------------------------------------------------------------------------- physics at this model
    def moduli(self, sig_v: float, sig_h: float, e: float) -> dict:
        """Small-strain moduli (kPa, PHYSICS §G4) of this material: compliance of ∂σ/∂ε = −(1−α) N(u) at T_g = 0."""
        q = self.initial_state(axisym(sig_v, sig_h), e)
        A, B, _ = _stiffness_law(self.param_array, self.flags, float(e), q)
        N = np.empty((6, 6))
        _stress_tangent(self.param_array, self.flags, A, B, q[:6], np.empty(6), N)
        return moduli_from_stiffness(-(1.0 - self.params["alpha"]) * N)

    def limit_surface(self, p: float, lode_deg: float, e: float) -> dict:
        """The stability limit of this material (§G3); see :func:`limit_surface`."""
        if self.flags & _F_ALPHA1:
            raise InputError("the limit surface of model gsh with ext_alpha1 is not implemented")
        A, B = self.stiffness_constants(e)
        lodes = np.atleast_1d(np.asarray(lode_deg, dtype=float))
        rows = [limit_surface_at(p, float(th), A, B) for th in lodes]
        if np.ndim(lode_deg) == 0:
            return rows[0]
        return {k: np.array([r[k] for r in rows], dtype=float) for k in rows[0]}

    def flow_distance(self, sig, e: float) -> float:
        """|b|_ε with b = H⁻¹Λ at the stress ``sig`` (kPa): 1 on GSH's flow surface (PHYSICS §G5), the analogue of
        hypoplasticity's |L⁻¹:N| = 1. Needs relaxation in the stationary T_g mode (otherwise Λ = 0)."""
        q = self.initial_state(sig, e)
        H, lam, _, metric, _ = self.form(q, e, I6)
        return metric_norm(np.linalg.solve(H, lam), metric)

    def flow_surface(self, p: float, lode_deg: float, e: float) -> dict:
        """Where σ̇ = 0 admits D ≠ 0 at mean stress p (kPa) and Lode angle θ: |b|_ε = 1, flow D ∝ −b (§G5).

        Same keys as :func:`limit_surface` plus ``bounded_by``: "flow", or "stability" where the flow surface lies
        beyond the stability cone (then the cone is reported). flow_angle_deg is the angle between D and the normal
        ∇_σ|b|_ε (finite differences); dilatancy = −dε_v/dε_q of D. The stationary seed model relaxes the elastic
        strain at a rate ∝ |u|, so the flow surface shrinks as p grows: beyond a saturation pressure even the
        isotropic state lies outside it (InputError). :meth:`limit_surfaces` gives both surfaces over the Lode angle.
        """
        kind, row, _ = self._flow_state(p, lode_deg, e)
        if kind == "past":
            raise InputError(f"at p = {p:g} kPa even the isotropic state lies beyond GSH's flow surface "
                             f"(stress saturation of the relaxing elastic strain)")
        if kind == "cone":
            A, B = self.stiffness_constants(e)
            return {**limit_surface_at(p, lode_deg, A, B), "bounded_by": "stability"}
        return {**row, "bounded_by": "flow"}

    def _check_flow_effects(self) -> None:
        if "relaxation" not in self.effects_on or "tg_dynamic" in self.effects_on:
            raise InputError("the GSH flow surface needs the effects relaxation and tg_stationary")

    def _flow_state(self, p: float, lode_deg: float, e: float) -> tuple[str, dict | float, np.ndarray | None]:
        """Along the ray of mean stress p and Lode angle θ from the isotropic axis: ("flow", the SPEC yield columns
        on the flow surface, the unit flow direction D ∝ −H⁻¹Λ), ("cone", |b|_ε just inside the stability cone, None)
        where the cone comes first, or ("past", |b|_ε of the isotropic state, None) where that is already beyond it.
        |b|_ε grows monotonically along every ray measured (the sands' sets, 20–600 kPa), so the root is unique."""
        self._check_flow_effects()
        if not p > 0.0:
            raise InputError(f"the flow surface needs p > 0, got {p:g} kPa")
        cone = math.sqrt(2.0 / self.params["xi"])

        def excess(ratio):
            return self.flow_distance(deviatoric_state(p, ratio, lode_deg), e) - 1.0

        at_axis = excess(0.0)
        if at_axis >= 0.0:
            return "past", at_axis + 1.0, None
        top = cone * (1.0 - 1e-9)
        at_cone = excess(top)
        if at_cone < 0.0:
            return "cone", at_cone + 1.0, None
        from scipy.optimize import brentq
        ratio = brentq(excess, 0.0, top, xtol=1e-13, rtol=1e-13)
        sig = deviatoric_state(p, ratio, lode_deg)
        q = self.initial_state(sig, e)
        H, lam, _, _, _ = self.form(q, e, I6)
        D = -np.linalg.solve(H, lam)
        h = 1e-6 * p
        normal = np.array([(self.flow_distance(sig + h * k, e) - self.flow_distance(sig - h * k, e)) / (2.0 * h)
                           for k in np.eye(6)])
        return "flow", limit_state(lode_deg, p, ratio, D, normal), D / np.linalg.norm(D)

    def limit_surfaces(self, p: float, lode_deg, e: float) -> dict:
        """GSH's two limit surfaces at mean stress p (kPa) over the Lode angles θ (0° compression … 60° extension):

        * ``stability`` — the energy's convexity cone σ_s/P = √(2A/B) (§G3), the seed's Coulomb yield: where
          det M = 0; its flow is the elastic null vector of M, normal to the cone (associated);
        * ``flow`` — stationary T_g's |b|_ε = 1, b = H⁻¹Λ (§G5): where σ̇ = H:D + Λ|D|_ε = 0 admits D ≠ 0, the
          counterpart of hypoplasticity's bound surface; its flow is D ∝ −b. It has rows only where it lies inside
          the cone; it shrinks as p grows (Δ ∝ p^(2/3)) and beyond a saturation pressure the isotropic state itself
          lies outside it.

        Returns {surface: {"rows": SPEC yield columns as arrays (or None: no rows), "flow": (n, 6) unit flow
        directions (engine strain rates), "first": (n,) bool — this surface is the first one the ray from the
        isotropic axis reaches at that Lode angle, "note": why rows are missing or another surface comes first
        ('' if nothing)}}."""
        if not p > 0.0:
            raise InputError(f"the limit surface needs p > 0, got {p:g} kPa")
        lodes = [float(x) for x in np.atleast_1d(np.asarray(lode_deg, dtype=float))]
        cone = math.sqrt(2.0 / self.params["xi"])
        flow = {"rows": [], "flow": [], "lodes": [], "cone_first": [], "past": None, "note": ""}
        try:
            for th in lodes:
                kind, row, D = self._flow_state(p, th, e)
                if kind == "past":
                    flow["past"] = row
                    break
                if kind == "cone":
                    flow["cone_first"].append((th, row))
                    continue
                flow["rows"].append(row)
                flow["flow"].append(D)
                flow["lodes"].append(th)
        except InputError as err:
            flow["note"] = str(err)
        if flow["past"] is not None:
            flow["note"] = (f"at p = {p:g} kPa the isotropic state already lies beyond the flow surface (|b|_ε = "
                            f"{flow['past']:.4g} > 1 at σ_s = 0): the relaxing elastic strain cannot carry this p "
                            f"(|b|_ε grows with Δ ∝ p^(2/3)), and a prescribed stress rate has two strain rates or "
                            f"none")
        elif flow["cone_first"]:
            at = [th for th, _ in flow["cone_first"]]
            b = [x for _, x in flow["cone_first"]]
            where = "at every Lode angle" if len(at) == len(lodes) else f"at Lode angles {_angles_text(at)}"
            flow["note"] = (f"the stability cone comes first {where}: |b|_ε = {_span(b)} < 1 just inside it "
                            f"(σ_s/P = {cone:.6g})")
        flow_entry = _surface_entry(flow["rows"], flow["flow"], [True] * len(flow["rows"]), flow["note"])
        if self.flags & _F_ALPHA1:
            return {"stability": _surface_entry([], [], [], "the stability cone of model gsh with ext_alpha1 is not "
                                                            "implemented"), "flow": flow_entry}
        A, B = self.stiffness_constants(e)
        rows, flows = zip(*(cone_state(p, th, A, B) for th in lodes))
        inside = set(flow["lodes"])
        first = [flow["past"] is None and th not in inside for th in lodes]
        note = ""
        if flow["past"] is not None:
            note = f"the isotropic state at p = {p:g} kPa already lies beyond GSH's flow surface"
        elif inside:
            ratios = [r["ratio_s"] for r in flow["rows"]]
            where = "at every Lode angle" if len(inside) == len(lodes) else \
                f"at Lode angles {_angles_text(sorted(inside))}"
            note = (f"the flow surface lies inside the cone {where} (σ_s/P = {_span(ratios)} "
                    f"against {cone:.6g}): under stationary T_g the stress reaches it first")
        return {"stability": _surface_entry(list(rows), list(flows), first, note), "flow": flow_entry}

    def flow_direction(self, sig, e: float) -> np.ndarray:
        """The elastic flow direction at the Coulomb cone (§G3), a unit engine strain rate: see
        :func:`cone_flow_direction` (both senses do no work on a cone through the origin; the dilative one)."""
        A, B = self.stiffness_constants(e)
        return cone_flow_direction(np.asarray(sig, dtype=float), A, B)[0]

    def audit_plan(self, effect, spin):
        """The viscous stress is never fed back: its estimate is the stress itself (:meth:`viscous_stresses`), 0
        where all viscosities are 0. The dynamic granular temperature owns T_g, which matters on the scale of its
        stationary value c|D|_ε. ext_alpha1 with alpha1 = 0 adds nothing. Everything else: the twin."""
        par = self.params
        if effect == "viscosity":
            if par["eta"] == 0.0 and par["zeta"] == 0.0 and par["gamma"] * par["c"] ** 2 == 0.0:
                return AuditPlan(exact=0.0)
            return AuditPlan(direct=self.viscosity_map())
        if effect == "ext_alpha1" and par["alpha1"] == 0.0:
            return AuditPlan(exact=0.0)
        if effect == "tg_dynamic":
            return AuditPlan(twin=self.audit_twin(effect), state=(_TG,), resolution=((0.0, par["c"]),),
                             start_as_run=True)
        return super().audit_plan(effect, spin)

    def audit_feedback(self):
        """The elastic strain, and T_g in the dynamic mode (the stiffness void ratio e_s never changes)."""
        return tuple(range(7 if "tg_dynamic" in self.effects_on else 6))

    def viscosity_map(self) -> np.ndarray:
        """The viscous stress's linear map V (Mandel, symmetric): σ_v = V D = (η + η_g) dev D + (ζ + ζ_g)(tr D) I,
        η_g = γc², ζ_g = εη_g (§G5); made once per model."""
        V = self.__dict__.get("_viscosity")
        if V is None:
            par = self.params
            eta_g = par["gamma"] * par["c"] ** 2
            V = (par["eta"] + eta_g) * np.eye(6)
            V[:3, :3] += par["zeta"] + par["epsilon"] * eta_g - (par["eta"] + eta_g) / 3.0
            self.__dict__["_viscosity"] = V
        return V

    def viscous_stresses(self, D) -> np.ndarray:
        """:meth:`viscous_stress` for rows of strain rates D (n, 6) (:meth:`viscosity_map`)."""
        return np.atleast_2d(np.asarray(D, dtype=float)) @ self.viscosity_map()

    def viscous_stress(self, D) -> np.ndarray:
        """The viscous stress (kPa, compression positive) at the engine strain rate D: the size of the effect
        ``viscosity``, which is not fed back (see the module docstring)."""
        return self.viscous_stresses(D)[0]
