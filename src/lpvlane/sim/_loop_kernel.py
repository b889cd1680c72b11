"""The compiled closed loop: one numba kernel for the whole run (see ``docs/loop.md``).

:func:`run_loop` executes control steps ``k = wi[I_K] ..`` of the loop of
:func:`lpvlane.sim.closed_loop.simulate` step for step with the same kernels (road projection
and camera frame of :mod:`lpvlane.road._kernel`, the lane-state estimator of
:mod:`lpvlane.control.estimator`, the membership kernels of :mod:`lpvlane.lpv.membership`, the
plant integrator of :mod:`lpvlane.plant.kernel`) and writes one row of ``LOG_COLUMNS`` per
logged step (stored column-major: ``log[column, row]``, so each result column is contiguous).
All loop state lives in the arrays passed in, so the kernel can return to Python
(more camera noise or log rows needed) and resume exactly where it stopped.

Layouts: ``prm`` float parameters ``P_*``, ``ip`` integer parameters ``Q_*``, ``ws`` float
state ``W_*``, ``wi`` integer state ``I_*``. Return codes ``R_*``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from lpvlane.control.estimator import LS_INIT, lane_estimator_fuse
from lpvlane.control.feedforward import (REF_SCHEDULED, REF_STEADY, curvature_at,
                                         curvature_and_rate, curvature_lowpass,
                                         feedforward_command, scheduled_lead)
from lpvlane.control.lateral import blend_gains, blend_weight, gain_dot
from lpvlane.control.speed import interp_scalar, pd_force
from lpvlane.control.stiffness import AHEAD_SHARES, SP_VY_RDREL, stiffness_estimator_step
from lpvlane.control.yaw_observer import yaw_observer_correction, yaw_observer_propagate
from lpvlane.lpv.membership import _box_kernel, _simplex_kernel
from lpvlane.plant import kernel as PK
from lpvlane.plant import _numba_cache  # noqa: F401  (cache stamps cover inlined kernels)
from lpvlane.road import _kernel as RK

(P_DT, P_LK, P_S_END, P_CAM_PERIOD, P_CAM_LAT, P_CAM_RANGE, P_CAM_SCALE, P_IMU_BIAS,
 P_STIFF_REL, P_STEER_LIM, P_MEM_TOL, P_CRUISE, P_DT_PLANT, P_WINDOW, P_LANE_BOUND,
 P_CAM_TIMEOUT, P_TAU_ASSUMED, P_FF_PREVIEW, P_FF_MAXPREV, P_FF_TAU, P_FF_STEER_LAG,
 P_FF_LEAD, P_BLEND_LO, P_BLEND_HI, P_REF_X) = range(25)
N_PRM = 25
(Q_NSTEPS, Q_NSUB, Q_METHOD, Q_LOG_EVERY, Q_MEMKIND, Q_RAISE, Q_CAM_NOISE, Q_IMU_NOISE,
 Q_STIFF_NOISE, Q_USE_TRUE, Q_SPEED_CONTROL, Q_NBUF, Q_ESTIMATED, Q_FF, Q_FF_REF, Q_BLEND,
 Q_YAW_OBS) = range(17)
N_IP = 17
(W_SHINT, W_TPLANT, W_STEER, W_FX, W_TFRAME, W_LAST_FRAME_T, W_KAPPA_FF, W_KAPPA_NOW,
 W_DKAPPA_NOW, W_RPREV) = range(10)
N_WS = 10
(I_K, I_ROW, I_LASTK, I_J0, I_STEPS, I_SAT, I_OUT, I_NEVAL, I_PSTATUS, I_NOISE_K0,
 I_NEED_FRAME, I_HAS_XI, I_FF_SINGULAR, I_FF_SAT) = range(14)
N_WI = 14
#: Membership kinds.
MEM_FIXED, MEM_SIMPLEX, MEM_BOX = 0, 1, 2
#: Return codes: finished, need input from Python (then call again), errors.
R_ROAD_END, R_MAX_DURATION, R_NEED_NOISE, R_LOG_FULL, R_LANE_BOUND = 0, 1, 2, 3, 4
R_ERR_STEER, R_ERR_SCHEDULING, R_ERR_PLANT, R_ERR_CAMERA = 10, 11, 12, 13
#: Held camera frame: the kernel frame layout plus its capture time and a has-frame flag.
H_TIME = RK.N_FRAME
H_SIZE = RK.N_FRAME + 1


@numba.njit(cache=True)
def _pose_at(poses, nbuf, j0, k, t):
    """Pose at capture time ``t`` from the pose ring (steps j0..k), as ``LaneCamera._pose_at``."""
    b0 = j0 % nbuf
    if t <= poses[b0, 0]:
        return poses[b0, 1], poses[b0, 2], poses[b0, 3]
    for j in range(j0, k):
        a0 = j % nbuf
        a1 = (j + 1) % nbuf
        t0 = poses[a0, 0]
        t1 = poses[a1, 0]
        if t0 <= t <= t1:
            a = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
            dp = RK.pymod(poses[a1, 3] - poses[a0, 3] + math.pi, 2.0 * math.pi) - math.pi
            return (poses[a0, 1] + a * (poses[a1, 1] - poses[a0, 1]),
                    poses[a0, 2] + a * (poses[a1, 2] - poses[a0, 2]), poses[a0, 3] + a * dp)
    bk = k % nbuf
    return poses[bk, 1], poses[bk, 2], poses[bk, 3]


@numba.njit(cache=True)
def _frame_index(t, prm):
    return int(math.floor((t - prm[P_CAM_LAT]) / prm[P_CAM_PERIOD] + 1e-9))


@numba.njit(cache=True, nogil=True)
def run_loop(prm, ip, ws, wi, geo, offsets, noise, poses, held, est_state, est_hist,
             est_params, stf_state, stf_params, ff_coef, imu_noise, stiff_noise, mem_off,
             mem_scale, mem_us, sx_t, sx_q, sx_v, bx_lo, bx_inv, bx_bits, gains, gains_gentle,
             gk, yo_state, yo_params, xi, eta, prof_s, prof_v, prof_a, pd_state, pd_params, xp,
             pp, tc, work, aux, dxs, log):
    """Run control steps until the road end, the step limit, an error or a request.

    Returns an ``R_*`` code; ``wi[I_K]`` is the step it stopped at (for ``R_NEED_NOISE`` /
    ``R_LOG_FULL`` the step is not started and the call can simply be repeated).
    """
    dt = prm[P_DT]
    lk = prm[P_LK]
    n_steps = ip[Q_NSTEPS]
    n_sub = ip[Q_NSUB]
    nbuf = ip[Q_NBUF]
    log_every = ip[Q_LOG_EVERY]
    frame = np.zeros(RK.N_FRAME)
    xhat = np.zeros(4)
    xc = np.zeros(4)
    xd = np.zeros(4)
    theta = np.zeros(5)
    c_est = np.zeros(2)
    ff_out = np.zeros(5)
    vals = np.zeros(24)
    n_v = gains.shape[0]
    k = wi[I_K]
    while k < n_steps:
        t = k * dt
        # Requests to Python before any side effect of step k.
        kc = _frame_index(t, prm)
        new_frame = kc >= 0 and kc > wi[I_LASTK]
        if new_frame and ip[Q_CAM_NOISE] != 0 and not (
                wi[I_NOISE_K0] <= kc < wi[I_NOISE_K0] + noise.shape[0]):
            wi[I_K] = k
            wi[I_NEED_FRAME] = kc
            return R_NEED_NOISE
        if k % log_every == 0 and wi[I_ROW] >= log.shape[1]:
            wi[I_K] = k
            return R_LOG_FULL
        # Sensors and lane errors at the body reference point, P_REF_X ahead of the CG
        # (VehicleParams.reference_point_x_m; 0 unless a payload moved the CG).
        psi = xp[PK.S_PSI]
        vx = xp[PK.S_VX]
        r = xp[PK.S_R]
        refx = prm[P_REF_X]
        x = xp[PK.S_X] + refx * math.cos(psi)
        y = xp[PK.S_Y] + refx * math.sin(psi)
        vy = xp[PK.S_VY] + refx * r
        rdot = (r - ws[W_RPREV]) / dt if math.isfinite(ws[W_RPREV]) else 0.0
        ay_m = aux[PK.A_AY] + refx * rdot
        s_m, lat, he, kap, _ = RK.project_hint(geo, x, y, psi, ws[W_SHINT], prm[P_WINDOW])
        ws[W_SHINT] = s_m
        if s_m >= prm[P_S_END]:
            wi[I_K] = k
            return R_ROAD_END
        if abs(lat) > prm[P_LANE_BOUND]:
            wi[I_K] = k
            return R_LANE_BOUND
        lx = x + lk * math.cos(psi)
        ly = y + lk * math.sin(psi)
        _, e_yl_true, e_psil_true, _, _ = RK.project_hint(geo, lx, ly, psi, s_m + lk,
                                                         prm[P_WINDOW])
        # --- camera: pose ring buffer, frame at k / rate, latency, zero-order hold ----------
        nb = k % nbuf
        poses[nb, 0] = t
        poses[nb, 1] = x
        poses[nb, 2] = y
        poses[nb, 3] = psi
        keep_after = t - prm[P_CAM_LAT] - prm[P_CAM_PERIOD]
        while wi[I_J0] < k and poses[(wi[I_J0] + 1) % nbuf, 0] <= keep_after:
            wi[I_J0] += 1
        if new_frame:
            t_c = kc * prm[P_CAM_PERIOD]
            cx, cy, cp = _pose_at(poses, nbuf, wi[I_J0], k, t_c)
            s_cg = RK.project_hint(geo, cx, cy, cp, s_m, prm[P_WINDOW])[0]
            row_n = kc - wi[I_NOISE_K0] if ip[Q_CAM_NOISE] != 0 else 0
            RK.camera_frame(geo, cx, cy, cp, s_cg, offsets, noise[row_n],
                            ip[Q_CAM_NOISE] != 0, prm[P_CAM_RANGE], prm[P_CAM_SCALE], lk, frame)
            if frame[RK.F_VALID] != 0.0:
                for i in range(RK.N_FRAME):
                    held[i] = frame[i]
            else:
                held[RK.F_VALID] = 0.0
                held[RK.F_NUSED] = frame[RK.F_NUSED]
            held[H_TIME] = t_c
            wi[I_LASTK] = kc
        if held[RK.F_VALID] != 0.0 and held[H_TIME] != ws[W_LAST_FRAME_T]:
            ws[W_LAST_FRAME_T] = held[H_TIME]
            ws[W_TFRAME] = t
        elif t - ws[W_TFRAME] > prm[P_CAM_TIMEOUT]:
            wi[I_K] = k
            return R_ERR_CAMERA
        # --- IMU and lane-state estimator ----------------------------------------------------
        r_meas = r + prm[P_IMU_BIAS]
        r_meas = r_meas + (imu_noise[k] if ip[Q_IMU_NOISE] != 0 else 0.0)
        if held[RK.F_VALID] != 0.0:
            lane_estimator_fuse(est_state, est_hist, est_params, dt, r_meas, vx, ay_m,
                                1.0, held[H_TIME], held[RK.F_EY], held[RK.F_EPSI],
                                held[RK.F_EYL], held[RK.F_EPSIL], held[RK.F_KAPPA],
                                held[RK.F_C0], held[RK.F_C0 + 1], held[RK.F_C0 + 2],
                                held[RK.F_C0 + 3], xhat)
        else:
            nan = math.nan
            lane_estimator_fuse(est_state, est_hist, est_params, dt, r_meas, vx, ay_m,
                                0.0, nan, 0.0, 0.0, 0.0, 0.0, 0.0, nan, nan, nan, nan, xhat)
        de_y_true = vy * math.cos(he) + vx * math.sin(he)
        if ip[Q_USE_TRUE] != 0:
            xc[0] = e_yl_true
            xc[1] = de_y_true
            xc[2] = he
            xc[3] = r
        else:
            for i in range(4):
                xc[i] = xhat[i]
        # --- scheduling and steering ---------------------------------------------------------
        # The lane's curvature at two points of the camera's view, for the estimator's
        # transient update (NaN without a frame or with vy_transient_rate_1ps = None).
        kappa_mid = math.nan
        kappa_far = math.nan
        if held[RK.F_VALID] != 0.0 and stf_params[SP_VY_RDREL] >= 0.0:
            kappa_mid = curvature_at(held[RK.F_C0], held[RK.F_C0 + 1], held[RK.F_C0 + 2],
                                     held[RK.F_C0 + 3], AHEAD_SHARES[0] * prm[P_CAM_RANGE])
            kappa_far = curvature_at(held[RK.F_C0], held[RK.F_C0 + 1], held[RK.F_C0 + 2],
                                     held[RK.F_C0 + 3], AHEAD_SHARES[1] * prm[P_CAM_RANGE])
        stiffness_estimator_step(stf_state, stf_params, dt, r_meas, ay_m,
                                 aux[PK.A_AX], xp[PK.S_DELTA], vx, xhat[1], xhat[2],
                                 1.0 if est_state[LS_INIT] > 0.5 else 0.0, kappa_mid, kappa_far,
                                 c_est)
        cf_true = aux[PK.A_CF]
        cr_true = aux[PK.A_CR]
        if ip[Q_ESTIMATED] != 0:
            cf = c_est[0]
            cr = c_est[1]
        else:
            cf = cf_true
            cr = cr_true
            if ip[Q_STIFF_NOISE] != 0:
                cf *= 1.0 + prm[P_STIFF_REL] * stiff_noise[2 * k]
                cr *= 1.0 + prm[P_STIFF_REL] * stiff_noise[2 * k + 1]
        theta[0] = vx
        theta[1] = cf
        theta[2] = cf / vx
        theta[3] = cr
        theta[4] = cr / vx
        wi[I_STEPS] += 1
        kind = ip[Q_MEMKIND]
        if kind == MEM_FIXED:
            xi[0] = 1.0
        else:
            for j in range(eta.shape[0]):
                acc = 0.0
                for i in range(5):
                    acc += ((theta[i] - mem_off[i]) / mem_scale[i]) * mem_us[i, j]
                eta[j] = acc
            if kind == MEM_SIMPLEX:
                outside = _simplex_kernel(sx_t, sx_q, sx_v, eta, prm[P_MEM_TOL], xi)
            else:
                outside = _box_kernel(bx_lo, bx_inv, bx_bits, eta, prm[P_MEM_TOL], xi)
            wi[I_NEVAL] += 1
            if outside:
                if ip[Q_RAISE] != 0:
                    wi[I_K] = k
                    return R_ERR_SCHEDULING
                wi[I_OUT] += 1
        wi[I_HAS_XI] = 1
        # --- curvature feed-forward: reference (x_ss, delta_ss) of the scheduled model -------
        kappa_ff = 0.0
        kappa_now = 0.0
        dkappa_now = 0.0
        for i in range(5):
            ff_out[i] = 0.0
        for p in range(n_v):
            for i in range(4):
                gk[p, i] = gains[p, i]
        if ip[Q_FF] != 0:
            ref_mode = ip[Q_FF_REF]
            if held[RK.F_VALID] != 0.0:
                xpv = min(vx * (prm[P_TAU_ASSUMED] + prm[P_FF_PREVIEW] + prm[P_FF_TAU]),
                          prm[P_FF_MAXPREV])
                kappa_ff = curvature_at(held[RK.F_C0], held[RK.F_C0 + 1], held[RK.F_C0 + 2],
                                        held[RK.F_C0 + 3], xpv)
            kappa_ff = curvature_lowpass(ws[W_KAPPA_FF], kappa_ff, dt, prm[P_FF_TAU])
            ws[W_KAPPA_FF] = kappa_ff
            if ip[Q_BLEND] != 0:
                blend_gains(gains, gains_gentle,
                            blend_weight(vx, kappa_ff, prm[P_BLEND_LO], prm[P_BLEND_HI]), gk)
            if held[RK.F_VALID] != 0.0:
                if ref_mode != REF_STEADY:
                    lead = prm[P_FF_LEAD]
                    if ref_mode == REF_SCHEDULED:
                        lead = scheduled_lead(ff_coef, theta, xi, gk, lk, prm[P_FF_PREVIEW],
                                              prm[P_FF_LEAD])
                    xnow = min(vx * (prm[P_TAU_ASSUMED] + prm[P_FF_TAU] + lead),
                               prm[P_FF_MAXPREV])
                    kappa_now, dkappa_now = curvature_and_rate(
                        held[RK.F_C0], held[RK.F_C0 + 1], held[RK.F_C0 + 2], held[RK.F_C0 + 3],
                        xnow, vx)
            if ref_mode != REF_STEADY:
                kappa_now = curvature_lowpass(ws[W_KAPPA_NOW], kappa_now, dt, prm[P_FF_TAU])
                ws[W_KAPPA_NOW] = kappa_now
                dkappa_now = curvature_lowpass(ws[W_DKAPPA_NOW], dkappa_now, dt, prm[P_FF_TAU])
                ws[W_DKAPPA_NOW] = dkappa_now
            ok = feedforward_command(ff_coef, theta, kappa_ff, kappa_now, dkappa_now, lk,
                                     prm[P_FF_STEER_LAG], ref_mode, ff_out)
            if not ok:
                wi[I_FF_SINGULAR] += 1
        for i in range(4):
            xd[i] = xc[i] - ff_out[i]
        delta = gain_dot(xi, gk, xd)
        kx_ss = gain_dot(xi, gk, ff_out[:4])
        if not math.isfinite(delta):
            ws[W_STEER] = delta
            wi[I_K] = k
            return R_ERR_STEER
        lim = prm[P_STEER_LIM]
        if abs(delta) > lim:
            wi[I_SAT] += 1
            delta = math.copysign(lim, delta)
        if ip[Q_YAW_OBS] != 0:
            delta = delta + yaw_observer_correction(yo_state, yo_params, theta, xc[3], dt)
        steer_ff = 0.0
        if ip[Q_FF] != 0:
            delta = delta + ff_out[4]
            if abs(delta) > lim:
                wi[I_FF_SAT] += 1
                delta = math.copysign(lim, delta)
            steer_ff = ff_out[4] - kx_ss
        if ip[Q_YAW_OBS] != 0:
            yaw_observer_propagate(yo_state, yo_params, theta, delta, dt)
        # --- speed profile and PD ------------------------------------------------------------
        if ip[Q_SPEED_CONTROL] != 0:
            v_des = interp_scalar(s_m, prof_s, prof_v)
            a_des = interp_scalar(s_m, prof_s, prof_a)
        else:
            v_des = prm[P_CRUISE]
            a_des = 0.0
        fx = pd_force(pd_state, pd_params, vx, v_des, a_des, dt)
        # --- log -----------------------------------------------------------------------------
        if k % log_every == 0:
            mn = np.inf
            for i in range(n_v):
                mn = min(mn, xi[i])
            sig = (s_m, lat, he, e_yl_true, e_psil_true, kap, xhat[0], xhat[1], xhat[2],
                   de_y_true, delta, fx, v_des, vx, cf_true, cf_true / vx, cr_true,
                   cr_true / vx, mn, cf, cr, c_est[0], c_est[1], steer_ff)
            for i in range(24):
                vals[i] = sig[i]
            _log_row(log[:, wi[I_ROW]], ws[W_TPLANT], xp, aux, vals, kappa_ff)
            wi[I_ROW] += 1
        # --- plant ---------------------------------------------------------------------------
        ws[W_RPREV] = r
        status, done = PK.integrate(xp, delta, fx, n_sub, prm[P_DT_PLANT], ip[Q_METHOD], pp,
                                    tc, work, aux)
        ws[W_TPLANT] += done * prm[P_DT_PLANT]
        ws[W_STEER] = delta
        ws[W_FX] = fx
        PK.readout(xp, delta, fx, pp, tc, dxs, aux)
        if status != PK.OK:
            wi[I_PSTATUS] = status
            wi[I_K] = k
            return R_ERR_PLANT
        k += 1
    wi[I_K] = k
    return R_MAX_DURATION


@numba.njit(cache=True)
def _log_row(row, t_s, xp, aux, vals, last):
    """One row in ``LOG_COLUMNS`` order: plant readout, wheels, loop signals ``vals``, ``last``."""
    row[0] = t_s
    row[1] = xp[PK.S_X]
    row[2] = xp[PK.S_Y]
    row[3] = xp[PK.S_PSI]
    row[4] = xp[PK.S_VX]
    row[5] = xp[PK.S_VY]
    row[6] = xp[PK.S_R]
    row[7] = aux[PK.A_AX]
    row[8] = aux[PK.A_AY]
    row[9] = xp[PK.S_PHI]
    row[10] = xp[PK.S_PHID]
    row[11] = xp[PK.S_DELTA]
    row[12] = aux[PK.A_SRATE]
    row[13] = aux[PK.A_CF]
    row[14] = aux[PK.A_CR]
    c = 15
    for i in range(4):
        row[c] = aux[PK.A_FZ + i]
        row[c + 1] = aux[PK.A_ALPHA + i]
        row[c + 2] = aux[PK.A_KAPPA + i]
        c += 3
    for i in range(vals.shape[0]):
        row[c + i] = vals[i]
    row[c + vals.shape[0]] = last
