"""A certificate no file can fake (#14 items 1-3) and the residual-aware certificates (#11)."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from lpv_synthetic import synthetic_theta
from lpvlane.errors import CertificateError, ConfigError, InfeasibleError, ParameterError
from lpvlane.lpv.reduction import build_reduction, check_theta_data
from lpvlane.synthesis import SynthesisSettings
from lpvlane.synthesis.export import (controller_dict, load_controller, verify_controller_json)
from lpvlane.synthesis.certified import design_certified
from lpvlane.synthesis.residual import coverage_of
from lpvlane.vehicle import lane_keeping_lpv, load_vehicle, theta_from


@pytest.fixture(scope="module")
def setup():
    theta = synthetic_theta(seed=0, n_runs=2, duration_s=60.0)[0]
    red = build_reduction(theta, m=3, full_candidates=False).summary
    veh = load_vehicle("bmw_320i")
    lpv = lane_keeping_lpv(veh)
    d = design_certified("lpv-reduced", red, lpv, SynthesisSettings(), theta, None,
                         with_alpha_max=False, invariant=False)
    data = json.loads(json.dumps(controller_dict(d, veh, red, theta_data=theta)))
    return {"theta": theta, "red": red, "veh": veh, "lpv": lpv, "d": d, "data": data}


def test_honest_file_verifies_with_full_coverage(setup):
    data = setup["data"]
    assert data["schema"] == "lpvlane.controller/2"
    rep = verify_controller_json(data)
    assert rep.certified, rep.reasons
    assert data["certificate"]["coverage_collected"] == 1.0
    assert coverage_of(data, setup["theta"]) == 1.0
    assert data["residual"]["n_product_vertices"] == 4 * 4
    assert data["certificate"]["residual"]["lmi_count"] == 4 * 10


def _forge(data, how):
    bad = copy.deepcopy(data)
    if how == "flip_gains_and_margin":
        for k in bad["gains"]:
            k[0] = [-v for v in k[0]]
        bad["certificate"]["margin"] = -1e12
    elif how == "negative_alpha":
        bad["alpha"] = -200.0
    elif how == "empty_vertices":
        bad["polytope"]["vertices_theta"] = []
    elif how == "reversed_vertices_eta":
        bad["polytope"]["vertices_eta"] = bad["polytope"]["vertices_eta"][::-1]
    elif how == "normalization_x10":
        bad["normalization"]["scale"] = [10 * s for s in bad["normalization"]["scale"]]
    elif how == "shrunk_residual_box":
        bad["residual"]["lower"] = [0.5 * v for v in bad["residual"]["lower"]]
        bad["residual"]["upper"] = [0.5 * v for v in bad["residual"]["upper"]]
    elif how == "shrunk_box_and_data_range":
        for key in ("lower", "upper", "data_lower", "data_upper"):
            bad["residual"][key] = [0.5 * v for v in bad["residual"][key]]
    elif how == "tiny_gain_bound":
        bad["settings"]["gain_bound_rad"] = 1e-6
    elif how == "negative_stiffness_vertex":
        bad["polytope"]["vertices_theta"][0][1] = -70e3
    elif how == "vehicle_mass":
        bad["vehicle"]["mass_kg"] = -1500.0
    elif how == "scaled_P":
        bad["P"] = [[1e-6 * v for v in row] for row in bad["P"]]
    return bad


FORGERIES = ("flip_gains_and_margin", "negative_alpha", "empty_vertices",
             "reversed_vertices_eta", "normalization_x10", "shrunk_residual_box",
             "shrunk_box_and_data_range", "tiny_gain_bound", "negative_stiffness_vertex",
             "vehicle_mass", "scaled_P")


@pytest.mark.parametrize("how", FORGERIES)
def test_forged_controller_rejected_by_verify_and_load(setup, how):
    bad = _forge(setup["data"], how)
    try:
        rep = verify_controller_json(bad)
    except ConfigError:
        pass  # structurally malformed: one-line error
    else:
        assert not rep.certified and rep.reasons
    with pytest.raises((CertificateError, ConfigError)):
        load_controller(bad)


def test_schema_1_files_are_read(setup):
    old = copy.deepcopy(setup["data"])
    old["schema"] = "lpvlane.controller/1"
    for key in ("residual",):
        old.pop(key)
    old["certificate"].pop("coverage_collected")
    assert verify_controller_json(old).certified
    old["schema"] = "lpvlane.controller/9"
    with pytest.raises(ConfigError, match="schema"):
        verify_controller_json(old)


def test_inaccurate_fallback_with_tiny_gain_bound_is_never_certified(setup):
    s = SynthesisSettings(gain_bound_rad=1e-6, solvers=("SCS",), scs_max_iters=500)
    with pytest.raises((InfeasibleError, CertificateError)):
        design_certified("lpv-reduced", setup["red"], setup["lpv"], s, setup["theta"], None,
                         with_alpha_max=False, invariant=False)


def _physical(n=200, seed=0):
    rng = np.random.default_rng(seed)
    return theta_from(rng.uniform(15, 30, n), rng.uniform(60e3, 80e3, n),
                      rng.uniform(50e3, 66e3, n))


@pytest.mark.parametrize("case, match", [
    ("constant", "spread"), ("negative_cf", r"2C_f"), ("ratio", r"2C_f/V_x"),
    ("few", "samples"), ("l4", "columns l"), ("rank", "rank"), ("zero_speed", "V_x")])
def test_reduce_rejects_degenerate_data(case, match):
    th = _physical()
    if case == "constant":
        th = np.tile(th[0], (200, 1))
    elif case == "negative_cf":
        th[:, 1] *= -1.0
        th[:, 2] *= -1.0
    elif case == "ratio":
        th[5, 2] *= 1.01
    elif case == "few":
        th = th[:10]
    elif case == "l4":
        th = th[:, :4]
    elif case == "rank":
        th = theta_from(np.linspace(15, 30, 200), np.full(200, 70e3), np.full(200, 60e3))
    elif case == "zero_speed":
        th[3, 0] = 0.0
    with pytest.raises(ParameterError, match=match):
        if case == "rank":
            check_theta_data(th, m=3, physical=True)
        else:
            check_theta_data(th, m=3 if case != "l4" else None, physical=True)
    if case not in ("l4",):
        with pytest.raises(ParameterError):
            build_reduction(th, m=3, full_candidates=False)


def test_cli_verify_exit_codes(setup, tmp_path, capsys):
    from lpvlane.cli import main

    good = tmp_path / "good.json"
    good.write_text(json.dumps(setup["data"]))
    assert main(["verify", str(good)]) == 0
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(_forge(setup["data"], "shrunk_residual_box")))
    assert main(["verify", str(bad)]) == 1
    out = capsys.readouterr().out
    assert "residual box is smaller" in out and "certified = False" in out


def test_m_auto_table_row(setup):
    from lpvlane.experiments.reduce import choose_m_by_certificate, m_table_text

    sel = choose_m_by_certificate(setup["theta"], m_values=(3,))
    row = sel["table"][0]
    assert row["feasible"] and sel["chosen_m"] == 3
    assert row["eta_vertices"] == 4 and row["product_vertices"] == 16 and row["lmis"] == 40
    assert row["coverage_collected"] == 1.0 and row["alpha_max"] >= 0.5
    assert row["certified_gain_rad"] <= 0.5 * (1 + 1e-6)
    assert "chosen m = 3" in m_table_text(sel)



def test_fixed_gain_reanalysis_certifies_the_product_set_when_the_own_P_fails(setup):
    """A design whose own P does not hold on the product set (here: replaced by a P that
    fails there) gets a new P for the SAME gains from a fixed-gain analysis over the product
    set; coverage is then 1, the gains are untouched and the file re-verifies in numpy."""
    from lpvlane.synthesis.residual import (CERTIFY_MARGINS, _reanalyse_on_product,
                                            attach_certificates, certify_product)

    d = copy.deepcopy(setup["d"])
    lpv, theta, red = setup["lpv"], setup["theta"], setup["red"]
    ps = setup["d"].extra["product_set"]
    Ap, Bp, _ = lpv.evaluate(ps.vertices_theta)
    d.P = np.diag([1.0, 1.0, 1.0, 1.0]) * float(np.trace(d.P)) / 4.0
    own = certify_product(ps, Ap, Bp, d.gains, d.P, d.tau, d.alpha, d.gamma,
                          state_scale=d.settings.state_scale,
                          margin=d.settings.certificate_margin)
    assert not own.certified  # precondition: the own-P check fails on every box
    for key in ("product_set", "residual_report", "coverage_collected", "witnesses"):
        d.extra.pop(key, None)
    gains = d.gains.copy()
    _reanalyse_on_product(d, red, lpv, theta, CERTIFY_MARGINS)
    assert d.extra.get("residual_P_source") == "fixed-gain analysis over the product set"
    np.testing.assert_array_equal(d.gains, gains)
    assert d.extra["residual_report"].certified and d.certificate.certified
    # the coverage step of attach_certificates with the new P: every collected sample
    d.certified = True
    attach_certificates(d, red, lpv, theta)
    assert d.certified and d.extra["coverage_collected"] == 1.0
    data = json.loads(json.dumps(controller_dict(d, setup["veh"], red, theta_data=theta)))
    rep = verify_controller_json(data)
    assert rep.certified, rep.reasons
