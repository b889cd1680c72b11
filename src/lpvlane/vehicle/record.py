"""The plant parameter record: every physical vehicle and tyre parameter, and its hash.

Written by `lpvlane collect` / `lpvlane design` into theta.npz metadata and controller.json
(``plant``); read back by the experiments (is this the plant the controller was designed for?)
and by the controller (:func:`lpvlane.control.lateral.design_model`: its own vehicle model).
"""

from __future__ import annotations

from typing import Any

#: Fields that name or describe a parameter set but do not change the physics (not hashed).
_NOT_PHYSICAL = ("name", "description", "tyre")
#: Parameters added after records were written, with their neutral value (see plant_params).
_ADDED_LATER = {"reference_point_x_m": 0.0}


def plant_params(vehicle: Any, tyre: Any) -> dict[str, dict[str, Any]]:
    """Every physical vehicle and tyre parameter (names and free text left out)."""
    from lpvlane.atomic import canonical

    def fields(obj: Any) -> dict[str, Any]:
        out = {k: v for k, v in canonical(obj).items() if k not in _NOT_PHYSICAL}
        # A parameter added after records were written is left out at its neutral value, so
        # the records (and hashes) of the vehicles as specified stay what they were.
        for k, neutral in _ADDED_LATER.items():
            if out.get(k) == neutral:
                out.pop(k)
        return out

    return {"vehicle": fields(vehicle), "tyre": fields(tyre)}


def plant_record(vehicle: Any, tyre: Any) -> dict[str, Any]:
    """``{"sha256", "vehicle_name", "tyre_name", "params"}`` of a vehicle + tyre parameter set.

    Two plants have the same ``sha256`` exactly when every physical parameter is equal.
    """
    from lpvlane.atomic import sha256_obj

    params = plant_params(vehicle, tyre)
    return {"sha256": sha256_obj(params), "vehicle_name": getattr(vehicle, "name", ""),
            "tyre_name": getattr(tyre, "name", ""), "params": params}


def plant_differences(recorded: dict, actual: dict, limit: int = 4) -> str:
    """Text listing the parameters that differ between two :func:`plant_record` ``params``."""
    diffs = []
    for part in ("vehicle", "tyre"):
        a, b = recorded.get(part, {}), actual.get(part, {})
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                diffs.append(f"{part}.{k} {a.get(k)} vs {b.get(k)}")
    more = f" and {len(diffs) - limit} more" if len(diffs) > limit else ""
    return ", ".join(diffs[:limit]) + more
