"""Bounded-time fuzzing of the CLI options and of the TOML path parser (issue 7).

Whatever the arguments: the exit code is 0, 1 or 2, no traceback is printed, exit 2 comes with exactly one
``Error:`` line, and a CSV written to stdout parses without NaN. Whatever the path document: either a clean
InputError or a result — never another exception.
"""
import math
from io import StringIO

import numpy as np
import pandas as pd
from cases import DERANDOMIZE
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gshlab
from gshlab.errors import InputError

FUZZ = settings(max_examples=60, deadline=None, derandomize=DERANDOMIZE, database=None,
                suppress_health_check=[HealthCheck.too_slow])

NUMBERS = st.sampled_from(["100", "-1", "0", "nan", "inf", "abc", "1e308", "0.7", "1e-4", "", "3", "-0.2", "0.01"])
VALUES = {
    "--model": st.sampled_from(["vw", "gsh", "kolymbas", "vw+igs", "gsh,vw", "elastic", "foo", "vw+nosuch", "",
                                "vw,,gsh"]),
    "--material": st.sampled_from(["karlsruhe", "ham-river", "reference-elastic", "nosuch", ""]),
    "--p0": NUMBERS, "--e0": NUMBERS, "--tol": NUMBERS,
    "--axial-strain": st.sampled_from(["0.001", "0.005", "-0.01", "0", "2", "x"]),
    "--points": st.sampled_from(["1", "3", "0", "-2", "2.5"]),
    "--param": st.sampled_from(["hs=1000", "phi_c=120", "vw.n=0.3", "nosuch=1", "E", "A0=-1", "gsh.lam=5", "=3"]),
    "--integrator": st.sampled_from(["dopri5", "rk4", "fehlberg23", "nosuch"]),
    "--effects": st.sampled_from(["auto", "all", "base", "auto,igs", "nosuch", "elasticity,relaxation", ""]),
    "--cycles": st.sampled_from(["1", "2", "0", "-1", "x"]),
    "--amplitude": st.sampled_from(["1e-5", "1e-4", "0", "-1e-4", "0.5"]),
    "--sigma0": st.sampled_from(["100,50", "100", "a,b", "-1,5", "100,50,3"]),
    "--sigma-max": st.sampled_from(["300", "50", "-5", "x"]),
    "--max-steps": st.sampled_from(["5", "100000", "0", "-3"]),
    "--sigma-v": st.sampled_from(["200", "100,200", "-1", "x"]),
    "--sigma-h": st.sampled_from(["100", "45,90", "0"]),
    "--lode-angles": st.sampled_from(["3", "1", "0", "5000"]),
}
FLAGS = ["--undrained", "--extension", "--constant-p", "--igs", "--verbose", "--drained"]
COMMANDS = {
    "triaxial": ["--model", "--material", "--p0", "--e0", "--tol", "--axial-strain", "--points", "--param",
                 "--integrator", "--effects", "--max-steps"],
    "oedometer": ["--model", "--material", "--sigma0", "--sigma-max", "--points", "--param", "--effects"],
    "cyclic": ["--model", "--material", "--cycles", "--amplitude", "--p0", "--param", "--effects", "--max-steps"],
    "moduli": ["--model", "--material", "--sigma-v", "--sigma-h", "--param"],
    "yield": ["--model", "--material", "--lode-angles", "--param"],
}


@st.composite
def argv(draw):
    cmd = draw(st.sampled_from(sorted(COMMANDS)))
    opts = draw(st.lists(st.sampled_from(COMMANDS[cmd]), max_size=4, unique=True))
    args = [cmd]
    for o in opts:
        args += [o, draw(VALUES[o])]
    if cmd in ("triaxial", "oedometer", "cyclic"):
        args += draw(st.lists(st.sampled_from(FLAGS), max_size=2, unique=True))
        # keep every run small: short paths, few output points
        if "--axial-strain" not in opts and cmd == "triaxial":
            args += ["--axial-strain", "0.002"]
        if "--points" not in opts and cmd != "cyclic":
            args += ["--points", "3"]
        if cmd == "cyclic" and "--cycles" not in opts:
            args += ["--cycles", "1"]
        if cmd == "oedometer" and "--sigma-max" not in opts:
            args += ["--sigma-max", "200"]
    return args + ["--csv", "-"] if cmd not in ("moduli", "yield") else args + ["--csv", "-"]


@FUZZ
@given(argv())
def test_cli_fuzz(args):
    from conftest import run_cli

    code, out, err = run_cli(*args)
    assert code in (0, 1, 2), (args, code, err)
    assert "Traceback" not in err, (args, err)
    if code == 2:
        lines = [ln for ln in err.strip().splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("Error:"), (args, err)
    elif code == 0 and out.strip():
        df = pd.read_csv(StringIO(out))
        assert np.isfinite(df.select_dtypes("number").to_numpy()).all(), args
    if code == 1:
        assert "internal error" not in err, (args, err)  # a failure must be a named numerical one, not a bug


CONTROL_KEYS = ["eps_a", "sig_r", "p", "q", "eps_v", "eps_r", "sig_a", "eps_12", "nosuch"]
CONTROL_VALUES = st.one_of(st.sampled_from(["hold", "sometimes", ""]),
                           st.fixed_dictionaries({"by": st.floats(-0.01, 0.01)}),
                           st.fixed_dictionaries({"to": st.floats(-50.0, 300.0)}),
                           st.fixed_dictionaries({"rate": st.floats(-1e-2, 1e-2)}),
                           st.dictionaries(st.sampled_from(["by", "to", "up"]), st.floats(-1, 1), max_size=2),
                           st.floats(allow_nan=True, allow_infinity=True), st.lists(st.integers(), max_size=2))


@st.composite
def segment(draw, depth=0):
    d = draw(st.dictionaries(st.sampled_from(CONTROL_KEYS), CONTROL_VALUES, max_size=3))
    extras = draw(st.dictionaries(st.sampled_from(["points", "duration", "stop", "spin", "name", "steps", "bogus"]),
                                  st.one_of(st.integers(-2, 6), st.floats(-1, 10), st.text(max_size=8),
                                            st.lists(st.sampled_from(["q >= 50", "p <= 5", "x >> 1", "eta >= 1"]),
                                                     max_size=2), st.lists(st.floats(-1, 1), max_size=4)),
                                  max_size=3))
    d.update(extras)
    if depth == 0 and draw(st.booleans()) and draw(st.booleans()):
        return {"repeat": draw(st.integers(-1, 3)), "block": draw(st.lists(segment(depth=1), max_size=2))}
    return d


@st.composite
def documents(draw):
    doc = {"model": draw(st.sampled_from(["elastic", "vw", ["elastic", "hypoelastic"], "nosuch", 3])),
           "material": draw(st.sampled_from(["reference-elastic", "karlsruhe", "nosuch"])),
           "segment": draw(st.lists(segment(), max_size=3))}
    if draw(st.booleans()):
        doc["start"] = draw(st.dictionaries(st.sampled_from(["p0", "e0", "sig_a", "sig_r", "sig", "bogus"]),
                                            st.one_of(st.floats(-10, 300), st.lists(st.floats(0, 200), max_size=7)),
                                            max_size=3))
    if draw(st.booleans()):
        doc[draw(st.sampled_from(["tol", "integrator", "effects", "params", "u_pore", "junk"]))] = draw(
            st.one_of(st.floats(-1, 1), st.text(max_size=6), st.dictionaries(st.text(max_size=4), st.floats(),
                                                                              max_size=2)))
    return doc


@FUZZ
@given(documents())
def test_toml_path_parser_fuzz(doc):
    try:
        df = gshlab.run(doc)
    except InputError as e:
        assert str(e) and "\n" not in str(e).strip()
        return
    num = df.select_dtypes("number").to_numpy()
    assert np.isfinite(num).all()
    assert not any(isinstance(v, float) and math.isnan(v) for v in df.attrs["gshlab"].get("params", {}).values())
