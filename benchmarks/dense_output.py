"""Output points from the continuous extension: cost and true error against the number of output points.

For every bench scene and model (gshlab.studies.bench.SCENES) and every adaptive tableau method, the path is run with
50, 100 and 1000 output points (spread over its segments in proportion to their duration, at least one each) at
several tolerances; the error at the output points is measured against a converged reference with the same
output points (dopri5 at tol 1e-12), as gshlab.studies.bench.path_error does.

    python benchmarks/dense_output.py [--integrator dopri5] [--scene triaxial] [--json PATH]

Prints one row per run: rhs evaluations, steps, rejected steps, the true error at the output points and the
summed error estimate. Not timed (the cost is the evaluations).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

# timed: the compiled kernels (a cold cache compiles before the clock starts; GSHLAB_JIT=0 times the interpreted ones)
os.environ.setdefault("GSHLAB_JIT", "1")

POINTS = (50, 100, 1000)
TOLS = (1e-4, 1e-6, 1e-8)


def with_points(path, total: int):
    """The path with ``total`` output points spread over its segments in proportion to their duration."""
    from gshlab.engine.path import Path as EPath, Segment

    T = path.duration
    segs = [Segment(s.controls, s.duration, max(1, round(total * s.duration / T)), s.stops, s.spin, s.name, s.cycle,
                    s.steps) for s in path.segments]
    return EPath(segs, path.name)


def measure(scenes=None, integrators=("dopri5", "sdirk4", "fehlberg23", "richardson"), tols=TOLS, points=POINTS,
            log=print):
    from gshlab.studies.bench import SCENES, path_error
    from gshlab.engine.driver import simulate

    rows = []
    for scene in SCENES:
        if scenes and scene.name not in scenes:
            continue
        for bm in scene.models:
            if not bm.available():
                continue
            model = bm.build()
            start = scene.start(bm, model)
            for n in points:
                path = with_points(scene.path(), n)
                ref = simulate(model, path, start, integrator="dopri5", tol=1e-12)
                for integ in integrators:
                    for tol in tols:
                        if integ in ("fehlberg23", "richardson") and (tol < 1e-6 or scene.stiff):
                            continue  # second order: seconds to minutes per run
                        r = simulate(model, path, start, integrator=integ, tol=tol)
                        ok = r.stopped == ref.stopped or (r.stopped and ref.stopped and
                                                          r.stopped.reason == ref.stopped.reason)
                        err = path_error(r, ref) if ok and len(r.t) == len(ref.t) else float("nan")
                        row = {"scene": scene.name, "model": bm.label, "integrator": integ, "tol": tol,
                               "points": len(r.t) - 1, "rhs_evals": r.stats.rhs_evals, "steps": r.stats.steps,
                               "rejected": r.stats.rejected, "error": err,
                               "error_estimate": r.stats.error_estimate}
                        rows.append(row)
                        log(f"{scene.name:>9} {bm.label:>14} {integ:>10} tol {tol:.0e} points {row['points']:5d}: "
                            f"rhs {row['rhs_evals']:7d} steps {row['steps']:6d} rejected {row['rejected']:4d} "
                            f"error {err:.2e} estimate {row['error_estimate']:.1e}")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", action="append", default=None)
    ap.add_argument("--integrator", action="append", default=None)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    kw = {"integrators": tuple(args.integrator)} if args.integrator else {}
    rows = measure(args.scene, log=lambda m: print(m, flush=True), **kw)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    bad = [r for r in rows if not r["error"] <= r["tol"]]
    print(f"{len(rows)} runs; error above tol in {len(bad)}", file=sys.stderr)


if __name__ == "__main__":
    main()
