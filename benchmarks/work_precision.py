"""The full work-precision benchmark: every integrator, every bench scene and model, tolerances 1e-2 … 1e-10 and
step counts 1e2 … 1e5 (gshlab.studies.bench). Writes the table and the diagrams, and prints the summary quoted in
benchmarks/README.md.

    python benchmarks/work_precision.py [--out benchmarks/results]

Same code as ``gshlab bench`` (without ``--quick``): references at tol 1e-12 with two cross-checks, best-of-3 CPU
timings after a warm-up. Takes several minutes on this machine.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

# timed: the compiled kernels (a cold cache compiles before the clock starts; GSHLAB_JIT=0 times the interpreted ones)
os.environ.setdefault("GSHLAB_JIT", "1")

HERE = Path(__file__).resolve().parent


def summary(df) -> str:
    """Per scene and model: the cheapest run of each integrator reaching 1e-4, 1e-6, 1e-8 (CPU ms), the best error."""
    lines = []
    ok = df[df.status == "ok"]
    for (scene, model), g in ok.groupby(["scene", "model"], sort=False):
        ref = float(g["reference_check"].max())
        lines += [f"### {scene} — {model} (reference cross-check {ref:.0e})", "",
                  "| integrator | ≤ 1e-4 | ≤ 1e-6 | ≤ 1e-8 | best error | runs failed |", "|---|---|---|---|---|---|"]
        for integ, h in g.groupby("integrator", sort=True):
            cells = []
            for target in (1e-4, 1e-6, 1e-8):
                m = h[h.error <= target]
                cells.append(f"{m.seconds.min() * 1e3:.1f} ms" if len(m) else "—")
            failed = int(((df.scene == scene) & (df.model == model) & (df.integrator == integ)
                          & (df.status != "ok")).sum())
            lines.append(f"| {integ} | {' | '.join(cells)} | {h.error.min():.1e} | {failed} |")
        lines.append("")
    return "\n".join(lines)


def stiff_summary(df) -> str:
    """The stiff scenes against scipy's implicit methods (gshlab.studies.bench.against_baselines): for each run of
    scipy-LSODA and scipy-Radau, the cheapest engine run reaching its error, and the ratio of their CPU times."""
    import pandas as pd

    from gshlab.studies.bench import against_baselines

    rows = pd.DataFrame(against_baselines(df[df.scene.str.startswith("stiff")]))
    if rows.empty:
        return ""
    lines = ["### The stiff scenes against scipy's implicit methods", "",
             "| scene | baseline | tol | error | CPU ms | cheapest engine run reaching it | error | CPU ms | ratio |",
             "|---|---|---|---|---|---|---|---|---|"]
    for _, r in rows.iterrows():
        eng = "none" if r.engine is None else f"{r.engine} tol {r.engine_tol:.0e}"
        lines.append(f"| {r.scene} | {r.baseline} | {r.tol:.0e} | {r.error:.1e} | {r.seconds * 1e3:.1f} | {eng} | "
                     f"{r.engine_error:.1e} | {r.engine_seconds * 1e3:.2f} | {r.ratio:.1f} |")
    for (scene, base), g in rows.groupby(["scene", "baseline"], sort=False):
        lines.append(f"\n{scene}: at every error level {base} reaches, an engine run reaches it "
                     f"{g.ratio.min():.1f}–{g.ratio.max():.1f}× cheaper" if g.engine.notna().all() else
                     f"\n{scene}: {base} reaches errors no engine run reaches")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(HERE / "results"))
    ap.add_argument("--scene", action="append", default=None)
    ap.add_argument("--full-png", action="store_true", help="also write the diagrams at full resolution")
    args = ap.parse_args(argv)
    from gshlab.studies.bench import run_bench, work_precision_figure
    from gshlab.io import write_csv
    from gshlab.plot import save

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    df = run_bench(quick=False, scenes=args.scene, log=lambda m: print(m, file=sys.stderr, flush=True))
    write_csv(df, out / "work_precision.csv")
    fig = work_precision_figure(df)
    fig.savefig(out / "work_precision.png", dpi=75, bbox_inches="tight")  # small enough for the repository
    if args.full_png:
        save(fig, out / "work_precision_full.png")
    text = summary(df) + "\n" + stiff_summary(df)
    (out / "work_precision_summary.md").write_text(text + "\n")
    print(text)
    print(f"{len(df)} runs in {time.perf_counter() - t0:.0f} s", file=sys.stderr)


if __name__ == "__main__":
    main()
