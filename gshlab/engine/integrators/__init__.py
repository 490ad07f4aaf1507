"""Integrators, one file each, found automatically.

How to add an integrator
------------------------
1. Create ``gshlab/engine/integrators/<name>.py`` defining ``INTEGRATORS = [...]`` — usually one
   :class:`~gshlab.engine.integrators.base.ExplicitRK` or :class:`~gshlab.engine.integrators.base.ImplicitRK`
   (SDIRK) with its Butcher tableau as data, or a subclass of :class:`~gshlab.engine.integrators.base.Integrator`
   with its own ``integrate_segment`` (e.g. the scipy baselines). Import heavy libraries inside its methods: every
   module here is imported when the registry is first read.
2. Nothing else: this package imports every module in it, the CLI lists the name, the convergence-order test
   (tests/test_integrators.py) checks the declared order and the benchmark picks it up.

``auto`` (module .auto) is not registered: it chooses between dopri5 and radau5 as the path demands.
"""
from __future__ import annotations

import importlib
import pkgutil

from ...errors import InputError
from .auto import AUTO, Auto
from .base import ExplicitRK, ImplicitRK, Integrator, RungeKutta

_REGISTRY: dict[str, Integrator] | None = None


def registry() -> dict[str, Integrator]:
    global _REGISTRY
    if _REGISTRY is None:
        found: dict[str, Integrator] = {}
        for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
            if info.name in ("base", "auto"):
                continue
            mod = importlib.import_module(f"{__name__}.{info.name}")
            for integ in getattr(mod, "INTEGRATORS", ()):
                found[integ.name] = integ
        _REGISTRY = dict(sorted(found.items()))
    return _REGISTRY


_AUTO: Integrator | None = None


def get_integrator(name: str) -> Integrator:
    """The registered integrator ``name``, or ``auto`` (dopri5, radau5 where the path is stiff: .auto)."""
    global _AUTO
    reg = registry()
    if name == AUTO:
        if _AUTO is None:
            _AUTO = Auto(reg["dopri5"], reg["radau5"])
        return _AUTO
    try:
        return reg[name]
    except KeyError:
        raise InputError(f"unknown integrator {name!r} (known: {', '.join(names())})") from None


def names() -> list[str]:
    """What ``--integrator`` accepts: ``auto`` and the registered integrators."""
    return [AUTO, *registry()]


DEFAULT = "dopri5"

__all__ = ["AUTO", "DEFAULT", "ExplicitRK", "ImplicitRK", "Integrator", "RungeKutta", "get_integrator", "names",
           "registry"]
