"""Independent numpy re-check of the synthesis result in the paper's P form.

Nothing here uses CVXPY: the recovered ``P``, ``K_p``, ``tau`` are put into

    Phi_pq = [[A_pq' P + P A_pq + alpha P + tau gamma^2 I,  P     ],
              [P,                                            -tau I]],   A_pq = A_p + B_p K_q,

(the S-procedure form of the paper's proof; the theorem prints ``-gamma I`` in the (2,2) block,
the proof derives ``-tau I``, which is what is checked) and the largest eigenvalue of every
``Phi_pp`` and ``Phi_pq + Phi_qp`` is computed. ``Phi`` is homogeneous in ``(P, tau)``, so both
are scaled to ``lambda_max(P) = 1`` first: the reported ``max_eig_phi`` is scale free.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class CertificateReport:
    """Outcome of :func:`certify`.

    Attributes
    ----------
    max_eig_phi : float
        Largest eigenvalue over all ``Phi_pp`` and ``Phi_pq + Phi_qp`` (P scaled to norm 1).
    worst_pair : tuple of int
        The (p, q) where it occurs.
    min_eig_P : float
        ``lambda_min(P) / lambda_max(P)``.
    closed_loop_max_real : list of float
        Largest real part of ``eig(A_p + B_p K_p)`` per vertex.
    gamma, alpha, tau : float
        Values the certificate was computed with.
    gamma_required : float or None
        Largest ``||dA + dB K(theta_hat)||_2`` over the data (None if no data given).
    gamma_holds : bool or None
        ``gamma_required <= gamma``.
    certified : bool
        LMIs hold with the margin and ``P > 0`` (the Lyapunov certificate). The data assumption
        is reported separately in ``gamma_holds``.
    reasons : list of str
        Why ``certified`` is False (empty if True).
    """

    max_eig_phi: float
    worst_pair: tuple[int, int]
    min_eig_P: float
    closed_loop_max_real: list[float]
    gamma: float
    alpha: float
    tau: float
    certified: bool
    gamma_required: float | None = None
    gamma_holds: bool | None = None
    pair_max_eig: dict[str, float] = field(default_factory=dict)
    reasons: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        """The numbers stored under ``certificate`` in ``controller.json``."""
        return {
            "max_eig_phi": self.max_eig_phi, "worst_pair": list(self.worst_pair),
            "min_eig_P": self.min_eig_P, "closed_loop_max_real": self.closed_loop_max_real,
            "gamma": self.gamma, "alpha": self.alpha, "tau": self.tau,
            "gamma_required": self.gamma_required, "gamma_holds": self.gamma_holds,
            "certified": self.certified, "reasons": list(self.reasons),
        }


def phi_matrix(a_p: np.ndarray, b_p: np.ndarray, k_q: np.ndarray, P: np.ndarray,
               alpha: float, tau: float, gamma: float) -> np.ndarray:
    """The paper's ``Phi_pq`` (2n x 2n) for one vertex pair."""
    n = P.shape[0]
    acl = a_p + b_p @ k_q
    top = acl.T @ P + P @ acl + alpha * P + tau * gamma**2 * np.eye(n)
    return np.block([[top, P], [P, -tau * np.eye(n)]])


def certify(A: np.ndarray, B: np.ndarray, K: np.ndarray, P: np.ndarray, tau: float,
            alpha: float, gamma: float, *, state_scale: np.ndarray | None = None,
            margin: float = 1e-9, min_eig_p: float = 1e-10,
            gain_index: np.ndarray | None = None,
            pairs: list[tuple[int, int]] | None = None) -> CertificateReport:
    """Re-check ``Phi_pp < 0``, ``Phi_pq + Phi_qp < 0`` and ``P > 0`` in numpy.

    Parameters
    ----------
    A, B : arrays (N, n, n), (N, n, 1)
        Vertex models.
    K : array (N, 1, n)
        Vertex gains (``delta = K x``).
    P, tau : (n, n) array, float
        Lyapunov matrix and S-procedure multiplier.
    alpha, gamma : float
        Decay rate and perturbation bound being certified.
    margin : float
        Required ``max_eig_phi <= -margin`` (after scaling to ``lambda_max(P) = 1``).
    min_eig_p : float
        Required ``lambda_min(P) / lambda_max(P) >= min_eig_p``.
    state_scale : array (n,), optional
        ``D``: the theorem is applied in the scaled state ``x~ = D^-1 x``, i.e. the perturbation
        bound is ``||D^-1 g|| <= gamma ||D^-1 x||`` (None: D = I, the paper's literal norm).
        ``A, B, K, P`` are given in the original coordinates and transformed here.
    gain_index : (N,) int array, optional
        Vertex i is closed with ``K[gain_index[i]]`` (default i); ``K`` then has
        ``max(gain_index) + 1`` rows (residual product set: the gain of the eta vertex).
    pairs : list of (i, j), optional
        The conditions checked, ``Phi(i, j) + Phi(j, i)`` (``Phi(i, i)`` for i = j) with
        ``Phi(i, j)`` built from ``A_i + B_i K_{gain_index[j]}``; default all i <= j.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    nv = A.shape[0]
    if nv == 0 or A.ndim != 3:
        return CertificateReport(np.inf, (0, 0), -np.inf, [], gamma, alpha, float(tau), False,
                                 reasons=["empty vertex set"])
    gidx = np.arange(nv) if gain_index is None else np.asarray(gain_index, int).reshape(nv)
    K = np.asarray(K, float).reshape(int(gidx.max()) + 1, 1, A.shape[1])
    P = 0.5 * (np.asarray(P, float) + np.asarray(P, float).T)
    if state_scale is not None:
        d = np.asarray(state_scale, float)
        A = A * d[None, None, :] / d[None, :, None]     # D^-1 A D
        B = B / d[None, :, None]                         # D^-1 B
        K = K * d[None, None, :]                         # K D
        P = P * d[:, None] * d[None, :]                  # D P D
    reasons: list[str] = []
    finite = bool(np.all(np.isfinite(P)) and np.all(np.isfinite(K)) and np.isfinite(tau))
    if not finite:
        return CertificateReport(np.inf, (0, 0), -np.inf, [np.inf] * A.shape[0], gamma, alpha,
                                 float(tau), False, reasons=["non-finite P, K or tau"])
    eig_p = np.linalg.eigvalsh(P)
    scale = float(eig_p[-1]) if eig_p[-1] > 0 else 1.0
    pn, taun = P / scale, float(tau) / scale
    pair_max: dict[str, float] = {}
    worst, worst_pair = -np.inf, (0, 0)
    todo = [(p, q) for p in range(nv) for q in range(p, nv)] if pairs is None else pairs
    if not todo or nv == 0:
        return CertificateReport(np.inf, (0, 0), -np.inf, [], gamma, alpha, float(tau), False,
                                 reasons=["empty vertex set"])
    for p, q in todo:
        mat = phi_matrix(A[p], B[p], K[gidx[p] if p == q else gidx[q]], pn, alpha, taun, gamma)
        if p != q:
            mat = mat + phi_matrix(A[q], B[q], K[gidx[p]], pn, alpha, taun, gamma)
        lam = float(np.linalg.eigvalsh(0.5 * (mat + mat.T))[-1])
        pair_max[f"Phi[{p},{q}]"] = lam
        if lam > worst:
            worst, worst_pair = lam, (p, q)
    cl = [float(np.max(np.linalg.eigvals(A[p] + B[p] @ K[gidx[p]]).real)) for p in range(nv)]
    min_rel = float(eig_p[0] / scale) if eig_p[-1] > 0 else float(eig_p[0])
    if worst > -margin:
        reasons.append(f"max eig Phi = {worst:.3e} at pair {worst_pair} > -{margin:g}")
    if min_rel < min_eig_p:
        reasons.append(f"lambda_min(P)/lambda_max(P) = {min_rel:.3e} < {min_eig_p:g}")
    if tau < 0:
        reasons.append(f"tau = {tau:.3e} < 0")
    return CertificateReport(max_eig_phi=worst, worst_pair=worst_pair, min_eig_P=min_rel,
                             closed_loop_max_real=cl, gamma=float(gamma), alpha=float(alpha),
                             tau=float(tau), certified=not reasons, pair_max_eig=pair_max,
                             reasons=reasons)


def gamma_required(A_true: np.ndarray, B_true: np.ndarray, A_hat: np.ndarray,
                   B_hat: np.ndarray, K_hat: np.ndarray,
                   state_scale: np.ndarray | None = None) -> tuple[float, int]:
    """Largest ``||D^-1 [(A(theta) - A(theta_hat)) + (B(theta) - B(theta_hat)) K(theta_hat)] D||``.

    All arguments are batches over the N data samples: (N, n, n), (N, n, 1), (N, n, n),
    (N, n, 1), (N, 1, n); ``state_scale`` is D (None: identity). Returns the value and the index
    of the sample where it occurs.
    """
    g = (A_true - A_hat) + (B_true - B_hat) @ K_hat
    if state_scale is not None:
        d = np.asarray(state_scale, float)
        g = g * d[None, None, :] / d[None, :, None]
    norms = np.linalg.norm(g, ord=2, axis=(1, 2))
    i = int(np.argmax(norms))
    return float(norms[i]), i


#: Relative tolerance of the re-checked synthesis constraints (gain bound, initial set): the
#: solver meets them to its own tolerance (1e-7 by default); a violation beyond this is real.
CONSTRAINT_RTOL: float = 1e-6


def check_constraints(P: np.ndarray, K: np.ndarray, state_scale: np.ndarray | None,
                      gain_bound_rad: float | None, rtol: float = CONSTRAINT_RTOL
                      ) -> tuple[dict, list[str]]:
    """Re-check, in numpy, the synthesis constraints other than the Phi conditions.

    * Initial set inside the invariant ellipsoid: ``Q~ >= I`` in the scaled state, i.e.
      ``lambda_max(D P D) <= 1`` (this is what gives the gain bound its meaning; without it any
      gain passes after rescaling P).
    * Gain bound (Boyd et al. 1994, 7.2.3): ``max_p sqrt(K_p P^-1 K_p') <= gain_bound_rad``:
      ``|K_p x| <= gain_bound_rad`` on ``{x' P x <= 1}``.

    Parameters
    ----------
    P : (n, n) Lyapunov matrix in original coordinates (unnormalised, as designed).
    K : (N, 1, n) vertex gains.
    state_scale : D (None: identity).
    gain_bound_rad : the claimed bound [rad]; None skips that check.

    Returns
    -------
    (numbers, reasons): ``{"initial_set_max_eig", "gain_bound_achieved_rad",
    "gain_bound_rad"}`` and the list of violations (empty when all hold).
    """
    P = 0.5 * (np.asarray(P, float) + np.asarray(P, float).T)
    n = P.shape[0]
    k = np.asarray(K, float).reshape(-1, n)
    d = np.ones(n) if state_scale is None else np.asarray(state_scale, float)
    reasons: list[str] = []
    nums: dict = {"gain_bound_rad": gain_bound_rad}
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(k))):
        return nums, ["non-finite P or K"]
    eig = np.linalg.eigvalsh(P)
    if eig[0] <= 0:
        return nums, [f"P not positive definite (lambda_min = {eig[0]:.3e})"]
    init = float(np.linalg.eigvalsh(P * d[:, None] * d[None, :])[-1])
    nums["initial_set_max_eig"] = init
    if init > 1.0 + rtol:
        reasons.append(f"initial set not inside the invariant ellipsoid: lambda_max(D P D) = "
                       f"{init:.6g} > 1")
    pinv = np.linalg.inv(P)
    achieved = float(np.sqrt(max(float(np.max(np.einsum("pi,ij,pj->p", k, pinv, k))), 0.0)))
    nums["gain_bound_achieved_rad"] = achieved
    if gain_bound_rad is not None and achieved > gain_bound_rad * (1.0 + rtol):
        reasons.append(f"gain bound violated: max_p sqrt(K_p P^-1 K_p') = {achieved:.4g} rad "
                       f"> gain_bound_rad = {gain_bound_rad:g} rad")
    return nums, reasons
