"""``gshlab report``: the standard GSH-vs-hypoplasticity campaign on one material, written as one page.

A report runs a fixed campaign — the materials and their parameter sets, drained triaxial compression at several
p0 and densities, stress–dilatancy and the critical state, undrained paths, the oedometer, small-strain cycles,
direct simple shear, the limit surfaces, a one-at-a-time sensitivity, the audit and the cost — and writes into one
folder

* ``index.html``: one self-contained page (the figures embedded as data URIs; no network needed to view it);
* every figure as a PNG with the CSV of its data beside it, and the tables and metadata each command writes;
* ``report.json``: every number the page quotes (value, unit, and the command and metric it comes from), the
  commands, the tables — the page is rendered from this file alone (:func:`render_html`);
* ``commands.txt``: the commands, one a line.

Each figure is one ``gshlab`` command, run here in this process through the lab test's own function (or
``gshlab.sweep`` with ``--jobs 1``) with exactly the options the command line shows, so the files beside it are
what that command writes when run in the report's folder. Figures that gather many runs (φ_peak against p0 and
e0, stress–dilatancy, e–ln p, G/G0 curves, the tornado) are drawn by the report from the tables of the sweep
commands named under them. The numbers are read off the runs with :mod:`gshlab.tests_lab.metrics` (never
recomputed here), so a rerun gives the same numbers; only the cost section differs between runs.

The folder is written as a whole: into a temporary sibling, then renamed into place (an existing report there is
replaced, any other existing content refused); a run that fails leaves ``DIR.partial`` and DIR untouched.
"""
from __future__ import annotations

import base64
import html
import json
import math
import os
import re
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from ..errors import InputError

DEFAULT_MODELS = ("gsh", "vw+igs", "kolymbas")
MARKER = "gshlab report"  # report.json's "kind": what makes a folder one the next report may replace


# ---------------------------------------------------------------------------------------------- the campaign
@dataclass(frozen=True)
class Campaign:
    """What the report runs (``--quick``: the reduced campaign for CI)."""

    name: str
    p0s: tuple  # kPa: drained and undrained triaxial sweeps
    densities: tuple  # void-ratio offsets from the material's e0 (dense < 0)
    points: int  # output rows of the swept triaxial tests
    sigma_max: float  # oedometer, kPa
    amplitudes: tuple  # γ amplitudes of the strain-controlled DSS cycles
    small_cycles: int
    pore_cycles: int  # undrained cyclic triaxial at ε_a amplitude 1e-4
    csr: tuple
    liquefaction_cycles: int
    sensitivity_csr: float
    yield_p: tuple  # kPa
    compare_points: int = 150  # output rows of the single comparisons
    overview: bool = True  # the sweeps' own overview figures
    step: float = 0.2  # one-at-a-time: relative change of each parameter


FULL = Campaign("full", (50.0, 100.0, 200.0, 400.0), (-0.1, 0.0, 0.1), 100, 4000.0,
                (1e-6, 3e-6, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 3e-3), 3, 20, (0.05, 0.06, 0.08, 0.1, 0.12, 0.15, 0.2), 30,
                0.12, (50.0, 100.0, 200.0, 400.0))
QUICK = Campaign("quick", (100.0, 200.0), (-0.1, 0.1), 40, 1000.0, (1e-5, 1e-4, 1e-3), 2, 5, (0.1, 0.2), 5,
                 0.2, (100.0, 400.0), compare_points=60, overview=False)
DENSITY_NAMES = {-0.1: "dense", 0.0: "medium", 0.1: "loose"}
#: the transport coefficients of GSH and the main parameters of vw varied one at a time (PHYSICS §G, §H2)
SENSITIVITY = {"gsh": ("alpha", "lam", "lam1", "c"), "vw": ("phi_c", "hs", "n", "alpha", "beta")}
#: parameters whose base value may be 0: varied by this much upwards instead of ±step where it is 0
ABSOLUTE_STEP = {("gsh", "alpha"): 0.2}
#: the factor from a metric's unit to the page's (strains in %, stiffnesses in MPa)
SHOWN = {"eps_v_end": 100.0, "E50": 1e-3}
SENSITIVITY_METRICS = (("phi_peak_deg", "φ_peak", "°"), ("E50", "E50", "MPa"), ("eps_v_end", "ε_v at the end", "%"),
                       ("K0_end_of_loading", "K0", "-"), ("N_liq", "cycles to liquefaction", "-"))


class ReportError(RuntimeError):
    """A number the page would quote is not finite, or a section cannot be built: the report is not written."""


# ---------------------------------------------------------------------------------------------- formatting
def _text(v) -> str:
    """A value as the command line takes it back exactly (floats by their shortest round-trip repr)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        r = repr(v)
        return r[:-2] if r.endswith(".0") else r
    return str(v)


SUPERSCRIPTS = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def fmt(v: float, spec: str = ".3g") -> str:
    """A finite number as the page shows it (never nan or inf: ReportError)."""
    v = float(v)
    if not math.isfinite(v):
        raise ReportError(f"a number of the page is not finite ({v!r})")
    out = format(v, spec)
    if "e" in out:  # 7e+05 -> 7·10⁵ on the page
        mant, exp = out.split("e")
        out = f"{mant}·10" + str(int(exp)).translate(SUPERSCRIPTS)
    return "0" if out in ("-0", "-0.0") else out


def command_words(test, given: dict) -> list[str]:
    """The command-line words of the options ``given`` (Python values, as ``test.lab_run`` takes them), spelled as
    ``gshlab TEST --help`` lists them and in its order."""
    words: list[str] = []
    for o in test.inputs:
        if o.name not in given or given[o.name] is None:
            continue
        v = given[o.name]
        if o.type == "bool":
            on, _, off = (o.flag or o.cli).partition("/")
            if not v and not off:
                continue  # an on-switch left off is its default
            words.append(on if v else off)
        elif o.type == "models":
            words += ["--model", ",".join([v] if isinstance(v, str) else v)]
        elif o.type == "params":
            for k, x in v.items():
                words += ["--param", f"{k}={_text(float(x))}"]
        elif o.type in ("pair", "floats", "effects"):
            items = [v] if isinstance(v, (str, int, float)) else list(v)
            words += [o.cli, ",".join(_text(x) for x in items)]
        else:
            words += [o.cli, _text(v)]
    return words


def _shell(words: list[str]) -> str:
    import shlex

    return " ".join(shlex.quote(w) if w != ">" and re.search(r"[^\w@%+=:,./-]", w) else w for w in words)


# ---------------------------------------------------------------------------------------------- the builder
@dataclass
class Step:
    """One gshlab command of the report: what it ran and what it wrote."""

    words: list  # the command line after "gshlab"
    files: dict  # option -> file name written beside the page
    seconds: float = 0.0
    meta: dict = field(default_factory=dict)
    kind: str = ""  # lab, compare, sweep, materials
    test: str = ""
    given: dict = field(default_factory=dict)  # the options as the lab function took them
    grid: dict = field(default_factory=dict)

    @property
    def text(self) -> str:
        return "gshlab " + _shell(self.words)


class Report:
    """The campaign's builder: runs the commands, records every number the page quotes (:meth:`num`), the figures
    and tables of each section, and the cost."""

    def __init__(self, folder: Path, models: tuple, material: str | None, campaign: Campaign):
        self.dir = folder
        self.models = tuple(models)
        self.material = material
        self.campaign = campaign
        self.materials, self.start_material = resolve(models, material)
        self.numbers: dict = {}
        self.sections: list = []
        self.steps: list[Step] = []
        self.audit_rows: list = []
        self.names: set = set()
        self._section = None

    # -------------------------------------------------------------------------------------- numbers
    def num(self, key: str, value, unit: str = "", spec: str = ".3g", **source) -> str:
        """Record a number the page quotes (``source``: where it comes from — command, metric, model, ...) and
        return its text with the unit."""
        text = fmt(value, spec)
        if key in self.numbers and self.numbers[key]["text"] != text:
            raise ReportError(f"number {key} recorded twice with different values")
        self.numbers[key] = {"value": float(value), "text": text, "unit": unit, **source}
        return text + ("" if unit in ("", "-") else ("" if unit == "°" else " ") + unit)

    # -------------------------------------------------------------------------------------- sections
    def section(self, key: str, title: str):
        self._section = {"id": key, "title": title, "items": []}
        self.sections.append(self._section)
        return self._section

    def item(self, kind: str, **fields) -> None:
        """An item of this section: ``text``, ``table``, ``figure``, ``sources`` or ``list`` (render_html)."""
        self._section["items"].append({"kind": kind, **fields})

    def text(self, *paragraphs: str) -> None:
        for p in paragraphs:
            self.item("text", text=p)

    def table(self, key: str, title: str, columns: list, rows: list, provenance: str, note: str = "") -> None:
        """``columns``: (heading, unit) or (heading, unit, "quote") for a column of text quoted from gshlab's own
        outputs (a parameter's meaning, a source, a note of a run); ``rows``: lists of cell texts (numbers made with
        :meth:`num`); ``note``: quoted text below the table."""
        for r in rows:
            if len(r) != len(columns):
                raise ReportError(f"table {key}: a row of {len(r)} cells under {len(columns)} columns")
        self.item("table", id=key, title=title, columns=[{"name": c[0], "unit": c[1], "quote": len(c) > 2}
                                                        for c in columns], rows=rows, provenance=provenance, note=note)

    def figure(self, stem: str, caption: str, commands: list, fig=None, data=None, drawn_by: str = "") -> None:
        """A figure of this section: ``stem``.png (saved here from ``fig``, or written by its command), the CSV of
        its data (``data``, or the command's table), the commands that make it (``drawn_by``: what the report drew
        from their tables, when the figure is not a command's own)."""
        from ..io import write_csv
        from ..plot import save

        if fig is not None:
            save(fig, self.dir / f"{stem}.png")
        if data is not None:
            write_csv(data, self.dir / f"{stem}.csv")
        if not (self.dir / f"{stem}.png").exists():
            raise ReportError(f"figure {stem}.png was not written")
        self.item("figure", file=f"{stem}.png", csv=f"{stem}.csv", caption=caption,
                  commands=[s.text for s in commands], drawn_by=drawn_by)

    # -------------------------------------------------------------------------------------- commands
    def _stem(self, stem: str) -> str:
        if stem in self.names:
            raise ReportError(f"two outputs named {stem}")
        self.names.add(stem)
        return stem

    def lab(self, name: str, given: dict, stem: str, compare: bool = False, figure: bool = True):
        """``gshlab [compare] NAME`` with the options ``given``: run it as that command does, write its table,
        metadata, further tables and figure under ``stem``; returns (frame, tables, metadata, run)."""
        from ..io import write_csv, write_json
        from ..plot import save
        from ..tests_lab.catalog import COMPARE, TESTS
        from ..tests_lab.options import run_outputs
        from .figures import lab_figure

        stem = self._stem(stem)
        test = COMPARE[name] if compare else TESTS[name]
        # the figure and its table beside the page, the rest of what the command writes in runs/
        files = {"csv": f"{stem}.csv" if figure else f"runs/{stem}.csv", "json": f"runs/{stem}.json"}
        outputs = {o.name for o in test.outputs}
        for out_name in test.tables:
            if out_name in outputs:  # a table with an output option of its own (others go to the metadata only)
                files[out_name] = f"runs/{stem}_{out_name}.csv"
        if figure:
            files["plot"] = f"{stem}.png"
        words = (["compare"] if compare else []) + [name] + command_words(test, given)
        for opt, f in files.items():
            words += [f"--{opt}", f]
        step = Step(words, files, kind="compare" if compare else "lab", test=name, given=dict(given))
        t0 = time.perf_counter()
        run = test.lab_run(dict(given), "api", command=step.text)
        df, tables, meta = run_outputs(test, run)
        if run.failed:
            raise ReportError(f"{step.text} failed numerically: {run.stopped}")
        write_csv(df, self.dir / files["csv"])
        for out_name, table in tables.items():
            if out_name in files:
                write_csv(table, self.dir / files[out_name])
        write_json(meta, self.dir / files["json"])
        if figure and len(df):
            save(lab_figure(test, run, df, tables, {}), self.dir / files["plot"])
        step.seconds = time.perf_counter() - t0
        step.meta = meta
        self.steps.append(step)
        self._audit(step, meta)
        return df, tables, meta, run, step

    def sweep(self, name: str, given: dict, grid: dict, stem: str, figure: bool = True, table: bool = False,
              audit: bool = True):
        """``gshlab sweep NAME --grid ... --jobs 1`` (in this process): long table, summary, errors, metadata (and
        the per-cycle table), and its overview figure; returns (SweepResult, step)."""
        from ..io import write_json
        from ..plot import save
        from ..tests_lab.catalog import TESTS
        from .figures import sweep_figure
        from .output import write_table
        from .sweep import run_sweep

        stem = self._stem(stem)
        test = TESTS[name]
        words = ["sweep", name] + command_words(test, given)
        for key, values in grid.items():
            words += ["--grid", f"{key.replace('_', '-')}={','.join(_text(v) for v in values)}"]
        words += ["--jobs", "1", "-q"] + ([] if audit else ["--no-audit"])
        files = {"csv": f"{stem}.csv" if figure else f"runs/{stem}.csv", "summary": f"runs/{stem}_summary.csv",
                 "json": f"runs/{stem}.json"}
        if table:
            files["table"] = f"runs/{stem}_cycles.csv"
        if figure:
            files["plot"] = f"{stem}.png"
        for opt, f in files.items():
            words += [f"--{opt}", f]
        step = Step(words, files, kind="sweep", test=name, given=dict(given),
                    grid={k: list(v) for k, v in grid.items()})
        t0 = time.perf_counter()
        res = run_sweep(name, dict(given), [(k, tuple(v)) for k, v in grid.items()], (), None, 0, jobs=1,
                        progress=False, command=step.text, audit=audit, source="api")
        st = res.metadata["status"]
        if st["ok"] + st["limit"] == 0:  # as the command: exit 1 when no point produced a result
            raise ReportError(f"{step.text}: no point produced a result ({st['failed']} failed, {st['error']} could "
                              f"not run): {res.errors.head(3).to_string()}")
        for _, e in res.errors.iterrows():  # the others are shown as they are, and listed with the warnings
            self.audit_rows.append({"command": step.text, "model": e["model"], "point": int(e["point"]),
                                    "effect": "", "estimate": None,
                                    "warning": f"point {int(e['point'])} ({e['model']}) {e['status']}: {e['message']}"})
        write_table(res.frame, self.dir / files["csv"])
        write_table(res.errors, self.dir / (files["csv"][:-4] + ".errors.csv"))  # as the command names it
        write_table(res.summary, self.dir / files["summary"])
        if table and res.cycles is not None:
            write_table(res.cycles, self.dir / files["table"])
        write_json(res.metadata, self.dir / files["json"])
        if figure:
            save(sweep_figure(name, res.frame, res.summary, res.axes, res.metadata), self.dir / files["plot"])
        step.seconds = time.perf_counter() - t0
        step.meta = res.metadata
        self.steps.append(step)
        warned = res.summary["warnings"].fillna("") if "warnings" in res.summary else []
        for (_, row), w in zip(res.summary.iterrows(), warned):
            if w:
                self.audit_rows.append({"command": step.text, "model": row["model"], "point": int(row["point"]),
                                        "effect": "", "estimate": None, "warning": w})
        return res, step

    def _audit(self, step: Step, meta: dict) -> None:
        for run in meta.get("runs", []):
            for effect, v in (run.get("dropped") or {}).items():
                self.audit_rows.append({"command": step.text, "model": run["model"], "point": None,
                                        "effect": effect, "estimate": float(v), "warning": ""})
        for w in meta.get("warnings", []):
            self.audit_rows.append({"command": step.text, "model": w.split(":", 1)[0], "point": None, "effect": "",
                                    "estimate": None, "warning": w})

    # -------------------------------------------------------------------------------------- helpers
    def given(self, **options) -> dict:
        """The options every command shares (models, material) and these."""
        out = {"model": ",".join(self.models)}
        if self.material:
            out["material"] = self.material
        out.update({k: v for k, v in options.items() if v is not None})
        return out

    def only(self, model: str, **options) -> dict:
        """The options of a command that runs one model of the report (its material)."""
        out = {"model": model, "material": self.materials[model]}
        out.update(options)
        return out


def resolve(models, material: str | None) -> tuple[dict, str]:
    """The material of each model of the report and of its start (InputError: a bad name or combination)."""
    from ..materials import MATERIALS
    from ..tests_lab.common import material_params, model_specs, resolve_materials

    if material is not None:
        for name in (x.split("=", 1)[-1].strip() for x in material.split(",")):
            if name not in MATERIALS:
                raise InputError(f"--material: unknown material {name!r} (known: {', '.join(MATERIALS)})")
    specs = model_specs(list(models))
    materials, start = resolve_materials(specs, material)
    for spec in specs:  # every model's material carries it
        material_params(spec.name, materials[spec.label])
    return materials, start


# ---------------------------------------------------------------------------------------------- small helpers
def _metric(table, name: str, model: str):
    """A model's value of one metric in a comparison table (None: the model has no value; the table says why)."""
    row = table[(table["metric"] == name) & (table["model"] == model)]
    return float(row["value"].iloc[0]) if len(row) else None


def _missing(table, name: str, model: str) -> str:
    return table.attrs.get("left_out", {}).get(model, {}).get(name, "not defined for this run")


def _stops(meta: dict) -> dict:
    """model -> the named limit where its run stopped, from a run's metadata."""
    s = meta.get("stopped")
    if not s:
        return {}
    return {x["model"]: x["reason"] for x in [s, *s.get("others", [])]}


def _vw_model(rep: Report):
    """A vw model of the report's material (for e_c(p), e_d(p), e_i(p)), or None."""
    from ..tests_lab.common import build_model

    for m in rep.models:
        if m.split("+")[0] == "vw":
            return build_model("vw", rep.materials[m]), m
    return None, None


def _style(model: str, k: int = 0) -> dict:
    from ..plot import _style as style

    return style(model, k)


def _density(rep: Report, offset: float) -> float:
    """The void ratio of a density of the campaign: the start material's e0 plus ``offset``, kept inside its
    void-ratio range over the campaign's pressures (a margin of 0.02)."""
    from ..materials import get_material
    from ..tests_lab.common import default_e0

    e0 = default_e0(rep.models[0], rep.start_material)
    e = round(e0 + offset, 4)
    voids = get_material(rep.start_material).void_ratio_range
    if voids is not None:
        lo = float(voids.at(min(rep.campaign.p0s))[0]) + 0.02
        hi = float(voids.at(max(rep.campaign.p0s))[1]) - 0.02
        e = min(max(e, round(lo, 3)), round(hi, 3))
    return e


# ---------------------------------------------------------------------------------------------- 1 materials
def materials_section(rep: Report) -> None:
    from ..materials_view import materials_table

    rep.section("materials", "1. Materials and parameter sets (provenance)")
    names = list(dict.fromkeys(rep.materials.values()))
    rows, sources = [], []
    repro = None
    for name in names:
        t0 = time.perf_counter()
        data = json.loads(materials_table(name, None, as_json=True))[0]
        step = Step(["materials", name, "--json", ">", f"runs/materials_{name}.json"],
                    {"stdout": f"runs/materials_{name}.json"}, kind="materials", test=name)
        (rep.dir / "runs" / f"materials_{name}.json").write_text(json.dumps(data, indent=2) + "\n")
        step.seconds = time.perf_counter() - t0
        rep.steps.append(step)
        for model, block in data["models"].items():
            used = [m for m, mat in rep.materials.items() if mat == name and
                    (m.split("+")[0] == model or (model == "igs" and "+igs" in m))]
            if not used:
                continue
            short = _first_clause(block["source"])
            sources.append((f"{name} / {model}", block["source"]))
            for k, p in block["params"].items():
                rows.append([name, model, k, rep.num(f"materials.{name}.{model}.{k}", p["value"], "", ".6g",
                                                     command=step.text, parameter=k),
                             "" if p["unit"] in ("", "-") else p["unit"], p["description"], p["provenance"] or short])
        if "reproduction" in data:
            repro = (name, data["reproduction"], step)
    rep.text("Every parameter the campaign runs with, with its unit and its source as `gshlab materials NAME` lists "
             "it; the full source texts follow the table. The models run here: " + ", ".join(
                 f"{m} on {mat}" for m, mat in rep.materials.items()) + ".")
    rep.table("parameters", "Parameter sets", [("material", ""), ("model", ""), ("parameter", ""), ("value", ""),
                                                ("unit", ""), ("meaning", "", "quote"), ("source", "", "quote")], rows,
              "gshlab materials NAME --json (values as stored; units as each model declares them)")
    rep.item("sources", sources=[{"name": n, "text": t} for n, t in sources])
    if repro is not None:
        name, table, step = repro
        head = [("set", ""), ("material", ""), ("G0", "MPa"), ("E_v", "MPa"), ("K0", "-"), ("φ_peak", "°"),
                ("φ_end", "°"), ("ε_a at the end", "%"), ("ε_v at the end", "%"), ("e at 1 MPa", "-")]
        body = []
        for r in table["rows"]:
            key = f"reproduction.{name}.{r['set']}"

            def cell(col, scale=1.0, spec=".4g", unit=""):
                v = r.get(col)
                return "–" if v is None else rep.num(f"{key}.{col}", scale * v, unit, spec, command=step.text,
                                                      metric=col, scale=scale)
            end = cell("eps_a_end", 100.0, ".3g")
            if r.get("stopped"):
                end += f" (stopped: {r['stopped']})"
            body.append([r["set"], r.get("material") or "", cell("G0_MPa"), cell("E_v_MPa"), cell("K0", spec=".3f"),
                         cell("phi_peak_deg", spec=".1f"), cell("phi_end_deg", spec=".1f"), end,
                         cell("eps_v_end", 100.0, "+.2f"), cell("e_1MPa", spec=".3f")])
        fam = next((b for n, b in sources if n.endswith("/ gsh")), "")
        fam = fam.split(". ", 1)[0].rstrip(".")
        rep.text(f"Which GSH family runs: «{fam}». What the sand's GSH sets reproduce next to vw at the same e0 "
                 "(computed by `gshlab materials` on the spot; the notes under the table say how):")
        rep.table("reproduction", f"What the GSH sets of {name} reproduce", head, body,
                  f"{step.text}: its 'reproduction' block", table["note"])


def _first_clause(text: str) -> str:
    cut = re.search(r"(?<=[a-z\)])\. |: ", text)
    return text[:cut.start() + (1 if text[cut.start()] == "." else 0)] if cut else text


# ---------------------------------------------------------------------------------------------- 2, 3 drained
def drained_section(rep: Report) -> None:
    c = rep.campaign
    rep.section("drained", "2. Drained triaxial compression: pressure and density")
    df, tables, meta, run, step = rep.lab("triaxial", rep.given(points=c.compare_points), "triaxial", compare=True)
    m = tables["metrics"]
    st = meta["runs"][0]["start"]
    e0 = rep.num("drained.e0", st["e0"], "", ".4g", command=step.text)
    p0 = rep.num("drained.p0", st["p0"], "kPa", ".4g", command=step.text)
    rep.figure("triaxial", f"Drained triaxial compression from p0 = {p0}, e0 = {e0} to ε_a = "
               f"{rep.num('drained.axial_strain', 100 * meta['options']['axial_strain'], '%', '.3g')}; below, "
               "the comparison table of `--metrics`. " + _stop_text(rep, "drained", meta, df, "eps_a", "ε_a", 100, "%"),
               [step])
    _metrics_table(rep, "drained.metrics", "Drained triaxial compression: the comparison metrics", m, step)

    dens = [_density(rep, d) for d in c.densities]
    res, sstep = rep.sweep("triaxial", rep.given(points=c.points), {"p0": list(c.p0s), "e0": dens}, "triaxial_sweep",
                           figure=c.overview)
    if c.overview:
        rep.figure("triaxial_sweep", "Every point of the sweep: q–ε_a of every model at every p0 and e0 (the sweep's "
                   "own overview; ✕ where a run stopped at a named limit).", [sstep])
    fig, data = _scaling_figure(rep, res, dens)
    rep.figure("pressure_scaling", "The pressure scaling of each theory: q/p0 and ε_v against ε_a, one column per "
               "model, colour = p0, line style = density (✕ where a run stopped at a named limit).", [sstep], fig,
               data, drawn_by="drawn by the report from the sweep's table")
    fig, data, rows = _phi_figure(rep, res, dens, sstep)
    from ..tests_lab.catalog import TESTS

    end = rep.num("drained.sweep.axial_strain", 100 * TESTS["triaxial"].option("axial_strain").default, "%", "g",
                  command=sstep.text)
    rep.figure("phi_peak", "φ_peak against p0 (left, one line per model and density) and against e0 (middle, one "
               "line per model and p0); right: ε_v at the end. Open markers: the run stopped at a named limit before "
               f"ε_a = {end} (its φ_peak is the largest before the stop).", [sstep], fig, data,
               drawn_by="drawn by the report from the sweep's summary")
    rep.table("phi_peak", "φ_peak and ε_v at the end of drained triaxial compression", [
        ("model", ""), ("p0", "kPa"), ("e0", "-"), ("φ_peak", "°"), ("ε_a at the peak", "%"), ("ε_v at the end", "%"),
        ("E50", "MPa"), ("ends", "")], rows, f"{sstep.text} (its summary; metrics as gshlab.tests_lab.metrics "
                                             "defines them)")

    # 3: stress–dilatancy and the critical state
    rep.section("dilatancy", "3. Stress–dilatancy and the critical state")
    fig, data = _dilatancy_figure(rep, res, dens)
    rep.figure("dilatancy", "Stress–dilatancy: d = −dε_v/dε_q against η = q/p along every drained path (one panel "
               "per model, colour = p0, line style = density; d between neighbouring output rows). Rowe-type "
               "behaviour has d rising with η and d = 0 at the critical stress ratio.", [sstep], fig, data,
               drawn_by="drawn by the report from the sweep's table")
    fig, data, rows, vwnote = _critical_figure(rep, res, dens, sstep)
    rep.figure("critical_state", "The critical state: the end states of every drained path in e–ln p (filled: the "
               f"run reached ε_a = {end}, open: it stopped at a named limit), the paths faint, and vw's critical void "
               "ratio e_c(p) = e_c0 exp[−(3p/h_s)^n] with its bounds e_d(p) and e_i(p). " + vwnote, [sstep], fig,
               data, drawn_by="drawn by the report from the sweep's table and the vw parameters")
    rep.table("critical_state", "End states of drained triaxial compression against vw's e_c(p)", [
        ("model", ""), ("p0", "kPa"), ("e0", "-"), ("p at the end", "kPa"), ("e at the end", "-"),
        ("e_c(p) of vw", "-"), ("e − e_c", "-"), ("η at the end", "-"), ("dilatancy at the end", "-"), ("ends", "")],
        rows, f"{sstep.text} (its summary); e_c(p) from the vw parameters of section 1")


def _stop_text(rep: Report, key: str, meta: dict, df, col: str, sym: str, scale: float, unit: str) -> str:
    """'gsh stopped at stability at ε_a = 0.06 %.' (every model that stopped), or that every model ran the path."""
    stops = _stops(meta)
    if not stops:
        return "Every model ran the whole path."
    parts = []
    for model, reason in stops.items():
        at = float(df[df["model"] == model][col].iloc[-1]) * scale
        parts.append(f"{model} stopped at its named limit `{reason}` at {sym} = "
                     f"{rep.num(f'{key}.stop.{model}', at, unit, '.3g')} (✕)")
    return "; ".join(parts) + "."


def _metrics_table(rep: Report, key: str, title: str, table, step: Step) -> None:
    """A comparison table (``--metrics``) on the page: one row per metric, one column per model; missing values
    named below it."""
    from ..tests_lab.units import comparison_cells, shown

    models = list(dict.fromkeys(table["model"]))
    rows = []
    for metric, g in table.groupby("metric", sort=False):
        f, unit = shown(metric, g["unit"].iloc[0])
        cells = [metric, unit]
        for mdl in models:
            v = _metric(table, metric, mdl)
            cells.append("—" if v is None else rep.num(f"{key}.{metric}.{mdl}", f * v, "", ".4g", command=step.text,
                                                       metric=metric, model=mdl, scale=f))
        rows.append(cells)
    _, _, notes = comparison_cells(table)  # what each model has no value of, and why
    rep.table(key, title, [("metric", ""), ("unit", "")] + [(m, "") for m in models], rows,
              f"{step.text} (the --metrics table; units in the second column)", "; ".join(notes))


def _point_label(rep: Report, dens: list, e: float) -> str:
    names = {d: DENSITY_NAMES.get(off, "") for d, off in zip(dens, rep.campaign.densities)}
    return names.get(e, "")


def _ends(row) -> str:
    status = row.get("status")
    return {"limit": f"stopped: {row['reason']}", "failed": f"FAILED: {row['reason']}"}.get(status, "the whole path")


def _p0_density_key(rep: Report, p0s: list, dens: list) -> tuple[dict, dict, list]:
    """The key of the figures over the campaign's p0 and densities: a colour per p0, a line style per e0, and their
    legend handles."""
    from matplotlib.lines import Line2D

    from ..plot import _plt

    cmap = _plt().get_cmap("viridis")
    colour = {p: cmap(i / max(len(p0s) - 1, 1)) for i, p in enumerate(p0s)}
    styles = dict(zip(dens, ["-", "--", ":"]))
    handles = [Line2D([], [], color=colour[p], lw=2, label=f"p0 = {fmt(p, 'g')} kPa") for p in p0s]
    handles += [Line2D([], [], color="k", ls=styles[e], label=f"e0 = {fmt(e, 'g')} ({_point_label(rep, dens, e)})")
                for e in dens]
    return colour, styles, handles


def _scaling_figure(rep: Report, res, dens: list):
    import pandas as pd

    from ..plot import STOP_MARKER, SHORT_CURVE, _plt, top_legend

    plt = _plt()
    models = list(dict.fromkeys(res.frame["model"]))
    fig, ax = plt.subplots(2, len(models), figsize=(4.3 * len(models), 7.4), squeeze=False)
    p0s = sorted(set(res.frame["p0"]))
    colour, styles, handles = _p0_density_key(rep, p0s, dens)
    rows = []
    for j, model in enumerate(models):
        g = res.frame[res.frame["model"] == model]
        for (p0, e0), h in g.groupby(["p0", "e0"], sort=True):
            kw = dict(marker="o", ms=3) if len(h) < SHORT_CURVE else {}
            x = 100 * h["eps_a"].to_numpy()
            for a, y in ((ax[0, j], h["q"].to_numpy() / p0), (ax[1, j], 100 * h["eps_v"].to_numpy())):
                a.plot(x, y, color=colour[p0], ls=styles[e0], lw=1.0, **kw)
                if h["status"].iloc[-1] == "limit":
                    a.plot(x[-1:], y[-1:], color=colour[p0], **STOP_MARKER)
            rows.append(pd.DataFrame({"model": model, "p0": p0, "e0": e0, "eps_a": h["eps_a"], "q_over_p0":
                                      h["q"] / p0, "eps_v": h["eps_v"], "status": h["status"]}))
        ax[0, j].set(title=model, xlabel="axial strain ε_a [%]", ylabel="q/p0 [-]")
        ax[1, j].set(xlabel="axial strain ε_a [%]", ylabel="volumetric strain ε_v [%] (compaction +)")
        for a in ax[:, j]:
            a.grid(True, alpha=0.3)
    from matplotlib.lines import Line2D

    handles.append(Line2D([], [], color="0.5", label="stopped at a named limit", **STOP_MARKER))
    title = f"drained triaxial compression on {', '.join(dict.fromkeys(rep.materials.values()))}"
    fig.suptitle(title, fontsize=11)
    top_legend(fig, handles, [h.get_label() for h in handles], title, ncol=4)
    return fig, pd.concat(rows, ignore_index=True)


def _phi_figure(rep: Report, res, dens: list, step: Step):
    from ..plot import _legend, _plt, place_legends, top_legend

    plt = _plt()
    s = res.summary
    models = list(dict.fromkeys(s["model"]))
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.8))
    markers = "osD^v"
    rows = []
    for k, model in enumerate(models):
        st = _style(model, k)
        g = s[s["model"] == model]
        for j, e0 in enumerate(dens):
            h = g[g["e0"] == e0].sort_values("p0")
            ax[0].plot(h["p0"], h["phi_peak_deg"], ls=["-", "--", ":"][j % 3], lw=1.0, **st)
            ax[2].plot(h["p0"], 100 * h["eps_v_end"], ls=["-", "--", ":"][j % 3], lw=1.0, **st)
            for _, r in h.iterrows():
                stopped = r["status"] == "limit"
                for a, y in ((ax[0], r["phi_peak_deg"]), (ax[2], 100 * r["eps_v_end"])):
                    a.plot([r["p0"]], [y], marker=markers[j % 5], ms=5, ls="none",
                           mfc="white" if stopped else st["color"], mec=st["color"])
        for j, p0 in enumerate(sorted(set(g["p0"]))):
            h = g[g["p0"] == p0].sort_values("e0")
            ax[1].plot(h["e0"], h["phi_peak_deg"], ls=["-", "--", ":", "-."][j % 4], lw=1.0, marker="o", ms=3, **st)
        for _, r in g.iterrows():
            key = f"drained.sweep.{model}.p0={fmt(r['p0'], 'g')}.e0={fmt(r['e0'], 'g')}"
            src = dict(command=step.text, model=model, p0=float(r["p0"]), e0=float(r["e0"]))
            rows.append([model, rep.num(f"{key}.p0", r["p0"], "", "g", **src),
                         rep.num(f"{key}.e0", r["e0"], "", "g", **src),
                         rep.num(f"{key}.phi_peak_deg", r["phi_peak_deg"], "", ".2f", metric="phi_peak_deg", **src),
                         rep.num(f"{key}.eps_a_peak", 100 * r["eps_a_peak"], "", ".3g", metric="eps_a_peak",
                                 scale=100.0, **src),
                         rep.num(f"{key}.eps_v_end", 100 * r["eps_v_end"], "", "+.2f", metric="eps_v_end",
                                 scale=100.0, **src),
                         rep.num(f"{key}.E50", r["E50"] / 1e3, "", ".4g", metric="E50", scale=1e-3, **src),
                         _ends(r)])
    from matplotlib.lines import Line2D

    ax[0].set(xlabel="p0 [kPa]", ylabel="φ_peak [°]", title="φ_peak against p0")
    ax[1].set(xlabel="e0 [-]", ylabel="φ_peak [°]", title="φ_peak against e0")
    ax[2].set(xlabel="p0 [kPa]", ylabel="ε_v at the end [%] (compaction +)", title="volume change against p0")
    for a in ax:
        a.grid(True, alpha=0.3)
    # no marker on these handles: in a short handle the marker hides the gap that tells "--" from "-"
    _legend(ax[1], handles=[Line2D([], [], color="k", ls=["-", "--", ":", "-."][j % 4],
                                   label=f"p0 = {fmt(p, 'g')} kPa") for j, p in enumerate(sorted(set(s["p0"])))],
            fontsize=7, handlelength=3.5)
    handles = [Line2D([], [], lw=2, label=m, **_style(m, k)) for k, m in enumerate(models)]
    handles += [Line2D([], [], color="k", ls=["-", "--", ":"][j % 3], marker=markers[j % 5], ms=5,
                       label=f"e0 = {fmt(e, 'g')} ({_point_label(rep, dens, e)})") for j, e in enumerate(dens)]
    handles.append(Line2D([], [], color="k", marker="o", mfc="white", ls="none",
                          label="open: stopped at a named limit before ε_a = 20 %"))
    title = "peak friction angle and volume change of drained triaxial compression"
    fig.suptitle(title, fontsize=11)
    top_legend(fig, handles, [h.get_label() for h in handles], title, ncol=4)
    place_legends(fig)
    data = s[["model", "p0", "e0", "status", "reason", "phi_peak_deg", "eps_a_peak", "eps_v_end", "E50"]].copy()
    data["reason"] = data["reason"].fillna("")
    return fig, data, rows


def _dilatancy_figure(rep: Report, res, dens: list):
    import numpy as np
    import pandas as pd

    from ..plot import STOP_MARKER, _plt, top_legend

    plt = _plt()
    models = list(dict.fromkeys(res.frame["model"]))
    fig, ax = plt.subplots(1, len(models), figsize=(4.6 * len(models), 4.4), squeeze=False)
    ax = ax[0]
    p0s = sorted(set(res.frame["p0"]))
    colour, styles, handles = _p0_density_key(rep, p0s, dens)
    rows = []
    for j, model in enumerate(models):
        for (p0, e0), h in res.frame[res.frame["model"] == model].groupby(["p0", "e0"], sort=True):
            eq, ev = h["eps_q"].to_numpy(), h["eps_v"].to_numpy()
            eta = h["eta"].to_numpy()
            if len(eq) < 3:
                ax[j].plot(eta[-1:], [0.0], alpha=0)  # nothing to differentiate: the stop is marked below
                if h["status"].iloc[-1] == "limit":
                    ax[j].plot(eta[-1:], [0.0], color=colour[p0], **STOP_MARKER)
                continue
            d = -np.gradient(ev, eq)
            ok = np.isfinite(d)
            ax[j].plot(eta[ok][1:], d[ok][1:], color=colour[p0], ls=styles[e0], lw=1.0)
            if h["status"].iloc[-1] == "limit":
                ax[j].plot(eta[ok][-1:], d[ok][-1:], color=colour[p0], **STOP_MARKER)
            rows.append(pd.DataFrame({"model": model, "p0": p0, "e0": e0, "eta": eta[ok], "dilatancy": d[ok]}))
        ax[j].axhline(0.0, color="0.5", lw=0.8)
        ax[j].set(title=model, xlabel="stress ratio η = q/p [-]", ylabel="dilatancy d = −dε_v/dε_q [-]")
        ax[j].grid(True, alpha=0.3)
    from matplotlib.lines import Line2D

    handles.append(Line2D([], [], color="0.5", label="stopped at a named limit", **STOP_MARKER))
    title = "stress–dilatancy of drained triaxial compression (d > 0: dilation)"
    fig.suptitle(title, fontsize=11)
    top_legend(fig, handles, [h.get_label() for h in handles], title, ncol=4)
    return fig, pd.concat(rows, ignore_index=True)


def _critical_figure(rep: Report, res, dens: list, step: Step):
    import numpy as np

    from ..plot import _legend, _plt, place_legends

    plt = _plt()
    vw, vw_label = _vw_model(rep)
    s = res.summary
    models = list(dict.fromkeys(s["model"]))
    fig, ax = plt.subplots(figsize=(9.5, 6.0))
    for k, model in enumerate(models):
        st = _style(model, k)
        for (p0, e0), h in res.frame[res.frame["model"] == model].groupby(["p0", "e0"], sort=True):
            ax.plot(h["p"], h["e"], lw=0.6, alpha=0.35, **st)
        g = s[s["model"] == model]
        done, stopped = g[g["status"] != "limit"], g[g["status"] == "limit"]
        ax.plot(done["p_end"], done["e_end"], marker="o", ls="none", ms=6, label=f"{model}: end states", **st)
        if len(stopped):
            ax.plot(stopped["p_end"], stopped["e_end"], marker="o", ls="none", ms=6, mfc="white",
                    label=f"{model}: stopped at a named limit", **st)
    rows = []
    note = ""
    lo, hi = float(s["p_end"].min()), float(s["p_end"].max())
    ps = np.geomspace(max(lo / 2.0, 1.0), hi * 2.0, 80)
    if vw is not None:
        ei, ec, ed = np.array([vw.void_ratios(p) for p in ps]).T
        ax.plot(ps, ec, color="k", lw=1.5, label=f"e_c(p) of vw ({rep.materials[vw_label]})")
        ax.plot(ps, ed, color="k", lw=0.8, ls="--", label="e_d(p), e_i(p) of vw")
        ax.plot(ps, ei, color="k", lw=0.8, ls="--")
    else:
        note = "No vw model in this report: no e_c(p) drawn."
    for k, model in enumerate(models):
        g = s[(s["model"] == model) & (s["e0"] == dens[len(dens) // 2])]
        for _, r in g.sort_values("p0").iterrows():
            key = f"critical.{model}.p0={fmt(r['p0'], 'g')}.e0={fmt(r['e0'], 'g')}"
            src = dict(command=step.text, model=model, p0=float(r["p0"]), e0=float(r["e0"]))
            ec_end = vw.void_ratios(float(r["p_end"]))[1] if vw is not None else None
            rows.append([model, rep.num(f"{key}.p0", r["p0"], "", "g", **src),
                         rep.num(f"{key}.e0", r["e0"], "", "g", **src),
                         rep.num(f"{key}.p_end", r["p_end"], "", ".4g", metric="p_end", **src),
                         rep.num(f"{key}.e_end", r["e_end"], "", ".4f", metric="e_end", **src),
                         "—" if ec_end is None else rep.num(f"{key}.e_c", ec_end, "", ".4f", **src),
                         "—" if ec_end is None else rep.num(f"{key}.e_minus_ec", r["e_end"] - ec_end, "", "+.4f",
                                                            **src),
                         rep.num(f"{key}.eta_end", r["eta_end"], "", ".3f", metric="eta_end", **src),
                         rep.num(f"{key}.dilatancy_end", r["dilatancy_end"], "", "+.3f", metric="dilatancy_end",
                                 **src),
                         _ends(r)])
    ax.set_xscale("log")
    from ..plot import _log_axis

    ax.set(xlabel="mean effective stress p [kPa] (log)", ylabel="void ratio e [-]",
           title="end states of drained triaxial compression and vw's critical state line")
    _log_axis(ax)
    ax.grid(True, alpha=0.3)
    _legend(ax, fontsize=8)
    fig.tight_layout()
    place_legends(fig)
    data = s[["model", "p0", "e0", "status", "p_end", "e_end", "eta_end", "dilatancy_end"]].copy()
    if vw is not None:
        data["e_c_vw"] = [vw.void_ratios(float(p))[1] for p in data["p_end"]]
    return fig, data, rows, note


# ---------------------------------------------------------------------------------------------- 4 undrained
def undrained_section(rep: Report) -> None:
    c = rep.campaign
    rep.section("undrained", "4. Undrained triaxial compression: stress paths and the phase transformation")
    df, tables, meta, run, step = rep.lab("triaxial", rep.given(drained=False, points=c.compare_points), "undrained",
                                          compare=True)
    strain = rep.num("undrained.axial_strain", 100 * meta["options"]["axial_strain"], "%", "g", command=step.text)
    rep.figure("undrained", f"Undrained (constant-volume) triaxial compression to ε_a = {strain}: effective stress "
               "path "
               "with ○ at the phase transformation (p′ stops falling and rises), q, u and p′ against ε_a. A model that "
               "runs away is held off the others' scale: its curve ends at ▲/▼ where it leaves the panel, the note "
               "above names how far it went. " + _stop_text(rep, "undrained", meta, df, "eps_a", "ε_a", 100, "%"),
               [step])
    _metrics_table(rep, "undrained.metrics", "Undrained triaxial compression: the comparison metrics",
                   tables["metrics"], step)
    dens = [_density(rep, d) for d in c.densities]
    res, sstep = rep.sweep("triaxial", rep.given(drained=False, points=c.points), {"p0": list(c.p0s), "e0": dens},
                           "undrained_sweep", figure=False)
    fig, data, rows = _paths_figure(rep, res, dens, sstep)
    rep.figure("undrained_paths", "Undrained effective stress paths p′–q at every p0 (colour) and density (line "
               "style), one panel per model: ○ the phase transformation located by the metrics (gshlab.tests_lab."
               "metrics), ✕ where a run stopped at a named limit; a path that leaves the panel ends at ▲.", [sstep],
               fig, data, drawn_by="drawn by the report from the sweep's table and summary")
    rep.table("phase_transformation", "Phase transformation and smallest p′ of undrained compression", [
        ("model", ""), ("p0", "kPa"), ("e0", "-"), ("q at the transformation", "kPa"), ("p′ there", "kPa"),
        ("ε_a there", "%"), ("p′_min", "kPa"), ("ends", "")], rows, f"{sstep.text} (its summary)")


def _paths_figure(rep: Report, res, dens: list, step: Step):
    import math as _m

    import numpy as np
    import pandas as pd

    from ..plot import STOP_MARKER, _plt, top_legend

    plt = _plt()
    s = res.summary
    models = list(dict.fromkeys(s["model"]))
    fig, ax = plt.subplots(1, len(models), figsize=(4.6 * len(models), 4.6), squeeze=False)
    ax = ax[0]
    p0s = sorted(set(s["p0"]))
    colour, styles, handles = _p0_density_key(rep, p0s, dens)
    rows, data = [], []
    qmax = 3.0 * max(p0s)  # the panels show q up to 3 p0_max: beyond, a path ends at ▲ (runaways)
    for j, model in enumerate(models):
        mine = res.frame[res.frame["model"] == model]
        top = min(qmax, 1.05 * float(mine["q"].max()))  # each panel at its own scale, held at qmax
        right = 0.0
        for (p0, e0), h in mine.groupby(["p0", "e0"], sort=True):
            p, q = h["p"].to_numpy(), h["q"].to_numpy()
            out = np.flatnonzero(q > top)
            if out.size and out[0] > 0:  # the path ends where it crosses the top of the panel
                i = int(out[0])
                f = (top - q[i - 1]) / (q[i] - q[i - 1])
                px, py = np.r_[p[:i], p[i - 1] + f * (p[i] - p[i - 1])], np.r_[q[:i], top]
            else:
                px, py = p, q
            right = max(right, 1.05 * float(px.max()))
            ax[j].plot(px, py, color=colour[p0], ls=styles[e0], lw=1.0, marker="o" if len(q) < 6 else None, ms=3)
            if out.size:
                ax[j].plot(px[-1:], py[-1:], marker="^", ms=8, color=colour[p0], mec="k", mew=0.6, ls="none",
                           clip_on=False)
            elif h["status"].iloc[-1] == "limit":
                ax[j].plot(p[-1:], q[-1:], color=colour[p0], **STOP_MARKER)
            data.append(pd.DataFrame({"model": model, "p0": p0, "e0": e0, "p": p, "q": q}))
        g = s[s["model"] == model]
        for _, r in g.sort_values(["e0", "p0"]).iterrows():
            key = f"undrained.sweep.{model}.p0={fmt(r['p0'], 'g')}.e0={fmt(r['e0'], 'g')}"
            src = dict(command=step.text, model=model, p0=float(r["p0"]), e0=float(r["e0"]))
            has = "q_pt" in r and isinstance(r["q_pt"], float) and not _m.isnan(r["q_pt"])
            if has and r["q_pt"] <= top:
                ax[j].plot([r["p_pt"]], [r["q_pt"]], marker="o", ms=7, mfc="white", mec="k", ls="none")
            rows.append([model, rep.num(f"{key}.p0", r["p0"], "", "g", **src),
                         rep.num(f"{key}.e0", r["e0"], "", "g", **src),
                         rep.num(f"{key}.q_pt", r["q_pt"], "", ".4g", metric="q_pt", **src) if has else "none",
                         rep.num(f"{key}.p_pt", r["p_pt"], "", ".4g", metric="p_pt", **src) if has else "—",
                         rep.num(f"{key}.eps_a_pt", 100 * r["eps_a_pt"], "", ".3g", metric="eps_a_pt", scale=100.0,
                                 **src) if has else "—",
                         rep.num(f"{key}.p_min", r["p_min"], "", ".4g", metric="p_min", **src),
                         _ends(r)])
        ax[j].set(title=model, xlabel="mean effective stress p′ [kPa]", ylabel="deviator stress q [kPa]",
                  xlim=(0, right), ylim=(min(0.0, float(g["q_min"].min()) * 1.1), top * 1.02))
        ax[j].grid(True, alpha=0.3)
    from matplotlib.lines import Line2D

    handles += [Line2D([], [], color="k", marker="o", mfc="white", ls="none", ms=7, label="phase transformation"),
                Line2D([], [], color="0.5", label="stopped at a named limit", **STOP_MARKER),
                Line2D([], [], color="0.5", marker="^", mec="k", ls="none", ms=8,
                       label=f"leaves the panel (held at q = {fmt(qmax, 'g')} kPa, 3 × the largest p0)")]
    title = "undrained effective stress paths"
    fig.suptitle(title, fontsize=11)
    top_legend(fig, handles, [h.get_label() for h in handles], title, ncol=4)
    return fig, pd.concat(data, ignore_index=True), rows


# ---------------------------------------------------------------------------------------------- 5 oedometer
def oedometer_section(rep: Report) -> None:
    c = rep.campaign
    rep.section("oedometer", "5. Oedometer: loading, unloading and K0")
    df, tables, meta, run, step = rep.lab("oedometer", rep.given(sigma0=(100.0, 50.0), sigma_max=c.sigma_max,
                                                                 unload_to=100.0, points=60), "oedometer",
                                          compare=True)
    rep.figure("oedometer", f"Oedometric loading from σ_a = {rep.num('oedometer.sig_a0', 100.0, 'kPa', 'g')} "
               f"(K0 = {rep.num('oedometer.K0_start', 0.5, '', 'g')}) to "
               f"{rep.num('oedometer.sigma_max', c.sigma_max, 'kPa', 'g')} and unloading to "
               f"{rep.num('oedometer.unload_to', 100.0, 'kPa', 'g')}: e–log σ_a and "
               "K0 = σ_r/σ_a. " + _stop_text(rep, "oedometer", meta, df, "sig_a", "σ_a", 1, "kPa"), [step])
    _metrics_table(rep, "oedometer.metrics", "Oedometer: the comparison metrics (K0, C_c, C_s)", tables["metrics"],
                   step)


# ---------------------------------------------------------------------------------------------- 6 small strain
def small_strain_section(rep: Report) -> None:
    c = rep.campaign
    rep.section("small_strain", "6. Small strain: stiffness decay, damping and accumulation per cycle")
    given = rep.given(cyclic=True, cycles=c.small_cycles)
    res, sstep = rep.sweep("dss", given, {"gamma_amplitude": list(c.amplitudes)}, "small_strain_sweep", figure=False,
                           table=True)
    first = res.frame.groupby("model", sort=False).head(1)
    sig_v, sig_h = (float(f"{float(first[k].iloc[0]):.10g}") for k in ("sig_v", "sig_h"))  # no round-off digits
    mdf, _, mmeta, _, mstep = rep.lab("moduli", rep.given(sigma_v=(sig_v,), sigma_h=(sig_h,)), "moduli",
                                      figure=False)
    fig, data, rows = _decay_figure(rep, res, mdf, sstep, mstep)
    amps = ", ".join(rep.num(f"small.amplitude.{i}", a, "", "g", command=sstep.text)
                     for i, a in enumerate(c.amplitudes))
    rep.figure("stiffness_decay", "Strain-controlled drained cyclic simple shear at γ amplitudes "
               f"{amps} ({rep.num('small.cycles', c.small_cycles, '', 'g', command=sstep.text)} cycles each, σ_v0 = "
               f"{rep.num('small.sig_v0', sig_v, 'kPa', 'g')}, K0 = {rep.num('small.K0', sig_h / sig_v, '', '.3g')}): "
               "secant G_sec = Δτ/Δγ of the first and the last whole loop over G0 = G_vh of `gshlab moduli` at the "
               "start state, the damping ratio of those loops, and the volumetric strain accumulated per cycle. "
               "A point stopped at a named limit is drawn open.", [sstep, mstep], fig, data,
               drawn_by="drawn by the report from the sweep's per-cycle table and the moduli")
    rep.table("stiffness_decay", "Secant stiffness and damping of whole loops against the γ amplitude", [
        ("model", ""), ("γ amplitude", "-"), ("G_sec/G0, first loop", "-"), ("G_sec/G0, last loop", "-"),
        ("damping, first loop", "-"), ("damping, last loop", "-"), ("Δε_v per cycle", "%"), ("ends", "")], rows,
        f"{sstep.text} (its per-cycle table), G0 from {mstep.text}")
    df, tables, meta, run, step = rep.lab("cyclic", rep.given(amplitude=1e-4, cycles=c.pore_cycles), "pore_pressure",
                                          compare=True)
    rep.figure("pore_pressure", f"Undrained cyclic triaxial at ε_a amplitude "
               f"{rep.num('pore.amplitude', 1e-4, '', 'g', command=step.text)}, "
               f"{rep.num('pore.cycles', c.pore_cycles, '', 'g', command=step.text)} cycles: loops, "
               "stress path and p′ at the end of each cycle (the pore pressure accumulated per cycle is the fall of "
               "p′). " + _stop_text(rep, "pore", meta, df, "cycle", "cycle", 1, ""), [step])
    _metrics_table(rep, "pore.metrics", "Undrained cycles: the comparison metrics", tables["metrics"], step)


def _decay_figure(rep: Report, res, moduli, step: Step, mstep: Step):
    import pandas as pd

    from ..plot import STOP_MARKER, _plt, top_legend

    plt = _plt()
    cyc = res.cycles
    s = res.summary
    models = list(dict.fromkeys(s["model"]))
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    rows, data = [], []
    no_loop: dict = {}  # model -> (the first amplitude without a whole loop, why)
    for k, model in enumerate(models):
        st = _style(model, k)
        g0 = float(moduli[moduli["model"] == model]["G_vh"].iloc[0])
        pts = []
        for _, r in s[s["model"] == model].sort_values("gamma_amplitude").iterrows():
            cm = cyc[(cyc["model"] == model) & (cyc["point"] == r["point"])]
            whole = cm[cm["complete"].astype(bool)]
            stopped = r["status"] == "limit"
            amp = float(r["gamma_amplitude"])
            key = f"small.{model}.gamma_a={fmt(amp, 'g')}"
            src = dict(command=step.text, model=model, gamma_amplitude=amp)
            if not len(whole):
                rows.append([model, rep.num(f"{key}.gamma_amplitude", amp, "", "g", **src), "—", "—", "—", "—", "—",
                             f"stopped: {r['reason']} (no whole loop)" if stopped else "no whole loop"])
                no_loop.setdefault(model, (amp, r["reason"] if stopped else "no whole loop"))
                continue
            f0, f1 = whole.iloc[0], whole.iloc[-1]
            dev = (float(whole["eps_v_end"].iloc[-1]) - 0.0) / len(whole)
            pts.append((amp, f0["G_sec"] / g0, f1["G_sec"] / g0, f0["damping"], f1["damping"], 100 * dev, stopped))
            rows.append([model, rep.num(f"{key}.gamma_amplitude", amp, "", "g", **src),
                         rep.num(f"{key}.G_ratio_first", f0["G_sec"] / g0, "", ".3f", metric="G_sec/G0", **src),
                         rep.num(f"{key}.G_ratio_last", f1["G_sec"] / g0, "", ".3f", **src),
                         rep.num(f"{key}.damping_first", f0["damping"], "", ".3f", metric="damping", **src),
                         rep.num(f"{key}.damping_last", f1["damping"], "", ".3f", **src),
                         rep.num(f"{key}.eps_v_per_cycle", 100 * dev, "", "+.3g", **src),
                         f"stopped: {r['reason']}" if stopped else f"{len(whole)} whole loops"])
            data.append({"model": model, "gamma_amplitude": amp, "G0": g0, "G_sec_first": f0["G_sec"],
                         "G_sec_last": f1["G_sec"], "damping_first": f0["damping"], "damping_last": f1["damping"],
                         "eps_v_per_cycle": dev, "stopped": bool(stopped)})
        rep.num(f"small.{model}.G0", g0 / 1e3, "MPa", ".4g", command=mstep.text, model=model, metric="G_vh",
                scale=1e-3)
        if not pts:
            continue
        a = [p[0] for p in pts]
        for axis, i, j in ((ax[0], 1, 2), (ax[1], 3, 4)):
            axis.plot(a, [p[i] for p in pts], marker="o", ms=4, lw=1.2, **st)
            axis.plot(a, [p[j] for p in pts], marker="s", ms=3, lw=0.8, ls="--", **st)
        ax[2].plot(a, [p[5] for p in pts], marker="o", ms=4, lw=1.2, **st)
        for p in pts:
            if p[6]:
                for axis, i in ((ax[0], 1), (ax[1], 3), (ax[2], 5)):
                    axis.plot([p[0]], [p[i]], marker="o", ms=8, mfc="white", mec=st["color"], ls="none")
        if model in no_loop:  # the curve stops here: ✕ at its last point, the legend says why
            for axis, i in ((ax[0], 1), (ax[1], 3), (ax[2], 5)):
                axis.plot([pts[-1][0]], [pts[-1][i]], color=st["color"], **STOP_MARKER)
    ax[0].set(xlabel="γ amplitude [-] (log)", ylabel="G_sec/G0 [-]", title="secant stiffness decay")
    ax[1].set(xlabel="γ amplitude [-] (log)", ylabel="damping ratio D [-]", title="damping")
    ax[2].set(xlabel="γ amplitude [-] (log)", ylabel="ε_v accumulated per cycle [%] (compaction +)",
              title="accumulation per cycle")
    for axis in ax:
        axis.set_xscale("log")
        axis.grid(True, alpha=0.3, which="both")
    ax[0].set_ylim(bottom=0)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], lw=2, label=m, **_style(m, k)) for k, m in enumerate(models)]
    handles += [Line2D([], [], color="k", marker="o", ms=4, label="first whole loop"),
                Line2D([], [], color="k", marker="s", ms=3, ls="--", label="last whole loop"),
                Line2D([], [], color="k", marker="o", ms=8, mfc="white", ls="none", label="open: stopped at a limit")]
    handles += [Line2D([], [], color=_style(m, 0)["color"], label=f"{m}: no whole loop from γ amplitude {fmt(a, 'g')} "
                       f"({why})", **STOP_MARKER) for m, (a, why) in no_loop.items()]
    title = "small-strain cycles in simple shear (drained, strain-controlled)"
    fig.suptitle(title, fontsize=11)
    top_legend(fig, handles, [h.get_label() for h in handles], title, ncol=4)
    return fig, pd.DataFrame(data), rows


# ---------------------------------------------------------------------------------------------- 7 DSS
def dss_section(rep: Report) -> None:
    c = rep.campaign
    rep.section("dss", "7. Direct simple shear: monotonic and the CSR–N curve")
    df, tables, meta, run, step = rep.lab("dss", rep.given(points=c.compare_points), "dss", compare=True)
    gmax = rep.num("dss.gamma_max", 100 * meta["options"]["gamma_max"], "%", "g", command=step.text)
    rep.figure("dss", f"Drained monotonic simple shear to γ = {gmax}: τ–γ, the stress path, ε_v–γ and the mobilised "
               "friction. " + _stop_text(rep, "dss", meta, df, "gamma", "γ", 100, "%") + " A curve of a few rows "
               "carries a marker at each.", [step])
    _metrics_table(rep, "dss.metrics", "Monotonic simple shear: the comparison metrics", tables["metrics"], step)
    res, sstep = rep.sweep("dss", rep.given(drained=False, cyclic=True, cycles=c.liquefaction_cycles),
                           {"csr": list(c.csr)}, "csr_n")
    from ..tests_lab.metrics import GAMMA_DA_LIQUEFIED, RU_LIQUEFIED

    csrs = ", ".join(rep.num(f"csr_n.csr.{i}", x, "", "g", command=sstep.text) for i, x in enumerate(c.csr))
    rep.figure("csr_n", f"Undrained cyclic simple shear at CSR = {csrs}, up to "
               f"{rep.num('csr_n.cycles', c.liquefaction_cycles, '', 'g', command=sstep.text)} cycles: γ_DA per "
               "cycle of every point (left) and the cycles to liquefaction (γ_DA ≥ "
               f"{rep.num('csr_n.gamma_da_criterion', 100 * GAMMA_DA_LIQUEFIED, '%', 'g', metric='gamma_da_criterion')}"
               f" or r_u ≥ {rep.num('csr_n.r_u_criterion', RU_LIQUEFIED, '', 'g', metric='r_u_criterion')}) against "
               "CSR; open markers: not liquefied in the cycles run, or "
               "stopped at a named limit (the note says which).", [sstep])
    rows = []
    for _, r in res.summary.sort_values(["model", "csr"]).iterrows():
        key = f"csr_n.{r['model']}.csr={fmt(r['csr'], 'g')}"
        src = dict(command=sstep.text, model=r["model"], csr=float(r["csr"]))
        rows.append([r["model"], rep.num(f"{key}.csr", r["csr"], "", "g", **src),
                     rep.num(f"{key}.N_liq", r["N_liq"], "", "g", metric="N_liq", **src) if r["liquefied"] else
                     "not liquefied", rep.num(f"{key}.cycles_done", r["cycles_done"], "", "g", metric="cycles_done",
                                              **src),
                     f"stopped: {r['reason']}" if r["status"] == "limit" else "ran every cycle"])
    rep.table("csr_n", "Cycles to liquefaction against CSR", [("model", ""), ("CSR", "-"), ("N_liq", "-"),
                                                               ("cycles run", "-"), ("ends", "")], rows,
              f"{sstep.text} (its summary)")


# ---------------------------------------------------------------------------------------------- 8 surfaces
def surfaces_section(rep: Report) -> None:
    c = rep.campaign
    rep.section("surfaces", "8. Surfaces and flow: the stability cone, the flow surface, the bound surface and the "
                "rate forms")
    df, _, meta, run, step = rep.lab("yield", rep.given(p0=tuple(c.yield_p), lode_angles=25), "yield")
    rep.figure("yield", "The limit surfaces in the deviatoric plane at p = " + ", ".join(
        rep.num(f"surfaces.p.{i}", p, "", "g") for i, p in enumerate(c.yield_p)) + " kPa with the flow directions "
        "on them, and against p the Mohr–Coulomb angle, the angle of the flow direction to the surface's normal "
        "(0 = associated) and the dilatancy −dε_v/dε_q there. GSH has two surfaces: its energy's stability cone "
        "σ_s/P = √(2A/B) (elastic flow, associated) and the stationary-T_g flow surface |b|_ε = 1 (b = H⁻¹Λ), the "
        "analogue of hypoplasticity's bound surface |L⁻¹:N| = 1; open markers: another surface comes first there.",
        [step])
    rows = []
    for rec in meta["surfaces"]:
        model, surface, p = rec["model"], rec["surface"], float(rec["p"])
        key = f"surfaces.{model}.{surface}.p={fmt(p, 'g')}"
        src = dict(command=step.text, model=model, surface=surface, p=p)
        g = df[(df["model"] == model) & (df["surface"] == surface) & (df["p"] == p)]
        first = ("everywhere" if len(rec["first_at_lode_deg"]) == len(g) and len(g) else
                 "nowhere" if not rec["first_at_lode_deg"] else "at some Lode angles")
        if not len(g):
            rows.append([model, surface, rep.num(f"{key}.p", p, "", "g", **src), "—", "—", "—", "—", "—", "—",
                         rec["note"] or "no rows"])
            continue
        tc, te = g.iloc[0], g.iloc[-1]
        rows.append([model, surface, rep.num(f"{key}.p", p, "", "g", **src),
                     rep.num(f"{key}.phi_tc", tc["phi_mc_deg"], "", ".2f", metric="phi_mc_deg", lode_deg=0.0, **src),
                     rep.num(f"{key}.phi_te", te["phi_mc_deg"], "", ".2f", metric="phi_mc_deg", lode_deg=60.0,
                             **src),
                     rep.num(f"{key}.flow_tc", tc["flow_angle_deg"], "", ".3g", metric="flow_angle_deg",
                             lode_deg=0.0, **src),
                     rep.num(f"{key}.flow_te", te["flow_angle_deg"], "", ".3g", metric="flow_angle_deg",
                             lode_deg=60.0, **src),
                     rep.num(f"{key}.dilatancy_tc", tc["dilatancy"], "", "+.3g", metric="dilatancy", lode_deg=0.0,
                             **src), first, rec["note"]])
    rep.table("limit_surfaces", f"The limit surfaces in triaxial compression (tc, Lode "
              f"{rep.num('surfaces.lode_tc', 0.0, '°', 'g')}) and extension (te, "
              f"{rep.num('surfaces.lode_te', 60.0, '°', 'g')})", [
        ("model", ""), ("surface", ""), ("p", "kPa"), ("φ_tc", "°"), ("φ_te", "°"), ("flow angle tc", "°"),
        ("flow angle te", "°"), ("dilatancy tc", "-"), ("reached first", ""), ("note", "", "quote")], rows,
        f"{step.text} (its table and the JSON's surfaces)")
    gsh = [m for m in rep.models if m.split("+")[0] == "gsh"]
    partners = list(dict.fromkeys(m.split("+")[0] for m in rep.models if m.split("+")[0] in ("vw", "kolymbas")))
    if gsh and partners:
        models = ",".join(gsh + partners)
        given = {"model": models}
        if rep.material:
            given["material"] = rep.material if "=" not in rep.material else ",".join(
                f"{m.split('+')[0]}={x}" for m, x in rep.materials.items())
        rdf, _, rmeta, _, rstep = rep.lab("rates", given, "rates")
        rep.figure("rates", "The rate forms side by side at matched states (stress and e): GSH at stationary T_g "
                   "is σ̇ = H:D + Λ|D|_ε, hypoplasticity σ̇ = L:D + N|D|; each state's response envelope divided by "
                   "its own stiffness, ✕ the |D| term, the angles between the operators and the distances "
                   "|H⁻¹Λ|_ε, |L⁻¹N| to the limit surfaces (1: on the surface)." + (
                       " The partner of vw+igs is vw: intergranular strain at h = 0 makes the rate form linear in D."
                       if any("+igs" in m for m in rep.models) else ""), [rstep])
        rows = []
        for _, r in rdf.iterrows():
            key = f"rates.{r['model']}.{r['partner']}.state{int(r['state'])}"
            src = dict(command=rstep.text, model=r["model"], partner=r["partner"], state=int(r["state"]))
            rows.append([r["model"], r["partner"], rep.num(f"{key}.sig_a", r["sig_a"], "", "g", **src),
                         rep.num(f"{key}.sig_r", r["sig_r"], "", "g", **src),
                         rep.num(f"{key}.angle_H_L", r["angle_H_L_deg"], "", ".3g", metric="angle_H_L_deg", **src),
                         rep.num(f"{key}.ratio_H_L", r["ratio_H_L"], "", ".3g", metric="ratio_H_L", **src),
                         rep.num(f"{key}.angle_Lambda_N", r["angle_Lambda_N_deg"], "", ".3g",
                                 metric="angle_Lambda_N_deg", **src),
                         rep.num(f"{key}.ratio_Lambda_N", r["ratio_Lambda_N"], "", ".3g", metric="ratio_Lambda_N",
                                 **src),
                         rep.num(f"{key}.norm_Hinv_Lambda", r["norm_Hinv_Lambda"], "", ".3g",
                                 metric="norm_Hinv_Lambda", **src),
                         rep.num(f"{key}.norm_Linv_N", r["norm_Linv_N"], "", ".3g", metric="norm_Linv_N", **src),
                         rep.num(f"{key}.residual_decomposition", r["residual_decomposition"], "", ".2g",
                                 metric="residual_decomposition", **src)])
        rep.table("rates", "The rate forms at matched states (e = the material's)", [
            ("GSH", ""), ("partner", ""), ("σ_a", "kPa"), ("σ_r", "kPa"), ("∠(H, L)", "°"), ("|H|/|L|", "-"),
            ("∠(Λ, N)", "°"), ("|Λ|/|N|", "-"), ("|H⁻¹Λ|_ε", "-"), ("|L⁻¹N|", "-"), ("decomposition residual", "-")],
            rows, f"{rstep.text} (its table; docs/rates.md says what each number means)")
    else:
        rep.text("The rate forms are compared only with GSH and a hypoplastic model among the models of the report.")
    df, _, meta, run, estep = rep.lab("envelope", rep.given(sigma0=(200.0, 100.0)), "envelope")
    sig_a = rep.num("envelope.sig_a", 200.0, "", "g", command=estep.text)
    sig_r = rep.num("envelope.sig_r", 100.0, "kPa", "g", command=estep.text)
    rep.figure("envelope", f"Response envelopes at σ_a = {sig_a}, σ_r = {sig_r}: the stress reached by strain "
               "increments "
               "of one size in every direction of the Rendulic plane — each theory's rate form as a curve.", [estep])


# ---------------------------------------------------------------------------------------------- 9 sensitivity
def sensitivity_section(rep: Report) -> None:
    c = rep.campaign
    rep.section("sensitivity", "9. Sensitivity: one parameter at a time")
    todo = []
    for label in rep.models:
        base = label.split("+")[0]
        if base in SENSITIVITY:
            todo.append((label, base))
    skipped = [m for m in rep.models if m.split("+")[0] not in SENSITIVITY]
    results = {}
    steps = []
    limited: list = []  # values moved towards the base to stay admissible
    for label, base in todo:
        from ..tests_lab.common import material_params

        params, _ = material_params(base, rep.materials[label])
        for name in SENSITIVITY[base]:
            v = float(params[name])
            absolute = ABSOLUTE_STEP.get((base, name)) if v == 0.0 else None  # a base of 0: upwards only
            values, moved = _varied(label, rep.materials[label], name, v, c.step, absolute)
            limited += [f"{label} {name} = {fmt(x, '.4g')}" for x in moved]
            grid = {name: values}
            out = {}
            res, s1 = rep.sweep("triaxial", rep.only(label, points=c.points), grid, f"sens_{label}_{name}_triaxial",
                                figure=False, audit=False)
            res2, s2 = rep.sweep("oedometer", rep.only(label, sigma0=(100.0, 50.0), sigma_max=400.0, points=20),
                                 grid, f"sens_{label}_{name}_oedometer", figure=False, audit=False)
            res3, s3 = rep.sweep("dss", rep.only(label, drained=False, cyclic=True, csr=c.sensitivity_csr,
                                                 cycles=c.liquefaction_cycles), grid, f"sens_{label}_{name}_dss",
                                 figure=False, audit=False)
            steps += [s1, s2, s3]
            for metric, _, _ in SENSITIVITY_METRICS:
                src = {"phi_peak_deg": (res, s1), "E50": (res, s1), "eps_v_end": (res, s1),
                       "K0_end_of_loading": (res2, s2), "N_liq": (res3, s3)}[metric]
                summ = src[0].summary.sort_values(name)
                reasons = list(summ["reason"].fillna("")) if "reason" in summ else [""] * len(summ)
                ys = list(summ[metric])
                liq = None
                if metric == "N_liq":  # a run that did not liquefy: the cycles it ran (drawn hatched)
                    liq = [bool(x) for x in summ["liquefied"]]
                    ys = [n if ok else cd for n, ok, cd in zip(ys, liq, summ["cycles_done"])]
                out[metric] = (list(summ[name]), ys, list(summ["status"]), reasons, liq, src[1])
            results[(label, name)] = (values, v, out)
    fig, rows = _tornado(rep, results)
    rep.figure("sensitivity", "One-at-a-time sensitivity: the change of each metric when one parameter moves from "
               "its value to the low and the high value of the table "
               f"(±{rep.num('sensitivity.step', 100 * c.step, '%', 'g')}; "
               "GSH's α, whose base is 0, by "
               f"+{rep.num('sensitivity.alpha_step', ABSOLUTE_STEP[('gsh', 'alpha')], '', 'g')}). Drained triaxial "
               f"compression at p0 = {rep.num('sensitivity.p0', 100.0, 'kPa', 'g')} and the material's e0 (φ_peak, "
               f"E50, ε_v at the end), the oedometer to {rep.num('sensitivity.sigma_max', 400.0, 'kPa', 'g')} (K0), "
               f"undrained cyclic simple shear at CSR = {rep.num('sensitivity.csr', c.sensitivity_csr, '', 'g')} "
               "(cycles to liquefaction: a run that does not liquefy counts as the cycles it ran, hatched).", steps,
               fig,
               _tornado_data(results), drawn_by="drawn by the report from the sweeps' summaries")
    rep.table("sensitivity", "One-at-a-time sensitivity: each metric at the low, base and high value", [
        ("model", ""), ("parameter", ""), ("values low / base / high", "")] +
        [(f"{t} low / base / high", u) for _, t, u in SENSITIVITY_METRICS], rows,
        "the sweeps named under the figure (their summaries; metrics as gshlab.tests_lab.metrics defines them)",
        ("GSH with stationary T_g relaxes at λT_g = λc|D| and λ1c|D|: c acts as a common factor of λ and λ1. " if
         any(b == "gsh" for _, b in todo) else "") +
        (f"Moved towards the base value to stay inside the model's admissible parameters: {', '.join(limited)}. "
         if limited else "") +
        (f"Not varied: {', '.join(skipped)} (no sensitivity parameters declared for it)." if skipped else ""))


def _varied(label: str, material: str, name: str, v: float, step: float, absolute: float | None):
    """(values, moved): the low, base and high value of a one-at-a-time variation (``absolute``: base and base +
    absolute), each that the model refuses (its declared ranges, its own consistency checks) moved halfway towards
    the base, up to five times; a side it never accepts is left out. ``moved``: the values that were moved."""
    from ..tests_lab.common import build_model

    values, moved = [v], []
    for x in ([v + absolute] if absolute is not None else [v * (1.0 - step), v * (1.0 + step)]):
        for k in range(6):
            x = float(f"{x:.6g}")
            try:
                build_model(label, material, {name: x})
            except InputError:
                x = v + 0.5 * (x - v)
                continue
            values.append(x)
            if k:
                moved.append(x)
            break
    return sorted(set(values)), moved


def _tornado(rep: Report, results: dict):
    from ..plot import _plt, top_legend

    plt = _plt()
    fig, ax = plt.subplots(1, len(SENSITIVITY_METRICS), figsize=(3.6 * len(SENSITIVITY_METRICS), 0.5 *
                                                                 max(len(results), 4) + 2.0), squeeze=False)
    ax = ax[0]
    labels = [f"{m}: {n}" for (m, n) in results]
    rows = []
    for (label, name), (values, base, out) in results.items():
        cells = [label, name, " / ".join(rep.num(f"sensitivity.{label}.{name}.value{i}", x, "", ".4g",
                                                 parameter=name, model=label) for i, x in enumerate(values))]
        for metric, _, unit in SENSITIVITY_METRICS:
            xs, ys, status, reasons, liq, step = out[metric]
            f = SHOWN.get(metric, 1.0)
            texts = []
            for i, (x, yv, stt) in enumerate(zip(xs, ys, status)):
                key = f"sensitivity.{label}.{name}.{metric}.{i}"
                src = dict(command=step.text, model=label, parameter=name, parameter_value=float(x), metric=metric,
                           scale=f)
                if metric == "N_liq" and not liq[i]:
                    t = (f"none in {rep.num(key, yv, '', 'g', **src)}" +
                         (f" (stopped: {reasons[i]})" if stt == "limit" else ""))
                else:
                    t = rep.num(key, f * yv, "", ".4g" if metric != "N_liq" else "g", **src)
                texts.append(t)
            cells.append(" / ".join(texts))
        rows.append(cells)
    for j, (metric, title, unit) in enumerate(SENSITIVITY_METRICS):
        a = ax[j]
        for i, ((label, name), (values, base, out)) in enumerate(results.items()):
            xs, ys, status, reasons, liq, step = out[metric]
            f = SHOWN.get(metric, 1.0)
            yb = next((f * float(yv) for x, yv in zip(xs, ys) if float(x) == float(base)), None)
            if yb is None:  # the base run could not run
                continue
            for k, (x, yv) in enumerate(zip(xs, ys)):
                if float(x) == float(base):
                    continue
                d = f * float(yv) - yb
                hatch = "//" if metric == "N_liq" and not liq[k] else None
                a.barh(i, d, left=yb, height=0.6, color="#d62728" if float(x) > float(base) else "#1f77b4",
                       hatch=hatch, alpha=0.85, edgecolor="k", lw=0.4)
            a.plot([yb], [i], marker="|", color="k", ms=12)
        a.set_yticks(range(len(labels)))
        a.set_yticklabels(labels if j == 0 else [""] * len(labels), fontsize=8)
        a.invert_yaxis()
        a.set(title=title, xlabel=f"{title} [{unit}]" if unit not in ("-", "") else title)
        a.grid(True, axis="x", alpha=0.3)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Line2D([], [], marker="|", ms=12, ls="none", color="k", label="the base run"),
               Patch(color="#1f77b4", label="the parameter lowered"), Patch(color="#d62728", label="raised"),
               Patch(facecolor="white", edgecolor="k", hatch="//", label="did not liquefy: the cycles run")]
    title = "one-at-a-time sensitivity: each bar from the base run's value to the run with one parameter changed"
    fig.suptitle(title, fontsize=11)
    top_legend(fig, handles, [h.get_label() for h in handles], title, ncol=4)
    return fig, rows


def _tornado_data(results: dict):
    import pandas as pd

    rows = []
    for (label, name), (values, base, out) in results.items():
        for metric, _, _ in SENSITIVITY_METRICS:
            xs, ys, status, reasons, liq, step = out[metric]
            for k, (x, yv, stt) in enumerate(zip(xs, ys, status)):
                rows.append({"model": label, "parameter": name, "base": base, "value": x, "metric": metric,
                             "result": float(yv), "status": stt,
                             "liquefied": bool(liq[k]) if liq is not None else True})
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------------------------- 10 audit, cost
def audit_section(rep: Report, seconds: float, cpu: float) -> None:
    rep.section("audit", "10. The audit and the cost")
    rows = []
    by: dict = {}
    for r in rep.audit_rows:
        if r["effect"]:
            k = (r["model"], r["effect"])
            if k not in by or r["estimate"] > by[k]["estimate"]:
                by[k] = r
    for i, ((model, effect), r) in enumerate(sorted(by.items())):
        rows.append([model, effect, rep.num(f"audit.{model}.{effect}", r["estimate"], "", ".2g",
                                            command=r["command"], metric=f"dropped.{effect}", model=model),
                     f"`{r['command']}`"])
    rep.text("After every run gshlab estimates what each effect it left out would have changed: the largest relative "
             "change of the stress path a rerun with the effect would show (docs/effects.md). The table gives, per "
             "model and effect, the largest estimate over the single-run commands of this report, and the command "
             "where it occurred; the warnings of every command (sweeps included) follow.")
    rep.table("audit", "What each model left out, and what it would have changed", [
        ("model", ""), ("effect left out", ""), ("largest estimated change", "-"), ("in", "")], rows,
        "the runs' metadata (--json: runs[].dropped)")
    warnings = list(dict.fromkeys(r["warning"] for r in rep.audit_rows if r["warning"]))
    rep.item("list", title=f"Warnings of the commands ({rep.num('audit.warnings', len(warnings), '', 'g')})",
             items=warnings)
    runs = [s.meta.get("runs", 0) for s in rep.steps]  # a single run's metadata lists them, a sweep's counts them
    n_runs = sum(len(r) if isinstance(r, list) else int(r or 0) for r in runs)
    rows = [[f"`{s.text}`", rep.num(f"cost.{i}", s.seconds, "", ".3g", timing=True)] for i, s in enumerate(rep.steps)]
    rep.text(f"The whole report took {rep.num('cost.seconds', seconds, 's', '.3g', timing=True)} of wall time "
             f"({rep.num('cost.cpu_seconds', cpu, 's', '.3g', timing=True)} of CPU) for "
             f"{rep.num('cost.commands', len(rep.steps), '', 'g')} commands and "
             f"{rep.num('cost.runs', n_runs, '', 'g')} runs, on "
             f"{rep.num('cost.cores', os.cpu_count() or 1, '', 'g', timing=True)} cores; the numbers of the other "
             "sections do not depend on it (a rerun gives the same).")
    rep.table("cost", "The cost of each command (wall time, this process)", [("command", ""), ("seconds", "s")],
              rows, "measured by the report around each command")


# ---------------------------------------------------------------------------------------------- the page
SECTIONS = (materials_section, drained_section, undrained_section, oedometer_section, small_strain_section,
            dss_section, surfaces_section, sensitivity_section)

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;max-width:1180px;margin:2em auto;padding:0 1em;
color:#222;line-height:1.45}
h1{font-size:1.6em;margin-bottom:.2em}h2{margin-top:2em;border-bottom:1px solid #ccc;padding-bottom:.2em}
figure{margin:1.5em 0;border:1px solid #e4e4e4;padding:.6em;background:#fff}
figure img{max-width:100%;height:auto;display:block;margin:0 auto}
figcaption{font-size:.92em;margin-top:.5em}
code,pre{font-family:ui-monospace,SFMono-Regular,Menlo,Consolas,monospace;font-size:.86em;background:#f4f4f4}
pre{padding:.4em .6em;white-space:pre-wrap;word-break:break-all;margin:.3em 0}
table{border-collapse:collapse;margin:1em 0;font-size:.86em}
caption{text-align:left;font-weight:600;padding:.3em 0}
th,td{border:1px solid #ccc;padding:.2em .5em;vertical-align:top}th{background:#f0f0f0}
td.num{text-align:right;white-space:nowrap}
p.prov,p.note{font-size:.85em;color:#444;margin:.2em 0 1em}
.sources{font-size:.82em;color:#333}
nav ol{columns:2}
"""


#: a table cell that holds a number (right-aligned)
NUMERIC_CELL = re.compile(r"[−+\-]?\d[\d.,·⁻⁰¹²³⁴⁵⁶⁷⁸⁹+\-−]*( / [−+\-]?\d[\d.,·⁻⁰¹²³⁴⁵⁶⁷⁸⁹+\-−]*)*")


def _esc(text: str) -> str:
    """Text for the page: escaped, with `code` spans and «quoted» text (from gshlab's other outputs) marked."""
    parts = str(text).split("`")
    out = "".join(f"<code>{html.escape(p)}</code>" if i % 2 else html.escape(p) for i, p in enumerate(parts))
    return re.sub(r"«(.*?)»", r'<q class="quote">\1</q>', out)


def render_html(report: dict, folder: Path) -> str:
    """The page, from report.json alone (and the PNGs it names, embedded as data URIs)."""
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           '<meta name="viewport" content="width=device-width, initial-scale=1">',
           f"<title>{html.escape(report['title'])}</title>", f"<style>{CSS}</style></head><body>",
           f"<h1>{html.escape(report['title'])}</h1>",
           f"<p>gshlab {html.escape(report['gshlab_version'])} — made by <code>{html.escape(report['command'])}"
           f"</code> ({html.escape(report['campaign'])} campaign). Models: {html.escape(', '.join(report['models']))};"
           f" materials: {html.escape(', '.join(f'{m} on {x}' for m, x in report['materials'].items()))}. Every "
           "figure names the command that makes it (run it in this folder to remake its files); every number of "
           "the page is in <a href=\"report.json\">report.json</a> with the command it comes from; a rerun gives "
           "the same numbers (only the cost differs).</p>", "<nav><ol>"]
    for s in report["sections"]:
        out.append(f'<li><a href="#{s["id"]}">{html.escape(s["title"].split(". ", 1)[-1])}</a></li>')
    out.append("</ol></nav>")
    fig_no = table_no = 0
    for s in report["sections"]:
        out.append(f'<section id="{s["id"]}"><h2><span class="label">{html.escape(s["title"].split(" ", 1)[0])}'
                   f'</span> {html.escape(s["title"].split(" ", 1)[1])}</h2>')
        for item in s["items"]:
            kind = item["kind"]
            if kind == "text":
                out.append(f"<p>{_esc(item['text'])}</p>")
            elif kind == "figure":
                fig_no += 1
                data = base64.b64encode((folder / item["file"]).read_bytes()).decode("ascii")
                cmds = "".join(f"<pre>{html.escape(c)}</pre>" for c in item["commands"])
                drawn = f" ({_esc(item['drawn_by'])})" if item["drawn_by"] else ""
                out.append(f'<figure id="fig-{fig_no}"><img src="data:image/png;base64,{data}" '
                           f'alt="figure {fig_no}: {html.escape(item["file"])}">'
                           f"<figcaption><b class=\"label\">Figure {fig_no}.</b> {_esc(item['caption'])} "
                           f'Files: <a href="{item["file"]}">{item["file"]}</a>, <a href="{item["csv"]}">'
                           f"{item['csv']}</a>. Command{'s' if len(item['commands']) > 1 else ''}{drawn}:"
                           f"{cmds}</figcaption></figure>")
            elif kind == "table":
                table_no += 1
                head = "".join(f"<th>{html.escape(c['name'])}" + (f" [{html.escape(c['unit'])}]" if c["unit"] and
                                                                   c["unit"] != "-" else "") + "</th>"
                               for c in item["columns"])
                body = []
                quote = [c.get("quote") for c in item["columns"]]
                for r in item["rows"]:
                    cells = "".join(f'<td class="quote">{_esc(x)}</td>' if q else
                                    f'<td class="num">{_esc(x)}</td>' if NUMERIC_CELL.fullmatch(str(x)) else
                                    f"<td>{_esc(x)}</td>" for x, q in zip(r, quote))
                    body.append(f"<tr>{cells}</tr>")
                out.append(f'<table id="{item["id"]}"><caption><span class="label">Table {table_no}.</span> '
                           f"{html.escape(item['title'])}</caption><thead><tr>{head}</tr></thead>"
                           f"<tbody>{''.join(body)}</tbody></table>")
                out.append(f'<p class="prov">Provenance: <span class="quote">{_esc(item["provenance"])}</span></p>')
                if item.get("note"):
                    out.append(f'<p class="note quote">{_esc(item["note"])}</p>')
            elif kind == "sources":
                out.append('<div class="sources"><p><b>Sources of the parameter sets</b></p>' + "".join(
                    f"<p><b>{html.escape(x['name'])}</b>: {html.escape(x['text'])}</p>" for x in item["sources"])
                    + "</div>")
            elif kind == "list":
                out.append(f"<p><b>{html.escape(item['title'])}</b></p><ul>" +
                           "".join(f'<li class="quote">{_esc(x)}</li>' for x in item["items"]) + "</ul>")
        out.append("</section>")
    out.append(f"<p class=\"note\">All commands of this report: <a href=\"commands.txt\">commands.txt</a>.</p>"
               "</body></html>")
    page = "\n".join(out) + "\n"
    bad = re.search(r"\b(nan|inf|infinity)\b", re.sub(r'src="data:[^"]*"', "", page), re.IGNORECASE)
    if bad:
        raise ReportError(f"the page would show {bad.group(0)!r}")
    return page


# ---------------------------------------------------------------------------------------------- the folder
def check_out(out: Path) -> None:
    """``--out DIR`` may be new, empty, or an earlier report holding only what that report wrote (its report.json
    lists the files): anything else is refused before anything runs, as is a place that cannot be written — a
    report never deletes a file it did not write."""
    if out.exists():
        if not out.is_dir():
            raise InputError(f"--out {out}: exists and is not a folder")
        if any(out.iterdir()):
            marker = out / "report.json"
            try:
                earlier = json.loads(marker.read_text()) if marker.is_file() else {}
            except (OSError, ValueError):
                earlier = {}
            if not isinstance(earlier, dict) or earlier.get("kind") != MARKER:
                raise InputError(f"--out {out}: the folder holds other files and no earlier report (report.json): "
                                 "give a new or empty folder")
            ours = set(earlier.get("files") or ())
            foreign = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()
                             and str(p.relative_to(out)) not in ours)
            if foreign:
                raise InputError(f"--out {out}: an earlier report, with files it did not write ({foreign[0]}"
                                 f"{f' and {len(foreign) - 1} more' if len(foreign) > 1 else ''}): move them, or "
                                 "give a new folder")
    parent = out.resolve().parent
    if not parent.is_dir():
        raise InputError(f"--out {out}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"--out {out}: cannot write in {parent}")


def _commit(tmp: Path, out: Path) -> None:
    """The new report in place of DIR (an earlier report moved aside first, then removed)."""
    old = None
    if out.exists():
        old = out.with_name(f".{out.name}.old-{os.getpid()}")
        os.replace(out, old)
    os.replace(tmp, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def run_report(out, material: str | None = None, model=DEFAULT_MODELS, quick: bool = False,
               command: str | None = None, progress=None, sections=None) -> dict:
    """Run the campaign and write the report folder ``out``; returns report.json's content.

    ``model``: model specs (default gsh, vw+igs, kolymbas); ``material``: NAME or MODEL=NAME,...; ``quick``: the
    reduced campaign; ``sections``: names of the sections to run (all by default; the audit and the cost always)."""
    from ..io import write_json
    from ..tests_lab.common import parse_models

    out = Path(out)
    models = tuple(parse_models(model))
    resolve(models, material)  # bad names and combinations refused before anything is written
    check_out(out)
    campaign = QUICK if quick else FULL
    words = ["report"] + (["--material", material] if material else []) + (
        ["--model", ",".join(models)] if models != DEFAULT_MODELS else []) + (["--quick"] if quick else []) + [
        "--out", str(out)]
    command = command or "gshlab " + _shell(words)
    tmp = out.resolve().parent / f".{out.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    (tmp / "runs").mkdir(parents=True)
    say = progress or (lambda text: None)
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        rep = Report(tmp, models, material, campaign)
        chosen = [f for f in SECTIONS if sections is None or f.__name__.removesuffix("_section") in sections]
        for f in chosen:
            t, before = time.perf_counter(), len(rep.sections)
            f(rep)
            made = rep.sections[before:]
            say(f"report: {'; '.join(s['title'] for s in made)} ({time.perf_counter() - t:.1f} s)")
        audit_section(rep, time.perf_counter() - t0, time.process_time() - c0)
        report = {
            "kind": MARKER, "gshlab_version": __version__, "command": command, "campaign": campaign.name,
            "title": f"GSH and hypoplasticity on {', '.join(dict.fromkeys(rep.materials.values()))}",
            "models": list(models), "materials": rep.materials, "options": {
                "material": material, "model": list(models), "quick": quick},
            "sections": rep.sections, "numbers": rep.numbers,
            "commands": [{"command": s.text, "words": s.words, "files": s.files, "kind": s.kind, "test": s.test,
                          "options": s.given, "grid": s.grid, "seconds": s.seconds} for s in rep.steps]}
        (tmp / "commands.txt").write_text("".join(s.text + "\n" for s in rep.steps))
        (tmp / "index.html").write_text(render_html(report, tmp), encoding="utf-8")
        report["files"] = sorted([str(p.relative_to(tmp)) for p in tmp.rglob("*") if p.is_file()] + ["report.json"])
        write_json(report, tmp / "report.json")
    except InputError:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    except BaseException:
        partial = out.with_name(out.name + ".partial")
        if partial.exists():
            shutil.rmtree(partial, ignore_errors=True)
        if tmp.exists():
            os.replace(tmp, partial)
        raise
    _commit(tmp, out)
    say(f"report: {out / 'index.html'} ({len(rep.steps)} commands, {time.perf_counter() - t0:.1f} s)")
    return report


def report(out, material: str | None = None, model=DEFAULT_MODELS, quick: bool = False) -> dict:
    """``gshlab report`` from Python: the campaign written into the folder ``out``; returns report.json's content
    (``model``: specs, default gsh, vw+igs, kolymbas; ``material``: NAME or MODEL=NAME,...; ``quick``: the reduced
    campaign). The page names the equivalent command line."""
    return run_report(out, material, model, quick)


__all__ = ["report", "run_report", "render_html", "Campaign", "FULL", "QUICK", "command_words", "ReportError"]
