"""The first-run head start of reproduce (`sim.compiled.warm_loop_callees`) compiles the
``run_loop`` callees with the argument types the loop calls them with. A kernel that gains an
argument without its warm signature made a first `lpvlane reproduce` on a fresh machine fail
(session 14's two curvature arguments of the stiffness estimator); these checks fail first."""

import inspect

import pytest

from lpvlane.road.presets import highway
from lpvlane.sim.compiled import WARM_PARTS, warm_loop_callees, warm_signatures


@pytest.mark.parametrize("part", WARM_PARTS)
def test_every_warm_signature_has_the_kernels_arity(part):
    road = highway(0, 0, length_m=1000.0)
    sigs = warm_signatures(road, part)
    assert sigs
    for fn, sig in sigs:
        n = len(inspect.signature(fn.py_func).parameters)
        assert len(sig) == n, f"{fn.py_func.__name__}: {len(sig)} warm types, kernel takes {n}"


def test_the_estimator_step_is_compiled_ahead():
    """The stiffness estimator (the kernel that had drifted) compiles with its warm types."""
    from lpvlane.control.stiffness import stiffness_estimator_step

    road = highway(0, 0, length_m=1000.0)
    fn, sig = next((f, s) for f, s in warm_signatures(road, "main")
                   if f is stiffness_estimator_step)
    fn.compile(sig)  # from numba's cache when warm
    assert any(tuple(s) == tuple(sig) for s in fn.signatures)


def test_a_drifted_signature_is_skipped_with_a_warning(monkeypatch):
    import lpvlane.sim.compiled as C
    from lpvlane.control.stiffness import stiffness_estimator_step

    road = highway(0, 0, length_m=1000.0)
    good = warm_signatures(road, "main")
    fn, sig = next((f, s) for f, s in good if f is stiffness_estimator_step)
    monkeypatch.setattr(C, "warm_signatures", lambda road, part: [(fn, sig[:-3] + sig[-1:])])
    with pytest.warns(RuntimeWarning, match="stiffness_estimator_step not compiled ahead"):
        assert warm_loop_callees(road, "main") == []
