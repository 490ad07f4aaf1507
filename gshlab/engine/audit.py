"""What a left-out effect would have changed: a first-order perturbation of a recorded run, without rerunning it.

A run with the effect switched off went through the states y(t) = [ε, e, q] of its output rows. With the effect on
(the model's *twin*) the run would go through y + δ. To first order in δ,

    dδ/dt = [F_on(y ⊕ z) − F_off(y)] + J δ,      δ(0) = y_on(0) − y(0)

F are the engine's right-hand sides under each segment's own control (so the forcing in brackets includes how the
mixed control answers the effect: in a stress-controlled test the strain rate changes, not the controlled stress),
evaluated at the recorded states, and J = ∂F_off/∂y the linearised response that makes the difference decay (a
relaxing state, fading memory) or grow (dense sand sheared undrained). ``z`` is the state the effect owns and the
run without it does not evolve (intergranular strain h, a dynamic granular temperature T_g): it is integrated along
the path with the twin's own state rates at the twin's own strain rate (exponential Euler per component, its rate
constant from the secant along the state's own motion, so a stiff T_g is followed as it settles; that strain rate
and z are made consistent by up to four fixed-point passes per piece), and the forcing of a piece is taken at z's
mean over it. The relative contribution is then max_k |σ_on(y_k + δ_k ⊕ z_k) − σ_k| / max_k |σ_k| over the
output rows, as the rerun would measure it.

Cost: the recorded path is cut into **pieces**: whole output rows of one segment while the state changes by at most
:data:`WINDOW` (relative to its largest size over the run), shorter where the effect's own state moves by more than
:data:`EFFECT_PIECE` of its resolution scale (the first ~R of strain after a reversal for h, the settling of T_g).
Each piece costs one right-hand side of the run (F_off at its middle, the state interpolated linearly between the
rows) and one per effect (F_on there; up to four for an effect with its own state), shared by all the effects
audited at once. J is computed by forward differences only along the directions the perturbations can take: the
span of the run's own states and of the twins' starts (:func:`_run_basis`: three directions for a triaxial path of
an isotropic model instead of seven), widened by any forcing or δ that leaves it; again only when the state moved
by :data:`JACOBIAN_AGE`, the strain rate turned by more than :data:`TURN`, the segment changed or a forcing or δ left
the directions it was taken along (by :data:`OFF_SPAN`); and a piece over which δ grew under an aged J by more than
:data:`GROWTH` times what its start and forcing explain is done again with a fresh one (near a flow surface J
changes faster than the state, and a piece can span a whole segment whose state hardly moves). δ is advanced over
a piece by the trapezoidal rule in sub-steps with |h λ| ≤ 1/2 (λ bounded by the scaled ∞-norm of J), implicit
Euler where even 64 sub-steps cannot resolve a stiff mode (which has then decayed anyway); a sub-step is one product
with that step's propagator, δ ← P δ + G_j, P and G_j taken again only when h, J or the piece changes. The run's
own rhs count is the yardstick: the audit's (``audit_rhs_evals``) is below it on every lab scene's standard test.

Where the linearisation cannot hold: near a flow surface (the mixed control's |b|_m → 1, gshlab.engine.control)
an infinitesimal change of state changes the strain rate without bound, so a first-order perturbation says
nothing; pieces whose off-run is within :data:`FLOW_MARGIN` of it carry δ and z through unchanged. Where the
twin's own run would stop — its state y + δ ⊕ z leaves one of its limits that the run itself is within (tested at
each piece's last row, then row by row inside the piece with δ taken linearly between its ends) — the estimate
stops too (the rerun's comparison is over the rows both runs have), and :func:`relative_contributions` says over
how many rows it was made. Where one output
row interval spans more than a piece's change of state, the states between the rows are interpolated linearly,
and the estimate is only as good as that interpolation.
"""
from __future__ import annotations

import math
import time
from collections import namedtuple
from typing import NamedTuple

import numpy as np

from ..errors import InputError
from ..jit import compile_for, is_compiled, kernel
from ..models import dispatch
from ..models.base import ModelCache
from ..tensor import k_ip_m
from .control import ControlProblem
from .linalg import lu_factor6, lu_solve6
from .rhs import make_work, rhs
from .status import STATUS_OK

#: a piece spans whole rows while the state moves by at most this fraction of its largest size over the run
WINDOW = 0.2
#: the Jacobian is computed again when the state moved by this fraction since it was (or the strain rate turned by
#: TURN, the segment changed, or OFF_SPAN and GROWTH below say so)
JACOBIAN_AGE = 0.3
TURN = 0.01  # 1 − cos of the angle between the strain rate and the one the Jacobian was taken at
#: a piece advanced under an aged Jacobian is done again with a fresh one where a perturbation grew by more than this
#: factor beyond what its start and forcing explain (near a flow surface the Jacobian changes faster than the state)
GROWTH = 1.5
#: ... or when a perturbation or its forcing lies outside the directions the Jacobian was taken along by more than
#: this fraction (it is known only on their span)
OFF_SPAN = 0.1
#: a piece ends where the effect's own state moved by this fraction of its resolution scale ...
EFFECT_PIECE = 1.0
#: ... and that state is integrated in sub-steps that move it by at most this fraction
EFFECT_STEP = 0.1
#: the twin's strain rate and the effect's state over a piece are consistent once a pass changes the strain rate by
#: at most this fraction of it
CONSISTENT = 1e-2
#: pieces closer than this to the flow surface (1 − |b|_m) carry the perturbation through unchanged
FLOW_MARGIN = 0.1
#: the rows of one piece whose perturbations wait for its growth test at most (a longer piece records them and
#: records them again if it is done again)
HELD_ROWS = 1024
MAX_SUBSTEPS = 64  # trapezoidal sub-steps of δ per stretch between rows; beyond them implicit Euler
FD_STEP = 1.4901161193847656e-08  # √(machine epsilon)
#: counters of :func:`perturbations` (``stats``): right-hand sides, Jacobians, pieces, pieces at a flow surface, pieces
#: done again with a fresh Jacobian
RHS, JACOBIANS, PIECES, FROZEN, REDONE = 0, 1, 2, 3, 4
COUNTERS = 5


@kernel(inline=True)
def _interpolate(Y, t, k, tau, y):
    """y = the state at time tau in row interval k (t[k−1] ≤ tau ≤ t[k]), linear between the rows."""
    span = t[k] - t[k - 1]
    w = (tau - t[k - 1]) / span if span > 0.0 else 1.0
    for i in range(y.size):
        y[i] = (1.0 - w) * Y[k - 1, i] + w * Y[k, i]


@kernel(inline=True)
def _row_after(t, tau, k):
    """The row interval that holds tau + 0: the first k ≥ the given one with t[k] > tau (or the last row)."""
    while k + 1 < t.size and t[k] <= tau:
        k += 1
    return k


@kernel(inline=True)
def _moved(y0, y1, fb, blk, floor):
    """How far the state moved from y0 to y1: the largest change of a block of the fed-back components (the void
    ratio; each model variable: ``blk`` holds the block starts within ``fb``), relative to the block's size at y0
    (at least ``floor`` of the block, a tenth of its largest size over the run; the void ratio's is 1)."""
    c = 0.0
    for b in range(blk.size - 1):
        size = 0.0
        diff = 0.0
        for i in range(blk[b], blk[b + 1]):
            size += y0[fb[i]] * y0[fb[i]]
            diff += (y1[fb[i]] - y0[fb[i]]) ** 2
        c = max(c, math.sqrt(diff) / max(math.sqrt(size), floor[b]))
    return c


@kernel(inline=True)
def _flow_margin(work, m):
    """1 − |b|_m of the last control solve in ``work`` (1 where the rate form has no cone term)."""
    for i in range(6):
        if work.lam[i] != 0.0:
            return 1.0 - math.sqrt(max(k_ip_m(work.b, work.b, m), 0.0))
    return 1.0


@kernel(inline=True)
def _resolution(a, b, nD, z):
    """The scale on which an effect's state matters: a + b|D| (intergranular strain: a fraction of R; the
    granular temperature: its stationary value c|D|), or half its own size where that is 0 (T_g decaying in a
    hold)."""
    r = a + b * nD
    return r if r > 0.0 else 0.5 * abs(z) + 1e-300


@kernel(counted=False)
def _advance_effect_state(mid, par, flags, e, q, zidx, za, zb, D, W, T, tmin, zbar, qd, sd, qp, qdp, zprev, rate0,
                          z0):
    """Integrate the effect's state q[zidx] over at most T at the fixed strain rate D with the twin's state rates:
    exponential Euler per component (∂ż_i/∂z_i from a secant: at the start by one difference along ż, then over
    the last sub-step), sub-steps that move a component by at most EFFECT_STEP of its scale (:func:`_resolution`),
    stopping once one moved by EFFECT_PIECE of it (not before tmin). Returns the time advanced; zbar gets the mean
    of the state over it."""
    nz = zidx.size
    nD = 0.0
    for i in range(6):
        nD += D[i] * D[i]
    nD = math.sqrt(nD)
    for i in range(nz):
        zbar[i] = 0.0
        z0[i] = q[zidx[i]]
    t = 0.0
    steps = 0
    while t < T and steps < 4000:
        steps += 1
        dispatch.state_rates(mid, par, flags, e, q, D, W, sd, qd)
        dt = T - t
        for i in range(nz):
            j = zidx[i]
            sc = _resolution(za[i], zb[i], nD, q[j])
            if abs(qd[j]) * dt > EFFECT_STEP * sc:
                dt = EFFECT_STEP * sc / abs(qd[j])
        if steps == 1:  # the first secant: a difference along ż (scaled; every component where ż = 0)
            vmax = 0.0
            for i in range(nz):
                j = zidx[i]
                vmax = max(vmax, abs(qd[j]) / _resolution(za[i], zb[i], nD, q[j]))
            for i in range(qp.size):
                qp[i] = q[i]
            for i in range(nz):
                j = zidx[i]
                sc = _resolution(za[i], zb[i], nD, q[j])
                qp[j] = q[j] + 1e-7 * sc * (qd[j] / (sc * vmax) if vmax > 0.0 else 1.0)
                zprev[i] = qp[j]
            dispatch.state_rates(mid, par, flags, e, qp, D, W, sd, qdp)
            for i in range(nz):
                rate0[i] = qdp[zidx[i]]
        for i in range(nz):
            j = zidx[i]
            jac = (qd[j] - rate0[i]) / (q[j] - zprev[i]) if q[j] != zprev[i] else 0.0
            x = -jac * dt  # > 0 where the component decays towards its equilibrium
            zprev[i] = q[j]
            rate0[i] = qd[j]
            if x > 1e-8:
                e1 = (1.0 - math.exp(-x)) / x
                zbar[i] += dt * (q[j] + dt * qd[j] * (1.0 - e1) / x)
                qp[j] = q[j] + dt * qd[j] * e1
            else:
                zbar[i] += dt * (q[j] + 0.5 * dt * qd[j])
                qp[j] = q[j] + dt * qd[j]
        for i in range(nz):
            q[zidx[i]] = qp[zidx[i]]
        t += dt
        done = False
        for i in range(nz):
            j = zidx[i]
            if abs(q[j] - z0[i]) > EFFECT_PIECE * _resolution(za[i], zb[i], nD, z0[i]):
                done = True
        if done and t >= tmin:
            break
    for i in range(nz):
        zbar[i] = zbar[i] / t if t > 0.0 else q[zidx[i]]
    return t


@kernel(inline=True)
def _stress_change(mid, par, flags_on, Y, sig, fb, zidx, nz, delta, z, k, yon, s_on):
    """|σ_on(Y[k] + δ ⊕ z) − σ_k| at row k (σ_k the recorded stress)."""
    _with(Y[k], fb, delta, zidx, nz, z, yon)
    dispatch.stress(mid, par, flags_on, yon[6], yon[7:], s_on)
    acc = 0.0
    for i in range(6):
        acc += (s_on[i] - sig[k, i]) ** 2
    return math.sqrt(acc)


@kernel(inline=True)
def _beyond_limits(mid, par, flags_off, flags_on, Y, fb, zidx, nz, delta, z, k, yon, lim):
    """Whether the twin's state Y[k] + δ ⊕ z is beyond one of its limits that the run itself is within at row k
    (the twin's run would have stopped before row k; the run's own last row at a limit counts for both)."""
    _with(Y[k], fb, delta, zidx, nz, z, yon)
    for i in range(lim.shape[1]):
        lim[0, i] = math.inf
    dispatch.margins(mid, par, flags_on, yon[6], yon[7:], lim[0])
    for i in range(lim.shape[1]):
        if not lim[0, i] >= 0.0:
            for ii in range(lim.shape[1]):
                lim[1, ii] = math.inf
            dispatch.margins(mid, par, flags_off, Y[k, 6], Y[k, 7:], lim[1])
            if lim[1, i] >= 0.0:
                return True
    return False


@kernel(inline=True)
def _project_out(V, m, w):
    """w minus its components along the first m columns of V (orthonormal), in place (one Gram–Schmidt pass)."""
    for jj in range(m):
        dot = 0.0
        for i in range(w.size):
            dot += w[i] * V[i, jj]
        for i in range(w.size):
            w[i] -= dot * V[i, jj]


@kernel(inline=True)
def _off_span(V, m, v, scale, w):
    """How far v (scaled by ``scale``) lies outside the span of the first m columns of V (orthonormal): the size
    of its part off the span relative to its size (0 for v = 0)."""
    size = 0.0
    for i in range(w.size):
        w[i] = v[i] / scale[i]
        size += w[i] * w[i]
    if size == 0.0:
        return 0.0
    _project_out(V, m, w)
    left = 0.0
    for i in range(w.size):
        left += w[i] * w[i]
    return math.sqrt(left / size)


@kernel(inline=True)
def _scaled_norm(v, scale):
    acc = 0.0
    for i in range(v.size):
        acc += (v[i] / scale[i]) ** 2
    return math.sqrt(acc)


@kernel(inline=True)
def _jacobian(cp, y, D, f0, V0, m0, frc, delta, moving, scale, fb, Vw, wv, yp, Dc, fp, work, JV, J):
    """J = ∂F/∂y at y (F(y) = f0 under the control ``cp``, strain rate D) by forward differences along the
    directions the perturbations can take (:func:`_directions`: the first columns of Vw), exact on their span and 0
    off it. Returns how many directions (right-hand sides) it took."""
    nf = fb.size
    m = _directions(V0, m0, frc, delta, moving, scale, Vw, wv)
    for i in range(y.size):
        yp[i] = y[i]
    for jj in range(m):
        for i in range(nf):
            yp[fb[i]] = y[fb[i]] + FD_STEP * scale[i] * Vw[i, jj]
        for i in range(6):
            Dc[i] = D[i]
        st = rhs(cp, yp, Dc, fp, work)
        for i in range(nf):
            JV[i, jj] = (fp[fb[i]] - f0[fb[i]]) / FD_STEP if st == STATUS_OK else 0.0
    for i in range(nf):  # J = Σ_j (J s∘v_j) ⊗ (v_j / s)
        for kk in range(nf):
            acc = 0.0
            for jj in range(m):
                acc += JV[i, jj] * Vw[kk, jj]
            J[i, kk] = acc / scale[kk]
    return m


@kernel(inline=True)
def _with(y, fb, delta, zidx, nz, z, out):
    """out = y + δ in the fed-back components, with the effect's state z."""
    for i in range(y.size):
        out[i] = y[i]
    for i in range(fb.size):
        out[fb[i]] += delta[i]
    for i in range(nz):
        out[7 + zidx[i]] = z[i]


@kernel(inline=True)
def _add_direction(V, m, w):
    """Gram–Schmidt (twice) of w against the first m columns of V; a new column where w leaves their span by more
    than 1e-6 of its size. Returns the new count."""
    nf = V.shape[0]
    size = 0.0
    for i in range(nf):
        size += w[i] * w[i]
    if size == 0.0 or m >= nf:
        return m
    _project_out(V, m, w)
    _project_out(V, m, w)
    left = 0.0
    for i in range(nf):
        left += w[i] * w[i]
    if left <= 1e-12 * size:
        return m
    left = math.sqrt(left)
    for i in range(nf):
        V[i, m] = w[i] / left
    return m + 1


@kernel(counted=False)
def _run_basis(Y, y0_on, fb, scale, V, w):
    """An orthonormal basis (the first columns of V, in components scaled by ``scale``; returns how many) of the
    directions the run and its twins take in the fed-back components: the recorded states' changes from the start
    and the twins' starts' offsets (a triaxial path of an isotropic model: the void ratio, the axial and the common
    lateral component)."""
    m = 0
    for k in range(1, Y.shape[0] + y0_on.shape[0]):
        for i in range(fb.size):
            row = Y[k, fb[i]] if k < Y.shape[0] else y0_on[k - Y.shape[0], fb[i]]
            w[i] = (row - Y[0, fb[i]]) / scale[i]
        m = _add_direction(V, m, w)
    return m


@kernel(counted=False)
def _directions(V0, m0, frc, delta, moving, scale, Vw, w):
    """The directions, in components scaled by ``scale``, along which the Jacobian is needed (an orthonormal
    basis: the first columns of Vw; returns how many): the run's own (``V0``, :func:`_run_basis`) and each moving
    effect's forcing and perturbation where they leave that span."""
    nf = Vw.shape[0]
    for jj in range(m0):
        for i in range(nf):
            Vw[i, jj] = V0[i, jj]
    m = m0
    for j in range(frc.shape[0]):
        if moving[j]:
            for i in range(nf):
                w[i] = frc[j, i] / scale[i]
            m = _add_direction(Vw, m, w)
            for i in range(nf):
                w[i] = delta[j, i] / scale[i]
            m = _add_direction(Vw, m, w)
    return m

#: the arrays of :func:`_walk` (allocated by :func:`perturbations`: a kernel that counts no references cannot)
Scratch = namedtuple("Scratch", [
    "scale", "floor", "out", "lim", "work", "y", "ya", "yon", "yp", "f0", "f1", "fp", "D", "Dc", "Dz", "dD_prev", "DJ",
    "yJ", "Don", "dD", "J", "JV", "Vw", "wv", "V0", "M", "LU", "piv", "delta", "frc", "moving", "delta0", "rv", "zeros",
    "s_on", "qz", "qd", "qp", "qdp", "sd", "z", "zbar", "z0", "zprev", "rate0", "zb_tmp", "z_end", "zbar_end", "held",
    "H", "lam", "s0", "P", "G", "col"])


@kernel
def perturbations(mid, par, flags_off, pw_off, flags_on, pw_on, S, E, xdot, spin, Y, t, rowseg, sig, fb, blk,
                  declared, zidx, nz, za, zb, y0_on, nlim, upto, est, stats):
    """The first-order perturbations of the recorded rows ``Y`` (times ``t``, the segment of each row ``rowseg``,
    the recorded stresses ``sig``; the segments' controls ``S``, ``E``, ``xdot``, ``spin`` stacked) by switching
    the model's effect flags from ``flags_off`` to each ``flags_on[j]`` (module docstring); the pieces, the run's own
    right-hand sides and the Jacobian are shared by all effects. ``fb``: the components of y that feed back (the
    void ratio and the model state the rate form reads), ``blk`` their blocks and ``declared`` the blocks' declared
    sizes (:func:`_block_scales`); per effect j: ``zidx[j, :nz[j]]`` its own state (indices into q) with resolution
    scales ``za``, ``zb``, and ``y0_on[j]`` the twin's start; ``nlim`` the longest list of limits (the twins' and
    the model's). upto[j]: in, the rows; out, fewer where the twin's run would have stopped (its state left one of
    its limits that the run itself is within, :func:`_beyond_limits`). est[j] = max_k |σ_on − σ_k| / max_k |σ_k|
    over the rows k < upto[j]."""
    n, ny = Y.shape
    ne = flags_on.size
    nf = fb.size
    nq = ny - 7
    zmax = zidx.shape[1]
    arrays = Scratch(
        scale=np.empty(nf),
        floor=np.empty(blk.size - 1),
        out=np.zeros((ne, n)),
        lim=np.empty((2, nlim)),
        work=make_work(nq),
        y=np.empty(ny),
        ya=np.empty(ny),
        yon=np.empty(ny),
        yp=np.empty(ny),
        f0=np.empty(ny),
        f1=np.empty(ny),
        fp=np.empty(ny),
        D=np.zeros(6),
        Dc=np.zeros(6),
        Dz=np.zeros(6),
        dD_prev=np.zeros(6),
        DJ=np.zeros(6),
        yJ=np.zeros(ny),
        Don=np.zeros((ne, 6)),
        dD=np.zeros((ne, 6)),
        J=np.zeros((nf, nf)),
        JV=np.zeros((nf, nf)),
        Vw=np.zeros((nf, nf)),
        wv=np.zeros(nf),
        V0=np.zeros((nf, nf)),
        M=np.zeros((nf, nf)),
        LU=np.zeros((nf, nf)),
        piv=np.zeros(nf, dtype=np.int64),
        delta=np.zeros((ne, nf)),
        frc=np.zeros((ne, nf)),
        moving=np.zeros(ne, dtype=np.bool_),
        delta0=np.zeros((ne, nf)),
        rv=np.empty(nf),
        zeros=np.zeros(nf),
        s_on=np.empty(6),
        qz=np.empty(nq),
        qd=np.empty(nq),
        qp=np.empty(nq),
        qdp=np.empty(nq),
        sd=np.empty(6),
        z=np.zeros((ne, zmax)),
        zbar=np.zeros((ne, zmax)),
        z0=np.empty(zmax),
        zprev=np.empty(zmax),
        rate0=np.empty(zmax),
        zb_tmp=np.empty(zmax),
        z_end=np.zeros((ne, zmax)),
        zbar_end=np.zeros((ne, zmax)),
        held=np.empty((min(n, HELD_ROWS), ne, nf)),
        H=np.empty((6, 6)),
        lam=np.empty(6),
        s0=np.empty(6),
        P=np.zeros((nf, nf)),
        G=np.zeros((ne, nf)),
        col=np.empty(nf),
    )
    _walk(mid, par, flags_off, pw_off, flags_on, pw_on, S, E, xdot, spin, Y, t, rowseg, sig, fb, blk, declared, zidx,
          nz, za, zb, y0_on, upto, est, stats, arrays)


@kernel(counted=False)
def _walk(mid, par, flags_off, pw_off, flags_on, pw_on, S, E, xdot, spin, Y, t, rowseg, sig, fb, blk, declared, zidx,
          nz, za, zb, y0_on, upto, est, stats, arrays):
    """The walk of :func:`perturbations` along the run, in its ``arrays`` (:data:`Scratch`)."""
    n, ny = Y.shape
    ne = flags_on.size
    nf = fb.size
    nq = ny - 7
    (scale, floor, out, lim, work, y, ya, yon, yp, f0, f1, fp, D, Dc, Dz, dD_prev, DJ, yJ, Don, dD, J, JV, Vw, wv, V0,
     M, LU, piv, delta, frc, moving, delta0, rv, zeros, s_on, qz, qd, qp, qdp, sd, z, zbar, z0, zprev, rate0,
     zb_tmp, z_end, zbar_end, held, H, lam, s0, P, G, col) = arrays
    _block_scales(Y, fb, blk, declared, scale, floor)
    m0 = _run_basis(Y, y0_on, fb, scale, V0, wv)
    mJ = 0
    for j in range(ne):
        for i in range(nf):
            delta[j, i] = y0_on[j, fb[i]] - Y[0, fb[i]]
        for i in range(nz[j]):
            z[j, i] = y0_on[j, 7 + zidx[j, i]]
            zbar[j, i] = z[j, i]
        out[j, 0] = _stress_change(mid, par, flags_on[j], Y, sig, fb, zidx[j], nz[j], delta[j], z[j], 0, yon, s_on)
    _, metric = dispatch.form(mid, par, flags_off, Y[0, 6], Y[0, 7:], Dc, spin[0], H, lam, s0)
    cp_off = ControlProblem(mid, par, flags_off, pw_off, S[0], E[0], xdot[0], spin[0])
    have_J = False
    seg_J = -1
    lu_h = -1.0
    cur = -1
    recorded = 0  # rows 0..recorded hold their values
    a = t[0]
    k = _row_after(t, a, 1)
    pieces = 0
    while k < n and a < t[n - 1] and pieces < 100 * n + 1000:
        pieces += 1
        stats[PIECES] += 1.0
        s = rowseg[k]
        _interpolate(Y, t, k, a, ya)
        if s != cur:
            cp_off = ControlProblem(mid, par, flags_off, pw_off, S[s], E[s], xdot[s], spin[s])
            cur = s
            st0 = rhs(cp_off, ya, D, f0, work)
            stats[RHS] += 1.0
            for j in range(ne):  # the twin's strain rate at the segment's start, for its own state
                for i in range(6):
                    dD[j, i] = 0.0
                if nz[j] > 0 and st0 == STATUS_OK:
                    cp_on = ControlProblem(mid, par, flags_on[j], pw_on[j], S[s], E[s], xdot[s], spin[s])
                    _with(ya, fb, delta[j], zidx[j], nz[j], z[j], yon)
                    if rhs(cp_on, yon, Don[j], f1, work) == STATUS_OK:
                        for i in range(6):
                            dD[j, i] = Don[j, i] - D[i]
                    stats[RHS] += 1.0
        # the piece: whole rows of this segment while the state moves little, shorter where an effect's own
        # state moves (each effect's state is tried over it from the piece's start; the shortest end wins)
        kk = k
        while kk + 1 < n and rowseg[kk + 1] == s and _moved(ya, Y[kk + 1], fb, blk, floor) <= WINDOW:
            kk += 1
        b = t[kk]
        shortest = min(b - a, (t[k] - t[k - 1]) / MAX_SUBSTEPS)
        km = _row_after(t, 0.5 * (a + b), k)
        _interpolate(Y, t, km, 0.5 * (a + b), y)
        ok = rhs(cp_off, y, D, f0, work) == STATUS_OK
        stats[RHS] += 1.0
        for j in range(ne):
            if ok and nz[j] > 0:
                for i in range(6):
                    Dz[i] = D[i] + dD[j, i]
                for i in range(nq):
                    qz[i] = ya[7 + i]
                for i in range(nz[j]):
                    qz[zidx[j, i]] = z[j, i]
                adv = _advance_effect_state(mid, par, flags_on[j], ya[6], qz, zidx[j, :nz[j]], za[j], zb[j], Dz,
                                            spin[s], b - a, shortest, zb_tmp, qd, sd, qp, qdp, zprev, rate0, z0)
                if a + adv < b:
                    b = a + adv
                for i in range(nz[j]):
                    z_end[j, i] = qz[zidx[j, i]]
                    zbar_end[j, i] = zb_tmp[i]
        # a piece no effect cut short: each state was just integrated over it at the strain rate the first pass
        # of the consistency loop below uses (the same midpoint), which takes it from there
        integrated = b == t[kk]
        if ok and b < t[kk]:
            km = _row_after(t, 0.5 * (a + b), k)
            _interpolate(Y, t, km, 0.5 * (a + b), y)
            ok = rhs(cp_off, y, D, f0, work) == STATUS_OK
            stats[RHS] += 1.0
        if ok and _flow_margin(work, metric) < FLOW_MARGIN:
            ok = False  # carry the perturbations through unchanged
            stats[FROZEN] += 1.0
        any_moving = False
        for j in range(ne):
            moving[j] = False
            if not ok or upto[j] < n:
                continue
            cp_on = ControlProblem(mid, par, flags_on[j], pw_on[j], S[s], E[s], xdot[s], spin[s])
            for i in range(6):
                Dz[i] = D[i] + dD[j, i]
            good = True
            prev = 0.0
            for rep in range(4):
                if nz[j] > 0:  # the effect's state over [a, b] at the twin's strain rate (guessed, then solved)
                    for i in range(nq):
                        qz[i] = ya[7 + i]
                    if rep == 0 and integrated:
                        for i in range(nz[j]):
                            qz[zidx[j, i]] = z_end[j, i]
                            zbar[j, i] = zbar_end[j, i]
                    else:
                        for i in range(nz[j]):
                            qz[zidx[j, i]] = z[j, i]
                        _advance_effect_state(mid, par, flags_on[j], ya[6], qz, zidx[j, :nz[j]], za[j], zb[j], Dz,
                                              spin[s], b - a, b - a, zb_tmp, qd, sd, qp, qdp, zprev, rate0, z0)
                        for i in range(nz[j]):
                            zbar[j, i] = zb_tmp[i]
                _with(y, fb, zeros, zidx[j], nz[j], zbar[j], yon)  # at the recorded state
                good = rhs(cp_on, yon, Don[j], f1, work) == STATUS_OK
                stats[RHS] += 1.0
                if not good or nz[j] == 0 or rep == 3:
                    break
                # the twin's strain rate for the state it produced: a fixed point D = D_on(D), found by successive
                # substitution, accelerated by Aitken's extrapolation where it converges slowly (a state in
                # equilibrium with a strain rate the control hardly pins, as near a flow surface)
                miss = 0.0
                size = 0.0
                cross = 0.0
                for i in range(6):
                    r = Don[j, i] - Dz[i]
                    miss += r * r
                    cross += r * dD_prev[i]
                    size += Dz[i] * Dz[i]
                    dD_prev[i] = r
                if miss <= CONSISTENT * CONSISTENT * size:
                    break
                rate = cross / prev if prev > 0.0 else 0.0
                gain = rate / (1.0 - rate) if 0.0 < rate < 0.99 else 0.0
                for i in range(6):
                    Dz[i] = Don[j, i] + gain * dD_prev[i]
                prev = miss
            if not good:
                continue
            for i in range(nz[j]):
                z[j, i] = qz[zidx[j, i]]
            for i in range(6):
                dD[j, i] = Don[j, i] - D[i]
            for i in range(nf):
                frc[j, i] = f1[fb[i]] - f0[fb[i]]
                if frc[j, i] != 0.0 or delta[j, i] != 0.0:
                    moving[j] = True
            any_moving = any_moving or moving[j]
        if any_moving:
            fresh = not have_J or s != seg_J
            if not fresh:
                dot = 0.0
                n1 = 0.0
                n2 = 0.0
                for i in range(6):
                    dot += D[i] * DJ[i]
                    n1 += D[i] * D[i]
                    n2 += DJ[i] * DJ[i]
                fresh = _moved(yJ, y, fb, blk, floor) > JACOBIAN_AGE or dot < (1.0 - TURN) * math.sqrt(n1 * n2)
                for j in range(ne):  # an aged Jacobian that does not know where a perturbation goes
                    if not fresh and moving[j]:
                        fresh = (_off_span(Vw, mJ, delta[j], scale, wv) > OFF_SPAN
                                 or _off_span(Vw, mJ, frc[j], scale, wv) > OFF_SPAN)
        recorded0 = recorded
        for j in range(ne):
            for i in range(nf):
                delta0[j, i] = delta[j, i]
        last = kk  # the piece's rows are at most recorded0 + 1 .. last
        while last + 1 < n and t[last + 1] <= b:
            last += 1
        for attempt in range(2):  # the second with a fresh Jacobian, where a δ grew under the aged one
            # ... so the rows wait for the growth test (where they fit; else they are recorded again if it fails)
            defer = any_moving and not fresh and last - recorded0 <= held.shape[0]
            g_h = -1.0  # G is taken again for this piece's forcings
            if any_moving and fresh:  # J = ∂F_off/∂y by forward differences along the perturbations' directions
                mJ = _jacobian(cp_off, y, D, f0, V0, m0, frc, delta, moving, scale, fb, Vw, wv, yp, Dc, fp, work, JV,
                               J)
                stats[RHS] += mJ
                stats[JACOBIANS] += 1.0
                have_J = True
                seg_J = s
                lu_h = -1.0
                for i in range(ny):
                    yJ[i] = y[i]
                for i in range(6):
                    DJ[i] = D[i]
            rho = 0.0  # a bound of |λ| of J in the scaled components
            if any_moving:
                for i in range(nf):
                    acc = 0.0
                    for jj in range(nf):
                        acc += abs(J[i, jj]) * scale[jj] / scale[i]
                    rho = max(rho, acc)
            # advance every δ from a to b, stopping at every row on the way to record it
            tau = a
            kr = k
            while tau < b:
                te = min(t[kr], b)
                dt = te - tau
                if any_moving and dt > 0.0:
                    m = int(min(float(MAX_SUBSTEPS), max(1.0, math.ceil(2.0 * rho * dt))))
                    h = dt / m
                    theta = 0.5 if rho * h <= 0.5 + 1e-12 else 1.0
                    if h != lu_h:  # a sub-step δ ← P δ + G_j: P = M⁻¹(I + (1 − θ)hJ), G_j = M⁻¹ h frc_j, M = I − θhJ
                        for i in range(nf):
                            for jj in range(nf):
                                M[i, jj] = -theta * h * J[i, jj]
                            M[i, i] += 1.0
                        lu_factor6(M, LU, piv)
                        for jj in range(nf):
                            for i in range(nf):
                                rv[i] = (1.0 - theta) * h * J[i, jj]
                            rv[jj] += 1.0
                            lu_solve6(LU, piv, rv, col)
                            for i in range(nf):
                                P[i, jj] = col[i]
                        lu_h = h
                        g_h = -1.0
                    if h != g_h:  # the forcings are the piece's
                        for j in range(ne):
                            if moving[j]:
                                for i in range(nf):
                                    rv[i] = h * frc[j, i]
                                lu_solve6(LU, piv, rv, G[j])
                        g_h = h
                    for j in range(ne):
                        if not moving[j]:
                            continue
                        for it in range(m):
                            for i in range(nf):
                                acc = G[j, i]
                                for jj in range(nf):
                                    acc += P[i, jj] * delta[j, jj]
                                rv[i] = acc
                            for i in range(nf):
                                delta[j, i] = rv[i]
                tau = te
                while recorded + 1 < n and t[recorded + 1] <= tau:
                    recorded += 1
                    if defer:  # the perturbations at the rows, evaluated once this attempt stands
                        for j in range(ne):
                            for i in range(nf):
                                held[recorded - recorded0 - 1, j, i] = delta[j, i]
                        continue
                    for j in range(ne):
                        if recorded < upto[j]:
                            out[j, recorded] = _stress_change(mid, par, flags_on[j], Y, sig, fb, zidx[j], nz[j],
                                                              delta[j], zbar[j] if ok else z[j], recorded, yon, s_on)
                if kr + 1 < n and te >= t[kr]:
                    kr += 1
                elif te >= b:
                    break
            if attempt == 1 or not any_moving or fresh:
                break
            grew = False  # without growth |δ(b)| ≤ |δ(a)| + (b − a)|frc| (scaled); beyond GROWTH times that: redo
            for j in range(ne):
                if moving[j] and _scaled_norm(delta[j], scale) > GROWTH * (
                        _scaled_norm(delta0[j], scale) + (b - a) * _scaled_norm(frc[j], scale)):
                    grew = True
            if not grew:
                break
            stats[REDONE] += 1.0
            fresh = True  # δ back to the piece's start; its rows are recorded again (upto changes only below)
            for j in range(ne):
                for i in range(nf):
                    delta[j, i] = delta0[j, i]
            recorded = recorded0
        if defer:
            for kk in range(recorded0 + 1, recorded + 1):
                for j in range(ne):
                    if kk < upto[j]:
                        out[j, kk] = _stress_change(mid, par, flags_on[j], Y, sig, fb, zidx[j], nz[j],
                                                    held[kk - recorded0 - 1, j], zbar[j] if ok else z[j], kk, yon,
                                                    s_on)
        for j in range(ne):  # the twin past one of its limits at the piece's last row: its run stopped in the piece,
            zj = zbar[j] if ok else z[j]  # at the first of its rows past it (δ between the rows taken linearly)
            if upto[j] == n and recorded > recorded0 and _beyond_limits(
                    mid, par, flags_off, flags_on[j], Y, fb, zidx[j], nz[j], delta[j], zj, recorded, yon, lim):
                for kk in range(recorded0 + 1, recorded + 1):
                    w = (t[kk] - a) / (b - a) if b > a else 1.0
                    for i in range(nf):
                        rv[i] = delta0[j, i] + w * (delta[j, i] - delta0[j, i])
                    if upto[j] == n and _beyond_limits(mid, par, flags_off, flags_on[j], Y, fb, zidx[j], nz[j], rv,
                                                       zj, kk, yon, lim):
                        upto[j] = kk
                    if upto[j] <= kk:
                        out[j, kk] = 0.0
        a = b
        k = _row_after(t, a, k)
    while recorded + 1 < n:
        recorded += 1
        for j in range(ne):
            if recorded < upto[j]:
                if _beyond_limits(mid, par, flags_off, flags_on[j], Y, fb, zidx[j], nz[j], delta[j], z[j], recorded,
                                  yon, lim):
                    upto[j] = recorded
                else:
                    out[j, recorded] = _stress_change(mid, par, flags_on[j], Y, sig, fb, zidx[j], nz[j], delta[j],
                                                      z[j], recorded, yon, s_on)
    for j in range(ne):  # over the rows the twin's run would have: its largest stress too
        top = 0.0
        for k in range(max(upto[j], 1)):
            acc = 0.0
            for i in range(6):
                acc += sig[k, i] * sig[k, i]
            top = max(top, math.sqrt(acc))
        big = 0.0
        for k in range(n):
            big = max(big, out[j, k])
        est[j] = big / top if top > 0.0 else 0.0


@kernel(counted=False)
def _block_scales(Y, fb, blk, declared, scale, floor):
    """The fed-back components' sizes over the run (``scale``; the void ratio's, block 0, is 1; a model variable's
    the largest norm of its block over the rows, at least its ``declared`` size) and the blocks' floors of
    :func:`_moved` (a tenth of their size; 1 for the void ratio)."""
    scale[0] = 1.0
    floor[0] = 1.0
    for b in range(1, blk.size - 1):
        size = max(declared[b], 1e-300)
        for k in range(Y.shape[0]):
            acc = 0.0
            for i in range(blk[b], blk[b + 1]):
                acc += Y[k, fb[i]] * Y[k, fb[i]]
            size = max(size, math.sqrt(acc))
        for i in range(blk[b], blk[b + 1]):
            scale[i] = size
        floor[b] = 0.1 * size


@kernel(counted=False)
def linear_contribution(t, eps, sig, V):
    """max_k |V D_k| / max_k |σ_k| over the rows, D_k the mean strain rate of the row interval that ends at row k
    (0 over an interval without time; the start row takes the first interval's), V a symmetric 6x6 map (Mandel):
    the relative contribution of a stress linear in the strain rate that is not fed back."""
    top = 0.0
    for k in range(t.size):
        acc = 0.0
        for i in range(6):
            acc += sig[k, i] * sig[k, i]
        top = max(top, acc)
    big = 0.0
    for k in range(1, t.size):
        dt = t[k] - t[k - 1]
        if not dt > 0.0:
            continue
        acc = 0.0
        for i in range(6):
            s = 0.0
            for j in range(6):
                s += V[i, j] * (eps[k, j] - eps[k - 1, j]) / dt
            acc += s * s
        big = max(big, acc)
    return math.sqrt(big / top) if top > 0.0 else 0.0


def direct_contribution(res, n: int, V) -> float:
    """:func:`linear_contribution` over the first ``n`` rows of ``res`` (V: the effect's linear map); loading its
    kernel is the process's first-use cost (``compile_seconds``), not the audit's."""
    args = (res.t[:n], res.strain[:n], res.stress[:n], V)
    if not is_compiled(linear_contribution):
        tic = time.perf_counter()
        compile_for(linear_contribution, args)
        res.stats.compile_seconds += time.perf_counter() - tic
    return float(linear_contribution(*args))


class AuditPlans(NamedTuple):
    """What auditing a run of a model needs that depends on the model alone (its kind, label, parameters and
    effects) and on whether the path turns it (:func:`audit_plans`)."""

    off: tuple  #: the effects the model leaves out, in its order
    exact: dict  #: effect -> its contribution, known without computing
    direct: dict  #: effect -> the stress it adds at rows of strain rates (not fed back)
    twins: tuple  #: (effect, AuditPlan) pairs whose difference :func:`perturbations` propagates
    kernel: tuple  #: the twins' arguments of :func:`perturbations` (flags_on .. nz, za, zb, fb, blk, declared, nlim)
    #: the twins' start states q0 (None for one that refuses it) by start: a sweep or a repeated run asks for the
    #: same start again (a twin's initial_state inverts its stress law: tens of µs)
    starts: dict


_PLANS = ModelCache("_audit_plans")


def audit_plans(model, spin: bool) -> AuditPlans:
    """The :class:`AuditPlans` of ``model`` (``spin``: the path turns the material), made once per kind of model,
    label, parameters, effects and ``spin`` in a process (:class:`gshlab.models.base.ModelCache`)."""
    return _PLANS.get(model, spin, (model.effects_on, spin), lambda: _make_plans(model, spin))


def _make_plans(model, spin: bool) -> AuditPlans:
    off = tuple(e for e in model.effect_names() if e not in model.effects_on)
    exact, direct, twins = {}, {}, []
    for eff in off:
        plan = model.audit_plan(eff, spin)
        if plan is None:
            continue
        if plan.exact is not None:
            exact[eff] = float(plan.exact)
        elif plan.direct is not None:
            direct[eff] = plan.direct
        else:
            twins.append((eff, plan))
    ne = len(twins)
    zmax = max([1, *(len(p.state) for _, p in twins)])
    zidx = np.zeros((ne, zmax), dtype=np.int64)
    za, zb = np.zeros((ne, zmax)), np.zeros((ne, zmax))
    nz = np.zeros(ne, dtype=np.int64)
    for j, (_, p) in enumerate(twins):
        nz[j] = len(p.state)
        zidx[j, :nz[j]] = p.state
        za[j, :nz[j]] = [r[0] for r in p.resolution]
        zb[j, :nz[j]] = [r[1] for r in p.resolution]
    fb, blk, declared = _blocks(model, tuple(model.audit_feedback()))
    kernel_args = (np.array([p.twin.flags for _, p in twins], dtype=np.int64),
                   np.array([p.twin.piecewise for _, p in twins], dtype=np.bool_), zidx, nz, za, zb, fb, blk, declared,
                   max(1, len(model.limits), *(len(p.twin.limits) for _, p in twins)))
    return AuditPlans(off, exact, direct, tuple(twins), kernel_args, {})


def relative_contributions(res, n: int, plans: AuditPlans, stats=None, rows=None) -> dict:
    """{effect: max_k |σ_on − σ_k| / max_k |σ_k|} over the first ``n`` rows of ``res``, if its model were each of
    ``plans.twins`` (:class:`gshlab.models.base.AuditPlan`: the same state layout, the effect on; its own ``state``
    and ``resolution``), by :func:`perturbations`; over fewer rows where the twin's run would have stopped earlier
    (as the rerun's comparison is over the rows both runs have): ``rows`` (a dict) gets {effect: rows covered} for
    those. A twin that refuses the run's start (InputError) is left out."""
    model = res.model
    starts, keep = [], []
    for j, (eff, plan) in enumerate(plans.twins):
        if plan.start_as_run:
            starts.append(res.y[0])
        else:
            q0 = _twin_start(plans, j, plan.twin, res.start)
            if q0 is None:
                continue
            starts.append(np.concatenate([res.y[0, :7], q0]))
        keep.append(j)
    if not keep:
        return {}
    twins = [plans.twins[j] for j in keep]
    flags_on, pw_on, zidx, nz, za, zb, fb, blk, declared, nlim = plans.kernel
    if len(keep) < len(plans.twins):
        flags_on, pw_on, zidx, nz, za, zb = (x[keep] for x in (flags_on, pw_on, zidx, nz, za, zb))
    S, E, xdot, spin = res.controls
    upto = np.full(len(twins), n, dtype=np.int64)
    est = np.zeros(len(twins))
    args = (int(model.kernel_id), model.param_array, int(model.flags), bool(model.piecewise), flags_on, pw_on, S, E,
            xdot, spin, np.ascontiguousarray(res.y[:n]), np.ascontiguousarray(res.t[:n]),
            np.maximum(res.segment[:n], 0).astype(np.int64), np.ascontiguousarray(res.stress[:n]), fb, blk, declared,
            zidx, nz, za, zb, np.array(starts), nlim, upto, est, np.zeros(COUNTERS) if stats is None else stats)
    if not is_compiled(perturbations):  # loading the kernel is the process's first-use cost, not the audit's
        tic = time.perf_counter()
        compile_for(perturbations, args)
        res.stats.compile_seconds += time.perf_counter() - tic
    perturbations(*args)
    if rows is not None:
        rows.update({eff: int(upto[j]) for j, (eff, _) in enumerate(twins) if upto[j] < n})
    return {eff: float(est[j]) for j, (eff, _) in enumerate(twins)}


def _twin_start(plans: AuditPlans, j: int, twin, start):
    """q0 of twin ``j`` at ``start`` (None where it refuses it), made once per start (AuditPlans.starts)."""
    sigma = np.asarray(start.sigma, float)
    try:
        key = (j, tuple(sigma), float(start.e0),
               tuple((k, tuple(np.ravel(v)) if hasattr(v, "__len__") else v) for k, v in sorted(start.options.items())))
        hash(key)
    except TypeError:
        key = None
    if key is not None and key in plans.starts:
        return plans.starts[key]
    try:
        q0 = twin.initial_state(sigma, start.e0, **start.options)
    except InputError:
        q0 = None
    if key is not None:
        if len(plans.starts) >= 256:
            plans.starts.clear()
        plans.starts[key] = q0
    return q0


def _blocks(model, q_fb) -> tuple:
    """The fed-back components (indices into y: the void ratio, then ``q_fb`` into q), their blocks' starts within
    them (the void ratio's, then one per model variable with components there) and each block's declared size (a
    variable's ``scale`` where finite, else 0; see :func:`_block_scales`)."""
    fb, starts, declared = [6], [0, 1], [1.0]
    start = 0
    for v in model.internal:
        mine = [7 + i for i in range(start, start + v.size) if i in q_fb]
        if mine:
            fb.extend(mine)
            starts.append(starts[-1] + len(mine))
            declared.append(v.scale if math.isfinite(v.scale) else 0.0)
        start += v.size
    return np.array(fb, dtype=np.int64), np.array(starts, dtype=np.int64), np.array(declared)
