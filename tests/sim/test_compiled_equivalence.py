"""The compiled closed loop (lpvlane.sim.compiled) against its oracle, the Python loop.

Both run the same numerics (shared numba kernels for road, camera, estimator, membership and
plant), so the logs agree to rounding: max |e_y difference| <= 1e-9 m (docs/loop.md).
"""

import dataclasses

import re

import numpy as np
import pytest

from lpvlane.control.feedforward import FeedforwardSettings
from lpvlane.control.lateral import ScheduledStateFeedback, fixed_gain_controller
from lpvlane.errors import SimulationError
from lpvlane.experiments.collect import collection_controller
from lpvlane.road.camera import CameraSettings, ImuSettings
from lpvlane.road.geometry import Arc, Clothoid, Road, Straight
from lpvlane.road.presets import interchange
from lpvlane.sim import ClosedLoopSettings
from lpvlane.sim.closed_loop import LOG_COLUMNS, simulate
from lpvlane.sim.compiled import simulate_compiled, unsupported_reason
from lpvlane.synthesis.export import OnlineController
from lpvlane.vehicle import load_tyre, load_vehicle

VEH = load_vehicle()
TYRE = load_tyre()
TOL_EY_M = 1e-9


def _python(*args, **kw):
    return simulate(*args, engine="python", **kw)


def _short_road() -> Road:
    return Road([Straight(60.0), Clothoid(30.0, 0.0, 1 / 60), Arc(50.0, 60.0, "right"),
                 Clothoid(30.0, -1 / 60, 0.0), Straight(80.0)], name="short")


def _lpv_controller(kind: str, on_outside_raise: bool = False) -> ScheduledStateFeedback:
    """A scheduled controller around the collection LQR gain (simplex or box in eta)."""
    k0 = collection_controller(VEH, TYRE, 50 / 3.6)._gains[0]
    if kind == "simplex":
        verts = [[-2.0, -2.0], [3.0, -1.0], [-1.0, 2.5]]
    else:
        verts = [[a, b] for b in (-1.0, 1.0) for a in (-1.5, 1.5)]  # Box vertex order
    scale = np.array([1.0, 1.0, 1.0, 1.0, 1.0]) * np.array([5.0, 2e4, 1e3, 2e4, 1e3])
    data = {
        "design": f"test-{kind}",
        "gains": [(k0 * (1.0 + 0.1 * i)).tolist() for i in range(len(verts))],
        "normalization": {"offset": [15.0, 1.0e5, 6.0e3, 1.1e5, 7.0e3], "scale": scale.tolist()},
        "U_s": [[0.5, 0.1], [0.5, -0.3], [0.3, 0.6], [0.5, 0.2], [0.4, -0.7]],
        "polytope": {"vertices_eta": verts},
    }
    sched = OnlineController(data)
    if on_outside_raise:
        sched._coords.settings = dataclasses.replace(sched._coords.settings, on_outside="raise")
    return ScheduledStateFeedback(sched, VEH.steer_max_rad, design=data["design"])


def _compare(a, b):
    assert tuple(a.names) == tuple(b.names) == LOG_COLUMNS
    assert len(a["t_s"]) == len(b["t_s"])
    ma = {k: v for k, v in a.meta.items() if k not in ("wall_s", "engine")}
    mb = {k: v for k, v in b.meta.items() if k not in ("wall_s", "engine")}
    ma["stop_reason"], mb["stop_reason"] = (_rounded(m["stop_reason"]) for m in (ma, mb))
    assert ma == mb
    assert b.meta["engine"] == "compiled"
    assert np.max(np.abs(a["e_y_m"] - b["e_y_m"]), initial=0.0) <= TOL_EY_M
    # every other column to the same relative rounding level
    for c in LOG_COLUMNS:
        scale = max(1.0, float(np.max(np.abs(a[c]), initial=0.0)))
        assert np.max(np.abs(a[c] - b[c]), initial=0.0) <= 1e-9 * scale, c


def test_interchange_equal_to_the_python_loop():
    ctrl = collection_controller(VEH, TYRE, 50 / 3.6)
    st = ClosedLoopSettings()
    a = _python(VEH, TYRE, interchange(), ctrl, st, name="lqr")
    b = simulate_compiled(VEH, TYRE, interchange(), ctrl, st, name="lqr")
    assert a.meta["stop_reason"] == "road_end"
    _compare(a, b)


def test_transient_rear_slip_estimator_alike():
    """The transient regression 2 (lane curvature ahead from the held camera frame) and the
    correlated prior, the default since session 15: same estimates and logs in both loops,
    on soft tyres."""
    from lpvlane.control.stiffness import StiffnessSettings

    soft = TYRE.scaled(stiffness_scale=0.8)
    road = Road([Straight(60.0), Clothoid(40.0, 0.0, 1 / 120), Arc(60.0, 120.0),
                 Straight(40.0)], name="entry")
    st = ClosedLoopSettings()
    ctrl = collection_controller(VEH, TYRE, 50 / 3.6)
    a = _python(VEH, soft, road, ctrl, st)
    b = simulate_compiled(VEH, soft, road, ctrl, st)
    _compare(a, b)
    assert np.max(np.abs(a["cr_est_nprad"] - b["cr_est_nprad"])) < 1e-6
    steady_only = StiffnessSettings(vy_transient_rate_1ps=None, prior_correlation=0.0)
    base = _python(VEH, soft, road, ctrl, ClosedLoopSettings(stiffness=steady_only))
    # it learns in the entry clothoid, the steady-only estimator not yet: at the clothoid's
    # end (s = 100 m) its rear estimate is nearer the soft tyres' stiffness
    i = int(np.argmax(a["s_m"] >= 100.0))
    j = int(np.argmax(base["s_m"] >= 100.0))
    err = lambda r, k: abs(r["cr_est_nprad"][k] / r["cr_axle_nprad"][k] - 1.0)
    assert err(a, i) < 0.5 * err(base, j)


@pytest.mark.parametrize("kind, reference", [("simplex", "current"), ("box", "inverse")])
def test_short_road_noise_latency_and_scheduling(kind, reference):
    # The feed-forward's non-default reference modes ride along (same kernels in both loops).
    st = ClosedLoopSettings(
        camera=CameraSettings(noise_std_m=0.02, latency_s=0.07, rate_hz=25.0),
        imu=ImuSettings(yaw_rate_noise_std_radps=0.003, yaw_rate_bias_radps=0.001, seed=4),
        stiffness_noise_rel=0.05, seed=3, initial_offset_m=0.3,
        feedforward_tuning=FeedforwardSettings(reference=reference, reference_lead_s=0.05))
    ctrl = _lpv_controller(kind)
    a = _python(VEH, TYRE, _short_road(), ctrl, st, log_every=3)
    sa = dataclasses.replace(ctrl.stats)
    b = simulate_compiled(VEH, TYRE, _short_road(), ctrl, st, log_every=3)
    _compare(a, b)
    assert dataclasses.asdict(sa) == dataclasses.asdict(ctrl.stats)
    assert a.meta["samples_outside_polytope"] > 0  # the projection path ran too


def test_design_reference_scheduled_alike():
    """A controller's own feed-forward reference (controller.json ``feedforward``, here the
    "scheduled" state-reference lead) is resolved by ``simulate`` for both engines; the
    same concrete setting given explicitly gives the same run."""
    st = ClosedLoopSettings(camera=CameraSettings(latency_s=0.1))
    ctrl = _lpv_controller("simplex")
    ctrl.feedforward = {"reference": "scheduled", "reference_lead_s": 0.1}
    a = _python(VEH, TYRE, _short_road(), ctrl, st, log_every=5)
    b = simulate(VEH, TYRE, _short_road(), ctrl, st, log_every=5, engine="compiled")
    _compare(a, b)
    ctrl.feedforward = None
    explicit = dataclasses.replace(st, feedforward_tuning=FeedforwardSettings(
        reference="scheduled", reference_lead_s=0.1))
    c = simulate(VEH, TYRE, _short_road(), ctrl, explicit, log_every=5, engine="compiled")
    assert np.array_equal(b["e_y_m"], c["e_y_m"])
    d = simulate(VEH, TYRE, _short_road(), ctrl, st, log_every=5, engine="compiled")
    assert not np.array_equal(c["e_y_m"], d["e_y_m"])  # without it: "steady"


# the observer models the design vehicle, here deliberately not the plant (20 % heavier)
MODEL = {"mass_kg": 1.2 * VEH.mass_kg, "yaw_inertia_kgm2": VEH.yaw_inertia_kgm2,
         "lf_m": VEH.lf_m, "lr_m": VEH.lr_m, "actuator_tau_s": VEH.steer_time_constant_s}


def test_gain_blend_and_yaw_observer_alike():
    """A design's gentle-road gains (blended by the previewed lateral acceleration) and its
    yaw-rate observer run identically in both loops; each changes the run."""
    st = ClosedLoopSettings(camera=CameraSettings(latency_s=0.1),
                            imu=ImuSettings(yaw_rate_noise_std_radps=0.002, seed=2))
    base = _lpv_controller("simplex")
    gentle = np.asarray(base._gains).copy()
    gentle[:, 0] *= 0.6

    def ctrl(blend=True, observer=True):
        c = _lpv_controller("simplex")
        return ScheduledStateFeedback(
            c.scheduler, VEH.steer_max_rad, design="test-blend",
            feedforward={"reference": "scheduled", "reference_lead_s": 0.1},
            gains_gentle=gentle.reshape(-1, 1, 4) if blend else None,
            blend_ay_mps2=(1.0, 1.8) if blend else None,
            yaw_observer={"gain": 2.5, "dead_band_rel": 0.0, "tau_s": 0.3, "model": MODEL}
            if observer else None)

    a = _python(VEH, TYRE, _short_road(), ctrl(), st, log_every=4)
    b = simulate_compiled(VEH, TYRE, _short_road(), ctrl(), st, log_every=4)
    _compare(a, b)
    for kw in ({"blend": False}, {"observer": False}):
        c = simulate_compiled(VEH, TYRE, _short_road(), ctrl(**kw), st, log_every=4)
        assert not np.array_equal(b["e_y_m"], c["e_y_m"]), kw
    off = simulate_compiled(VEH, TYRE, _short_road(), ctrl(),
                            dataclasses.replace(st, yaw_observer="off"), log_every=4)
    c = simulate_compiled(VEH, TYRE, _short_road(), ctrl(observer=False), st, log_every=4)
    assert np.array_equal(off["e_y_m"], c["e_y_m"])       # "off" = no observer


def _both(ctrl_fn, st):
    """(Python, compiled) outcome: the SimulationError raised, or the result."""
    out = []
    for fn in (_python, simulate_compiled):
        try:
            out.append(fn(VEH, TYRE, _short_road(), ctrl_fn(), st))
        except SimulationError as exc:
            out.append(exc)
    return out


def _rounded(text: str) -> str:
    return re.sub(r"-?\d+\.\d{6,}", lambda m: f"{float(m.group()):.10g}", text)


def test_failures_and_stops_alike():
    nan_gain = lambda: fixed_gain_controller(np.array([np.nan, 0.0, 0.0, 0.0]), 0.5)  # noqa
    wrong_sign = lambda: fixed_gain_controller(np.array([2.0, 1.0, 8.0, 0.0]), 0.5)  # noqa
    too_high = lambda: fixed_gain_controller(np.array([-2.0, -1.0, -8.0, 0.0]), 0.5)  # noqa
    outside = lambda: _lpv_controller("box", True)  # noqa
    off = dict(max_duration_s=8.0, initial_offset_m=0.5)
    cases = {
        "steering command": (nan_gain, ClosedLoopSettings()),
        "outside the box": (outside, ClosedLoopSettings()),
        "spin-out": (too_high, ClosedLoopSettings(lane_bound_m=100.0, **off)),
        "no camera frame": (wrong_sign, ClosedLoopSettings(lane_bound_m=100.0, **off)),
        "lane_bound": (wrong_sign, ClosedLoopSettings(**off)),
    }
    for what, (ctrl_fn, st) in cases.items():
        a, b = _both(ctrl_fn, st)
        assert type(a) is type(b), what
        if isinstance(a, SimulationError):
            # Numbers in the messages (eta) agree to rounding, as the logs (1e-13).
            assert what in str(a) and _rounded(str(a)) == _rounded(str(b))
            assert a.time_s == pytest.approx(b.time_s, abs=1e-12)
            a, b = a.result, b.result
        else:
            assert a.meta["stop_reason"] == what
        _compare(a, b)


def test_unsupported_configurations_are_named():
    class Custom:
        gains = np.zeros((1, 4))

        def xi(self, theta):
            return np.ones(1)

    ctrl = ScheduledStateFeedback(Custom(), 0.5)
    assert "Custom" in unsupported_reason(_short_road(), ctrl, ClosedLoopSettings())
    res = simulate(VEH, TYRE, _short_road(), ctrl, ClosedLoopSettings(max_duration_s=1.0))
    assert res.meta["engine"] == "python" and "Custom" in res.meta["engine_note"]
