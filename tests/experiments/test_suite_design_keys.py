"""Design cache keys of a suite plan: the EFFECTIVE synthesis settings decide whether two
scenarios share a design (an explicit default is the same design, a changed setting or a
changed default is a new one), so a cached design is never reused for other settings. The
same holds for a run's row key and the effective loop settings."""

from __future__ import annotations

from lpvlane.experiments.suite import load_suite
from lpvlane.experiments.suite_run import _base_row, plan
from lpvlane.synthesis import SynthesisSettings

def _suite(name: str, controllers: str, scenarios: list[tuple[str, str]]) -> str:
    """A one-road suite: a 1 km collection, the controllers, and (name, extra TOML line)
    scenarios on the same arc."""
    head = (f'name = "{name}"\n[design]\ncollect = {{ n_roads = 1, road_length_m = 1000.0 }}\n'
            f"[defaults]\ncontrollers = {controllers}\n")
    return head + "".join(f'[[scenario]]\nname = "{n}"\n'
                          'road = { kind = "arc", radius_m = 300, angle_deg = 30 }\n'
                          f"{extra}\n" for n, extra in scenarios)


def _keys(tmp_path, alpha: float, other: float) -> dict:
    f = tmp_path / "keys.toml"
    f.write_text(_suite("keys", '["lti", "lpv-reduced"]', [
        ("plain", ""), ("explicit-default", f"synthesis = {{ alpha = {alpha} }}"),
        ("other-alpha", f"synthesis = {{ alpha = {other} }}")]))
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


def test_robust_kinds_are_designed_for_the_scenarios_camera_noise(tmp_path):
    """The camera noise of a scenario reaches the noise-aware kinds only: a noisy camera
    (>= the threshold) is a new robust design, a faint one and every other kind share the
    noise-free design, and an explicit synthesis.camera_noise_m wins."""
    f = tmp_path / "noise.toml"
    kinds = '["lti", "lqr-scheduled", "lti-robust", "lpv-reduced-robust"]'
    f.write_text(_suite("noise-keys", kinds, [
        ("clean", ""), ("faint", "sensing = { camera_noise_m = 0.005 }"),
        ("noisy", "sensing = { camera_noise_m = 0.03 }"),
        ("noisy-explicit",
         "sensing = { camera_noise_m = 0.03 }\nsynthesis = { camera_noise_m = 0.0 }")]))
    p = plan(load_suite(f, check_drivable=False))
    keys = {(sc.name, c): key for sc, c, key, _ in p.runs}
    for c in ("lti", "lqr-scheduled"):
        assert keys[("clean", c)] == keys[("faint", c)] == keys[("noisy", c)]
    for c in ("lti-robust", "lpv-reduced-robust"):
        assert keys[("clean", c)] == keys[("faint", c)] == keys[("noisy-explicit", c)]
        assert keys[("noisy", c)] != keys[("clean", c)]
        assert p.designs[keys[("noisy", c)]][2]["camera_noise_m"] == 0.03
    assert len(p.designs) == 6


def test_effective_loop_settings_decide_the_run_key(tmp_path):
    """A suite row is rerun on a resumed folder when its run_key changes. The key hashes the
    EFFECTIVE loop settings: an explicit default in the suite's [loop] gives the same key as
    none (so a changed default changes the key of every row that relies on it), another
    value a new one."""
    from lpvlane.control.stiffness import StiffnessSettings
    from lpvlane.road.presets import arc

    f = tmp_path / "rk.toml"
    f.write_text(_suite("rk", '["lti"]', [("plain", "")]))
    sc = load_suite(f, check_drivable=False).scenarios[0]
    road = arc(radius_m=300.0, angle_deg=30.0)

    def key(loop: dict) -> str:
        return _base_row(sc, "lti", "d", road, loop, "h")["run_key"]

    rho = StiffnessSettings().prior_correlation
    plain = key({})
    assert key({"stiffness": {"prior_correlation": rho}}) == plain
    assert key({"stiffness": {"prior_correlation": 0.5 * rho}}) != plain
    assert key({"max_duration_s": 123.0}) != plain
