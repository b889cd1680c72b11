"""Gentle-road gains of lpv-reduced-robust (issue #10, session 12): the shaped gains meet the
feed-forward-share floor, move only the e_yL column, and share one new P with the design's
gains (numpy, verify); the design's yaw-rate observer entry."""

from __future__ import annotations

import numpy as np
import pytest

from lpvlane.errors import ParameterError
from lpvlane.synthesis import SynthesisSettings, controller_dict, verify_controller_json
from lpvlane.synthesis.design import design
from lpvlane.synthesis.share_floor import shaped_gains, share_points, shares

FAST = SynthesisSettings(delay_margin_max_s=0.04, alpha_search_max=2.0)



@pytest.mark.parametrize("changes", [
    {"robust_share_min": 1.5}, {"robust_share_min": float("nan")},
    {"robust_share_speed_mps": (20.0, 10.0)}, {"robust_share_speed_mps": (1.0, 2.0, 3.0)},
    {"robust_share_speed_mps": (-1.0, 5.0)}, {"robust_share_speed_mps": (True, 30.0)},
    {"robust_share_speed_mps": (10.0, 120.0)}, {"robust_share_ay_mps2": (2.0, 1.0)},
    {"robust_yaw_observer_gain": 11.0}, {"robust_yaw_observer_tau_s": 0.0},
    {"robust_yaw_observer_dead_band": -0.1}, {"robust_yaw_observer_authority": 1.5}])
def test_settings_rejected(changes):
    with pytest.raises(ParameterError, match="robust_"):
        SynthesisSettings(**changes)


def test_settings_band_from_toml_list_is_a_tuple():
    s = SynthesisSettings.from_dict({"robust_share_min": 0.3, "robust_share_speed_mps": [12, 20]})
    assert s.robust_share_speed_mps == (12.0, 20.0)
    assert hash(s) == hash(s.replace())                    # stays hashable
    d = SynthesisSettings()
    # the defaults: gentle gains on, the yaw observer opt-in (section 16)
    assert d.robust_share_min == 0.3 and d.robust_yaw_observer_gain is None


def test_shaped_gains_meet_the_floor_moving_only_eyl(robust_setup):
    veh, lpv, theta, red = robust_setup
    # xi: a two-vertex schedule linear in speed (any convex coordinates will do here)
    th = theta[theta[:, 0] <= 22.0]                        # the band where rho crosses zero
    v = th[:, 0]
    w = (v - v.min()) / (v.max() - v.min())
    xi = np.stack([1.0 - w, w], axis=1)
    xi, x1, d1 = share_points(lpv, th, xi, veh.lookahead_m)
    k0 = np.array([[[-0.09, -0.01, -0.3, -0.02]], [[-0.08, -0.01, -0.2, -0.01]]])
    rho0 = shares(k0, xi, x1, d1)
    target = float(np.quantile(rho0, 0.5))
    k1, status = shaped_gains(k0, xi, x1, d1, target, np.array(FAST.state_scale))
    assert k1 is not None, status
    rho1 = shares(k1, xi, x1, d1)
    assert rho1.min() >= target - 1e-6
    assert np.allclose(k1[:, 1:], k0.reshape(-1, 4)[:, 1:])  # only the e_yL gains move
    assert np.all(k1[:, 0] >= k0.reshape(-1, 4)[:, 0] - 1e-9)  # toward less position feedback
    # a floor that would need a reversed (positive) position gain: infeasible
    k2, status = shaped_gains(k0, xi, x1, d1, 50.0, np.array(FAST.state_scale))
    assert k2 is None and "infeasible" in status


def test_design_with_gentle_gains_is_certified_and_verified(robust_setup):
    veh, lpv, theta, red = robust_setup
    off = FAST.replace(robust_share_min=None, robust_yaw_observer_gain=None)
    base = design("lpv-reduced-robust", red, lpv, off, theta, with_alpha_max=False)
    assert base.extra.get("gain_blend") is None and base.extra.get("yaw_observer") is None
    s = FAST.replace(robust_share_min=0.5, robust_yaw_observer_gain=2.0)
    d = design("lpv-reduced-robust", red, lpv, s, theta, with_alpha_max=False)
    rec = d.extra["gain_blend"]
    assert rec["applied"] and rec["status"] == "certified"
    assert rec["rho_before_min"] < 0.5 <= rec["rho_after_min"] + 1e-6
    assert d.certified
    assert np.allclose(d.gains, base.gains)                # the curve gains are the design's
    gg = np.asarray(rec["gains_gentle"]).reshape(-1, 4)
    g0 = base.gains.reshape(-1, 4)
    assert np.allclose(gg[:, 1:], g0[:, 1:]) and not np.allclose(gg[:, 0], g0[:, 0])
    assert not np.allclose(d.P, base.P)                    # one new P for both sets
    data = controller_dict(d, veh, red)
    assert data["gain_blend"]["ay_mps2"] == [1.0, 1.8]
    assert data["yaw_observer"]["gain"] == 2.0
    rep = verify_controller_json(data)
    assert rep.certified, rep.reasons
    # tampered gentle gains (e_yL gain x5) with the file's P: the numpy re-check fails
    bad = np.asarray(data["gain_blend"]["gains_gentle"]) * np.array([5.0, 1, 1, 1])
    forged = dict(data, gain_blend=dict(data["gain_blend"], gains_gentle=bad.tolist()))
    r2 = verify_controller_json(forged)
    assert not r2.certified and any("gain_blend" in x for x in r2.reasons)
    forged = dict(data, gain_blend=dict(data["gain_blend"], ay_mps2=[2.0, 1.0]))
    assert not verify_controller_json(forged).certified
    forged = dict(data, yaw_observer={"gain": 50.0, "dead_band_rel": 0.0, "tau_s": 0.3})
    assert not verify_controller_json(forged).certified
    # the online controller carries both elements
    from lpvlane.control.lateral import lateral_controller
    ctrl = lateral_controller(data, veh.steer_max_rad)
    assert ctrl.blend_ay_mps2 == (1.0, 1.8) and ctrl.yaw_observer["gain"] == 2.0
    assert ctrl.yaw_observer["model"]["mass_kg"] == data["vehicle"]["mass_kg"]  # the design's
    assert ctrl.yaw_observer["authority_rel"] == s.robust_yaw_observer_authority
    assert ctrl.blend_weight(20.0, 0.5 / 400) == 0.0 and ctrl.blend_weight(20.0, 1 / 200) == 1.0
    assert np.allclose(ctrl.blended_gains(0.0), gg) and np.allclose(ctrl.blended_gains(1.0), g0)


def test_unreachable_floor_takes_a_certified_step_or_keeps_the_design(robust_setup):
    veh, lpv, theta, red = robust_setup
    d = design("lpv-reduced-robust", red, lpv, FAST.replace(robust_share_min=0.99), theta,
               with_alpha_max=False)
    rec = d.extra["gain_blend_status"]
    assert d.certified
    if rec["applied"]:
        assert rec["status"].startswith("certified")
        assert rec["rho_after_min"] > rec["rho_before_min"]
    assert verify_controller_json(controller_dict(d, veh, red)).certified


def test_no_data_in_the_band_leaves_the_design(robust_setup):
    veh, lpv, theta, red = robust_setup
    s = FAST.replace(robust_share_min=0.5, robust_share_speed_mps=(80.0, 100.0))
    d = design("lpv-reduced-robust", red, lpv, s, theta, with_alpha_max=False)
    rec = d.extra["gain_blend_status"]
    assert rec["applied"] is False and "no data point" in rec["status"]
    assert d.extra["gain_blend"] is None
    base = design("lpv-reduced-robust", red, lpv, FAST.replace(robust_share_min=None), theta,
                  with_alpha_max=False)
    assert np.allclose(d.gains, base.gains) and np.allclose(d.P, base.P)
