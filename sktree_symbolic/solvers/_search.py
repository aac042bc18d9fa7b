r"""The one search engine of ``method="exact"`` and ``method="greedy"``.

:class:`Search` is the branch-and-bound dynamic program whose mathematics is
in :mod:`sktree_symbolic.solvers.exact` (the recursion, its monotone bounds,
iterative deepening, the bisection of each feature's thresholds). It serves

* the exact search (all candidate thresholds: ``max_thresholds=None``);
* greedy's lookahead (``max_thresholds=K``: each feature's candidates at each
  node thinned to ``K`` quantiles, :func:`thin_thresholds`, so the result is
  the optimum :math:`T_K` over the thinned candidates);
* greedy's exact completion (all thresholds again, sharing the leaf cache).

Besides the search it holds what the two solvers share: the leaf-cost cache
(:class:`LeafCache`), the candidate thresholds (:func:`candidate_splits`),
the conversion of search trees to ``Split``/``Leaf`` nodes
(:func:`build_tree`), the evaluation of a start tree
(:func:`evaluate_start`), the depth rule (:func:`usable_depth`,
:func:`check_depth`) and the cost comparison (:func:`improves`).

Depth
-----
Every candidate split sends at least one distinct input each way, so a tree
on a set :math:`S` with :math:`u(S)` distinct inputs has at most
:math:`u(S) - 1` splits on any path: :math:`T(S, d) = T(S, \min(d, u(S) -
1))`. The search stores and looks up every subproblem at that clipped depth
(one entry for all the depths that have the same optimum), which is what
keeps a deep ``max_depth`` on few samples cheap.

Ties and determinism
--------------------
Costs are compared with :func:`improves`: a tree replaces the incumbent only
when cheaper by more than ``REL_TOL * |incumbent| + ABS_TOL``, and a gap or
threshold is pruned when its lower bound does not improve on the incumbent
in the same sense. So costs that differ by rounding only (a sample of weight
2 or the same sample twice, a leaf LP solved from another basis) are ties,
and a tie keeps the tree found first in the search order:

1. the leaf,
2. the shallower tree (iterative deepening: depth ``d - 1`` before ``d``),
   then the root split of that tree with deeper children,
3. features in increasing index,
4. for one feature, the thresholds in bisection order: the smallest and the
   largest candidate, then the midpoint of every gap, the lower gap first.

The order depends only on the data (the distinct input values and their
multiplicity do not enter it), so the returned tree is a function of the
problem, not of the path or of how the data were passed.

Options
-------
``solve_depth_one`` searches every depth-1 subproblem below the root to its
optimum the first time it is searched (the exact solver's default from depth
2 and 100 samples), ``solve_depth_two`` every depth-2 one (from depth 3 and 100
samples). ``dual_bounds`` bounds the leaves of depth-1 sweeps from
the duals of solved neighbouring sets (:class:`DualBounds`) without an LP;
valid, but off: it costs more leaf LPs and time than it saves
(docs/exact_vs_milp.md). ``hints`` (on) bounds a depth-1 child's sweep from above
by the cost of a neighbouring set's split; ``seeds`` (on) bounds its leaves from
below by the leaf costs of a subset's sweep (monotone costs), and, over every
candidate, a depth-2 child of a depth-3 node's sweep ``L_j`` (``R_j``) bounds its
depth-1 children from below by those of the depth-2 search of ``L_a`` (``R_b``),
the nearest searched child inside it (monotone optima,
:meth:`Search._compiled_depth_two`). None of them changes a returned tree.

Compiled code
-------------
Where the leaf LP is the compiled kernel's (:mod:`sktree_symbolic._simplex`),
every depth-1 subproblem below the root runs in one compiled call
(:func:`~sktree_symbolic.solvers._kernels.depth_one_sweep`: the sweeps below,
transcribed), and the leaf costs live in a compiled table with exact set keys
(:class:`~sktree_symbolic.solvers._kernels.LeafTable`) that :class:`LeafCache`
reads and fills too. Every depth-2 subproblem (the root's iterative deepening
excepted) runs in compiled calls as well
(:func:`~sktree_symbolic.solvers._kernels.depth_two_sweep`: its deepening, its
sweeps and its depth-1 children, the hints and the seeds of this sweep's own
records), with the depth-1 subproblems' entries in a compiled table
(:attr:`Search.memo1`) that :meth:`Search.solve` reads and fills too. The same
tree as the Python sweeps (``compiled=False``).

Time
----
The search reads one :class:`~sktree_symbolic._problem.Deadline` (the fit's
wall clock). Every subproblem and every leaf LP that is not cached first
checks it and raises :class:`SearchTimeout` once it has passed, so a search
returns within one leaf LP of the deadline (within :data:`KERNEL_LP_BUDGET` leaf
LPs where compiled code runs: it cannot read the clock, so each compiled call
stops after that many LPs, fewer near the deadline (:data:`KERNEL_CALL_SHARE`),
the clock is read, and the next call resumes); what
the root frame found so far
is kept in :attr:`Search.root_best`. Building the returned tree
(:func:`build_tree`) reads the cached leaf costs and re-solves only evicted
ones, without the deadline.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict

import numpy as np

from .._leaf import COEF_ZERO_TOL
from .._tree import Leaf, Split, goes_right, split_threshold

__all__ = ["MAX_SEARCH_DEPTH", "REL_TOL", "ABS_TOL", "DEFAULT_CACHE_SIZE", "DUAL_CACHE_FLOATS",
           "BOUND_SAFETY", "DualBounds", "SearchTimeout",
           "cutoff", "improves", "distinct_inputs", "usable_depth", "check_depth", "LRU", "LeafCache",
           "candidate_splits", "thin_thresholds", "bisection_order", "Entry", "Frame", "Search",
           "KeptRecords", "build_tree", "evaluate_start"]

MAX_SEARCH_DEPTH = 200
"""Largest effective depth (:func:`usable_depth`) the searches take. The
branch and bound recurses about two Python frames per level (a node, then one
of its children) and the tree builders one, so 200 levels stay well inside
Python's default recursion limit of 1000, with room for the caller's frames.
No search of that depth finishes anyway unless the data make it trivial."""

REL_TOL = 1e-9
"""Relative tolerance of every cost comparison of the searches (see :func:`improves`)."""

ABS_TOL = 1e-12
"""Absolute floor of the tolerance, in the scaled units of
:class:`~sktree_symbolic._problem.TreeProblem` (where the root leaf costs at most 1)."""

DEFAULT_CACHE_SIZE = 200_000
"""Default number of entries of each cache (leaf costs and subproblems)."""

DUAL_CACHE_FLOATS = 25_000_000
"""Floats (200 MB) the leaf cache may keep for the dual points of solved sets
(:class:`DualBounds`): at most this many divided by ``n_samples * n_outputs``
sets, and never fewer than 256."""

BOUND_SAFETY = 1e-12
"""Subtracted (relative to ``1 + |bound|``) from every dual bound: a margin for
the rounding of its sums, far below the search's tolerance :data:`REL_TOL`."""


KERNEL_LP_BUDGET = 1024
"""Leaf LPs a compiled depth-1 sweep (:mod:`~sktree_symbolic.solvers._kernels`) may solve
under a deadline before it hands its subproblem back to the Python sweeps, which read
the clock before every LP, and a compiled depth-2 call before it returns for the clock
to be read (:meth:`Search._compiled_depth_two`, which then resumes it): the kernels
cannot read it, so a search runs at most this many leaf LPs past its deadline on models
of at most 10 000 samples times basis functions, or fewer on larger models
(:data:`KERNEL_WORK_BUDGET`; ``_leaf.leaf_lp_engine``'s size rule gives the kernel models
of up to ``_leaf.COMPILED_MAX_WORK``)."""

KERNEL_WORK_BUDGET = 10_240_000
"""The same budget in samples times basis functions of the model, summed over a call's
leaf LPs: a model of more than 10 000 (the exact search's 10^4 x 7 took about 5 ms per LP
before the leaf LP's cost perturbation) gets fewer than :data:`KERNEL_LP_BUDGET` LPs per call,
so the search still stops within about a second of its deadline
(:meth:`Search.kernel_lp_budget`)."""

KERNEL_CALL_SHARE = 0.25
"""Share of the time left that one compiled call may take, once the search has timed its
compiled calls' leaf LPs (:meth:`Search.kernel_lp_budget`): near the deadline the budget
shrinks to this share of the time left over the measured seconds per LP, so that a call
started there ends about when the deadline passes, not a full budget of LPs (up to 2.7 s on
10^4 samples) after it."""


SEED_MIN_CANDIDATES = 48
"""Candidates a depth-2 sweep needs on its feature for its depth-1 children to be seeded
(``Search(seeds=True)``). Measured (docs/exact_scaling.md): with at most 32 candidates
per feature (the 200 x 2, 32-threshold family) the seeds' work per child cost more CPU
than the leaf LPs they saved (4.56 s against 3.87 s without, three problems twice); with
all of 200 samples' thresholds they paid (8.28 s against 10.37 s, two problems twice)."""

KEPT_SWEEPS = 4
"""Depth-2 sweeps whose children's records are kept for the sweeps of their supersets
(:meth:`Search._keep_sweep`)."""

RECORD_FLOATS = 2_500_000
"""Numbers (20 MB) of the depth-1 children's records one depth-2 sweep keeps
(:func:`_keep_record`): with :data:`KEPT_SWEEPS`, the seeds hold at most five times
this, whatever the size of the problem."""


TABLE_BYTES = 200_000_000
"""Largest size of the compiled kernels' leaf-cost table (:class:`LeafCache`): its slots
hold a sample set's bits and its cost."""


class SearchTimeout(Exception):
    """Raised inside a search when its deadline has passed."""


HINT_MARGIN = 1e-6
"""Relative margin of a hinted cost (:func:`hint_margin`)."""

HINT_ABS = 1e3 * ABS_TOL
"""Absolute margin of a hinted cost (:func:`hint_margin`)."""


def hint_margin(cost):
    """What is added to a hinted split's cost before the sweeps prune against it.

    A thousand times the comparison tolerance of :func:`improves`: what is pruned is
    worse than the hinted split by far more than a tie, so the splits within a tie of
    the optimum are all still evaluated and taken in the search order."""
    return HINT_MARGIN * abs(cost) + HINT_ABS


def cutoff(incumbent):
    """The cost a candidate must be below to improve on ``incumbent`` (:func:`improves`)."""
    if incumbent == np.inf:
        return np.inf
    return incumbent - (REL_TOL * abs(incumbent) + ABS_TOL)


def improves(cost, incumbent):
    """Whether ``cost`` beats ``incumbent`` by more than the tolerance.

    ``cost < incumbent - (REL_TOL * |incumbent| + ABS_TOL)`` (any finite cost
    improves on ``inf``): two trees whose costs differ by rounding only are a
    tie, and a tie keeps the incumbent (the tree found first in the search
    order, module docstring).
    """
    return cost < cutoff(incumbent)


def distinct_inputs(X):
    """Number of distinct rows of ``X`` (the distinct training inputs)."""
    X = np.asarray(X)
    if X.shape[0] == 0:
        return 0
    return int(np.unique(X, axis=0).shape[0])


def usable_depth(X, max_depth):
    """``min(max_depth, u - 1)`` for ``u`` distinct rows of ``X`` (module docstring).

    The optimum of depth ``max_depth`` is that of this depth (an exact
    reduction), so the searches run at it.
    """
    return int(min(int(max_depth), max(distinct_inputs(X) - 1, 0)))


def check_depth(problem, method):
    """Raise ``ValueError`` when ``problem.max_depth`` is more than ``method`` can search.

    Parameters
    ----------
    problem : TreeProblem
    method : str
        The method's name, for the message.

    Returns
    -------
    depth : int
        The depth the search runs at (:func:`usable_depth`).

    Raises
    ------
    ValueError
        If :func:`usable_depth` exceeds :data:`MAX_SEARCH_DEPTH`.
    """
    depth = usable_depth(problem.X, problem.max_depth)
    if depth > MAX_SEARCH_DEPTH:
        u = distinct_inputs(problem.X)
        raise ValueError(
            f"max_depth={problem.max_depth} is more than method={method!r} can search: on "
            f"this data ({u} distinct training inputs) a tree can use up to {u - 1} levels, "
            f"and the search takes at most {MAX_SEARCH_DEPTH}. Set max_depth <= "
            f"{MAX_SEARCH_DEPTH} (the largest depth usable here)."
        )
    return depth


def _set_key(mask):
    """A compact hashable key of a sample set (one bit per training sample)."""
    return np.packbits(mask).tobytes()


class LRU:
    """A dictionary that forgets its least recently used entry beyond ``maxsize``."""

    def __init__(self, maxsize):
        self.maxsize = int(maxsize)
        self.data = OrderedDict()
        self.evictions = 0
        # Greedy's threads share one table (LeafCache.for_thread); a get's
        # move_to_end must not race another thread's eviction.
        self.lock = threading.Lock()

    def get(self, key):
        with self.lock:
            value = self.data.get(key)
            if value is not None:
                self.data.move_to_end(key)
            return value

    def put(self, key, value):
        with self.lock:
            self.data[key] = value
            self.data.move_to_end(key)
            if len(self.data) > self.maxsize:
                self.data.popitem(last=False)
                self.evictions += 1

    def __len__(self):
        return len(self.data)


class LeafCache:
    """Leaf costs by sample set, computed with a shared ``LeafProblem``.

    Only the cost is kept (the estimator re-solves the final leaves for their
    coefficients), so an entry is a key of ``n_samples / 8`` bytes and a float.

    Parameters
    ----------
    leaf_problem : LeafProblem
        The leaf LP of the training set.
    maxsize : int
        Largest number of cached sample sets.

    Attributes
    ----------
    n_solves, n_hits : int
        Leaf LPs solved and cache hits.
    progress : Progress or None
        The ``verbose`` log (:mod:`~sktree_symbolic.solvers._progress`),
        told of every cost; ``None`` (the default): nothing is printed.
    shared : SharedCosts or None
        In a worker process of the parallel search
        (:mod:`~sktree_symbolic.solvers._parallel`): the costs the other
        workers solved, read before an LP and told of every LP solved here.
    """

    def __init__(self, leaf_problem, maxsize=DEFAULT_CACHE_SIZE, keep_duals=False):
        self.leaf_problem = leaf_problem
        self.cache = LRU(maxsize)
        self.n_solves = 0
        self.n_hits = 0
        self.progress = None
        self.shared = None
        # The dual points of recently solved sets (DualBounds): n_outputs * n
        # floats each, so fewer of them than costs.
        self.keep_duals = keep_duals
        n = leaf_problem.Phi.shape[0] * max(leaf_problem.Y.shape[1], 1)
        self.duals = LRU(max(256, min(maxsize, DUAL_CACHE_FLOATS // max(n, 1))))
        # The compiled kernels' table of the same costs (solvers/_kernels.py), where the
        # leaf LP is the compiled one: the depth-1 sweeps read and fill it, and so does
        # cost() below, so both sides see every cost.
        self.table = None
        if (getattr(leaf_problem, "engine", None) == "compiled" and leaf_problem.rows is None
                and leaf_problem.Y.shape[1] == 1):
            from . import _kernels

            if _kernels.AVAILABLE:
                # At most ``maxsize`` entries, as the LRU (cleared at half of its slots).
                words = max(1, (leaf_problem.Phi.shape[0] + 63) // 64)
                slots = min(2 * int(maxsize), TABLE_BYTES // (8 * words + 9))
                self.table = _kernels.LeafTable(leaf_problem.Phi.shape[0], max(slots, 4))
        self._table_dropped = 0

    def for_thread(self, rows=None):
        """A cache on the same cost table with its own copy of the leaf LP.

        A HiGHS model must not be solved by two threads at once, the cost
        table can be shared (it is locked): a set one thread solved is a hit
        for every other. The copy's ``n_solves`` and ``n_hits`` count its
        own work only; it keeps no dual points. ``rows``: its LP holds only
        these samples (``LeafProblem.copy``), for the leaves within them.
        """
        view = LeafCache.__new__(LeafCache)
        view.__dict__.update(self.__dict__)
        view.leaf_problem = self.leaf_problem.copy(rows)
        view.n_solves = view.n_hits = 0
        view.keep_duals = False
        view.table = None  # not thread-safe; the locked table stays shared
        return view

    def count_table_evictions(self):
        """Add the costs the compiled table forgot since the last call to ``cache.evictions``
        (the ``leaf_cache_evictions`` of the exact search's report counts both)."""
        dropped = self.table.dropped
        self.cache.evictions += dropped - self._table_dropped
        self._table_dropped = dropped

    def cost(self, mask, key=None, deadline=None):
        """``l(S)`` for the boolean sample mask ``mask``.

        An LP that is not cached raises :class:`SearchTimeout` instead when
        ``deadline`` (a :class:`~sktree_symbolic._problem.Deadline`) has
        passed; ``None`` solves it whatever the time (the bounded work of
        building a returned tree).
        """
        key = _set_key(mask) if key is None else key
        value = self.cache.get(key)
        if value is None and self.table is not None:
            value = self.table.get(mask)  # solved in a compiled sweep
            if value is not None:
                self.cache.put(key, value)
        if value is None and self.shared is not None:
            value = self.shared.get(key)  # solved by another worker
            if value is not None:
                self.cache.put(key, value)
        if value is not None:
            self.n_hits += 1
            if self.progress is not None:
                self.progress.leaf(hit=True)
            return value
        if deadline is not None and deadline.expired():
            raise SearchTimeout
        if self.keep_duals:
            value, coef = self.leaf_problem.solve(mask)
        else:
            value = self.leaf_problem.solve_cost(mask)
        if self.shared is not None:
            self.shared.put(key, value)
        self.n_solves += 1
        if self.progress is not None:
            self.progress.leaf(hit=False)
        self.cache.put(key, value)
        if self.table is not None:
            self.table.put(mask, value)
            self.count_table_evictions()
        if self.keep_duals:
            self.duals.put(key, (mask, coef, self.leaf_problem.last_dual()))
        return value


class DualBounds:
    r"""Lower bounds on leaf costs without an LP, from the dual of a neighbouring set.

    For one output, any :math:`\alpha` with :math:`|\alpha_i| \le w_i` on a
    set :math:`S` (0 elsewhere) and :math:`r = \Phi^T \alpha` bounds the leaf
    cost from below (weak duality of the leaf LP without its prediction-bound
    rows, which only raise the minimum):

    .. math::

        \ell(S) \ge \sum_i \alpha_i y_i - \sum_k \big(c^{ub}_k \max(r_k - \lambda_k, 0)
            + (-c^{lb}_k) \max(-r_k - \lambda_k, 0)\big),

    since :math:`w_i |y_i - \Phi_i c| \ge \alpha_i (y_i - \Phi_i c)` and the
    minimum over the box of :math:`\lambda_k |c_k| - r_k c_k` is the
    subtracted term (``c^lb <= 0 <= c^ub``); outputs add with their weights.
    The leaf cost the search uses is evaluated from coefficients within the
    box, so it is at least this.

    The point: the optimal dual :math:`\alpha'` of a solved set :math:`S'`
    (``LeafProblem.last_dual``), written as :math:`w_i\,\mathrm{sign}(y_i -
    \Phi_i c')` off its basic samples :math:`B` (those strictly inside their
    bounds) and its own values on :math:`B`. A set :math:`S` that differs
    from :math:`S'` by the samples :math:`D` gets :math:`w_i\,\mathrm{sign}(y_i
    - \Phi_i c')` on the added ones, 0 on the removed ones, and then the
    basic values move by :math:`\delta = -(\Phi_B^T)^+ e` (clipped to their
    bounds, 0 for removed basic samples) to undo the change :math:`e` of
    :math:`r`. Without clipping the bound is :math:`\ell(S') \pm \sum_{i \in D}
    w_i |y_i - \Phi_i c'|` (the first step of a dual simplex); with it, it is
    weaker but still valid, because the point stays feasible whatever the
    repair does. Along one feature's sorted samples the sets of a sweep are
    nested, so one call gives the bounds of every prefix of the changes with
    cumulative sums: one pass over the changed rows, no LP.
    """

    def __init__(self, leaf_problem):
        self.Phi = leaf_problem.Phi
        self.Y = leaf_problem.Y
        self.w = np.asarray(leaf_problem.sample_weight, dtype=np.float64)
        self.output_weight = leaf_problem.output_weight
        self.penalty = np.asarray(leaf_problem.coef_penalty, dtype=np.float64)
        self.lower = np.asarray(leaf_problem.coef_lower, dtype=np.float64)
        self.upper = np.asarray(leaf_problem.coef_upper, dtype=np.float64)
        self.n_calls = 0

    def point(self, mask, coef, alpha):
        """The dual point of a solved set (see the class docstring), one tuple per output."""
        w = np.where(mask, self.w, 0.0)
        out = []
        for o in range(self.Y.shape[1]):
            a = w * np.sign(self.Y[:, o] - self.Phi @ coef[o])
            given = np.clip(alpha[o], -w, w)
            basic = np.flatnonzero(mask & (np.abs(given) < w * (1.0 - 1e-7)))
            a[basic] = given[basic]
            pinv = (np.linalg.pinv(self.Phi[basic].T) if basic.size
                    else np.zeros((0, self.Phi.shape[1])))
            out.append((coef[o], basic, a, float(a @ self.Y[:, o]), self.Phi.T @ a, pinv))
        return out

    def value(self, o, val, r):
        """The bound of output ``o`` for dual objective parts ``val`` (t,) and ``r`` (t, K).

        The better of the point itself and the point scaled by the largest
        ``s <= 1`` with ``|s r_k| <= lambda_k`` (no box term at all: the one
        finite choice when a coefficient bound is infinite and ``r`` is past
        the penalty by rounding only).
        """
        over = r - self.penalty
        under = -r - self.penalty
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            h = (np.where(over > 0, self.upper[o] * over, 0.0)
                 + np.where(under > 0, -self.lower[o] * under, 0.0)).sum(axis=-1)
            scale = np.minimum(1.0, np.where(np.abs(r) > self.penalty,
                                             self.penalty / np.abs(r), 1.0).min(axis=-1))
        return np.maximum(val - h, scale * val)

    def along(self, point, seq, add):
        """Bounds of the sets after the first ``t`` changes ``seq``, ``t = 0..len(seq)``.

        Parameters
        ----------
        point : list
            :meth:`point` of the solved set.
        seq : ndarray of int
            Samples added to it (``add=True``; none of them in it) or removed
            from it (``add=False``; all of them in it), in this order.

        Returns
        -------
        bounds : ndarray of shape (len(seq) + 1,)
        """
        self.n_calls += 1
        Phi, w = self.Phi[seq], self.w[seq]
        steps = seq.size + 1
        total = np.zeros(steps)
        for o, (coef, basic, a_set, base_val, base_r, pinv) in enumerate(point):
            y = self.Y[seq, o]
            lo, hi = -self.w[basic] - a_set[basic], self.w[basic] - a_set[basic]
            if add:
                a = w * np.sign(y - Phi @ coef)
                gone = None
            else:
                # A removed sample takes its value with it (the point's own
                # values, not recomputed signs, so the sums stay exact); a
                # removed basic sample is no longer moved.
                a = -a_set[seq]
                where = np.searchsorted(basic, seq)
                hit = where < basic.size
                hit[hit] = basic[where[hit]] == seq[hit]
                gone = np.zeros((steps, basic.size), dtype=bool)
                gone[np.flatnonzero(hit) + 1, where[hit]] = True
                gone = np.logical_or.accumulate(gone, axis=0)
            V = np.concatenate([[0.0], np.cumsum(a * y)])
            E = np.vstack([np.zeros((1, Phi.shape[1])), np.cumsum(a[:, None] * Phi, axis=0)])
            if add:
                # Added samples may enter at a fraction theta of their value:
                # the bound is concave in theta, with kinks where a component
                # of r (after the repair, unclipped) reaches its penalty; try
                # theta = 1 and every kink (each try is a feasible point).
                q = E - (E @ pinv.T) @ self.Phi[basic]
                with np.errstate(divide="ignore", invalid="ignore"):
                    kink = (np.sign(q) * self.penalty - base_r) / q
                kink = np.where(np.isfinite(kink) & (kink > 0) & (kink < 1), kink, 1.0)
                theta = np.column_stack([np.ones(steps), kink])  # (steps, K + 1)
            else:
                theta = np.ones((steps, 1))
            Et = theta[:, :, None] * E[:, None, :]  # (steps, tries, K)
            d = -Et @ pinv.T
            if gone is None:
                d = np.clip(d, lo, hi)
            else:
                d = np.clip(d, np.where(gone, 0.0, lo)[:, None, :], np.where(gone, 0.0, hi)[:, None, :])
            val = base_val + theta * V[:, None] + d @ self.Y[basic, o]
            r = base_r + Et + d @ self.Phi[basic]
            total += self.output_weight[o] * self.value(o, val, r).max(axis=1)
        return total - BOUND_SAFETY * (1.0 + np.abs(total))


def candidate_splits(x_node):
    """Candidate thresholds of one feature among a node's samples.

    Parameters
    ----------
    x_node : ndarray of shape (m,)
        The feature's values at the node's samples, sorted increasingly.

    Returns
    -------
    thresholds : ndarray of shape (n_candidates,)
        Midpoints between consecutive distinct values, increasing; each is
        strictly above the value below it and at most the value above it, so
        :func:`~sktree_symbolic._tree.goes_right` separates them.
    n_left : ndarray of int, shape (n_candidates,)
        Number of the node's samples that go left at each threshold (the
        left set is ``x_node[:n_left]``).
    """
    x_node = np.asarray(x_node, dtype=np.float64)
    n_left = np.flatnonzero(x_node[1:] > x_node[:-1]) + 1
    lo, hi = x_node[n_left - 1], x_node[n_left]
    return split_threshold(lo, hi), n_left


def thin_thresholds(n_candidates, max_thresholds):
    """Indices of at most ``max_thresholds`` candidates, evenly spread (quantiles).

    ``None`` keeps them all. The first and last candidates are always kept.
    """
    if max_thresholds is None or n_candidates <= max_thresholds:
        return np.arange(n_candidates)
    return np.unique(np.linspace(0, n_candidates - 1, max_thresholds).round().astype(np.intp))


class Entry:
    """A solved or bounded subproblem: ``T(S, d) >= lb``; ``cost``/``tree`` when solved."""

    __slots__ = ("lb", "cost", "tree")

    def __init__(self, lb, cost=None, tree=None):
        self.lb, self.cost, self.tree = lb, cost, tree


# A tree during the search is ``None`` (a leaf) or ``(feature, threshold, left, right)``.


def bisection_order(m):
    """The order in which :meth:`Search.sweep` evaluates ``m`` thresholds (indices).

    The smallest and the largest, then the midpoint ``(a + b) // 2`` of every
    gap ``(a, b)`` between two evaluated thresholds, depth first, the lower gap
    first. Pruning only skips parts of it, so it is the search's tie order
    along one feature (module docstring), and a contiguous run of it is a
    piece of the root's parallel search.
    """
    if m <= 0:
        return np.zeros(0, dtype=np.intp)
    order = [0, m - 1] if m > 1 else [0]
    stack = [(0, m - 1)]
    while stack:
        a, b = stack.pop()
        if b - a >= 2:
            j = (a + b) // 2
            order.append(j)
            stack += [(j, b), (a, j)]
    return np.asarray(order, dtype=np.intp)


class Frame:
    """The incumbent of one node's search (:meth:`Search.solve`).

    Attributes
    ----------
    best, tree :
        The cheapest tree found for the node (at first its leaf: ``tree=None``).
    bound : float
        What a split must improve on: ``min(ub, best)``.
    split_lb : float
        Smallest lower bound of the splits not taken.
    hint_bound : float
        A cost some split of the node is known to reach, plus :func:`hint_margin`
        (:meth:`Search.solve`'s ``hint``; ``inf``: none).
    """

    def __init__(self, search, ub, best, is_root):
        self.search, self.ub, self.is_root = search, ub, is_root
        self.best, self.tree = best, None
        self.bound = min(ub, best)
        self.split_lb = np.inf
        self.hint_bound = np.inf

    @property
    def prune(self):
        """What a gap or threshold's lower bound must improve on not to be discarded:
        ``min(bound, hint_bound)``. Takes compare with :attr:`bound` only; what the hint
        discards is worse than the optimum by more than :func:`hint_margin`, far more
        than a tie, so the tree returned is the one found without the hint."""
        return min(self.bound, self.hint_bound)

    def take(self, cost, tree):
        """The one place an improving tree becomes the node's incumbent."""
        self.best, self.tree = cost, tree
        self.bound = min(self.ub, cost)
        if self.is_root:
            self.search.offer_root(cost, tree)


class Search:
    """The branch-and-bound dynamic program (:mod:`~sktree_symbolic.solvers.exact`).

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features)
        Training inputs (thresholds are midpoints of their values).
    leaf_problem : LeafProblem
        The leaf LP; it defines the leaf costs.
    split_penalty : float
        Cost of one branching node.
    max_thresholds : int or None, default=None
        Thinning: candidate thresholds per feature and node kept
        (:func:`thin_thresholds`); ``None`` keeps them all (the exact search).
    deadline : Deadline or None, default=None
        The fit's clock; past its end the search raises :class:`SearchTimeout`.
    cache_size : int, default=DEFAULT_CACHE_SIZE
        Entries of the subproblem cache and (unless ``leaves`` is given) of
        the leaf cache.
    leaves : LeafCache or None, default=None
        A leaf cache to share (leaf costs do not depend on the thinning).
    dual_bounds : bool, default=False
        In depth-1 subproblems, bound the leaves of every threshold of a gap
        from the duals of the gap's ends (:class:`DualBounds`, no LP),
        discard the gap when no threshold can improve, and skip a leaf LP
        when its bound alone decides. Off by default: slower, with *more*
        leaf LPs in all (a skipped LP's exact cost is information the later,
        looser re-solves of the same subproblems then lack;
        docs/exact_vs_milp.md). The optimum is the same either way.
    solve_depth_one : bool, default=False
        Search every depth-1 subproblem (one split, two leaves; not the root)
        to its optimum whatever the caller's bound, so that it is searched
        once: a later query with a larger bound then finds its cost, instead
        of searching it again from a lower bound that only said "not below
        the earlier bound". Pays when depth-1 subproblems are queried again
        and again (trees of depth 3 and more), and at a depth-2 root of many
        samples, whose gap bound ``lambda_c + T(L_a, 1) + T(R_b, 1)`` is then made
        of optima (docs/exact_scaling.md); costs LPs on small sets
        (docs/exact_vs_milp.md). The optimum is the same either way.
    solve_depth_two : bool, default=False
        The same for every depth-2 subproblem below the root: searched to its optimum
        whatever the caller's bound, so that a depth-3 node's gap bound ``lambda_c +
        T(L_a, 2) + T(R_b, 2)`` is made of optima, not of "not below the caller's
        bound" (which closes only the query it answered), and a later query finds the
        cost (docs/exact_scaling.md). The optimum is the same either way.
    progress : Progress or None, default=None
        The ``verbose`` log (:mod:`~sktree_symbolic.solvers._progress`),
        attached to the leaf cache, so every search sharing that cache
        reports to it: leaf LPs, the root's incumbents, and a search of the
        whole tree (``solve(..., is_root=True)``) its lower bound. ``None``
        keeps the cache's (none unless set).
    compiled : bool, default=True
        Search depth-1 subproblems below the root in one compiled call each
        (:func:`~sktree_symbolic.solvers._kernels.depth_one_sweep`, the same
        sweeps in the same order) where the leaf LP is the compiled kernel's;
        ``False``: always the Python sweeps. The same tree either way.
    depth_two : bool, default=True
        With ``compiled``, search every depth-2 subproblem in compiled calls too
        (:func:`~sktree_symbolic.solvers._kernels.depth_two_sweep`: its deepening, its
        sweeps, its depth-1 children; the root's deepening stays here). ``False``: the
        depth-1 subproblems only (the engine before it). The same tree either way.
    hints : bool, default=True
        Bound every depth-1 child of a sweep (not the root) from above by the cost on
        it of the last depth-1 child's split on each side (:meth:`solve`'s ``hint``:
        a neighbouring set's optimal split is near-optimal here too), so that its
        sweep discards from the start what a late incumbent would have. About a third
        fewer leaf LPs on the depth-3 family of benchmarks/exact_scaling.py
        (docs/exact_scaling.md). The same tree either way.
    root_pass : bool, default=True
        At a root of depth 3 or more where :func:`._root_pass.applies`, bound every
        feature's splits best-first before the sweeps (:mod:`~._root_pass`), so that
        the proven bound rises early; the sweeps skip the features it rules out. The
        same tree either way.

    Attributes
    ----------
    root_best : (float, tree) or None
        The best tree the root frame has found (kept outside the recursion,
        so that a time-out can return it).
    thinned : bool
        Some node had more candidates than ``max_thresholds``; if not, every
        result of this search is exact for the full problem.
    n_subproblems : int
        Subproblems searched (not answered from the cache).
    root_sweep : RootSweep or None
        Set by the exact solver with ``n_jobs > 1``: the root's last sweep
        in worker processes (:mod:`~sktree_symbolic.solvers._parallel`);
        ``None``: every sweep runs here.
    """

    def __init__(self, X, leaf_problem, split_penalty, *, max_thresholds=None, deadline=None,
                 cache_size=DEFAULT_CACHE_SIZE, leaves=None, dual_bounds=False,
                 solve_depth_one=False, progress=None, compiled=True, hints=True, seeds=True,
                 depth_two=True, solve_depth_two=False, root_pass=True):
        self.X = np.asarray(X, dtype=np.float64)
        self.root_pass = root_pass
        self.n = self.X.shape[0]
        self.split_penalty = float(split_penalty)
        self.max_thresholds = max_thresholds
        self.deadline = deadline
        self.leaves = LeafCache(leaf_problem, cache_size) if leaves is None else leaves
        if progress is not None:
            self.leaves.progress = progress
        # LP-free bounds of the leaves of depth-1 subproblems (DualBounds):
        # they need the duals of the sets solved.
        # Their dual point assumes two-sided errors: off for censored targets (clip_bounds).
        censored = getattr(leaf_problem, "censored", None) is not None
        self.duals = DualBounds(leaf_problem) if dual_bounds and not censored else None
        if dual_bounds:
            self.leaves.keep_duals = True
        self.skip_leaves = dual_bounds
        self.solve_depth_one = solve_depth_one
        self.solve_depth_two = solve_depth_two
        self.n_gap_prunes = 0  # gaps discarded by dual bounds
        self.n_leaf_skips = 0  # leaf LPs not solved because a dual bound decided
        self.memo = LRU(cache_size)
        # A stable sort per feature: a node's samples in feature order are a
        # filter of it, which keeps equal values in a fixed (index) order.
        self.order = [np.argsort(self.X[:, f], kind="stable") for f in range(self.X.shape[1])]
        self.splittable = [f for f in range(self.X.shape[1]) if np.ptp(self.X[:, f]) > 0]
        # Distinct input of each sample, for the depth clip (module docstring).
        self.input_id = (np.unique(self.X, axis=0, return_inverse=True)[1].ravel()
                         if self.n else np.zeros(0, dtype=np.intp))
        self.all_distinct = np.unique(self.input_id).size == self.n
        self.n_subproblems = 0
        self.thinned = False
        self.root_best = None
        # The parallel search of the root's splits (solvers/_parallel.py), or None.
        self.root_sweep = None
        self.compiled = compiled
        self._mask_buf = None  # scratch of the compiled depth-1 sweeps
        self._kernel_seconds = 0.0  # the compiled calls' wall time and leaf LPs (kernel_lp_budget)
        self._kernel_lps = 0
        self.use_hints = hints
        self.hints = [None, None]  # the last depth-1 child's split, left and right (split_at)
        self.n_hints = 0  # depth-1 subproblems whose hint bounded them
        self.parent_hint = None  # the depth-2 node's best depth-1 split, for its children
        self.use_seeds = seeds
        self.last_record = None  # the last compiled depth-1 sweep's record (subset_seeds)
        self.last_record2 = None  # the last compiled depth-2 search's record (_compiled_depth_two)
        self.n_seeded_two = 0  # depth-2 searches seeded by a subset's record
        self.n_seed_decided = 0  # of them, decided by the seeds alone
        self.n_deep_seeded = 0  # of them, whose deepening's depth-1 sweep was offered seeds too
        self.sweeps = []  # recent depth-2 sweeps' records (_keep_sweep)
        # The compiled sweeps' layout of the features (_kernels.node_layout).
        self._order_array = (np.array(self.order, dtype=np.int64) if self.order
                             else np.zeros((0, self.n), dtype=np.int64))
        self._features = np.array(self.splittable, dtype=np.int64)
        self._position = {f: i for i, f in enumerate(self.splittable)}
        # The depth-1 subproblems, where the compiled depth-2 sweeps can run: a compiled table
        # (_kernels.SubproblemTable) read and filled by them and by solve() alike, in place of
        # the memo's depth-1 entries, so both sides see every entry.
        self.memo1 = None
        self._memo1_dropped = 0
        self.depth_two = depth_two
        self.n_depth_two = 0  # compiled calls of depth_two_sweep
        self.n_kernel_stops = 0  # compiled depth-1 sweeps run again after their LP budget
        if compiled and self.leaves.table is not None:
            from . import _kernels

            words = max(1, (self.n + 63) // 64)
            slots = min(2 * int(cache_size), TABLE_BYTES // (8 * words + 8 * _kernels.ENTRY_WIDTH + 1))
            self.memo1 = _kernels.SubproblemTable(self.n, max(slots, 4))
        self._member = None  # scratch of the compiled depth-2 sweeps

    @property
    def progress(self):
        """The ``verbose`` log of the shared leaf cache, or ``None``."""
        return self.leaves.progress

    # ------------------------------------------------------------- helpers
    def mask(self, rows):
        """The boolean mask of the sample indices ``rows``."""
        mask = np.zeros(self.n, dtype=bool)
        mask[rows] = True
        return mask

    def leaf_cost(self, mask, timed=True):
        """``l(S)`` from the shared :class:`LeafCache`; ``timed=False`` ignores the deadline."""
        return self.leaves.cost(mask, deadline=self.deadline if timed else None)

    def effective_depth(self, mask, depth):
        """``min(depth, u(S) - 1)`` (module docstring); depths below 2 are kept as they are."""
        if depth < 2:
            return depth
        if self.all_distinct:
            u = int(np.count_nonzero(mask))
        else:
            u = np.unique(self.input_id[mask]).size
        return min(depth, max(u - 1, 0))

    def key(self, mask, depth):
        """The cache key of ``T(S, depth)``."""
        return _set_key(mask), self.effective_depth(mask, depth)

    def check_time(self):
        """Raise :class:`SearchTimeout` if the deadline has passed."""
        if self.deadline is not None and self.deadline.expired():
            raise SearchTimeout

    improves = staticmethod(improves)
    """The searches' tie rule (:func:`improves`), for the passes that take a search
    (:mod:`~._root_pass`) without importing this module."""

    def offer_root(self, cost, tree):
        """Keep ``(cost, tree)`` as the root's incumbent if it improves on it."""
        if self.root_best is None or improves(cost, self.root_best[0]):
            self.root_best = (cost, tree)
            if self.leaves.progress is not None:
                self.leaves.progress.incumbent(cost)

    def candidates(self, mask, feature, thin=True, mark=True):
        """The node's samples in ``feature`` order, its thresholds and left sizes.

        ``thin=False`` gives every candidate whatever ``max_thresholds`` is.
        ``mark=False`` leaves :attr:`thinned` as it is (a look, not a search).
        """
        rows = self.order[feature][mask[self.order[feature]]]
        thresholds, n_left = candidate_splits(self.X[rows, feature])
        if thin and self.max_thresholds is not None:
            keep = thin_thresholds(thresholds.size, self.max_thresholds)
            if keep.size < thresholds.size:
                self.thinned = self.thinned or mark
                thresholds, n_left = thresholds[keep], n_left[keep]
        return rows, thresholds, n_left

    def lower_bound(self, mask, depth):
        """The best bound known for ``T(S, depth)`` without solving anything."""
        entry = self._memo_get(self.key(mask, depth), mask)
        return 0.0 if entry is None else entry.lb

    def _memo_get(self, key, mask, peek=False):
        """The memo's :class:`Entry` of ``key`` (the set ``mask``), or ``None``; depth-1
        entries from :attr:`memo1` where there is one. ``peek``: the LRU's order is kept."""
        if key[1] == 1 and self.memo1 is not None:
            row = self.memo1.get(mask)
            if row is None:
                return None
            cost = None if row[1] != row[1] else float(row[1])
            tree = None if cost is None or row[2] < 0 else (self.splittable[int(row[2])], float(row[3]),
                                                            None, None)
            return Entry(float(row[0]), cost, tree)
        return self.memo.data.get(key) if peek else self.memo.get(key)

    def _memo_put(self, key, mask, entry):
        """Store ``entry`` for ``key`` (the set ``mask``); depth-1 ones in :attr:`memo1`."""
        if key[1] == 1 and self.memo1 is not None:
            tree = entry.tree
            self.memo1.put(mask, (entry.lb, np.nan if entry.cost is None else entry.cost,
                                  -1.0 if tree is None else self._position[tree[0]],
                                  0.0 if tree is None else tree[1]))
            self._count_memo1_evictions()
            return
        self.memo.put(key, entry)

    def _count_memo1_evictions(self):
        """Add the entries :attr:`memo1` forgot since the last call to ``memo.evictions``."""
        dropped = self.memo1.dropped
        self.memo.evictions += dropped - self._memo1_dropped
        self._memo1_dropped = dropped

    def memo_items(self):
        """Every stored subproblem as ``((set key, depth), Entry)`` (tests)."""
        yield from list(self.memo.data.items())
        if self.memo1 is not None:
            for mask, _ in self.memo1.entries():
                yield (_set_key(mask), 1), self._memo_get((None, 1), mask)

    # -------------------------------------------------------------- search
    def solve(self, mask, depth, ub=np.inf, is_root=False, lb=0.0, hint=None, subset=None):
        """``T(S, depth)`` if it improves on ``ub``, else a lower bound that does not.

        Returns an :class:`Entry`: solved when ``entry.cost`` is not ``None``
        (then ``improves(entry.cost, ub)``), else ``entry.lb`` with ``not
        improves(entry.lb, ub)``. ``is_root`` offers every tree found to
        :attr:`root_best`. ``lb`` is a lower bound of a leaf's cost known to
        the caller (a dual bound): a leaf (depth 0) that it proves not to
        improve on ``ub`` is not solved, unless its cost is cached.
        ``hint`` is a list of splits ``(feature, threshold)`` of neighbouring
        sets (for a depth-1 subproblem, not the root): their cost on ``mask``
        bounds the optimum from above, and the sweeps discard what cannot
        come within :func:`hint_margin` of it (``Frame.prune``). Not taken as
        incumbents: the sweeps find them again in the search order.
        ``subset`` is a list of sweep records of subsets' depth-1 subproblems
        (:attr:`last_record`): their leaf costs bound this one's from below
        (:func:`~._kernels.subset_seeds`; compiled sweeps only); for a depth-2
        subproblem, of subsets' depth-2 searches (:attr:`last_record2`): their bounds
        on the depth-1 children bound this one's (:meth:`_compiled_depth_two`).
        """
        key = self.key(mask, depth)
        depth = key[1]
        entry = self._memo_get(key, mask)
        if entry is not None and (entry.cost is not None or not improves(entry.lb, ub)):
            return entry
        if (depth == 0 and lb > 0.0 and self.skip_leaves and not improves(lb, ub)
                and self.leaves.cache.data.get(key[0]) is None):
            self.n_leaf_skips += 1
            entry = Entry(lb if entry is None else max(lb, entry.lb))
            self._memo_put(key, mask, entry)
            return entry
        self.n_subproblems += 1
        if is_root and self.leaves.progress is not None:
            # A look at the caches, without side effects: the tree and the
            # counts do not depend on when the log's lines fall.
            self.leaves.progress.root(depth, lambda: self.root_lower_bound(mask, depth, peek=True))
        if not is_root and ((depth == 1 and self.solve_depth_one) or (depth == 2 and self.solve_depth_two)):
            ub = np.inf  # searched once, to its optimum (``solve_depth_one``, ``solve_depth_two``)
        lam = self.split_penalty
        leaf = self.leaves.cost(mask, key[0], self.deadline)
        best, best_tree = leaf, None
        if is_root:
            self.offer_root(best, best_tree)
        if depth == 0 or leaf <= lam or mask.sum() < 2:
            # A split costs at least lambda_c: a leaf this cheap is optimal.
            entry = Entry(leaf, leaf, None)
            self._memo_put(key, mask, entry)
            return entry
        # Every subproblem that searches splits reads the clock, also when
        # all its leaf LPs are cached (deep trees on few samples).
        self.check_time()
        frame = Frame(self, ub, best, is_root)
        # A depth-2 node in one compiled call (_kernels.depth_two_sweep), the root's
        # iterative deepening excepted (it offers the root its trees): ``first`` is where the
        # Python sweeps take over (None: done; -1: from the deepening on).
        kernel = (depth == 2 and self._depth_two_ready()
                  and not (is_root and self.root_sweep is not None and self.root_sweep.takes(depth)))
        first = self._compiled_depth_two(mask, frame, -1, subset) if kernel and not is_root else -1
        if kernel and is_root:
            first = -2  # the deepening here, then the kernel
        if depth >= 2 and first is not None and first < 0:
            # Iterative deepening: the best shallower tree is a valid tree of
            # this depth, and its root split, given deeper subtrees, is
            # usually close to the optimum. Both tighten ``bound`` before the
            # sweeps, and their leaf LPs are among those the sweeps need.
            # A depth-1 tree is hinted as a depth-1 child is (_hint): measured, 0.5-7 % fewer
            # leaf LPs on ten problems of the 200 x 2 depth-3 family (docs/exact_scaling.md).
            shallow = self.solve(mask, depth - 1, frame.bound, is_root, hint=self._hint(depth - 1, 1))
            if shallow.cost is not None and improves(shallow.cost, frame.bound):
                frame.take(shallow.cost, shallow.tree)
            if depth == 2:  # the hint of this node's depth-1 children (_hint)
                self.parent_hint = shallow.tree[:2] if shallow.tree is not None else None
            if frame.tree is not None:
                found = self.evaluate_split(mask, frame.tree[0], frame.tree[1], depth, frame.bound)
                if found is not None:
                    frame.take(*found)
        # The root pass (_root_pass): every feature's splits bounded best-first (the gaps'
        # midpoints' children searched) so the proven bound rises before the sweeps reach
        # the last feature; the sweeps skip the features it closes against the incumbent.
        root_pass = self._root_pass(mask, depth, frame) if is_root and depth >= 3 else None
        if first == -2 and self._depth_two_ready():
            first = self._compiled_depth_two(mask, frame, 0)
        if first is None:
            pass
        elif is_root and self.root_sweep is not None and self.root_sweep.takes(depth):
            self.root_sweep.sweep(self, mask, depth, frame)  # in parallel (solvers/_parallel.py)
        elif depth == 1 and not is_root and self._compiled_sweep(mask, frame, hint, subset):
            pass
        else:
            for split in (hint or ()) if depth == 1 and not is_root else ():
                self._apply_hint(mask, split, frame)
            for feature in self.splittable[max(first, 0):]:
                if root_pass is None or root_pass.open(feature):
                    self.sweep(mask, feature, depth, frame)
        best, best_tree = frame.best, frame.tree
        if improves(best, ub):
            entry = Entry(best, best, best_tree)
        else:
            entry = Entry(max(min(leaf, frame.split_lb), entry.lb if entry is not None else 0.0))
        self._memo_put(key, mask, entry)
        return entry

    def _root_pass(self, mask, depth, frame):
        """The root pass of :mod:`~._root_pass` where it applies (``root_pass``), else ``None``."""
        if not self.root_pass:
            return None
        from . import _root_pass

        return _root_pass.run(self, mask, depth, frame)

    def _apply_hint(self, mask, hint, frame):
        """Lower ``frame.hint_bound`` to the cost of the split ``hint`` on ``mask`` (plus
        :func:`hint_margin`) when it improves on ``frame.prune``.

        Two leaf costs (cached when the hint is the sweep's own candidate, as it is
        whenever it separates ``mask``: the LPs are the ones the sweep would solve).
        """
        feature, threshold = hint
        right = mask & goes_right(self.X[:, feature], threshold)
        n_right = int(right.sum())
        if n_right == 0 or n_right == mask.sum():
            return
        if self.max_thresholds is not None:
            # Thinned candidates: the hint bounds the optimum only if it is one of them.
            _, _, n_left = self.candidates(mask, feature, mark=False)
            if not np.any(n_left == mask.sum() - n_right):
                return
        cost = (self.split_penalty + self.leaves.cost(mask & ~right, deadline=self.deadline)
                + self.leaves.cost(right, deadline=self.deadline))
        if improves(cost, frame.prune):
            frame.hint_bound = cost + hint_margin(cost)
            self.n_hints += 1

    def _kernel_ready(self):
        """Whether depth-1 subproblems can run in :func:`~._kernels.depth_one_sweep`: the
        leaf LP is the compiled kernel's (one output, every row, not handed to HiGHS) and no
        dual bounds are asked for (the kernel does not keep the duals)."""
        lp = self.leaves.leaf_problem
        return (self.compiled and self.duals is None and not self.leaves.keep_duals
                and self.leaves.table is not None
                and getattr(lp, "engine", None) == "compiled" and lp.rows is None
                and len(lp._lps) == 1 and not lp._lps[0].handed_over)

    def _compiled_sweep(self, mask, frame, hint=None, subset=None):
        """The sweeps of a depth-1 subproblem in one compiled call (:mod:`._kernels`).

        Offers the best split to ``frame`` and its bounds to ``frame.split_lb``, as the
        Python sweeps do, and returns True (the splits ``hint`` are evaluated in the
        kernel, as :meth:`_apply_hint` does); False (``frame`` untouched) where the kernel
        does not apply or hands the subproblem back (a leaf LP it cannot finish; a call
        whose LP budget under a deadline bought no LP), and the caller runs the Python
        sweeps. A call that spent its budget is run again after the clock is read
        (:class:`SearchTimeout`).
        """
        if not self._kernel_ready():
            return False
        from . import _kernels

        lp = self.leaves.leaf_problem
        out = lp._lps[0]
        if self.max_thresholds is None:  # every candidate: laid out in compiled code
            feat_rows, feat_off, n_left_all, thr_off = _kernels.node_layout(
                mask, self._order_array, self.X, self._features)
        else:
            rows_list, n_left_list = [], []
            for feature in self.splittable:
                rows, _, n_left = self.candidates(mask, feature)
                rows_list.append(rows)
                n_left_list.append(n_left)
            feat_off = np.zeros(len(rows_list) + 1, dtype=np.int64)
            feat_off[1:] = np.cumsum([r.size for r in rows_list])
            thr_off = np.zeros(len(rows_list) + 1, dtype=np.int64)
            thr_off[1:] = np.cumsum([t.size for t in n_left_list])
            feat_rows = np.concatenate(rows_list).astype(np.int64)
            n_left_all = np.concatenate(n_left_list).astype(np.int64)
        hint = [h for h in hint or () if h[0] in self._position]
        hint_f = np.array([self._position[h[0]] for h in hint], dtype=np.int64)
        hint_t = np.array([h[1] for h in hint], dtype=np.float64)
        if self._mask_buf is None:
            self._mask_buf = np.zeros(self.n, dtype=bool)
        lp_arrays = out.kernel_arrays(lp.lp_weight, lp._lp_rows)
        size = int(thr_off[-1])
        seed_left, seed_right = _largest_seeds((feat_rows, feat_off, n_left_all, thr_off), subset or (),
                                               self._mask_buf)
        rec_left, rec_right = np.empty(size), np.empty(size)
        # the sweep stores at most both leaves of every candidate and hint, and cannot grow the table
        self.leaves.table.reserve(2 * (size + len(hint_f)) + 8)
        while True:
            # Read before every call, as before every Python LP: the LPs a compiled call
            # solved before this one then count against no other call's budget.
            self.check_time()
            began = time.perf_counter()
            (status, best, feature_at, j, split_lb, n_lps, iterations, n_hits,
             n_hinted) = _kernels.depth_one_sweep(
                lp_arrays, lp._cost_args + lp._cost_tail, COEF_ZERO_TOL, self.leaves.table.arrays,
                self._mask_buf, feat_rows, feat_off, n_left_all, thr_off,
                self.split_penalty, frame.bound, frame.prune, self.X, self._features, hint_f, hint_t,
                HINT_MARGIN, HINT_ABS, seed_left, seed_right,
                bool(subset), rec_left, rec_right, REL_TOL, ABS_TOL,
                self.kernel_lp_budget())
            self._time_kernel(time.perf_counter() - began, n_lps)
            out.iterations += iterations
            out.n_calls += n_lps
            lp.n_solves += n_lps
            self.leaves.n_solves += n_lps
            self.leaves.n_hits += n_hits
            self.n_hints += n_hinted
            self.leaves.count_table_evictions()
            self.n_subproblems += n_lps
            if self.leaves.progress is not None:
                for hit in [False] * n_lps + [True] * n_hits:
                    self.leaves.progress.leaf(hit=hit)
            if status != _kernels.STOPPED or n_lps == 0:
                break
            self.n_kernel_stops += 1
            # Its budget spent: the sweep runs again after the clock is read, its LPs so far
            # cached, with the same seeds (the Python sweeps it was handed to had none: more
            # leaf LPs under a deadline than without). No LP in a call (a budget of one near
            # the deadline): the Python sweeps, which read the clock before every LP.
        if status != _kernels.SWEPT:
            self._mask_buf[:] = False  # after NEEDS_PYTHON it holds the set not finished
            self.check_time()
            return False
        if feature_at >= 0:
            feature = self.splittable[feature_at]
            rows = feat_rows[feat_off[feature_at]:feat_off[feature_at + 1]]
            k = n_left_all[thr_off[feature_at] + j]
            threshold = float(split_threshold(self.X[rows[k - 1], feature], self.X[rows[k], feature]))
            frame.take(best, (feature, threshold, None, None))
        frame.split_lb = min(frame.split_lb, split_lb)
        if self.use_seeds:
            self.last_record = (feat_rows, feat_off, n_left_all, thr_off, rec_left, rec_right)
        return True

    def kernel_lp_budget(self):
        """Leaf LPs a compiled call may solve before the clock is read: -1 (no limit)
        without a deadline, else :data:`KERNEL_LP_BUDGET`, fewer on models of more than
        :data:`KERNEL_WORK_BUDGET` / :data:`KERNEL_LP_BUDGET` samples times basis functions,
        and fewer near the deadline: at most :data:`KERNEL_CALL_SHARE` of the time left over
        the compiled calls' measured seconds per leaf LP (at least 1)."""
        if self.deadline is None or self.deadline.end is None:
            return -1
        work = max(1, self.leaves.leaf_problem.Phi.shape[0] * self.leaves.leaf_problem.Phi.shape[1])
        budget = max(1, min(KERNEL_LP_BUDGET, KERNEL_WORK_BUDGET // work))
        if self._kernel_lps > 0:
            per_lp = self._kernel_seconds / self._kernel_lps
            budget = min(budget, KERNEL_CALL_SHARE * self.deadline.remaining() / max(per_lp, 1e-9))
        return int(max(1, budget))

    def _time_kernel(self, seconds, n_lps):
        """Add a compiled call's wall time and leaf LPs to the price :meth:`kernel_lp_budget` reads."""
        self._kernel_seconds += seconds
        self._kernel_lps += n_lps

    def _depth_two_ready(self):
        """Whether depth-2 subproblems can run in :func:`~._kernels.depth_two_sweep`: their
        children's sweeps could run in :func:`~._kernels.depth_one_sweep`
        (:meth:`_kernel_ready`), and the depth-1 entries live in :attr:`memo1`."""
        return (self.depth_two and self.memo1 is not None and bool(self.splittable)
                and self._kernel_ready())

    def _tree_of(self, code):
        """The search tree of :func:`~._kernels.depth_two_sweep`'s ``tree`` array."""
        def depth_one(position, threshold):
            return None if position < 0 else (self.splittable[int(position)], float(threshold), None, None)

        if code[0] == 0.0:
            return None
        if code[0] == 1.0:
            return depth_one(code[1], code[2])
        return (self.splittable[int(code[1])], float(code[2]), depth_one(code[3], code[4]),
                depth_one(code[5], code[6]))

    def _code_of(self, tree):
        """:meth:`_tree_of`'s inverse (trees of depth at most 2)."""
        code = np.zeros(7)
        if tree is None:
            return code
        code[:3] = (1.0 if tree[2] is None and tree[3] is None else 2.0, self._position[tree[0]], tree[1])
        for at, child in ((3, tree[2]), (5, tree[3])):
            code[at] = -1.0 if child is None else self._position[child[0]]
            code[at + 1] = 0.0 if child is None else child[1]
        return code

    def _hint_code(self):
        """:attr:`hints` and :attr:`parent_hint` as :func:`~._kernels.depth_two_sweep` takes them."""
        code = np.full(6, -1.0)
        for i, h in enumerate((self.hints[0], self.hints[1], self.parent_hint)):
            if h is not None:
                code[2 * i], code[2 * i + 1] = self._position[h[0]], h[1]
        return code

    def _seeds_two(self):
        """Whether depth-2 subproblems keep their sweep records and are seeded with those of
        their subsets (:meth:`_compiled_depth_two`): with ``seeds``, over every candidate (a
        thinned optimum is over each set's own quantiles, not monotone in the set)."""
        return self.use_seeds and self.max_thresholds is None and self._depth_two_ready()

    def _compiled_depth_two(self, mask, frame, start, subset=None):
        """A depth-2 subproblem's search in compiled calls (:func:`~._kernels.depth_two_sweep`).

        ``start`` -1: from the iterative deepening on; 0: the deepening is done (the root's,
        in Python), the sweeps only. Offers the trees found to ``frame`` (``Frame.take``)
        and their bounds to ``frame.split_lb``, as the Python recursion does, and returns
        ``None``; or, where the kernel no longer applies, where the Python recursion takes
        over (-1: from the deepening; ``f``: the features from position ``f``; resuming
        there with the incumbent found gives the tree of one uninterrupted search).

        A call solves at most :data:`KERNEL_LP_BUDGET` leaf LPs under a deadline and then
        returns; the clock is read here (:class:`SearchTimeout`) and the next call resumes
        where it stopped. A leaf LP the kernel cannot finish (a prediction bound's column
        to add, a failure for HiGHS) is solved here by the leaf cache, then the call resumes.

        ``subset``: records of depth-2 sweeps of subsets of ``mask`` (:attr:`last_record2`):
        their bounds on each candidate's depth-1 children bound this node's from below
        (:func:`~._kernels.subset_seeds`; a depth-1 optimum is monotone in its sample set).
        Where the search ends here, its own record is left in :attr:`last_record2`
        (:meth:`_seeds_two`). The depth-1 children's records of the feature a call stopped in
        are kept for the next call (:class:`KeptRecords`): the same
        leaf LPs however often the search is stopped and resumed.
        """
        from . import _kernels

        lp = self.leaves.leaf_problem
        table = self.leaves.table
        if self._mask_buf is None:
            self._mask_buf = np.zeros(self.n, dtype=bool)
        if self._member is None:
            self._member = np.zeros(self.n, dtype=bool)
        code = self._code_of(frame.tree)
        hints = self._hint_code()
        room = np.array([table.capacity, self.memo1.capacity], dtype=np.int64)
        counts = np.zeros(_kernels.N_COUNTS, dtype=np.int64)
        layout = _kernels.depth_two_layout(mask, self._order_array, self.X, self._features,
                                           -1 if self.max_thresholds is None else int(self.max_thresholds),
                                           counts)
        self._count_kernel_work(counts, lp._lps[0])  # the thinned mark
        size = layout[2].size
        # subsets' depth-2 records (layout, rec_left, rec_right, deep_left, deep_right)
        seed_left, seed_right = _largest_seeds(layout, [r[:6] for r in subset or ()], self._member)
        rec_left, rec_right = np.empty(size), np.empty(size)
        # The deepening's depth-1 sweep: seeded from a subset's (long sweeps only, as the
        # depth-1 children's: SEED_MIN_CANDIDATES), its record kept for a superset's.
        deep_left, deep_right = np.zeros(size), np.zeros(size)
        longest = int(np.diff(layout[3]).max(initial=0))
        deep_seeded = bool(subset) and longest >= SEED_MIN_CANDIDATES
        self.n_deep_seeded += deep_seeded
        deep_seed_left, deep_seed_right = _largest_seeds(
            layout, [r[:4] + r[6:] for r in subset] if deep_seeded else (), self._member)
        kept = KeptRecords()  # this node's: a resumed call goes on with them
        while True:
            self.check_time()  # before every call, as in _compiled_sweep
            out = lp._lps[0]
            lp_arrays = out.kernel_arrays(lp.lp_weight, lp._lp_rows)
            incumbent = np.array([frame.best, frame.bound])
            counts = np.zeros(_kernels.N_COUNTS, dtype=np.int64)
            self.n_depth_two += 1
            max_lps = self.kernel_lp_budget()
            began = time.perf_counter()
            status, resume, split_lb, took, *records = _kernels.depth_two_sweep(
                lp_arrays, lp._cost_args + lp._cost_tail, COEF_ZERO_TOL, table.arrays, self.memo1.arrays,
                self._mask_buf, self._member, *layout, self.X, self._features,
                -1 if self.max_thresholds is None else int(self.max_thresholds), self.split_penalty,
                frame.ub, self.solve_depth_one, self.use_hints, self.use_seeds, SEED_MIN_CANDIDATES,
                RECORD_FLOATS, start, incumbent, code, hints,
                HINT_MARGIN, HINT_ABS, REL_TOL, ABS_TOL, max_lps, room, counts,
                seed_left, seed_right, bool(subset), rec_left, rec_right, deep_seed_left, deep_seed_right,
                deep_seeded, deep_left, deep_right, *kept.arrays())
            kept.keep(*records)
            self._time_kernel(time.perf_counter() - began, int(counts[_kernels.C_LPS]))
            self._count_kernel_work(counts, out)
            frame.split_lb = min(frame.split_lb, split_lb)
            if took:
                frame.take(float(incumbent[0]), self._tree_of(code))
            self.hints = [None if hints[2 * i] < 0 else (self.splittable[int(hints[2 * i])],
                                                         float(hints[2 * i + 1])) for i in range(2)]
            self.parent_hint = (None if hints[4] < 0 else (self.splittable[int(hints[4])], float(hints[5])))
            if status == _kernels.SWEPT:
                if self._seeds_two():
                    self.last_record2 = layout + (rec_left, rec_right, deep_left, deep_right)
                self.n_seeded_two += bool(subset)
                self.n_seed_decided += int(counts[_kernels.C_DECIDED])
                return None
            start = resume
            if status == _kernels.GROW:
                table.reserve(int(counts[_kernels.C_NEED]))
                self.memo1.reserve(1)
            elif status == _kernels.STOPPED:
                pass  # the clock is read before the next call
            else:  # NEEDS_PYTHON: the leaf cache solves the set the kernel could not
                unfinished = self._mask_buf.copy()
                self._mask_buf[:] = False
                if not unfinished.any():
                    return start
                table.put(unfinished, self.leaves.cost(unfinished, deadline=self.deadline))
                if not self._depth_two_ready():
                    return start

    def _count_kernel_work(self, counts, out):
        """Add a compiled depth-2 call's ``counts`` to the search's and the leaf LP's counters."""
        from . import _kernels

        lp = self.leaves.leaf_problem
        n_lps, n_hits = int(counts[_kernels.C_LPS]), int(counts[_kernels.C_HITS])
        out.iterations += int(counts[_kernels.C_ITERATIONS])
        out.n_calls += n_lps
        lp.n_solves += n_lps
        self.leaves.n_solves += n_lps
        self.leaves.n_hits += n_hits
        self.n_hints += int(counts[_kernels.C_HINTED])
        self.n_subproblems += int(counts[_kernels.C_SUBPROBLEMS])
        if counts[_kernels.C_THINNED]:
            self.thinned = True
        self.leaves.count_table_evictions()
        self._count_memo1_evictions()
        if self.leaves.progress is not None:
            for hit in [False] * n_lps + [True] * n_hits:
                self.leaves.progress.leaf(hit=hit)

    def sweep(self, mask, feature, depth, frame, span=None):
        """Search the splits of ``mask`` on ``feature`` (module docstring), offering them to ``frame``.

        The ends first (no neighbour bounds), then the bisection of the gaps,
        lower gap first: the order of :func:`bisection_order`. A gap is
        discarded when its bound does not improve on ``frame.bound`` (read
        before every gap and threshold); every split that improves on it goes
        to ``frame.take``, and the bounds of those that do not to
        ``frame.split_lb``.

        ``span=(lo, hi)`` (a piece of the root's parallel search,
        :mod:`~sktree_symbolic.solvers._parallel`): only the thresholds at
        positions ``lo..hi-1`` of :func:`bisection_order` are offered; of the
        others only the anchors of the span are evaluated (the ends and the
        midpoints of the gaps that contain it), for their bounds, and their
        trees are not taken. ``None``: every threshold.
        """
        lam = self.split_penalty
        rows, thresholds, n_left = self.candidates(mask, feature)
        m = thresholds.size
        if m == 0:
            return
        lo, hi = (0, m) if span is None else span
        # Bounds on T(L_j, d-1) and T(R_j, d-1) at the thresholds evaluated
        # so far; between two evaluated thresholds a < b, monotonicity
        # gives T(L_j) >= left[a] and T(R_j) >= right[b].
        left = np.full(m, np.nan)
        right = np.full(m, np.nan)
        # The sweep records of the depth-1 children solved here (split_at's ``records``),
        # and those of a recent sweep of a subset of ``mask`` on the same feature.
        records = None
        if depth == 2 and self.use_seeds and m >= SEED_MIN_CANDIDATES:
            records = ([None] * m, [None] * m, self._subset_sweep(mask, feature), [0])
        elif depth == 3 and self._seeds_two():  # the depth-2 children's records (last_record2)
            records = ([None] * m, [None] * m, None, [0])

        def visit(j, position, left_lb, right_lb, anchors=None):
            found = self.split_at(mask, rows, feature, thresholds, n_left, j, left_lb, right_lb,
                                  depth, frame.bound, left, right, frame.prune, records, anchors)
            if found is not None and lo <= position < hi:
                frame.take(*found)

        ends = (0, m - 1) if m > 1 else (0,)
        for position, j in enumerate(ends):
            if lo <= position < hi or hi > len(ends):  # offered, or an anchor of the gaps
                visit(j, position, 0.0, 0.0)
        # A gap (a, b) holds the positions start .. start + b - a - 2 of the
        # order: its midpoint, then its lower gap, then its upper gap.
        stack = [(0, m - 1, len(ends))]
        while stack:
            a, b, start = stack.pop()
            if b - a < 2 or start >= hi or start + b - a - 1 <= lo:
                continue
            lb = lam + left[a] + right[b]
            if not improves(lb, frame.prune):
                frame.split_lb = min(frame.split_lb, lb)
                continue
            j = (a + b) // 2
            left_lb, right_lb = left[a], right[b]
            if depth == 1 and self.duals is not None:
                # The children are leaves: bound every threshold of the
                # gap from the duals of its ends' sets, and discard the
                # gap when none can improve.
                lb_left, lb_right = self.gap_bounds(rows, n_left, a, b, left[a], right[b])
                totals = lam + lb_left + lb_right
                if not improves(float(totals.min()), frame.bound):
                    self.n_gap_prunes += 1
                    frame.split_lb = min(frame.split_lb, float(totals.min()))
                    continue
                left_lb, right_lb = lb_left[j - a - 1], lb_right[j - a - 1]
            visit(j, start, left_lb, right_lb, (a, b))
            stack += [(j, b, start + j - a), (a, j, start + 1)]
        if records is not None and depth == 2:
            self._keep_sweep(mask, feature, self.X[rows, feature], n_left, records)
        # The evaluated thresholds that did not improve: their bounds.
        done = ~np.isnan(left)
        if done.any():
            totals = lam + left[done] + right[done]
            losing = totals >= cutoff(frame.bound)
            frame.split_lb = min(frame.split_lb, float(totals[losing].min(initial=np.inf)))

    def split_at(self, mask, rows, feature, thresholds, n_left, j, left_lb, right_lb, depth,
                 bound, left, right, prune=None, records=None, anchors=None):
        """Evaluate candidate ``j`` against ``bound``; fill ``left[j]``, ``right[j]``.

        ``left_lb``/``right_lb`` are lower bounds on the two children known
        from neighbouring thresholds; the split is not evaluated when their
        sum does not improve on ``prune`` (``Frame.prune``; ``None``: ``bound``).
        The right child is solved first against
        what the left one's bound leaves, then the left one against what the
        right one's cost leaves. Returns ``(cost, tree)`` when the split
        improves on ``bound``, else ``None``. Children of depth 1 get the
        last depth-1 child's split on their side as a ``hint`` (:meth:`solve`).
        ``records`` (two lists over the candidates, left and right children) keep
        the sweep records of the depth-1 children solved here; with ``anchors``
        ``(a, b)``, the gap's ends, the left child gets ``L_a``'s record and the
        right one ``R_b``'s as a ``subset`` (:meth:`solve`): ``L_a`` is in
        ``L_j`` and ``R_b`` in ``R_j``.
        """
        lam = self.split_penalty
        left[j], right[j] = left_lb, right_lb
        if not improves(lam + left_lb + right_lb, bound if prune is None else prune):
            return None
        a, b = (None, None) if anchors is None else anchors
        self.last_record = self.last_record2 = None
        res_r = self.solve(self.mask(rows[n_left[j]:]), depth - 1, bound - lam - left_lb,
                           hint=self._hint(depth - 1, 1),
                           subset=self._subsets(records, 1, b, thresholds[j]))
        _keep_record(records, 1, j, self.last_record if depth == 2 else self.last_record2)
        right[j] = res_r.lb
        self._keep_hint(depth - 1, 1, res_r)
        if res_r.cost is None:
            return None
        self.last_record = self.last_record2 = None
        res_l = self.solve(self.mask(rows[: n_left[j]]), depth - 1, bound - lam - res_r.cost,
                           lb=left_lb, hint=self._hint(depth - 1, 0),
                           subset=self._subsets(records, 0, a, thresholds[j]))
        _keep_record(records, 0, j, self.last_record if depth == 2 else self.last_record2)
        left[j] = res_l.lb
        self._keep_hint(depth - 1, 0, res_l)
        if res_l.cost is None:
            return None
        total = lam + res_l.cost + res_r.cost
        if not improves(total, bound):
            return None
        return total, (feature, float(thresholds[j]), res_l.tree, res_r.tree)

    def _subset_sweep(self, mask, feature):
        """A recent depth-2 sweep on ``feature`` of a strict subset of ``mask``, or ``None``:
        ``(x, n_left, left records, right records)`` (:meth:`_keep_sweep`)."""
        for prev_feature, prev_mask, x, n_left, records in self.sweeps:
            if (prev_feature == feature and not (prev_mask & ~mask).any()
                    and prev_mask.sum() < mask.sum()):
                return x, n_left, records[0], records[1]
        return None

    def _keep_sweep(self, mask, feature, x, n_left, records):
        """Keep a depth-2 sweep's children's records for the sweeps of its supersets
        (the last :data:`KEPT_SWEEPS`)."""
        self.sweeps.insert(0, (feature, mask, x, n_left, records[:2]))
        del self.sweeps[KEPT_SWEEPS:]

    def _subsets(self, records, side, anchor, threshold):
        """The sweep records of solved depth-1 sets inside the child on ``side`` (0 left,
        1 right) of the split at ``threshold``: the nearest of this sweep beyond the gap's
        end ``anchor`` (:func:`_nearest`), and the nearest of the subset sweep
        (:meth:`_subset_sweep`) on the same side of ``threshold``; ``None`` if neither."""
        if records is None:
            return None
        found = [_nearest(records, side, anchor)]
        if records[2] is not None:
            x, n_left, rec_left, rec_right = records[2]
            k = int(np.searchsorted(x, threshold, side="left"))  # the subset's samples left of it
            if side == 0:
                found.append(_nearest((rec_left, rec_right), 0,
                                      int(np.searchsorted(n_left, k, side="right")) - 1))
            else:
                found.append(_nearest((rec_left, rec_right), 1, int(np.searchsorted(n_left, k))))
        found = [r for r in found if r is not None]
        return found or None

    def _hint(self, depth, side):
        """The splits hinted to a child of ``depth`` on ``side`` (0 left, 1 right): the last
        depth-1 child's on that side, then on the other, then the parent's best depth-1
        split (its iterative deepening's; ``None`` below or above depth 1:
        measured, hints of depth-2 children cost more leaf LPs than they save)."""
        if depth != 1 or not self.use_hints:
            return None
        return [h for h in (self.hints[side], self.hints[1 - side], self.parent_hint) if h is not None]

    def _keep_hint(self, depth, side, entry):
        """Keep a solved depth-1 child's split as the next hint of its side."""
        if depth == 1 and entry.tree is not None:
            self.hints[side] = entry.tree[:2]

    def dual_point(self, rows):
        """The :class:`DualBounds` point of the leaf holding ``rows``, or ``None`` if not kept."""
        key = _set_key(self.mask(rows))
        found = self.leaves.duals.get(key)
        if isinstance(found, tuple):  # raw (mask, coef, alpha): build it once
            found = self.duals.point(*found)
            self.leaves.duals.put(key, found)
        return found

    def gap_bounds(self, rows, n_left, a, b, left_a, right_b):
        """Lower bounds on the leaf costs of both sides at the thresholds ``a < j < b``.

        From the dual points of the sets at the gap's ends (:class:`DualBounds`):
        :math:`L_j` is :math:`L_a` plus samples and :math:`L_b` minus samples,
        :math:`R_j` is :math:`R_b` plus samples and :math:`R_a` minus samples;
        each bound is at least ``left_a`` / ``right_b`` (monotonicity).
        Returns two arrays of length ``b - a - 1``.
        """
        j = np.arange(a + 1, b)
        lo, hi = n_left[a], n_left[b]
        up = n_left[j] - lo  # changes counted from the low end of the gap
        down = hi - n_left[j]  # from the high end
        inner = rows[lo:n_left[b - 1]]  # samples between L_a and L_{b-1}
        outer = rows[n_left[a + 1]:hi][::-1]  # between L_{a+1} and L_b, from the top
        lb_left = np.full(j.size, left_a)
        lb_right = np.full(j.size, right_b)
        for side, sample_rows, seq, add, t in (
                (lb_left, rows[:lo], inner, True, up),
                (lb_left, rows[:hi], outer, False, down),
                (lb_right, rows[hi:], outer, True, down),
                (lb_right, rows[lo:], inner, False, up)):
            point = self.dual_point(sample_rows)
            if point is not None:
                np.maximum(side, self.duals.along(point, seq, add)[t], out=side)
        return lb_left, lb_right

    def evaluate_split(self, mask, feature, threshold, depth, bound=np.inf):
        """The split ``(feature, threshold)`` of ``mask`` with optimal children of ``depth - 1``.

        Returns ``(cost, tree)`` when it improves on ``bound``, else ``None``.
        """
        right_side = mask & goes_right(self.X[:, feature], threshold)
        lam = self.split_penalty
        res_r = self.solve(right_side, depth - 1, bound - lam)
        if res_r.cost is None:
            return None
        res_l = self.solve(mask & ~right_side, depth - 1, bound - lam - res_r.cost)
        if res_l.cost is None or not improves(lam + res_l.cost + res_r.cost, bound):
            return None
        return lam + res_l.cost + res_r.cost, (feature, threshold, res_l.tree, res_r.tree)

    def root_lower_bound(self, mask, depth, peek=False):
        r"""A valid lower bound on ``T(S, depth)`` from what is known, without solving.

        The leaf's cost, or one split followed by two subtrees:
        :math:`\min(\ell(S), \min_{f,t} \lambda_c + \underline{T}(L_{ft}, d-1)
        + \underline{T}(R_{ft}, d-1))`, with :math:`\underline{T}` the best
        bound cached for the set, made monotone along each feature's
        thresholds (0 when nothing is known). ``peek=True`` leaves the caches'
        order and :attr:`thinned` as they are (the ``verbose`` log's bound,
        read while the search runs).
        """
        key = self.key(mask, depth)
        depth = key[1]
        entry = self._memo_get(key, mask, peek)
        if entry is not None and entry.cost is not None:
            return entry.cost
        leaf = self.leaves.cache.data.get(key[0]) if peek else self.leaves.cache.get(key[0])
        if depth == 0 or leaf is None:
            return 0.0 if leaf is None else leaf
        lb = min([leaf] + [float(b.min()) for b in self.split_bounds(mask, depth, peek) if b.size])
        return max(lb, entry.lb) if entry is not None else lb

    def split_bounds(self, mask, depth, peek=False):
        r"""Lower bounds of the splits of ``mask`` at ``depth`` from the cached bounds, without solving.

        One array per feature of :attr:`splittable`, over its candidates
        (:meth:`candidates`): :math:`\lambda_c + \underline{T}(L_{ft}, d-1)
        + \underline{T}(R_{ft}, d-1)`, made monotone along the thresholds
        (:meth:`root_lower_bound`; ``peek`` as there). The parallel search
        combines these arrays of its processes.
        """
        depth = self.key(mask, depth)[1]
        out = []
        for feature in self.splittable:
            rows, thresholds, n_left = self.candidates(mask, feature, mark=not peek)
            if not thresholds.size:
                out.append(np.zeros(0))
                continue
            left, right = self._side_bounds(rows, n_left, depth - 1)
            # Monotone along the thresholds: left sets grow, right sets shrink.
            left = np.maximum.accumulate(left)
            right = np.maximum.accumulate(right[::-1])[::-1]
            out.append(self.split_penalty + left + right)
        return out

    def _side_bounds(self, rows, n_left, depth):
        """Cached bounds of ``T(L_j, depth)`` and ``T(R_j, depth)`` (0 if unknown).

        ``rows`` are the node's samples in one feature's order and ``n_left``
        its candidates' left sizes. Vectorised: the keys of a block of
        candidates are packed at once (one lookup each, at the clipped depth
        of :meth:`key`), which keeps this bound cheap after a time-out even
        with thousands of candidates.
        """
        m, size = n_left.size, rows.size
        pos = np.full(self.n, size)
        pos[rows] = np.arange(size)
        if self.all_distinct:
            u_left, u_right = n_left, size - n_left
        else:  # distinct inputs in each prefix and suffix of ``rows``
            ids = self.input_id[rows]
            first = np.zeros(size, dtype=np.intp)
            first[np.unique(ids, return_index=True)[1]] = 1
            last = np.zeros(size, dtype=np.intp)
            last[size - 1 - np.unique(ids[::-1], return_index=True)[1]] = 1
            u_left = np.cumsum(first)[n_left - 1]
            u_right = np.cumsum(last[::-1])[::-1][n_left]
        if depth < 2:
            d_left = d_right = np.full(m, depth)
        else:
            d_left = np.minimum(depth, np.maximum(u_left - 1, 0))
            d_right = np.minimum(depth, np.maximum(u_right - 1, 0))
        left, right = np.zeros(m), np.zeros(m)
        in_memo1 = None
        if self.memo1 is not None and (np.any(d_left == 1) or np.any(d_right == 1)):
            # the depth-1 entries live there (memo1)
            from . import _kernels

            keys, values, used, _, buf = self.memo1.arrays
            left1, right1 = np.zeros(m), np.zeros(m)
            _kernels.entry_side_bounds(keys, values, used, buf, rows.astype(np.int64),
                                       n_left.astype(np.int64), left1, right1)
            in_memo1 = (left1, right1)
            if np.all(d_left == 1) and np.all(d_right == 1):
                return in_memo1
        get = self.memo.data.get  # a read: it does not reorder the LRU
        block = max(1, 4_000_000 // max(self.n, 1))
        for lo in range(0, m, block):
            nl = n_left[lo:lo + block, None]
            left_keys = np.packbits(pos[None, :] < nl, axis=1)
            right_keys = np.packbits((pos[None, :] >= nl) & (pos[None, :] < size), axis=1)
            for i in range(nl.shape[0]):
                entry = get((left_keys[i].tobytes(), int(d_left[lo + i])))
                left[lo + i] = 0.0 if entry is None else entry.lb
                entry = get((right_keys[i].tobytes(), int(d_right[lo + i])))
                right[lo + i] = 0.0 if entry is None else entry.lb
        if in_memo1 is not None:
            left = np.where(d_left == 1, in_memo1[0], left)
            right = np.where(d_right == 1, in_memo1[1], right)
        return left, right


class KeptRecords:
    """Where a stopped call of :func:`~._kernels.depth_two_sweep` was in a feature's sweep,
    for the call that resumes it (:meth:`Search._compiled_depth_two`): the bounds and optima
    of the candidates' children, the gaps still to bisect, the candidate it stopped at, and
    the children's sweep records it was seeding the later children with.

    Sweeping that feature again from its ends instead would find the children solved before
    the stop in the subproblem table, so they would record nothing again and the children
    after the stop would be seeded less, and would prune some of them against the later
    incumbent, so the gaps would be bounded by their bounds instead of their optima: more
    leaf LPs under a deadline than without (docs/exact_scaling.md). One node's:
    :meth:`Search._compiled_depth_two` makes a new one for each node and keeps it while
    it resumes that node's calls.
    """

    def __init__(self):
        no_stack = np.empty(0, dtype=np.int64)
        self.swept = (np.empty(0), np.empty((0, 2), dtype=np.int64), np.empty((0, 2), dtype=np.int64),
                      np.empty(0), no_stack, no_stack)
        # the stopped sweep's feature position (-1: none), the pool's use, the floats recorded,
        # the gaps on the stack, the sweep's step, the candidate, the gap (a, b)
        self.state = np.array([-1, 0, 0, 0, 0, 0, 0, 0], dtype=np.int64)

    def arrays(self):
        """``kept_pool`` ... ``kept_state``, :func:`~._kernels.depth_two_sweep`'s last arguments."""
        return self.swept + (self.state,)

    def keep(self, *returned):
        """Keep the sweep's state a call returned (empty arrays where it did not stop in one)."""
        self.swept = returned


def _largest_seeds(layout, records, member):
    """``(seed_left, seed_right)``: the largest lower bound of each candidate's left and
    right leaf (or depth-1 child) on ``layout`` (``feat_rows, feat_off, n_left_all,
    thr_off``) that the sweep ``records`` of subsets give (:func:`~._kernels.subset_seeds`
    of each, ``member`` its scratch); zeros without records."""
    from . import _kernels

    size = layout[2].size
    seed_left, seed_right = np.zeros(size), np.zeros(size)
    more_left, more_right = np.empty(size), np.empty(size)
    for record in records:
        _kernels.subset_seeds(*layout, *record, member, more_left, more_right)
        np.maximum(seed_left, more_left, out=seed_left)
        np.maximum(seed_right, more_right, out=seed_right)
    return seed_left, seed_right


def _keep_record(records, side, j, record):
    """Keep a depth-1 child's sweep record in a depth-2 sweep's ``records`` (``None``: not
    seeding), within :data:`RECORD_FLOATS` per sweep."""
    if records is None or record is None or records[3][0] >= RECORD_FLOATS:
        return
    records[side][j] = record
    records[3][0] += sum(a.size for a in record)


def _nearest(records, side, anchor):
    """The sweep record of the child nearest to the gap's end ``anchor`` on its outer
    side (``side`` 0: ``L_i``, ``i <= anchor``; 1: ``R_i``, ``i >= anchor``), a subset of
    the child between; ``None`` if no such child was solved in this sweep."""
    if records is None or anchor is None or anchor < 0:
        return None
    found = records[side]
    step = -1 if side == 0 else 1
    i = anchor
    while 0 <= i < len(found):
        if found[i] is not None:
            return found[i]
        i += step
    return None


def build_tree(tree, X, samples, leaves):
    """``Split``/``Leaf`` nodes of a search tree, with each node's samples and leaf costs.

    Parameters
    ----------
    tree : None or tuple
        ``None`` (a leaf) or ``(feature, threshold, left, right)``.
    X : ndarray of shape (n_samples, n_features)
        The inputs the thresholds refer to.
    samples : ndarray of int
        The training samples at the root of ``tree``.
    leaves : LeafCache
        Leaf costs (evicted ones are re-solved past any deadline: the bounded
        work of building the returned tree).
    """
    if tree is None:
        mask = np.zeros(X.shape[0], dtype=bool)
        mask[samples] = True
        return Leaf(samples=samples, cost=float(leaves.cost(mask)))
    feature, threshold, left, right = tree
    right_side = goes_right(X[samples, feature], threshold)
    return Split(feature=feature, threshold=threshold, samples=samples,
                 left=build_tree(left, X, samples[~right_side], leaves),
                 right=build_tree(right, X, samples[right_side], leaves))


def _copy_with_costs(node, leaf_cost):
    """A copy of a ``Split``/``Leaf`` tree with every leaf's cost; returns ``(copy, leaf_sum)``."""
    samples = np.asarray(node.samples, dtype=np.intp)
    if isinstance(node, Leaf):
        cost = node.cost
        if cost is None:
            cost = leaf_cost(samples)
        return Leaf(samples=samples, coef=node.coef, cost=float(cost)), float(cost)
    left, cost_l = _copy_with_costs(node.left, leaf_cost)
    right, cost_r = _copy_with_costs(node.right, leaf_cost)
    copy = Split(feature=node.feature, threshold=node.threshold, left=left, right=right,
                 samples=samples, normal=getattr(node, "normal", None))
    return copy, cost_l + cost_r


def evaluate_start(start, leaves, split_penalty):
    """The objective of a start tree and a copy of it with every leaf's cost.

    Parameters
    ----------
    start : Split or Leaf
        Every node with its ``samples``; a leaf's ``cost`` is used when set,
        else its leaf LP is solved (through ``leaves``, past any deadline:
        one LP per leaf, the bounded work of evaluating what the caller
        already has).
    leaves : LeafCache
    split_penalty : float

    Returns
    -------
    cost : float
    tree : Split or Leaf
        A copy of ``start`` (the caller's tree is not modified).
    """
    n = leaves.leaf_problem.Phi.shape[0]

    def leaf_cost(samples):
        mask = np.zeros(n, dtype=bool)
        mask[samples] = True
        return leaves.cost(mask)

    tree, leaf_sum = _copy_with_costs(start, leaf_cost)
    n_splits = 0
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, Split):
            n_splits += 1
            stack += [node.left, node.right]
    return leaf_sum + split_penalty * n_splits, tree


def load_kernels():
    """Load the search's compiled kernels (:mod:`._kernels`) in this process: a
    depth-2 search of four samples (:func:`._kernels.depth_two_sweep`, whose depth-1
    subproblems run :func:`._kernels.depth_one_sweep`; numba compiles a function whole,
    so every branch of it is loaded), and one
    :func:`._kernels.subset_seeds`
    (:func:`sktree_symbolic.solvers.load_kernels` calls it before a fit's time limit
    starts)."""
    from .._leaf import LeafProblem
    from . import _kernels

    if not _kernels.AVAILABLE or _kernels.is_loaded():
        return
    X = np.array([[0.0], [1.0], [2.0], [3.0]])
    Phi = np.ones((4, 1))
    leaf = LeafProblem(Phi, np.array([[0.0], [1.0], [0.0], [1.0]]), np.full(4, 0.25), np.ones(1),
                       (-1.0, 1.0), 0.0, (-2.0, 2.0))
    search = Search(X, leaf, 0.0)
    search.solve(np.ones(4, dtype=bool), 2, np.inf, is_root=True)
    # The seeds' mapping runs on long sweeps only (SEED_MIN_CANDIDATES): load it here.
    layout = _kernels.node_layout(np.ones(4, dtype=bool), search._order_array, search.X,
                                  search._features)
    record = layout + (np.zeros(layout[2].size), np.zeros(layout[2].size))
    _kernels.subset_seeds(*layout, *record, np.zeros(4, dtype=bool), np.zeros(layout[2].size),
                          np.zeros(layout[2].size))
    # A table grows (rehashes) only past TABLE_INITIAL_SLOTS entries: load its rehash here.
    table = _kernels.LeafTable(4, 4 * _kernels.TABLE_INITIAL_SLOTS)
    table.reserve(_kernels.TABLE_INITIAL_SLOTS)
    memo1 = _kernels.SubproblemTable(4, 4 * _kernels.TABLE_INITIAL_SLOTS)
    memo1.reserve(_kernels.TABLE_INITIAL_SLOTS)
    # The depth-1 bounds of a timed-out depth-2 root (Search._side_bounds).
    search._side_bounds(layout[0][:4], layout[2][:1], 1)
