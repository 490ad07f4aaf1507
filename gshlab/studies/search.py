"""The search of a calibration (:mod:`gshlab.studies.calibrate`): the coordinates the optimisers move, the starts of
the local fits, the global search, and the progress line.

**Coordinates.** The optimisers do not move the parameters themselves but coordinates in which the model's ordered
chains (vw: e_d0 < e_c0 < e_i0 and m_T ≤ m_R, :data:`gshlab.studies.admissible.ORDERS`) are bounds. A fitted member
of a chain whose neighbour below is fitted too is the fraction of the way from its lower limit (the larger of its own
lower bound and the member below) to its upper limit (the smallest of its own upper bound, the upper bounds of the
fitted members above it and the values of the fixed ones); every other parameter is its own coordinate, within its
bounds narrowed by the fixed members of its chain. Every point of the coordinates' box is then ordered, and
trust-region least squares slides along such a bound where a penalty wall would stop it: on a campaign of three
drained triaxial and two oedometer tests (benchmarks/calibration_bench.py) least squares in the parameters
themselves stops where e_i0 meets e_c0 at 2.4 times the cost of the parameters the data were made with, and in
these coordinates it reaches that cost from the same start. The other admissibility conditions (f_b's denominator,
each test's start void ratio inside [e_d, e_i]) remain penalties.

**Starts.** A local fit finds the minimum of the basin it starts in. The default search therefore first evaluates
a scrambled Sobol sample of the *exploration box* (the bounds where the user gave both, else the start value halved
and doubled, within the bounds; log-uniform where the box spans more than a factor 10) as one batch, and runs least
squares from the start values and then from the best sampled points, until two fits reach the same cost (within
AGREE) or ``starts`` fits have run; the best one is the result, and the report says how many fits reached it.
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

#: two local fits whose costs differ by less than this (relative) found the same minimum, for what the data can tell
AGREE = 0.01
#: how many local fits must agree before the search stops early
AGREEING = 2
#: default number of local fits, and sampled points of the exploration per fitted parameter
STARTS = 4
SAMPLES_PER_PARAMETER = 16
#: the exploration box of a parameter without two finite bounds: the start value divided and multiplied by this
NEIGHBOURHOOD = 2.0
#: a sampled dimension spanning more than this factor (positive bounds) is sampled log-uniformly
LOG_SPAN = 10.0
#: a parameter closer than this (relative to its range, or to the margin's scale) to a bound or to the edge of the
#: admissible set is reported as on it
EDGE = 1e-3


@dataclass
class _Link:
    """A fitted member of an ordered chain: its index, the index of the fitted member below (None: its lower limit
    is fixed), its fixed lower and upper limits, and whether the order is strict."""

    i: int
    prev: int | None
    floor: float
    ceiling: float
    strict: bool


class Coordinates:
    """The parameters ``x`` (public units) and the optimiser's coordinates ``u``; see the module's docstring."""

    def __init__(self, names, lo, hi, chains=(), values=None):
        self.names = list(names)
        self.lo, self.hi = np.array(lo, float), np.array(hi, float)
        values = values or {}
        idx = {n: i for i, n in enumerate(self.names)}
        self.links: list[_Link] = []
        for chain, strict in chains:
            for pos, name in enumerate(chain):
                if name not in idx:
                    continue
                i = idx[name]
                floor, prev = self.lo[i], None
                if pos:
                    below = chain[pos - 1]
                    if below in idx:
                        prev = idx[below]
                    elif below in values:
                        floor = max(floor, float(values[below]))
                ceiling = self.hi[i]
                for above in chain[pos + 1:]:
                    if above in idx:
                        ceiling = min(ceiling, self.hi[idx[above]])
                    elif above in values:
                        ceiling = min(ceiling, float(values[above]))
                self.links.append(_Link(i, prev, floor, ceiling, strict))
        self.fraction = np.zeros(len(self.names), bool)
        self.ulo, self.uhi = self.lo.copy(), self.hi.copy()
        lowest = {}  # the smallest value each chain member can take, given the ones below
        for link in self.links:
            least = max(link.floor, lowest.get(link.prev, -math.inf))
            lowest[link.i] = least
            if not least < link.ceiling:
                raise InputError(f"the bounds leave no admissible value of {self.names[link.i]}: it must lie above "
                                 f"{least:g} and below {link.ceiling:g} (the order of {self._chain_text(chains, link)})")
            if link.prev is None:
                self.ulo[link.i], self.uhi[link.i] = link.floor, link.ceiling
            else:
                self.fraction[link.i] = True
                self.ulo[link.i], self.uhi[link.i] = 0.0, (1.0 if math.isfinite(link.ceiling) else math.inf)

    def _chain_text(self, chains, link) -> str:
        name = self.names[link.i]
        for chain, strict in chains:
            if name in chain:
                return (" < " if strict else " <= ").join(chain)
        return name

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.ulo, self.uhi

    def _limits(self, link: _Link, x: np.ndarray) -> tuple[float, float]:
        low = link.floor if link.prev is None else max(link.floor, x[link.prev])
        return low, link.ceiling

    def to_x(self, u) -> np.ndarray:
        x = np.array(u, float)
        for link in self.links:
            if self.fraction[link.i]:
                low, high = self._limits(link, x)
                x[link.i] = low + u[link.i] * (high - low) if math.isfinite(high) else low + u[link.i]
        return x

    def to_u(self, x) -> np.ndarray:
        x = np.asarray(x, float)
        u = x.copy()
        for link in self.links:
            if self.fraction[link.i]:
                low, high = self._limits(link, x)
                if not math.isfinite(high):
                    u[link.i] = max(x[link.i] - low, 0.0)
                else:
                    u[link.i] = min(max((x[link.i] - low) / (high - low), 0.0), 1.0) if high > low else 0.0
        return u

    def scale(self, u) -> np.ndarray:
        """The characteristic size of each coordinate at ``u``: the value's magnitude (1 where it is 0), 1 for a
        fraction."""
        u = np.asarray(u, float)
        return np.where(self.fraction, 1.0, np.where(u != 0.0, np.abs(u), 1.0))

    def interior(self, u, share: float = EDGE) -> np.ndarray:
        """``u`` moved off its bounds where it is on one (or outside): to ``share`` of the larger of the value and
        the bound (of the box's width where that is smaller) inside. Trust-region reflective scales its steps by the
        distance to the bounds and would not leave one; a value further inside is not moved."""
        u = np.array(u, float)
        for j in range(len(u)):
            a, b = self.ulo[j], self.uhi[j]
            for bound, side in ((a, 1.0), (b, -1.0)):
                if not math.isfinite(bound):
                    continue
                size = max(abs(u[j]), abs(bound)) or 1.0
                d = share * (min(size, b - a) if math.isfinite(b - a) else size)
                if side * (u[j] - bound) < d:
                    u[j] = bound + side * d
        return u


def exploration_box(names, x0, lo, hi, bounded) -> tuple[np.ndarray, np.ndarray]:
    """Per parameter: the bounds where the user gave both (``bounded``: those names), else the start value divided
    and multiplied by NEIGHBOURHOOD (±1 around a start of 0), within the bounds."""
    blo, bhi = np.array(lo, float), np.array(hi, float)
    for j, n in enumerate(names):
        if n in bounded and math.isfinite(lo[j]) and math.isfinite(hi[j]):
            continue
        v = float(x0[j])
        a, b = (v / NEIGHBOURHOOD, v * NEIGHBOURHOOD) if v > 0 else \
            ((v * NEIGHBOURHOOD, v / NEIGHBOURHOOD) if v < 0 else (-1.0, 1.0))
        blo[j], bhi[j] = max(a, lo[j]), min(b, hi[j])
    return blo, bhi


def sample(box: Coordinates, n: int, seed: int) -> np.ndarray:
    """The first 2^k ≥ ``n`` points of a scrambled Sobol sequence in ``box`` (rows, in parameters): every coordinate uniform, or
    log-uniform where it spans more than LOG_SPAN of positive values, the fractions of the ordered chains uniform."""
    from scipy.stats import qmc

    d = len(box.names)
    s = qmc.Sobol(d, scramble=True, seed=seed).random_base2(max(math.ceil(math.log2(n)), 0)) if n else \
        np.zeros((0, d))
    a, b = box.ulo, box.uhi
    log = ~box.fraction & (a > 0) & (b > LOG_SPAN * a)
    u = np.where(log, a * np.power(np.where(log, b / np.where(log, a, 1.0), 1.0), s), a + s * (b - a))
    return np.array([box.to_x(row) for row in u])


def local_fit(residuals, jacobian, coords: Coordinates, x_start, budget: int) -> dict:
    """Trust-region reflective least squares in ``coords`` from ``x_start``; ``residuals(x)`` and ``jacobian(u,
    coords)`` are the problem's. Returns x (parameters), cost, success, status, message, evaluations (the problem
    counts its own)."""
    from scipy.optimize import least_squares

    u0 = coords.interior(coords.to_u(x_start))
    res = least_squares(lambda u: residuals(coords.to_x(u)), u0, jac=lambda u: jacobian(u, coords),
                        bounds=coords.bounds, x_scale=coords.scale(u0), method="trf", max_nfev=budget)
    return {"x": coords.to_x(res.x), "cost": float(res.cost), "success": bool(res.success),
            "status": int(res.status), "message": str(res.message), "jacobians": int(res.njev or 0)}


def differential_evolution(cost, coords: Coordinates, x0, seed, maxiter, popsize, tol, atol):
    """scipy's differential evolution in ``coords`` (its box), the start values a member; (best x, scipy result)."""
    from scipy.optimize import differential_evolution as de

    lo, hi = coords.bounds
    res = de(lambda u: cost(coords.to_x(u)), list(zip(lo, hi)), seed=seed, popsize=popsize, maxiter=maxiter,
             tol=tol, atol=atol, polish=False, x0=np.clip(coords.to_u(x0), lo, hi), updating="immediate")
    return coords.to_x(res.x), res


class Progress:
    """One line on a terminal, redrawn in place at most five times a second and only after ``delay`` seconds (a
    short fit shows nothing), cleared at the end; nothing when the stream is not a terminal or it is disabled."""

    def __init__(self, enabled: bool = True, stream=None, delay: float = 2.0):
        self.stream = stream or sys.stderr
        self.enabled = bool(enabled) and bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self.delay = delay
        self.stage = ""
        self.best = math.inf
        self.evaluations = 0
        self._drawn = 0.0
        self._shown = False

    def set_stage(self, text: str) -> None:
        self.stage = text
        self.tick(self.evaluations, force=True)

    def tick(self, evaluations: int, cost: float | None = None, force: bool = False) -> None:
        self.evaluations = evaluations
        if cost is not None and cost < self.best:
            self.best = cost
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.t0 < self.delay or (not force and now - self._drawn < 0.2):
            return
        self._drawn = now
        best = f", best cost {self.best:.4g}" if math.isfinite(self.best) else ""
        line = f"calibrate: {self.stage}: {evaluations} evaluations{best}, {now - self.t0:.0f} s"
        self.stream.write("\r" + line[:160] + "\x1b[K")
        self.stream.flush()
        self._shown = True

    def close(self) -> None:
        if self._shown:
            self.stream.write("\r\x1b[K")
            self.stream.flush()
            self._shown = False
