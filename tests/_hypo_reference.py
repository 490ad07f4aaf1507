"""Independent reference computations for the hypoplastic tests (test code, not part of the package).

* ``vw_rate_tensor`` / ``kolymbas_rate_tensor``: PHYSICS §H1/§H2 written literally with 3×3 tensors in the native
  tension-positive convention (no Mandel vectors, no shared code with the kernels).
* ``strain_path``: integrate a model under pure strain control, D(t) piecewise constant (scipy solve_ivp).
* ``drained_triaxial``: the tiny mixed problem σ_r = const solved in closed form with the model's rate form
  (D = [d_a, x2, x3], x = α − s β, s = |D|, a quadratic in s), integrated with solve_ivp at tight tolerance. This is
  the "own reference computation" until the engine exists.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp


def vw_rate_tensor(T, e, D, par, density=True, fd=None, fe=None):
    """T̊ of von Wolffersdorff (PHYSICS §H2), tension positive; par with phi_c [deg], hs [kPa]. ``fd``, ``fe`` given
    replace the pycnotropy factors (the edge e = e_d is tested with f_d = 0; f_d itself is real only for e ≥ e_d)."""
    trT = np.trace(T)
    Th = T / trT
    Ts = Th - np.eye(3) / 3.0
    sphi = math.sin(math.radians(par["phi_c"]))
    a = math.sqrt(3.0) * (3.0 - sphi) / (2.0 * math.sqrt(2.0) * sphi)
    tpsi = math.sqrt(3.0) * np.linalg.norm(Ts)
    c3 = -math.sqrt(6.0) * np.trace(Ts @ Ts @ Ts) / np.sum(Ts * Ts) ** 1.5 if tpsi > 1e-12 else -1.0
    F = math.sqrt(tpsi ** 2 / 8.0 + (2.0 - tpsi ** 2) / (2.0 + math.sqrt(2.0) * tpsi * c3)) - tpsi / (2 * math.sqrt(2))
    hs, n = par["hs"], par["n"]
    x = math.exp(-((-trT / hs) ** n))
    ei, ec, ed = par["ei0"] * x, par["ec0"] * x, par["ed0"] * x
    if fd is None:
        if density and e < ed:
            raise ValueError(f"f_d is not real below e_d: e = {e!r} < e_d = {ed!r}")
        fd = ((e - ed) / (ec - ed)) ** par["alpha"] if density else 1.0
    if fe is None:
        fe = (ec / e) ** par["beta"] if density else 1.0
    fb = (hs / n) * ((1 + ei) / ei) * (par["ei0"] / par["ec0"]) ** par["beta"] * (-trT / hs) ** (1 - n) / (
        3 + a * a - math.sqrt(3) * a * ((par["ei0"] - par["ed0"]) / (par["ec0"] - par["ed0"])) ** par["alpha"])
    nD = np.linalg.norm(D)
    return fb * fe / np.sum(Th * Th) * (F * F * D + a * a * Th * np.sum(Th * D) + fd * a * F * (Th + Ts) * nD)


def kolymbas_rate_tensor(T, D, C):
    """T̊ of the four-constant equation (PHYSICS §H1), tension positive."""
    trT = np.trace(T)
    Ts = T - trT * np.eye(3) / 3.0
    return (C["C1"] * trT * D + C["C2"] * np.sum(T * D) / trT * T
            + (C["C3"] * T @ T + C["C4"] * Ts @ Ts) / trT * np.linalg.norm(D))


def mandel_rotation(Q):
    """6×6 R with to_mandel(Q A Qᵀ) = R @ to_mandel(A) for symmetric A."""
    from gshlab.tensor import from_mandel, to_mandel
    R = np.zeros((6, 6))
    for j in range(6):
        ej = np.zeros(6)
        ej[j] = 1.0
        R[:, j] = to_mandel(Q @ from_mandel(ej) @ Q.T)
    return R


def random_rotation(a, b, c):
    """Rotation from three angles (z-y-z Euler)."""
    def rz(t):
        return np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])

    def ry(t):
        return np.array([[math.cos(t), 0, math.sin(t)], [0, 1, 0], [-math.sin(t), 0, math.cos(t)]])
    return rz(a) @ ry(b) @ rz(c)


def strain_path(model, q0, e0, segments, rtol=1e-10, atol=1e-12, max_step=np.inf):
    """Integrate (q, e) under pure strain control. segments: list of (duration, D) with D compression positive.

    Returns (t, q, e) stacked over all segments (segment ends are kinks of the |D| term, so each is its own solve).
    """
    nq = model.nq
    y = np.concatenate([np.asarray(q0, float), [e0]])
    ts, ys = [np.array([0.0])], [y[None, :]]
    t0 = 0.0
    for dur, D in segments:
        D = np.asarray(D, float)
        trD = D[:3].sum()

        def rhs(t, y, D=D, trD=trD):
            _, qd = model.rates(y[:nq], y[nq], D)
            return np.concatenate([qd, [-(1.0 + y[nq]) * trD]])

        sol = solve_ivp(rhs, (t0, t0 + dur), y, method="DOP853", rtol=rtol, atol=atol, max_step=max_step)
        assert sol.success, sol.message
        y = sol.y[:, -1]
        ts.append(sol.t[1:])
        ys.append(sol.y[:, 1:].T)
        t0 += dur
    Y = np.vstack(ys)
    return np.concatenate(ts), Y[:, :nq], Y[:, nq]


def _mdot(u, v, m):
    """⟨u, v⟩_m = dev u : dev v + m tr u tr v for principal-component vectors."""
    tu, tv = u.sum(), v.sum()
    return u @ v - tu * tv / 3.0 + m * tu * tv


def triaxial_D(model, q, e, d_a=1.0):
    """Strain rate of a drained triaxial step: D = [d_a, x2, x3, 0, 0, 0] with σ̇_22 = σ̇_33 = 0 (closed form)."""
    D0 = np.array([d_a, -0.3 * d_a, -0.3 * d_a, 0, 0, 0])
    for _ in range(6):
        H, lam, s0, m, piece = model.form(q, e, D0)
        r = [1, 2]
        Hrr = H[np.ix_(r, r)]
        alpha = -np.linalg.solve(Hrr, H[r, 0] * d_a + s0[r])
        beta = np.linalg.solve(Hrr, lam[r])
        # |D|_m² with D = (d_a, x2, x3) = A0 − s B0 is a quadratic in s
        A0 = np.array([d_a, *alpha])
        B0 = np.array([0.0, *beta])
        aa, ab, bb = _mdot(A0, A0, m), _mdot(A0, B0, m), _mdot(B0, B0, m)
        s = (-ab + math.sqrt(ab * ab + (1.0 - bb) * aa)) / (1.0 - bb)
        x = alpha - s * beta
        D = np.array([d_a, x[0], x[1], 0.0, 0.0, 0.0])
        if model.form(q, e, D)[4] == piece:
            return D
        D0 = D
    raise RuntimeError("no consistent piece")


def drained_triaxial(model, q0, e0, eps_a, rtol=1e-10, atol=1e-10, events=None):
    """Drained triaxial compression (σ_r constant) to axial strain eps_a; t = ε_a. Returns the solve_ivp solution
    with y = [q (nq), e] and dense output."""
    nq = model.nq

    def rhs(t, y):
        D = triaxial_D(model, y[:nq], y[nq])
        _, qd = model.rates(y[:nq], y[nq], D)
        return np.concatenate([qd, [-(1.0 + y[nq]) * D[:3].sum()]])

    y0 = np.concatenate([np.asarray(q0, float), [e0]])
    sol = solve_ivp(rhs, (0.0, eps_a), y0, method="DOP853", rtol=rtol, atol=atol, dense_output=True, events=events)
    assert sol.success, sol.message
    sol.rhs = rhs
    return sol
