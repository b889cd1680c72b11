"""Numba kernels of :mod:`lpvlane.lpv.polytope` (tight-simplex objective, corner-simplex count).

Both replace per-call numpy work on tiny arrays (a few microseconds of overhead each) that
dominated ``lpvlane reduce``: the Nelder-Mead objective is called ~15000 times, the corner
count visits C(32, 6) = 906192 candidates. The arithmetic is the same as the numpy versions
(documented in polytope.py); small linear systems use Gaussian elimination with partial
pivoting, like LAPACK's ``gesv``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from lpvlane._linalg_kernels import lu_factor_inplace, lu_solve_inplace, solve_inplace


@numba.njit(cache=True)
def _rows_without(nrm: np.ndarray, i: int, sub: np.ndarray, b: np.ndarray, x: np.ndarray
                  ) -> None:
    """``sub`` = the facet normals without row ``i``, ``x`` = their offsets ``b``."""
    r = 0
    for k in range(nrm.shape[0]):
        if k != i:
            for j in range(nrm.shape[1]):  # element loops, not slice assignment: numba
                sub[r, j] = nrm[k, j]     # compiles no shape-check error path (~1-3 s)
            x[r] = b[k]
            r += 1


@numba.njit(cache=True)
def tight_log_volume(z: np.ndarray, pts: np.ndarray, m: int) -> float:
    """Log-volume of the smallest simplex with the facet normals encoded by the angles ``z``
    that contains ``pts`` (1e6 if the normals do not bound a simplex).

    ``z`` holds m-1 hyperspherical angles per normal (:func:`polytope.unit_from_angles`), the
    offsets are the support values ``b_k = max_j n_k' p_j`` and the set is bounded iff the null
    vector of ``N^T`` has entries of one sign (threshold 1e-9 on the unit null vector, as
    :func:`polytope.simplex_from_normals`).
    """
    nf = m + 1
    nrm = np.ones((nf, m))
    for k in range(nf):
        for i in range(m - 1):
            a = z[k * (m - 1) + i]
            nrm[k, i] *= math.cos(a)
            s = math.sin(a)
            for j in range(i + 1, m):
                nrm[k, j] *= s
    b = np.empty(nf)
    for k in range(nf):
        best = -np.inf
        for j in range(pts.shape[0]):
            v = 0.0
            for i in range(m):
                v += nrm[k, i] * pts[j, i]
            if v > best:
                best = v
        b[k] = best
    # Null vector of N^T by cofactors: w_i = (-1)^i det(N without row i).
    w = np.empty(nf)
    sub = np.empty((m, m))
    rhs = np.zeros(m)
    for i in range(nf):
        _rows_without(nrm, i, sub, b, rhs)
        rhs[:] = 0.0
        w[i] = (-1.0 if i % 2 else 1.0) * solve_inplace(sub, rhs)
    wn = math.sqrt(np.sum(w * w))
    if wn == 0.0:
        return 1e6
    pos = True
    neg = True
    for i in range(nf):
        if not w[i] / wn > 1e-9:
            pos = False
        if not w[i] / wn < -1e-9:
            neg = False
    if not (pos or neg):
        return 1e6
    verts = np.empty((nf, m))
    x = np.empty(m)
    for i in range(nf):
        _rows_without(nrm, i, sub, b, x)
        if solve_inplace(sub, x) == 0.0:
            return 1e6
        for j in range(m):
            verts[i, j] = x[j]
    for i in range(m):
        for j in range(m):
            sub[i, j] = verts[i + 1, j] - verts[0, j]
    rhs[:] = 0.0
    vol = abs(solve_inplace(sub, rhs))
    return math.log(vol) if vol > 0 else 1e6


@numba.njit(cache=True)
def corner_screen(l: int, pts_aug: np.ndarray, tol: float) -> tuple[int, int]:
    """Visit every choice of l+1 of the 2^l unit-cube corners (lexicographic order).

    Counts the non-degenerate ones (``|det [V; 1]| > 0.5``: integer determinants) and, for
    those, checks the points ``pts_aug`` (rows ``[p, 1]``, most extreme first) for
    barycentric coordinates >= -tol, stopping at the first point outside. Returns
    ``(non-degenerate, containing every point)``.
    """
    nc = 1 << l
    k = l + 1
    idx = np.arange(k)
    bits = np.empty((nc, l))
    for c in range(nc):
        for i in range(l):
            bits[c, i] = float((c >> i) & 1)
    mat = np.empty((k, k))
    lu = np.empty((k, k))
    perm = np.empty(k, np.int64)
    lam = np.empty(k)
    work = np.empty(k)
    nondeg = 0
    n_keep = 0
    while True:
        for j in range(k):
            for i in range(l):
                mat[i, j] = bits[idx[j], i]
            mat[l, j] = 1.0
        # LU with partial pivoting, kept for the point solves.
        for i in range(k):
            for j in range(k):
                lu[i, j] = mat[i, j]
        det = lu_factor_inplace(lu, perm, 0.0)
        if abs(det) > 0.5:
            nondeg += 1
            inside = True
            for q in range(pts_aug.shape[0]):
                for i in range(k):
                    lam[i] = pts_aug[q, i]
                lu_solve_inplace(lu, perm, lam, work)
                for i in range(k):
                    if lam[i] < -tol:
                        inside = False
                        break
                if not inside:
                    break
            if inside:
                n_keep += 1
        # next combination
        i = k - 1
        while i >= 0 and idx[i] == nc - k + i:
            i -= 1
        if i < 0:
            break
        idx[i] += 1
        for j in range(i + 1, k):
            idx[j] = idx[j - 1] + 1
    return nondeg, n_keep
