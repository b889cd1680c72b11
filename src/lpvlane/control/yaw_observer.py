"""Yaw-rate disturbance observer on the steering (a design's own loop element, issue #10).

Why. The curvature feed-forward steers the equilibrium of the scheduled model with the
ESTIMATED axle stiffness, which the stiffness estimator corrects only in steady cornering
(``control/stiffness.py``). Tyres softer than the estimate leave the car behind the lane on
every curve entry until then; on R = 80 m with 20 % softer tyres the entry error moves by about
the same -52 to -59 mm for every controller (docs/synthesis.md section 15). The observer sees
that deficit within a few tenths of a second through the undelayed IMU yaw rate.

Model. A 2-state single-track model ``(v_y, r)`` with the scheduled stiffness (``theta``:
``V_x``, ``2C_f``, ``2C_r``), the DESIGN vehicle's mass, yaw inertia and axle distances (the
controller's own, as in its LPV model: a payload is a disturbance it must see, not a
parameter it is told), driven by the applied steering through the design's first-order
actuator lag (4 explicit Euler sub-steps per control step). It has no road input: on the design model it reproduces the measured yaw rate exactly,
so the correction vanishes there. Correction, every control step::

    d  <- d + dt/(tau + dt) (r_model - r_meas - d)          (low-passed yaw deficit)
    rf <- rf + dt/(tau + dt) (r_model - rf)                 (low-passed model yaw rate)
    q  = |d| / |rf|,  w = clip((q - band) / band, 0, 1)      (soft dead band)
    delta_obs = clip(gain * w * d / g_ss(theta), +- authority |rf| / |g_ss|)

``g_ss`` the model's steady yaw-rate gain ``r / delta``; ``gain = 1`` is the correction that
gives the plant the model's steady yaw rate. The dead band ignores the 1-2 % by which the
linear model's yaw response differs from the full vehicle on every nominal curve. The
correction closes a positive loop through the plant (of gain ~ ``gain * q``), so it is capped
at ``authority`` of the model's yaw rate. Session 12's law (``gain * (|d| - band |rf|)``,
gain 2.5, no cap, and the model built from the SIMULATED vehicle) diverged with a boot
payload once the model was the design vehicle's (docs/synthesis.md section 16); the observer
is therefore opt-in (``[synthesis] robust_yaw_observer_gain``).

Numba kernels (shared by both loops)
------------------------------------
* ``yaw_observer_correction(state, params, theta, r_meas, dt) -> float`` [rad]: updates the
  filters from the model state at this step and returns ``delta_obs``.
* ``yaw_observer_propagate(state, params, theta, steer_rad, dt)``: advances the model by one
  control step with the steering command actually applied.

``state`` (YO_SIZE,) ``[v_y, r, delta_act, d, rf, steps]``; ``params`` (YP_SIZE,) ``[m, I_z,
l_f, l_r, tau_actuator, tau, gain, dead_band, authority]`` (:func:`yaw_observer_params`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numba
import numpy as np

from lpvlane.errors import ParameterError
from lpvlane.synthesis.ffloop import check_yaw_observer_entry as check_entry

YO_VY, YO_R, YO_DA, YO_D, YO_RF, YO_N = range(6)
YO_SIZE = 6
YP_M, YP_IZ, YP_LF, YP_LR, YP_TAUA, YP_TAU, YP_GAIN, YP_BAND, YP_CAP = range(9)
YP_SIZE = 9


def checked_entry(entry: object, context: str = "yaw observer") -> dict:
    """The validated entry (:func:`lpvlane.synthesis.ffloop.check_yaw_observer_entry`), which
    must carry its ``model``: the DESIGN vehicle's mass, yaw inertia, axle distances and
    actuator lag (:func:`lpvlane.control.lateral.design_loop_elements` fills them from
    controller.json). Never the simulated plant's: a controller does not know its payload."""
    e = check_entry(entry, context)
    if "model" not in e:
        raise ParameterError("yaw_observer.model", None,
                             "the design vehicle's mass_kg, yaw_inertia_kgm2, lf_m, lr_m and "
                             "actuator_tau_s (design_loop_elements fills them from "
                             "controller.json vehicle / settings)", context)
    return e


def yaw_observer_params(entry: Mapping) -> np.ndarray:
    """Kernel parameters for an entry with its model (:func:`checked_entry`)."""
    e = checked_entry(entry)
    m = e["model"]
    p = np.zeros(YP_SIZE)
    p[YP_M], p[YP_IZ] = m["mass_kg"], m["yaw_inertia_kgm2"]
    p[YP_LF], p[YP_LR] = m["lf_m"], m["lr_m"]
    p[YP_TAUA] = max(m["actuator_tau_s"], 1e-3)
    p[YP_TAU], p[YP_GAIN], p[YP_BAND] = e["tau_s"], e["gain"], e["dead_band_rel"]
    p[YP_CAP] = e["authority_rel"]
    return p


def yaw_observer_state() -> np.ndarray:
    """A fresh observer state (model at rest)."""
    return np.zeros(YO_SIZE)


@numba.njit(cache=True)
def _model(params: np.ndarray, theta: np.ndarray):
    v = max(theta[0], 0.1)
    cf = theta[1]
    cr = theta[3]
    m = params[YP_M]
    iz = params[YP_IZ]
    lf = params[YP_LF]
    lr = params[YP_LR]
    a11 = -(cf + cr) / (m * v)
    a12 = (-lf * cf + lr * cr) / (m * v) - v
    a21 = (-lf * cf + lr * cr) / (iz * v)
    a22 = -(lf * lf * cf + lr * lr * cr) / (iz * v)
    b1 = cf / m
    b2 = lf * cf / iz
    return a11, a12, a21, a22, b1, b2


@numba.njit(cache=True)
def yaw_observer_correction(state: np.ndarray, params: np.ndarray, theta: np.ndarray,
                            r_meas: float, dt: float) -> float:
    """Update the filters and return the steering correction [rad] (module docstring)."""
    a11, a12, a21, a22, b1, b2 = _model(params, theta)
    a = dt / (params[YP_TAU] + dt)
    if state[YO_N] > 2.0 and math.isfinite(r_meas):
        state[YO_D] += a * ((state[YO_R] - r_meas) - state[YO_D])
    state[YO_RF] += a * (state[YO_R] - state[YO_RF])
    det = a11 * a22 - a12 * a21
    if det == 0.0:
        return 0.0
    # steady yaw gain r / delta = -(A^-1 B)_r
    g = -(-a21 * b1 + a11 * b2) / det
    if not (math.isfinite(g) and abs(g) > 1e-6):
        return 0.0
    # soft dead band on the relative deficit q = |d| / |rf|: no correction up to the band,
    # the full one (d / g, exactly what makes the model's steady yaw rate the plant's) from
    # twice the band on, linear in between. The correction closes a positive loop of gain
    # ~ gain * q through the plant; the authority cap keeps it below 1 for ANY mismatch (a
    # gain > 1 on the excess over the band diverged with a 300 kg boot payload).
    rf = abs(state[YO_RF])
    mag = abs(state[YO_D])
    band = params[YP_BAND] * rf
    if mag <= band or rf <= 0.0:
        return 0.0
    w = 1.0 if band <= 0.0 else min((mag - band) / band, 1.0)
    du = params[YP_GAIN] * w * state[YO_D] / g
    cap = params[YP_CAP] * rf / abs(g)
    if abs(du) > cap:
        du = math.copysign(cap, du)
    return du if math.isfinite(du) else 0.0


@numba.njit(cache=True)
def yaw_observer_propagate(state: np.ndarray, params: np.ndarray, theta: np.ndarray,
                           steer_rad: float, dt: float) -> None:
    """Advance the model one control step with the applied steering command."""
    a11, a12, a21, a22, b1, b2 = _model(params, theta)
    h = 0.25 * dt
    tau_a = params[YP_TAUA]
    cmd = steer_rad if math.isfinite(steer_rad) else state[YO_DA]
    for _ in range(4):
        state[YO_DA] += h / tau_a * (cmd - state[YO_DA])
        dvy = a11 * state[YO_VY] + a12 * state[YO_R] + b1 * state[YO_DA]
        dr = a21 * state[YO_VY] + a22 * state[YO_R] + b2 * state[YO_DA]
        state[YO_VY] += h * dvy
        state[YO_R] += h * dr
    if not (math.isfinite(state[YO_VY]) and math.isfinite(state[YO_R])):
        for i in range(YO_SIZE):
            state[i] = 0.0
    state[YO_N] += 1.0
