"""``gshlab bench``: work-precision data and diagrams (:mod:`gshlab.studies.bench`)."""
from __future__ import annotations

import sys
import time

import click

from .options import CONTEXT

#: the bench scenes, for the help text (kept here so that --help does not import the engine)
SCENE_NAMES = ("triaxial", "oedometer", "cyclic", "stiff", "stiff-gsh")


@click.command(context_settings=CONTEXT)
@click.option("--quick", is_flag=True, help="fewer tolerances and step counts (CI; under a minute)")
@click.option("--csv", "csv_path", default=None, help="write the table here (- = stdout)")
@click.option("--plot", "plot_path", default=None, help="write the work-precision diagrams here (PNG)")
@click.option("--scene", "scenes", multiple=True, help="only these scenes (repeatable): " + ", ".join(SCENE_NAMES))
@click.option("--integrator", "integrators", multiple=True, help="only these integrators (repeatable)")
@click.option("--repeat", default=None, type=click.IntRange(1, 100),
              help="best-of-N timing (default 3, quick 1; 1 to 100)")
@click.option("--audit-csv", "audit_path", default=None,
              help="write the audit table here: per lab scene, model and left-out effect the audit's estimate against "
                   "the rerun with the effect on, and the cost of auto + audit against every effect on (the summary "
                   "line is always printed)")
def bench(quick, csv_path, plot_path, scenes, integrators, repeat, audit_path):
    """Work-precision data and diagrams: every integrator's error against a converged reference vs CPU time."""
    from ..io import OutputPlan, committed_together, write_csv
    from ..studies.bench import run_bench, work_precision_figure

    from ..studies.audit_check import audit_table, summary

    outputs = OutputPlan({"csv": csv_path, "plot": plot_path, "audit-csv": audit_path})

    def log(msg):
        click.echo(msg, err=True)

    t0 = time.perf_counter()
    df = run_bench(quick=quick, scenes=list(scenes) or None, integrators=list(integrators) or None,
                   repeat=repeat, log=log)
    log("the audit against the rerun, per lab scene and model (gshlab.studies.audit_check):")
    audits = audit_table(log=log)
    with committed_together():  # every output at the end, together
        if csv_path:
            write_csv(df, outputs.target("csv"))
        if plot_path:
            from ..plot import save

            save(work_precision_figure(df), outputs.target("plot"))
        if audit_path:  # no rerun (viscosity, a refused rerun): empty cells, never NaN
            write_csv(audits.astype(object).where(audits.notna(), ""), outputs.target("audit-csv"))
    log(summary(audits))
    log(f"gshlab bench: {len(df)} runs in {time.perf_counter() - t0:.1f} s")
    if not csv_path:
        click.echo(df.to_string(index=False), file=sys.stdout)
