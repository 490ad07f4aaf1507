"""scipy's ``solve_ivp`` methods as baselines: ``scipy-RK45``, ``scipy-DOP853``, ``scipy-Radau``, ``scipy-BDF``,
``scipy-LSODA``.

Each segment is one ``solve_ivp`` call over :meth:`gshlab.engine.driver.Problem.rhs` (the same compiled right-hand
side as every other integrator, called from Python once per evaluation), with output at the segment's output times
(``t_eval``) and stop conditions and model limits located by ``solve_ivp``'s event machinery on the kernel
:func:`~gshlab.engine.events.event_function` (terminal, rising through zero).

What ``tol`` means here. scipy accepts a step when its local error estimate satisfies
``rms(err_i / (atol_i + rtol·|y_i|)) ≤ 1``, with ``rtol = tol`` and ``atol_i = tol·floor_i``, where floor_i is the
engine's block floor (for the strain block the increment the segment's initial rate gives over the segment, as in
the engine's own error norm). That is a bound on the error *per step*, componentwise and RMS-averaged; the engine's
own adaptive methods bound the error per unit step blockwise, so that the summed estimates stay below ``tol``. The
same ``tol`` therefore buys a somewhat different global accuracy — the benchmark measures it.

What is reported. ``steps``: accepted steps (counted by a thin subclass of the scipy solver); ``rejected``: 0 (scipy
does not expose its rejections); ``rhs_evals``: every call of the right-hand side, including those of scipy's
finite-difference Jacobians (counted here, not taken from scipy; for the implicit methods the Jacobian is the
engine's forward difference, handed to scipy as ``jac``); ``error_estimate``: **nominal** — ``steps·tol``,
the per-step tolerance summed over the accepted steps. scipy does not expose its local error estimates, so this is a
bound the controller enforced per step, not a measured estimate. ``jacobians``: scipy's ``njev``.

A right-hand side that cannot be evaluated (the control has no solution at a trial state) returns NaN, which makes
scipy reject the step and retry a smaller one, as the engine's own controllers do; if scipy gives up, the segment
ends with STATUS_UNDERFLOW and the last failing status.
"""
from __future__ import annotations

import numpy as np

from ..status import STATUS_LIMIT, STATUS_NONFINITE, STATUS_OK, STATUS_STOP, STATUS_UNDERFLOW
from .base import Integrator, SegmentOutcome


class ScipyIVP(Integrator):
    """One ``solve_ivp`` method. ``order`` is the order of the propagated solution (the largest order for the
    variable-order methods BDF and LSODA)."""

    adaptive = True

    def __init__(self, name: str, method: str, order: int, est_order: int, implicit: bool, description: str):
        self.name = name
        self.method = method
        self.order = order
        self.est_order = est_order
        self.implicit = implicit
        self.description = description
        self._solver_class = None

    def solver_class(self):
        """The scipy solver class, subclassed once to count accepted steps and keep the last accepted state."""
        if self._solver_class is None:
            import scipy.integrate

            base = getattr(scipy.integrate, self.method)

            class Counted(base):
                def __init__(self, fun, t0, y0, t_bound, tracker=None, **kw):
                    super().__init__(fun, t0, y0, t_bound, **kw)
                    self.tracker = tracker

                def _step_impl(self):
                    ok, msg = super()._step_impl()
                    if ok and self.tracker is not None:
                        self.tracker.accept(self.t, self.y)
                    return ok, msg

            Counted.__name__ = f"Counted{self.method}"
            self._solver_class = Counted
        return self._solver_class

    def prepare(self, problem, y0, out_t, tol, total_duration, steps, D0):
        import scipy.integrate  # noqa: F401  (first import: part of the first run's load time, not of its seconds)

        from ...jit import compile_for, is_compiled
        from ..events import event_function
        from ..rhs import rhs

        y0 = np.ascontiguousarray(y0, float)
        if not is_compiled(rhs):
            compile_for(rhs, (problem.control, y0, np.zeros(6), np.empty_like(y0), problem.work))
        if not is_compiled(event_function):
            compile_for(event_function, (problem.control, problem.events, y0))

    def integrate_segment(self, problem, y0, out_t, tol, total_duration, steps, D0) -> SegmentOutcome:
        from scipy.integrate import solve_ivp

        y0 = np.ascontiguousarray(y0, float)
        D = np.array(D0, dtype=float)
        counters = problem.work.counters
        keep = bool(getattr(problem, "keep_solution", False))
        tracker = _Tracker(y0)
        g0, i0 = problem.event(y0)
        if g0 >= 0.0:
            return self._outcome(np.zeros(1), y0[None, :], STATUS_STOP if i0 < len(problem.segment.stops)
                                 else STATUS_LIMIT, i0, tracker, counters, D, 0, 0.0)
        st, f0 = problem.rhs(y0, D)
        if st != STATUS_OK:
            return self._outcome(np.zeros(1), y0[None, :], st, -1, tracker, counters, D, st, 0.0)
        T_seg = float(out_t[-1])
        floor = problem.floor.copy()
        floor[0] = max(floor[0], float(np.linalg.norm(f0[:6])) * T_seg)
        atol = np.empty_like(y0)
        blocks = [slice(problem.blk[b], problem.blk[b + 1]) for b in range(len(problem.blk) - 1)]
        for b, sl in enumerate(blocks):
            # a block outside the engine's error control (floor inf) stays outside scipy's too
            atol[sl] = tol * floor[b] if np.isfinite(floor[b]) else 1e300

        def fun(t, y):
            s, dy = problem.rhs(y, D)
            if s != STATUS_OK:
                tracker.last_fail = s
                return np.full(len(y), np.nan)
            return dy

        def event(t, y):
            return problem.event(y)[0]

        event.terminal = True
        event.direction = 1.0
        options = {}
        if self.implicit:
            options["jac"] = _forward_jacobian(fun, blocks, floor)
        try:
            sol = solve_ivp(fun, (0.0, T_seg), y0, method=self.solver_class(), t_eval=out_t, events=event,
                            rtol=tol, atol=atol, tracker=tracker, dense_output=keep, **options)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            # scipy gave up inside a step (non-finite values reached its linear algebra): a numerical failure,
            # reported with the last accepted state like any other
            return self._outcome(np.array([tracker.t]), tracker.y[None, :], STATUS_UNDERFLOW, -1, tracker,
                                 counters, D, tracker.last_fail or STATUS_NONFINITE, tracker.steps * tol)
        t_out = list(sol.t)
        y_out = [sol.y[:, k] for k in range(sol.y.shape[1])]
        status, ev = STATUS_OK, -1
        if sol.status == 1 and len(sol.t_events[0]):
            ye = sol.y_events[0][0]
            t_out.append(float(sol.t_events[0][0]))
            y_out.append(ye)
            ev = int(problem.event(ye)[1])
            status = STATUS_STOP if ev < len(problem.segment.stops) else STATUS_LIMIT
        elif sol.status != 0:
            status = STATUS_UNDERFLOW
            if not t_out or t_out[-1] < tracker.t:
                t_out.append(tracker.t)
                y_out.append(tracker.y)
        njev = int(getattr(sol, "njev", 0))
        out = self._outcome(np.array(t_out), np.array(y_out) if y_out else y0[None, :], status, ev, tracker,
                            counters, D, tracker.last_fail if status == STATUS_UNDERFLOW else 0,
                            tracker.steps * tol, njev)
        if keep and getattr(sol, "sol", None) is not None and len(sol.sol.ts) > 1:
            from ..solution import ScipyPiece

            out.solution = [ScipyPiece(0.0, sol.sol, 0.0, float(t_out[-1]))]
        return out

    @staticmethod
    def _outcome(t, y, status, event, tracker, counters, D, last_fail, err_est, njev=0) -> SegmentOutcome:
        from ..rhs import CONTROL_ITERATIONS, CONTROL_RESIDUAL, EVALS

        return SegmentOutcome(t=t, y=y, status=int(status), event=int(event), steps=tracker.steps, rejected=0,
                              rhs_evals=int(counters[EVALS]), error_estimate=float(err_est),
                              control_iterations=int(counters[CONTROL_ITERATIONS]),
                              control_residual=float(counters[CONTROL_RESIDUAL]), D=D,
                              last_fail=int(last_fail), jacobians=njev)


def _forward_jacobian(fun, blocks, floor):
    """∂f/∂y by forward differences of ``fun`` sized like the engine's own (gshlab.engine.steppers.jacobian_fd):
    δ_j = √ε max(|y_j|, block scale), the block scale being its error floor, or its own size where it has none.
    scipy's differencing would size δ from atol, which is meaningless for a block outside the error control. The
    total-strain columns are zero (the right-hand side never reads the strain)."""
    def jac(t, y):
        f0 = fun(t, y)
        n = len(y)
        J = np.zeros((n, n))
        yp = np.array(y, float)
        for b, sl in enumerate(blocks):
            if sl.start < 6:
                continue
            scale = floor[b] if np.isfinite(floor[b]) else max(float(np.abs(y[sl]).max()), 1e-12)
            for j in range(sl.start, sl.stop):
                d = 1.4901161193847656e-08 * max(abs(y[j]), scale)
                for step in (d, -d):  # backward where the forward point cannot be evaluated (as the engine)
                    yp[j] = y[j] + step
                    col = (fun(t, yp) - f0) / step
                    if np.all(np.isfinite(col)):
                        break
                yp[j] = y[j]
                J[:, j] = col if np.all(np.isfinite(col)) else 0.0
        return J

    return jac


class _Tracker:
    """Accepted steps and the last accepted state of one solve_ivp call."""

    def __init__(self, y0):
        self.steps = 0
        self.t = 0.0
        self.y = np.array(y0, float)
        self.last_fail = 0

    def accept(self, t, y):
        self.steps += 1
        self.t = float(t)
        self.y = np.array(y, float)


INTEGRATORS = [
    ScipyIVP("scipy-RK45", "RK45", 5, 4, False, "scipy solve_ivp RK45 (Dormand-Prince 5(4)); baseline"),
    ScipyIVP("scipy-DOP853", "DOP853", 8, 7, False, "scipy solve_ivp DOP853 (Dormand-Prince 8(5,3)); baseline"),
    ScipyIVP("scipy-Radau", "Radau", 5, 3, True, "scipy solve_ivp Radau IIA order 5, implicit; baseline"),
    ScipyIVP("scipy-BDF", "BDF", 5, 4, True, "scipy solve_ivp BDF orders 1-5, implicit; baseline"),
    ScipyIVP("scipy-LSODA", "LSODA", 5, 4, True, "scipy solve_ivp LSODA (Adams/BDF switching); baseline"),
]

__all__ = ["INTEGRATORS", "ScipyIVP"]
