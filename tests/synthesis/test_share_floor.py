"""Optional feed-forward-share floor of lpv-reduced-robust (issue #10, session 12): the shaped
gains meet the floor, move only the e_yL column, and are certified anew (numpy, verify)."""

from __future__ import annotations

import numpy as np
import pytest

from synthesis_data import make_reduction, make_theta

from lpvlane.errors import ParameterError
from lpvlane.synthesis import SynthesisSettings, controller_dict, verify_controller_json
from lpvlane.synthesis.design import design
from lpvlane.synthesis.share_floor import shaped_gains, share_points, shares
from lpvlane.vehicle import lane_keeping_lpv, load_vehicle

FAST = SynthesisSettings(delay_margin_max_s=0.04, alpha_search_max=2.0)


@pytest.fixture(scope="module")
def setup():
    veh = load_vehicle("bmw_320i")
    theta = make_theta(200)
    return veh, lane_keeping_lpv(veh), theta, make_reduction(theta, m=1)


@pytest.mark.parametrize("changes", [
    {"robust_share_min": 1.5}, {"robust_share_min": float("nan")},
    {"robust_share_speed_mps": (20.0, 10.0)}, {"robust_share_speed_mps": (1.0, 2.0, 3.0)},
    {"robust_share_speed_mps": (-1.0, 5.0)}, {"robust_share_speed_mps": (True, 30.0)},
    {"robust_share_speed_mps": (10.0, 120.0)}])
def test_settings_rejected(changes):
    with pytest.raises(ParameterError, match="robust_share"):
        SynthesisSettings(**changes)


def test_settings_band_from_toml_list_is_a_tuple():
    s = SynthesisSettings.from_dict({"robust_share_min": 0.3, "robust_share_speed_mps": [12, 20]})
    assert s.robust_share_speed_mps == (12.0, 20.0)
    assert hash(s) == hash(s.replace())                    # stays hashable
    assert SynthesisSettings().robust_share_min is None     # off by default


def test_shaped_gains_meet_the_floor_moving_only_eyl(setup):
    veh, lpv, theta, red = setup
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


def test_design_with_floor_is_certified_and_verified(setup):
    veh, lpv, theta, red = setup
    base = design("lpv-reduced-robust", red, lpv, FAST, theta, with_alpha_max=False)
    assert "share_floor" not in base.extra
    d = design("lpv-reduced-robust", red, lpv, FAST.replace(robust_share_min=0.5), theta,
               with_alpha_max=False)
    rec = d.extra["share_floor"]
    assert rec["applied"] and rec["status"] == "certified"
    assert rec["rho_before_min"] < 0.5 <= rec["rho_after_min"] + 1e-6
    assert d.certified
    g0, g1 = np.asarray(rec["gains_before"]), d.gains.reshape(-1, 4)
    assert np.allclose(g0[:, 1:], g1[:, 1:]) and not np.allclose(g0[:, 0], g1[:, 0])
    assert not np.allclose(d.P, base.P)                    # certified with its own P
    data = controller_dict(d, veh, red)
    assert data["share_floor"]["applied"] is True
    rep = verify_controller_json(data)
    assert rep.certified, rep.reasons
    # tampered gains (e_yL gain x5) with the file's P: the numpy re-check fails
    forged = dict(data, gains=(np.asarray(data["gains"]) * np.array([5.0, 1, 1, 1])).tolist())
    assert not verify_controller_json(forged).certified


def test_unreachable_floor_takes_a_certified_step_or_keeps_the_design(setup):
    veh, lpv, theta, red = setup
    d = design("lpv-reduced-robust", red, lpv, FAST.replace(robust_share_min=0.99), theta,
               with_alpha_max=False)
    rec = d.extra["share_floor"]
    assert d.certified
    if rec["applied"]:
        assert rec["status"].startswith("certified")
        assert rec["rho_after_min"] > rec["rho_before_min"]
    assert verify_controller_json(controller_dict(d, veh, red)).certified


def test_no_data_in_the_band_leaves_the_design(setup):
    veh, lpv, theta, red = setup
    s = FAST.replace(robust_share_min=0.5, robust_share_speed_mps=(80.0, 100.0))
    d = design("lpv-reduced-robust", red, lpv, s, theta, with_alpha_max=False)
    rec = d.extra["share_floor"]
    assert rec["applied"] is False and "no data point" in rec["status"]
    base = design("lpv-reduced-robust", red, lpv, FAST, theta, with_alpha_max=False)
    assert np.allclose(d.gains, base.gains)
