"""The numbers read off lab curves, each defined once: the summary lines, the sweep summaries, the JSON's
``runs[].metrics`` and the comparison tables of ``gshlab compare`` all take them from here (one computation per run:
:func:`numbers`).

Per test a function ``*_numbers(g) -> (values, missing)``: ``g`` is one model's run (its result) or its rows (column ->
numpy array); ``values`` holds the numbers the curve has, ``missing`` {name: why} those it has not (a phase
transformation the path never reached). Units: :mod:`gshlab.tests_lab.units`. On a run that kept its continuous
solution (triaxial, oedometer and monotonic DSS do) every number is **located** on it (:class:`Curve`): sampled at
SAMPLES_PER_STEP points of each step and refined inside the samples' bracket (a root, or a grid search for a largest
value), so the output rows (``--points``) do not change it; on rows alone the same definitions use linear
interpolation between rows.

* **triaxial** — the *peak* is where |η| = |q|/p is largest, or on a plateau (|η| within PLATEAU of its largest value
  from there to the end, over at least PLATEAU_SPAN of the path) where it first comes within PLATEAU of it
  (``peak_plateau``; ``peak_rising``: the largest value is the end): ``phi_peak_deg`` the Mohr-Coulomb angle of the
  largest |η| (sin φ = 3η/(6 + η) in compression, 3|η|/(6 − |η|) in extension), ``eta_peak``, and at the peak
  ``eps_a_peak``, ``q_peak``; ``phi_end_deg``, ``eta_end`` at the last row; ``q_max``, ``q_min``; ``E50``, the secant
  modulus at half the largest deviator, (q − q0)/ε_a where |q − q0| first reaches half its largest value;
  ``E_sec_1e-5`` = |q − q0|/|ε_a| where |ε_a| reaches 1e-5. Drained: ``eps_v_peak``, ``eps_v_end``, and the
  dilatancy −dε_v/d|ε_a| (the solution's strain rate; on rows, between neighbouring rows), its largest value
  ``dilatancy_max`` and its last ``dilatancy_end`` (near 0 only where the test ended at a critical state).
  Undrained: ``p_min``, ``u_pore_max`` and the **phase transformation**: the first minimum of p′ after a fall that
  p′ then rises from (p′ has fallen once below its largest value so far, and turned once above its smallest since,
  by more than the run's tol times p0 — 1e-9 p0 on rows; a rise before any fall — intergranular strain's elastic
  start — is passed over), with ``q_pt``, ``p_pt``, ``eps_a_pt``.
* **oedometer** — ``K0_end_of_loading`` and ``e_at_sigma_max`` (the last loading row), the compression index
  ``Cc`` = −Δe/Δlog₁₀σ_a (the secant over the upper half of the loading in log σ_a, from √(σ_a0 σ_a,max)), and with
  unloading the swelling index ``Cs`` (the unloading's secant) and ``K0_end_of_unloading``.
* **cyclic** — from the per-cycle table (:func:`cycle_metrics`, rows): ``cycles_done``, ``p_end`` and ``dp_acc`` =
  p_end − p0 after the last cycle, ``dp_per_cycle`` (the mean change over the last three cycles), ``G_sec_first``,
  ``G_sec_last``, ``damping_first``, ``damping_last``; drained ``eps_v_acc_end``, undrained ``u_pore_end``.
* **dss** — monotonic: ``tau_max``, ``phi_mob_max_deg`` = max atan(|τ|/σ_v) and ``gamma_at_phi_max`` (a plateau as in
  triaxial), ``tau_end``, ``G_sec_1e-5`` = |τ|/|γ| where |γ| reaches 1e-5; cyclic (rows): secant G and damping of the
  first and the last whole loop, ``complete_cycles``, ``gamma_da_max``, ``cycles_done``, ``N_liq``; undrained
  ``u_pore_max``, ``r_u_max``, ``sig_v_min``, drained ``eps_v_end``.
* **probes** (every comparison, :func:`probe_numbers`): ``G0``, the shear modulus G_vh of ``gshlab moduli`` at the
  start state, and at the start's p and e0 the limit surfaces of ``gshlab yield`` in triaxial compression (``_tc``)
  and extension (``_te``): ``phi_limit_*_deg`` and ``flow_angle_*_deg`` of **the first surface the stress reaches**
  along the ray from the isotropic axis (GSH: its flow surface where that lies inside the stability cone, else the
  cone; hypoplasticity: its bound surface); ``phi_stability_*_deg``, GSH's stability cone (its flow, the elastic null
  vector, is associated: angle 0); ``phi_flow_*_deg``, ``flow_angle_flow_*_deg`` and ``dilatancy_flow_tc``, **the
  surface where σ̇ = 0 admits a strain rate D ≠ 0**: GSH's flow surface |H⁻¹Λ|_ε = 1 (stationary T_g) and
  hypoplasticity's bound surface |L⁻¹N| = 1 side by side — the pair the theories are compared on. A model without a
  surface there (GSH's flow surface where the cone comes first or the isotropic state is already past it) has no
  value, and the reason.

:func:`comparison` puts them side by side, one row per metric and model with the difference to the first model and a
``note`` where a value is not what its name alone says (:func:`partner_labels`).
"""
from __future__ import annotations

import functools
import math
from collections.abc import Mapping

import numpy as np

from .. import jit
from .units import UNITS

SMALL_STRAIN = 1e-5
#: a largest value that the curve keeps to within this (relative) over at least PLATEAU_SPAN of the path, to its
#: end, is a plateau: its strain is where the curve first comes within PLATEAU of it
PLATEAU = 1e-4
PLATEAU_SPAN = 0.1
#: points at which each step's continuous extension is sampled before a number is located on it
SAMPLES_PER_STEP = 4


def _frame(g):
    """One model's columns (dict of arrays, or a DataFrame) as a DataFrame with a ``model`` column."""
    import pandas as pd

    df = g if isinstance(g, pd.DataFrame) else pd.DataFrame({k: np.asarray(v) for k, v in g.items()})
    return df if "model" in df else df.assign(model="")


def _numeric(g) -> dict:
    cols = {c: g[c].to_numpy() for c in g.columns} if hasattr(g, "columns") else dict(g)
    return {k: np.asarray(v, dtype=float) for k, v in cols.items() if np.asarray(v).dtype.kind in "fiub"}


class Curve:
    """One model's curve as its numbers are read off it: the output rows and, where the run kept it, its continuous
    solution (:mod:`gshlab.engine.solution`, the steps' continuous extensions the rows were filled from).

    With a solution every number is **located**: the curve is sampled at SAMPLES_PER_STEP points of every step, and a
    crossing, largest or smallest value found among the samples is refined on the solution itself (the Illinois root
    finder, or a grid search, inside the samples' bracket) — it is the same whatever the output rows.
    Without one (a table read back, a cyclic test, a run that did not keep it) the same definitions are applied to
    the rows, with linear interpolation between them. A place on the curve is a time t of the run (a row position without a
    solution); :meth:`at` gives every column there.

    Each number is found by a **search**, a generator that asks for a function of the columns at some places and
    is sent its values there (``yield [(fn, places), ...]`` receives ``[values, ...]``; ``fn`` None: the columns
    themselves) and returns what it found: :meth:`run` answers a search, :func:`together` runs several side by
    side as one, so that all of them cost one evaluation of the solution a round (vw, compiled kernels: ~55 µs
    whatever its places, ~0.07 µs a place for a column of stress). ``extreme``, ``crossing``, ``peak``, ``turn`` and
    ``value`` run their ``*_search`` alone; a largest or smallest value of a :func:`shared` function is found once.
    Where the kernels are compiled, a refinement of a function the kernel knows (the axisymmetric columns and a few
    functions of them, :func:`_on_kernel`) runs in one call of :func:`gshlab.engine.locate.refine` instead of its
    rounds — the same places, the same operations, the same bits — and asks nothing: a triaxial run's numbers cost
    ~1 ms instead of ~3. A triaxial or oedometer run's searches themselves (:func:`headline`'s and the test's) run
    in one compiled call where they can (:func:`_numbers_on_kernel`): ~0.3 ms for a vw triaxial run.
    """

    def __init__(self, rows, result=None):
        self.rows = _numeric(rows)
        self.result = result if result is not None and getattr(result, "solution", None) is not None else None
        self._found, self._busy = {}, set()  # extremes of shared functions found, and being searched for
        n = len(next(iter(self.rows.values())))
        if self.result is None:
            self.ts = np.arange(n, dtype=float)
            self.s = self.rows
        else:
            self.ts = _sample_places(self.result.solution)
            self.s = self.at(self.ts)

    @classmethod
    def of(cls, g):
        """The curve of a run's result (its rows and solution; made once per result) or of a table of one model's
        rows."""
        if hasattr(g, "columns_at"):
            made = g.__dict__.get("_curve")
            if made is None or made[1] is not g.t:
                made = (cls(g.columns(), g), g.t)
                g.__dict__["_curve"] = made
            return made[0]
        return g if isinstance(g, Curve) else cls(g)

    @property
    def located(self) -> bool:
        return self.result is not None

    @property
    def start(self) -> float:
        return float(self.ts[0])

    @property
    def end(self) -> float:
        return float(self.ts[-1])

    def at(self, t) -> dict:
        """Every column at the places t."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if self.located:
            return self.result.columns_at(t)
        return {k: np.interp(t, self.ts, v) for k, v in self.rows.items()}

    def run(self, search):
        """What a search of this curve finds: each of its rounds of asking answered by one call of :meth:`at`."""
        try:
            ask, idle = search.send(None), 0
            while True:
                idle = 0 if ask else idle + 1
                if idle > 1:  # only searches waiting for another that is not running
                    raise RuntimeError("a search of a curve waits for one that is not running")
                ask = search.send(self._answer(ask) if ask else [])
        except StopIteration as done:
            return done.value

    def _answer(self, ask: list) -> list:
        """Each (fn, places) of ``ask`` answered from one evaluation at all of their places: fn of the columns at its
        own places (a column is made for all places when one first reads it; the solution is evaluated place by
        place, so the values are what an evaluation at those places alone gives)."""
        if len(ask) == 1:
            fn, t = ask[0]
            cols = self.at(t)
            return [cols if fn is None else np.asarray(fn(cols), dtype=float)]
        cols = self.at(np.concatenate([t for _, t in ask]))
        out, k = [], 0
        for fn, t in ask:
            part = _Rows(cols, slice(k, k + len(t)))
            k += len(t)
            out.append(dict(part) if fn is None else np.asarray(fn(part), dtype=float))
        return out

    # searches (the class docstring) and each run alone
    def value_search(self, fn, t):
        """fn at the place t (a float)."""
        v = yield from _ask(fn, t)
        return float(v[0])

    def at_search(self, t):
        """Every column at the place t (arrays of one value)."""
        return (yield from _ask(None, t))

    def extreme_search(self, fn, sign: float = 1.0):
        """(t, fn there) where ``fn`` (of the columns) is largest (``sign`` +1) or smallest (−1)."""
        key = (fn, sign)
        while key in self._busy:  # the same search is running beside this one (:func:`together`): wait for it
            yield []
        if key in self._found:
            return self._found[key]
        remember = fn in _SHARED  # the next search for it is answered at once
        if remember:
            self._busy.add(key)
        try:
            v = sign * np.asarray(fn(self.s), dtype=float)
            k = int(np.argmax(v))
            t, best = float(self.ts[k]), float(v[k])
            lo, hi = self.ts[max(k - 1, 0)], self.ts[min(k + 1, len(self.ts) - 1)]
            if self.located and hi > lo:
                x, v = yield from self._largest(fn, sign, lo, hi)
                if v > _beyond_roundoff(best):
                    t, best = x, v
            if remember:
                self._found[key] = (t, sign * best)
        finally:
            self._busy.discard(key)
        return t, sign * best

    def crossing_search(self, fn, level: float, after: float | None = None):
        """The first t (from ``after``, default the start) where ``fn`` reaches ``level`` from below, or None."""
        v = np.asarray(fn(self.s), dtype=float) - level
        ok = self.ts >= (self.start if after is None else after)
        hit = np.flatnonzero(ok & (v >= 0.0))
        if not len(hit):
            return None
        k = int(hit[0])
        if k == 0 or not ok[k - 1]:
            return float(self.ts[k])
        lo, hi = float(self.ts[k - 1]), float(self.ts[k])
        if not self.located:
            return lo + (hi - lo) * -v[k - 1] / (v[k] - v[k - 1])
        return (yield from self._root(fn, level, lo, hi, float(v[k - 1]), float(v[k])))

    def peak_search(self, fn):
        """The peak of ``fn`` ≥ 0: its largest value and where it is reached — where it is largest, or on a
        plateau (the curve stays within PLATEAU of it from there to the end, over at least PLATEAU_SPAN of the path)
        where the curve first comes within PLATEAU of it. ``rising``: the largest value is the curve's end."""
        t_max, v_max = yield from self.extreme_search(fn)
        out = {"t": t_max, "value": v_max, "plateau": False, "rising": False}
        band = v_max * (1.0 - PLATEAU)
        t_in = (yield from self.crossing_search(fn, band)) if v_max > 0.0 else None
        if t_in is not None and self.end - t_in >= PLATEAU_SPAN * (self.end - self.start):
            later = np.asarray(fn(self.s), dtype=float)[self.ts > t_in]
            if np.all(later >= band):  # the samples after t_in, the end included
                return dict(out, t=t_in, plateau=True)
        out["rising"] = t_max >= self.end
        return out

    def turn_search(self, fn, floor: float):
        """The first minimum of ``fn`` after a fall that it rises from, or None: ``fn`` has fallen once it lies more
        than ``floor`` below the largest value before it (a rise before any fall is passed over), and turned once it
        lies more than ``floor`` above the smallest value since; the minimum is that smallest value."""
        v = np.asarray(fn(self.s), dtype=float)
        top, low = 0, None
        for i in range(1, len(v)):
            if low is None:
                if v[i] > v[top]:
                    top = i
                elif v[top] - v[i] > floor:
                    low = i
            elif v[i] < v[low]:
                low = i
            elif v[i] - v[low] > floor:
                if not self.located:
                    return float(self.ts[low])
                x, w = yield from self._largest(fn, -1.0, self.ts[low - 1], self.ts[min(low + 1, len(v) - 1)])
                return x if w > _beyond_roundoff(-v[low]) else float(self.ts[low])
        return None

    def _largest(self, fn, sign: float, a: float, b: float):
        """(x, sign·fn(x)) where sign·fn is largest on [a, b] (:func:`_largest_steps`), as a search."""
        found = self._compiled("LARGEST", fn, a, b, sign=sign, tol=_tolerance(a, b, EXTREME_TOL))
        if found is not None:
            return float(found[0]), float(found[1])
        return (yield from self._through(_largest_steps(a, b), fn, lambda v: sign * v))

    def _root(self, fn, level: float, a: float, b: float, fa: float, fb: float):
        """The first t in [a, b] where fn reaches ``level`` (fn − level = fa < 0 at a, fb ≥ 0 at b;
        :func:`_root_steps`), as a search."""
        found = self._compiled("ROOT", fn, a, b, level=level, fa=fa, fb=fb, tol=_tolerance(a, b))
        if found is not None:
            return float(found[0])
        return (yield from self._through(_root_steps(a, b, fa, fb), fn, lambda v: float(v[0]) - level))

    def _compiled(self, task: str, fn, a, b, sign=1.0, level=0.0, fa=0.0, fb=0.0, tol=0.0):
        """What the compiled refinement ``task`` (:func:`gshlab.engine.locate.refine`) finds in one call — the same as
        the search round by round, bit for bit — or None where it cannot run: kernels interpreted, fn not a
        function it knows (:func:`_on_kernel`) or its columns neither the axisymmetric ones nor lab columns it makes
        (the run's ``lab_columns.kernel_columns``), a solution not all of kept steps (:func:`_kernel_arguments`)."""
        mark = getattr(fn, "on_kernel", None)
        if mark is None or not jit.active():
            return None
        code, ref, reads = mark
        if not all(_kernel_makes(self.result, name) for name in reads):
            return None
        args = _kernel_arguments(self.result)
        if args is None:
            return None
        locate, out = _locate(), np.empty(2)
        locate.refine(getattr(locate, task), getattr(locate, code), ref, sign, level, float(a), float(b), fa, fb, tol,
                      *args, out)
        return out

    def _through(self, steps, fn, answer):
        """A search over places (``steps``: yields places, is sent values; :func:`_root_steps`, :func:`_largest_steps`)
        as a search of this curve: sent ``answer`` of fn's values at those places."""
        try:
            x = steps.send(None)
            while True:
                v = yield from _ask(fn, x)
                x = steps.send(answer(v))
        except StopIteration as done:
            return done.value

    def value(self, fn, t) -> float:
        return self.run(self.value_search(fn, t))

    def extreme(self, fn, sign: float = 1.0) -> tuple[float, float]:
        return self.run(self.extreme_search(fn, sign))

    def crossing(self, fn, level: float, after: float | None = None) -> float | None:
        return self.run(self.crossing_search(fn, level, after))

    def peak(self, fn) -> dict:
        return self.run(self.peak_search(fn))

    def turn(self, fn, floor: float) -> float | None:
        return self.run(self.turn_search(fn, floor))

    @property
    def floor(self) -> float:
        """The smallest relative change a turn of the curve must make to count: the run's target accuracy on its
        solution (changes below it are the integration's, not the model's), 1e-9 on rows."""
        return _floor(self.result)

    def strain_rates(self):
        """(places, strain rates (n, 6)) to read slopes from: on a solution its derivative at the samples; on rows
        the differences of neighbouring rows, at the later row."""
        if self.located:
            return self.ts, self.result.solution(self.ts, derivative=True)[:, :6]
        eps = np.column_stack([self.rows[f"eps_{i}"] for i in ("11", "22", "33")]) if "eps_11" in self.rows else \
            np.column_stack([self.rows["eps_a"], self.rows["eps_r"], self.rows["eps_r"]])
        return self.ts[1:], np.diff(eps, axis=0)


def _kernel_makes(result, name: str) -> bool:
    """Whether the kernels make the run's column ``name`` as its rows have it: an axisymmetric column, or a lab column
    the run's lab function says they make (its ``kernel_columns``)."""
    source = result.column_sources().get(name)
    return source == "axisym" or (source == "lab" and name in getattr(result.lab_columns, "kernel_columns", ()))


def _floor(result) -> float:
    """:attr:`Curve.floor` of a run's result (None: a curve of rows)."""
    return max(float(result.tol), 1e-9) if result is not None else 1e-9


def _sample_places(solution) -> np.ndarray:
    """Where a located curve samples the solution: SAMPLES_PER_STEP evenly spaced places in every step, and its end."""
    knots = solution.knots()
    frac = np.arange(SAMPLES_PER_STEP) / SAMPLES_PER_STEP
    return np.append((knots[:-1, None] + np.diff(knots)[:, None] * frac).ravel(), knots[-1])


def _kernel_arguments(result):
    """(sol, work): the solution of the run and scratch as :mod:`gshlab.engine.locate` takes them (its module
    docstring) — the kept steps of all its pieces one after another, each step's kind of continuous extension, its
    ends, the model and the stress at the start — made once a result; None where a piece is not of kept steps
    (scipy's dense output)."""
    from ..engine.solution import StepPieces

    sol = result.solution
    made = result.__dict__.get("_kernel_arguments")
    if made is not None and made[1] is sol:
        return made[0]
    args = None
    if all(isinstance(piece, StepPieces) for piece in sol.pieces):
        steps = [piece.kernel_arrays() for piece in sol.pieces]  # (form, t0, h, Q, nodes) of each
        if len(steps) == 1:
            form, t0, h, Q, nodes = steps[0]
            forms, nodes, kinds = np.array([form]), nodes[None, :], np.zeros(len(t0), dtype=np.int64)
        else:
            kind_of = {}  # (form, nodes) -> its row in forms and nodes
            for form, *_, nodes in steps:
                kind_of.setdefault((form, nodes.tobytes()), len(kind_of))
            forms = np.array([form for form, _ in kind_of], dtype=np.int64)
            nodes = np.array([np.frombuffer(b) for _, b in kind_of])
            kinds = np.concatenate([np.full(len(t0), kind_of[form, nodes.tobytes()], dtype=np.int64)
                                    for form, t0, _, _, nodes in steps])
            t0, h, Q = (np.concatenate([s[i] for s in steps]) for i in (1, 2, 3))
        model, m, ny = result.model, len(_GRID), Q.shape[2]
        args = ((forms, nodes, kinds, t0, h, Q, sol.start, sol.end, int(model.kernel_id), model.param_array,
                 int(model.flags), result.stress[0]),
                (np.empty(m), np.empty(m), np.empty(m, dtype=np.int64), np.empty((m, ny)), np.empty((m, 6)),
                 np.empty(m)))
    result.__dict__["_kernel_arguments"] = (args, sol)
    return args


class _Rows(Mapping):
    """The rows ``part`` (a slice) of the columns ``cols``, each column cut when read."""

    def __init__(self, cols, part: slice):
        self._cols, self._part = cols, part

    def __getitem__(self, name):
        return self._cols[name][self._part]

    def __iter__(self):
        return iter(self._cols)

    def __len__(self) -> int:
        return len(self._cols)


def _ask(fn, t):
    """One request of a search: fn's values at the places t (fn None: the columns there)."""
    got = yield [(fn, np.atleast_1d(np.asarray(t, dtype=float)))]
    return got[0]


def together(*searches):
    """Searches of one curve side by side, as one search: each round asks what every unfinished one asks (one
    evaluation for all of them); it finds the list of what each found, in order. A search's places are evaluated
    one by one in the solution, so what it finds is the same as alone."""
    found = [None] * len(searches)
    asks = {}

    def advance(i, answers):
        try:
            asks[i] = searches[i].send(answers)
        except StopIteration as done:
            found[i] = done.value
            asks.pop(i, None)

    for i in range(len(searches)):
        advance(i, None)
    while asks:
        order = list(asks)
        answers = yield [pair for i in order for pair in asks[i]]
        k = 0
        for i in order:
            n = len(asks[i])
            advance(i, answers[k:k + n])
            k += n
    return found


#: functions of the columns whose largest and smallest values a curve remembers (:func:`shared`, :func:`column`)
_SHARED: set = set()
_COLUMNS: dict = {}


def shared(fn):
    """Mark a function of the columns as shared: a curve's largest or smallest value of it is searched for once
    (the summary line and the numbers both ask)."""
    _SHARED.add(fn)
    return fn


def column(name: str):
    """The shared function of the columns that reads the column ``name`` (the same object each time)."""
    fn = _COLUMNS.get(name)
    if fn is None:
        def fn(s):
            return s[name]

        fn = _COLUMNS[name] = shared(fn)
        if name in _KERNEL_COLUMNS:
            _on_kernel(_KERNEL_COLUMNS[name], (name,))(fn)
    return fn


@functools.lru_cache(maxsize=None)
def _locate():
    """gshlab.engine.locate (imported when a curve is first refined compiled)."""
    from ..engine import locate

    return locate


#: the columns whose values the compiled refinement makes (:mod:`gshlab.engine.locate`: its function codes; a lab
#: column such as u_pore only where the run's lab columns say the kernel makes it)
_KERNEL_COLUMNS = {"q": "F_Q", "p": "F_P", "eta": "F_ETA", "sig_a": "F_SIG_A", "u_pore": "F_U_PORE"}


def _on_kernel(code: str, reads: tuple = (), ref: float = 0.0):
    """Mark a function of the columns as the one the compiled refinement evaluates as ``code`` (a function code of
    :mod:`gshlab.engine.locate`, with ``ref``), reading the columns ``reads``: its numbers are then refined in one
    compiled call (:meth:`Curve._compiled`), to the same bits."""
    def mark(fn):
        fn.on_kernel = (code, float(ref), tuple(reads))
        return fn

    return mark


#: a crossing is located to this fraction of its bracket (two sample intervals at most: a step's half)
LOCATE_TOL = 1e-12
#: a largest or smallest value to this one: its place is set by its value only to ~√eps of the bracket (the curve
#: is flat there to round-off), and its value is then the extremum's to round-off
EXTREME_TOL = 1e-9


_EPS = float(np.finfo(float).eps)  # the spacing of floats at 1


def _tolerance(a: float, b: float, rel: float = LOCATE_TOL) -> float:
    """``rel`` of the bracket [a, b], but no finer than a few float spacings at its ends: a bracket of 1e-4 at
    t ≈ 1 cannot shrink to 1e-16 (a search that waited for it would never end)."""
    return max(rel * (b - a), 4.0 * _EPS * max(abs(a), abs(b)))


def _root(f, a: float, b: float, fa: float, fb: float) -> float:
    """The root of f between a (f(a) = fa < 0) and b (f(b) = fb ≥ 0), by the Illinois method (regula falsi that halves
    the weight of a side that sticks), to LOCATE_TOL of the bracket; where f ≥ 0 at the returned place."""
    return _steps_with(_root_steps(a, b, fa, fb), f)


def _root_steps(a: float, b: float, fa: float, fb: float):
    """:func:`_root` as steps: yields each place, is sent f there."""
    tol = _tolerance(a, b)
    side, probed = 0, False
    for _ in range(200):
        if fb == 0.0 or b - a <= tol:
            break
        x = b - fb * (b - a) / (fb - fa)
        near = not a + 0.5 * tol < x < b - 0.5 * tol
        if near and not probed:  # half the tolerance inside the end it fell on: a step that landed on the root (a
            # linear f, |ε_a| of a strain-controlled path) is confirmed at once, not followed by 41 bisections
            x = a + 0.5 * tol if x - a < b - x else b - 0.5 * tol
        elif near:  # twice in a row: the interpolation is stuck at an end
            x = 0.5 * (a + b)
        probed = near
        fx = yield x
        if fx >= 0.0:
            b, fb = x, fx
            if side == 1:
                fa *= 0.5
            side = 1
        else:
            a, fa = x, fx
            if side == -1:
                fb *= 0.5
            side = -1
    return float(b)


def _steps_with(steps, f):
    """What a search over places (``steps``) finds with ``f`` giving the values at its places."""
    try:
        x = steps.send(None)
        while True:
            x = steps.send(f(x))
    except StopIteration as done:
        return done.value


def _beyond_roundoff(v: float) -> float:
    """A value that a refined extremum must pass to replace the sample ``v``: a few ulps above it. The solution's
    value next to a sample differs from it by round-off where the curve is flat or the sample is the curve's end (a
    curve still rising at its end would otherwise have its peak an ulp before it)."""
    return v + 4.0 * _EPS * abs(v)


#: places across a bracket evaluated at once (one evaluation of the solution for all of them) by :func:`_largest`,
#: 32.5x narrower a round: the fewest evaluations when one cost ~0.15 ms and 1.4 µs a place (before the searches
#: ran side by side and the solution was evaluated compiled); kept, as the numbers depend on the places
LOCATE_POINTS = 64
_GRID = np.arange(1.0, LOCATE_POINTS + 1.0)


def _largest(f, a: float, b: float) -> tuple[float, float]:
    """(x, f(x)) where f is largest on [a, b] if it has one maximum there; ``f`` takes an array of places. A grid
    search: LOCATE_POINTS places inside the bracket at once, the bracket narrowed to the two intervals around the
    best one, to EXTREME_TOL of the first (6 evaluations of f; golden section needs 45 of one place each). The ends
    are not evaluated: the caller has them."""
    return _steps_with(_largest_steps(a, b), lambda x: np.asarray(f(x), dtype=float))


def _largest_steps(a: float, b: float):
    """:func:`_largest` as steps: yields each round's places, is sent the values there (float arrays)."""
    tol = _tolerance(a, b, EXTREME_TOL)
    x_best, v_best = a, -math.inf
    for _ in range(100):
        h = (b - a) / (LOCATE_POINTS + 1)
        x = _GRID * h + a  # np.linspace(a, b, LOCATE_POINTS + 2)[1:-1], as numpy makes it, without its checks
        v = yield x
        j = int(np.argmax(v))
        if v[j] >= v_best:
            x_best, v_best = float(x[j]), float(v[j])
        a, b = max(a, x_best - h), min(b, x_best + h)
        if b - a <= tol:
            break
    return x_best, v_best


def headline(test: str, g) -> dict:
    """The headline numbers of one model's curve at one point (the sweep summary's columns; the summary line prints
    some of them); ``g``: the run's result (numbers located on its solution) or column -> numpy array of its rows."""
    if test == "dss":
        return dss_headline(g)
    if test == "envelope":
        r, a = g["response"], g["alpha_deg"]
        return {"response_min": float(r.min()), "alpha_at_min": float(a[r.argmin()]),
                "response_max": float(r.max()), "alpha_at_max": float(a[r.argmax()]),
                "dp_min": float(g["dp"].min()), "dp_max": float(g["dp"].max()),
                "dq_min": float(g["dq"].min()), "dq_max": float(g["dq"].max())}
    fast = _numbers_on_kernel(test, g)
    if fast is not None:
        rows, ((q_max, eps_a_at), q_min, eta_max, u_max), found_numbers = fast
    else:
        c = Curve.of(g)
        rows = c.rows
        q = column("q")

        def largest_q():
            t, v = yield from c.extreme_search(q)
            return v, (yield from c.value_search(column("eps_a"), t))

        own = [largest_q(), c.extreme_search(q, -1.0), c.extreme_search(column("eta"))]
        if "u_pore" in rows:
            own.append(c.extreme_search(column("u_pore")))
        given = g if hasattr(g, "columns_at") else c
        nums = [numbers_search(test, given)] if test in NUMBERS else []
        found = c.run(together(*own, *nums))
        (q_max, eps_a_at), (_, q_min), (_, eta_max) = found[:3]
        u_max = found[3][1] if "u_pore" in rows else None
        found_numbers = found[-1] if nums else None
    row = {"rows": len(rows["q"]), "eps_a_end": float(rows["eps_a"][-1]), "q_max": q_max, "eps_a_at_q_max": eps_a_at,
           "q_min": q_min, "q_end": float(rows["q"][-1]), "p_end": float(rows["p"][-1]),
           "eps_v_end": float(rows["eps_v"][-1]), "e_end": float(rows["e"][-1]), "eta_max": eta_max}
    if "u_pore" in rows:
        row["u_pore_end"] = float(rows["u_pore"][-1])
        row["u_pore_max"] = u_max
    if "K0" in rows:
        row["K0_end"] = float(rows["K0"][-1])
    if "cycle" in rows:
        row["cycles_done"] = int(rows["cycle"][-1])
    if found_numbers is not None:
        row.update(found_numbers[0])
    return row


# ---------------------------------------------------------------------------------------------- triaxial
def phi_from_eta(eta: float) -> float:
    """Mohr-Coulomb angle [deg] of an axisymmetric state from η = q/p (compression η > 0, extension η < 0)."""
    s = 3.0 * eta / (6.0 + eta) if eta >= 0.0 else 3.0 * -eta / (6.0 + eta)
    return math.degrees(math.asin(max(-1.0, min(1.0, s))))


def stress_ratio(g) -> np.ndarray:
    q, p = np.asarray(g["q"], float), np.asarray(g["p"], float)
    return np.where(p > 0, q / np.where(p > 0, p, 1.0), 0.0)


@shared
@_on_kernel("F_ABS_RATIO", ("q", "p"))
def _abs_ratio(s):
    return np.abs(stress_ratio(s))


def peak_row(g) -> int:
    """The row of the largest stress ratio |η| (the peak of a triaxial test, read off rows)."""
    return int(np.argmax(np.abs(stress_ratio(g))))


def phase_transformation(g) -> int | None:
    """The row of the phase transformation of an undrained test read off rows (module docstring), or None."""
    c = Curve(g)
    t = c.turn(lambda s: s["p"], c.floor * max(abs(float(c.rows["p"][0])), 1e-300))
    return None if t is None else int(t)


def _secant(c: Curve, strain: str, stress: str, at: float):
    """|stress − stress0|/at where |strain| first reaches ``at``, or None where the curve does not resolve it (rows:
    none in (0, at]); a search of ``c``."""
    x = np.abs(c.rows[strain])
    if not (x.max() >= at and (c.located or np.any((x > 0) & (x <= at)))):
        return None

    def size(s):
        return np.abs(s[strain])

    if strain == "eps_a":
        _on_kernel("F_ABS_EPS_A", ("eps_a",))(size)
    t = yield from c.crossing_search(size, at)
    return abs((yield from c.value_search(column(stress), t)) - float(c.rows[stress][0])) / at


def triaxial_numbers(g) -> tuple[dict, dict]:
    """The numbers of one model's triaxial curve (module docstring); ``g``: its result or its rows."""
    c = Curve.of(g)
    return c.run(triaxial_search(c))


def triaxial_search(c: Curve):
    """:func:`triaxial_numbers` of the curve ``c`` as a search (every number's search side by side)."""
    rows = c.rows
    q, p, q0 = column("q"), column("p"), float(rows["q"][0])
    undrained = "u_pore" in rows

    def peak():
        pk = yield from c.peak_search(_abs_ratio)
        return pk, (yield from c.at_search(pk["t"]))

    @_on_kernel("F_ABS_DQ", ("q",), q0)
    def dq(s):
        return np.abs(s["q"] - q0)

    def e50():
        _, dq_max = yield from c.extreme_search(dq)
        if dq_max > 0:
            t50 = yield from c.crossing_search(dq, 0.5 * dq_max)
            x = abs((yield from c.value_search(column("eps_a"), t50)))
            if x > 0:
                return 0.5 * dq_max / x
        return None

    def phase_transformation():
        t = yield from c.turn_search(p, c.floor * max(abs(float(rows["p"][0])), 1e-300))
        return None if t is None else (yield from c.at_search(t))

    searches = [peak(), c.extreme_search(q), c.extreme_search(q, -1.0), e50(), _secant(c, "eps_a", "q", SMALL_STRAIN)]
    if undrained:
        searches += [c.extreme_search(p, -1.0), c.extreme_search(column("u_pore")), phase_transformation()]
    else:
        _, rates = c.strain_rates()
        da = np.abs(rates[:, 0])
        ok = da > 0
        if ok.any() and c.located:  # the largest dilatancy located between the samples too
            @_on_kernel("F_DILATANCY")
            def dilatancy(s, _c=c):
                d = _c.result.solution(s["time"], derivative=True)
                return -d[:, :3].sum(axis=1) / np.maximum(np.abs(d[:, 0]), 1e-300)

            searches.append(c.extreme_search(dilatancy))
    (pk, at), (_, q_max), (_, q_min), e_50, e_small, *more = yield from together(*searches)
    p_min = u_max = pt = dilatancies = None
    if undrained:
        (_, p_min), (_, u_max), pt = more
    elif ok.any():
        dil = -rates[ok, :3].sum(axis=1) / da[ok]
        dilatancies = (more[0][1] if c.located else float(dil.max()), float(dil[-1]))
    return _triaxial_found(rows, pk, at, q_max, q_min, e_50, e_small, p_min, u_max, pt, dilatancies)


def _triaxial_found(rows, pk: dict, at, q_max: float, q_min: float, e_50, e_small, p_min, u_max, pt,
                    dilatancies):
    """:func:`triaxial_numbers` (values, missing) from what its searches found: the peak ``pk`` (peak_search) and the
    columns ``at`` it; the largest and smallest q; E50 and the small-strain secant modulus (None: not found); the
    undrained smallest p, largest u_pore and the columns at the phase transformation (None: none; p_min None: a
    drained test); the drained (largest, last) dilatancy (None: ε_a did not move)."""
    undrained = p_min is not None
    eta_peak = math.copysign(pk["value"], float(stress_ratio(at)[0]) or 1.0)
    eta_end = float(stress_ratio({"q": rows["q"][-1:], "p": rows["p"][-1:]})[0])
    out = {"phi_peak_deg": phi_from_eta(eta_peak), "eta_peak": eta_peak, "eps_a_peak": float(at["eps_a"][0]),
           "q_peak": float(at["q"][0]), "phi_end_deg": phi_from_eta(eta_end), "eta_end": eta_end,
           "peak_plateau": bool(pk["plateau"]), "peak_rising": bool(pk["rising"]), "q_max": q_max, "q_min": q_min}
    missing = {}
    if e_50 is not None:
        out["E50"] = e_50
    else:
        missing["E50"] = "q did not change"
    if e_small is None:
        missing["E_sec_1e-5"] = "no output row at |ε_a| ≤ 1e-5 (read off rows: the run kept no solution)"
    else:
        out["E_sec_1e-5"] = e_small
    if undrained:
        out.update(p_min=p_min, u_pore_max=u_max)
        if pt is None:
            for name in ("q_pt", "p_pt", "eps_a_pt"):
                missing[name] = "no phase transformation: p′ did not fall and then rise"
        else:
            out.update(q_pt=float(pt["q"][0]), p_pt=float(pt["p"][0]), eps_a_pt=float(pt["eps_a"][0]))
    else:
        out.update(eps_v_peak=float(at["eps_v"][0]), eps_v_end=float(rows["eps_v"][-1]))
        if dilatancies is not None:
            out.update(dilatancy_max=dilatancies[0], dilatancy_end=dilatancies[1])
    return out, missing


def _numbers_on_kernel(test: str, g):
    """(rows, headline's located numbers, the test's numbers) of a run's result ``g`` from one call of its test's
    compiled search (:data:`_KERNEL_SEARCHES`: gshlab.engine.locate.triaxial, .oedometer) — the searches of
    :func:`headline` and of the test's numbers on the same samples with the same refinements, the same numbers bit
    for bit — or None where it does not run (another test; rows, not a result with a kept solution; kernels
    interpreted; a solution not all of kept steps, :func:`_kernel_arguments`; columns not made as the kernel makes
    them; a case it leaves to the searches). The numbers are kept with the result, as :func:`numbers` keeps them."""
    search = _KERNEL_SEARCHES.get(test)
    if search is None or not (jit.active() and hasattr(g, "columns_at") and getattr(g, "solution", None) is not None):
        return None
    made = g.__dict__.setdefault("_kernel_numbers", {})
    got = made.get(test)
    if got is None or got[1] is not g.t:
        got = made[test] = (search(g), g.t)
        if got[0] is not None:
            g.__dict__.setdefault("_numbers", {}).setdefault(test, got[0][2])
    return got[0]


def _kernel_samples(g, reads: dict):
    """(rows, sample places, scratch for the samples, the solution's arguments) of a compiled search of the result
    ``g`` (:func:`gshlab.engine.locate.sampled`), or None where a column it reads (``reads``: name -> the group of
    :meth:`Result.column_sources` that must make it) is made otherwise or the solution is not all of kept steps."""
    sources = g.column_sources()
    if any(sources.get(name) != group for name, group in reads.items()):
        return None
    args = _kernel_arguments(g)
    if args is None:
        return None
    ts = _sample_places(g.solution)
    n, ny = len(ts), args[0][5].shape[2]
    samples = (np.empty((n, ny)), np.empty((n, ny)), np.empty((n, 6)), np.empty((n, _locate().N_COLUMNS)),
               np.empty(n), np.empty(n, dtype=np.int64))
    return _numeric(g.columns()), ts, samples, args


#: the columns the compiled searches read, all axisymmetric ones (the oedometer's also reads e, the state's)
_AXISYM_READS = dict.fromkeys(("q", "p", "eta", "eps_a", "eps_v", "sig_a"), "axisym")
#: the tolerances of the searches, as the kernels take them
_TOLS = np.array([EXTREME_TOL, LOCATE_TOL, PLATEAU, PLATEAU_SPAN])


def _triaxial_kernel(g):
    """:func:`_numbers_on_kernel` of a triaxial run."""
    undrained = "u_pore" in g.column_sources()
    if undrained and not _kernel_makes(g, "u_pore"):
        return None
    made = _kernel_samples(g, _AXISYM_READS)
    if made is None:
        return None
    rows, ts, samples, args = made
    locate = _locate()
    q0 = float(rows["q"][0])
    floor = _floor(g) * max(abs(float(rows["p"][0])), 1e-300)
    small = SMALL_STRAIN if np.abs(rows["eps_a"]).max() >= SMALL_STRAIN else 0.0
    out, r = np.empty(locate.T_SIZE), np.empty(2)
    locate.triaxial(ts, q0, floor, small, undrained, _TOLS, samples, *args, r, out)
    if out[locate.T_DONE] != 1.0:
        return None

    def cols(*names):  # the columns at a place, as a search's ``at_search`` gives them
        return {name: out[i:i + 1] for name, i in zip(("q", "p", "eps_a", "eps_v"), names)}

    pk = {"t": float(out[locate.T_PEAK_T]), "value": float(out[locate.T_PEAK]),
          "plateau": out[locate.T_PLATEAU] == 1.0, "rising": out[locate.T_RISING] == 1.0}
    at = cols(locate.T_PEAK_Q, locate.T_PEAK_P, locate.T_PEAK_EPS_A, locate.T_PEAK_EPS_V)
    q_max, q_min, e_50 = float(out[locate.T_Q_MAX]), float(out[locate.T_Q_MIN]), float(out[locate.T_E50])
    e_small = float(out[locate.T_E_SEC]) if small > 0.0 else None
    p_min = u_max = pt = dilatancies = None
    if undrained:
        p_min, u_max = float(out[locate.T_P_MIN]), float(out[locate.T_U_PORE_MAX])
        if out[locate.T_PT] == 1.0:
            pt = cols(locate.T_PT_Q, locate.T_PT_P, locate.T_PT_EPS_A)
    elif out[locate.T_DILATANCY] == 1.0:
        dilatancies = (float(out[locate.T_DILATANCY_MAX]), float(out[locate.T_DILATANCY_END]))
    nums = _triaxial_found(rows, pk, at, q_max, q_min, None if math.isnan(e_50) else e_50, e_small, p_min, u_max,
                           pt, dilatancies)
    return rows, _headline_found(out, u_max), nums


def _headline_found(out, u_max):
    """:func:`headline`'s located numbers from a compiled search's ``out``: (largest q, ε_a there), smallest q,
    largest η, largest u_pore (None: drained)."""
    locate = _locate()
    return ((float(out[locate.T_Q_MAX]), float(out[locate.T_EPS_A_AT_Q_MAX])), float(out[locate.T_Q_MIN]),
            float(out[locate.T_ETA_MAX]), u_max)


# ---------------------------------------------------------------------------------------------- oedometer
def oedometer_numbers(g) -> tuple[dict, dict]:
    """The numbers of one model's oedometer curve (module docstring); ``g``: its result or its rows."""
    c = Curve.of(g)
    return c.run(oedometer_search(c))


def oedometer_search(c: Curve):
    """:func:`oedometer_numbers` of the curve ``c`` as a search."""
    rows = c.rows
    mid, e_mid = _oedometer_mid(rows), None
    if mid is not None:
        t_mid = yield from c.crossing_search(column("sig_a"), mid)
        e_mid = yield from c.value_search(column("e"), t_mid)
    return _oedometer_found(rows, mid, e_mid)


def _oedometer_mid(rows) -> float | None:
    """The middle of the loading in log σ_a, where the secant Cc starts (None: σ_a did not rise on loading)."""
    sa, load = rows["sig_a"], rows["segment"] <= 0
    s0, s1 = float(sa[0]), float(sa[load][-1])
    return math.sqrt(s0 * s1) if s1 > s0 > 0.0 else None


def _oedometer_found(rows, mid, e_mid):
    """:func:`oedometer_numbers` (values, missing) from e where σ_a first reached ``mid`` (:func:`_oedometer_mid`;
    both None where it has none) and the rows."""
    seg, sa, e, k0 = rows["segment"], rows["sig_a"], rows["e"], rows["K0"]
    load = seg <= 0
    out = {"K0_end_of_loading": float(k0[load][-1]), "e_at_sigma_max": float(e[load][-1])}
    missing = {}
    if mid is not None:  # the secant over the upper half of the loading in log σ_a
        out["Cc"] = -(float(e[load][-1]) - e_mid) / math.log10(float(sa[load][-1]) / mid)
    else:
        missing["Cc"] = "σ_a did not rise on loading"
    unload = np.flatnonzero(seg == 1)
    if len(unload) >= 1:
        first = unload[0] - 1  # the unloading starts from the last loading row
        if sa[unload[-1]] < sa[first]:
            out["Cs"] = -float(e[unload[-1]] - e[first]) / math.log10(sa[unload[-1]] / sa[first])
        out["K0_end_of_unloading"] = float(k0[unload[-1]])
    return out, missing


def _oedometer_kernel(g):
    """:func:`_numbers_on_kernel` of an oedometer run."""
    made = None if "u_pore" in g.column_sources() else _kernel_samples(g, dict(_AXISYM_READS, e="state"))
    if made is None:
        return None
    rows, ts, samples, args = made
    locate, mid = _locate(), _oedometer_mid(rows)
    out, r = np.empty(locate.T_SIZE), np.empty(2)
    locate.oedometer(ts, 0.0 if mid is None else mid, _TOLS, samples, *args, r, out)
    if out[locate.T_DONE] != 1.0:
        return None
    e_mid = None if mid is None else float(out[locate.O_E_AT_MID])
    return rows, _headline_found(out, None), _oedometer_found(rows, mid, e_mid)


#: the tests whose located numbers a compiled search finds (:func:`_numbers_on_kernel`)
_KERNEL_SEARCHES = {"triaxial": _triaxial_kernel, "oedometer": _oedometer_kernel}


# ---------------------------------------------------------------------------------------------- cyclic
def cycle_metrics(df):
    """Per model and cycle: accumulated strains, p drift, pore pressure, secant stiffness and damping ratio.

    Secant moduli are peak to peak: E_sec = Δq/Δε_a, G_sec = Δq/(3Δε_q) between the rows of largest and smallest q
    of the cycle. The damping ratio is D = ΔW/(4π W) with ΔW = ∮ q dε_q (loop area, trapezoidal) and
    W = (Δq/2)(Δε_q/2)/2 the elastic energy at the secant's amplitude. Strains and drifts are measured from the
    start of the cycle (the last row of the previous one).
    """
    import pandas as pd

    rows = []
    for model, g in df.groupby("model", sort=False):
        if "cycle" not in g:
            continue
        cycle = g["cycle"].to_numpy()
        q, eq, ea, ev, p = (g[c].to_numpy(dtype=float) for c in ("q", "eps_q", "eps_a", "eps_v", "p"))
        u = g["u_pore"].to_numpy(dtype=float) if "u_pore" in g else None
        for c in np.unique(cycle[cycle > 0]):
            idx = np.flatnonzero(cycle == c)
            sel = np.r_[max(idx[0] - 1, 0), idx]  # from the row that closes the previous cycle
            qs, eqs, eas = q[sel], eq[sel], ea[sel]
            imax, imin = int(np.argmax(qs)), int(np.argmin(qs))
            dq = qs[imax] - qs[imin]
            dea = eas[imax] - eas[imin]
            deq = eqs[imax] - eqs[imin]
            loop = float(np.sum(0.5 * (qs[1:] + qs[:-1]) * np.diff(eqs)))
            w_el = 0.5 * (dq / 2.0) * (deq / 2.0)
            row = {"model": model, "cycle": int(c),
                   "eps_a_acc": float(eas[-1] - ea[0]),
                   "eps_v_acc": float(ev[sel[-1]] - ev[0]),
                   "p_end": float(p[sel[-1]]),
                   "dp_cycle": float(p[sel[-1]] - p[sel[0]]),
                   "E_sec": float(dq / dea) if dea != 0.0 else 0.0,
                   "G_sec": float(dq / (3.0 * deq)) if deq != 0.0 else 0.0,
                   "damping": float(abs(loop) / (4.0 * math.pi * w_el)) if w_el > 0.0 else 0.0}
            if u is not None:
                row["u_pore_end"] = float(u[sel[-1]])
            rows.append(row)
    return pd.DataFrame(rows)


def cyclic_numbers(g) -> tuple[dict, dict]:
    """The numbers of one model's cyclic curve, from its per-cycle table (module docstring; read off the rows)."""
    g = Curve.of(g).rows
    m = cycle_metrics(_frame(g))
    if not len(m):
        return {}, {"cycles_done": "no cycle in the table"}
    last = m.tail(min(3, len(m)))
    out = {"cycles_done": int(m["cycle"].max()), "p_end": float(m["p_end"].iloc[-1]),
           "dp_acc": float(m["p_end"].iloc[-1] - np.asarray(g["p"])[0]),
           "dp_per_cycle": float(last["dp_cycle"].mean()),
           "G_sec_first": float(m["G_sec"].iloc[0]), "G_sec_last": float(m["G_sec"].iloc[-1]),
           "damping_first": float(m["damping"].iloc[0]), "damping_last": float(m["damping"].iloc[-1])}
    if "u_pore_end" in m:
        out["u_pore_end"] = float(m["u_pore_end"].iloc[-1])
    else:
        out["eps_v_acc_end"] = float(m["eps_v_acc"].iloc[-1])
    return out, {}


# ---------------------------------------------------------------------------------------------- direct simple shear
#: liquefaction criteria of cyclic DSS: a double amplitude of γ in one cycle, and the pore-pressure ratio
GAMMA_DA_LIQUEFIED = 0.0375
RU_LIQUEFIED = 0.95


def _start_vertical(g) -> float:
    """σ_v0 of one model's rows (u_pore = σ_v0 − σ_v is zero on the start row, drained σ_v is constant)."""
    return float(np.asarray(g["sig_v"])[0])


def phi_mobilised(g) -> np.ndarray:
    """atan(τ/σ_v) in degrees, row by row."""
    return np.degrees(np.arctan2(np.asarray(g["tau"], float), np.asarray(g["sig_v"], float)))


@shared
def _abs_phi_mobilised(s):
    return np.abs(phi_mobilised(s))


@shared
def _abs_tau(s):
    return np.abs(s["tau"])


def dss_headline(g) -> dict:
    """Monotonic: the largest |τ| and γ there, the peak mobilised friction angle, end values; cyclic: also the cycles
    to liquefaction (N_liq 0 = not reached in the cycles run; see :func:`liquefaction`). ``g``: the run's result
    (numbers located on its solution) or column -> numpy array of its rows."""
    import pandas as pd

    c = Curve.of(g)
    rows = c.rows

    def tau_max():
        t, v = yield from c.extreme_search(_abs_tau)
        return v, (yield from c.value_search(column("gamma"), t))

    searches = [tau_max(), c.extreme_search(_abs_phi_mobilised)]
    if "u_pore" in rows:
        searches.append(c.extreme_search(column("u_pore")))
    (tau, gamma_at), (_, phi_max), *more = c.run(together(*searches))
    row = {"rows": len(rows["tau"]), "sig_v0": _start_vertical(rows), "tau_max": tau, "gamma_at_tau_max": gamma_at,
           "phi_mob_max_deg": phi_max, "tau_end": float(rows["tau"][-1]),
           "gamma_end": float(rows["gamma"][-1]), "sig_v_end": float(rows["sig_v"][-1]),
           "sig_h_end": float(rows["sig_h"][-1]), "eps_v_end": float(rows["eps_v"][-1]), "e_end": float(rows["e"][-1])}
    if "u_pore" in rows:
        row["u_pore_max"] = more[0][1]
        row["r_u_max"] = row["u_pore_max"] / row["sig_v0"]
    if "cycle" in rows:
        liq = liquefaction(pd.DataFrame(rows).assign(model="")).iloc[0]
        row.update({k: (bool if k == "liquefied" else int)(liq[k])
                    for k in ("cycles_done", "N_liq", "N_liq_gamma", "N_liq_ru", "liquefied") if k in liq})
        row["csr_reached"] = float(np.abs(rows["tau"]).max()) / row["sig_v0"]  # max |τ|/σ_v0 (= CSR once τ_a met)
    return row


#: the columns of a per-cycle table (drained; undrained adds r_u_end, r_u_max, liquefied_ru)
DSS_CYCLE_COLUMNS = ["model", "cycle", "tau_max", "tau_min", "gamma_max", "gamma_min", "gamma_da", "G_sec", "damping",
                     "sig_v_end", "eps_v_end", "complete", "liquefied_gamma"]


def dss_cycle_metrics(df):
    """Per model and cycle of a cyclic DSS: τ and γ extremes, the double amplitude γ_DA = γ_max − γ_min, the secant
    shear modulus between the loop tips G_sec = Δτ/Δγ (rows of largest and smallest γ), the damping ratio
    D = ΔW/(4π W) (ΔW = ∮ τ dγ, the loop area; W = (Δτ/2)(Δγ/2)/2), σ_v at the end, the pore-pressure ratio
    r_u = u_pore/σ_v0 (undrained: at the end and the largest) and whether each liquefaction criterion (γ_DA ≥ 3.75 %,
    r_u ≥ 0.95) has been met by this cycle. A cycle's rows start with the last row of the previous one. ``complete``:
    the cycle came back to its start (γ = 0 under strain control, τ = 0 under stress control); the last cycle of a run
    that stopped early is partial, and its G_sec and damping describe only the part run."""
    import pandas as pd

    rows = []
    for model, g in df.groupby("model", sort=False):
        if "cycle" not in g:
            continue
        g = g.reset_index(drop=True)
        sv0 = _start_vertical(g)
        cycle = g["cycle"].to_numpy()
        met_gamma = met_ru = False
        for c in sorted(set(int(x) for x in cycle if x > 0)):
            idx = np.flatnonzero(cycle == c)
            sl = g.iloc[np.r_[max(idx[0] - 1, 0), idx]]
            tau, gamma = sl["tau"].to_numpy(), sl["gamma"].to_numpy()
            imax, imin = int(np.argmax(gamma)), int(np.argmin(gamma))
            dtau, dgamma = tau[imax] - tau[imin], gamma[imax] - gamma[imin]
            loop = float(np.sum(0.5 * (tau[1:] + tau[:-1]) * np.diff(gamma)))
            w_el = 0.5 * (dtau / 2.0) * (dgamma / 2.0)
            met_gamma = met_gamma or dgamma >= GAMMA_DA_LIQUEFIED
            row = {"model": model, "cycle": c, "tau_max": float(tau.max()), "tau_min": float(tau.min()),
                   "gamma_max": float(gamma[imax]), "gamma_min": float(gamma[imin]), "gamma_da": float(dgamma),
                   "G_sec": float(dtau / dgamma) if dgamma > 0.0 else 0.0,
                   "damping": float(abs(loop) / (4.0 * math.pi * w_el)) if w_el > 0.0 else 0.0,
                   "sig_v_end": float(sl["sig_v"].iloc[-1]), "eps_v_end": float(sl["eps_v"].iloc[-1]),
                   "complete": bool(abs(gamma[-1]) <= 1e-12 or abs(tau[-1]) <= 1e-9)}
            row["liquefied_gamma"] = bool(met_gamma)
            if "u_pore" in sl:
                ru = sl["u_pore"].to_numpy() / sv0
                met_ru = met_ru or ru.max() >= RU_LIQUEFIED
                row.update(r_u_end=float(ru[-1]), r_u_max=float(ru.max()), liquefied_ru=bool(met_ru))
            rows.append(row)
    return pd.DataFrame(rows, columns=None if rows else DSS_CYCLE_COLUMNS)


def liquefaction(df, cycles=None):
    """Per model: the cycles run, the first cycle with γ_DA ≥ 3.75 % (N_liq_gamma), with r_u ≥ 0.95 (N_liq_ru,
    undrained) and the first with either (N_liq); 0 where a criterion was not reached in the cycles run (a CSV cell;
    the JSON says null, the text "not reached"; ``liquefied`` says whether either was). ``cycles``: the table of
    :func:`dss_cycle_metrics` if already made."""
    import pandas as pd

    m = dss_cycle_metrics(df) if cycles is None else cycles
    if not len(m):  # monotonic shear: no cycles
        return pd.DataFrame(columns=["model", "cycles_done", "N_liq", "N_liq_gamma", "liquefied",
                                     "gamma_da_criterion"])
    rows = []
    for model, g in m.groupby("model", sort=False):
        row = {"model": model, "cycles_done": int(g["cycle"].max())}

        def first(col):
            hit = g.loc[g[col], "cycle"]
            return int(hit.iloc[0]) if len(hit) else 0

        firsts = {"N_liq_gamma": first("liquefied_gamma")}
        if "liquefied_ru" in g:
            firsts["N_liq_ru"] = first("liquefied_ru")
        met = [n for n in firsts.values() if n > 0]
        row.update(N_liq=min(met) if met else 0, **firsts, liquefied=bool(met),
                   gamma_da_criterion=GAMMA_DA_LIQUEFIED)
        if "N_liq_ru" in firsts:
            row["r_u_criterion"] = RU_LIQUEFIED
        rows.append(row)
    return pd.DataFrame(rows)


def dss_numbers(g) -> tuple[dict, dict]:
    """The numbers of one model's DSS curve (module docstring); ``g``: its result or its rows."""
    c = Curve.of(g)
    return c.run(dss_search(c))


def dss_search(c: Curve):
    """:func:`dss_numbers` of the curve ``c`` as a search."""
    rows = c.rows

    def peak():
        pk = yield from c.peak_search(_abs_phi_mobilised)
        return pk, (yield from c.value_search(column("gamma"), pk["t"]))

    searches = [peak(), c.extreme_search(_abs_tau)]
    if "cycle" not in rows:
        searches.append(_secant(c, "gamma", "tau", SMALL_STRAIN))
    if "u_pore" in rows:
        searches += [c.extreme_search(column("u_pore")), c.extreme_search(column("sig_v"), -1.0)]
    (pk, gamma_at), (_, tau_max), *more = yield from together(*searches)
    out = {"tau_max": tau_max, "phi_mob_max_deg": pk["value"], "gamma_at_phi_max": gamma_at,
           "tau_end": float(rows["tau"][-1])}
    missing = {}
    if "cycle" in rows:
        g = _frame(rows).reset_index(drop=True)
        cyc = dss_cycle_metrics(g)
        liq = liquefaction(g, cyc).iloc[0]
        done = cyc[cyc["complete"]]
        if len(done):  # secant stiffness and damping of whole loops only
            out.update(G_sec_first=float(done["G_sec"].iloc[0]), G_sec_last=float(done["G_sec"].iloc[-1]),
                       damping_first=float(done["damping"].iloc[0]), damping_last=float(done["damping"].iloc[-1]))
        else:
            for name in ("G_sec_first", "G_sec_last", "damping_first", "damping_last"):
                missing[name] = "no whole loop"
        out.update(complete_cycles=len(done), gamma_da_max=float(cyc["gamma_da"].max()),
                   cycles_done=int(liq["cycles_done"]))
        if liq["liquefied"]:
            out["N_liq"] = int(liq["N_liq"])
        else:
            missing["N_liq"] = f"not reached in the {int(liq['cycles_done'])} cycles run"
    else:
        g_small = more.pop(0)
        if g_small is None:
            missing["G_sec_1e-5"] = "no output row at |γ| ≤ 1e-5 (read off rows: the run kept no solution)"
        else:
            out["G_sec_1e-5"] = g_small
    if "u_pore" in rows:
        (_, out["u_pore_max"]), (_, sig_v_min) = more
        out["r_u_max"] = out["u_pore_max"] / _start_vertical(rows)
        out["sig_v_min"] = sig_v_min
    else:
        out["eps_v_end"] = float(rows["eps_v"][-1])
    return out, missing


NUMBERS = {"triaxial": triaxial_numbers, "oedometer": oedometer_numbers, "cyclic": cyclic_numbers, "dss": dss_numbers}


def numbers(test: str, result) -> tuple[dict, dict]:
    """NUMBERS[test] of one run's result — located on its solution where the run kept one — computed once per
    result: the summary line, the comparison table, the sweep summary and the metadata read these."""
    fast = _numbers_on_kernel(test, result)
    return fast[2] if fast is not None else Curve.of(result).run(numbers_search(test, result))


#: the numbers of the tests that locate them, as searches of a curve
SEARCHES = {"triaxial": triaxial_search, "oedometer": oedometer_search, "dss": dss_search}


def numbers_search(test: str, g):
    """:func:`numbers` as a search (``g`` a run's result: computed once) or NUMBERS[test] of a curve ``g``."""
    def find(c):
        return (yield from SEARCHES[test](c)) if test in SEARCHES else NUMBERS[test](c)

    if not hasattr(g, "columns_at"):
        return (yield from find(g))
    cache = g.__dict__.setdefault("_numbers", {})
    if test not in cache:
        cache[test] = yield from find(Curve.of(g))
    return cache[test]


# ---------------------------------------------------------------------------------------------- probes
PROBE_METRICS = ("G0", "phi_limit_tc_deg", "phi_limit_te_deg", "flow_angle_tc_deg", "flow_angle_te_deg",
                 "phi_stability_tc_deg", "phi_stability_te_deg", "phi_flow_tc_deg", "phi_flow_te_deg",
                 "flow_angle_flow_tc_deg", "flow_angle_flow_te_deg", "dilatancy_flow_tc")
#: the limit surface each group of probe metrics reads (``flow``: GSH's flow surface, hypoplasticity's bound)
_SURFACE_METRICS = {"stability": ("stability",), "flow": ("flow", "bound")}


def probe_numbers(result) -> tuple[dict, dict]:
    """``gshlab moduli`` and ``gshlab yield`` for the model of one run at its start: G0 = G_vh at the start stress
    and void ratio; the limit surfaces at the start's p in triaxial compression (Lode 0°) and extension (60°): the
    first one reached, GSH's stability cone, and the σ̇ = 0 surface (GSH's flow, hypoplasticity's bound), see the
    module docstring."""
    from ..engine.probe import moduli
    from ..errors import InputError
    from .probes import first_limits

    m, sig, e = result.model, np.asarray(result.start.sigma, float), float(result.start.e0)
    sig_v, sig_h, p = float(sig[0]), 0.5 * float(sig[1] + sig[2]), float(sig[:3].mean())
    out, missing = {}, {}
    try:
        out["G0"] = float(moduli(m, sig_v, sig_h, e)["G_vh"])
    except (InputError, NotImplementedError) as err:
        missing["G0"] = " ".join(str(err).split()) or "no moduli probe"
    try:
        states, first, notes = first_limits(m, p, e)
    except (InputError, NotImplementedError) as err:
        for name in PROBE_METRICS[1:5]:
            missing[name] = " ".join(str(err).split()) or "no limit surface"
        return out, missing
    for tag in ("tc", "te"):
        if isinstance(first[tag], str):
            for name in (f"phi_limit_{tag}_deg", f"flow_angle_{tag}_deg"):
                missing[name] = " ".join(first[tag].split())
        else:
            out[f"phi_limit_{tag}_deg"] = first[tag][1]["phi_mc_deg"]
            out[f"flow_angle_{tag}_deg"] = first[tag][1]["flow_angle_deg"]
    names = getattr(type(m), "surfaces", ())
    for group, surfaces in _SURFACE_METRICS.items():
        have = [s for s in surfaces if s in names]
        if not have:
            continue  # not a surface of this theory: nothing to report, nothing missing
        rows = states.get(have[0], {})
        wanted = [f"phi_{group}_tc_deg", f"phi_{group}_te_deg"]
        if group == "flow":
            wanted += ["flow_angle_flow_tc_deg", "flow_angle_flow_te_deg", "dilatancy_flow_tc"]
        for name in wanted:
            tag = "tc" if "_tc" in name else "te"
            if tag not in rows:
                where = "compression" if tag == "tc" else "extension"
                missing[name] = notes.get(have[0]) or f"no {have[0]} surface in triaxial {where}"
                continue
            key = "phi_mc_deg" if name.startswith("phi_") else "flow_angle_deg" if name.startswith("flow_") \
                else "dilatancy"
            out[name] = rows[tag][key]
    return out, missing


# ---------------------------------------------------------------------------------------------- comparison
#: the metrics of each comparison, in the order of the table (the probes follow)
METRIC_NAMES = {
    "triaxial": ("phi_peak_deg", "eta_peak", "eps_a_peak", "q_peak", "phi_end_deg", "eta_end", "E50", "E_sec_1e-5",
                 "eps_v_peak", "eps_v_end", "dilatancy_max", "dilatancy_end", "p_min", "u_pore_max", "q_pt", "p_pt",
                 "eps_a_pt"),
    "oedometer": ("K0_end_of_loading", "e_at_sigma_max", "Cc", "Cs", "K0_end_of_unloading"),
    "cyclic": ("cycles_done", "p_end", "dp_acc", "dp_per_cycle", "eps_v_acc_end", "u_pore_end", "G_sec_first",
               "G_sec_last", "damping_first", "damping_last"),
    "dss": ("tau_max", "phi_mob_max_deg", "gamma_at_phi_max", "tau_end", "G_sec_1e-5", "G_sec_first", "G_sec_last",
            "damping_first", "damping_last", "complete_cycles", "gamma_da_max", "cycles_done", "N_liq", "u_pore_max",
            "r_u_max", "sig_v_min", "eps_v_end"),
}
COMPARISON_COLUMNS = ["metric", "model", "value", "unit", "reference", "difference", "note"]
#: the metrics that measure stiffness at small strains (labelled for a model without small-strain stiffness)
SMALL_STRAIN_METRICS = ("E_sec_1e-5", "G_sec_1e-5", "G0", "G_sec_first", "G_sec_last", "damping_first",
                        "damping_last")
#: the note of such a metric; the note of a value that needs none (a CSV cell is never empty: it would read as NaN)
WITHOUT_SMALL_STRAIN = "without small-strain stiffness"
NO_NOTE = "-"


def comparison(rows: list, names, labels: dict | None = None, notes: list | None = None):
    """The side-by-side table: one row per metric and model (metrics in the order of ``names``, models in the run's
    order) with the value, its unit, and the difference to the first model (``reference``: the first model of the
    run that has this metric; differences within round-off, 1e-12 of the values, are 0). ``rows``: (model, values,
    missing) per model. A model without a value is left out of that metric; the table's ``attrs["left_out"]`` says
    why ({model: {metric: reason}}). ``labels`` {model: {metric: note}} fills the ``note`` column (a value that is
    not what its name alone says: a small-strain stiffness of a model without one, a set calibrated at another
    density); ``notes``: the footnotes that explain them (``attrs["notes"]``, printed below the table)."""
    import pandas as pd

    labels = labels or {}
    records = []
    for name in names:
        have = [(model, values[name]) for model, values, _ in rows if name in values]
        if not have:
            continue
        ref = float(have[0][1])
        for model, x in have:
            d = float(x) - ref
            if abs(d) <= 1e-12 * max(abs(float(x)), abs(ref)):  # equal up to round-off
                d = 0.0
            records.append({"metric": name, "model": model, "value": float(x), "unit": UNITS[name],
                            "reference": have[0][0], "difference": d,
                            "note": labels.get(model, {}).get(name, NO_NOTE)})
    table = pd.DataFrame(records, columns=COMPARISON_COLUMNS)
    table.attrs["left_out"] = {model: dict(missing) for model, _, missing in rows if missing}
    table.attrs["notes"] = list(notes or [])
    return table


def partner_labels(results, names) -> tuple[dict, list]:
    """({model: {metric: note}}, footnotes) for the models of a comparison that are not like-for-like partners in
    some of its numbers: small-strain stiffness of a model without any (:data:`SMALL_STRAIN_METRICS`), and every
    number of a parameter set calibrated at one density that the run starts far from (``Result.calibrated_at``)."""
    labels, notes = {}, []
    for r in results:
        m = r.model
        if not getattr(m, "small_strain_stiffness", True):
            mine = [n for n in names if n in SMALL_STRAIN_METRICS]
            if mine:
                labels.setdefault(m.label, {}).update({n: WITHOUT_SMALL_STRAIN for n in mine})
                igs = any(e.name == "igs" for e in m.effects)
                notes.append(f"{m.label}: {', '.join(mine)} {WITHOUT_SMALL_STRAIN}: no intergranular strain, so its "
                             f"stiffness at small strains is the tangent L of large-strain loading (PHYSICS §H3)"
                             + (f"; {m.name}+igs has one" if igs else ""))
        cal = getattr(r, "calibrated_at", None)
        if cal and cal["far"]:
            text = f"set calibrated at e = {cal['e']:g}, run from e0 = {cal['e0']:g}"
            for n in names:
                old = labels.setdefault(m.label, {}).get(n)
                labels[m.label][n] = f"{old}; {text}" if old else text
            notes.append(f"{m.label}: its parameter set describes the sand at e = {cal['e']:g} whatever e0 (calibrated "
                         f"at one density; its equation does not follow e), here beside models run from e0 = "
                         f"{cal['e0']:g}")
    return labels, notes


def compare_metrics(test: str, df, run=None):
    """The comparison table of ``gshlab compare TEST`` (:func:`comparison`) for the long table ``df``; with the
    ``run`` (its models and start) the numbers of its runs (located on their solutions: :func:`numbers`) and the
    probe metrics; without it, the numbers a run recorded in the table's metadata (``df.attrs["gshlab"]``,
    ``runs[].metrics``) where it has them, else those of the rows."""
    rows = []
    results = {r.model.label: r for r in getattr(run, "results", ())}
    recorded = {r.get("model"): r for r in (getattr(df, "attrs", {}).get("gshlab") or {}).get("runs", ())
                if "metrics" in r}
    for model, g in df.groupby("model", sort=False):
        if model in results:
            values, missing = numbers(test, results[model])
        elif model in recorded and not results and _same_rows(recorded[model], g):
            values, missing = dict(recorded[model]["metrics"]), dict(recorded[model]["metrics_missing"])
        else:
            values, missing = NUMBERS[test]({c: g[c].to_numpy() for c in g.columns})
        if model in results:
            pv, pm = probe_numbers(results[model])
            values, missing = {**values, **pv}, {**missing, **pm}
        rows.append((model, values, missing))
    names = METRIC_NAMES[test] + (PROBE_METRICS if results else ())
    return comparison(rows, names, *partner_labels(results.values(), names))


def _same_rows(run: dict, g) -> bool:
    """Whether a table's rows of one model are still those its run wrote (its metadata then holds their numbers)."""
    return len(g) == run.get("metrics_rows")
