"""Lane-camera and IMU sensor models.

The camera samples lane-centre points ahead of the vehicle from the exact road geometry,
transforms them to the body frame (ISO 8855: x forward, y left), optionally adds Gaussian
lateral noise, and fits the cubic ``y(x) = c0 + c1 x + c2 x^2 + c3 x^3`` as a production lane
camera reports it. The lane-keeping errors are then computed FROM THE POLYNOMIAL (not from the
road), following :mod:`lpvlane.conventions`:

* foot point ``x*`` of a body-frame point ``(xq, 0)`` on the polynomial solves
  ``(x - xq) + y(x) y'(x) = 0`` (Newton from ``x = xq``);
* signed offset ``e = ((xq - x*)(-y') - y) / sqrt(1 + y'^2)`` (lane normal ``(-y', 1)`` points
  left), which reduces to ``-y(x*) sqrt(1 + y'^2)`` at the foot; for ``e_psi = 0`` this is
  ``e_y = -c0``;
* ``e_psi = psi - psi_road = -atan(y'(x*))`` (``atan(y')`` is the lane direction in the body
  frame); ``e_yL``, ``e_psiL`` likewise for ``xq = L`` (the look-ahead point
  ``CG + L (cos psi, sin psi)`` is ``(L, 0)`` in the body frame);
* ``curvature = y'' / (1 + y'^2)^1.5`` at the CG foot (``~= 2 c2``; positive for a left bend).

The points are sampled and fitted in the compiled kernel :func:`lpvlane.road._kernel.camera_frame`
(weighted least squares by Householder QR of the column-scaled Vandermonde matrix, the same
minimiser numpy's ``polyfit`` computes by SVD), which the compiled closed loop calls too.

Fit weighting: a cubic cannot follow a tight bend over the whole view (on R = 80 m the
quartic term of the arc is 0.6 m at 40 m), so the squared least-squares residuals are weighted
by ``1 / (1 + (x / fit_scale_m)^2)^4``, i.e. a point std ``~ (1 + (x / fit_scale_m)^2)^2``
growing with range as for a perspective camera. With the defaults, noise-free, on the 80 m arc
and ``|e_y| <= 0.5 m``,
``|e_psi| <= 0.05 rad``, the errors against the exact Frenet projection are below 5e-4 m for
``e_y`` and ``e_yL``, below 5e-4 rad for ``e_psi``/``e_psiL`` and about 2-3 % in curvature
(up to ~1e-3 with the clothoid-arc join in view); on
straights and clothoids the fit is essentially exact.

Timing: frames are taken at ``k / rate_hz`` and become available ``latency_s`` later; between
frames :meth:`LaneCamera.measure` returns the last frame (zero-order hold). Noise of frame ``k``
is drawn from ``default_rng([seed, k])``, so it does not depend on how often ``measure`` is
called.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Callable, Sequence, Union

import numpy as np

from lpvlane.errors import ParameterError
from lpvlane.validation import check_int, check_range
from lpvlane.road import _kernel
from lpvlane.road.geometry import Road

__all__ = ["CameraSettings", "LaneMeasurement", "LaneCamera", "ImuSettings", "Imu"]

Pose = Sequence[float]
PoseSource = Union[Pose, np.ndarray, Callable[[float], Pose]]


@dataclass(frozen=True)
class CameraSettings:
    """Lane-camera configuration.

    Attributes
    ----------
    rate_hz : frame rate [Hz], (0, 1000].
    latency_s : delay from capture to availability [s], [0, 1].
    detection_range_m : farthest lane point used [m], [5, 200].
    n_points : lane points sampled per frame, [6, 1000].
    noise_std_m : std of Gaussian noise on each point's body-frame y [m], [0, 1].
    seed : noise seed, non-negative integer.
    lookahead_m : look-ahead distance L for ``e_yL``/``e_psiL`` [m], [0, detection_range_m].
    min_range_m : nearest lane point used [m], [0, detection_range_m / 2].
    fit_scale_m : range scale of the fit weights [m], [1, 1000] (large = unweighted).
    """

    rate_hz: float = 20.0
    latency_s: float = 0.0
    detection_range_m: float = 40.0
    n_points: int = 30
    noise_std_m: float = 0.0
    seed: int = 0
    lookahead_m: float = 10.0
    min_range_m: float = 0.0
    fit_scale_m: float = 8.0

    def __post_init__(self) -> None:
        ctx = "CameraSettings"
        check_range("rate_hz", self.rate_hz, 0.0, 1000.0, low_open=True, context=ctx)
        check_range("latency_s", self.latency_s, 0.0, 1.0, context=ctx)
        check_range("detection_range_m", self.detection_range_m, 5.0, 200.0, context=ctx)
        check_int("n_points", self.n_points, 6, 1000, context=ctx)
        check_range("noise_std_m", self.noise_std_m, 0.0, 1.0, context=ctx)
        check_int("seed", self.seed, 0, 2**63 - 1, context=ctx)
        dr = float(self.detection_range_m)
        check_range("lookahead_m", self.lookahead_m, 0.0, dr, context=ctx)
        check_range("min_range_m", self.min_range_m, 0.0, 0.5 * dr, context=ctx)
        check_range("fit_scale_m", self.fit_scale_m, 1.0, 1000.0, context=ctx)


@dataclass(frozen=True)
class LaneMeasurement:
    """One camera frame (signs per :mod:`lpvlane.conventions`).

    Attributes
    ----------
    time_s : capture time of the frame [s] (available at ``time_s + latency_s``).
    e_y : CG lateral offset, positive left of the lane centre [m].
    e_psi : ``psi - psi_road`` at the CG projection [rad].
    e_yL : offset of the look-ahead point ``CG + L (cos psi, sin psi)`` [m].
    e_psiL : ``psi - psi_road`` at the look-ahead projection [rad].
    curvature : lane curvature at the CG projection, positive left [1/m].
    coefficients : ``(c0, c1, c2, c3)`` of ``y(x)`` in the body frame [m, -, 1/m, 1/m^2].
    valid : False before the first frame or when fewer than 6 lane points are visible (e.g.
        at the road end); the numbers are then those of the last valid frame (zeros if none).
    n_points_used : lane points in the fit.
    lookahead_m : L used for ``e_yL``/``e_psiL`` [m].
    """

    time_s: float
    e_y: float
    e_psi: float
    e_yL: float
    e_psiL: float
    curvature: float
    coefficients: tuple[float, float, float, float]
    valid: bool
    n_points_used: int = 0
    lookahead_m: float = 10.0

    @property
    def e_psiL_minus_e_psi(self) -> float:
        """Second disturbance channel ``e_psiL - e_psi`` [rad]."""
        return self.e_psiL - self.e_psi


def point_offsets(settings: CameraSettings) -> np.ndarray:
    """Arc-length offsets of the sampled lane points ahead of the CG foot point [m]."""
    return np.linspace(settings.min_range_m, settings.detection_range_m, settings.n_points)


def frame_noise(settings: CameraSettings, frame: int) -> np.ndarray:
    """Body-frame lateral noise of the lane points of frame ``frame`` [m]."""
    rng = np.random.default_rng([settings.seed, int(frame)])
    return rng.normal(0.0, settings.noise_std_m, settings.n_points)


class LaneCamera:
    """Lane camera with frame rate, latency (pose ring buffer) and seeded point noise.

    Parameters
    ----------
    settings : CameraSettings, optional
        Defaults to ``CameraSettings()``.
    road : Road, optional
        Road to observe; may instead be given to each :meth:`measure`/:meth:`snapshot` call.
    """

    def __init__(self, settings: CameraSettings | None = None, road: Road | None = None) -> None:
        if settings is not None and not isinstance(settings, CameraSettings):
            raise ParameterError("settings", settings, "CameraSettings or None", "LaneCamera")
        self.settings = settings if settings is not None else CameraSettings()
        self.road = road
        self._period_s = 1.0 / self.settings.rate_hz
        st = self.settings
        self._offsets = point_offsets(st)
        self._frame = np.zeros(_kernel.N_FRAME)
        self.reset()

    def reset(self) -> None:
        """Forget the pose history and the held frame (start of a new run)."""
        self._buf: deque[tuple[float, float, float, float]] = deque()
        self._last_k = -1
        self._last_t = -math.inf
        self._s_hint: float | None = None
        L = self.settings.lookahead_m
        zeros = (0.0, 0.0, 0.0, 0.0)
        self._held = LaneMeasurement(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, zeros, False, 0, L)

    def _road(self, road: Road | None) -> Road:
        r = road if road is not None else self.road
        if not isinstance(r, Road):
            raise ParameterError("road", r, "a Road (constructor or call argument)", "LaneCamera")
        return r

    def snapshot(
        self, pose: Pose, time_s: float = 0.0, road: Road | None = None, frame: int = 0,
        s_hint_m: float | None = None,
    ) -> LaneMeasurement:
        """Instantaneous frame for ``pose = (x [m], y [m], psi [rad])`` (no rate, no latency).

        ``frame`` selects the noise draw (``default_rng([seed, frame])``); ``s_hint_m`` is an
        arc length near the vehicle (needed where the road crosses itself).
        """
        rd = self._road(road)
        st = self.settings
        x, y, psi = (float(v) for v in pose)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(psi)):
            raise ParameterError("pose", pose, "finite (x_m, y_m, psi_rad)", "LaneCamera")
        hint = s_hint_m if s_hint_m is not None else self._s_hint
        s_cg = rd.project_fast(x, y, psi, hint).s_m
        self._s_hint = s_cg
        noisy = st.noise_std_m > 0.0
        noise = frame_noise(st, frame) if noisy else self._offsets  # (unused without noise)
        out = self._frame
        _kernel.camera_frame(rd.kernel_data(), x, y, psi, s_cg, self._offsets, noise, noisy,
                             st.detection_range_m, st.fit_scale_m, st.lookahead_m, out)
        n_used = int(out[_kernel.F_NUSED])
        if out[_kernel.F_VALID] == 0.0:
            h = self._held
            return LaneMeasurement(time_s, h.e_y, h.e_psi, h.e_yL, h.e_psiL, h.curvature,
                                   h.coefficients, False, n_used, st.lookahead_m)
        e_y, e_psi, e_yl, e_psil, kappa, c0, c1, c2, c3 = (float(v) for v in out[2:])
        return LaneMeasurement(
            time_s, e_y, e_psi, e_yl, e_psil, kappa, (c0, c1, c2, c3), True, n_used,
            st.lookahead_m)

    def _pose_at(self, t: float) -> tuple[float, float, float]:
        buf = self._buf
        if t <= buf[0][0]:
            return buf[0][1:]
        for (t0, x0, y0, p0), (t1, x1, y1, p1) in zip(buf, list(buf)[1:]):
            if t0 <= t <= t1:
                a = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
                dp = (p1 - p0 + math.pi) % (2.0 * math.pi) - math.pi
                return x0 + a * (x1 - x0), y0 + a * (y1 - y0), p0 + a * dp
        return buf[-1][1:]

    def measure(
        self, t_s: float, pose: PoseSource, road: Road | None = None, s_hint_m: float | None = None
    ) -> LaneMeasurement:
        """Camera output at controller time ``t_s`` [s] (call at any rate, times increasing).

        Parameters
        ----------
        t_s : float
            Current time [s]. A time earlier than the previous call resets the camera.
        pose : (x_m, y_m, psi_rad) or callable
            Current CG pose, stored in a ring buffer so that the frame captured at
            ``k / rate_hz`` uses the pose of that instant (linear interpolation between calls);
            or a function ``pose(t) -> (x, y, psi)`` giving the pose history directly.
        road : Road, optional
            Overrides the constructor's road.
        s_hint_m : float, optional
            Current arc length (recommended on roads that cross themselves).

        Returns
        -------
        LaneMeasurement
            The latest frame available at ``t_s`` (zero-order hold); ``valid=False`` before the
            first frame is available (``t_s < latency_s``).
        """
        if not math.isfinite(t_s):
            raise ParameterError("t_s", t_s, "finite time", "LaneCamera.measure")
        if t_s < self._last_t:
            self.reset()
        self._last_t = t_s
        st = self.settings
        if not callable(pose):
            x, y, psi = (float(v) for v in pose)
            self._buf.append((t_s, x, y, psi))
            # Keep only what later frames can still need (capture times > t - latency - period).
            keep_after = t_s - st.latency_s - self._period_s
            while len(self._buf) >= 2 and self._buf[1][0] <= keep_after:
                self._buf.popleft()
        k = math.floor((t_s - st.latency_s) / self._period_s + 1e-9)
        if k < 0 or k <= self._last_k:
            return self._held
        t_c = k * self._period_s
        pc = tuple(pose(t_c)) if callable(pose) else self._pose_at(t_c)
        m = self.snapshot(pc, t_c, road, frame=k, s_hint_m=s_hint_m)
        self._last_k = k
        self._held = m
        return m


@dataclass(frozen=True)
class ImuSettings:
    """Yaw-rate gyro: ``r_meas = r + bias + N(0, noise_std^2)``.

    Attributes
    ----------
    yaw_rate_noise_std_radps : white-noise std [rad/s], [0, 1].
    yaw_rate_bias_radps : constant bias [rad/s], [-0.1, 0.1].
    seed : noise seed, non-negative integer.
    """

    yaw_rate_noise_std_radps: float = 0.0
    yaw_rate_bias_radps: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        ctx = "ImuSettings"
        check_range("yaw_rate_noise_std_radps", self.yaw_rate_noise_std_radps, 0.0, 1.0,
                    context=ctx)
        check_range("yaw_rate_bias_radps", self.yaw_rate_bias_radps, -0.1, 0.1, context=ctx)
        check_int("seed", self.seed, 0, 2**63 - 1, context=ctx)


@dataclass
class Imu:
    """Yaw-rate sensor; the noise sequence is fixed by the seed (call order matters)."""

    settings: ImuSettings = field(default_factory=ImuSettings)

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Restart the noise sequence."""
        self._rng = np.random.default_rng(self.settings.seed)

    def measure(self, yaw_rate_radps: float) -> float:
        """Measured yaw rate [rad/s] for the true ``yaw_rate_radps`` [rad/s]."""
        st = self.settings
        std = st.yaw_rate_noise_std_radps
        noise = float(self._rng.normal(0.0, std)) if std > 0.0 else 0.0
        return float(yaw_rate_radps) + st.yaw_rate_bias_radps + noise
