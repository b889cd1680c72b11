"""Yaw-rate gain shaping of ``lpv-reduced-robust`` under its latency target (issue #10).

Why (docs/synthesis.md section 21): the guaranteed-cost LMIs see the 4-state model, in which the
yaw rate is a clean state with an exact reference. In the loop the yaw-rate channel compares the
IMU's yaw rate with the reference ``V kappa_p`` of the camera's PREVIEWED curvature, so its gain
also multiplies the curvature estimate's error and the preview's lead on every transition; on the
design manoeuvres of :mod:`lpvlane.experiments.preview` (which are not suite scenarios) every
robust design drives its arcs, S-bends and lane changes with a smaller RMS e_y when that gain is
smaller (BMW lpv-reduced-robust, all vertices x 1 / 0.7 / 0.5 / 0.3: geo-mean 1.59 / 1.45 /
1.38 / 1.34 mm). What the yaw-rate gain buys is latency robustness at the high-speed vertices:
with less of it the latency-compensated loop of :mod:`lpvlane.synthesis.ffloop` loses its
margin there first (BMW 160 km/h vertex: 170 ms at x 1, 120 ms at x 0.7, unstable at x 0.5).

So the shaping reduces the yaw-rate gain of each eta vertex by the factor ``c_p`` in
``[scale_min, 1]`` (grid ``step``), as far as that vertex keeps the design's compensated latency
target (:func:`lpvlane.synthesis.design.meets_compensated_target`, every scale from 1 down to
``c_p`` must meet it), and then certifies the shaped gains anew: ONE new P, tau over the design's
product set (same alpha, gamma, stiffness set, gain bound and initial set;
:func:`lpvlane.synthesis.share_floor.common_certificate`) and the numpy re-check. If the
certificate fails, the reductions are halved (``c_p -> 1 - (1 - c_p) / 2``, twice) before the
unshaped solve is kept (a halved factor is re-checked against the target; a vertex whose halved
factor misses it keeps its gain). Vertices that miss the target at ``c_p = 1`` keep their gains:
the rule only spends margin the vertex has. ``lti-robust`` is not shaped; applied offline to it,
the rule admits no reduction (one gain; its 160 km/h vertex has 130 ms at ``c = 1``).
"""

from __future__ import annotations

import time

import numpy as np

#: Index of the yaw-rate state in x = [e_yL, de_y, e_psi, yaw_rate] (conventions.STATE_ORDER).
YAW_RATE_INDEX = 3


def vertex_scales(A: np.ndarray, B: np.ndarray, E: np.ndarray, gains: np.ndarray, settings,
                  meets_target) -> list[float]:
    """Per eta vertex the smallest yaw-rate gain factor of the grid ``1, 1 - step, ...,
    settings.robust_yaw_gain_scale_min`` down to which every factor keeps
    ``meets_target(A_p, B_p, E_p, K_p, settings)`` (1.0 when the vertex misses it unscaled)."""
    s = settings
    k0 = np.asarray(gains, float).reshape(-1, 4)
    out = []
    grid = factor_grid(s.robust_yaw_gain_scale_min, s.robust_yaw_gain_scale_step)
    for p in range(k0.shape[0]):
        best = 1.0
        for c in grid:
            k = k0[p:p + 1].copy()
            k[0, YAW_RATE_INDEX] *= c
            if not meets_target(A[p:p + 1], B[p:p + 1], E[p:p + 1], k, s):
                break
            best = c
        out.append(float(best))
    return out


def factor_grid(scale_min: float, step: float) -> list[float]:
    """``1, 1 - step, ...`` while above ``scale_min``, then ``scale_min`` (always starts at 1)."""
    grid = [1.0]
    while grid[-1] - step > scale_min + 1e-9:
        grid.append(round(grid[-1] - step, 9))
    if scale_min < 1.0:
        grid.append(float(scale_min))
    return grid


def scaled_gains(gains: np.ndarray, scales) -> np.ndarray:
    """``gains`` (P, 1, 4) with the yaw-rate column of vertex p times ``scales[p]``."""
    g = np.array(gains, float).reshape(-1, 1, 4)
    g[:, 0, YAW_RATE_INDEX] *= np.asarray(scales, float)
    return g


def shape_yaw_gains(res: dict, sps, lpv, settings, meets_target) -> tuple[dict, dict]:
    """The solve ``res`` of the product set ``sps`` with its yaw-rate gains shaped (module
    docstring) and ONE new P, tau for them, and the ``yaw_gain_shaping`` record; ``res``
    unchanged (record ``applied = False`` with the reason) when nothing can be reduced or no
    certificate is found."""
    from lpvlane.synthesis.certificate import check_constraints
    from lpvlane.synthesis.residual import certify_product
    from lpvlane.synthesis.share_floor import common_certificate

    s = settings
    t0 = time.perf_counter()
    rec: dict = {"scale_min": float(s.robust_yaw_gain_scale_min),
                 "scale_step": float(s.robust_yaw_gain_scale_step),
                 "target_s": float(s.compensated_target_s),
                 "assumed_latency_s": float(s.compensated_latency_s), "applied": False,
                 "basis": "docs/synthesis.md section 21 (lpvlane.synthesis.yaw_shaping)"}
    if s.robust_yaw_gain_scale_min >= 1.0:
        rec["status"] = "off (robust_yaw_gain_scale_min = 1)"
        return res, rec
    a_eta, b_eta, e_eta = lpv.evaluate(sps.eta_vertices_theta)
    wanted = vertex_scales(a_eta, b_eta, e_eta, res["gains"], s, meets_target)
    rec["vertex_scales_target"] = wanted
    if all(c >= 1.0 for c in wanted):
        rec["status"] = "no vertex keeps the latency target with a smaller yaw-rate gain"
        rec["wall_s"] = time.perf_counter() - t0
        return res, rec
    a_p, b_p, _ = lpv.evaluate(sps.vertices_theta)
    d = np.asarray(s.state_scale)
    k0 = np.asarray(res["gains"], float).reshape(-1, 4)
    for attempt in range(3):
        scales = [round(1.0 - (1.0 - c) / 2 ** attempt, 9) for c in wanted]
        for p, c in enumerate(scales):
            # a halved factor lies off the grid: it must meet the target itself, else the
            # vertex keeps its gain
            if attempt and c < 1.0 and not meets_target(
                    a_eta[p:p + 1], b_eta[p:p + 1], e_eta[p:p + 1],
                    scaled_gains(k0[p:p + 1], [c]).reshape(1, 4), s):
                scales[p] = 1.0
        if all(c >= 1.0 for c in scales):
            continue
        g = scaled_gains(k0, scales)
        cert = common_certificate(a_p, b_p, [g], alpha=s.alpha, gamma=res["gamma"],
                                  state_scale=d, gain_bound_rad=s.gain_bound_rad,
                                  gain_index=sps.gain_index, pairs=sps.pairs,
                                  margin=s.certificate_margin, settings=s)
        if cert is None:
            continue
        p_new, tau_new, _ = cert
        rep = certify_product(sps, a_p, b_p, g, p_new, tau_new, s.alpha, res["gamma"],
                              state_scale=d, margin=s.certificate_margin, min_eig_p=s.min_eig_p)
        nums, why = check_constraints(p_new, g, d, s.gain_bound_rad)
        if not rep.certified or why:
            continue
        rec.update(applied=True, vertex_scales=[float(c) for c in scales], attempts=attempt + 1,
                   solve_records="alpha_max, objective_value and the solve timings of the "
                                 "design describe the guaranteed-cost solve before shaping",
                   yaw_rate_gains_before=k0[:, YAW_RATE_INDEX].tolist(),
                   wall_s=time.perf_counter() - t0)
        return dict(res, gains=g, P=p_new, tau=float(tau_new), report=rep,
                    constraints=nums), rec
    rec["status"] = ("no common certificate for the shaped gains (also with the reductions "
                     "halved twice); the guaranteed-cost gains are kept")
    rec["wall_s"] = time.perf_counter() - t0
    return res, rec
