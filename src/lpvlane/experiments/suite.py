"""Scenario suites: TOML files of roads x vehicles x speeds x sensing x controllers, validated.

A suite file (the key names are the interface)::

    name = "my-suite"
    baseline = "lti"                # optional: the controller the report compares against
    [design]                        # optional: how designs are made (shared by all scenarios)
    collect = { n_roads = 6 }       #   CollectSettings overrides (data on the highway family)
    reduce = { m = 3 }              #   ReduceSettings overrides
    synthesis = { alpha = 0.5 }     #   SynthesisSettings overrides
    [loop]                          # optional: ClosedLoopSettings overrides for every run
    max_duration_s = 300
    [defaults]                      # any scenario key; a scenario overrides it
    vehicle = "bmw_320i"            # a preset name, or a table as below
    speed = { mode = "roll-limited", cruise_kph = 80 }     # or { mode = "constant", kph = 100 }
    sensing = { camera_latency_s = 0.0, camera_rate_hz = 20, camera_noise_m = 0.0,
                yaw_rate_noise_radps = 0.0 }
    controllers = ["lti", "lpv-reduced", "lpv-full"]        # design names or controller.json paths
    design_for = "nominal"          # "nominal": designed for the preset; "actual": for the variant

    [[scenario]]
    name = "arc-left"
    road = { kind = "arc", radius_m = 80, direction = "left", angle_deg = 180 }

    [[matrix]]                      # cross product of the listed values, names generated
    road = [{ kind = "s-bend", radius_m = 100, angle_deg = 60, transition_m = 40 }]
    vehicle = [{ preset = "bmw_320i", payload_kg = 250, payload_x_m = -0.5 }]
    sensing = [{ camera_latency_s = 0.1 }]

Scenario keys: ``name``, ``family`` (report grouping; default the road kind), ``road``,
``vehicle``, ``speed``, ``sensing``, ``controllers``, ``design_for``, ``synthesis`` (per-scenario
synthesis overrides: designs differ, so this is how a synthesis-settings sensitivity study is
written), and ``scheduling`` / ``feedforward`` (passed to the ClosedLoopSettings fields of the
same names). ``sensing`` and ``synthesis`` tables are merged key by key with the defaults; the
other keys replace them. Matrix tables hold lists (crossed) or single values (applied to all);
a matrix ``name`` is the prefix of the generated names.

Everything is checked by :func:`load_suite` before anything runs - unknown keys, wrong types,
unknown road kinds, unreadable OpenDRIVE, invalid vehicle variants, unknown controllers, and
scenarios that cannot be driven (steady lateral acceleration ``V^2 kappa_max`` above
:data:`LATERAL_MARGIN` of the tyre's friction limit ``mu_y g`` at the scenario's constant
speed or its roll-limited curve speed) - each failure one line naming the suite, the scenario
and the key.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import math
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from lpvlane.conventions import GRAVITY_MPS2
from lpvlane.errors import ConfigError, LpvlaneError
from lpvlane.validation import read_toml, reject_unknown_keys

#: Top-level keys of a suite file.
SUITE_KEYS = ("name", "baseline", "design", "loop", "defaults", "scenario", "matrix")
#: Keys of a scenario (and of [defaults] and [[matrix]] tables).
SCENARIO_KEYS = ("name", "family", "road", "vehicle", "speed", "sensing", "controllers",
                 "design_for", "synthesis", "scheduling", "feedforward")
#: Keys of a vehicle table.
VEHICLE_KEYS = ("preset", "payload_kg", "payload_x_m", "payload_z_m", "cg_height_scale",
                "tyre_friction_scale", "tyre_stiffness_scale")
#: sensing key -> (ClosedLoopSettings path, type)
SENSING_KEYS: dict[str, tuple[tuple[str, str], type]] = {
    "camera_latency_s": (("camera", "latency_s"), float),
    "camera_rate_hz": (("camera", "rate_hz"), float),
    "camera_noise_m": (("camera", "noise_std_m"), float),
    "yaw_rate_noise_radps": (("imu", "yaw_rate_noise_std_radps"), float),
    "yaw_rate_bias_radps": (("imu", "yaw_rate_bias_radps"), float),
}
SPEED_KEYS = {"roll-limited": ("mode", "cruise_kph", "roll_max_deg"),
              "constant": ("mode", "kph")}
DESIGN_FOR = ("nominal", "actual")
#: Largest allowed steady lateral acceleration as a fraction of the friction limit mu_y g.
LATERAL_MARGIN = 0.6
_MERGED = ("sensing", "synthesis")
_DEFAULT_SCENARIO: dict[str, Any] = {
    "vehicle": "bmw_320i",
    "speed": {"mode": "roll-limited", "cruise_kph": 80.0},
    "sensing": {},
    "controllers": ["lti", "lpv-reduced", "lpv-full"],
    "design_for": "nominal",
    "synthesis": {},
}
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+@,=-]*$")


@dataclass(frozen=True)
class Scenario:
    """One resolved scenario: its name, report family and full (merged) table."""

    name: str
    family: str
    spec: dict


@dataclass(frozen=True)
class Suite:
    """A validated suite.

    Attributes
    ----------
    name : suite name.
    source : the file it came from (or ``builtin:<name>``).
    base_dir : folder for relative paths (xodr files, controller.json).
    baseline : controller the report compares against.
    design : ``{"collect": {...}, "reduce": {...}, "synthesis": {...}}`` overrides.
    loop : ClosedLoopSettings overrides for every run.
    scenarios : the scenarios in file order (explicit ones first, then each matrix).
    """

    name: str
    source: str
    base_dir: Path
    baseline: str
    design: dict
    loop: dict
    scenarios: tuple[Scenario, ...]

    def controllers(self) -> list[str]:
        """Every controller named by some scenario, in first-use order."""
        out: list[str] = []
        for sc in self.scenarios:
            for c in sc.spec["controllers"]:
                if c not in out:
                    out.append(c)
        return out


def builtin_suites() -> list[str]:
    """Names of the built-in suites (``lpvlane/data/suites/*.toml``)."""
    d = Path(str(resources.files("lpvlane") / "data" / "suites"))
    return sorted(p.stem for p in d.glob("*.toml"))


def resolve_suite(name_or_path: str | Path) -> Path:
    """Path of a suite file or built-in suite name (one-line error listing the built-ins)."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise ConfigError(f"suite file not found: {p}")
        return p
    cand = Path(str(resources.files("lpvlane") / "data" / "suites" / f"{name_or_path}.toml"))
    if not cand.is_file():
        raise ConfigError(f"unknown suite {str(name_or_path)!r}; built-in suites: "
                          f"{builtin_suites()} (or give a path to a .toml file)")
    return cand


# --------------------------------------------------------------------------- builders
def _ctx(suite: str, scenario: str, key: str | None = None) -> str:
    return f"{suite}: scenario {scenario!r}" + (f", key {key!r}" if key else "")


def build_vehicle(spec: Any, context: str = "vehicle"):
    """(VehicleParams, TyreParams) of a vehicle spec (preset name/path or variant table)."""
    from lpvlane.vehicle.params import load_vehicle, with_payload
    from lpvlane.vehicle.tyre import load_tyre

    if isinstance(spec, str):
        veh = load_vehicle(spec)
        return veh, load_tyre(veh.tyre)
    if not isinstance(spec, dict):
        raise ConfigError(f"{context}: vehicle = {spec!r}; allowed: a preset name or a table "
                          f"with keys {list(VEHICLE_KEYS)}")
    reject_unknown_keys(spec, VEHICLE_KEYS, context, "vehicle key(s)")
    if not isinstance(spec.get("preset"), str):
        raise ConfigError(f"{context}: vehicle.preset = {spec.get('preset')!r}; allowed: a "
                          "preset name or a vehicle TOML path")
    for k in VEHICLE_KEYS[1:]:
        v = spec.get(k)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise ConfigError(f"{context}: vehicle.{k} = {v!r} has the wrong type; allowed: "
                              "a number")
    veh = load_vehicle(spec["preset"])
    veh = with_payload(veh, float(spec.get("payload_kg", 0.0)),
                       float(spec.get("payload_x_m", 0.0)), float(spec.get("payload_z_m", 0.0)),
                       float(spec.get("cg_height_scale", 1.0)))
    tyre = load_tyre(veh.tyre).scaled(float(spec.get("tyre_friction_scale", 1.0)),
                                      float(spec.get("tyre_stiffness_scale", 1.0)))
    return veh, tyre


def design_vehicle_spec(spec: dict) -> Any:
    """The vehicle spec a scenario's designs are made for (``design_for``)."""
    v = spec["vehicle"]
    if spec["design_for"] == "actual" or isinstance(v, str):
        return v
    return v["preset"]


def build_loop(loop_overrides: dict, spec: dict, seed: int, source: str = "suite"):
    """(ClosedLoopSettings, cruise speed [m/s]) of one scenario.

    ``speed`` chooses the speed control (roll-limited profile with a cruise cap, or a held
    constant speed), ``sensing`` the camera and IMU, ``scheduling`` / ``feedforward`` pass to
    the fields of the same names; every random generator is seeded with ``seed``.
    """
    from lpvlane.experiments.config import _override
    from lpvlane.sim.closed_loop import ClosedLoopSettings

    base = _override(ClosedLoopSettings(), dict(loop_overrides), "loop", source)
    changes: dict[str, Any] = {}
    for key in ("scheduling", "feedforward"):
        if key in spec:
            changes[key] = spec[key]
    for key, val in spec.get("sensing", {}).items():
        (table, fld), _tp = SENSING_KEYS[key]
        changes.setdefault(table, {})[fld] = val
    sp = spec["speed"]
    st = _override(base, changes, "loop", source) if changes else base
    plan = st.speed_plan
    if sp["mode"] == "constant":
        cruise = float(sp["kph"]) / 3.6
        speed_control = False
    else:
        cruise = float(sp.get("cruise_kph", 80.0)) / 3.6
        speed_control = True
        if "roll_max_deg" in sp:
            plan = dataclasses.replace(plan, roll_max_rad=math.radians(float(sp["roll_max_deg"])))
    plan = dataclasses.replace(plan, cruise_speed_mps=cruise)
    st = dataclasses.replace(
        st, speed_control=speed_control, speed_plan=plan, seed=seed,
        camera=dataclasses.replace(st.camera, seed=seed),
        imu=dataclasses.replace(st.imu, seed=seed))
    return st, cruise


def scenario_seed(name: str) -> int:
    """Deterministic noise seed of a scenario (from its name; independent of the worker)."""
    return int(hashlib.sha256(name.encode()).hexdigest()[:8], 16)


def build_road(spec: dict, base_dir: Path, context: str):
    from lpvlane.road.presets import road_from_spec

    return road_from_spec(spec["road"], context, base_dir=base_dir)


def steady_lateral_check(road, veh, tyre, loop, cruise_mps: float) -> tuple[float, float, float]:
    """(speed in the tightest curve [m/s], V^2 kappa_max [m/s^2], allowed [m/s^2])."""
    from lpvlane.vehicle.roll import roll_limited_speed_mps

    kmax = float(road.max_abs_curvature)
    v = cruise_mps
    if loop.speed_control and kmax > 0.0:
        v = min(v, float(roll_limited_speed_mps(veh, 1.0 / kmax, loop.speed_plan.roll_max_rad)))
    ay = v * v * kmax
    return v, ay, LATERAL_MARGIN * tyre.peak_friction * GRAVITY_MPS2


# --------------------------------------------------------------------------- parsing
def _check_scenario_keys(table: dict, where: str) -> None:
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: must be a table, got {table!r}")
    reject_unknown_keys(table, SCENARIO_KEYS, where)


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if k in _MERGED and isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = {**out[k], **copy.deepcopy(v)}
        else:
            out[k] = copy.deepcopy(v)
    return out


def _fmt(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def label(key: str, value: Any) -> str:
    """Short, file-name-safe label of one scenario value (for generated names)."""
    if key == "road" and isinstance(value, dict):
        kind = str(value.get("kind", "road"))
        parts = [kind]
        for k, tag in (("radius_m", "R"), ("direction", ""), ("angle_deg", "a"),
                       ("offset_m", "d"), ("length_m", "L"), ("seed", "s"), ("road_id", "id")):
            if k in value:
                parts.append(f"{tag}{_fmt(value[k])}")
        if kind == "xodr":
            parts.insert(1, Path(str(value.get("path", ""))).stem)
        return "-".join(parts)
    if key == "vehicle":
        if isinstance(value, str):
            return Path(value).stem
        parts = [Path(str(value.get("preset", ""))).stem]
        for k, tag in (("payload_kg", "p"), ("cg_height_scale", "h"),
                       ("tyre_friction_scale", "mu"), ("tyre_stiffness_scale", "K")):
            if k in value:
                parts.append(f"{tag}{_fmt(value[k])}")
        return "-".join(parts)
    if key == "speed" and isinstance(value, dict):
        return (f"v{_fmt(value.get('kph'))}" if value.get("mode") == "constant"
                else f"roll{_fmt(value.get('cruise_kph', 80))}")
    if isinstance(value, dict):
        tags = {"camera_latency_s": "lat", "camera_rate_hz": "cam", "camera_noise_m": "noise",
                "yaw_rate_noise_radps": "gyro", "yaw_rate_bias_radps": "bias"}
        return "-".join(f"{tags.get(k, k.split('_')[0])}{_fmt(v)}"
                        for k, v in sorted(value.items())) or key
    if isinstance(value, list):
        return "+".join(_fmt(v) for v in value)
    return f"{_fmt(value)}"


def _expand_matrix(m: dict, index: int, where: str) -> list[dict]:
    _check_scenario_keys(m, where)
    prefix = m.get("name", f"m{index}")
    if not isinstance(prefix, str):
        raise ConfigError(f"{where}: name = {prefix!r}; allowed: a string (the name prefix)")
    axes = [(k, v) for k, v in m.items() if k != "name" and isinstance(v, list)
            and k != "controllers"]
    if isinstance(m.get("controllers"), list) and m["controllers"] and isinstance(
            m["controllers"][0], list):
        axes.append(("controllers", m["controllers"]))
    fixed = {k: v for k, v in m.items() if k != "name" and k not in dict(axes)}
    for k, v in axes:
        if not v:
            raise ConfigError(f"{where}: {k} = [] is empty; allowed: a non-empty list")
    out = []
    for combo in itertools.product(*[v for _, v in axes]):
        sc = dict(fixed)
        parts = [prefix]
        for (k, _), val in zip(axes, combo):
            sc[k] = val
            parts.append(label(k, val))
        name = "-".join(parts)
        n = 2
        while any(o["name"] == name for o in out):  # labels that omit a differing key
            name = f"{'-'.join(parts)}-{n}"
            n += 1
        sc["name"] = name
        out.append(sc)
    return out


def _check_types(spec: dict, suite: str, name: str, base_dir: Path) -> None:
    from lpvlane.synthesis import DESIGN_KINDS

    c = lambda key: _ctx(suite, name, key)  # noqa: E731
    sp = spec["speed"]
    if not isinstance(sp, dict) or sp.get("mode") not in SPEED_KEYS:
        raise ConfigError(f"{c('speed')}: speed = {sp!r}; allowed: {{ mode = \"roll-limited\", "
                          "cruise_kph = ... }} or { mode = \"constant\", kph = ... }")
    allowed = SPEED_KEYS[sp["mode"]]
    reject_unknown_keys(sp, allowed, c("speed"), suffix=f" for mode {sp['mode']!r}")
    if sp["mode"] == "constant" and "kph" not in sp:
        raise ConfigError(f"{c('speed')}: mode 'constant' needs kph")
    for k in allowed[1:]:
        v = sp.get(k)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise ConfigError(f"{c('speed')}: speed.{k} = {v!r} has the wrong type; allowed: a "
                              "number")
    for k, lo, hi in (("kph", 20.0, 200.0), ("cruise_kph", 20.0, 200.0),
                      ("roll_max_deg", 0.1, 10.0)):
        if k in sp and not lo <= float(sp[k]) <= hi:
            raise ConfigError(f"{c('speed')}: speed.{k} = {sp[k]!r} is invalid; allowed: "
                              f"[{lo:g}, {hi:g}]")
    se = spec["sensing"]
    if not isinstance(se, dict):
        raise ConfigError(f"{c('sensing')}: sensing = {se!r}; allowed: a table with keys "
                          f"{list(SENSING_KEYS)}")
    reject_unknown_keys(se, SENSING_KEYS, c("sensing"))
    for k, v in se.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{c('sensing')}: sensing.{k} = {v!r} has the wrong type; "
                              "allowed: a number")
    ctrl = spec["controllers"]
    if (not isinstance(ctrl, list) or not ctrl or not all(isinstance(x, str) for x in ctrl)
            or len(set(ctrl)) != len(ctrl)):
        raise ConfigError(f"{c('controllers')}: controllers = {ctrl!r}; allowed: a non-empty "
                          f"list of distinct design names {list(DESIGN_KINDS)} or controller.json "
                          "paths")
    for x in ctrl:
        if x in DESIGN_KINDS:
            continue
        p = Path(x) if Path(x).is_absolute() else base_dir / x
        if not x.endswith(".json") or not p.is_file():
            raise ConfigError(f"{c('controllers')}: {x!r} is neither a design name "
                              f"{list(DESIGN_KINDS)} nor an existing controller.json file")
    if spec["design_for"] not in DESIGN_FOR:
        raise ConfigError(f"{c('design_for')}: design_for = {spec['design_for']!r}; allowed: "
                          f"{list(DESIGN_FOR)}")
    if not isinstance(spec["synthesis"], dict):
        raise ConfigError(f"{c('synthesis')}: synthesis = {spec['synthesis']!r}; allowed: a "
                          "table of SynthesisSettings keys")
    if not isinstance(spec.get("family", ""), str):
        raise ConfigError(f"{c('family')}: family = {spec['family']!r}; allowed: a string")


def load_suite(name_or_path: str | Path, check_drivable: bool = True) -> Suite:
    """Read, expand and validate a suite (file path or built-in name); nothing runs.

    Raises
    ------
    ConfigError, ParameterError
        One line naming the suite file, the scenario and the key.
    """
    from lpvlane.experiments.config import _override
    from lpvlane.experiments.collect import CollectSettings
    from lpvlane.experiments.config import ReduceSettings
    from lpvlane.synthesis import SynthesisSettings

    path = resolve_suite(name_or_path)
    src = str(path)
    data = read_toml(path)
    reject_unknown_keys(data, SUITE_KEYS, src, "top-level key(s)")
    name = data.get("name", path.stem)
    if not isinstance(name, str):
        raise ConfigError(f"{src}: name = {name!r}; allowed: a string")
    baseline = data.get("baseline", "lti")
    if not isinstance(baseline, str):
        raise ConfigError(f"{src}: baseline = {baseline!r}; allowed: a controller name")
    design = data.get("design", {})
    if not isinstance(design, dict) or set(design) - {"collect", "reduce", "synthesis"}:
        raise ConfigError(f"{src}: [design] may hold only the tables collect, reduce, synthesis; "
                          f"got {sorted(design) if isinstance(design, dict) else design!r}")
    design = {k: dict(design.get(k, {})) for k in ("collect", "reduce", "synthesis")}
    _override(CollectSettings(), design["collect"], "design.collect", src)
    _override(ReduceSettings(), design["reduce"], "design.reduce", src)
    _override(SynthesisSettings(), design["synthesis"], "design.synthesis", src)
    loop = data.get("loop", {})
    if not isinstance(loop, dict):
        raise ConfigError(f"{src}: [loop] must be a table")
    from lpvlane.sim.closed_loop import ClosedLoopSettings

    _override(ClosedLoopSettings(), loop, "loop", src)
    defaults = data.get("defaults", {})
    _check_scenario_keys(defaults, f"{src}: [defaults]")
    if "name" in defaults:
        raise ConfigError(f"{src}: [defaults] cannot set name")
    base = _merge(_DEFAULT_SCENARIO, defaults)
    raw: list[dict] = []
    scen = data.get("scenario", [])
    mats = data.get("matrix", [])
    if not isinstance(scen, list) or not isinstance(mats, list):
        raise ConfigError(f"{src}: scenario and matrix must be arrays of tables "
                          "([[scenario]], [[matrix]])")
    for i, s in enumerate(scen):
        _check_scenario_keys(s, f"{src}: [[scenario]] #{i + 1}")
        if not isinstance(s.get("name"), str) or not s["name"]:
            raise ConfigError(f"{src}: [[scenario]] #{i + 1}: needs a name (a string)")
        raw.append(s)
    for i, m in enumerate(mats):
        raw += _expand_matrix(m, i + 1, f"{src}: [[matrix]] #{i + 1}")
    if not raw:
        raise ConfigError(f"{src}: no scenarios ([[scenario]] or [[matrix]])")
    seen: set[str] = set()
    scenarios = []
    for s in raw:
        nm = s["name"]
        if not _NAME_RE.match(nm):
            raise ConfigError(f"{src}: scenario name {nm!r}: allowed characters are letters, "
                              "digits and _.+@,=- (it names files)")
        if nm in seen:
            raise ConfigError(f"{src}: scenario name {nm!r} is used twice")
        seen.add(nm)
        spec = _merge(base, s)
        if "road" not in spec:
            raise ConfigError(f"{_ctx(src, nm, 'road')}: no road (set it in the scenario or "
                              "[defaults])")
        _check_types(spec, src, nm, path.parent)
        family = spec.pop("family", None) or str(spec["road"].get("kind", "road")
                                                  if isinstance(spec["road"], dict) else "road")
        spec.pop("name", None)
        scenarios.append(Scenario(nm, family, spec))
    suite = Suite(name, src, path.parent, baseline, design, dict(loop), tuple(scenarios))
    check_scenarios(suite, drivable=check_drivable)
    if baseline not in suite.controllers():
        raise ConfigError(f"{src}: baseline = {baseline!r} is not a controller of any scenario "
                          f"({suite.controllers()})")
    return suite


def check_scenarios(suite: Suite, drivable: bool = True) -> None:
    """Build every road, vehicle and loop setting once; check the friction margin."""
    from lpvlane.experiments.config import _override
    from lpvlane.synthesis import SynthesisSettings

    for sc in suite.scenarios:
        try:
            road = build_road(sc.spec, suite.base_dir, _ctx(suite.source, sc.name, "road"))
        except LpvlaneError as exc:
            msg = str(exc)
            if not msg.startswith(suite.source):
                msg = f"{_ctx(suite.source, sc.name, 'road')}: {msg}"
            raise ConfigError(msg) from None
        vctx = _ctx(suite.source, sc.name, "vehicle")
        try:
            veh, tyre = build_vehicle(sc.spec["vehicle"], vctx)
            build_vehicle(design_vehicle_spec(sc.spec), vctx)
        except LpvlaneError as exc:
            msg = str(exc)
            raise ConfigError(msg if msg.startswith(suite.source) else f"{vctx}: {msg}") from None
        try:
            loop, cruise = build_loop(suite.loop, sc.spec, scenario_seed(sc.name),
                                      _ctx(suite.source, sc.name))
            _override(SynthesisSettings(), {**suite.design["synthesis"], **sc.spec["synthesis"]},
                      "synthesis", _ctx(suite.source, sc.name, "synthesis"))
        except LpvlaneError as exc:
            msg = str(exc)
            raise ConfigError(msg if msg.startswith(suite.source)
                              else f"{_ctx(suite.source, sc.name)}: {msg}") from None
        if road.length_m <= loop.end_margin_m + 20.0:
            raise ConfigError(f"{_ctx(suite.source, sc.name, 'road')}: road length "
                              f"{road.length_m:.1f} m is too short (end margin "
                              f"{loop.end_margin_m:g} m)")
        if drivable:
            v, ay, limit = steady_lateral_check(road, veh, tyre, loop, cruise)
            if ay > limit:
                key = "speed" if not loop.speed_control else "road"
                raise ConfigError(
                    f"{_ctx(suite.source, sc.name, key)}: not drivable: steady lateral "
                    f"acceleration V^2 kappa_max = {v:.1f}^2 m^2/s^2 x {road.max_abs_curvature:.4g}"
                    f" 1/m = {ay:.2f} m/s^2 exceeds {LATERAL_MARGIN:g} x mu_y g = {limit:.2f} "
                    f"m/s^2 (tyre {tyre.name}, mu_y {tyre.peak_friction:.2f})")


def presets_text() -> str:
    """What ``lpvlane presets`` prints: road kinds, vehicles, tyres and built-in suites."""
    import inspect

    from lpvlane.road.presets import ROAD_KINDS, road_parameters
    from lpvlane.vehicle.params import load_vehicle, preset_names
    from lpvlane.vehicle.roll import roll_gradient_radpmps2
    from lpvlane.vehicle.tyre import cornering_stiffness, load_tyre

    lines = ["Road kinds (suite: road = { kind = ..., <parameters> }):"]
    for kind in ROAD_KINDS:
        ps = ", ".join(f"{n}" if v is inspect.Parameter.empty else f"{n}={v!r}"
                       for n, v in road_parameters(kind).items())
        lines.append(f"  {kind:12s} {ps}")
    lines.append("Vehicles (suite: vehicle = \"name\" or { preset = ..., "
                 + ", ".join(VEHICLE_KEYS[1:]) + " }):")
    for n in preset_names("vehicles"):
        v = load_vehicle(n)
        lines.append(
            f"  {n:12s} m {v.mass_kg:.0f} kg, m_s {v.sprung_mass_kg:.0f} kg, I_z "
            f"{v.yaw_inertia_kgm2:.0f} kg m^2, l_f/l_r {v.lf_m:.3f}/{v.lr_m:.3f} m, h_cg "
            f"{v.cg_height_m:.3f} m, h_s {v.sprung_cg_height_m:.3f} m, roll axis "
            f"{v.roll_center_height_m:.2f} m, K_roll {v.roll_stiffness_nmprad:.0f} N m/rad, "
            f"roll gradient {math.degrees(roll_gradient_radpmps2(v)):.3f} deg/(m/s^2), "
            f"tyre {v.tyre}")
        lines.append(f"  {'':12s} {v.description}")
    lines.append("Tyres (scaled per scenario by tyre_friction_scale = lambda_muy, "
                 "tyre_stiffness_scale = lambda_Kya):")
    for n in preset_names("tyres"):
        t = load_tyre(n)
        lines.append(f"  {n:12s} MF 5.2, FNOMIN {t.FNOMIN:.0f} N, mu_y {t.peak_friction:.3f}, "
                     f"K_y(FNOMIN) {float(cornering_stiffness(t, t.FNOMIN)):.0f} N/rad, "
                     f"relaxation {t.RELAX_LAT_M:g}/{t.RELAX_LONG_M:g} m")
    lines.append("Built-in suites (lpvlane evaluate NAME --out DIR):")
    for n in builtin_suites():
        try:
            s = load_suite(n, check_drivable=False)
            lines.append(f"  {n:12s} {len(s.scenarios)} scenarios, controllers "
                         f"{s.controllers()}, baseline {s.baseline}, families "
                         f"{sorted({sc.family for sc in s.scenarios})}")
        except LpvlaneError as exc:
            lines.append(f"  {n:12s} (invalid: {exc})")
    return "\n".join(lines)


def cli_presets(args) -> int:
    """Handler of ``lpvlane presets``."""
    print(presets_text())
    return 0
