"""Yaw-rate gain shaping of lpv-reduced-robust (issue #10, session 18): the grid walk stops at
the first factor that misses the latency target, only the yaw-rate column moves, every shaped
vertex keeps the compensated target, one new P certifies the shaped gains (numpy, verify), and
the switch turns it off."""

from __future__ import annotations

import numpy as np
import pytest

from synthesis_data import make_reduction, make_theta

from lpvlane.errors import ParameterError
from lpvlane.synthesis import SynthesisSettings, controller_dict, verify_controller_json
from lpvlane.synthesis.design import design, meets_compensated_target, vertex_models
from lpvlane.synthesis.yaw_shaping import (YAW_RATE_INDEX, factor_grid, scaled_gains,
                                           vertex_scales)

FAST = SynthesisSettings(delay_margin_max_s=0.04, alpha_search_max=2.0)



@pytest.mark.parametrize("changes", [
    {"robust_yaw_gain_scale_min": 0.0}, {"robust_yaw_gain_scale_min": 1.2},
    {"robust_yaw_gain_scale_min": float("nan")}, {"robust_yaw_gain_scale_step": 0.005},
    {"robust_yaw_gain_scale_step": 0.6}, {"design_yaw_floor_candidates": (0.5, 0.0)},
    {"design_yaw_floor_candidates": (0.5, 1.5)}, {"design_yaw_floor_candidates": (0.1,) * 6},
    {"design_yaw_floor_candidates": (float("nan"),)}, {"design_yaw_floor_candidates": 0.5}])
def test_settings_rejected(changes):
    with pytest.raises(ParameterError, match="robust_yaw_gain_scale|design_yaw_floor"):
        SynthesisSettings(**changes)


def test_grid_walk_stops_at_the_first_miss():
    k0 = np.tile(np.array([[[-0.1, -0.01, -0.4, -0.1]]]), (4, 1, 1))
    A = np.zeros((4, 4, 4))
    A[:, 0, 0] = np.arange(4)                              # tells the fake target the vertex

    def meets(a, b, e, k, s):
        p, c = int(a[0, 0, 0]), abs(k[0, YAW_RATE_INDEX]) / 0.1
        if p == 0:
            return c >= 0.72 - 1e-12                       # margin runs out below 0.72
        if p == 1:
            return False                                   # misses the target unscaled
        if p == 2:
            return True                                    # never runs out
        return not abs(c - 0.9) < 1e-9                     # a hole at 0.9: the walk stops

    s = SynthesisSettings(robust_yaw_gain_scale_min=0.5, robust_yaw_gain_scale_step=0.05)
    got = vertex_scales(A, np.zeros((4, 4, 1)), np.zeros((4, 4, 2)), k0, s, meets)
    assert np.allclose(got, [0.75, 1.0, 0.5, 0.95])
    g = scaled_gains(k0, got)
    assert np.allclose(g[:, 0, :3], k0[:, 0, :3])          # only the yaw-rate column moves
    assert np.allclose(g[:, 0, 3], -0.1 * np.array(got))


def test_factor_grid_always_starts_at_one_and_ends_at_the_floor():
    assert factor_grid(0.99, 0.05) == [1.0, 0.99]
    assert factor_grid(0.8, 0.5) == [1.0, 0.8]
    assert factor_grid(0.13, 0.05)[-3:] == [0.2, 0.15, 0.13]
    assert factor_grid(0.5, 0.05) == [round(1 - 0.05 * i, 9) for i in range(11)]
    assert factor_grid(1.0, 0.05) == [1.0]
    # a floor closer to 1 than one step: a vertex that misses the target unscaled keeps 1
    k0 = np.array([[[-0.1, -0.01, -0.4, -0.1]]])
    s = SynthesisSettings(robust_yaw_gain_scale_min=0.99, robust_yaw_gain_scale_step=0.05)
    z = np.zeros((1, 4, 4))
    assert vertex_scales(z, np.zeros((1, 4, 1)), np.zeros((1, 4, 2)), k0, s,
                         lambda *a: False) == [1.0]


# share floor off: the gentle-road gains' own common certificate would otherwise re-certify
# the shaped gains and hide a shaping step that skipped its certificate
NO_SHARE = FAST.replace(robust_share_min=None)


def test_design_shapes_keeps_the_target_and_verifies(robust_setup):
    veh, lpv, theta, red = robust_setup
    off = design("lpv-reduced-robust", red, lpv, NO_SHARE.replace(robust_yaw_gain_scale_min=1.0),
                 theta, with_alpha_max=False)
    rec_off = off.extra["yaw_gain_shaping"]
    assert rec_off["applied"] is False and "off" in rec_off["status"]
    d = design("lpv-reduced-robust", red, lpv, NO_SHARE, theta, with_alpha_max=False)
    rec = d.extra["yaw_gain_shaping"]
    assert rec["applied"], rec
    scales = np.asarray(rec["vertex_scales"])
    assert np.all((scales >= FAST.robust_yaw_gain_scale_min - 1e-12) & (scales <= 1.0))
    assert np.any(scales < 1.0)
    k, k0 = d.gains.reshape(-1, 4), off.gains.reshape(-1, 4)
    assert np.allclose(k[:, :3], k0[:, :3])                # the guaranteed-cost solve's
    assert np.allclose(k0[:, 3], rec["yaw_rate_gains_before"])
    assert np.allclose(k[:, 3], k0[:, 3] * scales)
    assert d.certified and not np.allclose(d.P, off.P)     # a new P for the shaped gains
    # every vertex keeps the compensated target; a shaped vertex above the floor stops there
    # because one step more would miss it
    A, B, E = vertex_models(lpv, d.vertices_theta)
    step = FAST.robust_yaw_gain_scale_step
    for p, c in enumerate(scales):
        assert meets_compensated_target(A[p:p + 1], B[p:p + 1], E[p:p + 1], k[p:p + 1], FAST)
        if FAST.robust_yaw_gain_scale_min + 1e-9 < c < 1.0:
            kk = k0[p:p + 1].copy()
            kk[0, 3] *= c - step
            assert not meets_compensated_target(A[p:p + 1], B[p:p + 1], E[p:p + 1], kk, FAST)
    from lpvlane.experiments.design import format_table  # what `lpvlane design` prints

    row = [ln for ln in format_table(d).splitlines() if ln.startswith("yaw-rate gain scales")]
    assert row and row[0].split()[-len(scales):] == [f"{c:.2f}" for c in scales]
    assert "none: off" in format_table(off)
    data = controller_dict(d, veh, red)
    assert data["yaw_gain_shaping"]["vertex_scales"] == rec["vertex_scales"]
    rep = verify_controller_json(data)
    assert rep.certified, rep.reasons
    # the unshaped gains with the shaped design's P: the numpy re-check still judges the file
    forged = dict(data, gains=off.gains.reshape(-1, 1, 4).tolist())
    assert not verify_controller_json(forged).certified


def test_run_design_keeps_the_floor_its_manoeuvres_drive_best(tmp_path):
    """Per-design floor choice (experiments.design.run_design): one design per floor, the
    stored one is the argmin of the stored design-manoeuvre scores, its settings carry that
    floor, and the file verifies; without the design preview there is one design."""
    import json
    import math

    from lpvlane.experiments.design import run_design

    theta = make_theta(200)
    red = make_reduction(theta, m=1)
    st = FAST.replace(design_preview=True, design_preview_candidates_s=(0.1, 0.2),
                      design_yaw_floor_candidates=(0.9, 0.1))
    out = tmp_path / "c.json"
    d = run_design(red, "lpv-reduced-robust", settings=st, out=out)
    data = json.loads(out.read_text())
    ch = data["yaw_gain_shaping"]["floor_choice"]
    from lpvlane.experiments.design import format_table

    assert f"{ch['chosen']:g} of 0.9 / 0.1" in format_table(d)
    assert ch["candidates"] == [0.9, 0.1]                   # both floors designed and driven
    scores = [math.inf if g is None else g for g in ch["geo_mean_rms_m"]]
    assert ch["chosen"] == ch["candidates"][scores.index(min(scores))]
    assert data["settings"]["robust_yaw_gain_scale_min"] == ch["chosen"]
    assert min(g for g in data["feedforward"]["preview"]["geo_mean_rms_m"] if g) == \
        pytest.approx(min(scores))
    assert verify_controller_json(data).certified
    # the paper-style run (no design preview): the settings' own floor, one design
    out2 = tmp_path / "c2.json"
    run_design(red, "lpv-reduced-robust", settings=st.replace(design_preview=False), out=out2)
    d2 = json.loads(out2.read_text())
    assert "floor_choice" not in d2["yaw_gain_shaping"]
    assert d2["settings"]["robust_yaw_gain_scale_min"] == st.robust_yaw_gain_scale_min
    # shaping off (floor 1) stays off with the preview on, whatever the candidates
    out3 = tmp_path / "c3.json"
    run_design(red, "lpv-reduced-robust", settings=st.replace(robust_yaw_gain_scale_min=1.0),
               out=out3)
    d3 = json.loads(out3.read_text())
    assert d3["yaw_gain_shaping"]["applied"] is False and "floor_choice" not in \
        d3["yaw_gain_shaping"]


def test_halved_reductions_when_the_first_certificate_fails(robust_setup, monkeypatch):
    """The first common certificate refused: the reductions are halved, every halved factor
    still meets the latency target, and the design verifies."""
    import lpvlane.synthesis.share_floor as sf

    veh, lpv, theta, red = robust_setup
    real, calls = sf.common_certificate, []

    def flaky(*a, **k):
        calls.append(1)
        return None if len(calls) == 1 else real(*a, **k)

    monkeypatch.setattr(sf, "common_certificate", flaky)
    d = design("lpv-reduced-robust", red, lpv, NO_SHARE, theta, with_alpha_max=False)
    rec = d.extra["yaw_gain_shaping"]
    assert rec["applied"] and rec["attempts"] == 2
    want = np.asarray(rec["vertex_scales_target"])
    got = np.asarray(rec["vertex_scales"])
    assert np.all((got == 1.0) | np.isclose(got, 1.0 - (1.0 - want) / 2))
    A, B, E = vertex_models(lpv, d.vertices_theta)
    k = d.gains.reshape(-1, 4)
    for p in range(len(got)):
        assert meets_compensated_target(A[p:p + 1], B[p:p + 1], E[p:p + 1], k[p:p + 1], NO_SHARE)
    assert verify_controller_json(controller_dict(d, veh, red)).certified
