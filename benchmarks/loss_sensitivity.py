"""How firm is a loss? Issue #10's close calls re-run with the loop's shared preview moved.

Usage::

    python benchmarks/loss_sensitivity.py SUITE DIR [--controller lpv-reduced-robust]
        [--baselines lti lti-robust lqr-scheduled] [--preview 0.1 0.15 0.2]
        [--closest-wins 3] [--threshold 1.1] [--workers 2] [--json FILE]

``DIR`` is a finished ``lpvlane evaluate SUITE --out DIR`` folder (its rows and designs are
used, nothing is re-designed). For every scenario where the controller is more than
``threshold`` x the best baseline, and for the ``closest-wins`` scenarios nearest below the
threshold (the same question asked of the wins), every controller of the scenario is re-run
with the feed-forward's curvature preview (``[loop.feedforward_tuning] preview_s``, one
setting the loop applies to EVERY controller alike, not a design choice) at each value of
``--preview``, through the suite's own row runner (:func:`lpvlane.experiments.suite_run.
task_run`). The table gives the ratio to the best baseline at each preview and which baseline
is best. A ratio that crosses the threshold within +-0.05 s of the default is a loss (or win)
at the resolution of a shared loop setting; one that stays on its side is a property of the
controller. Writes nothing unless ``--json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from robust_acceptance import acceptance  # noqa: E402  (same folder)


def _one(args: tuple) -> tuple[str, float, str, float]:
    """(scenario, preview, controller, RMS e_y [m]) of one re-run (a worker process)."""
    from lpvlane.experiments.suite import build_road, load_suite
    from lpvlane.experiments.suite_run import task_run

    suite_path, scenario, ctrl, design_path, loop_over, preview = args
    st = load_suite(suite_path, check_drivable=False)
    sc = next(s for s in st.scenarios if s.name == scenario)
    road = build_road(sc.spec, st.base_dir, sc.name)
    controller = json.loads(Path(design_path).read_text()) if design_path else None
    out = task_run(sc, {"scenario": scenario, "controller": ctrl}, road, loop_over, controller,
                   "design missing", False)
    row = out["row"]
    if not row.get("completed", False):
        raise SystemExit(f"loss_sensitivity: {scenario} / {ctrl} at preview {preview:g} s did "
                         f"not complete: {row.get('stop_reason')}")
    return scenario, preview, ctrl, float(row["ey_rms_m"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("suite")
    ap.add_argument("dir")
    ap.add_argument("--controller", default="lpv-reduced-robust")
    ap.add_argument("--baselines", nargs="+", default=["lti", "lti-robust", "lqr-scheduled"])
    ap.add_argument("--preview", nargs="+", type=float, default=[0.1, 0.15, 0.2])
    ap.add_argument("--closest-wins", type=int, default=3)
    ap.add_argument("--threshold", type=float, default=1.1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    from lpvlane.experiments.suite import load_suite
    from lpvlane.experiments.suite_run import plan, read_rows

    if a.closest_wins < 0 or a.workers < 1 or not a.threshold > 0:
        raise SystemExit("loss_sensitivity: --closest-wins >= 0, --workers >= 1, --threshold > 0")
    bad = [p for p in a.preview if not 0.0 <= p <= 2.0]
    if bad:
        raise SystemExit(f"loss_sensitivity: --preview {bad} outside [0, 2] s "
                         "(FeedforwardSettings.preview_s)")
    rows = read_rows(a.dir)
    if rows.empty:
        raise SystemExit(f"loss_sensitivity: no rows in {a.dir}/rows")
    t = acceptance(rows, a.controller, a.baselines)
    p = rows.pivot(index="scenario", columns="controller", values="ey_rms_m")
    ratio = (p[a.controller] / p[a.baselines].min(axis=1)).dropna()
    losses = list(ratio[ratio > a.threshold].sort_values(ascending=False).index)
    wins = list(ratio[ratio <= a.threshold].sort_values(ascending=False).index[:a.closest_wins])
    st = load_suite(a.suite, check_drivable=False)
    known = {s.name for s in st.scenarios}
    missing = [s for s in losses + wins if s not in known]
    if missing:
        raise SystemExit(f"loss_sensitivity: scenarios {missing} of {a.dir} are not in suite "
                         f"{a.suite} (give the suite the folder was evaluated from)")
    designs = Path(a.dir) / "designs"
    jobs = []
    for sc, c, key, _ in plan(st).runs:
        if sc.name not in losses + wins or c not in [a.controller] + a.baselines:
            continue
        path = designs / f"{key}.json"
        if key and not path.is_file():
            raise SystemExit(f"loss_sensitivity: design {path} is missing (was {a.dir} "
                             f"evaluated from {a.suite} with the current defaults?)")
        for pv in a.preview:
            over = json.loads(json.dumps(st.loop))
            over.setdefault("feedforward_tuning", {})["preview_s"] = pv
            jobs.append((str(a.suite), sc.name, c, str(path) if key else "", over, pv))
    with ProcessPoolExecutor(max_workers=a.workers) as ex:
        res = list(ex.map(_one, jobs))
    rms = {(s, pv, c): v for s, pv, c, v in res}
    print(f"{a.controller} / best of {', '.join(a.baselines)}; suite rows: "
          f"{len(t['more_than_10pct_worse'])} above {a.threshold:g}x")
    print(f"{'scenario':58s} " + " ".join(f"{f'preview {pv:g} s':>30s}" for pv in a.preview))
    table = []
    for s in losses + wins:
        cells, entry = [], {"scenario": s, "suite_ratio": float(ratio[s]), "loss": s in losses,
                            "previews": {}}
        for pv in a.preview:
            best_c = min(a.baselines, key=lambda c: rms[(s, pv, c)])
            r = rms[(s, pv, a.controller)] / rms[(s, pv, best_c)]
            entry["previews"][f"{pv:g}"] = {"ratio": r, "best": best_c,
                                            "rms_m": {c: rms[(s, pv, c)]
                                                      for c in [a.controller] + a.baselines}}
            cells.append(f"{r:6.2f}x {best_c:>13s} {1e3 * rms[(s, pv, a.controller)]:6.2f} mm")
        tag = "loss" if s in losses else "win "
        print(f"{tag} {s[:53]:53s} " + " ".join(cells))
        table.append(entry)
    if a.json:
        Path(a.json).write_text(json.dumps({"controller": a.controller, "baselines": a.baselines,
                                            "threshold": a.threshold, "rows": table}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
