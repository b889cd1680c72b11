"""`lpvlane simulate` success path, in process: controller.json -> run file -> metrics."""

from __future__ import annotations

import numpy as np
import pytest

from lpvlane.cli import main
from lpvlane.plant import SimResult
from lpvlane.sim import run_metrics


def test_cli_simulate_writes_the_run_and_prints_its_metrics(j_tight, j_dir, tmp_path, capsys):
    red, rd, d, ctrl = j_tight
    path = j_dir / f"reduced-{rd['polytope']['type']}.json"
    out = tmp_path / "run.parquet"
    assert main(["simulate", str(path), "--road", "interchange", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    res = SimResult.from_parquet(out)
    assert f"wrote {out} ({len(res)} rows)" in text
    m = run_metrics(res)
    assert not m["left_lane"] and m["stop_reason"] == "road_end"
    assert "road_end" in text  # the metrics table (its layout belongs to the report code)
    assert res.meta["design"] == "lpv-reduced"
    assert res["s_m"][-1] > 700.0 and np.all(np.isfinite(res["steer_cmd_rad"]))
    # the run was scheduled by the controller in the file
    vx, cf, cr = res["vx_mps"], res["cf_sched_nprad"], res["cr_sched_nprad"]
    xi = ctrl.xi(np.column_stack([vx, cf, cf / vx, cr, cr / vx]))
    np.testing.assert_allclose(res["xi_min"], xi.min(axis=1), atol=1e-12)
    csv = tmp_path / "run.csv"
    assert main(["simulate", str(path), "--road", "interchange", "--out", str(csv)]) == 0
    assert csv.read_text().splitlines()[0].split(",")[:2] == ["t_s", "x_m"]
