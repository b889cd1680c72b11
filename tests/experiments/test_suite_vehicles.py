"""Vehicle presets (CommonRoad 1 and 3), payload/CG variants and the MF scaling factors."""

from __future__ import annotations

import numpy as np
import pytest

from lpvlane.errors import ParameterError
from lpvlane.vehicle.params import load_vehicle, preset_names, with_payload
from lpvlane.vehicle.roll import roll_gradient_radpmps2
from lpvlane.vehicle.tyre import cornering_stiffness, lateral_force, load_tyre


def _commonroad_roll_stiffness(p) -> float:
    def axle(ks, t, kts):
        susp, tyre = ks * t**2 / 2 + abs(kts), p.K_zt * t**2 / 2
        return 1.0 / (1.0 / susp + 1.0 / tyre)
    return axle(p.K_sf, p.T_f, p.K_tsf) + axle(p.K_sr, p.T_r, p.K_tsr)


@pytest.mark.parametrize("name,module", [("ford_escort", "parameters_vehicle1"),
                                         ("vw_vanagon", "parameters_vehicle3")])
def test_presets_match_commonroad(name, module):
    import importlib

    p = getattr(importlib.import_module(f"vehiclemodels.{module}"), module)()
    v = load_vehicle(name)
    for ours, theirs in ((v.mass_kg, p.m), (v.sprung_mass_kg, p.m_s), (v.lf_m, p.a),
                         (v.lr_m, p.b), (v.yaw_inertia_kgm2, p.I_z), (v.cg_height_m, p.h_cg),
                         (v.sprung_cg_height_m, p.h_s), (v.roll_inertia_kgm2, p.I_Phi_s),
                         (v.track_front_m, p.T_f), (v.width_m, p.w)):
        assert ours == pytest.approx(theirs, rel=1e-12)
    assert v.roll_stiffness_nmprad == pytest.approx(_commonroad_roll_stiffness(p), rel=1e-4)
    assert v.roll_damping_nmsprad == pytest.approx(
        p.K_sdf * p.T_f**2 / 2 + p.K_sdr * p.T_r**2 / 2, rel=1e-4)


def test_roll_centre_above_ground_lowers_roll_gradient():
    van = load_vehicle("vw_vanagon")
    assert van.roll_center_height_m > 0.0 and "ford_escort" in preset_names()
    ground = van.replace(roll_center_height_m=0.0)
    ratio = roll_gradient_radpmps2(van) / roll_gradient_radpmps2(ground)
    assert 0.7 < ratio < 0.95  # shorter roll arm h_s - h_ra


def test_payload_is_consistent_and_parallel_axis():
    v = load_vehicle("bmw_320i")
    w = with_payload(v, 250.0, -0.5, 0.2)
    # total first moments about the original CG are conserved
    x_cg_new = v.lf_m - w.lf_m
    assert w.mass_kg * x_cg_new == pytest.approx(250.0 * -0.5)
    assert w.mass_kg * w.cg_height_m == pytest.approx(v.mass_kg * v.cg_height_m
                                                      + 250.0 * (v.cg_height_m + 0.2))
    assert w.wheelbase_m == pytest.approx(v.wheelbase_m)
    assert w.sprung_mass_kg - v.sprung_mass_kg == pytest.approx(250.0)
    # parallel axis: I_z about the new CG = I_z + m d^2 + m_p (x_p - d)^2
    d = x_cg_new
    assert w.yaw_inertia_kgm2 == pytest.approx(v.yaw_inertia_kgm2 + v.mass_kg * d**2
                                               + 250.0 * (-0.5 - d) ** 2)
    assert w.roll_inertia_kgm2 > v.roll_inertia_kgm2
    h = with_payload(v, cg_height_scale=1.3)
    assert h.cg_height_m == pytest.approx(1.3 * v.cg_height_m)
    assert roll_gradient_radpmps2(h) > 1.3 * roll_gradient_radpmps2(v)
    assert with_payload(v) is v
    with pytest.raises(ParameterError, match="cg_height_scale"):
        with_payload(v, cg_height_scale=3.0)


def test_tyre_scaling_factors_are_the_mf_lambdas():
    t = load_tyre()
    s = t.scaled(friction_scale=0.6, stiffness_scale=0.8)
    fz = np.array([2000.0, 4000.0, 6000.0])
    # K_y = 0.8 K_ya up to the small horizontal shift S_Hy (the slope is taken at alpha = 0)
    assert np.allclose(cornering_stiffness(s, fz), 0.8 * cornering_stiffness(t, fz), rtol=2e-3)
    # the peak lateral force scales with lambda_muy (D_y and S_Vy)
    grid = np.radians(np.linspace(0.0, 30.0, 601))
    ratio = np.max(lateral_force(s, 4000.0, grid)) / np.max(lateral_force(t, 4000.0, grid))
    assert ratio == pytest.approx(0.6, abs=2e-3)
    assert s.peak_friction == pytest.approx(0.6 * t.peak_friction)


def test_plant_uses_the_scaled_tyre():
    from lpvlane.plant.model import VehiclePlant

    v = load_vehicle("ford_escort")
    ay = []
    for tyre in (load_tyre(), load_tyre().scaled(stiffness_scale=0.6)):
        p = VehiclePlant(v, tyre)
        p.reset(speed_mps=20.0)
        for _ in range(200):
            ro = p.step(0.03, 0.0, 0.01)
        ay.append(ro.ay_mps2)
    assert ay[1] < 0.97 * ay[0]  # softer tyres: more understeer at the same steering angle
