"""``--integrator auto``: Dormand–Prince 5(4) where the path is not stiff, Radau IIA 5 from where it is.

Stiffness is found the way Hairer, Nørsett & Wanner's DOPRI5 finds it: after every accepted step of dopri5 the
Lipschitz constant ρ along its last two stages (both at the step's end) gives h·ρ; dopri5 is stable on the negative
real axis up to h·ρ ≈ 3.3, so a step with h·ρ > 3.25 is held by stability rather than accuracy, and 100 such steps
in a row (fewer than 6 others between them; :attr:`Auto.stiff_steps`) make the path stiff
(gshlab.engine.steppers.stiffness_ratio). From
that step on the segment goes on with radau5 from the state reached (the rows before are dopri5's), and so does the
rest of the run. A path that is not stiff runs exactly as ``dopri5`` does, to the last digit: the test only looks.

Not in the registry (it is a choice between two of its methods, not a method): ``get_integrator("auto")`` returns
it, and the result names what integrated (``dopri5``, or ``dopri5+radau5`` with the segment and time of the switch).
"""
from __future__ import annotations

from .base import Integrator

AUTO = "auto"


class Auto(Integrator):
    """dopri5 watched for stiffness, going on with radau5 (module docstring)."""

    name = AUTO
    adaptive = True
    step_budget = True  # its steps run in the segment loop, which honours Problem.max_steps (gshlab.engine.driver)
    #: accepted steps in a row held by stability that make the path stiff. DOPRI5 warns after 15; auto waits longer,
    #: as a switch is not a warning: where a rate form is nearly non-smooth (vw's intergranular strain with chi =
    #: 1000, |h| near R) dopri5's steps are held for a few dozen steps, and radau5, whose order-3 estimate does not see
    #: such a turn, missed tol there by 35x after a switch at 15 (not at 60); a stiff path holds thousands of steps
    stiff_steps = 100
    description = "dopri5, and radau5 from where dopri5's steps are held by stability (stiff paths)"

    def __init__(self, explicit, stiff):
        self.explicit = explicit
        self.stiff = stiff
        self.order = explicit.order
        self.est_order = explicit.est_order
        c = explicit.c
        assert explicit.fsal and c[-1] == c[-2] == 1.0, "the stiffness test needs two last stages at c = 1"

    def prepare(self, problem, y0, out_t, tol, total_duration, steps, D0):
        self.explicit.prepare(problem, y0, out_t, tol, total_duration, steps, D0)

    def integrate_segment(self, problem, y0, out_t, tol, total_duration, steps, D0):
        return self.explicit.integrate_segment(problem, y0, out_t, tol, total_duration, steps, D0, stiff=self.stiff,
                                               stiff_steps=self.stiff_steps)
