"""The integrator interface.

An integrator advances the engine state y = [ε (6), e, q] over one segment, in which the control is fixed and the
right-hand side is smooth (segment boundaries and reversals are kinks: the driver integrates between them). It
returns the state at the segment's output times, stopping early where a stop condition or a model limit is met.

Every step produces a proposal and an error estimate; only the step-size controller decides whether to accept it, and
a rejected step leaves the state untouched (a step never writes into y before it is accepted).
``tol`` is the target relative accuracy of the path: a step is accepted when its relative local error estimate is at
most ``tol·h/T`` (error per unit step, T the duration of the whole path), so the estimates summed over the run — the
reported ``error_estimate`` — stay below ``tol``. A method whose estimate belongs to a solution one order below the
one it propagates (Richardson-extrapolated Euler) controls per step instead (``error_per_step``): its propagated
error is then already of the size of tol, and per-unit-step control would only multiply its cost.
Relative errors are taken blockwise (strain, void ratio, each model variable) against the block's size plus a floor;
the floor of the strain block, which starts from zero, is the increment the segment's initial rate would give.

Output points do not steer the steps: the adaptive methods step as their controller decides, the fixed-step ones
take ``steps`` equal steps per segment (the segment's ``steps``, else :meth:`Integrator.default_steps` from tol),
and the rows between the steps come from each step's continuous extension (declared dense-output coefficients, else
the cubic Hermite interpolant or, for the two second-order methods without f(y1) among their stages, the quadratic;
gshlab.engine.steppers). The segment's end and the state at an event are real steps.

Runge-Kutta methods are plain data (a Butcher tableau with an embedded estimate) run by one compiled kernel,
:func:`gshlab.engine.segment.rk_segment`: explicit ones (:class:`ExplicitRK`) and singly diagonally implicit ones
(:class:`ImplicitRK`, SDIRK), whose stages are solved by a simplified Newton iteration on the full state with a
finite-difference Jacobian of the engine's right-hand side. Other integrators (the scipy baselines) implement
``integrate_segment`` themselves over :meth:`gshlab.engine.driver.Problem.rhs`.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..status import STATUS_PAUSED, STATUS_STIFF, STATUS_TIME_BUDGET


@dataclass
class SegmentOutcome:
    """What an integrator returns for one segment."""

    t: np.ndarray  # output times reached (relative to segment start)
    y: np.ndarray  # (n, ny) states at those times
    status: int  # see gshlab.engine.status
    event: int  # index of the stop condition (status STOP) or model limit (status LIMIT), else -1
    steps: int
    rejected: int
    rhs_evals: int
    error_estimate: float  # sum of accepted relative local error estimates
    control_iterations: int  # largest number of control iterations in one rhs evaluation
    control_residual: float  # largest relative residual of the mixed-control equations
    D: np.ndarray = field(default_factory=lambda: np.zeros(6))  # last strain rate (warm start of the next segment)
    last_fail: int = 0  # status of the last failed rhs evaluation (why a step was rejected for failure)
    jacobians: int = 0  # implicit methods: Jacobians evaluated (their rhs evaluations are in rhs_evals)
    factorizations: int = 0  # implicit methods: LU factorisations of the iteration matrix
    switched: float = -1.0  # --integrator auto: when (from the segment's start) it went on with the stiff method
    #: the segment's continuous solution: a list of pieces (gshlab.engine.solution, times from the segment's start)
    #: when the problem asked for it (``problem.keep_solution``) and the integrator keeps one; None otherwise
    solution: list | None = None


MAX_DEFAULT_STEPS = 100_000  # fixed-step methods: cap of the steps derived from tol (give steps= to go further)
#: fixed-step methods: steps per segment when none are given, N = ⌈DEFAULT_STEPS_FACTOR · tol^(−1/order)⌉. A rule of
#: thumb (no error control): measured on the drained triaxials to 20 % (vw, kolymbas, GSH), RK4 with it stays
#: within tol from 1e-3 to 1e-7 (with 1 · tol^(−1/4) it missed by up to 10⁴)
DEFAULT_STEPS_FACTOR = 10.0


class Integrator:
    """Base class. Subclasses set the attributes and implement ``integrate_segment``."""

    name: str
    order: int  # order of the propagated solution
    est_order: int  # order q of the solution whose local error is estimated (error ∝ h^(q+1))
    adaptive: bool
    implicit: bool = False
    error_per_step: bool = False  # control tol per step instead of per unit step (see the module docstring)
    #: its steps run in a kernel that stops at ``problem.max_steps``: a segment can be tried interpreted within a
    #: step budget and redone compiled (gshlab.engine.driver.integrate)
    step_budget: bool = False
    description: str = ""

    def integrate_segment(self, problem, y0: np.ndarray, out_t: np.ndarray, tol: float, total_duration: float,
                          steps: int | None, D0: np.ndarray) -> SegmentOutcome:
        raise NotImplementedError

    def prepare(self, problem, y0: np.ndarray, out_t: np.ndarray, tol: float, total_duration: float,
                steps: int | None, D0: np.ndarray) -> None:
        """Load what :meth:`integrate_segment` runs on — compile or load its kernels for these argument types,
        import its libraries — so that the timed integration does not pay for it (the driver books the time
        separately). Cheap once done."""

    def estimate_tolerance(self, tol: float) -> float:
        """The tolerance the step-size controller holds the method's local error estimates to, for a target
        relative accuracy ``tol`` of the path: tol itself, unless the estimate belongs to a solution of much lower
        order than the one propagated (gshlab.engine.integrators.radau5)."""
        return tol

    def default_steps(self, tol: float) -> int:
        """Fixed-step methods: steps per segment when none are given, from the order (DEFAULT_STEPS_FACTOR); the
        output points do not enter (rows come from the continuous extension)."""
        return int(min(math.ceil(DEFAULT_STEPS_FACTOR * tol ** (-1.0 / self.order)), MAX_DEFAULT_STEPS))


class RungeKutta(Integrator):
    """A Runge-Kutta pair given by its Butcher tableau with an embedded estimate, run by the compiled segment loop.
    First-same-as-last is detected from the tableau; subclasses check its shape and say which stepper runs them
    (``kind``: gshlab.engine.steppers.KIND_*) with what constants (:meth:`kernel_constants`)."""

    kind = 0  # KIND_EXPLICIT

    step_budget = True

    def __init__(self, name, order, est_order, adaptive, c, A, b, b_hat, description="", error_per_step=False,
                 dense=None, dense_order=None):
        self.name = name
        self.error_per_step = error_per_step
        self.order = order
        self.est_order = est_order
        self.adaptive = adaptive
        self.c = np.ascontiguousarray(c, float)
        self.A = np.ascontiguousarray(A, float)
        self.b = np.ascontiguousarray(b, float)
        self.b_hat = np.ascontiguousarray(b_hat, float)
        self.description = description
        s = len(self.c)
        assert self.A.shape == (s, s) and len(self.b) == s and len(self.b_hat) == s
        assert np.allclose(self.A.sum(axis=1), self.c), "row sums of A must equal c"
        self.check_tableau()
        self.fsal = bool(self.c[-1] == 1.0 and np.allclose(self.A[-1], self.b))
        # the continuous extension (gshlab.engine.steppers): declared coefficients d with their order, else the
        # cubic Hermite interpolant (third order; needs f(y1), the last stage of a FSAL tableau) or the quadratic
        self.dense = np.zeros(s) if dense is None else np.ascontiguousarray(dense, float)
        assert len(self.dense) == s and (dense is None) == (dense_order is None), "d needs its order"
        assert dense is None or self.fsal, "dense-output coefficients extend the Hermite interpolant (FSAL only)"
        self.dense_order = dense_order if dense is not None else (3 if self.fsal else 2)
        self._tableau = None
        self._sizes: dict = {}  # the segment buffers' sizes by (stages, state size, implicit)

    def check_tableau(self) -> None:
        raise NotImplementedError

    def kernel_constants(self) -> np.ndarray:
        """The constants of the method's stepper beyond the tableau (Tableau.collocation; none: one zero)."""
        return np.zeros(1)

    @property
    def tableau(self):
        """The method as the kernels see it (gshlab.engine.steppers.Tableau; made on first use: the kernel modules
        import numba, listing the integrators does not)."""
        if self._tableau is None:
            from ..steppers import Tableau

            self._tableau = Tableau(self.A, self.b, self.b_hat, self.implicit, self.fsal, self.dense, self.kind,
                                    self.kernel_constants())
        return self._tableau

    def _kernel_args(self, problem, y0, out_t, tol, total_duration, steps, D, Y, T, stiff_steps=0) -> tuple:
        """The arguments of gshlab.engine.segment.rk_segment; D (the strain-rate warm start), Y and T (output rows
        and times) are the caller's. The buffers that carry the segment from one call to the next are made here, and
        the room for its continuous solution where the problem keeps it (:func:`_room`).
        ``stiff_steps``: watch the steps for stiffness, that many in a row held by stability (0: do not)."""
        from ..controller import make_controller
        from ..segment import EVALS_PER_CALL, buffer_sizes

        out_t = np.ascontiguousarray(out_t, float)
        y0 = np.ascontiguousarray(y0, float)
        ctl = make_controller(self, tol, total_duration, out_t[-1], 0 if self.adaptive else steps, problem.max_steps,
                              stiff_check=stiff_steps)
        tab = self.tableau
        key = (tab.b.size, y0.size, tab.implicit)
        sizes = self._sizes.get(key)
        if sizes is None:
            sizes = self._sizes[key] = buffer_sizes(*key[:2], y0.size - 7, key[2], self.kind)
        kept = _room(None, y0.size, EVALS_PER_CALL if getattr(problem, "keep_solution", False) else -1)
        return (problem.control, problem.events, tab, ctl, problem.blk, problem.floor, y0, D, out_t, Y, T,
                np.zeros(sizes[0]), np.zeros(sizes[1], dtype=np.int64), np.zeros(sizes[2], dtype=np.complex128),
                EVALS_PER_CALL, kept)

    @staticmethod
    def _buffers(out_t, y0, D0):
        """D, and the rows Y and times T of the outputs (one spare row: the last accepted state of a run that
        fails)."""
        n = len(out_t)
        return np.array(D0, dtype=float), np.zeros((n + 1, len(y0))), np.zeros(n + 1)

    def prepare(self, problem, y0, out_t, tol, total_duration, steps, D0):
        from ...jit import compile_for, is_compiled
        from ..segment import rk_segment

        if not is_compiled(rk_segment):
            D, Y, T = self._buffers(out_t, y0, D0)
            compile_for(rk_segment, self._kernel_args(problem, y0, out_t, tol, total_duration, steps, D, Y, T))

    def integrate_segment(self, problem, y0, out_t, tol, total_duration, steps, D0, stiff=None, stiff_steps=0):
        """The segment in bounded kernel calls (gshlab.engine.segment: a signal is acted on between them); past the
        problem's deadline, the rows so far and the last accepted state, with STATUS_TIME_BUDGET. With ``stiff``
        (auto): where ``stiff_steps`` steps in a row are held by stability the rest of the segment, from the last
        accepted state, with that method (``switched``: when). A problem that keeps its solution gets the accepted
        steps' continuous extensions (``solution``; its room grows between calls, :func:`_room`)."""
        from ..segment import L_T, Y_AT, LoopOutcome, rk_segment

        D, Y, T = self._buffers(out_t, y0, D0)
        args = self._kernel_args(problem, y0, out_t, tol, total_duration, steps, D, Y, T,
                                 stiff_steps if stiff is not None else 0)
        while True:
            out = LoopOutcome(*rk_segment(*args))
            if out.status == STATUS_STIFF:
                fbuf = args[11]
                return self._go_on_stiff(out, Y, T, fbuf[Y_AT:Y_AT + len(y0)].copy(), float(fbuf[L_T]), stiff,
                                         problem, np.asarray(out_t, float), tol, total_duration, steps, D,
                                         self._pieces(args[-1]))
            if out.status != STATUS_PAUSED:
                n_out, status = out.n_out, out.status
                break
            if problem.deadline is not None and time.monotonic() > problem.deadline:
                fbuf = args[11]  # the loop's scalars, then the state (gshlab.engine.segment)
                n_out = _emit_last(Y, T, out.n_out, fbuf[Y_AT:Y_AT + len(y0)], fbuf[L_T])
                status = STATUS_TIME_BUDGET
                break
            args = args[:-1] + (_room(args[-1], len(y0), args[-2]),)
        return SegmentOutcome(t=T[:n_out].copy(), y=Y[:n_out].copy(), status=int(status),
                              event=int(out.event), steps=int(out.steps), rejected=int(out.rejected),
                              rhs_evals=int(out.rhs_evals), error_estimate=float(out.error_sum),
                              control_iterations=int(out.control_iterations),
                              control_residual=float(out.control_residual), D=D, last_fail=int(out.last_fail),
                              jacobians=int(out.jacobians), factorizations=int(out.factorizations),
                              solution=self._pieces(args[-1]))

    def _pieces(self, kept):
        """The kept steps as a list of pieces of the continuous solution (None: none kept; gshlab.engine.solution)."""
        from ..solution import StepPieces

        n = int(kept.count[0])
        if not len(kept.t0) or n > len(kept.t0):  # none asked for, or more steps than KEPT_STEPS_MAX
            return None
        if not n:
            return []
        return [StepPieces(kept.t0[:n], kept.h[:n], kept.t1[:n], kept.Q[:n], self.fsal, self.dense_nodes())]

    def dense_nodes(self):
        """A collocation method's nodes and quartic of its continuous extension (gshlab.engine.solution.StepPieces);
        None: the extension is the Hermite or quadratic form."""
        return None

    @staticmethod
    def _go_on_stiff(out, Y, T, y_s, t_s, stiff, problem, out_t, tol, total_duration, steps, D,
                     head) -> SegmentOutcome:
        """The rows ``out.n_out`` so far, then the rest of the segment from y_s at t_s with the stiff method (its
        output times shifted to start there): one outcome, its counters summed; its solution ``head`` (the pieces so
        far, or None) and the stiff method's."""
        from ..solution import shifted

        n = out.n_out
        rest = stiff.integrate_segment(problem, y_s, out_t[n:] - t_s, tol, total_duration, steps, D)
        solution = None if head is None or rest.solution is None else head + [shifted(p, t_s) for p in rest.solution]
        return SegmentOutcome(t=np.concatenate([T[:n], rest.t + t_s]), y=np.concatenate([Y[:n], rest.y]),
                              status=rest.status, event=rest.event, steps=int(out.steps) + rest.steps,
                              rejected=int(out.rejected) + rest.rejected,
                              rhs_evals=int(out.rhs_evals) + rest.rhs_evals,
                              error_estimate=float(out.error_sum) + rest.error_estimate,
                              control_iterations=max(int(out.control_iterations), rest.control_iterations),
                              control_residual=max(float(out.control_residual), rest.control_residual), D=rest.D,
                              last_fail=rest.last_fail, jacobians=rest.jacobians, factorizations=rest.factorizations,
                              switched=t_s, solution=solution)


#: the most steps of one segment whose continuous extensions are kept (~0.8 GB at 19 state variables): a segment
#: that takes more keeps none, and its numbers are read off the rows (``metrics_located`` false in the JSON)
KEPT_STEPS_MAX = 1 << 20


def _room(kept, ny: int, budget: int):
    """Room for the continuous extensions of the steps the next kernel call may accept (gshlab.engine.segment.Kept):
    ``kept`` (None: a new one) with room for ``budget`` + 1 steps beyond those it holds — a call starts at most
    ``budget`` evaluations and every accepted step takes one at least —, up to KEPT_STEPS_MAX steps (then the kernel
    only counts them). np.empty: memory is taken only as steps are written. ``budget`` < 0: no room (the solution
    is not kept)."""
    from ..segment import Kept
    from ..steppers import DENSE_ROWS

    n = 0 if kept is None else int(kept.count[0])
    if kept is not None and (not len(kept.t0) or len(kept.t0) - n > budget or len(kept.t0) >= KEPT_STEPS_MAX):
        return kept
    room = 0 if budget < 0 else min(max(n + budget + 1, 2 * n), KEPT_STEPS_MAX)
    new = Kept(np.empty(room), np.empty(room), np.empty(room), np.empty((room, DENSE_ROWS, ny)),
               np.array([n], dtype=np.int64))
    if n:
        for a, b in zip(new[:4], kept[:4]):
            a[:n] = b[:n]
    return new


def _emit_last(Y, T, n_out: int, y, t: float) -> int:
    """After the rows ``n_out`` of a paused segment, the last accepted state (y at t) as one more row (unless the
    last row is already at t): the row count. What the kernel's own stops keep (gshlab.engine.segment._emit)."""
    if n_out > 0 and T[n_out - 1] >= t:
        return n_out
    Y[n_out] = y
    T[n_out] = t
    return n_out + 1


class ExplicitRK(RungeKutta):
    """An explicit pair: strictly lower-triangular A."""

    def check_tableau(self) -> None:
        assert np.allclose(np.tril(self.A, -1), self.A), "explicit tableau must be strictly lower triangular"


class ImplicitRK(RungeKutta):
    """A singly diagonally implicit Runge-Kutta pair (SDIRK: lower-triangular A with one diagonal value γ > 0).

    Each stage Z_i = y + h Σ_{j<i} a_ij K_j + hγ f(Z_i) is solved by simplified Newton with M = I − hγJ (J by forward
    differences of the right-hand side, reused over steps while Newton contracts fast; M refactored when h changes),
    iterated to 1/200 of the step's local error target (to 1e-12 relative with fixed steps). The embedded estimate
    h Σ (b − b̂)_i K_i is filtered through M⁻¹, which keeps it meaningful on stiff components. Stiffly accurate
    tableaus (last row of A = b) make the last stage the new state and its derivative the next step's f(y).
    """

    implicit = True
    kind = 1  # KIND_SDIRK

    def check_tableau(self) -> None:
        assert np.allclose(np.tril(self.A), self.A), "SDIRK tableau must be lower triangular"
        gamma = self.A[0, 0]
        assert gamma > 0.0 and np.allclose(np.diag(self.A), gamma), "SDIRK tableau needs one diagonal value γ > 0"
        self.gamma = float(gamma)
