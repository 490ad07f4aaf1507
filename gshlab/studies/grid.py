"""Sweep keys and points: ``--grid KEY=V1,V2,...``, ``--random KEY=LOW:HIGH[:log] --samples N --seed S``.

A key names either an **option** of the test (its declared name, ``-`` or ``_``: ``p0``, ``axial-strain``,
``drained``, ``material``, ``tol``, ``sig-a0``, ...) or a **model parameter** as ``--param`` takes it (``hs``, or
``vw.hs`` for one model). Options win where a name is both; ``MODEL.KEY`` always means the parameter. Values are
converted and checked exactly as on the command line (the option's declaration; a parameter's admissible range), so
a bad value is an :class:`InputError` before anything runs. Pair-valued options (``sigma0``) write their two numbers
as ``A/R``.

Points: the Cartesian product of the grid axes (the first key varies slowest), each crossed with the same ``N``
random samples (uniform, or log-uniform with ``:log``; integers for integer options) drawn from
``numpy.random.default_rng(seed)``.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

from ..errors import InputError
from ..inputs import number, text_number
from ..tests_lab.options import Option

MAX_POINTS = 1_000_000


@dataclass(frozen=True)
class Axis:
    """One swept key: where its value goes (``option`` -> a lab keyword, ``param`` -> ``params[target]``)."""

    key: str  # the column name in the outputs
    kind: str  # "option" | "param"
    target: str
    values: tuple = ()  # grid values (typed); empty for a random axis
    low: float | None = None  # random axes
    high: float | None = None
    log: bool = False
    integer: bool = False
    pair: bool = False  # values are pairs written A/R (kept as text for the key column)

    @property
    def is_random(self) -> bool:
        return self.low is not None


def split_item(text: str, flag: str) -> tuple[str, str]:
    if not isinstance(text, str) or "=" not in text:
        raise InputError(f"{flag} expects KEY={'V1,V2,...' if flag == '--grid' else 'LOW:HIGH'}, got {text!r}")
    key, rhs = text.split("=", 1)
    key = key.strip()
    if not key:
        raise InputError(f"{flag} {text!r}: the key is empty")
    return key, rhs.strip()


class KeyResolver:
    """Resolves keys against the test's declared options and the selected models' parameters."""

    def __init__(self, test, model_names: list[str]):
        from ..models.registry import model_class
        from ..tests_lab.common import spec_parts

        self.test = test
        self.options = sweepable_options(test)
        self.models = list(model_names)  # specs ('vw', 'vw+igs'); parameters belong to the base model
        self.bases = {n: spec_parts(n)[0] for n in self.models}
        self.params = {n: {p.name: p for p in model_class(b).parameters} for n, b in self.bases.items()}

    def resolve(self, key: str) -> tuple[str, str, str]:
        """key -> (column name, kind, target)."""
        if "." in key:
            mname, pname = key.split(".", 1)
            specs = self._specs(mname)
            if not specs:
                raise InputError(f"sweep key {key!r} names model {mname!r}, which is not part of this run "
                                 f"(models: {', '.join(self.models)})")
            if pname not in self.params[specs[0]]:
                raise InputError(f"sweep key {key!r}: model {mname} has no parameter {pname!r} "
                                 f"(known: {', '.join(self.params[specs[0]])})")
            return key, "param", key
        name = key.replace("-", "_")
        if name == "model":
            raise InputError("model is not a sweep key: give the models with --model (each runs at every point)")
        if name in self.options:
            return name, "option", name
        if any(key in ps for ps in self.params.values()):
            return key, "param", key
        raise InputError(f"unknown sweep key {key!r}: not an option of {self.test.name} "
                         f"({', '.join(sorted(self.options))}) nor a parameter of {', '.join(self.models)}")

    def _specs(self, model: str) -> list[str]:
        """The model specs a ``MODEL.`` prefix targets: the spec itself, or every variant of a base model."""
        return [n for n in self.models if n == model or self.bases[n] == model]

    def takers(self, target: str) -> list:
        """The Param objects a parameter key sets (one per model that has it)."""
        if "." in target:
            m, p = target.split(".", 1)
            return [(n, self.params[n][p]) for n in self._specs(m)]
        return [(m, ps[target]) for m, ps in self.params.items() if target in ps]

    def convert(self, axis_kind: str, target: str, raw, flag: str, typed: bool = False):
        """One value as the command line would take it (text), or with ``typed`` (from Python) as the Python keyword
        would: strictly, a string is never a number or a boolean. A pair keeps its text A/R: the key column shows
        it."""
        if not typed:
            raw = raw.strip()
            if raw == "":
                raise InputError(f"{flag} {target}: empty value")
        if axis_kind == "param":
            if typed:
                v = Option(target, "float").check(raw, "api")
            else:
                v = number(text_number(raw, f"{flag} {target}"), f"{flag} {target}")
            for model, par in self.takers(target):
                par.check(v, model)
            return v
        opt = self.options[target]
        if opt.type == "pair" and not typed and len(raw.split("/")) != 2:
            raise InputError(f"{flag} {target}: expected two numbers A/R, got {raw!r}")
        try:
            value = opt.check(raw, "api") if typed else opt.parse(raw, "cli")
        except InputError as e:
            raise InputError(f"{flag} {target}: {e}") from None
        if opt.type == "pair":
            return "/".join(repr(x) for x in value) if typed else raw
        return value

    def number_type(self, axis_kind: str, target: str) -> str:
        """'float' or 'int' for keys that can be sampled; else raise."""
        if axis_kind == "param":
            return "float"
        t = self.options[target].type
        if t in ("int", "float"):
            return t
        raise InputError(f"--random {target}: only numeric options and parameters can be sampled")


def sweepable_options(test) -> dict:
    """name -> declaration of every option a key may name: the test's sweepable inputs, the halves of its pairs
    (``sig_a0``), their aliases."""
    out = {}
    for o in test.inputs:
        if not o.sweep:
            continue
        out[o.name] = o
        for a in o.aliases:
            out[a] = o
        for part in o.parts:
            out[part] = Option(part, "float", None, o.help, unit=o.unit, low=o.low, high=o.high,
                               low_open=o.low_open, high_open=o.high_open)
    return out


def grid_axis(resolver: KeyResolver, item) -> Axis:
    """``KEY=V1,V2,...`` (text), or ``(key, [values])`` from Python (the values as they are, checked strictly)."""
    typed = isinstance(item, tuple)
    if typed:
        key, raw, flag = item[0], list(item[1]), "grid"
        if not raw:
            raise InputError(f"grid {key}: no values")
    else:
        key, rhs = split_item(item, "--grid")
        raw, flag = rhs.split(","), "--grid"
        if not rhs or any(not v.strip() for v in raw):
            raise InputError(f"--grid {key}: expected a comma-separated list of values, got {rhs!r}")
    column, kind, target = resolver.resolve(key)
    values = tuple(resolver.convert(kind, target, v, flag, typed) for v in raw)
    pair = kind == "option" and resolver.options[target].type == "pair"
    return Axis(column, kind, target, values=values, pair=pair)


def random_axis(resolver: KeyResolver, item) -> Axis:
    """``KEY=LOW:HIGH[:log]`` (text), or ``(key, (low, high[, "log"]))`` from Python."""
    typed = isinstance(item, tuple)
    if typed:
        key, spec, flag = item[0], item[1], "random"
        parts = list(spec) if isinstance(spec, (list, tuple)) else []
        log = len(parts) == 3 and parts[2] == "log"
    else:
        key, spec = split_item(item, "--random")
        parts, flag = [p.strip() for p in spec.split(":")], "--random"
        log = len(parts) == 3 and parts[2].lower() == "log"
    if len(parts) not in (2, 3) or (len(parts) == 3 and not log):
        raise InputError(f"{flag} {key}: expected LOW:HIGH or LOW:HIGH:log, got {spec!r}")
    column, kind, target = resolver.resolve(key)
    ntype = resolver.number_type(kind, target)
    lo = resolver.convert(kind, target, parts[0], flag, typed)
    hi = resolver.convert(kind, target, parts[1], flag, typed)
    if not lo < hi:
        raise InputError(f"{flag} {key}: LOW must be below HIGH, got {parts[0]}:{parts[1]}")
    if log and lo <= 0:
        raise InputError(f"{flag} {key}: a log-uniform range needs LOW > 0, got {parts[0]}")
    return Axis(column, kind, target, low=float(lo), high=float(hi), log=log, integer=(ntype == "int"))


def build_axes(resolver: KeyResolver, grid=(), random=(), samples=None) -> list[Axis]:
    """Parse every --grid and --random item (strings ``KEY=...``, ``(key, values)`` pairs from Python, or ready
    :class:`Axis` objects)."""
    axes = [a if isinstance(a, Axis) else grid_axis(resolver, a) for a in grid]
    raxes = [a if isinstance(a, Axis) else random_axis(resolver, a) for a in random]
    if raxes and samples is None:
        raise InputError("--random needs --samples N")
    if samples is not None and not raxes:
        raise InputError("--samples needs at least one --random KEY=LOW:HIGH")
    seen: dict[tuple, str] = {}
    for a in axes + raxes:
        ident = (a.kind, a.target)
        if a.key in seen.values() or ident in seen:
            raise InputError(f"sweep key {a.key!r} is given twice")
        seen[ident] = a.key
    if not axes and not raxes:
        raise InputError("a sweep needs at least one --grid KEY=V1,V2,... or --random KEY=LOW:HIGH")
    return axes + raxes


def expand(axes: list[Axis], samples: int | None = None, seed: int = 0) -> list[tuple]:
    """The points: tuples of values in the order of ``axes`` (grid product, each crossed with the samples)."""
    grid = [a for a in axes if not a.is_random]
    rand = [a for a in axes if a.is_random]
    n_grid = math.prod(len(a.values) for a in grid)
    n = n_grid * (samples or 1)
    if n > MAX_POINTS:
        raise InputError(f"the sweep has {n} points, more than the limit of {MAX_POINTS}")
    draws = _draw(rand, samples, seed) if rand else [()]
    order = [axes.index(a) for a in grid + rand]
    points = []
    for combo in itertools.product(*(a.values for a in grid)):
        for d in draws:
            flat = combo + d
            points.append(tuple(flat[order.index(i)] for i in range(len(axes))))
    return points


def _draw(rand: list[Axis], samples: int, seed: int) -> list[tuple]:
    import numpy as np

    try:
        rng = np.random.default_rng(seed)
    except (TypeError, ValueError):
        raise InputError(f"--seed must be a non-negative integer, got {seed!r}") from None
    u = rng.random((int(samples), len(rand)))
    out = []
    for row in u:
        vals = []
        for a, x in zip(rand, row):
            if a.integer:
                vals.append(int(min(a.high, math.floor(a.low + x * (a.high - a.low + 1)))))
            elif a.log:
                vals.append(float(math.exp(math.log(a.low) + x * (math.log(a.high) - math.log(a.low)))))
            else:
                vals.append(float(a.low + x * (a.high - a.low)))
        out.append(tuple(vals))
    return out


def apply_point(base_args: dict, axes: list[Axis], values: tuple) -> dict:
    """The options of one point: the sweep's options with the swept options and parameters set (a pair's text A/R
    becomes its two numbers)."""
    args = dict(base_args)
    params = dict(args.get("params") or {})
    for a, v in zip(axes, values):
        if a.kind == "option":
            args[a.target] = tuple(float(x) for x in v.split("/")) if a.pair else v
        else:
            params.pop(a.target, None)  # re-insert last: a grid value wins over --param/--params
            params[a.target] = v
    if params:
        args["params"] = params
    return args
