"""The tyre preset pinned to independently published values, and the force law to sympy.

Reference: H. B. Pacejka, *Tire and Vehicle Dynamics*, 2nd ed. (2006), Table A3.1, MF-Tyre
coefficients of the 205/60R15 91V example tyre (2.2 bar, ISO/TYDEX signs); the same numbers
appear in several independent public MF 5.2 implementations. Only the coefficients lpvlane
uses (no camber) are listed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

from lpvlane.vehicle.tyre import (axle_cornering_stiffness, cornering_stiffness, lateral_force,
                                  load_tyre)

PACEJKA_2006_A31 = {
    "FNOMIN": 4000.0,
    "PCX1": 1.685, "PDX1": 1.210, "PDX2": -0.037, "PEX1": 0.344, "PEX2": 0.095, "PEX3": -0.020,
    "PEX4": 0.0, "PKX1": 21.51, "PKX2": -0.163, "PKX3": 0.245, "PHX1": -0.002, "PHX2": 0.002,
    "PVX1": 0.0, "PVX2": 0.0,
    "PCY1": 1.193, "PDY1": -0.990, "PDY2": 0.145, "PEY1": -1.003, "PEY2": -0.537,
    "PEY3": -0.083, "PKY1": -14.95, "PKY2": 2.130, "PHY1": 0.003, "PHY2": -0.001,
    "PVY1": 0.045, "PVY2": -0.024,
    "RBX1": 12.35, "RBX2": -10.77, "RCX1": 1.092, "RHX1": 0.007,
    "RBY1": 6.461, "RBY2": 4.196, "RBY3": -0.015, "RCY1": 1.081, "RHY1": 0.009,
    "RVY1": 0.053, "RVY2": -0.073, "RVY4": 35.44, "RVY5": 1.9, "RVY6": -10.71,
}

TYRE = load_tyre("pac2002_205_60r15")


@pytest.mark.parametrize("name", sorted(PACEJKA_2006_A31))
def test_preset_coefficients_equal_the_published_table(name):
    assert getattr(TYRE, name) == pytest.approx(PACEJKA_2006_A31[name], rel=1e-12, abs=1e-15)
    assert TYRE.load_model == "mf52"


def _sympy_pure_lateral():
    """F_y(alpha, F_z) of MF 5.2 pure side slip (camber 0, lambda = 1) from the table values,
    lpvlane slip sign (alpha_t = -alpha); returns (force, d force / d alpha) as numpy functions."""
    c = {k: sp.Rational(str(v)) for k, v in PACEJKA_2006_A31.items()}
    alpha, fz = sp.symbols("alpha F_z", real=True)
    fz0 = c["FNOMIN"]
    dfz = (fz - fz0) / fz0
    kya = c["PKY1"] * fz0 * sp.sin(2 * sp.atan(fz / (c["PKY2"] * fz0)))
    cy = c["PCY1"]
    dy = (c["PDY1"] + c["PDY2"] * dfz) * fz
    by = kya / (cy * dy)
    sh = c["PHY1"] + c["PHY2"] * dfz
    sv = fz * (c["PVY1"] + c["PVY2"] * dfz)
    x = -alpha + sh
    out = []
    for sgn in (1, -1):  # E depends on sign(x); each branch is smooth
        ey = (c["PEY1"] + c["PEY2"] * dfz) * (1 - c["PEY3"] * sgn)
        f = dy * sp.sin(cy * sp.atan(by * x - ey * (by * x - sp.atan(by * x)))) + sv
        out.append((sp.lambdify((alpha, fz), f, "math"),
                    sp.lambdify((alpha, fz), sp.diff(f, alpha), "math")))
    pos, neg = out

    def force(a, z):
        return (pos if (-a + PACEJKA_2006_A31["PHY1"]
                        + PACEJKA_2006_A31["PHY2"] * (z - 4000) / 4000) >= 0 else neg)[0](a, z)

    def stiffness(z):
        return pos[1](0.0, z)  # x = SH > 0 at alpha = 0 for these loads

    return force, stiffness


FORCE, STIFFNESS = _sympy_pure_lateral()


@pytest.mark.parametrize("fz", [800.0, 2000.0, 3000.0, 4000.0, 5500.0, 8000.0])
def test_cornering_stiffness_equals_symbolic_derivative(fz):
    assert STIFFNESS(fz) > 0  # lpvlane sign: positive slip angle -> positive force
    assert cornering_stiffness(TYRE, fz) == pytest.approx(STIFFNESS(fz), rel=1e-9)


@pytest.mark.parametrize("fz", [1500.0, 4000.0, 7000.0])
@pytest.mark.parametrize("alpha", [-0.12, -0.02, 0.004, 0.03, 0.2])
def test_pure_lateral_force_equals_symbolic_formula(fz, alpha):
    assert float(lateral_force(TYRE, fz, alpha, 0.0)) == pytest.approx(FORCE(alpha, fz),
                                                                       rel=1e-9, abs=1e-6)


def test_load_sensitivity_numbers():
    """K_y(F_z) at alpha = 0 against the closed-form B C D of the table (1 % for SH, E)."""
    for fz in (2000.0, 4000.0, 6000.0):
        kya = 14.95 * 4000.0 * math.sin(2.0 * math.atan(fz / (2.130 * 4000.0)))
        assert cornering_stiffness(TYRE, fz) == pytest.approx(kya, rel=0.01)
    # K_y(F_nom) = 46.0 kN/rad (~803 N/deg); the peak of K_y is at F_z = PKY2 F_nom = 8520 N
    assert cornering_stiffness(TYRE, 4000.0) == pytest.approx(46.0e3, rel=0.01)
    k = cornering_stiffness(TYRE, np.array([8000.0, 8520.0, 9000.0]))
    assert k[1] > k[0] and k[1] > k[2]
    # axle of the static BMW loads: sum of two tyres
    assert axle_cornering_stiffness(TYRE, 3000.0, 3400.0) == pytest.approx(
        STIFFNESS(3000.0) + STIFFNESS(3400.0), rel=1e-9)
