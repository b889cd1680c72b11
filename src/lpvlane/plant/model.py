"""Nonlinear full-vehicle plant: Python front end of the compiled kernel.

:class:`VehiclePlant` holds the state, calls :func:`lpvlane.plant.kernel.integrate` once per
control step (all substeps in one compiled call), returns a cheap :class:`Readout`, logs rows
into a :class:`~lpvlane.plant.result.SimResultBuilder` and turns kernel status codes into
:class:`~lpvlane.errors.SimulationError` that carry the log up to the failure.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from lpvlane.conventions import GRAVITY_MPS2
from lpvlane.errors import ParameterError, SimulationError
from lpvlane.plant import kernel as K
from lpvlane.plant.result import SimResult, SimResultBuilder
from lpvlane.plant.settings import PlantSettings
from lpvlane.validation import check_positive
from lpvlane.vehicle.params import VehicleParams, load_vehicle
from lpvlane.vehicle.tyre import TyreParams, load_tyre

WHEELS: tuple[str, ...] = ("fl", "fr", "rl", "rr")


_LANES: list[int] = []


def tyre_lanes() -> int:
    """Lanes (4 or 8) of the plant's four-tyre call, the faster on this machine.

    ``forces_combined4`` loops over a run-time number of lanes so that LLVM vectorises it; on
    AVX-512 hosts it may pick 8 doubles per vector, and a 4-trip loop then runs in the scalar
    remainder (3.4x slower on the development machine, an AMD EPYC znver4). The plant then
    evaluates the four wheels twice in 8 lanes (identical results, extra lanes discarded).
    Chosen once per process by timing both (CPU time, ~5 ms); ``LPVLANE_TYRE_LANES=4|8``
    overrides.
    """
    if _LANES:
        return _LANES[0]
    env = os.environ.get("LPVLANE_TYRE_LANES", "")
    if env:
        if env not in ("4", "8"):
            raise ParameterError("LPVLANE_TYRE_LANES", env, "4 or 8")
        _LANES.append(int(env))
        return _LANES[0]
    from lpvlane.vehicle.tyre import load_tyre

    c = load_tyre().as_array()
    times = {}
    for nl in (4, 8, 4, 8):
        t0 = time.process_time()
        K.time_tyre_lanes(c, nl, 2000)
        dt = time.process_time() - t0
        times[nl] = min(dt, times.get(nl, math.inf))
    _LANES.append(8 if times[8] < 0.8 * times[4] else 4)
    return _LANES[0]


def pack_params(veh: VehicleParams, tyre: TyreParams, settings: PlantSettings) -> np.ndarray:
    """Parameter vector of the kernel (layout :data:`lpvlane.plant.kernel.PARAM_NAMES`)."""
    p = np.zeros(K.N_PARAMS)
    m_u = veh.mass_kg - veh.sprung_mass_kg
    share = (veh.lr_m / veh.wheelbase_m if settings.unsprung_front_share is None
             else settings.unsprung_front_share)
    m_uf, m_ur = share * m_u, (1.0 - share) * m_u
    g = GRAVITY_MPS2
    relax = (settings.tyre_relaxation and tyre.RELAX_LAT_M > 0.0 and tyre.RELAX_LONG_M > 0.0)
    vals = {
        "m": veh.mass_kg, "iz": veh.yaw_inertia_kgm2, "lf": veh.lf_m, "lr": veh.lr_m,
        "tf": veh.track_front_m, "tr": veh.track_rear_m, "h_cg": veh.cg_height_m,
        "m_s": veh.sprung_mass_kg, "h_rc": veh.h_rc_m, "h_ra": veh.roll_center_height_m,
        "k_roll_f": veh.roll_stiffness_front_nmprad, "k_roll_r": veh.roll_stiffness_rear_nmprad,
        "c_roll": veh.roll_damping_nmsprad, "ix_axis": veh.roll_inertia_axis_kgm2,
        "r_w": veh.wheel_radius_m, "i_w": veh.wheel_inertia_kgm2,
        "steer_max": veh.steer_max_rad, "steer_rate_max": veh.steer_rate_max_radps,
        "tau_steer": veh.steer_time_constant_s, "brake_front": veh.brake_front_share,
        "drive_front": veh.drive_front_share,
        "drag_coeff": 0.5 * settings.air_density_kgpm3 * veh.drag_area_m2,
        "f_rr": veh.rolling_resistance_coeff, "m_uf": m_uf, "m_ur": m_ur,
        "h_u": (veh.wheel_radius_m if settings.unsprung_cg_height_m is None
                else settings.unsprung_cg_height_m),
        # sprung mass at l_f/l_r from the axles, unsprung masses on the axles
        "fz_f0": veh.sprung_mass_kg * g * veh.lr_m / veh.wheelbase_m + m_uf * g,
        "fz_r0": veh.sprung_mass_kg * g * veh.lf_m / veh.wheelbase_m + m_ur * g,
        "sigma_y": tyre.RELAX_LAT_M if relax else 1.0,
        "sigma_x": tyre.RELAX_LONG_M if relax else 1.0,
        "tau_lt": settings.load_transfer_time_constant_s,
        "steer_mode": 0.0 if settings.steer_input == "angle" else 1.0,
        "v_eps": settings.slip_speed_floor_mps, "min_speed": settings.min_speed_mps,
        "max_roll": settings.max_abs_roll_rad, "max_yaw_rate": settings.max_abs_yaw_rate_radps,
        "max_sideslip": settings.max_abs_sideslip_rad, "g": g, "relax": 1.0 if relax else 0.0,
        "tyre_lanes": float(tyre_lanes()),
    }
    for name, value in vals.items():
        p[K.PARAM_NAMES.index(name)] = value
    return p


@dataclass(frozen=True, slots=True)
class Readout:
    """What the controller "measures" at the end of a step (wheel order FL, FR, RL, RR)."""

    t_s: float
    x_m: float
    y_m: float
    psi_rad: float
    vx_mps: float
    vy_mps: float
    yaw_rate_radps: float
    ax_mps2: float
    ay_mps2: float
    roll_rad: float
    roll_rate_radps: float
    steer_rad: float
    steer_rate_radps: float
    fz_n: np.ndarray
    alpha_rad: np.ndarray
    kappa: np.ndarray
    cf_axle_nprad: float
    cr_axle_nprad: float


@dataclass(frozen=True)
class PlantState:
    """A snapshot of the plant: time and the full state vector (layout ``STATE_NAMES``)."""

    t_s: float
    x: np.ndarray

    def copy(self) -> "PlantState":
        return PlantState(self.t_s, self.x.copy())

    def __getitem__(self, name: str) -> float:
        return float(self.x[K.STATE_NAMES.index(name)])

    def as_dict(self) -> dict[str, float]:
        return {n: float(v) for n, v in zip(K.STATE_NAMES, self.x)}


_STATE_LOG = ("x_m", "y_m", "psi_rad", "vx_mps", "vy_mps", "yaw_rate_radps", "roll_rad",
              "roll_rate_radps", "steer_rad")
_AUX_LOG = (tuple(f"fz_{w}_n" for w in WHEELS) + tuple(f"alpha_{w}_rad" for w in WHEELS)
            + tuple(f"kappa_{w}" for w in WHEELS) + tuple(f"fx_{w}_n" for w in WHEELS)
            + tuple(f"fy_{w}_n" for w in WHEELS)
            + ("ax_mps2", "ay_mps2", "cf_axle_nprad", "cr_axle_nprad", "steer_rate_radps"))
_STATE_IDX = np.array([K.STATE_NAMES.index(n) for n in _STATE_LOG]
                      + [K.S_OMEGA + i for i in range(4)])
_AUX_IDX = np.array([K.AUX_NAMES.index(n) for n in _AUX_LOG])


class VehiclePlant:
    """Nonlinear four-wheel vehicle with roll, load transfer and MF 5.2 tyres.

    Parameters
    ----------
    vehicle : VehicleParams
    tyre : TyreParams
        The same coefficient set on all four wheels (mirrored on the right).
    settings : PlantSettings
    """

    def __init__(self, vehicle: VehicleParams, tyre: TyreParams,
                 settings: PlantSettings = PlantSettings()) -> None:
        self.vehicle = vehicle
        self.tyre = tyre
        self.settings = settings
        self._p = pack_params(vehicle, tyre, settings)
        self._c = tyre.as_array()
        self._method = 0 if settings.integrator == "rk4" else 1
        self._work = np.zeros((6, K.N_STATES))
        self._aux = np.zeros(K.AUX_SIZE)
        self._dx = np.zeros(K.N_STATES)
        self._x = np.zeros(K.N_STATES)
        self._t = 0.0
        self._last_cmd = (0.0, 0.0)
        cmd_name = "steer_cmd_rad" if settings.steer_input == "angle" else "steer_cmd_radps"
        self.log_names: tuple[str, ...] = (("t_s",) + _STATE_LOG
                                           + tuple(f"omega_{w}_radps" for w in WHEELS)
                                           + _AUX_LOG + (cmd_name, "fx_cmd_n"))
        self._log: SimResultBuilder | None = None
        self.reset()

    # ------------------------------------------------------------------ state handling
    @property
    def state(self) -> PlantState:
        """Copy of the current state."""
        return PlantState(self._t, self._x.copy())

    @state.setter
    def state(self, value: PlantState) -> None:
        x = np.asarray(value.x, float)
        if x.shape != (K.N_STATES,) or not np.all(np.isfinite(x)):
            raise ParameterError("state.x", x.shape, f"{K.N_STATES} finite values")
        self._x = x.copy()
        self._t = float(value.t_s)

    @property
    def time_s(self) -> float:
        return self._t

    @property
    def params_vector(self) -> np.ndarray:
        """Copy of the kernel parameter vector (for diagnostics and linearisation)."""
        return self._p.copy()

    def reset(self, x_m: float = 0.0, y_m: float = 0.0, psi_rad: float = 0.0,
              speed_mps: float = 20.0, t_s: float = 0.0) -> Readout:
        """Straight, steady driving: wheels rolling freely, static loads, no roll; new log."""
        v = check_positive("speed_mps", speed_mps, context="VehiclePlant.reset")
        if v < self.settings.min_speed_mps:
            raise ParameterError("speed_mps", speed_mps,
                                 f">= min_speed_mps = {self.settings.min_speed_mps} m/s")
        x = np.zeros(K.N_STATES)
        x[K.S_X], x[K.S_Y], x[K.S_PSI], x[K.S_VX] = x_m, y_m, psi_rad, v
        x[K.S_OMEGA:K.S_OMEGA + 4] = v / self.vehicle.wheel_radius_m
        self._x = x
        self._t = float(t_s)
        self._last_cmd = (0.0, 0.0)
        self._log = SimResultBuilder(self.log_names, 4096) if self.settings.log else None
        ro = self._readout(0.0, 0.0)
        return ro

    # ------------------------------------------------------------------ stepping
    def _readout(self, steer: float, fx: float, log: bool = True) -> Readout:
        x, aux = self._x, self._aux
        K.readout(x, steer, fx, self._p, self._c, self._dx, aux)
        if log and self._log is not None:
            row = np.empty(len(self.log_names))
            row[0] = self._t
            n_s = len(_STATE_IDX)
            row[1:1 + n_s] = x[_STATE_IDX]
            row[1 + n_s:1 + n_s + len(_AUX_IDX)] = aux[_AUX_IDX]
            row[-2], row[-1] = steer, fx
            self._log.append_array(row)
        return Readout(
            self._t, x[K.S_X], x[K.S_Y], x[K.S_PSI], x[K.S_VX], x[K.S_VY], x[K.S_R],
            aux[K.A_AX], aux[K.A_AY], x[K.S_PHI], x[K.S_PHID], x[K.S_DELTA], aux[K.A_SRATE],
            aux[K.A_FZ:K.A_FZ + 4].copy(), aux[K.A_ALPHA:K.A_ALPHA + 4].copy(),
            aux[K.A_KAPPA:K.A_KAPPA + 4].copy(), aux[K.A_CF], aux[K.A_CR])

    def _substeps(self, duration_s: float) -> int:
        dt = self.settings.dt_s
        n = round(duration_s / dt)
        if n < 1 or abs(n * dt - duration_s) > 1e-9 * max(1.0, duration_s):
            raise ParameterError("duration_s", duration_s,
                                 f"a positive integer multiple of dt_s = {dt} s")
        return int(n)

    def step(self, steer_cmd_rad: float, fx_cmd_n: float, duration_s: float) -> Readout:
        """Hold the inputs for ``duration_s`` (integrated in one compiled call); read out.

        Raises
        ------
        SimulationError
            Non-finite input, speed below ``min_speed_mps`` or a diverging state; the plant
            stays at the last good state and ``err.result`` holds the log up to it.
        """
        n = self._substeps(duration_s)
        for name, val in (("steering command", steer_cmd_rad),
                          ("longitudinal force command", fx_cmd_n)):
            if not math.isfinite(val):
                raise SimulationError(f"non-finite {name} {val}", self._t, self.result())
        steer, fx = float(steer_cmd_rad), float(fx_cmd_n)
        status, done = K.integrate(self._x, steer, fx, n, self.settings.dt_s, self._method,
                                   self._p, self._c, self._work, self._aux)
        self._t += done * self.settings.dt_s
        self._last_cmd = (steer, fx)
        if status != K.OK:
            self._readout(steer, fx)
            t_fail = self._t + self.settings.dt_s
            raise SimulationError(self._failure_message(status, self._work[4]), t_fail,
                                  self.result(stop_reason=f"status {status}"))
        return self._readout(steer, fx)

    def _failure_message(self, status: int, xbad: np.ndarray) -> str:
        s = self.settings
        if status == K.ERR_SPEED:
            return (f"speed {xbad[K.S_VX]:.3g} m/s below the minimum {s.min_speed_mps:.3g} m/s")
        if status == K.ERR_NONFINITE:
            bad = [K.STATE_NAMES[j] for j in range(len(xbad)) if not math.isfinite(xbad[j])]
            return f"state diverged: non-finite {', '.join(bad)}"
        if status == K.ERR_ROLL:
            return (f"state diverged: |roll| = {abs(xbad[K.S_PHI]):.3g} rad exceeds "
                    f"max_abs_roll_rad = {s.max_abs_roll_rad:.3g} rad")
        if status == K.ERR_YAW:
            return (f"state diverged: |yaw rate| = {abs(xbad[K.S_R]):.3g} rad/s exceeds "
                    f"max_abs_yaw_rate_radps = {s.max_abs_yaw_rate_radps:.3g} rad/s")
        beta = math.atan2(xbad[K.S_VY], xbad[K.S_VX])
        return (f"state diverged: |side slip| = {abs(beta):.3g} rad exceeds "
                f"max_abs_sideslip_rad = {s.max_abs_sideslip_rad:.3g} rad (spin-out)")

    def result(self, **meta: object) -> SimResult | None:
        """The log so far (None if logging is off)."""
        if self._log is None:
            return None
        md = {"vehicle": self.vehicle.name, "tyre": self.tyre.name,
              "load_model": self.tyre.load_model, "dt_s": self.settings.dt_s,
              "integrator": self.settings.integrator}
        md.update(meta)
        return self._log.finish(md)

    # ------------------------------------------------------------------ convenience runs
    def simulate(self, inputs: Callable[[float, Readout], tuple[float, float]]
                 | tuple[np.ndarray, np.ndarray], duration_s: float,
                 control_dt_s: float = 0.01) -> SimResult:
        """Run from the current state and return the log of this run.

        ``inputs`` is either a function ``(t_s, readout) -> (steer_cmd, fx_cmd_n)`` called at
        the control rate, or a pair of arrays (steering, force) at the control rate; arrays go
        through the fully compiled loop :func:`lpvlane.plant.kernel.simulate_open_loop`.
        """
        n_ctrl = round(duration_s / control_dt_s)
        n_sub = self._substeps(control_dt_s)
        if callable(inputs):
            self._log = SimResultBuilder(self.log_names, n_ctrl + 1)
            ro = self._readout(*self._last_cmd)
            for _ in range(n_ctrl):
                steer, fx = inputs(self._t, ro)
                ro = self.step(steer, fx, control_dt_s)
            return self.result()  # type: ignore[return-value]
        steer_arr = np.ascontiguousarray(inputs[0], float)
        fx_arr = np.ascontiguousarray(inputs[1], float)
        if steer_arr.shape != fx_arr.shape or steer_arr.ndim != 1 or len(steer_arr) < n_ctrl:
            raise ParameterError("inputs", (steer_arr.shape, fx_arr.shape),
                                 f"two 1-D arrays of >= {n_ctrl} control steps")
        steer_arr, fx_arr = steer_arr[:n_ctrl], fx_arr[:n_ctrl]
        bad = np.flatnonzero(~(np.isfinite(steer_arr) & np.isfinite(fx_arr)))
        n_ok = int(bad[0]) if bad.size else n_ctrl
        log = np.empty((n_ctrl + 1, K.N_STATES + K.N_AUX))
        status, done = K.OK, 0
        if n_ok > 0:
            status, done = K.simulate_open_loop(self._x, steer_arr[:n_ok], fx_arr[:n_ok], n_sub,
                                                self.settings.dt_s, self._method, self._p,
                                                self._c, log)
        t0 = self._t
        self._t = t0 + done * control_dt_s
        res = self._log_to_result(log[: done + 1], t0, control_dt_s, steer_arr, fx_arr)
        if status != K.OK:
            raise SimulationError(self._failure_message(status, self._x), self._t, res)
        if n_ok < n_ctrl:
            raise SimulationError(f"non-finite input at control step {n_ok}", self._t, res)
        return res

    def _log_to_result(self, log: np.ndarray, t0: float, control_dt_s: float,
                       steer: np.ndarray, fx: np.ndarray) -> SimResult:
        n = log.shape[0]
        cols: dict[str, np.ndarray] = {"t_s": t0 + control_dt_s * np.arange(n)}
        for name, j in zip(_STATE_LOG, _STATE_IDX):
            cols[name] = log[:, j].copy()
        for i, w in enumerate(WHEELS):
            cols[f"omega_{w}_radps"] = log[:, K.S_OMEGA + i].copy()
        for name, j in zip(_AUX_LOG, _AUX_IDX):
            cols[name] = log[:, K.N_STATES + j].copy()
        # same convention as step(): the command column holds the input applied over the
        # step that ENDED at t_s (row 0: the previous command)
        s0, f0 = self._last_cmd
        cols[self.log_names[-2]] = np.concatenate([[s0], steer[: n - 1]])
        cols["fx_cmd_n"] = np.concatenate([[f0], fx[: n - 1]])
        if n > 1:
            self._last_cmd = (float(steer[n - 2]), float(fx[n - 2]))
        md = {"vehicle": self.vehicle.name, "tyre": self.tyre.name,
              "load_model": self.tyre.load_model, "dt_s": self.settings.dt_s,
              "control_dt_s": control_dt_s,
              "inputs_note": "command columns: input applied over the step ending at t_s"}
        return SimResult(cols, md)


def plant(vehicle: str | VehicleParams = "bmw_320i", tyre: str | TyreParams | None = None,
          **settings: object) -> VehiclePlant:
    """Factory: ``plant("bmw_320i", dt_s=0.001)``; the tyre defaults to the vehicle's preset."""
    veh = load_vehicle(vehicle) if isinstance(vehicle, str) else vehicle
    ty = (load_tyre(veh.tyre) if tyre is None else
          load_tyre(tyre) if isinstance(tyre, str) else tyre)
    return VehiclePlant(veh, ty, PlantSettings(**settings))  # type: ignore[arg-type]
