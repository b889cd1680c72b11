"""Win scores of the suite summary, every branch against hand-computed values (no runs)."""

from __future__ import annotations

from types import SimpleNamespace

import pandas as pd
import pytest

from lpvlane.experiments.suite_summary import summarize


def _row(scenario, family, controller, rms, completed=True, left_lane=False, stop="road_end"):
    return {"scenario": scenario, "family": family, "controller": controller,
            "ey_rms_m": rms, "ey_max_m": 2.0 * rms, "completed": completed,
            "left_lane": left_lane, "spun_out": False,
            "stop_reason": stop if completed else "spin-out: side slip"}


# (scenario, family, baseline row kwargs, controller row kwargs, win, win30)
CASES = [
    ("a", "f1", dict(rms=1.0, completed=False), dict(rms=5.0), 1.0, 1.0),  # B unclean
    ("b", "f1", dict(rms=1.0), dict(rms=0.1, left_lane=True), 0.0, 0.0),   # C unclean
    ("c", "f1", dict(rms=1.0, completed=False), dict(rms=0.1, completed=False), 0.5, 0.0),
    ("d", "f2", dict(rms=1.0), dict(rms=1.0), 0.5, 0.0),                   # equal
    ("e", "f2", dict(rms=1.0), dict(rms=0.7), 1.0, 1.0),                   # exactly 30 % lower
    ("f", "f2", dict(rms=1.0), dict(rms=0.71), 1.0, 0.0),                  # 29 % lower
    ("g", "f2", dict(rms=1.0), dict(rms=1.2), 0.0, 0.0),                   # worse
    ("h", "f2", dict(rms=1.0), dict(rms=float("nan")), 0.5, 0.0),          # no number
]


@pytest.fixture(scope="module")
def summary():
    rows = []
    for sc, fam, b, c, _, _ in CASES:
        rows += [_row(sc, fam, "lti", **b), _row(sc, fam, "lpv", **c)]
    rows.append(_row("z", "f2", "lpv", 0.5))      # no baseline run: not compared
    suite = SimpleNamespace(baseline="lti", name="t", source="t.toml",
                            controllers=lambda: ["lti", "lpv"])
    return summarize(pd.DataFrame(rows), suite, wall_s=60.0, ran=17)


def test_win_and_win30_per_branch_and_family(summary):
    e = summary["controllers"]["lpv"]
    n = len(CASES)
    assert e["compared"] == n
    assert e["win_rate"] == pytest.approx(sum(c[4] for c in CASES) / n)
    assert e["win30_rate"] == pytest.approx(sum(c[5] for c in CASES) / n)
    for fam in ("f1", "f2"):
        mine = [c for c in CASES if c[1] == fam]
        got = summary["families"][fam]["lpv"]
        assert got["compared"] == len(mine)
        assert got["win_rate"] == pytest.approx(sum(c[4] for c in mine) / len(mine))
        assert got["win30_rate"] == pytest.approx(sum(c[5] for c in mine) / len(mine))
    assert "win_rate" not in summary["controllers"]["lti"]


def test_counts_and_failures(summary):
    lpv, lti = summary["controllers"]["lpv"], summary["controllers"]["lti"]
    assert (lpv["runs"], lpv["clean"], lpv["lane_departures"]) == (9, 7, 1)
    assert (lti["runs"], lti["clean"], lti["completed"]) == (8, 6, 6)
    failed = {(f["scenario"], f["controller"]) for f in summary["failures"]}
    assert failed == {("a", "lti"), ("b", "lpv"), ("c", "lti"), ("c", "lpv")}
    assert summary["this_invocation"]["runs_per_minute"] == pytest.approx(17.0)
