"""The paper's one-degree-of-freedom roll model and its roll-limited speed bound (eq. 1, 2).

``I_x phi_dd = m_s h_rc (a_y + g sin phi) - K_roll phi - C_roll phi_d`` with ``I_x`` the sprung
roll inertia about the roll axis and ``h_rc`` the height of the sprung CG above the roll axis.
In steady cornering with ``a_y = V^2 / R`` and small angles, ``phi_ss = m_s h_rc a_y /
(K_roll - m_s g h_rc)``, so ``|phi_ss| <= phi_max`` gives
``V <= sqrt(R (K_roll - m_s g h_rc) phi_max / (m_s h_rc))``.
"""

from __future__ import annotations

import numpy as np

from lpvlane.conventions import GRAVITY_MPS2
from lpvlane.errors import ParameterError
from lpvlane.validation import check_range
from lpvlane.vehicle.params import VehicleParams


def _net_roll_stiffness(veh: VehicleParams) -> float:
    net = veh.roll_stiffness_nmprad - veh.sprung_mass_kg * GRAVITY_MPS2 * veh.h_rc_m
    if net <= 0.0:  # unreachable for a validated VehicleParams, kept for direct callers
        raise ParameterError("K_roll - m_s g h_rc", net, "> 0 N m/rad")
    return net


def roll_gradient_radpmps2(veh: VehicleParams) -> float:
    """Steady-state roll angle per unit lateral acceleration [rad/(m/s^2)]."""
    return veh.sprung_mass_kg * veh.h_rc_m / _net_roll_stiffness(veh)


def steady_roll_rad(veh: VehicleParams, ay_mps2: float | np.ndarray) -> float | np.ndarray:
    """Steady-state roll angle [rad] at lateral acceleration ``ay_mps2`` (small-angle form)."""
    return roll_gradient_radpmps2(veh) * np.asarray(ay_mps2, float)


def roll_limited_speed_mps(veh: VehicleParams, radius_m: float | np.ndarray,
                           roll_max_rad: float) -> float | np.ndarray:
    """The paper's bound V_x^d = sqrt(R (K_roll - m_s g h_rc) phi_max / (m_s h_rc)) [m/s].

    ``radius_m`` may be an array; infinite radius (straight road) gives an infinite bound.
    """
    check_range("roll_max_rad", roll_max_rad, 0.0, 0.5, low_open=True)
    r = np.abs(np.asarray(radius_m, float))
    if np.any(r <= 0.0) or np.any(np.isnan(r)):
        raise ParameterError("radius_m", radius_m, "> 0 m (inf for a straight road)")
    v2 = r * _net_roll_stiffness(veh) * roll_max_rad / (veh.sprung_mass_kg * veh.h_rc_m)
    out = np.sqrt(v2)
    return float(out) if out.ndim == 0 else out

