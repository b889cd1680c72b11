"""Performance-oriented synthesis on the model of the loop that is actually driven (issue #10).

The simulated loop (:mod:`lpvlane.sim.closed_loop`, defaults) is not the paper's
``delta = K(theta) x`` against the raw road disturbance: it steers

    delta = K x_hat + delta_ff,   delta_ff = delta_ss(kappa_p) - K x_ss(kappa_p)

(curvature feed-forward of :mod:`lpvlane.control.feedforward`: the model equilibrium with
``e_y = 0`` on a bend of the camera's PREVIEWED curvature ``kappa_p(t) = kappa(t + t_p)``,
``t_p = preview_s``), where ``x_hat`` is the lane estimator's latency-COMPENSATED state
(:mod:`lpvlane.control.estimator`: the delayed frame is propagated to the current time with the
IMU yaw rate, wheel speed and a_y). What the feedback has to reject is therefore not the
curvature itself but

* the *transient* of the feed-forward: ``x_ss(kappa_p)`` runs ``t_p`` ahead of the state the
  car can have, so ``K (x - x_ss)`` is non-zero on every clothoid even with a perfect model
  (the yaw-rate gain sees ``V (kappa - kappa_p)``, the offset gain the chord term);
* the *residual* of the feed-forward: ``delta_ss`` and ``x_ss`` are computed with the
  estimated axle stiffness, which is off by a few per cent (``stiffness_error_rel``), so a
  steady bend leaves an offset that only the feedback removes;
* and, for robustness, the part of the camera latency the estimator does NOT compensate (the
  true latency differs from the assumed one).

Model (:func:`ff_loop_models`), frozen at a scheduling point, discretised exactly (ZOH, with
the first-order actuator of :func:`lpvlane.synthesis.sampled.zoh_blocks`) at the control rate:
state ``[x (4), delta_a, kappa_p, kappa_p delayed 1 .. n_p periods]`` (``n_p = t_p / T``),
``kappa = kappa_p`` delayed ``n_p`` periods drives the plant (``B_phi [V, -L] kappa``),
``kappa_p`` is a first-order Gauss-Markov process (correlation time ``curve_time_s``: bends
and clothoids) driven by white noise ``w``; the command acts in the period it is computed
(as the loop applies it). Performance output ``z = [e_y / 0.1 m, (delta_a - delta_ss(kappa)) /
0.05 rad]`` with the CG offset ``e_y = e_yL - L e_psi + (L^2 / 2) kappa`` (the chord term of
:mod:`lpvlane.control.feedforward`). The cost of a gain is the sum over the design points of
``log ||w -> z||_2^2`` (relative improvements count the same at every speed).

Delay robustness (:func:`compensated_delay_radius`): with the compensation, the loop's camera
states are ``c_hat_k = c_{k-d_t} + (c_k - c_{k-d_a})`` (frame of the true latency ``d_t``
propagated over the assumed ``d_a`` with exact kinematics), so ``u = K_r r_k + K_c c_hat_k``;
with ``d_t = d_a`` the latency cancels, and the *delay margin of the compensated loop* is the
largest true latency ``d_t T >= d_a T`` (the assumed one fixed) for which every frozen loop
stays stable (spectral radius < 1). The alpha-beta filter between frames is not modelled
(frames at every control step, position gain 1); the simulation check of
``benchmarks/`` / docs/synthesis.md measures how much that matters.

What it was used for (docs/synthesis.md section 11): the compensated-loop delay margin of every
robust design (:func:`lpvlane.synthesis.design.compensated_margin`, in controller.json and
re-checked); the FF-loop H2 cost was tried as a performance objective and did NOT rank the
designs as the simulation does (at 60 km/h it prefers the high-gain designs, which drive 2-4
times worse there), so no gains are optimised on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigvals, solve_discrete_lyapunov

from lpvlane.errors import ParameterError
from lpvlane.synthesis.sampled import zoh_blocks
from lpvlane.validation import check_choice, check_range

#: Output scales of z (CG offset [m], steering deviation [rad]).
OUTPUT_SCALE: tuple[float, float] = (0.1, 0.05)


def ff_equilibrium(A, B, E, speed_mps, lookahead_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Per unit curvature: the model equilibrium ``x1 (N, 4)`` and steering ``d1 (N,)`` with
    zero CG offset (``[1, 0, -L, 0] x = -(L^2/2) kappa``), as the loop's feed-forward."""
    A = np.asarray(A, float).reshape(-1, 4, 4)
    nv = A.shape[0]
    B = np.asarray(B, float).reshape(nv, 4)
    E = np.asarray(E, float).reshape(nv, 4, 2)
    v = np.broadcast_to(np.asarray(speed_mps, float), (nv,))
    L = float(lookahead_m)
    x1 = np.zeros((nv, 4))
    d1 = np.zeros(nv)
    for i in range(nv):
        m = np.zeros((5, 5))
        m[:4, :4] = A[i]
        m[:4, 4] = B[i]
        m[4, :4] = [1.0, 0.0, -L, 0.0]
        rhs = np.concatenate([-E[i] @ np.array([v[i], -L]), [-0.5 * L * L]])
        sol = np.linalg.solve(m, rhs)
        x1[i], d1[i] = sol[:4], sol[4]
    return x1, d1


@dataclass(frozen=True)
class FFLoopModels:
    """Frozen discrete FF-loop models (see the module docstring).

    ``F (M, n, n)`` open loop without the feedback, ``g (M, n)`` command input, ``G (n,)``
    white-noise input of ``kappa_p``, ``C (M, 2, n)`` outputs, ``x1 (M, 4)`` and ``f1 (M,)``
    the feed-forward's equilibrium and steering per unit previewed curvature (computed with
    the *estimated* model, the plant being the true one).
    """

    F: np.ndarray
    g: np.ndarray
    G: np.ndarray
    C: np.ndarray
    x1: np.ndarray
    f1: np.ndarray

    def closed_loop(self, K: np.ndarray) -> np.ndarray:
        """``F + g [K, -, K_ff]`` for gains (M, 4): the feedback on x and the feed-forward
        ``(f1 - K x1) kappa_p`` (which depends on K too)."""
        k = np.asarray(K, float).reshape(-1, 4)
        m, n = self.F.shape[0], self.F.shape[1]
        row = np.zeros((m, n))
        row[:, :4] = k
        row[:, 5] = self.f1 - np.einsum("mi,mi->m", k, self.x1)
        return self.F + self.g[:, :, None] * row[:, None, :]


def ff_loop_models(A, B, E, speed_mps, *, A_est=None, B_est=None, E_est=None,
                   lookahead_m: float, dt_s: float = 0.01, actuator_tau_s: float = 0.05,
                   preview_s: float = 0.15, curve_time_s: float = 4.0,
                   clothoid_time_s: float = 2.0,
                   steer_weight: float = 1.0) -> FFLoopModels:
    """Discrete FF-loop models of the true models (A, B, E) with the feed-forward computed
    from the estimated models (``*_est``, default the true ones)."""
    A = np.asarray(A, float).reshape(-1, 4, 4)
    m = A.shape[0]
    B = np.asarray(B, float).reshape(m, 4, 1)
    E = np.asarray(E, float).reshape(m, 4, 2)
    v = np.broadcast_to(np.asarray(speed_mps, float), (m,))
    L = float(lookahead_m)
    x1t, d1t = ff_equilibrium(A, B, E, v, L)
    if A_est is None:
        x1e, d1e = x1t, d1t
    else:
        x1e, d1e = ff_equilibrium(A_est, B_est, E_est, v, L)
    npv = max(0, int(round(preview_s / dt_s)))
    n = 7 + npv
    phi, gam, gw = zoh_blocks(A, B, E, dt_s, actuator_tau_s)
    F = np.zeros((m, n, n))
    F[:, :5, :5] = phi
    k_col = 5 + npv                       # kappa (the delayed previewed curvature)
    s_col = n - 1                         # kappa_p' (clothoid rate)
    F[:, :5, k_col] += np.einsum("mij,mj->mi", gw, np.stack([v, -L * np.ones(m)], 1))
    F[:, 5, 5] = np.exp(-dt_s / curve_time_s)
    F[:, 5, s_col] = dt_s
    F[:, s_col, s_col] = np.exp(-dt_s / clothoid_time_s)
    for j in range(npv):
        F[:, 6 + j, 5 + j] = 1.0
    # e_yL is the camera's look-ahead offset, chord term included (e_yL = e_y + L e_psi -
    # (L^2/2) kappa, lpvlane.control.feedforward): its change carries -(L^2/2) dkappa.
    prev = 5 + npv - 1 if npv >= 1 else 5
    if npv >= 1:
        F[:, 0, prev] -= 0.5 * L * L
        F[:, 0, k_col] += 0.5 * L * L
    else:
        F[:, 0, 5] += 0.5 * L * L * (1.0 - F[0, 5, 5])
        F[:, 0, s_col] -= 0.5 * L * L * dt_s
    g = np.zeros((m, n))
    g[:, :5] = gam[:, :, 0]
    G = np.zeros(n)
    G[s_col] = 1.0
    C = np.zeros((m, 2, n))
    C[:, 0, 0], C[:, 0, 2], C[:, 0, k_col] = 1.0, -L, 0.5 * L * L
    C[:, 0] /= OUTPUT_SCALE[0]
    C[:, 1, 4] = steer_weight / OUTPUT_SCALE[1]
    C[:, 1, k_col] = -steer_weight * d1t / OUTPUT_SCALE[1]
    return FFLoopModels(F=F, g=g, G=G, C=C, x1=x1e, f1=d1e)


def h2_costs(models: FFLoopModels, K: np.ndarray) -> np.ndarray:
    """Squared H2 norm ``w -> z`` of each frozen FF loop (inf where unstable), (M,)."""
    acl = models.closed_loop(K)
    out = np.empty(acl.shape[0])
    gg = np.outer(models.G, models.G)
    for i, a in enumerate(acl):
        if np.max(np.abs(np.linalg.eigvals(a))) >= 1.0:
            out[i] = np.inf
            continue
        p = solve_discrete_lyapunov(a, gg)
        out[i] = float(np.trace(models.C[i] @ p @ models.C[i].T))
    return out


def _compensated_from_blocks(phi: np.ndarray, gam: np.ndarray, k: np.ndarray, da: int,
                             dt_: int) -> np.ndarray:
    """One compensated closed-loop matrix from the ZOH blocks of one model (``phi (5, 5)``,
    ``gam (5, 1)``) and its gain ``k (4,)``: ``u_k = K_r r_k + K_c (c_{k - d_t} + c_k -
    c_{k - d_a})``, state ``[x, delta_a, c_{k-1} .. c_{k-D}]`` with ``D = max(d_a, d_t)``."""
    D = max(da, dt_)
    n = 5 + 3 * D
    row = np.zeros(n)
    row[3] = k[3]
    kc = k[:3]
    for lag, coef in ((dt_, 1.0), (0, 1.0), (da, -1.0)):
        c0 = 0 if lag == 0 else 5 + 3 * (lag - 1)
        row[c0:c0 + 3] += coef * kc
    a = np.zeros((n, n))
    a[:5, :5] = phi
    a[:5, :] += np.outer(gam[:, 0], row)
    if D >= 1:
        a[5:8, 0:3] = np.eye(3)
        for i in range(1, D):
            a[5 + 3 * i:8 + 3 * i, 2 + 3 * i:5 + 3 * i] = np.eye(3)
    return a


def _spectral_radius(a: np.ndarray) -> float:
    """Largest |eigenvalue| of a finite square matrix (LAPACK geev, no eigenvectors)."""
    return float(np.max(np.abs(eigvals(a, check_finite=False))))


def _blocks(A, B, E, dt_s: float, actuator_tau_s: float):
    """Models reshaped to (N, 4, 4), (N, 4, 1), (N, 4, 2) and their ZOH blocks (Phi, Gamma),
    computed once: they do not depend on the latency."""
    A = np.asarray(A, float).reshape(-1, 4, 4)
    nv = A.shape[0]
    B = np.asarray(B, float).reshape(nv, 4, 1)
    E = np.asarray(E, float).reshape(nv, 4, 2)
    phi, gam, _ = zoh_blocks(A, B, E, dt_s, actuator_tau_s)
    return nv, phi, gam


def compensated_delay_matrices(A, B, E, K, *, assumed_steps: int, true_steps: int,
                               dt_s: float = 0.01, actuator_tau_s: float = 0.05) -> np.ndarray:
    """Closed-loop matrices (N, n, n) of the latency-compensated loop (module docstring):
    ``u_k = K_r r_k + K_c (c_{k - d_t} + c_k - c_{k - d_a})``, state
    ``[x, delta_a, c_{k-1} .. c_{k-D}]`` with ``D = max(d_a, d_t)``."""
    nv, phi, gam = _blocks(A, B, E, dt_s, actuator_tau_s)
    K = np.broadcast_to(np.asarray(K, float).reshape(-1, 4), (nv, 4))
    return np.stack([_compensated_from_blocks(phi[p], gam[p], K[p], int(assumed_steps),
                                              int(true_steps)) for p in range(nv)])


def compensated_delay_radius(A, B, E, K, *, assumed_steps: int, true_steps: int,
                             dt_s: float = 0.01, actuator_tau_s: float = 0.05) -> np.ndarray:
    """Spectral radius (N,) of each frozen compensated loop at true latency ``true_steps``."""
    acl = compensated_delay_matrices(A, B, E, K, assumed_steps=assumed_steps,
                                     true_steps=true_steps, dt_s=dt_s,
                                     actuator_tau_s=actuator_tau_s)
    return np.array([_spectral_radius(a) for a in acl])


def _stable_run(A, B, E, K, assumed_steps: int, steps, dt_s: float, actuator_tau_s: float,
                none: int) -> list[int]:
    """Per model: the last latency of ``steps`` (in order) before the first unstable one
    (``none`` if the first is unstable). The ZOH blocks are computed once per model."""
    nv, phi, gam = _blocks(A, B, E, dt_s, actuator_tau_s)
    K = np.broadcast_to(np.asarray(K, float).reshape(-1, 4), (nv, 4))
    out = []
    for p in range(nv):
        best = none
        for d in steps:
            if _spectral_radius(_compensated_from_blocks(phi[p], gam[p], K[p],
                                                         int(assumed_steps), d)) >= 1.0:
                break
            best = d
        out.append(best)
    return out


def compensated_delay_margin_steps(A, B, E, K, *, assumed_steps: int, max_steps: int,
                                   dt_s: float = 0.01, actuator_tau_s: float = 0.05
                                   ) -> list[int]:
    """Per model: the largest true latency [steps] ``<= max_steps`` such that the compensated
    loop (assumed latency ``assumed_steps``) is stable for every true latency from
    ``assumed_steps`` up to it; ``assumed_steps - 1`` if not even the compensated nominal is."""
    return _stable_run(A, B, E, K, assumed_steps, range(assumed_steps, max_steps + 1), dt_s,
                       actuator_tau_s, assumed_steps - 1)


def compensated_low_steps(A, B, E, K, *, assumed_steps: int, dt_s: float = 0.01,
                          actuator_tau_s: float = 0.05) -> list[int]:
    """Per model: the smallest true latency [steps] ``>= 0`` such that the compensated loop is
    stable for every true latency from it up to ``assumed_steps`` (a true latency SHORTER than
    the assumed one over-compensates); ``assumed_steps + 1`` if not even the nominal is."""
    return _stable_run(A, B, E, K, assumed_steps, range(assumed_steps, -1, -1), dt_s,
                       actuator_tau_s, assumed_steps + 1)


#: Reference modes a controller.json ``feedforward`` entry may name.
DESIGN_REFERENCE_MODES: tuple[str, ...] = ("steady", "current", "scheduled")


#: Keys of a controller.json ``feedforward`` entry (``preview`` is the record of how
#: ``preview_s`` was chosen, :mod:`lpvlane.experiments.preview`).
FEEDFORWARD_KEYS = ("reference", "reference_lead_s", "preview_s", "preview", "basis")
#: Range of a design's own curvature preview [s] (``FeedforwardSettings.preview_s``'s).
PREVIEW_RANGE_S = (0.0, 2.0)


def design_preview(entry: object, context: str = "controller.json") -> float | None:
    """The design's own curvature preview [s] of a controller.json ``feedforward`` entry, or
    None when it has none; a bad value is a one-line :class:`ParameterError`."""
    design_reference(entry, context)
    val = entry.get("preview_s")  # type: ignore[union-attr]
    if val is None:
        return None
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise ParameterError("feedforward.preview_s", val, "a number in [0, 2] s", context)
    check_range("feedforward.preview_s", float(val), *PREVIEW_RANGE_S, context=context)
    return float(val)


def design_reference(entry: object, context: str = "controller.json") -> tuple[str, float]:
    """(reference, reference_lead_s) of a controller.json ``feedforward`` entry
    ``{"reference": "steady" | "current" | "scheduled", "reference_lead_s": [0, 1] s}``
    (:class:`lpvlane.control.feedforward.FeedforwardSettings`); bad entries are a
    one-line :class:`ParameterError` naming the key."""
    if not isinstance(entry, dict):
        raise ParameterError("feedforward", entry, "a table {reference, reference_lead_s}", context)
    extra = sorted(set(entry) - set(FEEDFORWARD_KEYS))
    if extra:
        raise ParameterError(f"feedforward.{extra[0]}", entry[extra[0]],
                             "keys " + ", ".join(FEEDFORWARD_KEYS), context)
    ref = entry.get("reference")
    check_choice("feedforward.reference", ref, DESIGN_REFERENCE_MODES, context=context)
    lead = entry.get("reference_lead_s", 0.0)
    if isinstance(lead, bool) or not isinstance(lead, (int, float)):
        raise ParameterError("feedforward.reference_lead_s", lead, "a number in [0, 1] s", context)
    check_range("feedforward.reference_lead_s", float(lead), 0.0, 1.0, context=context)
    return str(ref), float(lead)


#: Keys of a controller.json ``yaw_observer`` entry (:mod:`lpvlane.control.yaw_observer`) and
#: their allowed ranges.
YAW_OBSERVER_RANGES = {"gain": (0.0, 10.0), "dead_band_rel": (0.0, 1.0), "tau_s": (0.01, 5.0)}
#: Optional ``authority_rel`` [0, 1]: the largest correction as a share of the model's yaw rate
#: (steer ``authority_rel |r_model| / g_ss``); absent (files of session 12) = this default,
#: which is also ``SynthesisSettings.robust_yaw_observer_authority``'s.
YAW_OBSERVER_AUTHORITY_DEFAULT = 0.1
YAW_OBSERVER_OPTIONAL = {"authority_rel": (0.0, 1.0)}
#: The observer's model (the DESIGN vehicle's, never the simulated plant's) and its ranges;
#: :func:`lpvlane.control.lateral.design_loop_elements` fills it from controller.json
#: ``vehicle`` and ``settings.actuator_time_constant_s``.
YAW_OBSERVER_MODEL_RANGES = {"mass_kg": (50.0, 1.0e5), "yaw_inertia_kgm2": (10.0, 1.0e6),
                             "lf_m": (0.1, 10.0), "lr_m": (0.1, 10.0),
                             "actuator_tau_s": (0.0, 2.0)}


def _numbers(entry: dict, ranges: dict, prefix: str, context: str) -> dict:
    out = {}
    for k, (lo, hi) in ranges.items():
        v = entry.get(k)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ParameterError(f"{prefix}.{k}", v, f"a number in [{lo:g}, {hi:g}]", context)
        out[k] = check_range(f"{prefix}.{k}", float(v), lo, hi, context=context)
    return out


def check_yaw_observer_entry(entry: object, context: str = "controller.json") -> dict:
    """The validated ``yaw_observer`` entry ``{"gain", "dead_band_rel", "tau_s"}`` (plus an
    optional ``basis`` note and an optional ``model``, :data:`YAW_OBSERVER_MODEL_RANGES`); bad
    entries are a one-line :class:`ParameterError`."""
    if not isinstance(entry, dict):
        raise ParameterError("yaw_observer", entry,
                             f"a table with keys {sorted(YAW_OBSERVER_RANGES)}", context)
    optional = {"basis", "model", *YAW_OBSERVER_OPTIONAL}
    extra = sorted(set(entry) - set(YAW_OBSERVER_RANGES) - optional)
    if extra:
        raise ParameterError(f"yaw_observer.{extra[0]}", entry[extra[0]],
                             f"keys {sorted(YAW_OBSERVER_RANGES)} (optional: {sorted(optional)})",
                             context)
    out = _numbers({"authority_rel": YAW_OBSERVER_AUTHORITY_DEFAULT, **entry},
                   {**YAW_OBSERVER_RANGES, **YAW_OBSERVER_OPTIONAL}, "yaw_observer", context)
    if "model" in entry:
        model = entry["model"]
        if not isinstance(model, dict):
            raise ParameterError("yaw_observer.model", model,
                                 f"a table with keys {sorted(YAW_OBSERVER_MODEL_RANGES)}",
                                 context)
        out["model"] = _numbers(model, YAW_OBSERVER_MODEL_RANGES, "yaw_observer.model", context)
    return out
