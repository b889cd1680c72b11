"""Certified L2 gain (H-infinity) of FIXED scheduled gains over the polytope, and its checks.

Performance channel: road disturbance -> weighted output

* ``disturbance = "yaw-rate-demand"`` (default): the road's single degree of freedom
  ``w = psi_dot_des = V kappa`` with the geometric link ``e_psiL - e_psi = -kappa L``
  (input column ``E_w = E[:, 0] - (L / V) E[:, 1] = [-L, -V, -1, 0]``, affine in theta);
  ``"phi"``: the two components of ``phi = (psi_dot_des, e_psiL - e_psi)`` as independent
  inputs (admits worst cases no road produces, e.g. a heading step without curvature);
* ``z = [e_y / s_y, e_yL / s_yL, delta / s_delta]`` (a scale of 0 or inf drops a channel).

Bounded-real lemma in P form for the closed loop ``A_cl(xi) = sum_ij xi_i xi_j (A_i + B_i K_j)``
with a common P (any time variation of the scheduling parameters), decay ``alpha`` and the
pairwise relaxation of the xi products (pairs sharing a gain are implied and skipped):

    M_ij = [[A_ij' P + P A_ij + alpha P,  P E_i,     C_j'  ],
            [E_i' P,                      -gamma I,  0     ],
            [C_j,                         0,         -gamma I]],  C_j = C_x + c_u K_j,

``M_ii < 0`` and ``M_ij + M_ji < 0``; then ``||z||_2 <= gamma ||w||_2`` from rest and
``dV/dt <= -alpha V`` for w = 0. The gains are fixed (the design's), so the LMIs are linear in
``(P, gamma)``; gamma is minimised. :func:`recheck_l2_gain` re-checks in numpy and
:func:`frozen_hinf_norms` gives the H-infinity norms of frozen closed loops (python-control),
which the certified gain must bound.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
from lpvlane.synthesis.lmi import solve_first

#: Disturbance models of the performance channel.
DISTURBANCES: tuple[str, ...] = ("yaw-rate-demand", "phi")
#: Default output scales (e_y [m], e_yL [m], steering [rad]).
DEFAULT_OUTPUT_SCALE: tuple[float, float, float] = (0.1, float("inf"), 0.05)


def disturbance_input(E: np.ndarray, lookahead_m: float, disturbance: str) -> np.ndarray:
    """Input matrix of the performance disturbance, (N, 4, nw) (see the module docstring)."""
    E = np.asarray(E, float)
    if disturbance == "phi":
        return E
    if disturbance == "yaw-rate-demand":
        return E[:, :, :1] + np.array([-lookahead_m, 0.0, 0.0, 0.0])[None, :, None]
    raise ValueError(f"disturbance {disturbance!r} not in {DISTURBANCES}")


def output_rows(lookahead_m: float, output_scale) -> tuple[np.ndarray, np.ndarray]:
    """(C_x (nz, 4), c_u (nz,)) of ``z = C_x x + c_u delta`` for scales (e_y, e_yL, steer)."""
    rows, steer = [], []
    sy, syl, sd = (float(v) for v in output_scale)
    if 0 < sy < np.inf:
        rows.append(np.array([1.0, 0.0, -lookahead_m, 0.0]) / sy)
        steer.append(0.0)
    if 0 < syl < np.inf:
        rows.append(np.array([1.0, 0.0, 0.0, 0.0]) / syl)
        steer.append(0.0)
    if 0 < sd < np.inf:
        rows.append(np.zeros(4))
        steer.append(1.0 / sd)
    return np.array(rows).reshape(-1, 4), np.array(steer)


def gain_pairs(gain_index: np.ndarray) -> list[tuple[int, int]]:
    """(i, j), i <= j, whose pair LMI is not implied: all i == j, and i < j with different
    gains (pairs sharing a gain follow from the two single-vertex LMIs)."""
    gi = np.asarray(gain_index, int)
    n = gi.size
    return [(i, j) for i in range(n) for j in range(i, n) if i == j or gi[i] != gi[j]]


@dataclass
class L2Gain:
    """Certified L2 gain of fixed gains (see module docstring)."""

    gamma: float
    alpha: float
    P: np.ndarray
    recheck_max_eig: float
    disturbance: str
    output_scale: tuple[float, float, float]
    lmi_count: int
    wall_s: float

    def as_dict(self) -> dict:
        return {"gamma": self.gamma, "alpha": self.alpha, "P": np.asarray(self.P).tolist(),
                "recheck_max_eig": self.recheck_max_eig, "disturbance": self.disturbance,
                "output_scale": [float(v) for v in self.output_scale],
                "lmi_count": self.lmi_count, "wall_s": self.wall_s}


def _pmat(A, B, Ew, cx, cu, K, P, i, q, alpha, gamma, lib=np):
    acl = A[i] + B[i] @ K[q]
    c = cx + cu[:, None] * K[q]
    nw, nz = Ew.shape[2], c.shape[0]
    if lib is np:
        x11 = acl.T @ P + P @ acl + alpha * P
        return np.block([[x11, P @ Ew[i], c.T], [Ew[i].T @ P, -gamma * np.eye(nw),
                                                 np.zeros((nw, nz))],
                         [c, np.zeros((nz, nw)), -gamma * np.eye(nz)]])
    x11 = acl.T @ P + P @ acl + alpha * P
    return cp.bmat([[x11, P @ Ew[i], c.T], [Ew[i].T @ P, -gamma * np.eye(nw), np.zeros((nw, nz))],
                    [c, np.zeros((nz, nw)), -gamma * np.eye(nz)]])


def l2_gain_matrices(A, B, Ew, K, gain_index, P, gamma, alpha, lookahead_m, output_scale):
    """The numpy M_ii, M_ij + M_ji (original coordinates) of every non-implied pair."""
    cx, cu = output_rows(lookahead_m, output_scale)
    gi = np.asarray(gain_index, int)
    K = np.asarray(K, float).reshape(-1, 1, 4)
    out = []
    for i, j in gain_pairs(gi):
        if i == j:
            out.append(_pmat(A, B, Ew, cx, cu, K, P, i, gi[i], alpha, gamma))
        else:
            out.append(_pmat(A, B, Ew, cx, cu, K, P, i, gi[j], alpha, gamma)
                       + _pmat(A, B, Ew, cx, cu, K, P, j, gi[i], alpha, gamma))
    return out


def recheck_l2_gain(A, B, Ew, K, gain_index, P, gamma, alpha, lookahead_m, output_scale
                    ) -> float:
    """Largest eigenvalue of the P-form matrices relative to their largest entry (< 0)."""
    worst = -np.inf
    for m in l2_gain_matrices(A, B, Ew, K, gain_index, P, gamma, alpha, lookahead_m,
                              output_scale):
        s = 0.5 * (m + m.T)
        worst = max(worst, float(np.linalg.eigvalsh(s)[-1]) / max(np.abs(s).max(), 1e-300))
    return worst


def certified_l2_gain(A, B, E, K, gain_index=None, *, alpha: float, lookahead_m: float,
                      output_scale=DEFAULT_OUTPUT_SCALE, disturbance: str = "yaw-rate-demand",
                      state_scale=(1.0, 0.5, 0.05, 0.05), solvers=("CLARABEL", "SCS"),
                      margin: float = 1e-7) -> L2Gain | None:
    """Smallest certified L2 gain of the fixed gains ``K`` (N_gains, 1, 4) on the vertex
    models (A, B, E) at decay ``alpha`` (None if the LMIs are infeasible or the numpy
    re-check fails). ``gain_index[i]`` is the gain of model vertex i (default: its own)."""
    t0 = time.perf_counter()
    A = np.asarray(A, float)
    nv = A.shape[0]
    gi = np.arange(nv) if gain_index is None else np.asarray(gain_index, int)
    K = np.asarray(K, float).reshape(-1, 1, 4)
    Ew = disturbance_input(E, lookahead_m, disturbance)
    d = np.asarray(state_scale, float)
    # scaled state x~ = D^-1 x: A~ = D^-1 A D, B~ = D^-1 B, E~ = D^-1 E, K~ = K D, C~ = C D
    As, Bs, Es = A * d[None, None, :] / d[None, :, None], B / d[None, :, None], \
        Ew / d[None, :, None]
    Ks = K * d[None, None, :]
    cx, cu = output_rows(lookahead_m, output_scale)
    cxs = cx * d[None, :]
    P = cp.Variable((4, 4), symmetric=True)
    g = cp.Variable(nonneg=True)
    cons = [P >> margin * np.eye(4)]
    pairs = gain_pairs(gi)
    for i, j in pairs:
        m = (_pmat(As, Bs, Es, cxs, cu, Ks, P, i, gi[i], alpha, g, lib=cp) if i == j else
             _pmat(As, Bs, Es, cxs, cu, Ks, P, i, gi[j], alpha, g, lib=cp)
             + _pmat(As, Bs, Es, cxs, cu, Ks, P, j, gi[i], alpha, g, lib=cp))
        cons.append(0.5 * (m + m.T) << -margin * np.eye(m.shape[0]))
    prob = cp.Problem(cp.Minimize(g), cons)
    if solve_first(prob, solvers) not in ("optimal", "inaccurate"):
        return None
    po = np.asarray(P.value, float) / d[:, None] / d[None, :]
    gamma = float(g.value) * (1.0 + 1e-6)
    lam = recheck_l2_gain(A, B, Ew, K, gi, po, gamma, alpha, lookahead_m, output_scale)
    if not lam < 0:
        return None
    return L2Gain(gamma=gamma, alpha=float(alpha), P=po, recheck_max_eig=lam,
                  disturbance=disturbance, output_scale=tuple(float(v) for v in output_scale),
                  lmi_count=len(pairs), wall_s=time.perf_counter() - t0)


def frozen_hinf_norms(A, B, E, K, lookahead_m: float, output_scale=DEFAULT_OUTPUT_SCALE,
                      disturbance: str = "yaw-rate-demand") -> np.ndarray:
    """H-infinity norm (python-control) of each frozen closed loop ``w -> z`` (N,), gains
    ``K`` (N, 1, 4) one per model; inf if unstable."""
    import control

    Ew = disturbance_input(E, lookahead_m, disturbance)
    cx, cu = output_rows(lookahead_m, output_scale)
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in range(A.shape[0]):
            kq = np.asarray(K[i], float).reshape(1, 4)
            acl = A[i] + B[i] @ kq
            if np.max(np.linalg.eigvals(acl).real) >= 0:
                out.append(np.inf)
                continue
            c = cx + cu[:, None] * kq
            nw, nz = Ew.shape[2], c.shape[0]
            m = max(nw, nz)          # python-control's scipy method wants a square system
            bb = np.zeros((4, m))
            bb[:, :nw] = Ew[i]
            cc = np.zeros((m, 4))
            cc[:nz] = c
            out.append(float(control.norm(control.ss(acl, bb, cc, np.zeros((m, m))),
                                          p="inf")))
    return np.array(out)


def verify_l2_gain(ctx, rep) -> list[str]:
    """controller.json re-check (registered in :mod:`lpvlane.synthesis.export`): the stored
    ``l2_gain.P`` certifies ``l2_gain.gamma`` at ``l2_gain.alpha`` for the stored gains on the
    vertex models rebuilt from the vehicle numbers. Returns the reasons it fails."""
    lg = ctx.data.get("l2_gain") or {}
    if lg.get("gamma") is None or lg.get("P") is None:
        return []  # nothing claimed (not certifiable for these gains)
    K = np.asarray(ctx.data["gains"], float).reshape(-1, 1, 4)
    Ew = disturbance_input(ctx.E, float(ctx.vehicle["lookahead_m"]), lg["disturbance"])
    P = np.asarray(lg["P"], float)
    if P.shape != (4, 4) or np.linalg.eigvalsh(0.5 * (P + P.T))[0] <= 0:
        return ["l2_gain: P is not a positive definite 4 x 4 matrix"]
    # a dropped channel (scale inf) reads back as null from strict JSON writers
    scale = [np.inf if v is None else float(v) for v in lg["output_scale"]]
    lam = recheck_l2_gain(ctx.A, ctx.B, Ew, K, np.arange(K.shape[0]), P, float(lg["gamma"]),
                          float(lg["alpha"]), float(ctx.vehicle["lookahead_m"]), scale)
    return [] if lam < 0 else [f"l2_gain: max eig = {lam:.3e} >= 0 (gamma {lg['gamma']:.4g})"]
