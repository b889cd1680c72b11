import dataclasses
import math

import numpy as np
import pytest

from lpvlane.errors import ParameterError, SimulationError
from lpvlane.experiments.collect import collection_controller
from lpvlane.road.presets import interchange
from lpvlane.sim import ClosedLoopSettings, run_metrics, simulate
from lpvlane.vehicle import load_tyre, load_vehicle

VEH = load_vehicle()
TYRE = load_tyre()


@pytest.fixture(scope="module")
def lqr_run():
    ctrl = collection_controller(VEH, TYRE, 50 / 3.6)
    return simulate(VEH, TYRE, interchange(), ctrl, ClosedLoopSettings(), name="lqr")


def test_lqr_keeps_the_lane_on_the_interchange(lqr_run):
    m = run_metrics(lqr_run)
    assert not m["left_lane"]
    assert m["stop_reason"] == "road_end"
    assert 0.0 < m["ey_max_m"] < 0.6
    # Roll-limited speed control: the roll stays near the 2 deg design limit.
    assert math.degrees(m["roll_max_rad"]) < 2.5
    # The car slows to the roll bound (about 48 km/h) in the curve.
    assert m["speed_min_mps"] == pytest.approx(13.37, abs=0.6)


def test_result_columns_and_estimates(lqr_run):
    for col in ("t_s", "e_y_m", "e_yL_m", "e_yL_est_m", "theta1", "cf_axle_nprad", "fz_fl_n",
                "steer_rad", "roll_rad", "speed_des_mps"):
        assert col in lqr_run.names
    err = lqr_run["e_yL_est_m"] - lqr_run["e_yL_m"]
    assert np.sqrt(np.mean(err[100:] ** 2)) < 0.05
    # Axle stiffness varies in the curve (roll and load transfer): that is the LPV's reason.
    cf = lqr_run["cf_axle_nprad"]
    assert (cf.max() - cf.min()) / cf.mean() > 0.02


def test_no_speed_control_rolls_more():
    ctrl = collection_controller(VEH, TYRE, 50 / 3.6)
    st = dataclasses.replace(ClosedLoopSettings(), speed_control=False)
    res = simulate(VEH, TYRE, interchange(), ctrl, st, cruise_speed_mps=60 / 3.6)
    assert run_metrics(res)["roll_max_rad"] > math.radians(2.5)


def test_bad_settings_and_failure_keep_the_log():
    with pytest.raises(ParameterError, match="control_rate_hz"):
        ClosedLoopSettings(control_rate_hz=3.0)

    class Broken:
        gains = np.array([[np.nan, 0, 0, 0]])

        def xi(self, theta):
            return np.ones(1)

    from lpvlane.control.lateral import ScheduledStateFeedback

    ctrl = ScheduledStateFeedback(Broken(), 0.5)
    with pytest.raises(SimulationError) as exc:
        simulate(VEH, TYRE, interchange(), ctrl, ClosedLoopSettings())
    assert "steering command" in str(exc.value)
    assert exc.value.result is not None


# --- issue #12 / #14 item 9: estimation, feed-forward, latency, lane bound, camera timeout ---

from lpvlane.control.lateral import fixed_gain_controller  # noqa: E402
from lpvlane.road.camera import CameraSettings  # noqa: E402
from lpvlane.road.presets import arc  # noqa: E402

#: The paper's LTI gains from `lpvlane reproduce` (almost no yaw damping; spins out with
#: uncompensated camera latency at 100 km/h, ../shared/notes/latency-probe.md).
PAPER_LTI = np.array([-0.041, -0.0054, -0.141, 0.0009])


def _curve100():
    return arc(radius_m=600.0, angle_deg=35.0, transition_m=60.0, approach_m=150.0,
               exit_m=100.0)


def test_feedforward_removes_the_steady_curve_offset(lqr_run):
    m_ff = run_metrics(lqr_run)  # default loop: estimated scheduling + feed-forward
    assert lqr_run.meta["scheduling"] == "estimated" and lqr_run.meta["feedforward"]
    ctrl = collection_controller(VEH, TYRE, 50 / 3.6)
    paper = ClosedLoopSettings(scheduling="true", feedforward=False)
    m0 = run_metrics(simulate(VEH, TYRE, interchange(), ctrl, paper))
    assert m0["ey_steady_curve_max_m"] > 0.1
    assert m_ff["ey_steady_curve_max_m"] <= 0.05
    assert m_ff["ey_rms_m"] < 0.5 * m0["ey_rms_m"]
    # Logged: the estimate, the scheduling actually used and the feed-forward part.
    assert np.array_equal(lqr_run["cf_sched_nprad"], lqr_run["cf_est_nprad"])
    assert np.max(np.abs(lqr_run["steer_ff_rad"])) > 0.01
    assert m_ff["cf_est_curve_rms_rel"] < 0.15 and m_ff["cr_est_curve_rms_rel"] < 0.15


def test_latency_compensation_keeps_the_paper_gains_on_the_road():
    ctrl = fixed_gain_controller(PAPER_LTI, VEH.steer_max_rad, "paper-lti")

    def run(latency_s, **kw):
        st = ClosedLoopSettings(speed_control=False, feedforward=False,
                                camera=CameraSettings(latency_s=latency_s), **kw)
        return run_metrics(simulate(VEH, TYRE, _curve100(), ctrl, st, cruise_speed_mps=100 / 3.6))

    ref = run(0.0)["ey_rms_m"]
    for kw in ({}, {"assumed_latency_s": 0.07}, {"assumed_latency_s": 0.13}):
        m = run(0.1, **kw)
        assert m["stop_reason"] == "road_end" and m["ey_rms_m"] <= 1.15 * ref, kw
    with pytest.raises(SimulationError, match="side slip|diverged"):
        run(0.1, latency_compensation=False)


def test_lane_bound_stops_the_run():
    zero = fixed_gain_controller(np.zeros(4), VEH.steer_max_rad, "none")
    st = ClosedLoopSettings(feedforward=False, lane_bound_m=2.0)
    res = simulate(VEH, TYRE, interchange(), zero, st)
    m = run_metrics(res)
    assert m["stop_reason"] == "lane_bound" and m["left_lane"]
    assert 1.5 < m["ey_max_m"] <= 2.0 + 0.2


def test_camera_timeout_and_slow_camera():
    with pytest.raises(ParameterError) as exc:
        ClosedLoopSettings(camera=CameraSettings(rate_hz=0.001))
    assert "camera.rate_hz" in str(exc.value) and "\n" not in str(exc.value)
    # Frames stop near the road end (fewer than 6 lane points in view): an error, not a drive.
    st = ClosedLoopSettings(end_margin_m=0.0, camera_timeout_s=0.2)
    ctrl = collection_controller(VEH, TYRE, 50 / 3.6)
    with pytest.raises(SimulationError, match="no camera frame") as exc:
        simulate(VEH, TYRE, _curve100(), ctrl, st, cruise_speed_mps=100 / 3.6)
    assert exc.value.result is not None and len(exc.value.result) > 100


@pytest.mark.parametrize("kw, field", [
    ({"assumed_latency_s": -0.1}, "assumed_latency_s"), ({"assumed_latency_s": 1.5}, "assumed_latency_s"),
    ({"scheduling": "cheat"}, "scheduling"), ({"feedforward": "no"}, "feedforward"),
    ({"lane_bound_m": 0.0}, "lane_bound_m"), ({"camera_timeout_s": -1.0}, "camera_timeout_s"),
])
def test_bad_loop_settings_are_one_line(kw, field):
    with pytest.raises(ParameterError) as exc:
        ClosedLoopSettings(**kw)
    assert field in str(exc.value) and "\n" not in str(exc.value)


def test_stiffness_estimator_nan_falls_back_without_crashing(monkeypatch):
    from lpvlane.control import stiffness

    orig = stiffness.StiffnessEstimator.update
    calls = {"n": 0}

    def corrupt(self, *a, **kw):
        calls["n"] += 1
        if calls["n"] == 1500:  # in the curve
            self.state[stiffness.SS_GF] = np.nan
        return orig(self, *a, **kw)

    monkeypatch.setattr(stiffness.StiffnessEstimator, "update", corrupt)
    ctrl = collection_controller(VEH, TYRE, 50 / 3.6)
    res = simulate(VEH, TYRE, interchange(), ctrl, ClosedLoopSettings(), engine="python")
    assert res.meta["stop_reason"] == "road_end"
    assert res.meta["stiffness_fallbacks"] == 1
    assert np.all(np.isfinite(res["cf_est_nprad"]))
