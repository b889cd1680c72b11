"""Convex (Q-form) LMIs of the robust polytopic state-feedback design, built once with CVXPY.

The paper's conditions ``Phi_pp < 0``, ``Phi_pq + Phi_qp < 0`` are bilinear in ``P`` and ``K_q``.
With ``Q = P^-1``, ``Y_q = K_q Q``, ``sigma = 1/tau`` and the congruence ``diag(Q, sigma I)``
followed by two Schur complements (derivation in ``docs/synthesis.md``) each becomes
``L_pp < 0``, ``L_pq + L_qp < 0`` with the matrix, linear in (Q, Y, sigma),

    L_pq = [[He(A_p Q + B_p Y_q) + alpha Q + sigma I,  gamma Q ],
            [gamma Q,                                  -sigma I]]

optionally bordered by the objective's blocks (LQ cost or H-infinity). ``alpha`` and ``gamma``
are ``cp.Parameter`` so that a bisection re-solves without re-compiling (the problem is DPP).
Every constraint carries a label (``"L[p,q]"``, ``"gain[p]"``, ``"Q>=D^2"``) so failures can be
reported by name.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
from scipy import sparse

from lpvlane.errors import SolverFailure  # defined in errors.py; re-exported here
from lpvlane.synthesis.settings import SynthesisSettings

#: CVXPY statuses grouped by what the design does with them.
STATUS_OK = (cp.OPTIMAL,)
STATUS_INACCURATE = (cp.OPTIMAL_INACCURATE,)
STATUS_INFEASIBLE = (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE, cp.UNBOUNDED,
                     cp.UNBOUNDED_INACCURATE)


@dataclass
class SolveOutcome:
    """Result of one :meth:`LmiProblem.solve` call.

    ``group`` is ``"optimal"``, ``"inaccurate"`` or ``"infeasible"``; ``Q``, ``Y``, ``sigma``,
    ``eta`` are None unless the solver returned values.
    """

    status: str
    group: str
    solver: str
    compile_s: float
    solve_s: float
    objective_value: float | None
    Q: np.ndarray | None = None
    Y: list[np.ndarray] | None = None
    sigma: float | None = None
    eta: float | None = None
    solver_errors: dict = field(default_factory=dict)

    @property
    def has_values(self) -> bool:
        return self.Q is not None and self.Y is not None and self.sigma is not None

    def gains(self) -> np.ndarray:
        """Vertex gains ``K_q = Y_q Q^-1`` as an (N, 1, n) array."""
        assert self.has_values
        qinv = np.linalg.inv(self.Q)
        return np.stack([y @ qinv for y in self.Y])


def solve_first(problem: cp.Problem, solvers=("CLARABEL", "SCS"),
                options: dict[str, dict] | None = None) -> str:
    """Solve ``problem`` with the first of ``solvers`` that gives a usable status.

    For the analysis and certificate problems with a fixed gain (delay margin, L2 gain,
    invariant set, PDLF, fixed-gain baselines), whose numpy re-check decides afterwards.
    Returns the status group: ``"optimal"`` / ``"inaccurate"`` (values set), ``"infeasible"``
    (a solver proved it), or ``"failed"`` (every solver raised or returned no usable status).
    ``options`` maps a solver name to its keyword options.
    """
    options = options or {}
    for solver in solvers:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                problem.solve(solver=solver, **options.get(solver, {}))
        except (cp.SolverError, ValueError, ZeroDivisionError):
            continue
        status = problem.status
        if (status in STATUS_OK or status in STATUS_INACCURATE) and all(
                v.value is not None for v in problem.variables()):
            return "optimal" if status in STATUS_OK else "inaccurate"
        if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            return "infeasible"
    return "failed"


def vertex_pairs(n_vertices: int) -> list[tuple[int, int]]:
    """All pairs ``(p, q)`` with ``p <= q``: one LMI each (``L_pp`` or ``L_pq + L_qp``)."""
    return [(p, q) for p in range(n_vertices) for q in range(p, n_vertices)]


@dataclass
class LmiProblem:
    """A compiled-once synthesis problem over a fixed vertex set.

    Build with :func:`build_problem`; change ``alpha`` / ``gamma`` through :meth:`solve`.
    """

    problem: cp.Problem
    z: cp.Variable
    layout: "_Layout"
    alpha: cp.Parameter
    gamma: cp.Parameter
    constraints: dict[str, cp.Constraint]
    n_vertices: int
    objective: str
    n_solves: int = 0
    #: Number of distinct gains Y_g (= n_vertices unless ``gain_index`` ties vertices, e.g.
    #: the residual product set of :mod:`lpvlane.synthesis.residual`).
    n_gains: int | None = None
    #: Vertex -> solved gain when vertices with identical models were merged
    #: (:func:`model_classes`); None when every vertex has its own gain variable.
    gain_map: np.ndarray | None = None
    #: Vertex LMIs the solution satisfies (all pairs of the original vertex set); differs
    #: from :attr:`lmi_solved` when identical vertex models were merged.
    n_conditions: int | None = None

    @property
    def lmi_solved(self) -> int:
        """Vertex LMIs handed to the solver (``L_pp``, ``L_pq + L_qp``; without the gain
        bounds, normalisation and cost blocks)."""
        return sum(1 for k in self.constraints if k.startswith("L["))

    @property
    def lmi_count(self) -> int:
        """Vertex LMIs ``L_pp``, ``L_pq + L_qp`` of the vertex set that the solution satisfies:
        :attr:`lmi_solved` plus those implied by merged identical vertices."""
        return self.lmi_solved if self.n_conditions is None else self.n_conditions

    def _solve_with(self, solver: str, settings: SynthesisSettings) -> None:
        """One solver call. Clarabel first runs with chordal decomposition of the PSD cones
        (about 2x faster on the 32-vertex problem); on the many small, nearly dependent cones of
        a near-infeasible problem that can end in a NumericalError, so it retries undecomposed
        before the next solver in the list is tried."""
        opts = _solver_options(solver, settings)
        try:
            self.problem.solve(solver=solver, **opts)
        except cp.SolverError:
            if solver != "CLARABEL":
                raise
            self.problem.solve(solver=solver, **opts, chordal_decomposition_enable=False)

    def solve(self, alpha: float, gamma: float, settings: SynthesisSettings) -> SolveOutcome:
        """Solve at (alpha, gamma), trying ``settings.solvers`` in order on solver errors.

        Status handling: optimal -> values returned; optimal_inaccurate -> a warning, values
        returned (the numpy certificate decides); infeasible/unbounded -> group "infeasible";
        a raised ``SolverError`` or an unknown status -> the next solver. Raises
        :class:`SolverFailure` when no solver gives a usable status.
        """
        self.alpha.value = float(alpha)
        self.gamma.value = float(gamma)
        errors: dict[str, str] = {}
        for solver in settings.solvers:
            t0 = time.perf_counter()
            try:
                self._solve_with(solver, settings)
            except (cp.SolverError, ValueError, ZeroDivisionError, np.linalg.LinAlgError) as exc:
                errors[solver] = f"{type(exc).__name__}: {exc}"
                continue
            wall = time.perf_counter() - t0
            status = self.problem.status
            stats = self.problem.solver_stats
            solve_s = float(stats.solve_time) if stats and stats.solve_time else float("nan")
            # First solve: CVXPY compiles (canonicalisation); later ones only substitute params.
            comp = self.problem.compilation_time
            compile_s = float(comp) if (comp is not None and self.n_solves == 0) else \
                max(wall - (solve_s if np.isfinite(solve_s) else 0.0), 0.0)
            self.n_solves += 1
            if status in STATUS_OK or status in STATUS_INACCURATE:
                group = "optimal" if status in STATUS_OK else "inaccurate"
                if group == "inaccurate":
                    warnings.warn(f"{solver} returned {status}: the numpy certificate decides",
                                  RuntimeWarning, stacklevel=2)
                if self.z.value is None:
                    errors[solver] = f"status {status} without values"
                    continue
                qv, yv, sv, ev = self.layout.unpack(np.asarray(self.z.value, float)[None])
                gidx = (range(self.n_gains or self.n_vertices) if self.gain_map is None
                        else self.gain_map)
                return SolveOutcome(
                    status=status, group=group, solver=solver, compile_s=compile_s,
                    solve_s=solve_s, objective_value=_float_or_none(self.problem.value),
                    Q=qv[0], Y=[yv[0, p] for p in gidx],
                    sigma=float(sv[0]), eta=float(ev[0]) if self.layout.with_eta else None,
                    solver_errors=errors)
            if status in STATUS_INFEASIBLE:
                return SolveOutcome(status=status, group="infeasible", solver=solver,
                                    compile_s=compile_s, solve_s=solve_s, objective_value=None,
                                    solver_errors=errors)
            errors[solver] = f"unusable status {status!r}"
        raise SolverFailure(f"no solver succeeded: {errors}")


def _float_or_none(v: object) -> float | None:
    try:
        f = float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return f if np.isfinite(f) else None


def _solver_options(solver: str, s: SynthesisSettings) -> dict:
    if solver == "CLARABEL":
        return {"tol_gap_abs": s.solver_tol, "tol_gap_rel": s.solver_tol,
                "tol_feas": s.solver_tol, "max_iter": 150}
    if solver == "SCS":
        return {"eps_abs": max(s.solver_tol, 1e-9), "eps_rel": max(s.solver_tol, 1e-9),
                "max_iters": s.scs_max_iters}
    return {}


def _sym_basis(n: int) -> np.ndarray:
    """Basis S_k (k = n(n+1)/2) of symmetric n x n matrices: E_ii, and E_ij + E_ji for i < j."""
    mats = []
    for i in range(n):
        for j in range(i, n):
            s = np.zeros((n, n))
            s[i, j] = s[j, i] = 1.0
            mats.append(s)
    return np.array(mats)


@dataclass(frozen=True)
class _Layout:
    """Positions of the decision variables in the single CVXPY vector ``z``."""

    n: int
    nv: int
    with_eta: bool

    @property
    def nq(self) -> int:
        return self.n * (self.n + 1) // 2

    @property
    def size(self) -> int:
        return self.nq + self.nv * self.n + 1 + int(self.with_eta)

    def unpack(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Batched (k, size) -> Q (k, n, n), Y (k, nv, 1, n), sigma (k,), eta (k,)."""
        z = np.atleast_2d(z)
        k, n, nq = z.shape[0], self.n, self.nq
        q = np.einsum("kb,bij->kij", z[:, :nq], _sym_basis(n))
        y = z[:, nq:nq + self.nv * n].reshape(k, self.nv, 1, n)
        sig = z[:, nq + self.nv * n]
        eta = z[:, -1] if self.with_eta else np.zeros(k)
        return q, y, sig, eta


def _affine_coefficients(fun, layout: _Layout) -> tuple[np.ndarray, ...]:
    """Coefficients of a matrix function ``M(z, alpha, gamma)`` that is affine in z, with alpha
    and gamma multiplying z-linear terms only:
    ``M = C + sum_k z_k (G_k + alpha Ga_k + gamma Gg_k)``.

    ``fun(Q, Y, sigma, eta, alpha, gamma)`` must accept a leading batch dimension. Evaluating it
    at the unit vectors (one vectorised call each) is far cheaper for CVXPY than composing the
    blocks from many small expressions: every LMI becomes one sparse matrix times ``z``.
    """
    eye = np.eye(layout.size)
    zero = np.zeros((1, layout.size))
    c = fun(*layout.unpack(zero), 0.0, 0.0)[0]
    g = fun(*layout.unpack(eye), 0.0, 0.0) - c
    ga = fun(*layout.unpack(eye), 1.0, 0.0) - c - g
    gg = fun(*layout.unpack(eye), 0.0, 1.0) - c - g
    return c, g, ga, gg


def _as_expression(coefs: tuple[np.ndarray, ...], z: cp.Variable, alpha: cp.Parameter,
                   gamma: cp.Parameter) -> cp.Expression:
    c, g, ga, gg = coefs
    s = c.shape[0]

    def lin(t: np.ndarray) -> cp.Expression | None:
        # (size, s, s) -> sparse (s*s, size) acting on z, column-major to match reshape order F
        mat = t.reshape(t.shape[0], s * s, order="F").T
        if not np.any(mat):
            return None
        return sparse.csr_matrix(mat) @ z

    expr: cp.Expression = cp.reshape(lin(g), (s, s), order="F")  # type: ignore[arg-type]
    for par, t in ((alpha, ga), (gamma, gg)):
        term = lin(t)
        if term is not None:
            expr = expr + par * cp.reshape(term, (s, s), order="F")
    if np.any(c):
        expr = expr + c
    return expr


def model_classes(A: np.ndarray, B: np.ndarray, E: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Vertices with bit-identical models ``(A_p, B_p[, E_p])``.

    Returns ``(first, cls)``: the index of the first vertex of each class (in vertex order) and
    the class of every vertex. On the paper's 5-parameter theta box the speed enters only
    ``E`` (the curvature input), so the 32 vertices have 16 distinct ``(A, B)``.
    """
    parts = [np.asarray(A, float), np.asarray(B, float)]
    if E is not None:
        parts.append(np.asarray(E, float))
    keys = np.concatenate([x.reshape(x.shape[0], -1) for x in parts], axis=1)
    _, first, cls = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)               # classes numbered in the order they appear
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return first[order], rank[np.asarray(cls).reshape(-1)]


def build_problem(A: np.ndarray, B: np.ndarray, E: np.ndarray, settings: SynthesisSettings,
                  objective: str | None = None, *, gain_index: np.ndarray | None = None,
                  pairs: list[tuple[int, int]] | None = None,
                  merge_identical: bool = True) -> LmiProblem:
    """Build the Q-form synthesis problem over the (scaled) vertex models ``(A_p, B_p, E_p)``.

    The models must already be in the scaled state ``x~ = D^-1 x`` (see
    :func:`lpvlane.synthesis.design.scale_models`): the normalisation is then ``Q >= I``, the
    initial-state set the unit ball and the perturbation bound ``||g~|| <= gamma ||x~||``.

    Parameters
    ----------
    A, B, E : arrays of shape (N, n, n), (N, n, 1), (N, n, nw)
        Vertex models; ``E`` (the paper's B_phi) is used only by the ``hinf`` objective.
    settings : SynthesisSettings
        Objective, weights, gain bound, margins.
    objective : str, optional
        Override of ``settings.objective`` (the searches use ``"feasibility"``).
    gain_index : (N,) int array, optional
        Vertex i is closed with gain ``Y_{gain_index[i]}`` (default: its own, ``i``). Vertices
        of a residual product set share the gain of their eta vertex.
    pairs : list of (i, j), optional
        The LMIs ``L_ij + L_ji`` (``L_ii`` for i = j) to impose, where ``L_ij`` closes vertex i
        with the gain of vertex j; default all pairs i <= j (:func:`vertex_pairs`).
    merge_identical : bool
        With the default pairs and gains, vertices whose models are identical (:func:`model_classes`;
        ``E`` counts only for ``hinf``) share one gain and only the LMIs of distinct models are
        solved. This is exact: the constraint set is invariant under swapping two such vertices'
        gains, so by convexity the average of any solution over those swaps is a solution with
        equal gains on identical vertices and the same ``Q``, ``sigma`` and objective; with equal
        gains ``L_pq + L_qp = 2 L_pp`` inside a class and every pair across two classes is the
        pair of their representatives. The feasible alphas, gammas and optimal values are
        those of the unmerged problem; the numpy certificate re-checks all pairs.

    Returns
    -------
    LmiProblem
        With ``alpha`` and ``gamma`` as parameters (set by :meth:`LmiProblem.solve`).
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    E = np.asarray(E, float)
    nv, n = A.shape[0], A.shape[1]
    objective = objective or settings.objective
    # The max-gamma search and its final design only need a well-defined feasible point.
    inner = "feasibility" if objective == "max-gamma" else objective
    if merge_identical and gain_index is None and pairs is None and nv > 1:
        first, cls = model_classes(A, B, E if inner == "hinf" else None)
        if first.size < nv:
            merged = build_problem(A[first], B[first], E[first], settings, objective,
                                   merge_identical=False)
            merged.gain_map = cls
            merged.n_vertices = nv
            merged.n_conditions = len(vertex_pairs(nv))
            return merged
    gidx = np.arange(nv) if gain_index is None else np.asarray(gain_index, int).reshape(nv)
    ng = int(gidx.max()) + 1
    layout = _Layout(n=n, nv=ng, with_eta=inner == "hinf")
    z = cp.Variable(layout.size, name="z")
    alpha = cp.Parameter(nonneg=True, name="alpha", value=settings.alpha)
    gamma = cp.Parameter(nonneg=True, name="gamma", value=settings.gamma)
    dsc = np.asarray(settings.state_scale)
    # Weights in the scaled state: x' W x = x~' D W D x~; the H-infinity output e_yL = C D x~.
    w_sqrt = np.sqrt(np.asarray(settings.cost_state_weights)) * dsc
    w_rows = np.diag(w_sqrt)[w_sqrt > 0]
    r_sqrt = float(np.sqrt(settings.cost_input_weight))
    c_out = np.array([[1.0, 0.0, 0.0, 0.0]]) * dsc

    def tr(x: np.ndarray) -> np.ndarray:
        return np.swapaxes(x, -1, -2)

    def l_pq(p: int, q: int, Q, Y, sig, eta, al, ga) -> np.ndarray:
        """Batched L_pq (k, s, s); the objective's border rows follow the gamma block."""
        k = Q.shape[0]
        eye = np.eye(n)
        q = gidx[q]  # the gain that closes vertex p in this term
        x11 = A[p] @ Q + B[p] @ Y[:, q]
        x11 = x11 + tr(x11) + al * Q + sig[:, None, None] * eye
        rows = [[x11, ga * Q], [ga * Q, -sig[:, None, None] * eye]]
        if inner == "guaranteed-cost":
            nk = w_rows.shape[0]
            rows[0] += [Q @ w_rows.T, r_sqrt * tr(Y[:, q])]
            rows[1] += [np.zeros((k, n, nk)), np.zeros((k, n, 1))]
            rows.append([w_rows @ Q, np.zeros((k, nk, n)),
                         np.broadcast_to(-np.eye(nk), (k, nk, nk)),
                         np.zeros((k, nk, 1))])
            rows.append([r_sqrt * Y[:, q], np.zeros((k, 1, n)), np.zeros((k, 1, nk)),
                         -np.ones((k, 1, 1))])
        elif inner == "hinf":
            nw = E.shape[2]
            rows[0] += [np.broadcast_to(E[p], (k, n, nw)), Q @ c_out.T]
            rows[1] += [np.zeros((k, n, nw)), np.zeros((k, n, 1))]
            rows.append([np.broadcast_to(E[p].T, (k, nw, n)), np.zeros((k, nw, n)),
                         -eta[:, None, None] * np.eye(nw), np.zeros((k, nw, 1))])
            rows.append([c_out @ Q, np.zeros((k, 1, n)), np.zeros((k, 1, nw)),
                         -eta[:, None, None] * np.ones((1, 1))])
        return np.block(rows)

    cons: dict[str, cp.Constraint] = {}
    for p, q in (vertex_pairs(nv) if pairs is None else pairs):
        def fun(Q, Y, sig, eta, al, ga, p=p, q=q):
            mat = l_pq(p, q, Q, Y, sig, eta, al, ga)
            return mat if p == q else mat + l_pq(q, p, Q, Y, sig, eta, al, ga)

        coefs = _affine_coefficients(fun, layout)
        size = coefs[0].shape[0]
        cons[f"L[{p},{q}]"] = _as_expression(coefs, z, alpha, gamma) \
            << -settings.lmi_margin * np.eye(size)
    qexpr = _as_expression(_affine_coefficients(lambda Q, *a: Q, layout), z, alpha, gamma)
    # Normalisation and meaning of the gain bound: the initial-state set (unit ball in x~)
    # lies inside the invariant ellipsoid {x~' P~ x~ <= 1}.
    cons["Q>=I"] = qexpr >> np.eye(n)
    if settings.gain_bound_rad is not None:
        u2 = settings.gain_bound_rad ** 2
        for p in range(ng):
            def gfun(Q, Y, sig, eta, al, ga, p=p):
                k = Q.shape[0]
                return np.block([[np.full((k, 1, 1), u2), Y[:, p]], [tr(Y[:, p]), Q]])

            cons[f"gain[{p}]"] = _as_expression(_affine_coefficients(gfun, layout), z, alpha,
                                                gamma) >> 0
    if inner == "guaranteed-cost":
        # J <= x0' P x0; minimise its mean over the initial-state ball, trace(P~) <= trace(Z).
        Z = cp.Variable((n, n), symmetric=True, name="Z")
        cons["cost"] = cp.bmat([[Z, np.eye(n)], [np.eye(n), qexpr]]) >> 0
        obj = cp.Minimize(cp.trace(Z))
    elif inner == "hinf":
        obj = cp.Minimize(z[layout.size - 1])
    else:
        # Smallest invariant ellipsoid containing the initial set: makes the point unique.
        obj = cp.Minimize(cp.trace(qexpr))
    prob = cp.Problem(obj, list(cons.values()))
    return LmiProblem(problem=prob, z=z, layout=layout, alpha=alpha, gamma=gamma,
                      constraints=cons, n_vertices=nv, objective=objective, n_gains=ng)
