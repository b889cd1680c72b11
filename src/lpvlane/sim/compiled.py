"""Compiled closed loop: Python sets up arrays, one numba kernel runs the whole loop.

:func:`simulate_compiled` gives the same :class:`~lpvlane.plant.SimResult` (columns
``LOG_COLUMNS``, the same meta keys) as the Python loop :func:`lpvlane.sim.closed_loop.simulate`
with ``engine="python"``, which is its test oracle; the kernel is
:func:`lpvlane.sim._loop_kernel.run_loop`. Noise is drawn in Python from the same generators as
the sensors of :mod:`lpvlane.road.camera` (camera frames on demand, IMU and stiffness noise for
every step up front), so results agree to rounding (``docs/loop.md``).

:func:`unsupported_reason` names what the kernel cannot run (a scheduler without a compiled
form, a road that is not a :class:`~lpvlane.road.Road`); ``simulate`` then uses the Python loop
and records why in ``meta["engine_note"]``.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from lpvlane.control.estimator import LaneStateEstimator
from lpvlane.control.feedforward import model_steer_lag_s, pack_lpv, resolve_reference
from lpvlane.control.stiffness import StiffnessEstimator, nominal_axle_stiffness
from lpvlane.control.lateral import FixedGainScheduler, ScheduledStateFeedback, controller_model
from lpvlane.control.speed import SpeedPD, plan_speed
from lpvlane.errors import ParameterError, SchedulingError, SimulationError
from lpvlane.lpv.membership import Membership
from lpvlane.plant import SimResult, VehiclePlant
from lpvlane.road.camera import frame_noise, point_offsets
from lpvlane.road.geometry import Road
from lpvlane.sim import _loop_kernel as LK
from lpvlane.vehicle.lateral import lane_keeping_lpv

__all__ = ["loop_kernel_cached", "simulate_compiled", "unsupported_reason"]


def loop_kernel_cached() -> bool:
    """Whether numba's on-disk cache holds a current compiled ``run_loop`` (source stamps,
    including :mod:`lpvlane.plant._numba_cache`'s, match), without loading or compiling it.

    False on a first run (empty ``NUMBA_CACHE_DIR``, or a kernel module edited since); then the
    first simulation of each process compiles the loop (~25 s CPU). Uses numba's cache index
    (``FunctionCache._cache_file``, numba 0.68); True when that is not available, i.e. callers
    then behave as with a filled cache.
    """
    try:
        return bool(LK.run_loop._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - another numba version: assume filled
        return True


#: The ``run_loop`` callees :func:`warm_loop_callees` compiles, by part: ``"side"`` (a worker
#: beside the first collection road: projection, camera frame, lane-state estimator,
#: feed-forward) and ``"main"`` (the parent process meanwhile: stiffness estimator and the
#: simplex/box membership kernels, which ``run_loop`` reaches first after the estimator, then
#: the plant integrator once the first road's process has put the plant's ``rhs`` into the
#: cache).
WARM_PARTS: tuple[str, ...] = ("side", "main")


def warm_signatures(road: Road, part: str = "side") -> list[tuple]:
    """``(dispatcher, argument types)`` of the ``run_loop`` callees of ``part``, as
    ``sim/_loop_kernel.py`` calls them (see :func:`warm_loop_callees`; a test checks
    every arity against the kernel's own signature)."""
    import numba
    from numba import types

    from lpvlane.control.estimator import lane_estimator_fuse
    from lpvlane.control.feedforward import feedforward_command
    from lpvlane.control.lateral import blend_gains, blend_weight
    from lpvlane.control.stiffness import stiffness_estimator_step
    from lpvlane.control.yaw_observer import yaw_observer_correction, yaw_observer_propagate
    from lpvlane.lpv.membership import _box_kernel, _simplex_kernel
    from lpvlane.plant import kernel as PK
    from lpvlane.road import _kernel as RK
    from lpvlane.validation import check_choice

    check_choice("part", part, WARM_PARTS, context="warm_signatures")
    f8, i8, a1, a2 = types.float64, types.int64, types.float64[::1], types.float64[:, ::1]
    geo = numba.typeof(road.kernel_data())
    todo = {"side": ((RK.project_hint, (geo,) + (f8,) * 5),
                     (RK.camera_frame, (geo,) + (f8,) * 4 + (a1, a1, types.boolean)
                      + (f8,) * 3 + (a1,)),
                     (lane_estimator_fuse, (a1, a2, a1) + (f8,) * 15 + (a1,)),
                     (feedforward_command, (a1, a1) + (f8,) * 5 + (i8, a1))),
            "main": ((stiffness_estimator_step, (a1, a1) + (f8,) * 11 + (a1,)),
                     (_simplex_kernel, (a2, types.float64[:, :, ::1], a2, a1, f8, a1)),
                     (_box_kernel, (a1, a1, types.int64[:, ::1], a1, f8, a1)),
                     (blend_weight, (f8,) * 4), (blend_gains, (a2, a2, f8, a2)),
                     (yaw_observer_correction, (a1, a1, a1, f8, f8)),
                     (yaw_observer_propagate, (a1, a1, a1, f8, f8)),
                     (PK.integrate, (a1, f8, f8, i8, f8, i8, a1, a1, a2, a1)))}[part]
    return list(todo)


def warm_loop_callees(road: Road, part: str = "side", wait_s: float = 60.0) -> list[str]:
    """Compile (into numba's cache) kernels ``run_loop`` calls, with the argument types it
    calls them with (``part``: see :data:`WARM_PARTS`; ~9-11 s CPU for ``"side"``, ~3-4 s for
    ``"main"`` of the ~25 s a first ``run_loop`` compile takes; ``"main"`` waits up to
    ``wait_s`` for the plant's ``rhs`` in the cache before the integrator).

    For a first run: another process compiles ``run_loop`` at the same time (the first road of
    the collection). Its own setup compiles the tyre and plant readout kernels first (~8 s),
    so these are in the cache by the time its type inference reaches them. The types mirror
    the calls in ``sim/_loop_kernel.py`` (arrays C-contiguous float64 as
    :func:`simulate_compiled` passes them, scalars float64, ints int64, ``road.kernel_data()``
    for the road); if a call there changes its types, the kernel compiled here is simply not
    used (no effect on results), and a signature that no longer fits the kernel (another
    number of arguments) is skipped with a warning -- it is a head start, never a reason for
    the run to fail (`tests/sim/test_warm_signatures.py` keeps the arities right). Returns
    the names compiled, in order.
    """
    import warnings

    from lpvlane.plant import kernel as PK

    done = []
    for fn, sig in warm_signatures(road, part):
        if fn is PK.integrate:
            _wait_for_cache(PK.rhs, wait_s)
        try:
            fn.compile(sig)
        except TypeError as exc:  # numba: "Signature mismatch: k argument types given ..."
            warnings.warn(f"warm_loop_callees: {fn.py_func.__name__} not compiled ahead "
                          f"({exc}); it compiles when run_loop first calls it",
                          RuntimeWarning, stacklevel=2)
            continue
        done.append(fn.py_func.__name__)
    return done


def _wait_for_cache(dispatcher, wait_s: float) -> None:
    """Wait until numba's cache index of ``dispatcher`` lists a compiled version (another
    process compiles it), at most ``wait_s`` seconds: compiling on top of it (``integrate``
    needs ``rhs`` and the tyre kernel) would repeat that process's work."""
    import time as _time

    t_end = _time.monotonic() + wait_s
    while _time.monotonic() < t_end:
        try:
            if dispatcher._cache._cache_file._load_index():
                return
        except Exception:  # noqa: BLE001 - another numba version: do not wait
            return
        _time.sleep(0.2)


def _membership_of(scheduler) -> Membership | None | str:
    """The Membership behind a scheduler, None for a fixed gain, or a reason string."""
    from lpvlane.synthesis.export import OnlineController

    if isinstance(scheduler, FixedGainScheduler):
        return None
    if type(scheduler) is OnlineController:
        coords = scheduler._coords
        if coords is None:
            return None
        if type(coords) is not Membership:
            return f"membership {type(coords).__name__} has no compiled form"
        return coords
    return f"scheduler {type(scheduler).__name__} has no compiled form"


#: ClosedLoopSettings fields the kernel implements; any other field set away from its default
#: makes :func:`unsupported_reason` name it (the Python loop then runs), so a setting added to
#: the Python loop is never silently ignored here.
SUPPORTED_SETTINGS: frozenset[str] = frozenset((
    "control_rate_hz", "camera", "imu", "estimator", "use_true_state", "scheduling", "stiffness",
    "stiffness_noise_rel", "feedforward", "feedforward_tuning", "latency_compensation",
    "assumed_latency_s", "lane_bound_m", "camera_timeout_s", "speed_control", "speed_plan",
    "speed_pd", "plant", "initial_offset_m", "lane_width_m", "max_duration_s", "end_margin_m",
    "seed", "yaw_observer"))


def unsupported_reason(road, lateral, settings) -> str | None:
    """Why the compiled loop cannot run this configuration (None: it can)."""
    default = type(settings)()
    for f in dataclasses.fields(settings):
        if f.name not in SUPPORTED_SETTINGS and getattr(settings, f.name) != getattr(default,
                                                                                      f.name):
            return f"setting {f.name} is not implemented in the compiled loop"
    if type(road) is not Road:
        return f"road type {type(road).__name__} is not lpvlane.road.Road"
    if type(lateral) is not ScheduledStateFeedback:
        return f"lateral controller {type(lateral).__name__} has no compiled form"
    mem = _membership_of(lateral.scheduler)
    if isinstance(mem, str):
        return mem
    gains = np.asarray(lateral._gains)
    if mem is None and gains.shape[0] != 1:
        return f"a fixed-gain scheduler with {gains.shape[0]} gains"
    if mem is not None and gains.shape[0] != mem.n_vertices:
        return f"{gains.shape[0]} gains for {mem.n_vertices} vertices"
    return None


def _schedule_arrays(lateral: ScheduledStateFeedback):
    """(kind, raise flag, tol, offset, scale, U_s, simplex t/q/v, box lo/inv/bits)."""
    mem = _membership_of(lateral.scheduler)
    e1, e2, e3 = np.zeros((1, 1)), np.zeros((1, 1, 1)), np.zeros(1)
    ebits = np.zeros((1, 1), np.int64)
    if mem is None:
        return (LK.MEM_FIXED, 0, 0.0, np.zeros(5), np.ones(5), np.zeros((5, 1)), e1, e2, e1,
                e3, e3, ebits)
    sch = lateral.scheduler
    us = np.ascontiguousarray(sch._us, float)
    common = (1 if mem.settings.on_outside == "raise" else 0, mem._tol,
              np.ascontiguousarray(sch._offset, float), np.ascontiguousarray(sch._scale, float),
              us)
    if mem._is_box:
        return (LK.MEM_BOX, *common, e1, e2, e1, mem._a, mem._b, mem._c)
    return (LK.MEM_SIMPLEX, *common, mem._a, mem._b, mem._c, e3, e3, ebits)


def _estimated_steps(profile, road_len: float, speed: float, n_steps: int, dt: float) -> int:
    """Control steps the run will probably take (for the first allocation of log and noise)."""
    v = np.maximum(np.asarray(profile.speed_mps, float), 1.0)
    if speed > 0:
        t = road_len / speed
    else:
        t = float(np.sum(np.diff(profile.s_m) / v[:-1])) if len(v) > 1 else 0.0
    return int(min(n_steps, 1.2 * t / dt + 200))


def simulate_compiled(vehicle, tyre, road, lateral, settings, *, cruise_speed_mps=None,
                      cruise_profile=None, name: str = "run", log_every: int = 1) -> SimResult:
    """The closed loop of :func:`lpvlane.sim.closed_loop.simulate` in one compiled kernel.

    Same parameters, result and errors as ``simulate(..., engine="python")``.

    Raises
    ------
    ParameterError
        When :func:`unsupported_reason` names a reason (``simulate`` checks first).
    SimulationError
        As the Python loop; ``exc.result`` holds the log up to the failure.
    """
    from lpvlane.sim.closed_loop import (LOG_COLUMNS, _estimation_meta, assumed_latency_s,
                                         yaw_observer_of)

    # reference = "design" -> the controller's own (as simulate() does; idempotent), so direct
    # callers get the same concrete mode as both engines behind simulate()
    settings = resolve_reference(settings, lateral)
    reason = unsupported_reason(road, lateral, settings)
    if reason is not None:
        raise ParameterError("engine", "compiled", f"a supported configuration ({reason})",
                             "simulate")
    st = settings
    cruise = cruise_speed_mps if cruise_speed_mps is not None else st.speed_plan.cruise_speed_mps
    plan_st = dataclasses.replace(st.speed_plan, cruise_speed_mps=cruise)
    profile = plan_speed(road, vehicle, plan_st, cruise_mps=cruise_profile)
    v0 = profile.speed_mps[0] if st.speed_control else cruise
    dt = 1.0 / st.control_rate_hz
    lk = vehicle.lookahead_m
    cam = dataclasses.replace(st.camera, lookahead_m=lk)
    tau_a = assumed_latency_s(st)
    est = LaneStateEstimator(lk, st.estimator, latency_s=tau_a, dt_s=dt)
    # The controller's own models are the DESIGN vehicle's, not the simulated plant's.
    mveh, mtyre = controller_model(lateral, vehicle, tyre)
    cf_nom, cr_nom = nominal_axle_stiffness(mveh, mtyre, st.stiffness)
    stiff = StiffnessEstimator(mveh, cf_nom, cr_nom, st.stiffness, mtyre, cam.noise_std_m)
    ff_coef = pack_lpv(lane_keeping_lpv(mveh)) if st.feedforward else np.zeros(1)
    pd = SpeedPD(vehicle, st.speed_pd)
    lateral.reset()

    plant = VehiclePlant(vehicle, tyre, dataclasses.replace(st.plant, log=False))
    x0, y0 = road.position(0.0)
    h0 = float(road.heading(0.0))
    plant.reset(x_m=float(x0) - st.initial_offset_m * math.sin(h0),
                y_m=float(y0) + st.initial_offset_m * math.cos(h0), psi_rad=h0,
                speed_mps=float(v0))
    n_steps = int(st.max_duration_s / dt)
    n_sub = plant._substeps(dt)
    lane_width = st.lane_width_m or float(getattr(road, "lane_width_m", 3.5))
    half_free = 0.5 * (lane_width - vehicle.width_m)

    prm = np.zeros(LK.N_PRM)
    prm[LK.P_DT], prm[LK.P_LK] = dt, lk
    prm[LK.P_S_END] = road.length_m - st.end_margin_m
    prm[LK.P_CAM_PERIOD], prm[LK.P_CAM_LAT] = 1.0 / cam.rate_hz, cam.latency_s
    prm[LK.P_CAM_RANGE], prm[LK.P_CAM_SCALE] = cam.detection_range_m, cam.fit_scale_m
    prm[LK.P_IMU_BIAS] = st.imu.yaw_rate_bias_radps
    prm[LK.P_STIFF_REL] = st.stiffness_noise_rel
    prm[LK.P_STEER_LIM] = lateral.steer_limit_rad
    prm[LK.P_CRUISE] = cruise
    prm[LK.P_DT_PLANT], prm[LK.P_WINDOW] = st.plant.dt_s, 25.0
    prm[LK.P_LANE_BOUND], prm[LK.P_CAM_TIMEOUT] = st.lane_bound_m, st.camera_timeout_s
    prm[LK.P_TAU_ASSUMED] = tau_a
    prm[LK.P_FF_PREVIEW] = st.feedforward_tuning.preview_s
    prm[LK.P_FF_MAXPREV] = st.feedforward_tuning.max_preview_m
    prm[LK.P_FF_TAU] = st.feedforward_tuning.filter_time_s(cam.noise_std_m)
    prm[LK.P_FF_LEAD] = st.feedforward_tuning.reference_lead()
    prm[LK.P_FF_STEER_LAG] = model_steer_lag_s(mveh.steer_time_constant_s)
    prm[LK.P_REF_X] = vehicle.reference_point_x_m

    (kind, raise_flag, tol, m_off, m_scale, m_us, sx_t, sx_q, sx_v, bx_lo, bx_inv,
     bx_bits) = _schedule_arrays(lateral)
    prm[LK.P_MEM_TOL] = tol
    period_steps = (cam.latency_s + 1.0 / cam.rate_hz) / dt
    nbuf = int(min(n_steps + 1, math.ceil(period_steps) + 4))
    ip = np.zeros(LK.N_IP, np.int64)
    ip[LK.Q_NSTEPS], ip[LK.Q_NSUB], ip[LK.Q_NBUF] = n_steps, n_sub, nbuf
    ip[LK.Q_METHOD] = plant._method
    ip[LK.Q_LOG_EVERY] = log_every
    ip[LK.Q_MEMKIND], ip[LK.Q_RAISE] = kind, raise_flag
    ip[LK.Q_CAM_NOISE] = int(cam.noise_std_m > 0.0)
    ip[LK.Q_IMU_NOISE] = int(st.imu.yaw_rate_noise_std_radps > 0.0)
    ip[LK.Q_STIFF_NOISE] = int(st.stiffness_noise_rel > 0.0)
    ip[LK.Q_USE_TRUE] = int(st.use_true_state)
    ip[LK.Q_SPEED_CONTROL] = int(st.speed_control)
    ip[LK.Q_ESTIMATED] = int(st.scheduling == "estimated")
    ip[LK.Q_FF] = int(st.feedforward)
    ip[LK.Q_FF_REF] = st.feedforward_tuning.reference_mode

    ws = np.zeros(LK.N_WS)
    wi = np.zeros(LK.N_WI, np.int64)
    wi[LK.I_LASTK] = -1
    ws[LK.W_TFRAME] = st.camera.latency_s  # the first frame is due then
    ws[LK.W_LAST_FRAME_T] = math.nan
    ws[LK.W_RPREV] = math.nan  # no previous yaw rate: r' = 0 on the first step
    # Noise streams of the sensors (lpvlane.road.camera.Imu, the loop's stiffness noise).
    one = np.zeros(1)
    imu_noise = (np.random.default_rng(st.imu.seed).normal(
        0.0, st.imu.yaw_rate_noise_std_radps, n_steps) if ip[LK.Q_IMU_NOISE] else one)
    stiff_noise = (np.random.default_rng(st.seed).standard_normal(2 * n_steps)
                   if ip[LK.Q_STIFF_NOISE] and not ip[LK.Q_ESTIMATED] else one)
    offsets = point_offsets(cam)
    noise = np.zeros((1, cam.n_points))
    wi[LK.I_NOISE_K0] = -(2 ** 62)  # no frame noise drawn yet: the kernel asks for it
    est_steps = _estimated_steps(profile, road.length_m, 0.0 if st.speed_control else cruise,
                                 n_steps, dt)
    log = np.empty((len(LOG_COLUMNS), est_steps // log_every + 2))  # column-major rows
    poses = np.zeros((nbuf, 4))
    held = np.zeros(LK.H_SIZE)
    n_v = lateral._gains.shape[0]
    xi = np.ones(n_v)
    eta = np.zeros(m_us.shape[1])
    gains = np.ascontiguousarray(lateral._gains, float)
    gains_gentle = np.ascontiguousarray(lateral._gains_gentle, float)
    gk = gains.copy()
    if lateral.blend_ay_mps2 is not None:
        ip[LK.Q_BLEND] = 1
        prm[LK.P_BLEND_LO], prm[LK.P_BLEND_HI] = lateral.blend_ay_mps2
    yo = yaw_observer_of(lateral, st)
    ip[LK.Q_YAW_OBS] = int(yo is not None)
    yo_state, yo_params = yo if yo is not None else (np.zeros(1), np.zeros(1))
    outside0 = int(getattr(lateral.scheduler, "outside_count", 0))
    geo = road.kernel_data()

    wall0 = time.perf_counter()
    while True:
        code = LK.run_loop(
            prm, ip, ws, wi, geo, offsets, noise, poses, held, est.state, est.hist, est.params,
            stiff.state, stiff.params, ff_coef, imu_noise, stiff_noise, m_off, m_scale, m_us,
            sx_t, sx_q, sx_v, bx_lo, bx_inv, bx_bits, gains, gains_gentle, gk, yo_state,
            yo_params, xi, eta, profile.s_m,
            profile.speed_mps, profile.accel_mps2, pd.state, pd.params,
            plant._x, plant._p, plant._c, plant._work, plant._aux, plant._dx, log)
        if code == LK.R_NEED_NOISE:
            k0 = int(wi[LK.I_NEED_FRAME])
            n_fr = max(64, int((est_steps - wi[LK.I_K]) * dt * cam.rate_hz) + 8)
            noise = np.array([frame_noise(cam, k) for k in range(k0, k0 + n_fr)])
            wi[LK.I_NOISE_K0] = k0
            continue
        if code == LK.R_LOG_FULL:
            log = np.concatenate([log, np.empty_like(log)], axis=1)
            continue
        break
    # Bookkeeping as the Python loop leaves it.
    n_steps_done = int(wi[LK.I_STEPS])
    n_out = int(wi[LK.I_OUT])
    sch = lateral.scheduler
    mem = _membership_of(sch)
    if isinstance(mem, Membership):
        mem.outside_count += n_out
        mem.n_evaluated += int(wi[LK.I_NEVAL])
        sch.outside_count = mem.outside_count
        sch.calls += n_steps_done
    lateral.stats.steps = n_steps_done
    lateral.stats.steer_saturations = int(wi[LK.I_SAT])
    lateral.stats.samples_outside_polytope = int(getattr(sch, "outside_count", 0)) - outside0
    lateral.last_xi = xi.copy() if wi[LK.I_HAS_XI] else None
    plant._t = float(ws[LK.W_TPLANT])
    rows = log[:, : int(wi[LK.I_ROW])]
    extra = _estimation_meta(st, stiff, wi[LK.I_FF_SINGULAR], wi[LK.I_FF_SAT], tau_a,
                             cf_nom, cr_nom, None)
    stop = {LK.R_ROAD_END: "road_end", LK.R_MAX_DURATION: "max_duration",
            LK.R_LANE_BOUND: "lane_bound"}
    if code in stop:
        return _result(rows, LOG_COLUMNS, name, lateral, st, stop[code], wall0, half_free,
                       extra)
    k = int(wi[LK.I_K])
    if code == LK.R_ERR_PLANT:
        status = int(wi[LK.I_PSTATUS])
        t_fail = float(ws[LK.W_TPLANT]) + st.plant.dt_s
        msg = str(SimulationError(plant._failure_message(status, plant._work[4]), t_fail))
    elif code == LK.R_ERR_STEER:
        msg = str(ParameterError("steering command", float(ws[LK.W_STEER]),
                                 "finite (check the state estimate)"))
        t_fail = k * dt
    elif code == LK.R_ERR_SCHEDULING:
        msg = str(SchedulingError(f"eta = {eta.tolist()} lies outside the {mem.kind} "
                                  f"polytope (tolerance {mem._tol:g})"))
        t_fail = k * dt
    elif code == LK.R_ERR_CAMERA:
        t = k * dt
        msg = str(SimulationError(
            f"no camera frame for {t - ws[LK.W_TFRAME]:.3g} s (camera_timeout_s = "
            f"{st.camera_timeout_s:g} s; camera rate_hz = {st.camera.rate_hz:g}, "
            f"latency_s = {st.camera.latency_s:g})", t))
        t_fail = t
    else:  # pragma: no cover - all codes are handled above
        raise AssertionError(f"compiled loop returned code {code}")
    result = _result(rows, LOG_COLUMNS, name, lateral, st, "error: " + msg, wall0, half_free,
                     extra)
    raise SimulationError(f"run '{name}' stopped: {msg}", t_fail, result)


def _result(rows, columns, name, lateral, st, stop_reason, wall0, half_free,
            extra) -> SimResult:
    from lpvlane.sim.closed_loop import run_meta

    cols = {c: rows[i].copy() for i, c in enumerate(columns)}
    return SimResult(cols, run_meta(name, lateral, st, stop_reason, wall0, half_free, extra,
                                    "compiled"))
