"""Longitudinal balances of the plant on every preset: pitch load transfer, brake and drive
split, coast-down resistance, and the closed loop's start pose (sign of the initial offset)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from lpvlane.control.lateral import fixed_gain_controller
from lpvlane.conventions import GRAVITY_MPS2 as G
from lpvlane.plant import plant
from lpvlane.road.presets import interchange
from lpvlane.sim import ClosedLoopSettings, simulate
from lpvlane.vehicle import load_tyre, load_vehicle, preset_names

PRESETS = preset_names()


@pytest.mark.parametrize("name", PRESETS)
def test_braking_pitch_transfer_and_brake_split(name):
    veh = load_vehicle(name)
    pl = plant(veh, log=True)
    pl.reset(speed_mps=25.0)
    ro = pl.step(0.0, -4000.0, 1.0)
    assert ro.ax_mps2 < -2.0
    ax_lt = pl.state["ax_lt_mps2"]
    w = veh.mass_kg * G
    ff0 = w * veh.lr_m / veh.wheelbase_m
    # front axle gains m h_cg |a_x| / l (the pitch moment balance), the rear loses as much
    dfront = ro.fz_n[0] + ro.fz_n[1] - ff0
    assert dfront == pytest.approx(-veh.mass_kg * veh.cg_height_m * ax_lt / veh.wheelbase_m,
                                   rel=1e-6)
    assert sum(ro.fz_n) == pytest.approx(w, rel=1e-9)
    res = pl.result()
    fx = {wh: res[f"fx_{wh}_n"][-1] for wh in ("fl", "fr", "rl", "rr")}
    total = sum(fx.values())
    # brake torque split T_sb; wheels spin slowly down so the tyre forces carry it (5 %)
    assert (fx["fl"] + fx["fr"]) / total == pytest.approx(veh.brake_front_share, abs=0.05)


@pytest.mark.parametrize("name", PRESETS)
def test_drive_split_and_coast_down(name):
    veh = load_vehicle(name)
    pl = plant(veh, log=True)
    pl.reset(speed_mps=25.0)
    ro = pl.step(0.0, 2500.0, 1.0)
    res = pl.result()
    fx_front = res["fx_fl_n"][-1] + res["fx_fr_n"][-1]
    fx_all = fx_front + res["fx_rl_n"][-1] + res["fx_rr_n"][-1]
    roll_res = veh.rolling_resistance_coeff * veh.mass_kg * G  # both axles, all wheels
    share = veh.drive_front_share
    expect_front = share * 2500.0 - roll_res * veh.lr_m / veh.wheelbase_m
    assert fx_front == pytest.approx(expect_front, abs=0.05 * 2500.0)
    assert fx_all > 0
    # coast-down: (m + 4 I_w / R_w^2) a_x = -(1/2 rho C_d A v^2 + f_r m g), the wheels'
    # spin inertia decelerating with the car
    pl.reset(speed_mps=30.0)
    ro = pl.step(0.0, 0.0, 0.5)
    v = ro.vx_mps
    drag = 0.5 * 1.2 * veh.drag_area_m2 * v * v
    m_eff = veh.mass_kg + 4.0 * veh.wheel_inertia_kgm2 / veh.wheel_radius_m**2
    assert ro.ax_mps2 * m_eff == pytest.approx(-(drag + roll_res), rel=0.01)


@pytest.mark.parametrize("offset", [0.4, -0.3])
def test_closed_loop_starts_at_the_requested_offset(offset):
    """e_y > 0 is left of the lane centre (conventions); the loop starts there, aligned."""
    veh = load_vehicle()
    k = np.array([-0.05, -0.02, -0.5, -0.05])
    ctrl = fixed_gain_controller(k, veh.steer_max_rad)
    st = dataclasses.replace(ClosedLoopSettings(), initial_offset_m=offset, max_duration_s=0.3,
                             use_true_state=True, feedforward=False, speed_control=False)
    res = simulate(veh, load_tyre(veh.tyre), interchange(), ctrl, st, cruise_speed_mps=15.0)
    assert res["e_y_m"][0] == pytest.approx(offset, abs=1e-9)
    assert res["y_m"][0] == pytest.approx(offset, abs=1e-9)  # the road starts heading east
    assert res["e_psi_rad"][0] == pytest.approx(0.0, abs=1e-12)
    assert res["e_yL_m"][0] == pytest.approx(offset, abs=1e-9)
    # the feedback steers back toward the centre
    assert math.copysign(1.0, res["steer_cmd_rad"][1]) == -math.copysign(1.0, offset)
