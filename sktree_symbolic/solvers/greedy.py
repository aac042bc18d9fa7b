r"""A scalable heuristic: top-down greedy growth scored by the leaf LPs.

The algorithm
-------------
Like CART, the tree is grown from the root, one node at a time, but a
candidate split is scored by the objective it would give if both children
stayed leaves,

.. math::

    \lambda_c + \ell(L_{ft}) + \ell(R_{ft}),

with :math:`\ell` the same leaf LP as everywhere else
(:class:`~sktree_symbolic._leaf.LeafProblem`: all outputs, their weights, the
coefficient and prediction bounds). A node splits on the best candidate when
that is strictly below its own leaf cost :math:`\ell(S)` (so a split must pay
for :math:`\lambda_c`); a node whose leaf costs at most :math:`\lambda_c`, or
at depth ``max_depth``, stays a leaf. Nodes are grown breadth first, so a
time limit cuts the tree at a uniform depth rather than leaving one deep
branch.

Thinning
--------
The candidates of a feature at a node are the midpoints between consecutive
distinct values (:func:`~sktree_symbolic.solvers.exact.candidate_splits`).
When there are more than ``max_thresholds`` of them only ``max_thresholds``
are kept, evenly spread over the candidates' ranks (the quantiles of the
node's distinct values, first and last always included;
:func:`~sktree_symbolic.solvers.exact.thin_thresholds`). A node of ``m``
samples and ``p`` features then costs at most ``2 p max_thresholds`` leaf
LPs, whatever ``m``, and the whole tree at most ``(2^D - 1) 2 p
max_thresholds``. For each feature the left children are solved with growing
thresholds and then the right children with falling ones, so that
consecutive leaf LPs differ by a few samples and HiGHS re-solves them from the
previous basis (alternating left and right is about 2.5 times slower).

Refinement by the exact search (``refine="exact"``)
---------------------------------------------------
Plain greedy growth is myopic: the best two-leaf split of a node need not be
the root of the best subtree (one feature with three regimes: the best
two-leaf cut lies inside the middle regime, while the best depth-2 tree cuts
at both kinks). The refinement replaces the two-leaf score by an exact
lookahead of ``r = refine_depth`` levels, a rolling horizon:

* A node at level :math:`l` with :math:`D - l` levels left solves the
  *thinned* dynamic program :math:`T_K(S, w)` with :math:`w = \min(r, D - l)`:
  the recursion of :mod:`~sktree_symbolic.solvers.exact` (the same
  ``_Search``: leaf LP, branch and bound, leaf and subproblem caches, shared
  by all nodes), but with each feature's candidates at each node thinned to
  the ``max_thresholds`` quantiles as above.
* The node takes the root split :math:`(f, t)` of that subtree, moved to the
  best of the unthinned candidates of :math:`f` between the two kept
  quantiles around :math:`t`, scored by the same window objective
  :math:`\lambda_c + T_K(L, w-1) + T_K(R, w-1)` (coarse to fine:
  ``max_thresholds`` of them at a time, then the bracket around the best;
  :func:`_refine_split`). Both children are then treated the same way,
  breadth first; below a window that reaches the bottom the children's
  :math:`T_K(\cdot, w-1)` are cache hits of the same search.

So the bottom ``r`` levels are an exact thinned subtree (up to the moved
thresholds) and every node above them is split by the best depth-``r``
subtree instead of the best two leaves. With ``refine_depth >= max_depth``
(or ``None``) and without the moves (``polish=False``) this is exactly the
thinned dynamic program of the whole tree, :math:`T_K(\{1..n\}, D)`.

Then a *threshold polish* recovers part of what is left of the loss of
thinning: top-down, each split's threshold is moved among the
full-resolution candidates between the two kept quantiles around it (coarse
to fine as above), with the subtree below it fixed (same features and
thresholds, leaves re-solved on their new sample sets); a move is kept only
when it strictly lowers the subtree's cost. Neither step can recover a split
on another feature, or far from every kept quantile, that the thinned search
never saw.

The plain greedy tree is grown first (it is cheap) and the refined tree is
kept only when strictly cheaper, so ``refine="exact"`` never returns a worse
tree than ``refine=None``. If the time limit stops the lookahead the plain
greedy tree is returned; if it stops the polish, the thresholds moved so far
are kept.

Exact completion
----------------
Thinning can miss the optimum by far more than the gap between neighbouring
quantiles, and no move among the thinned search's trees recovers it. On the
150-sample, two-feature, depth-3 problem of docs/scaling.md the optimal root
split is one candidate on feature 1 (the 55th of 149); the trees rooted at
its neighbours cost 10 to 12 % more even with optimal subtrees, and with
subtrees thinned to 32 thresholds per node even that root split costs 29 %
more (one leaf of the optimum holds 3 samples), so every tree of the thinned
search is at least 13.6 % above the optimum, whatever its root. Only a search
over all candidates below the root finds it.

So, last, ``refine="exact"`` runs the exact search itself (``_Search``: the
branch and bound over *all* candidates, the same leaf LPs; those already
solved are reused) with the refined tree's cost as the root's upper bound,
for the rest of the time limit. If it finishes, the result is the optimum and
proven (``bound = objective``): a strictly cheaper tree if there is one, else
the search has proven that the refined tree is optimal. If the time limit
stops it, the better of the refined tree and the search's incumbent is
returned, with the search's proven root bound (as the exact search reports
it at a time-out), so a gap is reported. By default (``complete="auto"``)
the completion runs whenever there is a time limit: a ``refine="exact"`` fit
with a ``time_limit`` uses all of it unless the completion finishes first
(like ``refine="milp"``), and returns the best tree found with a proven gap.
Without a time limit it runs only on the problems ``method="auto"`` gives to
the exact search (:func:`~sktree_symbolic.solvers.exact.estimated_leaf_lps`
at most :data:`~sktree_symbolic.solvers.exact.AUTO_MAX_LEAF_LPS`), where it
is expected to finish; elsewhere (e.g. 5000 samples of 6 features) it might
never end. The estimate is coarse both ways: 1000 samples of 4 features at
depth 2 are below the limit, yet there the completion did not finish in the
80 s left of a 120 s limit, while 200 and 300 samples of 2 features at
depth 3 are above it and the exact search solves them in 13 and 70 s
(docs/scaling.md); a ``time_limit`` decides by time instead. The incumbent barely
speeds the search up (its iterative deepening finds as good a bound by
itself: 6.5 s instead of 7.5 s on that problem), so the completion costs
about what ``method="exact"`` costs.

What is exact and what is not: :math:`T_K` is the optimum over trees whose
thresholds are all kept quantiles of their node. It is *not* a lower bound
on the true optimum (the true optimum may use a threshold that is not kept,
so :math:`T_K \ge T`), and the rolling horizon above ``r`` levels is a
heuristic. The cost of a lookahead node is that of an exact search of depth
``r`` over ``p * max_thresholds`` candidates per node: about ``2 (2 p K)^r``
leaf LPs before pruning (K = ``max_thresholds``), each on the node's samples.
On the 60- and 150-sample problems of docs/scaling.md (1-2 features, depth
2-3) it took at most 2.2 s with ``r = 2`` and 16.5 s with ``r = D``, with
``r = 2`` on 1000 samples of 1 to 4 features 1 to 40 s. On 5000 samples of
6 features at depth 3 (one output) the lookahead did not finish within a
300 s time limit (the plain greedy tree, 75 s of it, was returned at the
limit), which is why refinement is not the default of ``method="greedy"``.

The MILP refinement (``method="greedy"`` with ``refine="milp"`` in the
estimator) is a time-limited MILP started from the greedy tree; it is done by
the estimator, which owns the MILP model.

Lower bound
-----------
A greedy tree is not optimal in general, and the only bounds reported are the
ones this module can prove: when no node's candidates were thinned, the
greedy tree is optimal for ``max_depth <= 1`` (it compares every split with
the leaf), and so is a finished exact refinement of the whole tree
(``refine_depth >= max_depth``: then it is the exact search itself); a
finished exact completion proves its tree optimal, thinned or not; a root
leaf costing at most :math:`\lambda_c` is optimal at any depth (every split
costs at least that). Then ``bound = objective``. A completion stopped by the
time limit reports the exact search's root bound. Otherwise (in particular
whenever some node's thresholds were thinned and no completion ran)
``bound`` is ``None`` and no gap is claimed.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np

from .._tree import Leaf, Split, goes_right
from . import SolveReport, _search
from .exact import (
    DEFAULT_CACHE_SIZE,
    _Search,
    _Timeout,
    exact_search_fits,
    thin_thresholds,
)

__all__ = ["solve", "check_depth", "solve_greedy", "DEFAULT_MAX_THRESHOLDS"]

DEFAULT_MAX_THRESHOLDS = 32
"""Default number of candidate thresholds per feature and node of the greedy
fit. With 6 features and 5000 samples a root costs 384 leaf LPs (about 9 s on
one core, polynomial basis); 32 quantiles put a threshold within about 1.5 %
of the samples' ranks of the best one."""


class _ThinnedSearch(_Search):
    """The exact search over at most ``max_thresholds`` candidates per feature and node.

    ``thinned`` records whether some node had more candidates than that; if
    not, every result of this search is exact for the full problem.
    """

    def __init__(self, *args, max_thresholds=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.max_thresholds = max_thresholds
        self.thinned = False

    def node_splits(self, mask, feature):
        rows, thresholds, n_left = super().node_splits(mask, feature)
        keep = thin_thresholds(thresholds.size, self.max_thresholds)
        if keep.size < thresholds.size:
            self.thinned = True
            thresholds, n_left = thresholds[keep], n_left[keep]
        return rows, thresholds, n_left


class _Node:
    """A node of the growing tree: its samples, leaf cost and (once split) children."""

    __slots__ = ("mask", "leaf_cost", "level", "split", "children")

    def __init__(self, mask, leaf_cost, level):
        self.mask, self.leaf_cost, self.level = mask, leaf_cost, level
        self.split = None  # (feature, threshold)
        self.children = None  # (left _Node, right _Node)

    def cost(self, lam):
        if self.children is None:
            return self.leaf_cost
        return lam + self.children[0].cost(lam) + self.children[1].cost(lam)

    def nodes_at(self, level):
        if self.level == level:
            return [self]
        if self.children is None:
            return []
        return self.children[0].nodes_at(level) + self.children[1].nodes_at(level)


def _best_split(search, mask, leaf_cost):
    """The cheapest two-leaf split of ``mask``: ``(cost, feature, threshold, left, l_L, l_R)``.

    ``None`` when no split is strictly below ``leaf_cost``. Features are tried
    in index order and thresholds increasingly; ties keep the first, so the
    result is deterministic. On a time-out the best split evaluated so far is
    returned (every cost it holds was computed), and ``search.timed_out`` set.
    """
    lam = search.split_penalty
    best = None
    best_cost = leaf_cost
    try:
        for feature in search.splittable:
            rows, thresholds, n_left = search.node_splits(mask, feature)
            m = thresholds.size
            if m == 0:
                continue
            lefts = [search._mask(rows[: n_left[j]]) for j in range(m)]
            # Left children with growing, right ones with falling thresholds:
            # each LP is a warm start from a neighbouring sample set.
            left_cost = np.array([search.leaves.cost(left) for left in lefts])
            right_cost = np.full(m, np.inf)
            for j in range(m - 1, -1, -1):
                if lam + left_cost[j] < best_cost:  # otherwise it cannot win
                    right_cost[j] = search.leaves.cost(mask & ~lefts[j])
                    total = lam + left_cost[j] + right_cost[j]
                    # ``<=`` while sweeping down keeps the smallest threshold on ties.
                    if total < best_cost or (best is not None and best[1] == feature
                                             and total == best_cost):
                        best_cost = total
                        best = (total, feature, float(thresholds[j]), lefts[j],
                                float(left_cost[j]), float(right_cost[j]))
    except _Timeout:
        search.timed_out = True
    return best


def _grow(search, root_mask, max_depth):
    """Grow the greedy tree breadth first; return its root ``_Node``."""
    lam = search.split_penalty
    root = _Node(root_mask, search.leaves.cost(root_mask), 0)
    queue = deque([root])
    while queue and not search.timed_out:
        node = queue.popleft()
        if node.level == max_depth or node.leaf_cost <= lam or node.mask.sum() < 2:
            continue
        found = _best_split(search, node.mask, node.leaf_cost)
        if found is None:
            continue
        _, feature, threshold, left, cost_l, cost_r = found
        node.split = (feature, threshold)
        node.children = (_Node(left, cost_l, node.level + 1),
                         _Node(node.mask & ~left, cost_r, node.level + 1))
        queue.extend(node.children)
    return root


def _from_search_tree(tree, mask, level, search):
    """A ``_Node`` subtree from the exact search's ``(feature, threshold, left, right)`` form."""
    node = _Node(mask, search.leaves.cost(mask), level)
    if tree is not None:
        feature, threshold, left, right = tree
        right_side = mask & goes_right(search.X[:, feature], threshold)
        node.split = (feature, threshold)
        node.children = (_from_search_tree(left, mask & ~right_side, level + 1, search),
                         _from_search_tree(right, right_side, level + 1, search))
    return node


def _bracket(thresholds, threshold, keep):
    """Indices ``(lo, hi)`` of the kept candidates just below and above ``threshold``.

    ``-1`` / ``len(thresholds)`` at the ends; the unkept candidates strictly
    between them are the ones thinning skipped next to ``threshold``.
    """
    m = thresholds.size
    j = int(np.clip(np.searchsorted(thresholds, threshold), 0, m - 1))
    below, above = keep[keep < j], keep[keep > j]
    return (int(below.max()) if below.size else -1), (int(above.min()) if above.size else m)


def _refine_split(search, mask, depth, cost, tree, max_thresholds):
    """The window's root split moved among the unthinned candidates next to it.

    ``(cost, tree)`` is ``T_K(S, depth)`` and its tree. The candidates of the
    root split's feature between the two kept quantiles around its threshold
    are scored by the same window objective, ``lambda_c + T_K(L, depth-1) +
    T_K(R, depth-1)`` (the exact search's ``_split``, bounded by the best so
    far), ``max_thresholds`` at a time and then the bracket around the best
    (coarse to fine). Returns the best ``(cost, tree)``, the input if none is
    strictly cheaper.
    """
    feature = tree[0]
    rows, thresholds, n_left = _Search.node_splits(search, mask, feature)  # all candidates
    m = thresholds.size
    keep = thin_thresholds(m, max_thresholds)
    if keep.size == m:
        return cost, tree
    lo, hi = _bracket(thresholds, tree[1], keep)
    left, right = np.full(m, np.nan), np.full(m, np.nan)
    while hi - lo > 1:
        inner = np.arange(lo + 1, hi)
        final = inner.size <= max_thresholds
        idx = inner if final else inner[thin_thresholds(inner.size, max_thresholds)]
        for c in idx:
            found = search._split(mask, rows, feature, thresholds, n_left, int(c), 0.0, 0.0,
                                  depth, cost, left, right)
            if found is not None:
                cost, tree = found
        if final:
            break
        b = int(np.clip(np.searchsorted(thresholds, tree[1]), 0, m - 1))
        lo = int(idx[idx < b].max()) if (idx < b).any() else lo
        hi = int(idx[idx > b].min()) if (idx > b).any() else hi
    return cost, tree


def _lookahead(search, root_mask, max_depth, refine_depth, max_thresholds, polish):
    """The rolling-horizon tree of ``refine="exact"`` (module docstring); a ``_Node``.

    Every node takes the root split of its window's best thinned subtree,
    moved by :func:`_refine_split` when ``polish``; without ``polish`` a
    window reaching the bottom is taken whole (so that with
    ``refine_depth >= max_depth`` the result is exactly ``T_K``). Raises
    ``_Timeout`` when the time limit stops a window's search.
    """
    lam = search.split_penalty
    root = _Node(root_mask, search.leaves.cost(root_mask), 0)
    queue = deque([root])
    while queue:
        node = queue.popleft()
        remaining = max_depth - node.level
        if remaining == 0 or node.leaf_cost <= lam or node.mask.sum() < 2:
            continue
        window = min(refine_depth, remaining)
        entry = search.solve(node.mask, window, np.inf)
        tree = entry.tree
        if tree is None:
            continue
        if not polish and window == remaining:  # the window reaches the bottom: take it all
            new = _from_search_tree(tree, node.mask, node.level, search)
            node.split, node.children = new.split, new.children
            continue
        if polish and max_thresholds is not None:
            _, tree = _refine_split(search, node.mask, window, entry.cost, tree, max_thresholds)
        feature, threshold = tree[0], tree[1]
        right = node.mask & goes_right(search.X[:, feature], threshold)
        left = node.mask & ~right
        node.split = (feature, threshold)
        node.children = (_Node(left, search.leaves.cost(left), node.level + 1),
                         _Node(right, search.leaves.cost(right), node.level + 1))
        queue.extend(node.children)
    return root


def _as_tuple(node):
    """The ``(feature, threshold, left, right)`` form of a ``_Node`` tree."""
    if node.children is None:
        return None
    return (node.split[0], node.split[1], _as_tuple(node.children[0]),
            _as_tuple(node.children[1]))


def _fixed_cost(search, tree, mask):
    """Cost of the fixed structure ``tree`` on the samples ``mask`` (inf if a leaf is empty)."""
    if tree is None:
        return search.leaves.cost(mask) if mask.any() else np.inf
    feature, threshold, left, right = tree
    right_side = mask & goes_right(search.X[:, feature], threshold)
    cost_r = _fixed_cost(search, right, right_side)
    if not np.isfinite(cost_r):
        return np.inf
    return search.split_penalty + _fixed_cost(search, left, mask & ~right_side) + cost_r


def _polish(search, tree, mask, max_thresholds):
    """Threshold polish (module docstring): ``tree`` with its thresholds moved, top-down.

    Each split tries the full-resolution candidates between the kept
    quantiles around its threshold, with the subtree below fixed, and keeps a
    strictly cheaper one. Stops moving thresholds at a time-out
    (``search.timed_out``); what was moved is kept.
    """
    if tree is None or search.timed_out:
        return tree
    feature, threshold, left, right = tree
    rows, thresholds, n_left = _Search.node_splits(search, mask, feature)  # all candidates
    m = thresholds.size
    keep = thin_thresholds(m, max_thresholds)
    if keep.size < m:
        lo, hi = _bracket(thresholds, threshold, keep)

        def cost_at(c):
            left_mask = search._mask(rows[: n_left[c]])
            return (search.split_penalty + _fixed_cost(search, left, left_mask)
                    + _fixed_cost(search, right, mask & ~left_mask))

        try:
            best_cost = _fixed_cost(search, tree, mask)
            while hi - lo > 1:
                inner = np.arange(lo + 1, hi)
                final = inner.size <= max_thresholds
                idx = inner if final else inner[thin_thresholds(inner.size, max_thresholds)]
                costs = np.array([cost_at(c) for c in idx])
                k = int(np.argmin(costs))
                if costs[k] < best_cost:
                    best_cost, threshold = float(costs[k]), float(thresholds[idx[k]])
                if final:
                    break
                lo = int(idx[k - 1]) if k > 0 else lo
                hi = int(idx[k + 1]) if k + 1 < idx.size else hi
        except _Timeout:
            search.timed_out = True
    right_side = mask & goes_right(search.X[:, feature], threshold)
    return (feature, threshold, _polish(search, left, mask & ~right_side, max_thresholds),
            _polish(search, right, right_side, max_thresholds))


def _complete(search, root, mask, max_depth, deadline):
    """The exact completion (module docstring): the unthinned search from ``root``.

    Runs the exact search's dynamic program over *all* candidates, with the
    cost of the ``_Node`` tree ``root`` as the root's upper bound and the
    leaf costs ``search`` has already solved (same leaf LP, same keys).
    Returns ``(root, finished, bound)``: the better of ``root`` and any
    strictly cheaper tree found, whether the search finished (then the tree
    is optimal) and a proven lower bound on the optimum (its objective when
    finished; else the root bound of :meth:`_Search.root_lower_bound`).
    """
    lam = search.split_penalty
    full = _Search(search.X, search.leaves.leaf_problem, max_depth, lam,
                   search.memo.maxsize, None)
    full.leaves = search.leaves  # leaf costs do not depend on the thinning
    full.leaves.deadline = deadline
    incumbent = root.cost(lam)
    try:
        entry = full.solve(mask, max_depth, incumbent, is_root=True)
    except _Timeout:
        # The incumbent's node sets were solved by the search (evicted ones
        # are re-solved, past the deadline if need be).
        full.leaves.deadline = None
        best = full.root_best
        if best is not None and best[0] < incumbent:
            root = _from_search_tree(best[1], mask, 0, full)
        objective = root.cost(lam)
        return root, False, min(full.root_lower_bound(mask, max_depth), objective)
    full.leaves.deadline = None
    if entry.cost is not None:  # strictly below the incumbent: the optimum
        root = _from_search_tree(entry.tree, mask, 0, full)
    # Otherwise the search proved T(root, D) >= incumbent: the incumbent is optimal.
    return root, True, root.cost(lam)


def _build(node, samples_of):
    """``Split``/``Leaf`` structure of a ``_Node`` tree, each node with its samples."""
    samples = samples_of(node.mask)
    if node.children is None:
        return Leaf(samples=samples, cost=node.leaf_cost)
    feature, threshold = node.split
    return Split(feature=feature, threshold=threshold, samples=samples,
                 left=_build(node.children[0], samples_of),
                 right=_build(node.children[1], samples_of))


def solve_greedy(X, leaf_problem, max_depth, split_penalty,
                 max_thresholds=DEFAULT_MAX_THRESHOLDS, time_limit=None, refine=None,
                 refine_depth=2, polish=True, complete="auto", cache_size=DEFAULT_CACHE_SIZE,
                 stats=None):
    """Greedy top-down symbolic tree, optionally refined by the exact search.

    See the module docstring for the algorithm, the thinning and when a bound
    is reported.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features)
        Training inputs (thresholds are midpoints of their values).
    leaf_problem : LeafProblem
        The leaf LP of the training set; it defines the leaf costs.
    max_depth : int
        Largest depth of the tree.
    split_penalty : float
        Cost of one branching node.
    max_thresholds : int or None, default=DEFAULT_MAX_THRESHOLDS
        Candidate thresholds per feature and node (quantiles of the node's
        distinct values); ``None`` tries every midpoint.
    time_limit : float or None, default=None
        Seconds after which growth stops: the nodes not yet split stay leaves
        (the node being scored takes the best split it evaluated). An exact
        lookahead still running at that point returns the plain greedy tree.
    refine : {None, "exact"}, default=None
        ``"exact"``: the exact lookahead of ``refine_depth`` levels over the
        same thinned candidates, then the threshold polish (module
        docstring), kept only when cheaper than the plain greedy tree; then,
        as ``complete`` says, the exact completion.
    refine_depth : int or None, default=2
        Levels of the exact lookahead (clipped to ``max_depth``); ``None`` or
        ``>= max_depth``: the thinned exact search of the whole tree.
    polish : bool, default=True
        ``refine="exact"`` only: polish the lookahead tree's thresholds
        (module docstring). ``False`` returns the lookahead tree itself, e.g.
        :math:`T_K` of the whole tree with ``refine_depth=None``.
    complete : {"auto", True, False}, default="auto"
        ``refine="exact"`` only: finish with the exact completion, the
        unthinned exact search started from the refined tree, for the rest
        of ``time_limit`` (module docstring). ``"auto"``: whenever there is
        a ``time_limit``; without one only when
        :func:`~sktree_symbolic.solvers.exact.estimated_leaf_lps` is at most
        :data:`~sktree_symbolic.solvers.exact.AUTO_MAX_LEAF_LPS` (the problems
        ``method="auto"`` gives to the exact search). ``True``: always;
        ``False``: never.
    cache_size : int, default=DEFAULT_CACHE_SIZE
        Entries of the leaf-cost and subproblem caches.
    stats : dict or None, default=None
        If given, filled with ``leaf_solves``, ``cache_hits``, ``thinned``,
        ``refined`` (whether a search of the whole tree finished: the
        thinned one with ``refine_depth >= max_depth``, or the completion)
        and ``completed`` (``None`` if the completion did not run, else
        whether it finished).

    Returns
    -------
    root : Split or Leaf
        The tree's structure, every node with its training samples.
    report : SolveReport
        ``solver="greedy"``; ``bound`` only when proven (module docstring).
    """
    if refine not in (None, "exact"):
        raise ValueError(f"refine must be None or 'exact'; got {refine!r}.")
    if complete not in ("auto", True, False):
        raise ValueError(f"complete must be 'auto', True or False; got {complete!r}.")
    start = time.perf_counter()
    deadline = None if time_limit is None else start + float(time_limit)
    X = np.asarray(X, dtype=np.float64)
    max_depth = int(max_depth)
    search = _ThinnedSearch(X, leaf_problem, max_depth, split_penalty, cache_size, None,
                            max_thresholds=max_thresholds)
    search.timed_out = False
    mask = np.ones(search.n, dtype=bool)
    # The root leaf is always solved, so that a tree exists; the deadline
    # applies from its first candidate split on.
    search.leaves.cost(mask)
    search.leaves.deadline = deadline
    root = _grow(search, mask, max_depth)
    refined = False
    if refine == "exact" and not search.timed_out and max_depth > 0:
        depth = max_depth if refine_depth is None else min(int(refine_depth), max_depth)
        try:
            ahead = _lookahead(search, mask, max_depth, depth, max_thresholds, polish)
        except _Timeout:
            search.timed_out = True
        else:
            # Only a finished search of the whole tree proves anything.
            refined = depth == max_depth
            if polish and max_thresholds is not None and search.thinned:
                tree = _polish(search, _as_tuple(ahead), mask, max_thresholds)
                # The polished thresholds' leaves: a few LPs, past the deadline if need be.
                search.leaves.deadline = None
                ahead = _from_search_tree(tree, mask, 0, search)
            if ahead.cost(search.split_penalty) < root.cost(search.split_penalty):
                root = ahead
    completed, bound = None, None
    if refine == "exact" and complete == "auto":
        # Under a time limit, the rest of it; without one, only where the
        # exact search is expected to finish.
        complete = time_limit is not None or exact_search_fits(X, max_depth)
    # The completion only adds something where the thinned search was not already exact.
    if (refine == "exact" and complete and not search.timed_out and max_depth > 0
            and not (refined and not search.thinned)):
        search.leaves.deadline = deadline
        root, completed, bound = _complete(search, root, mask, max_depth, deadline)
        search.leaves.deadline = None
        refined = refined or completed
        if not completed:
            search.timed_out = True
    objective = root.cost(search.split_penalty)
    proven = (not search.timed_out and (completed or not search.thinned)
              and (max_depth <= 1 or refined)) or root.leaf_cost <= search.split_penalty
    if proven:
        bound = objective
    elapsed = time.perf_counter() - start
    if stats is not None:
        stats.update(leaf_solves=search.leaves.n_solves, cache_hits=search.leaves.n_hits,
                     thinned=search.thinned, refined=refined, completed=completed)
    report = SolveReport(
        solver="greedy",
        status="time_limit" if search.timed_out else ("optimal" if proven else "heuristic"),
        is_optimal=bool(proven),
        has_solution=True,
        objective=objective,
        bound=bound,
        solve_time=elapsed,
        time_limit_reached=bool(search.timed_out),
    )
    index = np.arange(search.n)
    return _build(root, lambda m: index[m]), report


AUTO_MAX_MILP_SIZE = 800
"""``method="auto"``, when the exact search is too large
(:data:`~sktree_symbolic.solvers.exact.AUTO_MAX_LEAF_LPS`), runs the MILP if
``n_samples * 2**max_depth`` is at most this and the greedy fit otherwise.
800 is the largest size the exact-vs-MILP benchmark still runs the MILP at
(``--milp-max-size``); beyond it the MILP did not close its gap in its time
limit."""


def check_depth(problem):
    """Raise ``ValueError`` if the greedy fit cannot take ``problem.max_depth``.

    As for the exact search (:func:`~sktree_symbolic.solvers._search.check_depth`):
    the fit runs at ``max_depth`` clipped to the distinct inputs minus one,
    at most :data:`~sktree_symbolic.solvers._search.MAX_SEARCH_DEPTH` levels.
    """
    return _search.check_depth(problem, "greedy")


def solve(problem, *, start=None):
    """The greedy fit on a :class:`~sktree_symbolic._problem.TreeProblem`.

    ``problem.settings`` gives ``max_thresholds``, ``refine`` (``"exact"``:
    the lookahead, polish and exact completion of the module docstring;
    ``None`` or ``"milp"``: the plain greedy tree, the MILP refinement being
    composed by :mod:`sktree_symbolic.solvers`) and ``refine_depth``.

    Parameters
    ----------
    problem : TreeProblem
    start : Split or Leaf, optional
        A tree with samples on every node; it is returned instead of the
        greedy tree unless the greedy tree is cheaper by more than the
        tolerance of :func:`~sktree_symbolic.solvers._search.improves`.

    Returns
    -------
    root : Split or Leaf
        Every node with its training samples (thresholds in scaled units).
    report : SolveReport
        Objective and (when proven) bound in the problem's scaled units.
    """
    t0 = time.perf_counter()
    depth = check_depth(problem)
    settings = problem.settings
    leaf_problem = problem.leaf_problem()
    stats = {}
    root, report = solve_greedy(
        problem.X, leaf_problem, depth, problem.split_penalty,
        max_thresholds=settings.max_thresholds, time_limit=problem.deadline.remaining(),
        refine="exact" if settings.refine == "exact" else None,
        refine_depth=settings.refine_depth, stats=stats,
    )
    if start is not None:
        start_cost, start_tree = _search.evaluate_start(start, leaf_problem,
                                                        problem.split_penalty)
        if not _search.improves(report.objective, start_cost):
            root = start_tree
            report.objective = start_cost
            if report.bound is not None:
                report.bound = min(report.bound, start_cost)
    report.stats = stats
    report.solve_time = time.perf_counter() - t0
    return root, report
