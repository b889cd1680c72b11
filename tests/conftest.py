"""Suite-wide test configuration (owned by the join tests, see tests/joins).

* One hypothesis profile for every property test: no per-example deadline (the first example
  may pay numba's cache load), derandomised so CI runs are reproducible; set
  ``HYPOTHESIS_PROFILE=explore`` for random search with more examples.
* Compiled code is cached by numba (``cache=True`` on every kernel); the cache lives beside
  the sources unless ``NUMBA_CACHE_DIR`` points elsewhere (e.g. a read-only checkout).
* The ``slow`` marker is applied here to the few tests that run a whole pipeline or the
  CommonRoad peer (measured > 5 s each on the 2-core machine); ``pytest -m "not slow"`` is the
  quick inner loop, ``make test`` runs everything.
"""

from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile("lpvlane", deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("explore", deadline=None, max_examples=500,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "lpvlane"))

#: Node-id prefixes of slow tests (whole pipelines, the CommonRoad peer, multi-design runs).
SLOW = (
    "tests/experiments/test_reproduce_e2e.py",
    "tests/plant/test_validation.py::test_validate_plant_quick",
)


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.nodeid.startswith(SLOW):
            item.add_marker(pytest.mark.slow)
