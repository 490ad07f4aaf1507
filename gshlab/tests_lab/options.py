"""Declared options: each lab test declares its options once, and everything a user meets is made from that.

An :class:`Option` holds the name (the Python keyword; the CLI spells it ``--name-with-dashes``), the type, the
default, the unit, the admissible range and the help text. From the declarations of a :class:`LabTest` come

* the **command line** (``gshlab.cli`` generates one click command per test: options, help texts, defaults shown),
* the **Python signature** of ``gshlab.triaxial(...)`` and friends (``inspect.signature`` lists the options),
* the keys a **TOML** file or a calibration campaign may set, and the keys a **sweep** may vary,

and one validation for all of them (:meth:`LabTest.bind`). Types are strict: a string is never a boolean or a
number, a boolean never a number; text is converted only where the user typed text (the command line, ``--grid``).
Every number has a range, so nothing absurd reaches the engine (rates and durations included: within the ranges the
rate-independent models give rate-independent numbers). A bad value is an :class:`~gshlab.errors.InputError`
naming the option as the user spelled it, before anything runs.

Only the standard library is imported here: the CLI builds its commands from these declarations at start-up.
"""
from __future__ import annotations

import functools
import numbers
from dataclasses import dataclass, field, replace
from typing import Any, Callable

from ..errors import InputError
from ..inputs import flag, number, range_text, text_number


def spelled(name: str, source: str) -> str:
    """``axial_strain`` as the user wrote it: ``--axial-strain`` on the command line (source ``cli``),
    ``axial_strain`` in Python keywords (``api``) and TOML files (``toml``)."""
    return "--" + name.replace("_", "-") if source == "cli" else name


@dataclass(frozen=True)
class Option:
    """One option of a lab test.

    ``type``: ``float``, ``int``, ``bool``, ``str``, ``choice`` (one of ``choices``), ``pair`` (two floats A,R),
    ``floats`` (one or several floats), ``models`` (model specs), ``effects``, ``params`` (a parameter table) or
    ``path`` (an output file; ``-`` is stdout). ``low``/``high`` bound numbers (closed unless ``*_open``).
    ``flag``: the CLI spelling of a boolean (``--drained/--undrained``, or ``--igs`` for an on-switch);
    ``aliases``: other names of the same option (keywords; the CLI spells them with dashes), kept for old scripts;
    ``parts``: for a pair, the names of its two halves as separate options (``sig_a0``, ``sig_r0`` for
    ``sigma0``). ``sweep``: may be a ``--grid`` key. ``output``: an output file of the command line only (not a
    keyword of the Python function). ``known``: for a name (``str``), the function that lists the admissible ones
    (a registry such as the materials, looked up when a value is checked, so building the commands imports nothing).
    """

    name: str
    type: str
    default: Any = None
    help: str = ""
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple = ()
    flag: str = ""
    aliases: tuple = ()
    parts: tuple = ()
    metavar: str = ""
    sweep: bool = True
    output: bool = False
    known: Callable | None = None

    # ----------------------------------------------------------------------------------------------- spelling
    @property
    def cli(self) -> str:
        return "--" + self.name.replace("_", "-")

    def help_text(self, source: str = "cli") -> str:
        """The help line: what it is, its unit, its range and its default (a switch's default spelled for ``source``:
        ``--drained`` on the command line, ``True`` in Python)."""
        parts = [self.help.rstrip(".")]
        if self.unit and self.unit != "-":
            parts[0] += f" [{self.unit}]"
        rng = self.range_text()
        if rng and self.type in ("float", "int", "pair", "floats"):
            parts.append(f"range {rng}")
        if self.type == "bool" and "/" in self.flag and not self.output:
            on, off = self.flag.split("/")
            parts.append(f"default {(on if self.default else off) if source == 'cli' else self.default}")
        if self.default is not None and self.type != "bool" and not self.output:
            items = self.default if isinstance(self.default, tuple) else (self.default,)
            parts.append("default " + ",".join(f"{x:g}" if isinstance(x, float) else str(x) for x in items))
        return "; ".join(p for p in parts if p)

    def range_text(self) -> str:
        return range_text(self.low, self.high, self.low_open, self.high_open)

    # ----------------------------------------------------------------------------------------------- values
    def check(self, value, source: str = "api"):
        """A Python (or TOML) value -> the value the lab function takes; InputError if it is not admissible."""
        where = spelled(self.name, source)
        if value is None:
            if self.default is None:
                return None
            raise InputError(f"{where} needs a value (default {self.default!r}); None is not one")
        t = self.type
        if t == "float":
            return self.number(value, where)
        if t == "int":
            return self.number(value, where, integer=True)
        if t == "bool":
            return flag(value, where)
        if t in ("str", "path"):
            if not isinstance(value, str) or not value.strip():
                raise InputError(f"{where} must be a {'file name' if t == 'path' else 'text'}, got {value!r}")
            if self.known is not None:
                # a name, or (per model) MODEL=NAME,MODEL=NAME: each name must be known, each model named once
                pairs = [x.split("=", 1) for x in value.split(",")] if "=" in value else [["", value]]
                for name in (p[-1].strip() for p in pairs):
                    if name not in self.known():
                        raise InputError(f"{where}: unknown {self.name} {name!r} (known: {', '.join(self.known())})")
                owners = [p[0].strip() for p in pairs if len(p) == 2]
                twice = sorted({m for m in owners if owners.count(m) > 1})
                if twice:
                    raise InputError(f"{where} {value!r} gives model {twice[0]} two {self.name}s: give it one")
            return value.strip()
        if t == "choice":
            if not isinstance(value, str) or value not in self.choices:
                raise InputError(f"{where} must be one of {', '.join(self.choices)}, got {value!r}")
            return value
        if t == "pair":
            items = _items(value, where, "two numbers A,R")
            if len(items) != 2:
                raise InputError(f"{where} takes two numbers A,R (axial, radial), got {value!r}")
            return tuple(self.number(x, where) for x in items)
        if t == "floats":
            items = _items(value, where, "numbers")
            if not items:
                raise InputError(f"{where} needs at least one number")
            return tuple(self.number(x, where) for x in items)
        if t == "models":
            items = [value] if isinstance(value, str) else value
            if not isinstance(items, (list, tuple)) or not all(isinstance(x, str) for x in items):
                raise InputError(f"{where} must be a model name or a list of names, got {value!r}")
            names = tuple(n.strip() for x in items for n in x.split(",") if n.strip())
            if not names:
                raise InputError(f"{where}: no model given")
            for n in names:
                if any(not part.strip() for part in n.split("+")):
                    raise InputError(f"{where} {n!r}: a model, then +EFFECT terms (vw+igs); a '+' names no effect")
            return names
        if t == "effects":
            items = [value] if isinstance(value, str) else value
            if not isinstance(items, (list, tuple)) or not all(isinstance(x, str) for x in items):
                raise InputError(f"{where} must be auto, all, or a list of effect names, got {value!r}")
            names = tuple(n.strip() for x in items for n in x.split(",") if n.strip())
            if not names:
                raise InputError(f"{where} {value!r} names no effect: give auto (the scene's choice), all, or "
                                 "effect names")
            if "auto" in names and "all" in names:
                raise InputError(f"{where} {value!r}: auto (the scene's choice) and all (every effect) exclude each "
                                 "other: give one")
            return names
        if t == "params":
            return _params(value, where)
        if t == "table":
            if not isinstance(value, dict):
                raise InputError(f"{where} must be a table, got {value!r}")
            return value
        raise AssertionError(f"option {self.name}: unknown type {t!r}")

    def parse(self, text: str, source: str = "cli"):
        """Text as typed on the command line or in ``--grid`` -> the checked value."""
        where = spelled(self.name, source)
        if not isinstance(text, str):
            return self.check(text, source)
        s = text.strip()
        t = self.type
        if t == "float":
            return self.check(text_number(s, where), source)
        if t == "int":
            return self.check(text_number(s, where, integer=True), source)
        if t == "bool":
            low = s.lower()
            if low in ("true", "yes", "on", "1"):
                return True
            if low in ("false", "no", "off", "0"):
                return False
            raise InputError(f"{where} must be true or false, got {text!r}")
        if t in ("pair", "floats"):
            sep = "/" if "/" in s and "," not in s else ","
            return self.check(tuple(text_number(x, where) for x in s.split(sep) if x.strip()) if s else (), source)
        return self.check(s, source)

    def number(self, v, where: str, integer: bool = False):
        """A number inside this option's range (the one validator, :func:`gshlab.inputs.number`)."""
        return number(v, where, self.low, self.high, self.low_open, self.high_open, integer=integer, unit=self.unit)


def _items(value, where: str, what: str) -> list:
    if isinstance(value, (str, bytes, bytearray)):
        raise InputError(f"{where} takes {what}, not the text {value!r}")
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return [value]
    try:
        return list(value)
    except TypeError:
        raise InputError(f"{where} takes {what}, got {value!r}") from None


def _params(value, where: str) -> dict:
    """``{"hs": 1000}``, ``{"vw.hs": 1000}`` or ``{"vw": {"hs": 1000}}``: names and numbers only."""
    if not isinstance(value, dict):
        raise InputError(f"{where} must be a table of parameter values, got {value!r}")
    out: dict = {}
    for k, v in value.items():
        if not isinstance(k, str) or not k:
            raise InputError(f"{where}: parameter names must be text, got {k!r}")
        if isinstance(v, dict):
            out[k] = _params(v, f"{where}.{k}")
        else:
            out[k] = number(v, f"parameter {k}")
    return out


# ---------------------------------------------------------------------------------------------- lab tests
@dataclass(frozen=True)
class LabTest:
    """A lab test: its options, how it runs, and what it gives beside the main table.

    ``run(values) -> LabRun`` receives the checked values of every option (defaults filled in) and ``values["_given"]``,
    the names the user set. ``exclusive``: groups of options of which at most one may be given (``p0`` and
    ``sigma0`` both set the start). ``check(values)``: the rules that tie options together (raise InputError).
    ``tables``: further outputs as ``{output option: (metadata key, function(frame, run) -> DataFrame)}`` (cyclic:
    the per-cycle table, also in the metadata under ``cycles``); a table's ``attrs["left_out"]`` goes to the
    metadata as ``KEY_left_out``.
    ``headline(frame of one model) -> dict``: the numbers an engineer reads first (summary line, sweep summary).
    ``figure``: the name of the figure layout (:mod:`gshlab.plot`).
    """

    name: str
    summary: str
    options: tuple
    run: Callable
    exclusive: tuple = ()
    check: Callable | None = None
    tables: dict = field(default_factory=dict)
    headline: Callable | None = None
    figure: str = "axisym"
    doc: str = ""

    @functools.cached_property
    def inputs(self) -> tuple:
        return tuple(o for o in self.options if not o.output)

    @functools.cached_property
    def _known(self) -> dict:
        """The input options by name."""
        return {o.name: o for o in self.inputs}

    @functools.cached_property
    def _respelled(self) -> tuple:
        """The input options that have other spellings (aliases, the halves of a pair), in their order."""
        return tuple(o for o in self.inputs if o.aliases or o.parts)

    @property
    def outputs(self) -> tuple:
        return tuple(o for o in self.options if o.output)

    def option(self, name: str) -> Option:
        for o in self.options:
            if o.name == name:
                return o
        raise KeyError(name)

    def bind(self, given: dict, source: str = "api") -> dict:
        """Checked values of every input option (defaults for those not given) and ``_given``."""
        known = self._known
        given = self._canonical(given, source)
        unknown = [k for k in given if k not in known]
        if unknown:
            raise InputError(f"{self.name}: unknown option {spelled(unknown[0], source)} (known: "
                             f"{', '.join(spelled(k, source) for k in known)})")
        values = {}
        for name, opt in known.items():
            if name in given and given[name] is not None:
                v = given[name]
                values[name] = opt.parse(v, source) if source == "cli" else opt.check(v, source)
            else:
                values[name] = opt.default
        set_ = {k for k, v in given.items() if v is not None}
        for group in self.exclusive:
            both = [g for g in group if g in set_]
            if len(both) > 1:
                raise InputError(f"{' and '.join(spelled(g, source) for g in both)} both set the same thing: give "
                                 "one of them")
        values["_given"] = frozenset(set_)
        values["_source"] = source
        if self.check is not None:
            self.check(values)
        return values

    def _canonical(self, given: dict, source: str) -> dict:
        """Aliases and the halves of pairs -> the option's own name (both spellings at once is a conflict)."""
        out = {k: v for k, v in given.items() if v is not None}
        for o in self._respelled:
            for alias in o.aliases:
                if alias in out:
                    if o.name in out:
                        raise InputError(f"{spelled(alias, source)} and {spelled(o.name, source)} are the same "
                                         "option: give one")
                    out[o.name] = out.pop(alias)
            if o.parts and any(p in out for p in o.parts):
                a, r = o.parts
                if o.name in out:
                    raise InputError(f"{spelled(o.name, source)} and {spelled(a, source)}/{spelled(r, source)} set "
                                     "the same start: give one")
                if not (a in out and r in out):
                    raise InputError(f"{spelled(a, source)} and {spelled(r, source)} go together: give both (or "
                                     f"{spelled(o.name, source)} A,R)")
                halves = (out.pop(a), out.pop(r))
                out[o.name] = f"{halves[0]},{halves[1]}" if source == "cli" else halves
        return out

    def lab_run(self, given: dict, source: str = "api", command: str | None = None):
        """Check the options and run: the lab run object (``frame()``, ``metadata()``, ``results``)."""
        values = self.bind(given, source)
        return self.run(values, command or f"gshlab.{self.name}")

    def variant(self, name: str, summary: str, extra: tuple = (), **changes) -> "LabTest":
        """The same test under another name with more options (``compare triaxial``: a metrics table)."""
        return replace(self, name=name, summary=summary, options=self.options + tuple(extra), **changes)


def api_function(test: LabTest, name: str | None = None, doc: str = "") -> Callable:
    """The Python function of a lab test: keyword arguments as declared (``inspect.signature`` shows them, with their
    defaults), a docstring listing each with its unit and range; returns the table as a pandas DataFrame with the
    run metadata in ``df.attrs["gshlab"]`` (the same as ``--json``)."""
    import inspect

    def fn(**options):
        run = test.lab_run(options, "api", command=f"gshlab.{fn.__name__}")
        return api_frame(test, run)

    params = [inspect.Parameter(o.name, inspect.Parameter.KEYWORD_ONLY, default=o.default) for o in test.inputs]
    fn.__signature__ = inspect.Signature(params)
    fn.__name__ = fn.__qualname__ = name or test.name
    lines = [doc or test.summary, "", "Keyword arguments (units in brackets; None: see the text):"]
    lines += [f"    {o.name}: {o.help_text('api')}" for o in test.inputs]
    lines += ["", "Returns a pandas.DataFrame (the CSV columns); run metadata in df.attrs['gshlab']."]
    fn.__doc__ = "\n".join(lines)
    fn.__module__ = "gshlab"
    return fn


def api_frame(test: LabTest, run):
    """The table of a run with its metadata (and the test's further tables in the metadata)."""
    df, _, meta = run_outputs(test, run)
    df.attrs["gshlab"] = meta
    return df


def run_outputs(test: LabTest, run, light: bool = False) -> tuple:
    """(table, {output option: further table}, metadata) of a run: the metadata holds the further tables under their
    keys (with ``KEY_left_out`` where a table left values out) and ``units``, the unit of every column of every table
    (and of every metric of a comparison), as ``--json`` writes it. ``light``: the table as a
    :class:`gshlab.table.Table` where the test has no further tables (no pandas imported), else a DataFrame."""
    from .units import units_of

    df = run.table() if light and not test.tables else run.frame()
    meta = run.metadata()
    tables = {}
    for out_name, (key, make) in test.tables.items():
        table = tables[out_name] = make(df, run)
        meta[key] = table.to_dict(orient="records")
        if table.attrs.get("left_out"):
            meta[f"{key}_left_out"] = table.attrs["left_out"]
    meta["units"] = units_of(df.columns, *(t.columns for t in tables.values()),
                             *(t["metric"] for t in tables.values() if "metric" in t))
    return df, tables, meta


# ---------------------------------------------------------------------------------------------- shared options
#: every lab option is bounded: no element test sensibly goes beyond these
STRESS_MAX = 1.0e5  # kPa (100 MPa: far beyond grain crushing)
#: strain rates the engine keeps rate independent (its admissible durations; see gshlab.engine.path)
STRAIN_RATE_RANGE = (1e-10, 1e2)  # 1/s
STRESS_RATE_RANGE = (1e-6, 1e6)  # kPa/s
MAX_POINTS = 100_000  # output points per segment
#: the most output rows of one command (all models; a sweep: all points), unless --max-rows says otherwise: some
#: 3 GB of memory at the ~600 bytes a row of a run takes (gshlab.tests_lab.common.row_bytes)
MAX_ROWS_DEFAULT = 5_000_000
#: the engine's own bounds (gshlab.engine.driver.MAX_STEPS_CAP, gshlab.engine.path.DURATION_RANGE; a test holds them
#: equal), repeated here so that the command line is checked without importing the engine
MAX_STEPS_CAP = 10_000_000
DURATION_RANGE = (1e-6, 1e12)  # s


def check_duration(amount: float, rate: float, rate_option: str, what: str, source: str) -> None:
    """A lab segment lasts amount/rate: refuse a rate that makes it shorter or longer than the engine runs (there
    the time scale, not the material, would decide the numbers), naming the rate option."""
    lo, hi = DURATION_RANGE
    duration = abs(amount) / rate
    if amount and not lo <= duration <= hi:
        raise InputError(f"{spelled(rate_option, source)} = {rate:g} makes {what} last {duration:.3g} s, outside the "
                         f"{lo:g} … {hi:g} s the engine integrates: choose a rate between {abs(amount) / hi:.3g} and "
                         f"{abs(amount) / lo:.3g}")


def _materials() -> tuple:
    from ..materials import MATERIALS

    return tuple(MATERIALS)


def _integrators() -> tuple:
    from ..engine.integrators import names

    return tuple(names())


MODEL = Option("model", "models", None, "model(s): gsh, vw, kolymbas (elastic, hypoelastic: references); "
               "repeat or comma-separate; MODEL+EFFECT names a variant (vw+igs)", metavar="NAME", sweep=False)
MATERIAL = Option("material", "str", None, "built-in parameter set (gshlab materials), or MODEL=NAME,... one per "
                  "model; default: the one that carries every model of the run", metavar="NAME", known=_materials)
PARAMS = Option("params", "params", None, "parameter overrides {name: value} or {model: {name: value}} "
                "(command line: --param KEY=VALUE, --params FILE.toml)", sweep=False)
IGS = Option("igs", "bool", False, "switch on intergranular strain (effect igs) for every model that has it (vw)",
             flag="--igs")
H0 = Option("h0", "float", None, "start intergranular strain along the axis, compression positive (models with "
            "intergranular strain)", unit="-", low=-1e-2, high=1e-2)
EFFECTS = Option("effects", "effects", ("auto",), "auto (the scene's choice), all, or a comma-separated list of "
                 "effect names (auto,NAME adds one)", metavar="auto|all|LIST")

P0 = Option("p0", "float", 100.0, "isotropic start: mean effective stress", unit="kPa", low=0.0, low_open=True,
            high=STRESS_MAX)
SIGMA0 = Option("sigma0", "pair", None, "axisymmetric start A,R: axial and radial effective stress, instead of "
                "p0 (also as --sig-a0 A --sig-r0 R)", unit="kPa", low=0.0, low_open=True, high=STRESS_MAX,
                metavar="A,R", parts=("sig_a0", "sig_r0"))
E0 = Option("e0", "float", None, "start void ratio (default: the material's)", unit="-", low=0.0, low_open=True,
            high=10.0)

TOL = Option("tol", "float", 1e-5, "target relative accuracy of the stress path", unit="-", low=1e-14, high=0.1)
INTEGRATOR = Option("integrator", "str", "auto", "integrator (gshlab integrators); auto: dopri5, and radau5 where "
                    "the path turns out stiff", metavar="NAME", known=_integrators)
MAX_STEPS = Option("max_steps", "int", 200_000, "steps allowed per segment before the run is declared failed",
                   low=1, high=MAX_STEPS_CAP)
POINTS = Option("points", "int", 100, "output points per segment", low=1, high=MAX_POINTS)
RATE = Option("rate", "float", 1e-5, "axial strain rate", unit="1/s", low=STRAIN_RATE_RANGE[0],
              high=STRAIN_RATE_RANGE[1])
STRESS_RATE = Option("stress_rate", "float", 0.1, "stress rate", unit="kPa/s", low=STRESS_RATE_RANGE[0],
                     high=STRESS_RATE_RANGE[1])

CSV = Option("csv", "path", None, "write the table here (- = stdout)", metavar="PATH", output=True)
PLOT = Option("plot", "path", None, "write the figure here (PNG; PDF or SVG by suffix)", metavar="PATH", output=True)
JSON = Option("json", "path", None, "write the run metadata here (- = stdout)", metavar="PATH", output=True)
VERBOSE = Option("verbose", "bool", False, "print cost and error estimate per model, and what a model variant "
                 "(vw+igs) would change", flag="--verbose", output=True)

MODEL_OPTIONS = (MODEL, MATERIAL, PARAMS, IGS, H0, EFFECTS)
START_OPTIONS = (P0, SIGMA0, E0)
MAX_SECONDS = Option("max_seconds", "float", None, "wall-time budget of the run, all its models (none by default): "
                     "past it the run stops (time_budget) and what it computed is saved as NAME.partial.* (exit 1)",
                     unit="s", low=0.0, low_open=True, high=1e9, sweep=False)
MAX_ROWS = Option("max_rows", "int", MAX_ROWS_DEFAULT, "the most output rows the command may make (every model; a sweep: "
                  "every point), estimated before it runs, with the memory they take: beyond it the command is "
                  "refused", low=1, high=10**10, sweep=False)
RUN_OPTIONS = (TOL, INTEGRATOR, MAX_STEPS, MAX_SECONDS, MAX_ROWS)
OUTPUT_OPTIONS = (CSV, PLOT, JSON, VERBOSE)
#: the start options that exclude each other
START_EXCLUSIVE = (("p0", "sigma0"),)


def with_default(option: Option, default, **changes) -> Option:
    """The shared option with this test's default (and other changes)."""
    return replace(option, default=default, **changes)
