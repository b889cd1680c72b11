"""Limits and gains at the joins that an average-case run never exercises: the lane
estimator's alpha/beta correction on one frame, the feedback's steering clip, the plant's
steering-angle limit."""

from __future__ import annotations

import numpy as np
import pytest

from lpvlane.control.estimator import EstimatorSettings, LaneStateEstimator
from lpvlane.control.lateral import fixed_gain_controller
from lpvlane.plant import plant
from lpvlane.road.camera import LaneMeasurement
from lpvlane.vehicle import load_vehicle, preset_names


def _frame(t, e_y):
    return LaneMeasurement(t, e_y, 0.0, e_y, 0.0, 0.0, (e_y, 0.0, 0.0, 0.0), True)


@pytest.mark.parametrize("alpha, beta", [(0.7, 0.25), (0.4, 0.9)])
def test_estimator_one_frame_correction(alpha, beta):
    """Straight, no motion, a 1 cm jump between frames 0.05 s apart: e_y moves by alpha * res,
    de_y by beta / T * res (the alpha-beta filter)."""
    est = LaneStateEstimator(10.0, EstimatorSettings(alpha=alpha, beta=beta), 0.0, 0.01)
    f0 = _frame(0.0, 0.0)
    for k in range(5):
        x = est.update(k * 0.01, 0.01, f0, 0.0, 20.0)
    assert np.allclose(x, 0.0)
    x = est.update(0.05, 0.01, _frame(0.05, 0.01), 0.0, 20.0)
    assert x[0] == pytest.approx(alpha * 0.01, rel=1e-9)
    assert x[1] == pytest.approx(beta / 0.05 * 0.01, rel=1e-9)
    assert x[2] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("limit", [0.05, 0.3])
def test_feedback_clips_at_the_limit_exactly(limit):
    c = fixed_gain_controller(np.array([-1.0, 0.0, 0.0, 0.0]), limit)
    for e_y, expect in ((0.5 * limit, -0.5 * limit), (1.5 * limit, -limit),
                        (-1.5 * limit, limit), (-50 * limit, limit)):
        assert c.steer(np.array([e_y, 0.0, 0.0, 0.0]), np.zeros(5)) == pytest.approx(expect)
    assert c.stats.steer_saturations == 3 and c.stats.steps == 4


@pytest.mark.parametrize("name", preset_names())
def test_plant_steering_angle_limit(name):
    veh = load_vehicle(name)
    pl = plant(veh, min_speed_mps=0.5, max_abs_sideslip_rad=1.5)
    pl.reset(speed_mps=3.0)
    ro = pl.step(1.5 * veh.steer_max_rad, 400.0, 0.01)
    assert ro.steer_rate_radps == pytest.approx(veh.steer_rate_max_radps, rel=1e-9)
    t_full = veh.steer_max_rad / veh.steer_rate_max_radps
    ro = pl.step(1.5 * veh.steer_max_rad, 400.0, round(t_full + 1.0, 2))
    assert ro.steer_rad == pytest.approx(veh.steer_max_rad, rel=1e-6)
    assert ro.steer_rad <= veh.steer_max_rad * (1 + 1e-9)
