"""Simulated delay margin of controllers against their compensated-loop model (issue #10 item 3).

Usage::

    python benchmarks/sim_delay_margin.py CONTROLLER.json [...] [--assumed 0.1] [--step 0.02]
        [--max 0.5] [--json FILE]

For each controller (a controller.json, e.g. ``out/reproduce/controllers/*.json`` or a suite's
``designs/*.json``) on its vehicle preset: the estimator assumes ``--assumed`` seconds of camera
latency (compensated), the TRUE camera latency is raised from the assumed one in ``--step``
steps until the run does not reach the road end inside the lane; the last latency that did is
the *simulated margin*. Two roads: the paper's interchange (roll-limited speed, cruise 80 km/h)
and an R = 600 m curve at a constant 100 km/h. Beside it, the compensated-loop MODEL
(:func:`lpvlane.synthesis.ffloop.compensated_delay_margin_steps`) of the controller's own
scheduled gain frozen at the curve run's mean speed and axle stiffness (the plant's, in the
arc), and the smallest per-vertex margin stored in controller.json. Everything is measured;
the loop is the default loop (feed-forward, estimated scheduling, the controller's own
feed-forward reference) apart from the latencies.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

SUITE = """
name = "delay-margin-check"
[loop]
max_duration_s = 300
[defaults]
vehicle = "{vehicle}"
sensing = {{ camera_latency_s = 0.1, camera_rate_hz = 20 }}
controllers = ["lti"]
[[scenario]]
name = "interchange"
road = {{ kind = "interchange" }}
speed = {{ mode = "roll-limited", cruise_kph = 80 }}
[[scenario]]
name = "curve-R600-100kph"
road = {{ kind = "arc", radius_m = 600, angle_deg = 40, transition_m = 100, approach_m = 100, exit_m = 100 }}
speed = {{ mode = "constant", kph = 100 }}
"""


def _run(data: dict, sc, suite, latency_s: float, assumed_s: float):
    from lpvlane.control.lateral import lateral_controller
    from lpvlane.errors import SimulationError
    from lpvlane.experiments.suite import build_loop, build_road, build_vehicle, scenario_seed
    from lpvlane.sim.closed_loop import simulate
    from lpvlane.sim.metrics import run_metrics

    veh, tyre = build_vehicle(sc.spec["vehicle"])
    road = build_road(sc.spec, suite.base_dir, sc.name)
    loop, cruise = build_loop(suite.loop, sc.spec, scenario_seed(sc.name))
    loop = dataclasses.replace(loop, assumed_latency_s=assumed_s, camera_timeout_s=2.0,
                               camera=dataclasses.replace(loop.camera, latency_s=latency_s))
    ctrl = lateral_controller(data, veh.steer_max_rad)
    try:
        res = simulate(veh, tyre, road, ctrl, loop, cruise_speed_mps=cruise)
    except SimulationError as exc:
        res = exc.result
    m = run_metrics(res)
    return m["stop_reason"] == "road_end" and not m["left_lane"], m, res


def _model_margin_s(data: dict, res, assumed_s: float) -> float:
    """Compensated-loop model margin of the controller's gain frozen at the run's arc point."""
    from lpvlane.control.lateral import lateral_controller
    from lpvlane.synthesis.ffloop import compensated_delay_margin_steps
    from lpvlane.vehicle import lane_keeping_lpv, load_vehicle
    from lpvlane.vehicle.lateral import theta_from

    df = res.to_pandas()
    k = df["kappa_road_1pm"].abs()
    arc = df[k >= 0.99 * k.max()]
    v, cf, cr = (float(arc[c].mean()) for c in ("vx_mps", "cf_axle_nprad", "cr_axle_nprad"))
    th = np.asarray(theta_from(v, cf, cr), float).ravel()
    veh = load_vehicle(data["vehicle"]["name"])
    A, B, E = lane_keeping_lpv(veh).evaluate(th[None])
    gain = lateral_controller(data, veh.steer_max_rad).gain(th).reshape(1, 4)
    comp = (data.get("delay_margin") or {}).get("compensated") or {}
    dt = float(comp.get("dt_s", 0.01))
    tau = float(comp.get("actuator_tau_s", veh.steer_time_constant_s))
    da = int(round(assumed_s / dt))
    steps = compensated_delay_margin_steps(A, B, E, gain, assumed_steps=da, max_steps=da + 60,
                                           dt_s=dt, actuator_tau_s=tau)[0]
    return steps * dt


def main(argv=None) -> int:
    warnings.simplefilter("ignore")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("controllers", nargs="+")
    ap.add_argument("--assumed", type=float, default=0.1, help="assumed latency [s]")
    ap.add_argument("--step", type=float, default=0.02, help="true-latency step [s]")
    ap.add_argument("--max", type=float, default=0.5, help="largest true latency tried [s]")
    ap.add_argument("--json", help="write the table as JSON")
    a = ap.parse_args(argv)
    from lpvlane.experiments.suite import load_suite

    rows = []
    for path in a.controllers:
        data = json.loads(Path(path).read_text())
        with tempfile.TemporaryDirectory() as tmp:
            f = Path(tmp) / "dm.toml"
            f.write_text(SUITE.format(vehicle=data["vehicle"]["name"]))
            suite = load_suite(f, check_drivable=False)
        row = {"controller": Path(path).name, "design": data.get("design")}
        for sc in suite.scenarios:
            best, last_res, why = None, None, ""
            for lat in np.arange(a.assumed, a.max + 1e-9, a.step):
                ok, m, res = _run(data, sc, suite, float(lat), a.assumed)
                if not ok:
                    why = f"{lat:.2f} s: {m['stop_reason'][:40]}"
                    break
                best, last_res = round(float(lat), 3), res
            row[sc.name] = {"simulated_s": best, "first_failure": why}
            if sc.name.startswith("curve") and last_res is not None:
                row["model_at_curve_s"] = round(_model_margin_s(data, last_res, a.assumed), 3)
        comp = (data.get("delay_margin") or {}).get("compensated") or {}
        if comp:
            row["certified_min_vertex_s"] = round(min(comp["vertex_max_steps"]) * comp["dt_s"], 3)
        rows.append(row)
        sim_c = row["curve-R600-100kph"]["simulated_s"]
        mod = row.get("model_at_curve_s")
        ratio = f"{mod / sim_c:.2f}" if mod and sim_c else "-"
        print(f"{row['controller']:40s} interchange {row['interchange']['simulated_s']} s, "
              f"100 km/h curve {sim_c} s; model at the curve {mod} s (model/sim {ratio}); "
              f"certified min vertex {row.get('certified_min_vertex_s')} s", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
