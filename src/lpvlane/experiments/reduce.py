"""``lpvlane reduce``: PCA reduction of collected theta data and polytope construction.

Reads theta.npz (written by ``lpvlane collect``: arrays ``theta`` (N, l), ``t_s``, ``run_id``,
``meta``), runs :func:`lpvlane.lpv.build_reduction`, prints a summary and writes
reduction.json (and optionally the three figures).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lpvlane.errors import ParameterError
from lpvlane.lpv.io import write_json_atomic, write_reduction
from lpvlane.lpv.reduction import Reduction, build_reduction


@dataclass
class ReduceResult:
    """What :func:`run_reduce` returns: the reduction, its JSON summary, text and figures."""

    reduction: Reduction
    summary: dict
    text: str
    figures: list[Path] = field(default_factory=list)


def load_theta_npz(path: str | Path) -> tuple[np.ndarray, np.ndarray | None, dict]:
    """(theta (N, l), t_s or None, meta dict) from a theta.npz file.

    One reader for every stage (:func:`lpvlane.lpv.io.read_theta_npz`): a truncated archive,
    pickled arrays, wrong shapes or non-finite samples give one line naming the file.
    """
    from lpvlane.lpv.io import read_theta_npz

    return read_theta_npz(path)


def summary_text(s: dict) -> str:
    """Human-readable summary of a reduction.json mapping."""
    names = s["theta_names"]
    lines = [f"PCA reduction of {s['n_samples']} samples, l = {s['l']} -> m = {s['m']} "
             f"({s['normalization']['method']} normalisation)", "", "  m   sigma_m      v_m"]
    for i, (sv, v) in enumerate(zip(s["singular_values"], s["v_m"])):
        mark = "  <- chosen" if i + 1 == s["m"] else ""
        lines.append(f"  {i + 1}  {sv:9.4g}  {v:8.5f}{mark}")
    from lpvlane.conventions import THETA_UNITS

    lines += ["", "  reconstruction error    max_abs        rms   max_rel  unit"]
    err = s["reconstruction_error"]
    for i, nm in enumerate(names):
        unit = THETA_UNITS[i] if i < len(THETA_UNITS) and len(names) == len(THETA_UNITS) else ""
        lines.append(f"  {nm:>20s}  {err['max_abs'][i]:9.4g}  {err['rms'][i]:9.4g}  "
                     f"{100 * err['max_rel'][i]:6.2f} %  {unit}")
    c = s["candidates"]
    full_nd = "n/a" if c["full_nondegenerate"] is None else c["full_nondegenerate"]
    full_ct = "n/a" if c["full_containing"] is None else c["full_containing"]
    lines += ["", "  corner-simplex candidates (the paper's construction)",
              f"    reduced: C(2^{s['m']}, {s['m'] + 1}) = {c['reduced_total']}, "
              f"non-degenerate {c['reduced_nondegenerate']}, containing all samples "
              f"{c['reduced_containing']}, best outside fraction "
              + (f"{100 * c['reduced_best_outside_fraction']:.1f} %"
                 if isinstance(c.get("reduced_best_outside_fraction"), (int, float))
                 else str(c.get("reduced_best_outside_fraction"))),
              f"    full:    C(2^{s['l']}, {s['l'] + 1}) = {c['full_total']}, "
              f"non-degenerate {full_nd}, containing all samples {full_ct}",
              "", "  polytope          vertices     volume   / box   samples outside"]
    for kind, e in s["polytope_comparison"].items():
        mark = "  <- used" if kind == s["polytope"]["type"] else ""
        lines.append(f"  {kind:<16s} {e['n_vertices']:9d}  {e['volume']:9.4g}  "
                     f"{e['volume_ratio_to_box']:6.3f}   {e['samples_outside']:8d}{mark}")
    if s.get("hull_volume") is not None:
        lines.append(f"  convex hull of H (lower bound)  {s['hull_volume']:9.4g}  "
                     f"{s['hull_volume'] / s['polytope']['box_volume']:6.3f}")
    return "\n".join(lines)


def run_reduce(theta_npz_path: str | Path, out_json_path: str | Path | None = None, m: int = 3,
               v_threshold: float | None = None, polytope: str = "tight-simplex",
               normalization: str = "minmax", figures: str | Path | None = None,
               full_candidates: bool = True) -> ReduceResult:
    """Library form of ``lpvlane reduce`` (used by ``reproduce``).

    Writes reduction.json to ``out_json_path`` (if given) and the figures into ``figures``.
    """
    theta, _t_s, meta = load_theta_npz(theta_npz_path)
    red = build_reduction(theta, m=m, v_threshold=v_threshold, normalization=normalization,
                          polytope=polytope, data_file=str(theta_npz_path),
                          full_candidates=full_candidates)
    red.summary["data_meta"] = meta
    figs: list[Path] = []
    if figures is not None:
        from lpvlane.lpv.figures import reduction_figures

        figs = reduction_figures(red, theta, figures)
        red.summary["figures"] = [str(f) for f in figs]
    if out_json_path is not None:
        write_reduction(out_json_path, red)
    return ReduceResult(red, red.summary, summary_text(red.summary), figs)


def warm_kernels(m: int = 3, polytope: str = "tight-simplex",
                 normalization: str = "minmax", full_candidates: bool = True) -> None:
    """Compile (or load from numba's cache) the kernels :func:`run_reduce` uses.

    Runs :func:`build_reduction` on 400 synthetic physical samples (speed 15-35 m/s, axle
    stiffness 80-120 kN/rad; nothing is kept or written): the same kernels with the same
    argument types as for collected data. A first run (empty numba cache) calls it while the
    closed-loop kernel compiles for the collection, so the reduce stage only loads the cache.
    """
    rng = np.random.default_rng(0)
    v = rng.uniform(15.0, 35.0, 400)
    cf, cr = rng.uniform(8e4, 1.2e5, (2, 400))
    build_reduction(np.column_stack([v, cf, cf / v, cr, cr / v]), m=m,
                    normalization=normalization, polytope=polytope,
                    full_candidates=full_candidates)


def choose_m_by_certificate(theta: np.ndarray, polytope: str = "tight-simplex",
                            normalization: str = "minmax", settings=None,
                            vehicle: str = "bmw_320i", data_file: str | None = None,
                            m_values: tuple[int, ...] | None = None) -> dict:
    """``--m auto``: the smallest m whose residual-aware design is feasible.

    For every m (default 1..l) the reduction is built and the reduced design is synthesised
    over its residual product set (:func:`lpvlane.synthesis.residual.design_robust`, the
    requested decay rate ``settings.alpha``, gain bound and objective). The table row of m:
    eta vertices, product vertices, LMIs, compile + solve time, alpha_max, the certified gain
    (``sqrt(K_p P^-1 K_p')``, at most the gain bound), the certified coverage of the data, or
    the reason it is infeasible. Returns ``{"table", "chosen_m", "criterion", "settings"}``.
    """
    import time

    from lpvlane.errors import CertificateError, InfeasibleError, SolverFailure
    from lpvlane.synthesis import SynthesisSettings
    from lpvlane.synthesis.residual import attach_certificates, design_robust
    from lpvlane.vehicle import lane_keeping_lpv, load_vehicle

    s = settings or SynthesisSettings()
    lpv = lane_keeping_lpv(load_vehicle(vehicle))
    l = theta.shape[1]
    rows, chosen = [], None
    for m in (m_values or tuple(range(1, l + 1))):
        t0 = time.perf_counter()
        row: dict = {"m": m}
        try:
            red = build_reduction(theta, m=m, normalization=normalization, polytope=polytope,
                                  data_file=data_file, full_candidates=False)
            row["eta_vertices"] = int(red.vertices_eta.shape[0])
            row["v_m"] = float(red.summary["v_m"][m - 1])
            d = design_robust(red.summary, lpv, s, theta)
            attach_certificates(d, red.summary, lpv, theta)
            ps = d.extra["product_set"]
            row.update(feasible=bool(d.certified), product_vertices=ps.n_vertices,
                       lmis=ps.lmi_count, compile_s=d.compile_s, solve_s=d.solve_s,
                       alpha_max=d.alpha_max,
                       certified_gain_rad=d.extra["constraints"]["gain_bound_achieved_rad"],
                       coverage_collected=d.extra.get("coverage_collected"))
        except (InfeasibleError, CertificateError, SolverFailure, ParameterError) as exc:
            row.update(feasible=False, reason=str(exc).splitlines()[0][:200])
        row["wall_s"] = time.perf_counter() - t0
        rows.append(row)
        if row["feasible"] and chosen is None:
            chosen = m
    return {"table": rows, "chosen_m": chosen,
            "criterion": f"smallest m whose residual-aware design (product set, eta-scheduled "
                         f"gains) is certified at alpha = {s.alpha:g} 1/s with gain bound "
                         f"{s.gain_bound_rad} rad, objective {s.objective}",
            "settings": s.to_dict()}


def m_table_text(sel: dict) -> str:
    """The ``--m auto`` table as text."""
    lines = ["", "  choice of m by certificate (" + sel["criterion"] + ")",
             "  m  eta-vert  prod-vert  LMIs  solve[s]  alpha_max  gain[rad]  coverage",]
    for r in sel["table"]:
        if r.get("feasible"):
            lines.append(f"  {r['m']}  {r['eta_vertices']:8d}  {r['product_vertices']:9d}  "
                         f"{r['lmis']:4d}  {r['solve_s']:8.3f}  {r['alpha_max'] or 0:9.3g}  "
                         f"{r['certified_gain_rad']:9.3g}  {100 * r['coverage_collected']:6.1f} %")
        else:
            lines.append(f"  {r['m']}  infeasible: {r.get('reason', '')}")
    lines.append(f"  chosen m = {sel['chosen_m']}")
    return "\n".join(lines)


def cli_reduce(args: argparse.Namespace) -> int:
    """Handler of ``lpvlane reduce`` (see :mod:`lpvlane.cli`)."""
    if str(args.m) == "auto":
        theta, _t_s, _meta = load_theta_npz(args.theta)
        sel = choose_m_by_certificate(theta, args.polytope, args.normalization,
                                      data_file=str(args.theta))
        if sel["chosen_m"] is None:
            print(m_table_text(sel))
            raise ParameterError("--m auto", "no m", "an m whose residual-aware design is "
                                 "feasible (relax alpha or the gain bound)")
        res = run_reduce(args.theta, None, m=sel["chosen_m"], polytope=args.polytope,
                         normalization=args.normalization, figures=args.figures)
        res.summary["m_selection"] = sel
        write_reduction(args.out, res.summary)
        write_json_atomic(Path(args.out).with_name(Path(args.out).stem + "_m_auto.json"), sel)
        print(res.text)
        print(m_table_text(sel))
        print(f"\nwrote {args.out} (m = {sel['chosen_m']})")
        return 0
    res = run_reduce(args.theta, args.out, m=args.m, v_threshold=args.v_threshold,
                     polytope=args.polytope, normalization=args.normalization,
                     figures=args.figures)
    print(res.text)
    print(f"\nwrote {args.out}" + (f" and {len(res.figures)} figures to {args.figures}"
                                  if res.figures else ""))
    return 0
