"""End to end: `lpvlane reproduce --quick` and the results.json contract."""

import json

import pytest

from lpvlane.cli import main

M_KEYS = ("ey_rms_m", "ey_max_m", "ey_curve_rms_m", "epsi_rms_rad", "steer_max_rad",
          "steer_rate_max_radps", "roll_max_rad", "ay_max_mps2", "left_lane",
          "samples_outside_polytope", "wall_s")
S_KEYS = ("vertices", "lmi_count", "compile_s", "solve_s", "alpha", "alpha_max", "gamma",
          "gamma_required", "max_eig_phi", "certified")


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    d = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--quick", "--out", str(d), "--no-progress"]) == 0
    return d


def test_results_contract(out):
    r = json.loads((out / "results.json").read_text())
    assert set(r["runs"]) == {"lti", "lpv_reduced", "lpv_reduced_estimated", "lpv_full",
                              "lti_no_speed_control", "lpv_reduced_robust", "lti_robust",
                              "lqr_scheduled"}
    # the robust designs beside the paper's (issue #10), compared with the paper's LTI
    for name in ("lpv_reduced_robust", "lti_robust", "lqr_scheduled"):
        assert r["synthesis"][name]["certified"] is True, name
        assert isinstance(r["comparison"][f"ey_rms_reduction_{name}_pct"], float)
    # the paper's mode: true stiffness, pure state feedback; the extra run uses the estimate
    loop = r["settings"]["loop"]
    assert loop["scheduling"] == "true" and loop["feedforward"] is False
    for name, m in r["runs"].items():
        for k in M_KEYS:
            assert k in m, (name, k)
    for k in ("ey_rms_reduction_pct", "ey_max_reduction_pct"):
        assert isinstance(r["comparison"][k], float)
    red = r["reduction"]
    assert red["l"] == 5 and red["m"] == 3 and len(red["v_m"]) == 5
    assert red["box_vertices_full"] == 32 and red["box_vertices_reduced"] == 8
    assert red["simplex_candidates_full"] == 906192 and red["simplex_candidates_reduced"] == 70
    assert red["polytope"] == "tight-simplex" and red["polytope_vertices"] == 4
    for d in ("lti", "lpv_reduced", "lpv_full"):
        s = r["synthesis"][d]
        for k in S_KEYS:
            assert k in s, (d, k)
        assert s["certified"] is True, (d, s)
    assert r["paper"]["ey_reduction_pct_claimed"] == 30


def test_artefacts(out):
    for d in ("lti", "lpv_reduced", "lpv_full"):
        assert (out / "controllers" / f"{d}.json").exists()
    for run in ("lti", "lpv_reduced", "lpv_reduced_estimated", "lpv_full",
                "lti_no_speed_control"):
        assert (out / "runs" / f"{run}.parquet").exists()
    figs = {p.name for p in (out / "figures").glob("*.png")}
    for f in ("vm.png", "theta_reconstruction.png", "eta_polytope.png", "trajectories.png",
              "ey.png", "steer.png", "speed_roll.png"):
        assert f in figs
    page = (out / "report.html").read_text()
    assert "The paper's claim vs this run" in page and "Certificates" in page
    assert "lpv_reduced_robust" in page and "lpv-full-robust" in page  # said why it is absent
    assert (out / "reproduce.log").read_text().count("design") >= 3


def test_speed_control_reduces_roll(out):
    r = json.loads((out / "results.json").read_text())["runs"]
    assert r["lti"]["roll_max_rad"] < r["lti_no_speed_control"]["roll_max_rad"]


def test_campaign_reuses_artefacts(out):
    from lpvlane.experiments.campaign import format_rows, run_campaign

    rows = run_campaign(out, variants=({}, {"gain_bound_rad": 0.3}))
    assert len(rows) == 2 and rows[0]["variant"] == "defaults"
    for r in rows:
        assert r["lti"]["ey_rms_m"] > 0 and r["lpv_reduced"]["ey_rms_m"] > 0
    r = json.loads((out / "results.json").read_text())
    # Same settings, same data: the default row reproduces the reproduce run.
    assert rows[0]["lti"]["ey_rms_m"] == pytest.approx(r["runs"]["lti"]["ey_rms_m"], rel=1e-9)
    assert "RMS red." in format_rows(rows)
