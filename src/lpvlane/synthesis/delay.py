"""Certified delay margin of FIXED scheduled gains (discrete augmented polytopic analysis).

Model: :mod:`lpvlane.synthesis.sampled` — vertex models discretised (ZOH) at the control rate
with the first-order steering actuator and a delay line of ``d`` control periods between the
computed command and the actuator. With the gains fixed the closed loop
``A_p(d) = F_p(d) + g [K_p, 0]`` is affine in the convex coordinates (the command enters the
delay line, whose dynamics do not depend on theta), so a common Lyapunov matrix certifies the
whole polytope, for any time variation of the scheduling parameters, with one LMI per vertex:

    X - A_p X A_p' > 0,   X >= I                              (X = P^-1, V = z' P z),

solved in the delta-operator form ``A_p = I + T D_p``,
``-(D_p X + X D_p') - T D_p X D_p' >= eps |X| I`` (the same condition, well conditioned at
100 Hz where ``A_p`` is close to I; the Schur-complement form of twice the size was four times
the cone and returned X that failed the re-check at delays this form certifies).

The certified delay margin is ``d_max * T``: the largest integer ``d`` (bisection) for which the
LMIs are feasible *and* the numpy re-check with the returned ``X`` passes. The per-vertex
margin (spectral radius of each frozen ``A_p(d)`` below 1, exact for that frozen model) is
reported beside it. The command computed at ``kT`` acts from ``(k + d) T`` on, held for one
period: the loop's latency is ``d T`` plus the half period of the hold.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
from scipy.linalg import eigvals

from lpvlane.synthesis.sampled import SampledModels, augment_blocks, sampled_models, zoh_blocks
from lpvlane.synthesis.lmi import solve_first


@dataclass
class DelayMargin:
    """Outcome of :func:`delay_margin`.

    Attributes
    ----------
    certified_steps, certified_s : polytopic (common-Lyapunov) margin; 0 if not even d = 1.
    vertex_steps : per-vertex margin (frozen models, spectral radius < 1), list of int.
    dt_s, actuator_tau_s : control period and actuator lag of the model.
    X : Lyapunov matrix (original coordinates) at ``certified_steps`` (None if 0).
    recheck_max_eig : largest eigenvalue of ``A_p X A_p' - X`` relative to ``|X|`` (< 0).
    solves, wall_s : LMI solves of the bisection and the time taken.
    """

    certified_steps: int
    certified_s: float
    vertex_steps: list[int]
    dt_s: float
    actuator_tau_s: float
    max_steps: int
    X: np.ndarray | None = None
    recheck_max_eig: float | None = None
    solves: int = 0
    wall_s: float = 0.0
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"certified_steps": self.certified_steps, "certified_s": self.certified_s,
                "vertex_steps": list(self.vertex_steps),
                "vertex_min_s": min(self.vertex_steps) * self.dt_s if self.vertex_steps else None,
                "dt_s": self.dt_s, "actuator_tau_s": self.actuator_tau_s,
                "max_steps": self.max_steps,
                "X": None if self.X is None else np.asarray(self.X).tolist(),
                "recheck_max_eig": self.recheck_max_eig, "solves": self.solves,
                "wall_s": self.wall_s}


def _models(A, B, E, d: int, dt_s: float, tau_s: float) -> SampledModels:
    return sampled_models(A, B, E, dt_s=dt_s, delay_steps=d, actuator_tau_s=tau_s,
                          lookahead_m=0.0, output_scale=(np.inf, np.inf, np.inf, np.inf),
                          disturbance="phi")


def _scale(n: int, state_scale) -> np.ndarray:
    return np.concatenate([np.asarray(state_scale, float), np.full(n - 4, 0.02)])


def recheck_delay(A, B, E, K, d: int, X: np.ndarray, dt_s: float, tau_s: float) -> float:
    """numpy re-check: largest eigenvalue of ``A_p X A_p' - X`` over the vertices, relative to
    ``lambda_max(X)``; negative certifies the common Lyapunov function ``z' X^-1 z``."""
    sm = _models(A, B, E, d, dt_s, tau_s)
    acl = sm.closed_loop(np.asarray(K, float).reshape(-1, 1, 4))
    X = 0.5 * (X + X.T)
    if np.linalg.eigvalsh(X)[0] <= 0:
        return np.inf
    worst = max(float(np.linalg.eigvalsh(a @ X @ a.T - X)[-1]) for a in acl)
    return worst / float(np.linalg.eigvalsh(X)[-1])


def vertex_margin_steps(A, B, E, K, max_steps: int, dt_s: float, tau_s: float) -> list[int]:
    """Per-vertex delay margin in steps: largest d <= max_steps with every smaller d also
    stable (spectral radius of the frozen augmented closed loop < 1)."""
    A = np.asarray(A, float).reshape(-1, 4, 4)
    nv = A.shape[0]
    K = np.broadcast_to(np.asarray(K, float).reshape(-1, 1, 4), (nv, 1, 4))
    # The ZOH blocks do not depend on the delay: discretise once, add the delay line per d.
    phi, gam, gphi = zoh_blocks(A, np.asarray(B, float).reshape(nv, 4, 1),
                                np.asarray(E, float).reshape(nv, 4, -1), dt_s, tau_s)
    out = []
    for p in range(nv):
        best = 0
        for d in range(1, max_steps + 1):
            F, g, _ = augment_blocks(phi[p:p + 1], gam[p:p + 1], gphi[p:p + 1], d)
            acl = F[0].copy()
            acl[:, :4] += g @ K[p]
            if np.max(np.abs(eigvals(acl, check_finite=False))) >= 1.0:
                break
            best = d
        out.append(best)
    return out


def _lmi_feasible(A, B, E, K, d: int, dt_s: float, tau_s: float, state_scale, solvers,
                  eps: float) -> np.ndarray | None:
    """Solve the analysis LMIs at delay d; returns X (original coordinates) or None.

    Delta-operator form (well conditioned at fast sampling, where ``A_p = I + T D_p`` is close
    to I), one ``n x n`` LMI per vertex, linear in X because the gains are fixed:

        X - A X A' > 0  <=>  -(D X + X D') - T D X D' > 0

    (the Schur complement of the ``2n x 2n`` form ``[[-(D X + X D'), sqrt(T) D X],
    [sqrt(T) X D', X]] > 0`` with ``X > 0``: the same condition on X, and a quarter of the
    cone size, which is what the interior-point iterations pay for). ``X >= I``, ``X <= t I``
    with t minimised; the numpy re-check (:func:`recheck_delay`) decides.
    """
    sm = _models(A, B, E, d, dt_s, tau_s)
    acl = sm.closed_loop(np.asarray(K, float).reshape(-1, 1, 4))
    n = sm.n
    ds = _scale(n, state_scale)
    acl_s = acl * ds[None, None, :] / ds[None, :, None]
    dmat = (acl_s - np.eye(n)[None]) / dt_s
    x = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    eye = np.eye(n)
    cons = [x >> eye, t * eye - x >> 0, t <= 1e6]
    for dp in dmat:
        m = -(dp @ x + x @ dp.T) - dt_s * (dp @ x @ dp.T)
        cons.append(0.5 * (m + m.T) - eps * t * eye >> 0)
    prob = cp.Problem(cp.Minimize(t), cons)
    if solve_first(prob, solvers, {"SCS": {"max_iters": 5000}}) not in ("optimal", "inaccurate"):
        return None
    xs = np.asarray(x.value, float)
    xo = xs * ds[:, None] * ds[None, :]
    return xo if recheck_delay(A, B, E, K, d, xo, dt_s, tau_s) < 0 else None


def delay_margin(A, B, E, K, *, dt_s: float = 0.01, actuator_tau_s: float = 0.05,
                 max_steps: int = 30, state_scale=(1.0, 0.5, 0.05, 0.05),
                 solvers=("CLARABEL", "SCS"), eps: float = 1e-9,
                 progress=None) -> DelayMargin:
    """Certified delay margin of the gains K (N, 1, 4) on the vertex models (A, B, E).

    Bisection over the integer delay ``d in [1, max_steps]``, started from the per-vertex
    margin (an upper bound: the polytopic certificate implies every frozen vertex is stable).
    ``progress(text)`` is called after every solve when given.
    """
    t0 = time.perf_counter()
    A = np.asarray(A, float)
    vsteps = vertex_margin_steps(A, B, E, K, max_steps, dt_s, actuator_tau_s)
    hi = min(vsteps) if vsteps else 0
    solves = 0
    best, best_x = 0, None
    lo = 0

    def attempt(d: int):
        nonlocal solves
        x = _lmi_feasible(A, B, E, K, d, dt_s, actuator_tau_s, state_scale, solvers, eps)
        solves += 1
        if progress is not None:
            progress(f"delay margin: d = {d} steps {'certified' if x is not None else 'not'}")
        return x

    if hi >= 1:
        # The per-vertex margin bounds the polytopic one and is often attained: try it first
        # (one solve when it holds; one extra solve in a bisection over [0, hi - 1] if not).
        x = attempt(hi)
        if x is not None:
            lo, best, best_x = hi, hi, x
        else:
            hi -= 1
    # invariant: lo certified (0 = nothing), hi + 1 not certified-able (vertex bound)
    while lo < hi:
        mid = (lo + hi + 1) // 2
        x = attempt(mid)
        if x is not None:
            lo, best, best_x = mid, mid, x
        else:
            hi = mid - 1
    rec = None
    if best_x is not None:
        rec = recheck_delay(A, B, E, K, best, best_x, dt_s, actuator_tau_s)
    return DelayMargin(certified_steps=best, certified_s=best * dt_s, vertex_steps=vsteps,
                       dt_s=dt_s, actuator_tau_s=actuator_tau_s, max_steps=max_steps, X=best_x,
                       recheck_max_eig=rec, solves=solves, wall_s=time.perf_counter() - t0)


def verify_delay_margin(ctx, rep) -> list[str]:
    """controller.json re-check (registered in :mod:`lpvlane.synthesis.export`): the stored
    delay-margin Lyapunov matrix ``X`` certifies ``certified_steps`` for the stored gains on
    vertex models rebuilt from the vehicle numbers (``ctx.A, ctx.B, ctx.E``); the per-vertex
    margins are recomputed. Returns the reasons it fails (empty when it holds)."""
    dm = ctx.data.get("delay_margin") or {}
    out: list[str] = []
    steps = dm.get("certified_steps")
    K = np.asarray(ctx.data["gains"], float).reshape(-1, 1, 4)
    dt, tau = float(dm["dt_s"]), float(dm["actuator_tau_s"])
    if steps:
        if dm.get("X") is None:
            return ["delay_margin: certified_steps without X"]
        lam = recheck_delay(ctx.A, ctx.B, ctx.E, K, int(steps), np.asarray(dm["X"], float),
                            dt, tau)
        if not lam < 0:
            out.append(f"delay_margin: max eig(A X A' - X)/|X| = {lam:.3e} >= 0 at "
                       f"{steps} steps")
    vs = dm.get("vertex_steps")
    if vs is not None:
        again = vertex_margin_steps(ctx.A, ctx.B, ctx.E, K, int(dm["max_steps"]), dt, tau)
        if list(again) != [int(v) for v in vs]:
            out.append(f"delay_margin: vertex margins {again} != stored {vs}")
    comp = dm.get("compensated")
    if comp:
        from lpvlane.synthesis.ffloop import compensated_delay_margin_steps

        again = compensated_delay_margin_steps(
            ctx.A, ctx.B, ctx.E, K, assumed_steps=int(comp["assumed_steps"]),
            max_steps=int(comp["max_steps"]), dt_s=float(comp["dt_s"]),
            actuator_tau_s=float(comp["actuator_tau_s"]))
        if list(again) != [int(v) for v in comp["vertex_max_steps"]]:
            out.append(f"delay_margin.compensated: vertex margins {again} != stored "
                       f"{comp['vertex_max_steps']}")
        if "vertex_min_steps" in comp:
            from lpvlane.synthesis.ffloop import compensated_low_steps

            low = compensated_low_steps(ctx.A, ctx.B, ctx.E, K,
                                        assumed_steps=int(comp["assumed_steps"]),
                                        dt_s=float(comp["dt_s"]),
                                        actuator_tau_s=float(comp["actuator_tau_s"]))
            if list(low) != [int(v) for v in comp["vertex_min_steps"]]:
                out.append(f"delay_margin.compensated: vertex lower margins {low} != stored "
                           f"{comp['vertex_min_steps']}")
    return out
