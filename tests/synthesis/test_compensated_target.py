"""The compensated-latency target of lpv-reduced-robust and its controller.json re-check, at
the boundary: a target one control step beyond the weakest vertex's margin is missed, and a
tampered margin at ANY vertex (upper or lower end) is reported by the verification."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from lpvlane.synthesis.delay import verify_delay_margin
from lpvlane.synthesis.design import compensated_margin, meets_compensated_target, vertex_models
from lpvlane.synthesis.settings import SynthesisSettings
from lpvlane.vehicle.lateral import theta_from

K_LTI = np.array([-0.041, -0.0054, -0.14, -0.0036])


@pytest.fixture(scope="module")
def vertices(lpv):
    vt = np.array([theta_from(v / 3.6, 7.5e4, 6.1e4) for v in (40.0, 80.0, 120.0)])
    A, B, E = vertex_models(lpv, vt)
    return A, B, E, np.tile(K_LTI, (3, 1))


def test_target_met_exactly_at_the_weakest_vertex_margin(vertices):
    A, B, E, K = vertices
    s = SynthesisSettings()
    m = compensated_margin(A, B, E, K, s)
    dt = m["dt_s"]
    hi = m["vertex_max_steps"]
    assert len(set(hi)) > 1, "the vertices should differ (else the boundary test is weak)"
    assert min(hi) < m["max_steps"]
    at = s.replace(compensated_target_s=min(hi) * dt)
    beyond = s.replace(compensated_target_s=(min(hi) + 1) * dt)
    assert meets_compensated_target(A, B, E, K, at)
    assert not meets_compensated_target(A, B, E, K, beyond)


@pytest.mark.parametrize("field, index", [("vertex_max_steps", -1), ("vertex_max_steps", 0),
                                          ("vertex_min_steps", -1)])
def test_verification_rejects_a_tampered_vertex_margin(vertices, field, index):
    A, B, E, K = vertices
    comp = compensated_margin(A, B, E, K, SynthesisSettings())
    data = {"gains": K.reshape(-1, 1, 4).tolist(),
            "delay_margin": {"dt_s": comp["dt_s"], "actuator_tau_s": comp["actuator_tau_s"],
                             "compensated": comp}}
    ctx = SimpleNamespace(A=A, B=B, E=E, data=data)
    assert verify_delay_margin(ctx, None) == []
    bad = dict(comp)
    bad[field] = list(comp[field])
    bad[field][index] += 1 if field == "vertex_max_steps" else -1
    data["delay_margin"]["compensated"] = bad
    problems = verify_delay_margin(ctx, None)
    assert problems and "compensated" in problems[0]
