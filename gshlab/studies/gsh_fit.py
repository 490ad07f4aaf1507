"""GSH's vw-fitted parameter sets, made by the one calibration of gshlab (PHYSICS §G7, docs/materials.md).

No published values of GSH's transport coefficients exist for the vw sands, so besides the seed-elastic set (the
seed's A0, ξ; transport coefficients from K0 and φ_c, :func:`gshlab.models.gsh_steady.derive_transport_defaults`)
gshlab offers one fitted to the sand's vw drained triaxial curve: q(ε_a) and ε_v(ε_a) at p0 = 100 kPa and the
material's e0, to 20 % axial strain, 80 points, fitted with :func:`gshlab.calibrate` (residuals scaled by each
column's measured span, PHYSICS §G5 for what a material point can observe). Free: α, λ, λ1; everything else is the
seed-elastic set's (ε = 1/3 as well: with it free the fit drives it to 0 without changing the misfit).

What each GSH set reproduces next to vw on the same sand at the same e0 is measured by :func:`reproduction` (the
table of ``gshlab materials NAME`` and docs/materials.md).

``python -m gshlab.studies.gsh_fit [MATERIAL ...]`` refits and prints the values stored in
``gshlab.materials.FITTED_TO_VW``; ``python -m gshlab.studies.gsh_fit --seed [MATERIAL ...]`` derives again the
seed-elastic sets' λ, λ1 stored in ``gshlab.materials.SEED_ELASTIC`` (:func:`derive_seed_elastic`);
``python -m gshlab.studies.gsh_fit --markdown [MATERIAL ...]`` prints the reproduction tables of docs/materials.md.
"""
from __future__ import annotations

import contextlib
import io
import itertools
import math
import sys
import time

import numpy as np

FIT = ("alpha", "lam", "lam1")
#: φ_c of the seed-elastic sets without a vw set (ham-river, ballotini): the seed's "Coulomb yield angle of around
#: 28°" of Ham River sand (assumed for ballotini)
HAM_RIVER_PHI_C = 28.0
FIT_POINTS = 80
#: α stays below 0.95 (beyond it the response is softer than anything the vw curves ask for)
BOUNDS = {"alpha": (0.0, 0.95)}
#: start values (α, λ, λ1/λ): the misfit has several local minima
STARTS = tuple(itertools.product((0.5, 0.85), (50.0, 500.0), (0.01, 0.2)))
MAX_EVALS = 200


def vw_reference(material: str):
    """The curve the GSH sets are fitted to: vw drained triaxial compression of ``material`` (its e0, p0 = 100 kPa,
    to 20 %, 80 points)."""
    from .. import api

    return api.triaxial(model="vw", material=material, drained=True, compression=True, p0=100.0,
                        axial_strain=0.2, points=FIT_POINTS)


def misfit(material: str, params: dict | None = None, reference=None) -> float:
    """The fit's rms (calibrate's ``rms_scaled``: residuals of q and ε_v scaled by their measured span) of GSH with
    ``material``'s parameters, updated by ``params``, against ``reference`` (default: :func:`vw_reference`)."""
    from .calibrate import calibrate

    reference = vw_reference(material) if reference is None else reference
    # calibrate's misfit at its start values, the search cut to one step; lam is fitted because it lies on no bound
    # (calibrate moves a start value on a bound inside, as alpha = 0 would be)
    cal = calibrate(reference, model="gsh", fit=["lam"], material=material, params=dict(params or {}), max_evals=1,
                    starts=1)
    return float(cal.report["quality"]["rms_scaled_initial"])


def fit_to_vw(material: str, starts=STARTS) -> dict:
    """Fit α, λ, λ1 of GSH to vw's drained triaxial curve of ``material`` from each start (α, λ, λ1/λ); the best.

    Returns {"params": {alpha, lam, lam1}, "rms": ..., "simulations": ...}."""
    from ..errors import InputError
    from .calibrate import calibrate

    reference = vw_reference(material)
    best, simulations = None, 0
    for alpha, lam, ratio in starts:
        try:
            cal = calibrate(reference, model="gsh", fit=list(FIT), material=material, bounds=BOUNDS,
                            params={"alpha": alpha, "lam": lam, "lam1": ratio * lam}, max_evals=MAX_EVALS,
                            starts=1)  # its own starts: least squares from each
        except InputError:  # a start these parameters cannot run from
            continue
        simulations += cal.report["optimizer"]["model_runs"]
        if best is None or cal.report["quality"]["rms_scaled"] < best.report["quality"]["rms_scaled"]:
            best = cal
    if best is None:
        raise InputError(f"GSH could not be fitted to the vw curve of {material!r} from any start")
    return {"params": dict(best.values), "rms": float(best.report["quality"]["rms_scaled"]),
            "simulations": simulations}


# ---------------------------------------------------------------------------------------------- seed-elastic λc
#: the drained triaxial compression the seed-elastic sets' λc is derived with: from p0 = 100 kPa at the material's
#: e0, with the effects a lab run has (the scene's: density and convective terms on), φ read at ε_a = 20 %; a run
#: that stops before SEED_REACH counts as too strong (its stress ratio met GSH's flow surface)
SEED_AT = 0.2
SEED_REACH = 0.25


def seed_run(material: str, lam: float, lam1: float):
    """The drained triaxial run of the seed-elastic derivation with λ, λ1 (to SEED_REACH, a row at SEED_AT):
    (φ at SEED_AT in degrees, or inf where the run stopped before SEED_REACH; the table)."""
    from .. import api
    from ..tests_lab.common import audit_disabled

    with contextlib.redirect_stderr(io.StringIO()), audit_disabled():
        df = api.triaxial(model="gsh", material=material, drained=True, compression=True, p0=100.0,
                          axial_strain=SEED_REACH, points=125, params={"lam": lam, "lam1": lam1})
    if df.attrs["gshlab"].get("stopped"):
        return float("inf"), df
    k = int(round(SEED_AT / SEED_REACH * (len(df) - 1)))
    eta = float(df.eta.iloc[k])
    return math.degrees(math.asin(3.0 * eta / (6.0 + eta))), df


def derive_seed_elastic(material: str) -> dict:
    """λ, λ1 of a seed-elastic set (PHYSICS §G7): the closed form of
    :func:`gshlab.models.gsh_steady.derive_transport_defaults` (λ1/λ from Jaky's K0; λc from the steady state of
    drained triaxial compression at σ_r = 100 kPa, e = e0 with q/p = M(φ_c), density law frozen), checked with the
    effects a lab run has: where :func:`seed_run` with it stops before ε_a = 25 % (its stress ratio, climbing as the
    sand compacts, or already φ_c itself, meets GSH's flow surface), λc is raised to the smallest value with which
    the run goes on to 25 % (``raised``; λ1 with it, λ1/λ kept). Returns {"lam", "lam1" (4 digits; a raised λ rounded
    up), "phi_at" (φ at ε_a = 20 % with them), "raised", "closed" (the closed form's λ), "phi_c", "runs"}."""
    from ..materials import get_material
    from ..models.gsh_steady import derive_transport_defaults

    m = get_material(material.removesuffix("-gshfit"))
    phi_c = m.params["vw"]["phi_c"] if "vw" in m.params else HAM_RIVER_PHI_C
    g = m.params["gsh"]
    closed = derive_transport_defaults(phi_c, xi=g["xi"], A0=g["A0"], e0=m.e0)
    q_r = closed.q_r
    runs = 0

    def reaches(lam):
        nonlocal runs
        runs += 1
        return math.isfinite(seed_run(m.name, lam, q_r * lam)[0])

    lam = closed.params["lam"]
    raised = not reaches(lam)
    if raised:
        lo, hi = lam, 2.5 * lam
        if not reaches(hi):
            raise ValueError(f"{material}: no lam up to {hi:.4g} lets the drained triaxial reach 25 %")
        while hi / lo - 1.0 > 1e-6:
            mid = math.sqrt(lo * hi)
            lo, hi = (lo, mid) if reaches(mid) else (mid, hi)
        unit = 10 ** (math.floor(math.log10(hi)) - 3)
        lam = math.ceil(hi / unit) * unit  # 4 digits, up: the rounded value still reaches 25 %
    lam, lam1 = float(f"{lam:.4g}"), float(f"{q_r * lam:.4g}")
    return {"lam": lam, "lam1": lam1, "phi_at": seed_run(m.name, lam, lam1)[0], "raised": raised,
            "closed": closed.params["lam"], "phi_c": phi_c, "runs": runs}


# ---------------------------------------------------------------------------------------------- reproduction
#: the measurements of the reproduction table: moduli at an isotropic p (kPa); oedometric loading from the
#: oedometer's default start (σ_a, σ_r) = (100, 50) kPa to 1 MPa in 50 kPa steps, K0 read at σ_a = 400 kPa and e at
#: 1 MPa; drained triaxial compression from p0 = 100 kPa to 20 % in 0.2 % steps, φ from η = q/p at the peak and at
#: the end (PHYSICS §0), ε_v at the end
MODULI_P = 100.0
OEDOMETER = {"sigma0": (100.0, 50.0), "sigma_max": 1000.0, "points": 18}
K0_AT = 400.0
TRIAXIAL = {"drained": True, "compression": True, "p0": 100.0, "axial_strain": 0.2, "points": 100}
#: and the tests a set may stop early in: undrained triaxial compression from p0 = 100 kPa to 5 % (the scene's
#: standard test), drained simple shear from σ_v = 100 kPa to γ = 20 %
UNDRAINED = {"drained": False, "compression": True, "p0": 100.0, "axial_strain": 0.05, "points": 50}
SIMPLE_SHEAR = {"drained": True, "sigma_v": 100.0, "gamma_max": 0.2, "points": 100}


def _measure(model: str, material: str, e0: float, voids, reference) -> dict:
    """One row of the reproduction table (moduli in MPa, strains as fractions); ``voids``: the sand's range."""
    from .. import api

    kw = {"model": model, "material": material, "e0": e0}
    mod = api.moduli(sigma_v=MODULI_P, sigma_h=MODULI_P, **kw)
    oed = api.oedometer(**OEDOMETER, **kw)
    tx = api.triaxial(**TRIAXIAL, **kw)
    numbers = tx.attrs["gshlab"]["runs"][0]["metrics"]  # located on the run's solution
    und = api.triaxial(**UNDRAINED, **kw)
    dss = api.dss(**SIMPLE_SHEAR, **kw)

    def stop(df, column):
        s = df.attrs["gshlab"].get("stopped")
        return (s["reason"], float(abs(df[column].iloc[-1]))) if s else None
    stopped = tx.attrs["gshlab"].get("stopped")
    loaded = oed.sig_a.iloc[-1] >= OEDOMETER["sigma_max"] * (1.0 - 1e-6)  # to the tolerance of the stress control
    left = voids.departure(tx.e, tx.p) if voids else None
    return {"model": model, "material": material,
            "G0_MPa": float(mod.G_vh.iloc[0]) / 1000.0, "E_v_MPa": float(mod.E_v.iloc[0]) / 1000.0,
            "K0": float(np.interp(K0_AT, oed.sig_a, oed.K0)) if oed.sig_a.iloc[-1] >= K0_AT else None,
            "phi_peak_deg": numbers["phi_peak_deg"], "phi_end_deg": numbers["phi_end_deg"],
            "eps_a_end": float(tx.eps_a.iloc[-1]), "eps_v_end": float(tx.eps_v.iloc[-1]),
            "stopped": stopped["reason"] if stopped else None,
            "triaxial_leaves": voids.names[left[1]] if left else None,
            "low_name": voids.names[0] if voids else None,
            "e_1MPa": float(oed.e.iloc[-1]) if loaded else None,
            "e_low_1MPa": float(voids.at(oed.p.iloc[-1])[0]) if loaded and voids else None,
            "rms": misfit(material, reference=reference) if model == "gsh" and reference is not None else None,
            "undrained_stop": stop(und, "eps_a"), "dss_stop": stop(dss, "gamma")}


def reproduction(name: str) -> dict:
    """What the GSH sets of material ``name``'s sand reproduce, next to vw (and vw+igs) at the same e0.

    Returns {"sand", "e0", "rows": [...], "seconds"}: one row per set — vw, vw+igs, GSH seed-elastic (the sand's
    name), GSH vw-fitted (NAME-gshfit) — with the small-strain G0 (G_vh) and E_v at p = 100 kPa (MPa), K0 at
    σ_a = 400 kPa, φ at the drained triaxial peak and end, ε_a and ε_v there, why it stopped (None: at 20 %) and
    which bound of the void-ratio range it crossed, e at σ_a = 1 MPa with the range's lower bound there, and the
    fit's rms against vw (GSH rows); and a Kuwano & Jardine row (their Ham River sand fits at this e0, PHYSICS §G4)
    with G0 and E_v only. For ham-river and ballotini: the one GSH set and the Kuwano & Jardine row. The numbers
    are computed on each call (1–2 s)."""
    from .. import jit
    from ..errors import InputError
    from ..materials import FITTED_SUFFIX, get_material
    from ..models.gsh import kuwano_jardine
    from ..tests_lab.common import audit_disabled

    sand = get_material(name.removesuffix(FITTED_SUFFIX))
    if "gsh" not in sand.params:
        raise InputError(f"material {name!r} carries no GSH set")
    e0 = float(sand.e0)
    t0 = time.perf_counter()
    sets = [("GSH seed-elastic", "gsh", sand.name)]
    if "vw" in sand.params:
        sets = [("vw", "vw", sand.name), ("vw+igs", "vw+igs", sand.name), *sets,
                ("GSH vw-fitted", "gsh", sand.name + FITTED_SUFFIX)]
    rows = []
    # the runs' warnings (the GSH sets leave the sand's void-ratio range in the oedometer) are not printed: the table
    # shows the void ratios instead. The kernel cache's notices are.
    with jit.messages_to(sys.stderr), contextlib.redirect_stderr(io.StringIO()), audit_disabled():
        reference = vw_reference(sand.name) if "vw" in sand.params else None
        for label, model, material in sets:
            rows.append({"set": label, **_measure(model, material, e0, sand.void_ratio_range, reference)})
    kj = kuwano_jardine(MODULI_P, MODULI_P, e0)
    rows.append({"set": "Kuwano & Jardine", "model": None, "material": "Ham River sand fits",
                 "G0_MPa": kj["G_vh"] / 1000.0, "E_v_MPa": kj["E_v"] / 1000.0})
    return {"sand": sand.name, "e0": e0, "rows": rows, "seconds": time.perf_counter() - t0}


#: the table's columns: heading, row key, format (None: formatted by _cell); "–" where a row has no value
_COLUMNS = (("set", "set", "{}"), ("material", "material", "{}"), ("G0 MPa", "G0_MPa", "{:.4g}"),
            ("E_v MPa", "E_v_MPa", "{:.4g}"), ("K0", "K0", "{:.3f}"), ("φ_peak °", "phi_peak_deg", "{:.1f}"),
            ("φ_end °", "phi_end_deg", "{:.1f}"), ("ε_a end %", "eps_a_end", None),
            ("ε_v end %", "eps_v_end", None), ("e at 1 MPa", "e_1MPa", None),
            ("undrained stops at ε_a %", "undrained_stop", None), ("DSS stops at γ %", "dss_stop", None),
            ("rms vs vw", "rms", "{:.4f}"))


def _cell(row: dict, key: str, fmt) -> str:
    v = row.get(key)
    if key in ("undrained_stop", "dss_stop") and row.get("model"):
        return "–" if v is None else f"{100 * v[1]:.3g} ({v[0]})"  # – : ran to the end
    if v is None:
        return "–"
    if key == "eps_a_end":
        return f"{100 * v:.3g}" + (f" ({row['stopped']})" if row["stopped"] else "")
    if key == "eps_v_end":
        left = row.get("triaxial_leaves")
        return f"{100 * v:+.2f}" + (f" (e beyond {left})" if left else "")
    if key == "e_1MPa":
        low = row.get("e_low_1MPa")
        return f"{v:.3f}" + (f" < {row['low_name']} {low:.3f}" if low is not None and v < low else "")
    return fmt.format(v)


def reproduction_table(table: dict, markdown: bool = False) -> str:
    """The rows of :func:`reproduction` as text (aligned columns) or as a markdown table."""
    head = [c[0] for c in _COLUMNS]
    body = [[_cell(r, key, fmt) for _, key, fmt in _COLUMNS] for r in table["rows"]]
    if markdown:
        return "\n".join("| " + " | ".join(r) + " |" for r in [head, ["---"] * len(head), *body])
    widths = [max(len(r[i]) for r in [head, *body]) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in [head, *body])


REPRODUCTION_NOTE = ("moduli at p = 100 kPa (G0 = G_vh); K0 = σ_r/σ_a at σ_a = 400 kPa of oedometric loading from "
                     "(100, 50) kPa; φ from q/p at the peak and at the end of drained triaxial compression from "
                     "p0 = 100 kPa to ε_a = 20 % (or the named limit where the run stopped), ε_v there; e at σ_a = "
                     "1 MPa of the oedometer, against the lower bound of the sand's void-ratio range where below; "
                     "undrained triaxial compression from p0 = 100 kPa to ε_a = 5 % and drained simple shear from σ_v = "
                     "100 kPa to γ = 20 %: where they stop early, with the named limit (– : they run to the end; "
                     "stability is GSH's energetic instability: at constant volume seed-level GSH reaches it, static "
                     "liquefaction, PHYSICS §G6, and in simple shear its steady state lies outside the cone); "
                     "rms: the fit's misfit against vw's drained triaxial curve (a run that stopped early meets the "
                     "rest of that curve with its last state)")


def main(argv=None) -> int:
    from ..errors import InputError

    try:
        return _main(argv)
    except InputError as e:
        print(f"Error: {e}", file=sys.stderr)
        return 2


def _main(argv=None) -> int:
    from ..materials import FITTED_TO_VW

    args = list(argv if argv is not None else sys.argv[1:])
    if args[:1] == ["--seed"]:
        from ..materials import SEED_ELASTIC

        for name in args[1:] or list(SEED_ELASTIC):
            d = derive_seed_elastic(name)
            print(f"{name}: lam={d['lam']:.4g}, lam1={d['lam1']:.4g}  phi at {100 * SEED_AT:g} % = {d['phi_at']:.4f} "
                  f"(phi_c {d['phi_c']:g}; closed form lam {d['closed']:.4g}"
                  f"{', raised: the smallest with which the run goes on to 25 %' if d['raised'] else ''};"
                  f" {d['runs']} runs)")
        return 0
    if args[:1] == ["--markdown"]:
        for name in args[1:] or [*FITTED_TO_VW, "ham-river", "ballotini"]:
            table = reproduction(name)
            print(f"**{table['sand']}** (e0 = {table['e0']:g})\n\n{reproduction_table(table, markdown=True)}\n")
        return 0
    names = args or list(FITTED_TO_VW)
    for name in names:
        out = fit_to_vw(name)
        vals = ", ".join(f"{k}={v:.4g}" for k, v in out["params"].items())
        print(f"{name}: {vals}  rms={out['rms']:.4f}  ({len(STARTS)} starts, {out['simulations']} simulations)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
