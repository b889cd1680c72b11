"""The compensated-latency loop model of synthesis.ffloop against an independent time-domain
simulation: the loop written out step by step with explicit frame buffers (the camera states
of step k are the frame of step k - d_t, propagated by the estimator over the ASSUMED latency
d_a with exact kinematics, i.e. plus c_k - c_{k-d_a}), its own exact ZOH of the steering
actuator, and the decay rate of the simulated state compared with the spectral radius that
ffloop's matrices give (and hence with the delay margins the robust designs certify)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from lpvlane.synthesis import ffloop as ff
from lpvlane.synthesis.design import vertex_models
from lpvlane.vehicle.lateral import theta_from

DT, TAU = 0.01, 0.05
K_LTI = np.array([-0.041, -0.0054, -0.14, -0.0036])


def _zoh(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[x; delta_a]' = [[A, B], [0, -1/tau]] [x; delta_a] + [0; 1/tau] u, held over DT."""
    m = np.zeros((6, 6))
    m[:4, :4], m[:4, 4] = a, b
    m[4, 4], m[4, 5] = -1.0 / TAU, 1.0 / TAU
    e = expm(m * DT)
    return e[:5, :5], e[:5, 5]


def _growth_rate(a, b, k, da: int, dt_: int, steps: int = 3000, seed: int = 0) -> float:
    """Mean log growth per step of the simulated loop over the second half of ``steps`` (the
    first half lets the sub-dominant modes die out), from a random start and history."""
    phi, gam = _zoh(a, b)
    rng = np.random.default_rng(seed)
    depth = max(da, dt_) + 1
    hist = [rng.normal(size=5) for _ in range(depth)]   # hist[-1] = current [x, delta_a]
    z = hist[-1]
    log_norm = 0.0
    for i in range(steps):
        c_now = z[:3]
        c_true_frame = hist[-1 - dt_][:3]                 # frame captured d_t steps ago
        c_prop = c_true_frame + (c_now - hist[-1 - da][:3])   # + odometry over d_a
        u = k[:3] @ c_prop + k[3] * z[3]                  # yaw rate from the IMU: undelayed
        z = phi @ z + gam * u
        nz = np.linalg.norm(z)
        if i >= steps // 2:
            log_norm += np.log(nz)
        z = z / nz
        hist = [h / nz for h in hist[1:]] + [z]
    return log_norm / (steps - steps // 2)


@pytest.fixture(scope="module")
def model(lpv):
    A, B, _E = vertex_models(lpv, np.atleast_2d(theta_from(110 / 3.6, 7.5e4, 6.1e4)))
    return A[0], B[0].reshape(4), _E


@pytest.mark.parametrize("gain_scale, true_steps", [(1.0, 10), (1.0, 25), (3.0, 10),
                                                    (3.0, 16), (3.0, 24), (3.0, 4)])
def test_spectral_radius_matches_simulated_decay(model, gain_scale, true_steps):
    a, b, e = model
    k = gain_scale * K_LTI
    rho = ff.compensated_delay_radius(a[None], b[None, :, None], e, k[None], assumed_steps=10,
                                      true_steps=true_steps, dt_s=DT, actuator_tau_s=TAU)[0]
    rate = _growth_rate(a, b, k, 10, true_steps)
    # the dominant mode sets the asymptotic rate: log rho to a few per cent of a step's decay
    assert rate == pytest.approx(np.log(rho), abs=5e-4 + 0.03 * abs(np.log(rho)))


def test_margin_is_where_the_simulation_starts_to_grow(model):
    """The certified margin (last stable true latency) and one step beyond it, simulated."""
    a, b, e = model
    k = K_LTI
    hi = ff.compensated_delay_margin_steps(a[None], b[None, :, None], e, k[None],
                                           assumed_steps=10, max_steps=80, dt_s=DT,
                                           actuator_tau_s=TAU)[0]
    assert 10 < hi < 25
    assert _growth_rate(a, b, k, 10, hi, steps=6000) < 0.0
    assert _growth_rate(a, b, k, 10, hi + 1, steps=6000) > 0.0
