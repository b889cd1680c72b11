"""Boundary validation helpers shared by every settings and parameter dataclass.

All raise :class:`lpvlane.errors.ParameterError`, whose message names the field, the value and
the allowed range, so a user can fix a TOML file or a keyword argument without reading code.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from lpvlane.errors import ConfigError, ParameterError

T = TypeVar("T")


def check_range(
    field: str,
    value: float,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
    context: str = "",
) -> float:
    """Return ``float(value)`` if it is finite and inside the interval, else raise ParameterError."""
    lo_b = "(" if low_open else "["
    hi_b = ")" if high_open else "]"
    allowed = f"a finite number in {lo_b}{low:g}, {high:g}{hi_b}"
    if isinstance(value, (str, bytes, bool, np.bool_)):  # no coercion of "1.5" or true
        raise ParameterError(field, value, allowed, context)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(field, _short(value), allowed, context) from None
    if not math.isfinite(x):
        raise ParameterError(field, value, allowed, context)
    if (x < low) or (x > high) or (low_open and x == low) or (high_open and x == high):
        raise ParameterError(field, value, allowed, context)
    return x


def check_positive(field: str, value: float, *, context: str = "") -> float:
    """Shorthand for a strictly positive finite number."""
    return check_range(field, value, 0.0, math.inf, low_open=True, context=context)


def check_int(field: str, value: int, low: int, high: int, *, context: str = "") -> int:
    """Return ``int(value)`` if it is an integer (numpy integers too) in ``[low, high]``.

    Booleans are rejected; an integer-valued float (from TOML/JSON) is accepted.
    """
    allowed = f"an integer in [{low}, {high}]"
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) and not (
        isinstance(value, float) and value.is_integer()
    ):
        raise ParameterError(field, value, allowed, context)
    v = int(value)
    if v < low or v > high:
        raise ParameterError(field, value, allowed, context)
    return v


def check_choice(field: str, value: str, choices: tuple[str, ...], *, context: str = "") -> str:
    """Return ``value`` if it is one of ``choices``."""
    if value not in choices:
        raise ParameterError(field, value, "one of " + ", ".join(repr(c) for c in choices), context)
    return value


def reject_unknown_keys(data: Mapping[str, Any], allowed: Iterable[str], context: str,
                        what: str = "key(s)", suffix: str = "") -> None:
    """One-line ConfigError ``"<context>: unknown <what> [...]<suffix>; allowed: [...]"``."""
    allowed = list(allowed)
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise ConfigError(f"{context}: unknown {what} {unknown}{suffix}; allowed: {allowed}")


def from_mapping(cls: type[T], data: dict[str, Any], *, context: str) -> T:
    """Build a dataclass from a mapping, rejecting unknown keys and naming missing ones."""
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"{context}: unknown key(s) {unknown}; known keys: {sorted(names)}")
    required = {
        f.name
        for f in dataclasses.fields(cls)  # type: ignore[arg-type]
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    }
    missing = sorted(required - set(data))
    if missing:
        raise ConfigError(f"{context}: missing key(s) {missing}")
    return cls(**data)


def _short(value: Any, limit: int = 60) -> Any:
    """``value`` itself if its repr is short, else a truncated text of it (for messages)."""
    text = repr(value)
    return value if len(text) <= limit else text[: limit - 3] + "..."


def _read_bytes(path: str | Path, what: str, suffix: str) -> tuple[Path, bytes]:
    """Read a file, one-line ConfigError for a missing file, a directory or no permission."""
    p = Path(path)
    try:
        return p, p.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{what} file not found: {p}") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a directory; allowed: a {what} file ({suffix})") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the {what} file: {exc.strerror or exc}") from None


def _decode(p: Path, raw: bytes, what: str, suffix: str) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a text file (binary content); allowed: a UTF-8 {what} "
                          f"file ({suffix})") from None


def read_toml(path: str | Path, what: str = "configuration") -> dict[str, Any]:
    """Read a TOML file; every failure is a one-line ConfigError that names the file."""
    p, raw = _read_bytes(path, what, ".toml")
    text = _decode(p, raw, what, ".toml")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{p}: invalid TOML: nested too deeply") from None


def _reject_constant(name: str) -> float:
    raise ValueError(f"non-finite number {name}")


def read_json(path: str | Path, what: str, *, allow_nan: bool = False) -> dict[str, Any]:
    """Read a JSON file whose top level must be an object; one-line ConfigError otherwise.

    ``NaN``/``Infinity`` are rejected unless ``allow_nan`` (then fields must be checked).
    """
    p, raw = _read_bytes(path, what, ".json")
    text = _decode(p, raw, what, ".json")
    kw = {} if allow_nan else {"parse_constant": _reject_constant}
    try:
        data = json.loads(text, **kw)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{p}: invalid JSON (line {exc.lineno}, column {exc.colno}): "
                          f"{exc.msg}; allowed: a {what} file") from None
    except ValueError as exc:  # from _reject_constant
        raise ConfigError(f"{p}: {exc}; allowed: finite numbers only") from None
    except RecursionError:
        raise ConfigError(f"{p}: JSON nested too deeply; allowed: a {what} file") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: the top level is {type(data).__name__ if data is not None else 'null'}; "
                          f"allowed: a JSON object (a {what} file)")
    return data


def require_keys(data: Mapping[str, Any], keys: Iterable[str], context: str) -> None:
    """ConfigError naming the missing keys of a mapping (or that it is not a mapping)."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{context}: is {type(data).__name__}; allowed: an object with keys "
                          f"{list(keys)}")
    missing = [k for k in keys if k not in data]
    if missing:
        raise ConfigError(f"{context}: missing key(s) {missing}")


def _shape_text(shape: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("n" if d is None else str(d) for d in shape) + ("," if len(shape) == 1 else "") + ")"


def check_array(field: str, value: Any, shape: tuple[int | None, ...], *, context: str = "",
                finite: bool = True, min_rows: int = 0) -> np.ndarray:
    """Return ``value`` as a float array of ``shape`` (None = any length), else ConfigError.

    The message names the field, what was found (shape or type) and what is allowed.
    """
    allowed = f"a {_shape_text(shape)} array of {'finite ' if finite else ''}numbers"
    where = f"{context}: " if context else ""
    found = None
    arr = None
    if isinstance(value, (str, bytes, bool)) or value is None or isinstance(value, Mapping):
        found = "null" if value is None else type(value).__name__
    else:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            found = "non-numeric or ragged entries"
    if arr is not None and found is None:
        if arr.ndim != len(shape) or any(d is not None and d != n for d, n in zip(shape, arr.shape)):
            found = f"shape {arr.shape}"
        elif len(shape) and arr.shape[0] < min_rows:
            found = f"{arr.shape[0]} rows (at least {min_rows} needed)"
        elif finite and not np.all(np.isfinite(arr)):
            found = "non-finite entries"
    if found is not None:
        raise ConfigError(f"{where}{field} has {found}; allowed: {allowed}")
    return arr  # type: ignore[return-value]
