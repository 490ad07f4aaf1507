"""One vocabulary: every command's options come from the lab tests' declarations, carry help, and mean the same
thing on the command line, in Python and in a sweep."""
import inspect
from io import StringIO

import click
import pandas as pd
import pytest

import gshlab
from gshlab.cli import cli as group
from gshlab.tests_lab.catalog import COMPARE, TESTS

SMALL = ("--model", "vw", "--axial-strain", "0.01", "--points", "3")


def _commands(g, prefix=()):
    for name, cmd in g.commands.items():
        if isinstance(cmd, click.Group):
            yield from _commands(cmd, prefix + (name,))
        else:
            yield prefix + (name,), cmd


def test_every_option_of_every_command_has_help():
    missing = [(" ".join(path), p.name) for path, cmd in _commands(group) for p in cmd.params
               if isinstance(p, click.Option) and not (p.help or "").strip()]
    assert not missing, missing


def test_every_declared_option_has_help_a_type_and_a_range_if_numeric():
    for test in list(TESTS.values()) + list(COMPARE.values()):
        for o in test.options:
            assert o.help.strip(), (test.name, o.name)
            if o.type in ("float", "int", "pair", "floats"):
                assert o.low is not None and o.high is not None, (test.name, o.name)


def test_the_python_signature_lists_the_declared_options_with_their_defaults():
    sig = inspect.signature(gshlab.triaxial)
    declared = [o for o in TESTS["triaxial"].inputs]
    assert list(sig.parameters) == [o.name for o in declared]
    assert sig.parameters["axial_strain"].default == 0.2 and sig.parameters["p0"].default == 100.0
    assert "axial_strain" in gshlab.triaxial.__doc__ and "kPa" in gshlab.triaxial.__doc__
    for name in ("triaxial", "oedometer", "cyclic", "moduli", "yield_surface", "envelope", "run", "sweep",
                 "calibrate", "cycle_metrics", "compare_metrics", "InputError"):
        assert name in dir(gshlab), name


def test_the_python_docstrings_speak_python():
    """A switch's default is a Python value in Python (it said "default --drained"); the sweep names every test it
    sweeps (it left out dss)."""
    from gshlab.tests_lab.catalog import SWEEPABLE

    for name in ("triaxial", "oedometer", "cyclic", "dss", "moduli", "yield_surface", "envelope", "run"):
        doc = getattr(gshlab, name).__doc__
        assert "default --" not in doc, name
    def line(fn, name):
        return next(x for x in fn.__doc__.splitlines() if x.strip().startswith(f"{name}:"))

    assert line(gshlab.triaxial, "drained").endswith("default True")
    assert line(gshlab.cyclic, "drained").endswith("default False")
    assert all(f"'{t}'" in gshlab.sweep.__doc__ for t in SWEEPABLE)


def test_yield_takes_p0_like_every_command(cli):
    for flag in ("--p0", "--p"):
        code, out, err = cli("yield", "--model", "vw", flag, "150", "--lode-angles", "3", "--csv", "-")
        assert code == 0, err
        assert (pd.read_csv(StringIO(out)).p == 150.0).all()


def test_conflicting_start_options_are_refused(cli, tmp_path):
    for extra in (("--p0", "300", "--sigma0", "200,100"), ("--p0", "300", "--sig-a0", "200", "--sig-r0", "100"),
                  ("--sig-a0", "200",), ("--sigma0", "200,100", "--sig-a0", "200", "--sig-r0", "100")):
        code, out, err = cli("triaxial", *SMALL, *extra, "--csv", tmp_path / "t.csv")
        assert code == 2 and err.startswith("Error:") and len(err.strip().splitlines()) == 1, (extra, err)
        assert not (tmp_path / "t.csv").exists()


def test_the_axisymmetric_start_has_one_meaning_in_every_spelling(cli):
    tables = []
    for extra in (("--sigma0", "150,75"), ("--sig-a0", "150", "--sig-r0", "75")):
        code, out, err = cli("triaxial", *SMALL, *extra, "--csv", "-")
        assert code == 0, err
        tables.append(pd.read_csv(StringIO(out)))
    assert tables[0].equals(tables[1])
    assert tables[0].sig_a.iloc[0] == 150.0 and tables[0].sig_r.iloc[0] == 75.0
    api = gshlab.triaxial(model="vw", axial_strain=0.01, points=3, sigma0=(150, 75))
    assert list(api.q) == pytest.approx(list(tables[0].q), rel=1e-9)


def test_oedometer_takes_p0_as_an_isotropic_start(cli):
    code, out, err = cli("oedometer", "--model", "vw", "--p0", "80", "--sigma-max", "200", "--points", "3",
                         "--csv", "-")
    assert code == 0, err
    df = pd.read_csv(StringIO(out))
    assert df.sig_a.iloc[0] == 80.0 and df.sig_r.iloc[0] == 80.0


@pytest.mark.parametrize("args", [
    ("cyclic", "--model", "vw", "--cycles", "1", "--table", "-", "--csv", "-"),
    ("triaxial", *SMALL, "--csv", "-", "--json", "-"),
    ("compare", "triaxial", *SMALL, "--metrics", "-", "--csv", "-"),
])
def test_two_outputs_on_stdout_are_bad_input(cli, args):
    code, out, err = cli(*args)
    assert code == 2 and err.startswith("Error:") and out == ""


@pytest.mark.parametrize("args,first", [
    (("cyclic", "--model", "vw", "--cycles", "2", "--table", "-"), "model,cycle"),
    (("compare", "triaxial", *SMALL, "--metrics", "-"), "metric,model,value,unit"),
    (("triaxial", *SMALL, "--csv", "-"), "model,step"),
    (("moduli", "--model", "vw", "--csv", "-"), "model,sig_v"),
])
def test_an_output_on_stdout_is_exactly_its_csv(cli, args, first):
    code, out, err = cli(*args)
    assert code == 0, err
    assert out.startswith(first)
    df = pd.read_csv(StringIO(out))  # nothing else is mixed in: the whole stream parses as one table
    assert len(df) >= 1 and not df.isna().any().any()


def test_options_of_one_control_mode_are_refused_in_the_other(cli):
    code, out, err = cli("cyclic", "--model", "vw", "--control", "stress", "--q-amplitude", "20", "--amplitude",
                         "1e-4")
    assert code == 2 and "--amplitude" in err
    code, out, err = cli("cyclic", "--model", "vw", "--q-amplitude", "20")
    assert code == 2 and "--q-amplitude" in err


def test_strict_types_in_python():
    for bad in (dict(drained="no"), dict(p0=True), dict(p0="100"), dict(points=2.5), dict(model=5),
                dict(params={"hs": True}), dict(effects=5), dict(sigma0="100,50")):
        with pytest.raises(gshlab.InputError):
            gshlab.triaxial(**bad)


def test_a_shear_path_keeps_the_full_tensors(cli, tmp_path):
    """A TOML path with shear writes sig_11 ... sig_12 and eps_11 ... eps_12 (tensor components): for the linear
    elastic reference sheared by ε_12 at held normal strains, σ_12 = 2G ε_12 exactly."""
    f = tmp_path / "shear.toml"
    f.write_text("model = 'elastic'\nmaterial = 'reference-elastic'\n[[segment]]\neps_12 = {by = 0.001}\n"
                 "eps_a = 'hold'\neps_r = 'hold'\npoints = 4\n")
    code, out, err = cli("run", f, "--csv", "-")
    assert code == 0, err
    df = pd.read_csv(StringIO(out))
    tensors = [f"{x}_{ij}" for x in ("sig", "eps") for ij in ("11", "22", "33", "23", "13", "12")]
    assert set(tensors) <= set(df.columns) and list(df.columns[:12])[0] == "model"
    G = 1e5 / (2 * 1.25)  # E = 1e5 kPa, nu = 0.25
    assert df.eps_12.iloc[-1] == pytest.approx(0.001, rel=1e-12)
    assert df.sig_12.iloc[-1] == pytest.approx(2 * G * 0.001, rel=1e-9)
    assert (df.sig_23 == 0).all() and df.sig_11.iloc[-1] == pytest.approx(100.0, rel=1e-9)
    # a coaxial path keeps the axisymmetric table only
    code, out, err = cli("triaxial", *SMALL, "--csv", "-")
    assert "sig_12" not in pd.read_csv(StringIO(out)).columns


def test_the_lab_bounds_are_the_engines():
    """The declarations repeat the engine's bounds (the CLI checks them without importing the engine)."""
    from gshlab.engine.driver import MAX_STEPS_CAP as ENGINE_STEPS
    from gshlab.engine.path import DURATION_RANGE as ENGINE_DURATIONS
    from gshlab.tests_lab import options

    assert options.MAX_STEPS_CAP == ENGINE_STEPS and options.DURATION_RANGE == ENGINE_DURATIONS
    assert options.MAX_STEPS.high == ENGINE_STEPS


def test_a_rate_that_makes_a_segment_too_short_or_long_names_the_rate(cli, tmp_path):
    for args in (("triaxial", "--model", "vw", "--axial-strain", "1e-9", "--rate", "100"),
                 ("cyclic", "--model", "vw", "--amplitude", "1e-9", "--rate", "100"),
                 ("oedometer", "--model", "vw", "--stress-rate", "1e6", "--sigma-max", "100.5")):
        code, out, err = cli(*args, "--csv", tmp_path / "x.csv")
        assert code == 2 and "--" in err and "rate" in err and "last" in err, (args, err)
        assert not (tmp_path / "x.csv").exists()
