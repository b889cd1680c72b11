"""Online axle-stiffness estimator: convergence on a curve, gating, bounds, NaN fallback."""

import dataclasses
import math

import numpy as np
import pytest

from lpvlane.control.stiffness import (SS_GF, SS_GR, SS_PFF, StiffnessEstimator,
                                       StiffnessSettings, nominal_axle_stiffness)
from lpvlane.errors import ParameterError
from lpvlane.road.presets import arc
from lpvlane.sim import ClosedLoopSettings, run_metrics, simulate
from lpvlane.sim.metrics import steady_curve_mask
from lpvlane.experiments.collect import collection_controller
from lpvlane.vehicle import load_tyre, load_vehicle

VEH = load_vehicle()
TYRE = load_tyre()
CF0, CR0 = nominal_axle_stiffness(VEH, TYRE)


def test_nominal_is_the_static_load_stiffness_of_the_unscaled_tyre():
    worn = TYRE.scaled(stiffness_scale=0.8)
    assert nominal_axle_stiffness(VEH, worn) == (CF0, CR0)
    assert 3e4 < CF0 < 3e5 and 3e4 < CR0 < 3e5
    assert nominal_axle_stiffness(VEH, TYRE, StiffnessSettings(cf_nominal_nprad=9e4))[0] == 9e4


def test_converges_to_the_true_axle_stiffness_on_a_curve():
    # The plant's tyres are 20 % softer than specified: the nominal is 25 % off.
    worn = TYRE.scaled(stiffness_scale=0.8)
    road = arc(radius_m=150.0, angle_deg=120.0, transition_m=40.0, approach_m=100.0,
               exit_m=60.0)
    ctrl = collection_controller(VEH, worn, 60 / 3.6)
    st = ClosedLoopSettings(speed_control=False, feedforward=False)
    res = simulate(VEH, worn, road, ctrl, st, cruise_speed_mps=60 / 3.6, engine="python")
    m = run_metrics(res)
    assert res["cf_axle_nprad"][-1] < 0.85 * CF0  # the truth is far from the nominal
    assert m["cf_est_curve_rms_rel"] < 0.15 and m["cr_est_curve_rms_rel"] < 0.15
    # On the steady arc (3 s after its start, until the car reacts to the exit clothoid
    # 3 s before its end) the estimate is within 5 % of the truth.
    steady = steady_curve_mask(res["t_s"], res["kappa_road_1pm"])
    steady &= res["t_s"] < res["t_s"][steady][-1] - 3.0
    assert steady.sum() > 300
    for ax in ("cf", "cr"):
        rel = res[f"{ax}_est_nprad"][steady] / res[f"{ax}_axle_nprad"][steady] - 1
        assert np.max(np.abs(rel)) < 0.05
    assert m["stiffness_updates"] > 100 and m["stiffness_fallbacks"] == 0


def _feed(est, n, ay=0.0, r=0.0, steer=0.0, vx=20.0):
    out = None
    for _ in range(n):
        out = est.update(0.01, r, ay, steer, vx, 0.0, 0.0, True)
    return out


def test_no_update_on_a_straight_or_at_low_lateral_acceleration():
    est = StiffnessEstimator(VEH, CF0, CR0)
    assert _feed(est, 500) == (CF0, CR0)
    _feed(est, 500, ay=0.3, r=0.015, steer=0.005)  # 0.03 g < ay_min_mps2
    assert est.updates == 0 and est.estimate_nprad == (CF0, CR0)


def test_nan_falls_back_to_nominal_and_is_counted():
    est = StiffnessEstimator(VEH, CF0, CR0)
    _feed(est, 300, ay=2.0, r=0.1, steer=0.03)
    assert est.updates > 0 and est.estimate_nprad != (CF0, CR0)
    est.state[SS_PFF] = math.nan  # a diverged covariance
    assert _feed(est, 1) == (CF0, CR0)
    assert est.fallbacks == 1
    # Non-finite sensor samples are skipped (the filters keep their last values).
    cf, cr = _feed(est, 50, ay=math.nan, r=0.1, steer=0.03)
    assert math.isfinite(cf) and math.isfinite(cr) and est.fallbacks == 1


def test_bounds_clip_and_count():
    est = StiffnessEstimator(VEH, CF0, CR0, StiffnessSettings(bound_low_rel=0.9,
                                                              bound_high_rel=1.1))
    # Steering far more than a linear tyre at the nominal stiffness needs: very soft tyres.
    cf, cr = _feed(est, 500, ay=2.0, r=0.1, steer=0.2)
    assert 0.9 * CF0 - 1e-6 <= cf <= 1.1 * CF0 + 1e-6 and est.bound_hits > 0


@pytest.mark.parametrize("kw, field", [
    ({"bound_low_rel": 1.2}, "bound_low_rel"), ({"bound_high_rel": 0.8}, "bound_high_rel"),
    ({"ay_min_mps2": -1.0}, "ay_min_mps2"), ({"cf_nominal_nprad": -5.0}, "cf_nominal_nprad"),
    ({"use_lateral_velocity": 1}, "use_lateral_velocity"),
    ({"vy_transient_ay_min_mps2": -0.5}, "vy_transient_ay_min_mps2"),
    ({"vy_transient_rate_1ps": -1.0}, "vy_transient_rate_1ps"),
    ({"prior_correlation": 1.0}, "prior_correlation"),
])
def test_bad_settings_are_one_line_errors(kw, field):
    with pytest.raises(ParameterError) as exc:
        StiffnessSettings(**kw)
    msg = str(exc.value)
    assert field in msg and "\n" not in msg
    if field.startswith("bound"):
        assert "nominal" in msg


def test_no_update_in_transients_only_in_steady_cornering():
    # A lane-change-like yaw motion (0.25 Hz, a_y up to 1.5 m/s^2): quasi-static model
    # errors, no update; then the same yaw rate held: steady cornering, updates.
    est = StiffnessEstimator(VEH, CF0, CR0)
    vx, t = 20.0, np.arange(0.0, 8.0, 0.01)
    for tk in t:
        r = 0.075 * math.sin(2 * math.pi * 0.25 * tk)
        est.update(0.01, r, vx * r, 0.0, vx, 0.0, 0.0, True)
    assert est.updates == 0
    _feed(est, 300, ay=1.5, r=0.075, steer=0.012)
    assert est.updates > 100


def test_load_scheduled_nominal_follows_the_braking_load_transfer():
    # Braking at 1.5 m/s^2 on a straight moves load to the front axle: the nominal (and the
    # estimate, no update) is the spec tyre's stiffness at the shifted quasi-static loads.
    import dataclasses

    from lpvlane.vehicle.tyre import axle_cornering_stiffness

    est = StiffnessEstimator(VEH, CF0, CR0, tyre=TYRE)
    for _ in range(300):
        cf, cr = est.update(0.01, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0, True, ax_mps2=-1.5)
    ff, fr = VEH.static_axle_loads_n
    d = VEH.mass_kg * VEH.cg_height_m * 1.5 / VEH.wheelbase_m
    spec = dataclasses.replace(TYRE, LMUY=1.0, LKYA=1.0)
    assert cf == pytest.approx(axle_cornering_stiffness(spec, (ff + d) / 2, (ff + d) / 2), 1e-9)
    assert cr == pytest.approx(axle_cornering_stiffness(spec, (fr - d) / 2, (fr - d) / 2), 1e-9)
    assert cf > 1.02 * CF0 and cr < 0.98 * CR0 and est.updates == 0


def _entry(est, far_ratio, mid_ratio=None, n_ramp=200, vx=15.0, r_end=0.15):
    """A 2 s curve-entry ramp (yaw rate growing linearly, a_y = V r; the steadiness gate
    opens only after 2.5 s) with the lane's curvature at the camera's far / mid point
    ``far_ratio`` / ``mid_ratio`` (default the same) times the path curvature ``r / V``;
    returns the number of updates during the ramp."""
    mid_ratio = far_ratio if mid_ratio is None else mid_ratio
    for k in range(n_ramp):
        r = r_end * (k + 1) / n_ramp
        est.update(0.01, r, vx * r, 0.2 * r, vx, 0.0, 0.0, True,
                   kappa_mid_1pm=mid_ratio * r / vx, kappa_far_1pm=far_ratio * r / vx)
    return est.updates


TRANSIENT = StiffnessSettings(vy_transient_rate_1ps=1.0, prior_correlation=0.9)


def test_rear_slip_learned_in_a_curve_entry_not_in_a_lane_change():
    """Regression 2 (the kinematic rear slip) also updates in a curve-entry transient
    when the lane ahead keeps curving the same way; not when it curves back (a lane change) or
    straightens, not on a view too tight for the camera's fit, not without a camera
    curvature, not with vy_transient_rate_1ps = None (steady cornering only)."""
    def updates(*ratios, settings=TRANSIENT, **kw):
        return _entry(StiffnessEstimator(VEH, CF0, CR0, settings), *ratios, **kw)

    assert updates(1.2) > 50
    assert updates(1.2, 1.0) > 50  # still growing ahead
    assert updates(-1.0) == 0  # the lane curves the other way
    assert updates(0.9, 1.3) == 0  # the curvature ahead turns back: a lane change
    assert updates(0.3) == 0  # the curve ends
    assert updates(10.0) == 0  # a view tighter than vy_max_curvature_1pm (biased fit)
    assert updates(math.nan) == 0  # no frame
    assert updates(1.2, settings=StiffnessSettings()) > 50  # the default since session 15
    steady_only = StiffnessSettings(vy_transient_rate_1ps=None)
    assert updates(1.2, settings=steady_only) == 0  # the steady-only estimator
    # Below vy_transient_ay_min_mps2 (1 m/s^2; the ramp ends at a_y = 0.9 m/s^2) the
    # transient regression's slip error is too large a share of the rear slip: no update;
    # with the floor at the steady gate's a_y_min it updates.
    assert updates(1.2, r_end=0.06) == 0
    low_floor = dataclasses.replace(TRANSIENT, vy_transient_ay_min_mps2=0.5)
    assert updates(1.2, r_end=0.06, settings=low_floor) > 20


@pytest.mark.parametrize("rho", [0.0, 0.9])
def test_prior_correlation_carries_the_front_with_a_rear_only_update(rho):
    """A rear-only (regression 2) update moves the front compliance through the prior
    correlation, in the same direction (the tyre condition acts on all four tyres alike);
    uncorrelated it leaves the front alone."""
    est = StiffnessEstimator(VEH, CF0, CR0, StiffnessSettings(vy_transient_rate_1ps=1.0,
                                                              prior_correlation=rho))
    assert _entry(est, 1.2) > 50
    gf, gr = est.state[SS_GF], est.state[SS_GR]
    assert abs(gr - 1.0) > 0.01
    if rho == 0.0:
        assert gf == 1.0
    else:
        assert (gf - 1.0) * (gr - 1.0) > 0.0 and abs(gf - 1.0) > 0.5 * rho * abs(gr - 1.0)
