"""Vectorised assembly of LMIs that are affine in one CVXPY decision vector.

Every matrix inequality of the robust designs has the form

    M(z; p) = C + sum_k z_k (G_k + sum_j p_j H_jk)

with ``z`` the stacked decision variables and ``p`` a few ``cp.Parameter`` scalars (decay rate,
...). The coefficients of *all* LMIs of a problem are obtained from one batched numpy evaluation
of the matrix function at the unit vectors of ``z`` and become one sparse matrix per LMI acting
on ``z``. CVXPY then sees ``reshape(S @ z)`` instead of a ``bmat`` of hundreds of small
expressions: this is what keeps the compile time of the 32-vertex sets in the order of a second
(no per-block Python objects), and the parameters keep the problem DPP (re-solve without
re-compiling).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
from scipy import sparse


@dataclass(frozen=True)
class VarSpec:
    """One decision variable inside ``z``: ``kind`` is ``"sym"`` (n x n symmetric), ``"full"``
    (rows x cols) or ``"scalar"``."""

    name: str
    kind: str
    rows: int
    cols: int = 0

    @property
    def size(self) -> int:
        if self.kind == "sym":
            return self.rows * (self.rows + 1) // 2
        if self.kind == "full":
            return self.rows * self.cols
        return 1


class Layout:
    """Positions of named variables in the single decision vector ``z``."""

    def __init__(self, specs: Sequence[VarSpec]) -> None:
        self.specs = tuple(specs)
        self.offsets: dict[str, int] = {}
        off = 0
        for s in self.specs:
            self.offsets[s.name] = off
            off += s.size
        self.size = off
        self._tri: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def unpack(self, z: np.ndarray) -> dict[str, np.ndarray]:
        """Batched ``(k, size)`` -> dict of arrays with a leading batch dimension ``k``."""
        z = np.atleast_2d(np.asarray(z, float))
        k = z.shape[0]
        out: dict[str, np.ndarray] = {}
        for s in self.specs:
            seg = z[:, self.offsets[s.name]:self.offsets[s.name] + s.size]
            if s.kind == "sym":
                n = s.rows
                iu = self._triu(n)
                m = np.zeros((k, n, n))
                m[:, iu[0], iu[1]] = seg
                m[:, iu[1], iu[0]] = seg
                out[s.name] = m
            elif s.kind == "full":
                out[s.name] = seg.reshape(k, s.rows, s.cols)
            else:
                out[s.name] = seg[:, 0]
        return out

    def _triu(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        if n not in self._tri:
            self._tri[n] = np.triu_indices(n)
        return self._tri[n]


def affine_coefficients(fun: Callable[..., np.ndarray], layout: Layout, n_params: int
                        ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Coefficients ``(C, G, [H_j])`` of ``fun(vars, params)`` (batched over LMIs and ``z``).

    ``fun(v, p)`` receives the dict of unpacked variables (leading dimension k) and a tuple of
    ``n_params`` floats, and returns an array ``(k, n_lmi, s, s)``. It must be affine in the
    variables and each parameter may only multiply variable terms (checked: the constant part
    may not depend on the parameters).
    """
    zero_p = (0.0,) * n_params
    eye = np.eye(layout.size)
    v0 = layout.unpack(np.zeros((1, layout.size)))
    vi = layout.unpack(eye)
    c = fun(v0, zero_p)[0]
    g = fun(vi, zero_p) - c[None]
    hs = []
    for j in range(n_params):
        pj = tuple(1.0 if i == j else 0.0 for i in range(n_params))
        cj = fun(v0, pj)[0]
        if not np.allclose(cj, c):
            raise ValueError("a parameter multiplies a constant term: the LMI would not be DPP")
        hs.append(fun(vi, pj) - cj[None] - g)
    return c, g, hs


def lmi_expressions(fun: Callable[..., np.ndarray], layout: Layout, z: cp.Variable,
                    params: Sequence[cp.Parameter]) -> list[cp.Expression]:
    """One CVXPY expression per LMI of ``fun`` (see :func:`affine_coefficients`).

    All LMIs share one sparse coefficient matrix per parameter; each expression is a slice of
    ``reshape(S @ z)``, so the cost does not grow with Python objects per block.
    """
    c, g, hs = affine_coefficients(fun, layout, len(params))
    n_lmi, s = c.shape[0], c.shape[1]

    def stacked(t: np.ndarray) -> cp.Expression | None:
        # (size, n_lmi, s, s) -> (n_lmi*s*s, size), column-major per LMI for reshape order F
        mat = np.transpose(t, (1, 3, 2, 0)).reshape(n_lmi * s * s, layout.size)
        if not np.any(mat):
            return None
        return sparse.csr_matrix(mat) @ z

    total = stacked(g)
    for par, h in zip(params, hs):
        term = stacked(h)
        if term is not None:
            total = par * term if total is None else total + par * term
    cflat = np.transpose(c, (0, 2, 1)).reshape(-1)
    exprs = []
    for i in range(n_lmi):
        seg = total[i * s * s:(i + 1) * s * s]
        m = cp.reshape(seg, (s, s), order="F")
        if np.any(c[i]):
            m = m + cflat[i * s * s:(i + 1) * s * s].reshape(s, s, order="F")
        exprs.append(m)
    return exprs
