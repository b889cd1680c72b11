"""Yaw-rate disturbance observer (control/yaw_observer.py): silent on its own model, steers
more for a plant with softer tyres, dead band, entry validation."""

from __future__ import annotations

import numpy as np
import pytest

from lpvlane.control.yaw_observer import (YO_R, yaw_observer_correction, yaw_observer_params,
                                          yaw_observer_propagate, yaw_observer_state)
from lpvlane.errors import ParameterError
from lpvlane.synthesis.ffloop import check_yaw_observer_entry
from lpvlane.vehicle import load_vehicle

VEH = load_vehicle("bmw_320i")
MODEL = {"mass_kg": VEH.mass_kg, "yaw_inertia_kgm2": VEH.yaw_inertia_kgm2, "lf_m": VEH.lf_m,
         "lr_m": VEH.lr_m, "actuator_tau_s": VEH.steer_time_constant_s}
ENTRY = {"gain": 1.0, "dead_band_rel": 0.0, "tau_s": 0.3, "model": MODEL}
THETA = np.array([20.0, 1.2e5, 1.2e5 / 20.0, 1.3e5, 1.3e5 / 20.0])


def _run(plant_scale: float, entry=ENTRY, steps=400, steer=0.02):
    """Steer step: the 'plant' is the observer's own model with the stiffness scaled."""
    p = yaw_observer_params({**entry, "model": MODEL})
    obs, plant = yaw_observer_state(), yaw_observer_state()
    th_plant = THETA.copy()
    th_plant[1:] *= plant_scale
    du = []
    for _ in range(steps):
        du.append(yaw_observer_correction(obs, p, THETA, plant[YO_R], 0.01))
        cmd = steer + du[-1]
        yaw_observer_propagate(obs, p, THETA, cmd, 0.01)
        yaw_observer_propagate(plant, p, th_plant, cmd, 0.01)
    return np.array(du), obs, plant


def test_silent_on_its_own_model():
    du, obs, plant = _run(1.0)
    assert np.max(np.abs(du)) < 1e-12
    assert obs[YO_R] == pytest.approx(plant[YO_R], abs=1e-12) and plant[YO_R] > 0


def test_softer_plant_gets_more_steer_and_its_yaw_rate_back():
    du, obs, plant = _run(0.8, entry={"gain": 1.0, "dead_band_rel": 0.0, "tau_s": 0.1},
                          steps=800)
    _, _, plant_off = _run(0.8, entry={"gain": 0.0, "dead_band_rel": 0.0, "tau_s": 0.1},
                           steps=800)
    _, _, nominal = _run(1.0, steps=800)
    assert du[-1] > 0                                     # more steer for the yaw deficit
    gap_on = abs(plant[YO_R] - nominal[YO_R])
    gap_off = abs(plant_off[YO_R] - nominal[YO_R])
    assert gap_on < 0.5 * gap_off                          # the deficit is largely removed


def test_dead_band_ignores_small_deficits():
    du, _, _ = _run(0.98, entry={"gain": 1.0, "dead_band_rel": 0.2, "tau_s": 0.3})
    assert np.max(np.abs(du)) == 0.0


@pytest.mark.parametrize("entry", [
    {"gain": 1.0, "dead_band_rel": 0.0}, {"gain": 20.0, "dead_band_rel": 0.0, "tau_s": 0.3},
    {"gain": True, "dead_band_rel": 0.0, "tau_s": 0.3},
    {"gain": 1.0, "dead_band_rel": 0.0, "tau_s": 0.3, "extra": 1}, [1, 2, 3]])
def test_bad_entries_are_one_line_errors(entry):
    with pytest.raises(ParameterError, match="yaw_observer"):
        check_yaw_observer_entry(entry)


def test_gain_blend_arguments_are_validated():
    """Gentle gains and band: both or neither, the gains' shape, the band's order."""
    from lpvlane.control.lateral import FixedGainScheduler, ScheduledStateFeedback

    k = np.array([[[-0.05, -0.01, -0.3, -0.02]]])
    sch = FixedGainScheduler(k)
    with pytest.raises(ParameterError, match="both or neither"):
        ScheduledStateFeedback(sch, 0.5, gains_gentle=k)
    with pytest.raises(ParameterError, match="gains_gentle"):
        ScheduledStateFeedback(sch, 0.5, gains_gentle=np.zeros((2, 1, 4)), blend_ay_mps2=(1, 2))
    with pytest.raises(ParameterError, match="blend_ay_mps2"):
        ScheduledStateFeedback(sch, 0.5, gains_gentle=k, blend_ay_mps2=(2.0, 1.0))
    c = ScheduledStateFeedback(sch, 0.5, gains_gentle=0.5 * k, blend_ay_mps2=(1.0, 2.0))
    assert c.blend_weight(10.0, 0.015) == pytest.approx(0.5)       # a_y = 1.5 m/s^2
    assert c.blend_weight(10.0, float("nan")) == 0.0
    assert np.allclose(c.blended_gains(0.5), 0.75 * k.reshape(1, 4))
    plain = ScheduledStateFeedback(sch, 0.5)
    assert plain.blend_weight(30.0, 0.01) == 1.0
    with pytest.raises(ParameterError, match="yaw_observer"):
        ScheduledStateFeedback(sch, 0.5, yaw_observer={"gain": -1.0, "dead_band_rel": 0.0,
                                                       "tau_s": 0.3})


def test_model_is_the_design_vehicle_not_the_plant():
    """The loops build the observer from the controller's entry (design vehicle from
    controller.json), whatever plant they simulate; an entry without a model is refused."""
    from lpvlane.control.lateral import _yaw_observer_model, design_loop_elements
    from lpvlane.sim.closed_loop import ClosedLoopSettings, yaw_observer_of

    data = {"vehicle": {"name": "x", **{k: MODEL[k] for k in ("mass_kg", "yaw_inertia_kgm2",
                                                                 "lf_m", "lr_m")}},
            "settings": {"actuator_time_constant_s": 0.07},
            "yaw_observer": {"gain": 2.5, "dead_band_rel": 0.02, "tau_s": 0.3}}
    yo = design_loop_elements(data)["yaw_observer"]
    assert yo["model"] == _yaw_observer_model(data) and yo["model"]["actuator_tau_s"] == 0.07

    class _Lat:
        yaw_observer = check_yaw_observer_entry(yo)

    _, p = yaw_observer_of(_Lat, ClosedLoopSettings())
    assert p[0] == pytest.approx(VEH.mass_kg) and p[4] == pytest.approx(0.07)
    with pytest.raises(ParameterError, match="yaw_observer.model"):
        yaw_observer_params({"gain": 2.5, "dead_band_rel": 0.02, "tau_s": 0.3})
    with pytest.raises(ParameterError, match="settings.actuator_time_constant_s"):
        design_loop_elements({**data, "settings": {}})
    with pytest.raises(ParameterError, match="yaw_observer.model.mass_kg"):
        check_yaw_observer_entry({**yo, "model": {**yo["model"], "mass_kg": -1.0}})
