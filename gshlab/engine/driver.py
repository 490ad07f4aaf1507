"""The driver loop: a model, a start state and a path in; a :class:`~gshlab.engine.result.Result` out.

Each segment is integrated on its own (its boundaries are kinks of the loading), with the control resolved from
the state at its start (``to`` targets become rates). A stop condition ends a segment and the path goes on; a model
limit or a failure ends the run, and what was computed up to there is kept and labelled in ``Result.stopped``.
"""
from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, replace

import numpy as np

from .. import jit
from ..errors import InputError
from ..models.base import Model
from .status import (STATUS_LIMIT, STATUS_MAX_STEPS, STATUS_NAMES, STATUS_NO_CONVERGENCE, STATUS_NO_SOLUTION,
                     STATUS_NONFINITE, STATUS_OK, STATUS_SINGULAR, STATUS_STOP, STATUS_TIME_BUDGET,
                     STATUS_UNDERFLOW, STATUS_UNROUTED)
from .control import ControlProblem
from .control import control_pivot as pivot_of
from .events import STRESS_RANGE, EventSpec, event_function
from .integrators import AUTO, DEFAULT, get_integrator
from .linalg import SINGULAR_PIVOT
from .path import NX, Path, Segment, Start, is_real
from .result import Result, RunStats, Stopped
from .solution import Solution, shifted
from .rhs import Work, new_work, rhs

STRAIN_FLOOR = 1e-12  # absolute floor of the strain block in the error norm
VOID_FLOOR = 1e-12
DEFAULT_TOL = 1e-5
#: admissible tol: down to where the error estimates reach round-off, up to where a path is wrong in its first digit
TOL_RANGE = (1e-14, 0.1)
DEFAULT_MAX_STEPS = 200_000  # per segment (accepted and rejected): no run can hang
MAX_STEPS_CAP = 10_000_000  # the largest step budget per segment (a few minutes of steps at most)
NEAR_LIMIT = 1e-3  # a (scale-free) model margin below this counts as "at the limit" when the control gives out


@dataclass
class Problem:
    """Everything a segment kernel needs, as plain arrays and named tuples (see gshlab.engine.segment)."""

    control: ControlProblem  # the model and the segment's constraints
    events: EventSpec  # the segment's stop conditions and the model's number of margins
    blk: np.ndarray  # block starts of y for the error norm
    floor: np.ndarray  # per-block floors
    max_steps: int
    model: Model
    segment: Segment
    deadline: float | None = None  # time.monotonic() past which the run stops (STATUS_TIME_BUDGET), None: none
    _work: Work | None = None  # workspace of the compiled rhs, made on first use
    keep_solution: bool = False  # the integrator keeps the segment's continuous solution (gshlab.engine.solution)

    @property
    def work(self) -> Work:
        """The workspace of :meth:`rhs`; ``work.counters`` holds [evaluations, largest control iterations, largest
        control residual] over every call (gshlab.engine.rhs)."""
        if self._work is None:
            self._work = new_work(self.model.nq)
        return self._work

    def rhs(self, y: np.ndarray, D: np.ndarray | None = None) -> tuple[int, np.ndarray]:
        """(status, dy/dt) at y — for Python-level integrators (the scipy baselines). ``D`` is the warm start of the
        mixed-control solve (updated in place)."""
        D = np.zeros(6) if D is None else D
        dy = np.empty(len(y))
        st = rhs(self.control, np.ascontiguousarray(y, float), D, dy, self.work)
        return st, dy

    def event(self, y: np.ndarray) -> tuple[float, int]:
        """(G, index) of :func:`gshlab.engine.events.event_function` at y."""
        return event_function(self.control, self.events, np.ascontiguousarray(y, float))


def state_functional(sig: np.ndarray, y: np.ndarray) -> np.ndarray:
    """x = [σ, ε, e] on which path quantities are linear functionals."""
    return np.concatenate([sig, y[:6], y[6:7]])


def build_problem(model: Model, seg: Segment, y: np.ndarray, max_steps: int = DEFAULT_MAX_STEPS,
                  deadline: float | None = None) -> Problem:
    S, E, xdot, targets = seg.control_arrays()
    S, E, xdot = S.copy(), E.copy(), xdot.copy()
    if targets:  # "to": each constraint of the control moves its own component to the target
        x = state_functional(model.stress(y[7:], float(y[6])), y)
        for k, c, value in targets:
            xdot[k] = (value - float(c @ x)) / seg.duration
    control = ControlProblem(int(model.kernel_id), model.param_array, int(model.flags),
                             bool(getattr(model, "piecewise", False)), S, E, xdot, np.asarray(seg.spin, float))
    nev = len(seg.stops)
    events = _NO_EVENTS.get(len(model.limits)) if nev == 0 else None
    if events is None:
        events = _events(seg, len(model.limits))
        if nev == 0:
            _NO_EVENTS[len(model.limits)] = events
    blk, floor = _norm_blocks(model.internal)
    return Problem(control, events, blk, floor, max_steps, model, seg, deadline)


#: the EventSpec of a segment without stop conditions, by the model's number of limits (its arrays are empty)
_NO_EVENTS: dict = {}


def _events(seg: Segment, nlimits: int) -> EventSpec:
    """The EventSpec of ``seg``'s stop conditions (and the model's ``nlimits`` margins)."""
    nev = len(seg.stops)
    kind = np.zeros(nev, dtype=np.int64)
    c1 = np.zeros((nev, NX))
    c2 = np.zeros((nev, NX))
    val = np.zeros(nev)
    direc = np.zeros(nev)
    scale = np.ones(nev)
    for i, stop in enumerate(seg.stops):
        kind[i], c1[i], c2[i], val[i], direc[i] = stop.kernel_spec()
        stress_like = bool(np.any(c1[i, :6]))
        scale[i] = abs(val[i]) if val[i] != 0.0 else (1.0 if stress_like else 1e-6)
    return EventSpec(kind, c1, c2, val, direc, scale, nlimits)


@functools.lru_cache(maxsize=64)
def _norm_blocks(internal: tuple) -> tuple[np.ndarray, np.ndarray]:
    """The block starts of y and their floors in the error norm for a model's ``internal`` variables (the kernels
    only read them: one pair per layout)."""
    starts = [0, 6, 7]
    for v in internal:
        starts.append(starts[-1] + v.size)
    return np.array(starts, dtype=np.int64), np.array([STRAIN_FLOOR, VOID_FLOOR] + [v.scale for v in internal])


_ROUTED_IDS: set = set()  # the model ids whose kernels answered (routing is a property of the id)


def unrouted(model: Model, y: np.ndarray) -> Stopped | None:
    """A failure if the model's id has no kernels in gshlab.models.dispatch (its ``form`` answers piece −1): an
    internal error of the package, reported before any state is judged through kernels that do not exist."""
    from ..models import dispatch

    if int(model.kernel_id) in _ROUTED_IDS:
        return None
    H, lam, s0 = np.zeros((6, 6)), np.zeros(6), np.zeros(6)
    piece, _ = dispatch.form(int(model.kernel_id), model.param_array, int(model.flags), float(y[6]),
                             np.ascontiguousarray(y[7:], float), np.zeros(6), np.zeros(3), H, lam, s0)
    if piece >= 0:
        _ROUTED_IDS.add(int(model.kernel_id))
        return None
    return Stopped(STATUS_NAMES[STATUS_UNROUTED], 0, _unrouted_message(model), "failure")


def _unrouted_message(model: Model) -> str:
    return (f"{model.name}: internal error: model id {model.kernel_id} is not routed in gshlab.models.dispatch "
            "(no kernels answer for it)")


def check_start_control(model: Model, prob: Problem, y: np.ndarray) -> None:
    """Refuse a control that this model cannot follow from the start state (J = S·H + E singular there)."""
    if control_pivot(model, prob, y, np.zeros(6)) < 1e3 * SINGULAR_PIVOT:
        raise InputError(f"segment {prob.segment.name or '#1'}: the constraints cannot be followed by model "
                         f"{model.name} from the start state (the controlled stiffness is singular there)")


def flow_surface_margin(model: Model, prob: Problem, y: np.ndarray, D: np.ndarray) -> float:
    """1 − |b|_m of the closed-form control solve at y (gshlab.engine.control): it reaches 0 where the stress
    rates the control prescribes can no longer be produced by any strain rate (inf where the control fixes D)."""
    from ..tensor import k_ip_m

    S, E = prob.control.S, prob.control.E
    H, lam, _, m, _ = model.form(y[7:], y[6], np.asarray(D, float), prob.control.spin)
    if not np.any(lam):
        return np.inf
    try:
        b = np.linalg.solve(S @ H + E, S @ lam)
    except np.linalg.LinAlgError:
        return 0.0
    return 1.0 - float(np.sqrt(max(k_ip_m(b, b, m), 0.0)))


def initial_vector(model: Model, start: Start) -> np.ndarray:
    try:
        sig0 = np.asarray(start.sigma, float)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"the start stress must be six finite numbers, got {start.sigma!r}") from None
    if sig0.shape != (6,) or not np.isfinite(sig0).all():
        raise InputError("the start stress must be six finite numbers")
    if np.abs(sig0).max() > 1e7:
        raise InputError(f"the start stress reaches {np.abs(sig0).max():g} kPa: beyond any element test (1e7 kPa)")
    if not (math.isfinite(start.e0) and start.e0 > 0.0):
        raise InputError(f"the start void ratio must be positive, got {start.e0!r}")
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # an overflow is reported below, in words
        if not model.initial_state_checks:
            model.check_start(sig0, start.e0)
        q0 = np.asarray(model.initial_state(sig0, start.e0, **start.options), float)
    if q0.shape != (model.nq,):
        raise AssertionError(f"{model.name}.initial_state returned shape {q0.shape}, layout says {model.nq}")
    if not np.isfinite(q0).all():
        raise InputError(f"{model.name}: its state at the start is not finite (an overflow): a parameter is beyond "
                         "the values the model can be computed with")
    return np.concatenate([np.zeros(6), [start.e0], q0])


def check_arguments(integrator, tol, max_steps, max_seconds=None) -> None:
    """Refuse a run's settings that are not what they must be (InputError, naming the argument)."""
    if not isinstance(integrator, str):
        raise InputError(f"integrator must be a name, got {integrator!r}")
    lo, hi = TOL_RANGE
    if not (is_real(tol) and lo <= tol <= hi):  # no NaN, inf or integer beyond a float passes the range
        raise InputError(f"tol must be a number in [{lo:g}, {hi:g}], got {tol!r}")
    if not (is_real(max_steps) and 1 <= max_steps <= MAX_STEPS_CAP and max_steps == int(max_steps)):
        raise InputError(f"max_steps must be an integer in [1, {MAX_STEPS_CAP}], got {max_steps!r}")
    if max_seconds is not None and not (is_real(max_seconds) and 0 < max_seconds < math.inf):
        raise InputError(f"max_seconds must be a positive number of seconds, got {max_seconds!r}")


def fixed_steps(integ, path: Path, tol: float, max_steps: int) -> list[int]:
    """The steps of a fixed-step integrator in each segment (its ``steps``, else derived from tol), refused if one
    is beyond the step budget: the budget is never extended."""
    out = []
    for k, seg in enumerate(path.segments):
        n = seg.steps or integ.default_steps(tol)
        if n > max_steps:
            where = seg.label if seg.name else f"segment {k + 1}"
            asked = "asked" if seg.steps else f"derived from tol {tol:g}"
            raise InputError(f"{where}: {n} fixed steps {asked}, beyond the step budget of {max_steps} per segment: "
                             f"ask for fewer steps or raise max_steps (at most {MAX_STEPS_CAP})")
        out.append(n)
    return out


def simulate(model: Model, path: Path, start: Start, integrator: str = DEFAULT, tol: float = DEFAULT_TOL,
             max_steps: int = DEFAULT_MAX_STEPS, max_seconds: float | None = None,
             keep_solution: bool = False, y0: np.ndarray | None = None) -> Result:
    """Drive ``model`` from ``start`` along ``path``. Never raises for a physical limit: see ``Result.stopped``.

    ``tol`` in TOL_RANGE; ``max_steps`` (per segment, accepted and rejected steps) in [1, MAX_STEPS_CAP];
    ``max_seconds``: a wall-time budget of the integration — past it the run stops with ``time_budget`` (a failure:
    the rows so far and the last accepted state are kept), looked at between bounded kernel calls (some 10-100 ms
    each, gshlab.engine.segment) and between segments. The run's ``stats.seconds`` is the integration alone;
    loading the integrator's kernels (the first run in a process) is ``stats.compile_seconds``. ``keep_solution``:
    keep the steps' continuous extensions as ``Result.solution`` (gshlab.engine.solution; None where the integrator
    keeps none) — the same steps and rows either way. ``y0``: the start vector :func:`initial_vector` made of
    ``model`` and ``start`` where the caller has it (a lab run checks every start before it runs any), else made
    here."""
    check_arguments(integrator, tol, max_steps, max_seconds)
    deadline = None if max_seconds is None else time.monotonic() + float(max_seconds)
    integ = get_integrator(integrator)
    used = integ.name  # what integrated: auto says which of its methods did
    stiff_from = None  # auto: the segment and time where it went on with its stiff method
    tol, max_steps = float(tol), int(max_steps)
    steps_per_segment = None if integ.adaptive else fixed_steps(integ, path, tol, max_steps)
    y = initial_vector(model, start) if y0 is None else y0
    T_total = path.duration
    # the rows, one array per segment (the start row first)
    ts, ys, segs, cycles = [np.zeros(1)], [y[None, :].copy()], [_filled(1, -1)], [_filled(1, path.segments[0].cycle)]
    stats = RunStats()
    stopped = None
    D = np.zeros(6)
    t0 = 0.0
    controls = []
    pieces = [] if keep_solution else None
    for k, seg in enumerate(path.segments):
        prob = build_problem(model, seg, y, max_steps, deadline)
        prob.keep_solution = keep_solution
        controls.append(prob.control)
        if k == 0:
            stopped = unrouted(model, y)
            if stopped is not None:
                break
            check_start_control(model, prob, y)
        elif deadline is not None and time.monotonic() > deadline:
            stopped = time_budget_stop(model, sum(map(len, ts)) - 1, seg.name or f"segment {k + 1}")
            break
        out_t = seg.output_times()
        steps = None if steps_per_segment is None else steps_per_segment[k]
        out = integrate(integ, prob, y, out_t, tol, T_total, steps, D, stats)
        stats.add(out)
        if out.switched >= 0.0:  # auto: stiff from here on; the rest of the run with the stiff method
            stiff_from = {"segment": k, "time": float(t0 + out.switched)}
            used = f"{integ.explicit.name}+{integ.stiff.name}"
            integ = integ.stiff
        if pieces is not None and (out.solution is not None or out.steps):  # (a segment without steps adds none)
            pieces = None if out.solution is None else pieces + [shifted(p, t0) for p in out.solution]
        n = len(out.t)
        ts.append(t0 + out.t)
        ys.append(out.y)
        segs.append(_filled(n, k))
        cycles.append(_filled(n, seg.cycle))
        if n:
            y = out.y[-1].copy()
            t0 = ts[-1][-1]
        D = out.D
        if out.status in (STATUS_OK, STATUS_STOP):
            continue
        stopped = classify_stop(model, prob, out, y, sum(map(len, ts)) - 1, k, fixed_steps=not integ.adaptive)
        break
    Y = np.concatenate(ys)
    if used == AUTO:
        used = integ.explicit.name
    return Result(model=model, path=path, start=start, integrator=used, tol=float(tol), stiff_from=stiff_from,
                  t=np.concatenate(ts), y=Y, segment=np.concatenate(segs), cycle=np.concatenate(cycles), stats=stats,
                  stopped=stopped, controls=stacked_controls(controls, len(path.segments)),
                  solution=Solution(pieces) if pieces else None)


def _filled(n: int, k: int) -> np.ndarray:
    """n copies of the integer k (the rows' segment and cycle)."""
    a = np.empty(n, dtype=np.int64)
    a.fill(k)
    return a


def integrate(integ, prob: Problem, y, out_t, tol, T_total, steps, D, stats: RunStats):
    """One segment on the kernels :mod:`gshlab.jit` puts in place: interpreted while that is cheaper than loading the
    compiled ones. A segment that outgrows its interpreted step budget (an integrator that runs its steps in a
    kernel honours ``Problem.max_steps``) is redone compiled from its start: the two kernels give the same numbers
    bit for bit, so the outcome is what either alone gives. Books ``seconds`` (the kept integration),
    ``compile_seconds`` (loading kernels), ``redone_seconds`` (the interpreted attempt redone) and the backend."""
    tic = time.perf_counter()
    if integ.step_budget:
        budget = jit.step_budget(prob.max_steps, integ.implicit)
    else:  # no budget to try within: it may only switch before it
        budget = None
        jit.consider_switch()
    integ.prepare(prob, y, out_t, tol, T_total, steps, D)
    stats.compile_seconds += time.perf_counter() - tic
    interpreted = not jit.active()
    cpu = time.process_time() if interpreted else 0.0  # (a system call: only where it is booked)
    tic = time.perf_counter()
    out = integ.integrate_segment(prob if budget is None else replace(prob, max_steps=budget), y, out_t, tol,
                                  T_total, steps, D)
    took = time.perf_counter() - tic
    if interpreted:  # booked in CPU time, as the switch's cost is measured: a loaded machine does not change the choice
        jit.note_interpreted(time.process_time() - cpu, out.steps + out.rejected)
    if budget is not None and out.status == STATUS_MAX_STEPS:
        tic = time.perf_counter()
        interpreted = not jit.activate()
        integ.prepare(prob, y, out_t, tol, T_total, steps, D)
        stats.compile_seconds += time.perf_counter() - tic
        stats.redone_seconds += took
        tic = time.perf_counter()
        out = integ.integrate_segment(prob, y, out_t, tol, T_total, steps, D)
        took = time.perf_counter() - tic
    stats.used("python" if interpreted else "numba")
    stats.seconds += took
    return out


def stacked_controls(controls: list, segments: int) -> tuple:
    """(S, E, ẋ, spin) of every segment stacked, (segments, 6, 6), (segments, 6, 6), (segments, 6), (segments, 3),
    from the controls the run solved (zeros for segments it did not reach): what the audit re-solves the rows with."""
    S, E = np.zeros((segments, 6, 6)), np.zeros((segments, 6, 6))
    xdot, spin = np.zeros((segments, 6)), np.zeros((segments, 3))
    for k, c in enumerate(controls):
        S[k], E[k], xdot[k], spin[k] = c.S, c.E, c.xdot, c.spin
    return S, E, xdot, spin


def classify_stop(model: Model, prob: Problem, out, y: np.ndarray, row: int, seg_index: int,
                  fixed_steps: bool = False) -> Stopped:
    """Name why a run ended early. Only the last *accepted* state y is judged: a model limit reached there, the
    flow surface, or a controlled stiffness singular there are physical limits (exit 0); anything else — a step
    that overshot into trouble, a step size that fell to nothing elsewhere — is a numerical failure (exit 1)."""
    seg_name = prob.segment.name or f"segment {seg_index + 1}"
    if out.status == STATUS_LIMIT:
        k = out.event - len(prob.segment.stops)
        if k > len(model.limits):
            return Stopped("void_ratio", row, f"{model.name}: the void ratio reached 0 in {seg_name}: no packing of "
                                              "grains is denser than the grains themselves", "limit")
        if k == len(model.limits):
            return Stopped("stress_range", row, f"{model.name}: the stress reached {STRESS_RANGE:g} kPa in "
                                                f"{seg_name}, beyond the range of any granular material", "limit")
        name = model.limits[k]
        return Stopped(name, row, f"{model.name}: reached the limit '{name}' in {seg_name}", "limit")
    if out.status in (STATUS_UNDERFLOW, STATUS_SINGULAR, STATUS_NO_SOLUTION):
        if y[6] < NEAR_LIMIT:
            return Stopped("void_ratio", row, f"{model.name}: the void ratio reached 0 in {seg_name} (approached "
                                              f"singularly; e = {y[6]:.1e}): no packing of grains is denser than the "
                                              "grains themselves", "limit")
        margins = model.margins(y[7:], y[6]) if model.limits else np.zeros(0)
        if margins.size and margins.min() < NEAR_LIMIT:
            name = model.limits[int(np.argmin(margins))]
            return Stopped(name, row, f"{model.name}: reached the limit '{name}' in {seg_name} (approached "
                                      f"singularly; margin {margins.min():.1e})", "limit")
        if flow_surface_margin(model, prob, y, out.D) < NEAR_LIMIT:
            return Stopped("flow_surface", row, f"{model.name}: the prescribed stress path reaches the model's flow "
                                                f"(limit) surface in {seg_name}: no strain rate can follow it further",
                           "limit")
        if control_pivot(model, prob, y, out.D) < 1e3 * SINGULAR_PIVOT:
            return Stopped("controllability_lost", row, f"{model.name}: the controlled stiffness became singular in "
                                                        f"{seg_name}: the path cannot be followed further", "limit")
    cause = out.status
    if cause == STATUS_TIME_BUDGET:
        return time_budget_stop(model, row, seg_name, before=False)
    if cause == STATUS_UNROUTED:
        return Stopped(STATUS_NAMES[cause], row, _unrouted_message(model), "failure")
    name = STATUS_NAMES.get(cause, "failure")
    why = STATUS_NAMES.get(out.last_fail, "") if out.last_fail else ""
    detail = {STATUS_UNDERFLOW: "the step size fell below its floor",
              STATUS_MAX_STEPS: f"more than {prob.max_steps} steps in one segment",
              STATUS_NONFINITE: "a non-finite value appeared",
              STATUS_NO_CONVERGENCE: "the mixed-control equations did not converge",
              STATUS_SINGULAR: "the mixed-control system became singular",
              STATUS_NO_SOLUTION: "no admissible strain rate"}.get(cause, name)
    if why:
        detail += f" (last failed evaluation: {why})"
    if fixed_steps and cause == STATUS_UNDERFLOW:
        name = "fixed_step_failed"
        detail = (f"a fixed step failed ({why or 'error'}): the steps are too large for this problem; use more "
                  "steps (a smaller --tol) or an adaptive or implicit integrator")
    return Stopped(name, row, f"{model.name}: numerical failure in {seg_name}: {detail}", "failure")


def time_budget_stop(model: Model, row: int, seg_name: str, before: bool = True) -> Stopped:
    """The run's wall-time budget ran out (a failure: the data so far is kept, marked partial)."""
    return Stopped("time_budget", row, f"{model.name}: the wall-time budget ran out {'before' if before else 'in'} "
                                       f"{seg_name}: the run is incomplete (a larger max-seconds budget lets it go on)",
                   "failure")


def control_pivot(model: Model, prob: Problem, y: np.ndarray, D: np.ndarray) -> float:
    """Smallest relative pivot of the row-scaled control matrix J = S·H + E at y (0: singular;
    gshlab.engine.control.control_pivot, one kernel)."""
    return float(pivot_of(prob.control, float(y[6]), np.ascontiguousarray(y[7:], float), np.asarray(D, float)))
