"""Feed-forward-share floor: an optional, certified reshaping of the robust design's gains.

Why (issue #10, session 12; docs/synthesis.md section 15). In the loop's curvature
feed-forward (``control/feedforward.py``) the previewed part of the steady steering is
``(d1 - K x1) kappa_p``, its share of the steady steer ``rho = (d1 - K x1) / d1`` (``[x1, d1]``
the model equilibrium per unit curvature). With the look-ahead ``L`` the equilibrium has
``e_yL = L e_psi - L^2 kappa / 2`` (the chord), so near the speed where the steady side slip
changes sign ``K x1`` is about ``-K_eyL L^2 / 2``: the guaranteed-cost design puts ``rho`` at
0.0 / -0.03 at its 58-59 km/h vertices (BMW), the feedback alone produces the steady steer
and the preview stops acting.

Method (``SynthesisSettings.robust_share_min``, off by default), after the certified first
solve:

1. **Shape** (:func:`shaped_gains`, a QP): the vertex gains closest to the first ones in the
   scaled state with ``rho >= rho_min`` at every operating point of the data in the speed band,
   moving only the ``e_yL`` column (the chord term is what makes ``rho`` vanish; letting every
   column move makes the QP raise the yaw-rate gain instead, which costs RMS e_y everywhere:
   standard suite 3 -> 17 scenarios > 1.1x the best baseline).
2. **Certify** (:func:`share_floor_gains`): a new ``P``, ``tau`` for the shaped gains at the
   SAME ``alpha``, ``gamma``, vertex set and pairs (the stiffness product set with gains tied to
   the scheduled vertex), gain bound and initial-set normalisation
   (:func:`lpvlane.synthesis.baselines.analysis_certificate`); at the first solve's ``P`` the
   lower position gains are infeasible. If the shaped gains cannot be certified, the largest
   certifiable step ``K0 + t (K_shaped - K0)`` (bisection on ``t``) is taken.

The caller re-checks the result with the same numpy certificate as the first solve; the
guaranteed-cost bound of the first solve is not claimed for the new gains.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from lpvlane.synthesis.ffloop import ff_equilibrium

#: Largest number of data points that carry a share constraint (an even subsample beyond).
MAX_SHARE_POINTS = 400


@dataclass(frozen=True)
class ShareFloorResult:
    """Outcome of :func:`share_floor_gains` (gains in original coordinates, (P, 1, n))."""

    gains: np.ndarray
    rho_min: float
    rho_before_min: float
    rho_after_min: float
    n_points: int
    moved: bool
    delta_scaled_norm: float
    status: str

    def as_dict(self) -> dict:
        """The shaping part of the ``gain_blend`` record (controller.json)."""
        return {"rho_min": self.rho_min, "rho_before_min": self.rho_before_min,
                "rho_after_min": self.rho_after_min, "n_points": self.n_points,
                "moved": self.moved, "delta_scaled_norm": self.delta_scaled_norm,
                "status": self.status}


def share_points(lpv, theta: np.ndarray, xi: np.ndarray, lookahead_m: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(xi (N, P), x1 (N, 4), d1 (N,))`` at the data points ``theta`` (N, 5) with their convex
    coordinates ``xi``; an even subsample of at most :data:`MAX_SHARE_POINTS` points."""
    theta = np.atleast_2d(np.asarray(theta, float))
    xi = np.atleast_2d(np.asarray(xi, float))
    if theta.shape[0] > MAX_SHARE_POINTS:
        idx = np.unique(np.linspace(0, theta.shape[0] - 1, MAX_SHARE_POINTS).round().astype(int))
        theta, xi = theta[idx], xi[idx]
    a, b, e = lpv.evaluate(theta)
    x1, d1 = ff_equilibrium(a, b, e, theta[:, 0], lookahead_m)
    return xi, x1, d1


def shares(gains: np.ndarray, xi: np.ndarray, x1: np.ndarray, d1: np.ndarray) -> np.ndarray:
    """``rho_k = (d1_k - K(xi_k) x1_k) / d1_k`` for vertex gains (P, 1, n)."""
    k = np.asarray(gains, float).reshape(xi.shape[1], -1)
    kx = np.einsum("np,pi,ni->n", xi, k, x1)
    return (d1 - kx) / d1


def shaped_gains(gains: np.ndarray, xi: np.ndarray, x1: np.ndarray, d1: np.ndarray,
                 rho_min: float, state_scale: np.ndarray, free_states: tuple[int, ...] = (0,),
                 solvers=("CLARABEL", "SCS")) -> tuple[np.ndarray | None, str]:
    """The vertex gains closest to ``gains`` (scaled state) with ``rho >= rho_min`` at every
    point, moving only the ``free_states`` columns (default the look-ahead offset ``e_yL``,
    whose ``-K_eyL L^2/2`` makes ``rho`` vanish) and only toward zero (a gain never changes
    sign). A small QP; ``(None, status)`` when infeasible."""
    d = np.asarray(state_scale, float)
    n = d.size
    g0 = np.asarray(gains, float).reshape(-1, n)
    k0s = g0 * d[None, :]
    kt = cp.Variable(k0s.shape, name="K_scaled")
    xs = x1 / d[None, :]
    lhs = cp.sum(cp.multiply(xi @ kt, xs), axis=1)
    cons = [cp.multiply(np.sign(d1), lhs) <= (1.0 - rho_min) * np.abs(d1)]
    fixed = [i for i in range(n) if i not in free_states]
    if fixed:
        cons.append(kt[:, fixed] == k0s[:, fixed])
    # A moved gain only shrinks toward zero, never changes sign (no reversed feedback).
    free = list(free_states)
    cons += [kt[:, free] >= np.minimum(k0s[:, free], 0.0),
             kt[:, free] <= np.maximum(k0s[:, free], 0.0)]
    prob = cp.Problem(cp.Minimize(cp.sum_squares(kt - k0s)), cons)
    status = "no solver"
    for solver in solvers:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                prob.solve(solver=solver)
        except (cp.SolverError, ValueError, ZeroDivisionError) as exc:
            status = f"{solver}: {type(exc).__name__}"
            continue
        status = str(prob.status)
        if status in ("optimal", "optimal_inaccurate") and kt.value is not None:
            return np.asarray(kt.value, float) / d[None, :], status
    return None, status


def share_floor_gains(A: np.ndarray, B: np.ndarray, gains: np.ndarray, *, alpha: float,
                      gamma: float, state_scale: np.ndarray, gain_bound_rad: float | None,
                      gain_index: np.ndarray, pairs: list[tuple[int, int]], xi: np.ndarray,
                      x1: np.ndarray, d1: np.ndarray, rho_min: float,
                      solvers=("CLARABEL", "SCS"), margin: float = 1e-9,
                      bisection_steps: int = 6, with_first: bool = True
                      ) -> tuple[ShareFloorResult, tuple | None]:
    """Shape the gains (:func:`shaped_gains`), then find a new ``P``, ``tau`` for them (and,
    with ``with_first``, for the first gains too: ONE P for both sets, so that any blend of
    them is certified) at the same ``alpha``, ``gamma`` over the same vertex set and pairs,
    with the same gain bound and initial-set normalisation (:func:`common_certificate`).
    When the shaped gains cannot be certified, the largest certifiable step
    ``K0 + t (K_shaped - K0)`` is taken (bisection on ``t``).

    Returns ``(result, (P, tau, report))``; the second item is None when the gains are
    unchanged (floor already met, QP infeasible, or not even a small step certifiable).
    """
    d = np.asarray(state_scale, float)
    n = d.size
    g0 = np.asarray(gains, float).reshape(-1, n)
    npv = g0.shape[0]
    rho0 = shares(g0, xi, x1, d1)
    base = dict(rho_min=float(rho_min), rho_before_min=float(np.min(rho0)),
                n_points=int(xi.shape[0]))

    def unchanged(status: str) -> tuple[ShareFloorResult, None]:
        return ShareFloorResult(gains=g0.reshape(npv, 1, n), rho_after_min=float(np.min(rho0)),
                                moved=False, delta_scaled_norm=0.0, status=status,
                                **base), None

    if np.all(rho0 >= rho_min):
        return unchanged("already met")
    target, status = shaped_gains(g0, xi, x1, d1, rho_min, d, solvers=solvers)
    if target is None:
        return unchanged(f"shaping infeasible ({status})")

    def certified(k: np.ndarray):
        sets = [g0.reshape(npv, 1, n), k.reshape(npv, 1, n)] if with_first else \
            [k.reshape(npv, 1, n)]
        return common_certificate(A, B, sets, alpha=alpha, gamma=gamma, state_scale=d,
                                  gain_bound_rad=gain_bound_rad, gain_index=gain_index,
                                  pairs=pairs, margin=margin)

    t_ok, cert = 0.0, certified(target)
    if cert is not None:
        t_ok = 1.0
    else:
        lo, hi = 0.0, 1.0
        for _ in range(bisection_steps):
            mid = 0.5 * (lo + hi)
            c = certified(g0 + mid * (target - g0))
            if c is None:
                hi = mid
            else:
                lo, cert = mid, c
        t_ok = lo
    if cert is None or t_ok == 0.0:
        return unchanged("shaped gains not certifiable at the design's alpha")
    k_new = g0 + t_ok * (target - g0)
    rho1 = shares(k_new, xi, x1, d1)
    res = ShareFloorResult(gains=k_new.reshape(npv, 1, n), rho_after_min=float(np.min(rho1)),
                           moved=True, delta_scaled_norm=float(np.linalg.norm(
                               (k_new - g0) * d[None, :])),
                           status="certified" if t_ok == 1.0 else f"certified step t = {t_ok:.3g}",
                           **base)
    return res, cert


def common_certificate(A: np.ndarray, B: np.ndarray, gain_sets: list[np.ndarray], *,
                       alpha: float, gamma: float, state_scale: np.ndarray,
                       gain_bound_rad: float | None, gain_index: np.ndarray,
                       pairs: list[tuple[int, int]], margin: float = 1e-9, settings=None):
    """One ``P``, ``tau`` for which every gain set (each (P, 1, n), closed as in
    :func:`lpvlane.synthesis.certificate.certify` with ``gain_index`` and ``pairs``) meets the
    P-form conditions at ``alpha``, ``gamma``, with the gain bound and the initial set:
    ``(P, tau, report)`` or None.

    Why one P suffices for a blend: with the blend weight ``b(t)`` in [0, 1],
    ``A(xi) + B(xi) (b K_1(xi) + (1 - b) K_2(xi))`` is affine in ``b`` for every ``xi``, so the
    conditions at ``b = 0`` and ``b = 1`` with a common P hold for every ``b``, however fast it
    varies.

    How: the synthesis LMIs of :func:`lpvlane.synthesis.lmi.build_problem` (feasibility
    objective, scaled state, ``Q >= I``, gain bound) over the vertex set repeated once per gain
    set, with ``Y_g = K~_g Q`` imposed (fixed gains make the Q form an analysis LMI in ``Q``
    and ``sigma``); ``P~ = Q^-1``, ``tau = 1 / sigma``, then the numpy certificate of every set.
    Built from the same affine-coefficient blocks as the synthesis (compiles in a fraction of
    the time of a generic CVXPY formulation).
    """
    from lpvlane.errors import SolverFailure
    from lpvlane.synthesis.certificate import certify, check_constraints
    from lpvlane.synthesis.design import scale_models
    from lpvlane.synthesis.lmi import _sym_basis, build_problem
    from lpvlane.synthesis.settings import SynthesisSettings

    A = np.asarray(A, float)
    B = np.asarray(B, float)
    d = np.asarray(state_scale, float)
    n = d.size
    nv = A.shape[0]
    gi = np.asarray(gain_index, int)
    n_g = int(gi.max()) + 1
    ns = len(gain_sets)
    a_all = np.concatenate([A] * ns)
    b_all = np.concatenate([B] * ns)
    e_all = np.zeros((a_all.shape[0], n, 2))
    gi_all = np.concatenate([gi + j * n_g for j in range(ns)])
    pr_all = [(i + j * nv, k + j * nv) for j in range(ns) for i, k in pairs]
    k_all = np.concatenate([np.asarray(g, float).reshape(n_g, -1) for g in gain_sets])
    s = (settings or SynthesisSettings()).replace(
        alpha=float(alpha), gamma=float(gamma), state_scale=tuple(d),
        gain_bound_rad=gain_bound_rad, objective="feasibility")
    As, Bs, _ = scale_models(a_all, b_all, e_all, d)
    prob = build_problem(As, Bs, np.zeros_like(e_all), s, objective="feasibility",
                         gain_index=gi_all, pairs=pr_all)
    lay = prob.layout
    basis = _sym_basis(n)                                   # Q = sum_b z_b S_b
    ks = k_all * d[None, :]                                 # K~ = K D
    cons = list(prob.problem.constraints)
    for g in range(k_all.shape[0]):
        # Y_g = K~_g Q: row vector, linear in the Q part of z
        m = np.stack([ks[g] @ basis[b] for b in range(lay.nq)], axis=1)  # (n, nq)
        cons.append(prob.z[lay.nq + g * n: lay.nq + (g + 1) * n] == m @ prob.z[:lay.nq])
    problem = cp.Problem(prob.problem.objective, cons)
    prob.alpha.value, prob.gamma.value = float(alpha), float(gamma)
    for solver in s.solvers:
        # SCS's default 100000 iterations spend 40 s proving an infeasible step infeasible
        # (the share-floor bisection asks for several); its answer is only a candidate for
        # the numpy certificate below, so it gets the synthesis searches' 2000 (design._feasible)
        opts = {"max_iters": min(s.scs_max_iters, 2000)} if solver == "SCS" else {}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                problem.solve(solver=solver, **opts)
        except (cp.SolverError, ValueError, ZeroDivisionError, SolverFailure):
            continue
        if problem.status in ("optimal", "optimal_inaccurate") and prob.z.value is not None:
            break
    else:
        return None
    if problem.status not in ("optimal", "optimal_inaccurate") or prob.z.value is None:
        return None
    q, _, sig, _ = lay.unpack(np.asarray(prob.z.value, float)[None])
    ps = np.linalg.inv(0.5 * (q[0] + q[0].T))
    p = ps / d[:, None] / d[None, :]
    tau = 1.0 / max(float(sig[0]), 1e-300)
    rep = None
    for g_set in gain_sets:
        r = certify(A, B, np.asarray(g_set, float).reshape(n_g, 1, n), p, tau, alpha, gamma,
                    state_scale=d, margin=margin, gain_index=gi, pairs=pairs)
        _, why = check_constraints(p, np.asarray(g_set, float).reshape(n_g, 1, n), d,
                                   gain_bound_rad)
        if not r.certified or why:
            return None
        rep = rep or r
    return p, tau, rep
