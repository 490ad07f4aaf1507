"""The engine state, its time derivative under a segment's control, and the workspace that derivative runs in.

State y = [ε (6, Mandel, accumulated from the start of the path), e, q (the model's state)], compression positive.
:func:`rhs` solves the mixed control for the strain rate D (:mod:`gshlab.engine.control`) and returns
dy/dt = [D, −(1 + e) tr D, q̇]. It works in a caller-owned :data:`Work` (no allocation per evaluation: views or
allocations in a kernel would cost more than the arithmetic). The stress rate is taken from the rate form the
control was solved with (exact by the model contract), and the model state rates from the model's optional
``state_rates`` kernel, so a model's coefficients are evaluated once per right-hand side (twice on a piece change).
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from ..jit import kernel
from ..models import dispatch
from .control import control_solve
from .status import STATUS_NONFINITE, STATUS_OK

#: scratch of one segment's right-hand sides: the rate form (H, Λ as ``lam``, s0), the control matrix J = S·H + E
#: with its LU factors and pivots, three 6-vectors of the closed form (a, b, t), the candidate rate D_new, the control
#: residual r, the stress rate and the size of its terms, the model-state rates q_rate, the ``counters``
#: [evaluations, largest control iterations, largest control residual] (indices below) and the model-state rates of
#: the control Newton's trial point
Work = namedtuple("Work", ["H", "J", "LU", "piv", "lam", "s0", "a", "b", "t", "D_new", "r", "sigma_rate",
                           "sigma_rate_size", "q_rate", "counters", "q_rate_trial"])
EVALS, CONTROL_ITERATIONS, CONTROL_RESIDUAL = 0, 1, 2


def new_work(nq: int) -> Work:
    """A :data:`Work` for a model with ``nq`` state variables (allocate once per segment, reuse for every rhs)."""
    return Work(np.zeros((6, 6)), np.zeros((6, 6)), np.zeros((6, 6)), np.zeros(6, dtype=np.int64), np.zeros(6),
                np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6),
                np.zeros(6), np.zeros(nq), np.zeros(3), np.zeros(nq))


make_work = kernel(new_work)  # the same, inside compiled code


@kernel(counted=False)
def rhs(cp, y, D, dy, work):
    """dy/dt at y under the control ``cp`` (a ControlProblem); D is the warm start of the control solve (updated).
    Returns a status; counts the evaluation in ``work.counters``.

    The total strain y[0:6] is never read (no model depends on it), which the implicit steppers use to skip those
    Jacobian columns."""
    nq = y.size - 7
    e = y[6]
    q = y[7:]
    status, iters, res = control_solve(cp, e, q, D, work)
    c = work.counters
    c[EVALS] += 1.0
    if iters > c[CONTROL_ITERATIONS]:
        c[CONTROL_ITERATIONS] = iters
    if status != STATUS_OK:
        return status
    if res > c[CONTROL_RESIDUAL]:
        c[CONTROL_RESIDUAL] = res
    qd = work.q_rate
    tr = D[0] + D[1] + D[2]
    for i in range(6):
        dy[i] = D[i]
    dy[6] = -(1.0 + e) * tr
    for i in range(nq):
        dy[7 + i] = qd[i]
    for i in range(y.size):
        if not math.isfinite(dy[i]):
            return STATUS_NONFINITE
    return STATUS_OK


@kernel(counted=False)
def stress_rows(mid, par, flags, Y, out):
    """out[k] = the model's stress (Mandel, compression positive, kPa) of the engine state Y[k] = [ε, e, q]."""
    for k in range(Y.shape[0]):
        dispatch.stress(mid, par, flags, Y[k, 6], Y[k, 7:], out[k])


#: how the state is measured: ``blocks`` are the block starts of y (strain, void ratio, each model variable; the last
#: entry is y.size), ``floor`` the per-block floors of the error norm (inf: the block is outside the error control),
#: ``newton_floor`` the same with a small finite floor for those blocks (Newton's convergence test measures all)
Norm = namedtuple("Norm", ["blocks", "floor", "newton_floor"])


@kernel(inline=True)
def error_norm(err, y, ynew, blk, floor):
    """Largest block-relative size of ``err``: max_b |err_b| / (max(|y_b|, |ynew_b|) + floor_b)."""
    r = 0.0
    for bi in range(blk.size - 1):
        se = 0.0
        sy0 = 0.0
        sy1 = 0.0
        for k in range(blk[bi], blk[bi + 1]):
            se += err[k] * err[k]
            sy0 += y[k] * y[k]
            sy1 += ynew[k] * ynew[k]
        v = math.sqrt(se) / (math.sqrt(max(sy0, sy1)) + floor[bi])
        if v > r:
            r = v
    return r
