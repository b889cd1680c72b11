"""Join reduce -> design -> controller.json -> online controller -> closed loop.

The gain scheduled online for a theta must be ``sum_p xi_p K_p`` with ``xi`` the DESIGN's own
membership (the Reduction the design was made from), in the design's vertex order, and
``eta`` must be ``U_s' (theta - offset) / scale`` computed here from the reduction.json numbers.
"""

from __future__ import annotations

import importlib
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from join_helpers import random_state
from lpvlane.control.lateral import ScheduledStateFeedback, lateral_controller
from lpvlane.lpv import Membership
from lpvlane.lpv.polytope import polytope_from_vertices
from lpvlane.synthesis import SynthesisSettings, certify, controller_dict
from lpvlane.synthesis.export import OnlineController

design_module = importlib.import_module("lpvlane.synthesis.design")  # the module, not design()

PROP = settings(max_examples=40, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


def hand_eta(rd: dict, theta: np.ndarray) -> np.ndarray:
    """eta = U_s' N(theta), N(theta) = (theta - offset) / scale, from the JSON numbers only."""
    off = np.asarray(rd["normalization"]["offset"], float)
    sc = np.asarray(rd["normalization"]["scale"], float)
    return ((np.asarray(theta, float) - off) / sc) @ np.asarray(rd["U_s"], float)


def test_design_vertices_are_the_reduction_vertices_in_order(j_reduced):
    red, rd, d, ctrl = j_reduced
    np.testing.assert_allclose(d.vertices_eta, red.vertices_eta, rtol=0, atol=0)
    np.testing.assert_allclose(d.vertices_theta, red.vertices_theta, rtol=1e-12)
    # theta_hat(eta_v) = offset + scale * (U_s eta_v), written out
    off = np.asarray(rd["normalization"]["offset"])
    sc = np.asarray(rd["normalization"]["scale"])
    us = np.asarray(rd["U_s"])
    np.testing.assert_allclose(d.vertices_theta, off + sc * (red.vertices_eta @ us.T),
                               rtol=1e-12)
    assert np.array_equal(np.asarray(ctrl.data["polytope"]["vertices_eta"]), d.vertices_eta)
    np.testing.assert_array_equal(ctrl.gains, d.gains)


def test_vertex_theta_schedules_exactly_that_vertex_gain(j_reduced):
    """At theta = vertex p (mapped back), xi = e_p and K = K_p: catches any vertex reordering."""
    red, rd, d, ctrl = j_reduced
    nv = d.vertices_theta.shape[0]
    n0 = ctrl.outside_count  # the controller object is shared by the session's tests
    for p in range(nv):
        th = d.vertices_theta[p]
        np.testing.assert_allclose(hand_eta(rd, th), d.vertices_eta[p], atol=1e-9)
        xi = ctrl.xi(th)
        np.testing.assert_allclose(xi, np.eye(nv)[p], atol=1e-8)
        np.testing.assert_allclose(ctrl.gain(th), d.gains[p], rtol=1e-7, atol=1e-12)
    assert ctrl.outside_count == n0


@PROP
@given(st.integers(0, 2**31 - 1))
def test_online_gain_is_convex_sum_with_design_membership(j_reduced, seed):
    red, rd, d, ctrl = j_reduced
    rng = np.random.default_rng(seed)
    nv = d.vertices_theta.shape[0]
    xi_true = rng.dirichlet(np.full(nv, 0.7))
    eta = xi_true @ d.vertices_eta
    th = red.theta_hat(eta)
    np.testing.assert_allclose(hand_eta(rd, th), eta, atol=1e-9)
    np.testing.assert_allclose(red.eta_of_theta(th), hand_eta(rd, th), atol=1e-12)
    # the reduction's fast path and its documented definition agree
    np.testing.assert_allclose(red.xi_of_theta(th), red.membership.coords(red.eta_of_theta(th)),
                               atol=1e-12)
    xi_online = ctrl.xi(th)
    # the point is reproduced (convex coordinates are unique only for a simplex)
    np.testing.assert_allclose(xi_online @ d.vertices_eta, eta, atol=1e-8)
    np.testing.assert_allclose(xi_online, red.xi_of_theta(th), atol=1e-10)
    if d.polytope_type != "box":
        np.testing.assert_allclose(xi_online, xi_true, atol=1e-8)
    k_ref = np.einsum("p,pij->ij", red.xi_of_theta(th), d.gains)
    np.testing.assert_allclose(ctrl.gain(th), k_ref, rtol=1e-9, atol=1e-12)
    # ... and the closed loop's ScheduledStateFeedback applies exactly that gain
    sf = ScheduledStateFeedback(ctrl, steer_limit_rad=10.0)
    x = random_state(rng)
    assert sf.steer(x, th) == pytest.approx(float((k_ref @ x)[0]), rel=1e-9, abs=1e-15)


def test_collected_samples_lie_inside_and_schedule_consistently(j_reduced, j_theta):
    red, rd, d, ctrl = j_reduced
    th = j_theta[::7]
    np.testing.assert_allclose(red.eta_of_theta(th), hand_eta(rd, th), atol=1e-10)
    before = ctrl.outside_count
    xi_b = ctrl.xi(th)
    assert ctrl.outside_count == before, "a collected sample fell outside the design polytope"
    mem = Membership(polytope_from_vertices(d.vertices_eta))
    np.testing.assert_allclose(xi_b, mem.coords_batch(hand_eta(rd, th)), atol=1e-10)
    k = ctrl.gain(th)
    np.testing.assert_allclose(k, np.einsum("np,pij->nij", xi_b, d.gains), rtol=1e-9)
    for i in range(0, len(th), max(1, len(th) // 10)):
        np.testing.assert_allclose(ctrl.gain(th[i]), k[i], rtol=1e-12)
    assert d.outside_count == 0 and d.n_samples == len(j_theta)


def test_outside_point_is_projected_and_counted(j_reduced):
    red, rd, d, ctrl = j_reduced
    centre = d.vertices_eta.mean(axis=0)
    far = centre + 50.0 * (d.vertices_eta[0] - centre)
    th = red.theta_hat(far)
    n0 = ctrl.outside_count
    xi = ctrl.xi(th)
    assert ctrl.outside_count == n0 + 1
    assert np.all(xi >= 0) and xi.sum() == pytest.approx(1.0)
    # far beyond vertex 0: the projection is vertex 0 itself
    np.testing.assert_allclose(xi, np.eye(len(xi))[0], atol=1e-9)


def _random_gain_synthesize(A, B, E, s, kind="", with_alpha_max=True):
    """Stand-in for the 32-vertex solve (12 s): distinct random gains per vertex, so that any
    permutation of the vertex order changes the scheduled gain. Everything else is real."""
    nv = A.shape[0]
    rng = np.random.default_rng(nv)
    k = rng.normal(0.0, 0.05, (nv, 1, 4))
    rep = certify(A, B, k, np.eye(4), 1.0, s.alpha, s.gamma)
    return {"gains": k, "P": np.eye(4), "tau": 1.0, "report": rep, "gamma": s.gamma,
            "gamma_max": None, "alpha_max": None, "compile_s": 0.0, "solve_s": 0.0,
            "lmi_count": 0, "solver": "test", "status": "test", "objective_value": None}


def test_lpv_full_schedules_the_theta_box_corners(j_box_reduction, j_lpv, j_vehicle, j_theta,
                                                  monkeypatch):
    red, rd = j_box_reduction
    monkeypatch.setattr(design_module, "synthesize", _random_gain_synthesize)
    d = design_module.design("lpv-full", rd, j_lpv, SynthesisSettings(), j_theta,
                             with_alpha_max=False)
    ctrl = OnlineController(json.loads(json.dumps(controller_dict(d, j_vehicle, rd))))
    lo = np.asarray(rd["theta_box"]["lower"])
    hi = np.asarray(rd["theta_box"]["upper"])
    nv = d.vertices_theta.shape[0]
    assert nv == 32
    for p in range(nv):
        bits = [(p >> i) & 1 for i in range(5)]  # lpv box order: bit i -> upper bound of axis i
        corner = np.where(bits, hi, lo)
        np.testing.assert_allclose(d.vertices_theta[p], corner, rtol=1e-12)
        np.testing.assert_allclose(ctrl.gain(corner), d.gains[p], rtol=1e-7, atol=1e-12)
    rng = np.random.default_rng(0)
    th = lo + rng.uniform(0, 1, (30, 5)) * (hi - lo)
    u = (th - lo) / (hi - lo)
    w = np.ones((30, nv))
    for p in range(nv):
        for i in range(5):
            w[:, p] *= u[:, i] if (p >> i) & 1 else 1 - u[:, i]
    np.testing.assert_allclose(ctrl.xi(th), w, atol=1e-10)
    np.testing.assert_allclose(ctrl.gain(th), np.einsum("np,pij->nij", w, d.gains), rtol=1e-9)
    assert ctrl.outside_count == 0
    # the design's own gamma_required used the same scheduling: no data sample outside
    assert d.outside_count == 0


def test_lateral_controller_from_file_matches_design(j_reduced, j_dir):
    red, rd, d, ctrl = j_reduced
    sf = lateral_controller(j_dir / f"reduced-{rd['polytope']['type']}.json", 0.3)
    th = d.vertices_theta[1]
    x = np.array([0.4, 0.0, 0.0, 0.0])
    expect = float((d.gains[1] @ x)[0])
    assert sf.steer(x, th) == pytest.approx(np.clip(expect, -0.3, 0.3), rel=1e-7)
