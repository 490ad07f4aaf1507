"""Cyclic triaxial tests, strain or stress controlled, drained or undrained, with per-cycle metrics.

Strain control: axial-strain cycles ±X about the start, compression first (0 → +X → −X → 0 in compression-positive
ε_a). Undrained: ε_v = 0 (so ε_r = −ε_a/2); drained: σ_r constant. Stress control: q cycles 0 → +q_a → −q_a → 0.
Every reversal is a segment boundary, so the integrators never step across a kink.
"""
from __future__ import annotations

from .options import (
    MODEL_OPTIONS,
    OUTPUT_OPTIONS,
    RATE,
    RUN_OPTIONS,
    START_EXCLUSIVE,
    START_OPTIONS,
    STRESS_MAX,
    STRESS_RATE,
    LabTest,
    Option,
    check_duration,
    spelled,
    with_default,
)

MAX_CYCLES = 100_000
#: output rows of a whole cyclic run (cycles × points per cycle), a cap on what a run may allocate
MAX_ROWS = 10_000_000

OPTIONS = (
    with_default(MODEL_OPTIONS[0], ("gsh", "vw")), *MODEL_OPTIONS[1:], *START_OPTIONS,
    Option("drained", "bool", False, "drained: constant σ_r; undrained (default): constant volume, with u_pore",
           flag="--drained/--undrained"),
    Option("control", "choice", "strain", "strain (axial strain amplitude) or stress (deviator amplitude) control",
           choices=("strain", "stress")),
    Option("amplitude", "float", 1e-4, "axial strain amplitude (--control strain)", unit="-", low=0.0,
           low_open=True, high=0.1, high_open=True),
    Option("q_amplitude", "float", None, "deviator amplitude (--control stress)", unit="kPa", low=0.0,
           low_open=True, high=STRESS_MAX),
    Option("cycles", "int", 10, "number of cycles", low=1, high=MAX_CYCLES),
    Option("points_per_cycle", "int", 40, "output points per cycle (four quarters)", low=4, high=100_000),
    RATE, with_default(STRESS_RATE, 0.1, help="deviator stress rate (--control stress)"),
    *RUN_OPTIONS, *OUTPUT_OPTIONS,
    Option("table", "path", None, "write the per-cycle metrics here (CSV, - = stdout)", metavar="PATH",
           output=True),
)


def _check(values: dict) -> None:
    from ..errors import InputError

    src = values["_source"]
    if values["control"] == "stress" and values["q_amplitude"] is None:
        raise InputError(f"{spelled('control', src)} stress needs {spelled('q_amplitude', src)} (kPa)")
    own = {"strain": ("amplitude", "rate"), "stress": ("q_amplitude", "stress_rate")}
    for control, names in own.items():
        for name in names:
            if control != values["control"] and name in values["_given"]:
                raise InputError(f"{spelled(name, src)} applies to {spelled('control', src)} {control}, not "
                                 f"{values['control']}")
    if values["control"] == "strain":
        check_duration(values["amplitude"], values["rate"], "rate", "a quarter cycle", src)
    else:
        check_duration(values["q_amplitude"], values["stress_rate"], "stress_rate", "a quarter cycle", src)
    rows = values["cycles"] * values["points_per_cycle"]
    if rows > MAX_ROWS:
        raise InputError(f"{values['cycles']} cycles of {values['points_per_cycle']} points are {rows} output rows, "
                         f"more than the cap of {MAX_ROWS}: fewer points per cycle or fewer cycles")


def cyclic_path(control="strain", drained=False, amplitude=1e-4, q_amplitude=None, cycles=10, points_per_cycle=40,
                rate=RATE.default, stress_rate=0.1):
    from ..engine.path import Control, Path, Segment, repeat

    quarter = max(1, int(points_per_cycle) // 4)
    side = Control("sig_r", "hold") if drained else Control("eps_v", "hold")
    if control == "strain":
        x = float(amplitude)
        block = [Segment([Control("eps_a", "by", x), side], duration=x / rate, points=quarter,
                         name="loading to +amplitude"),
                 Segment([Control("eps_a", "by", -2 * x), side], duration=2 * x / rate, points=2 * quarter,
                         name="loading to -amplitude"),
                 Segment([Control("eps_a", "by", x), side], duration=x / rate, points=quarter,
                         name="loading back to the start")]
    else:
        qa = float(q_amplitude)
        r = stress_rate
        block = [Segment([Control("q", "to", qa), side], duration=qa / r, points=quarter,
                         name="loading to +q_amplitude"),
                 Segment([Control("q", "to", -qa), side], duration=2 * qa / r, points=2 * quarter,
                         name="loading to -q_amplitude"),
                 Segment([Control("q", "to", 0.0), side], duration=qa / r, points=quarter,
                         name="loading back to q = 0")]
    kind = "drained" if drained else "undrained"
    return Path(repeat(block, int(cycles)), name=f"{kind} {control}-controlled cycles")


def _run(values: dict, command: str):
    from .common import pore_pressure, run_lab

    path = cyclic_path(values["control"], values["drained"], values["amplitude"], values["q_amplitude"],
                       values["cycles"], values["points_per_cycle"], values["rate"], values["stress_rate"])
    return run_lab(values, lambda m: path, command=command, scene="cyclic",
                   extra=None if values["drained"] else pore_pressure)


def headline(g) -> dict:
    from .metrics import headline

    return headline("cyclic", g)


def _cycle_table(df, run=None):
    from .metrics import cycle_metrics

    return cycle_metrics(df)


CYCLIC = LabTest("cyclic", "Cyclic triaxial loading, strain or stress controlled, with per-cycle metrics.", OPTIONS,
                 _run, exclusive=START_EXCLUSIVE, check=_check, tables={"table": ("cycles", _cycle_table)},
                 headline=headline, figure="cyclic")


def run_cyclic(**options):
    """The lab run of a cyclic test (keywords as :func:`gshlab.cyclic`)."""
    return CYCLIC.lab_run(options)
