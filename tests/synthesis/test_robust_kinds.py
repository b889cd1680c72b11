"""Robust design kinds, baselines and the certified delay margin (issue #10). Small problems."""

from __future__ import annotations

import numpy as np
import pytest

from synthesis_data import make_reduction, make_theta

from lpvlane.errors import ParameterError
from lpvlane.synthesis import SynthesisSettings, controller_dict, verify_controller_json
from lpvlane.synthesis.delay import delay_margin, recheck_delay, vertex_margin_steps
from lpvlane.synthesis.design import DESIGN_KINDS, design, vertex_models
from lpvlane.synthesis.export import load_controller
from lpvlane.vehicle import lane_keeping_lpv, load_vehicle

FAST = SynthesisSettings(delay_margin_max_s=0.04, alpha_search_max=2.0)  # short bisections


@pytest.fixture(scope="module")
def setup():
    veh = load_vehicle("bmw_320i")
    theta = make_theta(200)
    # m = 1: the eta interval's ends map to physical thetas (the synthetic corner simplex of
    # m = 3 extrapolates to V < 0, where no single gain exists)
    return veh, lane_keeping_lpv(veh), theta, make_reduction(theta, m=1)


def test_names_registered():
    for k in ("lti", "lpv-full", "lpv-reduced", "lpv-reduced-robust", "lpv-full-robust",
              "lti-robust", "lqr-scheduled"):
        assert k in DESIGN_KINDS


def test_delay_margin_certificate_and_recheck(setup):
    veh, lpv, theta, red = setup
    # physical vertices (the synthetic corner simplex extrapolates to V < 0)
    vt = theta[[np.argmin(theta[:, 0]), np.argmax(theta[:, 0]), 0]]
    A, B, E = vertex_models(lpv, vt)
    K = np.repeat(np.array([[[-0.045, -0.010, -0.275, -0.099]]]), len(vt), axis=0)
    dm = delay_margin(A, B, E, K, max_steps=4)
    assert dm.certified_steps >= 1
    assert dm.certified_steps <= min(dm.vertex_steps)      # polytope <= every frozen vertex
    assert dm.recheck_max_eig < 0
    # the numpy re-check fails for a wrong Lyapunov matrix and for a flipped gain
    assert recheck_delay(A, B, E, K, dm.certified_steps, -dm.X, 0.01, 0.05) > 0
    assert recheck_delay(A, B, E, -K, dm.certified_steps, dm.X, 0.01, 0.05) > 0
    # a destabilising gain has no margin at all
    assert vertex_margin_steps(A, B, E, -K, 3, 0.01, 0.05) == [0] * len(vt)


def test_lti_robust_one_gain_and_verify(setup):
    veh, lpv, theta, red = setup
    d = design("lti-robust", red, lpv, FAST, theta)
    assert d.kind == "lti-robust" and d.certified
    g = d.gains.reshape(-1, 4)
    assert np.allclose(g, g[0])                             # one gain at every vertex
    data = controller_dict(d, veh, red)
    assert data["design"] == "lti-robust" and data["delay_margin"] is not None
    assert verify_controller_json(data).certified
    ctrl = load_controller(data)
    assert np.allclose(ctrl.gain(theta[0]), g[0])


def test_load_verifies_a_content_once_and_a_tampered_file_again(lqr, tmp_path, monkeypatch):
    import json

    from lpvlane.errors import CertificateError
    from lpvlane.synthesis import export

    data = lqr[1]
    assert data["delay_margin"]["certified_steps"]
    path = tmp_path / "c.json"
    export.write_controller_json(data, path)
    calls = []
    real = export.verify_controller_json
    monkeypatch.setattr(export, "verify_controller_json",
                        lambda *a, **k: calls.append(1) or real(*a, **k))
    monkeypatch.setattr(export, "_VERIFIED", {})
    load_controller(path)
    load_controller(path)
    load_controller(dict(data))                      # the same content as a dict
    assert len(calls) == 1                           # verified once in this process
    # tampered after the first load: its Lyapunov matrix flipped -> verified again, rejected
    bad = json.loads(path.read_text())
    bad["delay_margin"]["X"] = (-np.array(bad["delay_margin"]["X"])).tolist()
    path.write_text(json.dumps(bad))
    with pytest.raises(CertificateError):
        load_controller(path)
    with pytest.raises(CertificateError):            # failures are not memoised
        load_controller(path)
    assert len(calls) == 3
    load_controller(path, verify=False)              # no verification asked
    assert len(calls) == 3


@pytest.fixture(scope="module")
def lqr(setup):
    veh, lpv, theta, red = setup
    d = design("lqr-scheduled", red, lpv, FAST, theta)
    return d, controller_dict(d, veh, red)


def test_lqr_scheduled_interpolates_in_speed(setup, lqr):
    veh, lpv, theta, red = setup
    d, data = lqr
    assert verify_controller_json(data).certified
    ctrl = load_controller(data)
    vt = d.vertices_theta                       # LQR design points at the speed range ends
    assert vt[0, 0] == pytest.approx(theta[:, 0].min()) and vt[1, 0] > vt[0, 0]
    assert np.allclose(ctrl.gain(vt[0]), d.gains[0]) and np.allclose(ctrl.gain(vt[1]), d.gains[1])
    mid = 0.5 * (vt[0] + vt[1])
    assert np.allclose(ctrl.gain(mid), 0.5 * (d.gains[0] + d.gains[1]))
    # a delay-margin file whose Lyapunov matrix was tampered with is rejected
    if data["delay_margin"]["certified_steps"]:
        bad = dict(data, delay_margin=dict(data["delay_margin"],
                                           X=(-np.array(data["delay_margin"]["X"])).tolist()))
        assert not verify_controller_json(bad).certified


def test_certified_l2_gain_bounds_frozen_norms(setup):
    """certified gamma >= H-inf norm of frozen loops at the vertices and at data points."""
    from lpvlane.synthesis.hinf import certified_l2_gain, frozen_hinf_norms

    veh, lpv, theta, red = setup
    d = design("lti-robust", red, lpv, FAST, theta)
    lg = d.extra["l2_gain"]
    assert lg is not None and lg["recheck_max_eig"] < 0
    A, B, E = vertex_models(lpv, d.vertices_theta)
    fv = frozen_hinf_norms(A, B, E, d.gains, veh.lookahead_m)
    sample = theta[::20]
    Ad, Bd, Ed = vertex_models(lpv, sample)
    kd = np.repeat(d.gains[:1], len(sample), axis=0)
    fd = frozen_hinf_norms(Ad, Bd, Ed, kd, veh.lookahead_m)
    assert np.all(np.isfinite(fv)) and lg["gamma"] >= max(fv.max(), fd.max())
    # the same LMIs with a destabilising gain are not certifiable
    assert certified_l2_gain(A, B, E, -d.gains, alpha=d.alpha,
                             lookahead_m=veh.lookahead_m) is None
    data = controller_dict(d, veh, red)
    assert verify_controller_json(data).certified
    # a dropped output channel (scale inf) written as null by a strict JSON writer still reads
    strict = dict(data, l2_gain=dict(data["l2_gain"], output_scale=[
        None if not np.isfinite(v) else v for v in data["l2_gain"]["output_scale"]]))
    assert None in strict["l2_gain"]["output_scale"] and verify_controller_json(strict).certified
    bad = dict(data, l2_gain=dict(data["l2_gain"], gamma=0.5 * fv.max()))
    assert not verify_controller_json(bad).certified


def test_pdlf_never_worse_than_common_p(setup):
    """The PDLF class contains the common P (all P_k equal, dP/dt = 0): its certified gain is
    at most the common-P one; rate bounds are positive."""
    from lpvlane.synthesis.pdlf import compare, eta_rate_bounds

    veh, lpv, theta, red = setup
    d = design("lti-robust", red, lpv, FAST, theta, with_delay_margin=False)
    t = np.arange(len(theta)) * 0.1
    norm = red["normalization"]
    rates = eta_rate_bounds(theta, t, np.zeros(len(theta), int), norm["offset"], norm["scale"],
                            np.asarray(red["U_s"]))
    assert np.all(rates > 0)
    A, B, E = vertex_models(lpv, d.vertices_theta)
    r = compare(A, B, E, d.gains, d.vertices_eta, rates, alpha=d.alpha,
                lookahead_m=veh.lookahead_m, alpha_hi=2.0, rel_tol=0.2)
    assert r["common"]["gamma"] is not None and r["pdlf"]["gamma"] is not None
    assert r["pdlf"]["gamma"] <= r["common"]["gamma"] * (1 + 1e-4)


def test_delay_aware_reduced_robust_meets_compensated_target(setup):
    """lpv-reduced-robust: redesigned (input weight doubled) until every vertex meets the
    compensated-loop latency target; the per-vertex margins go to controller.json, re-checked."""
    from lpvlane.synthesis.design import meets_compensated_target

    veh, lpv, theta, red = setup
    d = design("lpv-reduced-robust", red, lpv, FAST, theta)
    da = d.extra["delay_aware"]
    A, B, E = vertex_models(lpv, d.vertices_theta)
    assert da["target_met"] == meets_compensated_target(A, B, E, d.gains.reshape(-1, 4), FAST)
    comp = d.extra["delay_margin"]["compensated"]
    if da["target_met"]:
        assert min(comp["vertex_max_steps"]) * comp["dt_s"] >= FAST.compensated_target_s - 1e-9
    data = controller_dict(d, veh, red)
    assert verify_controller_json(data).certified
    # its own feed-forward reference (SynthesisSettings.robust_reference*), re-checked, and
    # what the online controller hands the loop
    ff = data["feedforward"]
    assert (ff["reference"], ff["reference_lead_s"]) == ("scheduled", FAST.robust_reference_lead_s)
    from lpvlane.control.lateral import lateral_controller

    assert lateral_controller(data, 0.5).feedforward == ff
    for key, val in (("reference", "sideways"), ("reference_lead_s", 2.0)):
        rep = verify_controller_json(dict(data, feedforward=dict(ff, **{key: val})))
        assert not rep.certified and any(f"feedforward.{key}" in r for r in rep.reasons)
    bad = dict(data, delay_margin=dict(data["delay_margin"], compensated=dict(
        comp, vertex_max_steps=[v + 3 for v in comp["vertex_max_steps"]])))
    assert not verify_controller_json(bad).certified
    # an unreachable target: redesigned once with the doubled input weight, reported as missed
    hard = FAST.replace(compensated_target_s=0.9, delay_redesigns=1)
    d2 = design("lpv-reduced-robust", red, lpv, hard, theta, with_delay_margin=False)
    assert d2.extra["delay_aware"] == {**d2.extra["delay_aware"], "redesigns": 1,
                                       "target_met": False, "input_weight": 2.0}
    assert d2.settings.cost_input_weight == 2.0 and not np.allclose(d2.gains, d.gains)


def test_stiffness_product_set_covers_softer_tyres(setup):
    """The product vertices scale both axle stiffnesses (theta entries 2..5) and nothing else;
    the model at an interior scale is the convex combination of the endpoint models (what
    lets two scales certify the interval); gains are tied to the scheduled vertex."""
    from lpvlane.errors import ParameterError
    from lpvlane.synthesis.stiffness_set import StiffnessProductSet, stiffness_scales

    veh, lpv, theta, red = setup
    vt = theta[:3]
    sps = StiffnessProductSet(vt, stiffness_scales(0.8, 1.0))
    pv = sps.vertices_theta
    assert pv.shape == (6, 5) and sps.scales == (1.0, 0.8)
    assert np.allclose(pv[0::2], vt) and np.allclose(pv[1::2, 0], vt[:, 0])
    assert np.allclose(pv[1::2, 1:], 0.8 * vt[:, 1:])
    assert list(sps.gain_index) == [0, 0, 1, 1, 2, 2]
    assert sps.pairs == [(0, 2 * q) for q in range(3)] + [(2, 2), (2, 4), (4, 4)] + [
        (1, 1), (1, 3), (1, 5), (3, 3), (3, 5), (5, 5)]
    mid = vt.copy()
    mid[:, 1:] *= 0.9
    a_mid = lpv.evaluate(mid)[0]
    a_end = lpv.evaluate(pv)[0]
    assert np.allclose(a_mid, 0.5 * (a_end[0::2] + a_end[1::2]))
    with pytest.raises(ParameterError):
        StiffnessProductSet(vt, (1.0, 0.3))
    with pytest.raises(ParameterError, match="robust_stiffness_scale_min"):
        SynthesisSettings(robust_stiffness_scale_min=1.2)


def test_reduced_robust_certified_for_softer_tyres_and_verified(setup):
    """lpv-reduced-robust holds its LMIs (the file's P, gains) at every vertex with the
    stiffness scaled by the stated scales; verify rebuilds those models from the vehicle
    numbers, so a claim of softer tyres than designed for, or a changed gain, fails."""
    veh, lpv, theta, red = setup
    s = FAST.replace(robust_stiffness_scale_min=0.8, delay_redesigns=0)
    d = design("lpv-reduced-robust", red, lpv, s, theta, with_alpha_max=False,
               with_delay_margin=False)
    data = controller_dict(d, veh, red)
    ent = data["stiffness_uncertainty"]
    assert ent["scales"] == [1.0, 0.8] and ent["certified"] and ent["max_eig_phi"] < 0
    assert verify_controller_json(data).certified
    nominal = design("lpv-reduced-robust", red, lpv, s.replace(robust_stiffness_scale_min=1.0,
                                                                delay_redesigns=0),
                     theta, with_alpha_max=False, with_delay_margin=False)
    ndata = controller_dict(nominal, veh, red)
    assert "stiffness_uncertainty" not in ndata
    # the same claim on the nominal design's file: re-checked on rebuilt models, it fails
    rep = verify_controller_json(dict(ndata, stiffness_uncertainty=ent))
    assert not rep.certified and any("stiffness product set" in r for r in rep.reasons)
    # softer tyres need more feedback: the robust gains' heading / offset gains are larger
    assert np.abs(d.gains[:, 0, 0]).mean() > np.abs(nominal.gains[:, 0, 0]).mean()


def test_noise_aware_robust_settings():
    """A noisy camera (>= robust_noise_min_m) raises the robust designs' de_y normalisation
    scale; below the threshold, and for the paper's settings, nothing changes."""
    base = SynthesisSettings()
    assert base.robust().state_scale == base.state_scale
    assert SynthesisSettings(camera_noise_m=0.005).robust().state_scale == base.state_scale
    noisy = SynthesisSettings(camera_noise_m=0.02)
    assert noisy.noise_aware() and noisy.state_scale == base.state_scale  # paper kinds
    sc = noisy.robust().state_scale
    assert sc[1] == noisy.robust_noise_de_y_scale_mps and sc[0] == base.state_scale[0]
    assert sc[2:] == base.state_scale[2:]
    # a de_y scale already above the noise scale is kept
    big = SynthesisSettings(camera_noise_m=0.02, state_scale=(1.0, 8.0, 0.05, 0.05))
    assert big.robust().state_scale[1] == 8.0
    assert not SynthesisSettings(camera_noise_m=0.0, robust_noise_min_m=0.0).noise_aware()
    at = SynthesisSettings(camera_noise_m=base.robust_noise_min_m)  # the threshold counts
    assert at.noise_aware() and at.robust().state_scale[1] == at.robust_noise_de_y_scale_mps
    for name, bad in (("camera_noise_m", -0.01), ("robust_noise_min_m", 2.0),
                      ("robust_noise_de_y_scale_mps", 0.0)):
        with pytest.raises(ParameterError, match=name):
            SynthesisSettings(**{name: bad})


def test_noise_aware_design_shrinks_de_y_gain_and_verifies(setup):
    """The design for a noisy camera normalises de_y on the larger scale, so its gain bound
    holds for |de_y| up to that scale (|K_dey| * scale <= gain bound: the initial set contains
    that point); it stores the settings it used and passes the full re-verification; a file
    with the noise-free design's gains and the noisy design's P does not."""
    veh, lpv, theta, red = setup
    s = FAST.replace(delay_redesigns=0)
    quiet = design("lpv-reduced-robust", red, lpv, s, theta, with_alpha_max=False,
                   with_delay_margin=False)
    noisy = design("lpv-reduced-robust", red, lpv, s.replace(camera_noise_m=0.03), theta,
                   with_alpha_max=False, with_delay_margin=False)
    scale = s.robust_noise_de_y_scale_mps
    assert np.abs(noisy.gains[:, 0, 1]).max() * scale <= s.gain_bound_rad * (1 + 1e-6)
    assert not np.allclose(noisy.gains, quiet.gains)
    data = controller_dict(noisy, veh, red)
    assert data["settings"]["camera_noise_m"] == 0.03
    assert data["state_scale"][1] == s.robust_noise_de_y_scale_mps
    assert verify_controller_json(data).certified
    forged = dict(data, gains=np.asarray(quiet.gains).tolist())
    assert not verify_controller_json(forged).certified
