"""Fixtures of the synthesis tests (data builders in synthesis_data.py)."""

from __future__ import annotations

import pytest

from synthesis_data import make_reduction, make_theta  # noqa: F401 (re-exported for fixtures)
from lpvlane.vehicle import lane_keeping_lpv, load_vehicle


@pytest.fixture(scope="session")
def vehicle():
    return load_vehicle("bmw_320i")


@pytest.fixture(scope="session")
def lpv(vehicle):
    return lane_keeping_lpv(vehicle)


@pytest.fixture(scope="session")
def theta():
    return make_theta()


@pytest.fixture(scope="session")
def reduction(theta):
    return make_reduction(theta, polytope="box")


@pytest.fixture(scope="session")
def robust_setup():
    """(vehicle, LPV, 200 samples, one-dimensional reduction): fast lpv-reduced-robust designs."""
    veh = load_vehicle("bmw_320i")
    th = make_theta(200)
    return veh, lane_keeping_lpv(veh), th, make_reduction(th, m=1)
