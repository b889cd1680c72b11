"""Polytopes around the reduced scheduling trajectory H (paper, section "Vertex Membership").

Three constructions, all in eta coordinates (samples in rows, H of shape (N, m)):

* :func:`box_polytope` -- the bounding box of H, 2^m corners (multilinear coordinates).
* :func:`corner_simplex_candidates` -- the paper's construction: every choice of m+1 of the
  2^m box corners is a candidate simplex; counts the non-degenerate ones, those containing
  all of H and, for each, the fraction of samples outside. A simplex made of box corners rarely
  contains the whole trajectory (it cuts away at least one corner region of the box).
* :func:`tight_simplex` -- a simplex not restricted to box corners that contains every sample
  by construction: for m+1 facet normals n_k the smallest containing simplex with those
  normals has offsets b_k = max_j n_k' h_j (the support function of the data); the normals
  are then optimised (Nelder-Mead on hyperspherical angles, several seeded starts) to
  minimise the volume.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize
from scipy.spatial import ConvexHull, QhullError

from lpvlane.errors import ParameterError
from lpvlane.lpv._polytope_kernel import corner_screen, tight_log_volume
from lpvlane.lpv.normalization import as_data_matrix
from lpvlane.validation import check_int, check_range

#: Polytope types (the CLI's --polytope choices).
POLYTOPE_TYPES: tuple[str, ...] = ("tight-simplex", "corner-simplex", "box")


def simplex_volume(vertices: np.ndarray) -> float:
    """Volume ``|det(V[1:] - V[0])| / m!`` of the simplex with (m+1, m) vertices."""
    v = np.asarray(vertices, float)
    m = v.shape[1]
    return float(abs(np.linalg.det(v[1:] - v[0])) / math.factorial(m))


def barycentric_matrix(vertices: np.ndarray) -> np.ndarray:
    """``T = [V; 1]^-1`` (V with vertices in columns), so ``xi = T @ [eta; 1]``."""
    v = np.asarray(vertices, float)
    aug = np.vstack([v.T, np.ones(v.shape[0])])
    return np.linalg.inv(aug)


@dataclass(frozen=True)
class Simplex:
    """An m-simplex given by its (m+1, m) vertices; ``kind`` says how it was built."""

    vertices: np.ndarray
    kind: str = "simplex"
    info: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, float)
        if v.ndim != 2 or v.shape[0] != v.shape[1] + 1 or not np.all(np.isfinite(v)):
            raise ParameterError("simplex vertices", v.shape, "a finite (m+1, m) array")
        scale = max(float(np.ptp(v, axis=0).prod()), 1e-300)
        if simplex_volume(v) * math.factorial(v.shape[1]) <= 1e-12 * scale:
            raise ParameterError("simplex vertices", "degenerate", "affinely independent")
        object.__setattr__(self, "vertices", v)

    @property
    def m(self) -> int:
        return int(self.vertices.shape[1])

    @property
    def n_vertices(self) -> int:
        return self.m + 1

    @property
    def volume(self) -> float:
        return simplex_volume(self.vertices)

    def coords_raw(self, eta: np.ndarray) -> np.ndarray:
        """Barycentric coordinates (may be negative outside), eta of shape (N, m)."""
        t = barycentric_matrix(self.vertices)
        return np.asarray(eta, float) @ t[:, : self.m].T + t[:, self.m]

    def contains(self, eta: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """Boolean mask of the rows of ``eta`` (N, m) inside (coordinates >= -tol)."""
        return self.coords_raw(np.atleast_2d(eta)).min(axis=1) >= -tol


@dataclass(frozen=True)
class Box:
    """Axis-aligned box ``lower <= eta <= upper``.

    Vertex k (k = 0..2^m-1) takes ``upper[i]`` where bit i of k is set, else ``lower[i]``.
    """

    lower: np.ndarray
    upper: np.ndarray
    kind: str = "box"

    def __post_init__(self) -> None:
        lo = np.asarray(self.lower, float).reshape(-1)
        hi = np.asarray(self.upper, float).reshape(-1)
        if lo.shape != hi.shape or lo.size < 1 or not np.all(hi > lo):
            raise ParameterError("box bounds", (lo.tolist(), hi.tolist()),
                                 "equal-length vectors with upper > lower")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @property
    def m(self) -> int:
        return int(self.lower.size)

    @property
    def n_vertices(self) -> int:
        return 2 ** self.m

    @property
    def bits(self) -> np.ndarray:
        """(2^m, m) 0/1 matrix: bit i of vertex k."""
        k = np.arange(2 ** self.m)[:, None]
        return ((k >> np.arange(self.m)[None, :]) & 1).astype(float)

    @property
    def vertices(self) -> np.ndarray:
        return self.lower + self.bits * (self.upper - self.lower)

    @property
    def volume(self) -> float:
        return float(np.prod(self.upper - self.lower))

    def contains(self, eta: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        e = np.atleast_2d(np.asarray(eta, float))
        w = self.upper - self.lower
        return np.all((e >= self.lower - tol * w) & (e <= self.upper + tol * w), axis=1)


Polytope = Simplex | Box


def polytope_from_vertices(vertices: np.ndarray, tol: float = 1e-9) -> Simplex | Box:
    """Rebuild a polytope from its stored vertex array (e.g. from a controller.json).

    ``(m+1, m)`` vertices give a :class:`Simplex`; ``2^m`` vertices that are the corners of
    an axis-aligned box, in :class:`Box`'s vertex order, give that box. The order matters
    because the vertex gains are stored in it.
    """
    v = np.atleast_2d(np.asarray(vertices, float))
    nv, m = v.shape
    if nv == m + 1:
        return Simplex(v)
    if nv == 2**m:
        box = Box(v.min(axis=0), v.max(axis=0))
        span = box.upper - box.lower
        if np.allclose(box.vertices, v, rtol=0.0, atol=tol * float(span.max())):
            return box
        raise ParameterError("box vertices", "not in Box order",
                             "vertex k at the upper bound of axis i iff bit i of k is set")
    raise ParameterError("number of vertices", nv, f"{m + 1} (simplex) or {2**m} (box) for m = {m}")


def box_polytope(h: np.ndarray) -> Box:
    """Bounding box of the reduced trajectory ``h`` (N, m).

    A direction with zero spread gets a half width of 1e-9 (relative) so the box stays
    full-dimensional.
    """
    x = as_data_matrix(h, "H")
    lo, hi = x.min(axis=0), x.max(axis=0)
    pad = np.where(hi - lo > 0, 0.0, 1e-9 * np.maximum(1.0, np.abs(lo)))
    return Box(lo - pad, hi + pad)


# ----------------------------------------------------------------------------- corner simplices
@dataclass(frozen=True)
class CandidateReport:
    """Statistics of the paper's corner-simplex candidates.

    ``outside_fraction[c]`` is NaN for a degenerate candidate; ``combinations[c]`` are indices
    of box vertices (see :class:`Box`). ``enumerated`` is False when the candidate count
    exceeded the limit (then only ``total`` is known).
    """

    m: int
    total: int
    enumerated: bool
    nondegenerate: int | None
    containing: int | None
    combinations: tuple[tuple[int, ...], ...]
    outside_fraction: np.ndarray
    best: int | None

    @property
    def best_outside_fraction(self) -> float | None:
        return None if self.best is None else float(self.outside_fraction[self.best])


def n_candidates(m: int) -> int:
    """``C(2^m, m+1)``: number of ways to pick m+1 of the 2^m box corners."""
    return math.comb(2 ** m, m + 1)


def corner_simplex_candidates(h: np.ndarray, box: Box | None = None, tol: float = 1e-9,
                              max_candidates: int = 20_000) -> CandidateReport:
    """Enumerate the paper's candidate simplices (m+1 of the 2^m corners of the box of ``h``).

    Degeneracy and containment are evaluated in unit-box coordinates u = (eta - lower)/width,
    where corners are 0/1 vectors, so the determinant test ``|det([C; 1])| < 1e-9`` is
    scale free. A sample is outside when a barycentric coordinate is below ``-tol``.
    """
    x = as_data_matrix(h, "H")
    box = box or box_polytope(x)
    m = box.m
    total = n_candidates(m)
    check_int("max_candidates", max_candidates, 1, 10**9)
    if total > max_candidates:
        return CandidateReport(m, total, False, None, None, (), np.zeros(0), None)
    u = (x - box.lower) / (box.upper - box.lower)
    bits = box.bits
    combos = tuple(itertools.combinations(range(2 ** m), m + 1))
    frac = np.full(len(combos), np.nan)
    vols = np.full(len(combos), np.nan)
    for c, idx in enumerate(combos):
        corners = bits[list(idx)]
        aug = np.vstack([corners.T, np.ones(m + 1)])
        det = np.linalg.det(aug)
        if abs(det) < 1e-9:
            continue
        t = np.linalg.inv(aug)
        xi_min = (u @ t[:, :m].T + t[:, m]).min(axis=1)
        frac[c] = float(np.mean(xi_min < -tol))
        vols[c] = abs(det)
    valid = ~np.isnan(frac)
    containing = int(np.count_nonzero(frac[valid] == 0.0))
    best = None
    if valid.any():
        # Fewest samples outside; ties broken by the larger simplex (covers more of the box).
        order = np.lexsort((-np.nan_to_num(vols), np.where(valid, frac, np.inf)))
        best = int(order[0])
    return CandidateReport(m, total, True, int(valid.sum()), containing, combos, frac, best)


def corner_simplex(h: np.ndarray, report: CandidateReport | None = None,
                   box: Box | None = None) -> Simplex:
    """The best corner-simplex candidate (fewest samples outside, then largest volume)."""
    box = box or box_polytope(h)
    report = report or corner_simplex_candidates(h, box)
    if report.best is None:
        raise ParameterError("corner-simplex m", report.m,
                             f"a dimension whose {report.total} candidates can be enumerated")
    idx = list(report.combinations[report.best])
    return Simplex(box.vertices[idx], kind="corner-simplex",
                   info={"corners": idx, "outside_fraction": report.best_outside_fraction})


def count_corner_simplices(points_unit: np.ndarray, tol: float = 1e-9,
                           max_candidates: int = 2_000_000,
                           chunk: int = 50_000) -> tuple[int, int | None, int | None]:
    """Counts for the unreduced corner-simplex construction: (total, non-degenerate, containing).

    ``points_unit`` are samples in unit-box coordinates [0, 1]^l. For l = 5 there are
    C(32, 6) = 906192 candidates, visited by one compiled loop
    (:func:`lpvlane.lpv._polytope_kernel.corner_screen`; determinants of 0/1 matrices are
    integers, so degeneracy is exact). Containment is screened on the 64 samples farthest from
    the centre, which discards almost every candidate on the first point; survivors are
    checked on the convex-hull vertices (a simplex contains the data iff it contains its
    hull). Returns None counts above ``max_candidates``. ``chunk`` is unused (kept for
    callers).
    """
    x = as_data_matrix(points_unit, "points_unit")
    l = x.shape[1]
    total = n_candidates(l)
    if total > max_candidates:
        return total, None, None
    # Screen on the most extreme samples first (they fail first); only if a candidate
    # survives them all is the hull computed and every candidate checked on all its vertices.
    order = np.argsort(-np.linalg.norm(x - 0.5, axis=1), kind="stable")
    aug = np.hstack([x[order[:64]], np.ones((min(64, x.shape[0]), 1))])
    nondeg, containing = corner_screen(l, np.ascontiguousarray(aug), tol)
    if containing:
        pts = _support_points(x)
        pts = pts[np.argsort(-np.linalg.norm(pts - 0.5, axis=1), kind="stable")]
        aug = np.hstack([pts, np.ones((pts.shape[0], 1))])
        containing = corner_screen(l, np.ascontiguousarray(aug), tol)[1]
    return total, nondeg, containing


# ----------------------------------------------------------------------------- tight simplex
@dataclass(frozen=True)
class TightSimplexSettings:
    """Settings of :func:`tight_simplex`.

    Attributes
    ----------
    seed : int
        Seed of the random starting orientations (the result is deterministic).
    n_starts : int
        Number of Nelder-Mead starts (the first is the regular simplex aligned with the box).
    maxiter : int
        Nelder-Mead iterations per start.
    margin : float
        Facets are pushed out by ``margin`` (relative to the data's extent) so that samples on
        a facet still get coordinates >= 0 despite rounding.
    """

    seed: int = 0
    n_starts: int = 6
    maxiter: int = 800
    margin: float = 1e-9

    def __post_init__(self) -> None:
        check_int("seed", self.seed, 0, 2**32 - 1)
        check_int("n_starts", self.n_starts, 1, 10_000)
        check_int("maxiter", self.maxiter, 1, 10**7)
        check_range("margin", self.margin, 0.0, 1e-3)


def regular_simplex_normals(m: int) -> np.ndarray:
    """(m+1, m) unit vectors summing to zero: the facet normals of a regular simplex."""
    e = np.eye(m + 1) - 1.0 / (m + 1)
    # Orthonormal basis of the hyperplane sum = 0 (first m right singular vectors).
    basis = np.linalg.svd(e)[2][:m]
    n = e @ basis.T
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def simplex_from_normals(normals: np.ndarray, offsets: np.ndarray) -> np.ndarray | None:
    """Vertices of ``{x : n_k' x <= b_k}``, or None if the normals do not bound a simplex.

    Vertex i is the intersection of all facets except facet i. The set is a bounded simplex
    iff the normals positively span R^m, i.e. the null vector w of N^T (sum_k w_k n_k = 0)
    has all entries of one sign.
    """
    n = np.asarray(normals, float)
    b = np.asarray(offsets, float)
    m = n.shape[1]
    w = np.linalg.svd(n.T)[2][-1]
    if not (np.all(w > 1e-9) or np.all(w < -1e-9)):
        return None
    idx = np.array([[k for k in range(m + 1) if k != i] for i in range(m + 1)])
    try:
        return np.linalg.solve(n[idx], b[idx][..., None])[..., 0]
    except np.linalg.LinAlgError:
        return None


def _support_points(u: np.ndarray) -> np.ndarray:
    """Convex-hull vertices of u: the support function max_j n' u_j is attained there."""
    if u.shape[1] < 2 or u.shape[0] <= u.shape[1] + 1:
        return u
    try:
        return u[ConvexHull(u).vertices]
    except (QhullError, ValueError):
        return u  # flat or degenerate data: use every sample


def hull_volume(h: np.ndarray) -> float | None:
    """Volume of the convex hull of h (a lower bound for every containing polytope)."""
    x = as_data_matrix(h, "H")
    if x.shape[1] == 1:
        return float(np.ptp(x))
    try:
        return float(ConvexHull(x).volume)
    except (QhullError, ValueError):
        return None


def unit_from_angles(angles: np.ndarray, m: int) -> np.ndarray:
    """Unit vector in R^m from m-1 hyperspherical angles (no radial redundancy for the optimiser)."""
    x = np.ones(m)
    for i in range(m - 1):
        x[i] *= math.cos(angles[i])
        x[i + 1:] *= math.sin(angles[i])
    return x


def angles_from_unit(n: np.ndarray) -> np.ndarray:
    """Inverse of :func:`unit_from_angles` (for a unit vector n in R^m, m >= 2)."""
    m = n.shape[0]
    a = np.zeros(m - 1)
    for i in range(m - 1):
        r = float(np.linalg.norm(n[i:]))
        a[i] = math.acos(min(1.0, max(-1.0, n[i] / r))) if r > 0 else 0.0
    if n[-1] < 0:
        a[-1] = 2.0 * math.pi - a[-1]
    return a


def tight_simplex(h: np.ndarray, settings: TightSimplexSettings | None = None) -> Simplex:
    """Small-volume simplex containing every sample of ``h`` (N, m) by construction.

    Algorithm (see docs/reduction.md): work in box-normalised coordinates u in [-1, 1]^m;
    parametrise the m+1 facet normals by hyperspherical angles ((m+1)(m-1) numbers); set each
    offset to the support value b_k = max_j n_k' u_j (for fixed normals this is the smallest
    containing simplex, since its volume grows with every b_k); minimise the log-volume with
    adaptive Nelder-Mead (run twice, the restart escapes a collapsed simplex) from
    ``n_starts`` seeded orientations of the regular simplex; finally recompute the offsets on
    all samples plus a small margin, so containment holds whatever the optimiser did.
    """
    s = settings or TightSimplexSettings()
    x = as_data_matrix(h, "H")
    m = x.shape[1]
    box = box_polytope(x)
    centre = 0.5 * (box.upper + box.lower)
    half = 0.5 * (box.upper - box.lower)
    u = (x - centre) / half
    pts = _support_points(u)
    n_best = regular_simplex_normals(m) if m > 1 else np.array([[1.0], [-1.0]])
    f_best = math.inf
    if m > 1:
        def unpack(z: np.ndarray) -> np.ndarray:
            return np.array([unit_from_angles(z[k * (m - 1):(k + 1) * (m - 1)], m)
                             for k in range(m + 1)])

        pts_c = np.ascontiguousarray(pts, dtype=float)

        def objective(z: np.ndarray) -> float:
            # log|det(V[1:] - V[0])| of simplex_from_normals(unpack(z), support of pts);
            # 1e6 when the normals do not positively span (unbounded): compiled, ~20x faster.
            return tight_log_volume(np.ascontiguousarray(z, dtype=float), pts_c, m)

        rng = np.random.default_rng(s.seed)
        n0 = n_best
        opts = {"maxiter": s.maxiter, "xatol": 1e-8, "fatol": 1e-12, "adaptive": True}
        for k in range(s.n_starts):
            start = n0
            if k > 0:
                q, r = np.linalg.qr(rng.standard_normal((m, m)))
                start = n0 @ (q * np.sign(np.diag(r))).T
            z = np.concatenate([angles_from_unit(v) for v in start])
            for _ in range(2):
                res = minimize(objective, z, method="Nelder-Mead", options=opts)
                z = res.x
            if res.fun < f_best:
                f_best, n_best = float(res.fun), unpack(res.x)
    nrm = n_best
    # Offsets on ALL samples (not only hull points) plus margin: containment by construction.
    b = (u @ nrm.T).max(axis=0) + s.margin * max(1.0, float(np.abs(u).max()))
    verts_u = simplex_from_normals(nrm, b)
    if verts_u is None:  # cannot happen (rejected by the objective); guard anyway
        raise ParameterError("tight simplex normals", nrm.tolist(), "positively spanning")
    verts = centre + half * verts_u
    return Simplex(verts, kind="tight-simplex",
                   info={"normals_u": nrm.tolist(), "offsets_u": b.tolist(),
                         "seed": s.seed, "n_starts": s.n_starts})


def build_polytope(h: np.ndarray, kind: str = "tight-simplex",
                   settings: TightSimplexSettings | None = None,
                   report: CandidateReport | None = None) -> Simplex | Box:
    """Polytope of the given type around ``h`` (see :data:`POLYTOPE_TYPES`)."""
    if kind == "tight-simplex":
        return tight_simplex(h, settings)
    if kind == "corner-simplex":
        return corner_simplex(h, report)
    if kind == "box":
        return box_polytope(h)
    raise ParameterError("polytope", kind, "one of " + ", ".join(POLYTOPE_TYPES))
