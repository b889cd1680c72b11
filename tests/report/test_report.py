"""report.html in a real headless Chromium, its banners and sections, and `lpvlane plot`."""

from __future__ import annotations

import html
import json
import shutil

import numpy as np
import pytest
from matplotlib.image import imread

from lpvlane.atomic import atomic_write_json
from lpvlane.cli import main
from lpvlane.report.build import build_report
from lpvlane.report.figures import steering_marks
from lpvlane.report.html import banners

from browser import check_page, chromium_path  # noqa: I001 - test helper next to this file

FIGURES = ("vm.png", "theta_reconstruction.png", "eta_polytope.png", "trajectories.png",
           "ey.png", "steer.png", "scheduling.png", "speed_roll.png")


def test_report_loads_in_chromium(report_dir, tmp_path):
    # Not a skip: CI installs chromium (.ci/run); without it this is a failure.
    assert chromium_path(), "chromium missing: apt-get install -y chromium (see .ci/run)"
    page = check_page(report_dir / "report.html", screenshot=tmp_path / "report.png")
    assert page["errors"] == [], page["errors"]
    srcs = [i["src"] for i in page["images"]]
    assert sorted(s.split("/")[-1] for s in srcs) == sorted(FIGURES)
    for img in page["images"]:
        assert img["complete"] and img["width"] > 300 and img["height"] > 200, img
    assert (tmp_path / "report.png").stat().st_size > 50_000


def test_chromium_check_fails_on_a_missing_image(report_dir, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(report_dir, broken)
    (broken / "figures" / "steer.png").unlink()
    page = check_page(broken / "report.html")
    assert any("steer.png" in e or "ERR_FILE_NOT_FOUND" in e for e in page["errors"])
    assert [i["src"] for i in page["images"] if i["width"] == 0] == ["figures/steer.png"]


def test_figures_decode(report_dir):
    for name in FIGURES:
        img = imread(report_dir / "figures" / name)
        assert img.ndim == 3 and img.shape[0] > 200 and np.ptp(img) > 0, name


def test_page_sections_and_settings(report_dir, results):
    page = html.unescape((report_dir / "report.html").read_text())
    # settings block shows the synthesis values used, not {}
    assert '"gain_bound_rad": 0.5' in page and '"cost_state_weights"' in page
    assert "interchange (interchange-left" in page  # the road named as the CLI does
    assert "LTI at constant cruise speed" in page or "no speed control" in page


def test_banners(results):
    quick = dict(results, settings=dict(results["settings"],
                                        collect={"n_roads": 2, "road_length_m": 1500.0}))
    from lpvlane.experiments.collect import QUICK_COLLECT
    from lpvlane.experiments.config import settings_dict

    quick["settings"]["collect"] = settings_dict(QUICK_COLLECT)
    assert any("--quick run" in b for b in banners(quick))
    assert not any("--quick run" in b for b in banners(results))
    outside = dict(results, runs={"lpv_reduced": {"samples_outside_polytope": 12,
                                                   "control_steps": 100}})
    text = " ".join(banners(outside))
    assert "12 of 100 scheduling samples left the polytope" in text
    clean = dict(results, runs={"lti": {"samples_outside_polytope": 0}})
    assert not any("polytope" in b for b in banners(clean))


def test_campaign_and_suite_appear_when_present(report_dir, results, tmp_path):
    page = (report_dir / "report.html").read_text()
    assert "Campaign" in page and "33.3" in page
    assert 'href="suite/suite_report.html"' in page
    # and only when present
    from lpvlane.report.html import write_report

    bare = write_report(tmp_path, results, {})
    text = bare.read_text()
    assert "Campaign" not in text and "Scenario suite" not in text


def test_steering_marks_are_the_largest_separated_differences(report_dir):
    from lpvlane.plant import SimResult

    a = SimResult.read(report_dir / "runs" / "lti.parquet")
    b = SimResult.read(report_dir / "runs" / "lpv_reduced.parquet")
    marks = steering_marks(a, b)
    assert len(marks) == 3 and marks == sorted(marks)
    assert min(np.diff(marks)) >= 40.0
    diff = np.abs(np.interp(a["s_m"], b["s_m"], b["steer_rad"]) - a["steer_rad"])
    k = int(np.argmax(diff))
    assert min(abs(m - a["s_m"][k]) for m in marks) < 1e-9  # the largest one is marked


def test_cli_plot(report_dir, tmp_path, capsys):
    runs = [str(report_dir / "runs" / f"{n}.parquet") for n in ("lti", "lpv_reduced")]
    out = tmp_path / "cmp.png"
    assert main(["plot", *runs, "--out", str(out), "--x", "t"]) == 0
    assert imread(out).shape[0] > 500
    # never silently overwritten; --force does
    assert main(["plot", *runs, "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["plot", *runs, "--out", str(out), "--force"]) == 0
    # a CSV run (simulate --out run.csv) reads back column for column
    from lpvlane.plant import SimResult

    res = SimResult.read(runs[0])
    res.to_csv(tmp_path / "lti.csv")
    back = SimResult.read(tmp_path / "lti.csv")
    assert back.names == res.names and np.allclose(back["e_y_m"], res["e_y_m"], rtol=1e-9)
    assert main(["plot", str(tmp_path / "lti.csv"), "--out", str(tmp_path / "csv.svg")]) == 0
    # bad inputs: one line each
    bad = tmp_path / "x.json"
    bad.write_text("{}")
    for argv in (["plot", str(bad), "--out", str(tmp_path / "a.png")],
                 ["plot", runs[0], "--out", str(tmp_path / "a.txt")],
                 ["plot", str(tmp_path / "none.parquet"), "--out", str(tmp_path / "b.png")]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1, err


def test_cli_simulate_refuses_to_overwrite_and_warns(report_dir, tmp_path, capsys):
    ctrl = str(report_dir / "controllers" / "lpv_reduced.json")
    out = tmp_path / "run.parquet"
    out.write_bytes(b"old")
    assert main(["simulate", ctrl, "--out", str(out)]) == 2
    assert out.read_bytes() == b"old" and "--force" in capsys.readouterr().err
    fig = tmp_path / "run.png"
    assert main(["simulate", ctrl, "--out", str(out), "--force", "--figures", str(fig)]) in (0, 1)
    text = capsys.readouterr()
    assert "max |steering angle|" in text.out and " deg" in text.out and " m\n" in text.out
    assert imread(fig).shape[0] > 500
    m = json.loads((report_dir / "results.json").read_text())["runs"]["lpv_reduced"]
    if m["samples_outside_polytope"] > 0:
        assert "left the polytope" in text.err


def test_report_checks_the_suite_folder_first(report_dir, tmp_path, capsys):
    from lpvlane.errors import ConfigError

    before = (report_dir / "report.html").stat().st_mtime_ns
    with pytest.raises(ConfigError, match="suite folder"):
        build_report(report_dir, suite_dir=tmp_path / "nope")
    assert (report_dir / "report.html").stat().st_mtime_ns == before
    # the command refuses folders that are not a complete reproduce run, in one line
    assert main(["report", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "empty" in err
