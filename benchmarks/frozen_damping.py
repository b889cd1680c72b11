"""Damping of the frozen closed loops of controllers over speed (issue #10, docs/synthesis.md §20).

Usage::

    python benchmarks/frozen_damping.py CONTROLLER.json [...] [--speeds-kph 40 60 90 110 130]
        [--hold-steps 2] [--json FILE]

For each controller.json (a suite's ``designs/*.json`` or ``lpvlane design --out``) on its own
design vehicle (the ``plant`` record): at every speed the single-track error model at the
design tyre's axle stiffness under the static axle loads, closed with the scheduled gain
``K = xi(theta) @ gains`` (the curve gains, and the gentle-road gains where the design has
them), and the smallest damping ratio of its oscillatory poles (|Im s| > 0.5 rad/s) in
three models:

* ``4-state``: ``A + B K``, the model the LMI synthesis sees;
* ``actuator``: with the first-order steering actuator of the design
  (``settings.actuator_time_constant_s``);
* ``sampled``: the actuator, ZOH at the control rate and ``--hold-steps`` periods between
  the computed command and the actuator (``lpvlane.synthesis.sampled``), i.e. the loop
  after the estimator's latency compensation.

The damping of the last model is what a transient (a lane change's curvature kinks) rings
with; with session 16's weights (de_y 0.001) lpv-reduced-robust has 0.12 at 7.2 rad/s at 90 km/h
against 0.25 for lti-robust, while the 4-state model shows 0.41 / 0.59. Session 18 found that
this damping does not set the lane change's RMS e_y: halving the yaw-rate gain lowers it to
0.05 and still drives the lane change better (docs/synthesis.md section 21).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def _least_damped(poles: np.ndarray) -> tuple[float, float]:
    """(damping ratio, frequency |Im s| [rad/s]) of the least-damped oscillatory pole."""
    osc = poles[np.abs(poles.imag) > 0.5]
    if not osc.size:
        return 1.0, 0.0
    i = int(np.argmin(-osc.real / np.abs(osc)))
    return float(-osc[i].real / abs(osc[i])), float(abs(osc[i].imag))


def damping_rows(data: dict, speeds_kph: list[float], hold_steps: int) -> list[dict]:
    """One row per speed and gain set: the three damping ratios (see the module docstring)."""
    from lpvlane.control.lateral import lateral_controller
    from lpvlane.control.stiffness import nominal_axle_stiffness
    from lpvlane.synthesis.sampled import sampled_models
    from lpvlane.vehicle.lateral import lateral_matrices

    ctrl = lateral_controller(data, 1.0)
    veh, tyre = ctrl.model_vehicle, ctrl.model_tyre
    if veh is None or tyre is None:
        raise SystemExit("frozen_damping: the controller has no design plant record (`plant`); "
                         "allowed: a controller.json written by `lpvlane design`")
    st = data.get("settings") or {}
    tau = max(float(st.get("actuator_time_constant_s", 0.05)), 1e-4)
    dt = 1.0 / float(st.get("control_rate_hz", 100.0))
    cf, cr = nominal_axle_stiffness(veh, tyre)  # static loads: what the estimator starts from
    sets = [("curve", 1.0)] + ([("gentle", 0.0)] if ctrl.blend_ay_mps2 is not None else [])
    rows = []
    for kph in speeds_kph:
        v = kph / 3.6
        a, b, e = lateral_matrices(veh, v, cf, cr)
        xi = ctrl.schedule(np.array([v, cf, cf / v, cr, cr / v]))
        sm = sampled_models(a, b, e, dt_s=dt, delay_steps=hold_steps, actuator_tau_s=tau,
                            lookahead_m=veh.lookahead_m, output_scale=(1.0, 1.0, 1.0, 1.0))
        for name, w in sets:
            k = (xi @ ctrl.blended_gains(w)).reshape(1, 4)
            aa = np.zeros((5, 5))
            aa[:4, :4], aa[:4, 4:5] = a, b
            aa[4, :4], aa[4, 4] = k.ravel() / tau, -1.0 / tau
            z = np.linalg.eigvals(sm.closed_loop(k)[0]).astype(complex)
            zeta_s, w_s = _least_damped(np.log(z) / dt)
            rows.append({"speed_kph": kph, "gains": name, "K": k.ravel().round(5).tolist(),
                         "zeta_4state": _least_damped(np.linalg.eigvals(a + b @ k))[0],
                         "zeta_actuator": _least_damped(np.linalg.eigvals(aa))[0],
                         "zeta_sampled": zeta_s, "omega_sampled_radps": w_s})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("controllers", nargs="+")
    ap.add_argument("--speeds-kph", type=float, nargs="+", default=[40, 60, 90, 110, 130])
    ap.add_argument("--hold-steps", type=int, default=2)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    if a.hold_steps < 1:
        raise SystemExit(f"frozen_damping: --hold-steps {a.hold_steps}; allowed: >= 1")
    out = {}
    for path in a.controllers:
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, ValueError) as exc:
            raise SystemExit(f"frozen_damping: {path}: {exc}") from None
        from lpvlane.errors import LpvlaneError

        try:
            rows = damping_rows(data, a.speeds_kph, a.hold_steps)
        except LpvlaneError as exc:
            raise SystemExit(f"frozen_damping: {path}: {exc}") from None
        design = data.get("design")
        kind = design.get("kind") if isinstance(design, dict) else design
        print(f"{Path(path).name} ({kind}, {data.get('vehicle', {}).get('name')})")
        print("  speed [km/h]  gains   zeta 4-state  actuator  sampled  (at [rad/s])")
        for r in rows:
            print(f"  {r['speed_kph']:12.0f}  {r['gains']:6s}  {r['zeta_4state']:12.2f}  "
                  f"{r['zeta_actuator']:8.2f}  {r['zeta_sampled']:7.2f}  "
                  f"({r['omega_sampled_radps']:.1f})")
        out[path] = rows
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
