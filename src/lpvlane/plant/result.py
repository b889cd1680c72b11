"""The one simulation result type of lpvlane: named, unit-suffixed columns.

:class:`SimResult` is a thin, immutable-by-convention wrapper around ``dict[str, ndarray]``
(all columns the same length) plus a ``meta`` dict. :class:`SimResultBuilder` preallocates the
columns and grows them geometrically so a closed loop can log one row per control step cheaply.
Files are written atomically (temporary file in the same directory, then ``os.replace``) so a
crash never leaves a half-written result behind.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Mapping, Sequence

import numpy as np

from lpvlane.atomic import atomic_save_figure, atomic_write
from lpvlane.errors import ConfigError, ParameterError

if TYPE_CHECKING:  # pragma: no cover
    import pandas
    from matplotlib.figure import Figure

#: Error state of the controller, ``x = [e_yL, de_y, e_psi, r]`` (:mod:`lpvlane.conventions`).
STATE_COLUMNS: tuple[str, ...] = ("e_yL_m", "de_y_mps", "e_psi_rad", "yaw_rate_radps")
#: Commands of the closed loop: road-wheel steering angle and longitudinal force.
INPUT_COLUMNS: tuple[str, ...] = ("steer_cmd_rad", "fx_cmd_n")
#: Panels of :func:`plot_results`: (column, axis label, scale, reference column or None).
PLOT_PANELS: tuple[tuple[str, str, float, str | None], ...] = (
    ("e_y_m", "lateral offset e_y [m]", 1.0, None),
    ("e_psi_rad", "heading error e_psi [deg]", 180.0 / np.pi, None),
    ("steer_rad", "steering angle delta [deg]", 180.0 / np.pi, None),
    ("vx_mps", "speed V_x [km/h]", 3.6, "speed_des_mps"),
    ("roll_rad", "roll angle phi [deg]", 180.0 / np.pi, None),
    ("theta2", "scheduling 2C_f (solid), 2C_r (dashed) [kN/rad]", 1e-3, "theta4"),
)


class SimResult:
    """Time series of one simulation.

    Parameters
    ----------
    columns : mapping of str to 1-D array
        Unit-suffixed column names (``"t_s"``, ``"vx_mps"``, ``"fz_fl_n"``, ``"kappa_fl"``...),
        all of equal length.
    meta : dict, optional
        Free, JSON-serialisable metadata (vehicle, settings, stop reason...).
    """

    def __init__(self, columns: Mapping[str, np.ndarray], meta: dict | None = None) -> None:
        cols = {str(k): np.asarray(v) for k, v in columns.items()}
        lengths = {k: v.shape for k, v in cols.items()}
        n = {s[0] if len(s) else -1 for s in lengths.values()}
        if any(v.ndim != 1 for v in cols.values()) or len(n) > 1:
            raise ParameterError("columns", lengths, "1-D arrays of one common length")
        self.columns: dict[str, np.ndarray] = cols
        self.meta: dict = dict(meta or {})

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f"no column {name!r}; columns: {self.names}") from None

    def __contains__(self, name: object) -> bool:
        return name in self.columns

    def __len__(self) -> int:
        return next(iter(self.columns.values())).shape[0] if self.columns else 0

    def __repr__(self) -> str:
        return f"SimResult({len(self)} rows, {len(self.columns)} columns)"

    @property
    def names(self) -> list[str]:
        """Column names in insertion order."""
        return list(self.columns)

    # -- accessors in the style of python-control's TimeResponseData ----------------------
    @property
    def name(self) -> str:
        """Run name (``meta["name"]``, "run" when unnamed)."""
        return str(self.meta.get("name", "run"))

    @property
    def time(self) -> np.ndarray:
        """Time vector [s] (column ``t_s``)."""
        return self["t_s"]

    @property
    def arc_length(self) -> np.ndarray:
        """Arc length along the road [m] (column ``s_m``)."""
        return self["s_m"]

    @property
    def states(self) -> np.ndarray:
        """Controller error state, shape (4, N): ``[e_yL, de_y, e_psi, r]`` (SI units)."""
        return np.vstack([self[c] for c in STATE_COLUMNS])

    @property
    def inputs(self) -> np.ndarray:
        """Closed-loop commands, shape (2, N): steering [rad] and longitudinal force [N]."""
        return np.vstack([self[c] for c in INPUT_COLUMNS])

    def signal(self, name: str, *, unit: str | None = None) -> np.ndarray:
        """One column, optionally converted: ``unit="deg"`` for a ``*_rad``/``*_radps`` column,
        ``"km/h"`` for a ``*_mps`` column."""
        x = self[name]
        if unit is None:
            return x
        factors = {("_rad", "deg"): 180.0 / np.pi, ("_radps", "deg/s"): 180.0 / np.pi,
                   ("_mps", "km/h"): 3.6}
        for (suffix, u), f in factors.items():
            if name.endswith(suffix) and unit == u:
                return f * x
        raise ParameterError("unit", unit, f"a unit convertible from {name!r} "
                             "(deg for *_rad, deg/s for *_radps, km/h for *_mps)")

    def at(self, time_s: float) -> dict[str, float]:
        """All columns linearly interpolated at ``time_s`` [s]."""
        t = self.time
        return {k: float(np.interp(time_s, t, v)) for k, v in self.columns.items()}

    def plot(self, path: str | Path | None = None, *, x: str = "s",
             others: Sequence["SimResult"] = ()) -> "Figure":
        """Plot this run (and ``others``) with :func:`plot_results`; optionally save to ``path``."""
        return plot_results([self, *others], path, x=x)

    def to_pandas(self) -> "pandas.DataFrame":
        """``pandas.DataFrame`` with one column per signal; ``meta`` goes into ``df.attrs``."""
        import pandas as pd

        df = pd.DataFrame(self.columns)
        df.attrs.update(self.meta)
        return df

    def to_parquet(self, path: str | Path) -> Path:
        """Write a Parquet file atomically; ``meta`` is stored as JSON in the schema metadata."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table({k: v for k, v in self.columns.items()})
        md = dict(table.schema.metadata or {})
        md[b"lpvlane_meta"] = json.dumps(self.meta, default=str).encode()
        table = table.replace_schema_metadata(md)
        return atomic_write(path, lambda tmp: pq.write_table(table, tmp))

    @classmethod
    def from_parquet(cls, path: str | Path) -> "SimResult":
        """Read a file written by :meth:`to_parquet`."""
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        md = table.schema.metadata or {}
        meta = json.loads(md[b"lpvlane_meta"]) if b"lpvlane_meta" in md else {}
        return cls({n: table.column(n).to_numpy() for n in table.column_names}, meta)

    @classmethod
    def from_csv(cls, path: str | Path) -> "SimResult":
        """Read a file written by :meth:`to_csv` (no meta; the run is named after the file)."""
        p = Path(path)
        try:
            with p.open(encoding="utf-8") as fh:
                names = fh.readline().strip().split(",")
            data = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise ConfigError(f"cannot read run file {p}: {exc}") from None
        if data.shape[1] != len(names):
            raise ConfigError(f"{p}: {data.shape[1]} columns but {len(names)} header names")
        return cls({n: data[:, i] for i, n in enumerate(names)}, {"name": p.stem})

    @classmethod
    def read(cls, path: str | Path) -> "SimResult":
        """Read a run file by its suffix (.parquet or .csv); one-line error otherwise."""
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"run file not found: {p}")
        if p.suffix == ".csv":
            return cls.from_csv(p)
        if p.suffix != ".parquet":
            raise ConfigError(f"{p}: a run file must be .parquet or .csv")
        try:
            res = cls.from_parquet(p)
        except (OSError, ValueError) as exc:  # pyarrow.ArrowInvalid is a ValueError
            raise ConfigError(f"{p}: not a readable Parquet run file ({exc})") from None
        res.meta.setdefault("name", p.stem)
        return res

    def to_csv(self, path: str | Path) -> Path:
        """Write a CSV file atomically (header = column names; meta is not written)."""
        names = self.names
        data = np.column_stack([self.columns[n].astype(float) for n in names]) if names else \
            np.zeros((0, 0))
        return atomic_write(path, lambda tmp: np.savetxt(
            tmp, data, delimiter=",", header=",".join(names), comments="", fmt="%.10g"))


class SimResultBuilder:
    """Row-wise logger with preallocated, geometrically grown column arrays.

    Parameters
    ----------
    names : iterable of str
        Column names (fixed at construction).
    capacity : int
        Initial number of rows.
    """

    def __init__(self, names: Iterable[str], capacity: int = 1024) -> None:
        self._names = list(names)
        self._index = {n: i for i, n in enumerate(self._names)}
        self._data = np.empty((max(int(capacity), 1), len(self._names)))
        self._n = 0

    @property
    def names(self) -> list[str]:
        """Column names in row order."""
        return list(self._names)

    def __len__(self) -> int:
        return self._n

    def _grow(self) -> None:
        new = np.empty((2 * self._data.shape[0], self._data.shape[1]))
        new[: self._n] = self._data[: self._n]
        self._data = new

    def append_array(self, row: np.ndarray) -> None:
        """Append one row given as an array in :attr:`names` order (the fast path)."""
        if self._n == self._data.shape[0]:
            self._grow()
        self._data[self._n] = row
        self._n += 1

    def append(self, row: Mapping[str, float]) -> None:
        """Append one row given as a mapping; every column must be present."""
        missing = set(self._names) - set(row)
        if missing:
            raise ParameterError("row", sorted(missing), f"values for every column {self._names}")
        self.append_array(np.fromiter((row[n] for n in self._names), float, len(self._names)))

    def finish(self, meta: dict | None = None) -> SimResult:
        """The rows logged so far as a :class:`SimResult` (the builder stays usable)."""
        block = self._data[: self._n]
        return SimResult({n: block[:, i].copy() for i, n in enumerate(self._names)}, meta)


def plot_results(results: Sequence[SimResult] | Mapping[str, SimResult],
                 path: str | Path | None = None, *, x: str = "s",
                 labels: Sequence[str] | None = None) -> "Figure":
    """Six panels of one or more runs: e_y, heading error, steering, speed, roll, scheduling.

    Parameters
    ----------
    results : runs, or a mapping label -> run.
    path : save the figure there atomically (.png, .svg, .pdf), optional.
    x : ``"s"`` (arc length [m]) or ``"t"`` (time [s]) on the abscissa.
    labels : legend labels (default: the mapping keys or each run's name).

    Returns
    -------
    matplotlib.figure.Figure (no pyplot state; safe without a display).
    """
    from matplotlib.figure import Figure

    if x not in ("s", "t"):
        raise ParameterError("x", x, "'s' (arc length) or 't' (time)", "plot_results")
    if isinstance(results, Mapping):
        labels = list(results) if labels is None else list(labels)
        runs = list(results.values())
    else:
        runs = list(results)
        labels = [r.name for r in runs] if labels is None else list(labels)
    if not runs:
        raise ParameterError("results", runs, "at least one SimResult", "plot_results")
    xcol, xlabel = ("s_m", "arc length s [m]") if x == "s" else ("t_s", "time t [s]")
    fig = Figure(figsize=(11, 9.5))
    axes = fig.subplots(3, 2, sharex=True).ravel()
    for ax, (col, ylabel, scale, ref) in zip(axes, PLOT_PANELS):
        for k, (res, lab) in enumerate(zip(runs, labels)):
            if col not in res or xcol not in res:
                continue
            color = f"C{k % 10}"
            ax.plot(res[xcol], scale * res[col], color=color, lw=1.1, label=lab)
            if ref is not None and ref in res:
                # speed: the target; scheduling: 2C_r next to 2C_f
                style = dict(ls="--", lw=0.9)
                if col == "vx_mps":
                    style.update(color="k" if len(runs) == 1 else color, lw=0.7)
                    ax.plot(res[xcol], scale * res[ref], label=f"{lab}: target"
                            if len(runs) > 1 else "speed target", **style)
                else:
                    ax.plot(res[xcol], scale * res[ref], color=color, **style)
        if col == "e_y_m":
            free = runs[0].meta.get("lane_free_half_width_m")
            if free:
                for sgn in (-1, 1):
                    ax.axhline(sgn * float(free), color="k", ls=":", lw=0.8)
        ax.set_ylabel(ylabel, fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes[-2:]:
        ax.set_xlabel(xlabel)
    axes[0].legend(fontsize=8, loc="best")
    axes[3].legend(fontsize=7, loc="best")
    fig.suptitle(", ".join(labels)[:120], fontsize=10)
    fig.tight_layout()
    if path is not None:
        atomic_save_figure(fig, path, dpi=110)
    return fig
