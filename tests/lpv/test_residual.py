"""Residual box, product vertex set and certified coverage (lpvlane.synthesis.residual)."""

from __future__ import annotations

import numpy as np
import pytest

from lpvlane.errors import ParameterError
from lpvlane.lpv.normalization import Normalization
from lpvlane.synthesis.certificate import certify
from lpvlane.synthesis.residual import (MARGIN_ABS, ProductSet, ResidualBox, check_basis,
                                        complete_basis, product_set, residual_box)

# Small synthetic case, l = 3: normalisation offset (10, 0, 0), scale (2, 1, 1).
NORM = Normalization("minmax", np.array([10.0, 0.0, 0.0]), np.array([2.0, 1.0, 1.0]))
THETA = np.array([[12.0, 0.5, -0.2],    # theta_n = (1, 0.5, -0.2)
                  [8.0, -0.5, 0.1],     # (-1, -0.5, 0.1)
                  [10.0, 0.25, 0.3],    # (0, 0.25, 0.3)
                  [11.0, 0.0, 0.0]])    # (0.5, 0, 0)


def test_residual_box_by_hand_identity_basis():
    # U = I, m = 1: zeta = (theta_n2, theta_n3) -> ranges [-0.5, 0.5] and [-0.2, 0.3].
    box = residual_box(THETA, NORM, np.eye(3)[:, 1:], margin_rel=0.1)
    np.testing.assert_allclose(box.data_lower, [-0.5, -0.2])
    np.testing.assert_allclose(box.data_upper, [0.5, 0.3])
    # widened by 10 % of the ranges (1.0 and 0.5) plus MARGIN_ABS
    np.testing.assert_allclose(box.lower, [-0.6 - MARGIN_ABS, -0.25 - MARGIN_ABS])
    np.testing.assert_allclose(box.upper, [0.6 + MARGIN_ABS, 0.35 + MARGIN_ABS])
    assert box.n_corners == 4
    np.testing.assert_allclose(box.corners[3], box.upper)   # Box order: k = 3 -> both upper


def test_residual_box_by_hand_rotated_basis():
    # U_s = (e1 + e2)/sqrt2, U_perp = [(e1 - e2)/sqrt2, e3]: zeta_1 = (tn1 - tn2)/sqrt2.
    r = 1.0 / np.sqrt(2.0)
    u = np.array([[r, r, 0.0], [r, -r, 0.0], [0.0, 0.0, 1.0]])
    box = residual_box(THETA, NORM, u[:, 1:], margin_rel=0.0)
    z1 = np.array([0.5, -0.5, -0.25, 0.5]) * r
    np.testing.assert_allclose(box.data_lower, [z1.min(), -0.2])
    np.testing.assert_allclose(box.data_upper, [z1.max(), 0.3])
    np.testing.assert_allclose(box.lower, [-0.5 * r - MARGIN_ABS, -0.2 - MARGIN_ABS])


def test_product_vertices_cover_samples_exactly():
    r = 1.0 / np.sqrt(2.0)
    u = np.array([[r, r, 0.0], [r, -r, 0.0], [0.0, 0.0, 1.0]])
    eta = (NORM.apply(THETA) @ u[:, :1]).ravel()
    verts = np.array([[eta.min() - 0.1], [eta.max() + 0.1]])      # 1-D "simplex"
    ps = product_set(NORM, u, 1, verts, THETA, margin_rel=0.05)
    assert ps.n_vertices == 2 * 4 and ps.lmi_count == 4 * 3
    np.testing.assert_array_equal(ps.gain_index, [0, 0, 0, 0, 1, 1, 1, 1])
    vt = ps.vertices_theta
    # vertex i = p*J + j is offset + scale * (U_s v_p + U_perp c_j), by hand for i = 5:
    c = ps.residual.corners[1]
    np.testing.assert_allclose(vt[5], NORM.inverse(u[:, 0] * verts[1, 0] + u[:, 1:] @ c))
    assert ps.inside(THETA).all() and ps.coverage(THETA) == 1.0
    w = ps.weights(THETA)
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    np.testing.assert_allclose(w @ vt, THETA, atol=1e-12)   # exact convex combination
    far = THETA[:1] + np.array([[0.0, 0.0, 5.0]])
    assert not ps.inside(far)[0]


def test_product_certificate_implies_decrease_at_samples():
    """An affine A(theta) certified over the product set decreases V at every sample."""
    rng = np.random.default_rng(3)
    u = np.linalg.qr(rng.standard_normal((3, 3)))[0]
    eta = NORM.apply(THETA) @ u[:, :1]
    ps = product_set(NORM, u, 1, np.array([[eta.min() - 0.1], [eta.max() + 0.1]]), THETA,
                     margin_rel=0.05)
    a0 = np.array([[-1.0, 0.3], [0.0, -2.0]])
    ai = rng.standard_normal((3, 2, 2)) * 0.05

    def a_of(th):
        return a0 + np.tensordot(th - 10.0 * np.array([1, 0, 0]), ai, axes=1)

    A = np.array([a_of(t) for t in ps.vertices_theta])
    B = np.zeros((A.shape[0], 2, 1))
    K = np.zeros((2, 1, 2))
    rep = certify(A, B, K, np.eye(2), 1e6, 0.5, 0.0, margin=1e-9,
                  gain_index=ps.gain_index, pairs=ps.pairs)
    assert rep.certified
    for th in THETA:
        a = a_of(th)
        assert np.linalg.eigvalsh(a.T + a + 0.5 * np.eye(2))[-1] < 0


def test_basis_checks_and_shapes():
    us = np.array([[1.0], [0.0], [0.0]])
    up = complete_basis(us)
    check_basis(us, up)
    with pytest.raises(ParameterError, match="orthogonality"):
        check_basis(us, up * 1.1)
    box = residual_box(THETA, NORM, up)
    with pytest.raises(ParameterError, match="upper > lower"):
        ResidualBox(up, box.upper, box.lower, box.data_lower, box.data_upper, 0.05)
    with pytest.raises(ParameterError):
        ProductSet(NORM, us, np.zeros((0, 1)), box)


def test_no_residual_when_m_equals_l():
    simplex = np.array([[-2.0, -2, -2], [6, -2, -2], [-2, 6, -2], [-2, -2, 6]])
    ps = product_set(NORM, np.eye(3), 3, simplex, THETA)
    assert ps.n_zeta == 1 and ps.n_vertices == 4 and ps.residual.dim == 0
    assert ps.coverage(THETA) == 1.0
