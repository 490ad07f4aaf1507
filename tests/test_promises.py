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


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_killed_workers_lose_no_batch():
    from gshlab.studies.sweep import Progress, execute_in_process, execute_local

    batches = _small_batches(12, 2)
    killed = []

    class KillWorkersOnce(Progress):
        def update(self, n):  # the first batch came back: kill every worker (one is busy with the next)
            super().update(n)
            if not killed:
                for pid in _workers(os.getpid()):
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)

    packs, _ = execute_local(batches, 2, KillWorkersOnce(12, 1, enabled=False))
    assert killed
    assert [e for p in packs for e in p.errors] == []
    assert sorted(r["point"] for p in packs for r in p.summary) == list(range(12))
    got = pd.concat([p.frame for p in sorted(packs, key=lambda p: p.first)], ignore_index=True)
    ref, _ = execute_in_process(batches, Progress(12, 1, enabled=False))
    want = pd.concat([p.frame for p in ref], ignore_index=True)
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
