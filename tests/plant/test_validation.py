"""The validate-plant checks on the shortened manoeuvre set (same code as the CLI)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

# No importorskip: the test extra installs the peer (lpvlane[validation]), so a missing peer
# is a failure, never a silent skip.
import vehiclemodels  # noqa: E402,F401

from lpvlane.plant import VehiclePlant  # noqa: E402
from lpvlane.plant import commonroad_peer as cp  # noqa: E402
from lpvlane.plant.validation import cli_validate_plant  # noqa: E402


def test_roll_sign_of_peer_in_left_turn() -> None:
    veh, tyre, settings, p = cp.matched_models()
    n = 150
    rate = np.zeros(n)
    rate[10:20] = 0.3
    run = cp.run_peer(p, 15.0, rate, np.zeros(n), 0.01)
    assert run.result["yaw_rate_radps"][-1] > 0 and run.result["roll_rad"][-1] > 0
    ours = VehiclePlant(veh, tyre, settings)
    ours.reset(speed_mps=15.0)
    res = ours.simulate((rate, np.zeros(n)), n * 0.01, 0.01)
    assert res["steer_rad"][-1] == pytest.approx(run.result["steer_rad"][-1], rel=1e-6)


def test_matched_tyre_equals_commonroad_tyre() -> None:
    from vehiclemodels.utils import tire_model as tm

    from lpvlane.vehicle.tyre import lateral_force, longitudinal_force

    p = cp.peer_parameters()
    ty = cp.tyre_from_peer(p)
    for alpha in (-0.1, -0.01, 0.02, 0.15):
        fy0, mu = tm.formula_lateral(-alpha, 0.0, 3000.0, p.tire)  # TYDEX slip angle
        fy = tm.formula_lateral_comb(-0.03, -alpha, 0.0, mu, 3000.0, fy0, p.tire)
        assert lateral_force(ty, 3000.0, alpha, 0.03) == pytest.approx(fy, rel=1e-9)
        fx0 = tm.formula_longitudinal(-0.03, 0.0, 3000.0, p.tire)
        fx = tm.formula_longitudinal_comb(-0.03, -alpha, fx0, p.tire)
        assert longitudinal_force(ty, 3000.0, 0.03, alpha) == pytest.approx(fx, rel=1e-9)


def test_validate_plant_quick(tmp_path, capsys) -> None:
    out = tmp_path / "vp.json"
    code = cli_validate_plant(SimpleNamespace(json=str(out), quick=True))
    report = json.loads(out.read_text())
    assert {"rows", "all_pass"} <= set(report)
    assert all({"check", "signal", "value", "limit", "pass"} <= set(r) for r in report["rows"])
    checks = {r["check"] for r in report["rows"]}
    assert {"steady_circle_80m_60kmh", "step_steer_80kmh", "sine_with_dwell_80kmh",
            "braking_in_turn_60kmh", "linearisation_20mps", "understeer_gradient_20mps",
            "roll_gradient_20mps"} <= checks
    failing = [r for r in report["rows"] if not r["pass"]]
    assert code == (1 if failing else 0)
    assert all("diagnosis" in r for r in failing if r["limit"] == 0.10)
    assert report["all_pass"], capsys.readouterr().out
