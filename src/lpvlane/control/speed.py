"""Longitudinal control: roll-limited speed profile with curvature preview, and a PD controller.

The desired speed follows the paper's steady-state roll bound (eq. 2)
``V_x^d(s) <= sqrt(R(s) (K_roll - m_s g h_rc) phi_max / (m_s h_rc))`` at the local radius,
capped by a cruise speed. A backward pass over the road limits the deceleration needed to meet
the bound ahead (preview), so the car has slowed to the limit at the curve entry with a
comfortable deceleration; a forward pass limits the acceleration after it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np

from lpvlane.conventions import GRAVITY_MPS2
from lpvlane.errors import ParameterError
from lpvlane.validation import check_positive, check_range
from lpvlane.vehicle.params import VehicleParams
from lpvlane.vehicle.roll import roll_limited_speed_mps

AIR_DENSITY_KGPM3 = 1.2


@dataclass(frozen=True)
class SpeedPlanSettings:
    """Settings of the roll-limited speed profile.

    Attributes
    ----------
    roll_max_rad : allowed steady-state roll angle phi_max [rad], (0, 0.2]. Default 2 deg.
    cruise_speed_mps : speed cap outside curves [m/s], (0, 60]. Default 80 km/h.
    decel_comfort_mps2 : deceleration used for the preview (backward pass) [m/s^2], (0, 8].
    accel_comfort_mps2 : acceleration after a curve (forward pass) [m/s^2], (0, 5].
    min_speed_mps : lower floor of the profile [m/s], (0, 30].
    grid_step_m : arc-length step of the profile [m], (0, 20].
    """

    roll_max_rad: float = math.radians(2.0)
    cruise_speed_mps: float = 80.0 / 3.6
    decel_comfort_mps2: float = 1.5
    accel_comfort_mps2: float = 1.0
    min_speed_mps: float = 5.0
    grid_step_m: float = 1.0

    def __post_init__(self) -> None:
        c = "SpeedPlanSettings"
        check_range("roll_max_rad", self.roll_max_rad, 0.0, 0.2, low_open=True, context=c)
        check_range("cruise_speed_mps", self.cruise_speed_mps, 0.0, 60.0, low_open=True, context=c)
        check_range("decel_comfort_mps2", self.decel_comfort_mps2, 0.0, 8.0, low_open=True, context=c)
        check_range("accel_comfort_mps2", self.accel_comfort_mps2, 0.0, 5.0, low_open=True, context=c)
        check_range("min_speed_mps", self.min_speed_mps, 0.0, 30.0, low_open=True, context=c)
        check_range("grid_step_m", self.grid_step_m, 0.0, 20.0, low_open=True, context=c)


@dataclass(frozen=True)
class SpeedProfile:
    """Desired speed and acceleration on an arc-length grid (``s_m``, ``speed_mps``, ``accel_mps2``).

    ``roll_limit_mps`` is the unsmoothed roll bound at the local radius, kept for plots.
    """

    s_m: np.ndarray
    speed_mps: np.ndarray
    accel_mps2: np.ndarray
    roll_limit_mps: np.ndarray

    def at(self, s_m: float) -> tuple[float, float]:
        """(desired speed [m/s], desired acceleration [m/s^2]) at arc length ``s_m``."""
        s = float(s_m)
        return (interp_scalar(s, self.s_m, self.speed_mps),
                interp_scalar(s, self.s_m, self.accel_mps2))


@numba.njit(cache=True)
def interp_scalar(x: float, xp: np.ndarray, fp: np.ndarray) -> float:
    """``numpy.interp(x, xp, fp)`` for one point, with numpy's branches and arithmetic (shared
    by :meth:`SpeedProfile.at` and the compiled closed loop)."""
    n = xp.shape[0]
    if x < xp[0]:
        return fp[0]
    if x >= xp[n - 1]:
        return fp[n - 1]
    lo = 0
    hi = n - 1
    while hi - lo > 1:  # largest j with xp[j] <= x
        mid = (lo + hi) // 2
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    j = lo
    if xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    r = slope * (x - xp[j]) + fp[j]
    if math.isnan(r):
        r = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(r) and fp[j] == fp[j + 1]:
            r = fp[j]
    return r


def plan_speed(road, veh: VehicleParams, settings: SpeedPlanSettings = SpeedPlanSettings(),
               initial_speed_mps: float | None = None,
               cruise_mps: Callable[[np.ndarray], np.ndarray] | float | None = None) -> SpeedProfile:
    """Roll-limited speed profile along ``road`` (anything with ``length_m`` and ``curvature(s)``).

    ``cruise_mps`` overrides the cruise cap with a function of arc length (used to vary speed
    during data collection). ``initial_speed_mps`` starts the forward (acceleration) pass.
    """
    st = settings
    s = np.arange(0.0, road.length_m + st.grid_step_m, st.grid_step_m)
    s[-1] = min(s[-1], road.length_m)
    kappa = np.abs(np.asarray(road.curvature(s), float))
    radius = np.where(kappa > 1e-9, 1.0 / np.maximum(kappa, 1e-12), np.inf)
    roll_lim = np.asarray(roll_limited_speed_mps(veh, radius, st.roll_max_rad), float)
    if cruise_mps is None:
        cap = np.full_like(s, st.cruise_speed_mps)
    elif callable(cruise_mps):
        cap = np.asarray(cruise_mps(s), float)
    else:
        cap = np.full_like(s, check_positive("cruise_mps", cruise_mps))
    v = np.maximum(np.minimum(roll_lim, cap), st.min_speed_mps)
    ds = np.diff(s)
    # Backward pass: be able to reach every later limit with the comfortable deceleration.
    for i in range(len(s) - 2, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * st.decel_comfort_mps2 * ds[i]))
    # Forward pass: accelerate comfortably (from the initial speed if given).
    if initial_speed_mps is not None:
        v[0] = min(v[0], check_positive("initial_speed_mps", initial_speed_mps))
    for i in range(1, len(s)):
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2.0 * st.accel_comfort_mps2 * ds[i - 1]))
    accel = np.gradient(0.5 * v**2, s) if len(s) > 1 else np.zeros_like(v)
    return SpeedProfile(s, v, accel, roll_lim)


@dataclass(frozen=True)
class SpeedPDSettings:
    """PD speed controller: ``F_x = m (a_des + kp e_v + kd de_v/dt) + F_drag + F_roll``.

    Attributes
    ----------
    kp_1ps : proportional gain [1/s] (m/s^2 per m/s), (0, 20].
    kd : derivative gain [-] (m/s^2 per m/s^2), [0, 5].
    derivative_filter_s : time constant of the derivative filter [s], (0, 5].
    accel_max_mps2, decel_max_mps2 : command limits [m/s^2], (0, 15].
    feedforward : add the profile's acceleration and the resistance forces.
    """

    kp_1ps: float = 0.8
    kd: float = 0.05
    derivative_filter_s: float = 0.2
    accel_max_mps2: float = 3.0
    decel_max_mps2: float = 6.0
    feedforward: bool = True

    def __post_init__(self) -> None:
        c = "SpeedPDSettings"
        check_range("kp_1ps", self.kp_1ps, 0.0, 20.0, low_open=True, context=c)
        check_range("kd", self.kd, 0.0, 5.0, context=c)
        check_range("derivative_filter_s", self.derivative_filter_s, 0.0, 5.0, low_open=True, context=c)
        check_range("accel_max_mps2", self.accel_max_mps2, 0.0, 15.0, low_open=True, context=c)
        check_range("decel_max_mps2", self.decel_max_mps2, 0.0, 15.0, low_open=True, context=c)


#: Layouts of the PD kernel :func:`pd_force`: state and parameters.
PDS_PREV_ERR, PDS_D_ERR, PDS_HAS_PREV = range(3)
PDS_SIZE = 3
(PDP_KP, PDP_KD, PDP_TAUF, PDP_AMAX, PDP_DMAX, PDP_FF, PDP_MASS, PDP_DRAG, PDP_ROLL) = range(9)
PDP_SIZE = 9


@numba.njit(cache=True)
def pd_force(state: np.ndarray, params: np.ndarray, speed_mps: float, target_mps: float,
             target_accel_mps2: float, dt_s: float) -> float:
    """One PD step (layouts ``PDS_*``, ``PDP_*``): longitudinal force command [N]."""
    err = target_mps - speed_mps
    if state[PDS_HAS_PREV] != 0.0 and dt_s > 0:
        raw = (err - state[PDS_PREV_ERR]) / dt_s
        a = dt_s / (params[PDP_TAUF] + dt_s)
        state[PDS_D_ERR] += a * (raw - state[PDS_D_ERR])
    state[PDS_PREV_ERR] = err
    state[PDS_HAS_PREV] = 1.0
    acc = params[PDP_KP] * err + params[PDP_KD] * state[PDS_D_ERR]
    force_ff = 0.0
    if params[PDP_FF] != 0.0:
        acc += target_accel_mps2
        force_ff = params[PDP_DRAG] * speed_mps ** 2 + params[PDP_ROLL]
    acc = min(max(acc, -params[PDP_DMAX]), params[PDP_AMAX])
    return params[PDP_MASS] * acc + force_ff


class SpeedPD:
    """Discrete PD speed controller commanding the total longitudinal force [N].

    The arithmetic is the numba kernel :func:`pd_force` (shared with the compiled loop);
    ``state`` and ``params`` are its arrays.
    """

    def __init__(self, veh: VehicleParams, settings: SpeedPDSettings = SpeedPDSettings()) -> None:
        self.veh = veh
        self.settings = settings
        st = settings
        p = np.zeros(PDP_SIZE)
        p[PDP_KP], p[PDP_KD], p[PDP_TAUF] = st.kp_1ps, st.kd, st.derivative_filter_s
        p[PDP_AMAX], p[PDP_DMAX] = st.accel_max_mps2, st.decel_max_mps2
        p[PDP_FF] = 1.0 if st.feedforward else 0.0
        p[PDP_MASS] = veh.mass_kg
        p[PDP_DRAG] = 0.5 * AIR_DENSITY_KGPM3 * veh.drag_area_m2
        p[PDP_ROLL] = veh.rolling_resistance_coeff * veh.mass_kg * GRAVITY_MPS2
        self.params = p
        self.reset()

    def reset(self) -> None:
        self.state = np.zeros(PDS_SIZE)

    def resistance_n(self, speed_mps: float) -> float:
        """Drag plus rolling resistance at ``speed_mps`` [N] (for feed-forward)."""
        return float(self.params[PDP_DRAG] * speed_mps**2 + self.params[PDP_ROLL])

    def command(self, speed_mps: float, target_mps: float, target_accel_mps2: float,
                dt_s: float) -> float:
        """Longitudinal force command [N] (positive drive, negative brake)."""
        if not (math.isfinite(speed_mps) and math.isfinite(target_mps)):
            raise ParameterError("speed", (speed_mps, target_mps), "finite values [m/s]", "SpeedPD")
        return pd_force(self.state, self.params, float(speed_mps), float(target_mps),
                        float(target_accel_mps2), float(dt_s))
