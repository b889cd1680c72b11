"""The first-run (empty numba cache) schedule of reproduce: first road alone, a side job
(kernel compiles) submitted beside it; results identical to the plain collection."""

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from lpvlane.experiments.collect import CollectSettings, collect

TWO = CollectSettings(n_roads=2, road_length_m=1000.0)


class _Recorder(ThreadPoolExecutor):
    """A pool that logs the order of submissions (roads) and of the waiting hook."""

    def __init__(self, log):
        super().__init__(2)
        self.log = log

    def submit(self, fn, *args, **kw):
        self.log.append(("road", args[0]) if args else ("side", None))
        return super().submit(fn, *args, **kw)


def test_first_alone_order_and_identical_result():
    log: list = []
    with _Recorder(log) as pool:
        got = collect(TWO, pool=pool, first_alone=True,
                      beside_first=lambda: log.append(("ran", None)),
                      meanwhile=lambda: log.append(("here", None)))
    # road 0 alone with the side job beside it and the parent's job, road 1 only after road
    # 0's result
    assert log[:2] == [("road", 0), ("side", None)]
    assert [e for e in log if e[0] == "road"] == [("road", 0), ("road", 1)]
    assert ("ran", None) in log and log.index(("here", None)) < log.index(("road", 1))
    ref = collect(TWO)
    np.testing.assert_array_equal(got["theta"], ref["theta"])
    np.testing.assert_array_equal(got["run_id"], ref["run_id"])
