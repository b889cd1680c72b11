"""The three designs (lti, lpv-full, lpv-reduced) with identical settings, certified in numpy.

Flow of every design: vertex models -> scaled state ``x~ = D^-1 x`` -> Q-form LMIs
(:mod:`~lpvlane.synthesis.lmi`, compiled once) -> solve -> numpy certificate in the paper's P form
(:mod:`~lpvlane.synthesis.certificate`) -> ``alpha_max`` by bisection -> ``gamma_required`` on
the data -> invariant ellipsoid. A design is returned only if the certificate passes; an
infeasible problem raises :class:`~lpvlane.errors.InfeasibleError` with a per-vertex diagnosis.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lpvlane.lpv.membership import Membership
from lpvlane.lpv.polytope import Box, polytope_from_vertices
from lpvlane.errors import CertificateError, InfeasibleError, ParameterError, SolverFailure
from lpvlane.synthesis.certificate import CertificateReport, certify, gamma_required
from lpvlane.synthesis.invariant import InvariantEllipsoid, invariant_ellipsoid
from lpvlane.synthesis.lmi import LmiProblem, SolveOutcome, build_problem
from lpvlane.synthesis.settings import SynthesisSettings
from lpvlane.validation import check_choice
from lpvlane.vehicle.lateral import AffineLPV, theta_from

#: The paper's designs (reproduce keeps exactly these).
PAPER_KINDS: tuple[str, ...] = ("lti", "lpv-full", "lpv-reduced")
#: Robust designs and baselines of issue #10 (synthesis.baselines).
ROBUST_KINDS: tuple[str, ...] = ("lpv-reduced-robust", "lpv-full-robust", "lti-robust",
                                 "lqr-scheduled")
DESIGN_KINDS: tuple[str, ...] = PAPER_KINDS + ROBUST_KINDS
#: The kinds designed with :meth:`SynthesisSettings.robust` (the robust objective), whose
#: design depends on the camera noise (``SynthesisSettings.camera_noise_m``): suites pass each
#: scenario's camera noise to these only (lqr-scheduled and the paper's kinds ignore it).
NOISE_AWARE_KINDS: tuple[str, ...] = ("lpv-reduced-robust", "lpv-full-robust", "lti-robust")
#: LTI design speed of the paper: 50 km/h.
LTI_SPEED_MPS: float = 50.0 / 3.6
#: Default largest curvature for the invariant set: the interchange's 80 m radius.
DEFAULT_KAPPA_MAX: float = 1.0 / 80.0


@dataclass
class Design:
    """A certified controller and everything needed to report and export it.

    Timings refer to the main design solve: ``compile_s`` is CVXPY's canonicalisation on the
    first solve, ``solve_s`` the solver's own time. ``gains`` has shape (N, 1, 4), delta = K x.
    """

    kind: str
    settings: SynthesisSettings
    vertices_theta: np.ndarray
    vertices_eta: np.ndarray | None
    polytope_type: str
    gains: np.ndarray
    P: np.ndarray
    tau: float
    alpha: float
    gamma: float
    alpha_max: float | None
    gamma_max: float | None
    gamma_required: float | None
    gamma_holds: bool | None
    max_eig_phi: float
    min_eig_P: float
    certified: bool
    certificate: CertificateReport
    closed_loop_eigs: list[list[complex]]
    compile_s: float
    solve_s: float
    lmi_count: int
    n_vertices: int
    solver: str
    status: str
    objective: str
    objective_value: float | None
    outside_count: int = 0
    n_samples: int = 0
    invariant: InvariantEllipsoid | None = None
    extra: dict = field(default_factory=dict)

    def summary_row(self) -> dict:
        """One row of the certificate table."""
        return {
            "design": self.kind, "vertices": self.n_vertices, "lmis": self.lmi_count,
            "alpha": self.alpha, "alpha_max": self.alpha_max, "gamma": self.gamma,
            "gamma_required": self.gamma_required, "gamma_holds": self.gamma_holds,
            "max_eig_phi": self.max_eig_phi, "min_eig_P": self.min_eig_P,
            "certified": self.certified, "compile_s": self.compile_s, "solve_s": self.solve_s,
        }


def vertex_models(lpv: AffineLPV, vertices_theta: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, B_phi) at each vertex, shapes (N, 4, 4), (N, 4, 1), (N, 4, 2)."""
    return lpv.evaluate(np.atleast_2d(np.asarray(vertices_theta, float)))


def scale_models(A: np.ndarray, B: np.ndarray, E: np.ndarray, state_scale: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Models in the scaled state ``x~ = D^-1 x``: ``(D^-1 A D, D^-1 B, D^-1 E)``.

    Why: the state mixes metres and radians, so the paper's ``||g|| <= gamma ||x||`` and a unit
    ball of initial states are meaningless unscaled; in ``x~`` every state is "1 = typical".
    """
    d = np.asarray(state_scale, float)
    return A * d[None, None, :] / d[None, :, None], B / d[None, :, None], E / d[None, :, None]


def _certify(A, B, out: SolveOutcome, alpha: float, gamma: float, s: SynthesisSettings
             ) -> tuple[np.ndarray, np.ndarray, float, CertificateReport]:
    """Recover P, K in original coordinates from the scaled Q-form solution and certify."""
    d = np.asarray(s.state_scale)
    ks = out.gains()                                   # K~ = Y Q~^-1
    k = ks / d[None, None, :]                          # K = K~ D^-1
    ps = np.linalg.inv(0.5 * (out.Q + out.Q.T))         # P~ = Q~^-1
    p = ps / d[:, None] / d[None, :]                   # P = D^-1 P~ D^-1
    tau = 1.0 / max(out.sigma, 1e-300)
    rep = certify(A, B, k, p, tau, alpha, gamma, state_scale=d, margin=s.certificate_margin,
                  min_eig_p=s.min_eig_p)
    return k, p, tau, rep


def _feasible(prob: LmiProblem, A, B, alpha: float, gamma: float, s: SynthesisSettings) -> bool:
    """Feasible = the solver returned values AND the numpy certificate passes.

    Searches cap the SCS fallback at 2000 iterations: near the feasibility boundary a capped
    solve only makes the search conservative, while 20000 SCS iterations cost seconds each.
    """
    search = s.replace(scs_max_iters=min(s.scs_max_iters, 2000))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            out = prob.solve(alpha, gamma, search)
        except SolverFailure:  # every solver failed: "not shown feasible"; a bug still raises
            return False
    if not out.has_values:
        return False
    return _certify(A, B, out, alpha, gamma, s)[3].certified


def _bisect(test: Callable[[float], bool], lo: float, hi: float, rel_tol: float,
            check_hi: bool = True) -> float:
    """Largest x in [lo, hi] with test(x) True, given test(lo) True (monotone).

    ``check_hi=False`` when ``hi`` is already known to fail."""
    if check_hi and test(hi):
        return hi
    while hi - lo > rel_tol * max(lo, 1e-3 * hi):
        mid = 0.5 * (lo + hi)
        if test(mid):
            lo = mid
        else:
            hi = mid
    return lo


def alpha_max(A, B, E, s: SynthesisSettings, gamma: float | None = None,
              prob: LmiProblem | None = None, known_feasible: float | None = None) -> float:
    """Largest certified decay rate of the vertex set (same gain bound, gamma, normalisation).

    Returns 0.0 when not even ``alpha = 0`` is certified. Compiles once (alpha is a Parameter).
    ``known_feasible`` (e.g. the design's own certified alpha) starts a doubling bracket from
    there instead of bisecting all of ``[0, alpha_search_max]``: about half the solves, which
    matters on the 32-vertex set where one solve costs seconds.
    """
    g = s.gamma if gamma is None else gamma
    As, Bs, Es = scale_models(A, B, E, s.state_scale)
    prob = prob or build_problem(As, Bs, Es, s, objective="feasibility")

    def test(a: float) -> bool:
        return _feasible(prob, A, B, a, g, s)

    return _search_max(test, s.alpha_search_max, s.bisection_rel_tol, known_feasible)


def _search_max(test: Callable[[float], bool], hi: float, rel_tol: float,
                known_feasible: float | None) -> float:
    """Largest x in [0, hi] with test(x) True (monotone), 0.0 if not even test(0).

    With ``known_feasible > 0`` (a value already certified) a doubling bracket starts there
    and the bisection runs inside it, at the same relative tolerance; without, [0, hi]."""
    if known_feasible is not None and known_feasible > 0:
        lo = min(known_feasible, hi)
        while lo < hi:
            cand = min(2.0 * lo, hi)
            if not test(cand):
                return _bisect(test, lo, cand, rel_tol, check_hi=False)
            lo = cand
        return hi
    if not test(0.0):
        return 0.0
    return _bisect(test, 0.0, hi, rel_tol)


def gamma_max(A, B, E, s: SynthesisSettings, alpha: float | None = None,
              prob: LmiProblem | None = None, known_feasible: float | None = None) -> float:
    """Largest certified perturbation bound at ``alpha`` (0.0 if not even gamma = 0).

    ``known_feasible`` (e.g. the design's own certified gamma at this alpha) starts a
    doubling bracket from there, as in :func:`alpha_max` (about half the solves)."""
    a = s.alpha if alpha is None else alpha
    As, Bs, Es = scale_models(A, B, E, s.state_scale)
    prob = prob or build_problem(As, Bs, Es, s, objective="feasibility")
    return _search_max(lambda g: _feasible(prob, A, B, a, g, s), s.gamma_search_max,
                       s.bisection_rel_tol, known_feasible)


def diagnose(A, B, E, s: SynthesisSettings, gamma: float, kind: str = "") -> dict:
    """Why a vertex set is infeasible: which vertices fail alone, alpha_max, what to relax."""
    alone = []
    for p in range(A.shape[0]):
        sl = slice(p, p + 1)
        As, Bs, Es = scale_models(A[sl], B[sl], E[sl], s.state_scale)
        prob = build_problem(As, Bs, Es, s, objective="feasibility")
        if not _feasible(prob, A[sl], B[sl], s.alpha, gamma, s):
            alone.append(p)
    amax = alpha_max(A, B, E, s, gamma=gamma)
    suggestions = []
    if amax > 0:
        suggestions.append(f"alpha <= {amax:.3g} 1/s (largest certified decay rate of this set)")
    else:
        suggestions.append("not certifiable even at alpha = 0: relax the gain bound or gamma")
    if s.gain_bound_rad is not None:
        suggestions.append(f"a larger gain_bound_rad (now {s.gain_bound_rad:g} rad) or None")
    if gamma > 0:
        suggestions.append(f"a smaller gamma (now {gamma:g} 1/s)")
    if not alone and A.shape[0] > 1:
        suggestions.append("no vertex fails alone: the common P over the set is the obstacle; "
                           "use a tighter polytope" + (" (lpv-reduced)" if kind == "lpv-full"
                                                       else ""))
    return {"design": kind, "n_vertices": int(A.shape[0]), "alpha": s.alpha, "gamma": gamma,
            "vertices_failing_alone": alone, "alpha_max": amax, "suggestions": suggestions}


def synthesize(A, B, E, s: SynthesisSettings, kind: str = "", with_alpha_max: bool = True
               ) -> dict:
    """Solve, certify and search over one vertex set (original coordinates in, out).

    Returns a dict with gains, P, tau, the certificate report and timings. Raises
    InfeasibleError (with :func:`diagnose`) or CertificateError.
    """
    As, Bs, Es = scale_models(A, B, E, s.state_scale)
    gam = s.gamma
    gmax = None
    feas_prob = None
    if s.objective == "max-gamma":
        feas_prob = build_problem(As, Bs, Es, s, objective="feasibility")
        gmax = gamma_max(A, B, E, s, prob=feas_prob)
        if gmax < s.gamma:
            raise InfeasibleError(
                f"{kind or 'design'}: gamma_max = {gmax:.3g} < required gamma = {s.gamma:g}",
                diagnose(A, B, E, s, s.gamma, kind))
        gam = max(s.gamma, s.gamma_backoff * gmax)
    t0 = time.perf_counter()
    prob = build_problem(As, Bs, Es, s)
    build_s = time.perf_counter() - t0
    out = prob.solve(s.alpha, gam, s)
    if out.group == "infeasible" or not out.has_values:
        raise InfeasibleError(
            f"{kind or 'design'}: LMIs infeasible at alpha = {s.alpha:g}, gamma = {gam:g} "
            f"({out.solver}: {out.status})", diagnose(A, B, E, s, gam, kind))
    k, p, tau, rep = _certify(A, B, out, s.alpha, gam, s)
    if not rep.certified:
        if out.group == "inaccurate" or rep.max_eig_phi > 0:
            raise InfeasibleError(
                f"{kind or 'design'}: {out.solver} returned {out.status} but the numpy "
                f"certificate fails ({'; '.join(rep.reasons)})", diagnose(A, B, E, s, gam, kind))
        raise CertificateError(f"{kind or 'design'}: numpy certificate failed: {rep.reasons}")
    amax = None
    if with_alpha_max:
        amax = alpha_max(A, B, E, s, gamma=gam, prob=feas_prob, known_feasible=s.alpha)
    return {"gains": k, "P": p, "tau": tau, "report": rep, "gamma": gam, "gamma_max": gmax,
            "alpha_max": amax, "compile_s": out.compile_s + build_s, "solve_s": out.solve_s,
            "lmi_count": prob.lmi_count, "solver": out.solver, "status": out.status,
            "objective_value": out.objective_value}


def _finish(kind, s, res, A, B, vertices_theta, vertices_eta, polytope_type, lpv: AffineLPV,
            theta_data, schedule, kappa_max) -> Design:
    """gamma_required on the data and the invariant set; builds the Design."""
    gains = res["gains"]
    greq, gholds, outside, n = None, None, 0, 0
    inv = None
    if theta_data is not None:
        theta_data = np.atleast_2d(np.asarray(theta_data, float))
        n = theta_data.shape[0]
        theta_hat, xi, out_mask = schedule(theta_data)
        outside = int(np.count_nonzero(out_mask))
        k_hat = np.einsum("np,pij->nij", xi, gains)
        a_t, b_t, _ = lpv.evaluate(theta_data)
        a_h, b_h, _ = lpv.evaluate(theta_hat)
        greq, _ = gamma_required(a_t, b_t, a_h, b_h, k_hat, state_scale=s.state_scale)
        gholds = bool(greq <= res["gamma"])
        if kappa_max is not None:
            lk = float(lpv.meta.get("lookahead_m", 10.0))
            vr = (float(theta_data[:, 0].min()), float(theta_data[:, 0].max()))
            inv = invariant_ellipsoid(res["P"], gains, s.alpha, kappa_max, vr, lk)
    rep: CertificateReport = res["report"]
    rep.gamma_required, rep.gamma_holds = greq, gholds
    cl = [np.linalg.eigvals(A[p] + B[p] @ gains[p]).tolist() for p in range(A.shape[0])]
    return Design(
        kind=kind, settings=s, vertices_theta=np.asarray(vertices_theta, float),
        vertices_eta=None if vertices_eta is None else np.asarray(vertices_eta, float),
        polytope_type=polytope_type, gains=gains, P=res["P"], tau=res["tau"], alpha=s.alpha,
        gamma=res["gamma"], alpha_max=res["alpha_max"], gamma_max=res["gamma_max"],
        gamma_required=greq, gamma_holds=gholds, max_eig_phi=rep.max_eig_phi,
        min_eig_P=rep.min_eig_P, certified=rep.certified, certificate=rep,
        closed_loop_eigs=cl, compile_s=res["compile_s"], solve_s=res["solve_s"],
        lmi_count=res["lmi_count"], n_vertices=A.shape[0], solver=res["solver"],
        status=res["status"], objective=s.objective, objective_value=res["objective_value"],
        outside_count=outside, n_samples=n, invariant=inv)


def design_lti(lpv: AffineLPV, theta_point: np.ndarray, settings: SynthesisSettings,
               theta_data: np.ndarray | None = None, kappa_max: float | None = DEFAULT_KAPPA_MAX,
               with_alpha_max: bool = True) -> Design:
    """One-model design at ``theta_point`` (the paper: V_x = 50 km/h, mean stiffness)."""
    vt = np.atleast_2d(np.asarray(theta_point, float))
    A, B, E = vertex_models(lpv, vt)
    res = synthesize(A, B, E, settings, "lti", with_alpha_max)

    def schedule(th):
        n = th.shape[0]
        return np.broadcast_to(vt, th.shape), np.ones((n, 1)), np.zeros(n, bool)

    return _finish("lti", settings, res, A, B, vt, None, "single", lpv, theta_data, schedule,
                   kappa_max)


def design_polytopic(lpv: AffineLPV, vertices_theta: np.ndarray, settings: SynthesisSettings,
                     *, kind: str, offset: np.ndarray, scale: np.ndarray, basis: np.ndarray,
                     vertices_eta: np.ndarray, polytope_type: str,
                     theta_data: np.ndarray | None = None,
                     kappa_max: float | None = DEFAULT_KAPPA_MAX,
                     with_alpha_max: bool = True, solved: dict | None = None) -> Design:
    """Polytopic design; scheduling ``eta = basis' (theta - offset) / scale``.

    ``theta_hat = offset + scale * (basis @ eta)``; with ``basis = I`` (lpv-full) this is
    ``theta`` itself, so ``gamma_required = 0``. ``solved``: gains, P, ... of a synthesis
    already done (the dict :func:`synthesize` returns, certified at these vertices) instead
    of solving here.
    """
    A, B, E = vertex_models(lpv, vertices_theta)
    res = solved if solved is not None else synthesize(A, B, E, settings, kind, with_alpha_max)
    coords = Membership(polytope_from_vertices(vertices_eta))
    off, sc, us = (np.asarray(offset, float), np.asarray(scale, float),
                   np.asarray(basis, float))

    vt = np.asarray(vertices_theta, float)

    def schedule(th):
        eta = eta_of(th, off, sc, us)
        xi, out = coords.coords_batch(np.atleast_2d(eta), return_outside=True)
        # The model the controller is certified for is sum_p xi_p G(theta_p) = G(xi @ V_theta);
        # for a projected (outside) point this differs from N^-1(U_s eta), so use it always.
        return xi @ vt, xi, out

    return _finish(kind, settings, res, A, B, vertices_theta, vertices_eta, polytope_type, lpv,
                   theta_data, schedule, kappa_max)


def eta_of(theta: np.ndarray, offset: np.ndarray, scale: np.ndarray, basis: np.ndarray
           ) -> np.ndarray:
    """Reduced scheduling coordinates ``eta = basis' (theta - offset) / scale`` (rows)."""
    return ((np.asarray(theta, float) - offset) / scale) @ basis


def lti_point(reduction: dict, theta_data: np.ndarray | None = None) -> np.ndarray:
    """theta at 50 km/h with the mean 2C_f, 2C_r of the collected data."""
    if theta_data is not None:
        th = np.atleast_2d(theta_data)
        cf, cr = float(th[:, 1].mean()), float(th[:, 3].mean())
    else:
        mean = reduction["theta_mean"]
        cf, cr = float(mean[1]), float(mean[3])
    return theta_from(LTI_SPEED_MPS, cf, cr)


def attach_delay_margin(d: Design, lpv: AffineLPV, progress=None) -> dict | None:
    """Certified delay margin of a design's fixed gains over its own vertex set
    (:func:`lpvlane.synthesis.delay.delay_margin`), stored in ``d.extra["delay_margin"]``.

    Vertex sets with more than ``settings.delay_margin_max_vertices`` vertices get the
    per-vertex (frozen) margins only (``certified_steps`` None). Returns the dict stored.
    """
    from lpvlane.synthesis.delay import delay_margin, vertex_margin_steps

    s = d.settings
    if s.delay_margin_max_s <= 0:
        return None
    dt = 1.0 / s.control_rate_hz
    steps = max(1, int(round(s.delay_margin_max_s / dt)))
    A, B, E = vertex_models(lpv, d.vertices_theta)
    K = np.asarray(d.gains, float).reshape(-1, 1, 4)
    tau = max(s.actuator_time_constant_s, 1e-4)
    if A.shape[0] > s.delay_margin_max_vertices:
        vs = vertex_margin_steps(A, B, E, K, steps, dt, tau)
        out = {"certified_steps": None, "certified_s": None, "vertex_steps": vs,
               "vertex_min_s": min(vs) * dt, "dt_s": dt, "actuator_tau_s": tau,
               "max_steps": steps, "X": None, "recheck_max_eig": None,
               "note": f"{A.shape[0]} vertices > delay_margin_max_vertices: frozen vertices only"}
    else:
        out = delay_margin(A, B, E, K, dt_s=dt, actuator_tau_s=tau, max_steps=steps,
                           state_scale=s.state_scale, solvers=s.solvers,
                           progress=progress).as_dict()
    out["compensated"] = compensated_margin(A, B, E, K, s)
    d.extra["delay_margin"] = out
    return out


def compensated_margin(A, B, E, K, s: SynthesisSettings) -> dict:
    """Delay margin of the latency-compensated loop (:mod:`lpvlane.synthesis.ffloop`) at each
    vertex: the largest true camera latency (and the smallest, >= 0) for which the frozen
    vertex loop with the estimator assuming ``s.compensated_latency_s`` is stable."""
    from lpvlane.synthesis.ffloop import compensated_delay_margin_steps, compensated_low_steps

    dt = 1.0 / s.control_rate_hz
    tau = max(s.actuator_time_constant_s, 1e-4)
    da = int(round(s.compensated_latency_s / dt))
    top = da + max(1, int(round(2.0 * s.delay_margin_max_s / dt)))
    hi = compensated_delay_margin_steps(A, B, E, K, assumed_steps=da, max_steps=top, dt_s=dt,
                                        actuator_tau_s=tau)
    lo = compensated_low_steps(A, B, E, K, assumed_steps=da, dt_s=dt, actuator_tau_s=tau)
    return {"assumed_steps": da, "max_steps": top, "vertex_max_steps": hi,
            "vertex_min_steps": lo, "vertex_max_min_s": min(hi) * dt,
            "dt_s": dt, "actuator_tau_s": tau}


def design(kind: str, reduction: dict, lpv: AffineLPV, settings: SynthesisSettings | None = None,
           theta_data: np.ndarray | None = None, kappa_max: float | None = DEFAULT_KAPPA_MAX,
           with_alpha_max: bool = True, with_delay_margin: bool | None = None) -> Design:
    """Factory: ``kind`` in :data:`DESIGN_KINDS` from a reduction.json dict.

    * ``lti``: one model at 50 km/h and the mean stiffness of the data;
    * ``lpv-full``: the 2^l corners of ``theta_box`` (independent entries, as in the paper);
    * ``lpv-reduced``: ``polytope.vertices_theta`` of the reduction (any polytope type);
    * ``lpv-reduced-robust``, ``lpv-full-robust``, ``lti-robust``, ``lqr-scheduled``: see
      :mod:`lpvlane.synthesis.baselines`.

    ``with_delay_margin`` (default: for the robust kinds only, so that the paper's designs
    stay as fast as before) attaches the certified delay margin (:func:`attach_delay_margin`).
    """
    check_choice("kind", kind, DESIGN_KINDS, context="design")
    s = settings or SynthesisSettings()
    if kind in ROBUST_KINDS:
        d = _design_robust_kind(kind, reduction, lpv, s, theta_data, kappa_max, with_alpha_max)
    else:
        d = _design_paper(kind, reduction, lpv, s, theta_data, kappa_max, with_alpha_max)
    if with_delay_margin or (with_delay_margin is None and kind in ROBUST_KINDS):
        attach_delay_margin(d, lpv)
        attach_l2_gain(d, lpv)
    return d


def attach_l2_gain(d: Design, lpv: AffineLPV) -> dict | None:
    """Certified L2 gain road -> weighted output of the design's fixed gains over its vertex
    set (:func:`lpvlane.synthesis.hinf.certified_l2_gain`, at the design's alpha), stored in
    ``d.extra["l2_gain"]`` (None when not certifiable)."""
    from lpvlane.synthesis.hinf import certified_l2_gain

    A, B, E = vertex_models(lpv, d.vertices_theta)
    r = certified_l2_gain(A, B, E, d.gains, alpha=d.alpha,
                          lookahead_m=float(lpv.meta.get("lookahead_m", 10.0)),
                          state_scale=d.settings.state_scale, solvers=d.settings.solvers)
    out = None if r is None else r.as_dict()
    d.extra["l2_gain"] = out
    return out


def _design_robust_kind(kind, reduction, lpv, s, theta_data, kappa_max, with_alpha_max
                        ) -> Design:
    from lpvlane.synthesis import baselines

    sr = s.robust()
    if kind == "lpv-full-robust":
        d = _design_paper("lpv-full", reduction, lpv, sr, theta_data, kappa_max, with_alpha_max)
    elif kind == "lpv-reduced-robust":
        if theta_data is not None and sr.robust_vertex_set == "residual-box":
            from lpvlane.synthesis.residual import design_robust

            d = design_robust(reduction, lpv, sr, theta_data, kappa_max=kappa_max,
                              with_alpha_max=with_alpha_max)
        else:
            d = _design_delay_aware(reduction, lpv, sr, theta_data, kappa_max, with_alpha_max)
    elif kind == "lti-robust":
        d = baselines.design_lti_robust(reduction, lpv, sr, theta_data, kappa_max,
                                        with_alpha_max)
    else:
        d = baselines.design_lqr_scheduled(reduction, lpv, s, theta_data, kappa_max)
    d.kind = kind
    d.extra["settings_used"] = "robust" if kind != "lqr-scheduled" else "lqr"
    return d


def meets_compensated_target(A, B, E, K, s: SynthesisSettings) -> bool:
    """Every frozen vertex loop of the latency-compensated model
    (:mod:`lpvlane.synthesis.ffloop`) is stable for every true latency from
    ``s.compensated_latency_s`` up to ``s.compensated_target_s``."""
    from lpvlane.synthesis.ffloop import compensated_delay_margin_steps

    dt = 1.0 / s.control_rate_hz
    da = int(round(s.compensated_latency_s / dt))
    top = int(round(s.compensated_target_s / dt))
    tau = max(s.actuator_time_constant_s, 1e-4)
    # stable for every latency da..top <=> the margin scan (capped at top) reaches top
    return all(m >= top for m in compensated_delay_margin_steps(
        A, B, E, K, assumed_steps=da, max_steps=top, dt_s=dt, actuator_tau_s=tau))


def _design_delay_aware(reduction, lpv, s: SynthesisSettings, theta_data, kappa_max,
                        with_alpha_max) -> Design:
    """``lpv-reduced-robust`` on the reduced polytope: the guaranteed-cost design, re-designed
    with the input weight doubled (at most ``s.delay_redesigns`` times) until every vertex
    meets the compensated-loop latency target (:func:`meets_compensated_target`)."""
    si = s
    for i in range(s.delay_redesigns + 1):
        d = _design_reduced_stiffness(reduction, lpv, si, theta_data, kappa_max,
                                      with_alpha_max)
        A, B, E = vertex_models(lpv, d.vertices_theta)
        ok = meets_compensated_target(A, B, E, d.gains.reshape(-1, 4), s)
        if ok or i == s.delay_redesigns:
            break
        si = si.replace(cost_input_weight=2.0 * si.cost_input_weight)
    d.extra["delay_aware"] = {"target_s": s.compensated_target_s,
                              "assumed_latency_s": s.compensated_latency_s,
                              "input_weight": si.cost_input_weight, "redesigns": i,
                              "target_met": bool(ok)}
    d.extra["feedforward"] = design_feedforward(s)
    rec = d.extra.pop("gain_blend_record", None)
    if rec is not None:
        if rec.get("applied"):
            gg = np.asarray(rec["gains_gentle"], float).reshape(-1, 4)
            if not meets_compensated_target(A, B, E, gg, s):
                rec.update(applied=False, status="the gentle gains miss the compensated "
                           f"latency target {s.compensated_target_s:g} s; not blended")
        d.extra["gain_blend"] = rec if rec.get("applied") else None
        d.extra["gain_blend_status"] = rec
    if s.robust_yaw_observer_gain is not None:
        d.extra["yaw_observer"] = {
            "gain": s.robust_yaw_observer_gain, "dead_band_rel": s.robust_yaw_observer_dead_band,
            "tau_s": s.robust_yaw_observer_tau_s,
            "authority_rel": s.robust_yaw_observer_authority,
            "basis": "SynthesisSettings.robust_yaw_observer_* (docs/synthesis.md section 16)"}
    return d


def _design_reduced_stiffness(reduction, lpv, s: SynthesisSettings, theta_data, kappa_max,
                              with_alpha_max) -> Design:
    """The reduced-polytope design whose vertex gains also hold for the plant with the axle
    stiffnesses scaled by ``[robust_stiffness_scale_min, robust_stiffness_scale_max]``
    (:class:`lpvlane.synthesis.stiffness_set.StiffnessProductSet`: same LMIs, objective, gain
    bound and common P at every product vertex, gains tied to the scheduled vertex). With
    ``1, 1`` it is the paper's ``lpv-reduced`` synthesis with these settings."""
    from lpvlane.synthesis.residual import synthesize_product
    from lpvlane.synthesis.stiffness_set import StiffnessProductSet, stiffness_scales
    from lpvlane.synthesis.yaw_shaping import shape_yaw_gains

    lo, hi = s.robust_stiffness_scale_min, s.robust_stiffness_scale_max
    if lo == 1.0 and hi == 1.0:
        return _design_paper("lpv-reduced", reduction, lpv, s, theta_data, kappa_max,
                             with_alpha_max)
    norm = reduction.get("normalization") or {}
    poly = reduction["polytope"]
    sps = StiffnessProductSet(np.asarray(poly["vertices_theta"], float),
                              stiffness_scales(lo, hi))
    res = synthesize_product(sps, lpv, s, "lpv-reduced-robust", with_alpha_max)
    # the yaw-rate gains the latency target does not need (synthesis.yaw_shaping); before the
    # gentle-road gains, which are shaped from (and certified with) the curve gains
    res, yaw_rec = shape_yaw_gains(res, sps, lpv, s, meets_compensated_target)
    floor = None
    if s.robust_share_min is not None and theta_data is not None:
        res, floor = _apply_share_floor(res, sps, lpv, s, reduction, theta_data)
    A, B, _ = vertex_models(lpv, sps.eta_vertices_theta)
    product_report = res["report"]
    res = dict(res, report=certify(A, B, res["gains"], res["P"], res["tau"], s.alpha,
                                   res["gamma"], state_scale=s.state_scale,
                                   margin=s.certificate_margin, min_eig_p=s.min_eig_p))
    d = design_polytopic(lpv, sps.eta_vertices_theta, s, kind="lpv-reduced",
                         offset=np.asarray(norm.get("offset"), float),
                         scale=np.asarray(norm.get("scale"), float),
                         basis=np.asarray(reduction["U_s"]),
                         vertices_eta=np.asarray(poly["vertices_eta"], float),
                         polytope_type=str(poly.get("type", "unknown")), theta_data=theta_data,
                         kappa_max=kappa_max, with_alpha_max=with_alpha_max, solved=res)
    d.extra["stiffness_set"] = sps
    d.extra["stiffness_report"] = product_report
    d.extra["yaw_gain_shaping"] = yaw_rec
    if floor is not None:
        d.extra["gain_blend_record"] = floor
    return d


def _apply_share_floor(res: dict, sps, lpv: AffineLPV, s: SynthesisSettings, reduction: dict,
                       theta_data) -> tuple[dict, dict]:
    """The gentle-road gain set (:mod:`lpvlane.synthesis.share_floor`) of a certified
    product-set solve: e_yL gains shaped to the feed-forward-share floor, and ONE new P, tau
    for the design's gains and the shaped ones, so that the loop may blend them by the
    previewed lateral acceleration. Returns the solve with the common P (gains unchanged)
    and the ``gain_blend`` record, or the first solve and a record with ``applied = False``
    and the reason."""
    from lpvlane.synthesis.certificate import check_constraints
    from lpvlane.synthesis.residual import certify_product
    from lpvlane.synthesis.share_floor import share_floor_gains, share_points

    t0 = time.perf_counter()
    norm = reduction.get("normalization") or {}
    poly = reduction["polytope"]
    coords = Membership(polytope_from_vertices(np.asarray(poly["vertices_eta"], float)))
    th = np.atleast_2d(np.asarray(theta_data, float))
    lo, hi = s.robust_share_speed_mps
    th = th[(th[:, 0] >= lo) & (th[:, 0] <= hi)]
    rec = {"rho_min": float(s.robust_share_min), "speed_mps": [lo, hi],
           "ay_mps2": list(s.robust_share_ay_mps2), "applied": False}
    if th.shape[0] == 0:
        rec["status"] = f"no data point in the speed band {lo:g}-{hi:g} m/s"
        return res, rec
    eta = eta_of(th, np.asarray(norm.get("offset"), float), np.asarray(norm.get("scale"), float),
                 np.asarray(reduction["U_s"], float))
    xi, _ = coords.coords_batch(eta, return_outside=True)
    xi, x1, d1 = share_points(lpv, th, xi, float(lpv.meta.get("lookahead_m", 10.0)))
    A, B, _ = lpv.evaluate(sps.vertices_theta)
    d = np.asarray(s.state_scale)
    fl, cert = share_floor_gains(A, B, res["gains"], alpha=s.alpha, gamma=res["gamma"],
                                 state_scale=d, gain_bound_rad=s.gain_bound_rad,
                                 gain_index=sps.gain_index, pairs=sps.pairs, xi=xi, x1=x1,
                                 d1=d1, rho_min=float(s.robust_share_min), solvers=s.solvers)
    rec.update(fl.as_dict())
    rec["wall_s"] = time.perf_counter() - t0
    if cert is None:
        return res, rec
    p_new, tau_new, _ = cert
    # The design's own re-check (its certificate margin) of both sets with the common P.
    reasons = []
    reps, nums = {}, {}
    for name, g in (("curve", res["gains"]), ("gentle", fl.gains)):
        reps[name] = certify_product(sps, A, B, g, p_new, tau_new, s.alpha, res["gamma"],
                                     state_scale=d, margin=s.certificate_margin,
                                     min_eig_p=s.min_eig_p)
        nums[name], why = check_constraints(p_new, g, d, s.gain_bound_rad)
        reasons += [f"{name} gains: {x}" for x in list(reps[name].reasons) + why]
    if reasons:
        rec["status"] = "numpy re-check failed: " + "; ".join(reasons)
        return res, rec
    rec["applied"] = True
    rec["gains_gentle"] = np.asarray(fl.gains, float).tolist()
    rec["P_before"] = np.asarray(res["P"], float).tolist()
    return dict(res, P=p_new, tau=float(tau_new), report=reps["curve"],
                constraints=nums["curve"]), rec


def design_feedforward(s: SynthesisSettings) -> dict:
    """controller.json ``feedforward`` entry of ``lpv-reduced-robust``: its own state reference
    (``robust_reference``, ``robust_reference_lead_s``; see :class:`SynthesisSettings`)."""
    lead = 0.0 if s.robust_reference == "steady" else s.robust_reference_lead_s
    return {"reference": s.robust_reference, "reference_lead_s": float(lead),
            "basis": "SynthesisSettings.robust_reference / robust_reference_lead_s "
                     "(chosen on ROBUST3's development set, docs/synthesis.md section 12)"}


def _design_paper(kind: str, reduction: dict, lpv: AffineLPV, s: SynthesisSettings,
                  theta_data, kappa_max, with_alpha_max) -> Design:
    """The paper's three designs (unchanged)."""
    norm = reduction.get("normalization") or {}
    offset = np.asarray(norm.get("offset"), float)
    scale = np.asarray(norm.get("scale"), float)
    if kind == "lti":
        return design_lti(lpv, lti_point(reduction, theta_data), s, theta_data, kappa_max,
                          with_alpha_max)
    if offset.ndim != 1 or scale.shape != offset.shape or np.any(scale <= 0):
        raise ParameterError("reduction.normalization", norm, "offset and positive scale (l,)")
    if kind == "lpv-full":
        lo = np.asarray(reduction["theta_box"]["lower"], float)
        hi = np.asarray(reduction["theta_box"]["upper"], float)
        vt = Box(lo, hi).vertices
        ve = (vt - offset) / scale
        return design_polytopic(lpv, vt, s, kind=kind, offset=offset, scale=scale,
                                basis=np.eye(offset.size), vertices_eta=ve,
                                polytope_type="box", theta_data=theta_data,
                                kappa_max=kappa_max, with_alpha_max=with_alpha_max)
    poly = reduction["polytope"]
    return design_polytopic(lpv, np.asarray(poly["vertices_theta"], float), s, kind=kind,
                            offset=offset, scale=scale, basis=np.asarray(reduction["U_s"]),
                            vertices_eta=np.asarray(poly["vertices_eta"], float),
                            polytope_type=str(poly.get("type", "unknown")),
                            theta_data=theta_data, kappa_max=kappa_max,
                            with_alpha_max=with_alpha_max)
