"""``lpvlane plot`` and the printed form of a run: figures and metric tables of any run file.

``lpvlane plot RUN.parquet [RUN2 ...] --out fig.png`` draws e_y, heading error, steering,
speed, roll and the scheduling variables of each run against arc length (``--x s``) or time
(``--x t``) with :func:`lpvlane.plant.result.plot_results`. :func:`format_metrics` is the
table ``lpvlane simulate`` prints: units on every row, angles in degrees, sensible rounding.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from lpvlane.errors import ConfigError
from lpvlane.plant.result import SimResult, plot_results

#: Printed metrics: key -> (label, unit, scale, format). Keys not listed are printed as is.
METRIC_ROWS: dict[str, tuple[str, str, float, str]] = {
    "ey_rms_m": ("RMS lateral offset e_y", "m", 1.0, "{:.3f}"),
    "ey_max_m": ("max |e_y|", "m", 1.0, "{:.3f}"),
    "ey_curve_rms_m": ("RMS e_y in the curve", "m", 1.0, "{:.3f}"),
    "ey_curve_max_m": ("max |e_y| in the curve", "m", 1.0, "{:.3f}"),
    "eyl_max_m": ("max |e_yL| (look-ahead)", "m", 1.0, "{:.3f}"),
    "epsi_rms_rad": ("RMS heading error e_psi", "deg", 180.0 / math.pi, "{:.2f}"),
    "epsi_max_rad": ("max |e_psi|", "deg", 180.0 / math.pi, "{:.2f}"),
    "steer_max_rad": ("max |steering angle|", "deg", 180.0 / math.pi, "{:.2f}"),
    "steer_rate_max_radps": ("max |steering rate|", "deg/s", 180.0 / math.pi, "{:.1f}"),
    "roll_max_rad": ("max |roll angle|", "deg", 180.0 / math.pi, "{:.2f}"),
    "ay_max_mps2": ("max |lateral acceleration|", "m/s^2", 1.0, "{:.2f}"),
    "speed_min_mps": ("min speed", "km/h", 3.6, "{:.1f}"),
    "speed_max_mps": ("max speed", "km/h", 3.6, "{:.1f}"),
    "left_lane": ("left the lane", "", 1.0, "{}"),
    "samples_outside_polytope": ("scheduling samples outside the polytope", "", 1.0, "{}"),
    "steer_saturations": ("steering saturations", "", 1.0, "{}"),
    "duration_s": ("duration", "s", 1.0, "{:.1f}"),
    "stop_reason": ("stop reason", "", 1.0, "{}"),
    "wall_s": ("wall time", "s", 1.0, "{:.2f}"),
}


def format_metrics(metrics: dict[str, Any], indent: str = "  ") -> str:
    """Metric table with units, angles in degrees and rounding (``lpvlane simulate``)."""
    lines = []
    width = max(len(v[0]) for v in METRIC_ROWS.values())
    for key, val in metrics.items():
        label, unit, scale, fmt = METRIC_ROWS.get(key, (key, "", 1.0, "{}"))
        if isinstance(val, float) and not isinstance(val, bool):
            if not math.isfinite(val):
                text = "-"
            else:
                text = fmt.format(val * scale) if fmt != "{}" else f"{val:.4g}"
        else:
            text = str(val)
        lines.append(f"{indent}{label:<{width}}  {text}" + (f" {unit}" if unit else ""))
    return "\n".join(lines)


def polytope_warning(name: str, metrics: dict[str, Any]) -> str | None:
    """One line when a run's scheduling left the polytope (the certificate does not cover it)."""
    n_out = int(metrics.get("samples_outside_polytope") or 0)
    if n_out <= 0:
        return None
    n = metrics.get("control_steps")
    share = f" of {n} ({100.0 * n_out / n:.1f} %)" if n else ""
    return (f"run {name}: {n_out}{share} scheduling samples left the polytope; they were "
            f"projected onto it and the LMI certificate does not cover them")


def read_runs(paths: list[str]) -> dict[str, SimResult]:
    """Run files -> {label: SimResult}; labels are the file stems (made unique)."""
    runs: dict[str, SimResult] = {}
    for p in paths:
        res = SimResult.read(p)
        label = Path(p).stem
        k = 2
        while label in runs:
            label = f"{Path(p).stem} ({k})"
            k += 1
        runs[label] = res
    return runs


def plot_run_files(paths: list[str], out: str | Path, x: str = "s") -> Path:
    """Plot run files into the image ``out``; returns its path."""
    o = Path(out)
    if o.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise ConfigError(f"--out {o}: the image suffix must be .png, .svg or .pdf")
    plot_results(read_runs(paths), o, x=x)
    return o


def cli_plot(args: argparse.Namespace) -> int:
    """Handler of ``lpvlane plot RUN [RUN ...] --out fig.png [--x s|t]``."""
    out = plot_run_files(list(args.runs), args.out, x=args.x)
    print(f"wrote {out} ({len(args.runs)} run{'s' if len(args.runs) > 1 else ''})")
    return 0
