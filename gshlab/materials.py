"""Built-in parameter sets with their provenance (PHYSICS §G4, §H1, §H2, §H3).

A material may carry parameters for several models, so that one ``--material`` runs all of them. Units are the
public ones of ``gshlab materials`` (angles in degrees, h_s and A0 in MPa). Provenance tags follow docs/physics.md:
[pub] a published value as quoted by public code, [seed] from the founding paper, [derived] obtained inside gshlab
(the text says how), [unverified] recalled, not confirmed.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .models.gsh_steady import derive_transport_defaults
from .models.hypoplastic import IGS_TYPICAL


#: a void ratio within this of a bound is on it (a run that stops at vw's e_below_ed ends within 1e-13 of e_d)
VOID_RATIO_SLACK = 1e-9


@dataclass(frozen=True)
class VoidRatioRange:
    """The void ratios a material can take, e_min(p) <= e <= e_max(p) at mean stress p: outside them none of its
    parameter sets describes it any more, whatever each model's equations still allow (a lab run warns, naming the
    bound: :func:`gshlab.tests_lab.common.check_void_ratio`).

    With ``hs`` both bounds fall with pressure as vw's e_d and e_i do, e(p) = e(0) exp[-(3p/h_s)^n] (PHYSICS §H2);
    without it they are constants.
    """

    e_min: float  # at p -> 0
    e_max: float
    source: str
    hs: float | None = None  # MPa
    n: float | None = None
    names: tuple[str, str] = ("e_min", "e_max")  # how messages name the two bounds

    def at(self, p):
        """(e_min(p), e_max(p)) at mean stress p in kPa (a number or an array; p <= 0 counts as 0)."""
        p = np.maximum(np.asarray(p, dtype=float), 0.0)
        x = np.ones_like(p) if self.hs is None else np.exp(-((3.0 * p / (1000.0 * self.hs)) ** self.n))
        return self.e_min * x, self.e_max * x

    def departure(self, e, p) -> tuple[int, int, int] | None:
        """Where the void ratios ``e`` at mean stresses ``p`` (kPa) leave the range: (the first row outside, side
        0 below e_min / 1 above e_max, the row furthest out on that side), or None. A void ratio within
        VOID_RATIO_SLACK of a bound is on it."""
        e = np.asarray(e, dtype=float)
        low, high = self.at(p)
        for side in (0, 1):
            excess = low - e if side == 0 else e - high  # (the second side only where the first is inside)
            outside = excess > VOID_RATIO_SLACK
            if outside.any():
                return int(np.argmax(outside)), side, int(np.argmax(excess))
        return None

    def values(self) -> dict[str, tuple[float, str, str]]:
        """name -> (value, unit, description), for the listing of ``gshlab materials``."""
        at = "at p -> 0" if self.hs is not None else "at every pressure"
        out = {"e_min": (self.e_min, "-", f"smallest void ratio, {self.names[0]} {at}"),
               "e_max": (self.e_max, "-", f"largest void ratio, {self.names[1]} {at}")}
        if self.hs is not None:
            out["hs"] = (self.hs, "MPa", "both bounds fall as exp[-(3p/hs)^n]")
            out["n"] = (self.n, "-", "exponent of that fall")
        return out


@dataclass
class Material:
    """A named parameter set, possibly for several models, with provenance per value."""

    name: str
    description: str
    params: dict[str, dict[str, float]]  # model -> {param: value}
    source: dict[str, str] = field(default_factory=dict)  # model -> provenance text
    e0: float | None = None  # default start void ratio
    void_ratio_range: VoidRatioRange | None = None  # where its parameter sets describe it
    #: model -> (void ratio, provenance) of a parameter set calibrated at one density whose equation does not follow
    #: e (Kolymbas's): the set describes the sand at that density whatever e0 a run starts from
    calibrated_at: dict[str, tuple[float, str]] = field(default_factory=dict)

IGS_KARLSRUHE_FINE = {"R": 1e-4, "mR": 2.2, "mT": 1.1, "beta_r": 0.1, "chi": 5.5}


def _vw(phi_c, hs, n, ed0, ec0, ei0, alpha, beta):
    return {"phi_c": phi_c, "hs": hs, "n": n, "ed0": ed0, "ec0": ec0, "ei0": ei0, "alpha": alpha, "beta": beta}


def _kol(c1, c2, c3, c4):
    return {"C1": c1, "C2": c2, "C3": c3, "C4": c4}


# Ham River sand and ballotini, elastic part of GSH [seed, PHYSICS §G4]
GSH_HAM_RIVER_A0 = 5100.0  # MPa
GSH_BALLOTINI_A0 = 4200.0  # MPa
GSH_XI = 5.0 / 3.0
# random loose / close packing of monodisperse spheres (volume fractions 0.55 / 0.64), for ext_density_B only
SPHERE_E_LOOSE, SPHERE_E_CLOSE = 0.45 / 0.55, 0.36 / 0.64


#: what seed-level GSH cannot do, in every GSH source text (PHYSICS §G6)
_SEED_LEVEL_LIMITS = ("Seed-level limits (PHYSICS §G6): the steady elastic strain does not depend on the pressure, so "
                      "the stress saturates and further loading compacts the sand instead (a run that leaves the "
                      "material's void-ratio range warns); the response does not scale with pressure; T_g = c|D| "
                      "relaxes the elastic strain at every amplitude, so there is no elastic range under cycling; "
                      "xi = 5/3 caps the friction angle at the cone's 33.25 deg (PHYSICS §G3)")


#: λ, λ1 of the seed-elastic sets (PHYSICS §G7), [derived] and checked with the effects a lab run has (`python -m
#: gshlab.studies.gsh_fit --seed NAME` derives them again: gshlab.studies.gsh_fit.derive_seed_elastic): the closed form
#: (λ1/λ from Jaky's K0; λc from the steady state of drained triaxial compression at σ_r = 100 kPa, e = e0 with
#: q/p = M(φ_c), density law frozen) unless drained triaxial compression from p0 = 100 kPa at e0 with the density and
#: convective terms on — what a lab run has — stops before ε_a = 25 %: then λc is raised to the smallest value with
#: which it goes on to 25 % (λ1 with it). With density on that run compacts, A(e) grows and its stress ratio climbs
#: towards GSH's cone; with the closed form's λc it met the flow surface at 19.2 % (karlsruhe), 17.6 % (toyoura) and,
#: where φ_c = 33° lies beyond GSH's drained flow surface, at 0.4 % (hochstetten, hostun, karlsruhe-fine). Per set:
#: (λ, λ1, φ at ε_a = 20 % of that run with them, raised).
SEED_ELASTIC = {
    "karlsruhe": (1447.0, 329.6, 32.49, True),
    "hochstetten": (1437.0, 385.6, 32.24, True),
    "toyoura": (1302.0, 296.6, 32.45, True),
    "hostun": (1366.0, 366.5, 32.22, True),
    "karlsruhe-fine": (1301.0, 351.0, 32.18, True),
    "ham-river": (1620.0, 330.6, 31.59, False),
    "ballotini": (1424.0, 290.5, 31.59, False),
}


def _gsh(name: str, phi_c: float, e0: float, e_loose: float, e_close: float, elastic_source: str,
         packing_source: str, A0: float = GSH_HAM_RIVER_A0, xi: float = GSH_XI,
         alternative: str = "") -> tuple[dict, str]:
    """The seed-elastic GSH set of material ``name`` and its provenance: the seed's elastic part, transport
    coefficients from Jaky's K0 and phi_c (SEED_ELASTIC, PHYSICS §G7). ``alternative``: the sentence naming the
    other family."""
    derived = derive_transport_defaults(phi_c, xi=xi, A0=A0, e0=e0)
    rounded = {k: float(f"{v:.4g}") for k, v in derived.params.items()}  # 4 digits: the derivation is provisional
    lam, lam1, phi_at, raised = SEED_ELASTIC[name]
    rounded.update(lam=lam, lam1=lam1)
    params = {"A0": A0, "xi": xi, **rounded, "alpha1": 0.0, "e_loose": e_loose, "e_close": e_close}
    check = (f"drained triaxial compression from p0 = 100 kPa at e0 = {e0:g} with the effects a lab run has (density "
             f"law and convective terms on) goes on to eps_a = 25 % (phi = {phi_at:.2f} deg at 20 %: its ratio "
             f"climbs as the sand compacts)")
    how = None if not raised else (
        f"lam*c = {lam:g}, raised from the closed form's value (below) to the smallest with which {check}; with "
        f"the closed form's the run met GSH's flow surface before that")
    source = (f"Seed-elastic GSH set: the seed's elasticity, transport coefficients from K0 and phi_c. It reproduces "
              f"the seed's small-strain stiffness (calibrated on Kuwano & Jardine's data, PHYSICS §G4), Jaky's K0 "
              f"(steady oedometric state, PHYSICS §G6) and "
              + ("q/p = M(phi_c) in the steady state of drained triaxial compression at e0 (density law frozen); "
                 if not raised else "a drained triaxial compression that runs on to 25 % axial strain; ")
              + f"not vw's volume change: steady shear compacts. {alternative}{elastic_source}. "
              f"{derived.text(how)}{'' if raised else '; checked: ' + check} (values rounded "
              f"to 4 digits; `python -m gshlab.studies.gsh_fit --seed {name}` derives them again). alpha1 = 0: "
              f"ext_alpha1 has no derived value ([unverified] later literature; set it to use the effect). "
              f"{packing_source}. {_SEED_LEVEL_LIMITS}")
    return params, source


_DERIVED_KEPT = ("c", "epsilon", "h", "gamma", "eta", "zeta")


def _gsh_fitted(seed: dict, name: str, e0: float) -> tuple[dict, str]:
    """The vw-fitted GSH set of sand ``name``: the seed-elastic set ``seed`` with FITTED_TO_VW's values."""
    fitted, rms = FITTED_TO_VW[name]
    params = {**seed, **fitted}
    share = (1.0 - params["alpha"]) ** (5.0 / 3.0)
    kept = ", ".join(k for k in _DERIVED_KEPT if k not in fitted)
    source = (f"vw-fitted GSH set: {', '.join(fitted)} [derived] fitted to this sand's vw drained triaxial curve by "
              f"gshlab.calibrate (q and eps_v to 20 % axial strain, p0 = 100 kPa, e0 = {e0:g}; normalised rms "
              f"{rms:.4g}; `python -m gshlab.studies.gsh_fit {name}` reproduces the fit). It reproduces that curve "
              f"near p0 = 100 kPa and trades the seed's elasticity for it: a material point sees only "
              f"(1 - alpha)^(5/2) A0 = {(1.0 - params['alpha']) ** 2.5 * params['A0']:.3g} MPa (PHYSICS §G5) "
              f"instead of A0 = {params['A0']:g} MPa, so its small-strain moduli are (1 - alpha)^(5/3) = "
              f"{100 * share:.2g} % of the seed's at the same stress. The set with the seed's elasticity: {name}. "
              f"Every other value is that set's: A0, xi [seed, transferred], {kept} [derived] (PHYSICS §G7), "
              f"alpha1 = 0, e_loose, e_close of the vw set. {_SEED_LEVEL_LIMITS}")
    return params, source


_VW_PACKING = "[derived] e_loose = e_i0, e_close = e_d0 of the vw set (ext_density_B only, [unverified] law)"
_TRANSFERRED = ("[seed] A0 = 5100 MPa, xi = 5/3 of Ham River sand transferred: no GSH elastic constants are "
                "published for this sand")
_IGS_TYPICAL_SOURCE = "[pub] typical values of Niemunis & Herle 1997 (PHYSICS §H3)"
_VW_VOIDS = ("[pub] e_d(p) and e_i(p) of this sand's vw set (PHYSICS §H2): the densest and the loosest state at "
             "each pressure, the bounds vw itself stops at; every model on this sand is held to them")
_SPHERE_VOIDS = ("[unverified] random close and random loose packing of equal spheres (volume fractions 0.64, "
                 "0.55), the values of e_close, e_loose; a stand-in: the seed and the sources at hand give no "
                 "e_min, e_max of this material, and the seed checks its void-ratio law at e = 0.66 only")
#: the vw-fitted alternative of a sand NAME is the material NAME + FITTED_SUFFIX
FITTED_SUFFIX = "-gshfit"

MATERIALS: dict[str, Material] = {}


def _add(m: Material) -> None:
    MATERIALS[m.name] = m


#: GSH transport coefficients alpha, lam, lam1 fitted to the vw drained triaxial curve of each sand (q and eps_v to
#: 20 % axial strain, p0 = 100 kPa, the material's e0) by gshlab.calibrate: ``python -m gshlab.studies.gsh_fit NAME``
#: reproduces them (tests/test_gsh_fit.py checks that the stored values reach the stated rms). rms: calibrate's
#: rms_scaled (residuals scaled by the measured span of each column), with the values as stored (4 digits).
FITTED_TO_VW = {
    "karlsruhe": ({"alpha": 0.8818, "lam": 34.86, "lam1": 0.1288}, 0.1102),
    "hochstetten": ({"alpha": 0.8783, "lam": 31.19, "lam1": 0.547}, 0.1893),
    "toyoura": ({"alpha": 0.8954, "lam": 22.54, "lam1": 0.4197}, 0.1128),
    "hostun": ({"alpha": 0.8565, "lam": 38.26, "lam1": 0.5208}, 0.1748),
    "karlsruhe-fine": ({"alpha": 0.8731, "lam": 28.59, "lam1": 8.068e-05}, 0.1563),
}


def _sand(name: str, description: str, vw: dict, igs: dict, vw_source: str, igs_source: str, e0: float,
          others: dict | None = None, calibrated: dict | None = None) -> None:
    """A vw sand twice, each also carrying a GSH set (and ``others``: model -> (parameters, source)), so that one
    ``--material`` runs every model on the same sand: ``name`` with the seed-elastic GSH set, ``name-gshfit`` with
    the GSH set fitted to vw (PHYSICS §G7, docs/materials.md)."""
    fitted_name = name + FITTED_SUFFIX
    voids = VoidRatioRange(vw["ed0"], vw["ei0"], _VW_VOIDS, hs=vw["hs"], n=vw["n"], names=("e_d(p)", "e_i(p)"))
    seed, seed_source = _gsh(name, vw["phi_c"], e0, vw["ei0"], vw["ed0"], _TRANSFERRED, _VW_PACKING,
                             alternative=f"The set fitted to vw instead: {fitted_name}. ")
    for mat_name, desc, (gsh, gsh_source) in (
            (name, description, (seed, seed_source)),
            (fitted_name, f"{description}, GSH fitted to vw", _gsh_fitted(seed, name, e0))):
        params = {"vw": dict(vw), "igs": dict(igs), "gsh": gsh}
        sources = {"vw": vw_source, "igs": igs_source, "gsh": gsh_source}
        for model, (values, source) in (others or {}).items():
            params[model], sources[model] = dict(values), source
        _add(Material(mat_name, desc, params, sources, e0=e0, void_ratio_range=voids,
                      calibrated_at=dict(calibrated or {})))


_WU_DENSE_KARLSRUHE = _kol(-106.5, -801.5, -797.1, 1077.7)
#: the density of dense Karlsruhe sand that Wu's four constants describe (PHYSICS §H1)
WU_DENSE_KARLSRUHE_E = 0.55
#: a run's e0 further than this from a set's calibration void ratio is warned of (vw on karlsruhe at p0 = 100 kPa:
#: φ_peak 40.0° at e0 = 0.55, 36.1° at 0.60, 32.1° at 0.70)
CALIBRATION_E_TOLERANCE = 0.05
_WU_CALIBRATED = (WU_DENSE_KARLSRUHE_E,
                  "[pub] Wu (1992) fitted the four constants to dense Karlsruhe sand (the void ratio of those samples "
                  "is not at hand); e = 0.55 [derived]: the start void ratio at which vw with the karlsruhe set (the "
                  "same sand) reaches this set's peak friction angle, 40.5 deg in drained triaxial compression from "
                  "p0 = 100 kPa (tests/test_presets.py checks it). The equation does not follow e: at another e0 the "
                  "set still describes this dense sand")
_sand("karlsruhe", "Karlsruhe medium sand", _vw(30.0, 5800.0, 0.28, 0.53, 0.84, 1.00, 0.13, 1.05), IGS_TYPICAL,
      "[pub] Bauer 1996 / von Wolffersdorff 1996 (one public code gives phi_c 31°)", _IGS_TYPICAL_SOURCE, 0.70,
      others={"kolymbas": (_WU_DENSE_KARLSRUHE, "[pub] Wu (1992), dense Karlsruhe sand: the four constants were "
                                                "fitted to dense samples and do not depend on e, so the set "
                                                "describes dense Karlsruhe sand (e = 0.55, see calibrated_at) "
                                                "whatever e0 a run starts from")},
      calibrated={"kolymbas": _WU_CALIBRATED})
_sand("hochstetten", "Hochstetten sand", _vw(33.0, 1000.0, 0.25, 0.55, 0.95, 1.05, 0.25, 1.5), IGS_TYPICAL,
      "[pub] as used with Niemunis & Herle 1997; attribution unverified", _IGS_TYPICAL_SOURCE, 0.75)
_sand("toyoura", "Toyoura sand", _vw(30.0, 2600.0, 0.27, 0.61, 0.98, 1.10, 0.18, 1.0), IGS_TYPICAL,
      "[pub] Herle & Gudehus 1999 (beta 1.1 in some sources)", _IGS_TYPICAL_SOURCE, 0.80)
_sand("hostun", "Hostun sand", _vw(33.0, 1000.0, 0.29, 0.63, 1.00, 1.15, 0.13, 2.0), IGS_TYPICAL,
      "[pub] (PHYSICS §H2)", _IGS_TYPICAL_SOURCE, 0.80)
_sand("karlsruhe-fine", "Karlsruhe fine sand", _vw(33.1, 4000.0, 0.27, 0.677, 1.054, 1.212, 0.14, 2.5),
      IGS_KARLSRUHE_FINE, "[pub] Wichtmann", "[pub] Karlsruhe fine sand values (PHYSICS §H3)", 0.85)
_add(Material(
    "wu-dense-karlsruhe", "dense Karlsruhe sand, Kolymbas/Wu four-constant equation",
    {"kolymbas": _WU_DENSE_KARLSRUHE}, {"kolymbas": "[pub] Wu (1992)"}, e0=WU_DENSE_KARLSRUHE_E,
    calibrated_at={"kolymbas": _WU_CALIBRATED}))
_add(Material(
    "wu-02", "Wu sand '02' (four-constant equation)",
    {"kolymbas": _kol(-33.3, -308.4, -306.8, 321.3)}, {"kolymbas": "[pub] unattributed in the source"}, e0=0.70))
_add(Material(
    "wu-05", "Wu sand '05' (four-constant equation)",
    {"kolymbas": _kol(-101.2, -962.1, -877.3, 1229.2)}, {"kolymbas": "[pub] unattributed in the source"}, e0=0.70))
_add(Material(
    "wu-06", "Wu sand '06' (four-constant equation)",
    {"kolymbas": _kol(-69.4, -673.1, -655.9, 699.6)}, {"kolymbas": "[pub] unattributed in the source"}, e0=0.70))
_ONLY_SET = "The only GSH set of this material (no vw curve to fit). "
_ham, _ham_src = _gsh(
    "ham-river", 28.0, 0.66, SPHERE_E_LOOSE, SPHERE_E_CLOSE,
    "[seed] A0 = 5100 MPa, xi = 5/3 (Kuwano-Jardine comparison of the seed, e = 0.66); phi_c = 28 deg is the seed's "
    "'Coulomb yield angle of around 28 deg' of this sand, used here as phi_c",
    "[unverified] e_loose, e_close of random loose/close sphere packing (ext_density_B only)", alternative=_ONLY_SET)
_SPHERES = VoidRatioRange(SPHERE_E_CLOSE, SPHERE_E_LOOSE, _SPHERE_VOIDS)
_add(Material("ham-river", "Ham River sand (GSH elastic part of the seed)", {"gsh": _ham}, {"gsh": _ham_src},
              e0=0.66, void_ratio_range=_SPHERES))
_bal, _bal_src = _gsh(
    "ballotini", 28.0, 0.66, SPHERE_E_LOOSE, SPHERE_E_CLOSE,
    "[seed] A0 = 4200 MPa, xi = 5/3 (B = 7000 MPa, Kuwano-Jardine ballotini data in the seed); phi_c = 28 deg "
    "assumed as for Ham River sand (no angle given)",
    "[unverified] e_loose, e_close of random loose/close sphere packing (ext_density_B only)", A0=GSH_BALLOTINI_A0,
    alternative=_ONLY_SET)
_add(Material("ballotini", "glass ballotini (GSH elastic part of the seed)", {"gsh": _bal}, {"gsh": _bal_src},
              e0=0.66, void_ratio_range=_SPHERES))
_add(Material(
    "reference-elastic", "linear-elastic reference (engine checks)",
    {"elastic": {"E": 100000.0, "nu": 0.25}, "hypoelastic": {"K0": 60000.0, "G0": 40000.0, "p_ref": 100.0,
                                                              "n": 0.5},
     "relaxation": {"E": 100000.0, "nu": 0.25, "E_inf": 50000.0, "tau": 1.0}},
    {"elastic": "[gshlab] round numbers for the engine's closed-form checks",
     "hypoelastic": "[gshlab] round numbers for the integrators' convergence checks",
     "relaxation": "[gshlab] round numbers for the stiff-integrator checks (tau in seconds)"},
    e0=0.70))


def get_material(name: str) -> Material:
    try:
        return MATERIALS[name]
    except KeyError:
        raise InputError(f"unknown material {name!r} (known: {', '.join(MATERIALS)})") from None


def common_material(models) -> str | None:
    """The material used when none is given for several models: the first that carries all of them (so one run
    compares the models on one sand), preferring the default material of the first model; None if there is none."""
    names = list(models)
    if not names:
        return None
    first = default_material(names[0])
    order = [first] + [m for m in MATERIALS if m != first]
    for m in order:
        if all(n in MATERIALS[m].params for n in names):
            return m
    return None


def default_material(model: str) -> str:
    """The material used when none is given: the first that carries parameters for ``model``."""
    preferred = {"vw": "karlsruhe", "kolymbas": "wu-dense-karlsruhe", "gsh": "ham-river",
                 "elastic": "reference-elastic", "hypoelastic": "reference-elastic",
                 "relaxation": "reference-elastic"}
    name = preferred.get(model)
    if name and model in MATERIALS[name].params:
        return name
    for m in MATERIALS.values():
        if model in m.params:
            return m.name
    raise InputError(f"no built-in material carries parameters for model {model!r}")


def vw_params(material: str | Material, igs: bool = True) -> dict[str, float]:
    """Parameters of model ``vw`` for a material: its ``params["vw"]`` merged with its ``params["igs"]``.

    With ``igs=True`` the intergranular-strain set (R, mR, mT, beta_r, chi; PHYSICS §H3) is required; with
    ``igs=False`` it is merged when present (the values are then listed but unused). Parameters missing here (p_min,
    or the igs set of a material without one) take the model's documented defaults.
    """
    m = get_material(material) if isinstance(material, str) else material
    if "vw" not in m.params:
        raise InputError(f"material {m.name!r} has no parameters for model vw")
    if igs and "igs" not in m.params:
        raise InputError(f"material {m.name!r} has no intergranular-strain parameters (igs)")
    out = dict(m.params["vw"])
    out.update(m.params.get("igs", {}))
    return out
