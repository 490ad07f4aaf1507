"""The lab tests by name: what the command line, the Python API and the studies are made from."""
from __future__ import annotations

from .compare import COMPARE
from .cyclic import CYCLIC
from .dss import DSS
from .envelope import ENVELOPE
from .oedometer import OEDOMETER
from .probes import MODULI, YIELD
from .rates import RATES
from .runfile import RUN
from .triaxial import TRIAXIAL

#: every lab test (``gshlab TEST``)
TESTS = {t.name: t for t in (TRIAXIAL, OEDOMETER, CYCLIC, DSS, MODULI, YIELD, RATES, ENVELOPE, RUN)}
#: the tests a sweep can run over a grid
SWEEPABLE = ("triaxial", "oedometer", "cyclic", "dss", "envelope")
#: the tests whose measured curves can be calibrated against
CALIBRATABLE = ("triaxial", "oedometer", "cyclic")


def get_test(name: str, among=None):
    names = among or tuple(TESTS)
    if name not in names:
        from ..errors import InputError

        raise InputError(f"unknown test {name!r} (known: {', '.join(names)})")
    return TESTS[name]


__all__ = ["TESTS", "SWEEPABLE", "CALIBRATABLE", "COMPARE", "get_test"]
