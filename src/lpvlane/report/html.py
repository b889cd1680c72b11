"""The HTML report of ``lpvlane reproduce``: one self-contained page next to its figures."""

from __future__ import annotations

import html
import json
from pathlib import Path

from lpvlane.atomic import atomic_write_text

RUN_COLUMNS = [
    ("ey_rms_m", "e_y RMS [m]", 1.0, "{:.3f}"), ("ey_max_m", "max |e_y| [m]", 1.0, "{:.3f}"),
    ("ey_curve_rms_m", "e_y RMS curve [m]", 1.0, "{:.3f}"),
    ("epsi_rms_rad", "e_psi RMS [deg]", 57.29578, "{:.2f}"),
    ("steer_max_rad", "max |delta| [deg]", 57.29578, "{:.2f}"),
    ("steer_rate_max_radps", "max |delta'| [deg/s]", 57.29578, "{:.1f}"),
    ("roll_max_rad", "max |roll| [deg]", 57.29578, "{:.2f}"),
    ("ay_max_mps2", "max |a_y| [m/s^2]", 1.0, "{:.2f}"),
    ("left_lane", "left lane", None, "{}"),
    ("samples_outside_polytope", "samples outside polytope", None, "{}"),
    ("coverage", "certified coverage [%]", 100.0, "{:.1f}"),
    ("wall_s", "wall [s]", 1.0, "{:.2f}"),
]
SYN_COLUMNS = [
    ("vertices", "vertices", "{}"), ("lmi_count", "LMIs", "{}"), ("compile_s", "compile [s]", "{:.3f}"),
    ("solve_s", "solve [s]", "{:.3f}"), ("alpha", "alpha [1/s]", "{:.3g}"),
    ("alpha_max", "alpha_max [1/s]", "{:.3g}"), ("gamma", "gamma (certified)", "{:.3g}"),
    ("gamma_max", "gamma_max at alpha", "{:.3g}"),
    ("gamma_required", "gamma required (data)", "{:.3g}"),
    ("gamma_holds", "PCA-error assumption holds", "{}"), ("max_eig_phi", "max eig Phi", "{:.3g}"),
    ("certified", "certified", "{}"),
    ("residual_vertices", "product-set vertices", "{}"),
    ("residual_lmis", "product-set LMIs", "{}"),
    ("coverage_collected_pct", "collected theta certified [%]", "{:.1f}"),
]


def _fmt(val, fmt: str, scale: float | None = None) -> str:
    if val is None:
        return "&ndash;"
    if scale is not None and isinstance(val, (int, float)) and not isinstance(val, bool):
        val = val * scale
    try:
        return html.escape(fmt.format(val))
    except (ValueError, TypeError):
        return html.escape(str(val))


def _table(header: list[str], rows: list[list[str]]) -> str:
    h = "".join(f"<th>{c}</th>" for c in header)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


def verdict_text(results: dict) -> list[str]:
    """Plain statements on where this run agrees or differs with the paper, from the numbers."""
    comp = results.get("comparison", {})
    red = comp.get("ey_rms_reduction_pct")
    red_max = comp.get("ey_max_reduction_pct")
    claimed = results.get("paper", {}).get("ey_reduction_pct_claimed", 30)
    out = []
    if red is None:
        out.append("The LTI/LPV comparison could not be computed (a run is missing).")
    elif red > 0:
        out.append(f"The reduced LPV controller lowers the RMS lateral offset by {red:.1f} % "
                   f"(max offset: {red_max:.1f} %) against the LTI design; the paper reports "
                   f"about {claimed} %.")
        if abs(red - claimed) > 10:
            out.append("The size of the improvement differs from the paper's. Our plant, road and "
                       "controller objective are not CarSim's and the paper's; the paper gives "
                       "neither its objective nor its gains, so only the direction of the effect "
                       "is comparable.")
    else:
        out.append(f"The reduced LPV controller does NOT beat the LTI design here: the RMS "
                   f"lateral offset changes by {-red:+.1f} % (positive = worse). The paper "
                   f"reports about {claimed} % less offset.")
    full = comp.get("ey_rms_reduction_full_pct")
    if full is not None and full < 0:
        out.append(f"The unreduced LPV design (32-vertex box of independent theta entries) is "
                   f"worse than LTI here ({full:+.1f} % RMS). With identical settings its gains "
                   f"must stabilise every corner of the overbounded box, including physically "
                   f"impossible combinations of V_x and 2C/V_x.")
    red = results.get("reduction", {})
    if red.get("candidates_containing_data") == 0:
        out.append(f"None of the {red.get('simplex_candidates_reduced')} simplices made of box "
                   f"corners (the paper's construction) contains the reduced trajectory, so "
                   f"their convex coordinates would go negative; this run uses the "
                   f"{red.get('polytope')} polytope instead, which contains every sample.")
    fails = [k for k, v in results.get("synthesis", {}).items() if v.get("gamma_holds") is False]
    if fails:
        syn = results["synthesis"]
        txt = ", ".join(f"{k}: {syn[k]['gamma_required']:.3g}" for k in fails)
        gm = ", ".join(f"{k}: {syn[k]['gamma_max']:.3g}" for k in fails
                       if syn[k].get("gamma_max") is not None)
        out.append(f"The theorem's assumption on the PCA reconstruction error is not met on the "
                   f"collected data for {', '.join(fails)} (gamma required {txt}; certified "
                   f"gamma {syn[fails[0]]['gamma']:.3g}, scaled norm"
                   + (f"; the largest gamma these vertex sets can certify at all at this alpha "
                      f"is {gm}" if gm else "") + "). Their "
                   "LMI certificates hold for the vertex models, but the robustness claim for "
                   "the true theta does not follow from them.")
    notes = results.get("notes", [])
    out.extend(notes)
    return out


#: What the report says about the robust designs beside the paper's (issue #10).
ROBUST_NOTE = (
    "Beside the paper's three designs (lti, lpv_reduced, lpv_full; identical synthesis "
    "settings, the paper's configuration) this run adds the robust designs of lpvlane on the "
    "same data and loop: lpv_reduced_robust and lti_robust (their own robust settings and "
    "delay-margin certificates) and lqr_scheduled (LQR at frozen speeds interpolated in "
    "V_x). lpv-full-robust (32 vertices, about 10 s of synthesis) is left out "
    "of reproduce to keep it short; `lpvlane design --design lpv-full-robust` and the "
    "scenario suites have it. The paper's comparison above uses only the paper's designs.")


def _robust_html(results: dict) -> str:
    """The robust designs' sentence and their e_y change against the paper's LTI."""
    names = [n for n in ("lpv_reduced_robust", "lti_robust", "lqr_scheduled")
             if n in results.get("runs", {})]
    if not names:
        return ""
    comp = results.get("comparison", {})
    parts = [f"{n}: {_fmt(comp.get(f'ey_rms_reduction_{n}_pct'), '{:.1f}')} % RMS, "
             f"{_fmt(comp.get(f'ey_max_reduction_{n}_pct'), '{:.1f}')} % max" for n in names]
    return (f"<p>{html.escape(ROBUST_NOTE)}</p><p>e_y reduction against the paper's LTI "
            f"(positive = better): {'; '.join(parts)}.</p>")


def is_quick(results: dict) -> bool:
    """Whether results.json comes from a ``--quick`` run (its collection is QUICK_COLLECT)."""
    from lpvlane.experiments.collect import QUICK_COLLECT
    from lpvlane.experiments.config import settings_dict

    if "quick" in results:
        return bool(results["quick"])
    return results.get("settings", {}).get("collect") == settings_dict(QUICK_COLLECT)


def banners(results: dict) -> list[str]:
    """Warnings shown at the top of the page (quick run, scheduling outside the polytope)."""
    out = []
    if is_quick(results):
        c = results.get("settings", {}).get("collect", {})
        out.append(f"This is a --quick run ({c.get('n_roads')} highway roads of "
                   f"{c.get('road_length_m')} m for the data): a smoke test, not the paper's "
                   f"experiment. Run `lpvlane reproduce` without --quick for the real numbers.")
    for name, m in results.get("runs", {}).items():
        n_out = m.get("samples_outside_polytope") or 0
        if n_out > 0:
            n = m.get("control_steps")
            share = f" of {n}" if n else ""
            out.append(f"Run {name}: {n_out}{share} scheduling samples left the polytope. They "
                       f"were projected onto it, so the LMI certificate does not cover this "
                       f"run; its result is not backed by the theorem.")
    return out


def _campaign_html(campaign: dict | None) -> str:
    if not campaign or not campaign.get("rows"):
        return ""
    rows = []
    for r in campaign["rows"]:
        def cell(d: dict) -> str:
            if not isinstance(d, dict) or "error" in d:
                return "failed"
            return f"{d.get('ey_rms_m', 0):.3f} / {d.get('ey_max_m', 0):.3f}"
        rows.append([html.escape(str(r.get("variant"))), cell(r.get("lti", {})),
                     cell(r.get("lpv_reduced", {})), _fmt(r.get("ey_rms_reduction_pct"), "{:.1f}")])
    return ("<h2>Campaign: the comparison under other common synthesis settings</h2>"
            "<p>From <code>campaign.json</code> (<code>lpvlane campaign</code>): both designs "
            "redesigned with each variant of the shared settings and rerun.</p>"
            + _table(["variant (common to both designs)", "LTI e_y RMS / max [m]",
                      "LPV reduced e_y RMS / max [m]", "RMS reduction [%]"], rows))


def _suite_html(base: Path, suite_dir: Path | None) -> str:
    if suite_dir is None:
        return ""
    import os

    rel = Path(os.path.relpath(Path(suite_dir).resolve(), Path(base).resolve()))
    pages = sorted(p for p in suite_dir.glob("*.html"))
    items = "".join(f'<li><a href="{html.escape(str(rel / p.name))}">{html.escape(p.name)}</a>'
                    f"</li>" for p in pages)
    files = sorted(p.name for p in suite_dir.iterdir() if p.is_file() and p.suffix in
                   (".json", ".csv", ".parquet"))
    listing = (f"<p>Result files: {html.escape(', '.join(files[:20]))}"
               f"{' ...' if len(files) > 20 else ''}</p>") if files else ""
    return (f"<h2>Scenario suite</h2><p>Scenario-suite results in "
            f"<code>{html.escape(str(rel))}</code>:</p><ul>{items or '<li>no page</li>'}</ul>"
            + _suite_summary_html(suite_dir / "summary.json") + listing)


def _suite_summary_html(path: Path) -> str:
    """The per-controller scalars of a suite's summary.json (``lpvlane evaluate``), if any."""
    try:
        summary = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return ""
    if not isinstance(summary, dict):
        return ""
    head = (f"<p>Suite <b>{html.escape(str(summary.get('suite', '')))}</b>: "
            f"{html.escape(str(summary.get('scenarios', '?')))} scenarios, "
            f"{html.escape(str(summary.get('rows', '?')))} runs, "
            f"{len(summary.get('failures') or [])} failures.</p>")
    ctrls = summary.get("controllers")
    if not isinstance(ctrls, dict) or not ctrls:
        return head
    keys: list[str] = []
    for stats in ctrls.values():
        if isinstance(stats, dict):
            keys += [k for k, v in stats.items() if k not in keys and
                     isinstance(v, (int, float, str, bool)) or v is None and k not in keys]
    keys = keys[:10]
    rows = [[html.escape(str(c))] + [_fmt(st.get(k), "{:.4g}") if isinstance(st, dict) else ""
                                     for k in keys] for c, st in ctrls.items()]
    return head + _table(["controller"] + [html.escape(k) for k in keys], rows)


def write_report(out_dir: str | Path, results: dict, figures: dict[str, str],
                 campaign: dict | None = None, suite_dir: Path | None = None,
                 link_base: str | Path | None = None) -> Path:
    """Write ``report.html`` into ``out_dir``; ``figures`` maps captions to relative paths.

    ``campaign`` is the content of campaign.json and ``suite_dir`` a scenario-suite output
    folder to link (relative to ``link_base``, default ``out_dir``), both shown when given.
    """
    out = Path(out_dir)
    base = Path(link_base) if link_base is not None else out
    runs = results.get("runs", {})
    red = results.get("reduction", {})
    paper = results.get("paper", {})
    comp = results.get("comparison", {})
    run_rows = []
    for name, m in runs.items():
        run_rows.append([html.escape(name)] + [_fmt(m.get(k), f, s) for k, _, s, f in RUN_COLUMNS])
    syn_rows = []
    for name, s in results.get("synthesis", {}).items():
        # residual-aware certificate (#11): its product set and the certified coverage of the
        # collected data, next to the paper's certificate of the same design
        res = s.get("residual") or {}
        cov = s.get("coverage_collected")
        s = dict(s, residual_vertices=res.get("n_product_vertices"),
                 residual_lmis=res.get("lmi_count"),
                 coverage_collected_pct=None if cov is None else 100.0 * cov)
        syn_rows.append([html.escape(name)] + [_fmt(s.get(k), f) for k, _, f in SYN_COLUMNS])
    claim_rows = [
        ["lateral offset reduction, LPV vs LTI [%]", _fmt(paper.get("ey_reduction_pct_claimed"), "{}"),
         _fmt(comp.get("ey_rms_reduction_pct"), "{:.1f}") + " (RMS), "
         + _fmt(comp.get("ey_max_reduction_pct"), "{:.1f}") + " (max)"],
        ["box vertices, full / reduced", f"{paper.get('box_vertices_full', 32)} / "
         f"{paper.get('box_vertices_reduced', 8)}",
         f"{red.get('box_vertices_full')} / {red.get('box_vertices_reduced')}"],
        ["simplex candidates, full", _fmt(paper.get("simplex_candidates_full"), "{}"),
         _fmt(red.get("simplex_candidates_full"), "{}")],
        ["simplex candidates, reduced", _fmt(paper.get("simplex_candidates_reduced"), "{}"),
         _fmt(red.get("simplex_candidates_reduced"), "{}")],
        ["reduced candidates containing all data", "not stated",
         _fmt(red.get("candidates_containing_data"), "{}")],
        ["fraction of variation v_3", "not stated (figure)",
         _fmt((red.get("v_m") or [None] * 3)[2], "{:.4f}")],
        ["polytope used", "simplex of box corners",
         html.escape(f"{red.get('polytope')} ({red.get('polytope_vertices')} vertices)")],
    ]
    inv_rows = []
    for name, inv in results.get("invariant", {}).items():
        rc = inv.get("run_check") or {}  # the bound that applies to this run (its speeds)
        cap = rc.get("speed_cap_kph")
        run_bound = _fmt(rc.get("ey_bound_m"), "{:.3f}") + (
            f" (&lt;= {cap:g} km/h)" if isinstance(cap, (int, float)) else "")
        inside = _fmt(rc.get("in_set"), "{}") if rc.get("in_set", True) else html.escape(
            "False: " + "; ".join(str(w) for w in rc.get("why_outside") or []))
        inv_rows.append([html.escape(name), _fmt(inv.get("eyl_bound_m"), "{:.3f}"),
                         _fmt(inv.get("eyl_sim_max_m"), "{:.3f}"),
                         _fmt(inv.get("ey_bound_m"), "{:.3f}"), _fmt(inv.get("ey_sim_max_m"), "{:.3f}"),
                         run_bound if rc else "&ndash;",
                         _fmt(rc.get("ey_bound_over_sim"), "{:.2f}") if rc else "&ndash;",
                         inside if rc else "&ndash;",
                         _fmt(inv.get("within_bounds"), "{}"), _fmt(inv.get("certified"), "{}")])
    figs = "".join(
        f'<figure><img src="{html.escape(p)}" alt="{html.escape(c)}"><figcaption>{html.escape(c)}'
        f"</figcaption></figure>" for c, p in figures.items())
    verdict = "".join(f"<p>{html.escape(t)}</p>" for t in verdict_text(results))
    shown = dict(results.get("settings", {}))
    if results.get("synthesis_settings"):
        shown["synthesis"] = results["synthesis_settings"]  # the values used, defaults included
    settings = html.escape(json.dumps(shown, indent=1))
    banner = "".join(f'<p class="banner">{html.escape(t)}</p>' for t in banners(results))
    quick_title = " (--quick smoke test)" if is_quick(results) else ""
    vers = html.escape(json.dumps(results.get("versions", {}), indent=1))
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<title>lpvlane reproduce{quick_title}: LPV lane keeping with PCA scheduling reduction</title>
<style>
body {{ font-family: sans-serif; max-width: 1100px; margin: 2em auto; color: #222; }}
table {{ border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }}
th, td {{ border: 1px solid #bbb; padding: 3px 8px; text-align: right; }}
th {{ background: #eee; }} td:first-child {{ text-align: left; }}
figure {{ margin: 1.5em 0; }} img {{ max-width: 100%; }} pre {{ background: #f6f6f6; padding: 1em; }}
.banner {{ background: #fff3cd; border: 1px solid #e0b400; padding: 0.6em 1em; font-weight: bold; }}
</style></head><body>
<h1>Robust LPV lane keeping with scheduling-variable reduction: reproduction{quick_title}</h1>
{banner}
<p>Method: Quan, Kim, Chung, <i>Robust Control for Lane Keeping System Using Linear Parameter
Varying Approach with Scheduling Variables Reduction</i> (arXiv:2105.00712). The paper validated
on CarSim; this run uses lpvlane's own nonlinear full-vehicle plant (Magic Formula 5.2 tyres,
roll and load transfer), checked against CommonRoad's multi-body model
(<code>lpvlane validate-plant</code>).</p>
<h2>The paper's claim vs this run</h2>
{_table(["quantity", "paper", "this run"], claim_rows)}
{verdict}
<h2>Interchange runs</h2>
{_robust_html(results)}
{_table(["run"] + [h for _, h, _, _ in RUN_COLUMNS], run_rows)}
<h2>Certificates (numpy re-check of the LMIs, independent of the solver)</h2>
{_table(["design"] + [h for _, h, _ in SYN_COLUMNS], syn_rows)}
<h2>Robust invariance: certified bounds vs simulated peaks</h2>
{_table(["design", "bound |e_yL| [m]", "sim max |e_yL| [m]", "bound |e_y| [m]", "sim max |e_y| [m]", "bound |e_y| for this run [m]", "bound / sim", "run inside the set", "peaks within bounds", "bounds certified"], inv_rows) if inv_rows else "<p>not computed</p>"}
<h2>Figures</h2>
{figs}
{_campaign_html(campaign)}
{_suite_html(base, suite_dir)}
<h2>Rerun</h2>
<p>Every stage's artefact is in this folder: <code>theta.npz</code> (collection),
<code>reduction.json</code>, <code>controllers/*.json</code>, <code>runs/*.parquet</code>,
<code>results.json</code>, <code>reproduce.log</code>. Rerun one stage, e.g.
<code>lpvlane simulate controllers/lpv_reduced.json --road interchange</code>.</p>
<h2>Settings</h2><details><summary>every value used, defaults included (the synthesis
values are those of the designs)</summary><pre>{settings}</pre></details>
<h2>Versions</h2><pre>{vers}</pre>
</body></html>
"""
    path = out / "report.html"
    atomic_write_text(path, page)
    return path
