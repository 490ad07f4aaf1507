"""Speed of gshlab on this machine: cost per right-hand side and per step for each model, the vw drained triaxial
against a straightforward scipy implementation (benchmarks/scipy_baseline.py) in the same run, the CLI end to end,
and the throughput of many element tests in one and in two processes.

    python benchmarks/speed.py [--quick] [--json benchmarks/results/speed.json]

Every timing is CPU time (process time) or, for the CLI, wall time of a fresh process; the best of several repeats,
after the kernels were loaded once (the numba cache is warm: run the test suite or any command once before).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# timed: the compiled kernels (a cold cache compiles before the clock starts; GSHLAB_JIT=0 times the interpreted ones)
os.environ.setdefault("GSHLAB_JIT", "1")

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))


def best_of(fn, repeat):
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t0)
    return best, out


# ---------------------------------------------------------------------------------------------- per model
MODEL_CASES = [  # label, model name, igs, material
    ("elastic", "elastic", False, None),
    ("hypoelastic", "hypoelastic", False, None),
    ("relaxation", "relaxation", False, None),
    ("kolymbas", "kolymbas", False, None),
    ("vw", "vw", False, None),
    ("vw+igs", "vw", True, None),
    ("gsh", "gsh", False, None),
]


def rhs_loop_cost(model, path, start, n=200_000, repeat=7):
    """ns per compiled rhs evaluation at the start state, measured in a compiled loop (no stepping)."""
    import numba

    from gshlab.engine.driver import build_problem, initial_vector
    from gshlab.engine.rhs import make_work, rhs

    y = initial_vector(model, start)
    cp = build_problem(model, path.segments[0], y).control

    @numba.njit
    def loop(cp, y, n):
        D = np.zeros(6)
        dy = np.empty(y.size)
        work = make_work(y.size - 7)
        y0 = y[6]
        for i in range(n):
            y[6] = y0 * (1.0 + 1e-12 * (i % 7))  # defeat hoisting; stays at the same state to round-off
            rhs(cp, y, D, dy, work)
        return dy

    loop(cp, y.copy(), 10)
    t, _ = best_of(lambda: loop(cp, y.copy(), n), repeat)
    return t / n * 1e9


def per_model(repeat):
    from gshlab.engine.driver import simulate
    from gshlab.models.registry import MODELS
    from gshlab.tests_lab.common import build_model, start_state
    from gshlab.tests_lab.triaxial import triaxial_path

    rows = []
    path = triaxial_path(drained=True, axial_strain=0.2, points=100)
    for label, name, igs, material in MODEL_CASES:
        if name not in MODELS:
            continue
        model = build_model(name + ("+igs" if igs else ""), material)
        start = start_state({"p0": 100.0}, model, material)
        simulate(model, path, start, tol=1e-6)
        runs = []
        for _ in range(repeat):
            runs.append(simulate(model, path, start, tol=1e-6))
        r = min(runs, key=lambda x: x.stats.seconds)
        st = r.stats
        rows.append({"model": label, "steps": st.steps, "rhs_evals": st.rhs_evals,
                     "integration_ms": st.seconds * 1e3, "us_per_rhs_in_run": st.seconds / st.rhs_evals * 1e6,
                     "us_per_step": st.seconds / max(st.steps, 1) * 1e6,
                     "ns_per_rhs_loop": rhs_loop_cost(model, path, start), "stopped": r.stopped is not None})
    return rows


# ---------------------------------------------------------------------------------------------- vs scipy
def against_scipy(repeat):
    from scipy_baseline import drained_triaxial, to_mandel_rows

    from gshlab.engine.driver import simulate
    from gshlab.materials import vw_params
    from gshlab.tests_lab.common import build_model, start_state
    from gshlab.tests_lab.triaxial import run_triaxial, triaxial_path

    par = vw_params("karlsruhe", igs=False)
    ref = run_triaxial(model="vw", tol=1e-12).results[0]
    scale_s = np.linalg.norm(ref.stress, axis=1).max()
    scale_e = np.linalg.norm(ref.strain, axis=1).max()

    def err(stress, strain):
        return max(np.linalg.norm(stress - ref.stress, axis=1).max() / scale_s,
                   np.linalg.norm(strain - ref.strain, axis=1).max() / scale_e)

    scipy_rows = []
    for rtol in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9):
        best = math.inf
        for _ in range(max(1, repeat // 2)):
            _, sig, eps, _, s, n = drained_triaxial(par, rtol=rtol)
            best = min(best, s)
        scipy_rows.append({"rtol": rtol, "error": err(to_mandel_rows(sig), to_mandel_rows(eps)), "seconds": best,
                           "rhs_evals": n})
    model = build_model("vw")
    path = triaxial_path(drained=True, axial_strain=0.2, points=100)
    start = start_state({"p0": 100.0}, model, None)
    own = []
    for integ, tols in (("dopri5", (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)), ("scipy-RK45", (1e-5, 1e-6, 1e-7, 1e-8))):
        for tol in tols:
            def run(integ=integ, tol=tol):
                return simulate(model, path, start, integrator=integ, tol=tol)

            # end to end as a user calls it: model and path exist, simulate() is timed (includes its Python);
            # engine_seconds: the integration alone as the run reports it (RunStats.seconds, wall time)
            s, r = best_of(run, repeat)
            engine = min(run().stats.seconds for _ in range(repeat))
            own.append({"integrator": integ, "tol": tol, "error": err(r.stress, r.strain), "seconds": s,
                        "engine_seconds": engine, "rhs_evals": r.stats.rhs_evals, "steps": r.stats.steps})

    def cheapest(rows, target):
        ok = [r for r in rows if r["error"] <= target]
        return min(ok, key=lambda r: r["seconds"]) if ok else None

    out = {"scipy_straightforward": scipy_rows, "gshlab": own, "matched": {},
           "api_call": api_call(scipy_rows, own, repeat)}
    for target in (1e-4, 1e-6, 1e-8):
        a = cheapest(scipy_rows, target)
        b = cheapest([r for r in own if r["integrator"] == "dopri5"], target)
        if a and b:
            out["matched"][f"{target:.0e}"] = {"scipy_seconds": a["seconds"], "scipy_rtol": a["rtol"],
                                               "gshlab_seconds": b["seconds"], "gshlab_tol": b["tol"],
                                               "ratio": a["seconds"] / b["seconds"],
                                               "gshlab_engine_seconds": b["engine_seconds"],
                                               "engine_ratio": a["seconds"] / b["engine_seconds"]}
    return out


def api_call(scipy_rows, own, repeat):
    """The user-facing call as a researcher scripts it, ``gshlab.triaxial(model="vw", tol=1e-6)`` — option checks,
    model and path, the integration, the audit of the left-out effects and the DataFrame — against the scipy
    baseline at the same tolerance (rtol 1e-6) and at the same accuracy (its cheapest run at least as accurate as the
    call, whose run is the dopri5 tol 1e-6 row of ``own``), all timed in this process; and the same call with the
    audit off (its cost, the difference)."""
    import contextlib
    import io

    import gshlab
    from gshlab.tests_lab.common import audit_disabled

    def call():
        with contextlib.redirect_stderr(io.StringIO()):  # the igs warning
            return gshlab.triaxial(model="vw", tol=1e-6)

    call()
    with_audit, df = best_of(call, 5 * repeat)
    with audit_disabled():
        without, _ = best_of(call, 5 * repeat)
    scipy_s = next(r["seconds"] for r in scipy_rows if r["rtol"] == 1e-6)
    meta = df.attrs["gshlab"]["runs"][0]
    error = next(r["error"] for r in own if r["integrator"] == "dopri5" and r["tol"] == 1e-6)
    match = min((r for r in scipy_rows if r["error"] <= error), key=lambda r: r["seconds"], default=None)
    return {"call": 'gshlab.triaxial(model="vw", tol=1e-6)', "seconds": with_audit, "seconds_no_audit": without,
            "run_seconds": meta["seconds"], "audit_seconds": meta["audit_seconds"], "rows": len(df), "error": error,
            "scipy_rtol": 1e-6, "scipy_seconds": scipy_s, "ratio": scipy_s / with_audit,
            "scipy_matched_rtol": match and match["rtol"], "scipy_matched_seconds": match and match["seconds"],
            "ratio_matched": match and match["seconds"] / with_audit}


# ---------------------------------------------------------------------------------------------- CLI
def cli_end_to_end(n=10):
    from gshlab.models.registry import MODELS

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cases = [["--model", "vw"]]
    if "gsh" in MODELS:
        cases.append([])  # the default models (gsh, vw)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for extra in cases:
            cmd = [sys.executable, "-m", "gshlab", "triaxial", *extra, "--csv", str(Path(tmp) / "t.csv")]
            subprocess.run(cmd, env=env, check=True, capture_output=True)  # warm the cache
            walls = []
            for _ in range(n):
                t0 = time.perf_counter()
                subprocess.run(cmd, env=env, check=True, capture_output=True)
                walls.append(time.perf_counter() - t0)
            out.append({"command": "gshlab triaxial " + " ".join(extra) + " --csv t.csv", "min_s": min(walls),
                        "median_s": statistics.median(walls), "runs": n})
    return out


# ---------------------------------------------------------------------------------------------- throughput
def _chunk(args):
    """One worker's share: (param sets, starts) → number of finished runs (all in this process)."""
    params, starts = args
    from gshlab.tests_lab.batch import batch_table, triaxial_batch

    res, keys = triaxial_batch("vw", params, starts)
    batch_table(res, keys)  # the table a sweep would write
    return sum(r.stopped is None for r in res), len(res)


def throughput(n_runs=10_000, jobs=(1, 2)):
    """n_runs vw drained triaxials to 20 % (100 output points, dopri5 tol 1e-5), grid of hs × p0 × e0."""
    import multiprocessing as mp

    k = round(n_runs ** (1 / 3))
    hs = [{"hs": float(h)} for h in np.linspace(3000.0, 8000.0, k)]
    starts = [(float(p), float(e)) for p in np.linspace(50.0, 400.0, k) for e in np.linspace(0.62, 0.78, k)]
    total = len(hs) * len(starts)
    out = []
    for nj in jobs:
        chunks = [(hs[i::nj * 4], starts) for i in range(nj * 4)]
        chunks = [c for c in chunks if c[0]]
        ctx = mp.get_context("spawn")
        t0 = time.perf_counter()
        with ctx.Pool(nj) as pool:
            done = pool.map(_chunk, chunks)
        wall = time.perf_counter() - t0
        ok = sum(d[0] for d in done)
        out.append({"jobs": nj, "runs": total, "completed": ok, "wall_s": wall, "runs_per_minute": total / wall * 60,
                    "note": "wall time including process start and kernel loading in each worker"})
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, 2000 runs for the throughput")
    ap.add_argument("--json", default=str(HERE / "results" / "speed.json"))
    args = ap.parse_args(argv)
    repeat = 3 if args.quick else 7
    from gshlab import jit

    report = {"backend": jit.backend(), "cpu_count": os.cpu_count(), "python": sys.version.split()[0]}
    print("per model ...", flush=True)
    report["per_model"] = per_model(repeat)
    print("against scipy ...", flush=True)
    report["against_scipy"] = against_scipy(repeat)
    print("CLI ...", flush=True)
    report["cli"] = cli_end_to_end(5 if args.quick else 10)
    print("throughput ...", flush=True)
    report["throughput"] = throughput(2000 if args.quick else 10_000)
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    print(markdown(report))


def markdown(rep) -> str:
    lines = ["| model | steps | rhs evals | µs per rhs (in the run) | µs per step | ns per rhs (compiled loop) |",
             "|---|---|---|---|---|---|"]
    for r in rep["per_model"]:
        lines.append(f"| {r['model']} | {r['steps']} | {r['rhs_evals']} | {r['us_per_rhs_in_run']:.2f} | "
                     f"{r['us_per_step']:.1f} | {r['ns_per_rhs_loop']:.0f} |")
    lines += ["", "| implementation | setting | error | CPU ms | engine ms | rhs evals |", "|---|---|---|---|---|---|"]
    for r in rep["against_scipy"]["scipy_straightforward"]:
        lines.append(f"| scipy straightforward (RK45, NumPy rhs) | rtol {r['rtol']:.0e} | {r['error']:.1e} | "
                     f"{r['seconds'] * 1e3:.1f} | | {r['rhs_evals']} |")
    for r in rep["against_scipy"]["gshlab"]:
        lines.append(f"| gshlab {r['integrator']} | tol {r['tol']:.0e} | {r['error']:.1e} | {r['seconds'] * 1e3:.2f} | "
                     f"{r['engine_seconds'] * 1e3:.2f} | {r['rhs_evals']} |")
    lines += ["", "| target error | scipy (cheapest meeting it) | gshlab dopri5 (cheapest meeting it) | ratio | "
              "ratio, engine only |", "|---|---|---|---|---|"]
    for k, m in rep["against_scipy"]["matched"].items():
        lines.append(f"| ≤ {k} | {m['scipy_seconds'] * 1e3:.1f} ms (rtol {m['scipy_rtol']:.0e}) | "
                     f"{m['gshlab_seconds'] * 1e3:.2f} ms (tol {m['gshlab_tol']:.0e}) | {m['ratio']:.0f}× | "
                     f"{m['engine_ratio']:.0f}× |")
    a = rep["against_scipy"]["api_call"]
    matched = (f"{a['scipy_matched_seconds'] * 1e3:.1f} ms (rtol {a['scipy_matched_rtol']:.0e}): "
               f"1/{a['ratio_matched']:.0f}" if a["ratio_matched"] else "none as accurate")
    lines += ["", "| the user-facing call | CPU ms | of which the run | the audit | without the audit | error | "
              "scipy at rtol 1e-6 | scipy as accurate |", "|---|---|---|---|---|---|---|---|",
              f"| `{a['call']}` ({a['rows']} rows, DataFrame) | {a['seconds'] * 1e3:.2f} | "
              f"{a['run_seconds'] * 1e3:.2f} | "
              f"{a['audit_seconds'] * 1e3:.2f} | {a['seconds_no_audit'] * 1e3:.2f} | {a['error']:.1e} | "
              f"{a['scipy_seconds'] * 1e3:.1f} ms: 1/{a['ratio']:.0f} | {matched} |"]
    lines += ["", "| command | min | median |", "|---|---|---|"]
    for c in rep["cli"]:
        lines.append(f"| `{c['command']}` | {c['min_s']:.2f} s | {c['median_s']:.2f} s |")
    lines += ["", "| processes | runs | completed | wall | runs per minute |", "|---|---|---|---|---|"]
    for t in rep["throughput"]:
        lines.append(f"| {t['jobs']} | {t['runs']} | {t['completed']} | {t['wall_s']:.1f} s | "
                     f"{t['runs_per_minute']:.0f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
