"""Text and JSON views of the built-in materials for ``gshlab materials``.

Naming one material that carries a GSH set adds the table of what its sand's GSH sets reproduce next to vw
(:func:`gshlab.studies.gsh_fit.reproduction`), computed on the spot: 1–2 s once the kernels are compiled.
"""
from __future__ import annotations

import json

from .materials import MATERIALS, get_material
from .errors import InputError
from .models.registry import MODELS

#: the text view's width: a source of 1,700 characters is a wrapped paragraph
WIDTH = 118


def _param_meta(model: str):
    cls = MODELS.get(model)
    if cls is None:  # e.g. the 'igs' block of vw materials
        cls = MODELS.get("vw")
    return {p.name: p for p in (cls.parameters if cls else ())}


def materials_table(name: str | None = None, model: str | None = None, as_json: bool = False) -> str:
    mats = [get_material(name)] if name else list(MATERIALS.values())
    if model is not None and model not in MODELS and model != "igs":
        raise InputError(f"unknown model {model!r} (known: {', '.join(MODELS)})")
    data = []
    for m in mats:
        entry = {"name": m.name, "description": m.description, "e0": m.e0, "models": {}}
        for mod, params in m.params.items():
            if model and mod != model and not (model == "vw" and mod == "igs"):
                continue
            meta = _param_meta(mod)
            entry["models"][mod] = {
                "source": m.source.get(mod, ""),
                "params": {k: {"value": v, "unit": getattr(meta.get(k), "unit", ""),
                               "description": getattr(meta.get(k), "description", ""),
                               "range": meta[k].range_text() if k in meta else None,
                               "range_reason": getattr(meta.get(k), "why", ""),
                               "provenance": m.source.get(f"{mod}.{k}", "")}
                           for k, v in params.items()},
            }
            if mod in m.calibrated_at:
                e_cal, why = m.calibrated_at[mod]
                entry["models"][mod]["calibrated_at"] = {"e": e_cal, "source": why}
        voids = m.void_ratio_range
        if voids is not None and entry["models"]:
            entry["void_ratio_range"] = {
                "source": voids.source,
                "params": {k: {"value": v, "unit": unit, "description": desc, "provenance": ""}
                           for k, (v, unit, desc) in voids.values().items()}}
        if entry["models"]:
            data.append(entry)
    if model and not data:
        raise InputError(f"no material carries parameters for model {model!r}")
    table = None
    if name and model in (None, "gsh") and "gsh" in mats[0].params:
        from .studies.gsh_fit import REPRODUCTION_NOTE, reproduction

        table = reproduction(name)
        data[0]["reproduction"] = {"note": REPRODUCTION_NOTE, **table}
    if as_json:
        return json.dumps(data, indent=2)
    import textwrap

    def wrapped(text: str, indent: str) -> list[str]:  # a long source reads as a paragraph, not one line
        return textwrap.wrap(text, WIDTH, initial_indent=indent, subsequent_indent=" " * 11,
                             break_on_hyphens=False, break_long_words=False)

    lines = []
    for entry in data:
        e0 = f"  (default e0 = {entry['e0']:g})" if entry["e0"] is not None else ""
        lines.append(f"{entry['name']}: {entry['description']}{e0}")
        blocks = list(entry["models"].items())
        if "void_ratio_range" in entry:
            blocks.append(("void-ratio range", entry["void_ratio_range"]))
        for mod, block in blocks:
            lines.extend(wrapped(block["source"], f"  [{mod}]  source: "))
            for k, p in block["params"].items():
                unit = "" if p["unit"] in ("", "-") else f" {p['unit']}"
                desc = f"  — {p['description']}" if p["description"] else ""
                prov = f"  [{p['provenance']}]" if p["provenance"] else ""
                rng = f"{'in ' + p['range'] if p.get('range') else '':<19}"
                lines.append(f"      {k:>8} = {p['value']:<12g}{unit:<7}{rng}{desc}{prov}")
            if "calibrated_at" in block:
                cal = block["calibrated_at"]
                lines.extend(wrapped(f"calibrated at e = {cal['e']:g}: {cal['source']}", "      "))
        lines.append("")
    if table is not None:
        from .studies.gsh_fit import reproduction_table

        lines.append(f"What the GSH sets of {table['sand']} reproduce, next to vw at the same e0 = {table['e0']:g} "
                     f"(computed now, {table['seconds']:.1f} s; docs/materials.md):")
        lines += ["  " + row for row in reproduction_table(table).splitlines()]
        lines.extend(wrapped(f"({REPRODUCTION_NOTE})", "  "))
    return "\n".join(lines).rstrip()


def ranges_markdown() -> str:
    """The range of every parameter of every registered model with its reason, as the Markdown tables of
    docs/parameters.md (a test holds the page to this)."""
    out = []
    for name, cls in MODELS.items():
        out += [f"### {name}", "", "| parameter | unit | range | meaning | why the range ends there |", "|---|---|---|---|---|"]
        for p in cls.parameters:
            unit = p.unit if p.unit not in ("", "-") else ""
            out.append(f"| `{p.name}` | {unit} | {p.range_text()} | {p.description} | {p.why} |")
        out.append("")
    return "\n".join(out).rstrip() + "\n"
