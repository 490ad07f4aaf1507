"""Point probes of the rate equations: small-strain moduli and the limit (yield) surfaces with their flow directions.

Each model provides ``Model.moduli`` and ``limit_surfaces`` (GSH: from its hyperelastic stiffness, PHYSICS §G4, its
two surfaces — the energy's ``stability`` cone, §G3, and stationary T_g's ``flow`` surface |b|_ε = 1, §G5;
hypoplasticity: stress probes of the rate form and its ``bound`` surface |L⁻¹:N| = 1, §H1–H2). These tests run them
for several models and return SPEC tables; no path is integrated.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .options import CSV, E0, JSON, MODEL_OPTIONS, PLOT, STRESS_MAX, LabTest, Option, with_default

MODULI_COLUMNS = ["model", "sig_v", "sig_h", "p", "q", "E_v", "E_h", "G_vh", "G_hh", "nu_vh", "nu_hv", "nu_hh"]
YIELD_COLUMNS = ["model", "surface", "lode_deg", "p", "q", "ratio_s", "phi_mc_deg", "flow_angle_deg", "dilatancy"]
#: the limit surfaces, in the order of the tables: GSH's stability cone and flow surface, hypoplasticity's bound
SURFACES = ("stability", "flow", "bound")
#: the columns of the φ-against-p table (``gshlab yield --table``): one row per model, surface and p
PHI_P_COLUMNS = ["model", "surface", "p", "e", "phi_tc_deg", "phi_te_deg", "ratio_s_tc", "ratio_s_te",
                 "flow_angle_tc_deg", "flow_angle_te_deg", "dilatancy_tc", "dilatancy_te", "first_tc", "first_te"]
#: models with a limit surface, the default of ``gshlab yield``
SOIL_MODELS = ("gsh", "vw", "kolymbas")


@dataclass
class ProbeRun:
    """The outcome of a probe: one table and its metadata (nothing integrated, so nothing stops or fails)."""

    table: object  # pandas DataFrame
    meta: dict
    extras: dict = field(default_factory=dict)  # data a figure needs beside the table (flow arrows)
    results: list = field(default_factory=list)
    stopped: list = field(default_factory=list)
    failed: bool = False

    def frame(self):
        return self.table

    def metadata(self) -> dict:
        return self.meta


def _probe_meta(command: str, models, material, values: dict) -> dict:
    from .. import __version__
    from .common import jsonable_options

    return {"gshlab_version": __version__, "command": command, "models": [m.label for m in models],
            "material": material, "params": {m.label: dict(m.params) for m in models},
            "effects": {m.label: sorted(m.effects_on) for m in models}, "options": jsonable_options(values),
            "method": "probes of each model's rate equation at the state (no integration)"}


def _shared_columns(df, first: list[str]):
    """The SPEC columns first, then the extra columns every model of the table has (a CSV never holds NaN)."""
    extra = [c for c in df.columns if c not in first and df[c].notna().all()]
    return df[first + extra]


def check_state(model, sig_v: float, sig_h: float, e: float) -> None:
    """A probe state must be one the model could start a test from (its void-ratio bounds, its cone): the same check
    as a lab test's start state (InputError otherwise)."""
    import numpy as np

    model.check_start(np.array([sig_v, sig_h, sig_h, 0.0, 0.0, 0.0]), e)


# ---------------------------------------------------------------------------------------------- moduli
def _stresses(name: str, default: float, help_: str) -> Option:
    return Option(name, "floats", (default,), help_, unit="kPa", low=0.0, low_open=True, high=STRESS_MAX,
                  metavar="KPA[,KPA...]")


MODULI_OPTIONS = (
    with_default(MODEL_OPTIONS[0], ("gsh", "vw")), *MODEL_OPTIONS[1:],
    _stresses("sigma_v", 200.0, "vertical (axial) stress; a comma list for several states"),
    _stresses("sigma_h", 100.0, "horizontal (radial) stress; a comma list (paired with --sigma-v)"),
    E0, CSV, with_default(PLOT, None, help="write a figure of the moduli against p here"), JSON,
)


def _moduli_check(values: dict) -> None:
    from ..errors import InputError

    sv, sh = values["sigma_v"], values["sigma_h"]
    if len(sv) != len(sh) and 1 not in (len(sv), len(sh)):
        raise InputError("sigma_v and sigma_h need the same number of values (or one of them a single value)")


def _moduli_run(values: dict, command: str) -> ProbeRun:
    """Moduli at one or several axisymmetric states (lists are paired; a single value is repeated)."""
    import pandas as pd

    from ..engine.probe import moduli
    from .common import build_models, default_e0

    sv, sh = list(values["sigma_v"]), list(values["sigma_h"])
    if len(sv) == 1:
        sv = sv * len(sh)
    if len(sh) == 1:
        sh = sh * len(sv)
    models, material = build_models(values, "moduli")
    e0 = {m.label: default_e0(m.label, material) if values["e0"] is None else float(values["e0"]) for m in models}
    for m in models:
        for v, h in zip(sv, sh):
            check_state(m, v, h, e0[m.label])
    rows = []
    for m in models:
        e = e0[m.label]
        for v, h in zip(sv, sh):
            r = moduli(m, v, h, e)
            r.update({"model": m.label, "sig_v": v, "sig_h": h, "p": (v + 2 * h) / 3.0, "q": v - h, "e": e})
            if "elasticity" in m.effects_on:  # the Kuwano & Jardine (2002) fits beside GSH, as the seed's Figs 6–8
                from ..models.gsh import kuwano_jardine

                r.update({f"KJ_{k}": val for k, val in kuwano_jardine(v, h, e).items()})
            rows.append(r)
    table = _shared_columns(pd.DataFrame(rows), MODULI_COLUMNS)
    return ProbeRun(table, _probe_meta(command, models, material, values))


MODULI = LabTest("moduli", "Tangent small-strain moduli at axisymmetric stress states (v = axial).\n\n"
                 "GSH: from the hyperelastic stiffness (PHYSICS §G4). Hypoplasticity: the tangent for small stress "
                 "probes in both directions and their mean (the mean is reported; *_plus/*_minus columns hold each "
                 "direction).", MODULI_OPTIONS, _moduli_run, check=_moduli_check, figure="moduli")


# ---------------------------------------------------------------------------------------------- yield
YIELD_OPTIONS = (
    with_default(MODEL_OPTIONS[0], SOIL_MODELS), *MODEL_OPTIONS[1:],
    Option("p0", "floats", (100.0,), "mean stress of the limit states; a comma list for several (the surfaces "
           "against p)", unit="kPa", low=0.0, low_open=True, high=STRESS_MAX, metavar="KPA[,KPA...]",
           aliases=("p",)),
    Option("lode_angles", "int", 13, "Lode angles from 0° (compression) to 60° (extension)", low=2, high=1000),
    with_default(E0, None, help="void ratio (vw: dense, critical or loose; default: the material's)",
                 aliases=("e",)),
    CSV, with_default(PLOT, None, help="write the figure here: the deviatoric plane and φ against p"), JSON,
    Option("table", "path", None, "write the φ-against-p table here (one row per model, surface and p; CSV, - = "
           "stdout)", metavar="PATH", output=True),
)


#: at most this many mean stresses in one ``gshlab yield`` (each costs a root search per Lode angle and surface)
MAX_P_VALUES = 50


def _yield_check(values: dict) -> None:
    from ..errors import InputError
    from .options import spelled

    ps, where = values["p0"], spelled("p0", values["_source"])
    if len(ps) > MAX_P_VALUES:
        raise InputError(f"{where} takes at most {MAX_P_VALUES} mean stresses, got {len(ps)}")
    twice = sorted({p for p in ps if ps.count(p) > 1})
    if twice:
        raise InputError(f"{where} names {', '.join(f'{p:g}' for p in twice)} kPa more than once")


def model_surfaces(model, p: float, lodes, e: float) -> dict:
    """The limit surfaces of a model at mean stress p over the Lode angles (``limit_surfaces`` of the model: GSH's
    stability and flow, hypoplasticity's bound): {surface: {"rows", "flow", "first", "note"}}."""
    from ..errors import InputError

    fn = getattr(model, "limit_surfaces", None)
    if fn is None:
        raise InputError(f"model {model.label} has no limit surface")
    return fn(float(p), lodes, e)


def _yield_run(values: dict, command: str) -> ProbeRun:
    """The limit surfaces of every model over the Lode angle (0° … 60°) at each mean stress p0, with the flow there;
    the metadata's ``surfaces`` says per model, surface and p whether it has rows, where it is the first surface
    the stress reaches, and why not."""
    import numpy as np
    import pandas as pd

    from ..errors import InputError
    from .common import build_models, default_e0

    ps = [float(x) for x in values["p0"]]
    lodes = np.linspace(0.0, 60.0, int(values["lode_angles"]))
    models, material = build_models(values, "yield")
    e0 = {m.label: default_e0(m.label, material) if values["e0"] is None else float(values["e0"]) for m in models}
    frames, records, arrows = [], [], {}
    for m in models:
        e = e0[m.label]
        names = getattr(type(m), "surfaces", ())
        if not names:
            raise InputError(f"model {m.label} has no limit surface")
        refused = []
        for p in ps:
            try:
                check_state(m, p, p, e)
            except InputError as err:
                refused.append(str(err))
                records += [_surface_record(m.label, name, p, e, None, f"no limit state: {err}") for name in names]
                continue
            for name, surf in model_surfaces(m, p, lodes, e).items():
                records.append(_surface_record(m.label, name, p, e, surf, surf["note"]))
                if surf["rows"] is None:
                    continue
                df = pd.DataFrame({k: np.asarray(v, dtype=float) for k, v in surf["rows"].items()})
                df.insert(0, "surface", name)
                df.insert(0, "model", m.label)
                df["e"] = e
                frames.append(df)
                arrows[(m.label, name, p)] = [(float(th), d) for th, d in zip(surf["rows"]["lode_deg"], surf["flow"])]
        if len(refused) == len(ps):
            raise InputError(refused[0] if len(ps) == 1 else f"model {m.label}: no admissible state at any p0: "
                             + "; ".join(refused))
    if not frames:
        raise InputError("no limit surface at any of these states: " + "; ".join(
            f"{r['model']} {r['surface']} at p = {r['p']:g} kPa: {r['note']}" for r in records))
    table = pd.concat(frames, ignore_index=True)
    order = {name: k for k, name in enumerate(SURFACES)}
    table = table.assign(_m=table["model"].map({m.label: k for k, m in enumerate(models)}),
                         _s=table["surface"].map(order))
    table = table.sort_values(["_m", "_s", "p", "lode_deg"], kind="stable").drop(columns=["_m", "_s"])
    table = _shared_columns(table.reset_index(drop=True), YIELD_COLUMNS)
    meta = _probe_meta(command, models, material, values)
    meta["surfaces"] = records
    meta["surface_definitions"] = SURFACE_DEFINITIONS
    return ProbeRun(table, meta, extras={"arrows": arrows, "p": ps, "models": models})


#: what each surface is (the metadata and docs/outputs.md say the same)
SURFACE_DEFINITIONS = {
    "stability": "GSH: the energy's convexity cone sigma_s/P = sqrt(2A/B) (det M = 0, the seed's Coulomb yield); "
                 "flow = the elastic null vector of M (associated)",
    "flow": "GSH at stationary T_g: |b|_eps = 1 with b = H^-1 Lambda, where sigma_dot = H:D + Lambda |D|_eps = 0 "
            "admits D != 0; flow = D along -b; rows only where it lies inside the stability cone",
    "bound": "hypoplasticity: |L^-1 N| = 1, where sigma_dot = L:D + N |D| = 0 admits D != 0; flow = D along "
             "-L^-1 N",
}


def _surface_record(model: str, surface: str, p: float, e: float, surf: dict | None, note: str) -> dict:
    """The metadata entry of one model, surface and p: rows, where it is the first surface reached, why not."""
    import numpy as np

    rec = {"model": model, "surface": surface, "p": p, "e": e, "rows": 0, "first_at_lode_deg": [], "note": note}
    if surf is not None and surf["rows"] is not None:
        lode = surf["rows"]["lode_deg"]
        rec["rows"] = int(len(lode))
        rec["first_at_lode_deg"] = [float(x) for x, f in zip(lode, surf["first"]) if f]
        for tag, th in (("tc", 0.0), ("te", 60.0)):
            k = np.flatnonzero(np.asarray(lode) == th)
            if len(k):
                rec[f"phi_{tag}_deg"] = float(surf["rows"]["phi_mc_deg"][k[0]])
    return rec


def phi_against_p(df, run=None):
    """The φ-against-p table of ``gshlab yield`` (:data:`PHI_P_COLUMNS`): per model, surface and p its state in
    triaxial compression (Lode 0°, ``_tc``) and extension (60°, ``_te``) and whether the surface is the first one
    the stress reaches there; a surface without both rows is left out (``attrs["left_out"]``, and the metadata's
    ``surfaces`` says why)."""
    import pandas as pd

    first = {}
    for rec in (run.meta["surfaces"] if run is not None else ()):
        first[(rec["model"], rec["surface"], rec["p"])] = set(rec["first_at_lode_deg"])
    rows, left_out = [], {}
    for (model, surface, p), g in df.groupby(["model", "surface", "p"], sort=False):
        tc, te = g[g["lode_deg"] == 0.0], g[g["lode_deg"] == 60.0]
        if not (len(tc) and len(te)):
            left_out.setdefault(model, {})[f"{surface} at p = {p:g} kPa"] = "no limit state in compression or extension"
            continue
        at = first.get((model, surface, p), set())
        rows.append({"model": model, "surface": surface, "p": p, "e": float(tc["e"].iloc[0]),
                     "phi_tc_deg": float(tc["phi_mc_deg"].iloc[0]), "phi_te_deg": float(te["phi_mc_deg"].iloc[0]),
                     "ratio_s_tc": float(tc["ratio_s"].iloc[0]), "ratio_s_te": float(te["ratio_s"].iloc[0]),
                     "flow_angle_tc_deg": float(tc["flow_angle_deg"].iloc[0]),
                     "flow_angle_te_deg": float(te["flow_angle_deg"].iloc[0]),
                     "dilatancy_tc": float(tc["dilatancy"].iloc[0]), "dilatancy_te": float(te["dilatancy"].iloc[0]),
                     "first_tc": 0.0 in at, "first_te": 60.0 in at})
    table = pd.DataFrame(rows, columns=PHI_P_COLUMNS)
    table.attrs["left_out"] = left_out
    return table


def yield_summary(df, run) -> str:
    """What ``gshlab yield`` prints: the φ-against-p table (compression and extension, flow angle and dilatancy in
    compression, which surface comes first), then per model, surface and p why a surface has no rows or is not
    the first one reached."""
    from .units import printed_table

    t = phi_against_p(df, run)
    cols = ["model", "surface", "p", "phi_tc_deg", "phi_te_deg", "flow_angle_tc_deg", "flow_angle_te_deg",
            "dilatancy_tc", "first_tc"]
    lines = [printed_table(t, cols)] if len(t) else []
    lines += [f"  {r['model']} {r['surface']} at p = {r['p']:g} kPa: {r['note']}" for r in run.meta["surfaces"]
              if r["note"]]
    return "\n".join(lines)


YIELD = LabTest("yield", "Limit stress states over the Lode angle and the flow direction there (associated or not).\n\n"
                "GSH has two surfaces, each in its own rows (column surface): stability (the energy's convexity cone "
                "σ_s/P = √(2A/B), elastic flow) and flow (stationary T_g: |H⁻¹Λ|_ε = 1, where σ̇ = 0 admits D ≠ 0; "
                "it shrinks as p grows); hypoplasticity has bound (|L⁻¹N| = 1). The JSON's surfaces say per model, "
                "surface and p where a surface has no rows or another comes first.",
                YIELD_OPTIONS, _yield_run, check=_yield_check, figure="yield",
                tables={"table": ("phi_against_p", phi_against_p)})


def first_limits(model, p: float, e: float) -> tuple[dict, dict, dict]:
    """The limit states of a model at mean stress p in triaxial compression (``tc``, Lode 0°) and extension (``te``,
    60°): ({surface: {tag: SPEC row}} for the surfaces that exist there, {tag: (surface, row) or reason} — the first
    surface the stress reaches along the ray from the isotropic axis —, {surface: note} where a surface has one)."""
    import numpy as np

    from ..errors import InputError

    lodes = np.array([0.0, 60.0])
    surfaces = model_surfaces(model, p, lodes, e)
    states, first = {}, {}
    for name, surf in surfaces.items():
        if surf["rows"] is None:
            continue
        for k, th in enumerate(surf["rows"]["lode_deg"]):
            tag = "tc" if th == 0.0 else "te"
            row = {c: float(v[k]) for c, v in surf["rows"].items()}
            states.setdefault(name, {})[tag] = row
            if surf["first"][k]:
                first[tag] = (name, row)
    for tag in ("tc", "te"):
        if tag not in first:
            notes = [s["note"] for s in surfaces.values() if s["note"]]
            first[tag] = "; ".join(notes) or "no limit surface"
    if not states:
        raise InputError("; ".join(s["note"] for s in surfaces.values() if s["note"]) or "no limit surface")
    return states, first, {name: " ".join(s["note"].split()) for name, s in surfaces.items() if s["note"]}


def critical_ratios(model, p: float, e: float) -> tuple[float, float] | None:
    """(q/p in triaxial compression, q/p in extension) on the first limit surface the model's stress reaches at p
    (GSH: its flow surface where that lies inside the stability cone, else the cone; hypoplasticity: the bound
    surface), or None."""
    from ..errors import InputError

    try:
        _, first, _ = first_limits(model, float(p), e)
    except (InputError, NotImplementedError):
        return None
    if isinstance(first["tc"], str) or isinstance(first["te"], str):
        return None
    return first["tc"][1]["q"] / p, -first["te"][1]["q"] / p


def limit_curve(model, p0: float, p_max: float, e: float, points: int = 16) -> dict | None:
    """The first limit surface a model's stress reaches, in compression and extension, as q against p from 0 to
    ``p_max`` at void ratio e (the q–p panel: GSH's limit bends where its flow surface moves inside the cone):
    {"p", "q_tc", "q_te" (≤ 0)} with NaN where there is none (beyond GSH's saturation pressure), and the stress ratios
    at p0 ("ratios"); None without any limit surface."""
    import numpy as np

    at_p0 = critical_ratios(model, p0, e)
    if at_p0 is None:
        return None
    ps = np.linspace(0.0, p_max, points + 1)
    q_tc, q_te = np.full(len(ps), np.nan), np.full(len(ps), np.nan)
    q_tc[0] = q_te[0] = 0.0
    for k, p in enumerate(ps[1:], start=1):
        ratios = critical_ratios(model, float(p), e)
        if ratios is not None:
            q_tc[k], q_te[k] = ratios[0] * p, -ratios[1] * p
    return {"p": ps, "q_tc": q_tc, "q_te": q_te, "ratios": at_p0}


def limit_lines(run) -> dict:
    """Each model's first limit surface (compression, extension) at the start void ratio of a lab run, as q against
    p up to 1.15 times the largest p of the run (the q–p panel; :func:`limit_curve`)."""
    out = {}
    for r in run.results:
        p = r.stress[:, :3].mean(axis=1)
        curve = limit_curve(r.model, float(p[0]), 1.15 * float(p.max()), float(r.y[0, 6]))
        if curve:
            out[r.model.label] = curve
    return out
