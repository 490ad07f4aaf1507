"""Reference models with closed-form answers: linear elasticity and stress relaxation (and, in
:mod:`gshlab.models.hypoelastic`, power-law hypoelasticity).

They are the engine's yardsticks, not soil models:

* ``elastic``: dσ/dt = C:D, C = 3K·(I⊗I)/3 + 2G·P_dev, K = E/(3(1−2ν)), G = E/(2(1+ν)). Every mixed path has a
  closed-form answer (drained triaxial: dσ_a = E dε_a; oedometer: K0 = ν/(1−ν); ...).
* ``relaxation``: a standard linear solid in Maxwell form, the engine's *stiff* yardstick. State: the stress σ and
  the equilibrium stress σ_eq,
      dσ/dt = C:D − (σ − σ_eq)/τ,     dσ_eq/dt = C_∞:D,
  C = C(E, ν) the instantaneous and C_∞ = C(E_∞, ν) the long-term stiffness, E_∞ = E_inf (p_eq/p_ref)^n with
  p_eq = tr σ_eq/3 (n = 0: linear; E_inf = 0: a Maxwell fluid, σ_eq stays at the start stress). The overstress
  σ − σ_eq relaxes at the rate 1/τ: with τ far below the duration of a path the system is stiff (eigenvalue −1/τ),
  explicit methods are limited to steps of order τ, L-stable implicit ones are not. With n > 0 the slow manifold
  the overstress follows, τ(C − C_∞(σ_eq)):D, moves with the state, so accuracy along it is tested too. Rate
  dependent. Closed forms for n = 0 and a constant strain rate D from σ = σ_eq (start in equilibrium):
      σ_eq(t) = σ_eq(0) + C_∞:D t,   σ − σ_eq = τ (C − C_∞):D (1 − exp(−t/τ)),
  and under constant stress (creep, isotropic C, C_∞ with the same ν) the overstress decays as
  exp(−(E_inf/E) t/τ) while dε/dt = C⁻¹:(σ − σ_eq)/τ.

Both keep the stress as the first six state variables and add the spin terms W·σ − σ·W to its rate (and to σ_eq's);
compression-positive stress and strain, kPa.
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from ..jit import kernel
from ..tensor import k_spin_term
from .base import STRESS, Kernels, Model, Param, Variable, offsets
from .base import stress_from_state as stress  # the state begins with the stress
from ..errors import InputError

ELASTIC, RELAXATION = 0, 5  # kernel ids

# the parameters of each model in the order of its packed array par, and where each one is in it
#: the ranges (Param.why) were probed at both ends: tests/test_promises.py runs every model there
_E_WHY = ("below, a unit strain moves the stress by less than the error control's floor of 1 kPa; above, the rows of the mixed control differ by more than double precision resolves (1e15 kPa: singular)")
_NU_WHY = "K/G = 2(1 + ν)/(3(1 − 2ν)) within [1/150, 500]: K grows without bound at ν = 0.5, G at ν = −1"
_PREF_WHY = "within the engine's stress range (1 GPa) and above the error control's stress floor (1 kPa)"
ELASTIC_PARAMETERS = (
    Param("E", "kPa", 1e-3, 1e12, "Young's modulus", low_open=False, high_open=False, why=_E_WHY),
    Param("nu", "-", -0.99, 0.499, "Poisson's ratio", low_open=False, high_open=False, why=_NU_WHY),
)
ELASTIC_PAR = offsets(ELASTIC_PARAMETERS)
RELAXATION_PARAMETERS = (
    Param("E", "kPa", 1e-3, 1e12, "instantaneous Young's modulus", low_open=False, high_open=False, why=_E_WHY),
    Param("nu", "-", -0.99, 0.499, "Poisson's ratio (instantaneous and long-term)", low_open=False,
          high_open=False, why=_NU_WHY),
    Param("E_inf", "kPa", 0.0, 1e12, "long-term Young's modulus (0: Maxwell fluid); at most E",
          low_open=False, high_open=False, why="at most E"),
    Param("tau", "s", 1e-6, 1e12, "relaxation time of the overstress", low_open=False, high_open=False,
          why="the engine's range of segment durations: a shorter relaxation no path resolves, a longer one no "
              "path sees"),
    Param("n", "-", 0.0, 1.0, "pressure exponent of the long-term modulus (0: linear)", low_open=False,
          why="at n = 1 the long-term modulus grows as p and the stress exponentially"),
    Param("p_ref", "kPa", 1e-3, 1e6, "reference pressure of the long-term modulus", low_open=False,
          high_open=False, why=_PREF_WHY),
)
RELAXATION_PAR = offsets(RELAXATION_PARAMETERS)


@kernel(counted=False)
def _bulk_shear(E, nu):
    """(K, G) of Young's modulus E and Poisson's ratio ν: K = E/(3(1 − 2ν)), G = E/(2(1 + ν))."""
    return E / (3.0 * (1.0 - 2.0 * nu)), E / (2.0 * (1.0 + nu))


@kernel(counted=False)
def fill_isotropic(H, K, G):
    """H = the isotropic stiffness 3K (I⊗I)/3 + 2G P_dev (Mandel 6x6) of bulk modulus K and shear modulus G."""
    for i in range(6):
        for j in range(6):
            H[i, j] = 0.0
    for i in range(3):
        for j in range(3):
            H[i, j] = K - 2.0 * G / 3.0
        H[i, i] += 2.0 * G
    for i in range(3, 6):
        H[i, i] = 2.0 * G


@kernel(counted=False)
def _moduli(mid, par):
    """(K, G) of the (instantaneous) stiffness C."""
    if mid == ELASTIC:
        return _bulk_shear(par[ELASTIC_PAR.E], par[ELASTIC_PAR.nu])
    return _bulk_shear(par[RELAXATION_PAR.E], par[RELAXATION_PAR.nu])


@kernel(counted=False)
def form(mid, par, flags, e, q, D, W, H, lam, s0):
    K, G = _moduli(mid, par)
    fill_isotropic(H, K, G)
    k_spin_term(q, W, s0)
    if mid == RELAXATION:
        inv_tau = 1.0 / par[RELAXATION_PAR.tau]
        for i in range(6):
            s0[i] -= (q[i] - q[6 + i]) * inv_tau
    for i in range(6):
        lam[i] = 0.0
    return 0, 1.0 / 3.0


@kernel(counted=False)
def state_rates(mid, par, flags, e, q, D, W, sd, qd):
    """dq/dt given the stress rate sd at D: the stress block is sd; relaxation adds dσ_eq/dt = C_∞:D + spin."""
    for i in range(6):
        qd[i] = sd[i]
    if mid == RELAXATION:
        E_inf = par[RELAXATION_PAR.E_inf]
        if par[RELAXATION_PAR.n] != 0.0:
            p_eq = (q[6] + q[7] + q[8]) / 3.0
            E_inf *= (max(p_eq, 0.0) / par[RELAXATION_PAR.p_ref]) ** par[RELAXATION_PAR.n]
        K, G = _bulk_shear(E_inf, par[RELAXATION_PAR.nu])
        tr = D[0] + D[1] + D[2]
        k_spin_term(q[6:12], W, qd[6:12])
        for i in range(6):
            qd[6 + i] += 2.0 * G * D[i]
        for i in range(3):
            qd[6 + i] += (K - 2.0 * G / 3.0) * tr


@kernel(counted=False)
def margins(mid, par, flags, e, q, out):
    """p_eq_zero (relaxation): the long-term modulus with n > 0 needs p_eq > 0; linear elasticity has no limits."""
    if mid == RELAXATION:
        out[0] = (q[6] + q[7] + q[8]) / 3.0 / par[RELAXATION_PAR.p_ref] if par[RELAXATION_PAR.n] != 0.0 else 1.0


def moduli_columns(K: float, G: float) -> dict:
    """The SPEC moduli columns (E_v ... nu_hh; kPa) of an isotropic material of bulk modulus K and shear modulus G."""
    E = 9.0 * K * G / (3.0 * K + G)
    nu = (3.0 * K - 2.0 * G) / (2.0 * (3.0 * K + G))
    return {"E_v": E, "E_h": E, "G_vh": G, "G_hh": G, "nu_vh": nu, "nu_hv": nu, "nu_hh": nu}


class LinearElastic(Model):
    name = "elastic"
    kernel_id = ELASTIC
    kernels = Kernels(stress, form, state_rates, margins)
    title = "isotropic linear elasticity (engine reference)"
    reference = "closed form"
    parameters = ELASTIC_PARAMETERS
    internal = (STRESS,)
    limits = ()

    def initial_state(self, sigma0, e0, **options):
        return np.array(sigma0, dtype=float)

    def moduli(self, sig_v, sig_h, e):
        return moduli_columns(self.bulk, self.shear)

    @property
    def bulk(self) -> float:
        return _bulk_shear(self.params["E"], self.params["nu"])[0]

    @property
    def shear(self) -> float:
        return _bulk_shear(self.params["E"], self.params["nu"])[1]


class StressRelaxation(Model):
    """Standard linear solid in Maxwell form (module docstring): the stiff, rate-dependent engine reference."""

    name = "relaxation"
    kernel_id = RELAXATION
    kernels = Kernels(stress, form, state_rates, margins)
    title = "visco-elastic stress relaxation (standard linear solid; stiff engine reference)"
    reference = "closed form for constant strain rate and for creep"
    parameters = RELAXATION_PARAMETERS
    defaults: ClassVar[dict[str, float]] = {"n": 0.0, "p_ref": 100.0}
    internal = (STRESS, Variable("equilibrium_stress", 6, "kPa", 1.0,
                                 "equilibrium stress σ_eq that σ relaxes to (compression positive)"))
    limits = ("p_eq_zero",)  # the mean equilibrium stress reaching 0 (only with n > 0)
    rate_independent = False

    def check_params(self, params: dict) -> None:
        if params["E_inf"] > params["E"]:
            raise InputError(f"model relaxation needs E_inf <= E, got E_inf = {params['E_inf']:g} kPa, "
                             f"E = {params['E']:g} kPa")

    def check_start(self, sigma0, e0) -> None:
        if self.params["n"] > 0.0 and float(np.sum(np.asarray(sigma0, float)[:3])) <= 0.0:
            raise InputError("model relaxation with n > 0 needs a compressive start (p > 0)")

    def initial_state(self, sigma0, e0, **options):
        """Start in equilibrium: σ_eq = σ (no overstress)."""
        if options:
            raise InputError(f"model relaxation takes no start options, got {', '.join(sorted(options))}")
        sig = np.array(sigma0, dtype=float)
        return np.concatenate([sig, sig])

    def overstress_closed_form(self, D, t) -> np.ndarray:
        """σ − σ_eq at times t under the constant strain rate D (Mandel, compression positive) from equilibrium;
        linear model (n = 0) only."""
        if self.params["n"] != 0.0:
            raise InputError("the closed form of model relaxation holds for n = 0 only")
        D = np.asarray(D, float)
        tau = self.params["tau"]
        dC = isotropic_stiffness(self.params["E"] - self.params["E_inf"], self.params["nu"])
        t = np.atleast_1d(np.asarray(t, float))
        return tau * np.outer(-np.expm1(-t / tau), dC @ D)


def isotropic_stiffness(E: float, nu: float) -> np.ndarray:
    """Mandel 6x6 isotropic stiffness C(E, ν)."""
    K, G = _bulk_shear(E, nu)
    H = np.zeros((6, 6))
    fill_isotropic(H, K, G)
    return H
