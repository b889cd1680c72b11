"""The compiled polytope kernels against plain numpy (issue #13; owner: SPEED)."""

import itertools
import math

import numpy as np

from lpvlane.lpv._polytope_kernel import tight_log_volume
from lpvlane.lpv.polytope import count_corner_simplices, simplex_from_normals, unit_from_angles


def _brute_counts(x: np.ndarray) -> tuple[int, int]:
    l = x.shape[1]
    bits = ((np.arange(2 ** l)[:, None] >> np.arange(l)[None, :]) & 1).astype(float)
    aug = np.hstack([x, np.ones((x.shape[0], 1))])
    nondeg = cont = 0
    for c in itertools.combinations(range(2 ** l), l + 1):
        m = np.vstack([bits[list(c)].T, np.ones(l + 1)])
        if abs(np.linalg.det(m)) <= 0.5:
            continue
        nondeg += 1
        cont += bool((np.linalg.solve(m, aug.T) >= -1e-9).all())
    return nondeg, cont


def test_corner_counts_match_brute_force_with_containing_candidates():
    rng = np.random.default_rng(3)
    for x in (0.5 + 0.05 * rng.standard_normal((60, 3)), rng.uniform(0.3, 0.7, (40, 3)),
              rng.uniform(0.0, 1.0, (30, 3))):
        total, nondeg, cont = count_corner_simplices(x)
        assert total == 70 and (nondeg, cont) == _brute_counts(x)
    assert count_corner_simplices(0.5 + 0.01 * rng.standard_normal((50, 3)))[2] > 0


def test_tight_objective_equals_the_numpy_construction():
    rng = np.random.default_rng(4)
    m = 3
    pts = rng.uniform(-1.0, 1.0, (200, m))
    n_bounded = 0
    for _ in range(300):
        z = rng.uniform(0.0, 2.0 * math.pi, (m + 1) * (m - 1))
        nrm = np.array([unit_from_angles(z[k * (m - 1):(k + 1) * (m - 1)], m)
                        for k in range(m + 1)])
        verts = simplex_from_normals(nrm, (pts @ nrm.T).max(axis=0))
        got = tight_log_volume(z, pts, m)
        if verts is None:
            assert got == 1e6
            continue
        n_bounded += 1
        vol = abs(np.linalg.det(verts[1:] - verts[0]))
        assert got == (math.log(vol) if vol > 0 else 1e6) or abs(got - math.log(vol)) < 1e-9
    assert n_bounded > 10
