"""The first command of a fresh install, cold then warm, in one run (issue #26 item 1: cold within 4 times warm; no
command waits for the compiler; later long commands run compiled).

    python benchmarks/first_run.py [--json benchmarks/results/first_run.json]

One after the other on this machine, from this checkout (``python -m gshlab``, PYTHONPATH set to it; gshlab's
modules byte-compiled first, as ``pip install .`` leaves them), with a new, empty kernel cache (GSHLAB_CACHE_DIR in a
temporary folder) and the default GSHLAB_JIT:

1. the README's first command (read from its Quick start, without the ``pip install . &&``), cold: the background
   compiler starts;
2. a long command, ``gshlab cyclic --model vw+igs --material karlsruhe --cycles 20``, while it compiles;
3. waiting for the background compiler to mark the cache complete (its own wall and CPU time, from its record);
4. both commands again, warm, three times each (medians);
5. the long command with GSHLAB_JIT=0 (interpreted throughout) and GSHLAB_JIT=1 (compiled throughout), warm.

Each command also writes ``--json``, from which the kernels each run used (``backend``) are reported.
"""
from __future__ import annotations

import argparse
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
LONG = "gshlab cyclic --model vw+igs --material karlsruhe --cycles 20 --csv c.csv"


def readme_command() -> str:
    """The first command of the README's Quick start, without its ``pip install . &&``."""
    lines = (ROOT / "README.md").read_text().splitlines()
    start = lines.index("## Quick start")
    first = next(ln for ln in lines[start:] if ln.strip().startswith("pip install . &&"))
    return first.split("&&", 1)[1].strip()


def run(command: str, env: dict, cwd: str) -> dict:
    """One command as a new process: wall and CPU seconds, exit code, the backends of its runs, its stderr."""
    args = command.split()
    assert args[0] == "gshlab"
    argv = [sys.executable, "-m", "gshlab", *args[1:], "--json", "run.json"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(argv, env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    meta = json.loads((Path(cwd) / "run.json").read_text()) if done.returncode == 0 else {}
    return {"command": command, "wall": wall, "cpu": (after.ru_utime - before.ru_utime) + (after.ru_stime -
            before.ru_stime), "exit": done.returncode, "backends": [r.get("backend") for r in meta.get("runs", [])],
            "compile_notice": "compiling kernels" in done.stderr}


def medians(rows: list) -> dict:
    return {"wall": statistics.median(r["wall"] for r in rows), "cpu": statistics.median(r["cpu"] for r in rows),
            "backends": rows[-1]["backends"], "runs": len(rows)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=str(ROOT / "benchmarks" / "results" / "first_run.json"))
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(ROOT / "gshlab")], check=True)
    first = readme_command()
    report = {"readme_command": first, "long_command": LONG, "cpu_count": os.cpu_count()}
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.path.join(tmp, "work")
        os.mkdir(cwd)
        env = dict(os.environ, PYTHONPATH=str(ROOT), GSHLAB_CACHE_DIR=os.path.join(tmp, "cache"))
        for k in ("GSHLAB_JIT", "GSHLAB_BACKGROUND_COMPILE"):
            env.pop(k, None)
        t_start = time.perf_counter()
        report["cold"] = run(first, env, cwd)
        print(f"cold: {report['cold']['wall']:.2f} s  {report['cold']['backends']}", flush=True)
        report["long_while_compiling"] = run(LONG, env, cwd)
        print(f"long, while compiling: {report['long_while_compiling']['wall']:.2f} s  "
              f"{report['long_while_compiling']['backends']}", flush=True)
        folders = list(Path(tmp, "cache").iterdir())
        done = folders[0] / "warm.done"
        while not done.exists():
            if time.perf_counter() - t_start > 3600:
                raise SystemExit("the background compiler did not finish within an hour")
            time.sleep(1.0)
        report["background_compiler"] = dict(json.loads(done.read_text()),
                                             ready_after_first_command_s=time.perf_counter() - t_start)
        print(f"background compiler: {report['background_compiler']}", flush=True)
        report["warm"] = medians([run(first, env, cwd) for _ in range(args.repeat)])
        report["long_warm"] = medians([run(LONG, env, cwd) for _ in range(args.repeat)])
        report["long_interpreted"] = run(LONG, dict(env, GSHLAB_JIT="0"), cwd)
        report["long_compiled"] = medians([run(LONG, dict(env, GSHLAB_JIT="1"), cwd) for _ in range(args.repeat)])
    report["cold_over_warm"] = report["cold"]["wall"] / report["warm"]["wall"]
    print(f"\n{'':34} {'wall':>8} {'cpu':>8}  kernels")
    for key, label in (("cold", "README command, cold"), ("warm", "README command, warm (median)"),
                       ("long_while_compiling", "long command, while compiling"),
                       ("long_warm", "long command, warm (median)"), ("long_interpreted", "long, GSHLAB_JIT=0"),
                       ("long_compiled", "long, GSHLAB_JIT=1 (median)")):
        r = report[key]
        print(f"{label:34} {r['wall']:7.2f}s {r['cpu']:7.2f}s  {', '.join(map(str, r['backends']))}")
    print(f"\ncold / warm: {report['cold_over_warm']:.2f} (goal <= 4); any compile notice in a command: "
          f"{any(report[k].get('compile_notice') for k in ('cold', 'long_while_compiling'))}")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
