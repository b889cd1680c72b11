"""Small dense linear algebra for numba kernels (layer-neutral: used by lpv/ and control/).

One LU factorisation with partial pivoting (the row choice of LAPACK's ``getrf``: the first
largest magnitude) and its triangular solves. Why not numpy inside the kernels: the systems
are 4x4 to 6x6 and solved millions of times (membership, tight simplex, feed-forward at every
control step), where a LAPACK call's overhead dominates.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def lu_factor_inplace(a: np.ndarray, perm: np.ndarray, rel_tol: float = 0.0) -> float:
    """Factor ``a = P L U`` in place (unit-diagonal L below, U on and above the diagonal);
    ``perm[i]`` = the original row now in row i. Returns ``det(a)``, or 0.0 when a pivot is
    not larger than ``rel_tol`` times the largest entry of ``a`` (singular for the caller;
    ``rel_tol = 0``: exactly zero)."""
    n = a.shape[0]
    scale = 0.0
    for i in range(n):
        perm[i] = i
        for j in range(n):
            scale = max(scale, abs(a[i, j]))
    if not scale > 0.0:
        return 0.0
    det = 1.0
    for c in range(n):
        p = c
        big = abs(a[c, c])
        for i in range(c + 1, n):
            if abs(a[i, c]) > big:
                big = abs(a[i, c])
                p = i
        if not big > rel_tol * scale or big == 0.0:
            return 0.0
        if p != c:
            for j in range(n):
                t = a[c, j]
                a[c, j] = a[p, j]
                a[p, j] = t
            t2 = perm[c]
            perm[c] = perm[p]
            perm[p] = t2
            det = -det
        det *= a[c, c]
        for i in range(c + 1, n):
            a[i, c] /= a[c, c]
            f = a[i, c]
            if f != 0.0:
                for j in range(c + 1, n):
                    a[i, j] -= f * a[c, j]
    return det


@numba.njit(cache=True)
def lu_solve_inplace(lu: np.ndarray, perm: np.ndarray, b: np.ndarray, work: np.ndarray) -> None:
    """``b`` becomes the solution of ``a x = b`` from :func:`lu_factor_inplace`'s output
    (``work``: scratch of b's size)."""
    n = b.shape[0]
    for i in range(n):
        work[i] = b[perm[i]]
    for i in range(n):
        s = work[i]
        for j in range(i):
            s -= lu[i, j] * work[j]
        work[i] = s
    for i in range(n - 1, -1, -1):
        s = work[i]
        for j in range(i + 1, n):
            s -= lu[i, j] * work[j]
        work[i] = s / lu[i, i]
    for i in range(n):
        b[i] = work[i]


@numba.njit(cache=True)
def solve_inplace(a: np.ndarray, b: np.ndarray, rel_tol: float = 0.0) -> float:
    """Solve ``a x = b`` in place (``a`` destroyed, ``b`` becomes x); returns ``det(a)``,
    0.0 (b untouched) when singular in the sense of :func:`lu_factor_inplace`."""
    n = b.shape[0]
    perm = np.empty(n, np.int64)
    det = lu_factor_inplace(a, perm, rel_tol)
    if det != 0.0:
        lu_solve_inplace(a, perm, b, np.empty(n))
    return det
