"""Structured synthesis on the camera-delay model (synthesis.structured): lean checks."""

from __future__ import annotations

import numpy as np
import pytest

from lpvlane.synthesis import structured as st
from lpvlane.synthesis.design import vertex_models
from lpvlane.vehicle.lateral import theta_from

DT, TAU, LK = 0.01, 0.05, 10.0


@pytest.fixture(scope="module")
def models(lpv):
    vt = np.array([theta_from(v, 7.5e4, 6.1e4) for v in (50 / 3.6, 110 / 3.6)])
    return vertex_models(lpv, vt)


def test_yaw_rate_undelayed_camera_states_delayed(models):
    A, B, E = models
    m = st.camera_delay_models(A, B, E, dt_s=DT, camera_steps=3, actuator_tau_s=TAU,
                               lookahead_m=LK)
    row = m.gain_rows(np.array([[[1.0, 2.0, 3.0, 4.0]]]))[0]
    assert m.n == 6 + 9
    assert row[3] == 4.0 and np.all(row[:3] == 0.0)          # r from the IMU, now
    assert np.all(row[-3:] == [1.0, 2.0, 3.0])              # camera states 3 periods old
    # the command acts through the one-period register only
    assert m.g[5] == 1.0 and np.count_nonzero(m.g) == 1


@pytest.fixture(scope="module")
def optimised(models):
    A, B, E = models
    k0 = np.array([[[-0.05, -0.005, -0.25, -0.05]]])
    return st.optimise_gains(A, B, E, k0, dt_s=DT, actuator_tau_s=TAU, lookahead_m=LK,
                             design_delay_s=0.05, perf_delays_s=(0.0,), check_delays_s=(0.0,),
                             maxiter=8)


@pytest.fixture(scope="module")
def lyap(models, optimised):
    A, B, E = models
    return st.certify_camera_delay(A, B, E, optimised.gains, 5, dt_s=DT, tau_s=TAU,
                                   lookahead_m=LK)


def test_optimised_gains_meet_the_design_delay_and_are_certified(models, optimised, lyap):
    A, B, E = models
    r = optimised
    assert r.success and r.gains.shape == (2, 1, 4)
    assert max(r.rho_design) <= 1.0 - DT * 0.3 + 1e-6
    assert r.cost <= r.cost_start
    assert min(st.vertex_margin_steps(A, B, E, r.gains, 5, DT, TAU, LK)) == 5
    X = lyap
    assert X is not None
    assert st.recheck_camera_delay(A, B, E, r.gains, 5, X, DT, TAU, LK) < 0


def test_recheck_rejects_tampering(models, optimised, lyap):
    A, B, E = models
    K, X = optimised.gains, lyap
    assert X is not None
    assert st.recheck_camera_delay(A, B, E, 20.0 * K, 5, X, DT, TAU, LK) > 0   # other gains
    assert st.recheck_camera_delay(A, B, E, K, 5, -X, DT, TAU, LK) == np.inf  # not PD
    assert st.recheck_camera_delay(A, B, E, K, 4, X, DT, TAU, LK) == np.inf   # other delay
    bad = X.copy()
    bad[0, 0] *= 1e-6                                                      # broken X
    assert not st.recheck_camera_delay(A, B, E, K, 5, bad, DT, TAU, LK) < 0
