r"""An exact combinatorial solver: dynamic programming over nodes with bounds.

The problem
-----------
Every term of the objective is a sum over leaves: a leaf holding the samples
:math:`S` costs

.. math::

    \ell(S) = \min_c \sum_o \omega_o \Big(\sum_{i \in S} w_i |y_{io} - \Phi_i c_o|
        + \lambda_m \lVert c_o \rVert_1\Big)

(the leaf LP of :class:`~sktree_symbolic._leaf.LeafProblem`, within the
coefficient and prediction bounds), and each branching node costs
:math:`\lambda_c`. With axis-aligned splits the samples of a node are fixed by
the splits on its path, and only the midpoints between consecutive distinct
values of a feature among the node's samples give different partitions. So the
optimum is the dynamic program

.. math::

    T(S, 0) = \ell(S), \qquad
    T(S, d) = \min\Big(\ell(S),\; \lambda_c + \min_{f, t}
        \big[T(L_{ft}, d - 1) + T(R_{ft}, d - 1)\big]\Big)

with :math:`L_{ft} = \{i \in S: x_{if} < t\}`, :math:`R_{ft} = S \setminus
L_{ft}`, and the answer is :math:`T(\{1..n\}, D)`.

Bounds
------
All costs are non-negative and adding samples to a leaf never lowers its cost,
so :math:`T(\cdot, d)` is monotone: :math:`S' \subseteq S \Rightarrow T(S', d)
\le T(S, d)` (restrict the best tree of :math:`S` to :math:`S'`). Along the
thresholds of one feature, in increasing order, the left sets grow and the
right sets shrink, hence for :math:`t < t'`

.. math::

    T(L_t, d) \le T(L_{t'}, d), \qquad T(R_t, d) \ge T(R_{t'}, d).

The search is a depth-first branch and bound on this recursion. A node is
solved against an upper bound :math:`u` (the best tree found so far for it,
or what its parent can afford) and either returns :math:`T(S, d)` exactly, if
it is below :math:`u`, or a proven lower bound :math:`\ge u`.

* Iterative deepening: at depth :math:`d \ge 2` the node first solves
  :math:`T(S, d-1)` (a valid tree of depth :math:`d`) and then the root split
  of that tree with children of depth :math:`d-1`; both tighten :math:`u`
  before the thresholds are searched.
* For each feature the thresholds :math:`t_0 < \dots < t_{m-1}` are searched
  by bisection: the two ends first, then the middle of every gap between two
  evaluated thresholds :math:`t_a < t_b`. By monotonicity every threshold in
  the gap costs at least :math:`\lambda_c + \underline{T}(L_{t_a}) +
  \underline{T}(R_{t_b})` (:math:`\underline{T}` the exact cost or bound
  found for the set), and the whole gap is discarded once that reaches
  :math:`u`. A threshold is evaluated by solving the right child against
  :math:`u - \lambda_c - \underline{T}(L_{t_a})`, then the left one against
  :math:`u - \lambda_c - T(R_t)`.
* A node whose leaf costs at most :math:`\lambda_c` is a leaf (a split costs
  at least that).

Ties are broken by the search order (leaf first, shallower tree first, then
features in increasing order): a tree replaces the incumbent only when
strictly cheaper, so the same data and parameters give the same tree.

Leaf LPs are cached by sample set and subproblems by (sample set, depth), both
in least-recently-used caches of bounded size; an evicted entry is only
recomputed. Consecutive leaf LPs mostly differ by a few samples (neighbouring
thresholds, nested sets), which is what the warm-started HiGHS model of
``LeafProblem`` is fast at.
With one feature every node set is a contiguous run of the sorted samples, so
at most :math:`n(n+1)/2` leaf LPs are solved whatever the depth (while the
leaf cache holds them all).

Stopped early (``time_limit``), the result is the better of the best tree
found at the root and a greedy top-down tree (:func:`greedy_tree`), with the
lower bound

.. math::

    \min\Big(\ell(S_{root}),\; \min_{f,t} \lambda_c + \underline{T}(L_{ft}, D-1)
        + \underline{T}(R_{ft}, D-1)\Big)

where :math:`\underline{T}` is the best bound proven for the set (its exact
value, a pruning bound, the monotone bound along the feature's thresholds, or
0), which is valid because every tree is either the root leaf or one root split
followed by two subtrees.
"""

from __future__ import annotations

import time
from collections import OrderedDict

import numpy as np

from .._tree import Leaf, Split, goes_right, split_threshold
from . import SolveReport, _search

__all__ = ["solve", "check_depth", "solve_exact", "greedy_tree", "candidate_splits",
           "thin_thresholds", "LeafCache", "DEFAULT_CACHE_SIZE"]

DEFAULT_CACHE_SIZE = 200_000
"""Default number of entries of each cache (leaf costs and subproblems)."""


class _Timeout(Exception):
    """Raised inside the search when the time limit has passed."""


def _set_key(mask):
    """A compact hashable key of a sample set (one bit per training sample)."""
    return np.packbits(mask).tobytes()


class _LRU:
    """A dictionary that forgets its least recently used entry beyond ``maxsize``."""

    def __init__(self, maxsize):
        self.maxsize = int(maxsize)
        self.data = OrderedDict()
        self.evictions = 0

    def get(self, key):
        value = self.data.get(key)
        if value is not None:
            self.data.move_to_end(key)
        return value

    def put(self, key, value):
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
    deadline : float or None
        ``time.perf_counter()`` value after which a new leaf LP raises
        ``_Timeout`` (cached costs are still returned).

    Attributes
    ----------
    n_solves, n_hits : int
        Leaf LPs solved and cache hits.
    """

    def __init__(self, leaf_problem, maxsize=DEFAULT_CACHE_SIZE, deadline=None):
        self.leaf_problem = leaf_problem
        self.cache = _LRU(maxsize)
        self.deadline = deadline
        self.n_solves = 0
        self.n_hits = 0

    def cost(self, mask, key=None):
        """``l(S)`` for the boolean sample mask ``mask``."""
        key = _set_key(mask) if key is None else key
        value = self.cache.get(key)
        if value is not None:
            self.n_hits += 1
            return value
        if self.deadline is not None and time.perf_counter() > self.deadline:
            raise _Timeout
        value, _ = self.leaf_problem.solve(mask)
        self.n_solves += 1
        self.cache.put(key, value)
        return value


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


class _Entry:
    """A solved or bounded subproblem: ``T(S, d) >= lb``; ``cost``/``tree`` when solved."""

    __slots__ = ("lb", "cost", "tree")

    def __init__(self, lb, cost=None, tree=None):
        self.lb, self.cost, self.tree = lb, cost, tree


# A tree during the search is ``None`` (a leaf) or ``(feature, threshold, left, right)``.


class _Search:
    """The branch-and-bound dynamic program (see the module docstring)."""

    def __init__(self, X, leaf_problem, max_depth, split_penalty, cache_size, deadline):
        self.X = X
        self.n = X.shape[0]
        self.max_depth = int(max_depth)
        self.split_penalty = float(split_penalty)
        self.leaves = LeafCache(leaf_problem, cache_size, deadline)
        self.memo = _LRU(cache_size)
        # A stable sort per feature: a node's samples in feature order are a
        # filter of it, which keeps equal values in a fixed (index) order.
        self.order = [np.argsort(X[:, f], kind="stable") for f in range(X.shape[1])]
        self.splittable = [f for f in range(X.shape[1]) if np.ptp(X[:, f]) > 0]
        self.n_subproblems = 0
        # What the root frame has found, kept outside the recursion so that a
        # time-out can return it.
        self.root_best = None

    def offer_root(self, cost, tree):
        """Keep ``(cost, tree)`` as the root's incumbent if it is the best so far."""
        if self.root_best is None or cost < self.root_best[0]:
            self.root_best = (cost, tree)

    def _mask(self, rows):
        mask = np.zeros(self.n, dtype=bool)
        mask[rows] = True
        return mask

    def lower_bound(self, mask, depth):
        """The best bound known for ``T(S, depth)`` without solving anything."""
        entry = self.memo.get((_set_key(mask), depth))
        return 0.0 if entry is None else entry.lb

    def node_splits(self, mask, feature):
        """The node's samples in ``feature`` order, thresholds and left sizes."""
        rows = self.order[feature][mask[self.order[feature]]]
        thresholds, n_left = candidate_splits(self.X[rows, feature])
        return rows, thresholds, n_left

    def solve(self, mask, depth, ub, is_root=False):
        """``T(S, depth)`` if it is below ``ub``, else a lower bound ``>= ub``.

        Returns an ``_Entry``: solved when ``entry.cost`` is not ``None``.
        """
        key = (_set_key(mask), depth)
        entry = self.memo.get(key)
        if entry is not None and (entry.cost is not None or entry.lb >= ub):
            return entry
        self.n_subproblems += 1
        lam = self.split_penalty
        leaf = self.leaves.cost(mask, key[0])
        best, best_tree = leaf, None
        if is_root:
            self.offer_root(best, best_tree)
        if depth == 0 or leaf <= lam or mask.sum() < 2:
            # A split costs at least lambda_c: a leaf this cheap is optimal.
            entry = _Entry(leaf, leaf, None)
            self.memo.put(key, entry)
            return entry
        bound = min(ub, best)  # what a split must beat
        split_lb = np.inf  # smallest lower bound of the splits not taken
        if depth >= 2:
            # Iterative deepening: the best shallower tree is a valid tree of
            # this depth, and its root split, given deeper subtrees, is
            # usually close to the optimum. Both tighten ``bound`` before the
            # sweeps, and their leaf LPs are among those the sweeps need.
            shallow = self.solve(mask, depth - 1, bound)
            if shallow.cost is not None and shallow.cost < bound:
                best, best_tree = shallow.cost, shallow.tree
                bound = min(ub, best)
                if is_root:
                    self.offer_root(best, best_tree)
            if best_tree is not None:
                feature, threshold = best_tree[0], best_tree[1]
                right_side = mask & goes_right(self.X[:, feature], threshold)
                res_r = self.solve(right_side, depth - 1, bound - lam)
                if res_r.cost is not None:
                    res_l = self.solve(mask & ~right_side, depth - 1, bound - lam - res_r.cost)
                    if res_l.cost is not None and lam + res_l.cost + res_r.cost < bound:
                        best = lam + res_l.cost + res_r.cost
                        best_tree = (feature, threshold, res_l.tree, res_r.tree)
                        bound = min(ub, best)
                        if is_root:
                            self.offer_root(best, best_tree)
        for feature in self.splittable:
            rows, thresholds, n_left = self.node_splits(mask, feature)
            m = thresholds.size
            if m == 0:
                continue
            # Bounds on T(L_j, d-1) and T(R_j, d-1) at the thresholds evaluated
            # so far; between two evaluated thresholds a < b, monotonicity
            # gives T(L_j) >= left[a] and T(R_j) >= right[b].
            left = np.full(m, np.nan)
            right = np.full(m, np.nan)
            # Ends first, then bisection of the gaps, left gap first.
            stack = [(0, m - 1)]
            for j in (0, m - 1) if m > 1 else (0,):
                found = self._split(mask, rows, feature, thresholds, n_left, j, 0.0, 0.0,
                                    depth, bound, left, right)
                if found is not None:
                    best, best_tree = found
                    bound = min(ub, best)
                    if is_root:
                        self.offer_root(best, best_tree)
            while stack:
                a, b = stack.pop()
                if b - a < 2:
                    continue
                lb = lam + left[a] + right[b]
                if lb >= bound:
                    split_lb = min(split_lb, lb)
                    continue
                j = (a + b) // 2
                found = self._split(mask, rows, feature, thresholds, n_left, j, left[a], right[b],
                                    depth, bound, left, right)
                if found is not None:
                    best, best_tree = found
                    bound = min(ub, best)
                    if is_root:
                        self.offer_root(best, best_tree)
                stack += [(j, b), (a, j)]
            # The evaluated thresholds that did not improve: their bounds.
            done = ~np.isnan(left)
            if done.any():
                totals = lam + left[done] + right[done]
                split_lb = min(split_lb, float(totals[totals >= bound].min(initial=np.inf)))
        if best < ub:
            entry = _Entry(best, best, best_tree)
        else:
            entry = _Entry(max(min(leaf, split_lb), entry.lb if entry is not None else 0.0))
        self.memo.put(key, entry)
        return entry

    def _split(self, mask, rows, feature, thresholds, n_left, j, left_lb, right_lb, depth,
               bound, left, right):
        """Evaluate threshold ``j`` against ``bound``; fill ``left[j]``, ``right[j]``.

        ``left_lb``/``right_lb`` are lower bounds on the two children known
        from neighbouring thresholds. Returns ``(cost, tree)`` when the split
        beats ``bound``, else ``None``.
        """
        lam = self.split_penalty
        left[j], right[j] = left_lb, right_lb
        if lam + left_lb + right_lb >= bound:
            return None
        res_r = self.solve(self._mask(rows[n_left[j]:]), depth - 1, bound - lam - left_lb)
        right[j] = res_r.lb
        if res_r.cost is None:
            return None
        res_l = self.solve(self._mask(rows[: n_left[j]]), depth - 1, bound - lam - res_r.cost)
        left[j] = res_l.lb
        if res_l.cost is None:
            return None
        total = lam + res_l.cost + res_r.cost
        if total >= bound:
            return None
        return total, (feature, float(thresholds[j]), res_l.tree, res_r.tree)

    def memo_tree(self, rows, depth):
        """The solved subtree of the samples ``rows`` (re-solved if evicted)."""
        mask = self._mask(rows)
        entry = self.memo.get((_set_key(mask), depth))
        if entry is None or entry.cost is None:
            entry = self.solve(mask, depth, np.inf)
        return entry.tree

    def root_lower_bound(self, mask, depth):
        """A valid lower bound on ``T(root, depth)`` from what is known (see module docstring)."""
        key = _set_key(mask)
        entry = self.memo.get((key, depth))
        if entry is not None and entry.cost is not None:
            return entry.cost
        leaf = self.leaves.cache.get(key)
        lb = np.inf if leaf is None else leaf
        if depth == 0 or leaf is None:
            return 0.0 if leaf is None else leaf
        lam = self.split_penalty
        for feature in self.splittable:
            rows, thresholds, n_left = self.node_splits(mask, feature)
            m = thresholds.size
            left = np.array([self.lower_bound(self._mask(rows[: n_left[j]]), depth - 1)
                             for j in range(m)])
            right = np.array([self.lower_bound(self._mask(rows[n_left[j]:]), depth - 1)
                              for j in range(m)])
            if m:
                # Monotone along the thresholds: left sets grow, right sets shrink.
                left = np.maximum.accumulate(left)
                right = np.maximum.accumulate(right[::-1])[::-1]
                lb = min(lb, lam + float((left + right).min()))
        return lb


def thin_thresholds(n_candidates, max_thresholds):
    """Indices of at most ``max_thresholds`` candidates, evenly spread (quantiles).

    ``None`` keeps them all. The first and last candidates are always kept.
    """
    if max_thresholds is None or n_candidates <= max_thresholds:
        return np.arange(n_candidates)
    return np.unique(np.linspace(0, n_candidates - 1, max_thresholds).round().astype(np.intp))


def greedy_tree(search, mask, depth, max_thresholds=16):
    """Top-down tree: each node takes the split with the cheapest two leaves.

    Every candidate split (thinned to ``max_thresholds`` quantiles per
    feature) is scored by ``lambda_c + l(L) + l(R)`` with the leaf cache of
    ``search``; a node splits when that beats its own leaf, then its children
    are grown the same way. Not optimal, but cheap (at most ``2^D * p * 2 *
    max_thresholds`` leaf LPs) and a valid tree.

    Returns
    -------
    cost : float
        The tree's objective on the samples of ``mask``.
    tree : None or tuple
        ``None`` for a leaf, else ``(feature, threshold, left, right)``.
    """
    lam = search.split_penalty
    leaf = search.leaves.cost(mask)
    if depth == 0 or leaf <= lam or mask.sum() < 2:
        return leaf, None
    best, best_split = leaf, None
    for feature in search.splittable:
        rows, thresholds, n_left = search.node_splits(mask, feature)
        for j in thin_thresholds(thresholds.size, max_thresholds):
            left = search._mask(rows[: n_left[j]])
            total = lam + search.leaves.cost(left)
            if total >= best:
                continue
            total += search.leaves.cost(mask & ~left)
            if total < best:
                best, best_split = total, (feature, float(thresholds[j]), left)
    if best_split is None:
        return leaf, None
    feature, threshold, left = best_split
    cost_l, tree_l = greedy_tree(search, left, depth - 1, max_thresholds)
    cost_r, tree_r = greedy_tree(search, mask & ~left, depth - 1, max_thresholds)
    return lam + cost_l + cost_r, (feature, threshold, tree_l, tree_r)


def _build(tree, X, samples):
    """``Split``/``Leaf`` nodes of a search tree, with each node's training samples."""
    if tree is None:
        return Leaf(samples=samples)
    feature, threshold, left, right = tree
    right_side = goes_right(X[samples, feature], threshold)
    return Split(feature=feature, threshold=threshold, samples=samples,
                 left=_build(left, X, samples[~right_side]),
                 right=_build(right, X, samples[right_side]))


def solve_exact(X, leaf_problem, max_depth, split_penalty, time_limit=None,
                cache_size=DEFAULT_CACHE_SIZE, greedy_thresholds=16, stats=None):
    """Globally optimal symbolic tree by branch-and-bound dynamic programming.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features)
        Training inputs (original units: thresholds are midpoints of them).
    leaf_problem : LeafProblem
        The leaf LP of the training set; it defines the leaf costs.
    max_depth : int
        Largest depth of the tree.
    split_penalty : float
        Cost of one branching node.
    time_limit : float or None, default=None
        Seconds after which the search stops with the best tree found so far.
    cache_size : int, default=DEFAULT_CACHE_SIZE
        Entries of each of the two caches (leaf costs; subproblems).
    greedy_thresholds : int or None, default=16
        Thresholds per feature tried by the greedy tree (:func:`greedy_tree`)
        that competes with the search's incumbent when ``time_limit`` stops
        it, for at most ``max(1 s, 0.1 * time_limit)`` past the limit (then
        the root leaf is the fallback tree); ``None`` tries them all.
    stats : dict or None, default=None
        If given, filled with counters: ``leaf_solves``, ``cache_hits``,
        ``subproblems``, ``leaf_cache_evictions``, ``memo_evictions``.

    Returns
    -------
    root : Split or Leaf
        The tree's structure, every node with its training samples.
    report : SolveReport
        ``solver="exact"``; ``is_optimal`` only when the search finished.
    """
    start = time.perf_counter()
    deadline = None if time_limit is None else start + float(time_limit)
    search = _Search(np.asarray(X, dtype=np.float64), leaf_problem, max_depth, split_penalty,
                     cache_size, deadline)
    mask = np.ones(search.n, dtype=bool)
    try:
        entry = search.solve(mask, search.max_depth, np.inf, is_root=True)
        objective, tree, bound, finished = entry.cost, entry.tree, entry.cost, True
    except _Timeout:
        finished = False
        # The greedy tree competes with the search's incumbent, within a grace
        # period past the deadline (its LPs are mostly cached on small
        # problems, but on 10^4 samples they took minutes); if it does not
        # finish, the root leaf (one LP) guarantees a tree. As the search's
        # initial upper bound the greedy tree did not save LPs on the paper's
        # problem (its iterative deepening finds as good a bound).
        search.leaves.deadline = deadline + max(1.0, 0.1 * float(time_limit))
        try:
            search.offer_root(*greedy_tree(search, mask, search.max_depth, greedy_thresholds))
        except _Timeout:
            pass
        search.leaves.deadline = None
        if search.root_best is None:
            search.offer_root(search.leaves.cost(mask), None)
        objective, tree = search.root_best
        bound = search.root_lower_bound(mask, search.max_depth)
        if objective is not None:
            bound = min(bound, objective)
    elapsed = time.perf_counter() - start
    if stats is not None:
        stats.update(leaf_solves=search.leaves.n_solves, cache_hits=search.leaves.n_hits,
                     subproblems=search.n_subproblems,
                     leaf_cache_evictions=search.leaves.cache.evictions,
                     memo_evictions=search.memo.evictions)
    report = SolveReport(
        solver="exact",
        status="optimal" if finished else "time_limit",
        is_optimal=finished,
        has_solution=objective is not None,
        objective=objective,
        bound=bound,
        solve_time=elapsed,
        time_limit_reached=not finished,
    )
    root = None if objective is None else _build(tree, search.X, np.arange(search.n))
    return root, report


AUTO_MAX_LEAF_LPS = 100_000_000
"""``method="auto"`` runs the exact search when :func:`estimated_leaf_lps` is at
most this, the MILP otherwise. In the scaling table of docs/exact_vs_milp.md
the exact search finished first in every cell that either method finished
within the time limit (e.g. 2 features, 500 samples, depth 2: an estimate of
2e6, optimal in 5 s while the MILP of 100 samples stopped at a gap of 1), so
the limit only sends problems to the MILP whose worst case is far beyond
both."""


def estimated_leaf_lps(X, max_depth):
    """A cheap upper estimate of the leaf LPs the exact search may need.

    With one splittable feature every node set is a run of the sorted samples:
    at most ``u (u + 1) / 2`` sets for ``u`` distinct values, whatever the
    depth. With several, a node of depth ``d`` has at most ``s = sum_f
    (u_f - 1)`` candidate splits, so the search visits at most about ``2 s``
    sets per node on each of the ``s^(D-1)`` paths: ``2 s^D`` without pruning.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features)
    max_depth : int

    Returns
    -------
    n_lps : float
    """
    distinct = np.array([np.unique(X[:, f]).size for f in range(X.shape[1])])
    distinct = distinct[distinct > 1]
    if max_depth == 0 or distinct.size == 0:
        return 1.0
    if distinct.size == 1:
        u = float(distinct[0])
        return min(u * (u + 1) / 2, 1.0 + 2.0 * (u - 1) ** max_depth)
    s = float((distinct - 1).sum())
    return 1.0 + 2.0 * s**max_depth


def exact_search_fits(X, max_depth):
    """The size rule of ``method="auto"`` (and of the greedy fit's exact
    completion without a time limit): :func:`estimated_leaf_lps` is at most
    :data:`AUTO_MAX_LEAF_LPS`."""
    return estimated_leaf_lps(X, max_depth) <= AUTO_MAX_LEAF_LPS


def check_depth(problem):
    """Raise ``ValueError`` if the exact search cannot take ``problem.max_depth``.

    The search runs at :func:`~sktree_symbolic.solvers._search.usable_depth`
    (``max_depth`` clipped to the number of distinct inputs minus one, an
    exact reduction) and refuses more than
    :data:`~sktree_symbolic.solvers._search.MAX_SEARCH_DEPTH` levels, before
    building anything.
    """
    return _search.check_depth(problem, "exact")


def solve(problem, *, start=None):
    """The exact search on a :class:`~sktree_symbolic._problem.TreeProblem`.

    Parameters
    ----------
    problem : TreeProblem
        Scaled data, penalties, bounds, ``max_depth`` and the fit's deadline.
    start : Split or Leaf, optional
        A tree with samples on every node; its cost is the root's initial
        incumbent, and it is returned unless the search finds a tree cheaper
        by more than the tolerance of
        :func:`~sktree_symbolic.solvers._search.improves`.

    Returns
    -------
    root : Split or Leaf
        Every node with its training samples (thresholds in scaled units).
    report : SolveReport
        Objective and bound in the problem's scaled units.
    """
    t0 = time.perf_counter()
    depth = check_depth(problem)
    leaf_problem = problem.leaf_problem()
    stats = {}
    root, report = solve_exact(problem.X, leaf_problem, depth, problem.split_penalty,
                               time_limit=problem.deadline.remaining(), stats=stats)
    if start is not None:
        start_cost, start_tree = _search.evaluate_start(start, leaf_problem,
                                                        problem.split_penalty)
        if root is None or not _search.improves(report.objective, start_cost):
            root = start_tree
            report.objective = start_cost
            report.has_solution = True
            if report.bound is not None:
                report.bound = min(report.bound, start_cost)
    report.stats = stats
    report.solve_time = time.perf_counter() - t0
    return root, report
