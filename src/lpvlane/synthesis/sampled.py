"""Discrete-time design model at the control rate: plant + steering actuator + delay line.

Continuous vertex model ``x' = A x + B delta_a + E phi`` (x = [e_yL, de_y, e_psi, r]), first-order
actuator ``delta_a' = (u_c - delta_a) / T_a``, and the command ``u_c`` held over each control
period (ZOH) and delayed by ``d >= 1`` whole periods (sensing-to-actuation latency; the
controller computes ``u_k = K x_k`` from the state at ``kT`` and it acts from ``(k + d) T``).
Augmented state

    zeta_k = [x_k (4), delta_a,k, u_{k-1}, ..., u_{k-d}]            (n = 5 + d)

    zeta_{k+1} = F zeta_k + g u_k + F_phi phi_k,    u_k = [K, 0] zeta_k,

with ``[x; delta_a]_{k+1} = Phi [x; delta_a]_k + Gamma u_{k-d} + Gamma_phi phi_k`` the exact ZOH
discretisation of the vertex model (``expm`` of the block matrix), and the shift register.
The input vector ``g`` (into the first delay slot) does not depend on theta, so the closed loop
``F(theta) + g [K(theta), 0]`` is *affine* in the convex coordinates: vertex conditions suffice
(no pairwise products). The ZOH discretisation is exact at each vertex; at interior points the
exact ``expm`` differs from the convex combination of the vertex discretisations by
``O(T^2 |A|^2)`` (:func:`hull_discretisation_error` measures it on data).

Performance output (sampled): ``z = W [e_y, e_yL, delta_a, delta_a_dot]`` with
``e_y = e_yL - L e_psi`` and ``delta_a_dot = (u_{k-d} - delta_a) / T_a``; no feedthrough.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

#: Order of the performance-output channels (weights in SynthesisSettings.hinf_output_scale).
OUTPUT_NAMES: tuple[str, ...] = ("e_y", "e_yL", "steer", "steer_rate")


@dataclass(frozen=True)
class SampledModels:
    """Augmented discrete vertex models (N vertices, n = 5 + d states).

    ``F (N, n, n)``, ``g (n, 1)``, ``F_phi (N, n, 2)``, ``C (nz, n)``; ``n_x = 4`` plant states
    come first (the gain acts on them only).
    """

    F: np.ndarray
    g: np.ndarray
    F_phi: np.ndarray
    C: np.ndarray
    dt_s: float
    delay_steps: int
    actuator_tau_s: float
    n_x: int = 4

    @property
    def n(self) -> int:
        return self.F.shape[1]

    def closed_loop(self, K: np.ndarray) -> np.ndarray:
        """``F_p + g [K_p, 0]`` for gains K of shape (N, 1, 4) (or (1, 1, 4) for all)."""
        k = np.asarray(K, float).reshape(-1, 1, self.n_x)
        kz = np.zeros((k.shape[0], 1, self.n))
        kz[:, :, :self.n_x] = k
        return self.F + self.g[None] @ kz


def zoh_blocks(A: np.ndarray, B: np.ndarray, E: np.ndarray, dt_s: float, tau_s: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of [x; delta_a] with inputs (u_c, phi), batched over vertices.

    Returns ``Phi (N, 5, 5)``, ``Gamma (N, 5, 1)``, ``Gamma_phi (N, 5, nw)``.
    """
    A = np.atleast_3d(A) if A.ndim == 2 else A
    A = A.reshape(-1, 4, 4)
    B = B.reshape(-1, 4, 1)
    E = E.reshape(A.shape[0], 4, -1)
    nv, nw = A.shape[0], E.shape[2]
    size = 5 + 1 + nw
    blk = np.zeros((nv, size, size))
    blk[:, :4, :4] = A
    blk[:, :4, 4:5] = B
    blk[:, 4, 4] = -1.0 / tau_s
    blk[:, 4, 5] = 1.0 / tau_s
    blk[:, :4, 6:] = E
    phi = np.empty((nv, size, size))
    for i in range(nv):
        phi[i] = expm(blk[i] * dt_s)
    return phi[:, :5, :5], phi[:, :5, 5:6], phi[:, :5, 6:]


def augment_blocks(phi: np.ndarray, gam: np.ndarray, gphi: np.ndarray, delay_steps: int
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``F (N, n, n)``, ``g (n, 1)``, ``F_phi (N, n, nw)`` of the delay-line model (module
    docstring, ``n = 5 + delay_steps``) from the ZOH blocks of :func:`zoh_blocks`, which do not
    depend on the delay (a scan over delays discretises once)."""
    nv = phi.shape[0]
    n = 5 + delay_steps
    F = np.zeros((nv, n, n))
    F[:, :5, :5] = phi
    F[:, :5, n - 1:n] = gam            # u_{k-d} drives the actuator
    for i in range(1, delay_steps):    # shift register u_{k-i} -> u_{k-i-1}
        F[:, 5 + i, 5 + i - 1] = 1.0
    g = np.zeros((n, 1))
    g[5, 0] = 1.0
    Fphi = np.zeros((nv, n, gphi.shape[2]))
    Fphi[:, :5] = gphi
    return F, g, Fphi


def output_matrix(delay_steps: int, lookahead_m: float, tau_s: float,
                  scale: tuple[float, float, float, float]) -> np.ndarray:
    """Rows of ``z`` for the channels with a finite scale (``z_i = signal_i / scale_i``).

    A scale of 0 or inf drops the channel. The steering rate needs ``delay_steps >= 1``.
    """
    n = 5 + delay_steps
    rows = []
    for name, sc in zip(OUTPUT_NAMES, scale):
        if not (sc > 0 and np.isfinite(sc)):
            continue
        r = np.zeros(n)
        if name == "e_y":
            r[0], r[2] = 1.0, -lookahead_m
        elif name == "e_yL":
            r[0] = 1.0
        elif name == "steer":
            r[4] = 1.0
        else:
            r[4] = -1.0 / tau_s
            r[n - 1] += 1.0 / tau_s
        rows.append(r / sc)
    return np.array(rows).reshape(-1, n)


def sampled_models(A: np.ndarray, B: np.ndarray, E: np.ndarray, *, dt_s: float,
                   delay_steps: int, actuator_tau_s: float, lookahead_m: float,
                   output_scale: tuple[float, float, float, float],
                   disturbance: str = "yaw-rate-demand") -> SampledModels:
    """Augmented discrete vertex models (see module docstring); ``delay_steps >= 1``.

    ``disturbance``: ``"phi"`` keeps the two inputs ``phi = (psi_dot_des, e_psiL - e_psi)`` as
    independent signals; ``"yaw-rate-demand"`` (default) uses the road's single degree of
    freedom ``w = psi_dot_des = V kappa`` with the geometric link ``e_psiL - e_psi = -kappa L =
    -(L / V) w`` (the same as the invariant-set analysis), i.e. the input column
    ``E_w = E[:, 0] - (L / V) E[:, 1] = [-L, -V, -1, 0]``, still affine in theta. Two independent
    inputs admit worst cases no road produces (a heading jump without curvature) and drive
    the design to odd gains.
    """
    if delay_steps < 1:
        raise ValueError("delay_steps must be >= 1 (one period of computation/hold at least)")
    A = np.asarray(A, float).reshape(-1, 4, 4)
    nv = A.shape[0]
    E = np.asarray(E, float).reshape(nv, 4, -1)
    if disturbance == "yaw-rate-demand":
        E = E[:, :, :1] + np.array([-lookahead_m, 0.0, 0.0, 0.0])[None, :, None]
    elif disturbance != "phi":
        raise ValueError(f"disturbance {disturbance!r}: 'phi' or 'yaw-rate-demand'")
    phi, gam, gphi = zoh_blocks(A, np.asarray(B, float), np.asarray(E, float), dt_s,
                                actuator_tau_s)
    F, g, Fphi = augment_blocks(phi, gam, gphi, delay_steps)
    C = output_matrix(delay_steps, lookahead_m, actuator_tau_s, output_scale)
    return SampledModels(F=F, g=g, F_phi=Fphi, C=C, dt_s=dt_s, delay_steps=delay_steps,
                         actuator_tau_s=actuator_tau_s)


def hull_discretisation_error(A_vertices: np.ndarray, B_vertices: np.ndarray,
                              E_vertices: np.ndarray, xi: np.ndarray, A_points: np.ndarray,
                              B_points: np.ndarray, E_points: np.ndarray, dt_s: float,
                              tau_s: float) -> float:
    """Largest ``|expm-discretisation(theta_i) - sum_p xi_ip expm-discretisation(theta_p)|_2``
    over the points (Phi, Gamma, Gamma_phi stacked): how far the vertex-hull model is from the
    exact sampled model at the data."""
    pv = np.concatenate(zoh_blocks(A_vertices, B_vertices, E_vertices, dt_s, tau_s), axis=2)
    pp = np.concatenate(zoh_blocks(A_points, B_points, E_points, dt_s, tau_s), axis=2)
    hull = np.einsum("np,pij->nij", xi, pv)
    return float(np.max(np.linalg.norm(pp - hull, ord=2, axis=(1, 2))))
