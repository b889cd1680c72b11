"""``lpvlane evaluate``: run a scenario suite on Dask distributed, resumably, into a Parquet dataset.

Pipeline (every arrow is a Dask task, submitted as soon as its input exists):

    per distinct (design vehicle, collect + reduce settings): collect theta -> reduce
        -> per (design kind, synthesis settings): design -> controller.json
            -> per (scenario, controller): closed-loop run -> one result row

Designs are shared by every run that uses them and cached in ``DIR/designs/`` under content
hashes (``data-<hash>/theta.npz``, ``reduction.json``; ``<kind>-<hash>.json``), so a rerun or a
second suite with the same vehicles reuses them. Workers return bytes and rows; only this
process writes (atomically, :mod:`lpvlane.atomic`), so a worker on another machine needs no
shared file system.

Output folder ``DIR`` (exclusive lock and manifest through :class:`lpvlane.outdir.OutputFolder`):

* ``rows/<scenario>__<controller>.parquet`` - the dataset, one row per run, written when the
  run finishes; ``pandas.read_parquet(DIR / "rows")`` or :func:`read_rows` reads it. A row is
  skipped on a rerun when its ``run_key`` (hash of scenario, controller, loop and design) is
  unchanged (``force=True`` reruns everything). Rows do not depend on the number of workers
  or their order (noise seeds come from the scenario name), except ``wall_s`` (measured).
* ``runs/<scenario>__<controller>.parquet`` - full time series (``save_runs=True``).
* ``summary.json``, ``report.html``, ``figures/`` - by the ``report`` writer :func:`evaluate`
  is given (``lpvlane evaluate``: :mod:`lpvlane.report.suite_report`).
* ``evaluate.log`` - settings, versions, every task.

A run that diverges or spins out is a row (``stop_reason``); a worker that dies loses no
written row, and Dask reschedules its tasks (``retries``).
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Callable
from typing import Any

from lpvlane.atomic import atomic_write, atomic_write_bytes, atomic_write_json, sha256_obj
from lpvlane.errors import ConfigError, LpvlaneError, ParameterError
from lpvlane.experiments.suite import (Scenario, Suite, build_loop, build_road, build_vehicle,
                                       design_vehicle_spec, load_suite, scenario_seed)

#: Columns every row has, in order (scenario fields flattened, then the run metrics).
SCENARIO_COLUMNS = ("scenario", "family", "controller", "design", "road_kind", "road",
                    "road_length_m", "road_kappa_max_1pm", "vehicle", "vehicle_spec",
                    "design_vehicle", "tyre", "speed_mode", "speed_kph", "camera_latency_s",
                    "camera_rate_hz", "camera_noise_m", "yaw_rate_noise_radps", "design_for",
                    "synthesis", "run_key")
RETRIES = 3
#: Collection settings of every suite design unless the suite's ``[design.collect]`` sets them:
#: the speed range the suites drive (issue #10 item 4; 30-130 km/h, the standard suite's
#: constant speeds), not the paper's 40-110 km/h of ``CollectSettings`` (which ``lpvlane
#: reproduce`` keeps). Outside the collected polytope the controller projects and counts.
SUITE_COLLECT_DEFAULTS: dict = {"speed_min_kph": 30.0, "speed_max_kph": 130.0}


def suite_collect(collect: dict) -> dict:
    """The collection overrides of a suite design: :data:`SUITE_COLLECT_DEFAULTS` under the
    suite's own ``[design.collect]`` table."""
    return {**SUITE_COLLECT_DEFAULTS, **dict(collect)}


# --------------------------------------------------------------------------- worker tasks
def task_collect(veh_spec: Any, collect: dict, reduce: dict) -> dict:
    """Collect theta for a design vehicle and reduce it; returns the two files as bytes."""
    from lpvlane.experiments.collect import CollectSettings, collect as run_collect, write_theta
    from lpvlane.experiments.config import ReduceSettings, _override
    from lpvlane.experiments.reduce import run_reduce
    from lpvlane.sim.closed_loop import ClosedLoopSettings

    t0 = time.perf_counter()
    veh, tyre = build_vehicle(veh_spec)
    cs = _override(CollectSettings(), collect, "design.collect", "suite")
    rs = _override(ReduceSettings(), reduce, "design.reduce", "suite")
    with tempfile.TemporaryDirectory() as tmp:
        th = Path(tmp) / "theta.npz"
        write_theta(th, run_collect(cs, veh, tyre, ClosedLoopSettings(), workers=1))
        red = Path(tmp) / "reduction.json"
        run_reduce(th, red, m=rs.m, polytope=rs.polytope, normalization=rs.normalization,
                   full_candidates=False)
        return {"theta.npz": th.read_bytes(), "reduction.json": red.read_bytes(),
                "wall_s": time.perf_counter() - t0}


def task_design(data: dict, kind: str, synthesis: dict) -> dict:
    """Design ``kind`` from the collected data; returns controller.json content or an error."""
    from lpvlane.experiments.config import _override
    from lpvlane.experiments.design import run_design
    from lpvlane.synthesis import SynthesisSettings

    t0 = time.perf_counter()
    settings = _override(SynthesisSettings(), synthesis, "synthesis", "suite")
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("theta.npz", "reduction.json"):
            (Path(tmp) / name).write_bytes(data[name])
        out = Path(tmp) / "controller.json"
        try:
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                run_design(Path(tmp) / "reduction.json", kind, settings=settings, out=out)
        except LpvlaneError as exc:
            return {"controller": None, "error": f"{type(exc).__name__}: {exc}",
                    "wall_s": time.perf_counter() - t0}
        return {"controller": json.loads(out.read_text()), "error": "",
                "wall_s": time.perf_counter() - t0}


def _stop_flags(stop_reason: str) -> tuple[bool, bool]:
    """(completed, spun out) from a run's stop reason."""
    completed = stop_reason == "road_end"
    spun = any(w in stop_reason for w in ("spin-out", "side slip", "yaw rate", "|roll|"))
    return completed, spun


def task_run(scenario: Scenario, base: dict, road, loop_overrides: dict, controller: dict | None,
             design_error: str, save_run: bool) -> dict:
    """One closed-loop run; returns ``{"row": {...}, "run": parquet bytes or None}``."""
    from lpvlane.control.lateral import lateral_controller
    from lpvlane.errors import SimulationError
    from lpvlane.sim.closed_loop import simulate
    from lpvlane.sim.metrics import run_metrics

    row = dict(base)
    veh, tyre = build_vehicle(scenario.spec["vehicle"])
    loop, cruise = build_loop(loop_overrides, scenario.spec, scenario_seed(scenario.name))
    run_bytes = None
    if controller is None:
        row.update(stop_reason=f"design failed: {design_error}"[:500], completed=False,
                   spun_out=False, error=design_error[:500])
        return {"row": row, "run": None}
    res, err = None, ""
    try:
        ctrl = lateral_controller(controller, veh.steer_max_rad)
        res = simulate(veh, tyre, road, ctrl, loop, cruise_speed_mps=cruise,
                       name=f"{scenario.name}/{base['controller']}")
    except SimulationError as exc:
        res, err = exc.result, str(exc)
    except LpvlaneError as exc:
        err = f"{type(exc).__name__}: {exc}"
    if res is not None and len(res) > 0:
        m = run_metrics(res)
        row.update(m)
        row["engine"] = str(res.meta.get("engine", ""))
        if err and not str(m.get("stop_reason", "")).startswith("error"):
            row["stop_reason"] = f"error: {err}"[:500]
        if save_run:
            with tempfile.TemporaryDirectory() as tmp:
                res.to_parquet(Path(tmp) / "run.parquet")
                run_bytes = (Path(tmp) / "run.parquet").read_bytes()
    else:
        row["stop_reason"] = f"error: {err}"[:500]
    completed, spun = _stop_flags(str(row.get("stop_reason", "")))
    row.update(completed=completed, spun_out=spun, error=err[:500])
    return {"row": row, "run": run_bytes}


# --------------------------------------------------------------------------- bookkeeping
@dataclass
class _Plan:
    data: dict        # data key -> (veh_spec, collect, reduce)
    designs: dict     # design key -> (data key, kind, synthesis)
    runs: list        # (scenario, controller label, design key or None, file controller dict)


def _safe(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "._+@,=-" else "_" for ch in text)


def _controller_label(c: str) -> str:
    return c if not c.endswith(".json") else "file-" + _safe(Path(c).stem)


def plan(suite: Suite) -> _Plan:
    """Distinct data sets and designs, and the (scenario, controller) runs."""
    from lpvlane.experiments.common import plant_record
    from lpvlane.experiments.config import _override
    from lpvlane.synthesis import DESIGN_KINDS, NOISE_AWARE_KINDS, SynthesisSettings

    data: dict = {}
    designs: dict = {}
    runs = []
    for sc in suite.scenarios:
        vspec = design_vehicle_spec(sc.spec)
        veh, tyre = build_vehicle(vspec)
        dkey = "data-" + sha256_obj({"plant": plant_record(veh, tyre)["sha256"],
                                     "collect": suite_collect(suite.design["collect"]),
                                     "reduce": suite.design["reduce"]})[:12]
        data.setdefault(dkey, (vspec, suite_collect(suite.design["collect"]),
                               suite.design["reduce"]))
        syn0 = {**suite.design["synthesis"], **sc.spec["synthesis"]}
        # The robust kinds are designed for the scenario's camera: a noise at or above the
        # threshold shapes their de_y normalisation (SynthesisSettings.robust); below it they
        # share the noise-free design. An explicit synthesis.camera_noise_m wins.
        noisy = {**syn0, "camera_noise_m": float(sc.spec["sensing"].get("camera_noise_m", 0.0))}
        if "camera_noise_m" in syn0 or not _override(SynthesisSettings(), noisy, "synthesis",
                                                     "suite").noise_aware():
            noisy = syn0
        for c in sc.spec["controllers"]:
            if c in DESIGN_KINDS:
                syn = noisy if c in NOISE_AWARE_KINDS else syn0
                # the effective settings (defaults included), so a changed default is a new design
                st = _override(SynthesisSettings(), syn, "synthesis", "suite")
                eff = st.to_dict()
                key = f"{c}-" + sha256_obj({"data": dkey, "kind": c, "synthesis": eff})[:12]
                designs.setdefault(key, (dkey, c, syn))
                runs.append((sc, c, key, None))
            else:
                p = Path(c) if Path(c).is_absolute() else suite.base_dir / c
                runs.append((sc, _controller_label(c), None, json.loads(p.read_text())))
    return _Plan(data, designs, runs)


def _base_row(sc: Scenario, ctrl: str, design: str, road, loop_overrides: dict,
              controller_hash: str) -> dict:
    spec = sc.spec
    veh, tyre = build_vehicle(spec["vehicle"])
    dveh, _ = build_vehicle(design_vehicle_spec(spec))
    sp, se = spec["speed"], spec["sensing"]
    # The EFFECTIVE loop settings (defaults included), so a changed default reruns the row
    # instead of mixing old and new results in a resumed folder.
    loop_eff, _ = build_loop(loop_overrides, spec, scenario_seed(sc.name))
    run_key = sha256_obj({"scenario": sc.name, "spec": spec, "controller": controller_hash,
                          "loop": loop_eff, "version": 4})[:16]
    kph = sp.get("kph") if sp["mode"] == "constant" else sp.get("cruise_kph", 80.0)
    return {
        "scenario": sc.name, "family": sc.family, "controller": ctrl, "design": design,
        "road_kind": str(spec["road"].get("kind")), "road": json.dumps(spec["road"],
                                                                       sort_keys=True),
        "road_length_m": float(road.length_m), "road_kappa_max_1pm": float(road.max_abs_curvature),
        "vehicle": veh.name, "vehicle_spec": json.dumps(spec["vehicle"], sort_keys=True),
        "design_vehicle": dveh.name, "tyre": tyre.name, "speed_mode": sp["mode"],
        "speed_kph": float(kph), "camera_latency_s": float(se.get("camera_latency_s", 0.0)),
        "camera_rate_hz": float(se.get("camera_rate_hz", 20.0)),
        "camera_noise_m": float(se.get("camera_noise_m", 0.0)),
        "yaw_rate_noise_radps": float(se.get("yaw_rate_noise_radps", 0.0)),
        "design_for": spec["design_for"], "synthesis": json.dumps(spec["synthesis"],
                                                                  sort_keys=True),
        "run_key": run_key,
    }


def _write_row(path: Path, row: dict) -> None:
    import pandas as pd

    df = pd.DataFrame([row])
    atomic_write(path, lambda tmp: df.to_parquet(tmp, index=False))


def read_rows(out_dir: str | Path):
    """The dataset of a suite folder as a DataFrame (sorted by scenario, controller)."""
    import pandas as pd

    files = sorted((Path(out_dir) / "rows").glob("*.parquet"))
    if not files:
        return pd.DataFrame()
    df = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
    cols = [c for c in SCENARIO_COLUMNS if c in df] + [c for c in df if c not in
                                                        SCENARIO_COLUMNS]
    return df[cols].sort_values(["scenario", "controller"], kind="stable").reset_index(drop=True)


def _logger(path: Path) -> logging.Logger:
    log = logging.getLogger(f"lpvlane.evaluate.{id(path)}")
    log.setLevel(logging.INFO)
    for h in list(log.handlers):
        log.removeHandler(h)
    fh = logging.FileHandler(path, mode="a")
    fh.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    log.addHandler(fh)
    log.propagate = False
    return log


def _client(workers: int | None, scheduler: str | None):
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="20s"), None
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=logging.ERROR)
    return Client(cluster), cluster


def evaluate(suite: str | Path | Suite, out_dir: str | Path, *, workers: int | None = None,
             scheduler: str | None = None, save_runs: bool = False, force: bool = False,
             progress: bool = True, report: Callable[..., Any] | None = None) -> dict:
    """Run a suite into ``out_dir``; returns the summary (also ``summary.json``).

    Parameters
    ----------
    suite : a :class:`Suite`, a suite TOML path or a built-in suite name.
    out_dir : output folder (created; locked while running).
    workers : LocalCluster worker processes (default: one per CPU); ignored with ``scheduler``.
    scheduler : address of an existing Dask scheduler (``tcp://host:port``).
    save_runs : also write every run's time series to ``runs/``.
    force : rerun runs whose rows exist.
    progress : show a progress bar (tqdm, with ETA) on stderr.
    report : writer of the summary page, called as ``report(folder, rows, summary,
        runs_dir=...)`` (``lpvlane evaluate`` passes
        :func:`lpvlane.report.suite_report.write_suite_report`: summary.json, report.html,
        figures); None writes summary.json only. A parameter, not an import, because the
        report layer sits above this one.
    """
    if report is not None and not callable(report):
        # checked before anything runs (e.g. the former ``report=True``)
        raise ParameterError("report", report, "None or a writer report(folder, rows, summary, "
                             "runs_dir=...), e.g. lpvlane.report.suite_report.write_suite_report",
                             context="evaluate")
    from dask.distributed import as_completed

    from lpvlane.experiments.common import versions
    from lpvlane.experiments.suite_summary import summarize
    from lpvlane.outdir import OutputFolder

    st = suite if isinstance(suite, Suite) else load_suite(suite)
    out = Path(out_dir)
    t_start = time.perf_counter()
    with OutputFolder(out, "evaluate", inputs={"suite": sha256_obj(
            [st.name, st.design, st.loop, [(s.name, s.spec) for s in st.scenarios]])}) as folder:
        for sub in ("rows", "designs"):
            (out / sub).mkdir(exist_ok=True)
        if save_runs:
            (out / "runs").mkdir(exist_ok=True)
        log = _logger(out / "evaluate.log")
        log.info("suite %s (%s): %d scenarios, controllers %s, baseline %s", st.name, st.source,
                 len(st.scenarios), st.controllers(), st.baseline)
        log.info("design settings %s; loop overrides %s", st.design, st.loop)
        log.info("versions %s", versions())
        pl = plan(st)
        roads = {}
        for sc in st.scenarios:
            roads[sc.name] = build_road(sc.spec, st.base_dir, sc.name)
        # which runs are left
        todo = []
        n_done = 0
        for sc, ctrl, dkey, cdict in pl.runs:
            chash = dkey if dkey else sha256_obj(cdict)[:12]
            base = _base_row(sc, ctrl, dkey.rsplit("-", 1)[0] if dkey else "file", roads[sc.name],
                             st.loop, chash)
            path = out / "rows" / f"{sc.name}__{ctrl}.parquet"
            if not force and path.is_file():
                try:
                    import pandas as pd

                    if pd.read_parquet(path, columns=["run_key"])["run_key"].iloc[0] == \
                            base["run_key"]:
                        n_done += 1
                        continue
                except Exception:  # unreadable row: run it again
                    pass
            todo.append((sc, ctrl, dkey, cdict, base, path))
        log.info("%d runs, %d already done, %d to run", len(pl.runs), n_done, len(todo))
        need_designs = {t[2] for t in todo if t[2]}
        need_data = {pl.designs[k][0] for k in need_designs}
        def _drive(client, as_completed) -> None:
            """Submit collect -> design -> run tasks as their inputs appear; write results."""
            ac = as_completed([])
            kinds = st.controllers()
            order = {k: kinds.index(v[1]) if v[1] in kinds else len(kinds)
                     for k, v in pl.designs.items()}
            tags: dict[str, tuple] = {}
            controllers: dict[str, dict] = {}
            design_errors: dict[str, str] = {}

            def submit(tag, fn, *args):
                # runs first, then designs in the suite's controller order, collections last
                prio = {"run": 100, "data": 0}.get(tag[0], 50 - order.get(tag[1], 0))
                fut = client.submit(fn, *args, pure=False, retries=RETRIES, priority=prio)
                tags[fut.key] = tag
                ac.add(fut)

            def submit_runs(dkey):
                for sc, ctrl, dk, cdict, base, path in todo:
                    if dk == dkey:
                        submit(("run", path, sc.name, ctrl), task_run, sc, base, roads[sc.name],
                               st.loop, controllers.get(dkey), design_errors.get(dkey, ""),
                               save_runs)

            def design_ready(dkey):
                f = out / "designs" / f"{dkey}.json"
                if f.is_file():
                    controllers[dkey] = json.loads(f.read_text())
                    return True
                ef = out / "designs" / f"{dkey}.error"
                if ef.is_file() and not force:  # --force retries failed designs
                    design_errors[dkey] = ef.read_text()
                    return True
                return False

            def data_bytes(datakey):
                d = out / "designs" / datakey
                return {n: (d / n).read_bytes() for n in ("theta.npz", "reduction.json")}

            for sc, ctrl, dk, cdict, base, path in todo:  # file controllers: run at once
                if dk is None:
                    submit(("run", path, sc.name, ctrl), task_run, sc, base, roads[sc.name],
                           st.loop, cdict, "", save_runs)
            for datakey in sorted(need_data):
                if (out / "designs" / datakey / "reduction.json").is_file():
                    for k in sorted(need_designs, key=lambda k: (order[k], k)):
                        if pl.designs[k][0] == datakey:
                            if design_ready(k):
                                submit_runs(k)
                            else:
                                submit(("design", k), task_design, data_bytes(datakey),
                                       pl.designs[k][1], pl.designs[k][2])
                else:
                    submit(("data", datakey), task_collect, *pl.data[datakey])
            for fut in ac:
                tag = tags.pop(fut.key)
                if fut.status != "finished":
                    exc = fut.exception()
                    msg = f"{tag[0]} task {tag[1:]} failed: {type(exc).__name__}: {exc}"
                    failures.append(msg[:300])
                    log.error(msg)
                    continue
                res = fut.result()
                if tag[0] == "data":
                    datakey = tag[1]
                    d = out / "designs" / datakey
                    atomic_write_bytes(d / "theta.npz", res["theta.npz"])
                    atomic_write_bytes(d / "reduction.json", res["reduction.json"])
                    log.info("data %s collected and reduced in %.1f s", datakey, res["wall_s"])
                    for k in sorted(need_designs, key=lambda k: (order[k], k)):
                        if pl.designs[k][0] == datakey:
                            submit(("design", k), task_design, res, pl.designs[k][1],
                                   pl.designs[k][2])
                elif tag[0] == "design":
                    k = tag[1]
                    if res["controller"] is not None:
                        atomic_write_json(out / "designs" / f"{k}.json", res["controller"])
                        controllers[k] = res["controller"]
                        log.info("design %s in %.1f s", k, res["wall_s"])
                    else:
                        atomic_write_bytes(out / "designs" / f"{k}.error",
                                           res["error"].encode())
                        design_errors[k] = res["error"]
                        log.warning("design %s failed: %s", k, res["error"])
                    submit_runs(k)
                else:
                    _, path, scn, ctrl = tag
                    if res["run"]:
                        atomic_write_bytes(out / "runs" / path.name, res["run"])
                    _write_row(path, res["row"])
                    log.info("run %s / %s: %s, max |e_y| %s m, wall %.2f s", scn, ctrl,
                             res["row"].get("stop_reason"), res["row"].get("ey_max_m"),
                             res["row"].get("wall_s", float("nan")))
                    if bar is not None:
                        bar.update(1)

        client, cluster = _client(workers, scheduler) if todo else (None, None)
        bar = None
        failures: list[str] = []
        try:
            if progress:
                from tqdm import tqdm

                bar = tqdm(total=len(pl.runs), initial=n_done, unit="run", dynamic_ncols=True,
                           desc=st.name)
            if client is not None:
                log.info("dask: %s (%d workers)", scheduler or "LocalCluster",
                         len(client.scheduler_info().get("workers", {})))
            if client is not None:
                _drive(client, as_completed)
        finally:
            if bar is not None:
                bar.close()
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()
        rows = read_rows(out)
        wall = time.perf_counter() - t_start
        summary = summarize(rows, st, wall_s=wall, failures=failures,
                            ran=len(todo), skipped=n_done, runs_dir="runs" if save_runs else None)
        if report is not None:
            report(folder.staging, rows, summary, runs_dir="runs" if save_runs else None)
        else:
            atomic_write_json(folder.staging / "summary.json", summary)
        folder.commit(extra={"rows": len(rows)})
        log.info("done: %d rows, %.1f s, %d failures", len(rows), wall, len(failures))
    return summary
