"""The paper's experiment end to end (the computing part of ``lpvlane reproduce``).

collect theta on the highway roads -> reduce (PCA, polytope) -> design ``lti``, ``lpv-full``,
``lpv-reduced`` with identical synthesis settings, and beside them the robust designs
``lpv-reduced-robust``, ``lti-robust``, ``lqr-scheduled`` (issue #10) -> run the interchange
(every design with the roll-limited speed control, LTI also at constant cruise speed) ->
metrics in ``results.json``.
Figures and the HTML page are built from these artefacts by :mod:`lpvlane.report` (a higher
layer), which is what ``lpvlane reproduce`` calls next. Every stage's artefact is written to the output folder so any stage can be rerun alone.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from lpvlane.control.lateral import lateral_controller
from lpvlane.atomic import atomic_write_json, sha256_obj
from lpvlane.errors import (CertificateError, InfeasibleError, ParameterError,
                            SimulationError)
from lpvlane.experiments.collect import collect, write_theta
from lpvlane.experiments.common import Progress, versions
from lpvlane.experiments.config import ReproduceSettings, settings_dict
from lpvlane.outdir import MANIFEST_NAME, OutputFolder
from lpvlane.procs import worker_pool
from lpvlane.road.presets import get_road
from lpvlane.sim.closed_loop import simulate
from lpvlane.sim.metrics import run_metrics
from lpvlane.synthesis.threads import single_blas_thread
from lpvlane.vehicle.params import load_vehicle
from lpvlane.vehicle.tyre import load_tyre

#: The paper's three designs, then the robust designs of issue #10 beside them (same data,
#: same loop; their own settings come from ``lpvlane.synthesis.design``). ``lpv-full-robust``
#: (32 vertices, ~10 s) is left out of reproduce; ``lpvlane design`` and suites have it.
PAPER_DESIGNS = {"lti": "lti", "lpv_reduced": "lpv-reduced", "lpv_full": "lpv-full"}
ROBUST_DESIGNS = {"lpv_reduced_robust": "lpv-reduced-robust", "lti_robust": "lti-robust",
                  "lqr_scheduled": "lqr-scheduled"}
DESIGNS = PAPER_DESIGNS | ROBUST_DESIGNS
#: Designs computed in the worker processes when ``workers > 1``, longest first (measured CPU
#: seconds at load ~3, bench_reproduce: lpv-reduced-robust 13, lpv-full 7.1, lqr-scheduled
#: 4.7, lti-robust 1.4); the main process designs the others and simulates every run as soon
#: as its design is there.
WORKER_DESIGNS = ("lpv_reduced_robust", "lpv_full", "lqr_scheduled", "lti_robust")
#: (run name, design, speed control) of the interchange runs.
#: The fourth entry overrides loop settings of that run only: ``lpv_reduced_estimated`` is the
#: paper's LPV-reduced controller scheduled on the online stiffness estimate (what a car has)
#: instead of the plant's true stiffness, so the report shows both (issue #12).
RUNS = (("lti", "lti", True, {}), ("lpv_reduced", "lpv_reduced", True, {}),
        ("lpv_reduced_estimated", "lpv_reduced", True, {"scheduling": "estimated"}),
        ("lpv_full", "lpv_full", True, {}), ("lti_no_speed_control", "lti", False, {}),
        ("lpv_reduced_robust", "lpv_reduced_robust", True, {}),
        ("lti_robust", "lti_robust", True, {}), ("lqr_scheduled", "lqr_scheduled", True, {}))
PAPER = {"ey_reduction_pct_claimed": 30, "box_vertices_full": 32, "box_vertices_reduced": 8,
         "simplex_candidates_full": 906192, "simplex_candidates_reduced": 5,
         "lti_design_speed_kph": 50, "curve_radius_m": 80, "plant": "CarSim"}


def _logger(out: Path) -> logging.Logger:
    log = logging.getLogger("lpvlane.reproduce")
    log.setLevel(logging.INFO)
    for h in list(log.handlers):
        log.removeHandler(h)
        h.close()
    fh = logging.FileHandler(out / "reproduce.log", mode="w")
    fh.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    log.addHandler(fh)
    log.propagate = False
    return log


def _worker_ready() -> None:
    """No-op job: unpickling it imports this module (the synthesis stack, ~0.8 s) in a worker
    while the main process reduces, before the worker's first design job."""


def _first_run_kernels(m: int, polytope: str, normalization: str) -> None:
    """First run, in a worker beside the first collection road: compile the loop kernels of
    :func:`lpvlane.sim.compiled.warm_loop_callees` (the road's worker then loads them), then
    the reduce stage's (:func:`lpvlane.experiments.reduce.warm_kernels`), into numba's cache."""
    from lpvlane.experiments.reduce import warm_kernels
    from lpvlane.road.presets import highway
    from lpvlane.sim.compiled import warm_loop_callees

    warm_loop_callees(highway(0, 0))
    warm_kernels(m, polytope, normalization)


def _synthesis_summary(design) -> dict:
    keys = ("alpha", "alpha_max", "gamma", "gamma_max", "gamma_required", "gamma_holds",
            "max_eig_phi",
            "min_eig_P", "certified", "compile_s", "solve_s", "lmi_count", "solver", "status",
            "objective", "outside_count", "n_samples")
    out = {k: getattr(design, k, None) for k in keys}
    out["vertices"] = design.n_vertices
    out["gains"] = np.asarray(design.gains).reshape(-1, 4).tolist()
    # Residual-aware certificate (#11): certified coverage of the collected data and the
    # product set it holds on (None when the design has none).
    ps = design.extra.get("product_set")
    rres = design.extra.get("residual_report")
    out["coverage_collected"] = design.extra.get("coverage_collected")
    out["residual"] = None if ps is None or rres is None else {
        "certified": rres.certified, "max_eig_phi": rres.max_eig_phi,
        "n_product_vertices": ps.n_vertices, "lmi_count": ps.lmi_count,
        "margin_rel": ps.residual.margin_rel}
    return out


def _design_job(name: str, red_json: Path, theta_npz: Path, settings, vehicle: str,
                out: Path) -> dict:
    """Design one controller; a plain dict comes back (also across processes).

    Nothing is written here (the job may run in a worker process): the controller.json
    content comes back as ``"controller"`` and :func:`_write_design` writes it in the parent.
    """
    with single_blas_thread():  # also in the worker processes (synthesis.threads)
        return _design_job_in(name, red_json, theta_npz, settings, vehicle, out)


def _design_job_in(name: str, red_json: Path, theta_npz: Path, settings, vehicle: str,
                   out: Path) -> dict:
    from lpvlane.experiments.design import design_record, design_vehicle, run_design
    from lpvlane.lpv.io import DESIGN_REQUIRED, read_reduction_dict

    t0, c0 = time.perf_counter(), time.process_time()
    red = read_reduction_dict(red_json, DESIGN_REQUIRED)
    veh, plant = design_vehicle(red, vehicle, str(red_json))
    try:
        d = run_design(red_json, DESIGNS[name], theta_npz=theta_npz, settings=settings,
                       vehicle=vehicle)
    except (InfeasibleError, CertificateError) as exc:
        return {"ok": False, "error": " ".join(str(exc).split()),
                "diagnosis": getattr(exc, "diagnosis", {}), "wall_s": time.perf_counter() - t0,
                "cpu_s": time.process_time() - c0}
    summary = _synthesis_summary(d)
    if summary.get("gamma_max") is None and d.n_vertices <= 8 and name in PAPER_DESIGNS:
        # The largest perturbation bound these vertices can certify at the common alpha: is
        # the data's gamma_required within reach of the theorem at all? (cheap for <= 8
        # vertices; skipped for the 32-vertex box, whose gamma_required is 0 anyway, and for
        # the robust designs, whose certificate is the residual product set).
        from lpvlane.synthesis import gamma_max, vertex_models
        from lpvlane.vehicle.lateral import lane_keeping_lpv

        a, b, e = vertex_models(lane_keeping_lpv(veh), d.vertices_theta)
        # the design's own certified gamma (same alpha) brackets the search from below
        summary["gamma_max"] = gamma_max(a, b, e, settings, known_feasible=summary["gamma"])
    return {"ok": True, "summary": summary, "controller": design_record(d, veh, red, plant),
            "invariant": (d.extra["bounded_invariant"].as_dict()
                          if d.extra.get("bounded_invariant") is not None
                          else d.invariant.as_dict() if d.invariant is not None else None),
            # CPU seconds of this process (the wall time also counts waiting for a core)
            "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}


def _write_design(name: str, job: dict, out: Path) -> None:
    """Write a designed controller (in the parent process only)."""
    from lpvlane.synthesis import write_controller_json

    if job["ok"]:
        write_controller_json(job["controller"], out / "controllers" / f"{name}.json")


def _fail_if_infeasible(designs: dict[str, dict]) -> None:
    """A design without a solution ends the run (non-zero exit; nothing is swapped in)."""
    for name, job in designs.items():
        if not job["ok"]:
            raise InfeasibleError(f"design {DESIGNS[name]} is infeasible with the common "
                                  f"synthesis settings ({job['error']}); the run stops and "
                                  "its output folder is left unchanged", job.get("diagnosis"))


def _record_design(name, job, synthesis, notes, prog, log) -> None:
    if job["ok"]:
        synthesis[name] = dict(job["summary"], wall_s=job["wall_s"], cpu_s=job.get("cpu_s"))
        s = job["summary"]
        amax = "n/a" if s.get("alpha_max") is None else f"{s['alpha_max']:.3g}"
        times = " ".join(f"{k} {s[k + '_s']:.3f} s" for k in ("compile", "solve")
                         if isinstance(s.get(k + "_s"), (int, float)))
        prog.say(f"design {DESIGNS[name]}: certified={s['certified']} alpha_max={amax} "
                 f"{times} (wall {job['wall_s']:.1f} s)")
    else:
        synthesis[name] = {"certified": False, "error": job["error"],
                           "diagnosis": job["diagnosis"]}
        notes.append(f"Design {DESIGNS[name]} is infeasible with the common settings: "
                     f"{job['error']}")
        prog.say(f"design {DESIGNS[name]}: INFEASIBLE ({job['error']})")
    log.info("design %s: %s", DESIGNS[name], synthesis[name])


def _run(run_name, design_name, speed_control, loop_changes, designs, out, veh, tyre, road,
         st, results_runs, sims, notes, prog, log) -> None:
    """One interchange run of a designed controller; metrics and parquet into ``out``."""
    if not designs[design_name]["ok"]:
        results_runs[run_name] = {"skipped": f"design {design_name} not available"}
        return
    ctrl = lateral_controller(out / "controllers" / f"{design_name}.json", veh.steer_max_rad)
    cruise = st.cruise_speed_kph / 3.6
    loop = dataclasses.replace(st.loop, speed_control=speed_control, **loop_changes)
    try:
        res = simulate(veh, tyre, road, ctrl, loop, cruise_speed_mps=cruise, name=run_name)
    except SimulationError as exc:
        res = exc.result
        notes.append(f"Run {run_name} stopped early: {exc}")
        prog.say(f"run {run_name}: STOPPED ({exc})")
    if res is None or len(res) == 0:
        results_runs[run_name] = {"skipped": "no samples"}
        return
    res.to_parquet(out / "runs" / f"{run_name}.parquet")
    sims[run_name] = res
    from lpvlane.synthesis.certified import run_invariant_check

    cpath = out / "controllers" / f"{design_name}.json"
    m = results_runs[run_name] = run_metrics(res, controller=cpath)  # + certified coverage
    m["invariant_check"] = run_invariant_check(cpath, res)
    prog.say(f"run {run_name}: e_y rms {m['ey_rms_m']:.3f} m max {m['ey_max_m']:.3f} m, "
             f"roll max {np.degrees(m['roll_max_rad']):.2f} deg, wall {m['wall_s']:.2f} s, "
             f"certified coverage {100 * m['coverage']:.1f} %")
    if m["left_certified_set"]:
        notes.append(f"Run {run_name} leaves the certified set ({m['certified_set']}): "
                     f"{100 * m['coverage']:.1f} % of its samples are covered by the "
                     "certificate.")
    log.info("run %s: %s", run_name, m)


def reproduce_inputs(settings: ReproduceSettings) -> dict[str, str]:
    """The input hashes recorded in the run folder's manifest (``lpvlane.outdir``).

    A reader may pass them to :func:`lpvlane.outdir.require_complete` to refuse a folder made
    with other settings.
    """
    from importlib.metadata import version

    return {"settings": sha256_obj(settings_dict(settings)), "lpvlane": version("lpvlane")}


def reproduce(settings: ReproduceSettings, out_dir: str | Path,
              progress: Progress | None = None,
              finish: Callable[[Path], object] | None = None,
              early: Callable[[Path, dict, tuple], object] | None = None) -> dict:
    """Run the whole experiment into ``out_dir``; returns the content of ``results.json``.

    The folder is written through :class:`lpvlane.outdir.OutputFolder`: checked for
    writability first, locked against a second run, every artefact written into a staging
    folder and swapped in at the end with a manifest (a killed run leaves the previous complete
    run, or a folder marked incomplete). ``finish(staging)`` (the report) runs before the swap;
    ``early(staging, settings_dict, parts)`` (the report's figures,
    :data:`lpvlane.report.build.FIGURE_PARTS`) runs with ``("reduction",)`` once the
    lpv-reduced run is simulated and with ``("runs",)`` once the paper's designs are, while
    the robust designs are still being computed.

    Raises
    ------
    InfeasibleError
        A design has no solution with the common synthesis settings (nothing is swapped in).
    """
    out_final = Path(out_dir)
    try:
        get_road(settings.road)  # a bad road name fails before the collection
    except ParameterError as exc:
        raise ParameterError("road", settings.road, exc.allowed, "reproduce settings") from None
    with OutputFolder(out_final, "reproduce", inputs=reproduce_inputs(settings)) as folder:
        with single_blas_thread():  # small matrices: BLAS threads only wait (synthesis.threads)
            results = _reproduce_into(settings, folder.staging, progress or Progress(False),
                                      early)
        if finish is not None:
            with (progress or Progress(False)).stage("report"):
                finish(folder.staging)
        folder.commit()
    (progress or Progress(False)).say(f"wrote {out_final} (manifest {MANIFEST_NAME}, complete)")
    return results


def _reproduce_into(settings: ReproduceSettings, out: Path, prog: Progress,
                    early: Callable[[Path, dict, tuple], object] | None = None) -> dict:
    for sub in ("controllers", "runs", "figures"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    log = _logger(out)
    try:
        return _stages(settings, out, prog, log, early)
    finally:
        for h in list(log.handlers):
            log.removeHandler(h)
            h.close()


def _stages(settings: ReproduceSettings, out: Path, prog: Progress, log: logging.Logger,
            early: Callable[[Path, dict, tuple], object] | None = None) -> dict:
    from lpvlane.experiments.reduce import run_reduce
    from lpvlane.sim.compiled import loop_kernel_cached, warm_loop_callees

    t_start = time.perf_counter()
    st = settings
    syn_settings = st.synthesis_settings()
    road = get_road(st.road)
    log.info("settings %s", settings_dict(st))
    log.info("synthesis settings %s", settings_dict(syn_settings))
    log.info("versions %s", versions())
    veh = load_vehicle(st.vehicle)
    tyre = load_tyre(veh.tyre)
    timings: dict[str, float] = {}

    # One process pool for the whole run (workers > 1): the collection's roads, then the
    # designs of WORKER_DESIGNS, so the workers' imports and numba cache loads are paid once.
    pool = worker_pool(st.workers) if st.workers > 1 else None
    finished = False
    designs: dict[str, dict] = {}
    synthesis: dict[str, dict] = {}
    notes: list[str] = []
    results_runs: dict[str, dict] = {}
    sims = {}
    t_design = t_sim = 0.0
    try:
        with prog.stage("collect") as info:
            # A first run (empty numba cache): one worker compiles the closed loop on the first
            # road (the others load it afterwards instead of compiling it too) while the other
            # worker and this process compile parts of the loop's kernels (and the worker then
            # the reduce stage's) into the cache.
            cold = pool is not None and not loop_kernel_cached()
            data = collect(st.collect, veh, tyre, st.loop, prog, workers=st.workers, pool=pool,
                           first_alone=cold, beside_first=functools.partial(
                               _first_run_kernels, st.reduce.m, st.reduce.polytope,
                               st.reduce.normalization) if cold else None,
                           meanwhile=(lambda: warm_loop_callees(road, "main")) if cold else None)
            theta_path = out / "theta.npz"
            write_theta(theta_path, data)
        timings["collect_s"] = info["wall_s"]
        log.info("collect: %d samples in %.2f s", len(data["theta"]), info["wall_s"])
        if pool is not None:  # the workers import the synthesis stack while reduce runs here
            for _ in range(st.workers):
                pool.submit(_worker_ready)

        with prog.stage("reduce") as info:
            run_reduce(theta_path, out / "reduction.json", m=st.reduce.m,
                       polytope=st.reduce.polytope, normalization=st.reduce.normalization)
        timings["reduce_s"] = info["wall_s"]
        red_json = out / "reduction.json"
        reduction = _reduction_summary(red_json)
        log.info("reduce: %s", reduction)

        # lpv-full (32 vertices) and the robust designs run in the workers while the main
        # process designs lti / lpv-reduced and simulates each design as soon as it is there.
        syn_args = (red_json, theta_path, syn_settings, st.vehicle)
        pending = {} if pool is None else {
            name: pool.submit(_design_job, name, *syn_args, out) for name in WORKER_DESIGNS}

        def done(name: str, job: dict, t0: float) -> None:
            nonlocal t_design, t_sim, early
            designs[name] = job
            _write_design(name, job, out)
            t_design += time.perf_counter() - t0
            _record_design(name, job, synthesis, notes, prog, log)
            _fail_if_infeasible(designs)
            t1 = time.perf_counter()
            for run_name, design_name, speed_control, changes in RUNS:
                if design_name == name:
                    _run(run_name, design_name, speed_control, changes, designs, out, veh,
                         tyre, road, st, results_runs, sims, notes, prog, log)
            t_sim += time.perf_counter() - t1
            # The figures while the workers still design: the reduction's once the lpv-reduced
            # run is there, the runs' once the paper's designs are.
            if early is not None and name == "lpv_reduced":
                with prog.stage("figures (reduction)"):
                    early(out, settings_dict(st), ("reduction",))
            if early is not None and all(n in designs for n in PAPER_DESIGNS):
                with prog.stage("figures (runs)"):
                    early(out, settings_dict(st), ("runs",))
                early = None

        for name in DESIGNS:
            if name not in pending:
                t0 = time.perf_counter()
                done(name, _design_job(name, *syn_args, out), t0)
        if pending:
            from concurrent.futures import FIRST_COMPLETED, wait

            t0 = time.perf_counter()
            waiting = {fut: name for name, fut in pending.items()}
            while waiting:
                ready, _ = wait(list(waiting), timeout=0.5, return_when=FIRST_COMPLETED)
                if not ready:
                    continue
                for fut in ready:
                    done(waiting.pop(fut), fut.result(), t0)
                    t0 = time.perf_counter()
                if waiting:  # say what the silence is (the heartbeat repeats it)
                    prog.say("waiting for design(s) " + ", ".join(
                        DESIGNS[n] for n in waiting.values()) + " (worker processes) ...")
        finished = True
    finally:
        if pool is not None:
            if not finished:  # an error or Ctrl-C: do not wait for the design workers
                for proc in list(getattr(pool, "_processes", {}).values()):
                    proc.kill()
            pool.shutdown(wait=finished, cancel_futures=True)
    synthesis = {name: synthesis[name] for name in DESIGNS if name in synthesis}
    timings["design_s"] = t_design  # main-process time spent designing or waiting for a design
    timings["simulate_s"] = t_sim
    results_runs = {name: results_runs[name] for name, *_ in RUNS if name in results_runs}

    comparison = _comparison(results_runs)
    invariant = _invariant_checks(designs, results_runs)
    results = {
        "runs": results_runs,
        "comparison": comparison,
        "reduction": reduction,
        "synthesis": synthesis,
        "invariant": invariant,
        "paper": PAPER,
        "notes": notes,
        "settings": settings_dict(st),
        "synthesis_settings": settings_dict(syn_settings),
        "versions": versions(),
        "timings": timings,
    }
    timings["total_s"] = time.perf_counter() - t_start
    atomic_write_json(out / "results.json", results)
    log.info("timings %s", timings)
    prog.say(f"results.json ready ({timings['total_s']:.1f} s in all)")
    return results


def _reduction_summary(path: Path) -> dict:
    import json

    r = json.loads(path.read_text())
    cand = r.get("candidates", {})
    poly = r.get("polytope", {})
    l, m = int(r["l"]), int(r["m"])
    return {
        "l": l, "m": m, "v_m": r.get("v_m"),
        "box_vertices_full": 2**l, "box_vertices_reduced": 2**m,
        "simplex_candidates_full": cand.get("full_total", math.comb(2**l, l + 1)),
        "simplex_candidates_reduced": cand.get("reduced_total", math.comb(2**m, m + 1)),
        "candidates_nondegenerate": cand.get("reduced_nondegenerate"),
        "candidates_containing_data": cand.get("reduced_containing"),
        "polytope": poly.get("type"),
        "polytope_vertices": len(poly.get("vertices_eta", [])),
        "polytope_volume": poly.get("volume"), "box_volume": poly.get("box_volume"),
        "samples_outside_collected": poly.get("samples_outside"),
        "reconstruction_error": r.get("reconstruction_error"),
    }


def _comparison(runs: dict) -> dict:
    lti, lpv = runs.get("lti", {}), runs.get("lpv_reduced", {})
    full = runs.get("lpv_full", {})
    out = {}

    def pct(a, b):
        return 100.0 * (a - b) / a if a and b is not None else None

    if "ey_rms_m" in lti and "ey_rms_m" in lpv:
        out["ey_rms_reduction_pct"] = pct(lti["ey_rms_m"], lpv["ey_rms_m"])
        out["ey_max_reduction_pct"] = pct(lti["ey_max_m"], lpv["ey_max_m"])
        out["ey_curve_rms_reduction_pct"] = pct(lti["ey_curve_rms_m"], lpv["ey_curve_rms_m"])
    if "ey_rms_m" in lti and "ey_rms_m" in full:
        out["ey_rms_reduction_full_pct"] = pct(lti["ey_rms_m"], full["ey_rms_m"])
    for name in ROBUST_DESIGNS:  # the robust designs against the paper's LTI (issue #10)
        rob = runs.get(name, {})
        if "ey_rms_m" in lti and "ey_rms_m" in rob:
            out[f"ey_rms_reduction_{name}_pct"] = pct(lti["ey_rms_m"], rob["ey_rms_m"])
            out[f"ey_max_reduction_{name}_pct"] = pct(lti["ey_max_m"], rob["ey_max_m"])
    nsc = runs.get("lti_no_speed_control", {})
    if "roll_max_rad" in lti and "roll_max_rad" in nsc:
        out["roll_max_reduction_by_speed_control_pct"] = pct(nsc["roll_max_rad"], lti["roll_max_rad"])
    return out


def _invariant_checks(designs: dict, runs: dict) -> dict:
    """Certified invariant-ellipsoid bounds (from the design) against the simulated peaks."""
    out = {}
    for name, d in designs.items():
        inv = d.get("invariant")
        if not d.get("ok") or inv is None:
            continue
        m = runs.get(name, {})
        entry = {"eyl_bound_m": inv["e_yL_max_m"], "ey_bound_m": inv["e_y_max_m"],
                 "steer_bound_rad": inv["steer_max_rad"], "kappa_max_1pm": inv["kappa_max_1pm"],
                 "speed_range_mps": inv["speed_range_mps"],
                 "eyl_sim_max_m": m.get("eyl_max_m"), "ey_sim_max_m": m.get("ey_max_m"),
                 "steer_sim_max_rad": m.get("steer_max_rad")}
        # The ellipsoid is certified only if the PCA-error assumption holds on the data.
        # Certified for the real vehicle: the bounded-disturbance ellipsoid over the residual
        # product set (#11); the decay-based bound only if the paper's gamma check holds.
        entry["certified"] = (inv.get("vertex_set") in ("physical set", "residual product set")
                              if "lambda" in inv else bool(d["summary"].get("gamma_holds")))
        entry["kind"] = inv.get("kind", "decay certificate + Cauchy-Schwarz")
        entry["disturbance_set"] = (inv.get("disturbance") or {}).get("statement")
        if m.get("ey_max_m"):
            entry["ey_bound_over_sim"] = inv["e_y_max_m"] / m["ey_max_m"]
        if "left_certified_set" in m:
            entry["run_in_certified_set"] = not m["left_certified_set"]
        if m.get("eyl_max_m") is not None:
            entry["within_bounds"] = bool(m["eyl_max_m"] <= inv["e_yL_max_m"]
                                          and m["ey_max_m"] <= inv["e_y_max_m"])
        # The bound that applies to the run (tightest stored ellipsoid whose set holds it).
        entry["run_check"] = m.get("invariant_check")
        out[name] = entry
    return out
