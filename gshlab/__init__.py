"""gshlab: an element-test laboratory for granular soils — GSH (Jiang & Liu) and hypoplasticity side by side.

The public Python API mirrors the CLI and returns pandas DataFrames with the CSV columns of docs/outputs.md::

    import gshlab
    df = gshlab.triaxial(model="gsh,vw", material="karlsruhe", p0=100, drained=True, axial_strain=0.2)

Heavy modules (numpy, numba, pandas) load on first use, so ``gshlab --help`` stays fast.
"""
from __future__ import annotations

__version__ = "0.1.0"

_API = {
    "triaxial": "gshlab.api",
    "oedometer": "gshlab.api",
    "cyclic": "gshlab.api",
    "dss": "gshlab.api",
    "moduli": "gshlab.api",
    "yield_surface": "gshlab.api",
    "rates": "gshlab.api",
    "envelope": "gshlab.api",
    "run": "gshlab.api",
    "cycle_metrics": "gshlab.api",
    "compare_metrics": "gshlab.api",
    "sweep": "gshlab.studies.sweep",
    "report": "gshlab.studies.report",
    "calibrate": "gshlab.studies.calibrate",
    "calibrate_campaign": "gshlab.studies.calibrate",
    "simulate": "gshlab.engine.driver",
    "Path": "gshlab.engine.path",
    "Segment": "gshlab.engine.path",
    "Control": "gshlab.engine.path",
    "Start": "gshlab.engine.path",
    "build_model": "gshlab.tests_lab.common",
    "InputError": "gshlab.errors",
}

__all__ = ["__version__", *_API]


def __getattr__(name):
    if name in _API:
        import importlib

        value = getattr(importlib.import_module(_API[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'gshlab' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
