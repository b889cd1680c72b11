"""Campaign: how the LTI-vs-LPV comparison depends on the (common) synthesis settings.

The paper gives neither its objective nor its gains, so the size of the LPV advantage is not
fixed by the method alone. This campaign reuses the artefacts of a ``reproduce`` run
(``theta.npz``, ``reduction.json``), redesigns ``lti`` and ``lpv-reduced`` for each variant of
the synthesis settings (always identical for both designs) and runs both on the interchange.
Output: ``campaign.json`` and a printed table.

One way to do each thing: this command is the sensitivity of the PAPER'S experiment, on the
artefacts of one ``reproduce`` folder (its table is part of that folder's report). Synthesis
settings on any other scenario are a suite dimension instead: the ``synthesis`` scenario key of
``lpvlane evaluate`` (a ``[[matrix]]`` over synthesis tables; docs/suites.md).
"""

from __future__ import annotations

import tempfile
import time
import warnings
from pathlib import Path

from lpvlane.atomic import atomic_write_json
from lpvlane.control.lateral import lateral_controller
from lpvlane.errors import InfeasibleError, SimulationError
from lpvlane.experiments.config import load_settings, paper_settings
from lpvlane.road.presets import get_road
from lpvlane.sim.closed_loop import simulate
from lpvlane.sim.metrics import run_metrics
from lpvlane.vehicle.params import load_vehicle
from lpvlane.vehicle.tyre import load_tyre

#: Variants of the synthesis settings (keyword overrides of SynthesisSettings); {} = defaults.
DEFAULT_VARIANTS: tuple[dict, ...] = (
    {},
    {"gain_bound_rad": 0.3},
    {"gain_bound_rad": 0.1},
    {"gain_bound_rad": None},
    {"cost_state_weights": (0.1, 0.0025, 0.25, 0.0625)},
    {"cost_state_weights": (0.0025, 0.0025, 0.25, 0.0625)},
    {"alpha": 1.0},
)


def run_campaign(reproduce_dir: str | Path, variants: tuple[dict, ...] = DEFAULT_VARIANTS,
                 config: str | None = None, progress=None) -> list[dict]:
    """Redesign and rerun lti / lpv-reduced for each variant; returns one row per variant.

    ``progress`` (optional callable taking a str) is told after every variant.
    """
    from lpvlane.experiments.design import run_design

    from lpvlane.outdir import require_complete

    src = Path(reproduce_dir)
    red_json, theta = src / "reduction.json", src / "theta.npz"
    # one complete, unchanged reproduce run (manifest checked), never a killed or stale one
    require_complete(src, command="reproduce")
    st = load_settings(config, base=paper_settings())
    veh = load_vehicle(st.vehicle)
    tyre = load_tyre(veh.tyre)
    road = get_road(st.road)
    cruise = st.cruise_speed_kph / 3.6
    loop = st.loop
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for variant in variants:
            settings = st.synthesis.replace(**variant)
            row: dict = {"variant": {k: (list(v) if isinstance(v, tuple) else v)
                                     for k, v in variant.items()} or "defaults"}
            for name, kind in (("lti", "lti"), ("lpv_reduced", "lpv-reduced")):
                t0 = time.perf_counter()
                out = Path(tmp) / f"{name}.json"
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        d = run_design(red_json, kind, theta_npz=theta, settings=settings, out=out)
                    res = simulate(veh, tyre, road, lateral_controller(out, veh.steer_max_rad),
                                   loop, cruise_speed_mps=cruise, name=name)
                    m = run_metrics(res)
                    row[name] = {"ey_rms_m": m["ey_rms_m"], "ey_max_m": m["ey_max_m"],
                                 "steer_max_rad": m["steer_max_rad"], "left_lane": m["left_lane"],
                                 "alpha_max": d.alpha_max, "gain0": float(d.gains[0, 0, 0]),
                                 "wall_s": time.perf_counter() - t0}
                except (InfeasibleError, SimulationError) as exc:
                    row[name] = {"error": str(exc)[:300]}
            a, b = row["lti"].get("ey_rms_m"), row["lpv_reduced"].get("ey_rms_m")
            row["ey_rms_reduction_pct"] = 100.0 * (a - b) / a if a and b is not None else None
            rows.append(row)
            if progress is not None:
                red = row["ey_rms_reduction_pct"]
                progress(f"campaign variant {len(rows)}/{len(variants)} {row['variant']}: RMS "
                         f"e_y reduction " + (f"{red:.1f} %" if red is not None else "-"))
    return rows


def format_rows(rows: list[dict]) -> str:
    head = (f"{'variant (common to both designs)':58s} {'LTI rms/max [m]':>16s} "
            f"{'LPV rms/max [m]':>16s} {'RMS red. [%]':>12s}")
    lines = [head]
    for r in rows:
        def cell(d: dict) -> str:
            if "error" in d:
                return "failed".rjust(16)
            return f"{d['ey_rms_m']:.3f}/{d['ey_max_m']:.3f}".rjust(16)
        red = r["ey_rms_reduction_pct"]
        lines.append(f"{str(r['variant'])[:58]:58s} {cell(r['lti'])} {cell(r['lpv_reduced'])} "
                     f"{(f'{red:.1f}' if red is not None else '-'):>12s}")
    return "\n".join(lines)


def cli_campaign(args) -> int:
    import sys

    rows = run_campaign(args.reproduce_dir, config=args.config,
                        progress=lambda text: print(text, file=sys.stderr, flush=True))
    out = Path(args.out) if args.out else Path(args.reproduce_dir) / "campaign.json"
    atomic_write_json(out, {"rows": rows})
    from lpvlane.outdir import register_output

    register_output(args.reproduce_dir, out)  # removed with the run it was computed from
    print(format_rows(rows))
    print(f"wrote {out}")
    return 0
