"""Stage: one closed-loop run of a controller.json on a road (``lpvlane simulate``)."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from lpvlane.control.lateral import lateral_controller
from lpvlane.errors import ConfigError, SimulationError
from lpvlane.experiments.common import plant_differences, plant_record
from lpvlane.experiments.config import load_settings
from lpvlane.outdir import check_output_file
from lpvlane.road.presets import get_road
from lpvlane.sim.closed_loop import simulate
from lpvlane.sim.metrics import run_metrics
from lpvlane.synthesis.export import read_controller_json
from lpvlane.vehicle.params import load_vehicle
from lpvlane.validation import check_range
from lpvlane.vehicle.tyre import load_tyre


def check_plant(spec: dict, veh, tyre, context: str) -> str | None:
    """None if the controller was designed for this plant, else a text naming the differences.

    With a ``plant`` record (written by ``lpvlane design``) every physical vehicle and tyre
    parameter is compared through its hash; older files are compared on the five numbers of
    the lateral model that the file holds.
    """
    rec = plant_record(veh, tyre)
    plant = spec.get("plant")
    if isinstance(plant, dict) and isinstance(plant.get("sha256"), str):
        if plant["sha256"] == rec["sha256"]:
            return None
        diff = plant_differences(plant.get("params", {}), rec["params"])
        return (f"{context}: designed for vehicle {plant.get('vehicle_name')!r} / tyre "
                f"{plant.get('tyre_name')!r} (parameter hash {plant['sha256'][:12]}), the plant "
                f"is {veh.name!r} / {tyre.name!r} ({rec['sha256'][:12]}): {diff or 'differs'}")
    used = spec.get("vehicle", {})
    for key in ("mass_kg", "yaw_inertia_kgm2", "lf_m", "lr_m", "lookahead_m"):
        if key in used:
            want = check_range(f"vehicle.{key}", used[key], context=context)
            if abs(want - getattr(veh, key)) > 1e-6 * max(1.0, abs(want)):
                return (f"{context}: designed with {key} = {want}, the plant has "
                        f"{getattr(veh, key)}")
    return None


def cli_simulate(args) -> int:
    path = Path(args.controller)
    out = check_output_file(args.out, (".parquet", ".csv"))
    figures = getattr(args, "figures", None)
    if figures is not None:
        check_output_file(figures, (".png", ".svg", ".pdf"), what="--figures")
    spec = read_controller_json(path)
    st = load_settings(args.config)
    road = get_road(args.road)
    veh = load_vehicle(st.vehicle)
    tyre = load_tyre(veh.tyre)
    msg = check_plant(spec, veh, tyre, str(path))
    if msg is not None:
        if not args.allow_vehicle_mismatch:
            raise ConfigError(msg + " (use --allow-vehicle-mismatch to run it anyway)")
        print(f"warning: {msg}")
    cruise = st.cruise_speed_kph / 3.6
    loop = dataclasses.replace(st.loop, speed_control=not args.no_speed_control)
    ctrl = lateral_controller(spec, veh.steer_max_rad)
    status = 0
    try:
        res = simulate(veh, tyre, road, ctrl, loop, cruise_speed_mps=cruise, name=path.stem)
    except SimulationError as exc:
        print(f"simulation stopped: {exc}")
        res, status = exc.result, 1
    if res is None or len(res) == 0:
        return 1
    if out.suffix == ".csv":
        res.to_csv(out)
    else:
        res.to_parquet(out)
    print(f"wrote {out} ({len(res)} rows)")
    from lpvlane.experiments.plot import format_metrics, plot_run_files, polytope_warning

    metrics = run_metrics(res, controller=path)
    print(format_metrics(metrics))
    if metrics["left_certified_set"]:
        print(f"note: the run leaves the certified set ({metrics['certified_set']}): "
              f"{100 * metrics['coverage']:.1f} % of its samples are covered by the certificate")
    warn = polytope_warning(path.stem, metrics)
    if warn:
        print(f"warning: {warn}", file=sys.stderr)
    if figures is not None:
        print(f"wrote {plot_run_files([str(out)], figures)}")
    if res.meta.get("stop_reason") == "lane_bound":
        # The car left the road: a result worth keeping (written above), never a success.
        print(f"run stopped: |e_y| exceeded the lane bound "
              f"({loop.lane_bound_m:g} m, loop.lane_bound_m)", file=sys.stderr)
        status = 1
    return status
