"""Helpers shared by the experiment stages: progress display, package versions, plant hash."""

from __future__ import annotations

import sys
import time
from contextlib import contextmanager
from typing import Any, Iterator

# The plant parameter record lives with the vehicle (the controller reads it too).
from lpvlane.vehicle.record import plant_differences, plant_params, plant_record  # noqa: F401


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
