"""Report of a scenario suite (``lpvlane evaluate``): summary.json, figures and report.html.

Built from the dataset and the summary only (:mod:`lpvlane.experiments.suite_summary`):
a table per controller, the distribution of max |e_y| per controller, a scenario-family x
controller heat map of the win rate against the baseline, and the list of unclean runs
(linked to their saved time series when the suite ran with ``--save-runs``).
"""

from __future__ import annotations

import html
import math
from pathlib import Path
from typing import Any

import numpy as np

from lpvlane.atomic import atomic_save_figure, atomic_write_json, atomic_write_text


def _fig_eymax(rows, controllers: list[str]):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(max(5.0, 1.3 * len(controllers) + 2), 3.6))
    data = []
    for c in controllers:
        v = np.asarray(rows.loc[rows["controller"] == c, "ey_max_m"], float) \
            if "ey_max_m" in rows else np.array([])
        data.append(v[np.isfinite(v)])
    pos = [i for i, d in enumerate(data) if d.size]
    if pos:
        ax.boxplot([data[i] for i in pos], positions=pos, widths=0.5, showfliers=False)
        rng = np.random.default_rng(0)
        for i in pos:
            ax.plot(i + 0.18 * rng.uniform(-1, 1, data[i].size), data[i], ".", ms=3, alpha=0.5)
    ax.set_xticks(range(len(controllers)), controllers, rotation=20)
    ax.set_ylabel("max |e_y| per run [m]")
    ax.set_yscale("log")
    ax.set_title("Distribution of the largest lateral offset")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig


def _fig_winrate(summary: dict):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fams = list(summary["families"])
    ctrls = [c for c in summary["controllers"] if c != summary["baseline"]]
    z = np.full((len(fams), len(ctrls)), np.nan)
    for i, f in enumerate(fams):
        for j, c in enumerate(ctrls):
            e = summary["families"][f].get(c)
            if e:
                z[i, j] = e["win_rate"]
    fig, ax = plt.subplots(figsize=(max(5.0, 1.6 * len(ctrls) + 2.5), 0.5 * len(fams) + 1.8))
    im = ax.imshow(z, vmin=0.0, vmax=1.0, cmap="RdYlGn", aspect="auto")
    for i in range(len(fams)):
        for j in range(len(ctrls)):
            if math.isfinite(z[i, j]):
                n = summary["families"][fams[i]][ctrls[j]]["compared"]
                ax.text(j, i, f"{z[i, j]:.2f}\n(n={n})", ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(ctrls)), ctrls, rotation=20)
    ax.set_yticks(range(len(fams)), fams)
    ax.set_title(f"Win rate against {summary['baseline']}")
    fig.colorbar(im, ax=ax, fraction=0.05)
    fig.tight_layout()
    return fig


def _fmt(v: Any, fmt: str = ".3f") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, fmt) if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def write_suite_report(folder: str | Path, rows, summary: dict,
                       runs_dir: str | None = None) -> Path:
    """Write ``summary.json``, ``figures/suite_*.png`` and ``report.html`` into ``folder``."""
    import matplotlib.pyplot as plt

    root = Path(folder)
    atomic_write_json(root / "summary.json", summary)
    ctrls = list(summary["controllers"])
    figs = {}
    for name, fig in (("suite_ey_max.png", _fig_eymax(rows, ctrls) if len(rows) else None),
                      ("suite_win_rate.png", _fig_winrate(summary) if summary["families"]
                       and len(ctrls) > 1 else None)):
        if fig is not None:
            atomic_save_figure(fig, root / "figures" / name, dpi=110)
            plt.close(fig)
            figs[name] = f"figures/{name}"
    e = html.escape
    base = summary["baseline"]
    trs = []
    for c, s in summary["controllers"].items():
        trs.append("<tr>" + "".join(f"<td>{e(_fmt(v))}</td>" for v in (
            c, s["runs"], s["clean"], s["spin_outs"], s["lane_departures"],
            s["design_failures"], s["ey_max_median_m"], s["ey_max_p95_m"],
            s.get("win_rate"), s.get("win30_rate"))) + "</tr>")
    fails = []
    for f in summary["failures"]:
        link = (f'<a href="{e(f["run"])}">{e(Path(f["run"]).name)}</a>'
                if f.get("run") and runs_dir else "-")
        fails.append("<tr>" + "".join(f"<td>{e(_fmt(v))}</td>" for v in (
            f["scenario"], f["controller"], f["family"], f["stop_reason"], f["left_lane"],
            f["spun_out"], f["ey_max_m"])) + f"<td>{link}</td></tr>")
    inv = summary["this_invocation"]
    img = "".join(f'<figure><img src="{e(p)}" alt="{e(n)}"></figure>' for n, p in figs.items())
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>lpvlane suite {e(summary['suite'])}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}}
table{{border-collapse:collapse;font-size:90%}}td,th{{border:1px solid #ccc;padding:3px 7px}}
th{{background:#eee}}img{{max-width:100%}}</style></head><body>
<h1>Scenario suite <code>{e(summary['suite'])}</code></h1>
<p>{summary['scenarios']} scenarios, {summary['rows']} runs (source {e(summary['source'])}).
Baseline: <b>{e(base)}</b>. This invocation ran {inv['runs_executed']} runs in
{_fmt(inv['wall_s'], '.1f')} s ({_fmt(inv['runs_per_minute'], '.1f')} runs per minute);
{inv['runs_skipped_as_done']} were already done.</p>
<p>A run is <i>clean</i> when it reaches the road end with every wheel inside the lane. Win
rate against {e(base)}: per scenario, 1 if the controller is clean and the baseline is not, or
both are clean and its RMS lateral offset is lower; 0.5 if both are unclean or equal.
<i>win30</i> counts only wins by at least 30 % lower RMS (the paper's claim) or against an
unclean baseline.</p>
<table><tr><th>controller</th><th>runs</th><th>clean</th><th>spin-outs</th>
<th>lane departures</th><th>design failures</th><th>median max |e_y| [m]</th>
<th>p95 max |e_y| [m]</th><th>win rate vs {e(base)}</th><th>win30</th></tr>
{''.join(trs)}</table>
{img}
<h2>Runs that were not clean ({len(summary['failures'])})</h2>
<table><tr><th>scenario</th><th>controller</th><th>family</th><th>stop reason</th>
<th>left lane</th><th>spin-out</th><th>max |e_y| [m]</th><th>time series</th></tr>
{''.join(fails)}</table>
<p>Dataset: <code>rows/*.parquet</code> (one row per run). Versions: {e(str(summary['versions']))}</p>
</body></html>
"""
    return atomic_write_text(root / "report.html", page)
