"""The ``gshlab`` command line: a thin click layer over the lab tests, made from their option declarations.

Exit codes (SPEC): 0 done (also when a run stops at a physical limit it detected: the data up to there is written,
stderr names the limit); 1 numerical failure (partial data saved as ``NAME.partial.EXT``, the requested files left
untouched); 2 bad input (one ``Error:`` line); 130 interrupted (Ctrl-C); 143 stopped by SIGTERM (128 + the signal
number, also 129 for SIGHUP: temporary files removed, sweep workers shut down), in every phase of the process
(:mod:`gshlab.cli.signals`); 141 when stdout's reader went away (``| head``). No traceback unless ``--debug``.

Only click and the (standard-library) declarations are imported at start-up; numpy, numba, pandas and matplotlib
load inside the commands that need them.
"""
from __future__ import annotations

from . import signals

if signals.is_the_program():  # first of all: a signal while the command line loads ends it cleanly
    signals.install()
    signals.one_thread()  # before numpy loads: every stop signal reaches the main thread

import contextlib  # noqa: E402 - after the signal handlers
import sys  # noqa: E402

import click  # noqa: E402

from .. import __version__
from .options import CONTEXT


@click.group(context_settings=CONTEXT)
@click.version_option(__version__, "--version", prog_name="gshlab")
@click.option("--debug", is_flag=True, help="show Python tracebacks on errors")
def cli(debug):
    """gshlab — element tests for granular soils: GSH and hypoplasticity through identical paths.

    Conventions: compression positive, stresses in kPa, strains dimensionless (docs/physics.md §0).
    """


@cli.command(context_settings=CONTEXT)
@click.argument("name", required=False)
@click.option("--model", "-m", default=None, help="only the parameters of this model")
@click.option("--json", "as_json", is_flag=True, help="print as JSON")
def materials(name, model, as_json):
    """List the built-in parameter sets with every value, unit and source.

    With NAME, a material with a GSH set also gets the table of what its sand's two GSH sets reproduce next to vw
    (computed on the spot, 1-2 s; docs/materials.md)."""
    from ..materials_view import materials_table

    click.echo(materials_table(name, model, as_json))


@cli.command(context_settings=CONTEXT)
def scenes():
    """The scenes (tests), the effects each switches on per model, and why (--effects auto)."""
    from ..scenes import scenes_table

    click.echo(scenes_table())


@cli.command(context_settings=CONTEXT)
def integrators():
    """List the integrators with their order and kind."""
    from ..engine.integrators import AUTO, get_integrator, registry

    for name, integ in registry().items():
        kind = "adaptive" if integ.adaptive else "fixed steps"
        if integ.implicit:
            kind += ", implicit"
        click.echo(f"{name:>14}  order {integ.order}  {kind:22}  {integ.description}")
    click.echo(f"{AUTO:>14}  (the default)  {get_integrator(AUTO).description}")


def _register() -> None:
    from . import bench, lab, studies

    lab.register(cli)
    studies.register(cli)
    cli.add_command(bench.bench)


_register()


# ------------------------------------------------------------------------------------------------ entry point
Stopped = signals.Stopped
EXIT_INTERRUPTED = signals.EXIT_INTERRUPTED  # Ctrl-C, SIGINT
EXIT_BROKEN_PIPE = 141  # stdout's reader went away (``| head``): what SIGPIPE would give


def _quiet_stdout() -> None:
    """After a broken pipe: point stdout at /dev/null so that the flush at exit does not fail again."""
    import os

    with contextlib.suppress(Exception):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


def main(argv=None) -> None:
    """Run one command; exit 0 (done, or stopped at a physical limit), 1 (numerical failure), 2 (bad input: one
    ``Error:`` line), 130 (interrupted), 128 + N (stopped by signal N: 143 for SIGTERM), 141 (stdout's reader went
    away). No traceback unless ``--debug`` (and then only for errors that are not these)."""
    from click.exceptions import Abort, ClickException, Exit

    from ..errors import InputError

    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    try:
        # click's own main would turn a broken pipe into exit 1: the command runs here, every error reaches us
        with signals.command(), cli.make_context("gshlab", args) as ctx:
            rv = cli.invoke(ctx)
        code = rv if isinstance(rv, int) else 0
    except Exit as e:
        code = e.exit_code
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    except ClickException as e:
        if debug:
            raise
        if type(e).__name__ == "NoArgsIsHelpError":  # ``gshlab`` or ``gshlab sweep`` alone: the help, as click shows it
            e.show()
        else:
            click.echo("Error: " + " ".join(e.format_message().split()), err=True)
        code = 2 if e.exit_code in (1, 2) else e.exit_code
    except (Abort, KeyboardInterrupt, EOFError):  # Abort: an aborted prompt
        click.echo(signals.message(signals.signal.SIGINT), err=True)
        code = EXIT_INTERRUPTED
    except Stopped as e:
        click.echo(signals.message(e.signum), err=True)
        code = 128 + e.signum
    except BrokenPipeError:
        _quiet_stdout()
        code = EXIT_BROKEN_PIPE
    except InputError as e:
        if debug:
            raise
        click.echo("Error: " + " ".join(str(e).split()), err=True)
        code = 2
    except OSError as e:  # the system refused something (a full disk): not a bug, not bad input
        if debug:
            raise
        click.echo(f"Error: {' '.join(str(e).split())}", err=True)
        code = 1
    except Exception as e:  # noqa: BLE001 - the one place that turns errors into exit codes
        if debug:
            raise
        click.echo(f"Error: internal error ({type(e).__name__}: {' '.join(str(e).split())}); "
                   "rerun with --debug for the traceback", err=True)
        code = 1
    for stream in (sys.stdout, sys.stderr):  # what the command printed is out before a signal may end the process
        with contextlib.suppress(Exception):
            stream.flush()
    sys.exit(code)
