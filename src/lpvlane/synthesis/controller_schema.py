"""Structural check of a controller.json mapping: keys, types, shapes, finite numbers.

:func:`check_controller_dict` runs before anything reads a controller file (the online
controller, ``verify``, ``simulate``), so a file with a wrong shape, a string or NaN where a
number belongs, or a null where an object belongs fails in one line naming the file, the key
and what is allowed. Whether the numbers *certify* anything is decided separately by the
numpy re-verification (:mod:`lpvlane.synthesis.export`).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

from lpvlane.errors import ConfigError
from lpvlane.validation import check_array, require_keys

#: Keys every controller.json must have.
REQUIRED = ("design", "vehicle", "state_order", "polytope", "vertex_models", "gains", "P",
            "tau", "alpha", "gamma", "certificate")
#: Vehicle numbers of the lateral model stored in the file.
VEHICLE_KEYS = ("mass_kg", "yaw_inertia_kgm2", "lf_m", "lr_m", "lookahead_m")
N_STATE = 4


#: Largest magnitude accepted for a scalar of the certificate (tau, alpha, gamma, margin).
MAX_SCALAR = 1e6


def _number(ctx: str, key: str, value: Any, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if (isinstance(value, bool) or not isinstance(value, numbers.Real)
            or not math.isfinite(value) or abs(value) > MAX_SCALAR):
        raise ConfigError(f"{ctx}: {key} = {value!r:.60}; allowed: a finite number with "
                          f"|x| <= {MAX_SCALAR:g}")


def _mapping(ctx: str, key: str, value: Any, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if not isinstance(value, Mapping):
        kind = "null" if value is None else type(value).__name__
        raise ConfigError(f"{ctx}: {key} is {kind}; allowed: an object")


def check_controller_dict(data: Any, context: str = "controller") -> dict:
    """Return ``data`` if it is structurally a controller.json, else raise ConfigError."""
    ctx = context
    _mapping(ctx, "the top level", data)
    require_keys(data, REQUIRED, ctx)
    if not isinstance(data["design"], str):
        raise ConfigError(f"{ctx}: design = {data['design']!r:.60}; allowed: a design name")
    _mapping(ctx, "vehicle", data["vehicle"])
    for key in VEHICLE_KEYS:
        if key in data["vehicle"]:
            _number(ctx, f"vehicle.{key}", data["vehicle"][key])
    for key in ("tau", "alpha", "gamma"):
        _number(ctx, key, data[key])
    gains = check_array("gains", data["gains"], (None, 1, N_STATE), context=ctx, min_rows=1)
    n_v = gains.shape[0]
    check_array("P", data["P"], (N_STATE, N_STATE), context=ctx)
    models = data["vertex_models"]
    if not isinstance(models, list) or len(models) != n_v:
        n = len(models) if isinstance(models, list) else type(models).__name__
        raise ConfigError(f"{ctx}: vertex_models has {n} entries; allowed: one per gain "
                          f"({n_v})")
    for i, vm in enumerate(models):
        _mapping(ctx, f"vertex_models[{i}]", vm)
        require_keys(vm, ("A", "B"), f"{ctx}: vertex_models[{i}]")
        check_array(f"vertex_models[{i}].A", vm["A"], (N_STATE, N_STATE), context=ctx)
        check_array(f"vertex_models[{i}].B", vm["B"], (N_STATE, 1), context=ctx)
        if "B_phi" in vm:
            check_array(f"vertex_models[{i}].B_phi", vm["B_phi"], (N_STATE, None), context=ctx)
    poly = data["polytope"]
    _mapping(ctx, "polytope", poly)
    require_keys(poly, ("vertices_theta",), f"{ctx}: polytope")
    vt = check_array("polytope.vertices_theta", poly["vertices_theta"], (n_v, None), context=ctx)
    l = vt.shape[1]
    us = data.get("U_s")
    m = None
    if us is not None:
        m = check_array("U_s", us, (l, None), context=ctx).shape[1]
    if poly.get("vertices_eta") is not None:
        check_array("polytope.vertices_eta", poly["vertices_eta"], (n_v, m), context=ctx)
    norm = data.get("normalization")
    _mapping(ctx, "normalization", norm, allow_none=True)
    if norm is not None:
        require_keys(norm, ("offset", "scale"), f"{ctx}: normalization")
        check_array("normalization.offset", norm["offset"], (l,), context=ctx)
        scale = check_array("normalization.scale", norm["scale"], (l,), context=ctx)
        if (scale <= 0).any():
            raise ConfigError(f"{ctx}: normalization.scale has entries <= 0; allowed: positive "
                              "numbers")
    if data.get("state_scale") is not None:
        ss = check_array("state_scale", data["state_scale"], (N_STATE,), context=ctx)
        if (ss <= 0).any():
            raise ConfigError(f"{ctx}: state_scale has entries <= 0; allowed: positive numbers")
    _mapping(ctx, "certificate", data["certificate"])
    _mapping(ctx, "settings", data.get("settings"), allow_none=True)
    if "margin" in data["certificate"]:
        _number(ctx, "certificate.margin", data["certificate"]["margin"], allow_none=True)
    plant = data.get("plant")
    _mapping(ctx, "plant", plant, allow_none=True)
    if plant is not None and not isinstance(plant.get("sha256"), str):
        raise ConfigError(f"{ctx}: plant.sha256 = {plant.get('sha256')!r:.60}; allowed: the "
                          "hex parameter hash written by `lpvlane design`")
    return data
