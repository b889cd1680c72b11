"""One alpha-beta correction of the lane estimator (control.estimator._fuse) by hand: position
states move by alpha x residual, the lateral rate by beta / frame period x the e_y residual,
the frame period falls back to the control step when it is not larger (or NaN), and the first
frame initialises the state."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lpvlane.control import estimator as est


def _hist():
    h = np.zeros((3, est.HIST_COLS))
    h[1, [est.H_EY, est.H_DEY, est.H_EPSI, est.H_EYL]] = [0.10, 0.02, 0.01, 0.30]
    return h


def _params(alpha=0.6, beta=0.2):
    p = np.zeros(est.LP_SIZE)
    p[est.LP_LOOKAHEAD], p[est.LP_ALPHA], p[est.LP_BETA] = 10.0, alpha, beta
    return p


@pytest.mark.parametrize("period, used", [(0.05, 0.05), (0.005, 0.01), (float("nan"), 0.01)])
def test_correction_by_hand(period, used):
    h, st = _hist(), np.zeros(est.LS_SIZE)
    a, b = 0.6, 0.2
    m_ey, m_epsi, m_eyl = 0.14, 0.00, 0.20
    est._fuse(h, 1, st, _params(a, b), True, period, 0.01, m_ey, m_epsi, m_eyl, 9.9)
    res = m_ey - 0.10
    assert h[1, est.H_EY] == pytest.approx(0.10 + a * res, abs=1e-15)
    assert h[1, est.H_DEY] == pytest.approx(0.02 + b / used * res, abs=1e-13)
    assert h[1, est.H_EPSI] == pytest.approx(0.01 + a * (m_epsi - 0.01), abs=1e-15)
    assert h[1, est.H_EYL] == pytest.approx(0.30 + a * (m_eyl - 0.30), abs=1e-15)
    assert np.all(h[[0, 2]] == 0.0) and st[est.LS_INIT] == 0.0


def test_first_frame_initialises():
    h, st = _hist(), np.zeros(est.LS_SIZE)
    est._fuse(h, 1, st, _params(), False, 0.05, 0.01, 0.14, -0.02, 0.2, 0.7)
    assert list(h[1, [est.H_EY, est.H_DEY, est.H_EPSI, est.H_EYL]]) == [0.14, 0.7, -0.02, 0.2]
    assert st[est.LS_INIT] == 1.0
    assert not math.isnan(h[1, est.H_DEY])
