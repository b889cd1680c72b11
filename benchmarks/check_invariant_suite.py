"""Certified lane bound against every saved run of a suite (issue #11).

Usage::

    lpvlane evaluate standard --out OUT --save-runs
    python benchmarks/check_invariant_suite.py OUT [--json FILE]

For every run ``OUT/runs/<scenario>__<controller>.parquet`` and its controller
``OUT/designs/<design>-<hash>.json`` (matched by design kind and design vehicle) it calls
:func:`lpvlane.synthesis.certified.run_invariant_check`: the tightest stored invariant ellipsoid
whose parameter and disturbance sets contain the whole run (and its first state), and the run's
|e_y|, |e_yL| and |steer| maxima against it. Prints the tally (runs inside the certified set,
bound exceeded among them, the largest simulated/bound ratio, why the others are outside) and,
with ``--json``, writes every row. Exit code 1 if any run inside its set exceeds its bound.

The certificate is about the lane-keeping model with ideal state feedback (no camera latency,
no estimation error, no curvature feed-forward): runs with latency, sensor noise, feed-forward
(``steer_ff_rad`` non-zero) or gains scheduled on estimated stiffness are tallied separately.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    import pandas as pd

    from lpvlane.synthesis.certified import run_invariant_check

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="suite output folder (evaluated with --save-runs)")
    ap.add_argument("--json", type=Path, default=None, help="write every row here")
    args = ap.parse_args(argv)
    designs = {}  # (design kind, design vehicle name) -> controller.json mappings
    for f in sorted((args.out / "designs").glob("*.json")):
        data = json.loads(f.read_text())
        designs.setdefault((f.stem.rsplit("-", 1)[0], data["vehicle"].get("name")),
                           []).append(data)
    rows = []
    for rf in sorted((args.out / "rows").glob("*.parquet")):
        row = pd.read_parquet(rf).iloc[0].to_dict()
        run = args.out / "runs" / rf.name
        files = designs.get((str(row.get("design")), row.get("design_vehicle")), [])
        entry = {"scenario": row["scenario"], "controller": row["controller"],
                 "latency_or_noise": bool(row.get("camera_latency_s", 0) > 0
                                          or row.get("camera_noise_m", 0) > 0
                                          or row.get("yaw_rate_noise_radps", 0) > 0)}
        if len(files) != 1 or not run.is_file():
            entry["why_outside"] = ["no saved run or no unique controller file"]
            rows.append(entry)
            continue
        res = pd.read_parquet(run)
        if len(res) == 0:
            entry["why_outside"] = ["empty run"]
            rows.append(entry)
            continue
        entry["feedforward"] = bool("steer_ff_rad" in res and (res["steer_ff_rad"].abs() > 0).any())
        entry["estimated_scheduling"] = bool("cf_sched_nprad" in res and (
            (res["cf_sched_nprad"] - res["cf_axle_nprad"]).abs().max()
            > 1e-6 * res["cf_axle_nprad"].abs().max()))
        entry.update(run_invariant_check(files[0], res))
        rows.append(entry)
    inside = [r for r in rows if r.get("in_set")]
    ideal = [r for r in inside if not r["latency_or_noise"] and not r.get("feedforward")
             and not r.get("estimated_scheduling")]
    bad = [r for r in inside if r.get("exceeded")]
    why = Counter(w for r in rows if not r.get("in_set") for w in r.get("why_outside", []))
    print(f"runs: {len(rows)}; inside the certified set: {len(inside)} "
          f"({len(ideal)} without latency, noise, feed-forward, estimated scheduling); bound "
          f"exceeded inside: "
          f"{len(bad)}")
    for group, sel in (("inside", inside), ("inside, model's loop", ideal)):
        if sel:
            worst = max(sel, key=lambda r: r["ey_sim_max_m"] / r["ey_bound_m"])
            frac = worst["ey_sim_max_m"] / worst["ey_bound_m"]
            print(f"  {group}: max |e_y| / bound = {frac:.3f}"
                  f" ({worst['scenario']} {worst['controller']}: {worst['ey_sim_max_m']:.3f} m of "
                  f"{worst['ey_bound_m']:.3f} m); bound / |e_y| from "
                  f"{min(r['ey_bound_over_sim'] for r in sel):.2f} to "
                  f"{max(r['ey_bound_over_sim'] for r in sel):.2f}")
    for r in bad:
        print(f"  EXCEEDED {r['scenario']} {r['controller']}: e_y {r['ey_sim_max_m']:.3f}/"
              f"{r['ey_bound_m']:.3f} m, e_yL {r['eyl_sim_max_m']:.3f}/{r['eyl_bound_m']:.3f} m, "
              f"steer {r['steer_sim_max_rad']:.4f}/{r['steer_bound_rad']:.4f} rad")
    for w, n in why.most_common():
        print(f"  outside: {n:4d} x {w}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1, default=float))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
