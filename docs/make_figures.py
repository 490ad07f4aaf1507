"""Regenerate the README figures and their captions: `python docs/make_figures.py [--out docs/figures] [--skip-bench]`.

Every README figure is what the command its caption names writes (`gshlab ... --plot`), run here in this process on
one sand and one start per figure. Its caption is made from that run's own outputs — the metadata (material, start,
the parameters each model ran with), the comparison table, the sweep summary — and the provenance of the material's
parameter sets (which GSH set ran), so every number a caption quotes is measured here. The script prints each
figure's numbers and caption and writes them to `captions.json` beside the figures; README.md must quote exactly
these captions (the script says whether it does; tests/test_readme_captions.py checks it and recomputes some).

CI runs this script into ci-artifacts/figures. The seed paper's Figs 1-8 come from benchmarks/seed_figures.py, the
work-precision diagram from `gshlab bench` (both called from here).
"""
from __future__ import annotations

import argparse
import contextlib
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SAND = "karlsruhe"  # every README figure runs this one material


# ---------------------------------------------------------------------------------------------- running gshlab
def gshlab(args: str, out: Path) -> None:
    """``gshlab ARGS`` in this process (the CLI itself), with ``{out}`` in ARGS standing for the folder ``out``."""
    from gshlab.cli import main

    argv = args.format(out=out).split()
    try:
        main(argv)
    except SystemExit as e:
        if e.code not in (0, None):
            raise RuntimeError(f"gshlab {' '.join(argv)} exited with {e.code}") from None


def provenance(material: str, model: str) -> str:
    """The first clause of a parameter set's source text in ``gshlab materials`` ("[pub] Wu (1992), dense
    Karlsruhe sand")."""
    from gshlab.materials import get_material

    text = get_material(material).source.get(model, "")
    cut = re.search(r" \((?!\d)|: |; |\. ", text)  # a parenthesis that is not a year ends it too
    return text[:cut.start()] if cut else text


def gsh_set(meta: dict, material: str) -> str:
    """Which GSH parameter set ran: its provenance and the fitted or derived transport coefficients (from the run's
    metadata, so a changed set changes the caption)."""
    p = meta["params"]["gsh"]
    values = ", ".join(f"{sym} = {p[k]:.4g}" for k, sym in (("alpha", "α"), ("lam", "λ"), ("lam1", "λ1"),
                                                             ("epsilon", "ε")))
    text = provenance(material, "gsh")
    text = text[0].lower() + text[1:] if text[:1].isupper() and text[1:2].islower() else text
    return f"{material}'s {text}: {values}" if "GSH set" in text else f"{material}'s GSH set, {text}: {values}"


def sand(material: str) -> str:
    """'Karlsruhe medium sand (material karlsruhe)'."""
    from gshlab.materials import get_material

    return f"{get_material(material).description} (material {material})"


def metric(table, name: str, model: str) -> float:
    row = table[(table.metric == name) & (table.model == model)]
    if not len(row):
        raise KeyError(f"{model} has no {name}")
    return float(row.value.iloc[0])


def start(meta: dict) -> dict:
    """The one start every model of a run shares (read off the runs; a figure of several starts is refused)."""
    starts = {json.dumps(r["start"], sort_keys=True) for r in meta["runs"]}
    if len(starts) != 1:
        raise RuntimeError(f"the models of {meta['command']} started from different states")
    return meta["runs"][0]["start"]


def stops(meta: dict) -> str:
    """Where runs stopped, or that none did."""
    s = meta.get("stopped")
    if not s:
        return "every model ran the whole path"
    every = [s] + s.get("others", [])
    return "; ".join(f"{x['model']} stopped at {x['reason']} (row {x['step']})" for x in every)


def compared(cmd: str, figure: str, out: Path, tmp: Path) -> tuple[dict, "pd.DataFrame"]:
    """Run ``gshlab compare ...`` drawing ``figure`` into ``out``; its run metadata and metrics table."""
    import pandas as pd

    stem = Path(figure).stem
    gshlab(f"{cmd} --plot {{out}}/{figure} --json {tmp}/{stem}.json --metrics {tmp}/{stem}.csv", out)
    return json.loads((tmp / f"{stem}.json").read_text()), pd.read_csv(tmp / f"{stem}.csv")


# ---------------------------------------------------------------------------------------------- the figures
def triaxial(out: Path, tmp: Path) -> dict:
    cmd = f"compare triaxial --model gsh,vw,kolymbas --material {SAND} --points 150"
    meta, m = compared(cmd, "triaxial_gsh_vw.png", out, tmp)
    st = start(meta)
    models = ("gsh", "vw", "kolymbas")
    n = {f"phi_peak {k}": f"{metric(m, 'phi_peak_deg', k):.1f}°" for k in models}
    n.update({f"eps_a_peak {k}": f"{100 * metric(m, 'eps_a_peak', k):.1f} %" for k in models})
    n.update({f"eps_v_end {k}": f"{100 * metric(m, 'eps_v_end', k):+.1f} %" for k in models})
    n.update({f"phi_limit_tc {k}": f"{metric(m, 'phi_limit_tc_deg', k):.1f}°" for k in models})
    n["e0"], n["p0"], n["stops"] = f"{st['e0']:g}", f"{st['p0']:g} kPa", stops(meta)
    n["axial strain"] = f"{100 * meta['options']['axial_strain']:g} %"
    runs = {r["model"]: r for r in meta["runs"]}
    for k in models:  # where a peak is a plateau or the end, the caption says so (the summary line's words)
        v = runs[k]["metrics"]
        n[f"eps_a_peak {k}"] += " (a plateau to the end)" if v["peak_plateau"] else (
            " (still rising at the end)" if v["peak_rising"] else "")
    bare = [k for k in models if m[m.model == k].note.str.contains("without small-strain stiffness").any()]
    n["without small-strain stiffness"] = ", ".join(bare)
    cal = runs["kolymbas"].get("calibrated_at") or {}
    n["kolymbas calibrated at"] = f"e = {cal['e']:g}" if cal else "–"
    caption = (
        f"`gshlab {cmd}`: drained triaxial compression of {sand(SAND)}, e0 = {n['e0']}, p0 = {n['p0']}, with GSH "
        f"({gsh_set(meta, SAND)}), vw ({provenance(SAND, 'vw')}) and the Kolymbas equation "
        f"({provenance(SAND, 'kolymbas')}"
        + (f", calibrated at one density: it describes that dense sand, e = {cal['e']:g}, from any e0" if cal else "")
        + f"). Peak friction angles φ_peak = {n['phi_peak gsh']} (gsh), "
        f"{n['phi_peak vw']} (vw) and {n['phi_peak kolymbas']} (kolymbas) at ε_a = {n['eps_a_peak gsh']}, "
        f"{n['eps_a_peak vw']} and {n['eps_a_peak kolymbas']}; ε_v at {n['axial strain']} = {n['eps_v_end gsh']}, "
        f"{n['eps_v_end vw']}, {n['eps_v_end kolymbas']} (compaction +). Dashed in the q–p panel: the first limit "
        f"surface each model's stress reaches in compression, against p at e0 (Mohr–Coulomb angle "
        f"{n['phi_limit_tc gsh']}, {n['phi_limit_tc vw']}, {n['phi_limit_tc kolymbas']} at p0); GSH's bends where its "
        f"flow surface comes inside the stability cone, and its compacting sample widens it as it goes (`gshlab "
        f"yield`); below, the comparison table of `--metrics`"
        + (f" (marked * there: the small-strain stiffness of {' and '.join(bare)}, models without any — no "
           f"intergranular strain)" if bare else "") + ".")
    return {"command": f"gshlab {cmd}", "numbers": n, "caption": caption}


def undrained(out: Path, tmp: Path) -> dict:
    cmd = f"compare triaxial --undrained --model gsh,vw --material {SAND} --p0 200 --axial-strain 0.05 --points 150"
    meta, m = compared(cmd, "undrained_gsh_vw.png", out, tmp)
    st = start(meta)
    n = {"e0": f"{st['e0']:g}", "p0": f"{st['p0']:g} kPa", "stops": stops(meta)}
    pt = []
    for k in ("gsh", "vw"):
        n[f"p_min {k}"] = f"{metric(m, 'p_min', k):.0f} kPa"
        n[f"u_max {k}"] = f"{metric(m, 'u_pore_max', k):.0f} kPa"
        try:
            n[f"q_pt {k}"] = f"{metric(m, 'q_pt', k):.0f} kPa"
            pt.append(f"at q = {n[f'q_pt {k}']} ({k})")
        except KeyError:
            n[f"q_pt {k}"] = "none"
            pt.append(f"none for {k}")
    caption = (
        f"`gshlab {cmd}`: undrained triaxial compression of {sand(SAND)}, e0 = {n['e0']}, p0 = {n['p0']}: GSH "
        f"({gsh_set(meta, SAND)}) and vw; {n['stops']}. p′ falls to {n['p_min gsh']} (gsh) and {n['p_min vw']} "
        f"(vw), the excess pore pressure peaks at {n['u_max gsh']} and {n['u_max vw']}; ○ marks the phase "
        f"transformation (p′ stops falling and rises): {', '.join(pt)}.")
    return {"command": f"gshlab {cmd}", "numbers": n, "caption": caption}


LIMIT_P = (50, 100, 150, 200, 300, 400, 600, 800)


def _span(values, fmt: str = ".0f", unit: str = "°") -> str:
    """'28°' or '20–32°' (the values' range, as printed; fmt ".1f" drops a trailing .0: '0–11.5°')."""
    def show(x):
        text = f"{x:{fmt}}"
        return text[:-2] if fmt == ".1f" and text.endswith(".0") else text

    lo, hi = show(min(values)), show(max(values))
    return f"{lo}{unit}" if lo == hi else f"{lo}–{hi}{unit}"


def _and(items) -> str:
    """'50', '50 and 100', '50, 100 and 150'."""
    items = list(items)
    return items[0] if len(items) == 1 else f"{', '.join(items[:-1])} and {items[-1]}"


def limit_surfaces(out: Path, tmp: Path) -> dict:
    cmd = f"yield --material {SAND} --p0 {','.join(str(p) for p in LIMIT_P)} --lode-angles 25"
    gshlab(f"{cmd} --plot {{out}}/limit_surfaces.png --csv {tmp}/y.csv --json {tmp}/y.json", out)
    import pandas as pd

    y, meta = pd.read_csv(tmp / "y.csv"), json.loads((tmp / "y.json").read_text())
    surf = {(m, s): y[(y.model == m) & (y.surface == s)] for m, s in (("gsh", "stability"), ("gsh", "flow"),
                                                                     ("vw", "bound"), ("kolymbas", "bound"))}
    tc = {k: g[g.lode_deg == 0].sort_values("p") for k, g in surf.items()}
    te = {k: g[g.lode_deg == 60].sort_values("p") for k, g in surf.items()}
    flow = tc[("gsh", "flow")]
    gone = [r for r in meta["surfaces"] if r["model"] == "gsh" and r["surface"] == "flow" and not r["rows"]]
    cone_first = [f"{r['p']:g}" for r in gone if "cone comes first" in r["note"]]
    past = [f"{r['p']:g}" for r in gone if "isotropic state already lies beyond" in r["note"]]
    if not (cone_first and past and len(flow) >= 2):
        raise RuntimeError(f"{cmd}: the caption expects the cone first at low p, the isotropic state past the flow "
                           f"surface at high p and flow rows between ({meta['surfaces']})")
    n = {"e": f"{y.e.iloc[0]:g}", "p": ", ".join(str(p) for p in LIMIT_P),
         "stability phi": f"{tc[('gsh', 'stability')].phi_mc_deg.iloc[0]:.2f}° / "
                          f"{te[('gsh', 'stability')].phi_mc_deg.iloc[0]:.1f}°",
         "stability flow angle max": f"{surf[('gsh', 'stability')].flow_angle_deg.abs().max():.1g}°",
         "cone first at": _and(cone_first), "past at": _and(past),
         "flow phi": " → ".join(f"{x:.1f}°" for x in flow.phi_mc_deg),
         "flow p": ", ".join(f"{x:g}" for x in flow.p),
         "flow angle": _span(surf[("gsh", "flow")].flow_angle_deg),
         "flow dilatancy": f"{flow.dilatancy.iloc[0]:.2f} at {flow.p.iloc[0]:g} kPa to {flow.dilatancy.iloc[-1]:.2f} "
                           f"at {flow.p.iloc[-1]:g} kPa",
         "vw phi": _span(tc[("vw", "bound")].phi_mc_deg, ".1f"),
         "vw flow angle": _span(surf[("vw", "bound")].flow_angle_deg),
         "vw dilatancy": _span(tc[("vw", "bound")].dilatancy, ".2f", ""),
         "kolymbas phi": f"{tc[('kolymbas', 'bound')].phi_mc_deg.iloc[0]:.1f}° / "
                         f"{te[('kolymbas', 'bound')].phi_mc_deg.iloc[0]:.1f}°",
         "kolymbas phi spread": f"{np.ptp(tc[('kolymbas', 'bound')].phi_mc_deg):.1g}°",
         "kolymbas flow angle": _span(surf[("kolymbas", "bound")].flow_angle_deg)}
    caption = (
        f"`gshlab {cmd}`: the limit surfaces of gsh, vw and kolymbas on {sand(SAND)}, e = {n['e']}, at p = {n['p']} "
        f"kPa; right, φ against p (● compression, ■ extension; open where another surface comes first). GSH has "
        f"two: its energy's **stability** cone (σ_s/P = √(2A/B), {n['stability phi']} in compression / extension at "
        f"every p) with **associated** elastic flow (angle to the normal ≤ {n['stability flow angle max']}), and its "
        f"stationary-T_g **flow** surface |H⁻¹Λ|_ε = 1, the counterpart of hypoplasticity's **bound** surface "
        f"|L⁻¹N| = 1: at {n['cone first at']} kPa it lies outside the cone (the cone comes first), above that it "
        f"shrinks as p grows, φ = {n['flow phi']} in compression at {n['flow p']} kPa, and at {n['past at']} kPa "
        f"even the isotropic state lies beyond it. Its flow is **non-associated** ({n['flow angle']} off the normal) "
        f"and compactive (dilatancy −dε_v/dε_q from {n['flow dilatancy']}). The bound surfaces hardly move "
        f"with p: vw {n['vw phi']} in compression (through f_d at fixed e), kolymbas {n['kolymbas phi']} at every p; "
        f"both flow non-associatively ({n['vw flow angle']} and {n['kolymbas flow angle']} off the normal), vw "
        f"slightly dilative in compression ({n['vw dilatancy']}).")
    return {"command": f"gshlab {cmd}", "numbers": n, "caption": caption}


def rates(out: Path, tmp: Path) -> dict:
    cmd = f"rates --model gsh,vw,kolymbas --material {SAND}"
    gshlab(f"{cmd} --plot {{out}}/rates.png --csv {tmp}/r.csv --json {tmp}/r.json", out)
    import pandas as pd

    r, meta = pd.read_csv(tmp / "r.csv"), json.loads((tmp / "r.json").read_text())
    by = {k: g for k, g in r.groupby("partner")}
    iso = r[r.q == 0]
    n = {"e": f"{r.e.iloc[0]:g}", "states": f"{len(meta['states'])}",
         "p range": f"{r.p.min():g}–{r.p.max():g} kPa"}
    for k, g in by.items():
        n[f"angle H L {k}"] = _span(g.angle_H_L_deg, ".1f")
        n[f"ratio H L {k}"] = _span(g.ratio_H_L, ".1f", "")
        n[f"angle Lambda N {k}"] = _span(g.angle_Lambda_N_deg, ".1f")
        n[f"norm Linv N {k}"] = _span(g.norm_Linv_N, ".2f", "")
    n["norm Hinv Lambda"] = _span(r.norm_Hinv_Lambda, ".2f", "")
    n["norm Hinv Lambda iso"] = " → ".join(f"{x:.2f}" for x in iso[iso.partner == "vw"].norm_Hinv_Lambda)
    n["p iso"] = ", ".join(f"{x:g}" for x in iso[iso.partner == "vw"].p)
    n["residual"] = f"{max(r.residual_homogeneity.max(), r.residual_decomposition.max()):.0e}"
    caption = (
        f"`gshlab {cmd}`: the two rate forms at {n['states']} matched states of {sand(SAND)}, p {n['p range']}, "
        f"e = {n['e']} (compression positive, Mandel): GSH at stationary T_g, σ̇ = H:D + Λ|D|_ε, against "
        f"hypoplasticity's σ̇ = L:D + N|D|. Each panel: the response envelopes of unit strain rates in the Rendulic "
        f"plane, each divided by its model's own stiffness (× the |D| term). As operators H and L are "
        f"{n['angle H L vw']} apart for vw and {n['angle H L kolymbas']} for kolymbas, GSH {n['ratio H L vw']} and "
        f"{n['ratio H L kolymbas']} times as stiff; Λ and N {n['angle Lambda N vw']} and "
        f"{n['angle Lambda N kolymbas']} apart; |H⁻¹Λ|_ε = "
        f"{n['norm Hinv Lambda']} (isotropic: {n['norm Hinv Lambda iso']} at {n['p iso']} kPa — it grows with p) "
        f"against |L⁻¹N| = {n['norm Linv N vw']} (vw) and {n['norm Linv N kolymbas']} (kolymbas). GSH's stress rate "
        f"from its kinetic equation is H:D + Λ|D|_ε and homogeneous of degree 1 to {n['residual']} "
        f"([docs/rates.md](docs/rates.md)).")
    return {"command": f"gshlab {cmd}", "numbers": n, "caption": caption}


def small_cycles(out: Path, tmp: Path) -> dict:
    cmd = f"compare cyclic --model vw,vw+igs,gsh --material {SAND} --amplitude 1e-4 --cycles 20"
    meta, m = compared(cmd, "small_cycles.png", out, tmp)
    st = start(meta)
    n = {"p0": f"{st['p0']:g} kPa", "e0": f"{st['e0']:g}", "stops": stops(meta)}
    for k in ("vw", "vw+igs", "gsh"):
        n[f"cycles {k}"] = f"{metric(m, 'cycles_done', k):.0f}"
        n[f"p_end {k}"] = f"{metric(m, 'p_end', k):.3g} kPa"
        n[f"drift {k}"] = f"{metric(m, 'dp_per_cycle', k):.2g} kPa"
    gsh_end = (f"and GSH ({gsh_set(meta, SAND)}) by {n['drift gsh']} per cycle (p = {n['p_end gsh']})")
    stopped = {x["model"]: x for x in ([meta["stopped"]] + meta["stopped"].get("others", []))} \
        if meta.get("stopped") else {}
    if set(stopped) - {"gsh"}:
        raise RuntimeError(f"{cmd}: {n['stops']} (the caption says vw and vw+igs ran every cycle)")
    if "gsh" in stopped:
        gsh_end = (f"and GSH ({gsh_set(meta, SAND)}) loses p′ at {n['drift gsh']} per cycle until, in cycle "
                   f"{n['cycles gsh']}, it reaches its energetic instability (`{stopped['gsh']['reason']}`, p = "
                   f"{n['p_end gsh']} where it stopped)")
        ran = "All 20 cycles ran for vw and vw+igs"
    else:
        ran = f"Every model ran all {n['cycles gsh']} cycles"
    caption = (
        f"The small-amplitude story, `gshlab {cmd}` (undrained, e0 = {n['e0']}, p0 = {n['p0']}): plain vw ratchets, "
        f"p falls to {n['p_end vw']} in {n['cycles vw']} cycles of ±1e-4 ({n['drift vw']} per cycle over the last "
        f"three); vw with intergranular strain drifts by {n['drift vw+igs']} per cycle (p = {n['p_end vw+igs']} after "
        f"{n['cycles vw+igs']}), {gsh_end}: seed-level GSH relaxes at a fixed rate per unit strain, its T_g = c|D| "
        f"following any amplitude. {ran}.")
    return {"command": f"gshlab {cmd}", "numbers": n, "caption": caption}


CSR = (0.05, 0.06, 0.08, 0.1, 0.12, 0.15, 0.2)
LOOSE = f"--undrained --cyclic --model vw+igs --material {SAND} --e0 0.85 --cycles 30"


def csr_n(out: Path, tmp: Path) -> dict:
    cmd = f"sweep dss {LOOSE} --grid csr={','.join(f'{c:g}' for c in CSR)}"
    gshlab(f"{cmd} --jobs 1 -q --plot {{out}}/dss_csr_n.png --summary {tmp}/s.csv --csv {tmp}/l.csv", out)
    import pandas as pd

    s, long = pd.read_csv(tmp / "s.csv").sort_values("csr"), pd.read_csv(tmp / "l.csv")
    first = long[long.step == 0]
    liq, dry = s[s.liquefied], s[~s.liquefied]
    n = {"K0": f"{(first.sig_h / first.sig_v).iloc[0]:.3g}", "sigma_v0": f"{first.sig_v.iloc[0]:g} kPa",
         "e0": f"{first.e.iloc[0]:g}",
         "N_liq": ", ".join(f"{int(x)}" for x in liq.N_liq), "csr liquefied": ", ".join(f"{x:g}" for x in liq.csr),
         "csr not liquefied": " and ".join(f"{x:g}" for x in dry.csr), "cycles": f"{int(s.cycles_done.max())}"}
    caption = (
        f"Direct simple shear, `gshlab {cmd}`: loose {sand(SAND)}, e0 = {n['e0']}, σ_v0 = {n['sigma_v0']}, "
        f"K0 = {n['K0']}, with vw and intergranular strain ({provenance(SAND, 'vw')}; {provenance(SAND, 'igs')}) "
        f"liquefies "
        f"(γ_DA ≥ 3.75 % or r_u ≥ 0.95) in {n['N_liq']} cycles at CSR = {n['csr liquefied']}"
        + (f" and not within {n['cycles']} cycles at CSR {n['csr not liquefied']} (open markers: never dropped)"
           if len(dry) else "")
        + ". Left: the double amplitude of γ per cycle of every point, coloured by its CSR. Simple shear spins the "
          "material (W_12 = γ̇/2), so the Jaumann terms are on here ([docs/dss.md](docs/dss.md)).")
    return {"command": f"gshlab {cmd}", "numbers": n, "caption": caption}


def more(out: Path, tmp: Path) -> dict:
    """The figures the README links without a caption of their own: the link texts say what ran."""
    mono = f"dss --model gsh,vw --material {SAND} --sigma-v 100 --gamma-max 0.2 --points 150"
    liq = f"dss {LOOSE} --csr 0.1"
    gshlab(f"{mono} --plot {{out}}/dss_gsh_vw.png --json {tmp}/d.json --csv {tmp}/d.csv", out)
    gshlab(f"{liq} --plot {{out}}/dss_liquefaction.png --json {tmp}/l.json", out)
    import pandas as pd

    d, lq, mono_df = (json.loads((tmp / "d.json").read_text()), json.loads((tmp / "l.json").read_text()),
                      pd.read_csv(tmp / "d.csv"))
    ends = [f"{s['model']} stops at {s['reason']}, γ = {100 * mono_df[mono_df.model == s['model']].gamma.iloc[-1]:.1f} %"
            for s in ([d["stopped"]] + d["stopped"].get("others", []) if d.get("stopped") else [])]
    n = {"N_liq": f"{lq['liquefaction'][0]['N_liq']}", "stops mono": "; ".join(ends) or "none stops"}
    caption = (
        f"More: [drained DSS of GSH and vw on {SAND}](docs/figures/dss_gsh_vw.png) (`gshlab {mono}`: "
        f"{n['stops mono']}), [one undrained "
        f"DSS liquefaction test](docs/figures/dss_liquefaction.png) (`gshlab {liq}`: liquefied in cycle "
        f"{n['N_liq']}) and the seed paper's Figs 1–8 "
        "redrawn from gshlab's GSH functions ([docs/figures/](docs/figures/), `python benchmarks/seed_figures.py`). "
        "All README figures and these captions are regenerated by `python docs/make_figures.py` (CI runs it too).")
    return {"command": f"gshlab {mono}; gshlab {liq}", "numbers": n, "caption": caption}


#: the report's figures shown in its thumbnail, in this order
REPORT_THUMBNAILS = ("pressure_scaling.png", "critical_state.png", "phi_peak.png", "undrained_paths.png", "yield.png",
                     "sensitivity.png")


def report(out: Path, tmp: Path) -> dict:
    """The one-page report: `gshlab report --quick` run here, and a thumbnail of six of its figures."""
    from PIL import Image

    cmd = f"report --material {SAND} --quick -q --out {tmp}/report"
    gshlab(cmd, out)
    rep = json.loads((tmp / "report" / "report.json").read_text())
    items = [i for s in rep["sections"] for i in s["items"]]
    figures = [i for i in items if i["kind"] == "figure"]
    tables = [i for i in items if i["kind"] == "table"]
    tiles = [Image.open(tmp / "report" / name).convert("RGB") for name in REPORT_THUMBNAILS]
    width, pad = 700, 12  # two figures a row, each at one width
    tiles = [t.resize((width, round(t.height * width / t.width)), Image.LANCZOS) for t in tiles]
    rows = [tiles[k:k + 2] for k in range(0, len(tiles), 2)]
    heights = [max(t.height for t in row) for row in rows]
    sheet = Image.new("RGB", (2 * width + 3 * pad, sum(heights) + (len(rows) + 1) * pad), "white")
    y = pad
    for row, h in zip(rows, heights):
        for k, t in enumerate(row):
            sheet.paste(t, (pad + k * (width + pad), y + (h - t.height) // 2))
        y += h + pad
    with open(out / "report.png", "wb") as fh:
        sheet.save(fh, format="PNG", optimize=True)
    n = {"figures": f"{len(figures)}", "tables": f"{len(tables)}", "numbers": f"{len(rep['numbers'])}",
         "commands": f"{len(rep['commands'])}", "sections": f"{len(rep['sections'])}"}
    shown = ", ".join(name.removesuffix(".png").replace("_", " ") for name in REPORT_THUMBNAILS)
    caption = (
        f"`gshlab report --material {SAND} --out {SAND}-report` runs the standard GSH-vs-hypoplasticity campaign on "
        f"one material and writes one self-contained page, `index.html` ([docs/report.md](docs/report.md)): here six "
        f"of the {n['figures']} figures of its quick campaign (`--quick`, as CI runs it: {shown}), which has "
        f"{n['sections']} sections, {n['tables']} tables and {n['commands']} commands; every figure names the "
        f"command that makes it, and `report.json` holds all {n['numbers']} numbers the page quotes, each with the "
        "command and metric it comes from.")
    return {"command": f"gshlab {cmd.replace(f'{tmp}/', '')}", "numbers": n, "caption": caption}


#: file -> how it is made; the captions of the README's "What it shows", in its order
FIGURES = {"triaxial_gsh_vw.png": triaxial, "undrained_gsh_vw.png": undrained, "limit_surfaces.png": limit_surfaces,
           "rates.png": rates, "small_cycles.png": small_cycles, "dss_csr_n.png": csr_n, "report.png": report,
           "more": more}


def _minus(text: str) -> str:
    """Negative numbers with a minus sign (−1.5), never a hyphen a Markdown line could start a list with."""
    return re.sub(r"(?<![\w\-.])-(?=\d)", "−", text)


def make(name: str, out: Path) -> dict:
    """Make one figure (and its caption) into ``out``."""
    with tempfile.TemporaryDirectory() as tmp, contextlib.redirect_stdout(sys.stderr):
        c = FIGURES[name](out, Path(tmp))
    return dict(c, numbers={k: _minus(v) for k, v in c["numbers"].items()}, caption=_minus(c["caption"]))


def _quoted(name: str, caption: str) -> str:
    return caption if name == "more" else f"*{caption}*"


def _words(text: str) -> str:
    return " ".join(text.split())


def stale(captions: dict, readme: str) -> list[str]:
    """The figures whose caption README.md does not quote exactly (as ``*caption*``, or the ``more`` paragraph;
    line breaks count as spaces)."""
    text = _words(readme)
    return [name for name, c in captions.items() if _words(_quoted(name, c["caption"])) not in text]


def write_readme(captions: dict, readme: str) -> str:
    """README.md with its captions replaced by these: the italic paragraph under each figure's image line, and the
    paragraph that starts with "More:"."""
    import textwrap

    for name, c in captions.items():
        text = textwrap.fill(_quoted(name, c["caption"]), 118, break_long_words=False, break_on_hyphens=False)
        if name == "more":
            readme = re.sub(r"^More: .*?(?=\n\n)", lambda _: text, readme, count=1, flags=re.M | re.S)
        else:
            pattern = r"(!\[[^\]]*\]\(docs/figures/" + re.escape(name) + r"\)\n\n)\*.*?\*(?=\n\n)"
            readme = re.sub(pattern, lambda m: m.group(1) + text, readme, count=1, flags=re.S)
    return readme


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures"), help="output folder")
    ap.add_argument("--skip-bench", action="store_true", help="do not rerun the quick benchmark")
    ap.add_argument("--only", action="append", choices=list(FIGURES), help="make only this figure (repeatable)")
    ap.add_argument("--readme", action="store_true", help="write the captions into README.md")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"figures -> {out}")
    path = out / "captions.json"
    captions = json.loads(path.read_text()) if path.exists() else {}
    for name in args.only or FIGURES:
        t0 = time.perf_counter()
        captions[name] = make(name, out)
        c = captions[name]
        print(f"\n{name}  ({time.perf_counter() - t0:.1f} s): {c['command']}")
        for k, v in c["numbers"].items():
            print(f"  {k} = {v}")
        print(f"  caption: {c['caption']}")
    path.write_text(json.dumps({k: captions[k] for k in FIGURES if k in captions}, indent=2, ensure_ascii=False)
                    + "\n")

    if not args.only:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, str(ROOT / "benchmarks" / "seed_figures.py"), "--out", str(out)], check=True)
        print(f"\nseed_fig1..8 (benchmarks/seed_figures.py)  ({time.perf_counter() - t0:.1f} s)")
        t0 = time.perf_counter()
        import gshlab as api
        from gshlab.plot import save

        cal = api.calibrate_campaign(str(ROOT / "docs" / "examples" / "calibration" / "campaign.toml"))
        save(cal.figure(), out / "calibration_example.png")
        print(f"calibration_example.png (docs/calibration.md)  ({time.perf_counter() - t0:.1f} s)")
    if not args.skip_bench:
        t0 = time.perf_counter()
        code = subprocess.run([sys.executable, "-m", "gshlab", "bench", "--quick", "--plot",
                               str(out / "work_precision.png"), "--csv", str(out / "work_precision.csv")]).returncode
        print(f"work_precision.png (gshlab bench --quick)  ({time.perf_counter() - t0:.1f} s)" if code == 0 else
              "work_precision.png skipped (gshlab bench not available)")
        if code == 0:  # the numbers the README's caption of the diagram quotes
            import pandas as pd

            from gshlab.studies.bench import against_baselines

            rows = pd.DataFrame(against_baselines(pd.read_csv(out / "work_precision.csv")))
            for (scene, base), g in rows[rows.scene.str.startswith("stiff")].groupby(["scene", "baseline"]):
                print(f"  {scene}: at every error {base} reaches, the cheapest engine run reaching it is "
                      f"{g.ratio.min():.0f}–{g.ratio.max():.0f}× cheaper ({', '.join(sorted(set(g.engine)))})")
    readme = (ROOT / "README.md").read_text()
    if args.readme:
        readme = write_readme(captions, readme)
        (ROOT / "README.md").write_text(readme)
    old = stale(captions, readme)
    print("\nREADME.md quotes every caption above" if not old else
          f"\nREADME.md is STALE for {', '.join(old)}: rerun with --readme (or paste the captions printed above)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
