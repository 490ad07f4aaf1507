"""Work-precision benchmark: every integrator on every bench scene and model, error against CPU time.

``gshlab bench [--quick] [--csv PATH] [--plot PATH]`` (SPEC). For each scene and each model that can run it:

1. A **converged reference**: ``dopri5`` at tol 1e-12, cross-checked against two independent runs — ``dopri5`` at
   1e-11 and the implicit ``sdirk4`` at 1e-10 (another method family, another error control). The largest
   difference of the checks from the reference is the column ``reference_check``: an upper bound on the reference's
   own error (it includes the checks' errors), so errors below it are not resolved. ``--quick``: ``dopri5`` at
   1e-11 checked against ``dopri5`` at 1e-10, and on the stiff scenes also against ``sdirk4`` at 1e-9.
2. Every integrator over a range of **tolerances** (adaptive ones) or **step counts** (fixed-step ones, column
   ``tol`` = 0; the steps of a run are spread over the segments in proportion to their duration, at least one per
   output interval).
3. **error** = the larger of max_k |σ_k − σ_ref,k| / max_k |σ_ref,k| and the same for the strain ε (Mandel norms,
   k over the output points): the relative error of the whole stress–strain path. **seconds** = CPU time of
   ``simulate`` (process time, the best of ``repeat`` runs), after every kernel was loaded and run once (warm-up; not
   timed). A run that does not reach the end of the path where the reference does (a numerical failure, or an
   explicit method blowing up on the stiff scene) keeps its row with ``status`` = the reason and ``error`` = 1
   (no answer), and is not drawn. Runs predicted from the previous one of the same integrator to take longer than
   a budget (0.8 s quick, 20 s full) are left out and logged.

Extra columns (SPEC allows them): ``error_estimate`` (the integrator's own summed estimate; nominal steps·tol for the
scipy baselines, see gshlab.engine.integrators.scipy_ivp), ``rejected``, ``jacobians``, ``status``,
``reference_check``.

Scenes: drained triaxial compression to 20 % axial strain; oedometric loading to 1000 kPa and unloading; 20
undrained strain cycles of ±1e-4; and a stiff scene — the ``relaxation`` reference model (τ = 2 ms against a 60 s
path) and, where the registry has it, GSH with dynamic granular temperature (effect ``tg_dynamic``). Models are taken
from the registry: one that is not there is skipped, so new models plug in by adding a line to ``SCENES``.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

#: reference and cross-check settings (see the module docstring); the quick mode uses the lighter pair
REFERENCE = ("dopri5", 1e-12)
CHECKS = (("dopri5", 1e-11), ("sdirk4", 1e-10))
QUICK_REFERENCE = ("dopri5", 1e-11)
QUICK_CHECKS = (("dopri5", 1e-10),)
STIFF_QUICK_CHECK = ("sdirk4", 1e-9)  # on stiff scenes dopri5 is held by stability: check with another family

FULL_TOLS = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10)
#: the engine's fifth-order implicit method (radau5) also runs these: its errors fall below tol by up to ~30×, and
#: at 1e-11 and 1e-12 they reach the reference's own accuracy (tens of milliseconds at most)
TIGHT_TOLS = (1e-11, 1e-12)
QUICK_TOLS = (1e-3, 1e-5, 1e-7, 1e-9)
QUICK_LOW_ORDER_TOLS = (1e-3, 1e-5, 1e-7)  # order ≤ 2: 1e-9 costs seconds per run
QUICK_SCIPY_TOLS = (1e-4, 1e-7)
FULL_STEPS = (100, 300, 1000, 3000, 10_000, 30_000, 100_000)
QUICK_STEPS = (100, 1000, 10_000)
#: runs slower than this are not repeated for the best-of timing
REPEAT_BELOW_S = 0.2
#: runs predicted (from the previous run of the same integrator) to cost more than this are left out and logged:
#: low-order methods at tight tolerances on long paths, scipy's Python-level loop
QUICK_BUDGET_S = 0.8
FULL_BUDGET_S = 20.0


@dataclass(frozen=True)
class BenchModel:
    """One model of a scene: a label for the CSV, a registry name, and how to build it."""

    label: str
    name: str
    material: str | None = None
    params: dict = field(default_factory=dict)
    effects: Callable | None = None  # model class -> effect names (None: the model's defaults)
    igs: bool = False
    needs_effect: str | None = None  # skip unless the model declares this effect

    def available(self) -> bool:
        from ..models.registry import MODELS

        cls = MODELS.get(self.name)
        if cls is None:
            return False
        return self.needs_effect is None or self.needs_effect in cls.effect_names()

    def build(self):
        from ..models.registry import model_class
        from ..tests_lab.common import ModelSpec, build_model

        effects = None if self.effects is None else sorted(self.effects(model_class(self.name)))
        spec = ModelSpec(self.name, self.name, ("igs",) if self.igs else ())
        return build_model(spec, self.material, dict(self.params), effects)


@dataclass(frozen=True)
class BenchScene:
    """A work-precision problem: models, a path and their start (a lab scene is something else: the effects a lab
    test switches on, gshlab.scenes)."""

    name: str
    description: str
    models: tuple[BenchModel, ...]
    path: Callable  # () -> Path
    start: Callable  # (BenchModel, model) -> Start
    stiff: bool = False  # cross-check the reference with the implicit method also in the quick mode


def _triaxial_path():
    from ..tests_lab.triaxial import triaxial_path

    return triaxial_path(drained=True, compression=True, axial_strain=0.2, points=100)


def _oedometer_path():
    from ..tests_lab.oedometer import oedometer_path

    return oedometer_path(100.0, 1000.0, unload_to=100.0, points=50)


def _cyclic_path():
    from ..tests_lab.cyclic import cyclic_path

    return cyclic_path(control="strain", drained=False, amplitude=1e-4, cycles=20, points_per_cycle=40)


def _stiff_path():
    """Drained triaxial loading by 0.2 % at 1e-4/s, 20 s of relaxation at constant strain, unloading."""
    from ..engine.path import Control, Path, Segment

    side = Control("sig_r", "hold")
    return Path([Segment([Control("eps_a", "by", 2e-3), side], duration=20.0, points=20, name="loading"),
                 Segment([Control("eps_a", "hold"), side], duration=20.0, points=20, name="relaxation"),
                 Segment([Control("eps_a", "by", -2e-3), side], duration=20.0, points=20, name="unloading")],
                name="stiff: load, relax, unload")


def _gsh_dynamic_path():
    """Drained triaxial compression to 2 % at the lab rate, with granular temperature relaxing fast."""
    from ..tests_lab.triaxial import triaxial_path

    return triaxial_path(drained=True, compression=True, axial_strain=0.02, points=50)


def _iso_start(bm: BenchModel, model):
    from ..tests_lab.common import start_state

    return start_state({"p0": 100.0}, model, bm.material)


def _oedo_start(bm: BenchModel, model):
    from ..tests_lab.common import start_state

    return start_state({"sigma0": (100.0, 50.0)}, model, bm.material)


def _tg_dynamic(cls) -> set:
    on = set(cls.resolve_effects(None))
    on.discard("tg_stationary")
    return on | {"tg_dynamic"}


#: the stiff reference: fast relaxation (τ = 2 ms on a 60 s path) towards a nonlinear (n = 0.5) slow manifold
STIFF_RELAXATION = {"E": 1e6, "nu": 0.25, "E_inf": 1e4, "tau": 2e-3, "n": 0.5, "p_ref": 100.0}

_VW = BenchModel("vw", "vw")
_KOL = BenchModel("kolymbas", "kolymbas")
_GSH = BenchModel("gsh", "gsh", material="karlsruhe-gshfit")  # the GSH set fitted to vw: it shears to 20 %
#: GSH with dynamic granular temperature: T_g relaxes in ~h/(2γc|D|) ≈ 0.1 s at the lab rate, on a 2000 s path
STIFF_GSH = {"h": 2e-6}

SCENES: tuple[BenchScene, ...] = (
    BenchScene("triaxial", "drained triaxial compression to 20 % axial strain from p0 = 100 kPa",
          (_VW, _KOL, _GSH), _triaxial_path, _iso_start),
    BenchScene("oedometer", "oedometer from (100, 50) kPa to 1000 kPa and back to 100 kPa",
          (_VW, _KOL, _GSH), _oedometer_path, _oedo_start),
    BenchScene("cyclic", "20 undrained axial strain cycles of ±1e-4 from p0 = 100 kPa",
          (BenchModel("vw+igs", "vw", igs=True), _KOL, _GSH), _cyclic_path, _iso_start),
    BenchScene("stiff", "relaxation reference (τ = 2 ms, E/E_inf = 100, n = 0.5): load 0.2 %, relax 20 s, unload; 60 s",
          (BenchModel("relaxation", "relaxation", params=STIFF_RELAXATION),), _stiff_path, _iso_start, stiff=True),
    BenchScene("stiff-gsh",
               "GSH with dynamic granular temperature (h = 2e-6 kPa s): drained triaxial compression to 2 %",
          (BenchModel("gsh tg_dynamic", "gsh", material="karlsruhe-gshfit", params=STIFF_GSH, effects=_tg_dynamic,
                      needs_effect="tg_dynamic"),),
          _gsh_dynamic_path, _iso_start, stiff=True),
)


# ---------------------------------------------------------------------------------------------- running
def scene_names() -> list[str]:
    return [s.name for s in SCENES]


def _settings(quick: bool, integ) -> list[tuple[float, int | None]]:
    """(tol, total steps) pairs for one integrator."""
    if not integ.adaptive:
        return [(0.0, n) for n in (QUICK_STEPS if quick else FULL_STEPS)]
    if quick and integ.name.startswith("scipy-"):
        return [(t, None) for t in QUICK_SCIPY_TOLS]
    if quick:
        return [(t, None) for t in (QUICK_LOW_ORDER_TOLS if integ.order <= 2 else QUICK_TOLS)]
    tight = integ.implicit and integ.order >= 5 and not integ.name.startswith("scipy-")
    return [(t, None) for t in FULL_TOLS + (TIGHT_TOLS if tight else ())]


def _with_steps(path, total_steps: int | None):
    """The path with fixed step counts spread over its segments in proportion to their duration."""
    if total_steps is None:
        return path
    from ..engine.path import Path, Segment

    T = path.duration
    segs = [Segment(s.controls, s.duration, s.points, s.stops, s.spin, s.name, s.cycle,
                    max(s.points, round(total_steps * s.duration / T))) for s in path.segments]
    return Path(segs, path.name)


def path_error(res, ref) -> float:
    """max over output points of |Δσ| / max|σ_ref| and |Δε| / max|ε_ref| (Mandel norms), the larger one."""
    import numpy as np

    out = 0.0
    with np.errstate(over="ignore", invalid="ignore"):
        for a, b in ((res.stress, ref.stress), (res.strain, ref.strain)):
            scale = float(np.max(np.linalg.norm(b, axis=1)))
            if scale > 0.0:
                out = max(out, float(np.max(np.linalg.norm(a - b, axis=1))) / scale)
    return out


def _comparable(res, ref) -> str:
    """'ok' when res covers the reference's output points, else the reason it does not."""
    import numpy as np

    if res.stopped is not None and (ref.stopped is None or res.stopped.reason != ref.stopped.reason):
        return res.stopped.reason
    if len(res.t) != len(ref.t):
        return "stopped_early" if res.stopped is None else res.stopped.reason
    if not np.allclose(res.t, ref.t, rtol=1e-9, atol=1e-9 * max(ref.t[-1], 1.0)):
        return "other_output_times"
    if not np.all(np.isfinite(res.y)):
        return "nonfinite"
    return "ok"


def _timed(model, path, start, integrator, tol, repeat):
    from ..engine.driver import simulate

    best = math.inf
    res = None
    for k in range(max(1, repeat)):
        t0 = time.process_time()
        res = simulate(model, path, start, integrator=integrator, tol=tol if tol > 0.0 else 1e-6)
        dt = time.process_time() - t0
        best = min(best, dt)
        if dt > REPEAT_BELOW_S:
            break
    return res, best


def warm_up(integrators, log=None) -> float:
    """Load and run every kernel once (numba cache or compile; scipy imports) so no timed run pays for it. The bench
    times the compiled kernels: it switches to them first (gshlab.jit.activate; interpreted where numba is missing
    or GSHLAB_JIT=0)."""
    from .. import jit
    from ..engine.driver import simulate
    from ..engine.path import Control, Path, Segment

    jit.activate()

    t0 = time.perf_counter()
    scene = SCENES[0]
    bm = next(m for m in scene.models if m.available())
    model = bm.build()
    start = scene.start(bm, model)
    path = Path([Segment([Control("eps_a", "by", 1e-3), Control("sig_r", "hold")], duration=100.0, points=2,
                         steps=4)])
    for name in integrators:
        simulate(model, path, start, integrator=name, tol=1e-3)
    dt = time.perf_counter() - t0
    if log:
        log(f"warm-up (kernel loading/compilation, not timed): {dt:.1f} s")
    return dt


def run_bench(quick: bool = False, scenes=None, integrators=None, repeat: int | None = None, log=None,
              budget: float | None = None):
    """The benchmark table (pandas.DataFrame, columns as in the module docstring). ``budget``: seconds a run may
    be predicted to take before it is left out (default: QUICK_BUDGET_S or FULL_BUDGET_S; inf keeps every run)."""
    import pandas as pd

    from ..engine.integrators import registry

    reg = registry()
    names = list(integrators) if integrators else list(reg)
    for n in names:
        if n not in reg:
            from ..errors import InputError

            raise InputError(f"unknown integrator {n!r} (known: {', '.join(reg)})")
    chosen = [s for s in SCENES if scenes is None or s.name in scenes]
    if scenes is not None:
        unknown = sorted(set(scenes) - {s.name for s in SCENES})
        if unknown:
            from ..errors import InputError

            raise InputError(f"unknown bench scene {unknown[0]!r} (known: {', '.join(scene_names())})")
    repeat = (1 if quick else 3) if repeat is None else repeat
    reference, checks = (QUICK_REFERENCE, QUICK_CHECKS) if quick else (REFERENCE, CHECKS)
    warm_up(sorted(set(names) | {reference[0]} | {c[0] for c in checks} | {STIFF_QUICK_CHECK[0]}), log)
    rows = []
    for scene in chosen:
        for bm in scene.models:
            if not bm.available():
                if log:
                    log(f"{scene.name}: model {bm.label} is not available here, skipped")
                continue
            rows.extend(_bench_one(scene, bm, names, reg, quick, repeat, reference, checks, log,
                                   (QUICK_BUDGET_S if quick else FULL_BUDGET_S) if budget is None else budget))
    return pd.DataFrame(rows, columns=COLUMNS)


COLUMNS = ["scene", "model", "integrator", "tol", "steps", "rhs_evals", "seconds", "error", "error_estimate",
           "rejected", "jacobians", "status", "reference_check"]


def _bench_one(scene, bm, names, reg, quick, repeat, reference, checks, log, budget):
    from ..engine.driver import simulate

    model = bm.build()
    start = scene.start(bm, model)
    path = scene.path()
    t0 = time.perf_counter()
    ref = simulate(model, path, start, integrator=reference[0], tol=reference[1])
    if ref.stopped is not None and ref.stopped.kind == "failure":
        if log:
            log(f"{scene.name}/{bm.label}: the reference run failed ({ref.stopped.message}); scene skipped")
        return []
    check = 0.0
    if quick and scene.stiff:
        checks = tuple(checks) + (STIFF_QUICK_CHECK,)
    for integ, tol in checks:
        c = simulate(model, path, start, integrator=integ, tol=tol)
        check = max(check, path_error(c, ref) if _comparable(c, ref) == "ok" else 1.0)
    if log:
        log(f"{scene.name}/{bm.label}: reference {reference[0]} tol {reference[1]:g}, {ref.stats.steps} steps; "
            f"cross-check {check:.1e} ({time.perf_counter() - t0:.1f} s)")
    rows = []
    for name in names:
        integ = reg[name]
        last = None  # (seconds, tol, total steps) of the previous run of this integrator
        for tol, total in _settings(quick, integ):
            if last is not None:
                predicted = _predicted_seconds(integ, last, tol, total)
                if predicted > budget:
                    if log:
                        what = f"tol {tol:.0e}" if total is None else f"{total} steps"
                        log(f"  {scene.name}/{bm.label} {name:>13} {what:>12}: left out (predicted {predicted:.0f} s)")
                    continue
            res, seconds = _timed(model, _with_steps(path, total), start, name, tol, repeat)
            status = _comparable(res, ref)
            err = path_error(res, ref) if status == "ok" else 1.0
            if not math.isfinite(err):
                status, err = "nonfinite", 1.0
            st = res.stats
            last = (seconds, tol, total)
            est = st.error_estimate if math.isfinite(st.error_estimate) else 1e300
            rows.append([scene.name, bm.label, name, tol, st.steps, st.rhs_evals, seconds, err, min(est, 1e300),
                         st.rejected, st.jacobians, status, check])
            if log:
                what = f"tol {tol:.0e}" if total is None else f"{st.steps} steps"
                log(f"  {scene.name}/{bm.label} {name:>13} {what:>12}: error {err:.2e}  {seconds * 1e3:9.2f} ms  "
                    f"rhs {st.rhs_evals}  [{status}]")
    return rows


def _predicted_seconds(integ, last, tol, total) -> float:
    """Cost of the next run from the previous one: ∝ steps for fixed steps, ∝ tol^(−1/order) for adaptive ones."""
    seconds, tol0, total0 = last
    if total is not None:
        return seconds * total / max(total0, 1)
    return seconds * (tol0 / tol) ** (1.0 / max(integ.order, 1))


def against_baselines(df, baselines=("scipy-LSODA", "scipy-Radau")) -> list[dict]:
    """For every run of a baseline that reached the end of its scene: the cheapest run of the engine's own
    integrators whose error is at most the baseline's (errors below the scene's reference check count as that
    check: they are not resolved), and the baseline's CPU time over it (``ratio``; inf where none reaches it)."""
    import math

    out = []
    ok = df[df["status"] == "ok"]
    for (scene, model), g in ok.groupby(["scene", "model"], sort=False):
        ref = float(g["reference_check"].max())
        own = g[~g["integrator"].str.startswith("scipy-")]
        for _, b in g[g["integrator"].isin(baselines)].iterrows():
            reached = own[own["error"] <= max(float(b["error"]), ref)]
            best = reached.loc[reached["seconds"].idxmin()] if len(reached) else None
            out.append({"scene": scene, "model": model, "baseline": b["integrator"], "tol": float(b["tol"]),
                        "error": float(b["error"]), "seconds": float(b["seconds"]),
                        "engine": None if best is None else best["integrator"],
                        "engine_tol": math.nan if best is None else float(best["tol"]),
                        "engine_error": math.nan if best is None else float(best["error"]),
                        "engine_seconds": math.nan if best is None else float(best["seconds"]),
                        "ratio": math.inf if best is None else float(b["seconds"]) / float(best["seconds"])})
    return out


# ---------------------------------------------------------------------------------------------- figure
def work_precision_figure(df):
    """Error against CPU time, log–log, one panel per scene, one line per integrator (colour) and model (style); one
    key below the panels (integrators by colour, models by line and marker), so that no legend covers a curve."""
    import numpy as np

    from ..plot import _plt

    plt = _plt()
    scenes = list(dict.fromkeys(df["scene"]))
    n = max(len(scenes), 1)
    cols = 2 if n > 1 else 1
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(7.0 * cols, 5.0 * rows), squeeze=False)
    integrators = list(dict.fromkeys(df["integrator"]))
    cmap = plt.get_cmap("tab20")
    colour = {name: cmap(k % 20) for k, name in enumerate(integrators)}
    styles = ["-", "--", ":", "-."]
    markers = ["o", "s", "^", "D", "v", "P"]
    every_model = list(dict.fromkeys(df["model"]))  # one line style and marker per model, the same in every panel
    used: dict = {}  # model -> (line style, marker) of its first panel
    shown: set = set()
    for ax, scene in zip(axes.flat, scenes):
        d = df[(df["scene"] == scene) & (df["status"] == "ok")]
        models = list(dict.fromkeys(df[df["scene"] == scene]["model"]))
        for model in models:
            mi = every_model.index(model)
            for name in integrators:
                g = d[(d["model"] == model) & (d["integrator"] == name)]
                # along the run parameter (tolerance falling, or steps rising), not along the noisy timings
                g = g.sort_values(["tol", "steps"], ascending=[False, True])
                if g.empty:
                    continue
                err = np.maximum(g["error"].to_numpy(), 1e-16)
                ax.plot(g["seconds"], err, ls=styles[mi % 4], marker=markers[mi % 6], ms=3.5, lw=1.2,
                        color=colour[name])
                used.setdefault(model, (styles[mi % 4], markers[mi % 6]))
                shown.add(name)
        ref = df[df["scene"] == scene]["reference_check"]
        if len(ref):
            ax.axhline(max(float(ref.max()), 1e-16), color="0.5", lw=0.8, ls="--")
            ax.text(0.99, 0.01, "reference cross-check", transform=ax.transAxes, ha="right", va="bottom",
                    fontsize=7, color="0.4")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set(xlabel="CPU time per run [s]", ylabel="relative error of the stress–strain path [-]",
               title=scene)
        ax.grid(True, which="both", alpha=0.25)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=colour[n], lw=2, label=n) for n in integrators if n in shown]
    models_key = [Line2D([], [], color="k", ls=ls, marker=mk, ms=4, label=f"model {m}") for m, (ls, mk) in used.items()]
    spare = list(axes.flat)[len(scenes):]
    for ax in spare:
        ax.set_axis_off()
    fig.suptitle("work-precision: error against a converged reference vs CPU time (warm kernels)")
    if spare:  # the key in the empty panel
        first = spare[0].legend(handles=handles, loc="upper left", title="integrator (colour)", fontsize=9, ncol=2,
                                frameon=False)
        spare[0].add_artist(first)
        spare[0].legend(handles=models_key, loc="upper right", title="model (line and marker)", fontsize=9,
                        frameon=False)
        fig.tight_layout()
    else:
        height = fig.get_figheight()
        rows = math.ceil((len(handles) + len(models_key)) / 6)
        fig.legend(handles=handles + models_key, loc="lower center", ncol=6, fontsize=8, frameon=False)
        fig.tight_layout(rect=(0.0, (0.25 * rows + 0.15) / height, 1.0, 1.0))
    return fig
