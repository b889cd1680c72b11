"""The invariant bound's parameter and disturbance sets against hand-computed values: the
physical set's stiffness parallelogram (data's axle-stiffness sum / difference, each side widened
by the stated fraction of the mean SUM), its witnesses, and the (V, kappa) disturbance set at the
lateral-acceleration limit. Boundary cases on both sides of every limit."""

from __future__ import annotations

import numpy as np
import pytest

from lpvlane.synthesis.invariant import disturbance_in_set, physical_set
from lpvlane.vehicle.lateral import theta_from


def test_stiffness_parallelogram_by_hand():
    pts = [(15.0, 1.50e5, 1.20e5), (25.0, 1.40e5, 1.25e5), (30.0, 1.45e5, 1.10e5)]
    th = np.array([theta_from(v, cf, cr) for v, cf, cr in pts])
    ps = physical_set(th, stiffness_margin_rel=0.02)
    s = np.array([cf + cr for _, cf, cr in pts])
    d = np.array([cf - cr for _, cf, cr in pts])
    pad = 0.02 * s.mean()
    s0, s1, d0, d1 = s.min() - pad, s.max() + pad, d.min() - pad, d.max() + pad
    corners = {((a + b) / 2, (a - b) / 2) for a in (s0, s1) for b in (d0, d1)}
    got = {tuple(v) for v in ps.stiffness_vertices_nprad}
    assert len(got) == 4
    for g in got:
        assert min(np.hypot(g[0] - c[0], g[1] - c[1]) for c in corners) < 1e-6 * s.mean()
    assert ps.speed_range_mps == (15.0, 30.0)
    # just inside / just outside each side of the widened parallelogram, at mid speed
    mid_s, mid_d = 0.5 * (s0 + s1), 0.5 * (d0 + d1)
    eps = 1e-4 * s.mean()
    for ss, dd, inside in [(s1 - eps, mid_d, True), (s1 + eps, mid_d, False),
                           (s0 + eps, mid_d, True), (s0 - eps, mid_d, False),
                           (mid_s, d1 - eps, True), (mid_s, d1 + eps, False),
                           (mid_s, d0 + eps, True), (mid_s, d0 - eps, False)]:
        cf, cr = (ss + dd) / 2, (ss - dd) / 2
        assert bool(ps.contains(theta_from(20.0, cf, cr))[0]) is inside, (ss, dd)
    assert not ps.contains(theta_from(14.9, 1.45e5, 1.2e5))[0]
    assert ps.contains(theta_from(30.0, 1.45e5, 1.2e5))[0]


@pytest.mark.parametrize("v, k, ay_max, inside", [
    (20.0, 0.01, 4.0, True),                       # a_y 4.0 m/s^2: on the limit
    (20.0, 0.0101, 4.0, False),                    # a_y 4.04
    (20.0, 0.0101, None, True),                    # no a_y limit: only kappa_max
    (20.0, 0.0201, None, False),                   # beyond kappa_max = 0.02
    (35.1, 0.0, None, False), (9.9, 0.0, None, False), (10.0, -0.01, 4.0, True),
])
def test_disturbance_set_boundaries(v, k, ay_max, inside):
    got = disturbance_in_set(np.array([v]), np.array([k]), (10.0, 35.0), 0.02, ay_max)
    assert bool(got[0]) is inside


def test_scheduled_gain_is_affine_in_theta_also_outside_the_simplex():
    """The invariant LMIs at the physical vertices (which may lie outside the eta simplex) use
    the affine extension of the online gain; convexity needs it to be exactly affine."""
    from lpvlane.synthesis.invariant import affine_gains

    rng = np.random.default_rng(3)
    offset = np.array([20.0, 1.4e5, 7e3, 1.2e5, 6e3])
    scale = np.array([5.0, 1e4, 2e3, 1e4, 2e3])
    U_s = np.linalg.qr(rng.normal(size=(5, 3)))[0]
    vertices_eta = np.array([[-1.0, -1.0, -1.0], [2.0, -1.0, -1.0], [-1.0, 2.0, -1.0],
                             [-1.0, -1.0, 2.0]])
    gains = rng.normal(size=(4, 1, 4))
    th = offset + scale * rng.normal(scale=3.0, size=(2, 5))      # far outside, mostly
    lam = 0.3
    mix = lam * th[0] + (1 - lam) * th[1]
    k = affine_gains(gains, np.vstack([th, mix]), offset, scale, U_s, vertices_eta)
    assert np.allclose(k[2], lam * k[0] + (1 - lam) * k[1], rtol=1e-10, atol=1e-12)
    # and at a vertex's theta it is that vertex's gain
    t0 = offset + scale * (U_s @ vertices_eta[1])
    assert np.allclose(affine_gains(gains, t0, offset, scale, U_s, vertices_eta)[0], gains[1])
