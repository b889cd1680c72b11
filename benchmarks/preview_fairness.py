"""Is the comparison fair to the baselines? Issue #10's table with each controller at its own preview.

Usage::

    python benchmarks/preview_fairness.py 0.1=DIR_A 0.15=DIR_B 0.2=DIR_C
        [--controller lpv-reduced-robust] [--baselines lti lti-robust lqr-scheduled]
        [--json FILE]

Each ``PREVIEW=DIR`` is a finished ``lpvlane evaluate`` folder of the SAME suite run with
``[loop.feedforward_tuning] preview_s = PREVIEW`` (the feed-forward's curvature preview, which
the loop applies to every controller alike; the default is 0.15 s). Prints, per controller, the
geometric mean of its RMS e_y over the scenarios at each preview and the preview where that is
smallest (its own best, chosen on the whole suite, not per scenario), then issue #10's
comparison (more than 10 % worse than the best baseline, geo-mean ratio, beats-rates) three
ways: at each shared preview, with every controller at its own best preview, and with every
controller at its best preview PER SCENARIO (an oracle no loop has). Nothing is re-simulated.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path


def _compare(m, controller: str, baselines: list[str]) -> dict:
    """Losses (> 1.1x the best baseline), geo-mean ratio and beat rates of one RMS table."""
    best = m[baselines].min(axis=1)
    ratio = m[controller] / best
    worse = ratio[ratio > 1.1].sort_values(ascending=False)
    return {"losses": int(len(worse)),
            "worst": [(str(s), float(r)) for s, r in worse.head(8).items()],
            "geo_mean_ratio": float(math.exp(sum(math.log(x) for x in ratio) / len(ratio))),
            "beats": {b: float((m[controller] < m[b]).mean()) for b in baselines}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", metavar="PREVIEW=DIR")
    ap.add_argument("--controller", default="lpv-reduced-robust")
    ap.add_argument("--baselines", nargs="+", default=["lti", "lti-robust", "lqr-scheduled"])
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    import numpy as np
    import pandas as pd

    from lpvlane.experiments.suite_run import read_rows

    tables = {}
    for item in a.runs:
        pv, sep, d = item.partition("=")
        try:
            key = float(pv)
        except ValueError:
            key = math.nan
        if not sep or not math.isfinite(key) or not 0.0 <= key <= 2.0 or not Path(d).is_dir():
            raise SystemExit(f"preview_fairness: '{item}' is not PREVIEW=DIR with a preview in "
                             "[0, 2] s and an existing folder")
        rows = read_rows(d)
        if rows.empty:
            raise SystemExit(f"preview_fairness: no rows in {d}/rows")
        tables[key] = rows.pivot(index="scenario", columns="controller", values="ey_rms_m")
    need = [a.controller] + a.baselines
    index = None
    for key, t in tables.items():
        missing = [c for c in need if c not in t.columns]
        if missing:
            raise SystemExit(f"preview_fairness: controllers {missing} missing at preview {key:g}")
        index = t.index if index is None else index.intersection(t.index)
    if index is None or len(index) == 0 or any(len(t.index) != len(index) for t in tables.values()):
        raise SystemExit("preview_fairness: the folders do not hold the same scenarios "
                         "(give folders of one suite)")
    previews = sorted(tables)
    geo = {c: {pv: float(np.exp(np.log(tables[pv].loc[index, c]).mean())) for pv in previews}
           for c in need}
    own = {c: min(previews, key=lambda pv: geo[c][pv]) for c in need}
    print("geo-mean RMS e_y [mm] per preview; own best preview")
    for c in need:
        print(f"  {c:20s} " + "  ".join(f"{pv:g} s: {1e3 * geo[c][pv]:6.3f}" for pv in previews)
              + f"   best {own[c]:g} s")
    out = {"previews": previews, "geo_mean_rms_m": geo, "own_best_preview_s": own,
           "shared": {}}

    def show(label: str, cmp: dict) -> None:
        beats = ", ".join(f"{b} {100 * v:.1f} %" for b, v in cmp["beats"].items())
        print(f"{label}: > 1.1x {cmp['losses']}, geo-mean ratio {cmp['geo_mean_ratio']:.3f}; "
              f"beats {beats}")
        for s, r in cmp["worst"]:
            print(f"    {s:60s} {r:.2f}x")

    for pv in previews:
        cmp = _compare(tables[pv].loc[index, need], a.controller, a.baselines)
        out["shared"][f"{pv:g}"] = cmp
        show(f"shared preview {pv:g} s", cmp)
    m_own = pd.DataFrame({c: tables[own[c]].loc[index, c] for c in need})
    out["own_best"] = _compare(m_own, a.controller, a.baselines)
    show("each controller at its own best preview", out["own_best"])
    m_or = pd.DataFrame({c: pd.concat([tables[pv].loc[index, c] for pv in previews], axis=1)
                         .min(axis=1) for c in need})
    out["per_scenario_oracle"] = _compare(m_or, a.controller, a.baselines)
    show("each controller at its best preview per scenario (oracle)", out["per_scenario_oracle"])
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
