"""Benchmark of the LMI synthesis: build, CVXPY compile and solver time per vertex count.

Vertex sets (synthetic data as in tests/synthesis, default SynthesisSettings, Clarabel):
1 (lti), m+1 = 4 (enclosing simplex of the reduced eta box), 2^m = 8 (reduced box) and
2^5 = 32 (lpv-full box of theta). "build" is lpvlane's coefficient assembly, "compile" CVXPY's
canonicalisation on the first solve, "solve" the solver's own time; "resolve" is a second solve
with a changed alpha (cp.Parameter: no re-compilation). "LMIs" counts the vertex set's pair
conditions, "solved" those handed to the solver (vertices with identical (A, B) share a gain,
``lmi.build_problem``: the 32-vertex box has 16 distinct models, 136 LMIs).

Run: ``python benchmarks/bench_synthesis.py [REPRODUCE_DIR]``. With the output folder of
``lpvlane reproduce`` the vertex sets are the real ones (tight simplex, reduced eta box and
full theta box of the collected data); without it, synthetic data as in the tests.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "synthesis"))
from synthesis_data import make_reduction, make_theta  # noqa: E402

from lpvlane.lpv.polytope import Box  # noqa: E402
from lpvlane.synthesis import (SynthesisSettings, build_problem,  # noqa: E402
                               lti_point, scale_models, vertex_models)
from lpvlane.vehicle import lane_keeping_lpv, load_vehicle  # noqa: E402


def measure(lpv, vt, s, repeats: int = 3) -> dict:
    a, b, e = vertex_models(lpv, vt)
    As, Bs, Es = scale_models(a, b, e, s.state_scale)
    best = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        prob = build_problem(As, Bs, Es, s)
        build = time.perf_counter() - t0
        out = prob.solve(s.alpha, s.gamma, s)
        t1 = time.perf_counter()
        prob.solve(0.9 * s.alpha, s.gamma, s)
        resolve = time.perf_counter() - t1
        row = {"vertices": len(vt), "lmis": prob.lmi_count, "solved": prob.lmi_solved,
               "build_s": build,
               "compile_s": out.compile_s, "solve_s": out.solve_s, "resolve_s": resolve,
               "status": out.status}
        row["total_s"] = build + out.compile_s + out.solve_s
        if best is None or row["total_s"] < best["total_s"]:
            best = row
    return best


def main() -> int:
    warnings.simplefilter("ignore")
    lpv = lane_keeping_lpv(load_vehicle("bmw_320i"))
    s = SynthesisSettings()
    if len(sys.argv) > 1:
        import json

        src = Path(sys.argv[1])
        red = json.loads((src / "reduction.json").read_text())
        with np.load(src / "theta.npz") as z:
            th = z["theta"]
        off, sc = np.array(red["normalization"]["offset"]), np.array(red["normalization"]["scale"])
        us = np.array(red["U_s"])
        eta_box = Box(red["eta_box"]["lower"], red["eta_box"]["upper"]).vertices
        print(f"vertex sets from {src} (collected data, {len(th)} samples)")
        sets = {
            "1 (lti)": lti_point(red, th)[None],
            "m+1 = 4 (simplex)": np.array(red["polytope"]["vertices_theta"]),
            "2^m = 8 (reduced box)": off + (eta_box @ us.T) * sc,
            "2^5 = 32 (full box)": Box(red["theta_box"]["lower"], red["theta_box"]["upper"]).vertices,
        }
    else:
        th = make_theta()
        box = make_reduction(th, polytope="box")
        simp = make_reduction(th, polytope="simplex")
        print("vertex sets from synthetic data (pass a reproduce folder for the real ones)")
        sets = {
            "1 (lti)": lti_point(box, th)[None],
            "m+1 = 4 (simplex)": np.array(simp["polytope"]["vertices_theta"]),
            "2^m = 8 (reduced box)": np.array(box["polytope"]["vertices_theta"]),
            "2^5 = 32 (full box)": Box(box["theta_box"]["lower"],
                                       box["theta_box"]["upper"]).vertices,
        }
    rows = {}
    print(f"{'vertex set':24s} {'LMIs':>5s} {'solved':>6s} {'build':>7s} {'compile':>8s} "
          f"{'solve':>7s} {'total':>7s} {'resolve':>8s}  status")
    for name, vt in sets.items():
        r = measure(lpv, vt, s, repeats=1 if len(vt) > 10 else 3)
        rows[name] = r
        print(f"{name:24s} {r['lmis']:5d} {r['solved']:6d} {r['build_s']:7.3f} {r['compile_s']:8.3f} "
              f"{r['solve_s']:7.3f} {r['total_s']:7.3f} {r['resolve_s']:8.3f}  {r['status']}")
    full = rows["2^5 = 32 (full box)"]["total_s"]
    for name in ("m+1 = 4 (simplex)", "2^m = 8 (reduced box)"):
        red = rows[name]["total_s"]
        print(f"full / {name}: {full / red:.1f}x  (reduced total {red:.3f} s, target <= 0.2 s)")
    if len(sys.argv) > 1:
        robust_kinds(lpv, red_dict=json.loads((Path(sys.argv[1]) / "reduction.json").read_text()),
                     theta=th, s=s)
    return 0


def robust_kinds(lpv, red_dict: dict, theta: np.ndarray, s: SynthesisSettings) -> None:
    """Issue #10: wall time of the robust kinds (synthesis and certificates separately).

    ``synthesis`` = design without the certificates (delay margin, L2 gain); the certificates
    are timed on the designed gains. Same run, same machine: the ratios are what counts.
    """
    from lpvlane.synthesis.design import attach_delay_margin, attach_l2_gain, design

    print("\nrobust kinds (real data)")
    print(f"{'design':20s} {'synthesis':>10s} {'delay margin':>13s} {'L2 gain':>8s}  margin / gain")
    times = {}
    for kind in ("lti-robust", "lqr-scheduled", "lpv-reduced-robust", "lpv-full-robust"):
        t0 = time.perf_counter()
        d = design(kind, red_dict, lpv, s, theta, with_alpha_max=False, with_delay_margin=False)
        t1 = time.perf_counter()
        dm = attach_delay_margin(d, lpv)
        t2 = time.perf_counter()
        lg = attach_l2_gain(d, lpv)
        t3 = time.perf_counter()
        times[kind] = t1 - t0
        cert = dm.get("certified_s")
        print(f"{kind:20s} {t1 - t0:10.3f} {t2 - t1:13.3f} {t3 - t2:8.3f}  "
              f"{cert if cert is not None else 'vertex-only'} s (vertices {dm['vertex_steps']}), "
              f"gamma {None if lg is None else round(lg['gamma'], 2)}")
    print(f"lpv-full-robust / lpv-reduced-robust synthesis: "
          f"{times['lpv-full-robust'] / times['lpv-reduced-robust']:.1f}x "
          f"(reduced {times['lpv-reduced-robust']:.3f} s, target <= 1 s)")


if __name__ == "__main__":
    sys.exit(main())
