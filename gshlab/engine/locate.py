"""The refinements of a located number, compiled: the grid search for a largest value and the Illinois root of
:mod:`gshlab.tests_lab.metrics` (``_largest_steps``, ``_root_steps``) run on a kept solution in one call, and
the searches of a triaxial or oedometer run's numbers around them (:func:`triaxial`, :func:`oedometer`).

A located number is first bracketed among samples of the solution, then refined inside the bracket round by round;
in Python each round is a trip through the searches' generators and an evaluation of the columns (~70 µs for a vw
triaxial, 6 to 7 rounds a refinement, some 14 refinements a run). Here a refinement evaluates the same places with
the same operations in one loop — the step's extension (:func:`gshlab.engine.solution.pieces_at`), the model's
stress (:func:`gshlab.engine.rhs.stress_rows`) and the column function in the order of
:func:`gshlab.tensor.axisym_columns` — so that it finds the same place and value bit for bit
(tests/test_located.py holds them equal). The column functions it knows are the ``F_*`` codes below; a number on
any other column (the DSS columns, a lab column it does not know) is refined in Python.

A triaxial run's numbers (the headline's and the test's: some nine refinements, their brackets among ~140 samples,
the values at the places found) cost ~1 ms through the searches in Python even with each refinement compiled;
:func:`triaxial` runs those searches themselves, step for step the same, in one call (~0.1 ms for a vw run), and
:func:`oedometer` an oedometer run's.

The kernels take the solution as one tuple ``sol`` = (forms, nodes, kinds, t0, h, Q, start, end, mid, par, flags,
s0): the kept steps of all its pieces one after another (t0, h, Q; a place finds its step among them as
:class:`gshlab.engine.solution.Solution` finds its piece, then its step), each step's kind of continuous extension
(``kinds``: a row of ``forms``, the :func:`pieces_at` form, and of ``nodes``, its nodes), the solution's ends, the
model (mid, par, flags) and the stress at the run's start; and their scratch as ``work`` = (x, tc, k, Y, S, v):
LOCATE_POINTS places, clipped places, steps, states, stresses and values.
"""
from __future__ import annotations

import numpy as np

from ..jit import kernel
from .rhs import stress_rows
from .solution import pieces_at

#: the functions of the columns a refinement evaluates: q, p, η = q/p (0 where p = 0), σ_a, |η| where p > 0 (else
#: 0), |q − ref|, |ε_a|, the dilatancy −dε_v/|dε_a| of the solution's derivative (|dε_a| at least 1e-300) and the
#: undrained triaxial's u_pore = σ_r(start) − σ_r (:func:`gshlab.tests_lab.common.pore_pressure`); ε_a, ε_v and the
#: void ratio e
F_Q, F_P, F_ETA, F_SIG_A, F_ABS_RATIO, F_ABS_DQ, F_ABS_EPS_A, F_DILATANCY, F_U_PORE, F_EPS_A, F_EPS_V, F_E = range(12)
#: what a refinement does: the place of the largest value of sign·f, or the root of f − level
LARGEST, ROOT = 0, 1
#: small integers as a kernel reads them at run time (``_RT[F_Q]``): a function code, task or count that one kernel
#: passes to another as a constant would have numba compile the callee — and every kernel it calls in turn — once
#: for each value (it types a constant argument as that literal value)
_RT = np.arange(16)


@kernel(counted=False)
def column(what, ref, Y, S, s0, i):
    """The column function ``what`` of the row i: Y the states (for F_DILATANCY their derivative), S their stresses
    (not read by F_ABS_EPS_A, F_EPS_A, F_EPS_V, F_E and F_DILATANCY), s0 the stress at the run's start."""
    if what == F_DILATANCY:
        d0 = abs(Y[i, 0])
        return -(Y[i, 0] + Y[i, 1] + Y[i, 2]) / (d0 if d0 >= 1e-300 or d0 != d0 else 1e-300)
    if what == F_ABS_EPS_A:
        return abs(Y[i, 0])
    if what == F_EPS_A:
        return Y[i, 0]
    if what == F_EPS_V:
        return Y[i, 0] + Y[i, 1] + Y[i, 2]
    if what == F_E:
        return Y[i, 6]
    sig_a = S[i, 0]
    q = sig_a - 0.5 * (S[i, 1] + S[i, 2])
    p = (S[i, 0] + S[i, 1] + S[i, 2]) / 3.0
    if what == F_Q:
        return q
    if what == F_P:
        return p
    if what == F_ETA:
        return q / p if abs(p) > 0.0 else 0.0
    if what == F_SIG_A:
        return sig_a
    if what == F_ABS_RATIO:
        return abs(q / p) if p > 0.0 else 0.0
    if what == F_ABS_DQ:
        return abs(q - ref)
    return 0.5 * (s0[1] + s0[2]) - 0.5 * (S[i, 1] + S[i, 2])  # F_U_PORE


@kernel(counted=False)
def states(derivative, stress, sol, x, n, tc, k, Y, S):
    """Y[i] = the state of the solution ``sol`` at the places x[i], i < n (``derivative``: its rate), clipped to
    its [start, end] as :class:`gshlab.engine.solution.Solution` clips; ``stress``: S[i] its stress; tc, k: scratch
    (clipped places, steps)."""
    forms, nodes, kinds, t0, h, Q, start, end, mid, par, flags, s0 = sol
    last = t0.size - 1
    for i in range(n):
        t = x[i]
        if t < start:
            t = start
        if t > end:
            t = end
        tc[i] = t
        j = np.searchsorted(t0, t, side="right") - 1
        k[i] = 0 if j < 0 else last if j > last else j
    kind = kinds[k[0]]
    one = True
    for i in range(1, n):
        if kinds[k[i]] != kind:
            one = False
            break
    if one:  # the places' steps are of one kind (every step of a solution of one piece)
        pieces_at(forms[kind], derivative, t0, h, Q, nodes[kind], tc[:n], k[:n], Y[:n])
    else:
        for i in range(n):
            kind = kinds[k[i]]
            pieces_at(forms[kind], derivative, t0, h, Q, nodes[kind], tc[i:i + 1], k[i:i + 1], Y[i:i + 1])
    if stress:
        stress_rows(mid, par, flags, Y[:n], S[:n])


@kernel(counted=False)
def column_values(what, ref, sol, x, n, tc, k, Y, S, v):
    """v[i] = the column function ``what`` (:func:`column`) at the places x[i], i < n, of the solution ``sol``
    (:func:`states`; the other arguments are its own)."""
    derivative = what == F_DILATANCY
    stress = not (derivative or what == F_ABS_EPS_A or what == F_EPS_A or what == F_EPS_V or what == F_E)
    states(derivative, stress, sol, x, n, tc, k, Y, S)
    for i in range(n):
        v[i] = column(what, ref, Y, S, sol[11], i)


@kernel(counted=False)
def _first_largest(v, sign, n):
    """np.argmax of sign·v[:n]: the first largest, or the first NaN."""
    j = 0
    best = sign * v[0]
    if best == best:
        for i in range(1, n):
            w = sign * v[i]
            if w != w:
                return i
            if w > best:
                j = i
                best = w
    return j


@kernel(counted=False)
def refine(task, what, ref, sign, level, a, b, fa, fb, tol, sol, work, out):
    """``task`` LARGEST: out = (x, sign·f(x)) where sign·f is largest on [a, b] — LOCATE_POINTS (x.size) places a
    round, the bracket narrowed to the two intervals around the best, to ``tol`` (``_largest_steps``). ROOT: out[0]
    = the root of f − level between a (f − level = fa < 0) and b (fb ≥ 0) by the Illinois method to ``tol``
    (``_root_steps``). f: the column function ``what`` (:func:`column_values`) of the solution ``sol``; ``work``:
    scratch (the module docstring)."""
    x, tc, k, Y, S, v = work
    if task == LARGEST:
        m = x.size
        x_best = a
        v_best = -np.inf
        for _ in range(100):
            hh = (b - a) / (m + 1)
            for i in range(m):
                x[i] = (i + 1.0) * hh + a
            column_values(what, ref, sol, x, m, tc, k, Y, S, v)
            j = _first_largest(v, sign, m)
            best = sign * v[j]
            if best >= v_best:
                x_best = x[j]
                v_best = best
            lo = x_best - hh
            hi = x_best + hh
            if lo > a:
                a = lo
            if hi < b:
                b = hi
            if b - a <= tol:
                break
        out[0] = x_best
        out[1] = v_best
        return
    side = 0
    probed = False
    for _ in range(200):
        if fb == 0.0 or b - a <= tol:
            break
        xr = b - fb * (b - a) / (fb - fa)
        near = not (a + 0.5 * tol < xr < b - 0.5 * tol)
        if near and not probed:
            xr = a + 0.5 * tol if xr - a < b - xr else b - 0.5 * tol
        elif near:
            xr = 0.5 * (a + b)
        probed = near
        x[0] = xr
        column_values(what, ref, sol, x, _RT[1], tc, k, Y, S, v)
        fx = v[0] - level
        if fx >= 0.0:
            b = xr
            fb = fx
            if side == 1:
                fa *= 0.5
            side = 1
        else:
            a = xr
            fa = fx
            if side == -1:
                fb *= 0.5
            side = -1
    out[0] = b


# ------------------------------------------------------------------------------- a triaxial or oedometer run's numbers
_EPS = float(np.finfo(float).eps)
#: the located numbers of a run in :func:`triaxial`'s and :func:`oedometer`'s ``out`` (NaN where a number has no
#: value): DONE 1 where the kernel found them all (0: a case it leaves to the searches in Python), the headline's
#: largest q, ε_a there, smallest q and largest η; the triaxial peak of |η| (value, place, 1 on a plateau, 1 rising
#: to the end) and q, p, ε_a, ε_v there; E50; the secant modulus at SMALL_STRAIN; the undrained smallest p, largest
#: u_pore, 1 where the phase transformation was found and q, p, ε_a there; the drained 1 where ε_a moved, largest
#: and last dilatancy; the oedometer's e where σ_a first reaches the middle of its loading (in log σ_a)
(T_DONE, T_Q_MAX, T_EPS_A_AT_Q_MAX, T_Q_MIN, T_ETA_MAX, T_PEAK, T_PEAK_T, T_PLATEAU, T_RISING, T_PEAK_Q, T_PEAK_P,
 T_PEAK_EPS_A, T_PEAK_EPS_V, T_E50, T_E_SEC, T_P_MIN, T_U_PORE_MAX, T_PT, T_PT_Q, T_PT_P, T_PT_EPS_A, T_DILATANCY,
 T_DILATANCY_MAX, T_DILATANCY_END, T_SIZE) = range(25)
O_E_AT_MID = T_PEAK
#: the columns of the samples (V of :func:`sampled`: one per function code)
N_COLUMNS = 12


@kernel(counted=False)
def _tolerance(a, b, rel):
    """``_tolerance`` of gshlab.tests_lab.metrics: rel of [a, b], no finer than four float spacings at its ends."""
    t = rel * (b - a)
    m = abs(b) if abs(b) > abs(a) else abs(a)
    u = 4.0 * _EPS * m
    return u if u > t else t


@kernel(counted=False)
def _extreme(f, ref, sign, ts, V, tol, sol, work, r):
    """(r[0], r[1]) = (t, f there) where sign·f is largest: the largest sample (at the places ts, values V[:, f]),
    refined between its neighbours and kept where it passes the sample by more than round-off (``extreme_search``)."""
    n = ts.size
    j = _first_largest(V[:, f], sign, n)
    t = ts[j]
    best = sign * V[j, f]
    lo = ts[j - 1 if j > 0 else 0]
    hi = ts[j + 1 if j + 1 < n else n - 1]
    if hi > lo:
        refine(_RT[LARGEST], f, ref, sign, 0.0, lo, hi, 0.0, 0.0, _tolerance(lo, hi, tol), sol, work, r)
        if r[1] > best + 4.0 * _EPS * abs(best):
            t = r[0]
            best = r[1]
    r[0] = t
    r[1] = sign * best


@kernel(counted=False)
def _crossing(f, ref, level, ts, V, tol, sol, work, r):
    """r[0] = the first t where f reaches ``level`` from below, bracketed by the samples and refined
    (``crossing_search``), with r[1] = 1; r[1] = 0 where no sample reaches it."""
    for i in range(ts.size):
        if V[i, f] - level >= 0.0:
            if i == 0:
                r[0] = ts[0]
            else:
                lo = ts[i - 1]
                hi = ts[i]
                refine(_RT[ROOT], f, ref, 1.0, level, lo, hi, V[i - 1, f] - level, V[i, f] - level,
                       _tolerance(lo, hi, tol), sol, work, r)
            r[1] = 1.0
            return
    r[1] = 0.0


@kernel(counted=False)
def _value(f, ref, t, sol, work):
    """The column function f at the place t."""
    x, tc, k, Y, S, v = work
    x[0] = t
    column_values(f, ref, sol, x, _RT[1], tc, k, Y, S, v)
    return v[0]


@kernel(counted=False)
def sampled(ts, q0, samples, sol):
    """The samples (scratch ``samples`` = (Ys, Ds, Ss, V, tcs, ks)): the states Ys, their rates Ds and stresses Ss of
    the solution ``sol`` at the places ts, and V[i, f] every column function f there (q0: the reference of
    F_ABS_DQ); tcs, ks: clipped places and steps."""
    Ys, Ds, Ss, V, tcs, ks = samples
    n = ts.size
    no, yes = _RT[0] == 1, _RT[1] == 1  # False and True as run-time values (_RT)
    states(no, yes, sol, ts, n, tcs, ks, Ys, Ss)
    states(yes, no, sol, ts, n, tcs, ks, Ds, Ss)
    for i in range(n):
        for f in range(N_COLUMNS):
            V[i, f] = column(f, q0, Ds if f == F_DILATANCY else Ys, Ss, sol[11], i)


@kernel(counted=False)
def _headline(ts, V, ext, sol, work, r, out):
    """``out`` all NaN (DONE 0), then the headline's numbers (``headline`` of gshlab.tests_lab.metrics): the largest
    q and ε_a there, the smallest q, the largest η."""
    for j in range(out.size):
        out[j] = np.nan
    out[T_DONE] = 0.0
    _extreme(_RT[F_Q], 0.0, 1.0, ts, V, ext, sol, work, r)
    out[T_Q_MAX] = r[1]
    out[T_EPS_A_AT_Q_MAX] = _value(_RT[F_EPS_A], 0.0, r[0], sol, work)
    _extreme(_RT[F_Q], 0.0, -1.0, ts, V, ext, sol, work, r)
    out[T_Q_MIN] = r[1]
    _extreme(_RT[F_ETA], 0.0, 1.0, ts, V, ext, sol, work, r)
    out[T_ETA_MAX] = r[1]


@kernel(counted=False)
def oedometer(ts, mid, tols, samples, sol, work, r, out):
    """The located numbers of an oedometer run (``headline``'s and ``oedometer_search``'s) in ``out``: the headline's
    and, where mid > 0, e where σ_a first reaches ``mid`` (O_E_AT_MID); the rest as :func:`triaxial`."""
    V = samples[3]  # the samples' column values
    sampled(ts, 0.0, samples, sol)
    _headline(ts, V, tols[0], sol, work, r, out)
    if mid > 0.0:
        _crossing(_RT[F_SIG_A], 0.0, mid, ts, V, tols[1], sol, work, r)
        if r[1] == 0.0:
            return
        out[O_E_AT_MID] = _value(_RT[F_E], 0.0, r[0], sol, work)
    out[T_DONE] = 1.0


@kernel(counted=False)
def triaxial(ts, q0, floor, small, undrained, tols, samples, sol, work, r, out):
    """The located numbers of a triaxial run on the kept steps of its solution ``sol``, in ``out`` (the T_*
    places): the searches of gshlab.tests_lab.metrics (``headline``'s and ``triaxial_search``'s) on the samples at
    the places ts, refined by :func:`refine` — the same samples, brackets and refinements, so the same numbers bit
    for bit. q0: q at the start; floor: the turn of p that counts (``turn_search``); small: the secant modulus'
    strain (0: the rows do not resolve it); tols: EXTREME_TOL, LOCATE_TOL, PLATEAU, PLATEAU_SPAN; samples: scratch
    (Ys, Ds, Ss, V, tcs, ks) for the samples' states, rates, stresses, column values (N_COLUMNS), clipped places and
    steps; work: :func:`refine`'s scratch; r: scratch (2)."""
    n = ts.size
    ext, loc, plateau_rel, span = tols[0], tols[1], tols[2], tols[3]
    Ds, V = samples[1], samples[3]  # the samples' rates and column values
    sampled(ts, q0, samples, sol)
    _headline(ts, V, ext, sol, work, r, out)
    # the peak of |η| (``peak_search``): its largest value, or where a plateau to the end begins
    _extreme(_RT[F_ABS_RATIO], 0.0, 1.0, ts, V, ext, sol, work, r)
    t_max = r[0]
    v_max = r[1]
    t_peak = t_max
    plateau = False
    if v_max > 0.0:
        band = v_max * (1.0 - plateau_rel)
        _crossing(_RT[F_ABS_RATIO], 0.0, band, ts, V, loc, sol, work, r)
        if r[1] > 0.0 and ts[n - 1] - r[0] >= span * (ts[n - 1] - ts[0]):
            plateau = True
            for i in range(n):
                if ts[i] > r[0] and not V[i, F_ABS_RATIO] >= band:
                    plateau = False
                    break
            if plateau:
                t_peak = r[0]
    out[T_PEAK] = v_max
    out[T_PEAK_T] = t_peak
    out[T_PLATEAU] = 1.0 if plateau else 0.0
    out[T_RISING] = 1.0 if not plateau and t_max >= ts[n - 1] else 0.0
    out[T_PEAK_Q] = _value(_RT[F_Q], 0.0, t_peak, sol, work)
    out[T_PEAK_P] = _value(_RT[F_P], 0.0, t_peak, sol, work)
    out[T_PEAK_EPS_A] = _value(_RT[F_EPS_A], 0.0, t_peak, sol, work)
    out[T_PEAK_EPS_V] = _value(_RT[F_EPS_V], 0.0, t_peak, sol, work)
    # E50: half the largest change of q over the axial strain where q has changed by half of it
    _extreme(_RT[F_ABS_DQ], q0, 1.0, ts, V, ext, sol, work, r)
    dq_max = r[1]
    if dq_max > 0.0:
        _crossing(_RT[F_ABS_DQ], q0, 0.5 * dq_max, ts, V, loc, sol, work, r)
        if r[1] == 0.0:
            return
        strain = abs(_value(_RT[F_EPS_A], 0.0, r[0], sol, work))
        if strain > 0.0:
            out[T_E50] = 0.5 * dq_max / strain
    # the secant modulus where |ε_a| first reaches ``small``
    if small > 0.0:
        _crossing(_RT[F_ABS_EPS_A], 0.0, small, ts, V, loc, sol, work, r)
        if r[1] == 0.0:
            return
        out[T_E_SEC] = abs(_value(_RT[F_Q], 0.0, r[0], sol, work) - q0) / small
    if undrained:
        _extreme(_RT[F_P], 0.0, -1.0, ts, V, ext, sol, work, r)
        out[T_P_MIN] = r[1]
        _extreme(_RT[F_U_PORE], 0.0, 1.0, ts, V, ext, sol, work, r)
        out[T_U_PORE_MAX] = r[1]
        # the phase transformation (``turn_search`` of p): the first minimum after a fall that p rises from
        out[T_PT] = 0.0
        top = 0
        low = -1
        for i in range(1, n):
            p = V[i, F_P]
            if low < 0:
                if p > V[top, F_P]:
                    top = i
                elif V[top, F_P] - p > floor:
                    low = i
            elif p < V[low, F_P]:
                low = i
            elif p - V[low, F_P] > floor:
                a = ts[low - 1]
                b = ts[low + 1 if low + 1 < n else n - 1]
                refine(_RT[LARGEST], _RT[F_P], 0.0, -1.0, 0.0, a, b, 0.0, 0.0, _tolerance(a, b, ext), sol, work, r)
                w = -V[low, F_P]
                t_pt = r[0] if r[1] > w + 4.0 * _EPS * abs(w) else ts[low]
                out[T_PT] = 1.0
                out[T_PT_Q] = _value(_RT[F_Q], 0.0, t_pt, sol, work)
                out[T_PT_P] = _value(_RT[F_P], 0.0, t_pt, sol, work)
                out[T_PT_EPS_A] = _value(_RT[F_EPS_A], 0.0, t_pt, sol, work)
                break
    else:
        # the dilatancy −dε_v/|dε_a| where ε_a moves: its largest value and its last sample's
        last = -1
        for i in range(n):
            if abs(Ds[i, 0]) > 0.0:
                last = i
        out[T_DILATANCY] = 0.0
        if last >= 0:
            _extreme(_RT[F_DILATANCY], 0.0, 1.0, ts, V, ext, sol, work, r)
            out[T_DILATANCY] = 1.0
            out[T_DILATANCY_MAX] = r[1]
            out[T_DILATANCY_END] = -(Ds[last, 0] + Ds[last, 1] + Ds[last, 2]) / abs(Ds[last, 0])
    out[T_DONE] = 1.0
