"""The segment loop: one segment of a path integrated by a Runge-Kutta tableau, from its start to its end or to the
first stop condition or model limit.

Each pass proposes a step (:func:`gshlab.engine.steppers.step`), lets the controller judge it
(:mod:`gshlab.engine.controller`), and on acceptance looks for an event inside it (:mod:`gshlab.engine.events`).
The steps are the controller's alone: the output rows inside an accepted step are filled from its continuous
extension (:func:`gshlab.engine.steppers.dense_at`); the segment's end is a real step (the next segment starts from
an integrated state), and so is the state at an event. An adaptive step that passes through an isotropic stress
ends there (gshlab.engine.events.isotropic_crossing). A run that fails keeps every state it accepted. When asked
(:data:`Kept` with room), the loop also keeps each accepted step's continuous extension: the run's solution between
the rows (gshlab.engine.solution), on which the lab's numbers are located.

**Bounded calls.** One call of :func:`rk_segment` starts at most ``budget`` right-hand-side evaluations (a few tens
of milliseconds, :data:`EVALS_PER_CALL`) and then returns STATUS_PAUSED; called again with the same buffers it goes
on exactly where it stopped, so the numbers do not depend on the budget. The caller owns everything the loop keeps
— the loop's scalars, the state, its rate and the workspaces of the right-hand side and the steps, laid out in two
flat buffers (:func:`buffer_sizes`, zeros before the first call; :func:`_views` makes the kernels' arrays of them).
Between calls Python runs: a signal is acted on there (within one call's time, never inside compiled code) and a
wall-time budget is checked. The kernel hands back a plain tuple, never a named one: numba boxes a named tuple by
calling Python (to unpickle its class) without checking the result, so a signal handler that raised there crashed
the process (issue #27: ``_PyObject_Call(NULL)``, exit 139).
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from ..jit import kernel
from .controller import after_failure, error_target, judge, starting_step, underflowed
from .events import event_function, isotropic_crossing, locate_event
from .rhs import EVALS, CONTROL_ITERATIONS, CONTROL_RESIDUAL, Norm, Work, error_norm, rhs
from .status import (STATUS_LIMIT, STATUS_MAX_STEPS, STATUS_OK, STATUS_PAUSED, STATUS_STIFF, STATUS_STOP,
                     STATUS_UNDERFLOW)
from .steppers import (DENSE_ROWS, FIXED_NEWTON_TOL, IMP_ETA, IMP_JACS, IMP_LUS, IMP_NTOL, IMP_SIZE, IMP_TARGET,
                       KIND_RADAU, NEWTON_FRACTION, SCRATCH_ROWS, STIFF_H_RHO, STIFF_RESET, UNCONTROLLED_FLOOR,
                       StepWork, after_accept, dense_at, prepare_dense, step, stiffness_ratio)

#: an output time less than this fraction of the output spacing before an event is the event's row (a stop placed on
#: an output time is located there to the accuracy of the solution, not exactly: no near-duplicate row)
EVENT_MERGE = 1e-3

#: the continuous solution of a segment, kept when there is room: per accepted step its start time t0 and size h
#: (from the segment's start), the time t1 up to which it holds (an event's step ends inside it) and the coefficient
#: rows Q of its continuous extension (gshlab.engine.steppers.prepare_dense); ``count[0]`` counts every accepted step,
#: those beyond the room included (zero room keeps none). An argument of the kernel, never handed back by it
Kept = namedtuple("Kept", ["t0", "h", "t1", "Q", "count"])

#: what the loop reports: the segment's status, the event index (stop condition or model limit, else −1), the output
#: rows written, accepted and rejected steps, the sum of accepted relative error estimates, the status of the last
#: failed evaluation, and the counters of the right-hand side and of the implicit stepper
LoopOutcome = namedtuple("LoopOutcome", ["status", "event", "n_out", "steps", "rejected", "error_sum", "last_fail",
                                         "rhs_evals", "control_iterations", "control_residual", "jacobians",
                                         "factorizations"])

#: right-hand-side evaluations one call of :func:`rk_segment` may start before it returns STATUS_PAUSED (0.65 µs
#: to a few µs each: a call returns to Python within some 10-100 ms)
EVALS_PER_CALL = 50_000

#: the loop's scalars, first in the float buffer: whether the segment has started, t, the next step h, the output
#: row, accepted and rejected steps, the summed error estimates, the last failed status, whether the last
#: proposal was rejected, the floor of the strain block of the error norm (from the segment's initial rate), and
#: the stiffness test's counts (accepted steps in a row held by stability, others since the last one); the state y
#: follows them (``Y_AT``), then f(y) and the workspaces
(L_STARTED, L_T, L_H, L_IOUT, L_STEPS, L_REJECTED, L_ERR, L_FAIL, L_JUST_REJECTED, L_STRAIN_FLOOR, L_STIFF_RUN,
 L_NONSTIFF_RUN) = range(12)
LOOP_SIZE = 12
Y_AT = LOOP_SIZE
#: the 6-vectors of the right-hand side's Work after its three 6 × 6 matrices (lam ... sigma_rate_size)
_WORK_VECTORS = 9


def buffer_sizes(s, ny, nq, implicit, kind=0):
    """(floats, integers, complexes) of the buffers of a segment with an s-stage tableau of ``kind``
    (gshlab.engine.steppers.KIND_*) on a state of size ny (nq model variables): the loop's scalars, y, f(y), the
    StepWork and the right-hand side's Work (gshlab.engine.steppers, gshlab.engine.rhs: the same arrays as their
    allocators make, :func:`_views`)."""
    nimp = ny if implicit else 1
    nm = ny - 6 if kind == KIND_RADAU else nimp  # a collocation method factors the state past the strain
    nc = nm if kind == KIND_RADAU else 1
    floats = LOOP_SIZE + 2 * ny
    floats += s * ny + 3 * ny + nimp * nimp + 2 * nm * nm + SCRATCH_ROWS * ny + IMP_SIZE + DENSE_ROWS * ny
    floats += 3 * 36 + _WORK_VECTORS * 6 + 2 * nq + 3
    return floats, nm + nc + 6, 2 * nc * nc + 2 * ny


@kernel
def _views(fbuf, ibuf, cbuf, s, ny, nq, implicit, kind):
    """(loop, y, fy, StepWork, Work) as views of the buffers, in the layout of :func:`buffer_sizes`."""
    nimp = ny if implicit else 1
    nm = ny - 6 if kind == KIND_RADAU else nimp
    nc = nm if kind == KIND_RADAU else 1
    loop = fbuf[0:LOOP_SIZE]
    y = fbuf[Y_AT:Y_AT + ny]
    o = Y_AT + ny
    fy = fbuf[o:o + ny]
    o += ny
    K = fbuf[o:o + s * ny].reshape((s, ny))
    o += s * ny
    y1 = fbuf[o:o + ny]
    err = fbuf[o + ny:o + 2 * ny]
    stage = fbuf[o + 2 * ny:o + 3 * ny]
    o += 3 * ny
    jac = fbuf[o:o + nimp * nimp].reshape((nimp, nimp))
    o += nimp * nimp
    M = fbuf[o:o + nm * nm].reshape((nm, nm))
    M_lu = fbuf[o + nm * nm:o + 2 * nm * nm].reshape((nm, nm))
    o += 2 * nm * nm
    scratch = fbuf[o:o + SCRATCH_ROWS * ny].reshape((SCRATCH_ROWS, ny))
    o += SCRATCH_ROWS * ny
    imp = fbuf[o:o + IMP_SIZE]
    o += IMP_SIZE
    dense = fbuf[o:o + DENSE_ROWS * ny].reshape((DENSE_ROWS, ny))
    o += DENSE_ROWS * ny
    n2 = nc * nc
    Mc = cbuf[0:n2].reshape((nc, nc))
    Mc_lu = cbuf[n2:2 * n2].reshape((nc, nc))
    cvec = cbuf[2 * n2:2 * n2 + 2 * ny].reshape((2, ny))
    sw = StepWork(K, y1, err, stage, jac, M, M_lu, ibuf[0:nm], scratch, imp, dense, Mc, Mc_lu, ibuf[nm:nm + nc],
                  cvec)
    H = fbuf[o:o + 36].reshape((6, 6))
    J = fbuf[o + 36:o + 72].reshape((6, 6))
    LU = fbuf[o + 72:o + 108].reshape((6, 6))
    o += 108
    v = o  # the 6-vectors
    o += _WORK_VECTORS * 6
    wi = nm + nc
    work = Work(H, J, LU, ibuf[wi:wi + 6], fbuf[v:v + 6], fbuf[v + 6:v + 12], fbuf[v + 12:v + 18],
                fbuf[v + 18:v + 24], fbuf[v + 24:v + 30], fbuf[v + 30:v + 36], fbuf[v + 36:v + 42],
                fbuf[v + 42:v + 48], fbuf[v + 48:v + 54], fbuf[o:o + nq], fbuf[o + nq:o + nq + 3],
                fbuf[o + nq + 3:o + 2 * nq + 3])
    return loop, y, fy, sw, work


@kernel
def _outcome(status, event, n_out, steps, rejected, error_sum, last_fail, work, sw):
    """The fields of a :data:`LoopOutcome`, as a plain tuple (module docstring: why not the named one)."""
    c = work.counters
    imp = sw.implicit
    return (status, event, n_out, steps, rejected, error_sum, last_fail, int(c[EVALS]),
            int(c[CONTROL_ITERATIONS]), c[CONTROL_RESIDUAL], int(imp[IMP_JACS]), int(imp[IMP_LUS]))


@kernel
def _emit(Y, Tout, iout, y, t):
    """Record the last accepted state (a run that fails keeps everything it reached); returns the row count."""
    if iout > 0 and Tout[iout - 1] >= t:
        return iout
    for k in range(y.size):
        Y[iout, k] = y[k]
    Tout[iout] = t
    return iout + 1


@kernel
def _keep(kept, t, h, t1, sw):
    """Keep the continuous extension of the accepted step t → t + h, valid up to t1, if there is room."""
    n = kept.count[0]
    if n < kept.t0.size:
        kept.t0[n] = t
        kept.h[n] = h
        kept.t1[n] = t1
        Q = sw.dense
        for r in range(Q.shape[0]):
            for k in range(Q.shape[1]):
                kept.Q[n, r, k] = Q[r, k]
    kept.count[0] = n + 1


@kernel
def _event_status(ev, index):
    return STATUS_STOP if index < ev.kind.size else STATUS_LIMIT


@kernel
def _strain_floor(floor_in, f0, T_seg):
    """The floor of the strain block: the strain starts from zero, so its error is measured against the increment
    the initial rate f0 would produce over the segment, not against a vanishing size."""
    dnorm = 0.0
    for k in range(6):
        dnorm += f0[k] * f0[k]
    return max(floor_in[0], math.sqrt(dnorm) * T_seg)


@kernel
def _norm(blk, floor_in, strain_floor):
    """The segment's :data:`Norm` (the strain block's floor from :func:`_strain_floor`)."""
    floor = floor_in.copy()
    floor[0] = strain_floor
    # Newton's convergence test measures every block, also those outside the error control (floor inf)
    nfloor = floor.copy()
    for bi in range(nfloor.size):
        if not math.isfinite(nfloor[bi]):
            nfloor[bi] = UNCONTROLLED_FLOOR
    return Norm(blk, floor, nfloor)


@kernel
def _fill(Y, Tout, iout, last, out_t, t0, h, t_end, tab, sw):
    """Rows iout, iout+1, ... (at most up to row ``last``, excluded) for the output times before t_end, from the
    continuous extension of the accepted step t0 → t0 + h. Returns the next row."""
    while iout < last and out_t[iout] < t_end:
        dense_at(tab, sw, (out_t[iout] - t0) / h, Y[iout])
        Tout[iout] = out_t[iout]
        iout += 1
    return iout


@kernel
def rk_segment(cp, ev, tab, ctl, blk, floor, y0, D, out_t, Y, Tout, fbuf, ibuf, cbuf, budget, kept):
    """Integrate one segment of the control ``cp`` with the tableau ``tab`` under the controller ``ctl``, for at
    most ``budget`` right-hand-side evaluations per call (then STATUS_PAUSED: call again to go on).

    ``ev``: the EventSpec; ``blk``, ``floor``: block starts and floors of the error norm; ``y0``: the segment's start;
    ``D``: warm start of the strain rate (updated to the last one); ``out_t``: output times from the segment start
    (the last is its end). Y[k], Tout[k] receive the output states and times; ``kept`` (:data:`Kept`) the accepted
    steps' continuous extensions, as far as it has room (its count goes on from one call to the next). ``fbuf``,
    ``ibuf``, ``cbuf``: the buffers of :func:`buffer_sizes`, zeros on the first call, carrying the segment from one
    call to the next.
    Returns the fields of a :data:`LoopOutcome` (the counters over the whole segment).

    With ``ctl.stiff_check`` > 0 (an explicit tableau whose last two stages are at c = 1) the accepted steps are
    watched for stiffness (steppers.stiffness_ratio: that many steps in a row held by stability, fewer than
    STIFF_RESET others between them); once it is found the call returns STATUS_STIFF with the rows so far and the
    last accepted state and its time in the buffers (as a pause leaves them): the caller goes on from there with a
    stiff method (gshlab.engine.integrators.auto)."""
    ny = y0.size
    s = tab.b.size
    loop, y, fy, sw, work = _views(fbuf, ibuf, cbuf, s, ny, ny - 7, tab.implicit, tab.kind)
    y_event = np.empty(ny)
    nout = out_t.size
    T_seg = ctl.segment_duration
    adaptive = ctl.adaptive
    if loop[L_STARTED] == 0.0:
        for k in range(ny):
            y[k] = y0[k]
        sw.implicit[IMP_ETA] = 1.0  # Newton's convergence-rate memory starts at 1 (gshlab.engine.steppers)
        # the start itself may already meet a stop condition or sit at a limit
        g0, i0 = event_function(cp, ev, y)
        if g0 >= 0.0:
            _emit(Y, Tout, 0, y, 0.0)
            return _outcome(_event_status(ev, i0), i0, 1, 0, 0, 0.0, 0, work, sw)
        st = rhs(cp, y, D, fy, work)
        if st != STATUS_OK:
            _emit(Y, Tout, 0, y, 0.0)
            return _outcome(st, -1, 1, 0, 0, 0.0, st, work, sw)
        strain_floor = _strain_floor(floor, fy, T_seg)
        norm = _norm(blk, floor, strain_floor)
        t = 0.0
        iout = 0
        steps = 0
        rejected = 0
        err_sum = 0.0
        last_fail = 0
        if adaptive:
            h = starting_step(cp, ctl, y, fy, D, work, norm, sw.stage, sw.y1, sw.err[0:6])
        else:
            h = T_seg / ctl.fixed_steps
        just_rejected = False
        stiff_run = 0
        nonstiff_run = 0
        loop[L_STARTED] = 1.0
        loop[L_STRAIN_FLOOR] = strain_floor
    else:  # resumed where the last call paused
        norm = _norm(blk, floor, loop[L_STRAIN_FLOOR])
        t = loop[L_T]
        h = loop[L_H]
        iout = int(loop[L_IOUT])
        steps = int(loop[L_STEPS])
        rejected = int(loop[L_REJECTED])
        err_sum = loop[L_ERR]
        last_fail = int(loop[L_FAIL])
        just_rejected = loop[L_JUST_REJECTED] != 0.0
        stiff_run = int(loop[L_STIFF_RUN])
        nonstiff_run = int(loop[L_NONSTIFF_RUN])
    evals_limit = work.counters[EVALS] + budget
    while True:
        if steps + rejected >= ctl.max_steps:
            return _outcome(STATUS_MAX_STEPS, -1, _emit(Y, Tout, iout, y, t), steps, rejected, err_sum, last_fail,
                            work, sw)
        if work.counters[EVALS] >= evals_limit:
            loop[L_T] = t
            loop[L_H] = h
            loop[L_IOUT] = iout
            loop[L_STEPS] = steps
            loop[L_REJECTED] = rejected
            loop[L_ERR] = err_sum
            loop[L_FAIL] = last_fail
            loop[L_JUST_REJECTED] = 1.0 if just_rejected else 0.0
            loop[L_STIFF_RUN] = stiff_run
            loop[L_NONSTIFF_RUN] = nonstiff_run
            return _outcome(STATUS_PAUSED, -1, iout, steps, rejected, err_sum, last_fail, work, sw)
        # the last step lands on the segment's end exactly; fixed steps are T_seg/n each
        if adaptive:
            landing = h >= T_seg - t or t + h >= T_seg
            h_try = T_seg - t if landing else h
        else:
            landing = steps + 1 >= ctl.fixed_steps
            h_try = (T_seg if landing else T_seg * (steps + 1) / ctl.fixed_steps) - t
        target = error_target(ctl, h_try)
        if tab.implicit:
            # Newton to a fraction of the local error target
            sw.implicit[IMP_NTOL] = NEWTON_FRACTION * target if adaptive else FIXED_NEWTON_TOL
            sw.implicit[IMP_TARGET] = target if adaptive else 0.0
        y1, y_err, st = step(cp, tab, y, fy, h_try, D, sw, work, norm)
        if st == STATUS_OK:
            r = error_norm(y_err, y, y1, norm.blocks, norm.floor)
            accepted, h_next = judge(ctl, r, target, h_try, just_rejected)
        else:  # the step could not be evaluated: shorter (a fixed step has no shorter one)
            last_fail = st
            r = 0.0
            accepted, h_next = False, after_failure(h_try)
        if not accepted:
            rejected += 1
            just_rejected = True
            h = h_next
            if not adaptive or underflowed(ctl, h):
                return _outcome(STATUS_UNDERFLOW, -1, _emit(Y, Tout, iout, y, t), steps, rejected, err_sum,
                                last_fail, work, sw)
            continue
        # an adaptive step across an isotropic stress ends there (a kink of rate forms that depend on the Lode
        # angle, which the error estimate and the continuous extension cannot see): recomputed to it
        if adaptive:
            to_isotropic, searched = isotropic_crossing(cp, ev, tab, y, fy, h_try, D, sw, work, norm, y_event)
        else:
            to_isotropic, searched = 1.0, False
        if searched:
            h_try *= to_isotropic
            landing = landing and to_isotropic == 1.0
            y1, y_err, st = step(cp, tab, y, fy, h_try, D, sw, work, norm)
            if st != STATUS_OK:  # the root search ended on a step that cannot be evaluated: shorter
                last_fail = st
                rejected += 1
                just_rejected = True
                h = after_failure(h_try)
                continue
            r = error_norm(y_err, y, y1, norm.blocks, norm.floor)
        steps += 1
        t_end = T_seg if landing else t + h_try
        prepare_dense(tab, y, y1, fy, h_try, sw)
        # a stop condition or limit inside the step: the rows before it from the step's extension, then the
        # located state itself
        g1, i1 = event_function(cp, ev, y1)
        if g1 >= 0.0:
            theta, i_ev = locate_event(cp, ev, tab, y, fy, h_try, g1, i1, D, sw, work, norm, y_event)
            err_sum += r * theta
            t_event = t + theta * h_try
            _keep(kept, t, h_try, t_event, sw)
            iout = _fill(Y, Tout, iout, nout - 1, out_t, t, h_try, t_event - EVENT_MERGE * T_seg / nout, tab, sw)
            for k in range(ny):
                Y[iout, k] = y_event[k]
            Tout[iout] = t_event
            return _outcome(_event_status(ev, i_ev), i_ev, iout + 1, steps, rejected, err_sum, last_fail, work, sw)
        err_sum += r
        _keep(kept, t, h_try, t_end, sw)
        iout = _fill(Y, Tout, iout, nout - 1, out_t, t, h_try, t_end, tab, sw)
        if ctl.stiff_check > 0:
            if stiffness_ratio(tab, sw, y, y1, norm) > STIFF_H_RHO:
                stiff_run += 1
                nonstiff_run = 0
            else:
                nonstiff_run += 1
                if nonstiff_run >= STIFF_RESET:
                    stiff_run = 0
        t = t_end
        for k in range(ny):
            y[k] = y1[k]
        after_accept(tab, sw, to_isotropic < 1.0)
        if tab.fsal:
            for k in range(ny):
                fy[k] = sw.K[s - 1, k]
        else:
            st = rhs(cp, y, D, fy, work)
            if st != STATUS_OK:
                return _outcome(STATUS_UNDERFLOW, -1, _emit(Y, Tout, iout, y, t), steps, rejected, err_sum, st,
                                work, sw)
        if landing:
            break
        just_rejected = False
        h = h_next
        if ctl.stiff_check > 0 and stiff_run >= ctl.stiff_check:
            # stiff: the caller goes on from this accepted state with its stiff method
            loop[L_T] = t
            return _outcome(STATUS_STIFF, -1, iout, steps, rejected, err_sum, last_fail, work, sw)
    # the segment's end is the last output row, a real step
    for k in range(ny):
        Y[nout - 1, k] = y[k]
    Tout[nout - 1] = out_t[nout - 1]
    return _outcome(STATUS_OK, -1, nout, steps, rejected, err_sum, last_fail, work, sw)
