"""``lpvlane validate-plant``: the plant against CommonRoad MB and against closed forms.

Peer checks (matched parameters, :func:`lpvlane.plant.commonroad_peer.matched_models`): four
manoeuvres driven open loop in steering (the same piecewise-linear road-wheel angle in both
models: both get the same steering-rate input) and with the same longitudinal acceleration
command (a speed hold or a brake pulse). Metric per signal: RMS(ours - peer) / max|peer| over
the control-rate samples, limit 0.10.

Analytic checks (lpvlane's own preset, full MF 5.2 tyre): the finite-difference linearisation
of the (v_y, r) subsystem at straight driving against the single-track matrices of
:func:`lpvlane.vehicle.lateral.lateral_matrices` (limit 2 % per entry), and the steady-state
steering and roll gradients against their closed forms (limit 2 %).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from lpvlane.conventions import GRAVITY_MPS2
from lpvlane.plant import kernel as K
from lpvlane.plant.model import VehiclePlant
from lpvlane.plant.settings import PlantSettings
from lpvlane.vehicle.lateral import lateral_matrices
from lpvlane.vehicle.params import VehicleParams, load_vehicle
from lpvlane.vehicle.roll import roll_gradient_radpmps2
from lpvlane.vehicle.tyre import TyreParams, axle_cornering_stiffness, load_tyre

PEER_LIMIT = 0.10
ANALYTIC_LIMIT = 0.02
CONTROL_DT_S = 0.01
SIGNALS: tuple[tuple[str, str], ...] = (
    ("yaw_rate", "yaw_rate_radps"), ("lateral_acceleration", "ay_mps2"),
    ("roll_angle", "roll_rad"), ("speed", "vx_mps"))


@dataclass(frozen=True)
class Manoeuvre:
    """Open-loop steering (as a rate profile) and a longitudinal acceleration law."""

    name: str
    speed_mps: float
    steer_rate_radps: np.ndarray
    accel: Callable[[float, float], float]
    description: str


def _ramp_hold(n: int, t_start: float, angle: float, rate: float) -> np.ndarray:
    t = np.arange(n) * CONTROL_DT_S
    dur = abs(angle) / rate
    out = np.where((t >= t_start - 1e-9) & (t < t_start + dur - 1e-9), math.copysign(rate, angle),
                   0.0)
    # make the ramp end exactly on ``angle`` (last partial interval)
    out[np.flatnonzero(out)[-1]] += (angle - out.sum() * CONTROL_DT_S) / CONTROL_DT_S
    return out


def _rate_from_angle(angle: np.ndarray) -> np.ndarray:
    """Steering rate per control step so the angle is piecewise linear through the samples."""
    return np.diff(angle) / CONTROL_DT_S


def steady_steer_rad(veh: VehicleParams, tyre: TyreParams, radius_m: float,
                     speed_mps: float) -> float:
    """Single-track steady steering angle L/R + K_us a_y at static axle loads."""
    fzf, fzr = veh.static_axle_loads_n
    cf = axle_cornering_stiffness(tyre, fzf / 2, fzf / 2)
    cr = axle_cornering_stiffness(tyre, fzr / 2, fzr / 2)
    k_us = veh.mass_kg / veh.wheelbase_m * (veh.lr_m / cf - veh.lf_m / cr)
    return veh.wheelbase_m / radius_m + k_us * speed_mps**2 / radius_m


def manoeuvres(veh: VehicleParams, tyre: TyreParams, quick: bool) -> list[Manoeuvre]:
    """The four peer manoeuvres (``quick`` shortens them for the tests)."""
    v60, v80 = 60 / 3.6, 80 / 3.6
    rate_max = veh.steer_rate_max_radps
    hold = lambda v_ref: (lambda t, v: 1.0 * (v_ref - v))  # noqa: E731  (P speed hold)
    out = []
    # 1. steady 80 m circle at 60 km/h
    d_circ = steady_steer_rad(veh, tyre, 80.0, v60)
    n = int((6.0 if quick else 20.0) / CONTROL_DT_S)
    out.append(Manoeuvre("steady_circle_80m_60kmh", v60, _ramp_hold(n, 0.5, d_circ, rate_max),
                         hold(v60), f"ramp to {d_circ:.4f} rad at the rate limit, hold; "
                         "P speed hold 60 km/h"))
    # 2. step steer at 80 km/h: 0.03 rad at the rate limit (75 ms ramp), constant throttle 0
    n = int((3.0 if quick else 6.0) / CONTROL_DT_S)
    out.append(Manoeuvre("step_steer_80kmh", v80, _ramp_hold(n, 0.5, 0.03, rate_max),
                         lambda t, v: 0.0, "0.03 rad at 0.4 rad/s from t = 0.5 s, coasting"))
    # 3. sine with dwell at 80 km/h, 0.7 Hz, amplitude 0.02 rad (a_y peak ~3.5 m/s^2)
    amp, f_hz, dwell = 0.02, 0.7, 0.5
    n = int((4.5 if quick else 6.0) / CONTROL_DT_S)
    t = np.arange(n + 1) * CONTROL_DT_S
    tp = t - 0.5
    period = 1.0 / f_hz
    ang = np.where(tp < 0, 0.0, amp * np.sin(2 * np.pi * f_hz * tp))
    ang = np.where((tp >= 0.75 * period) & (tp < 0.75 * period + dwell), -amp, ang)
    t3 = tp - dwell
    ang = np.where(tp >= 0.75 * period + dwell,
                   np.where(t3 < period, amp * np.sin(2 * np.pi * f_hz * t3), 0.0), ang)
    out.append(Manoeuvre("sine_with_dwell_80kmh", v80, _rate_from_angle(ang), hold(v80),
                         f"{amp} rad, {f_hz} Hz, {dwell} s dwell from t = 0.5 s; P speed hold"))
    # 4. braking in a turn: steady on the 80 m circle at 60 km/h, then -3 m/s^2 for 2.5 s
    n = int(6.5 / CONTROL_DT_S)
    t_brake = 3.0

    def brake(t: float, v: float) -> float:
        if t < t_brake:
            return 1.0 * (v60 - v)
        return -3.0 if t < t_brake + 2.5 else 0.0

    out.append(Manoeuvre("braking_in_turn_60kmh", v60, _ramp_hold(n, 0.3, d_circ, rate_max),
                         brake, f"circle steering {d_circ:.4f} rad, -3 m/s^2 from t = 3 s "
                         "for 2.5 s"))
    return out


def run_ours(veh: VehicleParams, tyre: TyreParams, settings: PlantSettings,
             man: Manoeuvre):
    """Run lpvlane's plant on a manoeuvre (steering rate input, a*m as force command)."""
    pl = VehiclePlant(veh, tyre, settings)
    pl.reset(speed_mps=man.speed_mps)
    rates = man.steer_rate_radps

    def inputs(t: float, ro) -> tuple[float, float]:
        k = min(int(round(t / CONTROL_DT_S)), len(rates) - 1)
        return float(rates[k]), veh.mass_kg * man.accel(t, ro.vx_mps)

    return pl.simulate(inputs, len(rates) * CONTROL_DT_S, CONTROL_DT_S)


def _metric(ours: np.ndarray, peer: np.ndarray) -> float:
    n = min(len(ours), len(peer))
    peak = float(np.max(np.abs(peer[:n])))
    return float(np.sqrt(np.mean((ours[:n] - peer[:n]) ** 2)) / max(peak, 1e-12))


def _diagnose(signal: str, ours: np.ndarray, peer: np.ndarray) -> str:
    """Classify a failing row: steady-state offset (parameter match) or transient (model)."""
    n = min(len(ours), len(peer))
    tail = slice(int(0.8 * n), n)
    peak = max(float(np.max(np.abs(peer[:n]))), 1e-12)
    ss = abs(float(np.mean(ours[tail]) - np.mean(peer[tail]))) / peak
    if ss > 0.05:
        return (f"steady-state offset {ss:.1%} of peak: the parameter match (stiffness/loads) "
                f"differs for {signal}")
    return (f"steady states agree ({ss:.1%}); the difference is transient: model structure "
            "(MB's compliant suspension and unsprung roll vs lpvlane's 1-DOF roll and lagged "
            "load transfer)")


def peer_checks(quick: bool = False) -> tuple[list[dict], dict]:
    """Rows of the peer comparison and timing information."""
    from lpvlane.plant.commonroad_peer import matched_models, run_peer

    veh, tyre, settings, p = matched_models()
    rows, info = [], {"peer_wall_s": 0.0, "peer_sim_s": 0.0}
    for man in manoeuvres(veh, tyre, quick):
        ours = run_ours(veh, tyre, settings, man)
        peer = run_peer(p, man.speed_mps, man.steer_rate_radps, man.accel, CONTROL_DT_S)
        info["peer_wall_s"] += peer.wall_s
        info["peer_sim_s"] += len(man.steer_rate_radps) * CONTROL_DT_S
        for sig, col in SIGNALS:
            a, b = ours[col], peer.result[col]
            val = _metric(a, b)
            row = {"check": man.name, "signal": sig, "value": val, "limit": PEER_LIMIT,
                   "pass": bool(val <= PEER_LIMIT), "peak_peer": float(np.max(np.abs(b)))}
            if not row["pass"]:
                row["diagnosis"] = _diagnose(sig, a, b)
            rows.append(row)
    return rows, info


# ----------------------------------------------------------------------------- analytic
def linearised_vy_r(pl: VehiclePlant, speed_mps: float, eps: float = 1e-5
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(v_y, r) dynamics of the plant linearised about straight driving: (A, B) for delta.

    Central finite differences of the right-hand side over (v_y, r, omega_1..4) and delta.
    The wheel-spin states are much faster (eigenvalues ~ -R^2 C_kappa / (I_w V), a few hundred
    1/s) and are eliminated quasi-statically (Schur complement). Freezing them instead would
    add a spurious yaw damping: a yaw rate changes left/right wheel speeds, hence slip ratios
    and a longitudinal-force yaw moment that the free-rolling wheels remove within ms.
    """
    pl.reset(speed_mps=speed_mps)
    x0 = pl.state.x
    p, c = pl.params_vector, pl.tyre.as_array()
    dx, aux = np.zeros(K.N_STATES), np.zeros(K.AUX_SIZE)
    slow = [K.S_VY, K.S_R]
    fast = [K.S_OMEGA + i for i in range(4)]
    rows = slow + fast

    def f(x: np.ndarray) -> np.ndarray:
        K.rhs(x, 0.0, 0.0, p, c, dx, aux, False)
        return dx[rows].copy()

    cols = []
    for j in rows + [K.S_DELTA]:
        h = eps * (1.0 if j in slow or j == K.S_DELTA else max(1.0, abs(x0[j])))
        xp, xm = x0.copy(), x0.copy()
        xp[j] += h
        xm[j] -= h
        cols.append((f(xp) - f(xm)) / (2 * h))
    jac = np.column_stack(cols)
    ns = len(slow)
    a_ss, a_sf = jac[:ns, :ns], jac[:ns, ns:-1]
    a_fs, a_ff = jac[ns:, :ns], jac[ns:, ns:-1]
    b_s, b_f = jac[:ns, -1:], jac[ns:, -1:]
    sol = np.linalg.solve(a_ff, np.hstack([a_fs, b_f]))
    a_red = a_ss - a_sf @ sol[:, :ns]
    b_red = b_s - a_sf @ sol[:, ns:]
    return a_red, b_red


def _steady_state(pl: VehiclePlant, speed: float, steer: float, t_end: float) -> dict:
    pl.reset(speed_mps=speed)
    ro = None
    for _ in range(int(t_end / CONTROL_DT_S)):
        fx = pl.vehicle.mass_kg * 2.0 * (speed - (ro.vx_mps if ro else speed))
        ro = pl.step(steer, fx, CONTROL_DT_S)
    return {"ay": ro.ay_mps2, "r": ro.yaw_rate_radps, "vx": ro.vx_mps, "phi": ro.roll_rad,
            "delta": ro.steer_rad}


def analytic_checks(quick: bool = False) -> list[dict]:
    """Linearisation and steady-state gradient rows on lpvlane's own preset (MF 5.2 tyre)."""
    veh = load_vehicle("bmw_320i", drag_area_m2=0.0, rolling_resistance_coeff=0.0)
    tyre = load_tyre(veh.tyre)
    rows = []
    speed = 20.0
    pl = VehiclePlant(veh, tyre, PlantSettings(tyre_relaxation=False, log=False))
    a_fd, b_fd = linearised_vy_r(pl, speed)
    ro = pl.reset(speed_mps=speed)
    a, b, _ = lateral_matrices(veh, speed, ro.cf_axle_nprad, ro.cr_axle_nprad)
    a_ref = np.array([[a[1, 1], a[1, 3] - speed], [a[3, 1], a[3, 3]]])
    b_ref = np.array([[b[1, 0]], [b[3, 0]]])
    err = max(float(np.max(np.abs(a_fd - a_ref) / np.abs(a_ref))),
              float(np.max(np.abs(b_fd - b_ref) / np.abs(b_ref))))
    rows.append({"check": "linearisation_20mps", "signal": "(v_y, r) A and B entries",
                 "value": err, "limit": ANALYTIC_LIMIT, "pass": bool(err <= ANALYTIC_LIMIT)})

    # steady-state gradients from two small steering angles (differences cancel offsets)
    pl = VehiclePlant(veh, tyre, PlantSettings(log=False))
    t_end = 6.0 if quick else 10.0
    s1 = _steady_state(pl, speed, 0.004, t_end)
    s2 = _steady_state(pl, speed, 0.008, t_end)
    d_ay = s2["ay"] - s1["ay"]
    net = lambda s: s["delta"] - veh.wheelbase_m * s["r"] / s["vx"]  # noqa: E731
    k_meas = (net(s2) - net(s1)) / d_ay
    cf, cr = ro.cf_axle_nprad, ro.cr_axle_nprad
    k_cf = veh.mass_kg / veh.wheelbase_m * (veh.lr_m / cf - veh.lf_m / cr)
    # K_us is small for this car (nearly neutral), so it is compared as part of the steady
    # steering gradient d(delta)/d(a_y) = L / V^2 + K_us, whose relative error is reported.
    grad_ref = veh.wheelbase_m / speed**2 + k_cf
    err_us = abs(k_meas - k_cf) / grad_ref
    rows.append({"check": "understeer_gradient_20mps", "signal":
                 f"K_us {k_meas:.3e} vs {k_cf:.3e} rad/(m/s^2), rel. to L/V^2+K_us",
                 "value": err_us, "limit": ANALYTIC_LIMIT, "pass": bool(err_us <= ANALYTIC_LIMIT)})
    g_meas = (s2["phi"] - s1["phi"]) / d_ay
    g_cf = roll_gradient_radpmps2(veh)
    err_roll = abs(g_meas - g_cf) / g_cf
    rows.append({"check": "roll_gradient_20mps", "signal":
                 f"roll gradient {g_meas:.4e} vs {g_cf:.4e} rad/(m/s^2)",
                 "value": err_roll, "limit": ANALYTIC_LIMIT,
                 "pass": bool(err_roll <= ANALYTIC_LIMIT)})
    return rows


def validate_plant(quick: bool = False) -> dict:
    """All rows, ``all_pass`` and timing info."""
    rows, info = peer_checks(quick)
    rows += analytic_checks(quick)
    return {"rows": rows, "all_pass": all(r["pass"] for r in rows), "quick": quick,
            "info": info, "gravity_mps2": GRAVITY_MPS2}


def format_table(report: dict) -> str:
    """Plain-text table of the rows."""
    lines = [f"{'check':28s} {'signal':62s} {'value':>9s} {'limit':>6s}  result"]
    for r in report["rows"]:
        lines.append(f"{r['check']:28s} {r['signal']:62s} {r['value']:9.4f} {r['limit']:6.2f}  "
                     f"{'pass' if r['pass'] else 'FAIL'}")
        if "diagnosis" in r:
            lines.append(f"    diagnosis: {r['diagnosis']}")
    lines.append("all checks pass" if report["all_pass"] else "SOME CHECKS FAIL")
    return "\n".join(lines)


def cli_validate_plant(args) -> int:
    """Entry point of ``lpvlane validate-plant [--json FILE] [--quick]``."""
    report = validate_plant(bool(getattr(args, "quick", False)))
    print("peer metric: RMS(lpvlane - CommonRoad MB) / max|MB|; analytic: relative error")
    print(format_table(report))
    path = getattr(args, "json", None)
    if path:
        from lpvlane.atomic import atomic_write_text

        text = json.dumps({"rows": report["rows"], "all_pass": report["all_pass"]}, indent=2)
        atomic_write_text(path, text)
    return 0 if report["all_pass"] else 1
