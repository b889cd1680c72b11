"""The controller's own models (feed-forward lateral model, stiffness estimator) are the DESIGN
vehicle's, read from controller.json's plant record, in both loops -- never the simulated plant's
(a boot payload is not known to the car)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lpvlane.control.lateral import controller_model, design_loop_elements, design_model
from lpvlane.control.stiffness import (StiffnessSettings, nominal_at, nominal_axle_stiffness,
                                      stiffness_estimator_params)
from lpvlane.errors import ParameterError
from lpvlane.experiments.collect import collection_controller
from lpvlane.road.geometry import Arc, Clothoid, Road, Straight
from lpvlane.sim import ClosedLoopSettings
from lpvlane.sim.closed_loop import simulate
from lpvlane.vehicle import load_tyre, load_vehicle
from lpvlane.vehicle.record import plant_record

VEH = load_vehicle("bmw_320i")
TYRE = load_tyre(VEH.tyre)
# A boot payload: 300 kg more, the CG 0.3 m further back (same wheelbase).
PAYLOAD = dataclasses.replace(VEH, mass_kg=VEH.mass_kg + 300.0, lf_m=VEH.lf_m + 0.3,
                              lr_m=VEH.lr_m - 0.3, yaw_inertia_kgm2=VEH.yaw_inertia_kgm2 * 1.3,
                              name="payload")


def _json(veh=VEH, tyre=TYRE) -> dict:
    return {"plant": plant_record(veh, tyre),
            "vehicle": {"name": veh.name, "mass_kg": veh.mass_kg,
                        "yaw_inertia_kgm2": veh.yaw_inertia_kgm2, "lf_m": veh.lf_m,
                        "lr_m": veh.lr_m, "lookahead_m": veh.lookahead_m}}


def test_design_model_round_trip_and_refusals():
    m = design_model(_json())
    assert plant_record(m["model_vehicle"], m["model_tyre"])["sha256"] == \
        plant_record(VEH, TYRE)["sha256"]
    bad = _json()
    bad["plant"]["params"]["vehicle"]["mass_kg"] += 100.0  # edited without a new hash
    with pytest.raises(ParameterError, match="plant.sha256"):
        design_model(bad)
    bad = _json()
    bad["plant"]["params"]["vehicle"]["warp_factor"] = 1.0
    with pytest.raises(ParameterError, match="plant.params"):
        design_model(bad)
    # Without a plant record: the lateral numbers over the simulated vehicle's other parameters.
    nums = design_model({"vehicle": _json()["vehicle"]})
    assert nums["model_vehicle"] is None and nums["model_numbers"]["lf_m"] == VEH.lf_m
    with pytest.raises(ParameterError, match="vehicle.mass_kg"):
        design_model({"vehicle": {**_json()["vehicle"], "mass_kg": -5.0}})
    assert design_model({}) == {"model_vehicle": None, "model_tyre": None,
                                "model_numbers": None}


def test_controller_model_never_the_plant_when_the_design_is_known():
    lat = collection_controller(VEH, TYRE, 50 / 3.6)
    assert controller_model(lat, PAYLOAD, TYRE) == (PAYLOAD, TYRE)  # hand-built: the plant
    lat.model_vehicle, lat.model_tyre = VEH, TYRE
    assert controller_model(lat, PAYLOAD, TYRE) == (VEH, TYRE)
    lat.model_vehicle = None
    lat.model_numbers = design_loop_elements({"vehicle": _json()["vehicle"]})["model_numbers"]
    mv, _ = controller_model(lat, PAYLOAD, TYRE)
    assert (mv.mass_kg, mv.lf_m, mv.cg_height_m) == (VEH.mass_kg, VEH.lf_m, PAYLOAD.cg_height_m)


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_loops_model_the_design_vehicle_on_a_payload_plant(engine):
    """The stiffness estimator starts at the DESIGN vehicle's nominal axle stiffness (the
    payload's rear load would raise the rear one), and the run's meta says where the model
    came from; both loops alike."""
    road = Road([Straight(40.0), Clothoid(20.0, 0.0, 1 / 150), Arc(30.0, 150.0),
                 Straight(20.0)], name="short")
    st = ClosedLoopSettings()
    design_nom = nominal_axle_stiffness(VEH, TYRE, StiffnessSettings())
    plant_nom = nominal_axle_stiffness(PAYLOAD, TYRE, StiffnessSettings())
    assert plant_nom[1] > 1.1 * design_nom[1]  # the check below can tell them apart
    runs = {}
    for known in (True, False):
        lat = collection_controller(VEH, TYRE, 50 / 3.6)
        if known:
            lat.model_vehicle, lat.model_tyre = VEH, TYRE
        res = simulate(PAYLOAD, TYRE, road, lat, st, cruise_speed_mps=15.0, engine=engine)
        assert res.meta["engine"] == engine
        runs[known] = res
    for known, veh in ((True, VEH), (False, PAYLOAD)):
        # the first step's estimate is the nominal of the model's load model at the
        # measured accelerations
        res, out = runs[known], np.zeros(2)
        prm = stiffness_estimator_params(veh, *nominal_axle_stiffness(veh, TYRE,
                                                                      StiffnessSettings()),
                                         tyre=TYRE)
        nominal_at(prm, res["ax_mps2"][0], res["ay_mps2"][0], out)
        assert (res["cf_est_nprad"][0], res["cr_est_nprad"][0]) == pytest.approx(out, rel=1e-9)
    assert runs[True].meta["controller_model"].startswith("design plant record")
    assert runs[False].meta["controller_model"].startswith("simulated vehicle")
    assert not np.allclose(runs[True]["steer_ff_rad"], runs[False]["steer_ff_rad"])


def test_sensors_and_lane_errors_stay_on_the_body_with_a_payload():
    """with_payload keeps the body reference point at the unloaded CG; both loops measure the
    camera, the IMU and the logged lane errors there (not at the loaded mass centre) and agree."""
    from lpvlane.vehicle.params import with_payload

    boot = with_payload(VEH, 300.0, -1.6, -0.1)
    assert boot.reference_point_x_m == pytest.approx(boot.lf_m - VEH.lf_m, abs=1e-12)
    assert boot.reference_point_x_m > 0.3  # the CG moved 0.34 m back
    road = Road([Straight(40.0), Clothoid(20.0, 0.0, 1 / 80), Arc(40.0, 80.0),
                 Straight(20.0)], name="short")
    runs = {}
    for engine in ("python", "compiled"):
        lat = collection_controller(VEH, TYRE, 50 / 3.6)
        lat.model_vehicle, lat.model_tyre = VEH, TYRE
        runs[engine] = simulate(boot, TYRE, road, lat, ClosedLoopSettings(),
                                cruise_speed_mps=13.0, engine=engine)
    py, co = runs["python"], runs["compiled"]
    assert np.max(np.abs(py["e_y_m"] - co["e_y_m"])) < 1e-9
    rx = boot.reference_point_x_m
    for i in range(0, len(py["t_s"]), 200):  # logged e_y = offset of the body point
        psi = py["psi_rad"][i]
        pr = road.project_fast(py["x_m"][i] + rx * np.cos(psi), py["y_m"][i] + rx * np.sin(psi),
                               psi, py["s_m"][i])
        assert py["e_y_m"][i] == pytest.approx(pr.lateral_m, abs=1e-9)
        cg = road.project_fast(py["x_m"][i], py["y_m"][i], psi, py["s_m"][i])
        if abs(psi - road.heading(py["s_m"][i])) > 1e-3:
            assert abs(cg.lateral_m - pr.lateral_m) > 1e-5  # the CG is elsewhere


def test_design_model_of_an_older_file_without_later_parameters():
    """A record written before a parameter existed (here: without width_m) is read with the
    parameter's default; its hash is checked over the parameters as written."""
    from lpvlane.atomic import sha256_obj

    old = _json()
    del old["plant"]["params"]["vehicle"]["width_m"]
    old["plant"]["sha256"] = sha256_obj(old["plant"]["params"])
    m = design_model(old)
    assert m["model_vehicle"].mass_kg == VEH.mass_kg
