"""Structured (fixed-order, hinfstruct-style) synthesis of the vertex gains on the loop's delay model.

Delay model of the simulated loop (:mod:`lpvlane.sim.closed_loop`), called the *camera-delay
model* here (the model of :mod:`lpvlane.synthesis.delay` delays every state instead):

* the yaw rate ``r`` comes from the IMU without latency;
* the three camera states ``c = [e_yL, de_y, e_psi]`` carry the camera latency: the model uses
  ``c_{k-d}`` (``d = latency / T`` control periods), i.e. it gives *no credit* to the
  estimator's latency compensation (which propagates the frame to the current time); the
  certificate is therefore about the uncompensated loop;
* the command ``u_k = K_r r_k + K_c c_{k-d}`` enters a one-period register and drives the
  first-order actuator (``actuator_tau_s``, the plant's 0.05 s) from ``(k+1) T`` on, held over
  the period (exact ZOH). The loop itself applies the command in the same period; the one
  period (10 ms at 100 Hz) is conservative, and it keeps the input vector of the augmented
  model independent of theta, so the closed loop is affine in the convex coordinates and one
  LMI per vertex certifies the polytope (as in :mod:`lpvlane.synthesis.delay`).

Augmented state ``zeta = [x (4), delta_a, u_{k-1}, c_{k-1}, ..., c_{k-d}]`` (n = 6 + 3 d).

Synthesis (:func:`optimise_gains`): the N vertex gains (N, 1, 4) are the decision variables of
a smooth nonlinear program (SLSQP, finite-difference gradients): minimise the sum over the
vertices and sampled interior points (gains interpolated, exact models) of the squared H2
norm of the discretised loop from the road's yaw-rate demand ``w = V kappa`` to
``z = [e_y / 0.1 m, delta_a / 0.05 rad]`` at the performance delays, subject to the spectral
radius of every frozen vertex loop at the design delay (and at the intermediate delays checked)
being at most ``1 - T decay_min``. Warm start: the given gains (LMI design) or LQR.

Certificate (:func:`certify_camera_delay`): with the gains fixed, a common Lyapunov matrix for
the vertex loops at the design delay (delta-operator LMI, solver), re-checked in numpy
(:func:`recheck_camera_delay`); the exact per-vertex margin (spectral radius < 1 of every frozen
vertex loop for every d up to the bound) is reported beside it.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
from scipy.linalg import solve_discrete_lyapunov
from scipy.optimize import minimize

from lpvlane.synthesis.sampled import zoh_blocks
from lpvlane.synthesis.lmi import solve_first

#: Performance output scales (e_y [m], steering [rad]), as hinf.DEFAULT_OUTPUT_SCALE.
OUTPUT_SCALE: tuple[float, float] = (0.1, 0.05)


@dataclass(frozen=True)
class CameraDelayModels:
    """Camera-delay augmented vertex models (see the module docstring).

    ``F (N, n, n)``, ``g (n,)`` (the command register), ``Fw (N, n)`` (yaw-rate demand),
    ``C (2, n)`` (weighted e_y, steering).
    """

    F: np.ndarray
    g: np.ndarray
    Fw: np.ndarray
    C: np.ndarray
    camera_steps: int
    dt_s: float

    @property
    def n(self) -> int:
        return self.F.shape[1]

    def gain_rows(self, K: np.ndarray) -> np.ndarray:
        """Rows ``u = k_z zeta`` (N, n) for gains (N, 1, 4) or (1, 1, 4)."""
        k = np.asarray(K, float).reshape(-1, 4)
        kz = np.zeros((k.shape[0], self.n))
        kz[:, 3] = k[:, 3]                                    # yaw rate: undelayed
        c0 = 0 if self.camera_steps == 0 else 6 + 3 * (self.camera_steps - 1)
        kz[:, c0:c0 + 3] = k[:, :3]                           # camera states: delayed
        return kz

    def closed_loop(self, K: np.ndarray) -> np.ndarray:
        """``F_p + g k_z,p`` (N, n, n)."""
        return self.F + self.g[None, :, None] * self.gain_rows(K)[:, None, :]


def camera_delay_models(A, B, E, *, dt_s: float, camera_steps: int, actuator_tau_s: float,
                        lookahead_m: float) -> CameraDelayModels:
    """Augmented discrete models of the vertex models (A (N,4,4), B (N,4,1), E (N,4,2))."""
    A = np.asarray(A, float).reshape(-1, 4, 4)
    nv = A.shape[0]
    E = np.asarray(E, float).reshape(nv, 4, -1)
    Ew = E[:, :, :1] + np.array([-lookahead_m, 0.0, 0.0, 0.0])[None, :, None]
    phi, gam, gw = zoh_blocks(A, np.asarray(B, float), Ew, dt_s, actuator_tau_s)
    d = int(camera_steps)
    if d < 0:
        raise ValueError(f"camera_steps = {d}: must be >= 0")
    n = 6 + 3 * d
    F = np.zeros((nv, n, n))
    F[:, :5, :5] = phi
    F[:, :5, 5] = gam[:, :, 0]                 # u_{k-1} drives the actuator
    if d >= 1:
        F[:, 6:9, 0:3] = np.eye(3)             # c_{k} -> slot c_{k-1}
        for i in range(1, d):
            F[:, 6 + 3 * i:9 + 3 * i, 3 + 3 * i:6 + 3 * i] = np.eye(3)
    g = np.zeros(n)
    g[5] = 1.0
    Fw = np.zeros((nv, n))
    Fw[:, :5] = gw[:, :, 0]
    C = np.zeros((2, n))
    C[0, 0], C[0, 2] = 1.0 / OUTPUT_SCALE[0], -lookahead_m / OUTPUT_SCALE[0]
    C[1, 4] = 1.0 / OUTPUT_SCALE[1]
    return CameraDelayModels(F=F, g=g, Fw=Fw, C=C, camera_steps=d, dt_s=dt_s)


def spectral_radii(models: CameraDelayModels, K: np.ndarray) -> np.ndarray:
    """Spectral radius of each frozen vertex loop (N,)."""
    return np.array([np.max(np.abs(np.linalg.eigvals(a))) for a in models.closed_loop(K)])


def h2_cost(models: CameraDelayModels, K: np.ndarray) -> float:
    """Sum over the models of the squared H2 norm w -> z of the frozen loops (inf if one is
    unstable)."""
    tot = 0.0
    for a, bw in zip(models.closed_loop(K), models.Fw):
        if np.max(np.abs(np.linalg.eigvals(a))) >= 1.0:
            return np.inf
        p = solve_discrete_lyapunov(a, np.outer(bw, bw))
        tot += float(np.trace(models.C @ p @ models.C.T))
    return tot


def vertex_margin_steps(A, B, E, K, max_steps: int, dt_s: float, tau_s: float,
                        lookahead_m: float) -> list[int]:
    """Exact per-vertex margin on the camera-delay model: largest d <= max_steps such that
    every frozen vertex loop is stable for all camera delays 0..d (-1 if not even d = 0)."""
    K = np.asarray(K, float).reshape(-1, 1, 4)
    out = []
    for p in range(np.asarray(A).shape[0]):
        best = -1
        for d in range(0, max_steps + 1):
            m = camera_delay_models(A[p:p + 1], B[p:p + 1], E[p:p + 1], dt_s=dt_s,
                                    camera_steps=d, actuator_tau_s=tau_s,
                                    lookahead_m=lookahead_m)
            if spectral_radii(m, K[p:p + 1])[0] >= 1.0:
                break
            best = d
        out.append(best)
    return out


@dataclass
class StructuredResult:
    """Outcome of :func:`optimise_gains` (gains (N, 1, 4), delta = K x)."""

    gains: np.ndarray
    cost: float
    cost_start: float
    rho_design: list[float]
    success: bool
    message: str
    iterations: int
    wall_s: float
    extra: dict = field(default_factory=dict)


def optimise_gains(A, B, E, K0, *, dt_s: float = 0.01, actuator_tau_s: float = 0.05,
                   lookahead_m: float = 10.0, design_delay_s: float = 0.15,
                   perf_delays_s=(0.0, 0.1), check_delays_s=(0.0, 0.05, 0.1),
                   decay_min_per_s: float = 0.3, steer_weight: float = 1.0,
                   points: tuple | None = None, maxiter: int = 60,
                   anchor_weight: float = 0.0) -> StructuredResult:
    """Direct optimisation of the vertex gains (see the module docstring).

    Parameters
    ----------
    A, B, E : vertex models (N, 4, 4), (N, 4, 1), (N, 4, 2).
    K0 : warm start (N, 1, 4) or (1, 1, 4).
    design_delay_s : camera latency [s] at which every vertex loop must have spectral radius
        <= ``1 - dt_s decay_min_per_s`` (also at ``check_delays_s``).
    perf_delays_s : camera latencies [s] of the H2 cost (summed).
    steer_weight : factor on the steering channel of z.
    points : optional ``(xi (M, N), A, B, E)`` interior data points: their exact models with the
        interpolated gains ``sum_p xi_p K_p`` add to the cost.
    anchor_weight : > 0 adds ``anchor_weight |(K - K0) / s|^2`` (s: typical gain sizes) to the
        log cost: the smallest change of the warm start that meets the constraints.
    """
    t0 = time.perf_counter()
    A = np.asarray(A, float)
    nv = A.shape[0]
    K0 = np.broadcast_to(np.asarray(K0, float).reshape(-1, 1, 4), (nv, 1, 4)).copy()
    steps = lambda s: int(round(s / dt_s))  # noqa: E731
    w = np.array([1.0, steer_weight])

    def mk(a, b, e, d):
        m = camera_delay_models(a, b, e, dt_s=dt_s, camera_steps=d, actuator_tau_s=actuator_tau_s,
                                lookahead_m=lookahead_m)
        return CameraDelayModels(F=m.F, g=m.g, Fw=m.Fw, C=m.C * w[:, None], camera_steps=d,
                                 dt_s=dt_s)

    perf = [mk(A, B, E, steps(s)) for s in perf_delays_s]
    pts = []
    if points is not None:
        xi, Ap, Bp, Ep = points
        pts = [(np.asarray(xi, float), mk(Ap, Bp, Ep, steps(s))) for s in perf_delays_s]
    chk = [mk(A, B, E, d) for d in sorted({steps(s) for s in check_delays_s}
                                          | {steps(design_delay_s)})]
    rho_max = 1.0 - dt_s * decay_min_per_s
    # scale the variables: gains of very different size per state
    sc = np.array([0.1, 0.01, 0.3, 0.1])

    def unpack(z):
        return (z.reshape(nv, 4) * sc[None]).reshape(nv, 1, 4)

    def cost(z):
        k = unpack(z)
        c = sum(h2_cost(m, k) for m in perf)
        for xi, m in pts:
            c += h2_cost(m, np.einsum("mp,pij->mij", xi, k)) * (nv / max(xi.shape[0], 1))
        return c if np.isfinite(c) else 1e12

    def cons(z):
        k = unpack(z)
        return np.concatenate([rho_max - spectral_radii(m, k) for m in chk])

    z0 = (K0.reshape(nv, 4) / sc[None]).ravel()
    c_start = cost(z0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = minimize(lambda z: np.log(cost(z)) + anchor_weight * float(np.sum((z - z0) ** 2)),
                       z0, method="SLSQP",
                       constraints=[{"type": "ineq", "fun": cons}],
                       options={"maxiter": maxiter, "ftol": 1e-6})
    z = res.x
    ok = bool(np.all(cons(z) >= -1e-6))
    if not ok and np.all(cons(z0) >= 0):  # never return something worse than feasible start
        z, ok = z0, True
    k = unpack(z)
    return StructuredResult(gains=k, cost=cost(z), cost_start=c_start,
                            rho_design=spectral_radii(chk[-1], k).tolist(),
                            success=ok, message=str(res.message),
                            iterations=int(res.nit), wall_s=time.perf_counter() - t0)


def recheck_camera_delay(A, B, E, K, d: int, X: np.ndarray, dt_s: float, tau_s: float,
                         lookahead_m: float) -> float:
    """numpy re-check: max eigenvalue of ``A_p X A_p' - X`` over the vertices relative to
    ``lambda_max(X)``; negative certifies ``zeta' X^-1 zeta`` as a common Lyapunov function of
    the camera-delay model at ``d`` steps (any time variation inside the polytope)."""
    m = camera_delay_models(A, B, E, dt_s=dt_s, camera_steps=d, actuator_tau_s=tau_s,
                            lookahead_m=lookahead_m)
    X = 0.5 * (np.asarray(X, float) + np.asarray(X, float).T)
    if X.shape != (m.n, m.n) or np.linalg.eigvalsh(X)[0] <= 0:
        return np.inf
    acl = m.closed_loop(K)
    worst = max(float(np.linalg.eigvalsh(a @ X @ a.T - X)[-1]) for a in acl)
    return worst / float(np.linalg.eigvalsh(X)[-1])


def certify_camera_delay(A, B, E, K, d: int, *, dt_s: float, tau_s: float, lookahead_m: float,
                         state_scale=(1.0, 0.5, 0.05, 0.05), solvers=("CLARABEL", "SCS"),
                         eps: float = 1e-9) -> np.ndarray | None:
    """Common Lyapunov matrix X (original coordinates) of the vertex loops at camera delay
    ``d`` steps, or None. Delta-operator LMI ``[[-(D X + X D'), sqrt(T) D X], [., X]] > 0``
    (``A_p = I + T D_p``) in scaled coordinates, then :func:`recheck_camera_delay`."""
    m = camera_delay_models(A, B, E, dt_s=dt_s, camera_steps=d, actuator_tau_s=tau_s,
                            lookahead_m=lookahead_m)
    n = m.n
    s4 = np.asarray(state_scale, float)
    ds = np.concatenate([s4, [0.02, 0.02], np.tile(s4[:3], d)])
    acl = m.closed_loop(K) * ds[None, None, :] / ds[None, :, None]
    X = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    rt = np.sqrt(dt_s)
    cons = [X >> np.eye(n), X << t * np.eye(n), t <= 1e6]
    for a in acl:
        D = (a - np.eye(n)) / dt_s
        DX = D @ X
        M = cp.bmat([[-(DX + DX.T), rt * DX], [rt * DX.T, X]])
        cons.append(0.5 * (M + M.T) >> eps * t * np.eye(2 * n))
    prob = cp.Problem(cp.Minimize(t), cons)
    if solve_first(prob, solvers, {"SCS": {"max_iters": 5000}}) not in ("optimal", "inaccurate"):
        return None
    xo = np.asarray(X.value) * ds[:, None] * ds[None, :]
    return xo if recheck_camera_delay(A, B, E, K, d, xo, dt_s, tau_s, lookahead_m) < 0 else None
