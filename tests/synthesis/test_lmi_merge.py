"""lmi.build_problem merges vertices with identical models (exact reduction, issue #13)."""

import warnings

import numpy as np

from lpvlane.synthesis import SynthesisSettings, build_problem, scale_models, vertex_models
from lpvlane.synthesis.lmi import model_classes
from lpvlane.vehicle import lane_keeping_lpv, load_vehicle
from synthesis_data import make_theta


def _duplicated_models():
    """Four vertices: two speeds (enter only E) x two stiffness points -> two (A, B) classes."""
    lpv = lane_keeping_lpv(load_vehicle("bmw_320i"))
    th = make_theta(50)
    lo, hi = th.min(axis=0), th.max(axis=0)
    verts = np.array([lo, lo, hi, hi])
    verts[1, 0], verts[3, 0] = hi[0], lo[0]  # theta_0 = speed: only E changes
    return vertex_models(lpv, verts)


def test_classes_ignore_e_unless_asked():
    a, b, e = _duplicated_models()
    first, cls = model_classes(a, b)
    assert first.tolist() == [0, 2] and cls.tolist() == [0, 0, 1, 1]
    assert model_classes(a, b, e)[0].size == 4  # E differs with the speed


def test_merged_solution_satisfies_every_unmerged_lmi():
    warnings.simplefilter("ignore")
    s = SynthesisSettings()
    As, Bs, Es = scale_models(*_duplicated_models(), s.state_scale)
    merged = build_problem(As, Bs, Es, s)
    full = build_problem(As, Bs, Es, s, merge_identical=False)
    assert merged.lmi_solved == 3 and merged.lmi_count == full.lmi_count == 10
    out = merged.solve(s.alpha, s.gamma, s)
    k = out.gains()
    assert k.shape == (4, 1, 4) and np.array_equal(k[0], k[1]) and np.array_equal(k[2], k[3])
    # Put the merged solution into the unmerged problem: every one of its 10 LMIs holds.
    lay = full.layout
    z = np.zeros(lay.size)
    iu = np.triu_indices(4)
    z[:lay.nq] = out.Q[iu]
    z[lay.nq:lay.nq + 16] = np.concatenate([y.ravel() for y in out.Y])
    z[lay.nq + 16] = out.sigma
    full.z.value, full.alpha.value, full.gamma.value = z, s.alpha, s.gamma
    worst = min(np.linalg.eigvalsh(c.expr.value).min()
                for name, c in full.constraints.items() if name.startswith("L["))
    assert worst >= -1e-7
    # Same feasibility as the unmerged problem (the search decisions do not change).
    assert full.solve(s.alpha, s.gamma, s).group == out.group == "optimal"
