"""Steering feed-forward from the camera's fitted curvature, consistent with the LPV design.

On a bend of constant curvature ``kappa`` the scheduled model of :mod:`lpvlane.vehicle.lateral`
(``x' = A(theta) x + B(theta) delta + B_phi(theta) varphi`` with
``varphi = [V_x kappa, e_psiL - e_psi = -L kappa]``) has, for every steering angle, one
equilibrium. The feed-forward chooses the equilibrium with zero CG offset ``e_y = 0``. On a bend
the look-ahead point ``CG + L (cos psi, sin psi)`` lies off the lane by the chord term as well,
``e_yL = e_y + L e_psi - c(kappa)``, ``c = sqrt(R^2 + L^2) - R ~ (L^2 / 2) kappa`` (exact for a
circle, :func:`chord_offset`; the point straight ahead is outside
a bend; 0.6 m for L = 10 m on R = 80 m), which the camera measures and the model's plain output
``e_y = e_yL - L e_psi`` omits. ``A`` does not depend on ``e_yL``, so the five linear equations

    A x_ss + B delta_ss = -B_phi varphi,      [1, 0, -L, 0] x_ss = -c(kappa)

give ``x_ss`` and ``delta_ss`` (linear in kappa up to the chord's higher-order terms: until
session 10 the chord was ``(L^2/2) kappa``, which put every controller's steady CG offset
2.4 mm off on R = 80 m and 19.5 mm on R = 40 m). The closed loop then
steers

    delta = K(theta) (x - x_ss) + delta_ss  =  K(theta) x + delta_ff,
    delta_ff = delta_ss - K(theta) x_ss,

whose steady state on the bend is exactly that equilibrium (``e_y = 0``) for ANY gain K and
scheduling point theta: the feed-forward is derived from the same affine LPV model as the
design, so it adds no second model. ``kappa`` is the camera's curvature at a preview distance
``V_x (latency + preview_s)`` ahead of the capture point (the fitted cubic, see
:mod:`lpvlane.road.camera`), which anticipates the steering lag.

Numba kernels (shared with the compiled loop, :mod:`lpvlane.sim.compiled`)
-------------------------------------------------------------------------
* ``feedforward_reference(coef, theta, kappa_1pm, lookahead_m, out) -> bool``: writes ``out``
  (5,) = ``[x_ss (4), delta_ss]`` for curvature ``kappa_1pm``; returns False (and zeros) if the
  equilibrium system is singular. ``coef`` (LPV_COEF_SIZE = 168,) is the affine model packed by
  :func:`pack_lpv`: ``[A0 (4x4), A (5x4x4), B0 (4), B (5x4), E0 (4x2), E (5x4x2)]`` row-major;
  ``theta`` (5,) = ``[V_x, 2C_f, 2C_f/V_x, 2C_r, 2C_r/V_x]``.
* ``feedforward_command(coef, theta, kappa_p, kappa_now, lookahead_m, mode, out) -> bool``:
  ``out`` = ``[x_ref (4), delta_ss]`` of the reference mode ``mode`` (an index into
  :data:`REFERENCE_MODES`); the loops steer ``K (x_hat - x_ref) + delta_ss``.
* ``curvature_at(c0, c1, c2, c3, x_m) -> float``: curvature of the camera cubic at body x.

Reference of the feedback (``FeedforwardSettings.reference``)
------------------------------------------------------------
The loops steer ``delta = K (x_hat - x_ref) + delta_ff``.

* ``"steady"`` (default): ``x_ref = x_ss(kappa_p)``, ``delta_ff = delta_ss(kappa_p)``: the
  whole command is previewed, so on a clothoid the state reference runs ahead of any state the
  car can have and the feedback adds ``-K x1 (kappa_p - kappa_now)``, a term that grows with
  the gains.
* ``"current"``: ``x_ref = x_ss(kappa_now)`` at the curvature under the car now (read
  ``V_x (latency + filter time)`` ahead of the capture point); only ``delta_ss(kappa_p)`` is
  previewed. This is also what a 2-DOF reference model ``x_ref' = A x_ref + B u_ref +
  B_phi varphi(kappa_now)`` gives when it is stabilised by the loop's own gain,
  ``u_ref = delta_ss(kappa_p) + K (x_ref - x_ss(kappa_now))``: ``u_ref + K (x - x_ref)`` does
  not depend on ``x_ref``. (Driven open-loop by ``delta_ss(kappa_p)``, the model is a double
  integrator in e_y / e_psi and the static steering leaves it 1-60 cm off the lane on every
  transition; with a relaxation towards ``x_ss(kappa_now)`` (0.3-3 s) RMS e_y on the set
  below was 2-40x that of ``"steady"`` for every controller, so that variant was dropped.)
* ``"inverse"``: the first-order model inverse of :func:`feedforward_inverse` at the
  curvature under the car and its rate (plus ``reference_lead_s``): ``delta_ff = D0 kappa +
  (D1 + tau D0) kappa'``, ``x_ref = X0 kappa + X1 kappa'`` -- the state the model has when it
  follows the lane exactly, so the feedback acts only on the mismatch.

All modes have the same steady state on a bend of constant curvature (``e_y = 0``).

Measurement (FF2DOF, session 9; the default stays ``"steady"``). Own set, bmw_320i, 100 ms
camera latency, 20 Hz, noise-free, suite designs of the standard suite (lti, lti-robust,
lqr-scheduled, lpv-reduced-robust): S-bends R 110 / 130 / 150 m at 60 / 75 / 85 km/h and
R 120 m roll-limited, a 3.5 m lane change at 70 km/h, an arc R 500 m at 70 km/h. RMS e_y
[mm] of lpv-reduced-robust (lti) per scenario in that order:

* steady:  5.7 (2.9), 3.1 (11.0), 4.4 (15.5), 4.7 (3.9), 2.4 (3.8), 0.45 (0.99)
* current: 16.3 (12.2), 5.3 (6.6), 4.9 (14.2), 12.6 (9.8), 5.4 (4.8), 1.35 (0.53)
* current, ``reference_lead_s = 0.3`` s (state reference MORE previewed than the steering):
  6.1 (12.7), 4.1 (16.3), 4.5 (16.9), 3.9 (10.4), 1.5 (7.1), 0.65 (2.1);
* inverse: 14.8 (15.5), 7.3 (8.8), 4.8 (7.9), 12.3 (14.7), 5.6 (8.6), 1.44 (1.52);
  ``reference_lead_s`` 0.05 / 0.1 / 0.2 s is worse still.

So the previewed state reference does not fight the feed-forward: removing that term makes
the high-gain design 1.1-2.8x worse in all six scenarios (it compensates lags the linear
model lacks: estimator, camera sample-and-hold). The inverse makes the controllers nearly
alike (the feedback only corrects the mismatch), but at 1-3x the error of ``"steady"``. What
does depend on the gains is the preview time: with ``preview_s = 0.05`` s (steady)
lpv-reduced-robust improves in 4 of 6 (5.7 -> 4.7, 4.7 -> 2.8, 2.4 -> 1.1, 0.45 -> 0.32 mm;
worse on R 130 / 150 m) while lti gets worse in 5 of 6 (its best is 0.15-0.3 s).
``preview_s`` is a loop setting shared by every controller; a per-design preview would have
to come from the design (not done).

Why the preview stops mattering (ROBUST3, session 10): in ``"steady"`` the previewed part of
the command is ``(d1 - K x1) kappa_p`` (:func:`feedforward_share`: ``rho = (d1 - K x1) / d1``
of the unit equilibrium ``[x1, d1]``). For ``lpv-reduced-robust`` (and ``lti-robust``)
``rho`` crosses 0 near 16 m/s: the feedback alone produces the steady steer, the previewed
part vanishes, and RMS e_y is flat in ``preview_s`` at 57 km/h (constant-speed S-bend R 114 m: 5.3 /
5.5 / 5.6 / 5.9 mm at 0 / 0.1 / 0.15 / 0.3 s) while lti (``rho`` 0.37) varies 1.4-8.3 mm.
No per-controller preview can help there. ``"scheduled"`` therefore reads the STATE
reference further ahead than the steering, by ``reference_lead_s * clip(1 - rho, 0, 1)``
(:func:`scheduled_lead`, ``rho`` online from the controller's own gain and model; = steady
where ``rho >= 1``, i.e. at high speed). ``lpv-reduced-robust`` stores it (controller.json
``feedforward``, lead 0.1 s); the loop default ``reference = "design"`` uses each
controller's own. Measured on ROBUST3's development set (27 scenarios, 100 ms latency) and a
validation set (12), against the best of lti / lti-robust / lqr-scheduled: geo-mean ratio
0.82 -> 0.55 (dev) and 0.78 -> 0.53 (val), beats lti 78 -> 93 % and 75 -> 92 %. The same rule
makes the baselines worse (geo-mean 1.3-1.4 for lti, lti-robust, lqr-scheduled on dev), as
does a constant lead (``"current"``, 0.2 s: best constant, 0.63 on dev; worse at >= 100 km/h,
where the feed-forward carries the steer), so they keep ``"steady"``.

The look-ahead chord is exact for a circle since session 10 (:func:`chord_offset`; before:
``(L^2/2) kappa``, 2.4 mm too large at R = 80 m, 19 mm at R = 40 m, a steady CG offset common
to every controller; lead's measurement: R 80 m lti 8.86 -> 8.00 mm, lpv-reduced-robust
9.07 -> 8.37 mm).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numba
import numpy as np

from lpvlane._linalg_kernels import solve_inplace
from lpvlane.errors import ParameterError
from lpvlane.validation import check_choice, check_range
from lpvlane.vehicle.lateral import AffineLPV

LPV_N, LPV_L = 4, 5
LPV_COEF_SIZE = 16 + 80 + 4 + 20 + 8 + 40
#: Reference modes of the kernels (the kernel's ``mode`` is the index).
REFERENCE_MODES: tuple[str, ...] = ("steady", "current", "inverse", "scheduled")
REF_STEADY, REF_CURRENT, REF_INVERSE, REF_SCHEDULED = 0, 1, 2, 3
#: Allowed values of ``FeedforwardSettings.reference``: a kernel mode, or ``"design"`` (the
#: controller's own, :func:`resolve_reference`).
REFERENCE_CHOICES: tuple[str, ...] = ("design",) + REFERENCE_MODES
#: Allowed values of ``FeedforwardSettings.preview_source``: the loop's ``preview_s`` for every
#: controller, or each controller's own (controller.json ``feedforward.preview_s``).
PREVIEW_SOURCES: tuple[str, ...] = ("loop", "design")


@dataclass(frozen=True)
class FeedforwardSettings:
    """Curvature feed-forward.

    Attributes
    ----------
    preview_s : extra preview time of the curvature [s], [0, 2] (the curvature is read
        ``V_x (assumed latency + preview_s)`` ahead of the camera's capture point). Default
        0.15 s: best of 0 / 0.1 / 0.15 / 0.2 / 0.3 s on 100 km/h R 600 m and 130 km/h
        R 1000 m (RMS e_y 0.5 mm vs 5 mm at 0.3 s), within 1 mm of the best on the interchange.
    max_preview_m : cap of the preview distance [m], [0, 100] (inside the camera's view).
    curvature_filter_s : time constant of the first-order low-pass of the previewed curvature
        [s], [0, 2], or None (default) for ``curvature_filter_per_noise`` x the camera's point
        noise std (0 for a noise-free camera); the preview is lengthened by the same time so
        that a curvature ramp (a clothoid) arrives without lag.
    curvature_filter_per_noise : low-pass time per metre of camera point noise std [s/m],
        [0, 100]. Default 10 s/m (0.2 s at 0.02 m, 0.5 s at
        0.05 m). The cubic's curvature at a few metres is noisy (std 1.5e-3 / 3.8e-3 1/m at
        5 m for 0.02 / 0.05 m point noise with the default camera), which the feed-forward
        turns into steering noise (about 5 rad per 1/m): on the development set (arcs R 180 and
        250 m, an S-bend R 300 m, camera noise 0.02-0.05 m) 0.2-0.4 s halve RMS e_y and 0.05 m
        noise without it drove a car off the road in 4 s; noise-free it costs 2-3x the
        millimetre RMS of lane changes (a lag the longer preview only partly undoes), so it is
        off there.
    reference : state reference of the feedback: ``"design"`` (default: the controller's own,
        its controller.json ``feedforward`` entry, ``"steady"`` when it has none; see
        :func:`resolve_reference`), or for every controller ``"steady"`` (``x_ss`` of the
        previewed curvature), ``"current"`` (``x_ss`` of the curvature ``reference_lead_s``
        ahead of the car), ``"inverse"`` (first-order model inverse there) or ``"scheduled"``
        (``x_ss`` read :func:`scheduled_lead` ahead, from the gain's share of the steady
        steer); see the module docstring, which has the measurements.
    reference_lead_s : ``"current"`` / ``"inverse"``: the curvature under the car (and its
        rate) is read this much time [s], [0, 1], ahead of the car (delays the model does not
        contain); ``"scheduled"``: the largest extra lead of the state reference over the
        steering preview (:func:`scheduled_lead`). Default 0 (``"design"``: the controller's).
    preview_source : where the preview comes from: ``"design"`` (default: the controller's own
        ``feedforward.preview_s`` of its controller.json, chosen at design time on its design
        vehicle, see :mod:`lpvlane.experiments.preview`; ``preview_s`` for a controller without
        one) or ``"loop"`` (``preview_s`` for every controller, sessions 8-15). The
        preview compensates the lag of the CLOSED loop, so its best value differs between
        controllers (docs/synthesis.md section 19: on the standard suite lti-robust's is 0.1 s,
        lpv-reduced-robust's 0.15 s, lti's 0.2 s).
    """

    preview_s: float = 0.15
    max_preview_m: float = 30.0
    curvature_filter_s: float | None = None
    curvature_filter_per_noise: float = 10.0
    reference: str = "design"
    reference_lead_s: float = 0.0
    preview_source: str = "design"

    def __post_init__(self) -> None:
        check_range("preview_s", self.preview_s, 0.0, 2.0, context="FeedforwardSettings")
        check_range("max_preview_m", self.max_preview_m, 0.0, 100.0, context="FeedforwardSettings")
        if self.curvature_filter_s is not None:
            check_range("curvature_filter_s", self.curvature_filter_s, 0.0, 2.0,
                        context="FeedforwardSettings")
        check_range("curvature_filter_per_noise", self.curvature_filter_per_noise, 0.0, 100.0,
                    context="FeedforwardSettings")
        check_choice("reference", self.reference, REFERENCE_CHOICES,
                     context="FeedforwardSettings")
        check_range("reference_lead_s", self.reference_lead_s, 0.0, 1.0,
                    context="FeedforwardSettings")
        check_choice("preview_source", self.preview_source, PREVIEW_SOURCES,
                     context="FeedforwardSettings")

    def reference_lead(self) -> float:
        """Time ahead of the car [s] where the modes other than ``"steady"`` read the
        curvature under the car (:attr:`reference_lead_s`; 0 for ``"steady"`` and for an
        unresolved ``"design"``)."""
        return 0.0 if self.reference in ("steady", "design") else self.reference_lead_s

    @property
    def reference_mode(self) -> int:
        """Kernel code of :attr:`reference` (its index in :data:`REFERENCE_MODES`; an
        unresolved ``"design"`` is ``"steady"``, what a controller without its own gets)."""
        return REF_STEADY if self.reference == "design" else REFERENCE_MODES.index(self.reference)

    def filter_time_s(self, camera_noise_m: float) -> float:
        """Curvature low-pass time constant [s] for a camera with this point noise std [m]."""
        if self.curvature_filter_s is not None:
            return float(self.curvature_filter_s)
        return min(2.0, self.curvature_filter_per_noise * float(camera_noise_m))


def resolve_reference(settings, lateral):
    """The loop settings with the controller's own choices filled in: ``feedforward_tuning.
    reference = "design"`` replaced by the controller's reference (``lateral.feedforward``,
    from its controller.json; ``"steady"`` with lead 0 when it has none), and with
    ``preview_source = "design"`` ``preview_s`` by the controller's ``feedforward.preview_s``
    (kept when it has none). Settings with nothing to resolve are returned unchanged (the same
    object). Both loops call this first, so the compiled and the Python loop run the same
    concrete mode and preview."""
    from lpvlane.synthesis.ffloop import design_preview, design_reference

    ft = settings.feedforward_tuning
    entry = getattr(lateral, "feedforward", None)
    changes: dict = {}
    if ft.reference == "design":
        ref, lead = ("steady", 0.0) if entry is None else design_reference(entry, "controller")
        changes.update(reference=ref, reference_lead_s=lead)
    if ft.preview_source == "design" and entry is not None:
        own = design_preview(entry, "controller")
        if own is not None:
            changes["preview_s"] = own
    if not changes:
        return settings
    return dataclasses.replace(settings, feedforward_tuning=dataclasses.replace(ft, **changes))


def preview_distance_m(settings: FeedforwardSettings, speed_mps: float, latency_s: float,
                       filter_s: float) -> float:
    """Distance ahead of the camera's capture point where the curvature is read [m]."""
    st = settings
    return min(speed_mps * (latency_s + st.preview_s + filter_s), st.max_preview_m)


def model_steer_lag_s(steer_time_constant_s: float) -> float:
    """Steering lag of the ``"inverse"`` reference [s]: the vehicle's actuator time constant,
    at least 1 ms."""
    return max(float(steer_time_constant_s), 1e-3)


def current_distance_m(settings: FeedforwardSettings, speed_mps: float, latency_s: float,
                       filter_s: float, lead_s: float | None = None) -> float:
    """Distance ahead of the capture point of the curvature under the car now [m] (the
    frame's age plus the low-pass lag, plus ``lead_s``, default ``reference_lead_s``), for
    the modes other than ``"steady"``."""
    lead = settings.reference_lead() if lead_s is None else float(lead_s)
    return min(speed_mps * (latency_s + filter_s + lead), settings.max_preview_m)


@numba.njit(cache=True)
def curvature_lowpass(kappa_prev: float, kappa_1pm: float, dt_s: float, tau_s: float) -> float:
    """One step of the first-order low-pass of the feed-forward curvature [1/m]."""
    return kappa_prev + dt_s / (tau_s + dt_s) * (kappa_1pm - kappa_prev)


def pack_lpv(lpv: AffineLPV) -> np.ndarray:
    """Flat float64 vector of the affine lane-keeping model (layout in the module docstring)."""
    if lpv.A0.shape != (LPV_N, LPV_N) or lpv.A.shape != (LPV_L, LPV_N, LPV_N) \
            or lpv.B.shape != (LPV_L, LPV_N, 1) or lpv.E.shape != (LPV_L, LPV_N, 2):
        raise ParameterError("lpv model shapes", (lpv.A0.shape, lpv.A.shape),
                             "the 4-state, 5-parameter lane-keeping model")
    parts = [lpv.A0, lpv.A, lpv.B0, lpv.B, lpv.E0, lpv.E]
    return np.concatenate([np.asarray(p, float).ravel() for p in parts])


@numba.njit(cache=True)
def curvature_at(c0: float, c1: float, c2: float, c3: float, x_m: float) -> float:
    """Curvature [1/m] of ``y = c0 + c1 x + c2 x^2 + c3 x^3`` at body x (positive left)."""
    yp = c1 + x_m * (2.0 * c2 + 3.0 * c3 * x_m)
    ypp = 2.0 * c2 + 6.0 * c3 * x_m
    return ypp / (1.0 + yp * yp) ** 1.5


@numba.njit(cache=True)
def _model_at(coef: np.ndarray, theta: np.ndarray, ab: np.ndarray, e: np.ndarray) -> None:
    """``ab[:4, :4] = A(theta)``, ``ab[:4, 4] = B(theta)``, ``e = B_phi(theta)`` (4, 2)."""
    n = LPV_N
    o_a = 16
    o_b0 = o_a + 80
    o_b = o_b0 + 4
    o_e0 = o_b + 20
    o_e = o_e0 + 8
    for i in range(n):
        for j in range(n):
            v = coef[i * n + j]
            for p in range(LPV_L):
                v += theta[p] * coef[o_a + p * 16 + i * n + j]
            ab[i, j] = v
        bv = coef[o_b0 + i]
        e0 = coef[o_e0 + i * 2]
        e1 = coef[o_e0 + i * 2 + 1]
        for p in range(LPV_L):
            bv += theta[p] * coef[o_b + p * 4 + i]
            e0 += theta[p] * coef[o_e + p * 8 + i * 2]
            e1 += theta[p] * coef[o_e + p * 8 + i * 2 + 1]
        ab[i, n] = bv
        e[i, 0] = e0
        e[i, 1] = e1


@numba.njit(cache=True)
def chord_offset(lookahead_m: float, kappa_1pm: float) -> float:
    """Offset [m] of the lane from the point ``lookahead_m`` ahead on the tangent of a circle
    of curvature ``kappa_1pm`` through the CG (positive for a left bend):
    ``sqrt(R^2 + L^2) - R = L u / (1 + sqrt(1 + u^2))``, ``u = L kappa`` (the camera's exact
    e_yL of a car on the lane centre; ``(L^2/2) kappa`` to first order, 2.4 mm less at
    R = 80 m and 19.5 mm less at R = 40 m for L = 10 m)."""
    u = lookahead_m * kappa_1pm
    return lookahead_m * u / (1.0 + math.sqrt(1.0 + u * u))


@numba.njit(cache=True)
def chord_slope(lookahead_m: float, kappa_1pm: float) -> float:
    """``d chord_offset / d kappa`` [m^2] = ``L^2 / (s (1 + s))``, ``s = sqrt(1 + (L kappa)^2)``."""
    u = lookahead_m * kappa_1pm
    r = math.sqrt(1.0 + u * u)
    return lookahead_m * lookahead_m / (r * (1.0 + r))


@numba.njit(cache=True)
def feedforward_reference(coef: np.ndarray, theta: np.ndarray, kappa_1pm: float,
                          lookahead_m: float, out: np.ndarray) -> bool:
    """Equilibrium ``[x_ss, delta_ss]`` with zero CG offset on curvature ``kappa_1pm``."""
    n = LPV_N
    m = np.zeros((n + 1, n + 1))
    rhs = np.zeros(n + 1)
    e = np.zeros((n, 2))
    _model_at(coef, theta, m, e)
    vx = theta[0]
    phi0 = vx * kappa_1pm
    phi1 = -lookahead_m * kappa_1pm
    for i in range(n):
        rhs[i] = -(e[i, 0] * phi0 + e[i, 1] * phi1)
    m[n, 0] = 1.0
    m[n, 2] = -lookahead_m
    rhs[n] = -chord_offset(lookahead_m, kappa_1pm)
    ok = solve_inplace(m, rhs, 1e-12) != 0.0
    for i in range(n + 1):
        out[i] = rhs[i] if ok else 0.0
    if ok:
        for i in range(n + 1):
            if not math.isfinite(out[i]):
                ok = False
        if not ok:
            for i in range(n + 1):
                out[i] = 0.0
    return ok


@numba.njit(cache=True)
def curvature_and_rate(c0: float, c1: float, c2: float, c3: float, x_m: float,
                       speed_mps: float) -> tuple[float, float]:
    """Curvature [1/m] of the camera cubic at body x and its rate along the path
    ``V_x dkappa/dx`` [1/(m s)] (central difference over +-1 m)."""
    k = curvature_at(c0, c1, c2, c3, x_m)
    dk = 0.5 * (curvature_at(c0, c1, c2, c3, x_m + 1.0)
                - curvature_at(c0, c1, c2, c3, x_m - 1.0))
    return k, speed_mps * dk


@numba.njit(cache=True)
def equilibrium_slope(coef: np.ndarray, theta: np.ndarray, lookahead_m: float,
                      kappa_1pm: float, m: np.ndarray, dx: np.ndarray) -> bool:
    """``d [x_ss; delta_ss] / d kappa`` at ``kappa_1pm`` into ``dx`` (n + 1,) and the
    equilibrium matrix ``M = [[A, B], [C, 0]]``, ``C = [1, 0, -L, 0]``, into ``m`` (a zero
    (n + 1, n + 1) array; left unfactored). The equilibrium is linear in kappa except for the
    exact chord term, whose slope is :func:`chord_slope` (``L^2 / 2`` at ``kappa = 0``: the
    equilibrium per unit curvature). False if ``M`` is singular."""
    n = LPV_N
    e = np.zeros((n, 2))
    _model_at(coef, theta, m, e)
    m[n, 0] = 1.0
    m[n, 2] = -lookahead_m
    for i in range(n):
        dx[i] = -(e[i, 0] * theta[0] - e[i, 1] * lookahead_m)
    dx[n] = -chord_slope(lookahead_m, kappa_1pm)
    return solve_inplace(m.copy(), dx, 1e-12) != 0.0


@numba.njit(cache=True)
def feedforward_inverse(coef: np.ndarray, theta: np.ndarray, kappa_1pm: float,
                        dkappa_1pmps: float, lookahead_m: float, steer_lag_s: float,
                        out: np.ndarray) -> bool:
    """First-order model inverse: ``out = [x_ref (4), delta_ff]`` for the path curvature
    ``kappa`` under the car and its rate ``kappa'``.

    Exact path following (``e_y = 0``) of ``x' = A x + B delta + B_phi varphi(kappa)`` needs
    ``delta(s) = D(s) kappa(s)``, ``x(s) = X(s) kappa(s)``; to first order in ``s``,
    ``[X0 kappa; D0 kappa]`` = the exact equilibrium at kappa, ``[X0; D0]`` its slope
    (``M [X0; D0] = [-B_phi varphi(1); -c'(kappa)]``) and
    ``M [X1; D1] = [X0 + c'(kappa) e_1; 0]``, ``M = [[A, B], [C, 0]]``, ``C = [1, 0, -L, 0]``
    (``x_ref``'s e_yL is the camera's, with the chord term ``-c(kappa)``). Then
    ``x_ref = X0 kappa + X1 kappa'`` and, through the steering lag ``tau``,
    ``delta_ff = D0 kappa + (D1 + tau D0) kappa'``.
    """
    n = LPV_N
    m = np.zeros((n + 1, n + 1))
    dx = np.zeros(n + 1)
    if not equilibrium_slope(coef, theta, lookahead_m, kappa_1pm, m, dx):
        for i in range(n + 1):
            out[i] = 0.0
        return False
    if not feedforward_reference(coef, theta, kappa_1pm, lookahead_m, out):
        return False
    rhs = np.zeros(n + 1)
    for i in range(n):
        rhs[i] = dx[i]
    # The model's e_yL is the plain e_y + L e_psi; x_ref's (the camera's) has the chord term
    # -chord_offset(L, kappa), whose rate the model does not contain.
    rhs[0] += chord_slope(lookahead_m, kappa_1pm)
    if solve_inplace(m, rhs, 1e-12) == 0.0:
        for i in range(n + 1):
            out[i] = 0.0
        return False
    for i in range(n):
        out[i] = out[i] + rhs[i] * dkappa_1pmps
    out[n] = out[n] + (rhs[n] + steer_lag_s * dx[n]) * dkappa_1pmps
    for i in range(n + 1):
        if not math.isfinite(out[i]):
            for j in range(n + 1):
                out[j] = 0.0
            return False
    return True


@numba.njit(cache=True)
def feedforward_share(coef: np.ndarray, theta: np.ndarray, xi: np.ndarray, gains: np.ndarray,
                      lookahead_m: float) -> float:
    """Share of the steady steer that the feed-forward path carries,
    ``rho = (d1 - K x1) / d1`` at ``theta`` with ``K = sum_p xi_p K_p`` (gains (P, 4)),
    ``[x1, d1]`` the equilibrium per unit curvature (small-curvature chord ``L^2/2``).
    ``rho ~ 0``: the feedback alone produces the steady steer, the previewed part of the
    ``"steady"`` command vanishes. NaN if the equilibrium is singular or ``d1 = 0``."""
    n = LPV_N
    m = np.zeros((n + 1, n + 1))
    rhs = np.zeros(n + 1)
    if not equilibrium_slope(coef, theta, lookahead_m, 0.0, m, rhs) or rhs[n] == 0.0:
        return math.nan
    kx = 0.0
    for i in range(n):
        g = 0.0
        for p in range(xi.shape[0]):
            g += xi[p] * gains[p, i]
        kx += g * rhs[i]
    return (rhs[n] - kx) / rhs[n]


@numba.njit(cache=True)
def scheduled_lead(coef: np.ndarray, theta: np.ndarray, xi: np.ndarray, gains: np.ndarray,
                   lookahead_m: float, preview_s: float, lead_max_s: float) -> float:
    """Time ahead of the car [s] of the ``"scheduled"`` state reference:
    ``preview_s + lead_max_s * clip(1 - rho, 0, 1)`` with ``rho`` of :func:`feedforward_share`
    (the steering preview where the feed-forward carries the steady steer, ``rho >= 1``; up
    to ``lead_max_s`` more where the feedback carries it, ``rho <= 0``; ``preview_s`` if
    ``rho`` is undefined)."""
    rho = feedforward_share(coef, theta, xi, gains, lookahead_m)
    if not math.isfinite(rho):
        return preview_s
    w = min(1.0, max(0.0, 1.0 - rho))
    return preview_s + lead_max_s * w


@numba.njit(cache=True)
def feedforward_command(coef: np.ndarray, theta: np.ndarray, kappa_p_1pm: float,
                        kappa_now_1pm: float, dkappa_now_1pmps: float, lookahead_m: float,
                        steer_lag_s: float, mode: int, out: np.ndarray) -> bool:
    """``out = [x_ref (4), delta_ff]`` of reference mode ``mode`` (``REF_*``): steering
    ``delta_ss(kappa_p)`` and the feedback's state reference ``x_ss(kappa_p)`` (steady) or
    ``x_ss(kappa_now)`` (current; the equilibrium is linear in kappa, one solve), or the
    first-order inverse of :func:`feedforward_inverse` at ``kappa_now`` (inverse)."""
    if mode == REF_STEADY:
        return feedforward_reference(coef, theta, kappa_p_1pm, lookahead_m, out)
    if mode == REF_INVERSE:
        return feedforward_inverse(coef, theta, kappa_now_1pm, dkappa_now_1pmps, lookahead_m,
                                   steer_lag_s, out)
    # "current" and "scheduled" (which reads kappa_now at its own lead)
    ok = feedforward_reference(coef, theta, kappa_p_1pm, lookahead_m, out)
    d_ss = out[LPV_N]
    ok = feedforward_reference(coef, theta, kappa_now_1pm, lookahead_m, out) and ok
    out[LPV_N] = d_ss if ok else 0.0
    return ok


class CurvatureFeedforward:
    """Python wrapper: reference state and steering from a camera frame (one per run).

    Parameters
    ----------
    lpv : the affine lane-keeping model (``lane_keeping_lpv(vehicle)``).
    lookahead_m : look-ahead distance L [m].
    settings : FeedforwardSettings.
    latency_s : assumed camera latency [s] (the frame is that old).
    camera_noise_m : the camera's point noise std [m] (sets the curvature low-pass, see
        :meth:`FeedforwardSettings.filter_time_s`).
    steer_lag_s : steering-actuator time constant of the ``"inverse"`` reference [s]
        (:func:`model_steer_lag_s`).
    """

    def __init__(self, lpv: AffineLPV, lookahead_m: float,
                 settings: FeedforwardSettings = FeedforwardSettings(),
                 latency_s: float = 0.0, camera_noise_m: float = 0.0,
                 steer_lag_s: float = 0.05) -> None:
        self.coef = pack_lpv(lpv)
        self.lookahead_m = float(lookahead_m)
        self.settings = settings
        self.latency_s = check_range("latency_s", latency_s, 0.0, 1.0, context="feed-forward")
        self.filter_s = settings.filter_time_s(camera_noise_m)
        self.singular = 0
        self._kappa = 0.0
        self._kappa_now = 0.0
        self._dkappa_now = 0.0
        self.steer_lag_s = model_steer_lag_s(steer_lag_s)
        self._out = np.zeros(LPV_N + 1)

    def preview_curvature(self, frame, speed_mps: float, dt_s: float) -> float:
        """Low-passed curvature [1/m] at the preview point of ``frame`` (the low-pass moves
        towards 0 without a valid frame); call once per control step of ``dt_s``."""
        k = 0.0
        if frame is not None and frame.valid:
            x = preview_distance_m(self.settings, speed_mps, self.latency_s, self.filter_s)
            c = frame.coefficients
            k = float(curvature_at(float(c[0]), float(c[1]), float(c[2]), float(c[3]), x))
        self._kappa = float(curvature_lowpass(self._kappa, k, float(dt_s), self.filter_s))
        return self._kappa

    def current_curvature(self, frame, speed_mps: float, dt_s: float,
                          lead_s: float | None = None) -> tuple[float, float]:
        """Low-passed curvature [1/m] under the car now (``lead_s`` ahead of it, default
        ``settings.reference_lead()``) and its rate [1/(m s)] (modes other than
        ``"steady"``; (0, 0) for ``"steady"``, which does not use them); call once per
        control step of ``dt_s``."""
        if self.settings.reference_mode == REF_STEADY:
            return 0.0, 0.0
        k, dk = 0.0, 0.0
        if frame is not None and frame.valid:
            x = current_distance_m(self.settings, speed_mps, self.latency_s, self.filter_s,
                                   lead_s)
            c = frame.coefficients
            k, dk = curvature_and_rate(float(c[0]), float(c[1]), float(c[2]), float(c[3]), x,
                                       float(speed_mps))
        self._kappa_now = float(curvature_lowpass(self._kappa_now, k, float(dt_s),
                                                  self.filter_s))
        self._dkappa_now = float(curvature_lowpass(self._dkappa_now, dk, float(dt_s),
                                                   self.filter_s))
        return self._kappa_now, self._dkappa_now

    def reference(self, theta: np.ndarray, kappa_1pm: float, kappa_now_1pm: float = 0.0,
                  dkappa_now_1pmps: float = 0.0) -> tuple[np.ndarray, float]:
        """(x_ref (4,), delta_ff [rad]) for the previewed curvature ``kappa_1pm`` (and, for
        the modes other than ``"steady"``, the curvature under the car ``kappa_now_1pm``
        and its rate ``dkappa_now_1pmps`` [1/(m s)]) at ``theta``."""
        th = np.asarray(theta, float)
        ok = feedforward_command(self.coef, th, float(kappa_1pm), float(kappa_now_1pm),
                                 float(dkappa_now_1pmps), self.lookahead_m, self.steer_lag_s,
                                 self.settings.reference_mode, self._out)
        if not ok:
            self.singular += 1
        return self._out[:LPV_N].copy(), float(self._out[LPV_N])
