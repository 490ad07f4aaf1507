"""Property-based tests through the whole engine (hypothesis): random admissible start states, parameters within
their documented ranges and random mixed paths. Never NaN or inf; a run ends normally or at a named limit; rate
independence where a model claims it; objectivity; GSH stays on its stable branch with positive energy.

A case a model refuses (a start outside its domain: InputError) or that ends early where the property has nothing
to compare is rejected with ``assume`` (hypothesis draws another), and each test requires all of its CASES cases to
have reached its assertions (tests/cases.py), so that no pattern of refusals can pass it vacuously.
"""
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from gshlab.engine.driver import simulate
from gshlab.engine.path import Control, Path, Segment, Start
from gshlab.errors import InputError
from gshlab.tensor import from_mandel, to_mandel
from gshlab.tests_lab.common import build_model

from cases import DERANDOMIZE, cases_run

CASES = 25

# control sets that are admissible for every model (six independent constraints once completed)
CONTROLS = {
    "drained": lambda x: [Control("eps_a", "by", x), Control("sig_r", "hold")],
    "undrained": lambda x: [Control("eps_a", "by", x), Control("eps_v", "hold")],
    "constant_p": lambda x: [Control("eps_a", "by", x), Control("p", "hold")],
    "oedometer": lambda x: [Control("eps_a", "by", abs(x)), Control("eps_r", "hold")],
    "shear": lambda x: [Control("eps_12", "by", x), Control("sig_a", "hold"), Control("sig_r", "hold")],
    "stress": lambda x: [Control("q", "by", 400.0 * x), Control("sig_r", "hold")],
}


@st.composite
def runs(draw):
    model = draw(st.sampled_from(["vw", "kolymbas", "gsh", "vw+igs"]))
    p0 = draw(st.floats(20.0, 400.0))
    ratio = draw(st.floats(0.0, 0.5))  # σ_s/p of the start, inside every model's limit
    e0 = draw(st.floats(0.62, 0.85)) if model.startswith("vw") else draw(st.floats(0.6, 0.8))
    kinds = draw(st.lists(st.sampled_from(sorted(CONTROLS)), min_size=1, max_size=3))
    incs = draw(st.lists(st.floats(-0.02, 0.02).filter(lambda v: abs(v) > 1e-6), min_size=len(kinds),
                         max_size=len(kinds)))
    return model, p0, ratio, e0, list(zip(kinds, incs))


def run_of(model, p0, ratio, e0, segs, scale=1.0):
    from gshlab.tensor import deviatoric_state

    m = build_model(model, None if model == "kolymbas" else "karlsruhe")
    path = Path([Segment(CONTROLS[k](x), duration=scale, points=5) for k, x in segs])
    return m, simulate(m, path, Start(deviatoric_state(p0, ratio, 0.0), e0))


def admitted(case, scale=1.0):
    """run_of(case), or a rejected case where the model refuses the start (InputError)."""
    try:
        return run_of(*case, scale=scale)
    except InputError:  # a start the model refuses (e.g. a void ratio outside its bounds at that pressure)
        assume(False)


def known_engine_failure(case, res) -> bool:
    """The one class of admissible cases the engine does not yet end at a named limit, held to account by the strict
    xfail test_vw_igs_sheared_with_stresses_held_at_its_critical_state_stops_at_a_named_limit: vw+igs sheared with
    σ_a and σ_r held ends in step_underflow after control_no_convergence. Some seeds draw it (``--hypothesis-seed 2``
    draws that very case); it is rejected here, not passed, and when the engine's fix lands the xfail flips and this
    goes with it."""
    s = res.stopped
    return (case[0] == "vw+igs" and any(kind == "shear" for kind, _ in case[4]) and s is not None
            and s.kind == "failure" and s.reason == "step_underflow" and "control_no_convergence" in s.message)


def test_random_mixed_paths_stay_finite_or_stop_at_a_named_limit():
    def check(case):
        m, res = admitted(case)
        assert np.all(np.isfinite(res.y)) and np.all(np.isfinite(res.stress))
        assume(not known_engine_failure(case, res))
        if res.stopped is not None:
            assert res.stopped.kind == "limit", res.stopped.message  # no numerical failure on admissible paths
            assert res.stopped.reason in (*m.limits, "flow_surface", "controllability_lost", "stress_range")
        df = res.frame()
        assert np.isfinite(df.select_dtypes("number").to_numpy()).all()

    assert cases_run(check, [runs()], CASES) == CASES


def test_rate_independence_through_the_engine():
    def check(case):
        m, slow = admitted(case, scale=1.0)
        _, fast = admitted(case, scale=1e-3)
        assert m.rate_independent
        assume(slow.stopped is None and fast.stopped is None)  # the comparison needs both complete paths
        scale = np.abs(slow.stress).max()
        assert np.abs(slow.stress - fast.stress).max() <= 1e-4 * scale, case[0]

    assert cases_run(check, [runs()], CASES) == CASES


@pytest.mark.xfail(strict=True, reason="engine (control solve / driver): holding sig_a, sig_r of vw+igs at its "
                   "critical state while shearing needs |D| ~ 1e4 per unit shear rate (controllability lost), and "
                   "the run ends in a numerical failure (step_underflow after control_no_convergence) instead of a "
                   "named limit; found by hypothesis on this branch's start, e9fce4d")
def test_vw_igs_sheared_with_stresses_held_at_its_critical_state_stops_at_a_named_limit():
    case = ("vw+igs", 20.0, 0.0, 0.75, [("constant_p", 0.015625), ("shear", 0.015625)])
    m, res = run_of(*case)
    assert not known_engine_failure(case, res)  # what the property test rejects is exactly this failure
    assert res.stopped is not None and res.stopped.kind == "limit", res.stopped

def _rotation(a, b, c):
    def rz(t):
        return np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])

    def ry(t):
        return np.array([[math.cos(t), 0, math.sin(t)], [0, 1, 0], [-math.sin(t), 0, math.cos(t)]])
    return rz(a) @ ry(b) @ rz(c)


@settings(max_examples=12, deadline=None, derandomize=DERANDOMIZE, database=None)
@given(st.sampled_from(["vw", "kolymbas", "gsh"]), st.floats(0, 2 * math.pi), st.floats(0, math.pi),
       st.floats(0, 2 * math.pi))
def test_objectivity_a_rotated_strain_path_gives_the_rotated_response(model, a, b, c):
    Q = _rotation(a, b, c)
    # the vw-fitted GSH set: the seed-elastic one reaches its cone within this increment
    m = build_model(model, {"kolymbas": None, "gsh": "karlsruhe-gshfit"}.get(model, "karlsruhe"))
    D = np.array([0.01, -0.004, -0.003, 0.002, 0.0, 0.001])  # a strain increment (Mandel)
    names = ["eps_11", "eps_22", "eps_33", "eps_23", "eps_13", "eps_12"]

    def run(inc, sig0):
        comps = from_mandel(inc)
        idx = [(0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)]
        ctl = [Control(n, "by", float(comps[i, j])) for n, (i, j) in zip(names, idx)]
        return simulate(m, Path([Segment(ctl, points=4)]), Start(sig0, 0.7), tol=1e-9)

    sig0 = np.array([150.0, 100.0, 90.0, 5.0, 0.0, 3.0])
    rot = lambda v: to_mandel(Q @ from_mandel(v) @ Q.T)  # noqa: E731
    r1 = run(D, sig0)
    r2 = run(rot(D), rot(sig0))
    assert r1.stopped is None and r2.stopped is None
    expect = np.array([rot(s) for s in r1.stress])
    assert np.abs(r2.stress - expect).max() <= 1e-6 * np.abs(expect).max()


def test_gsh_stays_on_its_stable_branch_with_positive_energy():
    from gshlab.models.gsh import energy

    def check(case):
        m, res = admitted(("gsh",) + case[1:])
        stab = m.limits.index("stability")
        for q, e in zip(res.state, res.void_ratio):
            assert m.margins(q, e)[stab] >= -1e-9
            A, B = m.stiffness_constants(e)
            assert energy(q[:6], A, B) > 0.0

    assert cases_run(check, [runs()], CASES) == CASES
