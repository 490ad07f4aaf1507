"""The vw-fitted GSH sets (NAME-gshfit) are what the documented fit gives, and the fit is gshlab's one calibration."""
import pytest

from gshlab.materials import FITTED_TO_VW, MATERIALS
from gshlab.studies import gsh_fit
from gshlab.studies.gsh_fit import misfit


@pytest.mark.parametrize("name", sorted(FITTED_TO_VW))
def test_stored_values_reach_the_stated_misfit(name):
    fitted, rms = FITTED_TO_VW[name]
    mat = MATERIALS[name + "-gshfit"]
    for k, v in fitted.items():
        assert mat.params["gsh"][k] == v
    assert misfit(mat.name) == pytest.approx(rms, abs=2e-4)
    assert f"normalised rms {rms:.4g}" in mat.source["gsh"]
    # the fitted set differs from the seed-elastic one in the fitted values only
    seed = MATERIALS[name].params["gsh"]
    assert {k for k in seed if seed[k] != mat.params["gsh"][k]} <= set(gsh_fit.FIT)


def test_python_m_gsh_fit_reproduces_the_stored_karlsruhe_values(capsys):
    fitted, rms = FITTED_TO_VW["karlsruhe"]
    assert gsh_fit.main(["karlsruhe"]) == 0
    name, rest = capsys.readouterr().out.split(": ", 1)
    printed = dict(item.split("=") for item in rest.replace(",", " ").split()[:4])
    assert name == "karlsruhe" and float(printed["rms"]) == pytest.approx(rms, abs=2e-4)
    for k, v in fitted.items():
        assert float(printed[k]) == pytest.approx(v, rel=2e-3), k


def test_the_misfit_is_calibrate_s_and_the_fit_beats_the_seed_elastic_set():
    import gshlab

    reference = gsh_fit.vw_reference("karlsruhe")
    cal = gshlab.calibrate(reference, model="gsh", fit="alpha,lam,lam1", material="karlsruhe-gshfit", max_evals=1)
    assert cal.report["quality"]["rms_scaled_initial"] == pytest.approx(
        misfit("karlsruhe-gshfit", reference=reference), rel=1e-12)
    assert misfit("karlsruhe-gshfit") < 0.1 * misfit("karlsruhe")


# ---------------------------------------------------------------------------------------------- seed-elastic λ
@pytest.mark.parametrize("name", sorted(__import__("gshlab.materials", fromlist=["SEED_ELASTIC"]).SEED_ELASTIC))
def test_the_seed_elastic_lambda_is_checked_with_the_effects_the_runs_use(name):
    """Issue 24 item 6: the closed form's λc (steady state, density frozen) where the drained triaxial with the
    effects a lab run has goes on to 25 %, else the smallest λc with which it does (a smaller one meets the flow
    surface)."""
    import math

    from gshlab.materials import SEED_ELASTIC
    from gshlab.models.gsh_steady import derive_transport_defaults

    lam, lam1, phi_at, raised = SEED_ELASTIC[name]
    mat = MATERIALS[name]
    assert (mat.params["gsh"]["lam"], mat.params["gsh"]["lam1"]) == (lam, lam1)
    phi_c = mat.params["vw"]["phi_c"] if "vw" in mat.params else gsh_fit.HAM_RIVER_PHI_C
    closed = derive_transport_defaults(phi_c, xi=mat.params["gsh"]["xi"], A0=mat.params["gsh"]["A0"], e0=mat.e0)
    assert lam1 / lam == pytest.approx(closed.q_r, rel=2e-4)  # K0 stays Jaky's
    phi, df = gsh_fit.seed_run(name, lam, lam1)
    assert math.isfinite(phi) and df.eps_a.iloc[-1] == pytest.approx(gsh_fit.SEED_REACH)  # runs on to 25 %
    assert phi == pytest.approx(phi_at, abs=0.005) and f"phi = {phi_at:.2f} deg at 20 %" in mat.source["gsh"]
    assert "effects a lab run has" in mat.source["gsh"]
    if raised:
        assert lam > 1.05 * closed.params["lam"]
        for weaker in (0.999 * lam, closed.params["lam"]):  # a smaller λc meets the flow surface before 25 %
            phi, df = gsh_fit.seed_run(name, weaker, closed.q_r * weaker)
            assert phi == math.inf and df.attrs["gshlab"]["stopped"]["reason"] == "flow_surface", weaker
    else:
        assert lam == pytest.approx(closed.params["lam"], rel=5e-4)
