r"""Bounds on every root split early: the root pass of a depth-3 search.

The root's sweeps (:meth:`~._search.Search.sweep`) search one feature after another,
each in bisection order from its two ends. A gap ``(a, b)`` of a feature's thresholds
is bounded by :math:`\lambda_c + \underline{T}(L_a, d-1) + \underline{T}(R_b, d-1)`
(subtree optima are monotone in the sample set: every split of the gap sends a
superset of :math:`L_a` left and of :math:`R_b` right), so a feature none of whose
inner thresholds has been searched is bounded by the split penalty alone: the ends'
children :math:`L_0` and :math:`R_{m-1}` hold a few samples. Until the sweeps reach
the last feature, the proven bound of a depth-3 search is :math:`\lambda_c`
(docs/exact_scaling.md, "How many LPs 10^4 x 6 at depth 3 needs").

This pass bounds every feature first, best-first over the gaps of all features, in
the spirit of Quant-BnB (Mazumder, Meng and Wang, 2022): every feature starts as one
gap ``(0, m-1)`` whose ends count 0; the open gap of lowest bound is split at its
midpoint :math:`j = (a + b) // 2` (the sweeps' own bisection point), whose children
are searched (:meth:`~._search.Search.solve`: the compiled depth-2 search, its seeds
and hints) against what the gap's other end leaves, :math:`R_j` against
:math:`U - \lambda_c - \underline{T}(L_a)` and :math:`L_j` against :math:`U -
\lambda_c - \underline{T}(R_b)`, with :math:`U` the incumbent; the halves ``(a, j)``
and ``(j, b)`` get :math:`\lambda_c + \underline{T}(L_a) + \underline{T}(R_j)` and
:math:`\lambda_c + \underline{T}(L_j) + \underline{T}(R_b)`. The first level bounds
each feature by :math:`\lambda_c + \min(T(L_j), T(R_j))` at its median threshold,
half the samples on each side, where the sweeps' ends bound it by :math:`\lambda_c`.

What it leaves
--------------
* the children's subproblem entries (costs, or bounds that rule them out), which
  :meth:`~._search.Search.root_lower_bound` reads: the proven bound after a time-out
  is that of the gaps above, and the sweeps find these children in the cache;
* a split whose two children it solved and that improves on the root's best tree is
  offered to :attr:`~._search.Search.root_best` (the tree a time-out returns), but not
  taken by the frame: the sweeps find it again in the search order, so a tie keeps the
  tree found first (the same tree with and without the pass);
* :meth:`RootPass.open`: whether a root feature has a gap left that may improve on the
  frame's ``prune`` bound; the root's sweep skips the features that have none (their
  splits could not be taken).

Where
-----
:func:`applies`: roots of depth 3 or more with at least :data:`PASS_MIN_SAMPLES`
samples and :data:`PASS_MIN_FEATURES` features, the serial root sweep, and no thinned
candidates (a thinned optimum is over each set's own quantiles and is not monotone).
:func:`run` is called by :meth:`~._search.Search.solve` after the root's iterative
deepening (its tree is the first incumbent), and refines until no open gap of three or
more candidates is left or :data:`PASS_LEAF_LPS` leaf LPs are solved; gaps of two
candidates are the sweeps'.
"""

from __future__ import annotations

import heapq

import numpy as np

__all__ = ["PASS_MIN_SAMPLES", "PASS_MIN_FEATURES", "PASS_LEAF_LPS", "applies", "run", "RootPass"]

PASS_MIN_SAMPLES = 1000
"""Samples a root needs for the pass to run (:func:`applies`): below it the sweeps'
own order is kept (the 200 x 2 cells are certified in under a second; measured in
docs/exact_scaling.md, "The root pass")."""

PASS_MIN_FEATURES = 4
"""Splittable features a root needs for the pass to run (:func:`applies`). With two, the
sweeps reach the last feature early and their own order pays: on four problems of the
1500 x 2, 32-threshold clipped cell the pass cost 0.74-1.64x the CPU time (median 1.1x);
on three of 2000 x 6 it raised the bound at 120 s from the split penalty to 48-88 % of the
incumbent, and three of 2000 x 4 were certified against two (docs/exact_scaling.md, "The
root pass")."""

PASS_LEAF_LPS = None
"""Leaf LPs the pass may solve before the root's sweeps take over (``None``: no limit;
its children are the sweeps' too, found in the cache)."""


def applies(search, mask, depth):
    """Whether the pass runs at this root: depth 3 or more, at least
    :data:`PASS_MIN_SAMPLES` samples and :data:`PASS_MIN_FEATURES` splittable features,
    the serial root sweep, and every feature with at most ``max_thresholds`` candidates at
    the root (so every subset has too: no node's candidates are thinned)."""
    if (depth < 3 or len(search.splittable) < PASS_MIN_FEATURES or int(mask.sum()) < PASS_MIN_SAMPLES
            or search.root_sweep is not None):
        return False
    if search.max_thresholds is not None:
        for feature in search.splittable:
            if search.candidates(mask, feature, thin=False, mark=False)[1].size > search.max_thresholds:
                return False
    return True


class RootPass:
    """The best-first bisection of every root feature's thresholds (module docstring).

    Parameters
    ----------
    search : Search
        The search (its caches, deadline, root incumbent).
    mask : ndarray of bool
        The root's samples.
    depth : int
        The root's depth (3 or more).
    frame : Frame
        The root's frame: its ``bound`` (the incumbent) and ``prune``.

    Attributes
    ----------
    n_evaluated : int
        Thresholds whose children the pass searched.
    n_offered : int
        Of them, splits that improved on the root's incumbent (offered, not taken).
    """

    def __init__(self, search, mask, depth, frame):
        self.search, self.mask, self.depth, self.frame = search, mask, depth, frame
        self.lam = search.split_penalty
        self.features = []  # (feature, rows, thresholds, n_left, left, right)
        self.heap = []  # gaps to split: (bound, index of the feature, a, b)
        self.cover = {}  # (index, a, b) -> bound: the gaps not split, covering every threshold
        for feature in search.splittable:
            rows, thresholds, n_left = search.candidates(mask, feature, mark=False)
            m = thresholds.size
            if m == 0:
                continue
            index = len(self.features)
            self.features.append((feature, rows, thresholds, n_left, np.zeros(m), np.zeros(m)))
            self._push(index, 0, m - 1, self.lam)
        self.n_evaluated = self.n_offered = 0

    def _push(self, index, a, b, bound):
        self.cover[(index, a, b)] = bound
        if b - a >= 2:
            heapq.heappush(self.heap, (bound, index, a, b))

    def _child(self, rows, n_left, j, side):
        return self.search.mask(rows[: n_left[j]] if side == 0 else rows[n_left[j]:])

    def _evaluate(self, bound, index, a, b):
        """Search the children of the gap's midpoint; push its two halves."""
        search, frame, lam = self.search, self.frame, self.lam
        feature, rows, thresholds, n_left, left, right = self.features[index]
        j = (a + b) // 2
        del self.cover[(index, a, b)]
        res_r = search.solve(self._child(rows, n_left, j, 1), self.depth - 1, frame.bound - lam - left[a])
        right[j] = max(right[j], res_r.lb)
        res_l = search.solve(self._child(rows, n_left, j, 0), self.depth - 1, frame.bound - lam - right[b])
        left[j] = max(left[j], res_l.lb)
        self.n_evaluated += 1
        if res_r.cost is not None and res_l.cost is not None:
            before = search.root_best
            search.offer_root(lam + res_l.cost + res_r.cost, (feature, float(thresholds[j]), res_l.tree,
                                                              res_r.tree))
            self.n_offered += search.root_best is not before
        self._push(index, a, j, max(bound, lam + left[a] + right[j]))
        self._push(index, j, b, max(bound, lam + left[j] + right[b]))

    def refine(self, max_lps=None):
        """Split the open gaps, lowest bound first, until none of three or more candidates
        improves on the frame's ``prune`` or ``max_lps`` leaf LPs are solved."""
        leaves = self.search.leaves
        start = leaves.n_solves
        while self.heap and (max_lps is None or leaves.n_solves - start < max_lps):
            bound, index, a, b = heapq.heappop(self.heap)
            if self.search.improves(bound, self.frame.prune):
                self._evaluate(bound, index, a, b)

    def open(self, feature):
        """Whether a split of the root on ``feature`` may improve on the frame's ``prune``."""
        prune = self.frame.prune
        return any(self.features[index][0] == feature and self.search.improves(bound, prune)
                   for (index, _, _), bound in self.cover.items())

    @property
    def lower_bound(self):
        """The pass's bound on the root's splits: the lowest of its gaps."""
        return min(self.cover.values(), default=np.inf)


def run(search, mask, depth, frame):
    """The root pass where it :func:`applies` (refined as :meth:`RootPass.refine`
    says, with :data:`PASS_LEAF_LPS`), else ``None``."""
    if not applies(search, mask, depth):
        return None
    root_pass = RootPass(search, mask, depth, frame)
    root_pass.refine(PASS_LEAF_LPS)
    return root_pass
