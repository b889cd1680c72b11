"""Closed loop vs the plant alone, per simulated second, measured side by side in one run.

Usage: ``python benchmarks/bench_loop.py [--json] [--reproduce]``. Writes nothing but stdout
(``--reproduce`` writes into a temporary folder that is removed).

* The closed loop: the interchange with the data-collection LQR controller and the default
  ``ClosedLoopSettings`` (camera 20 Hz, estimators and controller 100 Hz, plant RK4 at 1 kHz,
  estimated scheduling, curvature feed-forward), compiled (``engine="compiled"``) and Python
  (``engine="python"``, the oracle).
* The plant alone: the same plant, the same simulated time, driven by the steering and force
  commands the closed loop logged, through the compiled open-loop path
  (``VehiclePlant.simulate`` with arrays).
Each compiled figure is the best of 5 after a warm-up run (numba compile or cache load), the
Python loop the best of 2; the ratios use the CPU time of this single-threaded process (robust
when other jobs share the cores), wall times are printed too. ``--reproduce`` also times
``lpvlane reproduce`` twice in a fresh numba cache folder: the first run compiles every kernel,
the second is warm.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time

from lpvlane.experiments.collect import collection_controller
from lpvlane.plant import VehiclePlant
from lpvlane.road.presets import interchange
from lpvlane.sim import ClosedLoopSettings
from lpvlane.sim.closed_loop import simulate
from lpvlane.vehicle import load_tyre, load_vehicle


def _best(fn, reps: int) -> tuple[float, float, object]:
    """(best wall [s], best CPU time of this process [s], last output) over ``reps`` calls."""
    wall, cpu, out = math.inf, math.inf, None
    for _ in range(reps):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return wall, cpu, out


def loop_vs_plant() -> dict:
    veh = load_vehicle()
    tyre = load_tyre(veh.tyre)
    road = interchange()
    ctrl = collection_controller(veh, tyre, 50 / 3.6)
    st = ClosedLoopSettings()

    def run(engine):
        return simulate(veh, tyre, road, ctrl, st, name="bench", engine=engine)

    run("compiled")  # warm-up (compile or cache load)
    t_loop, c_loop, res = _best(lambda: run("compiled"), 5)
    t_py, c_py, res_py = _best(lambda: run("python"), 2)
    sim_s = float(res["t_s"][-1])
    dt = 1.0 / st.control_rate_hz
    n = len(res["t_s"])
    plant = VehiclePlant(veh, tyre, dataclasses.replace(st.plant, log=False))
    steer, fx = res["steer_cmd_rad"], res["fx_cmd_n"]

    def open_loop():
        plant.reset(speed_mps=float(res["vx_mps"][0]))
        return plant.simulate((steer, fx), n * dt, dt)

    open_loop()
    t_plant, c_plant, _ = _best(open_loop, 5)
    sim_plant = n * dt
    # CPU time of this (single-threaded) process: robust when other jobs share the cores
    per_loop = c_loop / sim_s
    per_plant = c_plant / sim_plant
    return {
        "road": road.name, "simulated_s": sim_s, "control_steps": n,
        "compiled_loop_wall_s": t_loop, "compiled_loop_cpu_s": c_loop,
        "python_loop_wall_s": t_py, "python_loop_cpu_s": c_py,
        "plant_alone_wall_s": t_plant, "plant_alone_cpu_s": c_plant,
        "plant_alone_simulated_s": sim_plant,
        "loop_per_sim_s_ms": 1e3 * per_loop, "plant_per_sim_s_ms": 1e3 * per_plant,
        "ratio_loop_over_plant": per_loop / per_plant,
        "ratio_loop_over_plant_wall": (t_loop / sim_s) / (t_plant / sim_plant),
        "realtime_factor_compiled": sim_s / c_loop,
        "speedup_over_python": c_py / c_loop,
        "load_average_1min": os.getloadavg()[0],
        "max_abs_e_y_difference_m": float(abs(res["e_y_m"] - res_py["e_y_m"]).max()),
    }


def reproduce_times() -> dict:
    """Wall time of ``lpvlane reproduce``: fresh numba cache (compile), then warm."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(tmp, "numba-cache"))
        exe = [sys.executable, "-m", "lpvlane.cli", "reproduce", "--no-progress"]
        for label in ("first_run_s", "warm_run_s"):
            r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            proc = subprocess.run(exe + ["--out", os.path.join(tmp, label)], env=env,
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                raise RuntimeError(f"lpvlane reproduce exited {proc.returncode}: "
                                   f"{(proc.stderr or proc.stdout).strip()[-500:]}")
            out[label] = time.perf_counter() - t0
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            # CPU of the reproduce process tree (user + system), robust to other jobs' load
            out[label.replace("_s", "_cpu_s")] = ((r1.ru_utime - r0.ru_utime)
                                                  + (r1.ru_stime - r0.ru_stime))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--reproduce", action="store_true", help="also time lpvlane reproduce")
    args = ap.parse_args()
    fig = loop_vs_plant()
    if args.reproduce:
        fig.update({f"reproduce_{k}": v for k, v in reproduce_times().items()})
    fig["machine"] = platform.processor() or platform.machine()
    fig["cpus"] = os.cpu_count()
    if args.json:
        print(json.dumps(fig, indent=2))
        return
    print(f"closed loop on {fig['road']}: {fig['simulated_s']:.1f} s simulated, "
          f"{fig['control_steps']} control steps")
    print(f"  (CPU time of this process; 1-min load average {fig['load_average_1min']:.1f} "
          f"on {fig['cpus']} cores)")
    print(f"  compiled loop : {fig['compiled_loop_cpu_s']:7.3f} s CPU, "
          f"{fig['compiled_loop_wall_s']:.3f} s wall "
          f"({fig['realtime_factor_compiled']:.0f}x real time on one core, "
          f"{fig['loop_per_sim_s_ms']:.2f} ms per simulated s)")
    print(f"  plant alone   : {fig['plant_alone_cpu_s']:7.3f} s CPU, "
          f"{fig['plant_alone_wall_s']:.3f} s wall "
          f"({fig['plant_per_sim_s_ms']:.2f} ms per simulated s)")
    print(f"  ratio loop / plant per simulated second: {fig['ratio_loop_over_plant']:.2f} "
          f"(wall: {fig['ratio_loop_over_plant_wall']:.2f})")
    print(f"  python loop   : {fig['python_loop_cpu_s']:7.3f} s CPU "
          f"({fig['speedup_over_python']:.1f}x the compiled loop); "
          f"max |e_y difference| {fig['max_abs_e_y_difference_m']:.1e} m")
    if args.reproduce:
        print(f"  lpvlane reproduce: first run (fresh numba cache) "
              f"{fig['reproduce_first_run_s']:.1f} s wall ({fig['reproduce_first_run_cpu_s']:.1f}"
              f" s CPU), warm {fig['reproduce_warm_run_s']:.1f} s wall "
              f"({fig['reproduce_warm_run_cpu_s']:.1f} s CPU, all processes)")


if __name__ == "__main__":
    main()
