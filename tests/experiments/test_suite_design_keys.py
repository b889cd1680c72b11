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


NOISE_SUITE = """
name = "noise-keys"
[design]
collect = {{ n_roads = 1, road_length_m = 1000.0 }}
[defaults]
controllers = ["lti", "lqr-scheduled", "lti-robust", "lpv-reduced-robust"]
[[scenario]]
name = "clean"
road = {{ kind = "arc", radius_m = 300, angle_deg = 30 }}
[[scenario]]
name = "faint"
road = {{ kind = "arc", radius_m = 300, angle_deg = 30 }}
sensing = {{ camera_noise_m = 0.005 }}
[[scenario]]
name = "noisy"
road = {{ kind = "arc", radius_m = 300, angle_deg = 30 }}
sensing = {{ camera_noise_m = 0.03 }}
[[scenario]]
name = "noisy-explicit"
road = {{ kind = "arc", radius_m = 300, angle_deg = 30 }}
sensing = {{ camera_noise_m = 0.03 }}
synthesis = {{ camera_noise_m = 0.0 }}
"""


def test_robust_kinds_are_designed_for_the_scenarios_camera_noise(tmp_path):
    """The camera noise of a scenario reaches the noise-aware kinds only: a noisy camera
    (>= the threshold) is a new robust design, a faint one and every other kind share the
    noise-free design, and an explicit synthesis.camera_noise_m wins."""
    f = tmp_path / "noise.toml"
    f.write_text(NOISE_SUITE.format())
    p = plan(load_suite(f, check_drivable=False))
    keys = {(sc.name, c): key for sc, c, key, _ in p.runs}
    for c in ("lti", "lqr-scheduled"):
        assert keys[("clean", c)] == keys[("faint", c)] == keys[("noisy", c)]
    for c in ("lti-robust", "lpv-reduced-robust"):
        assert keys[("clean", c)] == keys[("faint", c)] == keys[("noisy-explicit", c)]
        assert keys[("noisy", c)] != keys[("clean", c)]
        assert p.designs[keys[("noisy", c)]][2]["camera_noise_m"] == 0.03
    assert len(p.designs) == 6
