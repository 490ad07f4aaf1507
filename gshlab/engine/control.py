"""Mixed control: the strain rate D for which a segment's six constraints S·σ̇ + E·ε̇ = ẋ hold (spin W given).

The model's rate form on the piece containing D is σ̇ = H:D + Λ|D|_m + s0. Then S(HD + Λs + s0) + ED = ẋ with
s = |D|_m gives D = a − s·b, a = J⁻¹(ẋ − S s0), b = J⁻¹SΛ, J = SH + E, and s solves
(⟨b,b⟩ − 1)s² − 2⟨a,b⟩s + ⟨a,a⟩ = 0 (⟨X,Y⟩ = dev X:dev Y + m trX trY). This is exact at the |D| kink, so no Newton
iteration is needed for cone models (PHYSICS §G5 gives the same closed form for stress-controlled GSH). If |b|_m ≥ 1
the control asks for a stress rate beyond the model's flow surface: no admissible D exists (status NO_SOLUTION, a
physical limit). Piecewise-linear models (intergranular strain) are iterated until the solution lies on the piece it
was computed on. Finally the true residual is checked; a Newton correction with the tangent H + Λ⊗n and a
backtracking line search runs if it is not at round-off (never needed for the shipped models, kept as the general
mechanism), and the iterations and residual are recorded.

Rates are per unit time, stresses in kPa, compression positive, Mandel 6-vectors.
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from ..jit import kernel, scratch6, scratch66
from ..models import dispatch
from ..tensor import k_ip_m, k_metric_grad
from .linalg import SINGULAR_PIVOT, lu_factor6, lu_solve6
from .status import STATUS_NO_CONVERGENCE, STATUS_NO_SOLUTION, STATUS_OK, STATUS_SINGULAR, STATUS_UNROUTED

#: one segment's control on one model, as the kernels see it: the model (its id in gshlab.models.dispatch, packed
#: parameters, effect flags, whether its rate form has several pieces) and the constraints S·σ̇ + E·ε̇ = ẋ (S, E:
#: 6×6, ẋ: 6, per unit time) with the spin (w23, w13, w12)
ControlProblem = namedtuple("ControlProblem", ["model_id", "params", "flags", "piecewise", "S", "E", "xdot", "spin"])

CONTROL_TOL = 1e-10  # relative residual accepted for the mixed-control equations
MAX_PIECE_ITER = 8
MAX_NEWTON = 25


@kernel(inline=True)
def _matvec(M, x, out):
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += M[i, j] * x[j]
        out[i] = s


@kernel(inline=True)
def _residual(S, E, xdot, sd, D, r, sdabs):
    """r = S σ̇ + E D − ẋ; returns the relative size |r| / (|ẋ| + |S|·|σ̇|ₐ + |E|·|D|).

    ``sdabs`` is the size of the terms that make up σ̇ (Σ_j |H_ij D_j| + |Λ_i| |D|_m + |s0_i|), so that a stress rate
    that vanishes by cancellation (all stresses held while a relaxation term acts) is judged against its parts."""
    num = 0.0
    den = 0.0
    for i in range(6):
        a = 0.0
        c = 0.0
        for j in range(6):
            a += S[i, j] * sd[j]
            c += E[i, j] * D[j]
            den += abs(S[i, j]) * sdabs[j] + abs(E[i, j] * D[j])
        r[i] = a + c - xdot[i]
        num += r[i] * r[i]
        den += abs(xdot[i])
    if den == 0.0:
        return 0.0
    return math.sqrt(num) / den


@kernel(inline=True)
def _closed_form(S, E, xdot, H, lam, s0, m, D, J, LU, piv, va, vb, vt):
    """D = a − s b with s = |D|_m ≥ 0 (see the module docstring). Returns a status."""
    for i in range(6):  # J = S H + E; the rows of S are sparse (a stress component, an invariant)
        for j in range(6):
            J[i, j] = E[i, j]
        for k in range(6):
            sik = S[i, k]
            if sik != 0.0:
                for j in range(6):
                    J[i, j] += sik * H[k, j]
    if lu_factor6(J, LU, piv) < SINGULAR_PIVOT:
        return STATUS_SINGULAR
    _matvec(S, s0, vt)
    for i in range(6):
        vt[i] = xdot[i] - vt[i]
    lu_solve6(LU, piv, vt, va)
    has_cone = False
    for i in range(6):
        if lam[i] != 0.0:
            has_cone = True
    if not has_cone:
        for i in range(6):
            D[i] = va[i]
        return STATUS_OK
    _matvec(S, lam, vt)
    lu_solve6(LU, piv, vt, vb)
    bb = k_ip_m(vb, vb, m)
    ab = k_ip_m(va, vb, m)
    aa = k_ip_m(va, va, m)
    c2 = bb - 1.0
    if aa <= 0.0:
        s = 0.0
    elif c2 < 0.0:
        # one non-negative root of c2 s² − 2 ab s + aa = 0 (roots of opposite sign); stable form
        disc = ab * ab - c2 * aa
        s = aa / (ab + math.sqrt(disc)) if ab >= 0.0 else (ab - math.sqrt(disc)) / c2
    else:
        return STATUS_NO_SOLUTION
    if not math.isfinite(s) or s < 0.0:
        return STATUS_NO_SOLUTION
    for i in range(6):
        D[i] = va[i] - s * vb[i]
    return STATUS_OK


@kernel
def control_pivot(cp, e, q, D):
    """Smallest relative pivot of the row-scaled control matrix J = S·H + E of ``cp`` at (e, q) and the strain
    rate D (H of the rate form's piece there; rows scaled by their largest entry: they mix kPa and strain; 0 for a
    singular J, gshlab.engine.linalg.lu_factor6)."""
    S, E = cp.S, cp.E
    H = scratch66()
    lam = scratch6()
    s0 = scratch6()
    for i in range(6):
        lam[i] = 0.0
        s0[i] = 0.0
        for j in range(6):
            H[i, j] = 0.0
    dispatch.form(cp.model_id, cp.params, cp.flags, e, q, D, cp.spin, H, lam, s0)
    J = scratch66()
    for i in range(6):
        big = 0.0  # the row's largest |entry| (NaN if one is)
        for j in range(6):
            acc = 0.0
            for k in range(6):
                acc += S[i, k] * H[k, j]
            J[i, j] = acc + E[i, j]
            v = abs(J[i, j])
            if v > big or v != v:
                big = v
        if big < 1e-300:
            big = 1e-300
        for j in range(6):
            J[i, j] = J[i, j] / big
    LU = scratch66()
    piv = np.zeros(6, dtype=np.int64)
    return lu_factor6(J, LU, piv)


@kernel(inline=True)
def control_solve(cp, e, q, D, work):
    """Solve the mixed control ``cp`` (a :data:`ControlProblem`) at (e, q) for D (in: warm start, out: solution).

    ``work`` is the workspace of :func:`gshlab.engine.rhs.new_work`; the stress rate is left in ``work.sigma_rate``
    and the model-state rates at D in ``work.q_rate``. The stress rate is taken from the rate form (σ̇ = H:D +
    Λ|D|_m + s0, exact by the model contract), so the model's coefficients are evaluated once per piece; the state
    rates come from the model's ``state_rates``. Returns (status, iterations, relative residual)."""
    S, E, xdot, W = cp.S, cp.E, cp.xdot, cp.spin
    mid, par, flags = cp.model_id, cp.params, cp.flags
    H, lam, s0, sd, sdabs, r, Dn = work.H, work.lam, work.s0, work.sigma_rate, work.sigma_rate_size, work.r, work.D_new
    piece, m = dispatch.form(mid, par, flags, e, q, D, W, H, lam, s0)
    if piece < 0:
        return STATUS_UNROUTED, 0, math.inf
    iters = 0
    status = STATUS_OK
    for it in range(MAX_PIECE_ITER):
        iters += 1
        status = _closed_form(S, E, xdot, H, lam, s0, m, Dn, work.J, work.LU, work.piv, work.a, work.b, work.t)
        if status != STATUS_OK:
            break
        for i in range(6):
            D[i] = Dn[i]
        if not cp.piecewise:
            break
        piece2, m = dispatch.form(mid, par, flags, e, q, D, W, H, lam, s0)
        if piece2 == piece:
            break
        piece = piece2
    if status != STATUS_OK:
        return status, iters, math.inf
    nD = math.sqrt(max(k_ip_m(D, D, m), 0.0))
    for i in range(6):
        acc = lam[i] * nD + s0[i]
        mag = abs(lam[i]) * nD + abs(s0[i])
        for j in range(6):
            t = H[i, j] * D[j]
            acc += t
            mag += abs(t)
        sd[i] = acc
        sdabs[i] = mag
    res = _residual(S, E, xdot, sd, D, r, sdabs)
    qd = work.q_rate
    if res <= CONTROL_TOL:
        dispatch.state_rates(mid, par, flags, e, q, D, W, sd, qd)
        return STATUS_OK, iters, res
    return _newton(cp, e, q, D, work, iters, res)


@kernel(counted=False)
def _newton(cp, e, q, D, work, iters, res):
    """The general correction of :func:`control_solve`: Newton on D with the tangent H + Λ⊗n, residuals from the
    model's own ``rates``, backtracking line search. Returns (status, iterations, relative residual)."""
    S, E, xdot, W = cp.S, cp.E, cp.xdot, cp.spin
    mid, par, flags = cp.model_id, cp.params, cp.flags
    H, lam, s0, sd, sdabs, r, Dn = work.H, work.lam, work.s0, work.sigma_rate, work.sigma_rate_size, work.r, work.D_new
    J, LU, piv, qd = work.J, work.LU, work.piv, work.q_rate
    n = scratch6()
    K = scratch66()
    delta = scratch6()
    sd_t = scratch6()
    qd_t = work.q_rate_trial
    r_t = scratch6()
    dispatch.rates(mid, par, flags, e, q, D, W, sd, qd)
    res = _residual(S, E, xdot, sd, D, r, sdabs)
    if res <= CONTROL_TOL:
        return STATUS_OK, iters, res
    for it in range(MAX_NEWTON):
        iters += 1
        piece, m = dispatch.form(mid, par, flags, e, q, D, W, H, lam, s0)
        k_metric_grad(D, m, n)
        for i in range(6):
            for j in range(6):
                K[i, j] = H[i, j] + lam[i] * n[j]
        for i in range(6):
            for j in range(6):
                acc = E[i, j]
                for k in range(6):
                    acc += S[i, k] * K[k, j]
                J[i, j] = acc
        if lu_factor6(J, LU, piv) < SINGULAR_PIVOT:
            return STATUS_SINGULAR, iters, res
        for i in range(6):
            work.t[i] = -r[i]
        lu_solve6(LU, piv, work.t, delta)
        alpha = 1.0
        improved = False
        for ls in range(12):
            for i in range(6):
                Dn[i] = D[i] + alpha * delta[i]
            dispatch.rates(mid, par, flags, e, q, Dn, W, sd_t, qd_t)
            res_t = _residual(S, E, xdot, sd_t, Dn, r_t, sdabs)
            if res_t < (1.0 - 1e-4 * alpha) * res:
                improved = True
                break
            alpha *= 0.5
        if not improved:
            break
        for i in range(6):
            D[i] = Dn[i]
            sd[i] = sd_t[i]
            r[i] = r_t[i]
        for i in range(qd.size):
            qd[i] = qd_t[i]
        res = res_t
        if res <= CONTROL_TOL:
            return STATUS_OK, iters, res
    if res <= 1e3 * CONTROL_TOL:
        return STATUS_OK, iters, res
    return STATUS_NO_CONVERGENCE, iters, res
