"""The commands of the lab tests (``gshlab triaxial``, ``oedometer``, ``cyclic``, ``dss``, ``moduli``, ``yield``,
``rates``, ``envelope``, ``run``, ``compare TEST``), made from their declarations, and how a finished run is written and
summarised.

Every output path is checked before anything runs; a failed run (exit 1) writes ``NAME.partial.EXT`` for every
output it was asked for and leaves the requested files untouched; a run stopped at a physical limit is a result
(exit 0) and stderr names the limit.
"""
from __future__ import annotations

import sys

import click

from .options import CONTEXT, click_params, given_options, output_paths, output_settings


def command_line() -> str:
    return " ".join(["gshlab"] + sys.argv[1:])


def lab_command(test, name: str | None = None, run_values=None) -> click.Command:
    """The click command of a lab test: its declared options; the callback binds them, runs, writes."""

    def callback(**kw):
        from ..io import OutputPlan

        outputs = OutputPlan(output_paths(test, kw), figures=("plot",))
        settings = output_settings(test, kw)
        given = given_options(test, kw)
        if run_values is not None:
            given = run_values(given, kw)
        run = test.lab_run(given, "cli", command_line())
        sys.exit(finish(test, run, outputs, settings))

    params = click_params(test.options)
    if test.name == "run":
        params.insert(0, click.Argument(["file"]))
    return click.Command(name or test.name, params=params, callback=callback, context_settings=CONTEXT,
                         help=test.summary, short_help=test.summary.split("\n")[0].rstrip("."))


def _run_values(given: dict, kw: dict) -> dict:
    """``gshlab run FILE``: the file's options, the command line's on top."""
    from ..tests_lab.runfile import file_values, read_run_file

    doc = read_run_file(kw["file"])
    out = file_values(doc, given, "toml")
    out["document"] = doc
    out.setdefault("name", kw["file"])
    return out


# ---------------------------------------------------------------------------------------------- finishing
def finish(test, run, outputs, settings: dict | None = None) -> int:
    """Write the outputs atomically (partials on failure), report stops, print the summary; the exit code.
    ``settings``: the output options that are not files (``verbose``, ``increment``)."""
    from ..io import committed_together, write_csv, write_json
    from ..tests_lab.options import run_outputs

    settings = settings or {}
    # a table that is only written and summarised needs no pandas (0.2 s of a short command): gshlab.table
    light = not outputs.get("plot") and test.figure in ("axisym", "oedometer")
    df, tables, meta = run_outputs(test, run, light=light)
    failed = bool(run.failed)
    if failed:
        meta["partial"] = True
    with committed_together():
        if outputs.get("csv"):
            write_csv(df, outputs.target("csv", failed))
        for out_name, table in tables.items():
            if outputs.get(out_name):
                write_csv(table, outputs.target(out_name, failed))
        if outputs.get("json"):
            write_json(meta, outputs.target("json", failed))
        if outputs.get("plot") and len(df):
            from ..plot import save

            save(figure(test, run, df, tables, settings), outputs.target("plot", failed))
    for name, s in run.stopped:
        tag = "stopped at a physical limit" if s.kind == "limit" else "FAILED"
        click.echo(f"gshlab: {name} {tag}: {s.reason} (output row {s.step}): {s.message}", err=True)
    if failed:
        written = [str(outputs.target(k, True)) for k in outputs.paths if outputs.paths[k] != "-"]
        click.echo(f"gshlab: partial results saved{(' to ' + ', '.join(written)) if written else ''}", err=True)
    to_err = outputs.stdout_taken
    verbose = bool(settings.get("verbose"))
    click.echo(summary(test, run, df, verbose), err=to_err)
    if verbose:  # what a model variant would change: information, not a warning (docs/effects.md)
        from ..tests_lab.common import variant_notes

        for note in (n for r in run.results for n in variant_notes(r)):
            click.echo(f"gshlab: note: {note}", err=True)
    if "metrics" in tables:
        from ..tests_lab.units import printed_comparison

        click.echo(printed_comparison(tables["metrics"]), err=to_err)
    return 1 if failed else 0


def summary(test, run, df, verbose: bool) -> str:
    """The lines a user reads first: per model the headline numbers (or the probe's table), with their units."""
    from ..tests_lab.units import printed_table

    if test.figure == "yield":
        from ..tests_lab.probes import yield_summary

        return yield_summary(df, run)
    if test.figure == "rates":
        from ..tests_lab.rates import summary as rates_summary

        return rates_summary(df, run)
    if test.figure == "moduli":
        cols = list(df.columns)
        cols = ["model", "sig_v", "sig_h", "E_v", "E_h", "G_vh", "G_hh", "nu_vh", "nu_hv", "nu_hh"]
        cols += [c for c in df.columns if c.startswith("KJ_")]
        return printed_table(df, cols)
    if test.figure == "envelope":
        lines = []
        for model, g in df.groupby("model", sort=False):
            r = g["response"]
            lines.append(f"{model:>12}  |σ̇| from {r.min():10.1f} (α = {g['alpha_deg'][r.idxmin()]:5.1f}°) to "
                         f"{r.max():10.1f} kPa (α = {g['alpha_deg'][r.idxmax()]:5.1f}°) per unit strain")
        return "\n".join(lines)
    from ..table import Table

    lines = []
    for r in run.results:
        g = r.frame() if test.figure == "dss" else Table(r.data())
        s = r.stats
        if test.figure == "dss":
            from ..tests_lab.dss import summary_line as dss_line

            line = dss_line(g, r if run.numbers else None)
        else:
            line = f"{r.model.label:>12}  " + summary_line(test.name, g, run.numbers_of(r)[0] if run.numbers
                                                           else None)
        if verbose:
            line += (f"  | {r.integrator} ({_kernels(s)}) steps {s.steps} (rejected {s.rejected})  rhs {s.rhs_evals}  "
                     f"{s.seconds * 1e3:.1f} ms  error estimate {s.error_estimate:.1e}  "
                     f"control iterations <= {s.control_iterations}, residual <= {s.control_residual:.1e}")
        if r.void_ratio_range:  # the policy: a warning (gshlab.tests_lab.common.VOID_RATIO_POLICY), said here too
            v = r.void_ratio_range
            where = ("from the start" if v["leaves"]["eps_a"] == 0.0 else
                     f"from ε_a {100 * v['leaves']['eps_a']:.2f} %")
            line += f"  [e {'<' if v['side'] == 'below' else '>'} {v['bound']} {where}]"
        if r.stopped:
            line += f"  [stopped: {r.stopped.reason}]"
        lines.append(line)
    return "\n".join(lines)


def _kernels(stats) -> str:
    """Which kernels the run used, as --verbose says it (gshlab.jit)."""
    text = {"python": "interpreted", "numba": "compiled", "python+numba": "interpreted, then compiled"}.get(
        stats.backend, stats.backend or "no step")
    return text + (f"; {stats.redone_seconds * 1e3:.0f} ms interpreted redone" if stats.redone_seconds else "")


def summary_line(test: str, g, numbers: dict | None = None) -> str:
    """One model's numbers an engineer reads first (definitions: :mod:`gshlab.tests_lab.metrics`): drained triaxial
    φ_peak, ε_a there, q_max, ε_v at the end; undrained p′_min, u_max and the phase transformation; oedometer K0 at
    the end of loading and C_c; cyclic the per-cycle table in one line; a run file q_max, q_end, p_end, e_end.
    ``numbers``: the run's own (:meth:`gshlab.tests_lab.common.LabRun.numbers_of`, the comparison table's), else
    those of the rows ``g``."""
    import numpy as np

    from ..tests_lab import metrics

    cols = {c: np.asarray(g[c]) for c in g.columns}
    q, e_end = cols["q"], float(cols["e"][-1])
    if test in ("triaxial", "oedometer") and numbers is None:
        numbers = metrics.NUMBERS[test](cols)[0]
    if test == "triaxial" and "u_pore" not in cols:
        v = numbers
        big = "min" if -v["q_min"] > v["q_max"] else "max"
        where = (" (a plateau to the end)" if v["peak_plateau"] else
                 " (still rising at the end: no peak)" if v["peak_rising"] else "")
        return (f"φ_peak {v['phi_peak_deg']:5.2f}° at ε_a {100 * v['eps_a_peak']:.2f} %{where}  q_{big} "
                f"{v['q_' + big]:8.2f} kPa  ε_v,end {100 * v['eps_v_end']:+.2f} %  e_end {e_end:.4f}")
    if test == "triaxial":
        v = numbers
        if "q_pt" in v:
            pt = (f"phase transformation at q {v['q_pt']:.2f} kPa (p′ {v['p_pt']:.2f} kPa, "
                  f"ε_a {100 * v['eps_a_pt']:.2f} %)")
        else:
            pt = "no phase transformation (p′ " + ("falls to the end)" if cols["p"][-1] < cols["p"][0] else
                                                   "never falls)")
        return (f"p′_min {v['p_min']:8.2f} kPa  u_max {v['u_pore_max']:8.2f} kPa  {pt}  q_end {q[-1]:.2f} kPa")
    if test == "oedometer":
        v = numbers
        load = cols["segment"] <= 0
        line = f"K0 {v['K0_end_of_loading']:.3f} (end of loading, σ_a {cols['sig_a'][load][-1]:.4g} kPa)"
        if "Cc" in v:
            line += f"  C_c {v['Cc']:.4f}"
        if "Cs" in v:
            line += f"  C_s {v['Cs']:.4f}  K0 {v['K0_end_of_unloading']:.3f} (end of unloading)"
        return line + f"  e_end {e_end:.4f}"
    if test == "cyclic":
        v, _ = metrics.cyclic_numbers(cols)
        if not v:
            return f"no cycle completed  p_end {cols['p'][-1]:.2f} kPa"
        n = v["cycles_done"]
        line = (f"{n} cycle{'s' * (n != 1)}: p {cols['p'][0]:.2f} → {v['p_end']:.2f} kPa "
                f"({v['dp_per_cycle']:+.3g} kPa/cycle over the last {min(3, n)})  ")
        line += (f"u_end {v['u_pore_end']:.2f} kPa  " if "u_pore_end" in v else
                 f"ε_v,acc {100 * v['eps_v_acc_end']:+.4f} %  ")
        return line + (f"G_sec {v['G_sec_first'] / 1e3:.4g} → {v['G_sec_last'] / 1e3:.4g} MPa  "
                       f"damping {v['damping_first']:.3f} → {v['damping_last']:.3f}")
    return (f"q_max {q.max():10.2f} kPa  q_end {q[-1]:10.2f} kPa  p_end {cols['p'][-1]:9.2f} kPa  "
            f"e_end {e_end:.4f}")


# ---------------------------------------------------------------------------------------------- figures
def figure(test, run, df, tables, settings):
    """The figure of a run (:func:`gshlab.studies.figures.lab_figure`: the layout its test declares)."""
    from ..studies.figures import lab_figure

    return lab_figure(test, run, df, tables, settings)


# ---------------------------------------------------------------------------------------------- registration
def register(group: click.Group) -> None:
    from ..tests_lab.catalog import COMPARE, TESTS

    for name, test in TESTS.items():
        group.add_command(lab_command(test, run_values=_run_values if name == "run" else None))

    @group.group(context_settings=CONTEXT)
    def compare():
        """Run several models through the identical path: one CSV, a metrics table, one figure.

        Example: gshlab compare cyclic --model vw,vw+igs,gsh --amplitude 1e-4 --cycles 20 --plot story.png
        """

    for name, test in COMPARE.items():
        compare.add_command(lab_command(test, name))
