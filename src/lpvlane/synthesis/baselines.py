"""Fair baselines and the robust variants, all through the same Design / controller.json path.

* ``lti-robust``: one gain for the whole reduced polytope (every vertex model closed with the
  same K, vertex LMIs only: with one gain the pairwise products are implied), same objective
  and settings as the scheduled designs. Exported as a polytopic controller with identical
  vertex gains, so ``verify_controller_json`` re-checks the robust certificate.
* ``lqr-scheduled``: continuous LQR gains at frozen speeds (the data's speed range ends, mean
  axle stiffness), interpolated linearly in V_x online. It is represented as a 1-D polytope in
  ``eta = (V_x - offset_1) / scale_1`` (``U_s = e_1``), i.e. the existing scheduler; its
  Lyapunov certificate (P, tau at the largest alpha found) comes from an analysis LMI with the
  fixed gains, so it is re-checked like every other controller.json.
* ``lpv-reduced-robust``, ``lpv-full-robust``: the reduced (over the PCA residual product set of
  :mod:`lpvlane.synthesis.residual` when data are given) and full designs with the robust
  settings (:meth:`SynthesisSettings.robust`).

Every design of this module, and every design of :func:`lpvlane.synthesis.design.design`, gets
a certified delay margin (:mod:`lpvlane.synthesis.delay`) in ``Design.extra["delay_margin"]``.
"""

from __future__ import annotations


import cvxpy as cp
import numpy as np

from lpvlane.errors import InfeasibleError
from lpvlane.synthesis.certificate import certify
from lpvlane.vehicle.lateral import AffineLPV, theta_from
from lpvlane.synthesis.lmi import solve_first

#: Speeds of the lqr-scheduled design when no data are given [m/s] (30 and 130 km/h).
LQR_SPEEDS_DEFAULT_MPS: tuple[float, float] = (30.0 / 3.6, 130.0 / 3.6)


def lqr_gains(lpv: AffineLPV, vertices_theta: np.ndarray, q_diag, r: float) -> np.ndarray:
    """Continuous LQR gain at each vertex, paper's sign (delta = K x), shape (N, 1, 4)."""
    import control

    A, B, _ = lpv.evaluate(np.atleast_2d(vertices_theta))
    out = []
    for a, b in zip(A, B):
        k, _, _ = control.lqr(a, b, np.diag(q_diag), np.array([[r]]))
        out.append(-np.asarray(k, float).reshape(1, 4))
    return np.stack(out)


def analysis_certificate(A, B, K, *, state_scale, gamma: float, alpha_hi: float,
                         margin: float, rel_tol: float = 0.05, pairs=None, gain_index=None,
                         gain_bound: float | None = None, search: bool = True):
    """P, tau and the largest alpha (bisection) for which the paper's P-form conditions hold
    with FIXED gains K (every pair, as :func:`lpvlane.synthesis.certificate.certify` checks).

    ``alpha_hi`` is tried first (one solve when it holds). ``search=False``: only
    ``alpha_hi`` (a caller that needs exactly that decay rate skips the bisection).
    Returns ``(alpha, P, tau, report)``; raises InfeasibleError when not even alpha = 0 (with
    ``search=False``: ``alpha_hi``) holds.
    """
    A = np.asarray(A, float)
    nv, n = A.shape[0], A.shape[1]
    d = np.asarray(state_scale, float)
    As = A * d[None, None, :] / d[None, :, None]
    Bs = B / d[None, :, None]
    Ks = np.asarray(K, float).reshape(-1, 1, n) * d[None, None, :]
    gi = np.arange(nv) if gain_index is None else np.asarray(gain_index, int)
    prs = pairs if pairs is not None else [(p, q) for p in range(nv) for q in range(p, nv)]
    P = cp.Variable((n, n), symmetric=True)
    tau = cp.Variable(nonneg=True)
    al = cp.Parameter(nonneg=True)
    eye = np.eye(n)

    def phi(p, q):
        acl = As[p] + Bs[p] @ Ks[gi[q]]
        top = acl.T @ P + P @ acl + al * P + tau * gamma**2 * eye
        return cp.bmat([[top, P], [P, -tau * eye]])

    # Same normalisation and gain bound as the synthesis (re-checked in controller.json): the
    # unit ball of scaled initial states inside {x~' P~ x~ <= 1} (P~ <= I) and
    # |K x| <= gain_bound on it ([[u^2, K~], [K~', P~]] >= 0).
    cons = [P >> 1e-6 * eye, P << eye]
    if gain_bound is not None:
        for kq in Ks:
            cons.append(cp.bmat([[np.array([[gain_bound**2]]), kq], [kq.T, P]]) >> 0)
    for p, q in prs:
        m = phi(p, q) if p == q else phi(p, q) + phi(q, p)
        cons.append(0.5 * (m + m.T) << -1e-6 * np.eye(2 * n))
    prob = cp.Problem(cp.Minimize(-cp.lambda_min(P)), cons)
    # The SCS fallback gets its own Problem (same variables): CVXPY keeps one compiled chain
    # per Problem, so alternating solvers on one Problem recompiled it at every switch.
    prob_scs = cp.Problem(cp.Minimize(-cp.lambda_min(P)), cons)

    def solve(a):
        al.value = a
        # Clarabel stops without a status near and above the largest alpha; SCS's default
        # 100000 iterations then spend seconds proving infeasibility. Its answer is only a
        # candidate for the numpy certificate either way (an infeasible alpha can never pass
        # it), so it gets 2000, as the synthesis searches (design._feasible).
        group = solve_first(prob, ("CLARABEL",))
        if group == "failed":
            group = solve_first(prob_scs, ("SCS",), {"SCS": {"max_iters": 2000}})
        if group not in ("optimal", "inaccurate"):
            return None
        ps = np.asarray(P.value, float)
        po = ps * (1.0 / d)[:, None] * (1.0 / d)[None, :]
        rep = certify(A, B, K, po, float(tau.value), a, gamma, state_scale=d, margin=margin,
                      gain_index=gain_index, pairs=pairs)
        return (po, float(tau.value), rep) if rep.certified else None

    lo, hi = 0.0, alpha_hi
    res_hi = solve(hi)
    if res_hi is not None:
        return hi, *res_hi
    best = solve(0.0) if search else None
    if best is None:
        raise InfeasibleError("fixed gains: no common Lyapunov certificate even at alpha = "
                              f"{0.0 if search else alpha_hi:g}", {"n_vertices": nv})
    while hi - lo > rel_tol * max(lo, 0.05):
        mid = 0.5 * (lo + hi)
        r = solve(mid)
        if r is not None:
            lo, best = mid, r
        else:
            hi = mid
    return lo, *best


def lqr_speed_vertices(reduction: dict, theta_data: np.ndarray | None) -> np.ndarray:
    """theta at the two ends of the data's speed range with the mean stiffness (2, 5)."""
    if theta_data is not None:
        th = np.atleast_2d(theta_data)
        v = (float(th[:, 0].min()), float(th[:, 0].max()))
        cf, cr = float(th[:, 1].mean()), float(th[:, 3].mean())
    else:
        lo = reduction["theta_box"]["lower"]
        hi = reduction["theta_box"]["upper"]
        v = (float(lo[0]), float(hi[0]))
        mean = reduction["theta_mean"]
        cf, cr = float(mean[1]), float(mean[3])
    return theta_from(np.array(v), np.array([cf, cf]), np.array([cr, cr]))


def _reduced_schedule(reduction: dict, vertices_theta: np.ndarray, basis: np.ndarray,
                      vertices_eta: np.ndarray):
    """schedule(theta) -> (model theta, xi, outside) for gamma_required in design._finish."""
    from lpvlane.lpv.membership import Membership
    from lpvlane.lpv.polytope import polytope_from_vertices

    norm = reduction["normalization"]
    off, sc = np.asarray(norm["offset"], float), np.asarray(norm["scale"], float)
    coords = Membership(polytope_from_vertices(vertices_eta))

    def schedule(th):
        eta = ((th - off) / sc) @ basis
        xi, out = coords.coords_batch(np.atleast_2d(eta), return_outside=True)
        return xi @ vertices_theta, xi, out

    return schedule


def design_lti_robust(reduction: dict, lpv: AffineLPV, settings, theta_data=None,
                      kappa_max=None, with_alpha_max: bool = True):
    """One gain over the reduced polytope's vertex models (same objective and settings).

    Vertex LMIs ``L_ii`` only (one gain: every pair sum is the sum of two vertex LMIs).
    The Design carries N identical vertex gains, so the online scheduler, the P-form
    certificate and controller.json treat it like any polytopic design.
    """
    import time

    from lpvlane.errors import CertificateError
    from lpvlane.synthesis.design import _certify, _finish, scale_models, vertex_models
    from lpvlane.synthesis.lmi import build_problem

    s = settings
    poly = reduction["polytope"]
    vt = np.asarray(poly["vertices_theta"], float)
    ve = np.asarray(poly["vertices_eta"], float)
    A, B, E = vertex_models(lpv, vt)
    As, Bs, Es = scale_models(A, B, E, s.state_scale)
    nv = vt.shape[0]
    gi = np.zeros(nv, int)
    t0 = time.perf_counter()
    prob = build_problem(As, Bs, Es, s, gain_index=gi, pairs=[(i, i) for i in range(nv)])
    build = time.perf_counter() - t0
    out = prob.solve(s.alpha, s.gamma, s)
    if out.group == "infeasible" or not out.has_values:
        raise InfeasibleError(f"lti-robust: LMIs infeasible at alpha = {s.alpha:g} "
                              f"({out.solver}: {out.status})", {"design": "lti-robust"})
    # _certify recovers K from Y Q^-1 (one gain) and checks every pair with the N copies.
    out.Y = [out.Y[0]] * nv
    k, p, tau, rep = _certify(A, B, out, s.alpha, s.gamma, s)
    if not rep.certified:
        raise CertificateError(f"lti-robust: numpy certificate failed: {rep.reasons}")
    amax = None  # alpha_max of a shared gain: not searched (kept cheap)
    res = {"gains": k,
           "P": p, "tau": tau, "report": rep, "gamma": s.gamma, "gamma_max": None,
           "alpha_max": amax, "compile_s": out.compile_s + build, "solve_s": out.solve_s,
           "lmi_count": prob.lmi_count, "solver": out.solver, "status": out.status,
           "objective_value": out.objective_value}
    sched = _reduced_schedule(reduction, vt, np.asarray(reduction["U_s"], float), ve)
    d = _finish("lti-robust", s, res, A, B, vt, ve, str(poly.get("type", "unknown")), lpv,
                theta_data, sched, kappa_max)
    d.extra["U_s"] = np.asarray(reduction["U_s"], float).tolist()
    return d


def design_lqr_scheduled(reduction: dict, lpv: AffineLPV, settings, theta_data=None,
                         kappa_max=None):
    """LQR at the two ends of the speed range (mean stiffness), linear in V_x online.

    Certificate: the paper's P-form conditions with the fixed LQR gains at the largest alpha
    found by :func:`analysis_certificate` (gamma = settings.gamma, else 0).
    """
    import time

    from lpvlane.synthesis.design import _finish, vertex_models

    s = settings
    t0 = time.perf_counter()
    vt = lqr_speed_vertices(reduction, theta_data)
    K = lqr_gains(lpv, vt, s.lqr_state_weights, s.lqr_input_weight)
    A, B, E = vertex_models(lpv, vt)
    gamma = s.gamma
    try:
        alpha, P, tau, rep = analysis_certificate(A, B, K, state_scale=s.state_scale,
                                                  gamma=gamma, alpha_hi=s.alpha_search_max,
                                                  margin=s.certificate_margin,
                                                  gain_bound=s.gain_bound_rad)
    except InfeasibleError:
        gamma = 0.0
        alpha, P, tau, rep = analysis_certificate(A, B, K, state_scale=s.state_scale,
                                                  gamma=gamma, alpha_hi=s.alpha_search_max,
                                                  margin=s.certificate_margin,
                                                  gain_bound=s.gain_bound_rad)
    # 1-D scheduling on the line through the two design points in normalised theta
    # (offset = the low-speed point, U_s = the unit direction): eta runs from 0 at the low to
    # |.| at the high speed, so K is linear in eta, i.e. (mostly) in V_x; the vertex set is
    # consistent with N^-1(U_s eta) as controller.json's re-check requires.
    sc = np.asarray(reduction["normalization"]["scale"], float)
    off = vt[0].copy()
    direc = (vt[1] - vt[0]) / sc
    length = float(np.linalg.norm(direc))
    basis = (direc / length).reshape(-1, 1)
    ve = np.array([[0.0], [length]])
    red_line = dict(reduction, normalization={"method": "lqr-line", "offset": off.tolist(),
                                              "scale": sc.tolist()})
    res = {"gains": K, "P": P, "tau": tau, "report": rep, "gamma": gamma, "gamma_max": None,
           "alpha_max": alpha, "compile_s": 0.0, "solve_s": time.perf_counter() - t0,
           "lmi_count": 3, "solver": "CLARABEL", "status": "analysis",
           "objective_value": None}
    sched = _reduced_schedule(red_line, vt, basis, ve)
    d = _finish("lqr-scheduled", s.replace(alpha=alpha), res, A, B, vt, ve, "simplex", lpv,
                theta_data, sched, kappa_max)
    d.extra["U_s"] = basis.tolist()
    d.extra["normalization"] = red_line["normalization"]
    d.extra["lqr"] = {"state_weights": list(s.lqr_state_weights),
                      "input_weight": s.lqr_input_weight,
                      "speeds_mps": vt[:, 0].tolist()}
    return d
