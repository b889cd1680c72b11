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
with; session 17 found 0.12 for lpv-reduced-robust at 90 km/h against 0.25 for lti-robust,
while the 4-state model shows 0.41 / 0.59.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def _min_damping(poles: np.ndarray) -> float:
    osc = poles[np.abs(poles.imag) > 0.5]
    return float(np.min(-osc.real / np.abs(osc))) if osc.size else 1.0


def damping_rows(data: dict, speeds_kph: list[float], hold_steps: int) -> list[dict]:
    """One row per speed and gain set: the three damping ratios (see the module docstring)."""
    from lpvlane.control.lateral import lateral_controller
    from lpvlane.synthesis.sampled import sampled_models
    from lpvlane.vehicle.lateral import lateral_matrices
    from lpvlane.vehicle.tyre import axle_cornering_stiffness

    ctrl = lateral_controller(data, 1.0)
    veh, tyre = ctrl.model_vehicle, ctrl.model_tyre
    if veh is None or tyre is None:
        raise SystemExit("frozen_damping: the controller has no design plant record (`plant`); "
                         "allowed: a controller.json written by `lpvlane design`")
    st = data.get("settings") or {}
    tau = max(float(st.get("actuator_time_constant_s", 0.05)), 1e-4)
    dt = 1.0 / float(st.get("control_rate_hz", 100.0))
    fz_f, fz_r = veh.static_axle_loads_n
    cf = axle_cornering_stiffness(tyre, fz_f / 2.0, fz_f / 2.0)
    cr = axle_cornering_stiffness(tyre, fz_r / 2.0, fz_r / 2.0)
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
            rows.append({"speed_kph": kph, "gains": name, "K": k.ravel().round(5).tolist(),
                         "zeta_4state": _min_damping(np.linalg.eigvals(a + b @ k)),
                         "zeta_actuator": _min_damping(np.linalg.eigvals(aa)),
                         "zeta_sampled": _min_damping(np.log(z) / dt)})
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
        rows = damping_rows(data, a.speeds_kph, a.hold_steps)
        design = data.get("design")
        kind = design.get("kind") if isinstance(design, dict) else design
        print(f"{Path(path).name} ({kind}, {data.get('vehicle', {}).get('name')})")
        print("  speed [km/h]  gains   zeta 4-state  actuator  sampled")
        for r in rows:
            print(f"  {r['speed_kph']:12.0f}  {r['gains']:6s}  {r['zeta_4state']:12.2f}  "
                  f"{r['zeta_actuator']:8.2f}  {r['zeta_sampled']:7.2f}")
        out[path] = rows
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
