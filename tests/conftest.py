import os
import sys

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
# The suite runs the compiled kernels (a cold cache compiles once, in the foreground): the default "auto" would start
# a background compiler and switch mid-suite; tests/test_jit_paths.py checks "auto" itself. GSHLAB_JIT=0 (the
# interpreted kernels) is kept where given.
os.environ.setdefault("GSHLAB_JIT", "1")


def run_cli(*args, input=None):
    """Run the real entry point (gshlab.cli.main) in-process: (exit code, stdout, stderr)."""
    from click.testing import CliRunner

    from gshlab.cli import main

    runner = CliRunner()
    argv = [str(a) for a in args]
    old_argv = sys.argv
    sys.argv = ["gshlab", *argv]
    try:
        with runner.isolation(input=input) as (out, err, _):
            try:
                main(argv)
                code = 0
            except SystemExit as e:
                code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
            stdout, stderr = out.getvalue().decode(), err.getvalue().decode()
    finally:
        sys.argv = old_argv
    return code, stdout, stderr


@pytest.fixture
def cli():
    return run_cli
