"""The step-size controller: the first step, the error target of a step, whether a proposal is accepted, the next
step size.

A step of size h is accepted when its relative local error estimate r (:func:`gshlab.engine.rhs.error_norm`) is at
most ``tol·h/T`` (error per unit step, T the duration of the whole path: the summed estimates stay below tol), or
``tol`` for methods that control per step. The next step is h·SAFETY·(target/r)^(1/q) (q the estimate's order, one
more per step) within [MIN_FACTOR, MAX_FACTOR], and does not grow right after a rejection. Steps shorter than
RESCUE_STEP of the segment are accepted at error ≤ tol: a weakly singular right-hand side (the intergranular strain's
ρ^β_r at h = 0, β_r < 1, gives local errors ∝ h^1.5 whatever the method) would otherwise drive the per-unit-step
criterion below any reachable step size. Fixed-step methods take ``fixed_steps`` equal steps over the segment and
accept every step that evaluates.

The first step of a segment follows Hairer, Nørsett & Wanner I, §II.4 ("starting step size"): from the sizes of
y0, f0 and of f at the end of a trial Euler step (one extra evaluation), measured in the block-relative norm and in
units of the segment's duration, so that the start does not depend on the time scale of the path.
"""
from __future__ import annotations

from collections import namedtuple

from ..jit import kernel
from .rhs import error_norm, rhs
from .status import STATUS_OK

#: one segment's step-size control: ``adaptive`` (else ``fixed_steps`` equal steps over the segment), ``per_step``
#: (tol per step instead of per unit step), the controller ``exponent`` 1/q, ``tol``, the durations of the path and
#: the segment, the floor of the error target (``target_floor``, > 0 for implicit methods), the step budget
#: ``max_steps`` (accepted + rejected) and ``stiff_check``: the number of accepted steps in a row held by stability
#: after which an explicit method goes on with the stiff method the segment loop is given (0: it does not look;
#: ``--integrator auto``, gshlab.engine.segment)
Controller = namedtuple("Controller", ["adaptive", "per_step", "exponent", "tol", "total_duration",
                                       "segment_duration", "target_floor", "fixed_steps", "max_steps", "stiff_check"])

SAFETY = 0.9  # fraction of the step the error model predicts
MIN_FACTOR = 0.2  # the step shrinks at most to this fraction per proposal
MAX_FACTOR = 5.0  # and grows at most by this factor per accepted step
FAILED_STEP_FACTOR = 0.25  # a step whose right-hand side could not be evaluated is retried this much shorter
MIN_STEP = 1e-13  # fraction of the segment below which the step size has underflowed
RESCUE_STEP = 1e-6  # fraction of the segment below which a step is accepted at error ≤ tol (module docstring)
#: smallest local error target of an implicit step: the stage derivatives K_i = (Z_i − ...)/(hγ) carry the Newton
#: residual of Z_i amplified by Σ|b − b̂|/γ ≈ 8 (SDIRK4) into the estimate, which therefore cannot resolve less
IMPLICIT_TOL_FLOOR = 2e-14
START_FRACTION = 0.01  # Hairer's starting heuristic: a step that changes y by 1 %, an error of 1 % of the target
START_MIN = 1e-6  # the first step when the sizes give nothing to go by (fraction of the segment)
START_GROWTH = 100.0  # the first step is at most this multiple of the trial Euler step


def make_controller(integ, tol: float, total_duration: float, segment_duration: float, fixed_steps: int,
                    max_steps: int, stiff_check: int = 0) -> Controller:
    """The :data:`Controller` of ``integ`` (a RungeKutta integrator) for one segment (``fixed_steps``: 0 when
    adaptive)."""
    q = float(integ.est_order)
    exponent = 1.0 / (q + 1.0) if integ.error_per_step else 1.0 / q
    return Controller(bool(integ.adaptive), bool(integ.error_per_step), exponent,
                      float(integ.estimate_tolerance(tol)), float(total_duration),
                      float(segment_duration), IMPLICIT_TOL_FLOOR if integ.implicit else 0.0, int(fixed_steps),
                      int(max_steps), int(stiff_check))


@kernel
def starting_step(cp, ctl, y0, f0, D, work, norm, y_trial, f_trial, D_trial):
    """The first step of an adaptive segment from y0 (f0 = f(y0)): Hairer's algorithm (module docstring) in units
    of the segment duration T. With d0 = |y0|, d1 = T|f0| (block-relative norms), the trial Euler step is
    h0 = 0.01 d0/d1 of the segment; d2 = T|f(y0 + h0 T f0) − f0|/h0 estimates the second derivative, and the step
    is min(100 h0, (0.01 a/max(d1, d2))^e, 1)·T with e the controller's exponent and a the error target of a step
    as long as the segment."""
    T = ctl.segment_duration
    blk, floor = norm.blocks, norm.floor
    d0 = error_norm(y0, y0, y0, blk, floor)
    d1 = T * error_norm(f0, y0, y0, blk, floor)
    h0 = START_FRACTION * d0 / d1 if d0 >= 1e-5 and d1 >= 1e-5 else START_MIN
    h0 = min(h0, 1.0)
    for k in range(y0.size):
        y_trial[k] = y0[k] + h0 * T * f0[k]
    for i in range(6):
        D_trial[i] = D[i]
    if rhs(cp, y_trial, D_trial, f_trial, work) != STATUS_OK:
        return h0 * T  # f cannot be evaluated there: start with the trial step, the controller goes on from it
    for k in range(y0.size):
        f_trial[k] -= f0[k]
    d2 = T * error_norm(f_trial, y0, y0, blk, floor) / h0
    a = ctl.tol if ctl.per_step else ctl.tol * T / ctl.total_duration
    dmax = max(d1, d2)
    h1 = (START_FRACTION * a / dmax) ** ctl.exponent if dmax > 1e-15 else max(START_MIN, 1e-3 * h0)
    return min(START_GROWTH * h0, h1, 1.0) * T


@kernel
def error_target(ctl, h):
    """The largest relative local error a step of size h may have."""
    target = ctl.tol if ctl.per_step else ctl.tol * h / ctl.total_duration
    if h < RESCUE_STEP * ctl.segment_duration:
        target = max(target, ctl.tol)
    return max(target, ctl.target_floor)


@kernel
def judge(ctl, r, target, h, just_rejected):
    """Accept or reject a proposal of size h with relative error r: returns (accepted, next step size)."""
    if not ctl.adaptive:
        return True, h
    fac = MAX_FACTOR if r == 0.0 else min(MAX_FACTOR, max(MIN_FACTOR, SAFETY * (target / r) ** ctl.exponent))
    if r > target:
        return False, h * fac
    if just_rejected:
        fac = min(fac, 1.0)  # no growth right after a rejection (Hairer & Wanner's safeguard)
    return True, h * fac


@kernel
def after_failure(h_try):
    """The step to retry with after a proposal whose evaluation failed."""
    return FAILED_STEP_FACTOR * h_try


@kernel
def underflowed(ctl, h):
    """Whether the step size has fallen below its floor (a numerical failure)."""
    return h < MIN_STEP * ctl.segment_duration
