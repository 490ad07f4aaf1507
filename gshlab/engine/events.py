"""Stop conditions and model limits: one event function G, and its root inside an accepted step; and the isotropic
stresses a step passes through.

G = max(dir·(f − value)/scale over the stop conditions, −margin over the model's limits, the engine's own limits:
the stress range and a void ratio above 0); a segment ends where G turns non-negative. A step also ends where the
stress deviator turns through zero (an undrained reversal crosses the isotropic axis mid-segment): the Lode angle is
undefined there, so rate forms that depend on it have a kink there. Roots are located by the Illinois method on the step fraction θ, recomputing the
step from its start to θ·h — exact for any method (the state at the root is a real step).
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from ..jit import kernel
from ..models import dispatch
from .path import EV_ABS, EV_RATIO
from .status import STATUS_OK
from .steppers import step

#: a segment's stop conditions (one row each) and the model's number of margins: ``kind`` (path.EV_*), the
#: functionals ``c1``, ``c2`` over [σ, ε, e] (the ratio kind is c1·x / c2·x), the ``value`` and ``direction``
#: (+1: stop at f ≥ value, −1: at f ≤ value), the ``scale`` that makes g dimensionless, and ``n_margins``
EventSpec = namedtuple("EventSpec", ["kind", "c1", "c2", "value", "direction", "scale", "n_margins"])

#: |σ| (kPa) beyond which a run stops at the named limit "stress_range": 1 GPa is far past grain crushing, so a
#: model that gets there (e.g. a dilatant hypoplastic sand sheared undrained, whose p grows exponentially) has left
#: the range of any element test
STRESS_RANGE = 1.0e6
#: the engine's limits after the model's, in the order of the event index: |σ| ≤ STRESS_RANGE, and e > 0 — no
#: packing of grains is denser than the grains themselves, so a void ratio reaching 0 ends a run whatever the model
#: (one that tracks e without using it included)
ENGINE_LIMITS = ("stress_range", "void_ratio")
#: the void ratio at which the limit "void_ratio" is met (located from above: the state written has e ≥ this)
VOID_RATIO_ZERO = 1e-9
MAX_ROOT_ITER = 80
ROOT_THETA_TOL = 1e-15  # the bracket on the step fraction is closed below this
ROOT_G_TOL = 1e-12  # an event value this close to zero (from above) is the root
ROOT_OF_EVENTS, ROOT_OF_DEVIATOR = 0, 1  # which function the root search is on
ISOTROPIC = 1e-9  # a deviator smaller than this fraction of |σ| counts as an isotropic stress
#: resolution of an isotropic crossing (step fraction, and deviator relative to the step's start): a kink left a
#: fraction δ before a step's end costs an error ∝ δ², far below any step's target at this δ
KINK_TOL = 1e-6


@kernel
def event_function(cp, ev, y):
    """G = max over stop conditions dir·(f − value)/scale and model limits −margin; returns (G, index).

    Index < number of stop conditions: that stop condition; then the model margins (index − nstops); then the
    engine's limits (ENGINE_LIMITS): nstops + nmargins the stress range (|σ| ≤ STRESS_RANGE), nstops + nmargins + 1
    the void ratio (e > VOID_RATIO_ZERO)."""
    mid, par, flags = cp.model_id, cp.params, cp.flags
    kind, c1, c2, val, direc, scale = ev.kind, ev.c1, ev.c2, ev.value, ev.direction, ev.scale
    nmarg = ev.n_margins
    e = y[6]
    q = y[7:]
    sig = np.empty(6)
    dispatch.stress(mid, par, flags, e, q, sig)
    gmax = -math.inf
    imax = -1
    nev = kind.size
    for i in range(nev):
        f1 = c1[i, 12] * e
        f2 = c2[i, 12] * e
        for k in range(6):
            f1 += c1[i, k] * sig[k] + c1[i, 6 + k] * y[k]
            f2 += c2[i, k] * sig[k] + c2[i, 6 + k] * y[k]
        if kind[i] == EV_ABS:
            f = abs(f1)
        elif kind[i] == EV_RATIO:
            f = f1 / f2 if f2 > 0.0 else math.copysign(1e300, f1) * direc[i]
        else:
            f = f1
        g = direc[i] * (f - val[i]) / scale[i]
        if g > gmax:
            gmax = g
            imax = i
    if nmarg > 0:
        marg = np.empty(nmarg)
        dispatch.margins(mid, par, flags, e, q, marg)
        for k in range(nmarg):
            g = -marg[k]
            if not math.isfinite(g):
                g = 1e300
            if g > gmax:
                gmax = g
                imax = nev + k
    # the engine's own limit, after the model's: no granular material carries a stress beyond STRESS_RANGE
    s2 = 0.0
    for k in range(6):
        s2 += sig[k] * sig[k]
    g = math.sqrt(s2) / STRESS_RANGE - 1.0
    if not math.isfinite(g):
        g = 1e300
    if g > gmax:
        gmax = g
        imax = nev + nmarg
    g = VOID_RATIO_ZERO - e if math.isfinite(e) else 1e300
    if g > gmax:
        gmax = g
        imax = nev + nmarg + 1
    return gmax, imax


@kernel
def deviator(cp, y, out):
    """out = dev σ of the state y (Mandel, kPa); returns |σ|."""
    dispatch.stress(cp.model_id, cp.params, cp.flags, y[6], y[7:], out)
    size = 0.0
    for k in range(6):
        size += out[k] * out[k]
    mean = (out[0] + out[1] + out[2]) / 3.0
    for k in range(3):
        out[k] -= mean
    return math.sqrt(size)


@kernel
def deviator_turn(cp, y, d0, scratch):
    """−dev σ(y)·d0/|d0|²: −1 at the state whose deviator is d0, ≥ 0 once the deviator has turned through zero."""
    deviator(cp, y, scratch)
    num = 0.0
    den = 0.0
    for k in range(6):
        num += scratch[k] * d0[k]
        den += d0[k] * d0[k]
    return -num / den


@kernel
def _g(cp, ev, y, which, d0, scratch):
    if which == ROOT_OF_EVENTS:
        return event_function(cp, ev, y)[0]
    return deviator_turn(cp, y, d0, scratch)


@kernel
def _illinois(cp, ev, tab, y, fy, h, g_lo, g_hi, D, sw, work, norm, y_root, which, d0, tol_theta, tol_g):
    """The Illinois iteration on the step fraction θ for the first root of G (``which`` ROOT_OF_EVENTS) or of
    :func:`deviator_turn` (ROOT_OF_DEVIATOR) inside the step y → sw.y1 of size h, g_lo < 0 at θ = 0 and g_hi ≥ 0 at
    θ = 1, until the bracket is narrower than tol_theta or the function below tol_g; each trial a step of θ·h from y
    (a trial step that fails counts as beyond the root). Writes the state at the returned θ (where the function is
    ≥ 0) into ``y_root``."""
    ny = y.size
    scratch = np.empty(6)
    th_lo = 0.0
    th_hi = 1.0
    g_at_hi = g_hi  # the function's value at th_hi (g_lo, g_hi are the Illinois weights, halved when one side sticks)
    for k in range(ny):
        y_root[k] = sw.y1[k]
    side = 0
    for it in range(MAX_ROOT_ITER):
        if th_hi - th_lo <= tol_theta or g_at_hi <= tol_g:
            break
        th = th_hi - g_hi * (th_hi - th_lo) / (g_hi - g_lo)
        if not (th_lo < th < th_hi):
            th = 0.5 * (th_lo + th_hi)
        yt, _, st = step(cp, tab, y, fy, th * h, D, sw, work, norm)
        gt = 1.0 if st != STATUS_OK else _g(cp, ev, yt, which, d0, scratch)
        if gt >= 0.0:
            th_hi = th
            g_hi = gt
            g_at_hi = gt
            if st == STATUS_OK:
                for k in range(ny):
                    y_root[k] = yt[k]
            if side == 1:
                g_lo *= 0.5
            side = 1
        else:
            th_lo = th
            g_lo = gt
            if side == -1:
                g_hi *= 0.5
            side = -1
    return th_hi


@kernel
def locate_event(cp, ev, tab, y, fy, h, g1, i1, D, sw, work, norm, y_event):
    """The first root of G inside the accepted step y → sw.y1 (of size h, G(y1) = g1 ≥ 0 at index i1).

    Writes the state at the located θ (where G ≥ 0) into ``y_event``; returns (θ, index)."""
    g0, _ = event_function(cp, ev, y)
    theta = _illinois(cp, ev, tab, y, fy, h, g0, g1, D, sw, work, norm, y_event, ROOT_OF_EVENTS, np.zeros(6),
                      ROOT_THETA_TOL, ROOT_G_TOL)
    _, i_ev = event_function(cp, ev, y_event)  # the index where G ≥ 0
    if i_ev < 0:
        i_ev = i1
    return theta, i_ev


@kernel
def isotropic_crossing(cp, ev, tab, y, fy, h, D, sw, work, norm, y_root):
    """Where the accepted step y → sw.y1 (size h) passes through an isotropic stress: (θ, searched), θ the step
    fraction of the crossing, found when the deviator has turned through zero by the step's end
    (:func:`deviator_turn` ≥ 0); ``searched`` says the search recomputed trial steps into ``sw`` (the caller must then
    recompute its step, to θ). The Lode angle is undefined at an isotropic stress, so a rate form that depends on it
    (vw's F) has a kink there, which the embedded estimates and the continuous extension would step across blind.
    ``y_root`` is scratch."""
    d0 = np.empty(6)
    scratch = np.empty(6)
    size = deviator(cp, y, d0)
    dev2 = 0.0
    for k in range(6):
        dev2 += d0[k] * d0[k]
    if math.sqrt(dev2) <= ISOTROPIC * size:
        return 1.0, False  # the step starts at an isotropic stress: its deviator has nowhere to turn from
    g1 = deviator_turn(cp, sw.y1, d0, scratch)
    if g1 < 0.0:
        return 1.0, False
    theta = _illinois(cp, ev, tab, y, fy, h, -1.0, g1, D, sw, work, norm, y_root, ROOT_OF_DEVIATOR, d0, KINK_TOL,
                      KINK_TOL)
    return theta, True
