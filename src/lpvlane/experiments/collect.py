"""Stage 1: collect scheduling trajectories theta(t) on the highway road family.

Closed-loop runs of the full-vehicle plant with a stabilising LQR lateral controller (designed
at a mid speed with the static axle stiffness) and the PD speed controller following varied
speed targets; theta = [V_x, 2C_f, 2C_f/V_x, 2C_r, 2C_r/V_x] is sampled from the plant readout
(V_x and the effective axle cornering stiffness at the current wheel loads).

Output ``theta.npz``: ``theta`` (N, 5), ``t_s`` (N,), ``run_id`` (N,), ``meta`` (JSON string).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from lpvlane.conventions import THETA_NAMES
from lpvlane.control.lateral import fixed_gain_controller, lqr_gain
from lpvlane.atomic import atomic_savez
from lpvlane.outdir import check_output_file
from lpvlane.experiments.common import Progress, plant_record, versions
from lpvlane.road.presets import highway
from lpvlane.sim.closed_loop import ClosedLoopSettings, simulate
from lpvlane.validation import check_int, check_range
from lpvlane.vehicle.lateral import lateral_matrices
from lpvlane.vehicle.params import VehicleParams, load_vehicle
from lpvlane.vehicle.tyre import TyreParams, axle_cornering_stiffness, load_tyre


@dataclass(frozen=True)
class CollectSettings:
    """Data-collection settings.

    Attributes
    ----------
    n_roads : number of highway roads, [1, 200].
    road_length_m : length of each road [m], [1000, 20000].
    speed_min_kph, speed_max_kph : range of the random speed targets [km/h]. The default range
        40-110 km/h reaches below the paper's 60 km/h so that the interchange's curve speed
        (~48 km/h from the roll bound) lies inside the collected data.
    target_spacing_m : distance between speed-target changes [m] (drawn in [0.5, 1.5] x this).
    accel_range_mps2 : range of the comfortable accelerations/decelerations drawn per road.
    rate_hz : theta sampling rate [Hz], (0, control rate].
    lqr_speed_kph : design speed of the collection LQR [km/h].
    seed : master seed; roads and speed targets are deterministic for a seed.
    """

    n_roads: int = 6
    road_length_m: float = 3000.0
    speed_min_kph: float = 40.0
    speed_max_kph: float = 110.0
    target_spacing_m: float = 500.0
    accel_range_mps2: tuple[float, float] = (0.8, 2.0)
    rate_hz: float = 10.0
    lqr_speed_kph: float = 75.0
    seed: int = 0

    def __post_init__(self) -> None:
        c = "CollectSettings"
        check_int("n_roads", self.n_roads, 1, 200, context=c)
        check_range("road_length_m", self.road_length_m, 1000.0, 20000.0, context=c)
        check_range("speed_min_kph", self.speed_min_kph, 20.0, 150.0, context=c)
        check_range("speed_max_kph", self.speed_max_kph, self.speed_min_kph, 180.0, context=c)
        check_range("target_spacing_m", self.target_spacing_m, 50.0, 5000.0, context=c)
        check_range("accel_range_mps2[0]", self.accel_range_mps2[0], 0.1, 4.0, context=c)
        check_range("accel_range_mps2[1]", self.accel_range_mps2[1], self.accel_range_mps2[0], 4.0,
                    context=c)
        check_range("rate_hz", self.rate_hz, 0.0, 100.0, low_open=True, context=c)
        check_range("lqr_speed_kph", self.lqr_speed_kph, 20.0, 150.0, context=c)
        check_int("seed", self.seed, 0, 2**31 - 1, context=c)


QUICK_COLLECT = CollectSettings(n_roads=2, road_length_m=1500.0)


def static_axle_stiffness(veh: VehicleParams, tyre: TyreParams) -> tuple[float, float]:
    """(2C_f, 2C_r) [N/rad] at the static wheel loads."""
    ff, fr = veh.static_axle_loads_n
    return (axle_cornering_stiffness(tyre, ff / 2, ff / 2),
            axle_cornering_stiffness(tyre, fr / 2, fr / 2))


def collection_controller(veh: VehicleParams, tyre: TyreParams, speed_mps: float):
    """The stabilising LQR used for data collection (not one of the compared designs)."""
    cf, cr = static_axle_stiffness(veh, tyre)
    a, b, _ = lateral_matrices(veh, speed_mps, cf, cr)
    return fixed_gain_controller(lqr_gain(a, b), veh.steer_max_rad, design="collect-lqr")


def _speed_targets(rng: np.random.Generator, length_m: float, st: CollectSettings):
    """Piecewise-constant random speed targets along the road, as a function of s."""
    edges = [0.0]
    while edges[-1] < length_m:
        edges.append(edges[-1] + st.target_spacing_m * rng.uniform(0.5, 1.5))
    values = rng.uniform(st.speed_min_kph, st.speed_max_kph, len(edges)) / 3.6
    edges_a = np.asarray(edges)

    def cap(s: np.ndarray) -> np.ndarray:
        return values[np.clip(np.searchsorted(edges_a, s, side="right") - 1, 0, len(values) - 1)]

    return cap, values.tolist()


def _collect_road(i: int, st: CollectSettings, veh: VehicleParams, tyr: TyreParams,
                  loop: ClosedLoopSettings) -> tuple[np.ndarray, np.ndarray, dict]:
    """One highway road: (theta (n, 5), t_s (n,), run metadata). Deterministic in (seed, i)."""
    ctrl = collection_controller(veh, tyr, st.lqr_speed_kph / 3.6)
    every = max(1, int(round(loop.control_rate_hz / st.rate_hz)))
    road = highway(st.seed, i, length_m=st.road_length_m)
    rng = np.random.default_rng([st.seed, i, 7])
    cap, targets = _speed_targets(rng, road.length_m, st)
    acc = float(rng.uniform(*st.accel_range_mps2))
    dec = float(rng.uniform(*st.accel_range_mps2))
    plan = replace(loop.speed_plan, accel_comfort_mps2=acc, decel_comfort_mps2=dec,
                   cruise_speed_mps=st.speed_max_kph / 3.6)
    run_loop = replace(loop, speed_plan=plan, speed_control=True, seed=st.seed + i)
    res = simulate(veh, tyr, road, ctrl, run_loop, cruise_profile=cap, name=road.name,
                   log_every=every)
    th = np.column_stack([res[f"theta{k + 1}"] for k in range(5)])
    run = {"road": road.name, "length_m": road.length_m, "speed_targets_mps": targets,
           "accel_mps2": acc, "decel_mps2": dec, "samples": len(th),
           "duration_s": float(res["t_s"][-1]), "wall_s": res.meta["wall_s"],
           "ey_max_m": float(np.max(np.abs(res["e_y_m"])))}
    return th, res["t_s"], run


def collect(settings: CollectSettings = CollectSettings(), vehicle: VehicleParams | None = None,
            tyre: TyreParams | None = None, loop: ClosedLoopSettings | None = None,
            progress: Progress | None = None, workers: int = 1, pool=None,
            first_alone: bool = False, beside_first: Callable[[], object] | None = None,
            meanwhile: Callable[[], object] | None = None) -> dict:
    """Run the collection and return the arrays and metadata (not yet written).

    ``workers > 1`` simulates roads in parallel processes; the result is identical to the
    sequential one (each road is deterministic in (seed, index) and results are kept in order).
    ``pool`` (a :func:`lpvlane.procs.worker_pool` the caller keeps for later stages) is used
    instead of a pool of its own; it is not shut down here.

    With worker processes, ``first_alone`` runs the first road alone and the others once it is
    done: on a first run (empty numba cache) that road's worker compiles the closed-loop kernel
    and the other workers load it from the cache instead of compiling it too, at the same time.
    ``beside_first`` (a picklable callable) is submitted right after the first road, so another
    worker runs it meanwhile (e.g. compiling kernels into numba's cache); collect waits for it
    and lets its errors through. ``meanwhile()`` runs in this process once those are submitted.
    """
    st = settings
    veh = vehicle or load_vehicle()
    tyr = tyre or load_tyre(veh.tyre)
    loop = loop or ClosedLoopSettings()
    prog = progress or Progress(False)
    check_int("workers", workers, 1, 64, context="collect")
    jobs = range(st.n_roads)
    if pool is not None or (workers > 1 and st.n_roads > 1):
        import contextlib

        from lpvlane.procs import worker_pool

        # Workers die with this process and only return arrays: nothing is written by them.
        with (contextlib.nullcontext(pool) if pool is not None
              else worker_pool(min(workers, st.n_roads))) as ex:
            def submit(idx) -> list:
                return [ex.submit(_collect_road, i, st, veh, tyr, loop) for i in idx]

            futures = submit(jobs[:1] if first_alone else jobs)
            side = None if beside_first is None else ex.submit(beside_first)
            if meanwhile is not None:
                meanwhile()
            parts = []
            for i in jobs:
                if i == len(futures):  # first_alone: the first road is done
                    futures += submit(jobs[i:])
                parts.append(futures[i].result())
                _report(prog, i, st, parts[-1][2])
            if side is not None:
                side.result()
    else:
        for job in (beside_first, meanwhile):
            if job is not None:
                job()
        parts = []
        for i in jobs:
            parts.append(_collect_road(i, st, veh, tyr, loop))
            _report(prog, i, st, parts[-1][2])
    from importlib.metadata import version

    meta = {
        "schema": "lpvlane.theta/1",
        "theta_names": list(THETA_NAMES),
        "road_family": "highway (dry asphalt, flat)",
        "vehicle": veh.name, "tyre": tyr.name,
        "plant": plant_record(veh, tyr),
        "rate_hz": st.rate_hz, "seed": st.seed,
        "settings": {k: (list(v) if isinstance(v, tuple) else v) for k, v in st.__dict__.items()},
        "controller": "LQR at %.0f km/h, static stiffness" % st.lqr_speed_kph,
        "runs": [p[2] for p in parts],
        "version": version("lpvlane"),
        "versions": versions(),
    }
    return {"theta": np.vstack([p[0] for p in parts]),
            "t_s": np.concatenate([p[1] for p in parts]),
            "run_id": np.concatenate([np.full(len(p[0]), i, dtype=np.int64)
                                      for i, p in enumerate(parts)]),
            "meta": meta}


def _report(prog: Progress, i: int, st: CollectSettings, run: dict) -> None:
    prog.say(f"collect {i + 1}/{st.n_roads}: {run['road']} {run['length_m']:.0f} m, "
             f"{run['duration_s']:.0f} s simulated in {run['wall_s']:.2f} s")


def write_theta(path, data: dict) -> None:
    """Write the collection atomically (meta as a JSON string)."""
    atomic_savez(path, theta=data["theta"], t_s=data["t_s"], run_id=data["run_id"],
                 meta=np.array(json.dumps(data["meta"])))


def read_theta(path) -> dict:
    """Read a theta.npz written by :func:`write_theta` (one-line ConfigError when invalid)."""
    from lpvlane.lpv.io import read_theta_npz

    theta, t_s, meta = read_theta_npz(path, n_theta=len(THETA_NAMES))
    with np.load(path, allow_pickle=False) as z:
        run_id = np.asarray(z["run_id"]) if "run_id" in z.files else np.zeros(len(theta), int)
    return {"theta": theta, "t_s": t_s, "run_id": run_id, "meta": meta}


def cli_collect(args) -> int:
    st = QUICK_COLLECT if args.quick else CollectSettings()
    changes = {"seed": args.seed, "rate_hz": args.rate_hz}
    if args.n_roads is not None:
        changes["n_roads"] = args.n_roads
    st = replace(st, **changes)
    check_output_file(args.out, (".npz",))
    prog = Progress(not args.no_progress)
    veh = load_vehicle(args.vehicle)
    data = collect(st, veh, progress=prog, workers=args.workers)
    write_theta(args.out, data)
    th = data["theta"]
    print(f"wrote {args.out}: {len(th)} samples of theta at {st.rate_hz:g} Hz from "
          f"{st.n_roads} highway roads")
    from lpvlane.conventions import THETA_UNITS

    print(f"  {'theta':9s} {'min':>10s} {'max':>10s} {'mean':>10s}  unit")
    for name, unit, col in zip(THETA_NAMES, THETA_UNITS, th.T):
        # stiffness in kN/rad (and kN s/(m rad)), speeds in m/s and km/h
        scale, shown = (1e-3, "k" + unit) if unit.startswith("N") else (1.0, unit)
        extra = (f"  ({3.6 * col.min():.0f}-{3.6 * col.max():.0f} km/h)"
                 if unit == "m/s" else "")
        print(f"  {name:9s} {scale * col.min():10.2f} {scale * col.max():10.2f} "
              f"{scale * col.mean():10.2f}  {shown}{extra}")
    return 0
