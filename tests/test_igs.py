"""Intergranular strain of Niemunis & Herle (PHYSICS §H3) as the effect ``igs`` of model vw."""
from __future__ import annotations

import math

import numpy as np
import pytest
from _hypo_reference import mandel_rotation, random_rotation, strain_path
from cases import DERANDOMIZE
from hypothesis import given, settings
from hypothesis import strategies as st

from gshlab.materials import vw_params
from gshlab.errors import InputError
from gshlab.models.hypoplastic import VonWolffersdorff
from gshlab.tensor import deviatoric_state

SETTINGS = settings(max_examples=40, deadline=None, derandomize=DERANDOMIZE, database=None)
SIG = deviatoric_state(150.0, 0.45, 20.0)
E0 = 0.70


def model(material="karlsruhe", igs=True, **over):
    effects = ["density", "jaumann"] + (["igs"] if igs else [])
    return VonWolffersdorff({**vw_params(material), **over}, effects=effects)


def qstate(sig, h):
    return np.concatenate([sig, h])


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def base_parts(m, sig=SIG):
    L, lam = m.base_form(sig, E0)
    return L, lam


DIR = unit([1.0, -0.4, -0.3, 0.5, 0.2, -0.1])


# ---------------------------------------------------------------------------------------------- limit cases
@pytest.mark.parametrize("material", ["karlsruhe", "karlsruhe-fine"])
def test_full_h_along_D_gives_the_base_model(material):
    """ρ = 1 and D ∥ ĥ: M:D = L:D + Λ|D| (the hypoplastic response) and ḣ = 0."""
    m = model(material)
    base = model(material, igs=False)
    h = m.params["R"] * DIR
    for k in (1.0, 3.5):
        D = k * DIR
        sd, qd = m.rates(qstate(SIG, h), E0, D)
        sd0, _ = base.rates(qstate(SIG, np.zeros(6)), E0, D)
        assert np.allclose(sd, sd0, rtol=1e-12, atol=1e-9)
        assert np.allclose(qd[6:], 0.0, atol=1e-15 * k)


def test_reversal_gives_mR_L():
    """ρ = 1, D = −ĥ|D| (180° reversal): M:D = m_R L:D; and ḣ = D."""
    m = model()
    L, _ = base_parts(m)
    D = -2.0 * DIR
    sd, qd = m.rates(qstate(SIG, m.params["R"] * DIR), E0, D)
    assert np.allclose(sd, m.params["mR"] * L @ D, rtol=1e-12)
    assert np.allclose(qd[6:], D, rtol=1e-14)


def test_neutral_change_gives_mT_L():
    """ρ = 1, D ⟂ ĥ (90° change): M:D = m_T L:D."""
    m = model()
    L, _ = base_parts(m)
    D = np.array([0.0, 0.0, 0.0, 1.0, -1.0, 0.0])
    h = m.params["R"] * unit([1.0, -0.5, -0.5, 0, 0, 0])
    sd, _ = m.rates(qstate(SIG, h), E0, D)
    assert np.allclose(sd, m.params["mT"] * L @ D, rtol=1e-12)


def test_zero_h_gives_mR_L_in_every_direction():
    m = model()
    L, _ = base_parts(m)
    rng = np.random.default_rng(3)
    for _ in range(5):
        D = rng.normal(size=6)
        sd, qd = m.rates(qstate(SIG, np.zeros(6)), E0, D)
        assert np.allclose(sd, m.params["mR"] * L @ D, rtol=1e-12)
        assert np.allclose(qd[6:], D, rtol=1e-14)
        _H, lam, _, _, piece = m.form(qstate(SIG, np.zeros(6)), E0, D)
        assert piece == 0 and np.all(lam == 0.0)


def test_interpolation_in_rho():
    """Loading along ĥ at 0 < ρ < 1, D = |D|ĥ: the terms of PHYSICS §H3 collapse to
    M:D = [ρ^χ + (1 − ρ^χ) m_R] L:D + ρ^χ Λ|D|, and ḣ = (1 − ρ^β_r) D."""
    m = model()
    L, lam = base_parts(m)
    rho = 0.6
    rc = rho ** m.params["chi"]
    D = 1.7 * DIR
    sd, qd = m.rates(qstate(SIG, rho * m.params["R"] * DIR), E0, D)
    expect = (rc + (1 - rc) * m.params["mR"]) * L @ D + rc * lam * np.linalg.norm(D)
    assert np.allclose(sd, expect, rtol=1e-12)
    assert np.allclose(qd[6:], (1 - rho ** m.params["beta_r"]) * D, rtol=1e-12)


# ---------------------------------------------------------------------------------------------- pieces
@SETTINGS
@given(h=st.lists(st.floats(-1, 1), min_size=6, max_size=6), D=st.lists(st.floats(-1, 1), min_size=6, max_size=6),
       rho=st.floats(0.0, 1.0), W=st.lists(st.floats(-1, 1), min_size=3, max_size=3))
def test_form_is_exact_on_its_piece(h, D, rho, W):
    """rates == H:D + s0 with Λ = 0 on the piece; piece 1 iff ĥ:D > 0; both pieces agree on ĥ:D = 0."""
    m = model()
    h, D, W = np.array(h), np.array(D), np.array(W)
    if np.linalg.norm(h) < 1e-3 or np.linalg.norm(D) < 1e-3:
        return
    hdir = unit(h)
    h = rho * m.params["R"] * hdir
    q = qstate(SIG, h)
    sd, qd = m.rates(q, E0, D, W)
    H, lam, s0, _metric, piece = m.form(q, E0, D, W)
    assert np.all(lam == 0.0) and np.all(np.isfinite(H))
    assert np.allclose(sd, H @ D + s0, rtol=1e-12, atol=1e-12 * np.abs(sd).max())
    nonzero = bool(np.any(h != 0.0))
    assert piece == (1 if nonzero and hdir @ D > 0.0 else 0)
    # on the switching plane ĥ:D = 0 the two pieces give the same stress rate (continuity)
    Dn = D - (hdir @ D) * hdir
    H1, _, _, _, p1 = m.form(q, E0, hdir)
    H0, _, _, _, p0 = m.form(q, E0, -hdir)
    assert (p1, p0) == ((1, 0) if nonzero else (0, 0))
    assert np.allclose(H1 @ Dn, H0 @ Dn, rtol=1e-10, atol=1e-10 * np.abs(H0).max())
    assert np.all(np.isfinite(qd))


def test_rate_independence_and_objectivity_with_h():
    m = model()
    h = 0.7 * m.params["R"] * unit([0.3, -1.0, 0.2, 0.4, 0.0, 0.6])
    D = np.array([0.5, 0.1, -0.8, 0.2, -0.3, 0.1])
    W = np.array([0.2, -0.1, 0.4])
    a_s, a_q = m.rates(qstate(SIG, h), E0, D, W)
    b_s, b_q = m.rates(qstate(SIG, h), E0, 4.0 * D, 4.0 * W)
    assert np.allclose(b_s, 4 * a_s, rtol=1e-12) and np.allclose(b_q, 4 * a_q, rtol=1e-12, atol=1e-20)
    R = mandel_rotation(random_rotation(0.4, 2.1, -1.3))
    c_s, c_q = m.rates(qstate(SIG, h), E0, D)
    r_s, r_q = m.rates(qstate(R @ SIG, R @ h), E0, R @ D)
    assert np.allclose(r_s, R @ c_s, rtol=1e-10, atol=1e-8) and np.allclose(r_q[6:], R @ c_q[6:], rtol=1e-10)


def test_h_corotates_with_spin():
    m = model()
    h = 0.5 * m.params["R"] * DIR
    w = np.array([0.3, 0.0, -0.2])
    W3 = np.array([[0, w[2], w[1]], [-w[2], 0, w[0]], [-w[1], -w[0], 0]])
    from gshlab.tensor import from_mandel, to_mandel
    Hm = from_mandel(h)
    _, qd = m.rates(qstate(SIG, h), E0, np.zeros(6), w)
    assert np.allclose(qd[6:], to_mandel(W3 @ Hm - Hm @ W3), rtol=1e-12, atol=1e-20)


# ---------------------------------------------------------------------------------------------- evolution
def test_h_saturates_at_R_and_stays_inside():
    """Monotonic straining: |h| → R along the strain direction, never beyond (ρ_h ≤ 1 kept by the evolution law)."""
    m = model()
    D = unit([1.0, -0.5, -0.5, 0, 0, 0])
    q0 = m.initial_state(SIG, E0)
    _t, q, e = strain_path(m, q0, E0, [(5e-3, D)], rtol=1e-10, atol=1e-14)
    nh = np.linalg.norm(q[:, 6:], axis=1)
    assert nh.max() <= m.params["R"] * (1 + 1e-9)
    assert nh[-1] == pytest.approx(m.params["R"], rel=1e-3)
    assert np.allclose(q[-1, 6:] / nh[-1], D, atol=1e-3)  # h aligns with the strain direction (compression +)
    # after saturation the response approaches the base model's (ρ^χ → 1 slowly: χ = 6)
    base = model(igs=False)
    sd, _ = m.rates(q[-1], e[-1], D)
    sd0, _ = base.rates(q[-1], e[-1], D)
    sd_h0, _ = m.rates(np.concatenate([q[-1, :6], np.zeros(6)]), e[-1], D)
    assert np.linalg.norm(sd - sd0) < 0.01 * np.linalg.norm(sd0) < np.linalg.norm(sd_h0 - sd0)


def _undrained_cycles(m, amplitude, cycles):
    D = np.array([1.0, -0.5, -0.5, 0, 0, 0])  # isochoric: tr D = 0 (undrained triaxial under strain control)
    segs = [(amplitude, D)] + [(2 * amplitude, -D), (2 * amplitude, D)] * cycles + [(amplitude, -D)]
    q0 = m.initial_state(np.array([100.0, 100, 100, 0, 0, 0]), E0)
    return strain_path(m, q0, E0, segs, rtol=1e-10, atol=1e-14)


def test_small_cycles_ratchet_without_igs_and_are_near_elastic_with_it():
    """Five undrained strain cycles of amplitude 5e-5 < R: without igs p drifts by tens of kPa (ratcheting,
    PHYSICS §H3), with igs it stays within a fraction of a kPa, and the loops are stiffer (m_R L)."""
    amp = 5e-5
    _t0, q0, e0 = _undrained_cycles(model(igs=False), amp, 5)
    _t1, q1, e1 = _undrained_cycles(model(igs=True), amp, 5)
    drift0 = 100.0 - q0[-1, :3].mean()
    drift1 = abs(100.0 - q1[-1, :3].mean())
    assert drift0 > 10.0
    assert drift1 < 0.05 * drift0 and drift1 < 0.5
    assert (q1[:, 0] - q1[:, 1]).max() > 3.0 * (q0[:, 0] - q0[:, 1]).max()
    assert np.allclose(e0, E0, atol=1e-14) and np.allclose(e1, E0, atol=1e-14)  # isochoric


# ---------------------------------------------------------------------------------------------- start state
def test_initial_state_with_h0():
    m = model()
    h0 = 0.5 * m.params["R"] * DIR
    q = m.initial_state(SIG, E0, h0=h0)
    assert np.allclose(q[6:], h0) and np.allclose(q[:6], SIG)
    assert np.all(m.initial_state(SIG, E0)[6:] == 0.0)
    with pytest.raises(InputError, match="exceeds R"):
        m.initial_state(SIG, E0, h0=2.0 * m.params["R"] * DIR)
    with pytest.raises(InputError, match="needs the effect igs"):
        model(igs=False).initial_state(SIG, E0, h0=h0)
    assert "rho_h" in m.extra_columns(np.atleast_2d(q), np.array([E0]))
    assert m.extra_columns(np.atleast_2d(q), np.array([E0]))["rho_h"][0] == pytest.approx(0.5)
    assert not math.isnan(m.margins(q, E0).sum())
