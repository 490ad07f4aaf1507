import os
import signal
import sys

import pytest
from hypothesis import settings

os.environ.setdefault("MPLBACKEND", "Agg")
# The suite runs the compiled kernels (a cold cache compiles once, in the foreground): the default "auto" would start
# a background compiler and switch mid-suite; tests/test_jit_paths.py checks "auto" itself. GSHLAB_JIT=0 (the
# interpreted kernels) is kept where given.
os.environ.setdefault("GSHLAB_JIT", "1")

# The stop-signal tests (tests/test_promises.py) need the dispositions a command typed at a terminal has. A runner
# started in the background (`nohup`, `cmd &` in a script) ignores SIGHUP or SIGINT and hands that down to every
# process it starts, where gshlab keeps an ignored signal ignored, as it should: the suite restores the defaults.
for _name, _default in (("SIGINT", signal.default_int_handler), ("SIGHUP", signal.SIG_DFL)):
    if hasattr(signal, _name) and signal.getsignal(getattr(signal, _name)) is signal.SIG_IGN:
        signal.signal(getattr(signal, _name), _default)

# Hypothesis profiles. "ci", the default: derandomized (each test draws the same cases on every run and every clone)
# and no example database (no `.hypothesis` store that replays a failure found once on every later run of a clone).
# "seeded": the same with random draws; `--hypothesis-seed N` picks it (a derandomized test ignores the seed), so
# `python -m pytest --hypothesis-seed 3` explores other cases, reproducibly. Every hypothesis settings object in tests/
# takes its derandomize from here (tests/cases.py: DERANDOMIZE) and database=None.
settings.register_profile("ci", derandomize=True, database=None, deadline=None, print_blob=True)
settings.register_profile("seeded", derandomize=False, database=None, deadline=None, print_blob=True)
settings.load_profile("ci")


def pytest_configure(config):
    if config.getoption("--hypothesis-seed", None) is not None and not config.getoption("--hypothesis-profile", None):
        settings.load_profile("seeded")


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
