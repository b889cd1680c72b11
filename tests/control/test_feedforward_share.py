"""The "scheduled" reference's feed-forward share rho = (d1 - K x1) / d1 and its lead, by hand:
the equilibrium per unit curvature from numpy, the scheduled gain as the membership-weighted sum
of DIFFERENT vertex gains."""

from __future__ import annotations

import numpy as np
import pytest

from lpvlane.control.feedforward import feedforward_share, pack_lpv, scheduled_lead
from lpvlane.vehicle import lane_keeping_lpv, load_vehicle
from lpvlane.vehicle.lateral import theta_from

LK = 10.0


@pytest.fixture(scope="module")
def lpv():
    return lane_keeping_lpv(load_vehicle("bmw_320i"))


def _share_by_hand(lpv, theta, K):
    A, B, E = lpv.evaluate(theta[None])
    m = np.zeros((5, 5))
    m[:4, :4], m[:4, 4] = A[0], B[0].ravel()
    m[4, :4] = [1.0, 0.0, -LK, 0.0]
    rhs = np.concatenate([-E[0] @ np.array([theta[0], -LK]), [-0.5 * LK * LK]])
    sol = np.linalg.solve(m, rhs)
    x1, d1 = sol[:4], sol[4]
    return (d1 - K @ x1) / d1


@pytest.mark.parametrize("speed_mps", [12.0, 16.0, 30.0])
def test_share_and_lead_by_hand(lpv, speed_mps):
    theta = np.asarray(theta_from(speed_mps, 1.45e5, 1.22e5), float).ravel()
    gains = np.array([[-0.04, -0.005, -0.14, -0.006], [-0.09, -0.015, -0.45, 0.004],
                      [-0.06, -0.010, -0.30, -0.020]])
    xi = np.array([0.2, 0.5, 0.3])
    rho = feedforward_share(pack_lpv(lpv), theta, xi, gains, LK)
    want = _share_by_hand(lpv, theta, xi @ gains)
    assert rho == pytest.approx(want, rel=1e-9, abs=1e-12)
    lead = scheduled_lead(pack_lpv(lpv), theta, xi, gains, LK, 0.15, 0.1)
    assert lead == pytest.approx(0.15 + 0.1 * min(1.0, max(0.0, 1.0 - want)), abs=1e-12)
    # one vertex gain alone is a different share (the weights matter)
    alone = feedforward_share(pack_lpv(lpv), theta, np.array([1.0, 0.0, 0.0]), gains, LK)
    assert abs(alone - rho) > 1e-3
