"""Helpers of the join tests (a unique module name: several test folders have a conftest)."""

from __future__ import annotations

import numpy as np


def random_state(rng: np.random.Generator) -> np.ndarray:
    """A plausible error state [e_yL, de_y, e_psi, r]."""
    return rng.normal(0.0, [0.3, 0.2, 0.02, 0.03])
