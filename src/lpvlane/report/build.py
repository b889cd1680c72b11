"""Build figures and ``report.html`` from the artefacts of ``lpvlane reproduce`` (plain files).

Reads ``results.json``, ``theta.npz``, ``reduction.json``, ``runs/*.parquet`` and, when
present, ``campaign.json`` (``lpvlane campaign``) and a scenario-suite folder
(``lpvlane suite``), and writes ``figures/*.png`` and ``report.html``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from lpvlane.errors import ConfigError
from lpvlane.plant import SimResult
from lpvlane.report import figures as rf
from lpvlane.report.html import write_report
from lpvlane.road.presets import get_road

#: Folder names (inside the reproduce folder) where a scenario-suite output is looked for.
SUITE_DIRS: tuple[str, ...] = ("suite", "suites")


def _theta_time(data: dict) -> np.ndarray:
    """Runs restart their clocks at 0: the time of all runs laid end to end [s]."""
    t = np.asarray(data["t_s"], float).copy()
    ids = np.asarray(data["run_id"])
    dt = t[1] - t[0] if len(t) > 1 else 0.1
    for k in range(1, len(t)):
        if ids[k] != ids[k - 1]:
            t[k:] += t[k - 1] - t[k] + dt
    return t


def _run_theta(res: SimResult) -> np.ndarray:
    return np.column_stack([res[f"theta{i}"] for i in range(1, 6)])


def _reduction_figures(out: Path, data: dict, sims: dict[str, SimResult]) -> dict[str, str]:
    """The paper's three reduction figures, drawn by lpvlane.lpv.figures from the artefacts."""
    from lpvlane.lpv.figures import reduction_figures
    from lpvlane.lpv.io import load_reduction

    red = load_reduction(out / "reduction.json")
    overlay = {f"interchange: {rf.LABELS.get(k, k)}": _run_theta(sims[k])
               for k in ("lpv_reduced",) if k in sims}
    reduction_figures(red, data["theta"], out / "figures", _theta_time(data), overlay)
    return {
        "Fraction of total variation v_m against the reduced dimension m (left) and 1 - v_m "
        "on a log axis (right)": "figures/vm.png",
        f"Scheduling variables theta_i (collected, red) and their reconstruction theta_hat_i "
        f"(m = {red.m}, blue), with the residual theta_i - theta_hat_i":
            "figures/theta_reconstruction.png",
        "Reduced scheduling trajectory eta (collected data) with the polytope used (labelled "
        "vertices), the box, and the interchange run's eta on top": "figures/eta_polytope.png",
    }


def find_suite(out: Path, suite_dir: str | Path | None = None) -> Path | None:
    """The scenario-suite folder to link: ``suite_dir`` if given, else one inside ``out``."""
    if suite_dir is not None:
        p = Path(suite_dir)
        if not p.is_dir():
            raise ConfigError(f"suite folder {p} not found")
        return p
    for name in SUITE_DIRS:
        if (out / name).is_dir():
            return out / name
    return None


#: The interchange runs the figures draw (the paper's designs); other runs are in the tables.
FIGURE_RUNS: tuple[str, ...] = ("lti", "lpv_reduced", "lpv_full", "lti_no_speed_control")
#: The two groups of figures: ``"reduction"`` (v_m, reconstruction, eta polytope: needs the
#: ``lpv_reduced`` run only) and ``"runs"`` (trajectories, e_y, steering, scheduling, speed
#: and roll: every run of :data:`FIGURE_RUNS`).
FIGURE_PARTS: tuple[str, ...] = ("reduction", "runs")


def draw_figures(out_dir: str | Path, settings: dict,
                 parts: tuple[str, ...] = FIGURE_PARTS) -> dict[str, str]:
    """Draw the figures of the report into ``OUT/figures``; returns {caption: relative path}.

    Needs ``theta.npz``, ``reduction.json`` and the ``runs/*.parquet`` of :data:`FIGURE_RUNS`
    (not results.json): ``lpvlane reproduce`` draws the ``"reduction"`` part once the
    lpv-reduced run exists and the ``"runs"`` part once the paper's runs exist, while the
    robust designs are still being computed, and hands the result to :func:`build_report`.
    ``settings`` is the run's settings dict (road preset, speed plan); ``parts`` a subset of
    :data:`FIGURE_PARTS` (captions in the report's order when both are drawn).
    """
    from lpvlane.experiments.collect import read_theta
    from lpvlane.validation import check_choice

    for part in parts:
        check_choice("parts", part, FIGURE_PARTS)
    out = Path(out_dir)
    sims = {}
    for name in FIGURE_RUNS if "runs" in parts else ("lpv_reduced",):
        p = out / "runs" / f"{name}.parquet"
        if p.exists():
            sims[name] = SimResult.from_parquet(p)
    data = read_theta(out / "theta.npz")
    figures = _reduction_figures(out, data, sims) if "reduction" in parts else {}
    if "runs" not in parts:
        return figures
    preset = settings.get("road", "interchange")
    road = get_road(preset)
    label = rf.road_label(road, preset)
    fig_dir = out / "figures"
    with_sc = {k: v for k, v in sims.items() if k in ("lti", "lpv_reduced", "lpv_full")}
    everything = dict(sims)
    if everything:
        rf.plot_trajectories(road, everything, fig_dir / "trajectories.png", label)
        figures[f"Road {label} and the global trajectories of every run (dashed: LTI without "
                f"speed control, the paper's lane-crossing case)"] = "figures/trajectories.png"
        free = float(next(iter(everything.values())).meta.get("lane_free_half_width_m", np.nan))
        rf.plot_signal(everything, "e_y_m", "e_y [m]", fig_dir / "ey.png",
                       f"lateral offset e_y on {label} (dotted: a wheel touches the lane "
                       f"marking)", limit=free)
        figures[f"Lateral offset error e_y on {label}"] = "figures/ey.png"
    if with_sc:
        rf.plot_steering(with_sc, fig_dir / "steer.png",
                         f"road-wheel steering angle on {label} (with speed control)")
        figures["Steering angle of the designs, with a zoom on the three largest differences "
                "P1-P3 between LPV reduced and LTI"] = "figures/steer.png"
        rf.plot_scheduling(with_sc, data["theta"], fig_dir / "scheduling.png")
        figures["Scheduling variables measured on the interchange against the collected "
                "data (range lines, and every collected sample in the V_x planes)"] = \
            "figures/scheduling.png"
    roll = {k: v for k, v in sims.items() if k in ("lpv_reduced", "lti_no_speed_control")}
    if roll:
        phi = settings.get("loop", {}).get("speed_plan", {}).get("roll_max_rad")
        rf.plot_speed_roll(roll, fig_dir / "speed_roll.png", phi)
        figures["Speed and roll angle: LPV reduced with the roll-limited speed control vs LTI "
                "at constant cruise speed, with the roll bound phi_max"] = \
            "figures/speed_roll.png"
    return figures


def build_report(out_dir: str | Path, suite_dir: str | Path | None = None,
                 final_dir: str | Path | None = None,
                 figures: dict[str, str] | None = None) -> Path:
    """Draw every figure into ``OUT/figures`` and write ``OUT/report.html``.

    Parameters
    ----------
    out_dir : the folder of ``lpvlane reproduce`` (or its staging folder).
    suite_dir : a scenario-suite output folder to link (default: ``FINAL/suite`` if present).
    final_dir : where report.html will be read from once the run is committed (default
        ``out_dir``); links to files outside the run are relative to it.
    figures : the result of :func:`draw_figures` on this folder when already drawn (reproduce
        draws them while its last designs run); None draws them now.
    """
    out = Path(out_dir)
    res_path = out / "results.json"
    if not res_path.exists():
        raise ConfigError(f"{res_path} not found: run `lpvlane reproduce --out {out}` first")
    results = json.loads(res_path.read_text())
    final = Path(final_dir) if final_dir is not None else out
    suite = find_suite(final, suite_dir)  # a wrong --suite fails before any drawing
    if suite is not None:
        suite = suite.resolve()
    if figures is None:
        figures = draw_figures(out, results.get("settings", {}))
    campaign = None
    if (out / "campaign.json").exists():
        try:
            campaign = json.loads((out / "campaign.json").read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ConfigError(f"{out / 'campaign.json'}: unreadable ({exc})") from None
    return write_report(out, results, figures, campaign=campaign, suite_dir=suite,
                        link_base=final)
