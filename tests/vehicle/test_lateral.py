import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings, strategies as st

from lpvlane.errors import ParameterError
from lpvlane.vehicle import (lane_keeping_lpv, lateral_matrices, load_vehicle,
                             paper_printed_matrices, theta_from)

VEH = load_vehicle()
LPV = lane_keeping_lpv(VEH)


@settings(max_examples=60, deadline=None)
@given(st.floats(2.0, 45.0), st.floats(2e4, 2e5), st.floats(2e4, 2e5))
def test_affine_form_equals_direct_form(vx, cf, cr):
    a, b, e = LPV.evaluate(theta_from(vx, cf, cr))
    a2, b2, e2 = lateral_matrices(VEH, vx, cf, cr)
    np.testing.assert_allclose(a, a2, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(b, b2, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(e, e2, rtol=1e-12, atol=1e-12)


def test_batch_evaluation():
    th = theta_from(np.array([15.0, 25.0]), np.array([7e4, 8e4]), np.array([6e4, 6.5e4]))
    a, b, e = LPV.evaluate(th)
    assert a.shape == (2, 4, 4) and b.shape == (2, 4, 1) and e.shape == (2, 4, 2)
    np.testing.assert_allclose(a[1], lateral_matrices(VEH, 25.0, 8e4, 6.5e4)[0])


def _symbolic_model():
    """Independent derivation: single-track model in body coordinates + lane kinematics.

    Unknown body states v_y, r; road heading rate psi_dot_des; error states defined by
    de_y = v_y + V_x e_psi, e_psi' = r - psi_dot_des and d e_yL = v_y + L r + V_x e_psiL.
    """
    m, iz, lf, lr, lk, vx, cf, cr, delta = sp.symbols("m I_z l_f l_r L V_x C_f C_r delta",
                                                      positive=True)
    eyl, dey, epsi, r, psid, dpsil = sp.symbols("e_yL de_y e_psi r psid dpsiL")
    vy = dey - vx * epsi                       # from de_y = v_y + V_x e_psi
    alpha_f = delta - (vy + lf * r) / vx      # linear slip angles (lpvlane sign)
    alpha_r = -(vy - lr * r) / vx
    fyf, fyr = cf * alpha_f, cr * alpha_r     # axle forces (cf, cr are axle stiffness)
    vy_dot = (fyf + fyr) / m - vx * r
    r_dot = (lf * fyf - lr * fyr) / iz
    epsi_dot = r - psid
    dey_dot = vy_dot + vx * epsi_dot
    eyl_dot = vy + lk * r + vx * (epsi + dpsil)  # e_psiL = e_psi + (e_psiL - e_psi)
    x = [eyl, dey, epsi, r]
    f = sp.Matrix([eyl_dot, dey_dot, epsi_dot, r_dot])
    a = f.jacobian(x)
    b = f.jacobian([delta])
    e = f.jacobian([psid, dpsil])
    syms = (m, iz, lf, lr, lk, vx, cf, cr)
    return [sp.lambdify(syms, mat, "numpy") for mat in (a, b, e)]


def test_independent_symbolic_derivation_agrees():
    fa, fb, fe = _symbolic_model()
    for vx, cf, cr in [(10.0, 6e4, 5e4), (27.0, 1.1e5, 9e4), (3.0, 3e4, 4e4)]:
        args = (VEH.mass_kg, VEH.yaw_inertia_kgm2, VEH.lf_m, VEH.lr_m, VEH.lookahead_m, vx, cf, cr)
        a, b, e = lateral_matrices(VEH, vx, cf, cr)
        np.testing.assert_allclose(np.array(fa(*args), float), a, atol=1e-10)
        np.testing.assert_allclose(np.array(fb(*args), float), b, atol=1e-12)
        np.testing.assert_allclose(np.array(fe(*args), float), e, atol=1e-12)


def _ey_gains(a, b):
    """(high-frequency, low-frequency) gains of delta -> e_y, both for a 1/s^2 shape.

    e_y = e_yL - L e_psi on a straight road. Returns lim s^2 G(s) for s -> inf and s -> 0.
    """
    c = np.array([[1.0, 0.0, -VEH.lookahead_m, 0.0]])
    def s2g(s):
        return (s**2 * (c @ np.linalg.solve(s * np.eye(4) - a, b))).item()
    return s2g(1e6).real, s2g(1e-5).real


def test_delta_to_ey_signs_consistent():
    for vx in (10.0, 20.0, 30.0):
        hf, lf_ = _ey_gains(*lateral_matrices(VEH, vx, 9e4, 8e4)[:2])
        assert hf > 0 and lf_ > 0, (vx, hf, lf_)


def test_paper_printed_model_is_not_sign_consistent():
    hf, lf_ = _ey_gains(*paper_printed_matrices(VEH, 20.0, 9e4, 8e4)[:2])
    assert hf > 0 > lf_


def test_theta_rejects_nonpositive_speed():
    with pytest.raises(ParameterError, match="V_x"):
        theta_from(0.0, 8e4, 7e4)
    with pytest.raises(ParameterError, match="V_x"):
        theta_from(np.array([10.0, -1.0]), 8e4, 7e4)
    with pytest.raises(ParameterError, match="cf_axle"):
        theta_from(10.0, np.nan, 7e4)


def test_substitute_is_exact():
    rng = np.random.default_rng(1)
    offset, basis = rng.normal(size=5), rng.normal(size=(5, 3))
    red = LPV.substitute(offset, basis)
    q = rng.normal(size=3)
    for m1, m2 in zip(red.evaluate(q), LPV.evaluate(offset + basis @ q)):
        np.testing.assert_allclose(m1, m2, atol=1e-9)


@pytest.mark.parametrize("vx, cf, cr", [(20.0, 9e4, 8e4), (8.0, 6e4, 7e4)])
def test_statespace_conversion(vx, cf, cr):
    """to_statespace is the model it claims: frequency and step responses vs an independent
    python-control system built from lateral_matrices with C = [1, 0, -L, 0] (e_y)."""
    import control

    sys = LPV.to_statespace(theta_from(vx, cf, cr), outputs="e_y")
    assert sys.nstates == 4 and sys.ninputs == 1 and sys.noutputs == 1
    a, b, e = lateral_matrices(VEH, vx, cf, cr)
    c = np.array([[1.0, 0.0, -VEH.lookahead_m, 0.0]])
    ref = control.ss(a, b, c, 0.0)
    for w in (0.05, 0.7, 3.0, 40.0):
        g = (c @ np.linalg.solve(1j * w * np.eye(4) - a, b)).item()
        assert complex(sys(1j * w)) == pytest.approx(g, rel=1e-9)
    # transfer functions agree (delta -> e_y is a double integrator times a stable part)
    num, den = control.ss2tf(sys).num[0][0], control.ss2tf(sys).den[0][0]
    rnum, rden = control.ss2tf(ref).num[0][0], control.ss2tf(ref).den[0][0]
    np.testing.assert_allclose(num / den[0], rnum / rden[0], rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(den / den[0], rden / rden[0], rtol=1e-8, atol=1e-9)
    # a steering step to the left moves the car left (e_y grows like t^2 at first)
    t = np.linspace(0.0, 2.0, 201)
    y = control.step_response(sys, t).outputs
    np.testing.assert_allclose(y, control.step_response(ref, t).outputs, rtol=1e-9, atol=1e-12)
    assert y[-1] > 0 and np.all(np.diff(y[1:]) > 0)
    # state outputs and the disturbance columns
    full = LPV.to_statespace(theta_from(vx, cf, cr), outputs="state", with_disturbance=True)
    np.testing.assert_allclose(full.A, a, atol=1e-12)
    np.testing.assert_allclose(full.B, np.hstack([b, e]), atol=1e-12)
    np.testing.assert_allclose(full.C, np.eye(4))
    with pytest.raises(ParameterError, match="outputs"):
        LPV.to_statespace(theta_from(vx, cf, cr), outputs="e_psi")
