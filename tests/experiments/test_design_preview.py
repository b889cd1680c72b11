"""Each design's own curvature preview (experiments.preview, docs/synthesis.md section 19):
chosen on the design vehicle's full plant, stored in controller.json, re-checked, and used
by the loop only with ``preview_source = "design"``."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "synthesis"))
from synthesis_data import make_reduction, make_theta  # noqa: E402

from lpvlane.errors import ParameterError  # noqa: E402
from lpvlane.synthesis import SynthesisSettings  # noqa: E402

CANDIDATES = (0.05, 0.15, 0.3)


@pytest.fixture(scope="module")
def lti_with_preview(tmp_path_factory):
    from lpvlane.experiments.design import run_design

    out = tmp_path_factory.mktemp("preview") / "controller.json"
    st = SynthesisSettings(design_preview=True, design_preview_candidates_s=CANDIDATES)
    run_design(make_reduction(make_theta(), polytope="box"), "lti", settings=st, out=out)
    return out, json.loads(out.read_text())


def test_the_stored_preview_is_the_argmin_of_its_own_measurements(lti_with_preview):
    _, data = lti_with_preview
    ff = data["feedforward"]
    rec = ff["preview"]
    assert ff["reference"] == "steady" and rec["candidates_s"] == list(CANDIDATES)
    geo = rec["geo_mean_rms_m"]
    assert all(g is not None and math.isfinite(g) and g > 0 for g in geo)
    assert ff["preview_s"] == CANDIDATES[geo.index(min(geo))]
    # the three candidates are far apart, so the manoeuvres must tell them apart
    assert max(geo) > 1.2 * min(geo)
    for row, g in zip(rec["rms_m"], geo):
        assert g == pytest.approx(math.exp(sum(math.log(v) for v in row) / len(row)))


def test_a_stored_rms_is_what_the_loop_drives(lti_with_preview):
    """Verify, don't trust: one manoeuvre re-simulated at the chosen preview, through
    ``preview_source = "design"``, gives the stored RMS."""
    from lpvlane.control.lateral import lateral_controller
    from lpvlane.experiments.preview import MANOEUVRES
    from lpvlane.experiments.suite import build_loop, scenario_seed
    from lpvlane.road.presets import road_from_spec
    from lpvlane.sim.closed_loop import simulate
    from lpvlane.sim.metrics import run_metrics

    _, data = lti_with_preview
    ctrl = lateral_controller(data, 0.6)
    name, road, speed = MANOEUVRES[2]
    loop, cruise = build_loop({"feedforward_tuning": {"preview_s": 0.9,
                                                      "preview_source": "design"}},
                              {"speed": speed, "sensing": {"camera_latency_s": 0.1}},
                              scenario_seed(name))
    res = simulate(ctrl.model_vehicle, ctrl.model_tyre, road_from_spec(road, name), ctrl,
                   loop, cruise_speed_mps=cruise)
    i = CANDIDATES.index(data["feedforward"]["preview_s"])
    assert run_metrics(res)["ey_rms_m"] == pytest.approx(
        data["feedforward"]["preview"]["rms_m"][i][2], rel=1e-9)


def test_verify_refuses_a_tampered_preview(lti_with_preview, tmp_path):
    from lpvlane.synthesis.export import load_controller

    path, data = lti_with_preview
    load_controller(path)  # the file as written verifies
    data = json.loads(json.dumps(data))
    data["feedforward"]["preview_s"] = 5.0
    bad = tmp_path / "controller.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(Exception, match="feedforward.preview_s"):
        load_controller(bad)


@pytest.mark.parametrize("kw", [{"design_preview": 1}, {"design_preview_candidates_s": ()},
                                {"design_preview_candidates_s": (0.1, 0.1)},
                                {"design_preview_candidates_s": (0.1, 2.5)},
                                {"design_preview_candidates_s": (0.1, True)}])
def test_bad_preview_settings_are_one_line_errors(kw):
    with pytest.raises(ParameterError, match=next(iter(kw))):
        SynthesisSettings(**kw)
