"""`gshlab rates` (issue #24 item 2): GSH's stationary-T_g rate form H:D + Λ|D|_ε beside hypoplasticity's L:D + N|D|.

The operators are recomputed here without gshlab's model code: GSH's H = −(1−α)² M(u) and Λ = −(1−α) c M(u):(λu⁰ +
λ1 (tr u) I) from PHYSICS §G2's stiffness formula and §G3's inversion, vw's L and N by probing the literal
tension-positive §H2 equation of tests/_hypo_reference.py (N = −N_lit in gshlab's compression-positive convention).
"""
from __future__ import annotations

import json
import math
from io import StringIO

import numpy as np
import pandas as pd
import pytest
from _hypo_reference import vw_rate_tensor

import gshlab
from gshlab.materials import get_material

SEED_EFFECTS = "elasticity,relaxation,tg_stationary"  # GSH without density and convective terms; vw without f_e, f_d
V = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
R2 = math.sqrt(2.0)


def mandel(T) -> np.ndarray:
    return np.array([T[0, 0], T[1, 1], T[2, 2], R2 * T[1, 2], R2 * T[0, 2], R2 * T[0, 1]])


def tensor(m) -> np.ndarray:
    return np.array([[m[0], m[5] / R2, m[4] / R2], [m[5] / R2, m[1], m[3] / R2], [m[4] / R2, m[3] / R2, m[2]]])


def gsh_form(material: str, sig_a: float, sig_r: float, e: float):
    """(H, Λ, ε) of GSH at the axisymmetric stress, from §G3's inversion and §G2's M in Mandel form:
    M = A√Δ [(u_s²/(4Δ²) + 4/3 − 3B/(2A)) v⊗v − 2·1 + (u⊗v + v⊗u)/Δ], u the full elastic strain."""
    k = dict(get_material(material).params["gsh"])
    A = 1000.0 * k["A0"] * (2.17 - e) ** 2 / (1.3736 * (1.0 + e))
    B, a = k["xi"] * A, 1.0 - k["alpha"]
    pi = np.array([sig_a, sig_r, sig_r, 0.0, 0.0, 0.0]) / a
    P = pi[:3].mean()
    dev = pi - P * V
    s = np.linalg.norm(dev)
    xs = 0.5 * (1.0 + math.sqrt(1.0 - (B / (2.0 * A)) * (s / P) ** 2))
    mu = A * (xs * P / B) ** (1.0 / 3.0)
    delta = mu ** 2 / A ** 2
    u0 = -dev / (2.0 * mu)
    u = u0 - delta / 3.0 * V
    us = np.linalg.norm(u0)
    M = A * math.sqrt(delta) * ((us ** 2 / (4 * delta ** 2) + 4.0 / 3.0 - 1.5 * B / A) * np.outer(V, V)
                                - 2.0 * np.eye(6) + (np.outer(u, V) + np.outer(V, u)) / delta)
    r = k["lam"] * u0 + k["lam1"] * u[:3].sum() * V
    return -a * a * M, -a * k["c"] * (M @ r), k["epsilon"]


def vw_form(material: str, sig_a: float, sig_r: float, e: float):
    """(L, N) of vw in gshlab's convention from the literal §H2 equation (tension positive, f_e = f_d = 1):
    L:D = (T̊(D) − T̊(−D))/2, N_lit = (T̊(D) + T̊(−D))/(2|D|), σ = −T, D_gshlab = −D."""
    par = dict(get_material(material).params["vw"])
    par["hs"] = 1000.0 * par["hs"]
    T = -np.diag([sig_a, sig_r, sig_r])
    L = np.zeros((6, 6))
    for j in range(6):
        D = np.zeros(6)
        D[j] = 1.0
        Dt = tensor(D)
        plus, minus = vw_rate_tensor(T, e, Dt, par, density=False), vw_rate_tensor(T, e, -Dt, par, density=False)
        L[:, j] = mandel(0.5 * (plus - minus))
    Dt = tensor(np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    n_lit = 0.5 * (vw_rate_tensor(T, e, Dt, par, density=False) + vw_rate_tensor(T, e, -Dt, par, density=False))
    return L, -mandel(n_lit)


def angle(a, b) -> float:
    a, b = np.ravel(a), np.ravel(b)
    return math.degrees(math.acos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1.0, 1.0)))


def norm_eps(x, eps) -> float:
    tr = x[:3].sum()
    return math.sqrt(np.sum((x - tr / 3.0 * V) ** 2) + eps * tr ** 2)


# ---------------------------------------------------------------------------------------------- acceptance
def test_acceptance_rates_csv_runs_and_gsh_residuals_are_tiny(cli):
    code, out, err = cli("rates", "--model", "gsh,vw", "--material", "karlsruhe", "--csv", "-")
    assert code == 0, err
    df = pd.read_csv(StringIO(out))
    assert len(df) == 7 and set(df.model) == {"gsh"} and set(df.partner) == {"vw"}
    assert np.isfinite(df.select_dtypes("number").to_numpy()).all()
    assert "homogeneity" in " ".join(df.columns) and "decomposition" in " ".join(df.columns)
    assert df.residual_homogeneity.max() <= 1e-8 and df.residual_decomposition.max() <= 1e-8
    assert "Error" not in err


def test_operators_against_the_formulas_written_out_here():
    """Every measure at three states, against H, Λ, L, N built in this file."""
    states = [(100.0, 100.0), (200.0, 100.0), (100.0, 150.0)]
    df = gshlab.rates(model="gsh,vw", material="karlsruhe", sigma0=[x for st in states for x in st], e0=0.7,
                      effects=SEED_EFFECTS, samples=4)
    P = np.eye(6) - np.outer(V, V) / 3.0
    for (sa, sr), row in zip(states, df.itertuples()):
        assert (row.sig_a, row.sig_r) == (sa, sr)
        H, lam, eps = gsh_form("karlsruhe", sa, sr, 0.7)
        L, N = vw_form("karlsruhe", sa, sr, 0.7)
        assert row.angle_H_L_deg == pytest.approx(angle(H, L), abs=1e-6)
        assert row.ratio_H_L == pytest.approx(np.linalg.norm(H) / np.linalg.norm(L), rel=1e-8)
        assert row.ratio_H_L_bulk == pytest.approx((V @ H @ V) / (V @ L @ V), rel=1e-8)
        assert row.angle_H_L_shear_deg == pytest.approx(angle(P @ H @ P, P @ L @ P), abs=1e-5)
        assert row.ratio_H_L_shear == pytest.approx(np.linalg.norm(P @ H @ P) / np.linalg.norm(P @ L @ P), rel=1e-8)
        assert row.angle_Lambda_N_deg == pytest.approx(angle(lam, N), abs=1e-5)
        assert row.ratio_Lambda_N == pytest.approx(np.linalg.norm(lam) / np.linalg.norm(N), rel=1e-8)
        assert row.ratio_Lambda_N_bulk == pytest.approx(lam[:3].sum() / N[:3].sum(), rel=1e-8)
        assert row.Lambda_shear_share == pytest.approx(np.linalg.norm(P @ lam) / np.linalg.norm(lam), abs=1e-9)
        assert row.norm_Hinv_Lambda == pytest.approx(norm_eps(np.linalg.solve(H, lam), eps), rel=1e-8)
        assert row.norm_Linv_N == pytest.approx(np.linalg.norm(np.linalg.solve(L, N)), rel=1e-8)
        assert row.stiffness == pytest.approx(np.linalg.norm(H), rel=1e-9)
    iso = df.iloc[0]
    assert iso.angle_Lambda_N_deg < 1e-6 and iso.Lambda_shear_share < 1e-12 and iso.N_shear_share < 1e-12
    # the measurements, with this file's operators: about 10× apart in stiffness, a few degrees in angle
    assert 5.0 < df.ratio_H_L.min() and df.ratio_H_L.max() < 15.0 and df.angle_H_L_deg.max() < 12.0


def test_the_residuals_can_fail():
    """The decomposition residual sees a stress rate that is not H:D + Λ|D|_ε (a term quadratic in D added to the
    kinetics), the homogeneity residual one that is not of degree 1 (a T_g that does not scale with |D|)."""
    from gshlab.tests_lab.common import build_model
    from gshlab.tests_lab.rates import gsh_residuals
    from gshlab.tensor import axisym

    m = build_model("gsh", "karlsruhe", effects=SEED_EFFECTS.split(","))
    q = m.initial_state(axisym(150.0, 100.0), 0.7)
    D = np.random.default_rng(3).normal(size=(5, 6))
    D /= np.linalg.norm(D, axis=1)[:, None]
    good = gsh_residuals(m, q, 0.7, D)
    assert max(good.values()) < 1e-10

    class Quadratic:  # u̇ gains 1e-3 |D| D: still homogeneous of degree 2, so not H:D + Λ|D|
        def __init__(self, model, power):
            self.model, self.power = model, power

        def rates(self, q, e, D):
            sd, qd = self.model.rates(q, e, D)
            qd = qd.copy()
            qd[:6] += 1e-3 * np.linalg.norm(D) ** self.power * D / max(np.linalg.norm(D), 1e-300)
            return sd, qd

        def __getattr__(self, name):
            return getattr(self.model, name)

    bad = gsh_residuals(Quadratic(m, 2.0), q, 0.7, D)
    assert bad["residual_decomposition"] > 1e-5 and bad["residual_homogeneity"] > 1e-3


def test_default_states_left_out_are_said_and_given_ones_are_refused(cli, tmp_path):
    """At e = 0.93 vw's e_i(p) bound excludes the denser default states: the JSON names them with the reason and the
    rest run; the same state named with --p0 is bad input."""
    code, out, err = cli("rates", "--material", "karlsruhe", "--e0", "0.93", "--json", tmp_path / "r.json",
                         "--csv", tmp_path / "r.csv")
    assert code == 0, err
    meta = json.loads((tmp_path / "r.json").read_text())
    gone = meta["states_left_out"]
    assert gone and all("e_i" in s["reason"] for s in gone)
    assert len(pd.read_csv(tmp_path / "r.csv")) == 7 - len(gone) == len(meta["states"])
    assert "left out: σ_a = 400" in out
    assert set(meta["operators"]) == {"gsh", "vw"} and len(meta["operators"]["vw"][0]["H"]) == 6
    code, out, err = cli("rates", "--material", "karlsruhe", "--e0", "0.93", "--p0", "400")
    assert code == 2 and err.startswith("Error:") and "e_i" in err


def test_several_partners_states_and_void_ratios_and_the_figure(cli, tmp_path):
    code, out, err = cli("rates", "--model", "gsh,vw,kolymbas", "--material", "karlsruhe", "--p0", "100",
                         "--sigma0", "150,100,200,100", "--e0", "0.65,0.75", "--samples", "3", "--plot",
                         tmp_path / "r.png", "--csv", tmp_path / "r.csv", "--json", tmp_path / "r.json")
    assert code == 0, err
    df = pd.read_csv(tmp_path / "r.csv")
    assert len(df) == 3 * 2 * 2 and set(df.partner) == {"vw", "kolymbas"}
    assert list(df.sig_a[::2]) == [100.0, 100.0, 150.0, 150.0, 200.0, 200.0]  # --p0, then --sigma0; each at every e
    assert list(df.e[::2]) == [0.65, 0.75] * 3 and list(df.partner[:2]) == ["vw", "kolymbas"]
    meta = json.loads((tmp_path / "r.json").read_text())
    assert meta["pairs"] == [["gsh", "vw"], ["gsh", "kolymbas"]] and len(meta["states"]) == 6
    assert set(meta["units"]) >= set(df.columns)
    assert (tmp_path / "r.png").stat().st_size > 20_000


@pytest.mark.parametrize("args", [
    ("--model", "gsh"), ("--model", "vw,kolymbas"), ("--model", "gsh,vw+igs"), ("--effects", "all"),
    ("--sigma0", "150"), ("--sigma0", "10,1000"), ("--sigma0", "100,x"), ("--p0", "0"), ("--p0", "-1"),
    ("--p0", "nan"), ("--p0", "1e9"), ("--p0", "100", "--sigma0", "100,100"), ("--e0", "0"), ("--e0", "abc"),
    ("--e0", "0.7,0.7"), ("--e0", "0.2"), ("--samples", "0"), ("--samples", "1.5"), ("--seed", "-1"),
    ("--directions", "3"), ("--igs",), ("--p0", ",".join(str(10 + k) for k in range(201)))])
def test_bad_rates_options_are_one_error_line(cli, args):
    code, out, err = cli("rates", *args)
    assert code == 2 and err.startswith("Error:") and len(err.strip().splitlines()) == 1, err
