"""The continuous solution of a run: y(t) between its rows, as the integrator's steps give it.

The output rows are the steps' continuous extensions evaluated at the output times (gshlab.engine.steppers); a run
that keeps its solution (``simulate(..., keep_solution=True)``) keeps those extensions themselves, one piece per
accepted step, so that a number read off the run — a peak, a crossing, a minimum — can be located on the solution
instead of searched for among the rows: it is then the same whatever the rows (``--points``).

A piece of a Runge-Kutta step from t0 of size h holds for t0 ≤ t ≤ t1 (t1 < t0 + h where an event ended the step)
with θ = (t − t0)/h and the coefficient rows Q of :func:`gshlab.engine.steppers.prepare_dense`:

* first-same-as-last tableaus: y = Q0 + θQ1 + a[(1 − 2θ)Q1 + (θ − 1)Q2 + θQ3] + a²Q4, a = θ(θ − 1);
* collocation (radau5): y = Q0 + s[Q1 + (s − c2 + 1)(Q2 + (s − c1 + 1)Q3)] + Ω(θ)Q4, s = θ − 1, with the nodes c1, c2
  and the quartic Ω(θ) = ω1θ + ω2θ² + ω3θ³ + ω4θ⁴ of :func:`gshlab.engine.steppers._prepare_collocation_dense`;
* the others: y = Q0 + θQ2 + θ²Q3.

scipy's methods keep their own dense output (``OdeSolution``), one per segment. Segments follow each other in time:
the pieces are contiguous, and the solution is continuous (a segment starts from the state its predecessor ended
in) though its derivative may jump at a segment boundary (a kink of the loading).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import jit
from ..jit import kernel

#: the forms of a step's continuous extension (the module docstring): quadratic, cubic Hermite (first-same-as-last
#: tableaus), collocation
FORM_QUADRATIC, FORM_HERMITE, FORM_COLLOCATION = 0, 1, 2
_NO_NODES = np.zeros(6)


@dataclass
class StepPieces:
    """The kept steps of one segment of a Runge-Kutta integrator (times from the run's start)."""

    t0: np.ndarray  # (n,) start of each step
    h: np.ndarray  # (n,) its size
    t1: np.ndarray  # (n,) where it stops holding (t0 + h, or the event inside it)
    Q: np.ndarray  # (n, 5, ny) coefficient rows
    fsal: bool  # the cubic Hermite form (with the tableau's dense coefficients) or the quadratic
    #: a collocation method's (c1, c2, ω1, ω2, ω3, ω4) (the form of the module docstring), None for the others
    collocation: np.ndarray | None = None

    @property
    def start(self) -> float:
        return float(self.t0[0])

    @property
    def end(self) -> float:
        return float(self.t1[-1])

    def _index(self, t):
        return np.minimum(np.maximum(np.searchsorted(self.t0, t, side="right") - 1, 0), len(self.t0) - 1)

    def kernel_arrays(self) -> tuple:
        """(form, t0, h, Q, nodes): these steps as :func:`pieces_at` takes them."""
        form = FORM_COLLOCATION if self.collocation is not None else FORM_HERMITE if self.fsal else FORM_QUADRATIC
        nodes = _NO_NODES if self.collocation is None else np.ascontiguousarray(self.collocation, dtype=float)
        return form, self.t0, self.h, np.ascontiguousarray(self.Q), nodes

    def __call__(self, t: np.ndarray, derivative: bool = False) -> np.ndarray:
        k = self._index(t)
        if jit.active():  # compiled: one loop (the same operations as the array form below)
            form, t0, h, Q, nodes = self.kernel_arrays()
            out = np.empty((len(t), self.Q.shape[2]))
            pieces_at(form, derivative, t0, h, Q, nodes, np.ascontiguousarray(t, dtype=float), k, out)
            return out
        h = self.h[k]
        th = ((t - self.t0[k]) / h)[:, None]
        Q = self.Q[k]
        if self.collocation is not None:
            return self._collocation(Q, th, h, derivative)
        if not self.fsal:
            if derivative:
                return (Q[:, 2] + 2.0 * th * Q[:, 3]) / h[:, None]
            return Q[:, 0] + th * Q[:, 2] + th * th * Q[:, 3]
        d, f0, f1, bub = Q[:, 1], Q[:, 2], Q[:, 3], Q[:, 4]
        a = th * (th - 1.0)
        inner = (1.0 - 2.0 * th) * d + (th - 1.0) * f0 + th * f1
        if derivative:
            da = 2.0 * th - 1.0
            return (d + da * inner + a * (-2.0 * d + f0 + f1) + 2.0 * a * da * bub) / h[:, None]
        return Q[:, 0] + th * d + a * inner + a * a * bub

    def _collocation(self, Q, th, h, derivative):
        c1m1, c2m1, w1, w2, w3, w4 = self.collocation[0] - 1.0, self.collocation[1] - 1.0, *self.collocation[2:]
        s = th - 1.0
        u = Q[:, 2] + (s - c1m1) * Q[:, 3]
        v = Q[:, 1] + (s - c2m1) * u
        if derivative:
            dv = u + (s - c2m1) * Q[:, 3]
            dom = w1 + th * (2.0 * w2 + th * (3.0 * w3 + th * 4.0 * w4))
            return (v + s * dv + dom * Q[:, 4]) / h[:, None]
        om = th * (w1 + th * (w2 + th * (w3 + th * w4)))
        return Q[:, 0] + s * v + om * Q[:, 4]

    def knots(self) -> np.ndarray:
        """The step boundaries (start of each step and the last end)."""
        return np.append(self.t0, self.t1[-1])


@kernel(counted=False)
def pieces_at(form, derivative, t0, h, Q, nodes, t, k, out):
    """out[i] = y(t[i]) (``derivative``: dy/dt) on the kept step k[i] (start t0, size h, coefficient rows Q) in the
    extension's ``form`` (``nodes``: a collocation's c1, c2, ω1…ω4): :class:`StepPieces`' array form, place by place,
    with the same operations in the same order (the same numbers bit for bit; tests/test_located.py holds them
    equal)."""
    for i in range(t.size):
        j = k[i]
        hj = h[j]
        th = (t[i] - t0[j]) / hj
        if form == FORM_COLLOCATION:
            c1m1 = nodes[0] - 1.0
            c2m1 = nodes[1] - 1.0
            s = th - 1.0
            om = th * (nodes[2] + th * (nodes[3] + th * (nodes[4] + th * nodes[5])))
            dom = nodes[2] + th * (2.0 * nodes[3] + th * (3.0 * nodes[4] + th * 4.0 * nodes[5]))
            for m in range(out.shape[1]):
                u = Q[j, 2, m] + (s - c1m1) * Q[j, 3, m]
                v = Q[j, 1, m] + (s - c2m1) * u
                if derivative:
                    dv = u + (s - c2m1) * Q[j, 3, m]
                    out[i, m] = (v + s * dv + dom * Q[j, 4, m]) / hj
                else:
                    out[i, m] = Q[j, 0, m] + s * v + om * Q[j, 4, m]
        elif form == FORM_HERMITE:
            a = th * (th - 1.0)
            da = 2.0 * th - 1.0
            for m in range(out.shape[1]):
                d = Q[j, 1, m]
                inner = (1.0 - 2.0 * th) * d + (th - 1.0) * Q[j, 2, m] + th * Q[j, 3, m]
                if derivative:
                    out[i, m] = (d + da * inner + a * (-2.0 * d + Q[j, 2, m] + Q[j, 3, m])
                                 + 2.0 * a * da * Q[j, 4, m]) / hj
                else:
                    out[i, m] = Q[j, 0, m] + th * d + a * inner + a * a * Q[j, 4, m]
        else:
            for m in range(out.shape[1]):
                if derivative:
                    out[i, m] = (Q[j, 2, m] + 2.0 * th * Q[j, 3, m]) / hj
                else:
                    out[i, m] = Q[j, 0, m] + th * Q[j, 2, m] + th * th * Q[j, 3, m]


@dataclass
class ScipyPiece:
    """The dense output of one ``solve_ivp`` call (times from the run's start)."""

    offset: float
    sol: object  # scipy.integrate.OdeSolution over [0, end − offset]
    start: float
    end: float

    def __call__(self, t: np.ndarray, derivative: bool = False) -> np.ndarray:
        tau = np.clip(t - self.offset, self.sol.t_min, self.sol.t_max)
        if not derivative:
            return np.asarray(self.sol(tau)).T
        # OdeSolution has no derivative: a central difference of its interpolant inside the step (one-sided at the
        # step's ends), 1e-4 of the step wide: the interpolant is a polynomial there
        ts = np.asarray(self.sol.ts, float)
        k = np.clip(np.searchsorted(ts, tau, side="right") - 1, 0, len(ts) - 2)
        a, b = ts[k], ts[k + 1]
        d = 1e-4 * (b - a)
        lo, hi = np.maximum(tau - d, a), np.minimum(tau + d, b)
        return (np.asarray(self.sol(hi)) - np.asarray(self.sol(lo))).T / (hi - lo)[:, None]

    def knots(self) -> np.ndarray:
        ts = np.asarray(self.sol.ts, float) + self.offset
        return ts[(ts >= self.start) & (ts <= self.end)]


def shifted(piece, t0: float):
    """A piece with its times moved by t0 (a segment's pieces, timed from its start, to the run's times)."""
    from dataclasses import replace

    if isinstance(piece, StepPieces):
        return replace(piece, t0=piece.t0 + t0, t1=piece.t1 + t0)
    return replace(piece, offset=piece.offset + t0, start=piece.start + t0, end=piece.end + t0)


@dataclass
class Solution:
    """y(t) of a run from its start to its last row: the kept pieces of every segment, in order."""

    pieces: list = field(default_factory=list)

    @property
    def start(self) -> float:
        return self.pieces[0].start

    @property
    def end(self) -> float:
        return self.pieces[-1].end

    def __call__(self, t, derivative: bool = False) -> np.ndarray:
        """States (len(t), ny) at the times t (clipped to [start, end]); ``derivative``: dy/dt instead (the right
        derivative at a segment boundary)."""
        t = np.minimum(np.maximum(np.atleast_1d(np.asarray(t, dtype=float)), self.start), self.end)
        if len(self.pieces) == 1:
            return self.pieces[0](t, derivative)
        starts = np.array([p.start for p in self.pieces])
        which = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.pieces) - 1)
        out = None
        for k in np.unique(which):
            sel = which == k
            y = self.pieces[k](t[sel], derivative)
            if out is None:
                out = np.empty((len(t), y.shape[1]))
            out[sel] = y
        return out

    def knots(self) -> np.ndarray:
        """Every step boundary of the run, in order."""
        if len(self.pieces) == 1:
            knots = self.pieces[0].knots()
            if (knots[1:] > knots[:-1]).all():  # already np.unique's: sorted, no repeats
                return knots
        return np.unique(np.concatenate([p.knots() for p in self.pieces]))
