"""lpvlane evaluate: LocalCluster, an external dask scheduler/worker, resume after SIGKILL,
bad-input one-liners. One small suite; its designs are made once and copied (content-hashed)."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from lpvlane.errors import ConfigError, LpvlaneError
from lpvlane.experiments.suite import load_suite
from lpvlane.experiments.suite_run import evaluate, read_rows
from lpvlane.report.suite_report import write_suite_report

SUITE = """
name = "tiny"
[design]
collect = { n_roads = 1, road_length_m = 1000.0 }
reduce = { m = 1, polytope = "box" }  # 2 vertices: quick designs
[loop]
max_duration_s = 60
[defaults]
controllers = ["lti", "lpv-reduced"]
speed = { mode = "constant", kph = 60 }

[[scenario]]
name = "arc-left"
road = { kind = "arc", radius_m = 150, direction = "left", angle_deg = 40, transition_m = 30, approach_m = 60, exit_m = 80 }

[[matrix]]
road = [{ kind = "lane-change", offset_m = 3.5, length_m = 80, approach_m = 50, exit_m = 80 }]
sensing = [{ camera_latency_s = 0.05 }, { camera_noise_m = 0.02 }]
"""
BIN = Path(sys.executable).parent


def _rows(d: Path) -> pd.DataFrame:
    return read_rows(d).drop(columns=["wall_s"])


@pytest.fixture(scope="module")
def suite_file(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("suite") / "tiny.toml"
    p.write_text(SUITE)
    return p


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def dask_cluster():
    """A real `dask scheduler` and two `dask worker` processes (random free port)."""
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    kw = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    procs = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port",
                               str(port), "--no-dashboard"], **kw)]
    for _ in range(2):
        procs.append(subprocess.Popen([str(BIN / "dask"), "worker", addr, "--nworkers", "1",
                                       "--nthreads", "1", "--no-dashboard"], **kw))
    try:
        yield addr, procs
    finally:
        for p in procs:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(10)


@pytest.fixture(scope="module")
def first(suite_file, tmp_path_factory, dask_cluster) -> Path:
    """The suite on a LocalCluster of 2 processes (designs made here, reused below)."""
    out = tmp_path_factory.mktemp("eval") / "a"
    evaluate(suite_file, out, workers=2, progress=False, report=write_suite_report)
    return out


def _with_designs(first: Path, out: Path) -> Path:
    shutil.copytree(first / "designs", out / "designs")
    return out


def test_local_cluster(first):
    rows = read_rows(first)
    assert len(rows) == 6 and set(rows["controller"]) == {"lti", "lpv-reduced"}
    for col in ("scenario", "family", "road_kind", "vehicle", "camera_latency_s", "stop_reason",
                "left_lane", "samples_outside_polytope", "wall_s", "ey_max_m", "spun_out"):
        assert col in rows
    assert (rows["stop_reason"] == "road_end").all()
    assert (rows["ey_max_m"] < 0.5).all()
    import json

    summary = json.loads((first / "summary.json").read_text())
    assert summary["rows"] == 6 and summary["baseline"] == "lti"
    assert summary["controllers"]["lpv-reduced"]["compared"] == 3
    assert set(summary["families"]) == {"arc", "lane-change"}
    page = (first / "report.html").read_text()
    assert "figures/suite_ey_max.png" in page and (first / "figures/suite_win_rate.png").is_file()
    assert len(list((first / "designs").glob("*.json"))) == 2  # one data set, two designs
    assert "versions" in (first / "evaluate.log").read_text()


def test_external_scheduler_lost_worker_same_rows(first, suite_file, tmp_path, dask_cluster):
    import threading

    addr, procs = dask_cluster
    out = _with_designs(first, tmp_path / "b")
    done: list = []
    th = threading.Thread(target=lambda: done.append(
        evaluate(suite_file, out, scheduler=addr, progress=False)))
    th.start()
    t0 = time.time()  # kill one of the two workers as soon as the first row is written
    while time.time() - t0 < 60 and not list((out / "rows").glob("*.parquet")):
        time.sleep(0.02)
    os.killpg(procs[1].pid, signal.SIGKILL)
    th.join(120)
    assert done and not done[0]["task_failures"]
    # the surviving remote worker finished the suite; rows equal the LocalCluster's
    pd.testing.assert_frame_equal(_rows(out), _rows(first))


def test_resume_after_sigkill(first, suite_file, tmp_path, dask_cluster):
    addr = dask_cluster[0]
    # Kill the command as soon as its first row is on disk. A run takes ~0.1 s, so on a fast
    # machine all six can land before the kill: then try again in a fresh folder (the test
    # needs a partial folder; at most three attempts).
    for attempt in range(3):
        out = _with_designs(first, tmp_path / f"c{attempt}")
        cmd = [str(BIN / "lpvlane"), "evaluate", str(suite_file), "--out", str(out),
               "--scheduler", addr, "--no-progress"]
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)
        try:
            t0 = time.time()
            while time.time() - t0 < 60 and not list((out / "rows").glob("*.parquet")):
                time.sleep(0.005)
        finally:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(10)
        partial = len(list((out / "rows").glob("*.parquet")))
        if 1 <= partial < 6:
            break
    assert 1 <= partial < 6, f"{partial} rows before the kill in each of 3 attempts"
    summary = evaluate(suite_file, out, scheduler=addr, progress=False)
    assert summary["this_invocation"]["runs_skipped_as_done"] == partial
    pd.testing.assert_frame_equal(_rows(out), _rows(first))
    again = evaluate(suite_file, out, scheduler=addr, progress=False, report=None)
    assert again["this_invocation"]["runs_executed"] == 0


@pytest.mark.parametrize("edit,match", [
    (('name = "arc-left"', 'name = "arc-left"\nspeeed = 3'),
     r"\[\[scenario\]\] #1: unknown key\(s\) \['speeed'\]"),
    (("radius_m = 150,", "radius_m = '150',"),
     r"scenario 'arc-left', key 'road'.*road.radius_m = '150' has the wrong type"),
    (('kind = "arc"', 'kind = "spiral"'), r"scenario 'arc-left'.*road.kind = 'spiral' is unknown"),
    (('kind = "arc", radius_m = 150, direction = "left", angle_deg = 40, transition_m = 30, '
      'approach_m = 60, exit_m = 80', 'kind = "xodr", path = "missing.xodr"'),
     r"scenario 'arc-left', key 'road'.*missing.xodr"),
    (('kph = 60', 'kph = 150'), r"scenario 'arc-left', key 'speed'.*not drivable.*exceeds"),
    (('["lti", "lpv-reduced"]', '["lti", "lpv-magic"]'),
     r"key 'controllers'.*'lpv-magic' is neither a design name"),
    (('sensing = [{ camera_latency_s = 0.05 }', 'sensing = [{ camera_latency = 0.05 }'),
     r"key 'sensing'.*unknown key\(s\) \['camera_latency'\]"),
])
def test_bad_input_one_line_nothing_runs(tmp_path, edit, match):
    p = tmp_path / "bad.toml"
    text = SUITE.replace(*edit, 1)
    assert text != SUITE
    p.write_text(text)
    with pytest.raises(LpvlaneError, match=match) as exc:
        evaluate(p, tmp_path / "out", workers=1, progress=False)
    assert "\n" not in str(exc.value) and str(p) in str(exc.value)
    assert not (tmp_path / "out").exists()


def test_grip_scale_tightens_the_friction_check(tmp_path):
    p = tmp_path / "grip.toml"
    p.write_text(SUITE.replace('kph = 60', 'kph = 100').replace(
        '[[scenario]]', '[[scenario]]\nvehicle = { preset = "bmw_320i", tyre_friction_scale = 0.6 }'))
    with pytest.raises(ConfigError, match=r"arc-left.*not drivable.*mu_y 0.59"):
        load_suite(p)
    p.write_text(SUITE.replace('kph = 60', 'kph = 100'))
    assert len(load_suite(p).scenarios) == 3  # dry grip: the same speed is fine


def test_scheduling_and_feedforward_pass_through(tmp_path):
    from lpvlane.experiments.suite import build_loop

    p = tmp_path / "ff.toml"
    p.write_text(SUITE.replace('[[scenario]]', '[[scenario]]\nscheduling = "true"\n'
                                               'feedforward = false'))
    sc = load_suite(p).scenarios[0]
    loop, cruise = build_loop({}, sc.spec, 3)
    assert loop.scheduling == "true" and loop.feedforward is False and not loop.speed_control
    assert cruise == pytest.approx(60 / 3.6) and loop.camera.seed == 3
    p.write_text(SUITE.replace('[[scenario]]', '[[scenario]]\nfeedforward = "no"'))
    with pytest.raises(ConfigError, match=r"scenario 'arc-left'.*feedforward = 'no'"):
        load_suite(p)


def test_report_must_be_a_writer(tmp_path):
    from lpvlane.errors import ParameterError

    with pytest.raises(ParameterError, match="report = True is invalid"):
        evaluate("standard", tmp_path / "out", workers=1, progress=False, report=True)
    assert not (tmp_path / "out").exists()
