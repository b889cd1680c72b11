"""Compiled (numba) road kernels shared by the Python and the compiled closed loop.

Array form of a :class:`lpvlane.road.geometry.Road` (built by ``Road.kernel_data()``) and the
scalar queries on it: exact evaluation at an arc length, Frenet projection with a hint
(Newton, with the windowed table search as fallback) and the lane-camera frame (sampling,
weighted cubic least squares, polynomial foot points). ``Road.project_fast`` and
``LaneCamera.snapshot`` call these kernels, so both loops use the same numerics.

Road data tuple ``geo`` (all float64 unless noted):

``(s0 (n+1,), segf (n, 6) [x0, y0, p0, k0, dk, h], segi (n, 3) int64 [kind, node_offset,
n_nodes], nodes_x, nodes_y, table_s, table_x, table_y, gl_x (6,), gl_w (6,),
scal (2,) [length_m, table_step_m])``
"""

from __future__ import annotations

import math

import numba
import numpy as np

KIND_CLOTHOID = 1
# Status of a hinted projection.
PROJ_OK, PROJ_SLOW = 0, 1


@numba.njit(cache=True)
def pymod(a: float, b: float) -> float:
    """Python's float ``a % b`` (result has the sign of ``b``), bit for bit."""
    m = np.fmod(a, b)
    if m != 0.0:
        if (b < 0.0) != (m < 0.0):
            m += b
    else:
        m = math.copysign(0.0, b)
    return m


@numba.njit(cache=True)
def wrap_angle(a: float) -> float:
    """``(a + pi) % (2 pi) - pi`` as Python computes it [rad]."""
    return pymod(a + math.pi, 2.0 * math.pi) - math.pi


@numba.njit(cache=True)
def eval_scalar(geo, s: float):
    """Exact ``(x, y, psi, kappa)`` at arc length ``s`` [m]; end-tangent extension outside."""
    s0 = geo[0]
    segf = geo[1]
    segi = geo[2]
    length = geo[10][0]
    n = segf.shape[0]
    sc = 0.0 if s < 0.0 else (length if s > length else s)
    # bisect_right(s0, sc) - 1
    lo = 0
    hi = s0.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if sc < s0[mid]:
            hi = mid
        else:
            lo = mid + 1
    i = lo - 1
    if i >= n:
        i = n - 1
    u = sc - s0[i]
    p0 = segf[i, 2]
    k0 = segf[i, 3]
    dk = segf[i, 4]
    psi = p0 + k0 * u + 0.5 * dk * u * u
    kap = k0 + dk * u
    if segi[i, 0] == KIND_CLOTHOID:
        h = segf[i, 5]
        j = int(u / h)
        if j > segi[i, 2] - 1:
            j = segi[i, 2] - 1
        ua = j * h
        du = u - ua
        sx = 0.0
        sy = 0.0
        glx = geo[8]
        glw = geo[9]
        for q in range(glx.shape[0]):
            uq = ua + 0.5 * du * (1.0 + glx[q])
            a = p0 + k0 * uq + 0.5 * dk * uq * uq
            sx += glw[q] * math.cos(a)
            sy += glw[q] * math.sin(a)
        b = segi[i, 1] + j
        x = geo[3][b] + 0.5 * du * sx
        y = geo[4][b] + 0.5 * du * sy
    else:
        half = 0.5 * k0 * u
        chord = u * (math.sin(half) / half if abs(half) > 1e-9 else 1.0 - half * half / 6.0)
        x = segf[i, 0] + chord * math.cos(p0 + half)
        y = segf[i, 1] + chord * math.sin(p0 + half)
    if s != sc:
        e = s - sc
        x = x + e * math.cos(psi)
        y = y + e * math.sin(psi)
        kap = 0.0
    return x, y, psi, kap


@numba.njit(cache=True)
def _project_window(geo, x: float, y: float, psi: float, s_hint: float, window_m: float):
    """Scalar port of ``Road.project`` with a hint: windowed table search, then Newton."""
    ts = geo[5]
    tx = geo[6]
    ty = geo[7]
    length = geo[10][0]
    step_t = geo[10][1]
    w = max(1, int(math.ceil(window_m / step_t)))
    sh = min(max(s_hint, 0.0), length)
    i0 = int(np.rint(sh / step_t))
    best = -1
    best_d2 = np.inf
    last = ts.shape[0] - 1
    for o in range(-w, w + 1):
        idx = min(max(i0 + o, 0), last)
        d2 = (tx[idx] - x) ** 2 + (ty[idx] - y) ** 2
        if d2 < best_d2:
            best_d2 = d2
            best = idx
    s = ts[best]
    lo = -step_t * 4 - 50.0
    hi = length + 50.0 + step_t * 4
    for _ in range(30):
        px, py, pp, pk = eval_scalar(geo, s)
        dx = x - px
        dy = y - py
        c = math.cos(pp)
        sn = math.sin(pp)
        lat = -dx * sn + dy * c
        step = (dx * c + dy * sn) / max(1.0 - pk * lat, 0.2)
        step = min(max(step, -5.0), 5.0)
        s = min(max(s + step, lo), hi)
        if abs(step) < 1e-10:
            break
    px, py, pp, pk = eval_scalar(geo, s)
    lat = -(x - px) * math.sin(pp) + (y - py) * math.cos(pp)
    clamped = s < 0.0 or s > length
    he = wrap_angle(psi - pp)
    return min(max(s, 0.0), length), lat, he, pk, clamped


@numba.njit(cache=True)
def project_hint(geo, x: float, y: float, psi: float, s_hint: float, window_m: float):
    """Frenet projection ``(s, lateral, heading_error, curvature, clamped)`` near ``s_hint``.

    Newton from the hint (``Road.project_fast``); when it does not converge in 30 steps or
    ends farther than ``window_m`` from the hint, the windowed search of ``Road.project``.
    """
    length = geo[10][0]
    s = min(max(s_hint, 0.0), length)
    converged = False
    for _ in range(30):
        px, py, pp, pk = eval_scalar(geo, s)
        dx = x - px
        dy = y - py
        c = math.cos(pp)
        sn = math.sin(pp)
        lat = -dx * sn + dy * c
        den = 1.0 - pk * lat
        step = (dx * c + dy * sn) / (den if den > 0.2 else 0.2)
        step = 5.0 if step > 5.0 else (-5.0 if step < -5.0 else step)
        s += step
        if -1e-10 < step < 1e-10:
            converged = True
            break
    if not converged or abs(s - s_hint) > window_m:
        return _project_window(geo, x, y, psi, s_hint, window_m)
    px, py, pp, pk = eval_scalar(geo, s)
    lat = -(x - px) * math.sin(pp) + (y - py) * math.cos(pp)
    he = wrap_angle(psi - pp)
    clamped = s < 0.0 or s > length
    return min(max(s, 0.0), length), lat, he, pk, clamped


@numba.njit(cache=True)
def poly_foot(c0: float, c1: float, c2: float, c3: float, xq: float):
    """(signed offset [m], heading error [rad], curvature [1/m]) of body point (xq, 0) on
    ``y = c0 + c1 x + c2 x^2 + c3 x^3`` (Newton on ``(x - xq) + y y' = 0`` from ``xq``)."""
    x = xq
    for _ in range(20):
        y = c0 + x * (c1 + x * (c2 + x * c3))
        yp = c1 + x * (2.0 * c2 + 3.0 * c3 * x)
        ypp = 2.0 * c2 + 6.0 * c3 * x
        g = (x - xq) + y * yp
        gp = 1.0 + yp * yp + y * ypp
        dx = g / gp if gp > 0.1 else g / 0.1
        x -= dx
        if abs(dx) < 1e-12:
            break
    y = c0 + x * (c1 + x * (c2 + x * c3))
    yp = c1 + x * (2.0 * c2 + 3.0 * c3 * x)
    ypp = 2.0 * c2 + 6.0 * c3 * x
    nrm = math.sqrt(1.0 + yp * yp)
    return ((xq - x) * (-yp) - y) / nrm, -math.atan(yp), ypp / nrm ** 3


@numba.njit(cache=True)
def weighted_cubic_fit(xs, ys, ws, n: int, coef):
    """Least squares ``min sum (w_i (y_i - sum_j c_j x_i^j))^2`` over the first ``n`` points.

    Householder QR of the column-scaled weighted Vandermonde matrix (n x 4) by hand: the
    error grows with cond(A), not cond(A)^2 as with the normal equations (cond of the
    normal matrix reaches ~1e10 for a 40 m view). Fills ``coef`` (4,).
    """
    a = np.empty((n, 4))
    b = np.empty(n)
    scl = np.zeros(4)
    for i in range(n):
        p = ws[i]
        for j in range(4):
            a[i, j] = p
            scl[j] += p * p
            p *= xs[i]
        b[i] = ws[i] * ys[i]
    for j in range(4):
        scl[j] = math.sqrt(scl[j]) if scl[j] > 0.0 else 1.0
        for i in range(n):
            a[i, j] /= scl[j]
    v = np.empty(n)
    for j in range(4):
        nrm = 0.0
        for i in range(j, n):
            nrm += a[i, j] * a[i, j]
        nrm = math.sqrt(nrm)
        if nrm == 0.0:
            continue
        alpha = -nrm if a[j, j] >= 0.0 else nrm
        vv = 0.0
        for i in range(j, n):
            v[i] = a[i, j]
        v[j] -= alpha
        for i in range(j, n):
            vv += v[i] * v[i]
        if vv == 0.0:
            continue
        for jj in range(j, 4):
            d = 0.0
            for i in range(j, n):
                d += v[i] * a[i, jj]
            f = 2.0 * d / vv
            for i in range(j, n):
                a[i, jj] -= f * v[i]
        d = 0.0
        for i in range(j, n):
            d += v[i] * b[i]
        f = 2.0 * d / vv
        for i in range(j, n):
            b[i] -= f * v[i]
    for j in range(3, -1, -1):
        acc = b[j]
        for jj in range(j + 1, 4):
            acc -= a[j, jj] * coef[jj]
        coef[j] = acc / a[j, j] if a[j, j] != 0.0 else 0.0
    for j in range(4):
        coef[j] /= scl[j]


#: Layout of a camera frame written by :func:`camera_frame`.
F_VALID, F_NUSED, F_EY, F_EPSI, F_EYL, F_EPSIL, F_KAPPA, F_C0 = 0, 1, 2, 3, 4, 5, 6, 7
N_FRAME = 11


@numba.njit(cache=True)
def camera_frame(geo, x: float, y: float, psi: float, s_cg: float, offsets, noise,
                 has_noise: bool, detection_range_m: float, fit_scale_m: float,
                 lookahead_m: float, out) -> None:
    """One lane-camera frame at pose ``(x, y, psi)`` whose foot point is ``s_cg``.

    Lane points at ``s_cg + offsets``, in the body frame, plus ``noise`` on y when
    ``has_noise``; points past the road end, beyond the range or behind the car are dropped;
    with >= 6 points the weighted cubic fit and the foot points at 0 and ``lookahead_m``.
    Writes ``out`` (layout ``F_*``; ``F_VALID`` = 0 and only ``F_NUSED`` set when < 6 points).
    """
    n = offsets.shape[0]
    length = geo[10][0]
    c = math.cos(psi)
    sn = math.sin(psi)
    xs = np.empty(n)
    ys = np.empty(n)
    ws = np.empty(n)
    m = np.int64(0)  # not the literal 0: one specialisation of weighted_cubic_fit, not two
    for i in range(n):
        s = s_cg + offsets[i]
        px, py, _, _ = eval_scalar(geo, s)
        dx = px - x
        dy = py - y
        xb = c * dx + sn * dy
        yb = -sn * dx + c * dy
        if has_noise:
            yb = yb + noise[i]
        if s <= length and math.hypot(xb, yb) <= detection_range_m and xb >= -1.0:
            xs[m] = xb
            ys[m] = yb
            q = xb / fit_scale_m
            ws[m] = 1.0 / (1.0 + q * q) ** 2
            m += 1
    out[F_NUSED] = m
    if m < 6:
        out[F_VALID] = 0.0
        return
    coef = np.empty(4)
    weighted_cubic_fit(xs, ys, ws, m, coef)
    e_y, e_psi, kap = poly_foot(coef[0], coef[1], coef[2], coef[3], 0.0)
    e_yl, e_psil, _ = poly_foot(coef[0], coef[1], coef[2], coef[3], lookahead_m)
    out[F_VALID] = 1.0
    out[F_EY] = e_y
    out[F_EPSI] = e_psi
    out[F_EYL] = e_yl
    out[F_EPSIL] = e_psil
    out[F_KAPPA] = kap
    for j in range(4):
        out[F_C0 + j] = coef[j]
