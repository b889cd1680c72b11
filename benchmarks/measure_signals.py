"""Measure issue #12: estimated vs true scheduling, stiffness error, latency cost, feed-forward.

Usage (after ``lpvlane reproduce --out OUT``)::

    python benchmarks/measure_signals.py OUT [--design lpv_reduced] [--engine python] [--json FILE]

or, on a suite evaluated with ``scheduling = ["estimated", "true"]`` and
``feedforward = [true, false]`` added to every ``[[matrix]]`` of the standard suite (scenario
names then carry ``-estimated-True-`` etc.)::

    python benchmarks/measure_signals.py --suite DIR

Scenarios: the interchange (roll-limited speed control, cruise 80 km/h) and single curves at
constant speed (30-130 km/h, R 40-1000 m, :func:`lpvlane.road.presets.arc`). For each it runs

* ``true``      scheduling on the plant's stiffness, no feed-forward, no latency (paper mode);
* ``est``       estimated scheduling, otherwise the same;
* ``est+ff``    estimated scheduling with curvature feed-forward (the default loop);
* ``lat100``    ``est+ff`` with 100 ms camera latency, compensated (the default);
* ``lat100nc``  the same without compensation;
* ``lat100_noff``, ``lat100nc_noff``  100 ms without feed-forward, with / without compensation;
* ``lat150``, ``lat150nc``  ``est+ff`` with 150 ms latency, with / without compensation;

and prints RMS / max |e_y|, steady-curve max |e_y|, the stiffness errors in curves and the
ratios the acceptance of #12 asks for. Numbers are measured, nothing is hard-coded.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

from lpvlane.control.lateral import lateral_controller
from lpvlane.errors import SimulationError
from lpvlane.road.camera import CameraSettings
from lpvlane.road.presets import arc, interchange
from lpvlane.sim import ClosedLoopSettings, run_metrics, simulate
from lpvlane.vehicle import load_tyre, load_vehicle

#: |kappa| above which a sample counts as "in a curve" (R < 2000 m, so R 1000 m counts).
CURVE_KAPPA = 5e-4
CURVES = ((30, 40), (50, 80), (60, 150), (80, 300), (100, 600), (130, 1000))


def _curve_road(v_kph: float, radius_m: float):
    v = v_kph / 3.6
    trans = max(40.0, 2.0 * v)
    arc_len = 12.0 * v
    angle = min(300.0, math.degrees((arc_len + trans) / radius_m))
    return arc(radius_m=radius_m, angle_deg=angle, transition_m=trans, approach_m=150.0,
               exit_m=150.0)


def _variants() -> dict[str, ClosedLoopSettings]:
    base = ClosedLoopSettings(feedforward=False)
    ff = ClosedLoopSettings()

    def lat(st, s, comp=True):
        return dataclasses.replace(st, camera=dataclasses.replace(st.camera, latency_s=s),
                                   latency_compensation=comp)

    return {
        "true": dataclasses.replace(base, scheduling="true"),
        "est": base,
        "est+ff": ff,
        "lat100": lat(ff, 0.1),
        "lat100nc": lat(ff, 0.1, False),
        "lat100_noff": lat(base, 0.1),
        "lat100nc_noff": lat(base, 0.1, False),
        "lat150": lat(ff, 0.15),
        "lat150nc": lat(ff, 0.15, False),
    }


def _run(veh, tyre, road, ctrl, st, speed_control, cruise, engine="auto"):
    st = dataclasses.replace(st, speed_control=speed_control)
    try:
        res = simulate(veh, tyre, road, ctrl, st, cruise_speed_mps=cruise, engine=engine)
        m = run_metrics(res, CURVE_KAPPA)
    except SimulationError as exc:
        m = run_metrics(exc.result, CURVE_KAPPA) if exc.result is not None and len(exc.result) else {}
        m["stop_reason"] = "error: " + str(exc).split(":", 1)[-1].strip()[:60]
    return m


def suite_summary(folder: Path) -> dict:
    """Estimated vs true scheduling, stiffness error and spin-outs from a suite's rows."""
    import re

    from lpvlane.experiments.suite_run import read_rows

    df = read_rows(folder)
    pat = re.compile(r"-(estimated|true)-(True|False)-")
    df = df.assign(base=[pat.sub("-", s) for s in df["scenario"]])
    out: dict = {}
    for ctrl, g in df.groupby("controller"):
        res: dict = {}
        for ff in (True, False):
            gf = g[g["feedforward"] == ff]
            est = gf[gf["scheduling"] == "estimated"].set_index("base")
            tru = gf[gf["scheduling"] == "true"].set_index("base")
            both = est.index.intersection(tru.index)
            ratio = est.loc[both, "ey_rms_m"] / tru.loc[both, "ey_rms_m"]
            curve = est.loc[both, ["cf_est_curve_rms_rel", "cr_est_curve_rms_rel"]].max(axis=1)
            res[f"ff={ff}"] = {
                "scenarios": int(len(both)),
                "within_10pct": float((ratio <= 1.10).mean()) if len(both) else float("nan"),
                "ratio_median": float(ratio.median()), "ratio_max": float(ratio.max()),
                "worst": str(ratio.idxmax()) if len(both) else "",
                "stiffness_curve_rms_within_15pct": float((curve.dropna() <= 0.15).mean()),
                "stiffness_curve_rms_median": float(curve.median()),
                "stiffness_curve_rms_max": float(curve.max()),
                "worst_stiffness": str(curve.idxmax()) if curve.notna().any() else "",
                "spun_out": [f"{b} ({r})" for b, r, sp in zip(gf["base"], gf["scheduling"],
                                                              gf["spun_out"]) if sp],
            }
        out[str(ctrl)] = res
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path, nargs="?",
                    help="a reproduce output folder (controllers/*.json)")
    ap.add_argument("--suite", type=Path, default=None, help="an evaluated suite folder")
    ap.add_argument("--design", default="lpv_reduced")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--only", default=None, help="comma list of variants")
    ap.add_argument("--engine", default="auto", choices=("auto", "compiled", "python"))
    args = ap.parse_args(argv)
    if args.suite is not None:
        summary = suite_summary(args.suite)
        print(json.dumps(summary, indent=1))
        if args.json:
            args.json.write_text(json.dumps(summary, indent=1))
        return 0
    if args.folder is None:
        ap.error("give a reproduce folder or --suite DIR")
    veh = load_vehicle()
    tyre = load_tyre(veh.tyre)
    ctrl = lateral_controller(args.folder / "controllers" / f"{args.design}.json",
                              veh.steer_max_rad)
    variants = _variants()
    if args.only:
        variants = {k: v for k, v in variants.items() if k in args.only.split(",")}
    scen = [("interchange", interchange(), True, 80 / 3.6)]
    scen += [(f"curve {v} km/h R{r}", _curve_road(v, r), False, v / 3.6) for v, r in CURVES]
    out: dict = {}
    for name, road, spc, cruise in scen:
        out[name] = {}
        for vn, st in variants.items():
            m = _run(veh, tyre, road, ctrl, st, spc, cruise, args.engine)
            out[name][vn] = m
            print(f"{name:24s} {vn:12s} rms {m.get('ey_rms_m', float('nan')):.4f} "
                  f"max {m.get('ey_max_m', float('nan')):.4f} steady "
                  f"{m.get('ey_steady_curve_max_m', float('nan')):.4f} cf_curve_rms "
                  f"{m.get('cf_est_curve_rms_rel', float('nan')):.3f} cr_curve_rms "
                  f"{m.get('cr_est_curve_rms_rel', float('nan')):.3f} {m.get('stop_reason')}",
                  flush=True)
    print("\nsummary (design %s)" % args.design)
    for name in out:
        r = out[name]
        line = [f"{name:24s}"]
        if "true" in r and "est" in r:
            line.append("est/true RMS %.3f" % (r["est"]["ey_rms_m"] / r["true"]["ey_rms_m"]))
        if "lat100" in r and "est+ff" in r and "ey_rms_m" in r["lat100"]:
            line.append("lat100/0 %.3f" % (r["lat100"]["ey_rms_m"] / r["est+ff"]["ey_rms_m"]))
        if "lat100_noff" in r and "est" in r and "ey_rms_m" in r["lat100_noff"]:
            line.append("lat100/0 (no ff) %.3f" % (r["lat100_noff"]["ey_rms_m"]
                                                   / r["est"]["ey_rms_m"]))
        if "est+ff" in r:
            line.append("ff steady max %.4f m" % r["est+ff"]["ey_steady_curve_max_m"])
        print("  ".join(line))
    if args.json:
        args.json.write_text(json.dumps(out, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
