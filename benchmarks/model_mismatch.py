"""How far the controllers' single-track model is from the full-vehicle plant, per vehicle preset.

Usage::

    python benchmarks/model_mismatch.py [--vehicles bmw_320i ford_escort vw_vanagon]
        [--radius 80] [--json FILE]

Issue #10's remaining losses include the VW Vanagon on 80-90 m arcs, where a design with a
lower bandwidth wins (docs/synthesis.md section 18). This script measures the model error
behind it, independently of any controller design: each vehicle drives an arc (roll-limited
speed, the default loop) with the collection's LQR controller; the linear single-track model
of the same vehicle (``m (v_y' + V r) = F_f + F_r``, ``I_z r' = l_f F_f - l_r F_r``, linear
axle forces at the plant's OWN axle stiffness at the current wheel loads, logged as
``cf_axle_nprad`` / ``cr_axle_nprad``) is then driven open loop with the logged road-wheel
angle and speed (forward Euler at the 100 Hz log). With the stiffness exact, what is left is
the model's structure: no roll degree of freedom, no load-transfer lag, no tyre relaxation,
linear tyres. Reported per vehicle: the largest and the RMS relative yaw-rate error of the
model in the entry clothoid and in the steady arc, the side-slip difference there, and the
roll angle. Everything is measured from the runs; nothing is hard-coded.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from lpvlane.errors import LpvlaneError
from lpvlane.experiments.collect import collection_controller
from lpvlane.road.presets import arc
from lpvlane.sim import ClosedLoopSettings, simulate
from lpvlane.vehicle import load_tyre, load_vehicle


def single_track_response(res, veh) -> tuple[np.ndarray, np.ndarray]:
    """Yaw rate and lateral velocity of the linear single track driven by the run's logged
    steer and speed, with the plant's axle stiffness at the logged loads."""
    t = np.asarray(res["t_s"])
    vx = np.asarray(res["vx_mps"])
    steer = np.asarray(res["steer_rad"])
    cf = np.asarray(res["cf_axle_nprad"])
    cr = np.asarray(res["cr_axle_nprad"])
    m, iz, lf, lr = veh.mass_kg, veh.yaw_inertia_kgm2, veh.lf_m, veh.lr_m
    r = np.empty_like(t)
    vy = np.empty_like(t)
    r[0], vy[0] = float(res["yaw_rate_radps"][0]), float(res["vy_mps"][0])
    for k in range(len(t) - 1):
        dt = t[k + 1] - t[k]
        f_f = cf[k] * (steer[k] - (vy[k] + lf * r[k]) / vx[k])
        f_r = cr[k] * ((lr * r[k] - vy[k]) / vx[k])
        vy[k + 1] = vy[k] + dt * ((f_f + f_r) / m - vx[k] * r[k])
        r[k + 1] = r[k] + dt * ((lf * f_f - lr * f_r) / iz)
    return r, vy


def mismatch(vehicle: str, radius_m: float) -> dict:
    veh = load_vehicle(vehicle)
    tyre = load_tyre(veh.tyre)
    trans, approach = max(30.0, radius_m / 2.0), 100.0
    road = arc(radius_m=radius_m, angle_deg=120.0, transition_m=trans, approach_m=approach,
               exit_m=100.0)
    res = simulate(veh, tyre, road, collection_controller(veh, tyre, 50 / 3.6),
                   ClosedLoopSettings(), name=f"mismatch/{vehicle}")
    r_model, vy_model = single_track_response(res, veh)
    s = np.asarray(res["s_m"])
    r = np.asarray(res["yaw_rate_radps"])
    v = np.asarray(res["vx_mps"])
    kappa = np.abs(np.asarray(res["kappa_road_1pm"]))
    k_arc = 1.0 / radius_m
    # entry clothoid (curvature growing, 25-100 % of the arc's: the ratio is ill-conditioned
    # near zero yaw rate) and the steady part of the arc (2 s after its start, to its end)
    entry = (s >= approach) & (s <= approach + trans) & (kappa >= 0.25 * k_arc)
    arc_start = approach + trans
    arc_len = radius_m * math.radians(120.0) - trans
    steady = (s >= arc_start + 2.0 * float(np.median(v))) & (s <= arc_start + arc_len)
    for name, m in (("entry", entry), ("arc", steady)):
        if not m.any():
            raise SystemExit(f"model_mismatch: no {name} samples on the R {radius_m} m arc")
    out = {"vehicle": vehicle, "radius_m": radius_m,
           "speed_arc_mps": float(np.median(v[steady]))}
    for name, m in (("entry", entry), ("arc", steady)):
        rel = r_model[m] / r[m] - 1.0
        beta_p = np.arctan2(np.asarray(res["vy_mps"])[m], v[m])
        beta_m = np.arctan2(vy_model[m], v[m])
        out[f"{name}_yaw_rel_max"] = float(np.max(np.abs(rel)))
        out[f"{name}_yaw_rel_rms"] = float(np.sqrt(np.mean(rel ** 2)))
        out[f"{name}_yaw_rel_mean"] = float(np.mean(rel))
        out[f"{name}_slip_diff_mrad_max"] = float(1e3 * np.max(np.abs(beta_m - beta_p)))
    out["roll_max_mrad"] = float(1e3 * np.max(np.abs(np.asarray(res["roll_rad"]))))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vehicles", nargs="+", default=["bmw_320i", "ford_escort", "vw_vanagon"])
    ap.add_argument("--radius", type=float, default=80.0, help="arc radius [m], 40-1000")
    ap.add_argument("--json", default=None, help="also write the numbers to this file")
    a = ap.parse_args(argv)
    if not 40.0 <= a.radius <= 1000.0:
        print(f"model_mismatch: --radius = {a.radius} is outside [40, 1000] m", file=sys.stderr)
        return 2
    try:
        rows = [mismatch(v, a.radius) for v in a.vehicles]
    except LpvlaneError as exc:
        print(f"model_mismatch: {exc}", file=sys.stderr)
        return 2
    print(f"single-track model vs full-vehicle plant on R {a.radius:g} m (plant's own axle "
          f"stiffness; relative yaw-rate error model / plant - 1)")
    print(f"{'vehicle':14s} {'V arc':>6s} {'entry max':>10s} {'entry mean':>11s} "
          f"{'arc rms':>8s} {'slip diff entry/arc [mrad]':>27s} {'roll [mrad]':>12s}")
    for o in rows:
        print(f"{o['vehicle']:14s} {o['speed_arc_mps']:6.1f} {100 * o['entry_yaw_rel_max']:9.1f}% "
              f"{100 * o['entry_yaw_rel_mean']:+10.1f}% {100 * o['arc_yaw_rel_rms']:7.2f}% "
              f"{o['entry_slip_diff_mrad_max']:13.2f} / {o['arc_slip_diff_mrad_max']:<11.2f} "
              f"{o['roll_max_mrad']:10.1f}")
    if a.json:
        with open(a.json, "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
