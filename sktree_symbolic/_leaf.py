"""One leaf's linear program, shared by the MILP's polish step and the exact search.

For a set ``S`` of training samples, output ``o`` and the basis matrix ``Phi``,
the leaf LP is

.. math::

    \\min_{c}\\; \\sum_{i \\in S} w_i\\, |y_{io} - \\Phi_i c|
        + \\lambda_m \\lVert c \\rVert_1
    \\quad\\text{s.t.}\\quad c^{lb} \\le c \\le c^{ub},\\;
    y^{lb} \\le \\Phi_j c \\le y^{ub} \\;\\; \\forall j \\text{ (all training samples)}

with ``w`` the sample weights normalised to sum to one over the whole
training set, so that the leaves' costs add up to the paper's objective. The
prediction bounds hold on every training sample, not only the leaf's own: that
is the paper's bound on ``hat y_{in}`` for every node and sample, applied to
the nodes that act as leaves.

HiGHS solves the LP's dual, one model per output. With
``|r| = max_{|a| <= 1} a r`` and multipliers ``beta, gamma >= 0`` for the
prediction bounds, the dual is

.. math::

    \\max\\; \\sum_i \\alpha_i y_i - y^{ub} \\sum_j \\beta_j + y^{lb} \\sum_j \\gamma_j
        + c^{lb} \\cdot h^+ - c^{ub} \\cdot h^-
    \\quad\\text{s.t.}\\quad
    \\mu - \\Phi^T \\alpha + \\Phi^T (\\beta - \\gamma) = h^+ - h^-,\\;
    |\\alpha_i| \\le w_i [i \\in S],\\; |\\mu_k| \\le \\lambda_m,\\;
    \\beta, \\gamma, h^\\pm \\ge 0,

and the coefficients ``c`` are the duals of its ``K`` rows. Why the dual: its
basis is ``K x K`` (``K`` basis functions) instead of the primal's ``2n x 2n``,
and a sample set only changes the *bounds* of the ``alpha`` columns (0 for a
sample outside the leaf), so neighbouring sample sets differ by a few bounds
and the dual simplex re-solves from the previous basis in a few iterations.
On wide models (many samples and basis functions, :func:`uses_interior_point`)
a cold start, or a sample set far from the last one, runs HiGHS's interior
point with crossover instead, which ends at a vertex as the simplex does
and leaves its basis for the next re-solve.
The prediction-bound columns ``beta_j, gamma_j`` are generated lazily: a
sample's columns join the model (for good) only once some leaf's coefficients
violate its bound, which leaves the optimum unchanged (a relaxation whose
optimum is feasible is optimal) and keeps inactive bounds out of every solve.

Censored targets (``clip_bounds``): a law clipped to ``[u^lb, u^ub]`` is
exact on a sample whose target is at a bound wherever its unclipped
prediction lies beyond that bound, so such a sample's error is one-sided:
:math:`\\max(0, y_i - \\Phi_i c)` at the upper bound and :math:`\\max(0,
\\Phi_i c - y_i)` at the lower one (:func:`censored_targets`, side ``+1`` /
``-1``). With :math:`\\max(0, r) = \\max_{0 \\le a \\le 1} a r` that only
halves the box of :math:`\\alpha_i`: :math:`[0, w_i]` or :math:`[-w_i, 0]`.
Every other part of the LP, its warm starts and the monotonicity of the leaf
cost in the sample set are unchanged.
"""

from __future__ import annotations

import os
import sys
import threading
from collections import OrderedDict

import highspy
import numpy as np
import scipy.sparse as sp

__all__ = ["LeafProblem", "clean_coef", "censored_targets", "sided_error", "COEF_ZERO_TOL", "CLIP_TOL"]

COEF_ZERO_TOL = 1e-9
"""A coefficient whose largest contribution on the training data,
``|c_k| * max_i |phi_k(x_i)|``, is at most ``COEF_ZERO_TOL * max_i |y_i|`` is
set to exactly zero: such values are solver noise, not part of the law. The
rule is relative, so it does not depend on the units of ``y`` (the solvers
work on targets scaled to ``max |y| = 1``, see :mod:`sktree_symbolic._problem`)."""


def clean_coef(coef, phi_scale, y_scale):
    """Zero the coefficients below :data:`COEF_ZERO_TOL` (see there)."""
    coef = np.array(coef, dtype=np.float64)
    scale = y_scale if y_scale > 0 else 1.0
    coef[np.abs(coef) * phi_scale <= COEF_ZERO_TOL * scale] = 0.0
    return coef


CLIP_TOL = 1e-6
"""A target within ``CLIP_TOL * s`` of a clip bound is at that bound, with ``s``
the output's scale (its largest finite bound or target magnitude): relative,
so the same data in other units are censored alike, and loose enough for the
bounds an MPC's solver meets to its tolerance."""


def censored_targets(Y, lower, upper):
    """Which targets sit at a clip bound: int8 array of ``Y``'s shape.

    ``+1``: at (or above) ``upper``, the error counts only where the
    prediction is below it; ``-1``: at (or below) ``lower``; ``0``: two-sided.
    ``lower``, ``upper``: arrays of shape ``(n_outputs,)``, infinite for an
    unbounded side (see :data:`CLIP_TOL`).
    """
    Y = np.asarray(Y, dtype=np.float64)
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    scale = np.max(np.vstack([np.abs(Y).max(axis=0) if Y.shape[0] else np.zeros(Y.shape[1]),
                              np.where(np.isfinite(lower), np.abs(lower), 0.0),
                              np.where(np.isfinite(upper), np.abs(upper), 0.0)]), axis=0)
    tol = CLIP_TOL * np.where(scale > 0, scale, 1.0)
    side = np.zeros(Y.shape, dtype=np.int8)
    side[Y >= (upper - tol)[None, :]] = 1
    side[Y <= (lower + tol)[None, :]] = -1
    return side


def sided_error(R, censored=None):
    """``|R|``, one-sided where ``censored`` (:func:`censored_targets`) says so.

    ``R = y - prediction``; side ``+1`` counts ``max(R, 0)``, side ``-1``
    counts ``max(-R, 0)``.
    """
    R = np.asarray(R, dtype=np.float64)
    if censored is None:
        return np.abs(R)
    return np.where(censored == 1, np.maximum(R, 0.0),
                    np.where(censored == -1, np.maximum(-R, 0.0), np.abs(R)))


_BANNER_SHOWN = False


def new_highs():
    """A silent ``highspy.Highs`` (the first one per process prints a banner)."""
    global _BANNER_SHOWN
    if _BANNER_SHOWN:
        h = highspy.Highs()
    else:
        # The banner is written by the C++ library to file descriptor 1.
        sys.stdout.flush()
        saved = os.dup(1)
        try:
            with open(os.devnull, "w") as devnull:
                os.dup2(devnull.fileno(), 1)
                h = highspy.Highs()
        finally:
            os.dup2(saved, 1)
            os.close(saved)
        _BANNER_SHOWN = True
    h.setOptionValue("output_flag", False)
    return h


class _OutputLP:
    """The warm-startable HiGHS model of one output's leaf LP, in dual form.

    Columns: ``alpha`` (n), ``mu`` (K), ``h+`` (K), ``h-`` (K), then the
    generated prediction-bound columns; rows: ``K`` equalities (see the module
    docstring).
    """

    def __init__(self, Phi, y, weight, coef_bounds, coef_penalty, prediction_bounds,
                 bound_Phi=None, side=None):
        n, K = Phi.shape
        self.n, self.K = n, K
        self.Phi = Phi
        # alpha_i's box is [lower_share_i * -w_i, upper_share_i * w_i] (module docstring)
        side = np.zeros(n, dtype=np.int8) if side is None else np.asarray(side, dtype=np.int8)
        self.lower_share = (side != 1).astype(np.float64)
        self.upper_share = (side != -1).astype(np.float64)
        # Rows where the prediction bounds hold: the samples, plus any
        # constraint-only points (no error term).
        self.bound_Phi = Phi if bound_Phi is None else bound_Phi
        self.weight = weight
        coef_lb = np.broadcast_to(np.asarray(coef_bounds[0], dtype=np.float64), (K,))
        coef_ub = np.broadcast_to(np.asarray(coef_bounds[1], dtype=np.float64), (K,))
        self.coef_bounds = coef_lb, coef_ub
        coef_penalty = np.broadcast_to(np.asarray(coef_penalty, dtype=np.float64), (K,))
        self.prediction_bounds = prediction_bounds
        inf = highspy.kHighsInf
        eye = sp.identity(K, format="csc")
        A = sp.hstack([-sp.csc_matrix(Phi.T), eye, -eye, eye], format="csc")
        lp = highspy.HighsLp()
        lp.num_col_ = n + 3 * K
        lp.num_row_ = K
        # min -sum alpha_i y_i - c^lb h+ + c^ub h-  (the dual's max, negated)
        lp.col_cost_ = np.concatenate([-y, np.zeros(K), -coef_lb, coef_ub])
        lp.col_lower_ = np.concatenate([np.zeros(n), -coef_penalty, np.zeros(2 * K)])
        lp.col_upper_ = np.concatenate([np.zeros(n), coef_penalty, np.full(2 * K, inf)])
        lp.row_lower_ = np.zeros(K)
        lp.row_upper_ = np.zeros(K)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = A.indptr.astype(np.int32)
        lp.a_matrix_.index_ = A.indices.astype(np.int32)
        lp.a_matrix_.value_ = A.data
        self.highs = new_highs()
        self.highs.setOptionValue("random_seed", 0)
        # Re-solves start from the previous basis, where presolve has nothing
        # to do and "choose" only adds checks: about 25% less time per leaf
        # LP in the exact search (benchmarks/exact_vs_milp.py).
        self.highs.setOptionValue("presolve", "off")
        self.highs.setOptionValue("solver", "simplex")
        self.highs.passModel(lp)
        self.bound = np.zeros(n)  # current |alpha_i| bound: w_i inside the leaf, else 0
        self.solved = False  # whether a basis from an earlier solve is there to start from
        # Samples whose upper / lower prediction-bound column is in the model.
        self.has_upper = np.zeros(self.bound_Phi.shape[0], dtype=bool)
        self.has_lower = np.zeros(self.bound_Phi.shape[0], dtype=bool)

    def _add_bound_columns(self, rows, upper):
        """Add ``beta_j`` (``upper``) or ``gamma_j`` columns for the samples ``rows``."""
        ylb, yub = self.prediction_bounds
        sign, cost = (1.0, yub) if upper else (-1.0, -ylb)
        block = sp.csc_matrix(sign * self.bound_Phi[rows].T)
        self.highs.addCols(
            rows.size, np.full(rows.size, cost), np.zeros(rows.size),
            np.full(rows.size, highspy.kHighsInf), block.nnz,
            block.indptr.astype(np.int32), block.indices.astype(np.int32), block.data,
        )
        (self.has_upper if upper else self.has_lower)[rows] = True

    def solve(self, sample_weight):
        """Solve with ``|alpha_i| <= sample_weight[i]`` (n,) (one-sided where censored);
        return ``(status, coef)``."""
        changed = np.flatnonzero(sample_weight != self.bound)
        if changed.size:
            self.highs.changeColsBounds(
                changed.size, changed.astype(np.int32),
                -sample_weight[changed] * self.lower_share[changed],
                sample_weight[changed] * self.upper_share[changed],
            )
            self.bound = sample_weight.copy()
        interior = uses_interior_point(self.n, self.K, changed.size if self.solved else None)
        while True:
            if interior:
                interior = False
                if self._run_interior_point() != highspy.HighsModelStatus.kOptimal:
                    # Infeasibility is the simplex's to say, as everywhere else.
                    self.highs.clearSolver()
                    self.highs.run()
            else:
                self.highs.run()
            self.solved = True
            status = self.highs.getModelStatus()
            if status not in _SOLVED:
                # A long chain of warm starts can end in numerical trouble
                # (status "Unknown"): solve once more from scratch, then with
                # presolve and HiGHS's own choice of method (an ill-conditioned
                # LP, e.g. a coef_bound of 1e5 that binds, can fail both).
                self.highs.clearSolver()
                self.highs.run()
                status = self.highs.getModelStatus()
                if status not in _SOLVED:
                    status = self._solve_afresh(presolve="on", solver="choose")
            if status != highspy.HighsModelStatus.kOptimal:
                return self.highs.modelStatusToString(status), None
            coef = np.clip(np.asarray(self.highs.getSolution().row_dual), *self.coef_bounds)
            over, under = _violated_bounds(self, coef)
            if not (over.size or under.size):
                return "Optimal", coef
            if over.size:
                self._add_bound_columns(over, upper=True)
            if under.size:
                self._add_bound_columns(under, upper=False)

    def _run_interior_point(self):
        # Crossover ends at a vertex, so the coefficients (row duals) are a
        # basic solution as the simplex's, and the next solves start from it.
        return self._solve_afresh(solver="ipm", run_crossover="on")

    def _solve_afresh(self, **options):
        """Solve from scratch with HiGHS ``options`` for this one solve, then go back to
        the warm-started simplex without presolve; return the model status."""
        h = self.highs
        h.clearSolver()
        for name, value in options.items():
            h.setOptionValue(name, value)
        try:
            h.run()
            return h.getModelStatus()
        finally:
            h.setOptionValue("presolve", "off")
            h.setOptionValue("solver", "simplex")

    def alpha(self, m):
        """The first ``m`` columns' values (the ``alpha`` part) of the last solve."""
        return np.asarray(self.highs.getSolution().col_value[:m])


IPM_MIN_WORK = 5e7
"""Leaf-LP models of at least this many samples times basis functions squared
solve with HiGHS's interior-point method (and crossover) where no basis is
worth starting from (:func:`uses_interior_point`)."""

IPM_MIN_CHANGED = 0.05
"""Share of a model's samples whose bounds must change since its last solve
for that basis to count as not worth starting from."""


def uses_interior_point(n_rows, n_basis, n_changed=None):
    """Whether a leaf LP on a HiGHS model of ``n_rows`` samples and ``n_basis``
    functions runs the interior-point method: ``n_rows n_basis^2`` is at least
    :data:`IPM_MIN_WORK`, and it is the model's first solve
    (``n_changed=None``) or at least :data:`IPM_MIN_CHANGED` of its samples
    changed their bound since the last one.

    The dual simplex's iterations grow with the basis (``n_basis``) and each
    prices all ``n_rows`` columns, so on wide models a cold start, or a
    re-solve after many bounds changed, is cheaper by the interior point; a
    warm re-solve after few changes is not (hence ``n_basis`` squared and the
    share of changed samples in the rule; the measurements are in
    docs/default_fit.md, "Wide bases"). The rule reads sizes only, so the
    leaf LPs, hence the fits, stay deterministic.
    """
    if n_rows * n_basis ** 2 < IPM_MIN_WORK:
        return False
    return n_changed is None or n_changed >= IPM_MIN_CHANGED * n_rows


SOLUTION_MEMORY_BYTES = 32e6
"""Memory for the coefficients of recent leaf LPs of a wide problem
(:meth:`LeafProblem.known_solution`): about 1000 sets at 10^4 samples and 231 basis
functions, at most :data:`SOLUTION_MEMORY_SETS`."""

SOLUTION_MEMORY_SETS = 1024


class _Solutions:
    """The ``(cost, coef)`` of recently solved sample sets (least recently solved forgotten)."""

    def __init__(self, n_samples, n_coef):
        per_set = (n_samples + 7) // 8 + 8 * n_coef + 100
        self.maxsize = int(max(16, min(SOLUTION_MEMORY_SETS, SOLUTION_MEMORY_BYTES // per_set)))
        self.data = OrderedDict()
        self.lock = threading.Lock()  # copies of a model solve in several threads

    def put(self, mask, cost, coef):
        key = np.packbits(mask).tobytes()
        with self.lock:
            self.data[key] = (float(cost), np.array(coef, dtype=np.float64))
            self.data.move_to_end(key)
            while len(self.data) > self.maxsize:
                self.data.popitem(last=False)

    def get(self, mask):
        with self.lock:
            found = self.data.get(np.packbits(mask).tobytes())
        return None if found is None else (found[0], found[1].copy())


_SOLVED = (highspy.HighsModelStatus.kOptimal, highspy.HighsModelStatus.kUnbounded,
           highspy.HighsModelStatus.kInfeasible)


def _violated_bounds(lp, coef):
    """Samples whose prediction-bound column ``lp`` lacks and ``coef`` violates: ``(over, under)``."""
    if lp.prediction_bounds is None:
        return _NONE, _NONE
    ylb, yub = lp.prediction_bounds
    pred = lp.bound_Phi @ coef
    tol = 1e-9
    over = np.flatnonzero((pred > yub + tol * max(1.0, abs(yub))) & ~lp.has_upper)
    under = np.flatnonzero((pred < ylb - tol * max(1.0, abs(ylb))) & ~lp.has_lower)
    return over, under


_NONE = np.empty(0, dtype=np.intp)


class _CompiledOutputLP:
    """The same LP as :class:`_OutputLP`, solved by :func:`sktree_symbolic._simplex.dual_simplex`.

    The columns and their order are :class:`_OutputLP`'s; the model is a
    dense ``K x N`` matrix with bounds, the basis is kept between solves
    (the warm start). A solve the kernel cannot finish (see
    :mod:`sktree_symbolic._simplex`) is retried from the cold basis, and then
    solved by a HiGHS :class:`_OutputLP` of the same data, which also has
    the last word whenever the kernel finds the LP infeasible, so the
    statuses and errors are HiGHS's. ``n_fallbacks`` counts those solves.
    """

    def __init__(self, Phi, y, weight, coef_bounds, coef_penalty, prediction_bounds,
                 bound_Phi=None, side=None):
        from . import _simplex

        self._simplex = _simplex
        self._args = (Phi, y, weight, coef_bounds, coef_penalty, prediction_bounds, bound_Phi, side)
        n, K = Phi.shape
        self.side = (np.zeros(n, dtype=np.int8) if side is None
                     else np.ascontiguousarray(side, dtype=np.int8))
        self.n, self.K = n, K
        self.bound_Phi = np.ascontiguousarray(Phi if bound_Phi is None else bound_Phi, dtype=np.float64)
        coef_lb = np.broadcast_to(np.asarray(coef_bounds[0], dtype=np.float64), (K,))
        coef_ub = np.broadcast_to(np.asarray(coef_bounds[1], dtype=np.float64), (K,))
        self.coef_bounds = np.ascontiguousarray(coef_lb), np.ascontiguousarray(coef_ub)
        coef_penalty = np.broadcast_to(np.asarray(coef_penalty, dtype=np.float64), (K,))
        self.prediction_bounds = prediction_bounds
        eye = np.eye(K)
        # A^T, row j the column j of the LP (see _simplex.dual_simplex)
        self.AT = np.ascontiguousarray(np.vstack([-Phi, eye, -eye, eye]))
        self.c = np.concatenate([-np.asarray(y, dtype=np.float64), np.zeros(K), -coef_lb, coef_ub])
        self.lower = np.concatenate([np.zeros(n), -coef_penalty, np.zeros(2 * K)])
        self.upper = np.concatenate([np.zeros(n), coef_penalty, np.full(2 * K, np.inf)])
        self.x = np.zeros(self.AT.shape[0])
        self.y = np.zeros(K)
        self.coef = np.zeros(K)
        self._cold()
        # A second basis, and the leaves the two last solved (_simplex.leaf_step starts
        # from the nearer): the searches alternate between right and left leaves.
        self.spare_basis, self.spare_pos = self.basis.copy(), self.pos.copy()
        self.last_sets = np.zeros((2, n), dtype=np.bool_)
        self.has_upper = np.zeros(self.bound_Phi.shape[0], dtype=bool)
        self.has_lower = np.zeros(self.bound_Phi.shape[0], dtype=bool)
        self.max_iter = 200 + 50 * K
        self.n_fallbacks = 0
        self.n_calls = 0
        self.handed_over = False  # every further solve goes to HiGHS (see _fallback)
        self.iterations = 0  # simplex iterations of every solve (tests, benchmarks)
        self._highs = None

    def _cold(self):
        """The basis of the ``mu`` columns (an identity block)."""
        self.basis = np.arange(self.n, self.n + self.K, dtype=np.int64)
        self.pos = np.full(self.AT.shape[0], self._simplex.AT_LOWER, dtype=np.int8)
        self.pos[self.basis] = self._simplex.BASIC

    def _add_bound_columns(self, rows, upper):
        """Add ``beta_j`` (``upper``) or ``gamma_j`` columns for the samples ``rows``."""
        ylb, yub = self.prediction_bounds
        sign, cost = (1.0, yub) if upper else (-1.0, -ylb)
        m = rows.size
        self.AT = np.ascontiguousarray(np.vstack([self.AT, sign * self.bound_Phi[rows]]))
        self.c = np.concatenate([self.c, np.full(m, cost)])
        self.lower = np.concatenate([self.lower, np.zeros(m)])
        self.upper = np.concatenate([self.upper, np.full(m, np.inf)])
        self.x = np.concatenate([self.x, np.zeros(m)])
        self.pos = np.concatenate([self.pos, np.full(m, self._simplex.AT_LOWER, dtype=np.int8)])
        self.spare_pos = np.concatenate([self.spare_pos, np.full(m, self._simplex.AT_LOWER, dtype=np.int8)])
        (self.has_upper if upper else self.has_lower)[rows] = True

    def kernel_arrays(self, weight, rows):
        """The arguments of :func:`~sktree_symbolic._simplex.leaf_step` but ``mask``, in its
        order, as the compiled searches (``solvers/_kernels.py``) take them."""
        lo, hi = (-np.inf, np.inf) if self.prediction_bounds is None else self.prediction_bounds
        return (self.AT, self.c, self.lower, self.upper, self.basis, self.pos, self.x, self.y,
                self.max_iter, weight, rows, self.side, self.coef_bounds[0], self.coef_bounds[1],
                self.coef, self.bound_Phi, float(lo), float(hi), self.has_upper, self.has_lower,
                self.spare_basis, self.spare_pos, self.last_sets)

    def _step(self, mask, weight, rows):
        a = self.kernel_arrays(weight, rows)
        return self._simplex.leaf_step(*a[:9], mask, *a[9:])

    def solve(self, mask, weight, rows):
        """Solve with ``|alpha_i| <= weight[rows[i]]`` where ``mask[rows[i]]`` (else 0).

        Returns ``(status, coef)`` as :meth:`_OutputLP.solve`.
        """
        self.n_calls += 1
        if self.handed_over:
            return self._fallback(np.where(mask, weight, 0.0)[rows])
        while True:
            status, it, violated = self._step(mask, weight, rows)
            self.iterations += it
            if status == self._simplex.FAILED and (self.n * self.K <= COLD_RETRY_MAX_WORK
                                                   or self.n <= COMPILED_MAX_ROWS):
                self._cold()
                status, it, violated = self._step(mask, weight, rows)
                self.iterations += it
            if status != self._simplex.OPTIMAL:
                return self._fallback(np.where(mask, weight, 0.0)[rows])
            if not violated:
                return "Optimal", self.coef.copy()
            over, under = _violated_bounds(self, self.coef)
            if over.size:
                self._add_bound_columns(over, upper=True)
            if under.size:
                self._add_bound_columns(under, upper=False)

    def _fallback(self, sample_weight):
        self.n_fallbacks += 1
        if (not self.handed_over and self.n_calls >= HAND_OVER_AFTER
                and HAND_OVER_SHARE * self.n_calls < self.n_fallbacks):
            # This model's LPs stall the kernel (degenerate bases: the polynomial basis on
            # correlated features); each costs two iteration limits before HiGHS gets it.
            self.handed_over = True
        self._cold()
        if self._highs is None:
            self._highs = _OutputLP(*self._args)
        status, coef = self._highs.solve(sample_weight)
        if coef is not None:
            self.x[: self.n] = self._highs.alpha(self.n)
        return status, coef

    def alpha(self, m):
        """The first ``m`` columns' values (the ``alpha`` part) of the last solve."""
        return self.x[:m].copy()


COLD_RETRY_MAX_WORK = 10_000
"""A leaf LP the kernel fails on from its warm start is retried from the cold basis on
models of at most this many samples times basis functions or ``COMPILED_MAX_ROWS``
samples, and goes to HiGHS at once on the larger models (10^4 x 7 and up): there a cold
start needs thousands of iterations, beyond the kernel's iteration limit
(docs/exact_scaling.md, "The exact search's 10^4-sample model on the kernel")."""

HAND_OVER_AFTER, HAND_OVER_SHARE = 8, 0.25
"""A compiled leaf-LP model that has handed more than a quarter of its first
8 or more solves to HiGHS hands over all the rest: it depends only on the
sequence of leaves the model solved (deterministic), and bounds the time lost
to LPs the kernel stalls on (degenerate bases, each costing two iteration
limits before HiGHS gets the LP)."""

LEAF_LP_ENV = "SKTREE_SYMBOLIC_LEAF_LP"
"""Environment variable choosing the leaf-LP solver: ``"auto"`` (the default:
the compiled dual simplex of :mod:`sktree_symbolic._simplex` when numba is
installed and the model is within :func:`leaf_lp_engine`'s size rule, else HiGHS)
or ``"highs"``."""

COMPILED_MAX_BASIS = 64
"""Largest number of basis functions the compiled kernel takes (its basis
inverse is dense, ``K x K``)."""

COMPILED_MAX_ROWS = 1000
"""Samples up to which a compiled model whose warm start fails retries from the cold basis
whatever its number of basis functions (:data:`COLD_RETRY_MAX_WORK`)."""

COMPILED_MAX_WORK = 600_000
"""Largest ``n_rows * K`` (samples times basis functions, the size of one pricing pass) of a
model that goes to the compiled kernel: greedy's root and node models and the exact
search's alike (with ``K <= COMPILED_MAX_BASIS``, every model of up to 1000 samples). Since
degenerate leaves stopped stalling the kernel (``_simplex``'s cost perturbation) greedy was
measured 2.8-5.4x faster on it than on HiGHS up to 10^4 x 56 and 3 x 10^4 x 7, with the
same objectives (docs/exact_scaling.md, "Greedy's models on the kernel"). Larger models
were not measured and stay on HiGHS."""


def leaf_lp_engine(n_basis, n_rows=0):
    """``"compiled"`` or ``"highs"``: the solver a leaf LP of ``n_basis`` functions on a
    model of ``n_rows`` samples gets.

    The compiled kernel where numba is installed, ``n_basis <= COMPILED_MAX_BASIS`` and
    ``n_rows * n_basis <= COMPILED_MAX_WORK``; HiGHS otherwise (the kernel's dense pricing
    costs ``O(n_rows K)`` per iteration, and larger models were not measured). The rule
    reads the sizes only, the same for every solver's model.

    Raises
    ------
    ValueError
        If :data:`LEAF_LP_ENV` holds anything but ``"auto"`` or ``"highs"``.
    """
    choice = os.environ.get(LEAF_LP_ENV, "auto").strip().lower() or "auto"
    if choice not in ("auto", "highs"):
        raise ValueError(f"{LEAF_LP_ENV}={choice!r}: use 'auto' (compiled when numba is installed) "
                         "or 'highs'.")
    from . import _simplex

    fits = n_basis <= COMPILED_MAX_BASIS and n_rows * n_basis <= COMPILED_MAX_WORK
    if choice == "auto" and _simplex.AVAILABLE and fits:
        return "compiled"
    return "highs"


def load_compiled_kernel():
    """Load the compiled leaf-LP kernel in this process, if it will be used and is not loaded.

    About half a second from numba's cache, several seconds the first time
    after an install (numba compiles it then). ``SymbolicTreeRegressor.fit``
    calls this before its time limit starts, so that the load never counts
    against a limit and every fit of a process solves its leaf LPs the same
    way (the engine does not depend on what the process did before).
    """
    from . import _simplex

    if leaf_lp_engine(1) != "compiled" or _simplex.is_loaded():
        return
    leaf = LeafProblem(np.ones((2, 1)), np.array([[0.0], [1.0]]), np.full(2, 0.5), np.ones(1), (-1.0, 1.0),
                       0.0, (-2.0, 2.0))
    leaf.solve(np.arange(2))
    leaf.solve_cost(np.array([True, False]))


class LeafProblem:
    """The leaf LP of every output, on one training set (see module docstring).

    Parameters
    ----------
    Phi : ndarray of shape (n_samples, n_basis)
        Basis values of the training samples.
    Y : ndarray of shape (n_samples, n_outputs)
        Targets.
    sample_weight : ndarray of shape (n_samples,)
        Weights normalised to sum to one.
    output_weight : ndarray of shape (n_outputs,)
        Weight of each output's error and coefficient penalty (1 for one output).
    coef_bounds : (float or ndarray, float or ndarray)
        ``(c^lb, c^ub)`` with ``c^lb <= 0 <= c^ub``: scalars, or arrays of
        shape ``(n_outputs, n_basis)`` (one bound per output and column, as
        the scaled problem of :mod:`sktree_symbolic._problem` has).
    coef_penalty : float or ndarray of shape (n_basis,)
        The paper's ``lambda_m``, or one weight per basis column.
    prediction_bounds : (float or ndarray, float or ndarray) or None
        ``(y^lb, y^ub)`` on every training prediction of a leaf: scalars or
        arrays of shape ``(n_outputs,)``.
    constraint_Phi : ndarray of shape (n_points, n_basis) or None
        Basis values of constraint-only points: the prediction bounds hold
        there too, but they carry no error term (``prediction_bounds_on="box"``
        adds the states where a leaf's range leaves the bounds).
    censored : ndarray of int8, shape (n_samples, n_outputs), or None
        :func:`censored_targets`: which targets sit at a clip bound and count
        their error on one side only (module docstring). ``None``: none.
    """

    def __init__(self, Phi, Y, sample_weight, output_weight, coef_bounds, coef_penalty,
                 prediction_bounds=None, constraint_Phi=None, censored=None, rows=None, engine=None):
        self._args = (Phi, Y, sample_weight, output_weight, coef_bounds, coef_penalty,
                      prediction_bounds, constraint_Phi, censored)
        self.censored = (None if censored is None or not np.any(censored)
                         else np.asarray(censored, dtype=np.int8))
        # ``rows``: the HiGHS models hold these samples' columns only (see copy).
        self.rows = None if rows is None else np.asarray(rows, dtype=np.intp)
        self.Phi = Phi
        self.Y = Y
        self.sample_weight = sample_weight
        self.output_weight = np.asarray(output_weight, dtype=np.float64)
        n_out, K = Y.shape[1], Phi.shape[1]
        self.coef_penalty = np.broadcast_to(np.asarray(coef_penalty, dtype=np.float64), (K,))
        lower = np.broadcast_to(np.asarray(coef_bounds[0], dtype=np.float64), (n_out, K))
        upper = np.broadcast_to(np.asarray(coef_bounds[1], dtype=np.float64), (n_out, K))
        self.coef_lower, self.coef_upper = lower, upper
        if prediction_bounds is None:
            bounds = [None] * n_out
        else:
            p_lo = np.broadcast_to(np.asarray(prediction_bounds[0], dtype=np.float64), (n_out,))
            p_hi = np.broadcast_to(np.asarray(prediction_bounds[1], dtype=np.float64), (n_out,))
            bounds = [(float(p_lo[o]), float(p_hi[o])) for o in range(n_out)]
        bound_Phi = None if constraint_Phi is None or len(constraint_Phi) == 0 else np.vstack(
            [Phi, constraint_Phi])
        lp_Phi, lp_Y = Phi, Y
        lp_side = self.censored
        if self.rows is not None:
            # The prediction bounds still hold on every training sample.
            bound_Phi = Phi if bound_Phi is None else bound_Phi
            lp_Phi, lp_Y = Phi[self.rows], Y[self.rows]
            lp_side = None if lp_side is None else lp_side[self.rows]
        self.phi_scale = np.abs(Phi).max(axis=0) if Phi.shape[0] else np.ones(K)
        self.y_scale = np.abs(Y).max(axis=0) if Y.shape[0] else np.ones(n_out)
        # HiGHS's tolerances are absolute (about 1e-7), while with weights
        # summing to one a leaf's cost can be 1e-4 or less: the LP is solved
        # with its objective multiplied by ``lp_scale`` (mean weight 1), which
        # leaves the minimiser, hence the coefficients, unchanged. Without it
        # a 3-sample leaf of the paper's problem stopped 0.06 % above its
        # optimum once the data were scaled.
        total = float(np.sum(sample_weight))
        self.lp_scale = len(sample_weight) / total if total > 0 else 1.0
        n_rows = Phi.shape[0] if self.rows is None else self.rows.size
        self.engine = leaf_lp_engine(K, n_rows) if engine is None else engine
        self.lp_weight = self.lp_scale * np.asarray(sample_weight, dtype=np.float64)
        if self.engine == "compiled":
            from . import _simplex

            # C-contiguous float64 everywhere: one compiled specialisation of each function
            self._simplex = _simplex
            self._lp_rows = (np.arange(Phi.shape[0], dtype=np.int64) if self.rows is None
                             else self.rows.astype(np.int64))
            self._cost_args = (np.ascontiguousarray(Phi, dtype=np.float64),
                               np.ascontiguousarray(Y, dtype=np.float64),
                               np.zeros(Y.shape, dtype=np.int8) if self.censored is None
                               else np.ascontiguousarray(self.censored),
                               np.ascontiguousarray(sample_weight, dtype=np.float64))
            self._cost_tail = tuple(np.ascontiguousarray(a, dtype=np.float64) for a in (
                self.coef_penalty, self.output_weight, self.phi_scale, self.y_scale))
        model = _CompiledOutputLP if self.engine == "compiled" else _OutputLP
        # Coefficients of recent solves of a wide problem, shared with every copy (see
        # known_solution): the polish need not solve its leaves' LPs once more.
        self._solutions = (_Solutions(Phi.shape[0], K * n_out)
                           if self.engine == "highs" and uses_interior_point(Phi.shape[0], K) else None)
        # The models are built at their first solve: a leaf LP of no samples and no
        # prediction bounds needs none (solve), and at 10^4 x 231 one costs a few tenths.
        self._model_spec = (model, lp_Phi, lp_Y, lower, upper, bounds, bound_Phi, lp_side)
        self._models = None
        # No samples: the LP is min lambda_m |c|_1 within the coefficient bounds, whose
        # optimum is c = 0 when those hold 0 and no prediction bound applies.
        self._empty_is_zero = (prediction_bounds is None and bool(np.all(lower <= 0))
                               and bool(np.all(upper >= 0)))
        self.n_solves = 0

    @property
    def _lps(self):
        """The per-output models (:class:`_OutputLP` or :class:`_CompiledOutputLP`)."""
        if self._models is None:
            model, Phi, Y, lower, upper, bounds, bound_Phi, side = self._model_spec
            self._models = [
                model(Phi, Y[:, o], self.output_weight[o], (lower[o], upper[o]),
                      self.lp_scale * self.coef_penalty, bounds[o], bound_Phi,
                      None if side is None else side[:, o])
                for o in range(Y.shape[1])
            ]
        return self._models

    def copy(self, rows=None):
        """An independent model of the same leaf LP (same data, its own HiGHS models).

        For a second thread: the arrays are shared, not copied, so memory
        grows by the HiGHS models only. Its lazily generated prediction-bound
        columns start empty, which leaves every optimum unchanged.

        ``rows`` (training-sample indices): the models hold only these
        samples' ``alpha`` columns, for leaves within them (a node's
        children). The costs are the same LP's (same weights and scale, the
        prediction bounds on every training sample), while every simplex
        iteration prices ``len(rows)`` columns instead of ``n_samples``: at
        10^5 samples that is most of a leaf LP's time. :meth:`solve` refuses
        a sample outside ``rows``.
        """
        if rows is None:
            copy = LeafProblem(*self._args, rows=self.rows, engine=self.engine)
        else:
            copy = LeafProblem(*self._args, rows=rows)  # its own engine, for its size
        if copy._solutions is not None and self._solutions is not None:
            copy._solutions = self._solutions  # the same LP: one memory (known_solution)
        return copy

    def known_solution(self, samples):
        """``(cost, coef)`` of the last :meth:`solve` of this leaf LP (or of a :meth:`copy`) on
        the set ``samples``, or ``None`` if it is not remembered.

        Wide problems only (HiGHS models of the interior point's size,
        :func:`uses_interior_point`, on all training samples), where one LP costs a
        second or more: the last :data:`SOLUTION_MEMORY_BYTES` worth of solves are kept,
        so that a solver can hand its final leaves' coefficients to the polish
        (:func:`~sktree_symbolic._polish.polish`) instead of their LPs being solved again.
        """
        if self._solutions is None:
            return None
        mask = np.zeros(self.Phi.shape[0], dtype=bool)
        mask[samples] = True
        return self._solutions.get(mask)

    def satisfies_bounds(self, coef, atol=1e-9):
        """Whether ``coef`` (n_outputs, n_basis) is feasible for this leaf LP: within the
        coefficient bounds and, on every training sample and constraint point, within
        the prediction bounds (to ``atol`` relative, as the lazily added bound columns)."""
        coef = np.asarray(coef, dtype=np.float64).reshape(self.n_outputs, self.Phi.shape[1])
        if np.any(coef < self.coef_lower - atol * np.maximum(1.0, np.abs(self.coef_lower))):
            return False
        if np.any(coef > self.coef_upper + atol * np.maximum(1.0, np.abs(self.coef_upper))):
            return False
        for o, lp in enumerate(self._lps):
            if lp.prediction_bounds is None:
                continue
            lo, hi = lp.prediction_bounds
            pred = lp.bound_Phi @ coef[o]
            if np.any(pred > hi + atol * max(1.0, abs(hi))) or np.any(pred < lo - atol * max(1.0, abs(lo))):
                return False
        return True

    def other_engine(self):
        """The same leaf LP on the other solver (HiGHS or the compiled kernel), or ``None``
        where only one is available."""
        from . import _simplex

        other = "highs" if self.engine == "compiled" else "compiled"
        if other == "compiled" and not (_simplex.AVAILABLE and self.Phi.shape[1] <= COMPILED_MAX_BASIS):
            return None
        return LeafProblem(*self._args, rows=self.rows, engine=other)

    def wants_own_rows(self, n_samples):
        """Whether a cold leaf LP on ``n_samples`` of this model's samples is better solved on a
        model of its own rows: a HiGHS model of the interior point's size
        (:func:`uses_interior_point`) holding more samples than that. The same LP, whose
        interior-point solve then works on those samples only, not on every column of the
        model."""
        held = self.Phi.shape[0] if self.rows is None else self.rows.size
        return (self.engine == "highs" and n_samples < held
                and uses_interior_point(held, self.Phi.shape[1]))

    def _second_opinion(self):
        """:meth:`other_engine`, made once, for LPs HiGHS fails on numerically (``None``
        where this is the compiled kernel, whose failures already went to HiGHS)."""
        if self.engine != "highs":
            return None
        if not hasattr(self, "_second"):
            self._second = self.other_engine()
        return self._second

    @property
    def n_outputs(self):
        return self.Y.shape[1]

    def solve(self, samples):
        """Best coefficients and cost of a leaf holding ``samples``.

        Parameters
        ----------
        samples : ndarray of int or bool mask
            The training samples in the leaf.

        Returns
        -------
        cost : float
            ``sum_o output_weight[o] * (sum_{i in S} w_i |y_io - Phi_i c_o|
            + lambda_m |c_o|_1)``, evaluated exactly from the returned
            coefficients (after :func:`clean_coef`).
        coef : ndarray of shape (n_outputs, n_basis)

        Raises
        ------
        ValueError
            If no coefficients within ``coef_bounds`` meet ``prediction_bounds``.
        """
        mask = np.zeros(self.Phi.shape[0], dtype=bool)
        mask[samples] = True
        if self.rows is not None:
            if np.count_nonzero(mask[self.rows]) != np.count_nonzero(mask):
                raise ValueError("This leaf LP holds the columns of its rows only: a leaf "
                                 "with samples outside them needs LeafProblem.copy() of all rows.")
        if self._empty_is_zero and not mask.any():
            return 0.0, np.zeros((self.n_outputs, self.Phi.shape[1]))
        compiled = self.engine == "compiled"
        if not compiled:
            w = np.where(mask, self.lp_weight, 0.0)
            if self.rows is not None:
                w = w[self.rows]
        coef = np.empty((self.n_outputs, self.Phi.shape[1]))
        for o, lp in enumerate(self._lps):
            status, c = lp.solve(mask, self.lp_weight, self._lp_rows) if compiled else lp.solve(w)
            self.n_solves += 1
            # the dual of an infeasible leaf LP is unbounded (or infeasible)
            if c is None and not ("nfeasible" in status or "nbounded" in status):
                # numerical trouble, not infeasibility: the other solver's answer
                second = self._second_opinion()
                if second is not None:
                    return second.solve(samples)
                raise ValueError(
                    f"HiGHS could not solve a leaf LP (status: {status}), also from scratch "
                    "and with presolve: the LP is numerically hard. Usual causes: a "
                    "coef_bound far above what the coefficients need, or features and "
                    "targets of very different magnitudes; lower coef_bound or rescale."
                )
            if c is None:
                raise ValueError(
                    f"The leaf problem has no solution (HiGHS status: {status}): no "
                    "coefficients within coef_bound keep every training prediction "
                    "within prediction_bounds. Widen prediction_bounds or coef_bound."
                )
            coef[o] = c if compiled else clean_coef(c, self.phi_scale, self.y_scale[o])
        if compiled:  # clean_coef and cost in one compiled pass
            cost = self._simplex.leaf_cost(*self._cost_args, np.flatnonzero(mask), coef,
                                           *self._cost_tail, COEF_ZERO_TOL)
            return cost, coef
        cost = self.cost(mask, coef)
        if self._solutions is not None:
            self._solutions.put(mask, cost, coef)
        return cost, coef

    def solve_cost(self, mask):
        """The cost of :meth:`solve` for the boolean sample mask ``mask`` (no coefficients).

        The leaf cache's path. On the compiled kernel with one output it is one
        compiled call (:func:`~sktree_symbolic._simplex.leaf_solve_cost`: the same
        solve and the same cost arithmetic as :meth:`solve`); whatever that call
        cannot finish (a prediction bound to add, a failure for HiGHS) and every
        other case goes through :meth:`solve`, from the state the call left.
        """
        if self.engine == "compiled" and len(self._lps) == 1 and self.rows is None:
            lp = self._lps[0]
            if not lp.handed_over and mask.dtype == np.bool_ and mask.shape[0] == self.Phi.shape[0]:
                lp.n_calls += 1
                a = lp.kernel_arrays(self.lp_weight, self._lp_rows)
                status, it, violated, cost = self._simplex.leaf_solve_cost(
                    *a[:9], mask, *a[9:], *self._cost_args, *self._cost_tail, COEF_ZERO_TOL)
                lp.iterations += it
                if cost == cost:  # not NaN: solved
                    self.n_solves += 1
                    return cost
                lp.n_calls -= 1  # solve() counts it again
        return self.solve(mask)[0]

    def last_dual(self):
        """The ``alpha`` part of the last solve's dual solution, per output.

        Returns
        -------
        alpha : ndarray of shape (n_outputs, n_samples)
            In the units of :meth:`cost` (the LP's ``lp_scale`` divided out),
            so ``|alpha[o, i]| <= sample_weight[i]`` on the last leaf's samples
            up to HiGHS's tolerance, 0 elsewhere. Any such point, restricted or
            extended to another sample set and clipped to its weights, gives a
            lower bound on that set's leaf cost
            (:func:`sktree_symbolic.solvers._search.dual_bound`).
        """
        n = self.Phi.shape[0]
        m = n if self.rows is None else self.rows.size
        alpha = np.array([lp.alpha(m) for lp in self._lps]) / self.lp_scale
        if self.rows is None:
            return alpha
        full = np.zeros((len(self._lps), n))
        full[:, self.rows] = alpha
        return full

    def cost(self, samples, coef):
        """Exact cost of the coefficients ``coef`` (n_outputs, n_basis) on ``samples``."""
        Phi, Y = self.Phi[samples], self.Y[samples]
        w = self.sample_weight[samples]
        err = w @ sided_error(Y - Phi @ coef.T, None if self.censored is None else self.censored[samples])
        l1 = np.abs(coef) @ self.coef_penalty
        return float(self.output_weight @ (err + l1))
