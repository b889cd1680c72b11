"""lpvlane: robust LPV lane-keeping control with PCA-based scheduling-variable reduction.

The main objects have a top-level home (imported lazily, so ``import lpvlane`` stays fast)::

    import lpvlane

    data = lpvlane.collect(lpvlane.CollectSettings(n_roads=1, road_length_m=1000.0))
    red = lpvlane.build_reduction(data["theta"], m=3)
    d = lpvlane.design(red, "lpv-reduced", theta=data["theta"])
    run = lpvlane.simulate(d, road="interchange")
    run.plot("run.png")

See :mod:`lpvlane.api` for the wrappers and ``docs/config.md`` for every setting.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: public name -> (module, attribute)
_EXPORTS: dict[str, tuple[str, str]] = {
    # the composed workflow
    "collect": ("lpvlane.api", "collect"),
    "design": ("lpvlane.api", "design"),
    "simulate": ("lpvlane.api", "simulate"),
    "LaneKeepingDesign": ("lpvlane.api", "LaneKeepingDesign"),
    # vehicle and road
    "VehicleParams": ("lpvlane.vehicle.params", "VehicleParams"),
    "load_vehicle": ("lpvlane.vehicle.params", "load_vehicle"),
    "TyreParams": ("lpvlane.vehicle.tyre", "TyreParams"),
    "load_tyre": ("lpvlane.vehicle.tyre", "load_tyre"),
    "lane_keeping_lpv": ("lpvlane.vehicle.lateral", "lane_keeping_lpv"),
    "Road": ("lpvlane.road.geometry", "Road"),
    "get_road": ("lpvlane.road.presets", "get_road"),
    # data, reduction, synthesis
    "CollectSettings": ("lpvlane.experiments.collect", "CollectSettings"),
    "Reduction": ("lpvlane.lpv.reduction", "Reduction"),
    "build_reduction": ("lpvlane.lpv.reduction", "build_reduction"),
    "load_reduction": ("lpvlane.lpv.io", "load_reduction"),
    "SynthesisSettings": ("lpvlane.synthesis.settings", "SynthesisSettings"),
    "Design": ("lpvlane.synthesis.design", "Design"),
    "verify_controller_json": ("lpvlane.synthesis.export", "verify_controller_json"),
    "lateral_controller": ("lpvlane.control.lateral", "lateral_controller"),
    # closed loop and results
    "ClosedLoopSettings": ("lpvlane.sim.closed_loop", "ClosedLoopSettings"),
    "SimResult": ("lpvlane.plant.result", "SimResult"),
    "plot_results": ("lpvlane.plant.result", "plot_results"),
    "run_metrics": ("lpvlane.sim.metrics", "run_metrics"),
    # configuration
    "ExperimentSettings": ("lpvlane.experiments.config", "ExperimentSettings"),
    "load_settings": ("lpvlane.experiments.config", "load_settings"),
}

__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from lpvlane.api import LaneKeepingDesign, collect, design, simulate
    from lpvlane.control.lateral import lateral_controller
    from lpvlane.experiments.collect import CollectSettings
    from lpvlane.experiments.config import ExperimentSettings, load_settings
    from lpvlane.lpv.io import load_reduction
    from lpvlane.lpv.reduction import Reduction, build_reduction
    from lpvlane.plant.result import SimResult, plot_results
    from lpvlane.road.geometry import Road
    from lpvlane.road.presets import get_road
    from lpvlane.sim.closed_loop import ClosedLoopSettings
    from lpvlane.sim.metrics import run_metrics
    from lpvlane.synthesis.design import Design
    from lpvlane.synthesis.export import verify_controller_json
    from lpvlane.synthesis.settings import SynthesisSettings
    from lpvlane.vehicle.lateral import lane_keeping_lpv
    from lpvlane.vehicle.params import VehicleParams, load_vehicle
    from lpvlane.vehicle.tyre import TyreParams, load_tyre


def __getattr__(name: str) -> Any:
    """Lazy attribute access (PEP 562): the subpackage is imported on first use."""
    try:
        module, attr = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'lpvlane' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
