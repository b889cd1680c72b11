"""Per-wheel vertical loads in a transient against CommonRoad's multi-body model (MB).

For every preset that is a CommonRoad vehicle, both models are built from the same CommonRoad
parameter set (:func:`lpvlane.plant.commonroad_peer.matched_models`) with the preset's roll-axis
height put into the peer (``h_raf = h_rar``), then driven with the same steering-rate pulses.
MB computes its wheel loads from its own suspension and tyre deflection states; its body y
axis points right, so its "left" wheels are lpvlane's right wheels.
"""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest

pytest.importorskip("vehiclemodels")

from lpvlane.plant import VehiclePlant  # noqa: E402
from lpvlane.plant import commonroad_peer as cp  # noqa: E402
from lpvlane.vehicle import load_vehicle, preset_names  # noqa: E402

COMMONROAD_ID = {"ford_escort": 1, "bmw_320i": 2, "vw_vanagon": 3}


def _mb_loads(x, p) -> tuple[float, float, float, float]:
    """MB's wheel loads mapped to lpvlane's FL, FR, RL, RR (MB's y axis points right)."""
    def fz(z, phi_u, t):
        return ((z + p.R_w * (math.cos(phi_u) - 1) - 0.5 * t * math.sin(phi_u)) * p.K_zt,
                (z + p.R_w * (math.cos(phi_u) - 1) + 0.5 * t * math.sin(phi_u)) * p.K_zt)
    mb_lf, mb_rf = fz(x[16], x[13], p.T_f)
    mb_lr, mb_rr = fz(x[21], x[18], p.T_r)
    return mb_rf, mb_lf, mb_rr, mb_lr


def _run_mb(p, speed, rate, dt):
    from scipy.integrate import solve_ivp
    from vehiclemodels.init_mb import init_mb
    from vehiclemodels.vehicle_dynamics_mb import vehicle_dynamics_mb

    u = [0.0, 0.0]
    x = np.asarray(init_mb([0.0, 0.0, 0.0, speed, 0.0, 0.0, 0.0], p), float)
    rows = [_mb_loads(x, p)]
    for k in range(len(rate)):
        u[0] = float(rate[k])
        sol = solve_ivp(lambda _t, xx: vehicle_dynamics_mb(list(xx), u, p), (0.0, dt), x,
                        method="LSODA", rtol=1e-6, atol=1e-8)
        x = sol.y[:, -1].copy()
        rows.append(_mb_loads(x, p))
    return np.array(rows)


@pytest.mark.parametrize("name", preset_names())
def test_wheel_loads_in_a_transient_match_commonroad_mb(name):
    if name not in COMMONROAD_ID:
        pytest.skip(f"{name} is not a CommonRoad vehicle")
    vid = COMMONROAD_ID[name]
    mod = importlib.import_module(f"vehiclemodels.parameters_vehicle{vid}")
    p = getattr(mod, f"parameters_vehicle{vid}")()
    for field in cp.ZEROED_PEER_TYRE_FIELDS:
        setattr(p.tire, field, 0.0)
    p.h_raf = p.h_rar = load_vehicle(name).roll_center_height_m
    veh, tyre, settings, p = cp.matched_models(p)
    assert veh.roll_center_height_m == pytest.approx(load_vehicle(name).roll_center_height_m)
    n, dt = 250, 0.01
    rate = np.zeros(n)
    rate[10:25] = 0.2       # steer in (left turn) ...
    rate[120:135] = -0.2    # ... and back out
    mb = _run_mb(p, 20.0, rate, dt)
    ours = VehiclePlant(veh, tyre, settings)
    ours.reset(speed_mps=20.0)
    res = ours.simulate((rate, np.zeros(n)), n * dt, dt)
    oz = np.column_stack([res[f"fz_{w}_n"] for w in ("fl", "fr", "rl", "rr")])
    np.testing.assert_allclose(oz[0], mb[0], rtol=1e-3)  # same static loads
    for i, j in ((0, 1), (2, 3)):  # front, rear axle: (right - left) / 2
        d_mb = 0.5 * (mb[:, j] - mb[:, i])
        d_us = 0.5 * (oz[:, j] - oz[:, i])
        peak = np.abs(d_mb).max()
        assert d_us.max() == pytest.approx(d_mb.max(), rel=0.16), (name, i)
        assert np.sqrt(np.mean((d_us - d_mb) ** 2)) < 0.16 * peak, (name, i)
        assert np.corrcoef(d_us, d_mb)[0, 1] > 0.95, (name, i)
