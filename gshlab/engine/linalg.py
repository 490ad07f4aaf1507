"""Dense 6x6 solves for the mixed-control kernel: LU with partial pivoting and an explicit singularity verdict.

A hand-written elimination keeps the compiled kernels free of LAPACK calls and exceptions, and gives one
singularity test (smallest pivot against the largest entry) that behaves identically with and without numba.
"""
from __future__ import annotations

import math

import numpy as np

from ..jit import kernel

#: a pivot below this fraction of the largest matrix entry counts as singular
SINGULAR_PIVOT = 1e-13


def _quotient_interpreted(a, b):
    """:func:`quotient` on numpy's scalars: complex ones as Python's complex numbers, which divide as numba's do
    (CPython's algorithm, _Py_c_quot); numpy's complex128 divide by Smith's, whose quotient differs in the last bit
    in about 4 cases of 10 — enough to make radau5's complex Newton system, interpreted, leave the compiled path."""
    if isinstance(a, (complex, np.complexfloating)) or isinstance(b, (complex, np.complexfloating)):
        return complex(a) / complex(b)
    return a / b


@kernel(inline=True, interpreted=_quotient_interpreted)
def quotient(a, b):
    """a / b, real or complex: the same bits compiled and interpreted (every complex division of the kernels goes
    through it)."""
    return a / b


@kernel(inline=True)
def lu_factor6(A, LU, piv):
    """Factor A (n x n) into LU in place of LU with row pivots piv. Returns the smallest |pivot| / max|A|
    (0 for an exactly singular or all-zero matrix)."""
    n = A.shape[0]
    amax = 0.0
    for i in range(n):
        for j in range(n):
            LU[i, j] = A[i, j]
            v = abs(A[i, j])
            if v > amax:
                amax = v
    if amax == 0.0 or not math.isfinite(amax):
        for i in range(n):
            piv[i] = i
        return 0.0
    pmin = math.inf
    for k in range(n):
        p = k
        big = abs(LU[k, k])
        for i in range(k + 1, n):
            v = abs(LU[i, k])
            if v > big:
                big = v
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                t = LU[k, j]
                LU[k, j] = LU[p, j]
                LU[p, j] = t
        if big < pmin:
            pmin = big
        if big == 0.0:
            return 0.0
        inv = quotient(1.0, LU[k, k])
        for i in range(k + 1, n):
            f = LU[i, k] * inv
            LU[i, k] = f
            if f != 0.0:
                for j in range(k + 1, n):
                    LU[i, j] -= f * LU[k, j]
    return pmin / amax


@kernel(inline=True)
def lu_solve6(LU, piv, b, x):
    """Solve with a factorisation from lu_factor6: x = A⁻¹ b (b is not modified)."""
    n = LU.shape[0]
    for i in range(n):
        x[i] = b[i]
    for k in range(n):
        p = piv[k]
        if p != k:
            t = x[k]
            x[k] = x[p]
            x[p] = t
    for i in range(n):
        s = x[i]
        for j in range(i):
            s -= LU[i, j] * x[j]
        x[i] = s
    for i in range(n - 1, -1, -1):
        s = x[i]
        for j in range(i + 1, n):
            s -= LU[i, j] * x[j]
        x[i] = quotient(s, LU[i, i])

