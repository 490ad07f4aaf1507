"""The Python API: the lab tests as functions whose keyword arguments are the declared options (the command-line
options with ``_`` for ``-``), each returning a pandas DataFrame with the CSV columns and the run metadata (the
``--json`` record) in ``df.attrs["gshlab"]``.

    import gshlab
    df = gshlab.triaxial(model="gsh,vw", material="karlsruhe", p0=100, drained=True, axial_strain=0.2)

``inspect.signature(gshlab.triaxial)`` and ``help(gshlab.triaxial)`` list the options with their defaults, units and
ranges; a wrong type or value raises :class:`gshlab.InputError` naming the keyword.
"""
from __future__ import annotations

from .tests_lab.catalog import TESTS
from .tests_lab.options import api_function

triaxial = api_function(TESTS["triaxial"])
oedometer = api_function(TESTS["oedometer"])
cyclic = api_function(TESTS["cyclic"], doc=TESTS["cyclic"].summary + " The per-cycle table is in "
                      "df.attrs['gshlab']['cycles'] (and gshlab.cycle_metrics(df)).")
dss = api_function(TESTS["dss"], doc=TESTS["dss"].summary + " The per-cycle table is in df.attrs['gshlab']['cycles'], "
                   "the cycles to liquefaction in df.attrs['gshlab']['liquefaction'].")
moduli = api_function(TESTS["moduli"])
yield_surface = api_function(TESTS["yield"], name="yield_surface")
rates = api_function(TESTS["rates"])
envelope = api_function(TESTS["envelope"])


def run(path_or_dict, **options):
    """``gshlab run``: a path file (TOML file name, or the parsed dict) with keyword overrides of its options
    (model, material, params, igs, effects, tol, integrator, max_steps, u_pore, name); returns the table.

    The file format (start state, segments, controls, stops, repetitions) is in docs/paths.md."""
    from .tests_lab.catalog import TESTS
    from .tests_lab.options import api_frame
    from .tests_lab.runfile import read_run_file, run_file

    doc = path_or_dict if isinstance(path_or_dict, dict) else read_run_file(path_or_dict)
    lab = run_file(doc, "api", "gshlab.run", **options)
    return api_frame(TESTS["run"], lab)


def cycle_metrics(df):
    """Per model and cycle of a cyclic table: accumulated strains, p drift, pore pressure, secant stiffness and
    damping ratio (the ``--table`` of ``gshlab cyclic``)."""
    from .tests_lab.metrics import cycle_metrics as metrics

    return metrics(df)


def compare_metrics(df, test: str = "triaxial"):
    """The comparison table of ``gshlab compare TEST`` for a table of that test: one row per metric and model with
    its unit and the difference to the first model (docs/outputs.md). The probe metrics (G0, the limit angles) need
    the models themselves: they are in the table ``gshlab compare`` writes, not in this one."""
    from .errors import InputError
    from .tests_lab.metrics import METRIC_NAMES, compare_metrics

    if test not in METRIC_NAMES:
        raise InputError(f"compare_metrics: test must be one of {', '.join(METRIC_NAMES)}, got {test!r}")
    return compare_metrics(test, df)


__all__ = ["triaxial", "oedometer", "cyclic", "dss", "moduli", "yield_surface", "rates", "envelope", "run",
           "cycle_metrics", "compare_metrics"]
