"""Synthesis numbers against independent computations: gamma_required by hand, the H-infinity
objective against python-control's norm, the invariant set's disturbance against B_phi."""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

from lpvlane.synthesis import SynthesisSettings, design
from lpvlane.synthesis.certificate import gamma_required
from lpvlane.synthesis.invariant import disturbance_direction, invariant_ellipsoid
from lpvlane.vehicle import lane_keeping_lpv, lateral_matrices, load_vehicle, preset_names


def test_gamma_required_hand_computed():
    # sample 0: g = dA + dB K = [[0, 2], [3, 0]] -> ||g|| = 3; with D = diag(1, 2):
    # D^-1 g D = [[0, 4], [1.5, 0]] -> 4.  sample 1: g = [[1, 0], [0, 0]] -> 1 (D: 1).
    a_t = np.array([[[0.0, 2.0], [0.0, 0.0]], [[1.0, 0.0], [0.0, 0.0]]])
    a_h = np.zeros((2, 2, 2))
    b_t = np.array([[[0.0], [1.0]], [[0.0], [0.0]]])
    b_h = np.zeros((2, 2, 1))
    k = np.array([[[3.0, 0.0]], [[5.0, 7.0]]])
    assert gamma_required(a_t, b_t, a_h, b_h, k) == (pytest.approx(3.0, rel=1e-12), 0)
    assert gamma_required(a_t, b_t, a_h, b_h, k, state_scale=[1.0, 2.0]) == (
        pytest.approx(4.0, rel=1e-12), 0)
    # the B difference is multiplied by K(theta_hat), not by K(theta)
    b_t2 = b_t.copy()
    b_t2[1] = [[1.0], [0.0]]                       # sample 1: g = [[1 + 5, 7], [0, 0]]
    val, idx = gamma_required(a_t, b_t2, a_h, b_h, k)
    assert idx == 1 and val == pytest.approx(np.hypot(6.0, 7.0), rel=1e-12)


def test_design_gamma_required_recomputed_from_the_data(j_reduced, j_lpv, j_theta):
    """max_k ||D^-1 [A(th_k) - A(th^_k) + (B(th_k) - B(th^_k)) K(th^_k)] D||, th^ = xi @ V_theta."""
    red, rd, d, ctrl = j_reduced
    xi = red.membership.coords_batch(red.eta_of_theta(j_theta))
    th_hat = xi @ d.vertices_theta
    a, b, _ = j_lpv.evaluate(j_theta)
    ah, bh, _ = j_lpv.evaluate(th_hat)
    kh = np.einsum("np,pij->nij", xi, d.gains)
    dsc = np.asarray(d.settings.state_scale)
    worst = 0.0
    for i in range(len(j_theta)):
        g = (a[i] - ah[i]) + (b[i] - bh[i]) @ kh[i]
        worst = max(worst, np.linalg.svd(np.diag(1 / dsc) @ g @ np.diag(dsc),
                                         compute_uv=False)[0])
    assert d.gamma_required == pytest.approx(worst, rel=1e-9)
    assert d.gamma_holds is bool(worst <= d.gamma)


def test_hinf_objective_bounds_the_python_control_norm(j_tight, j_lpv):
    """objective = 'hinf': the L2 gain varphi -> e_yL of the closed loop <= the LMI bound."""
    red, rd, *_ = j_tight
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = design("lti", rd, j_lpv, SynthesisSettings(objective="hinf"), with_alpha_max=False)
    a, b, e = j_lpv.evaluate(d.vertices_theta[0])
    acl = a + b @ d.gains[0]
    # the LTI model is the paper's: 50 km/h, the data's mean axle stiffness (no data given here)
    v, cf, cr = 50 / 3.6, rd["theta_mean"][1], rd["theta_mean"][3]
    np.testing.assert_allclose(d.vertices_theta[0], [v, cf, cf / v, cr, cr / v], rtol=1e-12)
    c = np.array([[1.0, 0.0, 0.0, 0.0]])
    # python-control 0.10.2's scipy path needs as many outputs as inputs (it sizes the
    # Hamiltonian's identity by the outputs): pad with a zero output, which leaves the norm as is
    sys = control.ss(acl, e, np.vstack([c, np.zeros((1, 4))]), np.zeros((2, 2)))
    norm = control.norm(sys, "inf", method="scipy")
    # a frequency sweep is a lower bound of the norm (checks the norm routine itself)
    w = np.logspace(-3, 3, 600)
    sweep = max(np.linalg.svd(c @ np.linalg.solve(1j * wk * np.eye(4) - acl, e),
                              compute_uv=False)[0] for wk in w)
    assert sweep <= norm * (1 + 1e-3)
    bound = d.objective_value
    print(f"H-inf norm {norm:.4g}, LMI bound {bound:.4g}")
    assert norm <= bound * (1 + 1e-6), (norm, bound)
    # the bound is an L2-gain bound of this loop, not of some other channel: close to it
    assert norm >= 0.5 * bound, (norm, bound)


@pytest.mark.parametrize("name", preset_names())
def test_invariant_disturbance_direction_is_the_models_b_phi(name):
    """b(V) = B_phi(theta(V)) [V, -L]' per unit curvature, from vehicle/lateral.py itself."""
    veh = load_vehicle(name)
    lpv = lane_keeping_lpv(veh)
    lk = veh.lookahead_m
    v = np.linspace(5.0, 40.0, 15)
    ref = np.array([lateral_matrices(veh, vi, 7e4, 6e4)[2] @ np.array([vi, -lk]) for vi in v])
    np.testing.assert_allclose(disturbance_direction(v, lk), ref, rtol=1e-12, atol=1e-12)
    th = np.column_stack([v, np.full(15, 7e4), 7e4 / v, np.full(15, 6e4), 6e4 / v])
    e = lpv.evaluate(th)[2]
    np.testing.assert_allclose(np.einsum("nij,nj->ni", e, np.column_stack([v, -lk + 0 * v])),
                               ref, rtol=1e-12, atol=1e-12)


def test_invariant_beta_from_b_phi_on_a_fine_grid(j_tight, j_lpv, j_vehicle, j_theta):
    red, rd, d, ctrl = j_tight
    lk, kappa, vr = j_vehicle.lookahead_m, 1 / 80.0, (12.0, 31.0)
    inv = invariant_ellipsoid(d.P, d.gains, d.alpha, kappa, vr, lk)
    v = np.linspace(*vr, 4001)
    th = np.column_stack([v, np.full(v.size, 7e4), 7e4 / v, np.full(v.size, 6e4), 6e4 / v])
    e = j_lpv.evaluate(th)[2]
    b = np.einsum("nij,nj->ni", e, np.column_stack([v, np.full(v.size, -lk)]))
    beta_grid = kappa * np.sqrt(np.max(np.einsum("ni,ij,nj->n", b, d.P, b)))
    assert beta_grid <= inv.beta * (1 + 1e-9)
    assert inv.beta <= beta_grid * (1 + 1e-4)
    assert inv.level == pytest.approx((2 * inv.beta / d.alpha) ** 2, rel=1e-12)
    pinv = np.linalg.inv(d.P)
    assert inv.e_yL_max_m == pytest.approx(np.sqrt(inv.level * pinv[0, 0]), rel=1e-9)
    h = np.array([1.0, 0.0, -lk, 0.0])
    assert inv.e_y_max_m == pytest.approx(np.sqrt(inv.level * h @ pinv @ h), rel=1e-9)
    # the design used the vehicle's own look-ahead distance and the data's speed range
    dv = d.invariant
    assert dv is not None
    assert tuple(dv.speed_range_mps) == (j_theta[:, 0].min(), j_theta[:, 0].max())
    inv_d = invariant_ellipsoid(d.P, d.gains, d.alpha, dv.kappa_max_1pm, dv.speed_range_mps, lk)
    assert dv.beta == pytest.approx(inv_d.beta, rel=1e-12)


def test_lti_point_is_50_kmh_at_the_mean_stiffness(j_tight, j_theta):
    from lpvlane.synthesis import lti_point

    red, rd, *_ = j_tight
    v = 50 / 3.6
    cf, cr = j_theta[:, 1].mean(), j_theta[:, 3].mean()
    np.testing.assert_allclose(lti_point(rd, j_theta), [v, cf, cf / v, cr, cr / v], rtol=1e-12)
    np.testing.assert_allclose(rd["theta_mean"], j_theta.mean(axis=0), rtol=1e-12)


def _hinf_norm(acl, bw, c, du):
    """||c (sI - acl)^-1 bw + du||_inf by python-control (padded square) and a sweep."""
    nw, nz = bw.shape[1], c.shape[0]
    m = max(nw, nz)
    bb, cc, dd = np.zeros((4, m)), np.zeros((m, 4)), np.zeros((m, m))
    bb[:, :nw], cc[:nz], dd[:nz, :nw] = bw, c, du
    norm = control.norm(control.ss(acl, bb, cc, dd), "inf", method="scipy")
    sweep = max(np.linalg.svd(c @ np.linalg.solve(1j * w * np.eye(4) - acl, bw) + du,
                              compute_uv=False)[0] for w in np.logspace(-3, 3, 300))
    assert sweep <= norm * (1 + 1e-3)
    return norm


def test_certified_l2_gain_bounds_independent_frozen_norms(j_tight, j_lpv, j_vehicle):
    """hinf.certified_l2_gain on the design's vertex models and gains is >= the H-inf norm of
    every frozen closed loop in the polytope, each computed here from the lane model."""
    hinf = pytest.importorskip("lpvlane.synthesis.hinf")
    red, rd, d, ctrl = j_tight
    lk = j_vehicle.lookahead_m
    a, b, e = j_lpv.evaluate(d.vertices_theta)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        l2 = hinf.certified_l2_gain(a, b, e, d.gains, alpha=d.alpha, lookahead_m=lk)
    assert l2 is not None and l2.recheck_max_eig < 0
    sy, _, sd = hinf.DEFAULT_OUTPUT_SCALE
    rng = np.random.default_rng(2)
    nv = len(d.gains)
    points = [np.eye(nv)[p] for p in range(nv)] + [rng.dirichlet(np.ones(nv)) for _ in range(6)]
    worst = 0.0
    for xi in points:
        th = xi @ d.vertices_theta
        ai, bi, ei = j_lpv.evaluate(th)
        k = np.einsum("p,pij->ij", xi, d.gains)
        # road yaw-rate demand w = V kappa, e_psiL - e_psi = -kappa L = -(L / V) w
        bw = ei @ np.array([[1.0], [-lk / th[0]]])
        np.testing.assert_allclose(bw[:, 0], [-lk, -th[0], -1.0, 0.0], rtol=1e-12, atol=1e-12)
        c = np.vstack([np.array([[1.0, 0.0, -lk, 0.0]]) / sy, k / sd])
        worst = max(worst, _hinf_norm(ai + bi @ k, bw, c, np.zeros((2, 1))))
    assert worst <= l2.gamma * (1 + 1e-6), (worst, l2.gamma)
    assert worst >= 0.05 * l2.gamma, (worst, l2.gamma)  # a bound of this channel, not of another
    # the module's own frozen norms agree with the independent ones at the vertices
    own = hinf.frozen_hinf_norms(a, b, e, d.gains, lk)
    for p in range(nv):
        ai, bi, ei = a[p], b[p], e[p]
        bw = ei @ np.array([[1.0], [-lk / d.vertices_theta[p, 0]]])
        c = np.vstack([np.array([[1.0, 0.0, -lk, 0.0]]) / sy, d.gains[p] / sd])
        assert own[p] == pytest.approx(_hinf_norm(ai + bi @ d.gains[p], bw, c, np.zeros((2, 1))),
                                       rel=1e-4)
