"""Synthesis: settings validation, Q-form vs P-form consistency, designs, infeasibility, export."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from lpvlane.errors import CertificateError, InfeasibleError, ParameterError
from lpvlane.synthesis import (SynthesisSettings,
                               certify, controller_dict, design, design_lti, load_controller,
                               lti_point, model_from_numbers, verify_controller_json,
                               write_controller_json)
from lpvlane.vehicle import lateral_matrices

# Fast settings for tests: no alpha_max search unless asked (it is a bisection).
FAST = dict(with_alpha_max=False)


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def test_settings_validation_names_field():
    with pytest.raises(ParameterError, match="alpha"):
        SynthesisSettings(alpha=-1.0)
    with pytest.raises(ParameterError, match="objective"):
        SynthesisSettings(objective="fast")
    with pytest.raises(ParameterError, match="state_scale"):
        SynthesisSettings(state_scale=(1.0, 1.0, 1.0))
    s = SynthesisSettings(solvers=["clarabel"], state_scale=[1, 0.5, 0.05, 0.05])
    assert s.solvers == ("CLARABEL",) and isinstance(s.state_scale, tuple)
    assert SynthesisSettings.from_dict(s.to_dict()) == s


def test_online_controller_uses_lpv_membership_for_simplex_and_box():
    """The loader's xi(theta) is lpv's exact membership: eta = V xi inside, projection outside."""
    from lpvlane.lpv.polytope import Box, polytope_from_vertices

    from lpvlane.synthesis.export import OnlineController

    rng = np.random.default_rng(5)
    us, _ = np.linalg.qr(rng.normal(size=(5, 2)))      # orthonormal U_s (l = 5, m = 2)
    offset, scale = rng.normal(size=5) * 10, rng.uniform(0.5, 2.0, 5)

    def theta_of(eta):                                # N^-1(U_s eta)
        return offset + scale * (us @ np.asarray(eta, float))

    def controller(vertices_eta):
        n = len(vertices_eta)
        return OnlineController({
            "design": "lpv-reduced", "gains": rng.normal(size=(n, 1, 4)).tolist(),
            "normalization": {"method": "minmax", "offset": offset.tolist(),
                              "scale": scale.tolist()},
            "U_s": us.tolist(), "polytope": {"vertices_eta": np.asarray(vertices_eta).tolist()}})

    # simplex (0,0), (1,0), (0,1): barycentric coordinates [1 - a - b, a, b]
    v = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    assert polytope_from_vertices(v).kind != "box"
    c = controller(v)
    np.testing.assert_allclose(c.xi(theta_of([0.2, 0.3])), [0.5, 0.2, 0.3], atol=1e-12)
    np.testing.assert_allclose(c.gain(theta_of([0.2, 0.3])),
                               0.5 * c.gains[0] + 0.2 * c.gains[1] + 0.3 * c.gains[2], rtol=1e-12)
    assert c.outside_count == 0
    # outside: Euclidean projection of (1, 1) onto the face x + y = 1 is (0.5, 0.5)
    np.testing.assert_allclose(c.xi(theta_of([1.0, 1.0])), [0.0, 0.5, 0.5], atol=1e-12)
    assert c.outside_count == 1
    # box [0, 1] x [0, 2]: multilinear coordinates in lpv order (bit i -> upper bound of axis i)
    box = Box(np.zeros(2), np.array([1.0, 2.0]))
    assert isinstance(polytope_from_vertices(box.vertices), Box)
    c = controller(box.vertices)
    u1, u2 = 0.25, 1.5 / 2.0
    np.testing.assert_allclose(c.xi(theta_of([0.25, 1.5])),
                               [(1 - u1) * (1 - u2), u1 * (1 - u2), (1 - u1) * u2, u1 * u2],
                               atol=1e-12)
    np.testing.assert_allclose(c.xi(theta_of([3.0, -1.0])), [0, 1, 0, 0], atol=1e-12)  # clipped
    assert c.outside_count == 1
    batch = np.array([theta_of([0.25, 1.5]), theta_of([0.5, 0.5])])
    np.testing.assert_allclose(c.xi(batch)[0], c.xi(batch[0]), atol=1e-14)
    with pytest.raises(ParameterError):
        polytope_from_vertices(box.vertices[::-1])


def test_lti_feasible_certified_and_realistic(lpv, reduction, theta):
    d = design("lti", reduction, lpv, SynthesisSettings(), theta, **FAST)
    assert d.certified and d.max_eig_phi < 0 and d.min_eig_P > 0
    k = d.gains[0, 0]
    assert -0.1 <= k[0] < 0            # car left of lane -> steer right; |K0| <= gain bound
    assert max(d.certificate.closed_loop_max_real) < 0
    assert d.gamma_required is not None and d.gamma_holds is (d.gamma_required <= d.gamma)
    np.testing.assert_allclose(d.vertices_theta[0, 0], 50 / 3.6)


def test_qform_certificate_matches_independent_phi(lpv, reduction, theta):
    d = design("lpv-reduced", reduction, lpv, SynthesisSettings(), theta, **FAST)
    assert d.certified and d.n_vertices == 8 and d.lmi_count == 36
    # Recompute one pairwise sum by hand (no library helper) in the scaled coordinates.
    D = np.diag(d.settings.state_scale)
    a, b, _ = lpv.evaluate(d.vertices_theta)
    ps = D @ d.P @ D
    n = 4
    worst = -np.inf
    for p in range(8):
        for q in range(p, 8):
            mats = []
            for i, j in ((p, q), (q, p)):
                acl = np.linalg.solve(D, a[i] + b[i] @ d.gains[j]) @ D
                top = acl.T @ ps + ps @ acl + d.alpha * ps + d.tau * d.gamma**2 * np.eye(n)
                mats.append(np.block([[top, ps], [ps, -d.tau * np.eye(n)]]))
            m = mats[0] if p == q else mats[0] + mats[1]
            worst = max(worst, np.linalg.eigvalsh(m / np.linalg.eigvalsh(ps)[-1])[-1])
    assert worst < 0
    np.testing.assert_allclose(worst, d.max_eig_phi, rtol=1e-6)


def test_infeasible_raises_with_diagnosis(lpv, reduction, theta):
    s = SynthesisSettings(alpha=15.0, gain_bound_rad=0.01)
    with pytest.raises(InfeasibleError) as exc:
        design("lti", reduction, lpv, s, theta)
    diag = exc.value.diagnosis
    assert diag["vertices_failing_alone"] == [0]
    assert diag["alpha_max"] < 15.0 and diag["suggestions"]


def test_flipped_gain_fails_reverification(lpv, vehicle, reduction, theta, tmp_path):
    d = design("lpv-reduced", reduction, lpv, SynthesisSettings(), theta, **FAST)
    path = write_controller_json(controller_dict(d, vehicle, reduction), tmp_path / "c.json")
    data = json.loads(path.read_text())
    for key in ("schema", "design", "vehicle", "state_order", "conventions", "theta_names",
                "normalization", "U_s", "polytope", "vertex_models", "gains", "P", "alpha",
                "gamma", "objective", "certificate"):
        assert key in data
    assert verify_controller_json(path).certified
    ctrl = load_controller(path)
    th = theta[:5]
    k = ctrl.gain(th)
    assert k.shape == (5, 1, 4) and ctrl.outside_count == 0
    np.testing.assert_allclose(ctrl.gain(th[0]), k[0])
    bad = json.loads(path.read_text())
    bad["gains"][0][0][0] *= -1.0
    rep = verify_controller_json(bad)
    assert not rep.certified and rep.max_eig_phi > 0
    with pytest.raises(CertificateError):
        load_controller(bad)
    bad2 = json.loads(path.read_text())
    bad2["vehicle"]["mass_kg"] *= 1.1
    assert not verify_controller_json(bad2).certified


def test_model_from_numbers_matches_vehicle(vehicle):
    th = np.array([20.0, 70e3, 3500.0, 60e3, 3000.0])
    veh = {"mass_kg": vehicle.mass_kg, "yaw_inertia_kgm2": vehicle.yaw_inertia_kgm2,
           "lf_m": vehicle.lf_m, "lr_m": vehicle.lr_m, "lookahead_m": vehicle.lookahead_m}
    a, b, e = model_from_numbers(veh, th)
    a2, b2, e2 = lateral_matrices(vehicle, 20.0, 70e3, 60e3)
    np.testing.assert_allclose(a, a2)
    np.testing.assert_allclose(b, b2)
    np.testing.assert_allclose(e, e2)


def test_lti_alpha_max_and_invariant(lpv, reduction, theta):
    s = SynthesisSettings()
    d = design_lti(lpv, lti_point(reduction, theta), s, theta)
    assert d.alpha_max is not None and d.alpha_max >= s.alpha
    inv = d.invariant
    assert inv is not None and inv.e_yL_max_m > 0 and inv.e_y_max_m > 0
    # the bound is a level set of P: check one boundary point of the e_yL extreme
    pinv = np.linalg.inv(d.P)
    x = pinv[:, 0] * np.sqrt(inv.level / pinv[0, 0])
    np.testing.assert_allclose(x @ d.P @ x, inv.level, rtol=1e-9)
    np.testing.assert_allclose(x[0], inv.e_yL_max_m, rtol=1e-9)


def test_gamma_max_warm_bracket_same_bound_fewer_solves(lpv, reduction, theta):
    from lpvlane.synthesis.design import gamma_max, scale_models, vertex_models
    from lpvlane.synthesis.lmi import build_problem

    s = SynthesisSettings()
    d = design("lti", reduction, lpv, s, theta, **FAST)
    A, B, E = vertex_models(lpv, d.vertices_theta)
    probs = [build_problem(*scale_models(A, B, E, s.state_scale), s, objective="feasibility")
             for _ in range(2)]
    cold = gamma_max(A, B, E, s, prob=probs[0])
    warm = gamma_max(A, B, E, s, prob=probs[1], known_feasible=d.gamma)
    assert d.gamma <= warm and cold > 0
    assert abs(warm - cold) <= 2 * s.bisection_rel_tol * max(warm, cold)
    assert probs[1].n_solves < probs[0].n_solves


@pytest.mark.parametrize("objective", ["hinf", "feasibility"])
def test_other_objectives_certify(lpv, reduction, theta, objective):
    d = design("lti", reduction, lpv, SynthesisSettings(objective=objective), theta, **FAST)
    assert d.certified


def test_certify_rejects_unstable():
    a = np.array([[[1.0]]])
    b = np.array([[[1.0]]])
    rep = certify(a, b, np.array([[[0.0]]]), np.array([[1.0]]), 1.0, 0.1, 0.0)
    assert not rep.certified and rep.reasons
