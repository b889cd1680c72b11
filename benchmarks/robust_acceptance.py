"""Issue #10's acceptance table from a suite folder (`lpvlane evaluate ... --out DIR`).

Usage::

    python benchmarks/robust_acceptance.py DIR [--controller lpv-reduced-robust]
        [--baselines lti lti-robust lqr-scheduled] [--json FILE]

Per scenario the RMS e_y of the controller against each baseline: the share of scenarios it
beats each one, every scenario where it is more than 10 % worse than the best of the
baselines (the issue's "never more than 10 % worse than any baseline"), the geometric mean of
its ratio to that best, and its spin-outs / lane departures. Everything is read from the
suite's rows; nothing is re-simulated.
"""

from __future__ import annotations

import argparse
import json
import math
import sys


def acceptance(rows, controller: str, baselines: list[str]) -> dict:
    """The table as a dict (see the module docstring); ``rows`` = :func:`read_rows` output."""
    need = [controller] + baselines
    missing = [c for c in need if c not in set(rows["controller"])]
    if missing:
        raise SystemExit(f"robust_acceptance: controllers {missing} are not in the suite's rows "
                         f"(present: {sorted(set(rows['controller']))})")
    p = rows.pivot(index="scenario", columns="controller", values="ey_rms_m")[need].dropna()
    best = p[baselines].min(axis=1)
    ratio = p[controller] / best
    mine = rows[rows.controller == controller]
    worse = ratio[ratio > 1.1].sort_values(ascending=False)
    return {
        "controller": controller, "baselines": baselines, "scenarios": int(len(p)),
        "beats": {b: float((p[controller] < p[b]).mean()) for b in baselines},
        "more_than_10pct_worse": [
            {"scenario": s, "ratio": float(r), "rms_m": float(p.loc[s, controller]),
             "best_rms_m": float(best[s]), "best": str(p.loc[s, baselines].idxmin())}
            for s, r in worse.items()],
        "geo_mean_ratio": float(math.exp(sum(math.log(x) for x in ratio) / len(ratio))),
        "spin_outs": int(mine["spun_out"].sum()),
        "lane_departures": int(mine["left_lane"].sum()),
        "median_rms_m": {c: float(p[c].median()) for c in need},
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir")
    ap.add_argument("--controller", default="lpv-reduced-robust")
    ap.add_argument("--baselines", nargs="+", default=["lti", "lti-robust", "lqr-scheduled"])
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    from lpvlane.experiments.suite_run import read_rows

    rows = read_rows(a.dir)
    if rows.empty:
        raise SystemExit(f"robust_acceptance: no rows in {a.dir}/rows")
    t = acceptance(rows, a.controller, a.baselines)
    print(f"{t['controller']} on {t['scenarios']} scenarios; spin-outs {t['spin_outs']}, "
          f"lane departures {t['lane_departures']}")
    for b, v in t["beats"].items():
        print(f"  beats {b:14s} {100 * v:5.1f} %")
    print(f"  geo-mean ratio to the best baseline {t['geo_mean_ratio']:.3f}")
    print(f"  more than 10 % worse than the best of {', '.join(a.baselines)}: "
          f"{len(t['more_than_10pct_worse'])}")
    for w in t["more_than_10pct_worse"]:
        print(f"    {w['scenario']:60s} {w['ratio']:.3f}x {w['best']} "
              f"({1e3 * w['rms_m']:.2f} vs {1e3 * w['best_rms_m']:.2f} mm)")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(t, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
