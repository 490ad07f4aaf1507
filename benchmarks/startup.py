"""A warm command against the import floor: ``gshlab triaxial --model vw --material karlsruhe --csv q.csv`` against
``python -c "import numpy, pandas"``, interleaved (A B A B ...), medians of five each (issue #28 item 2: at most
1.5 times the floor), with the compiled kernels forced (GSHLAB_JIT=1) and ``import numpy``, ``import numba`` beside
them for scale; and what the kernel cache's check costs when a compiled run loads its entries (issue #27 item 5).

    python benchmarks/startup.py [--runs 5] [--json benchmarks/results/startup.json]

The commands run as new processes from this checkout (``python -m gshlab``, PYTHONPATH set to it), in a temporary
folder, with this process's kernel cache (GSHLAB_CACHE_DIR or the default), which is warmed first and marked complete
(``python -m gshlab.warm``): "warm" means what a user has once the background compiler is done. gshlab's modules
are byte-compiled first, as ``pip install .`` leaves them. Wall time per process (and CPU time, user + system, of
the children).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMMAND = ["-m", "gshlab", "triaxial", "--model", "vw", "--material", "karlsruhe", "--csv", "q.csv"]
FLOOR = ["-c", "import numpy, pandas"]


def timed(args: list, env: dict, cwd: str) -> tuple[float, float]:
    """(wall, cpu) seconds of one process ``python ARGS``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *args], env=env, cwd=cwd, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def interleaved(cases: dict, runs: int, env: dict, cwd: str) -> dict:
    """Each case ``runs`` times, in turn (one warm-up of each first): {case: {wall: [...], cpu: [...]}}."""
    out = {name: {"wall": [], "cpu": []} for name in cases}
    for args, case_env in cases.values():
        timed(args, case_env, cwd)
    for _ in range(runs):
        for name, (args, case_env) in cases.items():
            wall, cpu = timed(args, case_env, cwd)
            out[name]["wall"].append(wall)
            out[name]["cpu"].append(cpu)
    return out


def verification_cost(env: dict, cwd: str) -> dict:
    """The entries a compiled vw triaxial loads (numba's cache log) and what checking them costs: their bytes read
    and hashed (SHA-256), as the cache does on load, against the compiled command's wall time."""
    done = subprocess.run([sys.executable, *COMMAND], env=dict(env, GSHLAB_JIT="1", NUMBA_DEBUG_CACHE="1"), cwd=cwd,
                          capture_output=True, text=True, check=True)
    files = sorted({line.split("data loaded from ", 1)[1].strip().strip("'\"")
                    for line in (done.stdout + done.stderr).splitlines() if "data loaded from" in line})
    blobs = [Path(f).read_bytes() for f in files]
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for b in blobs:
            hashlib.sha256(b).digest()
        best = min(best, time.perf_counter() - t0)
    return {"entries": len(files), "bytes": sum(map(len, blobs)), "sha256_seconds": best}


def cache_folder(env: dict) -> Path:
    """The kernel cache folder the commands use."""
    out = subprocess.run([sys.executable, "-c", "from gshlab import jit; print(jit.cache_folder())"], env=env,
                         check=True, capture_output=True, text=True)
    return Path(out.stdout.strip())


def warm_cache(env: dict, timeout: float = 3600.0) -> float:
    """Fill the cache (python -m gshlab.warm), or wait for the background compiler that is filling it: the
    seconds it took until the cache was marked complete."""
    t0 = time.perf_counter()
    done = cache_folder(env) / "warm.done"
    if not done.exists():
        subprocess.run([sys.executable, "-m", "gshlab.warm"], env=env, check=True, stderr=subprocess.DEVNULL)
    while not done.exists():
        if time.perf_counter() - t0 > timeout:
            raise SystemExit(f"the kernel cache was not complete after {timeout:.0f} s")
        time.sleep(1.0)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--json", default=str(ROOT / "benchmarks" / "results" / "startup.json"))
    args = ap.parse_args(argv)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("GSHLAB_JIT", None)
    env.pop("GSHLAB_BACKGROUND_COMPILE", None)
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(ROOT / "gshlab")], check=True)
    print("warming the kernel cache (python -m gshlab.warm) ...", flush=True)
    warm_cache(env)
    with tempfile.TemporaryDirectory() as cwd:
        cases = {
            "gshlab triaxial --model vw --material karlsruhe --csv q.csv": (COMMAND, env),
            'python -c "import numpy, pandas"': (FLOOR, env),
            "the same gshlab command, GSHLAB_JIT=1": (COMMAND, dict(env, GSHLAB_JIT="1")),
            'python -c "import numpy"': (["-c", "import numpy"], env),
            'python -c "import numba"': (["-c", "import numba"], env),
        }
        times = interleaved(cases, args.runs, env, cwd)
        check = verification_cost(env, cwd)
    med = {k: {m: statistics.median(v[m]) for m in ("wall", "cpu")} for k, v in times.items()}
    names = list(cases)
    ratio = med[names[0]]["wall"] / med[names[1]]["wall"]
    print(f"\n{'command':58} {'median wall':>12} {'median cpu':>11}")
    for k in names:
        print(f"{k:58} {med[k]['wall']:10.3f} s {med[k]['cpu']:9.3f} s")
    print(f"\nwarm gshlab command / import numpy, pandas: {ratio:.2f} (wall, medians of {args.runs}; cpu "
          f"{med[names[0]]['cpu'] / med[names[1]]['cpu']:.2f}); goal <= 1.5")
    print(f"cache check of a compiled run: {check['entries']} entries, {check['bytes'] / 1e6:.1f} MB hashed in "
          f"{check['sha256_seconds'] * 1e3:.1f} ms ({100 * check['sha256_seconds'] / med[names[2]]['wall']:.1f} % of "
          "the compiled command)")
    report = {"runs": args.runs, "times": times, "medians": med, "ratio_wall": ratio, "verification": check,
              "cpu_count": os.cpu_count(), "python": sys.version.split()[0],
              "bytecode": "written" if not os.environ.get("PYTHONDONTWRITEBYTECODE") else "not written (compiled once "
              "by compileall above)"}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
