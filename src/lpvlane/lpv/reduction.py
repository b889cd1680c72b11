"""The complete reduction: PCA + polytope + membership, and its JSON summary.

:func:`build_reduction` runs everything on collected data; :class:`Reduction` is what the
synthesis and control layers use (``vertices_theta``, ``eta_of_theta``, ``theta_hat``,
``membership.coords``). :mod:`lpvlane.lpv.io` writes and reads it as reduction.json.

Note: ``vertices_theta = N^-1(U_s eta_vertex)`` may lie outside the physical range of theta
(e.g. a negative stiffness or a V_x inconsistent with 2C_f / (2C_f/V_x)): the vertices of a
polytope enclosing the reduced trajectory are not reconstructions of measured points. That is
fine for the reduced model, which is affine in eta and only ever evaluated as a convex
combination inside the polytope.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lpvlane.conventions import THETA_NAMES
from lpvlane.lpv.membership import Membership, MembershipSettings
from lpvlane.lpv.normalization import as_data_matrix
from lpvlane.lpv.pca import PCAReduction, pca_reduce
from lpvlane.lpv.polytope import (POLYTOPE_TYPES, Box, CandidateReport, Simplex,
                                  TightSimplexSettings, box_polytope, corner_simplex,
                                  corner_simplex_candidates, count_corner_simplices,
                                  hull_volume, tight_simplex)
from lpvlane.errors import ParameterError
from lpvlane.validation import check_choice
from lpvlane.vehicle.lateral import AffineLPV

SCHEMA = "lpvlane.reduction/1"

#: Fewest samples a reduction accepts (a polytope in m <= 5 dimensions from fewer samples is
#: not a description of a trajectory).
MIN_SAMPLES: int = 50
#: Relative spread below which a variable counts as constant: (max - min) / max|theta|.
MIN_REL_SPREAD: float = 1e-6
#: Relative singular-value threshold of the rank test on the normalised, centred data.
RANK_RTOL: float = 1e-6
#: Physical ranges of the lane-keeping scheduling variables (l = 5, SI units).
PHYSICAL_RANGES: dict[str, tuple[float, float]] = {
    "V_x": (0.5, 100.0), "2C_f": (1e3, 1e7), "2C_r": (1e3, 1e7)}
#: Relative tolerance of theta_3 = theta_2 / theta_1 and theta_5 = theta_4 / theta_1.
RATIO_RTOL: float = 1e-6


def check_theta_data(theta: np.ndarray, m: int | None = None, physical: bool = True,
                     context: str = "theta") -> np.ndarray:
    """Reject data that cannot define a polytope, naming what is wrong (ParameterError).

    * at least :data:`MIN_SAMPLES` finite samples (rows);
    * ``physical`` (lane-keeping data): ``l = 5`` in the order
      ``[V_x, 2C_f, 2C_f/V_x, 2C_r, 2C_r/V_x]``, every entry inside :data:`PHYSICAL_RANGES`
      (V_x > 0, positive axle stiffness), ``theta_3 = theta_2/theta_1`` and
      ``theta_5 = theta_4/theta_1`` to :data:`RATIO_RTOL`;
    * the normalised, centred data have rank >= m (else the m-dimensional polytope is flat:
      its volume and its convex coordinates are meaningless), and at least one variable is
      not constant.
    """
    x = as_data_matrix(theta, context, min_rows=1)
    n, l = x.shape
    if n < MIN_SAMPLES:
        raise ParameterError(f"{context} samples", n, f">= {MIN_SAMPLES} rows", context)
    if physical:
        if l != len(THETA_NAMES):
            raise ParameterError(f"{context} columns l", l,
                                 f"{len(THETA_NAMES)} ({', '.join(THETA_NAMES)})", context)
        for j, name in ((0, "V_x"), (1, "2C_f"), (3, "2C_r")):
            lo, hi = PHYSICAL_RANGES[name]
            bad = (x[:, j] < lo) | (x[:, j] > hi)
            if bad.any():
                i = int(np.argmax(bad))
                raise ParameterError(f"{context}[:, {j}] ({name})",
                                     f"{x[i, j]:.6g} in row {i} ({int(bad.sum())} rows)",
                                     f"[{lo:g}, {hi:g}]", context)
        for j, num, name in ((2, 1, "2C_f/V_x"), (4, 3, "2C_r/V_x")):
            ratio = x[:, num] / x[:, 0]
            err = np.abs(x[:, j] - ratio) / np.abs(ratio)
            if err.max() > RATIO_RTOL:
                i = int(np.argmax(err))
                raise ParameterError(f"{context}[:, {j}] ({name})",
                                     f"{x[i, j]:.6g} in row {i}, but theta_{num + 1}/theta_1 "
                                     f"= {ratio[i]:.6g}", f"theta_{num + 1}/theta_1 to "
                                     f"{RATIO_RTOL:g} (relative)", context)
    spread = np.ptp(x, axis=0) / np.maximum(np.abs(x).max(axis=0), 1e-300)
    if np.all(spread < MIN_REL_SPREAD):
        raise ParameterError(f"{context} spread", float(spread.max()),
                             f"some variable with (max - min)/max|theta| >= {MIN_REL_SPREAD:g}"
                             " (all-constant data define no polytope)", context)
    if m is not None:
        lo, hi = x.min(axis=0), x.max(axis=0)
        width = np.where(spread >= MIN_REL_SPREAD, hi - lo, np.inf)
        xn = (x - 0.5 * (lo + hi)) / (0.5 * width)
        sv = np.linalg.svd(xn - xn.mean(axis=0), compute_uv=False)
        rank = int(np.sum(sv > RANK_RTOL * max(float(sv[0]), 1e-300) * 1.0)) if sv.size else 0
        if rank < m:
            raise ParameterError(f"{context} rank (normalised, centred)", rank,
                                 f">= m = {m}: the data span fewer than m directions, the "
                                 f"{m}-dimensional polytope would be flat; use m <= {rank}",
                                 context)
    return x


@dataclass
class Reduction:
    """PCA reduction with its polytope and membership function.

    Attributes
    ----------
    pca : PCAReduction
    polytope : Simplex or Box
        The chosen polytope in eta coordinates.
    membership : Membership
        Convex coordinates in ``polytope`` (counts points outside).
    eta_box : Box
        Bounding box of the reduced trajectory H.
    theta_box : (lower, upper)
        Per-variable min/max of the data (the unreduced box, 2^l vertices).
    summary : dict
        The reduction.json content.
    """

    pca: PCAReduction
    polytope: Simplex | Box
    membership: Membership
    eta_box: Box
    theta_box: tuple[np.ndarray, np.ndarray]
    summary: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        # eta = U_s^T (theta - offset)/scale = theta @ W + c: one small matmul in the loop.
        self._w = np.ascontiguousarray(self.pca.U_s / self.pca.normalization.scale[:, None])
        self._c = -self.pca.normalization.offset @ self._w

    @property
    def m(self) -> int:
        return self.pca.m

    @property
    def l(self) -> int:
        return self.pca.l

    @property
    def U_s(self) -> np.ndarray:
        return self.pca.U_s

    @property
    def vertices_eta(self) -> np.ndarray:
        """(p, m) polytope vertices in eta."""
        return np.asarray(self.polytope.vertices, float)

    @property
    def vertices_theta(self) -> np.ndarray:
        """(p, l) vertices mapped back, ``N^-1(U_s eta_v)`` (may be non-physical, see module)."""
        return self.pca.theta_hat(self.vertices_eta)

    def eta_of_theta(self, theta: np.ndarray) -> np.ndarray:
        """``eta = U_s^T N(theta)``; theta (l,) or (N, l)."""
        return self.pca.eta_of_theta(theta)

    def theta_hat(self, eta: np.ndarray) -> np.ndarray:
        """``theta_hat = N^-1(U_s eta)``; eta (m,) or (N, m)."""
        return self.pca.theta_hat(eta)

    def xi_of_theta(self, theta: np.ndarray) -> np.ndarray:
        """Convex coordinates of a measured theta (l,): ``membership.coords(eta_of_theta)``.

        Fast path for the controller loop (precomputed ``eta = theta @ W + c``).
        """
        t = np.asarray(theta, dtype=float)
        if t.shape != (self.l,):
            return self.membership.coords(self.pca.eta_of_theta(t))  # raises with the shape
        return self.membership.coords(t @ self._w + self._c)

    def reduced_model(self, lpv: AffineLPV) -> AffineLPV:
        """``G(theta_hat(eta))``, exactly affine in eta."""
        return self.pca.reduced_model(lpv)

    def vertex_models(self, lpv: AffineLPV) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, E) of ``lpv`` at every vertex, shapes (p, n, n), (p, n, nu), (p, n, nw)."""
        return lpv.evaluate(self.vertices_theta)


def _polytope_entry(poly: Simplex | Box, h: np.ndarray, pca: PCAReduction,
                    box_volume: float) -> dict:
    mem = Membership(poly)
    mem.coords_batch(h)
    return {"type": poly.kind, "n_vertices": int(poly.vertices.shape[0]),
            "vertices_eta": poly.vertices.tolist(),
            "vertices_theta": pca.theta_hat(poly.vertices).tolist(),
            "volume": float(poly.volume), "box_volume": float(box_volume),
            "volume_ratio_to_box": float(poly.volume / box_volume),
            "samples_outside": int(mem.outside_count)}


def build_reduction(theta: np.ndarray, m: int = 3, v_threshold: float | None = None,
                    normalization: str = "minmax", polytope: str = "tight-simplex",
                    theta_names: tuple[str, ...] | None = None, data_file: str | None = None,
                    tight: TightSimplexSettings | None = None,
                    membership: MembershipSettings | None = None,
                    full_candidates: bool = True) -> Reduction:
    """PCA reduction, all three polytopes, candidate statistics and the JSON summary.

    Parameters
    ----------
    theta : (N, l) array
    m, v_threshold, normalization : see :func:`pca_reduce`.
    polytope : {"tight-simplex", "corner-simplex", "box"}
        The polytope the membership uses; the other two are reported for comparison.
    theta_names : defaults to THETA_NAMES when l = 5, else theta_1..theta_l.
    data_file : recorded in the summary.
    full_candidates : count the unreduced corner simplices (C(2^l, l+1); ~2 s for l = 5).

    Raises
    ------
    ParameterError
        Data that cannot define a polytope (:func:`check_theta_data`: too few samples, rank
        below m, all constant; for lane-keeping data, l = 5, also non-physical entries or
        theta_3 != theta_2/theta_1), naming the entry and what is allowed.
    """
    check_choice("polytope", polytope, POLYTOPE_TYPES)
    x = as_data_matrix(theta, min_rows=2)
    l = x.shape[1]
    physical = l == len(THETA_NAMES) and (theta_names is None or
                                          tuple(theta_names) == tuple(THETA_NAMES))
    check_theta_data(x, None, physical, data_file or "theta")
    if theta_names is None:
        theta_names = THETA_NAMES if l == len(THETA_NAMES) else tuple(
            f"theta_{i + 1}" for i in range(l))
    pca = pca_reduce(x, m, v_threshold, normalization, theta_names)
    check_theta_data(x, pca.m, False, data_file or "theta")
    h = pca.eta_of_theta(x)
    box = box_polytope(h)
    report = corner_simplex_candidates(h, box)
    polys: dict[str, Simplex | Box] = {"tight-simplex": tight_simplex(h, tight), "box": box}
    if report.best is not None:
        polys["corner-simplex"] = corner_simplex(h, report, box)
    # corner_simplex raises a ParameterError naming m when its candidates cannot be enumerated.
    chosen = polys[polytope] if polytope in polys else corner_simplex(h, report, box)
    comparison = {k: _polytope_entry(p, h, pca, box.volume) for k, p in polys.items()}
    lo_t, hi_t = x.min(axis=0), x.max(axis=0)
    if full_candidates:
        width = np.where(hi_t > lo_t, hi_t - lo_t, 1.0)
        full_total, full_nd, full_cont = count_corner_simplices((x - lo_t) / width)
    else:
        full_total, full_nd, full_cont = math.comb(2 ** l, l + 1), None, None
    err = pca.reconstruction_error(x)
    summary = {
        "schema": SCHEMA, "theta_names": list(theta_names), "l": l, "m": pca.m,
        "data_file": data_file, "n_samples": int(x.shape[0]),
        "normalization": pca.normalization.to_dict(),
        "U_s": pca.U_s.tolist(), "U": pca.U.tolist(),
        "singular_values": pca.singular_values.tolist(), "v_m": pca.v_m.tolist(),
        "reconstruction_error": err.to_dict(),
        "eta_box": {"lower": box.lower.tolist(), "upper": box.upper.tolist()},
        "theta_box": {"lower": lo_t.tolist(), "upper": hi_t.tolist()},
        "polytope": dict(comparison[polytope]),
        "polytope_comparison": comparison,
        "hull_volume": hull_volume(h),
        "candidates": _candidates_dict(report, full_total, full_nd, full_cont),
        "theta_mean": x.mean(axis=0).tolist(),
    }
    if isinstance(chosen, Simplex):
        summary["polytope"]["info"] = chosen.info
    mem = Membership(chosen, membership)
    return Reduction(pca, chosen, mem, box, (lo_t, hi_t), summary)


def _candidates_dict(report: CandidateReport, full_total: int, full_nd: int | None,
                     full_cont: int | None) -> dict:
    frac = [None if math.isnan(f) else float(f) for f in report.outside_fraction]
    return {"reduced_total": report.total,
            "reduced_enumerated": report.enumerated,
            "reduced_nondegenerate": report.nondegenerate,
            "reduced_containing": report.containing,
            "reduced_best_outside_fraction": report.best_outside_fraction,
            "reduced_best_corners": (list(report.combinations[report.best])
                                     if report.best is not None else None),
            "per_candidate_outside_fraction": frac,
            "full_total": full_total, "full_nondegenerate": full_nd,
            "full_containing": full_cont}
