"""The registered models: names, kernel ids, and the routing of kernel ids to the models' kernels.

Adding a model is its file (see :mod:`gshlab.models.base`) and one entry in :data:`MODELS`; then regenerate the
routing with ``python -m gshlab.models.registry``. The registry checks at import that names and kernel ids are
unique and that every class's four kernels are globals of its module with the contract's arguments;
:mod:`gshlab.models.dispatch` checks at import that the routing routes exactly the registered ids (both raise
:class:`ModelContractError`).

Why a generated file: numba compiles (and caches on disk) only functions whose callees are module globals of a real
source file, so the engine cannot hold a table of functions; routing a kernel id is an ``if`` chain per contract
function. Those chains are written by :func:`routing_source` from this registry, never by hand.
"""
from __future__ import annotations

import importlib
import inspect
import sys
from pathlib import Path

from ..errors import InputError
from .base import KERNEL_ARGUMENTS, Kernels, Model, ModelContractError
from .elastic import LinearElastic, StressRelaxation
from .gsh import GSH
from .hypoelastic import PowerHypoelastic
from .hypoplastic import Kolymbas, VonWolffersdorff

#: the generated routing (read by :mod:`gshlab.models.dispatch`)
ROUTING_FILE = Path(__file__).with_name("_routes.py")
REGENERATE = "python -m gshlab.models.registry"


def register(*classes: type[Model]) -> dict[str, type[Model]]:
    """Name -> class, after checking that names and kernel ids are unique and that each class names its kernels."""
    models: dict[str, type[Model]] = {}
    owners: dict[int, str] = {}
    for cls in classes:
        if cls.name in models:
            raise ModelContractError(f"two models are named {cls.name!r}")
        mid = getattr(cls, "kernel_id", None)
        if not isinstance(mid, int) or mid < 0:
            raise ModelContractError(f"model {cls.name}: kernel_id must be an int >= 0, got {mid!r}")
        if mid in owners:
            free = min(set(range(len(owners) + 1)) - set(owners))
            raise ModelContractError(f"model {cls.name}: kernel_id {mid} is taken by model {owners[mid]} "
                                     f"(the lowest free id is {free})")
        kernel_module(cls)
        models[cls.name] = cls
        owners[mid] = cls.name
    return models


def kernel_module(cls: type[Model]) -> str:
    """The module (of this package) that defines ``cls``, whose globals stress, form, state_rates and margins the
    routing calls, after checking that they are ``cls.kernels`` and take the contract's arguments."""
    kernels = getattr(cls, "kernels", None)
    if not isinstance(kernels, Kernels):
        raise ModelContractError(f"model {cls.name}: kernels must be Kernels(stress, form, state_rates, margins)")
    module = cls.__module__
    if module.rpartition(".")[0] != __package__:
        raise ModelContractError(f"model {cls.name} must be defined in a module of {__package__}, not {module}")
    for field, fn, expected in zip(Kernels._fields, kernels, KERNEL_ARGUMENTS):
        if getattr(sys.modules[module], field, None) is not fn:
            raise ModelContractError(f"model {cls.name}: kernels.{field} must be the module global {module}.{field}")
        args = tuple(inspect.signature(getattr(fn, "py_func", fn)).parameters)
        if args != expected:
            raise ModelContractError(f"model {cls.name}: {module}.{field} takes ({', '.join(args)}), the contract "
                                     f"says ({', '.join(expected)})")
    return module.rpartition(".")[2]


#: every model gshlab offers, by name (the order of listings)
MODELS: dict[str, type[Model]] = register(
    LinearElastic,
    PowerHypoelastic,
    StressRelaxation,
    GSH,
    VonWolffersdorff,
    Kolymbas,
)


def model_class(name: str) -> type[Model]:
    try:
        return MODELS[name]
    except KeyError:
        raise InputError(f"unknown model {name!r} (known: {', '.join(MODELS)})") from None


# ---------------------------------------------------------------------------------------------- routing
def routes() -> dict[int, str]:
    """kernel id -> the module (of this package) whose kernels it is routed to, for every registered model."""
    return {cls.kernel_id: kernel_module(cls) for cls in MODELS.values()}


def check_routed(routed: dict[int, str]) -> None:
    """Raise ModelContractError unless ``routed`` (the generated file's table) routes exactly the registered ids."""
    expected = routes()
    if routed != expected:
        wrong = sorted(set(expected.items()) ^ set(routed.items()))
        raise ModelContractError(f"the kernel routing ({ROUTING_FILE.name}) is out of date with the registry "
                                 f"(id, module differ: {wrong}); regenerate it: {REGENERATE}")


_RETURN = {"stress": "", "form": "return ", "state_rates": "", "margins": ""}
_UNROUTED = {  # an unknown id must never pass for a model: NaN out, piece -1 (the engine names the failure)
    "stress": ["for i in range(out.size):", "    out[i] = math.nan"],
    "form": ["for i in range(6):", "    lam[i] = math.nan", "    s0[i] = math.nan", "    for j in range(6):",
             "        H[i, j] = math.nan", "return -1, math.nan"],
    "state_rates": ["for i in range(qd.size):", "    qd[i] = math.nan"],
    "margins": ["for i in range(out.size):", "    out[i] = math.nan"],
}


def routing_source() -> str:
    """The text of the generated routing file for the registered models."""
    by_module: dict[str, list[tuple[int, str]]] = {}
    for cls in MODELS.values():
        by_module.setdefault(kernel_module(cls), []).append((cls.kernel_id, cls.name))
    table = ", ".join(f"{mid}: {module!r}" for module, ids in by_module.items() for mid, _ in ids)
    lines = [
        f'"""Routing of kernel ids to the models\' kernels. GENERATED by ``{REGENERATE}`` from the registry:',
        "do not edit (tests/test_model_contract.py checks that it is up to date).",
        '"""',
        "import math",
        "",
        "from ..jit import kernel",
        f"from . import {', '.join(sorted(by_module))}",
        "",
        "#: kernel id -> the module whose kernels it is routed to",
        f"ROUTED = {{{table}}}",
    ]
    for field, args in zip(Kernels._fields, KERNEL_ARGUMENTS):
        arglist = ", ".join(args)
        lines += ["", "", "@kernel(counted=False)", f"def {field}({arglist}):"]
        for k, (module, ids) in enumerate(by_module.items()):
            test = " or ".join(f"mid == {mid}" for mid, _ in ids)
            names = ", ".join(name for _, name in ids)
            lines += [f"    {'if' if k == 0 else 'elif'} {test}:  # {names}",
                      f"        {_RETURN[field]}{module}.{field}({arglist})"]
        lines += ["    else:"] + [f"        {line}" for line in _UNROUTED[field]]
    return "\n".join(lines) + "\n"


def write_routing() -> Path:
    ROUTING_FILE.write_text(routing_source())
    return ROUTING_FILE


if __name__ == "__main__":
    print(f"wrote {write_routing()}")
    importlib.import_module(f"{__package__}.dispatch")  # the check it runs at import
