"""The compiled and the interpreted kernels compute the same numbers, and the rule that chooses between them.

GSHLAB_JIT=0 (a subprocess: the switch is read at import) against GSHLAB_JIT=1: the same runs — a vw drained
triaxial, an intergranular-strain cycle (piecewise rate form), the stiff scene with the implicit integrators (sdirk4;
radau5, whose complex Newton system divides complex numbers: gshlab.engine.linalg.quotient), the audit's estimates
— agree bit for bit (what lets a process switch between them mid-run, and a sweep's points equal
single runs whichever kernels each used). (What the engine's fast paths rely on — the rate form, the state rates,
declared pieces — is checked for every model by tests/test_model_contract.py.)

The default ``auto``: a short run stays interpreted and never imports numba; a long one switches to the compiled
kernels of a complete cache (between segments, or by redoing a segment that outgrew its interpreted budget) and
says so in ``backend``; a cold cache starts one niced, detached background compiler and the run goes on.
"""
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from gshlab import jit

ROOT = Path(__file__).resolve().parents[1]
NEEDS_NUMBA = pytest.mark.skipif(jit.installed_version("numba") is None or jit.mode() == "python",
                                 reason="numba not available (or GSHLAB_JIT=0): only the interpreted kernels exist")

RUNS = textwrap.dedent("""
    import sys
    import numpy as np
    from gshlab.studies.bench import SCENES
    from gshlab.engine.driver import simulate
    from gshlab.tests_lab.cyclic import run_cyclic
    from gshlab.tests_lab.triaxial import run_triaxial

    vw = run_triaxial(model="vw", points=20).results[0]
    out = {"vw": vw.y, "vw_audit": np.array(list(vw.dropped.values())),
           "igs": run_cyclic(model="vw", igs=True, cycles=1, points_per_cycle=8).results[0].y}
    scene = next(s for s in SCENES if s.name == "stiff")
    bm = scene.models[0]
    model = bm.build()
    out["sdirk4"] = simulate(model, scene.path(), scene.start(bm, model), integrator="sdirk4", tol=1e-4).y
    out["radau5"] = simulate(model, scene.path(), scene.start(bm, model), integrator="radau5", tol=1e-6).y
    np.savez(sys.argv[1], **out)
""")


def _run(tmp_path, jit_on: bool) -> dict:
    script = tmp_path / "runs.py"
    script.write_text(RUNS)
    target = tmp_path / f"out_{int(jit_on)}.npz"
    env = dict(os.environ, PYTHONPATH=str(ROOT), GSHLAB_JIT="1" if jit_on else "0")
    subprocess.run([sys.executable, str(script), str(target)], check=True, env=env, cwd=tmp_path, timeout=300)
    with np.load(target) as f:
        return {k: f[k] for k in f.files}


@NEEDS_NUMBA
def test_pure_python_path_equals_compiled_path_bit_for_bit(tmp_path):
    compiled = _run(tmp_path, True)
    python = _run(tmp_path, False)
    assert set(compiled) == set(python) == {"vw", "vw_audit", "igs", "sdirk4", "radau5"}
    for k in compiled:
        assert np.array_equal(compiled[k], python[k]), (k, np.abs(compiled[k] - python[k]).max())


@NEEDS_NUMBA
def test_a_complex_quotient_has_the_same_bits_compiled_and_interpreted():
    """numpy's complex128 scalars (an interpreted kernel's array elements) divide by Smith's algorithm, numba as
    CPython does: linalg.quotient's interpreted form divides them as Python complex numbers, so both agree."""
    from gshlab.engine import linalg

    jit.activate()
    rng = np.random.default_rng(5)
    a = rng.standard_normal((2000, 2)) * 10.0 ** rng.uniform(-5, 5, (2000, 2))
    b = rng.standard_normal((2000, 2)) * 10.0 ** rng.uniform(-5, 5, (2000, 2))
    differ = 0
    for (ar, ai), (br, bi) in zip(a, b):
        x, y = np.complex128(complex(ar, ai)), np.complex128(complex(br, bi))
        compiled = linalg.quotient(x, y)
        assert linalg._quotient_interpreted(x, y) == compiled
        assert linalg._quotient_interpreted(np.float64(ar), y) == linalg.quotient(ar, y)
        differ += (x / y) != compiled
    assert differ > 100  # what the interpreted form is for: numpy's own quotient is not numba's


# ------------------------------------------------------------------------------------------------ the choice
CASES = textwrap.dedent("""
    import json, sys
    import numpy as np
    import gshlab

    cases = {
        "short": lambda: gshlab.triaxial(model="vw", material="karlsruhe", points=20),
        "cycles": lambda: gshlab.cyclic(model="vw+igs", material="karlsruhe", cycles=8, points_per_cycle=8),
        "stiff": lambda: gshlab.triaxial(model="gsh", material="karlsruhe", effects="all", points=20),
    }
    out, backends = {}, {}
    for name in sys.argv[2:]:
        df = cases[name]()
        out[name] = df.select_dtypes("number").to_numpy()
        backends[name] = {"runs": [(r["backend"], r["redone_seconds"]) for r in df.attrs["gshlab"]["runs"]],
                          "numba_imported": "numba" in sys.modules}
    np.savez(sys.argv[1] + ".npz", **out)
    json.dump(backends, open(sys.argv[1] + ".json", "w"))
""")


def _cases(tmp_path, env: dict, tag: str, *names) -> tuple[dict, dict]:
    script = tmp_path / "cases.py"
    script.write_text(CASES)
    target = tmp_path / tag
    subprocess.run([sys.executable, str(script), str(target), *names], check=True, env=env, cwd=tmp_path,
                   timeout=600, capture_output=True)
    with np.load(f"{target}.npz") as f:
        arrays = {k: f[k] for k in f.files}
    return arrays, json.loads(Path(f"{target}.json").read_text())


def _complete_cache(tmp_path) -> dict:
    """The environment of an ``auto`` process on a copy of this process's cache, marked complete (what the
    background compiler marks), with no background compiler."""
    import shutil

    import numba

    jit.activate()
    folder = tmp_path / "cache" / Path(numba.config.CACHE_DIR).name
    shutil.copytree(numba.config.CACHE_DIR, folder, ignore=shutil.ignore_patterns("warm.*"))
    (folder / jit.DONE_FILE).write_text("{}")
    return dict(os.environ, PYTHONPATH=str(ROOT), GSHLAB_JIT="auto", GSHLAB_CACHE_DIR=str(folder.parent),
                GSHLAB_BACKGROUND_COMPILE="0")


@NEEDS_NUMBA
def test_auto_compiles_where_it_pays_and_changes_no_number(tmp_path):
    env = _complete_cache(tmp_path)
    compiled, _ = _cases(tmp_path, dict(env, GSHLAB_JIT="1"), "compiled", "short", "cycles", "stiff")
    auto, how = _cases(tmp_path, env, "auto", "short", "cycles")
    alone, how_alone = _cases(tmp_path, env, "alone", "stiff")
    auto.update(alone)
    for name in compiled:
        assert np.array_equal(auto[name], compiled[name]), name
    # a short run: interpreted, numba never imported (nothing of it loaded)
    assert how["short"]["runs"] == [["python", 0.0]] and not how["short"]["numba_imported"]
    # many short segments: interpreted until that cost what loading the compiled kernels costs, then compiled (the
    # segment at the switch may be one redone)
    (backend, _), = how["cycles"]["runs"]
    assert backend == "python+numba" and how["cycles"]["numba_imported"], how
    # one long segment (8020 steps): tried interpreted within its budget, redone compiled from its start
    (backend, redone), = how_alone["stiff"]["runs"]
    assert backend == "numba" and redone > 0.0, how_alone


@NEEDS_NUMBA
def test_interpreted_kernels_never_import_numba(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), GSHLAB_JIT="0", GSHLAB_CACHE_DIR=str(tmp_path / "cache"))
    _, how = _cases(tmp_path, env, "python", "short", "cycles")
    assert how == {"short": {"runs": [["python", 0.0]], "numba_imported": False},
                   "cycles": {"runs": [["python", 0.0]], "numba_imported": False}}
    assert not (tmp_path / "cache").exists()  # nothing compiled, no background compiler


def _compiler_pid(log: Path, timeout: float = 120.0) -> int:
    """The pid the background compiler writes first into its log (it may take a while to start on a busy
    machine: numba's import comes first)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if log.exists():
            for line in log.read_text().splitlines():
                if "gshlab.warm (pid " in line:
                    return int(line.split("(pid ", 1)[1].split(")")[0])
        time.sleep(0.2)
    raise AssertionError(f"no background compiler wrote {log}")


def _gone(pid: int, timeout: float = 60.0) -> bool:
    """Whether process ``pid`` ended within ``timeout`` (a zombie waiting for a reaper counts as ended)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            os.kill(pid, 0)
            with open(f"/proc/{pid}/stat") as f:
                if f.read().rsplit(")", 1)[1].split()[0] == "Z":
                    return True
        except (ProcessLookupError, FileNotFoundError):
            return True
        except OSError:
            pass
        time.sleep(0.1)
    return False


@NEEDS_NUMBA
@pytest.mark.skipif(not hasattr(os, "posix_spawn"), reason="the detached compiler is started with posix_spawn")
def test_a_cold_cache_starts_one_niced_detached_compiler_and_the_run_goes_on(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), GSHLAB_JIT="auto", GSHLAB_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("GSHLAB_BACKGROUND_COMPILE", None)
    args = [sys.executable, "-m", "gshlab", "triaxial", "--model", "vw", "--axial-strain", "0.01", "--points", "3",
            "--json", "-"]
    first = subprocess.run(args, capture_output=True, text=True, env=env, timeout=120)
    assert first.returncode == 0 and "compiling" not in first.stderr, first.stderr
    assert [r["backend"] for r in json.loads(first.stdout)["runs"]] == ["python"]
    folders = list((tmp_path / "cache").iterdir())
    assert len(folders) == 1
    pid = _compiler_pid(folders[0] / "warm.log")
    try:
        assert os.getsid(pid) == pid  # a session of its own: no terminal's Ctrl-C, not the command's child
        assert os.getpriority(os.PRIO_PROCESS, pid) == 19  # niced
        second = subprocess.run(args, capture_output=True, text=True, env=env, timeout=120)
        assert second.returncode == 0 and [r["backend"] for r in json.loads(second.stdout)["runs"]] == ["python"]
        assert (folders[0] / "warm.log").read_text().count("gshlab.warm (pid ") == 1  # one compiler only
    finally:
        os.kill(pid, signal.SIGTERM)
        assert _gone(pid)
    assert not (folders[0] / jit.DONE_FILE).exists()  # stopped before it was done: not marked complete


def test_the_background_compiler_runs_every_lab_test_model_and_integrator():
    """What it compiles is what a process that switches may call: a lab test or model added without a warm-up run
    would compile in the foreground of the first command that switches."""
    from gshlab import warm
    from gshlab.engine.integrators import registry
    from gshlab.models.registry import MODELS
    from gshlab.tests_lab.catalog import TESTS

    runs = list(warm._runs())
    assert {test for test, _ in runs} == set(TESTS)
    specs = {m for _, options in runs for m in str(options.get("model", "")).split(",") if m}
    assert {m.split("+")[0] for m in specs} | {"vw"} >= set(MODELS)
    assert {options.get("integrator") for _, options in runs} >= set(registry())


def test_the_background_compiler_locates_its_runs_numbers(monkeypatch):
    """A run's located numbers call kernels of their own (gshlab.engine.locate): the warm-up computes them, or the
    first sweep that switches compiles them in the foreground of its workers (a 100-point sweep took 17 s, not 2)."""
    import io

    from gshlab import warm
    from gshlab.tests_lab import metrics

    asked = []
    located = metrics._numbers_on_kernel
    monkeypatch.setattr(metrics, "_numbers_on_kernel", lambda test, g: asked.append(test) or located(test, g))
    monkeypatch.setattr(warm, "_runs", lambda: iter([
        ("triaxial", {"model": "vw", "material": "karlsruhe", "axial_strain": 0.01, "points": 3}),
        ("oedometer", {"model": "vw", "material": "karlsruhe", "sigma_max": 200.0, "points": 3})]))
    done, failures = warm.warm(io.StringIO())
    assert (done, failures) == (2, []) and set(asked) == {"triaxial", "oedometer"}


SWEEP = """
import json, sys
import gshlab
from gshlab import jit

n = int(sys.argv[1])
res = gshlab.sweep("triaxial", model="vw", grid={"p0": [50.0 + 5.0 * k for k in range(n)]}, points=20, jobs=1,
                   numbers=False)
print(json.dumps({"active": jit.active(), "spent": jit.interpreted_seconds(),
                  "ok": int(res.summary.status.eq("ok").sum()), "q": res.frame["q"].tolist()}))
"""


@NEEDS_NUMBA
def test_a_sweep_switches_after_its_first_point_where_its_batch_would_pay_for_it(tmp_path):
    """The rest of a batch is known work: an ``auto`` process switches once its first point shows the batch would
    pass SWITCH_SECONDS interpreted (instead of renting that long first), and not for a batch that would not."""
    env = _complete_cache(tmp_path)
    script = tmp_path / "sweep.py"
    script.write_text(SWEEP)

    def sweep(n, **extra):
        done = subprocess.run([sys.executable, str(script), str(n)], check=True, env=dict(env, **extra),
                              cwd=tmp_path, timeout=600, capture_output=True, text=True)
        return json.loads(done.stdout.splitlines()[-1])

    small, large, compiled = sweep(2), sweep(80), sweep(80, GSHLAB_JIT="1")
    assert not small["active"] and small["ok"] == 2
    # the first point interpreted (well below the rental's SWITCH_SECONDS), the other 79 compiled
    assert large["active"] and 0.0 < large["spent"] < 0.5 * jit.SWITCH_SECONDS and large["ok"] == 80
    assert large["q"] == compiled["q"]
