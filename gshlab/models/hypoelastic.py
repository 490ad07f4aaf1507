"""Power-law hypoelasticity, a smooth nonlinear reference model (and the worked example of docs/adding_a_model.md).

    dσ/dt = C(p):D + W·σ − σ·W,    C(p) = 3K (I⊗I)/3 + 2G P_dev,    K, G = K0, G0 · (p/p_ref)^n

in the engine convention (compression positive, kPa, p = tr σ/3, W the spin). The state is the stress itself; the
rate form has one piece and no cone term (Λ = 0). Along isotropic compression dp/dε_v = K0 (p/p_ref)^n has a closed
form (:meth:`PowerHypoelastic.isotropic_p`), against which every integrator's convergence order is measured.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..jit import kernel
from ..tensor import k_spin_term
from .base import STRESS, Kernels, Model, Param, offsets
from .base import stress_from_state as stress  # the state is the stress
from .elastic import _E_WHY, _PREF_WHY, fill_isotropic, moduli_columns

HYPOELASTIC = 1  # kernel id (unique among the registered models)

# the parameters in the order of the packed array par, and where each one is in it (par[HYPOELASTIC_PAR.K0])
HYPOELASTIC_PARAMETERS = (
    Param("K0", "kPa", 1e-3, 1e12, "bulk modulus at p = p_ref", low_open=False, high_open=False, why=_E_WHY),
    Param("G0", "kPa", 1e-3, 1e12, "shear modulus at p = p_ref", low_open=False, high_open=False, why=_E_WHY),
    Param("p_ref", "kPa", 1e-3, 1e6, "reference pressure", low_open=False, high_open=False, why=_PREF_WHY),
    Param("n", "-", 0.0, 1.0, "pressure exponent", low_open=False,
          why="at n = 1 the moduli grow as p and the stress exponentially"),
)
HYPOELASTIC_PAR = offsets(HYPOELASTIC_PARAMETERS)


@kernel(counted=False)
def _pressure_factor(par, p):
    """(p/p_ref)^n, p floored at 0 so that the kernels stay finite beyond the p_zero limit."""
    return (max(p, 0.0) / par[HYPOELASTIC_PAR.p_ref]) ** par[HYPOELASTIC_PAR.n]


@kernel(counted=False)
def form(mid, par, flags, e, q, D, W, H, lam, s0):
    """H = C(p), Λ = 0, s0 = W·σ − σ·W; one piece (0), Euclidean metric (1/3)."""
    f = _pressure_factor(par, (q[0] + q[1] + q[2]) / 3.0)
    fill_isotropic(H, par[HYPOELASTIC_PAR.K0] * f, par[HYPOELASTIC_PAR.G0] * f)
    for i in range(6):
        lam[i] = 0.0
    k_spin_term(q, W, s0)
    return 0, 1.0 / 3.0


@kernel(counted=False)
def state_rates(mid, par, flags, e, q, D, W, sd, qd):
    """The state is the stress: dq/dt = dσ/dt."""
    for i in range(6):
        qd[i] = sd[i]


@kernel(counted=False)
def margins(mid, par, flags, e, q, out):
    """p_zero = p/p_ref: the power law needs p > 0."""
    out[0] = (q[0] + q[1] + q[2]) / 3.0 / par[HYPOELASTIC_PAR.p_ref]


class PowerHypoelastic(Model):
    name = "hypoelastic"
    kernel_id = HYPOELASTIC
    kernels = Kernels(stress, form, state_rates, margins)
    title = "power-law hypoelasticity K, G ∝ (p/p_ref)^n (smooth nonlinear reference)"
    reference = "closed form along isotropic compression"
    parameters = HYPOELASTIC_PARAMETERS
    internal = (STRESS,)
    limits = ("p_zero",)

    def initial_state(self, sigma0, e0, **options) -> np.ndarray:
        """The stress is the state: q0 = σ0 (kPa, compression positive)."""
        if options:
            raise InputError(f"model hypoelastic takes no start options, got {', '.join(sorted(options))}")
        return np.array(sigma0, dtype=float)

    def moduli(self, sig_v, sig_h, e):
        f = _pressure_factor(self.param_array, (sig_v + 2.0 * sig_h) / 3.0)
        return moduli_columns(self.params["K0"] * f, self.params["G0"] * f)

    def isotropic_p(self, p0: float, eps_v) -> np.ndarray:
        """Closed-form p after isotropic compression by eps_v from p0: dp/dε_v = K0 (p/p_ref)^n."""
        K0, pr, n = self.params["K0"], self.params["p_ref"], self.params["n"]
        eps_v = np.asarray(eps_v, dtype=float)
        if n == 0.0:
            return p0 + K0 * eps_v
        return pr * ((p0 / pr) ** (1.0 - n) + (1.0 - n) * K0 / pr * eps_v) ** (1.0 / (1.0 - n))
