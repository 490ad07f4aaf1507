"""Symmetric tensors as Mandel 6-vectors, invariants, Lode angle, sign conventions (PHYSICS §0).

Mandel order: ``[11, 22, 33, sqrt2*23, sqrt2*13, sqrt2*12]``. With this scaling the dot product of two 6-vectors is
the double contraction ``A:B`` of the tensors, the Euclidean norm is ``|A|`` and a 6x6 matrix acting on 6-vectors is
the fourth-order tensor, so models can write ``L @ D`` and ``N * norm(D)`` literally.

Conventions. The engine, the CSV and the API use the geotechnical convention: stress and strain **compression
positive**, stress in kPa. Models convert at their own boundary, inside their kernels (hypoplasticity is written
tension positive, GSH's elastic strain extension positive: see their modules).
Axisymmetric tests: axial a = direction 1, radial r = directions 2 and 3.
"""
from __future__ import annotations

import math

import numpy as np

from .jit import kernel

SQRT2 = math.sqrt(2.0)
SQRT3 = math.sqrt(3.0)
SQRT6 = math.sqrt(6.0)

#: second-order identity as a Mandel vector
I6 = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])


def to_mandel(t) -> np.ndarray:
    """3x3 symmetric tensor -> Mandel 6-vector."""
    t = np.asarray(t, dtype=float)
    return np.array([t[0, 0], t[1, 1], t[2, 2], SQRT2 * t[1, 2], SQRT2 * t[0, 2], SQRT2 * t[0, 1]])


def from_mandel(v) -> np.ndarray:
    """Mandel 6-vector -> 3x3 symmetric tensor."""
    v = np.asarray(v, dtype=float)
    s = 1.0 / SQRT2
    return np.array([[v[0], s * v[5], s * v[4]], [s * v[5], v[1], s * v[3]], [s * v[4], s * v[3], v[2]]])


def diag6(a, b, c) -> np.ndarray:
    """Mandel vector of diag(a, b, c)."""
    return np.array([a, b, c, 0.0, 0.0, 0.0], dtype=float)


def axisym(axial, radial) -> np.ndarray:
    """Mandel vector of an axisymmetric tensor: axial along 1, radial along 2 and 3."""
    return diag6(axial, radial, radial)


# ---------------------------------------------------------------------------------------------- kernels
# Small helpers used inside compiled kernels. They take and return plain float64 arrays.

@kernel(inline=True)
def k_dot(a, b):
    s = 0.0
    for i in range(6):
        s += a[i] * b[i]
    return s


@kernel(inline=True)
def k_ip_m(a, b, m):
    """⟨a, b⟩_m = dev a : dev b + m tr a tr b (Mandel 6-vectors): the inner product of the metric norms |D|_m of
    the rate forms (m = 1/3 gives the Euclidean a·b; GSH's |D|_ε has m = ε)."""
    ta = a[0] + a[1] + a[2]
    tb = b[0] + b[1] + b[2]
    s = 0.0
    for i in range(6):
        s += a[i] * b[i]
    return s - ta * tb / 3.0 + m * ta * tb


@kernel(inline=True)
def k_metric_norm(D, m):
    """|D|_m = sqrt(⟨D, D⟩_m) = sqrt(dev D : dev D + m (tr D)²) (floored at 0 against round-off)."""
    return math.sqrt(max(k_ip_m(D, D, m), 0.0))


def metric_norm(D, m: float) -> float:
    """|D|_m of a Mandel 6-vector (Python convenience for :func:`k_metric_norm`)."""
    return float(k_metric_norm(np.asarray(D, dtype=float), float(m)))


@kernel(inline=True)
def k_metric_grad(D, m, n):
    """n = ∂|D|_m/∂D = (dev D + m (tr D) I)/|D|_m, and 0 at D = 0 (the kink of the norm)."""
    tr = D[0] + D[1] + D[2]
    for i in range(6):
        n[i] = D[i]
    for i in range(3):
        n[i] += (m - 1.0 / 3.0) * tr
    s = k_metric_norm(D, m)
    if s == 0.0:
        for i in range(6):
            n[i] = 0.0
    else:
        for i in range(6):
            n[i] /= s


@kernel(inline=True)
def k_spin_term(sig, w, out):
    """out = W·sig − sig·W for a skew spin W given by (w23, w13, w12) (W_ij = w_ij for i<j, −w_ij for i>j).

    This is what the Jaumann rate adds to the material time derivative: dσ/dt = σ̊ + W·σ − σ·W.
    """
    r = 1.0 / SQRT2
    s11 = sig[0]
    s22 = sig[1]
    s33 = sig[2]
    s23 = sig[3] * r
    s13 = sig[4] * r
    s12 = sig[5] * r
    w23 = w[0]
    w13 = w[1]
    w12 = w[2]
    # W = [[0, w12, w13], [-w12, 0, w23], [-w13, -w23, 0]]
    # (W S)_ij = sum_k W_ik S_kj ;  (S W)_ij = sum_k S_ik W_kj ; result is symmetric: W S - S W = W S + (W S)^T
    ws11 = w12 * s12 + w13 * s13
    ws22 = -w12 * s12 + w23 * s23
    ws33 = -w13 * s13 - w23 * s23
    ws12 = w12 * s22 + w13 * s23
    ws21 = -w12 * s11 + w23 * s13
    ws13 = w12 * s23 + w13 * s33
    ws31 = -w13 * s11 - w23 * s12
    ws23 = -w12 * s13 + w23 * s33
    ws32 = -w13 * s12 - w23 * s22
    out[0] = 2.0 * ws11
    out[1] = 2.0 * ws22
    out[2] = 2.0 * ws33
    out[3] = SQRT2 * (ws23 + ws32)
    out[4] = SQRT2 * (ws13 + ws31)
    out[5] = SQRT2 * (ws12 + ws21)


# ---------------------------------------------------------------------------------------------- invariants
def dev_of(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    out = v.copy()
    m = (v[..., 0] + v[..., 1] + v[..., 2]) / 3.0
    for i in range(3):
        out[..., i] -= m
    return out


def sigma_s_of(sig) -> np.ndarray:
    """σ_s = |dev σ| (PHYSICS §0); q = sqrt(3/2) σ_s in triaxial states."""
    return np.linalg.norm(dev_of(sig), axis=-1)


def deviatoric_state(p, ratio_s, lode_deg) -> np.ndarray:
    """Principal stress state (Mandel, compression positive) with mean stress p, σ_s = ratio_s·p, Lode angle θ.

    θ = 0° puts the major principal stress along direction 1 (triaxial compression), θ = 60° is triaxial extension.
    """
    th = math.radians(lode_deg)
    s = ratio_s * p
    # unit deviator with Lode angle th: sqrt(2/3) * (cos th, cos(th - 120°), cos(th + 120°))
    d = math.sqrt(2.0 / 3.0) * np.array([math.cos(th), math.cos(th - 2 * math.pi / 3), math.cos(th + 2 * math.pi / 3)])
    return diag6(*(p + s * d))


def principal_values(sig) -> np.ndarray:
    """Principal values of a Mandel stress, largest first."""
    return np.sort(np.linalg.eigvalsh(from_mandel(sig)))[::-1]


def mohr_coulomb_deg(sig) -> float:
    """Mohr–Coulomb angle of a (compression-positive) stress state, sin φ = (σ1 − σ3)/(σ1 + σ3) (PHYSICS §0); 90 if
    it holds tension."""
    s1, _, s3 = principal_values(sig)
    return 90.0 if s3 <= 0.0 else math.degrees(math.asin(min(1.0, (s1 - s3) / (s1 + s3))))


#: the tensor components of the CSV's full-tensor columns, in Mandel order
TENSOR_COMPONENTS = ("11", "22", "33", "23", "13", "12")


def tensor_columns(sig, eps) -> dict:
    """The full tensors as CSV columns ``sig_11 … sig_12, eps_11 … eps_12`` (tensor shear components, not the Mandel
    √2-scaled ones; compression positive, kPa) from Mandel arrays of shape (n, 6)."""
    sig = np.atleast_2d(np.asarray(sig, dtype=float))
    eps = np.atleast_2d(np.asarray(eps, dtype=float))
    out = {}
    for name, x in (("sig", sig), ("eps", eps)):
        for k, ij in enumerate(TENSOR_COMPONENTS):
            out[f"{name}_{ij}"] = x[:, k] if k < 3 else x[:, k] / SQRT2
    return out


def axisym_columns(sig, eps) -> dict:
    """The SPEC columns of axisymmetric tests from Mandel stress and strain arrays of shape (n, 6)."""
    sig = np.atleast_2d(np.asarray(sig, dtype=float))
    eps = np.atleast_2d(np.asarray(eps, dtype=float))
    sig_a = sig[:, 0]
    sig_r = 0.5 * (sig[:, 1] + sig[:, 2])
    eps_a = eps[:, 0]
    eps_r = 0.5 * (eps[:, 1] + eps[:, 2])
    p = (sig[:, 0] + sig[:, 1] + sig[:, 2]) / 3.0
    q = sig_a - sig_r
    eta = np.divide(q, p, out=np.zeros_like(q), where=np.abs(p) > 0.0)  # 0 where p is 0 (or not a number)
    return {
        "eps_a": eps_a,
        "eps_r": eps_r,
        "eps_v": eps[:, 0] + eps[:, 1] + eps[:, 2],
        "eps_q": 2.0 * (eps_a - eps_r) / 3.0,
        "sig_a": sig_a,
        "sig_r": sig_r,
        "p": p,
        "q": q,
        "eta": eta,
    }

