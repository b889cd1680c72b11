"""The one configuration schema of every ``lpvlane`` command, with strict TOML loading.

Every command that takes ``--config FILE`` (``design``, ``simulate``, ``reproduce``,
``campaign``) reads the same file into the same :class:`ExperimentSettings`; each command uses
the tables it needs and the others are still validated, so one file describes one experiment.
The schema is derived from the settings dataclasses themselves (field names, type hints,
defaults and the numpydoc ``Attributes`` of their docstrings): a field added to
:class:`~lpvlane.sim.closed_loop.ClosedLoopSettings`, :class:`~lpvlane.synthesis.SynthesisSettings`
or any nested settings class is configurable, type-checked and documented
(``lpvlane config --markdown``, docs/config.md) without touching this module.

Rules (all failures are one-line :class:`~lpvlane.errors.ConfigError` messages naming the file,
the dotted key, the value and what is allowed):

* tables map to nested dataclasses; an unknown key is rejected by name;
* types are strict: ``bool`` accepts only ``true``/``false`` (never ``"false"``), ``int`` only
  integers (``seed = 1.5`` fails), ``float`` integers or floats, ``str`` only strings, tuples
  arrays of the right length, a nested settings class only a table (``camera = 5`` fails);
* an optional field (``float | None``) is set to None with the string ``"none"``;
* keys that a command sets itself are rejected instead of being silently overridden
  (:data:`DERIVED_KEYS`, e.g. the camera look-ahead comes from the vehicle).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lpvlane.errors import ConfigError, LpvlaneError
from lpvlane.experiments.collect import QUICK_COLLECT, CollectSettings
from lpvlane.sim.closed_loop import ClosedLoopSettings
from lpvlane.synthesis.settings import SynthesisSettings
from lpvlane.validation import check_choice, check_int, check_range, read_toml


@dataclass(frozen=True)
class ReduceSettings:
    """PCA and polytope choices (see :mod:`lpvlane.lpv`).

    Attributes
    ----------
    m : reduced dimension of the scheduling vector, [1, 5]. Default 3 (the paper's choice).
    polytope : ``"tight-simplex"`` (default; contains every sample), ``"corner-simplex"``
        (the paper's simplices of box corners) or ``"box"``.
    normalization : ``"minmax"`` (default) or ``"zscore"`` normalisation before the PCA.
    """

    m: int = 3
    polytope: str = "tight-simplex"
    normalization: str = "minmax"

    def __post_init__(self) -> None:
        check_int("m", self.m, 1, 5, context="ReduceSettings")
        check_choice("polytope", self.polytope, ("tight-simplex", "corner-simplex", "box"),
                     context="ReduceSettings")
        check_choice("normalization", self.normalization, ("minmax", "zscore"),
                     context="ReduceSettings")


@dataclass(frozen=True)
class DesignSettings:
    """Options of ``lpvlane design`` beyond the synthesis settings.

    Attributes
    ----------
    kappa_max_1pm : largest road curvature of the certified invariant set [1/m], [0, 0.2].
        Default 1/80 (the interchange's 80 m radius).
    """

    kappa_max_1pm: float = 1.0 / 80.0

    def __post_init__(self) -> None:
        check_range("kappa_max_1pm", self.kappa_max_1pm, 0.0, 0.2, context="DesignSettings")


@dataclass(frozen=True)
class ExperimentSettings:
    """Everything a command can be configured with; every field has a documented default.

    Attributes
    ----------
    vehicle : vehicle preset name (``bmw_320i``) or path of a vehicle TOML file.
    collect : data collection on the highway family (``lpvlane collect``, ``reproduce``).
    reduce : PCA dimension and polytope type (``reproduce``).
    design : options of the design stage besides the synthesis settings.
    synthesis : LMI synthesis settings, identical for every design (``design``, ``reproduce``,
        ``campaign``).
    loop : closed-loop settings shared by every run (identical for all designs).
    workers : parallel processes for the collection and the lpv-full design, [1, 16].
    cruise_speed_kph : cruise speed on the straights, and the constant speed of the run
        without speed control [km/h], [10, 200].
    road : road preset of the test run (``interchange``).
    """

    vehicle: str = "bmw_320i"
    collect: CollectSettings = field(default_factory=CollectSettings)
    reduce: ReduceSettings = field(default_factory=ReduceSettings)
    design: DesignSettings = field(default_factory=DesignSettings)
    synthesis: SynthesisSettings = field(default_factory=SynthesisSettings)
    loop: ClosedLoopSettings = field(default_factory=ClosedLoopSettings)
    workers: int = 2
    cruise_speed_kph: float = 80.0
    road: str = "interchange"

    def __post_init__(self) -> None:
        check_int("workers", self.workers, 1, 16, context="ExperimentSettings")
        check_range("cruise_speed_kph", self.cruise_speed_kph, 10.0, 200.0,
                    context="ExperimentSettings")

    def synthesis_settings(self) -> SynthesisSettings:
        """The validated :class:`~lpvlane.synthesis.SynthesisSettings` of this experiment."""
        return self.synthesis


#: The historical name of the schema (``lpvlane reproduce`` was its first user).
ReproduceSettings = ExperimentSettings

#: Keys a command sets itself: rejected in a config file instead of being silently overridden.
DERIVED_KEYS: dict[str, str] = {
    "loop.camera.lookahead_m": "the camera look-ahead is the vehicle's lookahead_m (the "
                               "controller was designed for it); set it in the vehicle file",
    "loop.speed_plan.cruise_speed_mps": "set the top-level cruise_speed_kph instead",
    "loop.speed_control": "every command chooses it per run (simulate --no-speed-control; "
                          "reproduce runs both)",
    "loop.plant.log": "the closed loop logs its own rows",
    "design.vehicle": "the vehicle is the top-level vehicle = (one key for every command; "
                      "unset, design uses the vehicle the data were collected with)",
}

#: Unit of a field from its SI suffix (docs/config.md).
UNIT_SUFFIXES: tuple[tuple[str, str], ...] = (
    ("_kph", "km/h"), ("_mps2", "m/s^2"), ("_mps", "m/s"), ("_radps", "rad/s"),
    ("_rad", "rad"), ("_hz", "Hz"), ("_1ps", "1/s"), ("_1pm", "1/m"), ("_kgm2", "kg m^2"),
    ("_kgpm3", "kg/m^3"), ("_kg", "kg"), ("_nprad", "N/rad"), ("_n", "N"), ("_m", "m"),
    ("_s", "s"), ("_rel", "-"), ("_pct", "%"),
)


def quick(settings: ExperimentSettings) -> ExperimentSettings:
    """The ``--quick`` variant: shorter data collection, everything else unchanged."""
    return dataclasses.replace(settings, collect=QUICK_COLLECT)


# --------------------------------------------------------------------------- type checking

def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _configurable(f: dataclasses.Field) -> bool:
    """A field a config file may set (``metadata={"config": False}`` or ``notes`` opt out)."""
    return f.metadata.get("config") is not False and f.name != "notes"


def _type_name(tp: Any) -> str:
    """Readable name of a type hint (``float or none``, ``array of 4 numbers``...)."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        return " or ".join(_type_name(a) for a in inner) + (' or "none"' if len(inner) < len(args)
                                                            else "")
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"array of {_type_name(args[0])}s"
        return f"array of {len(args)} {_type_name(args[0])}s"
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if dataclasses.is_dataclass(tp):
        return "table"
    if tp is float:
        return "number"
    if tp is int:
        return "integer"
    if tp is bool:
        return "boolean (true/false)"
    if tp is str:
        return "string"
    if tp is dict or origin is dict:
        return "table"
    return getattr(tp, "__name__", str(tp))


def _convert(tp: Any, val: Any) -> tuple[bool, Any]:
    """(ok, converted value) of a TOML value for the type hint ``tp`` (strict)."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if type(None) in args and isinstance(val, str) and val.lower() == "none":
            return True, None
        for a in args:
            if a is type(None):
                continue
            ok, out = _convert(a, val)
            if ok:
                return True, out
        return False, None
    if origin is tuple:
        if not isinstance(val, (list, tuple)):
            return False, None
        if len(args) == 2 and args[1] is Ellipsis:
            items = [args[0]] * len(val)
        elif len(args) == len(val):
            items = list(args)
        else:
            return False, None
        out = []
        for a, v in zip(items, val):
            ok, c = _convert(a, v)
            if not ok:
                return False, None
            out.append(c)
        return True, tuple(out)
    if origin is typing.Literal:
        return (val in args), val
    if tp is bool:
        return isinstance(val, bool), val
    if tp is int:
        return isinstance(val, int) and not isinstance(val, bool), val
    if tp is float:
        ok = isinstance(val, (int, float)) and not isinstance(val, bool)
        return ok, float(val) if ok else None
    if tp is str:
        return isinstance(val, str), val
    if tp is dict or origin is dict:
        return isinstance(val, dict), val
    if tp is Any:
        return True, val
    # An annotation this loader does not know: let the dataclass validate it.
    return True, val


def _override(obj: Any, data: Any, path: str, file: str) -> Any:
    """Apply a TOML table to a (frozen) settings dataclass, strictly; returns a new object."""
    where = f"[{path}]" if path else "top level"
    if not isinstance(data, dict):
        raise ConfigError(f"{file}: {where} must be a table, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(obj)}
    hints = _hints(type(obj))
    changes = {}
    for key, val in data.items():
        dotted = f"{path}.{key}" if path else key
        if dotted in DERIVED_KEYS:
            raise ConfigError(f"{file}: {dotted} cannot be set in a config file: "
                              f"{DERIVED_KEYS[dotted]}")
        if key not in fields or not _configurable(fields[key]):
            known = sorted(k for k, f in fields.items() if _configurable(f))
            raise ConfigError(f"{file}: unknown key {key!r} in {where}; known keys: "
                              f"{', '.join(known)}")
        cur = getattr(obj, key)
        tp = hints.get(key, Any)
        # nested settings: the type itself, an optional one (``X | None``) or the value's type
        nested = [tp] if dataclasses.is_dataclass(tp) else \
            [a for a in typing.get_args(tp) if dataclasses.is_dataclass(a)]
        if nested or (dataclasses.is_dataclass(cur) and not typing.get_args(tp)):
            optional = type(None) in typing.get_args(tp)
            if optional and isinstance(val, str) and val.lower() == "none":
                changes[key] = None
                continue
            base = cur if dataclasses.is_dataclass(cur) else nested[0]()
            if not isinstance(val, dict):
                raise ConfigError(f"{file}: {dotted} = {val!r} is invalid; allowed: a table "
                                  f"[{dotted}] of {type(base).__name__} keys"
                                  + (' or "none"' if optional else ""))
            changes[key] = _override(base, val, dotted, file)
            continue
        ok, conv = _convert(tp, val)
        if not ok:
            raise ConfigError(f"{file}: {dotted} = {val!r} is invalid; allowed: {_type_name(tp)}")
        changes[key] = conv
    try:
        return dataclasses.replace(obj, **changes)
    except LpvlaneError as exc:
        raise ConfigError(f"{file}: {where}: {exc}") from None
    except (TypeError, ValueError) as exc:  # a dataclass check that is not ours yet
        raise ConfigError(f"{file}: {where}: {type(exc).__name__}: {exc}") from None


#: Loop settings of the paper's experiment (``lpvlane reproduce``, ``lpvlane campaign``): the
#: paper scheduled on the true stiffness (CarSim's) and used pure state feedback, so the
#: reproduction does too; every other command defaults to what a car has (estimated stiffness,
#: curvature feed-forward, IMU lateral acceleration in the lane estimator). A config file
#: overrides single keys of this base like any other default.
PAPER_LOOP_CHANGES: dict[str, Any] = {"scheduling": "true", "feedforward": False}


def paper_settings() -> ExperimentSettings:
    """The built-in defaults of the paper's experiment (see :data:`PAPER_LOOP_CHANGES`); its
    loop has no feed-forward, so the designs choose no preview of their own
    (``SynthesisSettings.design_preview = False``: nothing to choose, 3-5 s saved per design)."""
    base = ExperimentSettings()
    loop = dataclasses.replace(
        base.loop, estimator=dataclasses.replace(base.loop.estimator,
                                                 use_lateral_acceleration=False),
        **PAPER_LOOP_CHANGES)
    return dataclasses.replace(base, loop=loop,
                               synthesis=base.synthesis.replace(design_preview=False))


def load_settings(path: str | Path | None = None,
                  base: ExperimentSettings | None = None) -> ExperimentSettings:
    """Default settings, overridden by the TOML file at ``path`` (tables = nested settings).

    ``base`` replaces the built-in defaults (e.g. :func:`paper_settings` for ``reproduce``).

    Example::

        vehicle = "bmw_320i"
        cruise_speed_kph = 90
        [collect]
        n_roads = 10
        [loop.camera]
        noise_std_m = 0.02
        [synthesis]
        alpha = 1.5
        gain_bound_rad = "none"

    Raises
    ------
    ConfigError
        One line naming the file, the key, the value and what is allowed.
    """
    base = ExperimentSettings() if base is None else base
    if path is None:
        return base
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"configuration file {p} is a directory, not a TOML file")
    try:
        data = read_toml(p)
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a TOML text file (not UTF-8)") from None
    return _override(base, data, "", str(p))


def settings_dict(obj: Any) -> Any:
    """JSON-friendly view of a settings dataclass (for logs and results.json)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: settings_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if _configurable(f)}
    if isinstance(obj, (list, tuple)):
        return [settings_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: settings_dict(v) for k, v in obj.items()}
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


# --------------------------------------------------------------------------- documentation

_TYPE_WORD = re.compile(r"^(float|int|str|bool|tuple|dict|list|path)\b")


def field_docs(cls: type) -> dict[str, str]:
    """Field descriptions from the numpydoc ``Attributes`` section of a dataclass docstring.

    Both styles are understood: ``name : description`` and ``name : type`` followed by an
    indented description; ``a, b : ...`` documents both fields.
    """
    doc = (cls.__doc__ or "").expandtabs()
    lines = doc.splitlines()
    out: dict[str, str] = {}
    try:
        start = next(i for i, ln in enumerate(lines) if ln.strip() == "Attributes") + 2
    except StopIteration:
        return out
    base = None
    names: list[str] = []
    parts: list[str] = []

    def flush() -> None:
        text = " ".join(p for p in parts if p).strip()
        for n in names:
            out[n] = text

    for ln in lines[start:]:
        if not ln.strip():
            continue
        indent = len(ln) - len(ln.lstrip())
        if base is None:
            base = indent
        if indent < base or (indent == base and " : " not in ln):
            break  # end of the docstring or the next section
        if indent == base:
            flush()
            head, _, rest = ln.strip().partition(" : ")
            names = [n.strip() for n in head.split(",")]
            parts = [] if _TYPE_WORD.match(rest.strip()) else [rest.strip()]
        else:
            parts.append(ln.strip())
    flush()
    return out


def unit_of(name: str) -> str:
    """Unit from the SI suffix of a field name ("" when there is none)."""
    for suffix, unit in UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    return ""


def _default_text(val: Any, exact: bool = False) -> str:
    """TOML literal of a value (``exact``: floats round-trip; else 6 significant digits)."""
    if isinstance(val, float):
        return repr(val) if exact else f"{val:.6g}"
    if isinstance(val, tuple):
        return "[" + ", ".join(_default_text(v, exact) for v in val) + "]"
    if val is None:
        return '"none"'
    if isinstance(val, str):
        return json.dumps(val)  # a TOML basic string (quotes and backslashes escaped)
    if isinstance(val, bool):
        return "true" if val else "false"
    return str(val)


def _tables(obj: Any, path: str = ""):
    """``(table, settings object, [(field, value, dotted key), ...])`` of every table of the
    schema: a table's own keys first, then its nested tables (the order of a TOML file)."""
    keys, nested = [], []
    for f in dataclasses.fields(obj):
        if not _configurable(f):
            continue
        dotted = f"{path}.{f.name}" if path else f.name
        val = getattr(obj, f.name)
        if dataclasses.is_dataclass(val):
            nested.append((val, dotted))
        else:
            keys.append((f, val, dotted))
    yield path, obj, keys
    for val, dotted in nested:
        yield from _tables(val, dotted)


def schema_rows(obj: Any = None, path: str = "") -> list[tuple[str, str, str, str, str, str]]:
    """(table, key, type, default, unit, description) of every configurable key."""
    obj = ExperimentSettings() if obj is None else obj
    rows = []
    for table, owner, keys in _tables(obj, path):
        docs = field_docs(type(owner))
        hints = _hints(type(owner))
        for f, val, dotted in keys:
            desc = docs.get(f.name, "")
            if dotted in DERIVED_KEYS:
                desc = f"not settable here: {DERIVED_KEYS[dotted]}. " + desc
            rows.append((table, f.name, _type_name(hints.get(f.name, Any)), _default_text(val),
                         unit_of(f.name), desc))
    return rows


def schema_markdown() -> str:
    """The key-by-key reference of docs/config.md (generated from the dataclasses)."""
    out = []
    table = None
    for tbl, key, tp, default, unit, desc in schema_rows():
        if tbl != table:
            table = tbl
            out += ["", f"### `[{tbl}]`" if tbl else "### top level", "",
                    "| key | type | default | unit | meaning |", "|---|---|---|---|---|"]
        desc = desc.replace("|", "\\|")
        out.append(f"| `{key}` | {tp} | `{default}` | {unit or '-'} | {desc} |")
    return "\n".join(out).lstrip() + "\n"


def settings_toml(obj: Any = None, path: str = "") -> str:
    """A TOML file with every key at its current value (``lpvlane config``)."""
    obj = ExperimentSettings() if obj is None else obj
    parts = []
    for table, _, keys in _tables(obj, path):
        lines = [f"{f.name} = {_default_text(val, exact=True)}" for f, val, dotted in keys
                 if dotted not in DERIVED_KEYS]
        if lines:
            parts.append((f"[{table}]\n" if table else "") + "\n".join(lines) + "\n")
    return "\n".join(parts)


#: The generated part of docs/config.md starts after this heading.
REFERENCE_HEADING = "## Reference"


def update_reference(doc: str | Path) -> Path:
    """Rewrite the generated key reference of ``doc`` (everything after ``## Reference``)."""
    p = Path(doc)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read {p}: {exc}") from None
    head, sep, _ = text.partition(REFERENCE_HEADING)
    if not sep:
        raise ConfigError(f"{p}: no {REFERENCE_HEADING!r} heading to put the reference after")
    from lpvlane.atomic import atomic_write_text

    return atomic_write_text(p, head + REFERENCE_HEADING + "\n\n" + schema_markdown())


def cli_config(args: Any) -> int:
    """Handler of ``lpvlane config``: validate a file and print the effective settings."""
    if getattr(args, "update_doc", None):
        print(f"wrote {update_reference(args.update_doc)}")
        return 0
    if getattr(args, "markdown", False):
        print(schema_markdown(), end="")
        return 0
    st = load_settings(getattr(args, "config", None))
    print(settings_toml(st), end="")
    return 0
