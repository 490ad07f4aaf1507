"""The click commands ``gshlab sweep TEST`` and ``gshlab calibrate [TEST]`` over the studies of :mod:`gshlab.studies`.

Each is a group with one subcommand per test, carrying the declared options of that test (so they cannot drift
from the single-run command) plus its own. Only click is imported here.
"""
from __future__ import annotations

import sys

import click

from .lab import command_line
from .options import CONTEXT, click_params, given_options


# ---------------------------------------------------------------------------------------------- sweep
def _sweep_params(test) -> list:
    from ..studies.sweep import OWN_OPTIONS

    o = click.Option
    own = {p.name: p for p in click_params(OWN_OPTIONS[k] for k in ("samples", "seed", "jobs", "scheduler", "batch",
                                                                    "audit", "numbers"))}
    own["jobs"].opts.append("-j")
    own["numbers"].help = ("the headline numbers of every point and model in the summary, located on each run's "
                           "solution as a single run's (about a third of a vw triaxial point's time); default: where "
                           "--summary or --plot writes them")
    params = [
        o(["--grid"], multiple=True, metavar="KEY=V1,V2,...",
          help="sweep KEY (a test option or a model parameter, MODEL.KEY allowed) over the values; repeatable "
               "(the Cartesian product is run)"),
        o(["--random", "random_"], multiple=True, metavar="KEY=LOW:HIGH[:log]",
          help="sample KEY uniformly (log-uniformly with :log) in [LOW, HIGH]; needs --samples"),
        *own.values(),
        o(["--csv", "csv"], default=None,
          help="write the long table here (- = stdout; a .parquet suffix writes Parquet, needs pyarrow)"),
        o(["--summary", "summary"], default=None, help="write one row per point and model with headline numbers"),
        o(["--errors", "errors"], default=None,
          help="write the failed points here (default with --csv FILE: FILE's name + .errors.csv)"),
        o(["--json", "json"], default=None, help="write the sweep metadata here"),
        o(["--plot", "plot"], default=None, help="write an overview figure here (PNG)"),
        o(["--quiet", "-q"], is_flag=True, help="no progress bar"),
    ]
    if "table" in {x.name for x in test.outputs}:
        params.append(o(["--table", "table"], default=None, help="write the per-cycle metrics of every point here"))
    if "increment" in {x.name for x in test.outputs}:
        params.append(o(["--increment"], default=None, help="figure: strain increment drawn"))
    return params


SWEEP_OWN = ("grid", "random_", "samples", "seed", "jobs", "scheduler", "batch", "csv", "summary", "errors", "json",
             "plot", "quiet", "table", "increment", "audit", "numbers")
SWEEP_OUTPUTS = ("csv", "summary", "errors", "json", "plot", "table")


def _sweep_command(test) -> click.Command:
    def callback(**kw):
        own = {k: kw.pop(k, None) for k in SWEEP_OWN}
        sys.exit(run_sweep_command(test, kw, own))

    return click.Command(test.name, params=click_params(test.inputs) + _sweep_params(test), callback=callback,
                         context_settings=CONTEXT, help=f"Sweep: {test.summary.splitlines()[0]} over --grid/--random "
                                                        "keys.", short_help=f"sweep {test.name}")


def run_sweep_command(test, kw: dict, own: dict) -> int:
    from pathlib import Path

    from ..errors import InputError
    from ..io import OutputPlan, committed_together, write_json
    from ..studies.output import write_table
    from ..studies.sweep import run_sweep

    given = given_options(test, kw)
    for item in own["grid"] + own["random_"]:
        key = item.split("=", 1)[0].strip().replace("-", "_")
        if key in given:
            raise InputError(f"--{key.replace('_', '-')} is swept by --grid/--random; do not also give it")
    paths = {k: own[k] for k in SWEEP_OUTPUTS if own.get(k)}
    if "errors" not in paths and paths.get("csv") not in (None, "-"):
        p = Path(paths["csv"])
        paths["errors"] = str(p.with_name(p.stem + ".errors.csv"))
    outputs = OutputPlan(paths)
    increment = None
    if own.get("increment") is not None:
        increment = test.option("increment").parse(own["increment"], "cli")
    # the headline numbers (located on each run's solution: a third of a point's time) where an output shows them
    numbers = own["numbers"] if own["numbers"] is not None else bool(paths.get("summary") or paths.get("plot"))
    res = run_sweep(test.name, given, own["grid"], own["random_"], own["samples"], own["seed"], own["jobs"],
                    own["scheduler"], own["batch"], progress=not own["quiet"], command=command_line(),
                    audit=own["audit"], source="cli", numbers=numbers)
    meta = res.metadata
    st = meta["status"]
    failed = st["ok"] + st["limit"] == 0
    dropped = {}
    with committed_together():
        if outputs.get("csv"):
            dropped["table"] = write_table(res.frame, outputs.target("csv", failed))
        if outputs.get("summary"):
            dropped["summary"] = write_table(res.summary, outputs.target("summary", failed))
        if outputs.get("errors"):
            write_table(res.errors, outputs.target("errors", failed))
        if outputs.get("table") and res.cycles is not None:
            dropped["cycles"] = write_table(res.cycles, outputs.target("table", failed))
        meta["columns_dropped"] = {k: v for k, v in dropped.items() if v}
        if outputs.get("json"):
            write_json(meta, outputs.target("json", failed))
        if outputs.get("plot"):
            from ..plot import save
            from ..studies.figures import sweep_figure

            fig = sweep_figure(test.name, res.frame, res.summary, res.axes, res.metadata, increment)
            save(fig, outputs.target("plot", failed))
    to_err = outputs.stdout_taken
    rate = meta["runs_per_second"]
    click.echo(f"sweep {test.name}: {meta['points']} points, {meta['runs']} runs in {meta['seconds']:.2f} s "
               f"({meta['where']}{f', {rate:.1f} runs/s' if rate else ''}): {st['ok']} ok, {st['limit']} stopped at "
               f"a limit, {st['failed']} failed, {st['error']} could not run", err=to_err)
    for _, row in res.errors.head(5).iterrows():
        click.echo(f"gshlab: point {row['point']} ({row['model']}) {row['status']}: {row['message']}", err=True)
    if len(res.errors) > 5:
        where = outputs.target("errors", failed)
        click.echo(f"gshlab: ... and {len(res.errors) - 5} more{f' (all in {where})' if where else ''}", err=True)
    warned = res.summary["warnings"].fillna("") if "warnings" in res.summary else None
    if warned is not None and (warned != "").any():
        first = next(w for w in warned if w)
        click.echo(f"gshlab: {int((warned != '').sum())} run(s) warned (column warnings of --summary); first: "
                   f"{first.split(' | ')[0]}", err=True)
    for what, cols in meta["columns_dropped"].items():
        click.echo(f"gshlab: {what}: columns not defined for every row left out: {', '.join(cols)}", err=True)
    if failed:
        click.echo("gshlab: no point of the sweep produced a result"
                   + (" (outputs saved as NAME.partial.*)" if outputs.paths else ""), err=True)
        return 1
    return 0


# ---------------------------------------------------------------------------------------------- calibrate
CALIBRATE_OWN = ("data", "fit", "bounds", "columns", "data_model", "max_evals", "diff_step", "global_", "seed",
                 "global_evals", "starts", "quiet", "csv", "json", "plot")
CALIBRATE_OUTPUTS = ("csv", "json", "plot")
#: the (hidden) subcommand that ``gshlab calibrate --campaign FILE`` is routed to
CAMPAIGN = "campaign"


def _search_params() -> list:
    """The options of the search and the outputs, shared by the --data and the --campaign forms."""
    o = click.Option
    return [
        o(["--max-evals"], type=click.IntRange(1, 1_000_000), default=None,
          help="budget of residual evaluations of each least-squares fit (default 100 per fitted parameter); a "
               "best fit that reaches it has not converged (exit 1)"),
        o(["--starts"], type=click.IntRange(1, 1000), default=4, show_default=True,
          help="at most this many local fits: from the start values, then from the best points of an exploration "
               "of the bounds (or of the start values ÷× 2), until two reach the same cost; 1: least squares from "
               "the start values only"),
        o(["--global", "global_"], is_flag=True, default=False,
          help="a global search instead of the exploration: differential evolution inside the bounds (every "
               "fitted parameter needs both, --bounds or [bounds]), then least squares from its best point"),
        o(["--global-evals"], type=click.IntRange(1, 10_000_000), default=None,
          help="budget of evaluations of the global search (default 2000 per fitted parameter)"),
        o(["--seed"], type=click.IntRange(0, 2**32 - 1), default=0, show_default=True,
          help="seed of the exploration and of the global search"),
        o(["--diff-step"], type=click.FloatRange(1e-8, 0.5), default=1e-3, show_default=True,
          help="relative finite-difference step of the Jacobian"),
        o(["--csv", "csv"], default=None, help="write the fitted curves here (- = stdout)"),
        o(["--json", "json"], default=None,
          help="write the fit report here (values, standard errors, RMS and R² per test and column, start values "
               "and where they came from)"),
        o(["--plot", "plot"], default=None, help="write measured against fitted curves here (PNG)"),
        o(["--quiet", "-q"], is_flag=True, help="no progress line on the terminal"),
    ]


def _calibrate_params() -> list:
    o = click.Option
    return [
        o(["--data"], multiple=True, required=True, metavar="FILE.csv",
          help="measured curve (CSV with gshlab's columns, docs/outputs.md; a lab's own columns and units: "
               "--campaign); repeatable"),
        o(["--fit"], required=True, metavar="NAME,NAME",
          help="the parameters to fit (start values: the material's, or --param)"),
        o(["--bounds"], multiple=True, metavar="NAME=LOW:HIGH",
          help="narrow a fitted parameter's admissible range (either side may be empty); repeatable"),
        o(["--columns"], default=None, metavar="COL,COL",
          help="measured columns to fit (default: triaxial q,eps_v drained or q,p undrained; oedometer eps_a "
               "(or e),sig_r; cyclic q and p or eps_v)"),
        o(["--data-model"], default=None, help="the rows of this model, when a CSV holds several"),
        *_search_params(),
    ]


class _CalibrateGroup(click.Group):
    """``gshlab calibrate --campaign FILE`` runs the campaign; ``gshlab calibrate --data F ...`` without a test name
    reads the test off the first curve's columns."""

    def parse_args(self, ctx, args):
        if any(a == "--campaign" or a.startswith("--campaign=") for a in args):
            args = [CAMPAIGN] + list(args)
        elif args and args[0] not in self.commands and args[0] not in ("-h", "--help"):
            args = [_test_of_args(args)] + list(args)
        return super().parse_args(ctx, args)



def _test_of_args(args) -> str:
    from ..errors import InputError

    def value(flag):
        for i, a in enumerate(args):
            if a == flag and i + 1 < len(args):
                return args[i + 1]
            if a.startswith(flag + "="):
                return a.split("=", 1)[1]
        return None

    data = value("--data")
    if data is None:
        raise InputError("calibrate: give --campaign FILE.toml, or name the test (triaxial, oedometer, cyclic), or "
                         "give --data FILE to infer it")
    from ..studies.calibrate import infer_test, load_curve

    return infer_test(load_curve(data, data_model=value("--data-model"))[1])


def _calibrate_command(test) -> click.Command:
    def callback(**kw):
        own = {k: kw.pop(k, None) for k in CALIBRATE_OWN}
        sys.exit(run_calibrate_command(test, given_options(test, kw), own))

    return click.Command(test.name, params=click_params(test.inputs) + _calibrate_params(), callback=callback,
                         context_settings=CONTEXT, help=f"Fit model parameters to measured {test.name} curves "
                                                        "(gshlab CSVs).", short_help=f"fit {test.name} curves")


def run_calibrate_command(test, given: dict, own: dict) -> int:
    from ..errors import InputError
    from ..io import OutputPlan
    from ..studies.calibrate import curve_tests, fit_tests

    if not given.get("model"):
        raise InputError("calibrate needs the model to fit: --model NAME")
    outputs = OutputPlan({k: own[k] for k in CALIBRATE_OUTPUTS if own.get(k)})
    model = given.pop("model")
    material, params = given.pop("material", None), given.pop("params", None)
    tests = curve_tests(list(own["data"]), test.name, given, own["columns"], "cli", own["data_model"])
    cal = fit_tests(tests, model, own["fit"], material=material, params=params, bounds=own["bounds"],
                    global_search=own["global_"], seed=own["seed"], max_evals=own["max_evals"],
                    global_evals=own["global_evals"], diff_step=own["diff_step"], starts=own["starts"],
                    progress=not own["quiet"], command=command_line(), source="cli")
    return finish_calibration(cal, outputs)


def _campaign_command() -> click.Command:
    def callback(campaign, **own):
        from ..io import OutputPlan
        from ..studies.calibrate import calibrate_campaign

        outputs = OutputPlan({k: own[k] for k in CALIBRATE_OUTPUTS if own.get(k)})
        cal = calibrate_campaign(campaign, global_search=own["global_"], seed=own["seed"],
                                 max_evals=own["max_evals"], global_evals=own["global_evals"],
                                 diff_step=own["diff_step"], starts=own["starts"], progress=not own["quiet"],
                                 command=command_line(), options_from="cli")
        sys.exit(finish_calibration(cal, outputs))

    params = [click.Option(["--campaign"], required=True, metavar="FILE.toml",
                           help="the campaign: model, fitted parameters, bounds and the measured tests "
                                "(docs/calibration.md)"), *_search_params()]
    return _CampaignCommand(CAMPAIGN, params=params, callback=callback, context_settings=CONTEXT, hidden=True,
                               help="Fit one model jointly to the measured tests of a campaign file.")


class _CampaignCommand(click.Command):
    """The campaign's help shows the spelling users type, not the hidden subcommand's name."""

    def format_usage(self, ctx, formatter):
        formatter.write_usage("gshlab calibrate", "--campaign FILE.toml [OPTIONS]")


def finish_calibration(cal, outputs) -> int:
    """Write the outputs (``NAME.partial.*`` when the fit did not converge), print the summary; the exit code."""
    from ..io import committed_together, write_csv, write_json

    rep = cal.report
    ok = cal.converged
    with committed_together():
        if outputs.get("csv"):
            write_csv(cal.frame(), outputs.target("csv", not ok))
        if outputs.get("json"):
            write_json(rep, outputs.target("json", not ok))
        if outputs.get("plot"):
            from ..plot import save

            save(cal.figure(), outputs.target("plot", not ok))
    click.echo("\n".join(summary_lines(rep)), err=outputs.stdout_taken)
    if not ok:
        where = " (outputs saved as NAME.partial.*)" if outputs.paths else ""
        what = "failed" if rep["optimizer"].get("failed") else "did not converge"
        click.echo(f"gshlab: the fit {what}: {rep['optimizer']['message']}{where}", err=True)
        return 1
    return 0


def summary_lines(rep: dict) -> list[str]:
    """What an engineer reads first: the values with their standard errors, the misfit per test and column."""
    from ..studies.calibrate import summary_head

    lines = [summary_head(rep)]
    for name, f in rep["fitted"].items():
        err = f"± {f['std_error']:.3g}" if f["std_error"] is not None else "± ?"
        unit = f" {f['unit']}" if f["unit"] not in ("", "-") else ""
        lines.append(f"  {name:>8} = {f['value']:.6g} {err}{unit}   (start {f['initial']:.6g})")
    for t in rep["tests"]:
        for col, q in t["columns"].items():
            r2 = f"{q['r2']:.5f}" if q["r2"] is not None else "-"
            data = f" ({q['rms_data']:.3g} {q['data_unit']})" if q["data_unit"] != q["unit"] else ""
            unit = f" {q['unit']}" if q["unit"] != "-" else ""
            lines.append(f"  {t['name']:>8} {col:>6}: RMS {q['rms']:.3g}{unit}{data}, R² {r2} ({q['points']} "
                         "points)")
    lines += [f"  note: {n}" for n in rep["notes"]]
    return lines


# ---------------------------------------------------------------------------------------------- registration
# ---------------------------------------------------------------------------------------------- report
@click.command(context_settings=CONTEXT)
@click.option("--material", default=None, metavar="NAME|MODEL=NAME,...",
              help="built-in parameter set for every model, or one per model (default: the one that carries every "
                   "model)")
@click.option("--model", "-m", "model", multiple=True, metavar="NAME",
              help="models to compare (repeat or comma-separate); default gsh,vw+igs,kolymbas")
@click.option("--quick", is_flag=True, help="the reduced campaign (fewer p0, densities and cycles; for CI)")
@click.option("--out", required=True, metavar="DIR", help="the report folder (new, empty, or an earlier report)")
@click.option("--quiet", "-q", is_flag=True, help="no progress lines on stderr")
def report(material, model, quick, out, quiet):
    """A standard GSH-vs-hypoplasticity campaign on one material, written as DIR/index.html (one self-contained
    page: figures embedded, the command of every figure, tables with units and provenance), the PNG and CSV of
    every figure beside it, and DIR/report.json with every number the page quotes (docs/report.md).

    Example: gshlab report --material karlsruhe --out karlsruhe-report
    """
    from ..errors import InputError
    from ..studies.report import DEFAULT_MODELS, ReportError, run_report

    if out.strip() in ("", "-"):
        raise InputError("--out needs a folder (the report is a folder of files, not one stream)")
    models = tuple(x.strip() for m in model for x in m.split(",") if x.strip()) or DEFAULT_MODELS
    say = None if quiet else (lambda text: click.echo(text, err=True))
    try:
        run_report(out, material, models, quick, command=command_line(), progress=say)
    except ReportError as e:
        click.echo(f"Error: {' '.join(str(e).split())}; what was made is in {out.rstrip('/')}.partial", err=True)
        sys.exit(1)


def register(group: click.Group) -> None:
    group.add_command(report)
    from ..tests_lab.catalog import CALIBRATABLE, SWEEPABLE, TESTS

    @group.group(context_settings=CONTEXT)
    def sweep():
        """Run a test over a grid of options and parameters (local processes or a Dask cluster).

        Example: gshlab sweep triaxial --model vw --grid p0=50,100,200 --grid hs=1000,5800 --csv sweep.csv

        The long table has the sweep keys as its first columns, then point (0-based), the test's columns and status
        (ok, limit, failed); points that could not run are listed in the errors file. A point's numbers equal a
        single run with the same options bit for bit.
        """

    for name in SWEEPABLE:
        sweep.add_command(_sweep_command(TESTS[name]))

    @group.group(cls=_CalibrateGroup, context_settings=CONTEXT)
    def calibrate():
        """Fit a model's parameters to measured tests by least squares (bounds from the parameters' ranges).

        \b
        A campaign: one model jointly fitted to tests of any kind, each in the lab's own columns, units and signs,
        with its own start state (the format: docs/calibration.md):
          gshlab calibrate --campaign FILE.toml [--global] [--seed N] [--max-evals N] [--global-evals N]
                           [--json PATH] [--plot PATH] [--csv PATH]

        \b
        gshlab's own CSVs, one kind of test:
          gshlab calibrate triaxial --model vw --data measured.csv --fit hs,n --json fit.json --plot fit.png

        TEST may be left out when the curve's columns tell it. Start values not given (p0 or sigma0, e0) are read
        from a curve's first row, never assumed; other test options (drained, axial-strain, sigma-max, ...) are read
        off each curve where it says them. The JSON says where every start value came from.
        """

    for name in CALIBRATABLE:
        calibrate.add_command(_calibrate_command(TESTS[name]))
    calibrate.add_command(_campaign_command())
