"""Admissible parameter combinations of a fit, as margins: a trial outside them is given a penalty, never simulated.

A condition is a margin g (dimensionless, relative) that must be ≥ 0 — or > 0 where ``strict`` — for the trial to
be simulated. The calibration (:mod:`gshlab.studies.calibrate`) replaces the residuals of an inadmissible trial by a
large finite value that grows with the total violation Σ max(0, −g): least squares is pushed back into the
admissible set, differential evolution ranks inadmissible members by how far out they are, and nothing crashes.
A combination that passes these margins but that the model still refuses (its own checks raise bad input) is given
the penalty at zero violation.

Per model (base name); a model without an entry has no conditions beyond its parameters' ranges (the bounds).
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Margin:
    text: str
    g: float
    strict: bool = True

    @property
    def violated(self) -> bool:
        return not (self.g > 0.0 if self.strict else self.g >= 0.0) or not math.isfinite(self.g)

    @property
    def violation(self) -> float:
        return max(0.0, -self.g) if math.isfinite(self.g) else 1.0


def _vw(params: dict, starts: list[tuple[str, float, float]]) -> list[Margin]:
    """PHYSICS §H2: e_d0 < e_c0 < e_i0; f_b's denominator 3 + a² − √3 a ((e_i0 − e_d0)/(e_c0 − e_d0))^α > 0 (the
    isotropic state on the e_i line inside the bound surface); m_T ≤ m_R (§H3); and for every test the start void
    ratio inside [e_d, e_i] at its start pressure, e_x = e_x0 exp[−(3p/h_s)^n]."""
    ed0, ec0, ei0 = params["ed0"], params["ec0"], params["ei0"]
    out = [Margin("ed0 < ec0", (ec0 - ed0) / ec0), Margin("ec0 < ei0", (ei0 - ec0) / ei0)]
    if ed0 < ec0 and ed0 < ei0:  # else the base of the power is negative (and the order is violated anyway)
        s = math.sin(math.radians(params["phi_c"]))
        a = math.sqrt(3.0) * (3.0 - s) / (2.0 * math.sqrt(2.0) * s)
        den = 3.0 + a * a - math.sqrt(3.0) * a * ((ei0 - ed0) / (ec0 - ed0)) ** params["alpha"]
        out.append(Margin("3 + a² − √3 a ((ei0 − ed0)/(ec0 − ed0))^alpha > 0", den / (3.0 + a * a)))
    if "mT" in params and "mR" in params:
        out.append(Margin("mT <= mR", (params["mR"] - params["mT"]) / params["mR"], strict=False))
    for name, p, e0 in starts:
        x = math.exp(-((3.0 * p / (1000.0 * params["hs"])) ** params["n"]))
        out.append(Margin(f"{name}: e0 >= e_d(p0)", (e0 - ed0 * x) / e0, strict=False))
        out.append(Margin(f"{name}: e0 <= e_i(p0)", (ei0 * x - e0) / e0, strict=False))
    return out


CONDITIONS = {"vw": _vw}

#: per model, chains of parameters that must increase along the chain (and whether strictly): the search maps them
#: onto a box (:class:`gshlab.studies.search.Coordinates`), so that an optimiser meets them as bounds it can slide
#: along, not as a penalty wall it stalls at
ORDERS = {"vw": ((("ed0", "ec0", "ei0"), True), (("mT", "mR"), False))}


def orders(model: str) -> tuple:
    """The ordered chains of ``model`` (base name): ((names, strict), ...)."""
    return ORDERS.get(model, ())


def margins(model: str, params: dict, starts) -> list[Margin]:
    """The admissibility margins of ``params`` (every parameter of the model, public units) for the tests'
    ``starts`` [(test name, start mean stress p in kPa, start void ratio)]."""
    fn = CONDITIONS.get(model)
    return fn(params, list(starts)) if fn is not None else []


def violation(found: list[Margin]) -> tuple[bool, float, list[str]]:
    """(admissible, total violation, the conditions violated)."""
    bad = [m for m in found if m.violated]
    return not bad, sum(m.violation for m in bad), [m.text for m in bad]
