"""Triaxial tests: drained (σ_r constant) or undrained (ε_v = 0, excess pore pressure from the constant total radial
stress), compression or extension, optionally at constant p; isotropic or anisotropic start."""
from __future__ import annotations

from .options import (
    MODEL_OPTIONS,
    OUTPUT_OPTIONS,
    POINTS,
    RATE,
    RUN_OPTIONS,
    START_EXCLUSIVE,
    START_OPTIONS,
    LabTest,
    Option,
    check_duration,
    spelled,
    with_default,
)

OPTIONS = (
    with_default(MODEL_OPTIONS[0], ("gsh", "vw")), *MODEL_OPTIONS[1:], *START_OPTIONS,
    Option("drained", "bool", True, "drained: constant σ_r; undrained: constant volume, with u_pore",
           flag="--drained/--undrained"),
    Option("compression", "bool", True, "axial compression or extension", flag="--compression/--extension"),
    Option("axial_strain", "float", 0.2, "magnitude of the axial strain", unit="-", low=0.0, low_open=True,
           high=1.0, high_open=True),
    Option("constant_p", "bool", False, "drained at constant mean stress p instead of constant σ_r",
           flag="--constant-p"),
    RATE, POINTS, *RUN_OPTIONS, *OUTPUT_OPTIONS,
)


def triaxial_path(drained=True, compression=True, axial_strain=0.2, constant_p=False, points=100,
                  rate=RATE.default):
    """One strain-controlled segment (its numbers, small-strain stiffness included, are located on the run's
    solution: gshlab.tests_lab.metrics)."""
    from ..engine.path import Control, Path, Segment

    x = float(axial_strain)
    side = Control("p", "hold") if constant_p else (
        Control("sig_r", "hold") if drained else Control("eps_v", "hold"))
    kind = ("drained" if drained else "undrained") + (" constant-p" if constant_p else "")
    name = f"{kind} triaxial {'compression' if compression else 'extension'}"
    sign = 1.0 if compression else -1.0
    return Path([Segment([Control("eps_a", "by", sign * x), side], duration=x / rate, points=int(points), name=name)],
                name=name)


def scene_of(values: dict) -> str:
    if values["constant_p"]:
        return "triaxial-constant-p"
    return "triaxial-drained" if values["drained"] else "triaxial-undrained"


def _check(values: dict) -> None:
    if values["constant_p"] and not values["drained"]:
        from ..errors import InputError

        raise InputError(f"{spelled('constant_p', values['_source'])} applies to drained tests only (undrained ones "
                         "fix the volume)")
    check_duration(values["axial_strain"], values["rate"], "rate", "the loading", values["_source"])


def _run(values: dict, command: str):
    from .common import built, pore_pressure, run_lab

    args = (values["drained"], values["compression"], values["axial_strain"], values["constant_p"], values["points"],
            values["rate"])
    path = built(("triaxial_path", *args), lambda: triaxial_path(*args))
    return run_lab(values, lambda m: path, command=command, scene=scene_of(values),
                   extra=None if values["drained"] else pore_pressure, numbers="triaxial")


def headline(g) -> dict:
    """The numbers an engineer reads first from one model's curve (columns -> arrays)."""
    from .metrics import headline

    return headline("triaxial", g)


TRIAXIAL = LabTest("triaxial", "Drained or undrained triaxial compression/extension.", OPTIONS, _run,
                   exclusive=START_EXCLUSIVE, check=_check, headline=headline, figure="axisym")


def run_triaxial(**options):
    """The :class:`~gshlab.tests_lab.common.LabRun` of a triaxial test (keywords as :func:`gshlab.triaxial`)."""
    return TRIAXIAL.lab_run(options)
