"""The closed loop: plant + lane camera + IMU + estimators + lateral and speed controllers.

Composed do-mpc style from separate objects; :func:`simulate` wires them for one run on one road
and returns THE result type of lpvlane, :class:`lpvlane.plant.SimResult`, with the plant readout
plus the true lane errors, estimates, commands, scheduling vector and counters.

This Python loop is the reference ("oracle") of the compiled loop in :mod:`lpvlane.sim.compiled`;
the estimator and feed-forward math lives in numba kernels both loops call
(:mod:`lpvlane.control.estimator`, :mod:`lpvlane.control.stiffness`,
:mod:`lpvlane.control.feedforward`).

One control step
----------------
1. lane camera frame (delayed by the camera's TRUE latency), IMU yaw rate;
2. lane-state estimate, with latency compensation for the ASSUMED latency;
3. axle-stiffness estimate from yaw rate, a_y, a_x, measured road-wheel angle, V_x and the lane
   estimate (always run, so every run reports its estimation error);
4. scheduling vector ``theta = [V_x, 2C_f, 2C_f/V_x, 2C_r, 2C_r/V_x]`` from the estimate
   (``scheduling = "estimated"``) or from the plant's true axle stiffness (``"true"``, with
   the optional ``stiffness_noise_rel``);
5. steering ``delta = K(theta) (x - x_ref) + delta_ss`` with the curvature feed-forward's
   reference (``x_ref = 0``, ``delta_ss = 0`` when ``feedforward`` is off; ``x_ref`` per
   ``feedforward_tuning.reference``, see :mod:`lpvlane.control.feedforward`), clipped;
6. speed command; stops: road end, ``lane_bound_m`` (stop reason ``lane_bound``), duration;
   no new camera frame for ``camera_timeout_s`` is an error.

Log columns (:data:`LOG_COLUMNS`): ``theta1..theta5`` are the plant's TRUE scheduling vector
(noise-free; data collection reads them); the controller's are ``cf_sched_nprad``,
``cr_sched_nprad`` (with ``vx_mps``); ``cf_est_nprad``, ``cr_est_nprad`` the estimator's output;
``steer_ff_rad`` the feed-forward part ``delta_ss - K x_ref`` of the command and
``kappa_ff_1pm`` the previewed camera curvature it used.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lpvlane.control.estimator import LS_INIT, EstimatorSettings, LaneStateEstimator
from lpvlane.control.feedforward import (REF_SCHEDULED, CurvatureFeedforward,
                                         FeedforwardSettings, curvature_at, resolve_reference,
                                         scheduled_lead)
from lpvlane.control.lateral import ScheduledStateFeedback, controller_model
from lpvlane.control.yaw_observer import (yaw_observer_correction, yaw_observer_params,
                                          yaw_observer_propagate, yaw_observer_state)
from lpvlane.control.speed import SpeedPD, SpeedPDSettings, SpeedPlanSettings, SpeedProfile, plan_speed
from lpvlane.control.stiffness import (AHEAD_SHARES, StiffnessEstimator, StiffnessSettings,
                                      nominal_axle_stiffness)
from lpvlane.errors import LpvlaneError, ParameterError, SimulationError
from lpvlane.plant import PlantSettings, SimResult, VehiclePlant
from lpvlane.road.camera import CameraSettings, Imu, ImuSettings, LaneCamera
from lpvlane.road.geometry import Road
from lpvlane.validation import check_choice, check_range
from lpvlane.vehicle.lateral import lane_keeping_lpv
from lpvlane.vehicle.params import VehicleParams
from lpvlane.vehicle.tyre import TyreParams


@dataclass(frozen=True)
class ClosedLoopSettings:
    """Settings of one closed-loop run (all rates in Hz, times in s).

    Attributes
    ----------
    control_rate_hz : lateral and speed controller rate, [10, 1000]. Default 100 Hz.
    camera : lane camera (rate default 20 Hz, latency, noise, look-ahead).
    imu : yaw-rate gyro noise and bias.
    estimator : alpha-beta gains of the lane-state estimator.
    use_true_state : feed the controller the exact error state instead of the estimate.
    scheduling : ``"estimated"`` (default; axle stiffness from :mod:`lpvlane.control.stiffness`)
        or ``"true"`` (the plant's own axle stiffness, as the paper took it from CarSim).
    stiffness : tuning of the stiffness estimator.
    stiffness_noise_rel : relative std of the noise on the true axle stiffness, [0, 0.5]
        (``scheduling = "true"`` only).
    feedforward : curvature feed-forward from the camera (default on; the paper's reproduction
        turns it off).
    feedforward_tuning : preview of the feed-forward curvature and the reference of the
        feedback (``steady`` / ``current`` / ``inverse``, :mod:`lpvlane.control.feedforward`).
    yaw_observer : ``"design"`` (default: run the controller's own yaw-rate disturbance
        observer, controller.json ``yaw_observer``, if it has one;
        :mod:`lpvlane.control.yaw_observer`) or ``"off"``.
    latency_compensation : propagate delayed camera frames to the current time (default on; it
        acts only when the assumed latency is > 0).
    assumed_latency_s : latency the estimator assumes [s], [0, 1], or None for the camera's
        true ``latency_s``.
    lane_bound_m : stop the run (stop reason ``lane_bound``) when the CG is farther than this
        from the lane centre [m], (0, 100]; default 5 m (off the road).
    camera_timeout_s : no new camera frame for longer than this [s] is an error, (0, 60];
        the first frame is due at the camera latency.
    speed_control : follow the roll-limited profile (True) or hold ``cruise_speed_mps``.
    speed_plan : settings of the roll-limited profile (its cruise speed is the cap).
    speed_pd : PD speed controller.
    plant : plant integration settings.
    initial_offset_m : initial lateral offset of the CG from the lane centre [m], [-1.5, 1.5].
    lane_width_m : lane width [m], [2.5, 5], or None for the road's own lane width; a wheel
        outside the lane counts as leaving it.
    max_duration_s : safety stop [s], (0, 3600].
    end_margin_m : stop this far before the road end [m] (the camera needs road ahead), [0, 200].
    seed : seed for the stiffness noise.
    """

    control_rate_hz: float = 100.0
    camera: CameraSettings = field(default_factory=CameraSettings)
    imu: ImuSettings = field(default_factory=ImuSettings)
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    use_true_state: bool = False
    scheduling: str = "estimated"
    stiffness: StiffnessSettings = field(default_factory=StiffnessSettings)
    stiffness_noise_rel: float = 0.0
    feedforward: bool = True
    feedforward_tuning: FeedforwardSettings = field(default_factory=FeedforwardSettings)
    yaw_observer: str = "design"
    latency_compensation: bool = True
    assumed_latency_s: float | None = None
    lane_bound_m: float = 5.0
    camera_timeout_s: float = 1.0
    speed_control: bool = True
    speed_plan: SpeedPlanSettings = field(default_factory=SpeedPlanSettings)
    speed_pd: SpeedPDSettings = field(default_factory=SpeedPDSettings)
    plant: PlantSettings = field(default_factory=PlantSettings)
    initial_offset_m: float = 0.0
    lane_width_m: float | None = None
    max_duration_s: float = 900.0
    end_margin_m: float = 45.0
    seed: int = 0

    def __post_init__(self) -> None:
        c = "ClosedLoopSettings"
        check_range("control_rate_hz", self.control_rate_hz, 10.0, 1000.0, context=c)
        check_range("stiffness_noise_rel", self.stiffness_noise_rel, 0.0, 0.5, context=c)
        check_range("initial_offset_m", self.initial_offset_m, -1.5, 1.5, context=c)
        if self.lane_width_m is not None:
            check_range("lane_width_m", self.lane_width_m, 2.5, 5.0, context=c)
        check_range("max_duration_s", self.max_duration_s, 0.0, 3600.0, low_open=True, context=c)
        check_range("end_margin_m", self.end_margin_m, 0.0, 200.0, context=c)
        check_choice("scheduling", self.scheduling, SCHEDULING_MODES, context=c)
        check_choice("yaw_observer", self.yaw_observer, ("design", "off"), context=c)
        for nm in ("use_true_state", "feedforward", "latency_compensation", "speed_control"):
            if not isinstance(getattr(self, nm), bool):
                raise ParameterError(nm, getattr(self, nm), "true or false", c)
        if self.assumed_latency_s is not None:
            check_range("assumed_latency_s", self.assumed_latency_s, 0.0, 1.0, context=c)
        check_range("lane_bound_m", self.lane_bound_m, 0.0, 100.0, low_open=True, context=c)
        check_range("camera_timeout_s", self.camera_timeout_s, 0.0, 60.0, low_open=True,
                    context=c)
        if 1.0 / self.camera.rate_hz > self.camera_timeout_s:
            raise ParameterError("camera.rate_hz", self.camera.rate_hz,
                                 f">= {1.0 / self.camera_timeout_s:g} Hz (one frame at least "
                                 f"every camera_timeout_s = {self.camera_timeout_s:g} s)", c)
        ratio = 1.0 / (self.control_rate_hz * self.plant.dt_s)
        if abs(ratio - round(ratio)) > 1e-6:
            raise ParameterError("control_rate_hz", self.control_rate_hz,
                                 f"a divisor of the plant rate {1.0 / self.plant.dt_s:g} Hz", c)


#: Allowed values of ``ClosedLoopSettings.scheduling``.
SCHEDULING_MODES: tuple[str, ...] = ("estimated", "true")
#: Allowed values of ``simulate(..., engine=)``.
ENGINES: tuple[str, ...] = ("auto", "compiled", "python")

_SCALARS = ("t_s", "x_m", "y_m", "psi_rad", "vx_mps", "vy_mps", "yaw_rate_radps", "ax_mps2",
            "ay_mps2", "roll_rad", "roll_rate_radps", "steer_rad", "steer_rate_radps",
            "cf_axle_nprad", "cr_axle_nprad")
_WHEELS = ("fl", "fr", "rl", "rr")


_WHEEL_COLUMNS = tuple(f"{q}_{w}{u}" for w in _WHEELS
                       for q, u in (("fz", "_n"), ("alpha", "_rad"), ("kappa", "")))
#: Columns of every closed-loop result, in order (plant readout first, then loop signals).
LOG_COLUMNS: tuple[str, ...] = _SCALARS + _WHEEL_COLUMNS + (
    "s_m", "e_y_m", "e_psi_rad", "e_yL_m", "e_psiL_rad", "kappa_road_1pm", "e_yL_est_m",
    "de_y_est_mps", "e_psi_est_rad", "de_y_mps", "steer_cmd_rad", "fx_cmd_n", "speed_des_mps",
    "theta1", "theta2", "theta3", "theta4", "theta5", "xi_min", "cf_sched_nprad",
    "cr_sched_nprad", "cf_est_nprad", "cr_est_nprad", "steer_ff_rad", "kappa_ff_1pm")


def _readout_values(ro) -> list[float]:
    """Values of a plant Readout in LOG_COLUMNS order (wheels FL, FR, RL, RR)."""
    vals = [float(getattr(ro, n)) for n in _SCALARS]
    for i in range(4):
        vals += [float(ro.fz_n[i]), float(ro.alpha_rad[i]), float(ro.kappa[i])]
    return vals


def _lookahead_truth(road, x: float, y: float, psi: float, lookahead_m: float,
                     s_hint: float) -> tuple[float, float]:
    """Exact e_yL and e_psiL of the look-ahead point (for logs and the ideal-state option)."""
    px, py = x + lookahead_m * math.cos(psi), y + lookahead_m * math.sin(psi)
    pr = road.project_fast(px, py, psi, s_hint + lookahead_m)
    return pr.lateral_m, pr.heading_error_rad


def yaw_observer_of(lateral, settings: "ClosedLoopSettings"):
    """``(state, params)`` of the controller's own yaw-rate observer for this run, or None
    (no observer in its controller.json, or ``settings.yaw_observer = "off"``). Both loops.
    Its model is the controller's design vehicle (the entry's ``model``), not the plant."""
    entry = getattr(lateral, "yaw_observer", None)
    if entry is None or settings.yaw_observer == "off":
        return None
    return yaw_observer_state(), yaw_observer_params(entry)


def simulate(
    vehicle: VehicleParams,
    tyre: TyreParams,
    road: Road,
    lateral: ScheduledStateFeedback,
    settings: ClosedLoopSettings = ClosedLoopSettings(),
    *,
    cruise_speed_mps: float | None = None,
    cruise_profile: Callable[[np.ndarray], np.ndarray] | None = None,
    name: str = "run",
    log_every: int = 1,
    engine: str = "auto",
) -> SimResult:
    """Run one closed loop on ``road`` from its start until ``end_margin_m`` before its end.

    Parameters
    ----------
    vehicle, tyre : the plant's parameters.
    road : lpvlane.road Road.
    lateral : online lateral controller (see :mod:`lpvlane.control.lateral`).
    settings : ClosedLoopSettings.
    cruise_speed_mps : cruise speed (default: ``settings.speed_plan.cruise_speed_mps``).
    cruise_profile : optional function s -> cruise cap [m/s] (data collection).
    name : run name stored in the result's meta.
    log_every : log one control step in this many.
    engine : ``"auto"`` (the compiled loop of :mod:`lpvlane.sim.compiled` when it supports the
        configuration, else this Python loop, with the reason in ``meta["engine_note"]``),
        ``"compiled"`` (an unsupported configuration is an error) or ``"python"`` (this loop,
        the reference the compiled one is tested against).

    Raises
    ------
    SimulationError
        When the plant stops (non-finite input, speed below minimum, divergence), the car
        leaves the road's projection window or no camera frame arrives for
        ``camera_timeout_s``; ``exc.result`` holds the log up to that point.
    """
    check_choice("engine", engine, ENGINES, context="simulate")
    settings = resolve_reference(settings, lateral)  # "design": the controller's own reference
    engine_note = None
    if engine != "python":
        from lpvlane.sim.compiled import simulate_compiled, unsupported_reason

        engine_note = unsupported_reason(road, lateral, settings)
        if engine_note is None:
            return simulate_compiled(vehicle, tyre, road, lateral, settings,
                                     cruise_speed_mps=cruise_speed_mps,
                                     cruise_profile=cruise_profile, name=name,
                                     log_every=log_every)
        if engine == "compiled":
            raise ParameterError("engine", engine, f"a supported configuration ({engine_note})",
                                 "simulate")
    st = settings
    cruise = cruise_speed_mps if cruise_speed_mps is not None else st.speed_plan.cruise_speed_mps
    plan_st = dataclasses.replace(st.speed_plan, cruise_speed_mps=cruise)
    profile: SpeedProfile = plan_speed(road, vehicle, plan_st, cruise_mps=cruise_profile)
    v0 = profile.speed_mps[0] if st.speed_control else cruise

    dt = 1.0 / st.control_rate_hz
    lk = vehicle.lookahead_m
    cam_st = dataclasses.replace(st.camera, lookahead_m=lk)
    camera = LaneCamera(cam_st, road)
    imu = Imu(st.imu)
    tau_a = assumed_latency_s(st)
    est = LaneStateEstimator(lk, st.estimator, latency_s=tau_a, dt_s=dt)
    # The controller's own models are the DESIGN vehicle's, not the simulated plant's.
    mveh, mtyre = controller_model(lateral, vehicle, tyre)
    cf_nom, cr_nom = nominal_axle_stiffness(mveh, mtyre, st.stiffness)
    stiff = StiffnessEstimator(mveh, cf_nom, cr_nom, st.stiffness, mtyre, cam_st.noise_std_m)
    ff = (CurvatureFeedforward(lane_keeping_lpv(mveh), lk, st.feedforward_tuning, tau_a,
                               cam_st.noise_std_m, mveh.steer_time_constant_s)
          if st.feedforward else None)
    steer_limit = float(lateral.steer_limit_rad)
    gains = np.asarray(lateral.scheduler.gains, float).reshape(-1, 4)
    yo = yaw_observer_of(lateral, st)
    ff_saturations = 0
    x_ss = np.zeros(4)
    d_ss = 0.0
    kappa_ff = 0.0
    estimated = st.scheduling == "estimated"
    t_frame = st.camera.latency_s  # the first frame is due then
    last_frame_time = math.nan
    pd = SpeedPD(vehicle, st.speed_pd)
    lateral.reset()
    rng = np.random.default_rng(st.seed)

    # The loop logs its own rows (with the lane errors); the plant's log would duplicate them.
    plant = VehiclePlant(vehicle, tyre, dataclasses.replace(st.plant, log=False))
    x0, y0 = road.position(0.0)
    h0 = float(road.heading(0.0))
    # Start on the lane normal at the requested offset, aligned with the lane.
    ro = plant.reset(x_m=float(x0) - st.initial_offset_m * math.sin(h0),
                y_m=float(y0) + st.initial_offset_m * math.cos(h0), psi_rad=h0, speed_mps=float(v0))

    rows: list[list[float]] = []
    s_hint = 0.0
    s_end = road.length_m - st.end_margin_m
    wall0 = time.perf_counter()
    n_steps = int(st.max_duration_s / dt)
    lane_width = st.lane_width_m or float(getattr(road, "lane_width_m", 3.5))
    half_free = 0.5 * (lane_width - vehicle.width_m)
    stop_reason = "max_duration"
    refx = vehicle.reference_point_x_m
    transient_vy = st.stiffness.vy_transient_rate_1ps is not None
    r_prev = math.nan  # no previous yaw rate: r' = 0 on the first step
    try:
        for k in range(n_steps):
            t = k * dt
            # Sensors and lane errors at the body reference point, refx ahead of the CG
            # (VehicleParams.reference_point_x_m; 0 unless a payload moved the CG).
            px = ro.x_m + refx * math.cos(ro.psi_rad)
            py = ro.y_m + refx * math.sin(ro.psi_rad)
            vy_ref = ro.vy_mps + refx * ro.yaw_rate_radps
            rdot = (ro.yaw_rate_radps - r_prev) / dt if math.isfinite(r_prev) else 0.0
            ay_m = ro.ay_mps2 + refx * rdot
            pr = road.project_fast(px, py, ro.psi_rad, s_hint)
            s_hint = pr.s_m
            if pr.s_m >= s_end:
                stop_reason = "road_end"
                break
            if abs(pr.lateral_m) > st.lane_bound_m:
                stop_reason = "lane_bound"
                break
            e_yl_true, e_psil_true = _lookahead_truth(road, px, py, ro.psi_rad, lk, pr.s_m)
            frame = camera.measure(t, (px, py, ro.psi_rad), s_hint_m=pr.s_m)
            if frame.valid and frame.time_s != last_frame_time:
                last_frame_time = frame.time_s
                t_frame = t
            elif t - t_frame > st.camera_timeout_s:
                raise SimulationError(
                    f"no camera frame for {t - t_frame:.3g} s (camera_timeout_s = "
                    f"{st.camera_timeout_s:g} s; camera rate_hz = {st.camera.rate_hz:g}, "
                    f"latency_s = {st.camera.latency_s:g})", t)
            r_meas = imu.measure(ro.yaw_rate_radps)
            vx = ro.vx_mps  # > min_speed_mps > 0, guaranteed by the plant
            x_hat = est.update(t, dt, frame, r_meas, vx, ay_m)
            de_y_true = vy_ref * math.cos(pr.heading_error_rad) + ro.vx_mps * math.sin(pr.heading_error_rad)
            x_true = np.array([e_yl_true, de_y_true, pr.heading_error_rad, ro.yaw_rate_radps])
            x_ctrl = x_true if st.use_true_state else x_hat

            # The lane's curvature at two points of the camera's view, for the estimator's
            # transient update (NaN without a frame or with vy_transient_rate_1ps = None).
            kappa_mid = kappa_far = math.nan
            if transient_vy and frame is not None and frame.valid:
                c = frame.coefficients
                kappa_mid, kappa_far = (
                    float(curvature_at(float(c[0]), float(c[1]), float(c[2]), float(c[3]),
                                       a * st.camera.detection_range_m))
                    for a in AHEAD_SHARES)
            cf_est, cr_est = stiff.update(dt, r_meas, ay_m, ro.steer_rad, vx,
                                          float(x_hat[1]), float(x_hat[2]),
                                          est.state[LS_INIT] > 0.5, ro.ax_mps2, kappa_mid,
                                          kappa_far)
            cf_true, cr_true = ro.cf_axle_nprad, ro.cr_axle_nprad
            if estimated:
                cf, cr = cf_est, cr_est
            else:
                cf, cr = cf_true, cr_true
                if st.stiffness_noise_rel > 0.0:
                    cf *= 1.0 + st.stiffness_noise_rel * rng.standard_normal()
                    cr *= 1.0 + st.stiffness_noise_rel * rng.standard_normal()
            theta = np.array([vx, cf, cf / vx, cr, cr / vx])
            xi = lateral.schedule(theta)
            gk = gains
            if ff is not None:
                kappa_ff = ff.preview_curvature(frame, vx, dt)
                gk = lateral.blended_gains(lateral.blend_weight(vx, kappa_ff))
                lead = None
                if ff.settings.reference_mode == REF_SCHEDULED and frame is not None \
                        and frame.valid:
                    lead = scheduled_lead(ff.coef, theta, xi, gk, lk,
                                          ff.settings.preview_s, ff.settings.reference_lead())
                kappa_now, dkappa_now = ff.current_curvature(frame, vx, dt, lead)
                x_ss, d_ss = ff.reference(theta, kappa_ff, kappa_now, dkappa_now)
            steer = lateral.steer(x_ctrl - x_ss, theta, xi=xi, gains=gk)
            if yo is not None:
                steer += yaw_observer_correction(yo[0], yo[1], theta, float(x_ctrl[3]), dt)
            if ff is not None:
                steer_fb = steer
                steer = steer_fb + d_ss
                if abs(steer) > steer_limit:
                    ff_saturations += 1
                    steer = math.copysign(steer_limit, steer)
                steer_ff = d_ss - float(lateral.last_xi @ gk @ x_ss)
            else:
                steer_ff = 0.0
            if yo is not None:
                yaw_observer_propagate(yo[0], yo[1], theta, steer, dt)

            if st.speed_control:
                v_des, a_des = profile.at(pr.s_m)
            else:
                v_des, a_des = cruise, 0.0
            fx = pd.command(ro.vx_mps, v_des, a_des, dt)

            if k % log_every == 0:
                xi = lateral.last_xi
                rows.append(_readout_values(ro) + [
                    pr.s_m, pr.lateral_m, pr.heading_error_rad, e_yl_true, e_psil_true,
                    pr.curvature, float(x_hat[0]), float(x_hat[1]), float(x_hat[2]), de_y_true,
                    steer, fx, v_des, vx, cf_true, cf_true / vx, cr_true, cr_true / vx,
                    float(np.min(xi)) if xi is not None else 1.0, cf, cr, cf_est, cr_est,
                    steer_ff, kappa_ff])
            r_prev = ro.yaw_rate_radps
            ro = plant.step(steer, fx, dt)
    except LpvlaneError as exc:  # the plant's SimulationError, or a controller/sensor error
        t_fail = exc.time_s if isinstance(exc, SimulationError) else k * dt
        extra = _estimation_meta(st, stiff, ff.singular if ff is not None else 0, ff_saturations,
                                 tau_a, cf_nom, cr_nom, engine_note)
        result = _finish(rows, name, lateral, st, "error: " + str(exc), wall0, half_free, extra)
        raise SimulationError(f"run '{name}' stopped: {exc}", t_fail, result) from exc
    extra = _estimation_meta(st, stiff, ff.singular if ff is not None else 0, ff_saturations,
                             tau_a, cf_nom, cr_nom, engine_note)
    return _finish(rows, name, lateral, st, stop_reason, wall0, half_free, extra)


def assumed_latency_s(st: ClosedLoopSettings) -> float:
    """Latency the lane estimator compensates [s]: 0 without compensation, else the assumed
    latency (default: the camera's true latency)."""
    if not st.latency_compensation:
        return 0.0
    return float(st.camera.latency_s if st.assumed_latency_s is None else st.assumed_latency_s)


def _estimation_meta(st, stiff, ff_singular, ff_saturations, tau_a, cf_nom, cr_nom,
                     engine_note) -> dict:
    """Meta entries of the estimators and the feed-forward (the same in both loops)."""
    note = {"engine_note": engine_note} if engine_note else {}
    return {
        "scheduling": st.scheduling,
        "feedforward": st.feedforward,
        "assumed_latency_s": tau_a,
        "camera_latency_s": st.camera.latency_s,
        "stiffness_nominal_nprad": [cf_nom, cr_nom],
        "stiffness_updates": stiff.updates,
        "stiffness_fallbacks": stiff.fallbacks,
        "stiffness_bound_hits": stiff.bound_hits,
        "feedforward_singular": int(ff_singular),
        "steer_ff_saturations": int(ff_saturations),
        **note,
    }


def run_meta(name, lateral, st, stop_reason, wall0, half_free, extra, engine) -> dict:
    """The meta dict of a closed-loop result (one definition for the Python and compiled loops)."""
    return {
        "name": name,
        "design": lateral.design,
        "stop_reason": stop_reason,
        "wall_s": time.perf_counter() - wall0,
        "samples_outside_polytope": lateral.stats.samples_outside_polytope,
        "steer_saturations": lateral.stats.steer_saturations,
        "control_steps": lateral.stats.steps,
        "speed_control": st.speed_control,
        "lane_free_half_width_m": half_free,
        "controller_model": getattr(lateral, "model_source", "simulated vehicle"),
        **extra,
        "engine": engine,
    }


def _finish(rows, name, lateral, st, stop_reason, wall0, half_free, extra) -> SimResult:
    data = np.asarray(rows, float).reshape(len(rows), len(LOG_COLUMNS))
    cols = {k: data[:, i].copy() for i, k in enumerate(LOG_COLUMNS)}
    return SimResult(cols, run_meta(name, lateral, st, stop_reason, wall0, half_free, extra,
                                    "python"))
