"""Shared pieces of the lab tests: model specs, models built from materials and overrides, the start state, several
models run through one path, and their results collected into one long table with its run metadata.

The lab layer speaks of **model specs** and **effects**, never of particular models: a spec is a registered model
name with optional ``+effect`` terms (``vw+igs``); ``--igs`` adds the effect ``igs`` to every model that has it;
start options such as ``h0`` go to the models whose effects use them.
"""
from __future__ import annotations

import contextlib
import contextvars
import functools
import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from .. import __version__, jit
from ..engine.driver import initial_vector, simulate
from ..engine.path import Path, Start
from ..errors import InputError
from ..materials import common_material, default_material, get_material
from ..models.base import Model
from ..models.registry import model_class
from .options import MAX_ROWS_DEFAULT, spelled

DEFAULT_P0 = 100.0  # kPa
DEFAULT_E0 = 0.7  # a material without a default void ratio


# ---------------------------------------------------------------------------------------------- model specs
@dataclass(frozen=True)
class ModelSpec:
    """A model of a run: ``label`` as written (``vw+igs``), the registered ``name``, the ``extra`` effects."""

    label: str
    name: str
    extra: tuple = ()

    @property
    def cls(self) -> type[Model]:
        return model_class(self.name)

    def has_effect(self, effect: str) -> bool:
        return effect in self.cls.effect_names()


def spec_parts(spec: str) -> tuple[str, list[str]]:
    """'vw+igs+jaumann' -> ('vw', ['igs', 'jaumann']) (the model name validated)."""
    base, *extra = [x.strip() for x in spec.split("+")]
    model_class(base)
    return base, [x for x in extra if x]


def parse_models(model) -> list[str]:
    """'gsh,vw' or ['gsh', 'vw'] or ('gsh', 'vw+igs') -> ['gsh', 'vw', 'vw+igs'] (validated, order kept, no repeats).

    A spec is a model name optionally followed by ``+effect`` terms that switch extra effects on, so that variants
    of one model run side by side (``vw`` and ``vw+igs``); the spec is the label in tables and figures.
    """
    if isinstance(model, str):
        items = [model]
    elif isinstance(model, (list, tuple)) and all(isinstance(x, str) for x in model):
        items = list(model)
    else:
        raise InputError(f"model must be a name or a list of names, got {model!r}")
    names: list[str] = []
    for it in items:
        for n in it.split(","):
            n = n.strip()
            if not n:
                continue
            base, extra = spec_parts(n)
            known = model_class(base).effect_names()
            for x in extra:
                if x not in known:
                    raise InputError(f"model spec {n!r}: {base} has no effect {x!r} (known: {', '.join(known)})")
            if n not in names:
                names.append(n)
    if not names:
        raise InputError("no model given")
    return names


def model_specs(model, igs: bool = False) -> list[ModelSpec]:
    """The specs of a run; ``igs`` adds intergranular strain to every model that has it (and none has: bad input)."""
    specs = []
    for n in parse_models(model):
        base, extra = spec_parts(n)
        specs.append(ModelSpec(n, base, tuple(extra)))
    if igs:
        if not any(s.has_effect("igs") for s in specs):
            names = ", ".join(s.label for s in specs)
            raise InputError(f"--igs switches on intergranular strain, which none of {names} has (vw does)")
        specs = [ModelSpec(s.label, s.name, s.extra + ("igs",)) if s.has_effect("igs") and "igs" not in s.extra
                 else s for s in specs]
    return specs


# ---------------------------------------------------------------------------------------------- reuse
class _Built:
    """What lab runs built, by the values they built it from; the least recently used dropped beyond ``kept``;
    behind a lock (a sweep may run its points in threads)."""

    def __init__(self, kept: int):
        self.kept = kept
        self.items: dict = {}
        self.lock = threading.Lock()

    def get(self, key, make):
        with self.lock:
            value = self.items.pop(key, None)
        if value is None:
            value = make()
        with self.lock:
            self.items[key] = value
            while len(self.items) > self.kept:
                del self.items[next(iter(self.items))]
        return value


#: a process's models and paths of sweep points (a sweep's keys often repeat a parameter set over other keys: every
#: p0 of a grid with each of 100 random samples of hs)
_PROCESS_BUILT = _Built(kept=256)
_REUSE: contextvars.ContextVar = contextvars.ContextVar("gshlab_reuse_built", default=None)


@contextlib.contextmanager
def reusing_built():
    """Inside this block lab runs take the models and paths an earlier run in this process built from the same
    option values instead of building them again (a sweep's points): what they compute is the same to the last
    digit — a run changes neither its models nor its path — for less Python per run."""
    token = _REUSE.set(_PROCESS_BUILT)
    try:
        yield
    finally:
        _REUSE.reset(token)


def built(key, make):
    """``make()``, or inside :func:`reusing_built` what it made for an equal ``key`` before (a key that cannot be
    hashed is made afresh)."""
    memo = _REUSE.get()
    if memo is None:
        return make()
    try:
        hash(key)
    except TypeError:
        return make()
    return memo.get(key, make)


def _frozen(x):
    """A hashable form of an option value (nested dicts and lists as tuples, in their order)."""
    if isinstance(x, dict):
        return tuple((k, _frozen(v)) for k, v in x.items())
    if isinstance(x, (list, tuple)):
        return tuple(_frozen(v) for v in x)
    return x


# ---------------------------------------------------------------------------------------------- effects
@dataclass(frozen=True)
class EffectChoice:
    """``--effects``: ``start`` is 'auto' (the scene's choice), 'all' (the full model) or '' (exactly ``names``);
    ``names`` are added to the start (auto,x) or are the whole list."""

    start: str
    names: tuple

    @staticmethod
    def parse(value) -> "EffectChoice":
        items = (value,) if isinstance(value, str) else tuple(value or ("auto",))
        names = tuple(n.strip() for x in items for n in str(x).split(",") if n.strip()) or ("auto",)
        start = next((s for s in ("auto", "all") if s in names), "")
        return EffectChoice(start, tuple(n for n in names if n not in ("auto", "all")))

    @property
    def is_auto(self) -> bool:
        """The scene chooses (possibly plus named effects): its audit warns about what it left out."""
        return self.start == "auto"

    def check(self, specs: list[ModelSpec]) -> None:
        """Every named effect must belong to at least one model of the run."""
        known = {e for s in specs for e in s.cls.effect_names()}
        for e in self.names:
            if e not in known:
                raise InputError(f"unknown effect {e!r} for model(s) {', '.join(s.label for s in specs)} "
                                 f"(known: {', '.join(sorted(known))})")

    def for_model(self, cls: type[Model], scene: str | None) -> set[str]:
        """The effects switched on for one model (before the spec's extras)."""
        from ..scenes import auto_effects

        mine = [n for n in self.names if n in cls.effect_names()]
        if self.start == "auto":
            base = set(cls.resolve_effects(auto_effects(scene, cls)))
        elif self.start == "all":
            base = set(cls.resolve_effects("all"))
        else:
            return set(cls.resolve_effects(mine))
        return cls.with_effects(base, mine)


# ---------------------------------------------------------------------------------------------- models
def split_overrides(names: list[str], params: dict | None) -> dict[str, dict]:
    """Distribute overrides over model specs: 'vw.hs' targets model vw (all its variants), a bare 'hs' every model
    that has it; a table {vw = {hs = ...}} is the same as 'vw.hs'."""
    out: dict[str, dict] = {n: {} for n in names}
    bases = {n: spec_parts(n)[0] for n in names}

    def put(model: str, key: str, value):
        targets = [n for n in names if bases[n] == model or n == model]
        if not targets:
            raise InputError(f"parameters given for model {model!r}, which is not part of this run")
        if key not in accepted_params(bases[targets[0]]):
            raise InputError(f"unknown parameter {key!r} for model {bases[targets[0]]}")
        for n in targets:
            out[n][key] = value

    for key, value in (params or {}).items():
        if isinstance(value, dict):
            for k, v in value.items():
                put(key, k, v)
        elif "." in key:
            put(*key.split(".", 1), value)
        else:
            takers = [n for n in names if key in accepted_params(bases[n])]
            if not takers:
                raise InputError(f"unknown parameter {key!r} for model(s) {', '.join(names)}")
            for n in takers:
                out[n][key] = value
    return out


def accepted_params(name: str) -> set[str]:
    return {p.name for p in model_class(name).parameters}


def material_params(name: str, material: str | None) -> tuple[dict, str]:
    """The parameter set of model ``name`` from ``material`` (or its default material), and the material's name."""
    cls = model_class(name)
    mat = get_material(material or default_material(name))
    from_material = getattr(cls, "params_from_material", None)
    if from_material is not None:
        return dict(from_material(mat)), mat.name
    if name not in mat.params:
        carried = ", ".join(sorted(mat.params)) or "none"
        raise InputError(f"material {mat.name!r} has no parameters for model {name!r} (it carries: {carried})")
    return dict(mat.params[name]), mat.name


def build_model(spec, material: str | None = None, params: dict | None = None, effects=None,
                scene: str | None = None) -> Model:
    """A ready model from a spec ('vw', 'vw+igs', or a :class:`ModelSpec`): material parameters, then overrides.
    ``effects``: an :class:`EffectChoice`, or what ``--effects`` takes (None = auto: the scene's choice, or the
    model's defaults without a scene)."""
    if not isinstance(spec, ModelSpec):
        base, extra = spec_parts(spec)
        spec = ModelSpec(spec, base, tuple(extra))
    choice = effects if isinstance(effects, EffectChoice) else EffectChoice.parse(effects)
    values, _ = material_params(spec.name, material)
    values.update(params or {})
    cls = spec.cls
    on = cls.with_effects(choice.for_model(cls, scene), spec.extra)
    model = cls(values, effects=sorted(on))
    model.label = spec.label
    return model


def resolve_materials(specs: list[ModelSpec], material: str | None) -> tuple[dict, str]:
    """The material each model of a run takes, and the material of the run's start (its default void ratio).

    ``material``: one name for every model, or ``MODEL=NAME,MODEL=NAME`` to name one per model (the others then
    need one that carries them). Without it a single model takes its default material and several models the one
    material that carries all of them; where there is none that is bad input, naming the materials each model could
    take — a comparison never mixes sands silently. The start (e0) comes from the first model's material.
    """
    names = list(dict.fromkeys(s.name for s in specs))
    per_model: dict[str, str] = {}
    common = None
    if material:
        if "=" in material:
            for item in material.split(","):
                if "=" not in item:
                    raise InputError(f"material {material!r}: give NAME, or MODEL=NAME for each model")
                m, mat = (x.strip() for x in item.split("=", 1))
                if m not in names:
                    raise InputError(f"material {material!r} names model {m!r}, which is not part of this run")
                per_model[m] = get_material(mat).name
        else:
            common = get_material(material).name
    missing = [n for n in names if n not in per_model]
    if missing and common is None:
        if len(names) == 1:
            common = default_material(names[0])
        else:
            common = common_material(dict.fromkeys(missing))
            if common is None:
                from ..materials import MATERIALS

                options = "; ".join(f"{n}: {', '.join(m for m, mat in MATERIALS.items() if n in mat.params)}"
                                    for n in missing)
                raise InputError(f"no built-in material carries all of {', '.join(missing)}: name one per model, "
                                 f"e.g. --material {','.join(f'{n}=NAME' for n in missing)} ({options})")
    chosen = {s.label: per_model.get(s.name, common) for s in specs}
    return chosen, chosen[specs[0].label]


def default_e0(name: str, material: str | None) -> float:
    """The default start void ratio: the material's (or, without one, that of the model's default material)."""
    mat = get_material(material or default_material(spec_parts(name)[0]))
    return float(mat.e0) if mat.e0 is not None else DEFAULT_E0


def start_state(values: dict, model: Model, material: str | None) -> Start:
    """The start of a lab test: isotropic at ``p0`` or axisymmetric at ``sigma0`` = (A, R), void ratio ``e0`` (the
    material's by default), and ``h0`` for a model with intergranular strain (along the axis, compression +)."""
    e = default_e0(model.label, material) if values.get("e0") is None else float(values["e0"])
    options = {}
    h0 = values.get("h0")
    if h0 is not None and "igs" in model.effect_names():
        options["h0"] = np.array([float(h0), 0.0, 0.0, 0.0, 0.0, 0.0])
    if values.get("sigma0") is not None:
        a, r = values["sigma0"]
        return Start.axisymmetric(a, r, e, **options)
    p = DEFAULT_P0 if values.get("p0") is None else float(values["p0"])
    return Start.isotropic(p, e, **options)


def check_h0(values: dict, specs: list[ModelSpec]) -> None:
    if values.get("h0") is not None and not any(s.has_effect("igs") for s in specs):
        raise InputError("h0 is the start intergranular strain: none of the models has one")


def build_models(values: dict, scene: str | None) -> tuple[list[Model], str]:
    """The models of a run from the checked option values (model, material, params, igs, effects), each with its
    ``material``; and the material of the run's start (see :func:`resolve_materials`). Inside :func:`reusing_built`
    the models an earlier run built from the same values."""
    key = ("models", values["model"], bool(values.get("igs")), values.get("effects"), _frozen(values.get("params")),
           values.get("material"), scene, values.get("h0") is not None)
    return built(key, lambda: _build_models(values, scene))


def _build_models(values: dict, scene: str | None) -> tuple[list[Model], str]:
    specs = model_specs(values["model"], bool(values.get("igs")))
    names = [s.label for s in specs]
    choice = EffectChoice.parse(values.get("effects"))
    choice.check(specs)
    check_h0(values, specs)
    overrides = split_overrides(names, values.get("params"))
    materials, start_material = resolve_materials(specs, values.get("material"))
    models = []
    for s in specs:
        m = build_model(s, materials[s.label], overrides[s.label], choice, scene)
        m.material = materials[s.label]
        models.append(m)
    return models, start_material


def _is_auto(effects) -> bool:
    """Whether ``--effects`` lets the scene choose (EffectChoice.is_auto; a checked value, a tuple of names, is
    parsed once)."""
    try:
        return _is_auto_of(effects)
    except TypeError:  # not hashable
        return EffectChoice.parse(effects).is_auto


@functools.lru_cache(maxsize=64)
def _is_auto_of(effects) -> bool:
    return EffectChoice.parse(effects).is_auto


def pore_pressure(res) -> dict:
    """u_pore = σ_r(start) − σ_r: the excess pore pressure of an undrained test, whose total radial stress (the cell
    pressure) stays at its start value while the effective σ_r changes."""
    sig = res.stress
    sig_r = 0.5 * (sig[:, 1] + sig[:, 2])
    return {"u_pore": sig_r[0] - sig_r}


#: the columns of pore_pressure that the compiled refinement of a located number makes itself, with the same
#: operations (gshlab.engine.locate.F_U_PORE)
pore_pressure.kernel_columns = ("u_pore",)


def jsonable_options(values: dict) -> dict:
    """The option values of a run for its metadata (private entries and the parameter table left out)."""
    out = {}
    for k, v in values.items():
        if k.startswith("_") or k in ("params", "document"):
            continue
        out[k] = list(v) if isinstance(v, tuple) else v
    return out


# ---------------------------------------------------------------------------------------------- runs
class Labels:
    """A column of one value per run (a model's label, its material, a sweep point's status): ``values[i]`` on the
    next ``counts[i]`` rows. :meth:`array` makes it the object array a table holds; a sweep joins a batch's before
    it does (:meth:`joined`), one array per batch instead of one per run."""

    __slots__ = ("values", "counts")

    def __init__(self, values: tuple, counts: tuple):
        self.values, self.counts = tuple(values), tuple(counts)

    def __len__(self) -> int:
        return sum(self.counts)

    def array(self) -> np.ndarray:
        return np.repeat(np.fromiter(self.values, dtype=object, count=len(self.values)), self.counts)

    @staticmethod
    def joined(parts) -> "Labels":
        return Labels(tuple(v for p in parts for v in p.values), tuple(n for p in parts for n in p.counts))


@dataclass
class LabRun:
    """Several models through one path: their results, one long table, one metadata record."""

    command: str
    results: list = field(default_factory=list)  # gshlab.engine.result.Result
    options: dict = field(default_factory=dict)
    scene: str | None = None
    #: the lab test whose numbers (gshlab.tests_lab.metrics.NUMBERS) each run's are, located on its kept solution
    #: (None: a test read off its rows — cycles, run files)
    numbers: str | None = None

    def numbers_of(self, result) -> tuple[dict, dict]:
        """(values, missing) of :attr:`numbers` for one of the runs (computed once; summary line, comparison table,
        sweep summary and metadata all read these)."""
        from .metrics import numbers

        return numbers(self.numbers, result)

    def frame(self):
        """One long table. Columns that not every model defines (model-state columns such as rho_h) are left out
        when several models share the table — a CSV never holds NaN — and listed in the metadata
        (``columns_left_out``); a single-model run keeps them all."""
        import pandas as pd

        frames = [pd.DataFrame(d) for d in self._columns()]
        if not frames:
            return pd.DataFrame()
        if len(frames) == 1:  # nothing to leave out or join
            return frames[0]
        shared = self._shared()
        return pd.concat([f[shared] for f in frames], ignore_index=True, sort=False)

    def table(self):
        """:meth:`frame` without pandas (a :class:`gshlab.table.Table`: the same columns, rows and CSV bytes)."""
        from ..table import Table

        parts = self._columns()
        return Table.joined(parts, self._shared()) if parts else Table({})

    def _columns(self, axisym: list | None = None) -> list[dict]:
        """Each model's columns (:meth:`Result.data`, its axisymmetric ones from ``axisym`` where given: one dict per
        result), with the material it ran with (the column ``material``); built once per set of results (the table
        and the metadata both read them)."""
        key = tuple(id(r) for r in self.results)
        cached = self.__dict__.get("_columns_cache")
        if cached is None or cached[0] != key:
            out = [dict(r.data(None if axisym is None else axisym[k]), material=getattr(r.model, "material", "") or "")
                   for k, r in enumerate(self.results)]
            cached = self.__dict__["_columns_cache"] = (key, out)
        return cached[1]

    def _shared(self) -> list[str]:
        """The columns every model's table has, in the first one's order."""
        parts = self._columns()
        return [c for c in parts[0] if all(c in p for p in parts[1:])] if parts else []

    def columns(self, axisym: list | None = None) -> dict:
        """The columns of :meth:`frame` (name -> column, in its order), joined without pandas: what a sweep point
        keeps (its table is made once per batch; ``axisym``: the results' axisymmetric columns, as
        :meth:`_columns`). A column of one value per model (``model``, ``material``) is a :class:`Labels`; the
        others are arrays."""
        parts = self._columns(axisym)
        if not parts:
            return {}
        rows = tuple(len(r.t) for r in self.results)
        if len(parts) == 1:
            return {c: v if isinstance(v, np.ndarray) or (not isinstance(v, str) and np.ndim(v)) else
                    Labels((v,), rows) for c, v in parts[0].items()}
        out = {}
        for c in self._shared():
            vs = [p[c] for p in parts]
            if not any(isinstance(v, np.ndarray) or np.ndim(v) for v in vs):
                out[c] = Labels(tuple(vs), rows)
            else:
                out[c] = np.concatenate([Labels((v,), (n,)).array() if np.ndim(v) == 0 else v
                                         for v, n in zip(vs, rows)])
        return out

    def columns_left_out(self) -> list[str]:
        parts = self._columns()
        cols = {c for p in parts for c in p}
        return sorted(c for c in cols if not all(c in p for p in parts))

    @property
    def stopped(self):
        return [(r.model.label, r.stopped) for r in self.results if r.stopped is not None]

    @property
    def failed(self) -> bool:
        return any(s.kind == "failure" for _, s in self.stopped)

    def metadata(self) -> dict:
        rs = self.results
        meta = {
            "gshlab_version": __version__,
            "command": self.command,
            "models": [r.model.label for r in rs],
            "params": {r.model.label: dict(r.model.params) for r in rs},
            "path": rs[0].path.describe() if rs else [],
            "start": _start_meta(rs[0].start) if rs else {},
            "tol": rs[0].tol if rs else None,
            "integrator": rs[0].integrator if rs else None,
            "effects": {r.model.label: sorted(r.model.effects_on) for r in rs},
            "dropped": {r.model.label: dict(r.dropped) for r in rs},
            "variant_changes": {r.model.label: dict(r.variant_changes) for r in rs if r.variant_changes},
            "scene": self.scene,
            "columns_left_out": self.columns_left_out(),
            "warnings": [w for r in rs for w in r.warnings],
            "error_estimate": max((r.stats.error_estimate for r in rs), default=0.0),
            "steps": sum(r.stats.steps for r in rs),
            "rhs_evals": sum(r.stats.rhs_evals for r in rs),
            "seconds": sum(r.stats.seconds for r in rs),
            "options": self.options,
            "runs": [dict(r.metadata(), material=getattr(r.model, "material", None), start=_start_meta(r.start),
                          **self._numbers_meta(r)) for r in rs],
        }
        stops = self.stopped
        if stops:
            name, s = stops[0]
            meta["stopped"] = dict(s.as_dict(), model=name)
            if len(stops) > 1:
                meta["stopped"]["others"] = [dict(x.as_dict(), model=n) for n, x in stops[1:]]
        return meta

    def _numbers_meta(self, r) -> dict:
        """A run's numbers for its metadata entry: ``metrics`` {name: value}, ``metrics_missing`` {name: why} and
        ``metrics_located`` (true: located on the run's solution, false: read off its rows)."""
        if self.numbers is None:
            return {}
        values, missing = self.numbers_of(r)
        return {"metrics": {k: (bool(v) if isinstance(v, bool) else float(v)) for k, v in values.items()},
                "metrics_missing": dict(missing), "metrics_located": r.solution is not None,
                "metrics_rows": len(r.t)}


def _start_meta(start: Start) -> dict:
    """The start of a run: the stress (Mandel and its p, q), the void ratio, the model-specific start options."""
    sig = np.asarray(start.sigma, dtype=float)
    p = float(sig[:3].mean())
    return {"sigma_mandel_kPa": [float(x) for x in sig], "p0": p, "q0": float(sig[0] - 0.5 * (sig[1] + sig[2])),
            "e0": start.e0, **{k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in start.options.items()}}


def run_lab(values: dict, path_for, *, command: str, scene: str | None, start_for=None, extra=None,
            numbers: str | None = None) -> LabRun:
    """Build every model of the run, its path and start state, check them all, then simulate each.

    ``path_for(model) -> Path`` (paths rarely depend on the model); ``start_for(model, material) -> Start`` (default:
    :func:`start_state` from p0/sigma0/e0/h0); ``extra(result) -> {column: array}`` adds lab columns (u_pore, ...);
    ``numbers``: the lab test whose numbers the runs have (:data:`gshlab.tests_lab.metrics.NUMBERS`): the runs then
    keep their continuous solutions, and the numbers are located on them.
    Nothing runs before every model, path and start is known to be valid: bad input never follows partial output.
    """
    models, material = build_models(values, scene)
    start_for = start_for or (lambda m, mat: start_state(values, m, mat))
    cases = []
    for model in models:
        path: Path = path_for(model)
        start: Start = start_for(model, material)
        with blaming_given_parameters(values, model):
            y0 = initial_vector(model, start)
        cases.append((model, path, start, y0))
    rows, mem = count_rows([c[:3] for c in cases])
    if _COUNT_ROWS.get():
        raise RowCount(rows, mem)
    refuse_rows(rows, mem, values)
    run = LabRun(command, options=jsonable_options(values), scene=scene, numbers=numbers)
    auto = _is_auto(values.get("effects"))
    budget = values.get("max_seconds")
    deadline = None if budget is None else time.monotonic() + budget
    for model, path, start, y0 in cases:
        left = None if deadline is None else max(deadline - time.monotonic(), 1e-9)
        # the continuous solution where a number is located on it: the test's, or the void-ratio check's crossing
        keep = numbers is not None and (_NUMBERS.get() or _void_ratio_checked(model) is not None)
        with blaming_given_parameters(values, model):
            res = simulate(model, path, start, integrator=values["integrator"], tol=values["tol"],
                           max_steps=values["max_steps"], max_seconds=left, y0=y0, keep_solution=keep)
        if extra is not None:
            res.extra.update(extra(res))
            res.lab_columns = extra
        check_void_ratio(res)
        check_calibration_density(res, getattr(model, "material", None))
        if _AUDIT.get():
            interpreted = not jit.consider_switch()  # the audit's kernels: compiled where the run has found it pays
            cpu = time.process_time() if interpreted else 0.0
            audit(res, scene, auto=auto, values=values)
            if interpreted:
                jit.note_interpreted(time.process_time() - cpu)
            if res.dropped or res.stats.audit_seconds:
                res.stats.audit_backend = "python" if interpreted else "numba"
        run.results.append(res)
    return run


class blaming_given_parameters:  # noqa: N801 - used as a context manager, like contextlib's (and cheaper per run)
    """A start the model refuses (bad input) names the parameters the user gave it, the likely cause (an absurd
    ``--param A0=1e300`` makes the start state overflow)."""

    __slots__ = ("values", "model")

    def __init__(self, values: dict, model: Model):
        self.values, self.model = values, model

    def __enter__(self):
        return self

    def __exit__(self, kind, e, tb):
        if kind is None or not issubclass(kind, InputError):
            return False
        model = self.model
        given = split_overrides([model.label], self.values.get("params")).get(model.label) or {}
        if not given:
            return False
        units = {p.name: p.unit for p in type(model).parameters}
        text = ", ".join(f"{k} = {v:g}{' ' + units[k] if units.get(k) not in (None, '', '-') else ''}"
                         for k, v in given.items())
        raise InputError(f"{e} (with the parameters given: {text})") from None


def row_bytes(nq: int) -> int:
    """The memory one output row of a run of a model with ``nq`` state variables takes while the run is held and
    written, in bytes: the state row as the driver collects it (a NumPy row of 7 + nq numbers, ~112 bytes of its
    own), the stacked states, the table's columns (measured: ~560 bytes a row for vw; tests/test_promises.py holds
    the estimate to what a run takes)."""
    return 112 + 16 * (7 + nq) + 8 * 16


def count_rows(cases) -> tuple[int, int]:
    """(rows, bytes) a run of ``cases`` (model, path, start) makes: the start and every segment's points."""
    rows = mem = 0
    for model, path, _ in cases:
        n = 1 + sum(seg.points for seg in path.segments)
        rows += n
        mem += n * row_bytes(model.nq)
    return rows, mem


def refuse_rows(rows: int, mem: float, values: dict, what: str = "the run") -> None:
    """InputError when ``rows`` (taking ``mem`` bytes) exceed the run's ``max_rows``, naming both and the option."""
    cap = values.get("max_rows") or MAX_ROWS_DEFAULT
    if rows > cap:
        raise InputError(f"{what} would make {rows:.3g} output rows (about {mem / 1e9:.3g} GB of memory), more than "
                         f"the {cap:.3g} allowed: fewer points, segments or models, or raise "
                         f"{spelled('max_rows', values.get('_source', 'api'))}")


class RowCount(Exception):
    """Raised by :func:`run_lab` inside :func:`counting_rows` instead of running (and before any refusal of its
    rows): what the run would make."""

    def __init__(self, rows: int, mem: int):
        super().__init__(rows, mem)
        self.rows, self.bytes = rows, mem


_COUNT_ROWS = contextvars.ContextVar("gshlab_count_rows", default=False)


@contextlib.contextmanager
def counting_rows():
    """Inside this block a lab run checks everything, then raises :class:`RowCount` instead of running (a sweep
    estimates its table before any point runs)."""
    token = _COUNT_ROWS.set(True)
    try:
        yield
    finally:
        _COUNT_ROWS.reset(token)


#: what a run does where the void ratio leaves its material's range (for a model without bounds of its own): it warns
#: (stderr, ``warnings``, the JSON's ``runs[].void_ratio_range``, the summary line) and goes on
VOID_RATIO_POLICY = "warning"


def _void_ratio_checked(model):
    """The void-ratio range :func:`check_void_ratio` holds ``model``'s runs to (None: its material has none, or the
    model has density bounds of its own)."""
    material = getattr(model, "material", None)
    voids = get_material(material).void_ratio_range if material else None
    return None if voids is None or {"e_below_ed", "e_above_ei"} & set(model.limits) else voids


def check_void_ratio(res) -> None:
    """Where the run's void ratio leaves the range of its model's material (:class:`gshlab.materials.VoidRatioRange`):
    warn once (``res.warnings``, stderr) naming the bound, where it is crossed and the state furthest out, and record
    it as ``res.void_ratio_range`` (the JSON's ``runs[].void_ratio_range``).

    The policy (VOID_RATIO_POLICY) is the same for every model without density bounds of its own — GSH's void-ratio
    law and Kolymbas's equation go on outside the range, where their numbers no longer describe the sand: a warning,
    not a limit. vw has bounds of its own, e_d and e_i (limits ``e_below_ed``, ``e_above_ei``), and is held to them.
    The crossing is located on the run's solution where it kept one (else at the first row outside)."""
    import sys

    from .metrics import Curve

    voids = _void_ratio_checked(res.model)
    if voids is None or len(res.void_ratio) == 0:
        return
    material = res.model.material
    sig = res.stress
    e, p = res.void_ratio, (sig[:, 0] + sig[:, 1] + sig[:, 2]) / 3.0  # the rows' mean stress (as the table's p)
    out = voids.departure(e, p)
    if out is None:
        return
    k, side, _ = out
    name = voids.names[side]
    sign = -1.0 if side == 0 else 1.0

    def excess(s):  # > 0 outside, on this side
        return sign * (s["e"] - voids.at(s["p"])[side])

    curve = Curve(res.columns(), res)
    t_out = curve.crossing(excess, 0.0) if k > 0 else curve.start
    t_far, _ = curve.extreme(excess)
    at, far = curve.at(t_out), curve.at(t_far)
    res.void_ratio_range = {
        "policy": VOID_RATIO_POLICY, "material": material, "bound": name, "side": "below" if side == 0 else "above",
        "located": curve.located,
        "leaves": {c: float(at[c][0]) for c in ("eps_a", "e", "p")} | {"bound": float(voids.at(at["p"])[side][0])},
        "furthest": {c: float(far[c][0]) for c in ("eps_a", "e", "p")} | {"bound": float(voids.at(far["p"])[side][0])}}
    where = "at the start" if k == 0 else f"at eps_a = {at['eps_a'][0]:.4g}"
    lo = res.void_ratio_range["leaves"]
    fo = res.void_ratio_range["furthest"]
    further = ("" if t_far == t_out else f", furthest out at e = {fo['e']:.4f} ({name} = {fo['bound']:.4f}, "
                                         f"p = {fo['p']:.4g} kPa, eps_a = {fo['eps_a']:.4g})")
    state = (f"e = {lo['e']:.4f} {'<' if side == 0 else '>'} {name} = {lo['bound']:.4f}" if k == 0 else
             f"e = {name} = {lo['e']:.4f}")
    res.warnings.append(
        f"{res.model.label}: the void ratio leaves the range of material {material} {where}: {state} at "
        f"p = {lo['p']:.4g} kPa{further}; beyond it the parameters do not describe this material (a warning: the run "
        f"goes on; gshlab materials {material}: void-ratio range)")
    print(f"gshlab: warning: {res.warnings[-1]}", file=sys.stderr, flush=True)


def check_calibration_density(res, material: str | None) -> None:
    """A parameter set calibrated at one density whose equation does not follow e (Kolymbas's,
    :attr:`gshlab.materials.Material.calibrated_at`) describes the sand at that density whatever e0: record it as
    ``res.calibrated_at`` (the JSON's ``runs[].calibrated_at``) and warn where the run's e0 is further than
    CALIBRATION_E_TOLERANCE from it."""
    import sys

    from ..materials import CALIBRATION_E_TOLERANCE

    cal = get_material(material).calibrated_at.get(res.model.name) if material else None
    if cal is None:
        return
    e_cal, source = cal
    e0 = float(res.start.e0)
    far = abs(e0 - e_cal) > CALIBRATION_E_TOLERANCE
    res.calibrated_at = {"e": e_cal, "e0": e0, "far": far, "tolerance": CALIBRATION_E_TOLERANCE, "source": source}
    if far:
        res.warnings.append(
            f"{res.model.label}: its parameter set (material {material}) was calibrated at one density, e = "
            f"{e_cal:g}, and its equation does not follow e: from e0 = {e0:g} it still responds as the sand at "
            f"e = {e_cal:g}, not as the sand at e0 (gshlab materials {material}: calibrated at)")
        print(f"gshlab: warning: {res.warnings[-1]}", file=sys.stderr, flush=True)


_AUDIT = contextvars.ContextVar("gshlab_audit", default=True)
#: whether runs keep their continuous solutions for the numbers located on them (:func:`numbers_unneeded`)
_NUMBERS = contextvars.ContextVar("gshlab_numbers", default=True)


@contextlib.contextmanager
def _off(switch: contextvars.ContextVar):
    """``switch`` False inside this block (as it was after)."""
    token = switch.set(False)
    try:
        yield
    finally:
        switch.reset(token)


def audit_disabled():
    """Skip the post-run estimate of left-out effects (``dropped``, its warnings) inside this block; the simulated
    curves are the same (sweeps with --no-audit, the optimiser loop of calibrate)."""
    return _off(_AUDIT)


def numbers_unneeded():
    """Inside this block no one reads a run's numbers (a sweep without them): runs keep no continuous solution
    but where the void-ratio check locates a crossing on it (the tables and warnings are the same; ~12 % of a vw
    sweep's time goes to keeping them)."""
    return _off(_NUMBERS)


def audit(res, scene: str | None, auto: bool = True, values: dict | None = None) -> None:
    """Fill ``res.dropped`` with an estimate of what each left-out effect would have contributed (the relative
    change of the stress path a rerun with it would show: docs/effects.md), its cost in ``res.stats.audit_seconds``;
    with ``auto`` (the scene chose the effects) warn where one exceeds max(tol, the scene's allowance), with advice
    spelled for where the run came from (``values["_source"]``). An effect that makes a model variant
    (:data:`gshlab.scenes.VARIANTS`: ``vw+igs``) is not left out: its estimate goes to ``res.variant_changes``,
    under the variant's name, and is never warned about (:func:`variant_notes` says it in words)."""
    import sys

    from ..engine.audit import COUNTERS, RHS, audit_plans, relative_contributions
    from ..scenes import VARIANTS, allowance, variant_name

    tic, loading = time.perf_counter(), res.stats.compile_seconds
    model = res.model
    n = len(res.t)
    if res.stopped is not None and res.stopped.kind == "limit" and n > 2:
        n -= 1  # the row at a limit is where the strain rate may diverge: no effect estimate is meaningful there
    if len(model.effects_on) == len(model.effects) or n < 2:
        return
    reached = max(int(res.segment[n - 1]), 0) + 1  # segments are run in order: the first ones
    plans = audit_plans(model, bool(res.controls[3][:reached].any()))
    dropped, rows = dict(plans.exact), {}
    for eff, stress_of_rates in plans.direct.items():
        dropped[eff] = _direct_contribution(res, n, stress_of_rates)
    if plans.twins:  # a twin that refuses this start (a void ratio outside its bounds) gets no estimate
        counts = np.zeros(COUNTERS)
        dropped.update(relative_contributions(res, n, plans, counts, rows))
        res.stats.audit_rhs_evals = int(counts[RHS])
    res.dropped = {eff: dropped[eff] for eff in plans.off if eff in dropped and eff not in VARIANTS}
    res.dropped_rows = {eff: k for eff, k in rows.items() if eff not in VARIANTS}
    variant = {eff: variant_name(model.label, eff) for eff in plans.off if eff in dropped and eff in VARIANTS}
    res.variant_changes = {name: dropped[eff] for eff, name in variant.items()}
    res.variant_rows = {name: rows[eff] for eff, name in variant.items() if eff in rows}
    res.stats.audit_seconds = time.perf_counter() - tic - (res.stats.compile_seconds - loading)
    if not auto:
        return  # the user chose the effects: report what was left out, do not warn
    values = values or {}
    for eff, v in res.dropped.items():
        limit = max(res.tol, allowance(scene, eff))
        if v > limit:
            over = (f" over its first {res.dropped_rows[eff]} rows (there the run with it would leave one of its "
                    "limits)" if eff in res.dropped_rows else "")
            res.warnings.append(
                f"{model.label}: leaving out '{eff}' changes the stress path by about {v:.2g} (relative){over}, more "
                f"than the {limit:.2g} accepted here; "
                f"{rerun_hint(eff, values.get('_source', 'api'), scene, values)}")
            print(f"gshlab: warning: {res.warnings[-1]}", file=sys.stderr, flush=True)


def variant_notes(res) -> list[str]:
    """One line per model variant the audit sized (``res.variant_changes``): what running it instead would change —
    information about another model, not a judgement of this run (``--verbose`` prints them as ``note:`` lines)."""
    from ..scenes import VARIANTS, variant_effect

    out = []
    for name, v in res.variant_changes.items():
        what = VARIANTS[variant_effect(name)][0]
        rows = res.variant_rows.get(name)
        over = f" over its first {rows} rows" if rows is not None else ""
        out.append(f"{res.model.label}: the model variant {name} ({what}) would change this stress path by about "
                   f"{v:.2g} (relative, estimated{over})")
    return out


def rerun_hint(effect: str, source: str = "cli", scene: str | None = None, options: dict | None = None) -> str:
    """How to include a left-out effect, spelled for where the run came from: ``source`` "cli" (command-line
    options), "api" (keyword arguments) or "toml" (a run file's keys); in a ``gshlab run`` scene the run file's key
    comes first. ``options``: the run's option values (the effects already asked for are kept; viscosity names the
    rate options the test has)."""
    options = options or {}
    run_file = scene in ("run", "run-coaxial")
    if effect == "viscosity":
        if run_file:
            how = "longer segment durations"
        else:
            how = "a smaller " + (" or ".join(spelled(k, source) for k in ("rate", "stress_rate") if k in options)
                                  or "loading rate")
        return f"load more slowly ({how}): the viscous stress is not fed back in this version"
    given = options.get("effects")
    items = [given] if isinstance(given, str) else list(given or ["auto"])
    chosen = ",".join(dict.fromkeys([*(x.strip() for i in items for x in str(i).split(",") if x.strip()), effect]))
    keys = {"cli": f"--effects {chosen}", "api": f'effects="{chosen}"', "toml": f'effects = "{chosen}"'}
    if run_file:
        also = {"cli": "rerun with ", "api": "pass "}.get(source)
        return f"set {keys['toml']} in the run file" + (f" (or {also}{keys[source]})" if also else "")
    return {"cli": "rerun with ", "api": "pass "}.get(source, "set ") + keys.get(source, keys["cli"])


def _direct_contribution(res, n: int, stress_of_rates) -> float:
    """max_k |σ_effect(D_k)| / max_k |σ_k| for a stress the effect adds without being fed back, D_k the mean strain
    rate of the row interval that ends at row k (the start row takes the first interval's: the same maximum);
    ``stress_of_rates`` a function of rows of D or a linear map (gshlab.models.base.AuditPlan)."""
    if isinstance(stress_of_rates, np.ndarray):
        from ..engine.audit import direct_contribution

        return direct_contribution(res, n, stress_of_rates)
    t, eps = res.t[:n], res.strain[:n]
    dt = t[1:] - t[:-1]
    dt[dt <= 0.0] = np.inf
    extra = stress_of_rates((eps[1:] - eps[:-1]) / dt[:, None])
    sig = res.stress[:n]
    top = math.sqrt(float((sig * sig).sum(axis=1).max()))
    return math.sqrt(float((extra * extra).sum(axis=1).max())) / top if top > 0.0 else 0.0
