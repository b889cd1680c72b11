"""Curvature feed-forward: steady state of the scheduled model, checked by an independent solve."""

import numpy as np
import pytest

from lpvlane.control.feedforward import (MODEL_STATE_SIZE, REF_CURRENT, REF_STEADY,
                                         CurvatureFeedforward, FeedforwardSettings,
                                         curvature_at, feedforward_command,
                                         feedforward_model_step, feedforward_reference,
                                         pack_lpv)
from lpvlane.errors import ParameterError
from lpvlane.road.camera import LaneMeasurement
from lpvlane.vehicle import load_vehicle
from lpvlane.vehicle.lateral import lane_keeping_lpv, lateral_matrices

VEH = load_vehicle()
L = VEH.lookahead_m
COEF = pack_lpv(lane_keeping_lpv(VEH))


@pytest.mark.parametrize("vx, cf, cr, kappa", [
    (13.0, 7.4e4, 6.2e4, 1 / 80), (27.8, 6.0e4, 8.0e4, -1 / 600), (36.0, 1.2e5, 1.0e5, 1e-3)])
def test_closed_loop_steady_state_has_zero_offset(vx, cf, cr, kappa):
    theta = np.array([vx, cf, cf / vx, cr, cr / vx])
    out = np.zeros(5)
    assert feedforward_reference(COEF, theta, kappa, L, out)
    x_ss, d_ss = out[:4], out[4]
    a, b, e = lateral_matrices(VEH, vx, cf, cr)  # the direct (non-affine) form
    phi = np.array([vx * kappa, -L * kappa])
    for k in (np.array([-0.041, -0.0054, -0.141, 0.0009]),
              np.array([-0.141, -0.027, -0.369, -0.181])):
        d_ff = d_ss - k @ x_ss
        # Independent solve of the closed loop (A + B K) x + B d_ff + B_phi phi = 0.
        x = np.linalg.solve(a + b @ k[None, :], -(b[:, 0] * d_ff + e @ phi))
        e_y = x[0] - L * x[2] + 0.5 * L**2 * kappa  # chord term of the look-ahead point
        assert abs(e_y) < 1e-9
        assert x[3] == pytest.approx(vx * kappa, rel=1e-9)  # steady yaw rate
        assert np.allclose(x, x_ss, atol=1e-9)


def test_singular_model_gives_no_feedforward():
    theta = np.array([20.0, 0.0, 0.0, 6e4, 3e3])  # no front stiffness: delta has no effect
    out = np.ones(5)
    assert not feedforward_reference(COEF, theta, 0.01, L, out)
    assert np.all(out == 0.0)
    ff = CurvatureFeedforward(lane_keeping_lpv(VEH), L)
    x_ss, d_ss = ff.reference(theta, 0.01)
    assert d_ss == 0.0 and ff.singular == 1


def test_preview_curvature_from_the_camera_cubic():
    r = 200.0
    assert curvature_at(0.0, 0.0, 0.5 / r, 0.0, 0.0) == pytest.approx(1 / r)
    ff = CurvatureFeedforward(lane_keeping_lpv(VEH), L,
                              FeedforwardSettings(preview_s=0.3, curvature_filter_s=0.2),
                              latency_s=0.1)
    # Curvature growing along the view (a clothoid): the preview reads it 20 * 0.6 m ahead
    # (latency + preview + filter time), through the first-order low-pass.
    c3 = 1e-5
    frame = LaneMeasurement(0.0, 0, 0, 0, 0, 0, (0.0, 0.0, 0.0, c3), True)
    k1 = ff.preview_curvature(frame, 20.0, 0.01)
    assert k1 == pytest.approx(6 * c3 * 12.0 * 0.01 / 0.21, rel=1e-3)
    for _ in range(400):
        k = ff.preview_curvature(frame, 20.0, 0.01)
    assert k == pytest.approx(6 * c3 * 12.0, rel=1e-3)
    assert ff.preview_curvature(None, 20.0, 0.01) < k  # back towards 0 without a frame
    # Default: the low-pass follows the camera's noise spec (off for a noise-free camera).
    assert FeedforwardSettings().filter_time_s(0.0) == 0.0
    assert FeedforwardSettings().filter_time_s(0.05) == pytest.approx(0.5)


def test_reference_modes():
    theta = np.array([22.0, 1.0e5, 1.0e5 / 22.0, 1.1e5, 1.1e5 / 22.0])
    kp, kn = 1 / 150, 1 / 400
    ref_p, ref_n, out = np.zeros(5), np.zeros(5), np.zeros(5)
    assert feedforward_reference(COEF, theta, kp, L, ref_p)
    assert feedforward_reference(COEF, theta, kn, L, ref_n)
    assert feedforward_command(COEF, theta, kp, kn, L, REF_STEADY, out)
    assert np.array_equal(out, ref_p)
    # "current": the state reference of the curvature under the car, previewed steering.
    assert feedforward_command(COEF, theta, kp, kn, L, REF_CURRENT, out)
    assert np.allclose(out[:4], ref_n[:4], rtol=1e-12) and out[4] == pytest.approx(ref_p[4])
    # "model": starts at x_ss(kappa_now); on a constant bend the reference model (steering
    # lag 0.05 s, leak 0.5 s) settles at the equilibrium and stays there; a step of the
    # curvature moves it continuously (no jump), bounded.
    zr = np.zeros(MODEL_STATE_SIZE)
    assert feedforward_model_step(COEF, theta, kp, kn, L, 0.01, 0.05, 0.5, zr, out)
    assert np.allclose(out[:4], ref_n[:4]) and out[4] == pytest.approx(ref_p[4])
    first = out[:4].copy()
    assert feedforward_model_step(COEF, theta, kp, kp, L, 0.01, 0.05, 0.5, zr, out)
    assert np.max(np.abs(out[:4] - first)) < 0.2 * np.max(np.abs(ref_p[:4] - first))
    for _ in range(1500):
        assert feedforward_model_step(COEF, theta, kp, kp, L, 0.01, 0.05, 0.5, zr, out)
        assert np.max(np.abs(out[:4])) < 10 * np.max(np.abs(ref_p[:4]))
    assert np.allclose(out, ref_p, rtol=1e-6, atol=1e-9)
    bad = np.array([20.0, 0.0, 0.0, 6e4, 3e3])  # singular: reset and no feed-forward
    assert not feedforward_model_step(COEF, bad, kp, kp, L, 0.01, 0.05, 0.5, zr, out)
    assert np.all(zr == 0.0) and np.all(out == 0.0)


def test_bad_settings():
    with pytest.raises(ParameterError, match="preview_s"):
        FeedforwardSettings(preview_s=-1.0)
    with pytest.raises(ParameterError, match="reference"):
        FeedforwardSettings(reference="previewed")
    with pytest.raises(ParameterError, match="reference_leak_s"):
        FeedforwardSettings(reference_leak_s=0.0)
    with pytest.raises(ParameterError, match="latency_s"):
        CurvatureFeedforward(lane_keeping_lpv(VEH), L, latency_s=2.0)
