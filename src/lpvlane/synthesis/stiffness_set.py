"""Cornering-stiffness uncertainty of the robust design: scheduled vertices x true stiffness
scales (:class:`StiffnessProductSet`), used by ``lpv-reduced-robust`` and re-checked by
``lpvlane verify`` (controller.json ``stiffness_uncertainty``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lpvlane.errors import ParameterError
from lpvlane.synthesis.residual import TiedProductVertices
from lpvlane.validation import check_range


#: theta entries (0-based) that carry an axle cornering stiffness: 2C_f, 2C_f/V, 2C_r, 2C_r/V.
STIFFNESS_ENTRIES: tuple[int, ...] = (1, 2, 3, 4)


def scale_stiffness(theta: np.ndarray, scale: float) -> np.ndarray:
    """theta (N, 5) with both axle stiffnesses multiplied by ``scale`` (entries 2..5)."""
    th = np.array(np.atleast_2d(theta), float)
    th[:, list(STIFFNESS_ENTRIES)] *= float(scale)
    return th


@dataclass(frozen=True)
class StiffnessProductSet(TiedProductVertices):
    """Scheduled vertices x true cornering-stiffness scales (the tyres may differ from the
    stiffness the controller is scheduled on).

    The controller is scheduled on the ESTIMATED stiffness (``theta_p``: the reduced
    polytope's vertices); the plant's may be ``s`` times it, ``s`` in ``[scales.min(),
    scales.max()]`` (worn, under-inflated or cold tyres; the stiffness estimator corrects it
    only in steady cornering). ``A``, ``B`` are affine in theta and theta's stiffness entries
    linear in ``s``, so the true model is the convex combination of the models at
    ``scale_stiffness(theta_p, s_j)`` with the endpoint scales; closed with the gain of the
    SCHEDULED point, vertex ``i = p J + j`` takes gain ``p`` (:attr:`gain_index`) and the
    pairwise relaxation is needed within each scale only (:attr:`pairs`; the bookkeeping of
    :class:`~lpvlane.synthesis.residual.TiedProductVertices`, shared with the residual
    :class:`~lpvlane.synthesis.residual.ProductSet`). Has the attributes
    :func:`~lpvlane.synthesis.residual.synthesize_product` and
    :func:`~lpvlane.synthesis.residual.certify_product` use.
    """

    eta_vertices_theta: np.ndarray
    scales: tuple[float, ...]

    def __post_init__(self) -> None:
        vt = np.atleast_2d(np.asarray(self.eta_vertices_theta, float))
        for x in np.atleast_1d(np.asarray(self.scales, dtype=object)):
            if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
                raise ParameterError("stiffness scale", x, "a number in [0.5, 1.5]",
                                     "stiffness uncertainty")
        sc = tuple(float(x) for x in np.atleast_1d(self.scales))
        if vt.shape[1] != 5 or vt.shape[0] < 1:
            raise ParameterError("stiffness product set vertices_theta", vt.shape, "(P >= 1, 5)")
        if len(sc) < 1 or len(set(sc)) != len(sc):
            raise ParameterError("stiffness scales", sc, "distinct values")
        for x in sc:
            check_range("stiffness scale", x, 0.5, 1.5, context="stiffness uncertainty")
        object.__setattr__(self, "eta_vertices_theta", vt)
        object.__setattr__(self, "scales", sc)

    @property
    def n_eta(self) -> int:
        return int(self.eta_vertices_theta.shape[0])

    @property
    def n_zeta(self) -> int:
        """J, the number of stiffness scales."""
        return len(self.scales)

    @property
    def vertices_theta(self) -> np.ndarray:
        """(P*J, 5) vertex ``p J + j`` = ``theta_p`` with the stiffness scaled by ``s_j``."""
        return np.vstack([scale_stiffness(t, s) for t in self.eta_vertices_theta
                          for s in self.scales])

    def to_dict(self) -> dict:
        """The ``stiffness_uncertainty`` entry of controller.json (the vertices are the file's
        ``polytope.vertices_theta``; the models are rebuilt from the vehicle numbers)."""
        return {"scales": list(self.scales), "entries": [i + 1 for i in STIFFNESS_ENTRIES],
                "n_product_vertices": self.n_vertices, "lmi_count": self.lmi_count,
                "vertex_order": "i = p * len(scales) + j (p: polytope vertex, j: scale); "
                                "the gain of vertex i is gains[p]"}

    @classmethod
    def from_controller(cls, data: dict) -> "StiffnessProductSet | None":
        """The set stored in a controller.json mapping (None without the entry)."""
        ent = data.get("stiffness_uncertainty")
        if not ent:
            return None
        return cls(np.asarray(data["polytope"]["vertices_theta"], float),
                   tuple(ent["scales"]))


def stiffness_scales(s_min: float, s_max: float) -> tuple[float, ...]:
    """The endpoint scales of ``[s_min, s_max]`` that a product set needs (the nominal 1.0
    is implied when it is an endpoint; a single point if ``s_min == s_max``)."""
    return (float(s_max),) if s_min == s_max else (float(s_max), float(s_min))
