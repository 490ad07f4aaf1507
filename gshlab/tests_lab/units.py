"""The unit of every column gshlab writes: one mapping for every command.

Column names carry no unit (except angles, ``*_deg``); the unit of each is here, once. The run metadata (``--json``,
``df.attrs["gshlab"]``) holds ``units`` = {column: unit} for every table a command wrote, and the printed summaries
and tables show the units beside the numbers. Units: ``kPa``, ``deg``, ``s``, ``1/s``, ``-`` (a dimensionless number:
strains, ratios, counts) and ``""`` (text and true/false). Printed tables (never the files) show strains in % and
stiffnesses in MPa.

A column that is not listed here has no unit in the metadata; ``tests/test_units.py`` runs every command and fails
on such a column, so a new column cannot go out without its unit.
"""
from __future__ import annotations

KPA, DEG, NONE, TEXT = "kPa", "deg", "-", ""

_TENSOR = ("11", "22", "33", "23", "13", "12")
_MODULI = ("E_v", "E_h", "G_vh", "G_hh")
_POISSON = ("nu_vh", "nu_hv", "nu_hh")

#: strains (dimensionless columns shown in % when printed)
STRAINS = frozenset({
    "eps_a", "eps_r", "eps_v", "eps_q", "gamma", *(f"eps_{ij}" for ij in _TENSOR),
    "eps_a_acc", "eps_v_acc", "gamma_max", "gamma_min", "gamma_da", "gamma_da_criterion",
    "eps_a_end", "eps_a_at_q_max", "eps_v_end", "gamma_at_tau_max", "gamma_end",
    "eps_a_peak", "eps_v_peak", "eps_a_pt", "eps_v_acc_end", "gamma_at_phi_max", "gamma_da_max",
})
#: stiffnesses (kPa columns shown in MPa when printed)
STIFFNESSES = frozenset({
    "E_sec", "G_sec", *_MODULI, *(f"KJ_{m}" for m in _MODULI),
    *(f"{m}_{s}" for m in _MODULI for s in ("plus", "minus")),
    "E50", "E_sec_1e-5", "G_sec_1e-5", "G0", "G_sec_first", "G_sec_last",
    "stiffness", "stiffness_partner",  # gshlab rates: |H|, |L| per unit strain
})

_KPA_COLUMNS = (
    # path tests, DSS, the full tensors
    "sig_a", "sig_r", "p", "q", "u_pore", "tau", "sig_v", "sig_h", *(f"sig_{ij}" for ij in _TENSOR),
    # per-cycle tables
    "p_end", "dp_cycle", "u_pore_end", "tau_max", "tau_min", "sig_v_end",
    # envelopes: stress rates per unit strain rate
    "dsig_a", "dsig_r", "dp", "dq", "rendulic_x", "rendulic_y", "response",
    # sweep summaries
    "q_max", "q_min", "q_end", "u_pore_max", "response_min", "response_max", "dp_min", "dp_max", "dq_min", "dq_max",
    "sig_v0", "tau_end", "sig_h_end",
    # comparison metrics
    "q_peak", "p_min", "q_pt", "p_pt", "dp_acc", "dp_per_cycle", "sig_v_min",
)
_DIMENSIONLESS = (
    "step", "segment", "cycle", "eta", "e", "K0", "Delta", "u_s", "rho_h", "damping",
    *_POISSON, *(f"{n}_{s}" for n in _POISSON for s in ("plus", "minus")), "ratio_s", "dilatancy", "null_eigenvalue",
    "damping_first", "damping_last", "deps_a", "deps_r", "r_u_end", "r_u_max", "r_u_criterion", "cycles_done",
    "N_liq", "N_liq_gamma", "N_liq_ru",
    "csr_reached", "point", "rows", "e_end", "eta_max", "K0_end", "steps", "rhs_evals", "error_estimate",
    "eta_peak", "eta_end", "dilatancy_max", "dilatancy_end", "K0_end_of_loading", "e_at_sigma_max", "Cc", "Cs",
    "K0_end_of_unloading", "complete_cycles", "dilatancy_flow_tc", "ratio_s_tc", "ratio_s_te", "dilatancy_tc",
    "dilatancy_te",
    # gshlab rates
    "state", "ratio_H_L", "ratio_H_L_bulk", "ratio_H_L_shear", "ratio_Lambda_N", "ratio_Lambda_N_bulk",
    "Lambda_shear_share", "N_shear_share", "norm_Hinv_Lambda", "norm_Linv_N", "residual_homogeneity",
    "residual_decomposition",
)
_ANGLES = ("lode_deg", "phi_mc_deg", "flow_angle_deg", "alpha_deg", "alpha_at_min", "alpha_at_max",
           "phi_mob_max_deg", "phi_peak_deg", "phi_end_deg", "phi_limit_tc_deg", "phi_limit_te_deg",
           "flow_angle_tc_deg", "flow_angle_te_deg", "phi_stability_tc_deg", "phi_stability_te_deg", "phi_flow_tc_deg",
           "phi_flow_te_deg", "flow_angle_flow_tc_deg", "flow_angle_flow_te_deg", "phi_tc_deg", "phi_te_deg",
           "angle_H_L_deg", "angle_H_L_shear_deg", "angle_Lambda_N_deg", "angle_flow_deg")
_TEXT = ("model", "material", "status", "reason", "message", "warnings", "complete", "liquefied_gamma", "liquefied_ru",
         "liquefied", "metric", "unit", "reference", "curve", "scene", "integrator", "surface", "first_tc", "first_te",
         "partner", "note", "peak_plateau", "peak_rising")

#: column -> unit, for every table of every command
UNITS: dict[str, str] = {
    **{c: KPA for c in _KPA_COLUMNS}, **{c: KPA for c in STIFFNESSES}, **{c: NONE for c in STRAINS},
    **{c: NONE for c in _DIMENSIONLESS}, **{c: DEG for c in _ANGLES}, **{c: TEXT for c in _TEXT},
    "time": "s", "seconds": "s", "T_g": "1/s",
    # the comparison table (long format): each row's value and difference are in the unit its ``unit`` column names
    "value": "the row's unit", "difference": "the row's unit",
}


def units_of(*column_lists, extra: dict | None = None) -> dict:
    """{column: unit} for the columns of the given tables (in order, each once; ``extra``: units of columns this
    mapping cannot know, such as sweep keys). Columns without a known unit are left out (a test keeps that set
    empty)."""
    known = dict(UNITS, **(extra or {}))
    out = {}
    for cols in column_lists:
        for c in cols:
            if c in known and c not in out:
                out[c] = known[c]
    return out


def unknown(columns, extra: dict | None = None) -> list[str]:
    """The columns that have no unit here (for the test that keeps this list empty)."""
    known = set(UNITS) | set(extra or ())
    return [c for c in columns if c not in known]


def key_unit(test, key: str) -> str:
    """The unit of a sweep key: an option's from its declaration, a parameter's (``hs``, ``vw.hs``) from the model's
    parameter declaration (the unit ``gshlab materials`` shows); "" if there is none."""
    from ..models.registry import MODELS

    name = key.replace("-", "_")
    for o in test.inputs:
        if name == o.name or name in o.aliases or name in o.parts:
            return "" if o.type in ("str", "bool", "choice", "models", "effects") else (o.unit or NONE)
    model, _, pname = key.rpartition(".")
    for m, cls in MODELS.items():
        if model and m != model.split("+")[0]:
            continue
        par = next((p for p in cls.parameters if p.name == pname), None)
        if par is not None:
            return par.unit or NONE
    return ""


# ---------------------------------------------------------------------------------------------- printed
def shown(column: str, unit: str | None = None) -> tuple[float, str]:
    """(factor, unit) of a column as printed: strains in %, stiffnesses in MPa, the rest as written."""
    if column in STRAINS:
        return 100.0, "%"
    if column in STIFFNESSES:
        return 1e-3, "MPa"
    unit = UNITS.get(column, "") if unit is None else unit
    return 1.0, {"deg": "°", "-": ""}.get(unit, unit)


def printed_table(df, columns=None) -> str:
    """A table as printed on the terminal: ``name [unit]`` headers, strains in %, stiffnesses in MPa, 5 digits."""
    cols = list(df.columns if columns is None else columns)
    out = {}
    for c in cols:
        f, unit = shown(c)
        head = f"{c} [{unit}]" if unit else c
        out[head] = df[c] * f if f != 1.0 and df[c].dtype.kind in "fi" else df[c]
    import pandas as pd

    return pd.DataFrame(out).to_string(index=False, float_format=lambda v: f"{v:.5g}")


def _number(x: float) -> str:
    return f"{x:.4g}"


#: the note of a small-strain stiffness of a model without one (gshlab.tests_lab.metrics.WITHOUT_SMALL_STRAIN)
WITHOUT = "without small-strain stiffness"


def _mark(note) -> str:
    """The mark a labelled value carries in a printed table: * for a small-strain stiffness of a model without one,
    † for a set calibrated at another density (the footnotes say which)."""
    note = note if isinstance(note, str) else ""
    return ("*" if WITHOUT in note else "") + ("†" if "calibrated" in note else "")


def comparison_cells(table) -> tuple[list, list, list]:
    """The comparison table (long format, :func:`gshlab.tests_lab.metrics.comparison`) side by side, as text:
    (header, rows, notes). A row per metric: its name, unit, each model's value, then per further model its
    difference to the first model ("—" where a model has no value; the notes say why)."""
    models = list(dict.fromkeys(table["model"]))
    first = models[0] if models else ""
    header = ["metric", "unit", *models, *(f"{m} − {first}" for m in models[1:])]
    rows = []
    for metric, g in table.groupby("metric", sort=False):
        f, unit = shown(metric, g["unit"].iloc[0])
        by = {r.model: r for r in g.itertuples()}
        cells = [metric, unit] + [_number(f * by[m].value) + _mark(getattr(by[m], "note", "")) if m in by else "—"
                                  for m in models]
        for m in models[1:]:
            if m not in by or by[m].reference == m:  # no value, or no model before it to differ from
                cells.append("—")
                continue
            d = f"{f * by[m].difference:+.3g}"
            cells.append(d if by[m].reference == first else f"{d} (to {by[m].reference})")
        rows.append(cells)
    notes = [("* " if WITHOUT in n else "† ") + n for n in table.attrs.get("notes", [])]
    for m, missing in table.attrs.get("left_out", {}).items():
        reasons: dict = {}
        for name, why in missing.items():
            reasons.setdefault(why, []).append(name)
        notes += [f"{m}: no {', '.join(names)} ({why})" for why, names in reasons.items()]
    return header, rows, notes


def printed_comparison(table) -> str:
    """The comparison table as printed after the summary lines."""
    header, rows, notes = comparison_cells(table)
    widths = [max(len(str(r[k])) for r in [header] + rows) for k in range(len(header))]
    lines = ["  ".join(str(c).ljust(w) if k < 2 else str(c).rjust(w) for k, (c, w) in enumerate(zip(r, widths)))
             for r in [header] + rows]
    return "\n".join(lines + notes)
