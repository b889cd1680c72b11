"""Lane-state estimator: camera frames (20 Hz) + IMU yaw rate (100 Hz) -> x = [e_yL, de_y, e_psi, r].

The camera gives e_y, e_psi, e_yL, e_psiL and curvature at its own rate; the controller needs the
state at every control step and the rate ``de_y``, which no sensor measures. Between frames the
estimate is propagated with the lane kinematics of :mod:`lpvlane.conventions`
(``e_psi' = r - V_x kappa``, ``e_y' = de_y``, ``e_yL' = de_y + L r + V_x (e_psiL - e_psi)``) and,
with the IMU's lateral acceleration (``use_lateral_acceleration``, default on),
``de_y' = a_y - V_x^2 kappa`` (from ``de_y = v_y + V_x e_psi`` and ``v_y' = a_y - r V_x`` at
constant V_x); without it ``de_y`` is held between frames. At each new frame the positions are
corrected and ``de_y`` is updated by an alpha-beta filter
(``de_y += beta/T (e_y,meas - e_y,pred)``, T the capture interval). The default pair is
critically damped for a 20 Hz camera.

Latency compensation
--------------------
A frame that becomes available at control step ``k`` was captured ``tau`` earlier (the ASSUMED
latency ``latency_s``, which may differ from the camera's true one). The estimator keeps, for the
last ``ceil(tau / dt) + 2`` control steps, the odometry (IMU yaw rate, wheel-speed V_x, a_y) and
its own state estimate. With the frame's lane polynomial (``lane_estimator_fuse``): the pose
change since the capture ``n = round(tau / dt)`` steps back is dead-reckoned from the buffered
yaw rate, V_x and the estimated ``v_y = de_y - V_x e_psi``; the lane errors of the CURRENT pose
(and of its look-ahead point) are read off the frame's cubic in the capture frame (foot points
with :func:`lpvlane.road._kernel.poly_foot`), and the alpha-beta correction is applied to the
current estimate. Without the polynomial (``lane_estimator_update``) the estimate stored at the
capture step is corrected and re-propagated to the current step with the buffered odometry
(curvature and ``e_psiL - e_psi`` of the frame held over the window). With ``tau = 0`` both are
exactly the plain alpha-beta filter.

Numba kernel (shared with the compiled loop, :mod:`lpvlane.sim.compiled`)
-------------------------------------------------------------------------
``lane_estimator_fuse(state, hist, params, dt_s, yaw_rate_radps, speed_mps, ay_mps2, f_valid,
f_time_s, f_e_y, f_e_psi, f_e_yl, f_e_psil, f_kappa, f_c0, f_c1, f_c2, f_c3, out)`` (returns
None; writes ``out`` (4,) = ``[e_yL, de_y, e_psi, r]``); ``ay_mps2`` is the IMU lateral
acceleration [m/s^2] (used when ``params[LP_USE_AY] = 1``; NaN = not available, ``de_y`` held);
``f_c0..f_c3`` the frame's cubic ``y(x)`` in its capture body frame (NaN: not available, the
re-propagation method is used). ``lane_estimator_update`` is the same without the coefficients
and ``lane_estimator_step`` without ``ay_mps2`` too (earlier signatures, kept). All float64:

* ``state`` (LS_SIZE,): ``[e_y, de_y, e_psi, e_yL, e_psiL - e_psi, kappa, last frame capture
  time (NaN = none), initialised (0/1), step counter k, frames fused]``
  (indices ``LS_EY .. LS_NFRAMES``); create with :func:`lane_estimator_state`.
* ``hist`` (n_hist, HIST_COLS): ring buffer, row ``k % n_hist`` =
  ``[r, V_x, e_y, de_y, e_psi, e_yL, a_y]`` of step k; create with
  :func:`lane_estimator_history`.
* ``params`` (LP_SIZE,): ``[lookahead_m, alpha, beta, assumed latency_s, use a_y (0/1)]``
  (:func:`lane_estimator_params`).
* ``f_valid`` 1.0 for a valid frame (0.0 none/invalid); a frame is fused once (its capture time
  ``f_time_s`` differs from the last fused one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from lpvlane.errors import ParameterError
from lpvlane.road._kernel import poly_foot
from lpvlane.validation import check_range

# --- state layout --------------------------------------------------------------------------
LS_EY, LS_DEY, LS_EPSI, LS_EYL, LS_DPSIL, LS_KAPPA, LS_LAST_T, LS_INIT, LS_K, LS_NFRAMES = range(10)
LS_SIZE = 10
H_R, H_VX, H_EY, H_DEY, H_EPSI, H_EYL, H_AY = range(7)
HIST_COLS = 7
LP_LOOKAHEAD, LP_ALPHA, LP_BETA, LP_LATENCY, LP_USE_AY = range(5)
LP_SIZE = 5


@dataclass(frozen=True)
class EstimatorSettings:
    """Alpha-beta gains of the lane-state estimator.

    Attributes
    ----------
    alpha : position correction gain at a frame [-], (0, 1].
    beta : rate correction gain at a frame [-], [0, 2].
    use_lateral_acceleration : propagate ``de_y`` with the IMU's a_y between frames.
    """

    alpha: float = 0.7
    beta: float = 0.25
    use_lateral_acceleration: bool = True

    def __post_init__(self) -> None:
        check_range("alpha", self.alpha, 0.0, 1.0, low_open=True, context="EstimatorSettings")
        check_range("beta", self.beta, 0.0, 2.0, context="EstimatorSettings")
        if not isinstance(self.use_lateral_acceleration, bool):
            raise ParameterError("use_lateral_acceleration", self.use_lateral_acceleration,
                                 "true or false", "EstimatorSettings")


def lane_estimator_state() -> np.ndarray:
    """Fresh kernel state (layout in the module docstring)."""
    s = np.zeros(LS_SIZE)
    s[LS_LAST_T] = np.nan
    return s


def lane_estimator_history(latency_s: float, dt_s: float) -> np.ndarray:
    """Ring buffer long enough for the assumed latency ``latency_s`` at control step ``dt_s``."""
    n = int(math.ceil(latency_s / dt_s - 1e-9)) + 2
    return np.zeros((n, HIST_COLS))


def lane_estimator_params(lookahead_m: float, settings: EstimatorSettings,
                          latency_s: float = 0.0) -> np.ndarray:
    """Kernel parameter vector ``[lookahead_m, alpha, beta, latency_s, use a_y]``."""
    check_range("latency_s", latency_s, 0.0, 1.0, context="lane estimator (assumed latency)")
    return np.array([float(lookahead_m), settings.alpha, settings.beta, float(latency_s),
                     1.0 if settings.use_lateral_acceleration else 0.0])


@numba.njit(cache=True)
def _propagate(h: np.ndarray, j: int, e_y: float, de_y: float, e_psi: float, e_yl: float,
               kappa: float, dpsi_l: float, lookahead: float, dt: float) -> None:
    """Advance (e_y, de_y, e_psi, e_yL) over ``dt`` with the odometry of row ``j``; store it.

    ``h[j, H_AY]`` NaN holds ``de_y``; else ``de_y' = a_y - V_x^2 kappa``.
    """
    r = h[j, H_R]
    vx = h[j, H_VX]
    ay = h[j, H_AY]
    h[j, H_EPSI] = e_psi + (r - vx * kappa) * dt
    h[j, H_EY] = e_y + de_y * dt
    h[j, H_EYL] = e_yl + (de_y + lookahead * r + vx * dpsi_l) * dt
    if math.isnan(ay):
        h[j, H_DEY] = de_y
    else:
        h[j, H_DEY] = de_y + (ay - vx * vx * kappa) * dt


@numba.njit(cache=True)
def lane_estimator_step(state: np.ndarray, hist: np.ndarray, params: np.ndarray, dt_s: float,
                        yaw_rate_radps: float, speed_mps: float, f_valid: float, f_time_s: float,
                        f_e_y: float, f_e_psi: float, f_e_yl: float, f_e_psil: float,
                        f_kappa: float, out: np.ndarray) -> None:
    """:func:`lane_estimator_update` without a lateral acceleration (``de_y`` held)."""
    lane_estimator_update(state, hist, params, dt_s, yaw_rate_radps, speed_mps, math.nan,
                          f_valid, f_time_s, f_e_y, f_e_psi, f_e_yl, f_e_psil, f_kappa, out)


@numba.njit(cache=True)
def lane_estimator_update(state: np.ndarray, hist: np.ndarray, params: np.ndarray, dt_s: float,
                          yaw_rate_radps: float, speed_mps: float, ay_mps2: float,
                          f_valid: float, f_time_s: float, f_e_y: float, f_e_psi: float,
                          f_e_yl: float, f_e_psil: float, f_kappa: float,
                          out: np.ndarray) -> None:
    """:func:`lane_estimator_fuse` without the frame's polynomial (re-propagation method)."""
    lane_estimator_fuse(state, hist, params, dt_s, yaw_rate_radps, speed_mps, ay_mps2, f_valid,
                        f_time_s, f_e_y, f_e_psi, f_e_yl, f_e_psil, f_kappa, math.nan, math.nan,
                        math.nan, math.nan, out)


@numba.njit(cache=True)
def _lane_at_pose(c0: float, c1: float, c2: float, c3: float, px: float, py: float,
                  psi: float, lookahead: float):
    """(e_y, e_psi, e_yL, e_psiL, kappa) of a pose ``(px, py, psi)`` given in the body frame of
    the capture, against the lane cubic of that frame (shifted so the point is the origin)."""
    a0 = c0 + px * (c1 + px * (c2 + px * c3)) - py
    a1 = c1 + px * (2.0 * c2 + 3.0 * c3 * px)
    a2 = c2 + 3.0 * c3 * px
    e_y, hd, kappa = poly_foot(a0, a1, a2, c3, 0.0)
    qx = px + lookahead * math.cos(psi)
    qy = py + lookahead * math.sin(psi)
    b0 = c0 + qx * (c1 + qx * (c2 + qx * c3)) - qy
    b1 = c1 + qx * (2.0 * c2 + 3.0 * c3 * qx)
    b2 = c2 + 3.0 * c3 * qx
    e_yl, hdl, _ = poly_foot(b0, b1, b2, c3, 0.0)
    return e_y, psi + hd, e_yl, psi + hdl, kappa


@numba.njit(cache=True)
def _fuse(hist, j, state, params, init: bool, period_s: float, dt_s: float, m_ey: float,
          m_epsi: float, m_eyl: float, de_y_first: float) -> None:
    """One alpha-beta correction of history row ``j`` with a frame's lane errors (the first
    frame initialises the state, ``de_y = de_y_first``); the frame period falls back to the
    control step when not larger (also NaN-safe)."""
    if not init:
        e_y = m_ey
        e_psi = m_epsi
        e_yl = m_eyl
        de_y = de_y_first
        state[LS_INIT] = 1.0
    else:
        period = period_s
        if not (period > dt_s):
            period = dt_s
        alpha = params[LP_ALPHA]
        e_y = hist[j, H_EY]
        res = m_ey - e_y
        e_y += alpha * res
        de_y = hist[j, H_DEY] + params[LP_BETA] / period * res
        e_psi = hist[j, H_EPSI] + alpha * (m_epsi - hist[j, H_EPSI])
        e_yl = hist[j, H_EYL] + alpha * (m_eyl - hist[j, H_EYL])
    hist[j, H_EY] = e_y
    hist[j, H_DEY] = de_y
    hist[j, H_EPSI] = e_psi
    hist[j, H_EYL] = e_yl


@numba.njit(cache=True)
def lane_estimator_fuse(state: np.ndarray, hist: np.ndarray, params: np.ndarray, dt_s: float,
                        yaw_rate_radps: float, speed_mps: float, ay_mps2: float,
                        f_valid: float, f_time_s: float, f_e_y: float, f_e_psi: float,
                        f_e_yl: float, f_e_psil: float, f_kappa: float, f_c0: float,
                        f_c1: float, f_c2: float, f_c3: float, out: np.ndarray) -> None:
    """One control step of the lane-state estimator (see the module docstring for layouts)."""
    n_hist = hist.shape[0]
    lk = params[LP_LOOKAHEAD]
    k = int(state[LS_K])
    j = k % n_hist
    hist[j, H_R] = yaw_rate_radps
    hist[j, H_VX] = speed_mps
    hist[j, H_AY] = ay_mps2 if params[LP_USE_AY] > 0.5 else math.nan
    init = state[LS_INIT] > 0.5
    if init:
        _propagate(hist, j, state[LS_EY], state[LS_DEY], state[LS_EPSI], state[LS_EYL],
                   state[LS_KAPPA], state[LS_DPSIL], lk, dt_s)
    else:
        hist[j, H_EY] = 0.0
        hist[j, H_DEY] = 0.0
        hist[j, H_EPSI] = 0.0
        hist[j, H_EYL] = 0.0
    last_t = state[LS_LAST_T]
    new = f_valid > 0.5 and not (f_time_s == last_t)
    nd = 0
    j0 = j
    if new:
        # Step of the capture time (assumed latency), limited by the stored history.
        nd = int(math.floor(params[LP_LATENCY] / dt_s + 0.5))
        if nd > k:
            nd = k
        if nd > n_hist - 1:
            nd = n_hist - 1
        j0 = (k - nd) % n_hist
        poly = nd > 0 and not (math.isnan(f_c0) or math.isnan(f_c1) or math.isnan(f_c2)
                               or math.isnan(f_c3))
        if poly:
            # Dead reckoning from the capture to now, then the lane errors of the current pose.
            px = 0.0
            py = 0.0
            ph = 0.0
            for i in range(k - nd + 1, k + 1):
                ji = i % n_hist
                jp = (i - 1) % n_hist
                r_i = hist[ji, H_R]
                vx_i = hist[ji, H_VX]
                vy_i = hist[jp, H_DEY] - vx_i * hist[jp, H_EPSI] if init else 0.0
                hm = ph + 0.5 * r_i * dt_s
                px += (vx_i * math.cos(hm) - vy_i * math.sin(hm)) * dt_s
                py += (vx_i * math.sin(hm) + vy_i * math.cos(hm)) * dt_s
                ph += r_i * dt_s
            m_ey, m_epsi, m_eyl, m_epsil, m_kappa = _lane_at_pose(f_c0, f_c1, f_c2, f_c3, px,
                                                                  py, ph, lk)
            _fuse(hist, j, state, params, init, f_time_s - last_t, dt_s, m_ey, m_epsi, m_eyl,
                  speed_mps * m_epsi)
            state[LS_DPSIL] = m_epsil - m_epsi
            state[LS_KAPPA] = m_kappa
            state[LS_LAST_T] = f_time_s
            state[LS_NFRAMES] += 1.0
            new = False
    if new:
        _fuse(hist, j0, state, params, init, f_time_s - last_t, dt_s, f_e_y, f_e_psi, f_e_yl,
              hist[j0, H_VX] * f_e_psi)  # v_y ~ 0 at start
        dpsi_l = f_e_psil - f_e_psi
        kappa = f_kappa
        for i in range(k - nd + 1, k + 1):
            jp = (i - 1) % n_hist
            _propagate(hist, i % n_hist, hist[jp, H_EY], hist[jp, H_DEY], hist[jp, H_EPSI],
                       hist[jp, H_EYL], kappa, dpsi_l, lk, dt_s)
        state[LS_DPSIL] = dpsi_l
        state[LS_KAPPA] = kappa
        state[LS_LAST_T] = f_time_s
        state[LS_NFRAMES] += 1.0
    state[LS_EY] = hist[j, H_EY]
    state[LS_DEY] = hist[j, H_DEY]
    state[LS_EPSI] = hist[j, H_EPSI]
    state[LS_EYL] = hist[j, H_EYL]
    state[LS_K] = k + 1
    out[0] = state[LS_EYL]
    out[1] = state[LS_DEY]
    out[2] = state[LS_EPSI]
    out[3] = yaw_rate_radps


class LaneStateEstimator:
    """Propagates and corrects the lane-keeping error state; see the module docstring.

    Parameters
    ----------
    lookahead_m : look-ahead distance L [m].
    settings : alpha-beta gains.
    latency_s : ASSUMED camera latency [s], [0, 1]; 0 disables the compensation.
    dt_s : control step [s] (sizes the odometry buffer; pass the one given to ``update``).
    """

    def __init__(self, lookahead_m: float, settings: EstimatorSettings = EstimatorSettings(),
                 latency_s: float = 0.0, dt_s: float = 0.01) -> None:
        self.lookahead_m = float(lookahead_m)
        self.settings = settings
        self.params = lane_estimator_params(lookahead_m, settings, latency_s)
        self.latency_s = float(latency_s)
        self.dt_s = check_range("dt_s", dt_s, 0.0, 1.0, low_open=True, context="LaneStateEstimator")
        self.reset()

    def reset(self) -> None:
        self.state = lane_estimator_state()
        self.hist = lane_estimator_history(self.latency_s, self.dt_s)
        self._out = np.zeros(4)

    @property
    def kappa(self) -> float:
        """Curvature of the last fused frame [1/m]."""
        return float(self.state[LS_KAPPA])

    @property
    def frames_fused(self) -> int:
        return int(self.state[LS_NFRAMES])

    def update(self, t_s: float, dt_s: float, frame, yaw_rate_radps: float,
               speed_mps: float, ay_mps2: float = math.nan) -> np.ndarray:
        """Advance by ``dt_s`` and fuse ``frame`` (a LaneMeasurement) if it is new.

        ``t_s`` is kept for the call signature (the kernel counts steps); ``ay_mps2`` is the
        IMU lateral acceleration (NaN: not available). Returns the state estimate
        ``[e_yL, de_y, e_psi, r]`` (a new array).
        """
        if frame is not None and frame.valid:
            c = frame.coefficients
            lane_estimator_fuse(self.state, self.hist, self.params, float(dt_s),
                                float(yaw_rate_radps), float(speed_mps), float(ay_mps2), 1.0,
                                float(frame.time_s), float(frame.e_y), float(frame.e_psi),
                                float(frame.e_yL), float(frame.e_psiL), float(frame.curvature),
                                float(c[0]), float(c[1]), float(c[2]), float(c[3]), self._out)
        else:
            nan = math.nan
            lane_estimator_fuse(self.state, self.hist, self.params, float(dt_s),
                                float(yaw_rate_radps), float(speed_mps), float(ay_mps2), 0.0,
                                nan, 0.0, 0.0, 0.0, 0.0, 0.0, nan, nan, nan, nan, self._out)
        return self._out.copy()
