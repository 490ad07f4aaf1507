"""Scenes: which effects each lab test switches on, and why (``--effects auto``).

A scene speaks of **effects**, not of models: it names the effects it needs (``on``; every model switches on those
of them it has), or takes each model's defaults and names what it switches off (``off``). For every effect it
leaves out it states the relative contribution it accepts (``allowance``); after the run the audit
(:func:`gshlab.tests_lab.common.audit`) estimates the largest contribution each left-out effect would actually have
made, the JSON reports it under ``dropped``, and a warning names any effect whose estimate exceeds
max(tol, allowance), with the way to include it.

A **variant** effect (:data:`VARIANTS`: vw's intergranular strain) is not something a scene leaves out: ``vw`` is
the model the user asked for, ``vw+igs`` (or ``--igs``) a model variant of its own, with its own state and
parameters. No scene and no ``--effects all`` switches it on; the audit still estimates what running the variant
would change, and reports it as a note (the JSON's ``variant_changes``), never as a left-out effect or a warning.

``--effects all`` runs the full model: every standard effect, and for GSH the dynamic granular temperature instead of
its stationary limit (not the labelled later-literature extensions, which only an explicit list switches on, nor a
variant);
``--effects a,b,c`` exactly those; ``--effects auto,x`` the scene's choice plus x (likewise ``all,x``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .errors import InputError


@dataclass(frozen=True)
class Scene:
    """``on``: the effects switched on where a model has them (None: each model's defaults); ``off``: effects
    switched off although a model's defaults have them; ``why``: effect -> why it is on or off; ``allowance``:
    left-out effect -> the relative contribution accepted without a warning."""

    name: str
    description: str
    on: frozenset | None = None
    off: frozenset = frozenset()
    why: dict = field(default_factory=dict)
    allowance: dict = field(default_factory=dict)

    def effects_for(self, cls) -> list[str] | None:
        """The effects 'auto' switches on for a model class (None: the model's own defaults)."""
        if self.on is None:
            if not self.off:
                return None
            return [e.name for e in cls.effects if e.default and e.name not in self.off]
        return [e for e in cls.effect_names() if e in self.on]


WHY = {
    "base": "the core rate equation",
    "density": "the void ratio changes the response (pycnotropy; GSH's A, B follow e)",
    "elasticity": "the energy w(u): GSH's stress",
    "relaxation": "transient elasticity: the elastic strain relaxes with T_g",
    "tg_stationary": "slow, monotonic or quasi-static loading: T_g follows its stationary value c|D|_ε, so its stiff "
                     "relaxation equation is replaced by the limit",
    "tg_dynamic": "T_g's own relaxation equation is stiff and settles within ~1e-5 of strain: the stationary limit "
                  "stands in for it (audited: the start-up transient and the lag)",
    "convective": "GSH's convective terms stay on even on coaxial paths: they are O(|u||D|) against (1−α)|D| "
                  "(~10 % with the sands' fitted α ≈ 0.9) and cost nothing",
    "viscosity": "no viscous stress in quasi-static tests (sized by the audit, not fed back)",
    "jaumann": "coaxial path: no spin, so the Jaumann terms vanish exactly",
    "igs": "not part of vw: vw+igs (or --igs) is a model variant with its own state h and parameters; the audit "
           "notes what it would change (JSON variant_changes)",
    "lowp": "the low-pressure substitute only on request (vw+lowp)",
    "ext_density_B": "a labelled later-literature extension [unverified]: only on request",
    "ext_alpha1": "a labelled later-literature extension [unverified]: only on request",
}

#: effects that make a model variant of their own (MODEL+EFFECT) rather than a part of the model that a scene leaves
#: out: effect -> (what it is, in a few words; what it adds). Never switched on by a scene or ``all``; audited as a
#: note, not as ``dropped``.
VARIANTS = {"igs": ("intergranular strain", "Niemunis & Herle 1997: a state h and the parameters R, mR, mT, beta_r, "
                                            "chi")}


def variant_name(label: str, effect: str) -> str:
    """The model variant of the model written ``label`` with ``effect`` switched on: ('vw', 'igs') -> 'vw+igs'."""
    return f"{label}+{effect}"


def variant_effect(name: str) -> str:
    """The effect a variant's name adds: 'vw+igs' -> 'igs'."""
    return name.rsplit("+", 1)[1]

#: what every quasi-static coaxial test needs, for whichever model has it
QUASISTATIC = frozenset({"base", "density", "elasticity", "relaxation", "tg_stationary", "convective"})
#: accepted relative contributions (max |Δσ| / max |σ| of the path, docs/effects.md) of what the scenes leave out,
#: chosen from the audit's calibrated numbers (benchmarks/README.md, "The audit"):
#:
#: * standard effects, 1 %: about the scatter of repeated laboratory element tests. T_g's dynamics change the path
#:   by 1e-6 (the vw-fitted sets) to 0.7 % (the seed-elastic sets, undrained) at laboratory rates: below it.
#:   (Intergranular strain would change vw's path by 11–15 % on monotonic paths and 15–40 % in cycles, but it is a
#:   variant, not an effect left out: VARIANTS; no allowance.)
#: * viscosity, 0.1 %: the viscous stress is not fed back at all, so anything visible is a warning.
#: * the [unverified] extensions, 10 %: alternative laws of unverified provenance rather than missing physics
#:   (ext_density_B changes the path by 4–7 % on the sands' sets); reported, and warned only beyond that.
_ALLOW = {"tg_dynamic": 1e-2, "tg_stationary": 1e-2, "jaumann": 1e-2, "convective": 1e-2,
          "relaxation": 1e-2, "density": 1e-2, "lowp": 1e-2, "viscosity": 1e-3, "ext_density_B": 0.1,
          "ext_alpha1": 0.1}

SCENES: dict[str, Scene] = {}


def _add(scene: Scene) -> None:
    SCENES[scene.name] = scene


for _name, _desc in (
        ("triaxial-drained", "drained triaxial compression/extension (σ_r constant)"),
        ("triaxial-undrained", "undrained triaxial (ε_v = 0)"),
        ("triaxial-constant-p", "drained triaxial at constant p"),
        ("oedometer", "oedometric loading, unloading, reloading (ε_r = 0)"),
        ("cyclic", "cyclic triaxial loading, strain or stress controlled")):
    _add(Scene(_name, _desc, on=QUASISTATIC, why=WHY, allowance=dict(_ALLOW)))
#: simple shear spins the material (W_12 = γ̇/2, docs/dss.md): what the quasi-static scenes run, with the Jaumann rate
_DSS_WHY = dict(WHY, jaumann="simple shear spins the material (W_12 = γ̇/2): the Jaumann terms W·σ − σ·W turn the "
                             "stress with it",
                convective="simple shear spins the material: the convective terms turn the elastic strain with it "
                           "(W·u − u·W), besides their O(|u||D|) part")
for _name, _desc in (
        ("dss-drained", "direct simple shear at constant σ_v (lateral strains zero), monotonic"),
        ("dss-undrained", "direct simple shear at constant volume, monotonic"),
        ("dss-cyclic", "cyclic direct simple shear, strain or stress controlled")):
    _add(Scene(_name, _desc, on=QUASISTATIC | {"jaumann"}, why=_DSS_WHY, allowance=dict(_ALLOW)))
_PROBE = frozenset({"base", "density", "elasticity"})
_add(Scene("moduli", "small-strain moduli: infinitesimal probes of the rate equation at a fixed state", on=_PROBE,
           why=dict(WHY, elasticity="elastic probes: GSH's stiffness is the Hessian of its energy, relaxation plays "
                                    "no part", relaxation="probes at a fixed state: no relaxation",
                    base="probes of the rate equation L:D + N|D| at the state")))
_add(Scene("yield", "limit surfaces and the flow direction on them", on=QUASISTATIC,
           why=dict(WHY, elasticity="the stability cone of GSH's energy (PHYSICS §G3)",
                    relaxation="GSH's flow surface |H⁻¹Λ|_ε = 1 is that of the transient elasticity the lab tests "
                               "run (stationary T_g), with the same effects",
                    base="the bound surface |L⁻¹:N| = 1")))
_add(Scene("rates", "the rate forms side by side: probes of H:D + Λ|D| at a fixed state", on=QUASISTATIC,
           why=dict(WHY, relaxation="GSH's rate form H:D + Λ|D|_ε is that of stationary T_g, with the effects the "
                                    "lab tests run", base="the hypoplastic equation L:D + N|D| at the state")))
_add(Scene("run", "a user path from a TOML file with spin: the models' default effects",
           why=dict(WHY, jaumann="the path spins the material: the Jaumann terms W·σ − σ·W turn the stress with it"),
           allowance=dict(_ALLOW)))
_add(Scene("run-coaxial", "a user path from a TOML file without spin: no Jaumann terms (they vanish exactly)",
           off=frozenset({"jaumann"}), why=WHY, allowance=dict(_ALLOW)))


def get_scene(name: str) -> Scene:
    try:
        return SCENES[name]
    except KeyError:
        raise InputError(f"unknown scene {name!r} (known: {', '.join(SCENES)})") from None


def auto_effects(scene: str | None, cls) -> list[str] | None:
    """The effects 'auto' switches on for a model class in a scene (None: the model's own defaults)."""
    if scene is None:
        return None
    return get_scene(scene).effects_for(cls)


def allowance(scene: str | None, effect: str) -> float:
    if scene is None or scene not in SCENES:
        return 0.0
    return SCENES[scene].allowance.get(effect, 0.0)


def scenes_table() -> str:
    """Text for ``gshlab scenes``: each scene and the effects it switches on and off per model; then, once, why each
    effect is on or off (an effect's first reason holds in every scene not named under another one); then the model
    variants, which no scene switches on."""
    from .models.registry import MODELS

    models = {name: cls for name, cls in MODELS.items() if cls.effects}
    lines = []
    for sc in SCENES.values():
        lines.append(f"{sc.name}: {sc.description}")
        for model, cls in models.items():
            chosen = sc.effects_for(cls)
            on = cls.resolve_effects(chosen)
            off = [e for e in cls.effect_names() if e not in on and e not in VARIANTS]
            lines.append(f"  {model:>9}  on: {', '.join(e for e in cls.effect_names() if e in on) or '-'}")
            lines.append(f"  {'':>9}  off: {', '.join(off) or '-'}")
            allow = [(k, v) for k, v in sc.allowance.items() if k in off]
            if allow:
                lines.append(f"  {'':>9}  accepted contributions of what is off: "
                             + ", ".join(f"{k} {v:g}" for k, v in allow))
        if sc.on is None and not sc.off:
            lines.append("  every model: its default effects")
        own = [e for e, text in sc.why.items() if WHY.get(e) != text]
        lines.append(f"  why: below{f', with its own reasons for {_and(own)}' if own else ''}")
        lines.append("")
    lines.append("why (an effect's first reason holds in every scene not named under it):")
    for eff in dict.fromkeys(e for c in models.values() for e in c.effect_names()):
        reasons: dict[str, list[str]] = {}  # reason -> the scenes that give it, the common reason first
        for sc in SCENES.values():
            if eff in sc.why:
                reasons.setdefault(sc.why[eff], []).append(sc.name)
        for k, (text, where) in enumerate(sorted(reasons.items(), key=lambda r: r[0] != WHY.get(eff))):
            lines.extend(_wrapped(f"{eff:>13}: " if k == 0 else f"{'':>13}  in {', '.join(where)}: ", text))
    variants = [variant_name(model, e) for model, cls in models.items() for e in cls.effect_names() if e in VARIANTS]
    lines.append("")
    lines.append("model variants (no scene and no --effects all switches them on; run one by name, "
                 f"--model {variants[0]}):" if variants else "model variants: none")
    for v in variants:
        what, adds = VARIANTS[variant_effect(v)]
        lines.extend(_wrapped(f"{v:>13}: ", f"{what} ({adds})"))
    return "\n".join(lines).rstrip()


def _and(names: list[str]) -> str:
    return ", ".join(names[:-1]) + " and " + names[-1] if len(names) > 1 else names[0]


def _wrapped(head: str, text: str, width: int = 118) -> list[str]:
    """``head`` + ``text`` wrapped to ``width`` columns, continuation lines indented under the text of the first."""
    import textwrap

    first, *rest = textwrap.wrap(head + text, width, subsequent_indent=" " * 15)
    return ["  " + first, *("  " + r for r in rest)]


#: the standard test of each scene for the saving table: (lab test, keyword arguments)
SCENE_RUNS = {
    "triaxial-drained": ("triaxial", {"axial_strain": 0.2}),
    "triaxial-undrained": ("triaxial", {"drained": False, "axial_strain": 0.05}),
    "triaxial-constant-p": ("triaxial", {"constant_p": True, "axial_strain": 0.1}),
    "oedometer": ("oedometer", {"sigma_max": 500.0, "unload_to": 100.0}),
    "cyclic": ("cyclic", {"cycles": 5, "amplitude": 1e-4}),
    "dss-drained": ("dss", {"gamma_max": 0.1}),
    "dss-undrained": ("dss", {"drained": False, "gamma_max": 0.05}),
    "dss-cyclic": ("dss", {"cyclic": True, "drained": False, "gamma_amplitude": 1e-4, "cycles": 3}),
}

