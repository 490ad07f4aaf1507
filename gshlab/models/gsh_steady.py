"""Closed forms of seed-level GSH at a material point (PHYSICS §G1, §G3, §G4, §G6).

Scalar results that need no model kernels: the stress ratio as a function of u_s/Δ, the steady states of §G6, and
the derivation of provisional transport coefficients for the built-in materials (:mod:`gshlab.materials`). Kept
apart from the kernels and the model class in :mod:`gshlab.models.gsh`, which re-exports everything here.

Conventions (PHYSICS §0): stresses compression positive in kPa; strain rates D in the engine convention
(compression positive);
elastic strains u in the GSH convention (extension positive, Δ = −tr u > 0 in compression).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..tensor import metric_norm

#: void-ratio law of the seed (PHYSICS §G4): A = A0 (2.17 − e)² / (1.3736 (1 + e)); 1.3736 = f(0.66) as printed
KJ_E_MAX = 2.17
KJ_F_REF = 1.3736


def kj_factor(e: float) -> float:
    """A/A0 = (2.17 − e)²/(1.3736 (1 + e)) [seed, PHYSICS §G4]; 1 at e = 0.66 (to the printed 4 digits)."""
    return (KJ_E_MAX - e) ** 2 / (KJ_F_REF * (1.0 + e))


def cone_ratio(xi: float) -> float:
    """σ_s/P on the stability cone (Drucker–Prager), sqrt(2A/B) = sqrt(2/ξ) [seed Eq 9]."""
    return math.sqrt(2.0 / xi)


def ratio_of_x(x: float, xi: float) -> float:
    """σ_s/P of the elastic stress at u_s/Δ = x: 2x/(ξ + x²/2) (from PHYSICS §G1, P_Δ and π_s)."""
    return 2.0 * x / (xi + 0.5 * x * x)


def x_of_ratio(ratio: float, xi: float) -> float:
    """u_s/Δ on the stable branch that carries σ_s/P = ratio (inverse of :func:`ratio_of_x`, x ≤ sqrt(2ξ))."""
    if ratio < 0.0:
        raise InputError(f"stress ratio sigma_s/P must be >= 0, got {ratio:g}")
    if ratio == 0.0:
        return 0.0
    disc = 4.0 - 2.0 * xi * ratio * ratio
    if disc < -1e-12:
        raise InputError(f"sigma_s/P = {ratio:.6g} lies outside the GSH stability cone sqrt(2/xi) = "
                         f"{cone_ratio(xi):.6g}")
    return (2.0 - math.sqrt(max(disc, 0.0))) / ratio


def mc_triaxial_ratio(phi_deg: float) -> float:
    """q/p of triaxial compression at Mohr–Coulomb angle φ: 6 sin φ/(3 − sin φ) (= Matsuoka–Nakai M_c)."""
    s = math.sin(math.radians(phi_deg))
    return 6.0 * s / (3.0 - s)


def jaky_K0(phi_deg: float) -> float:
    """Jaky's K0 = 1 − sin φ."""
    return 1.0 - math.sin(math.radians(phi_deg))


def elastic_uniaxial_K0(xi: float) -> float:
    """σ_h/σ_v of purely elastic uniaxial compression from u = 0: (ξ − 1/3)/(ξ + 5/3) (PHYSICS §G6)."""
    return (xi - 1.0 / 3.0) / (xi + 5.0 / 3.0)


def oedometric_K0(xi: float, q_r: float) -> float:
    """Steady oedometric K0 = (ξ + 3q_r² − 2q_r)/(ξ + 3q_r² + 4q_r), q_r = λ1/λ (PHYSICS §G6)."""
    return (xi + 3.0 * q_r ** 2 - 2.0 * q_r) / (xi + 3.0 * q_r ** 2 + 4.0 * q_r)


def oedometric_qr(K0: float, xi: float) -> float:
    """λ1/λ that gives the steady oedometric K0 (inverse of :func:`oedometric_K0`).

    3(1−K0) q² − (4K0 + 2) q + ξ(1 − K0) = 0; of the two roots the smaller one keeps the oedometric state inside the
    stability cone (u_s/Δ = sqrt(6) q_r ≤ sqrt(2ξ)).
    """
    if not 0.0 < K0 < 1.0:
        raise InputError(f"K0 must lie in (0, 1), got {K0:g}")
    a, b, c = 3.0 * (1.0 - K0), -(4.0 * K0 + 2.0), xi * (1.0 - K0)
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        raise InputError(f"no steady oedometric state of GSH gives K0 = {K0:g} at xi = {xi:g}")
    q = (-b - math.sqrt(disc)) / (2.0 * a)
    if math.sqrt(6.0) * q > math.sqrt(2.0 * xi):
        raise InputError(f"the oedometric state with K0 = {K0:g} lies outside the stability cone at xi = {xi:g}")
    return q


def steady_state_constant_D(D, alpha: float, lam: float, lam1: float, c: float, epsilon: float):
    """Fixed point of the stationary-T_g elastic strain under a constant strain rate (PHYSICS §G6).

    D is the engine's (compression-positive) Mandel strain rate. Returns (u⁰, Δ) in the GSH convention:
    u⁰ = −(1−α) D⁰/(λ c |D|_ε), Δ = (1−α) tr D/(3 λ1 c |D|_ε). A physical state (Δ > 0) needs tr D > 0:
    steady shear compacts. Convective and density terms are not part of this fixed point.
    """
    D = np.asarray(D, dtype=float)
    s = metric_norm(D, epsilon)
    if s == 0.0:
        raise InputError("steady state needs a nonzero strain rate")
    tr = D[0] + D[1] + D[2]
    dev = D.copy()
    dev[:3] -= tr / 3.0
    return -(1.0 - alpha) * dev / (lam * c * s), (1.0 - alpha) * tr / (3.0 * lam1 * c * s)


def critical_state_alpha1(xi: float, alpha: float, lam: float, lam1: float, c: float, alpha1: float) -> dict:
    """Steady isochoric shear with the [unverified] ext_alpha1 cross term (PHYSICS §G6, later literature).

    With du/dt ∋ −α1 (u⁰:D_gsh) I (so dΔ/dt ∋ 3 α1 u⁰:D_gsh, the partner of the 3 λ1 T_g Δ relaxation) the steady
    state of tr D = 0 has u_s = (1−α)/(λc) and x = u_s/Δ = λ1 c/α1 = sqrt(r). The elastic stress then has
    π_s/P_π = 2 sqrt(r)/(ξ + r/2), the formula PHYSICS recalls. The Onsager partner −α1 (tr π) u⁰ that this code
    adds to the stress raises the ratio of the total stress by 3 α1/(λ c) = 3 (λ1/λ)/x:
    σ_s/P = 2x/(ξ + x²/2) + 3α1/(λc). Which of the two the later papers mean could not be checked here.
    """
    if alpha1 <= 0.0:
        raise InputError("the ext_alpha1 critical state needs alpha1 > 0")
    x = lam1 * c / alpha1
    u_s = (1.0 - alpha) / (lam * c)
    return {"x": x, "u_s": u_s, "Delta": u_s / x, "ratio_elastic": ratio_of_x(x, xi),
            "ratio_total": ratio_of_x(x, xi) + 3.0 * alpha1 / (lam * c), "stable": x * x <= 2.0 * xi}


# ---------------------------------------------------------------------------------------------- derivation
@dataclass(frozen=True)
class TransportDefaults:
    """Provisional transport coefficients of one sand and the steady states they were derived from."""

    params: dict
    phi_c: float
    K0: float  # Jaky, matched by the steady oedometric state
    q_r: float  # λ1/λ
    M_c: float  # target q/p of the steady drained triaxial state
    x: float  # u_s/Δ there
    Delta: float  # elastic compression there
    D_direction: np.ndarray = field(repr=False)  # unit engine strain rate of that steady state
    p_ref: float = 100.0
    e0: float = 0.66

    def text(self, lam_text: str | None = None) -> str:
        """The derivation in words, for the provenance of a material; ``lam_text`` says instead how λc was found
        (the closed form's steady state is then named as its start)."""
        p = self.params
        frozen = (f"the steady state of drained triaxial compression at sigma_r = {self.p_ref:g} kPa, e = {self.e0:g} "
                  f"(density law frozen) has q/p = 6 sin(phi_c)/(3 - sin(phi_c)) = {self.M_c:.4f} (u_s/Delta = "
                  f"{self.x:.4f}, Delta = {self.Delta:.3e})")
        lam = (f"lam*c = {p['lam'] * p['c']:.4g} so that {frozen}" if lam_text is None else
               f"{lam_text} (the closed form, in which {frozen}, gives lam*c = {p['lam'] * p['c']:.4g})")
        return (f"[derived] transport coefficients (no published values): lam1/lam = {self.q_r:.4f} so that the "
                f"steady oedometric K0 (PHYSICS §G6) equals Jaky's 1 - sin(phi_c) = {self.K0:.4f}, phi_c = "
                f"{self.phi_c:g} deg; {lam}; c = 1 (T_g in 1/s: T_g = |D|_eps when stationary); "
                f"epsilon = {p['epsilon']:.4g} (|D|_eps = |D|, the norm hypoplasticity uses); alpha = {p['alpha']:g} "
                f"(at a material point only (1-alpha)^(5/2) A0 is observable, so the seed's static calibration of "
                f"A0 is kept as is); h = 2 gamma c s_T with s_T = {p['h'] / (2 * p['gamma'] * p['c']):.0e} "
                f"(T_g settles within that strain); gamma = {p['gamma']:g} kPa s and eta = zeta = 0 (viscous "
                f"stress gamma c^2 |D| negligible at laboratory rates)")


def derive_transport_defaults(phi_c: float, xi: float = 5.0 / 3.0, A0: float = 5100.0, e0: float = 0.66,
                              p_ref: float = 100.0, alpha: float = 0.0, epsilon: float = 1.0 / 3.0,
                              c: float = 1.0, strain_Tg: float = 1e-5, gamma: float = 1.0) -> TransportDefaults:
    """Provisional α, λ, λ1, c, ε, h, γ, η, ζ of a sand with critical friction angle ``phi_c`` (degrees).

    A0 in MPa. The steps (all closed forms of §G6 with the stationary T_g, density and convective terms left out):

    1. λ1/λ from the steady oedometric K0 = Jaky's 1 − sin φ_c.
    2. The steady state of drained triaxial compression at σ_r = p_ref: its stress ratio q/p is set to
       M_c = 6 sin φ_c/(3 − sin φ_c), which fixes x = u_s/Δ, then Δ from p = σ_r/(1 − M_c/3), then the compaction
       rate of that state, tr D/|D⁰| = 3 (λ1/λ)/x, and finally λc from u_s = (1−α)/(λc sqrt(1 + ε (tr D/|D⁰|)²)).
    3. c = 1 fixes the unit of T_g (1/s); ε = 1/3 makes |D|_ε the Euclidean |D|; α is kept (default 0) because only
       (1−α)^(5/2) A0 is observable; h = 2γc·strain_Tg sets the strain over which T_g settles; γ only scales the
       viscous stress, which is negligible at laboratory rates; η = ζ = 0.
    """
    K0 = jaky_K0(phi_c)
    q_r = oedometric_qr(K0, xi)
    M_c = mc_triaxial_ratio(phi_c)
    x = x_of_ratio(math.sqrt(2.0 / 3.0) * M_c, xi)
    p = p_ref / (1.0 - M_c / 3.0)
    A = A0 * 1000.0 * kj_factor(e0)
    Delta = (p / ((1.0 - alpha) * A * (xi + 0.5 * x * x))) ** (2.0 / 3.0)
    u_s = x * Delta
    k = 3.0 * q_r / x  # tr D/|D⁰| of the steady state (compaction)
    lam_c = (1.0 - alpha) / (u_s * math.sqrt(1.0 + epsilon * k * k))
    lam = lam_c / c
    dev_unit = np.array([2.0, -1.0, -1.0, 0.0, 0.0, 0.0]) / math.sqrt(6.0)
    D = dev_unit + (k / 3.0) * np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    params = {"alpha": alpha, "lam": lam, "lam1": q_r * lam, "c": c, "epsilon": epsilon,
              "h": 2.0 * gamma * c * strain_Tg, "gamma": gamma, "eta": 0.0, "zeta": 0.0}
    return TransportDefaults(params=params, phi_c=phi_c, K0=K0, q_r=q_r, M_c=M_c, x=x, Delta=Delta,
                             D_direction=D / np.linalg.norm(D), p_ref=p_ref, e0=e0)
