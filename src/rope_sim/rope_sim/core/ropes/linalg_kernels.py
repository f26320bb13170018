"""Small banded solves for the rope kernels, as loops (LAPACK's algorithms, one right-hand side).

The rope's systems are tridiagonal or 7-banded and have a few to a few hundred unknowns: at
that size calling LAPACK through scipy costs more than the solve itself, and a kernel cannot
call it anyway. Each routine follows a LAPACK routine's algorithm step by step (the band solve:
``dptsv``'s LDLᵀ on a band, where ``dpbsv`` would take a Cholesky), so it fails where LAPACK does
(a non-positive pivot, a zero pivot) and the callers keep their fallbacks.
"""
from __future__ import annotations


from ..jit import kernel


@kernel
def spd_tridiag_solve(d, e, b, x):
    """Solve the symmetric positive definite tridiagonal system (diagonal ``d``, off-diagonal
    ``e``) for ``b`` into ``x``: LDLᵀ as LAPACK ``dptsv`` (``dpttrf`` + ``dpttrs``), the forward
    substitution in the factorization's loop. ``d``, ``e`` are overwritten by the factors (``d``
    by the pivots' reciprocals: the back substitution multiplies, so the only division left on
    the loop's critical path is the pivot's). Returns LAPACK's info: 0, or k > 0 when pivot k is
    not positive (``x`` is then undefined)."""
    n = d.shape[0]
    x[0] = b[0]
    for i in range(n - 1):
        di = d[i]
        if di <= 0.0:
            return i + 1
        inv = 1.0 / di
        ei = e[i]
        li = ei * inv
        d[i], e[i] = inv, li
        d[i + 1] = d[i + 1] - li * ei
        x[i + 1] = b[i + 1] - x[i] * li
    if d[n - 1] <= 0.0:
        return n
    x[n - 1] = x[n - 1] / d[n - 1]
    for i in range(n - 2, -1, -1):
        x[i] = x[i] * d[i] - x[i + 1] * e[i]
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
def band_ldl_solve(ab, b):
    """Solve A x = b in place for a symmetric positive definite band matrix in LAPACK's lower
    band storage (``ab[i - j, j] = A[i, j]``, ``ab.shape[0] - 1`` sub-diagonals): A = L·D·Lᵀ
    (the band form of ``dptsv``'s LDLᵀ), then the two triangular solves. ``ab`` is overwritten
    by the factors (D's reciprocals on the diagonal row, L's unit-diagonal columns below).
    Returns info: 0, or k > 0 when pivot k is not positive (or NaN): where ``dpbsv``'s Cholesky
    stops too, its pivot being the square root of this one. No square roots, and one division a
    pivot: the factorization's critical path (one pivot to the next) is a division, a product
    and a difference, a third less time than the Cholesky's at a few hundred unknowns; three
    sub-diagonals (full Newton's) unrolled."""
    kd = ab.shape[0] - 1
    n = ab.shape[1]
    for j in range(n):
        dj = ab[0, j]
        if dj <= 0.0 or dj != dj:
            return j + 1
        inv = 1.0 / dj
        ab[0, j] = inv
        if kd == 3 and j + 3 < n:
            a1, a2, a3 = ab[1, j], ab[2, j], ab[3, j]
            l1, l2, l3 = a1 * inv, a2 * inv, a3 * inv
            ab[0, j + 1] -= a1 * l1
            ab[1, j + 1] -= a2 * l1
            ab[2, j + 1] -= a3 * l1
            ab[0, j + 2] -= a2 * l2
            ab[1, j + 2] -= a3 * l2
            ab[0, j + 3] -= a3 * l3
            ab[1, j], ab[2, j], ab[3, j] = l1, l2, l3
            continue
        kn = min(kd, n - 1 - j)
        for c in range(kn):  # the trailing block minus a·lᵀ (a the column below the pivot, l = a / d)
            lc = ab[1 + c, j] * inv
            for r in range(c, kn):
                ab[r - c, j + 1 + c] -= ab[1 + r, j] * lc
        for r in range(1, kn + 1):
            ab[r, j] = ab[r, j] * inv
    for j in range(n):  # L y = b
        bj = b[j]
        for r in range(1, min(kd, n - 1 - j) + 1):
            b[j + r] -= ab[r, j] * bj
    for j in range(n):  # D z = y
        b[j] = b[j] * ab[0, j]
    for j in range(n - 1, -1, -1):  # Lᵀ x = z
        s = b[j]
        for r in range(min(kd, n - 1 - j), 0, -1):
            s -= ab[r, j] * b[j + r]
        b[j] = s
    return 0


@kernel
def copy_into(dst, src):
    """``dst[:] = src`` for 1-D arrays of one length (unchecked: the kernels run without bounds
    checks), as a loop: numba's slice assignment compiles its broadcasting and its error messages,
    seconds of a first start for each process that compiles it."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@kernel
def array_max(a):
    """``a.max()`` of a non-empty 1-D array (unchecked), NaN if any element is NaN (numba's own takes
    most of a second to compile)."""
    m = a[0]
    for i in range(a.shape[0]):
        v = a[i]
        if v != v:
            return v
        if v > m:
            m = v
    return m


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
