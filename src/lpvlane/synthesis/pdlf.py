"""Parameter-dependent Lyapunov function (PDLF) with bounded rates, beside the common P.

For the FIXED scheduled gains of a design on a simplex of scheduling vertices,
``V = x' P(xi) x`` with ``P(xi) = sum_k xi_k P_k`` (affine in eta on a simplex) and bounded
parameter rates ``|d eta_i / dt| <= r_i``. With ``xi = T^-1 [eta; 1]`` (barycentric),
``dP/dt = sum_k (M eta_dot)_k P_k`` (M: the first m columns of T^-1), linear in the P_k.
The bounded-real inequality of the closed loop ``A_cl(xi) = sum_ij xi_i xi_j (A_i + B_i K_j)``
is cubic in xi; homogenised (``sum xi = 1``) it is ``sum_ijk xi_i xi_j xi_k T_ijk(c) < 0`` with

    T_ijk(c) = [[A_ij' P_k + P_k A_ij + alpha P_k + Pdot_c,  P_k E_i,   C_j'    ],
                [E_i' P_k,                                   -gamma I,  0       ],
                [C_j,                                        0,         -gamma I]]

for every corner c of the rate box (affine in eta_dot). Sufficient (Polya degree 0): for every
multiset {i, j, k} the sum of T over its distinct permutations is negative definite, and
``P_k > 0``. ``pdlf=False`` ties all P_k (the common-P certificate with the same relaxation),
so the two numbers are comparable. Rate bounds: :func:`eta_rate_bounds` (data: the largest
change of eta between consecutive samples of one run, times a safety factor; a physics floor
from the speed rate ``a_max`` through the eta coordinates of V_x).
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from lpvlane.synthesis.hinf import disturbance_input, output_rows
from lpvlane.synthesis.lmi import solve_first


def eta_rate_bounds(theta: np.ndarray, t_s: np.ndarray, run_id: np.ndarray, offset, scale,
                    basis, safety: float = 1.5, accel_max_mps2: float = 3.0) -> np.ndarray:
    """Bounds ``r_i`` on ``|d eta_i / dt|`` [1/s] from the data and physics (see module)."""
    th = np.atleast_2d(theta)
    eta = ((th - np.asarray(offset)) / np.asarray(scale)) @ np.asarray(basis)
    same = (np.diff(run_id) == 0) & (np.diff(t_s) > 0)
    rate = np.abs(np.diff(eta, axis=0)[same]) / np.diff(t_s)[same][:, None]
    data = safety * rate.max(axis=0) if rate.size else np.zeros(eta.shape[1])
    # physics floor: dV/dt <= a_max moves eta along the V_x row of the basis
    phys = accel_max_mps2 / np.asarray(scale)[0] * np.abs(np.asarray(basis)[0])
    return np.maximum(data, phys)


@dataclass
class PdlfResult:
    """Certified numbers of one Lyapunov-function class."""

    lyapunov: str
    gamma: float | None
    alpha: float
    alpha_max: float | None
    lmi_count: int
    wall_s: float

    def as_dict(self) -> dict:
        return {"lyapunov": self.lyapunov, "gamma": self.gamma, "alpha": self.alpha,
                "alpha_max": self.alpha_max, "lmi_count": self.lmi_count,
                "wall_s": self.wall_s}


def _multisets(n: int) -> list[tuple[int, int, int]]:
    return list(itertools.combinations_with_replacement(range(n), 3))


def build(A, B, E, K, vertices_eta, rates, *, lookahead_m: float, output_scale,
          disturbance: str, state_scale, pdlf: bool):
    """The compiled problem (alpha a Parameter) and its variables."""
    A = np.asarray(A, float)
    nv = A.shape[0]
    d = np.asarray(state_scale, float)
    As = A * d[None, None, :] / d[None, :, None]
    Bs = B / d[None, :, None]
    Ew = disturbance_input(E, lookahead_m, disturbance) / d[None, :, None]
    Ks = np.asarray(K, float).reshape(-1, 1, 4) * d[None, None, :]
    cx, cu = output_rows(lookahead_m, output_scale)
    cx = cx * d[None, :]
    nw, nz = Ew.shape[2], cx.shape[0]
    ve = np.asarray(vertices_eta, float)
    m = ve.shape[1]
    tmat = np.vstack([ve.T, np.ones((1, nv))])                 # [eta; 1] = T xi
    mcols = np.linalg.inv(tmat)[:, :m]                        # xi_dot = M eta_dot
    Pk = ([cp.Variable((4, 4), symmetric=True, name=f"P{k}") for k in range(nv)] if pdlf
          else [cp.Variable((4, 4), symmetric=True, name="P")] * nv)
    g = cp.Variable(nonneg=True, name="gamma")
    al = cp.Parameter(nonneg=True, name="alpha")
    corners = [np.array(c) * rates for c in itertools.product((-1.0, 1.0), repeat=m)] \
        if pdlf else [np.zeros(m)]
    pdots = [sum(float(w) * Pk[k] for k, w in enumerate(mcols @ c)) if pdlf else 0 * Pk[0]
             for c in corners]

    def t(i, j, k, pdot):
        acl = As[i] + Bs[i] @ Ks[j]
        c = cx + cu[:, None] * Ks[j]
        x11 = acl.T @ Pk[k] + Pk[k] @ acl + al * Pk[k] + pdot
        return cp.bmat([[x11, Pk[k] @ Ew[i], c.T],
                        [Ew[i].T @ Pk[k], -g * np.eye(nw), np.zeros((nw, nz))],
                        [c, np.zeros((nz, nw)), -g * np.eye(nz)]])

    cons = [p >> 1e-6 * np.eye(4) for p in (Pk if pdlf else Pk[:1])]
    cons += [p << 1e6 * np.eye(4) for p in (Pk if pdlf else Pk[:1])]
    count = 0
    for pdot in pdots:
        for ms in _multisets(nv):
            perms = set(itertools.permutations(ms))
            mat = sum(t(i, j, k, pdot) for i, j, k in perms)
            cons.append(0.5 * (mat + mat.T) << -1e-7 * np.eye(4 + nw + nz))
            count += 1
    return cp.Problem(cp.Minimize(g), cons), al, g, count


def compare(A, B, E, K, vertices_eta, rates, *, alpha: float, lookahead_m: float,
            output_scale=(0.1, float("inf"), 0.05), disturbance: str = "yaw-rate-demand",
            state_scale=(1.0, 0.5, 0.05, 0.05), alpha_hi: float = 20.0,
            rel_tol: float = 0.05) -> dict:
    """Certified gamma at ``alpha`` and alpha_max (gamma free) for the common P and the PDLF.

    Vertices must form a simplex in eta (``vertices_eta`` (m + 1, m)); gains K (N, 1, 4)."""
    out = {}
    for pd in (False, True):
        t0 = time.perf_counter()
        prob, al, g, count = build(A, B, E, K, vertices_eta, np.asarray(rates, float),
                                   lookahead_m=lookahead_m, output_scale=output_scale,
                                   disturbance=disturbance, state_scale=state_scale, pdlf=pd)

        def solve(a):
            al.value = a
            # optimal only: the PDLF numbers are solver-certified (no numpy re-check yet)
            return float(g.value) if solve_first(prob) == "optimal" else None

        gam = solve(alpha)
        amax = None
        if gam is not None:
            lo, hi = alpha, alpha_hi
            if solve(hi) is not None:
                amax = hi
            else:
                while hi - lo > rel_tol * lo:
                    mid = 0.5 * (lo + hi)
                    if solve(mid) is not None:
                        lo = mid
                    else:
                        hi = mid
                amax = lo
        name = "pdlf" if pd else "common"
        out[name] = PdlfResult(name, gam, alpha, amax, count, time.perf_counter() - t0).as_dict()
    out["rates_per_s"] = np.asarray(rates, float).tolist()
    return out
