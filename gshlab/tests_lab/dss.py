"""Direct simple shear (DSS): monotonic or cyclic, drained at constant vertical stress or at constant volume.

Kinematics (docs/dss.md): vertical = axis 1, shear in the 1–2 plane, the top of the sample moving along axis 2 in
proportion to its height, u_2 = −γ x_1 with the engineering shear strain γ = 2ε_12 (compression positive, so
ε = −sym ∇u). The velocity gradient is L = −γ̇ e2⊗e1: stretching D_12 = γ̇/2 (the engine's ε̇_12) and spin
W_12 = (L_12 − L_21)/2 = +γ̇/2, which every segment carries as ``spin = (0, 0, γ̇/2)``.

Every segment drives γ at a known rate, so the spin is exact in all three kinds of test:

* monotonic: γ from 0 to ``gamma_max``;
* strain-controlled cycles: γ through 0 → +γ_a → −γ_a → 0;
* stress-controlled cycles (``tau_amplitude`` or ``csr``): τ through 0 → +τ_a → −τ_a → 0, driven by γ̇ with the
  reversals and the output points at stop conditions on τ (one segment per output level). For the rate-independent
  models this is the stress-controlled path itself; a sample that can no longer carry τ_a strains on until
  |γ| = ``gamma_max``, where the test ends (the named limit ``gamma_max``).

Drained: σ_11 held (σ_v), ε_22 = ε_33 = 0. Undrained (constant volume): ε_11 = ε_22 = ε_33 = 0, and the excess pore
pressure is u_pore = σ_v0 − σ_v (the total vertical stress stays at its start value).
"""
from __future__ import annotations

import math
from dataclasses import replace

from .cyclic import MAX_CYCLES, MAX_ROWS
from .options import (
    E0,
    MODEL_OPTIONS,
    OUTPUT_OPTIONS,
    P0,
    POINTS,
    RATE,
    RUN_OPTIONS,
    STRESS_MAX,
    LabTest,
    Option,
    spelled,
    with_default,
)

#: output points along a stress-controlled branch while the sample strains towards |γ| = gamma_max without reaching
#: its τ level (they are spaced 2 gamma_max / RUNAWAY_POINTS apart in γ)
RUNAWAY_POINTS = 50
AMPLITUDES = ("gamma_amplitude", "tau_amplitude", "csr")

OPTIONS = (
    with_default(MODEL_OPTIONS[0], ("gsh", "vw")), *MODEL_OPTIONS[1:],
    Option("sigma_v", "float", 100.0, "start vertical effective stress σ_v0 (axis 1)", unit="kPa", low=0.0,
           low_open=True, high=STRESS_MAX),
    Option("k0", "float", None, "start σ_h/σ_v (default: 1 − sin φ, φ = φ_c of the first model that has one, else "
           "the Mohr-Coulomb angle of the first model's limit surface in triaxial compression)", unit="-", low=0.0,
           low_open=True, high=5.0),
    with_default(P0, None, help="isotropic start σ_v = σ_h = p0 (K0 = 1) instead of --sigma-v and --k0"),
    E0,
    Option("drained", "bool", True, "drained: σ_v constant, lateral strains zero; undrained: constant volume (all "
           "normal strains zero), with u_pore", flag="--drained/--undrained"),
    Option("cyclic", "bool", False, "cycles (with --gamma-amplitude, --tau-amplitude or --csr) instead of monotonic "
           "shear to --gamma-max", flag="--cyclic"),
    Option("gamma_max", "float", 0.2, "largest engineering shear strain γ = 2ε_12: monotonic shear goes to it, "
           "stress-controlled cycles end there", unit="-", low=0.0, low_open=True, high=1.0),
    Option("gamma_amplitude", "float", None, "strain-controlled cycles: γ amplitude", unit="-", low=0.0,
           low_open=True, high=0.2),
    Option("tau_amplitude", "float", None, "stress-controlled cycles: τ = σ_12 amplitude", unit="kPa", low=0.0,
           low_open=True, high=STRESS_MAX),
    Option("csr", "float", None, "stress-controlled cycles: cyclic stress ratio τ_amplitude/σ_v0", unit="-",
           low=0.0, low_open=True, high=2.0),
    Option("cycles", "int", 10, "number of cycles (--cyclic)", low=1, high=MAX_CYCLES),
    with_default(POINTS, 100, help="output points of monotonic shear"),
    Option("points_per_cycle", "int", 40, "output points per cycle (four quarters; stress control: at equal τ "
           "steps)", low=4, high=100_000),
    with_default(RATE, 1e-5, help="shear strain rate γ̇ (stress-controlled cycles too: they are driven by γ̇)"),
    *RUN_OPTIONS, *OUTPUT_OPTIONS,
    Option("table", "path", None, "write the per-cycle metrics here (CSV, - = stdout)", metavar="PATH",
           output=True),
)


# ---------------------------------------------------------------------------------------------- options
def control_of(values: dict) -> str:
    """'monotonic', 'strain' (γ amplitude) or 'stress' (τ amplitude or CSR)."""
    if not values["cyclic"]:
        return "monotonic"
    return "strain" if values["gamma_amplitude"] is not None else "stress"


def start_vertical(values: dict) -> float:
    return float(values["p0"] if values["p0"] is not None else values["sigma_v"])


def tau_amplitude(values: dict) -> float:
    """τ_a of stress-controlled cycles, kPa (from --tau-amplitude or --csr × σ_v0)."""
    if values["tau_amplitude"] is not None:
        return float(values["tau_amplitude"])
    return float(values["csr"]) * start_vertical(values)


def _check(values: dict) -> None:
    from ..errors import InputError

    src, given = values["_source"], values["_given"]

    def name(n):
        return spelled(n, src)

    if "p0" in given and "k0" in given:
        raise InputError(f"{name('p0')} is an isotropic start (K0 = 1): give {name('k0')} with {name('sigma_v')} "
                         "instead")
    amplitudes = [a for a in AMPLITUDES if a in given]
    if not values["cyclic"]:
        for n in (*AMPLITUDES, "cycles", "points_per_cycle"):
            if n in given:
                raise InputError(f"{name(n)} applies to {name('cyclic')} tests (monotonic shear goes to "
                                 f"{name('gamma_max')})")
        return
    if not amplitudes:
        raise InputError(f"{name('cyclic')} needs {name('gamma_amplitude')}, {name('tau_amplitude')} or "
                         f"{name('csr')}")
    if len(amplitudes) > 1:
        raise InputError(f"{' and '.join(name(a) for a in amplitudes)} both set the cycles' amplitude: give one")
    if "points" in given:
        raise InputError(f"{name('points')} applies to monotonic shear; cycles take {name('points_per_cycle')}")
    if amplitudes[0] == "gamma_amplitude" and "gamma_max" in given:
        raise InputError(f"{name('gamma_max')} ends monotonic and stress-controlled tests; strain-controlled cycles "
                         f"stay within {name('gamma_amplitude')}")
    if control_of(values) == "stress" and tau_amplitude(values) > STRESS_MAX:
        raise InputError(f"τ amplitude {tau_amplitude(values):g} kPa is beyond {STRESS_MAX:g} kPa")
    rows = values["cycles"] * values["points_per_cycle"]
    if rows > MAX_ROWS:
        raise InputError(f"{values['cycles']} cycles of {values['points_per_cycle']} points are {rows} output rows, "
                         f"more than the cap of {MAX_ROWS}: fewer points per cycle or fewer cycles")


# ---------------------------------------------------------------------------------------------- paths
def _sides(drained: bool) -> list:
    """The five constraints beside the shear: σ_11 held (drained) or ε_11 = 0 (undrained), ε_22 = ε_33 = 0; ε_23 and
    ε_13 are held by the path's completion rule."""
    from ..engine.path import Control

    return [Control("sig_a", "hold") if drained else Control("eps_a", "hold"), Control("eps_r", "hold")]


def _spin(gamma_rate: float) -> tuple[float, float, float]:
    """(w23, w13, w12) of simple shear at the shear strain rate γ̇ (module docstring): W_12 = γ̇/2."""
    return (0.0, 0.0, 0.5 * gamma_rate)


def _strain_segment(drained: bool, dgamma: float, rate: float, points: int, name: str):
    """γ changes by dgamma at |γ̇| = rate."""
    from ..engine.path import Control, Segment

    return Segment(_sides(drained) + [Control("eps_12", "by", 0.5 * dgamma)], duration=abs(dgamma) / rate,
                   points=points, spin=_spin(math.copysign(rate, dgamma)), name=name)


def _stress_segment(drained: bool, tau_from: float, tau_to: float, rate: float, gamma_max: float, name: str):
    """γ driven at ±rate until τ reaches tau_to, or |γ| reaches gamma_max (the test's end, see :func:`run`)."""
    from ..engine.path import Control, Segment, Stop

    up = tau_to > tau_from
    gamma_rate = rate if up else -rate
    return Segment(_sides(drained) + [Control("eps_12", "rate", 0.5 * gamma_rate)], duration=2.0 * gamma_max / rate,
                   points=RUNAWAY_POINTS, stops=[Stop("sig_12", ">=" if up else "<=", float(tau_to)),
                                                 Stop("abs_eps_12", ">=", 0.5 * float(gamma_max))],
                   spin=_spin(gamma_rate), name=name)


def monotonic_path(drained=True, gamma_max=0.2, points=100, rate=RATE.default):
    """Shear from γ = 0 to gamma_max in one segment (its numbers, the stiffness at small strain included, are located
    on the run's solution: gshlab.tests_lab.metrics)."""
    from ..engine.path import Path

    kind = f"{'drained' if drained else 'undrained'} simple shear"
    return Path([_strain_segment(drained, float(gamma_max), rate, int(points), kind)], name=kind)


def strain_cycles_path(drained=False, amplitude=1e-3, cycles=10, points_per_cycle=40, rate=RATE.default):
    """γ cycles 0 → +γ_a → −γ_a → 0; every reversal is a segment boundary."""
    from ..engine.path import Path, repeat

    n = max(1, int(points_per_cycle) // 4)
    a = float(amplitude)
    block = [_strain_segment(drained, a, rate, n, "shearing to +gamma_amplitude"),
             _strain_segment(drained, -2.0 * a, rate, 2 * n, "shearing to -gamma_amplitude"),
             _strain_segment(drained, a, rate, n, "shearing back to gamma = 0")]
    return Path(repeat(block, int(cycles)), name=f"{'drained' if drained else 'undrained'} strain-controlled DSS "
                                                  "cycles")


def stress_cycles_path(drained=False, tau_amplitude=10.0, cycles=10, points_per_cycle=40, rate=RATE.default,
                       gamma_max=0.2):
    """τ cycles 0 → +τ_a → −τ_a → 0 in equal steps of τ_a/(points_per_cycle/4), one segment per step."""
    from ..engine.path import Path, repeat

    n = max(1, int(points_per_cycle) // 4)
    ta = float(tau_amplitude)
    quarters = (("shearing to +tau_amplitude", 0.0, ta, n), ("shearing to -tau_amplitude", ta, -ta, 2 * n),
                ("shearing back to tau = 0", -ta, 0.0, n))
    block = []
    for name, a, b, steps in quarters:
        levels = [a + (b - a) * j / steps for j in range(steps + 1)]
        block += [_stress_segment(drained, lo, hi, rate, gamma_max, name) for lo, hi in zip(levels, levels[1:])]
    return Path(repeat(block, int(cycles)), name=f"{'drained' if drained else 'undrained'} stress-controlled DSS "
                                                  "cycles")


def dss_path(values: dict):
    control = control_of(values)
    if control == "monotonic":
        return monotonic_path(values["drained"], values["gamma_max"], values["points"], values["rate"])
    if control == "strain":
        return strain_cycles_path(values["drained"], values["gamma_amplitude"], values["cycles"],
                                  values["points_per_cycle"], values["rate"])
    return stress_cycles_path(values["drained"], tau_amplitude(values), values["cycles"], values["points_per_cycle"],
                              values["rate"], values["gamma_max"])


def scene_of(values: dict) -> str:
    if values["cyclic"]:
        return "dss-cyclic"
    return "dss-drained" if values["drained"] else "dss-undrained"


# ---------------------------------------------------------------------------------------------- the start
def default_k0(models, sigma_v: float, e_of) -> tuple[float, str]:
    """K0 = 1 − sin φ: φ_c of the first model with that parameter, else the Mohr-Coulomb angle of the first model's
    limit surface in triaxial compression (GSH: its Coulomb cone, 33.25° at ξ = 5/3, PHYSICS §G3; kolymbas: its bound
    surface, §H1). ``e_of(model)``: the model's start void ratio. Returns (K0, how it was found)."""
    import numpy as np

    from ..errors import InputError

    for m in models:
        if "phi_c" in m.params:
            phi = float(m.params["phi_c"])
            return 1.0 - math.sin(math.radians(phi)), f"1 - sin(phi_c) of {m.label}, phi_c = {phi:g} deg"
    for m in models:
        try:
            phi = float(np.atleast_1d(m.limit_surface(sigma_v, np.array([0.0]), e_of(m))["phi_mc_deg"])[0])
        except InputError:
            continue
        return 1.0 - math.sin(math.radians(phi)), (f"1 - sin(phi) of {m.label}, phi = {phi:.4g} deg: the "
                                                   "Mohr-Coulomb angle of its limit surface in triaxial compression")
    raise InputError("no model of the run has a friction angle (phi_c or a limit surface) for the default K0 = "
                     "1 - sin(phi): give --k0")


def start_stresses(values: dict, scene: str) -> tuple[float, float, str]:
    """(σ_v0, σ_h0, how K0 was chosen) of the run: --p0 isotropic, else --sigma-v with --k0 or its default."""
    from .common import build_models, default_e0

    sv = start_vertical(values)
    if values["p0"] is not None:
        return sv, sv, "isotropic start (--p0)"
    if values["k0"] is not None:
        return sv, float(values["k0"]) * sv, "given"
    models, material = build_models(values, scene)

    def e_of(m):
        return default_e0(m.label, material) if values["e0"] is None else float(values["e0"])

    k0, how = default_k0(models, sv, e_of)
    return sv, k0 * sv, how


# ---------------------------------------------------------------------------------------------- the run
def dss_columns(res, undrained: bool) -> dict:
    """tau = σ_12, gamma = 2ε_12, sig_v = σ_11, sig_h = (σ_22 + σ_33)/2, u_pore (undrained) and the full tensors
    (tensor shear components, compression positive)."""
    from ..tensor import SQRT2, tensor_columns

    sig, eps = res.stress, res.strain
    cols = {"tau": sig[:, 5] / SQRT2, "gamma": SQRT2 * eps[:, 5], "sig_v": sig[:, 0],
            "sig_h": 0.5 * (sig[:, 1] + sig[:, 2])}
    if undrained:
        cols["u_pore"] = sig[0, 0] - sig[:, 0]
    cols.update(tensor_columns(sig, eps))
    return cols


def _end_at_gamma_max(res, gamma_max: float):
    """A stress-controlled run whose sample reached |γ| = gamma_max: cut after that row (the segments left to run
    stop at their start) and name the limit."""
    import numpy as np

    from ..engine.result import Stopped

    gamma = np.abs(res.extra["gamma"])
    hit = np.flatnonzero(gamma >= gamma_max * (1.0 - 1e-9))
    if res.stopped is not None or not hit.size:
        return res
    n = int(hit[0]) + 1
    seg = res.path.segments[int(res.segment[n - 1])]
    stop = Stopped("gamma_max", n - 1, f"{res.model.label}: |gamma| reached gamma_max = {gamma_max:g} in cycle "
                                       f"{seg.cycle} ({seg.name}) before tau got there: the sample no longer carries "
                                       "the tau amplitude", "limit")
    return replace(res, t=res.t[:n], y=res.y[:n], segment=res.segment[:n], cycle=res.cycle[:n],
                   extra={k: v[:n] for k, v in res.extra.items()}, stopped=stop)


def run(values: dict, command: str):
    from .common import run_lab, start_state

    scene = scene_of(values)
    sv, sh, how = start_stresses(values, scene)
    path = dss_path(values)
    start = dict(values, sigma0=(sv, sh))
    undrained = not values["drained"]
    lab = run_lab(values, lambda m: path, command=command, scene=scene,
                  start_for=lambda m, material: start_state(start, m, material),
                  extra=lambda res: dss_columns(res, undrained),
                  numbers=None if values["cyclic"] else "dss")
    if control_of(values) == "stress":
        lab.results = [_end_at_gamma_max(r, values["gamma_max"]) for r in lab.results]
    # the metadata records what ran: the start and the amplitude resolved from the options given
    lab.options.update(sigma_v=sv, k0=sh / sv, k0_source=how, control=control_of(values))
    if lab.options["control"] == "stress":
        lab.options.update(tau_amplitude=tau_amplitude(values), csr=tau_amplitude(values) / sv)
    return lab


def headline(g) -> dict:
    from .metrics import headline

    return headline("dss", g)


def _cycle_table(df, run=None):
    from .metrics import dss_cycle_metrics

    return dss_cycle_metrics(df)


def _liquefaction_table(df, run=None):
    """The JSON's ``liquefaction`` records: a criterion not reached in the cycles run has no cycle, null (the tables
    of CSVs write 0 for it, a CSV holding no empty cells; ``liquefied`` says whether either was reached)."""
    from .metrics import liquefaction

    table = liquefaction(df)
    for col in ("N_liq", "N_liq_gamma", "N_liq_ru"):
        if col in table:
            table[col] = table[col].astype(object).where(table[col] > 0, None)
    return table


DSS = LabTest("dss", "Direct simple shear (vertical = axis 1, shear in the 1-2 plane, spin W_12 = γ̇/2): monotonic "
              "or cyclic (γ or τ amplitude), drained at constant σ_v or at constant volume.", OPTIONS, run,
              exclusive=(("p0", "sigma_v"),), check=_check,
              tables={"table": ("cycles", _cycle_table), "liquefaction": ("liquefaction", _liquefaction_table)},
              headline=headline, figure="dss")


def run_dss(**options):
    """The lab run of a DSS test (keywords as :func:`gshlab.dss`)."""
    return DSS.lab_run(options)


# ---------------------------------------------------------------------------------------------- describing a run
def describe(run) -> tuple[str, dict]:
    """(figure title, {model: legend label}) naming what ran: the test, its start and amplitude, and per model its
    material and e0."""
    o = run.options
    legend = {}
    for r in run.results:
        text = f"{r.model.label} ({r.model.material}, e0 = {r.start.e0:g})"
        if r.stopped is not None:
            text += f": stopped at {r.stopped.reason}" + (f" in cycle {r.cycle[-1]}" if r.cycle[-1] else "")
        legend[r.model.label] = text
    kind = "drained" if o["drained"] else "undrained"
    if o["control"] == "monotonic":
        what = f"{kind} DSS to γ = {o['gamma_max']:g}"
    elif o["control"] == "strain":
        what = f"{kind} cyclic DSS, γ amplitude {o['gamma_amplitude']:g}, {o['cycles']} cycles"
    else:
        what = (f"{kind} cyclic DSS, τ amplitude {o['tau_amplitude']:.4g} kPa (CSR {o['csr']:.3g}), "
                f"{o['cycles']} cycles")
    return f"{what}; σ_v0 = {o['sigma_v']:g} kPa, K0 = {o['k0']:.3g}", legend


def summary_line(g, result=None) -> str:
    """The line a user reads first for one model's rows: peak τ and mobilised friction, the end, and for cycles the
    cycles to liquefaction; ``result``: the run, whose kept solution the numbers are located on (else the rows)."""
    from .metrics import GAMMA_DA_LIQUEFIED, RU_LIQUEFIED, dss_headline

    h = dss_headline(result if result is not None else
                     {c: g[c].to_numpy() for c in g.columns if g[c].dtype.kind in "fiub"})
    line = (f"{g['model'].iloc[0]:>12}  |τ|_max {h['tau_max']:9.2f} kPa at γ {100 * h['gamma_at_tau_max']:.4g} %  "
            f"φ_mob,max {h['phi_mob_max_deg']:5.2f}°  σ_v_end {h['sig_v_end']:9.2f} kPa  e_end {h['e_end']:.4f}")
    if "N_liq" in h:
        def when(n):
            return f"in cycle {n}" if n else "not reached"

        crit = [f"γ_DA ≥ {100 * GAMMA_DA_LIQUEFIED:g} % {when(h['N_liq_gamma'])}"]
        if "N_liq_ru" in h:
            crit.append(f"r_u ≥ {RU_LIQUEFIED:g} {when(h['N_liq_ru'])} (r_u_max {h['r_u_max']:.3g})")
        n = h["cycles_done"]
        line += f"  N_liq {h['N_liq']}" if h["liquefied"] else f"  N_liq not reached in {n} cycle{'s' * (n != 1)}"
        line += f" ({'; '.join(crit)})"
    return line
