"""Lane-state estimator: latency compensation with matched and mismatched assumed latency."""

import math

import numpy as np
import pytest

from lpvlane.control.estimator import EstimatorSettings, LaneStateEstimator
from lpvlane.errors import ParameterError
from lpvlane.road.camera import LaneMeasurement

DT = 0.01
VX = 25.0
L = 10.0
TRUE_LATENCY = 0.1
PERIOD = 0.05


def _truth(t):
    """Weaving on a straight lane: r = A sin(w t), v_y = 0 (exact small-angle kinematics)."""
    a, w = 0.05, 2 * math.pi * 0.5
    r = a * math.sin(w * t)
    e_psi = a / w * (1.0 - math.cos(w * t))
    e_y = VX * a / w * (t - math.sin(w * t) / w)
    # e_y, de_y, e_psi, e_yL, r, a_y
    return e_y, VX * math.sin(e_psi), e_psi, e_y + L * math.sin(e_psi), r, VX * r


def _frame(tc):
    """Camera frame captured at ``tc``: the straight lane centre in the body frame."""
    e_y, _, e_psi, e_yl, _, _ = _truth(tc)
    coef = (-e_y / math.cos(e_psi), -math.tan(e_psi), 0.0, 0.0)
    return LaneMeasurement(tc, e_y, e_psi, e_yl, e_psi, 0.0, coef, True)


def _run(assumed_s, use_ay=True, n=600):
    est = LaneStateEstimator(L, EstimatorSettings(use_lateral_acceleration=use_ay),
                             latency_s=assumed_s, dt_s=DT)
    err = []
    for k in range(n):
        t = k * DT
        kc = math.floor((t - TRUE_LATENCY) / PERIOD + 1e-9)
        frame = None
        if kc >= 0:
            frame = _frame(kc * PERIOD)
        e_y, de_y, e_psi, e_yl, r, ay = _truth(t)
        x = est.update(t, DT, frame, r, VX, ay)
        if t > 1.5:
            err.append(x[0] - e_yl)
    return float(np.sqrt(np.mean(np.square(err))))


def test_compensation_removes_most_of_the_latency_error():
    none = _run(0.0)
    matched = _run(TRUE_LATENCY)
    assert none > 0.05  # 100 ms at 25 m/s with a weaving car: decimetres
    assert matched < 0.1 * none
    # Mismatched assumed latency: still much better than none, worse than matched.
    for assumed in (0.06, 0.14):
        mis = _run(assumed)
        assert matched < mis < 0.6 * none
    # Without a_y (de_y held between frames) the compensation helps less.
    assert matched < _run(TRUE_LATENCY, use_ay=False)


def test_latency_setting_out_of_range_is_one_line():
    for bad in (-0.01, 1.5, float("nan")):
        with pytest.raises(ParameterError) as exc:
            LaneStateEstimator(L, latency_s=bad)
        assert "latency_s" in str(exc.value) and "\n" not in str(exc.value)
    with pytest.raises(ParameterError, match="use_lateral_acceleration"):
        EstimatorSettings(use_lateral_acceleration="yes")
