"""Road plots (matplotlib, safe under the non-interactive Agg backend)."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

from lpvlane.atomic import atomic_save_figure
from lpvlane.errors import ParameterError
from lpvlane.road.geometry import Road

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["plot_road"]


def plot_road(
    road: Road,
    ax: "Axes | None" = None,
    path: str | os.PathLike[str] | None = None,
    title: str | None = None,
    lane_width_m: float | None = None,
    step_m: float = 1.0,
) -> "Figure":
    """Draw the lane centre (dashed) and the lane boundaries of ``road``.

    Parameters
    ----------
    road : Road
        Road to draw.
    ax : matplotlib Axes, optional
        Axes to draw into; a new figure is created when omitted (no pyplot state is used).
    path : path-like, optional
        Save the figure there atomically (temporary file + ``os.replace``).
    title : str, optional
        Axes title; defaults to the road name.
    lane_width_m : float, optional
        Lane width [m]; defaults to ``road.lane_width_m`` (3.5 m unless set).
    step_m : float
        Sampling step along the road [m], in (0, 50].

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not isinstance(road, Road):
        raise ParameterError("road", road, "a Road", "plot_road")
    width = road.lane_width_m if lane_width_m is None else float(lane_width_m)
    if not (0.0 < width <= 20.0):
        raise ParameterError("lane_width_m", lane_width_m, "(0, 20] m", "plot_road")
    if not (0.0 < step_m <= 50.0):
        raise ParameterError("step_m", step_m, "(0, 50] m", "plot_road")
    if ax is None:
        # Figure() without pyplot: no GUI backend is touched and nothing leaks between calls.
        from matplotlib.figure import Figure

        fig = Figure(figsize=(7.0, 6.0), constrained_layout=True)
        ax = fig.add_subplot(1, 1, 1)
    else:
        fig = ax.figure  # type: ignore[assignment]
    s = np.linspace(0.0, road.length_m, max(2, int(np.ceil(road.length_m / step_m)) + 1))
    centre = road.position(s)
    left = road.frenet_to_xy(s, 0.5 * width)
    right = road.frenet_to_xy(s, -0.5 * width)
    ax.plot(left[:, 0], left[:, 1], color="0.2", lw=1.0, label="lane boundary")
    ax.plot(right[:, 0], right[:, 1], color="0.2", lw=1.0)
    ax.plot(centre[:, 0], centre[:, 1], color="tab:blue", lw=0.8, ls="--", label="lane centre")
    ax.plot(centre[0, 0], centre[0, 1], "o", color="tab:green", label="start")
    ax.plot(centre[-1, 0], centre[-1, 1], "s", color="tab:red", label="end")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("X (east) [m]")
    ax.set_ylabel("Y (north) [m]")
    ax.set_title(title if title is not None else f"{road.name} ({road.length_m:.0f} m)")
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, lw=0.3)
    if path is not None:
        atomic_save_figure(fig, path)  # the one atomic figure writer (lpvlane.atomic)
    return fig  # type: ignore[return-value]
