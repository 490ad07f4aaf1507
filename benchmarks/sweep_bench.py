"""Sweep throughput: a 10⁴-test sweep in this process, in local worker processes and on a local Dask cluster.

    python benchmarks/sweep_bench.py                        # 10 000 drained triaxial tests of vw, all three modes
    python benchmarks/sweep_bench.py --points 2000 --modes local,dask --jobs 4

The sweep: ``gshlab sweep triaxial --model vw`` (Karlsruhe sand, drained compression to 20 %, 100 output rows per
test) over a grid of ``p0`` (``--points/100`` values from 20 to 400 kPa) crossed with 100 log-uniform random
samples of ``hs`` (1000 … 10000 MPa). Each mode runs the identical points; the script checks that every mode produced
the same numbers bit for bit (a hash of the long table) and prints time and runs per second. The kernels are
compiled (or loaded from the cache) before the clock starts, so the times are those of a warm installation.
The lab's post-run audit of left-out effects is off (``--no-audit`` of ``gshlab sweep``: the curves are the same);
``--audit`` measures with it.
"""
from __future__ import annotations

import argparse
import hashlib
import os
import platform
import sys
import time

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
    args = ap.parse_args(argv)

    import numpy as np

    import gshlab
    from gshlab.studies.sweep import default_jobs, worker_environment

    jobs = args.jobs or default_jobs()
    n_p0 = max(1, args.points // 100)
    grid = {"p0": [float(f"{x:.6g}") for x in np.linspace(20.0, 400.0, n_p0)]}
    random = {"hs": (1000.0, 10000.0, "log")}
    opts = dict(model="vw", samples=100, seed=1, audit=args.audit)
    gshlab.triaxial(model="vw")  # compile / load the kernels before timing
    env = worker_environment()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
          f"{env['python']}, numba {env['numba']} ({env['backend']}), gshlab {env['gshlab']}")
    print(f"sweep: {n_p0 * 100} drained triaxial tests of vw (100 output rows each), jobs = {jobs}, "
          f"audit {'on' if args.audit else 'off'}")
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
        t0 = time.perf_counter()
        res = gshlab.sweep("triaxial", **kw)
        wall = time.perf_counter() - t0
        m = res.metadata
        bad = m["status"]["failed"] + m["status"]["error"]
        hashes[mode] = table_hash(res.frame)
        print(f"{mode:>8} {m['where']:>22} {m['batch_size']:>6} {wall:9.2f} {m['runs'] / wall:9.1f} "
              f"{m['task_seconds']:9.2f}  "
              f"{hashes[mode]}{f'  ({bad} runs failed)' if bad else ''}")
        del res
    same = len(set(hashes.values())) <= 1
    print("identical tables in every mode: " + ("yes" if same else "NO"))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
