"""``gshlab run FILE.toml``: any mixed stress/strain path from a declarative file (format: docs/paths.md).

The file's top-level keys are the options of this test (model, material, tol, integrator, igs, effects, params,
max_steps, max_seconds, max_rows, u_pore, name), checked by the same declarations as the command line and the Python keywords (strictly
typed: ``igs = "no"`` is an error, not true), plus the ``[start]`` table and the ``[[segment]]`` list. A segment may
follow a measured table (``table = "file.csv"``): one segment per row, its controls going ``to`` the row's values.
"""
from __future__ import annotations

from ..inputs import number
from . import tables
from .options import (
    E0,
    EFFECTS,
    H0,
    INTEGRATOR,
    MATERIAL,
    MAX_ROWS,
    MAX_SECONDS,
    MAX_STEPS,
    MODEL_OPTIONS,
    OUTPUT_OPTIONS,
    P0,
    STRESS_MAX,
    TOL,
    LabTest,
    Option,
    with_default,
)

#: the options a file may set (and the command line or keywords override)
FILE_OPTIONS = (
    with_default(MODEL_OPTIONS[0], ("vw",)), MATERIAL, *MODEL_OPTIONS[2:4], EFFECTS, TOL, INTEGRATOR, MAX_STEPS,
    MAX_SECONDS, MAX_ROWS,
    Option("u_pore", "bool", False, "add the excess pore pressure column u_pore (σ_r at the start − σ_r)"),
    Option("name", "str", None, "a name for the path (metadata)"),
)
SEGMENT_KEYS = {"name", "duration", "points", "stop", "spin", "steps"}
#: the keys of a segment that follows a measured table (its controls' values row by row)
TABLE_KEYS = {"table", "every", *tables.TABLE_KEYS}
START_KEYS = {"p0", "sig_a", "sig_r", "sig", "e0", "h0", "Tg0"}
#: repetitions and segments of one file: what a path may allocate
MAX_REPEAT = 100_000
MAX_SEGMENTS = 1_000_000
MAX_STOPS = 100
#: what a control may move ``by`` or ``to``: a strain less than 1 (100 %) in magnitude (the triaxial's axial strain
#: range), a stress within ±STRESS_MAX
STRAIN_MAX = 1.0
#: the largest spin rate of a run file's segment, each component (1/s; the engine's own bound is its rate range)
SPIN_MAX = 1e2


def _check_keys(d: dict, allowed: set, where: str, hint: str = "") -> None:
    unknown = set(d) - allowed
    if unknown:
        raise_input(f"{where}: unknown key {sorted(unknown)[0]!r} (known: {hint or ', '.join(sorted(allowed))})")


def raise_input(message: str):
    from ..errors import InputError

    raise InputError(message)


def _declared(option: Option, v, where: str):
    """A start value in the range the command line gives the same quantity (``sig_r = 0`` is outside (0, 1e5])."""
    return number(v, where, option.low, option.high, option.low_open, option.high_open, unit=option.unit)


def _check_control(c, where: str):
    """A control's ``by``/``to`` within what an element test can mean (a rate has the engine's own range)."""
    if c.mode in ("by", "to"):
        strain = c.name.startswith("eps")
        limit = STRAIN_MAX if strain else STRESS_MAX
        number(c.value, f"{where}: {c.name} = {{{c.mode} = …}}", -limit, limit, low_open=strain, high_open=strain,
               unit="" if strain else "kPa")
    return c


def _segments(d, where: str) -> list:
    """One ``[[segment]]`` table -> its segments (one, or one per row of a measured table)."""
    from ..engine.path import CONTROL_NAMES

    if not isinstance(d, dict):
        raise_input(f"{where}: expected a table")
    if "table" in d:
        return _table_segments(d, where)
    _check_keys(d, SEGMENT_KEYS | set(CONTROL_NAMES), where,
                f"controls: {', '.join(CONTROL_NAMES)}; also {', '.join(sorted(SEGMENT_KEYS))}; or a table")
    return [_segment(d, where)]


def _segment(d, where: str, targets=()):
    """A Segment from its table ``d``; ``targets``: further controls (the "to" values of a measured row)."""
    from ..engine.path import CONTROL_NAMES, Control, Segment

    controls = [_check_control(c, where) for c in
                [Control.parse(k, v) for k, v in d.items() if k in CONTROL_NAMES] + list(targets)]
    stops = d.get("stop", [])
    if isinstance(stops, str):
        stops = [stops]
    if not isinstance(stops, list) or not all(isinstance(x, str) for x in stops) or len(stops) > MAX_STOPS:
        raise_input(f"{where}: stop must be a condition (\"q >= 300\") or a list of at most {MAX_STOPS}")
    spin = d.get("spin", [0.0, 0.0, 0.0])
    if not (isinstance(spin, list) and len(spin) == 3):
        raise_input(f"{where}: spin must be three numbers [w23, w13, w12] (rates, 1/s)")
    spin = tuple(number(x, f"{where}: spin", -SPIN_MAX, SPIN_MAX) for x in spin)
    steps = d.get("steps")
    if steps is not None:
        steps = int(number(steps, f"{where}: steps", 1, MAX_STEPS.high, integer=True))
    duration = number(d.get("duration", 1.0), f"{where}: duration")
    points = int(number(d.get("points", 50), f"{where}: points", 1, 100_000, integer=True))
    name = d.get("name", where)
    if not isinstance(name, str):
        raise_input(f"{where}: name must be text")
    return Segment(controls, duration=duration, points=points, stops=stops, spin=spin, name=name, steps=steps)


def _table_segments(d: dict, where: str) -> list:
    """A segment that follows a measured table (MTest's evolutions, piecewise linear): the first row is where it
    starts; every later row (every N-th with ``every = N``, and the last) is the end of one segment whose tabulated
    controls go ``to`` that row's values, the other controls of the table as written (``sig_r = "hold"``). Its
    duration is the ``time`` column's increment, or ``duration`` (the whole table's; default 1 s per row interval)
    shared evenly."""
    import numpy as np

    from ..engine.path import CONTROL_NAMES, Control

    _check_keys(d, (SEGMENT_KEYS - {"stop"}) | TABLE_KEYS | set(CONTROL_NAMES), where,
                f"{', '.join(sorted(TABLE_KEYS))}; controls held over the whole table; also "
                f"{', '.join(sorted(SEGMENT_KEYS - {'stop'}))} (a table segment has no stop conditions)")
    if "columns" not in d:
        raise_input(f"{where}: a table segment needs columns = {{control = \"file column\", ...}}: the controls the "
                    "table prescribes (and time, if it has one)")
    names = tuple(CONTROL_NAMES) + ("time",)
    spec = tables.table_spec(d, names, where, file_key="table")
    data = tables.read_table(spec, names)
    tabulated = [c for c in data.columns if c != "time"]
    if not tabulated:
        raise_input(f"{where}: the table prescribes no control (columns maps only time)")
    fixed = [k for k in tabulated if k in d]
    if fixed:
        raise_input(f"{where}: {fixed[0]} is both in the table and a control of the segment: give it once")
    for k in (k for k in d if k in CONTROL_NAMES):
        if Control.parse(k, d[k]).mode in ("by", "to"):
            raise_input(f"{where}: {k} = {d[k]!r}: beside a table a control holds (\"hold\") or moves at a rate "
                        "({rate = X}); by and to would act on every row")
    every = int(number(d.get("every", 1), f"{where}: every", 1, MAX_SEGMENTS, integer=True))
    rows = list(range(every, len(data), every))
    if not rows or rows[-1] != len(data) - 1:
        rows.append(len(data) - 1)
    if len(rows) > MAX_SEGMENTS:
        raise_input(f"{where}: {len(rows)} rows exceed the cap of {MAX_SEGMENTS} segments in a path (every = N)")
    if "time" in data:
        if "duration" in d:
            raise_input(f"{where}: the table has a time column: leave out duration")
        t = data["time"].to_numpy(float)
        dt = np.diff(t[[0] + rows])
        if not np.all(dt > 0.0):
            k = int(np.argmax(~(dt > 0.0)))
            raise_input(f"{where}: time must increase from row to row (data row {rows[k] + 1} does not)")
    else:
        total = number(d.get("duration", float(len(data) - 1)), f"{where}: duration", 0.0)
        if not total > 0.0:
            raise_input(f"{where}: duration must be positive")
        dt = np.diff(np.array([0] + rows, float)) * total / (len(data) - 1)
    base = {k: v for k, v in d.items() if k not in TABLE_KEYS and k != "duration"}
    base.setdefault("points", 1)
    name = base.pop("name", where)
    if not isinstance(name, str):
        raise_input(f"{where}: name must be text")
    out = []
    for k, (row, step) in enumerate(zip(rows, dt)):
        targets = [Control(c, "to", float(data[c].iloc[row])) for c in tabulated]
        out.append(_segment(dict(base, duration=float(step), name=f"{name}, row {row + 1}"), where, targets))
    return out


def parse_path(segments, rows_check=None):
    """The ``[[segment]]`` list (with ``repeat`` blocks) -> a Path. ``rows_check(rows)``, if given, sees the output
    rows of the path as they grow, before a repeat block is expanded (it raises beyond a budget)."""
    from ..engine.path import Path, repeat

    if not isinstance(segments, list) or not segments:
        raise_input("the file needs at least one [[segment]]")
    out: list = []
    cycle = 0
    rows = 1
    check = rows_check or (lambda n: None)
    for i, d in enumerate(segments, 1):
        where = f"segment {i}"
        if isinstance(d, dict) and "repeat" in d:
            _check_keys(d, {"repeat", "block", "name"}, f"{where} (a repeat block)")
            block = d.get("block")
            if not isinstance(block, list) or not block:
                raise_input(f"{where}: repeat needs [[segment.block]] tables")
            times = int(number(d["repeat"], f"{where}: repeat", 1, MAX_REPEAT, integer=True))
            if len(out) + times * len(block) > MAX_SEGMENTS:
                raise_input(f"{where}: {times} repetitions of {len(block)} segments exceed the cap of "
                            f"{MAX_SEGMENTS} segments in a path")
            segs = [s for j, b in enumerate(block, 1) for s in _segments(b, f"{where}, block {j}")]
            if len(out) + times * len(segs) > MAX_SEGMENTS:
                raise_input(f"{where}: {times} repetitions of {len(segs)} segments exceed the cap of "
                            f"{MAX_SEGMENTS} segments in a path")
            rows += times * sum(sg.points for sg in segs)
            check(rows)
            out.extend(repeat(segs, times, first_cycle=cycle + 1))
            cycle += times
        else:
            segs = _segments(d, where)
            rows += sum(sg.points for sg in segs)
            check(rows)
            out.extend(segs)
        if len(out) > MAX_SEGMENTS:
            raise_input(f"{where}: the path has more than {MAX_SEGMENTS} segments")
    return Path(out)


def parse_start(d, model, material):
    """The ``[start]`` table -> a Start for ``model`` (``h0``/``Tg0`` go to the models whose state has them)."""
    import numpy as np

    from ..engine.path import Start
    from .common import DEFAULT_P0, default_e0

    if not isinstance(d, dict):
        raise_input("[start] must be a table")
    _check_keys(d, START_KEYS, "[start]")

    def stress(key):
        return _declared(P0, d[key], f"start.{key}")

    e0 = default_e0(model.label, material) if "e0" not in d else _declared(E0, d["e0"], "start.e0")
    opts = {}
    if "h0" in d and "igs" in model.effect_names():
        h0 = d["h0"]
        opts["h0"] = np.array([_declared(H0, x, "start.h0") for x in h0]) if isinstance(h0, list) else \
            np.array([_declared(H0, h0, "start.h0"), 0.0, 0.0, 0.0, 0.0, 0.0])
    if "Tg0" in d and "tg_dynamic" in model.effect_names():
        opts["Tg0"] = number(d["Tg0"], "start.Tg0", 0.0, 1e6)
    if "sig" in d:
        s = d["sig"]
        if not (isinstance(s, list) and len(s) == 6):
            raise_input("start.sig must be six numbers [s11, s22, s33, s23, s13, s12] in kPa")
        s = np.array([number(x, "start.sig", -STRESS_MAX, STRESS_MAX) for x in s])
        r2 = np.sqrt(2.0)
        return Start(np.array([s[0], s[1], s[2], r2 * s[3], r2 * s[4], r2 * s[5]]), e0, opts)
    if "sig_a" in d or "sig_r" in d:
        if not ("sig_a" in d and "sig_r" in d):
            raise_input("start needs both sig_a and sig_r")
        return Start.axisymmetric(stress("sig_a"), stress("sig_r"), e0, **opts)
    return Start.isotropic(stress("p0") if "p0" in d else DEFAULT_P0, e0, **opts)


def check_start_options(d, specs) -> None:
    """h0 and Tg0 in [start] must belong to some model of the run."""
    if not isinstance(d, dict):
        return
    if "h0" in d and not any(s.has_effect("igs") for s in specs):
        raise_input("start.h0 is the start intergranular strain: none of the models has one")
    if "Tg0" in d and not any(s.has_effect("tg_dynamic") for s in specs):
        raise_input("start.Tg0 is the start granular temperature: none of the models has one")


def _run(values: dict, command: str):
    from .common import model_specs, pore_pressure, refuse_rows, row_bytes, run_lab

    doc = values["document"]
    specs = model_specs(values["model"], values["igs"])
    per_row = sum(row_bytes(sum(v.size for v in s.cls.internal)) for s in specs)
    path = parse_path(doc.get("segment"), lambda rows: refuse_rows(rows * len(specs), rows * per_row, values))
    start_doc = doc.get("start", {})
    check_start_options(start_doc, specs)
    scene = "run" if any(any(sg.spin) for sg in path.segments) else "run-coaxial"
    return run_lab(values, lambda m: path, command=command, scene=scene,
                   start_for=lambda m, material: parse_start(start_doc, m, material),
                   extra=pore_pressure if values["u_pore"] else None)


def file_values(doc: dict, overrides: dict, source: str) -> dict:
    """The options of a run file: the file's keys (checked as TOML values), then the overrides (command line or
    keywords) on top; ``document`` carries the file for the path and the start."""
    if not isinstance(doc, dict):
        raise_input("a run file must be a TOML table (or a dict from Python)")
    _check_keys(doc, {o.name for o in FILE_OPTIONS} | {"start", "segment"}, "the file",
                ", ".join([o.name for o in FILE_OPTIONS] + ["start", "segment"]))
    given = {o.name: o.check(doc[o.name], "toml") for o in FILE_OPTIONS if doc.get(o.name) is not None}
    for k, v in overrides.items():
        if v is not None:
            given[k] = v
    return given


RUN = LabTest("run", "Run any mixed stress/strain path from a TOML file (format: docs/paths.md).",
              (*FILE_OPTIONS, Option("document", "table", None, "the parsed run file", sweep=False),
               *OUTPUT_OPTIONS), _run, figure="axisym")


def read_toml(path: str, what: str = "TOML file") -> dict:
    """A TOML file -> dict; every way to fail is bad input (a FIFO or a device is refused unread, and so is a file
    beyond :data:`gshlab.inputs.MAX_TOML_BYTES`)."""
    import tomllib

    from .. import inputs

    if not isinstance(path, str):
        raise_input(f"a run file is a file name or a dict, got {path!r}")
    data = inputs.read_input(path, what, inputs.MAX_TOML_BYTES)
    try:
        return tomllib.loads(data.decode("utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise_input(f"malformed TOML in {path}: {e}")
    except UnicodeDecodeError:
        raise_input(f"{path} is not a text (UTF-8) TOML file")
    except RecursionError:
        raise_input(f"{path} is nested too deeply to be a run file")


def read_run_file(path: str) -> dict:
    """A run file -> its dict, with the measured tables of its segments found relative to the file's folder."""
    import os

    doc = read_toml(path, "run file")
    folder = os.path.dirname(os.path.abspath(path))

    def resolve(seg):
        if isinstance(seg, dict):
            table = seg.get("table")
            if isinstance(table, str) and table.strip() and not os.path.isabs(table.strip()):
                seg["table"] = os.path.join(folder, table.strip())
            for b in seg.get("block", []) if isinstance(seg.get("block"), list) else []:
                resolve(b)

    if isinstance(doc.get("segment"), list):
        for seg in doc["segment"]:
            resolve(seg)
    return doc


def run_file(doc: dict, source: str = "api", command: str = "gshlab.run", **overrides):
    """The lab run of a path file (a parsed TOML dict) with keyword overrides (model, material, tol, ...)."""
    given = file_values(doc, overrides, source)
    given["document"] = doc
    return RUN.lab_run(given, source, command)
