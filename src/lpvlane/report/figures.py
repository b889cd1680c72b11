"""Figures of the interchange experiment, compared with the paper's (matplotlib, no pyplot state).

Every figure is saved atomically with :func:`lpvlane.atomic.atomic_save_figure` (the one
figure writer of lpvlane). Runs are drawn in fixed colours so the figures read together:
LTI red, LPV reduced blue, LPV full green, LTI without speed control orange.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from lpvlane.atomic import atomic_save_figure
from lpvlane.plant import SimResult
from lpvlane.road.figures import plot_road
from lpvlane.road.geometry import Road

COLORS = {"lti": "tab:red", "lpv_reduced": "tab:blue", "lpv_full": "tab:green",
          "lti_no_speed_control": "tab:orange"}
LABELS = {"lti": "LTI (50 km/h design)", "lpv_reduced": "LPV reduced (m = 3)",
          "lpv_full": "LPV full (l = 5)", "lti_no_speed_control": "LTI, no speed control"}
DPI = 120


def road_label(road: Road, preset: str | None = None) -> str:
    """The road as the CLI names it: preset, geometry name, length and smallest radius."""
    kmax = float(road.max_abs_curvature) if hasattr(road, "max_abs_curvature") else 0.0
    radius = f", radius {1.0 / kmax:.0f} m" if kmax > 0 else ""
    head = f"{preset} ({road.name}" if preset and preset != road.name else f"{road.name} ("
    sep = ", " if preset and preset != road.name else ""
    return f"{head}{sep}{road.length_m:.0f} m{radius})"


def _curve_span(res: SimResult, kappa_min: float = 1e-3) -> tuple[float, float] | None:
    curve = np.abs(res["kappa_road_1pm"]) > kappa_min
    if not curve.any():
        return None
    s = res["s_m"][curve]
    return float(s.min()), float(s.max())


def _shade_curve(ax: Axes, span: tuple[float, float] | None) -> None:
    if span is not None:
        ax.axvspan(*span, color="0.92", zorder=0, label="curve (clothoids + arc)")


def _line(ax: Axes, name: str, x: np.ndarray, y: np.ndarray, **kw: object) -> None:
    ls = "--" if name == "lti_no_speed_control" else "-"
    ax.plot(x, y, color=COLORS.get(name), lw=kw.pop("lw", 1.2), ls=kw.pop("ls", ls),
            label=LABELS.get(name, name), **kw)


def plot_trajectories(road: Road, runs: Mapping[str, SimResult], path: str | Path,
                      label: str | None = None) -> Figure:
    """Road and global trajectories (all runs, the no-speed-control run included), with a
    zoom where the trajectories differ most."""
    fig = Figure(figsize=(11, 5.2))
    ax, axz = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    for a in (ax, axz):
        plot_road(road, ax=a)
        for name, res in runs.items():
            _line(a, name, res["x_m"], res["y_m"])
    ax.set_title(f"{label or road.name}: global trajectories", fontsize=10)
    # zoom at the largest offset of any run (the paper's lane-crossing case if present)
    name_max = max(runs, key=lambda n: float(np.max(np.abs(runs[n]["e_y_m"]))))
    ref = runs[name_max]
    k = int(np.argmax(np.abs(ref["e_y_m"])))
    cx, cy = ref["x_m"][k], ref["y_m"][k]
    axz.set_xlim(cx - 4, cx + 4)
    axz.set_ylim(cy - 4, cy + 4)
    axz.set_title(f"zoom at the largest offset ({LABELS.get(name_max, name_max)}, "
                  f"s = {ref['s_m'][k]:.0f} m)", fontsize=10)
    ax.legend(loc="best", fontsize=8)
    if axz.get_legend() is not None:
        axz.get_legend().remove()
    for a in (ax, axz):
        a.set_aspect("equal", adjustable="box")
        a.set_xlabel("X [m]")
        a.set_ylabel("Y [m]")
    fig.tight_layout()
    atomic_save_figure(fig, path, dpi=DPI)
    return fig


def plot_signal(runs: Mapping[str, SimResult], column: str, ylabel: str, path: str | Path,
                title: str, scale: float = 1.0, limit: float | None = None) -> Figure:
    """One signal of several runs against arc length, with the curve shaded."""
    fig = Figure(figsize=(10, 4))
    ax = fig.add_subplot(1, 1, 1)
    _shade_curve(ax, _curve_span(next(iter(runs.values()))))
    for name, res in runs.items():
        _line(ax, name, res["s_m"], scale * res[column])
    peak = max(float(np.max(np.abs(scale * r[column]))) for r in runs.values())
    if limit is not None and np.isfinite(limit):
        if peak >= 0.3 * abs(scale * limit):
            for sgn in (-1, 1):
                ax.axhline(sgn * scale * limit, color="k", ls=":", lw=0.8)
        else:  # the runs stay far inside: zoom on them and say where the limit is
            ax.set_ylim(-1.25 * peak, 1.25 * peak)
            ax.text(0.01, 0.02, f"lane marking at +-{scale * limit:.2f} (outside this view)",
                    transform=ax.transAxes, fontsize=8, color="0.3")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("arc length s [m]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    atomic_save_figure(fig, path, dpi=DPI)
    return fig


def steering_marks(a: SimResult, b: SimResult, n: int = 3, min_gap_m: float = 40.0
                   ) -> list[float]:
    """Arc lengths [m] of the ``n`` largest separated peaks of |delta_b - delta_a|.

    The paper marks three steering corrections P1-P3 where the LPV controller departs from
    the LTI one; here they are found from the data: the largest local differences, at
    least ``min_gap_m`` apart, in the order they occur along the road.
    """
    s = a["s_m"]
    diff = np.abs(np.interp(s, b["s_m"], b["steer_rad"]) - a["steer_rad"])
    order = np.argsort(diff)[::-1]
    marks: list[float] = []
    for i in order:
        if diff[i] <= 0:
            break
        if all(abs(s[i] - m) >= min_gap_m for m in marks):
            marks.append(float(s[i]))
        if len(marks) == n:
            break
    return sorted(marks)


def plot_steering(runs: Mapping[str, SimResult], path: str | Path, title: str,
                  half_window_m: float = 25.0) -> Figure:
    """Steering angle of every design with the paper's P1-P3 marks, and one zoom per mark
    (``+- half_window_m`` around it) where the designs differ."""
    fig = Figure(figsize=(11, 7))
    gs = fig.add_gridspec(2, 3, height_ratios=(1.2, 1.0))
    ax = fig.add_subplot(gs[0, :])
    deg = 180.0 / np.pi
    _shade_curve(ax, _curve_span(next(iter(runs.values()))))
    for name, res in runs.items():
        _line(ax, name, res["s_m"], deg * res["steer_rad"])
    marks: list[float] = []
    if "lti" in runs and "lpv_reduced" in runs:
        marks = steering_marks(runs["lti"], runs["lpv_reduced"])
    ref = runs.get("lpv_reduced")
    for j, sm in enumerate(marks):
        y = deg * float(np.interp(sm, ref["s_m"], ref["steer_rad"]))
        ax.axvline(sm, color="0.4", lw=0.7, ls=":")
        ax.annotate(f"P{j + 1}", (sm, y), xytext=(4, 8), textcoords="offset points",
                    fontsize=9, fontweight="bold")
        axz = fig.add_subplot(gs[1, j])
        lo, hi = sm - half_window_m, sm + half_window_m
        vals = []
        for name, res in runs.items():
            keep = (res["s_m"] >= lo) & (res["s_m"] <= hi)
            _line(axz, name, res["s_m"][keep], deg * res["steer_rad"][keep])
            vals.append(deg * res["steer_rad"][keep])
        v = np.concatenate(vals) if vals else np.zeros(1)
        pad = 0.1 * max(float(np.ptp(v)) if v.size else 0.0, 1e-3)
        if v.size:
            axz.set_ylim(float(v.min()) - pad, float(v.max()) + pad)
        axz.set_xlim(lo, hi)
        axz.axvline(sm, color="0.4", lw=0.7, ls=":")
        axz.set_title(f"zoom on P{j + 1} (s = {sm:.0f} m)", fontsize=9)
        axz.set_xlabel("arc length s [m]")
        axz.grid(alpha=0.3)
        if j == 0:
            axz.set_ylabel("steering angle [deg]")
    ax.set_title(title + (": P1-P3 = the three largest steering differences LPV reduced vs "
                          "LTI, found from the data" if marks else ""), fontsize=10)
    ax.legend(loc="best", fontsize=8)
    ax.set_ylabel("steering angle [deg]")
    ax.set_xlabel("arc length s [m]")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    atomic_save_figure(fig, path, dpi=DPI)
    return fig


def plot_speed_roll(runs: Mapping[str, SimResult], path: str | Path,
                    roll_max_rad: float | None = None) -> Figure:
    """The paper's roll comparison: LPV with the roll-limited speed control against LTI
    without it (constant cruise speed), with the roll bound phi_max."""
    fig = Figure(figsize=(10, 6.5))
    ax1, ax2 = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2, sharex=None)
    span = _curve_span(next(iter(runs.values())))
    for a in (ax1, ax2):
        _shade_curve(a, span)
    for name, res in runs.items():
        _line(ax1, name, res["s_m"], 3.6 * res["vx_mps"])
        _line(ax2, name, res["s_m"], np.degrees(res["roll_rad"]))
    with_sc = [r for r in runs.values() if r.meta.get("speed_control", True)]
    if with_sc:
        ref = with_sc[0]
        ax1.plot(ref["s_m"], 3.6 * ref["speed_des_mps"], "k:", lw=0.9,
                 label="roll-limited speed target")
    if roll_max_rad is not None:
        for sgn in (-1, 1):
            ax2.axhline(sgn * np.degrees(roll_max_rad), color="k", ls="-.", lw=0.9,
                        label=f"phi_max = {np.degrees(roll_max_rad):.1f} deg" if sgn > 0
                        else None)
    ax1.set_ylabel("speed [km/h]")
    ax2.set_ylabel("roll angle [deg]")
    ax2.set_xlabel("arc length s [m]")
    ax1.set_title("roll: LPV with roll-limited speed control vs LTI at constant cruise speed "
                  "(the paper's comparison)", fontsize=10)
    for a in (ax1, ax2):
        a.grid(alpha=0.3)
        a.legend(loc="best", fontsize=8)
    fig.tight_layout()
    atomic_save_figure(fig, path, dpi=DPI)
    return fig


#: (run column, label, scale, index in theta) of the scheduling figure.
SCHEDULING = (("theta1", "V_x [m/s]", 1.0, 0), ("theta2", "2C_f [kN/rad]", 1e-3, 1),
              ("theta4", "2C_r [kN/rad]", 1e-3, 3))


def plot_scheduling(runs: Mapping[str, SimResult], theta_data: np.ndarray | None,
                    path: str | Path) -> Figure:
    """Measured V_x, 2C_f, 2C_r on the interchange against the collected data.

    Left: the signals along the road with the collected minimum and maximum as dashed lines
    (the axes cover both, so the data range is visible). Right: the planes (V_x, 2C_f) and
    (V_x, 2C_r) with every collected sample in grey and the runs on top.
    """
    fig = Figure(figsize=(12, 7.5))
    gs = fig.add_gridspec(3, 2, width_ratios=(1.6, 1.0))
    th = None if theta_data is None else np.atleast_2d(np.asarray(theta_data, float))
    for i, (col, label, scale, j) in enumerate(SCHEDULING):
        ax = fig.add_subplot(gs[i, 0])
        vals = []
        for name, res in runs.items():
            _line(ax, name, res["s_m"], scale * res[col], lw=1.0)
            vals.append(scale * res[col])
        if th is not None:
            lo, hi = scale * th[:, j].min(), scale * th[:, j].max()
            ax.axhline(lo, color="k", ls="--", lw=0.8, label="collected min / max")
            ax.axhline(hi, color="k", ls="--", lw=0.8)
            vals.append(np.array([lo, hi]))
        v = np.concatenate(vals)
        pad = 0.06 * max(float(np.ptp(v)), 1e-9)
        ax.set_ylim(float(v.min()) - pad, float(v.max()) + pad)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if i == 0:
            ax.set_title("scheduling variables on the interchange vs the collected range",
                         fontsize=10)
            ax.legend(loc="best", fontsize=7)
        if i == 2:
            ax.set_xlabel("arc length s [m]")
    right = gs[:, 1].subgridspec(2, 1)
    for i, (col, label, scale, j) in enumerate(SCHEDULING[1:]):
        ax = fig.add_subplot(right[i, 0])
        if th is not None:
            ax.plot(th[:, 0], scale * th[:, j], ".", ms=1.5, color="0.7",
                    label="collected samples")
        for name, res in runs.items():
            ax.plot(res["theta1"], scale * res[col], color=COLORS.get(name), lw=1.0,
                    label=LABELS.get(name, name))
        ax.set_xlabel("V_x [m/s]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(loc="best", fontsize=7, markerscale=4)
    fig.tight_layout()
    atomic_save_figure(fig, path, dpi=DPI)
    return fig


def legend_proxy(color: str, label: str, **kw: object) -> Line2D:
    """A legend entry for an artist that has none (3-D collections, box edges)."""
    return Line2D([0], [0], color=color, label=label, **kw)
