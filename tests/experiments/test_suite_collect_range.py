"""Suite designs collect over the speed range the suites drive (issue #10 item 4)."""

from lpvlane.experiments.collect import CollectSettings
from lpvlane.experiments.suite import load_suite
from lpvlane.experiments.suite_run import SUITE_COLLECT_DEFAULTS, plan

SUITE = """
name = "range"
{design}
[defaults]
controllers = ["lti"]
speed = {{ mode = "constant", kph = 60 }}
[[scenario]]
name = "arc"
road = {{ kind = "arc", radius_m = 300, angle_deg = 20, transition_m = 30, approach_m = 60, exit_m = 80 }}
"""


def _collect(tmp_path, design: str) -> dict:
    p = tmp_path / "s.toml"
    p.write_text(SUITE.format(design=design))
    (_, collect, _), = plan(load_suite(p)).data.values()
    return collect


def test_suite_collects_30_130_unless_the_suite_says(tmp_path):
    c = _collect(tmp_path, "")
    assert (c["speed_min_kph"], c["speed_max_kph"]) == (30.0, 130.0)
    # reproduce's CollectSettings keep the paper's range
    assert (CollectSettings().speed_min_kph, CollectSettings().speed_max_kph) == (40.0, 110.0)
    c = _collect(tmp_path, "[design]\ncollect = { speed_min_kph = 50.0, n_roads = 2 }")
    assert c == {**SUITE_COLLECT_DEFAULTS, "speed_min_kph": 50.0, "n_roads": 2}
