"""Bounded-disturbance invariant ellipsoid: brute force (random disturbances and parameter
paths in the set never leave it) and the numpy re-check of a stored bound."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lpvlane.synthesis import SynthesisSettings
from lpvlane.synthesis.design import design_lti
from lpvlane.synthesis.invariant import (bounded_invariant, check_bounded_invariant,
                                         curvature_disturbance_set, lookahead_transform)
from lpvlane.vehicle import lane_keeping_lpv, load_vehicle, theta_from

V_RANGE = (14.0, 26.0)
KAPPA_MAX = 1.0 / 80.0
AY_MAX = 2.4


@pytest.fixture(scope="module")
def case():
    veh = load_vehicle("bmw_320i")
    lpv = lane_keeping_lpv(veh)
    lk = veh.lookahead_m
    vt = theta_from(np.array(V_RANGE), np.array([70e3, 74e3]), np.array([61e3, 57e3]))
    A, B, _ = lpv.evaluate(vt)
    s = SynthesisSettings()
    gains = np.concatenate([design_lti(lpv, t, s, kappa_max=None, with_alpha_max=False).gains
                            for t in vt])

    def e_of(v):
        t = np.zeros(5)
        t[0] = v
        return lpv.evaluate(t)[2]

    dist = curvature_disturbance_set(e_of, V_RANGE, KAPPA_MAX, lk, AY_MAX)
    inv = bounded_invariant(A, B, gains, dist, lk, s.state_scale, gain_index=[0, 1],
                            pairs=[(0, 0), (0, 1), (1, 1)])
    assert inv is not None
    return {"A": A, "B": B, "K": gains, "inv": inv, "lk": lk, "e_of": e_of, "s": s,
            "dist": dist}


def test_disturbance_set_contains_the_curve(case):
    dist = case["dist"]
    # every (kappa, V kappa, V^2 kappa) of the stated set is a convex combination of +-vertices
    from scipy.optimize import linprog

    verts = np.vstack([dist.vertices, -dist.vertices])
    for v in np.linspace(*V_RANGE, 37):
        k = min(KAPPA_MAX, AY_MAX / v**2)
        pt = k * np.array([1.0, v, v * v])
        res = linprog(np.zeros(len(verts)), A_eq=np.vstack([verts.T, np.ones(len(verts))]),
                      b_eq=np.append(pt, 1.0), bounds=(0, None), method="highs")
        assert res.status == 0


def _phys_loop(phys, v: float, lam: float):
    """Closed loop ``A + B K(theta)`` with the online (affine) gain and ``B_phi`` at speed v on
    the stiffness segment lam in [0, 1] inside the physical set."""
    from lpvlane.synthesis.invariant import affine_gains

    th = theta_from(v, lam * 70e3 + (1 - lam) * 74e3, lam * 61e3 + (1 - lam) * 57e3)
    a, b, e = phys["lpv"].evaluate(th)
    k = affine_gains(phys["gains"], th[None], *phys["sched"])[0]
    return a + b @ k, e


def _walk_inside(pz, rng, n_segments: int, segment, dt: float = 0.01) -> float:
    """RK4 along 8 random paths, each starting on the ellipsoid's boundary and made of
    ``n_segments`` pieces of 5-59 steps; ``segment(rng)`` draws a piece and returns its
    right-hand side ``f(z)``. Asserts every state stays in ``{z' Pz z <= 1}``; returns the
    largest |e_y| met."""
    e_max = 0.0
    for _ in range(8):
        z = rng.standard_normal(4)
        z /= np.sqrt(z @ pz @ z)                      # start on the boundary
        for _seg in range(n_segments):
            f = segment(rng)
            for _step in range(int(rng.integers(5, 60))):
                k1 = f(z)
                k2 = f(z + 0.5 * dt * k1)
                k3 = f(z + 0.5 * dt * k2)
                k4 = f(z + dt * k3)
                z = z + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
                assert z @ pz @ z <= 1.0 + 1e-6
                e_max = max(e_max, abs(z[0]))
    return e_max


def test_brute_force_trajectories_never_leave(case):
    A, B, K, inv, lk = case["A"], case["B"], case["K"], case["inv"], case["lk"]
    t = lookahead_transform(lk)
    ti = np.linalg.inv(t)
    c = 0.5 * lk**2
    pz = inv.Pz
    rng = np.random.default_rng(7)

    def rhs(z, xi, v, kappa):
        a = xi[0] * A[0] + xi[1] * A[1]
        b = xi[0] * B[0] + xi[1] * B[1]
        k = xi[0] * K[0] + xi[1] * K[1]
        acl = a + b @ k
        w = case["e_of"](v) @ np.array([v * kappa, -lk * kappa])
        return t @ acl @ ti @ z + t @ (w - c * acl[:, 0] * kappa)

    def segment(rng):
        xi = rng.dirichlet([0.3, 0.3])
        v = rng.choice([V_RANGE[0], V_RANGE[1], rng.uniform(*V_RANGE)])
        kap = rng.choice([-1.0, 1.0]) * min(KAPPA_MAX, AY_MAX / v**2) * rng.choice(
            [1.0, rng.uniform()])
        return lambda z: rhs(z, xi, v, kap)

    e_max = _walk_inside(pz, rng, 20, segment)
    assert e_max <= inv.e_y_max_m * (1.0 + 1e-6)


def test_recheck_rejects_a_shrunk_ellipsoid(case):
    args = (case["A"], case["B"], case["K"])
    kw = dict(gain_index=[0, 1], pairs=[(0, 0), (0, 1), (1, 1)])
    ok = check_bounded_invariant(*args, case["inv"].Pz, case["inv"].lam, case["dist"],
                                 case["lk"], case["s"].state_scale, **kw)
    assert ok <= 1e-9
    bad = check_bounded_invariant(*args, 4.0 * case["inv"].Pz, case["inv"].lam,
                                  case["dist"], case["lk"], case["s"].state_scale, **kw)
    assert bad > 1e-9


# ----------------------------------------------------------------------------- physical set
@pytest.fixture(scope="module")
def phys():
    """Gains scheduled on eta = V over the 1-simplex [14, 26] m/s, physical set V in that
    range and (2Cf, 2Cr) on a segment: 3 x 2 vertices, 21 pair conditions."""
    from lpvlane.synthesis.invariant import PhysicalSet, affine_gains

    veh = load_vehicle("bmw_320i")
    lpv = lane_keeping_lpv(veh)
    lk = veh.lookahead_m
    s = SynthesisSettings()
    vt = theta_from(np.array(V_RANGE), np.array([72e3, 72e3]), np.array([59e3, 59e3]))
    gains = np.concatenate([design_lti(lpv, t, s, kappa_max=None, with_alpha_max=False).gains
                            for t in vt])
    sched = (np.zeros(5), np.ones(5), np.eye(5)[:, :1], np.array([[V_RANGE[0]], [V_RANGE[1]]]))
    pset = PhysicalSet(V_RANGE, np.array([[70e3, 61e3], [74e3, 57e3]]),
                       witnesses=theta_from(np.array(V_RANGE), np.array([70e3, 74e3]),
                                            np.array([61e3, 57e3])))
    verts = pset.vertices_theta
    A, B, _ = lpv.evaluate(verts)

    def e_of(v):
        t = np.zeros(5)
        t[0] = v
        return lpv.evaluate(t)[2]

    dist = curvature_disturbance_set(e_of, V_RANGE, KAPPA_MAX, lk, AY_MAX)
    inv = bounded_invariant(A, B, affine_gains(gains, verts, *sched), dist, lk, s.state_scale,
                            parameter_set=pset, set_name="physical set", n_grid=3, n_refine=0)
    assert inv is not None and inv.n_lmis == 21 * dist.vertices.shape[0]
    return {"lpv": lpv, "veh": veh, "gains": gains, "sched": sched, "pset": pset, "inv": inv,
            "lk": lk, "e_of": e_of, "s": s}


def test_physical_vertices_contain_every_physical_theta(phys):
    from scipy.optimize import linprog

    from lpvlane.synthesis.invariant import speed_polygon

    vu = speed_polygon((11.0, 30.0), 3)
    assert vu.shape == (4, 2) and np.allclose(vu[[0, -1], 1], 1 / vu[[0, -1], 0])
    verts = phys["pset"].vertices_theta
    rng = np.random.default_rng(3)
    for _ in range(25):
        lam = rng.uniform()
        th = theta_from(rng.uniform(*V_RANGE), *(lam * np.array([70e3, 61e3])
                                                  + (1 - lam) * np.array([74e3, 57e3])))
        assert phys["pset"].contains(th[None])[0]
        sc = np.abs(verts).max(axis=0)
        res = linprog(np.zeros(len(verts)), A_eq=np.vstack([(verts / sc).T, np.ones(len(verts))]),
                      b_eq=np.append(th / sc, 1.0), bounds=(0, None), method="highs")
        assert res.status == 0
    assert not phys["pset"].contains(theta_from(20.0, 72e3, 62e3)[None])[0]


def test_brute_force_physical_paths_never_leave(phys):
    """True physics along random paths of (V, 2Cf, 2Cr) in the set with the online gain
    K(eta(theta)) and piecewise constant curvature in the disturbance set."""
    inv, lk = phys["inv"], phys["lk"]
    t = lookahead_transform(lk)
    ti = np.linalg.inv(t)
    c = 0.5 * lk**2
    pz = inv.Pz
    rng = np.random.default_rng(11)

    def segment(rng):
        v = rng.choice([V_RANGE[0], V_RANGE[1], rng.uniform(*V_RANGE)])
        lam = rng.choice([0.0, 1.0, rng.uniform()])
        cl, e = _phys_loop(phys, v, lam)
        acl = t @ cl @ ti
        kap = rng.choice([-1.0, 1.0]) * min(KAPPA_MAX, AY_MAX / v**2)
        g = t @ (e @ np.array([v, -lk]) - c * cl[:, 0]) * kap
        return lambda z: acl @ z + g

    e_max = _walk_inside(pz, rng, 25, segment)
    assert e_max <= inv.e_y_max_m * (1.0 + 1e-6)


def _phys_file(phys):
    from lpvlane.synthesis.export import _vehicle_numbers

    veh = _vehicle_numbers(phys["veh"])
    off, sc, us, ve = phys["sched"]
    vt = theta_from(ve[:, 0], 72e3, 59e3)
    a, b, _ = phys["lpv"].evaluate(vt)
    return {"schema": "lpvlane.controller/2", "design": "lpv-reduced", "state_order": [],
            "vertex_models": [{"A": ai.tolist(), "B": bi.tolist()} for ai, bi in zip(a, b)],
            "tau": 1.0, "alpha": 0.5, "gamma": 0.0, "certificate": {},
            "vehicle": veh, "gains": [k.tolist() for k in phys["gains"]], "P": np.eye(4).tolist(),
            "state_scale": list(phys["s"].state_scale),
            "normalization": {"offset": off.tolist(), "scale": sc.tolist()}, "U_s": us.tolist(),
            "polytope": {"vertices_eta": ve.tolist(), "vertices_theta": vt.tolist()},
            "invariant": json.loads(json.dumps(phys["inv"].as_dict()))}


def test_recheck_of_the_physical_invariant_rejects_tampering(phys):
    import copy

    from lpvlane.synthesis.certificate import CertificateReport
    from lpvlane.synthesis.export import VerifyContext, _check_invariant

    def reasons(data):
        return _check_invariant(VerifyContext(data), CertificateReport.__new__(CertificateReport))

    good = _phys_file(phys)
    assert reasons(good) == []
    bad = copy.deepcopy(good)  # a stiffness polygon that no longer holds the data's extremes
    sv = np.asarray(bad["invariant"]["parameter_set"]["stiffness_vertices_nprad"])
    bad["invariant"]["parameter_set"]["stiffness_vertices_nprad"] = (
        sv.mean(axis=0) + 0.5 * (sv - sv.mean(axis=0))).tolist()
    assert any("witnesses" in r for r in reasons(bad))
    bad = copy.deepcopy(good)
    bad["invariant"]["e_y_max_m"] *= 0.9
    assert any("e_y_max_m" in r for r in reasons(bad))
    bad = copy.deepcopy(good)
    bad["gains"][0][0][0] *= 1.5
    assert any("LMIs fail" in r for r in reasons(bad))


def test_every_equilibrium_inside_and_the_bound_is_tight(phys):
    """Steady cornering at any admissible (theta, kappa) is an equilibrium, so it lies in the
    invariant set; the worst one comes within 25 % of the e_y bound (the set is not loose)."""
    inv, lk = phys["inv"], phys["lk"]
    t = lookahead_transform(lk)
    ti = np.linalg.inv(t)
    c = 0.5 * lk**2
    worst_level, worst_ey = 0.0, 0.0
    for v in np.linspace(*V_RANGE, 13):
        for lam in (0.0, 0.5, 1.0):
            acl, e = _phys_loop(phys, v, lam)
            kap = min(KAPPA_MAX, AY_MAX / v**2)
            z = -np.linalg.solve(t @ acl @ ti, t @ (e @ np.array([v, -lk]) - c * acl[:, 0])) * kap
            worst_level = max(worst_level, float(z @ inv.Pz @ z))
            worst_ey = max(worst_ey, abs(z[0]))
    assert worst_level <= 1.0
    assert worst_ey >= 0.4 * inv.e_y_max_m


def test_no_admissible_model_pushes_out_of_the_boundary(phys):
    """Pointwise, with the true physics: on boundary points of the ellipsoid (random, and the
    |e_y|-extreme ones) d/dt z'Pz z <= 0 for every (theta, kappa) of a grid of the sets; a
    shrunk ellipsoid (1.6 Pz) fails the same test, so the test can fail."""
    inv, lk = phys["inv"], phys["lk"]
    t = lookahead_transform(lk)
    ti = np.linalg.inv(t)
    c = 0.5 * lk**2
    models = []
    for v in np.linspace(*V_RANGE, 9):
        for lam in (0.0, 0.5, 1.0):
            acl, e = _phys_loop(phys, v, lam)
            g = t @ (e @ np.array([v, -lk]) - c * acl[:, 0]) * min(KAPPA_MAX, AY_MAX / v**2)
            models.append((t @ acl @ ti, g))

    def worst_rate(pz):
        rng = np.random.default_rng(5)
        z = rng.standard_normal((4000, 4))
        qz = np.linalg.inv(pz)
        z = np.vstack([z, qz[0], -qz[0]])  # the |e_y|-extreme points
        z /= np.sqrt(np.einsum("ni,ij,nj->n", z, pz, z))[:, None]
        worst = -np.inf
        for az, g in models:
            base = 2 * np.einsum("ni,ij,nj->n", z, pz, z @ az.T)
            push = 2 * np.abs(z @ pz @ g)  # kappa = +-kbar, the worse sign
            worst = max(worst, float(np.max(base + push)))
        return worst

    assert worst_rate(inv.Pz) <= 1e-9
    assert worst_rate(1.6 * inv.Pz) > 0


def test_run_check_picks_the_set_and_flags_exceedance(phys):
    import pandas as pd

    from lpvlane.synthesis.certified import run_invariant_check

    data = _phys_file(phys)
    n = 50

    def run(v, ey):
        return pd.DataFrame({"vx_mps": np.full(n, v), "cf_axle_nprad": 72e3,
                             "cr_axle_nprad": 59e3, "kappa_road_1pm": 0.005,
                             "e_y_m": np.linspace(0, ey, n), "e_yL_m": 0.0, "de_y_mps": 0.0,
                             "e_psi_rad": 0.0, "yaw_rate_radps": 0.0, "steer_rad": 0.01})

    bound = phys["inv"].e_y_max_m
    ok = run_invariant_check(data, run(20.0, 0.5 * bound))
    assert ok["in_set"] and not ok["exceeded"] and ok["ey_bound_m"] == bound
    assert run_invariant_check(data, run(20.0, 1.1 * bound))["exceeded"]
    fast = run_invariant_check(data, run(27.0, 0.1))
    assert not fast["in_set"] and fast["why_outside"]


def test_speed_local_pairs_reproduce_the_closed_loop(phys):
    """The relaxation behind physical_pairs: A_cl(theta) = sum_i alpha_i sum_jj' beta_j beta_j'
    (A_ij + B_j K_ij') exactly (B depends on 2Cf only), so pairs within a speed vertex suffice."""
    from lpvlane.synthesis.invariant import affine_gains, physical_pairs, speed_polygon

    pset, lpv = phys["pset"], phys["lpv"]
    vt = pset.vertices_theta
    A, B, _ = lpv.evaluate(vt)
    K = affine_gains(phys["gains"], vt, *phys["sched"])
    nk = pset.stiffness_vertices_nprad.shape[0]
    pairs = physical_pairs(pset, B, one_gain=False)
    assert len(pairs) == 3 * nk * (nk + 1) // 2 and all(i // nk == j // nk for i, j in pairs)
    vu = speed_polygon(pset.speed_range_mps, pset.n_tangents)
    rng = np.random.default_rng(2)
    for _ in range(10):
        v = rng.uniform(*V_RANGE)
        alpha = np.linalg.lstsq(np.vstack([vu.T, np.ones(3)]), np.array([v, 1 / v, 1.0]),
                                rcond=None)[0]
        beta = rng.dirichlet([1.0] * nk)
        cf, cr = beta @ pset.stiffness_vertices_nprad
        th = theta_from(v, cf, cr)
        a, b, _ = lpv.evaluate(th)
        direct = a + b @ affine_gains(phys["gains"], th[None], *phys["sched"])[0]
        pair_sum = sum(alpha[i] * beta[j] * beta[jj] * (A[i * nk + j] + B[i * nk + j]
                                                         @ K[i * nk + jj])
                       for i in range(3) for j in range(nk) for jj in range(nk))
        assert np.allclose(direct, pair_sum, rtol=1e-9, atol=1e-9)
