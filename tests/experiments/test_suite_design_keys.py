"""Design cache keys of a suite plan: the EFFECTIVE synthesis settings decide whether two
scenarios share a design (an explicit default is the same design, a changed setting or a
changed default is a new one), so a cached design is never reused for other settings."""

from __future__ import annotations

from lpvlane.experiments.suite import load_suite
from lpvlane.experiments.suite_run import plan
from lpvlane.synthesis import SynthesisSettings

SUITE = """
name = "keys"
[design]
collect = {{ n_roads = 1, road_length_m = 1000.0 }}
[defaults]
controllers = ["lti", "lpv-reduced"]
[[scenario]]
name = "plain"
road = {{ kind = "arc", radius_m = 300, angle_deg = 30 }}
[[scenario]]
name = "explicit-default"
road = {{ kind = "arc", radius_m = 300, angle_deg = 30 }}
synthesis = {{ alpha = {alpha} }}
[[scenario]]
name = "other-alpha"
road = {{ kind = "arc", radius_m = 300, angle_deg = 30 }}
synthesis = {{ alpha = {other} }}
"""


def _keys(tmp_path, alpha: float, other: float) -> dict:
    f = tmp_path / "keys.toml"
    f.write_text(SUITE.format(alpha=alpha, other=other))
    p = plan(load_suite(f, check_drivable=False))
    return {(sc.name, c): key for sc, c, key, _ in p.runs}, p


def test_effective_settings_decide_the_design_key(tmp_path):
    a0 = SynthesisSettings().alpha
    keys, p = _keys(tmp_path, a0, 0.5 * a0)
    for c in ("lti", "lpv-reduced"):
        assert keys[("plain", c)] == keys[("explicit-default", c)]
        assert keys[("plain", c)] != keys[("other-alpha", c)]
    assert len(p.designs) == 4 and len(p.data) == 1
    assert keys[("plain", "lti")] != keys[("plain", "lpv-reduced")]
