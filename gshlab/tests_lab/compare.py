"""``gshlab compare TEST``: several models through the identical path, and the numbers an engineer compares.

Each comparison is its test with one more output, the metrics table (:func:`gshlab.tests_lab.metrics.compare_metrics`:
one row per metric and model, with the difference to the first model; the probes' G0 and limit angles at the start
state included): the same path, the same runs and the same numbers as the test itself (located on each run's
solution, the secant stiffness at 1e-5 included).
"""
from __future__ import annotations

from .cyclic import CYCLIC
from .dss import DSS
from .oedometer import OEDOMETER
from .options import Option
from .triaxial import TRIAXIAL

METRICS_OPTION = Option("metrics", "path", None, "write the comparison table here (CSV: one row per metric and "
                        "model, with the difference to the first model; - = stdout)", metavar="PATH", output=True)


def _metrics_table(test: str):
    def make(df, run=None):
        from .metrics import compare_metrics

        return compare_metrics(test, df, run)

    return make


def _compare(base, summary: str, **changes):
    return base.variant(base.name, summary, extra=(METRICS_OPTION,),
                        tables=dict(base.tables, metrics=("metrics", _metrics_table(base.name))), **changes)


COMPARE = {
    "triaxial": _compare(TRIAXIAL, "Triaxial test for several models."),
    "oedometer": _compare(OEDOMETER, "Oedometer for several models."),
    "cyclic": _compare(CYCLIC, "Cyclic test for several models (the small-amplitude story: --model vw,vw+igs,gsh)."),
    "dss": _compare(DSS, "Direct simple shear for several models."),
}
