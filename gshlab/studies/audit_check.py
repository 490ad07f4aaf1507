"""The audit against the truth, and what simulating only the needed effects saves (``gshlab bench``'s audit table).

For each lab scene's standard test (:data:`gshlab.scenes.SCENE_RUNS`) and each model: the run as the scene makes it
(``effects="auto"``), audited; for every effect it left out, the **rerun** with that effect switched on as a user
would ask for it (``effects="auto,NAME"``), and for every model variant the audit sized (``vw+igs``:
``variant_changes``), the run of that variant (``model="vw+igs"``); each rerun's **relative contribution**
(:func:`path_change`, docs/effects.md) against the audit's **estimate** (column ``kind``: ``dropped`` or
``variant``); and the run with every effect on (``effects="all"``), for what the scene's choice saves: its seconds
and right-hand sides against those of auto plus the audit.

An estimate is **within bounds** where it is within a factor 3 of the rerun value (rerun above 1e-3) or below 3e-3
(rerun at most 1e-3). The viscous stress is never fed back, so no rerun exists for ``viscosity``, and a test may
refuse a rerun (DSS's default K0 needs a limit surface, which GSH with ``ext_alpha1`` does not have): such rows give
the estimate alone (within = empty).
"""
from __future__ import annotations

import contextlib
import io

import numpy as np

#: the bounds an estimate must keep (module docstring)
FACTOR, FLOOR, SMALL = 3.0, 1e-3, 3e-3

COLUMNS = ["scene", "model", "effect", "kind", "estimate", "rerun", "ratio", "within_bounds", "seconds_auto",
           "audit_seconds", "rhs_auto", "audit_rhs", "seconds_all", "rhs_all", "effects_auto", "effects_all"]


def path_change(off, on) -> float:
    """The relative contribution (SPEC): max over the rows both runs have of ‖σ_on − σ_off‖ / max ‖σ_off‖ (Frobenius
    norms of the full tensors); where the run without the effect stopped at a limit, not its last row (the strain
    rate diverges there; the audit leaves it out too)."""
    n = min(len(off.t), len(on.t))
    if off.stopped is not None and off.stopped.kind == "limit" and len(off.t) > 2:
        n = min(n, len(off.t) - 1)
    a, b = off.stress[:n], on.stress[:n]
    top = float(np.linalg.norm(a, axis=1).max())
    return float(np.linalg.norm(b - a, axis=1).max()) / top if top > 0.0 else 0.0


def within_bounds(estimate: float, rerun: float | None) -> bool | None:
    """Module docstring; None where there is no rerun."""
    if rerun is None:
        return None
    if rerun > FLOOR:
        return bool(1.0 / FACTOR <= estimate / rerun <= FACTOR)
    return bool(estimate < SMALL)


def rerun_options(model, effects, effect) -> dict:
    """The options that switch ``effect`` on as a user would: a model variant's effect by the variant's name
    (``model="vw+igs"``); else ``effects`` with it added (``auto,NAME``; an explicit list: the model's effects with
    NAME on, :meth:`Model.effects_with`)."""
    from ..scenes import VARIANTS, variant_name

    if effect in VARIANTS:
        return {"model": variant_name(model.label, effect)}
    if not effects or effects == "auto":
        return {"effects": f"auto,{effect}"}
    return {"effects": ",".join(sorted(model.effects_with(effect)))}


def quiet_run(test: str, options: dict):
    """The lab test's first result (its warnings kept off the terminal: they are in ``Result.warnings``)."""
    from ..tests_lab.catalog import TESTS

    with contextlib.redirect_stderr(io.StringIO()):
        return TESTS[test].lab_run(dict(options), "api").results[0]


def _run_fields(label: str, off) -> dict:
    """The columns of a row that belong to the run (not to one effect): its cost and effects."""
    return {"scene": label, "model": off.model.label, "seconds_auto": off.stats.seconds,
            "audit_seconds": off.stats.audit_seconds, "rhs_auto": off.stats.rhs_evals,
            "audit_rhs": off.stats.audit_rhs_evals, "effects_auto": ",".join(sorted(off.model.effects_on))}


def effect_rows(label: str, test: str, options: dict, off=None) -> list[dict]:
    """One row per effect the run of ``test`` with ``options`` (``off``, made here unless given) left out, and per
    model variant the audit sized: estimate, rerun, ratio, within bounds, and the run's seconds and audit seconds."""
    from ..errors import InputError
    from ..scenes import variant_effect

    off = quiet_run(test, options) if off is None else off
    rows = []
    estimates = [(effect, "dropped", est) for effect, est in off.dropped.items()]
    estimates += [(variant_effect(name), "variant", est) for name, est in off.variant_changes.items()]
    for effect, kind, est in estimates:
        rerun = None
        if effect != "viscosity":
            try:
                on = quiet_run(test, dict(options, **rerun_options(off.model, options.get("effects"), effect)))
            except InputError:  # the test refuses the model with it (GSH with ext_alpha1 has no limit surface
                on = None       # for DSS's default K0): no rerun to compare with
            rerun = None if on is None else path_change(off, on)
        rows.append(dict(_run_fields(label, off), effect=effect, kind=kind, estimate=est, rerun=rerun,
                         ratio=est / rerun if rerun else None, within_bounds=within_bounds(est, rerun)))
    return rows


def median_seconds(make, repeat: int) -> dict:
    """{seconds_auto, audit_seconds}: the medians over ``repeat`` runs made by ``make()`` (a fresh, audited result
    each); a single run of a millisecond scatters by tens of per cent on a shared machine."""
    runs = [make() for _ in range(repeat)]
    return {"seconds_auto": float(np.median([r.stats.seconds for r in runs])),
            "audit_seconds": float(np.median([r.stats.audit_seconds for r in runs]))}


def audit_table(models=("gsh", "vw", "kolymbas"), scenes=None, material: str = "karlsruhe", log=None,
                repeat: int = 1):
    """The table of the module docstring (pandas.DataFrame, :data:`COLUMNS`): one row per scene, model and effect
    left out (a model that left nothing out gets one row with effect empty, for its cost). ``repeat`` > 1: the
    seconds of the run, its audit and the run with every effect on are medians over that many runs. The times are
    of the compiled kernels (gshlab.jit.activate), as the bench's."""
    import pandas as pd

    from .. import jit
    from ..materials import MATERIALS
    from ..scenes import SCENE_RUNS

    jit.activate()
    rows = []
    for scene in scenes or SCENE_RUNS:
        test, kw = SCENE_RUNS[scene]
        for model in models:
            opts = dict(kw, model=model)
            if model in MATERIALS[material].params:
                opts["material"] = material
            off = quiet_run(test, opts)
            mine = effect_rows(scene, test, opts, off) or [dict(_run_fields(scene, off), effect="", kind="",
                                                                estimate=None, rerun=None, ratio=None,
                                                                within_bounds=None)]
            full = quiet_run(test, dict(opts, effects="all"))
            cost = {"seconds_all": full.stats.seconds, "rhs_all": full.stats.rhs_evals,
                    "effects_all": ",".join(sorted(full.model.effects_on))}
            if repeat > 1:
                cost.update(median_seconds(lambda: quiet_run(test, opts), repeat))
                cost["seconds_all"] = median_seconds(lambda: quiet_run(test, dict(opts, effects="all")),
                                                     repeat)["seconds_auto"]
            for r in mine:
                r.update(cost)
            rows.extend(mine)
            if log:
                r = mine[0]
                worst = [x for x in mine if x["within_bounds"] is False]
                log(f"  {scene}/{r['model']}: auto {r['seconds_auto'] * 1e3:.2f} ms + audit "
                    f"{r['audit_seconds'] * 1e3:.2f} ms against all {r['seconds_all'] * 1e3:.2f} ms; "
                    + ", ".join(f"{'+' * (x['kind'] == 'variant')}{x['effect']} {x['estimate']:.1e}/{x['rerun']:.1e}"
                                for x in mine if x["rerun"] is not None)
                    + (f"  OUT OF BOUNDS: {', '.join(x['effect'] for x in worst)}" if worst else ""))
    return pd.DataFrame(rows, columns=COLUMNS)


def summary(df) -> str:
    """One paragraph: how many estimates are within bounds, and what auto + audit cost against all."""
    checked = df[df.within_bounds.notna()]
    runs = df.drop_duplicates(["scene", "model"])
    auto = float((runs.seconds_auto + runs.audit_seconds).sum())
    audit = float(runs.audit_seconds.sum())
    full = float(runs.seconds_all.sum())
    return (f"audit: {int(checked.within_bounds.astype(bool).sum())} of {len(checked)} estimates within a factor "
            f"{FACTOR:g} of the rerun (or below {SMALL:g} where the rerun is below {FLOOR:g}); the scenes' standard "
            f"tests cost {auto * 1e3:.1f} ms with auto + audit (the audit {audit * 1e3:.1f} ms of it) against "
            f"{full * 1e3:.1f} ms with every effect on")
