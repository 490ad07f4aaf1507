"""Loading paths: segments of six linear constraints S·σ̇ + E·ε̇ = ẋ, stop conditions, repetitions.

The vocabulary (compression positive, stress in kPa, Mandel storage hidden from the user):

* components ``sig_11 … sig_12`` and ``eps_11 … eps_12`` (tensor components, shear ones not doubled);
* axisymmetric names: ``sig_a`` (= sig_11), ``sig_r`` (both radial components: **two** constraints, σ_22 and σ_33
  move alike), ``eps_a``, ``eps_r`` (two constraints), and the invariants ``p``, ``q`` (= σ_a − σ_r), ``eps_v``,
  ``eps_q`` (= 2(ε_a − ε_r)/3), each one constraint.

A control says how its quantity moves over the segment: ``"hold"``, ``{by = Δ}`` (increment), ``{to = X}`` (end value,
resolved when the segment starts) or ``{rate = r}`` (per unit time). Missing constraints are completed with
"no shear strain" (ε_23, ε_13, ε_12 held) and, if one is still missing, "radial symmetry" (σ_22 − σ_33 held). A set
that is not six independent, solvable constraints is refused before anything runs (:func:`check_controls`).

Stop conditions are strings ``"q >= 300"``, ``"p <= 5"``, ``"abs_q >= 100"``, ``"eta >= 1.2"`` over the same
quantities plus ``e``, ``eta`` (= q/p) and ``abs_<name>``; the engine locates the crossing inside the step.
"""
from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..inputs import number, shown, text_number

R2 = 1.0 / math.sqrt(2.0)
NX = 13  # state functional layout: sigma (6, Mandel), eps (6, Mandel), e


def _unit(i: int, w: float = 1.0) -> np.ndarray:
    v = np.zeros(NX)
    v[i] = w
    return v


def _linear_quantities() -> dict[str, np.ndarray]:
    q: dict[str, np.ndarray] = {}
    for off, pre in ((0, "sig"), (6, "eps")):
        for k, ij in enumerate(("11", "22", "33")):
            q[f"{pre}_{ij}"] = _unit(off + k)
        for k, ij in zip((3, 4, 5), ("23", "13", "12")):
            q[f"{pre}_{ij}"] = _unit(off + k, R2)
            q[f"{pre}_{ij[::-1]}"] = q[f"{pre}_{ij}"]
    q["sig_a"] = q["sig_11"]
    q["sig_r_mean"] = 0.5 * (q["sig_22"] + q["sig_33"])
    q["p"] = (q["sig_11"] + q["sig_22"] + q["sig_33"]) / 3.0
    q["q"] = q["sig_a"] - q["sig_r_mean"]
    q["eps_a"] = q["eps_11"]
    q["eps_r_mean"] = 0.5 * (q["eps_22"] + q["eps_33"])
    q["eps_v"] = q["eps_11"] + q["eps_22"] + q["eps_33"]
    q["eps_q"] = 2.0 / 3.0 * (q["eps_a"] - q["eps_r_mean"])
    q["e"] = _unit(12)
    return q


LINEAR = _linear_quantities()
#: control names that stand for two constraints
PAIRED = {"sig_r": ("sig_22", "sig_33"), "eps_r": ("eps_22", "eps_33")}
CONTROL_NAMES = sorted(set(LINEAR) - {"e", "sig_r_mean", "eps_r_mean"} | set(PAIRED))
STOP_NAMES = sorted(set(LINEAR) - {"sig_r_mean", "eps_r_mean"} | {"sig_r", "eps_r", "eta"})

# event kinds understood by the kernel
EV_LINEAR, EV_ABS, EV_RATIO = 0, 1, 2

#: admissible segment durations (s). Time matters only to rate-dependent effects: inside this range (with rates in
#: RATE_RANGE) every rate the engine forms stays far from floating-point under- and overflow, also squared in the
#: metric norms |D|_m, so rate-independent models give the same numbers whatever the duration (checked at both ends
#: by tests/test_engine_promises.py). Outside it the time scale, not the material, would decide the answer.
DURATION_RANGE = (1e-6, 1e12)
#: admissible magnitude of a ``{rate = X}`` control (1/s for strains, kPa/s for stresses), unless X = 0; spin
#: components (1/s) are at most its upper end. RATE_RANGE[0] · DURATION_RANGE[1] and RATE_RANGE[1] · DURATION_RANGE[0]
#: are both strains of a lab test (1e-3, 1e-2), so each end can be reached from the other range
RATE_RANGE = (1e-15, 1e4)


def quantity_vector(name: str) -> np.ndarray:
    """The functional c with quantity = c·[σ, ε, e] for a linear quantity name."""
    name = {"sig_r": "sig_r_mean", "eps_r": "eps_r_mean"}.get(name, name)
    try:
        return LINEAR[name]
    except KeyError:
        raise InputError(f"unknown quantity {name!r} (known: {', '.join(STOP_NAMES)})") from None


@dataclass(frozen=True)
class Control:
    name: str
    mode: str  # hold | by | to | rate
    value: float = 0.0

    @staticmethod
    def parse(name: str, spec) -> "Control":
        if name not in CONTROL_NAMES:
            raise InputError(f"unknown control {name!r} (known: {', '.join(CONTROL_NAMES)})")
        if isinstance(spec, str):
            if spec.strip().lower() == "hold":
                return Control(name, "hold")
            raise InputError(f"control {name} = {spec!r}: use \"hold\", {{by = X}}, {{to = X}} or {{rate = X}}")
        if isinstance(spec, (int, float)) and not isinstance(spec, bool):
            return Control(name, "to", _finite(spec, name))
        if isinstance(spec, dict) and len(spec) == 1:
            (mode, value), = spec.items()
            if mode in ("by", "to", "rate"):
                return Control(name, mode, _finite(value, name))
            if mode == "hold" and value in (True, 1):
                return Control(name, "hold")
        raise InputError(f"control {name} = {spec!r}: use \"hold\", {{by = X}}, {{to = X}} or {{rate = X}}")


def is_real(v) -> bool:
    """A real number (also NumPy's), not a bool, a string or None."""
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def _count(v, what: str) -> int:
    return number(v, what, low=1, integer=True)


def _finite(v, what: str) -> float:
    """A finite number: never a boolean (true is not 1), text ("0.1") or bytes (the one validator)."""
    return number(v, what)


_STOP_RE = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(>=|<=|>|<)\s*([-+0-9.eE]+)\s*$")


@dataclass(frozen=True)
class Stop:
    """Stop the segment when ``quantity op value`` first holds (located inside the step)."""

    quantity: str
    op: str  # ">=" or "<="
    value: float

    @staticmethod
    def parse(text: str) -> "Stop":
        if isinstance(text, Stop):
            return text
        m = _STOP_RE.match(str(text))
        if not m:
            raise InputError(f"stop condition {text!r}: expected e.g. \"q >= 300\" or \"p <= 5\"")
        name, op, val = m.groups()
        where = f"stop {text!r}"
        stop = Stop(name, ">=" if op.startswith(">") else "<=", _finite(text_number(val, where), where))
        stop.kernel_spec()  # validates the name
        return stop

    def kernel_spec(self):
        """(kind, c1, c2, value, direction) for the kernel: g = dir·(f − value) ≥ 0 stops."""
        name = self.quantity
        c2 = np.zeros(NX)
        if name == "eta":
            kind, c1, c2 = EV_RATIO, quantity_vector("q"), quantity_vector("p")
        elif name.startswith("abs_"):
            kind, c1 = EV_ABS, quantity_vector(name[4:])
        else:
            kind, c1 = EV_LINEAR, quantity_vector(name)
        return kind, c1, c2, self.value, 1.0 if self.op == ">=" else -1.0

    def __str__(self) -> str:
        return f"{self.quantity} {self.op} {self.value:g}"


@dataclass
class Segment:
    """One piece of a path: six constraints held over ``duration`` (s, within DURATION_RANGE) with ``points`` output
    points; ``{rate}`` controls and the spin within RATE_RANGE."""

    controls: list[Control]
    duration: float = 1.0
    points: int = 50
    stops: list[Stop] = field(default_factory=list)
    spin: tuple[float, float, float] = (0.0, 0.0, 0.0)  # (w23, w13, w12) rates
    name: str = ""
    cycle: int = 0  # repetition index (1-based inside a repeat block, 0 outside)
    steps: int | None = None  # fixed-step integrators: steps over the segment (default from tol)

    def __post_init__(self):
        where = self.label
        lo, hi = DURATION_RANGE
        d = self.duration
        if not is_real(d):
            raise InputError(f"{where}: duration: expected a number, got {d!r}")
        if not lo <= d <= hi:  # NaN, inf and an integer beyond a float fail the range too
            raise InputError(f"{where}: duration {shown(d)} s is outside [{lo:g}, {hi:g}] s")
        self.duration = float(d)
        self.points = _count(self.points, f"{where}: points")
        self.steps = None if self.steps is None else _count(self.steps, f"{where}: steps")
        lo, hi = RATE_RANGE
        for c in self.controls:
            if c.mode == "rate" and c.value != 0.0 and not lo <= abs(c.value) <= hi:
                raise InputError(f"{where}: control {c.name} = {{rate = {c.value:g}}} is outside the admissible "
                                 f"rates ±[{lo:g}, {hi:g}] per second (or 0)")
        spin = tuple(self.spin) if isinstance(self.spin, (list, tuple)) else ()
        if len(spin) != 3 or not all(is_real(w) and abs(w) <= hi and math.isfinite(w) for w in spin):
            raise InputError(f"{where}: spin must be three finite numbers [w23, w13, w12] of at most {hi:g} per "
                             f"second, got {self.spin!r}")
        self.spin = tuple(float(w) for w in spin)
        self.stops = [Stop.parse(s) for s in self.stops]
        self.rows()  # validates (raises InputError)

    def rows(self) -> list[tuple[np.ndarray, Control]]:
        """The six constraint functionals (over [σ, ε]) with the control each belongs to (validated once per set of
        controls: the engine asks for them at every run of the segment)."""
        key = tuple(self.controls)
        cached = self.__dict__.get("_rows")
        if cached is not None and cached[0] == key:
            return cached[1]
        rows = self._build_rows()
        self.__dict__["_rows"] = (key, rows)
        return rows

    def control_arrays(self) -> tuple:
        """(S, E, ẋ, targets) of :meth:`rows` (made once per set of controls and duration; callers copy before they
        change them): the six functionals' stress and strain parts as 6 × 6 matrices, the rates of the ``hold``,
        ``by`` and ``rate`` constraints, and for each ``to`` one (row, functional, target) — its rate depends on
        the segment's start."""
        key = (tuple(self.controls), self.duration)
        cached = self.__dict__.get("_control_arrays")
        if cached is not None and cached[0] == key:
            return cached[1]
        rows = self.rows()
        S, E, xdot, targets = np.empty((6, 6)), np.empty((6, 6)), np.zeros(6), []
        for k, (c, ctl) in enumerate(rows):
            S[k], E[k] = c[:6], c[6:12]
            if ctl.mode == "by":
                xdot[k] = ctl.value / self.duration
            elif ctl.mode == "rate":
                xdot[k] = ctl.value
            elif ctl.mode != "hold":
                targets.append((k, c, ctl.value))
        arrays = (S, E, xdot, tuple(targets))
        self.__dict__["_control_arrays"] = (key, arrays)
        return arrays

    def output_times(self) -> np.ndarray:
        """The times of the segment's output rows from its start, duration·k/points for k = 1 … points (made once per
        duration and points; the engine only reads them)."""
        key = (self.duration, self.points)
        cached = self.__dict__.get("_output_times")
        if cached is None or cached[0] != key:
            cached = self.__dict__["_output_times"] = (key, self.duration * np.arange(1, self.points + 1) / self.points)
        return cached[1]

    def _build_rows(self) -> list[tuple[np.ndarray, Control]]:
        rows: list[tuple[np.ndarray, Control]] = []
        named = set()
        for c in self.controls:
            for part in PAIRED.get(c.name, (c.name,)):
                rows.append((quantity_vector(part), c))
                named.add(part)
        for ij in ("23", "13", "12"):
            if f"sig_{ij}" not in named and f"eps_{ij}" not in named:
                rows.append((quantity_vector(f"eps_{ij}"), Control(f"eps_{ij}", "hold")))
        if len(rows) == 5:
            rows.append((quantity_vector("sig_22") - quantity_vector("sig_33"), Control("radial_symmetry", "hold")))
        if len(rows) != 6:
            names = ", ".join(c.name for c in self.controls)
            raise InputError(
                f"{self.label}: controls [{names}] give {len(rows)} constraints, need 6 "
                "(sig_r/eps_r count twice; unnamed shear strains are held)")
        check_controls([r for r, _ in rows], self.label)
        return rows

    @property
    def label(self) -> str:
        """How messages name the segment."""
        return self.name if self.name.startswith("segment") else f"segment {self.name}".rstrip()


def check_controls(rows: list[np.ndarray], label: str = "segment") -> None:
    """Refuse a singular or contradictory constraint set before running.

    The six rows [S | E] must be independent, and S·C + E must be invertible for a generic stiffness C (here a
    random symmetric positive-definite matrix, fixed seed), otherwise no model can follow the path. A set once
    found regular is remembered (paths of many segments repeat a few sets).
    """
    M = np.ascontiguousarray(np.array(rows)[:, :12])
    key = M.tobytes()
    if key in _REGULAR_CONTROLS:
        return
    _check_controls(M, label)
    if len(_REGULAR_CONTROLS) < 4096:
        _REGULAR_CONTROLS.add(key)


_REGULAR_CONTROLS: set[bytes] = set()


def _check_controls(M: np.ndarray, label: str) -> None:
    S, E = M[:, :6], M[:, 6:]
    rng = np.random.default_rng(12345)
    X = rng.standard_normal((6, 6))
    C = X @ X.T + 6.0 * np.eye(6)
    for A in (M, S @ C + E):
        sv = np.linalg.svd(A, compute_uv=False)
        if sv[-1] <= 1e-10 * sv[0]:
            raise InputError(f"{label}: the constraints are singular or contradictory "
                             "(they do not fix the six unknown rates independently)")


@dataclass
class Start:
    """Initial state: a stress (Mandel, compression positive, kPa) and a void ratio."""

    sigma: np.ndarray
    e0: float
    options: dict = field(default_factory=dict)  # model-specific start options (h0, Tg0, ...)

    @staticmethod
    def isotropic(p0: float, e0: float, **options) -> "Start":
        p0 = number(p0, "p0")
        return Start(np.array([p0, p0, p0, 0.0, 0.0, 0.0]), number(e0, "e0"), options)

    @staticmethod
    def axisymmetric(sig_a: float, sig_r: float, e0: float, **options) -> "Start":
        sig_a, sig_r = number(sig_a, "sig_a"), number(sig_r, "sig_r")
        return Start(np.array([sig_a, sig_r, sig_r, 0.0, 0.0, 0.0]), number(e0, "e0"), options)


#: the controls of shear components (a path with one keeps the full tensors in its tables)
_SHEAR = frozenset(f"{x}_{ij}" for x in ("sig", "eps") for ij in ("23", "13", "12", "32", "31", "21"))


@dataclass
class Path:
    segments: list[Segment]
    name: str = ""

    def __post_init__(self):
        if not self.segments:
            raise InputError("a path needs at least one segment")

    @property
    def duration(self) -> float:
        return sum(s.duration for s in self.segments)

    @property
    def has_shear(self) -> bool:
        """Whether any segment controls a shear component or carries spin (then the tables hold the full
        tensors)."""
        for s in self.segments:
            if any(s.spin):
                return True
            for c in s.controls:
                if c.name in _SHEAR:
                    return True
        return False

    def describe(self) -> list[dict]:
        out = []
        for s in self.segments:
            d = {"name": s.name, "duration": s.duration, "points": s.points,
                 "controls": {c.name: (c.mode if c.mode == "hold" else {c.mode: c.value}) for c in s.controls}}
            if s.stops:
                d["stops"] = [str(x) for x in s.stops]
            if s.cycle:
                d["cycle"] = s.cycle
            if any(s.spin):
                d["spin"] = list(s.spin)
            out.append(d)
        return out


def repeat(segments: list[Segment], times: int, first_cycle: int = 1) -> list[Segment]:
    """Repeat a block of segments; each copy carries its cycle number."""
    if int(times) != times or times < 1:
        raise InputError(f"repetitions must be a positive integer, got {times!r}")
    out = []
    for k in range(int(times)):
        for s in segments:
            out.append(Segment(list(s.controls), s.duration, s.points, list(s.stops), s.spin, s.name,
                               first_cycle + k, s.steps))
    return out
