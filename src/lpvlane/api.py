"""The composable Python API: collect -> reduce -> design -> simulate -> plot in a few lines.

These wrappers sit above every layer (like :mod:`lpvlane.cli`) and only wire the layers'
own objects together; no JSON detour is needed between a design and its simulation::

    import lpvlane

    data = lpvlane.collect(lpvlane.CollectSettings(n_roads=1, road_length_m=1000.0))
    red = lpvlane.build_reduction(data["theta"], m=3)
    d = lpvlane.design(red, "lpv-reduced", theta=data["theta"])
    run = lpvlane.simulate(d, road="interchange")
    run.plot("run.png")
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lpvlane.errors import ConfigError
from lpvlane.synthesis.design import DEFAULT_KAPPA_MAX, Design

if TYPE_CHECKING:  # pragma: no cover
    from lpvlane.control.lateral import ScheduledStateFeedback
    from lpvlane.lpv.reduction import Reduction
    from lpvlane.plant.result import SimResult
    from lpvlane.road.geometry import Road
    from lpvlane.sim.closed_loop import ClosedLoopSettings
    from lpvlane.synthesis.settings import SynthesisSettings
    from lpvlane.vehicle.params import VehicleParams


@dataclass
class LaneKeepingDesign(Design):
    """A :class:`~lpvlane.synthesis.design.Design` that knows its vehicle and reduction.

    Returned by :func:`design`; ``vehicle`` and ``reduction`` (the reduction.json mapping)
    are what :meth:`controller` and :meth:`to_json` need.
    """

    vehicle: Any = None
    reduction: dict | None = None

    def to_dict(self) -> dict:
        """The controller.json content (schema ``lpvlane.controller/1``)."""
        from lpvlane.synthesis.export import controller_dict

        return controller_dict(self, self.vehicle, self.reduction)

    def to_json(self, path: str | Path) -> Path:
        """Write controller.json atomically (what ``lpvlane design --out`` writes)."""
        from lpvlane.synthesis.export import write_controller_json

        return write_controller_json(self.to_dict(), path)

    def controller(self, steer_limit_rad: float | None = None) -> "ScheduledStateFeedback":
        """The online gain-scheduled controller ``delta = K(theta) x`` of this design.

        Parameters
        ----------
        steer_limit_rad : steering command limit [rad]; default the vehicle's ``steer_max_rad``.
        """
        from lpvlane.control.lateral import lateral_controller

        limit = self.vehicle.steer_max_rad if steer_limit_rad is None else steer_limit_rad
        return lateral_controller(self.to_dict(), limit)


def _vehicle(vehicle: "VehicleParams | str | None", reduction: dict) -> "VehicleParams":
    """The design vehicle: given parameters as they are; otherwise the data's vehicle, or the
    named preset checked against it (as ``lpvlane design``)."""
    from lpvlane.experiments.design import design_vehicle
    from lpvlane.vehicle.params import VehicleParams

    if isinstance(vehicle, VehicleParams):
        return vehicle
    return design_vehicle(reduction, vehicle, context="design")[0]


def design(reduction: "Reduction | dict | str | Path", kind: str = "lpv-reduced", *,
           vehicle: "VehicleParams | str | None" = None,
           settings: "SynthesisSettings | None" = None, theta: np.ndarray | None = None,
           kappa_max_1pm: float | None = DEFAULT_KAPPA_MAX,
           with_alpha_max: bool = True) -> LaneKeepingDesign:
    """Design one certified controller from a reduction.

    Parameters
    ----------
    reduction : a :class:`~lpvlane.lpv.Reduction` (from ``build_reduction`` or
        ``load_reduction``), its reduction.json mapping, or the path of reduction.json.
    kind : ``"lti"``, ``"lpv-full"`` or ``"lpv-reduced"``.
    vehicle : vehicle parameters or preset name; default the vehicle the data were collected
        with (``data_meta``); a preset that differs from the data's vehicle is an error.
    settings : synthesis settings (default :class:`~lpvlane.synthesis.SynthesisSettings`()).
    theta : collected theta (N, 5) for ``gamma_required`` and the invariant set (optional).
    kappa_max_1pm : largest curvature of the invariant set [1/m] (None: no invariant set).
    with_alpha_max : also bisect for the largest certified decay rate.

    Raises
    ------
    InfeasibleError
        With a diagnosis when the LMIs have no certified solution.
    """
    from lpvlane.lpv.io import read_reduction_dict
    from lpvlane.lpv.reduction import Reduction
    from lpvlane.synthesis import SynthesisSettings
    from lpvlane.synthesis.design import design as _design
    from lpvlane.vehicle.lateral import lane_keeping_lpv

    if isinstance(reduction, Reduction):
        red = reduction.summary
    elif isinstance(reduction, dict):
        red = reduction
    elif isinstance(reduction, (str, Path)):
        red = read_reduction_dict(reduction)
    else:
        raise ConfigError(f"design: reduction must be a Reduction, a dict or a path, got "
                          f"{type(reduction).__name__}")
    veh = _vehicle(vehicle, red)
    d = _design(kind, red, lane_keeping_lpv(veh), settings or SynthesisSettings(),
                None if theta is None else np.asarray(theta, float), kappa_max_1pm,
                with_alpha_max)
    values = {f.name: getattr(d, f.name) for f in dataclasses.fields(Design)}
    return LaneKeepingDesign(**values, vehicle=veh, reduction=red)


def collect(settings: Any = None, *, vehicle: "VehicleParams | str" = "bmw_320i",
            workers: int = 1) -> dict:
    """Collect theta(t) on the highway road family (``lpvlane collect`` without the file).

    Returns the dict of arrays ``theta`` (N, 5), ``t_s``, ``run_id`` and ``meta``.
    """
    from lpvlane.experiments.collect import CollectSettings
    from lpvlane.experiments.collect import collect as _collect
    from lpvlane.vehicle.params import VehicleParams, load_vehicle

    veh = vehicle if isinstance(vehicle, VehicleParams) else load_vehicle(vehicle)
    return _collect(settings or CollectSettings(), veh, workers=workers)


def simulate(controller: "LaneKeepingDesign | ScheduledStateFeedback",
             road: "Road | str" = "interchange", *,
             vehicle: "VehicleParams | str | None" = None,
             settings: "ClosedLoopSettings | None" = None, cruise_speed_kph: float = 80.0,
             speed_control: bool = True, name: str | None = None) -> "SimResult":
    """One closed-loop run of a design (or an online controller) on a road.

    Parameters
    ----------
    controller : a design from :func:`design` or a controller from ``Design.controller()``.
    road : a :class:`~lpvlane.road.geometry.Road` or a preset name (``interchange``).
    vehicle : plant vehicle; default the design's vehicle (required for a bare controller).
    settings : closed-loop settings (default :class:`~lpvlane.sim.ClosedLoopSettings`()).
    cruise_speed_kph : cruise speed [km/h]; the constant speed when ``speed_control`` is off.
    speed_control : follow the roll-limited speed profile (True) or hold the cruise speed.
    name : run name in the result (default the design kind).

    Raises
    ------
    SimulationError
        When the run stops early; ``exc.result`` holds the log up to that point.
    """
    from lpvlane.road.presets import get_road
    from lpvlane.sim.closed_loop import ClosedLoopSettings
    from lpvlane.sim.closed_loop import simulate as _simulate
    from lpvlane.vehicle.params import VehicleParams, load_vehicle
    from lpvlane.vehicle.tyre import load_tyre

    if isinstance(controller, LaneKeepingDesign):
        veh = controller.vehicle if vehicle is None else vehicle
        ctrl = controller.controller()
        run_name = name or controller.kind
    else:
        if vehicle is None:
            raise ConfigError("simulate: a bare controller needs vehicle= (a design knows it)")
        veh, ctrl, run_name = vehicle, controller, name or getattr(controller, "design", "run")
    veh = veh if isinstance(veh, VehicleParams) else load_vehicle(veh)
    rd = get_road(road) if isinstance(road, str) else road
    loop = dataclasses.replace(settings or ClosedLoopSettings(), speed_control=speed_control)
    return _simulate(veh, load_tyre(veh.tyre), rd, ctrl, loop,
                     cruise_speed_mps=cruise_speed_kph / 3.6, name=run_name)
