"""Online estimation of the axle cornering stiffness 2C_f, 2C_r from signals a car has.

Inputs at every control step: IMU yaw rate ``r``, lateral and longitudinal acceleration
``a_y``, ``a_x``, the measured road-wheel angle ``delta`` (steering-angle sensor), the
wheel-speed ``V_x`` and the lane-state
estimate (``de_y``, ``e_psi``) of :mod:`lpvlane.control.estimator`, which gives the lateral
velocity ``v_y = (de_y - V_x sin e_psi) / cos e_psi``. Stiffness is AXLE stiffness in N/rad
(``theta_2 = 2C_f``, ``theta_4 = 2C_r`` of :mod:`lpvlane.conventions`), i.e. the plant's
``cf_axle_nprad`` / ``cr_axle_nprad``.

Model (single track, linear tyres)
----------------------------------
Axle forces from the force and moment balance ``m a_y = F_f + F_r``,
``I_z r' = l_f F_f - l_r F_r``::

    F_f = (m l_r a_y + I_z r') / L,    F_r = (m l_f a_y - I_z r') / L      (L = l_f + l_r)

with slip angles ``alpha_f = delta - (v_y + l_f r) / V_x``, ``alpha_r = (l_r r - v_y) / V_x`` and
``F = C alpha``. In the compliances ``w = 1/C`` two linear regressions follow:

1. ``delta - L r / V_x = F_f w_f - F_r w_r`` (``alpha_f - alpha_r``: no ``v_y`` needed, exact
   for the model; on a steady curve this fixes the understeer combination
   ``l_r w_f - l_f w_r``);
2. ``(l_r r - v_y) / V_x = F_r w_r`` (uses the camera-derived ``v_y``, weighted by its
   uncertainty; this separates the axles on a steady curve). Not on tight bends
   (``|r| / V_x > vy_max_curvature_1pm``), where the camera's cubic fit biases ``e_psi``; there
   the prior (nominal) fixes the direction regression 1 does not see.

Both regressions update only in STEADY cornering: ``|r'|`` (low-passed with the time constant
``steady_s``) at most ``steady_rate_1ps * |r|`` for at least ``steady_s``. The quasi-static
balance above does not hold in transients (lane changes, clothoids, the closed loop's own
corrections): the roll and load-transfer lag, tyre relaxation and the lag of the lane estimate
of ``v_y`` bias the regressions there by 5-15 %, which the filter, fed at 100 Hz with correlated
errors, took for information (a lane change moved the estimate by 5-13 % and doubled the
feed-forward's RMS e_y). The relative threshold lets the end of a curve-entry clothoid count.

The rear slip in curve entries (``vy_transient_rate_1ps``, ``vy_ahead_ratio``,
``vy_transient_ay_min_mps2``, ``prior_correlation``; opt-in in session 14, the default since
session 15). Regression 2 needs no quasi-static slip model: ``alpha_r`` is kinematic and
``F_r`` the rigid-body balance; through a curve-entry clothoid it stays within 3 % of the
tyres' own ``F_r / C_r`` (the camera-derived one within 4 %) while regression 1 is useless
there (its signal falls to 0.1 mrad and its ratio to the model swings from 0.9 to -4). So it
also updates outside steady cornering while ``|r'| <= rate |r|``, ``|a_y| >=
vy_transient_ay_min_mps2`` and the lane's curvature at :data:`AHEAD_SHARES` (0.5, 0.75) of
the camera's range (the loops pass ``kappa_mid_1pm``, ``kappa_far_1pm``) has the path's
sign, the far one at least ``vy_ahead_ratio`` of the path's (not a curve's end) and not more
than :data:`AHEAD_FALL_TOL` below the mid one (not a lane turning back), and both within
``vy_max_curvature_1pm`` (the camera's cubic fit biases ``e_psi`` on tighter views) -- a
curve entry. The ``a_y`` floor (1 m/s^2): in a lane change the lane estimate's ``v_y`` lags
the reversing motion and the camera-derived rear slip is 4-12 % off at 0.6-0.9 m/s^2 (0.25-0.8
mrad; in curve entries 0.05-0.25 mrad), which moved the BMW's estimate by 3 % on the standard
suite's long lane changes and cost 16-18 % of their RMS e_y. With the prior correlation
(0.9: a common 30 % tyre-condition std with about 10 % per axle) the rear update carries the
front along, so the model's understeer is not distorted. Measured (session 15,
docs/synthesis.md section 18): issue #12's "estimated within 10 % of true scheduling" 90.8 %
(steady-only) -> 95.4 %; #10's scenarios more than 10 % worse than the best baseline over
six suites 19 -> 8; without the floor #12 fell to 89.2 %, with 1.5 m/s^2 to 90.8 % (the soft
curve entries learn later; both measured with the option in the suite's loop only).
``vy_transient_rate_1ps = None`` restores the steady-only estimator.

Tried and rejected: identifying only the understeer combination (regression 1) with the
front/rear ratio from the prior (a prior correlation of 0.9-0.97 between ``g_f`` and ``g_r``):
the effective front/rear ratio in curves is not the nominal's (load transfer, the tyres'
offsets), and arcs came out 1.2-3.7 x the true-scheduling RMS e_y with the feed-forward.

Load-scheduled nominal (``load_scheduled_nominal``): the axle stiffness of a tyre depends on its
load, which moves with braking and accelerating (``m h a_x / L`` between the axles: +-4-7 % of
the axle stiffness at 1-1.5 m/s^2, every curve entry and exit with the roll-limited speed) and
with the lateral load transfer (the sum of the two wheels' stiffness drops, the tyre being
concave in F_z). The nominal is therefore the spec tyre's cornering stiffness at the
quasi-static wheel loads of the measured ``a_x`` and ``a_y`` (vehicle data: CG height, roll
stiffness split, roll-centre height, tracks; :func:`lateral_load_transfer`), and the filter
estimates the ratio ``g`` to it, which then stays constant through a braking-cornering-
accelerating sequence instead of having to follow it.

The unknowns are the normalised compliances ``g = w / w_nominal`` (1 at the nominal stiffness),
estimated by a Kalman filter with a random-walk model (recursive least squares with a bounded
covariance instead of exponential forgetting, so that an unexcited direction neither winds up nor
drifts). ``r'`` is the derivative of the filtered yaw rate; EVERY signal of the regressions goes
through the same low-pass (two first-order stages of ``filter_tau_s``) so that the filter lag
cancels between the two sides; the derivative is a backward difference, the other signals are
averaged over the same step (both then refer to the middle of the step).

Gating: an update needs steady cornering (above), ``ay_min_mps2 <= |a_y,filtered| <=
ay_max_mps2`` (no information on a straight; non-linear tyres above) and
``V_x >= speed_min_mps``. Bounds: the estimate is clipped to
``[bound_low_rel, bound_high_rel] x nominal`` (counted). Fallback: a non-finite estimate or
covariance resets to the nominal stiffness and the initial covariance (counted); the loop goes
on.

Tuning (defaults)
-----------------
* ``filter_tau_s = 0.15`` s per stage: keeps the curve entry (1-3 s) in band while a gyro
  noise of 0.002 rad/s does not bias regression 1 through ``r'`` (errors in the regressor):
  on R 150 m with camera noise 0.02 m and gyro noise 0.002 rad/s the curve RMS error is 9 %
  (21 % with 0.05 s and sigma_vy 0.02 m/s), noise-free 2-3 % either way.
* ``ay_min_mps2 = 0.5``: below 0.05 g the slip angles (< 0.005 rad) are of the order of the
  model error; ``ay_max_mps2 = 6``: the secant stiffness drops by > 10 % above ~0.6 g.
* ``sigma_model_rad = 3e-4``: std of the error of regression 1 (lumping of the four wheels,
  relaxation, the secant/tangent difference at moderate a_y).
* ``sigma_vy_mps = 0.1`` + ``sigma_vy_per_noise_1ps = 15`` x the camera's point noise std:
  std of the camera-derived ``v_y``; regression 2 gets
  ``sigma_model^2 + (sigma_vy / V_x)^2 + sigma_heading^2``. With camera noise the closed loop
  correlates the v_y error with the regressor (errors in variables): at 0.2 m/s a 0.02-0.05 m
  camera noise biased the curve estimate by 8-25 % (development set: arcs R 120-250 m, an
  S-bend, BMW and Ford, tyres nominal and 15 % soft); 0.5 m/s at 0.02 m and about 1 m/s at
  0.05 m bring it to 4-10 % and RMS e_y within 1-3 % of true scheduling (without the
  regression the soft tyre is 2.6x off). ``noise_variance_1pm = 200``: with camera noise
  the steering jitters and the car's own transient response enters both regressions; their
  variances x ``1 + (200 x noise std)^2`` (17 at 0.02 m, 101 at 0.05 m) lengthen the filter's
  memory, so that early noisy updates at curve entry (a 17 % jump seen on R 150 m) no longer
  dominate: on arcs R 140 / 170 m with 0.02 / 0.03 m noise, three noise seeds each, estimated
  scheduling within 10 % of true in 6 of 6 runs (3 of 6 without), the other five
  noisy development scenarios 0.90-1.0 x true; the price is a slower convergence from a
  wrong nominal under noise (15 % soft tyres with 0.02 m noise on R 200 m: 2.0 x true
  scheduling, 1.4 x without; measured with ``sigma_vy_mps = 0.2``). Noise-free a larger
  ``sigma_vy`` only slows the convergence from a wrong nominal (tyres 15 % softer: e_y RMS
  1.15 / 1.23 / 1.34 x true scheduling on R 120 m at 0.1 / 0.2 / 0.3 m/s; with the noise
  terms above 0.1 is as good as 0.2 on the noisy development scenarios).
* ``steady_rate_1ps = 0.5`` 1/s, ``steady_s = 0.5`` s: on the development set (own scenarios:
  lane changes 2.5-5 m at 60-120 km/h, arcs R 60-250 m, S-bends, a highway, three vehicles,
  payload, tyres +-15 %) the lane changes no longer update at all (they are transients
  throughout) and are within 3 % of true scheduling (before: up to 2.3x), curves keep their
  estimate; 0.1-0.3 1/s delay the convergence on the curve from a wrong nominal (R 120 m,
  sigma_vy 0.1 m/s: 2.3 / 1.9 / 1.7 x true scheduling at 0.1 / 0.2 / 0.3 against 1.15 at 0.5).
* ``initial_std_rel = 0.3``: prior std of ``g`` (30 % of nominal); the covariance never grows
  above it.
* ``random_walk_rel = 0.05`` 1/sqrt(s): how fast the stiffness may change (load, temperature);
  the filter forgets an old curve in about ``(initial_std_rel / random_walk_rel)^2 = 36`` s.

Numba kernel (shared with the compiled loop, :mod:`lpvlane.sim.compiled`)
-------------------------------------------------------------------------
``stiffness_estimator_step(state, params, dt_s, yaw_rate_radps, ay_mps2, ax_mps2, steer_rad,
speed_mps, de_y_mps, e_psi_rad, lane_valid, out) -> None``; writes ``out`` (2,) =
``[2C_f, 2C_r]`` [N/rad] (the estimate after this step, at the current loads). All float64.

* ``state`` (SS_SIZE,): ``[g_f, g_r, P_ff, P_fr, P_rr, r filter stage 1, r stage 2, a_y 1, a_y 2,
  z_a 1, z_a 2, z_r 1, z_r 2, previous stage-2 values of r, a_y, z_a, z_r, initialised,
  updates, fallbacks, bound hits, steps, steady time, a_x 1, a_x 2, previous a_x 2,
  low-passed r']`` (``z_a = delta - L r / V_x``, ``z_r = (l_r r - v_y) / V_x``) (indices
  ``SS_*``); create with :func:`stiffness_estimator_state`.
* ``params`` (SP_TYRE + tyre coefficients,): see ``SP_*`` and
  :func:`stiffness_estimator_params`.
* ``lane_valid`` 1.0 when ``de_y``/``e_psi`` come from an initialised lane estimate (else
  regression 2 is skipped).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numba
import numpy as np

from lpvlane.conventions import GRAVITY_MPS2
from lpvlane.errors import ParameterError
from lpvlane.validation import check_range
from lpvlane.vehicle.params import VehicleParams
from lpvlane.vehicle.tyre import TyreParams, axle_cornering_stiffness, cornering_stiffness_scalar

# --- kernel layouts ------------------------------------------------------------------------
(SS_GF, SS_GR, SS_PFF, SS_PFR, SS_PRR, SS_R1, SS_R2, SS_AY1, SS_AY2, SS_ZA1, SS_ZA2, SS_ZR1,
 SS_ZR2, SS_R2P, SS_AY2P, SS_ZA2P, SS_ZR2P, SS_INIT, SS_UPDATES, SS_FALLBACKS, SS_BOUND_HITS,
 SS_STEPS, SS_STEADY, SS_AX1, SS_AX2, SS_AX2P, SS_RDS) = range(27)
SS_SIZE = 27
(SP_M, SP_IZ, SP_LF, SP_LR, SP_CF0, SP_CR0, SP_TAU, SP_AYMIN, SP_AYMAX, SP_VMIN, SP_SIGMA,
 SP_SIGMA_VY, SP_P0, SP_Q, SP_LOW, SP_HIGH, SP_USE_VY, SP_VY_KMAX, SP_SIGMA_PSI,
 SP_RDREL, SP_TSTEADY, SP_LOAD, SP_HCG, SP_FZF0, SP_FZR0, SP_LTF, SP_LTR, SP_SCF,
 SP_SCR, SP_VSCALE, SP_VY_RDREL, SP_RHO, SP_AHEAD, SP_VY_AYMIN) = range(34)
#: Where the loops read the lane's curvature ahead for the estimator (``kappa_mid_1pm``,
#: ``kappa_far_1pm``): these shares of the camera's detection range (inside the fitted view,
#: clear of its noisier far end).
AHEAD_SHARES = (0.5, 0.75)
#: The curvature ahead may fall by this share between the two points and still count as a
#: curve that goes on (the cubic fit's noise); more is a lane turning back or a curve's end.
AHEAD_FALL_TOL = 0.1
#: The spec tyre's coefficient array (:meth:`TyreParams.as_array`) follows the fixed slots.
SP_TYRE = 34


@dataclass(frozen=True)
class StiffnessSettings:
    """Tuning of the online axle-stiffness estimator (see the module docstring).

    Attributes
    ----------
    cf_nominal_nprad, cr_nominal_nprad : nominal axle stiffness 2C_f, 2C_r [N/rad], > 0, or
        None for the static-load stiffness of the plant's tyre WITHOUT its friction/stiffness
        scaling factors (the tyre as specified; the scaling stands for the road and tyre
        condition the controller does not know).
    filter_tau_s : time constant of each of the two low-pass stages [s], (0, 1].
    ay_min_mps2 : smallest |a_y| with an update [m/s^2], [0, 5].
    ay_max_mps2 : largest |a_y| with an update [m/s^2], (ay_min, 15].
    speed_min_mps : smallest V_x with an update [m/s], [1, 50].
    sigma_model_rad : std of the slip-angle regression error [rad], (0, 0.1].
    sigma_vy_mps : std of the camera-derived lateral velocity [m/s], (0, 5].
    sigma_vy_per_noise_1ps : added to ``sigma_vy_mps`` per metre of the camera's point noise
        std [m/s per m], [0, 1000].
    noise_variance_1pm : both regressions' variances are multiplied by
        ``1 + (noise_variance_1pm x camera point noise std)^2`` [1/m], [0, 1e4].
    sigma_heading_rad : std of the camera's heading error e_psi [rad], [0, 0.1] (enters
        ``v_y / V_x`` directly).
    use_lateral_velocity : use regression 2 (camera-derived v_y).
    vy_max_curvature_1pm : regression 2 only while the path curvature ``|r| / V_x`` is below
        this [1/m], [0, 1] (the camera's cubic fit biases ``e_psi`` like ``kappa^3``: about
        6e-4 rad on R = 80 m, 5e-3 rad on R = 40 m).
    steady_rate_1ps : updates only in steady cornering, ``|r'| <= steady_rate_1ps |r|``
        (``r'`` low-passed over ``steady_s``) [1/s], [0, 100].
    steady_s : the cornering must have been steady this long, also the time constant of the
        ``r'`` low-pass [s], [0, 10].
    vy_transient_rate_1ps : regression 2 (the rear slip from the camera-derived ``v_y``)
        also updates outside steady cornering while ``|r'| <= vy_transient_rate_1ps
        |r|`` (the same low-passed ``r'``) and the lane ahead keeps curving the same way
        (``vy_ahead_ratio``) [1/s], [0, 100], or None (only in steady cornering).
    vy_ahead_ratio : for those transient updates the lane's curvature at the far point of
        :data:`AHEAD_SHARES` must have the sign of the path curvature ``r / V_x`` and at
        least this share of it [-], [0, 10] (0: the sign only); see the module docstring for
        the other conditions.
    vy_transient_ay_min_mps2 : those transient updates also need ``|a_y|`` (filtered) at
        least this [m/s^2], [0, 15]: in transients the camera-derived rear slip carries an
        error of its own (the lane estimate's lag of ``v_y``: 0.05-0.25 mrad in curve
        entries, 0.25-0.8 mrad in lane changes), whose share of the rear slip (about 8
        mrad per m/s^2 on the BMW) falls with ``a_y``.
    prior_correlation : correlation of the front and rear normalised compliances in the
        prior and in the random walk [-], [0, 0.99]; with it a rear-only update carries the
        front along (the tyre condition acts on all four tyres alike).
    load_scheduled_nominal : nominal stiffness at the quasi-static tyre loads of the measured
        ``a_x``, ``a_y`` (true) or at the static loads (false).
    initial_std_rel : prior and largest std of the normalised compliance [-], (0, 2].
    random_walk_rel : random-walk std of the normalised compliance [1/sqrt(s)], [0, 1].
    bound_low_rel, bound_high_rel : physical bounds relative to nominal, (0, 1] and [1, 10]
        (a bound that excludes the nominal value is an error).
    """

    cf_nominal_nprad: float | None = None
    cr_nominal_nprad: float | None = None
    filter_tau_s: float = 0.15
    ay_min_mps2: float = 0.5
    ay_max_mps2: float = 6.0
    speed_min_mps: float = 5.0
    sigma_model_rad: float = 3e-4
    sigma_vy_mps: float = 0.1
    sigma_vy_per_noise_1ps: float = 15.0
    noise_variance_1pm: float = 200.0
    sigma_heading_rad: float = 1e-3
    use_lateral_velocity: bool = True
    vy_max_curvature_1pm: float = 0.014
    steady_rate_1ps: float = 0.5
    steady_s: float = 0.5
    vy_transient_rate_1ps: float | None = 1.0
    vy_ahead_ratio: float = 0.5
    vy_transient_ay_min_mps2: float = 1.0
    prior_correlation: float = 0.9
    load_scheduled_nominal: bool = True
    initial_std_rel: float = 0.3
    random_walk_rel: float = 0.05
    bound_low_rel: float = 0.3
    bound_high_rel: float = 2.0

    def __post_init__(self) -> None:
        c = "StiffnessSettings"
        for nm in ("cf_nominal_nprad", "cr_nominal_nprad"):
            v = getattr(self, nm)
            if v is not None:
                check_range(nm, v, 1e3, 1e7, context=c)
        check_range("filter_tau_s", self.filter_tau_s, 0.0, 1.0, low_open=True, context=c)
        check_range("ay_min_mps2", self.ay_min_mps2, 0.0, 5.0, context=c)
        check_range("ay_max_mps2", self.ay_max_mps2, self.ay_min_mps2, 15.0, low_open=True,
                    context=c)
        check_range("speed_min_mps", self.speed_min_mps, 1.0, 50.0, context=c)
        check_range("sigma_model_rad", self.sigma_model_rad, 0.0, 0.1, low_open=True, context=c)
        check_range("sigma_vy_mps", self.sigma_vy_mps, 0.0, 5.0, low_open=True, context=c)
        check_range("sigma_vy_per_noise_1ps", self.sigma_vy_per_noise_1ps, 0.0, 1000.0,
                    context=c)
        check_range("noise_variance_1pm", self.noise_variance_1pm, 0.0, 1e4, context=c)
        check_range("sigma_heading_rad", self.sigma_heading_rad, 0.0, 0.1, context=c)
        if not isinstance(self.use_lateral_velocity, bool):
            raise ParameterError("use_lateral_velocity", self.use_lateral_velocity,
                                 "true or false", c)
        check_range("vy_max_curvature_1pm", self.vy_max_curvature_1pm, 0.0, 1.0, context=c)
        check_range("steady_rate_1ps", self.steady_rate_1ps, 0.0, 100.0, context=c)
        check_range("steady_s", self.steady_s, 0.0, 10.0, context=c)
        if self.vy_transient_rate_1ps is not None:
            check_range("vy_transient_rate_1ps", self.vy_transient_rate_1ps, 0.0, 100.0,
                        context=c)
        check_range("vy_ahead_ratio", self.vy_ahead_ratio, 0.0, 10.0, context=c)
        check_range("vy_transient_ay_min_mps2", self.vy_transient_ay_min_mps2, 0.0, 15.0,
                    context=c)
        check_range("prior_correlation", self.prior_correlation, 0.0, 0.99, context=c)
        if not isinstance(self.load_scheduled_nominal, bool):
            raise ParameterError("load_scheduled_nominal", self.load_scheduled_nominal,
                                 "true or false", c)
        check_range("initial_std_rel", self.initial_std_rel, 0.0, 2.0, low_open=True, context=c)
        check_range("random_walk_rel", self.random_walk_rel, 0.0, 1.0, context=c)
        if not (isinstance(self.bound_low_rel, (int, float)) and self.bound_low_rel <= 1.0):
            raise ParameterError("bound_low_rel", self.bound_low_rel,
                                 "a number in (0, 1] (the bounds must include the nominal "
                                 "stiffness, 1 x nominal)", c)
        check_range("bound_low_rel", self.bound_low_rel, 0.0, 1.0, low_open=True, context=c)
        if not (isinstance(self.bound_high_rel, (int, float)) and self.bound_high_rel >= 1.0):
            raise ParameterError("bound_high_rel", self.bound_high_rel,
                                 "a number in [1, 10] (the bounds must include the nominal "
                                 "stiffness, 1 x nominal)", c)
        check_range("bound_high_rel", self.bound_high_rel, 1.0, 10.0, context=c)


def nominal_axle_stiffness(vehicle: VehicleParams, tyre: TyreParams,
                           settings: StiffnessSettings = StiffnessSettings()) -> tuple[float, float]:
    """(2C_f, 2C_r) [N/rad] the estimator starts from and falls back to.

    The settings' explicit values, else the static-load stiffness of ``tyre`` with its
    scaling factors LMUY, LKYA reset to 1.
    """
    spec = dataclasses.replace(tyre, LMUY=1.0, LKYA=1.0)
    ff, fr = vehicle.static_axle_loads_n
    cf = settings.cf_nominal_nprad
    cr = settings.cr_nominal_nprad
    if cf is None:
        cf = axle_cornering_stiffness(spec, ff / 2, ff / 2)
    if cr is None:
        cr = axle_cornering_stiffness(spec, fr / 2, fr / 2)
    return float(cf), float(cr)


def _spec_tyre(tyre: TyreParams) -> TyreParams:
    """The tyre as specified: its road/condition scaling factors LMUY, LKYA reset to 1."""
    return dataclasses.replace(tyre, LMUY=1.0, LKYA=1.0)


def lateral_load_transfer(vehicle: VehicleParams) -> tuple[float, float]:
    """Steady-state lateral load transfer per wheel [N per m/s^2] of the front and rear axle.

    Textbook quasi-static split from the vehicle data: the sprung mass rolls by
    ``phi = m_s h_rc a_y / (K_f + K_r - m_s g h_rc)`` (``h_rc`` its CG above the roll axis),
    each axle carries ``K phi`` of the roll moment plus its share of the sprung mass at the
    roll-centre height and its unsprung mass at the wheel radius, over its track.
    """
    v = vehicle
    kf, kr = v.roll_stiffness_front_nmprad, v.roll_stiffness_rear_nmprad
    g = GRAVITY_MPS2
    phi = v.sprung_mass_kg * v.h_rc_m / max(kf + kr - v.sprung_mass_kg * g * v.h_rc_m, 1e-6)
    m_u = v.mass_kg - v.sprung_mass_kg
    out = []
    for k, share, track in ((kf, v.lr_m / v.wheelbase_m, v.track_front_m),
                            (kr, v.lf_m / v.wheelbase_m, v.track_rear_m)):
        out.append((k * phi + v.sprung_mass_kg * share * v.roll_center_height_m
                    + m_u * share * v.wheel_radius_m) / track)
    return out[0], out[1]


def stiffness_estimator_params(vehicle: VehicleParams, cf_nominal_nprad: float,
                               cr_nominal_nprad: float,
                               settings: StiffnessSettings = StiffnessSettings(),
                               tyre: TyreParams | None = None,
                               camera_noise_m: float = 0.0) -> np.ndarray:
    """Kernel parameter vector (layout ``SP_*``, then the spec tyre's coefficients).

    ``tyre`` (the plant's tyre type; its scaling factors are not used) gives the load
    dependence of the nominal stiffness (``settings.load_scheduled_nominal``); without it the
    nominal is constant. ``camera_noise_m`` (the camera's point noise std [m]) raises the
    std of the camera-derived ``v_y`` by ``sigma_vy_per_noise_1ps`` per metre and scales both
    regressions' variances (``noise_variance_1pm``).
    """
    st = settings
    load = st.load_scheduled_nominal and tyre is not None
    c = _spec_tyre(tyre).as_array() if load else np.zeros(0)
    p = np.zeros(SP_TYRE + c.size)
    p[SP_M] = vehicle.mass_kg
    p[SP_IZ] = vehicle.yaw_inertia_kgm2
    p[SP_LF] = vehicle.lf_m
    p[SP_LR] = vehicle.lr_m
    p[SP_CF0] = check_range("cf_nominal_nprad", cf_nominal_nprad, 1e3, 1e7, context="stiffness")
    p[SP_CR0] = check_range("cr_nominal_nprad", cr_nominal_nprad, 1e3, 1e7, context="stiffness")
    p[SP_TAU] = st.filter_tau_s
    p[SP_AYMIN] = st.ay_min_mps2
    p[SP_AYMAX] = st.ay_max_mps2
    p[SP_VMIN] = st.speed_min_mps
    p[SP_SIGMA] = st.sigma_model_rad
    p[SP_SIGMA_VY] = st.sigma_vy_mps + st.sigma_vy_per_noise_1ps * float(camera_noise_m)
    p[SP_VSCALE] = 1.0 + (st.noise_variance_1pm * float(camera_noise_m)) ** 2
    p[SP_P0] = st.initial_std_rel
    p[SP_Q] = st.random_walk_rel
    p[SP_LOW] = st.bound_low_rel
    p[SP_HIGH] = st.bound_high_rel
    p[SP_USE_VY] = 1.0 if st.use_lateral_velocity else 0.0
    p[SP_VY_KMAX] = st.vy_max_curvature_1pm
    p[SP_SIGMA_PSI] = st.sigma_heading_rad
    p[SP_RDREL] = st.steady_rate_1ps
    p[SP_TSTEADY] = st.steady_s
    p[SP_VY_RDREL] = -1.0 if st.vy_transient_rate_1ps is None else st.vy_transient_rate_1ps
    p[SP_AHEAD] = st.vy_ahead_ratio
    p[SP_VY_AYMIN] = st.vy_transient_ay_min_mps2
    p[SP_RHO] = st.prior_correlation
    if load:
        ff, fr = vehicle.static_axle_loads_n
        p[SP_LOAD] = 1.0
        p[SP_HCG] = vehicle.cg_height_m
        p[SP_FZF0], p[SP_FZR0] = ff, fr
        p[SP_LTF], p[SP_LTR] = lateral_load_transfer(vehicle)
        p[SP_TYRE:] = c
        # The nominal's ratio to the spec tyre at the static loads (1 unless set explicitly).
        p[SP_SCF] = p[SP_CF0] / (2.0 * cornering_stiffness_scalar(c, 0.5 * ff))
        p[SP_SCR] = p[SP_CR0] / (2.0 * cornering_stiffness_scalar(c, 0.5 * fr))
    return p


@numba.njit(cache=True)
def _reset_nominal(state: np.ndarray, params: np.ndarray) -> None:
    p0 = params[SP_P0] * params[SP_P0]
    state[SS_GF] = 1.0
    state[SS_GR] = 1.0
    state[SS_PFF] = p0
    state[SS_PFR] = params[SP_RHO] * p0
    state[SS_PRR] = p0


def stiffness_estimator_state(params: np.ndarray) -> np.ndarray:
    """Fresh kernel state at the nominal stiffness."""
    s = np.zeros(SS_SIZE)
    _reset_nominal(s, params)
    return s


@numba.njit(cache=True)
def nominal_at(params: np.ndarray, ax_mps2: float, ay_mps2: float, out: np.ndarray) -> None:
    """Nominal axle stiffness (2C_f, 2C_r) [N/rad] at the accelerations ``a_x``, ``a_y``.

    Constant without the load model; with it, the spec tyre's cornering stiffness at the
    quasi-static wheel loads (longitudinal transfer ``m h a_x / L``, lateral transfer
    ``SP_LTF``/``SP_LTR`` x ``a_y`` per wheel) times the nominal's ratio ``SP_SCF``/``SP_SCR``.
    """
    if params[SP_LOAD] < 0.5:
        out[0] = params[SP_CF0]
        out[1] = params[SP_CR0]
        return
    c = params[SP_TYRE:]
    dlong = params[SP_M] * params[SP_HCG] * ax_mps2 / (params[SP_LF] + params[SP_LR])
    zf = 0.5 * (params[SP_FZF0] - dlong)
    zr = 0.5 * (params[SP_FZR0] + dlong)
    df = params[SP_LTF] * abs(ay_mps2)
    dr = params[SP_LTR] * abs(ay_mps2)
    out[0] = params[SP_SCF] * (cornering_stiffness_scalar(c, max(zf - df, 0.0))
                               + cornering_stiffness_scalar(c, zf + df))
    out[1] = params[SP_SCR] * (cornering_stiffness_scalar(c, max(zr - dr, 0.0))
                               + cornering_stiffness_scalar(c, zr + dr))


@numba.njit(cache=True)
def _kf_update(state: np.ndarray, h0: float, h1: float, resid: float, var: float) -> None:
    """Scalar Kalman update of (g_f, g_r) with regressor (h0, h1) and innovation ``resid``."""
    pff = state[SS_PFF]
    pfr = state[SS_PFR]
    prr = state[SS_PRR]
    ph0 = pff * h0 + pfr * h1
    ph1 = pfr * h0 + prr * h1
    s = h0 * ph0 + h1 * ph1 + var
    k0 = ph0 / s
    k1 = ph1 / s
    state[SS_GF] += k0 * resid
    state[SS_GR] += k1 * resid
    state[SS_PFF] = pff - k0 * ph0
    state[SS_PFR] = pfr - k0 * ph1
    state[SS_PRR] = prr - k1 * ph1


@numba.njit(cache=True)
def stiffness_estimator_step(state: np.ndarray, params: np.ndarray, dt_s: float,
                             yaw_rate_radps: float, ay_mps2: float, ax_mps2: float,
                             steer_rad: float, speed_mps: float, de_y_mps: float,
                             e_psi_rad: float, lane_valid: float, kappa_mid_1pm: float,
                             kappa_far_1pm: float, out: np.ndarray) -> None:
    """One control step of the stiffness estimator (layouts in the module docstring)."""
    m = params[SP_M]
    iz = params[SP_IZ]
    lf = params[SP_LF]
    lr = params[SP_LR]
    wb = lf + lr
    vx = speed_mps if speed_mps > 0.1 else 0.1
    za = steer_rad - wb * yaw_rate_radps / vx
    vy = (de_y_mps - vx * math.sin(e_psi_rad)) / math.cos(e_psi_rad)
    zr = (lr * yaw_rate_radps - vy) / vx
    if not (math.isfinite(za) and math.isfinite(zr) and math.isfinite(ay_mps2)
            and math.isfinite(ax_mps2)):
        # A broken sensor sample: no filter update (the filters would carry the NaN).
        held = state[SS_INIT] > 0.5
        za = state[SS_ZA2] if held else 0.0
        zr = state[SS_ZR2] if held else 0.0
        ay_in = state[SS_AY2] if held else 0.0
        r_in = state[SS_R2] if held else 0.0
        ax_in = state[SS_AX2] if held else 0.0
        valid_in = False
    else:
        ay_in = ay_mps2
        ax_in = ax_mps2
        r_in = yaw_rate_radps
        valid_in = True
    a = dt_s / (params[SP_TAU] + dt_s)
    if state[SS_INIT] < 0.5:
        state[SS_R1] = r_in
        state[SS_R2] = r_in
        state[SS_AY1] = ay_in
        state[SS_AY2] = ay_in
        state[SS_ZA1] = za
        state[SS_ZA2] = za
        state[SS_ZR1] = zr
        state[SS_ZR2] = zr
        state[SS_AX1] = ax_in
        state[SS_AX2] = ax_in
        state[SS_INIT] = 1.0
    state[SS_R2P] = state[SS_R2]
    state[SS_AY2P] = state[SS_AY2]
    state[SS_ZA2P] = state[SS_ZA2]
    state[SS_ZR2P] = state[SS_ZR2]
    state[SS_AX2P] = state[SS_AX2]
    state[SS_R1] += a * (r_in - state[SS_R1])
    state[SS_R2] += a * (state[SS_R1] - state[SS_R2])
    state[SS_AY1] += a * (ay_in - state[SS_AY1])
    state[SS_AY2] += a * (state[SS_AY1] - state[SS_AY2])
    state[SS_ZA1] += a * (za - state[SS_ZA1])
    state[SS_ZA2] += a * (state[SS_ZA1] - state[SS_ZA2])
    state[SS_ZR1] += a * (zr - state[SS_ZR1])
    state[SS_ZR2] += a * (state[SS_ZR1] - state[SS_ZR2])
    state[SS_AX1] += a * (ax_in - state[SS_AX1])
    state[SS_AX2] += a * (state[SS_AX1] - state[SS_AX2])
    state[SS_STEPS] += 1.0

    # Prediction: random walk, covariance bounded by the prior.
    p0 = params[SP_P0] * params[SP_P0]
    q = params[SP_Q] * params[SP_Q] * dt_s
    state[SS_PFF] += q
    state[SS_PFR] += params[SP_RHO] * q
    state[SS_PRR] += q
    big = max(state[SS_PFF], state[SS_PRR]) / p0
    if big > 1.0:
        state[SS_PFF] /= big
        state[SS_PFR] /= big
        state[SS_PRR] /= big

    ayf = 0.5 * (state[SS_AY2] + state[SS_AY2P])
    rdot = (state[SS_R2] - state[SS_R2P]) / dt_s
    # Steady cornering: |r'| small for steady_s (transients carry unmodelled dynamics). r' is
    # low-passed over steady_s for this test so that gyro noise does not close the gate.
    if valid_in and state[SS_STEPS] > 2.0:
        state[SS_RDS] += dt_s / (params[SP_TSTEADY] + dt_s) * (rdot - state[SS_RDS])
    if valid_in and abs(state[SS_RDS]) <= params[SP_RDREL] * abs(state[SS_R2]):
        state[SS_STEADY] += dt_s
    else:
        state[SS_STEADY] = 0.0
    steady = state[SS_STEADY] >= params[SP_TSTEADY] - 0.5 * dt_s
    # Regression 2 also in a curve-entry transient (opt-in, SP_VY_RDREL >= 0): slow enough,
    # and the lane ahead keeps curving the same way (not a lane change, not a curve's end).
    vy_gate = False
    if (not steady and params[SP_VY_RDREL] >= 0.0 and math.isfinite(kappa_mid_1pm)
            and math.isfinite(kappa_far_1pm)):
        kp = state[SS_R2] / vx
        km, kf = abs(kappa_mid_1pm), abs(kappa_far_1pm)
        vy_gate = (abs(state[SS_RDS]) <= params[SP_VY_RDREL] * abs(state[SS_R2])
                   and kappa_mid_1pm * kp > 0.0 and kappa_far_1pm * kp > 0.0
                   and kf >= params[SP_AHEAD] * abs(kp)  # a curve ahead, not its end
                   and kf >= (1.0 - AHEAD_FALL_TOL) * km  # not turning back
                   and max(km, kf) <= params[SP_VY_KMAX]  # the camera's fit is unbiased
                   and abs(ayf) >= params[SP_VY_AYMIN])  # the slip error's share
    if (valid_in and state[SS_STEPS] > 2.0 and vx >= params[SP_VMIN]
            and (steady or vy_gate)
            and params[SP_AYMIN] <= abs(ayf) <= params[SP_AYMAX]):
        ff = (m * lr * ayf + iz * rdot) / wb
        fr = (m * lf * ayf - iz * rdot) / wb
        # Nominal compliance at the loads of the filtered accelerations (same lag as the rest).
        nominal_at(params, 0.5 * (state[SS_AX2] + state[SS_AX2P]), ayf, out)
        wf0 = 1.0 / out[0]
        wr0 = 1.0 / out[1]
        sig = params[SP_SIGMA]
        # Regression 1: alpha_f - alpha_r = F_f w_f - F_r w_r.
        h0 = ff * wf0
        h1 = -fr * wr0
        y1 = 0.5 * (state[SS_ZA2] + state[SS_ZA2P])
        vs = params[SP_VSCALE]
        updated = steady
        if steady:
            _kf_update(state, h0, h1, y1 - h0 * state[SS_GF] - h1 * state[SS_GR],
                       vs * sig * sig)
        if (params[SP_USE_VY] > 0.5 and lane_valid > 0.5
                and abs(state[SS_R2]) <= params[SP_VY_KMAX] * vx):
            updated = True
            # Regression 2: alpha_r = F_r w_r with the camera-derived lateral velocity.
            h1 = fr * wr0
            y2 = 0.5 * (state[SS_ZR2] + state[SS_ZR2P])
            sv = params[SP_SIGMA_VY] / vx
            sp = params[SP_SIGMA_PSI]
            _kf_update(state, 0.0, h1, y2 - h1 * state[SS_GR],
                       vs * (sig * sig + sv * sv + sp * sp))
        if updated:
            state[SS_UPDATES] += 1.0
    # Fallback and bounds (g is a compliance ratio: stiffness = nominal / g).
    ok = (math.isfinite(state[SS_GF]) and math.isfinite(state[SS_GR])
          and math.isfinite(state[SS_PFF]) and math.isfinite(state[SS_PFR])
          and math.isfinite(state[SS_PRR]) and state[SS_PFF] > 0.0 and state[SS_PRR] > 0.0)
    if not ok:
        _reset_nominal(state, params)
        state[SS_FALLBACKS] += 1.0
    g_lo = 1.0 / params[SP_HIGH]
    g_hi = 1.0 / params[SP_LOW]
    hit = False
    for i in (SS_GF, SS_GR):
        if state[i] < g_lo:
            state[i] = g_lo
            hit = True
        elif state[i] > g_hi:
            state[i] = g_hi
            hit = True
    if hit:
        state[SS_BOUND_HITS] += 1.0
    # The estimate at the current loads (first filter stage: the loads follow a_x, a_y with
    # the pitch and roll lag).
    nominal_at(params, state[SS_AX1], state[SS_AY1], out)
    out[0] = out[0] / state[SS_GF]
    out[1] = out[1] / state[SS_GR]


class StiffnessEstimator:
    """Thin Python wrapper of :func:`stiffness_estimator_step` (one per run).

    Parameters
    ----------
    vehicle : the vehicle (mass, yaw inertia, axle distances).
    cf_nominal_nprad, cr_nominal_nprad : nominal axle stiffness [N/rad]
        (see :func:`nominal_axle_stiffness`).
    settings : StiffnessSettings.
    tyre : the tyre type (for the load-scheduled nominal; None: constant nominal).
    camera_noise_m : the camera's point noise std [m].
    """

    def __init__(self, vehicle: VehicleParams, cf_nominal_nprad: float, cr_nominal_nprad: float,
                 settings: StiffnessSettings = StiffnessSettings(),
                 tyre: TyreParams | None = None, camera_noise_m: float = 0.0) -> None:
        self.settings = settings
        self.params = stiffness_estimator_params(vehicle, cf_nominal_nprad, cr_nominal_nprad,
                                                 settings, tyre, camera_noise_m)
        self.reset()

    def reset(self) -> None:
        self.state = stiffness_estimator_state(self.params)
        self._out = np.array([self.params[SP_CF0], self.params[SP_CR0]])

    def update(self, dt_s: float, yaw_rate_radps: float, ay_mps2: float, steer_rad: float,
               speed_mps: float, de_y_mps: float = 0.0, e_psi_rad: float = 0.0,
               lane_valid: bool = False, ax_mps2: float = 0.0,
               kappa_mid_1pm: float = math.nan,
               kappa_far_1pm: float = math.nan) -> tuple[float, float]:
        """Advance one step; returns the estimate (2C_f, 2C_r) [N/rad] at the current loads."""
        stiffness_estimator_step(self.state, self.params, float(dt_s), float(yaw_rate_radps),
                                 float(ay_mps2), float(ax_mps2), float(steer_rad),
                                 float(speed_mps),
                                 float(de_y_mps), float(e_psi_rad), 1.0 if lane_valid else 0.0,
                                 float(kappa_mid_1pm), float(kappa_far_1pm), self._out)
        return float(self._out[0]), float(self._out[1])

    @property
    def estimate_nprad(self) -> tuple[float, float]:
        return float(self._out[0]), float(self._out[1])

    @property
    def updates(self) -> int:
        return int(self.state[SS_UPDATES])

    @property
    def fallbacks(self) -> int:
        return int(self.state[SS_FALLBACKS])

    @property
    def bound_hits(self) -> int:
        return int(self.state[SS_BOUND_HITS])
