"""Roll and load transfer on EVERY vehicle preset (one with a non-zero roll-centre height).

The references are whole-vehicle moment balances and the paper's roll bound written out from
the preset's TOML numbers, not the plant's own formulas.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from lpvlane.conventions import GRAVITY_MPS2 as G
from lpvlane.plant import plant
from lpvlane.vehicle import load_vehicle, preset_names, roll_limited_speed_mps
from lpvlane.vehicle.params import resolve_preset
from lpvlane.vehicle.roll import roll_gradient_radpmps2, steady_roll_rad

PRESETS = preset_names()


def _toml(name: str) -> dict:
    return tomllib.loads(resolve_preset(name, "vehicles").read_text())


def test_a_preset_has_a_raised_roll_centre():
    assert len(PRESETS) >= 2
    assert any(_toml(n)["roll_center_height_m"] > 0.0 for n in PRESETS)


@pytest.mark.parametrize("name", PRESETS)
def test_roll_bound_and_gradient_hand_computed_from_the_toml(name):
    t = _toml(name)
    veh = load_vehicle(name)
    h = t["sprung_cg_height_m"] - t["roll_center_height_m"]   # CG above the roll axis
    k = t["roll_stiffness_front_nmprad"] + t["roll_stiffness_rear_nmprad"]
    ms = t["sprung_mass_kg"]
    for radius, phi in ((80.0, 0.035), (250.0, 0.02)):
        v = math.sqrt(radius * (k - ms * G * h) * phi / (ms * h))
        assert roll_limited_speed_mps(veh, radius, phi) == pytest.approx(v, rel=1e-12)
    assert roll_gradient_radpmps2(veh) == pytest.approx(ms * h / (k - ms * G * h), rel=1e-12)
    assert steady_roll_rad(veh, 3.0) == pytest.approx(3.0 * ms * h / (k - ms * G * h), rel=1e-12)
    assert veh.roll_inertia_axis_kgm2 == pytest.approx(t["roll_inertia_kgm2"] + ms * h * h)


def _transfer(ro) -> tuple[float, float]:
    """Lateral load transfer (right - left) / 2 on the front and rear axle [N]."""
    fz = ro.fz_n
    return 0.5 * (fz[1] - fz[0]), 0.5 * (fz[3] - fz[2])


def _masses(veh):
    m_u = veh.mass_kg - veh.sprung_mass_kg
    share = veh.lr_m / veh.wheelbase_m
    return m_u, share * m_u, (1.0 - share) * m_u


@pytest.fixture(scope="module", params=PRESETS)
def steady_turn(request):
    """Steady left turn at ~20 m/s and a_y ~ 3 m/s^2 (constant steering held for 8 s)."""
    veh = load_vehicle(request.param)
    pl = plant(veh)
    pl.reset(speed_mps=20.0)
    steer = 3.0 / 20.0**2 * veh.wheelbase_m * 1.3
    ro = pl.step(steer, 450.0, 8.0)
    return veh, pl, ro


def test_steady_turn_roll_gradient(steady_turn):
    veh, pl, ro = steady_turn
    assert 2.0 < ro.ay_mps2 < 4.5 and abs(ro.roll_rate_radps) < 1e-3
    ms, h = veh.sprung_mass_kg, veh.sprung_cg_height_m - veh.roll_center_height_m
    k = veh.roll_stiffness_nmprad
    # I phi'' = m_s h (a_y + g sin phi) - K phi = 0
    assert k * ro.roll_rad == pytest.approx(ms * h * (ro.ay_mps2 + G * math.sin(ro.roll_rad)),
                                            rel=2e-3)


def test_steady_turn_whole_vehicle_moment_balance(steady_turn):
    """sum_axles dFz t = m_s a_y h_s + m_u a_y h_u + m_s g h_rc sin(phi) (about the ground)."""
    veh, pl, ro = steady_turn
    dff, dfr = _transfer(ro)
    m_u, m_uf, m_ur = _masses(veh)
    h_u = veh.wheel_radius_m
    h_rc = veh.sprung_cg_height_m - veh.roll_center_height_m
    lhs = dff * veh.track_front_m + dfr * veh.track_rear_m
    rhs = (veh.sprung_mass_kg * ro.ay_mps2 * veh.sprung_cg_height_m + m_u * ro.ay_mps2 * h_u
           + veh.sprung_mass_kg * G * h_rc * math.sin(ro.roll_rad))
    assert lhs == pytest.approx(rhs, rel=3e-3)
    # vertical balance
    assert sum(ro.fz_n) == pytest.approx(veh.mass_kg * G, rel=2e-3)


def test_steady_turn_front_rear_distribution(steady_turn):
    """Front axle: K_f phi (elastic) + m_s,f a_y h_ra (geometric) + m_uf a_y h_u (unsprung)."""
    veh, pl, ro = steady_turn
    dff, dfr = _transfer(ro)
    _, m_uf, m_ur = _masses(veh)
    h_u, h_ra = veh.wheel_radius_m, veh.roll_center_height_m
    ms_f = veh.sprung_mass_kg * veh.lr_m / veh.wheelbase_m
    ms_r = veh.sprung_mass_kg * veh.lf_m / veh.wheelbase_m
    ay, phi = ro.ay_mps2, ro.roll_rad
    front = (veh.roll_stiffness_front_nmprad * phi + ms_f * h_ra * ay + m_uf * h_u * ay)
    rear = (veh.roll_stiffness_rear_nmprad * phi + ms_r * h_ra * ay + m_ur * h_u * ay)
    assert dff * veh.track_front_m == pytest.approx(front, rel=3e-3)
    assert dfr * veh.track_rear_m == pytest.approx(rear, rel=3e-3)
    if h_ra > 0:
        # the geometric share is a real part of the transfer on this preset
        assert ms_f * h_ra * ay > 0.05 * dff * veh.track_front_m


@pytest.mark.parametrize("name", PRESETS)
def test_roll_damper_loads_the_outer_wheels_while_rolling_in(name):
    """Transient: suspension moment K phi + C phi_dot (plus geometric/unsprung) = sum dFz t."""
    veh = load_vehicle(name)
    pl = plant(veh)
    pl.reset(speed_mps=20.0)
    pl.step(0.0, 0.0, 0.1)
    checked = 0
    for _ in range(40):
        ro = pl.step(0.04, 300.0, 0.01)
        if ro.roll_rate_radps < 0.02:
            continue
        ay_lt = pl.state["ay_lt_mps2"]
        m_u, _, _ = _masses(veh)
        dff, dfr = _transfer(ro)
        lhs = dff * veh.track_front_m + dfr * veh.track_rear_m
        damp = veh.roll_damping_nmsprad * ro.roll_rate_radps
        rhs = (veh.roll_stiffness_nmprad * ro.roll_rad + damp
               + (veh.sprung_mass_kg * veh.roll_center_height_m + m_u * veh.wheel_radius_m)
               * ay_lt)
        assert lhs == pytest.approx(rhs, rel=1e-6)
        checked += damp > 0.1 * abs(lhs)
    assert checked >= 3, "the damping term never mattered: the check would be vacuous"
