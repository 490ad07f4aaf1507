"""The refinements of a located number, compiled: the grid search for a largest value and the Illinois root of
:mod:`gshlab.tests_lab.metrics` (``_largest_steps``, ``_root_steps``) run on one piece of a kept solution in one call.

A located number is first bracketed among samples of the solution, then refined inside the bracket round by round;
in Python each round is a trip through the searches' generators and an evaluation of the columns (~70 µs for a vw
triaxial, 6 to 7 rounds a refinement, some 14 refinements a run). Here a refinement evaluates the same places with
the same operations in one loop — the step's extension (:func:`gshlab.engine.solution.pieces_at`), the model's
stress (:func:`gshlab.engine.rhs.stress_rows`) and the column function in the order of
:func:`gshlab.tensor.axisym_columns` — so that it finds the same place and value bit for bit
(tests/test_located.py holds them equal). The column functions it knows are the ``F_*`` codes below; a number on
any other column (the DSS columns, a lab column it does not know) is refined in Python.
"""
from __future__ import annotations

import numpy as np

from ..jit import kernel
from .rhs import stress_rows
from .solution import pieces_at

#: the functions of the columns a refinement evaluates: q, p, η = q/p (0 where p = 0), σ_a, |η| where p > 0 (else
#: 0), |q − ref|, |ε_a|, the dilatancy −dε_v/|dε_a| of the solution's derivative (|dε_a| at least 1e-300) and the
#: undrained triaxial's u_pore = σ_r(start) − σ_r (:func:`gshlab.tests_lab.common.pore_pressure`)
F_Q, F_P, F_ETA, F_SIG_A, F_ABS_RATIO, F_ABS_DQ, F_ABS_EPS_A, F_DILATANCY, F_U_PORE = range(9)
#: what a refinement does: the place of the largest value of sign·f, or the root of f − level
LARGEST, ROOT = 0, 1


@kernel(counted=False)
def column_values(what, ref, form, t0, h, Q, nodes, start, end, mid, par, flags, s0, x, n, tc, k, Y, S, v):
    """v[i] = the column function ``what`` at the places x[i], i < n, on the kept steps (t0, h, Q, nodes; ``form``
    of :func:`pieces_at`) of the piece that holds them, clipped to the solution's [start, end] as
    :class:`gshlab.engine.solution.Solution` clips, with the model (mid, par, flags) for the stress (s0: the stress
    at the run's start); tc, k, Y, S: scratch (clipped places, steps, states, stresses)."""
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
    derivative = what == F_DILATANCY
    pieces_at(form, derivative, t0, h, Q, nodes, tc[:n], k[:n], Y[:n])
    if derivative:
        for i in range(n):
            d0 = abs(Y[i, 0])
            v[i] = -(Y[i, 0] + Y[i, 1] + Y[i, 2]) / (d0 if d0 >= 1e-300 or d0 != d0 else 1e-300)
        return
    if what == F_ABS_EPS_A:
        for i in range(n):
            v[i] = abs(Y[i, 0])
        return
    stress_rows(mid, par, flags, Y[:n], S[:n])
    for i in range(n):
        sig_a = S[i, 0]
        q = sig_a - 0.5 * (S[i, 1] + S[i, 2])
        p = (S[i, 0] + S[i, 1] + S[i, 2]) / 3.0
        if what == F_Q:
            v[i] = q
        elif what == F_P:
            v[i] = p
        elif what == F_ETA:
            v[i] = q / p if abs(p) > 0.0 else 0.0
        elif what == F_SIG_A:
            v[i] = sig_a
        elif what == F_ABS_RATIO:
            v[i] = abs(q / p) if p > 0.0 else 0.0
        elif what == F_ABS_DQ:
            v[i] = abs(q - ref)
        else:  # F_U_PORE
            v[i] = 0.5 * (s0[1] + s0[2]) - 0.5 * (S[i, 1] + S[i, 2])


@kernel(counted=False)
def refine(task, what, ref, sign, level, a, b, fa, fb, tol, form, t0, h, Q, nodes, start, end, mid, par, flags, s0,
           x, tc, k, Y, S, v, out):
    """``task`` LARGEST: out = (x, sign·f(x)) where sign·f is largest on [a, b] — LOCATE_POINTS (x.size) places a
    round, the bracket narrowed to the two intervals around the best, to ``tol`` (``_largest_steps``). ROOT: out[0]
    = the root of f − level between a (f − level = fa < 0) and b (fb ≥ 0) by the Illinois method to ``tol``
    (``_root_steps``). f: the column function ``what`` (:func:`column_values`, the other arguments its own)."""
    if task == LARGEST:
        m = x.size
        x_best = a
        v_best = -np.inf
        for _ in range(100):
            hh = (b - a) / (m + 1)
            for i in range(m):
                x[i] = (i + 1.0) * hh + a
            column_values(what, ref, form, t0, h, Q, nodes, start, end, mid, par, flags, s0, x, m, tc, k, Y, S, v)
            j = 0  # np.argmax: the first largest, or the first NaN
            best = sign * v[0]
            if best == best:
                for i in range(1, m):
                    w = sign * v[i]
                    if w != w:
                        j = i
                        best = w
                        break
                    if w > best:
                        j = i
                        best = w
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
        column_values(what, ref, form, t0, h, Q, nodes, start, end, mid, par, flags, s0, x, 1, tc, k, Y, S, v)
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
