"""Sweep throughput: a 10⁴-test sweep in this process, in local worker processes and on a local Dask cluster.

    python benchmarks/sweep_bench.py                        # 10 000 drained triaxial tests of vw, all three modes
    python benchmarks/sweep_bench.py --points 2000 --modes local,dask --jobs 4

The sweep: ``gshlab sweep triaxial --model vw`` (Karlsruhe sand, drained compression to 20 %, 100 output rows per
test) over a grid of ``p0`` (``--points/100`` values from 20 to 400 kPa) crossed with 100 log-uniform random
samples of ``hs`` (1000 … 10000 MPa). Each mode runs the identical points; the script checks that every mode produced
the same numbers bit for bit (a hash of the long table) and prints time and runs per second. The kernels are
compiled (or loaded from the cache) before the clock starts, so the times are those of a warm installation.
The lab's post-run audit of left-out effects is off (``--no-audit`` of ``gshlab sweep``: the curves are the same);
``--audit`` measures with it. The summary's headline numbers (located on each run's solution) are made, as
``gshlab.sweep`` makes them by default; ``--no-numbers`` leaves them out, as ``gshlab sweep`` does without
``--summary`` or ``--plot`` (a tree whose sweep has no such option makes them anyway, and the output says so).

Against another checkout (the throughput of this one as a ratio, measured in the same minutes):

    python benchmarks/sweep_bench.py --points 2000 --modes serial --audit --against /tmp/base --repeat 5

runs the sweep alternately with this tree's gshlab and the one at ``--against`` (each a fresh process, this script
with PYTHONPATH set to the tree), ``--repeat`` times each, and prints the median throughput of both, their ratio and
whether both produced the same table (its hash).
"""
from __future__ import annotations

import argparse
import hashlib
import inspect
import json
import os
import platform
import sys
import time
from pathlib import Path

# timed: the compiled kernels (a cold cache compiles before the clock starts; GSHLAB_JIT=0 times the interpreted ones)
os.environ.setdefault("GSHLAB_JIT", "1")


def table_hash(df) -> str:
    import numpy as np

    h = hashlib.sha1()
    for c in df.columns:
        col = df[c].to_numpy()
        h.update(c.encode())
        h.update(np.ascontiguousarray(col.astype(float)).tobytes() if col.dtype.kind in "fiub"
                 else "|".join(map(str, col)).encode())
    return h.hexdigest()[:16]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=10_000, help="number of tests (a multiple of 100)")
    ap.add_argument("--jobs", type=int, default=None, help="worker processes (default: the cores)")
    ap.add_argument("--modes", default="serial,local,dask", help="comma-separated: serial, local, dask")
    ap.add_argument("--batch", type=int, default=None, help="points per task (default: automatic)")
    ap.add_argument("--audit", action="store_true", help="keep the lab's post-run audit of left-out effects")
    ap.add_argument("--no-numbers", action="store_true",
                    help="leave the summary's headline numbers out (gshlab sweep without --summary or --plot)")
    ap.add_argument("--against", default=None, metavar="DIR", help="another checkout: A/B throughput ratio")
    ap.add_argument("--repeat", type=int, default=5, help="with --against: runs of each tree (medians)")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)  # one result line per mode (for --against)
    args = ap.parse_args(argv)
    if args.against:
        return against(args)

    import numpy as np

    import gshlab
    from gshlab.studies.sweep import default_jobs, worker_environment

    jobs = args.jobs or default_jobs()
    n_p0 = max(1, args.points // 100)
    grid = {"p0": [float(f"{x:.6g}") for x in np.linspace(20.0, 400.0, n_p0)]}
    random = {"hs": (1000.0, 10000.0, "log")}
    opts = dict(model="vw", samples=100, seed=1, audit=args.audit)
    # the headline numbers: a tree whose sweep has no `numbers` option always makes them
    has_numbers = "numbers" in inspect.signature(gshlab.sweep).parameters
    if has_numbers:
        opts["numbers"] = not args.no_numbers
    numbers = opts.get("numbers", True)
    gshlab.triaxial(model="vw")  # compile / load the kernels before timing
    env = worker_environment()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
          f"{env['python']}, numba {env['numba']} ({env['backend']}), gshlab {env['gshlab']}")
    print(f"sweep: {n_p0 * 100} drained triaxial tests of vw (100 output rows each), jobs = {jobs}, "
          f"audit {'on' if args.audit else 'off'}, headline numbers {'on' if numbers else 'off'}"
          f"{'' if has_numbers else ' (this tree always makes them)'}")
    print(f"{'mode':>8} {'where':>22} {'batch':>6} {'seconds':>9} {'runs/s':>9} {'task s':>9}  table hash")
    hashes = {}
    for mode in [m.strip() for m in args.modes.split(",") if m.strip()]:
        kw = dict(opts, grid=grid, random=random, batch=args.batch)
        if mode == "serial":
            kw.update(jobs=1)
        elif mode == "local":
            kw.update(jobs=jobs)
        elif mode == "dask":
            try:
                import distributed  # noqa: F401
            except ImportError:
                print(f"{mode:>8}  skipped: dask.distributed is not installed (pip install 'gshlab[dask]')")
                continue
            kw.update(jobs=jobs, scheduler="local")
        else:
            ap.error(f"unknown mode {mode!r}")
        t0, c0 = time.perf_counter(), time.process_time()
        res = gshlab.sweep("triaxial", **kw)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        m = res.metadata
        bad = m["status"]["failed"] + m["status"]["error"]
        hashes[mode] = table_hash(res.frame)
        print(f"{mode:>8} {m['where']:>22} {m['batch_size']:>6} {wall:9.2f} {m['runs'] / wall:9.1f} "
              f"{m['task_seconds']:9.2f}  "
              f"{hashes[mode]}{f'  ({bad} runs failed)' if bad else ''}")
        if args.json:
            print("RESULT " + json.dumps({"mode": mode, "runs": m["runs"], "seconds": wall, "cpu": cpu,
                                          "hash": hashes[mode], "numbers": numbers}))
        del res
    same = len(set(hashes.values())) <= 1
    print("identical tables in every mode: " + ("yes" if same else "NO"))
    return 0 if same else 1


def against(args) -> int:
    """Alternate runs of this tree's gshlab and the one at ``args.against`` (module docstring)."""
    import statistics
    import subprocess

    here = Path(__file__).resolve().parents[1]
    trees = {"this": here, "against": Path(args.against).resolve()}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--points", str(args.points), "--modes", args.modes,
           "--json"]
    cmd += [flag for flag, on in (("--audit", args.audit), ("--no-numbers", args.no_numbers)) if on]
    for flag, value in (("--jobs", args.jobs), ("--batch", args.batch)):
        cmd += [flag, str(value)] if value else []
    rates: dict = {}
    cpu_rates: dict = {}  # runs per CPU second of this process (serial mode: less sensitive to a loaded machine)
    hashes: dict = {}
    numbers: dict = {}  # the tree -> whether its sweep made the headline numbers
    for k in range(args.repeat):
        for name, tree in trees.items():
            env = dict(os.environ, PYTHONPATH=str(tree))
            out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
            for line in out.splitlines():
                if line.startswith("RESULT "):
                    r = json.loads(line[7:])
                    rates.setdefault((name, r["mode"]), []).append(r["runs"] / r["seconds"])
                    cpu_rates.setdefault((name, r["mode"]), []).append(r["runs"] / r["cpu"])
                    hashes.setdefault((name, r["mode"]), set()).add(r["hash"])
                    numbers[name] = r.get("numbers", True)
            print(f"run {k + 1}/{args.repeat} {name:>8}: " + ", ".join(
                f"{m} {v[-1]:.0f} runs/s" for (n, m), v in rates.items() if n == name), flush=True)
    print(f"{args.points} points, audit {'on' if args.audit else 'off'}; headline numbers: this "
          f"{'on' if numbers['this'] else 'off'}, against {'on' if numbers['against'] else 'off'}; medians of "
          f"{args.repeat} alternating runs (this: {trees['this']}, against: {trees['against']})")
    same = True
    for mode in dict.fromkeys(m for _, m in rates):
        a, b = statistics.median(rates["this", mode]), statistics.median(rates["against", mode])
        equal = hashes["this", mode] == hashes["against", mode] and len(hashes["this", mode]) == 1
        same &= equal
        ca, cb = statistics.median(cpu_rates["this", mode]), statistics.median(cpu_rates["against", mode])
        print(f"{mode:>8}: this {a:8.1f} runs/s, against {b:8.1f} runs/s, ratio {a / b:5.2f} (per CPU second of "
              f"the sweep's process: {ca:.1f} against {cb:.1f}, ratio {ca / cb:.2f}); tables "
              + ("identical" if equal else "DIFFERENT"))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
