"""The two rate forms side by side at matched states: GSH at stationary T_g against hypoplasticity.

The founding paper's claim is structural: at stationary T_g (T_g = c|D|_ε) GSH's stress rate is

    σ̇ = H:D + Λ |D|_ε,      H = −(1−α)² M(u) [+ density, convective],   Λ = −(1−α) c M(u):(λu⁰ + λ1 (tr u) I)

(PHYSICS §G5), the form of a hypoplastic equation σ̇ = L:D + N|D| (§H1, §H2). ``gshlab rates`` probes both at the
same stress and void ratio (no integration) and measures how alike they are. Everything is in gshlab's convention:
compression positive stress and strain rate, Mandel 6-vectors and 6×6 operators (so Frobenius norms are the tensor
norms, and the hypoplastic N is the literature's −N, σ = −T). Per state and pair (a GSH model, a partner):

* ``angle_H_L_deg``, ``ratio_H_L``: the angle between H and L as vectors of 36 numbers, cos = H::L/(|H||L|), and
  |H|/|L| (Frobenius); ``ratio_H_L_bulk`` = (v·H·v)/(v·L·v) with v = I/√3, the bulk stiffness ratio;
  ``angle_H_L_shear_deg``, ``ratio_H_L_shear``: the same for the deviatoric blocks P H P, P = 1 − v⊗v;
* ``angle_Lambda_N_deg``, ``ratio_Lambda_N``: the angle between the 6-vectors Λ and N and |Λ|/|N|;
  ``ratio_Lambda_N_bulk`` = tr Λ/tr N; ``Lambda_shear_share``, ``N_shear_share`` = |dev Λ|/|Λ|, |dev N|/|N| (0 at
  an isotropic state, where both are purely volumetric — so their shear parts are compared by share, not by an
  angle that would be undefined there);
* ``norm_Hinv_Lambda`` = |H⁻¹Λ|_ε (GSH's metric) and ``norm_Linv_N`` = |L⁻¹N| (Euclidean): below 1 inside the
  flow/bound surface, 1 on it (``gshlab yield``); ``angle_flow_deg`` the angle between H⁻¹Λ and L⁻¹N, whose
  negatives are the strain rates that keep σ̇ = 0 on the surfaces;
* ``stiffness``, ``stiffness_partner`` = |H|, |L| (kPa per unit strain): the scales the envelopes are divided by;
* ``residual_homogeneity`` and ``residual_decomposition``: GSH's stress rate computed **without** its rate form —
  d/dt σ(u + t u̇, e + t ė) at t = 0 by 4th-order central differences of the stress (§G1) along the state rates of
  the kinetic equation (§G5, u̇ and T_g = c|D|_ε from D itself), ė = −(1+e) tr D — and then
  max |σ̇(kD) − kσ̇(D)|/(k(|H:D| + |Λ||D|_ε)) over the random D and the factors k (degree-1 homogeneity: rate
  independence) and max |σ̇(D) − H:D − Λ|D|_ε|/(|H:D| + |Λ||D|_ε) (the decomposition is exact). Both include the
  difference quotient's own error (step 1e-3 |u|, about 1e-12).
"""
from __future__ import annotations

import math

from .options import CSV, JSON, MODEL_OPTIONS, PLOT, STRESS_MAX, LabTest, Option, with_default

COLUMNS = ["model", "partner", "state", "sig_a", "sig_r", "p", "q", "e",
           "angle_H_L_deg", "ratio_H_L", "ratio_H_L_bulk", "angle_H_L_shear_deg", "ratio_H_L_shear",
           "angle_Lambda_N_deg", "ratio_Lambda_N", "ratio_Lambda_N_bulk", "Lambda_shear_share", "N_shear_share",
           "norm_Hinv_Lambda", "norm_Linv_N", "angle_flow_deg", "stiffness", "stiffness_partner",
           "residual_homogeneity", "residual_decomposition"]

#: the default matched states (σ_a, σ_r) in kPa: isotropic at 50–400 kPa, two triaxial-compression states and one
#: triaxial-extension state at p 117–133 kPa
DEFAULT_STATES = ((50.0, 50.0), (100.0, 100.0), (200.0, 200.0), (400.0, 400.0), (150.0, 100.0), (200.0, 100.0),
                  (100.0, 150.0))
#: the factors k of the homogeneity residual
FACTORS = (1e-3, 0.5, 2.0, 1e3)
#: the difference step along the state rate, relative to |u| (measured best: 7e-13 against 2e-11 at 3e-3, 2e-12 at 3e-4)
STEP = 1e-3
MAX_STATES = 200


def _stresses(name: str, help_: str, metavar: str) -> Option:
    return Option(name, "floats", None, help_, unit="kPa", low=0.0, low_open=True, high=STRESS_MAX, metavar=metavar)


OPTIONS = (
    with_default(MODEL_OPTIONS[0], ("gsh", "vw"), help="models: the GSH model(s) and the hypoplastic partner(s) "
                 "(vw, kolymbas); each GSH model is compared with each partner"),
    MODEL_OPTIONS[1], MODEL_OPTIONS[2], MODEL_OPTIONS[5],
    _stresses("p0", "isotropic states: mean stresses (default: the default set of states, see the help)",
              "KPA[,KPA...]"),
    _stresses("sigma0", "axisymmetric states A,R (axial, radial), several as A,R,A,R,...", "A,R[,A,R...]"),
    Option("e0", "floats", None, "void ratios: every state at each (default: the material's)", unit="-", low=0.0,
           low_open=True, high=10.0, metavar="E[,E...]"),
    Option("samples", "int", 20, "random unit strain rates D of GSH's residuals", low=1, high=1000),
    Option("seed", "int", 24, "seed of the random D (the same D every run)", low=0, high=2 ** 32 - 1),
    Option("directions", "int", 72, "strain-rate directions of the figure's response envelopes", low=8, high=3600),
    CSV, with_default(PLOT, None, help="write the figure here: each state's response envelopes, each divided by "
                                       "its own stiffness"), JSON,
)


def _check(values: dict) -> None:
    from ..errors import InputError
    from .options import spelled

    s, src = values["sigma0"], values["_source"]
    if s is not None and len(s) % 2:
        raise InputError(f"{spelled('sigma0', src)} takes pairs A,R (axial, radial): got {len(s)} number"
                         f"{'s' * (len(s) != 1)}")
    es = list(values["e0"] or ())
    twice = sorted({e for e in es if es.count(e) > 1})
    if twice:
        raise InputError(f"{spelled('e0', src)} names {', '.join(f'{e:g}' for e in twice)} more than once")
    states = _given_states(values)
    twice = sorted({st for st in states if states.count(st) > 1})
    if twice:
        raise InputError(f"the state σ_a, σ_r = {twice[0][0]:g}, {twice[0][1]:g} kPa is given more than once (by "
                         f"{spelled('p0', src)} or {spelled('sigma0', src)})")
    n = len(_states(values)) * len(es or (0,))
    if n > MAX_STATES:
        raise InputError(f"rates: {n} states (stresses × void ratios), at most {MAX_STATES}")


def _given_states(values: dict) -> list[tuple[float, float]]:
    """The (σ_a, σ_r) the options name: --p0 (isotropic), then --sigma0 (pairs)."""
    s = values["sigma0"] or ()
    return [(p, p) for p in values["p0"] or ()] + [(s[k], s[k + 1]) for k in range(0, len(s) - 1, 2)]


def _states(values: dict) -> list[tuple[float, float]]:
    """The (σ_a, σ_r) of the run: those the options name, else the default set."""
    return _given_states(values) or list(DEFAULT_STATES)


# ---------------------------------------------------------------------------------------------- the measures
def _angle(a, b) -> float:
    """The angle between two arrays as vectors, 2 atan2(|â − b̂|, |â + b̂|) (accurate near 0° and 180°)."""
    import numpy as np

    a = np.ravel(a) / np.linalg.norm(a)
    b = np.ravel(b) / np.linalg.norm(b)
    return math.degrees(2.0 * math.atan2(float(np.linalg.norm(a - b)), float(np.linalg.norm(a + b))))


def compare_forms(H, lam, m_gsh: float, L, N, m_partner: float) -> dict:
    """The measures of the module docstring for one pair of rate forms (engine convention, Mandel)."""
    import numpy as np

    from ..tensor import metric_norm

    v = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0]) / math.sqrt(3.0)
    P = np.eye(6) - np.outer(v, v)
    b, B = np.linalg.solve(H, lam), np.linalg.solve(L, N)
    nl, nn = float(np.linalg.norm(lam)), float(np.linalg.norm(N))
    return {
        "angle_H_L_deg": _angle(H, L), "ratio_H_L": float(np.linalg.norm(H) / np.linalg.norm(L)),
        "ratio_H_L_bulk": float(v @ H @ v) / float(v @ L @ v),
        "angle_H_L_shear_deg": _angle(P @ H @ P, P @ L @ P),
        "ratio_H_L_shear": float(np.linalg.norm(P @ H @ P) / np.linalg.norm(P @ L @ P)),
        "angle_Lambda_N_deg": _angle(lam, N), "ratio_Lambda_N": nl / nn,
        "ratio_Lambda_N_bulk": float(lam[:3].sum()) / float(N[:3].sum()),
        "Lambda_shear_share": float(np.linalg.norm(P @ lam)) / nl, "N_shear_share": float(np.linalg.norm(P @ N)) / nn,
        "norm_Hinv_Lambda": metric_norm(b, m_gsh), "norm_Linv_N": metric_norm(B, m_partner),
        "angle_flow_deg": _angle(b, B), "stiffness": float(np.linalg.norm(H)),
        "stiffness_partner": float(np.linalg.norm(L)),
    }


def kinetic_stress_rate(model, q, e: float, D):
    """GSH's σ̇ at D without its rate form: d/dt σ(q + t q̇, e + t ė) at t = 0, q̇ from the kinetic equation (the
    model's state rates: u̇ of §G5 with T_g = c|D|_ε), ė = −(1+e) tr D; 4th-order central differences, step
    :data:`STEP` |u| along q̇."""
    import numpy as np

    _, qd = model.rates(q, e, D)  # the state rates come from the kinetics, never from the rate form
    ed = -(1.0 + e) * float(np.sum(D[:3]))
    size = float(np.linalg.norm(qd[:6]))
    if size == 0.0 and ed == 0.0:
        return np.zeros(6)
    t = STEP * float(np.linalg.norm(q[:6])) / max(size, 1e-300)

    def f(s):
        return model.stress(q + s * qd, e + s * ed)

    return (-f(2.0 * t) + 8.0 * f(t) - 8.0 * f(-t) + f(-2.0 * t)) / (12.0 * t)


def gsh_residuals(model, q, e: float, directions) -> dict:
    """(residual_homogeneity, residual_decomposition) of GSH's stress rate at a state over unit strain rates
    ``directions`` (rows) and the factors :data:`FACTORS` (see the module docstring)."""
    import numpy as np

    from ..tensor import metric_norm

    hom = dec = 0.0
    for D in directions:
        H, lam, _, metric, _ = model.form(q, e, D)
        scale = float(np.linalg.norm(H @ D)) + float(np.linalg.norm(lam)) * metric_norm(D, metric)
        rate = kinetic_stress_rate(model, q, e, D)
        dec = max(dec, float(np.linalg.norm(rate - H @ D - lam * metric_norm(D, metric))) / scale)
        for k in FACTORS:
            hom = max(hom, float(np.linalg.norm(kinetic_stress_rate(model, q, e, k * D) - k * rate)) / (k * scale))
    return {"residual_homogeneity": hom, "residual_decomposition": dec}


# ---------------------------------------------------------------------------------------------- the run
def _roles(models):
    """(the GSH models, the partners), refusing a model whose rate form cannot take part."""
    from ..errors import InputError

    gsh = [m for m in models if m.name == "gsh"]
    partners = [m for m in models if m.name != "gsh"]
    if not gsh or not partners:
        raise InputError("rates compares GSH with hypoplasticity: give at least one gsh model and one partner (vw, "
                         f"kolymbas), got {', '.join(m.label for m in models)}")
    for m in gsh:
        if not {"relaxation", "tg_stationary"} <= set(m.effects_on):
            raise InputError(f"model {m.label}: rates compares GSH's stationary-T_g rate form H:D + Λ|D|_ε, which "
                             f"needs the effects relaxation and tg_stationary (on: {', '.join(sorted(m.effects_on))})")
    return gsh, partners


def _run(values: dict, command: str):
    """The comparison (a :class:`~gshlab.tests_lab.probes.ProbeRun`): the table, its metadata, and in ``extras`` per
    (state, model) the envelope divided by the model's stiffness (``envelopes``) and the states (``states``)."""
    import numpy as np
    import pandas as pd

    from ..engine.driver import initial_vector
    from ..engine.path import Start
    from ..errors import InputError
    from ..tensor import axisym
    from .common import build_models, default_e0
    from .envelope import angles, probe
    from .probes import ProbeRun, _probe_meta

    models, material = build_models(values, "rates")
    gsh, partners = _roles(models)
    es = list(values["e0"] or (default_e0(models[0].label, material),))
    given = values["p0"] is not None or values["sigma0"] is not None
    rng = np.random.default_rng(int(values["seed"]))
    directions = rng.normal(size=(int(values["samples"]), 6))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    alpha = angles(values["directions"])
    rows, states, left_out, operators, envelopes = [], [], [], {m.label: [] for m in models}, {}
    for sa, sr in _states(values):
        for e in es:
            sig = axisym(sa, sr)
            try:
                qs = {m.label: initial_vector(m, Start(sig, e))[7:] for m in models}
            except InputError as err:
                if given:
                    raise InputError(f"the state σ_a = {sa:g}, σ_r = {sr:g} kPa, e = {e:g}: {err}") from None
                left_out.append({"sig_a": sa, "sig_r": sr, "e": e, "reason": str(err)})
                continue
            k = len(states)
            states.append({"state": k, "sig_a": sa, "sig_r": sr, "p": (sa + 2.0 * sr) / 3.0, "q": sa - sr, "e": e})
            forms = {}
            for m in models:
                H, lam, _, metric, _ = m.form(qs[m.label], e, directions[0])
                if not np.any(lam):
                    raise InputError(f"model {m.label} has no |D| term at σ_a = {sa:g}, σ_r = {sr:g} kPa (a rate "
                                     "form linear in D): nothing to set against Λ")
                forms[m.label] = (H, lam, metric)
                operators[m.label].append({"state": k, "H": H.tolist(), "Lambda": lam.tolist(), "metric": metric})
                envelopes[(k, m.label)] = probe(m, qs[m.label], e, alpha) / float(np.linalg.norm(H))
            for g in gsh:
                res = gsh_residuals(g, qs[g.label], e, directions)
                for h in partners:
                    row = {"model": g.label, "partner": h.label, **states[-1]}
                    row.update(compare_forms(*forms[g.label], *forms[h.label]))
                    row.update(res)
                    rows.append(row)
    if not rows:
        s = left_out[0]
        raise InputError(f"rates: none of the {len(left_out)} default states is admissible for every model (the "
                         f"first, σ_a = {s['sig_a']:g}, σ_r = {s['sig_r']:g} kPa, e = {s['e']:g}: {s['reason']}); "
                         "give states with --p0/--sigma0")
    table = pd.DataFrame(rows, columns=COLUMNS)
    if not np.isfinite(table.select_dtypes("number").to_numpy()).all():
        raise InputError("rates: a measure is not finite at these states (a singular H or L)")
    meta = _probe_meta(command, models, material, values)
    meta.update({
        "convention": "compression positive, Mandel 6-vectors and 6x6 operators: GSH sigma_dot = H:D + Lambda |D|_eps, "
                      "hypoplasticity sigma_dot = L:D + N |D| (N = -N of the tension-positive literature)",
        "pairs": [[g.label, h.label] for g in gsh for h in partners], "states": states, "states_left_out": left_out,
        "operators": operators,
        "residuals": {"samples": int(values["samples"]), "seed": int(values["seed"]), "factors": list(FACTORS),
                      "difference": f"4th-order central differences of the stress along the kinetic state rates, "
                                    f"step {STEP:g} |u|"}})
    return ProbeRun(table, meta, extras={"envelopes": envelopes, "states": states})


def summary(df, run) -> str:
    """The printed table: per state and pair the headline measures; then the default states left out, and why."""
    from .units import printed_table

    cols = ["model", "partner", "sig_a", "sig_r", "e", "angle_H_L_deg", "ratio_H_L", "angle_Lambda_N_deg",
            "ratio_Lambda_N", "norm_Hinv_Lambda", "norm_Linv_N", "residual_homogeneity", "residual_decomposition"]
    lines = [printed_table(df, cols)]
    lines += [f"  left out: σ_a = {s['sig_a']:g}, σ_r = {s['sig_r']:g} kPa, e = {s['e']:g}: {s['reason']}"
              for s in run.meta["states_left_out"]]
    return "\n".join(lines)


RATES = LabTest(
    "rates", "GSH's and hypoplasticity's rate forms side by side at matched states.\n\n"
    "At stationary T_g GSH's stress rate is σ̇ = H:D + Λ|D|_ε, hypoplasticity's σ̇ = L:D + N|D|. At each state (the "
    "default set: isotropic 50, 100, 200, 400 kPa; σ_a,σ_r = 150,100; 200,100; 100,150 — or --p0/--sigma0, each at "
    "every --e0) the command probes both (no integration; compression positive, Mandel) and writes per state and "
    "pair: angles and norm ratios of H to L and Λ to N with their bulk and shear parts, |H⁻¹Λ|_ε and |L⁻¹N|, and "
    "GSH's residuals of degree-1 homogeneity and of the decomposition (its stress rate computed from the kinetic "
    "equation, not from H and Λ). The figure: each state's response envelopes, each divided by its own stiffness.",
    OPTIONS, _run, check=_check, figure="rates")
