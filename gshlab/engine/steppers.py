"""One Runge-Kutta step from a tableau: explicit (:func:`erk_step`) or singly diagonally implicit (:func:`dirk_step`),
and its continuous extension (:func:`prepare_dense`, :func:`dense_at`).

A step is a proposal: :func:`step` returns (y1, y_error, status) and leaves y untouched; only the step-size
controller (:mod:`gshlab.engine.controller`) decides whether it is accepted.

**Continuous extension** of an accepted step y0 → y1 of size h, at y(t0 + θh), 0 ≤ θ ≤ 1, with Δ = y1 − y0:

* first-same-as-last tableaus (the last stage is f1 = f(y1)): the cubic Hermite interpolant of (y0, h f0, y1, h f1),
  y0 + θΔ + θ(θ−1)[(1−2θ)Δ + (θ−1)h f0 + θ h f1], plus θ²(1−θ)² h Σ d_i K_i where the tableau declares
  dense-output coefficients d (Dormand–Prince: order 4). Without d it is third order: its local error is O(h⁴)
  (the Hermite remainder h⁴ y⁗/384 at most), which does not propagate, so at the output points the error stays
  that of the method's own solution, O(h^p), for every p ≤ 4 (Euler, RK4, SDIRK4);
* the others (both second order: fehlberg23, richardson) have no f1 without another evaluation: their extension is
  the quadratic through (y0, h f0, y1), y0 + θ h f0 + θ²(Δ − h f0) — exactly the second-order continuous weights
  written in their own stages (b(θ) = (θ − θ²/2, θ²/2, 0) for Fehlberg 2(3), (θ − θ², θ²) for the midpoint rule),
  of local error O(h³), again the order of the method's own local error.

**Implicit stages** Z_i = y + h Σ_{j<i} a_ij K_j + hγ f(Z_i) are solved by a simplified Newton iteration on the
full state with the iteration matrix M = I − hγJ, J = ∂f/∂y by forward differences of the right-hand side
(:func:`jacobian_fd`), reused over steps while Newton contracts fast; its bookkeeping is the float array
``StepWork.implicit`` (indices IMP_*).
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from ..jit import kernel
from .linalg import SINGULAR_PIVOT, lu_factor6, lu_solve6, quotient
from .rhs import error_norm, rhs
from .status import STATUS_NO_CONVERGENCE, STATUS_NONFINITE, STATUS_OK, STATUS_SINGULAR

#: a method as the kernels see it: the Butcher matrix A (s × s), the weights b of the propagated solution and b̂ of
#: the embedded one, whether A has a diagonal (SDIRK), whether the last stage is f(y1) (first same as last), the
#: dense-output coefficients d of the continuous extension (zeros: none; see the module docstring), the ``kind`` of
#: stepper (KIND_* below) and, for a collocation method, its constants (``collocation``, CO_* below; else one zero)
Tableau = namedtuple("Tableau", ["A", "b", "b_hat", "implicit", "fsal", "dense", "kind", "collocation"])
KIND_EXPLICIT, KIND_SDIRK, KIND_RADAU = 0, 1, 2

#: one segment's step scratch: the stage derivatives K (s × ny), the proposal y1 and its error estimate, the stage
#: argument, for implicit tableaus the Jacobian, the iteration matrix M with its LU factors and pivots, Newton's
#: scratch rows (8 × ny) and the bookkeeping array ``implicit`` (IMP_* below), and the coefficient rows of the last
#: accepted step's continuous extension (``dense``: DENSE_ROWS × ny)
#: (collocation methods: the complex iteration matrix, its LU factors and pivots and two complex rows ``cvec``)
StepWork = namedtuple("StepWork", ["K", "y1", "err", "stage", "jac", "M", "M_lu", "M_piv", "scratch", "implicit",
                                   "dense", "Mc", "Mc_lu", "Mc_piv", "cvec"])
DENSE_ROWS = 5  # y0, Δ = y1 − y0, h f0, h f1 (or Δ − h f0 for the quadratic), h Σ d_i K_i

IMP_HG = 0  # the hγ that the factorisation of M belongs to (0: none)
IMP_FRESH = 1  # 1 when J was computed at the current step's start state
IMP_HAVE_J = 2  # 1 once a Jacobian exists in this segment
IMP_JACS = 3  # Jacobians computed
IMP_LUS = 4  # factorisations of M
IMP_NEWTON = 5  # Newton iterations
IMP_NFAIL = 6  # Newton failures (divergence or too many iterations)
IMP_ETA = 7  # convergence-rate memory η of the simplified Newton iteration (Hairer & Wanner IV.8)
IMP_THETA = 8  # largest contraction rate of the last step
IMP_NTOL = 9  # Newton tolerance (relative, blockwise like the error norm)
IMP_HOLD = 10  # collocation: the step size the stored collocation polynomial belongs to (0: none yet)
IMP_S0 = 11  # collocation: where the next step starts on it (s = 0 its end, s = −1 its start: an event search)
IMP_TARGET = 12  # the local error target of the step being proposed (0: none, fixed steps)
IMP_SIZE = 13
SCRATCH_ROWS = 10

NEWTON_MAX = 10  # iterations per stage before the step is retried with a fresh Jacobian or a smaller step
THETA_REFRESH = 0.1  # contraction rate above which the Jacobian is recomputed for the next step
UNCONTROLLED_FLOOR = 1e-12  # Newton/Jacobian scale floor of a block outside the error control (floor inf)
ROUNDOFF = 1e-13  # a Newton iteration that stops contracting at increments this small (relative) has converged
FD_STEP = 1.4901161193847656e-08  # √(machine epsilon): relative size of a forward-difference step
FIXED_NEWTON_TOL = 1e-12  # fixed steps have no error target: Newton to this (relative) size
#: Newton tolerance as a fraction of the local error target: the estimate carries the stage residuals amplified
#: (see controller.IMPLICIT_TOL_FLOOR), and the residuals accumulate in the solution, so they are kept well below it
NEWTON_FRACTION = 0.005


@kernel
def new_step_work(s, ny, implicit, kind):
    """The :data:`StepWork` of an s-stage tableau on a state of size ny (the implicit part is 1 × 1 if unused), with
    no Jacobian yet and Newton's convergence-rate memory η at 1. A collocation method (``kind`` KIND_RADAU) factors
    its iteration matrices over the state past the strain only (the right-hand side never reads the strain, so the
    strain rows follow by substitution), and has the complex part."""
    nimp = ny if implicit else 1
    nm = ny - 6 if kind == KIND_RADAU else nimp
    nc = nm if kind == KIND_RADAU else 1
    imp = np.zeros(IMP_SIZE)
    imp[IMP_ETA] = 1.0
    return StepWork(np.zeros((s, ny)), np.empty(ny), np.empty(ny), np.empty(ny), np.zeros((nimp, nimp)),
                    np.zeros((nm, nm)), np.zeros((nm, nm)), np.zeros(nm, dtype=np.int64),
                    np.zeros((SCRATCH_ROWS, ny)), imp, np.zeros((DENSE_ROWS, ny)),
                    np.zeros((nc, nc), dtype=np.complex128), np.zeros((nc, nc), dtype=np.complex128),
                    np.zeros(nc, dtype=np.int64), np.zeros((2, ny), dtype=np.complex128))


@kernel
def _combine(y, h, b, bh, K, ynew, err):
    """ynew = y + h Σ b_i K_i and the embedded difference err = h Σ (b_i − b̂_i) K_i; a non-finite value is a status."""
    for k in range(y.size):
        acc = 0.0
        ea = 0.0
        for i in range(b.size):
            acc += b[i] * K[i, k]
            ea += (b[i] - bh[i]) * K[i, k]
        ynew[k] = y[k] + h * acc
        err[k] = h * ea
        if not math.isfinite(ynew[k]):
            return STATUS_NONFINITE
    return STATUS_OK


@kernel
def erk_step(cp, tab, y, h, D, sw, work):
    """One explicit RK step from y (K[0] = f(y) given). Writes sw.y1 and sw.err; y and K[0] are untouched."""
    A, K, ytmp = tab.A, sw.K, sw.stage
    ny = y.size
    for i in range(1, tab.b.size):
        for k in range(ny):
            acc = 0.0
            for j in range(i):
                acc += A[i, j] * K[j, k]
            ytmp[k] = y[k] + h * acc
        st = rhs(cp, ytmp, D, K[i], work)
        if st != STATUS_OK:
            return st
    return _combine(y, h, tab.b, tab.b_hat, K, sw.y1, sw.err)


@kernel
def jacobian_fd(cp, y, D, work, norm, Jm, yp, fp, f0, Dc):
    """Jm = ∂f/∂y at y by forward differences (backward where the forward point fails), about f0 = f(y) evaluated
    here (not a stage derivative, whose Newton residual would pollute the differences). Columns of the total strain
    are exactly zero (rhs never reads it) and are not evaluated. Returns a status."""
    blk, floor = norm.blocks, norm.floor
    ny = y.size
    for i in range(ny):
        for j in range(6):
            Jm[i, j] = 0.0
    for i in range(6):
        Dc[i] = D[i]
    st = rhs(cp, y, Dc, f0, work)
    if st != STATUS_OK:
        return st
    for k in range(ny):
        yp[k] = y[k]
    for j in range(6, ny):
        bi = 0
        for b_ in range(blk.size - 1):
            if blk[b_] <= j < blk[b_ + 1]:
                bi = b_
        scale = floor[bi]
        if not math.isfinite(scale):  # a block outside the error control: its own size sets the difference
            scale = UNCONTROLLED_FLOOR
            for k in range(blk[bi], blk[bi + 1]):
                scale = max(scale, abs(y[k]))
        delta = FD_STEP * max(abs(y[j]), scale)
        st = STATUS_OK
        for attempt in range(2):
            yp[j] = y[j] + delta
            for i in range(6):
                Dc[i] = D[i]
            st = rhs(cp, yp, Dc, fp, work)
            if st == STATUS_OK:
                break
            delta = -delta
        yp[j] = y[j]
        if st != STATUS_OK:
            return st
        inv = 1.0 / delta
        for i in range(ny):
            Jm[i, j] = (fp[i] - f0[i]) * inv
    return STATUS_OK


@kernel
def _jacobian_for_attempt(cp, y, D, work, norm, sw, attempt, yp, fp, f0, Dc):
    """An implicit step's Jacobian (sw.jac): evaluated at y where the segment has none yet, and again on the second
    attempt where the one in use is not fresh (taken at an earlier step's start); returns a status."""
    imp = sw.implicit
    if imp[IMP_HAVE_J] == 0.0 or (attempt == 1 and imp[IMP_FRESH] == 0.0):
        st = jacobian_fd(cp, y, D, work, norm, sw.jac, yp, fp, f0, Dc)
        if st != STATUS_OK:
            return st
        imp[IMP_JACS] += 1.0
        imp[IMP_HAVE_J] = 1.0
        imp[IMP_FRESH] = 1.0
        imp[IMP_HG] = 0.0
    return STATUS_OK


@kernel
def _factor_iteration_matrix(Jm, hg, LUm, pivm, Mm, imp):
    ny = Jm.shape[0]
    for i in range(ny):
        for j in range(ny):
            Mm[i, j] = -hg * Jm[i, j]
        Mm[i, i] += 1.0
    imp[IMP_LUS] += 1.0
    if lu_factor6(Mm, LUm, pivm) < SINGULAR_PIVOT:
        imp[IMP_HG] = 0.0
        return False
    imp[IMP_HG] = hg
    return True


@kernel
def dirk_step(cp, tab, y, fy, h, D, sw, work, norm):
    """One SDIRK step from y (fy = f(y)). Writes sw.y1 and the (filtered) error estimate sw.err; y is untouched.

    The error estimate h Σ (b − b̂)_i K_i is filtered through M⁻¹ (Shampine; as in Hairer & Wanner's codes), which
    keeps it meaningful for stiff components. Returns a status (STATUS_NO_CONVERGENCE when Newton fails even with a
    fresh Jacobian)."""
    A, K, ytmp, imp = tab.A, sw.K, sw.stage, sw.implicit
    Jm, LUm, pivm = sw.jac, sw.M_lu, sw.M_piv
    blk, nfloor = norm.blocks, norm.newton_floor
    s = tab.b.size
    ny = y.size
    gamma = A[0, 0]
    hg = h * gamma
    iw = sw.scratch
    Z = iw[0]
    dZ = iw[1]
    G = iw[2]
    fz = iw[3]
    Dc = iw[6, 0:6]
    ntol = imp[IMP_NTOL]
    for attempt in range(2):
        st = _jacobian_for_attempt(cp, y, D, work, norm, sw, attempt, iw[4], iw[5], iw[7], Dc)
        if st != STATUS_OK:
            return st
        if imp[IMP_HG] != hg:
            if not _factor_iteration_matrix(Jm, hg, LUm, pivm, sw.M, imp):
                return STATUS_SINGULAR
        converged = True
        theta_max = 0.0
        for i in range(s):
            # explicit part and predictor Z⁰ = explicit part + hγ K_{i−1}
            for k in range(ny):
                acc = 0.0
                for j in range(i):
                    acc += A[i, j] * K[j, k]
                ytmp[k] = y[k] + h * acc
                Z[k] = ytmp[k] + hg * (K[i - 1, k] if i > 0 else fy[k])
            eta = max(imp[IMP_ETA], 2.2e-16) ** 0.8
            nrm_prev = 0.0
            ok = False
            for it in range(NEWTON_MAX):
                st = rhs(cp, Z, D, fz, work)
                if st != STATUS_OK:
                    return st
                imp[IMP_NEWTON] += 1.0
                for k in range(ny):
                    G[k] = -(Z[k] - ytmp[k] - hg * fz[k])
                lu_solve6(LUm, pivm, G, dZ)
                for k in range(ny):
                    Z[k] += dZ[k]
                nrm = error_norm(dZ, y, Z, blk, nfloor)
                verdict, eta, theta_max = _newton_verdict(it, nrm, nrm_prev, eta, theta_max, ntol, -1)
                if verdict != 0:
                    ok = verdict > 0
                    break
                nrm_prev = nrm
            if not ok:
                converged = False
                break
            imp[IMP_ETA] = eta
            inv = 1.0 / hg
            for k in range(ny):
                K[i, k] = (Z[k] - ytmp[k]) * inv
        if converged:
            imp[IMP_THETA] = theta_max
            break
        imp[IMP_NFAIL] += 1.0
        imp[IMP_ETA] = 1.0
        if imp[IMP_FRESH] == 1.0:
            return STATUS_NO_CONVERGENCE
    st = _combine(y, h, tab.b, tab.b_hat, K, sw.y1, G)
    if st != STATUS_OK:
        return st
    lu_solve6(LUm, pivm, G, sw.err)
    return STATUS_OK


# ---------------------------------------------------------------------------------------------- collocation (Radau IIA)
#: the constants of a three-stage collocation method in Tableau.collocation (computed from its Butcher matrix by
#: gshlab.engine.integrators.radau5): T (3 × 3, row-major) and T⁻¹ with T⁻¹A⁻¹T = [[γ, 0, 0], [0, α, −β], [0, β, α]],
#: γ, α, β, the weights dd of the error estimate (err = (γ/h − J)⁻¹ (f0 + Σ dd_i Z_i / h)), the nodes c, the
#: coefficients of Ω(θ) = ∫₀^θ (t − c1)(t − c2)(t − 1) dt (θ¹ … θ⁴) and Ω′(0) = −c1 c2
CO_T, CO_TI, CO_GAMMA, CO_ALPHA, CO_BETA, CO_DD, CO_C, CO_OMEGA, CO_OMEGA0 = 0, 9, 18, 19, 20, 21, 24, 27, 31
CO_SIZE = 32


@kernel(inline=True)
def _newton_verdict(it, nrm, nrm_prev, eta, theta_max, ntol, left):
    """A simplified-Newton iteration judged by the norm ``nrm`` of its increment (the previous one's ``nrm_prev``):
    (verdict, η, θ_max), verdict 1 converged (η·nrm ≤ ntol, or below round-off), −1 failed (not finite; no
    contraction left, θ ≥ 0.99, beyond round-off; or, with ``left`` ≥ 0 iterations left, η·nrm·θ^left > ntol: they
    cannot reach ntol at this rate), 0 go on. From the second iteration θ = nrm/nrm_prev, η = θ/(1 − θ) and θ_max
    the largest θ."""
    if not math.isfinite(nrm):
        return -1, eta, theta_max
    if it > 0:
        theta = nrm / nrm_prev if nrm_prev > 0.0 else 0.0
        if theta >= 0.99:  # no contraction left: converged if that is round-off, diverging otherwise
            return (1 if nrm <= ROUNDOFF else -1), eta, theta_max
        if theta > theta_max:
            theta_max = theta
        eta = theta / (1.0 - theta)
        if left >= 0 and eta * nrm * theta ** left > ntol:
            return -1, eta, theta_max
    if eta * nrm <= ntol or nrm <= 1e-3 * ROUNDOFF:
        return 1, eta, theta_max
    return 0, eta, theta_max


@kernel
def _factor_collocation(Jm, h, co, sw, imp):
    """The real iteration matrix I − (h/γ)J and the complex one I − h/(α + iβ) J factored over the state past the
    strain (of size h); False when one is singular."""
    n = sw.M.shape[0]
    hg = h / co[CO_GAMMA]
    w = quotient(h, complex(co[CO_ALPHA], co[CO_BETA]))
    M, Mc = sw.M, sw.Mc
    for i in range(n):
        for j in range(n):
            M[i, j] = -hg * Jm[6 + i, 6 + j]
            Mc[i, j] = -w * Jm[6 + i, 6 + j]
        M[i, i] += 1.0
        Mc[i, i] += 1.0
    imp[IMP_LUS] += 2.0
    imp[IMP_HG] = 0.0
    if lu_factor6(M, sw.M_lu, sw.M_piv) < SINGULAR_PIVOT or lu_factor6(Mc, sw.Mc_lu, sw.Mc_piv) < SINGULAR_PIVOT:
        return False
    imp[IMP_HG] = hg
    return True


@kernel
def _solve_reduced(LU, piv, Jm, scale, b, x):
    """x = (I − scale·J)⁻¹ b for a J whose strain columns are zero: the state past the strain with the factors LU of
    I − scale·J there, then the strain rows x_s = b_s + scale·J_sn x_n (real or complex)."""
    lu_solve6(LU, piv, b[6:], x[6:])
    ny = b.size
    for i in range(6):
        x[i] = b[i]
        for j in range(6, ny):
            x[i] += scale * Jm[i, j] * x[j]


@kernel
def _collocation_poly(Q, c1m1, c2m1, s, k):
    """Component k of the stored collocation polynomial at s (s = 0 the end of its step, −1 its start), without its
    constant term."""
    return s * (Q[1, k] + (s - c2m1) * (Q[2, k] + (s - c1m1) * Q[3, k]))


@kernel
def _collocation_predictor(co, sw, h, Z):
    """Newton's starting stage increments Z_i: the last accepted step's collocation polynomial extrapolated to the
    new stages (Hairer & Wanner's RADAU5), zero where there is none yet."""
    imp = sw.implicit
    hold = imp[IMP_HOLD]
    ny = Z.shape[1]
    if hold <= 0.0:
        for i in range(3):
            for k in range(ny):
                Z[i, k] = 0.0
        return
    s0 = imp[IMP_S0]
    c1m1 = co[CO_C] - 1.0
    c2m1 = co[CO_C + 1] - 1.0
    Q = sw.dense
    for i in range(3):
        s = s0 + co[CO_C + i] * h / hold
        for k in range(ny):
            Z[i, k] = _collocation_poly(Q, c1m1, c2m1, s, k) - _collocation_poly(Q, c1m1, c2m1, s0, k)


@kernel
def radau_step(cp, tab, y, fy, h, D, sw, work, norm):
    """One step of a three-stage collocation method (Radau IIA) from y (fy = f(y)). Writes sw.y1, the stage
    increments Z_i = Y_i − y (sw.K rows 1–3) and the filtered error estimate sw.err; y is untouched.

    The stage equations Z = h (A ⊗ I) F(y + Z) are solved by simplified Newton in the variables W = (T⁻¹ ⊗ I) Z,
    which decouples them into one real system with γ/h − J and one complex one with (α + iβ)/h − J (Hairer & Wanner
    IV.8; J by forward differences, reused over steps while Newton contracts fast, the matrices refactored when h
    changes), from the last step's collocation polynomial extrapolated, to a fraction of the step's local error
    target. The estimate is RADAU5's: (γ/h − J)⁻¹ (f(y) + Σ dd_i Z_i / h), an embedded order-3 solution filtered
    through the real matrix; where it exceeds the target it is taken again with f(y + err) in place of f(y) (which
    removes what a stiff component's f(y) carries of the start state's own error). Returns a status."""
    co = tab.collocation
    K, imp, Jm = sw.K, sw.implicit, sw.jac
    blk, nfloor = norm.blocks, norm.newton_floor
    ny = y.size
    iw = sw.scratch
    W = iw[0:3]
    F = iw[3:6]
    stage = iw[6]
    Dc = iw[7, 0:6]
    tmp = iw[8]
    dw = iw[9]
    Z = K[1:4]
    cb = sw.cvec[0]
    cx = sw.cvec[1]
    T = co[CO_T:CO_T + 9]
    TI = co[CO_TI:CO_TI + 9]
    gam = co[CO_GAMMA] / h
    alp = co[CO_ALPHA] / h
    bet = co[CO_BETA] / h
    w = quotient(h, complex(co[CO_ALPHA], co[CO_BETA]))
    hg = h / co[CO_GAMMA]
    target = imp[IMP_TARGET]
    adaptive = target > 0.0
    # Newton to a fraction of the target, and to target^1.5 where that is smaller (RADAU5's fnewt): the estimate
    # belongs to the embedded order-3 solution, the propagated one is far more accurate than it
    ntol = min(imp[IMP_NTOL], target ** 1.5) if adaptive else imp[IMP_NTOL]
    for attempt in range(2):
        st = _jacobian_for_attempt(cp, y, D, work, norm, sw, attempt, F[0], F[1], F[2], Dc)
        if st != STATUS_OK:
            return st
        if imp[IMP_HG] != hg:
            if not _factor_collocation(Jm, h, co, sw, imp):
                return STATUS_SINGULAR
        _collocation_predictor(co, sw, h, Z)
        for k in range(ny):
            for i in range(3):
                W[i, k] = TI[3 * i] * Z[0, k] + TI[3 * i + 1] * Z[1, k] + TI[3 * i + 2] * Z[2, k]
        eta = max(imp[IMP_ETA], 2.2e-16) ** 0.8
        nrm_prev = 0.0
        theta_max = 0.0
        ok = False
        for it in range(NEWTON_MAX):
            for i in range(3):
                for k in range(ny):
                    stage[k] = y[k] + Z[i, k]
                st = rhs(cp, stage, D, F[i], work)
                if st != STATUS_OK:
                    return st
            imp[IMP_NEWTON] += 1.0
            # the residual of the transformed stage equations, T⁻¹F − (Λ/h) W
            for k in range(ny):
                f1 = TI[0] * F[0, k] + TI[1] * F[1, k] + TI[2] * F[2, k]
                f2 = TI[3] * F[0, k] + TI[4] * F[1, k] + TI[5] * F[2, k]
                f3 = TI[6] * F[0, k] + TI[7] * F[1, k] + TI[8] * F[2, k]
                tmp[k] = f1 - gam * W[0, k]
                cb[k] = complex(f2 - alp * W[1, k] + bet * W[2, k], f3 - bet * W[1, k] - alp * W[2, k])
            _solve_reduced(sw.M_lu, sw.M_piv, Jm, hg, tmp, dw)
            _solve_reduced(sw.Mc_lu, sw.Mc_piv, Jm, w, cb, cx)
            # W += ΔW, Z = T W; F holds ΔZ = T ΔW for the convergence test
            for k in range(ny):
                d1 = hg * dw[k]
                d23 = w * cx[k]
                d2 = d23.real
                d3 = d23.imag
                W[0, k] += d1
                W[1, k] += d2
                W[2, k] += d3
                for i in range(3):
                    F[i, k] = T[3 * i] * d1 + T[3 * i + 1] * d2 + T[3 * i + 2] * d3
                    Z[i, k] = T[3 * i] * W[0, k] + T[3 * i + 1] * W[1, k] + T[3 * i + 2] * W[2, k]
            nrm = 0.0
            for i in range(3):
                nrm = max(nrm, error_norm(F[i], y, y, blk, nfloor))
            # adaptive steps give up early where the iterations left cannot reach the tolerance (a smaller step will
            # do; a fixed step has no other)
            verdict, eta, theta_max = _newton_verdict(it, nrm, nrm_prev, eta, theta_max, ntol,
                                                      NEWTON_MAX - 1 - it if adaptive else -1)
            if verdict != 0:
                ok = verdict > 0
                break
            nrm_prev = nrm
        if ok:
            imp[IMP_ETA] = eta
            imp[IMP_THETA] = theta_max
            break
        imp[IMP_NFAIL] += 1.0
        imp[IMP_ETA] = 1.0
        if imp[IMP_FRESH] == 1.0:
            return STATUS_NO_CONVERGENCE
    y1 = sw.y1
    for k in range(ny):
        y1[k] = y[k] + Z[2, k]
        if not math.isfinite(y1[k]):
            return STATUS_NONFINITE
    # the error estimate, filtered through γ/h − J
    d1 = co[CO_DD] / h
    d2 = co[CO_DD + 1] / h
    d3 = co[CO_DD + 2] / h
    for k in range(ny):
        dw[k] = d1 * Z[0, k] + d2 * Z[1, k] + d3 * Z[2, k]
        tmp[k] = fy[k] + dw[k]
    err = sw.err
    _solve_reduced(sw.M_lu, sw.M_piv, Jm, hg, tmp, err)
    for k in range(ny):
        err[k] *= hg
    if adaptive and error_norm(err, y, y1, blk, norm.floor) > target:
        for k in range(ny):
            stage[k] = y[k] + err[k]
        for i in range(6):
            Dc[i] = D[i]
        if rhs(cp, stage, Dc, tmp, work) == STATUS_OK:
            for k in range(ny):
                tmp[k] += dw[k]
            _solve_reduced(sw.M_lu, sw.M_piv, Jm, hg, tmp, err)
            for k in range(ny):
                err[k] *= hg
    return STATUS_OK


@kernel
def step(cp, tab, y, fy, h, D, sw, work, norm):
    """Propose one step of size h from y (fy = f(y)): returns (y1, y_error, status), y untouched."""
    if tab.kind == KIND_RADAU:
        st = radau_step(cp, tab, y, fy, h, D, sw, work, norm)
    elif tab.implicit:
        st = dirk_step(cp, tab, y, fy, h, D, sw, work, norm)
    else:
        K = sw.K
        for k in range(y.size):
            K[0, k] = fy[k]
        st = erk_step(cp, tab, y, h, D, sw, work)
    return sw.y1, sw.err, st


#: an explicit step whose h·ρ (ρ: the Lipschitz estimate of :func:`stiffness_ratio`) exceeds this is held by
#: stability rather than accuracy (Dormand–Prince 5(4) is stable on the negative real axis up to ≈ 3.3) ...
STIFF_H_RHO = 3.25
#: ... and STIFF_RESET others between two such steps end a run of them (Hairer, Nørsett & Wanner's DOPRI5 test;
#: how long a run makes the path stiff is the controller's ``stiff_check``: gshlab.engine.integrators.auto)
STIFF_RESET = 6


@kernel
def stiffness_ratio(tab, sw, y, y1, norm):
    """h·ρ of the accepted explicit step y → y1 of a tableau whose last two stages are at c = 1 (Dormand–Prince),
    ρ = |f(Y_s) − f(Y_{s−1})| / |Y_s − Y_{s−1}| the Lipschitz constant along the two stage arguments (Hairer,
    Nørsett & Wanner I, §IV.2/DOPRI5), in the block-relative weights of the error norm (blocks outside the error
    control left out). Y_s − Y_{s−1} = h Σ_j (a_sj − a_{s−1,j}) K_j, so h cancels."""
    K, A = sw.K, tab.A
    s = tab.b.size
    blk, floor = norm.blocks, norm.floor
    num = 0.0
    den = 0.0
    for bi in range(blk.size - 1):
        if not math.isfinite(floor[bi]):
            continue
        sy0 = 0.0
        sy1 = 0.0
        nb = 0.0
        db = 0.0
        for k in range(blk[bi], blk[bi + 1]):
            sy0 += y[k] * y[k]
            sy1 += y1[k] * y1[k]
            dk = K[s - 1, k] - K[s - 2, k]
            dy = 0.0
            for j in range(s):
                dy += (A[s - 1, j] - A[s - 2, j]) * K[j, k]
            nb += dk * dk
            db += dy * dy
        w = 1.0 / (math.sqrt(max(sy0, sy1)) + floor[bi])
        num += nb * w * w
        den += db * w * w
    return math.sqrt(num / den) if den > 0.0 else 0.0


@kernel
def after_accept(tab, sw, kink):
    """Bookkeeping of an accepted step: the next step starts at a new state (its Jacobian is no longer fresh), and a
    slowly contracting Newton iteration asks for a new Jacobian at the next step's start. A step that ended at a
    kink (``kink``: an isotropic crossing) leaves the next one no collocation polynomial to start from (its slope
    and its extrapolation belong to the other side)."""
    imp = sw.implicit
    imp[IMP_FRESH] = 0.0
    imp[IMP_S0] = 0.0  # the stored collocation polynomial now ends where the next step starts
    if kink:
        imp[IMP_HOLD] = 0.0
    if tab.implicit and imp[IMP_THETA] > THETA_REFRESH:
        imp[IMP_HAVE_J] = 0.0


@kernel
def prepare_dense(tab, y0, y1, f0, h, sw):
    """Store the continuous extension of the accepted step y0 → y1 (size h, f0 = f(y0), stages in sw.K) in sw.dense,
    before anything reuses the stages (the event search does)."""
    Q = sw.dense
    K = sw.K
    if tab.kind == KIND_RADAU:
        _prepare_collocation_dense(tab.collocation, y0, y1, f0, h, sw)
        return
    s = tab.b.size
    d = tab.dense
    for k in range(y0.size):
        delta = y1[k] - y0[k]
        Q[0, k] = y0[k]
        Q[1, k] = delta
        Q[2, k] = h * f0[k]
        if tab.fsal:
            Q[3, k] = h * K[s - 1, k]
            acc = 0.0
            for i in range(s):
                acc += d[i] * K[i, k]
            Q[4, k] = h * acc
        else:
            Q[3, k] = delta - h * f0[k]
            Q[4, k] = 0.0


@kernel
def _prepare_collocation_dense(co, y0, y1, f0, h, sw):
    """The continuous extension of an accepted collocation step: rows 0–3 the collocation polynomial through y0 and
    the stage values Y_i = y0 + Z_i in Newton's form on s = θ − 1 (Hairer & Wanner's RADAU5: y1 and the divided
    differences), row 4 the coefficient a of a quartic correction a·Ω(θ), Ω(θ) = ∫₀^θ (t − c1)(t − c2)(t − 1) dt,
    which vanishes at θ = 0 and θ = 1 (the nodes are a Radau quadrature: ∫₀¹ of that cubic is zero) and gives the
    extension the slope h y′(t0) at θ = 0. The collocation polynomial alone is of order 3 (local error O(h⁴)); with
    that slope the derivative interpolates h y′ at four points, of order 4 (O(h⁵) locally), as high as the stages'
    order allows without another evaluation.

    The slope is the previous step's collocation polynomial at its end (its stage derivative there, scaled to this
    step's h): smooth in a stiff component, where f(y0) carries the state's own small error times the stiffness.
    The first step of a segment, and one after a step that ended at a kink (:func:`after_accept`), have no such
    polynomial: there the slope is h f(y0), its difference from the polynomial's own slope filtered through
    (I − (h/γ)J)⁻¹ like the error estimate (which damps the stiff components; with the factors of the accepted
    step, the last step proposed)."""
    Q = sw.dense
    Z = sw.K[1:4]
    imp = sw.implicit
    c1 = co[CO_C]
    c2 = co[CO_C + 1]
    c1m1 = c1 - 1.0
    c2m1 = c2 - 1.0
    ny = y0.size
    v = sw.scratch[8]
    a = sw.scratch[9]
    previous = imp[IMP_HOLD] > 0.0 and imp[IMP_S0] == 0.0
    ratio = h / imp[IMP_HOLD] if previous else 0.0
    for k in range(ny):
        if previous:  # the slope of the stored polynomial at its end (s = 0), before it is replaced
            v[k] = ratio * (Q[1, k] - c2m1 * Q[2, k] + c2m1 * c1m1 * Q[3, k])
        else:
            v[k] = h * f0[k]
        z1 = Z[0, k]
        z2 = Z[1, k]
        ak = (z1 - z2) / (c1 - c2)
        acont3 = (ak - z1 / c1) / c2
        Q[0, k] = y1[k]
        Q[1, k] = (z2 - Z[2, k]) / c2m1
        Q[2, k] = (ak - Q[1, k]) / c1m1
        Q[3, k] = Q[2, k] - acont3
        # minus the new polynomial's own slope at s = −1
        v[k] -= Q[1, k] - (1.0 + c2) * Q[2, k] + (c1 * c2 + c1 + c2) * Q[3, k]
    if previous:
        for k in range(ny):
            a[k] = v[k]
    else:
        _solve_reduced(sw.M_lu, sw.M_piv, sw.jac, h / co[CO_GAMMA], v, a)
    inv = 1.0 / co[CO_OMEGA0]
    for k in range(ny):
        Q[4, k] = a[k] * inv
    imp[IMP_HOLD] = h
    imp[IMP_S0] = -1.0  # until the step is accepted, trial steps of an event search start at its start


@kernel
def dense_at(tab, sw, theta, out):
    """out = y(t0 + θh) from the continuous extension stored by :func:`prepare_dense` (module docstring)."""
    Q = sw.dense
    if tab.kind == KIND_RADAU:
        co = tab.collocation
        c1m1 = co[CO_C] - 1.0
        c2m1 = co[CO_C + 1] - 1.0
        s = theta - 1.0
        om = theta * (co[CO_OMEGA] + theta * (co[CO_OMEGA + 1] + theta * (co[CO_OMEGA + 2] + theta * co[CO_OMEGA + 3])))
        for k in range(out.size):
            out[k] = Q[0, k] + _collocation_poly(Q, c1m1, c2m1, s, k) + om * Q[4, k]
    elif tab.fsal:
        a = theta * (theta - 1.0)
        bubble = a * a
        for k in range(out.size):
            delta = Q[1, k]
            out[k] = Q[0, k] + theta * delta + a * ((1.0 - 2.0 * theta) * delta + (theta - 1.0) * Q[2, k]
                                                    + theta * Q[3, k]) + bubble * Q[4, k]
    else:
        t2 = theta * theta
        for k in range(out.size):
            out[k] = Q[0, k] + theta * Q[2, k] + t2 * Q[3, k]
