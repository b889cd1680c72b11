"""Join plant -> closed loop -> collection: theta is the plant's readout, and the closed loop
applies exactly the designed, scheduled gain.

Front and rear axle stiffness are told apart by recomputing them from the logged wheel loads
with the tyre model (and, at the start of every run, from the static axle loads).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lpvlane.control.lateral import ScheduledStateFeedback
from lpvlane.conventions import GRAVITY_MPS2
from lpvlane.road.presets import interchange
from lpvlane.sim import ClosedLoopSettings, simulate
from lpvlane.vehicle.tyre import cornering_stiffness

W = ("fl", "fr", "rl", "rr")


def _static_axle_stiffness(veh, tyre):
    """(2C_f, 2C_r) from the static axle loads m g l_r / l and m g l_f / l, written out."""
    w = veh.mass_kg * GRAVITY_MPS2
    ff = w * veh.lr_m / (veh.lf_m + veh.lr_m)
    fr = w * veh.lf_m / (veh.lf_m + veh.lr_m)
    return 2.0 * cornering_stiffness(tyre, ff / 2), 2.0 * cornering_stiffness(tyre, fr / 2)


def test_collected_theta_starts_at_the_static_stiffness(j_collected, j_vehicle, j_tyre):
    th, rid = j_collected["theta"], j_collected["run_id"]
    cf0, cr0 = _static_axle_stiffness(j_vehicle, j_tyre)
    assert abs(cf0 - cr0) > 0.05 * cr0  # the preset's axles are distinguishable
    for r in np.unique(rid):
        first = th[np.flatnonzero(rid == r)[0]]
        np.testing.assert_allclose(first[1], cf0, rtol=1e-9)
        np.testing.assert_allclose(first[3], cr0, rtol=1e-9)
    np.testing.assert_allclose(th[:, 2], th[:, 1] / th[:, 0], rtol=1e-12)
    np.testing.assert_allclose(th[:, 4], th[:, 3] / th[:, 0], rtol=1e-12)
    # speeds inside the collection's target range (40-110 km/h, with PD overshoot margin)
    assert th[:, 0].min() > 30 / 3.6 and th[:, 0].max() < 120 / 3.6
    # stiffness varies with the load transfer (the reason for the LPV)
    assert np.ptp(th[:, 1]) > 1e-3 * th[:, 1].mean()


@pytest.fixture(scope="module")
def loop_run(j_tight, j_vehicle, j_tyre):
    red, rd, d, ctrl = j_tight
    sf = ScheduledStateFeedback(ctrl, j_vehicle.steer_max_rad, design="lpv-reduced")
    st = dataclasses.replace(ClosedLoopSettings(), use_true_state=True)
    res = simulate(j_vehicle, j_tyre, interchange(), sf, st, name="join")
    return red, rd, d, res, sf


def test_logged_theta_is_the_plant_readout(loop_run, j_tyre):
    red, rd, d, res, _ = loop_run
    np.testing.assert_array_equal(res["theta1"], res["vx_mps"])
    np.testing.assert_array_equal(res["theta2"], res["cf_axle_nprad"])
    np.testing.assert_array_equal(res["theta4"], res["cr_axle_nprad"])
    np.testing.assert_allclose(res["theta3"], res["theta2"] / res["theta1"], rtol=1e-12)
    np.testing.assert_allclose(res["theta5"], res["theta4"] / res["theta1"], rtol=1e-12)
    fz = {w: res[f"fz_{w}_n"] for w in W}
    cf = cornering_stiffness(j_tyre, fz["fl"]) + cornering_stiffness(j_tyre, fz["fr"])
    cr = cornering_stiffness(j_tyre, fz["rl"]) + cornering_stiffness(j_tyre, fz["rr"])
    np.testing.assert_allclose(res["cf_axle_nprad"], cf, rtol=1e-9)
    np.testing.assert_allclose(res["cr_axle_nprad"], cr, rtol=1e-9)
    # in the left curve the right wheels carry more load
    curve = res["kappa_road_1pm"] > 0.01
    assert curve.sum() > 100
    assert np.all(fz["fr"][curve] > fz["fl"][curve]) and np.all(fz["rr"][curve] > fz["rl"][curve])


def _scheduled_gain(red, rd, d, th):
    off = np.asarray(rd["normalization"]["offset"])
    sc = np.asarray(rd["normalization"]["scale"])
    eta = ((th - off) / sc) @ np.asarray(rd["U_s"])
    xi = red.membership.coords_batch(eta)
    return xi, np.einsum("np,pij->nij", xi, d.gains)[:, 0, :]


def test_closed_loop_applies_the_designed_scheduled_gain(loop_run, j_vehicle):
    """steer = K(theta_sched) x + steer_ff (feed-forward part logged), theta_sched built from
    the controller's stiffness columns, K from the design's own membership."""
    red, rd, d, res, sf = loop_run
    vx = res["vx_mps"]
    cf, cr = res["cf_sched_nprad"], res["cr_sched_nprad"]
    th = np.column_stack([vx, cf, cf / vx, cr, cr / vx])
    x = np.column_stack([res["e_yL_m"], res["de_y_mps"], res["e_psi_rad"],
                         res["yaw_rate_radps"]])
    xi, k = _scheduled_gain(red, rd, d, th)
    steer = np.einsum("ni,ni->n", k, x) + res["steer_ff_rad"]
    lim = j_vehicle.steer_max_rad
    ok = np.abs(steer) < 0.9 * lim
    assert ok.mean() > 0.99
    np.testing.assert_allclose(res["steer_cmd_rad"][ok], steer[ok], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(res["xi_min"], xi.min(axis=1), atol=1e-12)
    assert res.meta["samples_outside_polytope"] == sf.stats.samples_outside_polytope
    assert res.meta["stop_reason"] == "road_end"
    # the estimated stiffness the controller used stays near the plant's (else the test
    # above would compare against a meaningless schedule)
    rel = np.abs(cf - res["cf_axle_nprad"]) / res["cf_axle_nprad"]
    assert np.median(rel) < 0.2


def test_true_scheduling_uses_the_plant_readout(j_tight, j_vehicle, j_tyre):
    red, rd, d, ctrl = j_tight
    sf = ScheduledStateFeedback(ctrl, j_vehicle.steer_max_rad, design="lpv-reduced")
    st = dataclasses.replace(ClosedLoopSettings(), use_true_state=True, scheduling="true",
                             feedforward=False, end_margin_m=45.0)
    res = simulate(j_vehicle, j_tyre, interchange(approach_m=60.0, exit_m=60.0), sf, st)
    np.testing.assert_array_equal(res["cf_sched_nprad"], res["cf_axle_nprad"])
    np.testing.assert_array_equal(res["cr_sched_nprad"], res["cr_axle_nprad"])
    th = np.column_stack([res[f"theta{i}"] for i in range(1, 6)])
    x = np.column_stack([res["e_yL_m"], res["de_y_mps"], res["e_psi_rad"],
                         res["yaw_rate_radps"]])
    _, k = _scheduled_gain(red, rd, d, th)
    steer = np.clip(np.einsum("ni,ni->n", k, x), -j_vehicle.steer_max_rad,
                    j_vehicle.steer_max_rad)
    np.testing.assert_allclose(res["steer_cmd_rad"], steer, rtol=1e-9, atol=1e-12)
    assert np.all(res["steer_ff_rad"] == 0.0)


def test_lookahead_error_geometry_on_the_straight(loop_run, j_vehicle):
    """On the approach straight e_yL = e_y + L sin(e_psi) exactly (look-ahead ahead of the car)."""
    *_, res, _ = loop_run
    lk = j_vehicle.lookahead_m
    on = res["s_m"] + lk + 5.0 < 200.0
    assert on.sum() > 100
    np.testing.assert_allclose(res["e_yL_m"][on],
                               res["e_y_m"][on] + lk * np.sin(res["e_psi_rad"][on]), atol=1e-6)
    # the true lateral rate: de_y = V_x sin(e_psi) + v_y cos(e_psi) on a straight
    np.testing.assert_allclose(
        res["de_y_mps"][on],
        res["vx_mps"][on] * np.sin(res["e_psi_rad"][on])
        + res["vy_mps"][on] * np.cos(res["e_psi_rad"][on]), atol=1e-9)


def test_run_metrics_recomputed_from_the_log(loop_run, j_vehicle):
    """The numbers that go into results.json, recomputed from the logged columns."""
    from lpvlane.sim import run_metrics

    *_, res, sf = loop_run
    m = run_metrics(res)
    ey = res["e_y_m"]
    assert m["ey_rms_m"] == pytest.approx(np.sqrt(np.mean(ey**2)), rel=1e-12)
    assert m["ey_max_m"] == pytest.approx(np.abs(ey).max(), rel=1e-12)
    curve = np.abs(res["kappa_road_1pm"]) > 1e-3
    assert m["ey_curve_rms_m"] == pytest.approx(np.sqrt(np.mean(ey[curve] ** 2)), rel=1e-12)
    assert m["steer_max_rad"] == pytest.approx(np.abs(res["steer_rad"]).max(), rel=1e-12)
    assert m["roll_max_rad"] == pytest.approx(np.abs(res["roll_rad"]).max(), rel=1e-12)
    assert m["epsi_rms_rad"] == pytest.approx(np.sqrt(np.mean(res["e_psi_rad"] ** 2)), rel=1e-12)
    half_free = 0.5 * (3.5 - j_vehicle.width_m)  # interchange lane 3.5 m
    assert res.meta["lane_free_half_width_m"] == pytest.approx(half_free)
    assert m["left_lane"] is bool(np.abs(ey).max() > half_free)
    assert m["speed_min_mps"] == pytest.approx(res["vx_mps"].min())
    assert m["samples_outside_polytope"] == sf.stats.samples_outside_polytope
    assert m["steer_saturations"] == sf.stats.steer_saturations
