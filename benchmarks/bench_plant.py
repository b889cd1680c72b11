"""Wall time of a 90 s drive at 1 kHz with a 100 Hz ZOH controller, vs CommonRoad MB.

Usage: ``python benchmarks/bench_plant.py [--json] [--peer-seconds S]``. Writes nothing but
stdout. The manoeuvre: 90 s at ~80 km/h with a 0.2 Hz steering sine (0.01 rad road-wheel)
and a P speed hold; MB gets the same inputs (steering rate, acceleration) and is integrated
with LSODA per control step. lpvlane is timed (a) through the fully compiled open-loop path
(inputs precomputed at 100 Hz) and (b) stepped from Python at 100 Hz (``VehiclePlant.step``,
what a Python closed loop pays). Each lpvlane figure is the best of 3 after a warm-up run.
The tyre alone is timed too: ns per combined-slip evaluation, scalar reference
(``forces_combined_side``) vs the vectorised four-tyre kernel the plant uses
(``forces_combined4``), on the matched tyre with varying slips.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time

import numpy as np

from lpvlane.plant import VehiclePlant
from lpvlane.plant.model import tyre_lanes
from lpvlane.plant.commonroad_peer import matched_models, run_peer

DURATION_S, CONTROL_DT_S, SPEED_MPS = 90.0, 0.01, 80 / 3.6


def tyre_ns_per_evaluation(c: np.ndarray, n: int = 20000, reps: int = 10,
                           lanes: int = 4) -> tuple[float, float]:
    """(scalar, four-tyre kernel over ``lanes`` lanes) CPU ns per tyre evaluation, best of 3."""
    import numba

    from lpvlane.vehicle.tyre import forces_combined4, forces_combined_side

    @numba.njit
    def scalar(c, fz, al, ka, reps):  # pragma: no cover - compiled
        s = 0.0
        for _ in range(reps):
            for k in range(fz.shape[0]):
                for i in range(4):
                    fx, fy = forces_combined_side(c, fz[k, i], al[k, i], ka[k, i],
                                                  1.0 - 2.0 * (i & 1))
                    s += fx + fy
        return s

    @numba.njit
    def four(c, fz, al, ka, reps):  # pragma: no cover - compiled
        s = 0.0
        nl = fz.shape[1]
        fx = np.empty(nl)
        fy = np.empty(nl)
        for _ in range(reps):
            for k in range(fz.shape[0]):
                forces_combined4(c, fz[k], al[k], ka[k], fx, fy)
                s += fx[0] + fx[1] + fx[2] + fx[3] + fy[0] + fy[1] + fy[2] + fy[3]
        return s

    rng = np.random.default_rng(0)
    fz = rng.uniform(2000.0, 6000.0, (n, lanes))
    al = rng.normal(0.0, 0.05, (n, lanes))
    ka = rng.normal(0.0, 0.02, (n, lanes))
    out = []
    for fn in (scalar, four):
        fn(c, fz[:, :4].copy(), al[:, :4].copy(), ka[:, :4].copy(), 1)
        best = math.inf
        for _ in range(3):
            t0 = time.process_time()
            fn(c, fz, al, ka, reps)
            best = min(best, time.process_time() - t0)
        # per REAL tyre: the kernel evaluates `lanes` tyres, of which the plant uses 4
        out.append(best / (reps * n * 4) * 1e9)
    out[1] *= 4.0 / lanes  # ns per evaluated lane
    return out[0], out[1]


#: Operations per lane of one ``forces_combined4`` evaluation (counted in vehicle/tyre.py):
#: 6 Magic-Formula angles atan(Bx - E(Bx - atan Bx)) = 12 atan, + atan in S_Vyk; sin/cos:
#: F_x0, F_y0, S_Vyk and the four weight cosines; 3 sqrt (cos(atan u)); 5 further divisions
#: (B_x, B_y, K_y's 2z/(1+z^2), the two weight quotients). atan holds 2 divisions itself.
TYRE_OPS = {"atan": 13, "sin_cos": 7, "sqrt": 3, "div": 5}


def op_ns_per_lane(lanes: int = 8, n: int = 200_000) -> dict[str, float]:
    """CPU ns per lane of the tyre kernel's building blocks, in the kernel's own setting.

    Each op runs as a dependent chain in every lane (x <- f(x) ...), ``lanes`` lanes side by
    side in one vectorised loop, exactly the shape of one ``forces_combined4`` call: the
    vector width is the plant's lane count and the chains inside a tyre are dependent.
    Best of 3 process-CPU timings; the loop's own adds are included.
    """
    import numba

    from lpvlane.vehicle.tyre import _FAST, _atan_fast, _sin_fast

    @numba.njit(fastmath=_FAST, error_model="numpy")
    def chain(kind, x, n):  # pragma: no cover - compiled
        m = x.shape[0]
        for _ in range(n):
            for i in range(m):
                v = x[i]
                if kind == 0:
                    v = _atan_fast(v) + 0.5
                elif kind == 1:
                    v = _sin_fast(v) + 0.5
                elif kind == 2:
                    v = math.sqrt(v) + 0.5
                elif kind == 3:
                    v = 1.5 / (v + 0.5)
                else:
                    v = v * 0.999 + 0.25
                x[i] = v
        return x

    out = {}
    for kind, name in enumerate(("atan", "sin_cos", "sqrt", "div", "fma")):
        x = np.linspace(0.3, 0.9, lanes)
        chain(kind, x.copy(), 10)
        best = math.inf
        for _ in range(3):
            t0 = time.process_time()
            chain(kind, x.copy(), n)
            best = min(best, time.process_time() - t0)
        out[name] = best / (n * lanes) * 1e9
    return out


def roofline(ns_lane_kernel: float, lanes: int, cpu_drive_s: float, dt_s: float) -> dict:
    """Lower bound of one 90 s drive from the measured op costs vs the measured drive.

    One RHS = one ``forces_combined4`` call over ``lanes`` lanes; RK4 = 4 RHS per step.
    """
    ops = op_ns_per_lane(lanes)          # the kernel's shape: dependent, `lanes` wide
    tput = op_ns_per_lane(64, 50_000)    # 64 independent lanes: throughput, no latency
    chain_lane = sum(TYRE_OPS[k] * ops[k] for k in TYRE_OPS)
    tput_lane = sum(TYRE_OPS[k] * tput[k] for k in TYRE_OPS)
    rhs_calls = 4 * round(DURATION_S / dt_s)
    return {"op_ns_per_lane": ops, "op_ns_per_lane_throughput": tput,
            "tyre_ops_per_lane": TYRE_OPS,
            "tyre_no_overlap_ns_per_lane": chain_lane, "tyre_throughput_ns_per_lane": tput_lane,
            "tyre_measured_ns_per_lane": ns_lane_kernel,
            "rhs_calls_per_drive": rhs_calls,
            # every evaluated lane costs at least its ops at full throughput
            "drive_lower_bound_tyres_s": rhs_calls * lanes * tput_lane * 1e-9,
            "drive_no_overlap_tyres_s": rhs_calls * lanes * chain_lane * 1e-9,
            "drive_measured_tyre_share_s": rhs_calls * lanes * ns_lane_kernel * 1e-9,
            "drive_measured_cpu_s": cpu_drive_s}


def inputs(n: int) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n + 1) * CONTROL_DT_S
    angle = 0.01 * np.sin(2 * math.pi * 0.2 * t)
    return angle, np.diff(angle) / CONTROL_DT_S


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--peer-seconds", type=float, default=DURATION_S,
                    help="simulated seconds for MB (its wall time is scaled to 90 s)")
    args = ap.parse_args()
    veh, tyre, settings, p = matched_models()
    n = int(DURATION_S / CONTROL_DT_S)
    angle, rate = inputs(n)
    fx = np.zeros(n)

    # (a) compiled path, steering rate input as for the peer
    pl = VehiclePlant(veh, tyre, settings)
    times, cpu = [], []
    for _ in range(6):
        pl.reset(speed_mps=SPEED_MPS)
        t0, c0 = time.perf_counter(), time.process_time()
        res = pl.simulate((rate, fx), DURATION_S, CONTROL_DT_S)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    t_compiled = min(times[1:])
    cpu_compiled = min(cpu[1:])

    # (b) Python-stepped 100 Hz loop with a P speed hold (angle input through the actuator)
    pl2 = VehiclePlant(veh, tyre, settings.replace(steer_input="angle", log=False))
    times = []
    for _ in range(3):
        ro = pl2.reset(speed_mps=SPEED_MPS)
        t0 = time.perf_counter()
        for k in range(n):
            ro = pl2.step(angle[k], veh.mass_kg * (SPEED_MPS - ro.vx_mps), CONTROL_DT_S)
        times.append(time.perf_counter() - t0)
    t_stepped = min(times)

    n_peer = int(args.peer_seconds / CONTROL_DT_S)
    peer = run_peer(p, SPEED_MPS, rate[:n_peer], np.zeros(n_peer), CONTROL_DT_S)
    t_peer = peer.wall_s * DURATION_S / args.peer_seconds
    err = float(np.max(np.abs(res["yaw_rate_radps"][: n_peer + 1]
                              - peer.result["yaw_rate_radps"])))
    ns_scalar, ns_four = tyre_ns_per_evaluation(tyre.as_array())
    _, ns_eight = tyre_ns_per_evaluation(tyre.as_array(), lanes=8)
    lanes = tyre_lanes()
    figures = {
        "duration_s": DURATION_S, "dt_s": settings.dt_s, "control_dt_s": CONTROL_DT_S,
        "integrator": settings.integrator, "lpvlane_compiled_wall_s": t_compiled,
        "lpvlane_compiled_cpu_s": cpu_compiled, "tyre_lanes": lanes,
        "tyre_eight_lane_kernel_ns_per_lane": ns_eight,
        "lpvlane_stepped_wall_s": t_stepped, "commonroad_mb_wall_s": t_peer,
        "commonroad_mb_rhs_calls": peer.rhs_calls,
        "commonroad_mb_simulated_s": args.peer_seconds,
        "realtime_factor_compiled": DURATION_S / t_compiled,
        "ratio_vs_mb_compiled": t_peer / t_compiled, "ratio_vs_mb_stepped": t_peer / t_stepped,
        "max_yaw_rate_difference_radps": err, "tyre_scalar_ns": ns_scalar,
        "tyre_four_kernel_ns": ns_four, "machine": platform.processor() or platform.machine(),
    }
    rl = roofline(ns_eight if lanes == 8 else ns_four, lanes, cpu_compiled, settings.dt_s)
    figures["roofline"] = rl
    if args.json:
        print(json.dumps(figures, indent=2))
        return
    print(f"90 s drive, RK4 at {1 / settings.dt_s:.0f} Hz, controller at {1 / CONTROL_DT_S:.0f} Hz")
    for label, wall in (("compiled loop", t_compiled), ("stepped (py) ", t_stepped)):
        print(f"  lpvlane {label} : {wall:8.3f} s wall  ({DURATION_S / wall:6.0f}x real time)")
    print(f"  lpvlane compiled loop : {cpu_compiled:8.3f} s CPU   "
          f"({DURATION_S / cpu_compiled:6.0f}x real time on one core; tyre lanes {lanes})")
    print(f"  CommonRoad MB (LSODA) : {t_peer:8.3f} s wall  ({peer.rhs_calls} rhs calls"
          f" for {args.peer_seconds:g} s)")
    print(f"  ratio MB / lpvlane    : {t_peer / t_compiled:8.1f}x compiled, "
          f"{t_peer / t_stepped:.1f}x stepped")
    print(f"  max |yaw rate difference| on the manoeuvre: {err:.2e} rad/s")
    print(f"  tyre (combined slip)  : {ns_scalar:6.1f} ns scalar, {ns_four:6.1f} ns per tyre in "
          f"the kernel over 4 lanes, {ns_eight:6.1f} ns per lane over 8 lanes (CPU time)")
    for key, label in (("op_ns_per_lane", f"dependent chains, {lanes} lanes"),
                       ("op_ns_per_lane_throughput", "throughput, 64 lanes")):
        print(f"  op cost ns per lane ({label}): "
              + ", ".join(f"{k} {v:.2f}" for k, v in rl[key].items()))
    print(f"    tyre ops per lane {TYRE_OPS}: {rl['tyre_throughput_ns_per_lane']:.1f} ns at "
          f"throughput, {rl['tyre_no_overlap_ns_per_lane']:.1f} ns as chains without overlap, "
          f"measured {rl['tyre_measured_ns_per_lane']:.1f} ns")
    print(f"    {rl['rhs_calls_per_drive']} RHS calls x {lanes} lanes per drive: tyres >= "
          f"{rl['drive_lower_bound_tyres_s']:.3f} s (throughput bound), "
          f"{rl['drive_no_overlap_tyres_s']:.3f} s without overlap, measured tyre share "
          f"{rl['drive_measured_tyre_share_s']:.3f} s, whole drive {cpu_compiled:.3f} s CPU "
          f"(target 0.1 s)")


if __name__ == "__main__":
    main()
