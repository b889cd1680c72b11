"""The PCA residual as structured uncertainty: residual box, product vertex set, coverage.

With the normalised scheduling vector ``theta_n = (theta - offset) / scale`` and the full
orthonormal PCA basis ``U = [U_s, U_perp]`` (l x l), every theta splits exactly into

    theta_n = U_s eta + U_perp zeta,    eta = U_s' theta_n (m),  zeta = U_perp' theta_n (l - m).

The reduced design schedules on ``eta`` only and certifies the vertex models at
``N^-1(U_s eta_v)``, i.e. at ``zeta = 0``: the discarded coordinates ``zeta`` are the PCA error.
On the collected data they lie in a box (:class:`ResidualBox`, the data's per-coordinate range
widened by a stated margin). Because ``A(theta)``, ``B(theta)`` are affine in theta, a sample
with convex coordinates ``xi`` (eta in the eta polytope) and multilinear box coordinates ``mu``
(zeta in the residual box) has

    A(theta) = sum_{p,j} xi_p mu_j A(theta_pj),   theta_pj = N^-1(U_s v_p + U_perp c_j),

exactly (likewise B), with ``v_p`` the eta vertices and ``c_j`` the box corners: the
:class:`ProductSet` of ``P x 2^(l-m)`` vertices covers every sample whose eta is in the polytope
and whose zeta is in the box. With ``K(eta) = sum_q xi_q K_q`` (gains scheduled on eta alone,
so *the gain of product vertex (p, j) is the gain of eta vertex p*) the closed loop is

    A_cl = sum_j mu_j sum_{p,q} xi_p xi_q (A_pj + B_pj K_q),

linear in ``mu`` and quadratic in ``xi``: the pairwise (Tanaka) relaxation is needed only
within each box corner ``j``, ``Phi(pj, q) + Phi(qj, p) < 0`` for ``p <= q``:
``2^(l-m) P (P+1) / 2`` conditions (:attr:`ProductSet.pairs`, :attr:`ProductSet.gain_index`).

API used by the synthesis, export and simulation layers
------------------------------------------------------
* :func:`residual_box` -- the box of ``zeta`` over the collected data with a margin.
* :class:`ProductSet` (:func:`product_set`, :func:`product_set_from_reduction`) --
  ``vertices_theta`` (index ``i = p * J + j``), ``gain_index`` (= p), ``pairs``, ``inside``,
  ``coverage``, ``to_dict`` / ``from_dict`` (the ``residual`` entry of controller.json).
* ``lpvlane.synthesis.lmi.build_problem(A, B, E, s, gain_index=ps.gain_index,
  pairs=ps.pairs)`` -- any objective over the product set with eta-scheduled gains.
* ``lpvlane.synthesis.certificate.certify(..., gain_index=ps.gain_index, pairs=ps.pairs)``.
* :func:`coverage_of` -- fraction of theta samples inside a controller's certified set.

Designs with all their certificates attached and the certificate of one simulated run are in
:mod:`lpvlane.synthesis.certified`; the robust design's cornering-stiffness uncertainty set in
:mod:`lpvlane.synthesis.stiffness_set`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lpvlane.errors import ParameterError, SolverFailure
from lpvlane.lpv.normalization import Normalization, as_data_matrix
from lpvlane.lpv.polytope import Box, Simplex, polytope_from_vertices
from lpvlane.validation import check_range

#: Default margin of the residual box: each side is pushed out by this fraction of the data's
#: range of that residual coordinate (plus :data:`MARGIN_ABS`). 1.0 = the box is three times
#: the data range: the collected highway data do not contain every stiffness combination met
#: at low speed and high lateral acceleration (interchange, ~48 km/h on 80 m), whose residual
#: lies up to 0.9 data widths below the data's range; the robust design is feasible with it.
DEFAULT_MARGIN_REL: float = 1.0
#: Margins tried, largest first, when an existing design is certified over the product set
#: (:func:`attach_certificates`): the largest one whose certificate holds is reported.
CERTIFY_MARGINS: tuple[float, ...] = (1.0, 0.25, 0.05, 0.0)
#: Absolute widening of every residual interval (keeps a constant coordinate full-dimensional).
MARGIN_ABS: float = 1e-9
#: Tolerance of the membership test (normalised units, as in lpv.membership).
INSIDE_TOL: float = 1e-9
#: Tolerance of the orthonormality checks of [U_s, U_perp].
BASIS_TOL: float = 1e-8


def complete_basis(U_s: np.ndarray) -> np.ndarray:
    """An orthonormal ``U_perp`` (l x (l - m)) with ``[U_s, U_perp]`` orthogonal.

    Used when only ``U_s`` is known. For a PCA result prefer its own trailing singular vectors
    (``U[:, m:]``): any orthonormal completion spans the same space, but the box in zeta depends
    on the choice of axes.
    """
    us = np.asarray(U_s, float)
    l, m = us.shape
    q = np.linalg.qr(np.hstack([us, np.eye(l)]))[0]
    return q[:, m:l] * np.sign(np.diag(q)[m:l] + 0.5)[None, :]


def check_basis(U_s: np.ndarray, U_perp: np.ndarray, context: str = "residual") -> None:
    """Raise ParameterError unless ``[U_s, U_perp]`` is square and orthogonal (to BASIS_TOL)."""
    us, up = np.atleast_2d(np.asarray(U_s, float)), np.asarray(U_perp, float)
    l = us.shape[0]
    up = up.reshape(l, -1)
    u = np.hstack([us, up])
    if u.shape != (l, l) or not np.all(np.isfinite(u)):
        raise ParameterError("[U_s, U_perp] shape", u.shape, f"({l}, {l}) finite", context)
    err = float(np.abs(u.T @ u - np.eye(l)).max())
    if err > BASIS_TOL:
        raise ParameterError("[U_s, U_perp] orthogonality |U'U - I|", f"{err:.3g}",
                             f"<= {BASIS_TOL:g}", context)


@dataclass(frozen=True)
class ResidualBox:
    """Box ``lower <= zeta <= upper`` of the discarded PCA coordinates ``zeta = U_perp' theta_n``.

    Attributes
    ----------
    U_perp : (l, l - m) ndarray
        Orthonormal complement of U_s (``l - m`` may be 0: no residual).
    lower, upper : (l - m,) ndarray
        The certified box (data range plus margin), normalised units.
    data_lower, data_upper : (l - m,) ndarray
        The range of zeta over the data the box was built from.
    margin_rel : float
        Each side was widened by ``margin_rel * (data_upper - data_lower) + MARGIN_ABS``.
    """

    U_perp: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    data_lower: np.ndarray
    data_upper: np.ndarray
    margin_rel: float

    def __post_init__(self) -> None:
        up = np.asarray(self.U_perp, float)
        if up.ndim != 2:
            raise ParameterError("U_perp shape", up.shape, "(l, l - m)", "residual box")
        k = up.shape[1]
        arrs = {}
        for name in ("lower", "upper", "data_lower", "data_upper"):
            a = np.asarray(getattr(self, name), float).reshape(-1)
            if a.shape != (k,) or not np.all(np.isfinite(a)):
                raise ParameterError(f"residual {name}", a.tolist(), f"{k} finite numbers")
            arrs[name] = a
        if np.any(arrs["upper"] <= arrs["lower"]):
            raise ParameterError("residual box", (arrs["lower"].tolist(), arrs["upper"].tolist()),
                                 "upper > lower in every coordinate")
        if np.any(arrs["data_upper"] < arrs["data_lower"]):
            raise ParameterError("residual data range",
                                 (arrs["data_lower"].tolist(), arrs["data_upper"].tolist()),
                                 "data_upper >= data_lower")
        check_range("margin_rel", self.margin_rel, 0.0, 10.0, context="residual box")
        object.__setattr__(self, "U_perp", up)
        for name, a in arrs.items():
            object.__setattr__(self, name, a)

    @property
    def dim(self) -> int:
        """``l - m``, the number of residual coordinates."""
        return int(self.U_perp.shape[1])

    @property
    def n_corners(self) -> int:
        """``2^(l - m)`` (1 without residual)."""
        return 2 ** self.dim

    @property
    def corners(self) -> np.ndarray:
        """(2^(l-m), l-m) corners in :class:`~lpvlane.lpv.polytope.Box` order (bit i of k set
        -> upper bound of coordinate i); shape (1, 0) without residual."""
        if self.dim == 0:
            return np.zeros((1, 0))
        return Box(self.lower, self.upper).vertices

    def zeta(self, theta_n: np.ndarray) -> np.ndarray:
        """``zeta = theta_n @ U_perp`` for normalised theta (l,) or (N, l)."""
        return np.asarray(theta_n, float) @ self.U_perp

    def contains(self, zeta: np.ndarray, tol: float = INSIDE_TOL) -> np.ndarray:
        """Boolean mask of the rows of zeta (N, l-m) inside the box (relative tolerance)."""
        z = np.asarray(zeta, float)
        if self.dim == 0:
            return np.ones(z.shape[0] if z.ndim == 2 else 1, bool)
        z = z.reshape(-1, self.dim)
        w = self.upper - self.lower
        return np.all((z >= self.lower - tol * w) & (z <= self.upper + tol * w), axis=1)

    def coords(self, zeta: np.ndarray) -> np.ndarray:
        """Multilinear coordinates mu (N, 2^(l-m)) of zeta (N, l-m) (clipped into the box)."""
        z = np.asarray(zeta, float)
        if self.dim == 0:
            return np.ones((z.shape[0] if z.ndim == 2 else 1, 1))
        z = z.reshape(-1, self.dim)
        u = np.clip((z - self.lower) / (self.upper - self.lower), 0.0, 1.0)
        bits = Box(self.lower, self.upper).bits
        return np.prod(np.where(bits[None, :, :] > 0, u[:, None, :], 1.0 - u[:, None, :]),
                       axis=2)

    def to_dict(self) -> dict:
        return {"U_perp": self.U_perp.tolist(), "lower": self.lower.tolist(),
                "upper": self.upper.tolist(), "data_lower": self.data_lower.tolist(),
                "data_upper": self.data_upper.tolist(), "margin_rel": float(self.margin_rel),
                "margin_abs": MARGIN_ABS}

    @classmethod
    def from_dict(cls, data: dict, l: int) -> "ResidualBox":
        """Inverse of :meth:`to_dict` (``l`` fixes the shape of an empty U_perp)."""
        try:
            up = np.asarray(data["U_perp"], float).reshape(l, -1)
            return cls(up, np.asarray(data["lower"], float), np.asarray(data["upper"], float),
                       np.asarray(data["data_lower"], float),
                       np.asarray(data["data_upper"], float), float(data["margin_rel"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ParameterError("residual", f"{type(exc).__name__}: {exc}",
                                 "keys U_perp, lower, upper, data_lower, data_upper, "
                                 "margin_rel with consistent shapes") from None


def residual_box(theta: np.ndarray, normalization: Normalization, U_perp: np.ndarray,
                 margin_rel: float = DEFAULT_MARGIN_REL) -> ResidualBox:
    """The box of ``zeta = U_perp' N(theta)`` over the samples ``theta`` (N, l) with a margin.

    Each side is widened by ``margin_rel * range + MARGIN_ABS``, so every sample lies strictly
    inside. ``U_perp`` (l, l - m) is typically ``PCAReduction.U[:, m:]``.
    """
    check_range("margin_rel", margin_rel, 0.0, 10.0, context="residual_box")
    x = as_data_matrix(theta, min_rows=1)
    up = np.asarray(U_perp, float).reshape(x.shape[1], -1)
    z = normalization.apply(x) @ up
    if up.shape[1] == 0:
        e = np.zeros(0)
        return ResidualBox(up, e, e + 1.0, e, e, margin_rel)
    lo, hi = z.min(axis=0), z.max(axis=0)
    pad = margin_rel * (hi - lo) + MARGIN_ABS
    return ResidualBox(up, lo - pad, hi + pad, lo, hi, margin_rel)


class TiedProductVertices:
    """Vertex bookkeeping of a product of the P scheduled (eta) vertices with J corners of an
    uncertainty set (``n_eta``, ``n_zeta`` from the subclass): vertex ``i = p J + j`` takes
    the gain of eta vertex ``p`` and the pairwise relaxation is needed within a corner only."""

    @property
    def n_vertices(self) -> int:
        return self.n_eta * self.n_zeta

    @property
    def gain_index(self) -> np.ndarray:
        """(P*J,) eta vertex of every product vertex: its gain."""
        return np.repeat(np.arange(self.n_eta), self.n_zeta)

    @property
    def pairs(self) -> list[tuple[int, int]]:
        """LMI pairs (i, i') with i = p J + j, i' = q J + j, p <= q: one condition each."""
        return tied_pairs(self.n_eta, self.n_zeta)

    @property
    def lmi_count(self) -> int:
        return len(self.pairs)


@dataclass(frozen=True)
class ProductSet(TiedProductVertices):
    """The product of the eta polytope and the residual box, mapped back to theta.

    Vertex ``i = p * J + j`` (p: eta vertex, j: box corner, J = 2^(l-m)) is
    ``theta_i = offset + scale * (U_s v_p + U_perp c_j)``; it is closed with the gain of eta
    vertex p (:attr:`gain_index`).
    """

    normalization: Normalization
    U_s: np.ndarray
    vertices_eta: np.ndarray
    residual: ResidualBox

    def __post_init__(self) -> None:
        us = np.atleast_2d(np.asarray(self.U_s, float))
        ve = np.atleast_2d(np.asarray(self.vertices_eta, float))
        l = self.normalization.n_vars
        if us.shape[0] != l or ve.shape[1] != us.shape[1] or ve.shape[0] < 1:
            raise ParameterError("product set shapes", (us.shape, ve.shape),
                                 f"U_s ({l}, m) and vertices_eta (P >= 1, m)")
        check_basis(us, self.residual.U_perp, "product set")
        object.__setattr__(self, "U_s", us)
        object.__setattr__(self, "vertices_eta", ve)

    # ------------------------------------------------------------------ sizes and indices
    @property
    def l(self) -> int:
        return self.normalization.n_vars

    @property
    def m(self) -> int:
        return int(self.U_s.shape[1])

    @property
    def n_eta(self) -> int:
        """P, the number of eta vertices."""
        return int(self.vertices_eta.shape[0])

    @property
    def n_zeta(self) -> int:
        """J = 2^(l-m), the number of residual box corners."""
        return self.residual.n_corners

    @property
    def zeta_index(self) -> np.ndarray:
        """(P*J,) residual box corner of every product vertex."""
        return np.tile(np.arange(self.n_zeta), self.n_eta)

    # ------------------------------------------------------------------ geometry
    @property
    def polytope(self) -> Simplex | Box:
        """The eta polytope (simplex or box, from the vertex array)."""
        return polytope_from_vertices(self.vertices_eta)

    def theta_of(self, eta: np.ndarray, zeta: np.ndarray) -> np.ndarray:
        """``N^-1(U_s eta + U_perp zeta)``; eta (N, m), zeta (N, l-m)."""
        e = np.atleast_2d(np.asarray(eta, float))
        z = np.asarray(zeta, float).reshape(e.shape[0], self.residual.dim)
        return self.normalization.inverse(e @ self.U_s.T + z @ self.residual.U_perp.T)

    @property
    def vertices_theta(self) -> np.ndarray:
        """(P*J, l) product vertices in theta (vertex i = p J + j)."""
        eta = self.vertices_eta[self.gain_index]
        zeta = self.residual.corners[self.zeta_index]
        return self.theta_of(eta, zeta)

    @property
    def eta_vertices_theta(self) -> np.ndarray:
        """(P, l) the eta vertices at zeta = 0, ``N^-1(U_s v_p)`` (the reduced design's set)."""
        return self.theta_of(self.vertices_eta, np.zeros((self.n_eta, self.residual.dim)))

    def split(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(eta (N, m), zeta (N, l-m)) of theta (N, l); exact: theta = theta_of(eta, zeta)."""
        tn = self.normalization.apply(np.atleast_2d(np.asarray(theta, float)))
        return tn @ self.U_s, tn @ self.residual.U_perp

    def inside(self, theta: np.ndarray, tol: float = INSIDE_TOL) -> np.ndarray:
        """Mask of samples in the certified set: eta in the polytope AND zeta in the box."""
        eta, zeta = self.split(theta)
        return self.polytope.contains(eta, tol) & self.residual.contains(zeta, tol)

    def coverage(self, theta: np.ndarray) -> float:
        """Fraction of the samples (N, l) inside the certified set (nan for N = 0)."""
        th = np.atleast_2d(np.asarray(theta, float))
        if th.shape[0] == 0:
            return float("nan")
        return float(np.mean(self.inside(th)))

    def weights(self, theta: np.ndarray) -> np.ndarray:
        """Product weights ``w_i = xi_p mu_j`` (N, P*J) of samples inside: ``sum_i w_i
        theta_i = theta`` exactly (outside points are projected coordinate-wise)."""
        from lpvlane.lpv.membership import Membership

        eta, zeta = self.split(theta)
        xi = Membership(self.polytope).coords_batch(eta)
        mu = self.residual.coords(zeta)
        return (xi[:, :, None] * mu[:, None, :]).reshape(xi.shape[0], -1)

    def to_dict(self) -> dict:
        """The ``residual`` entry of controller.json (the rest is in the file already)."""
        return dict(self.residual.to_dict(), n_corners=self.n_zeta,
                    n_product_vertices=self.n_vertices, lmi_count=self.lmi_count,
                    vertex_order="i = p * n_corners + j (p: eta vertex, j: box corner in Box "
                                 "order); the gain of vertex i is gains[p]")


def tied_pairs(n_eta: int, n_zeta: int) -> list[tuple[int, int]]:
    """LMI pairs of a product set with eta-scheduled gains (vertex ``i = p J + j``):
    ``(p J + j, q J + j)`` for every second-factor vertex j and eta vertices p <= q."""
    J, P = int(n_zeta), int(n_eta)
    return [(p * J + j, q * J + j) for j in range(J) for p in range(P) for q in range(p, P)]


def product_set(normalization: Normalization, U: np.ndarray, m: int, vertices_eta: np.ndarray,
                theta: np.ndarray, margin_rel: float = DEFAULT_MARGIN_REL) -> ProductSet:
    """Product set from the full PCA basis ``U`` (l x l), ``m``, the eta vertices and the data."""
    u = np.asarray(U, float)
    l = normalization.n_vars
    if u.shape != (l, l) or not 1 <= int(m) <= l:
        raise ParameterError("U / m", (u.shape, m), f"U ({l}, {l}) and 1 <= m <= {l}")
    box = residual_box(theta, normalization, u[:, int(m):], margin_rel)
    return ProductSet(normalization, u[:, : int(m)], np.asarray(vertices_eta, float), box)


def product_set_from_reduction(reduction: dict, theta: np.ndarray,
                               margin_rel: float = DEFAULT_MARGIN_REL) -> ProductSet:
    """Product set of a reduction.json mapping (its normalisation, ``U``, ``m``, polytope)
    and the collected data ``theta`` (N, l)."""
    norm = Normalization.from_dict(reduction["normalization"])
    l, m = int(reduction["l"]), int(reduction["m"])
    us = np.asarray(reduction["U_s"], float).reshape(l, m)
    if "U" in reduction:
        u = np.asarray(reduction["U"], float).reshape(l, l)
        if np.abs(u[:, :m] - us).max() > BASIS_TOL:
            raise ParameterError("reduction U[:, :m]", "differs from U_s", "U_s = U[:, :m]")
    else:
        u = np.hstack([us, complete_basis(us)])
    return product_set(norm, u, m, np.asarray(reduction["polytope"]["vertices_eta"], float),
                       theta, margin_rel)


def product_set_from_controller(data: dict) -> ProductSet | None:
    """The certified product set stored in a controller.json mapping (None if it has none).

    Raises ParameterError when the stored entries are inconsistent (shapes, basis).
    """
    res = data.get("residual")
    if not res or data.get("normalization") is None or data.get("U_s") is None:
        return None
    norm = Normalization.from_dict(data["normalization"])
    l = norm.n_vars
    us = np.asarray(data["U_s"], float).reshape(l, -1)
    box = ResidualBox.from_dict(res, l)
    return ProductSet(norm, us, np.asarray(data["polytope"]["vertices_eta"], float), box)


def coverage_of(controller, theta_samples: np.ndarray) -> float:
    """Fraction of ``theta_samples`` (N, l) inside a controller's certified set.

    ``controller`` is a controller.json mapping, a path to one, or an object with ``.data``
    (e.g. :class:`~lpvlane.synthesis.export.OnlineController`). The certified set is the
    stored product set (eta in the polytope and zeta in the residual box) when the file has a
    ``residual`` entry; for an eta-only certificate (no residual entry) it is the set of theta
    with ``theta = N^-1(U_s eta)`` exactly and eta in the polytope (zeta = 0 to 1e-9); for an
    lti design, the design point itself. Returns nan for no samples.
    """
    from lpvlane.synthesis.export import read_controller_json

    data = getattr(controller, "data", controller)
    data = read_controller_json(data)
    th = np.atleast_2d(np.asarray(theta_samples, float))
    if th.shape[0] == 0:
        return float("nan")
    ps = product_set_from_controller(data)
    if ps is not None:
        return ps.coverage(th)
    vt = np.asarray(data["polytope"]["vertices_theta"], float)
    if data.get("normalization") is None or data.get("U_s") is None:
        # lti: certified at one theta only.
        return float(np.mean(np.all(np.isclose(th, vt[0], rtol=1e-9, atol=0.0), axis=1)))
    # any affine map theta_n = (theta - offset) / scale (lqr-scheduled: its speed line)
    off = np.asarray(data["normalization"]["offset"], float)
    sc = np.asarray(data["normalization"]["scale"], float)
    us = np.asarray(data["U_s"], float).reshape(off.size, -1)
    tn = (th - off) / sc
    eta = tn @ us
    resid = np.linalg.norm(tn - eta @ us.T, axis=1)
    poly = polytope_from_vertices(np.asarray(data["polytope"]["vertices_eta"], float))
    return float(np.mean(poly.contains(eta, INSIDE_TOL) & (resid <= INSIDE_TOL)))


# ----------------------------------------------------------------------------- certificates
def certify_product(ps: ProductSet, A: np.ndarray, B: np.ndarray, gains: np.ndarray,
                    P: np.ndarray, tau: float, alpha: float, gamma: float, *,
                    state_scale: np.ndarray | None, margin: float, min_eig_p: float = 1e-10):
    """The paper's P-form conditions over the product set with eta-scheduled gains.

    ``A, B`` are the models at ``ps.vertices_theta`` (recomputed by the caller from physics);
    ``gains`` (P, 1, n) are the eta-vertex gains. Conditions: for every box corner j and eta
    vertices p <= q, ``Phi(pj, q) + Phi(qj, p) < 0`` (see the module docstring).
    """
    from lpvlane.synthesis.certificate import certify

    return certify(A, B, gains, P, tau, alpha, gamma, state_scale=state_scale, margin=margin,
                   min_eig_p=min_eig_p, gain_index=ps.gain_index, pairs=ps.pairs)


def _product_outcome(ps: ProductSet, A, B, out, alpha: float, gamma: float, s):
    """Recover P, K from a scaled Q-form solution and check every constraint in numpy."""
    from lpvlane.synthesis.certificate import check_constraints

    d = np.asarray(s.state_scale)
    k = out.gains() / d[None, None, :]
    p = np.linalg.inv(0.5 * (out.Q + out.Q.T)) / d[:, None] / d[None, :]
    tau = 1.0 / max(out.sigma, 1e-300)
    rep = certify_product(ps, A, B, k, p, tau, alpha, gamma, state_scale=d,
                          margin=s.certificate_margin, min_eig_p=s.min_eig_p)
    nums, reasons = check_constraints(p, k, d, s.gain_bound_rad)
    if reasons:
        rep.certified = False
        rep.reasons.extend(reasons)
    return k, p, tau, rep, nums


def synthesize_product(ps: ProductSet, lpv, settings, kind: str = "lpv-reduced-robust",
                       with_alpha_max: bool = True) -> dict:
    """Residual-aware synthesis: the existing LMIs (:func:`lpvlane.synthesis.lmi.build_problem`,
    same objective, gain bound, normalisation) over the product set with tied gains.

    Returns the dict :func:`lpvlane.synthesis.design.synthesize` returns (gains of the P eta
    vertices, P, tau, the product certificate, timings, ``alpha_max``) plus
    ``constraints`` (re-checked gain bound and initial set). Raises InfeasibleError when the
    solver finds no point or the numpy re-check of any constraint fails.
    """
    import time
    import warnings

    from lpvlane.errors import InfeasibleError
    from lpvlane.synthesis.design import _bisect, scale_models
    from lpvlane.synthesis.lmi import build_problem

    s = settings
    A, B, E = lpv.evaluate(ps.vertices_theta)
    As, Bs, Es = scale_models(A, B, E, s.state_scale)
    t0 = time.perf_counter()
    prob = build_problem(As, Bs, Es, s, gain_index=ps.gain_index, pairs=ps.pairs)
    build_s = time.perf_counter() - t0
    diag = {"design": kind, "n_product_vertices": ps.n_vertices, "lmi_count": ps.lmi_count,
            "alpha": s.alpha, "gamma": s.gamma}
    out = prob.solve(s.alpha, s.gamma, s)
    if out.group == "infeasible" or not out.has_values:
        raise InfeasibleError(f"{kind}: residual-aware LMIs infeasible at alpha = {s.alpha:g} "
                              f"({out.solver}: {out.status})", diag)
    k, p, tau, rep, nums = _product_outcome(ps, A, B, out, s.alpha, s.gamma, s)
    if not rep.certified:
        raise InfeasibleError(f"{kind}: {out.solver} returned {out.status} but the numpy "
                              f"re-check fails ({'; '.join(rep.reasons)})", diag)
    amax = None
    if with_alpha_max:
        feas = build_problem(As, Bs, Es, s, objective="feasibility", gain_index=ps.gain_index,
                             pairs=ps.pairs)
        search = s.replace(scs_max_iters=min(s.scs_max_iters, 2000))

        def test(a: float) -> bool:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    o = feas.solve(a, s.gamma, search)
                except SolverFailure:  # every solver failed: "not shown feasible"; a bug raises
                    return False
            return o.has_values and _product_outcome(ps, A, B, o, a, s.gamma, s)[3].certified

        lo, hi = s.alpha, s.alpha_search_max
        while lo < hi:
            cand = min(2.0 * lo, hi)
            if not test(cand):
                amax = _bisect(test, lo, cand, s.bisection_rel_tol, check_hi=False)
                break
            lo = cand
        else:
            amax = hi
    return {"gains": k, "P": p, "tau": tau, "report": rep, "gamma": s.gamma, "gamma_max": None,
            "alpha_max": amax, "compile_s": out.compile_s + build_s, "solve_s": out.solve_s,
            "lmi_count": prob.lmi_count, "solver": out.solver, "status": out.status,
            "objective_value": out.objective_value, "constraints": nums}


#: Design kind of the residual-aware reduced design (``synthesis.design`` dispatches it here,
#: with the robust settings).
ROBUST_KIND = "lpv-reduced-robust"


def design_robust(reduction: dict, lpv, settings, theta_data: np.ndarray, *,
                  margin_rel: float = DEFAULT_MARGIN_REL, kappa_max: float | None = None,
                  with_alpha_max: bool = True):
    """The reduced design synthesised over the product set (``lpv-reduced-robust``).

    Same settings, objective and vertex gains layout as ``lpv-reduced`` (gains at the eta
    vertices, scheduled online on eta alone), but the LMIs hold at every product vertex, so the
    certificate covers every collected sample. The returned
    :class:`~lpvlane.synthesis.design.Design` carries the eta-vertex certificate in
    ``certificate`` (what controller.json/1 readers check) and the product set in ``extra``
    (see :func:`attach_certificates`).
    """
    from lpvlane.lpv.membership import Membership
    from lpvlane.synthesis.certificate import certify
    from lpvlane.synthesis.design import DEFAULT_KAPPA_MAX, _finish

    s = settings
    ps = product_set_from_reduction(reduction, theta_data, margin_rel)
    res = synthesize_product(ps, lpv, s, ROBUST_KIND, with_alpha_max)
    vt = ps.eta_vertices_theta
    A, B, _ = lpv.evaluate(vt)
    product_report = res["report"]
    res = dict(res, report=certify(A, B, res["gains"], res["P"], res["tau"], s.alpha,
                                   res["gamma"], state_scale=s.state_scale,
                                   margin=s.certificate_margin, min_eig_p=s.min_eig_p))
    coords = Membership(ps.polytope)
    norm, us = ps.normalization, ps.U_s

    def schedule(th):
        xi, out = coords.coords_batch(np.atleast_2d(norm.apply(th) @ us), return_outside=True)
        return xi @ vt, xi, out

    kind_poly = str(reduction["polytope"].get("type", "unknown"))
    d = _finish(ROBUST_KIND, s, res, A, B, vt, ps.vertices_eta, kind_poly, lpv, theta_data,
                schedule, DEFAULT_KAPPA_MAX if kappa_max is None else kappa_max)
    d.lmi_count = res["lmi_count"]
    d.extra["product_set"] = ps
    d.extra["residual_report"] = product_report
    d.extra["constraints"] = res["constraints"]
    return d


def design_product_set(design, reduction: dict | None, theta: np.ndarray,
                       margin_rel: float = DEFAULT_MARGIN_REL) -> ProductSet | None:
    """The product set a design is certified over: the residual product set for the reduced
    designs, the theta box itself for ``lpv-full`` (no residual), None for ``lti``."""
    if reduction is None or design.vertices_eta is None:
        return None
    if "product_set" in design.extra:
        return design.extra["product_set"]
    norm = Normalization.from_dict(reduction["normalization"])
    if design.kind.startswith("lpv-full"):
        l = norm.n_vars
        return ProductSet(norm, np.eye(l), np.asarray(design.vertices_eta, float),
                          residual_box(theta, norm, np.zeros((l, 0)), margin_rel))
    if not design.kind.startswith("lpv-reduced") or design.extra.get("U_s") is not None:
        return None  # scheduled on another basis: no residual product set of this reduction
    return product_set_from_reduction(reduction, theta, margin_rel)


def witness_samples(ps: ProductSet, theta: np.ndarray) -> np.ndarray:
    """The data rows at the extremes of every eta and zeta coordinate: the evidence stored in
    controller.json (``data.witnesses``) that the certified set covers the data's extent."""
    eta, zeta = ps.split(theta)
    cols = np.hstack([eta, zeta])
    idx = sorted(set(np.argmin(cols, axis=0).tolist()) | set(np.argmax(cols, axis=0).tolist()))
    return np.atleast_2d(np.asarray(theta, float))[idx]


def attach_certificates(design, reduction: dict | None, lpv, theta: np.ndarray | None, *,
                        margins: tuple[float, ...] = CERTIFY_MARGINS) -> dict:
    """Residual-aware certificate, re-checked constraints and certified coverage of a design.

    Stores in ``design.extra``: ``product_set`` (or absent), ``residual_report`` (the product
    certificate of the design's own P, K, tau at its alpha and gamma), ``constraints`` (gain
    bound and initial set, :func:`~lpvlane.synthesis.certificate.check_constraints`),
    ``coverage_collected`` (fraction of ``theta`` in the certified set: the product set when
    its certificate holds, else the design's own eta-only set) and returns that dict.
    A design synthesised over a product set (:func:`design_robust`) keeps its own; for the
    others the residual box margins ``margins`` are tried, largest first, and the first whose
    product certificate (the design's P, K, tau at its alpha and gamma) holds is kept.
    A failed constraint re-check makes ``design.certified`` False.
    """
    from lpvlane.synthesis.certificate import check_constraints

    s = design.settings
    nums, reasons = check_constraints(design.P, design.gains, s.state_scale, s.gain_bound_rad)
    design.extra["constraints"] = nums
    if reasons:
        design.certified = False
        design.certificate.certified = False
        design.certificate.reasons.extend(reasons)
    if theta is None:
        return design.extra
    theta = np.atleast_2d(np.asarray(theta, float))
    ps = None
    if "residual_report" in design.extra:
        ps = design_product_set(design, reduction, theta)
    else:
        for mr in margins:
            ps = design_product_set(design, reduction, theta, mr)
            if ps is None:
                break
            A, B, _ = lpv.evaluate(ps.vertices_theta)
            design.extra["residual_report"] = certify_product(
                ps, A, B, design.gains, design.P, design.tau, design.alpha, design.gamma,
                state_scale=s.state_scale, margin=s.certificate_margin, min_eig_p=s.min_eig_p)
            if design.extra["residual_report"].certified or ps.residual.dim == 0:
                break
        if ps is not None and not design.extra["residual_report"].certified:
            _reanalyse_on_product(design, reduction, lpv, theta, margins)
            ps = design.extra.get("product_set") or ps
    rep = design.extra.get("residual_report")
    if ps is not None and rep is not None and rep.certified and design.certified:
        design.extra["product_set"] = ps
        design.extra["coverage_collected"] = ps.coverage(theta)
        design.extra["witnesses"] = witness_samples(ps, theta)
    else:
        design.extra.pop("product_set", None)
        if design.vertices_eta is None:
            vt = np.asarray(design.vertices_theta, float)[0]
            cov = float(np.mean(np.all(np.isclose(theta, vt, rtol=1e-9, atol=0.0), axis=1)))
        elif ps is not None:
            eta, zeta = ps.split(theta)
            cov = float(np.mean(ps.polytope.contains(eta, INSIDE_TOL)
                                & (np.linalg.norm(zeta, axis=1) <= INSIDE_TOL)))
        else:
            cov = float("nan")
        design.extra["coverage_collected"] = cov if design.certified else 0.0
    return design.extra


def _drop_gentle_gains_unless_certified(design, lpv, P, tau, sps) -> None:
    """The gentle-road gains (``design.extra["gain_blend"]``) share the design's P; a new P
    found for the curve gains alone must certify them too (eta vertices, stiffness set, gain
    bound), else they are dropped with the reason in ``gain_blend_status`` (session 16: the
    Ford with a larger yaw-rate weight wrote gentle gains its own verification refused)."""
    from lpvlane.synthesis.certificate import certify, check_constraints

    gb = design.extra.get("gain_blend")
    if gb is None:
        return
    s = design.settings
    gg = np.asarray(gb["gains_gentle"], float).reshape(np.shape(design.gains))
    Av, Bv, _ = lpv.evaluate(np.asarray(design.vertices_theta, float))
    ok = certify(Av, Bv, gg, P, tau, design.alpha, design.gamma, state_scale=s.state_scale,
                 margin=s.certificate_margin, min_eig_p=s.min_eig_p).certified
    ok = ok and not check_constraints(P, gg, s.state_scale, s.gain_bound_rad)[1]
    if ok and sps is not None:
        ok = certify_product(sps, *lpv.evaluate(sps.vertices_theta)[:2], gg, P, tau,
                             design.alpha, design.gamma, state_scale=s.state_scale,
                             margin=s.certificate_margin, min_eig_p=s.min_eig_p).certified
    if not ok:
        design.extra["gain_blend"] = None
        status = dict(design.extra.get("gain_blend_status") or {})
        status.update(applied=False, status="the residual certificate's P (fixed-gain analysis "
                      "of the curve gains) does not certify the gentle gains; not blended")
        design.extra["gain_blend_status"] = status


def _reanalyse_on_product(design, reduction: dict, lpv, theta: np.ndarray,
                          margins: tuple[float, ...]) -> None:
    """The design's own P (from its synthesis over the eta vertices only) failed on every
    residual box: look for another P for the SAME gains over the product set (fixed-gain
    analysis LMI, :func:`lpvlane.synthesis.baselines.analysis_certificate`, at the design's
    alpha and gamma, with its gain bound), largest margin first. Why: a common P of the
    product set also certifies the eta vertices (their models are in its hull), so replacing
    the design's P keeps every stated certificate, re-checked here in numpy and again from
    controller.json; the gains do not change. Leaves the design untouched when none is found.
    """
    from lpvlane.errors import InfeasibleError
    from lpvlane.synthesis.baselines import analysis_certificate
    from lpvlane.synthesis.certificate import certify, check_constraints

    s = design.settings
    for mr in margins:
        ps = design_product_set(design, reduction, theta, mr)
        if ps is None:
            return
        A, B, _ = lpv.evaluate(ps.vertices_theta)
        try:
            alpha, P, tau, _ = analysis_certificate(
                A, B, design.gains, state_scale=s.state_scale, gamma=design.gamma,
                alpha_hi=design.alpha, margin=s.certificate_margin, pairs=ps.pairs,
                gain_index=ps.gain_index, gain_bound=s.gain_bound_rad, search=False)
        except InfeasibleError:
            continue
        if alpha < design.alpha:
            continue
        rep = certify_product(ps, A, B, design.gains, P, tau, design.alpha, design.gamma,
                              state_scale=s.state_scale, margin=s.certificate_margin,
                              min_eig_p=s.min_eig_p)
        Av, Bv, _ = lpv.evaluate(np.asarray(design.vertices_theta, float))
        own = certify(Av, Bv, design.gains, P, tau, design.alpha, design.gamma,
                      state_scale=s.state_scale, margin=s.certificate_margin,
                      min_eig_p=s.min_eig_p)
        nums, reasons = check_constraints(P, design.gains, s.state_scale, s.gain_bound_rad)
        sps = design.extra.get("stiffness_set")  # a stiffness product set must keep holding
        srep = None if sps is None else certify_product(
            sps, *lpv.evaluate(sps.vertices_theta)[:2], design.gains, P, tau, design.alpha,
            design.gamma, state_scale=s.state_scale, margin=s.certificate_margin,
            min_eig_p=s.min_eig_p)
        if not (rep.certified and own.certified and not reasons
                and (srep is None or srep.certified)):
            continue
        if srep is not None:
            design.extra["stiffness_report"] = srep
        _drop_gentle_gains_unless_certified(design, lpv, P, tau, sps)
        old = design.certificate
        own.gamma_required, own.gamma_holds = old.gamma_required, old.gamma_holds
        design.P, design.tau, design.certificate = P, tau, own
        design.max_eig_phi, design.min_eig_P = own.max_eig_phi, own.min_eig_P
        design.extra["constraints"] = nums
        design.extra["residual_report"] = rep
        design.extra["product_set"] = ps
        design.extra["residual_P_source"] = "fixed-gain analysis over the product set"
        return
