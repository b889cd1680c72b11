"""`lpvlane design` end to end on synthetic data (lti: fast)."""

from __future__ import annotations

import json
import warnings

import numpy as np

from synthesis_data import make_reduction, make_theta
from lpvlane.cli import main
from lpvlane.synthesis import verify_controller_json


def test_cli_design_lti_writes_verifiable_controller(tmp_path, capsys):
    th = make_theta(200, seed=3)
    red = make_reduction(th, polytope="box")
    red["data_file"] = "theta.npz"
    np.savez(tmp_path / "theta.npz", theta=th)
    (tmp_path / "reduction.json").write_text(json.dumps(red))
    out = tmp_path / "controller.json"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["design", str(tmp_path / "reduction.json"), "--out", str(out),
                   "--design", "lti"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "certified" in text and "alpha_max" in text
    data = json.loads(out.read_text())
    assert data["design"] == "lti" and len(data["gains"]) == 1
    assert verify_controller_json(out).certified
    # the design's own preview (default on) is printed as stored
    own = data["feedforward"]["preview_s"]
    assert f"own preview [s] (design vehicle)  {own:.4g}" in text
    # the invariant printed is the one the file stores (and `lpvlane verify` re-checks)
    rows = dict(line.split("  ", 1) for line in text.splitlines() if line.startswith("invariant"))
    inv = data["invariant"]
    assert rows["invariant |e_y| <= [m]"].strip() == f"{inv['e_y_max_m']:.4g}"
    assert rows["invariant |e_yL| <= [m]"].strip() == f"{inv['e_yL_max_m']:.4g}"
