"""Golden outputs: record what gshlab prints and writes for a fixed set of commands, and compare two recordings.

    python tools/golden.py record DIR        # run every command into DIR (one folder per command)
    python tools/golden.py compare OLD NEW   # list every difference, file by file

A refactor keeps the numbers: record before the change, record after, compare. CSV files are compared cell by cell
as written (the text, so "equal" means equal to the last printed digit); JSON files value by value, leaving out
fields that measure time or the machine (``seconds``, ``environment``, ...). stdout is compared line by line with
run times masked. The commands are the README's, the worked TOML examples, and the quick bench table (without
its timing columns).
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: (name, command line, extra files to create first). Run in an empty folder each; "gshlab" is `python -m gshlab`.
COMMANDS = [
    ("quickstart", "gshlab triaxial --model gsh,vw --material karlsruhe --csv t.csv --json t.json"),
    ("default_triaxial", "gshlab triaxial --csv t.csv --json t.json"),
    ("undrained", "gshlab triaxial --undrained --model vw --p0 200 --e0 0.75 --csv und.csv --json und.json"),
    ("extension_constp", "gshlab triaxial --extension --constant-p --model vw,kolymbas --axial-strain 0.05 "
                         "--csv t.csv --json t.json"),
    ("oedometer", "gshlab oedometer --sigma0 100,50 --sigma-max 1000 --unload-to 100 --csv oed.csv --json oed.json"),
    ("oedometer_gsh", "gshlab oedometer --model gsh --sigma-max 1000 --unload-to 100 --reload-to 500 --csv oed.csv "
                      "--json oed.json"),
    ("cyclic_igs", "gshlab cyclic --undrained --amplitude 1e-4 --cycles 20 --model vw --igs --table cycles.csv "
                   "--csv c.csv --json c.json"),
    ("cyclic_stress", "gshlab cyclic --control stress --q-amplitude 30 --cycles 3 --model vw,kolymbas --drained "
                      "--csv c.csv --json c.json --table cycles.csv"),
    ("moduli", "gshlab moduli --model gsh --material ham-river --sigma-v 200 --sigma-h 90 --csv m.csv"),
    ("moduli_multi", "gshlab moduli --model gsh,vw,kolymbas --sigma-v 100,200,400 --sigma-h 50,100,200 --csv m.csv"),
    ("yield", "gshlab yield --p 100 --lode-angles 13 --csv y.csv"),
    ("compare_triaxial", "gshlab compare triaxial --model gsh,vw,kolymbas --metrics metrics.csv --csv c.csv "
                         "--json c.json"),
    ("compare_cyclic", "gshlab compare cyclic --model vw,vw+igs,gsh --amplitude 1e-4 --cycles 5 --metrics m.csv "
                       "--csv c.csv"),
    ("compare_oedometer", "gshlab compare oedometer --model vw,gsh --metrics m.csv --csv c.csv"),
    ("run_stress_cycles", "gshlab run {root}/docs/examples/stress_cycles_with_stops.toml --csv r.csv --json r.json"),
    ("run_drained", "gshlab run {root}/docs/examples/drained_triaxial.toml --csv r.csv --json r.json"),
    ("run_undrained", "gshlab run {root}/docs/examples/undrained_triaxial.toml --csv r.csv --json r.json"),
    ("run_oedometer", "gshlab run {root}/docs/examples/oedometer_load_unload.toml --csv r.csv --json r.json"),
    ("run_constant_p", "gshlab run {root}/docs/examples/constant_p_shear.toml --csv r.csv --json r.json"),
    ("dss", "gshlab dss --model gsh,vw --sigma-v 100 --gamma-max 0.2 --csv d.csv --json d.json"),
    ("dss_liquefaction", "gshlab dss --undrained --cyclic --csr 0.1 --cycles 30 --model vw+igs --e0 0.85 "
                         "--table liq.csv --csv d.csv --json d.json"),
    ("compare_dss", "gshlab compare dss --model gsh,vw,kolymbas --undrained --gamma-max 0.05 --metrics m.csv "
                    "--csv c.csv"),
    ("sweep_dss_csr", "gshlab sweep dss --undrained --cyclic --model vw+igs --e0 0.85 --cycles 30 "
                      "--grid csr=0.05,0.08,0.1,0.15 --jobs 1 -q --summary s.csv --table t.csv"),
    ("effects_all", "gshlab triaxial --model gsh --effects all --axial-strain 0.05 --csv t.csv --json t.json"),
    ("scenes", "gshlab scenes"),
    ("integrators", "gshlab integrators"),
    ("materials", "gshlab materials --json"),
    ("sweep_triaxial", "gshlab sweep triaxial --model vw --grid p0=50,100,200 --grid hs=1000,5800 --jobs 1 -q "
                       "--csv sweep.csv --summary summary.csv"),
    ("sweep_cyclic", "gshlab sweep cyclic --model vw --igs --random amplitude=1e-5:5e-4:log --samples 4 --seed 1 "
                     "--cycles 3 --jobs 1 -q --table cycles.csv --csv s.csv"),
    ("envelope", "gshlab envelope --sig-a0 200 --sig-r0 100 --csv env.csv"),
    ("sweep_envelope", "gshlab sweep envelope --model vw,kolymbas --sig-r0 100 --grid sig-a0=100,150,200,250 "
                       "--jobs 1 -q --csv s.csv"),
    ("calibrate", "gshlab triaxial --model vw --material karlsruhe --csv vw.csv && "
                  "gshlab calibrate --model gsh --material karlsruhe --data vw.csv --fit alpha,lam,lam1 "
                  "--json fit.json --csv fit.csv"),
    ("bench_quick", "gshlab bench --quick --csv bench.csv"),
]

#: JSON keys whose values measure time, the machine, the command's spelling or which kernels ran (compiled or
#: interpreted: the same numbers), not the numbers
VOLATILE = {"seconds", "compile_seconds", "audit_seconds", "redone_seconds", "backend", "task_seconds",
            "runs_per_second", "environment", "workers", "command", "host", "pid", "where", "jobs", "file"}
#: CSV columns that are timings
VOLATILE_COLUMNS = {"seconds", "seconds_auto", "seconds_all"}
_TIME_RE = re.compile(r"\d+(\.\d+)?\s*(ms|s)\b|\d+(\.\d+)? runs/s")


def record(out: Path, only: list[str] | None = None) -> int:
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, MPLBACKEND="Agg")
    failures = 0
    for name, cmd in COMMANDS:
        if only and name not in only:
            continue
        d = out / name
        shutil.rmtree(d, ignore_errors=True)
        d.mkdir()
        line = cmd.format(root=ROOT).replace("gshlab ", f"{sys.executable} -m gshlab ")
        p = subprocess.run(line, shell=True, cwd=d, env=env, capture_output=True, text=True)
        (d / "_stdout.txt").write_text(p.stdout)
        (d / "_stderr.txt").write_text(p.stderr)
        (d / "_exit.txt").write_text(f"{p.returncode}\n")
        print(f"{name:>20}: exit {p.returncode}, {len(list(d.iterdir())) - 3} file(s)")
        failures += p.returncode not in (0,)
    return 0


def _strip(x):
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if k not in VOLATILE}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


def _diff_json(a, b, where=""):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a:
                yield f"{where}.{k}: only in new"
            elif k not in b:
                yield f"{where}.{k}: only in old"
            else:
                yield from _diff_json(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            yield f"{where}: length {len(a)} -> {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            yield from _diff_json(x, y, f"{where}[{i}]")
    elif a != b:
        yield f"{where}: {a!r} -> {b!r}"


#: tables whose set of rows depends on the machine's speed (the bench leaves out runs predicted to be slow): rows
#: are matched by their run (scene, model, integrator, tolerance or steps), and only the rows both recordings have
#: are compared
KEYED = {"bench.csv"}
#: logs that carry timings throughout: not compared
LOGS = {("bench_quick", "_stderr.txt")}


def _diff_csv(fa: Path, fb: Path):
    import pandas as pd

    a, b = pd.read_csv(fa, dtype=str, keep_default_na=False), pd.read_csv(fb, dtype=str, keep_default_na=False)
    if fa.name in KEYED:
        ka, kb = _bench_keys(a), _bench_keys(b)
        common = sorted(set(ka) & set(kb))
        a = a.set_index(ka).loc[common].reset_index(drop=True)
        b = b.set_index(kb).loc[common].reset_index(drop=True)
    a = a[[c for c in a.columns if c not in VOLATILE_COLUMNS]]
    b = b[[c for c in b.columns if c not in VOLATILE_COLUMNS]]
    if list(a.columns) != list(b.columns):
        yield f"columns {list(a.columns)} -> {list(b.columns)}"
    if len(a) != len(b):
        yield f"rows {len(a)} -> {len(b)}"
    for c in [c for c in a.columns if c in b.columns]:
        n = min(len(a), len(b))
        diff = (a[c].iloc[:n].to_numpy() != b[c].iloc[:n].to_numpy())
        if diff.any():
            i = int(diff.argmax())
            worst = ""
            try:
                x = a[c].iloc[:n].astype(float).to_numpy()
                y = b[c].iloc[:n].astype(float).to_numpy()
                import numpy as np

                rel = np.abs(x - y) / np.maximum(np.abs(x).max(), 1e-300)
                worst = f", max |diff|/max|old| {rel.max():.2e}"
            except ValueError:
                pass
            yield f"column {c}: {int(diff.sum())} cell(s) differ, first row {i}: {a[c].iloc[i]!r} -> " \
                  f"{b[c].iloc[i]!r}{worst}"


def _bench_keys(df):
    """scene|model|integrator|tol, and the step count for fixed-step rows (tol 0)."""
    return (df["scene"] + "|" + df["model"] + "|" + df["integrator"] + "|" + df["tol"] + "|"
            + df["steps"].where(df["tol"] == "0", "")).to_numpy()


def compare(old: Path, new: Path) -> int:
    differences = 0
    for d in sorted(p for p in old.iterdir() if p.is_dir()):
        other = new / d.name
        if not other.is_dir():
            print(f"{d.name}: missing in {new}")
            differences += 1
            continue
        for f in sorted(d.iterdir()):
            g = other / f.name
            if not g.exists():
                print(f"{d.name}/{f.name}: missing in new")
                differences += 1
                continue
            if (d.name, f.name) in LOGS:
                continue
            if f.suffix == ".csv":
                rows = list(_diff_csv(f, g))
            elif f.suffix == ".json":
                rows = list(_diff_json(_strip(json.loads(f.read_text())), _strip(json.loads(g.read_text()))))
            elif f.suffix == ".txt":
                la = [" ".join(_TIME_RE.sub("<t>", x).split()) for x in f.read_text().splitlines()]
                lb = [" ".join(_TIME_RE.sub("<t>", x).split()) for x in g.read_text().splitlines()]
                rows = [f"line {i + 1}: {x!r} -> {y!r}" for i, (x, y) in enumerate(zip(la, lb)) if x != y]
                if len(la) != len(lb):
                    rows.append(f"{len(la)} lines -> {len(lb)} lines")
            else:
                rows = [] if f.read_bytes() == g.read_bytes() else ["bytes differ"]
            for r in rows[:8]:
                print(f"{d.name}/{f.name}: {r if len(r) < 400 else r[:400] + ' ...'}")
            if len(rows) > 8:
                print(f"{d.name}/{f.name}: ... {len(rows) - 8} more")
            differences += len(rows)
        for g in sorted(other.iterdir()):
            if not (d / g.name).exists():
                print(f"{d.name}/{g.name}: new file")
    print(f"{differences} difference(s)")
    return 1 if differences else 0


def main(argv=None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) >= 2 and args[0] == "record":
        return record(Path(args[1]), args[2:] or None)
    if len(args) == 3 and args[0] == "compare":
        return compare(Path(args[1]), Path(args[2]))
    print(__doc__)
    return 2


if __name__ == "__main__":
    sys.exit(main())
