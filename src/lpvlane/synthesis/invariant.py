"""Invariant ellipsoid of the certified closed loop under a bounded road-curvature disturbance.

With the certificate, ``2 x'P(A_cl x + g) <= -alpha x'Px`` for every admissible perturbation g.
The curvature enters as ``B_phi(theta) varphi`` with ``varphi = [V_x kappa, e_psiL - e_psi]`` and
``e_psiL - e_psi ~= -kappa L`` (see :mod:`lpvlane.conventions`), i.e. as ``kappa b(V_x)`` with
``b(V) = B_phi(V) [V, -L]'``. By Cauchy-Schwarz in the P norm

    dV/dt <= -alpha V + 2 sqrt(V) beta,   beta = kappa_max max_V ||P^1/2 b(V)||,

so ``d sqrt(V)/dt <= -alpha/2 sqrt(V) + beta`` and ``{x : x'Px <= c}`` with
``c = (2 beta / alpha)^2`` is invariant and attracts every trajectory. On it
``|h'x| <= sqrt(c h'P^-1 h)``: this bounds ``e_yL`` (h = e_1), ``e_y = e_yL - L e_psi`` and the
steering angle ``|K_p x|``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from lpvlane.errors import ParameterError
from lpvlane.validation import check_positive
from lpvlane.synthesis.lmi import _sym_basis, solve_first


@dataclass(frozen=True)
class InvariantEllipsoid:
    """``{x : x' P x <= level}`` and the bounds it implies (SI units)."""

    level: float
    beta: float
    kappa_max_1pm: float
    speed_range_mps: tuple[float, float]
    e_yL_max_m: float
    e_y_max_m: float
    e_psi_max_rad: float
    steer_max_rad: float

    def as_dict(self) -> dict:
        d = asdict(self)
        d["speed_range_mps"] = list(self.speed_range_mps)
        return d


def disturbance_direction(speed_mps: np.ndarray, lookahead_m: float) -> np.ndarray:
    """``b(V) = B_phi(V) [V, -L]'`` per unit curvature, shape (N, 4) (lpvlane conventions).

    ``B_phi = [[0, V], [-V, 0], [-1, 0], [0, 0]]`` gives ``b = [-V L, -V^2, -V, 0]``.
    """
    v = np.atleast_1d(np.asarray(speed_mps, float))
    return np.stack([-v * lookahead_m, -v**2, -v, np.zeros_like(v)], axis=1)


def invariant_ellipsoid(P: np.ndarray, gains: np.ndarray, alpha: float, kappa_max_1pm: float,
                        speed_range_mps: tuple[float, float], lookahead_m: float
                        ) -> InvariantEllipsoid:
    """Invariant ellipsoid for ``|kappa| <= kappa_max`` and ``V_x`` in ``speed_range_mps``.

    Parameters
    ----------
    P : (4, 4) array
        Certified Lyapunov matrix (any scale).
    gains : (N, 1, 4) array
        Vertex gains (for the steering bound).
    alpha : float
        Certified decay rate [1/s].
    kappa_max_1pm : float
        Largest road curvature magnitude [1/m] (e.g. 1/80 for the interchange).
    speed_range_mps : (float, float)
        Speed range [m/s] (from the collected data).
    lookahead_m : float
        Look-ahead distance L [m].
    """
    check_positive("alpha", alpha, context="invariant_ellipsoid")
    check_positive("kappa_max_1pm", kappa_max_1pm, context="invariant_ellipsoid")
    vlo, vhi = float(speed_range_mps[0]), float(speed_range_mps[1])
    if not 0 < vlo <= vhi:
        raise ParameterError("speed_range_mps", speed_range_mps, "0 < low <= high")
    P = 0.5 * (P + P.T)
    # b'Pb is a quartic in V: evaluate at the ends and at the real critical points inside.
    grid = np.linspace(vlo, vhi, 401)
    vals = np.einsum("ni,ij,nj->n", disturbance_direction(grid, lookahead_m), P,
                     disturbance_direction(grid, lookahead_m))
    coeffs = np.polyfit(grid, vals, 4)
    crit = np.roots(np.polyder(coeffs))
    crit = crit[np.isreal(crit)].real
    cand = np.concatenate([[vlo, vhi], crit[(crit > vlo) & (crit < vhi)], grid])
    bb = disturbance_direction(cand, lookahead_m)
    beta = float(kappa_max_1pm * np.sqrt(np.max(np.einsum("ni,ij,nj->n", bb, P, bb))))
    level = (2.0 * beta / alpha) ** 2
    pinv = np.linalg.inv(P)

    def bound(h: np.ndarray) -> float:
        return float(np.sqrt(level * h @ pinv @ h))

    k = np.asarray(gains, float).reshape(-1, 4)
    return InvariantEllipsoid(
        level=level, beta=beta, kappa_max_1pm=float(kappa_max_1pm), speed_range_mps=(vlo, vhi),
        e_yL_max_m=bound(np.array([1.0, 0, 0, 0])),
        e_y_max_m=bound(np.array([1.0, 0, -lookahead_m, 0])),
        e_psi_max_rad=bound(np.array([0, 0, 1.0, 0])),
        steer_max_rad=max(bound(kp) for kp in k),
    )


# ----------------------------------------------------------------------------- tight bound
# The bound above is a Cauchy-Schwarz step on the decay certificate. The bounded-disturbance
# ellipsoid below is optimised for the lane offset itself.
#
# Geometry: the look-ahead point P_L = CG + L (cos psi, sin psi) sees the lane bend away by
# kappa L^2 / 2, so the CG offset is e_y = e_yL - L e_psi + c kappa, c = L^2 / 2 (same order of
# approximation as the model's e_psiL - e_psi ~= -kappa L). In z = T x + e_1 c kappa
# (T = I - L e_1 e_3', z_1 = e_y) and with delta = K x = K T^-1 z - K_1 c kappa:
#
#     z' = T A_cl T^-1 z + kappa T (b(V) - c B K_1),     b(V) = B_phi(V) [V, -L]'
#
# (curvature piecewise constant, dkappa/dt = 0, as in the model). kappa b(V) is linear in
# s = (kappa, V kappa, V^2 kappa), whose set is conv{+-kbar(V) (1, V, V^2)}, kbar(V) =
# min(kappa_max, a_y_max / V^2): an outer polytope of it (3-D hull of samples of the curve,
# inflated to contain the whole curve) gives the disturbance vertices.

#: Largest eigenvalue (scaled state, lambda_max(Q~) = 1) the numpy re-check of the bounded
#: invariant LMIs accepts.
INVARIANT_TOL: float = 1e-9
#: Samples of the speed range for the disturbance hull.
N_SPEED_SAMPLES: int = 8


def lookahead_transform(lookahead_m: float) -> np.ndarray:
    """T with ``T x = [e_yL - L e_psi, de_y, e_psi, r]`` (e_y up to the curve term c kappa)."""
    t = np.eye(4)
    t[0, 2] = -float(lookahead_m)
    return t


@dataclass(frozen=True)
class DisturbanceSet:
    """Outer polytope of ``s = (kappa, V kappa, V^2 kappa)`` and the model's map ``M`` with
    ``kappa B_phi(V) [V, -L]' = M s``.

    The set is ``{kappa (1, V, V^2) : V_lo <= V <= V_hi, |kappa| <= kappa_max, V^2 |kappa| <=
    a_y_max}`` (the last bound only when ``ay_max_mps2`` is given: what the roll-limited speed
    control guarantees). ``vertices`` (k, 3) are one of each +- pair of the symmetric outer
    polytope's vertices (the invariance LMIs are even in the disturbance).
    """

    vertices: np.ndarray
    M: np.ndarray
    speed_range_mps: tuple[float, float]
    kappa_max_1pm: float
    ay_max_mps2: float | None
    lookahead_m: float

    def as_dict(self) -> dict:
        return {"speed_range_mps": list(self.speed_range_mps),
                "kappa_max_1pm": self.kappa_max_1pm, "ay_max_mps2": self.ay_max_mps2,
                "lookahead_m": self.lookahead_m, "n_vertices_half": int(self.vertices.shape[0]),
                "statement": "curvature kappa piecewise constant with |kappa| <= kappa_max_1pm, "
                             "V in speed_range_mps" + (", V^2 |kappa| <= ay_max_mps2"
                                                       if self.ay_max_mps2 is not None else "")
                             + "; varphi = kappa [V, -L] enters through the model's B_phi(V)"}


def curvature_disturbance_set(e_of_speed, speed_range_mps: tuple[float, float],
                              kappa_max_1pm: float, lookahead_m: float,
                              ay_max_mps2: float | None = None,
                              n_speeds: int = N_SPEED_SAMPLES) -> DisturbanceSet:
    """Build the :class:`DisturbanceSet` from the model's disturbance matrix.

    Parameters
    ----------
    e_of_speed : callable
        ``V [m/s] -> B_phi`` (n, 2) of the model at that speed (from
        :func:`lpvlane.vehicle.lateral.lane_keeping_lpv` or from the vehicle numbers of a
        controller.json); it must be affine in V and independent of the other theta entries.
    speed_range_mps, kappa_max_1pm, lookahead_m, ay_max_mps2 : the set (SI units).
    n_speeds : samples of the speed range for the hull (the kink V* = sqrt(a_y / kappa_max)
        is added); the hull is then scaled up until a 50x denser sample of the curve is inside.
    """
    from scipy.spatial import ConvexHull

    check_positive("kappa_max_1pm", kappa_max_1pm, context="curvature_disturbance_set")
    vlo, vhi = float(speed_range_mps[0]), float(speed_range_mps[1])
    if not 0 < vlo < vhi:
        raise ParameterError("speed_range_mps", speed_range_mps, "0 < low < high")
    if ay_max_mps2 is not None:
        check_positive("ay_max_mps2", ay_max_mps2, context="curvature_disturbance_set")
    lk = float(lookahead_m)
    e0 = np.asarray(e_of_speed(0.0), float)
    e1 = np.asarray(e_of_speed(1.0), float) - e0
    if not np.allclose(np.asarray(e_of_speed(vhi), float), e0 + vhi * e1, rtol=1e-9, atol=1e-12):
        raise ParameterError("B_phi(V)", "not affine in V", "B_phi = E0 + V E1")
    # kappa E(V) [V, -L] = kappa (E0 + V E1) [V, -L] = M (kappa, V kappa, V^2 kappa)
    m = np.stack([-lk * e0[:, 1], e0[:, 0] - lk * e1[:, 1], e1[:, 0]], axis=1)

    def curve(v: np.ndarray) -> np.ndarray:
        kbar = np.full_like(v, kappa_max_1pm) if ay_max_mps2 is None else np.minimum(
            kappa_max_1pm, ay_max_mps2 / v**2)
        return kbar[:, None] * np.stack([np.ones_like(v), v, v**2], axis=1)

    v = np.linspace(vlo, vhi, n_speeds)
    if ay_max_mps2 is not None:
        vk = float(np.sqrt(ay_max_mps2 / kappa_max_1pm))
        if vlo < vk < vhi:
            v = np.sort(np.append(v, vk))
    pts = curve(v)
    sc = np.abs(pts).max(axis=0)
    hull = ConvexHull(np.vstack([pts, -pts]) / sc)
    dense = curve(np.linspace(vlo, vhi, 50 * n_speeds)) / sc
    a, b = hull.equations[:, :3], hull.equations[:, 3]
    gauge = float(np.max((dense @ a.T) / -b[None, :]))
    verts = np.vstack([pts, -pts])[hull.vertices] * max(1.0, gauge) * (1.0 + 1e-9)
    half = []
    for w in verts:
        if not any(np.allclose(w, -h, rtol=1e-12, atol=0.0) for h in half):
            half.append(w)
    return DisturbanceSet(np.array(half), m, (vlo, vhi), float(kappa_max_1pm), ay_max_mps2, lk)


def _pair_terms(A, B, gains, gain_index, pairs, dist: DisturbanceSet, lookahead_m: float):
    """For every LMI pair (i, j), in z coordinates: the summed closed-loop matrix term list and
    the (4, 3) disturbance map G with ``w = G s``; multiplicity c (1 for i = j, else 2)."""
    nv = A.shape[0]
    g = np.arange(nv) if gain_index is None else np.asarray(gain_index, int)
    k = np.asarray(gains, float).reshape(-1, 1, A.shape[1])
    t = lookahead_transform(lookahead_m)
    ti = np.linalg.inv(t)
    c_curve = 0.5 * lookahead_m**2
    todo = [(p, q) for p in range(nv) for q in range(p, nv)] if pairs is None else pairs
    out = []
    for i, j in todo:
        terms = [(i, g[j])] if i == j else [(i, g[j]), (j, g[i])]
        acl = [t @ (A[a] + B[a] @ k[kk]) @ ti for a, kk in terms]
        gmap = np.zeros((4, 3))
        for a, kk in terms:
            gmap += t @ dist.M
            # z = T x + e_1 c kappa: x = T^-1 z - e_1 c kappa, so A_cl x adds -c A_cl e_1 kappa
            gmap[:, 0] -= c_curve * (t @ (A[a][:, 0] + B[a][:, 0] * k[kk][0, 0]))
        out.append((acl, gmap, len(terms)))
    return out


def invariant_matrices(A, B, gains, Pz: np.ndarray, lam: float, dist: DisturbanceSet,
                       lookahead_m: float, gain_index=None, pairs=None) -> list[np.ndarray]:
    """The bounded-disturbance invariance conditions in P form, z coordinates (all <= 0):

    ``[[sum (Az' Pz + Pz Az) + c lam Pz, Pz w], [w' Pz, -c lam]]`` for every LMI pair (c terms)
    and every disturbance vertex (``w = G s``). Then ``dV/dt <= -lam (V - 1)`` for
    ``V = z' Pz z``: ``{V <= 1}`` is invariant and attractive, and ``|e_y| = |z_1| <=
    sqrt(Pz^-1 [0, 0])``.
    """
    out = []
    for acl, gmap, c in _pair_terms(A, B, gains, gain_index, pairs, dist, lookahead_m):
        top = sum(a.T @ Pz + Pz @ a for a in acl) + c * lam * Pz
        for s in dist.vertices:
            pw = (Pz @ (gmap @ s))[:, None]
            out.append(np.block([[top, pw], [pw.T, -c * lam * np.ones((1, 1))]]))
    return out


def check_bounded_invariant(A, B, gains, Pz: np.ndarray, lam: float, dist: DisturbanceSet,
                            lookahead_m: float, state_scale: np.ndarray, gain_index=None,
                            pairs=None) -> float:
    """Largest eigenvalue of the invariance conditions, evaluated in the scaled z state
    (``D^-1 z``) with the P block normalised by ``lambda_max(D Pz D)`` (level stays 1)."""
    d = np.asarray(state_scale, float)
    mats = invariant_matrices(A, B, gains, Pz, lam, dist, lookahead_m, gain_index, pairs)
    dd = np.append(d, 1.0)
    sc = max(float(np.linalg.eigvalsh(Pz * d[:, None] * d[None, :])[-1]), 1e-300)
    return max(float(np.linalg.eigvalsh(0.5 * (mm + mm.T) * dd[:, None] * dd[None, :])[-1])
               for mm in mats) / sc


@dataclass(frozen=True)
class BoundedInvariant:
    """Smallest-|e_y| invariant ellipsoid ``{z : z' Pz z <= 1}`` under the disturbance set
    (z = CG-offset coordinates, see the section comment)."""

    Pz: np.ndarray
    lam: float
    e_y_max_m: float
    e_yL_max_m: float
    e_psi_max_rad: float
    steer_max_rad: float
    disturbance: DisturbanceSet
    max_eig: float
    n_lmis: int
    solve_s: float
    set_name: str
    parameter_set: dict | None = None
    by_speed_cap: tuple = ()

    def as_dict(self) -> dict:
        d = self.disturbance
        extra = {} if self.parameter_set is None else {
            "parameter_set": self.parameter_set, "by_speed_cap": list(self.by_speed_cap)}
        return extra | {"kind": "bounded-disturbance LMI, min |e_y| extent", "level": 1.0,
                "loop": "state feedback delta = K(eta) x on the lane-keeping model, without "
                        "curvature feed-forward (a feed-forward changes the disturbance)",
                "coordinates": "z = [e_yL - L e_psi + (L^2/2) kappa, de_y, e_psi, r]",
                "Pz": self.Pz.tolist(), "lambda": self.lam, "e_y_max_m": self.e_y_max_m,
                "e_yL_max_m": self.e_yL_max_m, "e_psi_max_rad": self.e_psi_max_rad,
                "steer_max_rad": self.steer_max_rad, "kappa_max_1pm": d.kappa_max_1pm,
                "speed_range_mps": list(d.speed_range_mps), "ay_max_mps2": d.ay_max_mps2,
                "disturbance": d.as_dict(), "max_eig": self.max_eig, "n_lmis": self.n_lmis,
                "solve_s": self.solve_s, "vertex_set": self.set_name}


def _output_bounds(qz: np.ndarray, gains: np.ndarray, dist: DisturbanceSet,
                   lookahead_m: float) -> dict:
    """Bounds on the ellipsoid {z' Qz^-1 z <= 1} and |kappa| <= kappa_max.

    e_y = z_1; e_psi = z_3; e_yL = z_1 + L z_3 - c kappa; delta = K T^-1 z - K_1 c kappa.
    """
    t = lookahead_transform(lookahead_m)
    ti = np.linalg.inv(t)
    c = 0.5 * lookahead_m**2
    km = dist.kappa_max_1pm

    def ext(h: np.ndarray) -> float:
        return float(np.sqrt(max(h @ qz @ h, 0.0)))

    kk = np.asarray(gains, float).reshape(-1, 4)
    return {"e_y_max_m": ext(np.array([1.0, 0, 0, 0])),
            "e_psi_max_rad": ext(np.array([0, 0, 1.0, 0])),
            "e_yL_max_m": ext(np.array([1.0, 0, lookahead_m, 0])) + c * km,
            "steer_max_rad": max(ext(k @ ti) + abs(k[0]) * c * km for k in kk)}


class _DirectLMI:
    """``min q_0`` s.t. ``G q + lam (H q + Cl) + Cw <= 0`` (blocks of size s) and
    ``sum q_i basis_i >= 1e-9 I``, handed to Clarabel directly (PSD cones in its triangular
    form): the CVXPY canonicalisation of some thousand small blocks costs more than the solves.
    ``solve(lam)`` returns q, ``"infeasible"`` when Clarabel proves it, or None when it fails
    otherwise (the CVXPY path is tried then)."""

    def __init__(self, G, H, Cl, Cw, basis, nb: int, s: int) -> None:
        from scipy import sparse

        def svec_index(k: int) -> tuple[np.ndarray, np.ndarray]:
            iu = [(i, j) for j in range(k) for i in range(j + 1)]  # upper, column-major
            return (np.array([i * k + j for i, j in iu]),
                    np.array([1.0 if i == j else np.sqrt(2.0) for i, j in iu]))

        sel, wt = svec_index(s)
        rows = (np.arange(nb)[:, None] * s * s + sel[None, :]).ravel()
        w = np.tile(wt, nb)
        self.G, self.H = G[rows] * w[:, None], H[rows] * w[:, None]
        self.Cl, self.Cw = Cl[rows] * w, Cw[rows] * w
        n = basis.shape[1]
        qs, qw = svec_index(n)
        bmat = basis.reshape(basis.shape[0], -1).T  # (n*n, nq)
        self.Aq = -(bmat[qs] * qw[:, None])
        self.bq = -1e-9 * np.eye(n).ravel()[qs] * qw
        self.nq = basis.shape[0]
        self.cones_s, self.nb, self.n = s, nb, n
        self.P = sparse.csc_matrix((self.nq, self.nq))
        self.c = np.zeros(self.nq)
        self.c[0] = 1.0

    def solve(self, lam: float) -> np.ndarray | str | None:
        import clarabel
        from scipy import sparse

        a = sparse.csc_matrix(np.vstack([self.G + lam * self.H, self.Aq]))
        b = np.concatenate([-(self.Cw + lam * self.Cl), self.bq])
        cones = [clarabel.PSDTriangleConeT(self.cones_s)] * self.nb + [
            clarabel.PSDTriangleConeT(self.n)]
        st = clarabel.DefaultSettings()
        st.verbose = False
        try:
            sol = clarabel.DefaultSolver(self.P, self.c, a, b, cones, st).solve()
        except Exception:  # noqa: BLE001 - the CVXPY path decides then
            return None
        status = str(sol.status)
        if "Infeasible" in status:
            return "infeasible"
        if status not in ("Solved", "AlmostSolved"):
            return None
        return np.asarray(sol.x, float).copy()


def bounded_invariant(A, B, gains, dist: DisturbanceSet, lookahead_m: float,
                      state_scale: np.ndarray, *, gain_index=None, pairs=None,
                      set_name: str = "", solvers: tuple[str, ...] = ("CLARABEL", "SCS"),
                      lam_range: tuple[float, float] = (0.1, 3.0), n_grid: int = 4,
                      n_refine: int = 3, parameter_set: "PhysicalSet | None" = None
                      ) -> BoundedInvariant | None:
    """Invariant ellipsoid of smallest ``|e_y|`` extent for fixed gains (analysis LMI).

    For fixed ``lam``, with ``Qz = Pz^-1`` and the congruence ``diag(Qz, 1)``, the conditions
    of :func:`invariant_matrices` are LMIs ``[[sum He(Az Qz) + c lam Qz, w], [w', -c lam]] <= 0``
    (pairwise sums as in the design, every disturbance vertex); ``min Qz[0, 0]`` is an SDP and
    ``lam`` is searched (log grid, then golden section; compiled once, lam a parameter). The
    result is re-checked in numpy in P form; None if no lam is feasible or the re-check fails.
    ``parameter_set`` (the :class:`PhysicalSet` the vertices ``A, B`` come from) is recorded.
    """
    import time
    
    import cvxpy as cp
    from scipy import sparse

    d = np.asarray(state_scale, float)
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n = A.shape[1]
    terms = _pair_terms(A, B, gains, gain_index, pairs, dist, lookahead_m)
    # Scaled z: z~ = D^-1 z, Az~ = D^-1 Az D, w~ = D^-1 w, Q~ = D^-1 Qz D^-1.
    basis = _sym_basis(n)
    nq = basis.shape[0]
    q = cp.Variable(nq)
    lam = cp.Parameter(nonneg=True)
    s5 = n + 1
    g_rows, h_rows, c_rows, w_rows = [], [], [], []
    for acl, gmap, c in terms:
        acs = [a * d[None, :] / d[:, None] for a in acl]
        gq = np.zeros((nq, s5, s5))
        for a in acs:
            gq[:, :n, :n] += a[None] @ basis + basis @ a.T[None]
        hq = np.zeros((nq, s5, s5))
        hq[:, :n, :n] = c * basis
        cl = np.zeros((s5, s5))
        cl[n, n] = -c
        for s in dist.vertices:
            w = (gmap @ s) / d
            cw = np.zeros((s5, s5))
            cw[:n, n] = cw[n, :n] = w
            g_rows.append(gq.reshape(nq, -1).T)
            h_rows.append(hq.reshape(nq, -1).T)
            c_rows.append(cl.ravel())
            w_rows.append(cw.ravel())
    nb = len(g_rows)
    Gd, Hd = np.vstack(g_rows), np.vstack(h_rows)
    Cl = np.concatenate(c_rows)
    Cw = np.concatenate(w_rows)
    t0 = time.perf_counter()
    last: dict[float, np.ndarray] = {}
    direct = _DirectLMI(Gd, Hd, Cl, Cw, basis, nb, s5) if "CLARABEL" in solvers else None
    prob = None
    # Necessary for any lam: the (1, 1) block He((sum Az / c) Qz) + lam Qz <= 0 with Qz > 0
    # needs lam <= -2 max Re eig(sum Az / c) for every pair. Beyond it (with a margin far above
    # solver tolerances) the LMI is infeasible and is not handed to the solver: the same answer
    # (inf) as the solver's infeasibility certificate, without its ~0.15 s.
    lam_cap = (1.0 + 1e-3) * min(-2.0 * float(np.max(np.linalg.eigvals(sum(acl) / c).real))
                                 for acl, _, c in terms)

    def solve(lv: float) -> float:
        nonlocal prob
        if lv > lam_cap:
            return np.inf
        if direct is not None:
            x = direct.solve(float(lv))
            if isinstance(x, str):
                return np.inf
            if x is not None:
                last[float(lv)] = x
                return float(x[0])
        if prob is None:  # CVXPY with every solver of ``solvers`` (e.g. SCS) as the fallback
            G = sparse.csr_matrix(Gd)
            H = sparse.csr_matrix(Hd)
            big = G @ q + lam * (H @ q + Cl) + Cw
            cons = [cp.reshape(big[k * s5 * s5:(k + 1) * s5 * s5], (s5, s5), order="C") << 0
                    for k in range(nb)]
            qmat = cp.reshape(basis.reshape(nq, -1).T @ q, (n, n), order="C")
            cons.append(qmat >> 1e-9 * np.eye(n))
            prob = cp.Problem(cp.Minimize(q[0]), cons)  # q[0] = Q~[0, 0] = Qz[0, 0] / D_0^2
        lam.value = float(lv)
        if solve_first(prob, solvers) not in ("optimal", "inaccurate"):
            return np.inf
        last[float(lv)] = np.asarray(q.value, float).copy()
        return float(prob.value)

    grid = np.geomspace(lam_range[0], lam_range[1], n_grid)
    vals = np.array([solve(g) for g in grid])
    if not np.isfinite(vals).any():
        return None
    k = int(np.argmin(vals))
    lo, hi = np.log(grid[max(k - 1, 0)]), np.log(grid[min(k + 1, n_grid - 1)])
    gr = 0.5 * (np.sqrt(5.0) - 1.0)
    a, b = hi - gr * (hi - lo), lo + gr * (hi - lo)
    fa, fb = solve(np.exp(a)), solve(np.exp(b))
    for _ in range(n_refine):
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - gr * (hi - lo)
            fa = solve(np.exp(a))
        else:
            lo, a, fa = a, b, fb
            b = lo + gr * (hi - lo)
            fb = solve(np.exp(b))
    best_l = min(last, key=lambda l: float(last[l][0]))
    qs = np.einsum("k,kij->ij", last[best_l], basis)
    qz = qs * d[:, None] * d[None, :]
    pz = np.linalg.inv(0.5 * (qz + qz.T))
    max_eig = check_bounded_invariant(A, B, gains, pz, best_l, dist, lookahead_m, d,
                                      gain_index, pairs)
    if not max_eig <= INVARIANT_TOL:
        # Solver tolerance: a slightly larger ellipsoid (Pz / (1 + eps)) keeps the (1,1)
        # block and shrinks the w coupling, so it passes when the violation is rounding.
        for infl in (1e-6, 1e-4, 1e-2):
            m2 = check_bounded_invariant(A, B, gains, pz / (1.0 + infl), best_l, dist,
                                         lookahead_m, d, gain_index, pairs)
            if m2 <= INVARIANT_TOL:
                pz, qz, max_eig = pz / (1.0 + infl), qz * (1.0 + infl), m2
                break
        else:
            return None
    bounds = _output_bounds(qz, gains, dist, lookahead_m)
    return BoundedInvariant(Pz=pz, lam=float(best_l), disturbance=dist, max_eig=max_eig,
                            n_lmis=nb, solve_s=time.perf_counter() - t0, set_name=set_name,
                            parameter_set=None if parameter_set is None
                            else parameter_set.as_dict(), **bounds)


# ----------------------------------------------------------------------------- physical set
# The residual product set (and even the eta simplex alone) reaches far outside the physics:
# its vertices have V_x of 6 and 38 m/s and stiffness combinations no tyre produces, and the
# invariant ellipsoid must hold there too. The lane-keeping theta is a bilinear function of
# the physical parameters, theta = [V, 2Cf, 2Cf u, 2Cr, 2Cr u] with u = 1/V, so with (V, u) in
# a polygon around the curve u = 1/V and (2Cf, 2Cr) in a polygon, theta is exactly in the
# convex hull of the products of the vertices (bilinear interpolation). With gains affine in
# eta (simplex coordinates, extended affinely beyond the simplex) the closed loop is quadratic
# in those product weights: the pairwise relaxation over the physical vertices certifies every
# theta of the physical set whose eta is in the simplex (where the online gain is that affine
# map).

#: Each side of the stiffness parallelogram (axle-stiffness sum and difference) is widened by
#: this fraction of the mean axle-stiffness sum: lateral load transfer at the roll-limited a_y
#: lowers the sum below the collected data (interchange: 1.1 % below the data's minimum).
STIFFNESS_MARGIN_REL: float = 0.02
#: Tangent points of u = 1/V (geometric in V, both ends included) for the (V, u) polygon.
N_TANGENTS: int = 2
#: Speed caps [km/h] with their own ellipsoid (runs whose speed stays below a cap are covered
#: by the tighter bound; 80 km/h = the default speed plan's cruise speed); each cap is widened
#: by :data:`SPEED_CAP_MARGIN` for tracking.
DEFAULT_SPEED_CAPS_KPH: tuple[float, ...] = (80.0,)
#: Relative widening of a speed cap (the speed controller overshoots its target slightly).
SPEED_CAP_MARGIN: float = 0.02
#: Relative tolerance of the membership test of :class:`PhysicalSet`.
PHYSICAL_TOL: float = 1e-9


def speed_polygon(speed_range_mps: tuple[float, float], n_tangents: int = N_TANGENTS
                  ) -> np.ndarray:
    """(n_tangents + 1, 2) vertices ``(V, u)`` of a polygon containing ``u = 1/V`` on the
    speed range: the secant (above the convex curve) and the tangents at ``n_tangents``
    geometric speeds (below it), whose neighbours meet at ``V = 2ab/(a+b), u = 2/(a+b)``."""
    vlo, vhi = float(speed_range_mps[0]), float(speed_range_mps[1])
    if not 0 < vlo < vhi:
        raise ParameterError("speed_range_mps", speed_range_mps, "0 < low < high")
    if int(n_tangents) < 2:
        raise ParameterError("n_tangents", n_tangents, ">= 2")
    t = np.geomspace(vlo, vhi, int(n_tangents))
    mid = [(2 * a * b / (a + b), 2 / (a + b)) for a, b in zip(t[:-1], t[1:])]
    return np.array([(vlo, 1 / vlo)] + mid + [(vhi, 1 / vhi)])


@dataclass(frozen=True)
class PhysicalSet:
    """``V in speed_range_mps`` and ``(2Cf, 2Cr)`` in the convex polygon
    ``stiffness_vertices_nprad`` (k, 2): the physical parameters the invariant bound holds for.

    ``vertices_theta`` ((n_tangents + 1) k, 5) contains every theta of the set in its convex
    hull (bilinear interpolation, see the section comment).
    """

    speed_range_mps: tuple[float, float]
    stiffness_vertices_nprad: np.ndarray
    n_tangents: int = N_TANGENTS
    stiffness_margin_rel: float | None = None
    witnesses: np.ndarray | None = None

    def __post_init__(self) -> None:
        sv = np.atleast_2d(np.asarray(self.stiffness_vertices_nprad, float))
        if sv.ndim != 2 or sv.shape[1] != 2 or sv.shape[0] < 1 or not np.all(sv > 0):
            raise ParameterError("stiffness_vertices_nprad", sv.tolist(),
                                 "(k, 2) positive axle stiffnesses [N/rad]")
        speed_polygon(self.speed_range_mps, self.n_tangents)  # validates
        object.__setattr__(self, "stiffness_vertices_nprad", sv)
        object.__setattr__(self, "speed_range_mps",
                           (float(self.speed_range_mps[0]), float(self.speed_range_mps[1])))

    @property
    def vertices_theta(self) -> np.ndarray:
        vu = speed_polygon(self.speed_range_mps, self.n_tangents)
        return np.array([[v, cf, cf * u, cr, cr * u] for v, u in vu
                         for cf, cr in self.stiffness_vertices_nprad])

    def contains(self, theta: np.ndarray, tol: float = PHYSICAL_TOL) -> np.ndarray:
        """Mask of physical theta rows (N, 5) in the set (V range and stiffness polygon)."""
        th = np.atleast_2d(np.asarray(theta, float))
        vlo, vhi = self.speed_range_mps
        ok = (th[:, 0] >= vlo * (1 - tol)) & (th[:, 0] <= vhi * (1 + tol))
        sv = self.stiffness_vertices_nprad
        c = th[:, [1, 3]]
        sc = float(np.abs(sv).max())
        if sv.shape[0] >= 3:
            from scipy.spatial import ConvexHull

            eq = ConvexHull(sv).equations
            return ok & np.all((c @ eq[:, :2].T + eq[:, 2]) <= tol * sc, axis=1)
        d = sv[-1] - sv[0]  # a segment (or a point: d = 0)
        s = np.clip(((c - sv[0]) @ d) / max(float(d @ d), 1e-300), 0.0, 1.0)
        return ok & (np.linalg.norm(c - (sv[0] + s[:, None] * d), axis=1) <= tol * sc)

    def as_dict(self) -> dict:
        return {"kind": "physical", "speed_range_mps": list(self.speed_range_mps),
                "stiffness_vertices_nprad": self.stiffness_vertices_nprad.tolist(),
                "n_tangents": int(self.n_tangents),
                "stiffness_margin_rel": self.stiffness_margin_rel,
                "n_vertices": int(self.vertices_theta.shape[0]),
                "witnesses": None if self.witnesses is None
                else np.asarray(self.witnesses, float).tolist(),
                "statement": "V_x in speed_range_mps and (2C_f, 2C_r) in the polygon "
                             "stiffness_vertices_nprad, with eta = U_s' N(theta) in the "
                             "controller's simplex (where the scheduled gain is affine)"}

    @classmethod
    def from_dict(cls, d: dict) -> "PhysicalSet":
        try:
            return cls(tuple(float(v) for v in d["speed_range_mps"]),
                       np.asarray(d["stiffness_vertices_nprad"], float),
                       int(d.get("n_tangents", N_TANGENTS)), d.get("stiffness_margin_rel"),
                       None if d.get("witnesses") is None
                       else np.atleast_2d(np.asarray(d["witnesses"], float)))
        except (KeyError, TypeError, ValueError) as exc:
            raise ParameterError("invariant.parameter_set", f"{type(exc).__name__}: {exc}",
                                 "keys speed_range_mps, stiffness_vertices_nprad, "
                                 "n_tangents") from None


def physical_pairs(pset: PhysicalSet, B: np.ndarray, one_gain: bool) -> list[tuple[int, int]]:
    """The LMI pairs over ``pset.vertices_theta`` (vertex ``i * k + j``: speed vertex i,
    stiffness vertex j).

    With product weights ``alpha_i beta_j`` the closed loop is ``sum_i alpha_i sum_{j, j'}
    beta_j beta_j' (A_ij + B_j K_ij')`` when B depends on the stiffness vertex only (B = B(2Cf)
    in the lane-keeping model; checked on ``B``): linear in alpha, so the pairwise relaxation
    is needed only among vertices of the same speed vertex, ``(n_speed) k (k+1)/2`` pairs
    instead of all. One gain: the loop is affine, the vertex conditions suffice. Otherwise
    all pairs.
    """
    nv = pset.vertices_theta.shape[0]
    if one_gain:
        return [(i, i) for i in range(nv)]
    k = pset.stiffness_vertices_nprad.shape[0]
    b = np.asarray(B, float).reshape(nv // k, k, -1)
    if np.allclose(b, b[:1], rtol=1e-12, atol=0.0):
        return [(i * k + j, i * k + jj) for i in range(nv // k) for j in range(k)
                for jj in range(j, k)]
    return [(i, j) for i in range(nv) for j in range(i, nv)]


def physical_set(theta: np.ndarray, speed_range_mps: tuple[float, float] | None = None,
                 stiffness_margin_rel: float = STIFFNESS_MARGIN_REL,
                 n_tangents: int = N_TANGENTS) -> PhysicalSet:
    """The :class:`PhysicalSet` of collected lane-keeping data ``theta`` (N, 5): the data's
    speed range (or ``speed_range_mps``) and the parallelogram of the data's axle-stiffness
    sum ``2Cf + 2Cr`` and difference ``2Cf - 2Cr``, each side widened by
    ``stiffness_margin_rel`` times the mean sum."""
    th = np.atleast_2d(np.asarray(theta, float))
    if th.ndim != 2 or th.shape[1] != 5 or th.shape[0] < 1:
        raise ParameterError("theta shape", th.shape, "(N >= 1, 5) lane-keeping theta")
    from lpvlane.validation import check_range

    check_range("stiffness_margin_rel", stiffness_margin_rel, 0.0, 1.0, context="physical_set")
    vr = speed_range_mps or (float(th[:, 0].min()), float(th[:, 0].max()))
    s, d = th[:, 1] + th[:, 3], th[:, 1] - th[:, 3]
    pad = stiffness_margin_rel * float(s.mean()) + 1e-9 * float(s.mean())
    s0, s1, d0, d1 = s.min() - pad, s.max() + pad, d.min() - pad, d.max() + pad
    sv = np.array([((a + b) / 2, (a - b) / 2) for a, b in ((s0, d0), (s0, d1), (s1, d1),
                                                           (s1, d0))])
    cols = np.stack([th[:, 0], s, d], axis=1)
    idx = sorted(set(np.argmin(cols, axis=0).tolist()) | set(np.argmax(cols, axis=0).tolist()))
    if speed_range_mps is not None:  # the speed extremes are then the stated range
        idx = [i for i in idx if vr[0] <= th[i, 0] <= vr[1]]
    return PhysicalSet(vr, sv, n_tangents, float(stiffness_margin_rel), th[idx])


def affine_gains(gains: np.ndarray, theta: np.ndarray, offset=None, scale=None, U_s=None,
                 vertices_eta=None) -> np.ndarray:
    """The scheduled gain as an affine function of theta, (N, 1, n).

    ``K(theta) = sum_p xi_p K_p`` with the raw simplex coordinates ``xi`` of ``eta = U_s'
    (theta - offset) / scale`` (negative outside the simplex: the affine extension, equal to
    the online gain wherever eta is in the simplex). One gain (lti): that gain everywhere.
    """
    from lpvlane.lpv.polytope import Simplex, polytope_from_vertices

    k = np.asarray(gains, float)
    k = k.reshape(k.shape[0], 1, -1)
    th = np.atleast_2d(np.asarray(theta, float))
    if vertices_eta is None or np.all(k == k[:1]):
        return np.repeat(k[:1], th.shape[0], axis=0)
    poly = polytope_from_vertices(np.asarray(vertices_eta, float))
    if not isinstance(poly, Simplex):
        raise ParameterError("polytope", type(poly).__name__,
                             "a simplex (the gain is affine in eta only on a simplex)")
    eta = ((th - np.asarray(offset, float)) / np.asarray(scale, float)) @ np.asarray(U_s, float)
    return np.einsum("np,pij->nij", poly.coords_raw(eta), k)


def eta_in_simplex(theta: np.ndarray, offset, scale, U_s, vertices_eta,
                   tol: float = 1e-9) -> np.ndarray:
    """Mask of theta rows whose eta lies in the controller's simplex (all True for lti)."""
    from lpvlane.lpv.polytope import polytope_from_vertices

    th = np.atleast_2d(np.asarray(theta, float))
    if vertices_eta is None:
        return np.ones(th.shape[0], bool)
    eta = ((th - np.asarray(offset, float)) / np.asarray(scale, float)) @ np.asarray(U_s, float)
    return polytope_from_vertices(np.asarray(vertices_eta, float)).contains(eta, tol)


def disturbance_in_set(speed_mps: np.ndarray, kappa_1pm: np.ndarray,
                       speed_range_mps: tuple[float, float], kappa_max_1pm: float,
                       ay_max_mps2: float | None, tol: float = 1e-9) -> np.ndarray:
    """Mask of samples (V, kappa) inside the disturbance set of :class:`DisturbanceSet`."""
    v = np.asarray(speed_mps, float)
    k = np.abs(np.asarray(kappa_1pm, float))
    vlo, vhi = speed_range_mps
    ok = (v >= vlo * (1 - tol)) & (v <= vhi * (1 + tol)) & (k <= kappa_max_1pm * (1 + tol))
    if ay_max_mps2 is not None:
        ok &= v**2 * k <= ay_max_mps2 * (1 + tol)
    return ok
