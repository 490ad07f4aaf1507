"""The engine's interface to the models: a model's compiled kernels by its ``kernel_id`` (contract: models/base.py).

    stress(mid, par, flags, e, q, out)                  out = σ(e, q); NaN for an unknown id
    form(mid, par, flags, e, q, D, W, H, lam, s0)        -> (piece, metric); piece −1 for an unknown id
    state_rates(mid, par, flags, e, q, D, W, sd, qd)     qd = dq/dt at D given sd = dσ/dt there
    margins(mid, par, flags, e, q, out)                 the model's margins (len(limits) entries)
    rates(mid, par, flags, e, q, D, W, sd, qd)           sd = dσ/dt from the rate form, then qd (any model)

The first four are routed by the generated chains of :mod:`gshlab.models._routes` (see
:mod:`gshlab.models.registry`, which checks here, at import, that they route every registered model); ``rates`` is
the same for every model: σ̇ = H:D + Λ|D|_m + s0 from ``form``, then ``state_rates``.
"""
from __future__ import annotations

import math


from ..jit import kernel, scratch6, scratch66
from ._routes import ROUTED, form, margins, state_rates, stress
from .base import k_stress_rate
from .registry import check_routed

check_routed(ROUTED)


@kernel(counted=False)
def rates(mid, par, flags, e, q, D, W, sd, qd):
    """(dσ/dt, dq/dt) at the strain rate D and spin W (engine convention): σ̇ from the rate form, then the state
    rates. NaN throughout for an unknown id."""
    H = scratch66()
    lam = scratch6()
    s0 = scratch6()
    piece, m = form(mid, par, flags, e, q, D, W, H, lam, s0)
    if piece < 0:
        for i in range(6):
            sd[i] = math.nan
    else:
        k_stress_rate(H, lam, s0, m, D, sd)
    state_rates(mid, par, flags, e, q, D, W, sd, qd)


__all__ = ["form", "margins", "rates", "state_rates", "stress"]
