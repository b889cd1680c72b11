"""Arc-length parametrised lane-centre geometry built from straights, clothoids and arcs.

Conventions (see :mod:`lpvlane.conventions`): global frame X east, Y north; heading ``psi``
counter-clockwise from X; curvature ``kappa`` positive for a LEFT bend; the Frenet lateral
offset is positive to the LEFT of the direction of travel; ``heading_error = psi - psi_road``.

Exactness
---------
* Straights and arcs use the closed form ``p(u) = p0 + u sinc(kappa u / 2) t(psi0 + kappa u / 2)``
  (chord form: no ``1/kappa`` cancellation for gentle arcs, exact for ``kappa = 0``).
* Clothoids (curvature linear in ``s``) are integrated once, at construction, with 6-point
  Gauss-Legendre quadrature on sub-intervals of at most 0.5 m and the partial sums stored as
  nodes; a query integrates from the nearest node below with the same rule. The integrand is
  ``cos/sin`` of a quadratic, so the rule error over 0.5 m is at round-off level for any
  ``|kappa| <= 1 1/m`` (checked against ``scipy.special.fresnel`` in the tests: < 1e-9 m).

Beyond the road ends
--------------------
``position``/``heading``/``curvature`` continue the road by its END TANGENTS (straight lines,
curvature 0). ``project`` clamps ``s_m`` to ``[0, length_m]`` and sets ``clamped=True``; its
``lateral_m``/``heading_error_rad`` are then measured from the tangent extension (so they stay
meaningful just past the end) and ``curvature`` is 0.

Performance (measured on the development machine, Python 3, numpy)
-------------------------------------------------------------------
* ``project_fast`` with the previous step's ``s`` as hint: the numba kernel
  :func:`lpvlane.road._kernel.project_hint` (bit-identical to the former pure-Python Newton);
  ~0.2 us inside compiled code (the compiled closed loop), ~5 us per call from Python (argument
  boxing of the road arrays dominates); recovered ``s``/lateral errors < 1e-12 m.
* ``project`` on arrays: ~3-7 us per point for 1e4 points; ~0.2 ms fixed cost per call, so use
  ``project_fast`` inside a simulation loop. ``project_fast`` without a hint takes the same
  ~0.2 ms (global KD-tree search).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence, Union

import numpy as np

from lpvlane.errors import ParameterError
from lpvlane.road import _kernel
from lpvlane.validation import check_range

__all__ = ["Straight", "Clothoid", "Arc", "Segment", "Road", "Projection", "make_road"]

_MAX_SEGMENT_M = 1.0e6
_MAX_KAPPA_1PM = 1.0  # radius >= 1 m; the quadrature error bound above assumes this
_NODE_STEP_M = 0.5
# 6-point Gauss-Legendre rule on [-1, 1].
_GL_X, _GL_W = np.polynomial.legendre.leggauss(6)
_GL_XL = [float(v) for v in _GL_X]
_GL_WL = [float(v) for v in _GL_W]
_KIND_CONST, _KIND_CLOTHOID = 0, 1


def _check_length(value: object, field: str, context: str) -> float:
    return check_range(field, value, 0.0, _MAX_SEGMENT_M, low_open=True, context=context)


def _check_kappa(value: object, field: str, context: str) -> float:
    return check_range(field, value, -_MAX_KAPPA_1PM, _MAX_KAPPA_1PM, context=context)


@dataclass(frozen=True)
class Straight:
    """Straight segment.

    Parameters
    ----------
    length_m : float
        Length [m], in (0, 1e6].
    """

    length_m: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "length_m", _check_length(self.length_m, "length_m", "Straight"))

    @property
    def kappa_start(self) -> float:
        """Curvature at the start [1/m] (always 0)."""
        return 0.0

    @property
    def kappa_end(self) -> float:
        """Curvature at the end [1/m] (always 0)."""
        return 0.0


@dataclass(frozen=True)
class Clothoid:
    """Clothoid (Euler spiral): curvature varies linearly with arc length.

    Parameters
    ----------
    length_m : float
        Length [m], in (0, 1e6].
    kappa_start, kappa_end : float
        Signed curvature at the start and end [1/m], positive = left bend, ``|kappa| <= 1``.
    """

    length_m: float
    kappa_start: float
    kappa_end: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "length_m", _check_length(self.length_m, "length_m", "Clothoid"))
        object.__setattr__(
            self, "kappa_start", _check_kappa(self.kappa_start, "kappa_start", "Clothoid")
        )
        object.__setattr__(self, "kappa_end", _check_kappa(self.kappa_end, "kappa_end", "Clothoid"))


@dataclass(frozen=True)
class Arc:
    """Circular arc of constant curvature.

    Give exactly one of ``length_m`` or ``angle_deg``; the other is filled in.

    Parameters
    ----------
    length_m : float or None
        Arc length [m].
    radius_m : float
        Radius [m], >= 1 m.
    direction : {"left", "right"}
        Turning direction; "left" gives positive curvature.
    angle_deg : float or None
        Turned angle [deg], > 0.
    """

    length_m: float | None = None
    radius_m: float | None = None
    direction: str = "left"
    angle_deg: float | None = None

    def __post_init__(self) -> None:
        r = self.radius_m
        if r is None or not isinstance(r, (int, float)) or not math.isfinite(r) or r < 1.0:
            raise ParameterError("radius_m", r, "finite radius >= 1 m", "Arc")
        if self.direction not in ("left", "right"):
            raise ParameterError("direction", self.direction, "'left' or 'right'", "Arc")
        if (self.length_m is None) == (self.angle_deg is None):
            raise ParameterError(
                "length_m", self.length_m, "give exactly one of length_m or angle_deg", "Arc"
            )
        if self.length_m is None:
            a = self.angle_deg
            if not isinstance(a, (int, float)) or not math.isfinite(a) or a <= 0.0:
                raise ParameterError("angle_deg", a, "finite angle > 0 deg", "Arc")
            length = _check_length(math.radians(a) * r, "length_m", "Arc")
            object.__setattr__(self, "length_m", length)
        else:
            length = _check_length(self.length_m, "length_m", "Arc")
            object.__setattr__(self, "length_m", length)
            object.__setattr__(self, "angle_deg", math.degrees(length / r))
        object.__setattr__(self, "radius_m", float(r))

    @classmethod
    def from_angle(cls, angle_deg: float, radius_m: float, direction: str = "left") -> "Arc":
        """Arc turning ``angle_deg`` [deg] on radius ``radius_m`` [m]."""
        return cls(None, radius_m, direction, angle_deg)

    @property
    def kappa_start(self) -> float:
        """Signed curvature [1/m]."""
        assert self.radius_m is not None
        return (1.0 if self.direction == "left" else -1.0) / self.radius_m

    @property
    def kappa_end(self) -> float:
        """Signed curvature [1/m] (equal to the start)."""
        return self.kappa_start


Segment = Union[Straight, Clothoid, Arc]


class Projection(NamedTuple):
    """Frenet projection of a point (scalars, or arrays of the broadcast input shape).

    Attributes
    ----------
    s_m : arc length of the foot point [m], clamped to ``[0, length_m]``.
    lateral_m : signed offset, positive LEFT of the lane centre [m].
    heading_error_rad : ``psi - psi_road(s)`` wrapped to [-pi, pi) [rad]; NaN if psi not given.
    curvature : road curvature at the foot point [1/m] (0 beyond the ends).
    clamped : True where the foot point lies before the start or past the end.
    """

    s_m: float | np.ndarray
    lateral_m: float | np.ndarray
    heading_error_rad: float | np.ndarray
    curvature: float | np.ndarray
    clamped: bool | np.ndarray


def _wrap(a: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi) [rad]."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class Road:
    """Lane centre line built from segments, with exact vectorised queries and projection.

    Parameters
    ----------
    segments : sequence of Straight, Clothoid, Arc
        Joined in order with continuous position and heading.
    x0_m, y0_m, psi0_rad : float
        Start pose of the centre line [m, m, rad].
    name : str
        Label used in plots and logs.
    lane_width_m : float
        Lane width [m] (for plots), in (0, 10].
    table_step_m : float
        Spacing of the dense lookup table used for the coarse nearest search [m], in [0.05, 2].
    """

    def __init__(
        self,
        segments: Sequence[Segment],
        x0_m: float = 0.0,
        y0_m: float = 0.0,
        psi0_rad: float = 0.0,
        name: str = "road",
        lane_width_m: float = 3.5,
        table_step_m: float = 0.25,
    ) -> None:
        segs = tuple(segments)
        if not segs or not all(isinstance(g, (Straight, Clothoid, Arc)) for g in segs):
            raise ParameterError("segments", segs, "non-empty sequence of Straight/Clothoid/Arc")
        for field, v in (("x0_m", x0_m), ("y0_m", y0_m), ("psi0_rad", psi0_rad)):
            if not math.isfinite(v):
                raise ParameterError(field, v, "finite number")
        if not (0.0 < lane_width_m <= 10.0):
            raise ParameterError("lane_width_m", lane_width_m, "(0, 10] m")
        if not (0.05 <= table_step_m <= 2.0):
            raise ParameterError("table_step_m", table_step_m, "[0.05, 2] m")
        self.segments = segs
        self.name = str(name)
        self.lane_width_m = float(lane_width_m)
        n = len(segs)
        self._s0 = np.zeros(n + 1)
        self._x0, self._y0, self._p0 = np.zeros(n), np.zeros(n), np.zeros(n)
        self._k0, self._dk = np.zeros(n), np.zeros(n)
        self._kind = np.zeros(n, dtype=np.int64)
        self._noff = np.full(n, -1, dtype=np.int64)
        self._nh = np.ones(n)
        self._nn = np.zeros(n, dtype=np.int64)
        nodes_x: list[np.ndarray] = []
        nodes_y: list[np.ndarray] = []
        n_nodes = 0
        x, y, p, s = float(x0_m), float(y0_m), float(psi0_rad), 0.0
        for i, g in enumerate(segs):
            length = float(g.length_m)  # type: ignore[arg-type]
            k0, k1 = float(g.kappa_start), float(g.kappa_end)
            self._s0[i], self._x0[i], self._y0[i], self._p0[i] = s, x, y, p
            self._k0[i], self._dk[i] = k0, (k1 - k0) / length
            if isinstance(g, Clothoid) and k1 != k0:
                self._kind[i] = _KIND_CLOTHOID
                m = max(1, math.ceil(length / _NODE_STEP_M))
                h = length / m
                nx, ny = self._clothoid_nodes(x, y, p, k0, self._dk[i], h, m)
                self._noff[i], self._nh[i], self._nn[i] = n_nodes, h, m
                nodes_x.append(nx)
                nodes_y.append(ny)
                n_nodes += m + 1
                x, y = float(nx[-1]), float(ny[-1])
            else:
                x, y = self._const_end(x, y, p, k0, length)
            p = p + k0 * length + 0.5 * self._dk[i] * length * length
            s += length
        self._s0[n] = s
        self.length_m: float = s
        self._nx = np.concatenate(nodes_x) if nodes_x else np.zeros(0)
        self._ny = np.concatenate(nodes_y) if nodes_y else np.zeros(0)
        self._end = (x, y, p)
        self.max_abs_curvature: float = float(
            max(max(abs(g.kappa_start), abs(g.kappa_end)) for g in segs)
        )
        m_tab = max(2, math.ceil(s / table_step_m) + 1)
        self.table_s_m = np.linspace(0.0, s, m_tab)
        self.table_step_m = s / (m_tab - 1)
        tx, ty, tp, tk = self._eval(self.table_s_m)
        self.table_x_m, self.table_y_m, self.table_psi_rad, self.table_kappa_1pm = tx, ty, tp, tk
        self._kdtree = None
        self._geo = (
            np.ascontiguousarray(self._s0),
            np.ascontiguousarray(np.column_stack(
                [self._x0, self._y0, self._p0, self._k0, self._dk, self._nh])),
            np.ascontiguousarray(np.column_stack([self._kind, self._noff, self._nn])),
            np.ascontiguousarray(self._nx), np.ascontiguousarray(self._ny),
            np.ascontiguousarray(self.table_s_m), np.ascontiguousarray(self.table_x_m),
            np.ascontiguousarray(self.table_y_m), np.array(_GL_XL), np.array(_GL_WL),
            np.array([s, self.table_step_m]),
        )

    # ------------------------------------------------------------------ construction helpers
    @staticmethod
    def _const_end(x: float, y: float, p: float, k: float, u: float) -> tuple[float, float]:
        half = 0.5 * k * u
        chord = u * (math.sin(half) / half if abs(half) > 1e-9 else 1.0 - half * half / 6.0)
        return x + chord * math.cos(p + half), y + chord * math.sin(p + half)

    @staticmethod
    def _clothoid_nodes(
        x: float, y: float, p: float, k0: float, dk: float, h: float, m: int
    ) -> tuple[np.ndarray, np.ndarray]:
        ua = np.arange(m) * h
        uq = ua[:, None] + 0.5 * h * (1.0 + _GL_X[None, :])
        ang = p + k0 * uq + 0.5 * dk * uq * uq
        dx = 0.5 * h * (np.cos(ang) @ _GL_W)
        dy = 0.5 * h * (np.sin(ang) @ _GL_W)
        xs = x + np.concatenate(([0.0], np.cumsum(dx)))
        return xs, y + np.concatenate(([0.0], np.cumsum(dy)))

    # ------------------------------------------------------------------ vectorised queries
    def _eval(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Exact (x, y, psi, kappa) at arc lengths ``s`` [m]; tangent extension outside."""
        s = np.asarray(s, dtype=float)
        shape = s.shape
        s = s.ravel()
        sc = np.clip(s, 0.0, self.length_m)
        i = np.clip(np.searchsorted(self._s0, sc, side="right") - 1, 0, len(self.segments) - 1)
        u = sc - self._s0[i]
        p0, k0, dk = self._p0[i], self._k0[i], self._dk[i]
        psi = p0 + k0 * u + 0.5 * dk * u * u
        kap = k0 + dk * u
        half = 0.5 * k0 * u
        chord = u * np.sinc(half / np.pi)
        x = self._x0[i] + chord * np.cos(p0 + half)
        y = self._y0[i] + chord * np.sin(p0 + half)
        cl = self._kind[i] == _KIND_CLOTHOID
        if np.any(cl):
            ic, uc = i[cl], u[cl]
            h = self._nh[ic]
            j = np.minimum(np.floor(uc / h).astype(np.int64), self._nn[ic] - 1)
            ua = j * h
            du = uc - ua
            uq = ua[:, None] + 0.5 * du[:, None] * (1.0 + _GL_X[None, :])
            ang = p0[cl][:, None] + k0[cl][:, None] * uq + 0.5 * dk[cl][:, None] * uq * uq
            base = self._noff[ic] + j
            x[cl] = self._nx[base] + 0.5 * du * (np.cos(ang) @ _GL_W)
            y[cl] = self._ny[base] + 0.5 * du * (np.sin(ang) @ _GL_W)
        ext = s - sc  # nonzero only beyond the ends: continue along the end tangent
        if np.any(ext != 0.0):
            x = x + ext * np.cos(psi)
            y = y + ext * np.sin(psi)
            kap = np.where(ext != 0.0, 0.0, kap)
        # [()] turns 0-d results into numpy scalars for scalar input.
        return tuple(a.reshape(shape)[()] for a in (x, y, psi, kap))  # type: ignore[return-value]

    def position(self, s_m: float | np.ndarray) -> np.ndarray:
        """Centre-line position at arc length ``s_m`` [m] -> array ``(..., 2)`` of (x, y) [m]."""
        x, y, _, _ = self._eval(s_m)
        return np.stack([x, y], axis=-1)

    def heading(self, s_m: float | np.ndarray) -> np.ndarray:
        """Centre-line heading ``psi_road(s)`` [rad] (continuous, not wrapped)."""
        return self._eval(s_m)[2]

    def curvature(self, s_m: float | np.ndarray) -> np.ndarray:
        """Signed curvature [1/m], positive left. At a join the value of the later segment."""
        return self._eval(s_m)[3]

    def frenet_to_xy(
        self, s_m: float | np.ndarray, lateral_m: float | np.ndarray
    ) -> np.ndarray:
        """Global point at arc length ``s_m`` and lateral offset ``lateral_m`` (left +) [m]."""
        x, y, p, _ = self._eval(s_m)
        d = np.asarray(lateral_m, dtype=float)
        return np.stack([x - d * np.sin(p), y + d * np.cos(p)], axis=-1)

    @property
    def segment_starts_m(self) -> np.ndarray:
        """Arc length of each segment start plus the road end [m] (joins are the interior ones)."""
        return self._s0.copy()

    @property
    def end_pose(self) -> tuple[float, float, float]:
        """(x [m], y [m], psi [rad]) at the road end."""
        return self._end

    @property
    def total_heading_change_rad(self) -> float:
        """``psi_road(L) - psi_road(0)`` [rad] (signed, unwrapped)."""
        return float(self._end[2] - self._p0[0])

    # ------------------------------------------------------------------ projection
    def _coarse(
        self, x: np.ndarray, y: np.ndarray, s_hint: np.ndarray | None, window_m: float
    ) -> np.ndarray:
        if s_hint is None:
            if self._kdtree is None:
                from scipy.spatial import cKDTree

                self._kdtree = cKDTree(np.column_stack([self.table_x_m, self.table_y_m]))
            _, idx = self._kdtree.query(np.column_stack([x.ravel(), y.ravel()]))
            return self.table_s_m[np.asarray(idx).reshape(x.shape)]
        w = max(1, math.ceil(window_m / self.table_step_m))
        i0 = np.rint(np.clip(s_hint, 0.0, self.length_m) / self.table_step_m).astype(np.int64)
        idx = np.clip(i0[..., None] + np.arange(-w, w + 1), 0, len(self.table_s_m) - 1)
        d2 = (self.table_x_m[idx] - x[..., None]) ** 2 + (self.table_y_m[idx] - y[..., None]) ** 2
        best = np.take_along_axis(idx, np.argmin(d2, axis=-1)[..., None], axis=-1)[..., 0]
        return self.table_s_m[best]

    def project(
        self,
        x_m: float | np.ndarray,
        y_m: float | np.ndarray,
        psi_rad: float | np.ndarray | None = None,
        s_hint: float | np.ndarray | None = None,
        window_m: float = 25.0,
    ) -> Projection:
        """Frenet projection of global points (vectorised).

        Coarse nearest search in the lookup table (global KD-tree, or a window of
        ``+-window_m`` around ``s_hint`` - use the hint when the road passes near itself), then
        Newton on the exact geometry: ``s += (P - c).t / (1 - kappa d)``.

        Parameters
        ----------
        x_m, y_m : float or array
            Global position [m].
        psi_rad : float or array, optional
            Vehicle heading [rad]; gives ``heading_error_rad`` (NaN when omitted).
        s_hint : float or array, optional
            Arc length near the answer [m].
        window_m : float
            Half width of the hinted search window [m].

        Returns
        -------
        Projection
            Scalars for scalar input, else arrays of the broadcast shape.
        """
        scalar = np.ndim(x_m) == 0 and np.ndim(y_m) == 0 and np.ndim(s_hint) == 0
        x, y = np.broadcast_arrays(np.asarray(x_m, float), np.asarray(y_m, float))
        x, y = np.atleast_1d(x).astype(float), np.atleast_1d(y).astype(float)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise ParameterError("x_m/y_m", (x_m, y_m), "finite positions")
        hint = None if s_hint is None else np.broadcast_to(np.asarray(s_hint, float), x.shape)
        s = self._coarse(x, y, hint, window_m)
        lo, hi = -self.table_step_m * 4 - 50.0, self.length_m + 50.0 + self.table_step_m * 4
        for _ in range(30):
            px, py, pp, pk = self._eval(s)
            dx, dy = x - px, y - py
            c, sn = np.cos(pp), np.sin(pp)
            lat = -dx * sn + dy * c
            step = (dx * c + dy * sn) / np.maximum(1.0 - pk * lat, 0.2)
            step = np.clip(step, -5.0, 5.0)
            s = np.clip(s + step, lo, hi)
            if np.max(np.abs(step)) < 1e-10:
                break
        px, py, pp, pk = self._eval(s)
        dx, dy = x - px, y - py
        lat = -dx * np.sin(pp) + dy * np.cos(pp)
        clamped = (s < 0.0) | (s > self.length_m)
        s_out = np.clip(s, 0.0, self.length_m)
        if psi_rad is None:
            he = np.full(x.shape, np.nan)
        else:
            he = _wrap(np.broadcast_to(np.asarray(psi_rad, float), x.shape) - pp)
        if scalar:
            return Projection(
                float(s_out[0]), float(lat[0]), float(he[0]), float(pk[0]), bool(clamped[0])
            )
        return Projection(s_out, lat, he, pk, clamped)

    def kernel_data(self) -> tuple:
        """Array form of the road for the compiled kernels (:mod:`lpvlane.road._kernel`)."""
        return self._geo

    def project_fast(
        self, x_m: float, y_m: float, psi_rad: float = math.nan, s_hint: float | None = None,
        window_m: float = 25.0,
    ) -> Projection:
        """Scalar projection for the control loop (compiled Newton from ``s_hint``).

        Same result as :meth:`project` (to rounding); :func:`lpvlane.road._kernel.project_hint`,
        about 1 us per call from Python. Without a hint, :meth:`project` (global KD-tree); when
        Newton does not converge or ends farther than ``window_m`` from the hint, the kernel's
        port of the windowed search of :meth:`project`. Pass the previous step's ``s_m``.
        """
        if s_hint is None or not math.isfinite(s_hint):
            return self.project(x_m, y_m, None if math.isnan(psi_rad) else psi_rad)
        s, lat, he, pk, clamped = _kernel.project_hint(
            self._geo, float(x_m), float(y_m), float(psi_rad), float(s_hint), float(window_m))
        return Projection(s, lat, he, pk, clamped)

    def __repr__(self) -> str:
        return (
            f"Road(name={self.name!r}, length_m={self.length_m:.1f}, "
            f"segments={len(self.segments)}, max_abs_curvature={self.max_abs_curvature:.5f})"
        )


def make_road(
    segments: Sequence[Segment],
    x0_m: float = 0.0,
    y0_m: float = 0.0,
    psi0_rad: float = 0.0,
    name: str = "road",
    lane_width_m: float = 3.5,
) -> Road:
    """Build a :class:`Road` from segments (thin factory, keyword names as in ``Road``)."""
    return Road(segments, x0_m, y0_m, psi0_rad, name=name, lane_width_m=lane_width_m)
