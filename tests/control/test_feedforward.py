"""Curvature feed-forward: steady state of the scheduled model, checked by an independent solve."""

import numpy as np
import pytest

from lpvlane.control.feedforward import (REF_CURRENT, REF_INVERSE, REF_STEADY,
                                         CurvatureFeedforward, FeedforwardSettings,
                                         chord_offset, chord_slope, curvature_and_rate,
                                         curvature_at, feedforward_command,
                                         feedforward_reference, pack_lpv)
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
        e_y = x[0] - L * x[2] + chord_offset(L, kappa)  # chord term of the look-ahead point
        assert abs(e_y) < 1e-9
        assert x[3] == pytest.approx(vx * kappa, rel=1e-9)  # steady yaw rate
        assert np.allclose(x, x_ss, atol=1e-9)


@pytest.mark.parametrize("radius_m, sign", [(40.0, 1.0), (80.0, -1.0), (600.0, 1.0)])
def test_chord_term_is_the_lane_offset_of_the_lookahead_point(radius_m, sign):
    """A car on the lane centre of a circle, heading along it: the exact e_yL of its
    look-ahead point (the road's Frenet projection, as the loop logs it) is -chord_offset;
    the small-curvature (L^2/2) kappa is 19 mm off at R = 40 m."""
    from lpvlane.road.geometry import Arc, Road

    kappa = sign / radius_m
    road = Road([Arc(length_m=200.0, radius_m=radius_m,
                     direction="left" if sign > 0 else "right")])
    s0 = 50.0
    (x, y), psi = road.position(s0), float(road.heading(s0))
    pr = road.project_fast(x + L * np.cos(psi), y + L * np.sin(psi), psi, s0 + L)
    assert pr.lateral_m == pytest.approx(-chord_offset(L, kappa), abs=2e-6)
    if radius_m == 40.0:
        assert abs(pr.lateral_m + 0.5 * L**2 * kappa) > 0.018
    h = 1e-7
    assert chord_slope(L, kappa) == pytest.approx(
        (chord_offset(L, kappa + h) - chord_offset(L, kappa - h)) / (2 * h), rel=1e-6)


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
    assert feedforward_command(COEF, theta, kp, kn, 0.0, L, 0.05, REF_STEADY, out)
    assert np.array_equal(out, ref_p)
    # "current": the state reference of the curvature under the car, previewed steering.
    assert feedforward_command(COEF, theta, kp, kn, 0.0, L, 0.05, REF_CURRENT, out)
    assert np.allclose(out[:4], ref_n[:4], rtol=1e-12) and out[4] == pytest.approx(ref_p[4])
    # "inverse": without a curvature rate it is the equilibrium; on a ramp kappa = a t the
    # linear model (independent matrices, steering lag 0.05 s) driven by delta_ff follows the
    # lane to second order and its state is x_ref (the camera's e_yL has the chord term).
    assert feedforward_command(COEF, theta, kn, kn, 0.0, L, 0.05, REF_INVERSE, out)
    assert np.allclose(out, ref_n, rtol=1e-9, atol=1e-15)
    a, b, e = lateral_matrices(VEH, theta[0], theta[1], theta[3])
    rate, tau, dt = 0.004, 0.05, 1e-3
    x, d_act, worst = np.zeros(4), 0.0, 0.0
    for k in range(2500):
        kap = rate * k * dt
        assert feedforward_command(COEF, theta, 0.0, kap, rate, L, tau, REF_INVERSE, out)
        d_act += dt / tau * (out[4] - d_act)
        x = x + dt * (a @ x + b[:, 0] * d_act + e @ np.array([theta[0] * kap, -L * kap]))
        worst = max(worst, abs(x[0] - L * x[2]))
    cam = x - np.array([chord_offset(L, kap + rate * dt), 0.0, 0.0, 0.0])  # camera e_yL
    assert worst < 0.01 and np.allclose(cam, out[:4], atol=2e-3)
    ref_s = np.zeros(5)
    assert feedforward_reference(COEF, theta, kap, L, ref_s)  # the static one lags far more
    x, d_act = np.zeros(4), 0.0
    for k in range(2500):
        kap = rate * k * dt
        assert feedforward_reference(COEF, theta, kap, L, ref_s)
        d_act += dt / tau * (ref_s[4] - d_act)
        x = x + dt * (a @ x + b[:, 0] * d_act + e @ np.array([theta[0] * kap, -L * kap]))
    assert abs(x[0] - L * x[2]) > 10 * worst
    k, dk = curvature_and_rate(0.0, 0.0, 0.0, 1e-5, 8.0, 20.0)
    assert k == pytest.approx(6e-5 * 8.0, rel=1e-4) and dk == pytest.approx(20.0 * 6e-5, rel=1e-3)


def test_bad_settings():
    with pytest.raises(ParameterError, match="preview_s"):
        FeedforwardSettings(preview_s=-1.0)
    with pytest.raises(ParameterError, match="reference"):
        FeedforwardSettings(reference="previewed")
    with pytest.raises(ParameterError, match="reference_lead_s"):
        FeedforwardSettings(reference_lead_s=-0.1)
    with pytest.raises(ParameterError, match="latency_s"):
        CurvatureFeedforward(lane_keeping_lpv(VEH), L, latency_s=2.0)


def test_design_reference_resolves_per_controller():
    """The loop's default reference "design" takes the controller's own (controller.json
    ``feedforward``), "steady" without one; an explicit reference overrides every controller;
    a bad entry is a one-line error naming the key."""
    from lpvlane.control.feedforward import resolve_reference
    from lpvlane.control.lateral import fixed_gain_controller
    from lpvlane.sim import ClosedLoopSettings

    k = np.array([-0.04, -0.005, -0.14, -0.006])
    plain = fixed_gain_controller(k, 0.5)
    own = fixed_gain_controller(k, 0.5)
    own.feedforward = {"reference": "current", "reference_lead_s": 0.2}
    st = ClosedLoopSettings()
    assert st.feedforward_tuning.reference == "design"
    ft = resolve_reference(st, own).feedforward_tuning
    assert (ft.reference, ft.reference_lead(), ft.reference_mode) == ("current", 0.2, REF_CURRENT)
    ft = resolve_reference(st, plain).feedforward_tuning
    assert (ft.reference, ft.reference_lead(), ft.reference_mode) == ("steady", 0.0, REF_STEADY)
    explicit = ClosedLoopSettings(feedforward_tuning=FeedforwardSettings(reference="steady"))
    assert resolve_reference(explicit, own) is explicit
    own.feedforward = {"reference": "current", "reference_lead_s": -0.1}
    with pytest.raises(ParameterError, match="feedforward.reference_lead_s"):
        resolve_reference(st, own)


def test_design_preview_resolves_per_controller_only_when_asked():
    """``preview_source = "design"`` (the default) takes the controller's own
    ``feedforward.preview_s`` (the loop's ``preview_s`` without one); ``"loop"`` ignores it;
    a bad stored
    preview is a one-line error naming the key; a bad source is refused at construction."""
    from lpvlane.control.feedforward import resolve_reference
    from lpvlane.control.lateral import fixed_gain_controller
    from lpvlane.sim import ClosedLoopSettings

    k = np.array([-0.04, -0.005, -0.14, -0.006])
    own = fixed_gain_controller(k, 0.5)
    own.feedforward = {"reference": "steady", "reference_lead_s": 0.0, "preview_s": 0.1}
    plain = fixed_gain_controller(k, 0.5)
    assert ClosedLoopSettings().feedforward_tuning.preview_source == "design"
    loop = ClosedLoopSettings(feedforward_tuning=FeedforwardSettings(preview_source="loop"))
    assert resolve_reference(loop, own).feedforward_tuning.preview_s == 0.15
    design = ClosedLoopSettings(feedforward_tuning=FeedforwardSettings(
        preview_s=0.2, preview_source="design"))
    assert resolve_reference(design, own).feedforward_tuning.preview_s == 0.1
    assert resolve_reference(design, plain).feedforward_tuning.preview_s == 0.2
    for bad in (3.0, -0.1, "0.1", True):
        own.feedforward = {"reference": "steady", "preview_s": bad}
        with pytest.raises(ParameterError, match="feedforward.preview_s"):
            resolve_reference(design, own)
    with pytest.raises(ParameterError, match="preview_source"):
        FeedforwardSettings(preview_source="controller")
