"""Counted property cases: hypothesis runs a check over drawn cases, and the test asserts how many reached the end.

A check rejects a case it cannot judge with ``hypothesis.assume`` (hypothesis then draws another), never by
returning early, so a test that requires every drawn case to have run cannot pass vacuously.
"""
from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

#: derandomize of every settings(...) in tests/: True in the default profile "ci" (the same cases on every run and
#: every clone), False when a run asks for a seed (`--hypothesis-seed N`, profile "seeded"; tests/conftest.py)
DERANDOMIZE = settings.default.derandomize


def cases_run(check, strategies, cases: int) -> int:
    """Run ``check(*drawn)`` on ``cases`` drawn tuples of ``strategies`` (derandomized by default: the same cases on
    every run); returns how many reached the end of ``check``."""
    ran = []

    @settings(max_examples=cases, deadline=None, derandomize=DERANDOMIZE, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
    @given(st.tuples(*strategies))
    def each(drawn):
        check(*drawn)
        ran.append(1)

    each()
    return len(ran)
