"""Run metrics (the ``M`` of results.json) computed from a :class:`SimResult`."""

from __future__ import annotations

import numpy as np

from lpvlane.plant import SimResult


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def _max_abs(x: np.ndarray) -> float:
    return float(np.max(np.abs(x))) if x.size else float("nan")


def steady_curve_mask(t_s: np.ndarray, kappa_1pm: np.ndarray, curve_kappa_1pm: float = 1e-3,
                      settle_s: float = 3.0) -> np.ndarray:
    """Samples on a constant-curvature arc at least ``settle_s`` after the car entered it.

    A run of constant curvature is a stretch where the logged road curvature changes by no more
    than 1e-8 1/m per sample (a clothoid changes every sample).
    """
    kap = np.asarray(kappa_1pm, float)
    t = np.asarray(t_s, float)
    if kap.size == 0:
        return np.zeros(0, bool)
    new_run = np.ones(kap.size, bool)
    new_run[1:] = np.abs(np.diff(kap)) > 1e-8
    run_id = np.cumsum(new_run) - 1
    run_t0 = t[new_run][run_id]
    return (np.abs(kap) > curve_kappa_1pm) & (t - run_t0 >= settle_s)


def _rel_errors(est: np.ndarray, true: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    """(RMS, max |.|) of ``est / true - 1`` over ``mask``."""
    rel = est[mask] / true[mask] - 1.0
    return _rms(rel), _max_abs(rel)


def stiffness_metrics(res: SimResult, curve_kappa_1pm: float = 1e-3) -> dict:
    """Relative estimation error of 2C_f and 2C_r (estimate vs the plant's axle stiffness).

    Keys ``{cf,cr}_est_{rms,max}_rel`` over the run and ``{cf,cr}_est_curve_{rms,max}_rel`` where
    ``|kappa_road| > curve_kappa_1pm``; NaN for a result without estimates (an older log).
    """
    out: dict = {}
    have = "cf_est_nprad" in res.names and "cr_est_nprad" in res.names
    curve = np.abs(res["kappa_road_1pm"]) > curve_kappa_1pm
    every = np.ones_like(curve)
    for ax in ("cf", "cr"):
        for tag, mask in (("", every), ("curve_", curve)):
            if have:
                rms, mx = _rel_errors(res[f"{ax}_est_nprad"], res[f"{ax}_axle_nprad"], mask)
            else:
                rms, mx = float("nan"), float("nan")
            out[f"{ax}_est_{tag}rms_rel"] = rms
            out[f"{ax}_est_{tag}max_rel"] = mx
    return out


def run_metrics(res: SimResult, curve_kappa_1pm: float = 1e-3, controller=None) -> dict:
    """Metrics of one run.

    With ``controller`` (controller.json path or mapping) also the certified coverage
    (``coverage``, ``left_certified_set``, ``certified_set``:
    :func:`lpvlane.synthesis.certified.run_coverage`).

    The curve is where the road curvature magnitude exceeds ``curve_kappa_1pm`` (clothoids
    included); the steady curve is :func:`steady_curve_mask` (arcs, 3 s after their start).
    ``left_lane`` is True when the CG offset exceeded the free half-width
    (lane width minus vehicle width, halved), i.e. a wheel crossed the marking. The stiffness
    estimation errors are those of :func:`stiffness_metrics`.
    """
    ey = res["e_y_m"]
    curve = np.abs(res["kappa_road_1pm"]) > curve_kappa_1pm
    t = res["t_s"]
    steer = res["steer_rad"]
    steer_rate = res["steer_rate_radps"] if "steer_rate_radps" in res.names else np.gradient(steer, t)
    half_free = float(res.meta.get("lane_free_half_width_m", 0.95))
    steady = steady_curve_mask(t, res["kappa_road_1pm"], curve_kappa_1pm)
    return {
        "ey_rms_m": _rms(ey),
        "ey_max_m": _max_abs(ey),
        "ey_curve_rms_m": _rms(ey[curve]),
        "ey_curve_max_m": _max_abs(ey[curve]),
        "ey_steady_curve_max_m": _max_abs(ey[steady]),
        "ey_steady_curve_mean_m": float(np.mean(ey[steady])) if steady.any() else float("nan"),
        "eyl_max_m": _max_abs(res["e_yL_m"]),
        "epsi_rms_rad": _rms(res["e_psi_rad"]),
        "epsi_max_rad": _max_abs(res["e_psi_rad"]),
        "steer_max_rad": _max_abs(steer),
        "steer_rate_max_radps": _max_abs(steer_rate),
        "roll_max_rad": _max_abs(res["roll_rad"]),
        "ay_max_mps2": _max_abs(res["ay_mps2"]),
        "speed_min_mps": float(np.min(res["vx_mps"])),
        "speed_max_mps": float(np.max(res["vx_mps"])),
        "left_lane": bool(_max_abs(ey) > half_free),
        "samples_outside_polytope": int(res.meta.get("samples_outside_polytope", 0)),
        "steer_saturations": int(res.meta.get("steer_saturations", 0)),
        "duration_s": float(t[-1] - t[0]) if t.size else 0.0,
        "stop_reason": res.meta.get("stop_reason", ""),
        "wall_s": float(res.meta.get("wall_s", float("nan"))),
        "scheduling": str(res.meta.get("scheduling", "true")),
        "feedforward": bool(res.meta.get("feedforward", False)),
        "stiffness_updates": int(res.meta.get("stiffness_updates", 0)),
        "stiffness_fallbacks": int(res.meta.get("stiffness_fallbacks", 0)),
        "stiffness_bound_hits": int(res.meta.get("stiffness_bound_hits", 0)),
        **stiffness_metrics(res, curve_kappa_1pm),
        **(_coverage(controller, res) if controller is not None else {}),
    }


def _coverage(controller, res: SimResult) -> dict:
    from lpvlane.synthesis.certified import run_coverage  # CERT (#11): certified coverage

    return run_coverage(controller, res)
