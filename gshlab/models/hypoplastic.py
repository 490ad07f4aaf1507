"""Hypoplasticity: Kolymbas/Wu four-constant equation, von Wolffersdorff (1996), intergranular strain (PHYSICS §H).

Models
------
* ``kolymbas`` (kernel id 3, PHYSICS §H1): T̊ = C1 (tr T) D + C2 tr(T D)/tr T · T + (C3 T² + C4 T*²)/tr T · |D|.
* ``vw`` (kernel id 4, PHYSICS §H2): T̊ = f_b f_e/(T̂:T̂) [F² D + a² T̂ (T̂:D) + f_d a F (T̂ + T̂*) |D|], with the
  Matsuoka–Nakai critical state, and optionally (effect ``igs``) the intergranular strain of Niemunis & Herle (§H3).

Both are written L:D + N|D| with analytic L (6×6) and N (6), in full tensor (Mandel) form.

Sign conventions
----------------
The formulas of §H are tension positive (T, D). At the engine boundary stress σ = −T and strain rate D_geo = −D are
compression positive, so σ̇ = −T̊ = L:D_geo − N|D_geo|: the rate form handed to the engine is ``H = L``, ``Λ = −N``
(metric 1/3, the Euclidean |D|). T̂ = T/tr T = σ/tr σ and T̂* are the same in both conventions, so L and N are
evaluated directly from σ. The state ``q`` is stored in the engine convention: ``q[0:6]`` the stress σ (kPa,
compression positive) and, for ``vw``, ``q[6:12]`` the intergranular strain h (compression positive, h_geo =
−h_tension). The §H3 evolution law and the loading criterion ĥ:D > 0 are odd under the joint flip (h, D) → (−h, −D),
so they read the same in both conventions; in engine terms the loading stiffness is
M = c L + ρ^χ (1 − m_T) (L:ĥ)⊗ĥ + ρ^χ Λ⊗ĥ with Λ = −f_d N.

Spin (effect ``jaumann``): the constitutive equation gives the Jaumann rate; the material rate adds
W·σ − σ·W (:func:`gshlab.tensor.k_spin_term`, the same operator as in :mod:`gshlab.models.elastic`). With ``igs`` the
intergranular strain is co-rotated the same way. With W = 0 the term vanishes.

Traps handled (PHYSICS §H4)
---------------------------
* p → 0. Parameter ``p_min`` (kPa). Below it the kernels evaluate L and N at the stress lifted isotropically to the
  floor, σ* = σ + (p_min − p) I (same deviator, so a *smaller* obliquity than σ), and scale the whole response down
  linearly as p → 0: L → w L(σ*), Λ → w Λ(σ*), w = max(p, 0)/p_min — a barotropic stiffness, as in the granular
  elasticity at vanishing pressure. The substitute is continuous at p = p_min, finite for any p, rate independent,
  and it cannot carry p below zero: dp/dt ∝ p there, so p decays towards 0 (liquefaction) or recovers with
  dilation (cyclic mobility), but never turns tensile. Without effect ``lowp`` the margin ``p_floor`` = p/p_min − 1
  stops the run at the floor (the substitute is only seen inside the step that crosses it); with ``lowp`` the run
  continues on the substitute and ``p_floor`` reports +1.
* e outside [e_d, e_i] (vw). Margins ``e_below_ed`` = e − e_d(p) and ``e_above_ei`` = e_i(p) − e. Inside the kernels
  f_d and f_e use e clamped to [e_d, e_i] (f_d = 0 at e_d: the |D| term vanishes there). ``check_start`` refuses a
  start state outside the bounds with the computed e_d, e_i in the message; a start at e_d itself is accepted.
* e → e_d (vw): f_d = x^α, x = (e − e_d)/(e_c − e_d), has an infinite slope at e_d. It is evaluated as published, not
  smoothed or snapped: 0 at (and below) e_d, x^α above. The round-off δ ≈ 4u·e_d of e_d(p) (u = 2⁻⁵³) moves f_d by
  α x^(α−1) δ/(e_c − e_d), and by up to (δ/(e_c − e_d))^α at the edge itself (1e-2 for α = 0.13): the |D| term of a
  state is set by its inputs to a relative tol only where x ≥ (α δ/((e_c − e_d) tol))^(1/(1−α)) — x ≥ 2.2e-13 at the
  default tol 1e-5 for every built-in sand, 1.3e-7 at 1e-10 (docs/physics.md §H4).
* Negative radicand of F (high obliquity, beyond the tension cutoff). Margin ``F_radicand`` = the radicand; inside the
  kernels it is clamped at 0, the denominator 2 + √2 tanψ cos3θ at 1e-12 and F at 1e-6, so L and N stay finite.
* The |D| kink at D = 0 is left to the rate form (the engine's closed-form mixed solve); nothing is smoothed.
* |h| ≤ R (igs). ρ_h = |h|/R is clipped to ≤ 1 in the kernels; at ρ_h = 1 the radial part of ḣ vanishes, so an
  integration overshoot neither grows nor changes the stiffness. No margin is attached to it.

Effect ``density`` (vw) off: the pycnotropy factors are set to f_e = f_d = 1, i.e. the material responds as if its void
ratio were always the critical one e_c(p). f_b is kept: it carries the stiffness scale (units of h_s) and depends on
pressure only (through e_i(p)). No extra state is needed, the bound surface becomes exactly the Matsuoka–Nakai
critical-state surface, and the void-ratio margins report +1 (e is then not an input of the model).
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from ..jit import kernel, scratch6
from ..tensor import SQRT2, SQRT3, SQRT6, deviatoric_state, k_dot, k_spin_term
from .base import STRESS, AuditPlan, Effect, Kernels, Model, Param, Variable, limit_state, offsets
from .base import stress_from_state as stress  # the state begins with the stress
from ..errors import InputError

KOLYMBAS, VW = 3, 4

# effect bits (one numbering for both models; each declares the ones it has)
BASE, DENSITY, IGS, JAUMANN, LOWP = 0, 1, 2, 3, 4

# the parameters of each model in the order of its packed array par, and where each one is in it
#: the ranges (Param.why) where the models are numerically meaningful, each probed at both ends (tests/test_promises.py)
_P_MIN = Param("p_min", "kPa", 1e-3, 1e3,
               "pressure floor: margin p_floor, below it the low-pressure substitute (PHYSICS §H4)", low_open=False,
               high_open=False, why="T̂ = T/tr T is not evaluated below it: not below the error control's stress "
                                    "resolution, not above a laboratory's pressures")
_C_WHY = ("the equation is homogeneous of degree 1 in T, so the stress grows as exp(|C| ε): at |C| = 1e5 (100 times "
          "the published constants) it reaches the engine's range of 1 GPa within 1e-4 strain")
KOLYMBAS_PARAMETERS = (
    Param("C1", "-", -1e5, -0.1, "C1 (tr T) D; C1 < 0 for positive stiffness", low_open=False, high_open=False,
          why=_C_WHY + "; as C1 → 0 the stiffness (|C1| tr T) vanishes: at C1 = −1e-6 the error estimate is a third of "
                       "the error, at −1e-9 the control is singular"),
    Param("C2", "-", -1e5, 1e5, "C2 tr(TD)/tr T · T", low_open=False, high_open=False, why=_C_WHY),
    Param("C3", "-", -1e5, 1e5, "C3 T²/tr T · |D|", low_open=False, high_open=False, why=_C_WHY),
    Param("C4", "-", -1e5, 1e5, "C4 T*²/tr T · |D|", low_open=False, high_open=False, why=_C_WHY),
    _P_MIN,
)
KOLYMBAS_PAR = offsets(KOLYMBAS_PARAMETERS)
_VOID = "a void ratio of a granular packing at p = 0 (the loosest sands reach about 2)"
VW_PARAMETERS = (
    Param("phi_c", "deg", 1.0, 89.0, "critical friction angle φ_c", internal_scale=math.pi / 180.0,
          low_open=False, high_open=False,
          why="a = √3 (3 − sin φ_c)/(2√2 sin φ_c) grows as 1/φ_c and L's a² T̂⊗T̂ with it (at 1e-4° the control is "
              "singular); at 90° the critical state in compression reaches σ_r = 0"),
    Param("hs", "MPa", 1.0, 1e7, "granulate hardness h_s", internal_scale=1000.0, low_open=False,
          high_open=False, why="below 1 MPa e_i = e_i0 exp[−(3p/h_s)^n] underflows at pressures inside the engine's "
                               "range, and f_b with 1/e_i; 1e7 MPa (10 TPa) is a thousand times the published "
                               "values"),
    Param("n", "-", 0.01, 1.0, "exponent n of the compression law", low_open=False,
          why="f_b grows as 1/n; at n = 1 the compression law is linear in p, no longer a granulate's"),
    Param("ed0", "-", 0.0, 10.0, "minimum void ratio e_d0 at p = 0", high_open=False, why=_VOID),
    Param("ec0", "-", 0.0, 10.0, "critical void ratio e_c0 at p = 0", high_open=False, why=_VOID),
    Param("ei0", "-", 0.0, 10.0, "maximum void ratio e_i0 at p = 0", high_open=False, why=_VOID),
    Param("alpha", "-", 0.0, 10.0, "exponent α of f_d", low_open=False, high_open=False,
          why="f_b's bracket 3 + a² − √3 a ((e_i0 − e_d0)/(e_c0 − e_d0))^α stays positive only for small α (about 2 "
              "for the published sets); published values 0.1 to 0.3"),
    Param("beta", "-", 0.0, 10.0, "exponent β of f_e", low_open=False, high_open=False,
          why="the stiffness varies as (e_c/e)^β: at β = 50 a drained triaxial test exhausts the step budget in "
              "2 % strain"),
    Param("R", "-", 1e-6, 0.01, "igs: elastic range R of |h|", low_open=False, high_open=False,
          why="the step size follows the strain scale R: at 1e-7 a drained triaxial test to 5 % takes 1e5 steps, at "
              "1e-9 it exhausts the step budget; above 1 % the intergranular strain is no longer small"),
    Param("mR", "-", 1.0, 20.0, "igs: stiffness factor m_R after a 180° reversal", low_open=False,
          high_open=False, why="at m_R = 100 the step size underflows after a reversal"),
    Param("mT", "-", 1.0, 20.0, "igs: stiffness factor m_T after a 90° change", low_open=False,
          high_open=False, why="at most m_R"),
    Param("beta_r", "-", 0.01, 100.0, "igs: exponent β_r of the h evolution", low_open=False, high_open=False,
          why="ρ_h^β_r → 1 as β_r → 0, a switch at h = 0 no step resolves (β_r = 1e-6 exhausts the step budget)"),
    Param("chi", "-", 0.0, 1000.0, "igs: exponent χ of the stiffness interpolation", high_open=False,
          why="ρ_h^χ switches the stiffness where 1 − ρ_h ≈ 1/χ, which multiplies the integration error of ρ_h by "
              "χ: at χ = 1e6 the error estimate is a third of the error, at 1e8 it misses a 20 % error (published "
              "values 1 to 10)"),
    _P_MIN,
)
VW_PAR = offsets(VW_PARAMETERS)
P_MIN_DEFAULT = 1.0  # kPa

_DEN_FLOOR = 1e-12  # floor of the denominator 2 + √2 tanψ cos3θ in F
_F_FLOOR = 1e-6  # floor of F (reached only beyond the tension cutoff)
METRIC = 1.0 / 3.0  # |D|_m with m = 1/3 is the Euclidean |D|


# ---------------------------------------------------------------------------------------------- kernels
@kernel(counted=False)
def _on(flags, bit):
    return (flags >> bit) & 1 == 1


@kernel(counted=False)
def _low_pressure(sig, p_min):
    """(lift, w) of the low-pressure substitute (module docstring, PHYSICS §H4): below the floor p_min the kernels
    take L and Λ at the stress lifted isotropically by ``lift`` = p_min − p and scale them by w = max(p, 0)/p_min;
    (0, 1) at and above the floor."""
    p = (sig[0] + sig[1] + sig[2]) / 3.0
    if p >= p_min:
        return 0.0, 1.0
    return p_min - p, max(p, 0.0) / p_min


@kernel(counted=False)
def _vw_a(par):
    """a = √3 (3 − sin φ_c)/(2√2 sin φ_c)   (PHYSICS §H2; φ_c arrives in radians)."""
    s = math.sin(par[VW_PAR.phi_c])
    return SQRT3 * (3.0 - s) / (2.0 * SQRT2 * s)


@kernel(counted=False)
def _vw_shape6(t0, t1, t2, t3, t4, t5):
    """Matsuoka–Nakai shape factor F of T̂* (PHYSICS §H2) and its radicand (clamped as in the module docstring), from
    the Mandel components of T̂* (scalars: the hot path allocates nothing)."""
    n2 = 0.0
    n2 += t0 * t0
    n2 += t1 * t1
    n2 += t2 * t2
    n2 += t3 * t3
    n2 += t4 * t4
    n2 += t5 * t5
    tpsi = SQRT3 * math.sqrt(n2)
    c3 = -1.0
    if n2 > 1e-30:
        r = 1.0 / SQRT2
        a23 = t3 * r
        a13 = t4 * r
        a12 = t5 * r
        det = t0 * (t1 * t2 - a23 * a23) - a12 * (a12 * t2 - a23 * a13) + a13 * (a12 * a23 - t1 * a13)
        c3 = -SQRT6 * 3.0 * det / n2 ** 1.5  # tr(T̂*³) = 3 det T̂* for a deviator
        c3 = min(1.0, max(-1.0, c3))
    den = max(2.0 + SQRT2 * tpsi * c3, _DEN_FLOOR)
    rad = tpsi * tpsi / 8.0 + (2.0 - tpsi * tpsi) / den
    F = math.sqrt(max(rad, 0.0)) - tpsi / (2.0 * SQRT2)
    return max(F, _F_FLOOR), rad


@kernel(counted=False)
def _vw_voids(par, p):
    """(e_i, e_c, e_d) at mean stress p > 0 (kPa): e_x0 exp[−(3p/h_s)^n]."""
    x = math.exp(-((3.0 * p / par[VW_PAR.hs]) ** par[VW_PAR.n]))
    return par[VW_PAR.ei0] * x, par[VW_PAR.ec0] * x, par[VW_PAR.ed0] * x


@kernel(counted=False)
def _vw_fb_denominator(par):
    a = _vw_a(par)
    r = (par[VW_PAR.ei0] - par[VW_PAR.ed0]) / (par[VW_PAR.ec0] - par[VW_PAR.ed0])
    return 3.0 + a * a - SQRT3 * a * r ** par[VW_PAR.alpha]


@kernel(counted=False)
def _vw_factors(par, flags, e, p):
    """(f_b, f_e, f_d) of PHYSICS §H2 at mean stress p > 0; e clamped to [e_d, e_i]; f_e = f_d = 1 without density."""
    hs = par[VW_PAR.hs]
    n = par[VW_PAR.n]
    ps = 3.0 * p / hs
    ei, ec, ed = _vw_voids(par, p)
    fb = (hs / n) * ((1.0 + ei) / ei) * (par[VW_PAR.ei0] / par[VW_PAR.ec0]) ** par[VW_PAR.beta] * ps ** (1.0 - n)
    fb /= _vw_fb_denominator(par)
    if not _on(flags, DENSITY):
        return fb, 1.0, 1.0
    ee = min(max(e, ed), ei)
    fd = ((ee - ed) / (ec - ed)) ** par[VW_PAR.alpha]
    fe = (ec / ee) ** par[VW_PAR.beta]
    return fb, fe, fd


@kernel(counted=False)
def _vw_base(par, flags, e, sig, L, lam):
    """L and Λ = −f_d N of von Wolffersdorff's equation at σ (engine convention): σ̇ = L:D + Λ|D|.

    Allocation-free: T̂ is kept in ``lam`` until Λ overwrites it (the arithmetic is that of the plain formulas)."""
    lift, w = _low_pressure(sig, par[VW_PAR.p_min])
    tr = (sig[0] + lift) + (sig[1] + lift) + (sig[2] + lift)
    for i in range(6):
        lam[i] = ((sig[i] + lift) if i < 3 else sig[i]) / tr  # T̂
    F, _rad = _vw_shape6(lam[0] - 1.0 / 3.0, lam[1] - 1.0 / 3.0, lam[2] - 1.0 / 3.0, lam[3], lam[4], lam[5])
    fb, fe, fd = _vw_factors(par, flags, e, tr / 3.0)
    a = _vw_a(par)
    c = fb * fe / k_dot(lam, lam)
    c *= w  # below the floor: the whole response scales with max(p, 0)/p_min
    for i in range(6):
        for j in range(6):
            L[i, j] = c * a * a * lam[i] * lam[j]
        L[i, i] += c * F * F
    for i in range(6):
        that = lam[i]
        ts = that - 1.0 / 3.0 if i < 3 else that
        lam[i] = -c * fd * a * F * (that + ts)


@kernel(counted=False)
def _square6(a0, a1, a2, a3, a4, a5):
    """The Mandel components of a·a (the matrix product of a symmetric tensor with itself), on scalars."""
    r = 1.0 / SQRT2
    a23 = a3 * r
    a13 = a4 * r
    a12 = a5 * r
    return (a0 * a0 + a12 * a12 + a13 * a13, a12 * a12 + a1 * a1 + a23 * a23, a13 * a13 + a23 * a23 + a2 * a2,
            SQRT2 * (a12 * a13 + a1 * a23 + a23 * a2), SQRT2 * (a0 * a13 + a12 * a23 + a13 * a2),
            SQRT2 * (a0 * a12 + a12 * a1 + a13 * a23))


@kernel(counted=False)
def _kolymbas_base(par, flags, sig, L, lam):
    """L and Λ = −N of the four-constant equation at σ (engine convention): σ̇ = L:D + Λ|D|. Allocation-free."""
    lift, w = _low_pressure(sig, par[KOLYMBAS_PAR.p_min])
    s0 = sig[0] + lift
    s1 = sig[1] + lift
    s2 = sig[2] + lift
    tr = s0 + s1 + s2
    sq = _square6(s0, s1, s2, sig[3], sig[4], sig[5])
    m = tr / 3.0
    sd2 = _square6(s0 - m, s1 - m, s2 - m, sig[3], sig[4], sig[5])
    c1 = par[KOLYMBAS_PAR.C1]
    c2 = par[KOLYMBAS_PAR.C2]
    for i in range(6):
        lam[i] = (s0, s1, s2, sig[3], sig[4], sig[5])[i]  # the lifted stress, until Λ overwrites it
    for i in range(6):
        for j in range(6):
            L[i, j] = -w * c2 * lam[i] * lam[j] / tr
        L[i, i] -= w * c1 * tr
    for i in range(6):
        lam[i] = w * (par[KOLYMBAS_PAR.C3] * sq[i] + par[KOLYMBAS_PAR.C4] * sd2[i]) / tr


@kernel(counted=False)
def _base(mid, par, flags, e, sig, L, lam):
    if mid == KOLYMBAS:
        _kolymbas_base(par, flags, sig, L, lam)
    else:
        _vw_base(par, flags, e, sig, L, lam)


@kernel(counted=False)
def _igs_direction_into(par, q, k0, hhat):
    """ρ_h (clipped to ≤ 1) of h = q[k0:k0 + 6]; writes ĥ into hhat (0 at h = 0; scaled, so no underflow)."""
    hmax = 0.0
    for i in range(6):
        hmax = max(hmax, abs(q[k0 + i]))
    if hmax == 0.0:
        for i in range(6):
            hhat[i] = 0.0
        return 0.0
    for i in range(6):
        hhat[i] = q[k0 + i] / hmax
    ns = math.sqrt(k_dot(hhat, hhat))
    for i in range(6):
        hhat[i] /= ns
    return min(hmax * ns / par[VW_PAR.R], 1.0)


@kernel(counted=False)
def _igs_stiffness(par, H, lam, q, D, hhat):
    """Turn (H, Λ) = (L, Λ) into (M, 0) of PHYSICS §H3 in engine convention, in place, on the piece of D
    (1: ĥ:D > 0, 0: ĥ:D ≤ 0); h = q[6:12], ĥ is written into ``hhat``. Returns the piece."""
    rho = _igs_direction_into(par, q, 6, hhat)
    rc = rho ** par[VW_PAR.chi]
    mR = par[VW_PAR.mR]
    mT = par[VW_PAR.mT]
    coef = rc * mT + (1.0 - rc) * mR
    loading = k_dot(hhat, D) > 0.0
    for i in range(6):  # row i of M needs row i of L only
        Lh = 0.0
        for j in range(6):
            Lh += H[i, j] * hhat[j]
        if loading:
            v = rc * ((1.0 - mT) * Lh + lam[i])
            for j in range(6):
                H[i, j] = coef * H[i, j] + v * hhat[j]
        else:
            v = rc * (mR - mT) * Lh
            for j in range(6):
                H[i, j] = coef * H[i, j] + v * hhat[j]
        lam[i] = 0.0
    return 1 if loading else 0


@kernel(counted=False)
def form(mid, par, flags, e, q, D, W, H, lam, s0):
    _base(mid, par, flags, e, q, H, lam)
    piece = 0
    if mid == VW and _on(flags, IGS):
        piece = _igs_stiffness(par, H, lam, q, D, s0)  # s0 serves as scratch for ĥ until it is set below
    if _on(flags, JAUMANN):
        k_spin_term(q, W, s0)
    else:
        for i in range(6):
            s0[i] = 0.0
    return piece, METRIC


@kernel(counted=False)
def state_rates(mid, par, flags, e, q, D, W, sd, qd):
    """dq/dt at D given the stress rate sd there: the stress block is sd itself, then (vw) the §H3 law of h."""
    for i in range(6):
        qd[i] = sd[i]
    if mid == VW:
        for i in range(6, 12):
            qd[i] = 0.0
        if _on(flags, IGS):
            hhat = qd[6:12]  # ĥ, until the rate of h overwrites it
            rho = _igs_direction_into(par, q, 6, hhat)
            hD = k_dot(hhat, D)
            f = rho ** par[VW_PAR.beta_r] * hD if hD > 0.0 else 0.0
            for i in range(6):
                qd[6 + i] = D[i] - f * hhat[i]
            if _on(flags, JAUMANN):
                spin = scratch6()
                k_spin_term(q[6:12], W, spin)
                for i in range(6):
                    qd[6 + i] += spin[i]


@kernel(counted=False)
def margins(mid, par, flags, e, q, out):
    p = (q[0] + q[1] + q[2]) / 3.0
    p_min = par[KOLYMBAS_PAR.p_min] if mid == KOLYMBAS else par[VW_PAR.p_min]
    out[0] = 1.0 if _on(flags, LOWP) else p / p_min - 1.0
    if mid == VW:
        if _on(flags, DENSITY):
            ei, _ec, ed = _vw_voids(par, max(p, p_min))
            out[1] = e - ed
            out[2] = ei - e
        else:
            out[1] = 1.0
            out[2] = 1.0
        lift, _ = _low_pressure(q, p_min)  # the radicand where the kernels evaluate F
        tr = (q[0] + lift) + (q[1] + lift) + (q[2] + lift)
        _F, rad = _vw_shape6((q[0] + lift) / tr - 1.0 / 3.0, (q[1] + lift) / tr - 1.0 / 3.0,
                             (q[2] + lift) / tr - 1.0 / 3.0, q[3] / tr, q[4] / tr, q[5] / tr)
        out[3] = rad


# ---------------------------------------------------------------------------------------------- classes
#: intergranular strain (Niemunis & Herle 1997), PHYSICS §H3: "typical values" [pub]; the defaults of vw's igs set
IGS_TYPICAL = {"R": 1e-4, "mR": 5.0, "mT": 2.0, "beta_r": 0.5, "chi": 6.0}

_HGRAN = Variable("intergranular_strain", 6, "-", 1e-6,
                  "intergranular strain h of Niemunis & Herle (compression positive; 0 unless igs). Error "
                  "controlled like the stress: an uncontrolled h drifts (it sets the stiffness of every later "
                  "step, which the stress's local estimate cannot see); the square-root singularity of its "
                  "evolution at h = 0 (ρ^β_r) is met by the engine's short-step rule (gshlab.engine.controller)")


_BASE = Effect("base", BASE, "the core rate equation L:D + N|D| (always on)")
_JAUMANN = Effect("jaumann", JAUMANN, "Jaumann (co-rotational) stress rate: adds W·σ − σ·W for paths with spin")
_LOWP = Effect("lowp", LOWP, "continue below p_min on the low-pressure substitute instead of stopping (PHYSICS §H4)",
               default=False, label="numerical remedy")


class _Hypoplastic(Model):
    """Shared plumbing: the always-on base effect, start checks, the analysis functions below."""

    spin_effect = "jaumann"
    #: the limit surface of :meth:`limit_surfaces` (gshlab yield's ``surface`` column)
    surfaces = ("bound",)

    @property
    def small_strain_stiffness(self) -> bool:
        """Only with intergranular strain (PHYSICS §H3): without it, the "small-strain" stiffness is L."""
        return "igs" in self.effects_on

    @classmethod
    def resolve_effects(cls, effects) -> frozenset:
        return super().resolve_effects(effects) | {"base"}

    def _check_sigma(self, sigma0) -> np.ndarray:
        sig = np.asarray(sigma0, dtype=float)
        if sig.shape != (6,) or not np.isfinite(sig).all():
            raise InputError(f"start stress of model {self.name} must be a finite Mandel 6-vector, got {sigma0!r}")
        p = float(sig[:3].sum() / 3.0)
        p_min = self.params["p_min"]
        if p < p_min:
            raise InputError(f"start mean stress p = {p:g} kPa of model {self.name} is below its floor "
                             f"p_min = {p_min:g} kPa")
        return sig

    def limit_surface(self, p, lode_deg, e):
        return limit_surface(self, p, lode_deg, e)

    def limit_surfaces(self, p, lode_deg, e):
        """The bound surface, in the shape of GSH's two (:func:`limit_surfaces`)."""
        return limit_surfaces(self, p, lode_deg, e)

    def flow_direction(self, sig, e):
        B = bound_direction(self, sig, e)
        return B / np.linalg.norm(B)

    def audit_plan(self, effect, spin):
        """Without spin the Jaumann terms vanish and the low-pressure substitute acts only below p_min, where the run
        without it has no rows: both contribute exactly 0 over the rows a rerun would share. Intergranular strain
        owns h, whose size and direction change the stiffness on the scale R/2 (PHYSICS §H3: ρ_h^χ goes from 0 to
        1 as |h| grows to R). Everything else: the twin (Model.audit_plan)."""
        if effect == "lowp" or (effect == "jaumann" and not spin):
            return AuditPlan(exact=0.0)
        if effect == "igs":
            h = self.slices()["intergranular_strain"]
            return AuditPlan(twin=self.audit_twin(effect), state=tuple(range(h.start, h.stop)),
                             resolution=((0.5 * self.params["R"], 0.0),) * 6, start_as_run=True)
        return super().audit_plan(effect, spin)

    def audit_feedback(self):
        """The stress, and h where intergranular strain is on (the base equation never reads h)."""
        return tuple(range(12 if "igs" in self.effects_on else 6))

    def base_form(self, sig, e) -> tuple[np.ndarray, np.ndarray]:
        """(L, Λ) of the base equation at stress σ (engine convention), intergranular strain ignored."""
        q = np.zeros(self.nq)
        q[:6] = sig
        flags = self.flags & ~(1 << IGS) & ~(1 << JAUMANN)
        H = np.zeros((6, 6))
        lam = np.zeros(6)
        s0 = np.zeros(6)
        form(self.kernel_id, self.param_array, flags, float(e), q, np.ones(6), np.zeros(3), H, lam, s0)
        return H, lam


class Kolymbas(_Hypoplastic):
    """Kolymbas/Wu four-constant hypoplastic equation, PHYSICS §H1. State: the stress. Homogeneous of degree 1 in σ."""

    name = "kolymbas"
    kernel_id = KOLYMBAS
    kernels = Kernels(stress, form, state_rates, margins)
    title = "Kolymbas/Wu four-constant hypoplasticity"
    reference = "PHYSICS §H1"
    parameters = KOLYMBAS_PARAMETERS
    defaults: ClassVar[dict[str, float]] = {"p_min": P_MIN_DEFAULT}
    internal = (STRESS,)
    effects = (_BASE, _JAUMANN, _LOWP)
    limits = ("p_floor",)

    def check_start(self, sigma0, e0) -> None:
        self._check_sigma(sigma0)

    def initial_state(self, sigma0, e0, h0=None) -> np.ndarray:
        if h0 is not None:
            raise InputError("model kolymbas has no intergranular strain (h0 is for vw with igs)")
        self.check_start(sigma0, e0)
        return np.array(sigma0, dtype=float)


class VonWolffersdorff(_Hypoplastic):
    """von Wolffersdorff (1996) hypoplasticity with optional intergranular strain, PHYSICS §H2, §H3.

    State ``q`` = [σ (6, kPa), h (6)], both compression positive; h stays 0 without effect ``igs``.
    """

    name = "vw"
    kernel_id = VW
    kernels = Kernels(stress, form, state_rates, margins)
    title = "von Wolffersdorff (1996) hypoplasticity, Niemunis-Herle intergranular strain"
    reference = "PHYSICS §H2, §H3"
    parameters = VW_PARAMETERS
    #: p_min and the "typical" intergranular-strain values of Niemunis & Herle (PHYSICS §H3), used when not given
    defaults: ClassVar[dict[str, float]] = {"p_min": P_MIN_DEFAULT, **IGS_TYPICAL}
    internal = (STRESS, _HGRAN)
    effects = (
        _BASE,
        Effect("density", DENSITY, "pycnotropy f_e, f_d (off: f_e = f_d = 1, the response at e = e_c(p))"),
        Effect("igs", IGS, "intergranular strain of Niemunis & Herle 1997 (PHYSICS §H3)", default=False),
        _JAUMANN,
        _LOWP,
    )
    limits = ("p_floor", "e_below_ed", "e_above_ei", "F_radicand")

    @property
    def piecewise(self) -> bool:
        """With intergranular strain the rate form has two pieces, loading ĥ:D > 0 and unloading (PHYSICS §H3)."""
        return "igs" in self.effects_on

    def check_params(self, params: dict) -> None:
        ed0, ec0, ei0 = params["ed0"], params["ec0"], params["ei0"]
        if not ed0 < ec0 < ei0:
            raise InputError(f"model vw needs ed0 < ec0 < ei0, got ed0 = {ed0:g}, ec0 = {ec0:g}, ei0 = {ei0:g}")
        if params["mT"] > params["mR"]:
            raise InputError(f"model vw needs mT <= mR, got mT = {params['mT']:g}, mR = {params['mR']:g}")
        if _vw_fb_denominator(self.param_array) <= 0.0:
            raise InputError("model vw: 3 + a² − √3 a ((ei0−ed0)/(ec0−ed0))^alpha must be > 0 (the isotropic state "
                             "on the e_i line lies outside the bound surface); lower alpha or change the void ratios")

    def void_ratios(self, p: float) -> tuple[float, float, float]:
        """(e_i, e_c, e_d) at mean stress p (kPa, compression positive), PHYSICS §H2."""
        return tuple(float(v) for v in _vw_voids(self.param_array, float(p)))

    def check_start(self, sigma0, e0, h0=None) -> None:
        sig = self._check_sigma(sigma0)
        p = float(sig[:3].sum() / 3.0)
        if "density" in self.effects_on:
            ei, _ec, ed = self.void_ratios(p)
            if not ed <= e0 <= ei:
                raise InputError(f"start void ratio e0 = {e0:g} of model vw is outside [e_d, e_i] = [{ed:.4f}, "
                                 f"{ei:.4f}] at p = {p:g} kPa")
        rad = self.margins(np.concatenate([sig, np.zeros(6)]), e0)[self.limits.index("F_radicand")]
        if rad < 0.0:
            raise InputError(f"start stress of model vw is too oblique (negative radicand {rad:.3g} of F; "
                             f"beyond the tension cutoff)")
        if h0 is not None:
            h = np.asarray(h0, dtype=float)
            if h.shape != (6,) or not np.all(np.isfinite(h)):
                raise InputError(f"h0 must be a finite Mandel 6-vector, got {h0!r}")
            if "igs" not in self.effects_on and np.any(h != 0.0):
                raise InputError("h0 needs the effect igs (intergranular strain) switched on")
            if np.linalg.norm(h) > self.params["R"] * (1.0 + 1e-12):
                raise InputError(f"|h0| = {np.linalg.norm(h):.3g} exceeds R = {self.params['R']:g}")

    initial_state_checks = True  # the start options' checks come last in check_start

    def initial_state(self, sigma0, e0, h0=None) -> np.ndarray:
        self.check_start(sigma0, e0, h0)
        q = np.zeros(12)
        q[:6] = sigma0
        if h0 is not None:
            q[6:] = h0
        return q

    def extra_columns(self, q, e) -> dict:
        if "igs" not in self.effects_on:
            return {}
        q = np.atleast_2d(q)
        return {"rho_h": np.linalg.norm(q[:, 6:12], axis=1) / self.params["R"]}


# ---------------------------------------------------------------------------------------------- analysis
def bound_direction(model: Model, sig, e) -> np.ndarray:
    """B = −L⁻¹:Λ at σ (engine convention): |B| = 1 on the bound surface, where B is the flow direction D/|D|."""
    L, lam = model.base_form(sig, e)
    return -np.linalg.solve(L, lam)


def limit_surface(model: Model, p: float, lode_deg, e: float | None = None) -> dict:
    """The bound (limit) surface |L⁻¹:N| = 1 over the Lode angle at mean stress p (kPa), PHYSICS §H1, §H2.

    For each Lode angle θ (0° triaxial compression, 60° triaxial extension, compression positive) the ray
    σ(r) = p I + r p · (unit deviator at θ) is searched for the first r = σ_s/P with |B(σ)| = 1, B = −L⁻¹:Λ. Returns
    arrays ``lode_deg, p, q, ratio_s, phi_mc_deg, flow_angle_deg, dilatancy``: q = √(3/2) σ_s; phi_mc_deg from
    sin φ = (σ1 − σ3)/(σ1 + σ3); flow_angle_deg the angle in Mandel stress space between the flow direction B
    (compression-positive strain) and the outward normal ∇_σ|B| (central differences; 0 = associated); dilatancy
    = −tr B/(√(2/3)|dev B|) = −dε_v/dε_q (> 0 dilates). vw needs ``e`` (dense, critical, loose); kolymbas ignores it.
    The intergranular strain plays no part (the surface is the base model's).
    """
    e = _surface_void_ratio(model, e)
    rows = [_bound_state(model, p, float(th), e)[0] for th in np.atleast_1d(np.asarray(lode_deg, dtype=float))]
    return {k: np.array([row[k] for row in rows], dtype=float) for k in rows[0]}


def limit_surfaces(model: Model, p: float, lode_deg, e: float | None = None) -> dict:
    """{"bound": ...} in the shape of :meth:`gshlab.models.gsh.GSH.limit_surfaces`: the bound surface's rows over
    the Lode angles where it exists (:func:`limit_surface`), the unit flow directions B/|B| there, ``first`` (the only
    surface: always) and a note naming the Lode angles without one (or why there is none at all)."""
    e = _surface_void_ratio(model, e)
    if np.linalg.norm(bound_direction(model, deviatoric_state(p, 0.0, 0.0), e)) >= 1.0:
        return {"bound": {"rows": None, "flow": None, "first": None,
                          "note": f"the isotropic state at p = {p:g} kPa is outside the bound surface"}}
    rows, flows, missing = [], [], []
    for th in np.atleast_1d(np.asarray(lode_deg, dtype=float)):
        try:
            row, B = _bound_state(model, p, float(th), e)
        except InputError as err:  # no bound surface before the tension cutoff at this Lode angle
            missing.append((float(th), str(err)))
            continue
        rows.append(row)
        flows.append(B / np.linalg.norm(B))
    note = "; ".join(msg for _, msg in missing)
    if not rows:
        return {"bound": {"rows": None, "flow": None, "first": None, "note": note}}
    return {"bound": {"rows": {k: np.array([r[k] for r in rows], dtype=float) for k in rows[0]},
                      "flow": np.array(flows), "first": np.ones(len(rows), dtype=bool), "note": note}}


def _surface_void_ratio(model: Model, e) -> float:
    if isinstance(model, VonWolffersdorff) and e is None:
        raise InputError("the limit surface of model vw needs the void ratio e")
    return 0.0 if e is None else float(e)


def _bound_state(model: Model, p: float, lode: float, e: float) -> tuple[dict, np.ndarray]:
    """(SPEC yield columns, flow direction B) on the bound surface at (p, θ)."""
    r = _limit_ratio(model, p, lode, e)
    sig = deviatoric_state(p, r, lode)
    B = bound_direction(model, sig, e)
    return limit_state(lode, p, r, B, _bound_normal(model, sig, e)), B


def _limit_ratio(model: Model, p: float, lode: float, e: float) -> float:
    """First root r of |B(σ(r))| = 1 along the ray at (p, θ), bracketed on a grid up to the tension cutoff."""
    # imported here, not at module level: the CLI's start-up does not pay for scipy
    from scipy.optimize import brentq

    def excess(r):
        return float(np.linalg.norm(bound_direction(model, deviatoric_state(p, r, lode), e))) - 1.0

    unit = deviatoric_state(1.0, 1.0, lode)[:3] - 1.0
    r_max = 1.0 / max(-unit.min(), 1e-12)  # the smallest principal stress reaches 0
    grid = np.linspace(0.0, r_max * (1.0 - 1e-6), 201)
    if excess(0.0) >= 0.0:
        raise InputError(f"model {model.name}: the isotropic state at p = {p:g} kPa is outside the bound surface")
    for lo, hi in zip(grid[:-1], grid[1:]):
        cur = excess(hi)
        if cur >= 0.0:
            return brentq(excess, lo, hi, xtol=1e-13, rtol=1e-13)
    raise InputError(f"model {model.name}: no bound surface before the tension cutoff at Lode angle {lode:g}°")


def _bound_normal(model: Model, sig, e: float) -> np.ndarray:
    """∇_σ |B| by central differences (step 1e-6 p), the outward normal of the bound surface in Mandel space."""
    step = 1e-6 * float(sig[:3].mean())
    normal = np.zeros(6)
    for i in range(6):
        ds = np.zeros(6)
        ds[i] = step
        normal[i] = (np.linalg.norm(bound_direction(model, sig + ds, e))
                     - np.linalg.norm(bound_direction(model, sig - ds, e))) / (2.0 * step)
    return normal


__all__ = ["Kolymbas", "VonWolffersdorff", "bound_direction", "limit_surface", "limit_surfaces"]
