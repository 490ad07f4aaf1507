"""``python -m gshlab.warm``: fill the kernel cache now (compile every kernel the lab tests use) and mark it complete.

This is what the background compiler does (:func:`gshlab.jit.start_background` starts it with ``--background``:
niced, in a session of its own, its output appended to ``warm.log`` in the cache folder). Only one runs per cache
folder (it holds ``warm.lock``; a second one exits at once). When it is done it writes ``warm.done``, and processes
in ``auto`` mode (the default) switch to the compiled kernels where a run's work pays for loading them; if every one
of its runs fails it writes ``warm.failed`` instead, and no background compiler is started for an hour.

The runs are short (a few output points each): what costs is compiling, about 75 s of one core on this project's
machine. They cover every lab test, every model and every integrator, so that a process that switches finds every
kernel it calls in the cache.
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import sys
import time

#: (test, options) of the runs that compile the kernels: every lab test, model and integrator, a few rows each
WARM_RUNS = (
    ("triaxial", {"model": "gsh,vw,vw+igs,kolymbas", "material": "karlsruhe", "points": 4}),
    ("triaxial", {"model": "gsh,vw,kolymbas", "material": "karlsruhe", "drained": False, "axial_strain": 0.02,
                  "points": 4}),
    ("triaxial", {"model": "gsh,vw", "material": "karlsruhe", "effects": "all", "axial_strain": 0.002, "points": 3}),
    ("triaxial", {"model": "elastic,hypoelastic,relaxation", "axial_strain": 0.001, "points": 3}),
    ("oedometer", {"model": "gsh,vw,kolymbas", "material": "karlsruhe", "sigma_max": 200.0, "unload_to": 100.0,
                   "points": 4}),
    ("cyclic", {"model": "gsh,vw,vw+igs", "material": "karlsruhe", "cycles": 1, "points_per_cycle": 8}),
    ("cyclic", {"model": "vw+igs", "material": "karlsruhe", "control": "stress", "q_amplitude": 20.0, "cycles": 1,
                "points_per_cycle": 8}),
    ("dss", {"model": "gsh,vw", "material": "karlsruhe", "gamma_max": 0.002, "points": 4}),
    ("dss", {"model": "vw+igs", "material": "karlsruhe", "drained": False, "cyclic": True, "csr": 0.1, "cycles": 1,
             "points_per_cycle": 8}),
    ("moduli", {"model": "gsh,vw,vw+igs,kolymbas", "material": "karlsruhe"}),
    ("yield", {"model": "gsh,vw,kolymbas", "material": "karlsruhe", "lode_angles": 3}),
    ("envelope", {"model": "gsh,vw,kolymbas", "material": "karlsruhe", "directions": 4}),
    ("rates", {"material": "karlsruhe", "samples": 2, "directions": 8}),
    ("run", {"document": {"model": "vw", "start": {"p0": 100.0}, "segment": [
        {"sig_a": {"by": 50.0}, "sig_r": "hold", "points": 3, "stop": "q >= 30"},
        {"eps_q": {"by": 0.001}, "p": "hold", "points": 3}]}}),
)
LOG_BYTES = 1_000_000  # warm.log is emptied by a background start beyond this size
#: every integrator once, on a short vw triaxial
INTEGRATOR_RUN = ("triaxial", {"model": "vw", "material": "karlsruhe", "axial_strain": 0.002, "points": 3})


def _runs():
    from .engine.integrators import registry

    yield from WARM_RUNS
    test, options = INTEGRATOR_RUN
    for name in registry():
        yield test, dict(options, integrator=name)


def warm(log=sys.stderr) -> tuple[int, list]:
    """Run every warm-up run compiled (the kernels compile or load from the cache): (runs done, [failures])."""
    from . import jit
    from .tests_lab.catalog import TESTS
    from .tests_lab.runfile import run_file

    done, failures = 0, []
    for test, options in _runs():
        tic = time.perf_counter()
        try:  # the runs' own warnings (left-out effects) are not the log's business; the cache's notices are
            with jit.messages_to(log), contextlib.redirect_stderr(io.StringIO()):
                if test == "run":
                    options = dict(options)
                    run = run_file(options.pop("document"), "api", "gshlab.warm", **options)
                else:
                    run = TESTS[test].lab_run(options, "api", "gshlab.warm")
                run.frame()  # the rows' stresses: a kernel called from Python
                for r in run.results if getattr(run, "numbers", None) else ():
                    run.numbers_of(r)  # the numbers located on the solution (gshlab.engine.locate)
            done += 1
        except Exception as e:  # noqa: BLE001 - one failed run leaves the others' kernels compiled
            failures.append(f"{test} {options}: {type(e).__name__}: {e}")
        print(f"{time.strftime('%H:%M:%S')} {test} {sorted(options)} {time.perf_counter() - tic:.1f} s", file=log,
              flush=True)
    return done, failures


def _publish(path: str, record: dict) -> None:
    """Write ``record`` as JSON to ``path`` atomically (temporary file, then rename)."""
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as f:
        json.dump(record, f, indent=1)
    os.replace(tmp, path)


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else list(argv)
    if any(a != "--background" for a in args):
        print("usage: python -m gshlab.warm [--background]  (fills the kernel cache; --background: niced)",
              file=sys.stderr)
        return 2
    if os.environ.get("GSHLAB_JIT", "").strip().lower() in ("0", "false", "no", "off", "python"):
        print("gshlab.warm: GSHLAB_JIT=0 runs interpreted kernels: nothing to compile", file=sys.stderr)
        return 0
    os.environ["GSHLAB_JIT"] = "1"  # before gshlab.jit is imported: compiled kernels
    if "--background" in args and hasattr(os, "nice"):
        try:
            os.nice(19)
        except OSError:
            pass
    from . import jit

    if not jit.active():
        print("gshlab.warm: numba is not available: nothing to compile", file=sys.stderr)
        return 1
    folder = jit.cache_folder()
    with jit._exclusive(os.path.join(folder, "warm.lock"), wait=False) as mine:
        if not mine:
            print("gshlab.warm: another process is filling this cache", file=sys.stderr)
            return 0
        log = os.path.join(folder, "warm.log")
        if "--background" in args and os.path.exists(log) and os.path.getsize(log) > LOG_BYTES:
            os.truncate(log, 0)  # the earlier attempts' lines (appended by every start) do not pile up
        print(f"{time.strftime('%Y-%m-%d %H:%M:%S')} gshlab.warm (pid {os.getpid()}): compiling into {folder}",
              file=sys.stderr, flush=True)
        tic, cpu = time.perf_counter(), time.process_time()
        done, failures = warm()
        record = {"runs": done, "failures": failures, "seconds": round(time.perf_counter() - tic, 1),
                  "cpu_seconds": round(time.process_time() - cpu, 1), "finished": time.strftime("%Y-%m-%d %H:%M:%S")}
        for line in failures:
            print(f"gshlab.warm: failed: {line}", file=sys.stderr)
        if done == 0:
            _publish(os.path.join(folder, "warm.failed"), record)
            return 1
        _publish(os.path.join(folder, jit.DONE_FILE), record)
        print(f"gshlab.warm: done ({done} runs, {record['seconds']} s, {record['cpu_seconds']} s of CPU)",
              file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
