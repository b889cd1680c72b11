"""Summary of a suite's dataset: per controller and per scenario family, against a baseline.

Definitions (also in the report):

* a run is *clean* when it reached the road end (``stop_reason == "road_end"``) without a
  wheel leaving the lane (``left_lane`` false);
* *spin-out*: the plant stopped on side slip, yaw rate or roll (``spun_out``);
* *lane departure*: ``left_lane`` true (a wheel crossed the marking);
* against the baseline B, on each scenario both ran: controller C *wins* when C is clean and
  B is not, or both are clean and C's RMS lateral offset is lower; both unclean or equal is
  half a win; ``win_rate`` = wins / scenarios compared. ``win30_rate`` counts only wins by at
  least 30 % lower RMS (the paper's claim) or against an unclean baseline.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def _clean(row) -> bool:
    return bool(row.get("completed")) and not bool(row.get("left_lane"))


def _num(v: Any) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return x


def _pct(values: np.ndarray, q: float) -> float | None:
    v = values[np.isfinite(values)]
    return float(np.percentile(v, q)) if v.size else None


def _compare(c: dict, b: dict) -> tuple[float, float]:
    """(win score 0/0.5/1, win-by-30 % score 0/1) of controller row c against baseline row b."""
    cc, bc = _clean(c), _clean(b)
    if cc and not bc:
        return 1.0, 1.0
    if bc and not cc:
        return 0.0, 0.0
    if not cc and not bc:
        return 0.5, 0.0
    rc, rb = _num(c.get("ey_rms_m")), _num(b.get("ey_rms_m"))
    if not (math.isfinite(rc) and math.isfinite(rb)) or rc == rb:
        return 0.5, 0.0
    return (1.0 if rc < rb else 0.0), (1.0 if rc <= 0.7 * rb else 0.0)


def summarize(rows, suite, wall_s: float = float("nan"), failures: list[str] | None = None,
              ran: int = 0, skipped: int = 0, runs_dir: str | None = "runs") -> dict:
    """The content of ``summary.json`` from the dataset ``rows`` (a DataFrame)."""
    from lpvlane.experiments.common import versions

    base = suite.baseline
    recs = rows.to_dict("records") if len(rows) else []
    by = {(r["scenario"], r["controller"]): r for r in recs}
    controllers = [c for c in suite.controllers() if any(r["controller"] == c for r in recs)]
    controllers += sorted({r["controller"] for r in recs} - set(controllers))
    families = sorted({r["family"] for r in recs})
    per_ctrl: dict[str, dict] = {}
    per_fam: dict[str, dict] = {f: {} for f in families}
    for c in controllers:
        mine = [r for r in recs if r["controller"] == c]
        eymax = np.array([_num(r.get("ey_max_m")) for r in mine])
        eyrms = np.array([_num(r.get("ey_rms_m")) for r in mine])
        entry = {
            "runs": len(mine),
            "completed": int(sum(bool(r.get("completed")) for r in mine)),
            "clean": int(sum(_clean(r) for r in mine)),
            "spin_outs": int(sum(bool(r.get("spun_out")) for r in mine)),
            "lane_departures": int(sum(bool(r.get("left_lane")) for r in mine)),
            "design_failures": int(sum(str(r.get("stop_reason", "")).startswith("design failed")
                                       for r in mine)),
            "ey_max_median_m": _pct(eymax, 50), "ey_max_p95_m": _pct(eymax, 95),
            "ey_rms_median_m": _pct(eyrms, 50),
        }
        if c != base:
            wins = w30 = n = 0.0
            for fam in families:
                fw = f30 = fn = 0.0
                for r in mine:
                    if r["family"] != fam or (r["scenario"], base) not in by:
                        continue
                    s, s30 = _compare(r, by[(r["scenario"], base)])
                    fw, f30, fn = fw + s, f30 + s30, fn + 1
                if fn:
                    per_fam[fam][c] = {"win_rate": fw / fn, "win30_rate": f30 / fn,
                                       "compared": int(fn)}
                wins, w30, n = wins + fw, w30 + f30, n + fn
            entry.update(win_rate=wins / n if n else None, win30_rate=w30 / n if n else None,
                         compared=int(n))
        per_ctrl[c] = entry
    fails = []
    for r in recs:
        if not _clean(r):
            run = f"{runs_dir}/{r['scenario']}__{r['controller']}.parquet" if runs_dir else None
            fails.append({"scenario": r["scenario"], "controller": r["controller"],
                          "family": r["family"], "stop_reason": r.get("stop_reason"),
                          "left_lane": bool(r.get("left_lane")), "spun_out":
                          bool(r.get("spun_out")), "ey_max_m": _num(r.get("ey_max_m")),
                          "run": run})
    n_sc = len({r["scenario"] for r in recs})
    minutes = wall_s / 60.0 if wall_s and math.isfinite(wall_s) and wall_s > 0 else float("nan")
    return {
        "schema": "lpvlane.suite_summary/1",
        "suite": suite.name, "source": suite.source, "baseline": base,
        "scenarios": n_sc, "rows": len(recs), "controllers": per_ctrl, "families": per_fam,
        "failures": fails, "task_failures": list(failures or []),
        "this_invocation": {"runs_executed": ran, "runs_skipped_as_done": skipped,
                            "wall_s": wall_s,
                            "runs_per_minute": ran / minutes if ran and minutes == minutes
                            else None,
                            "scenarios_per_minute": (ran / max(1, len(controllers))) / minutes
                            if ran and minutes == minutes else None},
        "versions": versions(),
    }


def format_summary(summary: dict) -> str:
    """Plain-text table of :func:`summarize` (printed by ``lpvlane evaluate``)."""
    def f(v: Any, fmt: str = ".3f") -> str:
        return "-" if v is None else format(v, fmt)

    base = summary["baseline"]
    head = (f"{'controller':22s} {'runs':>5s} {'clean':>5s} {'spin':>5s} {'lane dep':>8s} "
            f"{'med max|e_y|':>12s} {'p95 max|e_y|':>12s} {'win vs ' + base:>12s} "
            f"{'win30':>6s}")
    lines = [f"suite {summary['suite']}: {summary['scenarios']} scenarios, "
             f"{summary['rows']} runs", head]
    for c, e in summary["controllers"].items():
        lines.append(f"{c:22s} {e['runs']:5d} {e['clean']:5d} {e['spin_outs']:5d} "
                     f"{e['lane_departures']:8d} {f(e['ey_max_median_m']):>12s} "
                     f"{f(e['ey_max_p95_m']):>12s} {f(e.get('win_rate'), '.2f'):>12s} "
                     f"{f(e.get('win30_rate'), '.2f'):>6s}")
    inv = summary["this_invocation"]
    lines.append(f"this invocation: {inv['runs_executed']} runs in {f(inv['wall_s'], '.1f')} s "
                 f"({f(inv['runs_per_minute'], '.1f')} runs/min, "
                 f"{f(inv['scenarios_per_minute'], '.1f')} scenarios/min); "
                 f"{inv['runs_skipped_as_done']} skipped as done")
    if summary["task_failures"]:
        lines.append(f"{len(summary['task_failures'])} task(s) failed (no row written; rerun "
                     "to retry): " + "; ".join(summary["task_failures"][:3]))
    return "\n".join(lines)
