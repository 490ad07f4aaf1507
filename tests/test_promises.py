"""The README's promises under attack (issue #15): each reproduction of the adversarial pass held to its promise.

A run gives correct numbers (rate independent) or stops at a named limit with its data saved; bad input is one
``Error:`` line, exit 2 and nothing written; a failed run never replaces a requested file (partials go to
``NAME.partial.EXT``); interrupts and stop signals leave no temporary file and no process behind; a damaged kernel
cache is rebuilt. Real processes only where a real process is the point (signals, killed workers, a closed stdout).

Tests marked ``xfail(strict=True)`` fail here only because the fix lives on another branch (``engine``: rate and
duration ranges of a path, the absolute step budget; ``calib``: the calibration inputs); they flip when it lands.
"""
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from io import StringIO
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from cases import DERANDOMIZE
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gshlab
from gshlab.errors import InputError

SMALL = ("--model", "vw", "--axial-strain", "0.01", "--points", "3")
#: q at the end of SMALL (vw, Karlsruhe sand, drained, p0 = 100 kPa): any admissible rate must give it
Q_SMALL = 142.2404318

FAST = settings(max_examples=30, deadline=None, derandomize=DERANDOMIZE, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
SEGMENT = '[[segment]]\neps_a = {by = 0.01}\nsig_r = "hold"\npoints = 3\n'


def files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def refused(code: int, err: str) -> bool:
    """Exit 2 with exactly one ``Error:`` line and no traceback."""
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    return code == 2 and len(lines) == 1 and lines[0].startswith("Error:") and "Traceback" not in err


@pytest.fixture
def here(tmp_path, monkeypatch):
    """An empty working folder (the reproductions run in one)."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


def assert_refused_nothing_written(cli, folder: Path, *args):
    before = files(folder)
    code, out, err = cli(*args)
    assert refused(code, err), (args, code, err)
    assert files(folder) == before, (args, files(folder))
    return err


def q_end(csv) -> float:
    return float(pd.read_csv(csv)["q"].iloc[-1])


def toml(folder: Path, text: str, name: str = "t.toml") -> str:
    (folder / name).write_text(text)
    return name


# ------------------------------------------------------------------------------------------------ 1. wrong numbers
@pytest.mark.parametrize("rate", ["1e-300", "1e-200", "1e-170", "1e-160", "1e-11", "1e3", "1e300", "0", "-1e-5"])
def test_a_rate_outside_its_range_is_refused(cli, here, rate):
    (here / "out.csv").write_text("old\n")
    err = assert_refused_nothing_written(cli, here, "triaxial", *SMALL, "--rate", rate, "--csv", "out.csv")
    assert "--rate" in err and (here / "out.csv").read_text() == "old\n"


@pytest.mark.parametrize("rate", ["1e-10", "1e-5", "1e2"])
def test_within_its_range_the_rate_changes_no_number(cli, here, rate):
    code, out, err = cli("triaxial", *SMALL, "--rate", rate, "--csv", "out.csv")
    assert code == 0, err
    assert q_end("out.csv") == pytest.approx(Q_SMALL, rel=1e-6)


def test_a_sweep_over_rates_outside_the_range_is_refused(cli, here):
    assert_refused_nothing_written(cli, here, "sweep", "triaxial", *SMALL, "-q", "--grid", "rate=1e-5,1e-170",
                                   "--csv", "s.csv")


@pytest.mark.parametrize("segment", ["duration = 1e200", "duration = 1e300", "duration = 1e-300",
                                     "eps_a = {rate = 1e-300}\nduration = 1e298"])
def test_a_path_duration_or_rate_gives_the_same_numbers_or_is_refused(cli, here, segment):
    seg = SEGMENT if "eps_a" not in segment else SEGMENT.replace("eps_a = {by = 0.01}\n", "")
    name = toml(here, 'model = "vw"\n' + seg + segment + "\n")
    code, out, err = cli("run", name, "--csv", "out.csv")
    if code == 2:
        assert refused(code, err) and files(here) == [name]
    else:
        assert code == 0 and q_end("out.csv") == pytest.approx(Q_SMALL, rel=1e-6), (code, err)


# ------------------------------------------------------------------------------------------------ 2. failed runs
def test_a_failed_cyclic_run_replaces_neither_the_table_nor_the_csv(cli, here):
    for f in ("tab.csv", "out.csv"):
        (here / f).write_text("precious\n")
    code, out, err = cli("cyclic", "--model", "vw", "--cycles", "1", "--max-steps", "3", "--table", "tab.csv",
                         "--csv", "out.csv")
    assert code == 1 and "max_steps" in err
    assert (here / "tab.csv").read_text() == (here / "out.csv").read_text() == "precious\n"
    assert {"tab.partial.csv", "out.partial.csv"} <= set(files(here))


@pytest.mark.parametrize("test", ["triaxial", "cyclic"])
def test_a_failed_comparison_keeps_the_metrics_file(cli, here, test):
    (here / "met.csv").write_text("precious\n")
    extra = ("--axial-strain", "0.01") if test == "triaxial" else ("--cycles", "1")
    code, out, err = cli("compare", test, "--model", "vw", *extra, "--max-steps", "3", "--metrics", "met.csv")
    assert code == 1 and (here / "met.csv").read_text() == "precious\n"
    assert (here / "met.partial.csv").exists()


def test_a_sweep_without_a_result_keeps_its_outputs(cli, here):
    for f in ("s.csv", "sum.csv"):
        (here / f).write_text("precious\n")
    code, out, err = cli("sweep", "triaxial", *SMALL, "-q", "-j", "1", "--max-steps", "1", "--grid", "p0=50,100",
                         "--csv", "s.csv", "--summary", "sum.csv")
    assert code == 1
    assert (here / "s.csv").read_text() == (here / "sum.csv").read_text() == "precious\n"
    assert {"s.partial.csv", "sum.partial.csv"} <= set(files(here))


# ------------------------------------------------------------------------------------------------ 3, 4. budgets
def test_fixed_steps_cannot_exceed_the_step_budget(cli, here):
    name = toml(here, 'model = "vw"\nintegrator = "rk4"\nmax_steps = 10\n' + SEGMENT + "steps = 1000\n")
    code, out, err = cli("run", name, "--csv", "out.csv")
    assert code in (1, 2), (code, err)  # stopped at max_steps (partial data) or refused: never 1000 steps
    if code == 1:
        assert "max_steps" in err and (here / "out.partial.csv").exists()


def test_run_takes_max_steps_on_the_command_line(cli, here):
    name = toml(here, 'model = "vw"\n' + SEGMENT)
    code, out, err = cli("run", name, "--max-steps", "2", "--csv", "out.csv")
    assert code == 1 and "max_steps" in err and (here / "out.partial.csv").exists()


@pytest.mark.parametrize("repeat, block", [(1_000_000_000, 1), (100_000, 11)])
def test_repeat_is_bounded_before_anything_is_allocated(cli, here, repeat, block):
    blocks = "".join('[[segment.block]]\neps_a = {by = 1e-4}\nsig_r = "hold"\n' for _ in range(block))
    name = toml(here, f'model = "vw"\n[[segment]]\nrepeat = {repeat}\n{blocks}')
    t0 = time.perf_counter()
    assert_refused_nothing_written(cli, here, "run", name, "--csv", "out.csv")
    assert time.perf_counter() - t0 < 5.0


# ------------------------------------------------------------------------------------------------ 5. bad input
def _deep(folder):
    return toml(folder, 'model = "vw"\nx = ' + "[" * 5000 + "]" * 5000 + "\n")


def _start(key_value):
    return lambda folder: toml(folder, f'model = "vw"\n{SEGMENT}[start]\n{key_value}\n')


def _top(key_value):
    return lambda folder: toml(folder, f'model = "vw"\n{key_value}\n{SEGMENT}')


def _seg(key_value):
    return lambda folder: toml(folder, f'model = "vw"\n{SEGMENT}{key_value}\n')


@pytest.mark.parametrize("doc", [
    _deep, _start('sig = ["a", 1, 1, 0, 0, 0]'), _start('h0 = "abc"'), _start("Tg0 = 5"), _seg("points = inf"),
    _seg("spin = [nan, 0, 0]"), _top('integrator = ["rk4"]'), _top("effects = 5"), _top('igs = "no"'),
    _top('u_pore = "false"'), _start("p0 = true"), _top('integrator = "nosuch"'), _top('material = "mars"'),
    lambda folder: toml(folder, 'model = "vw"\n[[segment]]\neps_a = {by = true}\nsig_r = "hold"\n'),
], ids=["deep", "sig-text", "h0-text", "Tg0-vw", "points-inf", "spin-nan", "integrator-list", "effects-number",
        "igs-text", "u_pore-text", "p0-bool", "integrator-unknown", "material-unknown", "control-bool"])
def test_bad_run_files_are_one_error_line(cli, here, doc):
    assert_refused_nothing_written(cli, here, "run", doc(here), "--csv", "out.csv")


@pytest.mark.parametrize("args", [
    ("--max-steps", "99999999999999999999"), ("--max-steps", "1" + "0" * 400), ("--max-steps", "0"),
    ("--max-steps", "-1"), ("--points", "0"), ("--plot", "f.xyz"), ("--csv", "adir"), ("--csv", "afile/x.csv"),
    ("--csv", "/proc/gshlab-x.csv"), ("--csv", "same.csv", "--json", "same.csv"),
    ("--csv", "a.csv", "--json", "a.partial.csv"), ("--csv", "ro.csv"), ("--csv", "-", "--json", "-"),
    ("--material", "mars"), ("--integrator", "nosuch"), ("--tol", "nan"), ("--p0", "true"),
], ids=lambda a: " ".join(a)[:40])
def test_bad_triaxial_input_is_one_error_line_and_writes_nothing(cli, here, args):
    (here / "adir").mkdir()
    (here / "afile").write_text("")
    (here / "ro.csv").write_text("read-only\n")
    (here / "ro.csv").chmod(0o444)
    assert_refused_nothing_written(cli, here, "triaxial", *SMALL, *args)
    assert (here / "ro.csv").read_text() == "read-only\n"


@pytest.mark.parametrize("args", [
    ("envelope", "--model", "vw", "--increment", "nan"), ("envelope", "--model", "vw", "--increment", "-0.1"),
    ("oedometer", "--model", "vw", "--unload-to", "-5"), ("bench", "--repeat", "0"),
    ("sweep", "triaxial", *SMALL, "-q", "--grid", "p0=50,100", "--scheduler", "nonsense!!"),
    ("sweep", "triaxial", *SMALL, "-q", "--grid", "p0=50,100", "--jobs", "x"),
    ("sweep", "triaxial", *SMALL, "-q", "--grid", "p0=50,100", "--seed", "-1"),
    ("moduli", "--model", "vw", "--e0", "2"), ("yield", "--model", "vw", "--e0", "2"),
    ("moduli", "--model", "vw", "--csv", "m.csv", "--json", "nodir/o.json"),
], ids=lambda a: " ".join(a)[:40])
def test_bad_input_of_the_other_commands_is_one_error_line(cli, here, args):
    assert_refused_nothing_written(cli, here, *args)


def _measured(folder, bad_value=None) -> str:
    df = gshlab.triaxial(model="vw", axial_strain=0.01, points=3)
    if bad_value is not None:
        df["q"] = df["q"].astype(object)
        df.loc[1, "q"] = bad_value
    df.to_csv(folder / "m.csv", index=False)
    return str(folder / "m.csv")


def test_text_in_a_numeric_calibration_column_is_bad_input(cli, here):
    data = _measured(here, "abc")
    before = files(here)
    code, out, err = cli("calibrate", "triaxial", "--model", "vw", "--data", data, "--fit", "hs",
                         "--axial-strain", "0.01", "--json", "fit.json")
    assert refused(code, err) and files(here) == before


def test_a_nan_finite_difference_step_is_bad_input(cli, here):
    data = _measured(here)
    code, out, err = cli("calibrate", "triaxial", "--model", "vw", "--data", data, "--fit", "hs", "--diff-step",
                         "nan")
    assert refused(code, err)


@pytest.mark.parametrize("kw", [{"max_evals": 0}, {"diff_step": 0.0}, {"diff_step": float("nan")}, {"starts": 0},
                                {"starts": "4"}, {"starts": True}, {"progress": "yes"}, {"global_search": "yes"}])
def test_calibration_keywords_are_checked(here, kw):
    data = _measured(here)
    with pytest.raises(InputError):
        gshlab.calibrate(data, model="vw", fit="hs", **kw)


# ------------------------------------------------------------------------------------------------ #27: calibration
def _lab_campaign(folder: Path, extra: str = "", bounds: str = "") -> Path:
    """A drained triaxial test made with hs = 3000 MPa, written in a lab's columns, and a campaign fitting hs."""
    df = gshlab.triaxial(model="vw", params={"hs": 3000.0}, p0=100.0, e0=0.68, axial_strain=0.1, points=20)
    pd.DataFrame({"ea": 100.0 * df["eps_a"], "q": df["q"], "ev": 100.0 * df["eps_v"]}).to_csv(folder / "tx.csv",
                                                                                           index=False)
    (folder / "c.toml").write_text(
        'model = "vw"\nmaterial = "karlsruhe"\nfit = ["hs"]\n' + (f"[bounds]\n{bounds}\n" if bounds else "") +
        '[[test]]\nname = "TX"\nkind = "triaxial"\nfile = "tx.csv"\ndrained = true\np0 = 100.0\ne0 = 0.68\n'
        'columns = { eps_a = "ea", q = "q", eps_v = "ev" }\nunits = { eps_a = "%", eps_v = "%" }\n'
        'strain_measure = "logarithmic"\n' + extra)
    return folder / "c.toml"


def test_a_calibration_on_failed_runs_is_a_failure_not_a_fit(cli, here):
    """#27 item 1: every simulation of a test stops on its step budget (max_steps = 1): it was fitted,
    "converged", exit 0, hs = 469800 ± 3.2e6 MPa, failed_runs: 0. Now: exit 1, partial outputs, the failures
    counted and named."""
    path = _lab_campaign(here, "max_steps = 1\n")
    code, out, err = cli("calibrate", "--campaign", path, "--json", "fit.json", "--csv", "fit.csv")
    assert code == 1, (out, err)
    assert "the fit failed: the simulation failed at the start values" in err and "max_steps" in err, err
    assert not Path("fit.json").exists() and not Path("fit.csv").exists()
    rep = json.loads(Path("fit.partial.json").read_text())
    opt = rep["optimizer"]
    assert opt["success"] is False and opt["failed"] is True and opt["failed_runs"] >= 1
    assert opt["failures"][0].startswith("TX: max_steps")
    assert rep["values"]["hs"] == 5800.0  # nothing was fitted: the start value, not a number from failed runs
    assert "FAILED" in out.splitlines()[0] and "converged" not in out.splitlines()[0]
    assert any(n.startswith("2 of 2 runs failed (not a physical limit") for n in rep["notes"]), rep["notes"]
    assert not any("(a limit)" in n or "stopped at a physical limit" in n for n in rep["notes"]), rep["notes"]
    # the same through --data
    df = gshlab.triaxial(model="vw", params={"hs": 3000.0}, p0=100.0, e0=0.68, axial_strain=0.1, points=20)
    df.to_csv("own.csv", index=False)
    code, out, err = cli("calibrate", "triaxial", "--model", "vw", "--data", "own.csv", "--fit", "hs",
                         "--max-steps", "1")
    assert code == 1 and "the fit failed" in err, err


def test_failed_runs_during_the_search_are_counted_and_fatal_above_their_share(here):
    """A step budget of 27 carries the start (hs = 5800 MPa: 25 steps) and the data's hs = 3000, not a stiffer
    granulate: the exploration of a box up to 2e4 MPa meets a few failures (counted, noted, penalised; the fit
    stands), one up to 1e6 MPa meets more than FAILED_SHARE of its runs failing (not converged, exit 1)."""
    from gshlab.studies.calibrate import FAILED_SHARE, calibrate_campaign

    few = calibrate_campaign(str(_lab_campaign(here, "max_steps = 27\n", "hs = [1000.0, 20000.0]")))
    opt = few.report["optimizer"]
    assert 0 < opt["failed_runs"] <= FAILED_SHARE * opt["model_runs"] and few.converged
    assert few.values["hs"] == pytest.approx(3000.0, rel=1e-6)
    assert any(n.startswith(f"{opt['failed_runs']} of {opt['model_runs']} runs failed") for n in few.report["notes"])
    many = calibrate_campaign(str(_lab_campaign(here, "max_steps = 27\n", "hs = [1000.0, 1e6]")))
    opt = many.report["optimizer"]
    assert opt["failed_runs"] > FAILED_SHARE * opt["model_runs"] and not many.converged and opt["failed"]
    assert "of the search's" in opt["message"] and "runs failed" in opt["message"]


def test_curves_of_different_tests_are_refused_in_one_data_fit(cli, here):
    """#27 item 2: a triaxial and an oedometer curve were fitted as "2 triaxial tests" (hs = 4554 for 5800, R² = −1.7
    for the oedometer, exit 0)."""
    gshlab.triaxial(model="vw", axial_strain=0.05, points=10).to_csv("vw.csv", index=False)
    gshlab.oedometer(model="vw", sigma_max=500.0, points=10).to_csv("oed.csv", index=False)
    for args in (("--data", "vw.csv", "--data", "oed.csv"), ("--data", "oed.csv", "--data", "vw.csv")):
        code, out, err = cli("calibrate", "--model", "vw", *args, "--fit", "hs", "--json", "f.json")
        assert refused(code, err) and "--campaign" in err and "oed.csv" in err, err
    code, out, err = cli("calibrate", "triaxial", "--model", "vw", "--data", "oed.csv", "--fit", "hs")
    assert refused(code, err) and "oedometer" in err, err
    assert files(here) == ["oed.csv", "vw.csv"]
    with pytest.raises(InputError, match=r"different tests \(vw.csv: triaxial, oed.csv: oedometer\).*campaign"):
        gshlab.calibrate(["vw.csv", "oed.csv"], model="vw", fit="hs", test="triaxial")


def test_a_bound_beyond_the_range_keeps_the_start_and_says_what_it_did(here):
    """#27 item 3: [bounds] hs = [-1.0, 1e300] started at 1e297 and "converged" there (R² = −2.4), with a note that
    the start had moved 0.1 % inside."""
    from gshlab.studies.calibrate import calibrate_campaign

    cal = calibrate_campaign(str(_lab_campaign(here, bounds="hs = [-1.0, 1e300]")))
    rep = cal.report
    assert cal.initial["hs"] == 5800.0 and rep["fitted"]["hs"]["given"] == 5800.0
    assert cal.converged and cal.values["hs"] == pytest.approx(3000.0, rel=1e-3)
    assert not any("start value" in n for n in rep["notes"]), rep["notes"]
    assert "the bounds of hs [-1, 1e+300] reach beyond its range [1, 1e+07] MPa (docs/parameters.md): the search " \
           "stayed inside the range" in rep["notes"], rep["notes"]
    assert rep["fitted"]["hs"]["bounds"] == [1.0, 1e7]  # hs's range (docs/parameters.md)
    # a start outside narrower bounds is moved inside, and the note says from where to where
    cal = calibrate_campaign(str(_lab_campaign(here, bounds="hs = [1000.0, 2500.0]")))
    assert cal.initial["hs"] == pytest.approx(2500.0 - 1.5, rel=1e-9)
    assert any(n.startswith("the start value hs = 5800 MPa lay outside its bounds [1000, 2500]: the search started "
                            "at 2498.5") for n in cal.report["notes"]), cal.report["notes"]
    assert cal.values["hs"] == pytest.approx(2500.0, rel=1e-6) and cal.report["fitted"]["hs"]["at_bound"]


# ------------------------------------------------------------------------------------------------ #27: parameter ranges
def _ends():
    """(model spec, effects, parameter, value, other parameters) at both ends of every parameter's range."""
    from gshlab.models.registry import MODELS

    spec = {"R": "vw+igs", "mR": "vw+igs", "mT": "vw+igs", "beta_r": "vw+igs", "chi": "vw+igs"}
    effects = {"h": "auto,tg_dynamic", "gamma": "auto,tg_dynamic", "alpha1": "auto,ext_alpha1",
               "e_loose": "auto,ext_density_B", "e_close": "auto,ext_density_B"}
    # what else an end needs to be runnable at all (parameters, and test options in "_")
    partners = {("vw", "mT", "high"): {"mR": 20.0}, ("vw", "mR", "low"): {"mT": 1.0},
                ("relaxation", "E_inf", "high"): {"E": 1e12}, ("relaxation", "E", "low"): {"E_inf": 0.0},
                ("vw", "hs", "low"): {"_": {"e0": 0.35}}, ("vw", "n", "low"): {"_": {"e0": 0.3}},
                ("vw", "alpha", "high"): {"ei0": 0.85}, ("vw", "p_min", "high"): {"_": {"p0": 2000.0}},
                ("kolymbas", "p_min", "high"): {"_": {"p0": 2000.0}},
                ("gsh", "e_loose", "low"): {"e_close": 1e-13, "_": {"e0": 1e-12}}}
    out = []
    for name, cls in MODELS.items():
        for p in cls.parameters:
            for side, v in (("low", p.low), ("high", p.high)):
                if (p.low_open if side == "low" else p.high_open):
                    v = v + (1e-9 * max(abs(v), 1e-3) * (1 if side == "low" else -1))
                model = spec.get(p.name, name) if name == "vw" else name
                out.append(pytest.param(model, effects.get(p.name) if name == "gsh" else None, p.name, v,
                                        partners.get((name, p.name, side), {}), id=f"{name}-{p.name}-{side}"))
    return out


@pytest.mark.parametrize("model,effects,name,value,others", _ends())
def test_every_model_at_both_ends_of_every_range_computes_or_says_it_cannot(model, effects, name, value, others):
    """#27 item 6: at every end a drained triaxial test is refused as bad input, fails loudly (exit 1), or its
    error estimate is not below the error it made (against the same run at a 10⁴ times tighter tolerance)."""
    from gshlab.tests_lab.triaxial import run_triaxial

    others = dict(others)
    opts = dict(model=model, params={**others, name: value}, axial_strain=0.02, points=10, **others.pop("_", {}))
    opts["params"].pop("_", None)
    if effects:
        opts["effects"] = effects
    try:
        run = run_triaxial(tol=1e-5, max_steps=20_000, **opts).results[0]
    except InputError:
        return  # refused: one Error: line, exit 2
    if run.stopped is not None and run.stopped.kind == "failure":
        return  # loud: exit 1
    ref = run_triaxial(tol=1e-9, **opts).results[0]
    if ref.stopped is not None and ref.stopped.kind == "failure":
        return  # the reference cannot be had: nothing to hold the estimate to
    n = int(np.sum(np.isclose(run.t[:len(ref.t)], ref.t[:len(run.t)], rtol=0.0, atol=1e-9 * ref.t[-1])))
    scale = max(float(np.max(np.abs(ref.stress[:n]))), 1.0)
    err = float(np.max(np.abs(run.stress[:n] - ref.stress[:n]))) / scale
    assert err <= 3.0 * run.stats.error_estimate + 1e-10, (err, run.stats.error_estimate)


def test_a_parameter_beyond_its_range_is_refused_with_the_reason(cli, here):
    """#27 item 6: --param chi=1e50 (vw+igs; chi's range was (0, inf)) stopped at e_above_ei with q_max = 193 MPa,
    φ_peak = 87° and an error estimate of 3.7e-5; at --tol 1e-10 the rows differed by 20 %."""
    code, out, err = cli("triaxial", "--model", "vw+igs", "--param", "chi=1e50", "--csv", "o.csv")
    assert refused(code, err) and "chi = 1e+50 of model vw is outside (0, 1000]" in err and "error estimate" in err
    assert files(here) == []
    code, out, err = cli("triaxial", "--model", "vw+igs", "--param", "chi=1000", "--axial-strain", "0.01",
                         "--points", "5", "--csv", "o.csv")
    assert code == 0, err


def test_every_parameter_has_a_finite_range_with_a_reason_and_the_published_sets_lie_inside():
    from gshlab.materials import MATERIALS
    from gshlab.materials_view import ranges_markdown
    from gshlab.models.registry import MODELS

    for name, cls in MODELS.items():
        for p in cls.parameters:
            assert math.isfinite(p.low) and math.isfinite(p.high) and p.low < p.high, (name, p.name)
            assert p.why, (name, p.name)
    for m in MATERIALS.values():
        for model in m.params:
            if model != "igs":
                gshlab.build_model("vw+igs" if model == "vw" else model, m.name)  # raises outside a range
    page = (Path(__file__).resolve().parents[1] / "docs" / "parameters.md").read_text()
    assert ranges_markdown() in page, "docs/parameters.md: regenerate its tables from the declarations"


def test_the_error_estimate_bounds_the_error_from_both_sides_to_the_end_of_chis_range():
    """Where χ ends (1e3) the estimate still bounds the error and is not far above it, as at the published 6."""
    from gshlab.tests_lab.triaxial import run_triaxial

    for chi in (6.0, 1000.0):
        run, ref = (run_triaxial(model="vw+igs", params={"chi": chi}, tol=tol, axial_strain=0.05, points=50).results[0]
                    for tol in (1e-5, 1e-10))
        err = float(np.max(np.abs(run.stress - ref.stress)) / np.max(np.abs(ref.stress)))
        assert err <= run.stats.error_estimate <= 1e3 * err, (chi, err, run.stats.error_estimate)


# ------------------------------------------------------------------------------------------------ 6. exit 2, nothing
@pytest.mark.parametrize("args", [
    ("triaxial", *SMALL, "--csv", "out.csv", "--json", "nodir/o.json"),
    ("triaxial", *SMALL, "--csv", "out.csv", "--plot", "nodir/o.png"),
    ("cyclic", "--model", "vw", "--cycles", "1", "--csv", "out.csv", "--table", "nodir/t.csv"),
    ("compare", "triaxial", *SMALL, "--csv", "out.csv", "--metrics", "nodir/m.csv"),
    ("moduli", "--model", "vw", "--csv", "nodir/m.csv", "--json", "o.json"),
    ("sweep", "triaxial", *SMALL, "-q", "--grid", "p0=50,100", "--csv", "out.csv", "--json", "nodir/o.json"),
], ids=lambda a: " ".join(a)[:30])
def test_every_output_is_checked_before_any_is_written(cli, here, args):
    assert_refused_nothing_written(cli, here, *args)


# ------------------------------------------------------------------------------------------------ 7. sweeps
@pytest.mark.parametrize("grid", ["tol=1e-5,0", "material=karlsruhe,mars", "points=3,0", "material=ham-river",
                                  "integrator=dopri5,nosuch", "drained=maybe", "hs=1000,-5"])
def test_every_swept_value_is_checked_before_anything_runs(cli, here, grid):
    assert_refused_nothing_written(cli, here, "sweep", "triaxial", *SMALL, "-q", "--grid", "p0=50,100",
                                   "--grid", grid, "--csv", "s.csv")


@pytest.mark.parametrize("kw", [
    {"grid": {"drained": ["no"]}}, {"grid": {"p0": ["50"]}}, {"grid": {"hs": [True]}}, {"grid": 5},
    {"grid": {"p0": [50]}, "jobs": "2"}, {"grid": {"p0": [50]}, "jobs": True}, {"grid": {"p0": [50]}, "seed": "x"},
    {"grid": {"p0": [50]}, "progress": "no"}, {"grid": {"p0": [50]}, "audit": "no"},
    {"grid": {"p0": [50]}, "scheduler": 5}, {"random": {"p0": (50, "60")}, "samples": 2},
], ids=lambda k: str(k)[:40])
def test_the_python_sweep_checks_types_strictly(kw):
    with pytest.raises(InputError):
        gshlab.sweep("triaxial", model="vw", axial_strain=0.01, points=3, **kw)


def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (from /proc), zombies left out."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            fields = Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(d))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _workers(pid: int) -> list[int]:
    return [c for c in _children(pid) if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes()]


def _small_batches(n_points: int, per_batch: int):
    from gshlab.studies.sweep import Batch, prepare

    grid = ["p0=" + ",".join(str(50 + 5 * i) for i in range(n_points))]
    lab, base, axes, points, _ = prepare("triaxial", {"model": "vw", "axial_strain": 0.01, "points": 3}, grid)
    return [Batch("triaxial", base, axes, [(i, points[i]) for i in range(k, min(k + per_batch, n_points))],
                  audit=False) for k in range(0, n_points, per_batch)]


def _signalling_workers_once(sig: int, total: int):
    """A sweep's progress that, when the first batch comes back, sends ``sig`` to every worker (one is busy with the
    next); and the list of the workers it signalled."""
    from gshlab.studies.sweep import Progress

    hit = []

    class Once(Progress):
        def update(self, n):
            super().update(n)
            if not hit:
                for pid in _workers(os.getpid()):
                    os.kill(pid, sig)
                    hit.append(pid)

    return Once(total, 1, enabled=False), hit


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_killed_workers_lose_no_batch():
    from gshlab.studies.sweep import Progress, _frame_of_packs, execute_in_process, execute_local

    batches = _small_batches(12, 2)
    progress, killed = _signalling_workers_once(signal.SIGKILL, 12)
    packs, _ = execute_local(batches, 2, progress)
    assert killed
    assert [e for p in packs for e in p.errors] == []
    assert sorted(r["point"] for p in packs for r in p.summary) == list(range(12))
    got = _frame_of_packs([p.frame for p in sorted(packs, key=lambda p: p.first)])
    ref, _ = execute_in_process(batches, Progress(12, 1, enabled=False))
    want = _frame_of_packs([p.frame for p in ref])
    assert np.array_equal(got.select_dtypes("number").to_numpy(), want.select_dtypes("number").to_numpy())
    assert _workers(os.getpid()) == []


class _KillsItsWorker:
    """Unpickled in a worker, it ends that worker at once (as a segfault or the OOM killer would)."""

    def __reduce__(self):
        return os._exit, (3,)


def test_a_batch_that_kills_every_worker_is_given_up_after_bounded_attempts(monkeypatch):
    from gshlab.studies import sweep as sw

    monkeypatch.setattr(sw, "MAX_ATTEMPTS", 2)
    good = _small_batches(2, 2)[0]
    deadly = sw.Batch("triaxial", good.base_args, good.axes, [(7, _KillsItsWorker())])
    packs, _ = sw.execute_local([deadly, good], 1, sw.Progress(3, 1, enabled=False))
    errors = [e for p in packs for e in p.errors]
    assert [e["point"] for e in errors] == [7] and "2 times: given up" in errors[0]["message"]
    assert sorted(r["point"] for p in packs for r in p.summary) == [0, 1] and all(
        r["status"] == "ok" for p in packs for r in p.summary)


# ------------------------------------------------------------------------------------------------ 8. orphans
def _gshlab(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "gshlab", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            **kw)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_signalled_sweep_leaves_no_process_and_no_file(tmp_path, sig):
    grid = "p0=" + ",".join(str(50 + i) for i in range(2000))
    proc = _gshlab("sweep", "triaxial", "--model", "elastic", "--material", "reference-elastic", "--axial-strain",
                   "0.001", "--points", "3", "--grid", grid, "--jobs", "2", "--batch", "5", "-q", "--csv", "s.csv",
                   cwd=tmp_path)
    deadline = time.monotonic() + 90
    while len(_workers(proc.pid)) < 2 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    kids = _children(proc.pid)  # the workers and multiprocessing's resource tracker
    assert len(_workers(proc.pid)) == 2, proc.communicate(timeout=5)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    if sig == signal.SIGTERM:
        assert proc.returncode == 143 and b"stopped by signal 15" in err and b"Traceback" not in err
    else:
        assert proc.returncode == -signal.SIGKILL
    deadline = time.monotonic() + 15
    while any(_alive(k) for k in kids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert [k for k in kids if _alive(k)] == []
    if sig == signal.SIGTERM:
        assert files(tmp_path) == []  # no table, no temporary file


# ------------------------------------------------------------------------------------------------ 9. types
@pytest.mark.parametrize("kw", [
    {"drained": "no"}, {"drained": 0}, {"p0": True}, {"points": "3"}, {"points": 3.5}, {"params": {"hs": True}},
    {"params": {"vw": {"hs": "1000"}}}, {"material": "mars"}, {"integrator": ["rk4"]}, {"sigma0": "100,50"},
    {"model": 5}, {"effects": 5}, {"max_steps": 10**30}, {"rate": float("nan")}, {"bogus": 1},
], ids=lambda k: str(k)[:30])
def test_the_python_api_raises_input_error_for_wrong_types(kw):
    with pytest.raises(InputError):
        gshlab.triaxial(**{"model": "vw", "axial_strain": 0.01, "points": 3, **kw})


@pytest.mark.parametrize("arg", [None, 3.0, b"x.toml", ["a"], "descriptor"])
def test_run_takes_a_file_name_or_a_dict_and_never_a_descriptor(arg):
    r, w = os.pipe()
    try:
        with pytest.raises(InputError):
            gshlab.run(r if arg == "descriptor" else arg)  # run(5) once opened (and closed) file descriptor 5
        os.fstat(r)  # still open
    finally:
        os.close(r)
        os.close(w)


def test_a_params_file_takes_numbers_only(cli, here):
    toml(here, "hs = true\n", "p.toml")
    assert_refused_nothing_written(cli, here, "triaxial", *SMALL, "--params", "p.toml", "--csv", "out.csv")


# ------------------------------------------------------------------------------------------------ 11. kernel cache
def _copy_package(dst: Path) -> Path:
    src = Path(gshlab.__file__).parent
    shutil.copytree(src, dst / "gshlab", ignore=shutil.ignore_patterns("__pycache__"))
    later = time.time() + 3600
    for f in (dst / "gshlab").rglob("*.py"):
        os.utime(f, (later, later))
    return dst / "gshlab"


def test_the_cache_key_follows_the_content_not_the_file_times(tmp_path):
    from gshlab import jit

    copy = _copy_package(tmp_path)
    assert jit.cache_key(copy) == jit.cache_key()
    kernels = copy / "engine" / "segment.py"
    kernels.write_text(kernels.read_text() + "\n# an edit\n")
    assert jit.cache_key(copy) != jit.cache_key()


def _square(x):
    return x * x + 1.0


def test_compiling_is_announced_once_and_a_warm_cache_is_silent(tmp_path, monkeypatch):
    import numba

    from gshlab import jit

    if jit.backend() != "numba":
        pytest.skip("pure-Python kernels")
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(jit, "_said", set())
    cold, warm = StringIO(), StringIO()
    with jit.messages_to(cold):
        assert jit.kernel(_square)(3.0) == 10.0
    assert cold.getvalue().count("gshlab: compiling kernels (once, about") == 1
    monkeypatch.setattr(jit, "_said", set())
    with jit.messages_to(warm):
        assert jit.kernel(_square)(3.0) == 10.0  # a new dispatcher: loads what the first one saved
    assert warm.getvalue() == ""


def _loaded_index_files(err: str) -> list[Path]:
    return [Path(line.split("index loaded from ", 1)[1].strip().strip("'\""))
            for line in err.splitlines() if "index loaded from" in line]


def test_a_damaged_kernel_cache_is_rebuilt_with_one_warning(tmp_path):
    from gshlab import jit

    if jit.backend() != "numba":
        pytest.skip("pure-Python kernels")
    import numba

    cache = tmp_path / "cache"
    shutil.copytree(numba.config.CACHE_DIR, cache / Path(numba.config.CACHE_DIR).name)
    env = dict(os.environ, GSHLAB_CACHE_DIR=str(cache))
    args = [sys.executable, "-m", "gshlab", "triaxial", *SMALL, "--csv", "-"]
    first = subprocess.run(args, capture_output=True, text=True, env=dict(env, NUMBA_DEBUG_CACHE="1"), timeout=120)
    assert first.returncode == 0, first.stderr
    index = _loaded_index_files(first.stdout + first.stderr)
    assert index
    # the smallest kernel this run loads: its data truncated, its index garbage
    victim = min(index, key=lambda p: sum(f.stat().st_size for f in p.parent.glob(p.stem + ".*.nbc")))
    for f in victim.parent.glob(victim.stem + ".*.nbc"):
        f.write_bytes(f.read_bytes()[:40])
    victim.write_bytes(b"garbage")
    damaged = subprocess.run(args, capture_output=True, text=True, env=env, timeout=120)
    warning, *rest = damaged.stderr.splitlines()
    assert damaged.returncode == 0 and rest == first.stderr.splitlines(), damaged.stderr  # the summary as before
    assert warning.startswith("gshlab: warning: a compiled-kernel cache entry") and "compiling again" in warning
    expected = subprocess.run(args, capture_output=True, text=True, env=env, timeout=120)
    assert expected.returncode == 0 and expected.stderr == first.stderr  # rebuilt: no warning any more
    csv = [line for line in first.stdout.splitlines() if not line.startswith("[cache]")]
    assert damaged.stdout.splitlines() == expected.stdout.splitlines() == csv


#: the 8 bytes of √3 as a float64 in machine code, and what an attack put there (issue #27 item 5)
ROOT3, NOT_ROOT3 = np.float64(math.sqrt(3.0)).tobytes(), np.float64(1.8).tobytes()
VW_TRIAXIAL = ("triaxial", "--model", "vw", "--material", "karlsruhe")


def _cache_copy(tmp_path) -> tuple[Path, dict]:
    """A copy of this process's kernel cache (its folder) and the environment of a gshlab process that runs the
    compiled kernels from it."""
    from gshlab import jit

    if not jit.activate():
        pytest.skip("numba not available: no compiled kernels to cache")
    import numba

    folder = tmp_path / "cache" / Path(numba.config.CACHE_DIR).name
    shutil.copytree(numba.config.CACHE_DIR, folder)
    return folder, dict(os.environ, GSHLAB_CACHE_DIR=str(folder.parent), GSHLAB_JIT="1")


def _compiled_run(env: dict, *args):
    return subprocess.run([sys.executable, "-m", "gshlab", *args], capture_output=True, text=True, env=env,
                          timeout=600)


def _entry(folder: Path, kernel: str) -> Path:
    """The one data file of ``kernel`` ('models/_routes.form') in a cache folder."""
    files = sorted(folder.glob(f"{kernel}-*.nbc"))
    assert len(files) == 1, files
    return files[0]


def _healed(first, damaged, again) -> None:
    """The damaged cache gave the numbers of the sound one with one warning line; the next run has no warning."""
    assert first.returncode == damaged.returncode == again.returncode == 0, damaged.stderr
    warning, *rest = damaged.stderr.splitlines()
    assert warning.startswith("gshlab: warning: a compiled-kernel cache entry") and "compiling again" in warning
    assert rest == first.stderr.splitlines() == again.stderr.splitlines()
    assert damaged.stdout == first.stdout == again.stdout  # the summary: φ_peak 32.14° (30.97° from the damage)


def test_eight_changed_bytes_in_a_cached_kernel_do_not_change_the_numbers(tmp_path):
    """issue #27 item 5: √3 → 1.8 in the routing's rate form made ``gshlab triaxial --model vw`` report φ_peak
    30.97° instead of 32.14°, exit 0, no warning. Each entry carries a checksum: the change is caught when the entry
    is loaded, the entry removed and compiled again, one warning line."""
    folder, env = _cache_copy(tmp_path)
    first = _compiled_run(env, *VW_TRIAXIAL)  # (compiles what the copy lacks)
    entry = _entry(folder, "models/_routes.form")
    data = entry.read_bytes()
    assert ROOT3 in data
    entry.write_bytes(data.replace(ROOT3, NOT_ROOT3, 1))
    _healed(first, _compiled_run(env, *VW_TRIAXIAL), _compiled_run(env, *VW_TRIAXIAL))


def test_a_cache_entry_swapped_for_another_kernels_is_healed(tmp_path):
    """issue #27 item 5: the rate form's cache file replaced by the state rates' gave "internal error (TypeError:
    state_rates expected 9 arguments, got 10)" on every run, never healing. Each entry names the kernel and
    signature compiled into it: the swap is caught when it is loaded and compiled again."""
    folder, env = _cache_copy(tmp_path)
    first = _compiled_run(env, *VW_TRIAXIAL)
    shutil.copyfile(_entry(folder, "models/_routes.state_rates"), _entry(folder, "models/_routes.form"))
    _healed(first, _compiled_run(env, *VW_TRIAXIAL), _compiled_run(env, *VW_TRIAXIAL))


def _times_root3(x):
    return x * 1.7320508075688772


def _times_three(x):
    return x * 3.0


def test_every_cache_entry_is_checked_when_it_is_loaded(tmp_path, monkeypatch):
    """The check itself, on two small kernels of one signature: a changed constant and an entry swapped for the
    other kernel's are each caught on load (one warning), and the kernel computes what its source says."""
    import numba

    from gshlab import jit

    if not jit.activate():
        pytest.skip("numba not available")
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
    right = 2.0 * 1.7320508075688772
    assert jit.kernel(_times_root3)(2.0) == right and jit.kernel(_times_three)(2.0) == 6.0  # compiled and saved
    (mine,), (other,) = (list(tmp_path.rglob(f"*{name}-*.nbc")) for name in ("_times_root3", "_times_three"))
    sound = mine.read_bytes()
    for damage in (lambda: mine.write_bytes(sound.replace(ROOT3, NOT_ROOT3)),
                   lambda: shutil.copyfile(other, mine)):
        damage()
        monkeypatch.setattr(jit, "_said", set())
        err = StringIO()
        with jit.messages_to(err):
            assert jit.kernel(_times_root3)(2.0) == right  # a new dispatcher: loads, checks, compiles again
        assert err.getvalue().count("gshlab: warning: a compiled-kernel cache entry") == 1, err.getvalue()
        err = StringIO()
        with jit.messages_to(err):
            assert jit.kernel(_times_root3)(2.0) == right
        assert err.getvalue() == ""  # healed: the entry written again is sound


# ------------------------------------------------------------------------------------------------ signals, stdout
def _interrupt_while_writing(monkeypatch, signum):
    """Deliver ``signum`` in the middle of writing the CSV, whatever the machine's load, whether the table is a
    DataFrame or the command line's pandas-free gshlab.table.Table. The writer signals its own thread: a signal aimed
    at the calling thread is delivered before ``signal.pthread_kill`` returns, and CPython runs the real handler
    inside that call, so the handler's exception comes out of it — nothing is left to the scheduler. (``os.kill`` of
    the process, with a sleep for the handler to interrupt, did not: POSIX promises delivery to the caller before
    ``kill`` returns only when no other thread has the signal unblocked, and numpy's BLAS threads do; it exited 0
    under load.) If no handler raises, the write fails with an AssertionError, never passes by chance."""
    import threading

    from gshlab.table import Table

    for cls in (pd.DataFrame, Table):
        def interrupted_to_csv(self, *a, real=cls.to_csv, **k):
            assert threading.current_thread() is threading.main_thread()  # where Python runs signal handlers
            real(self.head(1), *a, **k)  # part of the file is in the temporary file
            signal.pthread_kill(threading.get_ident(), signum)  # the handler raises here
            raise AssertionError(f"signal {signum} did not interrupt the write")  # (an internal error: exit 1)

        monkeypatch.setattr(cls, "to_csv", interrupted_to_csv)


@pytest.mark.parametrize("signum, code, line", [(signal.SIGINT, 130, "Error: interrupted"),
                                                (signal.SIGTERM, 143, "Error: stopped by signal 15")])
def test_an_interrupt_mid_write_leaves_the_old_file_and_no_temporary(cli, here, monkeypatch, signum, code, line):
    (here / "out.csv").write_text("precious\n")
    before = signal.getsignal(signal.SIGTERM)
    _interrupt_while_writing(monkeypatch, signum)
    got, out, err = cli("triaxial", *SMALL, "--csv", "out.csv")
    assert got == code and err.strip().splitlines()[-1] == line, err
    assert files(here) == ["out.csv"] and (here / "out.csv").read_text() == "precious\n"
    assert signal.getsignal(signal.SIGTERM) is before  # the entry point put the old handler back


def test_a_closed_stdout_is_refused_before_the_run(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "gshlab", "triaxial", *SMALL, "--csv", "-"], cwd=tmp_path,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=60,
                          preexec_fn=lambda: os.close(1))
    assert refused(proc.returncode, proc.stderr) and "stdout is closed" in proc.stderr
    assert files(tmp_path) == []


def test_a_reader_that_goes_away_ends_the_run_quietly(tmp_path):
    proc = _gshlab("triaxial", "--model", "vw", "--axial-strain", "0.01", "--points", "20000", "--csv", "-",
                   cwd=tmp_path)
    assert proc.stdout.readline().startswith(b"model,")
    proc.stdout.close()  # as `| head -1` does
    err = proc.stderr.read()
    # quietly: nothing on stderr but the run's own warnings (the audit's, which come before the table)
    assert proc.wait(timeout=60) == 141 and all(line.startswith(b"gshlab: warning: ") for line in err.splitlines())
    assert files(tmp_path) == []


# ------------------------------------------------------------------------------------------------ properties
BAD_OPTION_VALUES = {
    "--p0": ["true", "abc", "", "nan", "-1", "0", "1e300"], "--e0": ["2", "0", "-0.1", "x", "inf"],
    "--tol": ["0", "1", "nan", "1e-300", "yes"], "--points": ["0", "2.5", "-3", "1e9", "three"],
    "--max-steps": ["0", "-1", "1e30", "99999999999999999999", "x"], "--axial-strain": ["0", "1", "-0.1", "nan"],
    "--material": ["mars", ""], "--integrator": ["nosuch", ""], "--effects": ["nosuch"],
    "--param": ["hs=true", "hs=nan", "nosuch=1", "hs"], "--h0": ["1e-3"],
}


@st.composite
def option_sets(draw):
    """A rate anywhere from 1e-300 to 1e300 and, sometimes, options with wrong types or extreme values."""
    rate = 10.0 ** draw(st.one_of(st.floats(-12, 4), st.floats(-300, 300)))  # about and far beyond the range
    args = ["--rate", draw(st.sampled_from([f"{rate:.6g}", f"{rate:.17g}"]))]
    for opt in draw(st.lists(st.sampled_from(sorted(BAD_OPTION_VALUES)), max_size=2, unique=True)):
        args += [opt, draw(st.sampled_from(BAD_OPTION_VALUES[opt]))]
    return args


@FAST
@given(option_sets())
def test_property_extreme_or_mistyped_options_give_the_numbers_or_nothing(cli, tmp_path_factory, args):
    folder = tmp_path_factory.mktemp("opt")
    csv = folder / "out.csv"
    code, out, err = cli("triaxial", *SMALL, *args, "--csv", csv)
    if code == 0:  # then only the rate was set, within its range: rate independence
        assert q_end(csv) == pytest.approx(Q_SMALL, rel=1e-6), args
    else:
        assert refused(code, err), (args, code, err)
        assert files(folder) == [], args


TOML_BAD = {
    "igs": ['"no"', "1", "[true]"], "u_pore": ['"false"', "0"], "tol": ['"1e-5"', "true", "0", "nan"],
    "max_steps": ['"100"', "0", "1e30", "2.5"], "integrator": ['["rk4"]', "5", '"nosuch"'], "effects": ["5", "[1]"],
    "material": ['"mars"', "3"], "model": ["3", '"nosuch"', "[]"], "name": ["5"], "junk": ["1"],
}
START_BAD = {"p0": ["true", '"100"', "-5", "1e300", "nan"], "e0": ["2", "true", "0"], "sig": ['["a", 1, 1, 0, 0, 0]',
             "[1, 2]"], "h0": ['"abc"'], "Tg0": ["5"], "sig_a": ["100"]}
SEGMENT_BAD = {"points": ["inf", "0", '"3"', "1e9", "2.5"], "spin": ["[nan, 0, 0]", "[1, 2]", '"x"', "[1e300, 0, 0]"],
               "steps": ["0", '"10"', "1e30"], "stop": ["5", '["q >> 3"]'], "name": ["5"], "bogus": ["1"]}


@st.composite
def toml_documents(draw):
    """The small triaxial path as a run file, sometimes with one wrong-typed or extreme key in each part."""
    top, start, seg = {}, {}, {}
    for table, bad in ((top, TOML_BAD), (start, START_BAD), (seg, SEGMENT_BAD)):
        if draw(st.booleans()):
            key = draw(st.sampled_from(sorted(bad)))
            table[key] = draw(st.sampled_from(bad[key]))
    text = 'model = "vw"\n' + "".join(f"{k} = {v}\n" for k, v in top.items() if k != "model")
    if "model" in top:
        text = f"model = {top['model']}\n" + text.split("\n", 1)[1]
    text += SEGMENT + "".join(f"{k} = {v}\n" for k, v in seg.items())
    if start:
        text += "[start]\n" + "".join(f"{k} = {v}\n" for k, v in start.items())
    return text


@FAST
@given(toml_documents())
def test_property_run_files_with_wrong_types_give_the_numbers_or_nothing(cli, tmp_path_factory, text):
    folder = tmp_path_factory.mktemp("toml")
    (folder / "t.toml").write_text(text)
    code, out, err = cli("run", folder / "t.toml", "--csv", folder / "out.csv")
    if code == 0:  # only a harmless key was set (a name): the reference numbers
        assert q_end(folder / "out.csv") == pytest.approx(Q_SMALL, rel=1e-6), text
    else:
        assert refused(code, err), (text, code, err)
        assert files(folder) == ["t.toml"], text


@FAST
@given(st.floats(-300, 300), st.booleans())
def test_property_path_durations_and_rates_are_rate_independent_or_refused(cli, tmp_path_factory, exponent, as_rate):
    folder = tmp_path_factory.mktemp("dur")
    x = 10.0 ** exponent
    seg = (f'[[segment]]\neps_a = {{rate = {0.01 / x!r}}}\nsig_r = "hold"\npoints = 3\nduration = {x!r}\n'
           if as_rate and math.isfinite(0.01 / x) else SEGMENT + f"duration = {x!r}\n")
    (folder / "t.toml").write_text('model = "vw"\n' + seg)
    code, out, err = cli("run", folder / "t.toml", "--csv", folder / "out.csv")
    if code == 0:
        assert q_end(folder / "out.csv") == pytest.approx(Q_SMALL, rel=1e-6), seg
    else:
        assert refused(code, err), (seg, code, err)
        assert files(folder) == ["t.toml"]


def test_an_admissible_run_writes_every_output(cli, here):
    """The control of the tests above: the same helpers see the numbers when there are numbers to see."""
    code, out, err = cli("triaxial", *SMALL, "--csv", "out.csv", "--json", "out.json")
    assert code == 0 and files(here) == ["out.csv", "out.json"]
    assert q_end("out.csv") == pytest.approx(Q_SMALL, rel=1e-6) and json.loads(Path("out.json").read_text())["models"]


# ================================================================================================ issue #27, items 7-14
# ------------------------------------------------------------------------------------------------ 7. signals
def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "gone"


def _wait_for(condition, timeout: float = 120.0) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def _ended_by(sig: int, code: int, err: bytes) -> bool:
    """Exit 128 + sig with the one ``Error:`` line of that signal (and the run's own warnings), no traceback."""
    want = "Error: interrupted" if sig == signal.SIGINT else f"Error: stopped by signal {sig}"
    lines = err.decode().strip().splitlines()
    return code == 128 + sig and lines[-1] == want and "Traceback" not in err.decode() and all(
        ln.startswith("gshlab: ") for ln in lines[:-1])


LONG_RUNS = {"cyclic": ("cyclic", "--model", "vw+igs", "--cycles", "3000", "--csv", "o.csv"),
             "dss": ("dss", "--cyclic", "--gamma-amplitude", "1e-4", "--model", "vw+igs", "--cycles", "3000", "--csv", "o.csv")}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
@pytest.mark.parametrize("sig, run", [(signal.SIGTERM, "cyclic"), (signal.SIGINT, "cyclic"),
                                      (signal.SIGHUP, "cyclic"), (signal.SIGTERM, "dss")])
def test_a_signal_in_the_middle_of_a_compiled_run_ends_it_cleanly(tmp_path, sig, run):
    """Issue #27 item 7: a signal arriving while a kernel runs crashed the process (exit 139, numba boxing the
    kernel's named tuple by calling Python, whose failure it does not check). The run is well inside its integration
    when the signal comes (3 s of CPU, of some 20 s), and almost all of that time is spent in kernels."""
    proc = _gshlab(*LONG_RUNS[run], cwd=tmp_path)
    assert _wait_for(lambda: proc.poll() is not None or _cpu_seconds(proc.pid) > 3.0)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    assert _ended_by(sig, proc.returncode, err), (proc.returncode, err)
    assert files(tmp_path) == []  # no table, no temporary file


def _program(folder: Path, prelude: str, *args) -> subprocess.Popen:
    """``gshlab ARGS`` as the program (``python -m gshlab``), after ``prelude`` (Python code: patches that stop the
    process with SIGSTOP at the moment a test wants to deliver a signal)."""
    script = folder.parent / f"{folder.name}-program.py"
    script.write_text("import os, signal, sys, runpy\n" + prelude + f"\nsys.argv = ['gshlab', *{list(args)!r}]\n"
                      "runpy.run_module('gshlab', run_name='__main__', alter_sys=True)\n")
    return subprocess.Popen([sys.executable, str(script)], cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _deliver(proc: subprocess.Popen, *sigs) -> None:
    """Once ``proc`` has stopped itself: the signals, then SIGCONT (they are handled where it stopped)."""
    assert _wait_for(lambda: _state(proc.pid) in ("T", "Z", "gone"), 60), proc.communicate()
    assert _state(proc.pid) == "T", proc.communicate()
    for s in sigs:
        proc.send_signal(s)
    proc.send_signal(signal.SIGCONT)


STOP_SELF = "os.kill(os.getpid(), signal.SIGSTOP)"
#: stop while the command line loads (click is imported after the handlers are installed)
AT_IMPORT = f"""
class _StopAtClick:
    def find_spec(self, name, path=None, target=None):
        if name == "click":
            sys.meta_path.remove(self)
            {STOP_SELF}
sys.meta_path.insert(0, _StopAtClick())
"""
#: stop at interpreter shutdown, the command done
AT_SHUTDOWN = f"import atexit\natexit.register(lambda: {STOP_SELF})"
#: stop at the first rename of the command's outputs (every temporary file complete; not a kernel-cache entry's)
AT_RENAME = f"""
_replace, _renaming = os.replace, []
def _stop_at_rename(src, dst):
    if not _renaming and os.path.basename(dst).startswith("out."):
        _renaming.append(src)
        {STOP_SELF}
    return _replace(src, dst)
os.replace = _stop_at_rename
"""
#: stop when the outputs, all complete in their temporary files, are about to be committed; then before the first
#: temporary file is removed
AT_COMMIT = f"""
import gshlab.io as _io
_commit, _remove, _temporary = _io._Stage.commit, os.remove, []
def _stop_at_commit(self):
    _temporary.extend(f[0] for f in self.files)
    {STOP_SELF}
    return _commit(self)
def _stop_at_removal(path):
    if path in _temporary:
        _temporary.clear()
        {STOP_SELF}
    return _remove(path)
_io._Stage.commit, os.remove = _stop_at_commit, _stop_at_removal
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_the_command_line_loads_is_an_exit_code_not_a_traceback(tmp_path, sig):
    proc = _program(tmp_path, AT_IMPORT, "triaxial", *SMALL, "--csv", "out.csv")
    _deliver(proc, sig)
    out, err = proc.communicate(timeout=60)
    assert _ended_by(sig, proc.returncode, err) and out == b"", (proc.returncode, err)
    assert files(tmp_path) == []


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_a_signal_at_interpreter_shutdown_is_the_signal_s_exit_code_with_the_outputs_complete(tmp_path, sig):
    proc = _program(tmp_path, AT_SHUTDOWN, "triaxial", *SMALL, "--csv", "out.csv")
    # one thread (signals.one_thread): a signal that lands on a library's thread at shutdown is flagged for a main
    # thread that may have run its last bytecode (exit 0: 6 in 30 before, with numpy's OpenBLAS thread)
    assert _wait_for(lambda: _state(proc.pid) in ("T", "Z", "gone"), 60)
    assert len(os.listdir(f"/proc/{proc.pid}/task")) == 1
    _deliver(proc, sig)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig and b"Traceback" not in err, (proc.returncode, err)
    assert files(tmp_path) == ["out.csv"] and q_end(tmp_path / "out.csv") == pytest.approx(Q_SMALL, rel=1e-6)
    assert b"q_max" in out  # the summary was out before the signal


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_a_second_signal_during_the_cleanup_of_the_first_is_ignored(tmp_path):
    (tmp_path / "out.csv").write_text("precious\n")
    proc = _program(tmp_path, AT_COMMIT, "triaxial", *SMALL, "--csv", "out.csv")
    _deliver(proc, signal.SIGTERM)  # the table complete in its temporary file: stopped before the rename
    _deliver(proc, signal.SIGINT)  # the temporary file about to be removed
    out, err = proc.communicate(timeout=60)
    assert _ended_by(signal.SIGTERM, proc.returncode, err), (proc.returncode, err)
    assert files(tmp_path) == ["out.csv"] and (tmp_path / "out.csv").read_text() == "precious\n"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_sigterm_then_sigint_to_a_sweep_leave_no_traceback_and_no_process(tmp_path):
    grid = "p0=" + ",".join(str(50 + i) for i in range(2000))
    proc = _gshlab("sweep", "triaxial", "--model", "elastic", "--material", "reference-elastic", "--axial-strain",
                   "0.001", "--points", "3", "--grid", grid, "--jobs", "2", "--batch", "5", "-q", "--csv", "s.csv",
                   cwd=tmp_path)
    assert _wait_for(lambda: len(_workers(proc.pid)) == 2 or proc.poll() is not None, 90)
    kids = _children(proc.pid)
    proc.send_signal(signal.SIGTERM)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    first = signal.SIGINT if proc.returncode == 130 else signal.SIGTERM  # the one handled first wins
    assert _ended_by(first, proc.returncode, err), (proc.returncode, err)
    assert _wait_for(lambda: not any(_alive(k) for k in kids), 15)
    assert files(tmp_path) == []


def _numba_unpickle(handler, signum):
    """Named as numba's helper that boxes a compiled function's value by calling Python."""
    return handler(signum, sys._getframe())


def test_the_handler_raises_a_signal_only_outside_numba_s_boxing(monkeypatch):
    from gshlab.cli import signals

    seen = []
    old = signal.signal(signal.SIGUSR1, lambda s, f: seen.append(s))
    monkeypatch.setattr(signals, "_phase", "run")
    try:
        assert _numba_unpickle(signals._handler, signal.SIGUSR1) is None  # not raised there: handled again later
        assert _wait_for(lambda: seen, 10) and seen == [signal.SIGUSR1] and signals._phase == "run"
        with pytest.raises(signals.Stopped):
            signals._handler(signal.SIGUSR1, sys._getframe())
        assert signals._phase == "stopping"
        assert signals._handler(signal.SIGTERM, sys._getframe()) is None  # later signals: the cleanup goes on
    finally:
        signal.signal(signal.SIGUSR1, old)


BOXING = """
import os, signal, sys, threading, time
from collections import namedtuple
import numba
Out = namedtuple("Out", ["a", "b"])

@numba.njit(nogil=True)
def busy(n):
    x = 0.0
    for i in range(n):
        x += (i % 7) * 1e-9
    return Out(x, n)

busy(10)
n = 1
while True:  # a call of about 0.3 s
    t = time.perf_counter(); busy(n); dt = time.perf_counter() - t
    if dt > 0.3:
        break
    n *= 2
if sys.argv[1] == "gshlab":
    from gshlab.cli import signals
    signals._phase = "run"
    signal.signal(signal.SIGUSR1, signals._handler)
else:
    def plain(s, f):
        raise RuntimeError("signal")
    signal.signal(signal.SIGUSR1, plain)
threading.Thread(target=lambda: (time.sleep(0.1), os.kill(os.getpid(), signal.SIGUSR1))).start()
try:
    busy(n)
    time.sleep(2.0)  # the signal is raised by then
except BaseException as e:
    print(type(e).__name__)
"""


@pytest.mark.parametrize("handler", ["raising", "gshlab"])
def test_numba_boxing_a_named_tuple_crashes_under_a_raising_handler_but_not_under_gshlab_s(tmp_path, handler):
    """The mechanism of item 7, alone: a signal pending when a compiled function returns a named tuple is handled
    inside numba's Python helper that unpickles the tuple's class; a handler that raises there makes numba call
    NULL (a segfault). gshlab's handler raises it after the helper returns."""
    from gshlab import jit

    if jit.backend() != "numba":
        pytest.skip("pure-Python kernels")
    (tmp_path / "boxing.py").write_text(BOXING)
    proc = subprocess.run([sys.executable, "boxing.py", handler], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120, env=dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path)))
    if handler == "raising":
        assert proc.returncode == -signal.SIGSEGV, (proc.returncode, proc.stderr)
    else:
        assert proc.returncode == 0 and proc.stdout.strip() == "Stopped", (proc.returncode, proc.stderr)


def test_a_segment_in_bounded_kernel_calls_gives_the_same_numbers(monkeypatch):
    """The segment loop pauses after a budget of right-hand sides and resumes exactly: a budget of a few
    evaluations (a pause every step or so) gives every number bit for bit, adaptive, fixed-step and implicit."""
    from gshlab.engine import segment

    runs = [lambda: gshlab.cyclic(model="vw+igs", cycles=1, points_per_cycle=8),
            lambda: gshlab.triaxial(model="gsh", axial_strain=0.02, points=5, integrator="sdirk4"),
            lambda: gshlab.triaxial(model="vw", drained=False, axial_strain=0.02, points=5, integrator="rk4"),
            lambda: gshlab.oedometer(model="kolymbas", points=5, integrator="fehlberg23")]
    for run in runs:
        whole = run()
        monkeypatch.setattr(segment, "EVALS_PER_CALL", 13)
        paused = run()
        monkeypatch.undo()
        assert whole.shape == paused.shape
        assert np.array_equal(whole.select_dtypes("number").to_numpy(), paused.select_dtypes("number").to_numpy())
        a, b = whole.attrs["gshlab"], paused.attrs["gshlab"]
        assert (a["steps"], a["rhs_evals"]) == (b["steps"], b["rhs_evals"])


# ------------------------------------------------------------------------------------------------ 9. input files
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/dev/zero, FIFOs")
@pytest.mark.parametrize("source", ["/dev/zero", "fifo"])
@pytest.mark.parametrize("how", ["run", "params", "campaign", "table"])
def test_an_input_file_that_is_no_regular_file_is_refused_at_once(cli, here, source, how):
    """``gshlab run /dev/zero`` read without limit (MemoryError); a FIFO blocked for ever: input files are read only
    if they are regular files, within a size cap."""
    name = source
    if source == "fifo":
        os.mkfifo(here / "pipe")
        name = str(here / "pipe")
    args = {"run": ("run", name), "params": ("triaxial", *SMALL, "--params", name),
            "campaign": ("calibrate", "--campaign", name),
            "table": ("run", toml(here, f'model = "vw"\n[[segment]]\ntable = "{name}"\ncolumns = {{ eps_a = "x" }}\n'
                                        'sig_r = "hold"\n'))}[how]
    t0 = time.monotonic()
    code, out, err = cli(*args)
    assert refused(code, err) and ("FIFO" in err or "device" in err), (code, err)
    assert time.monotonic() - t0 < 30


def test_an_input_file_beyond_its_size_cap_is_refused_unread(cli, here, monkeypatch):
    from gshlab import inputs

    monkeypatch.setattr(inputs, "MAX_TOML_BYTES", 1000)
    name = toml(here, 'model = "vw"\n' + SEGMENT + "# " + "x" * 2000 + "\n")
    code, out, err = cli("run", name)
    assert refused(code, err) and "at most" in err and "MiB" in err


def test_a_regular_input_file_is_read_as_before(cli, here):
    toml(here, "hs = 1000.0\n", "p.toml")
    code, out, err = cli("triaxial", *SMALL, "--params", "p.toml", "--csv", "out.csv")
    assert code == 0, err
    want = gshlab.triaxial(model="vw", axial_strain=0.01, points=3, params={"hs": 1000.0})["q"].iloc[-1]
    assert q_end("out.csv") == pytest.approx(want, rel=1e-9) and want != pytest.approx(Q_SMALL, rel=1e-3)


# ------------------------------------------------------------------------------------------------ 11, 12. numbers
HUGE = "1" + "0" * 400


def _campaign(folder: Path, test_extra: str = "", top: str = "") -> str:
    _measured(folder)
    return toml(folder, f'model = "vw"\nmaterial = "karlsruhe"\nfit = ["hs"]\n{top}\n[[test]]\nname = "T"\n'
                        f'kind = "triaxial"\nfile = "m.csv"\ne0 = 0.69\n{test_extra or "p0 = 100.0"}\n'
                        'columns = { eps_a = "eps_a", q = "q" }\n', "c.toml")


@pytest.mark.parametrize("make", [
    lambda f: ("run", toml(f, f'model = "vw"\n{SEGMENT}[start]\np0 = {HUGE}\n')),
    lambda f: ("run", toml(f, f'model = "vw"\ntol = {HUGE}\n{SEGMENT}')),
    lambda f: ("run", toml(f, f'model = "vw"\n[[segment]]\neps_a = {{by = {HUGE}}}\nsig_r = "hold"\n')),
    lambda f: ("run", toml(f, f'model = "vw"\n{SEGMENT}duration = {HUGE}\n')),
    lambda f: ("run", toml(f, f'model = "vw"\n{SEGMENT}spin = [{HUGE}, 0, 0]\n')),
    lambda f: ("run", toml(f, f'model = "vw"\n{SEGMENT}stop = "q >= {HUGE}"\n')),
    lambda f: ("triaxial", *SMALL, "--params", toml(f, f"hs = {HUGE}\n", "p.toml")),
    lambda f: ("triaxial", *SMALL, "--param", f"hs={HUGE}"),
    lambda f: ("calibrate", "--campaign", _campaign(f, f"p0 = {HUGE}")),
    lambda f: ("calibrate", "--campaign", _campaign(f, top=f"[bounds]\nhs = [1000.0, {HUGE}]")),
    lambda f: ("triaxial", *SMALL, "--csv", "x" * 300 + ".csv"),
    lambda f: ("triaxial", *SMALL, "--csv", "d" * 300 + "/out.csv"),
], ids=["start-p0", "tol", "by", "duration", "spin", "stop", "params-file", "param", "campaign-p0", "campaign-bound",
        "long-name", "long-folder"])
def test_a_huge_integer_or_a_long_name_is_bad_input_not_an_internal_error(cli, here, make):
    args = make(here)
    code, out, err = cli(*args)
    assert refused(code, err) and "internal error" not in err, (args[:3], code, err)


@pytest.mark.parametrize("call", [
    lambda: gshlab.triaxial(model="vw", p0=10**400), lambda: gshlab.triaxial(model="vw", max_steps=10**400),
    lambda: gshlab.moduli(model="vw", sigma_v=b"100"), lambda: gshlab.moduli(model="vw", sigma_v=bytearray(b"1")),
    lambda: gshlab.run({"model": "vw", "segment": [{"eps_a": {"by": b"0.1"}, "sig_r": "hold"}]}),
    lambda: gshlab.run({"model": "vw", "segment": [{"eps_a": {"by": "0.1"}, "sig_r": "hold"}]}),
    lambda: gshlab.run({"model": "vw", "segment": [{"eps_a": {"by": 0.01}, "sig_r": "hold"}], "start": {"p0": "100"}}),
    lambda: gshlab.Start.isotropic(10**400, 0.7), lambda: gshlab.Start.isotropic("100", 0.7),
], ids=["p0-huge", "max_steps-huge", "bytes", "bytearray", "by-bytes", "by-text", "start-text", "Start-huge",
        "Start-text"])
def test_the_python_api_takes_numbers_only_through_the_one_validator(call):
    with pytest.raises(InputError):
        call()


def test_a_text_number_in_a_run_file_control_is_refused(cli, here):
    name = toml(here, 'model = "vw"\n[[segment]]\neps_a = { by = "0.1" }\nsig_r = "hold"\n')
    assert_refused_nothing_written(cli, here, "run", name, "--csv", "out.csv")


def test_a_campaign_s_global_search_is_true_or_false(here):
    camp = _campaign(here)
    with pytest.raises(InputError, match="global_search must be true or false"):
        gshlab.calibrate_campaign(camp, global_search="yes")


@pytest.mark.parametrize("value, ok", [(1e300, False), (-(10**400), False), (np.float64(5800.0), True),
                                       (np.int64(5800), True), (np.bool_(True), False), (b"5800", False),
                                       ("5800", False), (float("nan"), False), (5800, True)])
def test_the_one_validator(value, ok):
    from gshlab.inputs import number

    if ok:
        assert number(value, "hs", 0.0, 1e6, low_open=True) == 5800.0
    else:
        with pytest.raises(InputError, match="^hs "):
            number(value, "hs", 0.0, 1e6, low_open=True)


def test_the_segment_buffers_hold_exactly_the_arrays_the_allocators_make():
    """The segment loop keeps its workspaces in flat buffers (so that a paused call resumes): their views have
    the shapes and types of gshlab.engine.steppers.new_step_work and gshlab.engine.rhs.new_work, and none overlaps
    another."""
    from gshlab.engine.rhs import new_work
    from gshlab.engine.segment import LOOP_SIZE, _views, buffer_sizes
    from gshlab.engine.steppers import new_step_work

    def py(f):
        return getattr(f, "py_func", f)

    for s, ny, implicit, kind in [(7, 19, False, 0), (5, 15, True, 1), (2, 13, False, 0), (4, 15, True, 2)]:
        nf, ni, nc = buffer_sizes(s, ny, ny - 7, implicit, kind)
        loop, y, fy, sw, work = py(_views)(np.zeros(nf), np.zeros(ni, dtype=np.int64), np.zeros(nc, dtype=complex), s,
                                           ny, ny - 7, implicit, kind)
        for got, want in ((sw, py(new_step_work)(s, ny, implicit, kind)), (work, new_work(ny - 7))):
            assert got._fields == want._fields
            for name, a, b in zip(got._fields, got, want):
                assert (a.shape, a.dtype, a.flags.c_contiguous) == (b.shape, b.dtype, True), name
        views = [loop, y, fy, *sw, *work]
        assert sum(v.size for v in views if v.dtype == float) == nf and loop.size == LOOP_SIZE
        assert sum(v.size for v in views if v.dtype == np.int64) == ni
        assert sum(v.size for v in views if v.dtype == complex) == nc
        assert not any(np.shares_memory(a, b) for i, a in enumerate(views) for b in views[i + 1:])


# ------------------------------------------------------------------------------------------------ 8. budgets
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_a_stopped_worker_is_replaced_and_its_batch_runs_again(monkeypatch):
    """A SIGSTOPped worker made the sweep wait for ever: a worker that shows no sign of life (its watchdog thread
    writes the time into shared memory) is killed after HEARTBEAT_TIMEOUT and its batch runs in a fresh one."""
    from gshlab.studies import sweep as sw

    monkeypatch.setattr(sw, "HEARTBEAT_TIMEOUT", 3.0)
    batches = _small_batches(8, 2)
    progress, stopped = _signalling_workers_once(signal.SIGSTOP, 8)
    t0 = time.monotonic()
    packs, _ = sw.execute_local(batches, 2, progress)
    assert stopped and time.monotonic() - t0 < 120
    assert [e for p in packs for e in p.errors] == []
    assert sorted(r["point"] for p in packs for r in p.summary) == list(range(8))
    assert not any(_alive(pid) for pid in stopped) and _workers(os.getpid()) == []


def test_a_worker_of_a_stopped_sweep_is_not_taken_for_frozen():
    """The sweep's own pause (Ctrl-Z stops the whole process group) is no worker's fault: a wait that took far
    longer than asked renews every worker's time; otherwise a heartbeat unmoved for HEARTBEAT_TIMEOUT is frozen."""
    from types import SimpleNamespace

    from gshlab.studies import sweep as sw

    class Worker:
        def __init__(self, beat):
            self.beat, self.alive_at = SimpleNamespace(value=beat), (1.0, now - 2 * sw.HEARTBEAT_TIMEOUT)

    pool = sw._Workers.__new__(sw._Workers)
    now = time.monotonic()
    stale, beating = Worker(1.0), Worker(2.0)
    pool.jobs = {stale: None, beating: None}
    assert pool.frozen([], now - sw.WATCHDOG_SECONDS, now) == [stale]
    assert beating.alive_at == (2.0, now)
    assert pool.frozen([stale], now - sw.WATCHDOG_SECONDS, now) == []  # it just spoke
    assert pool.frozen([], now - 100.0, now) == [] and stale.alive_at == (1.0, now)  # this process was stopped


def test_a_run_file_asking_for_billions_of_rows_is_refused_before_it_allocates(cli, here):
    blocks = '[[segment.block]]\neps_a = {by = 1e-4}\nsig_r = "hold"\npoints = 100000\n' * 2
    name = toml(here, f'model = "vw"\n[[segment]]\nrepeat = 100000\n{blocks}')
    t0 = time.monotonic()
    err = assert_refused_nothing_written(cli, here, "run", name, "--csv", "out.csv")
    assert "2e+10 output rows" in err and "GB" in err and "--max-rows" in err
    assert time.monotonic() - t0 < 60


def test_a_sweep_asking_for_too_many_rows_is_refused_before_any_point_runs(cli, here):
    grid = "p0=" + ",".join(str(50 + i) for i in range(1000))
    err = assert_refused_nothing_written(cli, here, "sweep", "triaxial", "--model", "vw", "--points", "100000",
                                         "-q", "--grid", grid, "--csv", "s.csv")
    assert "1e+08 output rows" in err and "--max-rows" in err


@pytest.mark.parametrize("cap, code", [("10", 0), ("4", 0), ("3", 2)])
def test_max_rows_is_the_cap_of_the_rows_a_command_makes(cli, here, cap, code):
    got, out, err = cli("triaxial", *SMALL, "--max-rows", cap, "--csv", "out.csv")  # 3 points + the start: 4 rows
    assert got == code, err
    assert (here / "out.csv").exists() == (code == 0)


@pytest.mark.parametrize("model", ["vw", "gsh"])
def test_the_memory_estimate_of_a_run_is_neither_far_below_nor_far_above_what_it_takes(model):
    """Estimates are tested from both sides: the peak memory (Python's and NumPy's allocations, traced) a run of
    100 000 rows adds beside a run of 4, against the estimate a refusal would quote."""
    import tracemalloc

    from gshlab.tests_lab.common import build_model, row_bytes

    def peak(points: int) -> int:
        tracemalloc.start()
        try:
            gshlab.triaxial(model=model, axial_strain=0.01, points=points)
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    peak(3)  # kernels loaded, caches filled
    taken = peak(100_000) - peak(3)
    estimated = (100_000 - 3) * row_bytes(build_model(model).nq)
    assert 0.5 < estimated / taken < 2.0, (estimated, taken)


def test_a_run_past_its_wall_time_budget_stops_named_with_its_data_saved(cli, here):
    t0 = time.monotonic()
    code, out, err = cli("cyclic", "--model", "vw+igs", "--cycles", "3000", "--max-seconds", "1.5", "--csv", "o.csv",
                         "--json", "o.json")
    assert time.monotonic() - t0 < 60
    assert code == 1 and "time_budget" in err and "wall-time budget" in err, err
    assert files(here) == ["o.partial.csv", "o.partial.json"]
    meta = json.loads((here / "o.partial.json").read_text())
    assert meta["partial"] and meta["stopped"]["reason"] == "time_budget" and meta["stopped"]["kind"] == "failure"
    rows = pd.read_csv(here / "o.partial.csv")
    assert 1 < len(rows) < 3000 * 40 and np.isfinite(rows.select_dtypes("number").to_numpy()).all()


def test_the_wall_time_budget_in_python_and_in_a_run_file(here):
    df = gshlab.cyclic(model="vw+igs", cycles=3000, max_seconds=1.0)
    assert df.attrs["gshlab"]["stopped"]["reason"] == "time_budget"
    doc = {"model": "vw", "max_seconds": 1e-6, "segment": [{"eps_a": {"by": 0.01}, "sig_r": "hold", "points": 3}] * 3}
    run = gshlab.run(doc)
    assert run.attrs["gshlab"]["stopped"]["reason"] == "time_budget"


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "abc", "1e10"])
def test_a_bad_wall_time_budget_is_refused(cli, here, value):
    assert_refused_nothing_written(cli, here, "triaxial", *SMALL, "--max-seconds", value, "--csv", "out.csv")


# ------------------------------------------------------------------------------------------------ 10. all outputs
def test_an_output_on_a_full_disk_leaves_every_other_output_untouched(cli, here):
    """With --csv on a normal disk and --json on a full one (/dev/full: every write fails with ENOSPC) the CSV was
    replaced and the JSON failed: now nothing is renamed until every output is complete."""
    (here / "out.csv").write_text("precious\n")
    code, out, err = cli("triaxial", *SMALL, "--csv", "out.csv", "--json", "/dev/full")
    assert code == 1 and "No space left on device" in err, err
    assert files(here) == ["out.csv"] and (here / "out.csv").read_text() == "precious\n"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_FSIZE")
def test_an_output_that_cannot_be_completed_commits_no_output(tmp_path):
    """A file-size limit lets the small CSV through and stops the larger JSON (EFBIG): a real write failure on a
    regular file. The figure and the CSV stay as they were."""
    import resource

    for name in ("out.csv", "out.json", "out.png"):
        (tmp_path / name).write_text("precious\n")

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))

    proc = subprocess.run([sys.executable, "-m", "gshlab", "triaxial", *SMALL, "--csv", "out.csv", "--json",
                           "out.json", "--plot", "out.png"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120, preexec_fn=limit)
    assert proc.returncode == 1 and "File too large" in proc.stderr, proc.stderr
    assert files(tmp_path) == ["out.csv", "out.json", "out.png"]
    assert all((tmp_path / n).read_text() == "precious\n" for n in files(tmp_path))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_a_signal_while_the_outputs_are_renamed_leaves_them_all_new(tmp_path):
    for name in ("out.csv", "out.json"):
        (tmp_path / name).write_text("precious\n")
    proc = _program(tmp_path, AT_RENAME, "triaxial", *SMALL, "--csv", "out.csv", "--json", "out.json")
    _deliver(proc, signal.SIGTERM)  # at the first of the two renames
    out, err = proc.communicate(timeout=60)
    assert _ended_by(signal.SIGTERM, proc.returncode, err), (proc.returncode, err)
    assert files(tmp_path) == ["out.csv", "out.json"]
    assert q_end(tmp_path / "out.csv") == pytest.approx(Q_SMALL, rel=1e-6)
    assert json.loads((tmp_path / "out.json").read_text())["models"] == ["vw"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_a_signal_put_off_by_the_renames_is_not_lost_when_the_command_ends_first(tmp_path):
    """A signal during the renames is put off (a timer makes it pending again 1 ms later); a command that finishes
    before that timer runs ended with exit 0 — the signal lost (seen under load in CI). Here the timer never runs:
    the command's end handles the signal itself."""
    for name in ("out.csv", "out.json"):
        (tmp_path / name).write_text("precious\n")
    no_timer = "import gshlab.cli.signals as _signals\n_signals._again_soon = lambda signum, after=1e-3: None\n"
    proc = _program(tmp_path, no_timer + AT_RENAME, "triaxial", *SMALL, "--csv", "out.csv", "--json", "out.json")
    _deliver(proc, signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert _ended_by(signal.SIGTERM, proc.returncode, err), (proc.returncode, err)
    assert q_end(tmp_path / "out.csv") == pytest.approx(Q_SMALL, rel=1e-6)
    assert json.loads((tmp_path / "out.json").read_text())["models"] == ["vw"]


def test_stdout_gets_its_output_after_the_files_are_complete(cli, here):
    (here / "out.json").write_text("precious\n")
    code, out, err = cli("triaxial", *SMALL, "--csv", "-", "--json", "/dev/full")
    assert code == 1 and out == "" and (here / "out.json").read_text() == "precious\n"


# ------------------------------------------------------------------------------------------------ 13. contradictions
@pytest.mark.parametrize("args", [
    ("--material", "vw=karlsruhe,vw=toyoura"), ("--effects", "all,auto"), ("--effects", "auto,all"),
    ("--effects", ""), ("--effects", " , "), ("--params", ""), ("--model", "vw+"), ("--model", "vw++igs"),
    ("--model", "+igs"), ("--csv", " "), ("--csv", ""), ("--json", "   "),
], ids=lambda a: " ".join(a))
def test_contradictions_and_empty_values_are_refused(cli, here, args):
    base = [a for a in SMALL]
    if args[0] == "--model":
        base = base[2:]
    err = assert_refused_nothing_written(cli, here, "triaxial", *base, *args)
    if args[0] == "--csv":
        assert "folder" not in err and "file name" in err


@pytest.mark.parametrize("line", ['effects = ""', "effects = []", 'effects = ["auto", "all"]',
                                  'material = "vw=karlsruhe,vw=toyoura"'])
def test_contradictions_in_a_run_file_are_refused(cli, here, line):
    assert_refused_nothing_written(cli, here, "run", toml(here, f'model = "vw"\n{line}\n{SEGMENT}'), "--csv", "o.csv")


@pytest.mark.parametrize("start", ["sig_a = 100\nsig_r = 0", "sig_a = 0\nsig_r = 100", "p0 = 0", "e0 = 0",
                                   "p0 = 100001"])
def test_a_run_file_start_has_the_command_line_s_ranges(cli, here, start):
    assert_refused_nothing_written(cli, here, "run", toml(here, f'model = "vw"\n{SEGMENT}[start]\n{start}\n'),
                                   "--csv", "out.csv")


@pytest.mark.parametrize("control", ["eps_a = {by = 5}", "eps_a = {by = -1}", "eps_a = {to = 1.5}",
                                     "sig_a = {to = 1e6}", "eps_12 = {by = 2}", "q = {by = -2e5}"])
def test_a_control_moves_by_or_to_what_an_element_test_can_mean(cli, here, control):
    name = toml(here, f'model = "vw"\n[[segment]]\n{control}\nsig_r = "hold"\npoints = 3\n')
    assert_refused_nothing_written(cli, here, "run", name, "--csv", "out.csv")


def test_text_nan_in_a_measured_table_is_not_a_measurement(cli, here):
    (here / "m.csv").write_text("strain\n0.001\nnan\n0.002\n")
    name = toml(here, 'model = "vw"\n[[segment]]\ntable = "m.csv"\ncolumns = { eps_a = "strain" }\nsig_r = "hold"\n')
    err = assert_refused_nothing_written(cli, here, "run", name, "--csv", "out.csv")
    assert "'nan' is not a number" in err


def test_a_blank_row_of_a_measured_table_is_still_skipped(cli, here):
    (here / "m.csv").write_text("strain\n0.001\n\n0.002\n")
    name = toml(here, 'model = "vw"\n[[segment]]\ntable = "m.csv"\ncolumns = { eps_a = "strain" }\nsig_r = "hold"\n')
    code, out, err = cli("run", name, "--csv", "out.csv")
    assert code == 0, err


# ------------------------------------------------------------------------------------------------ 14. messages
def test_a_dangling_link_as_output_names_the_folder_it_points_into(cli, here):
    os.symlink("nowhere/x.csv", here / "link.csv")
    err = assert_refused_nothing_written(cli, here, "triaxial", *SMALL, "--csv", "link.csv")
    assert "link to nowhere/x.csv" in err and str(here / "nowhere") in err


def test_an_absurd_parameter_is_blamed_in_one_line(cli, here):
    code, out, err = cli("triaxial", "--model", "gsh", "--axial-strain", "0.01", "--points", "3", "--param",
                         "A0=1e300", "--csv", "out.csv")
    assert refused(code, err) and "A0" in err and "RuntimeWarning" not in err, err


def test_the_docs_give_the_spin_limit_the_code_has():
    from gshlab.tests_lab.runfile import SPIN_MAX

    text = (Path(__file__).resolve().parents[1] / "docs" / "paths.md").read_text()
    lines = [ln for ln in text.splitlines() if "spin" in ln and ("magnitude" in ln or "within" in ln)]
    assert len(lines) == 2 and all(f"{SPIN_MAX:.0f}" in ln and "1e4" not in ln for ln in lines), lines


@pytest.mark.parametrize("args", [("--param", "hs=1e400"), ("--p0", "1e-400"), ("--param", "hs=1e-400"),
                                  ("--p0", "1" + "0" * 400)])
def test_a_number_typed_beyond_a_float_is_refused_not_rounded_to_inf_or_zero(cli, here, args):
    err = assert_refused_nothing_written(cli, here, "triaxial", *SMALL, *args, "--csv", "out.csv")
    assert "inf" not in err.split(":", 1)[1]
