"""Online lateral controllers: gain-scheduled state feedback ``delta = K(theta) x``.

``K(theta) = sum_p xi_p(eta(theta)) K_p`` for the LPV designs (the paper's eq. 15) and a single
gain for the LTI design. The scheduling map comes from a controller.json (see
:mod:`lpvlane.synthesis.export`); this module only adds the online bookkeeping a closed loop
needs: steering limits (counted), samples outside the polytope (counted), and the last xi.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import numba
import numpy as np

from lpvlane.errors import ParameterError
from lpvlane.validation import check_range
from lpvlane.vehicle.params import VehicleParams
from lpvlane.vehicle.tyre import TyreParams


@runtime_checkable
class Scheduler(Protocol):
    """What :class:`ScheduledStateFeedback` needs from a scheduler (e.g.
    :class:`lpvlane.synthesis.OnlineController`, :class:`FixedGainScheduler`)."""

    gains: np.ndarray

    def xi(self, theta: np.ndarray) -> np.ndarray:
        """Convex coordinates (P,) of the scheduling vector ``theta``."""
        ...


@numba.njit(cache=True)
def gain_dot(xi: np.ndarray, gains: np.ndarray, x: np.ndarray) -> float:
    """``(sum_p xi_p K_p) x`` for gains (P, n), summed in index order (the compiled loop's
    arithmetic, shared with :meth:`ScheduledStateFeedback.steer`)."""
    d = 0.0
    for i in range(x.shape[0]):
        g = 0.0
        for p in range(xi.shape[0]):
            g += xi[p] * gains[p, i]
        d += g * x[i]
    return d


@numba.njit(cache=True)
def blend_weight(speed_mps: float, kappa_p_1pm: float, ay_lo: float, ay_hi: float) -> float:
    """``clip((V^2 |kappa_p| - lo) / (hi - lo), 0, 1)``: weight of the curve gains."""
    ay = speed_mps * speed_mps * abs(kappa_p_1pm)
    w = (ay - ay_lo) / (ay_hi - ay_lo)
    if not (w > 0.0):  # also NaN
        return 0.0
    return 1.0 if w > 1.0 else w


@numba.njit(cache=True)
def blend_gains(g_curve: np.ndarray, g_gentle: np.ndarray, b: float, out: np.ndarray) -> None:
    """``out = b g_curve + (1 - b) g_gentle`` elementwise (both loops)."""
    for p in range(g_curve.shape[0]):
        for i in range(g_curve.shape[1]):
            out[p, i] = b * g_curve[p, i] + (1.0 - b) * g_gentle[p, i]


@dataclass
class LateralStats:
    """Counters accumulated over a run."""

    steps: int = 0
    samples_outside_polytope: int = 0
    steer_saturations: int = 0


@dataclass
class ScheduledStateFeedback:
    """``delta = clip(K(theta) x)`` with ``K(theta) = sum_p xi_p K_p``.

    Parameters
    ----------
    scheduler : Scheduler
        Rebuilt controller from controller.json (:class:`lpvlane.synthesis.OnlineController`):
        ``.gains`` (P, 1, 4), ``.xi(theta) -> xi (P,)`` and a running ``.outside_count`` of
        scheduling points it had to project onto the polytope.
    steer_limit_rad : float
        Steering command limit [rad] (commands beyond it are clipped and counted).
    design : str
        Name of the design, for logs.
    feedforward : dict or None
        The design's own feed-forward reference (controller.json ``feedforward``:
        ``{"reference", "reference_lead_s"}``), used by loops whose
        ``feedforward_tuning.reference`` is ``"design"`` (the default; see
        :func:`lpvlane.control.feedforward.resolve_reference`); None: ``"steady"``.
    gains_gentle : array (P, 1, 4) or None
        Second vertex gains for low lateral-acceleration demand (controller.json
        ``gain_blend``, certified with the same P): with ``blend_ay_mps2 = (lo, hi)`` the loops
        use ``K = b K_curve + (1 - b) K_gentle``, ``b = clip((V^2 |kappa_p| - lo) / (hi -
        lo), 0, 1)`` from the previewed feed-forward curvature (:meth:`blend_weight`).
    blend_ay_mps2 : (float, float) or None
        The blend band [m/s^2].
    yaw_observer : dict or None
        The design's yaw-rate disturbance observer (controller.json ``yaw_observer``,
        :mod:`lpvlane.control.yaw_observer`), run by loops whose ``yaw_observer`` setting is
        ``"design"`` (the default).
    model_vehicle, model_tyre : VehicleParams, TyreParams or None
        The vehicle the controller was designed for (controller.json ``plant`` record): the
        loops build the controller's own models from it -- the feed-forward's lateral model,
        the stiffness estimator's mass, inertia, axle distances, load model and nominal tyre
        -- never from the vehicle they simulate (a boot payload is not known to the car).
    model_numbers : dict or None
        Without a ``plant`` record: controller.json ``vehicle``'s lateral-model numbers
        (``mass_kg``, ``yaw_inertia_kgm2``, ``lf_m``, ``lr_m``), put over the simulated
        vehicle's other parameters (:func:`controller_model`).
    """

    scheduler: Scheduler
    steer_limit_rad: float
    design: str = ""
    stats: LateralStats = field(default_factory=LateralStats)
    last_xi: np.ndarray | None = None
    feedforward: dict | None = None
    gains_gentle: np.ndarray | None = None
    blend_ay_mps2: tuple[float, float] | None = None
    yaw_observer: dict | None = None
    model_vehicle: VehicleParams | None = None
    model_tyre: TyreParams | None = None
    model_numbers: dict | None = None

    def __post_init__(self) -> None:
        if not (self.steer_limit_rad > 0 and math.isfinite(self.steer_limit_rad)):
            raise ParameterError("steer_limit_rad", self.steer_limit_rad, "> 0 rad (finite)")
        ctx = f"controller {self.design or '?'}"
        if self.feedforward is not None:
            from lpvlane.synthesis.ffloop import design_reference

            design_reference(self.feedforward, ctx)
        self._gains = np.ascontiguousarray(np.asarray(self.scheduler.gains, float).reshape(-1, 4))
        if (self.gains_gentle is None) != (self.blend_ay_mps2 is None):
            raise ParameterError("gains_gentle / blend_ay_mps2", self.blend_ay_mps2,
                                 "both or neither", ctx)
        if self.gains_gentle is not None:
            gg = np.asarray(self.gains_gentle, float).reshape(-1, 4)
            lo, hi = (float(v) for v in self.blend_ay_mps2)
            if gg.shape != self._gains.shape or not np.all(np.isfinite(gg)):
                raise ParameterError("gains_gentle", gg.shape,
                                     f"finite gains of shape {self._gains.shape}", ctx)
            if not (0.0 <= lo < hi <= 100.0):
                raise ParameterError("blend_ay_mps2", self.blend_ay_mps2,
                                     "0 <= low < high <= 100 m/s^2", ctx)
            self.blend_ay_mps2 = (lo, hi)
            self._gains_gentle = np.ascontiguousarray(gg)
        else:
            self._gains_gentle = self._gains
        if self.yaw_observer is not None:
            from lpvlane.control.yaw_observer import checked_entry

            self.yaw_observer = checked_entry(self.yaw_observer, ctx)
        self.reset()

    @property
    def model_source(self) -> str:
        """Where the loops' controller-side models come from (logged in the run's meta)."""
        if self.model_vehicle is not None:
            return f"design plant record ({self.model_vehicle.name})"
        if self.model_numbers is not None:
            return "design lateral numbers over the simulated vehicle's other parameters"
        return "simulated vehicle (the controller carries no vehicle)"

    def blend_weight(self, speed_mps: float, kappa_p_1pm: float) -> float:
        """Weight ``b`` of the curve gains for the previewed curvature (1 without a blend)."""
        if self.blend_ay_mps2 is None:
            return 1.0
        return blend_weight(speed_mps, kappa_p_1pm, self.blend_ay_mps2[0], self.blend_ay_mps2[1])

    def blended_gains(self, b: float) -> np.ndarray:
        """``b K_curve + (1 - b) K_gentle`` (P, 4) (the compiled loop's arithmetic)."""
        if self.blend_ay_mps2 is None:
            return self._gains
        out = np.empty_like(self._gains)
        blend_gains(self._gains, self._gains_gentle, b, out)
        return out

    def reset(self) -> None:
        self.stats = LateralStats()
        self.last_xi = None
        self._outside0 = int(getattr(self.scheduler, "outside_count", 0))

    def _schedule(self, theta: np.ndarray) -> np.ndarray:
        xi = np.ascontiguousarray(self.scheduler.xi(theta), dtype=np.float64)
        self.stats.samples_outside_polytope = (
            int(getattr(self.scheduler, "outside_count", 0)) - self._outside0)
        self.last_xi = xi
        return xi

    def schedule(self, theta: np.ndarray) -> np.ndarray:
        """Start a control step: count it and return the convex coordinates xi of ``theta``
        (pass them to :meth:`steer` of the same step)."""
        self.stats.steps += 1
        return self._schedule(theta)

    def gain(self, theta: np.ndarray) -> np.ndarray:
        """Scheduled gain K(theta) (shape (4,)) and update of the outside counter."""
        return self._schedule(theta) @ self._gains

    def steer(self, x: np.ndarray, theta: np.ndarray, xi: np.ndarray | None = None,
              gains: np.ndarray | None = None) -> float:
        """Steering command [rad] for error state ``x`` and scheduling vector ``theta``
        (``xi``: its convex coordinates from :meth:`schedule` of this step, which counted
        the step; else computed and counted here; ``gains``: the step's blended gains,
        :meth:`blended_gains`, default the curve gains)."""
        if xi is None:
            xi = self.schedule(theta)
        g = self._gains if gains is None else gains
        delta = float(gain_dot(xi, g, np.ascontiguousarray(x, dtype=np.float64)))
        if not math.isfinite(delta):
            raise ParameterError("steering command", delta, "finite (check the state estimate)")
        if abs(delta) > self.steer_limit_rad:
            self.stats.steer_saturations += 1
            delta = math.copysign(self.steer_limit_rad, delta)
        return delta


def lateral_controller(controller_json: str | Path | dict, steer_limit_rad: float
                       ) -> ScheduledStateFeedback:
    """Rebuild the online controller from a controller.json file (or its parsed dict), with
    the design's own feed-forward reference (its ``feedforward`` entry, if any)."""
    from lpvlane.synthesis.export import load_controller, read_controller_json

    data = read_controller_json(controller_json)
    sched = load_controller(data)
    return ScheduledStateFeedback(sched, steer_limit_rad, design=getattr(sched, "design", ""),
                                  **design_loop_elements(data))


def design_loop_elements(data: dict) -> dict:
    """The loop elements a controller.json carries besides its gains, as
    :class:`ScheduledStateFeedback` keywords: ``feedforward``, the ``gain_blend``'s
    ``gains_gentle`` / ``blend_ay_mps2`` and ``yaw_observer`` (each None when absent)."""
    gb = data.get("gain_blend")
    yo = data.get("yaw_observer")
    if isinstance(yo, dict) and "model" not in yo:
        yo = {**yo, "model": _yaw_observer_model(data)}
    out = {"feedforward": data.get("feedforward"), "yaw_observer": yo,
           "gains_gentle": None, "blend_ay_mps2": None, **design_model(data)}
    if gb is not None:
        if not isinstance(gb, dict) or "gains_gentle" not in gb or "ay_mps2" not in gb:
            raise ParameterError("gain_blend", gb, "a table with gains_gentle and ay_mps2",
                                 "controller.json")
        out["gains_gentle"] = np.asarray(gb["gains_gentle"], float)
        out["blend_ay_mps2"] = tuple(gb["ay_mps2"])
    return out


MODEL_NUMBER_KEYS = ("mass_kg", "yaw_inertia_kgm2", "lf_m", "lr_m")


def design_model(data: dict) -> dict:
    """``model_vehicle`` / ``model_tyre`` / ``model_numbers`` keywords of
    :class:`ScheduledStateFeedback` from controller.json: the ``plant`` record's parameters
    (checked against the record's own hash, so a hand-edited record is refused), else the
    ``vehicle`` numbers, else nothing."""
    from lpvlane.atomic import sha256_obj

    out = {"model_vehicle": None, "model_tyre": None, "model_numbers": None}
    rec = data.get("plant")
    params = rec.get("params") if isinstance(rec, dict) else None
    if isinstance(params, dict) and "vehicle" in params and "tyre" in params:
        # The hash is over the parameters as written (a file of an older lpvlane may lack
        # parameters added since; they take their defaults below).
        if sha256_obj(params) != rec.get("sha256"):
            raise ParameterError("plant.sha256", str(rec.get("sha256"))[:12],
                                 "the hash of plant.params (the record was edited)",
                                 "controller.json")
        try:
            veh = VehicleParams(name=str(rec.get("vehicle_name") or "design"),
                                tyre=str(rec.get("tyre_name") or ""), **params["vehicle"])
            tyre = TyreParams(name=str(rec.get("tyre_name") or "design"), **params["tyre"])
        except TypeError as exc:  # an unknown or missing parameter name
            raise ParameterError("plant.params", str(exc), "the vehicle and tyre parameters "
                                 "written by `lpvlane design`", "controller.json") from None
        out["model_vehicle"], out["model_tyre"] = veh, tyre
        return out
    veh = data.get("vehicle")
    if isinstance(veh, dict) and all(k in veh for k in MODEL_NUMBER_KEYS):
        out["model_numbers"] = {k: check_range(f"vehicle.{k}", veh[k], 1e-3, 1e6,
                                               context="controller.json")
                                for k in MODEL_NUMBER_KEYS}
    return out


def controller_model(lateral, vehicle: VehicleParams, tyre: TyreParams
                     ) -> tuple[VehicleParams, TyreParams]:
    """The vehicle and tyre the controller's own models use in a loop that simulates
    ``vehicle`` / ``tyre``: the design's (:attr:`ScheduledStateFeedback.model_vehicle`), else
    its lateral numbers over ``vehicle``, else ``vehicle`` itself (hand-built controllers)."""
    mv = getattr(lateral, "model_vehicle", None)
    if mv is not None:
        return mv, getattr(lateral, "model_tyre", None) or tyre
    nums = getattr(lateral, "model_numbers", None)
    if nums:
        return dataclasses.replace(vehicle, **nums), tyre
    return vehicle, tyre


def _yaw_observer_model(data: dict) -> dict:
    """The yaw observer's model from controller.json: the design vehicle (``vehicle``) and the
    design's actuator lag (``settings.actuator_time_constant_s``)."""
    veh = data.get("vehicle")
    keys = ("mass_kg", "yaw_inertia_kgm2", "lf_m", "lr_m")
    if not isinstance(veh, dict) or any(k not in veh for k in keys):
        raise ParameterError("vehicle", veh, f"a table with {list(keys)} (the design vehicle "
                             "the yaw observer models)", "controller.json")
    tau = (data.get("settings") or {}).get("actuator_time_constant_s")
    if tau is None:
        raise ParameterError("settings.actuator_time_constant_s", None,
                             "the design's actuator lag [s] (the yaw observer models it)",
                             "controller.json")
    return {**{k: veh[k] for k in keys}, "actuator_tau_s": tau}


@dataclass(frozen=True)
class FixedGainScheduler:
    """A one-vertex scheduler: ``K(theta) = K`` (LTI designs and the data-collection LQR)."""

    gains: np.ndarray
    design: str = "fixed"
    outside_count: int = 0

    def xi(self, theta: np.ndarray) -> np.ndarray:
        return np.ones(1)


def fixed_gain_controller(gain: np.ndarray, steer_limit_rad: float,
                          design: str = "fixed") -> ScheduledStateFeedback:
    """Unscheduled state feedback ``delta = K x`` with steering limit."""
    k = np.asarray(gain, float).reshape(1, 4)
    return ScheduledStateFeedback(FixedGainScheduler(k, design), steer_limit_rad, design=design)


def lqr_gain(a: np.ndarray, b: np.ndarray, q_diag: tuple[float, ...] = (1.0, 0.1, 10.0, 0.1),
             r: float = 50.0) -> np.ndarray:
    """Continuous LQR gain in the paper's sign convention (``delta = K x``, i.e. K = -K_lqr)."""
    import control

    k, _, _ = control.lqr(a, b, np.diag(q_diag), np.array([[r]]))
    return -np.asarray(k, float).reshape(4)
