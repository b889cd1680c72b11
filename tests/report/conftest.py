"""A small reproduce-like folder for the report tests (about 15 s, built once per session).

The real ``reproduce`` also designs the 32-vertex lpv-full controller (tens of seconds); the
report does not need it, so this fixture runs the public stages on one short highway road:
collect -> reduce -> design lti and lpv-reduced -> the interchange runs (LTI also without
speed control) -> results.json -> :func:`lpvlane.report.build.build_report`.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from lpvlane.atomic import atomic_write_json
from lpvlane.control.lateral import lateral_controller
from lpvlane.experiments.collect import CollectSettings, collect, write_theta
from lpvlane.experiments.config import ExperimentSettings, settings_dict
from lpvlane.experiments.design import run_design
from lpvlane.experiments.reduce import run_reduce
from lpvlane.road.presets import get_road
from lpvlane.sim.closed_loop import simulate
from lpvlane.sim.metrics import run_metrics
from lpvlane.vehicle.params import load_vehicle
from lpvlane.vehicle.tyre import load_tyre

COLLECT = CollectSettings(n_roads=1, road_length_m=1000.0)


def make_folder(out: Path) -> dict:
    """Write the artefacts of a reduced reproduce run into ``out``; returns results.json."""
    st = dataclasses.replace(ExperimentSettings(), collect=COLLECT)
    veh = load_vehicle(st.vehicle)
    tyre = load_tyre(veh.tyre)
    (out / "controllers").mkdir(parents=True)
    (out / "runs").mkdir()
    write_theta(out / "theta.npz", collect(COLLECT, veh, tyre, st.loop))
    red = run_reduce(out / "theta.npz", out / "reduction.json")
    synthesis, runs = {}, {}
    for name, kind in (("lti", "lti"), ("lpv_reduced", "lpv-reduced")):
        d = run_design(out / "reduction.json", kind, settings=st.synthesis,
                       out=out / "controllers" / f"{name}.json", vehicle=st.vehicle)
        synthesis[name] = {"vertices": d.n_vertices, "lmi_count": d.lmi_count,
                           "alpha": d.alpha, "alpha_max": d.alpha_max, "gamma": d.gamma,
                           "gamma_required": d.gamma_required, "gamma_holds": d.gamma_holds,
                           "max_eig_phi": d.max_eig_phi, "certified": d.certified}
    road = get_road(st.road)
    for run, design, sc in (("lti", "lti", True), ("lpv_reduced", "lpv_reduced", True),
                            ("lti_no_speed_control", "lti", False)):
        ctrl = lateral_controller(out / "controllers" / f"{design}.json", veh.steer_max_rad)
        res = simulate(veh, tyre, road, ctrl, dataclasses.replace(st.loop, speed_control=sc),
                       cruise_speed_mps=st.cruise_speed_kph / 3.6, name=run)
        res.to_parquet(out / "runs" / f"{run}.parquet")
        runs[run] = dict(run_metrics(res), control_steps=res.meta.get("control_steps"))
    a, b = runs["lti"]["ey_rms_m"], runs["lpv_reduced"]["ey_rms_m"]
    results = {"runs": runs, "synthesis": synthesis,
               "comparison": {"ey_rms_reduction_pct": 100 * (a - b) / a,
                              "ey_max_reduction_pct": 0.0},
               "reduction": {"v_m": red.summary["v_m"], "polytope": "tight-simplex"},
               "settings": settings_dict(st), "synthesis_settings": settings_dict(st.synthesis),
               "notes": [], "versions": {}}
    atomic_write_json(out / "results.json", results)
    return results


@pytest.fixture(scope="session")
def report_dir(tmp_path_factory) -> Path:
    """A folder with the artefacts and report.html (built by build_report)."""
    from lpvlane.report.build import build_report

    out = tmp_path_factory.mktemp("report") / "run"
    make_folder(out)
    # a campaign and a scenario suite next to the run: the report must show both
    atomic_write_json(out / "campaign.json", {"rows": [
        {"variant": "defaults", "lti": {"ey_rms_m": 0.15, "ey_max_m": 0.2},
         "lpv_reduced": {"ey_rms_m": 0.1, "ey_max_m": 0.18}, "ey_rms_reduction_pct": 33.3}]})
    (out / "suite").mkdir()
    (out / "suite" / "suite_report.html").write_text("<!doctype html><title>suite</title>")
    build_report(out)
    return out


@pytest.fixture()
def results(report_dir) -> dict:
    return json.loads((report_dir / "results.json").read_text())
