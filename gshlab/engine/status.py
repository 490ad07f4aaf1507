"""What a right-hand-side evaluation, a step or a segment reports: one integer status, named here.

The driver turns a status into a :class:`~gshlab.engine.result.Stopped` (a physical limit, exit 0, or a numerical
failure, exit 1); :data:`STATUS_NAMES` are the ``reason`` strings a failure is reported with.
"""
from __future__ import annotations

STATUS_OK = 0
STATUS_STOP = 1  # a user stop condition was met (the segment ends normally)
STATUS_LIMIT = 2  # a model margin reached zero (a named physical limit)
STATUS_SINGULAR = 3  # the mixed-control system is singular at this state (controllability lost)
STATUS_NO_SOLUTION = 4  # no admissible strain rate: the prescribed stress rate points beyond the flow surface
STATUS_UNDERFLOW = 5  # step size fell below its floor
STATUS_MAX_STEPS = 6
STATUS_NONFINITE = 7
STATUS_NO_CONVERGENCE = 8  # the control residual could not be reduced to round-off
STATUS_UNROUTED = 9  # the model id has no kernels in gshlab.models.dispatch (an internal error, not bad input)
STATUS_PAUSED = 10  # a segment kernel used its budget of evaluations for one call: call it again (never reported)
STATUS_TIME_BUDGET = 11  # the run's wall-time budget (max_seconds) ran out (set in Python, between kernel calls)
STATUS_STIFF = 12  # an explicit segment kernel found the path stiff: its caller goes on with a stiff method (auto)

STATUS_NAMES = {
    STATUS_OK: "ok", STATUS_STOP: "stop", STATUS_LIMIT: "limit", STATUS_SINGULAR: "control_singular",
    STATUS_NO_SOLUTION: "no_admissible_rate", STATUS_UNDERFLOW: "step_underflow", STATUS_MAX_STEPS: "max_steps",
    STATUS_NONFINITE: "nonfinite", STATUS_NO_CONVERGENCE: "control_no_convergence",
    STATUS_UNROUTED: "unrouted_model", STATUS_TIME_BUDGET: "time_budget",
}
