"""Helpers shared by the experiment stages: progress display, package versions, plant hash."""

from __future__ import annotations

import sys
import time
from contextlib import contextmanager
from typing import Any, Iterator

#: Fields that name or describe a parameter set but do not change the physics (not hashed).
_NOT_PHYSICAL = ("name", "description", "tyre")


def plant_params(vehicle: Any, tyre: Any) -> dict[str, dict[str, Any]]:
    """Every physical vehicle and tyre parameter (names and free text left out)."""
    from lpvlane.atomic import canonical

    def fields(obj: Any) -> dict[str, Any]:
        return {k: v for k, v in canonical(obj).items() if k not in _NOT_PHYSICAL}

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


def versions() -> dict[str, str]:
    """Versions of lpvlane and the packages whose behaviour matters for the results."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": sys.version.split()[0]}
    for pkg in ("lpvlane", "numpy", "scipy", "numba", "cvxpy", "clarabel", "scs", "control"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    return out


class Progress:
    """Minimal progress display on stderr (silent when disabled)."""

    def __init__(self, enabled: bool = True, stream=None) -> None:
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()

    def say(self, text: str) -> None:
        if self.enabled:
            print(f"[{time.perf_counter() - self.t0:7.1f} s] {text}", file=self.stream, flush=True)

    @contextmanager
    def stage(self, name: str) -> Iterator[dict]:
        """Context that reports the start and the duration of a stage; yields a timing dict."""
        info: dict = {"stage": name}
        self.say(f"{name} ...")
        t = time.perf_counter()
        yield info
        info["wall_s"] = time.perf_counter() - t
        self.say(f"{name} done in {info['wall_s']:.2f} s")
