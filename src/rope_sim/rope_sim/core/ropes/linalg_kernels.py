"""Small banded solves for the rope kernels, as loops (LAPACK's algorithms, one right-hand side).

The rope's systems are tridiagonal or 7-banded and have a few to a few hundred unknowns: at
that size calling LAPACK through scipy costs more than the solve itself, and a kernel cannot
call it anyway. Each routine follows the LAPACK routine it replaces step by step, so it fails
where LAPACK does (a non-positive pivot, a zero pivot) and the callers keep their fallbacks.
"""
from __future__ import annotations

import math

from ..jit import kernel


@kernel
def spd_tridiag_solve(d, e, b, x):
    """Solve the symmetric positive definite tridiagonal system (diagonal ``d``, off-diagonal
    ``e``) for ``b`` into ``x``: LDLᵀ as LAPACK ``dptsv`` (``dpttrf`` + ``dpttrs``). ``d``, ``e``
    are overwritten by the factors. Returns LAPACK's info: 0, or k > 0 when pivot k is not
    positive (``x`` is then undefined)."""
    n = d.shape[0]
    for i in range(n - 1):
        if d[i] <= 0.0:
            return i + 1
        ei = e[i]
        e[i] = ei / d[i]
        d[i + 1] = d[i + 1] - e[i] * ei
    if d[n - 1] <= 0.0:
        return n
    x[0] = b[0]
    for i in range(1, n):
        x[i] = b[i] - x[i - 1] * e[i - 1]
    x[n - 1] = x[n - 1] / d[n - 1]
    for i in range(n - 2, -1, -1):
        x[i] = x[i] / d[i] - x[i + 1] * e[i]
    return 0


@kernel
def tridiag_solve(dl, d, du, b):
    """Solve a general tridiagonal system in place (``b`` becomes the solution): Gaussian
    elimination with partial pivoting as LAPACK ``dgtsv`` (sub-diagonal ``dl``, diagonal ``d``,
    super-diagonal ``du``, all overwritten). Returns info: 0, or k > 0 when pivot k is zero."""
    n = d.shape[0]
    for i in range(n - 1):
        if abs(d[i]) >= abs(dl[i]):  # no row interchange
            if d[i] == 0.0:
                return i + 1
            fact = dl[i] / d[i]
            d[i + 1] = d[i + 1] - fact * du[i]
            b[i + 1] = b[i + 1] - fact * b[i]
            dl[i] = 0.0
        else:  # interchange rows i and i + 1; dl[i] then holds the second super-diagonal
            fact = d[i] / dl[i]
            d[i] = dl[i]
            temp = d[i + 1]
            d[i + 1] = du[i] - fact * temp
            if i < n - 2:
                dl[i] = du[i + 1]
                du[i + 1] = -fact * dl[i]
            du[i] = temp
            temp = b[i]
            b[i] = b[i + 1]
            b[i + 1] = temp - fact * b[i + 1]
    if d[n - 1] == 0.0:
        return n
    b[n - 1] = b[n - 1] / d[n - 1]
    if n > 1:
        b[n - 2] = (b[n - 2] - du[n - 2] * b[n - 1]) / d[n - 2]
    for i in range(n - 3, -1, -1):
        b[i] = (b[i] - du[i] * b[i + 1] - dl[i] * b[i + 2]) / d[i]
    return 0


@kernel
def band_cholesky_solve(ab, b):
    """Solve A x = b in place for a symmetric positive definite band matrix in LAPACK's lower
    band storage (``ab[i - j, j] = A[i, j]``, ``ab.shape[0] - 1`` sub-diagonals): ``dpbsv``
    (unblocked ``dpbtf2`` Cholesky, then the two triangular solves). ``ab`` is overwritten by
    the factor. Returns info: 0, or k > 0 when the leading minor k is not positive definite."""
    kd = ab.shape[0] - 1
    n = ab.shape[1]
    for j in range(n):
        ajj = ab[0, j]
        if ajj <= 0.0 or ajj != ajj:
            return j + 1
        ajj = math.sqrt(ajj)
        ab[0, j] = ajj
        kn = min(kd, n - 1 - j)
        inv = 1.0 / ajj
        for r in range(1, kn + 1):
            ab[r, j] = ab[r, j] * inv
        for c in range(kn):  # the trailing block minus x·xᵀ, x = ab[1:kn+1, j]
            xc = ab[1 + c, j]
            for r in range(c, kn):
                ab[r - c, j + 1 + c] -= ab[1 + r, j] * xc
    for j in range(n):  # L y = b
        b[j] = b[j] / ab[0, j]
        for r in range(1, min(kd, n - 1 - j) + 1):
            b[j + r] -= ab[r, j] * b[j]
    for j in range(n - 1, -1, -1):  # Lᵀ x = y
        s = b[j]
        for r in range(1, min(kd, n - 1 - j) + 1):
            s -= ab[r, j] * b[j + r]
        b[j] = s / ab[0, j]
    return 0


@kernel
def max_abs(a, start, stop, step):
    """max |a[start:stop:step]|, NaN if any element is NaN (as numpy's max)."""
    m = 0.0
    for i in range(start, stop, step):
        v = abs(a[i])
        if v != v:
            return v
        if v > m:
            m = v
    return m
