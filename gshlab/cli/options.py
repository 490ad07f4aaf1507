"""Click options made from the lab tests' declarations (:mod:`gshlab.tests_lab.options`), and back.

Every option reaches click as text (or a flag) with no default of its own, so that the command knows which options
the user gave; :meth:`LabTest.bind` converts, checks and fills in the defaults — the same code as for the Python
keywords, the TOML files and the sweep keys. Help texts carry the unit, the range and the default.
"""
from __future__ import annotations

import click

from ..tests_lab.options import Option

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 110}
#: options a test declares but the command line spells differently or not at all
NOT_ON_THE_COMMAND_LINE = {"document"}


def _metavar(o: Option) -> str | None:
    if o.metavar:
        return o.metavar
    if o.type == "float":
        return {"": "X", "-": "X", "kPa": "KPA"}.get(o.unit, "RATE" if "/s" in o.unit else "X")
    return {"int": "N", "str": "TEXT", "path": "PATH", "choice": None}.get(o.type)


def click_params(options) -> list[click.Parameter]:
    """The click parameters of a list of declared options (inputs and outputs)."""
    out: list[click.Parameter] = []
    for o in options:
        if o.name in NOT_ON_THE_COMMAND_LINE:
            continue
        decls = [o.cli] + ["--" + a.replace("_", "-") for a in o.aliases]
        help_ = o.help_text()
        if o.name == "model":
            out.append(click.Option(["--model", "-m", "model"], multiple=True, metavar="NAME", help=help_))
        elif o.name == "params":
            out.append(click.Option(["--param", "param"], multiple=True, metavar="KEY=VALUE",
                                    help="override one parameter (MODEL.KEY=VALUE targets one model); repeatable"))
            out.append(click.Option(["--params", "params_file"], default=None, metavar="FILE.toml",
                                    help="TOML file with parameters (flat, or one table per model)"))
        elif o.type == "bool":
            if "/" in o.flag:
                out.append(click.Option([o.flag, o.name], default=None, help=help_))
            else:
                out.append(click.Option([o.flag or o.cli, o.name], is_flag=True, default=None, help=help_))
        elif o.type == "choice":
            out.append(click.Option(decls + [o.name], type=click.Choice(o.choices), default=None, help=help_))
        else:
            out.append(click.Option(decls + [o.name], default=None, metavar=_metavar(o), help=help_))
            for part in o.parts:
                out.append(click.Option(["--" + part.replace("_", "-"), part], default=None, metavar="KPA",
                                        help=f"the {'axial' if part == o.parts[0] else 'radial'} half of "
                                             f"{o.cli} (give both)"))
    return out


def given_options(test, kw: dict) -> dict:
    """Click's keyword arguments -> the options the user gave, as the lab test takes them from the command line
    (text, flags; ``--param``/``--params`` merged into one table)."""
    given = {}
    names = {o.name for o in test.inputs} | {p for o in test.inputs for p in o.parts}
    for name in names:
        v = kw.get(name)
        if name == "model":
            v = tuple(v) if v else None
        if v is not None:
            given[name] = v
    if "params" in names:
        table = parse_params(kw.get("param") or (), kw.get("params_file"))
        if table:
            given["params"] = table
    return given


def parse_params(param, params_file) -> dict:
    """``--params FILE.toml`` then each ``--param KEY=VALUE`` (``MODEL.KEY`` targets one model) -> one table."""
    from ..errors import InputError
    from ..inputs import number, text_number
    from ..tests_lab.runfile import read_toml

    out: dict = {}
    if params_file is not None:
        if not params_file.strip():
            raise InputError("--params needs a file name, got an empty one")
        out.update(read_toml(params_file, "parameter file"))
    for item in param:
        if "=" not in item:
            raise InputError(f"--param expects KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        k = k.strip()
        out[k] = number(text_number(v, f"--param {k}"), f"--param {k}")
    return out


def output_paths(test, kw: dict) -> dict:
    """The output files the user asked for: option name -> path (``-`` = stdout)."""
    return {o.name: kw[o.name] for o in test.outputs if o.type == "path" and kw.get(o.name) is not None}


def output_settings(test, kw: dict) -> dict:
    """The other output options (--verbose, figure settings such as --increment), checked."""
    return {o.name: o.parse(kw[o.name], "cli") if isinstance(kw[o.name], str) else kw[o.name]
            for o in test.outputs if o.type != "path" and kw.get(o.name) is not None}
