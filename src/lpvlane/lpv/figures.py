"""The paper's reduction figures: v_m against m, theta_i against theta_hat_i, eta trajectory.

Matplotlib ``Figure`` objects without pyplot state (no display needed, nothing to close);
every figure is written with :func:`lpvlane.atomic.atomic_save_figure`, the one atomic
figure writer of lpvlane, so a reader never sees a half-written image.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from lpvlane.atomic import atomic_save_figure
from lpvlane.conventions import THETA_UNITS
from lpvlane.lpv.polytope import Box, Simplex
from lpvlane.lpv.reduction import Reduction

#: Display scale and unit of each theta entry (stiffness in kN/rad).
_DISPLAY = {"N/rad": (1e-3, "kN/rad"), "N s/(m rad)": (1e-3, "kN s/(m rad)")}


def _save(fig: Figure, path: str | Path, dpi: int = 150, tight_bbox: bool = False) -> Path:
    # Figures laid out with tight_layout need no bbox_inches="tight" (which draws the whole
    # figure a second time to measure it); only the 3-D eta figure (no tight_layout) uses it.
    return atomic_save_figure(fig, path, dpi=dpi, **({"bbox_inches": "tight"} if tight_bbox
                                                     else {}))


def figure_vm(v_m: np.ndarray, m_chosen: int, path: str | Path) -> Path:
    """Fraction of total variation v_m against m (the paper's Fig. 'fraction'), and
    1 - v_m on a log axis so that values close to 1 (0.9993 vs 0.9999) stay distinguishable."""
    v = np.asarray(v_m, float)
    ms = np.arange(1, v.size + 1)
    fig = Figure(figsize=(9, 3.4))
    ax, axl = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    ax.plot(ms, v, "o-", color="tab:blue")
    ax.plot([m_chosen], [v[m_chosen - 1]], "s", color="tab:red", ms=9, mfc="none",
            label=f"chosen m = {m_chosen}: v_m = {v[m_chosen - 1]:.4f}")
    ax.set_xlabel("reduced dimension m")
    ax.set_ylabel("fraction of total variation $v_m$")
    ax.set_ylim(min(0.0, v.min() - 0.05), 1.02)
    ax.legend(loc="lower right", fontsize=8)
    rest = 1.0 - v
    keep = rest > 1e-15
    axl.semilogy(ms[keep], rest[keep], "o-", color="tab:blue")
    if keep[m_chosen - 1]:
        axl.semilogy([m_chosen], [rest[m_chosen - 1]], "s", color="tab:red", ms=9, mfc="none",
                     label=f"m = {m_chosen}: 1 - v_m = {rest[m_chosen - 1]:.1e}")
        axl.legend(loc="upper right", fontsize=8)
    for m_i, r_i in zip(ms[keep], rest[keep]):
        axl.annotate(f"{1 - r_i:.4f}", (m_i, r_i), xytext=(4, 4), textcoords="offset points",
                     fontsize=7)
    axl.set_xlabel("reduced dimension m")
    axl.set_ylabel("$1 - v_m$ (log)")
    axl.set_title(f"1 - v_m (m = {v.size} gives 0, not drawn)", fontsize=9)
    for a in (ax, axl):
        a.set_xticks(ms)
        a.grid(True, alpha=0.3, which="both")
    fig.tight_layout()
    return _save(fig, path)


def figure_reconstruction(theta: np.ndarray, theta_hat: np.ndarray, names: tuple[str, ...],
                          path: str | Path, t_s: np.ndarray | None = None) -> Path:
    """theta_i (red) and theta_hat_i (blue), as in the paper's Fig. 'approx', with units, and
    the residual theta_i - theta_hat_i in a panel next to each."""
    th = np.asarray(theta, float)
    hat = np.asarray(theta_hat, float)
    l = th.shape[1]
    x = np.arange(th.shape[0]) if t_s is None else np.asarray(t_s, float)
    xlabel = "sample" if t_s is None else "time (runs laid end to end) [s]"
    fig = Figure(figsize=(11, 2.0 * l))
    axes = fig.subplots(l, 2, squeeze=False, sharex=True,
                        gridspec_kw={"width_ratios": (1.6, 1.0)})
    for i in range(l):
        unit = THETA_UNITS[i] if i < len(THETA_UNITS) else ""
        scale, shown = _DISPLAY.get(unit, (1.0, unit))
        ax, axr = axes[i]
        ax.plot(x, scale * th[:, i], color="tab:red", lw=1.0, label=r"$\theta_%d$" % (i + 1))
        ax.plot(x, scale * hat[:, i], color="tab:blue", lw=0.8, ls="--",
                label=r"$\hat\theta_%d$" % (i + 1))
        ax.set_ylabel(f"{names[i]} [{shown}]", fontsize=8)
        ax.set_title(f"theta_{i + 1} = {names[i]}", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
        res = scale * (th[:, i] - hat[:, i])
        axr.plot(x, res, color="0.3", lw=0.7)
        axr.axhline(0.0, color="k", lw=0.5)
        rng = float(np.ptp(scale * th[:, i])) or 1.0
        axr.set_title(f"residual theta - theta_hat (max {np.max(np.abs(res)):.3g} {shown}, "
                      f"{100 * np.max(np.abs(res)) / rng:.1f} % of the range)", fontsize=8)
        axr.set_ylabel(f"[{shown}]", fontsize=8)
        for a in (ax, axr):
            a.grid(True, alpha=0.3)
    for a in axes[-1]:
        a.set_xlabel(xlabel, fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def _simplex_faces(v: np.ndarray) -> list[np.ndarray]:
    return [v[[i for i in range(4) if i != k]] for k in range(4)]


def _box_edges(box: Box) -> list[tuple[np.ndarray, np.ndarray]]:
    bits = box.bits.astype(int)
    verts = box.vertices
    edges = []
    for a in range(len(verts)):
        for b in range(a + 1, len(verts)):
            if np.abs(bits[a] - bits[b]).sum() == 1:
                edges.append((verts[a], verts[b]))
    return edges


def figure_eta(h: np.ndarray, polytope: Simplex | Box, box: Box, path: str | Path,
               overlay: Mapping[str, np.ndarray] | None = None) -> Path:
    """Reduced trajectory eta with the chosen polytope (labelled vertices) and the box.

    ``overlay`` maps labels to further eta trajectories drawn on top (e.g. the interchange
    runs: is the test drive inside the polytope?). For m > 3 the first three coordinates are
    drawn (a projection of the polytope).
    """
    h = np.asarray(h, float)
    m = h.shape[1]
    fig = Figure(figsize=(7, 6) if m >= 3 else (6, 4.5))
    handles = [Line2D([0], [0], ls="", marker=".", color="tab:blue", label="collected eta(t)")]
    v = np.asarray(polytope.vertices)
    colors = ("tab:orange", "tab:green", "tab:purple", "tab:brown")
    if m >= 3:
        ax = fig.add_subplot(projection="3d")
        ax.plot(h[:, 0], h[:, 1], h[:, 2], ".", ms=1.0, color="tab:blue", alpha=0.4)
        if isinstance(box, Box) and m == 3:
            for a, b in _box_edges(box):
                ax.plot(*np.vstack([a, b]).T, color="grey", lw=0.7)
            handles.append(Line2D([0], [0], color="grey", lw=0.7,
                                  label="box of the reduced data (2^m corners)"))
        v3 = v[:, :3]
        if isinstance(polytope, Simplex) and m == 3:
            ax.add_collection3d(Poly3DCollection(_simplex_faces(v3), alpha=0.12,
                                                 facecolor="tab:orange", edgecolor="tab:red"))
        ax.scatter(v3[:, 0], v3[:, 1], v3[:, 2], color="tab:red", s=25)
        for k, p in enumerate(v3):
            ax.text(p[0], p[1], p[2], f" v{k + 1}", color="tab:red", fontsize=9)
        for (name, e), c in zip((overlay or {}).items(), colors):
            e = np.atleast_2d(np.asarray(e, float))
            ax.plot(e[:, 0], e[:, 1], e[:, 2], color=c, lw=1.6, zorder=10)
            handles.append(Line2D([0], [0], color=c, lw=1.6, label=name))
        ax.set_xlabel(r"$\eta_1$")
        ax.set_ylabel(r"$\eta_2$")
        ax.set_zlabel(r"$\eta_3$")
    else:
        ax = fig.add_subplot(1, 1, 1)
        y = h[:, 1] if m == 2 else np.zeros(h.shape[0])
        ax.plot(h[:, 0], y, ".", ms=1.0, color="tab:blue")
        vy = v[:, 1] if m == 2 else np.zeros(len(v))
        if m == 2:
            lo, hi = box.lower, box.upper
            ax.plot([lo[0], hi[0], hi[0], lo[0], lo[0]], [lo[1], lo[1], hi[1], hi[1], lo[1]],
                    color="grey", lw=0.8)
            handles.append(Line2D([0], [0], color="grey", lw=0.8, label="box"))
            if isinstance(polytope, Simplex):
                ax.fill(v[:, 0], v[:, 1], alpha=0.15, color="tab:orange")
            ax.set_ylabel(r"$\eta_2$")
        ax.plot(v[:, 0], vy, "o", color="tab:red")
        for k in range(len(v)):
            ax.annotate(f"v{k + 1}", (v[k, 0], vy[k]), xytext=(4, 4),
                        textcoords="offset points", color="tab:red", fontsize=9)
        for (name, e), c in zip((overlay or {}).items(), colors):
            e = np.atleast_2d(np.asarray(e, float))
            ax.plot(e[:, 0], e[:, 1] if m == 2 else np.zeros(len(e)), color=c, lw=1.6)
            handles.append(Line2D([0], [0], color=c, lw=1.6, label=name))
        ax.set_xlabel(r"$\eta_1$")
        ax.grid(True, alpha=0.3)
    handles.insert(1, Line2D([0], [0], ls="", marker="o", color="tab:red",
                             label=f"{polytope.kind} vertices v1..v{len(v)}"))
    ax.legend(handles=handles, fontsize=8, loc="upper left")
    return _save(fig, path, tight_bbox=True)


def reduction_figures(red: Reduction, theta: np.ndarray, folder: str | Path,
                      t_s: np.ndarray | None = None,
                      overlay_theta: Mapping[str, np.ndarray] | None = None) -> list[Path]:
    """All three figures into ``folder``: vm.png, theta_reconstruction.png, eta_polytope.png.

    ``overlay_theta`` maps labels to further theta trajectories (N, l) whose eta is drawn on
    top of the polytope figure (the report passes the interchange runs).
    """
    out = Path(folder)
    h = red.eta_of_theta(theta)
    overlay = {k: red.eta_of_theta(np.atleast_2d(v)) for k, v in (overlay_theta or {}).items()}
    return [
        figure_vm(red.pca.v_m, red.m, out / "vm.png"),
        figure_reconstruction(theta, red.theta_hat(h), red.pca.theta_names,
                              out / "theta_reconstruction.png", t_s),
        figure_eta(h, red.polytope, red.eta_box, out / "eta_polytope.png", overlay),
    ]
