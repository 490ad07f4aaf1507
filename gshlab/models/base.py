"""The model contract.

A model is a rate-type constitutive law at one material point. It owns

* a **state layout**: named internal variables ``q`` (its own stress if stress is a state variable, elastic strain,
  intergranular strain, granular temperature, ...). The engine stores, beside ``q``, the total strain and the void
  ratio ``e`` (every granular model needs ``e``; the engine integrates ``de/dt = -(1 + e) tr D``).
* the **stress** as a function of ``(e, q)`` — a slice of ``q`` for hypoplasticity, ``(1-α)π(u)`` for GSH;
* its **rate form** at a strain rate ``D`` and spin ``W``: ``dσ/dt = H:D + Λ|D|_m + s0``, valid on the piece of
  D-space that contains ``D`` (rate-type models are linear, or linear plus a norm, on pieces). This is the one
  derivation of the stress rate: the engine solves any mixed stress/strain control with it in closed form, takes
  the tangent ``∂σ̇/∂D = H + Λ ⊗ n`` from it, and evaluates σ̇ from it (:func:`k_stress_rate`);
* the **state rates** ``dq/dt`` at ``D``, given that stress rate;
* **margins** to its physical limits (≥ 0 admissible), each with a name: the engine stops a run where one crosses
  zero, and reports the name.

Everything that crosses this boundary is in the engine convention (PHYSICS §0): Mandel 6-vectors, stress and strain
compression positive, stress in kPa, time in s. A model converts to its native convention inside its kernels.

Kernels. Four globals of the model's file under these names, written in the numba subset (:mod:`gshlab.jit`), with
exactly these arguments (:data:`KERNEL_ARGUMENTS`; the registry checks them at import; a model whose state begins
with its stress takes :func:`stress_from_state` as its ``stress``)::

    stress(mid, par, flags, e, q, out)                   -> None     out = σ(e, q)
    form(mid, par, flags, e, q, D, W, H, lam, s0)         -> (piece: int, metric: float)
    state_rates(mid, par, flags, e, q, D, W, sd, qd)      -> None     qd = dq/dt at D, given sd = dσ/dt there
    margins(mid, par, flags, e, q, out)                  -> None     out[k] = margin k (len(limits) entries)

``mid`` is the model's ``kernel_id`` (a file with several models branches on it), ``par`` the packed float64
parameter array (positions from :func:`offsets`), ``flags`` the bit mask of switched-on effects, ``metric`` the
``m`` of ``|D|_m² = dev D : dev D + m (tr D)²`` (``1/3`` gives the Euclidean norm). ``piece`` identifies the linear
piece (0 if there is only one), so the engine can tell when a solution left the piece it was computed on (a model
with several pieces says so with ``piecewise = True``). A class names its kernels with ``kernels =
Kernels(stress, form, state_rates, margins)``; :mod:`gshlab.models.dispatch` routes a ``kernel_id`` to them for the
engine, and the Python methods of :class:`Model` call them for scripting and tests.

How to add a model
------------------
1. Write ``gshlab/models/<name>.py``: the parameter tuple and its :func:`offsets`, the four kernels, and a
   :class:`Model` subclass declaring ``name``, a free ``kernel_id``, ``kernels``, ``parameters``, ``internal``,
   ``effects``, ``limits`` and ``initial_state``.
2. Add the class to :data:`gshlab.models.registry.MODELS` and regenerate the routing of kernel ids with
   ``python -m gshlab.models.registry`` (the dispatch refuses to import while the routing is out of date).
3. Give it parameters: a material in :mod:`gshlab.materials` (``--material``, and what the lab and the tests use).
4. Run ``tests/test_model_contract.py``: it picks the model up from the registry (start stress, tangent against
   finite differences, σ̇ of the rate form against the time derivative of the stress along the state rates,
   objectivity, rate independence where declared, finite outputs and margins over random admissible states).
``docs/adding_a_model.md`` walks through these steps with the hypoelastic reference model.
"""
from __future__ import annotations

import math
import threading
from collections import namedtuple
from dataclasses import dataclass
from typing import Callable, ClassVar, Mapping, NamedTuple

import numpy as np

from ..errors import InputError
from ..jit import kernel
from ..tensor import deviatoric_state, dev_of, k_metric_grad, k_metric_norm, mohr_coulomb_deg


class ModelContractError(RuntimeError):
    """A model, the registry or the routing breaks the contract: a programming error, raised at import."""


class Kernels(NamedTuple):
    """The compiled functions of a model (module-level kernels of its file, arguments as :data:`KERNEL_ARGUMENTS`)."""

    stress: Callable
    form: Callable
    state_rates: Callable
    margins: Callable


#: the arguments of each contract kernel (module docstring), checked by the registry and used to generate the routing
KERNEL_ARGUMENTS = Kernels(
    stress=("mid", "par", "flags", "e", "q", "out"),
    form=("mid", "par", "flags", "e", "q", "D", "W", "H", "lam", "s0"),
    state_rates=("mid", "par", "flags", "e", "q", "D", "W", "sd", "qd"),
    margins=("mid", "par", "flags", "e", "q", "out"),
)


@kernel(counted=False)
def k_stress_rate(H, lam, s0, m, D, out):
    """out = H:D + Λ|D|_m + s0: the stress rate of a rate form at D (kPa/s, engine convention)."""
    nD = k_metric_norm(D, m)
    for i in range(6):
        acc = lam[i] * nD + s0[i]
        for j in range(6):
            acc += H[i, j] * D[j]
        out[i] = acc


@kernel(counted=False)
def stress_from_state(mid, par, flags, e, q, out):
    """The ``stress`` kernel of a model whose state begins with its stress (:data:`STRESS`): out = q[0:6]."""
    for i in range(6):
        out[i] = q[i]


@dataclass(frozen=True)
class Param:
    """One material parameter: its public name, unit, admissible range and meaning.

    The range is where the model is numerically meaningful, finite for every parameter: ``why`` says what goes
    wrong beyond it (tests/test_promises.py runs every model at both ends of every range, and checks that every
    published set lies inside)."""

    name: str
    unit: str
    low: float = -math.inf
    high: float = math.inf
    description: str = ""
    low_open: bool = True  # low itself excluded
    high_open: bool = True
    internal_scale: float = 1.0  # factor from the public unit to the kernel's unit (MPa -> kPa: 1000)
    why: str = ""  # the reason for the range's ends

    def range_text(self) -> str:
        """'(0, 1000]' — the range in interval notation."""
        return f"{'(' if self.low_open else '['}{_fmt(self.low)}, {_fmt(self.high)}{')' if self.high_open else ']'}"

    def check(self, value: float, model: str) -> float:
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise InputError(f"parameter {self.name} of model {model} must be a number, got {value!r}") from None
        if not math.isfinite(v):
            raise InputError(f"parameter {self.name} of model {model} must be finite, got {value!r}")
        bad_low = v <= self.low if self.low_open else v < self.low
        bad_high = v >= self.high if self.high_open else v > self.high
        if bad_low or bad_high:
            unit = f" {self.unit}" if self.unit and self.unit != "-" else ""
            why = f" ({self.why})" if self.why else ""
            raise InputError(f"parameter {self.name} = {v:g}{unit} of model {model} is outside {self.range_text()}"
                             f"{why}")
        return v


def _fmt(x: float) -> str:
    if x == math.inf:
        return "inf"
    if x == -math.inf:
        return "-inf"
    return f"{x:g}"


@dataclass(frozen=True)
class Variable:
    """One internal state variable of a model."""

    name: str
    size: int  # 1 (scalar) or 6 (symmetric tensor, Mandel)
    unit: str
    scale: float  # typical magnitude: the floor of the error-control scale for this block (inf: not controlled)
    description: str = ""


#: the effective stress σ as a state variable (kPa, compression positive): the first block of q of every model whose
#: stress is integrated (``stress`` then reads it back as q[0:6])
STRESS = Variable("stress", 6, "kPa", 1.0, "effective stress σ (kPa, compression positive)")


def offsets(items):
    """Where each named item starts in its packed array, by name: for parameters (one entry each) the index in
    ``par``, for state variables (``size`` 1 or 6) the first index in ``q``. Kernels write ``par[VW_PAR.hs]`` with
    ``VW_PAR = offsets(VW_PARAMETERS)`` a module global, which numba reads as a compile-time constant; the positions
    come from the tuple itself, so they cannot drift from it."""
    names, starts, k = [], [], 0
    for item in items:
        names.append(item.name)
        starts.append(k)
        k += getattr(item, "size", 1)
    return namedtuple("Offsets", names)(*starts)


@dataclass(frozen=True)
class Effect:
    """A named term of a model that can be switched on or off (issue: simulate only what a scene needs)."""

    name: str
    bit: int
    description: str
    default: bool = True  # on when no effects are named (and no scene chooses)
    label: str = ""  # e.g. "later literature [unverified]"
    in_all: bool | None = None  # on in ``--effects all``; None = as ``default`` (labelled extensions stay off)
    replaces: str = ""  # an effect this one stands in for (adding it switches that one off)

    @property
    def in_full_model(self) -> bool:
        return self.default if self.in_all is None else self.in_all


class Model:
    """Base class of all models. Subclasses declare the class attributes and ``initial_state``."""

    name: ClassVar[str]
    #: the model's number in the compiled routing (unique, checked by the registry)
    kernel_id: ClassVar[int]
    kernels: ClassVar[Kernels]
    title: ClassVar[str] = ""
    reference: ClassVar[str] = ""  # section of docs/physics.md ("PHYSICS §H2")
    parameters: ClassVar[tuple[Param, ...]] = ()
    internal: ClassVar[tuple[Variable, ...]] = ()
    effects: ClassVar[tuple[Effect, ...]] = ()
    limits: ClassVar[tuple[str, ...]] = ()
    #: parameter values used where none is given (documented defaults: a pressure floor, "typical" values)
    defaults: ClassVar[Mapping[str, float]] = {}
    #: True when σ̇ and q̇ are homogeneous of degree 1 in (D, W) with the switched-on effects (a model whose answer
    #: depends on the effects makes this a property); the contract tests check the claim both ways
    rate_independent: bool = True
    #: the effect that adds the co-rotational terms W·X − X·W to the rates of σ and of every tensor state variable
    #: ("" when they are always part of the model); without it the rates do not depend on the spin W
    spin_effect: ClassVar[str] = ""
    #: True when ``form`` has more than one linear piece (it returns different ``piece`` numbers for different D):
    #: the engine then iterates the mixed-control solve until D lies on the piece it was computed on. A model with
    #: pieces that leaves this False is solved on the piece of the warm start, i.e. wrongly.
    piecewise: bool = False
    #: True when the model has a stiffness of its own at small strains (an elastic range); hypoplasticity without
    #: intergranular strain has none: its stiffness there is the tangent L of large-strain loading (PHYSICS §H3), so
    #: small-strain numbers (E_sec_1e-5, G0, ...) compare it with models that have one only with that label
    small_strain_stiffness: bool = True

    def __init__(self, params: Mapping[str, float] | None = None, effects=None):
        params = {**self.defaults, **(params or {})}
        known = {p.name for p in self.parameters}
        unknown = sorted(set(params) - known)
        if unknown:
            raise InputError(
                f"unknown parameter {unknown[0]!r} for model {self.name} (known: {', '.join(sorted(known))})")
        missing = [p.name for p in self.parameters if p.name not in params]
        if missing:
            raise InputError(f"model {self.name} needs parameter {missing[0]} (no default given)")
        self.params = {p.name: p.check(params[p.name], self.name) for p in self.parameters}
        self.param_array = np.array([self.params[p.name] * p.internal_scale for p in self.parameters], dtype=float)
        self.check_params(self.params)
        self.effects_on = self.resolve_effects(effects)
        self.flags = sum(1 << e.bit for e in self.effects if e.name in self.effects_on)

    # ----------------------------------------------------------------------------------- declarations
    def check_params(self, params: dict) -> None:
        """Cross-parameter checks (e.g. e_d0 < e_c0 < e_i0); raise InputError. ``self.param_array`` is set."""

    @classmethod
    def effect_names(cls) -> tuple[str, ...]:
        return tuple(e.name for e in cls.effects)

    @classmethod
    def resolve_effects(cls, effects) -> frozenset:
        """None -> the default effects; 'all' -> the full model (every effect marked in_all); an iterable of
        names -> exactly those (validated)."""
        if effects is None:
            return frozenset(e.name for e in cls.effects if e.default)
        if effects == "all":
            return frozenset(e.name for e in cls.effects if e.in_full_model)
        names = [effects] if isinstance(effects, str) else list(effects)
        known = set(cls.effect_names())
        for n in names:
            if n not in known:
                raise InputError(
                    f"unknown effect {n!r} for model {cls.name} (known: {', '.join(cls.effect_names()) or 'none'})")
        return frozenset(names)

    @classmethod
    def with_effects(cls, base: set, added) -> set:
        """``base`` plus ``added``, each added effect switching off the one it replaces."""
        out = set(base)
        by_name = {e.name: e for e in cls.effects}
        for name in added:
            rep = by_name[name].replaces if name in by_name else ""
            if rep:
                out.discard(rep)
            out.add(name)
        return out

    @property
    def nq(self) -> int:
        return sum(v.size for v in self.internal)

    def slices(self) -> dict[str, slice]:
        out, k = {}, 0
        for v in self.internal:
            out[v.name] = slice(k, k + v.size)
            k += v.size
        return out

    #: whether :meth:`initial_state` runs :meth:`check_start` first itself, with every start option (the engine then
    #: does not run it before: gshlab.engine.driver.initial_vector)
    initial_state_checks: ClassVar[bool] = False

    def initial_state(self, sigma0: np.ndarray, e0: float, **options) -> np.ndarray:
        """Internal state q0 that carries the (compression-positive, kPa) stress ``sigma0`` at void ratio ``e0``."""
        raise NotImplementedError

    def check_start(self, sigma0: np.ndarray, e0: float) -> None:
        """Refuse a start state outside the model's domain (raise InputError)."""

    def extra_columns(self, q: np.ndarray, e: np.ndarray) -> dict[str, np.ndarray]:
        """Model-state columns appended to the CSV (q has shape (n, nq))."""
        return {}

    def describe(self) -> dict:
        """Metadata for the JSON: every parameter value used and the effects switched on."""
        return {"params": dict(self.params), "effects": sorted(self.effects_on)}

    @property
    def label(self) -> str:
        """Name in tables and figures: the model name, or e.g. 'vw+igs' for a variant (set by the lab layer)."""
        return self.__dict__.get("_label", self.name)

    @label.setter
    def label(self, value: str) -> None:
        self.__dict__["_label"] = value

    # ----------------------------------------------------------------------------------- analysis (optional)
    def moduli(self, sig_v: float, sig_h: float, e: float) -> dict:
        """Tangent small-strain moduli at the axisymmetric state (kPa): E_v, E_h, G_vh, G_hh, nu_vh, nu_hv, nu_hh."""
        raise InputError(f"model {self.name} does not provide small-strain moduli")

    def limit_surface(self, p: float, lode_deg, e: float) -> dict:
        """Arrays lode_deg, p, q, ratio_s, phi_mc_deg, flow_angle_deg, dilatancy over the Lode angles (SPEC yield;
        one row per angle is :func:`limit_state`)."""
        raise InputError(f"model {self.name} has no limit surface")

    def flow_direction(self, sig: np.ndarray, e: float) -> np.ndarray | None:
        """Unit strain-rate direction (Mandel, compression positive) of flow at a limit state σ, if defined."""
        return None

    # ----------------------------------------------------------------------------------- audit (docs/effects.md)
    def audit_plan(self, effect: str, spin: bool) -> "AuditPlan | None":
        """How to estimate what the switched-off ``effect`` would have contributed to a run (``spin``: the path
        turns the material): None where no estimate is made, else an :class:`AuditPlan`. The default switches the
        effect on in a twin (:meth:`audit_twin`) and propagates the difference along the recorded run
        (gshlab.engine.audit); a model names exact zeros, closed forms and the state an effect owns."""
        return AuditPlan(twin=self.audit_twin(effect))

    def effects_with(self, effect: str) -> set[str]:
        """The effects switched on here with ``effect`` switched on too, and an effect that stands in for it off
        (tg_dynamic for tg_stationary): the twin's effects, the rerun's."""
        on = self.with_effects(set(self.effects_on), [effect])
        return on - {e.name for e in self.effects if e.replaces == effect}

    def audit_twin(self, effect: str) -> "Model":
        """This model with ``effect`` switched on too (an effect that stands in for it switched off), the same
        parameters and state layout; made once per kind of model, label, parameters and effects in a process (a
        lab run builds its models afresh: its twins are those of the previous run with the same model)."""
        effects = frozenset(self.effects_with(effect))

        def make():
            twin = type(self)(self.params, effects=sorted(effects))
            twin.label = self.label
            return twin

        return _TWINS.get(self, effect, effects, make)

    def audit_feedback(self) -> tuple[int, ...]:
        """Indices into q of the state the rate form reads with the switched-on effects: the components whose
        perturbation the audit propagates (default: all of q)."""
        return tuple(range(self.nq))

    # ----------------------------------------------------------------------------------- kernel wrappers
    def stress(self, q, e) -> np.ndarray:
        """σ(e, q) (kPa, compression positive)."""
        out = np.zeros(6)
        self.kernels.stress(self.kernel_id, self.param_array, self.flags, float(e), _vector(q), out)
        return out

    def form(self, q, e, D, W=None):
        """(H, Λ, s0, metric, piece) with dσ/dt = H:D + Λ|D|_m + s0 on the piece containing D."""
        H = np.zeros((6, 6))
        lam = np.zeros(6)
        s0 = np.zeros(6)
        piece, metric = self.kernels.form(self.kernel_id, self.param_array, self.flags, float(e), _vector(q),
                                          _vector(D), _spin(W), H, lam, s0)
        return H, lam, s0, metric, piece

    def rates(self, q, e, D, W=None) -> tuple[np.ndarray, np.ndarray]:
        """(dσ/dt, dq/dt) at the strain rate D and spin W: σ̇ from the rate form, then the state rates."""
        q, D, W = _vector(q), _vector(D), _spin(W)
        H, lam, s0, metric, _ = self.form(q, e, D, W)
        sd = np.zeros(6)
        k_stress_rate(H, lam, s0, metric, D, sd)
        qd = np.zeros(self.nq)
        self.kernels.state_rates(self.kernel_id, self.param_array, self.flags, float(e), q, D, W, sd, qd)
        return sd, qd

    def tangent(self, q, e, D, W=None) -> np.ndarray:
        """∂σ̇/∂D at D (analytic, from the rate form). Undefined at D = 0 where Λ ≠ 0 (a cone)."""
        H, lam, _, m, _ = self.form(q, e, D, W)
        n = np.zeros(6)
        k_metric_grad(_vector(D), m, n)
        return H + np.outer(lam, n)

    def tangent_fd(self, q, e, D, W=None, h: float = 1e-7) -> np.ndarray:
        """Finite-difference ∂σ̇/∂D (central differences), the default for models without an analytic tangent."""
        D = np.asarray(D, float)
        scale = max(np.linalg.norm(D), 1e-300)
        K = np.zeros((6, 6))
        for j in range(6):
            d = np.zeros(6)
            d[j] = h * scale
            K[:, j] = (self.rates(q, e, D + d, W)[0] - self.rates(q, e, D - d, W)[0]) / (2 * d[j])
        return K

    def margins(self, q, e) -> np.ndarray:
        """The margins to the model's limits (≥ 0 admissible), in the order of ``limits``."""
        out = np.zeros(len(self.limits))
        if self.limits:
            self.kernels.margins(self.kernel_id, self.param_array, self.flags, float(e), _vector(q), out)
        return out


@dataclass(frozen=True)
class AuditPlan:
    """How the audit estimates a left-out effect (:meth:`Model.audit_plan`). ``exact``: the contribution is known
    without computing (0 where the effect's terms vanish on this run); ``direct``: a closed form, rows of strain
    rates D (n, 6) -> the stress (n, 6) the effect adds without being fed back, or, where that stress is linear in
    D, its symmetric 6x6 map V (σ = V D, Mandel; computed in a kernel) (the relative contribution is its largest
    size against the largest stress); else ``twin``, the model with the effect on, whose difference is
    propagated along the recorded run, with ``state``, the indices into q of the state the effect owns (the run
    without it does not evolve them), and ``resolution``, (a, b) per index: that state matters on the scale
    a + b |D|; ``start_as_run`` below."""

    exact: float | None = None
    direct: "Callable | np.ndarray | None" = None
    twin: "Model | None" = None
    state: tuple = ()
    resolution: tuple = ()
    #: the twin starts from the run's own start state (the effect changes nothing the start state is computed from;
    #: tests/test_model_contract.py holds it): the audit does not compute it again
    start_as_run: bool = False


class ModelCache:
    """Values made once per kind of model, label and parameters (and ``shared``, the rest of what they depend on) in
    a process: a lab run builds its models afresh, and finds what the previous run with the same model made. Each
    model also keeps its own by label and ``own`` (a relabelled model is another one); the least recently used are
    dropped beyond ``kept``; behind a lock (sweeps may run in threads). A model whose parameters cannot be a key
    gets its value made afresh."""

    def __init__(self, slot: str, kept: int = 32):
        self.slot, self.kept = slot, kept
        self.items: dict = {}
        self.lock = threading.Lock()

    def get(self, model: "Model", own, shared, make: Callable):
        mine = model.__dict__.setdefault(self.slot, {})
        if (model.label, own) in mine:
            return mine[model.label, own]
        try:
            key = (type(model), model.label, tuple(model.params.items()), shared)
            hash(key)
        except TypeError:
            return make()
        with self.lock:
            value = self.items.pop(key, None)
        if value is None:
            value = make()
        with self.lock:
            self.items[key] = value  # the most recently used last
            while len(self.items) > self.kept:
                del self.items[next(iter(self.items))]
        mine[model.label, own] = value
        return value


#: audit twins by (kind of model, label, parameters, the twin's effects)
_TWINS = ModelCache("_twins")


def limit_state(lode_deg: float, p: float, ratio: float, flow: np.ndarray, normal: np.ndarray) -> dict:
    """The SPEC yield columns of a limit state: mean stress p (kPa), σ_s/p = ``ratio`` at the Lode angle (PHYSICS
    §0), the flow direction ``flow`` there (a strain rate, compression positive, Mandel) and the outward normal
    ``normal`` of the limit surface (Mandel stress space). flow_angle_deg is the angle between flow and normal
    (0 = associated); dilatancy = −dε_v/dε_q of the flow, ε_q = √(2/3)|dev ε| (> 0 dilates)."""
    cosang = float(flow @ normal) / (np.linalg.norm(flow) * np.linalg.norm(normal))
    tr = flow[0] + flow[1] + flow[2]
    return {"lode_deg": float(lode_deg), "p": p, "q": math.sqrt(1.5) * ratio * p, "ratio_s": ratio,
            "phi_mc_deg": mohr_coulomb_deg(deviatoric_state(p, ratio, lode_deg)),
            "flow_angle_deg": math.degrees(math.acos(max(-1.0, min(1.0, cosang)))),
            "dilatancy": float(-tr / (math.sqrt(2.0 / 3.0) * np.linalg.norm(dev_of(flow))))}


def _vector(v) -> np.ndarray:
    return np.ascontiguousarray(v, dtype=float)


def _spin(W) -> np.ndarray:
    return np.zeros(3) if W is None else np.ascontiguousarray(W, dtype=float)

