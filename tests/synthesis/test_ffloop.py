"""The loop's own model (synthesis.ffloop): feed-forward equilibrium, compensated latency."""

from __future__ import annotations

import numpy as np
import pytest

from lpvlane.synthesis import ffloop as ff
from lpvlane.synthesis.design import vertex_models
from lpvlane.synthesis.sampled import zoh_blocks
from lpvlane.vehicle.lateral import theta_from

DT, TAU, LK = 0.01, 0.05, 10.0
K_LTI = np.array([-0.041, -0.0054, -0.14, -0.0036])


@pytest.fixture(scope="module")
def models(lpv):
    v = np.array([50 / 3.6, 110 / 3.6])
    vt = np.array([theta_from(x, 7.5e4, 6.1e4) for x in v])
    return (*vertex_models(lpv, vt), v)


def test_feedforward_equilibrium_zero_cg_offset_and_steady(models):
    A, B, E, v = models
    x1, d1 = ff.ff_equilibrium(A, B, E, v, LK)
    for i in range(2):
        res = A[i] @ x1[i] + B[i, :, 0] * d1[i] + E[i] @ np.array([v[i], -LK])
        assert np.allclose(res, 0.0, atol=1e-9)
        assert x1[i, 0] - LK * x1[i, 2] == pytest.approx(-0.5 * LK * LK)
        assert x1[i, 3] == pytest.approx(v[i])                  # r = V kappa
    # the discrete FF loop holds e_y = 0 on a steady bend (kappa_p = kappa constant)
    m = ff.ff_loop_models(A, B, E, v, lookahead_m=LK, curve_time_s=1e12, clothoid_time_s=1e-3)
    acl = m.closed_loop(np.tile(K_LTI, (2, 1)))
    for i in range(2):
        z = np.zeros(acl.shape[1])
        z[5:-1] = 1e-3                                         # kappa_p and its delay line
        z[:4] = x1[i] * 1e-3
        z[4] = d1[i] * 1e-3
        z2 = acl[i] @ z
        assert np.allclose(z2[:5], z[:5], atol=1e-9)
        assert abs(m.C[i, 0] @ z2) < 1e-9


def test_compensated_latency_cancels_and_mismatch_destabilises(models):
    A, B, E, _ = models
    k = np.tile(K_LTI, (2, 1))
    phi, gam, _ = zoh_blocks(A, B, E, DT, TAU)
    for i in range(2):
        undelayed = phi[i].copy()
        undelayed[:, :4] += gam[i] @ k[i][None]
        rho0 = np.max(np.abs(np.linalg.eigvals(undelayed)))
        rho = ff.compensated_delay_radius(A[i:i + 1], B[i:i + 1], E[i:i + 1], k[i:i + 1],
                                          assumed_steps=10, true_steps=10, dt_s=DT,
                                          actuator_tau_s=TAU)[0]
        assert rho == pytest.approx(rho0, rel=1e-9)           # assumed = true: no delay left
    hi = ff.compensated_delay_margin_steps(A, B, E, k, assumed_steps=10, max_steps=60,
                                           dt_s=DT, actuator_tau_s=TAU)
    assert all(10 < h < 60 for h in hi)
    assert hi[1] < hi[0]                                       # less margin at 110 km/h
    hi3 = ff.compensated_delay_margin_steps(A, B, E, 3.0 * k, assumed_steps=10, max_steps=60,
                                            dt_s=DT, actuator_tau_s=TAU)
    assert hi3[0] < hi[0] and hi3[1] < hi[1]                   # higher gain, less margin
    lo = ff.compensated_low_steps(A, B, E, k, assumed_steps=10, dt_s=DT, actuator_tau_s=TAU)
    assert all(0 <= x <= 10 for x in lo)
