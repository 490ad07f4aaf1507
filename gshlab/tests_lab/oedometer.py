"""Oedometric test: lateral strain zero, axial stress from its start value to sigma_max, then optionally unloaded and
reloaded. The table gains a K0 = σ_r/σ_a column."""
from __future__ import annotations

from .options import (
    E0,
    MODEL_OPTIONS,
    OUTPUT_OPTIONS,
    P0,
    POINTS,
    RUN_OPTIONS,
    SIGMA0,
    START_EXCLUSIVE,
    STRESS_MAX,
    STRESS_RATE,
    LabTest,
    Option,
    check_duration,
    spelled,
    with_default,
)


def _stress(name: str, help_: str) -> Option:
    return Option(name, "float", None, help_, unit="kPa", low=0.0, low_open=True, high=STRESS_MAX)


OPTIONS = (
    with_default(MODEL_OPTIONS[0], ("gsh", "vw")), *MODEL_OPTIONS[1:],
    with_default(SIGMA0, (100.0, 50.0)), with_default(P0, None, help="isotropic start (instead of --sigma0)"), E0,
    with_default(_stress("sigma_max", "largest axial stress"), 1000.0),
    _stress("unload_to", "then unload to this axial stress"),
    _stress("reload_to", "then reload to this axial stress"),
    with_default(STRESS_RATE, 0.1, help="axial stress rate"),
    with_default(POINTS, 50, help="output points per segment (loading, unloading, reloading)"),
    *RUN_OPTIONS, *OUTPUT_OPTIONS,
)


def start_stresses(values: dict) -> tuple[float, float]:
    """(axial, radial) start stress: --sigma0 A,R, or isotropic --p0."""
    if values["p0"] is not None and "sigma0" not in values["_given"]:
        return float(values["p0"]), float(values["p0"])
    return values["sigma0"]


def _check(values: dict) -> None:
    from ..errors import InputError

    src = values["_source"]
    sa0 = start_stresses(values)[0]
    smax, u, rl = values["sigma_max"], values["unload_to"], values["reload_to"]
    if smax <= sa0:
        raise InputError(f"{spelled('sigma_max', src)} ({smax:g} kPa) must exceed the start axial stress "
                         f"({sa0:g} kPa)")
    if u is not None and u >= smax:
        raise InputError(f"{spelled('unload_to', src)} ({u:g} kPa) must be below {spelled('sigma_max', src)} "
                         f"({smax:g} kPa)")
    if rl is not None:
        if u is None:
            raise InputError(f"{spelled('reload_to', src)} needs {spelled('unload_to', src)}")
        if rl <= u:
            raise InputError(f"{spelled('reload_to', src)} ({rl:g} kPa) must exceed {spelled('unload_to', src)} "
                             f"({u:g} kPa)")
    branches = [smax - sa0] + ([smax - u] if u is not None else []) + ([rl - u] if rl is not None else [])
    for amount in branches:
        check_duration(amount, values["stress_rate"], "stress_rate", "a loading branch", src)


def oedometer_path(sig_a0, sigma_max, unload_to=None, reload_to=None, points=50, stress_rate=0.1):
    """Loading to sigma_max (then unloading to unload_to, reloading to reload_to) at zero lateral strain."""
    from ..engine.path import Control, Path, Segment

    lateral = Control("eps_r", "hold")
    segs = [Segment([Control("sig_a", "to", sigma_max), lateral], duration=(sigma_max - sig_a0) / stress_rate,
                    points=points, name="loading")]
    if unload_to is not None:
        segs.append(Segment([Control("sig_a", "to", unload_to), lateral],
                            duration=(sigma_max - unload_to) / stress_rate, points=points, name="unloading"))
        if reload_to is not None:
            segs.append(Segment([Control("sig_a", "to", reload_to), lateral],
                                duration=(reload_to - unload_to) / stress_rate, points=points, name="reloading"))
    return Path(segs, name="oedometer")


def _run(values: dict, command: str):
    from .common import run_lab, start_state

    sa, sr = start_stresses(values)
    path = oedometer_path(sa, values["sigma_max"], values["unload_to"], values["reload_to"], values["points"],
                          values["stress_rate"])
    start = dict(values, sigma0=(sa, sr))

    def extra(res):
        sig = res.stress
        return {"K0": 0.5 * (sig[:, 1] + sig[:, 2]) / sig[:, 0]}

    return run_lab(values, lambda m: path, command=command, scene="oedometer",
                   start_for=lambda m, material: start_state(start, m, material), extra=extra, numbers="oedometer")


def headline(g) -> dict:
    from .metrics import headline

    return headline("oedometer", g)


OEDOMETER = LabTest("oedometer", "Oedometric (zero lateral strain) loading, unloading, reloading; adds a K0 column.",
                    OPTIONS, _run, exclusive=START_EXCLUSIVE, check=_check, headline=headline, figure="oedometer")


def run_oedometer(**options):
    """The lab run of an oedometer test (keywords as :func:`gshlab.oedometer`)."""
    return OEDOMETER.lab_run(options)
