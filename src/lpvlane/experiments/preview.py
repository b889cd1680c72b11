"""Each design's own curvature preview, chosen on its design vehicle (issue #10, session 16).

Why. The feed-forward reads the camera's curvature ``V (latency + preview_s)`` ahead
(:class:`lpvlane.control.feedforward.FeedforwardSettings`); the preview compensates the lag of
the CLOSED loop -- the gains, the lane estimator, the actuator -- so its best value is a
property of each controller, not of the loop. Measured on the standard suite with one shared
preview for every controller (docs/synthesis.md section 19): the geo-mean RMS e_y is smallest
at 0.1 s for lti-robust, 0.15 s for lpv-reduced-robust and lqr-scheduled and 0.2 s for lti,
and a shared 0.15 s runs lti-robust 40 % off its own best. The model-based derivations tried
(the ramp error and H2 cost of the frozen feed-forward loop, section 12) did not rank the
previews as the simulation does, so the choice is made the way an engineer would: by driving
the design.

What. :func:`select_preview` drives a controller.json on its DESIGN vehicle's full nonlinear
plant (the ``plant`` record the design carries, never a scenario's vehicle), through the fixed
manoeuvres of :data:`MANOEUVRES` with the loop's defaults at the latency and camera noise the
design is made for (``SynthesisSettings.compensated_latency_s``, ``camera_noise_m``; the
noise seeded per manoeuvre), at every candidate preview, and keeps the
one with the smallest geometric mean of RMS e_y (relative improvements count alike on every
road). A candidate with a failed run (spin-out, lane departure, simulation error) is out.
The manoeuvres span the collected speed range and the curve kinds -- a tight and a wide arc,
an S-bend, a lane change -- and are NOT the scenarios of any suite of the package (other
radii, lengths and speeds), so a suite still measures roads the choice has not seen.

Cost: ``len(candidates) x len(MANOEUVRES)`` compiled runs (8 x 5: 2.2-5.3 s per design on
one core, measured on the standard suite's designs, ``feedforward.preview.wall_s``); the LMI
synthesis time is unaffected and reported separately.
"""

from __future__ import annotations

import math
import time
from typing import Any

from lpvlane.errors import ConfigError, LpvlaneError

#: The design manoeuvres: (name, road spec of :func:`lpvlane.road.presets.road_from_spec`,
#: speed spec of a suite scenario). Chosen once (session 16) to span 40-110 km/h and the curve
#: kinds; none is a scenario of the package's suites.
MANOEUVRES: tuple[tuple[str, dict, dict], ...] = (
    ("arc R 110 m, roll-limited",
     {"kind": "arc", "radius_m": 110, "angle_deg": 100, "transition_m": 45,
      "approach_m": 80, "exit_m": 80},
     {"mode": "roll-limited", "cruise_kph": 100}),
    ("arc R 450 m at 100 km/h",
     {"kind": "arc", "radius_m": 450, "angle_deg": 35, "transition_m": 90,
      "approach_m": 80, "exit_m": 100, "direction": "right"},
     {"mode": "constant", "kph": 100}),
    ("S-bend R 200 m, roll-limited",
     {"kind": "s-bend", "radius_m": 200, "angle_deg": 35, "transition_m": 55,
      "approach_m": 80, "exit_m": 80},
     {"mode": "roll-limited", "cruise_kph": 100}),
    ("lane change 3.5 m / 110 m at 80 km/h",
     {"kind": "lane-change", "offset_m": 3.5, "length_m": 110, "approach_m": 80,
      "exit_m": 120},
     {"mode": "constant", "kph": 80}),
    ("arc R 60 m at 40 km/h",
     {"kind": "arc", "radius_m": 60, "angle_deg": 90, "transition_m": 30,
      "approach_m": 60, "exit_m": 60, "direction": "right"},
     {"mode": "constant", "kph": 40}),
)


def select_preview(controller: dict, candidates_s: tuple[float, ...], latency_s: float,
                   camera_noise_m: float = 0.0, context: str = "design preview") -> dict:
    """The preview entry for ``controller`` (controller.json content with its ``plant``).

    Returns ``{"preview_s", "candidates_s", "geo_mean_rms_m", "rms_m", "manoeuvres",
    "latency_s", "wall_s", "basis"}`` (``preview_s`` None, with ``status``, when every
    candidate failed). ``rms_m[i][j]``: candidate ``i``, manoeuvre ``j`` (None: failed).
    """
    from lpvlane.control.lateral import lateral_controller
    from lpvlane.experiments.suite import build_loop, scenario_seed
    from lpvlane.road.presets import road_from_spec
    from lpvlane.sim.closed_loop import simulate
    from lpvlane.sim.metrics import run_metrics

    if not candidates_s:
        raise ConfigError(f"{context}: no candidate previews; allowed: 1-20 values in [0, 2] s")
    t0 = time.perf_counter()
    probe = lateral_controller(controller, 1.0)
    veh, tyre = getattr(probe, "model_vehicle", None), getattr(probe, "model_tyre", None)
    if veh is None or tyre is None:
        raise ConfigError(f"{context}: the controller has no design plant record (`plant`); "
                          "allowed: a controller.json written by `lpvlane design`")
    ctrl = lateral_controller(controller, veh.steer_max_rad)  # simulate resets it per run
    roads = [road_from_spec(r, f"{context}: {n}") for n, r, _ in MANOEUVRES]
    rms: list[list[float | None]] = []
    geo: list[float | None] = []
    for c in candidates_s:
        row: list[float | None] = []
        for (name, _road, speed), road in zip(MANOEUVRES, roads):
            loop, cruise = build_loop(
                {"feedforward_tuning": {"preview_s": float(c), "preview_source": "loop"}},
                {"speed": speed, "sensing": {"camera_latency_s": float(latency_s),
                                             "camera_noise_m": float(camera_noise_m)}},
                scenario_seed(name), source=context)
            try:
                res = simulate(veh, tyre, road, ctrl, loop, cruise_speed_mps=cruise,
                               name=f"{context}/{name}")
                m = run_metrics(res)
                ok = (str(m.get("stop_reason")) == "road_end"
                      and math.isfinite(float(m["ey_rms_m"])))
                row.append(float(m["ey_rms_m"]) if ok else None)
            except LpvlaneError:
                row.append(None)
        rms.append(row)
        geo.append(None if any(v is None or v <= 0.0 for v in row) else
                   math.exp(sum(math.log(v) for v in row) / len(row)))
    ok = [(g, c) for g, c in zip(geo, candidates_s) if g is not None]
    out: dict[str, Any] = {
        "preview_s": min(ok)[1] if ok else None,
        "candidates_s": [float(c) for c in candidates_s], "geo_mean_rms_m": geo, "rms_m": rms,
        "manoeuvres": [n for n, _, _ in MANOEUVRES], "latency_s": float(latency_s),
        "camera_noise_m": float(camera_noise_m),
        "vehicle": veh.name, "wall_s": time.perf_counter() - t0,
        "basis": "smallest geometric-mean RMS e_y on the design vehicle's full plant "
                 "(lpvlane.experiments.preview.MANOEUVRES)"}
    if not ok:
        out["status"] = "every candidate failed a manoeuvre; the loop's preview is kept"
    return out


def with_design_preview(controller: dict, candidates_s: tuple[float, ...],
                        latency_s: float, camera_noise_m: float = 0.0) -> dict:
    """controller.json ``feedforward`` entry with the design's own preview added (a
    ``"steady"`` entry for kinds that have none, which is what loops give them anyway)."""
    entry = dict(controller.get("feedforward") or {"reference": "steady",
                                                   "reference_lead_s": 0.0})
    rec = select_preview(controller, candidates_s, latency_s, camera_noise_m)
    entry.pop("preview_s", None)
    if rec["preview_s"] is not None:
        entry["preview_s"] = rec["preview_s"]
    entry["preview"] = rec
    return entry
