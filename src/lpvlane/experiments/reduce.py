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

from lpvlane.lpv.io import write_reduction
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


def cli_reduce(args: argparse.Namespace) -> int:
    """Handler of ``lpvlane reduce`` (see :mod:`lpvlane.cli`)."""
    res = run_reduce(args.theta, args.out, m=args.m, v_threshold=args.v_threshold,
                     polytope=args.polytope, normalization=args.normalization,
                     figures=args.figures)
    print(res.text)
    print(f"\nwrote {args.out}" + (f" and {len(res.figures)} figures to {args.figures}"
                                  if res.figures else ""))
    return 0
