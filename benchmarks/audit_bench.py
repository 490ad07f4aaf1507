"""The audit against the truth: for every case and every effect the run left out, the audit's estimate of what the
effect would have changed (``dropped``; for a model variant such as vw+igs, ``variant_changes``) against the rerun
with the effect switched on, and what the estimate cost.

    python benchmarks/audit_bench.py                  # every case (about a minute)
    python benchmarks/audit_bench.py --quick          # a subset
    python benchmarks/audit_bench.py --json out.json  # the rows as JSON
    python benchmarks/audit_bench.py --repeat 1       # each run timed once (default: the median of 5 more)
    python benchmarks/audit_bench.py --scenes         # the lab scenes' tables of benchmarks/README.md (Markdown)

The relative contribution (SPEC, docs/effects.md) is max over the output rows of |σ_on − σ_off| / max |σ_off|
(Frobenius norms of the full stress tensors), over the rows both runs have. The rerun is the same path with the
effect switched on: ``--effects auto,NAME`` (the run of ``vw+igs`` for intergranular strain) for the lab tests, the
bench model with the effect added for the bench scenes (gshlab.studies.bench.SCENES). A row passes when the estimate is
within a factor 3 of the rerun where the rerun exceeds 1e-3, and below 3e-3 where it does not. The viscous stress is
never fed back (no rerun exists): its rows report the estimate alone. ``audit_s`` is the audit of the whole run (all
its left-out effects), ``run_s`` the run's own integration (``seconds``), both from the same runs: the medians
of ``--repeat`` more runs of the case (default 5).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

# timed: the compiled kernels (a cold cache compiles before the clock starts; GSHLAB_JIT=0 times the interpreted ones)
os.environ.setdefault("GSHLAB_JIT", "1")

from gshlab.studies.audit_check import effect_rows, median_seconds, path_change, quiet_run, within_bounds

#: lab cases: (name, test, model, options); every effect the model leaves out is checked
K = {"material": "karlsruhe"}
G = {"material": "karlsruhe-gshfit"}
LAB_CASES = [
    # the issue's cases
    ("vw triaxial (quick start)", "triaxial", "vw", K),
    ("vw undrained cycles ±5e-5", "cyclic", "vw", dict(K, amplitude=5e-5)),
    ("gsh drained strain cycles ±3e-5 (seed-elastic)", "cyclic", "gsh", dict(K, amplitude=3e-5, drained=True)),
    # long monotonic paths, dense and loose states
    ("vw undrained triaxial, dense", "triaxial", "vw", dict(K, drained=False, axial_strain=0.05, e0=0.6)),
    ("vw undrained triaxial, loose", "triaxial", "vw", dict(K, drained=False, axial_strain=0.05, e0=0.9)),
    ("vw drained triaxial, loose", "triaxial", "vw", dict(K, e0=0.9)),
    ("vw drained extension", "triaxial", "vw", dict(K, compression=False, axial_strain=0.1)),
    ("vw constant-p triaxial", "triaxial", "vw", dict(K, constant_p=True, axial_strain=0.1)),
    ("kolymbas drained triaxial", "triaxial", "kolymbas", {}),
    ("gsh drained triaxial (seed-elastic)", "triaxial", "gsh", K),
    ("gsh drained triaxial (its default material, ham-river)", "triaxial", "gsh", {}),
    ("gsh undrained triaxial (seed-elastic)", "triaxial", "gsh", dict(K, drained=False, axial_strain=0.05)),
    ("gsh undrained triaxial (vw-fitted)", "triaxial", "gsh", dict(G, drained=False, axial_strain=0.05)),
    # reversals
    ("vw oedometer load-unload-reload", "oedometer", "vw", dict(K, sigma_max=500.0, unload_to=100.0, reload_to=800.0)),
    ("vw drained strain cycles ±1e-3", "cyclic", "vw", dict(K, amplitude=1e-3, drained=True, cycles=5)),
    ("vw drained strain cycles ±1e-4", "cyclic", "vw", dict(K, amplitude=1e-4, drained=True)),
    ("vw drained stress cycles q ±30 kPa", "cyclic", "vw", dict(K, control="stress", q_amplitude=30.0, drained=True,
                                                                cycles=3)),
    ("gsh oedometer (seed-elastic)", "oedometer", "gsh", dict(K, sigma_max=500.0, unload_to=100.0)),
    ("gsh oedometer (vw-fitted)", "oedometer", "gsh", dict(G, sigma_max=500.0, unload_to=100.0)),
    ("gsh drained strain cycles ±3e-5 (vw-fitted)", "cyclic", "gsh", dict(G, amplitude=3e-5, drained=True)),
    # spin: the user leaves the Jaumann / convective terms out of simple shear
    ("vw DSS without jaumann", "dss", "vw", dict(K, gamma_max=0.05, k0=0.5, effects="base,density")),
    ("kolymbas DSS without jaumann", "dss", "kolymbas", dict(gamma_max=0.05, k0=0.5, effects="base")),
    ("gsh DSS without convective", "dss", "gsh", dict(G, gamma_max=0.05, k0=0.5,
                                                      effects="elasticity,relaxation,tg_stationary,density")),
    # the standard effects left out by an explicit list
    ("vw triaxial without density", "triaxial", "vw", dict(K, axial_strain=0.05, effects="base")),
    ("gsh triaxial without density (vw-fitted)", "triaxial", "gsh",
     dict(G, axial_strain=0.05, effects="elasticity,relaxation,tg_stationary,convective")),
    ("gsh triaxial without convective (vw-fitted)", "triaxial", "gsh",
     dict(G, axial_strain=0.05, effects="elasticity,relaxation,tg_stationary,density")),
]
#: the quick subset: one case per kind of estimate, a few seconds in all (tests/test_audit.py checks its own list)
QUICK = ("vw triaxial (quick start)", "vw undrained cycles ±5e-5", "gsh drained strain cycles ±3e-5 (seed-elastic)",
         "vw oedometer load-unload-reload", "vw DSS without jaumann", "gsh undrained triaxial (vw-fitted)",
         "gsh triaxial without density (vw-fitted)")
QUICK_BENCH = ("triaxial",)


def _row(case, model, effect, est, off, on, scene=""):
    rerun = path_change(off, on) if on is not None else None
    return {"case": case, "scene": scene, "model": model, "effect": effect, "estimate": est, "rerun": rerun,
            "ratio": (est / rerun if rerun else None), "ok": within_bounds(est, rerun),
            "audit_s": off.stats.audit_seconds, "run_s": off.stats.seconds, "audit_rhs": off.stats.audit_rhs_evals,
            "run_rhs": off.stats.rhs_evals}


def median_costs(make, repeat: int) -> dict:
    """The median run and audit seconds of ``repeat`` runs made by ``make()`` (gshlab.studies.audit_check)."""
    m = median_seconds(make, repeat)
    return {"run_s": m["seconds_auto"], "audit_s": m["audit_seconds"]}


def lab_rows(name, test, model, options, repeat=1):
    options = dict(options, model=model)
    rows = effect_rows(name, test, options)
    cost = median_costs(lambda: quiet_run(test, options), repeat) if rows and repeat > 1 else {}
    return [dict({"case": name, "scene": "", "model": r["model"], "effect": r["effect"], "estimate": r["estimate"],
                  "rerun": r["rerun"], "ratio": r["ratio"], "ok": r["within_bounds"], "audit_s": r["audit_seconds"],
                  "run_s": r["seconds_auto"], "audit_rhs": r["audit_rhs"], "run_rhs": r["rhs_auto"]}, **cost)
            for r in rows]


def bench_rows(scenes=None, repeat=1):
    """Every bench scene and model: the run as the bench makes it, audited; the rerun with each left-out effect."""
    from gshlab.engine.driver import simulate
    from gshlab.scenes import variant_effect
    from gshlab.studies.bench import SCENES
    from gshlab.tests_lab.common import audit, build_model

    rows = []
    for scene in SCENES:
        if scenes is not None and scene.name not in scenes:
            continue
        path = scene.path()
        for bm in scene.models:
            if not bm.available():
                continue
            model = bm.build()
            start = scene.start(bm, model)
            def audited():
                res = simulate(model, path, start)
                audit(res, None, auto=False)
                return res

            off = audited()
            estimates = dict(off.dropped)  # and a model variant's (vw+igs) under its effect's name
            estimates.update({variant_effect(name): v for name, v in off.variant_changes.items()})
            cost = median_costs(audited, repeat) if estimates and repeat > 1 else {}
            for effect, est in estimates.items():
                if effect == "viscosity":
                    rows.append(dict(_row(f"bench {scene.name}", bm.label, effect, est, off, None, scene.name),
                                     **cost))
                    continue
                on_effects = sorted(model.effects_with(effect))
                twin = build_model(model.name, bm.material, dict(bm.params), on_effects)
                on = simulate(twin, path, start)
                rows.append(dict(_row(f"bench {scene.name}", bm.label, effect, est, off, on, scene.name), **cost))
    return rows


def table(quick: bool = False, repeat: int = 1) -> list[dict]:
    import gshlab

    gshlab.triaxial(model="vw", axial_strain=1e-3, points=2)  # load the kernels before timing anything
    rows = bench_rows(QUICK_BENCH if quick else None, repeat)
    for name, test, model, options in LAB_CASES:
        if quick and name not in QUICK:
            continue
        rows.extend(lab_rows(name, test, model, options, repeat))
    return rows


def _fmt(x, spec):
    return "—" if x is None else format(x, spec)


def print_table(rows, out=sys.stdout):
    print(f"{'case':50s} {'model':15s} {'effect':14s} {'estimate':>9s} {'rerun':>9s} {'ratio':>6s}  ok   "
          f"{'audit ms':>8s} {'run ms':>7s} {'audit rhs':>9s} {'run rhs':>7s}", file=out)
    for r in rows:
        ok = "—" if r["ok"] is None else ("yes" if r["ok"] else "NO")
        print(f"{r['case'][:50]:50s} {r['model']:15s} {r['effect']:14s} {_fmt(r['estimate'], '9.2e')} "
              f"{_fmt(r['rerun'], '9.2e')} {_fmt(r['ratio'], '6.2f')}  {ok:4s} {r['audit_s'] * 1e3:8.2f} "
              f"{r['run_s'] * 1e3:7.2f} {r['audit_rhs']:9d} {r['run_rhs']:7d}", file=out)
    checked = [r for r in rows if r["ok"] is not None]
    runs = {(r["case"], r["model"]): r for r in rows}.values()
    dearer = [r for r in runs if r["audit_s"] > r["run_s"]]
    more_rhs = [r for r in runs if r["audit_rhs"] > r["run_rhs"]]
    print(f"\n{sum(r['ok'] for r in checked)} of {len(checked)} estimates within the bounds; audit dearer than "
          f"the run in {len(dearer)} of {len(runs)} runs"
          + (": " + ", ".join(f"{r['case']} ({r['audit_s'] * 1e3:.2f} > {r['run_s'] * 1e3:.2f} ms)" for r in dearer)
             if dearer else "")
          + f"; more right-hand sides than the run in {len(more_rhs)}; in all: audit "
            f"{sum(r['audit_s'] for r in runs) * 1e3:.1f} ms against the runs' "
            f"{sum(r['run_s'] for r in runs) * 1e3:.1f} ms",
          file=out)


def _g(x) -> str:
    return f"{x:.2g}" if x >= 1e-3 else f"{x:.1e}"


def scene_tables(repeat: int, out=sys.stdout) -> None:
    """The lab scenes' tables of benchmarks/README.md ("The audit against the rerun"), as Markdown: every estimate
    that is not an exact zero against its rerun, then per scene and model the cost of auto + audit against every
    effect on (medians of ``repeat`` runs)."""
    from gshlab.studies.audit_check import audit_table, summary

    t = audit_table(repeat=repeat)
    shown = t[t.rerun.notna() & (t.estimate > 0.0)]
    print("| scene | model | effect | estimate | rerun | estimate / rerun |\n|---|---|---|---|---|---|", file=out)
    for r in shown.itertuples():
        print(f"| {r.scene} | {r.model} | {r.effect} | {_g(r.estimate)} | {_g(r.rerun)} | {r.ratio:.2f} |", file=out)
    print("\n| scene | model | run ms | audit ms | run rhs | audit rhs | all ms | all rhs |\n"
          "|---|---|---|---|---|---|---|---|", file=out)
    runs = t.drop_duplicates(["scene", "model"])
    for r in runs.itertuples():
        print(f"| {r.scene} | {r.model} | {r.seconds_auto * 1e3:.2f} | {r.audit_seconds * 1e3:.2f} | {r.rhs_auto} | "
              f"{r.audit_rhs} | {r.seconds_all * 1e3:.2f} | {r.rhs_all} |", file=out)
    dearer = runs[runs.audit_seconds > runs.seconds_auto]
    print(f"\n{summary(t)}; the audit costs more wall time than the run in {len(dearer)} of {len(runs)}"
          + (": " + ", ".join(f"{r.scene}/{r.model} ({r.audit_seconds * 1e3:.2f} > {r.seconds_auto * 1e3:.2f} ms)"
                              for r in dearer.itertuples()) if len(dearer) else ""), file=out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="one case per kind of estimate")
    ap.add_argument("--json", help="write the rows here")
    ap.add_argument("--repeat", type=int, default=5,
                    help="time each audited run this many more times; its cost columns are the medians (default 5)")
    ap.add_argument("--scenes", action="store_true",
                    help="print the lab scenes' Markdown tables of benchmarks/README.md instead")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    tic = time.perf_counter()
    if args.scenes:
        scene_tables(args.repeat)
        print(f"({time.perf_counter() - tic:.0f} s)")
        return 0
    rows = table(args.quick, args.repeat)
    print_table(rows)
    print(f"({time.perf_counter() - tic:.0f} s)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0 if all(r["ok"] is not False for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
