import json
from pathlib import Path

import numpy as np
import pytest

from lpvlane.cli import main
from lpvlane.errors import ConfigError
from lpvlane.experiments.reduce import run_reduce
from lpvlane.lpv import build_reduction, load_reduction, write_reduction
from lpvlane.vehicle import lane_keeping_lpv, vehicle


@pytest.fixture(scope="module")
def cli_run(theta_npz, tmp_path_factory):
    out = tmp_path_factory.mktemp("reduce")
    rc = main(["reduce", str(theta_npz), "--out", str(out / "reduction.json"),
               "--figures", str(out / "figs")])
    return rc, out


def test_cli_writes_contract(cli_run, theta_npz, capsys):
    rc, out = cli_run
    assert rc == 0
    data = json.loads((out / "reduction.json").read_text())
    assert data["schema"] == "lpvlane.reduction/1" and data["l"] == 5 and data["m"] == 3
    # the data file is named relative to reduction.json and pinned by its hash (#14 item 7)
    assert (out / data["data_file"]).resolve() == Path(theta_npz).resolve()
    assert len(data["data_sha256"]) == 64
    assert np.array(data["U_s"]).shape == (5, 3)
    p = data["polytope"]
    assert p["type"] == "tight-simplex" and p["samples_outside"] == 0
    assert np.array(p["vertices_eta"]).shape == (4, 3)
    assert np.array(p["vertices_theta"]).shape == (4, 5)
    assert p["volume"] < p["box_volume"]
    c = data["candidates"]
    assert c["reduced_total"] == 70 and c["full_total"] == 906192
    assert len(c["per_candidate_outside_fraction"]) == 70
    for key in ("normalization", "singular_values", "v_m", "reconstruction_error",
                "eta_box", "theta_box", "theta_mean", "n_samples"):
        assert key in data
    for name in ("vm.png", "theta_reconstruction.png", "eta_polytope.png"):
        assert (out / "figs" / name).stat().st_size > 1000


def test_load_reduction_round_trip(cli_run, theta_npz):
    _, out = cli_run
    red = load_reduction(out / "reduction.json")
    theta = np.load(theta_npz)["theta"]
    eta = red.eta_of_theta(theta)
    xi = red.membership.coords_batch(eta)
    assert red.membership.outside_count == 0 and xi.min() >= 0
    assert np.allclose(red.membership.point(xi), eta, atol=1e-9)
    assert np.allclose(red.vertices_theta, red.summary["polytope"]["vertices_theta"])
    assert np.allclose(red.theta_hat(red.vertices_eta), red.vertices_theta)
    xi0 = red.xi_of_theta(theta[0])
    assert xi0.shape == (4,) and abs(xi0.sum() - 1) < 1e-12
    a, b, e = red.vertex_models(lane_keeping_lpv(vehicle("bmw_320i")))
    assert a.shape == (4, 4, 4) and b.shape == (4, 4, 1) and e.shape == (4, 4, 2)


@pytest.mark.parametrize("kind,n_vert", [("box", 8), ("corner-simplex", 4)])
def test_other_polytopes(theta_data, tmp_path, kind, n_vert):
    red = build_reduction(theta_data, polytope=kind, normalization="zscore",
                          full_candidates=False)
    p = write_reduction(tmp_path / "r.json", red)
    back = load_reduction(p)
    assert back.polytope.kind == kind and back.vertices_eta.shape == (n_vert, 3)
    assert back.summary["polytope"]["samples_outside"] == red.summary["polytope"][
        "samples_outside"]
    if kind == "corner-simplex":
        assert red.summary["polytope"]["samples_outside"] > 0  # paper's simplex cuts data
    assert back.summary["candidates"]["full_nondegenerate"] is None


def test_run_reduce_threshold(theta_npz):
    res = run_reduce(theta_npz, None, v_threshold=0.999, full_candidates=False)
    assert res.reduction.m >= 3 and "v_m" in res.text


def test_bad_inputs(tmp_path):
    with pytest.raises(ConfigError):
        load_reduction(tmp_path / "missing.json")
    (tmp_path / "x.json").write_text('{"schema": "other"}')
    with pytest.raises(ConfigError):
        load_reduction(tmp_path / "x.json")
    assert main(["reduce", str(tmp_path / "none.npz"), "--out", str(tmp_path / "r.json")]) == 2
