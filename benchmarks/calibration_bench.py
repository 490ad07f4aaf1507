"""Calibration campaign timing and quality: von Wolffersdorff's eight parameters fitted jointly to three drained
triaxial and two oedometer tests from the Karlsruhe values, on two synthetic campaigns written as a laboratory writes
its files (docs/examples/calibration/make_data.py):

* ``example`` — the worked example of docs/calibration.md (triaxials at 50/100/300 kPa, a medium sand);
* ``loose`` — triaxials at 100/200/300 kPa on a loose sand (φ_c 33°, h_s 2000 MPa, n 0.35, e_d0 0.55, e_c0 0.95,
  e_i0 1.15, α 0.2, β 1.0), far from the Karlsruhe start: the campaign of issue #26's kind, where least squares in
  the parameters themselves stopped at e_i0 = e_c0.

For each campaign, in the same process one after the other: least squares in the parameters themselves (the
default before, for reference; scipy on the same residuals), the default search (``gshlab calibrate --campaign``),
and with ``--global`` differential evolution then least squares. Wall-clock and CPU seconds (kernels compiled or
loaded before the clock starts), evaluations, the cost and its ratio to the global search's, the RMS in spans.

    python benchmarks/calibration_bench.py              # before and default
    python benchmarks/calibration_bench.py --global     # and the global search (minutes)
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import tempfile
import time
from pathlib import Path

# timed: the compiled kernels (a cold cache compiles before the clock starts; GSHLAB_JIT=0 times the interpreted ones)
os.environ.setdefault("GSHLAB_JIT", "1")

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "docs" / "examples" / "calibration"
LOOSE = {"phi_c": 33.0, "hs": 2000.0, "n": 0.35, "ed0": 0.55, "ec0": 0.95, "ei0": 1.15, "alpha": 0.2, "beta": 1.0}
LOOSE_TRIAXIALS = (("tx_100kPa.csv", 100.0, 0.60), ("tx_200kPa.csv", 200.0, 0.66), ("tx_300kPa.csv", 300.0, 0.72))


def make_data():
    spec = importlib.util.spec_from_file_location("make_data", EXAMPLE / "make_data.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def loose_campaign(folder: Path) -> tuple[dict, str]:
    """The loose-sand campaign (its dict, its folder): the worked example's with other pressures and parameters."""
    import tomllib

    make_data().main(folder, truth=LOOSE, triaxials=LOOSE_TRIAXIALS)
    doc = tomllib.loads((EXAMPLE / "campaign.toml").read_text())
    triaxials = [t for t in doc["test"] if t["kind"] == "triaxial"]
    assert len(triaxials) == len(LOOSE_TRIAXIALS), "the worked example's campaign changed"
    for t, (file, p0, e0) in zip(triaxials, LOOSE_TRIAXIALS):
        t.update(name=f"TX{p0:g}", file=file, p0=p0, e0=e0)
    return doc, str(folder)


def in_parameters(campaign, base_dir) -> dict:
    """Least squares in the parameters themselves from the start values: the default search before (scipy's trf,
    finite differences with the relative step 1e-3, 100 evaluations per parameter), on the same residuals."""
    import numpy as np
    from scipy.optimize import least_squares

    import gshlab
    from gshlab.studies.calibrate import _bounds, _Problem, parse_bounds
    from gshlab.studies.campaign import read_campaign
    from gshlab.studies.measured import resolve

    c = read_campaign(campaign, base_dir)
    for t in c.tests:
        resolve(t, {"model": c.model, "material": c.material}, False)
    m0 = gshlab.build_model(c.model, c.material)
    prob = _Problem(c.tests, c.model, c.fit, {}, dict(m0.params), "bench")
    x0 = np.array([m0.params[n] for n in c.fit])
    lo, hi, _ = _bounds(type(m0), c.fit, parse_bounds(c.bounds, "toml"), "toml")
    wall, cpu = time.perf_counter(), time.process_time()
    res = least_squares(prob.residuals, x0, bounds=(lo, hi), x_scale=np.abs(x0), diff_step=1e-3, method="trf",
                        max_nfev=100 * len(c.fit))
    return {"mode": "before: least squares in the parameters", "seconds": time.perf_counter() - wall,
            "cpu_seconds": time.process_time() - cpu, "evaluations": prob.evaluations, "cost": float(res.cost),
            "rms_scaled": float(np.sqrt(2.0 * res.cost / sum(t.weight for t in c.tests))),
            "converged": bool(res.success), "message": str(res.message),
            "values": {n: float(v) for n, v in zip(c.fit, res.x)}}


def run(campaign, base_dir, global_search: bool, truth: dict) -> dict:
    import gshlab
    from gshlab.studies.calibrate import summary_head

    wall, cpu = time.perf_counter(), time.process_time()
    cal = gshlab.calibrate_campaign(campaign, global_search=global_search, base_dir=base_dir)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    rep = cal.report
    opt = rep["optimizer"]
    return {
        "mode": "--global" if global_search else "default", "seconds": wall, "cpu_seconds": cpu,
        "converged": opt["success"], "evaluations": opt["evaluations"], "model_runs": opt["model_runs"],
        "cost": rep["quality"]["cost"], "rms_scaled": rep["quality"]["rms_scaled"],
        "fits": len(opt["starts"]["fits"]), "reached_best": opt["starts"]["reached_best"],
        "z": {k: (f["value"] - truth[k]) / f["std_error"] if f["std_error"] else None
              for k, f in rep["fitted"].items()},
        "values": rep["values"], "summary": summary_head(rep),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--global", dest="global_", action="store_true", help="also time the global search")
    ap.add_argument("--json", default=None, help="write the measurements here")
    args = ap.parse_args()
    import gshlab

    # compile (or load) every kernel the campaigns use before the clock starts
    gshlab.triaxial(model="vw", axial_strain=0.01, points=5)
    gshlab.oedometer(model="vw", sigma_max=200.0, unload_to=150.0, points=5)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        campaigns = {"example": ((str(EXAMPLE / "campaign.toml"), None), make_data().TRUTH),
                     "loose": (loose_campaign(Path(tmp)), LOOSE)}
        for name, ((campaign, base), truth) in campaigns.items():
            rows = [in_parameters(campaign, base), run(campaign, base, False, truth)]
            if args.global_:
                rows.append(run(campaign, base, True, truth))
            out[name] = rows
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    print(f"machine: {os.cpu_count()} cores, {platform.machine()}, Python {platform.python_version()}, load average "
          f"{'/'.join(f'{x:.1f}' for x in load) if load else '?'} (at the end)")
    print("| campaign | search | seconds (wall) | CPU seconds | evaluations | cost | cost / --global's | RMS (spans) "
          "| local fits (reached the best) | largest \\|fitted − true\\| / standard error | converged |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, rows in out.items():
        ref = rows[-1]["cost"] if args.global_ else None
        for r in rows:
            ratio = f"{r['cost'] / ref:.3f}" if ref else "–"
            zs = [abs(z) for z in r.get("z", {}).values() if z is not None]
            z = f"{max(zs):.2f}" if zs else "–"
            fits = f"{r['fits']} ({r['reached_best']})" if "fits" in r else "1"
            print(f"| {name} | {r['mode']} | {r['seconds']:.1f} | {r['cpu_seconds']:.1f} | {r['evaluations']} | "
                  f"{r['cost']:.4g} | {ratio} | {r['rms_scaled']:.4f} | {fits} | {z} | "
                  f"{'yes' if r['converged'] else 'no'} |")
    for name, rows in out.items():
        for r in rows:
            if "summary" in r:
                print(f"{name}, {r['mode']}: {r['summary']}")
    if args.json:
        Path(args.json).write_text(json.dumps({"load_average": load, "campaigns": out}, indent=2) + "\n")


if __name__ == "__main__":
    main()
